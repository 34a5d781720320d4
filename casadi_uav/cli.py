"""Command line ``casadi-uav`` (also ``python -m casadi_uav``).

Subcommands::

    casadi-uav solve      --method NAME                        (one method of METHODS)
    casadi-uav compare    [--methods joint,sca-paper,...]      (table + Fig. 1 + breakdown)
    casadi-uav sweep      [--t-values 0.5,1,2 | --t-min --t-max --t-points]  (Figs. 2, 3)
    casadi-uav montecarlo [--n-seeds 20 --workers 2 | --scheduler tcp://...]
    casadi-uav duplex     [--n-seeds 20 --betas ... --kappas ... --harvesters ...]  (E_FD/E_HD)
    casadi-uav figures    --results DIR                        (redraw from saved results)

Method names, their choices in every option and their labels come from
:data:`casadi_uav.METHODS`; ``--schemes`` is a deprecated alias of ``--methods``.

The scenario comes from ``--scenario-file`` (JSON of :mod:`casadi_uav.io`) or is generated
from ``--seed`` with the overrides ``--t-move --N --K --M``.

Exit status: 0 success; 1 a solver failed or the result is infeasible; 2 bad input (bad
JSON, invalid scenario, unknown option or method, conflicting options, an output path that
cannot be written, a Monte-Carlo folder of another configuration) with one line on stderr
naming the field or option (no traceback unless ``--debug``); 130 interrupted (Ctrl-C), 143
terminated (SIGTERM), 129 hung up (SIGHUP), with one line saying what was kept.

Reliability (README, "Reliability"): every input and the output path are checked before any
solving; result files are written only when a command has its results, as one result set
(:class:`casadi_uav.io.ResultSet`: tables, solutions and figures all or nothing; SIGINT, SIGTERM
and SIGHUP during the writing wait until the set is complete), so an interrupt or a failure
never replaces an existing result; a Monte-Carlo study keeps every finished draw.

Infeasible demands: ``solve`` answers with the certified verdict and the verified reachable
fraction within :data:`DEFAULT_ANSWER_SECONDS` of its start (paper size); the deeper searches
for the P_max and T that work run only under ``--diagnose-budget SECONDS``, with a progress
bar.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
import traceback
import urllib.parse
from collections.abc import Sequence
from typing import Any

import numpy as np

from .cli_flight import FLIGHT_COMMANDS, add_flight_commands  # fly, fly-study (issue 19)
from .diagnosis import explain_failure
from .duplex import DEFAULT_BETAS, DEFAULT_KAPPAS, HARVESTERS, duplex_study
from .duplex import QUICK as DUPLEX_QUICK
from .interrupts import report as report_interrupt
from .io import (
    OutputPathError,
    ResultSet,
    ScenarioFileError,
    check_output_file,
    check_output_folder,
    load_scenario,
    load_solution,
    safe_file_name,
    save_solution,
    write_csv,
    write_json,
)
from .methods import METHODS, get_method
from .scenario import Scenario
from .sweep import (
    DEFAULT_METHODS,
    StudyConfigError,
    SweepResult,
    draw_path,
    monte_carlo,
    solution_record,
    sweep_t,
)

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
#: ``compare`` flags a method whose energy is more than this fraction above the best one.
GAP_FLAG = 0.01
#: Schemes of a Dask scheduler address.
SCHEDULER_SCHEMES = ("tcp", "tls", "ucx", "inproc", "ws", "wss")


class InputError(Exception):
    """Bad user input; the message names the option or field (exit status 2)."""


class SolverFailure(Exception):
    """A solver failed or returned an infeasible point (exit status 1)."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        raise InputError(f"{self.prog}: {message}")


# --------------------------------------------------------------------------- option types
def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"'{text}' must be a finite number > 0")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"'{text}' must be an integer >= 1")
    return value


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be an integer >= 0")
    return value


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"'{text}' must be a finite number >= 0")
    return value


def _float_list(text: str) -> list[float]:
    values = [_positive_float(part.strip()) for part in text.split(",") if part.strip()]
    if not values:
        raise argparse.ArgumentTypeError("needs at least one value, e.g. 0.5,1,2")
    return values


def _nonneg_float_list(text: str) -> list[float]:
    values = [_nonnegative_float(part.strip()) for part in text.split(",") if part.strip()]
    if not values:
        raise argparse.ArgumentTypeError("needs at least one value, e.g. 0,0.005")
    return values


def _harvester_list(text: str) -> list[str]:
    names = [part.strip() for part in text.split(",") if part.strip()]
    for name in names:
        if name not in HARVESTERS:
            raise argparse.ArgumentTypeError(
                f"unknown harvester '{name}' (choose from {', '.join(HARVESTERS)})")
    if not names:
        raise argparse.ArgumentTypeError("needs at least one harvester")
    return names


def _method_list(text: str) -> list[str]:
    names = [part.strip() for part in text.split(",") if part.strip()]
    for name in names:
        if name not in METHODS:
            raise argparse.ArgumentTypeError(
                f"unknown method '{name}' (choose from {', '.join(METHODS)})")
    if not names:
        raise argparse.ArgumentTypeError("needs at least one method")
    return names


class _DeprecatedAlias(argparse.Action):
    """``--schemes``: the old name of ``--methods`` (kept for one release, with a warning)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"warning: {option_string} is deprecated; use --methods", file=sys.stderr)
        setattr(namespace, self.dest, values)


def _add_methods_option(p: argparse.ArgumentParser, default: Sequence[str]) -> None:
    p.add_argument("--methods", type=_method_list, default=list(default),
                   help=f"comma-separated methods of {', '.join(METHODS)} "
                   f"(default {','.join(default)})")
    p.add_argument("--schemes", type=_method_list, dest="methods", action=_DeprecatedAlias,
                   help="deprecated alias of --methods")


# --------------------------------------------------------------------------- parser
def _common_options() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("scenario")
    g.add_argument("--scenario-file", metavar="JSON",
                   help="scenario JSON file (default: generate one from --seed)")
    g.add_argument("--seed", type=_nonnegative_int, default=None,
                   help="seed of the generated scenario (default 0)")
    g.add_argument("--t-move", type=_positive_float, metavar="S",
                   help="moving time t between hover points, s (default 1)")
    g.add_argument("--N", type=_positive_int, help="number of hover slots (default 8)")
    g.add_argument("--K", type=_positive_int, help="number of devices (default 4)")
    g.add_argument("--M", type=_positive_int, help="number of UAV antennas (default 4)")
    s = common.add_argument_group("solvers")
    s.add_argument("--starts", type=_positive_int, default=1,
                   help="methods with multi-start (joint NLP, SCA): number of starts "
                   "(default 1)")
    s.add_argument("--max-outer", type=_positive_int, default=20,
                   help="SCA: maximum outer iterations (default 20)")
    s.add_argument("--max-inner", type=_positive_int, default=30,
                   help="SCA: maximum inner iterations (default 30)")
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
    p.add_argument("--t-points", type=_positive_int, default=11, help="number of t (11)")
    _add_methods_option(p, DEFAULT_METHODS)

    p = sub.add_parser("montecarlo", parents=[common], help="methods over many random draws",
                       description="Monte-Carlo study over seeds --seed .. --seed+n-1: mean, "
                       "spread and win rate per method. One JSON file per draw in --out "
                       "(default results/montecarlo); rerunning resumes.")
    p.add_argument("--n-seeds", type=_positive_int, default=20, help="number of draws (20)")
    _add_methods_option(p, DEFAULT_METHODS)
    p.add_argument("--workers", type=_positive_int, help="worker processes (default: cores)")
    p.add_argument("--serial", action="store_true", help="solve in this process")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://127.0.0.1:8786")

    p = sub.add_parser("duplex", parents=[common], help="where full duplex pays (E_FD / E_HD)",
                       description="Full duplex (joint) vs half duplex (joint-hd): the energy "
                       "ratio E_FD / E_HD over Monte-Carlo draws (seeds --seed .. "
                       "--seed+n-1) as beta and kappa vary, for both harvesters. Resumable "
                       "(one Monte-Carlo folder per point); writes duplex.json/csv, "
                       "duplex_ratio.png/pdf and duplex_slots.png/pdf to --out (default "
                       "results/duplex).")
    p.add_argument("--n-seeds", type=_positive_int, default=20, help="number of draws (20)")
    p.add_argument("--betas", type=_float_list, metavar="LIST",
                   help="comma-separated beta values (default 9 values from 1e-5 to 1e-1)")
    p.add_argument("--kappas", type=_nonneg_float_list, metavar="LIST",
                   help="comma-separated kappa values (default 0,1e-4,1e-3,0.005)")
    p.add_argument("--harvesters", type=_harvester_list, default=list(HARVESTERS),
                   help=f"comma-separated harvesters (default {','.join(HARVESTERS)})")
    p.add_argument("--quick", action="store_true",
                   help="2 draws, 3 beta values, the paper's kappa, N = 4 (smoke run)")
    p.add_argument("--workers", type=_positive_int, help="worker processes (default: cores)")
    p.add_argument("--serial", action="store_true", help="solve in this process")

    p = sub.add_parser("figures", parents=[common], help="redraw figures from saved results",
                       description="Redraw figures from a results folder: sweep.json -> fig2, "
                       "fig3; solutions/*.json -> fig1, breakdown, per-slot charts.")
    p.add_argument("--results", required=True, metavar="DIR", help="results folder")
    add_flight_commands(sub)  # fly, fly-study: casadi_uav/cli_flight.py (issue 19)
    return parser


# --------------------------------------------------------------------------- helpers
def _warn(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides = {name: getattr(args, name) for name in ("N", "K", "M")
                 if getattr(args, name) is not None}
    if args.t_move is not None:
        overrides["t_move"] = args.t_move
    return overrides


def _scenario(args: argparse.Namespace) -> Scenario:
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
        return scenario
    try:
        return Scenario.generate(args.seed or 0, **_overrides(args))
    except ValueError as exc:
        raise InputError(f"invalid scenario: {exc}") from None


def _options(args: argparse.Namespace, methods: Sequence[str]) -> dict[str, Any]:
    """The options object of each method from the solver flags (--starts, --max-*).

    ``--starts`` > 1 with no selected method that has multi-start is an input error; with
    some, the others are named in a warning. ``--max-outer`` / ``--max-inner`` changed
    without an SCA method: a warning.
    """
    flags = {"starts": args.starts, "max_outer": args.max_outer, "max_inner": args.max_inner}
    if args.starts > 1:
        without = [m for m in methods if not get_method(m).multi_start]
        if len(without) == len(methods):
            raise InputError(f"--starts {args.starts}: {', '.join(methods)} ha"
                             f"{'s' if len(methods) == 1 else 've'} no multi-start (methods "
                             "with starts: "
                             f"{', '.join(m.name for m in METHODS.values() if m.multi_start)})")
        if without:
            _warn(f"--starts applies to {', '.join(m for m in methods if m not in without)} "
                  f"only; {', '.join(without)} solve once")
    sca_flags = [f"--{k.replace('_', '-')}" for k in ("max_outer", "max_inner")
                 if flags[k] != _DEFAULT_SCA_CAPS[k]]
    if sca_flags and not any("max_outer" in get_method(m).option_fields() for m in methods):
        _warn(f"{' and '.join(sca_flags)} only apply to the SCA methods, none of which is "
              "selected")
    options = {}
    for name in methods:
        method = get_method(name)
        fields = {k: v for k, v in flags.items() if k in method.option_fields()}
        if "starts" in fields and not method.multi_start:
            del fields["starts"]
        try:
            options[name] = method.options(**fields)
        except ValueError as exc:
            raise InputError(str(exc)) from None
    return options


#: Defaults of --max-outer / --max-inner (to tell whether they were changed).
_DEFAULT_SCA_CAPS = {"max_outer": 20, "max_inner": 30}


def _out_dir(args: argparse.Namespace, default: str) -> str:
    """The output folder, checked (created, written in) before any solving."""
    out = default if args.out is None else args.out  # --out "" is an error, not the default
    try:
        return check_output_folder(out)
    except OutputPathError as exc:
        raise InputError(f"--out: {exc}") from None


def _solution_path(args: argparse.Namespace) -> str | None:
    """The solution file of ``solve`` (``--out`` a file, or a folder -> <method>.json),
    checked before solving; None without --out."""
    if args.out is None:
        return None
    out = args.out
    try:
        if os.path.isdir(out) or out.endswith(os.sep) or (os.altsep and out.endswith(
                os.altsep)):
            return os.path.join(check_output_folder(out), f"{args.method}.json")
        return check_output_file(out)
    except OutputPathError as exc:
        raise InputError(f"--out: {exc}") from None


def _t_values(args: argparse.Namespace, scenario: Scenario) -> list[float]:
    """The moving times of ``sweep``, each checked against the range of t_move."""
    if args.t_values:
        t_values, option = args.t_values, "--t-values"
    else:
        if args.t_max < args.t_min:
            raise InputError("--t-max must be >= --t-min")
        t_values = [float(t) for t in np.linspace(args.t_min, args.t_max, args.t_points)]
        option = "--t-min/--t-max"
    for t in t_values:
        try:
            scenario.replace(t_move=t)
        except ValueError as exc:
            raise InputError(f"{option}: {exc}") from None
    return t_values


def _check_scheduler(address: str) -> None:
    """A Dask scheduler address such as tcp://127.0.0.1:8786, and Dask installed."""
    parsed = urllib.parse.urlsplit(address)
    try:
        port = parsed.port
    except ValueError:
        port = None
    if parsed.scheme not in SCHEDULER_SCHEMES or (parsed.scheme != "inproc" and (
            not parsed.hostname or port is None or not 0 < port < 65536)):
        raise InputError(f"--scheduler: '{address}' is not a scheduler address like "
                         f"tcp://127.0.0.1:8786 (schemes: {', '.join(SCHEDULER_SCHEMES)})")
    if importlib.util.find_spec("distributed") is None:
        raise InputError("--scheduler needs the optional dependency distributed "
                         "(pip install 'casadi_uav[dask]')")


def _say(text: str) -> None:
    print(text, flush=True)


# --------------------------------------------------------------------------- commands
def _cmd_solve(args: argparse.Namespace) -> int:
    if args.plot and not args.out:
        raise InputError("--plot needs --out (the figures are written next to the solution)")
    if args.no_diagnose and args.diagnose_budget is not None:
        raise InputError("--no-diagnose and --diagnose-budget contradict each other")
    scenario = _scenario(args)
    method = get_method(args.method)
    options = _options(args, [args.method])[args.method]
    out = _solution_path(args)
    sol = method.run(scenario, options)
    if not sol.ok and not args.no_diagnose:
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
    _say(sol.summary())
    if "diagnosis" in sol.info and isinstance(sol.info["diagnosis"], dict):
        _say(sol.info["diagnosis"]["message"])
    if out:
        with ResultSet(os.path.dirname(out) or ".") as files:  # the solution and its figures
            out = save_solution(sol, out, into=files)
            if args.plot:
                base = os.path.splitext(out)[0]
                plots = _plotting()
                plots.plot_trajectories(scenario, {args.method: sol}, base + "_trajectory",
                                        into=files)
                plots.plot_slots(sol, base + "_slots", into=files)
        for p in files.written:
            _say(f"wrote {p}")
    if not sol.ok:
        raise SolverFailure(f"{args.method}: status {sol.status} (solver: {sol.solver_status}; "
                            f"worst constraint {sol.report.worst_constraint()} = "
                            f"{sol.max_violation:.3g})")
    return EXIT_OK


def _gaps(rows: list[dict]) -> tuple[str | None, dict[str, float]]:
    """The best feasible method and each feasible method's relative gap to it."""
    feasible = {r["method"]: r["energy"] for r in rows if r.get("feasible")}
    if not feasible:
        return None, {}
    best = min(feasible, key=feasible.get)
    ref = feasible[best]
    return best, {m: ((e - ref) / abs(ref) if ref else 0.0) for m, e in feasible.items()}


def _cmd_compare(args: argparse.Namespace) -> int:
    scenario = _scenario(args)
    options = _options(args, args.methods)
    out = _out_dir(args, os.path.join("results", "compare"))
    solutions, rows, failed = {}, [], []
    for method in args.methods:
        try:
            sol = get_method(method).run(scenario, options[method])
        except Exception as exc:
            if getattr(args, "debug", False):
                traceback.print_exc()
            failed.append(f"{method} raised {type(exc).__name__}: {exc}")
            continue
        _say(sol.summary())
        solutions[method] = sol
        rows.append(solution_record(sol, method=method))
        if not sol.ok:
            failed.append(f"{method}: {sol.status}")
    best, gaps = _gaps(rows)
    for row in rows:
        gap = gaps.get(row["method"])
        row["gap_to_best"] = gap
        row["gap_flag"] = bool(gap is not None and gap > GAP_FLAG)
    for row in rows:
        if row["gap_flag"]:
            how = ("converged (its stopping rule held)" if row["status"] == "success" else
                   "stopped at its iteration cap (status feasible)")
            _say(f"note: {row['method']} is {100 * row['gap_to_best']:.3g} % above the best "
                 f"method ({best}); it {how}")
    # A comparison with failures never replaces an existing one: all its files (tables,
    # solutions, figures) are written next to it, with ".failed" in their names.
    tag = ".failed" if failed and os.path.exists(os.path.join(out, "comparison.json")) else ""
    with ResultSet(out) as files:  # one set, written after every method ran
        for method, sol in solutions.items():
            save_solution(sol, os.path.join(out, "solutions", f"{method}{tag}.json"),
                          replace_with_failure=bool(tag), into=files)
        write_csv(os.path.join(out, f"comparison{tag}.csv"), rows, into=files)
        write_json(os.path.join(out, f"comparison{tag}.json"), {
            "scenario_seed": scenario.extras.get("seed"), "best": best, "gap_flag": GAP_FLAG,
            "rows": rows}, into=files)
        if solutions:
            plots = _plotting()
            plots.plot_trajectories(scenario, solutions,
                                    os.path.join(out, f"fig1_trajectories{tag}"), into=files)
            plots.plot_energy_breakdown(solutions, os.path.join(out, f"energy_breakdown{tag}"),
                                        into=files)
    _say(f"wrote {out}")
    if failed:
        raise SolverFailure("; ".join(failed))
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    scenario = _scenario(args)
    t_values = _t_values(args, scenario)
    options = _options(args, args.methods)
    out = _out_dir(args, os.path.join("results", "sweep"))
    result = sweep_t(scenario, t_values, args.methods, options=options,
                     progress=not args.no_progress)
    bad = [r for r in result.rows if not r["feasible"]]
    # A sweep with failures never replaces an existing complete one: it goes next to it.
    stem = "sweep.failed" if bad and os.path.exists(os.path.join(out, "sweep.json")) \
        else "sweep"
    with ResultSet(out) as files:  # the table, the JSON and the figures: all or nothing
        result.save(out, stem=stem, into=files)
        if stem == "sweep":
            _draw_sweep_figures(result, out, into=files)
    for p in files.written:
        _say(f"wrote {p}")
    for r in result.rows:
        _say(f"t = {r['t_move']:<6.3g} {r['method']:>16s}  {r['status']:>10s}  "
             f"E = {r['energy']:.6g} J")
    if bad:
        raise SolverFailure(f"{len(bad)} of {len(result.rows)} (method, t) points have no "
                            "feasible result: " + ", ".join(
                                f"{r['method']} at t = {r['t_move']:.3g} s" for r in bad[:6]))
    return EXIT_OK


def _draw_sweep_figures(result: SweepResult, out: str, into: ResultSet) -> list[str]:
    written = _plotting().plot_energy_vs_t(result, os.path.join(out, "fig2_energy_vs_t"),
                                           into=into)
    joint = {r["t_move"]: r["energy"] for r in result.rows
             if r["method"] == "joint" and r["feasible"]}
    for method, hist in result.histories.items():
        stem = ("fig3_convergence" if method == "sca-paper" else
                f"fig3_convergence_{safe_file_name(method)}")  # a name from a file: no path
        written += _plotting().plot_convergence(hist, joint, os.path.join(out, stem),
                                                into=into)
    return written


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    if args.scenario_file:
        raise InputError("--scenario-file cannot be used with montecarlo (draws are generated "
                         "from seeds)")
    if args.serial and args.scheduler:
        raise InputError("--serial and --scheduler contradict each other (solve here, or on "
                         "the Dask cluster)")
    if args.serial and args.workers is not None:
        raise InputError("--serial and --workers contradict each other (--serial solves in "
                         "this process)")
    if args.scheduler and args.workers is not None:
        raise InputError("--workers cannot be combined with --scheduler (the cluster has its "
                         "own workers)")
    if args.scheduler:
        _check_scheduler(args.scheduler)
    overrides = _overrides(args)
    seed = args.seed or 0
    try:
        Scenario.generate(seed, **overrides)
    except ValueError as exc:
        raise InputError(f"invalid scenario: {exc}") from None
    options = _options(args, args.methods)
    out = _out_dir(args, os.path.join("results", "montecarlo"))
    try:  # a draw file whose place is taken by a folder: found before solving
        check_output_folder(out, files=[os.path.basename(draw_path(out, s))
                                        for s in range(seed, seed + args.n_seeds)])
    except OutputPathError as exc:
        raise InputError(f"--out: {exc}") from None
    try:
        result = monte_carlo(range(seed, seed + args.n_seeds), out, methods=args.methods,
                             overrides=overrides, options=options, workers=args.workers,
                             parallel=not args.serial, scheduler=args.scheduler,
                             progress=not args.no_progress)
    except StudyConfigError as exc:
        raise InputError(f"--out: {exc}") from None
    _say(f"{len(result.computed)} draws solved, {len(result.reused)} read back from {out}")
    _say(f"{'method':>16s} {'feasible':>8s} {'mean J':>10s} {'std J':>10s} {'median J':>10s} "
         f"{'win rate':>8s}")
    for row in result.summary:
        _say(f"{row['method']:>16s} {row['n_feasible']:>8d} {row['mean']:>10.4g} "
             f"{row['std']:>10.3g} {row['median']:>10.4g} {row['win_rate']:>8.2f}")
    if all(row["n_feasible"] == 0 for row in result.summary):
        raise SolverFailure("no method returned a feasible point on any draw")
    crashed = sorted({d["seed"] for d in result.draws for r in d["records"].values()
                      if r.get("status") == "error"})
    if crashed:
        raise SolverFailure(f"a solver raised on draw(s) {crashed} (recomputed on the next "
                            "run; infeasible verdicts on other draws are results)")
    return EXIT_OK


def _cmd_figures(args: argparse.Namespace) -> int:
    results = args.results
    if not os.path.isdir(results):
        raise InputError(f"--results: '{results}' is not a folder")
    sweep_file = os.path.join(results, "sweep.json")
    sol_dir = os.path.join(results, "solutions")
    sweep, solutions = None, {}
    if os.path.exists(sweep_file):
        try:
            sweep = SweepResult.load(sweep_file)
        except (ScenarioFileError, ValueError, KeyError) as exc:
            raise InputError(f"--results: {sweep_file}: {exc}") from None
    if os.path.isdir(sol_dir):
        for name in sorted(os.listdir(sol_dir)):
            if name.endswith(".json") and not name.endswith(".failed.json"):
                try:
                    sol = load_solution(os.path.join(sol_dir, name))
                except ScenarioFileError as exc:
                    raise InputError(f"--results: {exc}") from None
                solutions[sol.method] = sol
    if sweep is None and not solutions:
        raise InputError(f"--results: '{results}' has neither sweep.json nor solutions/*.json")
    out = _out_dir(args, results)
    with ResultSet(out) as files:  # every figure inside --out, all or nothing
        if sweep is not None:
            _draw_sweep_figures(sweep, out, into=files)
        if solutions:
            scenario = next(iter(solutions.values())).scenario
            plots = _plotting()
            plots.plot_trajectories(scenario, solutions, os.path.join(out, "fig1_trajectories"),
                                    into=files)
            plots.plot_energy_breakdown(solutions, os.path.join(out, "energy_breakdown"),
                                        into=files)
            for method, sol in solutions.items():  # method: a name read from a file
                plots.plot_slots(sol, os.path.join(out, f"slots_{safe_file_name(method)}"),
                                 into=files)
    for p in files.written:
        _say(f"wrote {p}")
    return EXIT_OK


def _cmd_duplex(args: argparse.Namespace) -> int:
    if args.scenario_file:
        raise InputError("--scenario-file cannot be used with duplex (draws are generated "
                         "from seeds)")
    if args.serial and args.workers is not None:
        raise InputError("--serial and --workers contradict each other (--serial solves in "
                         "this process)")
    seed = args.seed or 0
    overrides = _overrides(args)
    if args.quick:
        seeds = [seed + s for s in DUPLEX_QUICK["seeds"]]
        betas = args.betas or list(DUPLEX_QUICK["betas"])
        kappas = args.kappas or list(DUPLEX_QUICK["kappas"])
        overrides = {**DUPLEX_QUICK["overrides"], **overrides}
    else:
        seeds = list(range(seed, seed + args.n_seeds))
        betas = args.betas or list(DEFAULT_BETAS)
        kappas = args.kappas or list(DEFAULT_KAPPAS)
    try:
        for kappa in kappas:
            for beta in betas:
                Scenario.generate(seed, **overrides, beta=beta, kappa=kappa)
    except ValueError as exc:
        raise InputError(f"invalid scenario: {exc}") from None
    out = _out_dir(args, os.path.join("results", "duplex"))
    try:
        study = duplex_study(seeds, out, betas=betas, kappas=kappas,
                             harvesters=args.harvesters, overrides=overrides,
                             workers=args.workers, parallel=not args.serial,
                             progress=not args.no_progress, write=False)
    except StudyConfigError as exc:
        raise InputError(f"--out: {exc}") from None
    # the per-slot charts: one draw (the first seed) at the paper's beta and kappa
    example = Scenario.generate(seeds[0], **overrides)
    full, half = METHODS["joint"].run(example), METHODS["joint-hd"].run(example)
    with ResultSet(out) as files:  # the tables and the figures: all or nothing
        study.save(out, into=files)
        _plotting().plot_duplex_ratio(study, os.path.join(out, "duplex_ratio"), into=files)
        _plotting().plot_duplex_slots(full, half, os.path.join(out, "duplex_slots"),
                                      into=files)
    for p in files.written:
        _say(f"wrote {p}")
    _say(f"{'harvester':>9s} {'kappa':>7s} {'beta':>8s} {'FD':>4s} {'HD':>4s} {'both':>4s} "
         f"{'median':>7s} {'q1':>7s} {'q3':>7s} {'FD pays':>7s}")
    for r in study.summary:
        _say(f"{r['harvester']:>9s} {r['kappa']:>7.3g} {r['beta']:>8.2g} {r['n_fd']:>4d} "
             f"{r['n_hd']:>4d} {r['n_both']:>4d} {r['ratio_median']:>7.4f} "
             f"{r['ratio_q1']:>7.4f} {r['ratio_q3']:>7.4f} {r['fd_pays']:>7d}")
    for t in study.thresholds:
        where = ("at every beta" if t["pays_everywhere"] else
                 f"for beta <= {t['beta_pays']:.3g}" if t["beta_pays"] is not None else
                 "at no beta of the grid")
        cross = "" if t["beta_cross"] is None else f" (median crosses 1 at beta = " \
            f"{t['beta_cross']:.3g})"
        _say(f"{t['harvester']} harvester, kappa = {t['kappa']:g}: full duplex pays "
             f"{where}{cross}")
    if not any(r["n_both"] for r in study.summary):
        raise SolverFailure("no draw is served by both designs")
    return EXIT_OK


COMMANDS = {"solve": _cmd_solve, "compare": _cmd_compare, "sweep": _cmd_sweep,
            "montecarlo": _cmd_montecarlo, "duplex": _cmd_duplex, "figures": _cmd_figures,
            **FLIGHT_COMMANDS}  # fly, fly-study: casadi_uav/cli_flight.py (issue 19)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status (0 ok, 1 solver failure, 2 bad input,
    130 interrupted, 143 SIGTERM, 129 SIGHUP; the last two once the process entry point
    :func:`casadi_uav.launch.main` made them interrupts).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).
    """
    started = time.monotonic()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    parser = build_parser()
    try:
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
    except KeyboardInterrupt as exc:
        # SIGINT, SIGTERM or SIGHUP (casadi_uav.interrupts): one line saying what was kept
        # (a result set completed first, a Monte-Carlo study's finished draws, or nothing
        # written), exit status 128 + the signal number.
        return report_interrupt(exc)
    except Exception as exc:  # a solver crash: exit 1, one line unless --debug
        if debug:
            traceback.print_exc()
        print(f"failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
