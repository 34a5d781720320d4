"""The joint NLP as the problem grows: whole-process timings through the CLI.

Every case is one ``casadi-uav solve --method joint`` process (default options, single
start), timed from start to exit, with the peak memory of that process
(``processes.run_solve``); the machine and its load (``os.getloadavg``) before and after each
case are recorded, since wall times on a shared machine are not reproducible (IPOPT's
iteration counts are), and so is each process's CPU time (user + system; the solve is
single-threaded, so it is the wall time of an idle machine)::

    python benchmarks/scale.py --out results/scale          # about 40 minutes on 2 cores
    python benchmarks/scale.py --quick --out results/scale   # smallest sizes (the tests)

Cases: K = M = 4 at N = 8 ... 128 on seeds 0-4; at N = 256, 512 and 1024 on the
:data:`LARGE_SEEDS` (0-9 and three drawn at random); K = M = 16, N = 32 on seeds 0-4 and 7;
K = M = 8, N = 128 on seed 7. For every case from N = :data:`DIAGNOSE_MIN_N` (and the
K = M = 16 ones) a separate, untimed diagnostic process (``iteration_log.py``) repeats the
solve with IPOPT's iteration log, which gives the iteration at which the objective first came
within 1e-3 and 1e-4 (relative) of the final energy; its iteration count must equal the
timed one (the log does not change the iterates).

``--extra`` passes further arguments to every ``casadi-uav solve`` (e.g. an option of the
solver), ``--only`` restricts the run to some (K, M, N). The JSON (``<out>.json``) is rewritten
after every case, so an interrupted run keeps what it measured; ``--resume`` skips the cases
already in it. ``make_performance_doc.py`` turns it into the tables of
``docs/performance.md`` ("Targets as the problem grows", "Scaling in N, whole process").
Energies are compared with those of an earlier version (``MAIN_ENERGIES``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile

from processes import CHILD_ENV, machine_info, run_solve

from casadi_uav.io import atomic_write_bytes

HERE = os.path.dirname(os.path.abspath(__file__))
#: N of the K = M = 4 family measured on SMALL_SEEDS.
SMALL_N = [8, 16, 32, 64, 128]
SMALL_SEEDS = [0, 1, 2, 3, 4]
#: N of the K = M = 4 family measured on LARGE_SEEDS (the distribution).
LARGE_N = [256, 512, 1024]
#: Seeds 0-9 and three drawn once by ``numpy.random.default_rng(20).integers(10, 10000, 3)``
#: (not chosen by their timings).
RANDOM_SEEDS = [8923, 2807, 2623]
LARGE_SEEDS = list(range(10)) + RANDOM_SEEDS
#: Larger arrays: (K, M, N, seed).
ARRAY_CASES = ([(16, 16, 32, s) for s in (0, 1, 2, 3, 4, 7)] + [(8, 8, 128, 7)])
#: Quick mode: the smallest size of each family.
QUICK_CASES = [(4, 4, 8, 0), (4, 4, 16, 0), (16, 16, 2, 7)]
#: Cases with at least this N (and every K = M = 16 case) get a diagnostic log run; in quick
#: mode, the N = 16 case.
DIAGNOSE_MIN_N = 256
QUICK_DIAGNOSE_MIN_N = 16
#: Wall-time limit of one process, s.
TIMEOUT = 900.0
#: Relative slack of "no worse than main" (IPOPT's tolerance is 1e-9 relative to scale).
ENERGY_SLACK = 1e-7
#: Energies (J) of an earlier version on the same scenarios, (K, M, N, seed) -> E.
MAIN_ENERGIES = {
    (4, 4, 8, 0): 2.105352879435457, (4, 4, 8, 1): 3.552811194132216,
    (4, 4, 8, 2): 2.7890232251644904, (4, 4, 8, 3): 3.2852579923845058,
    (4, 4, 8, 4): 2.144168664917376, (4, 4, 16, 0): 2.5203787041540413,
    (4, 4, 16, 1): 2.9946102753322963, (4, 4, 16, 2): 2.6011023188338673,
    (4, 4, 16, 3): 1.7199361980947934, (4, 4, 16, 4): 2.622458508914655,
    (4, 4, 32, 0): 2.287399698922787, (4, 4, 32, 1): 2.1637316367402297,
    (4, 4, 32, 2): 1.7893200993348555, (4, 4, 32, 3): 1.9745862625822141,
    (4, 4, 32, 4): 1.7317576384722235, (4, 4, 64, 0): 1.7101585271211772,
    (4, 4, 64, 1): 1.8002220615244897, (4, 4, 64, 2): 2.0039818714059985,
    (4, 4, 64, 3): 1.6164238941484754, (4, 4, 64, 4): 1.3832662716577615,
    (4, 4, 128, 0): 1.572813665743362, (4, 4, 128, 1): 1.4221638964254188,
    (4, 4, 128, 2): 1.5496197656452309, (4, 4, 128, 3): 1.4245726053804262,
    (4, 4, 128, 4): 1.2529103263299108, (4, 4, 256, 0): 1.3448868224853057,
    (4, 4, 256, 1): 1.2981720475884628, (4, 4, 256, 2): 1.246397456309838,
    (4, 4, 256, 3): 1.2147160754833037, (4, 4, 256, 4): 1.1749159554439066,
    (4, 4, 512, 0): 1.2562639843817012, (4, 4, 512, 1): 1.030419273018657,
    (4, 4, 512, 2): 1.1034347537475169, (4, 4, 512, 3): 0.9984881741949376,
    (4, 4, 512, 4): 0.9329275915752167, (4, 4, 1024, 0): 1.1815197837858464,
    (4, 4, 1024, 1): 1.1253015129747381, (4, 4, 1024, 2): 1.0284129682339522,
    (4, 4, 1024, 3): 1.073980322351438, (4, 4, 1024, 4): 0.9786875610044443,
    (16, 16, 32, 7): 1.8412110063468359, (8, 8, 128, 7): 1.54192643916516,
}

#: Long-mission targets (whole process through the CLI, default options): key ->
#: (label, target, unit). Wall times are seconds, memory MiB.
TARGETS = {
    "n1024_median_wall": ("N = 1024, K = M = 4: median wall time over the seeds", 10.0, "s"),
    "n1024_worst_wall": ("N = 1024, K = M = 4: worst wall time over the seeds", 30.0, "s"),
    "n1024_worst_iterations": ("N = 1024, K = M = 4: worst IPOPT iterations", 250, ""),
    "ratio_1024_256": ("N = 1024 / N = 256 wall-time ratio, worst seed", 6.0, ""),
    "k16_worst_wall": ("K = M = 16, N = 32: worst wall time over the seeds", 5.0, "s"),
    "peak_rss": ("peak memory, every case", 1024.0, "MiB"),
}


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0-100) by linear interpolation between order statistics (NumPy's
    default rule), without NumPy."""
    v = sorted(values)
    if not v:
        return math.nan
    pos = (len(v) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def distribution(values: list[float]) -> dict:
    """``n``, ``median``, ``p90`` (90th percentile) and ``worst`` (largest) of some values."""
    if not values:
        return {"n": 0, "median": None, "p90": None, "worst": None}
    return {"n": len(values), "median": statistics.median(values),
            "p90": percentile(values, 90.0), "worst": max(values)}


def _group(rows: list[dict]) -> dict:
    """Distributions per (K, M, N): wall time, IPOPT iterations, first iteration within 1e-3
    and 1e-4 of the final energy, peak memory."""
    out = {}
    for key in sorted({(r["K"], r["M"], r["N"]) for r in rows}):
        mine = [r for r in rows if (r["K"], r["M"], r["N"]) == key]
        entry = {"K": key[0], "M": key[1], "N": key[2], "seeds": [r["seed"] for r in mine]}
        entry["wall"] = distribution([r["wall"] for r in mine])
        entry["cpu"] = distribution([r["cpu"] for r in mine if r.get("cpu") is not None])
        entry["iterations"] = distribution([r["iterations"] for r in mine
                                            if r.get("iterations") is not None])
        for level in ("0.001", "0.0001"):
            for what in ("first_within", "objective_within"):
                name = f"{what}_{level}"
                entry[name] = distribution(
                    [r["diagnostic"][name] for r in mine
                     if (r.get("diagnostic") or {}).get(name) is not None])
        entry["peak_rss_mb"] = max(r["peak_rss_mb"] for r in mine)
        out["{}x{}x{}".format(*key)] = entry
    return out


def _summary(rows: list[dict]) -> dict:
    """Distributions, the long-mission targets (measured value, met / not met; None when a case
    is absent) and the comparison with main."""
    def times(K, N, what):
        return {r["seed"]: r[what] for r in rows
                if (r["K"], r["M"], r["N"]) == (K, K, N) and r.get(what) is not None}

    def measure(what):
        t1024, t256 = times(4, 1024, what), times(4, 256, what)
        ratios = {s: t1024[s] / t256[s] for s in t1024 if s in t256}
        k16 = list(times(16, 32, what).values())
        return ratios, {
            "n1024_median_wall": statistics.median(t1024.values()) if t1024 else None,
            "n1024_worst_wall": max(t1024.values()) if t1024 else None,
            "ratio_1024_256": max(ratios.values()) if ratios else None,
            "k16_worst_wall": max(k16) if k16 else None}

    ratios, measured = measure("wall")
    ratios_cpu, measured_cpu = measure("cpu")
    it1024 = [r["iterations"] for r in rows if (r["K"], r["M"], r["N"]) == (4, 4, 1024)]
    measured["n1024_worst_iterations"] = (max((i if i is not None else 10**9) for i in it1024)
                                          if it1024 else None)
    measured["peak_rss"] = max((r["peak_rss_mb"] for r in rows), default=None)
    out: dict = {"targets": {}}
    for key, (label, target, unit) in TARGETS.items():
        value = measured[key]
        out["targets"][key] = {"label": label, "target": target, "unit": unit, "value": value,
                               "met": None if value is None else bool(value <= target)}
        if key in measured_cpu:  # the same from the processes' CPU times (idle machine)
            cpu = measured_cpu[key]
            out["targets"][key].update(value_cpu=cpu,
                                       met_cpu=None if cpu is None else bool(cpu <= target))
    out["ratio_1024_256_per_seed"] = {str(s): v for s, v in sorted(ratios.items())}
    out["ratio_1024_256_per_seed_cpu"] = {str(s): v for s, v in sorted(ratios_cpu.items())}
    out["distributions"] = _group(rows)
    worse = []
    for r in rows:
        ref = MAIN_ENERGIES.get((r["K"], r["M"], r["N"], r["seed"]))
        if ref is not None and r.get("energy") is not None:
            r["main_energy"] = ref
            r["rel_to_main"] = (r["energy"] - ref) / ref
            if r["rel_to_main"] > ENERGY_SLACK:
                worse.append([r["K"], r["M"], r["N"], r["seed"]])
    out["energies_worse_than_main"] = worse
    out["all_succeeded"] = all(r.get("status") == "success" for r in rows)
    out["diagnostics_match"] = all((r["diagnostic"] or {}).get("iterations_match", False)
                                   for r in rows if "diagnostic" in r)
    return out


def diagnose(K: int, M: int, N: int, seed: int, iterations: int | None,
             extra_ipopt: dict | None = None, keep: str | None = None) -> dict | None:
    """Untimed diagnostic run (``iteration_log.py`` in its own process): the progress summary
    of the IPOPT log and whether its iteration count equals the timed one (None when the
    diagnostic process failed). ``keep``: a folder where the parsed log is kept as
    ``log_<K>x<M>x<N>_<seed>.json``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "log.json")
        cmd = [sys.executable, os.path.join(HERE, "iteration_log.py"), "--K", str(K),
               "--M", str(M), "--N", str(N), "--seed", str(seed), "--out", out,
               "--ipopt", json.dumps(extra_ipopt or {})]
        env = dict(os.environ, **CHILD_ENV)
        try:
            subprocess.run(cmd, env=env, capture_output=True, timeout=TIMEOUT, check=True)
        except (subprocess.SubprocessError, OSError):
            return None
        with open(out, encoding="utf-8") as fh:
            text = fh.read()
        data = json.loads(text)
        if keep:
            os.makedirs(keep, exist_ok=True)
            atomic_write_bytes(os.path.join(keep, f"log_{K}x{M}x{N}_{seed}.json"),
                               text.encode("utf-8"))
    summary = dict(data["progress"])
    summary["iterations_match"] = data["iterations"] == iterations
    summary["energy"] = data["energy"]
    return summary


def cases(quick: bool) -> list[tuple[int, int, int, int]]:
    """(K, M, N, seed) of a run, smallest first."""
    if quick:
        return list(QUICK_CASES)
    small = [(4, 4, n, s) for n in SMALL_N for s in SMALL_SEEDS]
    large = [(4, 4, n, s) for n in LARGE_N for s in LARGE_SEEDS]
    return small + ARRAY_CASES + large


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--quick", action="store_true", help="smallest sizes only")
    parser.add_argument("--resume", action="store_true",
                        help="keep the cases already in the JSON and run the others")
    parser.add_argument("--only", default="", metavar="KxMxN,...",
                        help="run only these shapes, e.g. 4x4x1024,16x16x32")
    parser.add_argument("--no-diagnose", action="store_true", help="skip the log runs")
    parser.add_argument("--logs", default="", metavar="DIR",
                        help="keep the parsed IPOPT log of every diagnostic run in DIR")
    parser.add_argument("--extra", default="", metavar="ARGS",
                        help="further arguments of every 'casadi-uav solve' (one string)")
    args = parser.parse_args(argv)
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    todo = cases(args.quick)
    if args.only:
        try:
            shapes = {tuple(int(v) for v in part.split("x")) for part in args.only.split(",")}
        except ValueError:
            parser.error("--only: shapes must look like 4x4x1024")
        todo = [c for c in todo if c[:3] in shapes]
    rows: list[dict] = []
    if args.resume and os.path.exists(path):
        with open(path, encoding="utf-8") as fh:
            old = json.load(fh)
        rows = [r for r in old.get("rows", []) if isinstance(r, dict)
                and tuple(r.get(k) for k in ("K", "M", "N", "seed")) in set(todo)]
    done = {tuple(r[k] for k in ("K", "M", "N", "seed")) for r in rows}
    min_diag = QUICK_DIAGNOSE_MIN_N if args.quick else DIAGNOSE_MIN_N
    extra = args.extra.split() if args.extra else []
    data = {"machine": machine_info(), "quick": args.quick, "extra": extra, "rows": rows}
    for K, M, N, seed in todo:
        if (K, M, N, seed) in done:
            print(f"K={K} M={M} N={N:5d} seed={seed}: (resumed)", flush=True)
            continue
        load_before = os.getloadavg()
        row = run_solve("joint", K, M, N, seed, TIMEOUT, extra=extra)
        row["load_before"] = list(load_before)
        row["load_after"] = list(os.getloadavg())
        if (N >= min_diag or K == 16) and not args.no_diagnose and not extra:
            row["diagnostic"] = diagnose(K, M, N, seed, row.get("iterations"),
                                         keep=args.logs or None)
        rows.append(row)
        diag = row.get("diagnostic") or {}
        print(f"K={K} M={M} N={N:5d} seed={seed}: {row['wall']:7.2f} s "
              f"(cpu {row['cpu']:6.2f} s)  "
              f"{row.get('iterations', '-')} it  E={row.get('energy', float('nan')):.10g}  "
              f"{row['peak_rss_mb']:.0f} MiB  {row.get('status', row.get('stderr', ''))}  "
              f"load {load_before[0]:.1f}"
              + (f"  1e-3 at {diag.get('first_within_0.001')}" if diag else ""), flush=True)
        data["summary"] = _summary(rows)
        atomic_write_bytes(path, json.dumps(data, indent=1).encode("utf-8"))
    data["summary"] = _summary(rows)
    atomic_write_bytes(path, json.dumps(data, indent=1).encode("utf-8"))
    print(f"wrote {path}")
    return 0 if data["summary"]["all_succeeded"] else 1


if __name__ == "__main__":
    sys.exit(main())
