"""Tests of casadi_uav.solution: the evaluator's verdict, statuses, JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from casadi_uav import Solution, evaluate
from casadi_uav.io import ScenarioFileError
from casadi_uav.solution import FEASIBILITY_TOL, STATUSES, verdict

#: Relative tolerance between the Solution's energy and a direct evaluate() call (same code).
REL_TOL_ENERGY = 1e-15
#: Round-off allowed on a planted violation, W.
ABS_TOL_VIOLATION = 1e-12


@pytest.fixture
def feasible_solution(paper_scenario, paper_feasible_point):
    q, P, X = paper_feasible_point
    return Solution(paper_scenario, "hand", q, P, X, status="success", solver_status="manual",
                    iterations=3, build_time=0.25, solve_time=1.5,
                    info={"history": [1.0, 0.5], "start": "hand", "nested": {"k": [1, 2]}})


def test_solution_report_is_the_evaluator(feasible_solution, paper_scenario,
                                          paper_feasible_point):
    report = evaluate(paper_scenario, *paper_feasible_point)
    assert feasible_solution.energy == pytest.approx(report.energy, rel=REL_TOL_ENERGY)
    assert feasible_solution.max_violation == 0.0
    assert feasible_solution.feasible and feasible_solution.ok
    assert feasible_solution.status == "success"
    assert "hand" in feasible_solution.summary() and "success" in feasible_solution.summary()


def test_infeasible_point_claimed_success_is_downgraded(paper_scenario, paper_feasible_point):
    """A solver claiming success on a point the evaluator rejects gets status 'failed'."""
    q, P, X = paper_feasible_point
    P[2, 0] = -1e-3  # violation 1e-3 W > FEASIBILITY_TOL
    for claimed in ("success", "feasible"):
        sol = Solution(paper_scenario, "bad", q, P, X, status=claimed)
        assert sol.status == "failed"
        assert not sol.ok and not sol.feasible
        assert sol.max_violation == pytest.approx(1e-3, abs=ABS_TOL_VIOLATION)


def test_violation_below_tolerance_stays_feasible(paper_scenario, paper_feasible_point):
    q, P, X = paper_feasible_point
    P[2, 0] = -0.5 * FEASIBILITY_TOL
    assert Solution(paper_scenario, "tiny", q, P, X, status="success").status == "success"
    P[2, 0] = -2.0 * FEASIBILITY_TOL
    assert Solution(paper_scenario, "tiny", q, P, X, status="success").status == "failed"


def test_infeasible_status_is_kept(paper_scenario, paper_feasible_point):
    sol = Solution(paper_scenario, "x", *paper_feasible_point, status="infeasible",
                   info={"diagnosis": "test"})
    assert sol.status == "infeasible" and not sol.ok


def test_unknown_status_raises(paper_scenario, paper_feasible_point):
    with pytest.raises(ValueError, match="status"):
        Solution(paper_scenario, "x", *paper_feasible_point, status="optimal")


def test_verdict(paper_scenario, paper_feasible_point):
    good = evaluate(paper_scenario, *paper_feasible_point)
    q, P, X = paper_feasible_point
    P[0, 0] = -1.0
    bad = evaluate(paper_scenario, q, P, X)
    assert verdict(True, good) == "success"
    assert verdict(False, good) == "feasible"
    assert verdict(True, bad) == verdict(False, bad) == "failed"
    assert set(STATUSES) == {"success", "feasible", "infeasible", "failed"}


def test_solution_json_round_trip_is_exact(feasible_solution, tmp_path):
    path = tmp_path / "sol.json"
    feasible_solution.save(path)
    loaded = Solution.load(path)
    assert loaded.scenario.equals(feasible_solution.scenario)
    for name in ("q", "P", "X"):
        assert getattr(loaded, name).tobytes() == getattr(feasible_solution, name).tobytes()
    for name in ("method", "status", "solver_status", "iterations", "build_time", "solve_time",
                 "info", "tol"):
        assert getattr(loaded, name) == getattr(feasible_solution, name)
    assert loaded.energy == feasible_solution.energy
    assert loaded.report.violations == feasible_solution.report.violations
    obj = json.loads(path.read_text())
    assert obj["feasible"] is True and obj["energy"] == feasible_solution.energy
    assert obj["bits"] == feasible_solution.report.bits.tolist()


def test_solution_load_errors(feasible_solution, tmp_path):
    path = tmp_path / "sol.json"
    feasible_solution.save(path)
    obj = json.loads(path.read_text())
    del obj["X"]
    path.write_text(json.dumps(obj))
    with pytest.raises(ScenarioFileError, match="missing field 'X'"):
        Solution.load(path)
    path.write_text("{")
    with pytest.raises(ScenarioFileError, match="malformed JSON"):
        Solution.load(path)
    feasible_solution.save(path)
    obj = json.loads(path.read_text())
    obj["scenario"]["T"] = "sixty"
    path.write_text(json.dumps(obj))
    with pytest.raises(ScenarioFileError, match="'T'"):
        Solution.load(path)


def test_solution_with_numpy_and_nan_info_saves(feasible_solution, tmp_path):
    """info may hold NumPy arrays/scalars, including NaN (written as null)."""
    feasible_solution.info = {"history": np.array([1.0, np.nan]), "gap": np.float64("nan")}
    path = tmp_path / "nan.json"
    feasible_solution.save(path)
    assert Solution.load(path).info == {"history": [1.0, None], "gap": None}


def test_failed_run_never_replaces_an_existing_result(feasible_solution, tmp_path):
    """Issue 7: an existing result is not silently replaced by a failed run."""
    path = tmp_path / "result.json"
    assert feasible_solution.save(path) == str(path)
    original = path.read_text()
    failed = Solution(scenario=feasible_solution.scenario, method="joint",
                      q=feasible_solution.q, P=feasible_solution.P * 0 + 1.0,
                      X=feasible_solution.X, status="failed", solver_status="Maximum_Iterations")
    written = failed.save(path)
    assert written == str(tmp_path / "result.failed.json")
    assert path.read_text() == original
    assert json.loads((tmp_path / "result.failed.json").read_text())["status"] == "failed"
    # explicit replacement is possible, and a successful run replaces as usual
    assert failed.save(path, replace_with_failure=True) == str(path)
    assert json.loads(path.read_text())["status"] == "failed"
    assert feasible_solution.save(path) == str(path)
    assert json.loads(path.read_text())["status"] == feasible_solution.status
