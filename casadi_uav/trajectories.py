"""Trajectories: the benchmark schemes of Section V and simple helpers (geometry only).

Each function returns the N hover points q[1..N] as an array of shape (N, 2), in m; the fixed
ends q[0] = q_ui and q[N+1] = q_uf (14c) are added by :func:`casadi_uav.model.full_trajectory`.
The energies of the benchmarks come from the fixed-trajectory mode of the joint NLP
(:func:`casadi_uav.joint.solve_fixed_trajectory`).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .model import flight_lengths
from .scenario import Scenario

__all__ = [
    "benchmark1",
    "benchmark2",
    "straight_line",
    "random_trajectory",
    "project_speed",
    "tour_orders",
    "tour_hover_points",
    "TOUR_LAYOUTS",
    "BENCHMARK2_HALF_SPAN",
    "TRAJECTORIES",
]

#: x-coordinate magnitude of the first/last hover point of benchmark 2 (Section V), m.
BENCHMARK2_HALF_SPAN = 0.7778


def benchmark1(scenario: Scenario) -> np.ndarray:
    """Benchmark 1 (Section V): fly to the centre [0, 0] and hover there for all N slots.

    Returns
    -------
    ndarray, shape (N, 2), m
    """
    return np.zeros((scenario.N, 2))


def benchmark2(scenario: Scenario) -> np.ndarray:
    """Benchmark 2 (Section V): N evenly spaced points from [-0.7778, 0] to [0.7778, 0].

    Both ends are included (docs/formulation.md, section 6, item 10); with N = 1 the
    single point is [0, 0].

    Returns
    -------
    ndarray, shape (N, 2), m
    """
    q = np.zeros((scenario.N, 2))
    if scenario.N > 1:
        q[:, 0] = np.linspace(-BENCHMARK2_HALF_SPAN, BENCHMARK2_HALF_SPAN, scenario.N)
    return q


def straight_line(scenario: Scenario) -> np.ndarray:
    """N hover points evenly spaced on the segment q_ui -> q_uf (N + 1 equal flights).

    This is the minimum-propulsion trajectory of (12).

    Returns
    -------
    ndarray, shape (N, 2), m
    """
    frac = np.arange(1, scenario.N + 1) / (scenario.N + 1)
    return scenario.q_start[None, :] + frac[:, None] * (scenario.q_end - scenario.q_start)[None, :]


def project_speed(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Shrink a trajectory towards the straight line until every flight obeys V_max (14d).

    Parameters
    ----------
    scenario : Scenario
    q : ndarray, shape (N, 2)
        Hover points, m.

    Returns
    -------
    ndarray, shape (N, 2), m
        ``line + s (q - line)`` with the largest s in [0, 1] (bisection) that satisfies
        ||q[n+1] - q[n]|| <= V_max t for all n; the straight line itself always does when
        ||q_uf - q_ui|| <= (N + 1) V_max t.
    """
    q = np.asarray(q, float)
    line = straight_line(scenario)
    limit = scenario.v_max * scenario.t_move

    def ok(s: float) -> bool:
        return bool(np.all(flight_lengths(scenario, line + s * (q - line)) <= limit * (1 - 1e-9)))

    if ok(1.0):
        return q.copy()
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return line + lo * (q - line)


def random_trajectory(scenario: Scenario, rng: np.random.Generator,
                      spread: float | None = None) -> np.ndarray:
    """A random speed-feasible trajectory for multi-start.

    Hover points are drawn uniformly over the bounding box of the devices, start and end
    (enlarged by ``spread``, m; default 0.1 of its size), sorted along the start->end axis, and
    then :func:`project_speed` is applied.

    Parameters
    ----------
    scenario : Scenario
    rng : numpy.random.Generator
    spread : float, optional
        Margin added around the bounding box, m.

    Returns
    -------
    ndarray, shape (N, 2), m
    """
    pts = np.vstack([scenario.devices, scenario.q_start, scenario.q_end])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = 0.1 * float(np.max(hi - lo)) if spread is None else float(spread)
    q = rng.uniform(lo - margin, hi + margin, size=(scenario.N, 2))
    axis = scenario.q_end - scenario.q_start
    if np.linalg.norm(axis) > 0:
        q = q[np.argsort(q @ axis)]
    return project_speed(scenario, q)


#: Layouts of :func:`tour_hover_points`.
TOUR_LAYOUTS = ("pairs", "cycle")


def tour_orders(scenario: Scenario, limit: int) -> list[tuple[int, ...]]:
    """Device orders by the length of the tour q_ui -> devices -> q_uf, shortest first.

    Every order for K! <= 5040 (exact); otherwise the nearest-neighbour tours from each
    device.

    Parameters
    ----------
    scenario : Scenario
    limit : int
        Most orders returned.

    Returns
    -------
    list of tuple of int
        Device indices in visiting order.
    """
    K = scenario.K

    def length(order: tuple[int, ...]) -> float:
        pts = np.vstack([scenario.q_start, scenario.devices[list(order)], scenario.q_end])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    if math.factorial(K) <= 5040:
        orders = sorted(itertools.permutations(range(K)), key=length)
    else:  # nearest-neighbour tours from each device
        orders = []
        for first in range(K):
            order, left = [first], set(range(K)) - {first}
            while left:
                last = scenario.devices[order[-1]]
                nxt = min(left, key=lambda k: float(np.sum((scenario.devices[k] - last) ** 2)))
                order.append(nxt)
                left.remove(nxt)
            orders.append(tuple(order))
        orders.sort(key=length)
    return orders[:limit]


def tour_hover_points(scenario: Scenario, order: tuple[int, ...], layout: str) -> np.ndarray:
    """Hover points above the devices in a tour order (a fly-hover start).

    Parameters
    ----------
    scenario : Scenario
    order : tuple of int
        Device indices in visiting order (:func:`tour_orders`).
    layout : {"pairs", "cycle"}
        ``pairs``: slot n above device order[n K // N] (consecutive slots per device);
        ``cycle``: slot n above device order[n mod K].

    Returns
    -------
    ndarray, shape (N, 2), m
        Not projected onto the speed limit (14d).
    """
    if layout not in TOUR_LAYOUTS:
        raise ValueError(f"layout must be one of {TOUR_LAYOUTS}, got {layout!r}")
    K, N = scenario.K, scenario.N
    slots = [n * K // N if layout == "pairs" else n % K for n in range(N)]
    return scenario.devices[[order[i] for i in slots]].astype(float)


#: Named trajectories, for CLIs and sweeps.
TRAJECTORIES = {
    "benchmark1": benchmark1,
    "benchmark2": benchmark2,
    "straight": straight_line,
}
