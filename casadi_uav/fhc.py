"""Fly-hover-communicate: the baseline ``benchmark-fhc`` (docs/formulation.md, section 4.1).

The first design of Zeng, Xu and Zhang ("Energy minimization for wireless communication with
rotary-wing UAV", IEEE TWC 2019), in the half-duplex slot model of this package (section
7.1) with free durations (section 7.6):

* **Tour.** The UAV visits one hover point above each device, in the order of the shortest
  path q_ui -> the K devices -> q_uf (:func:`shortest_tour`: exact, by Held-Karp dynamic
  programming, for K <= :data:`EXACT_TOUR_MAX`; nearest neighbour + 2-opt above, not
  guaranteed shortest).
* **Slots.** K of the N slots hold the hover points (their order along the tour, the slot of
  each device chosen by a dynamic programme over increasing slot indices, as each slot has its
  own channel draw); the other N - K slots are waypoints of zero duration on the tour (at the
  previous hover point, or q_ui before the first), reached by flights of length 0 and time 0.
* **Service.** In its slot, device k alone is served: a WPT part d_w with the rank-1 beam
  X = p v v^H, v the principal eigenvector of conj(h_k) h_k^T + kappa diag(|h_k|^2) (it
  maximises the received power (11) of device k), then an upload part d_u in which only device
  k sends, at P_k, to the silent UAV (the others send nothing; they do harvest from the beam).
* **What is optimised.** d_w, d_u, p and P_k per device and every flight's time, to minimise
  hover + WPT + flight energy subject to R_k bits (14a), energy causality (14b) (what device k
  harvested from the earlier beams and in its own WPT part covers its upload energy P_k d_u),
  P_max, v_max and the mission-time cap T_max. The cap is dualised: for a price lambda >= 0
  (J/s) of mission time each device and each flight minimises its energy + lambda x its time
  (closed forms and 1-D searches below), and lambda is the smallest that meets T_max (a
  bisection; lambda = 0 when the cap does not bind). Flights then run at the speed V that
  minimises (P(V) + lambda) / V, the minimum-energy speed where the time allows; for the
  paper's quadratic propulsion (12), the slowest speed the cap allows.

The result is a half-duplex :class:`~casadi_uav.solution.Solution` (alpha, durations N x 3,
flight_times N + 1) whose energy and feasibility are the evaluator's
(:func:`casadi_uav.model.evaluate`). It needs ``scenario.durations == "free"`` and N >= K
(:func:`check_scenario`: a ``ValueError`` otherwise, exit 2 on the command line).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .model import zero_forcing
from .options import JointOptions
from .plugins import LINEAR_HARVEST
from .scenario import Scenario
from .solution import Solution

__all__ = ["EXACT_TOUR_MAX", "METHOD_NAME", "shortest_tour", "tour_length", "check_scenario",
           "solve_fhc"]

#: The registry name of the method.
METHOD_NAME = "benchmark-fhc"
#: Largest K whose tour is exact (Held-Karp, O(2^K K^2)); above, nearest neighbour + 2-opt.
EXACT_TOUR_MAX = 10
#: Relative margins that keep the constructed point strictly inside (14a), (14b) and T_max.
_BITS_MARGIN = 1e-9
_ENERGY_MARGIN = 1e-9
_TIME_MARGIN = 1e-9
#: Bisection steps on the price of time lambda (log scale) and their relative stop.
_PRICE_STEPS = 200
_PRICE_REL_GAP = 1e-12
#: Grid points and golden-section steps of the 1-D searches (flight time, beam power).
_GRID = 200
_GOLDEN_STEPS = 80
_LN2 = math.log(2.0)
#: Largest exponent a ln 2 / d_u used for the upload power (e^700 ~ 1e304: finite).
_MAX_EXPONENT = 700.0


# --------------------------------------------------------------------------- the tour
def tour_length(start: np.ndarray, end: np.ndarray, points: np.ndarray,
                order: np.ndarray) -> float:
    """Length of the path start -> points[order[0]] -> ... -> points[order[-1]] -> end, m.

    Parameters
    ----------
    start, end : array, shape (2,)
        Ends of the path, m.
    points : array, shape (K, 2)
        Points to visit, m.
    order : array of int, shape (K,)
        Visiting order (a permutation of 0..K-1).

    Returns
    -------
    float, m
    """
    path = np.vstack([np.asarray(start, float)[None], np.asarray(points, float)[list(order)],
                      np.asarray(end, float)[None]])
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _held_karp(dist_start: np.ndarray, dist: np.ndarray, dist_end: np.ndarray) -> list[int]:
    """Exact shortest Hamiltonian path from the start through every point to the end."""
    K = len(dist_start)
    full = (1 << K) - 1
    cost = np.full((1 << K, K), np.inf)
    parent = np.full((1 << K, K), -1, dtype=int)
    for j in range(K):
        cost[1 << j, j] = dist_start[j]
    for mask in range(1, full + 1):
        row = cost[mask]
        if not np.isfinite(row).any():
            continue
        for j in range(K):
            if mask & (1 << j):
                continue
            cand = row + dist[:, j]
            i = int(np.argmin(cand))
            new = mask | (1 << j)
            if cand[i] < cost[new, j]:
                cost[new, j], parent[new, j] = cand[i], i
    last = int(np.argmin(cost[full] + dist_end))
    order, mask = [], full
    while last >= 0:
        order.append(last)
        last, mask = int(parent[mask, last]), mask & ~(1 << last)
    return order[::-1]


def _nearest_two_opt(start: np.ndarray, end: np.ndarray, points: np.ndarray) -> list[int]:
    """Nearest-neighbour path from the start, improved by 2-opt (segment reversals) with the
    ends fixed, until no reversal shortens it (a local optimum, not the shortest path)."""
    K = len(points)
    left, here, order = set(range(K)), np.asarray(start, float), []
    while left:
        nxt = min(left, key=lambda j: (float(np.linalg.norm(points[j] - here)), j))
        order.append(nxt)
        left.remove(nxt)
        here = points[nxt]
    best = tour_length(start, end, points, order)
    improved = True
    while improved:
        improved = False
        for i, j in itertools.combinations(range(K), 2):
            trial = order[:i] + order[i:j + 1][::-1] + order[j + 1:]
            length = tour_length(start, end, points, trial)
            if length < best * (1.0 - 1e-12):
                order, best, improved = trial, length, True
    return order


def shortest_tour(start: np.ndarray, end: np.ndarray, points: np.ndarray
                  ) -> tuple[np.ndarray, float, bool]:
    """The visiting order of the shortest path start -> every point -> end.

    Parameters
    ----------
    start, end : array, shape (2,)
        Fixed ends (q_ui, q_uf), m.
    points : array, shape (K, 2)
        The points to visit (the devices' ground positions), m.

    Returns
    -------
    order : ndarray of int, shape (K,)
        Visiting order.
    length : float
        Its length, m.
    exact : bool
        True when the order is proved shortest (Held-Karp, K <= :data:`EXACT_TOUR_MAX`);
        False for the nearest-neighbour + 2-opt path above that.
    """
    start, end = np.asarray(start, float), np.asarray(end, float)
    points = np.asarray(points, float).reshape(-1, 2)
    K = len(points)
    if K == 0:
        return np.zeros(0, int), float(np.linalg.norm(end - start)), True
    if K <= EXACT_TOUR_MAX:
        dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
        order = _held_karp(np.linalg.norm(points - start, axis=1), dist,
                           np.linalg.norm(points - end, axis=1))
        exact = True
    else:
        order, exact = _nearest_two_opt(start, end, points), False
    order = np.array(order, int)
    return order, tour_length(start, end, points, order), exact


# --------------------------------------------------------------------------- the refusal
def check_scenario(scenario: Scenario) -> None:
    """Raise ``ValueError`` when ``benchmark-fhc`` cannot solve ``scenario``: its durations
    are fixed (the fly-hover-communicate design chooses how long it hovers where) or it has
    fewer slots than devices (N < K: one hover slot per device)."""
    if not scenario.free_durations:
        raise ValueError(f"method {METHOD_NAME} needs free durations (the scenario field "
                         f"\"durations\": \"free\"); this scenario's durations are "
                         f"'{scenario.durations}'")
    if scenario.N < scenario.K:
        raise ValueError(f"method {METHOD_NAME} needs a slot per device: N = {scenario.N} "
                         f"< K = {scenario.K}")


# --------------------------------------------------------------------------- 1-D searches
def _golden_min(fun, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Vectorised golden-section minimisation of a unimodal ``fun`` on [lo, hi] (arrays)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = np.array(lo, float), np.array(hi, float)
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = fun(c), fun(d)
    for _ in range(_GOLDEN_STEPS):
        left = fc < fd  # the minimum is in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        new = np.where(left, b - g * (b - a), a + g * (b - a))
        fnew = fun(new)
        c, d = np.where(left, new, d), np.where(left, c, new)
        fc, fd = np.where(left, fnew, fd), np.where(left, fc, fnew)
    return 0.5 * (a + b)


def _grid_then_golden(fun, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Minimise ``fun`` (vectorised over rows) on [lo, hi] per row: a log grid, then golden
    section around its best point. ``lo`` > 0."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    frac = np.linspace(0.0, 1.0, _GRID)
    grid = lo[:, None] * (hi / lo)[:, None] ** frac[None, :]
    values = fun(grid)
    best = np.argmin(values, axis=1)
    rows = np.arange(len(lo))
    a = grid[rows, np.maximum(best - 1, 0)]
    b = grid[rows, np.minimum(best + 1, _GRID - 1)]
    x = _golden_min(lambda t: fun(t[:, None])[:, 0], a, b)
    # never worse than the grid's best (a flat or kinked function)
    keep = fun(x[:, None])[:, 0] <= values[rows, best]
    return np.where(keep, x, grid[rows, best])


def _flight_times(scenario: Scenario, lengths: np.ndarray, price: float,
                  cap: float) -> np.ndarray:
    """Time of each flight minimising its energy t P(d / t) (or (12)) + price x t, s, with
    d / v_max <= t <= max(cap, d / v_max); flights of length 0 take 0 s."""
    lengths = np.asarray(lengths, float)
    out = np.zeros_like(lengths)
    moving = lengths > 0
    if not np.any(moving):
        return out
    d = lengths[moving]
    lo = d / scenario.v_max
    hi = np.maximum(cap, lo * (1.0 + 1e-9))
    prop = scenario.propulsion

    def cost(t):
        return prop.flight_energy(scenario, d[:, None], t) + price * t

    out[moving] = np.clip(_grid_then_golden(cost, lo, hi), lo, hi)
    return out


# --------------------------------------------------------------------------- one device
@dataclass(frozen=True)
class _Link:
    """Device k in slot n, the UAV above it: the upload SINR per W of device power
    c = r |z h|^2 / (sigma^2 ||z||^2) (1/W), the beam direction v and the received power per
    W of beam before path loss lam (the largest eigenvalue), and the path gain r = 1/L^2."""

    c: float
    v: np.ndarray
    lam: float
    r: float


def _links(scenario: Scenario) -> list[list[_Link]]:
    """:class:`_Link` of every device (rows) and slot (columns)."""
    Z = zero_forcing(scenario.h)  # (N, K, M)
    r = 1.0 / scenario.L**2
    out = []
    for k in range(scenario.K):
        row = []
        for n in range(scenario.N):
            h, z = scenario.h[n, k], Z[n, k]
            gain = abs(np.dot(z, h)) ** 2
            c = r * gain / (scenario.sigma2 * float(np.real(np.vdot(z, z))))
            A = np.outer(np.conj(h), h) + scenario.kappa * np.diag(np.abs(h) ** 2)
            w, V = np.linalg.eigh(A)
            row.append(_Link(c, V[:, -1], float(w[-1]), r))
        out.append(row)
    return out


def _beam_powers(scenario: Scenario, lam: np.ndarray, r: float, per_second: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Beam power p (trace X, W) in (0, P_max / (1 + kappa)] of every link maximising the
    harvest per J of a WPT second, H(p) / ((1 + kappa) p + per_second), and the harvest H(p),
    W; ``lam`` the links' received power per W of beam before path loss (any shape), ``r`` the
    path gain (1/m^2), ``per_second`` the hover power plus the price of time (W). A linear
    harvester takes the full power."""
    lam = np.asarray(lam, float)
    top = scenario.p_max / (1.0 + scenario.kappa)
    harv = scenario.harvester
    flat = lam.reshape(-1)

    def rate(p, gain):
        return harv.harvested(r, gain * p, scenario.eta)

    if LINEAR_HARVEST in harv.capabilities:
        p = np.full(flat.shape, top)
    else:
        def neg(p):
            gain = flat[:, None] if np.ndim(p) == 2 else flat
            return -rate(p, gain) / ((1.0 + scenario.kappa) * p + per_second)

        p = _grid_then_golden(neg, np.full(flat.shape, top * 1e-9), np.full(flat.shape, top))
    return p.reshape(lam.shape), rate(p, flat).reshape(lam.shape)


def _phi(x: float) -> float:
    """e^x (x - 1) + 1 for x >= 0, without cancellation (x^2/2 + x^3/3 + ... near 0)."""
    if x < 1e-3:
        return x * x * (0.5 + x * (1.0 / 3.0 + x / 8.0))
    return x * math.exp(x) - math.expm1(x)


def _serve(a: float, c: float, stored: float, harvest: float, wpt_cost: float,
           upload_cost: float, cap: float) -> tuple[float, float, float]:
    """The upload time d_u, power P and WPT time d_w of one device, s, W, s.

    Minimises upload_cost d_u + wpt_cost d_w (J/s each) subject to d_u log2(1 + c P) = a
    (a = R / B, s) and P d_u <= stored + harvest d_w (J). With g(d) = d (2^{a/d} - 1) the
    upload energy is g(d_u) / c (convex, decreasing in d_u): the stationary point of
    upload_cost d + (wpt_cost / harvest)(g(d) / c - stored) is d* = a ln 2 / x with
    e^x (x - 1) + 1 = upload_cost harvest c / wpt_cost; d0 with g(d0) = c stored is where the
    stored energy alone suffices (beyond it the cost only grows); the optimum is min(d*, d0),
    capped at ``cap``."""
    aln = a * _LN2
    y = upload_cost * harvest * c / wpt_cost if wpt_cost > 0 else math.inf
    if y <= 0:
        d_star = math.inf  # free upload seconds: as long as allowed
    elif not math.isfinite(y):
        d_star = 0.0
    else:
        hi = max(2.0, math.log(y) + 2.0)
        x = brentq(lambda x: _phi(x) - y, 0.0, hi, xtol=1e-300, rtol=1e-15)
        d_star = aln / x if x > 0 else math.inf
    d_zero = math.inf
    m = c * stored / aln
    if m > 1.0:
        hi = min(700.0, max(1.0, 2.0 * math.log(m) + 2.0))
        x0 = brentq(lambda x: math.expm1(x) / x - m, 1e-300, hi, xtol=1e-300, rtol=1e-15)
        d_zero = aln / x0
    d_u = min(d_star, d_zero, cap)
    if not d_u > 0:  # no finite optimum (a free WPT second): the shortest sensible upload
        d_u = min(aln, cap)
    # an upload too long for any power (a demand beyond reach): a huge, finite power, the
    # evaluator reports the violation
    P = math.expm1(min(aln / d_u, _MAX_EXPONENT)) / c
    need = P * d_u - stored
    if need <= 0:
        return d_u, P, 0.0
    d_w = need / harvest if harvest > 0 else cap
    return d_u, P, min(d_w, cap)


# --------------------------------------------------------------------------- the plan
@dataclass
class _Plan:
    """The decisions at one price of time: per tour position the slot, times and powers."""

    price: float
    slots: list[int]
    d_w: np.ndarray
    d_u: np.ndarray
    P: np.ndarray
    p: np.ndarray
    flights: np.ndarray

    @property
    def mission_time(self) -> float:
        return float(np.sum(self.d_w) + np.sum(self.d_u) + np.sum(self.flights))


class _Problem:
    """A scenario, its tour and links: the plan at a price of time (:meth:`plan`)."""

    def __init__(self, scenario: Scenario, order: np.ndarray) -> None:
        self.s = scenario
        self.order = [int(k) for k in order]
        self.links = _links(scenario)
        self.lam = np.array([[link.lam for link in row] for row in self.links])
        self._beam_price: float | None = None
        self._beam_cache: tuple[np.ndarray, np.ndarray] = (self.lam, self.lam)
        self.hover = float(scenario.propulsion.hover_power(scenario))
        pts = scenario.devices[self.order]
        path = np.vstack([scenario.q_start[None], pts, scenario.q_end[None]])
        self.legs = np.linalg.norm(np.diff(path, axis=0), axis=1)  # K + 1 legs, m
        self.cap = scenario.mission_time_cap
        self.demand = np.asarray(scenario.R, float) * (1.0 + _BITS_MARGIN) / scenario.B

    def _device(self, j: int, n: int, price: float, stored: float
                ) -> tuple[float, float, float, float, float]:
        """(Lagrangian cost, d_u, P, d_w, p) of tour position j served in slot n."""
        k = self.order[j]
        link = self.links[k][n]
        upload_cost = self.hover + price
        p, harvest = (float(x[k, n]) for x in self._beams(price))
        wpt_cost = upload_cost + (1.0 + self.s.kappa) * p
        d_u, P, d_w = _serve(float(self.demand[k]), link.c, stored, harvest, wpt_cost,
                             upload_cost, self.cap)
        return upload_cost * d_u + wpt_cost * d_w, d_u, P, d_w, p

    def _beams(self, price: float) -> tuple[np.ndarray, np.ndarray]:
        """Beam power and harvest (K, N) of every link at ``price`` (:func:`_beam_powers`),
        kept for the last price asked."""
        if self._beam_price != price:
            self._beam_cache = _beam_powers(self.s, self.lam, 1.0 / self.s.L**2,
                                            self.hover + price)
            self._beam_price = price
        return self._beam_cache

    def _slots(self, price: float) -> list[int]:
        """Increasing slots of the tour positions minimising the summed Lagrangian cost of
        the devices (each from an empty battery), by dynamic programming over (position,
        slot): best[j, n] = cost[j, n] + min over m < n of best[j - 1, m]."""
        K, N = self.s.K, self.s.N
        cost = np.array([[self._device(j, n, price, 0.0)[0] for n in range(N)]
                         for j in range(K)])
        best = np.full((K, N), np.inf)
        arg = np.zeros((K, N), int)
        best[0] = cost[0]
        for j in range(1, K):
            am = 0  # argmin of best[j - 1, :n]
            for n in range(1, N):
                if best[j - 1, n - 1] < best[j - 1, am]:
                    am = n - 1
                arg[j, n] = am
                best[j, n] = cost[j, n] + best[j - 1, am]
        slots = [int(np.argmin(best[K - 1]))]
        for j in range(K - 1, 0, -1):
            slots.append(int(arg[j, slots[-1]]))
        return slots[::-1]

    def plan(self, price: float, slots: list[int] | None = None) -> _Plan:
        """The decisions at ``price`` (J/s): slots (chosen when None), then the devices in
        tour order with what they harvested from the earlier beams, and the flights."""
        s, K = self.s, self.s.K
        slots = self._slots(price) if slots is None else slots
        stored = np.zeros(s.K)
        d_w, d_u, P, p = (np.zeros(K) for _ in range(4))
        for j in range(K):
            k, n = self.order[j], slots[j]
            _, d_u[j], P[j], d_w[j], p[j] = self._device(j, n, price, float(stored[k]))
            d_w[j] *= 1.0 + _ENERGY_MARGIN
            stored += d_w[j] * self._harvest_all(j, n, p[j])
            stored[k] -= P[j] * d_u[j]
        flights = _flight_times(s, self.legs, price, self.cap)
        return _Plan(price, list(slots), d_w, d_u, P, p, flights)

    def _harvest_all(self, j: int, n: int, p: float) -> np.ndarray:
        """Harvested power of every device (W) under the beam of tour position j in slot n."""
        s = self.s
        X = self.beam(j, n, p)
        W = X + s.kappa * np.diag(np.diag(X))
        q = s.devices[self.order[j]]
        r = 1.0 / (s.L**2 + np.sum((s.devices - q) ** 2, axis=1))
        h = s.h[n]
        quad = np.real(np.einsum("km,ml,kl->k", h, W, np.conj(h)))
        return s.harvester.harvested(r, quad, s.eta)

    def beam(self, j: int, n: int, p: float) -> np.ndarray:
        """X = p v v^H of tour position j in slot n, W."""
        v = self.links[self.order[j]][n].v
        return p * np.outer(v, np.conj(v))


def _search_price(problem: _Problem, target: float) -> tuple[_Plan, int, bool]:
    """The smallest price of time whose plan meets ``target`` seconds: (plan, plans made,
    met). Not met: the plan of the largest price tried (the shortest mission found)."""
    made = 1
    plan = problem.plan(0.0)
    if plan.mission_time <= target:
        return plan, made, True
    scale = max(problem.hover, problem.s.p_max, 1e-300)
    lo, hi = 0.0, scale * 1e-6
    best = None
    while hi < scale * 1e30:
        trial = problem.plan(hi)
        made += 1
        if trial.mission_time <= target:
            best = trial
            break
        lo, hi = hi, hi * 10.0
    if best is None:
        return trial, made, False
    lo = max(lo, hi * 1e-30)
    for _ in range(_PRICE_STEPS):
        if hi / lo - 1.0 <= _PRICE_REL_GAP:
            break
        mid = math.sqrt(lo * hi)
        trial = problem.plan(mid)
        made += 1
        if trial.mission_time <= target:
            best, hi = trial, mid
        else:
            lo = mid
    return best, made, True


def solve_fhc(scenario: Scenario, options: JointOptions | None = None,
              warm_start: Solution | None = None) -> Solution:
    """Solve ``scenario`` by fly-hover-communicate (module docstring).

    Parameters
    ----------
    scenario : Scenario
        With ``durations == "free"`` and N >= K (:func:`check_scenario`).
    options : JointOptions, optional
        Ignored (the method has no options; the type is the registry's).
    warm_start : Solution, optional
        Ignored (the signature of :class:`casadi_uav.methods.Method`'s ``solve``).

    Returns
    -------
    Solution
        Method ``"benchmark-fhc"``, half duplex: hover points q (N, 2) m, powers P (N, K) W,
        beams X (N, M, M) W, alpha (N,), durations (N, 3) s, flight_times (N + 1,) s; energy
        and status from the evaluator. ``info``: ``tour`` (device order), ``tour_length``
        (m), ``tour_exact``, ``slots`` (the slot of each tour position, 0-based),
        ``time_price`` (lambda, J/s), ``cap_binding``, ``plans`` (plans evaluated).

    Raises
    ------
    ValueError
        Fixed durations, or N < K.
    """
    check_scenario(scenario)
    started = time.perf_counter()
    s = scenario
    order, length, exact = shortest_tour(s.q_start, s.q_end, s.devices)
    problem = _Problem(s, order)
    target = s.mission_time_cap * (1.0 - _TIME_MARGIN)
    plan, made, met = _search_price(problem, target)
    N, K, M = s.N, s.K, s.M
    q = np.zeros((N, 2))
    P = np.zeros((N, K))
    X = np.zeros((N, M, M), complex)
    D = np.zeros((N, 3))
    alpha = np.zeros(N)
    times = np.zeros(N + 1)
    where = s.q_start.copy()
    served = dict(zip(plan.slots, range(K), strict=True))
    for n in range(N):
        j = served.get(n)
        if j is not None:
            k = problem.order[j]
            times[n] = plan.flights[j]  # the leg to this device
            where = s.devices[k].copy()
            P[n, k] = plan.P[j]
            X[n] = problem.beam(j, n, plan.p[j])
            D[n] = (plan.d_w[j], 0.0, plan.d_u[j])
            total = plan.d_w[j] + plan.d_u[j]
            alpha[n] = plan.d_w[j] / total if total > 0 else 0.0
        q[n] = where
    times[N] = plan.flights[K]
    elapsed = time.perf_counter() - started
    status = ("mission-time cap met" if met else
              "mission-time cap unreachable: the shortest mission found is returned")
    sol = Solution(
        s, METHOD_NAME, q, P, X, converged=met,
        solver_status=f"fly-hover-communicate: {status} (time price {plan.price:.6g} J/s)",
        iterations=made, solve_time=elapsed,
        info={"tour": order.tolist(), "tour_length": length, "tour_exact": exact,
              "slots": list(plan.slots), "time_price": plan.price,
              "cap_binding": plan.price > 0, "plans": made},
        alpha=alpha, durations=D, flight_times=times)
    return sol
