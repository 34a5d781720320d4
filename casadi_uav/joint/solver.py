"""Build, cache and run the joint NLP: one ``nlpsol`` per shape, reused for every scenario.

:class:`JointNLP` builds the NLP of a formulation (:mod:`casadi_uav.joint.formulation`) over
its slots once per shape (K, M, N, mode, factor, IPOPT options); every scenario number enters
through the parameter vector p (:mod:`casadi_uav.joint.parameters`). The warm-start variant
(IPOPT's ``warm_start_init_point``) is a second solver, built on first use. :func:`get_solver`
caches the instances; CasADi solver objects are not thread-safe, so builds and solves take
one process-wide lock (:data:`SOLVE_LOCK`).

:meth:`JointNLP.run` is one IPOPT call. It returns a :class:`casadi_uav.Solution`, whose
status the verdict derives (converged = IPOPT's ``success`` with a finite point).

Ctrl-C: CasADi evaluates the NLP callbacks inside IPOPT, which catches exceptions there and
carries on, so Python's KeyboardInterrupt would be swallowed and the solve would run to its
end. In the main thread, :meth:`JointNLP.run` therefore installs its own SIGINT handler for the
duration of the solve: it only sets a flag, which an IPOPT iteration callback
(:class:`_IterationWatch`, every :data:`INTERRUPT_CHECK_STEP` iterations) turns into IPOPT's
"User_Requested_Stop"; ``run`` then raises ``KeyboardInterrupt``. An interrupted solve is
never reported as a result.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from typing import Any

import casadi as ca
import numpy as np

from ..scenario import Scenario
from ..solution import Solution
from .derivatives import constraint_jacobian, lagrangian_hessian
from .factor import numerical_rank
from .formulation import FullDuplex, start_power_scale
from .half_duplex import HalfDuplex
from .reseed import MAX_RESEEDS, RESEED_MIN_SLOTS, CollapseMonitor, reseeded_x
from .structure import Layout, slot_functions, symbolic_nlp

__all__ = ["JointNLP", "get_solver", "casadi_expressions", "DEFAULT_IPOPT_OPTIONS", "FORMULATIONS"]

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
#: Formulations by name: the paper's full-duplex model and the half-duplex baseline.
FORMULATIONS = {FullDuplex.name: FullDuplex, HalfDuplex.name: HalfDuplex}
#: Serialises solver construction and solves across threads (e.g. a multi-threaded Dask
#: worker): CasADi solver objects and their stats are not thread-safe.
SOLVE_LOCK = threading.RLock()
#: IPOPT iterations between two checks of a pending Ctrl-C (the check is a Python call:
#: every iteration cost ~8 % of a paper-size solve, every 5th iteration ~1 %).
INTERRUPT_CHECK_STEP = 5
#: Set by the SIGINT handler of a running solve (module docstring).
_INTERRUPT = threading.Event()

_BUILD_COUNT = 0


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


def build_count() -> int:
    """Number of ``nlpsol`` instances built so far in this process (cold and warm)."""
    return _BUILD_COUNT


class JointNLP:
    """The NLP of one formulation and shape, built once and reused for any scenario.

    Parameters
    ----------
    K, M, N : int
        Devices, antennas, slots.
    fixed_trajectory : bool
        If True, q is a parameter and only the slot variables are optimised (the
        fixed-trajectory mode of the benchmarks).
    ipopt_options : dict, optional
        Overrides of :data:`DEFAULT_IPOPT_OPTIONS` (and, for NLPs with at least
        :data:`LARGE_NLP_VARIABLES` variables, of :data:`LARGE_NLP_IPOPT_OPTIONS`).
    factor : {"full", "triangular"}, optional
        Parametrisation of X[n] (:mod:`casadi_uav.joint.factor`); default by N.
    formulation : str
        A key of :data:`FORMULATIONS` (default the paper's full-duplex model).
    harvester : {"linear", "logistic"}
        Harvester model the NLP is built for (scenarios must use the same model).
    reseed : bool, optional
        Watch the iterates for collapsed beams and re-seed them
        (:mod:`casadi_uav.joint.reseed`); default: for N >= ``RESEED_MIN_SLOTS`` where the
        formulation supports it (the full-duplex one).

    Attributes
    ----------
    formulation : object
        The slot description (e.g. :class:`~casadi_uav.joint.formulation.FullDuplex`).
    layout : Layout
        Offsets of the blocks in x and g.
    table : ParameterTable
        The named parameter vector.
    build_time : float
        Wall time of building the cold-start solver, s.
    warm_build_time : float
        Wall time of building the warm-start solver (built on first use), s.
    """

    def __init__(self, K: int, M: int, N: int, fixed_trajectory: bool = False,
                 ipopt_options: dict | None = None, factor: str | None = None,
                 formulation: str = FullDuplex.name, harvester: str = "linear",
                 reseed: bool | None = None) -> None:
        if formulation not in FORMULATIONS:
            raise ValueError(f"unknown formulation {formulation!r}; use one of "
                             f"{sorted(FORMULATIONS)}")
        t0 = time.perf_counter()
        form = FORMULATIONS[formulation](int(K), int(M), int(N), bool(fixed_trajectory), factor,
                                         harvester)
        self.formulation = form
        self.K, self.M, self.N = form.K, form.M, form.N
        self.fixed_trajectory = form.fixed
        self.factor = form.factor
        self.harvester = form.harvester
        self.layout = Layout(self.N, self.fixed_trajectory, form.blocks, form.states,
                             form.outputs)
        self.ipopt_options = dict(DEFAULT_IPOPT_OPTIONS)
        if self.layout.nx >= LARGE_NLP_VARIABLES:
            self.ipopt_options.update(LARGE_NLP_IPOPT_OPTIONS)
        self.ipopt_options.update(ipopt_options or {})
        self.table = form.parameters()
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
        supported = hasattr(form, "reseed_blocks")
        self.reseed = (supported and self.N >= RESEED_MIN_SLOTS if reseed is None
                       else bool(reseed) and supported)
        self._watch = _IterationWatch(self.layout.nx, self.layout.ng, nlp.p.numel())
        self._cold = self._make_solver(self.ipopt_options)
        self.build_time = time.perf_counter() - t0
        self._warm: ca.Function | None = None
        self.warm_build_time = 0.0

    # ------------------------------------------------------------- construction
    def _make_solver(self, options: dict) -> ca.Function:
        global _BUILD_COUNT
        problem = {"x": self.nlp.x, "p": self.nlp.p, "f": self.nlp.f, "g": self.nlp.g}
        opts = {"ipopt." + k: v for k, v in options.items()}
        opts.update({"print_time": False, "record_time": True, "error_on_fail": False,
                     "jac_g": self._jac_g, "hess_lag": self._hess_lag,
                     "iteration_callback": self._watch,
                     # a re-seeding solve checks every iteration (N >= RESEED_MIN_SLOTS: an
                     # iteration costs >= 15 ms, the check < 1 ms per 10^4 variables)
                     "iteration_callback_step": 1 if self.reseed else INTERRUPT_CHECK_STEP})
        solver = ca.nlpsol("joint_nlp", "ipopt", problem, opts)
        _BUILD_COUNT += 1
        return solver

    def _warm_solver(self) -> ca.Function:
        with SOLVE_LOCK:
            if self._warm is None:
                t0 = time.perf_counter()
                opts = dict(self.ipopt_options)
                opts.update(WARM_START_OPTIONS)
                self._warm = self._make_solver(opts)
                self.warm_build_time = time.perf_counter() - t0
            return self._warm

    # ------------------------------------------------------------- data
    def _check(self, scenario: Scenario) -> None:
        if scenario.shape != (self.K, self.M, self.N):
            raise ValueError(f"scenario shape {scenario.shape} does not match the solver's "
                             f"(K, M, N) = {(self.K, self.M, self.N)}")
        if scenario.harvester.model != self.harvester:
            raise ValueError(f"the scenario's harvester is {scenario.harvester.model!r} but "
                             f"this solver was built for {self.harvester!r}")

    def parameters(self, scenario: Scenario, q: np.ndarray | None = None) -> np.ndarray:
        """NLP parameter vector p of a scenario (and, in fixed mode, the trajectory q (N, 2))."""
        self._check(scenario)
        context: dict[str, Any] = {"cache": {}}
        if self.fixed_trajectory:
            if q is None:
                raise ValueError("fixed-trajectory mode needs the trajectory q (N, 2)")
            q = np.asarray(q, float)
            if q.shape != (self.N, 2):
                raise ValueError(f"q has shape {q.shape}, expected {(self.N, 2)}")
            context["q_fixed"] = q
        return self.table.vector(scenario, **context)

    def encode(self, scenario: Scenario, q, P, X, jitter: float = 0.0,
               alpha: np.ndarray | None = None) -> np.ndarray:
        """Primal vector x of a decision (q, P, X[, alpha]), with consistent lifted values and
        states.

        Parameters
        ----------
        jitter : float
            If > 0, slots whose covariance has trace < jitter get a small full-rank factor
            (V = 0 is a degenerate point of X = V V^H), W.
        alpha : ndarray, shape (N,), optional
            WPT fractions of a half-duplex decision (used by the half-duplex formulation).
        """
        blocks = self.formulation.encode(scenario, q, P, X, jitter, alpha)
        return self.layout.x_vector(blocks)

    def decision(self, scenario: Scenario, x: np.ndarray,
                 q_fixed: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The physical decision of a primal vector x: ``q`` (N, 2), ``P`` (N, K), ``X``
        (N, M, M) and, for the half-duplex formulation, ``alpha`` (N,)."""
        blocks = self.layout.x_blocks(x)
        q = np.array(q_fixed, float) if self.fixed_trajectory else blocks["q"].T
        return {"q": q, **self.formulation.decode(blocks, scenario)}

    def decode(self, x: np.ndarray, q_fixed: np.ndarray | None = None,
               scenario: Scenario | None = None):
        """(q (N, 2), P (N, K), X (N, M, M)) from a primal vector x (see :meth:`decision`)."""
        d = self.decision(scenario, x, q_fixed)
        return d["q"], d["P"], d["X"]

    def default_x0(self, scenario: Scenario, q0: np.ndarray) -> np.ndarray:
        """Default start on trajectory q0: the formulation's default decision with its powers
        scaled by :func:`start_power_scale` (1 at the default noise power), lifted values and
        states consistent (states clipped at their bounds)."""
        start = self.formulation.default_decision()
        scale = start_power_scale(scenario)
        return self.encode(scenario, q0, scale * start["P"], scale * start["X"],
                           alpha=start.get("alpha"))

    # ------------------------------------------------------------- solve
    def run(self, scenario: Scenario, x0: np.ndarray, *, q_fixed: np.ndarray | None = None,
            lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None,
            method: str = "joint", info: dict | None = None) -> Solution:
        """One IPOPT solve from x0 (warm-start variant when multipliers are given).

        Returns
        -------
        Solution
            Converged when IPOPT reports success at a finite point; IPOPT's
            ``return_status`` in ``solver_status``; primal/dual vectors in
            ``info["nlp_x"]``, ``"nlp_lam_x"``, ``"nlp_lam_g"``; ``info["marginal_bit_cost"]``
            (J/bit) and ``info["x_rank"]``; ``info["ipopt_wall_time"]`` (s, IPOPT call) and
            ``info["callback_wall_time"]`` (s, of which in the NLP callbacks).

        Raises
        ------
        KeyboardInterrupt
            When Ctrl-C was pressed during the solve (module docstring).
        """
        self._check(scenario)
        p = self.parameters(scenario, q_fixed)
        warm = lam_x0 is not None and lam_g0 is not None
        solver = self._warm_solver() if warm else self._cold
        args = {"x0": x0, "p": p, "lbx": self.lbx, "ubx": self.ubx,
                "lbg": self.lbg, "ubg": self.ubg}
        if warm:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        scale = start_power_scale(scenario)
        monitor = (CollapseMonitor(self.formulation, self.layout, scenario, scale)
                   if self.reseed else None)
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
                                              monitor.flagged, scale, q_fixed),
                                lam_x0=np.array(out["lam_x"]).ravel(), lam_g0=lam_g_stop)
                    monitor.reset(active=len(reseeds) < MAX_RESEEDS)
                    solver = self._warm_solver()
                solve_time = time.perf_counter() - t0
            finally:
                self._watch.monitor = None
        return_status = str(stats.get("return_status", "unknown"))
        x = np.array(out["x"]).ravel()
        lam_g = np.array(out["lam_g"]).ravel()
        lam_x = np.array(out["lam_x"]).ravel()
        finite = bool(np.all(np.isfinite(x)))
        if finite:
            decision = self.decision(scenario, x, q_fixed)
        else:  # a NaN start or evaluation error: report the start, never a solution
            decision = self.decision(scenario, np.nan_to_num(np.asarray(x0, float)), q_fixed)
        X = decision["X"]
        gs = self.layout.g_slices
        extra = dict(info or {})
        converged = bool(stats.get("success", False)) and finite
        form = self.formulation
        if form.factor == "rank1" and hasattr(form, "rank1_certificate"):
            # smallest relative eigenvalue of the X-gradient of the Lagrangian over the
            # slots (None when not converged): >= -RANK1_CERTIFICATE_TOL certifies the point
            extra["rank1_certificate"] = (float(np.min(form.rank1_certificate(
                scenario, lam_g, gs))) if converged else None)
        extra.update(
            nlp_x=x.tolist(), nlp_lam_x=lam_x.tolist(), nlp_lam_g=lam_g.tolist(),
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
                objectives, 1 if self.reseed else INTERRUPT_CHECK_STEP)
        return Solution(scenario=scenario, method=method, q=decision["q"], P=decision["P"],
                        X=X, alpha=decision.get("alpha"),
                        converged=converged,
                        solver_status=return_status,
                        iterations=iterations,
                        build_time=self.warm_build_time if warm else self.build_time,
                        solve_time=solve_time, info=extra)

    def expressions(self, scenario: Scenario, q, P, X, alpha=None) -> dict[str, Any]:
        """The CasADi expressions evaluated numerically at (q, P, X[, alpha]) (cross-checks).

        Returns
        -------
        dict
            ``bits`` (K,), bit; ``harvested`` (N, K), J per slot; ``energy`` and
            ``propulsion_energy``, J; ``stored`` (N, K), J; ``lifting_residual``: the residual
            of each lifting row (0 when the real-arithmetic expansion is right).
        """
        x = self.encode(scenario, q, P, X, alpha=alpha)
        p = self.parameters(scenario, q if self.fixed_trajectory else None)
        out = self._expr(x=x, p=p)
        g = np.array(out["g"]).ravel()
        gs = self.layout.g_slices
        lifting = [o.name for o in self.layout.outputs if o.kind == "lifting"]
        return {
            "bits": np.array(out["sum_bits"]).ravel() * scenario.R,
            "harvested": scenario.slot_time * np.array(out["harvested"]).T,
            "energy": float(out["f"]),
            "propulsion_energy": float(out["propulsion"]),
            "stored": np.array(out["state_E"]).T,
            "lifting_residual": {name: g[gs[name]] for name in lifting},
        }


# --------------------------------------------------------------------------- cache
_CACHE: dict[tuple, JointNLP] = {}


def get_solver(K: int, M: int, N: int, fixed_trajectory: bool = False, *,
               ipopt_options: dict | None = None, factor: str | None = None,
               formulation: str = FullDuplex.name, harvester: str = "linear",
               reseed: bool | None = None) -> JointNLP:
    """Cached :class:`JointNLP` (built once per shape, mode, options, factor and re-seeding).

    Parameters
    ----------
    K, M, N : int
    fixed_trajectory : bool
    ipopt_options : dict, optional
        Overrides of :data:`DEFAULT_IPOPT_OPTIONS` (part of the cache key).
    factor : {"full", "triangular"}, optional
    formulation : str
        A key of :data:`FORMULATIONS`.
    harvester : {"linear", "logistic"}
    reseed : bool, optional
        Re-seed collapsed beams (:class:`JointNLP`; default by size).

    Returns
    -------
    JointNLP
    """
    options = tuple(sorted((str(k), repr(v)) for k, v in (ipopt_options or {}).items()))
    key = (formulation, harvester, int(K), int(M), int(N), bool(fixed_trajectory), options,
           factor, reseed)
    with SOLVE_LOCK:
        if key not in _CACHE:
            _CACHE[key] = JointNLP(K, M, N, fixed_trajectory, dict(ipopt_options or {}),
                                   factor=factor, formulation=formulation,
                                   harvester=harvester, reseed=reseed)
        return _CACHE[key]


def casadi_expressions(scenario: Scenario, q, P, X, alpha=None) -> dict[str, Any]:
    """Bits (K,), harvested energy per slot (N, K) (J) and total energy (J) from the CasADi
    expressions of the joint NLP at (q, P, X) -- of the half-duplex NLP when ``alpha`` is
    given -- for cross-checks with :func:`casadi_uav.evaluate` (see
    :meth:`JointNLP.expressions`)."""
    formulation = FullDuplex.name if alpha is None else HalfDuplex.name
    nlp = get_solver(scenario.K, scenario.M, scenario.N, False, formulation=formulation,
                     harvester=scenario.harvester.model)
    return nlp.expressions(scenario, q, P, X, alpha)
