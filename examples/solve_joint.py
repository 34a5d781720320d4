"""Solve problem (14) jointly (CasADi + IPOPT) on the paper scenario and compare benchmarks.

Usage::

    python examples/solve_joint.py                 # seed 0, t = 1 s, writes results/
    python examples/solve_joint.py --t-move 2 --starts 4
    python examples/solve_joint.py --scenario-file my_scenario.json --out sol.json --no-plot
    python examples/solve_joint.py --quick         # default start only (no multi-start)

Exit status: 0 when the printed joint solution is feasible (evaluator, tol 1e-6), 1 when it is
not, 2 on bad input (unreadable scenario file, invalid values).
"""

from __future__ import annotations

import argparse
import os
import sys

from casadi_uav import Scenario, load_scenario, save_solution, solve_benchmark, solve_joint
from casadi_uav.diagnosis import explain_failure
from casadi_uav.io import OutputPathError, check_output_file
from casadi_uav.plotting import plot_trajectories

#: Starts of the full run (default start + random trajectories); --quick uses 1.
DEFAULT_STARTS = 4
#: Wall-time budget of the diagnosis of a failed run, s.
DIAGNOSIS_SECONDS = 5.0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--t-move", type=float, default=None,
                        help="moving time t between hover points, s (default: scenario's, 1 s)")
    parser.add_argument("--scenario-file", default=None, help="scenario JSON to solve")
    parser.add_argument("--out", default=os.path.join("results", "solve_joint.json"),
                        help="solution JSON path (default results/solve_joint.json)")
    parser.add_argument("--starts", type=int, default=None,
                        help=f"number of starts (default {DEFAULT_STARTS}; 1 with --quick)")
    parser.add_argument("--no-plot", action="store_true", help="do not draw the figure")
    parser.add_argument("--quick", action="store_true",
                        help="default start only (no multi-start); still the paper scenario")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    starts = args.starts if args.starts is not None else (1 if args.quick else DEFAULT_STARTS)

    # 1. The scenario: a file, or the paper's Section V parameters on our own channel draw.
    try:
        scenario = (load_scenario(args.scenario_file) if args.scenario_file
                    else Scenario.generate(args.seed))
        if args.t_move is not None:
            scenario = scenario.replace(t_move=args.t_move)
        if starts < 1:
            raise ValueError(f"--starts must be >= 1, got {starts}")
        check_output_file(args.out)  # an unwritable --out is found before any solving
    except OutputPathError as exc:
        print(f"error: --out: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # a bad file, value or output path names it
        print(f"error: {exc}", file=sys.stderr)
        return 2

    # 2. The joint NLP: one IPOPT solve per start; the best verified point is returned.
    joint = solve_joint(scenario, starts=starts, seed=args.seed)
    if not joint.ok:  # say why in one or two lines, keep the result, exit 1
        if not args.quick:  # the reachable fraction, within a few seconds
            joint = explain_failure(joint, time_budget=DIAGNOSIS_SECONDS, search=False)
        print(f"joint NLP: status {joint.status} ({joint.solver_status})")
        print(joint.info["diagnosis"]["message"])
        print(f"wrote {save_solution(joint, args.out)}")
        return 1

    # 3. The benchmarks of Section V: fixed trajectories, optimal P and X.
    results = {"joint": joint,
               "benchmark1": solve_benchmark(scenario, "benchmark1"),
               "benchmark2": solve_benchmark(scenario, "benchmark2")}
    print(f"{scenario!r}, starts = {starts}")
    print(f"{'method':>11s} {'status':>9s} {'E total/J':>10s} {'E prop/J':>9s} {'E WPT/J':>9s} "
          f"{'max viol':>9s} {'iters':>6s} {'build/s':>8s} {'solve/s':>8s}  IPOPT status")
    for name, sol in results.items():
        r = sol.report  # every number comes from the independent evaluator
        print(f"{name:>11s} {sol.status:>9s} {r.energy:10.5f} {r.propulsion_energy:9.5f} "
              f"{r.wpt_energy:9.5f} {r.max_violation:9.1e} {sol.iterations:6d} "
              f"{sol.build_time:8.3f} {sol.solve_time:8.3f}  {sol.solver_status}")

    # 4. What each device's bits cost: the multiplier of (14a).
    print("bits per device (joint) vs R_k:")
    for k, (bits, need) in enumerate(zip(joint.report.bits, scenario.R, strict=True)):
        cost = joint.info["marginal_bit_cost"][k]
        print(f"  device {k + 1}: {bits:10.4f} bit  (R_k = {need:g} bit, "
              f"dE/dR_k = {cost:.3e} J/bit)")

    # 5. Files: the solution JSON (a failed run never replaces a result) and a figure.
    print(f"wrote {save_solution(joint, args.out)}")
    if not args.no_plot:
        png = os.path.splitext(args.out)[0] + "_trajectory.png"
        plot_trajectories(scenario, results, png)
        print(f"wrote {png}")
    return 0 if joint.feasible else 1


if __name__ == "__main__":
    sys.exit(main())
