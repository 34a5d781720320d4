"""The realistic mission's grid: every seed and demand solved by ``joint-hd``, per case status,
energy, violation, iterations, CPU and wall time, and the CasADi warning lines printed.

The scenarios are the realistic mission of ``examples/rotary_wing.py`` (rotary-wing UAV of
Zeng et al., 200 m x 200 m, altitude 30 m, 915 MHz, 1 MHz): ``Scenario.preset("realistic")``
where the package has it, otherwise the example's construction of before the preset (the
same scenario but for the last bits of h; the JSON's ``scenarios`` says which). Each case is
solved in process (the NLP of the shape is built before the timing) with each configuration
of :data:`CONFIGS`: ``default`` (the method's default options, 1 start) and ``starts4`` (4
starts, as the example does). CasADi's warnings (e.g. "NaN detected") are
captured per solve, from Python's streams and from file descriptors 1 and 2.

``--durations free`` (or ``both``) solves the same cases with free hover and flight durations
under ``T_max`` = :data:`T_MAX` (issue 27, item 5): each such row also gives the mission
time, whether a failure is certified infeasible, and (seeds 0-4) the ratio to issue 27's
prototype energy (:data:`PROTOTYPE`, about 40 starts per case), summarised as the count
within :data:`WITHIN`.

Usage::

    nice -n 10 python benchmarks/realistic_grid.py --out results/realistic_grid     # 10 x 4
    python benchmarks/realistic_grid.py --quick --out /tmp/grid                      # 1 case
    python benchmarks/realistic_grid.py --out new --against results/realistic_grid.json
    python benchmarks/realistic_grid.py --configs default --durations both --out grid27

``--against`` compares each case with a previous run (same case and configuration): the
energy difference (relative) and whether the case is worse (not ``success`` where the other
was, or a higher energy by more than :data:`WORSE_REL`). Run on another checkout
(``PYTHONPATH=<worktree>``) to compare code versions. Times are CPU seconds of this process
(``time.process_time``) and wall seconds; wall times are inflated by other jobs.

Exit status 0 when the grid ran (its statuses are in the JSON), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import sys
import tempfile
import time

import numpy as np
from free_durations import PROTOTYPE, T_MAX  # issue 27's prototype energies, the cap
from processes import machine_info, package_commit

from casadi_uav import METHODS, Scenario
from casadi_uav.bounds import certified_infeasible
from casadi_uav.io import atomic_write_bytes

#: Seeds and demands R_k (bit) of the full grid.
SEEDS = tuple(range(10))
DEMANDS = (2.5e8, 5e8, 1e9, 1.25e9)
#: The quick run: one case.
QUICK_SEEDS = (0,)
QUICK_DEMANDS = (1e9,)
#: Method of every solve.
METHOD = "joint-hd"
#: Option sets, by name (None: the method's defaults).
CONFIGS = {"default": None, "starts4": {"starts": 4}}
#: A case is worse than the other run's when its energy is above by more than this, relative.
WORSE_REL = 1e-9
#: A free case meets the prototype when its energy is at most (1 + WITHIN) x the prototype's.
WITHIN = 0.01
#: Words of a captured line that make it a warning.
WARNING_WORDS = ("WARNING", "NaN detected", "Inf detected")


def scenario_source() -> str:
    """``"preset"`` when the package has ``Scenario.preset``, else ``"example"``."""
    return "preset" if hasattr(Scenario, "preset") else "example"


def scenario_of(seed: int, demand: float) -> Scenario:
    """The realistic mission of ``seed`` with demand R_k = ``demand`` bit for every device.

    Without ``Scenario.preset`` (a checkout before it), the construction examples/rotary_wing.py
    used then: the unit-power draw multiplied by sqrt(beta_0) afterwards. The preset draws
    from the scaled statistics, so its h differs from that in the last bits (at most 3.9e-16
    relative on seeds 0-2).
    """
    if scenario_source() == "preset":
        return Scenario.preset("realistic", seed=seed, R=demand)
    a, carrier = 100.0, 915e6
    beta0 = (299_792_458.0 / carrier / (4.0 * math.pi)) ** 2
    sigma2 = 10.0 ** ((-174.0 + 10.0 * math.log10(1e6) + 6.0 - 30.0) / 10.0)
    drawn = Scenario.generate(
        seed, area_half_width=a, sigma2=sigma2, R=demand, q_start=[-a, -a], q_end=[a, -a],
        propulsion={"model": "rotary-wing"}, L=30.0, B=1e6, p_max=10.0, v_max=20.0,
        t_move=10.0, T=480.0)
    return drawn.replace(h=math.sqrt(beta0) * drawn.h)


@contextlib.contextmanager
def captured_output():
    """Capture what is printed inside (Python's sys.stdout/stderr and file descriptors 1, 2);
    yields a list that receives the captured lines on exit."""
    lines: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    buffer = io.StringIO()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
                yield lines
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", "replace") + buffer.getvalue()
            lines.extend(line for line in text.splitlines() if line.strip())


def solve_case(seed: int, demand: float, config: str, durations: str = "fixed") -> dict:
    """One solve of the grid: a row of the JSON."""
    scenario = scenario_of(seed, demand)
    if durations == "free":
        scenario = scenario.replace(durations="free", T_max=T_MAX)
    method = METHODS[METHOD]
    cpu0, wall0 = time.process_time(), time.perf_counter()
    with captured_output() as lines:
        sol = method.run(scenario, CONFIGS[config])
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    warnings = [line for line in lines if any(w in line for w in WARNING_WORDS)]
    runs = sol.info.get("runs", [])
    reference = PROTOTYPE[demand][seed] if durations == "free" and demand in PROTOTYPE \
        and seed < len(PROTOTYPE[demand]) else None
    return {
        "seed": seed, "R": demand, "config": config, "durations": durations,
        "status": sol.status,
        "certified_infeasible": bool(not sol.ok and certified_infeasible(scenario)),
        "mission_time": float(sol.report.mission_time),
        "prototype": reference,
        "ratio": None if reference is None else float(sol.energy) / reference,
        "solver_status": sol.solver_status, "energy": float(sol.energy),
        "max_violation": float(sol.max_violation), "iterations": int(sol.iterations),
        "cpu": cpu, "wall": wall, "ipopt_wall": float(sol.solve_time),
        "warnings": len(warnings), "warning_lines": warnings[:5],
        "other_output": len(lines) - len(warnings),
        "start": sol.info.get("start"), "nlp_scales": sol.info.get("nlp_scales"),
        "runs": [{k: r.get(k) for k in ("start", "strategy", "fixed_trajectory",
                                         "solver_status", "iterations", "solve_time")}
                 for r in runs],
    }


def _quantiles(values: list[float]) -> dict:
    v = np.asarray(values, float)
    if v.size == 0:
        return {}
    return {"median": float(np.median(v)), "p90": float(np.quantile(v, 0.9)),
            "worst": float(np.max(v))}


def summary(rows: list[dict]) -> dict:
    """Per configuration and durations ("default" and "default/free"): success count,
    certified infeasible count, statuses, CPU and wall quantiles, warnings, and for free
    durations the comparison with :data:`PROTOTYPE`."""
    out = {}
    for key in dict.fromkeys(_group(r) for r in rows):
        mine = [r for r in rows if _group(r) == key]
        compared = [r for r in mine if r.get("ratio") is not None]
        statuses: dict[str, int] = {}
        for r in mine:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        out[key] = {"cases": len(mine), "success": statuses.get("success", 0),
                       "certified_infeasible": sum(bool(r.get("certified_infeasible"))
                                                   for r in mine),
                       "compared": len(compared),
                       "within": sum(r["ratio"] <= 1 + WITHIN for r in compared),
                       "ratio_range": [min((r["ratio"] for r in compared), default=None),
                                       max((r["ratio"] for r in compared), default=None)],
                       "statuses": statuses, "cpu": _quantiles([r["cpu"] for r in mine]),
                       "wall": _quantiles([r["wall"] for r in mine]),
                       "iterations": _quantiles([r["iterations"] for r in mine]),
                       "warning_cases": sum(r["warnings"] > 0 for r in mine),
                       "warning_lines": sum(r["warnings"] for r in mine)}
    return out


def _group(row: dict) -> str:
    """The summary key of a row: its configuration, with "/free" for free durations."""
    return row["config"] + ("/free" if row.get("durations", "fixed") == "free" else "")


def compare(rows: list[dict], other: list[dict]) -> dict:
    """Each case against the same case, configuration and durations of another run."""
    index = {(r["seed"], r["R"], r["config"], r.get("durations", "fixed")): r for r in other}
    cases, worse, better = [], 0, 0
    for r in rows:
        o = index.get((r["seed"], r["R"], r["config"], r.get("durations", "fixed")))
        if o is None:
            continue
        rel = (r["energy"] - o["energy"]) / abs(o["energy"])
        is_worse = (o["status"] == "success" and r["status"] != "success") or (
            r["status"] == "success" and o["status"] == "success" and rel > WORSE_REL)
        is_better = (r["status"] == "success" and o["status"] != "success") or (
            r["status"] == "success" and o["status"] == "success" and rel < -WORSE_REL)
        worse += is_worse
        better += is_better
        cases.append({"seed": r["seed"], "R": r["R"], "config": r["config"],
                      "status": r["status"], "other_status": o["status"], "relative": rel,
                      "worse": bool(is_worse), "better": bool(is_better)})
    return {"cases": cases, "worse": worse, "better": better, "compared": len(cases)}



def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(","))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--quick", action="store_true", help="seed 0, R_k = 1 Gbit only")
    parser.add_argument("--seeds", type=lambda s: tuple(int(v) for v in s.split(",")),
                        help="comma-separated seeds (default 0-9)")
    parser.add_argument("--demands", type=_floats, help="comma-separated R_k, bit")
    parser.add_argument("--configs", default=",".join(CONFIGS),
                        help=f"comma-separated option sets of {sorted(CONFIGS)}")
    parser.add_argument("--against", help="a previous JSON of this script to compare with")
    parser.add_argument("--durations", choices=("fixed", "free", "both"), default="fixed",
                        help=f"fixed (default), free (T_max = {T_MAX:g} s) or both")
    args = parser.parse_args(argv)
    configs = args.configs.split(",")
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        print(f"error: --configs: unknown {unknown}; use {sorted(CONFIGS)}", file=sys.stderr)
        return 2
    other = None
    if args.against:
        try:
            with open(args.against, encoding="utf-8") as fh:
                other = json.load(fh)["rows"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"error: --against: {exc}", file=sys.stderr)
            return 2
    seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
    demands = args.demands or (QUICK_DEMANDS if args.quick else DEMANDS)
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    with captured_output():  # builds the NLPs of the shape before any timing
        METHODS[METHOD].run(scenario_of(0, demands[0]),
                            {"ipopt_options": {"max_iter": 5}})
    commit = package_commit()  # the code this run imported (read before any case)
    rows = []
    began = time.perf_counter()
    modes = ("fixed", "free") if args.durations == "both" else (args.durations,)
    cases = [(config, mode, demand, seed) for config in configs for mode in modes
             for demand in demands for seed in seeds]
    for config, mode, demand, seed in cases:
        row = solve_case(seed, demand, config, mode)
        rows.append(row)
        ratio = "" if row["ratio"] is None else f" ratio {row['ratio']:.5f}"
        print(f"{config:8s} {mode:5s} R {demand / 1e9:5.3g} Gbit seed {seed}: "
              f"{row['status']:8s}{ratio} mission {row['mission_time']:6.1f} s"
              f" E = {row['energy']:.7g} J viol {row['max_violation']:.1e} "
              f"{row['iterations']:6d} it {row['cpu']:6.2f} s CPU {row['wall']:6.2f} s"
              f" wall, {row['warnings']} warnings", flush=True)
    data = {"machine": machine_info(), "commit": commit, "quick": args.quick,
            "method": METHOD, "scenarios": scenario_source(), "durations": list(modes),
            "configs": {c: CONFIGS[c] for c in configs},
            "load_average": list(os.getloadavg()),
            "total_wall": time.perf_counter() - began,
            "summary": summary(rows), "rows": rows}
    if other is not None:
        data["comparison"] = compare(rows, other)
    atomic_write_bytes(path, json.dumps(data, indent=1).encode("utf-8"))
    for config, s in data["summary"].items():
        print(f"{config}: {s['success']}/{s['cases']} success {s['statuses']}, CPU s median "
              f"{s['cpu']['median']:.2f} p90 {s['cpu']['p90']:.2f} worst {s['cpu']['worst']:.2f}"
              f", warnings in {s['warning_cases']} cases, certified infeasible "
              f"{s['certified_infeasible']}"
              + (f"; within {100 * WITHIN:g} % of the prototype {s['within']}/{s['compared']}"
                 f" (ratios {s['ratio_range'][0]:.4f} to {s['ratio_range'][1]:.4f})"
                 if s["compared"] else ""))
    if other is not None:
        c = data["comparison"]
        print(f"against {args.against}: {c['compared']} cases, {c['worse']} worse, "
              f"{c['better']} better; largest relative energy change "
              f"{max((abs(x['relative']) for x in c['cases']), default=math.nan):.2e}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
