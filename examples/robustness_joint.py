"""Robustness of the joint NLP's default start on seeds of the paper scenario.

Usage::

    python examples/robustness_joint.py            # seeds 0-49
    python examples/robustness_joint.py --quick    # seeds 0-9

Prints, per seed, status, IPOPT status, iterations, energy and max violation, then a summary.
Exit status 0 when every seed gives IPOPT success and an evaluator-feasible point.
"""

from __future__ import annotations

import argparse
import sys
import time

from casadi_uav import Scenario, solve_joint


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="number of seeds (default 50)")
    parser.add_argument("--quick", action="store_true", help="10 seeds only")
    args = parser.parse_args(argv)

    n_seeds = 10 if args.quick else args.seeds
    if n_seeds < 1:
        print("error: --seeds must be >= 1", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    failures, worst_violation, iterations = [], 0.0, []
    for seed in range(n_seeds):
        sol = solve_joint(Scenario.generate(seed))
        iterations.append(sol.iterations)
        worst_violation = max(worst_violation, sol.max_violation)
        print(f"seed {seed:3d}  {sol.status:>8s}  {sol.solver_status:<28s} "
              f"iters {sol.iterations:5d}  E = {sol.energy:.6f} J  viol = {sol.max_violation:.1e}"
              f"  start {sol.info.get('start_strategy', '?')}")
        if sol.status != "success":
            failures.append(seed)
    wall = time.perf_counter() - t0
    iterations.sort()
    print(f"{n_seeds - len(failures)}/{n_seeds} success; failures: {failures}; "
          f"worst violation {worst_violation:.1e}; median iterations "
          f"{iterations[len(iterations) // 2]}, max {iterations[-1]}; wall {wall:.1f} s")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
