"""Joint NLP vs both SCA variants (Algorithm 1) on one scenario, through the method registry.

Usage::

    python examples/compare.py --seed 0 --out compare.csv
    python examples/compare.py --scenario-file scenario.json --quick --out compare.json

Every method of ``casadi_uav.METHODS`` is run the same way (``method.run(scenario, options)``)
and judged by the same evaluator. Prints energy, status, iterations and wall time per method;
``--out`` writes the table as CSV (``.csv``) or JSON (anything else). Exit 0 if every method
returned a feasible point, 1 if not, 2 on bad input. (``casadi-uav compare`` is the full
command, with figures.)
"""

from __future__ import annotations

import argparse
import sys
import time

from casadi_uav import METHODS, Scenario, load_scenario
from casadi_uav.io import OutputPathError, check_output_file, write_csv, write_json
from casadi_uav.sweep import solution_record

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

    rows = []
    for name in COMPARED:
        method = METHODS[name]
        options = QUICK_SCA if (args.quick and not name == "joint") else None
        start = time.perf_counter()
        sol = method.run(scenario, options)
        rows.append(solution_record(sol, wall_time=time.perf_counter() - start))
        print(f"{method.label:>22s}: {sol.status:>8s}  E = {sol.energy:.6f} J  "
              f"viol = {sol.max_violation:.1e}  iterations {sol.iterations:4d}  "
              f"{rows[-1]['wall_time']:.3f} s")
    best = min((r for r in rows if r["feasible"]), key=lambda r: r["energy"], default=None)
    if best is not None:
        print(f"lowest energy: {best['method']} ({best['energy']:.6f} J)")
    if args.out:
        if args.out.endswith(".csv"):
            write_csv(args.out, rows)
        else:
            write_json(args.out, {"scenario_seed": scenario.extras.get("seed"), "rows": rows})
    return 0 if all(r["feasible"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
