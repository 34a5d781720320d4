"""Tests of the ``casadi-uav`` command line: exit codes 0 / 1 / 2, messages, --help, files."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from casadi_uav import Scenario
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from casadi_uav.io import load_solution, read_csv, save_scenario, scenario_to_dict
from casadi_uav.methods import Method
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC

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


@pytest.mark.slow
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
    assert "stopped: converged" in stdout  # how IPOPT's last call ended
    assert os.path.getsize(out / "benchmark1_slots.png") > 0


@pytest.mark.slow
def test_solve_infeasible_exits_1(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    path = tmp_path / "weak.json"
    save_scenario(Scenario.generate(0, N=3, p_max=1e-3), path)  # far too little WPT power
    code, _, err = run(["solve", "--method", "benchmark1", "--scenario-file", str(path)], capsys)
    assert code == EXIT_FAILED
    assert "benchmark1" in _one_line_error(err)


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


# --------------------------------------------------------------------------- issue 21
@pytest.fixture
def logistic_file(tmp_path):
    path = tmp_path / "logistic.json"
    save_scenario(Scenario.generate(0, N=3, harvester=BOSHKOVSKA_LOGISTIC), path)
    return str(path)


@pytest.mark.parametrize("argv, needle", [
    (["solve", "--method", "sca-paper"], "--method"),
    (["compare", "--methods", "benchmark1,joint,sca-conservative"], "--methods"),
    (["sweep", "--t-values", "1,2", "--methods", "joint,sca-paper"], "--methods"),
])
def test_a_method_that_cannot_take_the_scenario_exits_2_before_solving(
        argv, needle, logistic_file, tmp_path, capsys, monkeypatch):
    solved = []
    monkeypatch.setattr(Method, "run", lambda self, *a, **k: solved.append(self.name))
    out = tmp_path / "out"
    code, _, err = run(argv + ["--scenario-file", logistic_file, "--out", str(out)], capsys)
    line = _one_line_error(err)
    assert code == EXIT_BAD_INPUT and needle in line and "logistic" in line, line
    assert solved == [] and not out.exists()


def test_duplex_refuses_a_design_that_cannot_take_a_harvester(tmp_path, capsys):
    out = tmp_path / "out"
    code, _, err = run(["duplex", "--quick", "--designs", "joint,joint-hd,sca-paper",
                        "--out", str(out)], capsys)
    line = _one_line_error(err)
    assert code == EXIT_BAD_INPUT and "--designs" in line and "sca-paper" in line
    assert not out.exists()


@pytest.mark.parametrize("argv, needle", [
    (["compare", "--methods", "joint,benchmark1,joint"], "--methods"),
    (["sweep", "--t-values", "1,2,1"], "--t-values"),
    (["sweep", "--t-min", "1", "--t-max", "1", "--t-points", "3"], "--t-points"),
    (["duplex", "--betas", "0.1,0.1"], "--betas"),
    (["duplex", "--designs", "joint"], "--designs"),
    (["duplex", "--starts", "3"], "--starts"),
    (["montecarlo", "--scheduler", "inproc://"], "--scheduler"),
])
def test_repeated_values_and_bad_study_options_exit_2(argv, needle, tmp_path, capsys):
    code, _, err = run(argv + ["--out", str(tmp_path / "out")], capsys)
    assert code == EXIT_BAD_INPUT and needle in _one_line_error(err)
    assert not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_exits_2_before_any_file(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "mc"
    code, _, err = run(["montecarlo", "--scheduler", "tcp://127.0.0.1:1", "--n-seeds", "1",
                        "--methods", "benchmark1", "--out", str(out)], capsys)
    line = _one_line_error(err)
    assert code == EXIT_BAD_INPUT and "--scheduler" in line and "127.0.0.1:1" in line
    assert not out.exists()


@pytest.mark.slow
def test_duplex_accepts_beta_zero_and_draws_its_figures_from_the_stored_solutions(
        tmp_path, capsys, monkeypatch):
    out = tmp_path / "duplex"
    argv = ["duplex", "--quick", "--betas", "0,0.001", "--harvesters", "linear", "--serial",
            "--no-progress", "--out", str(out)]
    code, stdout, _ = run(argv, capsys)
    assert code == EXIT_OK
    rows = read_csv(out / "duplex_summary.csv")
    assert [r["beta"] for r in rows] == [0.0, 0.001]
    first = {name: (out / name).read_bytes() for name in ("duplex.json", "duplex_draws.csv")}
    solved = []
    monkeypatch.setattr(Method, "run", lambda self, *a, **k: solved.append(self.name))
    code, stdout, _ = run(argv, capsys)
    assert code == EXIT_OK and solved == []  # no draw and no figure solved again
    assert {name: (out / name).read_bytes() for name in first} == first
    assert (out / "duplex_slots.png").stat().st_size > 0


@pytest.mark.slow
def test_a_later_successful_compare_removes_the_failed_copies(tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = tmp_path / "cmp"
    weak = tmp_path / "weak.json"
    save_scenario(Scenario.generate(0, N=3, p_max=1e-3), weak)
    good = ["compare", "--methods", "benchmark1", "--N", "3", "--out", str(out)]
    assert run(good, capsys)[0] == EXIT_OK
    figure = (out / "fig1_trajectories.png").read_bytes()
    code, _, _ = run(["compare", "--methods", "benchmark1", "--scenario-file", str(weak),
                      "--out", str(out)], capsys)
    assert code == EXIT_FAILED and (out / "comparison.failed.json").is_file()
    assert (out / "fig1_trajectories.png").read_bytes() == figure  # figures belong to a set
    assert run(good, capsys)[0] == EXIT_OK
    assert not (out / "comparison.failed.json").exists()
    assert not (out / "comparison.failed.csv").exists()
    # solve: the failed copy next to a solution goes when a later solve succeeds
    sol = out / "b1.json"
    good = ["solve", "--method", "benchmark1", "--N", "3", "--out", str(sol)]
    assert run(good, capsys)[0] == EXIT_OK
    assert run(["solve", "--method", "benchmark1", "--scenario-file", str(weak), "--no-diagnose",
                "--out", str(sol)], capsys)[0] == EXIT_FAILED
    assert (out / "b1.failed.json").is_file() and load_solution(sol).ok
    assert run(good, capsys)[0] == EXIT_OK and not (out / "b1.failed.json").exists()


def _results_folder(tmp_path, capsys):
    out = tmp_path / "res"
    assert run(["compare", "--methods", "benchmark1,benchmark2", "--N", "3", "--out",
                str(out)], capsys)[0] == EXIT_OK
    return out


@pytest.mark.slow
@pytest.mark.parametrize("edit, field", [
    (lambda obj: obj.update(method="/../../../x/PWNED"), "'method'"),
    (lambda obj: obj.update(iterations=math.inf), "benchmark1.json"),
    (lambda obj: obj["scenario"].update(p_max=9.0), "'scenario'"),
])
def test_figures_refuses_solution_files_that_do_not_validate(edit, field, tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = _results_folder(tmp_path, capsys)
    path = out / "solutions" / "benchmark1.json"
    obj = json.loads(path.read_text())
    edit(obj)
    path.write_text(json.dumps(obj))
    figs = tmp_path / "figs"
    code, _, err = run(["figures", "--results", str(out), "--out", str(figs)], capsys)
    line = _one_line_error(err)
    assert code == EXIT_BAD_INPUT and field in line and "benchmark1.json" in line, line
    assert not figs.exists() or os.listdir(figs) == []


@pytest.mark.parametrize("change, field", [({"t_move": "abc"}, "rows[1].t_move"),
                                           ({"energy": -5.0}, "rows[1].energy")])
def test_figures_refuses_a_sweep_file_that_does_not_validate(change, field, tmp_path, capsys):
    pytest.importorskip("casadi_uav.joint")
    out = tmp_path / "sw"
    assert run(["sweep", "--t-values", "0.8,1.6", "--methods", "benchmark2", "--N", "3",
                "--out", str(out), "--no-progress"], capsys)[0] == EXIT_OK
    obj = json.loads((out / "sweep.json").read_text())
    obj["rows"][1].update(change)
    (out / "sweep.json").write_text(json.dumps(obj))
    code, _, err = run(["figures", "--results", str(out), "--out", str(tmp_path / "f")],
                       capsys)
    line = _one_line_error(err)
    assert code == EXIT_BAD_INPUT and field in line and "sweep.json" in line, line
