"""Tests of casadi_uav.channel: the affine coefficients of (9), (11) against casadi_uav.model."""

from __future__ import annotations

import numpy as np
import pytest

from casadi_uav import Scenario, model
from casadi_uav.channel import channel_coefficients, real_embedding

#: Relative agreement of two implementations of the same formula (round-off only).
REL_TOL_AGREEMENT = 1e-12
#: Hermitian asymmetry / negative eigenvalue allowed, relative to the largest eigenvalue.
REL_TOL_PSD = 1e-12
#: Number of random decision points per scenario.
N_RANDOM_POINTS = 5
#: Relative error of |z_k h_k|^2 = 1 per unit condition number of H (round-off of (7)).
REL_TOL_ZF_PER_COND = 1e-13


def _random_point(scenario, rng, rank):
    N, K, M = scenario.N, scenario.K, scenario.M
    q = rng.uniform(-1.5, 1.5, size=(N, 2))
    P = rng.uniform(0.0, 0.5, size=(N, K))
    V = rng.standard_normal((N, M, rank)) + 1j * rng.standard_normal((N, M, rank))
    X = V @ np.conj(np.swapaxes(V, 1, 2))
    return q, P, X


def _sinr_from_coefficients(scenario, coeffs, q, P, X):
    """SINR = P r g / (c + trace(D X)), the form stated in the channel module, eq. (9)."""
    r = model.path_gain(scenario, q)
    interference = np.real(np.einsum("nkml,nlm->nk", coeffs.interference, X))
    return P * r * coeffs.gain / (coeffs.noise + interference)


def _harvest_from_coefficients(scenario, coeffs, q, X):
    """P_hp = eta r trace(G X), eq. (11) read as in docs/formulation.md, section 6, item 1."""
    r = model.path_gain(scenario, q)
    return scenario.eta * r * np.real(np.einsum("nkml,nlm->nk", coeffs.harvest, X))


@pytest.mark.parametrize("seed, K, M, N", [(0, 4, 4, 8), (11, 2, 5, 3), (12, 3, 3, 2)])
@pytest.mark.parametrize("rank", [1, 3])
def test_coefficients_agree_with_model(seed, K, M, N, rank, rng):
    """channel_coefficients reproduces model.sinr and model.harvested_power (1e-12 relative)."""
    scenario = Scenario.generate(seed, K=K, M=M, N=N)
    coeffs = channel_coefficients(scenario)
    for _ in range(N_RANDOM_POINTS):
        q, P, X = _random_point(scenario, rng, rank)
        np.testing.assert_allclose(_sinr_from_coefficients(scenario, coeffs, q, P, X),
                                   model.sinr(scenario, q, P, X), rtol=REL_TOL_AGREEMENT)
        np.testing.assert_allclose(_harvest_from_coefficients(scenario, coeffs, q, X),
                                   model.harvested_power(scenario, q, X),
                                   rtol=REL_TOL_AGREEMENT)
        np.testing.assert_allclose(
            (1 + scenario.kappa) * np.real(np.einsum("nii->n", X)),
            model.wpt_power(scenario, X), rtol=REL_TOL_AGREEMENT)


def test_coefficients_with_non_default_impairments(rng):
    """Larger kappa and beta (so the kappa terms inside E_in matter) still agree."""
    scenario = Scenario.generate(4, kappa=0.3, beta=0.2, sigma2=0.5)
    coeffs = channel_coefficients(scenario)
    q, P, X = _random_point(scenario, rng, rank=4)
    np.testing.assert_allclose(_sinr_from_coefficients(scenario, coeffs, q, P, X),
                               model.sinr(scenario, q, P, X), rtol=REL_TOL_AGREEMENT)
    np.testing.assert_allclose(_harvest_from_coefficients(scenario, coeffs, q, X),
                               model.harvested_power(scenario, q, X), rtol=REL_TOL_AGREEMENT)


def test_coefficients_shapes_and_structure(paper_scenario):
    """gain = 1 under ZF (7), noise = sigma^2 ||z_k||^2, D and G Hermitian PSD."""
    sc = paper_scenario
    coeffs = channel_coefficients(sc)
    N, K, M = sc.N, sc.K, sc.M
    assert coeffs.gain.shape == coeffs.noise.shape == (N, K)
    assert coeffs.interference.shape == coeffs.harvest.shape == (N, K, M, M)
    cond = np.linalg.cond(np.swapaxes(sc.h, 1, 2))
    np.testing.assert_allclose(coeffs.gain, 1.0, rtol=REL_TOL_ZF_PER_COND * np.max(cond))
    Z = model.zero_forcing(sc.h)
    np.testing.assert_allclose(coeffs.noise, sc.sigma2 * np.sum(np.abs(Z) ** 2, -1),
                               rtol=REL_TOL_AGREEMENT)
    for A in (coeffs.interference, coeffs.harvest):
        np.testing.assert_array_equal(A, np.conj(np.swapaxes(A, -1, -2)))
        eig = np.linalg.eigvalsh(A)
        assert np.all(eig[..., 0] >= -REL_TOL_PSD * eig[..., -1])


def test_real_embedding_preserves_trace(rng):
    """trace(A V V^H) = trace(S^T E S) with S = [Re V; Im V] and E = real_embedding(A)."""
    M, rank = 4, 3
    B = rng.standard_normal((6, M, M)) + 1j * rng.standard_normal((6, M, M))
    A = B + np.conj(np.swapaxes(B, 1, 2))  # Hermitian
    V = rng.standard_normal((6, M, rank)) + 1j * rng.standard_normal((6, M, rank))
    S = np.concatenate([V.real, V.imag], axis=1)  # (6, 2M, rank)
    E = real_embedding(A)
    assert E.shape == (6, 2 * M, 2 * M)
    assert E.dtype == np.float64
    np.testing.assert_array_equal(E, np.swapaxes(E, 1, 2))  # symmetric
    lhs = np.einsum("nij,nji->n", A, V @ np.conj(np.swapaxes(V, 1, 2)))
    rhs = np.einsum("nji,njk,nki->n", S, E, S)
    np.testing.assert_allclose(np.imag(lhs), 0.0, atol=REL_TOL_AGREEMENT * np.max(np.abs(lhs)))
    np.testing.assert_allclose(rhs, np.real(lhs), rtol=REL_TOL_AGREEMENT)
    # Eigenvalues of E are those of A, each twice (so PSD A <-> PSD E).
    np.testing.assert_allclose(np.linalg.eigvalsh(E),
                               np.sort(np.repeat(np.linalg.eigvalsh(A), 2, axis=-1), -1),
                               atol=REL_TOL_AGREEMENT * np.max(np.abs(A)) * M)
