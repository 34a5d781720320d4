"""Compare the medians of two pytest-benchmark runs (e.g. main before a change, and after).

Usage::

    python benchmarks/compare_benchmarks.py before.json after.json [--slack 0.10]

Prints, for every benchmark present in both, the two medians, their ratio and the IPOPT
iterations, and flags a ratio above 1 + slack. Exit status 0 when none is flagged, 1
otherwise. Timings are compared here, never in the tests.
"""

from __future__ import annotations

import argparse
import json
import sys


def medians(path: str) -> dict[str, tuple[float, object]]:
    """Benchmark name -> (median, s; IPOPT iterations or None) of a pytest-benchmark JSON."""
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    return {b["name"]: (float(b["stats"]["median"]), b.get("extra_info", {}).get("iterations"))
            for b in data.get("benchmarks", [])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("--slack", type=float, default=0.10,
                        help="flag medians more than this fraction slower (default 0.10)")
    args = parser.parse_args(argv)
    before, after = medians(args.before), medians(args.after)
    common = [name for name in before if name in after]
    flagged = []
    print(f"{'benchmark':45s} {'before':>10s} {'after':>10s} {'ratio':>6s}  iterations")
    for name in common:
        (t0, i0), (t1, i1) = before[name], after[name]
        ratio = t1 / t0 if t0 > 0 else float("inf")
        flag = ratio > 1.0 + args.slack
        flagged += [name] if flag else []
        print(f"{name:45s} {t0:10.4f} {t1:10.4f} {ratio:6.2f}  {i0} -> {i1}"
              f"{'   SLOWER' if flag else ''}")
    print(f"{len(common)} benchmarks compared; {len(flagged)} more than "
          f"{100 * args.slack:.0f} % slower")
    return 1 if flagged else 0


if __name__ == "__main__":
    sys.exit(main())
