"""Problem (14) as one smooth NLP in CasADi, solved by IPOPT (joint q, P, X).

Formulation (all equation numbers are the paper's; conventions of NOTES.md):

* Decision variables per slot n = 1..N: hover point q[n] (m), device powers P_k[n] >= 0 (W),
  and the energy-beam covariance through a factor X[n] = V[n] V[n]^H with
  V = V_re + j V_im in C^{M x M}. X is PSD by construction and of any rank: every PSD M x M
  matrix has such a factor (e.g. V = U Lambda^{1/2} from its eigen-decomposition), and its
  rank is at most M, so an M x M factor loses no generality (footnote 2: rank of X is free).
  Two parametrisations (``factor``): "full" (all 2 M^2 real entries of V) and "triangular"
  (V lower triangular with a real diagonal, M^2 entries: the complex Cholesky factor, which
  every PSD matrix has, so again no loss of generality; it removes the unitary freedom
  V -> V U, a singular direction of the Lagrangian Hessian). Small N use "full", larger N
  "triangular" (:func:`default_factor`; measured, docs/performance.md).
* Complex quadratic forms in real arithmetic: with S = [V_re; V_im] (2M x M) and
  E = :func:`casadi_uav.channel.real_embedding` (A), trace(A X) = trace(S^T E S), computed
  for all 2K forms of a slot from one dense product S^T [E_1 ... E_2K] (MX matrix products,
  evaluated natively by CasADi), which also gives their Jacobians 2 E_k S.
* Lifted per-slot scalars (a standard, exact reformulation that keeps the Hessian sparse):
  y_k[n] = trace(D_k X[n]) / c_k[n] (interference-to-noise ratio, SINR (9)) and
  w_k[n] = trace(G_k X[n]) (received power before path loss, (11)), tied to S by equality
  constraints. The Hessian block of S is then I_M (x) (sum of 2M x 2M matrices), block
  diagonal.
* (14a) per device: (T/N) B / R_k * sum_n log2(1 + P r g/c / (1 + y)) >= 1 (scaled by R_k).
* (14b) through a stored-energy state per device and slot,
  E_k[n] = E_k[n-1] + (T/N)(P_hp,k[n] - P_k[n]), E_k[0] = 0, E_k[n] >= 0: equivalent to the
  cumulative sums of (14b) and sparse (deviation from the printed dense form, same feasible
  set).
* (14c) fixed ends; (14d) speed as ||q[n+1] - q[n]||^2 / (V_max t)^2 <= 1 for the N + 1
  flights and (1 + kappa) trace X[n] / P_max <= 1 (13).
* Objective (14) with NOTES.md conventions:
  sum_{n=0}^{N} tau ||q[n+1] - q[n]||^2 / t^2 + (T/N) sum_n (1 + kappa) trace X[n], in J.

Build once, solve many: :class:`JointNLP` builds an ``nlpsol`` once per shape (K, M, N, mode);
every scenario number enters through the NLP parameter vector ``p``. Per-slot expressions are
Functions mapped over the N slots: the quadratic forms in MX (dense products), the rest in SX.
The constraint Jacobian and the Hessian of the Lagrangian are passed to IPOPT explicitly
(``jac_g``, ``hess_lag``): the exact symbolic per-slot Jacobian/Hessian of the SX part, the
products 2 E_k S and the Hessian blocks I_M (x) 2 sum_k mu_k E_k of the quadratic forms, and
the analytic terms of the propulsion/speed couplings in q, mapped over the slots and
scattered into the global sparse matrices by constant selection matrices. This is the same
derivative CasADi's AD gives (tested). Building takes tens of milliseconds at paper size and
needs no compiler; compiling the callbacks to C (:mod:`casadi_uav.codegen`) is optional.

Default start (one joint IPOPT solve, see :func:`_pipeline`): the straight line with
X[n] = (START_TRACE_X / M) I and P = START_POWER; a fixed-trajectory first stage is used only
as a fallback. Timings, profile and the experiments behind these choices: docs/performance.md.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .channel import channel_coefficients, real_embedding
from .codegen import codegen_enabled, compiled_function
from .diagnosis import certified_short_devices, explain_failure, trajectory_possible
from .scenario import Scenario
from .solution import Solution
from .trajectories import TRAJECTORIES, random_trajectory, straight_line

__all__ = [
    "JointNLP",
    "get_solver",
    "solve_joint",
    "solve_fixed_trajectory",
    "solve_benchmark",
    "casadi_expressions",
    "marginal_bit_cost",
    "numerical_rank",
    "DEFAULT_IPOPT_OPTIONS",
    "WARM_START_OPTIONS",
    "build_count",
    "default_factor",
    "FACTORS",
]

#: IPOPT options of every solver (tight: results must pass the evaluator at 1e-6).
DEFAULT_IPOPT_OPTIONS: dict[str, Any] = {
    "tol": 1e-9,
    "constr_viol_tol": 1e-10,
    "acceptable_iter": 0,  # never stop at an "acceptable" point
    "max_iter": 3000,
    "mu_strategy": "adaptive",
    "honor_original_bounds": "yes",
    # No relaxation of the bounds P >= 0, E >= 0 (IPOPT's default relaxes them by 1e-8):
    # measured on seeds 0-49 of the paper scenario, same iterations, bound violations 0.
    "bound_relax_factor": 0.0,
    # Skip IPOPT's residual check of each KKT solve: measured on seeds 0-49 of the paper
    # scenario, identical iterations, energies and violations, ~10 % less time per solve.
    "fast_step_computation": "yes",
    "print_level": 0,
    "sb": "yes",
}
#: Extra IPOPT options of NLPs with at least LARGE_NLP_VARIABLES variables: MUMPS ordering
#: QAMD instead of its automatic choice. Measured (K = M = 4, seeds 0-4): 1.4x faster at
#: N = 256 (11.9 s vs 17.0 s in total; 8704 variables), 7.2 s vs 9.7 s at N = 512 (seed 0);
#: neutral at N = 64-128; at paper size seed 0 one more iteration and ~9 % slower.
LARGE_NLP_IPOPT_OPTIONS: dict[str, Any] = {"mumps_pivot_order": 6}
#: Smallest number of NLP variables that gets LARGE_NLP_IPOPT_OPTIONS.
LARGE_NLP_VARIABLES = 8000
#: Extra IPOPT options of the warm-start variant (need their own solver instance).
WARM_START_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "mu_init": 1e-8,
}
#: Eigenvalues of X[n] above RANK_REL_TOL * max(1, largest) count towards its rank.
RANK_REL_TOL = 1e-6
#: Trace of each X[n] in the default start, W (V = 0 is degenerate: start full rank).
#: 0.01 W measured best of {0.01, 0.05, 0.2} W on seeds 0-49 (paper size: median 33
#: iterations, never above the old fixed-stage pipeline's energy by > 1e-4); scaling it
#: with 1/N (energy per slot ~ 1/N) or using 0.001-0.003 W cost iterations at N = 32-128
#: (only N = 256 gained on some seeds; measured, docs/performance.md).
START_TRACE_X = 0.01
#: Trace of X[n] given to slots with X[n] = 0 when a joint solve starts from a fixed-trajectory
#: optimum, W.
START_JITTER = 1e-4
#: Largest N whose default factor of X[n] is "full"; larger N use "triangular" (measured with
#: benchmarks/factors.py, docs/performance.md: at N = 8 the full factor reached a lower local
#: optimum than the triangular one on 2 of seeds 0-49 (by up to 1.9 %), never the reverse,
#: and at N = 16 on 1 of seeds 0-9; for N = 32-256 both reached the same energies on every
#: seed measured, the triangular factor in similar or less time at N = 32-128 (more but
#: cheaper iterations) and in far fewer iterations at N = 256 (74-131 against 91-293)).
FULL_FACTOR_MAX_SLOTS = 16
#: Device power of the default start, W.
START_POWER = 0.01
#: Lower bound of the lifted interference ratio y (> -1 keeps log(1 + SINR) defined; y >= 0 at
#: any consistent point, so the bound is never active).
Y_LOWER = -0.5

_BUILD_COUNT = 0
#: Serialises solver construction and solves across threads (e.g. a multi-threaded Dask
#: worker): CasADi solver objects and their stats are not thread-safe.
_SOLVE_LOCK = threading.RLock()


def build_count() -> int:
    """Number of ``nlpsol`` instances built so far in this process (cold and warm)."""
    return _BUILD_COUNT


# --------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class _Layout:
    """Offsets of the variable blocks in x and the constraint blocks in g."""

    K: int
    M: int
    N: int
    fixed: bool
    factor: str = "full"

    @property
    def n_s(self) -> int:  # free entries of S = [V_re; V_im] (2M x M)
        return len(_factor_positions(self.M, self.factor))

    def x_blocks(self) -> list[tuple[str, int, int]]:
        """(name, rows, N) of each variable block, in x order (each is rows x N col-major)."""
        K = self.K
        blocks = [] if self.fixed else [("q", 2, self.N)]
        blocks += [("P", K, self.N), ("S", self.n_s, self.N), ("y", K, self.N),
                   ("w", K, self.N), ("E", K, self.N)]
        return blocks

    def g_blocks(self) -> list[tuple[str, int]]:
        """(name, length) of each constraint block, in g order."""
        K, N = self.K, self.N
        blocks = [("bits", K), ("interference", K * N), ("harvest", K * N),
                  ("energy", K * N), ("p_max", N)]
        if not self.fixed:
            blocks.append(("speed", N + 1))
        return blocks

    @property
    def nx(self) -> int:
        return sum(r * n for _, r, n in self.x_blocks())

    @property
    def ng(self) -> int:
        return sum(n for _, n in self.g_blocks())

    def x_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, rows, n in self.x_blocks():
            out[name] = slice(start, start + rows * n)
            start += rows * n
        return out

    def g_slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, n in self.g_blocks():
            out[name] = slice(start, start + n)
            start += n
        return out

    @property
    def n_slot_params(self) -> int:  # embedded D/c and G per device, gain/noise per device
        return 2 * self.K * (2 * self.M) ** 2 + self.K

    @property
    def n_global_params(self) -> int:
        # devices (2K), R (K), dt, B, L^2, eta, kappa, tau, t_move, v_max, p_max,
        # q_start (2), q_end (2), fixed trajectory (2N, fixed mode only)
        return 3 * self.K + 9 + 4 + (2 * self.N if self.fixed else 0)

    @property
    def np(self) -> int:
        return self.n_slot_params * self.N + self.n_global_params


#: Parametrisations of X[n] = V V^H: "triangular" (V lower triangular with a real diagonal,
#: M^2 real entries: the complex Cholesky factor, which every PSD matrix has) or "full"
#: (V any M x M complex matrix, 2 M^2 entries, with the redundant unitary freedom V -> V U).
FACTORS = ("triangular", "full")


@functools.cache
def _factor_positions(M: int, factor: str) -> np.ndarray:
    """Indices of the free entries of S = [V_re; V_im] (2M x M, column-major vec).

    "full": all 2 M^2; "triangular": Re V[i, j] for i >= j and Im V[i, j] for i > j (M^2).
    Cached; the returned array is read-only.
    """
    if factor not in FACTORS:
        raise ValueError(f"unknown factor {factor!r}; use one of {FACTORS}")
    rows, cols = np.meshgrid(np.arange(2 * M), np.arange(M), indexing="ij")
    if factor == "full":
        keep = np.ones((2 * M, M), bool)
    else:
        re_part = rows < M
        keep = np.where(re_part, rows >= cols, rows - M > cols)
    positions = np.flatnonzero(keep.reshape(-1, order="F"))
    positions.setflags(write=False)
    return positions


def default_factor(N: int) -> str:
    """Default parametrisation of X[n] for N slots: "full" up to FULL_FACTOR_MAX_SLOTS."""
    return "full" if N <= FULL_FACTOR_MAX_SLOTS else "triangular"


# --------------------------------------------------------------------------- symbolic pieces
def _slot_functions(K: int, M: int, fixed: bool,
                    factor: str) -> dict[str, ca.Function]:
    """Per-slot physics and its exact derivatives (mapped over the slots).

    Slot inputs: ``z`` = the slot's variables (q (2, joint mode only), P (K), S (the free
    factor entries, :func:`_factor_positions`), y (K), w (K)), ``slot_par`` = embedded D/c
    and G per device, gain/noise per device (and q in fixed mode), ``glob`` = devices (2K),
    R (K) and the nine scalars (dt, B, L^2, eta, kappa, tau, t_move, v_max, p_max).

    The only terms of the slot that involve many operations are the 2K quadratic forms
    trace(E_k X) = trace(S^T E_k S) (E_k = embedded D_k / c_k, (9), then G_k, (11)). They
    are dense matrix products, written in MX (``"quad"``, ``"quad_hess"``), which CasADi
    evaluates natively without code generation; everything else is SX, with the quadratic
    forms as an input ``quad`` (they enter the constraints linearly, so no second-order
    cross terms are lost).

    Returns a dict of Functions:

    * ``"quad"`` (MX): s, slot_par -> quad (2K) = [trace(D_k X) / c_k, trace(G_k X)] and
      ``products`` = S^T [E_1 ... E_2K] (M x 4MK); block k holds (E_k S)^T, so
      d quad_k / d S = 2 E_k S;
    * ``"quad_hess"`` (MX): mu (2K), slot_par -> vec(sum_k mu_k E_k) (4M^2); the Hessian of
      sum_k mu_k quad_k in column j of S is 2 sum_k mu_k E_k (every column alike);
    * ``"slot"`` (SX): z, quad, slot_par, glob -> constraint contributions c (4K + 1) =
      [(T/N) B / R_k log2(1 + SINR_k) (14a)/(9), y - trace(D X)/c, w - trace(G X),
      -(T/N)(P_hp,k - P_k) (14b)/(11), P_wpt / P_max (13)/(14d)], the slot's WPT energy
      (T/N) P_wpt (objective (14)), and (diagnostics) rate, harvested power, trace X;
    * ``"jac"`` (SX): z, slot_par, glob -> dc/dz with ``quad`` held fixed;
    * ``"hess"`` (SX): z, slot_par, glob, weights (4K + 2) -> Hessian in z of
      weights . [c, wpt_energy] with ``quad`` held fixed (symmetric).
    """
    q_var = ca.SX.sym("q", 2)
    P = ca.SX.sym("P", K)
    positions = _factor_positions(M, factor)
    s = ca.SX.sym("S", positions.size)
    y = ca.SX.sym("y", K)
    w = ca.SX.sym("w", K)
    quad = ca.SX.sym("quad", 2 * K)
    n_emb = (2 * M) ** 2
    base = ca.SX.sym("slot_par", 2 * K * n_emb + K)
    glob = ca.SX.sym("glob", 3 * K + 9)
    if fixed:
        q = ca.SX.sym("q_fixed", 2)
        z = ca.vertcat(P, s, y, w)
        par = ca.vertcat(base, q)
    else:
        q = q_var
        z = ca.vertcat(q_var, P, s, y, w)
        par = base
    devices = ca.reshape(glob[: 2 * K], 2, K)
    R = glob[2 * K: 3 * K]
    dt, B, L2, eta, kappa = (glob[3 * K + i] for i in range(5))
    p_max = glob[3 * K + 8]

    gain_over_noise = base[2 * K * n_emb:]
    interference = quad[:K]  # trace(D_k X) / c_k, (9)
    received = quad[K:]  # trace(G_k X), (11)
    diff = ca.repmat(q, 1, K) - devices
    r = 1.0 / (L2 + ca.sum1(diff**2).T)  # path gain (1)
    sinr = P * r * gain_over_noise / (1.0 + y)  # SINR (9): denominator c (1 + y)
    rate = ca.log(1.0 + sinr) / math.log(2.0)  # log2(1 + SINR)
    harvested = eta * r * w  # P_hp (11), W
    trace_x = ca.sumsqr(s)  # trace(V V^H) = ||S||_F^2
    wpt = (1.0 + kappa) * trace_x  # P_wpt (13), W
    c = ca.vertcat(dt * B * rate / R, y - interference, w - received,
                   -dt * (harvested - P), wpt / p_max)
    wpt_energy = dt * wpt
    weights = ca.SX.sym("weights", c.numel() + 1)
    lagrangian = ca.dot(weights, ca.vertcat(c, wpt_energy))
    hess = ca.hessian(lagrangian, z)[0]
    jac = ca.jacobian(c, z)
    # jac and hess do not depend on quad (it enters c linearly, with constant coefficients).
    names = ["z", "slot_par", "glob"]

    # Quadratic forms in MX: S (2M x M) from its free entries by a constant selection.
    s_mx = ca.MX.sym("S", positions.size)
    emb_mx = ca.MX.sym("embedded", 2 * K * n_emb)
    select = ca.DM.triplet(positions.tolist(), list(range(positions.size)),
                           ca.DM.ones(positions.size), 2 * M * M, positions.size)
    S_mx = ca.reshape(ca.mtimes(select, s_mx), 2 * M, M)
    stacked = ca.reshape(emb_mx, 2 * M, 2 * M * 2 * K)  # [E_1 ... E_2K], each 2M x 2M
    products = ca.mtimes(S_mx.T, stacked)  # block k: S^T E_k = (E_k S)^T (E_k symmetric)
    quad_mx = ca.mtimes(ca.reshape(products, 2 * M * M, 2 * K).T, ca.vec(S_mx.T))
    mu = ca.MX.sym("mu", 2 * K)
    weighted = ca.mtimes(ca.reshape(emb_mx, n_emb, 2 * K), mu)  # vec(sum_k mu_k E_k)
    return {
        "quad": ca.Function("slot_quad", [s_mx, emb_mx], [quad_mx, products],
                            ["s", "embedded"], ["quad", "products"]),
        "quad_hess": ca.Function("slot_quad_hess", [mu, emb_mx], [weighted],
                                 ["mu", "embedded"], ["weighted"]),
        "slot": ca.Function("slot", [z, quad, par, glob],
                            [c, wpt_energy, rate, harvested, trace_x],
                            ["z", "quad", "slot_par", "glob"],
                            ["c", "wpt_energy", "rate", "harvested", "trace_x"]),
        "jac": ca.Function("slot_jac", [z, par, glob], [jac], names, ["jac"]),
        "hess": ca.Function("slot_hess", [z, par, glob, weights], [hess],
                            names + ["weights"], ["hess"]),
    }


def _assembly(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray, src: np.ndarray,
              n_src: int, vals: np.ndarray) -> tuple[ca.Sparsity, ca.DM]:
    """Sparse matrix assembly: entry e of the result at (rows[e], cols[e]) receives
    vals[e] * source[src[e]] (duplicates summed).

    Returns the sparsity of the result and the numeric matrix A (nnz x n_src) such that the
    result's nonzeros (CasADi column-major order) are A @ source.
    """
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)
    keys = cols * n_rows + rows
    uniq, inverse = np.unique(keys, return_inverse=True)
    sp = ca.Sparsity.triplet(n_rows, n_cols, (uniq % n_rows).tolist(),
                             (uniq // n_rows).tolist())
    # Sum duplicate (position, source) pairs before building the selection matrix.
    pair = inverse.astype(np.int64) * n_src + np.asarray(src, np.int64)
    pair_u, pair_inv = np.unique(pair, return_inverse=True)
    pair_vals = np.bincount(pair_inv, weights=np.asarray(vals, float))
    selection = ca.DM.triplet((pair_u // n_src).tolist(), (pair_u % n_src).tolist(),
                              ca.DM(pair_vals), int(uniq.size), int(n_src))
    return sp, selection


def _scenario_slot_params(scenario: Scenario) -> np.ndarray:
    """Slot parameters (n_slot_params x N): embedded D/c, embedded G, gain/noise."""
    coef = channel_coefficients(scenario)
    K, M, N = scenario.shape
    D = coef.interference / coef.noise[:, :, None, None]
    D_emb = real_embedding(D).reshape(N, K, (2 * M) ** 2, order="C")
    G_emb = real_embedding(coef.harvest).reshape(N, K, (2 * M) ** 2, order="C")
    # real_embedding is symmetric, so row- vs column-major flattening give the same vec.
    return np.concatenate([D_emb.reshape(N, -1), G_emb.reshape(N, -1),
                           coef.gain / coef.noise], axis=1).T


def numerical_rank(X: np.ndarray, rel_tol: float = RANK_REL_TOL) -> list[int]:
    """Rank of each X[n]: eigenvalues > rel_tol * max(1, largest eigenvalue), W.

    Parameters
    ----------
    X : ndarray of complex, shape (N, M, M)
    rel_tol : float

    Returns
    -------
    list of int, length N
    """
    ranks = []
    for Xn in np.asarray(X, complex):
        ev = np.linalg.eigvalsh(0.5 * (Xn + Xn.conj().T))
        ranks.append(int(np.sum(ev > rel_tol * max(1.0, float(ev.max(initial=0.0))))))
    return ranks


def _factor(X: np.ndarray, factor: str) -> np.ndarray:
    """Free entries of S = [V_re; V_im] with V V^H = X, per slot (columns).

    "full": the eigen-factor V = U Lambda^{1/2}; "triangular": its QR-based lower-triangular
    version L = R^H (V^H = Q R, so X = R^H R), rows rescaled by unit phases so that the
    diagonal of L is real and >= 0 (the complex Cholesky factor, also for singular X).
    """
    X = np.asarray(X, complex)
    N, M, _ = X.shape
    positions = _factor_positions(M, factor)
    out = np.zeros((positions.size, N))
    for n in range(N):
        ev, U = np.linalg.eigh(0.5 * (X[n] + X[n].conj().T))
        V = U * np.sqrt(np.maximum(ev, 0.0))[None, :]
        if factor == "triangular":
            R = np.linalg.qr(V.conj().T, mode="r")
            d = np.diag(R)
            phase = np.where(np.abs(d) > 0, d / np.where(d == 0, 1, np.abs(d)), 1.0)
            V = (R / phase[:, None]).conj().T  # L = (D^* R)^H, diagonal |R_ii| >= 0
            V = np.tril(V)
        S = np.vstack([V.real, V.imag]).reshape(-1, order="F")
        out[:, n] = S[positions]
    return out


def _covariance(s: np.ndarray, M: int, factor: str) -> np.ndarray:
    """X[n] = V V^H from the free factor entries in the columns of s (see _factor)."""
    N = s.shape[1]
    positions = _factor_positions(M, factor)
    X = np.zeros((N, M, M), complex)
    for n in range(N):
        full = np.zeros(2 * M * M)
        full[positions] = s[:, n]
        S = full.reshape(2 * M, M, order="F")
        V = S[:M] + 1j * S[M:]
        X[n] = V @ V.conj().T
    return X


# --------------------------------------------------------------------------- the NLP
class JointNLP:
    """Problem (14) as a parametric NLP, built once per shape and reused for any scenario.

    Parameters
    ----------
    K, M, N : int
        Devices, antennas, slots.
    fixed_trajectory : bool
        If True, q is a parameter and only (P, X) are optimised (the fixed-trajectory mode
        used for the benchmarks).
    ipopt_options : dict, optional
        IPOPT options overriding :data:`DEFAULT_IPOPT_OPTIONS` (and, for NLPs with at least
        :data:`LARGE_NLP_VARIABLES` variables, :data:`LARGE_NLP_IPOPT_OPTIONS`), e.g.
        ``{"max_iter": 1}``.
    expand : bool
        Expand the NLP functions and the derivative functions from MX to SX. Default False:
        the dense matrix products of the quadratic forms are cheaper as MX nodes than as
        scalar SX operations (measured: paper size, seeds 0-19, 47 ms vs 40 ms median).
    codegen : bool, optional
        Compile the constraint Jacobian and Lagrangian Hessian callbacks to C
        (:mod:`casadi_uav.codegen`, cached on disk; the first build of a shape compiles).
        Default: only if ``CASADI_UAV_CODEGEN=1`` (measured: no faster than the MX
        callbacks, whose heavy parts are native matrix products). Falls back to the
        uncompiled functions on any compile failure.
    factor : {"full", "triangular"}, optional
        Parametrisation of X[n] = V V^H (:data:`FACTORS`). Default: "full" for
        N <= :data:`FULL_FACTOR_MAX_SLOTS`, else "triangular".

    Attributes
    ----------
    build_time : float
        Wall time of building the cold-start solver, s.
    warm_build_time : float
        Wall time of building the warm-start solver (built on first use), s.
    """

    def __init__(self, K: int, M: int, N: int, fixed_trajectory: bool = False,
                 ipopt_options: dict | None = None, expand: bool = False,
                 codegen: bool | None = None, factor: str | None = None) -> None:
        if factor is None:
            factor = default_factor(int(N))
        self.layout = _Layout(int(K), int(M), int(N), bool(fixed_trajectory), str(factor))
        self.K, self.M, self.N = self.layout.K, self.layout.M, self.layout.N
        self.fixed_trajectory = self.layout.fixed
        self.ipopt_options = dict(DEFAULT_IPOPT_OPTIONS)
        if self.layout.nx >= LARGE_NLP_VARIABLES:
            self.ipopt_options.update(LARGE_NLP_IPOPT_OPTIONS)
        self.ipopt_options.update(ipopt_options or {})
        self.factor = self.layout.factor
        self.expand = bool(expand)
        t0 = time.perf_counter()
        self._build_problem()
        # Derivative callbacks (shared by the cold and warm solvers): compiled C if possible,
        # else SX (expand) or MX.
        self.codegen = False
        if codegen_enabled() if codegen is None else codegen:
            jac_c = compiled_function(self._jac_g)
            hess_c = compiled_function(self._hess_lag)
            if jac_c is not None and hess_c is not None:
                self._jac_g, self._hess_lag = jac_c, hess_c
                self.codegen = True
        if self.expand and not self.codegen:
            self._jac_g = self._jac_g.expand()
            self._hess_lag = self._hess_lag.expand()
        self._cold = self._make_solver(self.ipopt_options)
        self.build_time = time.perf_counter() - t0
        self._warm: ca.Function | None = None
        self.warm_build_time = 0.0

    # ------------------------------------------------------------- construction
    def _build_problem(self) -> None:
        lay = self.layout
        K, M, N = lay.K, lay.M, lay.N
        fns = _slot_functions(K, M, lay.fixed, lay.factor)
        self.slot_functions = fns
        slot_map = fns["slot"].map(N)

        q = ca.MX.sym("q", 2, N)
        P = ca.MX.sym("P", K, N)
        S = ca.MX.sym("S", lay.n_s, N)
        y = ca.MX.sym("y", K, N)
        w = ca.MX.sym("w", K, N)
        E = ca.MX.sym("E", K, N)
        slot_par = ca.MX.sym("slot_par", lay.n_slot_params, N)
        devices = ca.MX.sym("devices", 2, K)
        R = ca.MX.sym("R", K)
        scal = ca.MX.sym("scalars", 9)
        dt, B, L2, eta, kappa, tau, t_move, v_max, p_max = ca.vertsplit(scal)
        q_start = ca.MX.sym("q_start", 2)
        q_end = ca.MX.sym("q_end", 2)
        params = [slot_par, devices, R, scal, q_start, q_end]
        if lay.fixed:
            params.append(q)
            variables = [P, S, y, w, E]
            Z = ca.vertcat(P, S, y, w)
            par = ca.vertcat(slot_par, q)
        else:
            variables = [q, P, S, y, w, E]
            Z = ca.vertcat(q, P, S, y, w)
            par = slot_par
        glob = ca.vertcat(ca.vec(devices), R, scal)
        n_emb_all = 2 * K * (2 * M) ** 2
        embedded = slot_par[:n_emb_all, :]  # (2K (2M)^2, N): vec(E_k) of every slot
        quad, products = fns["quad"].map(N)(S, embedded)  # (2K, N), (M, 4MK N)

        c, _, _, harvested, _ = slot_map(Z, quad, par, glob)
        bits_fraction = ca.sum2(c[:K, :])  # (14a) / R_k
        E_prev = ca.horzcat(ca.MX.zeros(K, 1), E[:, : N - 1])
        energy_res = E - E_prev + c[3 * K: 4 * K, :]  # (14b) as a state
        q_full = ca.horzcat(q_start, q, q_end)
        step = q_full[:, 1:] - q_full[:, :-1]
        step2 = ca.sum1(step**2)  # ||q[n+1]-q[n]||^2 of the N + 1 flights
        propulsion = tau * ca.sum2(step2) / t_move**2  # (12)
        # (14); the WPT energy (T/N)(1 + kappa) sum_n trace X[n] (13) written directly in S
        # (= the slot map's wpt_energy output) so that evaluating f and grad f does not
        # evaluate the whole slot map (measured: nlp_f + nlp_grad_f 0.29 s of a 1.1 s solve
        # at N = 128 before).
        objective = propulsion + dt * (1.0 + kappa) * ca.sumsqr(S)
        g = [bits_fraction, ca.vec(c[K: 2 * K, :]), ca.vec(c[2 * K: 3 * K, :]),
             ca.vec(energy_res), ca.vec(c[4 * K, :])]
        speed_scale = 1.0 / (v_max * t_move) ** 2
        if not lay.fixed:
            g.append(ca.vec(step2) * speed_scale)
        x = ca.veccat(*variables)
        p = ca.veccat(*[ca.vec(v) for v in params])
        g = ca.veccat(*g)
        self._x, self._p, self._g, self._f = x, p, g, objective

        # ---- exact sparse derivatives assembled from the mapped slot derivatives
        xs, gs = lay.x_slices(), lay.g_slices()
        cols_n = np.arange(N)
        z_index = [np.arange(xs[name].start, xs[name].stop).reshape(rows, N, order="F")
                   for name, rows, _ in lay.x_blocks() if name != "E"]
        z_index = np.vstack(z_index)  # (nz, N) global index of slot variable j at slot n
        k_rows = np.arange(K)[:, None]
        c_index = np.vstack([
            np.repeat(gs["bits"].start + k_rows, N, axis=1),
            gs["interference"].start + K * cols_n[None, :] + k_rows,
            gs["harvest"].start + K * cols_n[None, :] + k_rows,
            gs["energy"].start + K * cols_n[None, :] + k_rows,
            gs["p_max"].start + cols_n[None, :],
        ])  # (4K + 1, N) global row of slot output i at slot n
        E_index = np.arange(xs["E"].start, xs["E"].stop).reshape(K, N, order="F")
        one = ca.MX.ones(1)

        # Jacobian of g: slot blocks + constant +-1 of the state E + speed rows.
        jac_map = fns["jac"].map(N)(Z, par, glob)
        jsp = fns["jac"].sparsity_out(0)
        jr, jc = (np.array(v) for v in jsp.get_triplet())
        nnz_j = jr.size
        rows = [c_index[jr, :].T.ravel()]
        cols = [z_index[jc, :].T.ravel()]
        src = [np.arange(nnz_j * N)]
        vals = [np.ones(nnz_j * N)]
        n_src = nnz_j * N
        e_rows = c_index[3 * K: 4 * K, :]
        rows += [e_rows.ravel(), e_rows[:, 1:].ravel()]
        cols += [E_index.ravel(), E_index[:, :-1].ravel()]
        src += [np.full(K * N, n_src), np.full(K * (N - 1), n_src)]
        vals += [np.ones(K * N), -np.ones(K * (N - 1))]
        n_src += 1
        sources = [jac_map.nz[:], one]
        # d c_(K+k) / d S = -2 E_k S (rows "interference" then "harvest"), from the products
        # S^T E_k: entry (j, 2M k + i) of a slot's block is (E_k S)[i, j].
        positions = _factor_positions(M, lay.factor)
        s_offset = (0 if lay.fixed else 2) + K
        pos_i, pos_j = positions % (2 * M), positions // (2 * M)
        n_prod = M * 4 * M * K  # products per slot
        quad_k = np.arange(2 * K)
        local = ((2 * M * quad_k[:, None] + pos_i[None, :]) * M + pos_j[None, :])  # (2K, n_s)
        for n in range(N):
            rows.append(np.repeat(c_index[K + quad_k, n], positions.size))
            cols.append(np.tile(z_index[s_offset + np.arange(positions.size), n], 2 * K))
            src.append(n_src + n * n_prod + local.ravel())
            vals.append(np.full(local.size, -2.0))
        sources.append(products.nz[:])
        n_src += n_prod * N
        if not lay.fixed:
            q_index = z_index[:2, :]  # (2, N)
            flights = np.arange(N + 1)
            speed_rows = gs["speed"].start + flights
            for coord in range(2):
                ahead = flights < N  # d speed_i / d q[i]
                behind = flights >= 1  # d speed_i / d q[i-1]
                rows += [speed_rows[ahead], speed_rows[behind]]
                cols += [q_index[coord, flights[ahead]], q_index[coord, flights[behind] - 1]]
                src += [n_src + 2 * flights[ahead] + coord, n_src + 2 * flights[behind] + coord]
                vals += [np.ones(ahead.sum()), -np.ones(behind.sum())]
            sources.append(ca.vec(2.0 * step * speed_scale))
            n_src += 2 * (N + 1)
        jac_sp, jac_sel = _assembly(lay.ng, lay.nx, np.concatenate(rows), np.concatenate(cols),
                                    np.concatenate(src), n_src, np.concatenate(vals))
        jac = ca.MX(jac_sp, ca.mtimes(jac_sel, ca.vertcat(*sources)))
        self._jac_g = ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"],
                                  ["g", "jac_g_x"])

        # Hessian of the Lagrangian (upper triangle): slot blocks + propulsion/speed in q.
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", lay.ng)
        lam_int = ca.reshape(lam_g[gs["interference"]], K, N)
        lam_harv = ca.reshape(lam_g[gs["harvest"]], K, N)
        lam_energy = ca.reshape(lam_g[gs["energy"]], K, N)
        lam_pmax = ca.reshape(lam_g[gs["p_max"]], 1, N)
        weights = ca.vertcat(ca.repmat(lam_g[gs["bits"]], 1, N), lam_int, lam_harv,
                             lam_energy, lam_pmax, ca.repmat(lam_f, 1, N))
        hess_map = fns["hess"].map(N)(Z, par, glob, weights)
        hsp = fns["hess"].sparsity_out(0)
        hr, hc = (np.array(v) for v in hsp.get_triplet())
        nnz_h = hr.size
        h_rows = z_index[hr, :].T.ravel()
        h_cols = z_index[hc, :].T.ravel()
        keep = h_rows <= h_cols
        rows = [h_rows[keep]]
        cols = [h_cols[keep]]
        src = [np.arange(nnz_h * N)[keep]]
        vals = [np.ones(int(keep.sum()))]
        n_src = nnz_h * N
        sources = [hess_map.nz[:]]
        # S block of the quadratic forms: the Lagrangian holds -sum_k lam_(K+k) quad_k, whose
        # Hessian in column j of S is -2 A, A = sum_k lam_(K+k) E_k (the same A for all j).
        weighted = fns["quad_hess"].map(N)(ca.vertcat(lam_int, lam_harv), embedded)
        n_emb = (2 * M) ** 2
        pairs = [(a, b) for a in range(positions.size) for b in range(positions.size)
                 if pos_j[a] == pos_j[b] and a <= b]  # same column of S, upper triangle
        pa = np.array([a for a, _ in pairs])
        pb = np.array([b for _, b in pairs])
        local = pos_i[pa] + 2 * M * pos_i[pb]  # entry (i_a, i_b) of A, column-major
        for n in range(N):
            ga = z_index[s_offset + pa, n]
            gb = z_index[s_offset + pb, n]
            rows.append(np.minimum(ga, gb))
            cols.append(np.maximum(ga, gb))
            src.append(n_src + n * n_emb + local)
            vals.append(np.full(local.size, -2.0))
        sources.append(weighted.nz[:])
        n_src += n_emb * N
        if not lay.fixed:
            # flight i joins q[i-1] and q[i]; Hessian of c_i/2 ||q[i] - q[i-1]||^2 with
            # c_i = 2 (lam_f tau / t^2 + lam_speed_i / (V_max t)^2)
            flights = np.arange(N + 1)
            for coord in range(2):
                ahead = flights < N
                behind = flights >= 1
                both = ahead & behind
                a_idx = q_index[coord, flights[behind] - 1]
                b_idx = q_index[coord, flights[ahead]]
                rows += [b_idx, a_idx, q_index[coord, flights[both] - 1]]
                cols += [b_idx, a_idx, q_index[coord, flights[both]]]
                src += [n_src + flights[ahead], n_src + flights[behind], n_src + flights[both]]
                vals += [np.ones(ahead.sum()), np.ones(behind.sum()), -np.ones(both.sum())]
            lam_speed = lam_g[gs["speed"]]
            sources.append(2.0 * (lam_f * tau / t_move**2 + lam_speed * speed_scale))
            n_src += N + 1
        hess_sp, hess_sel = _assembly(lay.nx, lay.nx, np.concatenate(rows),
                                      np.concatenate(cols), np.concatenate(src), n_src,
                                      np.concatenate(vals))
        hess = ca.MX(hess_sp, ca.mtimes(hess_sel, ca.vertcat(*sources)))
        self._hess_lag = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                                     ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

        # Bounds (numeric, shape-only).
        lbx = np.full(lay.nx, -np.inf)
        ubx = np.full(lay.nx, np.inf)
        lbx[xs["P"]] = 0.0
        lbx[xs["E"]] = 0.0
        lbx[xs["y"]] = Y_LOWER
        self.lbx, self.ubx = lbx, ubx
        lbg = np.zeros(lay.ng)
        ubg = np.zeros(lay.ng)
        lbg[gs["bits"]], ubg[gs["bits"]] = 1.0, np.inf
        lbg[gs["p_max"]], ubg[gs["p_max"]] = -np.inf, 1.0
        if not lay.fixed:
            lbg[gs["speed"]], ubg[gs["speed"]] = -np.inf, 1.0
        self.lbg, self.ubg = lbg, ubg
        # Numerical evaluation of the CasADi expressions (tests, casadi_expressions).
        self._expr = ca.Function(
            "expressions", [x, p],
            [bits_fraction, (dt * harvested).T, objective, propulsion, E, g],
            ["x", "p"], ["bits_fraction", "harvested", "energy", "propulsion", "stored", "g"])

    def _make_solver(self, options: dict) -> ca.Function:
        global _BUILD_COUNT
        nlp = {"x": self._x, "p": self._p, "f": self._f, "g": self._g}
        opts = {"ipopt." + k: v for k, v in options.items()}
        opts.update({"print_time": False, "record_time": True, "error_on_fail": False,
                     "jac_g": self._jac_g, "hess_lag": self._hess_lag,
                     "expand": self.expand})
        solver = ca.nlpsol("joint_nlp", "ipopt", nlp, opts)
        _BUILD_COUNT += 1
        return solver

    def _warm_solver(self) -> ca.Function:
        with _SOLVE_LOCK:
            if self._warm is None:
                t0 = time.perf_counter()
                opts = dict(self.ipopt_options)
                opts.update(WARM_START_OPTIONS)
                self._warm = self._make_solver(opts)
                self.warm_build_time = time.perf_counter() - t0
            return self._warm

    # ------------------------------------------------------------- data
    def _check(self, scenario: Scenario) -> None:
        if scenario.shape != (self.K, self.M, self.N):
            raise ValueError(f"scenario shape {scenario.shape} does not match the solver's "
                             f"(K, M, N) = {(self.K, self.M, self.N)}")

    def parameters(self, scenario: Scenario, q: np.ndarray | None = None) -> np.ndarray:
        """NLP parameter vector p of a scenario (and, in fixed mode, the trajectory q (N, 2))."""
        self._check(scenario)
        s = scenario
        scal = [s.slot_time, s.B, s.L**2, s.eta, s.kappa, s.tau, s.t_move, s.v_max, s.p_max]
        parts = [_scenario_slot_params(s).reshape(-1, order="F"),
                 s.devices.T.reshape(-1, order="F"), s.R, scal, s.q_start, s.q_end]
        if self.fixed_trajectory:
            if q is None:
                raise ValueError("fixed-trajectory mode needs the trajectory q (N, 2)")
            q = np.asarray(q, float)
            if q.shape != (self.N, 2):
                raise ValueError(f"q has shape {q.shape}, expected {(self.N, 2)}")
            parts.append(q.T.reshape(-1, order="F"))
        return np.concatenate([np.asarray(v, float).ravel() for v in parts])

    def encode(self, scenario: Scenario, q, P, X, jitter: float = 0.0) -> np.ndarray:
        """Primal vector x of a decision (q, P, X), with consistent lifted y, w and E.

        Parameters
        ----------
        jitter : float
            If > 0, slots whose factor is (near) zero get a small full-rank factor with
            trace X = jitter W (V = 0 is a degenerate point of X = V V^H).
        """
        M = self.M
        q = np.asarray(q, float)
        P = np.maximum(np.asarray(P, float), 0.0)
        X = np.array(X, complex)
        if jitter > 0:
            tr = np.real(np.einsum("nii->n", X))
            for n in np.flatnonzero(tr < jitter):
                X[n] = X[n] + (jitter / M) * np.eye(M)
        s = _factor(X, self.layout.factor)
        coef = channel_coefficients(scenario)
        y = (np.real(np.einsum("nkij,nji->nk", coef.interference, X)) / coef.noise).T
        w = np.real(np.einsum("nkij,nji->nk", coef.harvest, X)).T
        r = 1.0 / (scenario.L**2 + np.sum((q[:, None, :] - scenario.devices[None]) ** 2, -1))
        harvested = scenario.eta * r * w.T
        E = np.cumsum(scenario.slot_time * (harvested - P), axis=0).T
        E = np.maximum(E, 0.0)
        blocks = {"q": q.T, "P": P.T, "S": s, "y": y, "w": w, "E": E}
        return np.concatenate([blocks[name].reshape(-1, order="F")
                               for name, _, _ in self.layout.x_blocks()])

    def decode(self, x: np.ndarray, q_fixed: np.ndarray | None = None):
        """(q (N, 2), P (N, K), X (N, M, M)) from a primal vector x."""
        x = np.asarray(x, float).ravel()
        sl = self.layout.x_slices()
        K, M, N = self.K, self.M, self.N

        def block(name: str, rows: int) -> np.ndarray:
            return x[sl[name]].reshape(rows, N, order="F")

        q = np.array(q_fixed, float) if self.fixed_trajectory else block("q", 2).T
        P = np.maximum(block("P", K).T, 0.0)
        X = _covariance(block("S", self.layout.n_s), M, self.layout.factor)
        return q, P, X

    def default_x0(self, scenario: Scenario, q0: np.ndarray) -> np.ndarray:
        """Default start: trajectory q0, X[n] = (START_TRACE_X / M) I (full rank, V != 0),
        P = START_POWER, lifted values and stored energy consistent (E clipped at 0)."""
        X = np.repeat((START_TRACE_X / self.M) * np.eye(self.M)[None], self.N, axis=0)
        P = np.full((self.N, self.K), START_POWER)
        return self.encode(scenario, q0, P, X.astype(complex))

    # ------------------------------------------------------------- solve
    def run(self, scenario: Scenario, x0: np.ndarray, *, q_fixed: np.ndarray | None = None,
            lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None,
            method: str = "joint", info: dict | None = None) -> Solution:
        """One IPOPT solve from x0 (warm-start variant when multipliers are given).

        Returns
        -------
        Solution
            ``status`` from :func:`casadi_uav.solution.verdict`; IPOPT's ``return_status`` in
            ``solver_status``; primal/dual vectors in ``info["nlp_x"]``, ``"nlp_lam_x"``,
            ``"nlp_lam_g"``; ``info["marginal_bit_cost"]`` (J/bit) and ``info["x_rank"]``;
            ``info["ipopt_wall_time"]`` (s, IPOPT call) and ``info["callback_wall_time"]``
            (s, of which in the NLP function/derivative evaluations).
        """
        self._check(scenario)
        p = self.parameters(scenario, q_fixed)
        warm = lam_x0 is not None and lam_g0 is not None
        solver = self._warm_solver() if warm else self._cold
        args = {"x0": x0, "p": p, "lbx": self.lbx, "ubx": self.ubx,
                "lbg": self.lbg, "ubg": self.ubg}
        if warm:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        with _SOLVE_LOCK:  # a CasADi solver is not thread-safe: one solve (+ stats) at a time
            t0 = time.perf_counter()
            out = solver(**args)
            solve_time = time.perf_counter() - t0
            stats = solver.stats()
        x = np.array(out["x"]).ravel()
        lam_g = np.array(out["lam_g"]).ravel()
        lam_x = np.array(out["lam_x"]).ravel()
        finite = bool(np.all(np.isfinite(x)))
        if finite:
            q, P, X = self.decode(x, q_fixed)
        else:  # a NaN start or evaluation error: report the start, never a solution
            q, P, X = self.decode(np.nan_to_num(np.asarray(x0, float)), q_fixed)
        gs = self.layout.g_slices()
        extra = dict(info or {})
        extra.update(
            nlp_x=x.tolist(), nlp_lam_x=lam_x.tolist(), nlp_lam_g=lam_g.tolist(),
            fixed_trajectory=self.fixed_trajectory, warm_started=warm,
            marginal_bit_cost=(-lam_g[gs["bits"]] / scenario.R).tolist(),
            x_rank=numerical_rank(X),
            # profile of this solve (s): IPOPT's wall time, of which in the NLP callbacks
            ipopt_wall_time=float(stats.get("t_wall_total", math.nan)),
            callback_wall_time=float(sum(v for k, v in stats.items()
                                         if k.startswith("t_wall_nlp"))),
        )
        status = "success" if (bool(stats.get("success", False)) and finite) else "feasible"
        sol = Solution(scenario=scenario, method=method, q=q, P=P, X=X, status=status,
                       solver_status=str(stats.get("return_status", "unknown")),
                       iterations=int(stats.get("iter_count", 0)),
                       build_time=self.warm_build_time if warm else self.build_time,
                       solve_time=solve_time, info=extra)
        if not finite:
            sol.status = "failed"
        return sol

    def expressions(self, scenario: Scenario, q, P, X) -> dict[str, np.ndarray]:
        """The CasADi expressions evaluated numerically at (q, P, X) (for cross-checks)."""
        x = self.encode(scenario, q, P, X)
        p = self.parameters(scenario, q if self.fixed_trajectory else None)
        out = self._expr(x=x, p=p)
        bits_fraction = np.array(out["bits_fraction"]).ravel()
        g = np.array(out["g"]).ravel()
        gs = self.layout.g_slices()
        return {
            "bits": bits_fraction * scenario.R,
            "harvested": np.array(out["harvested"]),
            "energy": float(out["energy"]),
            "propulsion_energy": float(out["propulsion"]),
            # Residuals of the lifting equalities y = tr(D X)/c and w = tr(G X), computed by
            # CasADi from the factor S (0 when the real-arithmetic expansion is right).
            "lifting_residual": {name: g[gs[name]] for name in ("interference", "harvest")},
        }


# --------------------------------------------------------------------------- cache
_CACHE: dict[tuple, JointNLP] = {}


def get_solver(K: int, M: int, N: int, fixed_trajectory: bool = False) -> JointNLP:
    """Cached :class:`JointNLP` with the default options (built once per shape and mode)."""
    key = (int(K), int(M), int(N), bool(fixed_trajectory))
    with _SOLVE_LOCK:
        if key not in _CACHE:
            _CACHE[key] = JointNLP(*key)
        return _CACHE[key]


def _nlp_for(scenario: Scenario, fixed: bool, ipopt_options: dict | None) -> JointNLP:
    """Cached solver of the scenario's shape; solvers with custom IPOPT options are cached
    too (by their options), so e.g. a diagnosis' many solves build once."""
    if not ipopt_options:
        return get_solver(scenario.K, scenario.M, scenario.N, fixed)
    key = (scenario.K, scenario.M, scenario.N, bool(fixed),
           tuple(sorted((str(k), repr(v)) for k, v in ipopt_options.items())))
    with _SOLVE_LOCK:
        if key not in _CACHE:
            _CACHE[key] = JointNLP(scenario.K, scenario.M, scenario.N, fixed, ipopt_options)
        return _CACHE[key]


def casadi_expressions(scenario: Scenario, q, P, X) -> dict[str, Any]:
    """Bits (K,), harvested energy per slot (N, K) (J) and total energy (J) from the CasADi
    expressions of the joint NLP, evaluated at (q, P, X) — for cross-checks with
    :func:`casadi_uav.evaluate`."""
    nlp = get_solver(scenario.K, scenario.M, scenario.N, False)
    return nlp.expressions(scenario, q, P, X)


def marginal_bit_cost(solution: Solution) -> np.ndarray:
    """dE*/dR_k, J/bit: minus the multiplier of (14a) (scaled by 1/R_k) divided by R_k."""
    return np.asarray(solution.info["marginal_bit_cost"], float)


# --------------------------------------------------------------------------- warm starts
def _warm_vectors(nlp: JointNLP, scenario: Scenario, warm: Solution,
                  q_fixed: np.ndarray | None):
    """(x0, lam_x0, lam_g0) for ``nlp`` from a previous solution (same or other mode)."""
    K, M, N = nlp.K, nlp.M, nlp.N
    if np.shape(warm.P) != (N, K) or np.shape(warm.X) != (N, M, M):
        raise ValueError(f"warm start has P {np.shape(warm.P)} and X {np.shape(warm.X)}, but "
                         f"the problem has (K, M, N) = {(K, M, N)}: P must be {(N, K)}, "
                         f"X {(N, M, M)}")
    info = warm.info or {}
    x = info.get("nlp_x")
    lam_x = info.get("nlp_lam_x")
    lam_g = info.get("nlp_lam_g")
    src_fixed = bool(info.get("fixed_trajectory", False))
    if x is None or lam_x is None or lam_g is None:
        return nlp.encode(scenario, warm.q if q_fixed is None else q_fixed, warm.P, warm.X,
                          jitter=1e-6), None, None
    x, lam_x, lam_g = (np.asarray(v, float) for v in (x, lam_x, lam_g))
    src = _Layout(nlp.K, nlp.M, nlp.N, src_fixed, nlp.layout.factor)
    if x.size != src.nx or lam_g.size != src.ng:
        # e.g. a result saved by a solver with another factor of X: keep its decision only
        return nlp.encode(scenario, warm.q if q_fixed is None else q_fixed, warm.P, warm.X,
                          jitter=1e-6), None, None
    if src_fixed == nlp.fixed_trajectory:
        return x, lam_x, lam_g
    nq = 2 * nlp.N
    if src_fixed:  # fixed -> joint: insert q, zero multipliers of q and of the speed rows
        q = np.asarray(warm.q, float).T.reshape(-1, order="F")
        return (np.concatenate([q, x]), np.concatenate([np.zeros(nq), lam_x]),
                np.concatenate([lam_g, np.zeros(nlp.N + 1)]))
    # joint -> fixed: drop q and the speed rows
    return x[nq:], lam_x[nq:], lam_g[: lam_g.size - (nlp.N + 1)]


# --------------------------------------------------------------------------- public API
def _better(a: Solution | None, b: Solution) -> Solution:
    """The better of two results: feasible beats infeasible, then lower energy."""
    if a is None:
        return b
    if b.ok != a.ok:
        return b if b.ok else a
    if not b.ok:
        return b if b.max_violation < a.max_violation else a
    return b if b.energy < a.energy else a


def _fixed_stage_pipeline(scenario: Scenario, q0: np.ndarray, ipopt_options: dict | None,
                          start_name: str) -> Solution:
    """Fallback start: fixed-trajectory solve on q0, then the joint NLP from its primal point.

    The joint solve is a cold IPOPT start (no multipliers) from the fixed-trajectory optimum,
    with slots where X[n] = 0 given a small full-rank factor (trace X = START_JITTER W), since
    V = 0 is a degenerate point of X = V V^H. If the fixed stage fails, the joint NLP starts
    from :meth:`JointNLP.default_x0` on q0.
    """
    fixed = solve_fixed_trajectory(scenario, q0, ipopt_options=ipopt_options)
    nlp = _nlp_for(scenario, False, ipopt_options)
    info = {"start": start_name, "start_strategy": "fixed_stage",
            "fixed_stage_status": fixed.solver_status,
            "fixed_stage_iterations": fixed.iterations}
    if fixed.ok:
        x0 = nlp.encode(scenario, q0, fixed.P, fixed.X, jitter=START_JITTER)
    else:
        x0 = nlp.default_x0(scenario, q0)
    sol = nlp.run(scenario, x0, info=info)
    sol.iterations += fixed.iterations
    sol.solve_time += fixed.solve_time
    return sol


def _pipeline(scenario: Scenario, q0: np.ndarray, ipopt_options: dict | None,
              start_name: str) -> Solution:
    """One start: the joint NLP directly from :meth:`JointNLP.default_x0` on q0; only if
    IPOPT does not succeed, the fixed-stage pipeline (:func:`_fixed_stage_pipeline`) too, and
    the better of the two is returned (iterations and solve times add up).

    Measured on seeds 0-49 of the paper scenario: the direct start needs a median 33 IPOPT
    iterations (max 60) against 65 (max 242) for the fixed-stage pipeline, succeeds on 50/50,
    and its energy is never above the pipeline's by more than 3e-9 (relative).
    """
    nlp = _nlp_for(scenario, False, ipopt_options)
    sol = nlp.run(scenario, nlp.default_x0(scenario, q0),
                  info={"start": start_name, "start_strategy": "direct"})
    if sol.status == "success":
        return sol
    fallback = _fixed_stage_pipeline(scenario, q0, ipopt_options, start_name)
    best = _better(sol, fallback)
    best.iterations = sol.iterations + fallback.iterations
    best.solve_time = sol.solve_time + fallback.solve_time
    best.info["direct_status"] = sol.solver_status
    return best


def solve_joint(scenario: Scenario, *, warm_start: Solution | None = None, starts: int = 1,
                seed: int = 0, q0: np.ndarray | None = None,
                ipopt_options: dict | None = None) -> Solution:
    """Solve problem (14) jointly in (q, P, X) with IPOPT.

    Parameters
    ----------
    scenario : Scenario
    warm_start : Solution, optional
        Previous result (any mode, possibly loaded from JSON): its primal and dual vectors
        start IPOPT in warm-start mode. Ignores ``starts`` and ``q0``.
    starts : int
        Number of starts: the default start, plus ``starts - 1`` random trajectories
        (:func:`casadi_uav.trajectories.random_trajectory`, ``default_rng(seed)``). The best
        feasible result is returned, so it is never worse than ``starts=1``.
    seed : int
        Seed of the random trajectories.
    q0 : ndarray, shape (N, 2), optional
        Initial trajectory of the default start, m (default: the straight line q_ui -> q_uf).
    ipopt_options : dict, optional
        Overrides of :data:`DEFAULT_IPOPT_OPTIONS` (a separate, uncached solver is built).

    Returns
    -------
    Solution
        Method ``"joint"``; ``info["start"]`` names the start that won.
    """
    if starts < 1:
        raise ValueError(f"starts = {starts!r} must be >= 1")
    if _certified_infeasible(scenario):
        return _not_started(scenario, "joint")
    nlp = _nlp_for(scenario, False, ipopt_options)
    if warm_start is not None:
        x0, lam_x0, lam_g0 = _warm_vectors(nlp, scenario, warm_start, None)
        warm = nlp.run(scenario, x0, lam_x0=lam_x0, lam_g0=lam_g0,
                       info={"start": "warm_start"})
        if warm.status == "success":
            return warm
        # A failed warm start (e.g. a far neighbour in a sweep) must not lose the point: fall
        # back to the default cold start and keep the better result.
        cold = _pipeline(scenario, straight_line(scenario), ipopt_options, "default")
        cold.info["warm_start_status"] = warm.solver_status
        best = _better(warm, cold)
        best.iterations = warm.iterations + cold.iterations
        best.solve_time = warm.solve_time + cold.solve_time
        return explain_failure(best)
    q_default = straight_line(scenario) if q0 is None else np.asarray(q0, float)
    best = _pipeline(scenario, q_default, ipopt_options,
                     "default" if q0 is None else "q0")
    rng = np.random.default_rng(seed)
    total_iters, total_time = best.iterations, best.solve_time
    for i in range(1, starts):
        cand = _pipeline(scenario, random_trajectory(scenario, rng), ipopt_options,
                         f"random_{i}")
        total_iters += cand.iterations
        total_time += cand.solve_time
        best = _better(best, cand)
    if starts > 1:
        best.info["starts"] = starts
        best.info["total_iterations"] = total_iters
        best.info["total_solve_time"] = total_time
    return explain_failure(best)  # "infeasible" only when the certified bound proves it


def _certified_infeasible(scenario: Scenario) -> bool:
    """True when :mod:`casadi_uav.diagnosis` proves (14) infeasible without solving."""
    return bool(certified_short_devices(scenario)) or not trajectory_possible(scenario)


def _not_started(scenario: Scenario, method: str) -> Solution:
    """Status "infeasible" with the certified diagnosis; IPOPT is not run (issue 7)."""
    N, K, M = scenario.N, scenario.K, scenario.M
    return explain_failure(Solution(
        scenario=scenario, method=method, q=straight_line(scenario), P=np.zeros((N, K)),
        X=np.zeros((N, M, M), complex), status="failed",
        solver_status="not started: certified infeasible"))


def solve_fixed_trajectory(scenario: Scenario, q: np.ndarray, *,
                           warm_start: Solution | None = None,
                           ipopt_options: dict | None = None,
                           method: str = "fixed_trajectory") -> Solution:
    """Optimal P and X of problem (14) for a given trajectory q (fixed-trajectory mode).

    Parameters
    ----------
    scenario : Scenario
    q : ndarray, shape (N, 2)
        Hover points, m (must satisfy the speed limit (14d) for a feasible result).
    warm_start : Solution, optional
        Previous result (same trajectory preferred) for a warm start.
    ipopt_options : dict, optional
    method : str
        Name stored in the returned :class:`Solution`.

    Returns
    -------
    Solution
    """
    q = np.asarray(q, float)
    nlp = _nlp_for(scenario, True, ipopt_options)
    if warm_start is not None:
        x0, lam_x0, lam_g0 = _warm_vectors(nlp, scenario, warm_start, q)
        return nlp.run(scenario, x0, q_fixed=q, lam_x0=lam_x0, lam_g0=lam_g0, method=method,
                       info={"start": "warm_start"})
    return nlp.run(scenario, nlp.default_x0(scenario, q), q_fixed=q, method=method,
                   info={"start": "default"})


def solve_benchmark(scenario: Scenario, name: str) -> Solution:
    """Energy of a benchmark trajectory of Section IV with optimal P and X.

    Parameters
    ----------
    scenario : Scenario
    name : {"benchmark1", "benchmark2"}

    Returns
    -------
    Solution
        Method ``name``; the fixed-trajectory optimum on that trajectory.
    """
    if name not in ("benchmark1", "benchmark2"):
        raise ValueError(f"unknown benchmark {name!r}; use 'benchmark1' or 'benchmark2'")
    return solve_fixed_trajectory(scenario, TRAJECTORIES[name](scenario), method=name)
