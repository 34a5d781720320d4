"""Re-seeding collapsed beams, side by side in one process: iterations, energy, CPU time.

Every case is ``solve_joint`` (default options, one start) on ``Scenario.generate(seed, K=K,
M=M, N=N)`` with ``JointOptions(reseed=None)`` (the default: re-seeding from N = 256) and
``JointOptions(reseed=False)`` (the iterates of before), one after the other in this process
(the NLP and its solvers are built once per size; the first solve of a size pays the build,
recorded as ``build_time``). Every returned point is re-evaluated by
:func:`casadi_uav.evaluate` (``feasible`` at the project's tolerance). IPOPT's iterations are
deterministic; times are wall and CPU (``time.process_time``: the solve is single-threaded,
so CPU time is the wall time of an idle machine)::

    python benchmarks/reseed_study.py --out results/reseed_study            # all cases
    python benchmarks/reseed_study.py --out results/reseed_study --only 4x4x256 --resume

Cases: K = M = 4 at N = 256, 512, 1024 on the seeds of ``scale.LARGE_SEEDS``; K = M = 16,
N = 32 on seeds 0-4. The JSON (``<out>.json``) is rewritten after every case; ``--resume``
skips the cases already in it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from processes import machine_info
from scale import LARGE_N, LARGE_SEEDS

from casadi_uav import JointOptions, Scenario, evaluate, solve_joint
from casadi_uav.io import atomic_write_bytes

#: (K, M, N, seed) of every case.
CASES = ([(4, 4, n, s) for n in LARGE_N for s in LARGE_SEEDS]
         + [(16, 16, 32, s) for s in range(5)])
#: The two settings compared: name -> JointOptions.reseed.
VARIANTS = {"reseed": None, "before": False}


def solve_case(K: int, M: int, N: int, seed: int, reseed: bool | None) -> dict:
    """One solve: its iterations, energy, status, re-seeds, how it stopped and its times."""
    scenario = Scenario.generate(seed, K=K, M=M, N=N)
    wall, cpu = time.perf_counter(), time.process_time()
    sol = solve_joint(scenario, JointOptions(reseed=reseed))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    report = evaluate(scenario, sol.q, sol.P, sol.X)
    return {"K": K, "M": M, "N": N, "seed": seed,
            "reseed": reseed, "iterations": sol.iterations, "energy": report.energy,
            "status": sol.status, "feasible": bool(report.feasible()),
            "max_violation": report.max_violation,
            "stopped_by": sol.info.get("stopped_by"),
            "reseeds": len(sol.info.get("reseeds") or ()),
            "reseed_iterations": [r["iteration"] for r in sol.info.get("reseeds") or ()],
            "wall_time": wall, "cpu_time": cpu, "solve_time": sol.solve_time,
            "build_time": sol.build_time, "load": os.getloadavg()[0]}


def summary(rows: list[dict]) -> list[dict]:
    """Per (K, M, N): median / 90th percentile / worst iterations and CPU time of each
    variant, and the energy differences (reseed - before) / before."""
    out = []
    for key in sorted({(r["K"], r["M"], r["N"]) for r in rows}):
        pairs = {}
        for r in rows:
            if (r["K"], r["M"], r["N"]) == key:
                pairs.setdefault(r["seed"], {})["before" if r["reseed"] is False
                                                else "reseed"] = r
        entry: dict = {"K": key[0], "M": key[1], "N": key[2]}
        for variant in VARIANTS:
            got = [p[variant] for p in pairs.values() if variant in p]
            if not got:
                continue
            its = sorted(r["iterations"] for r in got)
            cpu = sorted(r["cpu_time"] for r in got)
            entry[variant] = {"seeds": len(got), "iterations": _dist(its), "cpu_time": _dist(cpu),
                              "all_feasible": all(r["feasible"] for r in got)}
        rel = [(p["reseed"]["energy"] - p["before"]["energy"]) / p["before"]["energy"]
               for p in pairs.values() if len(p) == 2]
        if rel:
            entry["relative_energy_difference"] = {"max": max(rel), "min": min(rel),
                                                   "median": statistics.median(rel)}
        out.append(entry)
    return out


def _dist(values: list[float]) -> dict:
    values = sorted(values)
    p90 = values[min(len(values) - 1, int(round(0.9 * (len(values) - 1))))]
    return {"median": statistics.median(values), "p90": p90, "worst": values[-1]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--only", default="", metavar="KxMxN,...",
                        help="only these sizes, e.g. 4x4x256,16x16x32")
    parser.add_argument("--resume", action="store_true", help="skip the cases in the JSON")
    args = parser.parse_args()
    path = os.path.abspath(args.out + ".json")
    rows: list[dict] = []
    if args.resume and os.path.exists(path):
        with open(path, encoding="utf-8") as fh:
            rows = list(json.load(fh)["rows"])
    done = {(r["K"], r["M"], r["N"], r["seed"], r["reseed"]) for r in rows}
    only = {tuple(int(v) for v in s.split("x")) for s in args.only.split(",") if s}
    for K, M, N, seed in CASES:
        if only and (K, M, N) not in only:
            continue
        for reseed in VARIANTS.values():
            if (K, M, N, seed, reseed) in done:
                continue
            row = solve_case(K, M, N, seed, reseed)
            rows.append(row)
            print(json.dumps({k: row[k] for k in ("K", "N", "seed", "reseed", "iterations",
                                                  "energy", "reseeds", "feasible",
                                                  "cpu_time", "wall_time")}), flush=True)
            record = {"machine": machine_info(), "rows": rows, "summary": summary(rows)}
            os.makedirs(os.path.dirname(path), exist_ok=True)
            atomic_write_bytes(path, (json.dumps(record, indent=1) + "\n").encode())


if __name__ == "__main__":
    main()
