"""Why is a scenario of problem (14) infeasible, and what would make it feasible?

Three kinds of numbers, kept apart on purpose:

* CERTIFIED (proved, no solver): :func:`certified_bits_upper` bounds the bits every device can
  upload at ANY point the evaluator accepts. A bound below R_k proves (14) infeasible.
* VERIFIED (a solver found a point, :func:`casadi_uav.model.evaluate` accepted it): the common
  max-min fraction of R reached (:func:`achievable_fraction`), and the smallest P_max / T that
  were found to work. These are achievable values: lower bounds on what is possible.
* Neither: a solver failure at some value proves nothing; it only steers the bisections.

Derivation of the certified bound (device k, slots n = 1..N, dt = T/N, delta = evaluator
tolerance, see :data:`casadi_uav.solution.FEASIBILITY_TOL`). Every inequality below holds at
every point whose violations are all <= delta (units of ``model.VIOLATION_UNITS``), so the
bound also covers points that are feasible only to tolerance:

1. Reach, (14c)-(14d): q[n] is n flights of length <= v t (v = v_max + delta, t = t_move) from
   q_ui and N + 1 - n flights from q_uf, so its horizontal distance to device k is at least
   d_lo = max(0, ||q_k - q_ui|| - n v t, ||q_k - q_uf|| - (N + 1 - n) v t), and the path gain
   (1) obeys r_k[n] <= r_up[n] = 1 / (L^2 + d_lo^2) <= 1 / L^2 = r_max.
2. Harvest, (11)/(13)/(14d): with G_k[n] PSD (:func:`casadi_uav.channel.channel_coefficients`)
   and X[n] having eigenvalues >= -delta, trace(G X) <= lambda_max(G) (trace X + M delta), and
   (1 + kappa) trace X <= P_max + delta. Summing the per-slot maxima over the slots, the energy
   harvested over the mission is at most
   H_k = sum_n dt eta r_up[n] lambda_max(G_k[n]) ((P_max + delta) / (1 + kappa) + M delta).
3. Causality (14b) at n = N (a relaxation of the cumulative constraint: only the last one is
   kept): sum_n dt P_k[n] <= H_k + delta; with P >= -delta the positive parts obey
   sum_n dt P+_k[n] <= E_k = H_k + delta (1 + N dt).
4. SINR (9): SINR = P r g / (c + trace(D X)) with D PSD, so trace(D X) >= -M delta
   lambda_max(D) (>= 0 for PSD X: interference only lowers the SINR) and
   SINR_k[n] <= P+_k[n] a_n with a_n = r_up[n] g_k[n] / (c_k[n] - M delta lambda_max(D_k[n])).
5. Bits (14a): sum_n dt B log2(1 + a_n P_n) under sum_n dt P_n <= E_k, P_n >= 0 is a concave
   maximisation whose optimum is water-filling, P_n = (mu - 1/a_n)+ with sum_n dt P_n = E_k
   (:func:`water_filling_bits`, closed form, no iteration). Its value is the certified bound,
   multiplied by 1 + :data:`ROUNDOFF_MARGIN` to cover floating-point differences between the
   coefficient matrices and the evaluator's own formulas.

A scenario is certified infeasible when some bound is < R_k (1 - delta) (the evaluator accepts
bits down to R_k (1 - delta)), or when no trajectory satisfies (14c)-(14d) at all
(||q_uf - q_ui|| > (N + 1) v_max t_move).

Deviation from the paper: the paper has no infeasibility analysis; this module is ours.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .channel import channel_coefficients
from .scenario import Scenario
from .solution import FEASIBILITY_TOL, Solution
from .trajectories import straight_line

__all__ = [
    "Diagnosis",
    "diagnose",
    "certified_bits_upper",
    "certified_short_devices",
    "water_filling_bits",
    "path_gain_upper",
    "trajectory_possible",
    "achievable_fraction",
    "min_feasible_value",
    "certified_min_value",
    "infeasible_solution",
    "explain_failure",
    "format_error",
    "ROUNDOFF_MARGIN",
    "DEFAULT_BUDGET_SOLVES",
    "DEFAULT_SEARCH_SOLVES",
    "MAX_DOUBLINGS",
    "MAX_SEARCH_FACTOR",
    "DIAGNOSIS_IPOPT_OPTIONS",
]

#: Relative margin added to the certified bound for floating-point round-off (dimensionless).
ROUNDOFF_MARGIN = 1e-9
#: Default cap on solver calls of the max-min fraction bisection (:func:`achievable_fraction`).
DEFAULT_BUDGET_SOLVES = 8
#: Default cap on solver calls of each of the P_max and T searches (:func:`min_feasible_value`).
DEFAULT_SEARCH_SOLVES = 6
#: IPOPT overrides of the default solver of the searches. Failed solves dominate the cost of a
#: diagnosis and IPOPT's default cap (3000 iterations, per stage) makes each take seconds;
#: measured on the paper scenario (R = 3000 and 1e4 bit) a cap of 800 gave the same numbers
#: 2.7x faster (30 s vs 81 s). A capped solver can only make verified numbers conservative.
DIAGNOSIS_IPOPT_OPTIONS = {"max_iter": 800}
#: Doublings tried above the start value before the P_max / T search gives up.
MAX_DOUBLINGS = 3
#: Bisection steps of the (solver-free) certified minimum of P_max / T.
_CERTIFIED_BISECTION_STEPS = 100
#: Doublings of the certified minimum search before it returns the last proved value.
_CERTIFIED_MAX_DOUBLINGS = 64
#: The solver searches for P_max / T are skipped when the certified lower bound exceeds the
#: current value by more than this factor (not "cheap"; such values are numerically absurd).
MAX_SEARCH_FACTOR = 1e6
#: Longest message of :func:`format_error`, characters.
MAX_ERROR_CHARS = 300

Solver = Callable[[Scenario], Solution]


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

    Step 1 of the module docstring: q[n] lies within n v t of q_ui and (N + 1 - n) v t of q_uf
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


def certified_bits_upper(scenario: Scenario, tol: float = FEASIBILITY_TOL) -> np.ndarray:
    """Certified upper bound on the bits each device can upload, (14a) (module docstring).

    Valid at every (q, P, X) whose evaluator violations are all <= ``tol``: if
    ``certified_bits_upper(s)[k] < s.R[k] * (1 - tol)``, no such point exists.

    Parameters
    ----------
    scenario : Scenario
    tol : float
        Evaluator tolerance delta (units of ``model.VIOLATION_UNITS``).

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
    lam_interf = np.linalg.eigvalsh(coef.interference)[..., -1]  # lambda_max(D_k[n])
    trace_cap = (scenario.p_max + tol) / (1.0 + scenario.kappa) + M * tol  # W, step 2
    harvest_cap = dt * scenario.eta * r_up * np.maximum(lam_harvest, 0.0) * trace_cap
    energy = np.sum(harvest_cap, axis=0) + tol * (1.0 + N * dt)  # E_k, J (step 3)
    noise_floor = coef.noise - M * tol * np.maximum(lam_interf, 0.0)  # step 4, W
    with np.errstate(divide="ignore"):
        sinr_per_watt = np.where(noise_floor > 0, r_up * coef.gain / noise_floor, np.inf)
    bits = np.array([water_filling_bits(sinr_per_watt[:, k], float(energy[k]), dt,
                                        scenario.B) for k in range(K)])
    return bits * (1.0 + ROUNDOFF_MARGIN)


def _short_devices(scenario: Scenario, bound: np.ndarray, tol: float) -> list[int]:
    return [int(k) for k in np.flatnonzero(bound < scenario.R * (1.0 - tol))]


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


def certified_min_value(scenario: Scenario, name: str, tol: float = FEASIBILITY_TOL
                        ) -> float | None:
    """Smallest ``p_max`` or ``T`` at which the certified bound no longer proves infeasibility.

    The bound grows with P_max and with T (both scale the energy budget; T also the slot
    time), so below the returned value the scenario is certified infeasible: it is a proved
    LOWER bound on the feasible P_max (W) or T (s). Solver-free (bisection on the bound).

    Parameters
    ----------
    scenario : Scenario
    name : {"p_max", "T"}
    tol : float

    Returns
    -------
    float or None
        None when no trajectory meets (14c)-(14d) (no value of P_max or T helps).
    """
    if name not in ("p_max", "T"):
        raise ValueError(f"name {name!r} must be 'p_max' or 'T'")
    if not trajectory_possible(scenario, tol):
        return None

    def proves_infeasible(value: float) -> bool:
        changed = scenario.replace(**{name: value})
        return bool(_short_devices(changed, certified_bits_upper(changed, tol), tol))

    current = float(getattr(scenario, name))
    if not proves_infeasible(current):
        lo, hi = 0.0, current
    else:
        lo, hi = current, 2.0 * current
        for _ in range(_CERTIFIED_MAX_DOUBLINGS):
            if not proves_infeasible(hi):
                break
            lo, hi = hi, 2.0 * hi
        else:
            return float(lo)  # still proved infeasible at 2^64 x the value: lo is a bound
    for _ in range(_CERTIFIED_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if mid > 0 and proves_infeasible(mid):
            lo = mid
        else:
            hi = mid
    return float(lo) if lo > 0 else 0.0


# --------------------------------------------------------------------------- verified searches
@dataclass
class _Attempt:
    """One solver call of a search: what was changed, to which value, and the verdict."""

    what: str
    value: float
    status: str
    feasible: bool
    solution: Solution = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"what": self.what, "value": float(self.value), "status": self.status,
                "feasible": bool(self.feasible)}


def _default_solver(scenario: Scenario) -> Solution:
    """solve_joint with :data:`DIAGNOSIS_IPOPT_OPTIONS` (the default solver of the searches)."""
    from .joint import solve_joint  # lazy: joint.py builds CasADi functions

    return solve_joint(scenario, ipopt_options=DIAGNOSIS_IPOPT_OPTIONS)


def _attempt(solve: Solver, scenario: Scenario, what: str, value: float,
             tol: float) -> _Attempt:
    sol = solve(scenario)
    feasible = bool(sol.report.feasible(tol))
    return _Attempt(what, value, sol.status, feasible, sol)


def _reached_fraction(scenario: Scenario, sol: Solution) -> np.ndarray:
    """bits_k / R_k of a solution, per device, capped at 1 (evaluated on ``scenario``)."""
    from .model import uploaded_bits

    bits = uploaded_bits(scenario, sol.q, np.maximum(sol.P, 0.0), sol.X)
    return np.minimum(1.0, bits / scenario.R)


def achievable_fraction(scenario: Scenario, *, budget_solves: int = DEFAULT_BUDGET_SOLVES,
                        upper: float = 1.0, solve: Solver | None = None,
                        tol: float = FEASIBILITY_TOL, attempted: Solution | None = None
                        ) -> tuple[float, Solution | None, list[_Attempt]]:
    """Largest common fraction alpha in (0, 1] found such that R -> alpha R is feasible.

    Bisection on alpha: each step solves the scenario with demands alpha R (``solve``,
    default :func:`casadi_uav.joint.solve_joint` with :data:`DIAGNOSIS_IPOPT_OPTIONS`). A
    step whose result the evaluator accepts raises the lower end to the fraction that point
    actually reaches, max(alpha, min_k bits_k / R_k) (VERIFIED); a failed step lowers the
    upper end (a heuristic: a solver failure proves nothing). Starts at alpha = ``upper``
    (e.g. the certified bound), halves until a feasible point is found, then bisects.

    Parameters
    ----------
    scenario : Scenario
    budget_solves : int
        Cap on solver calls.
    upper : float
        Start (and cap) of alpha, e.g. min(1, certified bound / R).
    solve : callable Scenario -> Solution, optional
    tol : float
        Evaluator tolerance.
    attempted : Solution, optional
        A result already computed on ``scenario`` itself (alpha = 1); reused when
        ``upper == 1`` instead of solving again.

    Returns
    -------
    fraction : float
        Verified common fraction (0.0 if no feasible point was found).
    best : Solution or None
        The verified point, a Solution of the scenario with demands scaled by its alpha.
    attempts : list
        Every solver call (what="R_fraction").
    """
    solve = solve or _default_solver
    attempts: list[_Attempt] = []
    lo, hi = 0.0, float(min(1.0, upper))
    best: Solution | None = None
    alpha = hi
    while len(attempts) < budget_solves and alpha > 0:
        if attempted is not None and alpha >= 1.0 and not attempts:
            sol = attempted
            att = _Attempt("R_fraction", 1.0, sol.status, bool(sol.report.feasible(tol)), sol)
        else:
            att = _attempt(solve, scenario.replace(R=alpha * scenario.R), "R_fraction",
                           alpha, tol)
        attempts.append(att)
        if att.feasible:
            # Both alpha (accepted by the evaluator at demands alpha R) and min_k bits_k / R_k
            # (zero bits violation at those demands) are verified fractions.
            reached = max(alpha, float(np.min(_reached_fraction(scenario, att.solution))))
            if reached > lo:
                lo, best = reached, att.solution
            if lo >= hi * (1.0 - tol):
                break
        else:
            hi = alpha
        alpha = 0.5 * hi if best is None else 0.5 * (lo + hi)
        if best is not None and hi - lo <= 1e-3 * hi:
            break
    return lo, best, attempts


def min_feasible_value(scenario: Scenario, name: str, *, start: float | None = None,
                       budget_solves: int = DEFAULT_SEARCH_SOLVES,
                       max_doublings: int = MAX_DOUBLINGS, solve: Solver | None = None,
                       tol: float = FEASIBILITY_TOL, start_known_infeasible: bool = False
                       ) -> tuple[float | None, Solution | None, list[_Attempt]]:
    """Smallest ``p_max`` (W) or ``T`` (s) found at which a solve is feasible, if cheap.

    Feasibility is monotone in both (a larger P_max keeps every point feasible; a larger T
    scales harvested energy, spent energy and bits alike), so the search is: solve at
    ``start``; if not feasible, double up to ``max_doublings`` times; once a feasible value
    is found, bisect between the last failure and it with the remaining budget. The result
    is VERIFIED (an evaluator-accepted point exists there); the true minimum may be lower.

    Parameters
    ----------
    scenario : Scenario
    name : {"p_max", "T"}
    start : float, optional
        First value tried (default: the scenario's value).
    budget_solves : int
        Cap on solver calls.
    max_doublings : int
    solve : callable Scenario -> Solution, optional
    tol : float
    start_known_infeasible : bool
        If True, ``start`` is known to fail and the search begins at 2 * start.

    Returns
    -------
    value : float or None
        None when no feasible value was found within the budget.
    best : Solution or None
        The feasible point at ``value`` (its scenario has the changed field).
    attempts : list
    """
    if name not in ("p_max", "T"):
        raise ValueError(f"name {name!r} must be 'p_max' or 'T'")
    solve = solve or _default_solver
    value = float(getattr(scenario, name) if start is None else start)
    attempts: list[_Attempt] = []
    failed_at = value if start_known_infeasible else 0.0
    tries = [value * 2.0**i for i in range(1 if start_known_infeasible else 0,
                                           max_doublings + 1)]
    found: float | None = None
    best: Solution | None = None
    for candidate in tries:
        if len(attempts) >= budget_solves:
            break
        att = _attempt(solve, scenario.replace(**{name: candidate}), name, candidate, tol)
        attempts.append(att)
        if att.feasible:
            found, best = candidate, att.solution
            break
        failed_at = candidate
    if found is None:
        return None, None, attempts
    while len(attempts) < budget_solves and failed_at > 0 and found - failed_at > 1e-3 * found:
        mid = 0.5 * (failed_at + found)
        att = _attempt(solve, scenario.replace(**{name: mid}), name, mid, tol)
        attempts.append(att)
        if att.feasible:
            found, best = mid, att.solution
        else:
            failed_at = mid
    return found, best, attempts


# --------------------------------------------------------------------------- the diagnosis
@dataclass
class Diagnosis:
    """What :func:`diagnose` found (module docstring: certified vs verified numbers).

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
    solves : int
        Solver calls made.
    attempts : list of dict
        Each solver call: what, value, status, feasible.
    best : Solution or None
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
    solves: int = 0
    attempts: list = field(default_factory=list)
    best: Solution | None = field(default=None, repr=False)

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
            "solves": int(self.solves),
            "attempts": list(self.attempts),
        }


def _fmt_list(values) -> str:
    return ", ".join(f"{v:.4g}" for v in values)


def _message(scenario: Scenario, d: Diagnosis) -> str:
    if not d.trajectory_possible:
        distance = float(np.linalg.norm(scenario.q_end - scenario.q_start))
        flights = scenario.N + 1
        reach = flights * scenario.v_max * scenario.t_move
        need = distance / (flights * scenario.t_move)
        return (f"Infeasible (certified): q_ui -> q_uf is {distance:.4g} m but N + 1 = "
                f"{flights} flights of t_move = {scenario.t_move:.4g} s at v_max = "
                f"{scenario.v_max:.4g} m/s cover at most {reach:.4g} m; needs "
                f"v_max >= {need:.4g} m/s (14d).")
    if d.feasible:
        return "Feasible: a verified point meets every demand R_k."
    devices = d.devices_short
    names = ", ".join(str(k + 1) for k in devices)  # k = 1..K as in the paper
    if d.certified:
        first = (f"Infeasible (certified): device(s) {names} can upload at most "
                 f"{_fmt_list(d.certified_bits_upper[devices])} bit < R = "
                 f"{_fmt_list(scenario.R[devices])} bit (energy / path-loss bound).")
    else:
        first = (f"No feasible point found (infeasibility NOT proved: certified bounds "
                 f"{_fmt_list(d.certified_bits_upper)} bit >= R); short at the best point: "
                 f"device(s) {names or 'none'}.")
    second = (f"Common fraction of R: {d.achievable_fraction:.4g} achieved (verified), "
              f"<= {d.upper_fraction:.4g} (certified)")
    if d.min_p_max is not None:
        second += f"; feasible with P_max = {d.min_p_max:.4g} W"
    elif d.min_p_max_lower is not None:
        second += f"; P_max must be >= {d.min_p_max_lower:.4g} W"
    if d.min_T is not None:
        second += f"; feasible with T = {d.min_T:.4g} s"
    elif d.min_T_lower is not None:
        second += f"; T must be >= {d.min_T_lower:.4g} s"
    return first + "\n" + second + "."


def diagnose(scenario: Scenario, *, budget_solves: int = DEFAULT_BUDGET_SOLVES,
             search_solves: int = DEFAULT_SEARCH_SOLVES, search_p_max: bool = True,
             search_T: bool = True, solve: Solver | None = None,
             attempted: Solution | None = None, tol: float = FEASIBILITY_TOL) -> Diagnosis:
    """Diagnose a scenario of (14): certified bounds, verified max-min fraction, fixes.

    Steps: (1) :func:`certified_bits_upper` (free); (2) :func:`achievable_fraction` (at most
    ``budget_solves`` solves); (3) if the scenario was not solved, :func:`min_feasible_value`
    for P_max and for T, each starting at the larger of the current value and its certified
    lower bound :func:`certified_min_value` (at most ``search_solves`` solves each).

    Parameters
    ----------
    scenario : Scenario
    budget_solves : int
        Cap on solves of the fraction bisection.
    search_solves : int
        Cap on solves of each of the P_max and T searches (0 disables them).
    search_p_max, search_T : bool
        Whether to search the smallest feasible P_max / T.
    solve : callable Scenario -> Solution, optional
        Solver used for every verified number (default :func:`casadi_uav.joint.solve_joint`
        with :data:`DIAGNOSIS_IPOPT_OPTIONS`).
    attempted : Solution, optional
        A result already computed on ``scenario`` (e.g. the failed solve), reused at
        fraction 1 instead of solving again.
    tol : float
        Evaluator tolerance.

    Returns
    -------
    Diagnosis
    """
    K = scenario.K
    possible = trajectory_possible(scenario, tol)
    bound = certified_bits_upper(scenario, tol)
    per_upper = np.minimum(1.0, bound / scenario.R)
    upper = float(np.min(per_upper))
    certified_short = _short_devices(scenario, bound, tol) if possible else list(range(K))
    certified = bool(certified_short) or not possible
    attempts: list[_Attempt] = []
    fraction, best = 0.0, None
    if possible:
        fraction, best, attempts = achievable_fraction(
            scenario, budget_solves=budget_solves, upper=upper, solve=solve, tol=tol,
            attempted=attempted)
    reached = (_reached_fraction(scenario, best) if best is not None else np.zeros(K))
    if fraction >= 1.0 and best is not None:
        reached = np.ones(K)
    min_p_max = min_T = None
    p_lower = t_lower = None
    # The scenario itself (fraction 1) failed only if the bisection actually tried it.
    full_demand_failed = any(a.what == "R_fraction" and a.value >= 1.0 and not a.feasible
                             for a in attempts)
    if possible and fraction < 1.0:
        p_lower = certified_min_value(scenario, "p_max", tol)
        t_lower = certified_min_value(scenario, "T", tol)
        for name, lower, wanted in (("p_max", p_lower, search_p_max), ("T", t_lower, search_T)):
            if not wanted or search_solves <= 0 or lower is None:
                continue
            current = float(getattr(scenario, name))
            if lower > MAX_SEARCH_FACTOR * current:
                continue
            start = max(current, lower)
            value, _, found = min_feasible_value(
                scenario, name, start=start, budget_solves=search_solves, solve=solve,
                tol=tol, start_known_infeasible=start <= current and full_demand_failed)
            attempts += found
            if name == "p_max":
                min_p_max = value
            else:
                min_T = value
    if certified_short:
        short = certified_short
    elif fraction < 1.0:
        short = [int(k) for k in np.flatnonzero(reached < 1.0 - tol)]
    else:
        short = []
    diagnosis = Diagnosis(
        devices_short=short, certified_bits_upper=bound, achievable_fraction=float(fraction),
        per_device_upper_fraction=per_upper, min_p_max=min_p_max, min_T=min_T,
        certified=certified, message="", upper_fraction=upper,
        achieved_fraction_per_device=reached, min_p_max_lower=p_lower, min_T_lower=t_lower,
        trajectory_possible=possible, solves=sum(a.solution is not attempted for a in attempts),
        attempts=[a.to_dict() for a in attempts], best=best)
    diagnosis.message = _message(scenario, diagnosis)
    return diagnosis


def infeasible_solution(scenario: Scenario, method: str, diagnosis: Diagnosis, *,
                        solver_status: str = "", q=None, P=None, X=None,
                        iterations: int = 0, build_time: float = 0.0, solve_time: float = 0.0,
                        info: dict | None = None) -> Solution:
    """A :class:`Solution` with status ``"infeasible"`` carrying the diagnosis.

    The decision is, in order of preference: the given (q, P, X); the diagnosis' best
    verified point (feasible for the reduced demands, so the evaluator's ``bits`` violation
    shows the shortfall); else zeros for P and X on the straight line q_ui -> q_uf (deviation
    from "zeros" for q: a zero trajectory can violate the speed limit, which would blur the
    report). ``info["diagnosis"] = diagnosis.to_dict()``.

    Parameters
    ----------
    scenario : Scenario
        The scenario as given (unscaled demands).
    method : str
        Method name stored in the Solution (e.g. ``"joint"``).
    diagnosis : Diagnosis
        From :func:`diagnose`; must not be feasible.
    solver_status : str
        The solver's own status text of the failed solve.
    q, P, X : arrays, optional
        Decision to report instead of the diagnosis' best point.
    iterations : int
    build_time, solve_time : float
        s.
    info : dict, optional
        Extra entries of ``Solution.info``.

    Returns
    -------
    Solution

    Raises
    ------
    ValueError
        If the diagnosis found the scenario feasible.
    """
    if diagnosis.feasible:
        raise ValueError("the diagnosis found a feasible point; do not report 'infeasible'")
    N, K, M = scenario.N, scenario.K, scenario.M
    if q is None or P is None or X is None:
        if diagnosis.best is not None:
            q, P, X = diagnosis.best.q, diagnosis.best.P, diagnosis.best.X
        else:
            q = straight_line(scenario)
            P, X = np.zeros((N, K)), np.zeros((N, M, M), complex)
    extra = dict(info or {})
    extra["diagnosis"] = diagnosis.to_dict()
    extra["infeasibility_certified"] = bool(diagnosis.certified)
    return Solution(scenario=scenario, method=method, q=q, P=P, X=X, status="infeasible",
                    solver_status=solver_status, iterations=iterations,
                    build_time=build_time, solve_time=solve_time, info=extra)


def explain_failure(solution: Solution, *, full: bool = False, **diagnose_options: Any
                    ) -> Solution:
    """Attach a diagnosis to a result that is not ``ok``; return the result to report.

    ``ok`` results are returned unchanged. Otherwise :func:`diagnose` runs — by default the
    cheap, solver-free part only (certified bounds), so solvers can call this on every
    failure; with ``full=True`` also the verified fraction and the P_max / T searches (tens of
    solves: for command lines and examples). Then:

    * infeasibility certified -> status ``"infeasible"`` (:func:`infeasible_solution`), with
      the solver's own status and the attempted point kept;
    * the full diagnosis found a point meeting every demand -> the scenario is feasible and
      this method failed on it: the result stays ``"failed"``, ``info["diagnosis_point"]``
      names the method, energy and status of the verified point (never relabelled);
    * otherwise the original status (``"failed"``) stays: nothing is proved;
      ``info["diagnosis"]`` says what is known.

    Parameters
    ----------
    solution : Solution
    full : bool
        Run the solver-based parts of :func:`diagnose` too.
    **diagnose_options
        Passed to :func:`diagnose` when ``full`` (e.g. ``budget_solves``).

    Returns
    -------
    Solution
    """
    if solution.ok:
        return solution
    scenario = solution.scenario
    if full:
        # Reuse the failed result as the verdict at full demand only when it came from the
        # diagnosis' own solver (the joint NLP); a failed SCA run says nothing about it.
        reuse = solution if solution.method == "joint" and "solve" not in diagnose_options \
            else None
        diagnosis = diagnose(scenario, attempted=reuse, tol=solution.tol, **diagnose_options)
    else:
        diagnosis = diagnose(scenario, budget_solves=0, search_solves=0, attempted=solution,
                             tol=solution.tol)
    if diagnosis.feasible and diagnosis.best is not None:
        # Another solver found a point meeting every demand: the scenario is feasible, this
        # method failed on it. Keep the method's own (failed) result; say where the point is.
        best = diagnosis.best
        solution.info["diagnosis"] = diagnosis.to_dict()
        solution.info["infeasibility_certified"] = False
        solution.info["diagnosis_point"] = {"method": best.method, "energy": best.energy,
                                            "status": best.status}
        return solution
    if diagnosis.certified:
        return infeasible_solution(scenario, solution.method, diagnosis,
                                   solver_status=solution.solver_status, q=solution.q,
                                   P=solution.P, X=solution.X,
                                   iterations=solution.iterations,
                                   build_time=solution.build_time,
                                   solve_time=solution.solve_time, info=solution.info)
    solution.info["diagnosis"] = diagnosis.to_dict()
    solution.info["infeasibility_certified"] = False
    return solution


# --------------------------------------------------------------------------- bad input
def format_error(exc: BaseException) -> str:
    """One line for humans from an input error (``ScenarioFileError`` / ``ValueError``).

    The messages of :mod:`casadi_uav.io` and :mod:`casadi_uav.scenario` already name the
    file and the field; this only joins lines and caps the length at
    :data:`MAX_ERROR_CHARS` (a long offending value is cut, the field name comes first).

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    str
    """
    text = " ".join(str(exc).split()) or type(exc).__name__
    if len(text) > MAX_ERROR_CHARS:
        text = text[: MAX_ERROR_CHARS - 3] + "..."
    return text
