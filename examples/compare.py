"""Joint NLP (CasADi + IPOPT) vs both SCA variants (Algorithm 1) on one scenario.

Usage::

    python examples/compare.py --seed 0 --out compare.csv
    python examples/compare.py --scenario-file scenario.json --quick --out compare.json

Prints energy, feasibility, outer/inner iterations and wall time per method; ``--out`` writes
the table as CSV (``.csv``) or JSON (anything else). Exit 0 if every method returned a
feasible point, 1 if not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys

from casadi_uav.io import ScenarioFileError, load_or_generate, write_csv, write_json
from casadi_uav.sca import comparison_rows

COLUMNS = ("method", "status", "energy", "feasible", "max_violation", "outer_iterations",
           "inner_iterations", "start", "wall_time")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--t-move", type=float, default=None, help="moving time t, s")
    parser.add_argument("--scenario-file", default=None, help="scenario JSON (overrides --seed)")
    parser.add_argument("--quick", action="store_true", help="few SCA iterations (smoke test)")
    parser.add_argument("--out", default=None, help="write the table (.csv or .json)")
    args = parser.parse_args(argv)
    try:
        scenario = load_or_generate(args.scenario_file, args.seed, t_move=args.t_move)
    except (ScenarioFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = comparison_rows(scenario, quick=args.quick)
    print("  ".join(f"{c:>16s}" for c in COLUMNS))
    for row in rows:
        cells = []
        for c in COLUMNS:
            v = row.get(c, "")
            cells.append(f"{v:16.6g}" if isinstance(v, float) else f"{v!s:>16s}")
        print("  ".join(cells))
    if args.out:
        if args.out.endswith(".csv"):
            write_csv(args.out, rows)
        else:
            write_json(args.out, {"scenario_seed": scenario.extras.get("seed"), "rows": rows})
    return 0 if all(row.get("feasible") for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
