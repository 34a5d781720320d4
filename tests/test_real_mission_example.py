"""End-to-end test of examples/real_mission.py --quick (the README's "Real missions")."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys

import pytest

from casadi_uav import load_scenario, load_solution

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "examples", "real_mission.py")
#: Wall-clock guard against a hung subprocess, s (not a timing assertion).
SUBPROCESS_TIMEOUT = 600
#: Relative agreement of evaluator numbers after a round trip (round-off only).
REL_TOL = 1e-9
#: Relative slack of the mission-time cap (IPOPT's constraint tolerance).
CAP_TOL = 1e-6
METHODS = ("joint-hd fixed", "joint-hd free", "benchmark-fhc", "benchmark1", "benchmark2")
STATUSES = ("success", "feasible", "failed", "infeasible")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("real_mission") / "study"
    proc = subprocess.run([sys.executable, SCRIPT, "--quick", "--median-channel", "--out",
                           str(out)], capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "results.json").read_text())
    return out, proc, data


def _row(rows, **match):
    found = [r for r in rows if all(r[k] == v for k, v in match.items())]
    assert len(found) == 1, match
    return found[0]


@pytest.mark.slow
def test_every_row_is_the_evaluators(quick_run):
    out, proc, data = quick_run
    rows = data["rows"]
    assert data["settings"]["seeds"] == [0] and data["settings"]["T_max"] == 570.0
    per_slot = [r for r in rows if r["channel"] == "per-slot"]
    assert len(per_slot) == len(METHODS) * len(data["settings"]["demands"])
    for r in rows:
        assert r["status"] in STATUSES
        sol = load_solution(out / r["file"])  # re-evaluated on load
        assert sol.status == r["status"]
        assert sol.energy == pytest.approx(r["energy"], rel=REL_TOL)
        rep = sol.report
        assert rep.hover_energy == pytest.approx(r["hover"], rel=REL_TOL)
        assert rep.wpt_energy == pytest.approx(r["wpt"], rel=REL_TOL, abs=1e-12)
        assert r["energy"] == pytest.approx(r["hover"] + r["flights"] + r["wpt"], rel=REL_TOL)
        assert rep.mission_time == pytest.approx(r["mission_time"], rel=REL_TOL)
        # The hover energy is P(0) x the hover seconds (rotary-wing, P(0) = 168.49 W).
        assert r["hover"] == pytest.approx(168.49 * r["hover_time"], rel=1e-4)
        # The printed line carries the evaluator's energy and the status.
        assert f"{r['status']:10s} E = {r['energy']:.7g} J" in proc.stdout
        assert sol.scenario.durations == r["durations"]
        scenario = load_scenario(out / r["file"].replace("solutions/", "scenarios/"))
        assert scenario.equals(sol.scenario)


@pytest.mark.slow
def test_free_beats_fixed_within_t_max(quick_run):
    _, _, data = quick_run
    rows = data["rows"]
    for channel in ("per-slot", "median"):
        for demand in data["settings"]["demands"]:
            fixed = _row(rows, channel=channel, R=demand, method="joint-hd fixed")
            free = _row(rows, channel=channel, R=demand, method="joint-hd free")
            assert free["status"] == "success", free
            assert fixed["status"] in ("success", "feasible"), fixed
            assert free["energy"] <= fixed["energy"]
            assert free["mission_time"] <= free["T_max"] * (1 + CAP_TOL)
            assert fixed["mission_time"] == pytest.approx(570.0, rel=REL_TOL)
            assert fixed["hover_time"] == pytest.approx(480.0, rel=REL_TOL)
    # The free mission at 0.25 Gbit lasts far less than T_max: a fifth of the fixed energy.
    free = _row(rows, channel="per-slot", R=2.5e8, method="joint-hd free")
    fixed = _row(rows, channel="per-slot", R=2.5e8, method="joint-hd fixed")
    assert free["energy"] < 0.25 * fixed["energy"] and not free["T_max_binds"]
    # A valid fly-hover-communicate mission costs no less than the joint NLP's.
    for r in rows:
        if r["method"] == "benchmark-fhc" and r["status"] == "success":
            joint = _row(rows, channel=r["channel"], R=r["R"], method="joint-hd free")
            assert joint["energy"] <= r["energy"]
            assert r["mission_time"] <= r["T_max"] * (1 + CAP_TOL)


@pytest.mark.slow
def test_median_channel_is_one_slot_everywhere(quick_run):
    out, _, data = quick_run
    row = _row(data["rows"], channel="median", R=1e9, method="joint-hd free")
    sc = load_scenario(out / row["file"].replace("solutions/", "scenarios/"))
    assert all((sc.h[n] == sc.h[0]).all() and (sc.H_si[n] == sc.H_si[0]).all()
               for n in range(sc.N))


@pytest.mark.slow
def test_files_and_figures(quick_run):
    out, _, _ = quick_run
    text = (out / "real_mission.md").read_text()
    assert "| joint-hd free |" in text and "Free / fixed energy" in text
    for name in ("energy_vs_demand", "mission_time_vs_demand", "trajectories", "energy_split"):
        for ext in ("png", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 0


def _example():
    """The example as a module (its main runs in-process: no subprocess start-up)."""
    spec = importlib.util.spec_from_file_location("real_mission_example", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bad_input_exits_2(tmp_path, capsys):
    example = _example()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert example.main(["--quick", "--out", str(blocker)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err
    for bad in (["--battery-wh", "-1"], ["--battery-wh", "nan"], ["--seeds", "0"]):
        with pytest.raises(SystemExit) as exc:
            example.main([*bad, "--out", str(tmp_path / "o")])
        assert exc.value.code == 2
        assert bad[0] in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
