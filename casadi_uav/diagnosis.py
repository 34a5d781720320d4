"""Why is a scenario of problem (14) infeasible, and what would make it feasible?

Three kinds of numbers, kept apart on purpose (docs/formulation.md, section 5):

* CERTIFIED (proved, no solver; :mod:`casadi_uav.bounds`): a bound on the bits every device
  can upload at ANY point the evaluator accepts; a bound below R_k proves (14) infeasible;
* VERIFIED (a solver found a point, :func:`casadi_uav.evaluate` accepted it): the common
  max-min fraction of R reached (:func:`achievable_fraction`), and the smallest P_max / T
  found to work (:func:`min_feasible_value`). Achievable values: lower bounds on what is
  possible;
* neither: a solver failure at some value proves nothing; it only steers the bisections.

:func:`diagnose` runs all three; :func:`explain_failure` attaches a diagnosis to a failed
result (for command lines and examples). Every result that is not feasible already carries
the certified part (:class:`casadi_uav.Solution`).

Time: the solver-based steps run under a budget of solver calls and, optionally, of wall time
(``time_budget``, s): once it is spent the searches stop with what they verified, and every
solve of the default solver is capped to the time left (IPOPT ``max_wall_time``). A capped or
stopped search only makes the verified numbers conservative. The certified lower bounds on
P_max and T are searched within the accepted range of the field
(:data:`casadi_uav.scenario.SCALAR_RANGES`): when even the top of the range is proved
infeasible the message says that no accepted value helps, never a search cap as a
requirement.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from .bounds import (
    Diagnosis,
    balance_fraction_upper,
    battery_short,
    certified_bits_upper,
    certified_diagnosis,
    certified_energy_lower,
    certified_lower_bound,
    diagnosis_message,
    energy_balance_fields,
    trajectory_possible,
)
from .bounds import (
    _short_devices as short_devices,
)
from .joint import solve_joint, solve_joint_hd, solve_joint_hybrid
from .joint.run import DESIGN_METHODS
from .model import FEASIBILITY_TOL, Design, as_design, uploaded_bits
from .options import JointOptions
from .scenario import SCALAR_RANGES, Scenario, accepted_range
from .solution import Solution

__all__ = ["Diagnosis", "diagnose", "achievable_fraction", "min_feasible_value", "explain_failure"]

#: Default cap on solver calls of the max-min fraction bisection (:func:`achievable_fraction`).
DEFAULT_BUDGET_SOLVES = 8
#: Default cap on solver calls of each of the P_max and T searches (:func:`min_feasible_value`).
DEFAULT_SEARCH_SOLVES = 6
#: IPOPT overrides of the default solver of the searches: a cap of 800 iterations gave the
#: same numbers 2.7x faster than IPOPT's 3000 (docs/performance.md, "Diagnosis"). A capped
#: solver can only make verified numbers conservative.
DIAGNOSIS_IPOPT_OPTIONS = {"max_iter": 800}
#: Doublings tried above the start value before the P_max / T search gives up.
MAX_DOUBLINGS = 3
#: The solver searches for P_max / T are skipped when the certified lower bound exceeds the
#: current value by more than this factor (such values are numerically absurd).
MAX_SEARCH_FACTOR = 1e6
#: A search under a time budget starts no solve with less than this left, s.
MIN_SOLVE_SECONDS = 0.1

Solver = Callable[[Scenario], Solution]


# --------------------------------------------------------------------------- verified searches
@dataclass
class _Attempt:
    """One solver call of a search: what was changed, to which value, and the verdict."""

    what: str
    value: float
    status: str
    feasible: bool
    solution: Solution = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"what": self.what, "value": float(self.value), "status": self.status,
                "feasible": bool(self.feasible)}


#: The joint-NLP solver of each duplex design (the default solver of its diagnosis).
DESIGN_SOLVERS: dict[str, Callable[..., Solution]] = {
    "full-duplex": solve_joint, "half-duplex": solve_joint_hd, "hybrid": solve_joint_hybrid}


def _default_solver(design: Design | str = "full-duplex") -> Solver:
    """The design's joint-NLP solver with :data:`DIAGNOSIS_IPOPT_OPTIONS` (the default solver
    of the searches)."""
    solver = DESIGN_SOLVERS[as_design(design).name]

    def solve(scenario: Scenario) -> Solution:
        return solver(scenario, JointOptions(ipopt_options=DIAGNOSIS_IPOPT_OPTIONS))

    return solve


def _wall_cap(remaining: float) -> float:
    """IPOPT wall-time cap of one solve with ``remaining`` seconds left, s.

    A third of what is left (a solve of :func:`casadi_uav.joint.solve_joint` may run IPOPT
    up to three times: direct start, then the fixed-stage fallback), rounded down to a power
    of two so that few distinct solvers are built (the cap is part of the solver's options).
    """
    return 2.0 ** math.floor(math.log2(max(remaining / 3.0, 1.0 / 64.0)))


def _budget_solver(deadline: float, design: Design | str = "full-duplex") -> Solver:
    """The default solver with every IPOPT run capped to the time left before ``deadline``."""
    solver = DESIGN_SOLVERS[as_design(design).name]

    def solve(scenario: Scenario) -> Solution:
        cap = _wall_cap(deadline - time.monotonic())
        options = {**DIAGNOSIS_IPOPT_OPTIONS, "max_wall_time": cap}
        return solver(scenario, JointOptions(ipopt_options=options))

    return solve


class _Budget:
    """Solver calls and wall time left to the searches of one diagnosis, and its progress."""

    def __init__(self, seconds: float | None, bar: Any = None) -> None:
        self.deadline = None if seconds is None else time.monotonic() + float(seconds)
        self.bar = bar
        self.stopped = False  # set when the time ran out before a search was done

    def allows_solve(self) -> bool:
        if self.deadline is None or self.deadline - time.monotonic() >= MIN_SOLVE_SECONDS:
            return True
        self.stopped = True
        return False

    def record(self, attempt: _Attempt) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"{attempt.what} = {attempt.value:.4g}: "
                                     f"{'feasible' if attempt.feasible else attempt.status}",
                                     refresh=False)
            self.bar.update(1)


_NO_BUDGET = _Budget(None)


def _attempt(solve: Solver, scenario: Scenario, what: str, value: float,
             tol: float) -> _Attempt:
    sol = solve(scenario)
    feasible = bool(sol.report.feasible(tol))
    return _Attempt(what, value, sol.status, feasible, sol)


def _reached_fraction(scenario: Scenario, sol: Solution) -> np.ndarray:
    """bits_k / R_k of a solution, per device, capped at 1 (evaluated on ``scenario``; the
    half-duplex design counts only the upload parts of its slots)."""
    bits = uploaded_bits(scenario, sol.q, np.maximum(sol.P, 0.0), sol.X, sol.alpha,
                         sol.fractions)
    return np.minimum(1.0, bits / scenario.R)


def achievable_fraction(scenario: Scenario, *, budget_solves: int = DEFAULT_BUDGET_SOLVES,
                        upper: float = 1.0, solve: Solver | None = None,
                        tol: float = FEASIBILITY_TOL, attempted: Solution | None = None,
                        _budget: _Budget = _NO_BUDGET
                        ) -> tuple[float, Solution | None, list[_Attempt]]:
    """Largest common fraction alpha in (0, 1] found such that R -> alpha R is feasible.

    Bisection on alpha: each step solves the scenario with demands alpha R (``solve``,
    default :func:`casadi_uav.joint.solve_joint` with :data:`DIAGNOSIS_IPOPT_OPTIONS`). A
    step whose result the evaluator accepts raises the lower end to the fraction that point
    actually reaches, max(alpha, min_k bits_k / R_k) (VERIFIED); a failed step lowers the
    upper end (a heuristic: a solver failure proves nothing). Starts at alpha = ``upper``
    (e.g. the certified bound), halves until a feasible point is found, then bisects.

    Parameters
    ----------
    scenario : Scenario
    budget_solves : int
        Cap on solver calls.
    upper : float
        Start (and cap) of alpha, e.g. min(1, certified bound / R).
    solve : callable Scenario -> Solution, optional
    tol : float
        Evaluator tolerance.
    attempted : Solution, optional
        A result already computed on ``scenario`` itself (alpha = 1); reused when
        ``upper == 1`` instead of solving again.

    Returns
    -------
    fraction : float
        Verified common fraction (0.0 if no feasible point was found).
    best : Solution or None
        The verified point, a Solution of the scenario with demands scaled by its alpha.
    attempts : list
        Every solver call (what="R_fraction").
    """
    solve = solve or _default_solver()
    attempts: list[_Attempt] = []
    lo, hi = 0.0, float(min(1.0, upper))
    best: Solution | None = None
    alpha = hi
    while len(attempts) < budget_solves and alpha > 0:
        if attempted is not None and alpha >= 1.0 and not attempts:
            sol = attempted
            att = _Attempt("R_fraction", 1.0, sol.status, bool(sol.report.feasible(tol)), sol)
        else:
            if not _budget.allows_solve():
                break
            att = _attempt(solve, scenario.replace(R=alpha * scenario.R), "R_fraction",
                           alpha, tol)
            _budget.record(att)
        attempts.append(att)
        if att.feasible:
            # Both alpha (accepted by the evaluator at demands alpha R) and min_k bits_k / R_k
            # (zero bits violation at those demands) are verified fractions.
            reached = max(alpha, float(np.min(_reached_fraction(scenario, att.solution))))
            if reached > lo:
                lo, best = reached, att.solution
            if lo >= hi * (1.0 - tol):
                break
        else:
            hi = alpha
        alpha = 0.5 * hi if best is None else 0.5 * (lo + hi)
        if best is not None and hi - lo <= 1e-3 * hi:
            break
    return lo, best, attempts


def min_feasible_value(scenario: Scenario, name: str, *, start: float | None = None,
                       budget_solves: int = DEFAULT_SEARCH_SOLVES,
                       max_doublings: int = MAX_DOUBLINGS, solve: Solver | None = None,
                       tol: float = FEASIBILITY_TOL, start_known_infeasible: bool = False,
                       _budget: _Budget = _NO_BUDGET
                       ) -> tuple[float | None, Solution | None, list[_Attempt]]:
    """Smallest ``p_max`` (W) or ``T`` (s) found at which a solve is feasible, if cheap.

    Feasibility is monotone in both (a larger P_max keeps every point feasible; a larger T
    scales harvested energy, spent energy and bits alike), so the search is: solve at
    ``start``; if not feasible, double up to ``max_doublings`` times; once a feasible value
    is found, bisect between the last failure and it with the remaining budget. Values above
    the field's accepted range (:data:`casadi_uav.scenario.SCALAR_RANGES`) are not tried.
    The result is VERIFIED (an evaluator-accepted point exists there); the true minimum may
    be lower.

    Parameters
    ----------
    scenario : Scenario
    name : {"p_max", "T"}
    start : float, optional
        First value tried (default: the scenario's value).
    budget_solves : int
        Cap on solver calls.
    max_doublings : int
    solve : callable Scenario -> Solution, optional
    tol : float
    start_known_infeasible : bool
        If True, ``start`` is known to fail and the search begins at 2 * start.

    Returns
    -------
    value : float or None
        None when no feasible value was found within the budget.
    best : Solution or None
        The feasible point at ``value`` (its scenario has the changed field).
    attempts : list
    """
    if name not in ("p_max", "T"):
        raise ValueError(f"name {name!r} must be 'p_max' or 'T'")
    solve = solve or _default_solver()
    value = float(getattr(scenario, name) if start is None else start)
    attempts: list[_Attempt] = []
    failed_at = value if start_known_infeasible else 0.0
    top = SCALAR_RANGES[name][1]
    tries = [value * 2.0**i for i in range(1 if start_known_infeasible else 0,
                                           max_doublings + 1)]
    if tries and tries[-1] > top:  # stay in the accepted range; try its top once
        tries = [v for v in tries if v < top] + ([top] if top > failed_at else [])
    found: float | None = None
    best: Solution | None = None
    for candidate in tries:
        if len(attempts) >= budget_solves or not _budget.allows_solve():
            break
        att = _attempt(solve, scenario.replace(**{name: candidate}), name, candidate, tol)
        _budget.record(att)
        attempts.append(att)
        if att.feasible:
            found, best = candidate, att.solution
            break
        failed_at = candidate
    if found is None:
        return None, None, attempts
    while len(attempts) < budget_solves and failed_at > 0 and found - failed_at > 1e-3 * found:
        if not _budget.allows_solve():
            break
        mid = 0.5 * (failed_at + found)
        att = _attempt(solve, scenario.replace(**{name: mid}), name, mid, tol)
        _budget.record(att)
        attempts.append(att)
        if att.feasible:
            found, best = mid, att.solution
        else:
            failed_at = mid
    return found, best, attempts


def _message(scenario: Scenario, d: Diagnosis, beyond: dict[str, bool], stopped: bool,
             hint: str | None) -> str:
    """The two-line message: :func:`casadi_uav.bounds.diagnosis_message`, with a bound at the
    top of the accepted range said as such (never as a requirement), a search stopped by the
    time budget said so, and an optional hint."""
    def informative(name: str, lower: float | None) -> float | None:
        # a bound at the top of the range is no requirement; one the scenario already meets
        # says nothing
        if lower is None or beyond.get(name) or lower <= float(getattr(scenario, name)):
            return None
        return lower

    shown = dataclasses.replace(d, min_p_max_lower=informative("p_max", d.min_p_max_lower),
                                min_T_lower=informative("T", d.min_T_lower))
    text = diagnosis_message(scenario, shown)
    if "\n" not in text:
        return text
    extra = []
    for name, label in (("p_max", "P_max"), ("T", "T")):
        if beyond.get(name) and getattr(d, "min_p_max" if name == "p_max" else "min_T") is None:
            extra.append(f"no {label} in the accepted range ({accepted_range(name)}) suffices "
                         "(certified)")
    if stopped:
        extra.append("search stopped by the time budget")
    if hint:
        extra.append(hint)
    if not extra:
        return text
    return text.rstrip(".") + "; " + "; ".join(extra) + "."


def diagnose(scenario: Scenario, *, budget_solves: int = DEFAULT_BUDGET_SOLVES,
             search_solves: int = DEFAULT_SEARCH_SOLVES, search_p_max: bool = True,
             search_T: bool = True, solve: Solver | None = None,
             attempted: Solution | None = None, tol: float = FEASIBILITY_TOL,
             time_budget: float | None = None, progress: bool = False,
             hint: str | None = None, design: Design | str = "full-duplex") -> Diagnosis:
    """Diagnose a scenario of (14): certified bounds, verified max-min fraction, fixes.

    Steps: (0) a battery proved too small (:func:`casadi_uav.bounds.battery_short`): the
    certified diagnosis, no solve; (1) :func:`certified_bits_upper` (free); (2)
    :func:`achievable_fraction` (at most ``budget_solves`` solves); (3) if the scenario was
    not solved, :func:`min_feasible_value` for P_max and for T, each starting at the larger
    of the current value and its certified lower bound :func:`certified_lower_bound` (at
    most ``search_solves`` solves each).

    Parameters
    ----------
    scenario : Scenario
    budget_solves : int
        Cap on solves of the fraction bisection.
    search_solves : int
        Cap on solves of each of the P_max and T searches (0 disables them).
    search_p_max, search_T : bool
        Whether to search the smallest feasible P_max / T.
    solve : callable Scenario -> Solution, optional
        Solver used for every verified number (default :func:`casadi_uav.joint.solve_joint`
        with :data:`DIAGNOSIS_IPOPT_OPTIONS`; under a ``time_budget`` each of its IPOPT runs
        is also capped to the time left).
    attempted : Solution, optional
        A result already computed on ``scenario`` (e.g. the failed solve), reused at
        fraction 1 instead of solving again.
    tol : float
        Evaluator tolerance.
    time_budget : float, optional
        Wall time of all solver-based steps together, s (None: only the solve counts cap
        them). When it runs out, the searches stop with what they verified and the message
        says so.
    progress : bool
        A tqdm progress bar (one step per solve) on stderr.
    hint : str, optional
        Appended to the second line of the message (e.g. how to search deeper).
    design : Design or str
        The duplex design diagnosed (:data:`casadi_uav.model.DESIGNS`, or its name): the default
        solver is its joint NLP (:data:`DESIGN_SOLVERS`); the certified bounds hold for every
        design.

    Returns
    -------
    Diagnosis
    """
    if battery_short(scenario, tol):  # proved without a solve; no R, P_max or T search helps
        return certified_diagnosis(scenario, tol)
    K = scenario.K
    possible = trajectory_possible(scenario, tol)
    bound = certified_bits_upper(scenario, tol)
    per_upper = np.minimum(1.0, bound / scenario.R)
    upper = min(float(np.min(per_upper)), balance_fraction_upper(scenario, tol))
    certified_short = short_devices(scenario, bound, tol) if possible else list(range(K))
    certified = bool(certified_short) or not possible
    total = budget_solves + (search_solves * (int(search_p_max) + int(search_T)))
    bar = tqdm(total=total, file=sys.stderr, disable=not progress, desc="diagnosis",
               leave=False) if possible else None
    budget = _Budget(time_budget, bar)
    if solve is None and time_budget is not None:
        solve = _budget_solver(budget.deadline, design)
    elif solve is None:
        solve = _default_solver(design)
    attempts: list[_Attempt] = []
    fraction, best = 0.0, None
    beyond: dict[str, bool] = {}
    min_p_max = min_T = None
    p_lower = t_lower = None
    try:
        if possible:
            fraction, best, attempts = achievable_fraction(
                scenario, budget_solves=budget_solves, upper=upper, solve=solve, tol=tol,
                attempted=attempted, _budget=budget)
        # The scenario itself (fraction 1) failed only if the bisection actually tried it.
        full_demand_failed = any(a.what == "R_fraction" and a.value >= 1.0 and not a.feasible
                                 for a in attempts)
        if possible and fraction < 1.0:
            p_lower, beyond["p_max"] = certified_lower_bound(scenario, "p_max", tol)
            t_lower, beyond["T"] = certified_lower_bound(scenario, "T", tol)
            for name, lower, wanted in (("p_max", p_lower, search_p_max),
                                        ("T", t_lower, search_T)):
                if not wanted or search_solves <= 0 or lower is None or beyond[name]:
                    continue
                current = float(getattr(scenario, name))
                if lower > MAX_SEARCH_FACTOR * current:
                    continue
                start = max(current, lower)
                value, _, found = min_feasible_value(
                    scenario, name, start=start, budget_solves=search_solves, solve=solve,
                    tol=tol, start_known_infeasible=start <= current and full_demand_failed,
                    _budget=budget)
                attempts += found
                if name == "p_max":
                    min_p_max = value
                else:
                    min_T = value
    finally:
        if bar is not None:
            bar.close()
    reached = (_reached_fraction(scenario, best) if best is not None else np.zeros(K))
    if fraction >= 1.0 and best is not None:
        reached = np.ones(K)
    if certified_short:
        short = certified_short
    elif fraction < 1.0:
        short = [int(k) for k in np.flatnonzero(reached < 1.0 - tol)]
    else:
        short = []
    diagnosis = Diagnosis(
        devices_short=short, certified_bits_upper=bound, achievable_fraction=float(fraction),
        per_device_upper_fraction=per_upper, min_p_max=min_p_max, min_T=min_T,
        certified=certified, message="", upper_fraction=upper,
        achieved_fraction_per_device=reached, min_p_max_lower=p_lower, min_T_lower=t_lower,
        trajectory_possible=possible, **energy_balance_fields(scenario, tol),
        energy_lower=(None if scenario.battery_wh is None
                      else certified_energy_lower(scenario, tol)),
        solves=sum(a.solution is not attempted for a in attempts),
        attempts=[a.to_dict() for a in attempts], best=best)
    diagnosis.message = _message(scenario, diagnosis, beyond, budget.stopped, hint)
    return diagnosis


def explain_failure(solution: Solution, *, time_budget: float | None = None,
                    search: bool = True, progress: bool = False, hint: str | None = None,
                    **diagnose_options: Any) -> Solution:
    """A result that is not ``ok`` with a :func:`diagnose` attached (a new Solution).

    ``ok`` results are returned unchanged. The decision and the status stay the method's own
    (the status is the verdict: ``"infeasible"`` only when the certified bounds prove it);
    ``info["diagnosis"]`` becomes the diagnosis, and when it found a point meeting every
    demand, ``info["diagnosis_point"]`` names its method, energy and status (the scenario is
    feasible; this method failed on it, and is never relabelled).

    Parameters
    ----------
    solution : Solution
    time_budget : float, optional
        Wall time of the solver-based steps, s (:func:`diagnose`).
    search : bool
        Also search the smallest P_max and T found to work (the full diagnosis, tens of
        solves); False: certified verdict and reachable fraction only.
    progress : bool
        tqdm progress bar on stderr.
    hint : str, optional
        Appended to the message (:func:`diagnose`).
    **diagnose_options
        Passed to :func:`diagnose` (e.g. ``budget_solves``, ``solve``).

    Returns
    -------
    Solution
    """
    if solution.ok:
        return solution
    # Reuse the failed result as the verdict at full demand only when it came from the
    # diagnosis' own solver (the joint NLP of its design); a failed SCA run says nothing.
    own = DESIGN_METHODS[solution.design.name]
    reuse = solution if solution.method == own and "solve" not in diagnose_options else None
    diagnose_options.setdefault("design", solution.design)
    if not search:
        diagnose_options = {"search_p_max": False, "search_T": False, **diagnose_options}
    diagnosis = diagnose(solution.scenario, attempted=reuse, time_budget=time_budget,
                         progress=progress, hint=hint, **diagnose_options)
    info = {**solution.info, "diagnosis": diagnosis.to_dict(),
            "infeasibility_certified": bool(diagnosis.certified)}
    if diagnosis.feasible and diagnosis.best is not None:
        best = diagnosis.best
        info["diagnosis_point"] = {"method": best.method, "energy": best.energy,
                                   "status": best.status}
    return solution.replace(info=info)
