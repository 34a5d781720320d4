"""Plans of the rest of a mission (casadi_uav/joint/planning.py): sampled futures sharing one
trajectory, parametric steps (initial stored energy, fixed first hover point, delivered bits)
and shifts onto shorter horizons."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from problems import paper_key

from casadi_uav import Scenario, evaluate, solve_joint
from casadi_uav.joint import JointNLP, get_solver
from casadi_uav.joint.planning import HorizonPlanner, stack_samples
from casadi_uav.scenario import rician

#: Exact derivatives against CasADi's AD (round-off of sums of O(1) terms).
ABS_TOL_DERIVATIVE = 1e-12
#: IPOPT's tol 1e-9 leaves one optimum reached from two starts equal to about this.
REL_TOL_SAME_OPTIMUM = 1e-7


def _futures(scenario: Scenario, n: int, samples: int, seed: int) -> list[Scenario]:
    """Horizons of slots n..N-1: slot n's true channel, later slots sampled (paper's model)."""
    rng = np.random.default_rng(seed)
    H, K, M = scenario.N - n, scenario.K, scenario.M
    out = []
    for _ in range(samples):
        h = np.concatenate([scenario.h[n:n + 1], rician(rng, (H - 1, K, M), 0.1)])
        H_si = np.concatenate([scenario.H_si[n:n + 1], rician(rng, (H - 1, M, M), 1.0)])
        out.append(scenario.replace(N=H, T=H * scenario.slot_time, h=h, H_si=H_si))
    return out


@pytest.mark.parametrize("design", ["full-duplex", "half-duplex", "hybrid"])
@pytest.mark.parametrize("samples, shared", [(3, 1), (2, 3), (2, 0)])
def test_sampled_nlp_derivatives_match_casadi_ad(design, samples, shared):
    nlp = JointNLP(paper_key(2, 3, 3, design=design, samples=samples, shared=shared, factor="full"))
    scenario = Scenario.generate(0, K=2, M=3, N=3 * samples)
    rng = np.random.default_rng(1)
    x = rng.uniform(0.1, 0.9, nlp.layout.nx)
    p = nlp.parameters(scenario, initial_energy=np.array([0.1, 0.2]))
    lam_f, lam_g = 0.7, rng.normal(size=nlp.layout.ng)
    sym = nlp.nlp
    jac_ref = ca.Function("j", [sym.x, sym.p], [ca.jacobian(sym.g, sym.x)])(x, p)
    lagrangian = lam_f * sym.f + ca.dot(ca.MX(lam_g), sym.g)
    hess_ref = ca.Function("h", [sym.x, sym.p], [ca.triu(ca.hessian(lagrangian, sym.x)[0])])(
        x, p)
    np.testing.assert_allclose(np.array(ca.densify(nlp._jac_g(x, p)[1])),
                               np.array(ca.densify(jac_ref)), rtol=0, atol=ABS_TOL_DERIVATIVE)
    np.testing.assert_allclose(np.array(ca.densify(nlp._hess_lag(x, p, lam_f, lam_g))),
                               np.array(ca.densify(hess_ref)), rtol=0, atol=ABS_TOL_DERIVATIVE)


def test_one_sample_plan_of_the_whole_mission_is_the_joint_optimum():
    scenario = Scenario.generate(0)
    plan = HorizonPlanner(paper_key(4, 4, 8)).plan([scenario])
    assert plan.converged and plan.feasible
    assert plan.expected_energy == pytest.approx(solve_joint(scenario).energy,
                                                 rel=REL_TOL_SAME_OPTIMUM)


def test_receding_horizon_step_shares_the_current_slot_and_verifies_per_sample():
    scenario = Scenario.generate(0)
    here = np.array([0.1, -0.2])
    futures = [f.replace(q_start=here) for f in _futures(scenario, 3, 3, seed=5)]
    E0, lower = np.array([0.02, 0.0, 0.01, 0.03]), np.array([0.6, 0.5, 0.0, 1.0])
    planner = HorizonPlanner(paper_key(4, 4, 5, samples=3, shared=1))
    plan = planner.plan(futures, first_q=here, initial_energy=E0, bits_lower=lower)
    assert plan.converged and plan.feasible
    np.testing.assert_array_equal(plan.q[0], here)
    for s in range(1, 3):  # the current slot is decided once
        np.testing.assert_allclose(plan.P[s, 0], plan.P[0, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(plan.X[s, 0], plan.X[0, 0], rtol=0, atol=1e-12)
    assert not np.allclose(plan.P[0, 1:], plan.P[1, 1:])  # later slots adapt per sample
    for s, future in enumerate(futures):  # the evaluator agrees, from E0, for what is left
        rep = evaluate(future, plan.q, plan.P[s], plan.X[s], initial_energy=E0)
        assert np.all(rep.bits >= future.R * lower * (1 - 1e-6))
        assert rep.violations["energy_causality"] <= 1e-6
    shifted = plan.shifted()
    short = get_solver(paper_key(4, 4, 4, samples=3, shared=1, factor=planner.nlp.factor))
    assert shifted["x"].size == short.layout.nx and shifted["lam_g"].size == short.layout.ng


def test_open_loop_plan_is_one_decision_for_every_sample():
    scenario = Scenario.generate(1)
    rng = np.random.default_rng(2)
    futures = [scenario.replace(h=rician(rng, (8, 4, 4), 0.1),
                                H_si=rician(rng, (8, 4, 4), 1.0)) for _ in range(3)]
    plan = HorizonPlanner(paper_key(4, 4, 8, samples=3, shared=8)).plan(futures)
    assert plan.converged and plan.feasible
    np.testing.assert_allclose(plan.P[1], plan.P[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.P[2], plan.P[0], rtol=0, atol=1e-12)
    for future in futures:  # one decision that serves every sample
        assert evaluate(future, plan.q, plan.P[0], plan.X[0]).feasible()


def test_stacking_refuses_futures_that_differ_beyond_channels():
    a = Scenario.generate(0)
    with pytest.raises(ValueError, match="channels"):
        stack_samples([a, a.replace(p_max=5.0)])
    assert stack_samples([a, a]).N == 16
