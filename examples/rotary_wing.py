"""What the paper's scenario costs with a rotary-wing UAV, and a mission of realistic size.

Usage::

    python examples/rotary_wing.py --out results/rotary_wing     # full study (README numbers)
    python examples/rotary_wing.py --quick --out /tmp/rw         # 1 seed, 1 realistic solve

Part 1, the paper's scenario (Section V parameters, ``Scenario.generate(seed)``), seeds 0-9:
every joint design (``joint``, ``joint-hd``, ``joint-hybrid``, 8 starts each) and both
benchmarks, with the paper's quadratic propulsion (12) and with the rotary-wing model of
Zeng, Xu and Zhang (IEEE TWC 2019, Table I; docs/formulation.md, section 7.4). Reported:
the split of the energy into hover, flights and WPT, the flight speeds, the path length, how
far from the devices the UAV hovers and charges, and what the trajectory planned with (12)
costs when flown by the rotary-wing UAV.

Part 2, a mission of realistic size (the preset ``Scenario.preset("realistic")``; every
number and its source is in docs/presets.md): devices over 200 m x 200 m, altitude 30 m, a
915 MHz link of 1 MHz bandwidth, the thermal noise of a 6 dB receiver, P_max = 10 W,
v_max = 20 m/s, flights of 10 s and 8 hover slots of 60 s. The demand R_k is swept; the
half-duplex design (``joint-hd``, multi-start) is solved on seeds 0-4, and both benchmark
trajectories are solved with the same design. One full-duplex solve shows what the
self-interference does at these signal levels.

Writes into ``--out`` (one result set, all files or none): ``rotary_wing.md`` (the tables),
``paper_rows.csv``, ``realistic_rows.csv`` (one row per solve, every number from the
evaluator), ``solutions/*.json`` (every solution of seed 0 in part 1 and every part-2
solution, each holding its scenario), ``scenarios/realistic_seed<s>_R<R_k in Gbit>Gbit.json`` (for
``casadi-uav solve --scenario-file``), and the figures ``rotary_power``,
``rotary_trajectories``, ``realistic_trajectories``, ``realistic_sweep`` (PNG + PDF).

Exit status: 0 when the study ran and its files were written (the tables give the status
of every solve; medians are over the solves with status "success" only), 2 on bad input.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from casadi_uav import METHODS, Scenario, evaluate
from casadi_uav.io import (
    OutputPathError,
    ResultSet,
    atomic_write_text,
    check_output_folder,
    save_scenario,
    save_solution,
    write_csv,
)
from casadi_uav.model import flight_lengths, rotary_wing_power
from casadi_uav.plotting import plot_trajectories, save_figure
from casadi_uav.presets import REALISTIC_AREA_HALF_WIDTH, REALISTIC_FIELDS
from casadi_uav.solution import Solution
from casadi_uav.trajectories import BENCHMARK2_HALF_SPAN, benchmark1

# ----------------------------------------------------------------------------- part 1
#: Propulsion models compared on the paper's scenario (docs/formulation.md, section 7.4).
PROPULSION_MODELS = ("quadratic", "rotary-wing")
#: Methods of part 1, in table order.
PAPER_METHODS = ("joint", "joint-hd", "joint-hybrid", "benchmark1", "benchmark2")
#: Seeds of part 1 (full run) and of the quick run.
PAPER_SEEDS = tuple(range(10))
QUICK_PAPER_SEEDS = (0,)
#: Methods of the quick run (the hybrid takes several IPOPT runs).
QUICK_PAPER_METHODS = ("joint", "joint-hd", "benchmark1", "benchmark2")
#: Starts of the methods with multi-start in part 1 (full run; the quick run uses 1). With
#: the rotary-wing model the NLP has local optima in which one flight is slower than V_max.
PAPER_STARTS = 8

# ----------------------------------------------------------------------------- part 2
#: Half side of the square the devices are drawn in, m (the preset's; devices over 200 m x
#: 200 m).
AREA_HALF_WIDTH = REALISTIC_AREA_HALF_WIDTH
#: Demands R_k of the sweep, bit (the same for every device).
REALISTIC_DEMANDS = (2.5e8, 5e8, 1e9, 1.25e9)
#: Seeds of part 2 (full run), its starts of the half-duplex NLP.
REALISTIC_SEEDS = tuple(range(5))
REALISTIC_STARTS = 4
#: Quick run: one seed, one demand, one start.
QUICK_REALISTIC = {"seeds": (0,), "demands": (1e9,), "starts": 1}
#: Demand of the full-duplex solve of part 2, bit.
FULL_DUPLEX_DEMAND = 2.5e8

#: A slot whose slot-average WPT power is below this fraction of P_max charges nothing here.
CHARGING_FRACTION = 1e-6


def realistic_scenario(seed: int, demand_bits: float) -> Scenario:
    """The mission of part 2: the preset ``"realistic"`` (docs/presets.md; the paper's
    K = M = 4, N = 8, kappa, beta, eta and Rician K-factors at a realistic scale, with the
    rotary-wing UAV of Zeng et al.) with R_k = ``demand_bits`` for every device.

    Parameters
    ----------
    seed : int
        Seed of the draw (devices, h, H_si).
    demand_bits : float
        R_k of every device, bit.

    Returns
    -------
    Scenario
    """
    return Scenario.preset("realistic", seed=seed, R=demand_bits)


def realistic_stem(seed: int, demand_bits: float) -> str:
    """File stem of a part-2 scenario, e.g. ``realistic_seed0_R1Gbit``."""
    return f"realistic_seed{seed}_R{demand_bits / 1e9:g}Gbit"


def benchmark2_scaled(scenario: Scenario, half_span: float) -> np.ndarray:
    """Benchmark 2's line (N evenly spaced points on y = 0) from -half_span to half_span, m.

    :func:`casadi_uav.trajectories.benchmark2` uses the paper's span of +-0.7778 m, made for
    its 2 m x 2 m area; part 2 scales it with the area (+-77.78 m).

    Returns
    -------
    ndarray, shape (N, 2), m
    """
    q = np.zeros((scenario.N, 2))
    if scenario.N > 1:
        q[:, 0] = np.linspace(-half_span, half_span, scenario.N)
    return q


# ----------------------------------------------------------------------------- records
def _nearest_device(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Horizontal distance from each hover point to its nearest device, m, shape (N,)."""
    return np.min(np.linalg.norm(q[:, None, :] - scenario.devices[None], axis=-1), axis=1)


def record(solution: Solution, **labels) -> dict:
    """One table row: the evaluator's energy split and the trajectory's geometry.

    Parameters
    ----------
    solution : Solution
    **labels
        Columns put first (part, seed, model, method, ...).

    Returns
    -------
    dict
        Energies in J (``flights`` = propulsion minus hover), speeds in m/s, lengths and
        distances in m; ``wpt_distance`` is the WPT-energy-weighted mean distance from the
        hover point to its nearest device (NaN without WPT).
    """
    sc, r = solution.scenario, solution.report
    nearest = _nearest_device(sc, solution.q)
    charging = r.wpt_power > CHARGING_FRACTION * sc.p_max
    weight = np.where(charging, r.wpt_power, 0.0)
    flights = r.propulsion_energy - r.hover_energy
    return {
        **labels,
        "status": solution.status,
        "solver_status": solution.solver_status,
        "energy": r.energy,
        "hover": r.hover_energy,
        "flights": flights,
        "wpt": r.wpt_energy,
        "wpt_over_flights": r.wpt_energy / flights if flights > 0 else math.nan,
        "max_violation": r.max_violation,
        "iterations": int(solution.iterations),
        "solve_time": float(solution.solve_time),
        "speed_min": float(np.min(r.speed)),
        "speed_median": float(np.median(r.speed)),
        "speed_max": float(np.max(r.speed)),
        "path_length": float(np.sum(flight_lengths(sc, solution.q))),
        "hover_distance": float(np.mean(nearest)),
        "wpt_distance": (float(np.sum(weight * nearest) / np.sum(weight))
                         if np.any(charging) else math.nan),
        "charging_slots": int(np.sum(charging)),
    }


def _as_evaluated(scenario: Scenario, planned: Solution) -> Solution:
    """``planned``'s decision (q, P, X) in ``scenario`` (another propulsion model), judged
    again by the evaluator (:meth:`Solution.replace`)."""
    return planned.replace(scenario=scenario, info={})


# ----------------------------------------------------------------------------- summaries
def _success(rows: Sequence[dict], **match) -> list[dict]:
    return [r for r in rows if r["status"] == "success"
            and all(r[k] == v for k, v in match.items())]


def _count(rows: Sequence[dict], **match) -> int:
    return sum(all(r[k] == v for k, v in match.items()) for r in rows)


def _fmt(x: float, digits: int) -> str:
    """``digits`` significant digits, without an exponent for values up to 10^6."""
    if abs(x) >= 10 ** digits and abs(x) < 1e6:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _stat(values: Sequence[float], digits: int = 4) -> str:
    """``median (min-max)`` of the finite values, or "-" when there are none."""
    v = np.array([x for x in values if math.isfinite(x)], float)
    if v.size == 0:
        return "-"
    med = _fmt(float(np.median(v)), digits)
    if v.size == 1 or float(np.min(v)) == float(np.max(v)):
        return med
    return f"{med} ({_fmt(float(np.min(v)), digits)}-{_fmt(float(np.max(v)), digits)})"


def paper_tables(rows: Sequence[dict]) -> str:
    """Markdown tables of part 1 (medians over the successful seeds, range in brackets)."""
    out = ["| propulsion | method | success | total (J) | hover (J) | flights (J) | WPT (J) |",
           "|---|---|---|---|---|---|---|"]
    keys = [(r["model"], r["method"]) for r in rows]
    for model, method in dict.fromkeys(keys):
        ok = _success(rows, model=model, method=method)
        out.append(f"| {model} | {method} | {len(ok)}/{_count(rows, model=model, method=method)}"
                   f" | {_stat([r['energy'] for r in ok], 6)} | {_stat([r['hover'] for r in ok])}"
                   f" | {_stat([r['flights'] for r in ok])} | {_stat([r['wpt'] for r in ok])} |")
    out += ["", "| propulsion | method | flight speeds (m/s): min / median / max | path (m) | "
            "hover point to nearest device (m) | WPT-weighted distance (m) | charging slots |",
            "|---|---|---|---|---|---|---|"]
    for model, method in dict.fromkeys(keys):
        ok = _success(rows, model=model, method=method)
        if not ok:
            continue
        out.append(f"| {model} | {method} | {_stat([r['speed_min'] for r in ok], 3)} / "
                   f"{_stat([r['speed_median'] for r in ok], 3)} / "
                   f"{_stat([r['speed_max'] for r in ok], 3)} | "
                   f"{_stat([r['path_length'] for r in ok], 3)} | "
                   f"{_stat([r['hover_distance'] for r in ok], 3)} | "
                   f"{_stat([r['wpt_distance'] for r in ok], 3)} | "
                   f"{_stat([r['charging_slots'] for r in ok], 2)} |")
    return "\n".join(out) + "\n"


def realistic_tables(rows: Sequence[dict]) -> str:
    """Markdown table of part 2: per demand and trajectory, medians over successful seeds."""
    out = ["| R_k (Gbit) | trajectory | success | total (kJ) | flights above the floor (J) | "
           "WPT (J) | WPT / flights | flight speeds (m/s): min / max | hover point to nearest "
           "device (m) | WPT-weighted distance (m) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    keys = [(r["R"], r["trajectory"]) for r in rows]
    for demand, trajectory in dict.fromkeys(keys):
        every = [r for r in rows if r["R"] == demand and r["trajectory"] == trajectory]
        ok = _success(every)
        out.append(
            f"| {demand / 1e9:g} | {trajectory} | {len(ok)}/{len(every)} | "
            f"{_stat([r['energy'] / 1e3 for r in ok], 5)} | "
            f"{_stat([r['flights_extra'] for r in ok], 3)} | "
            f"{_stat([r['wpt'] for r in ok], 3)} | "
            f"{_stat([100 * r['wpt_over_flights'] for r in ok], 2)} % | "
            f"{_stat([r['speed_min'] for r in ok], 3)} / {_stat([r['speed_max'] for r in ok], 3)}"
            f" | {_stat([r['hover_distance'] for r in ok], 3)}"
            f" | {_stat([r['wpt_distance'] for r in ok], 3)} |")
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- figures
def power_figure(scenario: Scenario, v_max_values: dict[str, float]) -> Figure:
    """P(V) of the rotary-wing model with the hover power, its minimum and the speed limits."""
    speeds = np.linspace(0.0, 30.0, 601)
    power = rotary_wing_power(scenario.propulsion, speeds)
    best = int(np.argmin(power))
    fig = Figure(figsize=(6.0, 3.8))
    ax = fig.subplots()
    ax.plot(speeds, power, color="black", lw=1.8, label="P(V), Zeng et al., Table I")
    ax.axhline(power[0], color="grey", ls=":", lw=1)
    ax.annotate(f"hover P(0) = {power[0]:.1f} W", (0.5, power[0] + 2), fontsize=8)
    ax.plot(speeds[best], power[best], "o", color="tab:red",
            label=f"minimum {power[best]:.1f} W at {speeds[best]:.1f} m/s")
    for (name, v), style in zip(v_max_values.items(), ("--", "-."), strict=False):
        ax.axvline(v, color="tab:blue", ls=style, lw=1, label=f"{name}: V_max = {v:g} m/s")
    ax.set_xlabel("speed V (m/s)")
    ax.set_ylabel("propulsion power (W)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _median_range(rows: Sequence[dict], key: str, scale: float = 1.0
                  ) -> tuple[list[float], list[float], list[list[float]]]:
    """Per demand R_k (Gbit): median of ``key`` / scale over the rows, and its range."""
    xs, med, err = [], [], [[], []]
    for demand in sorted({r["R"] for r in rows}):
        v = np.array([r[key] / scale for r in rows if r["R"] == demand], float)
        v = v[np.isfinite(v)]
        if v.size:
            m = float(np.median(v))
            xs.append(demand / 1e9)
            med.append(m)
            err[0].append(m - float(v.min()))
            err[1].append(float(v.max()) - m)
    return xs, med, err


def sweep_figure(rows: Sequence[dict]) -> Figure:
    """Part 2 against R_k (successful solves): the energies above the flight floor and the
    WPT energy; how close to the devices the optimised UAV hovers and charges."""
    fig = Figure(figsize=(9.6, 3.9))
    ax_e, ax_d = fig.subplots(1, 2)
    for trajectory, color in (("optimised", "tab:purple"), ("benchmark 1", "tab:green"),
                              ("benchmark 2", "tab:orange")):
        ok = _success(rows, trajectory=trajectory)
        for key, style, label in (("flights_extra", "-", "flights above the floor"),
                                  ("wpt", "--", "WPT")):
            xs, med, err = _median_range(ok, key, 1e3)
            if xs:
                ax_e.errorbar(xs, med, yerr=err, fmt=style + "o", color=color, ms=4,
                              capsize=3, label=f"{trajectory}: {label}")
        if trajectory == "optimised":
            for key, style, label in (("hover_distance", "-", "all hover points"),
                                      ("wpt_distance", "--", "WPT-weighted")):
                xs, med, err = _median_range(ok, key)
                ax_d.errorbar(xs, med, yerr=err, fmt=style + "o", color=color, ms=4,
                              capsize=3, label=label)
    ax_e.set_xlabel("demand R_k (Gbit)")
    ax_e.set_ylabel("energy (kJ)")
    ax_e.set_yscale("log")
    ax_e.grid(True, alpha=0.3)
    ax_e.legend(fontsize=7)
    ax_e.set_title("median (range) over the successful seeds", fontsize=9)
    ax_d.set_xlabel("demand R_k (Gbit)")
    ax_d.set_ylabel("horizontal distance to the nearest device (m)")
    ax_d.grid(True, alpha=0.3)
    ax_d.legend(fontsize=7)
    ax_d.set_title("where the optimised UAV hovers", fontsize=9)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- the study
def _log(text: str) -> None:
    print(text, flush=True)


def run_paper(seeds: Sequence[int], methods: Sequence[str], starts: int
              ) -> tuple[list[dict], dict]:
    """Part 1: every method on both propulsion models (``starts`` starts for the methods
    with multi-start); returns the rows and the first seed's solutions."""
    rows, kept = [], {}
    for seed in seeds:
        planned = None
        for model in PROPULSION_MODELS:
            scenario = Scenario.generate(seed, propulsion={"model": model})
            for method in methods:
                start = time.perf_counter()
                many = METHODS[method].multi_start
                sol = METHODS[method].run(scenario, {"starts": starts} if many else None)
                rows.append(record(sol, part="paper", seed=seed, model=model, method=method,
                                   starts=starts if many else 1))
                _log(f"paper seed {seed} {model:11s} {method:12s} {sol.status:8s} "
                     f"E = {sol.energy:.6g} J ({time.perf_counter() - start:.1f} s)")
                if seed == seeds[0]:
                    kept[f"paper_{model}_{method}"] = sol
                if model == "quadratic" and method == "joint":
                    planned = sol
            if model == "rotary-wing" and planned is not None:
                flown = _as_evaluated(scenario, planned)
                rows.append(record(flown, part="paper", seed=seed, model=model,
                                   method="joint planned with (12)", starts=starts))
    return rows, kept


def run_realistic(seeds: Sequence[int], demands: Sequence[float], starts: int,
                  benchmarks: bool, full_duplex: bool) -> tuple[list[dict], dict, dict]:
    """Part 2: the half-duplex NLP and the benchmark trajectories over seeds and demands.

    Returns rows, solutions by file stem and scenarios by file stem.
    """
    hd = METHODS["joint-hd"]
    rows, solutions, scenarios = [], {}, {}
    for seed in seeds:
        for demand in demands:
            scenario = realistic_scenario(seed, demand)
            stem = realistic_stem(seed, demand)
            scenarios[stem] = scenario
            trajectories = [("optimised", None)]
            if benchmarks:
                trajectories += [("benchmark 1", benchmark1(scenario)),
                                 ("benchmark 2", benchmark2_scaled(
                                     scenario, BENCHMARK2_HALF_SPAN * AREA_HALF_WIDTH))]
            for name, q in trajectories:
                start = time.perf_counter()
                if q is None:
                    sol = hd.run(scenario, {"starts": starts})
                else:
                    sol = hd.solve_fixed(scenario, q, hd.options())
                row = record(sol, part="realistic", seed=seed, R=demand, trajectory=name,
                             method="joint-hd", starts=starts if q is None else 1)
                row["flights_extra"] = row["flights"] - flight_floor(scenario)
                rows.append(row)
                solutions[f"{stem}_{name.replace(' ', '')}"] = sol
                _log(f"realistic seed {seed} R {demand:.3g} {name:11s} {sol.status:8s} "
                     f"E = {sol.energy:.6g} J, flights {row['flights']:.5g} J, WPT "
                     f"{row['wpt']:.4g} J ({time.perf_counter() - start:.1f} s)")
    if full_duplex:
        scenario = realistic_scenario(seeds[0], FULL_DUPLEX_DEMAND)
        start = time.perf_counter()
        sol = METHODS["joint"].run(scenario)
        row = record(sol, part="realistic", seed=seeds[0], R=FULL_DUPLEX_DEMAND,
                     trajectory="optimised, full duplex", method="joint", starts=1)
        row["flights_extra"] = row["flights"] - flight_floor(scenario)
        rows.append(row)
        solutions[f"{realistic_stem(seeds[0], FULL_DUPLEX_DEMAND)}_fullduplex"] = sol
        _log(f"realistic full duplex seed {seeds[0]} R {FULL_DUPLEX_DEMAND:.3g} "
             f"{sol.status} ({sol.solver_status}) ({time.perf_counter() - start:.1f} s)")
    return rows, solutions, scenarios


def flight_floor(scenario: Scenario) -> float:
    """Least energy of the N + 1 flights, (N + 1) t min_V P(V) over 0 <= V <= v_max, J."""
    speeds = np.linspace(0.0, scenario.v_max, 20001)
    return (scenario.N + 1) * scenario.t_move * float(
        np.min(rotary_wing_power(scenario.propulsion, speeds)))


def self_interference_note(seed: int) -> str:
    """SINR of the simultaneous part with the beam at P_max (spread over the antennas) vs the
    silent UAV, at the same device power, in the realistic mission (model.evaluate)."""
    scenario = realistic_scenario(seed, FULL_DUPLEX_DEMAND)
    N, K, M = scenario.N, scenario.K, scenario.M
    q = np.repeat(scenario.devices[:1], N, axis=0)  # above device 1
    P = np.full((N, K), 1e-5)
    X = np.repeat((scenario.p_max / ((1 + scenario.kappa) * M) * np.eye(M))[None], N, axis=0)
    beam_on = evaluate(scenario, q, P, X.astype(complex))
    silent = evaluate(scenario, q, P, np.zeros((N, M, M), complex), alpha=np.zeros(N))
    on, off = np.median(beam_on.sinr[:, 0]), np.median(silent.sinr_silent[:, 0])
    return (f"device 1, UAV above it, P_1 = 10 uW: SINR with the beam on (P_max) {on:.3g}, "
            f"silent UAV {off:.3g} (medians over the {N} slots, seed {seed})")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("results", "rotary_wing"),
                        help="output folder (default results/rotary_wing)")
    parser.add_argument("--quick", action="store_true",
                        help="seed 0 only, no hybrid, one realistic solve (tests)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the study; return the exit status (0 written, 2 bad --out)."""
    args = parse_args(argv)
    try:
        check_output_folder(args.out, ("solutions", "scenarios"))
    except OutputPathError as exc:
        print(f"error: --out: {exc}", file=sys.stderr)
        return 2
    began = time.perf_counter()
    if args.quick:
        seeds, methods, starts = QUICK_PAPER_SEEDS, QUICK_PAPER_METHODS, 1
        real = QUICK_REALISTIC
        benchmarks = full_duplex = False
    else:
        seeds, methods, starts = PAPER_SEEDS, PAPER_METHODS, PAPER_STARTS
        real = {"seeds": REALISTIC_SEEDS, "demands": REALISTIC_DEMANDS,
                "starts": REALISTIC_STARTS}
        benchmarks = full_duplex = True

    paper_rows, paper_solutions = run_paper(seeds, methods, starts)
    real_rows, real_solutions, real_scenarios = run_realistic(
        real["seeds"], real["demands"], real["starts"], benchmarks, full_duplex)
    note = self_interference_note(real["seeds"][0])
    wall = time.perf_counter() - began

    demands = sorted(real["demands"])
    ends = (demands[0], demands[-1])

    def optimised(seed: int, demand: float) -> Solution:
        return real_solutions[f"{realistic_stem(seed, demand)}_optimised"]

    # The figure shows the first seed solved with "success" at the smallest and largest R_k.
    first = next((s for s in real["seeds"] if all(optimised(s, d).status == "success"
                                                  for d in ends)), real["seeds"][0])
    shown = {f"R_k = {d / 1e9:g} Gbit": optimised(first, d) for d in ends}
    text = ("# Rotary-wing UAV (examples/rotary_wing.py)\n\n"
            f"Part 1: the paper's scenario, seeds {list(seeds)}, {starts} start(s) for the "
            "joint designs.\n\n" + paper_tables(paper_rows)
            + f"\nPart 2: realistic mission, seeds {list(real['seeds'])}, joint-hd with "
            f"{real['starts']} start(s); flight floor (N + 1) t min P(V) = "
            f"{flight_floor(realistic_scenario(first, demands[0])) / 1e3:.5g} kJ, hover "
            f"P(0) T = {real_rows[0]['hover'] / 1e3:.5g} kJ; figures: seed {first}.\n\n"
            + realistic_tables(real_rows)
            + f"\nSelf-interference: {note}.\n\nWall time {wall:.0f} s.\n")
    with ResultSet(args.out) as files:
        out = args.out
        atomic_write_text(os.path.join(out, "rotary_wing.md"), text, into=files)
        write_csv(os.path.join(out, "paper_rows.csv"), paper_rows, into=files)
        write_csv(os.path.join(out, "realistic_rows.csv"), real_rows, into=files)
        for name, sol in {**paper_solutions, **real_solutions}.items():
            save_solution(sol, os.path.join(out, "solutions", f"{name}.json"), into=files)
        for name, scenario in real_scenarios.items():
            save_scenario(scenario, os.path.join(out, "scenarios", f"{name}.json"), into=files)
        rotary = paper_solutions["paper_rotary-wing_joint"]
        save_figure(power_figure(rotary.scenario, {"paper": rotary.scenario.v_max,
                                                   "part 2": REALISTIC_FIELDS["v_max"]}),
                    os.path.join(out, "rotary_power"), into=files)
        plot_trajectories(rotary.scenario,
                          {"joint, quadratic (12)": paper_solutions["paper_quadratic_joint"],
                           "joint, rotary-wing": rotary},
                          os.path.join(out, "rotary_trajectories"), into=files,
                          title=f"paper scenario, seed {seeds[0]}: joint NLP, two "
                                "propulsion models")
        plot_trajectories(next(iter(shown.values())).scenario, shown,
                          os.path.join(out, "realistic_trajectories"), into=files,
                          title=f"realistic mission, seed {first}: joint-hd")
        save_figure(sweep_figure(real_rows), os.path.join(out, "realistic_sweep"), into=files)
    print(text)
    print(f"wrote {len(files.written)} files in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
