"""The physical model of Sections II-III and the one independent evaluator of problem (14).

NumPy only. Every solver's result is re-checked here (:func:`evaluate`); a result is called
feasible only if the :class:`Report` says so. The formulas are written directly from the
paper's definitions (zero forcing, diag, traces), independently of the coefficient matrices
that the CasADi and cvxpy builders use (:mod:`casadi_uav.channel`).

Conventions (docs/formulation.md, section 1): h_k[n] = ``scenario.h[n, k]``;
W[n] = X[n] + kappa diag(X[n]); the received RF power of (11) is r h^T W conj(h) (real; the
paper prints h^T W h, which is not real for complex h), and the harvested power is
Phi(p_in) of the scenario's harvester: eta p_in (linear, the paper) or the logistic model.

Two designs are evaluated (:func:`evaluate`): the paper's full-duplex UAV (charging and
receiving at once in every slot), and the half-duplex baseline (``alpha`` given: slot n is
split into a WPT part alpha[n] (T/N) and an upload part (1 - alpha[n]) (T/N);
docs/formulation.md, section 7.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scenario import Harvester, Scenario

__all__ = [
    "Report",
    "evaluate",
    "path_gain",
    "zero_forcing",
    "distorted_covariance",
    "sinr",
    "harvested_power",
    "received_power",
    "harvest_function",
    "logistic",
    "wpt_power",
    "flight_lengths",
    "propulsion_energy",
    "uploaded_bits",
    "full_trajectory",
    "check_decision",
    "FEASIBILITY_TOL",
    "VIOLATION_UNITS",
]


def full_trajectory(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Trajectory with its fixed ends (14c): q[0] = q_ui, q[1..N], q[N+1] = q_uf.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N + 2, 2), m
    """
    return np.vstack([scenario.q_start[None, :], np.asarray(q, float), scenario.q_end[None, :]])


def path_gain(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Free-space path gain r_k[n] = 1 / (L^2 + ||q[n] - q_k||^2), eq. (1).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N, K), 1/m^2
    """
    q = np.asarray(q, float)
    d2 = np.sum((q[:, None, :] - scenario.devices[None, :, :]) ** 2, axis=-1)
    return 1.0 / (scenario.L**2 + d2)


def zero_forcing(h: np.ndarray) -> np.ndarray:
    """Zero-forcing receivers Z[n] = (H^H H)^{-1} H^H, eq. (7).

    Parameters
    ----------
    h : array of complex, shape (N, K, M)
        ``h[n, k]`` is h_k[n].

    Returns
    -------
    numpy.ndarray of complex, shape (N, K, M)
        ``Z[n, k]`` is the row z_k[n]; z_k[n] h_j[n] = 1 if j = k else 0.
    """
    H = np.swapaxes(np.asarray(h, complex), 1, 2)  # (N, M, K): columns h_k
    HH = np.conj(np.swapaxes(H, 1, 2))  # (N, K, M)
    return np.linalg.solve(HH @ H, HH)


def distorted_covariance(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """W[n] = X[n] + kappa diag(X[n]): covariance of x + e_out, eqs. (4) and (6a).

    Parameters
    ----------
    scenario : Scenario
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray of complex, shape (N, M, M), W
    """
    X = np.asarray(X, complex)
    diag = np.einsum("nii->ni", X)
    W = X.copy()
    idx = np.arange(scenario.M)
    W[:, idx, idx] += scenario.kappa * diag
    return W


def _interference_plus_noise(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """Denominator of (9): z_k (H_u E_out H_u^H + sigma^2 I + E_in) z_k^H, shape (N, K), W.

    E_out = kappa diag(X) (4); E_in = beta diag(H_u W H_u^H), the approximation (6).
    """
    Z = zero_forcing(scenario.h)
    Hu = scenario.H_si
    X = np.asarray(X, complex)
    M = scenario.M
    eye = np.eye(M)
    E_out = scenario.kappa * np.einsum("nii->ni", X)[:, :, None] * eye  # (N, M, M)
    W = distorted_covariance(scenario, X)
    HWH = Hu @ W @ np.conj(np.swapaxes(Hu, 1, 2))
    E_in = scenario.beta * np.einsum("nii->ni", HWH)[:, :, None] * eye
    C = Hu @ E_out @ np.conj(np.swapaxes(Hu, 1, 2)) + scenario.sigma2 * eye + E_in
    return np.real(np.einsum("nkm,nml,nkl->nk", Z, C, np.conj(Z)))


def sinr(scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """SINR_k[n] of eq. (9) with the zero-forcing receiver (7).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    P : array, shape (N, K)
        Device transmit powers P_k[n], W.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances X[n], W.

    Returns
    -------
    numpy.ndarray, shape (N, K), dimensionless
    """
    Z = zero_forcing(scenario.h)
    gain = np.abs(np.einsum("nkm,nkm->nk", Z, scenario.h)) ** 2  # |z_k h_k|^2 = 1 under ZF
    r = path_gain(scenario, q)
    return np.asarray(P, float) * r * gain / _interference_plus_noise(scenario, X)


def _received_quadratic(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """h_k^T W conj(h_k), shape (N, K), W (the received power of (11) before path loss)."""
    W = distorted_covariance(scenario, X)
    h = scenario.h
    return np.real(np.einsum("nkm,nml,nkl->nk", h, W, np.conj(h)))


def received_power(scenario: Scenario, q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Received RF power p_in,k[n] = r_k h_k^T W conj(h_k) of (11), before harvesting.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray, shape (N, K), W
    """
    return path_gain(scenario, q) * _received_quadratic(scenario, X)


def logistic(z: np.ndarray) -> np.ndarray:
    """The logistic function 1 / (1 + exp(-z)), written as (1 + tanh(z / 2)) / 2 (no overflow).

    Parameters
    ----------
    z : array_like

    Returns
    -------
    numpy.ndarray
    """
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, float)))


def harvest_function(harvester: Harvester, eta: float, p_in: np.ndarray) -> np.ndarray:
    """Harvested power Phi(p_in) of a device, W (docs/formulation.md, section 7.2).

    Parameters
    ----------
    harvester : Harvester
        ``"linear"``: Phi = eta p_in (11); ``"logistic"``:
        Phi = p_sat (logistic(a (p_in - b)) - Omega) / (1 - Omega), Omega = logistic(-a b).
    eta : float
        Efficiency of the linear model (dimensionless).
    p_in : array_like
        Received RF power, W.

    Returns
    -------
    numpy.ndarray, W (0 at p_in = 0, increasing; below p_sat for the logistic model)
    """
    p_in = np.asarray(p_in, float)
    if harvester.linear:
        return eta * p_in
    omega = logistic(-harvester.a * harvester.b)
    return harvester.p_sat * (logistic(harvester.a * (p_in - harvester.b)) - omega) / (1.0
                                                                                      - omega)


def harvested_power(scenario: Scenario, q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Harvested power P_hp,k[n] = Phi(r_k h_k^T W conj(h_k)), eq. (11) with the scenario's
    harvester (linear: eta r_k h_k^T W conj(h_k)).

    Deviation: the paper prints h^T W h, which is complex; E|y_k|^2 from (10) is
    h^T W conj(h), which is real (docs/formulation.md, section 6).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray, shape (N, K), W
    """
    quad = _received_quadratic(scenario, X)
    if scenario.harvester.linear:  # the paper's (11), in this exact order of operations
        return scenario.eta * path_gain(scenario, q) * quad
    return harvest_function(scenario.harvester, scenario.eta, path_gain(scenario, q) * quad)


def wpt_power(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """P_wpt[n] = trace(X[n] + kappa diag X[n]) = (1 + kappa) trace X[n], eq. (13).

    Parameters
    ----------
    scenario : Scenario
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray, shape (N,), W
    """
    return (1.0 + scenario.kappa) * np.real(np.einsum("nii->n", np.asarray(X, complex)))


def flight_lengths(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Lengths ||q[n+1] - q[n]|| of the N + 1 flights, n = 0..N (eqs. (12), (14c)).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N + 1,), m
    """
    full = full_trajectory(scenario, q)
    return np.linalg.norm(np.diff(full, axis=0), axis=1)


def propulsion_energy(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """E_p[n] = tau ||q[n+1] - q[n]||^2 / t^2 for the N + 1 flights, eq. (12).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N + 1,), J
    """
    return scenario.tau * flight_lengths(scenario, q) ** 2 / scenario.t_move**2


def half_duplex_sinr(scenario: Scenario, q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """SINR_k[n] of the upload part of a half-duplex slot: the UAV is silent, so (9) has no
    self-interference and no transmit distortion: P_k r_k / (sigma^2 ||z_k||^2).

    It equals :func:`sinr` with X[n] = 0 (docs/formulation.md, section 7.1).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    P : array, shape (N, K)
        Upload powers during the upload part, W.

    Returns
    -------
    numpy.ndarray, shape (N, K), dimensionless
    """
    silent = np.zeros((scenario.N, scenario.M, scenario.M), complex)
    return sinr(scenario, q, P, silent)


def uploaded_bits(scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
                  alpha: np.ndarray | None = None) -> np.ndarray:
    """Bits per device, left side of (14a): sum_n (T/N) B log2(1 + SINR_k[n]) (full duplex),
    or sum_n (1 - alpha[n]) (T/N) B log2(1 + SINR_k[n]) of the upload parts (half duplex).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    P : array, shape (N, K)
        Device powers, W.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.
    alpha : array, shape (N,), optional
        Half duplex: the WPT fraction of each slot (dimensionless, in [0, 1]).

    Returns
    -------
    numpy.ndarray, shape (K,), bit
    """
    if alpha is None:
        return scenario.slot_time * scenario.B * np.sum(np.log2(1.0 + sinr(scenario, q, P, X)),
                                                        0)
    upload = (1.0 - np.asarray(alpha, float))[:, None]
    rate = np.log2(1.0 + half_duplex_sinr(scenario, q, P))
    return scenario.slot_time * scenario.B * np.sum(upload * rate, 0)


def check_decision(scenario: Scenario, q, P, X, alpha=None):
    """Convert and validate a decision (q, P, X[, alpha]); raise ``ValueError`` on bad shape or
    NaN. Returns the arrays (alpha only when given)."""
    K, M, N = scenario.shape
    out = []
    fields = [("q", q, float, (N, 2)), ("P", P, float, (N, K)), ("X", X, complex, (N, M, M))]
    if alpha is not None:
        fields.append(("alpha", alpha, float, (N,)))
    for name, value, dtype, shape in fields:
        try:
            arr = np.array(value, dtype=dtype)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a numeric array: {exc}") from None
        if arr.shape != shape:
            raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        out.append(arr)
    return tuple(out)


#: Tolerance at which the evaluator calls a point feasible (every violation, in the units of
#: :data:`VIOLATION_UNITS`). The package's own: a tolerance stored in a file is never used.
FEASIBILITY_TOL = 1e-6

#: Units of each entry of :attr:`Report.violations`.
VIOLATION_UNITS = {
    "bits": "fraction of R_k (14a)",
    "energy_causality": "J (14b)",
    "speed": "m/s (14d)",
    "p_max": "W (14d)",
    "X_hermitian": "W, max |X - X^H|",
    "X_psd": "W, -min eigenvalue",
    "P_nonnegative": "W, -min P",
    "alpha_range": "distance of the WPT fractions alpha[n] from [0, 1] (half duplex only)",
}


@dataclass
class Report:
    """What :func:`evaluate` finds for a decision (q, P, X). Energies in J, powers in W.

    Attributes
    ----------
    energy, propulsion_energy, wpt_energy : float
        Objective of (14) and its two parts, J.
    propulsion_per_flight : ndarray, shape (N + 1,)
        E_p[n], J.
    wpt_power : ndarray, shape (N,)
        P_wpt[n], W.
    bits : ndarray, shape (K,)
        Uploaded bits, bit.
    sinr : ndarray, shape (N, K)
        SINR (9), clipped at 0 (only a non-PSD X can make it negative).
    harvested, spent : ndarray, shape (N, K)
        Energy harvested (T/N) P_hp,k[n] and spent (T/N) P_k[n] in each slot, J.
    stored_energy : ndarray, shape (N, K)
        Cumulative harvested minus spent energy after each slot, J (>= 0 by (14b)).
    speed : ndarray, shape (N + 1,)
        Speed of each flight, m/s.
    violations : dict of str to float
        Worst violation (>= 0) of each constraint, units in ``VIOLATION_UNITS``.
    alpha : ndarray, shape (N,), or None
        Half duplex: the WPT fraction of each slot; None for the full-duplex design.
    """

    energy: float
    propulsion_energy: float
    wpt_energy: float
    propulsion_per_flight: np.ndarray
    wpt_power: np.ndarray
    bits: np.ndarray
    sinr: np.ndarray
    harvested: np.ndarray
    spent: np.ndarray
    stored_energy: np.ndarray
    speed: np.ndarray
    violations: dict = field(default_factory=dict)
    alpha: np.ndarray | None = None

    @property
    def max_violation(self) -> float:
        """Largest entry of :attr:`violations` (a NaN entry counts as +inf)."""
        values = np.array(list(self.violations.values()), dtype=float)
        return float(np.max(np.where(np.isnan(values), np.inf, values)))

    def feasible(self, tol: float = FEASIBILITY_TOL) -> bool:
        """True when every constraint of (14) holds to ``tol`` (in the units of each)."""
        return self.max_violation <= tol

    def worst_constraint(self) -> str:
        """Name of the constraint with the largest violation (a NaN entry counts as +inf)."""
        return max(self.violations,
                   key=lambda name: np.inf if np.isnan(self.violations[name])
                   else self.violations[name])

    def to_dict(self) -> dict:
        """Plain-Python (JSON-ready) copy."""
        out = {}
        for key, value in self.__dict__.items():
            if key == "alpha" and value is None:
                continue
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        out["max_violation"] = self.max_violation
        return out


def evaluate(scenario: Scenario, q, P, X, alpha=None) -> Report:
    """Evaluate a decision of problem (14): energy, bits and every constraint.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points q_u[1..N], m (q[0] = q_ui and q[N+1] = q_uf are fixed, (14c)).
    P : array, shape (N, K)
        Device transmit powers, W (half duplex: during the upload part of each slot).
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W (half duplex: during the WPT part of each slot).
    alpha : array, shape (N,), optional
        Half-duplex design (docs/formulation.md, section 7.1): slot n spends alpha[n] T/N on
        WPT (no upload) and (1 - alpha[n]) T/N on uploads (the UAV silent: no
        self-interference). None: the paper's full-duplex design.

    Returns
    -------
    Report

    Raises
    ------
    ValueError
        If an array has the wrong shape or contains NaN/inf.
    """
    if alpha is not None:
        return _evaluate_half_duplex(scenario, *check_decision(scenario, q, P, X, alpha))
    q, P, X = check_decision(scenario, q, P, X)
    dt = scenario.slot_time
    # Evaluate the physics on the Hermitian part and report asymmetry as its own violation.
    Xh = 0.5 * (X + np.conj(np.swapaxes(X, 1, 2)))
    Pplus = np.maximum(P, 0.0)
    Ep = propulsion_energy(scenario, q)
    p_wpt = wpt_power(scenario, Xh)
    # A non-PSD X (reported as X_psd) can make the denominator of (9) negative; clip the SINR
    # at 0 (no credit) so bits stay finite (log2 of a negative number was NaN).
    s = np.maximum(sinr(scenario, q, Pplus, Xh), 0.0)
    bits = dt * scenario.B * np.sum(np.log2(1.0 + s), axis=0)
    harvested = dt * harvested_power(scenario, q, Xh)
    spent = dt * P
    stored = np.cumsum(harvested - spent, axis=0)
    speed = flight_lengths(scenario, q) / scenario.t_move
    min_eig = float(np.min(np.linalg.eigvalsh(Xh))) if X.size else 0.0
    violations = {
        "bits": float(np.max(np.maximum(0.0, (scenario.R - bits) / scenario.R))),
        "energy_causality": float(max(0.0, -np.min(stored))),
        "speed": float(max(0.0, np.max(speed - scenario.v_max))),
        "p_max": float(max(0.0, np.max(p_wpt - scenario.p_max))),
        "X_hermitian": float(np.max(np.abs(X - np.conj(np.swapaxes(X, 1, 2))))),
        "X_psd": float(max(0.0, -min_eig)),
        "P_nonnegative": float(max(0.0, -np.min(P))),
    }
    return Report(
        energy=float(np.sum(Ep) + dt * np.sum(p_wpt)),
        propulsion_energy=float(np.sum(Ep)),
        wpt_energy=float(dt * np.sum(p_wpt)),
        propulsion_per_flight=Ep,
        wpt_power=p_wpt,
        bits=bits,
        sinr=s,
        harvested=harvested,
        spent=spent,
        stored_energy=stored,
        speed=speed,
        violations=violations,
    )


def _evaluate_half_duplex(scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
                          alpha: np.ndarray) -> Report:
    """:func:`evaluate` of the half-duplex design (docs/formulation.md, section 7.1).

    Per slot n (dt = T/N): bits (1 - alpha) dt B log2(1 + P r / (sigma^2 ||z||^2)); harvest
    alpha dt Phi(p_in(X)); spent (1 - alpha) dt P; WPT energy alpha dt (1 + kappa) trace X;
    the cap (1 + kappa) trace X <= P_max applies in slots with a WPT part (alpha > 0).
    Fractions are clipped to [0, 1] for the physics; leaving it is the violation
    ``alpha_range``.
    """
    dt = scenario.slot_time
    Xh = 0.5 * (X + np.conj(np.swapaxes(X, 1, 2)))
    a = np.clip(alpha, 0.0, 1.0)
    upload = 1.0 - a
    Pplus = np.maximum(P, 0.0)
    Ep = propulsion_energy(scenario, q)
    p_peak = wpt_power(scenario, Xh)  # power during the WPT part, W
    p_wpt = a * p_peak  # slot-average WPT power, W
    s = half_duplex_sinr(scenario, q, Pplus)
    bits = dt * scenario.B * np.sum(upload[:, None] * np.log2(1.0 + s), axis=0)
    harvested = dt * a[:, None] * harvested_power(scenario, q, Xh)
    spent = dt * upload[:, None] * P
    stored = np.cumsum(harvested - spent, axis=0)
    speed = flight_lengths(scenario, q) / scenario.t_move
    min_eig = float(np.min(np.linalg.eigvalsh(Xh))) if X.size else 0.0
    charging = a > 0
    p_over = float(np.max(p_peak[charging] - scenario.p_max)) if np.any(charging) else 0.0
    violations = {
        "bits": float(np.max(np.maximum(0.0, (scenario.R - bits) / scenario.R))),
        "energy_causality": float(max(0.0, -np.min(stored))),
        "speed": float(max(0.0, np.max(speed - scenario.v_max))),
        "p_max": float(max(0.0, p_over)),
        "X_hermitian": float(np.max(np.abs(X - np.conj(np.swapaxes(X, 1, 2))))),
        "X_psd": float(max(0.0, -min_eig)),
        "P_nonnegative": float(max(0.0, -np.min(P))),
        "alpha_range": float(max(0.0, -np.min(alpha), np.max(alpha) - 1.0)),
    }
    return Report(
        energy=float(np.sum(Ep) + dt * np.sum(p_wpt)),
        propulsion_energy=float(np.sum(Ep)),
        wpt_energy=float(dt * np.sum(p_wpt)),
        propulsion_per_flight=Ep,
        wpt_power=p_wpt,
        bits=bits,
        sinr=s,
        harvested=harvested,
        spent=spent,
        stored_energy=stored,
        speed=speed,
        violations=violations,
        alpha=alpha,
    )
