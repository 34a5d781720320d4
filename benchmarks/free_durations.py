"""Free durations on the realistic preset against the prototype energies of issue 27.

``joint-hd`` with ``durations="free"``, ``T_max = 570 s`` (the fixed mission's 480 + 9 x 10 s)
on ``Scenario.preset("realistic", seed, R=R_k)``: status, evaluator energy, its ratio to the
issue's prototype energy (about 40 starts per case), mission time, CPU and wall time per
solve. ``--quick``: seeds 0-1 at 0.25 Gbit. ``--out FILE`` writes the rows as JSON.

    python benchmarks/free_durations.py                  # seeds 0-4 x 0.25, 0.5, 1, 1.25 Gbit
    python benchmarks/free_durations.py --R 1e9 --seeds 0,1,2,3,4
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from casadi_uav import Scenario
from casadi_uav.joint.run import solve_joint_hd

#: Issue 27's prototype energies (J), free durations, T_max = 570 s, seeds 0-4.
PROTOTYPE = {
    0.25e9: (15657.7, 18207.8, 17425.5, 16786.7, 13247.1),
    0.5e9: (27495.5, 30490.2, 31109.9, 29636.7, 23333.5),
    1e9: (49825.4, 52811.2, 57973.9, 54204.1, 42610.1),
    1.25e9: (60942.5, 64253.5, 71388.6, 66359.8, 52219.4),
}
T_MAX = 570.0


def run(seeds, demands) -> list[dict]:
    rows = []
    for R in demands:
        for seed in seeds:
            s = Scenario.preset("realistic", seed, R=R, durations="free", T_max=T_MAX)
            c0, w0 = time.process_time(), time.perf_counter()
            sol = solve_joint_hd(s)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            ref = PROTOTYPE.get(R, (None,) * 5)[seed] if seed < 5 else None
            row = {"R": R, "seed": seed, "status": sol.status, "energy": sol.energy,
                   "prototype": ref, "ratio": None if ref is None else sol.energy / ref,
                   "fixed_energy": sol.info.get("fixed_energy"),
                   "mission_time": sol.report.mission_time, "cpu": cpu, "wall": wall,
                   "max_violation": sol.max_violation, "start": sol.info.get("start")}
            rows.append(row)
            ratio = "-" if row["ratio"] is None else f"{row['ratio']:.6f}"
            print(f"R={R:.3g} seed={seed} {sol.status:>9s} E={sol.energy:10.1f} J "
                  f"proto={ref} ratio={ratio} mission={row['mission_time']:6.1f} s "
                  f"cpu={cpu:5.2f} s wall={wall:5.2f} s", flush=True)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--R", type=float, action="append", help="demand, bit (repeatable)")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--out")
    args = p.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    demands = args.R or sorted(PROTOTYPE)
    if args.quick:
        seeds, demands = [0, 1], [0.25e9]
    rows = run(seeds, demands)
    cpu = sorted(r["cpu"] for r in rows)
    ratios = [r["ratio"] for r in rows if r["ratio"] is not None]
    ok = sum(r["status"] in ("success", "feasible") for r in rows)
    print(f"{ok}/{len(rows)} ok; CPU per solve median {statistics.median(cpu):.2f} s, p90 "
          f"{cpu[min(len(cpu) - 1, int(0.9 * len(cpu)))]:.2f} s, worst {cpu[-1]:.2f} s"
          + (f"; energy / prototype: max {max(ratios):.6f}, min {min(ratios):.6f}, "
             f"{sum(r <= 1.01 for r in ratios)}/{len(ratios)} within 1 %" if ratios else ""))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
