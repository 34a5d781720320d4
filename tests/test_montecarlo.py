"""Tests of the Monte-Carlo plan, runner, storage and executors, and of the duplex study.

The resume tests use the real solvers at N = 4 and count the solves of the second run: every
finished draw of every method (joint, joint-hd, a benchmark) and of every point of the
duplex study is reused, none is solved again.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from test_sweep import hand_solve

from casadi_uav import METHODS, Scenario
from casadi_uav.comparison import GAP_FLAG, compare_methods
from casadi_uav.draws import (
    DRAW_FORMAT,
    STUDY_FILE,
    DrawStore,
    StudyConfigError,
    decode_solution,
    draw_path,
)
from casadi_uav.duplex import (
    BASELINE,
    BETA_FREE,
    DEFAULT_DESIGNS,
    QUICK,
    DuplexStudy,
    duplex_study,
    pays_threshold,
)
from casadi_uav.executors import (
    ProcessExecutor,
    SchedulerUnreachable,
    SerialExecutor,
    WorkerError,
    open_executor,
)
from casadi_uav.io import read_json, write_json
from casadi_uav.montecarlo import StudyPlan, monte_carlo
from casadi_uav.records import DEFAULT_METHODS, solve_method
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC
from casadi_uav.sweep import FIG3_METHOD, FIG3_REFERENCE, SweepResult

#: Real solvers on N = 4 (a second each), the three kinds of decision: FD, HD (alpha), fixed q.
REAL = {"methods": ("joint", "joint-hd", "benchmark1"), "overrides": {"N": 4},
        "parallel": False, "progress": False}
SOLVES: list[tuple[int, str]] = []


def counting_solve(scenario, method, warm_start=None, options=None):
    """solve_method, counted (serial runs only: the list lives in this process)."""
    SOLVES.append((scenario.extras["seed"], method))
    return solve_method(scenario, method, warm_start=warm_start, options=options)


class CountingExecutor(SerialExecutor):
    """Runs in this process and counts the tasks (draws) it runs."""

    def __init__(self) -> None:
        self.tasks = 0

    def run(self, fn, tasks, on_result):
        self.tasks += len(tasks)
        super().run(fn, tasks, on_result)


def energies(result) -> dict:
    return {d["seed"]: {m: r["energy"] for m, r in d["records"].items()} for d in result.draws}


# --------------------------------------------------------------------------- resume
def test_a_second_run_reuses_every_draw_of_every_method(tmp_path):
    SOLVES.clear()
    out = tmp_path / "mc"
    first = monte_carlo([0, 1], out, solve_fn=counting_solve, **REAL)
    assert len(SOLVES) == 6 and first.computed == [0, 1]
    SOLVES.clear()
    second = monte_carlo([0, 1], out, solve_fn=counting_solve, **REAL)
    assert SOLVES == []  # nothing solved again: joint, joint-hd and benchmark1 reused
    assert second.reused == [0, 1] and second.computed == []
    assert energies(second) == energies(first)
    # the methods in another order are the same study: reused as well
    again = monte_carlo([0, 1], out, solve_fn=counting_solve,
                        **{**REAL, "methods": REAL["methods"][::-1]})
    assert SOLVES == [] and again.reused == [0, 1]
    assert [r["method"] for r in again.summary] == list(REAL["methods"][::-1])


def test_stored_solutions_round_trip_every_decision_field(tmp_path):
    out = tmp_path / "mc"
    monte_carlo([2], out, **REAL)
    stored = read_json(draw_path(out, 2))
    assert stored["config"]["format"] == DRAW_FORMAT
    scenario = Scenario.generate(2, N=4)
    for method in REAL["methods"]:
        direct = solve_method(scenario, method)
        back = decode_solution(stored["records"][method]["solution"], scenario)
        for name in ("q", "P", "X"):
            np.testing.assert_array_equal(getattr(back, name), getattr(direct, name))
        assert back.status == direct.status and back.energy == direct.energy
        if method == "joint-hd":
            np.testing.assert_array_equal(back.alpha, direct.alpha)  # HD draws reusable
        else:
            assert back.alpha is None


@pytest.mark.slow
def test_a_pool_run_is_reused_by_a_serial_run(tmp_path):
    out = tmp_path / "mc"
    pooled = monte_carlo([3, 4, 5], out, **{**REAL, "parallel": True}, workers=2)
    assert pooled.computed == [3, 4, 5]
    assert all(d["worker_pid"] != os.getpid() for d in pooled.draws)
    SOLVES.clear()
    serial = monte_carlo([3, 4, 5], out, solve_fn=counting_solve, **REAL)
    assert SOLVES == [] and serial.reused == [3, 4, 5]
    assert energies(serial) == energies(pooled)


@pytest.mark.slow
def test_the_duplex_study_reuses_every_point_and_draws_its_example_from_them(tmp_path):
    quick = {"betas": (1e-5, 1e-1), "kappas": QUICK["kappas"], "overrides": QUICK["overrides"],
             "harvesters": ("linear", "logistic"), "progress": False}
    runner = CountingExecutor()
    first = duplex_study(QUICK["seeds"], tmp_path, executor=runner, **quick)
    # per harvester: joint at 2 betas and joint-hd once (beta-free), 2 seeds each
    assert runner.tasks == 2 * 3 * len(QUICK["seeds"])
    runner = CountingExecutor()
    second = duplex_study(QUICK["seeds"], tmp_path, executor=runner, **quick)
    assert runner.tasks == 0  # every point of every design read back, HD included
    assert second.to_dict() == first.to_dict()
    example = second.example
    assert (example["harvester"], example["kappa"], example["beta"]) == ("linear", 0.005, 1e-5)
    full, half = example["solutions"]["joint"], example["solutions"]["joint-hd"]
    row = next(r for r in second.rows if r["harvester"] == "linear" and r["beta"] == 1e-5
               and r["seed"] == example["seed"])
    assert full.energy == row["energy_joint"] and half.energy == row["energy_joint-hd"]
    assert half.alpha is not None and full.alpha is None
    loaded = DuplexStudy.load(tmp_path / "duplex.json")  # the solutions of any point
    stored = loaded.solutions_at(1, "logistic", 0.005, 1e-1)
    row = next(r for r in second.rows if r["harvester"] == "logistic" and r["beta"] == 1e-1
               and r["seed"] == 1)
    for design, sol in stored.items():
        assert sol.method == design and sol.scenario.harvester.model == "logistic"
        if sol.feasible:
            assert sol.energy == row[f"energy_{design}"]
    with pytest.raises(ValueError, match="not a draw of this study"):
        loaded.solutions_at(1, "logistic", 0.005, 0.01)
    summary = {(r["harvester"], r["beta"]): r for r in second.summary}
    assert summary[("linear", 1e-5)]["design"] == "joint"
    assert summary[("linear", 1e-5)]["baseline"] == "joint-hd"


#: The hybrid may end above min(joint, joint-hd) by at most IPOPT's tolerance (issue 18: 1e-6).
HYBRID_REL_TOL = 1e-6


@pytest.mark.slow
def test_the_hybrid_starts_from_the_stored_designs_and_never_ends_above_them(tmp_path):
    """joint-hybrid is solved from the stored joint and joint-hd results of the same draw (its
    info records their energies, equal to the stored ones) and is at most 1e-6 above the
    better of them on every draw that one of them serves."""
    quick = {"betas": (1e-5, 1e-1), "kappas": QUICK["kappas"], "overrides": QUICK["overrides"],
             "harvesters": ("linear", "logistic"), "progress": False}
    designs = ("joint", "joint-hd", "joint-hybrid")
    study = duplex_study(QUICK["seeds"], tmp_path, designs=designs, parallel=False, **quick)
    checked = 0
    for row in study.rows:
        energies = [row[f"energy_{d}"] for d in ("joint", "joint-hd")]
        served = [e for e in energies if math.isfinite(e)]
        if served:
            assert row["energy_joint-hybrid"] <= min(served) * (1 + HYBRID_REL_TOL)
            checked += 1
        stored = study.solutions_at(row["seed"], row["harvester"], row["kappa"], row["beta"])
        hybrid = stored["joint-hybrid"]
        for d in ("joint", "joint-hd"):
            assert hybrid.info["designs"][d]["energy"] == stored[d].energy
    assert checked == len(study.rows) > 0


def test_an_earlier_draw_format_is_solved_again_and_an_unknown_one_refused(tmp_path):
    out = tmp_path / "mc"
    monte_carlo([3], out, solve_fn=hand_solve, **{**REAL, "methods": ("benchmark1",)})
    for name in (STUDY_FILE, os.path.basename(draw_path(out, 3))):
        obj = read_json(out / name)
        config = obj.get("config", obj)
        config["format"] = 3  # as written by the previous version
        write_json(out / name, obj)
    again = monte_carlo([3], out, solve_fn=hand_solve, **{**REAL, "methods": ("benchmark1",)})
    assert again.computed == [3] and read_json(out / STUDY_FILE)["format"] == DRAW_FORMAT
    old = tmp_path / "old"
    old.mkdir()
    write_json(old / STUDY_FILE, {"format": 2, "overrides": {"N": 4}, "methods": ["joint"],
                                  "options": {}})
    before = (old / STUDY_FILE).read_bytes()
    with pytest.raises(StudyConfigError, match="draw format 2"):
        monte_carlo([3], old, solve_fn=hand_solve, **{**REAL, "methods": ("benchmark1",)})
    assert os.listdir(old) == [STUDY_FILE] and (old / STUDY_FILE).read_bytes() == before


def test_a_finished_draw_supersedes_the_failed_one(tmp_path):
    out = tmp_path / "mc"

    def flaky(scenario, method, warm_start=None, options=None):
        raise RuntimeError("transient crash")

    monte_carlo([3], out, solve_fn=flaky, **{**REAL, "methods": ("benchmark1",)})
    failed = out / "draw_000003.failed.json"
    assert failed.is_file() and not os.path.exists(draw_path(out, 3))
    monte_carlo([3], out, solve_fn=hand_solve, **{**REAL, "methods": ("benchmark1",)})
    assert os.path.exists(draw_path(out, 3)) and not failed.exists()


# --------------------------------------------------------------------------- the plan
def test_a_bad_plan_is_refused_before_anything_is_solved(tmp_path):
    SOLVES.clear()
    bad = [({"methods": ("joint", "joint")}, "more than once"),
           ({"methods": ("sca-paper",), "overrides": {"N": 4, "harvester": BOSHKOVSKA_LOGISTIC}},
            "sca-paper needs a harvester model"),
           ({"methods": ("nope",)}, "unknown method 'nope'"),
           ({"methods": ()}, "at least one")]
    for change, needle in bad:
        with pytest.raises(ValueError, match=needle):
            monte_carlo([1, 2], tmp_path / "mc", solve_fn=counting_solve, **{**REAL, **change})
    with pytest.raises(ValueError, match="distinct"):
        StudyPlan.create([1, 1], ("joint",))
    assert SOLVES == [] and not (tmp_path / "mc").exists()


def test_the_duplex_study_refuses_bad_input_before_solving(tmp_path):
    runner = CountingExecutor()
    for kwargs, needle in (({"designs": ("joint",)}, "at least two"),
                           ({"designs": ("joint", "joint")}, "more than once"),
                           ({"designs": ("joint", "joint-hd", "sca-paper")}, "sca-paper"),
                           ({"betas": (1e-3, 1e-3)}, "betas repeat"),
                           ({"harvesters": ("linear", "linear")}, "harvesters"),
                           ({"overrides": {"beta": 0.1}}, "axes")):
        with pytest.raises(ValueError, match=needle):
            duplex_study([0], tmp_path, executor=runner, progress=False, **kwargs)
    assert runner.tasks == 0 and os.listdir(tmp_path) == []


def test_pays_threshold_interpolates_log_linearly_and_linearly_from_zero():
    out = pays_threshold([1e-4, 1e-2], [0.5, 1.5])  # crosses at the middle in log10
    assert out["beta_cross"] == pytest.approx(1e-3, rel=1e-12)
    assert out["beta_pays"] == 1e-4 and not out["pays_everywhere"]
    out = pays_threshold([0.0, 1e-2], [0.5, 1.5])
    assert out["beta_cross"] == pytest.approx(5e-3, rel=1e-12)
    assert pays_threshold([0.0, 1.0], [0.9, 0.8])["pays_everywhere"]


# --------------------------------------------------------------------------- executors
def _square(x):
    return x * x


def _raise(x):
    raise ValueError(f"bad task {x}")


def _die(x):
    os._exit(3)


def _pid(x):
    return os.getpid()


@pytest.mark.slow
def test_process_executor_keeps_its_workers_between_runs_and_stops_them():
    with ProcessExecutor(2) as pool:
        got = []
        pool.run(_square, [1, 2, 3, 4], got.append)
        assert sorted(got) == [1, 4, 9, 16]
        pids = set()
        pool.run(_pid, list(range(6)), pids.add)
        assert pids == set(pool.pids) and len(pids) == 2 and os.getpid() not in pids
        processes = [w.process for w in pool._workers]
    assert all(not p.is_alive() for p in processes)


@pytest.mark.slow
def test_process_executor_reports_a_task_that_raises_or_a_worker_that_dies():
    with ProcessExecutor(2) as pool, pytest.raises(WorkerError, match="bad task"):
        pool.run(_raise, [1, 2], lambda r: None)
    with ProcessExecutor(2) as pool, pytest.raises(WorkerError, match="died"):
        pool.run(_die, [1, 2], lambda r: None)


def test_open_executor_and_an_unreachable_scheduler():
    assert isinstance(open_executor(parallel=False), SerialExecutor)
    assert isinstance(open_executor(workers=1), SerialExecutor)
    assert isinstance(open_executor(workers=2), ProcessExecutor)
    pytest.importorskip("distributed")
    for address in ("tcp://127.0.0.1:1", "inproc://"):
        with pytest.raises(SchedulerUnreachable):
            open_executor(scheduler=address)


# --------------------------------------------------------------------------- storage
def test_a_folder_written_before_an_option_was_added_still_resumes(tmp_path):
    """A stored configuration without a field added since (its default keeps the old
    behaviour) is the same study; a stored value other than the default is not."""
    plan = StudyPlan.create([1], ("joint",), {"N": 4})
    monte_carlo([1], tmp_path, methods=["joint"], overrides={"N": 4}, parallel=False,
                progress=False)
    for path in (tmp_path / STUDY_FILE, draw_path(tmp_path, 1)):
        obj = read_json(path)
        config = obj.get("config", obj)
        del config["options"]["joint"]["reseed"]  # as written before JointOptions.reseed
        with open(path, "w") as f:
            json.dump(obj, f)
    again = monte_carlo([1], tmp_path, methods=["joint"], overrides={"N": 4}, parallel=False,
                        progress=False)
    assert again.reused == [1] and again.computed == []  # the draw is reused, not solved
    stored = read_json(tmp_path / STUDY_FILE)
    stored["options"]["joint"]["reseed"] = True
    (tmp_path / STUDY_FILE).write_text(json.dumps(stored))
    with pytest.raises(StudyConfigError, match=r"options\.joint\.reseed: True -> None"):
        DrawStore(tmp_path, plan.config).open()
    stored["options"]["joint"]["no_such_option"] = 1
    (tmp_path / STUDY_FILE).write_text(json.dumps(stored))
    with pytest.raises(StudyConfigError, match="no_such_option"):
        DrawStore(tmp_path, plan.config).open()


def test_draw_store_refuses_another_configuration_and_keeps_the_folder(tmp_path):
    plan = StudyPlan.create([1], ("benchmark1",), {"N": 4})
    store = DrawStore(tmp_path, plan.config)
    store.open()
    before = (tmp_path / STUDY_FILE).read_bytes()
    other = StudyPlan.create([1], ("benchmark1",), {"N": 5})
    with pytest.raises(StudyConfigError, match=r"scenario\.N: 4 -> 5"):
        DrawStore(tmp_path, other.config).open()
    assert (tmp_path / STUDY_FILE).read_bytes() == before
    reordered = StudyPlan.create([1], ("benchmark2", "benchmark1"), {"N": 4})
    assert reordered.config["methods"] == ["benchmark1", "benchmark2"]


# --------------------------------------------------------------------------- comparison
def test_compare_methods_ranks_and_keeps_a_crash_as_a_result():
    sc = Scenario.generate(3, N=4)

    def solve(scenario, method, warm_start=None, options=None):
        if method == "benchmark2":
            raise RuntimeError("boom")
        return hand_solve(scenario, method)

    cmp = compare_methods(sc, ("joint", "benchmark1", "benchmark2"), solve_fn=solve)
    assert set(cmp.solutions) == {"joint", "benchmark1"} and "benchmark2" in cmp.errors
    feasible = {r["method"]: r["energy"] for r in cmp.rows if r["feasible"]}
    assert cmp.best == min(feasible, key=feasible.get)
    for row in cmp.rows:
        if not row["feasible"]:
            assert row["gap_to_best"] is None and not row["gap_flag"]
            continue
        expected = (row["energy"] - feasible[cmp.best]) / feasible[cmp.best]
        assert row["gap_to_best"] == pytest.approx(expected, rel=1e-12)
        assert row["gap_flag"] == (expected > GAP_FLAG)
    assert not cmp.ok and "benchmark2 raised RuntimeError: boom" in cmp.failures
    logistic = Scenario.generate(3, N=4, harvester=BOSHKOVSKA_LOGISTIC)
    with pytest.raises(ValueError, match="sca-paper"):
        compare_methods(logistic, ("joint", "sca-paper"), solve_fn=solve)


# --------------------------------------------------------------------------- sweep files
@pytest.mark.parametrize("change, needle", [
    ({"t_move": "abc"}, "rows[0].t_move"),
    ({"t_move": -1.0}, "rows[0].t_move"),
    ({"energy": -5.0}, "rows[0].energy"),
    ({"energy": math.inf}, "rows[0].energy"),
    ({"method": "/../../x"}, "rows[0].method"),
    ({"feasible": "yes"}, "rows[0].feasible"),
    ({"status": "great"}, "rows[0].status"),
])
def test_a_sweep_file_is_validated_like_input(change, needle, tmp_path):
    row = {"method": "joint", "t_move": 1.0, "status": "success", "feasible": True,
           "energy": 2.0, "propulsion_energy": 0.5, "wpt_energy": 1.5}
    assert SweepResult.from_dict({"rows": [row]}).rows[0]["t_move"] == 1.0
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps({"rows": [{**row, **change}]}))
    with pytest.raises(ValueError) as info:
        SweepResult.load(path)
    assert needle in str(info.value)


def test_the_studies_name_methods_of_the_registry_only():
    named = {*DEFAULT_METHODS, FIG3_METHOD, FIG3_REFERENCE, *DEFAULT_DESIGNS, BASELINE,
             *BETA_FREE}
    assert named <= set(METHODS)
    assert BASELINE in DEFAULT_DESIGNS and set(BETA_FREE) <= set(DEFAULT_DESIGNS)
