"""Reliability IV (issue 26): one result-set commit for every command, one path guard, one
reader per record kind, one table of option bounds, a size estimate for the heavy methods.

One test (or a few) per defect of the issue, each failing on main 3389204 and passing now.
The signal tests send the signal at the instant a chosen file changes (:func:`signal_when`
polls it every millisecond), never after a sleep, and the interrupted folder must then hold
either its earlier set or the new one, with a line that says which. The long ones are marked
``slow``.

========  ==========================================================================
defect    tests
========  ==========================================================================
1         test_fly_study_signal_at_flights_csv_leaves_one_whole_set (slow),
          test_fly_study_second_signal_abandons_the_whole_set (slow),
          test_fly_study_full_disk_names_the_file_and_keeps_the_earlier_set (slow)
2         test_fly_plot_signal_at_flight_json_leaves_one_whole_set (slow),
          test_fly_plot_full_disk_keeps_the_earlier_set (slow)
3         test_montecarlo_signal_at_the_last_draw_counts_what_is_on_disk (slow),
          test_montecarlo_signal_during_its_tables_says_the_study_is_complete (slow),
          test_fly_study_signal_mid_study_counts_the_flights_on_disk (slow)
4         test_a_signal_while_the_workers_exit_is_delivered
5         test_duplex_refuses_a_linked_point_folder_before_solving,
          test_fly_study_refuses_a_linked_flight_folder_before_flying,
          test_every_write_is_refused_through_a_link_below_out
6         test_a_draw_whose_benchmark_carries_another_decision_is_solved_again,
          test_a_hybrid_decision_labelled_joint_is_refused,
          test_load_solution_never_reads_a_diagnosis (the forged flight records: branch
          ``flight``)
7         test_compare_leaves_only_this_runs_solutions
8, 9, 10  the flight policies' checks: branch ``flight``
11        test_every_count_option_has_a_bound, test_memory_is_planned_before_a_study
12        test_tiny_demands_start_where_the_solver_works (and _at_the_lower_end, slow)
13        test_a_silent_scheduler_is_refused_within_its_timeout
14        test_sca_refuses_a_size_that_would_take_the_machine
15        test_a_5000_digit_integer_is_exit_2_naming_n
rough     test_montecarlo_full_disk_names_the_draw_and_the_kept_draws (slow),
          test_duplex_signal_after_its_set_says_complete (slow),
          test_a_sweep_energy_of_1e308_is_refused_without_warnings,
          test_duplex_quick_refuses_n_seeds, test_tiny_eta_prints_no_casadi_warning (slow),
          test_a_folder_in_place_of_a_flight_file_is_refused_before_flying
========  ==========================================================================
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from test_reliability import (
    fill,
    leftovers,
    one_line,
    small_fs,  # noqa: F401 - a fixture
    tree_bytes,
)

from casadi_uav import Scenario
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from casadi_uav.cli_types import OPTION_BOUNDS
from casadi_uav.draws import draw_path
from casadi_uav.executors import ProcessExecutor
from casadi_uav.io import (
    load_solution,
    read_json,
    save_scenario,
    scenario_to_dict,
    solution_to_dict,
    write_json,
)
from casadi_uav.methods import METHODS, Method
from casadi_uav.records import read_solution, solve_method

MODULE = [sys.executable, "-m", "casadi_uav"]
#: Seconds a subprocess may take to reach the file the test watches.
STARTUP_TIMEOUT = 120.0
#: Seconds a subprocess may take to exit after its signal (a hang fails the test).
EXIT_TIMEOUT = 60.0


# --------------------------------------------------------------------------- helpers
def file_key(path) -> tuple | None:
    """What identifies a version of a file: (inode, mtime, size), None when absent."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def changed(path):
    """A predicate that becomes true when ``path`` is replaced, written or appears."""
    before = file_key(path)
    return lambda: file_key(path) not in (before,) and file_key(path) is not None


def signal_when(proc: subprocess.Popen, predicate, sig: int) -> None:
    """Send ``sig`` to ``proc`` at the instant ``predicate()`` becomes true (polled every
    millisecond); fail if the process ends first or nothing happens in time."""
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended (exit {proc.returncode}) before the "
                                 f"watched change: {proc.stderr.read().decode()[-2000:]}")
        if time.monotonic() > deadline:
            raise AssertionError("the watched change did not come in time")
        time.sleep(0.001)
    proc.send_signal(sig)


def run_cli(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def no_solve(monkeypatch) -> list:
    """Record (instead of run) every method run and every flight."""
    solved: list = []
    monkeypatch.setattr(Method, "run", lambda self, *a, **k: solved.append(self.name))
    return solved


def start(argv, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(MODULE + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            **kwargs)


def finish(proc: subprocess.Popen) -> tuple[int, str]:
    _, err = proc.communicate(timeout=EXIT_TIMEOUT)
    return proc.returncode, err.decode()


def draws_on_disk(folder) -> int:
    return len([n for n in os.listdir(folder) if n.startswith("draw_")
                and n.endswith(".json") and not n.endswith(".failed.json")])


# --------------------------------------------------------------------------- defect 3
MC = ["montecarlo", "--N", "3", "--methods", "benchmark1", "--serial", "--no-progress"]
TABLES = ("summary.csv", "records.csv", "summary.json")


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                               (signal.SIGINT, 130, "interrupted")],
                         ids=["SIGTERM", "SIGINT"])
def test_montecarlo_signal_at_the_last_draw_counts_what_is_on_disk(sig, status, word,
                                                                   tmp_path):
    """2 draws there before, the signal as the 5th of 5 draw files appears: the line counts
    the 5 draws on disk (main said "no result file was written or changed"), and the tables
    are the earlier study's or this one's, never mixed."""
    out = tmp_path / "mc"
    subprocess.run(MODULE + MC + ["--n-seeds", "2", "--out", str(out)], check=True,
                   capture_output=True, timeout=STARTUP_TIMEOUT)
    before = {name: (out / name).read_bytes() for name in TABLES}
    proc = start(MC + ["--n-seeds", "5", "--out", str(out)])
    signal_when(proc, changed(draw_path(out, 4)), sig)
    code, err = finish(proc)
    assert code == status, err
    line = one_line(err)
    assert draws_on_disk(out) == 5
    tables = {name: (out / name).read_bytes() for name in TABLES}
    if "complete" in line:
        assert line == (f"{word}: the study was complete first: 5 finished draw(s) and its "
                        f"tables written in {out}")
        assert all(tables[n] != before[n] for n in TABLES)
    else:
        assert line == f"{word}: 5 finished draw(s) kept in {out}; the same command resumes"
        assert tables == before
    assert leftovers(out) == []


@pytest.mark.slow
def test_montecarlo_signal_during_its_tables_says_the_study_is_complete(tmp_path):
    """The signal as the tables are renamed into place: held by their commit, then the line
    says the study was complete (main said "the result set was completed first: 3 files",
    silent about the 3 draws this run wrote)."""
    out = tmp_path / "mc"
    subprocess.run(MODULE + MC + ["--n-seeds", "2", "--out", str(out)], check=True,
                   capture_output=True, timeout=STARTUP_TIMEOUT)
    proc = start(MC + ["--n-seeds", "5", "--out", str(out)])
    signal_when(proc, changed(out / "summary.csv"), signal.SIGTERM)
    code, err = finish(proc)
    assert code == 143, err
    assert one_line(err) == ("terminated (SIGTERM): the study was complete first: 5 finished "
                             f"draw(s) and its tables written in {out}")
    assert read_json(out / "summary.json")["summary"][0]["n_draws"] == 5


# --------------------------------------------------------------------------- defect 4
def linger_at_exit(task):
    """A worker task whose process takes 30 s to exit once asked to: at its exit it writes
    ``task[0]`` and waits; ``task[1]`` would appear only if it was not stopped."""
    import atexit

    marker, survived = task

    def linger():
        open(marker, "w").close()
        time.sleep(30)
        open(survived, "w").close()

    atexit.register(linger)
    return os.getpid()


@pytest.mark.slow
def test_a_signal_while_the_workers_exit_is_delivered(tmp_path):
    """Main dropped a signal that came while the pool shut down (``interrupts_ignored`` in
    ``ProcessExecutor.close``): the command went on and exited 0 with no line. Now the workers
    are stopped at once and the signal is raised when they are gone."""
    tasks = [(str(tmp_path / f"exiting{i}"), str(tmp_path / f"survived{i}")) for i in (0, 1)]
    executor = ProcessExecutor(2)
    pids = []
    executor.run(linger_at_exit, tasks, pids.append)
    assert len(set(pids)) == 2

    def send_when_exiting():
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while not os.path.exists(tasks[0][0]) and time.monotonic() < deadline:
            time.sleep(0.001)
        os.kill(os.getpid(), signal.SIGINT)

    watcher = threading.Thread(target=send_when_exiting)
    watcher.start()
    with pytest.raises(KeyboardInterrupt):
        executor.close()
    watcher.join()
    assert executor.pids == []
    for pid in pids:  # stopped, not waited for
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split(
            ")")[-1].split()[0] == "Z"
    assert not any(os.path.exists(survived) for _, survived in tasks)


# --------------------------------------------------------------------------- defect 5
def test_duplex_refuses_a_linked_point_folder_before_solving(tmp_path, capsys, monkeypatch):
    """``F/linear_kappa0.005_beta0.1_joint -> /elsewhere``: main wrote 6 files in /elsewhere."""
    out, elsewhere = tmp_path / "F", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "linear_kappa0.005_beta0.1_joint").symlink_to(elsewhere)
    solved = no_solve(monkeypatch)
    code, _, err = run_cli(["duplex", "--quick", "--harvesters", "linear", "--serial",
                            "--no-progress", "--out", str(out)], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "--out" in line
    assert "linear_kappa0.005_beta0.1_joint" in line and "elsewhere" in line, line
    assert solved == [] and os.listdir(elsewhere) == []
    # a link that stays inside the folder mixes two results: refused as well
    os.unlink(out / "linear_kappa0.005_beta0.1_joint")
    (out / "other").mkdir()
    (out / "linear_kappa0.005_beta0.1_joint").symlink_to(out / "other")
    code, _, err = run_cli(["duplex", "--quick", "--harvesters", "linear", "--serial",
                            "--no-progress", "--out", str(out)], capsys)
    assert code == EXIT_BAD_INPUT and "symbolic link" in one_line(err)
    assert solved == [] and os.listdir(out / "other") == []


def test_every_write_is_refused_through_a_link_below_out(tmp_path):
    """The one path guard: a ResultSet confined to --out refuses a folder of its own that
    is a link, wherever the link points."""
    from casadi_uav.output import OutputPathError, ResultSet, confine, journal

    out, elsewhere = tmp_path / "F", tmp_path / "elsewhere"
    (out / "inner").mkdir(parents=True)
    elsewhere.mkdir()
    (out / "away").symlink_to(elsewhere)
    (out / "alias").symlink_to(out / "inner")
    with journal() as log:
        confine(out)
        for folder in (out / "away", out / "alias"):
            with pytest.raises(OutputPathError, match="symbolic link"):
                ResultSet(folder)
        with pytest.raises(OutputPathError):
            write_json(out / "alias" / "x.json", {})
        with pytest.raises(OutputPathError):
            ResultSet(tmp_path / "beside")  # outside --out altogether
        write_json(out / "inner" / "x.json", {"ok": 1})
    assert os.listdir(elsewhere) == [] and log.written == [str(out / "inner" / "x.json")]


# --------------------------------------------------------------------------- defect 6
def test_a_draw_whose_benchmark_carries_another_decision_is_solved_again(tmp_path, capsys):
    """A self-consistent draw file whose benchmark1 record carries the joint decision (and
    the energies the evaluator gives it): main reused it, so benchmark 1 "cost" joint's
    energy. The reader checks the decision against the method's definition."""
    out = tmp_path / "mc"
    argv = ["montecarlo", "--N", "3", "--n-seeds", "1", "--methods", "joint,benchmark1",
            "--serial", "--no-progress", "--out", str(out)]
    assert run_cli(argv, capsys)[0] == EXIT_OK
    draw = read_json(draw_path(out, 0))
    joint, bench = draw["records"]["joint"], draw["records"]["benchmark1"]
    true_energy = bench["energy"]
    for key in ("q", "P", "X"):
        bench["solution"][key] = joint["solution"][key]
    for key in ("energy", "propulsion_energy", "wpt_energy", "status", "feasible"):
        bench[key] = joint[key]
    write_json(draw_path(out, 0), draw)
    code, stdout, _ = run_cli(argv, capsys)
    assert code == EXIT_OK and "1 draws solved, 0 read back" in stdout
    rows = {r["method"]: r for r in read_json(out / "summary.json")["summary"]}
    assert rows["benchmark1"]["mean"] == true_energy != joint["energy"]


def test_a_hybrid_decision_labelled_joint_is_refused(tmp_path, capsys, paper_scenario):
    """A joint solution file given ``fractions`` (a hybrid decision) under the name joint:
    main drew its figures as joint's. Refused by the reader and by ``figures``."""
    scenario = Scenario.generate(0, N=3)
    sol = solve_method(scenario, "benchmark2")
    obj = solution_to_dict(sol)
    obj["method"] = "joint"
    obj["fractions"] = [[0.0, 1.0, 0.0]] * scenario.N  # the same slot split, as a hybrid
    with pytest.raises(ValueError, match="hybrid"):
        read_solution(obj)
    good = solution_to_dict(sol)
    good["method"] = "benchmark1"  # benchmark 2's line under benchmark 1's name
    with pytest.raises(ValueError, match="trajectory of benchmark1"):
        read_solution(good)
    res = tmp_path / "res"
    write_json(res / "solutions" / "joint.json", obj)
    code, _, err = run_cli(["figures", "--results", str(res), "--out", str(tmp_path / "f")],
                           capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "joint.json" in line and "hybrid" in line, line
    assert not (tmp_path / "f").exists() or os.listdir(tmp_path / "f") == []


def test_load_solution_never_reads_a_diagnosis(tmp_path):
    """main kept a forged diagnosis message, its P_max and a forged
    ``infeasibility_certified: true`` on a feasible solution."""
    sol = solve_method(Scenario.generate(0, N=3), "benchmark1")
    assert sol.ok
    obj = solution_to_dict(sol)
    obj["info"] = {**obj["info"], "infeasibility_certified": True,
                   "diagnosis": {"certified": False, "message": "forged: buy a bigger UAV",
                                 "min_p_max": 1e-9}}
    path = tmp_path / "forged.json"
    write_json(path, obj)
    loaded = load_solution(path)
    assert loaded.ok and "diagnosis" not in loaded.info
    assert "infeasibility_certified" not in loaded.info


# --------------------------------------------------------------------------- defect 7
@pytest.mark.slow
def test_compare_leaves_only_this_runs_solutions(tmp_path, capsys):
    """Into a folder of ``compare --methods joint,benchmark1 --seed 1``, a compare of other
    methods left solutions/joint.json behind, and ``figures`` then refused the folder."""
    out = tmp_path / "cmp"
    assert run_cli(["compare", "--methods", "joint,benchmark1", "--seed", "1", "--N", "3",
                    "--out", str(out)], capsys)[0] == EXIT_OK
    code, stdout, _ = run_cli(["compare", "--methods", "benchmark1,benchmark2", "--N", "3",
                               "--out", str(out)], capsys)
    assert code == EXIT_OK
    assert sorted(os.listdir(out / "solutions")) == ["benchmark1.json", "benchmark2.json"]
    assert f"removed {out / 'solutions' / 'joint.json'} (superseded)" in stdout
    assert run_cli(["figures", "--results", str(out), "--out", str(tmp_path / "figs")],
                   capsys)[0] == EXIT_OK
    assert leftovers(out) == []


# --------------------------------------------------------------------------- defect 11
BIG = "1000000000"
#: (argv, the option named): every count option at 10^9 (and the spellings of the issue).
TOO_LARGE = [
    (["fly", "--policy", "hedged", "--samples", "1000000", "--N", "3"], "--samples"),
    (["fly", "--policy", "hedged", "--samples", "1e20"], "--samples"),
    (["fly", "--policy", "hedged", "--samples", "100000000000000000000"], "--samples"),
    (["duplex", "--n-seeds", BIG], "--n-seeds"),
    (["montecarlo", "--n-seeds", BIG], "--n-seeds"),
    (["fly-study", "--n-seeds", BIG], "--n-seeds"),
    (["fly-study", "--realizations", BIG], "--realizations"),
    (["sweep", "--t-points", "100000000"], "--t-points"),
    (["solve", "--method", "joint", "--starts", BIG], "--starts"),
    (["compare", "--methods", "sca-paper", "--max-outer", BIG], "--max-outer"),
    (["compare", "--methods", "sca-paper", "--max-inner", BIG], "--max-inner"),
    (["montecarlo", "--workers", BIG], "--workers"),
    (["duplex", "--workers", BIG], "--workers"),
    (["solve", "--method", "joint", "--N", BIG], "--N"),
    (["solve", "--method", "joint", "--K", BIG], "--K"),
    (["solve", "--method", "joint", "--M", BIG], "--M"),
    (["solve", "--method", "joint", "--seed", "9" * 30], "--seed"),
    (["sweep", "--t-values", ",".join(str(1 + i / 1e4) for i in range(1001))],
     "--t-values"),
]


@pytest.mark.parametrize("argv, option", TOO_LARGE, ids=[" ".join(a)[:60] for a, _ in TOO_LARGE])
def test_every_count_option_has_a_bound(argv, option, tmp_path, capsys, monkeypatch):
    solved = no_solve(monkeypatch)
    out = tmp_path / "out"
    code, stdout, err = run_cli(argv + ["--out", str(out)], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and option in line, line
    assert len(line) < 400 and solved == [] and not out.exists()


def test_the_bounds_table_names_every_count_option_of_every_command():
    from casadi_uav.cli import build_parser

    counts = set()
    for action in build_parser()._subparsers._group_actions[0].choices.values():
        for option in action._actions:
            name = getattr(option.type, "__name__", "")
            if name.startswith("bounded_int("):
                counts.add(name[len("bounded_int("):-1])
            elif name in ("positive_int", "nonnegative_int"):
                counts.add(f"unbounded {option.option_strings}")
    assert counts <= set(OPTION_BOUNDS), counts - set(OPTION_BOUNDS)


def test_memory_is_planned_before_a_study(tmp_path, capsys, monkeypatch):
    """Within every bound, but 72 grid points x 10,000 draws of records: refused up front,
    naming the options and the estimate."""
    solved = no_solve(monkeypatch)
    out = tmp_path / "out"
    code, _, err = run_cli(["duplex", "--n-seeds", "10000", "--serial", "--out", str(out)],
                           capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "--n-seeds" in line and "GiB" in line, line
    assert solved == [] and not out.exists()


# --------------------------------------------------------------------------- defect 12
@pytest.mark.parametrize("R", [1e-30, 1e-12, 0.0])
def test_tiny_demands_start_where_the_solver_works(R, tmp_path, capsys, monkeypatch):
    """R_k = 1e-30 ended "failed" after 35 s, 1e-12 at the iteration cap at 0.57 J (against
    0.2667 J): the range of R_k now starts at 1e-6 bit, where every method was measured to
    work; a zero demand is trivially served (the message says so)."""
    solved = no_solve(monkeypatch)
    path = tmp_path / "tiny.json"
    obj = scenario_to_dict(Scenario.generate(0))
    obj["R"] = [R, 256.0, 256.0, 256.0]
    path.write_text(json.dumps(obj))
    code, _, err = run_cli(["solve", "--method", "joint", "--scenario-file", str(path)],
                           capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "'R'" in line and "1e-6" in line, line
    assert "trivially served" in line and solved == []


@pytest.mark.slow
def test_tiny_demands_at_the_lower_end_are_solved():
    """At the lower end of the range the joint NLP gives the small-demand optimum (the
    propulsion-only floor of the paper scenario, 0.26667 J) with status success."""
    sol = METHODS["joint"].run(Scenario.generate(0, R=np.full(4, 1e-6)))
    assert sol.status == "success"
    assert sol.energy == pytest.approx(0.2666667, rel=1e-6)


# --------------------------------------------------------------------------- defect 13
@pytest.mark.slow
def test_a_silent_scheduler_is_refused_within_its_timeout(tmp_path):
    """A listener that accepts TCP and never answers kept ``montecarlo --scheduler`` waiting
    40 s (the README promises 3 s). Now exit 2 naming --scheduler, nothing written."""
    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    port = server.getsockname()[1]
    accepted = []

    def accept():
        while True:
            try:
                accepted.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    out = tmp_path / "mc"
    try:
        proc = subprocess.run(MODULE + ["montecarlo", "--scheduler", f"tcp://127.0.0.1:{port}",
                                        "--n-seeds", "1", "--methods", "benchmark1",
                                        "--out", str(out)],
                              capture_output=True, text=True, timeout=30)
    finally:
        server.close()
    line = one_line(proc.stderr)
    assert proc.returncode == EXIT_BAD_INPUT and "--scheduler" in line, line
    assert "no Dask handshake" in line and accepted and not out.exists()


# --------------------------------------------------------------------------- defect 14
def test_sca_refuses_a_size_that_would_take_the_machine(tmp_path, capsys, monkeypatch):
    """sca-paper at M = 32, K = 4, N = 16 reached 3.6 GB and honoured SIGTERM after 40 s: its
    size estimate now refuses it up front, naming the size; the paper size passes."""
    solved = no_solve(monkeypatch)
    out = tmp_path / "sca.json"
    code, _, err = run_cli(["solve", "--method", "sca-paper", "--M", "32", "--K", "4",
                            "--N", "16", "--out", str(out)], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "sca-paper" in line and "M = 32" in line, line
    assert "GiB" in line and solved == [] and not out.exists()
    for argv in (["compare", "--methods", "joint,sca-conservative"],
                 ["sweep", "--methods", "sca-paper", "--t-values", "1"],
                 ["montecarlo", "--methods", "sca-paper"]):
        code, _, err = run_cli(argv + ["--M", "32", "--K", "4", "--N", "16", "--out",
                                       str(tmp_path / "x")], capsys)
        assert code == EXIT_BAD_INPUT and "GiB" in one_line(err)
    from casadi_uav.records import SCA_MEMORY_LIMIT, sca_memory_estimate

    assert sca_memory_estimate(Scenario.generate(0)) < 0.1 * SCA_MEMORY_LIMIT


# --------------------------------------------------------------------------- defect 15
def test_a_5000_digit_integer_is_exit_2_naming_n(tmp_path, capsys, monkeypatch):
    solved = no_solve(monkeypatch)
    huge = "9" * 5000
    code, _, err = run_cli(["solve", "--method", "benchmark1", "--N", huge], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "--N" in line and len(line) < 300, line[:300]
    path = tmp_path / "huge.json"
    text = json.dumps(scenario_to_dict(Scenario.generate(0, N=3)))
    path.write_text(text.replace('"N": 3', f'"N": {huge}'))
    code, _, err = run_cli(["solve", "--method", "benchmark1", "--scenario-file", str(path)],
                           capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "'N'" in line and len(line) < 300, line[:300]
    assert solved == []


# --------------------------------------------------------------------------- rough
@pytest.mark.slow
def test_montecarlo_full_disk_names_the_draw_and_the_kept_draws(small_fs):  # noqa: F811
    """A full disk while a draw is written printed ``failed: OSError: [Errno 28]``, naming
    neither the file nor the kept draws."""
    out = small_fs / "mc"
    argv = MODULE + MC + ["--N", "16", "--out", str(out)]
    subprocess.run(argv + ["--n-seeds", "1"], check=True, capture_output=True,
                   timeout=STARTUP_TIMEOUT)
    filler = fill(small_fs, 4 << 10)
    proc = subprocess.run(argv + ["--n-seeds", "3"], capture_output=True, text=True,
                          timeout=STARTUP_TIMEOUT)
    os.unlink(filler)
    line = one_line(proc.stderr)
    assert proc.returncode == EXIT_FAILED, proc.stderr
    assert f"could not write '{out}{os.sep}draw_000001.json" in line, line
    assert "No space left on device" in line and "1 finished draw(s) kept" in line, line
    assert draws_on_disk(out) == 1 and leftovers(out) == []


@pytest.mark.slow
def test_duplex_signal_after_its_set_says_complete(tmp_path):
    """A signal as the study's tables are committed: main said "8 finished draw(s) kept ...;
    the same command resumes" about a complete set."""
    out = tmp_path / "dx"
    argv = ["duplex", "--quick", "--harvesters", "linear", "--serial", "--no-progress",
            "--out", str(out)]
    subprocess.run(MODULE + argv, check=True, capture_output=True, timeout=600)
    proc = start(argv)
    signal_when(proc, changed(out / "duplex.json"), signal.SIGTERM)
    code, err = finish(proc)
    assert code == 143, err
    line = one_line(err)
    assert line.startswith("terminated (SIGTERM): the study was complete first: ") and \
        "resumes" not in line, line
    assert leftovers(out) == []


@pytest.mark.slow
def test_a_sweep_energy_of_1e308_is_refused_without_warnings(tmp_path):
    out = tmp_path / "sw"
    subprocess.run(MODULE + ["sweep", "--t-values", "0.8,1.6", "--methods", "benchmark2",
                             "--N", "3", "--out", str(out), "--no-progress"],
                   check=True, capture_output=True, timeout=STARTUP_TIMEOUT)
    obj = read_json(out / "sweep.json")
    obj["rows"][1]["energy"] = 1e308
    write_json(out / "sweep.json", obj)
    proc = subprocess.run(MODULE + ["figures", "--results", str(out), "--out",
                                    str(tmp_path / "f")], capture_output=True, text=True,
                          timeout=STARTUP_TIMEOUT)
    line = one_line(proc.stderr)  # no matplotlib warning beside it
    assert proc.returncode == EXIT_BAD_INPUT and "rows[1].energy" in line, line


def test_duplex_quick_refuses_n_seeds(tmp_path, capsys, monkeypatch):
    solved = no_solve(monkeypatch)
    code, _, err = run_cli(["duplex", "--quick", "--n-seeds", "5", "--out",
                            str(tmp_path / "d")], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "--n-seeds" in line and "--quick" in line
    assert solved == []


@pytest.mark.slow
def test_tiny_eta_prints_no_casadi_warning(tmp_path):
    """eta = 1e-300 (inside the range): the answer came with 48 CasADi warnings of NaN
    gradients from the diagnosis' solves (the beam unit of the NLP was 1e300 W)."""
    path = tmp_path / "eta.json"
    save_scenario(Scenario.generate(0, eta=1e-300), path)
    proc = subprocess.run(MODULE + ["solve", "--method", "joint", "--scenario-file",
                                    str(path)], capture_output=True, text=True,
                          timeout=STARTUP_TIMEOUT)
    assert proc.returncode == EXIT_FAILED
    assert "WARNING" not in proc.stdout + proc.stderr, (proc.stdout + proc.stderr)[-2000:]
    assert "Infeasible (certified)" in proc.stdout


@pytest.mark.slow
def test_a_symlink_in_place_of_a_result_is_replaced_never_written_through(tmp_path, capsys):
    out, elsewhere = tmp_path / "cmp", tmp_path / "elsewhere"
    (out / "solutions").mkdir(parents=True)
    elsewhere.mkdir()
    (out / "solutions" / "benchmark1.json").symlink_to(elsewhere / "victim.json")
    assert run_cli(["compare", "--methods", "benchmark1", "--N", "3", "--out", str(out)],
                   capsys)[0] == EXIT_OK
    assert os.listdir(elsewhere) == []
    assert not os.path.islink(out / "solutions" / "benchmark1.json")
    assert read_solution(out / "solutions" / "benchmark1.json").method == "benchmark1"


@pytest.mark.slow
def test_a_failed_solution_of_another_scenario_never_mixes_a_set(tmp_path, capsys):
    """The set a command leaves is what it wrote: a later solve without --plot removes the
    figures of the earlier solution (they drew another decision)."""
    out = tmp_path / "res"
    assert run_cli(["solve", "--method", "benchmark1", "--N", "3", "--plot", "--out",
                    str(out / "b1.json")], capsys)[0] == EXIT_OK
    assert run_cli(["solve", "--method", "benchmark1", "--N", "3", "--seed", "1", "--out",
                    str(out / "b1.json")], capsys)[0] == EXIT_OK
    assert sorted(tree_bytes(out)) == ["b1.json"]


# --------------------------------------------------------------------------- defects 1, 2
STUDY = ["fly-study", "--quick", "--policies", "oracle,hedged", "--serial", "--no-progress"]
STUDY_SET = ("flights.csv", "summary.csv", "summary.json", "energy_ratio.png",
             "energy_ratio.pdf", "flight_slots.png", "flight_slots.pdf")
FLY = ["fly", "--policy", "hedged", "--N", "3", "--plot", "--no-progress"]
FLY_SET = ("flight.json", "flight_slots.png", "flight_slots.pdf")


def inodes(folder, names) -> dict[str, int | None]:
    return {name: (file_key(os.path.join(folder, name)) or (None,))[0] for name in names}


def whole(before: dict, after: dict) -> str:
    """"old" when no file of a set was replaced, "new" when every one was (a commit renames
    each file into place: a new inode); a mixed set fails."""
    replaced = {name for name in before if after[name] != before[name]}
    assert replaced in (set(), set(before)), f"mixed set: {sorted(replaced)} replaced"
    return "new" if replaced else "old"


def staged(folder, name):
    """A predicate: the hidden staged file of ``name`` (a set is being written) exists."""
    prefix = f".{name}."
    return lambda: any(n.startswith(prefix) and n.endswith(".staged")
                       for n in os.listdir(folder))


@pytest.fixture
def flown_study(tmp_path):
    out = tmp_path / "F"
    subprocess.run(MODULE + STUDY + ["--out", str(out)], check=True, capture_output=True,
                   timeout=STARTUP_TIMEOUT)
    for seed in (0, 1):  # two flights to fly again
        os.unlink(out / "flights" / "hedged" / f"s{seed:06d}_r0000.json")
    return out


@pytest.mark.slow
def test_fly_study_signal_at_flights_csv_leaves_one_whole_set(flown_study):
    """SIGHUP just after F/flights.csv changed: main exited 129 saying "no result file was
    written or changed" with flights.csv and two flights new, summary and figures old."""
    out = flown_study
    before = inodes(out, STUDY_SET)
    proc = start(STUDY + ["--out", str(out)])
    signal_when(proc, changed(out / "flights.csv"), signal.SIGHUP)
    code, err = finish(proc)
    assert code == 129, err
    assert whole(before, inodes(out, STUDY_SET)) == "new"
    assert one_line(err) == ("hung up (SIGHUP): the study was complete first: 4 finished "
                             f"flight(s) and its tables written in {out}")
    assert leftovers(out) == []


@pytest.mark.slow
def test_fly_study_second_signal_abandons_the_whole_set(flown_study):
    """A second signal while the set is staged: nothing of it is written (main replaced 5 of
    its 7 files and said the same)."""
    out = flown_study
    before = inodes(out, STUDY_SET)
    proc = start(STUDY + ["--out", str(out)])
    signal_when(proc, staged(out, "flights.csv"), signal.SIGHUP)
    signal_when(proc, staged(out, "energy_ratio.png"), signal.SIGTERM)
    code, err = finish(proc)
    assert code == 129, err  # the first signal decides
    assert whole(before, inodes(out, STUDY_SET)) == "old"
    assert one_line(err) == ("hung up (SIGHUP): 4 finished flight(s) kept in "
                             f"{out}; the same command resumes")
    assert leftovers(out) == []


def flights_on_disk(folder) -> int:
    base = os.path.join(folder, "flights")
    return sum(1 for label in os.listdir(base) for n in os.listdir(os.path.join(base, label))
               if n.endswith(".json") and not n.endswith(".failed.json"))


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                               (signal.SIGINT, 130, "interrupted")],
                         ids=["SIGTERM", "SIGINT"])
def test_fly_study_signal_mid_study_counts_the_flights_on_disk(sig, status, word,
                                                               flown_study):
    """The signal as the first of the two flights flown again appears: the line counts the
    flights on disk (main said "no result file was written or changed", or named only the
    one flight file's set), and the tables and figures are the earlier study's."""
    out = flown_study
    before = inodes(out, STUDY_SET)
    proc = start(STUDY + ["--out", str(out)])
    signal_when(proc, changed(out / "flights" / "hedged" / "s000000_r0000.json"), sig)
    code, err = finish(proc)
    assert code == status, err
    line = one_line(err)
    kept = flights_on_disk(out)
    if "complete" in line:  # the last flight and the set were done before the signal came
        assert line == (f"{word}: the study was complete first: {kept} finished flight(s) "
                        f"and its tables written in {out}")
        assert whole(before, inodes(out, STUDY_SET)) == "new"
    else:
        assert kept in (3, 4)
        assert line == f"{word}: {kept} finished flight(s) kept in {out}; the same command " \
            "resumes"
        assert whole(before, inodes(out, STUDY_SET)) == "old"
    assert leftovers(out) == []


@pytest.mark.slow
def test_fly_study_full_disk_names_the_file_and_keeps_the_earlier_set(small_fs):  # noqa: F811
    out = small_fs / "F"
    subprocess.run(MODULE + STUDY + ["--out", str(out)], check=True, capture_output=True,
                   timeout=STARTUP_TIMEOUT)
    os.unlink(out / "flights" / "hedged" / "s000000_r0000.json")
    before = tree_bytes(out)
    filler = fill(small_fs, 36 << 10)
    proc = subprocess.run(MODULE + STUDY + ["--out", str(out)], capture_output=True,
                          text=True, timeout=STARTUP_TIMEOUT)
    os.unlink(filler)
    assert proc.returncode == EXIT_FAILED, proc.stderr
    line = one_line(proc.stderr)
    assert "No space left on device" in line and f"could not write '{out}" in line, line
    assert "finished flight(s) kept in" in line, line
    after = tree_bytes(out)
    assert {name: after[name] for name in STUDY_SET} == {name: before[name]
                                                          for name in STUDY_SET}
    assert leftovers(out) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                               (signal.SIGHUP, 129, "hung up (SIGHUP)")],
                         ids=["SIGTERM", "SIGHUP"])
def test_fly_plot_signal_at_flight_json_leaves_one_whole_set(sig, status, word, tmp_path):
    """SIGTERM after flight.json changes: main left the new flight.json beside the old
    figures, and said nothing was written."""
    out = tmp_path / "F"
    subprocess.run(MODULE + FLY + ["--out", str(out)], check=True, capture_output=True,
                   timeout=STARTUP_TIMEOUT)
    before = inodes(out, FLY_SET)
    proc = start(FLY + ["--seed", "1", "--out", str(out)])
    signal_when(proc, changed(out / "flight.json"), sig)
    code, err = finish(proc)
    assert code == status, err
    assert whole(before, inodes(out, FLY_SET)) == "new"
    assert one_line(err) == f"{word}: the result set was completed first: 3 files written " \
        f"in '{out}'"
    assert read_json(out / "flight.json")["scenario"]["seed"] == 1


@pytest.mark.slow
def test_fly_plot_full_disk_keeps_the_earlier_set(small_fs):  # noqa: F811
    out = small_fs / "F"
    subprocess.run(MODULE + FLY + ["--out", str(out)], check=True, capture_output=True,
                   timeout=STARTUP_TIMEOUT)
    before = tree_bytes(out)
    filler = fill(small_fs, 28 << 10)
    proc = subprocess.run(MODULE + FLY + ["--seed", "1", "--out", str(out)],
                          capture_output=True, text=True, timeout=STARTUP_TIMEOUT)
    os.unlink(filler)
    assert proc.returncode == EXIT_FAILED, proc.stderr
    line = one_line(proc.stderr)
    assert "No space left on device" in line and "nothing of this result set" in line, line
    assert tree_bytes(out) == before


def test_fly_study_refuses_a_linked_flight_folder_before_flying(tmp_path, capsys,
                                                                monkeypatch):
    """``F/flights/hedged -> /elsewhere``: main flew and wrote the flights there."""
    import casadi_uav.cli_flight as cli_flight

    flown = []
    monkeypatch.setattr(cli_flight, "fly_study", lambda *a, **k: flown.append(1))
    out, elsewhere = tmp_path / "F", tmp_path / "elsewhere"
    (out / "flights").mkdir(parents=True)
    elsewhere.mkdir()
    (out / "flights" / "hedged").symlink_to(elsewhere)
    code, _, err = run_cli(STUDY + ["--out", str(out)], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "--out" in line and "symbolic link" in line, line
    assert flown == [] and os.listdir(elsewhere) == []


def test_a_folder_in_place_of_a_flight_file_is_refused_before_flying(tmp_path, capsys,
                                                                    monkeypatch):
    """main flew the study, then raised IsADirectoryError when it wrote the flight."""
    import casadi_uav.cli_flight as cli_flight

    flown = []
    monkeypatch.setattr(cli_flight, "fly_study", lambda *a, **k: flown.append(1))
    out = tmp_path / "F"
    (out / "flights" / "hedged" / "s000001_r0000.json").mkdir(parents=True)
    code, _, err = run_cli(STUDY + ["--out", str(out)], capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "s000001_r0000.json" in line and "folder" in line, line
    assert flown == []
    (out / "flights" / "hedged" / "s000001_r0000.json").rmdir()
    (out / "flight_slots.png").mkdir()
    code, _, err = run_cli(FLY + ["--out", str(out)], capsys)
    assert code == EXIT_BAD_INPUT and "flight_slots.png" in one_line(err)


# --------------------------------------------------------------------------- the hostile run
@pytest.mark.parametrize("method", ["benchmark1", "benchmark2", "joint-hd"])
def test_a_true_solution_file_is_read_back(method, tmp_path):
    """benchmarks/hostile.py: after the merge with main, every solution file was refused
    (``Method.optimises_trajectory`` was gone, and the design compared as an object with a
    name), so ``figures`` and ``duplex`` exited 1 on their own results."""
    sol = solve_method(Scenario.generate(0, N=3), method)
    path = tmp_path / f"{method}.json"
    write_json(path, solution_to_dict(sol))
    assert read_solution(path, method=method).energy == pytest.approx(sol.energy)


@pytest.mark.slow
def test_figures_leaves_only_this_runs_figures(tmp_path, capsys):
    """benchmarks/hostile.py: ``figures`` into a folder of an earlier ``figures`` left the
    earlier run's per-method charts (slots_benchmark2.*) beside this run's figures."""
    runs = {"two": "benchmark1,benchmark2", "one": "benchmark1"}
    for name, methods in runs.items():
        assert run_cli(["compare", "--methods", methods, "--N", "3", "--no-progress",
                        "--out", str(tmp_path / name)], capsys)[0] == EXIT_OK
    figs = tmp_path / "figs"
    for name in runs:
        code, stdout, _ = run_cli(["figures", "--results", str(tmp_path / name), "--out",
                                   str(figs)], capsys)
        assert code == EXIT_OK
    assert not any(n.startswith("slots_benchmark2") for n in os.listdir(figs))
    assert f"removed {figs / 'slots_benchmark2.png'} (superseded)" in stdout
    assert leftovers(figs) == []


@pytest.mark.parametrize("forge, field", [
    (lambda rows: rows[1].update(energy=rows[1]["energy"] / 2), "rows[1].energy"),
    (lambda rows: rows[1].update(method="joint"), "rows[1].method"),
    (lambda rows: rows[1].update(t_move=rows[0]["t_move"]), "rows[1]"),
], ids=["energy-not-its-parts", "another-method", "a-second-row"])
def test_a_sweep_row_that_claims_what_it_is_not_is_refused(forge, field, tmp_path, capsys):
    """benchmarks/hostile.py: a sweep row whose energy was halved, or relabelled as another
    method, was drawn as it was; now its claims are checked (energy = propulsion + WPT, the
    sweep's own methods and moving times, one row per point)."""
    out = tmp_path / "sw"
    assert run_cli(["sweep", "--t-values", "0.8,1.6", "--methods", "benchmark2", "--N", "3",
                    "--no-progress", "--out", str(out)], capsys)[0] == EXIT_OK
    obj = read_json(out / "sweep.json")
    forge(obj["rows"])
    write_json(out / "sweep.json", obj)
    code, _, err = run_cli(["figures", "--results", str(out), "--out", str(tmp_path / "f")],
                           capsys)
    line = one_line(err)
    assert code == EXIT_BAD_INPUT and "sweep.json" in line and field in line, line
    assert not (tmp_path / "f").exists() or os.listdir(tmp_path / "f") == []


def test_a_read_back_draws_recorded_timing_is_marked_as_read(tmp_path, capsys):
    """benchmarks/hostile.py: a draw file given a solve_time of 1e-9 s, read back by the
    next run, put 1e-9 s in summary.json's mean_solve_time as if measured. The summary now
    names the draws read back (their timings are the files')."""
    out = tmp_path / "mc"
    argv = ["montecarlo", "--N", "3", "--n-seeds", "1", "--methods", "benchmark1",
            "--serial", "--no-progress", "--out", str(out)]
    assert run_cli(argv, capsys)[0] == EXIT_OK
    assert read_json(out / "summary.json")["read_back_seeds"] == []
    draw = read_json(draw_path(out, 0))
    draw["records"]["benchmark1"]["solve_time"] = 1e-9
    write_json(draw_path(out, 0), draw)
    assert run_cli(argv, capsys)[0] == EXIT_OK
    summary = read_json(out / "summary.json")
    assert summary["read_back_seeds"] == [0]


def test_the_readme_holds_the_bounds_table():
    """The README's bounds table ("Reliability") is made from OPTION_BOUNDS. Regenerate with
    python -c "from casadi_uav.cli_types import bounds_table_markdown as b; print(b())"."""
    from casadi_uav.cli_types import bounds_table_markdown

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    text = open(os.path.join(root, "README.md"), encoding="utf-8").read()
    assert bounds_table_markdown() in text


@pytest.mark.parametrize("policies", ["oracle,hedged:1000000000", "hedged:0", "nonsense"])
def test_a_bad_policy_of_a_flight_study_writes_nothing(policies, tmp_path, capsys,
                                                       monkeypatch):
    """benchmarks/hostile.py: ``fly-study --policies hedged:1000000000`` exited 2 but had
    made --out first; now the options are checked before the folder is made."""
    import casadi_uav.cli_flight as cli_flight

    flown = []
    monkeypatch.setattr(cli_flight, "fly_study", lambda *a, **k: flown.append(1))
    out = tmp_path / "F"
    code, _, err = run_cli(["fly-study", "--quick", "--policies", policies, "--out", str(out)],
                           capsys)
    assert code == EXIT_BAD_INPUT and "policy" in one_line(err), err
    assert flown == [] and not out.exists()


@pytest.mark.usefixtures("interactive_signals")
def test_a_signal_as_the_command_ends_is_ignored(monkeypatch, capsys):
    """benchmarks/hostile.py: SIGINT as ``sweep`` renamed its last file ended in exit 1 and
    an 18-line traceback (``casadi_uav.interrupts.Interrupted``), once in 39 trials: its
    handler ran between the return of ``cli.main`` and ``interrupts.ignore()``, outside any
    ``try``. Simulated here: the handler runs as ``ignore`` is entered."""
    from casadi_uav import cli, interrupts, launch

    real_ignore, calls = interrupts.ignore, []

    def ignore_after_a_signal():
        calls.append(1)
        if len(calls) == 1:
            raise interrupts.Interrupted(signal.SIGINT)
        real_ignore()

    monkeypatch.setattr(cli, "main", lambda argv: EXIT_OK)
    monkeypatch.setattr(interrupts, "ignore", ignore_after_a_signal)
    monkeypatch.setattr(interrupts, "install", lambda: None)
    try:
        status = launch.main([])
    except KeyboardInterrupt as exc:  # not raised on: pytest would stop
        pytest.fail(f"the signal escaped launch.main: {exc!r}")
    finally:
        for signum in interrupts.INTERRUPT_SIGNALS:
            signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT
                          else signal.SIG_DFL)
    assert status == EXIT_OK and capsys.readouterr().err == ""  # the command's, no line
