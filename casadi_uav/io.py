"""Scenario and solution JSON, and CSV tables: all serialisation of the package.

Scenario JSON (exact field names, read by other tools)::

    {"K", "M", "N", "T", "B", "L", "v_max", "p_max", "kappa", "beta", "eta", "tau",
     "sigma2", "t_move": numbers,
     "R": [K], "q_start": [2], "q_end": [2], "devices": [K][2],
     "h": {"real": [N][K][M], "imag": [N][K][M]},
     "H_si": {"real": [N][M][M], "imag": [N][M][M]},
     "harvester": {"model": "logistic", "a": 1/W, "b": W, "p_sat": W}   (optional; absent
                  means the paper's linear model, {"model": "linear"}),
     "seed", "k_factor_device", "k_factor_si", "area_half_width", "name": optional metadata,
     "meta": {...}   optional free-form notes}

Any other top-level key is an error naming it (a misspelt field such as "sigma_2" must not
be solved with other physics than the file meant).

Solution JSON::

    {"scenario": <scenario object>, "method": str, "q": [N][2], "P": [N][K],
     "X": {"real": [N][M][M], "imag": ...}, "alpha": [N] (half-duplex designs only),
     "energy", "propulsion_energy", "wpt_energy": J,
     "status": str, "converged": bool, ...extra keys (solver_status, iterations, timings,
     violations, info: {history, diagnosis, ...})}

Loading a solution re-evaluates its decision and applies the package's verdict
(:func:`casadi_uav.solution.verdict`) at the package's own tolerance: the stored ``status``
only tells whether the solver converged ("success"), a stored ``tol`` is informative only.

Every write is atomic and durable (:func:`atomic_write_bytes`): a temporary file in the same
folder, flushed and fsynced, renamed over the destination with ``os.replace``, then the folder
is fsynced; the file gets the mode the user's umask gives new files. Figures are written by
:mod:`casadi_uav.plotting` through the same function. Output folders and files are checked
before any solving (:func:`check_output_folder`, :func:`check_output_file`).
:func:`deferred_interrupt` holds a Ctrl-C until a set of result files is completely written.
Python's ``json`` writes floats with ``repr``, so a round trip is exact.
"""

from __future__ import annotations

import contextlib
import csv
import io as _io
import json
import math
import os
import signal
import tempfile
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np

from .model import FEASIBILITY_TOL
from .scenario import EXTRA_KEYS, Scenario
from .solution import Solution

__all__ = ["save_scenario", "load_scenario", "save_solution", "load_solution", "scenario_to_dict",
           "scenario_from_dict", "solution_to_dict", "solution_from_dict", "write_json",
           "read_json", "write_csv", "read_csv", "check_output_folder", "check_output_file",
           "OutputPathError", "ScenarioFileError", "deferred_interrupt", "atomic_write_text",
           "json_ready"]

SCALAR_FIELDS = ("K", "M", "N", "T", "B", "L", "v_max", "p_max", "kappa", "beta", "eta", "tau",
                 "sigma2", "t_move")
ARRAY_FIELDS = ("R", "q_start", "q_end", "devices")
COMPLEX_FIELDS = ("h", "H_si")
REQUIRED_FIELDS = SCALAR_FIELDS + ARRAY_FIELDS + COMPLEX_FIELDS
#: Fields that may be absent (then their default applies).
OPTIONAL_FIELDS = ("harvester",)
#: Every top-level key a scenario file may have.
KNOWN_FIELDS = REQUIRED_FIELDS + OPTIONAL_FIELDS + EXTRA_KEYS

_UMASK_LOCK = threading.Lock()


class ScenarioFileError(ValueError):
    """A scenario or solution file that cannot be read: names the file and the field."""


class OutputPathError(ValueError):
    """An output path that cannot be written: names the path and the reason."""


def _new_file_mode() -> int:
    """The mode ``open()`` gives a new file: 0o666 without the bits of the user's umask."""
    try:  # Linux: read the umask without changing it
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return 0o666 & ~mask


def _fsync_folder(folder: str) -> None:
    """fsync a folder, so that a rename in it survives a power cut (best effort)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a folder
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably.

    A temporary file in the same folder is written, flushed and fsynced, given the mode of
    the user's umask (like any new file), renamed over ``path`` (``os.replace``), and the
    folder is fsynced. On any error (or Ctrl-C) the temporary file is removed and an existing
    ``path`` keeps its old content.

    Parameters
    ----------
    path : str or PathLike
        Destination; its folder is created if missing.
    data : bytes
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.basename(path), dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _new_file_mode())  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_folder(folder)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write_bytes`).

    Parameters
    ----------
    path : str or PathLike
        Destination; its folder is created if missing.
    text : str
        Content (UTF-8).
    """
    atomic_write_bytes(path, text.encode("utf-8"))


def check_output_folder(path: str | os.PathLike) -> str:
    """Make sure result files can be written in folder ``path``, before any work is done.

    Creates the folder (and its parents) if missing and writes and removes a probe file in
    it, so a read-only folder or file system, a missing permission or a path under a regular
    file is found at once (``os.access`` is not enough: it says yes to root and to some
    read-only places).

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    OutputPathError
        Naming the path and the reason.
    """
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputPathError(f"'{path}' exists and is not a folder")
    ancestor = os.path.abspath(path)
    while not os.path.exists(ancestor) and os.path.dirname(ancestor) != ancestor:
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        raise OutputPathError(f"'{path}' would be inside '{ancestor}', which is a file, not a "
                              "folder")
    try:
        os.makedirs(path, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(f"cannot write in '{path}' ({exc.strerror or exc})") from None
    return path


def check_output_file(path: str | os.PathLike) -> str:
    """Make sure a result file can be written at ``path`` (see :func:`check_output_folder`).

    Raises
    ------
    OutputPathError
        ``path`` is a folder, or its folder cannot be created or written in.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise OutputPathError(f"'{path}' is a folder, but a file is expected")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise OutputPathError(f"'{path}' would be inside '{folder}', which is a file, not a "
                              "folder")
    check_output_folder(folder)
    return path


@contextlib.contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold a Ctrl-C (SIGINT) until the block ends, then raise ``KeyboardInterrupt``.

    Used around the writing of a set of result files, so that an interrupt never leaves a
    half-replaced set (e.g. a new ``sweep.csv`` next to an old ``sweep.json``). Outside the
    main thread (where Python delivers signals) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt("interrupted while writing results (the files were completed)")


def json_ready(value: Any) -> Any:
    """Convert NumPy values into JSON-ready Python values (complex as real/imag dicts,
    NaN as null, +-inf as "inf"/"-inf")."""
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return json_ready(complex_to_json(value))
        return json_ready(value.tolist())
    if isinstance(value, (np.floating,)):
        value = float(value)  # then the non-finite rule below (NaN -> null, inf -> "inf")
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` (NumPy values allowed) as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(json_ready(obj), indent=1, allow_nan=False) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file; raise :class:`ScenarioFileError` with the file name on failure."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: file not found") from None
    except json.JSONDecodeError as exc:
        raise ScenarioFileError(f"{path}: malformed JSON ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioFileError(f"{path}: cannot read ({exc})") from None


def complex_to_json(arr: np.ndarray) -> dict:
    """Complex array as ``{"real": nested list, "imag": nested list}``."""
    arr = np.asarray(arr, complex)
    return {"real": np.real(arr).tolist(), "imag": np.imag(arr).tolist()}


def complex_from_json(obj: Any, name: str = "array") -> np.ndarray:
    """Inverse of :func:`complex_to_json`; raises ``ValueError`` naming ``name``."""
    if not isinstance(obj, dict) or set(obj) != {"real", "imag"}:
        raise ValueError(f"field '{name}' must be an object with exactly the keys "
                         f"'real' and 'imag'")
    re = _numeric_array(obj["real"], f"{name}.real")
    im = _numeric_array(obj["imag"], f"{name}.imag")
    if re.shape != im.shape:
        raise ValueError(f"field '{name}': real part has shape {re.shape} but imaginary part "
                         f"{im.shape}")
    out = np.empty(re.shape, complex)  # (re + 1j * im would turn inf * 0j into NaN)
    out.real, out.imag = re, im
    return out


def _numeric_array(value: Any, name: str) -> np.ndarray:
    def check(v: Any) -> None:
        if isinstance(v, list):
            for item in v:
                check(item)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"field '{name}' must contain only numbers, found {v!r}")

    check(value)
    try:
        arr = np.array(value, dtype=float)
    except ValueError:
        raise ValueError(f"field '{name}' is a ragged (non-rectangular) list") from None
    return arr


def scenario_to_dict(scenario: Scenario) -> dict:
    """Scenario JSON object (see module docstring) as a dict."""
    out: dict[str, Any] = {}
    for name in SCALAR_FIELDS:
        out[name] = getattr(scenario, name)
    for name in ARRAY_FIELDS:
        out[name] = getattr(scenario, name).tolist()
    for name in COMPLEX_FIELDS:
        out[name] = complex_to_json(getattr(scenario, name))
    if not scenario.harvester.linear:  # absent = linear: files of linear scenarios unchanged
        out["harvester"] = scenario.harvester.to_dict()
    for key, value in scenario.extras.items():
        if key not in out:
            out[key] = json_ready(value)
    return out


def scenario_from_dict(obj: Any) -> Scenario:
    """Build a :class:`Scenario` from its JSON object, validating every field.

    Raises
    ------
    ValueError
        Naming the missing, mistyped or invalid field.
    """
    if not isinstance(obj, dict):
        raise ValueError(f"a scenario must be a JSON object, got {type(obj).__name__}")
    missing = [name for name in REQUIRED_FIELDS if name not in obj]
    unknown = [str(name) for name in obj if name not in KNOWN_FIELDS]
    if unknown:
        also = f" (and field(s) {', '.join(missing)} are missing)" if missing else ""
        raise ValueError(f"scenario has unknown field(s) {', '.join(unknown)}{also}: not a "
                         f"field of this version; known fields are {', '.join(KNOWN_FIELDS)}"
                         " (free-form notes go into the object 'meta')")
    if missing:
        raise ValueError(f"scenario is missing field(s): {', '.join(missing)}")
    kwargs: dict[str, Any] = {}
    for name in SCALAR_FIELDS:
        value = obj[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"scenario field '{name}' must be a number, got {value!r}")
        kwargs[name] = value
    for name in ARRAY_FIELDS:
        kwargs[name] = _numeric_array(obj[name], name)
    for name in COMPLEX_FIELDS:
        kwargs[name] = complex_from_json(obj[name], name)
    kwargs["harvester"] = obj.get("harvester")
    kwargs["extras"] = {k: v for k, v in obj.items() if k in EXTRA_KEYS}
    return Scenario(**kwargs)


# --------------------------------------------------------------------------- solutions
def solution_to_dict(solution: Solution) -> dict[str, Any]:
    """Solution JSON object (module docstring) as a dict.

    Parameters
    ----------
    solution : Solution

    Returns
    -------
    dict
    """
    r = solution.report
    return {
        "scenario": scenario_to_dict(solution.scenario),
        "method": solution.method,
        "q": solution.q.tolist(),
        "P": solution.P.tolist(),
        "X": complex_to_json(solution.X),
        "energy": r.energy,
        "propulsion_energy": r.propulsion_energy,
        "wpt_energy": r.wpt_energy,
        "status": solution.status,
        "converged": solution.converged,
        "solver_status": solution.solver_status,
        "iterations": int(solution.iterations),
        "build_time": float(solution.build_time),
        "solve_time": float(solution.solve_time),
        "max_violation": r.max_violation,
        "violations": dict(r.violations),
        "feasible": bool(solution.feasible),
        "bits": r.bits.tolist(),
        "tol": FEASIBILITY_TOL,
        **({} if solution.alpha is None else {"alpha": solution.alpha.tolist()}),
        "info": solution.info,
    }


def solution_from_dict(obj: Any) -> Solution:
    """Rebuild a solution from its JSON object: the report and the status are recomputed.

    The solver's convergence claim is the stored ``converged`` (files without it: stored
    status ``"success"``); feasibility is judged again by the evaluator at the package's
    tolerance, whatever the file says.

    Raises
    ------
    ValueError
        Naming the missing or invalid field.
    """
    if not isinstance(obj, dict):
        raise ValueError("a solution must be a JSON object")
    for key in ("scenario", "method", "q", "P", "X", "status"):
        if key not in obj:
            raise ValueError(f"solution is missing field '{key}'")
    scenario = scenario_from_dict(obj["scenario"])
    converged = obj.get("converged", obj["status"] == "success")
    if not isinstance(converged, bool):
        raise ValueError(f"solution field 'converged' must be true or false, got {converged!r}")
    info = obj.get("info", {})
    if not isinstance(info, dict):
        raise ValueError("solution field 'info' must be an object")
    alpha = _numeric_array(obj["alpha"], "alpha") if obj.get("alpha") is not None else None
    return Solution(
        scenario=scenario, method=str(obj["method"]),
        q=_numeric_array(obj["q"], "q"), P=_numeric_array(obj["P"], "P"),
        X=complex_from_json(obj["X"], "X"), converged=converged,
        solver_status=str(obj.get("solver_status", "")),
        iterations=int(obj.get("iterations", 0)),
        build_time=float(obj.get("build_time", 0.0)),
        solve_time=float(obj.get("solve_time", 0.0)), info=dict(info), alpha=alpha)


def save_solution(solution: Solution, path: str | os.PathLike, *,
                  replace_with_failure: bool = False) -> str:
    """Write the solution JSON to ``path`` atomically; return the path written.

    An existing result is never silently replaced by a failed run: when ``solution`` is not
    ``ok`` (status ``failed``/``infeasible``) and ``path`` already exists, it is written next
    to it as ``<name>.failed.json`` instead (unless ``replace_with_failure``).

    Parameters
    ----------
    solution : Solution
    path : str or PathLike
        Destination file.
    replace_with_failure : bool
        Overwrite an existing file even with a failed result.

    Returns
    -------
    str
        The path actually written.
    """
    path = os.fspath(path)
    if not solution.ok and os.path.exists(path) and not replace_with_failure:
        stem = path[:-5] if path.endswith(".json") else path
        path = stem + ".failed.json"
    write_json(path, solution_to_dict(solution))
    return path


def load_solution(path: str | os.PathLike) -> Solution:
    """Read a solution JSON file (re-verified, :func:`solution_from_dict`).

    Raises
    ------
    ScenarioFileError
        With the file name and the reason.
    """
    try:
        return solution_from_dict(read_json(path))
    except ScenarioFileError:
        raise
    except (ValueError, TypeError) as exc:
        raise ScenarioFileError(f"{os.fspath(path)}: {exc}") from None


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> None:
    """Write the scenario JSON to ``path`` atomically."""
    write_json(path, scenario_to_dict(scenario))


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read a scenario JSON file.

    Raises
    ------
    ScenarioFileError
        With the file name and the reason (missing file, malformed JSON, bad field).
    """
    obj = read_json(path)
    try:
        return scenario_from_dict(obj)
    except ScenarioFileError:
        raise
    except ValueError as exc:
        raise ScenarioFileError(f"{os.fspath(path)}: {exc}") from None


# --------------------------------------------------------------------------- tables (CSV)
def write_csv(path: str | os.PathLike, rows: list[dict], fieldnames: list[str] | None = None
              ) -> None:
    """Write a list of flat dicts as CSV (header row first), atomically.

    Parameters
    ----------
    path : str or PathLike
        Destination file.
    rows : list of dict
        One dict per row; values are written with ``repr`` for floats (exact round trip),
        missing keys as empty cells.
    fieldnames : list of str, optional
        Column order; default: keys in order of first appearance over all rows.
    """
    if fieldnames is None:
        fieldnames = []
        for row in rows:
            for key in row:
                if key not in fieldnames:
                    fieldnames.append(key)
    buf = _io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fieldnames, extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_cell(row.get(k)) for k in fieldnames})
    atomic_write_text(path, buf.getvalue())


def _csv_cell(value: Any) -> Any:
    value = json_ready(value)
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def read_csv(path: str | os.PathLike) -> list[dict]:
    """Read a CSV file written by :func:`write_csv`; numeric cells become int/float.

    Raises
    ------
    ScenarioFileError
        If the file is missing or unreadable.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioFileError(f"{path}: cannot read ({exc})") from None
    return [{k: _parse_cell(v) for k, v in row.items()} for row in rows]


def _parse_cell(text: str | None) -> Any:
    if text is None or text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text

