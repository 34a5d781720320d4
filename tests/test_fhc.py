"""The fly-hover-communicate baseline ``benchmark-fhc`` (issue 27, item 4; casadi_uav/fhc.py;
docs/formulation.md, section 4.1): the exact tour, hand-computable answers, the evaluator's
verdict on the paper and realistic scenarios, and the refusal of fixed durations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from casadi_uav import METHODS, Scenario, save_scenario
from casadi_uav.cli import main
from casadi_uav.fhc import EXACT_TOUR_MAX, check_scenario, shortest_tour, tour_length
from casadi_uav.model import FEASIBILITY_TOL, evaluate
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC

FHC = METHODS["benchmark-fhc"]


def verified(sol):
    """The evaluator's report of a solution, recomputed from its decision."""
    return evaluate(sol.scenario, sol.q, sol.P, sol.X, alpha=sol.alpha,
                    durations=sol.durations, flight_times=sol.flight_times)


def check_structure(sol):
    """One device per hover slot, directly above it, the others silent; waypoints of zero
    duration; the energy is the evaluator's."""
    sc = sol.scenario
    rep = verified(sol)
    assert rep.energy == sol.energy and rep.design.name == "half-duplex"
    hover = np.sum(sol.durations, axis=1) > 0
    assert hover.sum() == sc.K
    served = [int(np.argmax(sol.P[n])) for n in np.flatnonzero(hover)]
    assert sorted(served) == list(range(sc.K))
    assert served == sol.info["tour"]
    for n, k in zip(np.flatnonzero(hover), served, strict=True):
        np.testing.assert_array_equal(sol.q[n], sc.devices[k])
        assert np.count_nonzero(sol.P[n]) == 1
        assert np.linalg.matrix_rank(sol.X[n], tol=1e-9 * sc.p_max) == 1
    assert np.all(sol.P[~hover] == 0) and np.all(sol.X[~hover] == 0)
    assert np.all(sol.durations[:, 1] == 0)
    return rep


# --------------------------------------------------------------------------- the tour
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("K", [1, 3, 6])
def test_the_tour_is_the_shortest(seed, K):
    rng = np.random.default_rng(seed)
    start, end = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    points = rng.uniform(-1, 1, (K, 2))
    order, length, exact = shortest_tour(start, end, points)
    brute = min(tour_length(start, end, points, p) for p in itertools.permutations(range(K)))
    assert exact and sorted(order) == list(range(K))
    assert length == pytest.approx(brute, rel=1e-12)
    assert length == pytest.approx(tour_length(start, end, points, order), rel=1e-15)


def test_a_large_tour_is_a_local_optimum_and_says_so():
    rng = np.random.default_rng(7)
    K = EXACT_TOUR_MAX + 2
    start, end, points = np.zeros(2), np.ones(2), rng.uniform(0, 1, (K, 2))
    order, length, exact = shortest_tour(start, end, points)
    assert not exact and sorted(order) == list(range(K))
    # 2-opt optimal: no segment reversal shortens it
    for i, j in itertools.combinations(range(K), 2):
        trial = list(order[:i]) + list(order[i:j + 1][::-1]) + list(order[j + 1:])
        assert tour_length(start, end, points, trial) >= length * (1 - 1e-12)


# --------------------------------------------------------------------------- known answers
def rotor_power(V):
    """Zeng, Xu and Zhang's P(V) with their Table I, W (as tests/test_durations.py)."""
    P0, PI, U_TIP, V0, C3 = 79.86, 88.63, 120.0, 4.03, 0.5 * 0.6 * 1.225 * 0.05 * 0.503
    x = V**2 / (2 * V0**2)
    return (P0 * (1 + 3 * V**2 / U_TIP**2) + PI * math.sqrt(math.sqrt(1 + x**2) - x)
            + C3 * V**3)


def one_device(**fields):
    """K = M = N = 1, the UAV starting above the device (paper parameters otherwise)."""
    sc = Scenario.generate(3, K=1, M=1, N=1, **fields)
    return sc.replace(q_start=sc.devices[0].copy(), durations="free")


def link_constants(sc):
    """With M = K = 1 above the device: SINR per W c = |h|^2 / (L^2 sigma^2), harvest at
    full power H = eta P_max |h|^2 / L^2, a = R / B."""
    h2 = abs(sc.h[0, 0, 0]) ** 2
    return h2 / (sc.L**2 * sc.sigma2), sc.eta * sc.p_max * h2 / sc.L**2, sc.R[0] / sc.B


def test_one_rotary_wing_device_known_answer():
    """Hover cost P(0) per second: minimise P(0) d_u + (P(0) + P_max) d_w with
    d_w = d_u (2^{a/d_u} - 1) / (c H), then fly 100 m to q_uf at the speed minimising
    P(V) / V; the cap (1 h) does not bind."""
    base = one_device(propulsion={"model": "rotary-wing"}, T_max=3600.0, v_max=30.0)
    sc = base.replace(q_end=base.devices[0] + [60.0, 80.0])
    c, H, a = link_constants(sc)
    hover = rotor_power(0.0)

    def energy(log_du):
        du = math.exp(log_du)
        dw = du * math.expm1(a * math.log(2) / du) / (c * H)
        return hover * du + (hover + sc.p_max) * dw

    best = minimize_scalar(energy, bounds=(math.log(1e-3), math.log(1e4)), method="bounded",
                           options={"xatol": 1e-12})
    speed = minimize_scalar(lambda V: rotor_power(V) / V, bounds=(0.1, sc.v_max),
                            method="bounded", options={"xatol": 1e-10})
    expected = best.fun + 100.0 * speed.fun
    sol = FHC.run(sc)
    rep = check_structure(sol)
    assert sol.status == "success" and not sol.info["cap_binding"]
    assert sol.energy == pytest.approx(expected, rel=1e-7)
    assert rep.speed[-1] == pytest.approx(speed.x, rel=1e-4)  # the max-range speed
    assert sol.durations[0, 2] == pytest.approx(math.exp(best.x), rel=1e-4)


def test_one_quadratic_device_uses_the_whole_cap():
    """The paper's (12): hovering is free, so the cap binds; q_uf above the device too (no
    flight). With d_u + d_w = T_max and d_w = d_u (2^{a/d_u} - 1) / (c H) the energy is
    P_max d_w, at the longest upload the cap allows."""
    sc = one_device(T_max=30.0)
    sc = sc.replace(q_end=sc.devices[0].copy())
    c, H, a = link_constants(sc)

    def wpt_time(du):
        return du * math.expm1(a * math.log(2) / du) / (c * H)

    # the mission time d_u + d_w(d_u) is convex; the energy falls with d_u: its larger root
    fastest = minimize_scalar(lambda d: d + wpt_time(d), bounds=(a * math.log(2) / 700,
                              sc.T_max), method="bounded", options={"xatol": 1e-12}).x
    du = brentq(lambda d: d + wpt_time(d) - sc.T_max, fastest, sc.T_max, xtol=1e-14)
    sol = FHC.run(sc)
    rep = check_structure(sol)
    assert sol.status == "success" and sol.info["cap_binding"]
    assert rep.mission_time == pytest.approx(sc.T_max, rel=1e-7)
    assert rep.mission_time <= sc.T_max
    assert sol.energy == pytest.approx(sc.p_max * wpt_time(du), rel=1e-6)
    assert np.all(sol.flight_times == 0)


# --------------------------------------------------------------------------- the evaluator
def test_paper_scenario_free_durations():
    sc = Scenario.generate(0).replace(durations="free")
    sol = FHC.run(sc)
    rep = check_structure(sol)
    assert sol.status == "success" and rep.feasible(FEASIBILITY_TOL)
    assert sol.info["tour_exact"] and sol.info["cap_binding"]  # free hovering: the cap binds
    assert rep.mission_time <= sc.mission_time_cap
    assert rep.mission_time == pytest.approx(sc.mission_time_cap, rel=1e-6)
    np.testing.assert_array_less(sc.R * (1 - 1e-12), rep.bits)


@pytest.mark.parametrize("R", [2.5e8, 1e9])
def test_realistic_preset(R):
    """The realistic mission: feasible at 0.25 Gbit under the default cap (570 s, the fixed
    mission's length), and at 1 Gbit under a cap of 1 h; serving the devices one at a time
    at 1 Gbit needs more than 570 s (seed 0: about 605 s)."""
    sc = Scenario.preset("realistic", seed=0, R=R).replace(durations="free")
    if R > 5e8:
        capped = FHC.run(sc)
        assert capped.status == "failed" and not capped.converged
        assert verified(capped).worst_constraint() == "mission_time"
        assert capped.report.mission_time > sc.mission_time_cap
        sc = sc.replace(T_max=3600.0)
    sol = FHC.run(sc)
    rep = check_structure(sol)
    assert sol.status == "success" and rep.feasible(FEASIBILITY_TOL)
    assert rep.hover_energy > 0.8 * rep.propulsion_energy  # hovering dominates
    np.testing.assert_allclose(rep.speed[rep.speed > 0], rep.speed[rep.speed > 0][0],
                               rtol=1e-6)  # every flight at the same (max-range) speed


# --------------------------------------------------------------------------- refusals
def test_fixed_durations_and_too_few_slots_are_refused(tmp_path, capsys):
    fixed = Scenario.generate(0)
    assert not FHC.takes(fixed)
    with pytest.raises(ValueError, match="needs free durations"):
        FHC.run(fixed)
    with pytest.raises(ValueError, match="N = 3 < K = 4"):
        check_scenario(Scenario.generate(0, N=3).replace(durations="free"))
    path = tmp_path / "fixed.json"
    save_scenario(fixed, path)
    out = tmp_path / "fhc.json"
    code = main(["solve", "--method", "benchmark-fhc", "--scenario-file", str(path),
                 "--out", str(out)])
    assert code == 2 and "free durations" in capsys.readouterr().err
    assert not out.exists()


def test_cli_solves_a_free_scenario_file(tmp_path):
    path = tmp_path / "free.json"
    save_scenario(Scenario.preset("realistic", seed=1, R=2.5e8).replace(durations="free"),
                  path)
    out = tmp_path / "fhc.json"
    assert main(["solve", "--method", "benchmark-fhc", "--scenario-file", str(path),
                 "--out", str(out)]) == 0
    assert out.exists()


@pytest.mark.slow
def test_compare_by_default_leaves_out_what_cannot_solve_the_scenario(tmp_path, capsys):
    """``compare`` runs every method by default: on fixed durations benchmark-fhc is left out
    (with a note), not an input error for the whole comparison."""
    out = tmp_path / "cmp"
    code = main(["compare", "--seed", "0", "--K", "2", "--M", "2", "--N", "3",
                 "--no-progress", "--out", str(out)])
    assert code == 0
    assert "benchmark-fhc left out" in capsys.readouterr().out
    assert not (out / "solutions" / "benchmark-fhc.json").exists()
    assert (out / "solutions" / "joint.json").exists()


def test_a_saturating_harvester_gets_an_interior_beam_power():
    """Boshkovska's logistic harvester saturates: the beam power maximising the harvest per
    joule is below P_max; the point is feasible."""
    sc = Scenario.generate(0, harvester=BOSHKOVSKA_LOGISTIC).replace(durations="free",
                                                                     T_max=300.0)
    sol = FHC.run(sc)
    check_structure(sol)
    assert sol.status == "success"
    power = (1 + sc.kappa) * np.real(np.trace(sol.X, axis1=1, axis2=2))
    assert 0 < power.max() < 0.1 * sc.p_max


def test_a_demand_beyond_reach_is_an_honest_failure():
    sc = Scenario.generate(0).replace(R=np.full(4, 1e6), durations="free")
    sol = FHC.run(sc)
    # never certified with free durations (the certified bounds are of the fixed grid):
    # an honest failure, with the evaluator's shortfall
    assert sol.status == "failed" and not sol.converged
    assert sol.report.violations["bits"] > 0
    assert np.all(np.isfinite(sol.P))
