"""Timings of the paper's SCA (Algorithm 1, cvxpy + Clarabel) against the joint NLP.

The ratio "SCA to convergence / joint NLP end-to-end" on the same scenario is computed by
``make_performance_doc.py`` from the two benchmarks below, measured in the same run.
"""

from __future__ import annotations

from casadi_uav import Scenario
from casadi_uav.joint import get_solver, solve_joint
from casadi_uav.sca import solve_sca


def test_sca_paper_size(benchmark):
    """SCA (variant "paper") run to convergence on the paper scenario, seed 0."""
    scenario = Scenario.generate(0)
    sol = benchmark.pedantic(lambda: solve_sca(scenario, variant="paper"), rounds=1,
                             iterations=1)
    benchmark.extra_info.update(K=4, M=4, N=8, kind="sca", energy=sol.energy,
                                status=sol.status, iterations=sol.iterations,
                                outer=sol.info.get("outer_iterations"))


def test_joint_end_to_end_paper_size(benchmark):
    """Joint NLP end to end on the same scenario (solver already built for the shape)."""
    scenario = Scenario.generate(0)
    get_solver(4, 4, 8)
    get_solver(4, 4, 8, True)
    sol = benchmark.pedantic(lambda: solve_joint(scenario), rounds=5, iterations=1)
    benchmark.extra_info.update(K=4, M=4, N=8, kind="joint_e2e", energy=sol.energy,
                                status=sol.status, iterations=sol.iterations)
