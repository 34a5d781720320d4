"""Issue 7, item 1: infeasible scenarios give status "infeasible" with a diagnosis, and the
example scripts and the CLI print it in one or two lines and exit with status 1."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from casadi_uav import Scenario, save_scenario
from casadi_uav.sca import solve_sca

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Demand far above what any device can harvest and send (certified bound ~4.5e3 bit).
IMPOSSIBLE_R_BITS = 1e6


@pytest.fixture(scope="module")
def impossible_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("inf") / "impossible.json"
    save_scenario(Scenario.generate(0, R=IMPOSSIBLE_R_BITS), path)
    return path


def test_sca_certified_infeasible_has_diagnosis():
    sol = solve_sca(Scenario.generate(0, R=IMPOSSIBLE_R_BITS))
    assert sol.status == "infeasible"
    diagnosis = sol.info["diagnosis"]
    assert diagnosis["certified"] is True
    assert diagnosis["devices_short"] == [0, 1, 2, 3]
    assert all(b < IMPOSSIBLE_R_BITS for b in diagnosis["certified_bits_upper"])
    assert "Infeasible (certified)" in diagnosis["message"]


@pytest.mark.slow
@pytest.mark.parametrize("script", ["solve_joint.py", "solve_sca.py"])
def test_example_prints_diagnosis_and_exits_1(script, impossible_file, tmp_path):
    out = tmp_path / "sol.json"
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "examples", script), "--quick", "--no-plot",
         "--scenario-file", str(impossible_file), "--out", str(out)],
        capture_output=True, text=True, timeout=300, env=dict(os.environ, MPLBACKEND="Agg"))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Infeasible (certified)" in proc.stdout
    assert "Traceback" not in proc.stderr
    saved = json.loads(out.read_text())
    assert saved["status"] == "infeasible"
    assert saved["info"]["diagnosis"]["devices_short"] == [0, 1, 2, 3]


@pytest.mark.slow
def test_cli_prints_diagnosis_and_exits_1(impossible_file, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "casadi_uav", "solve", "--method", "sca-paper",
         "--scenario-file", str(impossible_file), "--out", str(tmp_path / "s.json"),
         "--no-diagnose"],  # the cheap certified diagnosis is enough here
        capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Infeasible (certified)" in proc.stdout
    assert "Traceback" not in proc.stderr


def test_joint_certified_infeasible_is_not_solved_and_has_diagnosis():
    from casadi_uav.joint import solve_joint

    sol = solve_joint(Scenario.generate(0, R=IMPOSSIBLE_R_BITS))
    assert sol.status == "infeasible"
    assert sol.solver_status == "not started: certified infeasible"
    assert sol.info["infeasibility_certified"] is True
    assert sol.info["diagnosis"]["devices_short"] == [0, 1, 2, 3]


def test_joint_feasible_scenario_is_not_touched_by_the_diagnosis():
    from casadi_uav.joint import solve_joint

    sol = solve_joint(Scenario.generate(0))
    assert sol.status == "success"
    assert "diagnosis" not in sol.info
