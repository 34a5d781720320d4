"""Flight policies: who decides P[n], X[n] and q[n+1] from what is known at slot n.

A policy (:class:`~casadi_uav.flight.simulator.Policy`) has ``begin(prior) -> q[0]`` (before
take-off, given the :class:`~casadi_uav.flight.simulator.Prior`: parameters and channel
statistics, no channel, no seed) and ``act(observation) -> SlotAction`` (at slot n, after the
pilots), see :mod:`casadi_uav.flight.simulator`. The registry :data:`POLICIES` names them (the
CLI's choices, the study's policy lists):

* ``oracle`` -- the joint NLP on the true channels (:func:`casadi_uav.solve_joint`, best of
  :data:`ORACLE_STARTS` starts), flown as planned: the perfect-CSI reference, a multi-start
  local optimum, not a proven bound; ``oracle-hd`` the same with ``joint-hd``, the
  reference of the half-duplex policies. They are the only anticipative policies
  (``PolicySpec.anticipative``, the one flag): :func:`make_policy` gives an
  :class:`~casadi_uav.flight.simulator.OracleFactory`, which :func:`~casadi_uav.flight.fly`
  builds with the true scenario it flies;
* ``open-loop`` -- one plan before take-off over S sampled futures (every slot's decision
  shared by the samples: the sample-average approximation), flown unchanged;
* ``receding-horizon`` -- at every slot, re-plan the remaining mission (current hover point
  fixed, the bits still owed, each device's stored energy, the revealed channels of the
  slot, planning channels for the later slots: by default the median channel), started from
  the previous plan's remaining trajectory; apply the plan's first slot; a re-plan that fails
  falls back to the previous plan's remainder (the flight never ends early);
* ``hedged`` -- the receding horizon whose planning channels are pessimistic for the uploads
  in the mission's last two slots, the slots with the least recourse;
* ``hedged-hd`` -- the same for the half-duplex design (each slot a charging part, then an
  upload part with the UAV silent).

The planning channels of a policy (:mod:`casadi_uav.flight.planning`): ``future="quantile"``
(a deterministic channel at quantile ``quantile`` of the gains, the default) or
``future="sampled"`` (``samples`` draws of the statistics, seeded by the flight's sample
seed).

Bounds of the count options (:meth:`PolicySpec.options` refuses values above them):
``samples`` <= :data:`MAX_SAMPLES` (and samples x N within the scenario size limits, since a
plan is one NLP over every sample: :meth:`PolicySpec.check`), ``starts`` <=
:data:`MAX_STARTS`, at most :data:`MAX_QUANTILES` entries in ``quantile`` and
``end_quantiles``.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..io import json_ready
from ..joint import solve_joint, solve_joint_hd, solve_joint_hybrid
from ..joint.key import NlpKey
from ..joint.planning import Plan
from ..joint.run import DESIGN_METHODS
from ..methods import METHODS
from ..model import DESIGNS
from ..scenario import MAX_CHANNEL_ENTRIES, SIZE_LIMITS, Scenario
from .planning import (
    STARTS,
    QuantileChannel,
    Replanner,
    SampledFutures,
    plan_status,
    plan_summary,
    planned_bits,
)
from .simulator import OracleFactory, Policy, Prior, SlotAction, SlotObservation

__all__ = ["Policy", "PolicySpec", "POLICIES", "get_policy", "policy_names", "make_policy",
           "Oracle", "OpenLoop", "RecedingHorizon", "MAX_SAMPLES", "MAX_STARTS",
           "MAX_QUANTILES", "ORACLE_STARTS", "planning_samples"]

#: Upper bound of a policy's ``samples`` (planning samples S; a plan is one NLP of S x H
#: slots, so S x N must also stay within the scenario size limits, :meth:`PolicySpec.check`).
MAX_SAMPLES = 64
#: Upper bound of the oracles' ``starts`` (IPOPT starts of the perfect-CSI solve).
MAX_STARTS = 64
#: Upper bound of the entries of ``quantile`` (each one planning sample) and
#: ``end_quantiles``.
MAX_QUANTILES = MAX_SAMPLES
#: Starts of the oracles by default (:func:`casadi_uav.solve_joint` ``starts``: the default
#: start, then random trajectories): a multi-start local optimum of the perfect-CSI problem.
ORACLE_STARTS = 8


class _PolicyBase:
    """Shared parts of the policies of the registry (they satisfy :class:`Policy`).

    Attributes
    ----------
    name : str
        Registry key.
    design : str
        Duplex design of its decisions (a key of :data:`casadi_uav.model.DESIGNS`).
    options : dict
        Its options (plain values, recorded in the flight).
    takeoff_plan : dict or None
        Summary of the plan made before take-off.
    """

    name = ""
    design = "full-duplex"

    def __init__(self, options: dict) -> None:
        self.options = dict(options)
        self.takeoff_plan: dict | None = None
        self.design = options.get("design", self.design)

    def begin(self, prior: Prior) -> np.ndarray:
        """Before take-off: the first hover point q[0], m."""
        raise NotImplementedError

    def act(self, obs: SlotObservation) -> SlotAction:
        """At slot n: P[n], X[n] and q[n+1]."""
        raise NotImplementedError


#: The joint solve of each design: the oracle of that design.
ORACLE_SOLVERS = {"full-duplex": solve_joint, "half-duplex": solve_joint_hd,
                  "hybrid": solve_joint_hybrid}


class Oracle(_PolicyBase):
    """The perfect-CSI reference: the joint NLP of its design on the true scenario (``joint``
    for the paper's full duplex) with ``starts`` starts, flown as planned. The best of several
    local optima, not a proven bound. Built with the truth by its :class:`OracleFactory`
    (:func:`make_policy`), never by a causal policy's path."""

    name = "oracle"

    def __init__(self, options: dict, truth: Scenario) -> None:
        super().__init__(options)
        self._truth = truth

    def begin(self, prior: Prior) -> np.ndarray:
        self.solution = ORACLE_SOLVERS[self.design](self._truth,
                                                    starts=self.options.get("starts", 1))
        self.takeoff_plan = {"q": self.solution.q.tolist(), "energy": self.solution.energy,
                             "status": self.solution.status,
                             "start": self.solution.info.get("start")}
        return self.solution.q[0]

    def act(self, obs: SlotObservation) -> SlotAction:
        sol, n = self.solution, obs.n
        return SlotAction(P=sol.P[n], X=sol.X[n], fractions=sol.slot_fractions[n],
                          q_next=sol.q[n + 1] if n + 1 < sol.q.shape[0] else None,
                          info={"plan_status": sol.status})


def _future_model(prior: Prior, options: dict):
    """The planning channels of a policy's options."""
    if options["future"] == "sampled":
        return SampledFutures(prior.statistics, options["samples"], prior.sample_seed)
    return QuantileChannel(prior.statistics, options["quantile"],
                           options.get("end_quantiles") or (), options.get("beam_quantile"))


#: Take-off plans kept per process (:meth:`_Planned._takeoff`).
TAKEOFF_CACHE_SIZE = 16
_TAKEOFF_CACHE: collections.OrderedDict[str, Plan] = collections.OrderedDict()


def _plain_parameter(value: Any) -> Any:
    to_dict = getattr(value, "to_dict", None)
    return to_dict() if callable(to_dict) else value


def _takeoff_key(policy: _PolicyBase, prior: Prior) -> str:
    """What a take-off plan depends on: the policy's class and options, the prior (scenario
    parameters, devices, statistics, sample seed)."""
    st = prior.statistics
    text = json.dumps({"policy": type(policy).__name__, "options": json_ready(policy.options),
                       "parameters": json_ready({k: _plain_parameter(v)
                                                 for k, v in prior.parameters.items()}),
                       "statistics": json_ready([st.h_mean, st.h_scatter_var, st.si_mean,
                                                 st.si_scatter_var]),
                       "sample_seed": prior.sample_seed}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _owed(prior: Prior, delivered: np.ndarray) -> np.ndarray:
    """Bits still owed as a fraction of R_k (the lower bound of the plan's bit rows)."""
    return 1.0 - np.asarray(delivered, float) / prior.R


class _Planned(_PolicyBase):
    """Shared parts of the policies that plan on planning channels."""

    #: Leading slots every planning sample shares (None: all, an open-loop plan).
    shared: int | None = 1

    def _setup(self, prior: Prior) -> None:
        self.prior = prior
        self.future = _future_model(prior, self.options)
        self.replanner = Replanner(NlpKey(design=self.design, harvester=type(prior.harvester),
                                          propulsion=type(prior.propulsion), K=prior.K,
                                          M=prior.M, N=prior.N, samples=self.future.samples,
                                          shared=prior.N if self.shared is None
                                          else self.shared),
                                   start=self.options.get("start", "cold"))
        self.replanner.prepare([prior.N] if self.shared is None else range(1, prior.N + 1))

    def _horizons(self, n: int, h_now: np.ndarray | None, Hsi_now: np.ndarray | None,
                  q_now: np.ndarray | None) -> list[Scenario]:
        """The horizon scenarios of a plan at slot n (one per planning sample): slot n's
        revealed channels first in every sample (when given), planning channels after."""
        N = self.prior.N
        H = N - n
        known = 0 if h_now is None else 1
        if H - known > 0:
            hf, Hf = self.future.future(n + known, H - known, N)
        out = []
        for i in range(self.future.samples):
            if known and H > 1:
                h, H_si = np.concatenate([h_now[None], hf[i]]), np.concatenate(
                    [Hsi_now[None], Hf[i]])
            elif known:
                h, H_si = h_now[None], Hsi_now[None]
            else:
                h, H_si = hf[i], Hf[i]
            out.append(self.prior.scenario(h, H_si, q_start=q_now))
        return out

    @staticmethod
    def _action(plan: Plan, slot: int, info: dict,
                started: tuple[float, float] | None = None) -> SlotAction:
        """Slot ``slot`` of a plan as the action; ``started`` = (wall, CPU) clock readings
        when the decision began (None: no re-plan)."""
        wall = cpu = 0.0
        if started is not None:
            wall, cpu = time.perf_counter() - started[0], time.process_time() - started[1]
        return SlotAction(P=plan.P[0, slot], X=plan.X[0, slot],
                          fractions=plan.fractions[0, slot],
                          q_next=plan.q[slot + 1] if slot + 1 < plan.horizon else None,
                          replan_time=wall, replan_cpu_time=cpu, info=info)

    def _takeoff(self, prior: Prior) -> Plan:
        """The plan before take-off (no channel revealed yet). It depends on the prior only,
        so flights of the same mission (other true channels) share it: the last
        :data:`TAKEOFF_CACHE_SIZE` are kept in this process."""
        self._setup(prior)
        horizons = self._horizons(0, None, None, None)
        key = _takeoff_key(self, prior)
        if key in _TAKEOFF_CACHE:
            _TAKEOFF_CACHE.move_to_end(key)
            plan = _TAKEOFF_CACHE[key]
        else:
            plan = self.replanner.plan(horizons)
            _TAKEOFF_CACHE[key] = plan
            while len(_TAKEOFF_CACHE) > TAKEOFF_CACHE_SIZE:
                _TAKEOFF_CACHE.popitem(last=False)
        self.takeoff_plan = plan_summary(horizons[0], plan)
        return plan


class OpenLoop(_Planned):
    """One plan before take-off over the planning samples (each slot's decision shared by
    every sample: bits and causality on every sample, the sample-average approximation),
    flown unchanged."""

    name = "open-loop"
    shared = None

    def begin(self, prior: Prior) -> np.ndarray:
        self.plan = self._takeoff(prior)
        return self.plan.q[0]

    def act(self, obs: SlotObservation) -> SlotAction:
        return self._action(self.plan, obs.n, {"plan_status": plan_status(self.plan)})


class RecedingHorizon(_Planned):
    """Re-plan the remaining mission at every slot, apply its first slot (module docstring)."""

    name = "receding-horizon"
    shared = 1

    def begin(self, prior: Prior) -> np.ndarray:
        self.previous = self._takeoff(prior)
        self.previous_start = 0  # the slot of the mission where self.previous begins
        return self.previous.q[0]

    def act(self, obs: SlotObservation) -> SlotAction:
        started = (time.perf_counter(), time.process_time())
        n = obs.n
        flown = n - self.previous_start  # slots of the previous plan flown since it was made
        horizons = self._horizons(n, obs.h, obs.H_si, obs.q)
        plan = self.replanner.plan(horizons, first_q=obs.q,
                                   initial_energy=obs.stored_energy,
                                   bits_lower=_owed(self.prior, obs.delivered),
                                   previous=self.previous, flown=flown)
        status = plan_status(plan)
        info = {"plan_status": status, "solver_status": plan.solver_status,
                "iterations": plan.iterations, "solve_time": plan.solve_time,
                "fallback": status == "failed"}
        if status != "failed":
            self.previous, self.previous_start = plan, n
            info["planned_bits"] = planned_bits(horizons[0], plan)[0].tolist()
            return self._action(plan, 0, info, started)
        # a failed re-plan: the previous plan's remainder (the flight goes on)
        return self._action(self.previous, flown, info, started)


@dataclass(frozen=True)
class PolicySpec:
    """A registered policy.

    Attributes
    ----------
    name : str
    label : str
        Legend label.
    color : str
        Matplotlib colour.
    factory : callable
        ``factory(options dict) -> Policy``; for an anticipative policy
        ``factory(options dict, truth) -> Policy``.
    defaults : dict
        Default options.
    description : str
        One line for ``--help``.
    anticipative : bool
        True for the oracles: the only policies built with the true scenario (by the
        :class:`~casadi_uav.flight.simulator.OracleFactory` that :func:`make_policy` gives
        and :func:`~casadi_uav.flight.fly` calls). The one copy of the flag.
    """

    name: str
    label: str
    color: str
    factory: Callable[..., Policy]
    defaults: dict
    description: str
    anticipative: bool = False

    def options(self, overrides: dict | None = None) -> dict:
        """The defaults with ``overrides`` (unknown keys and bad values raise ``ValueError``
        naming the option and its range)."""
        overrides = dict(overrides or {})
        unknown = sorted(set(overrides) - set(self.defaults))
        if unknown:
            raise ValueError(f"policy {self.name} has no option(s) {unknown}; known: "
                             f"{sorted(self.defaults)}")
        out = {**self.defaults, **overrides}
        _check_options(self.name, out)
        return out

    def check(self, scenario: Scenario, options: dict | None = None) -> None:
        """Whether this policy can fly ``scenario`` (checked before flying).

        Raises
        ------
        ValueError
            Naming why: its design's joint NLP does not take the scenario's models
            (:meth:`casadi_uav.methods.Method.check_scenario`), its durations are free (a
            flight keeps the fixed time grid: every slot T / N, every flight t), or its plans
            (samples x N slots in one NLP) exceed the scenario size limits.
        """
        options = self.options(options)
        if scenario.free_durations:
            raise ValueError(f"policy {self.name} cannot fly this scenario: its durations "
                             "are free, and a flight keeps the fixed time grid (every slot "
                             "T/N, every flight t_move); plan free durations with solve "
                             "--durations free")
        method = METHODS[DESIGN_METHODS[options.get("design", "full-duplex")]]
        try:
            method.check_scenario(scenario)
        except ValueError as exc:
            raise ValueError(f"policy {self.name} cannot fly this scenario: {exc}") from None
        if self.anticipative:
            return
        S, M, N = planning_samples(options), scenario.M, scenario.N
        if S * N > SIZE_LIMITS["N"] or M * M * S * N > MAX_CHANNEL_ENTRIES:
            raise ValueError(
                f"policy {self.name} cannot fly this scenario: its plans have samples x N = "
                f"{S} x {N} = {S * N} slots in one NLP; at most {SIZE_LIMITS['N']} slots and "
                f"M^2 x slots <= {MAX_CHANNEL_ENTRIES} (M = {M}): lower the samples or N")


def planning_samples(options: dict) -> int:
    """Planning samples S of a planned policy's options: ``samples`` sampled futures, or one
    per entry of ``quantile`` (1 for a policy without planning channels)."""
    if "future" not in options:
        return 1
    if options["future"] == "sampled":
        return int(options["samples"])
    quantile = options.get("quantile")
    return len(quantile) if isinstance(quantile, (list, tuple)) else 1


def _count(name: str, key: str, value: Any, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= high:
        shown = value if not isinstance(value, int) or abs(value) < 10 ** 30 else \
            f"<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
        raise ValueError(f"policy {name}: {key} = {shown!r} must be an integer in "
                         f"[1, {high}]")


def _check_options(name: str, options: dict) -> None:
    design = options.get("design")
    if design is not None and design not in DESIGNS:
        raise ValueError(f"policy {name}: design = {design!r} must be one of "
                         f"{sorted(DESIGNS)}")
    future = options.get("future")
    if future is not None and future not in ("quantile", "sampled"):
        raise ValueError(f"policy {name}: future = {future!r} must be 'quantile' or 'sampled'")
    start = options.get("start")
    if start is not None and start not in STARTS:
        raise ValueError(f"policy {name}: start = {start!r} must be one of {list(STARTS)}")
    if "samples" in options:
        _count(name, "samples", options["samples"], MAX_SAMPLES)
    if "starts" in options:
        _count(name, "starts", options["starts"], MAX_STARTS)
    for key in ("quantile", "end_quantiles", "beam_quantile"):
        value = options.get(key)
        values = value if isinstance(value, (list, tuple)) else [value]
        if key == "quantile" and not values:
            raise ValueError(f"policy {name}: quantile must name at least one quantile")
        if len(values) > MAX_QUANTILES:
            raise ValueError(f"policy {name}: {key} has {len(values)} entries, at most "
                             f"{MAX_QUANTILES}")
        for v in values:
            if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool)
                                      and 0 < v < 1):
                raise ValueError(f"policy {name}: {key} = {value!r} must lie in (0, 1)")


def _factory(cls: type) -> Callable[[dict], Policy]:
    def make(options: dict) -> Policy:
        return cls(options)
    return make


_PLANNED = {"future": "quantile", "quantile": 0.5, "end_quantiles": [],
            "beam_quantile": None, "samples": 1, "start": "cold", "design": "full-duplex"}

#: Every policy, by name, in the order of tables and legends.
POLICIES: dict[str, PolicySpec] = {p.name: p for p in (
    PolicySpec("oracle", "oracle (perfect CSI)", "black", Oracle,
               {"design": "full-duplex", "starts": ORACLE_STARTS},
               "the joint NLP on the true channels, best of several starts: the perfect-CSI "
               "reference (a multi-start local optimum)", anticipative=True),
    PolicySpec("oracle-hd", "oracle, half duplex", "dimgrey", Oracle,
               {"design": "half-duplex", "starts": ORACLE_STARTS},
               "the half-duplex joint NLP (joint-hd) on the true channels, best of several "
               "starts: the reference of the half-duplex policies", anticipative=True),
    PolicySpec("open-loop", "open loop", "tab:blue", _factory(OpenLoop),
               {**_PLANNED, "future": "sampled", "samples": 8},
               "one plan before take-off on the planning channels, flown unchanged"),
    PolicySpec("receding-horizon", "receding horizon", "tab:orange",
               _factory(RecedingHorizon), dict(_PLANNED),
               "re-plan the remaining mission at every slot on the revealed channels and "
               "planning channels of the future"),
    PolicySpec("hedged", "receding horizon, pessimistic last slots", "tab:green",
               _factory(RecedingHorizon),
               {**_PLANNED, "end_quantiles": [0.1, 0.3], "beam_quantile": 0.5},
               "receding horizon planning the mission's last two slots' uploads at "
               "pessimistic quantiles (0.1, 0.3)"),
    PolicySpec("hedged-hd", "receding horizon, half duplex, pessimistic last slots",
               "tab:purple", _factory(RecedingHorizon),
               {**_PLANNED, "end_quantiles": [0.2, 0.4], "beam_quantile": 0.5,
                "design": "half-duplex"},
               "half-duplex receding horizon (charge, then upload in each slot) planning the "
               "last two slots' uploads at pessimistic quantiles (0.2, 0.4)"),
)}


def policy_names() -> tuple[str, ...]:
    """Names of :data:`POLICIES`, in order."""
    return tuple(POLICIES)


def get_policy(name: str) -> PolicySpec:
    """The :class:`PolicySpec` called ``name`` (``ValueError`` naming the known ones)."""
    try:
        return POLICIES[name]
    except KeyError:
        raise ValueError(f"unknown policy '{name}'; expected one of "
                         f"{', '.join(POLICIES)}") from None


def make_policy(name: str, options: dict | None = None) -> Policy | OracleFactory:
    """A fresh policy of the registry with its options (defaults + ``options``): a
    :class:`~casadi_uav.flight.simulator.Policy`, or for an anticipative policy (the
    oracles) an :class:`~casadi_uav.flight.simulator.OracleFactory` that
    :func:`~casadi_uav.flight.fly` builds with the true scenario."""
    spec = get_policy(name)
    options = spec.options(options)
    if spec.anticipative:
        return OracleFactory(name, options, functools.partial(_anticipative, name, options))
    policy = spec.factory(options)
    policy.name = name
    return policy


def _anticipative(name: str, options: dict, truth: Scenario) -> Policy:
    """The anticipative policy ``name`` built with the true scenario (by
    :func:`~casadi_uav.flight.fly` only)."""
    policy = get_policy(name).factory(options, truth)
    policy.name = name
    return policy
