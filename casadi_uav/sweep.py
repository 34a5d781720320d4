"""Energy versus moving time t (Fig. 2 and Fig. 3 of the paper).

:func:`sweep_t` solves each method at each moving time t on one scenario (the channel draw,
the devices and every other parameter stay those of the scenario): the methods with the
warm-start capability (the joint NLP) start each t from their own result at the previous t;
the benchmarks and the SCA are solved at each t from their own starts. A solver that raises
is a data point (status ``"error"``), not a stop.

:class:`SweepResult` holds one flat record per (t, method), the SCA's energy after each
complete outer loop (Fig. 3), and reads back the ``sweep.json`` it writes, validating every
row like any file read from disk (:func:`SweepResult.from_dict`). Energies are J, times s.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .io import ResultSet, read_json, write_csv, write_json
from .methods import METHODS
from .records import (
    DEFAULT_METHODS,
    SolveFn,
    check_methods,
    check_methods_accept,
    error_record,
    plain_options,
    progress_bar,
    solution_outer_energies,
    solution_record,
    solve_method,
)
from .scenario import Scenario
from .solution import STATUSES, Solution

__all__ = [
    "DEFAULT_T_VALUES",
    "FIG3_METHOD",
    "FIG3_REFERENCE",
    "check_t_values",
    "convergence_stem",
    "crossing_points",
    "SweepResult",
    "sweep_t",
]

#: Moving times t of the default sweep, s (Fig. 2: 0.5 s to 3 s, 11 points).
DEFAULT_T_VALUES = tuple(float(t) for t in np.linspace(0.5, 3.0, 11))
#: Fig. 3 of the paper is the convergence of its Algorithm 1: this method's outer-loop
#: energies are ``fig3_convergence``; other methods with outer loops get
#: ``fig3_convergence_<method>``.
FIG3_METHOD = "sca-paper"
#: The dashed reference of Fig. 3 at each t: our joint NLP's energy.
FIG3_REFERENCE = "joint"
#: Largest energy a row read back may carry, J. Every energy of the accepted ranges is far
#: below it (the largest propulsion term, tau v_max^2 t per flight over 4,097 flights, is
#: about 4e20 J); a file with more is not a result of this package, and 1e308 would overflow
#: the figures' log axes.
ENERGY_LIMIT = 1e30
#: Statuses a sweep row may have: the project statuses, and "error" (the solver raised).
ROW_STATUSES = (*STATUSES, "error")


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


def convergence_stem(method: str) -> str:
    """File stem of the Fig. 3 panel of ``method`` (a name of :data:`casadi_uav.METHODS`):
    ``fig3_convergence`` for :data:`FIG3_METHOD`, else ``fig3_convergence_<method>``."""
    return "fig3_convergence" if method == FIG3_METHOD else f"fig3_convergence_{method}"


def check_t_values(t_values: Sequence[float]) -> list[float]:
    """The moving times of a sweep, sorted: at least one, each finite and > 0, none repeated.

    Parameters
    ----------
    t_values : sequence of float
        Moving times t, s.

    Returns
    -------
    list of float
        Sorted increasingly.

    Raises
    ------
    ValueError
        Naming the bad or repeated values.
    """
    values = list(t_values)
    if not values or any(isinstance(t, bool) or not isinstance(t, (int, float, np.number))
                         or not (t > 0 and math.isfinite(t)) for t in values):
        raise ValueError(f"t_values must be finite moving times > 0 s, got {values}")
    t_sorted = sorted(float(t) for t in values)
    repeated = sorted({t for t in t_sorted if t_sorted.count(t) > 1})
    if repeated:
        raise ValueError(f"t_values repeat {', '.join(f'{t:g}' for t in repeated)} s")
    return t_sorted


@dataclass
class SweepResult:
    """Result of :func:`sweep_t`.

    Attributes
    ----------
    rows : list of dict
        One :func:`casadi_uav.records.solution_record` per (t, method), with column
        ``t_move`` (s).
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

    @property
    def failed_rows(self) -> list[dict]:
        """The rows without a feasible result."""
        return [r for r in self.rows if not r["feasible"]]

    def convergence_panels(self) -> list[tuple[str, dict[float, list[float]],
                                               dict[float, float]]]:
        """What Fig. 3 draws: ``(file stem, {t: outer-loop energies}, {t: reference J})``.

        One panel per method with outer loops (:data:`FIG3_METHOD` is ``fig3_convergence``,
        another method ``fig3_convergence_<method>``), each against the feasible energies of
        :data:`FIG3_REFERENCE` at the same t (empty when it was not swept).
        """
        reference = {r["t_move"]: r["energy"] for r in self.rows
                     if r["method"] == FIG3_REFERENCE and r["feasible"]}
        return [(convergence_stem(method), hist, reference)
                for method, hist in self.histories.items()]

    def to_dict(self) -> dict:
        """JSON object ``{"config", "rows", "histories"}`` (t keys as strings)."""
        hist = {s: {repr(float(t)): list(v) for t, v in h.items()}
                for s, h in self.histories.items()}
        return {"config": self.config, "rows": self.rows, "histories": hist}

    @classmethod
    def from_dict(cls, obj: Any) -> SweepResult:
        """Inverse of :meth:`to_dict`, validating what it reads (a file is untrusted data).

        Every row must name a method of :data:`casadi_uav.METHODS`, a moving time > 0 s, a
        status, a boolean ``feasible``, and energies that are numbers >= 0 (null or NaN
        where there is no result); every history a list of such energies per moving time.

        Raises
        ------
        ValueError
            Naming the field, e.g. ``rows[3].t_move``.
        """
        if not isinstance(obj, dict) or not isinstance(obj.get("rows"), list):
            raise ValueError("a sweep result must be a JSON object with a list 'rows'")
        rows = [_checked_row(row, i) for i, row in enumerate(obj["rows"])]
        histories = obj.get("histories", {})
        if not isinstance(histories, dict):
            raise ValueError("field 'histories' must be an object {method: {t: energies}}")
        hist: dict[str, dict[float, list[float]]] = {}
        for method, by_t in histories.items():
            where = f"histories.{method}"
            if method not in METHODS:
                raise ValueError(f"field '{where}': unknown method {method!r}")
            if not isinstance(by_t, dict):
                raise ValueError(f"field '{where}' must be an object {{t: energies}}")
            hist[method] = {}
            for key, values in by_t.items():
                try:
                    t = float(key)
                except ValueError:
                    raise ValueError(f"field '{where}': key {key!r} is not a moving time")\
                        from None
                if not (t > 0 and math.isfinite(t)) or not isinstance(values, list):
                    raise ValueError(f"field '{where}.{key}' must be a list of energies at a "
                                     "moving time > 0 s")
                hist[method][t] = [_energy(v, f"{where}.{key}[{j}]")
                                   for j, v in enumerate(values)]
        config = obj.get("config", {})
        if not isinstance(config, dict):
            raise ValueError("field 'config' must be an object")
        _check_claims(rows, config)
        return cls(rows=rows, histories=hist, config=dict(config))

    def save(self, folder: str | os.PathLike, stem: str = "sweep", *,
             into: ResultSet | None = None) -> list[str]:
        """Write ``<stem>.csv`` and ``<stem>.json`` in ``folder``, both or neither.

        Parameters
        ----------
        folder : str or PathLike
        stem : str
            File name without the extension.
        into : ResultSet, optional
            Stage both files in this result set (written with the rest of it, e.g. the
            figures); without it the two files are a set of their own.

        Returns
        -------
        list of str
            The CSV and the JSON path.
        """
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
        """Read and validate a ``sweep.json`` written by :meth:`save`.

        Raises
        ------
        casadi_uav.io.ScenarioFileError
            Unreadable file or malformed JSON (names the file).
        ValueError
            A bad field (:meth:`from_dict`).
        """
        return cls.from_dict(read_json(path))


def _energy(value: Any, where: str, *, feasible: bool = True) -> float:
    """An energy read from a file: a finite number, >= 0 J for a feasible result (a result
    that is not feasible may also have none: null or NaN)."""
    if value is None and not feasible:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"field '{where}' must be a number, got {value!r}")
    value = float(value)
    if math.isnan(value) and not feasible:
        return value
    if not math.isfinite(value) or (feasible and value < 0) or abs(value) > ENERGY_LIMIT:
        raise ValueError(f"field '{where}' = {value!r} must be a finite energy"
                         + (" >= 0 J" if feasible else " (J) or null")
                         + f", at most {ENERGY_LIMIT:g} J (sweep.ENERGY_LIMIT)")
    return value


def _checked_row(row: Any, index: int) -> dict:
    where = f"rows[{index}]"
    if not isinstance(row, dict):
        raise ValueError(f"field '{where}' must be an object")
    for key in ("method", "t_move", "status", "feasible", "energy"):
        if key not in row:
            raise ValueError(f"field '{where}' has no '{key}'")
    if row["method"] not in METHODS:
        raise ValueError(f"field '{where}.method': unknown method {row['method']!r}")
    t = row["t_move"]
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not (
            t > 0 and math.isfinite(t)):
        raise ValueError(f"field '{where}.t_move' = {t!r} must be a moving time > 0 s")
    if row["status"] not in ROW_STATUSES:
        raise ValueError(f"field '{where}.status' = {row['status']!r} is not one of "
                         f"{', '.join(ROW_STATUSES)}")
    if not isinstance(row["feasible"], bool):
        raise ValueError(f"field '{where}.feasible' must be true or false")
    out = dict(row)
    out["t_move"] = float(t)
    for key in ("energy", "propulsion_energy", "wpt_energy"):
        if key in row:
            out[key] = _energy(row[key], f"{where}.{key}", feasible=row["feasible"])
    return out


#: Relative tolerance of a row's energy against its propulsion plus WPT energy (the
#: evaluator's own sum, written with 17 digits).
SUM_TOL = 1e-9


def _check_claims(rows: list[dict], config: dict) -> None:
    """What the rows of a sweep file claim and can be checked without solving again: each
    energy is its propulsion plus its WPT energy, each (method, t) appears once, and a row's
    method and moving time are among the sweep's own (``config``, when it lists them).

    A row carries no decision, so a forged row that keeps these (its energy and WPT energy
    changed together) is not caught here: the figures drawn from it are the file's numbers.
    """
    methods, t_values = config.get("methods"), config.get("t_values")
    seen = set()
    for i, row in enumerate(rows):
        where = f"rows[{i}]"
        parts = [row.get(k) for k in ("energy", "propulsion_energy", "wpt_energy")]
        if all(isinstance(v, float) and math.isfinite(v) for v in parts):
            energy, prop, wpt = parts
            if abs(energy - (prop + wpt)) > SUM_TOL * max(1.0, abs(energy)):
                raise ValueError(f"field '{where}.energy' = {energy!r} is not its "
                                 f"propulsion_energy + wpt_energy ({prop + wpt!r})")
        if isinstance(methods, list) and row["method"] not in methods:
            raise ValueError(f"field '{where}.method': {row['method']!r} is not a method of "
                             f"this sweep (config.methods: {', '.join(map(str, methods))})")
        if isinstance(t_values, list) and not any(
                isinstance(t, (int, float)) and math.isclose(row["t_move"], t, rel_tol=1e-12)
                for t in t_values):
            raise ValueError(f"field '{where}.t_move' = {row['t_move']!r} is not a moving "
                             "time of this sweep (config.t_values)")
        key = (row["method"], row["t_move"])
        if key in seen:
            raise ValueError(f"field '{where}': a second row of {key[0]} at t = {key[1]:g} s")
        seen.add(key)


def sweep_t(scenario: Scenario, t_values: Sequence[float] = DEFAULT_T_VALUES,
            methods: Sequence[str] = DEFAULT_METHODS, *, warm_start: bool = True,
            options: dict[str, Any] | None = None, keep_solutions: bool = False,
            progress: bool = True, solve_fn: SolveFn = solve_method) -> SweepResult:
    """Energy of each method versus moving time t (Fig. 2), SCA convergence (Fig. 3).

    The channel draw, devices and every other parameter stay those of ``scenario``; only
    ``t_move`` changes. Runs in this process (the warm-start chain is sequential).

    Parameters
    ----------
    scenario : Scenario
    t_values : sequence of float
        Moving times t, s (:func:`check_t_values`: sorted increasingly, none repeated;
        default 0.5..3 s, 11 points).
    methods : sequence of str
        Names of :data:`casadi_uav.METHODS` (:func:`casadi_uav.records.check_methods`: none
        repeated; each must accept the scenario).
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
        :func:`casadi_uav.records.solve_method` (tests pass cheap stand-ins).

    Returns
    -------
    SweepResult

    Raises
    ------
    ValueError
        Bad t values or methods (before any solving).
    """
    methods = check_methods(methods)
    t_sorted = check_t_values(t_values)
    for t in t_sorted:
        check_methods_accept(methods, scenario.replace(t_move=t))
    options = dict(options or {})
    rows: list[dict] = []
    histories: dict[str, dict[float, list[float]]] = {}
    solutions: dict[str, dict[float, Solution]] = {}
    previous: dict[str, Solution] = {}
    with progress_bar(len(t_sorted) * len(methods), progress, "sweep t") as bar:
        for t in t_sorted:
            sc = scenario.replace(t_move=t)
            for method in methods:
                chained = warm_start and METHODS[method].warm_start
                start = previous.get(method) if chained else None
                try:
                    sol = solve_fn(sc, method, warm_start=start, options=options.get(method))
                except Exception as exc:  # a solver crash is a data point, not a stop
                    rows.append(error_record(method, exc, t_move=t))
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
              "options": plain_options(options),
              "N": scenario.N, "K": scenario.K, "M": scenario.M}
    return SweepResult(rows=rows, histories=histories, solutions=solutions, config=config)
