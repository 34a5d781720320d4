"""One flight without future channel knowledge: the information model and the simulator.

The information model (docs/formulation.md, section 9):

* known before take-off: every scenario parameter, the device positions and the channel
  statistics (:class:`casadi_uav.scenario.ChannelStatistics`) -- a :class:`Prior` (no
  channel, no ``extras``: not the seed of the draw);
* revealed at the start of slot n, on arrival at q[n]: h[n] and H_si[n], exactly -- a
  :class:`SlotObservation`, with the energy each device holds and the bits it has delivered;
* decided after that: P[n], X[n] (and the slot fractions of a design that has them), then
  q[n+1], before anything of slot n+1 is known -- a :class:`SlotAction`.

:func:`fly` runs a policy (:class:`Policy`; :mod:`casadi_uav.flight.policies`) through the N
slots of a true scenario, giving it nothing but the :class:`Prior` and the observations (only
an anticipative policy, the oracle, is built with the true scenario, by its
:class:`OracleFactory`, which only :func:`fly` calls). It reveals slot n's channels only at
slot n, applies the decisions on the true channels with the one physics model
(:func:`casadi_uav.model.evaluate`, one slot at a time) and records what was flown
(:class:`Flight`). A device never spends energy it has not
harvested: when a plan asks for more than a device holds (its stored energy plus what it
harvests in the slot), it sends what it holds (P is lowered to that). A UAV cannot fly faster
than V_max: a next hover point out of reach is moved onto the reachable disc. X is applied as
its Hermitian positive semidefinite part, scaled down to P_max when above it; P below 0 as 0.
What was flown is a decision like any other: :func:`casadi_uav.evaluate` on the true
scenario reproduces the recorded bits and energy (:func:`verify_flight`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..model import (
    FEASIBILITY_TOL,
    SLOT_PARTS,
    Design,
    as_design,
    evaluate,
    hover_energy,
    propulsion_energy,
    zero_forcing,
)
from ..scenario import ChannelStatistics, Scenario
from .planning import slot_scenario

__all__ = ["Prior", "SlotObservation", "SlotAction", "Policy", "OracleFactory", "Flight",
           "fly", "verify_flight", "revealed_gains", "DELIVERY_TOL",
           "VERIFY_REL_TOL", "HIDDEN_FIELDS"]

#: A device has delivered when its bits reach R_k (1 - DELIVERY_TOL): the evaluator's
#: feasibility tolerance of (14a) (:data:`casadi_uav.model.FEASIBILITY_TOL`).
DELIVERY_TOL = FEASIBILITY_TOL
#: Relative tolerance of :func:`verify_flight` (recorded vs re-evaluated bits and energy: the
#: same formulas, summed in another order).
VERIFY_REL_TOL = 1e-9


def revealed_gains(h: np.ndarray) -> dict[str, np.ndarray]:
    """What a slot's device channels offer: the zero-forcing gain 1 / ||z_k||^2 (the SINR
    of (9) per unit of P_k r_k / noise) and the beamforming gain ||h_k||^2 (the harvest of
    (11) per unit of beam power towards device k alone), both dimensionless.

    Parameters
    ----------
    h : array of complex, shape (K, M) or (S, K, M)

    Returns
    -------
    dict
        ``"zf_gain"`` and ``"beam_gain"``, shape (K,) or (S, K).
    """
    h = np.asarray(h, complex)
    single = h.ndim == 2
    hs = h[None] if single else h
    Z = zero_forcing(hs)
    out = {"zf_gain": 1.0 / np.sum(np.abs(Z) ** 2, axis=-1),
           "beam_gain": np.sum(np.abs(hs) ** 2, axis=-1)}
    return {k: v[0] for k, v in out.items()} if single else out


#: Scenario fields a policy never receives: the channels (revealed slot by slot) and the
#: metadata (``extras``: the seed of the draw, its name and notes, which identify the draw).
HIDDEN_FIELDS = ("h", "H_si", "extras")


@dataclass(frozen=True, eq=False)
class Prior:
    """What a policy knows before take-off: the scenario's parameters and the channel
    statistics; no channel, no ``extras`` (no seed, name or notes), no true scenario.

    Attributes
    ----------
    parameters : mapping
        Every field of the true :class:`~casadi_uav.scenario.Scenario` but
        :data:`HIDDEN_FIELDS` (read-only: K, M, N, T, ..., R, q_start, q_end, devices,
        harvester, propulsion).
    statistics : ChannelStatistics
        Rician means and scattered variances of the channels of every slot.
    sample_seed : int
        Seed of the policy's own randomness (sampled futures); the same for every flight of
        a study, whatever the true scenario.
    """

    parameters: Mapping[str, Any]
    statistics: ChannelStatistics
    sample_seed: int = 0

    @classmethod
    def of(cls, true: Scenario, statistics: ChannelStatistics | None = None,
           sample_seed: int = 0) -> Prior:
        """The prior of a true scenario: its parameters and its statistics (default
        :meth:`Scenario.channel_statistics`); its channels and extras are left out."""
        statistics = true.channel_statistics() if statistics is None else statistics
        if (statistics.K, statistics.M) != (true.K, true.M):
            raise ValueError(f"channel statistics of (K, M) = {(statistics.K, statistics.M)} "
                             f"do not match the scenario's {(true.K, true.M)}")
        fields = {f.name: getattr(true, f.name) for f in dataclasses.fields(true)
                  if f.name not in HIDDEN_FIELDS}
        return cls(MappingProxyType(fields), statistics, int(sample_seed))

    def __getattr__(self, name: str) -> Any:
        """A scenario parameter by name (``prior.K``, ``prior.R``, ``prior.harvester``)."""
        parameters = self.__dict__.get("parameters", {})
        if name in parameters:
            return parameters[name]
        raise AttributeError(f"a prior has no {name!r} (it knows "
                             f"{', '.join(parameters)}, the statistics and the sample seed)")

    @property
    def slot_time(self) -> float:
        """Hover time per slot T / N, s."""
        return self.parameters["T"] / self.parameters["N"]

    def scenario(self, h: np.ndarray, H_si: np.ndarray,
                 q_start: np.ndarray | None = None) -> Scenario:
        """A scenario of these parameters on given (planning) channels: H = len(h) slots of
        the mission's slot length T / N, no extras.

        Parameters
        ----------
        h : array of complex, shape (H, K, M)
        H_si : array of complex, shape (H, M, M)
        q_start : array, shape (2,), optional
            Where it starts, m (default the mission's start).
        """
        params = dict(self.parameters)
        H = int(np.shape(h)[0])
        if H != params["N"]:
            params.update(N=H, T=H * self.slot_time)
        if q_start is not None:
            params["q_start"] = np.asarray(q_start, float)
        return Scenario(**params, h=h, H_si=H_si)


@dataclass(frozen=True, eq=False)
class SlotObservation:
    """What the policy knows at slot n, after the pilots (arrays read-only).

    Attributes
    ----------
    n : int
        Slot index, 0..N-1.
    h : ndarray of complex, shape (K, M)
        The revealed device channels h_k[n].
    H_si : ndarray of complex, shape (M, M)
        The revealed self-interference channel H_u[n].
    q : ndarray, shape (2,)
        Where the UAV hovers, q[n], m.
    stored_energy : ndarray, shape (K,)
        Energy each device holds before slot n, J.
    delivered : ndarray, shape (K,)
        Bits each device has delivered before slot n, bit.
    """

    n: int
    h: np.ndarray
    H_si: np.ndarray
    q: np.ndarray
    stored_energy: np.ndarray
    delivered: np.ndarray


@dataclass(frozen=True, eq=False)
class SlotAction:
    """A policy's decision at slot n.

    Attributes
    ----------
    P : ndarray, shape (K,)
        Device powers asked for, W.
    X : ndarray of complex, shape (M, M)
        Energy-beam covariance, W.
    fractions : ndarray, shape (3,), optional
        (a_w, a_s, a_u) of the slot (designs that choose them; default full duplex).
    q_next : ndarray, shape (2,), optional
        The next hover point q[n+1], m (ignored at the last slot).
    replan_time : float
        Wall time the policy spent deciding, s (0 when it did not plan).
    replan_cpu_time : float
        CPU time of this process over the same span, s (what the decision costs on an idle
        core, whatever else the machine runs).
    info : dict
        Plain values for the record (plan status, iterations, planned bits, ...).
    """

    P: np.ndarray
    X: np.ndarray
    fractions: np.ndarray | None = None
    q_next: np.ndarray | None = None
    replan_time: float = 0.0
    replan_cpu_time: float = 0.0
    info: dict = field(default_factory=dict)


@runtime_checkable
class Policy(Protocol):
    """What a flight policy is, and all it may see (module docstring).

    A policy is given a :class:`Prior` before take-off and one :class:`SlotObservation` per
    slot, nothing else: :func:`fly` calls ``begin`` once, then ``act`` at slots 0..N-1 in
    order. The oracle is no exception to what it is *given*: it is built with the true
    scenario by its :class:`OracleFactory`, which only :func:`fly` calls.

    Attributes
    ----------
    name : str
        Registry key (recorded in the flight).
    design : str
        Duplex design of its decisions (a key of :data:`casadi_uav.model.DESIGNS`).
    options : dict
        Its options (plain values, recorded in the flight).
    """

    name: str
    design: str
    options: dict

    def begin(self, prior: Prior) -> np.ndarray:
        """Before take-off: the first hover point q[0], shape (2,), m."""
        ...

    def act(self, obs: SlotObservation) -> SlotAction:
        """At slot n, after the pilots: P[n], X[n] (and the slot fractions) and q[n+1]."""
        ...


@dataclass(frozen=True)
class OracleFactory:
    """An anticipative policy before it is given the truth: what the registry makes of a
    policy whose :class:`~casadi_uav.flight.policies.PolicySpec` is ``anticipative`` (the
    oracles, the perfect-CSI reference). :func:`fly` builds the policy with the true scenario
    it flies; no causal policy is ever built this way.

    Attributes
    ----------
    name : str
    options : dict
    build : callable
        ``build(truth) -> Policy``.
    """

    name: str
    options: dict
    build: Callable[[Scenario], Policy]


@dataclass(eq=False)
class Flight:
    """What was flown on a true scenario (energies J, bits bit, powers W, times s).

    Attributes
    ----------
    scenario : Scenario
        The true scenario.
    policy : str
    options : dict
        The policy's options.
    sample_seed : int
    design : str
        A key of :data:`casadi_uav.model.DESIGNS`.
    q : ndarray, shape (N, 2)
        Hover points flown, m.
    P : ndarray, shape (N, K)
        Powers as actually sent (after the causality limit), W.
    P_requested : ndarray, shape (N, K)
        Powers the policy asked for, W.
    X : ndarray of complex, shape (N, M, M)
        Energy beams applied, W.
    fractions : ndarray, shape (N, 3)
        Slot fractions (a_w, a_s, a_u) applied.
    bits_per_slot : ndarray, shape (N, K)
    harvested, spent, stored_energy : ndarray, shape (N, K)
        Per slot, J (stored after the slot).
    wpt_energy_per_slot : ndarray, shape (N,)
    energy, propulsion_energy, wpt_energy : float
        Total, propulsion (the flights, plus hovering for T with a rotary-wing model) and
        WPT energy, J.
    bits : ndarray, shape (K,)
    delivered : bool
        Every R_k met (to :data:`DELIVERY_TOL`).
    shortfall : ndarray, shape (K,)
        max(0, R_k - bits_k), bit.
    replan_times : list of float
        Wall time of each decision that planned, s.
    replan_cpu_times : list of float
        CPU time of the same decisions, s.
    slots : list of dict
        Per slot: the policy's record (plan status, iterations, planned bits) and the
        revealed gains.
    takeoff_plan : dict or None
        The plan made before take-off (q, bits per slot, WPT power per slot), when the
        policy made one.
    oracle_energy : float or None
        Energy of the perfect-CSI optimum of the same scenario (set by the caller).
    wall_time : float
        Wall time of the whole flight, s.
    read_back : bool
        True for a flight read from a file (:func:`~casadi_uav.flight.records.flight_from_dict`):
        its decisions are only what the file says, its times and per-slot records were not
        measured here (the flight study never reports them: it flies again).
    """

    scenario: Scenario
    policy: str
    options: dict
    sample_seed: int
    design: str
    q: np.ndarray
    P: np.ndarray
    P_requested: np.ndarray
    X: np.ndarray
    fractions: np.ndarray
    bits_per_slot: np.ndarray
    harvested: np.ndarray
    spent: np.ndarray
    stored_energy: np.ndarray
    wpt_energy_per_slot: np.ndarray
    energy: float
    propulsion_energy: float
    wpt_energy: float
    bits: np.ndarray
    delivered: bool
    shortfall: np.ndarray
    replan_times: list
    replan_cpu_times: list
    slots: list
    takeoff_plan: dict | None = None
    oracle_energy: float | None = None
    wall_time: float = 0.0
    read_back: bool = False

    def decision_fields(self) -> dict[str, Any]:
        """The flown decision as arguments of :func:`casadi_uav.evaluate` (q, P, X and the
        design's slot split: alpha or fractions)."""
        return {"q": self.q, "P": self.P, "X": self.X,
                **as_design(self.design).decision_kwargs(self.fractions)}

    @property
    def energy_ratio(self) -> float | None:
        """E / E_oracle (None without the oracle energy)."""
        if self.oracle_energy is None or not self.oracle_energy > 0:
            return None
        return self.energy / self.oracle_energy


# --------------------------------------------------------------------------- designs
def _design_fractions(design: Design, given: np.ndarray | None) -> np.ndarray:
    """The slot fractions (3,) a design applies: a design without a slot split its fixed ones;
    otherwise the given ones clipped to [0, 1], the parts it does not use set to 0, then
    normalised to sum 1 (and passed through the design's decision value)."""
    if design.key is None:
        return design.slot_fractions(1)[0]
    if given is None:
        raise ValueError(f"a {design.name} policy must give the slot fractions")
    f = np.clip(np.asarray(given, float).reshape(3), 0.0, 1.0)
    f = np.where([part in design.parts for part in SLOT_PARTS], f, 0.0)
    total = float(np.sum(f))
    if not total > 0:
        raise ValueError(f"the policy's slot fractions {np.asarray(given).tolist()} give no "
                         f"time to any part of the {design.name} design {design.parts}")
    F = (f / total)[None]
    return design.slot_fractions(1, design.decision_value(F))[0]


def _admissible_beam(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """X as it can be sent: its Hermitian PSD part, scaled down to (1 + kappa) trace X <= P_max."""
    M = scenario.M
    X = np.asarray(X, complex).reshape(M, M)
    if not np.all(np.isfinite(X)):
        raise ValueError("the policy's X contains NaN or inf")
    Xh = 0.5 * (X + X.conj().T)
    w, V = np.linalg.eigh(Xh)
    if np.min(w) < 0:
        Xh = (V * np.maximum(w, 0.0)) @ V.conj().T
        Xh = 0.5 * (Xh + Xh.conj().T)
    power = (1.0 + scenario.kappa) * float(np.real(np.trace(Xh)))
    if power > scenario.p_max:
        Xh = Xh * (scenario.p_max / power)
    return Xh


def _reachable(scenario: Scenario, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """q_to moved onto the disc of radius V_max t around q_from when it is outside (14d)."""
    q_to = np.asarray(q_to, float).reshape(2)
    if not np.all(np.isfinite(q_to)):
        raise ValueError("the policy's next hover point contains NaN or inf")
    step = q_to - q_from
    reach = scenario.v_max * scenario.t_move
    length = float(np.linalg.norm(step))
    if length <= reach:
        return q_to
    return q_from + step * (reach / length) * (1.0 - 1e-12)


def fly(policy: Policy | OracleFactory, true: Scenario, *,
        statistics: ChannelStatistics | None = None, sample_seed: int = 0,
        progress: Callable[[int], None] | None = None) -> Flight:
    """Fly a policy on a true scenario, slot by slot (module docstring).

    Parameters
    ----------
    policy : Policy or OracleFactory
        A causal policy (:class:`Policy`: it is given the :class:`Prior` of ``true`` and the
        slot observations only), or the factory of an anticipative one (the oracle), which
        is built here with ``true``.
    true : Scenario
        The true scenario: its h and H_si are the channels that occur.
    statistics : ChannelStatistics, optional
        What the policy knows of the channels (default :meth:`Scenario.channel_statistics`).
    sample_seed : int
        Seed of the policy's sampled futures.
    progress : callable, optional
        Called with the slot index after each slot.

    Returns
    -------
    Flight
    """
    if isinstance(policy, OracleFactory):
        policy = policy.build(true)
    t_start = time.perf_counter()
    K, M, N = true.shape
    design = as_design(policy.design)
    prior = Prior.of(true, statistics, sample_seed)
    dt = true.slot_time
    q = np.zeros((N, 2))
    q[0] = _reachable(true, true.q_start, policy.begin(prior))
    P_sent, P_asked = np.zeros((N, K)), np.zeros((N, K))
    Xs = np.zeros((N, M, M), complex)
    F = np.zeros((N, 3))
    bits_slot, harvested, spent, stored = (np.zeros((N, K)) for _ in range(4))
    wpt = np.zeros(N)
    E = np.zeros(K)
    D = np.zeros(K)
    replan_times: list[float] = []
    replan_cpu_times: list[float] = []
    slots: list[dict] = []
    for n in range(N):
        obs = SlotObservation(n=n, h=_readonly(true.h[n]), H_si=_readonly(true.H_si[n]),
                              q=_readonly(q[n]), stored_energy=_readonly(E),
                              delivered=_readonly(D))
        action = policy.act(obs)
        P = np.asarray(action.P, float).reshape(K)
        if not np.all(np.isfinite(P)):
            raise ValueError("the policy's P contains NaN or inf")
        P = np.maximum(P, 0.0)
        X = _admissible_beam(true, action.X)
        f = _design_fractions(design, action.fractions)
        one = slot_scenario(true, n)
        fkw = design.decision_kwargs(f[None])
        charge_report = evaluate(one, q[n][None], np.zeros((1, K)), X[None], **fkw)
        gained = charge_report.harvested[0]
        upload = design.upload(f[None])[0]
        # a device never spends what it has not harvested: it sends what it holds
        holds = E + gained
        sent = P.copy()
        if upload > 0:
            over = dt * upload * P > holds
            sent[over] = np.maximum(holds[over], 0.0) / (dt * upload)
        report = evaluate(one, q[n][None], sent[None], X[None], **fkw, initial_energy=E)
        P_asked[n], P_sent[n], Xs[n], F[n] = P, sent, X, f
        bits_slot[n] = report.bits
        harvested[n] = report.harvested[0]
        spent[n] = report.spent[0]
        stored[n] = report.stored_energy[0]
        wpt[n] = report.wpt_energy
        E = np.maximum(stored[n], 0.0)  # round-off of the limit above, never below 0 J
        D = D + report.bits
        if action.replan_time > 0:
            replan_times.append(float(action.replan_time))
            replan_cpu_times.append(float(action.replan_cpu_time))
        gains = revealed_gains(true.h[n])
        slots.append({**_plain(action.info), "zf_gain": gains["zf_gain"].tolist(),
                      "beam_gain": gains["beam_gain"].tolist(),
                      "limited": bool(np.any(sent < P))})
        if n + 1 < N:
            if action.q_next is None:
                raise ValueError(f"the policy gave no next hover point at slot {n}")
            q[n + 1] = _reachable(true, q[n], action.q_next)
        if progress is not None:
            progress(n)
    propulsion = float(np.sum(propulsion_energy(true, q))) + hover_energy(true)
    bits = np.sum(bits_slot, axis=0)
    shortfall = np.maximum(true.R - bits, 0.0)
    delivered = bool(np.all(bits >= true.R * (1.0 - DELIVERY_TOL)))
    return Flight(
        scenario=true, policy=policy.name, options=dict(policy.options),
        sample_seed=int(sample_seed), design=design.name, q=q, P=P_sent, P_requested=P_asked,
        X=Xs, fractions=F, bits_per_slot=bits_slot, harvested=harvested, spent=spent,
        stored_energy=stored, wpt_energy_per_slot=wpt,
        energy=propulsion + float(np.sum(wpt)), propulsion_energy=propulsion,
        wpt_energy=float(np.sum(wpt)), bits=bits, delivered=delivered, shortfall=shortfall,
        replan_times=replan_times, replan_cpu_times=replan_cpu_times, slots=slots,
        takeoff_plan=_plain(getattr(policy, "takeoff_plan", None)),
        wall_time=time.perf_counter() - t_start)


def verify_flight(flight: Flight, rel_tol: float = VERIFY_REL_TOL) -> list[str]:
    """Re-evaluate a flight's decision on its true scenario with :func:`casadi_uav.evaluate`.

    Returns
    -------
    list of str
        What does not match (empty when the recorded bits and energy are the evaluator's, to
        ``rel_tol``, and no device spent more than it held, to the evaluator's tolerance).
    """
    s = flight.scenario
    report = evaluate(s, **flight.decision_fields())
    problems = []
    if not _close(report.energy, flight.energy, rel_tol):
        problems.append(f"energy {flight.energy!r} J, evaluator {report.energy!r} J")
    if not _close(report.propulsion_energy, flight.propulsion_energy, rel_tol):
        problems.append(f"propulsion energy {flight.propulsion_energy!r} J, evaluator "
                        f"{report.propulsion_energy!r} J")
    scale = float(np.max(s.R))
    if not np.all(np.abs(report.bits - flight.bits) <= rel_tol * scale):
        problems.append(f"bits {flight.bits.tolist()}, evaluator {report.bits.tolist()}")
    if report.violations["energy_causality"] > FEASIBILITY_TOL:
        problems.append(f"a device spent {report.violations['energy_causality']:.3g} J more "
                        "than it held")
    for name in ("speed", "p_max", "X_psd", "P_nonnegative"):
        if report.violations[name] > FEASIBILITY_TOL:
            problems.append(f"{name} violated by {report.violations[name]:.3g}")
    if not np.all(np.abs(np.maximum(s.R - report.bits, 0.0) - flight.shortfall)
                  <= rel_tol * scale):
        problems.append(f"shortfall {flight.shortfall.tolist()} does not match the bits")
    delivered = bool(np.all(report.bits >= s.R * (1.0 - DELIVERY_TOL)))
    if delivered != flight.delivered:
        problems.append(f"delivered {flight.delivered}, evaluator {delivered}")
    return problems


def _close(a: float, b: float, rel_tol: float) -> bool:
    return abs(a - b) <= rel_tol * max(1.0, abs(a), abs(b))


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.array(a, copy=True)
    out.setflags(write=False)
    return out


def _plain(value: Any) -> Any:
    """A JSON-ready copy (arrays to lists, complex to {"real", "imag"})."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": value.real.tolist(), "imag": value.imag.tolist()}
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value)
