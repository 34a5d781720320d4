"""Tests of the ``casadi-uav`` command line: exit codes 0 / 1 / 2, messages, --help, files."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from casadi_uav import Scenario
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from casadi_uav.io import load_solution, read_csv, save_scenario, scenario_to_dict

#: The energy a `solve` writes must be the evaluator's, exactly (JSON floats round-trip).
REL_TOL_ENERGY = 1e-12
SUBCOMMANDS = ("solve", "compare", "sweep", "montecarlo", "duplex", "figures")


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _one_line_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_help_of_each_subcommand(sub, capsys):
    with pytest.raises(SystemExit) as exc:
        main([sub, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"casadi-uav {sub}" in out and "--out" in out and "--seed" in out


@pytest.mark.parametrize("argv, needle", [
    (["solve", "--method", "nope"], "--method"),
    (["solve"], "--method"),
    (["solve", "--method", "joint", "--K", "5"], "'K'"),
    (["solve", "--method", "joint", "--N", "0"], "--N"),
    (["solve", "--method", "joint", "--t-move", "-1"], "--t-move"),
    (["compare", "--methods", "joint,bogus"], "bogus"),
    (["sweep", "--t-values", "1,abc"], "--t-values"),
    (["frobnicate"], "frobnicate"),
    ([], "required"),
])
def test_bad_options_exit_2_with_one_line(argv, needle, capsys):
    code, _, err = run(argv, capsys)
    assert code == EXIT_BAD_INPUT
    assert needle in _one_line_error(err)


def test_bad_scenario_files_exit_2(tmp_path, capsys):
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{not json")
    code, _, err = run(["solve", "--method", "benchmark1", "--scenario-file", str(bad_json)],
                       capsys)
    assert code == EXIT_BAD_INPUT
    line = _one_line_error(err)
    assert "--scenario-file" in line and "malformed JSON" in line

    obj = scenario_to_dict(Scenario.generate(0, N=3))
    obj["p_max"] = -1.0
    invalid = tmp_path / "invalid.json"
    invalid.write_text(json.dumps(obj))
    code, _, err = run(["solve", "--method", "benchmark1", "--scenario-file", str(invalid)],
                       capsys)
    assert code == EXIT_BAD_INPUT and "'p_max'" in _one_line_error(err)

    del obj["h"]
    obj["p_max"] = 10.0
    invalid.write_text(json.dumps(obj))
    code, _, err = run(["solve", "--method", "benchmark1", "--scenario-file", str(invalid)],
                       capsys)
    assert code == EXIT_BAD_INPUT and "h" in _one_line_error(err)

    code, _, err = run(["solve", "--method", "joint", "--scenario-file",
                        str(tmp_path / "missing.json")], capsys)
    assert code == EXIT_BAD_INPUT and "not found" in _one_line_error(err)

    code, _, err = run(["solve", "--method", "joint", "--N", "3", "--scenario-file",
                        str(bad_json)], capsys)
    assert code == EXIT_BAD_INPUT and "--N" in _one_line_error(err)


def test_debug_shows_traceback(tmp_path, capsys):
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("[1,")
    code, _, err = run(["solve", "--method", "joint", "--scenario-file", str(bad_json),
                        "--debug"], capsys)
    assert code == EXIT_BAD_INPUT and "Traceback" in err


def test_solve_success_writes_solution(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = tmp_path / "res"
    out.mkdir()
    code, stdout, _ = run(["solve", "--method", "benchmark1", "--N", "3", "--seed", "2",
                           "--out", str(out), "--plot"], capsys)
    assert code == EXIT_OK
    sol = load_solution(out / "benchmark1.json")
    assert sol.ok and sol.method == "benchmark1"
    with open(out / "benchmark1.json") as fh:
        stored = json.load(fh)
    assert stored["energy"] == pytest.approx(sol.energy, rel=REL_TOL_ENERGY)
    assert "benchmark1" in stdout and "success" in stdout
    assert os.path.getsize(out / "benchmark1_slots.png") > 0


def test_solve_infeasible_exits_1(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    path = tmp_path / "weak.json"
    save_scenario(Scenario.generate(0, N=3, p_max=1e-3), path)  # far too little WPT power
    code, _, err = run(["solve", "--method", "benchmark1", "--scenario-file", str(path)], capsys)
    assert code == EXIT_FAILED
    assert "benchmark1" in _one_line_error(err)


def test_compare_and_figures(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = tmp_path / "cmp"
    code, _, _ = run(["compare", "--methods", "joint,benchmark1,benchmark2", "--N", "3",
                      "--out", str(out)], capsys)
    assert code == EXIT_OK
    rows = {r["method"]: r for r in read_csv(out / "comparison.csv")}
    assert set(rows) == {"joint", "benchmark1", "benchmark2"}
    assert all(r["feasible"] for r in rows.values())
    assert os.path.getsize(out / "fig1_trajectories.png") > 0
    figs = tmp_path / "figs"
    code, stdout, _ = run(["figures", "--results", str(out), "--out", str(figs)], capsys)
    assert code == EXIT_OK
    assert {"fig1_trajectories.png", "energy_breakdown.pdf", "slots_joint.png"} <= set(
        os.listdir(figs))
    code, _, err = run(["figures", "--results", str(tmp_path / "nothing")], capsys)
    assert code == EXIT_BAD_INPUT and "--results" in _one_line_error(err)


def test_sweep_command_writes_table_and_fig2(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = tmp_path / "sw"
    code, _, _ = run(["sweep", "--t-values", "0.8,1.6", "--methods", "joint,benchmark2",
                      "--N", "3", "--out", str(out), "--no-progress"], capsys)
    assert code == EXIT_OK
    rows = read_csv(out / "sweep.csv")
    assert sorted({r["t_move"] for r in rows}) == [0.8, 1.6]
    assert os.path.getsize(out / "fig2_energy_vs_t.png") > 0


def test_python_dash_m_and_console_script():
    proc = subprocess.run([sys.executable, "-m", "casadi_uav", "montecarlo", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "--scheduler" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "casadi_uav", "solve", "--method", "x"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == EXIT_BAD_INPUT
    assert proc.stderr.count("\n") == 1 and "--method" in proc.stderr


def test_montecarlo_command_resumes(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = tmp_path / "mc"
    argv = ["montecarlo", "--n-seeds", "2", "--seed", "5", "--N", "3", "--methods",
            "benchmark1,benchmark2", "--serial", "--no-progress", "--out", str(out)]
    code, stdout, _ = run(argv, capsys)
    assert code == EXIT_OK and "2 draws solved, 0 read back" in stdout
    # the same study with the methods in another order: the same configuration, resumed
    again = [("benchmark2,benchmark1" if a == "benchmark1,benchmark2" else a) for a in argv]
    code, stdout, _ = run(again, capsys)
    assert code == EXIT_OK and "0 draws solved, 2 read back" in stdout
    rows = {r["method"]: r for r in read_csv(out / "summary.csv")}
    assert rows["benchmark1"]["wins"] + rows["benchmark2"]["wins"] == 2
    code, _, err = run(argv[:-2] + ["--scenario-file", "x.json"], capsys)
    assert code == EXIT_BAD_INPUT and "--scenario-file" in _one_line_error(err)


def test_reproduce_paper_quick(tmp_path):
    pytest.importorskip("casadi_uav.joint")
    pytest.importorskip("casadi_uav.sca")
    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "examples", "reproduce_paper.py")
    proc = subprocess.run([sys.executable, script, "--quick", "--no-progress", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for stem in ("fig1_trajectories", "fig2_energy_vs_t", "fig3_convergence"):
        for ext in (".png", ".pdf"):
            assert os.path.getsize(tmp_path / f"{stem}{ext}") > 0
    rows = {r["method"]: r for r in read_csv(tmp_path / "comparison.csv")}
    assert set(rows) == {"joint", "sca-paper", "benchmark1", "benchmark2"}
    assert "complete outer loops" in proc.stdout


def test_duplex_command_quick(tmp_path, capsys):
    out = tmp_path / "duplex"
    code, stdout, _ = run(["duplex", "--quick", "--serial", "--no-progress", "--out", str(out)],
                          capsys)
    assert code == EXIT_OK
    assert "joint pays against joint-hd" in stdout
    for name in ("duplex.json", "duplex_summary.csv", "duplex_ratio.png", "duplex_slots.pdf"):
        assert (out / name).is_file()
    rows = read_csv(out / "duplex_summary.csv")
    assert {r["harvester"] for r in rows} == {"linear", "logistic"}
    code, _, err = run(["duplex", "--quick", "--harvesters", "cubic"], capsys)
    assert code == EXIT_BAD_INPUT and "cubic" in _one_line_error(err)
