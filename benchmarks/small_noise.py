"""The joint NLP at small noise powers: time, status, energy.

For each noise power sigma^2 and seed, ``solve_joint(Scenario.generate(seed, sigma2=...))``
at paper size (K = M = 4, N = 8, t = 1 s, linear harvester unless ``--logistic``), in process
(the solver of that shape built before the timing). Lowering sigma^2 only enlarges the
feasible set, so the energy should not rise as sigma^2 falls; ``propulsion`` is the
propulsion part of each result (J), the floor the energy approaches.

Usage::

    python benchmarks/small_noise.py --out results/small_noise          # 4 powers, seeds 0-3
    python benchmarks/small_noise.py --logistic --out results/small_noise_logistic
    python benchmarks/small_noise.py --quick --out results/small_noise  # 1e-8 W, seed 0

Run on another checkout (``git worktree add``, ``PYTHONPATH=<worktree>``) to compare starts
(docs/formulation.md, section 2.7, compares the start scaled with sigma^2 with an unscaled one).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from processes import machine_info, package_commit

from casadi_uav import Scenario, solve_joint
from casadi_uav.io import atomic_write_bytes
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC

#: Noise powers of the full run, W (the scenario default is 0.01 W).
NOISE_POWERS = (1e-6, 1e-8, 1e-10, 1e-12)
SEEDS = range(4)
QUICK_NOISE_POWERS = (1e-8,)
QUICK_SEEDS = range(1)



def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--quick", action="store_true", help="sigma^2 = 1e-8 W, seed 0 only")
    parser.add_argument("--logistic", action="store_true",
                        help="the logistic harvester (Boshkovska et al.) instead of the linear")
    args = parser.parse_args(argv)
    noise_powers = QUICK_NOISE_POWERS if args.quick else NOISE_POWERS
    seeds = QUICK_SEEDS if args.quick else SEEDS
    harvester = BOSHKOVSKA_LOGISTIC if args.logistic else None
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    solve_joint(Scenario.generate(0, harvester=harvester))  # builds the solver of this shape
    rows = []
    for sigma2 in noise_powers:
        for seed in seeds:
            scenario = Scenario.generate(seed, sigma2=sigma2, harvester=harvester)
            t0 = time.perf_counter()
            sol = solve_joint(scenario)
            wall = time.perf_counter() - t0
            rows.append({"sigma2": sigma2, "seed": seed, "wall": wall, "status": sol.status,
                         "solver_status": sol.solver_status, "iterations": sol.iterations,
                         "energy": sol.energy,
                         "propulsion": sol.report.propulsion_energy,
                         "feasible": bool(sol.feasible)})
            print(f"sigma2 = {sigma2:7.0e} W seed {seed}: {wall:6.2f} s {sol.status:9s} "
                  f"E = {sol.energy:.6f} J (propulsion {sol.report.propulsion_energy:.6f} J) "
                  f"{sol.iterations} it", flush=True)
    data = {"machine": machine_info(), "commit": package_commit(), "quick": args.quick,
            "harvester": "logistic" if args.logistic else "linear", "rows": rows}
    atomic_write_bytes(path, json.dumps(data, indent=1).encode("utf-8"))
    print(f"wrote {path}")
    return 0 if all(r["feasible"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
