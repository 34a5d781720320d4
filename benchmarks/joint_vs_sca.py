"""Joint NLP vs the paper's SCA as the problem grows: time, iterations, gap, memory.

For K = M = 4 and 8 and N = 8 ... 128 (and on while the SCA finishes), both methods solve the
same scenario (seed 0), each in its own ``casadi-uav solve`` process
(``processes.run_solve``: whole-process wall time, the method's own solve time, and that
process's peak memory)::

    python benchmarks/joint_vs_sca.py --out results/joint_vs_sca           # about an hour
    python benchmarks/joint_vs_sca.py --quick --out results/joint_vs_sca   # N = 8, K = M = 4
    python benchmarks/joint_vs_sca.py --resume --out results/joint_vs_sca  # after an interrupt

The JSON is rewritten atomically after every size, so an interrupt loses at most the size
being solved; ``--resume`` keeps the rows already in the file (same seed and limits) and
solves only the missing ones.

The SCA (variant "paper") runs up to the first size at which one solve does not finish within
``SCA_LIMIT`` seconds or needs more than ``SCA_MEMORY_MB`` of memory; larger N of that array
size are not attempted (``stopped_at`` and ``stop_reason`` in the JSON), and beyond N = 128
neither method is run once the SCA has stopped. Its cost per conic solve is split into
cvxpy's compilation (the canonicalisation of the first solve of each sub-problem; afterwards
only the DPP parameter update) and Clarabel's own time. ``make_performance_doc.py`` turns
``results/joint_vs_sca.json`` into the section "Joint vs SCA as the problem grows" of
``docs/performance.md`` and its figure.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys

from processes import machine_info, run_solve

from casadi_uav.io import atomic_write_bytes

#: Array sizes (K = M) and slot counts of the full run; beyond 128 the SCA goes on while it
#: finishes (up to 1024 slots, the joint NLP alongside).
ARRAYS = [4, 8]
N_VALUES = [8, 16, 32, 64, 128, 256, 512, 1024]
#: Sizes of the table (every one is run for both methods).
TABLE_MAX_N = 128
QUICK_ARRAYS = [4]
QUICK_N_VALUES = [8]
SEED = 0
#: Longest SCA solve attempted, s ("up to where one solve fits in 10 minutes").
SCA_LIMIT = 600.0
#: Address space given to one SCA process, MiB (the machine has 24 GiB; the SCA's memory
#: grows fastest: 4.6 GiB at K = M = 8, N = 128).
SCA_MEMORY_MB = 16 * 1024.0
#: Limit of a joint solve, s.
JOINT_LIMIT = 600.0


def _sca_cost(history: list[dict] | None) -> dict:
    """Median cost of one conic solve of the SCA, s: first solves of each loop vs later."""
    if not history:
        return {}
    out = {}
    for loop in (1, 2):
        entries = [e for e in history if e.get("loop") == loop]
        if len(entries) < 2:
            continue
        later = entries[1:]
        out[f"loop{loop}"] = {
            "solves": len(entries),
            "first_wall": entries[0]["wall_time"],
            "first_compile": entries[0]["compile_time"],
            "later_wall": statistics.median(e["wall_time"] for e in later),
            "later_compile": statistics.median(e["compile_time"] for e in later),
            "later_solver": statistics.median(e["solver_time"] for e in later),
        }
    return out


def _stop_reason(sca: dict) -> str | None:
    """Why the SCA stops growing at this size, or None if it finished with an energy."""
    if sca["timed_out"]:
        return "time"
    if sca["out_of_memory"]:
        return "memory"
    if sca.get("energy") is None:
        return "failed"
    return None


def _previous_rows(path: str, quick: bool) -> dict:
    """Rows of an earlier run of the same study in ``path``, keyed by (K, N)."""
    if not os.path.exists(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    if (data.get("quick") != quick or data.get("sca_limit") != SCA_LIMIT
            or data.get("sca_memory_mb") != SCA_MEMORY_MB):
        raise SystemExit(f"{path} holds a run with other settings (quick, limits); "
                         "use another --out or remove it")
    return {(r["K"], r["N"]): r for r in data["rows"] if r.get("seed") == SEED}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--quick", action="store_true", help="K = M = 4, N = 8 only")
    parser.add_argument("--resume", action="store_true",
                        help="keep the sizes already in the JSON and solve only the others")
    args = parser.parse_args(argv)
    arrays = QUICK_ARRAYS if args.quick else ARRAYS
    n_values = QUICK_N_VALUES if args.quick else N_VALUES
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    previous = _previous_rows(path, args.quick) if args.resume else {}
    rows, stopped, reasons = [], {}, {}

    def save() -> None:
        data = {"machine": machine_info(), "quick": args.quick, "sca_limit": SCA_LIMIT,
                "rows": rows, "sca_memory_mb": SCA_MEMORY_MB,
                "stopped_at": {str(k): v for k, v in stopped.items()},
                "stop_reason": {str(k): v for k, v in reasons.items()}}
        atomic_write_bytes(path, json.dumps(data, indent=1).encode("utf-8"))

    for size in arrays:
        for N in n_values:
            if size in stopped and N > TABLE_MAX_N:
                break
            row = previous.get((size, N))
            resumed = row is not None
            if not resumed:
                joint = run_solve("joint", size, size, N, SEED, JOINT_LIMIT)
                row = {"K": size, "M": size, "N": N, "seed": SEED, "joint": joint}
                if size in stopped:
                    row["sca"] = None
                else:
                    sca = run_solve("sca-paper", size, size, N, SEED, SCA_LIMIT,
                                    memory_limit_mb=SCA_MEMORY_MB)
                    sca["cost_per_solve"] = _sca_cost(sca.pop("history", None))
                    row["sca"] = sca
                    if _stop_reason(sca) is None and joint.get("energy") is not None:
                        row["gap"] = (sca["energy"] - joint["energy"]) / joint["energy"]
            joint, sca = row["joint"], row["sca"] or {}
            if sca and size not in stopped and _stop_reason(sca) is not None:
                stopped[size] = N
                reasons[size] = _stop_reason(sca)
            rows.append(row)
            save()
            print(f"K=M={size} N={N:4d}: joint {joint['wall']:7.2f} s "
                  f"{joint.get('iterations', '-')} it {joint['peak_rss_mb']:.0f} MiB | SCA "
                  + ("not run" if not sca else
                     "timed out" if sca["timed_out"] else
                     "out of memory" if sca["out_of_memory"] else
                     f"{sca['wall']:7.2f} s {sca.get('iterations', '-')} solves "
                     f"{sca['peak_rss_mb']:.0f} MiB gap {row.get('gap', float('nan')):+.4f}")
                  + (" (resumed)" if resumed else ""),
                  flush=True)
    save()
    print(f"wrote {path}")
    ok = all(r["joint"].get("status") == "success" for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
