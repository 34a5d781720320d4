"""Certified (solver-free) bounds of problem (14), and the record of what is known about it.

Everything here is proved without a solver and holds at every point the evaluator accepts
(violations <= the tolerance delta = :data:`casadi_uav.model.FEASIBILITY_TOL`):

* :func:`trajectory_possible` -- some trajectory meets (14c)-(14d) at all;
* :func:`path_gain_upper` -- the largest path gain (1) any speed-feasible trajectory reaches;
* :func:`certified_bits_upper` -- an upper bound on the bits each device can upload
  (docs/formulation.md, section 5: reach, harvest, causality at n = N, SINR, water-filling);
* :func:`certified_energy_balance` -- the upload energy all devices together need against
  the most one beam can let them harvest (section 5.1, step 6; linear harvester);
* :func:`certified_lower_bound` -- proved lower bounds on the P_max and T any feasible
  scenario needs (within their accepted ranges);
* :func:`certified_energy_lower` -- a lower bound on the total UAV energy (propulsion), so a
  battery below it is proved too small (:func:`battery_short`; fixed and free durations).

A bound below R_k (1 - delta), no possible trajectory, or a battery below the energy bound
proves (14) infeasible
(:func:`certified_infeasible`). :class:`Diagnosis` records what is known about a scenario:
the certified numbers from here and, filled in by :func:`casadi_uav.diagnosis.diagnose`,
the VERIFIED ones that need a solver (an evaluator-accepted point exists). A solver failure
proves nothing; it only steers the searches.

The paper has no infeasibility analysis; this module is ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .channel import channel_coefficients
from .model import FEASIBILITY_TOL
from .propulsions import QuadraticPropulsion, RotaryWingPropulsion
from .scenario import SCALAR_RANGES, Scenario

__all__ = ["Diagnosis", "certified_diagnosis", "certified_infeasible", "certified_bits_upper",
           "certified_energy_balance", "certified_short_devices", "certified_lower_bound",
           "trajectory_possible", "water_filling_energy", "balance_fraction_upper",
           "energy_balance_fields", "certified_energy_lower", "battery_short",
           "battery_message"]

#: Relative margin added to the certified bound for floating-point round-off (dimensionless).
ROUNDOFF_MARGIN = 1e-9
#: Bisection steps of :func:`certified_lower_bound` (geometric, then arithmetic).
_CERTIFIED_STEPS = 200


# --------------------------------------------------------------------------- certified bound
def trajectory_possible(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> bool:
    """Whether some trajectory meets (14c)-(14d): ||q_uf - q_ui|| <= (N + 1) v t.

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Speed tolerance of the evaluator, m/s (v = v_max + tol).

    Returns
    -------
    bool
    """
    reach = (scenario.N + 1) * (scenario.v_max + tol) * scenario.t_move
    return float(np.linalg.norm(scenario.q_end - scenario.q_start)) <= reach


def path_gain_upper(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> np.ndarray:
    """Upper bound r_up[n, k] on the path gain (1) at any trajectory meeting (14c)-(14d).

    Step 1 of docs/formulation.md, section 5: q[n] lies within n v t of q_ui and
    (N + 1 - n) v t of q_uf
    (v = v_max + tol), so its distance to device k is at least
    max(0, ||q_k - q_ui|| - n v t, ||q_k - q_uf|| - (N + 1 - n) v t).

    Returns
    -------
    numpy.ndarray, shape (N, K), 1/m^2 (every entry <= 1 / L^2)
    """
    step = (scenario.v_max + tol) * scenario.t_move
    n = np.arange(1, scenario.N + 1)[:, None]
    from_start = np.linalg.norm(scenario.devices - scenario.q_start, axis=1)[None, :]
    from_end = np.linalg.norm(scenario.devices - scenario.q_end, axis=1)[None, :]
    d_lo = np.maximum(0.0, np.maximum(from_start - n * step,
                                      from_end - (scenario.N + 1 - n) * step))
    return 1.0 / (scenario.L**2 + d_lo**2)


def water_filling_bits(gains: np.ndarray, energy: float, slot_time: float,
                       bandwidth: float) -> float:
    """max sum_n dt B log2(1 + a_n P_n) s.t. sum_n dt P_n <= E, P_n >= 0 (water-filling).

    Closed form: sort 1/a_n ascending; with m active slots the water level is
    mu = (E / dt + sum_{i<=m} 1/a_i) / m, valid when 1/a_m < mu (and mu <= 1/a_{m+1}); the
    value is dt B sum_{i<=m} log2(mu a_i).

    Parameters
    ----------
    gains : array, shape (N,)
        SINR per watt a_n, 1/W (>= 0; +inf gives an infinite value).
    energy : float
        Energy budget E, J.
    slot_time : float
        dt, s.
    bandwidth : float
        B, Hz.

    Returns
    -------
    float
        Bits, bit (0 when E <= 0 or every a_n = 0).
    """
    a = np.asarray(gains, float).ravel()
    if np.any(np.isinf(a)):
        return math.inf
    a = a[a > 0]
    if energy <= 0 or a.size == 0:
        return 0.0
    inv = np.sort(1.0 / a)
    budget = energy / slot_time  # sum of P_n, W
    cumulative = np.cumsum(inv)
    m_active = 1
    for m in range(1, inv.size + 1):
        mu = (budget + cumulative[m - 1]) / m
        if mu > inv[m - 1]:
            m_active = m
        else:
            break
    mu = (budget + cumulative[m_active - 1]) / m_active
    return float(slot_time * bandwidth * np.sum(np.log2(mu / inv[:m_active])))


def water_filling_energy(gains: np.ndarray, bits: float, slot_time: float,
                         bandwidth: float) -> float:
    """min sum_n dt p_n s.t. sum_n dt B log2(1 + a_n p_n) >= bits, p_n >= 0: the inverse of
    :func:`water_filling_bits`.

    Closed form: sort 1/a_n ascending; with m active slots the water level is
    log2 mu = (bits / (dt B) + sum_{i<=m} log2(1/a_i)) / m, valid when 1/a_m < mu <= 1/a_{m+1};
    the energy is dt sum_{i<=m} (mu - 1/a_i).

    Parameters
    ----------
    gains : array, shape (N,)
        SINR per watt a_n, 1/W (>= 0; +inf makes any demand free).
    bits : float
        Demand, bit (<= 0: no energy).
    slot_time : float
        dt, s.
    bandwidth : float
        B, Hz.

    Returns
    -------
    float
        Energy, J (inf when every a_n = 0 and bits > 0).
    """
    a = np.asarray(gains, float).ravel()
    if bits <= 0 or np.any(np.isinf(a)):
        return 0.0
    a = a[a > 0]
    if a.size == 0:
        return math.inf
    inv = np.sort(1.0 / a)
    m = np.arange(1, inv.size + 1)
    log_mu = (bits / (slot_time * bandwidth) + np.cumsum(np.log2(inv))) / m
    with np.errstate(over="ignore"):  # a level beyond float range is never the valid one
        mu = np.exp2(log_mu)
    upper = np.append(inv[1:], math.inf)
    valid = np.flatnonzero((mu > inv) & (mu <= upper))
    i = int(valid[0]) if valid.size else inv.size - 1
    return float(slot_time * (m[i] * mu[i] - np.sum(inv[:m[i]])))


def certified_bits_upper(scenario: Scenario, tol: float = FEASIBILITY_TOL, *,
                         unlimited_power: bool = False) -> np.ndarray:
    """Certified upper bound on the bits each device can upload, (14a) (docs/formulation.md,
    section 5).

    Valid at every (q, P, X) whose evaluator violations are all <= ``tol``, for the
    full-duplex design and the half-duplex one (section 7.1: only the WPT part of a slot
    harvests, the upload part has no interference, so both steps of the bound stay upper
    bounds), and for both harvesters (the harvest per slot is at most
    (T/N) Phi(p_in,max), and Phi <= p_sat for the logistic model): if
    ``certified_bits_upper(s)[k] < s.R[k] * (1 - tol)``, no such point exists.

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance delta (units of ``model.VIOLATION_UNITS``).
    unlimited_power : bool
        Bound the limit P_max -> infinity instead (finite only for a saturating harvester:
        each slot then harvests at most (T/N) p_sat).

    Returns
    -------
    numpy.ndarray, shape (K,), bit
        All zeros when no trajectory meets (14c)-(14d) (then nothing is feasible).
    """
    K, M, N = scenario.shape
    if not trajectory_possible(scenario, tol):
        return np.zeros(K)
    dt = scenario.slot_time
    coef = channel_coefficients(scenario)
    r_up = path_gain_upper(scenario, tol)  # (N, K)
    lam_harvest = np.linalg.eigvalsh(coef.harvest)[..., -1]  # (N, K), lambda_max(G_k[n])
    trace_cap = (scenario.p_max + tol) / (1.0 + scenario.kappa) + M * tol  # W, step 2
    harvester = scenario.harvester  # its bound terms (casadi_uav.harvesters.Harvester)
    if unlimited_power:
        saturation = harvester.saturation_power()
        if saturation is None:
            return np.full(K, math.inf)
        harvest_cap = dt * np.full((N, K), saturation)
    else:  # Phi is increasing: the largest received power gives the largest harvest
        harvest_cap = harvester.harvest_cap(dt, r_up, np.maximum(lam_harvest, 0.0), trace_cap,
                                            scenario.eta)
    energy = np.sum(harvest_cap, axis=0) + tol * (1.0 + N * dt)  # E_k, J (step 3)
    sinr_per_watt = _upload_gains(scenario, tol, coef, r_up)  # step 4
    bits = np.array([water_filling_bits(sinr_per_watt[:, k], float(energy[k]), dt,
                                        scenario.B) for k in range(K)])
    return bits * (1.0 + ROUNDOFF_MARGIN)


def _upload_gains(scenario: Scenario, tol: float, coef, r_up: np.ndarray) -> np.ndarray:
    """a_k[n] of step 4 (section 5.1): the SINR per watt at any accepted point, 1/W, (N, K)
    (``r_up``: :func:`path_gain_upper`)."""
    M = scenario.M
    lam_interf = np.linalg.eigvalsh(coef.interference)[..., -1]  # lambda_max(D_k[n])
    noise_floor = coef.noise - M * tol * np.maximum(lam_interf, 0.0)
    with np.errstate(divide="ignore"):
        return np.where(noise_floor > 0, r_up * coef.gain / noise_floor, np.inf)


def certified_energy_balance(scenario: Scenario, tol: float = FEASIBILITY_TOL,
                             fraction: float = 1.0) -> tuple[float, float]:
    """Upload energy the devices need together against what one beam lets them harvest
    (docs/formulation.md, section 5.1, step 6).

    ``needed`` = sum_k min energy of device k for ``fraction`` R_k (1 - tol) bits on the
    step-4 gains (water-filling, :func:`water_filling_energy`); ``available`` = the most
    all devices together can harvest: sum_n dt eta lambda_max(sum_k r_up,k[n] G_k[n])
    [(P_max + tol) / (1 + kappa) + M tol] + K tol (1 + N dt), one beam serving every
    device. ``needed > available`` proves (14) infeasible, for every duplex design. Only for a
    harvester model with a balance efficiency (``Harvester.balance_efficiency``: eta for the
    linear one; the logistic one saturates per device: ``available`` is inf).

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance.
    fraction : float
        Common fraction of the demands R (default 1).

    Returns
    -------
    needed, available : float
        J; (0, inf) when no trajectory exists (step 0 decides then) or the harvester has no
        balance efficiency.
    """
    efficiency = scenario.harvester.balance_efficiency(scenario.eta)
    if efficiency is None or not trajectory_possible(scenario, tol):
        return 0.0, math.inf
    K, M, N = scenario.shape
    dt = scenario.slot_time
    coef = channel_coefficients(scenario)
    r_up = path_gain_upper(scenario, tol)
    gains = _upload_gains(scenario, tol, coef, r_up)
    needed = sum(water_filling_energy(gains[:, k], fraction * float(scenario.R[k])
                                      * (1.0 - tol), dt, scenario.B) for k in range(K))
    combined = np.einsum("nk,nkij->nij", r_up, coef.harvest)  # sum_k r_up,k G_k, (N, M, M)
    lam = np.maximum(np.linalg.eigvalsh(combined)[:, -1], 0.0)
    trace_cap = (scenario.p_max + tol) / (1.0 + scenario.kappa) + M * tol
    available = dt * efficiency * float(np.sum(lam)) * trace_cap + K * tol * (1.0 + N * dt)
    return (float(needed) * (1.0 - ROUNDOFF_MARGIN),
            float(available) * (1.0 + ROUNDOFF_MARGIN))


def _energy_short(scenario: Scenario, tol: float) -> bool:
    needed, available = certified_energy_balance(scenario, tol)
    return needed > available


def balance_fraction_upper(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> float:
    """Certified upper bound on the common fraction of R from the energy balance (step 6):
    the largest f with needed(f) <= available, by bisection (1.0 when f = 1 passes)."""
    needed, available = certified_energy_balance(scenario, tol)
    if needed <= available:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if certified_energy_balance(scenario, tol, mid)[0] <= available:
            lo = mid
        else:
            hi = mid
    return float(hi)


def _short_devices(scenario: Scenario, bound: np.ndarray, tol: float) -> list[int]:
    """Devices proved short: by the per-device bit bound, or every device when the energy
    balance of step 6 fails (together they cannot harvest what they need)."""
    short = [int(k) for k in np.flatnonzero(bound < scenario.R * (1.0 - tol))]
    if not short and _energy_short(scenario, tol):
        return list(range(scenario.K))
    return short


def certified_short_devices(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> list[int]:
    """Devices (0-based) PROVED unable to upload R_k (solver-free, cheap: one eigen-solve).

    Every device when no trajectory meets (14c)-(14d). An empty list proves nothing.

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance.

    Returns
    -------
    list of int
    """
    if not trajectory_possible(scenario, tol):
        return list(range(scenario.K))
    return _short_devices(scenario, certified_bits_upper(scenario, tol), tol)


def certified_lower_bound(scenario: Scenario, name: str, tol: float = FEASIBILITY_TOL
                          ) -> tuple[float | None, bool]:
    """Proved lower bound on the feasible ``p_max`` (W) or ``T`` (s), within its range.

    Solver-free: a bisection on the certified bound, which grows with P_max and with T (both
    scale the energy budget; T also the slot time), searched only within the accepted range
    of the field (:data:`casadi_uav.scenario.SCALAR_RANGES`), so it neither builds scenarios
    outside it nor reports the end of a search as a requirement.

    Parameters
    ----------
    scenario : Scenario
    name : {"p_max", "T"}
    tol : float

    Returns
    -------
    value : float or None
        The largest value found at which the bound still proves (14) infeasible (every value
        below it is proved infeasible too); 0.0 when even the bottom of the range is not
        proved infeasible; None when no trajectory meets (14c)-(14d) (no value helps).
    beyond_range : bool
        True when the top of the range is proved infeasible (``value`` is that top): no
        accepted value of the field makes the scenario feasible.
    """
    if name not in ("p_max", "T"):
        raise ValueError(f"name {name!r} must be 'p_max' or 'T'")
    if not trajectory_possible(scenario, tol):
        return None, False
    low, high = SCALAR_RANGES[name][:2]

    def proved(value: float) -> bool:  # the bit bounds only (the battery's is not monotone)
        return certified_infeasible(scenario.replace(**{name: value}, battery_wh=None), tol)

    if proved(high):
        return float(high), True
    current = float(getattr(scenario, name))
    if proved(current):
        lo, hi = current, high
    elif proved(low):
        lo, hi = low, current
    else:
        return 0.0, False
    for _ in range(_CERTIFIED_STEPS):  # geometric while the bracket is wide, then arithmetic
        mid = math.sqrt(lo * hi) if hi > 2.0 * lo else 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if proved(mid):
            lo = mid
        else:
            hi = mid
    return float(lo), False



# --------------------------------------------------------------------------- the battery
#: Speed intervals of the rotary-wing energy bounds (:func:`certified_energy_lower`).
_SPEED_INTERVALS = 4096
#: Golden-section steps over the multiplier of the fixed-grid flight bound.
_MULTIPLIER_STEPS = 100


def _speed_grid(v_top: float) -> tuple[np.ndarray, np.ndarray]:
    """The ends (a, b) of :data:`_SPEED_INTERVALS` equal intervals of [0, v_top], m/s."""
    edges = np.linspace(0.0, v_top, _SPEED_INTERVALS + 1)
    return edges[:-1], edges[1:]


def _grid_flight_power_lower(prop: RotaryWingPropulsion, v_top: float, lam: float,
                             ends: tuple[np.ndarray, np.ndarray]) -> float:
    """A lower bound on min_{0 <= V <= v_top} P(V) - lam V, W (lam >= 0, W s/m).

    P(V) - lam V = A(V) + Pi iota(V) with A(V) = P0 (1 + 3 V^2 / U_tip^2) + c3 V^3 - lam V
    convex and iota decreasing: on [a, b] it is >= min_[a, b] A + Pi iota(b), and the
    minimum of the convex A on [a, b] is A at its stationary point clipped to [a, b]."""
    a, b = ends
    beta = 6.0 * prop.P0 / prop.U_tip**2
    c3 = 0.5 * prop.d0 * prop.rho * prop.s * prop.A
    root = math.sqrt(beta**2 + 12.0 * c3 * lam)
    v_star = 2.0 * lam / (beta + root) if beta + root > 0 else (math.inf if lam > 0 else 0.0)
    V = np.clip(v_star, a, b)
    A = prop.P0 * (1.0 + 3.0 * V**2 / prop.U_tip**2) + c3 * V**3 - lam * V
    return float(np.min(A + prop.induced_power(b)))


def _range_power_lower(prop: RotaryWingPropulsion, v_top: float) -> float:
    """A lower bound on min_{0 < v <= v_top} P(v) / v, J/m (the energy per metre at the
    max-range speed).

    P(v) / v = C(v) + Pi iota(v) / v with C(v) = P0 / v + 3 P0 v / U_tip^2 + c3 v^2 convex on
    v > 0 and iota(v) / v decreasing: on (a, b] it is >= min C + Pi iota(b) / b, the minimum of
    C at its stationary point (one root of C', found by bisection) clipped to [a, b]."""
    a, b = _speed_grid(v_top)
    c3 = 0.5 * prop.d0 * prop.rho * prop.s * prop.A
    k = 3.0 * prop.P0 / prop.U_tip**2
    if prop.P0 > 0:  # C'(v) = -P0 / v^2 + k + 2 c3 v, increasing from -inf
        lo, hi = 0.0, 1.0
        while -prop.P0 / hi**2 + k + 2.0 * c3 * hi < 0:
            hi *= 2.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if not lo < mid < hi:
                break
            if -prop.P0 / mid**2 + k + 2.0 * c3 * mid < 0:
                lo = mid
            else:
                hi = mid
        v = np.clip(hi, np.maximum(a, 1e-300), b)
        C = prop.P0 / v + k * v + c3 * v**2
    else:  # C(v) = c3 v^2: its minimum on [a, b] is at a
        C = c3 * a**2
    return float(np.min(C + prop.induced_power(b) / b))


def _golden_max(f, lo: float, hi: float, steps: int) -> float:
    """The largest value of ``f`` seen by a golden-section search for its maximum on
    [lo, hi] (every value is a valid bound; the search only picks a good one)."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    f1, f2 = f(x1), f(x2)
    best = max(f(lo), f(hi), f1, f2)
    for _ in range(steps):
        if f1 < f2:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + ratio * (hi - lo)
            f2 = f(x2)
        else:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - ratio * (hi - lo)
            f1 = f(x1)
        best = max(best, f1, f2)
    return best


def certified_energy_lower(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> float | None:
    """Proved lower bound on the total UAV energy of (14) at every point the evaluator
    accepts, J (docs/formulation.md, section 7.5, "The battery bound").

    With D = ||q_uf - q_ui||, v = v_max + tol, the flights' lengths d_n summing to >= D:

    * fixed durations: hover P(0) T (fixed); flights, quadratic (12): tau D^2 / ((N + 1)
      t^2) (Cauchy-Schwarz); rotary-wing: for every lam >= 0, sum_n t P(d_n / t) >= (N + 1)
      t min_{V <= v} (P(V) - lam V) + lam D, maximised over lam;
    * free durations: hover >= 0; flights, rotary-wing: D min_{0 < V <= v} P(V) / V;
      quadratic: tau (D / (T_max + tol))^2 (the fastest flight is at least that fast);
    * WPT energy >= -(1 + kappa) M tol x the charging seconds (a beam is PSD to tol).

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance (m/s on the speed, s on the mission time, W on the beam).

    Returns
    -------
    float or None
        J; None for a propulsion model without a bound here (a plugin).
    """
    prop = scenario.propulsion
    if type(prop) not in (QuadraticPropulsion, RotaryWingPropulsion):  # not a subclass either
        return None
    N, M = scenario.N, scenario.M
    distance = float(np.linalg.norm(scenario.q_end - scenario.q_start))
    v_top = scenario.v_max + tol
    if scenario.free_durations:
        seconds = scenario.mission_time_cap + tol
        hover = 0.0
        if type(prop) is QuadraticPropulsion:
            flights = scenario.tau * (distance / seconds) ** 2
        else:
            flights = distance * _range_power_lower(prop, v_top)
    else:
        t, flights_n = scenario.t_move, N + 1
        seconds = scenario.T
        hover = float(prop.hover_power(scenario)) * scenario.T
        if type(prop) is QuadraticPropulsion:
            flights = scenario.tau * distance**2 / (flights_n * t**2)
        else:
            ends = _speed_grid(v_top)
            c3 = 0.5 * prop.d0 * prop.rho * prop.s * prop.A
            slope = 6.0 * prop.P0 / prop.U_tip**2 * v_top + 3.0 * c3 * v_top**2

            def bound(lam: float) -> float:
                return (flights_n * t * _grid_flight_power_lower(prop, v_top, lam, ends)
                        + lam * distance)

            flights = _golden_max(bound, 0.0, slope, _MULTIPLIER_STEPS)
    wpt = -(1.0 + scenario.kappa) * M * tol * seconds
    return float((max(flights, 0.0) + hover) * (1.0 - ROUNDOFF_MARGIN) + wpt)


def battery_short(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> bool:
    """True when the battery is PROVED too small: :func:`certified_energy_lower` exceeds its
    capacity 3600 ``battery_wh`` J by more than ``tol`` (False without a battery)."""
    if scenario.battery_wh is None:
        return False
    lower = certified_energy_lower(scenario, tol)
    return lower is not None and lower > scenario.battery_joules + tol


def battery_message(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> str:
    """The line of a certified battery shortfall (:func:`battery_short`)."""
    lower = certified_energy_lower(scenario, tol)
    return (f"Infeasible (certified): the battery of {scenario.battery_wh:.6g} Wh "
            f"({scenario.battery_joules:.6g} J) is below the proved minimum energy "
            f"{lower:.6g} J of the mission ({scenario.durations} durations; propulsion "
            "bound, docs/formulation.md, section 7.5).")


# --------------------------------------------------------------------------- the diagnosis
@dataclass
class Diagnosis:
    """What is known about the feasibility of a scenario (certified vs verified numbers).

    Attributes
    ----------
    devices_short : list of int
        Devices (0-based) that cannot meet their demand R_k: the certified ones if any;
        otherwise those below R_k at the best verified point (not proved).
    certified_bits_upper : ndarray, shape (K,)
        Certified upper bound on each device's bits, bit.
    achievable_fraction : float
        Common max-min fraction of R reached at an evaluator-verified point (lower bound;
        0.0 if none found, 1.0 if the scenario itself was solved).
    per_device_upper_fraction : ndarray, shape (K,)
        min(1, certified_bits_upper / R) (certified upper bound per device).
    min_p_max : float or None
        Smallest P_max found (W) at which a solve is verified feasible (None: not searched,
        not needed, or not found cheaply).
    min_T : float or None
        Same for the total hover time T, s.
    certified : bool
        True when infeasibility of the scenario is PROVED (bound < R, or no trajectory).
    message : str
        One or two lines for humans.
    upper_fraction : float
        Certified upper bound on the common fraction, min_k per_device_upper_fraction.
    achieved_fraction_per_device : ndarray, shape (K,)
        bits_k / R_k (capped at 1) of the best verified point (zeros if none).
    min_p_max_lower, min_T_lower : float or None
        Certified lower bounds on the P_max (W) and T (s) any feasible scenario needs.
    trajectory_possible : bool
        False when no trajectory meets (14c)-(14d).
    energy_needed, energy_available : float or None
        The energy balance of the certified bound (section 5.1, step 6), J: the upload
        energy all devices need together and the most they can harvest together (None for
        the logistic harvester or without a trajectory).
    energy_lower : float or None
        With a battery: the proved lower bound on the total UAV energy
        (:func:`certified_energy_lower`), J (None without a battery or a bound).
    battery_short : bool
        True when the battery is PROVED too small (the bound exceeds its capacity).
    solves : int
        Solver calls made.
    attempts : list of dict
        Each solver call: what, value, status, feasible.
    best : casadi_uav.Solution or None
        The best verified point (demands scaled to its fraction); not in :meth:`to_dict`.
    """

    devices_short: list
    certified_bits_upper: np.ndarray
    achievable_fraction: float
    per_device_upper_fraction: np.ndarray
    min_p_max: float | None
    min_T: float | None
    certified: bool
    message: str
    upper_fraction: float = 1.0
    achieved_fraction_per_device: np.ndarray | None = None
    min_p_max_lower: float | None = None
    min_T_lower: float | None = None
    trajectory_possible: bool = True
    energy_needed: float | None = None
    energy_available: float | None = None
    energy_lower: float | None = None
    battery_short: bool = False
    solves: int = 0
    attempts: list = field(default_factory=list)
    best: Any = field(default=None, repr=False)

    @property
    def feasible(self) -> bool:
        """True when a verified point meets every demand (achievable fraction 1)."""
        return self.achievable_fraction >= 1.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (every field except ``best``)."""
        def arr(v):
            return None if v is None else [float(x) for x in np.asarray(v, float)]

        return {
            "devices_short": [int(k) for k in self.devices_short],
            "certified_bits_upper": arr(self.certified_bits_upper),
            "achievable_fraction": float(self.achievable_fraction),
            "per_device_upper_fraction": arr(self.per_device_upper_fraction),
            "min_p_max": None if self.min_p_max is None else float(self.min_p_max),
            "min_T": None if self.min_T is None else float(self.min_T),
            "certified": bool(self.certified),
            "message": self.message,
            "upper_fraction": float(self.upper_fraction),
            "achieved_fraction_per_device": arr(self.achieved_fraction_per_device),
            "min_p_max_lower": None if self.min_p_max_lower is None
            else float(self.min_p_max_lower),
            "min_T_lower": None if self.min_T_lower is None else float(self.min_T_lower),
            "trajectory_possible": bool(self.trajectory_possible),
            "energy_needed": _finite_or_none(self.energy_needed),
            "energy_available": _finite_or_none(self.energy_available),
            "solves": int(self.solves),
            "attempts": list(self.attempts),
            # with a battery only (a file without one is as before)
            **({} if self.energy_lower is None and not self.battery_short else
               {"energy_lower": _finite_or_none(self.energy_lower),
                "battery_short": bool(self.battery_short)}),
        }


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def energy_balance_fields(scenario: Scenario, tol: float = FEASIBILITY_TOL
                          ) -> dict[str, float | None]:
    """``energy_needed`` and ``energy_available`` of a :class:`Diagnosis` (J, or None when
    the balance does not apply)."""
    needed, available = certified_energy_balance(scenario, tol)
    if not math.isfinite(available):
        return {"energy_needed": None, "energy_available": None}
    return {"energy_needed": needed, "energy_available": available}


def _battery_fields(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> dict[str, Any]:
    """``energy_lower`` (J, or None without a battery or a bound) and ``battery_short`` of a
    :class:`Diagnosis`."""
    if scenario.battery_wh is None:
        return {"energy_lower": None, "battery_short": False}
    return {"energy_lower": certified_energy_lower(scenario, tol),
            "battery_short": battery_short(scenario, tol)}


def _fmt_list(values) -> str:
    return ", ".join(f"{v:.4g}" for v in values)


def diagnosis_message(scenario: Scenario, d: Diagnosis) -> str:
    """One or two lines for humans: what is proved, what is verified."""
    if not d.trajectory_possible:
        distance = float(np.linalg.norm(scenario.q_end - scenario.q_start))
        flights = scenario.N + 1
        reach = flights * scenario.v_max * scenario.t_move
        need = distance / (flights * scenario.t_move)
        return (f"Infeasible (certified): q_ui -> q_uf is {distance:.4g} m but N + 1 = "
                f"{flights} flights of t_move = {scenario.t_move:.4g} s at v_max = "
                f"{scenario.v_max:.4g} m/s cover at most {reach:.4g} m; needs "
                f"v_max >= {need:.4g} m/s (14d).")
    if d.battery_short:  # no demand, P_max or T search helps a battery below the bound
        return battery_message(scenario)
    if d.feasible:
        return "Feasible: a verified point meets every demand R_k."
    devices = d.devices_short
    names = ", ".join(str(k + 1) for k in devices)  # k = 1..K as in the paper
    by_bits = bool(np.any(d.certified_bits_upper < scenario.R * (1.0 - FEASIBILITY_TOL)))
    if d.certified and not by_bits and d.energy_needed is not None:
        first = (f"Infeasible (certified): the devices need at least {d.energy_needed:.4g} J "
                 f"together to upload R, but one beam lets them harvest at most "
                 f"{d.energy_available:.4g} J (energy balance bound).")
    elif d.certified:
        first = (f"Infeasible (certified): device(s) {names} can upload at most "
                 f"{_fmt_list(d.certified_bits_upper[devices])} bit < R = "
                 f"{_fmt_list(scenario.R[devices])} bit (energy / path-loss bound).")
    else:
        first = (f"No feasible point found (infeasibility NOT proved: certified bounds "
                 f"{_fmt_list(d.certified_bits_upper)} bit >= R"
                 + ("" if d.energy_lower is None else
                    f", battery {scenario.battery_joules:.6g} J >= the proved minimum energy "
                    f"{d.energy_lower:.6g} J")
                 + f"); short at the best point: device(s) {names or 'none'}.")
    second = (f"Common fraction of R: {d.achievable_fraction:.4g} achieved (verified), "
              f"<= {d.upper_fraction:.4g} (certified)")
    if d.min_p_max is not None:
        second += f"; feasible with P_max = {d.min_p_max:.4g} W"
    elif d.min_p_max_lower is not None and math.isinf(d.min_p_max_lower):
        second += "; no P_max makes it feasible (certified)"
    elif d.min_p_max_lower is not None:
        second += f"; P_max must be >= {d.min_p_max_lower:.4g} W"
    if d.min_T is not None:
        second += f"; feasible with T = {d.min_T:.4g} s"
    elif d.min_T_lower is not None and math.isinf(d.min_T_lower):
        second += "; no T makes it feasible (certified)"
    elif d.min_T_lower is not None:
        second += f"; T must be >= {d.min_T_lower:.4g} s"
    return first + "\n" + second + "."




def certified_infeasible(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> bool:
    """True when (14) is PROVED infeasible without a solver (cheap: one eigen-solve per slot).

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance delta (units of ``model.VIOLATION_UNITS``).

    Returns
    -------
    bool
        No trajectory meets (14c)-(14d), some certified bit bound is below R_k (1 - tol),
        the devices together need more upload energy than they can harvest (step 6), or the
        battery is below the proved minimum energy (:func:`battery_short`). With free
        durations only the battery certifies: the other bounds are of the fixed time grid
        (T/N, t_move), not of durations up to T_max (docs/formulation.md, section 7.5).
    """
    if battery_short(scenario, tol):
        return True
    if scenario.free_durations:
        return False
    return bool(certified_short_devices(scenario, tol))


def certified_diagnosis(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> Diagnosis:
    """The solver-free part of a diagnosis: certified bounds only, no verified numbers.

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance.

    Returns
    -------
    Diagnosis
        ``achievable_fraction`` 0 (nothing verified), ``solves`` 0; ``certified`` tells
        whether infeasibility is proved. With free durations nothing is certified (the
        bounds are of the fixed grid, :func:`certified_infeasible`).
    """
    battery = _battery_fields(scenario, tol)
    if scenario.free_durations:
        fixed = scenario.replace(durations="fixed", T_max=None, battery_wh=None)
        diagnosis = certified_diagnosis(fixed, tol)
        diagnosis.certified = battery["battery_short"]
        diagnosis.devices_short = []
        diagnosis.energy_lower = battery["energy_lower"]
        diagnosis.battery_short = battery["battery_short"]
        diagnosis.message = (battery_message(scenario, tol) if diagnosis.battery_short else
                             "No feasible point found with free durations (infeasibility NOT "
                             "proved: the certified bounds are of the fixed time grid, not of "
                             f"durations up to T_max = {scenario.mission_time_cap:.4g} s).")
        return diagnosis
    K = scenario.K
    possible = trajectory_possible(scenario, tol)
    bound = certified_bits_upper(scenario, tol)
    per_upper = np.minimum(1.0, bound / scenario.R)
    short = _short_devices(scenario, bound, tol) if possible else list(range(K))
    upper = min(float(np.min(per_upper)), balance_fraction_upper(scenario, tol))
    diagnosis = Diagnosis(
        devices_short=short, certified_bits_upper=bound, achievable_fraction=0.0,
        per_device_upper_fraction=per_upper, min_p_max=None, min_T=None,
        certified=bool(short) or not possible or battery["battery_short"], message="",
        upper_fraction=upper, achieved_fraction_per_device=np.zeros(K),
        trajectory_possible=possible, **energy_balance_fields(scenario, tol), **battery)
    diagnosis.message = diagnosis_message(scenario, diagnosis)
    return diagnosis
