"""The variants beyond the paper: the half-duplex baseline and the logistic harvester.

Physics against a Monte-Carlo simulation of the signals, the CasADi builders against the
evaluator, the assembled derivatives against CasADi's AD, and the solvers against each other
(docs/formulation.md, section 7).
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from problems import paper_key

from casadi_uav import METHODS, Scenario, evaluate, load_solution, model, save_solution, solve_sca
from casadi_uav.bounds import certified_bits_upper, certified_infeasible, certified_lower_bound
from casadi_uav.joint import JointNLP, casadi_expressions, solve_joint, solve_joint_hd
from casadi_uav.joint.solver import get_solver
from casadi_uav.model import slot_fractions
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC, SCALAR_RANGES, Harvester

#: Samples of each Monte-Carlo check, and the number of standard errors allowed.
MC_SAMPLES = 200_000
MC_STANDARD_ERRORS = 5.0
#: Agreement of the CasADi expressions with the evaluator (same formulas, other arithmetic).
REL_TOL_EXPRESSIONS = 1e-9
#: Absolute floor of derivative comparisons (entries that are 0 up to round-off).
ABS_TOL_DERIVATIVE = 1e-12
#: Feasibility tolerance of the evaluator (project standard).
FEAS_TOL = 1e-6
#: Relative optimality slack when comparing local optima of the same NLP.
REL_TOL_OPTIMUM = 1e-7


def _complex_gaussian(rng, cov, n):
    L = np.linalg.cholesky(cov + 1e-300 * np.eye(cov.shape[0]))
    z = (rng.standard_normal((n, cov.shape[0])) + 1j * rng.standard_normal(
        (n, cov.shape[0]))) / np.sqrt(2)
    return z @ L.T


def _random_decision(scenario: Scenario, rng, alpha: bool = False):
    K, M, N = scenario.shape
    q = rng.uniform(-1.0, 1.0, (N, 2))
    P = rng.uniform(0.0, 0.1, (N, K))
    V = rng.normal(size=(N, M, M)) + 1j * rng.normal(size=(N, M, M))
    X = 0.05 * V @ np.conj(np.swapaxes(V, 1, 2))
    if alpha:
        return q, P, X, rng.uniform(0.05, 0.95, N)
    return q, P, X


def _random_fractions(scenario: Scenario, rng) -> np.ndarray:
    """Slot fractions (a_w, a_s, a_u), each >= 0.05, summing to 1."""
    return 0.05 + 0.85 * rng.dirichlet(np.ones(3), scenario.N)


@pytest.fixture(scope="module")
def logistic() -> Scenario:
    return Scenario.generate(0, harvester=BOSHKOVSKA_LOGISTIC)


# --------------------------------------------------------------------------- physics
def test_half_duplex_sinr_matches_monte_carlo(paper_scenario, rng):
    """Upload part of a half-duplex slot: y = sum_k sqrt(P_k r_k) h_k s_k + v (the UAV is
    silent: no x, no e_out, no e_in); after zero forcing, the signal power is P_k r_k and the
    residual power sigma^2 ||z_k||^2 (standard errors as in tests/test_model.py)."""
    sc = paper_scenario
    q = np.column_stack([np.linspace(-0.75, 0.75, sc.N), np.zeros(sc.N)])
    r = model.path_gain(sc, q)
    Z = model.zero_forcing(sc.h)
    target = 0.5  # SINR of every device
    noise = sc.sigma2 * np.sum(np.abs(Z) ** 2, axis=-1)
    P = target * noise / r
    np.testing.assert_allclose(model.half_duplex_sinr(sc, q, P), target, rtol=1e-12)
    n = MC_SAMPLES
    qpsk = np.exp(1j * np.pi / 4 * (2 * np.arange(4) + 1))
    for slot in range(sc.N):
        symbols = rng.choice(qpsk, size=(n, sc.K))
        v = _complex_gaussian(rng, sc.sigma2 * np.eye(sc.M), n)
        y = (symbols * np.sqrt(P[slot] * r[slot])) @ sc.h[slot] + v
        out = y @ Z[slot].T
        a = np.mean(out * np.conj(symbols), axis=0)
        residual = np.mean(np.abs(out - a * symbols) ** 2, axis=0)
        np.testing.assert_allclose(np.abs(a) ** 2, P[slot] * r[slot],
                                   rtol=MC_STANDARD_ERRORS * np.sqrt(2 / (n * target)))
        np.testing.assert_allclose(residual, noise[slot], rtol=MC_STANDARD_ERRORS / np.sqrt(n))


@pytest.mark.slow
def test_logistic_harvest_matches_monte_carlo_of_the_received_power(logistic, rng):
    """The logistic model maps the received RF power of (10), measured by simulation, to the
    harvested power: Phi(mean |y_k|^2) agrees with model.harvested_power within the error
    propagated through Phi' (delta method)."""
    sc = logistic
    q = np.column_stack([np.linspace(-0.75, 0.75, sc.N), np.zeros(sc.N)])
    X = np.repeat(0.01 * np.eye(sc.M)[None], sc.N, axis=0).astype(complex)
    p_in = model.received_power(sc, q, X)
    expected = model.harvested_power(sc, q, X)
    np.testing.assert_allclose(expected, model.harvest_function(sc.harvester, sc.eta, p_in),
                               rtol=1e-15)
    r = model.path_gain(sc, q)
    n = MC_SAMPLES
    h = 1e-7
    for slot in range(sc.N):
        x = _complex_gaussian(rng, X[slot], n)
        e_out = _complex_gaussian(rng, sc.kappa * np.diag(np.diag(X[slot]).real), n)
        y = np.sqrt(r[slot]) * ((x + e_out) @ sc.h[slot].T)
        measured_p = np.mean(np.abs(y) ** 2, axis=0)
        slope = (model.harvest_function(sc.harvester, sc.eta, p_in[slot] + h)
                 - model.harvest_function(sc.harvester, sc.eta, p_in[slot] - h)) / (2 * h)
        tol = MC_STANDARD_ERRORS * slope * p_in[slot] / np.sqrt(n) + 1e-15
        error = np.abs(model.harvest_function(sc.harvester, sc.eta, measured_p)
                       - expected[slot])
        assert np.all(error <= tol), (slot, error, tol)


def test_logistic_function_shape():
    hv = Harvester.from_value(BOSHKOVSKA_LOGISTIC)
    p = np.array([0.0, 1e-4, 0.014, 0.05, 1.0, 1e6, -1e6])
    phi = model.harvest_function(hv, 0.6, p)
    assert phi[0] == pytest.approx(0.0, abs=1e-18)
    assert np.all(np.diff(phi[:4]) > 0) and np.all(phi[:4] < hv.p_sat)
    assert np.all(phi <= hv.p_sat) and phi[5] == pytest.approx(hv.p_sat, rel=1e-12)
    # the closed form with exp, far from overflow
    omega = 1 / (1 + np.exp(hv.a * hv.b))
    by_hand = (hv.p_sat / (1 + np.exp(-hv.a * (p[:5] - hv.b))) - hv.p_sat * omega) / (1 - omega)
    np.testing.assert_allclose(phi[:5], by_hand, rtol=1e-12, atol=1e-18)
    linear = Harvester.from_value(None)
    np.testing.assert_array_equal(model.harvest_function(linear, 0.6, p), 0.6 * p)


def test_half_duplex_upload_slot_equals_a_full_duplex_slot_without_beam(paper_scenario, rng):
    """alpha[n] = 0 (upload only) gives the SINR and bits of a full-duplex slot with X = 0."""
    sc = paper_scenario
    q, P, X = _random_decision(sc, rng)
    silent = np.zeros_like(X)
    hd = evaluate(sc, q, P, X, alpha=np.zeros(sc.N))
    fd = evaluate(sc, q, P, silent)
    np.testing.assert_array_equal(hd.sinr, fd.sinr)
    np.testing.assert_array_equal(hd.bits, fd.bits)
    np.testing.assert_array_equal(hd.spent, fd.spent)
    assert hd.wpt_energy == fd.wpt_energy == 0.0 and np.all(hd.harvested == 0.0)


def test_half_duplex_evaluation_by_hand(paper_scenario, rng):
    sc = paper_scenario
    q, P, X, alpha = _random_decision(sc, rng, alpha=True)
    rep = evaluate(sc, q, P, X, alpha=alpha)
    dt = sc.slot_time
    full = evaluate(sc, q, P, X)  # its harvest/propulsion pieces, per slot
    np.testing.assert_allclose(rep.harvested, alpha[:, None] * full.harvested, rtol=1e-13)
    np.testing.assert_allclose(rep.spent, (1 - alpha)[:, None] * dt * P, rtol=1e-13)
    np.testing.assert_allclose(rep.wpt_energy, dt * np.sum(alpha * full.wpt_power),
                               rtol=1e-13)
    rate = np.log2(1 + model.half_duplex_sinr(sc, q, P))
    np.testing.assert_allclose(rep.bits, dt * sc.B * np.sum((1 - alpha)[:, None] * rate, 0),
                               rtol=1e-13)
    assert rep.propulsion_energy == full.propulsion_energy
    assert rep.violations["fractions"] == 0.0
    # the P_max cap binds only where the slot has a WPT part
    big = X.copy()
    big[0] *= 10 * sc.p_max / np.real(np.trace(big[0]))
    alpha0 = alpha.copy()
    alpha0[0] = 0.0
    assert evaluate(sc, q, P, big, alpha=alpha0).violations["p_max"] == 0.0
    assert evaluate(sc, q, P, big, alpha=alpha).violations["p_max"] > 1.0
    assert evaluate(sc, q, P, X, alpha=alpha + 0.5).violations["fractions"] > 0.4
    with pytest.raises(ValueError, match="alpha"):
        evaluate(sc, q, P, X, alpha=np.zeros(sc.N + 1))


@pytest.mark.parametrize("harvester", ["linear", "logistic"])
def test_half_duplex_decode_keeps_the_upload_energy_of_a_slot_without_beam(harvester, rng):
    """A slot with uploads but no beam (alpha undetermined in the WPT sense) decodes to a
    decision with the same upload energy (14b), never more: the logistic (direct) form once
    reported alpha = 0 there with P unchanged, so the evaluator saw (1 - alpha) dt P grow and
    rejected IPOPT's optimum (joint-hd, logistic, N = 64, seed 0: 0.35 J short)."""
    sc = Scenario.generate(100, harvester=BOSHKOVSKA_LOGISTIC if harvester == "logistic"
                           else None)
    q, P, X, alpha = _random_decision(sc, rng, alpha=True)
    X[2], alpha[2] = 0.0, 0.999  # no beam, a short upload part at high power
    nlp = get_solver(paper_key(sc.K, sc.M, sc.N, False, design="half-duplex", harvester=harvester))
    d = nlp.decision(sc, nlp.encode(sc, q, P, X, fractions=slot_fractions(sc.N, alpha),
                                    source="half-duplex"))
    before, after = evaluate(sc, q, P, X, alpha=alpha), evaluate(sc, **d)
    np.testing.assert_allclose(after.spent, before.spent, rtol=REL_TOL_EXPRESSIONS)
    assert np.all(after.bits >= before.bits * (1 - REL_TOL_EXPRESSIONS))
    assert after.max_violation <= before.max_violation + FEAS_TOL


def test_hybrid_slot_model_contains_full_and_half_duplex(paper_scenario, rng):
    """Fractions (0, 1, 0) are the paper's full duplex and (alpha, 0, 1 - alpha) half
    duplex: the one evaluator gives the same numbers, bit for bit."""
    sc = paper_scenario
    q, P, X, alpha = _random_decision(sc, rng, alpha=True)
    fd, fd_as = evaluate(sc, q, P, X), evaluate(sc, q, P, X, fractions=np.tile([0, 1, 0],
                                                                             (sc.N, 1)))
    hd = evaluate(sc, q, P, X, alpha=alpha)
    hd_as = evaluate(sc, q, P, X, fractions=np.column_stack([alpha, np.zeros(sc.N),
                                                            1 - alpha]))
    for a, b in ((fd, fd_as), (hd, hd_as)):
        assert a.energy == b.energy and a.wpt_energy == b.wpt_energy
        np.testing.assert_array_equal(a.bits, b.bits)
        np.testing.assert_array_equal(a.stored_energy, b.stored_energy)
        assert {k: v for k, v in a.violations.items() if k != "fractions"} == {
            k: v for k, v in b.violations.items() if k != "fractions"}
    assert fd.design.name == "full-duplex" and hd.design.name == "half-duplex"
    assert fd_as.design.name == hd_as.design.name == "hybrid"


def test_hybrid_evaluation_by_hand(paper_scenario, rng):
    """Bits a_s log2(1 + SINR (9)) + a_u log2(1 + SINR of the silent UAV); harvest while the
    beam is on (a_w + a_s); uploads in a_s + a_u; the fractions must lie on the simplex."""
    sc = paper_scenario
    q, P, X = _random_decision(sc, rng)
    F = _random_fractions(sc, rng)
    rep = evaluate(sc, q, P, X, fractions=F)
    full = evaluate(sc, q, P, X)
    dt = sc.slot_time
    rate = (F[:, 1:2] * np.log2(1 + model.sinr(sc, q, P, X))
            + F[:, 2:3] * np.log2(1 + model.half_duplex_sinr(sc, q, P)))
    np.testing.assert_allclose(rep.bits, dt * sc.B * rate.sum(0), rtol=1e-13)
    np.testing.assert_allclose(rep.harvested, (F[:, 0] + F[:, 1])[:, None] * full.harvested,
                               rtol=1e-13)
    np.testing.assert_allclose(rep.spent, (F[:, 1] + F[:, 2])[:, None] * dt * P, rtol=1e-13)
    np.testing.assert_allclose(rep.wpt_energy, dt * np.sum((F[:, 0] + F[:, 1])
                                                           * full.wpt_power), rtol=1e-13)
    assert rep.violations["fractions"] <= 1e-15
    off = F.copy()
    off[3] = [0.5, 0.5, 0.5]
    assert evaluate(sc, q, P, X, fractions=off).violations["fractions"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="not both"):
        evaluate(sc, q, P, X, alpha=F[:, 0], fractions=F)


def test_initial_energy_of_the_evaluator(paper_scenario, rng):
    """Energy held before slot 1 shifts the stored energy of (14b) and nothing else."""
    sc = paper_scenario
    q, P, X = _random_decision(sc, rng)
    E0 = rng.uniform(0, 1, sc.K)
    a, b = evaluate(sc, q, P, X), evaluate(sc, q, P, X, initial_energy=E0)
    np.testing.assert_allclose(b.stored_energy, a.stored_energy + E0, rtol=0, atol=1e-15)
    assert a.energy == b.energy


# --------------------------------------------------------------------------- builders
@pytest.mark.parametrize("design, harvester", [("full-duplex", "logistic"),
                                               ("half-duplex", "linear"),
                                               ("half-duplex", "logistic"),
                                               ("hybrid", "linear"), ("hybrid", "logistic")])
def test_casadi_expressions_equal_evaluator(design, harvester, rng):
    hv = BOSHKOVSKA_LOGISTIC if harvester == "logistic" else None
    for seed in (100, 101):
        sc = Scenario.generate(seed, harvester=hv)
        q, P, X, *alpha = _random_decision(sc, rng, alpha=design != "full-duplex")
        extra = {}
        if design == "half-duplex":
            extra = {"alpha": alpha[0]}
        elif design == "hybrid":
            extra = {"fractions": _random_fractions(sc, rng)}
        expr = casadi_expressions(sc, q, P, X, **extra)
        rep = evaluate(sc, q, P, X, **extra)
        np.testing.assert_allclose(expr["bits"], rep.bits, rtol=REL_TOL_EXPRESSIONS)
        np.testing.assert_allclose(expr["harvested"], rep.harvested, rtol=REL_TOL_EXPRESSIONS)
        assert expr["energy"] == pytest.approx(rep.energy, rel=REL_TOL_EXPRESSIONS)
        for name, residual in expr["lifting_residual"].items():
            assert np.max(np.abs(residual)) <= 1e-9, name


@pytest.mark.parametrize("design, harvester, factor, K, M", [
    ("full-duplex", "logistic", "full", 4, 4), ("half-duplex", "linear", "full", 4, 4),
    ("half-duplex", "logistic", "triangular", 4, 4), ("hybrid", "linear", "full", 4, 4),
    ("hybrid", "logistic", "triangular", 3, 4),
    # M >= STRUCTURED_MIN_M: the forms from H_u, h and coefficients (joint/forms.py)
    ("full-duplex", "linear", "triangular", 3, 8), ("full-duplex", "logistic", "rank1", 3, 8),
    ("half-duplex", "linear", "full", 3, 8), ("hybrid", "linear", "triangular", 3, 8)])
def test_custom_derivatives_match_casadi_ad(design, harvester, factor, K, M):
    hv = BOSHKOVSKA_LOGISTIC if harvester == "logistic" else None
    scenario = Scenario.generate(3, K=K, M=M, N=4, harvester=hv)
    rng = np.random.default_rng(7)
    for fixed in (False, True):
        nlp = JointNLP(paper_key(K, M, 4, fixed_trajectory=fixed, factor=factor,
                       design=design, harvester=harvester))
        x = rng.uniform(0.1, 0.9, nlp.layout.nx)
        p = nlp.parameters(scenario, rng.uniform(-1, 1, (4, 2)) if fixed else None)
        lam_f, lam_g = 0.7, rng.normal(size=nlp.layout.ng)
        sym = nlp.nlp
        jac_ref = ca.Function("j", [sym.x, sym.p], [ca.jacobian(sym.g, sym.x)])(x, p)
        lagrangian = lam_f * sym.f + ca.dot(ca.MX(lam_g), sym.g)
        hess_ref = ca.Function("h", [sym.x, sym.p],
                               [ca.triu(ca.hessian(lagrangian, sym.x)[0])])(x, p)
        np.testing.assert_allclose(np.array(ca.densify(nlp._jac_g(x, p)[1])),
                                   np.array(ca.densify(jac_ref)),
                                   rtol=REL_TOL_EXPRESSIONS, atol=ABS_TOL_DERIVATIVE)
        np.testing.assert_allclose(np.array(ca.densify(nlp._hess_lag(x, p, lam_f, lam_g))),
                                   np.array(ca.densify(hess_ref)),
                                   rtol=REL_TOL_EXPRESSIONS, atol=ABS_TOL_DERIVATIVE)


def test_a_solver_refuses_a_scenario_of_another_harvester(paper_scenario, logistic):
    with pytest.raises(ValueError, match="harvester"):
        JointNLP(paper_key(4, 4, 8)).parameters(logistic)
    with pytest.raises(ValueError, match="harvester"):
        JointNLP(paper_key(4, 4, 8, harvester="logistic")).parameters(paper_scenario)


# --------------------------------------------------------------------------- solvers
@pytest.fixture(scope="module")
def paper_hd():
    return solve_joint_hd(Scenario.generate(0))


def test_joint_hd_solution(paper_hd, tmp_path):
    sol = paper_hd
    sc = sol.scenario
    assert sol.method == "joint-hd" and sol.status == "success"
    assert sol.alpha.shape == (sc.N,) and np.all((sol.alpha >= 0) & (sol.alpha <= 1))
    rep = evaluate(sc, sol.q, sol.P, sol.X, alpha=sol.alpha)
    assert rep.max_violation <= FEAS_TOL and np.all(rep.bits >= sc.R * (1 - FEAS_TOL))
    assert sol.energy == rep.energy
    path = tmp_path / "hd.json"
    save_solution(sol, path)
    assert len(json.loads(path.read_text())["alpha"]) == sc.N
    loaded = load_solution(path)
    np.testing.assert_array_equal(loaded.alpha, sol.alpha)
    assert loaded.status == "success" and loaded.energy == sol.energy
    warm = solve_joint_hd(sc, warm_start=loaded)
    assert warm.status == "success" and warm.iterations < sol.iterations
    assert warm.energy == pytest.approx(sol.energy, rel=REL_TOL_OPTIMUM)


def test_joint_hd_fixed_trajectory_is_not_better_than_the_joint_hd(paper_hd):
    fixed = METHODS["joint-hd"].solve_fixed(paper_hd.scenario, paper_hd.q, None)
    assert fixed.status == "success" and fixed.alpha is not None
    assert fixed.energy == pytest.approx(paper_hd.energy, rel=1e-6)
    line = METHODS["joint-hd"].solve_fixed(
        paper_hd.scenario, np.column_stack([np.linspace(-0.8, 0.8, 8), np.zeros(8)]), None)
    assert line.ok and line.energy >= paper_hd.energy * (1 - REL_TOL_OPTIMUM)


@pytest.mark.parametrize("method", ["joint", "joint-hd"])
def test_logistic_scenario_solves_with_starts(logistic, method):
    single = METHODS[method].run(logistic)
    assert single.ok and single.max_violation <= FEAS_TOL
    multi = METHODS[method].run(logistic, {"starts": 2, "seed": 1})
    assert multi.ok and multi.info["starts"] == 2
    assert multi.energy <= single.energy


#: Steepness of a logistic harvester at which the default start sits on Phi's flat foot
#: (a b = 14 with b = 0.014 W): seed 0 failed from the default and fixed-stage starts.
STEEP_A = 1000.0


@pytest.mark.slow
def test_steep_logistic_harvester_solves_from_the_turning_point_start():
    scenario = Scenario.generate(0, harvester={**BOSHKOVSKA_LOGISTIC, "a": STEEP_A})
    sol = solve_joint(scenario)
    assert sol.status == "success", sol.summary()
    assert sol.info["start_strategy"] == "turning point"
    assert evaluate(scenario, sol.q, sol.P, sol.X).feasible(FEAS_TOL)
    # the paper's Boshkovska harvester keeps its default start
    assert solve_joint(Scenario.generate(0, harvester=BOSHKOVSKA_LOGISTIC)).info[
        "start_strategy"] == "direct"


def test_sca_refuses_the_logistic_harvester(logistic):
    with pytest.raises(ValueError, match="logistic"):
        solve_sca(logistic)
    with pytest.raises(ValueError, match="logistic"):
        METHODS["sca-conservative"].run(logistic)


#: The record was made on another CPU (Intel Xeon); BLAS round-off differs between machines
#: (measured at most 1e-15 relative on an AMD EPYC machine), so "unchanged" is to round-off.
ROUNDOFF_REL = 1e-13


@pytest.mark.slow
def test_linear_harvester_results_unchanged():
    """The recorded energies of main before the variants (benchmarks/reference_energies.json)
    are reproduced by the joint NLP and the benchmarks to round-off."""
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "reference_energies.json")
    with open(path, encoding="utf-8") as fh:
        reference = json.load(fh)["energies"]
    for seed in range(10):
        sc = Scenario.generate(seed)
        assert solve_joint(sc).energy == pytest.approx(reference["joint"][str(seed)],
                                                       rel=ROUNDOFF_REL)
    sc = Scenario.generate(0)
    for name in ("benchmark1", "benchmark2"):
        assert METHODS[name].run(sc).energy == pytest.approx(reference[name]["0"],
                                                             rel=ROUNDOFF_REL)


# --------------------------------------------------------------------------- bounds
def test_logistic_harvest_caps_the_certified_bound(logistic):
    """Per slot a device harvests at most p_sat T/N: a demand beyond what that energy can
    upload is certified infeasible for every P_max; the linear model never is."""
    lin = Scenario.generate(0)
    assert np.all(certified_bits_upper(logistic) <= certified_bits_upper(lin))
    cap = certified_bits_upper(logistic, unlimited_power=True)
    assert np.all(np.isfinite(cap))
    assert np.all(np.isinf(certified_bits_upper(lin, unlimited_power=True)))
    demand = logistic.replace(R=np.full(logistic.K, 1.5 * float(np.max(cap))))
    assert certified_infeasible(demand)
    # even the largest accepted P_max is proved infeasible: no accepted value suffices
    assert certified_lower_bound(demand, "p_max") == (SCALAR_RANGES["p_max"][1], True)
    for method in ("joint", "joint-hd"):
        sol = METHODS[method].run(demand)
        assert sol.status == "infeasible" and sol.iterations == 0


def test_certified_bound_holds_for_half_duplex_solutions(paper_hd, logistic):
    """The bound is an upper bound on the bits of every feasible half-duplex point."""
    for sol in (paper_hd, solve_joint_hd(logistic)):
        assert sol.ok
        assert np.all(sol.report.bits <= certified_bits_upper(sol.scenario))


@pytest.mark.slow
def test_half_duplex_failure_is_diagnosed_with_the_half_duplex_solver():
    """The reachable fraction of a failed half-duplex result is verified with joint-hd, and
    counts only the upload parts of the slots (seed 1, logistic: no HD point found)."""
    from casadi_uav.diagnosis import explain_failure

    sc = Scenario.generate(1, harvester=BOSHKOVSKA_LOGISTIC)
    hd = METHODS["joint-hd"].run(sc)
    assert hd.status == "failed" and not hd.info["infeasibility_certified"]
    explained = explain_failure(hd, search=False, budget_solves=4)
    d = explained.info["diagnosis"]
    assert 0.5 <= d["achievable_fraction"] < 1.0
    assert explained.status == "failed"
    point = [a for a in d["attempts"] if a["feasible"]][-1]
    reduced = sc.replace(R=point["value"] * sc.R)
    assert METHODS["joint-hd"].run(reduced).ok


def test_half_duplex_does_not_depend_on_beta():
    """The receiver distortion beta enters only the self-interference of (9), which the
    half-duplex design does not have: the duplex study solves it once per kappa."""
    a = solve_joint_hd(Scenario.generate(2, beta=1e-5))
    b = solve_joint_hd(Scenario.generate(2, beta=0.1))
    assert a.energy == b.energy and a.iterations == b.iterations
    np.testing.assert_array_equal(a.alpha, b.alpha)


@pytest.mark.slow
def test_duplex_study_quick_and_resume(tmp_path):
    from casadi_uav.duplex import QUICK, duplex_study, pays_threshold

    kwargs = dict(betas=QUICK["betas"], kappas=QUICK["kappas"], overrides=QUICK["overrides"],
                  parallel=False, progress=False)
    study = duplex_study(QUICK["seeds"], tmp_path, **kwargs)
    assert len(study.summary) == 2 * len(QUICK["betas"])
    for r in study.summary:
        assert r["n_both"] <= min(r["n_design"], r["n_baseline"]) <= r["n_draws"] == len(
            QUICK["seeds"])
    for r in study.rows:  # the ratio is that of two evaluator-verified energies
        if np.isfinite(r["ratio_joint"]):
            assert r["ratio_joint"] == r["energy_joint"] / r["energy_joint-hd"]
    again = duplex_study(QUICK["seeds"], tmp_path, **kwargs)  # read back, not solved again
    assert again.summary == study.summary
    assert pays_threshold([1e-5, 1e-3, 1e-1], [0.9, 0.99, 1.2]) == {
        "beta_pays": 1e-3, "pays_everywhere": False,
        "beta_cross": pytest.approx(10 ** (-3 + 2 * 0.01 / 0.21))}
    assert pays_threshold([1e-5, 1e-1], [1.1, 1.2])["beta_pays"] is None
