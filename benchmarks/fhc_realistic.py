"""benchmark-fhc on the realistic mission: energy, mission time and runtime per solve.

The grid of issue 27: ``Scenario.preset("realistic", seed, R)`` with free durations, seeds
0-4 x R_k in {0.25, 0.5, 1, 1.25} Gbit, at the default mission-time cap T_max = 570 s (the
fixed mission's length) and, with ``--relaxed SECONDS``, at a larger cap too. Prints a
Markdown table (energy and mission time from the evaluator, status, runtime) and the runtime
median / worst per cap.

Usage::

    PYTHONPATH=. python benchmarks/fhc_realistic.py [--seeds 0 1 2 3 4] [--relaxed 3600]
"""

from __future__ import annotations

import argparse
import statistics
import time

from casadi_uav import METHODS, Scenario

DEMANDS = (2.5e8, 5e8, 1e9, 1.25e9)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--relaxed", type=float, default=None,
                        help="also solve with this T_max, s")
    args = parser.parse_args()
    method = METHODS["benchmark-fhc"]
    caps = [None] + ([args.relaxed] if args.relaxed else [])
    print("| T_max (s) | R_k (Gbit) | seed | status | energy (kJ) | mission (s) | "
          "time price (J/s) | runtime (s) |")
    print("|---|---|---|---|---|---|---|---|")
    runtimes: dict = {}
    for cap in caps:
        for R in DEMANDS:
            for seed in args.seeds:
                sc = Scenario.preset("realistic", seed=seed, R=R).replace(
                    durations="free", T_max=cap)
                started = time.perf_counter()
                sol = method.run(sc)
                elapsed = time.perf_counter() - started
                runtimes.setdefault(cap, []).append(elapsed)
                rep = sol.report
                print(f"| {sc.mission_time_cap:g} | {R / 1e9:g} | {seed} | {sol.status} | "
                      f"{rep.energy / 1e3:.2f} | {rep.mission_time:.1f} | "
                      f"{sol.info['time_price']:.3g} | {elapsed:.3f} |", flush=True)
    for cap, values in runtimes.items():
        print(f"T_max {'default' if cap is None else f'{cap:g} s'}: runtime median "
              f"{statistics.median(values):.3f} s, worst {max(values):.3f} s "
              f"({len(values)} solves)")


if __name__ == "__main__":
    main()
