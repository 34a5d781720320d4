"""Solve problem (14) with the paper's two-loop SCA (Algorithm 1) and print a table.

Usage::

    python examples/solve_sca.py --seed 0 --variant conservative --out sca.json
    python examples/solve_sca.py --scenario-file scenario.json --quick --no-plot
    python examples/solve_sca.py --seed 0 --starts 2   # default start + 1 random trajectory

Exit status: 0 if the returned point is feasible, 1 if not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import os
import sys

from casadi_uav import ScaOptions, Scenario, load_scenario, save_solution, solve_sca
from casadi_uav.diagnosis import explain_failure
from casadi_uav.io import OutputPathError, check_output_file
from casadi_uav.plotting import plot_trajectories
from casadi_uav.sca import VARIANTS

#: Loop caps of --quick (smoke runs).
QUICK_OPTIONS = {"max_outer": 2, "max_inner": 8}
#: Starts of a full run (default trajectory + random ones, as examples/solve_joint.py);
#: --quick uses 1.
DEFAULT_STARTS = 4
#: Wall-time budget of the diagnosis of a failed run, s.
DIAGNOSIS_SECONDS = 5.0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--t-move", type=float, default=None, help="moving time t, s")
    parser.add_argument("--scenario-file", default=None, help="scenario JSON (overrides --seed)")
    parser.add_argument("--out", default=os.path.join("results", "solve_sca.json"),
                        help="solution JSON (default results/solve_sca.json)")
    parser.add_argument("--no-plot", action="store_true", help="do not draw the figures")
    parser.add_argument("--quick", action="store_true", help="few iterations (smoke test)")
    parser.add_argument("--starts", type=int, default=None,
                        help=f"number of starts (default {DEFAULT_STARTS}; 1 with --quick): "
                             "the default trajectory, then random trajectories")
    parser.add_argument("--variant", choices=VARIANTS, default="paper")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    starts = args.starts if args.starts is not None else (1 if args.quick else DEFAULT_STARTS)
    try:
        scenario = (load_scenario(args.scenario_file) if args.scenario_file
                    else Scenario.generate(args.seed))
        if args.t_move is not None:
            scenario = scenario.replace(t_move=args.t_move)
        if starts < 1:
            raise ValueError(f"--starts must be >= 1, got {starts}")
        if args.out:
            check_output_file(args.out)  # an unwritable --out is found before any solving
        options = ScaOptions(starts=starts, seed=args.seed,
                             **(QUICK_OPTIONS if args.quick else {}))
    except OutputPathError as exc:
        print(f"error: --out: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # a bad file or value names the field
        print(f"error: {exc}", file=sys.stderr)
        return 2

    # Algorithm 1: loop 1 (SDP (19)) and loop 2 (SOCP (24)) until the energy settles.
    solution = solve_sca(scenario, options, variant=args.variant)
    if not solution.ok and not args.quick:  # a diagnosis in one or two lines, exit status 1
        solution = explain_failure(solution, time_budget=DIAGNOSIS_SECONDS, search=False)
    info = solution.info
    print(f"{'outer':>5s} {'energy [J]':>12s} {'feasible':>8s}")
    for i, (energy, ok) in enumerate(zip(info.get("outer_energies", []),
                                         info.get("outer_feasible", []), strict=True),
                                     start=1):
        print(f"{i:5d} {energy:12.6f} {str(ok):>8s}")
    print(solution.summary())
    if not solution.ok:
        print(info["diagnosis"]["message"])
    print(f"start: {info.get('start')}  outer loops: {info.get('outer_iterations')}  "
          f"conic solves: {solution.iterations}  status: {solution.solver_status}")
    for i, row in enumerate(info.get("starts", [])):
        print(f"start {i}: {row['initial_trajectory']:>10s} {str(row['start']):>10s} "
              f"{row['status']:>8s} E {row['energy']:.6f} J feasible {row['feasible']}")
    if args.out:
        print(f"wrote {save_solution(solution, args.out)}")  # never replaces a result by a failure
        if not args.no_plot:
            base = os.path.splitext(args.out)[0]
            for path in plot_trajectories(scenario, {solution.method: solution},
                                          base + "_trajectory"):
                print(f"wrote {path}")
    return 0 if solution.feasible else 1


if __name__ == "__main__":
    sys.exit(main())
