"""Parametrisations of the beam covariance X[n] = V V^H by a real factor S (section 2.2 of
docs/formulation.md).

With V = V_re + j V_im in C^{M x M} and the stacked real factor S = [V_re; V_im] (2M x M),
X = V V^H is PSD by construction and of any rank; trace(A X) = trace(S^T E S) with E the
real embedding of the Hermitian A (:func:`casadi_uav.channel.real_embedding`), and
trace X = ||S||_F^2. Two parametrisations (:data:`FACTORS`):

* ``"full"``: all 2 M^2 real entries of V (with the redundant unitary freedom V -> V U);
* ``"triangular"``: V lower triangular with a real diagonal (M^2 entries): the complex
  Cholesky factor, which every PSD matrix has, so no generality is lost and the unitary
  freedom (a singular direction of the Lagrangian Hessian) is gone.

:func:`default_factor` picks "full" for N <= :data:`FULL_FACTOR_MAX_SLOTS`, else
"triangular" (measured: docs/performance.md, "Factor of X").
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ..options import FACTORS

__all__ = ["FACTORS", "default_factor", "covariance", "factor_of", "numerical_rank"]

#: Largest N whose default factor of X[n] is "full" (docs/performance.md, "Factor of X").
FULL_FACTOR_MAX_SLOTS = 16
#: Smallest M whose default factor is "rank1" in a formulation that certifies rank-1 results
#: (docs/formulation.md, section 2.2; docs/performance.md, "Factor of X").
RANK1_MIN_M = 8
#: Eigenvalues of X[n] above RANK_REL_TOL * max(1, largest) count towards its rank.
RANK_REL_TOL = 1e-6


def default_factor(N: int, M: int = 1, certifies_rank1: bool = False) -> str:
    """Default parametrisation of X[n]: "rank1" for M >= RANK1_MIN_M where the formulation
    can certify a rank-1 result, else "full" up to FULL_FACTOR_MAX_SLOTS slots, "triangular"
    beyond.

    Parameters
    ----------
    N : int
        Number of slots.
    M : int
        Number of antennas.
    certifies_rank1 : bool
        Whether the formulation checks the optimality of a rank-1 result in X
        (``SlotModel.rank1_certificate``).

    Returns
    -------
    str
        ``"rank1"``, ``"full"`` or ``"triangular"``.
    """
    if certifies_rank1 and M >= RANK1_MIN_M:
        return "rank1"
    return "full" if N <= FULL_FACTOR_MAX_SLOTS else "triangular"


@functools.cache
def factor_positions(M: int, factor: str) -> np.ndarray:
    """Indices of the free entries of S = [V_re; V_im] (2M x M, column-major vec).

    "full": all 2 M^2; "triangular": Re V[i, j] for i >= j and Im V[i, j] for i > j (M^2).
    Cached; the returned array is read-only.

    Parameters
    ----------
    M : int
        Antennas.
    factor : {"full", "triangular"}

    Returns
    -------
    ndarray of int
    """
    if factor not in FACTORS:
        raise ValueError(f"unknown factor {factor!r}; use one of {FACTORS}")
    rows, cols = np.meshgrid(np.arange(2 * M), np.arange(M), indexing="ij")
    if factor == "full":
        keep = np.ones((2 * M, M), bool)
    elif factor == "triangular":
        re_part = rows < M
        keep = np.where(re_part, rows >= cols, rows - M > cols)
    else:  # rank1: the first column v of V, Re v all, Im v[i] for i > 0 (v[0] real)
        keep = (cols == 0) & ((rows < M) | (rows > M))
    positions = np.flatnonzero(keep.reshape(-1, order="F"))
    positions.setflags(write=False)
    return positions


def factor_columns(M: int, factor: str) -> int:
    """Number r of columns of S that hold free entries (M, or 1 for "rank1")."""
    return int(factor_positions(M, factor).max()) // (2 * M) + 1


def factor_matrix(s: ca.MX, M: int, factor: str) -> ca.MX:
    """The used columns of the factor S, (2M x r), from its free entries s (a constant
    selection, MX); r = :func:`factor_columns` (the other columns of S are zero).

    Parameters
    ----------
    s : casadi.MX, shape (number of free entries, 1)
    M : int
    factor : {"full", "triangular", "rank1"}

    Returns
    -------
    casadi.MX, shape (2M, r)
    """
    positions = factor_positions(M, factor)
    r = factor_columns(M, factor)
    select = ca.DM.triplet(positions.tolist(), list(range(positions.size)),
                           ca.DM.ones(positions.size), 2 * M * r, positions.size)
    return ca.reshape(ca.mtimes(select, s), 2 * M, r)


def factor_of(X: np.ndarray, factor: str) -> np.ndarray:
    """Free entries of S = [V_re; V_im] with V V^H = X, per slot (columns).

    "full": the eigen-factor V = U Lambda^{1/2}; "triangular": its QR-based lower-triangular
    version L = R^H (V^H = Q R, so X = R^H R), rows rescaled by unit phases so that the
    diagonal of L is real and >= 0 (the complex Cholesky factor, also for singular X).

    Parameters
    ----------
    X : ndarray of complex, shape (N, M, M)
        Covariances, W.
    factor : {"full", "triangular"}

    Returns
    -------
    ndarray, shape (number of free entries, N), sqrt(W)
    """
    X = np.asarray(X, complex)
    N, M, _ = X.shape
    positions = factor_positions(M, factor)
    out = np.zeros((positions.size, N))
    for n in range(N):
        ev, U = np.linalg.eigh(0.5 * (X[n] + X[n].conj().T))
        V = U * np.sqrt(np.maximum(ev, 0.0))[None, :]
        if factor == "rank1":  # the best rank-1 approximation, phase so that v[0] >= 0
            v = V[:, -1]
            if abs(v[0]) > 0:
                v = v * (abs(v[0]) / v[0])
            V = np.zeros((M, M), complex)
            V[:, 0] = v
        elif factor == "triangular":
            R = np.linalg.qr(V.conj().T, mode="r")
            d = np.diag(R)
            phase = np.where(np.abs(d) > 0, d / np.where(d == 0, 1, np.abs(d)), 1.0)
            V = (R / phase[:, None]).conj().T  # L = (D^* R)^H, diagonal |R_ii| >= 0
            V = np.tril(V)
        S = np.vstack([V.real, V.imag]).reshape(-1, order="F")
        out[:, n] = S[positions]
    return out


def covariance(s: np.ndarray, M: int, factor: str) -> np.ndarray:
    """X[n] = V V^H from the free factor entries in the columns of s (inverse of
    :func:`factor_of`).

    Parameters
    ----------
    s : ndarray, shape (number of free entries, N)
    M : int
    factor : {"full", "triangular"}

    Returns
    -------
    ndarray of complex, shape (N, M, M), W
    """
    N = s.shape[1]
    positions = factor_positions(M, factor)
    X = np.zeros((N, M, M), complex)
    for n in range(N):
        full = np.zeros(2 * M * M)
        full[positions] = s[:, n]
        S = full.reshape(2 * M, M, order="F")
        V = S[:M] + 1j * S[M:]
        X[n] = V @ V.conj().T
    return X


def numerical_rank(X: np.ndarray, rel_tol: float = RANK_REL_TOL) -> list[int]:
    """Rank of each X[n]: eigenvalues > rel_tol * max(1, largest eigenvalue).

    Parameters
    ----------
    X : ndarray of complex, shape (N, M, M)
        Covariances, W.
    rel_tol : float
        Relative threshold (dimensionless).

    Returns
    -------
    list of int, length N
    """
    ranks = []
    for Xn in np.asarray(X, complex):
        ev = np.linalg.eigvalsh(0.5 * (Xn + Xn.conj().T))
        ranks.append(int(np.sum(ev > rel_tol * max(1.0, float(ev.max(initial=0.0))))))
    return ranks
