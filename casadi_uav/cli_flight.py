"""The flight commands of ``casadi-uav``: ``fly`` and ``fly-study``.

::

    casadi-uav fly --policy NAME (--scenario-file TRUE.json | [--preset realistic] [--R BITS]
                   [--seed SEED]) --out DIR [--samples S] [--sample-seed SEED]
                   [--no-progress] [--plot]
    casadi-uav fly-study [--policies oracle,open-loop,receding-horizon,hedged]
                   [--n-seeds 20] [--realizations 10] [--preset paper|N16|strong-los]
                   [--quick] [--workers W | --serial] --out DIR

``fly`` flies one policy on one true scenario (its h and H_si are the channels that occur;
the policy learns each slot's channels on arrival) and writes ``DIR/flight.json``
(:mod:`casadi_uav.flight.records`), with the oracle's energy on the same scenario;
``--preset NAME`` (:data:`casadi_uav.presets.PRESETS`, docs/presets.md) draws the preset's
mission as the true scenario (``Scenario.preset``), ``--R`` its demand.
``fly-study`` flies the policies on ``n-seeds`` x ``realizations`` true scenarios (one file
per flight; a stored flight is flown again and compared, never reported:
:mod:`casadi_uav.flight.study`), and writes the per-policy table and the figures.

Before anything flies: every option is checked (the policies' count options have upper
bounds, :mod:`casadi_uav.flight.policies`), every policy against the scenario it would fly
(:meth:`~casadi_uav.flight.policies.PolicySpec.check`: exit 2 naming why), and ``fly`` on a
demand the certified bounds prove infeasible answers as ``solve`` does (the diagnosis, exit
1, nothing flown).

:func:`add_flight_commands` adds both subparsers to the ``casadi-uav`` parser;
:data:`FLIGHT_COMMANDS` maps them to their handlers. A handler returns the exit status: 0
done, 1 certified infeasible, 2 bad input (one line on stderr naming the option or field),
and lets
``KeyboardInterrupt`` through (130 in :func:`casadi_uav.cli.main`).
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

from .bounds import certified_infeasible
from .cli_types import bounded_int, check_stacked_slots
from .cli_types import nonnegative_float as _nonnegative_float
from .cli_types import positive_float as _positive_float
from .diagnosis import explain_failure
from .draws import draw_scenario
from .executors import open_executor
from .flight.policies import MAX_SAMPLES, POLICIES, make_policy
from .flight.records import flight_to_dict
from .flight.simulator import fly, verify_flight
from .flight.study import (
    PRESETS,
    QUICK,
    STUDY_FILE,
    TABLE_FILES,
    FlightStudyConfigError,
    check_policies,
    flight_path,
    fly_study,
    parse_policies,
)
from .io import OutputPathError, ScenarioFileError, check_output_folder, load_scenario, write_json
from .joint.run import DESIGN_METHODS
from .methods import get_method
from .montecarlo import StudyInterrupted
from .output import ResultFolder, ResultSet, ResultSetError, confine, path_inside
from .presets import PRESETS as MISSION_PRESETS
from .scenario import LOS_MODELS, SIZE_LIMITS, Scenario

__all__ = ["add_flight_commands", "FLIGHT_COMMANDS", "DEFAULT_STUDY_POLICIES"]

#: Policies of ``fly-study`` by default.
DEFAULT_STUDY_POLICIES = "oracle,oracle-hd,open-loop,receding-horizon,hedged,hedged-hd"
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
#: ``fly`` on a certified-infeasible demand: wall time of the reachable-fraction search of
#: its diagnosis, s (as ``solve`` answers; the certified verdict needs no solver).
DIAGNOSE_SECONDS = 5.0


def _scenario_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("true scenario (generated from --seed)")
    g.add_argument("--N", type=bounded_int("--N"), help="number of hover slots (default 8)")
    g.add_argument("--K", type=bounded_int("--K"), help="number of devices (default 4)")
    g.add_argument("--M", type=bounded_int("--M"), help="number of UAV antennas (default 4)")
    g.add_argument("--k-factor-device", type=_nonnegative_float, metavar="KF",
                   help="Rician K-factor of the device channels (default 0.1, the paper's)")
    g.add_argument("--los", choices=list(LOS_MODELS),
                   help="LOS part of the device channels: common (the paper's, default) or "
                   "steering (a steering vector towards each device)")


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("N", "K", "M"):
        if getattr(args, key) is not None:
            out[key] = getattr(args, key)
    if args.k_factor_device is not None:
        out["k_factor_device"] = args.k_factor_device
    if args.los is not None:
        out["los"] = args.los
    return out


def add_flight_commands(sub: Any) -> None:
    """Add the ``fly`` and ``fly-study`` subparsers to the subparsers action ``sub`` of the
    ``casadi-uav`` parser."""
    names = ", ".join(f"{name}: {spec.description}" for name, spec in POLICIES.items())
    p = sub.add_parser("fly", help="fly one policy on one true scenario (channels learned in "
                       "flight)", description="Fly a policy slot by slot on a true scenario "
                       "whose channels it learns on arrival at each hover point; write "
                       "DIR/flight.json (what was flown, the bits, the energy and the "
                       "oracle's energy).")
    p.add_argument("--policy", required=True, choices=list(POLICIES), help=names)
    p.add_argument("--scenario-file", metavar="TRUE.json",
                   help="the true scenario (its h and H_si are the channels that occur)")
    p.add_argument("--seed", type=bounded_int("--seed"),
                   help="the true scenario Scenario.generate(seed) (default 0); not with "
                   "--scenario-file")
    p.add_argument("--preset", choices=list(MISSION_PRESETS), default=None,
                   help="the true scenario is the named mission's draw of --seed: "
                   + "; ".join(f"{m.name}: {m.description}" for m in MISSION_PRESETS.values())
                   + " (docs/presets.md; not with --scenario-file)")
    p.add_argument("--R", type=_positive_float, metavar="BITS",
                   help="demand R_k of every device, bit (default the paper's or the "
                   "preset's; not with --scenario-file)")
    _scenario_options(p)
    p.add_argument("--samples", type=bounded_int("--samples"), metavar="S",
                   help="plan on S sampled futures (default: the policy's own planning "
                   f"channels; at most {MAX_SAMPLES}, and S x N <= {SIZE_LIMITS['N']})")
    p.add_argument("--sample-seed", type=bounded_int("--sample-seed"), default=0,
                   help="seed of the policy's sampled futures (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--plot", action="store_true", help="also draw DIR/flight_slots.png")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks on errors")

    p = sub.add_parser("fly-study", help="policies over many true channel draws against the "
                       "oracle", description="Fly the policies on n-seeds x realizations true "
                       "scenarios (one file per flight in DIR/flights; stored flights are flown "
                       "again and compared); write the "
                       "per-policy table (summary.csv/json), flights.csv and the figures.")
    p.add_argument("--policies", default=DEFAULT_STUDY_POLICIES, metavar="LIST",
                   help="comma-separated policies, NAME or NAME:S (S planning samples); "
                   f"the oracle is always flown (default {DEFAULT_STUDY_POLICIES})")
    p.add_argument("--n-seeds", type=bounded_int("--n-seeds"), default=20,
                   help="scenario seeds --seed .. --seed + n - 1 (20)")
    p.add_argument("--seed", type=bounded_int("--seed"), default=0, help="first seed (0)")
    p.add_argument("--realizations", type=bounded_int("--realizations"), default=10,
                   help="true channel draws per seed (10)")
    p.add_argument("--preset", choices=list(PRESETS), default="paper",
                   help="paper (default), N16 (N = 16) or strong-los (k_factor_device 10, "
                   "steering LOS)")
    _scenario_options(p)
    p.add_argument("--samples", type=bounded_int("--samples"), metavar="S",
                   help="planning samples of every policy given without ':S'")
    p.add_argument("--sample-seed", type=bounded_int("--sample-seed"), default=0,
                   help="seed of the policies' sampled futures (0)")
    p.add_argument("--quick", action="store_true",
                   help="2 seeds, 1 realization, N = 3 (a smoke run)")
    p.add_argument("--workers", type=bounded_int("--workers"),
                   help="worker processes (default: cores)")
    p.add_argument("--serial", action="store_true", help="fly in this process")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks on errors")


def _fail(args: argparse.Namespace, exc: BaseException) -> int:
    if getattr(args, "debug", False):
        traceback.print_exc()
    print(f"error: {exc}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _plotting():
    """The flight figures, imported on first use with the file-only Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import casadi_uav.flight.figures as figures

    return figures


# --------------------------------------------------------------------------- writing
#: The files of ``fly`` in DIR (one result set).
FLY_FILES = ("flight.json", "flight_slots.png", "flight_slots.pdf")
#: The figures ``fly-study`` may draw in DIR.
STUDY_FIGURE_FILES = tuple(f"{stem}.{ext}" for stem in ("energy_ratio", "delivery_vs_samples",
                                                         "flight_slots")
                           for ext in ("png", "pdf"))
#: Every file of ``fly-study`` in DIR (its flight files aside).
STUDY_FILES = (STUDY_FILE, *TABLE_FILES, *STUDY_FIGURE_FILES)


class KeptWriteError(ResultSetError):
    """A study's file that could not be written: the error of its set, and what the folder
    keeps (exit 1, one line)."""

    def __init__(self, exc: ResultSetError, kept: str) -> None:
        super().__init__(exc.path, exc.folder, exc.reason)
        self.kept = kept

    def __str__(self) -> str:
        return f"{super().__str__()}; {self.kept}"


def _out_folder(out: str, files: Any) -> str:
    """The output folder, checked before anything flies (created, written in, ``files`` not
    folders), and every later write confined to it (:func:`casadi_uav.output.confine`: no
    symbolic link below it, nothing outside it)."""
    try:
        check_output_folder(out, files=files)
    except OutputPathError as exc:
        raise OutputPathError(f"--out: {exc}") from None
    confine(out)
    return out


def _check_flight_files(out: str, policies: Any, seeds: Any, realizations: int) -> None:
    """Before anything flies: the flight folders of the study are no symbolic links, and no
    flight file's place is taken by a folder (one listing per policy folder).

    Raises
    ------
    OutputPathError
        Naming the link or the folder.
    """
    for entry in policies:
        folder = os.path.dirname(flight_path(out, entry.label, 0, 0))
        try:
            path_inside(out, os.path.join(folder, "x.json"))  # flights/<label>: no link
        except OutputPathError as exc:
            raise OutputPathError(f"--out: {exc}") from None
        if not os.path.isdir(folder):
            continue
        taken = {e.name for e in os.scandir(folder) if e.is_dir(follow_symlinks=False)}
        for seed in seeds if taken else ():
            for r in range(realizations):
                path = flight_path(out, entry.label, seed, r)
                for name in (path, path.removesuffix(".json") + ".failed.json"):
                    if os.path.basename(name) in taken:
                        raise OutputPathError(f"--out: '{name}' is a folder, but a flight "
                                              "file is expected there")


def _kept_flights(out: str) -> list[tuple[str, str]]:
    """The finished flight files of a study folder, as (policy folder, file), by name."""
    base = os.path.join(out, "flights")
    kept = []
    if os.path.isdir(base):
        for label in sorted(os.listdir(base)):
            folder = os.path.join(base, label)
            if os.path.isdir(folder) and not os.path.islink(folder):
                kept += [(label, name) for name in sorted(os.listdir(folder))
                         if name.endswith(".json") and not name.endswith(".failed.json")
                         and os.path.isfile(os.path.join(folder, name))]
    return kept


def _cmd_fly(args: argparse.Namespace) -> int:
    try:
        out = _out_folder(args.out, FLY_FILES)
        overrides = _overrides(args)
        if args.R is not None:
            overrides["R"] = args.R
        if args.scenario_file:
            if args.preset is not None:
                raise ValueError("--preset and --scenario-file exclude each other: the preset "
                                 "draws a scenario, the file gives one")
            if overrides:
                raise ValueError(f"--{next(iter(overrides)).replace('_', '-')} applies to a "
                                 "generated scenario, not with --scenario-file")
            if args.seed is not None:
                raise ValueError("--seed and --scenario-file exclude each other: the seed "
                                 "draws a scenario, the file gives one")
            true = load_scenario(args.scenario_file)
        else:
            if args.preset is not None:
                overrides["preset"] = args.preset
            true = draw_scenario(0 if args.seed is None else args.seed, overrides)
        options = {}
        if args.samples is not None:
            if "samples" not in POLICIES[args.policy].defaults:
                raise ValueError(f"--samples: policy {args.policy} has no planning samples")
            options["samples"] = args.samples
            if POLICIES[args.policy].defaults.get("future") == "quantile":
                options["future"] = "sampled"  # S sampled futures
        policy = make_policy(args.policy, options)
        POLICIES[args.policy].check(true, options)  # what it cannot fly: named, before flying
        check_stacked_slots(options.get("samples"), true.N)  # the plan's NLP, planned
    except (ScenarioFileError, OutputPathError, ValueError) as exc:
        return _fail(args, exc)
    if certified_infeasible(true):
        return _infeasible(true, POLICIES[args.policy].options(options).get("design",
                                                                          "full-duplex"))
    bar = tqdm(total=true.N, desc=f"fly {args.policy}", unit="slot",
               disable=args.no_progress, file=sys.stderr)
    flight = fly(policy, true, sample_seed=args.sample_seed, progress=lambda n: bar.update())
    bar.close()
    oracle = flight if args.policy == "oracle" else fly(make_policy("oracle"), true)
    flight.oracle_energy = oracle.energy
    problems = verify_flight(flight)
    if problems:  # the simulator and the evaluator disagree: never written as a result
        raise RuntimeError("the flight does not re-evaluate: " + "; ".join(problems))
    times = np.array(flight.replan_times)
    ratio = flight.energy_ratio
    # one set: the flight and its figure, all or nothing, and nothing of an earlier flight
    # (without --plot the earlier flight's figure goes); signals held from the line on
    files = ResultFolder(out).result_set(lambda tag: [os.path.join(out, f) for f in FLY_FILES])
    with files:
        print(f"{flight.policy}: E = {flight.energy:.6g} J (oracle {oracle.energy:.6g} J, "
              f"ratio {ratio:.3f}); "
              + ("every R_k delivered" if flight.delivered else
                 f"shortfall {np.round(flight.shortfall, 1).tolist()} bit")
              + (f"; re-plan median {np.median(times) * 1e3:.0f} ms, max "
                 f"{np.max(times) * 1e3:.0f} ms" if times.size else ""), flush=True)
        write_json(os.path.join(out, "flight.json"), flight_to_dict(flight), into=files)
        if args.plot:
            _plotting().plot_flight_slots(flight, os.path.join(out, "flight_slots"),
                                          oracle=None if oracle is flight else oracle,
                                          into=files)
    print("wrote " + ", ".join(files.written))
    for path in files.removed:
        print(f"removed {path} (superseded)")
    return EXIT_OK


def _infeasible(true: Scenario, design: str) -> int:
    """``fly`` on a demand the certified bounds prove infeasible answers as ``solve`` does:
    the diagnosis (certified verdict, reachable fraction), exit 1, nothing flown."""
    print("the demand is certified infeasible: no policy can deliver it; diagnosing "
          "(certified bounds, reachable fraction) ...", flush=True)
    sol = get_method(DESIGN_METHODS[design]).run(true)  # not started: certified infeasible
    sol = explain_failure(sol, time_budget=DIAGNOSE_SECONDS, search=False,
                          hint="smallest P_max / T that work: casadi-uav solve --method "
                          f"{sol.method} --diagnose-budget SECONDS")
    print(sol.info["diagnosis"]["message"], flush=True)
    print(f"failed: {sol.method}: status {sol.status} (certified); nothing flown",
          file=sys.stderr)
    return EXIT_FAILED


def _table(summary: list[dict]) -> str:
    """The per-policy table of ``fly-study``: deliveries, E / E_oracle, shortfall, re-plan
    wall times, the re-plans that failed and fell back to the previous plan, and the flights
    that raised (a policy whose every flight raised is shown as failed)."""
    lines = [f"{'policy':<24s} {'flights':>7s} {'deliver':>8s} {'E/E* med':>9s} "
             f"{'p90':>6s} {'max':>7s} {'short.':>7s} {'replan med':>11s} {'max':>8s} "
             f"{'failed re-plans':>15s} {'raised':>6s}"]
    for r in summary:
        if r["flights"] == 0:
            lines.append(f"{r['policy']:<24s} {0:>7d} failed: all {r['failed_flights']} "
                         "flight(s) raised (see the warnings)")
            continue
        short = "-" if r["shortfall_median"] != r["shortfall_median"] else \
            f"{100 * r['shortfall_median']:.1f}%"
        rp = "-" if r["replan_median"] != r["replan_median"] else \
            f"{1e3 * r['replan_median']:.0f} ms"
        rmax = "-" if r["replan_max"] != r["replan_max"] else f"{r['replan_max']:.2f} s"
        lines.append(f"{r['policy']:<24s} {r['flights']:>7d} "
                     f"{100 * r['delivery_rate']:>7.1f}% {r['ratio_median']:>9.3f} "
                     f"{r['ratio_p90']:>6.2f} {r['ratio_max']:>7.2f} {short:>7s} "
                     f"{rp:>11s} {rmax:>8s} {r['fallbacks']:>15d} {r['failed_flights']:>6d}")
    return "\n".join(lines)


def _cmd_fly_study(args: argparse.Namespace) -> int:
    try:
        policies = parse_policies(args.policies, samples=args.samples)
        if "oracle" not in [p.name for p in policies]:
            policies = parse_policies(["oracle", *args.policies.split(",")],
                                      samples=args.samples)
        overrides = {**PRESETS[args.preset], **_overrides(args)}
        n_seeds, realizations = args.n_seeds, args.realizations
        if args.quick:
            n_seeds, realizations = QUICK["n_seeds"], QUICK["realizations"]
            overrides = {**QUICK["overrides"], **overrides}
        if args.serial and args.workers:
            raise ValueError("--serial and --workers exclude each other")
        # a bad override fails here, named; then what a policy cannot fly, before flying
        first = Scenario.generate(args.seed, **overrides)
        check_policies(policies, first)
        for entry in policies:  # the plans' NLPs, planned before anything flies
            check_stacked_slots(entry.options.get("samples"), first.N)
        out = _out_folder(args.out, STUDY_FILES)  # made only once the options are good
        _check_flight_files(out, policies, range(args.seed, args.seed + n_seeds), realizations)
    except (OutputPathError, ValueError) as exc:
        return _fail(args, exc)
    executor = open_executor(parallel=not args.serial, workers=args.workers)
    bar = tqdm(desc="fly-study", unit="flight", disable=args.no_progress, file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    files = None
    try:
        try:
            study = fly_study(out, policies, range(args.seed, args.seed + n_seeds),
                              realizations, overrides=overrides, sample_seed=args.sample_seed,
                              executor=executor, progress=progress, write=False)
        except FlightStudyConfigError as exc:
            return _fail(args, exc)
        finally:
            bar.close()
            executor.close()
        # the tables and the figures: one set, all or nothing, and only this run's figures
        files = ResultSet(out)
        with files:
            files.keep_only(os.path.join(out, f) for f in STUDY_FIGURE_FILES)
            study.save(out, into=files)
            if not args.no_figures:
                _study_figures(out, study, into=files)
    except KeyboardInterrupt as exc:  # the line says what the folder keeps, counted on disk
        raise StudyInterrupted(_kept_flights(out), out, exc, what="flight",
                               complete=files is not None and bool(files.written)) from None
    except ResultSetError as exc:  # a full disk: the file, and what the folder keeps
        raise KeptWriteError(exc, f"{len(_kept_flights(out))} finished flight(s) kept in "
                             f"{out}; the same command resumes once the file can be "
                             "written") from None
    print(_table(study.summary))
    print(f"{study.flown} flights flown; stored flights: {study.reused} reproduced bit for "
          f"bit, {study.replaced} replaced (a stored flight is never reported: re-flown)")
    for item in study.failed:
        t = item["task"]
        print(f"warning: {t['label']} seed {t['seed']} draw {t['realization']} raised "
              f"({item['error']}); kept as a .failed.json, flown again on resume",
              file=sys.stderr)
    print("wrote " + ", ".join(files.written))
    for path in files.removed:
        print(f"removed {path} (superseded)")
    return EXIT_OK


def _study_figures(out: str, study: Any, into: ResultSet) -> list[str]:
    figures = _plotting()
    order = study.config["order"]
    written = figures.plot_energy_ratios(study.rows, order, os.path.join(out, "energy_ratio"),
                                         into=into)
    samples = {label: entry["options"].get("samples")
               for label, entry in study.config["policies"].items()
               if entry["options"].get("future") == "sampled"}
    families = {}
    for label in samples:
        families.setdefault(study.config["policies"][label]["name"], set()).add(
            samples[label])
    if any(len(v) > 1 for v in families.values()):
        written += figures.plot_delivery_vs_samples(study.summary, samples,
                                                    os.path.join(out, "delivery_vs_samples"),
                                                    into=into)
    if not study.flights["oracle"]:
        return written
    first = min(study.flights["oracle"])
    causal = [r for r in study.summary if r["flights"]
              and not POLICIES[study.config["policies"][r["policy"]]["name"]].anticipative]
    # the flight of the first true scenario, by the causal policy that delivers most often
    # (then at the lowest median E / E_oracle)
    shown = min(causal, key=lambda r: (-r["delivery_rate"], r["ratio_median"]),
                default=None)
    shown = None if shown is None else shown["policy"]
    if shown is not None and first in study.flights[shown]:
        written += figures.plot_flight_slots(study.flights[shown][first],
                                             os.path.join(out, "flight_slots"),
                                             oracle=study.flights["oracle"][first], into=into)
    return written


#: Handlers of the flight commands (``args -> exit status``).
FLIGHT_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "fly": _cmd_fly, "fly-study": _cmd_fly_study}
