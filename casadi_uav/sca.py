"""The paper's two-loop SCA, Algorithm 1 (Section IV), with cvxpy + Clarabel.

Loop 1 (steps 3-5) solves the SDP (19) in (P, X, t, e) at a fixed trajectory; loop 2
(steps 6-8) solves the SOCP (24) in (q, r, f) at fixed (P, X); step 9 re-expands both at the
new point by equality (t_bar = SINR (9), e_bar = denominator of (9), r_bar = 1/(L^2 + d^2),
f_bar = L^2 + d^2); step 10 repeats until the relative change of the energy (14) is below
``tol``. The sub-problems are built once (:mod:`casadi_uav.sca_subproblems`) and re-solved by
updating cvxpy parameters.

Two variants:

* ``"paper"``: (18) and (23) as printed, inner expansion points from the solver's (t, e) and
  (r, f) (steps 4 and 7). Neither is a bound (docs/formulation.md, section 6, item 5), so
  iterates can be slightly infeasible; every iterate is judged by
  :func:`casadi_uav.model.evaluate` and the best FEASIBLE iterate is returned (status
  ``"failed"`` if there is none).
* ``"conservative"``: convex inner approximations (AM-GM bound of t e, tangent bound of 1/f,
  :mod:`casadi_uav.sca_subproblems`) re-expanded at the true values after every solve. The
  previous iterate is feasible for every sub-problem, so every iterate is feasible and the
  true energy never increases (up to the cone solver's accuracy).

Start (Sec. IV-C): the initial trajectory defaults to benchmark 2 (evenly spaced over the
device area, :func:`casadi_uav.trajectories.benchmark2`, speed-projected): it passes over the
devices, where path gains are high, and Fig. 1 puts the optimum between the two benchmarks.
The uniform SINR start with its feasibility problem is tried first; when it is infeasible
(docs/formulation.md, section 6, item 6) the phase-1 restriction
:class:`~casadi_uav.sca_subproblems.ScheduleRestriction`
(energy-ordered schedules, every solution truly feasible) is used; if every schedule fails at
every initial trajectory, the last resort is the fixed-trajectory optimum of the joint NLP
(:func:`casadi_uav.joint.solve_fixed_trajectory`, a local IPOPT solve), used only if
:func:`~casadi_uav.model.evaluate` accepts it. ``info["start"]`` records which ("uniform",
"phase1" or "phase1-nlp"). See :func:`solve_sca` for the exact order.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np

from .bounds import certified_infeasible
from .channel import channel_coefficients
from .joint import solve_fixed_trajectory
from .model import FEASIBILITY_TOL, evaluate, path_gain
from .options import ScaOptions
from .plugins import LINEAR_HARVEST, QUADRATIC_FLIGHT
from .sca_subproblems import (
    PowerBeamSDP,
    ScheduleRestriction,
    SubproblemResult,
    TrajectorySOCP,
    UniformStartFeasibility,
    fallback_options,
    interference_plus_noise,
)
from .scenario import Scenario
from .solution import Solution
from .trajectories import (
    benchmark1,
    benchmark2,
    project_speed,
    random_trajectory,
    straight_line,
)

__all__ = ["solve_sca", "solve_sca_fixed_trajectory", "VARIANTS", "OBJECTIVE_FLOOR"]

#: Supported variants of the surrogates of (16) and (21).
VARIANTS = ("paper", "conservative")
#: Denominator floor of the relative-change stopping rules (steps 5, 8, 10), J.
OBJECTIVE_FLOOR = 1e-6


def _relative_change_below(previous: float | None, current: float, tol: float) -> bool:
    """Stopping rule of steps 5, 8, 10: |current - previous| <= tol max(|previous|, floor)."""
    if previous is None or not np.isfinite(current):
        return False
    return abs(current - previous) <= tol * max(abs(previous), OBJECTIVE_FLOOR)


class _ScaRun:
    """State of one run: sub-problems (built once), history and the best feasible iterate."""

    def __init__(self, scenario: Scenario, variant: str, solver: str, verbose: bool,
                 with_trajectory: bool):
        if variant not in VARIANTS:
            raise ValueError(f"variant {variant!r} must be one of {VARIANTS}")
        self.scenario, self.variant, self.verbose = scenario, variant, verbose
        self.solver = solver
        start = time.perf_counter()
        self.coeffs = channel_coefficients(scenario)
        self.loop1 = PowerBeamSDP(scenario, self.coeffs, variant, solver)
        self.loop2 = TrajectorySOCP(scenario, solver) if with_trajectory else None
        self.build_time = time.perf_counter() - start
        self.history: list[dict] = []
        self.best: dict | None = None
        self.solves = 0

    # ----------------------------------------------------------------- bookkeeping
    def record(self, loop: int, outer: int, inner: int, result: SubproblemResult,
               point: tuple | None, stage: str = "") -> dict:
        """Append one conic solve to the history; evaluate its point; track the best."""
        self.solves += 1
        entry = {"outer": outer, "inner": inner, "loop": loop, "stage": stage,
                 "objective": result.objective, "energy": float("nan"),
                 "max_violation": float("nan"), "feasible": False,
                 "wall_time": result.wall_time, "compile_time": result.compile_time,
                 "solver_time": result.solver_time, "solver_status": result.status}
        if point is not None:
            q, P, X = point
            report = evaluate(self.scenario, q, P, X)
            entry.update(energy=report.energy, max_violation=report.max_violation,
                         worst_constraint=report.worst_constraint(),
                         feasible=bool(report.feasible(FEASIBILITY_TOL)))
            if entry["feasible"] and (self.best is None or report.energy <= self.best["energy"]):
                self.best = {"energy": report.energy, "q": np.array(q), "P": np.array(P),
                             "X": np.array(X), "index": len(self.history), "loop": loop}
        self.history.append(entry)
        if self.verbose:
            print(f"[sca-{self.variant}] outer {outer:2d} loop {loop} inner {inner:2d} "
                  f"{result.status:>18s} obj {result.objective:.8g} E {entry['energy']:.8g} "
                  f"viol {entry['max_violation']:.1e} {entry.get('worst_constraint', '')} "
                  f"({result.wall_time:.3f} s) {stage}")
        return entry

    def true_sinr_and_den(self, q: np.ndarray, P: np.ndarray, X: np.ndarray):
        """SINR (9) and its denominator at (q, P, X), both (N, K): step-9 equality updates."""
        den = interference_plus_noise(self.coeffs, X)
        sinr = np.maximum(P, 0.0) * path_gain(self.scenario, q) * self.coeffs.gain / den
        return sinr, den

    # ----------------------------------------------------------------- start (Sec. IV-C)
    def start(self, q: np.ndarray) -> dict | None:
        """Initial (P, X, t_bar, e_bar) at trajectory ``q``: uniform start, else phase 1."""
        sc = self.scenario
        r = path_gain(sc, q)
        uniform = UniformStartFeasibility(sc, self.coeffs, self.solver)
        res = uniform.solve(r)
        point = (q, np.maximum(res.values["P"], 0.0), res.values["X"]) if res.solved else None
        entry = self.record(0, 0, 0, res, point, stage="uniform")
        if entry["feasible"]:
            _, P, X = point
            if self.variant == "paper":  # as printed: t_bar = uniform t, e_bar from the solver
                t_bar, e_bar = res.values["t"], res.values["e"]
            else:  # conservative: expand at the true values, so the start is in (19)
                t_bar, e_bar = self.true_sinr_and_den(q, P, X)
            return {"start": "uniform", "P": P, "X": X, "t_bar": t_bar, "e_bar": e_bar,
                    "uniform_status": res.status}
        phase1 = ScheduleRestriction(sc, self.coeffs, self.solver)
        best = None
        for n_charge in range(1, sc.N + 1):
            res1 = phase1.solve(r, n_charge)
            point1 = (q, np.maximum(res1.values["P"], 0.0), res1.values["X"]) \
                if res1.solved else None
            e1 = self.record(0, 0, n_charge, res1, point1, stage=f"phase1 n_c={n_charge}")
            if e1["feasible"] and (best is None or e1["energy"] < best[0]):
                best = (e1["energy"], n_charge, point1)
        if best is None:
            return None
        _, n_charge, (_, P, X) = best
        t_bar, e_bar = self.true_sinr_and_den(q, P, X)
        return {"start": "phase1", "P": P, "X": X, "t_bar": t_bar, "e_bar": e_bar,
                "uniform_status": res.status, "phase1_charging_slots": n_charge}

    def nlp_start(self, q: np.ndarray) -> dict | None:
        """Last-resort start at ``q``: the fixed-trajectory optimum of the joint NLP.

        :func:`casadi_uav.joint.solve_fixed_trajectory` (IPOPT, a local solve of the
        non-convex problem (14) with q fixed).
        Used only if :func:`~casadi_uav.model.evaluate` finds it feasible (tol 1e-6); the
        expansion point is the true SINR and denominator of (9) there, as for phase 1.
        """
        start = time.perf_counter()
        nlp = solve_fixed_trajectory(self.scenario, q)
        result = SubproblemResult(status=f"nlp: {nlp.status} ({nlp.solver_status})",
                                  solved=True, objective=float(nlp.energy),
                                  wall_time=time.perf_counter() - start, values={})
        P, X = np.maximum(np.asarray(nlp.P, float), 0.0), np.asarray(nlp.X, complex)
        entry = self.record(0, 0, 0, result, (q, P, X), stage="phase1-nlp")
        if not entry["feasible"]:
            return None
        t_bar, e_bar = self.true_sinr_and_den(q, P, X)
        return {"start": "phase1-nlp", "P": P, "X": X, "t_bar": t_bar, "e_bar": e_bar,
                "uniform_status": "failed (see history, stage 'uniform')"}

    # ----------------------------------------------------------------- loop 1 (steps 3-5)
    def _accept(self, entry: dict) -> bool:
        """Conservative variant: accept an iterate only if ``evaluate`` finds it feasible.

        Its surrogates make every exact sub-problem solution feasible; an infeasible one can
        only come from the cone solver's inaccuracy ("AlmostSolved"), and accepting it would
        break the monotone descent, so the loop stops at the previous iterate instead. The
        paper variant accepts every solved iterate (as printed) and only the returned point is
        restricted to feasible iterates.
        """
        entry["accepted"] = self.variant == "paper" or entry["feasible"]
        return entry["accepted"]

    def _solve_accepted(self, subproblem, loop: int, outer: int, inner: int, make_point):
        """Solve; in the conservative variant retry a rejected (infeasible) iterate with the
        fallback settings. Returns (result, point, accepted)."""
        n_settings = 1 + (len(fallback_options(subproblem.options))
                          if self.variant == "conservative" else 0)
        for setting in range(n_settings):
            res = subproblem.solve(setting)
            point = make_point(res) if res.solved else None
            entry = self.record(loop, outer, inner, res, point)
            if res.solved and self._accept(entry):
                return res, point, True
            if not res.solved:
                break
        return res, point, False

    def _set_margins(self, subproblem, q, P, X) -> None:
        """Conservative: margins lowered to the current iterate's (``margins_for``); paper:
        the fixed margins R_k (1 + BITS_MARGIN) and ENERGY_MARGIN."""
        if self.variant == "paper":
            subproblem.set_margins()
            return
        report = evaluate(self.scenario, q, P, X)
        subproblem.set_margins(report.bits, report.stored_energy)

    def loop1_run(self, q, P, X, t_bar, e_bar, outer: int, max_inner: int, tol: float):
        """Steps 3-5: solve (19) repeatedly at trajectory q starting from (P, X).

        Returns (P, X, n_solves, accepted_any, converged).
        """
        self.loop1.set_trajectory(path_gain(self.scenario, q))
        previous, accepted_any, converged, count = None, False, False, 0
        for inner in range(1, max_inner + 1):
            self._set_margins(self.loop1, q, P, X)
            self.loop1.set_point(t_bar, e_bar)
            res, point, accepted = self._solve_accepted(
                self.loop1, 1, outer, inner,
                lambda res: (q, np.maximum(res.values["P"], 0.0), res.values["X"]))
            count += 1
            if not accepted:
                break
            accepted_any, P, X = True, point[1], point[2]
            if self.variant == "paper":  # step 4 as printed
                t_bar, e_bar = res.values["t"], res.values["e"]
            else:  # conservative: true SINR and denominator (tight, keeps the iterate feasible)
                t_bar, e_bar = self.true_sinr_and_den(q, P, X)
            if _relative_change_below(previous, res.objective, tol):
                converged = True
                break
            previous = res.objective
        return P, X, count, accepted_any, converged

    def loop2_run(self, q, P, X, outer: int, max_inner: int, tol: float):
        """Steps 6-8: solve (24) repeatedly at fixed (P, X) starting from q.

        Returns (q, n_solves, accepted_any, converged).
        """
        sc = self.scenario
        self.loop2.set_powers(self.coeffs, P, X)
        f_bar = 1.0 / path_gain(sc, q)  # L^2 + d^2
        r_bar = 1.0 / f_bar
        previous, accepted_any, converged, count = None, False, False, 0
        for inner in range(1, max_inner + 1):
            self._set_margins(self.loop2, q, P, X)
            self.loop2.set_point(r_bar, f_bar)
            res, point, accepted = self._solve_accepted(
                self.loop2, 2, outer, inner, lambda res: (res.values["q"], P, X))
            count += 1
            if not accepted:
                break
            accepted_any, q = True, res.values["q"]
            if self.variant == "paper":  # step 7 as printed
                r_bar, f_bar = res.values["r"], res.values["f"]
            else:  # conservative: tangent of 1/f at the true f
                f_bar = 1.0 / path_gain(sc, q)
                r_bar = 1.0 / f_bar
            if _relative_change_below(previous, res.objective, tol):
                converged = True
                break
            previous = res.objective
        return q, count, accepted_any, converged

    # ----------------------------------------------------------------- result
    def solution(self, q_fallback, info: dict, converged: bool, solver_status: str,
                 total_time: float) -> Solution:
        """Wrap the best feasible iterate (or the last point, as a failure) in a Solution."""
        sc = self.scenario
        info.update(variant=self.variant, history=self.history, solver=self.solver,
                    converged=converged)
        if self.best is not None:
            q, P, X = self.best["q"], self.best["P"], self.best["X"]
            info["best_index"] = self.best["index"]
            from_sca = self.best["loop"] in (1, 2)
            converged = converged and from_sca
            if not from_sca:
                solver_status += "; no SCA iterate was feasible, returning the start point"
        else:
            q = q_fallback
            P, X = np.zeros((sc.N, sc.K)), np.zeros((sc.N, sc.M, sc.M), complex)
            info["best_index"] = None
            converged = False
        return Solution(scenario=sc, method=f"sca-{self.variant}", q=q, P=P, X=X,
                        converged=converged, solver_status=solver_status, iterations=self.solves,
                        build_time=self.build_time,
                        solve_time=max(total_time - self.build_time, 0.0), info=info)


def _default_trajectories(scenario: Scenario) -> list[tuple[str, np.ndarray]]:
    """Initial trajectories tried in order when ``q0`` is not given (benchmark 2 first)."""
    return [("benchmark2", project_speed(scenario, benchmark2(scenario))),
            ("straight", straight_line(scenario)),
            ("benchmark1", project_speed(scenario, benchmark1(scenario)))]


def _check_q(scenario: Scenario, q) -> np.ndarray:
    q = np.array(q, dtype=float)
    if q.shape != (scenario.N, 2) or not np.all(np.isfinite(q)):
        raise ValueError(f"trajectory must be a finite array of shape ({scenario.N}, 2), "
                         f"got shape {q.shape}")
    return q


def _check_harvester(scenario: Scenario) -> None:
    """The SCA's surrogates are linear in the harvested power and its trajectory SOCP (24) is
    built on the quadratic propulsion (12): only models with those capabilities
    (:mod:`casadi_uav.plugins`)."""
    if LINEAR_HARVEST not in scenario.harvester.capabilities:
        raise ValueError(f"the SCA needs a harvester linear in the received power (its "
                         f"surrogates are linear in the harvest); this scenario's harvester "
                         f"'{scenario.harvester.model}' is not: use a joint NLP method")
    if QUADRATIC_FLIGHT not in scenario.propulsion.capabilities:
        raise ValueError(f"the SCA needs the quadratic flight energy of (12) (its trajectory "
                         f"SOCP (24) is built on it); this scenario's propulsion "
                         f"'{scenario.propulsion.model}' does not have it: use a joint NLP "
                         "method")


def _not_started(scenario: Scenario, variant: str, q: np.ndarray) -> Solution:
    """A certified-infeasible scenario: the SCA is not started (status "infeasible")."""
    N, K, M = scenario.N, scenario.K, scenario.M
    return Solution(scenario=scenario, method=f"sca-{variant}", q=q, P=np.zeros((N, K)),
                    X=np.zeros((N, M, M), complex),
                    solver_status="not started: certified infeasible",
                    info={"variant": variant})


def _start_or_infeasible(run: _ScaRun, candidates, info: dict):
    """Try the start at each candidate trajectory; return (name, q, start) or None.

    Order: uniform, else phase 1 (n_c = 1..N) at each candidate in turn; only when all of
    these fail, the last resort :meth:`_ScaRun.nlp_start` at each candidate in turn.
    """
    for name, q in candidates:
        start = run.start(q)
        if start is not None:
            return name, q, start
        info.setdefault("start_failures", []).append(name)
    for name, q in candidates:
        start = run.nlp_start(q)
        if start is not None:
            return name, q, start
        info.setdefault("start_failures", []).append(f"{name} (phase1-nlp)")
    return None


def solve_sca(scenario: Scenario, options: ScaOptions | dict | None = None, *,
              variant: str = "paper", q0=None, **option_fields) -> Solution:
    """Solve problem (14) with the two-loop SCA of Algorithm 1.

    Starts (Sec. IV-C; docs/formulation.md, section 3.4), tried in this order until one is
    accepted by :func:`~casadi_uav.model.evaluate` (tol 1e-6):

    1. at each initial trajectory in turn (``q0`` if given, else benchmark 2, the straight
       line, benchmark 1, all speed-projected): the uniform SINR start (the second "(24)"),
       else the phase-1 restriction :class:`~casadi_uav.sca_subproblems.ScheduleRestriction`
       for n_c = 1..N (the feasible schedule of least energy is used); ``info["start"]`` is
       ``"uniform"`` or ``"phase1"``;
    2. only if every one of these fails at every initial trajectory: the fixed-trajectory
       optimum of the joint NLP (:func:`casadi_uav.joint.solve_fixed_trajectory`) at each
       initial trajectory in turn, used only if the evaluator accepts it;
       ``info["start"] == "phase1-nlp"``.

    No start is *guaranteed* to be found for a feasible scenario: problem (14) is non-convex
    at a fixed trajectory, phase 1 is a convex restriction and the last resort is a local NLP
    solve. Scenarios that are provably infeasible are caught by the certified bounds of
    :mod:`casadi_uav.bounds` (before any solve, and again by the verdict of every result).

    Deviation from the printed problems (19)/(24) in the ``"paper"`` variant: the sub-problems
    demand R_k (1 + 1e-7) bits (``BITS_MARGIN``) and a stored energy (14b) of at least 1e-6 J
    (``ENERGY_MARGIN``) instead of R_k and 0, because Clarabel's accuracy (often
    "AlmostSolved", ~1e-7) would otherwise show up as violations at the evaluator's 1e-6
    tolerance. The conservative variant lowers these margins to the current iterate's values
    (:func:`~casadi_uav.sca_subproblems.margins_for`), never below R_k and 0.

    Parameters
    ----------
    scenario : Scenario
    options : ScaOptions or dict, optional
        Loop caps, tolerance, conic solver, starts (:class:`casadi_uav.options.ScaOptions`;
        default: its defaults). ``starts`` runs the default (or ``q0``) trajectory first,
        then ``starts - 1`` runs from :func:`~casadi_uav.trajectories.random_trajectory`
        with ``numpy.random.default_rng(seed)``; the best feasible result is returned.
    variant : {"paper", "conservative"}
        Surrogates of (16) and (21): as printed ((18), (23)) or conservative inner bounds
        (module docstring).
    q0 : array, shape (N, 2), optional
        Initial hover points q^(0) of the first start, m. Default: benchmark 2
        (speed-projected), then the straight line and benchmark 1 if no start is found there.
        A given ``q0`` is used as is (it should satisfy (14d)).
    **option_fields
        Fields of :class:`~casadi_uav.options.ScaOptions` overriding ``options`` (e.g.
        ``max_outer=5``).

    Returns
    -------
    Solution
        Method ``"sca-paper"`` or ``"sca-conservative"``: the best feasible iterate (by
        :func:`~casadi_uav.model.evaluate`) of the best start. ``iterations`` = total conic
        solves of that start (start included). ``info``: ``start``
        ("uniform"/"phase1"/"phase1-nlp"), ``initial_trajectory``, ``history`` (one dict per
        solve: outer, inner, loop (0 = start, 1, 2), stage, objective (J), energy (J,
        evaluate), max_violation, worst_constraint, feasible, accepted (used as the next
        expansion point), wall_time (s), solver_status), ``outer_iterations``,
        ``inner_iterations`` (per outer: {"loop1": n, "loop2": n}), ``outer_energies`` /
        ``outer_feasible`` (true energy / feasibility after each complete outer loop; Fig. 3),
        ``converged``, ``best_index`` (history index returned), ``starts`` (one dict per
        start: initial_trajectory, start, status, energy (J), feasible) and ``best_start``
        (index into ``starts``).
        Status ``"failed"`` if no start was found or no iterate is feasible, and also when a
        numerical library raised during a run (the reason in ``info["error"]`` and
        ``solver_status``; e.g. cvxpy refusing data, never an exception to the caller);
        either becomes ``"infeasible"`` (with ``info["diagnosis"]``) when the certified
        bound of :mod:`casadi_uav.bounds` proves the scenario infeasible. ``"success"``
        means the stopping rule of step 10 held; ``"feasible"`` that the run stopped at
        ``max_outer`` (``solver_status`` says which).
    """
    options = ScaOptions.coerce(options, **option_fields)
    _check_harvester(scenario)
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} must be one of {VARIANTS}")
    if certified_infeasible(scenario):
        # Proved infeasible without any solve: don't start the SCA at all.
        return _not_started(scenario, variant, straight_line(scenario))
    candidate_lists = [[("q0", _check_q(scenario, q0))] if q0 is not None
                       else _default_trajectories(scenario)]
    rng = np.random.default_rng(options.seed)
    for index in range(1, options.starts):
        candidate_lists.append([(f"random{index}", random_trajectory(scenario, rng))])
    results = [_guarded(_solve_sca_once, scenario, variant, candidates[0][1], scenario,
                        variant, candidates, options) for candidates in candidate_lists]
    summaries = [{"initial_trajectory": sol.info.get("initial_trajectory",
                                                     candidates[0][0]),
                  "start": sol.info.get("start"), "status": sol.status,
                  "energy": float(sol.energy), "feasible": bool(sol.feasible)}
                 for sol, candidates in zip(results, candidate_lists, strict=True)]
    feasible = [i for i, sol in enumerate(results) if sol.feasible]
    best = min(feasible, key=lambda i: results[i].energy) if feasible else 0
    chosen = results[best]
    return chosen.replace(info={**chosen.info, "starts": summaries, "best_start": best})


#: Errors of the numerical libraries that end a run as status "failed" (reason in
#: ``info["error"]``) instead of escaping: e.g. cvxpy refusing a parameter value or data it
#: cannot use, a linear-algebra failure, an overflow.
_RUN_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError, cp.error.SolverError)


def _guarded(run, scenario: Scenario, variant: str, q: np.ndarray, *args) -> Solution:
    """``run(*args)``, or a ``failed`` Solution at ``q`` naming the error in ``info``."""
    started = time.perf_counter()
    try:
        return run(*args)
    except _RUN_ERRORS as exc:
        N, K, M = scenario.N, scenario.K, scenario.M
        reason = f"{type(exc).__name__}: {exc}"
        return Solution(scenario=scenario, method=f"sca-{variant}", q=q,
                        P=np.zeros((N, K)), X=np.zeros((N, M, M), complex),
                        solver_status=f"error: {reason}",
                        solve_time=time.perf_counter() - started,
                        info={"variant": variant, "error": reason, "start": None,
                              "history": [], "outer_iterations": 0, "inner_iterations": []})


def _solve_sca_once(scenario: Scenario, variant: str, candidates,
                    options: ScaOptions) -> Solution:
    """One SCA run (start, then outer loops) from the first candidate that yields a start."""
    wall_start = time.perf_counter()
    max_outer, max_inner, tol = options.max_outer, options.max_inner, options.tol
    run = _ScaRun(scenario, variant, options.solver, options.verbose, with_trajectory=True)
    info: dict = {"mode": "joint"}
    started = _start_or_infeasible(run, candidates, info)
    if started is None:
        info.update(start=None, start_diagnosis="neither the uniform start, nor any phase-1 "
                    "schedule, nor the NLP last resort is feasible at the initial "
                    "trajectories " + ", ".join(info["start_failures"]),
                    variant=variant, history=run.history, outer_iterations=0,
                    inner_iterations=[])
        sc = scenario
        # No start is not a proof: "infeasible" only when the certified bound says so.
        return Solution(
            scenario=sc, method=f"sca-{variant}", q=candidates[0][1],
            P=np.zeros((sc.N, sc.K)), X=np.zeros((sc.N, sc.M, sc.M), complex),
            solver_status="no feasible start", iterations=run.solves,
            build_time=run.build_time,
            solve_time=time.perf_counter() - wall_start - run.build_time, info=info)
    name, q, start = started
    info.update(start=start["start"], initial_trajectory=name,
                uniform_status=start["uniform_status"])
    if "phase1_charging_slots" in start:
        info["phase1_charging_slots"] = start["phase1_charging_slots"]
    t_bar, e_bar = start["t_bar"], start["e_bar"]
    inner_counts, outer_energies, outer_feasible = [], [], []
    previous_energy, converged, status_text = None, False, "max_outer reached"
    P, X = start["P"], start["X"]
    for outer in range(1, max_outer + 1):
        P, X, n1, ok1, _ = run.loop1_run(q, P, X, t_bar, e_bar, outer, max_inner, tol)
        q_new, n2, ok2, _ = run.loop2_run(q, P, X, outer, max_inner, tol)
        inner_counts.append({"loop1": n1, "loop2": n2})
        if not (ok1 or ok2):
            status_text = f"no sub-problem iterate accepted in outer loop {outer}"
            break
        q = q_new
        report = evaluate(scenario, q, P, X)
        outer_energies.append(report.energy)
        outer_feasible.append(bool(report.feasible(FEASIBILITY_TOL)))
        t_bar, e_bar = run.true_sinr_and_den(q, P, X)  # step 9 (equality updates)
        if _relative_change_below(previous_energy, report.energy, tol):  # step 10
            converged, status_text = True, f"converged after {outer} outer loops"
            break
        previous_energy = report.energy
    info.update(outer_iterations=len(inner_counts), inner_iterations=inner_counts,
                outer_energies=outer_energies, outer_feasible=outer_feasible)
    return run.solution(q, info, converged, status_text, time.perf_counter() - wall_start)


def solve_sca_fixed_trajectory(scenario: Scenario, q, options: ScaOptions | dict | None = None,
                               *, variant: str = "paper", **option_fields) -> Solution:
    """Loop 1 of Algorithm 1 only: minimise the WPT energy at a fixed trajectory (SDP (19)).

    Same starts (uniform, else phase 1, else the NLP last resort "phase1-nlp") and stopping
    rule (step 5) as :func:`solve_sca`.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Fixed hover points, m.
    options : ScaOptions or dict, optional
        ``max_inner`` (cap on solves of (19)), ``tol`` (step 5), ``solver``, ``verbose``
        apply.
    variant : {"paper", "conservative"}
    **option_fields
        Fields of :class:`~casadi_uav.options.ScaOptions` overriding ``options``.

    Returns
    -------
    Solution
        Method ``"sca-paper"`` / ``"sca-conservative"`` with ``info["mode"] ==
        "fixed-trajectory"``; ``info`` as in :func:`solve_sca` (one outer loop, no loop 2).
    """
    options = ScaOptions.coerce(options, **option_fields)
    _check_harvester(scenario)
    q = _check_q(scenario, q)
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} must be one of {VARIANTS}")
    return _guarded(_solve_fixed_once, scenario, variant, q, scenario, q, options, variant)


def _solve_fixed_once(scenario: Scenario, q: np.ndarray, options: ScaOptions,
                      variant: str) -> Solution:
    """Loop 1 at a fixed trajectory (:func:`solve_sca_fixed_trajectory`)."""
    max_inner, tol = options.max_inner, options.tol
    wall_start = time.perf_counter()
    run = _ScaRun(scenario, variant, options.solver, options.verbose, with_trajectory=False)
    info: dict = {"mode": "fixed-trajectory"}
    start = run.start(q)
    if start is None:
        start = run.nlp_start(q)  # last resort, as in solve_sca
    if start is None:
        sc = scenario
        info.update(start=None, variant=variant, history=run.history, outer_iterations=0,
                    inner_iterations=[], start_diagnosis="neither the uniform start nor any "
                    "phase-1 schedule nor the NLP last resort is feasible at this trajectory")
        return Solution(
            scenario=sc, method=f"sca-{variant}", q=q, P=np.zeros((sc.N, sc.K)),
            X=np.zeros((sc.N, sc.M, sc.M), complex),
            solver_status="no feasible start", iterations=run.solves,
            build_time=run.build_time,
            solve_time=time.perf_counter() - wall_start - run.build_time, info=info)
    info.update(start=start["start"], initial_trajectory="fixed",
                uniform_status=start["uniform_status"])
    _, _, n1, ok1, converged = run.loop1_run(q, start["P"], start["X"], start["t_bar"],
                                             start["e_bar"], 1, max_inner, tol)
    info.update(outer_iterations=1, inner_iterations=[{"loop1": n1, "loop2": 0}])
    text = ("converged" if converged else
            "max_inner reached" if ok1 else "no iterate of (19) accepted")
    return run.solution(q, info, converged, text, time.perf_counter() - wall_start)
