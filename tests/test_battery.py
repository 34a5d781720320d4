"""A battery (issue 27, item 2): ``--battery-wh``, the state of charge, the verdict with a
battery, and the certified battery bound (docs/formulation.md, section 7.5).

The solves here are the paper's scenario (fast); the realistic preset's are marked slow.
"""

from __future__ import annotations

import json

import pytest

from casadi_uav import Scenario
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_OK, build_parser, main
from casadi_uav.cli import _generated as cli_generated
from casadi_uav.cli import _scenario as cli_scenario
from casadi_uav.io import save_scenario

WH = 3600.0  # J per Wh


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def parsed(argv):
    args = build_parser().parse_args(argv)
    args.started = 0.0
    return args


# --------------------------------------------------------------------------- the CLI flag
@pytest.mark.parametrize("command", [["solve", "--method", "benchmark1"],
                                     ["compare", "--methods", "benchmark1"],
                                     ["sweep", "--methods", "benchmark1"],
                                     ["montecarlo", "--methods", "benchmark1"]])
def test_battery_flag_becomes_a_scenario_override(command):
    """solve, compare, sweep, montecarlo: --battery-wh is the generated scenario's (and the
    preset's) battery_wh, as --T-max is its T_max."""
    args = parsed([*command, "--N", "3", "--battery-wh", "2.5"])
    assert cli_generated(args)["battery_wh"] == 2.5
    assert cli_scenario(args).equals(Scenario.generate(0, N=3, battery_wh=2.5))
    args = parsed([*command, "--preset", "realistic", "--seed", "1", "--battery-wh", "30"])
    assert cli_scenario(args).equals(Scenario.preset("realistic", 1, battery_wh=30.0))
    assert "battery_wh" not in cli_generated(parsed([*command, "--N", "3"]))


def test_battery_flag_applies_to_a_scenario_file(tmp_path):
    path = tmp_path / "s.json"
    save_scenario(Scenario.generate(1, N=3), path)
    args = parsed(["solve", "--method", "benchmark1", "--scenario-file", str(path),
                   "--battery-wh", "7"])
    assert cli_scenario(args).battery_wh == 7.0
    assert cli_scenario(parsed(["solve", "--method", "benchmark1", "--scenario-file",
                                str(path)])).battery_wh is None


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan", "1e7", "full"])
@pytest.mark.parametrize("command", [["solve", "--method", "benchmark1"],
                                     ["montecarlo", "--methods", "benchmark1"]])
def test_bad_battery_exits_2(command, value, capsys):
    code, _, err = run([*command, "--battery-wh", value], capsys)
    assert code == EXIT_BAD_INPUT
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "--battery-wh" in lines[0], err


def test_montecarlo_and_sweep_record_the_battery(tmp_path, capsys):
    out = tmp_path / "mc"
    code, _, err = run(["montecarlo", "--N", "3", "--n-seeds", "1", "--methods", "benchmark1",
                        "--serial", "--no-progress", "--battery-wh", "1", "--out", str(out)],
                       capsys)
    assert code == EXIT_OK, err
    draw = json.loads((out / "draw_000000.json").read_text())
    assert draw["config"]["scenario"]["battery_wh"] == 1.0
