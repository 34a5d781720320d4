"""Storage of a Monte-Carlo study: its folder, its configuration and one file per draw.

A study folder holds

* ``study.json`` -- the configuration (:func:`study_config`), written before the first draw;
  a run with another configuration is refused (:class:`StudyConfigError`, naming the
  differences) and changes nothing. The method list is a set: a run that only orders the
  methods differently is the same study;
* ``draw_<seed>.json`` -- one finished draw (every method returned a solution): the flat
  record of each method (:func:`casadi_uav.records.solution_record`) and, under
  ``"solution"``, its whole solution in the JSON of :mod:`casadi_uav.io`
  (:func:`casadi_uav.io.solution_to_dict`) without the scenario, which the seed and the
  configuration regenerate. Every design's decision round-trips: q, P, X, a half-duplex
  design's ``alpha``, and any further decision field the codec carries;
* ``draw_<seed>.failed.json`` -- a draw where a solver raised (kept for inspection, solved
  again on the next run, removed once that draw finishes);
* ``summary.csv``, ``summary.json``, ``records.csv`` -- the tables, written together when the
  study is complete (:meth:`DrawStore.summary_files`).

On resume a stored draw is reused only if it is of this configuration and draw format
(:data:`DRAW_FORMAT`), and if every method's solution, decoded by
:func:`casadi_uav.io.solution_from_dict` on the regenerated scenario (which re-evaluates it
with :func:`casadi_uav.evaluate` and recomputes its status, the certified part included),
gives the stored record's status, feasibility and energies; any other draw is solved again.
Folders of draw format 3 (which stored q, P and X only) are accepted and their draws solved
again; folders of older formats are refused with a message.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from .io import (
    OutputPathError,
    ResultSet,
    ScenarioFileError,
    json_ready,
    read_json,
    scenario_to_dict,
    solution_to_dict,
    write_csv,
    write_json,
)
from .methods import get_method
from .presets import get_preset
from .records import has_errors, read_solution, winner
from .scenario import (
    PAPER_DEFAULTS,
    PAPER_K_FACTOR_DEVICE,
    PAPER_K_FACTOR_SI,
    PAPER_R_BITS,
    Harvester,
    Scenario,
)
from .solution import Solution

__all__ = ["DRAW_FORMAT", "READABLE_FORMATS", "DRAW_FILE", "FAILED_DRAW_FILE", "STUDY_FILE",
           "TABLE_FILES",
           "StudyConfigError", "study_config", "draw_scenario", "draw_path", "draw_record",
           "decode_solution", "DrawStore", "config_differences"]

#: Name pattern of one finished draw file in a study folder.
DRAW_FILE = "draw_{seed:06d}.json"
#: Name pattern of a draw where a solver raised.
FAILED_DRAW_FILE = "draw_{seed:06d}.failed.json"
#: The configuration of the study in its folder.
STUDY_FILE = "study.json"
#: The tables of a complete study (:meth:`DrawStore.write_tables`), written as one set.
TABLE_FILES = ("summary.csv", "records.csv", "summary.json")
#: Version of the draw-file layout. Version 4 stores each method's whole solution (the io
#: codec); version 3 stored (q, P, X) only.
DRAW_FORMAT = 4
#: Draw formats of folders a run accepts: their configuration is compared without the format
#: (format-3 draws are then solved again: they lack the half-duplex alpha).
READABLE_FORMATS = (3, 4)
#: Relative tolerance of the re-evaluated energies of a stored draw (JSON round trips are
#: exact; this only absorbs a different BLAS).
REVERIFY_REL_TOL = 1e-9

#: The Scenario.generate arguments a study gets when it does not override them.
_GENERATE_DEFAULTS: dict[str, Any] = {
    **PAPER_DEFAULTS, "R": PAPER_R_BITS, "k_factor_device": PAPER_K_FACTOR_DEVICE,
    "k_factor_si": PAPER_K_FACTOR_SI, "area_half_width": 1.0, "harvester": {"model": "linear"}}


class StudyConfigError(ValueError):
    """A Monte-Carlo run into a folder that holds a study with another configuration."""


def draw_scenario(seed: int, overrides: dict | None = None) -> Scenario:
    """The draw of ``seed``: ``Scenario.generate(seed, **overrides)``, or with the key
    ``"preset"`` in ``overrides`` ``Scenario.preset(preset, seed, R=..., **rest)`` (the
    preset's mission, the other keys overriding it as in :meth:`Scenario.preset`)."""
    rest = dict(overrides or {})
    preset = rest.pop("preset", None)
    if preset is None:
        return Scenario.generate(seed, **rest)
    return Scenario.preset(preset, seed, R=rest.pop("R", None), **rest)


def study_config(overrides: dict, methods: Sequence[str], options: dict) -> dict:
    """The configuration of a Monte-Carlo study (stored in ``study.json`` and every draw).

    Normalised, so that equal physics compare equal: ``scenario`` holds every argument of
    :meth:`Scenario.generate` (defaults filled in), ``methods`` is sorted (the order of the
    methods is not part of a study), ``options`` holds every option of each method.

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
    preset = overrides.get("preset")
    if preset is None:
        scenario = {**_GENERATE_DEFAULTS, **overrides}
    else:  # the preset's arguments (its extras name the seed: not part of the study)
        rest = {k: v for k, v in overrides.items() if k not in ("preset", "R")}
        arguments = get_preset(preset).generate_arguments(0, overrides.get("R"), rest)
        arguments.pop("extras")
        scenario = {**_GENERATE_DEFAULTS, **arguments, "preset": preset}
    scenario["harvester"] = Harvester.from_value(scenario["harvester"]).to_dict()
    full = {m: get_method(m).options((options or {}).get(m)).to_dict() for m in methods}
    return json_ready({"format": DRAW_FORMAT, "scenario": scenario,
                       "methods": sorted(methods), "options": full})


def draw_path(out_dir: str | os.PathLike, seed: int) -> str:
    """Path of the file of finished draw ``seed`` in ``out_dir``."""
    return os.path.join(os.fspath(out_dir), DRAW_FILE.format(seed=int(seed)))


def draw_record(solution: Solution, record: dict) -> dict:
    """A method's entry of a draw file: its flat ``record`` plus ``"solution"`` (the io
    codec's JSON of ``solution`` without the scenario)."""
    stored = solution_to_dict(solution)
    del stored["scenario"]
    return {**record, "solution": json_ready(stored)}


def decode_solution(stored: Any, scenario: Scenario, method: str | None = None) -> Solution:
    """Inverse of the ``"solution"`` of :func:`draw_record` on the regenerated scenario.

    Read by the one solution reader, :func:`casadi_uav.records.read_solution`: the decision is
    re-evaluated and the status recomputed (a stored certified verdict is never read), and
    the solution's claims are checked (its method, when given, and the design and trajectory
    that method gives).

    Raises
    ------
    ValueError
        Naming the bad field.
    """
    if not isinstance(stored, dict):
        raise ValueError("a stored solution must be an object")
    obj = dict(stored)
    obj["scenario"] = scenario_to_dict(scenario)
    return read_solution(obj, method=method)


def _close(a: Any, b: float) -> bool:
    return isinstance(a, (int, float)) and not isinstance(a, bool) and (
        a == b or abs(a - b) <= REVERIFY_REL_TOL * max(abs(a), abs(b)))


def _stored_format(config: Any) -> Any:
    return config.get("format") if isinstance(config, dict) else None


def _comparable(config: Any) -> dict | None:
    """A stored configuration without its format number, methods as a sorted list."""
    if not isinstance(config, dict):
        return None
    out = {k: v for k, v in config.items() if k != "format"}
    if isinstance(out.get("methods"), list) and all(isinstance(m, str) for m in out["methods"]):
        out["methods"] = sorted(out["methods"])
    return out


def _with_option_defaults(config: Any) -> Any:
    """A stored configuration whose options lack fields added since it was written: each
    missing field takes its default (an options object built from the stored fields), so
    that a new option with the old behaviour as its default does not orphan a folder. A
    stored entry that does not build (unknown field, bad value) is kept as it is, and then
    differs."""
    if not isinstance(config, dict) or not isinstance(config.get("options"), dict):
        return config
    options = {}
    for method, fields in config["options"].items():
        try:
            options[method] = json_ready(get_method(method).options(fields).to_dict())
        except (KeyError, TypeError, ValueError):
            options[method] = fields
    return {**config, "options": options}


def config_differences(stored: Any, wanted: Any, prefix: str = "") -> list[str]:
    """Readable differences 'key: stored -> wanted' between two JSON values (the stored
    configuration of a study folder and this run's), nested keys joined by dots."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        out = []
        for key in sorted(set(stored) | set(wanted), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored:
                out.append(f"{name}: not set -> {wanted[key]!r}")
            elif key not in wanted:
                out.append(f"{name}: {stored[key]!r} -> not set")
            else:
                out += config_differences(stored[key], wanted[key], name)
        return out
    return [] if stored == wanted else [f"{prefix}: {stored!r} -> {wanted!r}"]


class DrawStore:
    """The folder of one Monte-Carlo study (module docstring).

    Parameters
    ----------
    folder : str or PathLike
    config : dict
        The study's configuration (:func:`study_config`).
    """

    def __init__(self, folder: str | os.PathLike, config: dict) -> None:
        self.folder = os.fspath(folder)
        self.config = config
        self._tables: ResultSet | None = None

    @property
    def tables_committed(self) -> bool:
        """True once :meth:`write_tables` committed the tables (even if a signal held during
        their set is raised after it)."""
        return self._tables is not None and self._tables.written != []

    # ------------------------------------------------------------------ configuration
    def _folder_config(self) -> dict | None:
        """The configuration stored in the folder: ``study.json``, else (a folder whose
        ``study.json`` was removed) that of ``summary.json`` or of the first readable draw
        file; None for a folder without a study."""
        out = self.folder
        candidates = [os.path.join(out, STUDY_FILE), os.path.join(out, "summary.json")]
        candidates += sorted(os.path.join(out, name) for name in os.listdir(out)
                             if name.startswith("draw_") and name.endswith(".json")
                             and not name.endswith(".failed.json"))
        for path in candidates:
            if not os.path.isfile(path):
                continue
            try:
                obj = read_json(path)
            except ScenarioFileError:
                continue
            config = obj.get("config") if isinstance(obj, dict) and "config" in obj else obj
            if isinstance(config, dict):
                return config
        return None

    def open(self) -> None:
        """Create the folder, refuse one of another study, record this configuration.

        Raises
        ------
        StudyConfigError
            The folder holds a study with another configuration, or of a draw format this
            version does not read (nothing is changed).
        """
        stored = self._folder_config() if os.path.isdir(self.folder) else None
        if stored is not None:
            fmt = _stored_format(stored)
            if fmt not in READABLE_FORMATS:
                raise StudyConfigError(
                    f"'{self.folder}' holds a Monte-Carlo study of draw format {fmt!r}, which "
                    f"this version does not read (it reads formats "
                    f"{', '.join(map(str, READABLE_FORMATS))}); use another output folder")
            diffs = config_differences(_comparable(_with_option_defaults(stored)),
                                 _comparable(self.config))
            if diffs:
                shown = "; ".join(diffs[:4]) + (f"; ... ({len(diffs)} differences)"
                                                if len(diffs) > 4 else "")
                raise StudyConfigError(
                    f"'{self.folder}' holds a Monte-Carlo study with another configuration "
                    f"(folder -> this run: {shown}); use another output folder, or the "
                    "folder's settings to resume it")
        study_path = os.path.join(self.folder, STUDY_FILE)
        try:
            current = read_json(study_path) if os.path.isfile(study_path) else None
        except ScenarioFileError:
            current = None
        if current != self.config:
            write_json(study_path, self.config)

    # ------------------------------------------------------------------ draws
    def path(self, seed: int) -> str:
        """Path of the finished draw file of ``seed``."""
        return draw_path(self.folder, seed)

    def failed_path(self, seed: int) -> str:
        """Path of the file of a draw of ``seed`` where a solver raised."""
        return os.path.join(self.folder, FAILED_DRAW_FILE.format(seed=int(seed)))

    def load(self, seed: int, scenario: Scenario) -> dict | None:
        """The stored draw of ``seed``, verified against ``scenario`` (its regenerated
        draw); None when there is none or it does not verify (module docstring)."""
        path = self.path(seed)
        if not os.path.isfile(path):
            return None
        try:
            obj = read_json(path)
        except ScenarioFileError:  # truncated or unreadable: solved again
            return None
        return self.verified(obj, seed, scenario)

    def verified(self, obj: Any, seed: int, scenario: Scenario) -> dict | None:
        """``obj`` as a draw of ``seed`` if every record matches its decoded solution.

        Checks the seed, the configuration (this draw format; an option field added since the
        draw was written takes its default), that every method has a
        record without an error, and for each the decoded solution's method, status,
        feasibility and energies. The winner is recomputed from the verified records.
        """
        if not isinstance(obj, dict) or obj.get("seed") != seed \
                or _with_option_defaults(obj.get("config")) != self.config:
            return None
        records = obj.get("records")
        if not isinstance(records, dict) or set(records) != set(self.config["methods"]):
            return None
        if has_errors(obj):
            return None
        for method, rec in records.items():
            if not isinstance(rec, dict):
                return None
            try:
                sol = decode_solution(rec.get("solution"), scenario, method)
            except (ValueError, TypeError, KeyError, OverflowError):
                return None
            report = sol.report
            if not (sol.method == method and rec.get("method") == method
                    and rec.get("status") == sol.status and rec.get("feasible") is sol.feasible
                    and _close(rec.get("energy"), report.energy)
                    and _close(rec.get("propulsion_energy"), report.propulsion_energy)
                    and _close(rec.get("wpt_energy"), report.wpt_energy)):
                return None
        return {**obj, "winner": winner(records)}

    def save(self, draw: dict) -> str:
        """Write a draw: a finished one as ``draw_<seed>.json`` (removing a stale
        ``.failed.json`` of that seed), one where a solver raised as
        ``draw_<seed>.failed.json`` (a finished draw file is never replaced by it).

        Returns
        -------
        str
            The path written.
        """
        seed = draw["seed"]
        failed = has_errors(draw)
        path = self.failed_path(seed) if failed else self.path(seed)
        with ResultSet(self.folder) as files:  # one commit: the draw, and the stale copy gone
            write_json(path, draw, into=files)
            if not failed:
                files.supersede(self.failed_path(seed))
        return path

    def check_files(self, seeds: Sequence[int]) -> None:
        """Before any solving: no folder where a draw file of ``seeds`` goes (one listing of
        the study folder, not one look per seed).

        Raises
        ------
        casadi_uav.io.OutputPathError
            Naming the first such folder.
        """
        if not os.path.isdir(self.folder):
            return
        folders = {entry.name for entry in os.scandir(self.folder)
                   if entry.is_dir(follow_symlinks=False)}
        if not folders:
            return
        for seed in seeds:
            for path in (self.path(seed), self.failed_path(seed)):
                if os.path.basename(path) in folders:
                    raise OutputPathError(f"'{path}' is a folder, but a file is expected "
                                          "there")

    def finished_seeds(self, seeds: Sequence[int]) -> list[int]:
        """The seeds of ``seeds`` with a finished draw file in the folder (by name; the files
        are not read)."""
        return [s for s in seeds if os.path.isfile(self.path(s))]

    # ------------------------------------------------------------------ tables
    def write_tables(self, seeds: Sequence[int], summary: list[dict], records: list[dict],
                     read_back: Sequence[int] = ()) -> list[str]:
        """Write the tables of a complete study (:data:`TABLE_FILES`: ``summary.csv``,
        ``records.csv``, ``summary.json``) as one result set (:class:`casadi_uav.io.
        ResultSet`): all three or none, an interrupt signal held until they are written.

        ``read_back`` are the seeds whose draws this run read from their files (resumed):
        ``summary.json`` lists them as ``read_back_seeds``, since their recorded timings
        (``solve_time``, hence ``mean_solve_time``) are the files' and not measured by this
        run; their decisions and energies were checked when read (:meth:`load`).

        Returns
        -------
        list of str
            The paths written.

        Raises
        ------
        casadi_uav.io.ResultSetError
            A file could not be written (the earlier tables are kept).
        """
        summary_csv, records_csv, summary_json = (os.path.join(self.folder, name)
                                                  for name in TABLE_FILES)
        files = self._tables = ResultSet(self.folder)
        with files:
            write_csv(summary_csv, summary, into=files)
            write_csv(records_csv, records, into=files)
            write_json(summary_json, {"config": self.config, "seeds": list(seeds),
                                      "read_back_seeds": list(read_back),
                                      "summary": summary}, into=files)
        return files.written
