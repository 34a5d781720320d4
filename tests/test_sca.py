"""Tests of the two-loop SCA (Algorithm 1): surrogates, DPP, feasibility, monotonicity,
convergence on seeds 0-9, agreement of the cvxpy expressions with ``evaluate``, phase 1,
and the comparison with the joint NLP."""

from __future__ import annotations

import numpy as np
import pytest

from casadi_uav import Scenario, evaluate, sca_subproblems
from casadi_uav.channel import channel_coefficients
from casadi_uav.model import _interference_plus_noise, path_gain
from casadi_uav.sca import solve_sca, solve_sca_fixed_trajectory
from casadi_uav.sca_subproblems import (
    PowerBeamSDP,
    SubproblemResult,
    TrajectorySOCP,
    bilinear_taylor,
    bilinear_upper_bound,
    bilinear_upper_bound_linear,
    interference_cap,
    interference_plus_noise,
    inverse_lower_bound,
)
from casadi_uav.solution import FEASIBILITY_TOL
from casadi_uav.trajectories import benchmark2

#: Random points drawn for each surrogate bound check.
N_RANDOM_POINTS = 10_000
#: Round-off allowed in the bound checks (relative to the magnitude of the terms).
REL_TOL_BOUND = 1e-12
#: Allowed increase of the true energy between accepted conservative iterates, relative.
REL_TOL_MONOTONE = 1e-6
#: Agreement of cvxpy expression values with evaluate (bits, harvested energy), relative.
REL_TOL_EXPRESSION = 1e-6
#: Absolute floor of those comparisons, in the unit of the compared quantity (J, W, m): values
#: near zero (empty batteries, charging-free slots) are compared to round-off only.
ABS_TOL_EXPRESSION = 1e-12
#: Agreement of a surrogate with t e or 1/f at its own expansion point (tightness), relative.
REL_TOL_TIGHT = 1e-12
#: The Taylor form's gap must equal (t - t_bar)(e - e_bar) to round-off: relative and absolute.
REL_TOL_TAYLOR_GAP = 1e-9
ABS_TOL_TAYLOR_GAP = 1e-9
#: Returned energy vs its history entry / vs the least feasible history energy, relative.
REL_TOL_SAME_POINT = 1e-12
#: Small scenario of the SCS and phase1-nlp tests (seeded, fast).
SMALL_SCENARIO = {"K": 2, "M": 2, "N": 3}
SMALL_SCENARIO_SEED = 0
#: The joint NLP must not be worse than the SCA by more than this (relative).
REL_TOL_JOINT_VS_SCA = 1e-6
#: Seeds of the paper scenario on which both variants must converge.
CONVERGENCE_SEEDS = tuple(range(10))
#: Seed whose uniform start is infeasible (docs/formulation.md, section 6, item 6), measured:
#: seeds 1, 2, 3, 9.
PHASE1_SEED = 2
#: Seed 0 energies measured with this code (Clarabel 0.11.1, cvxpy 1.9.3), J.
SEED0_ENERGY_PAPER = 2.238846
SEED0_ENERGY_CONSERVATIVE = 2.239225
#: Tolerance on those regression values (relative; solver round-off and library versions).
REL_TOL_REGRESSION = 1e-3

_CACHE: dict[tuple[int, str], object] = {}


def sca(seed: int, variant: str):
    """solve_sca on the paper scenario ``seed``, computed once per test session."""
    key = (seed, variant)
    if key not in _CACHE:
        _CACHE[key] = solve_sca(Scenario.generate(seed), variant=variant)
    return _CACHE[key]


# --------------------------------------------------------------------------- surrogates
def test_amgm_surrogate_is_an_upper_bound_of_te(rng):
    t, e, t_bar, e_bar = rng.uniform(1e-3, 10.0, size=(4, N_RANDOM_POINTS))
    bound = bilinear_upper_bound(t, e, t_bar, e_bar)
    assert np.all(bound >= t * e * (1 - REL_TOL_BOUND))
    # tight at the expansion point
    np.testing.assert_allclose(bilinear_upper_bound(t_bar, e_bar, t_bar, e_bar), t_bar * e_bar,
                               rtol=REL_TOL_TIGHT)


def test_linear_surrogate_is_an_upper_bound_for_bounded_e(rng):
    t, e_cap = rng.uniform(0.0, 10.0, size=(2, N_RANDOM_POINTS))
    e = e_cap * rng.uniform(0.0, 1.0, size=N_RANDOM_POINTS)
    assert np.all(bilinear_upper_bound_linear(t, e_cap) >= t * e)


def test_tangent_of_inverse_is_a_lower_bound(rng):
    f, f_bar = rng.uniform(1e-2, 20.0, size=(2, N_RANDOM_POINTS))
    assert np.all(inverse_lower_bound(f, f_bar) <= (1.0 / f) * (1 + REL_TOL_BOUND))
    np.testing.assert_allclose(inverse_lower_bound(f_bar, f_bar), 1.0 / f_bar,
                               rtol=REL_TOL_TIGHT)


def test_paper_taylor_form_is_not_a_bound(rng):
    """docs/formulation.md, section 6, item 5: t e - taylor = (t - t_bar)(e - e_bar) takes
    both signs."""
    t, e, t_bar, e_bar = rng.uniform(1e-3, 10.0, size=(4, N_RANDOM_POINTS))
    gap = t * e - bilinear_taylor(t, e, t_bar, e_bar)
    np.testing.assert_allclose(gap, (t - t_bar) * (e - e_bar), rtol=REL_TOL_TAYLOR_GAP,
                               atol=ABS_TOL_TAYLOR_GAP)
    assert np.any(gap > 0) and np.any(gap < 0)


def test_interference_cap_bounds_the_denominator(paper_scenario, rng):
    coeffs = channel_coefficients(paper_scenario)
    sc = paper_scenario
    for _ in range(20):
        A = rng.standard_normal((sc.N, sc.M, sc.M)) + 1j * rng.standard_normal((sc.N, sc.M, sc.M))
        X = A @ np.conj(np.swapaxes(A, 1, 2))
        X *= (sc.p_max / (1 + sc.kappa)) / np.real(np.einsum("nii->n", X))[:, None, None]
        assert np.all(interference_plus_noise(coeffs, X)
                      <= interference_cap(sc, coeffs) * (1 + REL_TOL_BOUND))


# --------------------------------------------------------------------------- DPP
@pytest.mark.parametrize("variant", ["paper", "conservative"])
def test_subproblems_are_dpp(paper_scenario, variant):
    coeffs = channel_coefficients(paper_scenario)
    assert PowerBeamSDP(paper_scenario, coeffs, variant).problem.is_dcp(dpp=True)
    assert TrajectorySOCP(paper_scenario).problem.is_dcp(dpp=True)


def test_unknown_variant_is_rejected(paper_scenario):
    with pytest.raises(ValueError, match="variant"):
        solve_sca(paper_scenario, variant="exact")


# --------------------------------------------------------------------------- seed 0
@pytest.mark.slow
def test_seed0_energies_and_convergence():
    paper, conservative = sca(0, "paper"), sca(0, "conservative")
    assert paper.status == "success" and conservative.status == "success"
    assert paper.info["start"] == "uniform"
    np.testing.assert_allclose(paper.energy, SEED0_ENERGY_PAPER, rtol=REL_TOL_REGRESSION)
    np.testing.assert_allclose(conservative.energy, SEED0_ENERGY_CONSERVATIVE,
                               rtol=REL_TOL_REGRESSION)
    assert paper.method == "sca-paper" and conservative.method == "sca-conservative"
    assert paper.iterations == len(paper.info["history"])
    assert len(paper.info["inner_iterations"]) == paper.info["outer_iterations"]


def _accurate_optimum(solver_status: str) -> bool:
    """An ACCURATE optimum: cvxpy status exactly "optimal" (no "inaccurate", no retry)."""
    return solver_status == "optimal"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 4])
def test_conservative_iterates_feasible_and_monotone(seed):
    """Surrogates are inner approximations: every accurately solved sub-problem of loops 1
    and 2 must be evaluator-feasible (this fails if a surrogate were not a bound); only
    inaccurate or failed solves may be rejected; the true energy never rises."""
    sol = sca(seed, "conservative")
    iterates = [h for h in sol.info["history"] if h["loop"] in (1, 2)]
    accurate = [h for h in iterates if _accurate_optimum(h["solver_status"])]
    assert accurate, "no accurately solved sub-problem"
    for h in accurate:
        assert h["feasible"] and h["max_violation"] <= FEASIBILITY_TOL, (
            f"accurate optimum infeasible: {h}")
    rejected = [h for h in iterates if not h.get("accepted", False)]
    for h in rejected:
        assert not _accurate_optimum(h["solver_status"]), f"accurate optimum rejected: {h}"
    accepted = [h for h in iterates if h.get("accepted")]
    assert accepted, "no accepted iterate"
    energies = np.array([h["energy"] for h in accepted])
    increases = np.diff(energies)
    assert np.all(increases <= REL_TOL_MONOTONE * energies[:-1])


def test_paper_variant_returns_a_feasible_iterate_and_records_infeasible_ones():
    sol = sca(0, "paper")
    history = sol.info["history"]
    assert sol.feasible
    best = history[sol.info["best_index"]]
    assert best["feasible"] and best["energy"] == pytest.approx(sol.energy,
                                                                 rel=REL_TOL_SAME_POINT)
    feasible_energies = [h["energy"] for h in history if h["feasible"]]
    assert sol.energy == pytest.approx(min(feasible_energies), rel=REL_TOL_SAME_POINT)
    assert any(not h["feasible"] for h in history if h["loop"] in (1, 2))


@pytest.mark.parametrize("variant", ["paper", "conservative"])
def test_cvxpy_expressions_agree_with_evaluate(variant):
    """Every affine/cone expression of (19) and (24) at the returned point vs evaluate."""
    sol = sca(0, variant)
    sc, q, P, X = sol.scenario, sol.q, sol.P, sol.X
    report = evaluate(sc, q, P, X)
    coeffs = channel_coefficients(sc)
    close = {"rtol": REL_TOL_EXPRESSION, "atol": ABS_TOL_EXPRESSION}
    # loop 1 (19): harvested energy (T/N) eta r trace(G X) and the SINR of (9)
    sdp = PowerBeamSDP(sc, coeffs, variant)
    sdp.set_trajectory(path_gain(sc, q))
    sdp.beam.P.value = P
    for Xn, value in zip(sdp.beam.X, X, strict=True):
        Xn.value = value
    harvested = sc.slot_time * sdp.eta_r.value * sdp.beam.harvest_tr.value
    np.testing.assert_allclose(harvested, report.harvested, **close)
    sinr = sdp.signal_gain.value * P / sdp.beam.den.value
    bits = sc.slot_time * sc.B * np.sum(np.log2(1 + sinr), axis=0)
    np.testing.assert_allclose(bits, report.bits, rtol=REL_TOL_EXPRESSION)
    # (17): den is the model's interference plus noise of (9)
    np.testing.assert_allclose(sdp.beam.den.value, _interference_plus_noise(sc, X), **close)
    # (15c): P_wpt[n] = (1 + kappa) trace X[n]
    np.testing.assert_allclose(sdp.beam.wpt_power.value, report.wpt_power, **close)
    # (14b): cumulative stored energy (left side of the causality constraint)
    stored = np.cumsum(sc.slot_time * (sdp.eta_r.value * sdp.beam.harvest_tr.value - P), axis=0)
    np.testing.assert_allclose(stored, report.stored_energy, **close)
    # loop 2 (24): bits through log(1 + a r) with r the true path gain
    socp = TrajectorySOCP(sc)
    socp.set_powers(coeffs, P, X)
    socp.r.value = path_gain(sc, q)
    socp.q.value = q
    bits_socp = (sc.slot_time * sc.B / np.log(2)
                 * np.sum(np.log1p(socp.snr_per_gain.value * socp.r.value), axis=0))
    np.testing.assert_allclose(bits_socp, report.bits, rtol=REL_TOL_EXPRESSION)
    np.testing.assert_allclose(socp.problem.objective.value, report.propulsion_energy,
                               rtol=REL_TOL_EXPRESSION)
    # (20b): flight lengths ||q[n+1] - q[n]|| = speed * t_move, n = 0..N
    np.testing.assert_allclose(socp.flight_norms.value, report.speed * sc.t_move, **close)
    # (14b) in loop 2: cumulative (T/N) eta trace(G X) r - (T/N) P
    stored_socp = np.cumsum(socp.harvest_coef.value * socp.r.value - socp.spent.value, axis=0)
    np.testing.assert_allclose(stored_socp, report.stored_energy, **close)


@pytest.mark.slow
def test_phase1_start_when_uniform_is_infeasible():
    for variant in ("paper", "conservative"):
        sol = sca(PHASE1_SEED, variant)
        assert sol.info["start"] == "phase1"
        assert sol.status == "success" and sol.feasible


@pytest.mark.slow
def test_fixed_trajectory_mode(paper_scenario):
    q = benchmark2(paper_scenario)
    sol = solve_sca_fixed_trajectory(paper_scenario, q, variant="conservative")
    assert sol.status == "success" and sol.info["mode"] == "fixed-trajectory"
    np.testing.assert_array_equal(sol.q, q)
    assert all(h["loop"] in (0, 1) for h in sol.info["history"])
    start_energy = sol.info["history"][0]["energy"]
    assert sol.energy <= start_energy
    again = solve_sca_fixed_trajectory(paper_scenario, q, variant="conservative")
    assert again.energy == sol.energy  # deterministic


def _forced_failure(self, *args, **kwargs) -> SubproblemResult:
    return SubproblemResult(status="forced_failure", solved=False, objective=float("nan"),
                            wall_time=0.0, values={})


@pytest.mark.parametrize("variant", ["paper", "conservative"])
def test_phase1_nlp_last_resort(monkeypatch, variant):
    """Uniform and every phase-1 schedule fail at all default trajectories -> the NLP start."""
    monkeypatch.setattr(sca_subproblems.UniformStartFeasibility, "solve", _forced_failure)
    monkeypatch.setattr(sca_subproblems.ScheduleRestriction, "solve", _forced_failure)
    sc = Scenario.generate(SMALL_SCENARIO_SEED, **SMALL_SCENARIO)
    sol = solve_sca(sc, variant=variant)
    assert sol.info["start"] == "phase1-nlp"
    assert sol.info["initial_trajectory"] == "benchmark2"
    starts = [h for h in sol.info["history"] if h["loop"] == 0]
    # 3 default trajectories x (uniform + N schedules), then the NLP start at the first one
    assert len(starts) == 3 * (1 + sc.N) + 1
    assert starts[-1]["stage"] == "phase1-nlp" and starts[-1]["feasible"]
    assert all(h["solver_status"] == "forced_failure" for h in starts[:-1])
    assert sol.status == "success" and sol.feasible
    assert sol.energy <= starts[-1]["energy"] * (1 + REL_TOL_MONOTONE)


@pytest.mark.parametrize("variant", ["paper", "conservative"])
def test_scs_solver_is_feasible_or_honest(variant):
    sc = Scenario.generate(SMALL_SCENARIO_SEED, **SMALL_SCENARIO)
    sol = solve_sca(sc, variant=variant, solver="SCS")
    assert sol.info["solver"] == "SCS"
    if sol.status in ("success", "feasible"):
        assert sol.max_violation <= FEASIBILITY_TOL
    else:
        assert sol.status in ("failed", "infeasible") and not sol.feasible


@pytest.mark.slow
def test_multistart_returns_the_best_feasible_start():
    sc = Scenario.generate(SMALL_SCENARIO_SEED, **SMALL_SCENARIO)
    sol = solve_sca(sc, variant="conservative", starts=3, seed=1)
    rows = sol.info["starts"]
    assert [r["initial_trajectory"] for r in rows][1:] == ["random1", "random2"]
    feasible = [r["energy"] for r in rows if r["feasible"]]
    assert feasible and sol.energy == pytest.approx(min(feasible), rel=REL_TOL_SAME_POINT)
    assert rows[sol.info["best_start"]]["energy"] == pytest.approx(sol.energy,
                                                                   rel=REL_TOL_SAME_POINT)
    again = solve_sca(sc, variant="conservative", starts=3, seed=1)
    assert again.energy == sol.energy  # seeded: same inputs, same outputs
    with pytest.raises(ValueError, match="starts"):
        solve_sca(sc, starts=0)


# --------------------------------------------------------------------------- seeds 0-9
@pytest.mark.slow
@pytest.mark.parametrize("seed", CONVERGENCE_SEEDS)
@pytest.mark.parametrize("variant", ["paper", "conservative"])
def test_both_variants_converge(seed, variant):
    sol = sca(seed, variant)
    assert sol.status == "success", sol.solver_status
    assert sol.info["converged"] and sol.feasible


@pytest.mark.parametrize("seed", CONVERGENCE_SEEDS)
def test_joint_is_never_worse_than_sca(seed):
    joint = pytest.importorskip("casadi_uav.joint")
    sol = joint.solve_joint(Scenario.generate(seed))
    assert sol.feasible
    best_sca = min(sca(seed, v).energy for v in ("paper", "conservative"))
    assert sol.energy <= best_sca * (1 + REL_TOL_JOINT_VS_SCA), (
        f"seed {seed}: SCA beats joint ({best_sca} J < {sol.energy} J)")
