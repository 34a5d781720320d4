"""The flight study: policies flown on many true channel draws, judged against the oracle.

A study flies every policy of a list on the true scenarios (seed, realization) for
``n_seeds`` scenario seeds (device positions) and ``realizations`` true channel draws each
(:func:`study_scenario`: realization 0 is ``Scenario.generate(seed)`` itself, the others
redraw every slot's channels from the same statistics). Per policy
(:func:`summarize`): the median, 90th percentile and worst of E / E_oracle (the oracle's
energy on the same true scenario), the fraction of flights that deliver every R_k, the median
shortfall of the others, the median and maximum re-plan time (wall and CPU), the re-plans that
failed and fell back to the previous plan (``fallbacks``) and the flights that raised
(``failed_flights``; a policy whose every flight raised keeps its row, marked failed).

Reliability (like the Monte-Carlo study of the methods):

* the study's configuration (policies and their options, seeds, realizations, scenario
  overrides, sample seed) is written to ``study.json`` first; a run with another
  configuration in the same folder is refused (:class:`FlightStudyConfigError`, naming the
  differences) and changes nothing;
* every policy is checked against the study's scenario before anything flies
  (:meth:`~casadi_uav.flight.policies.PolicySpec.check`: its models, the size of its plans);
* every finished flight is written to its own file (``flights/<label>/s<seed>_r<r>.json``,
  atomically) as soon as it ends; a flight that raised goes next to it as ``*.failed.json``
  (never replacing a finished flight) and is flown again by the next run;
* **a stored flight is never believed: every flight of the study is flown again.** What a
  file says of a policy's decisions, of its times and of its fallbacks cannot be checked
  without flying the policy (a self-consistent file with the oracle's decisions under
  another policy's name passes every other test), so the study flies every task and reports
  only what it flew now: energies, deliveries, fallbacks and re-plan times are this run's
  own. A stored file is read as untrusted data (:func:`flight_from_dict`: its claims;
  its true scenario must be the one the configuration draws; :func:`verify_flight`) and
  compared with the new flight: ``reused`` counts the stored flights the new flight
  reproduces bit for bit (every decision, bit and energy; the times aside, they are
  measured again), ``replaced`` the stored files that were invalid or not reproduced (each
  is replaced by the new flight). A second run thus costs what the first did; it confirms
  the folder (the policies are deterministic) instead of trusting it;
* the flights run on an executor of :mod:`casadi_uav.executors` (worker processes by default,
  this process, or a Dask cluster); a task is a plain dict, a result a plain dict.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..draws import config_differences as _differences
from ..executors import Executor, open_executor
from ..io import ResultSet, json_ready, read_json, write_csv, write_json
from ..scenario import Scenario
from .policies import MAX_SAMPLES, get_policy, make_policy
from .records import flight_from_dict, flight_to_dict
from .simulator import fly, verify_flight

__all__ = ["PolicyEntry", "parse_policies", "study_scenario", "study_config",
           "FlightStudyConfigError", "fly_task", "check_policies",
           "FlightStudy", "fly_study", "summarize", "flight_path", "PRESETS", "QUICK",
           "STUDY_FILE", "STUDY_FORMAT", "TABLE_FILES"]

#: The study's configuration in its folder.
STUDY_FILE = "study.json"
#: The tables of a study in its folder (:meth:`FlightStudy.save`), written as one set.
TABLE_FILES = ("flights.csv", "summary.csv", "summary.json")
#: Version of the study layout (configuration and flight files).
STUDY_FORMAT = 1
#: Salt of the generator of the true channel draws of realization r >= 1.
_REALIZATION_SALT = 0xF1
#: Scenario overrides of the named study settings (the issue's three studies).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "N16": {"N": 16},
    "strong-los": {"k_factor_device": 10.0, "los": "steering"},
}
#: The ``--quick`` study: 2 seeds, 1 realization, N = 3 (a smoke run of a few seconds).
QUICK = {"n_seeds": 2, "realizations": 1, "overrides": {"N": 3}}
#: Keys of the scenario overrides a study accepts (fields of ``Scenario.generate``).
OVERRIDE_KEYS = ("N", "K", "M", "T", "t_move", "k_factor_device", "k_factor_si", "los", "R",
                 "p_max", "sigma2")


class FlightStudyConfigError(ValueError):
    """The output folder holds a study of another configuration."""


@dataclass(frozen=True)
class PolicyEntry:
    """One policy of a study: a registry name with option overrides, and its label.

    ``label`` names the policy in tables and file names: the name, plus ``-S<samples>``
    when the samples are overridden.
    """

    name: str
    options: dict
    label: str


def parse_policies(text: str | Sequence[str], samples: int | None = None
                   ) -> list[PolicyEntry]:
    """Policies of a comma-separated list: ``NAME`` or ``NAME:S`` (S sampled futures: a
    policy that plans on a quantile channel by default then plans on S draws instead).

    Parameters
    ----------
    text : str or sequence of str
    samples : int, optional
        Planning samples of every policy that has them and gives none (``--samples``).

    Raises
    ------
    ValueError
        An unknown policy, a bad S, or a label given twice.
    """
    items = text.split(",") if isinstance(text, str) else list(text)
    out: list[PolicyEntry] = []
    for item in (i.strip() for i in items):
        if not item:
            continue
        name, _, count = item.partition(":")
        spec = get_policy(name)
        options: dict[str, Any] = {}
        if count:
            if not (count.isascii() and count.isdigit()) or len(count) > 9 or not (
                    1 <= int(count) <= MAX_SAMPLES):
                shown = item if len(item) <= 60 else f"{item[:40]}... ({len(count)} digits)"
                raise ValueError(f"policy '{shown}': the samples after ':' must be an integer "
                                 f"in [1, {MAX_SAMPLES}]")
            options["samples"] = int(count)
        elif samples is not None and "samples" in spec.defaults:
            options["samples"] = int(samples)
        if "samples" in options:
            if "samples" not in spec.defaults:
                raise ValueError(f"policy {name} has no planning samples")
            if spec.defaults.get("future") == "quantile":  # S given: S sampled futures
                options["future"] = "sampled"
        spec.options(options)  # validate
        label = name if not count else f"{name}-S{int(count)}"
        if any(e.label == label for e in out):
            raise ValueError(f"policy '{label}' is given twice")
        out.append(PolicyEntry(name, options, label))
    if not out:
        raise ValueError("policies must name at least one policy")
    return out


def study_scenario(seed: int, realization: int, overrides: dict | None = None) -> Scenario:
    """The true scenario of a study flight.

    Realization 0 is ``Scenario.generate(seed, **overrides)`` (the scenario of
    ``casadi-uav fly --seed SEED``); realization r >= 1 has the same devices and parameters
    and every slot's h and H_si drawn again from the same statistics with
    ``default_rng([seed, r, salt])``.
    """
    scenario = Scenario.generate(int(seed), **dict(overrides or {}))
    if realization == 0:
        return scenario
    rng = np.random.default_rng([int(seed), int(realization), _REALIZATION_SALT])
    h, H_si = scenario.channel_statistics().sample(rng, scenario.N)
    return scenario.replace(h=h, H_si=H_si)


def study_config(policies: Sequence[PolicyEntry], seeds: Sequence[int], realizations: int,
                 overrides: dict | None, sample_seed: int) -> dict[str, Any]:
    """The configuration of a study (what ``study.json`` holds; JSON-ready)."""
    unknown = sorted(set(overrides or {}) - set(OVERRIDE_KEYS))
    if unknown:
        raise ValueError(f"unknown scenario override(s) {unknown}; known: "
                         f"{list(OVERRIDE_KEYS)}")
    labels = [p.label for p in policies]
    if "oracle" not in [p.name for p in policies]:
        raise ValueError("a flight study needs the policy 'oracle' (the bound of E / "
                         "E_oracle)")
    return json_ready({
        "format": STUDY_FORMAT,
        "policies": {p.label: {"name": p.name, "options": get_policy(p.name).options(
            p.options)} for p in policies},
        "order": labels,
        "seeds": [int(s) for s in seeds],
        "realizations": int(realizations),
        "overrides": dict(overrides or {}),
        "sample_seed": int(sample_seed),
    })


def _check_folder(out: str, config: dict) -> None:
    path = os.path.join(out, STUDY_FILE)
    if not os.path.exists(path):
        write_json(path, config)
        return
    try:
        stored = read_json(path)
    except (OSError, ValueError) as exc:
        raise FlightStudyConfigError(f"{path} cannot be read ({exc}); use another "
                                     "folder") from None
    if stored != config:
        diffs = _differences(stored, config) if isinstance(stored, dict) else ["not a study"]
        raise FlightStudyConfigError(f"{out} holds a flight study of another configuration "
                                     f"({'; '.join(diffs[:4])}); use another folder")


def _safe_label(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", label)


def flight_path(out: str, label: str, seed: int, realization: int) -> str:
    """File of one study flight, inside ``out``."""
    return os.path.join(out, "flights", _safe_label(label),
                        f"s{int(seed):06d}_r{int(realization):04d}.json")


# --------------------------------------------------------------------------- one flight
def fly_task(task: dict) -> dict:
    """Fly one policy on one true scenario (a worker's job): ``task`` holds ``label``,
    ``name``, ``options``, ``seed``, ``realization``, ``overrides``, ``sample_seed``;
    returns ``{"task": task, "flight": flight dict}``, or ``{"task": task, "error": text}``
    when the flight raised (a solver crash must not end the study)."""
    try:
        true = study_scenario(task["seed"], task["realization"], task["overrides"])
        policy = make_policy(task["name"], task["options"])
        flight = fly(policy, true, sample_seed=task["sample_seed"])
    except Exception as exc:  # recorded next to the flight's file, the study goes on
        return {"task": task, "error": f"{type(exc).__name__}: {exc}"}
    return {"task": task, "flight": flight_to_dict(flight)}


def check_policies(policies: Sequence[PolicyEntry], scenario: Scenario) -> None:
    """Check every policy of a study against its scenario before anything flies
    (:meth:`~casadi_uav.flight.policies.PolicySpec.check`; every true scenario of a study has
    the same models and sizes).

    Raises
    ------
    ValueError
        Naming the policy and why it cannot fly the scenario.
    """
    for p in policies:
        get_policy(p.name).check(scenario, p.options)


def _stored_flight(path: str, task: dict) -> dict | None:
    """The stored flight of a task (its JSON object) when it is valid for what it claims
    (:func:`flight_from_dict`), of this configuration and verified by the evaluator; else
    None. Only compared with the new flight of the task, never reported (module
    docstring)."""
    if not os.path.exists(path):
        return None
    try:
        obj = read_json(path)
        flight = flight_from_dict(obj)
    except (OSError, ValueError):
        return None
    true = study_scenario(task["seed"], task["realization"], task["overrides"])
    options = get_policy(task["name"]).options(task["options"])
    if (not flight.scenario.equals(true) or flight.policy != task["name"]
            or json_ready(flight.options) != json_ready(options)
            or flight.sample_seed != task["sample_seed"] or verify_flight(flight)):
        return None
    return obj


#: Fields of a flight file that are measured, not decided: left out when a new flight is
#: compared with a stored one (:func:`_reproduced`).
_MEASURED = ("replan_times", "replan_cpu_times", "wall_time")
#: The same in each slot's record.
_MEASURED_SLOT = ("solve_time",)


def _decided(obj: dict) -> Any:
    """A flight's JSON object without its measured times, as plain JSON values."""
    out = {k: v for k, v in obj.items() if k not in _MEASURED}
    if isinstance(out.get("slots"), list):
        out["slots"] = [{k: v for k, v in slot.items() if k not in _MEASURED_SLOT}
                        if isinstance(slot, dict) else slot for slot in out["slots"]]
    return json.loads(json.dumps(json_ready(out)))


def _reproduced(stored: dict, new: dict) -> bool:
    """Whether a new flight reproduces a stored one bit for bit (every decision, bit and
    energy, the plan records; the times aside)."""
    return _decided(stored) == _decided(new)


@dataclass
class FlightStudy:
    """A study's flights and table.

    Attributes
    ----------
    config : dict
    flights : dict
        ``{label: {(seed, realization): Flight}}``.
    rows : list of dict
        One row per flight (:func:`flight_rows`).
    summary : list of dict
        One row per policy (:func:`summarize`).
    reused : int
        Stored flights that the new flight reproduced bit for bit (module docstring).
    replaced : int
        Stored files that were invalid or not reproduced (replaced by the new flight).
    flown : int
        Flights flown now (every flight of the study that did not raise).
    failed : list of dict
        Flights that raised (``task``, ``error``), written as ``*.failed.json``.
    """

    config: dict
    flights: dict
    rows: list
    summary: list
    reused: int = 0
    flown: int = 0
    failed: list = dataclasses.field(default_factory=list)
    replaced: int = 0

    def save(self, out: str, *, into: ResultSet | None = None) -> list[str]:
        """Write :data:`TABLE_FILES` (``flights.csv``, ``summary.csv``, ``summary.json``) in
        ``out``, all or none (staged in the result set ``into`` when given, else a set of
        their own); return the paths."""
        if into is None:
            with ResultSet(out) as files:
                return self.save(out, into=files)
        paths = [os.path.join(out, name) for name in TABLE_FILES]
        write_csv(paths[0], self.rows, into=into)
        write_csv(paths[1], self.summary, into=into)
        write_json(paths[2], {"config": self.config, "summary": self.summary}, into=into)
        return paths


def flight_rows(flights: dict, order: Sequence[str]) -> list[dict]:
    """One row per flight: label, seed, realization, energy, oracle energy, E / E_oracle,
    delivered, shortfall (bit, and fraction of sum R_k), re-plan times (median, max; wall
    and CPU)."""
    oracle = flights.get("oracle", {})
    rows = []
    for label in order:
        for (seed, r), f in sorted(flights.get(label, {}).items()):
            if f.read_back:
                raise ValueError(f"flight {label} seed {seed} draw {r} was read from a file: "
                                 "its times and fallbacks were not measured; fly it")
            o = oracle.get((seed, r))
            ratio = f.energy / o.energy if o is not None and o.energy > 0 else math.nan
            times = np.array(f.replan_times) if f.replan_times else np.array([math.nan])
            cpu = np.array(f.replan_cpu_times) if f.replan_cpu_times else np.array([math.nan])
            rows.append({
                "policy": label, "seed": seed, "realization": r, "energy": f.energy,
                "oracle_energy": o.energy if o is not None else math.nan, "ratio": ratio,
                "delivered": f.delivered, "shortfall_bits": float(np.sum(f.shortfall)),
                "shortfall_fraction": float(np.sum(f.shortfall) / np.sum(f.scenario.R)),
                "replans": len(f.replan_times),
                "replan_median": float(np.median(times)), "replan_max": float(np.max(times)),
                "replan_cpu_median": float(np.median(cpu)),
                "replan_cpu_max": float(np.max(cpu)),
                "fallbacks": sum(bool(s.get("fallback")) for s in f.slots),
            })
    return rows


def summarize(rows: Sequence[dict], order: Sequence[str],
              failed: Sequence[dict] = ()) -> list[dict]:
    """One row per policy from the flight rows (module docstring). Re-plan times are over
    every re-plan of every flight of the policy (wall and CPU, s); NaN where none.
    ``failed``: the flights that raised (``task`` with its ``label``), counted per policy in
    ``failed_flights``; a policy of ``order`` with no flight row keeps a row with
    ``flights`` 0 and ``status`` ``"failed"`` (every flight raised)."""
    out = []
    for label in order:
        mine = [r for r in rows if r["policy"] == label]
        raised = sum(1 for f in failed if f["task"]["label"] == label)
        ratio = np.array([r["ratio"] for r in mine if math.isfinite(r["ratio"])])
        delivered = np.array([r["delivered"] for r in mine])
        short = np.array([r["shortfall_fraction"] for r in mine if not r["delivered"]])
        out.append({
            "policy": label, "flights": len(mine),
            "status": "ok" if mine else "failed",
            "failed_flights": raised,
            "delivery_rate": float(np.mean(delivered)) if mine else math.nan,
            "ratio_median": float(np.median(ratio)) if ratio.size else math.nan,
            "ratio_p90": float(np.percentile(ratio, 90)) if ratio.size else math.nan,
            "ratio_max": float(np.max(ratio)) if ratio.size else math.nan,
            "shortfall_median": float(np.median(short)) if short.size else math.nan,
            "replan_median": math.nan, "replan_max": math.nan,
            "replan_cpu_median": math.nan, "replan_cpu_max": math.nan,
            "fallbacks": int(sum(r["fallbacks"] for r in mine)),
        })
    return out


def _replan_times(flights: dict, summary: list[dict]) -> None:
    """Fill the re-plan columns of the summary from every re-plan of the flights."""
    for row in summary:
        if row["policy"] not in flights:
            continue
        wall = [t for f in flights[row["policy"]].values() for t in f.replan_times]
        cpu = [t for f in flights[row["policy"]].values() for t in f.replan_cpu_times]
        if wall:
            row.update(replan_median=float(np.median(wall)), replan_max=float(np.max(wall)),
                       replan_cpu_median=float(np.median(cpu)),
                       replan_cpu_max=float(np.max(cpu)))


def fly_study(out: str, policies: Sequence[PolicyEntry], seeds: Iterable[int],
              realizations: int, *, overrides: dict | None = None, sample_seed: int = 0,
              executor: Executor | None = None,
              progress: Callable[[int, int], None] | None = None, write: bool = True
              ) -> FlightStudy:
    """Run (or resume) a flight study in folder ``out`` (module docstring).

    Parameters
    ----------
    out : str
        Output folder (created; every file written stays inside it).
    policies : sequence of PolicyEntry
        Must include ``oracle``.
    seeds : iterable of int
        Scenario seeds.
    realizations : int
        True channel draws per seed (>= 1).
    overrides : dict, optional
        Scenario overrides (:data:`OVERRIDE_KEYS`), e.g. ``{"N": 16}``.
    sample_seed : int
        Seed of the policies' sampled futures.
    executor : casadi_uav.executors.Executor, optional
        Where the flights run (default: worker processes, :func:`open_executor`, closed at
        the end).
    progress : callable, optional
        ``progress(done, total)`` after each flight.
    write : bool
        Write the tables (:meth:`FlightStudy.save`, one result set); False leaves them to
        the caller (``fly-study`` commits them with its figures, in one set). The flight
        files are written in any case, each as its own commit.

    Returns
    -------
    FlightStudy

    Raises
    ------
    FlightStudyConfigError
        ``out`` holds a study of another configuration.
    """
    seeds = [int(s) for s in seeds]
    if realizations < 1:
        raise ValueError(f"realizations = {realizations} must be >= 1")
    if not seeds:
        raise ValueError("a flight study needs at least one seed")
    overrides = dict(overrides or {})
    config = study_config(policies, seeds, realizations, overrides, sample_seed)
    check_policies(policies, study_scenario(seeds[0], 0, overrides))
    os.makedirs(out, exist_ok=True)
    _check_folder(out, config)
    flights: dict[str, dict] = {p.label: {} for p in policies}
    tasks = []
    stored: dict[str, dict | None] = {}  # flight file -> its valid stored object, if any
    for p in policies:
        for seed in seeds:
            for r in range(realizations):
                task = {"label": p.label, "name": p.name, "options": p.options, "seed": seed,
                        "realization": r, "overrides": overrides, "sample_seed": sample_seed}
                path = flight_path(out, p.label, seed, r)
                if os.path.exists(path):
                    stored[path] = _stored_flight(path, task)
                tasks.append(task)
    total = len(tasks)
    done = [0]
    if progress is not None:
        progress(done[0], total)

    failed: list[dict] = []
    compared = {"reused": 0, "replaced": 0}

    def finish(result: dict) -> None:
        task = result["task"]
        path = flight_path(out, task["label"], task["seed"], task["realization"])
        if "error" in result:  # never replaces a finished flight; flown again on resume
            write_json(path.removesuffix(".json") + ".failed.json", result)
            failed.append(result)
            done[0] += 1
            return
        flight = dataclasses.replace(flight_from_dict(result["flight"]), read_back=False)
        if path in stored:  # a stored file: reproduced bit for bit, or replaced
            old = stored[path]
            compared["reused" if old is not None and _reproduced(old, result["flight"])
                     else "replaced"] += 1
        with ResultSet(os.path.dirname(path)) as files:  # one commit: the flight, stale gone
            write_json(path, result["flight"], into=files)
            files.supersede(path.removesuffix(".json") + ".failed.json")
        flights[task["label"]][(task["seed"], task["realization"])] = flight
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    own = executor is None
    executor = open_executor() if own else executor
    try:
        executor.run(fly_task, tasks, finish)
    finally:
        if own:
            executor.close()
    order = [p.label for p in policies]
    rows = flight_rows(flights, order)
    summary = summarize(rows, order, failed)
    _replan_times(flights, summary)
    study = FlightStudy(config, flights, rows, summary, reused=compared["reused"],
                        flown=len(tasks) - len(failed), failed=failed,
                        replaced=compared["replaced"])
    if write:
        study.save(out)
    return study
