"""Parameter sweeps and Monte-Carlo studies of the methods of :data:`casadi_uav.METHODS`.

* :func:`sweep_t` -- energy versus moving time t (Fig. 2 and Fig. 3 of the paper): the joint
  NLP is warm-started along the sweep (each t starts from the previous t's solution); the
  benchmarks and SCA are solved at each t from their own starts.
* :func:`monte_carlo` -- the methods over many random draws (seeds) of the scenario: mean,
  spread (std, quartiles) and win rate (win = lowest feasible energy on a draw). Draws run in
  worker processes ('spawn' context) or on a Dask distributed cluster; each finished draw is
  written to its own JSON file, so an interrupted study resumes where it stopped.

Reliability of a Monte-Carlo folder (README, "Reliability"):

* the folder's configuration (effective scenario parameters, methods, options) is written to
  ``study.json`` before the first draw; a run with another configuration is refused
  (:class:`StudyConfigError`, naming the differences) and changes nothing;
* every draw file stores each method's decision (q, P, X); on resume the decision is
  re-evaluated by :func:`casadi_uav.evaluate` and a draw whose numbers do not match
  (tampered, truncated, another version) is recomputed;
* a draw where a solver raised never replaces a finished draw file (it goes next to it as
  ``draw_<seed>.failed.json``);
* Ctrl-C cancels the pending draws, keeps the finished ones and raises
  :class:`StudyInterrupted` (a ``KeyboardInterrupt``) within seconds; pool workers ignore
  SIGINT outside a solve, and exit on their own when the parent process dies (a watchdog
  thread polls ``os.getppid()``).

Workers never receive or return CasADi objects (they do not pickle): a task is a plain dict
(seed + scenario overrides + options), a result a plain dict of numbers and strings. All file
I/O goes through :mod:`casadi_uav.io`; energies are J, times s.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import resource_tracker
from typing import Any

import numpy as np
from tqdm import tqdm

from .io import (
    ResultSet,
    complex_from_json,
    complex_to_json,
    json_ready,
    read_json,
    write_csv,
    write_json,
)
from .methods import METHODS, get_method
from .model import FEASIBILITY_TOL, evaluate
from .scenario import (
    PAPER_DEFAULTS,
    PAPER_K_FACTOR_DEVICE,
    PAPER_K_FACTOR_SI,
    PAPER_R_BITS,
    Harvester,
    Scenario,
)
from .solution import Solution

__all__ = [
    "DEFAULT_METHODS",
    "DEFAULT_T_VALUES",
    "solve_method",
    "solution_record",
    "outer_loop_energies",
    "solution_outer_energies",
    "crossing_points",
    "SweepResult",
    "sweep_t",
    "run_draw",
    "draw_path",
    "MonteCarloResult",
    "monte_carlo",
    "summarize",
    "study_config",
    "StudyConfigError",
    "StudyInterrupted",
]

#: The four methods of Fig. 2 (the proposed SCA, our joint NLP and the two benchmarks).
DEFAULT_METHODS = ("joint", "sca-paper", "benchmark1", "benchmark2")
#: Moving times t of the default sweep, s (Fig. 2: 0.5 s to 3 s, 11 points).
DEFAULT_T_VALUES = tuple(float(t) for t in np.linspace(0.5, 3.0, 11))

#: Name pattern of one Monte-Carlo draw file in the output folder.
DRAW_FILE = "draw_{seed:06d}.json"
#: Name pattern of a draw where a solver raised, kept next to a finished draw file.
FAILED_DRAW_FILE = "draw_{seed:06d}.failed.json"
#: The configuration of the study in its output folder.
STUDY_FILE = "study.json"
#: Version of the draw-file layout; files of another version are recomputed. Version 3 stores
#: each method's decision (q, P, X), re-evaluated on resume.
DRAW_FORMAT = 3
#: Relative tolerance of the re-evaluated energies of a stored draw (JSON round trips are
#: exact; this only absorbs a different BLAS).
REVERIFY_REL_TOL = 1e-9
#: Seconds between two checks of a pool worker that its parent process is still alive.
WATCHDOG_PERIOD = 0.5
#: Seconds the pool workers get to exit after an interrupt before they are killed.
TERMINATE_GRACE = 2.0
#: Seconds a Dask client waits for the scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0

SolveFn = Callable[..., Solution]


# --------------------------------------------------------------------------- solving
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


def _check_methods(methods: Iterable[str]) -> tuple[str, ...]:
    methods = tuple(methods)
    if not methods:
        raise ValueError("methods must name at least one method")
    for method in methods:
        get_method(method)
    return methods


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


def _error_record(method: str, exc: BaseException, **extra: Any) -> dict:
    """Record of a solver that raised: energy NaN, status ``"error"``."""
    record = {"method": method, "status": "error", "feasible": False, "energy": math.nan,
              "propulsion_energy": math.nan, "wpt_energy": math.nan,
              "max_violation": math.nan, "worst_constraint": None, "iterations": 0,
              "build_time": 0.0, "solve_time": 0.0, "outer_loops": None,
              "error": f"{type(exc).__name__}: {exc}"}
    record.update(extra)
    return record


def crossing_points(t: Sequence[float], a: Sequence[float], b: Sequence[float]) -> list[float]:
    """Moving times where two energy curves cross, by linear interpolation.

    Parameters
    ----------
    t : sequence of float
        Increasing moving times, s.
    a, b : sequence of float
        Energies of two methods at ``t``, J (NaN entries are skipped).

    Returns
    -------
    list of float
        Every t* (s) with a(t*) = b(t*) on a segment where a - b changes sign (a grid point
        where a = b exactly counts once).
    """
    t = np.asarray(t, float)
    d = np.asarray(a, float) - np.asarray(b, float)
    keep = np.isfinite(d) & np.isfinite(t)
    t, d = t[keep], d[keep]
    out: list[float] = []
    for i in range(len(t) - 1):
        d0, d1 = d[i], d[i + 1]
        if d0 == 0.0:
            if not out or out[-1] != t[i]:
                out.append(float(t[i]))
        elif d0 * d1 < 0:
            out.append(float(t[i] - d0 * (t[i + 1] - t[i]) / (d1 - d0)))
    if len(t) and d[-1] == 0.0 and (not out or out[-1] != t[-1]):
        out.append(float(t[-1]))
    return out


# --------------------------------------------------------------------------- sweep over t
@dataclass
class SweepResult:
    """Result of :func:`sweep_t`.

    Attributes
    ----------
    rows : list of dict
        One :func:`solution_record` per (t, method), with column ``t_move`` (s).
    histories : dict
        ``{method: {t: [energy at the end of each outer loop, J]}}`` for SCA methods (Fig. 3).
    solutions : dict
        ``{method: {t: Solution}}`` when ``keep_solutions`` was set, else empty.
    config : dict
        Seed / methods / t values / options used.
    """

    rows: list[dict]
    histories: dict = field(default_factory=dict)
    solutions: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)

    def energies(self, method: str) -> tuple[np.ndarray, np.ndarray]:
        """(t values, s; energies, J, NaN where not feasible) of one method, sorted by t."""
        pts = sorted((r["t_move"], r["energy"] if r["feasible"] else math.nan)
                     for r in self.rows if r["method"] == method)
        return (np.array([p[0] for p in pts], float), np.array([p[1] for p in pts], float))

    def to_dict(self) -> dict:
        """JSON object ``{"config", "rows", "histories"}`` (t keys as strings)."""
        hist = {s: {repr(float(t)): list(v) for t, v in h.items()}
                for s, h in self.histories.items()}
        return {"config": self.config, "rows": self.rows, "histories": hist}

    @classmethod
    def from_dict(cls, obj: dict) -> SweepResult:
        """Inverse of :meth:`to_dict` (files of earlier versions name the method "scheme")."""
        if not isinstance(obj, dict) or "rows" not in obj:
            raise ValueError("a sweep result must be a JSON object with field 'rows'")
        rows = [_renamed_scheme(r) for r in obj["rows"]]
        hist = {s: {float(t): list(v) for t, v in h.items()}
                for s, h in obj.get("histories", {}).items()}
        return cls(rows=rows, histories=hist, config=dict(obj.get("config", {})))

    def save(self, folder: str | os.PathLike, stem: str = "sweep", *,
             into: ResultSet | None = None) -> list[str]:
        """Write ``<stem>.csv`` and ``<stem>.json`` in ``folder`` (both or neither; with
        ``into``, staged in that result set); return the paths."""
        if into is None:
            with ResultSet(folder) as files:
                return self.save(folder, stem, into=files)
        csv_path = os.path.join(folder, f"{stem}.csv")
        json_path = os.path.join(folder, f"{stem}.json")
        write_csv(csv_path, self.rows, into=into)
        write_json(json_path, self.to_dict(), into=into)
        return [csv_path, json_path]

    @classmethod
    def load(cls, path: str | os.PathLike) -> SweepResult:
        """Read a ``sweep.json`` written by :meth:`save`."""
        return cls.from_dict(read_json(path))


def _plain_options(options: dict | None) -> dict[str, dict]:
    """``{method: options}`` with every options object as a plain dict (JSON, pickling)."""
    out = {}
    for method, value in (options or {}).items():
        out[method] = value.to_dict() if hasattr(value, "to_dict") else dict(value or {})
    return out


def _renamed_scheme(row: Any) -> Any:
    """A record of an earlier version ("scheme" for "method") in today's form."""
    if isinstance(row, dict) and "method" not in row and "scheme" in row:
        row = {("method" if k == "scheme" else k): v for k, v in row.items()}
    return row


def _progress(total: int, enabled: bool, desc: str):
    return tqdm(total=total, file=sys.stderr, disable=not enabled, desc=desc, leave=False)


def sweep_t(scenario: Scenario, t_values: Sequence[float] = DEFAULT_T_VALUES,
            methods: Sequence[str] = DEFAULT_METHODS, *, warm_start: bool = True,
            options: dict[str, dict] | None = None, keep_solutions: bool = False,
            progress: bool = True, solve_fn: SolveFn = solve_method) -> SweepResult:
    """Energy of each method versus moving time t (Fig. 2), SCA convergence (Fig. 3).

    The channel draw, devices and every other parameter stay those of ``scenario``; only
    ``t_move`` changes. Runs in this process (the warm-start chain is sequential).

    Parameters
    ----------
    scenario : Scenario
    t_values : sequence of float
        Moving times t, s (sorted increasingly before solving; default 0.5..3 s, 11 points).
    methods : sequence of str
        Subset of :data:`casadi_uav.METHODS`.
    warm_start : bool
        Warm-start each method that can (capability ``warm_start`` of
        :data:`casadi_uav.METHODS`) at each t from its own result at the previous t.
    options : dict, optional
        ``{method: options}`` (options dataclass or dict of its fields).
    keep_solutions : bool
        Keep every :class:`Solution` in :attr:`SweepResult.solutions`.
    progress : bool
        Show a tqdm progress bar on stderr.
    solve_fn : callable
        ``solve_fn(scenario, method, warm_start=..., options=...) -> Solution``; default
        :func:`solve_method` (tests pass cheap stand-ins).

    Returns
    -------
    SweepResult
    """
    methods = _check_methods(methods)
    t_sorted = sorted(float(t) for t in t_values)
    if not t_sorted or any(not (t > 0 and math.isfinite(t)) for t in t_sorted):
        raise ValueError(f"t_values must be finite moving times > 0 s, got {list(t_values)}")
    options = dict(options or {})
    rows: list[dict] = []
    histories: dict[str, dict[float, list[float]]] = {}
    solutions: dict[str, dict[float, Solution]] = {}
    previous: dict[str, Solution] = {}
    with _progress(len(t_sorted) * len(methods), progress, "sweep t") as bar:
        for t in t_sorted:
            sc = scenario.replace(t_move=t)
            for method in methods:
                chained = warm_start and METHODS[method].warm_start
                start = previous.get(method) if chained else None
                try:
                    sol = solve_fn(sc, method, warm_start=start, options=options.get(method))
                except Exception as exc:  # a solver crash is a data point, not a stop
                    rows.append(_error_record(method, exc, t_move=t))
                    bar.update(1)
                    continue
                rows.append(solution_record(sol, t_move=t, method=method))
                outer = solution_outer_energies(sol)
                if outer:
                    histories.setdefault(method, {})[t] = outer
                if chained and sol.ok:
                    previous[method] = sol
                if keep_solutions:
                    solutions.setdefault(method, {})[t] = sol
                bar.update(1)
    config = {"seed": scenario.extras.get("seed"), "methods": list(methods),
              "t_values": t_sorted, "warm_start": warm_start,
              "options": _plain_options(options),
              "N": scenario.N, "K": scenario.K, "M": scenario.M}
    return SweepResult(rows=rows, histories=histories, solutions=solutions, config=config)


# --------------------------------------------------------------------------- Monte Carlo
def draw_path(out_dir: str | os.PathLike, seed: int) -> str:
    """Path of the JSON file of draw ``seed`` in ``out_dir``."""
    return os.path.join(os.fspath(out_dir), DRAW_FILE.format(seed=int(seed)))


class StudyConfigError(ValueError):
    """A Monte-Carlo run into a folder that holds a study with another configuration."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`monte_carlo`: pending draws cancelled, finished draws kept.

    Attributes
    ----------
    kept : list of int
        Seeds whose draw files are finished (this run and earlier ones).
    out_dir : str or None
    """

    def __init__(self, kept: Sequence[int], out_dir: str | None) -> None:
        self.kept = sorted(kept)
        self.out_dir = out_dir
        where = f" in {out_dir}" if out_dir else ""
        super().__init__(f"{len(self.kept)} finished draw(s) kept{where}; the same command "
                         "resumes")


#: The Scenario.generate arguments a study gets when it does not override them.
_GENERATE_DEFAULTS: dict[str, Any] = {
    **PAPER_DEFAULTS, "R": PAPER_R_BITS, "k_factor_device": PAPER_K_FACTOR_DEVICE,
    "k_factor_si": PAPER_K_FACTOR_SI, "area_half_width": 1.0, "harvester": {"model": "linear"}}


def study_config(overrides: dict, methods: Sequence[str], options: dict) -> dict:
    """The configuration of a Monte-Carlo study (stored in ``study.json`` and every draw).

    Normalised, so that equal physics compare equal: ``scenario`` holds every argument of
    :meth:`Scenario.generate` (defaults filled in), ``options`` every option of each method.

    Parameters
    ----------
    overrides : dict
        :meth:`Scenario.generate` keywords.
    methods : sequence of str
    options : dict
        ``{method: options}`` (objects or dicts, possibly partial or missing).

    Returns
    -------
    dict
        ``{"format", "scenario", "methods", "options"}`` (JSON-ready).
    """
    scenario = {**_GENERATE_DEFAULTS, **overrides}
    scenario["harvester"] = Harvester.from_value(scenario["harvester"]).to_dict()
    full = {m: get_method(m).options((options or {}).get(m)).to_dict() for m in methods}
    return json_ready({"format": DRAW_FORMAT, "scenario": scenario, "methods": list(methods),
                       "options": full})


def _comparable(config: Any) -> dict | None:
    """A stored configuration (this or an earlier draw format) without its format number."""
    if not isinstance(config, dict):
        return None
    try:
        if "scenario" not in config and "overrides" in config:  # draw format 2
            config = study_config(dict(config["overrides"]), config["methods"],
                                  dict(config.get("options") or {}))
        return {k: v for k, v in config.items() if k != "format"}
    except (ValueError, TypeError, KeyError):
        return None


def _differences(stored: Any, wanted: Any, prefix: str = "") -> list[str]:
    """Readable differences 'key: stored -> wanted' between two JSON values."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        out = []
        for key in sorted(set(stored) | set(wanted), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored:
                out.append(f"{name}: not set -> {wanted[key]!r}")
            elif key not in wanted:
                out.append(f"{name}: {stored[key]!r} -> not set")
            else:
                out += _differences(stored[key], wanted[key], name)
        return out
    return [] if stored == wanted else [f"{prefix}: {stored!r} -> {wanted!r}"]


def _folder_config(out: str) -> dict | None:
    """The configuration of the study already in ``out``, or None for a folder without one.

    ``study.json``; for folders of earlier versions the config of ``summary.json`` or of the
    first readable draw file.
    """
    candidates = [os.path.join(out, STUDY_FILE), os.path.join(out, "summary.json")]
    candidates += sorted(os.path.join(out, name) for name in os.listdir(out)
                         if name.startswith("draw_") and name.endswith(".json")
                         and not name.endswith(".failed.json"))
    for path in candidates:
        if not os.path.exists(path):
            continue
        try:
            obj = read_json(path)
        except ValueError:
            continue
        config = _comparable(obj.get("config") if isinstance(obj, dict) and "config" in obj
                             else obj)
        if config is not None:
            return config
    return None


def _check_folder(out: str, config: dict) -> None:
    """Refuse a folder holding a study with another configuration; else record ours."""
    stored = _folder_config(out)
    wanted = _comparable(config)
    if stored is not None and stored != wanted:
        diffs = _differences(stored, wanted)
        shown = "; ".join(diffs[:4]) + (f"; ... ({len(diffs)} differences)"
                                        if len(diffs) > 4 else "")
        raise StudyConfigError(f"'{out}' holds a Monte-Carlo study with another configuration "
                               f"(folder -> this run: {shown}); use another output folder, "
                               "or the folder's settings to resume it")
    study_path = os.path.join(out, STUDY_FILE)
    try:
        current = read_json(study_path) if os.path.exists(study_path) else None
    except ValueError:
        current = None
    if current != config:
        write_json(study_path, config)


def run_draw(task: dict) -> dict:
    """Solve every method on one random draw (runs in a worker process or Dask worker).

    Parameters
    ----------
    task : dict
        ``{"seed": int, "overrides": dict (Scenario.generate keywords), "methods": list,
        "options": {method: dict}, "config": dict, "solve_fn": callable or None}``.

    Returns
    -------
    dict
        ``{"seed", "config", "records": {method: record}, "winner", "wall_time" (s),
        "worker_pid"}`` (plain Python values only). ``winner`` is the method with the
        lowest feasible energy (None if no method is feasible).
    """
    started = time.perf_counter()
    seed = int(task["seed"])
    solve_fn = task.get("solve_fn") or solve_method
    scenario = Scenario.generate(seed, **task.get("overrides", {}))
    options = task.get("options", {})
    records: dict[str, dict] = {}
    for method in task["methods"]:
        try:
            sol = solve_fn(scenario, method, warm_start=None, options=options.get(method))
            records[method] = {**solution_record(sol, seed=seed, method=method),
                               "converged": bool(sol.converged), "decision": _decision(sol)}
        except Exception as exc:  # keep the other methods of this draw
            records[method] = _error_record(method, exc, seed=seed)
    return {"seed": seed, "config": task["config"], "records": records,
            "winner": _winner(records), "wall_time": time.perf_counter() - started,
            "worker_pid": os.getpid()}


def _decision(sol: Solution) -> dict:
    """The decision of a solution as JSON: q (N, 2) m, P (N, K) W, X (N, M, M) W."""
    return {"q": sol.q.tolist(), "P": sol.P.tolist(), "X": complex_to_json(sol.X)}


def _winner(records: dict) -> str | None:
    """The method with the lowest feasible energy (None if none is feasible)."""
    feasible = {s: r["energy"] for s, r in records.items() if r.get("feasible")}
    return min(feasible, key=feasible.get) if feasible else None


def _has_errors(draw: Any) -> bool:
    records = draw.get("records") if isinstance(draw, dict) else None
    return not isinstance(records, dict) or any(
        not isinstance(r, dict) or r.get("status") == "error" for r in records.values())


def _close(a: Any, b: float) -> bool:
    return isinstance(a, (int, float)) and not isinstance(a, bool) and (
        a == b or abs(a - b) <= REVERIFY_REL_TOL * max(abs(a), abs(b)))


def _verified_draw(obj: Any, seed: int, config: dict, scenario: Scenario) -> dict | None:
    """A stored draw whose every record matches its re-evaluated decision, else None.

    Checks the seed, the configuration (this draw format), that every method has a record
    without an error, and, re-evaluating each stored (q, P, X) with
    :func:`casadi_uav.evaluate` on ``scenario``: the energies, the feasibility and a status
    consistent with it. The winner is recomputed from the verified records.
    """
    if not isinstance(obj, dict) or obj.get("seed") != seed or obj.get("config") != config:
        return None
    records = obj.get("records")
    if not isinstance(records, dict) or set(records) != set(config["methods"]):
        return None
    # A draw where a solver raised (status "error") is recomputed on resume: a crash may be
    # transient, and an infeasible/failed verdict is the only result kept as final.
    if _has_errors(obj):
        return None
    for rec in records.values():
        decision = rec.get("decision")
        if not isinstance(decision, dict):
            return None
        try:
            report = evaluate(scenario, np.array(decision["q"], float),
                              np.array(decision["P"], float),
                              complex_from_json(decision["X"], "X"))
        except (ValueError, TypeError, KeyError):
            return None
        feasible = bool(report.feasible(FEASIBILITY_TOL))
        consistent = rec.get("status") in (("success", "feasible") if feasible
                                           else ("failed", "infeasible"))
        if not (consistent and rec.get("feasible") is feasible
                and _close(rec.get("energy"), report.energy)
                and _close(rec.get("propulsion_energy"), report.propulsion_energy)
                and _close(rec.get("wpt_energy"), report.wpt_energy)):
            return None
    return {**obj, "winner": _winner(records)}


def summarize(draws: Sequence[dict], methods: Sequence[str] | None = None) -> list[dict]:
    """Mean, spread and win rate of each method over Monte-Carlo draws.

    Parameters
    ----------
    draws : list of dict
        Results of :func:`run_draw`.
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


@dataclass
class MonteCarloResult:
    """Result of :func:`monte_carlo`.

    Attributes
    ----------
    draws : list of dict
        One :func:`run_draw` result per seed, sorted by seed.
    summary : list of dict
        :func:`summarize` of the draws.
    computed, reused : list of int
        Seeds solved in this call and seeds read back from existing draw files.
    out_dir : str or None
        Output folder.
    """

    draws: list[dict]
    summary: list[dict]
    computed: list[int]
    reused: list[int]
    out_dir: str | None = None

    def records(self) -> list[dict]:
        """Flat table: one row per (seed, method), with a ``winner`` flag."""
        rows = []
        for d in self.draws:
            for method, rec in d["records"].items():
                row = {k: v for k, v in rec.items() if k != "decision"}
                rows.append({**row, "seed": d["seed"], "winner": d.get("winner") == method})
        return rows


def monte_carlo(seeds: Iterable[int], out_dir: str | os.PathLike | None = None, *,
                methods: Sequence[str] = DEFAULT_METHODS, overrides: dict | None = None,
                options: dict[str, dict] | None = None, workers: int | None = None,
                parallel: bool = True, scheduler: Any = None, progress: bool = True,
                solve_fn: SolveFn | None = None) -> MonteCarloResult:
    """Run the methods on random draws ``Scenario.generate(seed, **overrides)``.

    Parameters
    ----------
    seeds : iterable of int
        One draw per seed.
    out_dir : str or PathLike, optional
        Folder of ``study.json`` (the configuration), the draw files ``draw_<seed>.json``
        and of ``summary.csv/json``, ``records.csv``. A folder holding a study with another
        configuration is refused (:class:`StudyConfigError`, nothing is changed). A draw
        whose file exists, matches and re-evaluates to its stored numbers is read back
        instead of solved (resume); a draw where a solver raised never replaces a finished
        draw file. ``None``: keep in memory only.
    methods : sequence of str
        Subset of :data:`casadi_uav.METHODS`.
    overrides : dict, optional
        Keywords of :meth:`Scenario.generate` (e.g. ``{"N": 4, "t_move": 1.5}``).
    options : dict, optional
        ``{method: options}`` (options dataclass or dict of its fields).
    workers : int, optional
        Number of worker processes (default: ``os.cpu_count()``, at most the number of draws
        to solve).
    parallel : bool
        Use worker processes ('spawn' context); ``False`` solves in this process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``"tcp://host:port"``) or a ``distributed.Client``: draws are
        submitted to that cluster instead of local processes.
    progress : bool
        tqdm progress bar on stderr.
    solve_fn : callable, optional
        Replacement of :func:`solve_method`; must be picklable (a module-level function) for
        worker processes.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    StudyConfigError
        ``out_dir`` holds a study with another configuration (names the differences).
    StudyInterrupted
        Ctrl-C: pending draws cancelled, finished draw files kept, summary files untouched.
    """
    seeds = [int(s) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ValueError("seeds must be distinct")
    methods = _check_methods(methods)
    overrides = dict(overrides or {})
    options = _plain_options(options)
    Scenario.generate(seeds[0] if seeds else 0, **overrides)  # validate overrides up front
    config = study_config(overrides, methods, options)
    out = os.fspath(out_dir) if out_dir is not None else None
    if out is not None:
        os.makedirs(out, exist_ok=True)
        _check_folder(out, config)

    done: dict[int, dict] = {}
    reused: list[int] = []
    if out is not None:
        for seed in seeds:
            path = draw_path(out, seed)
            if os.path.exists(path):
                try:
                    obj = read_json(path)
                except ValueError:  # truncated or unreadable: recomputed
                    continue
                verified = _verified_draw(obj, seed, config,
                                          Scenario.generate(seed, **overrides))
                if verified is not None:
                    done[seed] = verified
                    reused.append(seed)
    todo = [s for s in seeds if s not in done]
    tasks = [{"seed": s, "overrides": overrides, "methods": list(methods),
              "options": config["options"], "config": config, "solve_fn": solve_fn}
             for s in todo]

    def finish(result: dict) -> None:
        done[result["seed"]] = result
        if out is not None:
            path = draw_path(out, result["seed"])
            if _has_errors(result) and _finished_file(path):
                # a failed draw never replaces a finished one: it goes next to it
                path = os.path.join(out, FAILED_DRAW_FILE.format(seed=result["seed"]))
            write_json(path, result)

    try:
        with _progress(len(seeds), progress, "monte carlo") as bar:
            bar.update(len(reused))
            if not tasks:
                pass
            elif scheduler is not None:
                _run_dask(tasks, scheduler, finish, bar)
            elif parallel and len(tasks) > 1 and (workers is None or workers > 1):
                _run_processes(tasks, workers, finish, bar)
            else:
                for task in tasks:
                    finish(run_draw(task))
                    bar.update(1)
    except KeyboardInterrupt:
        kept = [s for s in done if not _has_errors(done[s])]
        raise StudyInterrupted(kept, out) from None

    draws = [done[s] for s in sorted(done)]
    summary = summarize(draws, methods)
    result = MonteCarloResult(draws=draws, summary=summary, computed=sorted(todo),
                              reused=sorted(reused), out_dir=out)
    if out is not None:
        with ResultSet(out) as files:  # the three files are written together or not at all
            write_csv(os.path.join(out, "summary.csv"), summary, into=files)
            write_csv(os.path.join(out, "records.csv"), result.records(), into=files)
            write_json(os.path.join(out, "summary.json"), {"config": config, "seeds": seeds,
                                                           "summary": summary}, into=files)
    return result


def _finished_file(path: str) -> bool:
    """True when ``path`` holds a readable draw without solver errors."""
    if not os.path.exists(path):
        return False
    try:
        return not _has_errors(read_json(path))
    except ValueError:
        return False


def _watch_parent(parent_pid: int) -> None:
    """Worker thread: exit the worker process as soon as its parent is gone (SIGKILL of the
    parent leaves no orphans; a new parent, init or a subreaper, has another pid)."""
    while True:
        time.sleep(WATCHDOG_PERIOD)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_init(parent_pid: int) -> None:
    """Initializer of every pool worker: ignore Ctrl-C outside a solve (the parent decides;
    a solve running when it comes stops and raises, :mod:`casadi_uav.joint.solver`), and
    watch the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watchdog",
                     daemon=True).start()


def _stop_workers(processes: list) -> None:
    """Terminate pool workers (SIGTERM), then kill what is still alive after the grace."""
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE
    for proc in processes:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker with SIGHUP blocked in it (it blocks SIGINT
    and SIGTERM itself): a terminal that hangs up (SIGHUP to the process group, which the
    command treats as Ctrl-C) must not kill it, or it is relaunched with a warning and
    tracebacks about leaked semaphores."""
    if not hasattr(signal, "SIGHUP") or threading.current_thread() is not threading.main_thread():
        return
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP})
    try:
        resource_tracker.ensure_running()  # the child inherits the signal mask
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _run_processes(tasks: list[dict], workers: int | None, finish, bar) -> None:
    n = min(len(tasks), workers or os.cpu_count() or 1)
    _start_resource_tracker()
    pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))
    futures = [pool.submit(run_draw, task) for task in tasks]
    finished: set = set()
    try:
        for fut in as_completed(futures):
            finished.add(fut)
            finish(fut.result())
            bar.update(1)
    except BaseException:
        # Ctrl-C (here or in a worker's solve) or an error: cancel the pending draws, keep
        # those that finished meanwhile, stop the workers now rather than after their draws.
        for fut in futures:
            fut.cancel()
        processes = list((getattr(pool, "_processes", None) or {}).values())
        try:
            for fut in futures:
                if fut not in finished and fut.done() and not fut.cancelled() \
                        and fut.exception() is None:
                    finish(fut.result())
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
            _stop_workers(processes)
        raise
    pool.shutdown(wait=True)


def _run_dask(tasks: list[dict], scheduler: Any, finish, bar) -> None:
    # Dask is an optional dependency (extra "dask"): imported only when a scheduler is given.
    from distributed import Client
    from distributed import as_completed as dask_completed

    own = isinstance(scheduler, str)
    client = Client(scheduler, timeout=SCHEDULER_TIMEOUT) if own else scheduler
    futures = []
    try:
        futures = [client.submit(run_draw, task, pure=False) for task in tasks]
        for fut in dask_completed(futures):
            finish(fut.result())
            bar.update(1)
    except BaseException:
        if futures:  # Ctrl-C or an error: the pending draws are not run
            client.cancel(futures)
        raise
    finally:
        if own:
            client.close()
