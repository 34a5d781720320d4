"""Build, cache and run the joint NLP: one symbolic NLP per structure, reused for every scenario.

:class:`JointNLP` builds the NLP of a duplex design (:mod:`casadi_uav.joint.formulation`) over
its slots once per structure, the :class:`~casadi_uav.joint.key.NlpKey` (design, models, sizes,
mode, factor, sampled futures): the symbolic NLP and its exact derivatives. Every scenario
number enters through the parameter vector p
(:mod:`casadi_uav.joint.parameters`), so one structure serves every scenario of its shape;
IPOPT solvers (``nlpsol``, whose options are fixed when they are built) are made from it per
option set, sharing the symbolic NLP, and kept in a small cache (:data:`SOLVERS_PER_NLP`).
:func:`get_solver` caches the structures (at most :data:`MAX_CACHED_NLPS`, least recently used
first out). CasADi solver objects are not thread-safe, so builds and solves take one
process-wide lock (:data:`SOLVE_LOCK`).

:meth:`JointNLP.run` is one IPOPT call, a parametric step: the parameter vector is filled from
the scenario and the context (the trajectory in fixed mode, the energy each device holds before
the first slot), and the bounds can be overridden (e.g. the first hover point fixed, a part of
the demand already delivered; :meth:`JointNLP.step_bounds`). It returns a
:class:`casadi_uav.Solution`, whose status the verdict derives (converged = IPOPT's ``success``
with a finite point).

Ctrl-C: CasADi evaluates the NLP callbacks inside IPOPT, which catches exceptions there and
carries on, so Python's KeyboardInterrupt would be swallowed and the solve would run to its
end. In the main thread, :meth:`JointNLP.run` therefore installs its own SIGINT handler for the
duration of the solve: it only sets a flag, which an IPOPT iteration callback
(:class:`_IterationWatch`, every :data:`INTERRUPT_CHECK_STEP` iterations) turns into IPOPT's
"User_Requested_Stop"; ``run`` then raises ``KeyboardInterrupt``. An interrupted solve is
never reported as a result.

Re-seeding (``run(..., reseed=True)``; :mod:`casadi_uav.joint.reseed`): the same callback,
then every iteration, asks IPOPT to stop when a slot's beam collapsed where the multipliers
say it should charge; ``run`` re-seeds those slots and continues IPOPT warm from the stop.
The returned Solution says how the last IPOPT call ended (``info["stopped_by"]``) and, for an
unconverged solve, the objective's last progress (``info["last_progress"]``).
"""

from __future__ import annotations

import collections
import math
import signal
import threading
import time
from typing import Any

import casadi as ca
import numpy as np

from ..model import Design, decision_value, design_of, hover_energy
from ..scenario import Scenario
from ..solution import Solution
from .derivatives import constraint_jacobian, lagrangian_hessian
from .factor import numerical_rank
from .formulation import START_POWER, START_TRACE_X, SlotModel, start_scales
from .key import NlpKey
from .parameters import NlpScales, nlp_scales
from .reseed import MAX_RESEEDS, CollapseMonitor, reseeded_x, supports_reseed
from .structure import Layout, slot_functions, symbolic_nlp

__all__ = ["JointNLP", "get_solver", "casadi_expressions", "DEFAULT_IPOPT_OPTIONS",
           "MAX_CACHED_NLPS", "SOLVERS_PER_NLP", "stop_reason", "last_progress",
           "LAST_PROGRESS_ITERATIONS"]

#: IPOPT options of every solver (tight: results must pass the evaluator at 1e-6; the
#: measurements behind each choice are in docs/performance.md, "IPOPT options").
DEFAULT_IPOPT_OPTIONS: dict[str, Any] = {
    "tol": 1e-9,
    "constr_viol_tol": 1e-10,
    "acceptable_iter": 0,  # never stop at an "acceptable" point
    "max_iter": 3000,
    "mu_strategy": "adaptive",
    "honor_original_bounds": "yes",
    "bound_relax_factor": 0.0,  # P >= 0 and E >= 0 are never relaxed
    "fast_step_computation": "yes",
    "print_level": 0,
    "sb": "yes",
}
#: Extra IPOPT options of NLPs with at least LARGE_NLP_VARIABLES variables (MUMPS ordering
#: QAMD; docs/performance.md, "IPOPT options").
LARGE_NLP_IPOPT_OPTIONS: dict[str, Any] = {"mumps_pivot_order": 6}
#: Smallest number of NLP variables that gets LARGE_NLP_IPOPT_OPTIONS.
LARGE_NLP_VARIABLES = 8000
#: Extra IPOPT options of the warm-start variant (need their own solver instance).
WARM_START_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "mu_init": 1e-8,
}
#: Structures (symbolic NLPs) kept by :func:`get_solver`; the least recently used goes first.
MAX_CACHED_NLPS = 64
#: IPOPT solvers (option sets) kept per structure; the least recently used goes first.
SOLVERS_PER_NLP = 6
#: Serialises solver construction and solves across threads (e.g. a multi-threaded Dask
#: worker): CasADi solver objects and their stats are not thread-safe.
SOLVE_LOCK = threading.RLock()
#: IPOPT iterations between two checks of a pending Ctrl-C (the check is a Python call:
#: every iteration cost ~8 % of a paper-size solve, every 5th iteration ~1 %).
INTERRUPT_CHECK_STEP = 5
#: Set by the SIGINT handler of a running solve (module docstring).
_INTERRUPT = threading.Event()


class _IterationWatch(ca.Callback):
    """IPOPT iteration callback: asks IPOPT to stop (returns 1) once Ctrl-C was pressed, or
    when the :class:`~casadi_uav.joint.reseed.CollapseMonitor` of the running solve (if any)
    finds collapsed slots."""

    def __init__(self, nx: int, ng: int, n_p: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": n_p}
        self.monitor: CollapseMonitor | None = None
        self.construct("iteration_watch", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)])

    def has_eval_buffer(self) -> bool:
        return True  # eval_buffer: NumPy views of IPOPT's vectors, no copies

    def eval_buffer(self, arg: Any, res: Any) -> int:
        stop = np.frombuffer(res[0], dtype=np.float64)
        stop[0] = 0.0
        if _INTERRUPT.is_set():
            stop[0] = 1.0
            return 0
        monitor = self.monitor
        if monitor is not None and monitor.active:
            # nlpsol_out order: x, f, g, lam_x, lam_g, lam_p
            x = np.frombuffer(arg[0], dtype=np.float64)
            lam_g = np.frombuffer(arg[4], dtype=np.float64)
            if monitor.check(x, lam_g):
                stop[0] = 1.0
        return 0


def _on_sigint(signum: int, frame: Any) -> None:
    _INTERRUPT.set()


class _InterruptGuard:
    """Within the main thread: route SIGINT to :data:`_INTERRUPT` during a solve."""

    def __enter__(self) -> _InterruptGuard:
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            _INTERRUPT.clear()
            self.previous = signal.signal(signal.SIGINT, _on_sigint)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            if _INTERRUPT.is_set():
                _INTERRUPT.clear()
                raise KeyboardInterrupt("interrupted during an IPOPT solve")


#: IPOPT return statuses of a run stopped by its iteration or time cap.
_CAP_STATUSES = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded",
                 "Maximum_WallTime_Exceeded")
#: Entries of the objective record an unconverged solution reports (``info["last_progress"]``).
LAST_PROGRESS_ITERATIONS = 10


def stop_reason(return_status: str) -> str:
    """How IPOPT's last call ended, for users: ``"converged"`` (its tolerances met),
    ``"iteration cap"`` (its iteration or time limit), else IPOPT's return status."""
    if return_status == "Solve_Succeeded":
        return "converged"
    if return_status in _CAP_STATUSES:
        return "iteration cap"
    return return_status


def last_progress(objectives: list[float], step: int = 1) -> dict:
    """Progress of the objective at the end of a solve that did not converge.

    Parameters
    ----------
    objectives : list of float
        CasADi's record of IPOPT's objective (J), one entry every ``step`` iterations (the
        iteration callback's step; iterates need not be feasible).
    step : int
        Iterations between two entries.

    Returns
    -------
    dict
        ``iterations_per_entry`` (= step) and ``relative_decrease``: (f_i - f_{i+1}) / |f_{i+1}|
        over the last LAST_PROGRESS_ITERATIONS entries (positive: the energy fell).
    """
    tail = [float(v) for v in objectives[-(LAST_PROGRESS_ITERATIONS + 1):]]
    return {"iterations_per_entry": int(step),
            "relative_decrease": [(a - b) / abs(b) if b else math.nan
                                  for a, b in zip(tail[:-1], tail[1:], strict=True)]}


class JointNLP:
    """The NLP of one duplex design and structure, built once and reused for any scenario.

    Parameters
    ----------
    key : NlpKey
        The structure (:class:`~casadi_uav.joint.key.NlpKey`): the design, the harvester and
        propulsion models it is built for (scenarios must use the same), the sizes K, M, N,
        the fixed-trajectory mode (q a parameter, only the slot variables optimised: the
        benchmarks'), the factor of X[n] (:mod:`casadi_uav.joint.factor`; None: by size), the
        sampled futures of the N slots that share one trajectory (the planner of
        :mod:`casadi_uav.joint.planning` stacks them into one scenario of samples x N slots)
        and the leading slots whose decisions every sample shares.

    Attributes
    ----------
    formulation : SlotModel
        The slot description.
    layout : Layout
        Offsets of the blocks in x and g.
    table : ParameterTable
        The named parameter vector.
    build_time : float
        Wall time of building the symbolic NLP and its derivatives, s.
    """

    def __init__(self, key: NlpKey) -> None:
        if not isinstance(key, NlpKey):
            raise TypeError(f"JointNLP takes an NlpKey, got {type(key).__name__}")
        t0 = time.perf_counter()
        self.key = key
        form = SlotModel(key)
        self.formulation = form
        self.design = form.design
        self.K, self.M, self.N = form.K, form.M, form.N
        self.fixed_trajectory = form.fixed
        self.factor = form.factor
        self.harvester = form.harvester
        self.propulsion = form.propulsion
        self.layout = Layout(self.N, self.fixed_trajectory, form.blocks, form.states,
                             form.outputs, key.samples, key.shared)
        self.samples, self.shared = self.layout.samples, self.layout.shared
        #: Slots of the scenarios it takes: N, or samples x N (the stacked sampled futures).
        self.n_virtual = self.layout.n_virtual
        self.table = form.parameters(self.n_virtual)
        self.slot_functions = slot_functions(form, self.layout, self.table)
        self.nlp = symbolic_nlp(form, self.layout, self.table, self.slot_functions)
        self._jac_g = constraint_jacobian(form, self.layout, self.nlp, self.slot_functions)
        self._hess_lag = lagrangian_hessian(form, self.layout, self.nlp, self.slot_functions,
                                            self.table)
        self.lbx, self.ubx, self.lbg, self.ubg = self.layout.bounds()
        nlp = self.nlp
        # Numerical evaluation of the CasADi expressions (cross-checks with the evaluator).
        names = (["g", "f", "propulsion"] + [f"sum_{k}" for k in nlp.sums]
                 + [f"state_{k}" for k in nlp.states] + list(nlp.diagnostics))
        self._expr = ca.Function(
            "expressions", [nlp.x, nlp.p],
            [nlp.g, nlp.f, nlp.propulsion, *nlp.sums.values(), *nlp.states.values(),
             *nlp.diagnostics.values()], ["x", "p"], names)
        self._watch = _IterationWatch(self.layout.nx, self.layout.ng, nlp.p.numel())
        self._solvers: collections.OrderedDict[tuple, tuple[ca.Function, float]] = \
            collections.OrderedDict()
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------- IPOPT solvers
    def ipopt_options(self, overrides: dict | None = None, warm: bool = False) -> dict:
        """The IPOPT options of a solve: :data:`DEFAULT_IPOPT_OPTIONS`, then
        :data:`LARGE_NLP_IPOPT_OPTIONS` for NLPs with at least :data:`LARGE_NLP_VARIABLES`
        variables, then the warm-start options (``warm``), then ``overrides``."""
        options = dict(DEFAULT_IPOPT_OPTIONS)
        if self.layout.nx >= LARGE_NLP_VARIABLES:
            options.update(LARGE_NLP_IPOPT_OPTIONS)
        if warm:
            options.update(WARM_START_OPTIONS)
        options.update(overrides or {})
        return options

    def solver(self, ipopt_options: dict | None = None, warm: bool = False,
               every_iteration: bool = False) -> tuple[ca.Function, float]:
        """The IPOPT solver of an option set (:meth:`ipopt_options`) and its build time (s),
        built on first use from the shared symbolic NLP (at most :data:`SOLVERS_PER_NLP` are
        kept). ``every_iteration``: the iteration callback runs at every iteration (a
        re-seeding solve) instead of every :data:`INTERRUPT_CHECK_STEP`."""
        options = self.ipopt_options(ipopt_options, warm)
        key = (tuple(sorted((str(k), repr(v)) for k, v in options.items())),
               bool(every_iteration))
        with SOLVE_LOCK:
            if key in self._solvers:
                self._solvers.move_to_end(key)
                return self._solvers[key]
            t0 = time.perf_counter()
            problem = {"x": self.nlp.x, "p": self.nlp.p, "f": self.nlp.f, "g": self.nlp.g}
            opts = {"ipopt." + k: v for k, v in options.items()}
            opts.update({"print_time": False, "record_time": True, "error_on_fail": False,
                         "jac_g": self._jac_g, "hess_lag": self._hess_lag,
                         "iteration_callback": self._watch,
                         # a re-seeding solve checks every iteration (N >= RESEED_MIN_SLOTS:
                         # an iteration costs >= 15 ms, the check < 1 ms per 10^4 variables)
                         "iteration_callback_step": 1 if every_iteration
                         else INTERRUPT_CHECK_STEP})
            entry = (ca.nlpsol("joint_nlp", "ipopt", problem, opts), time.perf_counter() - t0)
            self._solvers[key] = entry
            while len(self._solvers) > SOLVERS_PER_NLP:
                self._solvers.popitem(last=False)
            return entry

    # ------------------------------------------------------------- data
    def _check(self, scenario: Scenario) -> None:
        """Raise ``ValueError`` when ``scenario`` does not fit this NLP's key
        (:meth:`NlpKey.check`)."""
        self.key.check(scenario)

    def parameters(self, scenario: Scenario, q: np.ndarray | None = None, *,
                   initial_energy: np.ndarray | None = None,
                   scales: NlpScales | None = None) -> np.ndarray:
        """NLP parameter vector p of a scenario.

        Parameters
        ----------
        scenario : Scenario
        q : ndarray, shape (N, 2), optional
            The trajectory, m (fixed-trajectory mode only, where it is required).
        initial_energy : ndarray, shape (K,), optional
            Energy each device holds before the first slot, J (default 0, the paper's (14b)).
        scales : NlpScales, optional
            The NLP's units (default :func:`~casadi_uav.joint.parameters.nlp_scales` of the
            scenario; docs/formulation.md, section 2.6).

        Returns
        -------
        ndarray
        """
        self._check(scenario)
        context: dict[str, Any] = {"cache": {"fixed_scales": scales}}
        if self.fixed_trajectory:
            if q is None:
                raise ValueError("fixed-trajectory mode needs the trajectory q (N, 2)")
            q = np.asarray(q, float)
            if q.shape != (self.N, 2):
                raise ValueError(f"q has shape {q.shape}, expected {(self.N, 2)}")
            context["q_fixed"] = q
        if initial_energy is not None:
            initial_energy = np.asarray(initial_energy, float)
            if initial_energy.shape != (self.K,) or not np.all(np.isfinite(initial_energy)) \
                    or np.any(initial_energy < 0):
                raise ValueError(f"initial_energy must be {self.K} finite numbers >= 0 (J), "
                                 f"got {initial_energy.tolist()}")
            context["initial_energy"] = initial_energy
        return self.table.vector(scenario, **context)

    def step_bounds(self, *, first_q: np.ndarray | None = None,
                    bits_lower: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg) of a parametric step.

        Parameters
        ----------
        first_q : ndarray, shape (2,), optional
            Fix the first hover point q[1] there, m (joint mode: a mission re-planned at the
            point where the UAV hovers).
        bits_lower : ndarray, shape (K,), optional
            Lower bound of each device's bit row (14a), as a fraction of R_k (default 1): a
            device that has delivered D_k bit already needs 1 - D_k / R_k more.

        Returns
        -------
        tuple of ndarray
        """
        lbx, ubx, lbg, ubg = (v.copy() for v in (self.lbx, self.ubx, self.lbg, self.ubg))
        if first_q is not None:
            if self.fixed_trajectory:
                raise ValueError("first_q applies to the joint mode (the trajectory is free)")
            q_rows = self.layout.x_slices["q"]
            first = np.asarray(first_q, float).reshape(2)
            lbx[q_rows.start: q_rows.start + 2] = first
            ubx[q_rows.start: q_rows.start + 2] = first
        if bits_lower is not None:
            rows = self.layout.g_slices["bits"]
            lbg[rows] = np.tile(np.asarray(bits_lower, float).reshape(self.K), self.samples)
        return lbx, ubx, lbg, ubg

    def encode(self, scenario: Scenario, q, P, X, jitter: float = 0.0,
               fractions: np.ndarray | None = None, source: Design | str | None = None,
               initial_energy: np.ndarray | None = None,
               scales: NlpScales | None = None) -> np.ndarray:
        """Primal vector x of a decision (q, P, X[, fractions]), with consistent lifted values
        and states (:meth:`SlotModel.encode`).

        Parameters
        ----------
        jitter : float
            If > 0, slots whose covariance has trace < jitter get a small full-rank factor
            (V = 0 is a degenerate point of X = V V^H), W.
        fractions : ndarray, shape (N, 3), optional
            Slot fractions of the decision (:func:`casadi_uav.model.slot_fractions`).
        source : Design or str, optional
            Design of the decision (:data:`casadi_uav.model.DESIGNS`).
        initial_energy : ndarray, shape (K,), optional
            Energy stored before the first slot, J.
        """
        blocks = self.formulation.encode(scenario, q, P, X, jitter, fractions, source,
                                         initial_energy, scales)
        return self.layout.x_vector(blocks)

    def encode_solution(self, scenario: Scenario, solution: Solution, q=None,
                        jitter: float = 0.0,
                        initial_energy: np.ndarray | None = None) -> np.ndarray:
        """Primal vector x of a :class:`Solution`'s decision (of any design) as a start,
        optionally on another trajectory ``q`` (N, 2), m."""
        return self.encode(scenario, solution.q if q is None else q, solution.P, solution.X,
                           jitter=jitter, fractions=solution.slot_fractions,
                           source=solution.design, initial_energy=initial_energy)

    def decision(self, scenario: Scenario, x: np.ndarray,
                 q_fixed: np.ndarray | None = None,
                 scales: NlpScales | None = None) -> dict[str, np.ndarray]:
        """The physical decision of a primal vector x: ``q`` (N, 2), ``P`` (N, K), ``X``
        (N, M, M) and ``alpha`` (N,) (half duplex) or ``fractions`` (N, 3) (hybrid)."""
        blocks = self.layout.x_blocks(x)
        q = np.array(q_fixed, float) if self.fixed_trajectory else blocks["q"].T
        return {"q": q, **self.formulation.decode(blocks, scenario, scales)}

    def default_x0(self, scenario: Scenario, q0: np.ndarray, *,
                   trace_x: float = START_TRACE_X, power: float = START_POWER,
                   initial_energy: np.ndarray | None = None) -> np.ndarray:
        """Default start on trajectory q0 (m): the design's default decision (trace X[n] =
        ``trace_x`` W, P = ``power`` W) with its powers scaled by
        :func:`~casadi_uav.joint.formulation.start_scales` (1 at the paper's scenario), lifted
        values and states consistent (states clipped at their bounds)."""
        start = self.formulation.default_decision(trace_x, power)
        p_scale, x_scale = start_scales(scenario)
        return self.encode(scenario, q0, p_scale * start["P"], x_scale * start["X"],
                           fractions=start.get("fractions"),
                           source=self.design if "fractions" in start else None,
                           initial_energy=initial_energy)

    # ------------------------------------------------------------- solve
    def run(self, scenario: Scenario, x0: np.ndarray, *, ipopt_options: dict | None = None,
            q_fixed: np.ndarray | None = None, lam_x0: np.ndarray | None = None,
            lam_g0: np.ndarray | None = None, initial_energy: np.ndarray | None = None,
            bounds: tuple | None = None, method: str = "joint",
            info: dict | None = None, reseed: bool = False,
            reseed_scale: float | None = None) -> Solution:
        """One IPOPT solve from x0 (warm-start variant when multipliers are given).

        Parameters
        ----------
        scenario : Scenario
        x0 : ndarray, shape (nx,)
            Primal start (e.g. :meth:`default_x0`, :meth:`encode`).
        ipopt_options : dict, optional
            Overrides of the IPOPT options (:meth:`ipopt_options`).
        q_fixed : ndarray, shape (N, 2), optional
            The trajectory, m (fixed-trajectory mode).
        lam_x0, lam_g0 : ndarray, optional
            Multipliers of a previous solve of the same layout: IPOPT's warm start.
        initial_energy : ndarray, shape (K,), optional
            Energy each device holds before the first slot, J (default 0).
        bounds : tuple of ndarray, optional
            (lbx, ubx, lbg, ubg) of the step (:meth:`step_bounds`; default the problem's).
        method : str
            Name stored in the Solution.
        info : dict, optional
            Extra entries of ``Solution.info``.
        reseed : bool
            Watch the iterates for collapsed beams, re-seed them and continue warm
            (:mod:`casadi_uav.joint.reseed`; ignored where
            :func:`~casadi_uav.joint.reseed.supports_reseed` is False; IPOPT's ``max_iter``
            applies to each continuation). Default False.
        reseed_scale : float, optional
            Factor on the re-seeding thresholds, which are powers (default the beam factor of
            :func:`~casadi_uav.joint.formulation.start_scales`).

        Returns
        -------
        Solution
            Converged when IPOPT reports success at a finite point; IPOPT's
            ``return_status`` in ``solver_status``; primal/dual vectors in
            ``info["nlp_x"]``, ``"nlp_lam_x"``, ``"nlp_lam_g"``; ``info["marginal_bit_cost"]``
            (J/bit) and ``info["x_rank"]``; ``info["ipopt_wall_time"]`` (s, IPOPT call) and
            ``info["callback_wall_time"]`` (s, of which in the NLP callbacks);
            ``info["stopped_by"]`` (:func:`stop_reason` of the last IPOPT call); with
            ``reseed``, ``info["reseeds"]`` (iteration, slots and objective of each re-seed);
            unconverged, ``info["last_progress"]`` (:func:`last_progress`). Its report
            is of the scenario alone (stored energy from 0); a step with
            ``initial_energy`` or ``bounds`` is judged by its caller.

        Raises
        ------
        KeyboardInterrupt
            When Ctrl-C was pressed during the solve (module docstring).
        """
        self._check(scenario)
        scales = nlp_scales(scenario)
        p = self.parameters(scenario, q_fixed, initial_energy=initial_energy, scales=scales)
        warm = lam_x0 is not None and lam_g0 is not None
        lbx, ubx, lbg, ubg = bounds if bounds is not None else (self.lbx, self.ubx, self.lbg,
                                                                self.ubg)
        reseed = bool(reseed) and supports_reseed(self)
        if reseed:
            solver, solver_build_time = self.solver(ipopt_options, warm, every_iteration=True)
        else:
            solver, solver_build_time = self.solver(ipopt_options, warm)
        args = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if warm:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        power_scale = start_scales(scenario, scales)[1] if reseed_scale is None \
            else float(reseed_scale)
        monitor = (CollapseMonitor(self.formulation, self.layout, scenario, scales,
                                   power_scale) if reseed else None)
        reseeds: list[dict] = []
        iterations, ipopt_time, callback_time = 0, 0.0, 0.0
        objectives: list[float] = []
        # a CasADi solver is not thread-safe: one solve (+ stats) at a time
        with SOLVE_LOCK, _InterruptGuard():
            self._watch.monitor = monitor
            try:
                t0 = time.perf_counter()
                while True:
                    out = solver(**args)
                    stats = solver.stats()
                    iterations += int(stats.get("iter_count", 0))
                    ipopt_time += float(stats.get("t_wall_total", math.nan))
                    callback_time += float(sum(v for k, v in stats.items()
                                               if k.startswith("t_wall_nlp")))
                    objectives += [float(v) for v in
                                   (stats.get("iterations") or {}).get("obj", [])]
                    if (monitor is None or monitor.flagged is None or _INTERRUPT.is_set()
                            or stats.get("return_status") != "User_Requested_Stop"):
                        break
                    # collapsed beams: re-seed them, continue warm from the stop
                    x_stop = np.array(out["x"]).ravel()
                    lam_g_stop = np.array(out["lam_g"]).ravel()
                    reseeds.append({"iteration": iterations,
                                    "slots": [int(n) for n in monitor.flagged],
                                    "objective": float(out["f"])})
                    args.update(x0=reseeded_x(self, scenario, x_stop, lam_g_stop,
                                              monitor.flagged, power_scale, q_fixed, scales),
                                lam_x0=np.array(out["lam_x"]).ravel(), lam_g0=lam_g_stop)
                    monitor.reset(active=len(reseeds) < MAX_RESEEDS)
                    if len(reseeds) == 1 and not warm:  # the warm solver's first use here
                        solver, build = self.solver(ipopt_options, True, every_iteration=True)
                        solver_build_time += build
                    else:
                        solver, _ = self.solver(ipopt_options, True, every_iteration=True)
                solve_time = time.perf_counter() - t0
            finally:
                self._watch.monitor = None
        return_status = str(stats.get("return_status", "unknown"))
        x = np.array(out["x"]).ravel()
        lam_g = np.array(out["lam_g"]).ravel()
        lam_x = np.array(out["lam_x"]).ravel()
        finite = bool(np.all(np.isfinite(x)))
        if finite:
            decision = self.decision(scenario, x, q_fixed, scales)
        else:  # a NaN start or evaluation error: report the start, never a solution
            decision = self.decision(scenario, np.nan_to_num(np.asarray(x0, float)), q_fixed,
                                     scales)
        X = decision["X"]
        gs = self.layout.g_slices
        extra = dict(info or {})
        converged = bool(stats.get("success", False)) and finite
        form = self.formulation
        if form.factor == "rank1" and form.certifies_rank1 and self.samples == 1:
            # smallest relative eigenvalue of the X-gradient of the Lagrangian over the
            # slots (None when not converged): >= -rank1_certificate_tol certifies the point
            extra["rank1_certificate"] = (float(np.min(form.rank1_certificate(
                scenario, lam_g, gs, scales))) if converged else None)
        extra.update(
            nlp_x=x.tolist(), nlp_lam_x=lam_x.tolist(), nlp_lam_g=lam_g.tolist(),
            nlp_scales=[scales.power, scales.beam],
            fixed_trajectory=self.fixed_trajectory, warm_started=warm,
            marginal_bit_cost=(-lam_g[gs["bits"]] / scenario.R).tolist(),
            x_rank=numerical_rank(X),
            ipopt_wall_time=ipopt_time, callback_wall_time=callback_time,
            stopped_by=stop_reason(return_status),
        )
        if monitor is not None:
            extra["reseeds"] = reseeds
        if not converged:
            extra["last_progress"] = last_progress(
                objectives, 1 if reseed else INTERRUPT_CHECK_STEP)
        return Solution(scenario=scenario, method=method, q=decision["q"], P=decision["P"],
                        X=X, alpha=decision.get("alpha"), fractions=decision.get("fractions"),
                        converged=converged,
                        solver_status=return_status,
                        iterations=iterations,
                        build_time=self.build_time + solver_build_time,
                        solve_time=solve_time, info=extra)

    def expressions(self, scenario: Scenario, q, P, X, alpha=None, fractions=None,
                    initial_energy=None) -> dict[str, Any]:
        """The CasADi expressions evaluated numerically at a decision (cross-checks).

        Returns
        -------
        dict
            ``bits`` (K,), bit; ``harvested`` (N, K), J per slot; ``energy`` and
            ``propulsion_energy``, J (the NLP's objective and flights, plus the constant hover
            energy, which the objective leaves out); ``stored`` (N, K), J;
            ``lifting_residual``: the residual of each lifting row (0 when the
            real-arithmetic expansion is right).
        """
        design = design_of(alpha, fractions)
        x = self.encode(scenario, q, P, X, fractions=design.slot_fractions(
                            scenario.N, decision_value(alpha, fractions)),
                        source=design, initial_energy=initial_energy)
        p = self.parameters(scenario, q if self.fixed_trajectory else None,
                            initial_energy=initial_energy)
        out = self._expr(x=x, p=p)
        g = np.array(out["g"]).ravel()
        gs = self.layout.g_slices
        lifting = [o.name for o in self.layout.outputs if o.kind == "lifting"]
        power = nlp_scales(scenario).power  # the harvest and the state are in power units
        return {
            "bits": np.array(out["sum_bits"]).ravel() * scenario.R,
            "harvested": scenario.slot_time * np.array(out["harvested"]).T * power,
            "energy": float(out["f"]) + hover_energy(scenario),
            "propulsion_energy": float(out["propulsion"]) + hover_energy(scenario),
            "stored": np.array(out["state_E"]).T * power,
            "lifting_residual": {name: g[gs[name]] for name in lifting},
        }


# --------------------------------------------------------------------------- cache
_CACHE: collections.OrderedDict[NlpKey, JointNLP] = collections.OrderedDict()


def get_solver(key: NlpKey) -> JointNLP:
    """Cached :class:`JointNLP`, one per structure key (:class:`~casadi_uav.joint.key.NlpKey`:
    design, models, sizes, mode, factor as given, samples); IPOPT option sets share it
    (:meth:`JointNLP.solver`). At most :data:`MAX_CACHED_NLPS` are kept, the least recently
    used goes first.

    Parameters
    ----------
    key : NlpKey
        E.g. ``NlpKey.of(scenario, "half-duplex")``.

    Returns
    -------
    JointNLP
    """
    if not isinstance(key, NlpKey):
        raise TypeError(f"get_solver takes an NlpKey, got {type(key).__name__}")
    if key.durations != "fixed":
        raise ValueError("the stage-structured NLP has fixed durations; free durations are "
                         "casadi_uav.joint.durations.FreeDurationNLP")
    with SOLVE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
        nlp = JointNLP(key)
        _CACHE[key] = nlp
        while len(_CACHE) > MAX_CACHED_NLPS:
            _CACHE.popitem(last=False)
        return nlp


def casadi_expressions(scenario: Scenario, q, P, X, alpha=None, fractions=None
                       ) -> dict[str, Any]:
    """Bits (K,), harvested energy per slot (N, K) (J) and total energy (J) from the CasADi
    expressions of the joint NLP of the decision's design at (q, P, X[, alpha | fractions]),
    for cross-checks with :func:`casadi_uav.evaluate` (see :meth:`JointNLP.expressions`)."""
    nlp = get_solver(NlpKey.of(scenario, design_of(alpha, fractions)))
    return nlp.expressions(scenario, q, P, X, alpha, fractions)
