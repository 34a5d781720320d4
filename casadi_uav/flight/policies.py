"""Flight policies: who decides P[n], X[n] and q[n+1] from what is known at slot n.

A policy has ``begin(mission) -> q[0]`` (before take-off) and ``act(observation) ->
SlotAction`` (at slot n, after the pilots), see :mod:`casadi_uav.flight.simulator`. The
registry :data:`POLICIES` names them (the CLI's choices, the study's policy lists):

* ``oracle`` -- the joint NLP on the true channels (:func:`casadi_uav.solve_joint`), flown
  as planned: the perfect-CSI lower bound; ``oracle-hd`` the same with ``joint-hd``, the
  bound of the half-duplex policies (the only anticipative policies);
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
"""

from __future__ import annotations

import collections
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..io import json_ready, scenario_to_dict
from ..joint import solve_joint, solve_joint_hd, solve_joint_hybrid
from ..joint.key import NlpKey
from ..joint.planning import Plan
from ..model import DESIGNS
from ..scenario import Scenario
from .planning import (
    QuantileChannel,
    Replanner,
    SampledFutures,
    horizon_scenario,
    plan_status,
    plan_summary,
    planned_bits,
)
from .simulator import Mission, SlotAction, SlotObservation

__all__ = ["Policy", "PolicySpec", "POLICIES", "get_policy", "policy_names", "make_policy",
           "Oracle", "OpenLoop", "RecedingHorizon"]


class Policy:
    """Base of the policies (module docstring).

    Attributes
    ----------
    name : str
        Registry key.
    design : str
        Duplex design of its decisions (a key of :data:`casadi_uav.model.DESIGNS`).
    anticipative : bool
        True only for the oracle: it is given the true scenario.
    options : dict
        Its options (plain values, recorded in the flight).
    takeoff_plan : dict or None
        Summary of the plan made before take-off.
    """

    name = ""
    design = "full-duplex"
    anticipative = False

    def __init__(self, options: dict) -> None:
        self.options = dict(options)
        self.takeoff_plan: dict | None = None

    def begin(self, mission: Mission) -> np.ndarray:
        """Before take-off: the first hover point q[0], m."""
        raise NotImplementedError

    def act(self, obs: SlotObservation) -> SlotAction:
        """At slot n: P[n], X[n] and q[n+1]."""
        raise NotImplementedError


#: The joint solve of each design: the oracle of that design.
ORACLE_SOLVERS = {"full-duplex": solve_joint, "half-duplex": solve_joint_hd,
                  "hybrid": solve_joint_hybrid}


class Oracle(Policy):
    """The perfect-CSI bound: the joint NLP of its design on the true scenario (``joint``
    for the paper's full duplex), flown as planned."""

    name = "oracle"
    anticipative = True

    def __init__(self, options: dict) -> None:
        super().__init__(options)
        self.design = options.get("design", "full-duplex")

    def begin(self, mission: Mission) -> np.ndarray:
        if mission.truth is None:
            raise ValueError("the oracle needs the true scenario (an anticipative mission)")
        t0 = time.perf_counter()
        self.solution = ORACLE_SOLVERS[self.design](mission.truth)
        self.plan_time = time.perf_counter() - t0
        self.takeoff_plan = {"q": self.solution.q.tolist(), "energy": self.solution.energy,
                             "status": self.solution.status}
        return self.solution.q[0]

    def act(self, obs: SlotObservation) -> SlotAction:
        sol, n = self.solution, obs.n
        return SlotAction(P=sol.P[n], X=sol.X[n], fractions=sol.slot_fractions[n],
                          q_next=sol.q[n + 1] if n + 1 < sol.q.shape[0] else None,
                          info={"plan_status": sol.status})


def _future_model(mission: Mission, options: dict):
    """The planning channels of a policy's options."""
    if options["future"] == "sampled":
        return SampledFutures(mission.statistics, options["samples"], mission.sample_seed)
    return QuantileChannel(mission.statistics, options["quantile"],
                           options.get("end_quantiles") or (), options.get("beam_quantile"))


#: Take-off plans kept per process (:meth:`_Planned._takeoff`).
TAKEOFF_CACHE_SIZE = 16
_TAKEOFF_CACHE: collections.OrderedDict[str, Plan] = collections.OrderedDict()


def _takeoff_key(policy: Policy, mission: Mission) -> str:
    """What a take-off plan depends on: the policy's class and options, the mission's
    template scenario (parameters, devices, its placeholder channels) and statistics, the
    sample seed."""
    st = mission.statistics
    text = json.dumps({"policy": type(policy).__name__, "options": json_ready(policy.options),
                       "scenario": scenario_to_dict(mission.template),
                       "statistics": json_ready([st.h_mean, st.h_scatter_var, st.si_mean,
                                                 st.si_scatter_var]),
                       "sample_seed": mission.sample_seed}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _owed(mission: Mission, delivered: np.ndarray) -> np.ndarray:
    """Bits still owed as a fraction of R_k (the lower bound of the plan's bit rows)."""
    return 1.0 - np.asarray(delivered, float) / mission.template.R


class _Planned(Policy):
    """Shared parts of the policies that plan on planning channels."""

    #: Leading slots every planning sample shares (None: all, an open-loop plan).
    shared: int | None = 1

    def __init__(self, options: dict) -> None:
        super().__init__(options)
        self.design = options.get("design", "full-duplex")

    def _setup(self, mission: Mission) -> None:
        s = mission.template
        self.mission = mission
        self.future = _future_model(mission, self.options)
        self.replanner = Replanner(NlpKey.of(s, self.design, samples=self.future.samples,
                                             shared=s.N if self.shared is None else self.shared),
                                   start=self.options.get("start", "cold"))
        horizons = [s.N] if self.shared is None else range(1, s.N + 1)
        self.build_time = self.replanner.prepare(horizons)

    def _horizons(self, n: int, h_now: np.ndarray | None, Hsi_now: np.ndarray | None,
                  q_now: np.ndarray | None) -> list[Scenario]:
        """The horizon scenarios of a plan at slot n (one per planning sample): slot n's
        revealed channels first in every sample (when given), planning channels after."""
        s = self.mission.template
        H = s.N - n
        known = 0 if h_now is None else 1
        if H - known > 0:
            hf, Hf = self.future.future(n + known, H - known, s.N)
        out = []
        for i in range(self.future.samples):
            if known and H > 1:
                h, H_si = np.concatenate([h_now[None], hf[i]]), np.concatenate(
                    [Hsi_now[None], Hf[i]])
            elif known:
                h, H_si = h_now[None], Hsi_now[None]
            else:
                h, H_si = hf[i], Hf[i]
            out.append(horizon_scenario(s, h, H_si, q_start=q_now))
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

    def _takeoff(self, mission: Mission) -> Plan:
        """The plan before take-off (no channel revealed yet). It depends on what is known
        before take-off only, so flights of the same mission (other true channels) share it:
        the last :data:`TAKEOFF_CACHE_SIZE` are kept in this process."""
        self._setup(mission)
        t0 = time.perf_counter()
        horizons = self._horizons(0, None, None, None)
        key = _takeoff_key(self, mission)
        if key in _TAKEOFF_CACHE:
            _TAKEOFF_CACHE.move_to_end(key)
            plan = _TAKEOFF_CACHE[key]
        else:
            plan = self.replanner.plan(horizons)
            _TAKEOFF_CACHE[key] = plan
            while len(_TAKEOFF_CACHE) > TAKEOFF_CACHE_SIZE:
                _TAKEOFF_CACHE.popitem(last=False)
        self.plan_time = time.perf_counter() - t0
        self.takeoff_plan = plan_summary(horizons[0], plan)
        return plan


class OpenLoop(_Planned):
    """One plan before take-off over the planning samples (each slot's decision shared by
    every sample: bits and causality on every sample, the sample-average approximation),
    flown unchanged."""

    name = "open-loop"
    shared = None

    def begin(self, mission: Mission) -> np.ndarray:
        self.plan = self._takeoff(mission)
        return self.plan.q[0]

    def act(self, obs: SlotObservation) -> SlotAction:
        return self._action(self.plan, obs.n, {"plan_status": plan_status(self.plan)})


class RecedingHorizon(_Planned):
    """Re-plan the remaining mission at every slot, apply its first slot (module docstring)."""

    name = "receding-horizon"
    shared = 1

    def begin(self, mission: Mission) -> np.ndarray:
        self.previous = self._takeoff(mission)
        self.previous_start = 0  # the slot of the mission where self.previous begins
        return self.previous.q[0]

    def act(self, obs: SlotObservation) -> SlotAction:
        started = (time.perf_counter(), time.process_time())
        n = obs.n
        flown = n - self.previous_start  # slots of the previous plan flown since it was made
        horizons = self._horizons(n, obs.h, obs.H_si, obs.q)
        plan = self.replanner.plan(horizons, first_q=obs.q,
                                   initial_energy=obs.stored_energy,
                                   bits_lower=_owed(self.mission, obs.delivered),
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
        ``factory(options dict) -> Policy``.
    defaults : dict
        Default options.
    description : str
        One line for ``--help``.
    anticipative : bool
        True for the oracles (they are given the true channels).
    """

    name: str
    label: str
    color: str
    factory: Callable[[dict], Policy]
    defaults: dict
    description: str
    anticipative: bool = False

    def options(self, overrides: dict | None = None) -> dict:
        """The defaults with ``overrides`` (unknown keys raise ``ValueError``)."""
        overrides = dict(overrides or {})
        unknown = sorted(set(overrides) - set(self.defaults))
        if unknown:
            raise ValueError(f"policy {self.name} has no option(s) {unknown}; known: "
                             f"{sorted(self.defaults)}")
        out = {**self.defaults, **overrides}
        _check_options(self.name, out)
        return out


def _check_options(name: str, options: dict) -> None:
    design = options.get("design")
    if design is not None and design not in DESIGNS:
        raise ValueError(f"policy {name}: design = {design!r} must be one of "
                         f"{sorted(DESIGNS)}")
    future = options.get("future")
    if future is not None and future not in ("quantile", "sampled"):
        raise ValueError(f"policy {name}: future = {future!r} must be 'quantile' or 'sampled'")
    samples = options.get("samples")
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int)
                                or samples < 1):
        raise ValueError(f"policy {name}: samples = {samples!r} must be an integer >= 1")
    for key in ("quantile", "end_quantiles", "beam_quantile"):
        value = options.get(key)
        values = value if isinstance(value, (list, tuple)) else [value]
        if key == "quantile" and not values:
            raise ValueError(f"policy {name}: quantile must name at least one quantile")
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
    PolicySpec("oracle", "oracle (perfect CSI)", "black", _factory(Oracle),
               {"design": "full-duplex"},
               "the joint NLP on the true channels: the perfect-CSI lower bound",
               anticipative=True),
    PolicySpec("oracle-hd", "oracle, half duplex", "dimgrey", _factory(Oracle),
               {"design": "half-duplex"},
               "the half-duplex joint NLP (joint-hd) on the true channels: the bound of the "
               "half-duplex policies", anticipative=True),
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


def make_policy(name: str, options: dict | None = None) -> Policy:
    """A fresh policy of the registry with its options (defaults + ``options``)."""
    spec = get_policy(name)
    policy = spec.factory(spec.options(options))
    policy.name = name
    return policy
