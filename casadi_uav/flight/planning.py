"""Plans of the remaining mission: horizon scenarios, planning channels and the planner.

A re-plan at slot n covers the H = N - n slots left: it is an ordinary :class:`Scenario` of H
slots (:func:`horizon_scenario`) whose first slot carries the revealed channels of slot n and
whose later slots carry *planning channels* (:class:`SampledFutures`: draws of the
statistics; :class:`QuantileChannel`: one deterministic channel at a chosen quantile of the
zero-forcing and beamforming gains), flown from the hover point q[n] (fixed), from the energy
each device holds and for the bits it still owes.

:class:`JointPlanner` solves such horizons with the joint NLP's parametric steps
(:class:`casadi_uav.joint.JointNLP`: initial stored energy, first hover point fixed, lowered
bit rows, warm starts shifted by one slot with :meth:`Layout.shift`), one planning sample
(S = 1). It is the one place a policy calls a solver (``plan(scenarios, ...) -> Plan``), so a
multi-sample planner drops in here.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..joint import get_solver
from ..model import FEASIBILITY_TOL, evaluate, slot_fractions, uploaded_bits
from ..scenario import Scenario
from .statistics import ChannelStatistics

__all__ = ["Plan", "JointPlanner", "horizon_scenario", "slot_scenario", "SampledFutures", "QuantileChannel",
           "straight_to_end", "PLAN_IPOPT_OPTIONS", "QUANTILE_POOL"]

#: IPOPT options of a re-plan (over the package defaults): tol 1e-8 and at most 400
#: iterations (a slot lasts T / N; a plan that needs more falls back).
PLAN_IPOPT_OPTIONS: dict[str, Any] = {"tol": 1e-8, "max_iter": 400}
#: Channel draws behind a :class:`QuantileChannel` (per device marginal quantiles).
QUANTILE_POOL = 4096
#: Seed of the pool of :class:`QuantileChannel` (a fixed property of the statistics).
QUANTILE_POOL_SEED = 20240619


def slot_scenario(scenario: Scenario, n: int) -> Scenario:
    """The one-slot scenario of slot n (its channels, the slot's length T / N): one slot's
    decision applied or judged with the evaluator."""
    return scenario.replace(N=1, T=scenario.slot_time, h=scenario.h[n: n + 1],
                            H_si=scenario.H_si[n: n + 1])


def horizon_scenario(template: Scenario, h: np.ndarray, H_si: np.ndarray,
                     q_start: np.ndarray | None = None) -> Scenario:
    """The scenario of a horizon of H = len(h) slots of ``template`` (same slot length T / N).

    Parameters
    ----------
    template : Scenario
        The mission's parameters.
    h : array of complex, shape (H, K, M)
    H_si : array of complex, shape (H, M, M)
    q_start : array, shape (2,), optional
        Where the horizon starts, m (default the mission's start): a re-plan starts at the
        hover point where the UAV is, and fixes its first hover point there.
    """
    H = int(np.shape(h)[0])
    changes: dict[str, Any] = {"h": h, "H_si": H_si}
    if H != template.N:
        changes.update(N=H, T=H * template.slot_time)
    if q_start is not None:
        changes["q_start"] = np.asarray(q_start, float)
    return template.replace(**changes)


def straight_to_end(template: Scenario, q_from: np.ndarray, H: int,
                    fixed_first: bool) -> np.ndarray:
    """H hover points on the straight line from ``q_from`` to the mission's end, m: the first
    at ``q_from`` itself when ``fixed_first``, else one step along."""
    q_from = np.asarray(q_from, float)
    steps = H if fixed_first else H + 1
    t = (np.arange(H) + (0 if fixed_first else 1)) / steps
    return q_from[None, :] + t[:, None] * (template.q_end - q_from)[None, :]


class SampledFutures:
    """Planning channels drawn from the statistics: S independent futures per re-plan.

    The draws of the re-plan at slot n come from ``default_rng([sample_seed, n, salt])``, so
    the same mission and seed give the same futures, whatever the true channels are.

    Parameters
    ----------
    statistics : ChannelStatistics
    samples : int
        S (>= 1).
    sample_seed : int
    """

    kind = "sampled"

    def __init__(self, statistics: ChannelStatistics, samples: int, sample_seed: int) -> None:
        if samples < 1:
            raise ValueError(f"samples = {samples} must be >= 1")
        self.statistics, self.samples, self.sample_seed = statistics, int(samples), sample_seed

    def future(self, n: int, slots: int, N: int) -> tuple[np.ndarray, np.ndarray]:
        """Planning channels of the ``slots`` slots after slot n - 1, for every sample.

        Returns
        -------
        h : ndarray, shape (S, slots, K, M)
        H_si : ndarray, shape (S, slots, M, M)
        """
        rng = np.random.default_rng([int(self.sample_seed), int(n), 0x5A])
        h, H_si = self.statistics.sample(rng, self.samples * slots)
        K, M = self.statistics.K, self.statistics.M
        return (h.reshape(self.samples, slots, K, M), H_si.reshape(self.samples, slots, M, M))


def _gains(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(zero-forcing gain 1 / ||z_k||^2, beamforming gain ||h_k||^2) of channels (S, K, M)."""
    H = np.swapaxes(h, -1, -2)
    HH = np.conj(np.swapaxes(H, -1, -2))
    Z = np.linalg.solve(HH @ H, HH)
    return 1.0 / np.sum(np.abs(Z) ** 2, axis=-1), np.sum(np.abs(h) ** 2, axis=-1)


class QuantileChannel:
    """One deterministic planning channel per quantile of the gains.

    A pool of :data:`QUANTILE_POOL` draws of the statistics gives each device's marginal
    distribution of its zero-forcing gain 1 / ||z_k||^2 (what an upload gets, (9)) and of its
    beamforming gain ||h_k||^2 (what a beam towards it harvests, (11)). The channel of
    quantile p is the pool draw closest (in log gains, every device) to the p-quantile of
    both: p = 0.5 a median channel, p = 0.1 a pessimistic one (90 % of the slots are better).
    Its H_si is that draw's own. The mean channel is no planning model: with zero forcing
    at K = M the mean noise enhancement E ||z_k||^2 is infinite.

    Parameters
    ----------
    statistics : ChannelStatistics
    quantile : float
        p of every future slot, in (0, 1).
    last_quantile : float, optional
        p of the mission's last slot when it lies in the future (a pessimistic last slot:
        the slot without recourse); default ``quantile``.
    last_slots : int
        How many of the mission's last slots get ``last_quantile``.
    """

    kind = "quantile"

    def __init__(self, statistics: ChannelStatistics, quantile: float,
                 last_quantile: float | None = None, last_slots: int = 1) -> None:
        for name, value in (("quantile", quantile), ("last_quantile", last_quantile)):
            if value is not None and not 0.0 < float(value) < 1.0:
                raise ValueError(f"{name} = {value!r} must lie in (0, 1)")
        self.statistics = statistics
        self.samples = 1
        self.quantile = float(quantile)
        self.last_quantile = self.quantile if last_quantile is None else float(last_quantile)
        self.last_slots = int(last_slots)
        rng = np.random.default_rng(QUANTILE_POOL_SEED)
        self._h, self._H_si = statistics.sample(rng, QUANTILE_POOL)
        zf, beam = _gains(self._h)
        self._log = np.concatenate([np.log(zf), np.log(beam)], axis=1)  # (pool, 2K)
        self._chosen: dict[float, int] = {}

    def index(self, p: float) -> int:
        """Pool index of the channel of quantile p."""
        if p not in self._chosen:
            target = np.quantile(self._log, p, axis=0)
            spread = np.std(self._log, axis=0)
            distance = np.sum(((self._log - target) / spread) ** 2, axis=1)
            self._chosen[p] = int(np.argmin(distance))
        return self._chosen[p]

    def channel(self, p: float) -> tuple[np.ndarray, np.ndarray]:
        """(h (K, M), H_si (M, M)) of quantile p."""
        i = self.index(p)
        return self._h[i], self._H_si[i]

    def future(self, n: int, slots: int, N: int) -> tuple[np.ndarray, np.ndarray]:
        """Planning channels of the ``slots`` slots n .. n + slots - 1 (the last
        ``last_slots`` of the mission at ``last_quantile``), one sample.

        Returns
        -------
        h : ndarray, shape (1, slots, K, M)
        H_si : ndarray, shape (1, slots, M, M)
        """
        K, M = self.statistics.K, self.statistics.M
        h = np.zeros((1, slots, K, M), complex)
        H_si = np.zeros((1, slots, M, M), complex)
        for j in range(slots):
            slot = n + j
            p = self.last_quantile if slot >= N - self.last_slots else self.quantile
            h[0, j], H_si[0, j] = self.channel(p)
        return h, H_si


@dataclass(eq=False)
class Plan:
    """A plan of the remaining H slots (energies J, powers W, bits bit, times s).

    Attributes
    ----------
    q : ndarray, shape (H, 2)
        Hover points, m (q[0] fixed at the current one in a re-plan).
    P : ndarray, shape (S, H, K)
    X : ndarray of complex, shape (S, H, M, M)
    fractions : ndarray, shape (S, H, 3)
    bits : ndarray, shape (S, H, K)
        Planned bits of each slot on each sample's channels.
    energy : float
        Planned energy of the horizon (propulsion + mean WPT energy), J.
    status : {"success", "feasible", "failed"}
        ``success``: the solver converged and the evaluator confirms every sample's bits,
        causality from the stored energy, P_max and speed; ``feasible``: confirmed, not
        converged; ``failed``: not confirmed.
    solver_status : str
    iterations : int
    solve_time : float
        Solver wall time, s.
    warm_started : bool
    vectors : dict or None
        Primal and dual vectors of the solve (for the next warm start).
    """

    q: np.ndarray
    P: np.ndarray
    X: np.ndarray
    fractions: np.ndarray
    bits: np.ndarray
    energy: float
    status: str
    solver_status: str
    iterations: int
    solve_time: float
    warm_started: bool = False
    vectors: dict | None = field(default=None, repr=False)

    @property
    def H(self) -> int:
        """Slots of the plan."""
        return int(self.q.shape[0])

    @property
    def ok(self) -> bool:
        """True for status ``success`` or ``feasible``."""
        return self.status in ("success", "feasible")

    def remainder(self, slots: int = 1) -> Plan:
        """The plan without its first ``slots`` slots (what is left after flying them; no
        vectors, status as planned)."""
        if not 0 <= slots < self.H:
            raise ValueError(f"a plan of {self.H} slots has no remainder after {slots}")
        return Plan(q=self.q[slots:], P=self.P[:, slots:], X=self.X[:, slots:],
                    fractions=self.fractions[:, slots:], bits=self.bits[:, slots:],
                    energy=math.nan, status=self.status, solver_status=self.solver_status,
                    iterations=0, solve_time=0.0, warm_started=False, vectors=None)

    def summary(self) -> dict[str, Any]:
        """Plain values for a flight's record (first sample's per-slot bits and WPT)."""
        return {"q": self.q.tolist(), "bits": self.bits[0].tolist(),
                "wpt_power": np.real(np.einsum("hii->h", self.X[0])).tolist(),
                "energy": self.energy, "status": self.status}


class JointPlanner:
    """Horizon plans with the joint NLP, one planning sample (S = 1).

    Parameters
    ----------
    K, M : int
    design : str
        A key of :data:`casadi_uav.model.DESIGNS`.
    harvester : {"linear", "logistic"}
    ipopt_options : dict, optional
        Overrides of :data:`PLAN_IPOPT_OPTIONS`.
    """

    samples = 1

    def __init__(self, K: int, M: int, design: str = "full-duplex",
                 harvester: str = "linear", ipopt_options: dict | None = None,
                 warm_start: bool = False) -> None:
        self.K, self.M, self.design, self.harvester = int(K), int(M), design, harvester
        self.ipopt_options = {**PLAN_IPOPT_OPTIONS, **(ipopt_options or {})}
        self.warm_start = bool(warm_start)

    def nlp(self, H: int):
        """The cached joint NLP of H slots."""
        return get_solver(self.K, self.M, H, design=self.design, harvester=self.harvester)

    def prepare(self, N: int) -> float:
        """Build the NLPs and IPOPT solvers of every horizon 1..N (before take-off); returns
        the wall time, s."""
        t0 = time.perf_counter()
        for H in range(1, N + 1):
            nlp = self.nlp(H)
            nlp.solver(self.ipopt_options)
            nlp.solver(self.ipopt_options, warm=True)
        return time.perf_counter() - t0

    def plan(self, scenarios: list[Scenario], *, first_q: np.ndarray | None = None,
             initial_energy: np.ndarray | None = None, bits_lower: np.ndarray | None = None,
             warm: Plan | None = None, warm_slots: int = 1,
             q_guess: np.ndarray | None = None) -> Plan:
        """Plan a horizon.

        Parameters
        ----------
        scenarios : list of Scenario
            The horizon on each planning sample (here exactly one).
        first_q : ndarray, shape (2,), optional
            Fix the first hover point there, m.
        initial_energy : ndarray, shape (K,), optional
            Energy each device holds, J (default 0).
        bits_lower : ndarray, shape (K,), optional
            Bits still owed as a fraction of R_k (default 1).
        warm : Plan, optional
            The previous plan, ``warm_slots`` slots longer: its vectors shifted by that many
            slots are the warm start; if that does not succeed, the plan is made from the
            default start on its remaining trajectory.
        warm_slots : int
            Slots flown since ``warm`` was made.
        q_guess : ndarray, shape (H, 2), optional
            Trajectory of the default start (default: the warm plan's remainder, else the
            straight line to the end), m.

        Returns
        -------
        Plan
        """
        if len(scenarios) != 1:
            raise ValueError(f"JointPlanner plans on one sample, got {len(scenarios)}")
        sc = scenarios[0]
        H = sc.N
        nlp = self.nlp(H)
        E0 = np.zeros(self.K) if initial_energy is None else np.maximum(
            np.asarray(initial_energy, float), 0.0)
        lower = np.ones(self.K) if bits_lower is None else np.asarray(bits_lower, float)
        bounds = nlp.step_bounds(first_q=first_q, bits_lower=lower)
        total_time, total_iter = 0.0, 0
        best: Plan | None = None
        if warm is not None and warm.H != H + warm_slots:
            raise ValueError(f"a warm plan of {warm.H} slots, {warm_slots} flown, does not "
                             f"start a horizon of {H}")
        if self.warm_start and warm is not None and warm.vectors is not None:
            x0, lam_x, lam_g = self.nlp(warm.H).layout.shift(
                warm.vectors["x"], warm.vectors["lam_x"], warm.vectors["lam_g"],
                slots=warm_slots)
            if first_q is not None:
                x0[nlp.layout.x_slices["q"].start: nlp.layout.x_slices["q"].start + 2] = \
                    first_q
            sol = nlp.run(sc, x0, ipopt_options=self.ipopt_options, lam_x0=lam_x,
                          lam_g0=lam_g, initial_energy=E0, bounds=bounds, method="plan")
            total_time += sol.solve_time
            total_iter += sol.iterations
            best = self._judge(sc, sol, E0, lower, warm=True)
            if best.status == "success":
                return best
        if q_guess is None:
            if warm is not None:
                q_guess = warm.q[warm_slots:].copy()
            else:
                start = sc.q_start if first_q is None else first_q
                q_guess = straight_to_end(sc, start, H, fixed_first=first_q is not None)
        q_guess = np.array(q_guess, float)
        if first_q is not None:
            q_guess[0] = first_q
        x0 = nlp.default_x0(sc, q_guess, initial_energy=E0)
        sol = nlp.run(sc, x0, ipopt_options=self.ipopt_options, initial_energy=E0,
                      bounds=bounds, method="plan")
        total_time += sol.solve_time
        total_iter += sol.iterations
        cold = self._judge(sc, sol, E0, lower, warm=False)
        if best is None or _rank(cold) < _rank(best) or (
                _rank(cold) == _rank(best) and cold.energy < best.energy):
            best = cold
        best.solve_time, best.iterations = total_time, total_iter
        return best

    def _judge(self, sc: Scenario, sol: Any, E0: np.ndarray, lower: np.ndarray,
               warm: bool) -> Plan:
        """The Plan of a solve, its status confirmed by the evaluator (module docstring)."""
        F = slot_fractions(sc.N, sol.alpha, sol.fractions)
        report = evaluate(sc, sol.q, sol.P, sol.X, sol.alpha, sol.fractions,
                          initial_energy=E0)
        bits_ok = bool(np.all(report.bits >= (lower - FEASIBILITY_TOL) * sc.R))
        others = max(v for k, v in report.violations.items() if k != "bits")
        verified = bits_ok and others <= FEASIBILITY_TOL
        status = ("success" if verified and sol.converged else
                  "feasible" if verified else "failed")
        bits = np.array([uploaded_bits(slot_scenario(sc, n), sol.q[n: n + 1],
                                       sol.P[n: n + 1], sol.X[n: n + 1],
                                       fractions=F[n: n + 1]) for n in range(sc.N)])
        return Plan(q=np.asarray(sol.q, float), P=np.asarray(sol.P, float)[None],
                    X=np.asarray(sol.X, complex)[None], fractions=F[None],
                    bits=bits[None], energy=float(report.energy), status=status,
                    solver_status=sol.solver_status, iterations=int(sol.iterations),
                    solve_time=float(sol.solve_time), warm_started=warm,
                    vectors={"x": np.asarray(sol.info["nlp_x"]),
                             "lam_x": np.asarray(sol.info["nlp_lam_x"]),
                             "lam_g": np.asarray(sol.info["nlp_lam_g"])})


def _rank(plan: Plan) -> int:
    return {"success": 0, "feasible": 1}.get(plan.status, 2)
