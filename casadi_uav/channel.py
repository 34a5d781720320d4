"""Channel-derived coefficients that the CasADi and cvxpy builders use.

Every expression of (14) that involves X[n] is an affine function of X[n] through a trace with
a Hermitian matrix. This module precomputes those matrices once per scenario (NumPy), so the
optimisation builders take them as numerical parameters:

* SINR (9):      SINR_k[n] = P_k[n] r_k[n] g_k[n] / (c_k[n] + trace(D_k[n] X[n]))
  with g_k = |z_k h_k|^2 (= 1 under zero forcing (7)), c_k = sigma^2 ||z_k||^2 and
  D_k = kappa diag(|z_k H_u|^2) + beta sum_i |z_k,i|^2 (a_i^H a_i + kappa diag(|a_i|^2)),
  a_i the i-th row of H_u (E_out from (4), E_in from the approximation after (9)).
* harvested power (11), read as in docs/formulation.md, section 6, item 1:
  P_hp,k[n] = eta r_k[n] trace(G_k[n] X[n]) with
  G_k = conj(h_k) h_k^T + kappa diag(|h_k|^2).
* P_wpt (13) = (1 + kappa) trace X[n].

The evaluator :mod:`casadi_uav.model` does not use these; the tests check both agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import zero_forcing
from .scenario import Scenario

__all__ = ["ChannelCoefficients", "channel_coefficients", "real_embedding"]


@dataclass(frozen=True)
class ChannelCoefficients:
    """Precomputed coefficients of one scenario (see module docstring).

    Attributes
    ----------
    gain : ndarray, shape (N, K)
        |z_k[n] h_k[n]|^2 (dimensionless; 1 under zero forcing).
    noise : ndarray, shape (N, K)
        c_k[n] = sigma^2 ||z_k[n]||^2, W.
    interference : ndarray of complex, shape (N, K, M, M)
        D_k[n], Hermitian PSD (dimensionless): interference power = trace(D_k X), W.
    harvest : ndarray of complex, shape (N, K, M, M)
        G_k[n], Hermitian PSD: received power before path loss = trace(G_k X), W.
    """

    gain: np.ndarray
    noise: np.ndarray
    interference: np.ndarray
    harvest: np.ndarray


def channel_coefficients(scenario: Scenario) -> ChannelCoefficients:
    """Compute :class:`ChannelCoefficients` for a scenario (eqs. (7), (9), (11)).

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    ChannelCoefficients
    """
    Z = zero_forcing(scenario.h)  # (N, K, M)
    h = scenario.h
    Hu = scenario.H_si  # (N, M, M); row i is a_i
    kappa, beta = scenario.kappa, scenario.beta
    gain = np.abs(np.einsum("nkm,nkm->nk", Z, h)) ** 2
    noise = scenario.sigma2 * np.sum(np.abs(Z) ** 2, axis=-1)
    zHu = np.einsum("nkm,nml->nkl", Z, Hu)  # (N, K, M): z_k H_u
    M = scenario.M
    eye = np.eye(M)
    # E_out part: kappa diag(|z_k H_u|^2)
    D = kappa * (np.abs(zHu) ** 2)[:, :, :, None] * eye
    # E_in part: beta sum_i |z_ki|^2 (a_i^H a_i + kappa diag(|a_i|^2))
    outer = np.einsum("nim,nil->niml", np.conj(Hu), Hu)  # a_i^H a_i, (N, M_i, M, M)
    outer = outer + kappa * (np.abs(Hu) ** 2)[:, :, :, None] * eye
    D = D + beta * np.einsum("nki,niml->nkml", np.abs(Z) ** 2, outer)
    G = np.einsum("nkm,nkl->nkml", np.conj(h), h) + kappa * (np.abs(h) ** 2)[:, :, :, None] * eye
    # Enforce exact Hermitian symmetry (round-off only).
    D = 0.5 * (D + np.conj(np.swapaxes(D, -1, -2)))
    G = 0.5 * (G + np.conj(np.swapaxes(G, -1, -2)))
    return ChannelCoefficients(gain=gain, noise=noise, interference=D, harvest=G)


def real_embedding(A: np.ndarray) -> np.ndarray:
    """Real symmetric embedding [[Re A, -Im A], [Im A, Re A]] of Hermitian matrices.

    For X = V V^H with V = V_re + j V_im and the stacked real factor S = [V_re; V_im]
    (2M x r), trace(A X) = trace(S^T E S), with E the embedding of A.

    Parameters
    ----------
    A : ndarray of complex, shape (..., M, M)

    Returns
    -------
    ndarray of float, shape (..., 2M, 2M)
    """
    Ar, Ai = np.real(A), np.imag(A)
    top = np.concatenate([Ar, -Ai], axis=-1)
    bottom = np.concatenate([Ai, Ar], axis=-1)
    return np.concatenate([top, bottom], axis=-2)
