"""Quality study of the joint NLP at paper size: single start vs 16 starts vs SCA.

For each seed, on ``Scenario.generate(seed)`` (K = M = 4, N = 8, t = 1 s):

* ``single``: :func:`casadi_uav.joint.solve_joint` with its default start (one start);
* ``best``: the best of ``starts`` starts (the default start plus ``starts - 1`` random
  trajectories, ``solve_joint(scenario, starts=..., seed=seed)``);
* ``sca``: the paper's SCA (Algorithm 1, :func:`casadi_uav.sca.solve_sca`, variant "paper")
  run to convergence.

Energies are the evaluator's (problem (14), J) of feasible results only (evaluate at 1e-6).
Targets: ``(E_single - E_best) / E_best <= GAP_TOL`` on at least ``MIN_CLOSE`` of 50 draws,
and ``E_single <= E_sca (1 + SCA_TOL)`` on every draw where the SCA is feasible.

Usage::

    python benchmarks/quality.py                       # seeds 0-49, 16 starts
    python benchmarks/quality.py --quick               # 3 seeds, 4 starts (smoke test)
    python benchmarks/quality.py --out results/quality  # writes quality.csv and quality.json

Exit status 0 when the targets hold (the quick mode checks them on its own seeds).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

#: Relative energy gap single start vs best of many starts counted as "same optimum".
GAP_TOL = 1e-4
#: Relative tolerance of "never above the SCA's energy".
SCA_TOL = 1e-6
#: Draws (of 50) that must be within GAP_TOL of the multi-start best.
MIN_CLOSE_FRACTION = 48 / 50


def study_seed(seed: int, starts: int) -> dict:
    """One row of the study: energies (J), statuses, iterations and times (s) for one seed."""
    from casadi_uav import Scenario
    from casadi_uav.joint import solve_joint
    from casadi_uav.sca import solve_sca

    scenario = Scenario.generate(seed)
    t0 = time.perf_counter()
    single = solve_joint(scenario)
    t_single = time.perf_counter() - t0
    t0 = time.perf_counter()
    best = solve_joint(scenario, starts=starts, seed=seed)
    t_best = time.perf_counter() - t0
    t0 = time.perf_counter()
    sca = solve_sca(scenario, variant="paper")
    t_sca = time.perf_counter() - t0

    def energy(sol) -> float:
        return float(sol.energy) if sol.ok else math.inf

    e_single, e_best, e_sca = energy(single), energy(best), energy(sca)
    gap = (e_single - e_best) / e_best if math.isfinite(e_best) else math.nan
    vs_sca = (e_single - e_sca) / e_sca if math.isfinite(e_sca) else math.nan
    return {
        "seed": seed, "single_energy": e_single, "best_energy": e_best, "sca_energy": e_sca,
        "gap_to_best": gap, "rel_to_sca": vs_sca,
        "single_status": single.status, "best_status": best.status, "sca_status": sca.status,
        "single_iterations": single.iterations, "best_start": best.info.get("start"),
        "single_max_violation": float(single.max_violation),
        "single_time": t_single, "best_time": t_best, "sca_time": t_sca,
    }


def summarize(rows: list[dict]) -> dict:
    """Counts of the two targets over the rows."""
    n = len(rows)
    close = sum(1 for r in rows if r["gap_to_best"] <= GAP_TOL)
    sca_rows = [r for r in rows if math.isfinite(r["sca_energy"])]
    above_sca = [r["seed"] for r in sca_rows if r["rel_to_sca"] > SCA_TOL]
    success = sum(1 for r in rows if r["single_status"] == "success")
    return {
        "seeds": n, "single_success": success,
        "within_gap_of_best": close, "required_within_gap": math.ceil(MIN_CLOSE_FRACTION * n),
        "sca_feasible": len(sca_rows), "seeds_above_sca": above_sca,
        "max_violation": max((r["single_max_violation"] for r in rows), default=0.0),
        "targets_met": (close >= math.ceil(MIN_CLOSE_FRACTION * n) and not above_sca
                        and success == n),
    }


def format_table(rows: list[dict], summary: dict) -> str:
    """Plain-text table of the study and its summary."""
    lines = [f"{'seed':>4} {'single J':>12} {'best J':>12} {'SCA J':>12} {'gap':>9} "
             f"{'vs SCA':>9} {'iters':>5} {'t single':>8} {'t SCA':>7}  best start"]
    for r in rows:
        lines.append(f"{r['seed']:4d} {r['single_energy']:12.6f} {r['best_energy']:12.6f} "
                     f"{r['sca_energy']:12.6f} {r['gap_to_best']:9.1e} {r['rel_to_sca']:9.1e} "
                     f"{r['single_iterations']:5d} {r['single_time']:8.3f} {r['sca_time']:7.2f}"
                     f"  {r['best_start']}")
    s = summary
    lines.append(f"single start IPOPT success {s['single_success']}/{s['seeds']}; within "
                 f"{GAP_TOL:g} of the best of many starts on {s['within_gap_of_best']}/"
                 f"{s['seeds']} (required {s['required_within_gap']}); above the SCA by more "
                 f"than {SCA_TOL:g} on seeds {s['seeds_above_sca']} (SCA feasible on "
                 f"{s['sca_feasible']}); max violation {s['max_violation']:.1e}; targets "
                 f"{'met' if s['targets_met'] else 'MISSED'}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="seeds 0..seeds-1 (default 50)")
    parser.add_argument("--starts", type=int, default=16, help="starts of the best (16)")
    parser.add_argument("--quick", action="store_true", help="3 seeds, 4 starts")
    parser.add_argument("--out", default=None,
                        help="file stem: writes STEM.csv (table) and STEM.json (rows+summary)")
    args = parser.parse_args(argv)
    n_seeds, starts = (3, 4) if args.quick else (args.seeds, args.starts)
    if n_seeds < 1 or starts < 1:
        print("error: --seeds and --starts must be >= 1", file=sys.stderr)
        return 2
    rows = []
    for seed in range(n_seeds):
        rows.append(study_seed(seed, starts))
        print(f"seed {seed} done: gap {rows[-1]['gap_to_best']:.1e}, vs SCA "
              f"{rows[-1]['rel_to_sca']:.1e}", flush=True)
    summary = summarize(rows)
    summary["starts"] = starts
    print(format_table(rows, summary))
    if args.out:
        from casadi_uav.io import write_csv, write_json

        folder = os.path.dirname(os.path.abspath(args.out))
        os.makedirs(folder, exist_ok=True)
        write_csv(args.out + ".csv", rows)
        write_json(args.out + ".json", {"rows": rows, "summary": summary})
        print(f"wrote {args.out}.csv, {args.out}.json")
    return 0 if summary["targets_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
