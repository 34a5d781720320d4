"""Study records: one method solved on one scenario, its flat record, and summaries of many.

Every study (the t sweep, the Monte-Carlo study, the duplex study, the comparison of methods)
solves methods of :data:`casadi_uav.METHODS` through :func:`solve_method`, checks its method
list first (:func:`check_methods`, :func:`check_methods_accept`: an unknown, repeated or
unsuitable method is an input error found before any solving), and reduces each result to a
flat record (:func:`solution_record`, :func:`error_record`) that tables, summaries and figures
read. Energies are J, times s.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from .io import load_solution, scenario_to_dict, solution_from_dict
from .methods import METHODS, get_method
from .options import ScaOptions
from .scenario import Scenario
from .solution import Solution
from .trajectories import TRAJECTORIES

__all__ = [
    "DEFAULT_METHODS",
    "SolveFn",
    "solve_method",
    "check_methods",
    "check_methods_accept",
    "check_methods_fit",
    "sca_memory_estimate",
    "solution_record",
    "error_record",
    "outer_loop_energies",
    "solution_outer_energies",
    "winner",
    "has_errors",
    "relative_gaps",
    "summarize",
    "plain_options",
    "progress_bar",
    "read_solution",
    "solution_claims",
]

#: The four methods of Fig. 2 (the proposed SCA, our joint NLP and the two benchmarks): the
#: default of the t sweep and of the Monte-Carlo study.
DEFAULT_METHODS = ("joint", "sca-paper", "benchmark1", "benchmark2")

#: ``solve_fn(scenario, method, warm_start=..., options=...) -> Solution``
SolveFn = Callable[..., Solution]
#: Largest difference between a benchmark's stored trajectory and its definition
#: (:data:`casadi_uav.trajectories.TRAJECTORIES`), m: JSON round trips are exact, this only
#: absorbs another platform's last bit.
TRAJECTORY_TOL = 1e-9


def plain_options(options: dict | None) -> dict[str, dict]:
    """``{method: options}`` with every options object as a plain dict (JSON, pickling)."""
    out = {}
    for method, value in (options or {}).items():
        out[method] = value.to_dict() if hasattr(value, "to_dict") else dict(value or {})
    return out


def progress_bar(total: int, enabled: bool, desc: str) -> Any:
    """The studies' progress bar: tqdm on stderr, gone when finished (``enabled`` False: a
    silent bar that still counts)."""
    return tqdm(total=total, file=sys.stderr, disable=not enabled, desc=desc, leave=False)


def solution_claims(solution: Solution, method: str | None = None,
                    scenario: Scenario | None = None) -> list[str]:
    """What a solution read back claims and does not hold; empty when every claim holds.

    A file names its method; the method then fixes what the decision must be: its duplex
    design (:attr:`casadi_uav.methods.Method.design`: a hybrid decision is not ``joint``'s,
    a full-duplex one not ``joint-hd``'s), and for a benchmark its trajectory
    (:data:`casadi_uav.trajectories.TRAJECTORIES`: benchmark 1 hovers at the centre, whatever
    the file says). The evaluator already judged feasibility and energies (a solution is
    re-evaluated when it is built); these are the claims it cannot judge.

    Parameters
    ----------
    solution : Solution
        As decoded (:func:`casadi_uav.io.solution_from_dict`).
    method : str, optional
        The method the caller expects (e.g. the record's key in a draw file).
    scenario : Scenario, optional
        The scenario the caller expects (e.g. the draw regenerated from its seed).

    Returns
    -------
    list of str
        One line per broken claim, naming the field.
    """
    problems = []
    if method is not None and solution.method != method:
        problems.append(f"field 'method' is {solution.method[:80]!r}, expected {method!r}")
    if solution.method not in METHODS:
        return problems + [f"field 'method': unknown method {solution.method[:80]!r} (known: "
                           f"{', '.join(METHODS)})"]
    spec = METHODS[solution.method]
    if solution.design.name != spec.design:
        problems.append(f"the decision is a {solution.design.name} one (its keys 'alpha' / "
                        f"'fractions'), but method {spec.name} gives {spec.design} decisions")
    if spec.name in TRAJECTORIES:  # a benchmark: its trajectory is fixed by definition
        defined = TRAJECTORIES[spec.name](solution.scenario)
        gap = float(np.max(np.abs(solution.q - defined))) if defined.shape == \
            solution.q.shape else math.inf
        if not gap <= TRAJECTORY_TOL:
            problems.append(f"field 'q' is not the trajectory of {spec.name} (it differs by "
                            f"{gap:.3g} m from its definition)")
    if scenario is not None and not solution.scenario.equals(scenario):
        problems.append("field 'scenario' is not the scenario expected here")
    return problems


def read_solution(source: Any, *, method: str | None = None,
                  scenario: Scenario | None = None) -> Solution:
    """The one reader of a solution record: decoded, re-evaluated and checked against its
    claims before anything reuses it.

    Parameters
    ----------
    source : str, PathLike or dict
        A solution file (:func:`casadi_uav.io.load_solution`: bounded read, every field
        validated) or its JSON object (:func:`casadi_uav.io.solution_from_dict`).
    method, scenario : optional
        What the caller expects (:func:`solution_claims`).

    Returns
    -------
    Solution
        Its status recomputed by the evaluator; its diagnosis recomputed from the certified
        bounds (never read).

    Raises
    ------
    ValueError
        Naming the field (and the file): a field that does not validate, or a claim that
        does not hold (:func:`solution_claims`).
    """
    if isinstance(source, dict):
        where = ""
        solution = solution_from_dict(source)
    else:
        where = f"{os.fspath(source)}: "
        solution = load_solution(source)
    problems = solution_claims(solution, method=method, scenario=scenario)
    if problems:
        raise ValueError(where + "; ".join(problems))
    return solution


def scenario_key(solution: Solution) -> dict:
    """The scenario of a solution as its JSON object (results of one folder must agree)."""
    return scenario_to_dict(solution.scenario)


def solve_method(scenario: Scenario, method: str, *, warm_start: Solution | None = None,
                 options: Any = None) -> Solution:
    """Solve one method of :data:`casadi_uav.METHODS` on one scenario.

    Parameters
    ----------
    scenario : Scenario
    method : str
        A name of :data:`casadi_uav.METHODS`.
    warm_start : Solution, optional
        Previous result (used by methods with the warm-start capability only).
    options : options dataclass or dict, optional
        The method's options (e.g. ``{"max_outer": 5}`` for an SCA method).

    Returns
    -------
    Solution
    """
    return get_method(method).run(scenario, options, warm_start=warm_start)


def check_methods(methods: Iterable[str]) -> tuple[str, ...]:
    """The method names of a study, checked: at least one, each known, none repeated.

    Parameters
    ----------
    methods : iterable of str
        Names of :data:`casadi_uav.METHODS`.

    Returns
    -------
    tuple of str
        The names, in the given order.

    Raises
    ------
    ValueError
        No method, an unknown one (naming it and the known ones) or a repeated one.
    """
    if isinstance(methods, str):
        raise ValueError(f"methods must be a sequence of method names, got the string "
                         f"{methods!r}")
    methods = tuple(methods)
    if not methods:
        raise ValueError("methods must name at least one method")
    for method in methods:
        get_method(method)
    repeated = sorted({m for m in methods if methods.count(m) > 1})
    if repeated:
        raise ValueError(f"methods name {', '.join(repeated)} more than once")
    return methods


#: Memory the SCA may plan for one solve, bytes (2 GiB): its cvxpy problems are refused up
#: front above it (:func:`sca_memory_estimate`).
SCA_MEMORY_LIMIT = 2 * 2**30
#: Resident memory of a process that has imported cvxpy and built a small SCA, bytes.
SCA_BASE_BYTES = 120 * 2**20
#: Memory per entry of the SCA's parametrised SDP, bytes per K M^4 N (cvxpy stores, per slot,
#: the coefficient of each of the K M^2 channel parameters on each of the M^2 beam entries).
SCA_ENTRY_BYTES = 220.0


def sca_memory_estimate(scenario: Scenario) -> float:
    """Peak memory of an SCA solve (``sca-paper``, ``sca-conservative``) of ``scenario``,
    bytes: :data:`SCA_BASE_BYTES` + :data:`SCA_ENTRY_BYTES` K M^4 N (fitted to peak resident
    memory measured at K = 4, M = 4 to 16, N = 8 to 16; README, "Reliability")."""
    K, M, N = scenario.shape
    return SCA_BASE_BYTES + SCA_ENTRY_BYTES * K * M**4 * N


def check_methods_fit(methods: Iterable[str], scenario: Scenario) -> None:
    """Raise ``ValueError`` when a heavy method's size estimate exceeds what it may plan.

    The SCA builds cvxpy problems whose size grows as K M^4 N (:func:`sca_memory_estimate`):
    above :data:`SCA_MEMORY_LIMIT` it is refused before any solving, naming the size (the
    joint NLP grows as M^2 N and is bounded by the scenario's ranges).

    Parameters
    ----------
    methods : iterable of str
    scenario : Scenario

    Raises
    ------
    ValueError
        Naming the method, the sizes and the estimate.
    """
    for method in methods:
        spec = get_method(method)
        if spec.options_type is not ScaOptions:
            continue
        need = sca_memory_estimate(scenario)
        if need > SCA_MEMORY_LIMIT:
            K, M, N = scenario.shape
            raise ValueError(
                f"method {spec.name} at K = {K}, M = {M}, N = {N} would need about "
                f"{need / 2**30:.3g} GiB (its SDP grows as K M^4 N), above the limit of "
                f"{SCA_MEMORY_LIMIT / 2**30:g} GiB (records.SCA_MEMORY_LIMIT); use fewer "
                "antennas or slots, or the joint NLP")


def check_methods_accept(methods: Iterable[str], scenario: Scenario) -> None:
    """Raise ``ValueError`` when a method cannot solve ``scenario`` at all.

    :meth:`casadi_uav.methods.Method.check_scenario` of each method (e.g. the SCA supports the
    linear harvester only); studies call it before solving anything, so that such a method is
    an input error and not a failure found after the other methods ran.

    Parameters
    ----------
    methods : iterable of str
    scenario : Scenario
        A scenario of the study (the capabilities depend on scenario-wide fields such as the
        harvester, which every draw of a study shares).

    Raises
    ------
    ValueError
        Naming the method and what it does not support.
    """
    for method in methods:
        get_method(method).check_scenario(scenario)


def outer_loop_energies(history: Sequence[dict]) -> list[float]:
    """True energy at the end of each complete outer loop of SCA (Fig. 3).

    Parameters
    ----------
    history : list of dict
        ``Solution.info["history"]`` of :func:`casadi_uav.sca.solve_sca`; entries carry
        ``outer`` (outer-loop index), ``loop`` (0 = the start, 1, 2) and ``energy`` (J, from
        the evaluator).

    Returns
    -------
    list of float
        For each outer index in increasing order, the energy of its last entry, J (the start,
        ``loop == 0``, is not an outer loop).
    """
    last: dict[int, float] = {}
    for entry in history:
        if "outer" not in entry or entry.get("energy") is None or entry.get("loop") == 0:
            continue
        last[int(entry["outer"])] = float(entry["energy"])
    return [last[k] for k in sorted(last)]


def solution_outer_energies(solution: Solution) -> list[float] | None:
    """Energies after each complete SCA outer loop (J), or None for non-SCA solutions.

    Uses ``info["outer_energies"]`` when the solver stores it, else
    :func:`outer_loop_energies` of ``info["history"]``.
    """
    info = solution.info if isinstance(solution.info, dict) else {}
    if info.get("outer_energies") is not None:
        return [float(e) for e in info["outer_energies"]]
    if info.get("history"):
        return outer_loop_energies(info["history"])
    return None


def solution_record(solution: Solution, **extra: Any) -> dict:
    """Flat JSON/CSV-ready summary of a solution (no arrays).

    Parameters
    ----------
    solution : Solution
    **extra
        Further columns (e.g. ``t_move=1.0``, ``seed=3``).

    Returns
    -------
    dict
        ``method, status, feasible, energy, propulsion_energy, wpt_energy`` (J),
        ``max_violation, worst_constraint, iterations, build_time, solve_time`` (s),
        ``outer_loops`` (SCA only) and ``extra``.
    """
    r = solution.report
    outer = solution_outer_energies(solution)
    record = {
        "method": solution.method,
        "status": solution.status,
        "feasible": bool(solution.feasible),
        "energy": float(r.energy),
        "propulsion_energy": float(r.propulsion_energy),
        "wpt_energy": float(r.wpt_energy),
        "max_violation": float(r.max_violation),
        "worst_constraint": r.worst_constraint(),
        "iterations": int(solution.iterations),
        "build_time": float(solution.build_time),
        "solve_time": float(solution.solve_time),
        "outer_loops": len(outer) if outer is not None else None,
    }
    record.update(extra)
    return record


def error_record(method: str, exc: BaseException, **extra: Any) -> dict:
    """Record of a solver that raised: energies NaN, status ``"error"``, the error text.

    Parameters
    ----------
    method : str
    exc : BaseException
        What the solver raised.
    **extra
        Further columns (e.g. ``t_move=1.0``).

    Returns
    -------
    dict
        The columns of :func:`solution_record` plus ``error``.
    """
    record = {"method": method, "status": "error", "feasible": False, "energy": math.nan,
              "propulsion_energy": math.nan, "wpt_energy": math.nan,
              "max_violation": math.nan, "worst_constraint": None, "iterations": 0,
              "build_time": 0.0, "solve_time": 0.0, "outer_loops": None,
              "error": f"{type(exc).__name__}: {exc}"}
    record.update(extra)
    return record


def winner(records: dict) -> str | None:
    """The method with the lowest feasible energy of ``{method: record}`` (None if none is
    feasible; a tie goes to the first in the mapping's order)."""
    feasible = {s: r["energy"] for s, r in records.items() if r.get("feasible")}
    return min(feasible, key=feasible.get) if feasible else None


def has_errors(draw: Any) -> bool:
    """True unless ``draw`` is a dict whose ``records`` are dicts none of which has status
    ``"error"`` (a solver that raised)."""
    records = draw.get("records") if isinstance(draw, dict) else None
    return not isinstance(records, dict) or any(
        not isinstance(r, dict) or r.get("status") == "error" for r in records.values())


def relative_gaps(records: Sequence[dict]) -> tuple[str | None, dict[str, float]]:
    """The best feasible method of some records and each feasible method's gap to it.

    Parameters
    ----------
    records : sequence of dict
        :func:`solution_record` rows (``method``, ``feasible``, ``energy``).

    Returns
    -------
    best : str or None
        The method with the lowest feasible energy (None if none is feasible).
    gaps : dict
        ``{method: (E - E_best) / |E_best|}`` for every feasible method (0 for the best).
    """
    feasible = {r["method"]: r["energy"] for r in records if r.get("feasible")}
    if not feasible:
        return None, {}
    best = min(feasible, key=feasible.get)
    ref = feasible[best]
    return best, {m: ((e - ref) / abs(ref) if ref else 0.0) for m, e in feasible.items()}


def summarize(draws: Sequence[dict], methods: Sequence[str] | None = None) -> list[dict]:
    """Mean, spread and win rate of each method over Monte-Carlo draws.

    Parameters
    ----------
    draws : list of dict
        Results of :func:`casadi_uav.montecarlo.run_draw` (``records`` by method,
        ``winner``).
    methods : sequence of str, optional
        Default: every method found in the draws.

    Returns
    -------
    list of dict
        One row per method: ``n_draws, n_feasible, feasible_rate, wins, win_rate`` (win =
        lowest feasible energy on the draw), ``mean, std`` (sample std, ddof = 1),
        ``min, q1, median, q3, max`` of the energy over its feasible draws (J),
        ``mean_gap`` (mean relative excess over the draw's best feasible energy, on draws
        where the method is feasible) and ``mean_solve_time`` (s).
    """
    if methods is None:
        methods = []
        for d in draws:
            for s in d["records"]:
                if s not in methods:
                    methods.append(s)
    rows = []
    n = len(draws)
    for method in methods:
        energies, gaps, times = [], [], []
        wins = 0
        for d in draws:
            rec = d["records"].get(method)
            if rec is None:
                continue
            times.append(float(rec.get("solve_time") or 0.0))
            if d.get("winner") == method:
                wins += 1
            if rec["feasible"]:
                energies.append(float(rec["energy"]))
                best = min(r["energy"] for r in d["records"].values() if r["feasible"])
                gaps.append((float(rec["energy"]) - best) / best if best > 0 else 0.0)
        e = np.array(energies, float)
        stats = dict.fromkeys(("mean", "std", "min", "q1", "median", "q3", "max"), math.nan)
        if e.size:
            q = np.percentile(e, [0, 25, 50, 75, 100])
            stats.update(mean=float(e.mean()), std=float(e.std(ddof=1)) if e.size > 1 else 0.0,
                         min=float(q[0]), q1=float(q[1]), median=float(q[2]), q3=float(q[3]),
                         max=float(q[4]))
        rows.append({"method": method, "n_draws": n, "n_feasible": int(e.size),
                     "feasible_rate": e.size / n if n else math.nan, "wins": wins,
                     "win_rate": wins / n if n else math.nan, **stats,
                     "mean_gap": float(np.mean(gaps)) if gaps else math.nan,
                     "mean_solve_time": float(np.mean(times)) if times else math.nan})
    return rows
