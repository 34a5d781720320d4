"""Tests of casadi_uav.solution: the one status path (verdict), immutability, JSON round trip."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from casadi_uav import Solution, evaluate, load_solution, save_solution
from casadi_uav.io import ScenarioFileError
from casadi_uav.solution import FEASIBILITY_TOL, STATUSES, verdict

#: Relative tolerance between the Solution's energy and a direct evaluate() call (same code).
REL_TOL_ENERGY = 1e-15
#: Round-off allowed on a planted violation, W.
ABS_TOL_VIOLATION = 1e-12


@pytest.fixture
def feasible_solution(paper_scenario, paper_feasible_point):
    q, P, X = paper_feasible_point
    return Solution(paper_scenario, "hand", q, P, X, converged=True, solver_status="manual",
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


def test_converged_solver_on_an_infeasible_point_is_failed(paper_scenario, paper_feasible_point):
    """A solver claiming convergence on a point the evaluator rejects gets status 'failed'."""
    q, P, X = paper_feasible_point
    P[2, 0] = -1e-3  # violation 1e-3 W > FEASIBILITY_TOL
    for converged in (True, False):
        sol = Solution(paper_scenario, "bad", q, P, X, converged=converged)
        assert sol.status == "failed"
        assert not sol.ok and not sol.feasible
        assert sol.max_violation == pytest.approx(1e-3, abs=ABS_TOL_VIOLATION)
        # not feasible: the certified part of the diagnosis is attached (nothing proved here)
        assert sol.info["infeasibility_certified"] is False
        assert sol.info["diagnosis"]["certified"] is False


def test_violation_below_tolerance_stays_feasible(paper_scenario, paper_feasible_point):
    q, P, X = paper_feasible_point
    P[2, 0] = -0.5 * FEASIBILITY_TOL
    assert Solution(paper_scenario, "tiny", q, P, X, converged=True).status == "success"
    assert Solution(paper_scenario, "tiny", q, P, X).status == "feasible"
    P[2, 0] = -2.0 * FEASIBILITY_TOL
    assert Solution(paper_scenario, "tiny", q, P, X, converged=True).status == "failed"


def test_infeasible_only_when_certified(paper_scenario, paper_feasible_point):
    """'infeasible' is the verdict exactly when the certified bounds prove it."""
    q, P, X = paper_feasible_point
    impossible = paper_scenario.replace(R=np.full(paper_scenario.K, 1e6))
    sol = Solution(impossible, "x", q, P, X, converged=True)
    assert sol.status == "infeasible" and not sol.ok
    assert sol.info["infeasibility_certified"] is True
    assert "Infeasible (certified)" in sol.info["diagnosis"]["message"]


def test_status_and_report_are_derived_and_solution_is_frozen(feasible_solution):
    with pytest.raises(TypeError):
        Solution(feasible_solution.scenario, "x", feasible_solution.q, feasible_solution.P,
                 feasible_solution.X, status="success")
    with pytest.raises(dataclasses.FrozenInstanceError):
        feasible_solution.status = "failed"
    with pytest.raises(ValueError):
        feasible_solution.q[0, 0] = 5.0  # read-only arrays
    with pytest.raises(ValueError, match="derived"):
        feasible_solution.replace(status="failed")


def test_replace_returns_a_new_judged_solution(feasible_solution):
    more = feasible_solution.replace(iterations=10, info={"note": 1})
    assert more is not feasible_solution and more.iterations == 10 and more.info == {"note": 1}
    assert feasible_solution.iterations == 3 and "note" not in feasible_solution.info
    assert more.report is feasible_solution.report  # bookkeeping only: no re-evaluation
    assert feasible_solution.replace(converged=False).status == "feasible"
    moved = feasible_solution.replace(P=feasible_solution.P * 0 - 1.0)
    assert moved.status == "failed" and moved.report is not feasible_solution.report


def test_verdict(paper_scenario, paper_feasible_point):
    good = evaluate(paper_scenario, *paper_feasible_point)
    q, P, X = paper_feasible_point
    P[0, 0] = -1.0
    bad = evaluate(paper_scenario, q, P, X)
    assert verdict(True, good, False) == "success"
    assert verdict(False, good, False) == "feasible"
    assert verdict(True, bad, False) == verdict(False, bad, False) == "failed"
    assert verdict(True, bad, True) == verdict(False, bad, True) == "infeasible"
    assert set(STATUSES) == {"success", "feasible", "infeasible", "failed"}


def test_solution_json_round_trip_is_exact(feasible_solution, tmp_path):
    path = tmp_path / "sol.json"
    save_solution(feasible_solution, path)
    loaded = load_solution(path)
    assert loaded.scenario.equals(feasible_solution.scenario)
    for name in ("q", "P", "X"):
        assert getattr(loaded, name).tobytes() == getattr(feasible_solution, name).tobytes()
    for name in ("method", "status", "converged", "solver_status", "iterations", "build_time",
                 "solve_time", "info", "tol"):
        assert getattr(loaded, name) == getattr(feasible_solution, name)
    assert loaded.energy == feasible_solution.energy
    assert loaded.report.violations == feasible_solution.report.violations
    obj = json.loads(path.read_text())
    assert obj["feasible"] is True and obj["energy"] == feasible_solution.energy
    assert obj["bits"] == feasible_solution.report.bits.tolist()


def test_files_of_the_previous_version_still_load(feasible_solution, tmp_path):
    """A solution file without "converged" (written before the status path) loads; its
    stored status "success" counts as convergence, anything else does not."""
    path = tmp_path / "old.json"
    save_solution(feasible_solution, path)
    obj = json.loads(path.read_text())
    del obj["converged"]
    for stored, expected in (("success", "success"), ("feasible", "feasible"),
                             ("failed", "feasible")):
        obj["status"] = stored
        path.write_text(json.dumps(obj))
        assert load_solution(path).status == expected


def test_solution_load_errors(feasible_solution, tmp_path):
    path = tmp_path / "sol.json"
    save_solution(feasible_solution, path)
    obj = json.loads(path.read_text())
    del obj["X"]
    path.write_text(json.dumps(obj))
    with pytest.raises(ScenarioFileError, match="missing field 'X'"):
        load_solution(path)
    path.write_text("{")
    with pytest.raises(ScenarioFileError, match="malformed JSON"):
        load_solution(path)
    save_solution(feasible_solution, path)
    obj = json.loads(path.read_text())
    obj["scenario"]["T"] = "sixty"
    path.write_text(json.dumps(obj))
    with pytest.raises(ScenarioFileError, match="'T'"):
        load_solution(path)


def test_solution_with_numpy_and_nan_info_saves(feasible_solution, tmp_path):
    """info may hold NumPy arrays/scalars, including NaN (written as null)."""
    sol = feasible_solution.replace(info={"history": np.array([1.0, np.nan]),
                                          "gap": np.float64("nan")})
    path = tmp_path / "nan.json"
    save_solution(sol, path)
    assert load_solution(path).info == {"history": [1.0, None], "gap": None}


def test_failed_run_never_replaces_an_existing_result(feasible_solution, tmp_path):
    """An existing result is not silently replaced by a failed run."""
    path = tmp_path / "result.json"
    assert save_solution(feasible_solution, path) == str(path)
    original = path.read_text()
    failed = Solution(scenario=feasible_solution.scenario, method="joint",
                      q=feasible_solution.q, P=feasible_solution.P * 0 - 1.0,
                      X=feasible_solution.X, solver_status="Maximum_Iterations")
    assert failed.status == "failed"
    written = save_solution(failed, path)
    assert written == str(tmp_path / "result.failed.json")
    assert path.read_text() == original
    assert json.loads((tmp_path / "result.failed.json").read_text())["status"] == "failed"
    # explicit replacement is possible, and a successful run replaces as usual
    assert save_solution(failed, path, replace_with_failure=True) == str(path)
    assert json.loads(path.read_text())["status"] == "failed"
    assert save_solution(feasible_solution, path) == str(path)
    assert json.loads(path.read_text())["status"] == feasible_solution.status


def test_a_stored_tolerance_is_not_trusted(feasible_solution, tmp_path):
    """A solution file claiming a huge "tol" is judged at the package's own tolerance."""
    slow = feasible_solution.scenario.replace(v_max=0.5)  # the hand point flies too fast
    path = tmp_path / "tol.json"
    save_solution(feasible_solution, path)
    obj = json.loads(path.read_text())
    obj["tol"] = 1e9
    obj["scenario"]["v_max"] = slow.v_max
    path.write_text(json.dumps(obj))
    loaded = load_solution(path)
    assert loaded.tol == FEASIBILITY_TOL
    assert loaded.report.violations["speed"] > FEASIBILITY_TOL
    assert loaded.status == "failed"
