"""IPOPT's iteration log of one joint solve: objective, infeasibilities, barrier, regularisation.

A diagnostic run, separate from the timed one: the same solve as
``casadi-uav solve --method joint`` (default options, default single start), with IPOPT
writing its ``print_level`` 5 iteration table to a file (``output_file``,
``file_print_level``), which is parsed here. Writing the log does not change the iterates
(checked by comparing the iteration count and energy with the timed process)::

    python benchmarks/iteration_log.py --K 4 --M 4 --N 1024 --seed 7 --out results/log7

writes ``results/log7.json``: every iteration's ``objective`` (J), ``inf_pr``, ``inf_du``,
``lg_mu``, ``d_norm``, ``lg_rg`` (None when IPOPT needed no inertia correction),
``alpha_du``, ``alpha_pr``, ``ls``, and the progress summary of :func:`progress`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile

#: One row of IPOPT's iteration table (``r`` marks a restoration iteration; alpha_pr carries
#: a one-letter step type).
_ROW = re.compile(
    r"^\s*(?P<iter>\d+)(?P<restoration>r?)\s+(?P<objective>\S+)\s+(?P<inf_pr>\S+)\s+"
    r"(?P<inf_du>\S+)\s+(?P<lg_mu>\S+)\s+(?P<d_norm>\S+)\s+(?P<lg_rg>\S+)\s+"
    r"(?P<alpha_du>\S+)\s+(?P<alpha_pr>\S+?)(?P<step>[a-zA-Z]?)\s+(?P<ls>\d+)\s*$")
#: Relative distances to the final objective reported by :func:`progress`.
PROGRESS_LEVELS = (1e-3, 1e-4)


def _number(text: str) -> float | None:
    return None if text == "-" else float(text)


def parse_ipopt_log(text: str) -> list[dict]:
    """Rows of IPOPT's iteration table (print_level 5) in a log text.

    Parameters
    ----------
    text : str
        The log. Only lines that match the iteration-table format are read; the header
        lines are skipped.

    Returns
    -------
    list of dict
        One per iteration, in order: ``iter`` (int, IPOPT's count within its call),
        ``restoration`` (bool), ``objective`` (J), ``inf_pr``, ``inf_du``, ``lg_mu``,
        ``d_norm``, ``lg_rg`` (None for ``-``), ``alpha_du``, ``alpha_pr``, ``step`` (IPOPT's
        step letter), ``ls`` (int); ``call`` (0 for the first IPOPT call of the log, counted
        up where the iteration count starts again) and ``total`` (iterations of all calls
        so far, the count a solution reports).
    """
    rows = []
    call, offset, previous = 0, 0, -1
    for line in text.splitlines():
        m = _ROW.match(line)
        if not m:
            continue
        try:
            row = {"iter": int(m["iter"]), "restoration": m["restoration"] == "r",
                   "objective": float(m["objective"]), "inf_pr": float(m["inf_pr"]),
                   "inf_du": float(m["inf_du"]), "lg_mu": _number(m["lg_mu"]),
                   "d_norm": _number(m["d_norm"]), "lg_rg": _number(m["lg_rg"]),
                   "alpha_du": float(m["alpha_du"]), "alpha_pr": float(m["alpha_pr"]),
                   "step": m["step"], "ls": int(m["ls"])}
        except ValueError:
            continue
        if row["iter"] <= previous:  # a new IPOPT call (restart, fallback, ...)
            call += 1
            offset = rows[-1]["total"]
        previous = row["iter"]
        row["call"] = call
        row["total"] = offset + row["iter"]
        rows.append(row)
    return rows


def progress(rows: list[dict], final: float | None = None,
             feasibility: float = 1e-6) -> dict:
    """When the objective first came (and stayed) within given relative distances of the end.

    Parameters
    ----------
    rows : list of dict
        :func:`parse_ipopt_log` rows of one solve.
    final : float, optional
        Final energy, J (default the last row's objective).
    feasibility : float
        Only iterates with ``inf_pr`` at most this count (the objective of a far infeasible
        iterate can be below the optimum).

    Returns
    -------
    dict
        ``iterations`` (of all calls), ``calls`` (IPOPT calls); for each level L of
        :data:`PROGRESS_LEVELS`: ``first_within_<L>`` (first iteration with a feasible
        objective within L relative of ``final``) and ``stays_within_<L>`` (first iteration
        from which every later row is), ``objective_within_<L>`` (first iteration from which
        the logged objective stays within L of ``final``, feasible or not);
        ``regularised`` (rows with an inertia correction).
    """
    if not rows:
        return {"iterations": None}
    final = rows[-1]["objective"] if final is None else float(final)
    out = {"iterations": rows[-1]["total"], "calls": rows[-1]["call"] + 1,
           "regularised": sum(1 for r in rows if r["lg_rg"] is not None)}
    for level in PROGRESS_LEVELS:
        ok = [abs(r["objective"] - final) <= level * abs(final) and r["inf_pr"] <= feasibility
              for r in rows]
        first = next((r["total"] for r, good in zip(rows, ok, strict=True) if good), None)
        stays = None
        for r, good in zip(reversed(rows), reversed(ok), strict=True):
            if not good:
                break
            stays = r["total"]
        out[f"first_within_{level:g}"] = first
        out[f"stays_within_{level:g}"] = stays
        # the objective alone (feasible or not), as IPOPT's log shows it
        close = None
        for r in reversed(rows):
            if abs(r["objective"] - final) > level * abs(final):
                break
            close = r["total"]
        out[f"objective_within_{level:g}"] = close
    return out


def logged_solve(K: int, M: int, N: int, seed: int,
                 ipopt_options: dict | None = None) -> dict:
    """The default joint solve of ``Scenario.generate(seed, K=K, M=M, N=N)`` with its log.

    Parameters
    ----------
    K, M, N, seed : int
    ipopt_options : dict, optional
        Further IPOPT options (experiments).

    Returns
    -------
    dict
        ``energy`` (J), ``status``, ``iterations``, ``solver_status``, ``rows`` (the parsed
        log of every IPOPT call of the solve, appended to one file), ``progress``
        (:func:`progress`).
    """
    from casadi_uav import Scenario, solve_joint

    scenario = Scenario.generate(seed, K=K, M=M, N=N)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "ipopt.log")
        options = {**(ipopt_options or {}), "output_file": path, "file_print_level": 5,
                   "file_append": "yes"}
        sol = solve_joint(scenario, ipopt_options=options)
        with open(path, encoding="utf-8", errors="replace") as fh:
            rows = parse_ipopt_log(fh.read())
    energy = float(sol.energy) if sol.energy is not None and math.isfinite(sol.energy) else None
    return {"K": K, "M": M, "N": N, "seed": seed, "energy": energy, "status": sol.status,
            "solver_status": sol.solver_status, "iterations": sol.iterations,
            "progress": progress(rows, energy), "rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("K", "M", "N", "seed"):
        parser.add_argument(f"--{name}", type=int, required=True)
    parser.add_argument("--ipopt", default="{}", help="JSON dict of further IPOPT options")
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    args = parser.parse_args(argv)
    options = json.loads(args.ipopt)
    if not isinstance(options, dict):
        parser.error("--ipopt must be a JSON object")
    data = logged_solve(args.K, args.M, args.N, args.seed, options)
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    from casadi_uav.io import atomic_write_bytes

    atomic_write_bytes(path, json.dumps(data).encode("utf-8"))
    p = data["progress"]
    print(f"N={args.N} seed={args.seed}: {data['iterations']} it, E={data['energy']}, "
          f"{data['status']}; within 1e-3 from {p.get('first_within_0.001')}, "
          f"1e-4 from {p.get('first_within_0.0001')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
