"""End-to-end test of examples/solve_joint.py."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from casadi_uav import load_solution

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "examples", "solve_joint.py")
#: Agreement of the energy written in the JSON with the evaluator, J (exact round trip).
ABS_TOL_ENERGY = 1e-12
#: Wall-clock guard against a hung subprocess, s (not a timing assertion).
SUBPROCESS_TIMEOUT = 300


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT, cwd=ROOT)


@pytest.mark.slow
def test_quick_run_writes_feasible_solution(tmp_path):
    out = tmp_path / "joint.json"
    proc = _run("--quick", "--no-plot", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "benchmark1" in proc.stdout and "benchmark2" in proc.stdout
    sol = load_solution(out)
    assert sol.method == "joint"
    assert sol.status == "success"
    assert sol.feasible
    import json

    stored = json.loads(out.read_text())
    assert stored["energy"] == pytest.approx(sol.report.energy, abs=ABS_TOL_ENERGY)


@pytest.mark.slow
def test_bad_input_exits_2(tmp_path):
    proc = _run("--scenario-file", str(tmp_path / "missing.json"), "--no-plot",
                "--out", str(tmp_path / "x.json"))
    assert proc.returncode == 2
    assert "missing.json" in proc.stderr
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    proc = _run("--scenario-file", str(bad), "--no-plot", "--out", str(tmp_path / "x.json"))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1
    proc = _run("--t-move", "0", "--no-plot", "--out", str(tmp_path / "x.json"))
    assert proc.returncode == 2
