"""The joint NLP as the problem grows: whole-process timings through the CLI (issue 13).

Every case is one ``casadi-uav solve --method joint`` process (default single start), timed
from start to exit, with the peak memory of that process (``processes.run_solve``)::

    python benchmarks/scale.py --out results/scale          # about 10 minutes
    python benchmarks/scale.py --quick --out results/scale   # smallest sizes (the tests)

writes ``results/scale.json`` (every case, and the targets below with measured values and
"met"/"not met"), which ``make_performance_doc.py`` turns into the tables of
``docs/performance.md`` ("Targets as the problem grows", "Scaling in N, whole process").
Energies are compared with those of the commit before this work (``MAIN_ENERGIES``, J:
``solve_joint(Scenario.generate(seed, K=K, M=M, N=N))`` on commit f3cbd50, every case
``success``): a case is "worse" when its energy is more than ``ENERGY_SLACK`` (relative)
above it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys

from processes import machine_info, run_solve

from casadi_uav.io import atomic_write_bytes

#: Cases (K, M, N, seed) of the full run: the N-scaling at K = M = 4 for seeds 0-4, and the
#: two larger arrays of the targets (seed 7).
N_VALUES = [8, 16, 32, 64, 128, 256, 512, 1024]
SEEDS = [0, 1, 2, 3, 4]
LARGE_CASES = [(16, 16, 32, 7), (8, 8, 128, 7)]
#: Quick mode: the smallest size of each family.
QUICK_N_VALUES = [8, 16]
QUICK_SEEDS = [0]
QUICK_LARGE_CASES = [(16, 16, 2, 7)]
#: Wall-time limit of one process, s.
TIMEOUT = 900.0
#: Relative slack of "no worse than main" (IPOPT's tolerance is 1e-9 relative to scale).
ENERGY_SLACK = 1e-7
#: Energies (J) of main (commit f3cbd50) on the same scenarios, (K, M, N, seed) -> E. Its
#: IPOPT iterations at K = M = 4 were at most 150 up to N = 256, then up to 186 (N = 512)
#: and 235 (N = 1024).
MAIN_ENERGIES = {
    (4, 4, 8, 0): 2.105352879435457, (4, 4, 8, 1): 3.552811194132216,
    (4, 4, 8, 2): 2.7890232251644904, (4, 4, 8, 3): 3.2852579923845058,
    (4, 4, 8, 4): 2.144168664917376, (4, 4, 16, 0): 2.5203787041540413,
    (4, 4, 16, 1): 2.9946102753322963, (4, 4, 16, 2): 2.6011023188338673,
    (4, 4, 16, 3): 1.7199361980947934, (4, 4, 16, 4): 2.622458508914655,
    (4, 4, 32, 0): 2.287399698922787, (4, 4, 32, 1): 2.1637316367402297,
    (4, 4, 32, 2): 1.7893200993348555, (4, 4, 32, 3): 1.9745862625822141,
    (4, 4, 32, 4): 1.7317576384722235, (4, 4, 64, 0): 1.7101585271211772,
    (4, 4, 64, 1): 1.8002220615244897, (4, 4, 64, 2): 2.0039818714059985,
    (4, 4, 64, 3): 1.6164238941484754, (4, 4, 64, 4): 1.3832662716577615,
    (4, 4, 128, 0): 1.572813665743362, (4, 4, 128, 1): 1.4221638964254188,
    (4, 4, 128, 2): 1.5496197656452309, (4, 4, 128, 3): 1.4245726053804262,
    (4, 4, 128, 4): 1.2529103263299108, (4, 4, 256, 0): 1.3448868224853057,
    (4, 4, 256, 1): 1.2981720475884628, (4, 4, 256, 2): 1.246397456309838,
    (4, 4, 256, 3): 1.2147160754833037, (4, 4, 256, 4): 1.1749159554439066,
    (4, 4, 512, 0): 1.2562639843817012, (4, 4, 512, 1): 1.030419273018657,
    (4, 4, 512, 2): 1.1034347537475169, (4, 4, 512, 3): 0.9984881741949376,
    (4, 4, 512, 4): 0.9329275915752167, (4, 4, 1024, 0): 1.1815197837858464,
    (4, 4, 1024, 1): 1.1253015129747381, (4, 4, 1024, 2): 1.0284129682339522,
    (4, 4, 1024, 3): 1.073980322351438, (4, 4, 1024, 4): 0.9786875610044443,
    (16, 16, 32, 7): 1.8412110063468359, (8, 8, 128, 7): 1.54192643916516,
}

#: The targets of issue 13 (whole process through the CLI, default single start).
TARGETS = {
    "n1024_wall": ("N = 1024, K = M = 4, wall time (worst of the seeds)", 10.0, "s"),
    "ratio_1024_256": ("N = 1024 / N = 256 wall-time ratio (medians over the seeds)", 5.0, ""),
    "max_iterations": ("IPOPT iterations, every N <= 1024, seeds 0-4 (largest)", 150, ""),
    "k16_wall": ("K = M = 16, N = 32, wall time", 5.0, "s"),
    "k8_wall": ("K = M = 8, N = 128, wall time", 4.0, "s"),
    "peak_rss_1024": ("peak memory at N = 1024 (largest over the seeds)", 1024.0, "MiB"),
}


def _summary(rows: list[dict]) -> dict:
    """Measured value and met / not met of every target (absent cases: None)."""
    small = [r for r in rows if r["K"] == 4 and r["M"] == 4]

    def walls(n):
        return [r["wall"] for r in small if r["N"] == n]

    out = {}
    measured = {
        "n1024_wall": max(walls(1024)) if walls(1024) else None,
        "ratio_1024_256": (statistics.median(walls(1024)) / statistics.median(walls(256))
                           if walls(1024) and walls(256) else None),
        "max_iterations": max((r.get("iterations") or 10**9) for r in small) if small
        else None,
        "k16_wall": next((r["wall"] for r in rows if (r["K"], r["M"], r["N"]) == (16, 16, 32)),
                         None),
        "k8_wall": next((r["wall"] for r in rows if (r["K"], r["M"], r["N"]) == (8, 8, 128)),
                        None),
        "peak_rss_1024": max((r["peak_rss_mb"] for r in small if r["N"] == 1024),
                             default=None),
    }
    for key, (label, target, unit) in TARGETS.items():
        value = measured[key]
        out[key] = {"label": label, "target": target, "unit": unit, "value": value,
                    "met": None if value is None else bool(value <= target)}
    worse = []
    for r in rows:
        ref = MAIN_ENERGIES.get((r["K"], r["M"], r["N"], r["seed"]))
        if ref is not None and r.get("energy") is not None:
            r["main_energy"] = ref
            r["rel_to_main"] = (r["energy"] - ref) / ref
            if r["rel_to_main"] > ENERGY_SLACK:
                worse.append([r["K"], r["M"], r["N"], r["seed"]])
    out["energies_worse_than_main"] = worse
    out["all_succeeded"] = all(r.get("status") == "success" for r in rows)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--quick", action="store_true", help="smallest sizes only")
    args = parser.parse_args(argv)
    n_values = QUICK_N_VALUES if args.quick else N_VALUES
    seeds = QUICK_SEEDS if args.quick else SEEDS
    large = QUICK_LARGE_CASES if args.quick else LARGE_CASES
    cases = [(4, 4, n, s) for n in n_values for s in seeds] + list(large)
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    rows = []
    for K, M, N, seed in cases:
        row = run_solve("joint", K, M, N, seed, TIMEOUT)
        rows.append(row)
        print(f"K={K} M={M} N={N:5d} seed={seed}: {row['wall']:7.2f} s  "
              f"{row.get('iterations', '-')} it  E={row.get('energy', float('nan')):.10g}  "
              f"{row['peak_rss_mb']:.0f} MiB  {row.get('status', row.get('stderr', ''))}",
              flush=True)
    data = {"machine": machine_info(), "quick": args.quick, "rows": rows, "summary": _summary(rows)}
    atomic_write_bytes(path, json.dumps(data, indent=1).encode("utf-8"))
    print(f"wrote {path}")
    return 0 if data["summary"]["all_succeeded"] else 1


if __name__ == "__main__":
    sys.exit(main())
