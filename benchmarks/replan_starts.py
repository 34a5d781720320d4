"""Re-plan time of the flight policies by start (docs/performance.md, "Re-plan time").

Flies a receding-horizon policy (default ``hedged-hd``) on ``--n-seeds`` x ``--realizations``
true scenarios of the flight study (``casadi_uav.flight.study.study_scenario``) once per
start of the re-plans (``cold``: the default start on the previous plan's remaining
trajectory; ``primal``: the previous plan's remaining decision; ``warm``: IPOPT's warm start
from the previous plan's primal and dual vectors shifted by one slot) and per IPOPT iteration
cap of each start (``--max-iters``). Records every re-plan (IPOPT iterations of all tries,
wall and CPU time, status) and each flight's energy and delivery; writes a JSON file
(atomically) and prints the table.

    python benchmarks/replan_starts.py --out replan_starts.json [--n-seeds 5]
        [--realizations 2] [--policy hedged-hd] [--N 8] [--starts cold,primal,warm]
        [--max-iters 400,150]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from casadi_uav.flight import planning
from casadi_uav.flight.policies import make_policy
from casadi_uav.flight.simulator import fly
from casadi_uav.flight.study import study_scenario
from casadi_uav.io import write_json

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from processes import machine_info  # noqa: E402


def run(policy: str, starts: list[str], seeds: range, realizations: int, N: int,
        max_iters: list[int]) -> dict:
    out: dict = {"policy": policy, "N": N, "seeds": list(seeds), "realizations": realizations,
                 "starts": {}}
    default_cap = planning.PLAN_IPOPT_OPTIONS["max_iter"]
    for start, cap in ((s, c) for c in max_iters for s in starts):
        planning.PLAN_IPOPT_OPTIONS["max_iter"] = cap  # (read by each new Replanner)
        replans, flights = [], []
        for seed in seeds:
            for r in range(realizations):
                true = study_scenario(seed, r, {"N": N})
                f = fly(make_policy(policy, {"start": start}), true)
                flights.append({"seed": seed, "realization": r, "energy": f.energy,
                                "delivered": f.delivered})
                for n, slot in enumerate(f.slots):
                    replans.append({"seed": seed, "realization": r, "slot": n,
                                    "iterations": slot.get("iterations"),
                                    "status": slot.get("plan_status"),
                                    "wall": f.replan_times[n], "cpu": f.replan_cpu_times[n]})
        label = start if cap == default_cap else f"{start}, max_iter {cap}"
        out["starts"][label] = {"replans": replans, "flights": flights}
    planning.PLAN_IPOPT_OPTIONS["max_iter"] = default_cap
    return out


def table(result: dict) -> str:
    lines = [f"{'start':<20s} {'re-plans':>8s} {'iter med':>8s} {'p90':>5s} {'max':>5s} "
             f"{'CPU med':>8s} {'p90':>7s} {'max':>7s} {'wall med':>8s} {'max':>7s} "
             f"{'failed':>6s} {'E med':>7s} {'deliv.':>6s}"]
    for start, data in result["starts"].items():
        it = np.array([p["iterations"] for p in data["replans"]], float)
        cpu = np.array([p["cpu"] for p in data["replans"]])
        wall = np.array([p["wall"] for p in data["replans"]])
        failed = sum(p["status"] == "failed" for p in data["replans"])
        energy = np.array([f["energy"] for f in data["flights"]])
        deliv = np.mean([f["delivered"] for f in data["flights"]])
        lines.append(
            f"{start:<20s} {it.size:>8d} {np.median(it):>8.0f} {np.percentile(it, 90):>5.0f} "
            f"{it.max():>5.0f} {1e3 * np.median(cpu):>6.0f}ms "
            f"{1e3 * np.percentile(cpu, 90):>5.0f}ms {1e3 * cpu.max():>5.0f}ms "
            f"{1e3 * np.median(wall):>6.0f}ms {1e3 * wall.max():>5.0f}ms {failed:>6d} "
            f"{np.median(energy):>7.3f} {100 * deliv:>5.0f}%")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--policy", default="hedged-hd")
    p.add_argument("--starts", default="cold,primal,warm")
    p.add_argument("--n-seeds", type=int, default=5)
    p.add_argument("--seed", type=int, default=200)
    p.add_argument("--realizations", type=int, default=2)
    p.add_argument("--N", type=int, default=8)
    p.add_argument("--max-iters", default="400,150",
                   help="IPOPT iteration caps per start of a re-plan to compare")
    args = p.parse_args(argv)
    result = run(args.policy, args.starts.split(","), range(args.seed, args.seed + args.n_seeds),
                 args.realizations, args.N, [int(c) for c in args.max_iters.split(",")])
    result["machine"] = machine_info()
    write_json(args.out, result)
    print(table(result))
    print(json.dumps(result["machine"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
