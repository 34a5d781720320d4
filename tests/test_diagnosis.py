"""Infeasibility diagnosis (casadi_uav.diagnosis): certified bounds, verified fractions, fixes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from casadi_uav import Scenario, evaluate, solve_sca
from casadi_uav.bounds import (
    balance_fraction_upper,
    certified_bits_upper,
    certified_energy_balance,
    certified_infeasible,
    certified_lower_bound,
    certified_short_devices,
    path_gain_upper,
    trajectory_possible,
    water_filling_bits,
    water_filling_energy,
)
from casadi_uav.diagnosis import Diagnosis, diagnose, explain_failure
from casadi_uav.io import json_ready, solution_to_dict
from casadi_uav.joint import solve_joint, solve_joint_hd
from casadi_uav.solution import FEASIBILITY_TOL

#: Relative tolerance of closed-form water-filling values against hand computations.
REL_TOL_BITS = 1e-12
#: Allowed excess of a random power allocation over the water-filling optimum, bit.
ABS_TOL_WATERFILL = 1e-9
#: IPOPT iteration cap of the solver used inside the diagnosis tests (keeps failures cheap;
#: a capped solver only lowers verified numbers, never the validity of a claim).
TEST_MAX_ITER = 400
#: Solver calls of the fraction bisection / of each P_max, T search in these tests.
TEST_BUDGET = 4
TEST_SEARCH = 3
#: Relative accuracy of water_filling_energy as the inverse of water_filling_bits.
REL_TOL_INVERSE = 1e-9
#: Harvesting efficiencies of the energy-balance checks: the paper's, and two at which WPT
#: dominates the energy (eta = 0.006 needs about 216 J of WPT on seed 0).
BALANCE_ETAS = (0.6, 0.02, 0.006)
#: Seeds of the random scenarios on which the bound is checked against solve_joint.
BOUND_SEEDS = range(8)
#: Of the BOUND_SEEDS scenarios, at least this many must give a feasible point to check.
MIN_FEASIBLE_POINTS = 6


def capped_solve(scenario: Scenario):
    """solve_joint with a small IPOPT iteration cap (an honest, cheaper solver)."""
    return solve_joint(scenario, ipopt_options={"max_iter": TEST_MAX_ITER})


def small(**overrides) -> Scenario:
    """K = 2, M = 3, N = 3 scenario, seed 1 (the conftest small scenario) with overrides."""
    return Scenario.generate(1, K=2, M=3, N=3, **overrides)


def quick_diagnose(scenario: Scenario, **kw) -> Diagnosis:
    return diagnose(scenario, budget_solves=TEST_BUDGET, search_solves=TEST_SEARCH,
                    solve=capped_solve, **kw)


# --------------------------------------------------------------------------- water-filling
def test_water_filling_equal_gains_is_uniform():
    # a_n = 2 /W in 4 slots, E = 8 J, dt = 2 s: P_n = 1 W each, bits = 4 dt B log2(1 + 2).
    bits = water_filling_bits(np.full(4, 2.0), energy=8.0, slot_time=2.0, bandwidth=10.0)
    assert bits == pytest.approx(4 * 2.0 * 10.0 * np.log2(3.0), rel=REL_TOL_BITS)


def test_water_filling_skips_weak_slot():
    # a = (1, 0.01): 1/a = (1, 100); with E/dt = 1 W the level mu = 2 < 100, so only slot 1.
    bits = water_filling_bits(np.array([1.0, 0.01]), energy=1.0, slot_time=1.0, bandwidth=1.0)
    assert bits == pytest.approx(np.log2(2.0), rel=REL_TOL_BITS)


def test_water_filling_zero_energy_and_zero_gain():
    assert water_filling_bits(np.ones(3), 0.0, 1.0, 1.0) == 0.0
    assert water_filling_bits(np.zeros(3), 5.0, 1.0, 1.0) == 0.0


def test_water_filling_beats_random_allocations(rng):
    gains = rng.uniform(0.01, 10.0, size=7)
    energy, dt, bw = 3.0, 0.5, 10.0
    best = water_filling_bits(gains, energy, dt, bw)
    for _ in range(200):
        share = rng.dirichlet(np.ones(gains.size))
        P = share * energy / dt
        value = dt * bw * np.sum(np.log2(1.0 + gains * P))
        assert value <= best + ABS_TOL_WATERFILL


# --------------------------------------------------------------------------- certified bound
def test_path_gain_upper_at_most_one_over_L2_and_above_benchmarks(paper_scenario):
    r_up = path_gain_upper(paper_scenario)
    assert np.all(r_up <= 1.0 / paper_scenario.L**2)
    from casadi_uav.model import path_gain
    from casadi_uav.trajectories import benchmark1, straight_line

    for q in (straight_line(paper_scenario), benchmark1(paper_scenario)):
        assert np.all(path_gain(paper_scenario, q) <= r_up)


def test_bound_holds_at_hand_feasible_point(paper_scenario, paper_feasible_point):
    report = evaluate(paper_scenario, *paper_feasible_point)
    assert report.feasible(FEASIBILITY_TOL)
    bound = certified_bits_upper(paper_scenario)
    assert np.all(report.bits <= bound)


def test_bound_holds_at_solve_joint_points():
    """At random feasible points (solve_joint on random small scenarios), bits <= bound."""
    feasible_points = 0
    for seed in BOUND_SEEDS:
        rng = np.random.default_rng(1000 + seed)
        M = int(rng.integers(2, 5))
        K = int(rng.integers(1, M + 1))
        N = int(rng.integers(2, 7))
        base = Scenario.generate(seed, K=K, M=M, N=N, L=float(rng.uniform(1.0, 3.0)))
        bound = certified_bits_upper(base)
        # Demands at a random 5-40 % of each device's bound: near-limit points stress it.
        scenario = base.replace(R=rng.uniform(0.05, 0.4, size=K) * bound)
        sol = solve_joint(scenario)
        if sol.feasible:
            feasible_points += 1
            assert np.all(sol.report.bits <= certified_bits_upper(scenario)), seed
    assert feasible_points >= MIN_FEASIBLE_POINTS


def test_bound_holds_at_point_maximising_one_device():
    """A point where solve_joint pushes device 0 to its limit (R_0 large, others tiny)."""
    base = small()
    bound = certified_bits_upper(base)
    # R_0 = 60 % of its bound: tight for device 0, still feasible in this draw.
    scenario = base.replace(R=np.array([0.6 * bound[0], 1.0]))
    sol = solve_joint(scenario)
    assert sol.feasible, sol.summary()
    assert np.all(sol.report.bits <= certified_bits_upper(scenario))


def test_water_filling_energy_inverts_the_bits():
    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(1, 30))
        gains = rng.exponential(1.0, n) * 10 ** rng.uniform(-3, 3)
        bits, dt, band = 10 ** rng.uniform(-1, 4), rng.uniform(0.1, 10), 10 ** rng.uniform(0, 3)
        energy = water_filling_energy(gains, bits, dt, band)
        assert water_filling_bits(gains, energy, dt, band) == pytest.approx(
            bits, rel=REL_TOL_INVERSE)
        # and it is the least energy: 1e-6 less falls short
        assert water_filling_bits(gains, energy * (1 - 1e-6), dt, band) < bits
    assert water_filling_energy(np.zeros(3), 1.0, 1.0, 1.0) == np.inf
    assert water_filling_energy(np.ones(3), 0.0, 1.0, 1.0) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("solve", [solve_joint, solve_joint_hd], ids=["joint", "joint-hd"])
def test_energy_balance_holds_at_solved_points(solve):
    """At verified points, the devices' upload energy is >= what the balance says they need,
    and their harvest <= what it says one beam can give (both designs)."""
    checked = 0
    for eta in BALANCE_ETAS:
        for seed in range(2):
            scenario = Scenario.generate(seed, eta=eta)
            sol = solve(scenario)
            if not sol.feasible:
                continue
            checked += 1
            needed, available = certified_energy_balance(scenario)
            upload = float(np.sum(sol.report.spent))
            assert needed <= upload * (1 + FEASIBILITY_TOL), (eta, seed)
            assert float(np.sum(sol.report.harvested)) <= available, (eta, seed)
    assert checked >= 4


def test_energy_balance_certifies_what_the_per_device_bound_cannot():
    """eta = 1e-3 (inside the range): each device alone could harvest enough, the four
    together cannot (1.716 J needed, 1.597 J available on seed 0): certified, not solved."""
    scenario = Scenario.generate(0, eta=1e-3)
    assert np.all(certified_bits_upper(scenario) >= scenario.R)
    needed, available = certified_energy_balance(scenario)
    assert needed > available
    assert certified_infeasible(scenario)
    sol = solve_joint(scenario)
    assert sol.status == "infeasible" and sol.iterations == 0
    assert "energy balance" in sol.info["diagnosis"]["message"]
    assert sol.info["diagnosis"]["upper_fraction"] < 1.0


# --------------------------------------------------------------------------- diagnoses
@pytest.mark.slow
def test_huge_demand_certified_and_named():
    scenario = small(R=1e6)
    d = quick_diagnose(scenario, search_p_max=False, search_T=False)
    assert d.certified
    assert d.devices_short == [0, 1]
    assert np.all(d.certified_bits_upper < 1e6)
    assert "device(s) 1, 2" in d.message
    assert "certified" in d.message
    assert d.message.count("\n") <= 1
    # the tighter of the per-device bit bound and the energy balance (here the balance)
    per_device = float(np.min(d.certified_bits_upper)) / 1e6
    assert d.upper_fraction == pytest.approx(min(per_device, balance_fraction_upper(scenario)),
                                             rel=REL_TOL_BITS)
    assert d.upper_fraction < per_device


@pytest.mark.slow
def test_achievable_fraction_verified_by_evaluate():
    scenario = small(R=1e6)
    d = quick_diagnose(scenario, search_p_max=False, search_T=False)
    assert 0.0 < d.achievable_fraction <= d.upper_fraction
    assert d.best is not None
    scaled = scenario.replace(R=d.achievable_fraction * scenario.R)
    report = evaluate(scaled, d.best.q, d.best.P, d.best.X)
    assert report.feasible(FEASIBILITY_TOL)
    assert d.solves <= TEST_BUDGET


@pytest.mark.slow
def test_tiny_p_max_certified_and_min_p_max_is_feasible():
    scenario = small(p_max=1e-6)
    d = quick_diagnose(scenario)
    assert d.certified and d.devices_short == [0, 1]
    assert d.min_p_max_lower is not None and d.min_p_max_lower > scenario.p_max
    # Below the certified minimum the bound itself proves infeasibility.
    below = scenario.replace(p_max=0.99 * d.min_p_max_lower)
    assert np.any(certified_bits_upper(below) < below.R * (1 - FEASIBILITY_TOL))
    assert d.min_p_max is not None, d.message
    assert d.min_p_max >= d.min_p_max_lower
    sol = capped_solve(scenario.replace(p_max=d.min_p_max))
    assert sol.ok and sol.feasible
    assert "P_max" in d.message


def test_far_devices_certified():
    scenario = small(L=50.0)
    d = quick_diagnose(scenario, search_p_max=False, search_T=False)
    assert d.certified and d.devices_short == [0, 1]
    assert np.all(d.certified_bits_upper < scenario.R)


@pytest.mark.slow
def test_min_T_when_reported_is_feasible():
    scenario = small(R=1e6)
    d = quick_diagnose(scenario, search_p_max=False)
    assert d.min_T_lower is not None and d.min_T_lower > scenario.T
    if d.min_T is not None:
        assert d.min_T >= d.min_T_lower
        sol = capped_solve(scenario.replace(T=d.min_T))
        assert sol.feasible


def test_certified_lower_bound_brackets_the_bound():
    scenario = small(R=1e6)
    t_lower, beyond = certified_lower_bound(scenario, "T")
    assert t_lower is not None and not beyond
    short_below = scenario.replace(T=0.999 * t_lower)
    ok_above = scenario.replace(T=1.001 * t_lower)
    assert certified_infeasible(short_below)  # bit bound or energy balance
    assert not certified_infeasible(ok_above)


def test_impossible_trajectory_certified_without_solves():
    scenario = small(q_end=(60.0, 0.0))  # 4 flights of at most 10 m cannot cover ~61 m
    assert not trajectory_possible(scenario)
    calls = []
    d = diagnose(scenario, solve=lambda s: calls.append(s) or capped_solve(s))
    assert calls == []
    assert d.certified and not d.trajectory_possible
    assert d.achievable_fraction == 0.0
    assert "v_max" in d.message
    assert d.min_p_max is None and d.min_T is None


def test_feasible_scenario_diagnosed_feasible(small_scenario):
    d = quick_diagnose(small_scenario)
    assert d.feasible and d.achievable_fraction == 1.0
    assert d.devices_short == [] and not d.certified
    assert d.solves == 1


def test_attempted_solution_is_reused(small_scenario):
    first = capped_solve(small_scenario)
    calls = []
    d = diagnose(small_scenario, attempted=first,
                 solve=lambda s: calls.append(s) or capped_solve(s))
    assert calls == [] and d.feasible and d.solves == 0


@pytest.mark.slow
def test_explain_failure_attaches_the_full_diagnosis():
    scenario = small(R=1e6)
    sol = solve_joint(scenario)
    assert sol.status == "infeasible" and sol.solver_status.startswith("not started")
    assert sol.info["diagnosis"]["solves"] == 0  # the certified part, attached by the verdict
    explained = explain_failure(sol, budget_solves=TEST_BUDGET, search_solves=TEST_SEARCH,
                                solve=capped_solve, search_p_max=False, search_T=False)
    assert explained is not sol and sol.info["diagnosis"]["solves"] == 0
    assert explained.status == "infeasible"
    np.testing.assert_array_equal(explained.P, sol.P)  # the method's own decision is kept
    d = explained.info["diagnosis"]
    assert d["devices_short"] == [0, 1] and d["certified"] is True
    assert d["solves"] > 0 and 0 < d["achievable_fraction"] < 1
    again = json.loads(json.dumps(json_ready(solution_to_dict(explained)), allow_nan=False))
    assert again["info"]["diagnosis"]["message"] == d["message"]


def test_explain_failure_never_relabels_another_methods_failure(small_scenario):
    """The diagnosis finds a feasible point with the joint NLP; the SCA result that failed
    (capped at one inner loop here) stays failed and names the point."""
    failed = solve_sca(small_scenario, max_outer=1, max_inner=1).replace(
        P=np.zeros((small_scenario.N, small_scenario.K)))
    assert failed.status == "failed"
    explained = explain_failure(failed, budget_solves=TEST_BUDGET, search_solves=0,
                                solve=capped_solve)
    assert explained.status == "failed"
    assert explained.info["diagnosis_point"]["method"] == "joint"
    assert explained.info["diagnosis_point"]["status"] == "success"
    assert explain_failure(capped_solve(small_scenario)).status == "success"  # ok: unchanged


def test_certified_short_devices_cheap_check(paper_scenario):
    assert certified_short_devices(paper_scenario) == []
    demand = np.array([256.0, 1e5, 256.0, 1e5])
    assert certified_short_devices(paper_scenario.replace(R=demand)) == [1, 3]
    assert certified_short_devices(small(q_end=(60.0, 0.0))) == [0, 1]
