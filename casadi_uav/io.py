"""Scenario and solution JSON, and CSV tables: all serialisation of the package.

Scenario JSON (exact field names, read by other tools)::

    {"K", "M", "N", "T", "B", "L", "v_max", "p_max", "kappa", "beta", "eta", "tau",
     "sigma2", "t_move": numbers,
     "R": [K], "q_start": [2], "q_end": [2], "devices": [K][2],
     "h": {"real": [N][K][M], "imag": [N][K][M]},
     "H_si": {"real": [N][M][M], "imag": [N][M][M]},
     "harvester": {"model": "logistic", "a": 1/W, "b": W, "p_sat": W}   (optional; absent
                  means the paper's linear model, {"model": "linear"}),
     "propulsion": {"model": "rotary-wing", "P0": W, ...}   (optional; absent means the
                  paper's quadratic model (12), {"model": "quadratic"}),
     "seed", "k_factor_device", "k_factor_si", "area_half_width", "los", "name": optional
     metadata, "meta": {...}   optional free-form notes}

The keys, their kinds and their ranges are the rows of :data:`casadi_uav.scenario.FIELDS`.
Any other top-level key is an error naming it (a misspelt field such as "sigma_2" must not
be solved with other physics than the file meant).

Reading is bounded: :func:`read_json` refuses a file larger than :data:`MAX_FILE_BYTES`
(read in chunks, so ``/dev/zero`` stops at the cap) or nested deeper than
:data:`MAX_JSON_DEPTH`, with a :class:`ScenarioFileError` naming the file.

Solution JSON::

    {"scenario": <scenario object>, "method": str, "q": [N][2], "P": [N][K],
     "X": {"real": [N][M][M], "imag": ...}, "alpha": [N] (half-duplex designs only),
     "fractions": [N][3] (hybrid designs only: WPT only, simultaneous, upload only),
     "energy", "propulsion_energy", "wpt_energy": J, "state_of_charge": [2N+1] J (the
     battery's energy after each flight and slot; with battery_wh only),
     "status": str, "converged": bool, ...extra keys (solver_status, iterations, timings,
     violations, info: {history, diagnosis, ...})}

Loading a solution validates every field like a scenario file (:func:`solution_from_dict`),
re-evaluates its decision and applies the package's verdict
(:func:`casadi_uav.solution.verdict`) at the package's own tolerance: the stored ``status``
only tells whether the solver converged ("success"), a stored ``tol`` is informative only,
and a stored diagnosis or certificate of infeasibility is never read (both are recomputed).
Rows read back (e.g. sweep tables) are checked by :func:`read_rows`.

Writing (:mod:`casadi_uav.output`, re-exported here): every write is atomic and durable; the
files of one result form a :class:`ResultSet`, written together or not at all, and every
writer takes ``into=`` a set: JSON (:func:`write_json`, :func:`save_solution`,
:func:`save_scenario`), CSV (:func:`write_csv`) and figures (:mod:`casadi_uav.plotting`).
Output folders and files are checked before any solving (:func:`check_output_folder`,
:func:`check_output_file`). Python's ``json`` writes floats with ``repr``, so a round trip
is exact.
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import os
import re
import stat
from dataclasses import dataclass
from typing import Any

import numpy as np

from .model import DESIGNS, FEASIBILITY_TOL
from .output import (
    FIGURE_FORMATS,
    OutputPathError,
    ResultSet,
    ResultSetError,
    atomic_write_bytes,
    atomic_write_text,
    check_output_file,
    check_output_folder,
    deferred_interrupt,
    path_inside,
    safe_file_name,
)
from .scenario import EXTRA_KEYS, FIELDS, Scenario, json_depth
from .solution import Solution

__all__ = ["save_scenario", "load_scenario", "save_solution", "load_solution", "scenario_to_dict",
           "scenario_from_dict", "solution_to_dict", "solution_from_dict", "write_json",
           "read_json", "write_csv", "read_csv", "check_output_folder", "check_output_file",
           "OutputPathError", "ScenarioFileError", "deferred_interrupt", "atomic_write_text",
           "atomic_write_bytes", "json_ready", "ResultSet", "ResultSetError", "path_inside",
           "safe_file_name", "read_rows", "Column", "MAX_FILE_BYTES", "MAX_JSON_DEPTH",
           "FIGURE_FORMATS"]

_SCENARIO_FIELDS = tuple(s for s in FIELDS if s.group == "scenario")
#: Numbers of a scenario file (integers and real scalars), in file order.
SCALAR_FIELDS = tuple(s.name for s in _SCENARIO_FIELDS if s.kind in ("int", "scalar")
                      and s.required)
#: Keys every scenario file must have.
REQUIRED_FIELDS = tuple(s.name for s in _SCENARIO_FIELDS if s.required)
#: Fields that may be absent (then their default applies): the model objects and the
#: mission's optional fields (durations, T_max, battery_wh).
OPTIONAL_FIELDS = tuple(s.name for s in _SCENARIO_FIELDS if not s.required)
#: Every top-level key a scenario file may have.
KNOWN_FIELDS = REQUIRED_FIELDS + OPTIONAL_FIELDS + EXTRA_KEYS
#: Largest file :func:`read_json` reads, bytes (256 MiB): admits the scenario and solution
#: files of every accepted size (M^2 N <= 2^20, ``scenario.MAX_CHANNEL_ENTRIES``: at most
#: about 2^21 complex channel entries, 2^20 beam entries; K = M = 16, N = 1,024 gives 26 and
#: 41 MiB); loading a 255 MiB file took 13-23 s and 1 GiB of memory on a loaded 2-core
#: machine.
MAX_FILE_BYTES = 256 * 2**20
#: Deepest nesting :func:`read_json` accepts ({"a": [1]} is 2 levels): a solution file
#: needs 7 (solution, scenario, h, real, then slots, devices, antennas); the ``meta`` of its
#: scenario adds at most :data:`casadi_uav.scenario.META_MAX_DEPTH` = 32 to its 3.
MAX_JSON_DEPTH = 64
#: Size of each chunk :func:`read_json` reads, bytes.
_READ_CHUNK = 2**20


class ScenarioFileError(ValueError):
    """A scenario or solution file that cannot be read: names the file and the field."""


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


def write_json(path: str | os.PathLike, obj: Any, *, into: ResultSet | None = None) -> str:
    """Write ``obj`` (NumPy values allowed) as indented JSON, atomically.

    Parameters
    ----------
    path : str or PathLike
        Destination file.
    obj : object
        JSON-ready after :func:`json_ready`.
    into : ResultSet, optional
        Stage the file in this result set instead (``path`` inside its folder).

    Returns
    -------
    str
        ``path``.
    """
    return atomic_write_text(path, json.dumps(json_ready(obj), indent=1, allow_nan=False)
                             + "\n", into=into)


def _read_bounded(path: str, max_bytes: int) -> bytes:
    """The bytes of ``path``, or :class:`ScenarioFileError` once more than ``max_bytes``."""
    too_large = ScenarioFileError(f"{path}: larger than the limit of {max_bytes:,} bytes of "
                                  "a file read (io.MAX_FILE_BYTES)")
    with open(path, "rb") as fh:
        info = os.fstat(fh.fileno())
        if stat.S_ISREG(info.st_mode) and info.st_size > max_bytes:
            raise too_large
        chunks: list[bytes] = []
        total = 0
        while True:  # in chunks: a device or a pipe (e.g. /dev/zero) stops at the cap
            chunk = fh.read(min(_READ_CHUNK, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise too_large
    return b"".join(chunks)


def read_json(path: str | os.PathLike, *, max_bytes: int = MAX_FILE_BYTES,
              max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Read a JSON file (UTF-8), bounded in size and nesting depth.

    Parameters
    ----------
    path : str or PathLike
    max_bytes : int
        Largest size read, bytes (default :data:`MAX_FILE_BYTES`).
    max_depth : int
        Deepest nesting accepted (default :data:`MAX_JSON_DEPTH`; ``{"a": [1]}`` is 2),
        checked on the text before it is parsed.

    Returns
    -------
    object
        The parsed value.

    Raises
    ------
    ScenarioFileError
        Naming the file and the reason: not found, unreadable, not UTF-8, malformed, larger
        than ``max_bytes`` or nested deeper than ``max_depth`` (never a ``RecursionError``
        or a ``MemoryError`` from an endless device).
    """
    path = os.fspath(path)
    too_deep = ScenarioFileError(f"{path}: nested deeper than {max_depth} levels "
                                 "(io.MAX_JSON_DEPTH)")
    try:
        data = _read_bounded(path, max_bytes)
        text = data.decode("utf-8")
        if _text_depth(data) > max_depth:  # before parsing: no deep recursion at all
            raise too_deep
        return json.loads(text, parse_int=_json_int)
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: file not found") from None
    except json.JSONDecodeError as exc:
        raise ScenarioFileError(f"{path}: malformed JSON ({exc})") from None
    except RecursionError:
        raise too_deep from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioFileError(f"{path}: cannot read ({exc})") from None


#: Most digits of a JSON integer read as an integer; a longer one is read as a float (inf
#: beyond 1e308), so that it fails the range check of its field, which names the field
#: (Python refuses to convert integers of more than 4300 digits at all).
MAX_INT_DIGITS = 100


def _json_int(text: str) -> int | float:
    """A JSON integer literal: exact up to :data:`MAX_INT_DIGITS` digits, else a float."""
    return int(text) if len(text) <= MAX_INT_DIGITS else float(text)


#: A JSON string literal (with its escapes).
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)
#: Every byte except the brackets of JSON arrays and objects.
_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")


def _text_depth(data: bytes) -> int:
    """Deepest bracket nesting of JSON text (outside strings; {"a": [1]} is 2), in C speed:
    the strings are removed, then only the brackets kept and their running depth taken."""
    brackets = _JSON_STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    if not brackets:
        return 0
    codes = np.frombuffer(brackets, np.uint8)
    steps = np.where((codes == ord("[")) | (codes == ord("{")), 1, -1)
    return int(np.cumsum(steps).max())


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
    """Scenario JSON object (see module docstring) as a dict.

    The keys follow :data:`casadi_uav.scenario.FIELDS`; a model object at its default (the
    linear harvester, the quadratic propulsion) is not written, so such files are the same
    as before the object existed.
    """
    out: dict[str, Any] = {}
    for spec in _SCENARIO_FIELDS:
        value = getattr(scenario, spec.name)
        if not spec.required and spec.kind in ("scalar", "choice"):
            if value is not None and value != spec.default:  # absent = its default
                out[spec.name] = value
        elif spec.kind in ("int", "scalar"):
            out[spec.name] = value
        elif spec.kind == "array":
            out[spec.name] = value.tolist()
        elif spec.kind == "complex":
            out[spec.name] = complex_to_json(value)
        elif value.to_dict() != spec.default:  # an object: absent = its default
            out[spec.name] = value.to_dict()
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
    for spec in _SCENARIO_FIELDS:
        value = obj.get(spec.name)
        if not spec.required and spec.kind in ("scalar", "choice"):
            if value is None:  # absent or null: its default
                continue
            if spec.kind == "scalar" and (isinstance(value, bool)
                                          or not isinstance(value, (int, float))):
                raise ValueError(f"scenario field '{spec.name}' must be a number, got "
                                 f"{value!r}")
            kwargs[spec.name] = value
        elif spec.kind in ("int", "scalar"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"scenario field '{spec.name}' must be a number, got "
                                 f"{value!r}")
            kwargs[spec.name] = value
        elif spec.kind == "array":
            kwargs[spec.name] = _numeric_array(value, spec.name)
        elif spec.kind == "complex":
            kwargs[spec.name] = complex_from_json(value, spec.name)
        else:  # an object (absent or null: its default), validated by its class
            kwargs[spec.name] = value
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
        **_decision_entry(solution),
        "durations": r.durations.tolist(),
        "flight_times": r.flight_times.tolist(),
        **({} if r.state_of_charge is None
           else {"state_of_charge": r.state_of_charge.tolist()}),
        "info": solution.info,
    }


def _decision_entry(solution: Solution) -> dict[str, Any]:
    """The design's decision value under its key (``alpha``, ``fractions``), or nothing."""
    key = solution.design.key
    return {} if key is None else {key: getattr(solution, key).tolist()}


#: The keys of the designs' decision values in a solution file (:attr:`Design.key`).
DECISION_KEYS = tuple(d.key for d in DESIGNS.values() if d.key is not None)
#: Every key of a solution file: (required, kind). Kinds: "object" (the scenario), "text" (a
#: non-empty string), "string", "bool", "count" (an integer >= 0), "time" (a finite number
#: >= 0, s), "stored" (a number recomputed on load: a number, null for NaN, "inf"/"-inf"),
#: "stored_list", "stored_map", "real" / "complex" (decision arrays), "info" (an object).
SOLUTION_KEYS: dict[str, tuple[bool, str]] = {
    "scenario": (True, "object"), "method": (True, "text"), "q": (True, "real"),
    "P": (True, "real"), "X": (True, "complex"), "status": (True, "text"),
    "energy": (False, "stored"), "propulsion_energy": (False, "stored"),
    "wpt_energy": (False, "stored"), "converged": (False, "bool"),
    "solver_status": (False, "string"), "iterations": (False, "count"),
    "build_time": (False, "time"), "solve_time": (False, "time"),
    "max_violation": (False, "stored"), "violations": (False, "stored_map"),
    "feasible": (False, "bool"), "bits": (False, "stored_list"), "tol": (False, "stored"),
    **{key: (False, "real") for key in DECISION_KEYS}, "durations": (False, "real"),
    "flight_times": (False, "real"), "state_of_charge": (False, "stored_list"),
    "info": (False, "info"),
}
#: Largest magnitude of a decision entry read from a file (q in m, P and X in W, the slot
#: fractions): far beyond any decision of the accepted ranges (coordinates <= 1e6 m plus at
#: most 4,097 flights of v_max t <= 1e8 m, powers <= P_max <= 1e6 W), small enough that the
#: evaluator and the figures stay finite.
DECISION_LIMIT = 1e12
#: Keys of a solution's ``info`` that are never read from a file: the certified verdict and
#: the diagnosis are recomputed from the scenario when the solution is built.
RECOMPUTED_INFO = ("diagnosis", "infeasibility_certified")
#: Deepest nesting of a solution's ``info`` object (levels, :func:`json_depth`).
INFO_MAX_DEPTH = 32


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def _stored_number(value: Any) -> bool:
    """A number as :func:`json_ready` writes one: a number, null (NaN) or "inf"/"-inf"."""
    return value is None or value in ("inf", "-inf") or _is_number(value)


def _check_solution_field(name: str, kind: str, value: Any) -> None:
    def fail(rule: str) -> None:
        raise ValueError(f"solution field '{name}' {rule}, got {value!r:.80}")

    if kind in ("text", "string"):
        if not isinstance(value, str) or (kind == "text" and not value.strip()):
            fail("must be a non-empty string" if kind == "text" else "must be a string")
    elif kind == "bool":
        if not isinstance(value, bool):
            fail("must be true or false")
    elif kind == "count":
        if not _is_number(value) or not math.isfinite(value) or value < 0 or (
                value != int(value)):
            fail("must be a finite integer >= 0")
    elif kind == "time":
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            fail("must be a finite number >= 0 (s)")
    elif kind == "stored":
        if not _stored_number(value):
            fail("must be a number")
    elif kind == "stored_list":
        if not isinstance(value, list) or not all(_stored_number(v) for v in value):
            fail("must be a list of numbers")
    elif kind == "stored_map":
        if not isinstance(value, dict) or not all(_stored_number(v) for v in value.values()):
            fail("must be an object of numbers")
    elif kind == "info":
        if not isinstance(value, dict):
            fail("must be an object")
        if json_depth(value, INFO_MAX_DEPTH) > INFO_MAX_DEPTH:
            raise ValueError(f"solution field 'info' is nested deeper than {INFO_MAX_DEPTH} "
                             "levels (io.INFO_MAX_DEPTH)")


def _decision_array(obj: dict, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = (complex_from_json(obj[name], name) if name == "X"
           else _numeric_array(obj[name], name))
    if arr.shape != shape:
        raise ValueError(f"solution field '{name}' has shape {arr.shape}, but its scenario "
                         f"needs {shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"solution field '{name}': every entry must be finite")
    if arr.size and float(np.max(np.abs(arr))) > DECISION_LIMIT:
        raise ValueError(f"solution field '{name}': every entry must be at most "
                         f"{DECISION_LIMIT:g} in magnitude (io.DECISION_LIMIT), found "
                         f"{float(np.max(np.abs(arr))):.3g}")
    return arr


def solution_from_dict(obj: Any) -> Solution:
    """Rebuild a solution from its JSON object: validated, then the report and the status are
    recomputed.

    Every key of :data:`SOLUTION_KEYS` is checked like a field of a scenario file: the scenario
    (:func:`scenario_from_dict`), ``method`` a non-empty string (whether it names a registered
    method is the caller's check), ``q`` (N, 2), ``P`` (N, K), ``X`` (N, M, M) and ``alpha``
    (N,) and ``fractions`` (N, 3) finite and of the scenario's shapes, ``converged`` a bool,
    ``iterations`` an integer >= 0, times finite and >= 0, ``info`` an object within
    :data:`INFO_MAX_DEPTH`. The solver's convergence claim is the stored ``converged`` (files
    without it: stored status ``"success"``); feasibility is judged again by the evaluator at
    the package's tolerance, whatever the file says, and a stored ``info["diagnosis"]`` and
    ``info["infeasibility_certified"]`` are dropped (:data:`RECOMPUTED_INFO`: the certified
    diagnosis is computed again from the scenario).

    Raises
    ------
    ValueError
        Naming the missing, unknown or invalid field.
    """
    if not isinstance(obj, dict):
        raise ValueError("a solution must be a JSON object")
    for key, (required, _) in SOLUTION_KEYS.items():
        if required and key not in obj:
            raise ValueError(f"solution is missing field '{key}'")
    unknown = [str(key) for key in obj if key not in SOLUTION_KEYS]
    if unknown:
        raise ValueError(f"solution has unknown field(s) {', '.join(unknown)}; known fields "
                         f"are {', '.join(SOLUTION_KEYS)}")
    scenario = scenario_from_dict(obj["scenario"])
    for key, (_, kind) in SOLUTION_KEYS.items():
        if key in obj and kind not in ("object", "real", "complex") and not (
                key in DECISION_KEYS and obj[key] is None):
            _check_solution_field(key, kind, obj[key])
    K, M, N = scenario.shape
    q = _decision_array(obj, "q", (N, 2))
    P = _decision_array(obj, "P", (N, K))
    X = _decision_array(obj, "X", (N, M, M))
    decision = {d.key: _decision_array(obj, d.key, d.value_shape(N))
                for d in DESIGNS.values() if d.key is not None and obj.get(d.key) is not None}
    for name, shape in (("durations", (N, 3)), ("flight_times", (N + 1,))):
        if obj.get(name) is not None:  # (files of before have neither: the fixed grid)
            decision[name] = _decision_array(obj, name, shape)
    converged = obj.get("converged", obj["status"] == "success")
    # a verdict read from a file is never believed: the diagnosis (its message, its P_max and
    # T, its certificate) and the certificate flag are recomputed from the scenario
    info = {k: v for k, v in obj.get("info", {}).items() if k not in RECOMPUTED_INFO}
    return Solution(
        scenario=scenario, method=obj["method"], q=q, P=P, X=X, converged=converged,
        solver_status=obj.get("solver_status", ""), iterations=int(obj.get("iterations", 0)),
        build_time=float(obj.get("build_time", 0.0)),
        solve_time=float(obj.get("solve_time", 0.0)), info=info, **decision)


def save_solution(solution: Solution, path: str | os.PathLike, *,
                  replace_with_failure: bool = False, into: ResultSet | None = None) -> str:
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
    into : ResultSet, optional
        Stage the file in this result set (written with the rest of the set).

    Returns
    -------
    str
        The path actually written.
    """
    path = os.fspath(path)
    if not solution.ok and os.path.exists(path) and not replace_with_failure:
        stem = path[:-5] if path.endswith(".json") else path
        path = stem + ".failed.json"
    write_json(path, solution_to_dict(solution), into=into)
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


def save_scenario(scenario: Scenario, path: str | os.PathLike, *,
                  into: ResultSet | None = None) -> str:
    """Write the scenario JSON to ``path`` atomically (or stage it in the set ``into``);
    return ``path``."""
    return write_json(path, scenario_to_dict(scenario), into=into)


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


# --------------------------------------------------------------------------- rows read back
@dataclass(frozen=True)
class Column:
    """One column of the rows of a result file read back (:func:`read_rows`).

    Attributes
    ----------
    kind : {"int", "number", "stored", "text", "bool", "choice", "any"}
        ``"int"`` an integer (not a bool); ``"number"`` a finite number; ``"stored"`` a
        number as :func:`json_ready` writes one (a number, null for NaN, ``"inf"``/``"-inf"``);
        ``"text"`` a non-empty string; ``"bool"`` true/false; ``"choice"`` one of
        ``choices``; ``"any"`` unchecked.
    required : bool
        Every row must have the column.
    low, high : float or None
        Range of a finite number (``"int"``, ``"number"``, ``"stored"``), both ends included.
    choices : tuple
        Accepted values of a ``"choice"`` column.
    """

    kind: str
    required: bool = True
    low: float | None = None
    high: float | None = None
    choices: tuple = ()


def _column_error(column: Column, value: Any) -> str | None:
    """Why ``value`` does not fit ``column`` (None when it fits)."""
    kind = column.kind
    if kind == "any":
        return None
    if kind == "text":
        return None if isinstance(value, str) and value.strip() else "must be a non-empty string"
    if kind == "bool":
        return None if isinstance(value, bool) else "must be true or false"
    if kind == "choice":
        return None if value in column.choices else f"must be one of {list(column.choices)}"
    if kind == "stored" and (value is None or value in ("inf", "-inf")):
        return None
    if not _is_number(value) or (kind == "int" and not isinstance(value, int)):
        return "must be an integer" if kind == "int" else "must be a number"
    if not math.isfinite(value):
        return "must be finite"
    if (column.low is not None and value < column.low) or (
            column.high is not None and value > column.high):
        low = "" if column.low is None else f"{column.low:g} <= "
        high = "" if column.high is None else f" <= {column.high:g}"
        return f"must satisfy {low}value{high}"
    return None


def read_rows(rows: Any, columns: dict[str, Column], path: str | os.PathLike, *,
              what: str = "rows", allow_unknown: bool = False) -> list[dict]:
    """Validate rows read back from a result file (e.g. the rows of ``sweep.json``).

    Parameters
    ----------
    rows : object
        The value read (must be a list of objects).
    columns : dict of str to Column
        The columns a row may have, with their kinds and ranges.
    path : str or PathLike
        The file the rows come from (named in every error).
    what : str
        Name of the rows in the file, for the messages (e.g. ``"rows"``, ``"draws"``).
    allow_unknown : bool
        Accept (and keep) columns not in ``columns``; by default they are an error.

    Returns
    -------
    list of dict
        Shallow copies of the rows.

    Raises
    ------
    ScenarioFileError
        ``<path>: <what>[i] field '<name>' <rule>, got <value>`` (one line), for the first
        missing, unknown, mistyped or out-of-range value.
    """
    path = os.fspath(path)
    if not isinstance(rows, list):
        raise ScenarioFileError(f"{path}: {what} must be a list, got {type(rows).__name__}")
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ScenarioFileError(f"{path}: {what}[{i}] must be an object, got "
                                    f"{type(row).__name__}")
        for name, column in columns.items():
            if name not in row:
                if column.required:
                    raise ScenarioFileError(f"{path}: {what}[{i}] is missing field '{name}'")
                continue
            problem = _column_error(column, row[name])
            if problem:
                raise ScenarioFileError(f"{path}: {what}[{i}] field '{name}' {problem}, got "
                                        f"{row[name]!r:.80}")
        unknown = [str(k) for k in row if k not in columns]
        if unknown and not allow_unknown:
            raise ScenarioFileError(f"{path}: {what}[{i}] has unknown field(s) "
                                    f"{', '.join(unknown)}")
        out.append(dict(row))
    return out


# --------------------------------------------------------------------------- tables (CSV)
def write_csv(path: str | os.PathLike, rows: list[dict], fieldnames: list[str] | None = None,
              *, into: ResultSet | None = None) -> str:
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
    into : ResultSet, optional
        Stage the file in this result set instead (``path`` inside its folder).

    Returns
    -------
    str
        ``path``.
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
    return atomic_write_text(path, buf.getvalue(), into=into)


def _csv_cell(value: Any) -> Any:
    value = json_ready(value)
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def read_csv(path: str | os.PathLike, *, max_bytes: int = MAX_FILE_BYTES) -> list[dict]:
    """Read a CSV file written by :func:`write_csv`; numeric cells become int/float.

    Parameters
    ----------
    path : str or PathLike
    max_bytes : int
        Largest size read, bytes (default :data:`MAX_FILE_BYTES`).

    Raises
    ------
    ScenarioFileError
        If the file is missing, unreadable or larger than ``max_bytes``.
    """
    path = os.fspath(path)
    try:
        text = _read_bounded(path, max_bytes).decode("utf-8")
        rows = list(csv.DictReader(_io.StringIO(text, newline="")))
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

