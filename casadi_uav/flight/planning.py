"""Plans of the remaining mission: horizon scenarios, planning channels and the planner.

A re-plan at slot n covers the H = N - n slots left: it is an ordinary :class:`Scenario` of H
slots (:func:`horizon_scenario`) whose first slot carries the revealed channels of slot n and
whose later slots carry *planning channels* (:class:`SampledFutures`: draws of the
statistics; :class:`QuantileChannel`: one deterministic channel at a chosen quantile of the
zero-forcing and beamforming gains), flown from the hover point q[n] (fixed), from the energy
each device holds and for the bits it still owes.

:class:`Replanner` solves such horizons with the joint NLP over S sampled futures sharing one
trajectory (:class:`casadi_uav.joint.planning.HorizonPlanner`, docs/formulation.md, section
2.8: initial stored energy, first hover point fixed, lowered bit rows; the first ``shared``
slots decided once for every sample), one planner per horizon length, started from the
previous plan (:data:`STARTS`). It is the one place a policy calls a solver.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..joint.formulation import START_POWER, START_TRACE_X, start_power_scale
from ..joint.planning import HorizonPlanner, Plan
from ..model import uploaded_bits, zero_forcing
from ..scenario import ChannelStatistics, Scenario

__all__ = ["Replanner", "horizon_scenario", "slot_scenario", "SampledFutures",
           "QuantileChannel", "straight_to_end", "plan_status", "planned_bits",
           "plan_summary", "PLAN_IPOPT_OPTIONS", "QUANTILE_POOL", "STARTS"]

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
    """(zero-forcing gain 1 / ||z_k||^2, beamforming gain ||h_k||^2) of channels (S, K, M),
    each (S, K), dimensionless (zero forcing (7) by :func:`casadi_uav.model.zero_forcing`)."""
    Z = zero_forcing(h)
    return 1.0 / np.sum(np.abs(Z) ** 2, axis=-1), np.sum(np.abs(h) ** 2, axis=-1)


class QuantileChannel:
    """Deterministic planning channels at chosen quantiles of the gains.

    A pool of :data:`QUANTILE_POOL` draws of the statistics gives each device's marginal
    distribution of its zero-forcing gain 1 / ||z_k||^2 (what an upload gets, (9)) and of its
    beamforming gain ||h_k||^2 (what a beam towards it harvests, (11)). The channel of
    quantile p is the pool draw closest (in log gains, every device) to the p-quantile of
    both: p = 0.5 a median channel, p = 0.1 a pessimistic one (90 % of the slots are better).
    Its H_si is that draw's own. (The mean channel is no planning model: with zero forcing
    at K = M the mean noise enhancement E ||z_k||^2 is infinite.)

    With several quantiles, each is one planning sample whose every future slot has that
    quantile's channel (a stratified set of futures: from all slots bad to all slots good).

    Parameters
    ----------
    statistics : ChannelStatistics
    quantiles : float or sequence of float
        p of the future slots of each sample, in (0, 1).
    end_quantiles : sequence of float
        p of the mission's last slots when they lie in the future (the slots with the least
        recourse), in every sample: ``end_quantiles[0]`` the last slot, ``[1]`` the one
        before, ...; the other slots get the sample's own.
    beam_quantile : float, optional
        Quantile of the beamforming gains of every planning channel (default: the same p as
        the zero-forcing gains): pessimism on the uploads only.
    """

    kind = "quantile"

    def __init__(self, statistics: ChannelStatistics, quantiles: float | Sequence[float],
                 end_quantiles: Sequence[float] = (), beam_quantile: float | None = None
                 ) -> None:
        quantiles = [quantiles] if np.ndim(quantiles) == 0 else list(quantiles)
        end_quantiles = list(end_quantiles)
        for value in [*quantiles, *end_quantiles]:
            if not 0.0 < float(value) < 1.0:
                raise ValueError(f"quantile {value!r} must lie in (0, 1)")
        if not quantiles:
            raise ValueError("at least one quantile is needed")
        self.statistics = statistics
        self.quantiles = [float(p) for p in quantiles]
        self.samples = len(self.quantiles)
        self.end_quantiles = [float(p) for p in end_quantiles]
        if beam_quantile is not None and not 0.0 < float(beam_quantile) < 1.0:
            raise ValueError(f"beam_quantile {beam_quantile!r} must lie in (0, 1)")
        self.beam_quantile = None if beam_quantile is None else float(beam_quantile)
        rng = np.random.default_rng(QUANTILE_POOL_SEED)
        self._h, self._H_si = statistics.sample(rng, QUANTILE_POOL)
        zf, beam = _gains(self._h)
        self._log = np.concatenate([np.log(zf), np.log(beam)], axis=1)  # (pool, 2K)
        self._chosen: dict[float, int] = {}

    def index(self, p: float) -> int:
        """Pool index of the channel of quantile p."""
        if p not in self._chosen:
            target = np.quantile(self._log, p, axis=0)
            if self.beam_quantile is not None:  # the beam gains at their own quantile
                K = self.statistics.K
                target[K:] = np.quantile(self._log[:, K:], self.beam_quantile, axis=0)
            spread = np.std(self._log, axis=0)
            distance = np.sum(((self._log - target) / spread) ** 2, axis=1)
            self._chosen[p] = int(np.argmin(distance))
        return self._chosen[p]

    def channel(self, p: float) -> tuple[np.ndarray, np.ndarray]:
        """(h (K, M), H_si (M, M)) of quantile p."""
        i = self.index(p)
        return self._h[i], self._H_si[i]

    def future(self, n: int, slots: int, N: int) -> tuple[np.ndarray, np.ndarray]:
        """Planning channels of the ``slots`` slots n .. n + slots - 1 of each sample.

        Returns
        -------
        h : ndarray, shape (S, slots, K, M)
        H_si : ndarray, shape (S, slots, M, M)
        """
        K, M = self.statistics.K, self.statistics.M
        h = np.zeros((self.samples, slots, K, M), complex)
        H_si = np.zeros((self.samples, slots, M, M), complex)
        for i, p_sample in enumerate(self.quantiles):
            for j in range(slots):
                from_end = N - 1 - (n + j)  # 0: the mission's last slot
                p = (self.end_quantiles[from_end] if from_end < len(self.end_quantiles)
                     else p_sample)
                h[i, j], H_si[i, j] = self.channel(p)
        return h, H_si


def plan_status(plan: Plan) -> str:
    """``"success"`` (IPOPT converged and the evaluator confirms every sample from the stored
    energy for the bits still owed), ``"feasible"`` (confirmed, not converged) or
    ``"failed"``."""
    if plan.feasible:
        return "success" if plan.converged else "feasible"
    return "failed"


def planned_bits(scenario: Scenario, plan: Plan, sample: int = 0) -> np.ndarray:
    """Bits of each slot of a plan on one sample's channels (``scenario``: that sample's
    horizon), shape (H, K), bit."""
    return np.array([uploaded_bits(slot_scenario(scenario, n), plan.q[n: n + 1],
                                   plan.P[sample, n: n + 1], plan.X[sample, n: n + 1],
                                   fractions=plan.fractions[sample, n: n + 1])
                     for n in range(plan.horizon)])


def plan_summary(scenario: Scenario, plan: Plan) -> dict[str, Any]:
    """Plain values of a plan for a flight's record: q, the first sample's bits and
    slot-average WPT power (W) per slot, the planned energy and the status."""
    return {"q": plan.q.tolist(), "bits": planned_bits(scenario, plan).tolist(),
            "wpt_power": ((1.0 + scenario.kappa) * (plan.fractions[0, :, 0]
                                                    + plan.fractions[0, :, 1])
                          * np.real(np.einsum("hii->h", plan.X[0]))).tolist(),
            "energy": plan.expected_energy, "status": plan_status(plan)}


#: Starts of a re-plan (measured in docs/performance.md, "Re-plan time"): ``cold`` the
#: default start (trace X = 0.01 W, P = 0.01 W) on the previous plan's remaining trajectory;
#: ``primal`` the previous plan's remaining decision; ``warm`` IPOPT's warm start from the
#: previous plan's primal and dual vectors shifted by the slots flown.
STARTS = ("cold", "primal", "warm")


class Replanner:
    """Plans of the remaining mission, one :class:`~casadi_uav.joint.planning.HorizonPlanner`
    per horizon length (module docstring).

    Parameters
    ----------
    K, M : int
    samples : int
        Planning samples S of every plan.
    shared : int or None
        Leading slots every sample shares (1: the receding-horizon step; None: every slot,
        an open-loop plan).
    design : str
        A key of :data:`casadi_uav.model.DESIGNS`.
    harvester : {"linear", "logistic"}
    propulsion : {"quadratic", "rotary-wing"}
    start : {"cold", "primal", "warm"}
        Start of a re-plan from the previous plan (:data:`STARTS`); when it does not
        succeed, the default start on the straight line to the end follows and the better
        plan is kept.
    ipopt_options : dict, optional
        Overrides of :data:`PLAN_IPOPT_OPTIONS`.
    """

    def __init__(self, K: int, M: int, *, samples: int = 1, shared: int | None = 1,
                 design: str = "full-duplex", harvester: str = "linear",
                 propulsion: str = "quadratic", start: str = "cold",
                 ipopt_options: dict | None = None) -> None:
        if start not in STARTS:
            raise ValueError(f"start = {start!r} must be one of {list(STARTS)}")
        self.K, self.M, self.samples, self.shared = int(K), int(M), int(samples), shared
        self.design, self.harvester, self.start = design, harvester, start
        self.propulsion = propulsion
        self.ipopt_options = {**PLAN_IPOPT_OPTIONS, **(ipopt_options or {})}
        self._planners: dict[int, HorizonPlanner] = {}

    def planner(self, H: int) -> HorizonPlanner:
        """The (cached) planner of H slots."""
        if H not in self._planners:
            self._planners[H] = HorizonPlanner(
                self.K, self.M, H, samples=self.samples,
                shared=H if self.shared is None else min(self.shared, H), design=self.design,
                harvester=self.harvester, propulsion=self.propulsion)
        return self._planners[H]

    def prepare(self, horizons: Sequence[int]) -> float:
        """Build the NLPs and IPOPT solvers of these horizon lengths (before take-off);
        returns the wall time, s."""
        t0 = time.perf_counter()
        for H in horizons:
            nlp = self.planner(H).nlp
            nlp.solver(self.ipopt_options)
            if self.start == "warm":
                nlp.solver(self.ipopt_options, warm=True)
        return time.perf_counter() - t0

    def _default_start(self, scenario: Scenario, q: np.ndarray) -> dict[str, np.ndarray]:
        S, H, K, M = self.samples, scenario.N, self.K, self.M
        scale = start_power_scale(scenario)
        start: dict[str, Any] = {
            "q": q, "P": np.full((S, H, K), scale * START_POWER),
            "X": np.broadcast_to((scale * START_TRACE_X / M) * np.eye(M),
                                 (S, H, M, M)).astype(complex)}
        form = self.planner(H).nlp.formulation
        if form.design.free_fractions:
            start["fractions"] = np.broadcast_to(form.start_fractions(None, None), (S, H, 3))
        return start

    def plan(self, scenarios: Sequence[Scenario], *, first_q: np.ndarray | None = None,
             initial_energy: np.ndarray | None = None, bits_lower: np.ndarray | None = None,
             previous: Plan | None = None, flown: int = 0) -> Plan:
        """Plan the horizon of ``scenarios`` (S sampled futures of H slots).

        Parameters
        ----------
        scenarios : sequence of Scenario
        first_q : ndarray, shape (2,), optional
            The hover point the UAV is at (fixed), m.
        initial_energy : ndarray, shape (K,), optional
            Energy each device holds, J.
        bits_lower : ndarray, shape (K,), optional
            Bits still owed, fraction of R_k.
        previous : Plan, optional
            The previous plan, ``flown`` slots ago (its horizon is H + flown): the start.
        flown : int

        Returns
        -------
        Plan
            ``solve_time`` and ``iterations`` are the totals of every solve of the call.
        """
        H = scenarios[0].N
        planner = self.planner(H)
        kw = {"first_q": first_q, "initial_energy": initial_energy,
              "bits_lower": bits_lower, "ipopt_options": self.ipopt_options}
        if previous is not None and previous.horizon != H + flown:
            raise ValueError(f"a previous plan of {previous.horizon} slots, {flown} flown, "
                             f"does not start a horizon of {H}")
        straight = straight_to_end(scenarios[0], first_q if first_q is not None
                                   else scenarios[0].q_start, H, first_q is not None)
        tries = []
        if previous is not None:
            q = previous.q[flown:].copy()
            if first_q is not None:
                q[0] = first_q
            if self.start == "warm":
                tries.append({"warm": previous.shifted(flown)})
            elif self.start == "primal":
                S = self.samples
                pick = np.arange(S) % previous.samples
                tries.append({"start": {"q": q, "P": previous.P[pick, flown:],
                                        "X": previous.X[pick, flown:],
                                        "fractions": previous.fractions[pick, flown:]}})
            elif not np.array_equal(q, straight):  # (else the same start as below)
                tries.append({"start": self._default_start(scenarios[0], q)})
        tries.append({"start": self._default_start(scenarios[0], straight)})
        best = None
        total_time, total_iter = 0.0, 0
        for extra in tries:
            plan = planner.plan(scenarios, **kw, **extra)
            total_time += plan.solve_time
            total_iter += plan.iterations
            if best is None or _better(plan, best):
                best = plan
            if plan_status(best) == "success":
                break
        best.solve_time, best.iterations = total_time, total_iter
        return best


def _better(a: Plan, b: Plan) -> bool:
    """Whether plan a is better than plan b: a better status, then a lower planned energy."""
    rank = {"success": 0, "feasible": 1, "failed": 2}
    ra, rb = rank[plan_status(a)], rank[plan_status(b)]
    return ra < rb or (ra == rb and a.expected_energy < b.expected_energy)
