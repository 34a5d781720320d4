"""Timings of the paper's SCA (Algorithm 1, cvxpy + Clarabel) against the joint NLP.

The ratio "SCA to convergence / joint NLP end-to-end" on the same scenario (per seed) is
computed by ``make_performance_doc.py`` from the two benchmarks below, measured in the same
run.
"""

from __future__ import annotations

import pytest
from conftest import SCA_SEEDS

from casadi_uav import Scenario
from casadi_uav.joint import get_solver, solve_joint
from casadi_uav.joint.key import NlpKey
from casadi_uav.sca import solve_sca


@pytest.mark.parametrize("seed", SCA_SEEDS)
def test_sca_paper_size(benchmark, seed):
    """SCA (variant "paper") run to convergence on the paper scenario."""
    scenario = Scenario.generate(seed)
    sol = benchmark.pedantic(lambda: solve_sca(scenario, variant="paper"), rounds=1,
                             iterations=1)
    benchmark.extra_info.update(K=4, M=4, N=8, seed=seed, kind="sca", energy=sol.energy,
                                status=sol.status, iterations=sol.iterations,
                                outer=sol.info.get("outer_iterations"))


@pytest.mark.parametrize("seed", SCA_SEEDS)
def test_joint_end_to_end_paper_size(benchmark, seed):
    """Joint NLP end to end on the same scenario (solver already built for the shape)."""
    scenario = Scenario.generate(seed)
    get_solver(NlpKey.paper(4, 4, 8))
    get_solver(NlpKey.paper(4, 4, 8, fixed_trajectory=True))
    sol = benchmark.pedantic(lambda: solve_joint(scenario), rounds=5, iterations=1,
                             warmup_rounds=1)
    assert sol.ok, sol.solver_status
    benchmark.extra_info.update(K=4, M=4, N=8, seed=seed, kind="joint_e2e",
                                energy=sol.energy, status=sol.status,
                                iterations=sol.iterations)
