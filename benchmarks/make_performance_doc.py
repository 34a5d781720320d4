"""Turn a pytest-benchmark JSON file into ``docs/performance.md`` (tables + log-log plot).

Usage::

    python benchmarks/quality.py --out results/quality          # optional, ~3 min
    python benchmarks/scale.py --out results/scale              # optional, ~10 min
    python benchmarks/joint_vs_sca.py --out results/joint_vs_sca  # optional, ~30 min
    python -m pytest benchmarks --benchmark-json=results/benchmarks.json
    python benchmarks/make_performance_doc.py results/benchmarks.json [--out docs/performance.md]

By default the sections of the scale study (``results/scale.json``: the targets as the
problem grows, whole-process timings), of the joint-vs-SCA study
(``results/joint_vs_sca.json``, with its figure), of the quality study
(``results/quality.json``) and the hand-written ``benchmarks/profile_notes.md`` are added when
they exist.

The machine (CPU, cores, Python, CasADi/IPOPT versions) and the date come from the JSON that
pytest-benchmark wrote in the same run. The paper-size targets are printed next to the medians;
they are compared here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from collections import defaultdict

#: Paper-size targets (s), medians on a 2-core machine.
TARGETS = {
    ("build", 8): 0.5,
    ("cold_solve", 8): 0.050,
    ("warm_step", 8): 0.020,
    ("build", 256): 1.0,
    ("solve_N", 256): 30.0,
    ("build_large", 32): 2.0,
    ("solve_large", 32): 10.0,
}


#: Files added to the doc by default (when they exist).
HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_NOTES = os.path.join(HERE, "profile_notes.md")
DEFAULT_QUALITY = os.path.join("results", "quality.json")
DEFAULT_SCALE = os.path.join("results", "scale.json")
DEFAULT_JOINT_VS_SCA = os.path.join("results", "joint_vs_sca.json")


def _median(bench: dict) -> float:
    return float(bench["stats"]["median"])


def _fmt(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def _target(kind: str, n: int, value: float) -> str:
    target = TARGETS.get((kind, n))
    if target is None:
        return ""
    return f"{'met' if value <= target else 'MISSED'} (target <= {_fmt(target)})"


def build_markdown(data: dict) -> tuple[str, list[dict]]:
    """Markdown text and the scaling rows (for the plot) from pytest-benchmark JSON data."""
    machine = data.get("machine_info", {})
    commit = data.get("commit_info", {})
    rows = []
    for bench in data.get("benchmarks", []):
        info = dict(bench.get("extra_info", {}))
        name = bench["name"]
        kind = info.get("kind", name)
        if name.startswith("test_build_large"):
            kind = "build_large"
        info.update(name=name, kind=kind, median=_median(bench),
                    min=float(bench["stats"]["min"]), max=float(bench["stats"]["max"]),
                    rounds=bench["stats"]["rounds"])
        rows.append(info)

    lines = ["# Performance", ""]
    lines.append(f"Measured on {data.get('datetime', '?')} — machine: "
                 f"{machine.get('cpu', {}).get('brand_raw', machine.get('processor', '?'))}, "
                 f"{machine.get('cpu', {}).get('count', '?')} logical cores, "
                 f"Python {machine.get('python_version', '?')}; commit "
                 f"{commit.get('id', '?')[:10]}.")
    lines.append("")
    lines.append("Regenerate: `python -m pytest benchmarks --benchmark-json=results/"
                 "benchmarks.json && python benchmarks/make_performance_doc.py "
                 "results/benchmarks.json`.")
    lines.append("")
    lines.append("## Paper size (K = M = 4, N = 8)")
    lines.append("")
    lines.append("| benchmark | median | min | max | rounds | IPOPT iterations | target |")
    lines.append("|---|---|---|---|---|---|---|")
    for row in rows:
        if row.get("N") == 8 and row.get("K") == 4 and row["kind"] in (
                "build", "cold_solve", "warm_step", "joint_e2e", "sca"):
            lines.append(f"| {row['name']} | {_fmt(row['median'])} | {_fmt(row['min'])} | "
                         f"{_fmt(row['max'])} | {row['rounds']} | "
                         f"{row.get('iterations', '')} | "
                         f"{_target(row['kind'], 8, row['median'])} |")
    sca = {r.get("seed", 0): r for r in rows if r["kind"] == "sca"}
    joint = {r.get("seed", 0): r for r in rows if r["kind"] == "joint_e2e"}
    common = sorted(set(sca) & set(joint))
    if common:
        lines.append("")
        lines.append("SCA (paper variant, to convergence) vs joint NLP end to end (solver "
                     "built), same scenario, same run:")
        lines.append("")
        lines.append("| seed | SCA | joint NLP | ratio | SCA energy (J) | joint energy (J) |")
        lines.append("|---|---|---|---|---|---|")
        ratios = []
        for seed in common:
            ratio = sca[seed]["median"] / joint[seed]["median"]
            ratios.append(ratio)
            lines.append(f"| {seed} | {_fmt(sca[seed]['median'])} | "
                         f"{_fmt(joint[seed]['median'])} | {ratio:.1f}x | "
                         f"{sca[seed].get('energy', float('nan')):.6g} | "
                         f"{joint[seed].get('energy', float('nan')):.6g} |")
        lines.append("")
        lines.append(f"Smallest ratio **{min(ratios):.1f}x**, median "
                     f"{statistics.median(ratios):.1f}x (target >= 10x: "
                     f"{'met' if min(ratios) >= 10 else 'MISSED'}).")
    prof = [r for r in rows if r.get("ipopt_wall_time") is not None]
    if prof:
        lines.append("")
        lines.append("### Where the time goes (last round of each benchmark)")
        lines.append("")
        lines.append("IPOPT call = `solver()` wall time; callbacks = CasADi's `t_wall_nlp_*` "
                     "(function, gradient, Jacobian, Hessian evaluations); IPOPT internal = "
                     "the difference (linear algebra, barrier/line search, interface copies); "
                     "Python = benchmark median minus the solve time (start, parameters, "
                     "Solution/evaluate).")
        lines.append("")
        lines.append("| benchmark | median | IPOPT call | callbacks | IPOPT internal | "
                     "Python outside | iterations |")
        lines.append("|---|---|---|---|---|---|---|")
        for row in prof:
            ipopt = float(row["ipopt_wall_time"])
            cb = float(row.get("callback_wall_time") or 0.0)
            py = row["median"] - float(row.get("solve_time") or ipopt)
            lines.append(f"| {row['name']} | {_fmt(row['median'])} | {_fmt(ipopt)} | "
                         f"{_fmt(cb)} | {_fmt(ipopt - cb)} | {_fmt(max(py, 0.0))} | "
                         f"{row.get('iterations', '')} |")
    lines.append("")
    lines.append("## Scaling in N (K = M = 4, T = 60 s)")
    lines.append("")
    lines.append("| N | build (median) | first build | solve (median over seeds) | IPOPT "
                 "iterations (per seed) | all succeeded | targets |")
    lines.append("|---|---|---|---|---|---|---|")
    by_n: dict[int, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        if row["kind"] in ("build", "solve_N") and row.get("K") == 4:
            by_n[row["N"]][row["kind"]].append(row)
    scaling = []
    for n in sorted(by_n):
        builds = [r["median"] for r in by_n[n]["build"]]
        solves = [r["median"] for r in by_n[n]["solve_N"]]
        iters = [r.get("iterations") for r in by_n[n]["solve_N"]]
        ok = all(r.get("status") in ("success", "feasible") for r in by_n[n]["solve_N"])
        b = statistics.median(builds) if builds else float("nan")
        s = statistics.median(solves) if solves else float("nan")
        scaling.append({"N": n, "build": b, "solve": s,
                        "iterations": statistics.median(iters) if iters else float("nan")})
        targets = " ".join(t for t in (_target("build", n, b), _target("solve_N", n, s)) if t)
        firsts = [r.get("first_build_time") for r in by_n[n]["build"]
                  if r.get("first_build_time") is not None]
        lines.append(f"| {n} | {_fmt(b) if builds else '-'} | "
                     f"{_fmt(firsts[0]) if firsts else '-'} | "
                     f"{_fmt(s) if solves else '-'} | "
                     f"{iters} | {'yes' if ok else 'NO'} | {targets} |")
    large = [r for r in rows if r["kind"] in ("build_large", "solve_large")]
    if large:
        lines.append("")
        lines.append("## Larger arrays")
        lines.append("")
        lines.append("| benchmark | K | M | N | median | first build | iterations | target |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for row in large:
            first = row.get("first_build_time")
            # the paper-size targets of this table are for K = M = 8, N = 32
            target = _target(row["kind"], row.get("N"), row["median"]) if row.get("K") == 8 \
                else ""
            lines.append(f"| {row['name']} | {row.get('K')} | {row.get('M')} | {row.get('N')} "
                         f"| {_fmt(row['median'])} | {_fmt(first) if first else ''} | "
                         f"{row.get('iterations', '')} | "
                         f"{target} |")
    variants = [r for r in rows if r["kind"] == "variant"]
    if variants:
        lines.append("")
        lines.append("## Variants (half duplex, logistic harvester; seed 0, t = 1 s)")
        lines.append("")
        lines.append("| method | harvester | N | median | rounds | IPOPT iterations | status | "
                     "energy (J) |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for row in sorted(variants, key=lambda r: (r.get("N"), r.get("method"),
                                                   r.get("harvester"))):
            lines.append(f"| {row.get('method')} | {row.get('harvester')} | {row.get('N')} | "
                         f"{_fmt(row['median'])} | {row['rounds']} | "
                         f"{row.get('iterations', '')} | {row.get('status')} | "
                         f"{row.get('energy', float('nan')):.6g} |")
    lines.append("")
    lines.append("\"first build\" is the first build of that shape in the benchmark process "
                 "(no compiler is involved: the derivative callbacks are MX); the build median "
                 "is over 3 later builds.")
    lines.append("")
    return "\n".join(lines), scaling


def quality_markdown(path: str) -> str:
    """Section on the quality study (``benchmarks/quality.py``) from its JSON output."""
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    s = data["summary"]
    rows = data["rows"]
    gaps = sorted(r["gap_to_best"] for r in rows)
    vs_sca = sorted(r["rel_to_sca"] for r in rows if r["rel_to_sca"] == r["rel_to_sca"])
    lines = ["## Quality at paper size (benchmarks/quality.py)", ""]
    lines.append(f"Seeds 0-{s['seeds'] - 1}, single default start vs the best of "
                 f"{s.get('starts', '?')} starts vs the SCA (paper variant). Single start: "
                 f"IPOPT success {s['single_success']}/{s['seeds']}, max violation "
                 f"{s['max_violation']:.1e}; within 1e-4 (relative) of the multi-start best "
                 f"on **{s['within_gap_of_best']}/{s['seeds']}** (target >= "
                 f"{s['required_within_gap']}); above the SCA's energy by more than 1e-6 on "
                 f"seeds {s['seeds_above_sca']} (SCA feasible on {s['sca_feasible']}). "
                 f"Targets {'met' if s['targets_met'] else 'MISSED'}.")
    lines.append("")
    if gaps:
        lines.append(f"Largest gap to the multi-start best {gaps[-1]:.2e}; energy relative to "
                     f"the SCA: median {statistics.median(vs_sca):+.3f}, worst "
                     f"{vs_sca[-1]:+.3f} (negative = joint NLP lower).")
        lines.append("")
    return "\n".join(lines)


def _value(entry: dict) -> str:
    value, unit = entry["value"], entry["unit"]
    if value is None:
        return "not measured"
    if unit == "s":
        return _fmt(value)
    if unit == "MiB":
        return f"{value:.0f} MiB"
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def scale_markdown(path: str) -> str:
    """Sections "Targets as the problem grows" and "Scaling in N, whole process" from the JSON
    of ``benchmarks/scale.py`` (distributions over the seeds, long-mission targets)."""
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    s, rows, m = data["summary"], data["rows"], data["machine"]
    loads = [r["load_before"][0] for r in rows if r.get("load_before")]
    lines = ["## Targets as the problem grows (benchmarks/scale.py)", ""]
    lines.append(f"One run of `python benchmarks/scale.py --out results/scale`"
                 f"{' (quick mode: smallest sizes only)' if data.get('quick') else ''}"
                 f"{' with ' + repr(' '.join(data['extra'])) if data.get('extra') else ''} on "
                 f"{m['processor'] or m['platform']}, {m['cpus']} logical cores, Python "
                 f"{m['python']}. Every case is one `casadi-uav solve --method joint` process "
                 "(default single start), timed from start to exit; memory is that process's "
                 "peak resident set."
                 + (f" The machine's 1-minute load average before the cases was "
                    f"{min(loads):.1f}-{max(loads):.1f} (median "
                    f"{statistics.median(loads):.1f}): wall times are those of a shared "
                    "machine, IPOPT's iteration counts do not depend on it. The CPU time "
                    "(user + system) of each single-threaded process depends less on the "
                    "load, but contention moves it too (on this 2-core machine by up to 40 % "
                    "between two runs of the same solve)." if loads else ""))
    lines.append("")
    lines.append("| what | target | measured (wall) | | from CPU times | |")
    lines.append("|---|---|---|---|---|---|")

    def verdict(met):
        return "-" if met is None else "met" if met else "**not met**"

    for entry in s["targets"].values():
        target = entry["target"]
        unit = entry["unit"]
        shown = (_fmt(target) if unit == "s" else f"{target:.0f} MiB" if unit == "MiB"
                 else str(target))
        cpu = (_value({"value": entry["value_cpu"], "unit": unit}), verdict(entry["met_cpu"])) \
            if "value_cpu" in entry else ("", "")
        lines.append(f"| {entry['label']} | <= {shown} | {_value(entry)} | "
                     f"{verdict(entry['met'])} | {cpu[0]} | {cpu[1]} |")
    worse = s.get("energies_worse_than_main", [])
    compared = [r for r in rows if "main_energy" in r]
    lines.append("")
    lines.append(f"Energies compared with the reference of `scale.MAIN_ENERGIES` (recorded "
                 f"before re-seeding) on {len(compared)} cases: "
                 + ("none is worse." if not worse else
                    f"**worse on {worse}** (K, M, N, seed)."))
    for key, what in (("ratio_1024_256_per_seed", "wall-time"),
                      ("ratio_1024_256_per_seed_cpu", "CPU-time")):
        ratios = s.get(key) or {}
        if ratios:
            lines.append(f"N = 1024 / N = 256 {what} ratio per seed: "
                         + ", ".join(f"{k}: {v:.1f}" for k, v in ratios.items()) + ".")
    lines.append("")
    lines.append("## Scaling in N, whole process (T = 60 s)")
    lines.append("")
    lines.append("Median / 90th percentile / worst over the seeds. From the untimed diagnostic "
                 "log run of each case: \"objective within 1e-3 / 1e-4\", the IPOPT iteration "
                 "from which the logged objective (feasible or not) stays within that distance "
                 "(relative) of the final energy; \"feasible within 1e-3\", the first "
                 "iteration whose iterate is also feasible (primal infeasibility <= 1e-6).")
    lines.append("")
    lines.append("| K = M | N | seeds | wall time | CPU time | IPOPT iterations | objective "
                 "within 1e-3 | objective within 1e-4 | feasible within 1e-3 | peak memory |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")

    def dist(d: dict, time: bool = False) -> str:
        if not d or not d.get("n"):
            return "-"
        f = _fmt if time else (lambda v: f"{v:.0f}")
        return " / ".join(f(d[k]) for k in ("median", "p90", "worst"))

    for entry in s["distributions"].values():
        lines.append(f"| {entry['K']} | {entry['N']} | {len(entry['seeds'])} | "
                     f"{dist(entry['wall'], True)} | {dist(entry.get('cpu'), True)} | "
                     f"{dist(entry['iterations'])} | "
                     f"{dist(entry.get('objective_within_0.001'))} | "
                     f"{dist(entry.get('objective_within_0.0001'))} | "
                     f"{dist(entry['first_within_0.001'])} | {entry['peak_rss_mb']:.0f} MiB |")
    lines.append("")
    lines.append("Per seed (wall time, CPU time, IPOPT iterations):")
    lines.append("")
    lines.append("| K = M | N | per seed |")
    lines.append("|---|---|---|")
    for entry in s["distributions"].values():
        mine = sorted((r for r in rows if (r["K"], r["M"], r["N"])
                       == (entry["K"], entry["M"], entry["N"])), key=lambda r: r["seed"])
        lines.append(f"| {entry['K']} | {entry['N']} | "
                     + ", ".join(f"{r['seed']}: {_fmt(r['wall'])}, "
                                 f"{_fmt(r['cpu']) if r.get('cpu') is not None else '-'} "
                                 f"({r.get('iterations', '-')})" for r in mine) + " |")
    lines.append("")
    return "\n".join(lines)


def joint_vs_sca_markdown(path: str, folder: str, plot: bool) -> str:
    """Section "Joint vs SCA as the problem grows" (and its figure) from the JSON of
    ``benchmarks/joint_vs_sca.py``."""
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    rows = data["rows"]
    lines = ["## Joint vs SCA as the problem grows (benchmarks/joint_vs_sca.py)", ""]
    lines.append(f"Seed 0 at every size, one process per method and size "
                 f"(`python benchmarks/joint_vs_sca.py --out results/joint_vs_sca`"
                 f"{', quick mode' if data.get('quick') else ''}). Wall time is the whole "
                 "process; \"solve\" is the method's own time. The SCA is the paper variant; "
                 f"it runs up to the first size where one solve takes longer than "
                 f"{data['sca_limit']:.0f} s or needs more than "
                 f"{data.get('sca_memory_mb', 0) / 1024:.0f} GiB of memory.")
    lines.append("")
    lines.append("| K = M | N | joint wall | joint solve | joint iterations | joint memory | "
                 "SCA wall | SCA solve | SCA conic solves (outer) | SCA memory | SCA gap |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        j, c = r["joint"], r.get("sca")
        if c is None:
            sca = "not run (larger than the stop size) | | | |"
        elif c.get("timed_out"):
            sca = f"> {data['sca_limit']:.0f} s (stopped) | | | {c['peak_rss_mb']:.0f} MiB |"
        elif c.get("out_of_memory"):
            sca = (f"out of memory (> {data.get('sca_memory_mb', 0) / 1024:.0f} GiB; stopped) "
                   f"| | | {c['peak_rss_mb']:.0f} MiB |")
        elif c.get("energy") is None:
            sca = f"failed (exit {c.get('exit')}; stopped) | | | {c['peak_rss_mb']:.0f} MiB |"
        else:
            sca = (f"{_fmt(c['wall'])} | {_fmt(c.get('solve_time') or 0.0)} | "
                   f"{c.get('iterations', '-')} ({c.get('outer_iterations', '-')}) | "
                   f"{c['peak_rss_mb']:.0f} MiB |")
        gap = f"{100.0 * r['gap']:+.2f} %" if r.get("gap") is not None else "-"
        lines.append(f"| {r['K']} | {r['N']} | {_fmt(j['wall'])} | "
                     f"{_fmt(j.get('solve_time') or 0.0)} | {j.get('iterations', '-')} | "
                     f"{j['peak_rss_mb']:.0f} MiB | {sca} {gap} |")
    stopped = data.get("stopped_at", {})
    lines.append("")
    why = {"time": f"did not finish within {data['sca_limit']:.0f} s",
           "memory": f"needed more than {data.get('sca_memory_mb', 0) / 1024:.0f} GiB",
           "failed": "failed"}
    reasons = data.get("stop_reason", {})
    lines.append("Where the SCA stops: " + ("; ".join(
        f"K = M = {k}: N = {v} {why.get(reasons.get(k, 'time'), 'stopped')}"
        for k, v in stopped.items()) if stopped else "it finished every size run")
                 + ". The gap is (E_SCA - E_joint) / E_joint.")
    costs = [(r, r["sca"]["cost_per_solve"]) for r in rows
             if r.get("sca") and r["sca"].get("cost_per_solve")]
    if costs:
        lines.append("")
        lines.append("The SCA's cost per conic solve (median over the later solves of a run; "
                     "the first solve of each sub-problem includes cvxpy's canonicalisation, "
                     "every later one only the DPP parameter update):")
        lines.append("")
        lines.append("| K = M | N | loop | solves | first solve (of which compile) | later "
                     "solve | of which parameter update | of which Clarabel |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for r, cost in costs:
            for loop, c in sorted(cost.items()):
                lines.append(f"| {r['K']} | {r['N']} | {loop[-1]} | {c['solves']} | "
                             f"{_fmt(c['first_wall'])} ({_fmt(c['first_compile'])}) | "
                             f"{_fmt(c['later_wall'])} | {_fmt(c['later_compile'])} | "
                             f"{_fmt(c['later_solver'])} |")
    if plot:
        from casadi_uav.plotting import plot_joint_vs_sca

        paths = plot_joint_vs_sca(rows, os.path.join(folder, "performance_joint_vs_sca"))
        lines.append("")
        lines.append(f"![joint vs SCA]({os.path.basename(paths[0])})")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", help="pytest-benchmark JSON file")
    parser.add_argument("--out", default=os.path.join("docs", "performance.md"))
    parser.add_argument("--no-plot", action="store_true")
    parser.add_argument("--quality", default=DEFAULT_QUALITY,
                        help="JSON written by benchmarks/quality.py --out (summary is added; "
                             f"default {DEFAULT_QUALITY} if it exists, '' for none)")
    parser.add_argument("--scale", default=DEFAULT_SCALE,
                        help="JSON written by benchmarks/scale.py --out (default "
                             f"{DEFAULT_SCALE} if it exists, '' for none)")
    parser.add_argument("--joint-vs-sca", default=DEFAULT_JOINT_VS_SCA,
                        help="JSON written by benchmarks/joint_vs_sca.py --out (default "
                             f"{DEFAULT_JOINT_VS_SCA} if it exists, '' for none)")
    parser.add_argument("--append", default=DEFAULT_NOTES,
                        help="markdown file whose text (profile, notes) is appended "
                             f"(default {DEFAULT_NOTES} if it exists, '' for none)")
    args = parser.parse_args(argv)
    with open(args.json, encoding="utf-8") as fh:
        data = json.load(fh)
    text, scaling = build_markdown(data)
    if not args.no_plot and scaling:
        from casadi_uav.plotting import plot_scaling

        folder = os.path.dirname(os.path.abspath(args.out))
        paths = plot_scaling(scaling, os.path.join(folder, "performance_scaling"))
        text += f"\n![time vs N]({os.path.basename(paths[0])})\n"
    folder = os.path.dirname(os.path.abspath(args.out))
    for given, default, render in (
            (args.scale, DEFAULT_SCALE, scale_markdown),
            (args.joint_vs_sca, DEFAULT_JOINT_VS_SCA,
             lambda path: joint_vs_sca_markdown(path, folder, not args.no_plot))):
        if given and os.path.exists(given):
            text += "\n" + render(given)
        elif given and given != default:
            parser.error(f"file {given} not found")
    if args.quality and os.path.exists(args.quality):
        text += "\n" + quality_markdown(args.quality)
    elif args.quality and args.quality != DEFAULT_QUALITY:
        parser.error(f"quality file {args.quality} not found")
    if args.append and (args.append != DEFAULT_NOTES or os.path.exists(args.append)):
        with open(args.append, encoding="utf-8") as fh:
            text += "\n" + fh.read()
    from casadi_uav.io import atomic_write_text

    atomic_write_text(args.out, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
