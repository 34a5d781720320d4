"""The method registry and its contract, checked for every method on every catalogue problem.

Contract (a new method of ``casadi_uav.METHODS`` gets it for free): on every problem of
``tests/problems.py`` the method returns a :class:`casadi_uav.Solution` of its own name and
never raises -- except a clear ``ValueError`` naming the harvester when the method declares it
does not support the scenario's harvester, or naming the durations when it needs free ones
(``benchmark-fhc``; the catalogue's durations are fixed). The result is either verified
feasible by an independent evaluation, or an honest failure (``failed``/``infeasible``, never
``success`` with a violation); a certified-infeasible problem is ``infeasible``; a recorded
optimum is reproduced to ``known_tolerance(method)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from problems import catalogue, known_tolerance

from casadi_uav import METHODS, JointOptions, ScaOptions, Solution, evaluate
from casadi_uav.bounds import certified_infeasible
from casadi_uav.methods import get_method
from casadi_uav.model import FEASIBILITY_TOL

PROBLEMS = {p.name: p for p in catalogue()}


@pytest.mark.slow
@pytest.mark.parametrize("problem_name", list(PROBLEMS))
@pytest.mark.parametrize("method_name", list(METHODS))
def test_method_contract(method_name, problem_name):
    method, problem = METHODS[method_name], PROBLEMS[problem_name]
    scenario = problem.scenario
    if not method.takes(scenario):  # a model without a capability the method needs
        with pytest.raises(ValueError, match=f"{scenario.harvester.model}|durations"):
            method.run(scenario)
        return
    sol = method.run(scenario)
    assert isinstance(sol, Solution) and sol.method == method_name
    again = evaluate(scenario, sol.q, sol.P, sol.X, sol.alpha,  # independent re-evaluation
                     sol.fractions)
    assert again.max_violation == sol.max_violation and again.energy == sol.energy
    if sol.status in ("success", "feasible"):
        assert again.feasible(FEASIBILITY_TOL)
    else:
        assert not again.feasible(FEASIBILITY_TOL)
        assert "diagnosis" in sol.info
    if problem.feasible is False:
        assert certified_infeasible(scenario)
        assert sol.status == "infeasible"
    if problem.feasible is True and not method_name.startswith("sca"):
        assert sol.status == "success", sol.solver_status
    if method_name in problem.energies:
        assert sol.energy == pytest.approx(problem.energies[method_name],
                                           rel=known_tolerance(method_name))


def test_known_points_are_feasible():
    """The hand-made points of the catalogue pass the evaluator (no solver involved)."""
    for p in PROBLEMS.values():
        if p.point is not None:
            assert evaluate(p.scenario, *p.point).feasible()


def test_registry_entries_are_complete():
    for name, m in METHODS.items():
        assert m.name == name and m.label and m.short_label and m.color and m.marker
        assert m.options_type in (JointOptions, ScaOptions)
        assert isinstance(m.options(), m.options_type)
        if m.solve_fixed is not None:  # capability "fixed trajectory"
            sc = PROBLEMS["small-feasible"].scenario
            q = np.column_stack([np.linspace(-0.5, 0.5, sc.N), np.zeros(sc.N)])
            sol = m.solve_fixed(sc, q, m.options())
            np.testing.assert_array_equal(sol.q, q)
            assert sol.ok
    assert len({m.color for m in METHODS.values()}) == len(METHODS)
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        get_method("nope")


def test_options_are_validated_and_named():
    joint = METHODS["joint"]
    assert joint.options({"starts": 3}).starts == 3
    assert joint.options(starts=2, seed=5) == JointOptions(starts=2, seed=5)
    with pytest.raises(ValueError, match="max_outer"):
        joint.options({"max_outer": 3})  # an SCA option, not the joint NLP's
    with pytest.raises(ValueError, match="starts"):
        JointOptions(starts=0)
    with pytest.raises(ValueError, match="multi-start"):
        METHODS["benchmark1"].options(starts=2)
    with pytest.raises(ValueError, match="tol"):
        ScaOptions(tol=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        JointOptions().starts = 4
    assert ScaOptions.from_dict(ScaOptions(max_outer=3).to_dict()) == ScaOptions(max_outer=3)


def test_warm_start_capability(paper_scenario):
    """Methods with the warm-start capability use a previous result; the others ignore it."""
    joint = METHODS["joint"]
    cold = joint.run(paper_scenario)
    warm = joint.run(paper_scenario.replace(t_move=1.1), warm_start=cold)
    assert warm.info["warm_started"] and warm.ok
    bench = METHODS["benchmark2"].run(paper_scenario, warm_start=cold)
    assert not bench.info["warm_started"]
