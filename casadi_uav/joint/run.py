"""One run flow for every solve of the joint NLP: checks, starts, the IPOPT runner, the costs.

:class:`JointRun` holds what one call needs (docs/formulation.md, section 2.7): the scenario,
the options, the duplex design, the mode (joint, or fixed trajectory), the built NLPs and the
ledger of every IPOPT run. In order:

1. the certified-infeasibility check, once (:mod:`casadi_uav.bounds`): a scenario proved
   infeasible is not solved at all (status ``"infeasible"``);
2. a warm start from a previous result (:meth:`JointRun.warm`), or the starts
   (:meth:`JointRun.start`: the default one, then ``starts - 1`` random trajectories);
3. each start is one capped direct IPOPT run, with the fixed-trajectory stage as its
   fallback inside (:meth:`JointRun.fixed_stage`);
4. every IPOPT run goes through :meth:`JointRun.ipopt`, which also checks the rank-1
   certificate and continues with the triangular factor when it fails;
5. one cost convention (:meth:`JointRun.finish`): ``Solution.iterations`` and
   ``solve_time`` are the totals over every IPOPT run of the call, ``info["runs"]`` lists
   each run (start, strategy, factor, status, iterations, time, energy).

The public solvers: :func:`solve_joint` (the paper's full duplex), :func:`solve_joint_hd`
(half duplex), :func:`solve_joint_hybrid` (all three slot parts free, started from the better
of the two), :func:`solve_fixed_trajectory` and :func:`solve_benchmark`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..bounds import certified_infeasible
from ..model import DESIGNS, Design, as_design, received_power
from ..options import JointOptions
from ..scenario import Scenario
from ..solution import Solution, better
from ..trajectories import (
    TOUR_LAYOUTS,
    TRAJECTORIES,
    project_speed,
    random_trajectory,
    straight_line,
    tour_hover_points,
    tour_orders,
)
from .durations import solve_free_durations
from .formulation import start_scales
from .key import NlpKey
from .parameters import nlp_scales
from .reseed import reseed_default
from .solver import JointNLP, get_solver
from .structure import Layout

__all__ = ["JointRun", "solve_joint", "solve_joint_hd", "solve_joint_hybrid",
           "solve_fixed_trajectory", "solve_benchmark", "marginal_bit_cost", "better",
           "BENCHMARKS", "DESIGN_METHODS"]

#: Benchmark trajectories of Section V.
BENCHMARKS = ("benchmark1", "benchmark2")
#: Two energies within this, relative, are the same optimum: IPOPT's tol of 1e-9 leaves optima
#: equal to about that (measured 5e-11 on the catalogue's small problem, where the hybrid
#: optimum is the half-duplex one). A converged result is then kept over a point that is not
#: one: the hybrid's own over its start (the better of joint and joint-hd), a tour start's over
#: a non-converged verified point (:meth:`JointRun.tour_starts`).
SAME_OPTIMUM = 1e-9
#: Most fly-hover starts of :meth:`JointRun.tour_starts` (the shortest tour order, both
#: layouts). Measured on the realistic grid, fixed durations: of its six near-miss failures,
#: seed 3 at 1.25 Gbit succeeds on the second; with four starts no other case succeeded, and
#: each failure then cost 30-45 s more CPU (about 11 s per start).
TOUR_FALLBACK_STARTS = 2
#: The tour starts follow only a near miss: the failed result's worst violation at most this
#: (the evaluator's units: 1e-2 is 1 % of a device's bits). Measured: the half-duplex failures
#: of the realistic grid miss by 4e-4 to 1e-3; full duplex at the realistic preset (which
#: cannot work there, docs/presets.md) by 16.9, where four tour starts took 117 s more CPU
#: and ended failed too.
TOUR_FALLBACK_NEAR_MISS = 1e-2
#: The method name of each design's joint solve.
DESIGN_METHODS = {"full-duplex": "joint", "half-duplex": "joint-hd", "hybrid": "joint-hybrid"}


def marginal_bit_cost(solution: Solution) -> np.ndarray:
    """dE*/dR_k, J/bit: minus the multiplier of (14a) (scaled by 1/R_k) divided by R_k.

    Parameters
    ----------
    solution : Solution
        A joint-NLP result (``info["marginal_bit_cost"]``).

    Returns
    -------
    ndarray, shape (K,), J/bit
    """
    return np.asarray(solution.info["marginal_bit_cost"], float)


def _not_started(scenario: Scenario, method: str, design: Design,
                 q: np.ndarray | None = None) -> Solution:
    """A certified-infeasible scenario: IPOPT is not run (status "infeasible"); the decision
    is q (default the straight line) with P = 0, X = 0 and no charging part (the design's
    decision of the fractions (0, 1, 0))."""
    N, K, M = scenario.N, scenario.K, scenario.M
    q = straight_line(scenario) if q is None else q
    zero = design.decision_kwargs(np.tile([0.0, 1.0, 0.0], (N, 1)))
    return Solution(scenario=scenario, method=method, q=q,
                    P=np.zeros((N, K)), X=np.zeros((N, M, M), complex), **zero,
                    solver_status="not started: certified infeasible")


class JointRun:
    """One call of a joint-NLP solver (module docstring).

    Parameters
    ----------
    scenario : Scenario
    options : JointOptions
    design : Design or str
        The duplex design (:data:`casadi_uav.model.DESIGNS`; its name is accepted).
    method : str
        Name of the results (``Solution.method``).
    q_fixed : ndarray, shape (N, 2), optional
        Fixed-trajectory mode at this trajectory, m.
    """

    def __init__(self, scenario: Scenario, options: JointOptions, design: Design | str,
                 method: str, q_fixed: np.ndarray | None = None) -> None:
        self.scenario, self.options, self.method = scenario, options, method
        self.design = as_design(design)
        self.q_fixed = None if q_fixed is None else np.asarray(q_fixed, float)
        self.runs: list[dict[str, Any]] = []
        self.infeasible = certified_infeasible(scenario)
        #: Factor on the jitters of the beam (:func:`~casadi_uav.joint.formulation.start_scales`).
        self.power_scale = start_scales(scenario)[1]
        self.nlp = self._nlp(self.q_fixed is not None)

    def _nlp(self, fixed: bool, factor: str | None = None) -> JointNLP:
        return get_solver(NlpKey.of(self.scenario, self.design, fixed_trajectory=fixed,
                                    factor=factor or self.options.factor))

    # ------------------------------------------------------------- the IPOPT runner
    def ipopt(self, x0: np.ndarray, *, nlp: JointNLP | None = None,
              q_fixed: np.ndarray | None = None, lam_x0: np.ndarray | None = None,
              lam_g0: np.ndarray | None = None, max_iter: int | None = None,
              info: dict | None = None) -> Solution:
        """One IPOPT run, recorded in the ledger; a rank-1 result whose certificate fails
        (below ``-options.rank1_certificate_tol``) continues with the triangular factor from
        it, and the better of the two is returned. Collapsed beams are re-seeded as
        ``options.reseed`` says (:func:`~casadi_uav.joint.reseed.reseed_default`).

        Parameters
        ----------
        x0 : ndarray
            Primal start of ``nlp``.
        nlp : JointNLP, optional
            Default the run's NLP (its mode).
        q_fixed : ndarray, shape (N, 2), optional
            The trajectory of a fixed-trajectory ``nlp`` (default the run's), m.
        lam_x0, lam_g0 : ndarray, optional
            Multipliers: IPOPT's warm start.
        max_iter : int, optional
            Iteration cap of this run (only when below the options' own ``max_iter``).
        info : dict, optional
            Labels of the run (``start``, ``start_strategy``, ...), kept in the result.
        """
        nlp = nlp or self.nlp
        if not nlp.fixed_trajectory:
            q_fixed = None
        elif q_fixed is None:
            q_fixed = self.q_fixed
        ipopt_options = dict(self.options.ipopt_options)
        limit = nlp.ipopt_options(ipopt_options)["max_iter"]
        if max_iter is not None and max_iter < limit:
            ipopt_options["max_iter"] = max_iter
        sol = nlp.run(self.scenario, x0, ipopt_options=ipopt_options, q_fixed=q_fixed,
                      lam_x0=lam_x0, lam_g0=lam_g0, method=self.method, info=info,
                      reseed=reseed_default(nlp, self.options.reseed),
                      reseed_scale=self.power_scale)
        self._record(sol, nlp)
        certificate = sol.info.get("rank1_certificate")
        if certificate is None or certificate >= -self.options.rank1_certificate_tol:
            return sol
        triangular = self._nlp(nlp.fixed_trajectory, "triangular")
        x0 = triangular.encode_solution(self.scenario, sol, q=q_fixed,
                                        jitter=self.options.start_jitter * self.power_scale)
        labels = {k: v for k, v in sol.info.items() if not k.startswith("nlp_")}
        full = triangular.run(self.scenario, x0, ipopt_options=dict(self.options.ipopt_options),
                              q_fixed=q_fixed, method=self.method,
                              info={**labels, "factor_fallback": "triangular"},
                              reseed=reseed_default(triangular, self.options.reseed),
                              reseed_scale=self.power_scale)
        self._record(full, triangular)
        best = better(sol, full)
        return best.replace(info={**best.info, "rank1_certificate": certificate})

    def _record(self, sol: Solution, nlp: JointNLP) -> None:
        self.runs.append({
            "start": sol.info.get("start"), "strategy": sol.info.get("start_strategy"),
            "fixed_trajectory": nlp.fixed_trajectory, "factor": nlp.factor,
            "solver_status": sol.solver_status, "status": sol.status,
            "iterations": sol.iterations, "solve_time": sol.solve_time,
            "energy": sol.energy})

    # ------------------------------------------------------------- starts
    def default_x0(self, nlp: JointNLP, q0: np.ndarray) -> np.ndarray:
        """The default start of ``nlp`` on q0 (m), with the options' start powers."""
        return nlp.default_x0(self.scenario, q0, trace_x=self.options.start_trace_x,
                              power=self.options.start_power)

    def start(self, q0: np.ndarray, name: str) -> Solution:
        """One start: the joint NLP directly from the default start on q0 (capped at
        ``options.free_fraction_iteration_cap`` for designs with free fractions); only if it
        does not succeed, the fixed-stage fallback too, and the better of the two.

        Measured on seeds 0-49 of the paper scenario (docs/performance.md, "Default start"):
        the direct start needs a median 33 IPOPT iterations, succeeds on 50/50, and its
        energy is never above the fallback's by more than 3e-9 (relative).
        """
        cap = (self.options.free_fraction_iteration_cap
               if self.design.free_fractions else None)
        sol = self.ipopt(self.default_x0(self.nlp, q0), max_iter=cap,
                         info={"start": name, "start_strategy": "direct"})
        if sol.status == "success":
            return sol
        fallback = self.fixed_stage(q0, name)
        best = better(sol, fallback)
        if best.status != "success" and (
                self.scenario.harvester.start_received_power() is not None):
            turning = self.turning_point_start(q0, name, cap)
            if turning.status == "success":  # else the failure of before, unchanged
                best = turning
        if best.status == "feasible":
            best = self.polish(best)
        return best.replace(info={**best.info, "direct_status": sol.solver_status})

    def polish(self, sol: Solution) -> Solution:
        """Last step of a start that ended at a verified point without converging (status
        "feasible"): IPOPT once more from the point and its multipliers (a warm start); the
        result replaces it only if it is ok and not higher in energy, so a start's energy can
        only go down and a failure is never made of a feasible point.

        At the realistic scale (kilojoules of propulsion beside microjoules of harvest) the
        fixed-stage run can end ``Restoration_Failed`` or ``Error_In_Step_Computation`` at a
        feasible point next to a KKT point; restarted there, IPOPT converges. Measured on
        the realistic preset, fixed durations, seed 6 at 0.25 Gbit: 92232.11 J "feasible" ->
        92229.93 J "success" in 331 more iterations (0.7 s)."""
        x0, lam_x0, lam_g0 = self.warm_vectors(sol)  # this run's own shape
        polished = self.ipopt(x0, lam_x0=lam_x0, lam_g0=lam_g0,
                              info={**sol.info, "start_strategy": "polish",
                                    "polished_status": sol.solver_status})
        if polished.ok and polished.energy <= sol.energy:
            return polished
        return sol

    def turning_point_start(self, q0: np.ndarray, name: str, cap: int | None) -> Solution:
        """Last start of a harvester with a start hint
        (:meth:`~casadi_uav.harvesters.Harvester.start_received_power`, e.g. the turning point
        b of the logistic Phi) whose default start failed: the direct run with the beam's
        trace set so that the median device receives that power at the start
        (docs/formulation.md, section 7.2): where Phi is steep (large a b) the default small
        beam sits on its flat foot, and IPOPT sees no gradient to harvest."""
        sc = self.scenario
        unit_beam = np.repeat(np.eye(sc.M)[None] / sc.M, sc.N, axis=0).astype(complex)
        received_per_watt = float(np.median(received_power(sc, q0, unit_beam)))  # W per W
        target = sc.harvester.start_received_power()  # W
        trace = target / received_per_watt if received_per_watt > 0 else 0.0
        trace = min(trace, sc.p_max / (1.0 + sc.kappa))
        x_scale = start_scales(sc)[1]
        x0 = self.nlp.default_x0(sc, q0, trace_x=trace / x_scale, power=self.options.start_power)
        return self.ipopt(x0, max_iter=cap, info={"start": name,
                                                  "start_strategy": "turning point"})

    def fixed_stage(self, q0: np.ndarray, name: str) -> Solution:
        """Fallback start: the fixed-trajectory NLP on q0, then the joint NLP from its primal
        point (slots without a beam get ``options.start_jitter``, as V = 0 is a degenerate
        point of X = V V^H); from the default start on q0 if the fixed stage fails."""
        fixed_nlp = self._nlp(True)
        fixed = self.ipopt(self.default_x0(fixed_nlp, q0), nlp=fixed_nlp,
                           q_fixed=np.asarray(q0, float), info={"start": "default"})
        info = {"start": name, "start_strategy": "fixed_stage",
                "fixed_stage_status": fixed.solver_status,
                "fixed_stage_iterations": fixed.iterations}
        if fixed.ok:
            x0 = self.nlp.encode_solution(self.scenario, fixed, q=q0,
                                          jitter=self.options.start_jitter * self.power_scale)
        else:
            x0 = self.default_x0(self.nlp, q0)
        return self.ipopt(x0, info=info)

    def warm(self, previous: Solution) -> Solution:
        """A warm start from a previous result (any mode or design; possibly loaded from
        JSON). In joint mode, a warm start that does not succeed is followed by the default
        cold start, and the better result is returned."""
        x0, lam_x0, lam_g0 = self.warm_vectors(previous)
        warm = self.ipopt(x0, lam_x0=lam_x0, lam_g0=lam_g0, info={"start": "warm_start"})
        if warm.status == "success" or self.q_fixed is not None:
            return warm
        # A failed warm start (e.g. a far neighbour in a sweep) must not lose the point.
        cold = self.start(straight_line(self.scenario), "default")
        cold = cold.replace(info={**cold.info, "warm_start_status": warm.solver_status})
        return better(warm, cold)

    def warm_vectors(self, warm: Solution):
        """(x0, lam_x0, lam_g0) of the run's NLP from a previous solution (same or other
        mode); multipliers only for the same design and layout (else None, None)."""
        nlp, scenario = self.nlp, self.scenario
        K, M, N = nlp.K, nlp.M, nlp.N
        if np.shape(warm.P) != (N, K) or np.shape(warm.X) != (N, M, M):
            raise ValueError(f"warm start has P {np.shape(warm.P)} and X {np.shape(warm.X)}, "
                             f"but the problem has (K, M, N) = {(K, M, N)}: P must be "
                             f"{(N, K)}, X {(N, M, M)}")
        info = warm.info or {}
        x, lam_x, lam_g = info.get("nlp_x"), info.get("nlp_lam_x"), info.get("nlp_lam_g")
        src_fixed = bool(info.get("fixed_trajectory", False))
        jitter = self.options.warm_jitter * self.power_scale

        def decision_only():
            return nlp.encode_solution(scenario, warm, q=self.q_fixed, jitter=jitter), None, None

        scales = nlp_scales(scenario)
        if x is None or lam_x is None or lam_g is None or warm.design != nlp.design or (
                info.get("nlp_scales", [1.0, 1.0]) != [scales.power, scales.beam]):
            return decision_only()
        x, lam_x, lam_g = (np.asarray(v, float) for v in (x, lam_x, lam_g))
        form = nlp.formulation
        src = Layout(N, src_fixed, form.blocks, form.states, form.outputs)
        if x.size != src.nx or lam_g.size != src.ng:
            return decision_only()  # e.g. a result of another factor of X: its decision only
        if src_fixed == nlp.fixed_trajectory:
            return x, lam_x, lam_g
        nq = 2 * N
        if src_fixed:  # fixed -> joint: insert q, zero multipliers of q and of the speed rows
            q = np.asarray(warm.q, float).T.reshape(-1, order="F")
            return (np.concatenate([q, x]), np.concatenate([np.zeros(nq), lam_x]),
                    np.concatenate([lam_g, np.zeros(N + 1)]))
        return x[nq:], lam_x[nq:], lam_g[: lam_g.size - (N + 1)]  # joint -> fixed

    # ------------------------------------------------------------- the call
    def finish(self, best: Solution, **info: Any) -> Solution:
        """``best`` with the costs of every IPOPT run of the call (module docstring)."""
        return best.replace(iterations=sum(r["iterations"] for r in self.runs),
                            solve_time=sum(r["solve_time"] for r in self.runs),
                            info={**best.info, **info, "runs": list(self.runs)})

    def solve(self, warm_start: Solution | None = None, q0: np.ndarray | None = None
              ) -> Solution:
        """The whole call (module docstring): the check, then the warm start or the starts."""
        if self.infeasible:
            return _not_started(self.scenario, self.method, self.design, self.q_fixed)
        if warm_start is not None:
            return self.finish(self.warm(warm_start))
        if self.q_fixed is not None:
            return self.finish(self.ipopt(self.default_x0(self.nlp, self.q_fixed),
                                          info={"start": "default"}))
        default = straight_line(self.scenario) if q0 is None else np.asarray(q0, float)
        best = self.start(default, "default" if q0 is None else "q0")
        if self.options.starts > 1:
            rng = np.random.default_rng(self.options.seed)
            for i in range(1, self.options.starts):
                best = better(best, self.start(random_trajectory(self.scenario, rng),
                                               f"random_{i}"))
        if (not best.ok and best.max_violation <= TOUR_FALLBACK_NEAR_MISS
                and self.scenario.propulsion.hover_power(self.scenario) > 0):
            best = self.tour_starts(best)
        return self.finish(best, starts=self.options.starts)

    def tour_starts(self, best: Solution) -> Solution:
        """Fallback of a UAV that pays for hovering when no start found a verified point but
        one came near (:data:`TOUR_FALLBACK_NEAR_MISS`):
        fly-hover trajectories (hover above the devices in the shortest tour orders,
        :func:`~casadi_uav.trajectories.tour_hover_points`) as q0 of further starts, at most
        :data:`TOUR_FALLBACK_STARTS`, until one succeeds; the better result is kept
        (:func:`better`; a converged one also when a verified point before it is lower by
        at most :data:`SAME_OPTIMUM`, relative: the same optimum).

        Measured on the realistic preset, fixed durations, seed 3 at 1.25 Gbit: the default
        start ends "failed" (0.04 % of a device's bits short after 6150 iterations); the
        "cycle" layout of the shortest tour ends "success" at 94406.33 J."""
        orders = tour_orders(self.scenario, TOUR_FALLBACK_STARTS)
        tours = [(order, layout) for order in orders for layout in TOUR_LAYOUTS]
        for order, layout in tours[:TOUR_FALLBACK_STARTS]:
            name = f"tour {layout} {''.join(map(str, order))}"
            q0 = project_speed(self.scenario, tour_hover_points(self.scenario, order, layout))
            sol = self.start(q0, name)
            if sol.status == "success":
                # a converged result over a non-converged point at the same optimum
                # (measured: 1.5e-11 lower, relative, "feasible" beside "success")
                if best.ok and best.energy < sol.energy * (1.0 - SAME_OPTIMUM):
                    return best
                return sol
            best = better(best, sol)
        return best


# --------------------------------------------------------------------------- public API
def solve_joint(scenario: Scenario, options: JointOptions | dict | None = None, *,
                warm_start: Solution | None = None, q0: np.ndarray | None = None,
                **option_fields: Any) -> Solution:
    """Solve problem (14) jointly in (q, P, X) with IPOPT: the paper's full-duplex design.

    Parameters
    ----------
    scenario : Scenario
    options : JointOptions or dict, optional
        Solver settings (:class:`casadi_uav.options.JointOptions`; default: its defaults).
    warm_start : Solution, optional
        Previous result (any mode or design, possibly loaded from JSON): its primal and dual
        vectors start IPOPT in warm-start mode (its decision only for another design). Ignores
        ``starts`` and ``q0``. If the warm start does not succeed, the default cold start runs
        too and the better result is returned.
    q0 : ndarray, shape (N, 2), optional
        Initial trajectory of the default start, m (default: the straight line q_ui -> q_uf).
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``
        (e.g. ``starts=4``, ``ipopt_options={"max_iter": 100}``).

    Returns
    -------
    Solution
        Method ``"joint"``; ``info["start"]`` names the start that won, ``info["runs"]`` every
        IPOPT run (``iterations`` and ``solve_time`` are their totals).
    """
    options = JointOptions.coerce(options, **option_fields)
    if scenario.free_durations:  # durations as decisions (docs/formulation.md, 7.5)
        return _solve_free(scenario, options, "full-duplex", warm_start, q0)
    return JointRun(scenario, options, DESIGNS["full-duplex"], "joint").solve(warm_start, q0)


def solve_joint_hd(scenario: Scenario, options: JointOptions | dict | None = None, *,
                   warm_start: Solution | None = None, q0: np.ndarray | None = None,
                   **option_fields: Any) -> Solution:
    """Solve the half-duplex design jointly in (q, alpha, P, X) with IPOPT.

    Each slot is split into a WPT part alpha[n] T/N (beam X[n], no uploads) and an upload
    part (1 - alpha[n]) T/N (powers P[n], the UAV silent); docs/formulation.md, section 7.1.
    Same starts, multi-start and warm starts as :func:`solve_joint`.

    Parameters
    ----------
    scenario : Scenario
    options : JointOptions or dict, optional
    warm_start : Solution, optional
        A previous result; one of another design gives its P, X (and a hybrid one its
        charging fraction a_w + a_s as alpha; a full-duplex one alpha = 0.5).
    q0 : ndarray, shape (N, 2), optional
        Initial trajectory of the default start, m.
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
        Method ``"joint-hd"``, with ``alpha`` (N,).
    """
    options = JointOptions.coerce(options, **option_fields)
    if scenario.free_durations:  # durations as decisions (docs/formulation.md, 7.5)
        return _solve_free(scenario, options, "half-duplex", warm_start, q0)
    return JointRun(scenario, options, DESIGNS["half-duplex"], "joint-hd").solve(warm_start,
                                                                           q0)


def _solve_free(scenario: Scenario, options: JointOptions, design: str,
                warm_start: Solution | None, q0: np.ndarray | None) -> Solution:
    """A design's solve with free durations: the battery bound (the one certificate there),
    then :func:`~casadi_uav.joint.durations.solve_free_durations` with this design's fixed
    solve (warm start and q0 go to it)."""
    method = DESIGN_METHODS[design]
    if certified_infeasible(scenario):
        return _not_started(scenario, method, DESIGNS[design])

    def fixed_solve(fixed: Scenario) -> Solution:
        return JointRun(fixed, options, DESIGNS[design], method).solve(warm_start, q0)

    return solve_free_durations(scenario, fixed_solve, options, method=method, design=design)


def solve_joint_hybrid(scenario: Scenario, options: JointOptions | dict | None = None, *,
                       warm_start: Solution | None = None, q0: np.ndarray | None = None,
                       designs: dict[str, Solution] | None = None,
                       **option_fields: Any) -> Solution:
    """Solve the hybrid design: every slot chooses its WPT-only, simultaneous and upload-only
    fractions (docs/formulation.md, section 7.1).

    Full duplex and half duplex are special cases of the hybrid, so it starts from the better
    of the two (:func:`solve_joint`, :func:`solve_joint_hd` with the same options, or the
    results given in ``designs``) and returns the better of its own IPOPT result and that
    start as a hybrid decision: it never ends above min(joint, joint-hd).

    Parameters
    ----------
    scenario : Scenario
    options : JointOptions or dict, optional
    warm_start : Solution, optional
        A previous result: the hybrid NLP starts from it (warm with its multipliers when it is
        a hybrid result) instead of from the two designs.
    q0 : ndarray, shape (N, 2), optional
        Initial trajectory of the two designs' default starts, m.
    designs : dict, optional
        Results already computed on this scenario, ``{"joint": ..., "joint-hd": ...}``
        (their costs are then not counted again).
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
        Method ``"joint-hybrid"``, with ``fractions`` (N, 3); ``info["hybrid_start"]`` names
        the design it started from, ``info["designs"]`` the energies of both.
    """
    options = JointOptions.coerce(options, **option_fields)
    run = JointRun(scenario, options, DESIGNS["hybrid"], "joint-hybrid")
    if run.infeasible:
        return _not_started(scenario, run.method, run.design)
    if warm_start is not None:
        return run.finish(run.warm(warm_start))
    given = dict(designs or {})
    for method, solve in (("joint", solve_joint), ("joint-hd", solve_joint_hd)):
        if method not in given:
            given[method] = solve(scenario, options, q0=q0)
            run.runs.extend(given[method].info.get("runs", []))
        elif given[method].scenario is not scenario and not given[method].scenario.equals(
                scenario):
            raise ValueError(f"designs[{method!r}] is a result of another scenario")
    start = better(given["joint"], given["joint-hd"])
    as_hybrid = Solution(scenario=scenario, method=run.method, q=start.q, P=start.P,
                         X=start.X, fractions=start.slot_fractions, converged=False,
                         solver_status=f"start from {start.method}",
                         info={"start": start.method})
    x0 = run.nlp.encode_solution(scenario, start,
                                 jitter=options.start_jitter * run.power_scale)
    sol = run.ipopt(x0, info={"start": start.method, "start_strategy": "design"})
    if sol.status == "success" and sol.energy <= as_hybrid.energy * (1 + SAME_OPTIMUM):
        best = sol
    else:
        best = better(as_hybrid, sol)
    return run.finish(best, hybrid_start=start.method,
                      designs={m: {"energy": s.energy, "status": s.status}
                               for m, s in given.items()})


def solve_fixed_trajectory(scenario: Scenario, q: np.ndarray,
                           options: JointOptions | dict | None = None, *,
                           warm_start: Solution | None = None, method: str = "fixed_trajectory",
                           design: Design | str = "full-duplex", **option_fields: Any
                           ) -> Solution:
    """Optimal P and X of problem (14) for a given trajectory q (fixed-trajectory mode).

    Parameters
    ----------
    scenario : Scenario
    q : ndarray, shape (N, 2)
        Hover points, m (must satisfy the speed limit (14d) for a feasible result).
    options : JointOptions or dict, optional
        Only ``ipopt_options``, ``factor`` and the start settings apply.
    warm_start : Solution, optional
        Previous result (same trajectory preferred) for a warm start.
    method : str
        Name stored in the returned :class:`Solution`.
    design : Design or str
        The duplex design (:data:`casadi_uav.model.DESIGNS`; its name is accepted).
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
    """
    options = JointOptions.coerce(options, **option_fields)
    return JointRun(scenario, options, design, method, q_fixed=q).solve(warm_start)


def solve_benchmark(scenario: Scenario, name: str, options: JointOptions | dict | None = None,
                    **option_fields: Any) -> Solution:
    """Energy of a benchmark trajectory of Section V with optimal P and X.

    Parameters
    ----------
    scenario : Scenario
    name : {"benchmark1", "benchmark2"}
        Benchmark 1 hovers at the centre [0, 0]; benchmark 2 visits N evenly spaced points
        from [-0.7778, 0] to [0.7778, 0] (:mod:`casadi_uav.trajectories`).
    options : JointOptions or dict, optional
        Only ``ipopt_options``, ``factor`` and the start settings apply.
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
        Method ``name``; the fixed-trajectory optimum on that trajectory.
    """
    if name not in BENCHMARKS:
        raise ValueError(f"unknown benchmark {name!r}; use one of {BENCHMARKS}")
    return solve_fixed_trajectory(scenario, TRAJECTORIES[name](scenario), options,
                                  method=name, **option_fields)

