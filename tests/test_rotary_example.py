"""End-to-end test of examples/rotary_wing.py --quick (the README's "A rotary-wing UAV")."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

from casadi_uav import load_scenario, load_solution
from casadi_uav.io import read_csv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "examples", "rotary_wing.py")
#: Wall-clock guard against a hung subprocess, s (not a timing assertion).
SUBPROCESS_TIMEOUT = 300
#: Relative agreement of sums and round trips of evaluator numbers (round-off only).
REL_TOL = 1e-9
#: Agreement of a flight speed with the speed limit, m/s (IPOPT's constraint tolerance).
SPEED_TOL = 1e-6
#: Agreement of the flight energy with its value at the speed limit, J.
FLIGHT_TOL = 1e-3

# Zeng, Xu, Zhang (IEEE TWC 2019), Table I, written out here, independent of the package.
P0, PI, U_TIP, V0, D0, RHO, SOLIDITY, AREA = 79.86, 88.63, 120.0, 4.03, 0.6, 1.225, 0.05, 0.503


def published_power(v: float) -> float:
    """Their eq. (12), as printed, W."""
    return (P0 * (1 + 3 * v**2 / U_TIP**2)
            + PI * math.sqrt(math.sqrt(1 + v**4 / (4 * V0**4)) - v**2 / (2 * V0**2))
            + 0.5 * D0 * RHO * SOLIDITY * AREA * v**3)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rotary") / "study"
    proc = subprocess.run([sys.executable, SCRIPT, "--quick", "--out", str(out)],
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def _rows(out, name):
    return read_csv(out / name)


def _row(rows, **match):
    found = [r for r in rows if all(r[k] == v for k, v in match.items())]
    assert len(found) == 1, match
    return found[0]


@pytest.mark.slow
def test_paper_scenario_energy_split(quick_run):
    out, _ = quick_run
    rows = _rows(out, "paper_rows.csv")
    T, N, t_move, v_max = 60.0, 8, 1.0, 10.0  # Section V, t = 1 s
    for r in rows:
        assert r["status"] == "success", r
        assert r["energy"] == pytest.approx(r["hover"] + r["flights"] + r["wpt"], rel=REL_TOL)
        assert r["hover"] == (0.0 if r["model"] == "quadratic"
                              else pytest.approx(published_power(0.0) * T, rel=REL_TOL))
    rotary = _row(rows, model="rotary-wing", method="joint")
    # P(V) falls on [0, 10.2] m/s: every optimal flight runs at the paper's V_max.
    assert rotary["speed_min"] == pytest.approx(v_max, abs=SPEED_TOL)
    assert rotary["speed_max"] == pytest.approx(v_max, abs=SPEED_TOL)
    assert rotary["flights"] == pytest.approx((N + 1) * t_move * published_power(v_max),
                                              abs=FLIGHT_TOL)
    # The trajectory planned with (12) flies slowly, so the rotary-wing UAV pays more.
    planned = _row(rows, model="rotary-wing", method="joint planned with (12)")
    assert planned["speed_max"] < v_max / 2
    assert planned["flights"] > rotary["flights"] + 100.0
    assert planned["wpt"] == pytest.approx(_row(rows, model="quadratic", method="joint")["wpt"],
                                           rel=REL_TOL)
    for method in ("benchmark1", "benchmark2"):
        assert _row(rows, model="rotary-wing", method=method)["energy"] > rotary["energy"]


@pytest.mark.slow
def test_realistic_mission_files(quick_run):
    out, _ = quick_run
    (row,) = _rows(out, "realistic_rows.csv")
    assert row["status"] == "success"
    assert row["speed_max"] <= 20.0 + SPEED_TOL
    assert row["wpt"] > 0.0
    assert row["hover"] == pytest.approx(published_power(0.0) * 480.0, rel=REL_TOL)
    stem = f"realistic_seed0_R{row['R'] / 1e9:g}Gbit"
    sol = load_solution(out / "solutions" / f"{stem}_optimised.json")  # re-evaluated on load
    assert sol.status == "success" and sol.method == "joint-hd"
    assert sol.report.energy == pytest.approx(row["energy"], rel=REL_TOL)
    scenario = load_scenario(out / "scenarios" / f"{stem}.json")
    assert scenario.propulsion.model == "rotary-wing"
    wavelength = 299_792_458.0 / 915e6
    assert scenario.extras["channel_gain"] == pytest.approx(
        (wavelength / (4 * math.pi)) ** 2, rel=REL_TOL)
    assert scenario.extras["meta"]["preset"] == "realistic"
    # -174 dBm/Hz + 60 dB (1 MHz) + 6 dB noise figure = -108 dBm.
    assert scenario.sigma2 == pytest.approx(10 ** (-10.8) * 1e-3, rel=REL_TOL)
    text = (out / "rotary_wing.md").read_text()
    assert "| rotary-wing | joint |" in text and "| optimised |" in text
    for name in ("rotary_power", "rotary_trajectories", "realistic_trajectories",
                 "realistic_sweep"):
        for ext in ("png", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 0


@pytest.mark.slow
def test_bad_out_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = subprocess.run([sys.executable, SCRIPT, "--quick", "--out", str(blocker)],
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT, cwd=ROOT)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--out" in proc.stderr
