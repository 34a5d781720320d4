"""Real missions: hover and flight durations as decisions, against demand (issue 27, item 6).

Usage::

    python examples/real_mission.py --out results/real_mission          # full study (README)
    python examples/real_mission.py --quick --out /tmp/rm               # 1 seed, 2 demands
    python examples/real_mission.py --battery-wh 15 --out /tmp/rm_bat   # with a battery

The mission is the preset ``Scenario.preset("realistic", seed=s, R=R_k)`` (docs/presets.md;
rotary-wing UAV of Zeng et al., 200 m x 200 m, 915 MHz, 1 MHz, K = M = 4, N = 8, fixed slots
of 60 s and flights of 10 s). For every seed and demand R_k (the same for every device):

* ``joint-hd fixed``: the half-duplex NLP on the paper's time grid (``durations="fixed"``);
* ``joint-hd free``: the same NLP with the hover and flight durations as decisions
  (``durations="free"``, mission time <= T_max, default T + (N + 1) t = 570 s);
* ``benchmark-fhc``: fly-hover-communicate (casadi_uav/fhc.py), free durations;
* ``benchmark1`` / ``benchmark2``: the paper's benchmark trajectories (benchmark 2's line
  scaled with the area, +-77.78 m) with P and X optimised by the half-duplex design on the
  fixed grid (the full-duplex design of ``METHODS["benchmark1"]`` does not reach these
  demands: the self-interference; examples/rotary_wing.py).

Channel variants: ``per-slot`` (the preset: each slot keeps its own fading draw, whatever its
length; docs/formulation.md, section 7.5) and, with ``--median-channel``, ``median``: every
slot is given the channel h and H_si of the slot whose zero forcing is median-conditioned
(smallest singular value of h[n], the lower median of the N slots), so a free solution cannot
gain by putting its long upload into the best-drawn slot. The median variant runs the three
methods with free or fixed durations of the NLP and benchmark-fhc.

Every energy is the evaluator's (``solution.energy``, ``solution.report``); every row gives
the solution's status (success / feasible / failed / infeasible). Medians in the tables and
figures are over the solves with status "success". "T_max binds": a free-duration mission
time within 1e-6 (relative) of T_max; "battery binds": energy within 1e-6 of the capacity
("over the battery": above it, so the solve is not feasible).

Writes into ``--out`` (all files or none): ``real_mission.md`` (the tables),
``results.json`` (settings and one row per solve), ``rows.csv``, ``solutions/<stem>.json``
(every solution, each holding its scenario), ``scenarios/<stem>.json`` (for
``casadi-uav solve --scenario-file``), and the figures ``energy_vs_demand``,
``mission_time_vs_demand``, ``trajectories`` (seed 0 or the first seed, 1 Gbit or the
largest demand, free vs fixed, hover seconds as circle areas), ``energy_split`` (PNG + PDF).

Exit status: 0 when the study ran and its files were written (the tables give the status of
every solve), 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Sequence

import casadi
import numpy as np
from matplotlib.figure import Figure

from casadi_uav import METHODS, Scenario
from casadi_uav.io import (
    OutputPathError,
    ResultSet,
    atomic_write_text,
    check_output_folder,
    save_scenario,
    save_solution,
    write_csv,
)
from casadi_uav.plotting import save_figure
from casadi_uav.presets import REALISTIC_AREA_HALF_WIDTH
from casadi_uav.solution import Solution
from casadi_uav.trajectories import BENCHMARK2_HALF_SPAN, benchmark1

#: Demands R_k of the study, bit.
DEMANDS = (2.5e8, 5e8, 1e9, 1.25e9)
#: Seeds of the full study.
SEEDS = tuple(range(5))
#: Quick run (tests): one seed, two demands.
QUICK = {"seeds": (0,), "demands": (2.5e8, 1e9)}
#: Methods, in table order.
METHOD_NAMES = ("joint-hd fixed", "joint-hd free", "benchmark-fhc", "benchmark1", "benchmark2")
#: Methods of the median-channel variant.
MEDIAN_METHODS = ("joint-hd fixed", "joint-hd free", "benchmark-fhc")
#: Methods whose durations are free.
FREE_METHODS = ("joint-hd free", "benchmark-fhc")
#: Relative closeness of a binding cap (T_max, battery).
BINDS_REL = 1e-6
#: Demand and seed of the trajectory figure (the first seed, the largest demand if absent).
SHOWN_DEMAND = 1e9


def scenario_for(seed: int, demand: float, durations: str, channel: str,
                 battery_wh: float | None) -> Scenario:
    """The realistic preset with R_k = ``demand``; ``channel`` "median" copies the
    median-conditioned slot's h and H_si into every slot."""
    sc = Scenario.preset("realistic", seed=seed, R=demand)
    changes: dict = {"durations": durations}
    if battery_wh is not None:
        changes["battery_wh"] = battery_wh
    if channel == "median":
        n = median_slot(sc)
        changes["h"] = np.repeat(sc.h[n:n + 1], sc.N, axis=0)
        changes["H_si"] = np.repeat(sc.H_si[n:n + 1], sc.N, axis=0)
        changes["extras"] = {**sc.extras, "name": f"realistic seed {seed}, R_k {demand:g} "
                             f"bit, slot {n}'s channel (median-conditioned) in every slot"}
    return sc.replace(**changes)


def median_slot(scenario: Scenario) -> int:
    """Index of the slot whose zero forcing is median-conditioned: the lower median of the
    slots ranked by the smallest singular value of h[n]."""
    s_min = np.linalg.svd(scenario.h, compute_uv=False)[:, -1]
    return int(np.argsort(s_min)[(scenario.N - 1) // 2])


def benchmark2_scaled(scenario: Scenario) -> np.ndarray:
    """Benchmark 2's line (N evenly spaced points on y = 0), its span scaled with the area."""
    half = BENCHMARK2_HALF_SPAN * REALISTIC_AREA_HALF_WIDTH
    q = np.zeros((scenario.N, 2))
    q[:, 0] = np.linspace(-half, half, scenario.N)
    return q


def solve(method: str, seed: int, demand: float, channel: str, battery_wh: float | None
          ) -> Solution:
    """One solve of the study (module docstring)."""
    free = method in FREE_METHODS
    sc = scenario_for(seed, demand, "free" if free else "fixed", channel, battery_wh)
    hd = METHODS["joint-hd"]
    if method in ("joint-hd fixed", "joint-hd free"):
        return hd.run(sc)
    if method == "benchmark-fhc":
        return METHODS["benchmark-fhc"].run(sc)
    q = benchmark1(sc) if method == "benchmark1" else benchmark2_scaled(sc)
    return hd.solve_fixed(sc, q, hd.options())


def stem(seed: int, demand: float, channel: str, method: str) -> str:
    """File stem, e.g. ``seed0_R1Gbit_per-slot_joint-hd-free``."""
    return f"seed{seed}_R{demand / 1e9:g}Gbit_{channel}_{method.replace(' ', '-')}"


def record(sol: Solution, method: str, seed: int, demand: float, channel: str,
           cpu: float, wall: float) -> dict:
    """One row: the evaluator's numbers of ``sol`` and where the caps bind."""
    sc, r = sol.scenario, sol.report
    cap = sc.mission_time_cap
    battery = sc.battery_joules
    return {
        "method": method, "seed": seed, "R": demand, "channel": channel,
        "durations": sc.durations, "status": sol.status, "solver_status": sol.solver_status,
        "energy": r.energy, "hover": r.hover_energy,
        "flights": r.propulsion_energy - r.hover_energy, "wpt": r.wpt_energy,
        "mission_time": r.mission_time, "hover_time": float(np.sum(r.durations)),
        "T_max": cap,
        "T_max_binds": bool(sc.free_durations and abs(r.mission_time - cap) <= BINDS_REL * cap),
        "battery_J": math.nan if battery is None else battery,
        "battery_binds": bool(battery is not None
                              and abs(r.energy - battery) <= BINDS_REL * battery),
        "battery_exceeded": bool(battery is not None and r.energy > battery * (1 + BINDS_REL)),
        "max_violation": r.max_violation, "iterations": int(sol.iterations),
        "cpu": cpu, "wall": wall, "file": f"solutions/{stem(seed, demand, channel, method)}.json",
    }


def run(seeds: Sequence[int], demands: Sequence[float], channels: Sequence[str],
        battery_wh: float | None) -> tuple[list[dict], dict[str, Solution]]:
    """Every solve of the study; rows and the solutions by file stem."""
    rows, sols = [], {}
    for channel in channels:
        methods = METHOD_NAMES if channel == "per-slot" else MEDIAN_METHODS
        for seed in seeds:
            for demand in demands:
                for method in methods:
                    cpu0, wall0 = time.process_time(), time.perf_counter()
                    sol = solve(method, seed, demand, channel, battery_wh)
                    row = record(sol, method, seed, demand, channel,
                                 time.process_time() - cpu0, time.perf_counter() - wall0)
                    rows.append(row)
                    sols[stem(seed, demand, channel, method)] = sol
                    print(f"{channel:8s} seed {seed} R {demand / 1e9:g} Gbit {method:14s} "
                          f"{sol.status:10s} E = {sol.energy:.7g} J, mission "
                          f"{row['mission_time']:.5g} s{' (T_max binds)' * row['T_max_binds']}"
                          f"{' (battery binds)' * row['battery_binds']}"
                          f"{' (over the battery)' * row['battery_exceeded']}, "
                          f"CPU {row['cpu']:.1f} s",
                          flush=True)
    return rows, sols


# ----------------------------------------------------------------------------- tables
def _ok(rows: Sequence[dict], **match) -> list[dict]:
    return [r for r in rows if r["status"] == "success"
            and all(r[k] == v for k, v in match.items())]


def _med_range(values: Sequence[float], digits: int) -> str:
    if not values:
        return "–"
    v = np.asarray(values, float)
    med, lo, hi = (f"{float(x):.{digits}g}" for x in (np.median(v), v.min(), v.max()))
    return med if v.size == 1 else f"{med} ({lo}-{hi})"


def tables(rows: Sequence[dict]) -> str:
    """Markdown tables: per channel variant, demand and method."""
    out = []
    for channel in dict.fromkeys(r["channel"] for r in rows):
        out += [f"\nChannel: {channel}. Median (range) over the successful seeds.\n",
                "| R_k (Gbit) | method | success | energy (kJ) | mission time (s) | "
                "hover / flights / WPT (kJ, medians) | T_max binds | battery binds / over | "
                "CPU per solve, median / worst (s) |",
                "|---|---|---|---|---|---|---|---|---|"]
        sub = [r for r in rows if r["channel"] == channel]
        for demand in sorted({r["R"] for r in sub}):
            for method in dict.fromkeys(r["method"] for r in sub):
                every = [r for r in sub if r["R"] == demand and r["method"] == method]
                if not every:
                    continue
                ok = _ok(every)
                split = " / ".join(_med_range([r[k] / 1e3 for r in ok], 4).split(" ")[0]
                                   for k in ("hover", "flights", "wpt"))
                cpu = [r["cpu"] for r in every]
                out.append(
                    f"| {demand / 1e9:g} | {method} | {len(ok)}/{len(every)} | "
                    f"{_med_range([r['energy'] / 1e3 for r in ok], 4)} | "
                    f"{_med_range([r['mission_time'] for r in ok], 4)} | {split} | "
                    f"{sum(r['T_max_binds'] for r in every)} | "
                    f"{sum(r['battery_binds'] for r in every)} / "
                    f"{sum(r['battery_exceeded'] for r in every)} | "
                    f"{np.median(cpu):.3g} / {max(cpu):.3g} |")
    ratio = ["\nFree / fixed energy (joint-hd, same seed and demand, both success or feasible): "
             "median (range)\n", "| channel | R_k (Gbit) | free / fixed |", "|---|---|---|"]
    for channel in dict.fromkeys(r["channel"] for r in rows):
        for demand in sorted({r["R"] for r in rows}):
            pairs = fixed_free_pairs(rows, channel, demand)
            ratio.append(f"| {channel} | {demand / 1e9:g} | "
                         f"{_med_range([b['energy'] / a['energy'] for a, b in pairs], 3)} |")
    return "\n".join(out + ratio) + "\n"


def fixed_free_pairs(rows: Sequence[dict], channel: str, demand: float
                     ) -> list[tuple[dict, dict]]:
    """(fixed, free) joint-hd rows of the same seed, both valid (success or feasible)."""
    valid = [r for r in rows if r["status"] in ("success", "feasible")
             and r["channel"] == channel and r["R"] == demand]
    pairs = []
    for a in (r for r in valid if r["method"] == "joint-hd fixed"):
        b = [r for r in valid if r["method"] == "joint-hd free" and r["seed"] == a["seed"]]
        if b:
            pairs.append((a, b[0]))
    return pairs


# ----------------------------------------------------------------------------- figures
COLORS = dict(zip(METHOD_NAMES, ("tab:blue", "tab:red", "tab:green", "tab:gray", "tab:brown"),
                  strict=True))


def _series(rows, method, key, scale):
    xs, med, lo, hi = [], [], [], []
    for demand in sorted({r["R"] for r in rows}):
        v = [r[key] / scale for r in _ok(rows, method=method, R=demand)]
        if v:
            xs.append(demand / 1e9)
            med.append(float(np.median(v)))
            lo.append(med[-1] - min(v))
            hi.append(max(v) - med[-1])
    return xs, med, [lo, hi]


def versus_demand(rows: Sequence[dict], key: str, scale: float, ylabel: str,
                  cap: float | None = None) -> Figure:
    """Median over seeds (successes) of ``key`` against R_k per method, range bars; the
    median-channel variant dashed; T_max-binding solves ringed."""
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.subplots()
    for channel, style in (("per-slot", "-"), ("median", "--")):
        sub = [r for r in rows if r["channel"] == channel]
        for method in METHOD_NAMES:
            xs, med, err = _series(sub, method, key, scale)
            if not xs:
                continue
            label = method + (" (median channel)" if channel == "median" else "")
            ax.errorbar(xs, med, yerr=err, color=COLORS[method], ls=style, marker="o", ms=4,
                        capsize=3, lw=1.3, label=label)
        bind = [r for r in _ok(sub) if r["T_max_binds"]]
        ax.plot([r["R"] / 1e9 for r in bind], [r[key] / scale for r in bind], "o", mfc="none",
                mec="black", ms=9, ls="none",
                label="T_max binds" if channel == "per-slot" and bind else None)
        bat = [r for r in _ok(sub) if r["battery_binds"]]
        ax.plot([r["R"] / 1e9 for r in bat], [r[key] / scale for r in bat], "s", mfc="none",
                mec="purple", ms=10, ls="none",
                label="battery binds" if channel == "per-slot" and bat else None)
    if cap is not None:
        ax.axhline(cap, color="black", ls=":", lw=1, label=f"T_max = {cap:g} s")
    ax.set_xlabel("demand R_k per device (Gbit)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def trajectory_figure(fixed: Solution, free: Solution, title: str) -> Figure:
    """Hover points and flights of the fixed and free solutions; circle areas proportional
    to each slot's hover seconds."""
    sc = fixed.scenario
    fig = Figure(figsize=(6.2, 5.6))
    ax = fig.subplots()
    ax.plot(*sc.devices.T, "k^", ms=8, label="devices")
    scale = 600.0 / max(float(np.max(np.sum(s.durations, axis=1))) for s in (fixed, free))
    for name, sol, color in (("fixed durations", fixed, "tab:blue"),
                             ("free durations", free, "tab:red")):
        path = np.vstack([sc.q_start, sol.q, sc.q_end])
        hover = np.sum(sol.durations, axis=1)
        ax.plot(*path.T, color=color, lw=1.2, alpha=0.8)
        ax.scatter(*sol.q.T, s=scale * hover, color=color, alpha=0.35, edgecolors=color,
                   label=f"{name}: {sol.energy / 1e3:.4g} kJ, {sol.report.mission_time:.4g} s")
        for n, (x, y) in enumerate(sol.q):
            ax.annotate(f"{hover[n]:.0f}", (x, y), fontsize=6, color=color,
                        xytext=(3, 3), textcoords="offset points")
    ax.plot(*sc.q_start, "ko", ms=4)
    ax.plot(*sc.q_end, "ks", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title + "\ncircle area and label: hover seconds of the slot", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return fig


def split_figure(rows: Sequence[dict]) -> Figure:
    """Median hover, flight and WPT energy per method at each demand (per-slot channel,
    successes): hover + flights stacked (kJ), WPT on its own axis (J)."""
    sub = [r for r in rows if r["channel"] == "per-slot"]
    demands = sorted({r["R"] for r in sub})
    fig = Figure(figsize=(9.0, 4.0))
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2, 1]})
    width = 0.8 / len(METHOD_NAMES)
    labelled: set[str] = set()
    for i, method in enumerate(METHOD_NAMES):
        for j, demand in enumerate(demands):
            ok = _ok(sub, method=method, R=demand)
            if not ok:
                continue
            x = j + (i - (len(METHOD_NAMES) - 1) / 2) * width
            hover = float(np.median([r["hover"] for r in ok])) / 1e3
            flights = float(np.median([r["flights"] for r in ok])) / 1e3
            wpt = float(np.median([r["wpt"] for r in ok]))
            ax.bar(x, hover, width, color=COLORS[method],
                   label=None if method in labelled else method)
            labelled.add(method)
            ax.bar(x, flights, width, bottom=hover, color=COLORS[method], alpha=0.45,
                   hatch="//")
            bx.bar(x, wpt, width, color=COLORS[method])
    for a in (ax, bx):
        a.set_xticks(range(len(demands)), [f"{d / 1e9:g}" for d in demands])
        a.set_xlabel("demand R_k (Gbit)")
        a.grid(True, axis="y", alpha=0.3)
    ax.set_ylabel("energy (kJ): hover (solid) + flights (hatched)")
    bx.set_ylabel("WPT energy (J)")
    ax.legend(fontsize=7)
    fig.suptitle("energy split, medians over successful seeds (per-slot channel)", fontsize=9)
    return fig


# ----------------------------------------------------------------------------- main
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join("results", "real_mission"),
                        help="output folder (default results/real_mission)")
    parser.add_argument("--quick", action="store_true",
                        help="seed 0, demands 0.25 and 1 Gbit (tests)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="number of seeds 0..n-1 (default 5; --quick: 1)")
    parser.add_argument("--median-channel", action="store_true",
                        help="also the variant with the median-conditioned slot's channel in "
                             "every slot")
    parser.add_argument("--battery-wh", type=float, default=None,
                        help="UAV battery capacity, Wh (default: none)")
    args = parser.parse_args(argv)
    if args.seeds is not None and args.seeds < 1:
        parser.error("--seeds must be >= 1")
    if args.battery_wh is not None and not (math.isfinite(args.battery_wh)
                                            and args.battery_wh > 0):
        parser.error("--battery-wh must be a finite number > 0")
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the study; return the exit status (0 written, 2 bad input)."""
    args = parse_args(argv)
    try:
        check_output_folder(args.out, ("solutions", "scenarios"))
    except OutputPathError as exc:
        print(f"error: --out: {exc}", file=sys.stderr)
        return 2
    seeds = QUICK["seeds"] if args.quick else SEEDS
    if args.seeds is not None:
        seeds = tuple(range(args.seeds))
    demands = QUICK["demands"] if args.quick else DEMANDS
    channels = ("per-slot", "median") if args.median_channel else ("per-slot",)
    began = time.perf_counter()
    rows, sols = run(seeds, demands, channels, args.battery_wh)
    wall = time.perf_counter() - began

    shown_seed = seeds[0]
    shown_demand = SHOWN_DEMAND if SHOWN_DEMAND in demands else max(demands)
    fixed = sols[stem(shown_seed, shown_demand, "per-slot", "joint-hd fixed")]
    free = sols[stem(shown_seed, shown_demand, "per-slot", "joint-hd free")]
    cap = free.scenario.mission_time_cap
    settings = {
        "seeds": list(seeds), "demands": list(demands), "channels": list(channels),
        "battery_wh": args.battery_wh, "T_max": cap, "wall_time": wall,
        "python": platform.python_version(), "casadi": casadi.__version__,
        "machine": platform.processor() or platform.machine(),
        "command": " ".join(["python", "examples/real_mission.py", *(argv or sys.argv[1:])]),
    }
    text = ("# Real missions: durations as decisions (examples/real_mission.py)\n\n"
            f"Realistic preset, seeds {list(seeds)}, demands "
            f"{[d / 1e9 for d in demands]} Gbit, T_max = {cap:g} s"
            + (f", battery {args.battery_wh:g} Wh" if args.battery_wh else "")
            + ". Energies: the evaluator's.\n" + tables(rows)
            + f"\nWall time {wall:.0f} s.\n")
    with ResultSet(args.out) as files:
        out = args.out
        atomic_write_text(os.path.join(out, "real_mission.md"), text, into=files)
        atomic_write_text(os.path.join(out, "results.json"),
                          json.dumps({"settings": settings, "rows": rows}, indent=1,
                                     allow_nan=True) + "\n", into=files)
        write_csv(os.path.join(out, "rows.csv"), rows, into=files)
        for name, sol in sols.items():
            save_solution(sol, os.path.join(out, "solutions", f"{name}.json"), into=files)
            save_scenario(sol.scenario, os.path.join(out, "scenarios", f"{name}.json"),
                          into=files)
        save_figure(versus_demand(rows, "energy", 1e3, "energy (kJ), median and range"),
                    os.path.join(out, "energy_vs_demand"), into=files)
        save_figure(versus_demand(rows, "mission_time", 1.0, "mission time (s), median and "
                                  "range", cap=cap),
                    os.path.join(out, "mission_time_vs_demand"), into=files)
        save_figure(trajectory_figure(fixed, free, f"realistic mission, seed {shown_seed}, "
                                      f"R_k = {shown_demand / 1e9:g} Gbit: joint-hd"),
                    os.path.join(out, "trajectories"), into=files)
        save_figure(split_figure(rows), os.path.join(out, "energy_split"), into=files)
    print(text)
    print(f"wrote {len(files.written)} files in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
