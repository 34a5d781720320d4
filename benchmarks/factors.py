"""Study of the two parametrisations of X[n] = V V^H in the joint NLP.

"full": V any complex M x M matrix (2 M^2 real entries); "triangular": V lower triangular
with a real diagonal (M^2 entries, the complex Cholesky factor). For each N and seed, on
``Scenario.generate(seed, N=N)`` (K = M = 4), both solvers start from
:meth:`casadi_uav.joint.JointNLP.default_x0` on the straight line (one IPOPT solve each, no
fallback), and the study reports IPOPT iterations, solve time (s, median of ``--repeats``),
energy (J, problem (14)), the evaluator's verdict, and the relative energy difference
(E_triangular - E_full) / E_full. This is the measurement behind
:func:`casadi_uav.joint.factor.default_factor`.

Usage::

    python benchmarks/factors.py                          # N = 8, 32, 256; seeds 0-9
    python benchmarks/factors.py --N 8 --seeds 50 --repeats 3
    python benchmarks/factors.py --quick                  # N = 8, 2 seeds (smoke test)
    python benchmarks/factors.py --out results/factors    # writes factors.csv, factors.json

Exit status 0 when every solve succeeded (IPOPT success and evaluator-feasible), else 1.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

#: Relative energy difference reported as "a different local optimum".
SAME_OPTIMUM_TOL = 1e-6


def study(N: int, seeds: range, repeats: int) -> list[dict]:
    """Rows (one per seed) comparing the two factors at N slots."""
    from casadi_uav import Scenario
    from casadi_uav.joint import JointNLP
    from casadi_uav.joint.factor import FACTORS
    from casadi_uav.joint.key import NlpKey
    from casadi_uav.trajectories import straight_line

    solvers = {f: JointNLP(NlpKey.paper(4, 4, N, factor=f)) for f in FACTORS}
    rows = []
    for seed in seeds:
        scenario = Scenario.generate(seed, N=N)
        row: dict = {"N": N, "seed": seed}
        for name, nlp in solvers.items():
            x0 = nlp.default_x0(scenario, straight_line(scenario))
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                sol = nlp.run(scenario, x0)
                times.append(time.perf_counter() - t0)
            row[f"{name}_iterations"] = sol.iterations
            row[f"{name}_time"] = statistics.median(times)
            row[f"{name}_energy"] = float(sol.energy)
            # "success" = IPOPT converged and the evaluator finds the result feasible
            row[f"{name}_ok"] = sol.status == "success"
        row["rel_energy_difference"] = ((row["triangular_energy"] - row["full_energy"])
                                        / row["full_energy"])
        rows.append(row)
    return rows


def summarize(rows: list[dict]) -> list[dict]:
    """Per N: median/max iterations, median time and optimum differences of each factor."""
    out = []
    for N in sorted({r["N"] for r in rows}):
        sub = [r for r in rows if r["N"] == N]
        entry: dict = {"N": N, "seeds": len(sub)}
        for f in ("full", "triangular"):
            its = [r[f"{f}_iterations"] for r in sub]
            entry[f"{f}_iterations_median"] = statistics.median(its)
            entry[f"{f}_iterations_max"] = max(its)
            entry[f"{f}_time_median"] = statistics.median(r[f"{f}_time"] for r in sub)
            entry[f"{f}_ok"] = sum(r[f"{f}_ok"] for r in sub)
        diffs = [r["rel_energy_difference"] for r in sub]
        entry["triangular_higher"] = [r["seed"] for r in sub
                                      if r["rel_energy_difference"] > SAME_OPTIMUM_TOL]
        entry["triangular_lower"] = [r["seed"] for r in sub
                                     if r["rel_energy_difference"] < -SAME_OPTIMUM_TOL]
        entry["max_rel_energy_difference"] = max(diffs)
        entry["min_rel_energy_difference"] = min(diffs)
        out.append(entry)
    return out


def format_summary(summary: list[dict]) -> str:
    lines = [f"{'N':>4} {'seeds':>5} | {'full it med/max':>15} {'time':>9} | "
             f"{'tri it med/max':>14} {'time':>9} | tri higher (seeds) / lower (seeds)"]
    for s in summary:
        lines.append(
            f"{s['N']:4d} {s['seeds']:5d} | "
            f"{s['full_iterations_median']:>9}/{s['full_iterations_max']:<5} "
            f"{s['full_time_median'] * 1e3:7.1f}ms | "
            f"{s['triangular_iterations_median']:>8}/{s['triangular_iterations_max']:<5} "
            f"{s['triangular_time_median'] * 1e3:7.1f}ms | "
            f"{s['triangular_higher']} (max {s['max_rel_energy_difference']:+.1e}) / "
            f"{s['triangular_lower']} (min {s['min_rel_energy_difference']:+.1e})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--N", type=int, nargs="+", default=[8, 32, 256],
                        help="slot counts (default 8 32 256)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..seeds-1 (10)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="timed repeats per solve (median; default 1)")
    parser.add_argument("--quick", action="store_true", help="N = 8, 2 seeds")
    parser.add_argument("--out", default=None,
                        help="file stem: writes STEM.csv (rows) and STEM.json (rows+summary)")
    args = parser.parse_args(argv)
    Ns, n_seeds = ([8], 2) if args.quick else (args.N, args.seeds)
    if n_seeds < 1 or args.repeats < 1 or any(n < 1 for n in Ns):
        print("error: --N, --seeds and --repeats must be >= 1", file=sys.stderr)
        return 2
    rows = []
    for N in Ns:
        rows += study(N, range(n_seeds), args.repeats)
        print(f"N = {N} done", flush=True)
    summary = summarize(rows)
    print(format_summary(summary))
    if args.out:
        from casadi_uav.io import write_csv, write_json

        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        write_csv(args.out + ".csv", rows)
        write_json(args.out + ".json", {"rows": rows, "summary": summary})
        print(f"wrote {args.out}.csv, {args.out}.json")
    ok = all(r["full_ok"] and r["triangular_ok"] for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
