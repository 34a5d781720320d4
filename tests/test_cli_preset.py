"""``--preset`` and ``--R`` on the command line (issue 27, item 3): solve, compare, montecarlo.

The preset's mission is ``Scenario.preset(name, seed, R=...)`` bit for bit, the other
overrides compose with it as with a generated scenario, and it excludes ``--scenario-file``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from casadi_uav import Scenario
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_OK, main
from casadi_uav.draws import decode_solution
from casadi_uav.io import load_solution, save_scenario


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.slow
def test_solve_preset_is_the_preset_scenario(tmp_path, capsys):
    out = tmp_path / "b1.json"
    code, _, err = run(["solve", "--method", "joint-hd", "--preset", "realistic", "--seed",
                        "3", "--R", "5e8", "--no-progress", "--out", str(out)], capsys)
    assert code == EXIT_OK, err
    sol = load_solution(out)
    assert sol.scenario.equals(Scenario.preset("realistic", 3, R=5e8))
    assert sol.scenario.propulsion.name == "rotary-wing"


@pytest.mark.slow
def test_preset_composes_with_overrides(tmp_path, capsys):
    out = tmp_path / "b1.json"
    code, _, err = run(["solve", "--method", "joint-hd", "--preset", "realistic", "--N", "4",
                        "--R", "2e8", "--t-move", "12", "--no-progress", "--out", str(out)], capsys)
    assert code == EXIT_OK, err
    scenario = load_solution(out).scenario
    assert scenario.equals(Scenario.preset("realistic", 0, R=2e8, N=4, t_move=12.0))
    assert scenario.extras["meta"]["overrides"] == ["N", "t_move"]


def test_R_on_the_paper_scenario_and_on_a_file(tmp_path, capsys):
    out = tmp_path / "b1.json"
    code, _, err = run(["solve", "--method", "benchmark1", "--N", "3", "--R", "100",
                        "--no-progress", "--out", str(out)], capsys)
    assert code == EXIT_OK, err
    assert load_solution(out).scenario.equals(Scenario.generate(0, N=3, R=100.0))
    path = tmp_path / "s.json"
    save_scenario(Scenario.generate(1, N=3), path)
    code, _, err = run(["solve", "--method", "benchmark1", "--scenario-file", str(path), "--R",
                        "120", "--no-progress", "--out", str(out)], capsys)
    assert code == EXIT_OK, err
    np.testing.assert_array_equal(load_solution(out).scenario.R, np.full(4, 120.0))


@pytest.mark.parametrize("argv, needle", [
    (["solve", "--method", "benchmark1", "--preset", "realistic", "--scenario-file", "x.json"],
     "--scenario-file"),
    (["compare", "--methods", "benchmark1", "--preset", "realistic", "--scenario-file",
      "x.json"], "--scenario-file"),
    (["solve", "--method", "benchmark1", "--preset", "nope"], "--preset"),
    (["solve", "--method", "benchmark1", "--R", "-1"], "--R"),
    (["solve", "--method", "benchmark1", "--R", "nan"], "--R"),
    (["solve", "--method", "benchmark1", "--preset", "realistic", "--K", "5"], "'K'"),
    (["montecarlo", "--preset", "realistic", "--scenario-file", "x.json"], "--scenario-file"),
    (["duplex", "--preset", "realistic"], "--preset"),
])
def test_bad_preset_input_exits_2(argv, needle, capsys):
    code, _, err = run(argv, capsys)
    assert code == EXIT_BAD_INPUT
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], err


@pytest.mark.slow
def test_compare_preset(tmp_path, capsys):
    code, _, err = run(["compare", "--methods", "joint-hd", "--preset",
                        "realistic", "--seed", "2", "--R", "2.5e8", "--no-progress", "--out",
                        str(tmp_path / "c")], capsys)
    assert code == EXIT_OK, err
    sol = load_solution(tmp_path / "c" / "solutions" / "joint-hd.json")
    assert sol.scenario.equals(Scenario.preset("realistic", 2, R=2.5e8))


@pytest.mark.slow
def test_montecarlo_preset(tmp_path, capsys):
    out = tmp_path / "mc"
    argv = ["montecarlo", "--preset", "realistic", "--seed", "4", "--n-seeds", "2", "--R",
            "2.5e8", "--methods", "joint-hd", "--serial", "--no-progress", "--out", str(out)]
    code, _, err = run(argv, capsys)
    assert code == EXIT_OK, err
    for seed in (4, 5):
        draw = json.loads((out / f"draw_{seed:06d}.json").read_text())
        assert draw["config"]["scenario"]["preset"] == "realistic"
        assert draw["config"]["scenario"]["sigma2"] < 1e-12  # the preset's, not the paper's
        record = draw["records"]["joint-hd"]
        sol = decode_solution(record["solution"], Scenario.preset("realistic", seed, R=2.5e8))
        assert sol.ok and sol.energy == pytest.approx(record["energy"], rel=1e-12)
    code, out_text, err = run(argv, capsys)  # resumes: the same configuration
    assert code == EXIT_OK, err
    assert "read back" in out_text or "read back" in err
