"""Joint NLP vs both SCA variants (Algorithm 1) on one scenario, through the method registry.

Usage::

    python examples/compare.py --seed 0 --out compare.csv
    python examples/compare.py --scenario-file scenario.json --quick --out compare.json

Every method of ``casadi_uav.METHODS`` is run the same way
(:func:`casadi_uav.comparison.compare_methods`) and judged by the same evaluator. Prints
energy, status, iterations and solve time per method;
``--out`` writes the table as CSV (``.csv``) or JSON (anything else). Exit 0 if every method
returned a feasible point, 1 if not, 2 on bad input. (``casadi-uav compare`` is the full
command, with figures.)
"""

from __future__ import annotations

import argparse
import sys

from casadi_uav import METHODS, Scenario, load_scenario
from casadi_uav.comparison import compare_methods
from casadi_uav.io import OutputPathError, check_output_file, write_csv, write_json

COMPARED = ("joint", "sca-paper", "sca-conservative")
#: SCA loop caps of --quick (smoke runs).
QUICK_SCA = {"max_outer": 2, "max_inner": 8}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--t-move", type=float, default=None, help="moving time t, s")
    parser.add_argument("--scenario-file", default=None, help="scenario JSON (overrides --seed)")
    parser.add_argument("--quick", action="store_true", help="few SCA iterations (smoke test)")
    parser.add_argument("--out", default=None, help="write the table (.csv or .json)")
    args = parser.parse_args(argv)
    try:
        scenario = (load_scenario(args.scenario_file) if args.scenario_file
                    else Scenario.generate(args.seed))
        if args.t_move is not None:
            scenario = scenario.replace(t_move=args.t_move)
        if args.out:
            check_output_file(args.out)  # an unwritable --out is found before any solving
    except OutputPathError as exc:
        print(f"error: --out: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    options = {name: QUICK_SCA for name in COMPARED if args.quick and name != "joint"}
    comparison = compare_methods(scenario, COMPARED, options)
    for r in comparison.rows:
        print(f"{METHODS[r['method']].label:>22s}: {r['status']:>8s}  E = {r['energy']:.6f} J  "
              f"viol = {r['max_violation']:.1e}  iterations {r['iterations']:4d}  "
              f"{r['solve_time']:.3f} s")
    for method, exc in comparison.errors.items():
        print(f"{method}: raised {type(exc).__name__}: {exc}", file=sys.stderr)
    if comparison.best is not None:
        print(f"lowest energy: {comparison.best} "
              f"({comparison.solutions[comparison.best].energy:.6f} J)")
    rows = comparison.rows
    if args.out:
        if args.out.endswith(".csv"):
            write_csv(args.out, rows)
        else:
            write_json(args.out, {"scenario_seed": scenario.extras.get("seed"), "rows": rows})
    return 0 if comparison.ok and all(r["feasible"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
