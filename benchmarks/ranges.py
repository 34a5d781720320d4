"""``casadi-uav solve --method joint`` at every corner of the range table.

A corner is one field of :data:`casadi_uav.scenario.FIELDS` at the low or the high end of its
accepted range (an open end is approached to a relative 1e-3, like tests/test_ranges.py),
everything else the paper scenario ``Scenario.generate(0)``:

* integers and scalars at each end (K at its top takes M to its top with it: K <= M);
* ``R`` (every R_k), ``q_start``, ``q_end`` and ``devices`` (every coordinate) at each end;
* ``h`` at the top (scaled so that its largest |entry| is the cap 1e4) and at the bottom
  (device 2's channel that of device 1 plus a multiple of its own, so that the smallest
  singular value over the slots is twice the accepted floor 1e-8), ``H_si`` at the top
  (scaled to the cap) and at the bottom (zero);
* the logistic harvester with each of a, b, p_sat at each end (the others Boshkovska's);
* the generation metadata that changes the draw (the K-factors, the area half width, the
  LOS model); a draw the ranges refuse (e.g. a common LOS at K-factor 1e6 makes h rank
  deficient) is recorded as ``invalid`` with its message, not run;
* with ``--propulsion``, the rotary-wing parameters at each end (off by default: solve
  takes them into account only once the NLP has the rotary-wing model).

Each corner is written as a scenario file and solved by a fresh process
``python -m casadi_uav solve --method joint --scenario-file F --out S --no-progress``, one at
a time, with a wall-time cap (``--timeout``, default 600 s; a process at the cap is killed and
recorded as ``timed_out``). Recorded per corner: the wall time (s, process start to exit), the
exit status, the solution's status, energy (J) and IPOPT iterations (from the solution file),
the number of warning lines on stderr (lines containing "warning", any case) and the last
stderr line. The JSON (``--out STEM`` writes ``STEM.json``) is written atomically
(``casadi_uav.io.write_json``) after every corner, so an interrupted run keeps what it
measured.

Usage::

    python benchmarks/ranges.py --out results/ranges             # every corner (~1 h)
    python benchmarks/ranges.py --quick --out results/ranges     # 4 corners (smoke test)
    python benchmarks/ranges.py --only T_low,h_high --out results/ranges_some
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np
from processes import CHILD_ENV, machine_info

from casadi_uav import Scenario, save_scenario
from casadi_uav.io import ScenarioFileError, read_json, write_json
from casadi_uav.scenario import (
    BOSHKOVSKA_LOGISTIC,
    FIELDS,
    MIN_CHANNEL_SINGULAR_VALUE,
    SIZE_LIMITS,
    FieldSpec,
)

#: Seed of the paper scenario every corner starts from.
SEED = 0
#: Relative step inside an open end of a range.
INSIDE = 1e-3
#: A channel scaled onto its cap ends this close below it (round-off of the scaling).
TOP = 1 - 1e-12
#: Corners of the quick run (cheap ones).
QUICK_CORNERS = ("T_low", "kappa_high", "harvester.a_high", "H_si_low")
#: Default wall-time cap of one solve process, s.
TIMEOUT = 600.0
#: A warning line of stderr.
WARNING_LINE = re.compile("warning", re.IGNORECASE)


def _inside(spec: FieldSpec, end: str) -> float:
    """The end ``end`` ("low"/"high") of a range, or just inside it when it is open."""
    if end == "low":
        if spec.low_in:
            return spec.low
        return spec.low + INSIDE if spec.low == 0 else spec.low * (1 + INSIDE)
    return spec.high if spec.high_in else spec.high * (1 - INSIDE)


def _generated(**kwargs) -> Callable[[], Scenario]:
    return lambda: Scenario.generate(SEED, **kwargs)


def _replaced(change: Callable[[Scenario], dict]) -> Callable[[], Scenario]:
    def build() -> Scenario:
        base = Scenario.generate(SEED)
        return base.replace(**change(base))
    return build


def _nearly_dependent(base: Scenario) -> dict:
    """h with device 2's channel that of device 1 plus a small multiple of its own, scaled so
    that the smallest singular value over the slots is twice the accepted floor."""
    def perturbed(eps: float) -> np.ndarray:
        h = np.array(base.h)
        h[:, 1] = h[:, 0] + eps * base.h[:, 1]
        return h

    probe = 1e-4  # small enough that s_min is linear in eps
    s_min = np.linalg.svd(perturbed(probe), compute_uv=False)[:, -1].min()
    return {"h": perturbed(probe * 2 * MIN_CHANNEL_SINGULAR_VALUE / s_min)}


def corners(include_propulsion: bool = False) -> dict[str, Callable[[], Scenario]]:
    """Every corner of the range table: name -> builder of its scenario (module docstring)."""
    out: dict[str, Callable[[], Scenario]] = {}
    for spec in FIELDS:
        name = spec.name
        if spec.group == "scenario" and spec.kind == "int":
            for end in ("low", "high"):
                value = int(_inside(spec, end))
                sizes = {name: value}
                if name == "K" and end == "high":
                    sizes["M"] = SIZE_LIMITS["M"]
                if name == "M" and end == "low":
                    sizes["K"] = 1
                out[f"{name}_{end}"] = _generated(**sizes)
        elif spec.group == "scenario" and spec.kind == "scalar":
            for end in ("low", "high"):
                out[f"{name}_{end}"] = _generated(**{name: _inside(spec, end)})
        elif name == "R":
            for end in ("low", "high"):
                out[f"R_{end}"] = _generated(R=_inside(spec, end))
        elif spec.entry == "|coordinate|":
            for end, sign in (("low", -1.0), ("high", 1.0)):
                out[f"{name}_{end}"] = _replaced(
                    lambda base, n=name, x=sign * spec.high: {
                        n: np.full_like(getattr(base, n), x)})
        elif name == "h":
            out["h_low"] = _replaced(_nearly_dependent)
            out["h_high"] = _replaced(lambda base, c=spec.high: {
                "h": base.h * (c * TOP / np.max(np.abs(base.h)))})
        elif name == "H_si":
            out["H_si_low"] = _replaced(lambda base: {"H_si": np.zeros_like(base.H_si)})
            out["H_si_high"] = _replaced(lambda base, c=spec.high: {
                "H_si": base.H_si * (c * TOP / np.max(np.abs(base.H_si)))})
        elif spec.group == "harvester" and spec.kind == "scalar":
            for end in ("low", "high"):
                out[f"{name}_{end}"] = _generated(
                    harvester={**BOSHKOVSKA_LOGISTIC, spec.key: _inside(spec, end)})
        elif name == "harvester.model":
            out["harvester.model_logistic"] = _generated(harvester=BOSHKOVSKA_LOGISTIC)
        elif spec.group == "propulsion" and spec.kind == "scalar" and include_propulsion:
            for end in ("low", "high"):
                out[f"{name}_{end}"] = _generated(
                    propulsion={"model": "rotary-wing", spec.key: _inside(spec, end)})
        elif name == "propulsion.model" and include_propulsion:
            out["propulsion.model_rotary-wing"] = _generated(propulsion={"model": "rotary-wing"})
        elif spec.group == "extras" and spec.kind == "scalar":
            for end in ("low", "high"):
                out[f"{name}_{end}"] = _generated(**{name: _inside(spec, end)})
        elif name == "los":
            out["los_steering"] = _generated(los="steering")
    return out


def run_corner(scenario_path: str, out_path: str, timeout: float) -> dict:
    """Solve one scenario file with ``casadi-uav solve --method joint`` in a fresh process.

    Returns
    -------
    dict
        ``wall`` (s), ``exit`` (None when killed at the cap), ``timed_out``, ``warnings``
        (stderr lines containing "warning"), ``last_stderr``, and from the solution file when
        written: ``status``, ``energy`` (J), ``iterations``, ``feasible``.
    """
    cmd = [sys.executable, "-m", "casadi_uav", "solve", "--method", "joint",
           "--scenario-file", scenario_path, "--out", out_path, "--no-progress"]
    env = dict(os.environ, **CHILD_ENV)
    with tempfile.TemporaryFile("w+b") as err:  # a file: a pipe could fill up
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env,
                                start_new_session=True)
        try:
            code = proc.wait(timeout=timeout)
            timed_out = False
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            code, timed_out = None, True
        wall = time.perf_counter() - start
        err.seek(0)
        stderr = err.read().decode(errors="replace")
    lines = [line for line in stderr.splitlines() if line.strip()]
    row = {"wall": wall, "exit": code, "timed_out": timed_out,
           "warnings": sum(1 for line in lines if WARNING_LINE.search(line)),
           "last_stderr": lines[-1][:300] if lines else ""}
    if not timed_out and os.path.exists(out_path):
        try:
            sol = read_json(out_path)
            row.update(status=sol.get("status"), energy=sol.get("energy"),
                       iterations=sol.get("iterations"), feasible=sol.get("feasible"))
        except ScenarioFileError as exc:
            row["status"] = f"unreadable: {exc}"
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="stem of the JSON written (.json added)")
    parser.add_argument("--quick", action="store_true",
                        help=f"only the corners {', '.join(QUICK_CORNERS)}")
    parser.add_argument("--only", default=None, help="comma-separated corner names")
    parser.add_argument("--timeout", type=float, default=TIMEOUT,
                        help=f"wall-time cap of one solve, s (default {TIMEOUT:g})")
    parser.add_argument("--propulsion", action="store_true",
                        help="also the corners of the rotary-wing propulsion parameters")
    args = parser.parse_args(argv)
    table = corners(args.propulsion)
    names = list(table)
    if args.quick:
        names = list(QUICK_CORNERS)
    if args.only:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in table]
    if unknown:
        parser.error(f"--only: unknown corner(s) {unknown}; known: {', '.join(table)}")
    path = args.out if args.out.endswith(".json") else args.out + ".json"
    data = {"machine": machine_info(), "quick": args.quick, "seed": SEED,
            "timeout": args.timeout, "command": "casadi-uav solve --method joint "
            "--scenario-file <corner> --no-progress", "rows": []}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            row = {"corner": name}
            try:
                scenario = table[name]()
            except ValueError as exc:
                row.update(status="invalid", message=str(exc))
            else:
                scenario_path = os.path.join(tmp, "scenario.json")
                out_path = os.path.join(tmp, "solution.json")
                if os.path.exists(out_path):
                    os.unlink(out_path)
                save_scenario(scenario, scenario_path)
                row.update(K=scenario.K, M=scenario.M, N=scenario.N)
                row.update(run_corner(scenario_path, out_path, args.timeout))
            data["rows"].append(row)
            write_json(path, data)  # after every corner: an interrupted run keeps its rows
            if row.get("status") == "invalid":
                print(f"{name:32s} invalid: {row['message']}", flush=True)
            elif row["timed_out"]:
                print(f"{name:32s} {row['wall']:7.1f} s timed out", flush=True)
            else:
                print(f"{name:32s} {row['wall']:7.1f} s exit {row['exit']} "
                      f"{row.get('status')!s:10s} E = {row.get('energy')} J, "
                      f"{row.get('iterations')} it, {row['warnings']} warning line(s)",
                      flush=True)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
