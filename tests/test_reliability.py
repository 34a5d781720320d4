"""Reliability (issues 14, 21): Ctrl-C, SIGTERM, SIGHUP, a full disk, failed re-runs and
unwritable outputs never cost a result and never leave a half-replaced result set; infeasible
demands are answered quickly; resumed Monte-Carlo draws are re-verified; no name read from a
file becomes a path outside the output folder.

Signals are real: the commands run as subprocesses (``python -m casadi_uav``) and get a real
SIGINT, SIGTERM or SIGHUP (to the process, or to its process group as a terminal does) or
SIGKILL. Read-only folders are real: a read-only tmpfs mount where this machine allows it
(tests run as root, for whom permission bits do not count), else a folder under /sys, where
nobody can create files. A full disk is real: a small tmpfs (or a loop-mounted ext4 image)
where this machine allows mounting, else those tests are skipped with the reason.
"""

from __future__ import annotations

import errno
import glob
import json
import os
import signal
import stat
import subprocess
import sys
import tempfile
import time

import pytest
from test_sweep import hand_solve  # the cheap constructive stand-in of the solvers

from casadi_uav import METHODS, Scenario
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, main
from casadi_uav.diagnosis import diagnose
from casadi_uav.draws import DRAW_FORMAT, draw_path
from casadi_uav.interrupts import NOTHING_WRITTEN, Interrupted
from casadi_uav.interrupts import report as report_interrupt
from casadi_uav.io import (
    OutputPathError,
    ResultSet,
    ResultSetError,
    check_output_file,
    check_output_folder,
    deferred_interrupt,
    path_inside,
    read_json,
    safe_file_name,
    save_scenario,
    write_csv,
    write_json,
)
from casadi_uav.montecarlo import StudyInterrupted, monte_carlo
from casadi_uav.output import PREVIOUS_SUFFIX, STAGED_SUFFIX
from casadi_uav.plotting import plot_energy_vs_t
from casadi_uav.sca import solve_sca

#: Seconds within which an interrupted command must have exited.
INTERRUPT_LATENCY = 5.0
#: Seconds within which the pool workers must be gone after the parent is killed.
ORPHAN_LATENCY = 5.0
#: Seconds a subprocess may take to reach the point where it is interrupted.
STARTUP_TIMEOUT = 60.0
#: Slack of the time budgets of the diagnosis (process start-up, the last capped solve), s.
BUDGET_SLACK = 3.0

MODULE = [sys.executable, "-m", "casadi_uav"]
#: The repository root (the examples live in ROOT/examples).
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def folder_bytes(folder) -> dict[str, bytes]:
    return {name: open(os.path.join(folder, name), "rb").read()
            for name in sorted(os.listdir(folder))
            if os.path.isfile(os.path.join(folder, name))}


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def wait_for(predicate, timeout: float = STARTUP_TIMEOUT, step: float = 0.05) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting")
        time.sleep(step)


def interrupt(proc: subprocess.Popen, *, group: bool = False, sig: int = signal.SIGINT
              ) -> tuple[int, float]:
    """Send ``sig`` (to the process or its group); return (exit status, seconds to exit)."""
    sent = time.monotonic()
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    code = proc.wait(timeout=30)
    return code, time.monotonic() - sent


class StderrReader:
    """Non-blocking reader of a subprocess' stderr (to wait for its progress bar)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.text = proc, ""
        os.set_blocking(proc.stderr.fileno(), False)

    def has(self, needle: str) -> bool:
        chunk = self.proc.stderr.read()
        if chunk:
            self.text += chunk.decode(errors="replace")
        return needle in self.text


# --------------------------------------------------------------------------- item 1: Ctrl-C
#: Each interrupt signal, its exit status and the first word(s) of its one-line message.
SIGNALS = [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated (SIGTERM)"),
           (signal.SIGHUP, 129, "hung up (SIGHUP)")]


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", SIGNALS, ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_during_a_sweep_keeps_the_complete_sweep(sig, status, word, tmp_path):
    """SIGTERM and SIGHUP stop IPOPT as Ctrl-C does (issue 21 item 3)."""
    out = tmp_path / "sweep"
    base = MODULE + ["sweep", "--t-values", "0.8,1.6", "--methods", "joint,benchmark2",
                     "--out", str(out)]
    first = subprocess.run(base + ["--N", "3", "--no-progress"], capture_output=True,
                           timeout=120)
    assert first.returncode == EXIT_OK, first.stderr[-2000:]
    before = folder_bytes(out)
    assert {"sweep.json", "sweep.csv", "fig2_energy_vs_t.png"} <= set(before)
    # N = 256: each joint solve lasts ~2 s, so the interrupt comes during IPOPT
    proc = subprocess.Popen(base + ["--N", "256"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    reader = StderrReader(proc)
    wait_for(lambda: reader.has("sweep t"))
    time.sleep(0.5)
    code, latency = interrupt(proc, sig=sig)
    reader.has("")
    assert code == status, reader.text
    assert latency < INTERRUPT_LATENCY
    last = reader.text.strip().splitlines()[-1]
    assert last == f"{word}: {NOTHING_WRITTEN}", reader.text
    assert "Traceback" not in reader.text
    assert folder_bytes(out) == before  # byte for byte


@pytest.mark.slow
def test_ctrl_c_during_an_sca_solve_leaves_the_solution_file(tmp_path):
    """The SCA (cvxpy + Clarabel) is interrupted too; the existing --out file stays."""
    target = tmp_path / "sca.json"
    target.write_text('{"placeholder": true}\n')
    proc = subprocess.Popen(MODULE + ["solve", "--method", "sca-paper", "--N", "64", "--out",
                                      str(target)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    time.sleep(4.0)  # imports, then the SCA (well over 10 s at N = 64)
    assert proc.poll() is None, "the SCA finished before the interrupt"
    code, latency = interrupt(proc)
    assert code == EXIT_INTERRUPTED and latency < INTERRUPT_LATENCY
    assert target.read_text() == '{"placeholder": true}\n'
    assert sorted(os.listdir(tmp_path)) == ["sca.json"]  # no temporary or .failed file


@pytest.mark.usefixtures("interactive_signals")
def test_an_interrupt_while_writing_waits_for_the_whole_set(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupt():
            write_json(tmp_path / "a.json", {"a": 1})
            signal.raise_signal(signal.SIGINT)  # to this thread: no other may take it
            time.sleep(0.1)  # the handler runs here: no KeyboardInterrupt inside the block
            write_json(tmp_path / "b.json", {"b": 2})
    assert read_json(tmp_path / "a.json") == {"a": 1}
    assert read_json(tmp_path / "b.json") == {"b": 2}
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# --------------------------------------------------------------------------- items 3, 4
@pytest.mark.slow
def test_ctrl_c_to_a_parallel_montecarlo_cancels_pending_and_keeps_finished(tmp_path):
    out = tmp_path / "mc"
    argv = ["montecarlo", "--N", "128", "--methods", "joint", "--n-seeds", "8", "--workers",
            "2", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(MODULE + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)  # its own group, as a terminal's job
    wait_for(lambda: glob.glob(str(out / "draw_*.json")))
    code, latency = interrupt(proc, group=True)
    err = proc.stderr.read().decode()
    assert code == EXIT_INTERRUPTED, err
    assert latency < INTERRUPT_LATENCY
    assert "finished draw(s) kept" in err
    draws = sorted(glob.glob(str(out / "draw_*.json")))
    assert 1 <= len(draws) < 8  # pending draws were cancelled, finished ones kept
    assert not (out / "summary.json").exists()  # no summary of an unfinished study
    seed = read_json(draws[0])["seed"]
    # the kept draw is read back (re-verified), not solved again
    again = subprocess.run(MODULE + ["montecarlo", "--N", "128", "--methods", "joint",
                                     "--seed", str(seed), "--n-seeds", "1", "--serial",
                                     "--no-progress", "--out", str(out)],
                           capture_output=True, timeout=120)
    assert again.returncode == EXIT_OK, again.stderr[-2000:]
    assert b"0 draws solved, 1 read back" in again.stdout


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (Linux /proc)."""
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(entry))
    return kids


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
def test_pool_workers_and_resource_tracker_exit_when_the_parent_is_killed(tmp_path):
    proc = subprocess.Popen(MODULE + ["montecarlo", "--N", "256", "--methods", "joint",
                                      "--n-seeds", "8", "--workers", "2", "--no-progress",
                                      "--out", str(tmp_path / "mc")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    wait_for(lambda: len(_children(proc.pid)) >= 3)  # 2 workers + the resource tracker
    time.sleep(2.0)  # the workers are solving
    children = _children(proc.pid)
    proc.kill()
    proc.wait()
    killed = time.monotonic()
    wait_for(lambda: not any(_running(pid) for pid in children), timeout=ORPHAN_LATENCY)
    assert time.monotonic() - killed < ORPHAN_LATENCY


# --------------------------------------------------------------------------- items 2, 9
def _mc_argv(out, *extra):
    return ["montecarlo", "--seed", "5", "--n-seeds", "2", "--N", "3", "--methods",
            "benchmark1,benchmark2", "--serial", "--no-progress", "--out", str(out), *extra]


def test_montecarlo_of_another_configuration_is_refused_and_changes_nothing(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(_mc_argv(out)) == EXIT_OK
    capsys.readouterr()
    before = folder_bytes(out)
    for extra, needle in ((["--t-move", "2"], "t_move: 1.0 -> 2.0"),
                          (["--max-outer", "3", "--methods", "benchmark1,sca-paper"],
                           "methods"),
                          (["--t-move", "1e308"], "'t_move'")):
        code = main(_mc_argv(out, *extra))
        line = one_line(capsys.readouterr().err)
        assert code == EXIT_BAD_INPUT and needle in line, line
        assert folder_bytes(out) == before
    # the same configuration resumes (an explicit --t-move 1 is the same physics)
    assert main(_mc_argv(out, "--t-move", "1")) == EXIT_OK
    assert "0 draws solved, 2 read back" in capsys.readouterr().out


def broken_solve(scenario, method, warm_start=None, options=None):
    raise RuntimeError("solver exploded")


MC = {"methods": ("benchmark1", "benchmark2"), "overrides": {"N": 4}, "parallel": False,
      "progress": False}


def test_draw_files_carry_the_decision_and_a_resume_reverifies_it(tmp_path):
    """Item 9: a resume re-evaluates every stored decision; mismatches are recomputed."""
    out = tmp_path / "mc"
    first = monte_carlo([3, 4, 5], out, solve_fn=hand_solve, **MC)
    stored = read_json(draw_path(out, 3))
    record = stored["records"]["benchmark1"]
    assert {"q", "P", "X"} <= set(record["solution"]) and stored["config"]["format"] == DRAW_FORMAT
    # tamper with an energy, truncate another file: both are recomputed, the third is reused
    record["energy"] *= 0.5
    write_json(draw_path(out, 3), stored)
    text = open(draw_path(out, 4)).read()
    with open(draw_path(out, 4), "w") as fh:
        fh.write(text[: len(text) // 2])
    second = monte_carlo([3, 4, 5], out, solve_fn=hand_solve, **MC)
    assert second.computed == [3, 4] and second.reused == [5]
    assert [d["records"] for d in second.draws] == [d["records"] for d in first.draws]
    # a decision that no longer gives its stored numbers (edited point) is recomputed too
    stored = read_json(draw_path(out, 5))
    stored["records"]["benchmark2"]["solution"]["P"][0][0] += 1.0
    write_json(draw_path(out, 5), stored)
    assert monte_carlo([5], out, solve_fn=hand_solve, **MC).computed == [5]


def test_failed_draws_never_replace_finished_ones(tmp_path):
    out = tmp_path / "mc"
    monte_carlo([3], out, solve_fn=hand_solve, **MC)
    finished = read_json(draw_path(out, 3))
    finished["config"] = {**finished["config"], "format": 2}  # an earlier version's draw
    write_json(draw_path(out, 3), finished)
    result = monte_carlo([3], out, solve_fn=broken_solve, **MC)
    assert result.computed == [3]
    assert read_json(draw_path(out, 3)) == finished  # kept
    failed = read_json(out / "draw_000003.failed.json")
    assert failed["records"]["benchmark1"]["status"] == "error"


def test_library_interrupt_keeps_finished_draws(tmp_path):
    out = tmp_path / "mc"
    calls = []

    def interrupted(scenario, method, warm_start=None, options=None):
        calls.append(scenario.extras["seed"])
        if scenario.extras["seed"] == 4:
            raise KeyboardInterrupt
        return hand_solve(scenario, method)

    with pytest.raises(StudyInterrupted) as info:
        monte_carlo([3, 4, 5], out, solve_fn=interrupted, **MC)
    assert info.value.kept == [3] and 5 not in calls
    assert os.path.exists(draw_path(out, 3)) and not os.path.exists(draw_path(out, 4))
    assert not (out / "summary.json").exists()


# --------------------------------------------------------------------------- item 7: outputs
@pytest.fixture
def read_only_dir():
    """A real folder nobody (root included) can create files in."""
    mount_point = tempfile.mkdtemp(prefix="casadi-uav-ro-")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs",
                              mount_point], capture_output=True).returncode == 0
    path = mount_point if mounted else "/sys/casadi_uav_results"
    try:
        with pytest.raises(OSError):  # really read-only
            tempfile.mkstemp(dir=path if mounted else "/sys")
        yield path
    finally:
        if mounted:
            subprocess.run(["umount", mount_point], check=False)
        os.rmdir(mount_point)


OUT_COMMANDS = [
    ["solve", "--method", "joint", "--N", "3"],
    ["compare", "--methods", "joint,benchmark1", "--N", "3"],
    ["sweep", "--t-values", "1", "--methods", "joint", "--N", "3"],
    ["montecarlo", "--n-seeds", "1", "--methods", "joint", "--N", "3", "--serial"],
]


@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=lambda a: a[0])
def test_unwritable_out_exits_2_naming_out_before_solving(argv, read_only_dir, tmp_path,
                                                         capsys):
    regular = tmp_path / "file.txt"
    regular.write_text("x")
    targets = [os.path.join(read_only_dir, "results"), str(regular / "results")]
    if argv[0] != "solve":  # solve writes into a folder given as --out, others need one
        targets.append(str(regular))
    for target in targets:
        code = main(argv + ["--out", target, "--no-progress"])
        captured = capsys.readouterr()
        assert code == EXIT_BAD_INPUT, captured.err
        assert "--out" in one_line(captured.err)
        assert "E =" not in captured.out  # nothing was solved


EXAMPLE_OUTS = [("solve_joint.py", "sol.json"), ("solve_sca.py", "sol.json"),
                ("compare.py", "table.csv"), ("reproduce_paper.py", "results")]


@pytest.mark.slow
@pytest.mark.parametrize("script, name", EXAMPLE_OUTS, ids=lambda v: str(v))
def test_examples_check_out_before_solving(script, name, read_only_dir, tmp_path):
    """The example scripts, like the CLI, exit 2 naming --out before any solve."""
    regular = tmp_path / "file.txt"
    regular.write_text("x")
    for target in (os.path.join(read_only_dir, name), str(regular / name)):
        proc = subprocess.run([sys.executable, os.path.join(ROOT, "examples", script),
                               "--quick", "--out", target], capture_output=True, text=True,
                              timeout=120, cwd=str(tmp_path))
        assert proc.returncode == EXIT_BAD_INPUT, proc.stdout + proc.stderr
        assert "--out" in one_line(proc.stderr)
        assert "E =" not in proc.stdout and "benchmark1" not in proc.stdout


def test_figures_into_a_read_only_folder(read_only_dir, tmp_path, capsys):
    results = tmp_path / "res"
    assert main(["sweep", "--t-values", "1", "--methods", "benchmark1", "--N", "3", "--out",
                 str(results), "--no-progress"]) == EXIT_OK
    capsys.readouterr()
    code = main(["figures", "--results", str(results), "--out", read_only_dir])
    assert code == EXIT_BAD_INPUT and "--out" in one_line(capsys.readouterr().err)


def test_output_checks(read_only_dir, tmp_path):
    with pytest.raises(OutputPathError, match="cannot write"):
        check_output_folder(os.path.join(read_only_dir, "x"))
    with pytest.raises(OutputPathError, match="a file is expected"):
        check_output_file(tmp_path)
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="which is a file"):
        check_output_file(tmp_path / "f" / "sol.json")
    assert check_output_file(tmp_path / "new" / "sol.json").endswith("sol.json")
    assert sorted(os.listdir(tmp_path / "new")) == []  # the probe file is gone


# --------------------------------------------------------------------------- item 10
@pytest.mark.slow
def test_default_answer_to_an_infeasible_demand_is_quick(tmp_path, capsys, monkeypatch):
    """Certified verdict and reachable fraction within the default answer time (2 s here;
    6.5 s by default), at paper size."""
    monkeypatch.setattr("casadi_uav.cli.DEFAULT_ANSWER_SECONDS", 2.0)
    path = tmp_path / "demand.json"
    save_scenario(Scenario.generate(0, R=1e6), path)
    started = time.monotonic()
    code = main(["solve", "--method", "joint", "--scenario-file", str(path)])
    elapsed = time.monotonic() - started
    out = capsys.readouterr().out
    assert code == EXIT_FAILED and elapsed < 2.0 + BUDGET_SLACK
    assert "Infeasible (certified)" in out and "achieved (verified)" in out
    assert "--diagnose-budget" in out
    assert "P_max must be" not in out  # the search top is not a requirement


@pytest.mark.slow
def test_diagnose_budget_bounds_the_full_search_and_shows_progress(tmp_path):
    path = tmp_path / "weak.json"
    save_scenario(Scenario.generate(0, N=4, p_max=0.02), path)
    started = time.monotonic()
    proc = subprocess.run(MODULE + ["solve", "--method", "joint", "--scenario-file", str(path),
                                    "--diagnose-budget", "3"], capture_output=True, text=True,
                          timeout=120)
    elapsed = time.monotonic() - started
    assert proc.returncode in (EXIT_OK, EXIT_FAILED), proc.stderr
    if proc.returncode == EXIT_FAILED:
        assert "diagnosis" in proc.stderr  # the tqdm bar
        assert "common fraction" in proc.stdout.lower()
    assert elapsed < 3.0 + 2 * BUDGET_SLACK


def test_a_bound_at_the_top_of_the_range_is_no_requirement():
    d = diagnose(Scenario.generate(1, K=2, M=3, N=3, R=1e6), budget_solves=1,
                 search_solves=0)
    assert d.certified
    assert "no P_max in the accepted range" in d.message
    assert "P_max must be" not in d.message


# --------------------------------------------------------------------------- item 11
@pytest.mark.parametrize("argv, needle", [
    (["montecarlo", "--serial", "--scheduler", "tcp://127.0.0.1:8786"], "--serial"),
    (["montecarlo", "--serial", "--workers", "4"], "--workers"),
    (["montecarlo", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers"),
    (["montecarlo", "--scheduler", "not-an-address"], "--scheduler"),
    (["montecarlo", "--scheduler", "tcp://127.0.0.1:99999"], "--scheduler"),
    (["solve", "--method", "joint", "--scenario-file", "x.json", "--seed", "3"], "--seed"),
    (["solve", "--method", "benchmark1", "--starts", "4"], "--starts"),
    (["compare", "--methods", "benchmark1,benchmark2", "--starts", "4"], "--starts"),
    (["solve", "--method", "joint", "--plot"], "--plot"),
    (["solve", "--method", "joint", "--no-diagnose", "--diagnose-budget", "5"],
     "--diagnose-budget"),
])
def test_conflicting_or_malformed_options_exit_2(argv, needle, capsys):
    started = time.monotonic()
    code = main(argv)
    assert code == EXIT_BAD_INPUT
    assert needle in one_line(capsys.readouterr().err)
    assert time.monotonic() - started < 5.0  # no connection attempt, no solve


def test_starts_with_some_methods_without_starts_warns(tmp_path, capsys):
    code = main(["compare", "--methods", "joint,benchmark1", "--N", "3", "--starts", "2",
                 "--out", str(tmp_path)])
    assert code == EXIT_OK
    assert "warning: --starts applies to joint only; benchmark1" in capsys.readouterr().err


# --------------------------------------------------------------------------- items 12, 13
def test_unknown_scenario_field_exits_2_naming_it(tmp_path, capsys):
    path = tmp_path / "s.json"
    save_scenario(Scenario.generate(0, N=3), path)
    obj = json.loads(path.read_text())
    obj["sigma_2"] = obj.pop("sigma2")
    path.write_text(json.dumps(obj))
    assert main(["solve", "--method", "joint", "--scenario-file", str(path)]) == EXIT_BAD_INPUT
    line = one_line(capsys.readouterr().err)
    assert "sigma_2" in line and "unknown" in line


def test_compare_flags_gaps_over_one_percent(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--methods", "joint,benchmark1", "--N", "3", "--out",
                 str(out)]) == EXIT_OK
    stdout = capsys.readouterr().out
    rows = {r["method"]: r for r in read_json(out / "comparison.json")["rows"]}
    assert rows["joint"]["gap_to_best"] == 0.0 and not rows["joint"]["gap_flag"]
    gap = rows["benchmark1"]["gap_to_best"]
    assert gap > 0.01 and rows["benchmark1"]["gap_flag"]
    assert f"note: benchmark1 is {100 * gap:.3g} % above the best method (joint)" in stdout


def test_sca_status_tells_converged_from_iteration_cap():
    sc = Scenario.generate(2, K=2, M=3, N=3)
    capped = solve_sca(sc, max_outer=1, max_inner=3)
    assert capped.status == "feasible" and "max_outer reached" in capped.solver_status
    converged = solve_sca(sc)
    assert converged.status == "success" and "converged" in converged.solver_status


def test_sca_library_error_is_a_failed_status(monkeypatch):
    """Item 5: a numerical library raising inside a run gives status failed, reason in info."""
    def refuse(*args, **kwargs):
        raise ValueError("Parameter value must be nonnegative.")

    monkeypatch.setattr("casadi_uav.sca.channel_coefficients", refuse)
    sol = solve_sca(Scenario.generate(0, N=3))
    assert sol.status == "failed"
    assert "nonnegative" in sol.info["error"] and "error" in sol.solver_status


# --------------------------------------------------------------------------- item 14
def test_results_and_figures_get_the_users_umask_and_folders_are_fsynced(tmp_path,
                                                                          monkeypatch):
    synced = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    old = os.umask(0o027)
    try:
        write_json(tmp_path / "a.json", {"a": 1})
        paths = plot_energy_vs_t([{"t_move": 1.0, "method": "joint", "energy": 1.0,
                                   "feasible": True}], tmp_path / "fig")
    finally:
        os.umask(old)
    for path in [tmp_path / "a.json", *paths]:
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o640, path
    assert True in synced and False in synced  # the file and its folder


# =========================================================================== issue 21
def tree_bytes(folder) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included), by relative path."""
    out = {}
    for base, _, names in os.walk(folder):
        for name in names:
            path = os.path.join(base, name)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, folder)] = fh.read()
    return out


def leftovers(folder) -> list[str]:
    """Staged, kept-for-roll-back or temporary files left under ``folder``."""
    return [name for name in tree_bytes(folder)
            if name.endswith((STAGED_SUFFIX, PREVIOUS_SUFFIX))
            or os.path.basename(name).startswith(".tmp-")]


class StreamReader:
    """Non-blocking reader of one stream of a subprocess."""

    def __init__(self, stream) -> None:
        self.stream, self.text = stream, ""
        os.set_blocking(stream.fileno(), False)

    def has(self, needle: str) -> bool:
        chunk = self.stream.read()
        if chunk:
            self.text += chunk.decode(errors="replace")
        return needle in self.text


# --------------------------------------------------------------------------- the writer
def test_a_result_set_appears_only_when_complete(tmp_path):
    (tmp_path / "a.json").write_text("old")
    old_umask = os.umask(0o022)
    try:
        with ResultSet(tmp_path) as files:
            write_json(tmp_path / "a.json", {"a": 2}, into=files)
            write_csv(tmp_path / "sub" / "t.csv", [{"x": 1}], into=files)
            assert (tmp_path / "a.json").read_text() == "old"  # nothing replaced yet
            assert not (tmp_path / "sub" / "t.csv").exists()
            staged = [n for n in tree_bytes(tmp_path) if n.endswith(STAGED_SUFFIX)]
            assert len(staged) == 2 and all(os.path.basename(n).startswith(".")
                                            for n in staged)  # hidden, in their folders
    finally:
        os.umask(old_umask)
    assert files.written == [str(tmp_path / "a.json"), str(tmp_path / "sub" / "t.csv")]
    assert read_json(tmp_path / "a.json") == {"a": 2}
    assert (tmp_path / "sub" / "t.csv").read_text() == "x\n1\n"
    assert stat.S_IMODE(os.stat(tmp_path / "sub" / "t.csv").st_mode) == 0o644
    assert leftovers(tmp_path) == []


def test_a_failing_set_keeps_the_earlier_files(tmp_path):
    write_json(tmp_path / "a.json", {"a": 1})
    before = tree_bytes(tmp_path)
    with pytest.raises(RuntimeError, match="plotting failed"):
        with ResultSet(tmp_path) as files:
            write_json(tmp_path / "a.json", {"a": 2}, into=files)
            write_json(tmp_path / "new" / "deeper" / "b.json", {"b": 2}, into=files)
            raise RuntimeError("plotting failed")
    assert tree_bytes(tmp_path) == before
    assert sorted(os.listdir(tmp_path)) == ["a.json"]  # the folders the set made are gone


def test_a_failed_rename_puts_the_earlier_files_back(tmp_path, monkeypatch):
    """The renames of a commit are undone when one fails (here the third one, EIO)."""
    for name in ("a.json", "b.json"):
        write_json(tmp_path / name, {"old": name})
    before = tree_bytes(tmp_path)
    real_replace, calls = os.replace, []

    def flaky_replace(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(errno.EIO, "Input/output error")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", flaky_replace)
    with pytest.raises(ResultSetError, match=r"could not write '.*c\.json' \(\[Errno 5\] Input"):
        with ResultSet(tmp_path) as files:
            for name in ("a.json", "b.json", "c.json"):
                write_json(tmp_path / name, {"new": name}, into=files)
    assert tree_bytes(tmp_path) == before  # a and b back, c not there, nothing left over


def test_superseded_files_go_with_the_commit_and_stay_when_it_fails(tmp_path, monkeypatch):
    """The ".failed" copies of an earlier run are removed by the commit of the set that
    supersedes them, never before; a failed commit keeps them; outside the folder: refused."""
    for name in ("a.failed.json", "b.failed.json"):
        write_json(tmp_path / name, {"old": name})
    (tmp_path / "folder.failed.json").mkdir()
    with ResultSet(tmp_path) as files:
        write_json(tmp_path / "a.json", {"new": 1}, into=files)
        for name in ("a.failed.json", "missing.failed.json", "folder.failed.json"):
            files.supersede(tmp_path / name)
        with pytest.raises(OutputPathError):
            files.supersede(tmp_path / "a.json")  # a file of the set
        with pytest.raises(OutputPathError):
            files.supersede(tmp_path / ".." / "x.failed.json")
        assert (tmp_path / "a.failed.json").exists()  # not before the commit
    assert files.removed == [str(tmp_path / "a.failed.json")]
    assert sorted(os.listdir(tmp_path)) == ["a.json", "b.failed.json", "folder.failed.json"]
    # a rename that fails: the superseded file is back, the earlier files unchanged
    before = tree_bytes(tmp_path)
    real_replace, calls = os.replace, []

    def flaky_replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.EIO, "Input/output error")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", flaky_replace)
    with pytest.raises(ResultSetError):
        with ResultSet(tmp_path) as files:
            files.supersede(tmp_path / "b.failed.json")
            write_json(tmp_path / "a.json", {"new": 2}, into=files)
            write_json(tmp_path / "c.json", {"new": 2}, into=files)
    assert tree_bytes(tmp_path) == before and files.removed == []


def test_result_sets_write_only_inside_their_folder(tmp_path):
    """Issue 21 item 1: no path that resolves outside the folder, whatever its spelling."""
    out, outside = tmp_path / "out", tmp_path / "outside"
    (out / "slots_").mkdir(parents=True)
    outside.mkdir()
    (out / "link").symlink_to(outside)
    bad = [out / "slots_" / ".." / ".." / "outside" / "PWNED", "/../../PWNED",
           out / "link" / "x.json", tmp_path / "y.json", out / "..", str(out) + os.sep,
           out / "slots_" / ".."]
    with ResultSet(out) as files:
        for path in bad:
            with pytest.raises(OutputPathError):
                path_inside(out, path)
            with pytest.raises(OutputPathError):
                files.add(path, b"x")
    assert os.listdir(outside) == [] and files.written == []
    # a symbolic link in the set's place is replaced by the file, never written through
    (out / "fig.png").symlink_to(outside / "target.png")
    with ResultSet(out) as files:
        files.add(out / "fig.png", b"png")
    assert not os.path.islink(out / "fig.png") and (out / "fig.png").read_bytes() == b"png"
    assert os.listdir(outside) == []


def test_names_read_from_files_become_plain_file_names():
    for name in METHODS:
        assert safe_file_name(name) == name
    assert safe_file_name("/../../../x/PWNED") == "_.._.._.._x_PWNED"
    for text in ("..", ".", "", ".hidden/../x", "a" * 1000, "a\0b", "é/x"):
        name = safe_file_name(text)
        assert name and os.sep not in name and not name.startswith(".") and "\0" not in name
        assert len(name) <= 120


@pytest.mark.usefixtures("interactive_signals")
def test_a_ctrl_c_while_a_set_is_written_waits_for_the_set(tmp_path):
    with pytest.raises(Interrupted) as info:
        with ResultSet(tmp_path) as files:
            write_json(tmp_path / "a.json", {"a": 1}, into=files)
            signal.raise_signal(signal.SIGINT)  # to this thread: no other may take it
            time.sleep(0.1)  # the signal is only recorded
            write_json(tmp_path / "b.json", {"b": 2}, into=files)
    assert info.value.signum == signal.SIGINT
    assert f"the result set was completed first: 2 files written in '{tmp_path}'" \
        in str(info.value)
    assert read_json(tmp_path / "b.json") == {"b": 2} and leftovers(tmp_path) == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.usefixtures("interactive_signals")
def test_a_second_ctrl_c_abandons_the_set(tmp_path):
    write_json(tmp_path / "a.json", {"a": 1})
    before = tree_bytes(tmp_path)
    reached = []
    with pytest.raises(Interrupted, match="nothing of this result set was written"):
        with ResultSet(tmp_path) as files:
            write_json(tmp_path / "a.json", {"a": 2}, into=files)
            signal.raise_signal(signal.SIGINT)  # to this thread: no other may take it
            time.sleep(0.1)
            signal.raise_signal(signal.SIGINT)  # to this thread: no other may take it
            time.sleep(0.1)  # raises here
            reached.append(True)
    assert reached == [] and tree_bytes(tmp_path) == before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler



@pytest.mark.usefixtures("interactive_signals")
def test_an_ignored_ctrl_c_stays_ignored_while_a_set_is_written(tmp_path):
    """A process started with SIGINT ignored (``nohup``, ``cmd &`` from a script) is not
    made interruptible by a result set: the set is written, SIGINT stays ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with ResultSet(tmp_path) as files:
        write_json(tmp_path / "a.json", {"a": 1}, into=files)
        signal.raise_signal(signal.SIGINT)
        time.sleep(0.1)
        write_json(tmp_path / "b.json", {"b": 2}, into=files)
    assert read_json(tmp_path / "a.json") == {"a": 1} and read_json(tmp_path / "b.json") == {"b": 2}
    assert leftovers(tmp_path) == [] and signal.getsignal(signal.SIGINT) is signal.SIG_IGN

# --------------------------------------------------------------------------- item 1
@pytest.mark.slow
def test_figures_never_write_outside_the_results_folder(tmp_path, capsys):
    """A solution file whose method is "/../../<folder>/PWNED", with an empty slots_ folder
    beside it: nothing is written outside --results."""
    results, victim = tmp_path / "res", tmp_path / "victim"
    victim.mkdir()
    assert main(["compare", "--methods", "benchmark1", "--N", "3", "--out",
                 str(results)]) == EXIT_OK
    capsys.readouterr()
    path = results / "solutions" / "benchmark1.json"
    sol = read_json(path)
    sol["method"] = "/.." * (len(results.parts) + 3) + str(victim) + "/PWNED"
    write_json(path, sol)
    (results / "slots_").mkdir()
    proc = subprocess.run(MODULE + ["figures", "--results", str(results)],
                          capture_output=True, text=True, timeout=120)
    assert os.listdir(victim) == []
    assert proc.returncode in (EXIT_OK, EXIT_BAD_INPUT), proc.stderr  # sanitised, or refused
    if proc.returncode == EXIT_BAD_INPUT:
        one_line(proc.stderr)
    for line in proc.stdout.splitlines():
        if line.startswith("wrote "):
            written = os.path.realpath(line.removeprefix("wrote "))
            assert os.path.dirname(written) == os.path.realpath(results), line


# --------------------------------------------------------------------------- items 4, 5
@pytest.fixture
def small_fs(tmp_path):
    """A real, small file system (1 MiB): a tmpfs, else a loop-mounted ext4 image; skipped
    with the reason when this machine allows neither."""
    mount_point = tmp_path / "fs"
    mount_point.mkdir()
    tried = []
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount_point)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        tried.append(f"tmpfs: {done.stderr.strip() or done.returncode}")
        image = tmp_path / "fs.img"
        with open(image, "wb") as fh:
            fh.truncate(2 << 20)
        try:
            for cmd in (["mkfs.ext4", "-q", "-F", str(image)],
                        ["mount", "-o", "loop", str(image), str(mount_point)]):
                done = subprocess.run(cmd, capture_output=True, text=True)
                if done.returncode != 0:
                    raise OSError(done.stderr.strip() or done.returncode)
        except OSError as exc:
            tried.append(f"loop-mounted ext4: {exc}")
            pytest.skip("cannot mount a small file system here (" + "; ".join(tried) + ")")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", str(mount_point)], check=False)


def fill(folder, leave: int) -> str:
    """Fill the file system of ``folder`` until about ``leave`` bytes are free."""
    st = os.statvfs(folder)
    size = max(0, st.f_bavail * st.f_frsize - leave)
    path = os.path.join(folder, "filler")
    with open(path, "wb") as fh:
        fh.write(b"\0" * size)
    return path


@pytest.mark.slow
def test_a_full_disk_keeps_the_earlier_result_set(small_fs):
    """Item 4: compare at t = 1.5 s over a set at t = 1 s with 60 KiB free: exit 1 naming the
    file, the t = 1 set unchanged byte for byte (figures included), nothing left over; with
    space again, the same command replaces the whole set."""
    out = small_fs / "cmp"
    argv = MODULE + ["compare", "--methods", "joint,benchmark1", "--N", "3", "--no-progress",
                     "--out", str(out)]
    first = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert first.returncode == EXIT_OK, first.stderr
    before = tree_bytes(out)
    filler = fill(small_fs, 60 << 10)
    second = subprocess.run(argv + ["--t-move", "1.5"], capture_output=True, text=True,
                            timeout=120)
    assert second.returncode == EXIT_FAILED, second.stderr
    line = one_line(second.stderr)
    assert f"could not write '{out}" in line and "No space left on device" in line, line
    assert "nothing of this result set was written" in line
    assert tree_bytes(out) == before
    os.unlink(filler)
    third = subprocess.run(argv + ["--t-move", "1.5"], capture_output=True, text=True,
                           timeout=120)
    assert third.returncode == EXIT_OK, third.stderr
    after = tree_bytes(out)
    assert set(after) == set(before) and leftovers(out) == []
    assert all(after[name] != before[name] for name in before)  # every file is new
    assert {read_json(out / "solutions" / f"{m}.json")["scenario"]["t_move"]
            for m in ("joint", "benchmark1")} == {1.5}


@pytest.mark.slow
def test_a_failed_compare_keeps_the_earlier_set_and_its_figures(tmp_path, capsys):
    """Item 5: a failed run writes its whole set (figures included) next to the old one."""
    out = tmp_path / "cmp"
    assert main(["compare", "--methods", "benchmark1", "--N", "3", "--out", str(out)]) \
        == EXIT_OK
    before = tree_bytes(out)
    weak = tmp_path / "weak.json"
    save_scenario(Scenario.generate(0, N=3, p_max=1e-9), weak)
    assert main(["compare", "--scenario-file", str(weak), "--methods", "benchmark1", "--out",
                 str(out)]) == EXIT_FAILED
    capsys.readouterr()
    after = tree_bytes(out)
    assert {name: after[name] for name in before} == before
    assert set(after) - set(before) == {
        "comparison.failed.csv", "comparison.failed.json",
        os.path.join("solutions", "benchmark1.failed.json"),
        "fig1_trajectories.failed.png", "fig1_trajectories.failed.pdf",
        "energy_breakdown.failed.png", "energy_breakdown.failed.pdf"}
    # a later complete comparison supersedes the whole failed set
    assert main(["compare", "--methods", "benchmark1", "--N", "3", "--out", str(out)]) \
        == EXIT_OK
    assert set(tree_bytes(out)) == set(before) and leftovers(out) == []


@pytest.mark.slow
def test_a_later_successful_solve_removes_the_failed_copy_and_its_figures(tmp_path, capsys):
    out = tmp_path / "res"
    weak = tmp_path / "weak.json"
    save_scenario(Scenario.generate(0, N=3, p_max=1e-9), weak)
    good = ["solve", "--method", "benchmark1", "--N", "3", "--plot", "--out",
            str(out / "b1.json")]
    assert main(good) == EXIT_OK
    before = tree_bytes(out)
    assert main(["solve", "--method", "benchmark1", "--scenario-file", str(weak),
                 "--no-diagnose", "--plot", "--out", str(out / "b1.json")]) == EXIT_FAILED
    after = tree_bytes(out)
    assert {name: after[name] for name in before} == before
    assert set(after) - set(before) == {
        "b1.failed.json", "b1.failed_trajectory.png", "b1.failed_trajectory.pdf",
        "b1.failed_slots.png", "b1.failed_slots.pdf"}
    capsys.readouterr()
    assert main(good) == EXIT_OK
    assert set(tree_bytes(out)) == set(before) and leftovers(out) == []
    assert "removed " + str(out / "b1.failed_slots.pdf") in capsys.readouterr().out


# --------------------------------------------------------------------------- item 3
def solve_b1(seed: int, folder) -> list[str]:
    return MODULE + ["solve", "--method", "benchmark1", "--seed", str(seed), "--out",
                     str(folder / "b1.json"), "--plot"]


@pytest.fixture(scope="module")
def b1_sets(tmp_path_factory) -> dict[int, dict[str, bytes]]:
    """The complete sets of ``solve --method benchmark1 --plot`` for seeds 2 and 3."""
    base = tmp_path_factory.mktemp("b1")
    sets = {}
    for seed in (2, 3):
        subprocess.run(solve_b1(seed, base / str(seed)), capture_output=True, timeout=120,
                       check=True)
        sets[seed] = tree_bytes(base / str(seed))
    assert len(sets[2]) == 5
    return sets


def holds_set(folder, sets) -> int | None:
    """The seed whose complete set ``folder`` holds; None when mixed or incomplete."""
    files = tree_bytes(folder)

    def same(name: str, a: bytes, b: bytes) -> bool:
        if not name.endswith(".json"):  # the figures are byte-identical run to run
            return a == b
        x, y = json.loads(a), json.loads(b)  # the JSON carries timings
        return (x["scenario"]["seed"], x["energy"]) == (y["scenario"]["seed"], y["energy"])

    for seed, ref in sets.items():
        if set(files) == set(ref) and all(same(n, files[n], ref[n]) for n in ref):
            return seed
    return None


def put_set(folder, files: dict[str, bytes]) -> None:
    for name, data in files.items():
        os.makedirs(os.path.dirname(os.path.join(folder, name)), exist_ok=True)
        with open(os.path.join(folder, name), "wb") as fh:
            fh.write(data)


#: Seconds from the completed set (the last rename) to the exit of the process (measured on
#: 2 loaded cores: the command acts within 10 ms, the interpreter's teardown then takes 0.3-0.65 s,
#: as after any run).
ACT_AFTER_SET = 1.5


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", SIGNALS, ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_while_a_set_is_plotted_completes_the_set_then_exits(sig, status, word,
                                                                       b1_sets, tmp_path):
    """Item 3: the signal comes after the solve, while the figures are drawn: the whole new
    set is written, then the command exits at once with a line saying what was kept."""
    out = tmp_path / "res"
    put_set(out, b1_sets[2])
    proc = subprocess.Popen(solve_b1(3, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    reader = StreamReader(proc.stdout)
    wait_for(lambda: reader.has(" E = "), step=0.01)  # the summary: the set is being made
    code, _ = interrupt(proc, sig=sig)
    exited = time.time()
    err = proc.stderr.read().decode()
    assert code == status, err
    assert one_line(err) == (f"{word}: the result set was completed first: 5 files written "
                             f"in '{out}'")
    assert holds_set(out, b1_sets) == 3 and leftovers(out) == []
    completed = max(os.stat(os.path.join(out, name)).st_ctime for name in b1_sets[3])
    assert exited - completed < ACT_AFTER_SET


@pytest.mark.slow
def test_a_second_signal_while_a_set_is_plotted_abandons_it(b1_sets, tmp_path):
    out = tmp_path / "res"
    put_set(out, b1_sets[2])
    proc = subprocess.Popen(solve_b1(3, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    reader = StreamReader(proc.stdout)
    wait_for(lambda: reader.has(" E = "), step=0.01)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    code, latency = interrupt(proc, sig=signal.SIGTERM)
    err = proc.stderr.read().decode()
    assert code == EXIT_INTERRUPTED, err  # the first signal decides
    assert one_line(err) == ("interrupted: a second signal came while the results were being "
                             f"written: nothing of this result set was written, the files in "
                             f"'{out}' are as before")
    assert latency < INTERRUPT_LATENCY
    assert holds_set(out, b1_sets) == 2 and leftovers(out) == []


@pytest.mark.slow
def test_sigterm_at_any_moment_leaves_one_whole_set(b1_sets, tmp_path):
    """Issue 21 item 3's case (SIGTERM 2.5 s into the seed-3 solve over the seed-2 set), at
    moments spread over the run: the folder holds the whole seed-2 or the whole seed-3 set."""
    started = time.monotonic()
    subprocess.run(solve_b1(3, tmp_path / "timing"), capture_output=True, timeout=120,
                   check=True)
    duration = time.monotonic() - started
    for i, fraction in enumerate((0.5, 0.7, 0.85, 1.0)):
        out = tmp_path / f"res{i}"
        put_set(out, b1_sets[2])
        proc = subprocess.Popen(solve_b1(3, out), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE)
        time.sleep(fraction * duration)
        code, _ = interrupt(proc, sig=signal.SIGTERM)
        err = proc.stderr.read().decode()
        held = holds_set(out, b1_sets)
        assert leftovers(out) == [], fraction
        if code == EXIT_OK:  # finished before the signal
            assert held == 3 and err == ""
            continue
        assert code == 143, err
        line = one_line(err)
        assert held == (3 if "completed first" in line else 2), (fraction, line)


# --------------------------------------------------------------------------- item 7
def _catches(pid: int, sig: int) -> bool:
    """True when process ``pid`` has a handler for ``sig`` (Linux /proc SigCgt)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")
@pytest.mark.parametrize("sig, status, word, delay", [
    (signal.SIGINT, 130, "interrupted", 0.0), (signal.SIGINT, 130, "interrupted", 0.1),
    (signal.SIGINT, 130, "interrupted", 0.25), (signal.SIGTERM, 143, "terminated (SIGTERM)", 0.1),
    (signal.SIGHUP, 129, "hung up (SIGHUP)", 0.2)])
def test_a_signal_during_start_up_exits_with_one_line(sig, status, word, delay, tmp_path):
    """Item 7: from the moment the entry point has its handlers (a few ms after the
    interpreter started), while NumPy, CasADi and the package are imported."""
    proc = subprocess.Popen(MODULE + ["solve", "--method", "joint", "--N", "64", "--out",
                                      str(tmp_path / "j.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    wait_for(lambda: _catches(proc.pid, signal.SIGTERM), step=0.002)
    time.sleep(delay)
    code, latency = interrupt(proc, sig=sig)
    err = proc.stderr.read().decode()
    assert code == status, err
    assert one_line(err) == f"{word}: {NOTHING_WRITTEN}"
    assert latency < INTERRUPT_LATENCY
    assert os.listdir(tmp_path) == []


def test_the_entry_point_needs_only_the_standard_library():
    """``python -m casadi_uav`` installs its handlers before anything heavy is imported."""
    code = ("import sys, casadi_uav, casadi_uav.launch, casadi_uav.__main__; "
            "print(sorted(m for m in ('numpy', 'casadi', 'casadi_uav.cli', 'matplotlib') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
    with open(os.path.join(ROOT, "pyproject.toml"), encoding="utf-8") as fh:
        assert 'casadi-uav = "casadi_uav.launch:main"' in fh.read()


@pytest.mark.slow
def test_sighup_to_a_parallel_montecarlo_exits_129_without_a_traceback(tmp_path):
    """A terminal that hangs up signals the whole group: the workers, and multiprocessing's
    resource tracker, which must survive it (no relaunch warning, no KeyError traceback)."""
    out = tmp_path / "mc"
    proc = subprocess.Popen(MODULE + ["montecarlo", "--N", "128", "--methods", "joint",
                                      "--n-seeds", "8", "--workers", "2", "--no-progress",
                                      "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    wait_for(lambda: glob.glob(str(out / "draw_*.json")))
    code, latency = interrupt(proc, group=True, sig=signal.SIGHUP)
    err = proc.stderr.read().decode()
    assert code == 129, err
    assert latency < INTERRUPT_LATENCY
    assert one_line(err).startswith("hung up (SIGHUP): ") and "finished draw(s) kept" in err


# --------------------------------------------------------------------------- item 12
@pytest.mark.parametrize("argv", OUT_COMMANDS, ids=lambda a: a[0])
def test_an_empty_out_is_refused_before_solving(argv, capsys):
    code = main(argv + ["--out", "", "--no-progress"])
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert code == EXIT_BAD_INPUT and "--out" in line and "empty path" in line, line
    assert "E =" not in captured.out


def test_a_symlink_as_out_is_refused_before_solving(tmp_path, capsys):
    target, link = tmp_path / "real.json", tmp_path / "link.json"
    target.write_text("keep")
    link.symlink_to(target)
    code = main(["solve", "--method", "joint", "--N", "3", "--out", str(link)])
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert code == EXIT_BAD_INPUT and "--out" in line and "symbolic link" in line, line
    assert "E =" not in captured.out
    assert target.read_text() == "keep" and os.path.islink(link)


@pytest.mark.parametrize("argv, name", [
    (["compare", "--methods", "benchmark1"], "comparison.failed.json"),
    (["compare", "--methods", "benchmark1"], os.path.join("solutions", "benchmark1.json")),
    (["compare", "--methods", "benchmark1"], "energy_breakdown.png"),
    (["sweep", "--t-values", "1", "--methods", "benchmark1"], "fig2_energy_vs_t.pdf"),
    (["duplex", "--quick", "--serial", "--designs", "benchmark1,joint-hd"],
     "duplex_summary.csv"),
    (["solve", "--method", "benchmark1", "--plot"], "benchmark1.failed_slots.png"),
], ids=["compare-table", "compare-solution", "compare-figure", "sweep", "duplex", "solve"])
def test_a_folder_in_place_of_a_result_file_is_refused_before_solving(argv, name, tmp_path,
                                                                      capsys):
    out = tmp_path / "res"
    os.makedirs(out / name)
    code = main(argv + ["--N", "3", "--no-progress", "--out", str(out)])
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert code == EXIT_BAD_INPUT and "--out" in line and name in line, line
    assert "is a folder" in line and "E =" not in captured.out
    assert [os.path.relpath(os.path.join(b, n), out) for b, d, f in os.walk(out)
            for n in d + f] == [name.split(os.sep)[0]] + (
                [name] if os.sep in name else [])  # nothing solved, nothing written


@pytest.mark.slow
def test_a_folder_in_place_of_a_figure_is_refused_before_drawing(tmp_path, capsys):
    results, figs = tmp_path / "res", tmp_path / "figs"
    assert main(["compare", "--methods", "benchmark1", "--N", "3", "--out", str(results)]) \
        == EXIT_OK
    (figs / "slots_benchmark1.pdf").mkdir(parents=True)
    capsys.readouterr()
    code = main(["figures", "--results", str(results), "--out", str(figs)])
    line = one_line(capsys.readouterr().err)
    assert code == EXIT_BAD_INPUT and "--out" in line and "slots_benchmark1.pdf" in line, line
    assert os.listdir(figs) == ["slots_benchmark1.pdf"]


def test_a_study_stopped_by_sigterm_reports_143_with_its_kept_draws(capsys):
    """The Monte-Carlo study's interrupt carries the signal that stopped it."""
    exc = StudyInterrupted([3, 4], "F", Interrupted(signal.SIGTERM))
    assert report_interrupt(exc) == 143
    assert capsys.readouterr().err == ("terminated (SIGTERM): 2 finished draw(s) kept in F; "
                                       "the same command resumes\n")


def test_a_folder_in_place_of_a_draw_file_is_refused_before_solving(tmp_path, capsys):
    out = tmp_path / "mc"
    os.makedirs(draw_path(out, 1))
    code = main(["montecarlo", "--n-seeds", "2", "--N", "3", "--methods", "benchmark1",
                 "--serial", "--no-progress", "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == EXIT_BAD_INPUT and "--out" in line and "draw_000001.json" in line, line
    assert "is a folder" in line
    assert sorted(os.listdir(out)) == ["draw_000001.json"]  # nothing solved, nothing written


@pytest.mark.parametrize("stage", ["study", "point tables", "writing"])
def test_duplex_interrupted_after_its_last_draw_says_what_was_kept(tmp_path, monkeypatch,
                                                                   capsys, stage):
    """A Ctrl-C after the study's loop (its summary, or writing the tables and figures) is
    reported as the study's interrupt, with the count of draw files on disk."""
    import casadi_uav.cli as cli

    out = tmp_path / "duplex"

    def interrupted_study(seeds, folder, **kwargs):
        for point, seed in (("linear_a_joint", 0), ("linear_a_joint", 1), ("linear_b_hd", 0)):
            os.makedirs(os.path.join(folder, point), exist_ok=True)
            open(draw_path(os.path.join(folder, point), seed), "w").close()
        if stage == "study":
            raise KeyboardInterrupt
        if stage == "point tables":  # a point's tables were committed first, then it stopped
            raise Interrupted(signal.SIGINT, "the result set was completed first: 3 files "
                                             "written in <a point folder>")

        class Study:
            example = {"solutions": {}}

            def save(self, folder, into):
                raise KeyboardInterrupt

        return Study()

    monkeypatch.setattr(cli, "duplex_study", interrupted_study)
    assert main(["duplex", "--quick", "--serial", "--no-progress", "--out", str(out)]) \
        == EXIT_INTERRUPTED
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("interrupted: 3 finished draw(s) kept in "), err
