"""Regenerate Figs. 1-3 of the paper and the comparison table (on our own channel draw).

Usage::

    python examples/reproduce_paper.py                 # full: N = 8, 11 moving times
    python examples/reproduce_paper.py --quick         # small: N = 4, 3 moving times, SCA caps
    python examples/reproduce_paper.py --out results --seed 0

Writes under ``--out`` (default ``results/``):

* ``fig1_trajectories.png/pdf``  trajectories at t = 1 s (joint NLP, SCA, benchmarks 1 and 2);
* ``fig2_energy_vs_t.png/pdf``   energy vs moving time t, benchmark crossing annotated;
* ``fig3_convergence.png/pdf``   SCA energy per complete outer loop, joint NLP as reference;
* ``energy_breakdown.png/pdf``, ``slots_<method>.png/pdf``;
* ``comparison.csv``, ``comparison.md``  (t = 1 s table), ``sweep.csv``, ``sweep.json``,
  ``solutions/<method>.json``.

The paper's figures use its own (unpublished) channel draw; ours is ``Scenario.generate(seed)``
with the Section V parameters, so the numbers differ; the shapes are what is compared
(README, "Paper's claims next to what we measure").
"""

from __future__ import annotations

import argparse
import os
import sys

from casadi_uav import METHODS, Scenario, save_solution
from casadi_uav.io import OutputPathError, atomic_write_text, check_output_folder, write_csv
from casadi_uav.plotting import (
    plot_convergence,
    plot_energy_breakdown,
    plot_energy_vs_t,
    plot_slots,
    plot_trajectories,
)
from casadi_uav.records import DEFAULT_METHODS, solution_record
from casadi_uav.sweep import (
    DEFAULT_T_VALUES,
    FIG3_METHOD,
    FIG3_REFERENCE,
    crossing_points,
    sweep_t,
)

#: Moving time of Fig. 1 and the comparison table, s (the paper gives none).
FIG1_T_MOVE = 1.0
#: Quick mode (tests): fewer slots, three moving times, capped SCA loops.
QUICK_N = 4
QUICK_T_VALUES = (0.5, 1.0, 2.0)
QUICK_SCA_OPTIONS = {"max_outer": 3, "max_inner": 5}
#: At most this many moving times are drawn in Fig. 3 (readability).
FIG3_MAX_CURVES = 4


def _markdown_table(rows: list[dict]) -> str:
    head = "| method | status | energy (J) | propulsion (J) | WPT (J) | max violation | " \
           "solve time (s) |\n|---|---|---|---|---|---|---|\n"
    body = "".join(
        f"| {r['method']} | {r['status']} | {r['energy']:.5g} | {r['propulsion_energy']:.4g} "
        f"| {r['wpt_energy']:.4g} | {r['max_violation']:.1e} | {r['solve_time']:.3g} |\n"
        for r in rows)
    return head + body


def _fig3_subset(t_values: list[float]) -> list[float]:
    if len(t_values) <= FIG3_MAX_CURVES:
        return list(t_values)
    idx = [round(i * (len(t_values) - 1) / (FIG3_MAX_CURVES - 1)) for i in
           range(FIG3_MAX_CURVES)]
    return [t_values[i] for i in idx]


def main(argv: list[str] | None = None) -> int:
    """Run the reproduction; return 0 if every figure was drawn, 1 otherwise."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results", help="output folder (default results)")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--quick", action="store_true", help="small, fast run (tests)")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    args = parser.parse_args(argv)

    n_slots = QUICK_N if args.quick else 8
    t_values = QUICK_T_VALUES if args.quick else DEFAULT_T_VALUES
    sca = dict(QUICK_SCA_OPTIONS) if args.quick else {}
    options = {"sca-paper": sca}
    out = args.out
    try:
        check_output_folder(out)  # an unwritable --out is found before any solving
    except OutputPathError as exc:
        print(f"error: --out: {exc}", file=sys.stderr)
        return 2
    scenario = Scenario.generate(args.seed, N=n_slots, t_move=FIG1_T_MOVE)
    print(f"scenario: {scenario!r}")

    # Fig. 1 + comparison table at t = 1 s: the four methods of Fig. 2, from the registry
    solutions, rows = {}, []
    for name in DEFAULT_METHODS:
        try:
            sol = METHODS[name].run(scenario, options.get(name))
        except Exception as exc:  # keep going: report which method is missing
            print(f"{name}: raised {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        print(sol.summary())
        solutions[name] = sol
        rows.append(solution_record(sol, t_move=FIG1_T_MOVE))
        save_solution(sol, os.path.join(out, "solutions", f"{name}.json"))
    write_csv(os.path.join(out, "comparison.csv"), rows)
    atomic_write_text(os.path.join(out, "comparison.md"), _markdown_table(rows))
    plot_trajectories(scenario, solutions, os.path.join(out, "fig1_trajectories"))
    plot_energy_breakdown(solutions, os.path.join(out, "energy_breakdown"))
    for name, sol in solutions.items():
        plot_slots(sol, os.path.join(out, f"slots_{name}"))

    # Fig. 2 + Fig. 3: sweep over t (joint NLP warm-started along the sweep)
    result = sweep_t(scenario, t_values, DEFAULT_METHODS, options=options,
                     progress=not args.no_progress)
    result.save(out)
    plot_energy_vs_t(result, os.path.join(out, "fig2_energy_vs_t"))
    t1, e1 = result.energies("benchmark1")
    _, e2 = result.energies("benchmark2")
    crossings = crossing_points(t1, e1, e2)
    print("benchmark 1 / benchmark 2 cross at t =",
          ", ".join(f"{t:.3f} s" for t in crossings) if crossings else "none in range")
    hist = result.histories.get(FIG3_METHOD, {})
    shown = {t: hist[t] for t in _fig3_subset(sorted(hist))}
    joint = {r["t_move"]: r["energy"] for r in result.rows
             if r["method"] == FIG3_REFERENCE and r["feasible"]}
    if shown:
        plot_convergence(shown, joint, os.path.join(out, "fig3_convergence"))
        for t, energies in sorted(hist.items()):
            print(f"SCA t = {t:.3g} s: {len(energies)} complete outer loops, final "
                  f"{energies[-1]:.5g} J (joint {joint.get(t, float('nan')):.5g} J)")
    else:
        print("no SCA history: Fig. 3 not drawn", file=sys.stderr)
    for r in result.rows:
        print(f"t = {r['t_move']:<5.3g} {r['method']:>12s} {r['status']:>10s} "
              f"E = {r['energy']:.5g} J")
    complete = len(solutions) == len(DEFAULT_METHODS) and bool(shown)
    print(f"wrote {out}")
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
