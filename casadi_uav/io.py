"""Scenario and solution JSON files: the only module (with plotting) that touches files.

Scenario JSON (exact field names, read by other tools)::

    {"K", "M", "N", "T", "B", "L", "v_max", "p_max", "kappa", "beta", "eta", "tau",
     "sigma2", "t_move": numbers,
     "R": [K], "q_start": [2], "q_end": [2], "devices": [K][2],
     "h": {"real": [N][K][M], "imag": [N][K][M]},
     "H_si": {"real": [N][M][M], "imag": [N][M][M]},
     ...optional extra keys (seed, k_factor_device, k_factor_si, name) kept as they are}

Solution JSON::

    {"scenario": <scenario object>, "method": str, "q": [N][2], "P": [N][K],
     "X": {"real": [N][M][M], "imag": ...}, "energy", "propulsion_energy", "wpt_energy": J,
     "status": str, ...extra keys (solver_status, iterations, timings, history, ...)}

Every write is atomic: a temporary file in the same folder, then ``os.replace``.
Python's ``json`` writes floats with ``repr``, so a round trip is exact.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from typing import Any

import numpy as np

from .scenario import Scenario

__all__ = [
    "atomic_write_text",
    "write_json",
    "read_json",
    "scenario_to_dict",
    "scenario_from_dict",
    "save_scenario",
    "load_scenario",
    "complex_to_json",
    "complex_from_json",
    "ScenarioFileError",
    "write_csv",
    "read_csv",
]

SCALAR_FIELDS = ("K", "M", "N", "T", "B", "L", "v_max", "p_max", "kappa", "beta", "eta", "tau",
                 "sigma2", "t_move")
ARRAY_FIELDS = ("R", "q_start", "q_end", "devices")
COMPLEX_FIELDS = ("h", "H_si")
REQUIRED_FIELDS = SCALAR_FIELDS + ARRAY_FIELDS + COMPLEX_FIELDS


class ScenarioFileError(ValueError):
    """A scenario or solution file that cannot be read: names the file and the field."""


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file in the same folder, then rename).

    Parameters
    ----------
    path : str or PathLike
        Destination; its folder is created if missing.
    text : str
        Content (UTF-8).
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.basename(path), dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _plain(value: Any) -> Any:
    """Convert NumPy values into JSON-ready Python values (complex as real/imag dicts)."""
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return _plain(complex_to_json(value))
        return _plain(value.tolist())
    if isinstance(value, (np.floating,)):
        value = float(value)  # then the non-finite rule below (NaN -> null, inf -> "inf")
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` (NumPy values allowed) as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(_plain(obj), indent=1, allow_nan=False) + "\n")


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
    for key, value in scenario.extras.items():
        if key not in out:
            out[key] = _plain(value)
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
    kwargs["extras"] = {k: v for k, v in obj.items() if k not in REQUIRED_FIELDS}
    return Scenario(**kwargs)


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
    import csv
    import io as _io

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
    value = _plain(value)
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
    import csv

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


def load_or_generate(scenario_file: str | os.PathLike | None = None, seed: int = 0,
                     **overrides: Any) -> Scenario:
    """The scenario of a command line: read ``scenario_file``, or generate one from ``seed``.

    Parameters
    ----------
    scenario_file : str or PathLike, optional
        Scenario JSON; when given, ``seed`` is ignored.
    seed : int
        Seed of :meth:`Scenario.generate` when no file is given.
    **overrides
        Fields to change (``None`` values are ignored), e.g. ``t_move=2.0`` (s). With a file,
        only fields that keep the array shapes may change.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioFileError
        Unreadable or invalid file (names the file and the field).
    ValueError
        Invalid override (names the field).
    """
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if scenario_file:
        scenario = load_scenario(scenario_file)
        return scenario.replace(**overrides) if overrides else scenario
    return Scenario.generate(seed, **overrides)
