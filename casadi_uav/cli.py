"""Command line ``casadi-uav`` (also ``python -m casadi_uav``): it parses and prints.

Subcommands::

    casadi-uav solve      --method NAME                        (one method of METHODS)
    casadi-uav compare    [--methods joint,sca-paper,...]      (table + Fig. 1 + breakdown)
    casadi-uav sweep      [--t-values 0.5,1,2 | --t-min --t-max --t-points]  (Figs. 2, 3)
    casadi-uav montecarlo [--n-seeds 20 --workers 2 | --scheduler tcp://...]
    casadi-uav duplex     [--n-seeds 20 --betas ... --kappas ... --harvesters ...]  (E_FD/E_HD)
    casadi-uav figures    --results DIR                        (redraw from saved results)

The work is done by the library (:mod:`casadi_uav.comparison`, :mod:`casadi_uav.sweep`,
:mod:`casadi_uav.montecarlo`, :mod:`casadi_uav.duplex`); method names, their choices in every
option and their labels come from :data:`casadi_uav.METHODS`, the solver flags' defaults from
the option dataclasses (:mod:`casadi_uav.options`). A list option (``--methods``,
``--t-values``, ``--betas``, ...) that names a value twice is refused.

The scenario comes from ``--scenario-file`` (JSON of :mod:`casadi_uav.io`) or is generated
from ``--seed`` with the overrides ``--t-move --N --K --M --R`` (and the mission's
``--durations --T-max --battery-wh``, which also apply to a file); ``--preset NAME``
(:data:`casadi_uav.presets.PRESETS`, docs/presets.md) generates the preset's mission instead
(``Scenario.preset``), the same overrides applying to it; it excludes ``--scenario-file``.

Exit status: 0 success; 1 a solver failed or the result is infeasible; 2 bad input (bad
JSON, invalid scenario, unknown option or method, a method that cannot take the scenario,
conflicting options, an output path that cannot be written, a Monte-Carlo folder of another
configuration, a Dask scheduler that cannot be reached, a results folder that does not
validate) with one line on stderr naming the field or option (no traceback unless
``--debug``), always before any solving; 130 interrupted (Ctrl-C), 143 terminated (SIGTERM),
129 hung up (SIGHUP), with one line saying what was kept (a further signal while the command
stops is ignored).

Reliability (README, "Reliability"): every input and the output path are checked before any
solving; result files are written only when a command has them, as one result set per command
(:class:`casadi_uav.io.ResultSet`: tables, solutions and figures all or nothing, every writer
given ``into=`` the set; SIGINT, SIGTERM and SIGHUP while the set is drawn and written wait
until it is complete, a second one abandons it), so an interrupt, a full disk or a failure
never replaces an existing result; a Monte-Carlo study keeps every finished draw.

Infeasible demands: ``solve`` answers with the certified verdict and the verified reachable
fraction within :data:`DEFAULT_ANSWER_SECONDS` of its start (paper size); the deeper searches
for the P_max and T that work run only under ``--diagnose-budget SECONDS``, with a progress
bar.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import signal
import sys
import threading
import time
import traceback
import urllib.parse
from collections.abc import Sequence
from typing import Any

import numpy as np

from .cli_flight import FLIGHT_COMMANDS, add_flight_commands  # fly, fly-study
from .cli_types import (
    OPTION_BOUNDS,
    RECORD_BYTES,
    WORKER_BYTES,
    MemoryPlanError,
    bounded_int,
    plan_memory,
    shown,
)
from .cli_types import nonnegative_float as _nonnegative_float
from .cli_types import positive_float as _positive_float
from .comparison import compare_methods
from .diagnosis import explain_failure
from .draws import DRAW_FILE, STUDY_FILE, DrawStore, StudyConfigError, draw_scenario
from .draws import TABLE_FILES as MONTECARLO_TABLES
from .duplex import (
    BASELINE,
    DEFAULT_BETAS,
    DEFAULT_DESIGNS,
    DEFAULT_KAPPAS,
    HARVESTERS,
    duplex_study,
    point_names,
)
from .duplex import QUICK as DUPLEX_QUICK
from .duplex import TABLE_FILES as DUPLEX_TABLES
from .executors import SchedulerUnreachable, open_executor
from .interrupts import report as report_interrupt
from .io import (
    FIGURE_FORMATS,
    OutputPathError,
    ResultSet,
    ResultSetError,
    ScenarioFileError,
    check_output_file,
    check_output_folder,
    load_scenario,
    save_solution,
    write_csv,
    write_json,
)
from .methods import METHODS, get_method
from .montecarlo import StudyInterrupted, monte_carlo
from .output import ResultFolder, confine, journal
from .presets import PRESETS
from .records import (
    DEFAULT_METHODS,
    check_methods_accept,
    check_methods_fit,
    read_solution,
    scenario_key,
)
from .scenario import (
    DURATION_MODES,
    PAPER_DEFAULTS,
    PAPER_R_BITS,
    SCALAR_RANGES,
    Scenario,
    accepted_range,
)
from .sweep import SweepResult, check_t_values, convergence_stem, sweep_t

__all__ = ["main", "build_parser", "InputError", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT",
           "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _plotting():
    """casadi_uav.plotting, imported on first use with the file-only Agg backend (a command
    that draws nothing does not pay matplotlib's import, and never opens a window)."""
    import matplotlib

    matplotlib.use("Agg")
    from . import plotting

    return plotting


PROG = "casadi-uav"
#: ``solve`` on an infeasible demand: the certified verdict and the reachable fraction come
#: within this many seconds of the command's start (the fraction search gets what is left,
#: at least MIN_FRACTION_SECONDS).
DEFAULT_ANSWER_SECONDS = 6.5
#: Least time the default reachable-fraction search gets, s.
MIN_FRACTION_SECONDS = 1.0
#: Schemes of a Dask scheduler address another process can reach (an ``inproc://`` address
#: exists only inside the process that made it).
SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")
#: The figures of ``compare`` and ``figures`` (file stems in --out; a failed comparison
#: beside a complete one adds ".failed").
FIGURE_NAMES = ("fig1_trajectories", "energy_breakdown")
#: The figures of ``duplex`` (file stems in --out).
DUPLEX_FIGURES = ("duplex_ratio", "duplex_slots")


class InputError(Exception):
    """Bad user input; the message names the option or field (exit status 2)."""


class SolverFailure(Exception):
    """A solver failed or returned an infeasible point (exit status 1)."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        raise InputError(f"{self.prog}: {message}")


# --------------------------------------------------------------------------- option types
def _battery_wh(text: str) -> float:
    """``--battery-wh``: a number within the accepted range of ``battery_wh``, Wh (> 0)."""
    value = _positive_float(text)
    high = SCALAR_RANGES["battery_wh"][1]
    if value > high:
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is outside the accepted range "
                                         f"{accepted_range('battery_wh')}")
    return value


def _distinct(values: list, example: str) -> list:
    if not values:
        raise argparse.ArgumentTypeError(f"needs at least one value, e.g. {example}")
    bound = OPTION_BOUNDS["values"]
    if len(values) > bound.high:
        raise argparse.ArgumentTypeError(f"{len(values):,} values are above the bound "
                                         f"{bound.high:,} ({bound.why}; "
                                         "cli_types.OPTION_BOUNDS)")
    repeated = [v for i, v in enumerate(values) if v in values[:i]]
    if repeated:
        raise argparse.ArgumentTypeError(f"names {repeated[0]} more than once")
    return values


def _float_list(text: str) -> list[float]:
    return _distinct([_positive_float(part.strip()) for part in text.split(",")
                      if part.strip()], "0.5,1,2")


def _nonneg_float_list(text: str) -> list[float]:
    return _distinct([_nonnegative_float(part.strip()) for part in text.split(",")
                      if part.strip()], "0,0.005")


def _harvester_list(text: str) -> list[str]:
    names = [part.strip() for part in text.split(",") if part.strip()]
    for name in names:
        if name not in HARVESTERS:
            raise argparse.ArgumentTypeError(
                f"unknown harvester '{name}' (choose from {', '.join(HARVESTERS)})")
    return _distinct(names, ",".join(HARVESTERS))


def _method_list(text: str) -> list[str]:
    names = [part.strip() for part in text.split(",") if part.strip()]
    for name in names:
        if name not in METHODS:
            raise argparse.ArgumentTypeError(
                f"unknown method '{name}' (choose from {', '.join(METHODS)})")
    return _distinct(names, ",".join(list(METHODS)[:2]))


def _add_methods_option(p: argparse.ArgumentParser, default: Sequence[str]) -> None:
    p.add_argument("--methods", type=_method_list, default=list(default),
                   help=f"comma-separated methods of {', '.join(METHODS)} "
                   f"(default {','.join(default)})")


#: The solver flags of every command: flag -> (field of the methods' options, what it sets).
SOLVER_FLAGS = {
    "--starts": ("starts", "number of starts"),
    "--max-outer": ("max_outer", "maximum outer iterations"),
    "--max-inner": ("max_inner", "maximum inner iterations"),
}


def _owners(field_name: str) -> list[str]:
    """The methods whose options have ``field_name`` (``starts``: those with multi-start)."""
    return [m.name for m in METHODS.values() if field_name in m.option_fields()
            and (field_name != "starts" or m.multi_start)]


def _field_default(field_name: str) -> str:
    """The default of an option field over the methods that have it (from the dataclasses)."""
    defaults = {f.default for m in METHODS.values() for f in dataclasses.fields(m.options_type)
                if f.name == field_name and f.default is not dataclasses.MISSING}
    return f"{defaults.pop()}" if len(defaults) == 1 else "that of each method"


# --------------------------------------------------------------------------- parser
def _common_options() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("scenario")
    g.add_argument("--scenario-file", metavar="JSON",
                   help="scenario JSON file (default: generate one from --seed)")
    g.add_argument("--seed", type=bounded_int("--seed"), default=None,
                   help="seed of the generated scenario (default 0)")
    g.add_argument("--preset", choices=list(PRESETS), default=None,
                   help="generate a named mission instead of the paper's scenario: "
                   + "; ".join(f"{p.name}: {p.description}" for p in PRESETS.values())
                   + " (docs/presets.md; excludes --scenario-file)")
    g.add_argument("--R", type=_positive_float, metavar="BITS",
                   help="demand R_k of every device, bit (default "
                   f"{PAPER_R_BITS:g}, or the preset's)")
    g.add_argument("--durations", choices=list(DURATION_MODES), default=None,
                   help="fixed: every slot T/N and every flight t (the paper, default); free: "
                   "hover parts and flight times are decisions within --T-max "
                   "(docs/formulation.md, section 7.5; methods joint-hd, joint, benchmark-fhc)")
    g.add_argument("--T-max", dest="T_max", type=_nonnegative_float, metavar="S",
                   help="mission-time cap of free durations, s (default T + (N + 1) t)")
    g.add_argument("--battery-wh", dest="battery_wh", type=_battery_wh, metavar="WH",
                   help="battery capacity of the UAV, Wh: the total energy must fit (default "
                   "none; docs/formulation.md, section 7.5)")
    g.add_argument("--t-move", type=_positive_float, metavar="S",
                   help="moving time t between hover points, s (default "
                   f"{PAPER_DEFAULTS['t_move']:g})")
    for name, what in (("N", "hover slots"), ("K", "devices"), ("M", "UAV antennas")):
        g.add_argument(f"--{name}", type=bounded_int(f"--{name}"),
                       help=f"number of {what} (default {PAPER_DEFAULTS[name]})")
    s = common.add_argument_group("solvers")
    for flag, (name, what) in SOLVER_FLAGS.items():
        s.add_argument(flag, type=bounded_int(flag), dest=name, default=None,
                       help=f"{what} of {', '.join(_owners(name))} "
                       f"(default {_field_default(name)})")
    o = common.add_argument_group("output")
    o.add_argument("--out", metavar="PATH", help="where result files are written")
    o.add_argument("--no-progress", action="store_true", help="hide progress bars")
    # SUPPRESS: a subcommand's --debug must not reset the top-level "casadi-uav --debug ..."
    o.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks on errors")
    return common


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``casadi-uav`` (one subparser per subcommand)."""
    common = _common_options()
    parser = _Parser(prog=PROG, description="Energy-efficient data collection and WPT with a "
                     "MIMO full-duplex UAV: joint NLP (CasADi + IPOPT) vs SCA.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser,
                                metavar="{solve,compare,sweep,montecarlo,duplex,figures,fly,fly-study}")

    p = sub.add_parser("solve", parents=[common], help="solve one method on one scenario",
                       description="Solve one method; print its summary; write the solution "
                       "JSON to --out (file, or folder -> <method>.json).")
    p.add_argument("--method", required=True, choices=list(METHODS),
                   help="method to run: " + "; ".join(f"{m.name}: {m.description}"
                                                      for m in METHODS.values()))
    p.add_argument("--no-diagnose", action="store_true",
                   help="on failure, skip the (solver-based) reachable-fraction search (the "
                   "certified verdict is always given)")
    p.add_argument("--diagnose-budget", type=_nonnegative_float, metavar="SECONDS",
                   help="on failure, run the full diagnosis (reachable fraction and the "
                   "smallest P_max / T found to work) for at most SECONDS, with a progress "
                   f"bar (default: certified verdict and reachable fraction within "
                   f"{DEFAULT_ANSWER_SECONDS:g} s)")
    p.add_argument("--plot", action="store_true",
                   help="also draw the trajectory and per-slot figures next to --out")

    p = sub.add_parser("compare", parents=[common], help="run several methods on one scenario",
                       description="Run several methods on one scenario; write "
                       "comparison.csv/json, solutions/*.json, Fig. 1 and the energy breakdown "
                       "to --out (folder, default results/compare).")
    _add_methods_option(p, list(METHODS))

    p = sub.add_parser("sweep", parents=[common], help="energy vs moving time t (Figs. 2, 3)",
                       description="Sweep the moving time t (joint NLP warm-started along the "
                       "sweep); write sweep.csv/json, fig2 and fig3 to --out (folder, default "
                       "results/sweep).")
    p.add_argument("--t-values", type=_float_list, metavar="LIST",
                   help="comma-separated moving times, s (overrides --t-min/max/points)")
    p.add_argument("--t-min", type=_positive_float, default=0.5, help="first t, s (0.5)")
    p.add_argument("--t-max", type=_positive_float, default=3.0, help="last t, s (3)")
    p.add_argument("--t-points", type=bounded_int("--t-points"), default=11,
                   help="number of t (11)")
    _add_methods_option(p, DEFAULT_METHODS)

    p = sub.add_parser("montecarlo", parents=[common], help="methods over many random draws",
                       description="Monte-Carlo study over seeds --seed .. --seed+n-1: mean, "
                       "spread and win rate per method. One JSON file per draw in --out "
                       "(default results/montecarlo); rerunning resumes.")
    p.add_argument("--n-seeds", type=bounded_int("--n-seeds"), default=20,
                   help="number of draws (20)")
    _add_methods_option(p, DEFAULT_METHODS)
    p.add_argument("--workers", type=bounded_int("--workers"),
                   help="worker processes (default: cores)")
    p.add_argument("--serial", action="store_true", help="solve in this process")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")

    p = sub.add_parser("duplex", parents=[common], help="where full duplex pays (E_FD / E_HD)",
                       description="Duplex designs against the half-duplex baseline "
                       f"({BASELINE}): the energy ratio E_design / E_baseline over Monte-Carlo "
                       "draws (seeds --seed .. --seed+n-1) as beta and kappa vary, for both "
                       "harvesters. Resumable (one Monte-Carlo folder per design and point); "
                       "writes duplex.json/csv, duplex_ratio.png/pdf and duplex_slots.png/pdf "
                       "(from the stored solutions) to --out (default results/duplex).")
    p.add_argument("--n-seeds", type=bounded_int("--n-seeds"), default=None,
                   help="number of draws (20; --quick: 2)")
    p.add_argument("--designs", type=_method_list, default=list(DEFAULT_DESIGNS),
                   help=f"comma-separated designs (methods) compared, the baseline {BASELINE} "
                   f"among them (default {','.join(DEFAULT_DESIGNS)})")
    p.add_argument("--betas", type=_nonneg_float_list, metavar="LIST",
                   help="comma-separated beta values >= 0 (default 9 values from 1e-5 to 1e-1)")
    p.add_argument("--kappas", type=_nonneg_float_list, metavar="LIST",
                   help="comma-separated kappa values >= 0 (default "
                   f"{','.join(f'{k:g}' for k in DEFAULT_KAPPAS)})")
    p.add_argument("--harvesters", type=_harvester_list, default=list(HARVESTERS),
                   help=f"comma-separated harvesters (default {','.join(HARVESTERS)})")
    p.add_argument("--quick", action="store_true",
                   help=f"{len(DUPLEX_QUICK['seeds'])} draws, "
                   f"{len(DUPLEX_QUICK['betas'])} beta values, the paper's kappa, "
                   f"N = {DUPLEX_QUICK['overrides']['N']} (smoke run)")
    p.add_argument("--workers", type=bounded_int("--workers"),
                   help="worker processes (default: cores)")
    p.add_argument("--serial", action="store_true", help="solve in this process")

    p = sub.add_parser("figures", parents=[common], help="redraw figures from saved results",
                       description="Redraw figures from a results folder: sweep.json -> fig2, "
                       "fig3; solutions/*.json -> fig1, breakdown, per-slot charts.")
    p.add_argument("--results", required=True, metavar="DIR", help="results folder")
    add_flight_commands(sub)  # fly, fly-study: casadi_uav/cli_flight.py
    return parser


# --------------------------------------------------------------------------- helpers
def _warn(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides = {name: getattr(args, name) for name in ("N", "K", "M")
                 if getattr(args, name) is not None}
    if args.t_move is not None:
        overrides["t_move"] = args.t_move
    if getattr(args, "R", None) is not None:
        overrides["R"] = args.R
    for name in ("durations", "T_max", "battery_wh"):
        if getattr(args, name, None) is not None:
            overrides[name] = getattr(args, name)
    return overrides


def _generated(args: argparse.Namespace) -> dict[str, Any]:
    """The overrides of a generated scenario, with ``"preset"`` when ``--preset`` is given
    (:func:`casadi_uav.draws.draw_scenario`)."""
    overrides = _overrides(args)
    if getattr(args, "preset", None) is not None:
        if args.scenario_file:
            raise InputError("--preset cannot be combined with --scenario-file (the file "
                             "holds the whole scenario)")
        overrides["preset"] = args.preset
    return overrides


def _scenario(args: argparse.Namespace) -> Scenario:
    overrides = _generated(args)
    if args.scenario_file:
        for name in ("N", "K", "M"):
            if getattr(args, name) is not None:
                raise InputError(f"--{name} cannot be combined with --scenario-file (the "
                                 "file fixes the array shapes)")
        if args.seed is not None:
            raise InputError("--seed cannot be combined with --scenario-file (the file holds "
                             "its own channel draw)")
        try:
            scenario = load_scenario(args.scenario_file)
        except ScenarioFileError as exc:
            raise InputError(f"--scenario-file: {exc}") from None
        if args.t_move is not None:
            try:
                scenario = scenario.replace(t_move=args.t_move)
            except ValueError as exc:
                raise InputError(f"--t-move: {exc}") from None
        if args.R is not None:
            try:
                scenario = scenario.replace(R=np.full(scenario.K, args.R))
            except ValueError as exc:
                raise InputError(f"--R: {exc}") from None
        for name, flag in (("durations", "--durations"), ("T_max", "--T-max"),
                           ("battery_wh", "--battery-wh")):
            if getattr(args, name) is not None:
                try:
                    scenario = scenario.replace(**{name: getattr(args, name)})
                except ValueError as exc:
                    raise InputError(f"{flag}: {exc}") from None
        return scenario
    try:
        return draw_scenario(args.seed or 0, overrides)
    except ValueError as exc:
        raise InputError(f"invalid scenario: {exc}") from None


def _options(args: argparse.Namespace, methods: Sequence[str]) -> dict[str, Any]:
    """The options object of each method from the solver flags (:data:`SOLVER_FLAGS`).

    Only the flags given on the command line are set; every other field keeps the default of
    its options dataclass. ``--starts`` > 1 with no selected method that has multi-start is
    an input error; with some, the others are named in a warning. A flag that no selected
    method has: a warning.
    """
    given = {name: getattr(args, name) for name, _ in SOLVER_FLAGS.values()
             if getattr(args, name, None) is not None}
    starts = given.get("starts", 1)
    if starts > 1:
        without = [m for m in methods if not get_method(m).multi_start]
        if len(without) == len(methods):
            raise InputError(f"--starts {starts}: {', '.join(methods)} ha"
                             f"{'s' if len(methods) == 1 else 've'} no multi-start (methods "
                             f"with starts: {', '.join(_owners('starts'))})")
        if without:
            _warn(f"--starts applies to {', '.join(m for m in methods if m not in without)} "
                  f"only; {', '.join(without)} solve once")
    unused = [flag for flag, (name, _) in SOLVER_FLAGS.items() if name != "starts"
              and name in given and not any(name in get_method(m).option_fields()
                                            for m in methods)]
    if unused:
        owners = sorted({m for flag in unused for m in _owners(SOLVER_FLAGS[flag][0])},
                        key=list(METHODS).index)
        _warn(f"{' and '.join(unused)} only appl{'ies' if len(unused) == 1 else 'y'} to "
              f"{', '.join(owners)}, none of which is selected")
    options = {}
    for name in methods:
        method = get_method(name)
        fields = {k: v for k, v in given.items() if k in method.option_fields()
                  and (k != "starts" or method.multi_start)}
        try:
            options[name] = method.options(**fields)
        except ValueError as exc:
            raise InputError(str(exc)) from None
    return options


def _check_accept(methods: Sequence[str], scenarios: Sequence[Scenario], option: str) -> None:
    """Every method can take every scenario (harvester, ...) and fits in memory at its size
    (the heavy methods' size estimate), before any solving."""
    for scenario in scenarios:
        try:
            check_methods_accept(methods, scenario)
            check_methods_fit(methods, scenario)
        except ValueError as exc:
            raise InputError(f"{option}: {exc}") from None


def _plan(parts: dict[str, float], options: str) -> None:
    """The memory a command will hold, planned before it holds it (exit 2 above the
    limit)."""
    try:
        plan_memory(parts, options)
    except MemoryPlanError as exc:
        raise InputError(str(exc)) from None


def _worker_memory(args: argparse.Namespace, tasks: int) -> dict[str, float]:
    """The planned memory of a study's worker processes (:data:`cli_types.WORKER_BYTES`)."""
    if args.serial or getattr(args, "scheduler", None):
        return {}
    workers = min(args.workers or os.cpu_count() or 1, max(1, tasks))
    return {f"{workers} worker processes": workers * WORKER_BYTES}


def _out_dir(args: argparse.Namespace, default: str, files: Sequence[str] = ()) -> str:
    """The output folder, checked (created, written in) before any solving; ``files`` (names
    relative to it) must not be folders. ``--out ""`` is an error, not the default."""
    out = default if args.out is None else args.out
    try:
        check_output_folder(out, files=files)
    except OutputPathError as exc:
        raise InputError(f"--out: {exc}") from None
    confine(out)  # the path guard of every later write: inside --out, no symbolic link
    return out


def _solution_path(args: argparse.Namespace) -> str | None:
    """The solution file of ``solve`` (``--out`` a file, or a folder -> <method>.json),
    checked before solving; None without --out (``--out ""`` is an error)."""
    if args.out is None:
        return None
    out = args.out
    try:
        if os.path.isdir(out) or out.endswith(os.sep) or (os.altsep and out.endswith(
                os.altsep)):
            path = os.path.join(check_output_folder(out), f"{args.method}.json")
        else:
            path = check_output_file(out)
        # the other files of the set, whichever the outcome: the failed copy, the figures
        failed = _failed_copy(path)
        names = [failed, *(_solution_figures(path) + _solution_figures(failed)
                           if args.plot else [])]
        check_output_folder(os.path.dirname(path) or ".",
                            files=[os.path.basename(name) for name in names])
        confine(os.path.dirname(path) or ".")
        return path
    except OutputPathError as exc:
        raise InputError(f"--out: {exc}") from None


def _t_values(args: argparse.Namespace, scenario: Scenario) -> list[float]:
    """The moving times of ``sweep``, each checked against the range of t_move."""
    if args.t_values:
        t_values, option = args.t_values, "--t-values"
    else:
        if args.t_max < args.t_min:
            raise InputError("--t-max must be >= --t-min")
        if args.t_max == args.t_min and args.t_points > 1:
            raise InputError(f"--t-points {args.t_points} with --t-min = --t-max repeats one "
                             "moving time (use --t-points 1)")
        t_values = [float(t) for t in np.linspace(args.t_min, args.t_max, args.t_points)]
        option = "--t-min/--t-max"
    try:
        t_values = check_t_values(t_values)
        for t in t_values:
            scenario.replace(t_move=t)
    except ValueError as exc:
        raise InputError(f"{option}: {exc}") from None
    return t_values


def _check_scheduler(address: str) -> None:
    """A Dask scheduler address another process can reach, such as tcp://127.0.0.1:8786."""
    parsed = urllib.parse.urlsplit(address)
    try:
        port = parsed.port
    except ValueError:
        port = None
    if parsed.scheme not in SCHEDULER_SCHEMES or not parsed.hostname or port is None \
            or not 0 < port < 65536:
        raise InputError(f"--scheduler: '{address}' is not a scheduler address like "
                         f"tcp://127.0.0.1:8786 (schemes: {', '.join(SCHEDULER_SCHEMES)})")


def _executor(args: argparse.Namespace):
    """The executor of a study command; a Dask scheduler is reached now (exit 2 if not)."""
    try:
        return open_executor(parallel=not args.serial, workers=args.workers,
                             scheduler=getattr(args, "scheduler", None))
    except SchedulerUnreachable as exc:
        raise InputError(f"--scheduler: {exc}") from None


def _say(text: str) -> None:
    print(text, flush=True)


def _figure_files(base: str) -> list[str]:
    """The files of the figure ``base`` (``base.png``, ``base.pdf``)."""
    return [f"{base}.{fmt}" for fmt in FIGURE_FORMATS]


def _solution_figures(path: str) -> list[str]:
    """The figure files ``solve --plot`` writes next to the solution file ``path``."""
    base = os.path.splitext(path)[0]
    return [f for kind in ("_trajectory", "_slots") for f in _figure_files(base + kind)]


def _say_written(files: ResultSet) -> None:
    for path in files.written:
        _say(f"wrote {path}")
    for path in files.removed:
        _say(f"removed {path} (superseded)")


def _comparison_family(tag: str, methods: Sequence[str] = tuple(METHODS)) -> list[str]:
    """Every file ``compare`` may write with ``tag`` (names relative to --out, methods of the
    registry only): its tables, figures and one solution per method."""
    return [f"comparison{tag}.csv", f"comparison{tag}.json",
            *(f for stem in FIGURE_NAMES for f in _figure_files(stem + tag)),
            *(os.path.join("solutions", f"{m}{tag}.json") for m in methods)]


def _comparison_files(methods: Sequence[str]) -> list[str]:
    """The files ``compare`` may write (names relative to --out), complete or failed."""
    return [name for tag in ("", ResultFolder.FAILED)
            for name in _comparison_family(tag, methods)]


def _failed_copy(path: str) -> str:
    """``x.json`` -> ``x.failed.json`` (``x`` -> ``x.failed.json``): where a failed result
    goes next to a result (the rule of :func:`casadi_uav.io.save_solution`)."""
    return (path[:-5] if path.endswith(".json") else path) + ".failed.json"


def _solution_family(path: str, tag: str) -> list[str]:
    """The files of ``solve --out path`` with ``tag``: the solution and its figures."""
    target = path if tag == "" else _failed_copy(path)
    return [target, *_solution_figures(target)]


def _sweep_family(out: str, tag: str) -> list[str]:
    """The files of ``sweep`` with ``tag``: the tables, and (complete only) the figures, one
    Fig. 3 panel per registry method that could have one."""
    files = [os.path.join(out, f"sweep{tag}.{ext}") for ext in ("csv", "json")]
    if tag == "":
        files += [f for stem in ("fig2_energy_vs_t", *map(convergence_stem, METHODS))
                  for f in _figure_files(os.path.join(out, stem))]
    return files


# --------------------------------------------------------------------------- commands
def _cmd_solve(args: argparse.Namespace) -> int:
    if args.plot and not args.out:
        raise InputError("--plot needs --out (the figures are written next to the solution)")
    if args.no_diagnose and args.diagnose_budget is not None:
        raise InputError("--no-diagnose and --diagnose-budget contradict each other")
    scenario = _scenario(args)
    method = get_method(args.method)
    _check_accept([args.method], [scenario], "--method")
    options = _options(args, [args.method])[args.method]
    out = _solution_path(args)
    sol = method.run(scenario, options)
    # (with free durations only the certified part: the searches vary the fixed grid's T)
    if not sol.ok and not args.no_diagnose and not scenario.free_durations:
        if args.diagnose_budget is None:
            _say("no feasible result; diagnosing (certified bounds, reachable fraction) ...")
            budget = max(MIN_FRACTION_SECONDS,
                         args.started + DEFAULT_ANSWER_SECONDS - time.monotonic())
            sol = explain_failure(sol, time_budget=budget, search=False,
                                  hint="smallest P_max / T that work: --diagnose-budget "
                                  "SECONDS")
        else:
            _say(f"no feasible result; diagnosing for at most {args.diagnose_budget:g} s "
                 "(certified bounds, reachable fraction, P_max and T that work) ...")
            sol = explain_failure(sol, time_budget=args.diagnose_budget, search=True,
                                  progress=not args.no_progress)
    stopped = sol.info.get("stopped_by")  # joint NLP: how the last IPOPT call ended
    reseeds = len(sol.info.get("reseeds") or ())
    files = contextlib.nullcontext()
    if out:
        # the folder's policy: a failure never replaces a result (it goes beside it as
        # .failed), a success supersedes the failed copies, and the set is this run's
        folder = ResultFolder(os.path.dirname(out) or ".", marker=os.path.basename(out))
        tag = folder.tag(sol.ok)
        target = out if tag == "" else _failed_copy(out)
        base = os.path.splitext(target)[0]
        files = folder.result_set(lambda t: _solution_family(out, t), tag)
    # one set: the solution and its figures, all or nothing; its signals are held from the
    # summary line on (a signal after the line completes the set first)
    with files:
        _say(sol.summary() + (f"  stopped: {stopped}" if stopped else "")
             + (f" ({reseeds} re-seeds)" if reseeds else ""))
        if scenario.free_durations:
            r = sol.report
            _say(f"mission time {r.mission_time:.4g} s of T_max "
                 f"{scenario.mission_time_cap:.4g} s (hover {r.durations.sum():.4g} s, "
                 f"flights {r.flight_times.sum():.4g} s); hover energy {r.hover_energy:.6g} J")
        if "diagnosis" in sol.info and isinstance(sol.info["diagnosis"], dict):
            _say(sol.info["diagnosis"]["message"])
        if out:
            save_solution(sol, target, replace_with_failure=True, into=files)
            if args.plot:
                plots = _plotting()
                plots.plot_trajectories(scenario, {args.method: sol}, base + "_trajectory",
                                        into=files)
                plots.plot_slots(sol, base + "_slots", into=files)
    if out:
        _say_written(files)
    if not sol.ok:
        raise SolverFailure(f"{args.method}: status {sol.status} (solver: {sol.solver_status}; "
                            f"worst constraint {sol.report.worst_constraint()} = "
                            f"{sol.max_violation:.3g})")
    return EXIT_OK


def _cmd_compare(args: argparse.Namespace) -> int:
    scenario = _scenario(args)
    if args.methods == list(METHODS):  # every method (the default): those that take it
        left_out = [m for m in args.methods if not get_method(m).takes(scenario)]
        if left_out:
            _say(f"note: {', '.join(left_out)} left out (cannot solve this scenario)")
        args.methods = [m for m in args.methods if m not in left_out]
    _check_accept(args.methods, [scenario], "--methods")
    options = _options(args, args.methods)
    out = _out_dir(args, os.path.join("results", "compare"),
                   files=_comparison_files(args.methods))
    debug = getattr(args, "debug", False)

    def progress(method: str, result: Any) -> None:
        if isinstance(result, BaseException):
            if debug:
                traceback.print_exception(result)
        else:
            _say(result.summary())

    comparison = compare_methods(scenario, args.methods, options, on_result=progress)
    for row in comparison.rows:
        if row["gap_flag"]:
            how = ("converged (its stopping rule held)" if row["status"] == "success" else
                   "stopped at its iteration cap (status feasible)")
            _say(f"note: {row['method']} is {100 * row['gap_to_best']:.3g} % above the best "
                 f"method ({comparison.best}); it {how}")
    # A comparison with failures never replaces an existing one: its whole set (tables,
    # solutions, figures) is written next to it, with ".failed" in every name; a complete
    # one supersedes the ".failed" set of an earlier run; either way the set is what this
    # run wrote (the solutions of methods it did not solve go with the same commit).
    folder = ResultFolder(out, marker="comparison.json")
    tag = folder.tag(comparison.ok)
    figures = [os.path.join(out, f"{name}{tag}") for name in FIGURE_NAMES]
    family = lambda t: [os.path.join(out, name) for name in _comparison_family(t)]  # noqa: E731
    with folder.result_set(family, tag) as files:
        for m, sol in comparison.solutions.items():
            save_solution(sol, os.path.join(out, "solutions", f"{m}{tag}.json"),
                          replace_with_failure=bool(tag), into=files)
        write_csv(os.path.join(out, f"comparison{tag}.csv"), comparison.rows, into=files)
        write_json(os.path.join(out, f"comparison{tag}.json"), comparison.to_dict(),
                   into=files)
        if comparison.solutions:
            plots = _plotting()
            plots.plot_trajectories(scenario, comparison.solutions, figures[0], into=files)
            plots.plot_energy_breakdown(comparison.solutions, figures[1], into=files)
    _say(f"wrote {out}")
    for path in files.removed:
        _say(f"removed {path} (superseded)")
    if not comparison.ok:
        raise SolverFailure("; ".join(comparison.failures))
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    scenario = _scenario(args)
    t_values = _t_values(args, scenario)
    _check_accept(args.methods, [scenario.replace(t_move=t) for t in t_values], "--methods")
    options = _options(args, args.methods)
    out = _out_dir(args, os.path.join("results", "sweep"), files=[
        *(f"{stem}.{ext}" for stem in ("sweep", "sweep.failed") for ext in ("csv", "json")),
        *(f for stem in ("fig2_energy_vs_t", *map(convergence_stem, args.methods))
          for f in _figure_files(stem))])
    result = sweep_t(scenario, t_values, args.methods, options=options,
                     progress=not args.no_progress)
    bad = result.failed_rows
    # A sweep with failures never replaces an existing complete one: it goes next to it.
    folder = ResultFolder(out, marker="sweep.json")
    tag = folder.tag(not bad)
    # the table, the JSON and the figures: all or nothing, and nothing of an earlier sweep
    with folder.result_set(lambda t: _sweep_family(out, t), tag) as files:
        result.save(out, stem=f"sweep{tag}", into=files)
        if tag == "":
            _draw_sweep_figures(result, out, into=files)
    _say_written(files)
    for r in result.rows:
        _say(f"t = {r['t_move']:<6.3g} {r['method']:>16s}  {r['status']:>10s}  "
             f"E = {r['energy']:.6g} J")
    if bad:
        raise SolverFailure(f"{len(bad)} of {len(result.rows)} (method, t) points have no "
                            "feasible result: " + ", ".join(
                                f"{r['method']} at t = {r['t_move']:.3g} s" for r in bad[:6]))
    return EXIT_OK


def _draw_sweep_figures(result: SweepResult, out: str, into: ResultSet) -> None:
    """Fig. 2 and the Fig. 3 panels of a sweep, staged in the set ``into``."""
    plots = _plotting()
    plots.plot_energy_vs_t(result, os.path.join(out, "fig2_energy_vs_t"), into=into)
    for stem, histories, reference in result.convergence_panels():  # registry names only
        plots.plot_convergence(histories, reference, os.path.join(out, stem), into=into)


def _study_flags(args: argparse.Namespace, command: str) -> None:
    """The flags of montecarlo / duplex that contradict each other."""
    if args.scenario_file:
        raise InputError(f"--scenario-file cannot be used with {command} (draws are generated "
                         "from seeds)")
    scheduler = getattr(args, "scheduler", None)
    if args.serial and scheduler:
        raise InputError("--serial and --scheduler contradict each other (solve here, or on "
                         "the Dask cluster)")
    if args.serial and args.workers is not None:
        raise InputError("--serial and --workers contradict each other (--serial solves in "
                         "this process)")
    if scheduler and args.workers is not None:
        raise InputError("--workers cannot be combined with --scheduler (the cluster has its "
                         "own workers)")
    if scheduler:
        _check_scheduler(scheduler)


def _study_interrupt(out: str, exc: KeyboardInterrupt, complete: bool = False
                     ) -> KeyboardInterrupt:
    """A signal that reached a study command outside the study's own loop (e.g. while the
    worker processes exit, or its tables and figures were written), as the study's
    interrupt: the line says how many finished draws the folder keeps (its draw files, and
    those of its point folders, counted on disk), and that the study is complete when its
    result set was committed first."""
    if isinstance(exc, StudyInterrupted) and (exc.complete or not complete) \
            and exc.out_dir == out:
        return exc
    original = exc.original if isinstance(exc, StudyInterrupted) else exc
    return StudyInterrupted(_kept_draws(out), out, original, complete=complete)


def _kept_draws(out: str) -> list[tuple[str, int]]:
    """The finished draw files in ``out`` and its point folders, as (folder, seed), by name
    (one listing per folder)."""
    prefix = DRAW_FILE.split("{", 1)[0]
    kept = []
    if not os.path.isdir(out):
        return kept
    for base in [out, *(e.path for e in os.scandir(out) if e.is_dir(follow_symlinks=False))]:
        for name in os.listdir(base):
            seed = name[len(prefix):-len(".json")]
            if name.startswith(prefix) and name.endswith(".json") and seed.isdigit() \
                    and len(seed) == 6 and os.path.isfile(os.path.join(base, name)):
                kept.append((os.path.basename(base), int(seed)))
    return kept


def _study_write_failure(out: str, exc: ResultSetError) -> SolverFailure:
    """A study's file that could not be written (a full disk): the line names the file and
    what the folder keeps."""
    return SolverFailure(f"{exc}; {len(_kept_draws(out))} finished draw(s) kept in {out}; the "
                         "same command resumes once the file can be written")


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    _study_flags(args, "montecarlo")
    overrides = _generated(args)
    seed = args.seed or 0
    if seed + args.n_seeds - 1 > OPTION_BOUNDS["--seed"].high:
        raise InputError(f"--seed {seed} with --n-seeds {args.n_seeds}: the last seed is "
                         "above the bound of --seed")
    try:
        scenario = draw_scenario(seed, overrides)
    except ValueError as exc:
        raise InputError(f"invalid scenario: {exc}") from None
    _check_accept(args.methods, [scenario], "--methods")
    options = _options(args, args.methods)
    seeds = range(seed, seed + args.n_seeds)
    _plan({f"{args.n_seeds} draws x {len(args.methods)} methods of records":
           args.n_seeds * len(args.methods) * RECORD_BYTES, **_worker_memory(args, len(seeds))},
          "--n-seeds, --methods, --workers")
    result = out = None
    try:
        with _executor(args) as executor:  # a Dask scheduler answers before any file
            # every file of the study (a draw file whose place is taken by a folder included)
            # is checked before any solving
            out = _out_dir(args, os.path.join("results", "montecarlo"),
                           files=[STUDY_FILE, *MONTECARLO_TABLES])
            try:
                DrawStore(out, {}).check_files(seeds)
            except OutputPathError as exc:
                raise InputError(f"--out: {exc}") from None
            try:
                result = monte_carlo(seeds, out, methods=args.methods,
                                     overrides=overrides, options=options, executor=executor,
                                     progress=not args.no_progress)
            except StudyConfigError as exc:
                raise InputError(f"--out: {exc}") from None
    except KeyboardInterrupt as exc:  # after the last draw too: the count on disk
        if out is None:
            raise
        raise _study_interrupt(out, exc, complete=result is not None) from None
    except ResultSetError as exc:
        if out is None:
            raise
        raise _study_write_failure(out, exc) from None
    try:  # a signal while the table prints: the study's line (it is complete)
        _say(f"{len(result.computed)} draws solved, {len(result.reused)} read back from {out}")
        _say(f"{'method':>16s} {'feasible':>8s} {'mean J':>10s} {'std J':>10s} "
             f"{'median J':>10s} {'win rate':>8s}")
        for row in result.summary:
            _say(f"{row['method']:>16s} {row['n_feasible']:>8d} {row['mean']:>10.4g} "
                 f"{row['std']:>10.3g} {row['median']:>10.4g} {row['win_rate']:>8.2f}")
    except KeyboardInterrupt as exc:
        raise _study_interrupt(out, exc, complete=True) from None
    if all(row["n_feasible"] == 0 for row in result.summary):
        raise SolverFailure("no method returned a feasible point on any draw")
    crashed = sorted({d["seed"] for d in result.draws for r in d["records"].values()
                      if r.get("status") == "error"})
    if crashed:
        raise SolverFailure(f"a solver raised on draw(s) {crashed} (recomputed on the next "
                            "run; infeasible verdicts on other draws are results)")
    return EXIT_OK


def _results_input(path: str, exc: BaseException) -> InputError:
    text = str(exc)
    return InputError(f"--results: {text if text.startswith(path) else f'{path}: {text}'}")


def _read_sweep(path: str) -> tuple[str, SweepResult]:
    try:
        return "sweep", SweepResult.load(path)
    except (ValueError, TypeError, KeyError, OverflowError) as exc:
        raise _results_input(path, exc) from None


def _read_solution_file(path: str) -> tuple[str, Any]:
    """One solution of a results folder, read by the one solution reader (validated, and
    checked against what it claims: a registry method, its design, a benchmark's
    trajectory)."""
    try:
        sol = read_solution(path)
    except (ValueError, TypeError, KeyError, OverflowError) as exc:
        raise _results_input(path, exc) from None
    return sol.method, sol


def _read_results(results: str) -> tuple[SweepResult | None, dict[str, Any]]:
    """The sweep and the solutions of a results folder (:class:`casadi_uav.output.
    ResultFolder`), validated (they are untrusted data): every method a name of the registry
    with its own design (and a benchmark its own trajectory), at most one solution per
    method, all of one scenario."""
    folder = ResultFolder(results)
    try:
        sweep = folder.read({"sweep.json": _read_sweep}).get("sweep")
        solutions = folder.read({"solutions/*.json": _read_solution_file}, agree=scenario_key)
    except InputError:
        raise
    except (ValueError, OSError) as exc:
        raise InputError(f"--results: {exc}") from None
    return sweep, solutions


def _figures_family(out: str) -> list[str]:
    """Every file ``figures`` may write in ``out`` (stems from the registry's names only)."""
    stems = ["fig2_energy_vs_t", *map(convergence_stem, METHODS), *FIGURE_NAMES,
             *(f"slots_{name}" for name in METHODS)]
    return [os.path.join(out, f) for stem in stems for f in _figure_files(stem)]


def _cmd_figures(args: argparse.Namespace) -> int:
    results = args.results
    if not os.path.isdir(results):
        raise InputError(f"--results: '{results}' is not a folder")
    sweep, solutions = _read_results(results)
    if sweep is None and not solutions:
        raise InputError(f"--results: '{results}' has neither sweep.json nor solutions/*.json")
    stems = ["fig2_energy_vs_t", *(stem for stem, _, _ in sweep.convergence_panels())] \
        if sweep is not None else []
    if solutions:  # file names from the registry's names only (validated above)
        stems += [*FIGURE_NAMES, *(f"slots_{METHODS[m].name}" for m in solutions)]
    out = _out_dir(args, results, files=[f for stem in stems for f in _figure_files(stem)])
    # every figure inside --out, all or nothing, and only this run's: the figures an earlier
    # ``figures`` drew from other results (another method's slots, a sweep's Fig. 2) go with
    # the same commit
    with ResultFolder(out).result_set(lambda tag: _figures_family(out) if tag == "" else [],
                                      "") as files:
        if sweep is not None:
            _draw_sweep_figures(sweep, out, into=files)
        if solutions:
            scenario = next(iter(solutions.values())).scenario
            plots = _plotting()
            plots.plot_trajectories(scenario, solutions, os.path.join(out, FIGURE_NAMES[0]),
                                    into=files)
            plots.plot_energy_breakdown(solutions, os.path.join(out, FIGURE_NAMES[1]),
                                        into=files)
            for m, sol in solutions.items():
                plots.plot_slots(sol, os.path.join(out, f"slots_{METHODS[m].name}"),
                                 into=files)
    _say_written(files)
    return EXIT_OK


def _cmd_duplex(args: argparse.Namespace) -> int:
    _study_flags(args, "duplex")
    if args.preset is not None:
        raise InputError("--preset applies to solve, compare, sweep and montecarlo, not to "
                         "duplex (its draws vary beta, kappa and the harvester of the "
                         "paper's scenario)")
    seed = args.seed or 0
    overrides = _overrides(args)
    if args.quick:
        if args.n_seeds is not None:
            raise InputError(f"--n-seeds {args.n_seeds} cannot be combined with --quick (it "
                             f"runs {len(DUPLEX_QUICK['seeds'])} draws)")
        seeds = [seed + s for s in DUPLEX_QUICK["seeds"]]
        betas = args.betas or list(DUPLEX_QUICK["betas"])
        kappas = args.kappas or list(DUPLEX_QUICK["kappas"])
        overrides = {**DUPLEX_QUICK["overrides"], **overrides}
    else:
        n_seeds = 20 if args.n_seeds is None else args.n_seeds
        seeds = list(range(seed, seed + n_seeds))
        betas = args.betas or list(DEFAULT_BETAS)
        kappas = args.kappas or list(DEFAULT_KAPPAS)
    if seeds[-1] > OPTION_BOUNDS["--seed"].high:
        raise InputError(f"--seed {seed}: the last seed of the study is above the bound of "
                         "--seed")
    designs = args.designs
    if BASELINE not in designs or len(designs) < 2:
        raise InputError(f"--designs: {','.join(designs)} must name at least two designs, the "
                         f"baseline {BASELINE} among them")
    points = point_names(designs, betas, kappas, args.harvesters)
    _plan({f"{len(points)} points x {len(seeds)} draws of records":
           len(points) * len(seeds) * RECORD_BYTES,
           **_worker_memory(args, len(points) * len(seeds))},
          "--n-seeds, --betas, --kappas, --harvesters, --designs, --workers")
    try:
        scenarios = [Scenario.generate(seed, **overrides, beta=beta, kappa=kappa,
                                       harvester=HARVESTERS[h])
                     for h in args.harvesters for kappa in kappas for beta in betas]
    except ValueError as exc:
        raise InputError(f"invalid scenario: {exc}") from None
    _check_accept(designs, scenarios[:: len(kappas) * len(betas)], "--designs")
    for option, name in (("--max-outer", "max_outer"), ("--max-inner", "max_inner"),
                         ("--starts", "starts")):
        if getattr(args, name) is not None:
            raise InputError(f"{option} cannot be used with duplex (its starts are set per "
                             "harvester: casadi_uav.duplex.STUDY_STARTS)")
    out = files = None
    try:
        with _executor(args) as executor:
            # every file of the study, the point folders' included, before any solving
            out = _out_dir(args, os.path.join("results", "duplex"), files=[
                *DUPLEX_TABLES, *(f for name in DUPLEX_FIGURES for f in _figure_files(name)),
                *(os.path.join(name, f) for name in points
                  for f in (STUDY_FILE, *MONTECARLO_TABLES))])
            try:
                for name in points:
                    DrawStore(os.path.join(out, name), {}).check_files(seeds)
            except OutputPathError as exc:
                raise InputError(f"--out: {exc}") from None
            try:
                study = duplex_study(seeds, out, designs=designs, betas=betas, kappas=kappas,
                                     harvesters=args.harvesters, overrides=overrides,
                                     executor=executor, progress=not args.no_progress,
                                     write=False)
            except StudyConfigError as exc:
                raise InputError(f"--out: {exc}") from None
        example = study.example
        pair = [d for d in designs if d != BASELINE][:1] + [BASELINE]
        files = ResultSet(out)
        with files:  # the tables and the figures: all or nothing, and only this run's
            files.keep_only(os.path.join(out, f) for f in _figure_files(DUPLEX_FIGURES[1]))
            study.save(out, into=files)
            plots = _plotting()
            plots.plot_duplex_ratio(study, os.path.join(out, DUPLEX_FIGURES[0]), into=files)
            if all(d in example["solutions"] for d in pair):
                title = (f"Per slot, seed {example['seed']}, {example['harvester']} harvester, "
                         f"beta = {example['beta']:g}, kappa = {example['kappa']:g}: "
                         f"{pair[0]} (left) and {pair[1]} (right)")
                plots.plot_duplex_slots(*(example["solutions"][d] for d in pair),
                                        os.path.join(out, DUPLEX_FIGURES[1]), title=title,
                                        into=files)
    except KeyboardInterrupt as exc:  # the draws are kept all the same; the line says so
        if out is None:
            raise
        complete = files is not None and bool(files.written)  # the set was committed first
        raise _study_interrupt(out, exc, complete=complete) from None
    except ResultSetError as exc:
        if out is None:
            raise
        raise _study_write_failure(out, exc) from None
    _say_written(files)
    _say(f"{'harvester':>9s} {'kappa':>7s} {'beta':>8s} {'design':>12s} {'n':>4s} "
         f"{'base':>4s} {'both':>4s} {'median':>7s} {'q1':>7s} {'q3':>7s} {'pays':>5s}")
    for r in study.summary:
        _say(f"{r['harvester']:>9s} {r['kappa']:>7.3g} {r['beta']:>8.2g} {r['design']:>12s} "
             f"{r['n_design']:>4d} {r['n_baseline']:>4d} {r['n_both']:>4d} "
             f"{r['ratio_median']:>7.4f} {r['ratio_q1']:>7.4f} {r['ratio_q3']:>7.4f} "
             f"{r['pays']:>5d}")
    for t in study.thresholds:
        where = ("at every beta" if t["pays_everywhere"] else
                 f"for beta <= {t['beta_pays']:.3g}" if t["beta_pays"] is not None else
                 "at no beta of the grid")
        cross = "" if t["beta_cross"] is None else f" (median crosses 1 at beta = " \
            f"{t['beta_cross']:.3g})"
        _say(f"{t['harvester']} harvester, kappa = {t['kappa']:g}: {t['design']} pays "
             f"against {t['baseline']} {where}{cross}")
    if not any(r["n_both"] for r in study.summary):
        raise SolverFailure("no draw is served by a design and the baseline")
    return EXIT_OK


COMMANDS = {"solve": _cmd_solve, "compare": _cmd_compare, "sweep": _cmd_sweep,
            "montecarlo": _cmd_montecarlo, "duplex": _cmd_duplex, "figures": _cmd_figures,
            **FLIGHT_COMMANDS}  # fly, fly-study: casadi_uav/cli_flight.py


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status (0 ok, 1 solver failure or a result set that
    could not be written, 2 bad input, 130 interrupted; 143 SIGTERM and 129 SIGHUP once the
    process entry point :func:`casadi_uav.launch.main` made them interrupts).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name. Default ``sys.argv[1:]``: then ``main`` is the
        process, and after a Ctrl-C it ignores further ones while it stops.
    """
    started = time.monotonic()
    entry_point = argv is None  # the process itself (console script, python -m casadi_uav)
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    parser = build_parser()
    log = None
    try:
        # every write of the command is recorded (the line after a signal is computed from
        # what was committed) and confined to its --out once the command has checked it
        with journal() as log:
            args: Any = parser.parse_args(argv)
            args.started = started
            return COMMANDS[args.command](args)
    except InputError as exc:
        if debug:
            traceback.print_exc()
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SolverFailure as exc:
        if debug:
            traceback.print_exc()
        print(f"failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except ResultSetError as exc:  # a full disk, ...: nothing of the set was written
        if debug:
            traceback.print_exc()
        print(f"failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        # SIGINT, or SIGTERM / SIGHUP once the entry point made them interrupts
        # (casadi_uav.interrupts): one line saying what was kept (a result set completed
        # first, a Monte-Carlo study's finished draws, or nothing written), exit status 128 +
        # the signal number. When this is the process, it only stops from here on: a further
        # Ctrl-C is ignored.
        if entry_point and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return report_interrupt(exc, fallback=log.describe() if log is not None else "")
    except Exception as exc:  # a solver crash: exit 1, one line unless --debug
        if debug:
            traceback.print_exc()
        print(f"failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
