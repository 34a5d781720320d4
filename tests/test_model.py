"""Tests of the physical model and the evaluator (casadi_uav.model), eqs. (1)-(14)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from problems import FEASIBLE_CHARGE_FRACTION

from casadi_uav import Scenario, evaluate, model
from casadi_uav.model import VIOLATION_UNITS

#: |z_k h_j - delta_kj| per unit condition number of H[n] (double precision round-off).
ZF_TOL_PER_COND = 1e-13
#: Relative tolerance of exact identities (invariances, closed forms) computed two ways.
REL_TOL_IDENTITY = 1e-10
#: Absolute tolerance of a planted violation's magnitude, in that violation's units.
ABS_TOL_VIOLATION = 1e-9
#: Relative tolerance of energies computed by hand vs by evaluate().
REL_TOL_ENERGY = 1e-12
#: Monte Carlo sample size of the SINR / harvested-power simulations.
MC_SAMPLES = 200_000
#: Monte Carlo tolerance in standard errors (5 SE: a false alarm has probability ~6e-7).
MC_STANDARD_ERRORS = 5.0
#: SINR targeted by the Monte Carlo operating point (signal power = interference + noise).
MC_TARGET_SINR = 1.0
#: WPT power of the Monte Carlo operating point, W.
MC_WPT_POWER = 5.0

#: Measured on the paper scenario (see test_approximation_6_error): max relative SINR
#: overstatement of (9) with E_in from (6) vs the exact (5) is 0.0581 (min 0.0056); bits
#: 1.52 % of R_k; relative Frobenius error of diag E_in 0.0932.
#: Bounds = measured + ~10 % margin (the inputs are deterministic; the margin only absorbs
#: BLAS/LAPACK round-off differences between machines, which are ~1e-12, and small model
#: refactors that do not change the physics).
APPROX6_MAX_SINR_REL_ERROR = 0.064
APPROX6_MIN_SINR_REL_ERROR = 0.01
APPROX6_MAX_BITS_REL_ERROR = 0.017
APPROX6_MAX_EIN_FROB_REL_ERROR = 0.103


def _random_psd(rng: np.random.Generator, n_slots: int, m: int, trace: float) -> np.ndarray:
    """Random full-rank Hermitian PSD matrices (n_slots, m, m) with the given trace, W."""
    A = rng.standard_normal((n_slots, m, m)) + 1j * rng.standard_normal((n_slots, m, m))
    X = A @ np.conj(np.swapaxes(A, 1, 2))
    return trace * X / np.real(np.einsum("nii->n", X))[:, None, None]


def _complex_gaussian(rng: np.random.Generator, cov: np.ndarray, n: int) -> np.ndarray:
    """n samples (rows) of CN(0, cov) for a Hermitian PSD cov (m, m), possibly singular."""
    lam, V = np.linalg.eigh(cov)
    factor = V * np.sqrt(np.maximum(lam, 0.0))
    m = cov.shape[0]
    g = (rng.standard_normal((n, m)) + 1j * rng.standard_normal((n, m))) / np.sqrt(2.0)
    return g @ factor.T


def _hover_points(scenario: Scenario) -> np.ndarray:
    return np.column_stack([np.linspace(-0.75, 0.75, scenario.N), np.zeros(scenario.N)])


# --------------------------------------------------------------------------- zero forcing (7)
@pytest.mark.parametrize("seed, K, M", [(0, 4, 4), (3, 2, 4), (5, 3, 6), (7, 1, 2)])
def test_zero_forcing_is_left_inverse(seed, K, M):
    """z_k[n] h_j[n] = delta_kj for every slot, eq. (7)."""
    scenario = Scenario.generate(seed, K=K, M=M)
    Z = model.zero_forcing(scenario.h)
    H = np.swapaxes(scenario.h, 1, 2)  # (N, M, K), columns h_k
    product = Z @ H
    cond = np.linalg.cond(H)
    err = np.max(np.abs(product - np.eye(K)), axis=(1, 2))
    assert np.all(err <= ZF_TOL_PER_COND * cond)
    # The SINR numerator of (9) is P r under ZF: gain |z_k h_k|^2 = 1.
    gain = np.abs(np.einsum("nkm,nkm->nk", Z, scenario.h)) ** 2
    np.testing.assert_allclose(gain, 1.0, rtol=ZF_TOL_PER_COND * np.max(cond))


# --------------------------------------------------------------------------- invariances
def _sinr_and_harvest(scenario, q, P, X):
    return model.sinr(scenario, q, P, X), model.harvested_power(scenario, q, X)


@pytest.fixture
def random_point(paper_scenario, rng):
    q = rng.uniform(-1.0, 1.0, size=(paper_scenario.N, 2))
    P = rng.uniform(0.01, 0.2, size=(paper_scenario.N, paper_scenario.K))
    X = _random_psd(rng, paper_scenario.N, paper_scenario.M, trace=3.0)
    return q, P, X


def test_common_device_phase_invariance(paper_scenario, random_point, rng):
    """h_k -> e^{j phi_k} h_k (any phase per device and slot): SINR (9) and P_hp (11) unchanged.

    Z rows pick up e^{-j phi_k}; every term of (9) is |.|^2 or z (.) z^H, and h^T W conj(h)
    is a Hermitian form in h.
    """
    q, P, X = random_point
    phases = np.exp(1j * rng.uniform(0, 2 * np.pi, size=(paper_scenario.N, paper_scenario.K)))
    rotated = paper_scenario.replace(h=paper_scenario.h * phases[:, :, None])
    base = _sinr_and_harvest(paper_scenario, q, P, X)
    new = _sinr_and_harvest(rotated, q, P, X)
    for a, b in zip(base, new, strict=True):
        np.testing.assert_allclose(b, a, rtol=REL_TOL_IDENTITY)


def test_self_interference_phase_invariance(paper_scenario, random_point, rng):
    """H_u -> e^{j psi} H_u (per slot): SINR (9) unchanged (H_u only enters as H_u (.) H_u^H)."""
    q, P, X = random_point
    psi = np.exp(1j * rng.uniform(0, 2 * np.pi, size=paper_scenario.N))
    rotated = paper_scenario.replace(H_si=paper_scenario.H_si * psi[:, None, None])
    np.testing.assert_allclose(model.sinr(rotated, q, P, X), model.sinr(paper_scenario, q, P, X),
                               rtol=REL_TOL_IDENTITY)


def test_antenna_phase_invariance_needs_rotated_X(paper_scenario, random_point, rng):
    """Per-antenna phases D = diag(e^{j theta_m}): h -> D h, H_u -> D H_u D, X -> D^* X D.

    (Re-labelling each antenna's phase reference; x -> D^* x keeps h^T x.) diag(X) is invariant
    under a diagonal unitary, so (4), (6), (9) and (11) are unchanged. Without rotating X the
    harvested power changes for a non-diagonal X, which this test also checks (it could fail).
    """
    q, P, X = random_point
    N, M = paper_scenario.N, paper_scenario.M
    d = np.exp(1j * rng.uniform(0, 2 * np.pi, size=(N, M)))
    rotated = paper_scenario.replace(h=paper_scenario.h * d[:, None, :],
                                     H_si=d[:, :, None] * paper_scenario.H_si * d[:, None, :])
    X_rot = np.conj(d)[:, :, None] * X * d[:, None, :]
    base = _sinr_and_harvest(paper_scenario, q, P, X)
    new = _sinr_and_harvest(rotated, q, P, X_rot)
    for a, b in zip(base, new, strict=True):
        np.testing.assert_allclose(b, a, rtol=REL_TOL_IDENTITY)
    unrotated = model.harvested_power(rotated, q, X)
    assert np.max(np.abs(unrotated - base[1]) / base[1]) > 1e3 * REL_TOL_IDENTITY


def test_complex_conjugation_invariance(paper_scenario, random_point):
    """h -> conj(h), H_u -> conj(H_u), X -> conj(X): SINR (9) and P_hp (11) are real, unchanged."""
    q, P, X = random_point
    mirrored = paper_scenario.replace(h=np.conj(paper_scenario.h),
                                      H_si=np.conj(paper_scenario.H_si))
    base = _sinr_and_harvest(paper_scenario, q, P, X)
    new = _sinr_and_harvest(mirrored, q, P, np.conj(X))
    for a, b in zip(base, new, strict=True):
        np.testing.assert_allclose(b, a, rtol=REL_TOL_IDENTITY)


# --------------------------------------------------------------------------- closed forms
def test_path_gain_eq1_by_hand(paper_scenario):
    """r_k[n] = 1 / (L^2 + ||q[n] - q_k||^2), eq. (1), for one point written out."""
    q = _hover_points(paper_scenario)
    r = model.path_gain(paper_scenario, q)
    dx, dy = q[2] - paper_scenario.devices[1]
    assert r[2, 1] == pytest.approx(1.0 / (2.0**2 + dx**2 + dy**2), rel=REL_TOL_ENERGY)


def test_sinr_with_no_beam_is_snr(paper_scenario, rng):
    """X = 0: SINR (9) = P r / (sigma^2 ||z_k||^2) (no SI, no distortion)."""
    q = _hover_points(paper_scenario)
    P = rng.uniform(0.01, 0.1, size=(paper_scenario.N, paper_scenario.K))
    X = np.zeros((paper_scenario.N, paper_scenario.M, paper_scenario.M))
    Z = model.zero_forcing(paper_scenario.h)
    expected = P * model.path_gain(paper_scenario, q) / (
        paper_scenario.sigma2 * np.sum(np.abs(Z) ** 2, axis=-1))
    np.testing.assert_allclose(model.sinr(paper_scenario, q, P, X), expected,
                               rtol=REL_TOL_IDENTITY)


def test_harvested_power_isotropic_beam(paper_scenario):
    """X = p I: P_hp (11) = eta r (1 + kappa) p ||h_k||^2."""
    q = _hover_points(paper_scenario)
    p = 0.7
    X = np.broadcast_to(p * np.eye(paper_scenario.M), (paper_scenario.N, 4, 4))
    expected = (paper_scenario.eta * model.path_gain(paper_scenario, q)
                * (1 + paper_scenario.kappa) * p * np.sum(np.abs(paper_scenario.h) ** 2, -1))
    np.testing.assert_allclose(model.harvested_power(paper_scenario, q, X), expected,
                               rtol=REL_TOL_IDENTITY)


# --------------------------------------------------------------------------- Monte Carlo (2)
def _mc_operating_point(scenario, rng):
    """Random full-rank X[n] with P_wpt = MC_WPT_POWER, and P giving SINR = MC_TARGET_SINR."""
    q = _hover_points(scenario)
    X = _random_psd(rng, scenario.N, scenario.M, MC_WPT_POWER / (1.0 + scenario.kappa))
    denominator = model._interference_plus_noise(scenario, X)
    P = MC_TARGET_SINR * denominator / model.path_gain(scenario, q)
    return q, P, X


@pytest.mark.slow
def test_sinr_eq9_matches_monte_carlo_of_received_signal_eq2(paper_scenario, rng):
    """Simulate y[n] of (2), cancel H_u x, apply z_k (8); powers match (9) in every slot.

    s_k QPSK (|s_k| = 1), v ~ CN(0, sigma^2 I), x ~ CN(0, X), e_out ~ CN(0, kappa diag X) (4),
    e_in ~ CN(0, beta diag(H_u W H_u^H)) (the approximation after (9)). The signal amplitude
    is estimated as a = mean(z_k y conj(s_k)), so leakage of the other devices (imperfect ZF)
    shows up in the residual z_k y - a s_k, whose mean power must equal the denominator of (9).
    Standard errors with n samples: residual power (exponential) 1/sqrt(n) relative; signal
    power |a|^2 sqrt(2 / (n SINR)) relative.
    """
    sc = paper_scenario
    q, P, X = _mc_operating_point(sc, rng)
    r = model.path_gain(sc, q)
    Z = model.zero_forcing(sc.h)
    numerator = P * r  # |z_k h_k|^2 = 1
    denominator = model._interference_plus_noise(sc, X)
    np.testing.assert_allclose(numerator / denominator, model.sinr(sc, q, P, X),
                               rtol=REL_TOL_IDENTITY)
    n = MC_SAMPLES
    tol_noise = MC_STANDARD_ERRORS / np.sqrt(n)
    tol_signal = MC_STANDARD_ERRORS * np.sqrt(2.0 / (n * MC_TARGET_SINR))
    qpsk = np.exp(1j * np.pi / 4 * (2 * np.arange(4) + 1))
    for slot in range(sc.N):
        Hu = sc.H_si[slot]
        W = X[slot] + sc.kappa * np.diag(np.diag(X[slot]))
        symbols = rng.choice(qpsk, size=(n, sc.K))
        x = _complex_gaussian(rng, X[slot], n)
        e_out = _complex_gaussian(rng, sc.kappa * np.diag(np.diag(X[slot]).real), n)
        v = _complex_gaussian(rng, sc.sigma2 * np.eye(sc.M), n)
        e_in_cov = sc.beta * np.diag(np.diag(Hu @ W @ Hu.conj().T).real)
        e_in = _complex_gaussian(rng, e_in_cov, n)
        amplitudes = np.sqrt(P[slot] * r[slot])  # (K,)
        y = (symbols * amplitudes) @ sc.h[slot] + (x + e_out) @ Hu.T + v + e_in  # (2)
        y_cancelled = y - x @ Hu.T  # digital SI cancellation (subtract H_u x)
        out = y_cancelled @ Z[slot].T  # (n, K): z_k y, eq. (8)
        a = np.mean(out * np.conj(symbols), axis=0)
        residual = out - a * symbols
        signal_power = np.abs(a) ** 2
        noise_power = np.mean(np.abs(residual) ** 2, axis=0)
        np.testing.assert_allclose(signal_power, numerator[slot], rtol=tol_signal)
        np.testing.assert_allclose(noise_power, denominator[slot], rtol=tol_noise)


def test_harvested_power_eq11_matches_monte_carlo_eq10(paper_scenario, rng):
    """Simulate y_k = sqrt(r) h_k^T (x + e_out) of (10); eta E|y_k|^2 = P_hp,k of (11).

    |y_k|^2 is exponential, so the relative standard error of its mean is 1/sqrt(n).
    """
    sc = paper_scenario
    q, _, X = _mc_operating_point(sc, rng)
    r = model.path_gain(sc, q)
    expected = model.harvested_power(sc, q, X)
    n = MC_SAMPLES
    tol = MC_STANDARD_ERRORS / np.sqrt(n)
    for slot in range(sc.N):
        x = _complex_gaussian(rng, X[slot], n)
        e_out = _complex_gaussian(rng, sc.kappa * np.diag(np.diag(X[slot]).real), n)
        y = np.sqrt(r[slot]) * ((x + e_out) @ sc.h[slot].T)  # (n, K): h_k^T w
        measured = sc.eta * np.mean(np.abs(y) ** 2, axis=0)
        np.testing.assert_allclose(measured, expected[slot], rtol=tol)


# --------------------------------------------------------------------------- approximation (6)
def test_approximation_6_error(paper_scenario):
    """How far (6) is from the exact covariance (5) at a typical operating point.

    Operating point: hover points on y = 0 (x from -0.75 to 0.75 m), X[n] = p I with
    P_wpt = P_max / 2 in every slot (simultaneous charging and upload), and P_k[n] chosen so
    that every SINR (9) equals the uniform-rate target 2^(R/(T B)) - 1 = 0.344 (the
    initialisation of Sec. IV-C). E_in exact = beta diag(sum_j P_j r_j h_j h_j^H + sigma^2 I +
    H_u W H_u^H) per (3), (5); (6) keeps only the last term.

    Measured (seed 0): relative Frobenius error of diag E_in up to 0.0932; (9) overstates the
    SINR by 0.56 % to 5.81 % (never understates: the omitted terms are PSD) and the bits of
    (14a) by up to 1.52 % of R_k. So a point that meets (14a) with the approximation can miss it by
    ~1.5 % under the exact model. With X = 0 (pure upload slots) (6) gives E_in = 0 and the
    relative error of E_in is 100 %; the SINR error there is of the same few-% size.
    """
    sc = paper_scenario
    q = _hover_points(sc)
    p = 0.5 * sc.p_max / ((1.0 + sc.kappa) * sc.M)
    X = np.broadcast_to(p * np.eye(sc.M, dtype=complex), (sc.N, sc.M, sc.M)).copy()
    r = model.path_gain(sc, q)
    target = 2.0 ** (sc.R / (sc.T * sc.B)) - 1.0
    P = target * model._interference_plus_noise(sc, X) / r
    sinr_approx = model.sinr(sc, q, P, X)
    np.testing.assert_allclose(sinr_approx, np.broadcast_to(target, sinr_approx.shape),
                               rtol=REL_TOL_IDENTITY)

    Hu, Z = sc.H_si, model.zero_forcing(sc.h)
    W = model.distorted_covariance(sc, X)
    HWH = Hu @ W @ np.conj(np.swapaxes(Hu, 1, 2))
    received = np.einsum("nk,nkm,nkl->nml", P * r, sc.h, np.conj(sc.h))  # sum P r h h^H
    u_cov_exact = received + sc.sigma2 * np.eye(sc.M) + HWH  # eq. (5)
    e_in_exact = sc.beta * np.einsum("nii->ni", u_cov_exact).real
    e_in_approx = sc.beta * np.einsum("nii->ni", HWH).real  # eq. (6)
    frob = np.linalg.norm(e_in_exact - e_in_approx, axis=1) / np.linalg.norm(e_in_exact, axis=1)
    e_out = sc.kappa * np.einsum("nii->ni", X).real[:, :, None] * np.eye(sc.M)
    C = (Hu @ e_out @ np.conj(np.swapaxes(Hu, 1, 2)) + sc.sigma2 * np.eye(sc.M)
         + e_in_exact[:, :, None] * np.eye(sc.M))
    sinr_exact = P * r / np.real(np.einsum("nkm,nml,nkl->nk", Z, C, np.conj(Z)))
    sinr_rel = (sinr_approx - sinr_exact) / sinr_exact
    bits = sc.slot_time * sc.B * np.sum(np.log2(1 + sinr_approx) - np.log2(1 + sinr_exact), 0)

    assert np.all(sinr_rel >= 0.0)
    assert np.max(frob) <= APPROX6_MAX_EIN_FROB_REL_ERROR
    assert APPROX6_MIN_SINR_REL_ERROR <= np.max(sinr_rel) <= APPROX6_MAX_SINR_REL_ERROR
    assert np.max(bits / sc.R) <= APPROX6_MAX_BITS_REL_ERROR


# --------------------------------------------------------------------------- evaluate (14)
def test_evaluate_hand_feasible_point_has_zero_violations(paper_scenario, paper_feasible_point):
    """The hand-made point (charge in slot 1, upload later) is feasible: every entry is 0."""
    sc = paper_scenario
    q, P, X = paper_feasible_point
    report = evaluate(sc, q, P, X)
    # every constraint of (14) is reported; "fractions" belongs to designs that choose them
    # (and "durations", "mission_time", "battery" to given durations, free durations and a
    # battery)
    assert set(report.violations) == set(VIOLATION_UNITS) - {"fractions", "durations",
                                                             "mission_time", "battery"}
    assert all(value == 0.0 for value in report.violations.values()), report.violations
    assert report.feasible()
    # Objective (14) by hand: propulsion (12) over the N + 1 flights plus (T/N) P_wpt (13).
    full = np.vstack([[-1.0, -1.0], q, [1.0, -1.0]])
    lengths = np.hypot(np.diff(full[:, 0]), np.diff(full[:, 1]))
    propulsion = sc.tau * np.sum(lengths**2) / sc.t_move**2
    wpt = sc.slot_time * FEASIBLE_CHARGE_FRACTION * sc.p_max
    assert report.propulsion_energy == pytest.approx(propulsion, rel=REL_TOL_ENERGY)
    assert report.wpt_energy == pytest.approx(wpt, rel=REL_TOL_ENERGY)
    assert report.energy == pytest.approx(propulsion + wpt, rel=REL_TOL_ENERGY)
    # The devices keep half of the slot-1 energy, eq. (14b).
    np.testing.assert_allclose(report.stored_energy[-1], 0.5 * report.harvested[0],
                               rtol=REL_TOL_IDENTITY)
    assert np.all(report.bits >= sc.R)


def _only_violation(report, name, expected):
    assert report.violations[name] == pytest.approx(expected, abs=ABS_TOL_VIOLATION)
    others = {k: v for k, v in report.violations.items() if k != name}
    assert all(v == 0.0 for v in others.values()), others
    assert report.worst_constraint() == name
    assert not report.feasible()


def test_evaluate_finds_too_few_bits(paper_scenario, paper_feasible_point):
    """R_k twice the uploaded bits of device 2: violation (14a) = 0.5 (fraction of R_k)."""
    q, P, X = paper_feasible_point
    bits = evaluate(paper_scenario, q, P, X).bits
    R = paper_scenario.R.copy()
    R[2] = 2.0 * bits[2]
    _only_violation(evaluate(paper_scenario.replace(R=R), q, P, X), "bits", 0.5)


def test_evaluate_finds_energy_spent_before_harvested(paper_scenario, paper_feasible_point):
    """Charging moved to the last slot: devices upload in slots 1..N-1 with nothing stored.

    Violation (14b) = max_k (T/N) sum_{n<N} P_k[n], in J (the stored energy just before the
    charging slot); the total harvest still covers the total spend.
    """
    sc = paper_scenario
    q, P, X = paper_feasible_point
    X_late = np.zeros_like(X)
    X_late[-1] = X[0]
    P_early = np.zeros_like(P)
    P_early[:-1] = P[1:]
    expected = sc.slot_time * np.max(np.sum(P_early[:-1], axis=0))
    report = evaluate(sc, q, P_early, X_late)
    assert report.violations["energy_causality"] == pytest.approx(expected, abs=ABS_TOL_VIOLATION)
    assert report.violations["speed"] == report.violations["p_max"] == 0.0
    assert report.violations["X_psd"] == report.violations["P_nonnegative"] == 0.0


def test_evaluate_finds_overspending_in_last_slot(paper_scenario, paper_feasible_point):
    """Device 1 spends 2 J more than it stored, in the last slot: violation (14b) = 2 J."""
    sc = paper_scenario
    q, P, X = paper_feasible_point
    stored = evaluate(sc, q, P, X).stored_energy
    P[-1, 1] += (stored[-1, 1] + 2.0) / sc.slot_time
    _only_violation(evaluate(sc, q, P, X), "energy_causality", 2.0)


def test_evaluate_finds_too_fast(paper_scenario, paper_feasible_point):
    """Moving time t = 0.1 s: the longest flight (start (-1,-1) -> (-0.75, 0)) is too fast.

    Violation (14d) = ||(0.25, 1)|| / 0.1 - V_max, in m/s.
    """
    sc = paper_scenario.replace(t_move=0.1)
    q, P, X = paper_feasible_point
    expected = np.hypot(0.25, 1.0) / 0.1 - sc.v_max
    _only_violation(evaluate(sc, q, P, X), "speed", expected)


def test_evaluate_finds_over_p_max(paper_scenario, paper_feasible_point):
    """P_wpt[1] = P_max + 0.3 W (13): violation (14d) = 0.3 W."""
    sc = paper_scenario
    q, P, X = paper_feasible_point
    X[0] = (sc.p_max + 0.3) / ((1 + sc.kappa) * sc.M) * np.eye(sc.M)
    _only_violation(evaluate(sc, q, P, X), "p_max", 0.3)


def test_evaluate_finds_non_psd_X(paper_scenario, paper_feasible_point, rng):
    """X[3] = U diag(-0.02, 0.05, 0.01, 0) U^H in an upload slot: violation 0.02 W."""
    sc = paper_scenario
    q, P, X = paper_feasible_point
    U, _ = np.linalg.qr(rng.standard_normal((4, 4)) + 1j * rng.standard_normal((4, 4)))
    X[3] = U @ np.diag([-0.02, 0.05, 0.01, 0.0]) @ U.conj().T
    X[3] = 0.5 * (X[3] + X[3].conj().T)  # exactly Hermitian
    _only_violation(evaluate(sc, q, P, X), "X_psd", 0.02)


def test_evaluate_finds_non_hermitian_X(paper_scenario, paper_feasible_point):
    """X[1] = p I + A with A[0, 1] = 0.003 + 0.004j: max |X - X^H| = 0.005 W.

    The physics uses the Hermitian part p I + (A + A^H)/2, which stays PSD.
    """
    q, P, X = paper_feasible_point
    X[0, 0, 1] += 0.003 + 0.004j
    _only_violation(evaluate(paper_scenario, q, P, X), "X_hermitian", 0.005)


def test_evaluate_finds_negative_P(paper_scenario, paper_feasible_point):
    """P_2[4] = -0.25 W: violation 0.25 W."""
    q, P, X = paper_feasible_point
    P[3, 1] = -0.25
    report = evaluate(paper_scenario, q, P, X)
    assert report.violations["P_nonnegative"] == pytest.approx(0.25, abs=ABS_TOL_VIOLATION)
    assert report.worst_constraint() == "P_nonnegative"
    # A negative power sends nothing: SINR uses max(P, 0) = 0 in that slot.
    assert report.sinr[3, 1] == 0.0


def test_evaluate_rejects_bad_shapes_and_nan(paper_scenario, paper_feasible_point):
    q, P, X = paper_feasible_point
    with pytest.raises(ValueError, match="q has shape"):
        evaluate(paper_scenario, q[:-1], P, X)
    with pytest.raises(ValueError, match="P has shape"):
        evaluate(paper_scenario, q, P.T, X)
    X_nan = X.copy()
    X_nan[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match="X contains NaN"):
        evaluate(paper_scenario, q, P, X_nan)


def test_evaluate_grossly_non_psd_X_gives_finite_report(paper_scenario, paper_feasible_point):
    """X[4] = -0.3 I makes the denominator of (9) negative; bits must stay finite.

    (Bug fixed: log2(1 + SINR) of a negative SINR < -1 gave NaN bits, a NaN max_violation and
    "bits" as the worst constraint.) The SINR is clipped at 0 (no credit for that slot).
    """
    q, P, X = paper_feasible_point
    X[3] = -0.3 * np.eye(paper_scenario.M)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = evaluate(paper_scenario, q, P, X)
    assert np.all(np.isfinite(report.bits)) and np.isfinite(report.max_violation)
    assert np.all(report.sinr[3] == 0.0)
    assert report.violations["X_psd"] == pytest.approx(0.3, abs=ABS_TOL_VIOLATION)
    assert not report.feasible()


def test_report_treats_nan_violation_as_infinite(paper_scenario, paper_feasible_point):
    report = evaluate(paper_scenario, *paper_feasible_point)
    broken = dataclasses.replace(report, violations={**report.violations, "speed": np.nan})
    assert broken.max_violation == np.inf
    assert broken.worst_constraint() == "speed"
    assert not broken.feasible()
