"""Turn a pytest-benchmark JSON file into ``docs/performance.md`` (tables + log-log plot).

Usage::

    python -m pytest benchmarks --benchmark-json=results/benchmarks.json
    python benchmarks/make_performance_doc.py results/benchmarks.json [--out docs/performance.md]

The machine (CPU, cores, Python, CasADi/IPOPT versions) and the date come from the JSON that
pytest-benchmark wrote in the same run. Targets of issue 6 are printed next to the medians;
they are compared here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from collections import defaultdict

#: Targets (s) of issue 6, medians on a 2-core machine.
TARGETS = {
    ("build", 8): 0.5,
    ("cold_solve", 8): 0.050,
    ("warm_step", 8): 0.020,
    ("build", 256): 1.0,
    ("solve_N", 256): 30.0,
    ("build_large", 32): 2.0,
    ("solve_large", 32): 10.0,
}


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
    lines.append("| benchmark | median | rounds | IPOPT iterations | target |")
    lines.append("|---|---|---|---|---|")
    for row in rows:
        if row.get("N") == 8 and row["kind"] in ("build", "cold_solve", "warm_step",
                                                 "joint_e2e", "sca"):
            lines.append(f"| {row['name']} | {_fmt(row['median'])} | {row['rounds']} | "
                         f"{row.get('iterations', '')} | "
                         f"{_target(row['kind'], 8, row['median'])} |")
    sca = [r for r in rows if r["kind"] == "sca"]
    joint = [r for r in rows if r["kind"] == "joint_e2e"]
    if sca and joint:
        ratio = sca[0]["median"] / joint[0]["median"]
        lines.append("")
        lines.append(f"SCA (paper variant, to convergence) / joint NLP end-to-end on the same "
                     f"scenario, same run: **{ratio:.1f}x** (target >= 10x: "
                     f"{'met' if ratio >= 10 else 'MISSED'}). Energies: SCA "
                     f"{sca[0].get('energy', float('nan')):.6g} J, joint "
                     f"{joint[0].get('energy', float('nan')):.6g} J.")
    lines.append("")
    lines.append("## Scaling in N (K = M = 4, T = 60 s)")
    lines.append("")
    lines.append("| N | build (median) | solve (median over seeds) | IPOPT iterations "
                 "(per seed) | all succeeded | targets |")
    lines.append("|---|---|---|---|---|---|")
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
        lines.append(f"| {n} | {_fmt(b) if builds else '-'} | {_fmt(s) if solves else '-'} | "
                     f"{iters} | {'yes' if ok else 'NO'} | {targets} |")
    large = [r for r in rows if r["kind"] in ("build_large", "solve_large")]
    if large:
        lines.append("")
        lines.append("## Larger arrays")
        lines.append("")
        lines.append("| benchmark | K | M | N | median | iterations | target |")
        lines.append("|---|---|---|---|---|---|---|")
        for row in large:
            lines.append(f"| {row['name']} | {row.get('K')} | {row.get('M')} | {row.get('N')} "
                         f"| {_fmt(row['median'])} | {row.get('iterations', '')} | "
                         f"{_target(row['kind'], row.get('N'), row['median'])} |")
    lines.append("")
    return "\n".join(lines), scaling


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", help="pytest-benchmark JSON file")
    parser.add_argument("--out", default=os.path.join("docs", "performance.md"))
    parser.add_argument("--no-plot", action="store_true")
    parser.add_argument("--append", default=None,
                        help="markdown file whose text (profile, notes) is appended")
    args = parser.parse_args(argv)
    with open(args.json, encoding="utf-8") as fh:
        data = json.load(fh)
    text, scaling = build_markdown(data)
    if not args.no_plot and scaling:
        from casadi_uav.plotting import plot_scaling

        folder = os.path.dirname(os.path.abspath(args.out))
        paths = plot_scaling(scaling, os.path.join(folder, "performance_scaling"))
        text += f"\n![time vs N]({os.path.basename(paths[0])})\n"
    if args.append:
        with open(args.append, encoding="utf-8") as fh:
            text += "\n" + fh.read()
    from casadi_uav.io import atomic_write_text

    atomic_write_text(args.out, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
