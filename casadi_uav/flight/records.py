"""Flight files: a :class:`~casadi_uav.flight.simulator.Flight` as JSON and back.

The keys of a flight file (``casadi-uav fly`` writes ``DIR/flight.json``; a study one file
per flight)::

    format, scenario (the true scenario), policy, options, sample_seed, design,
    q, P (as sent), X {"real", "imag"}, alpha | fractions (designs that have them),
    energy, propulsion_energy, wpt_energy, bits, delivered, shortfall,
    replan_times, replan_cpu_times, oracle_energy, P_requested,
    per_slot {bits, harvested, spent, stored_energy, wpt_energy}, slots, takeoff_plan,
    wall_time

A file read back is untrusted data. :func:`flight_from_dict` validates every field it uses
and checks the file against what it claims: a registered policy's options are valid for it,
the design is the one its options name, the slot split is one of that design (alpha in
[0, 1]; fractions in [0, 1] summing to 1). The numbers are re-checked with the evaluator by
:func:`~casadi_uav.flight.simulator.verify_flight`, never believed. What no reader can check
-- that the decisions are the policy's own, that the times were measured, that the per-slot
records (``slots``: plan status, fallbacks) are true -- is marked: the flight comes back with
``read_back = True``, and the flight study never reports a read-back flight's decisions,
times or fallbacks; it flies again (:mod:`casadi_uav.flight.study`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..io import (
    complex_from_json,
    complex_to_json,
    json_ready,
    scenario_from_dict,
    scenario_to_dict,
)
from ..model import DESIGNS, as_design, checked_array
from .policies import POLICIES
from .simulator import Flight

__all__ = ["FLIGHT_FORMAT", "flight_to_dict", "flight_from_dict"]

#: Version of the flight-file layout.
FLIGHT_FORMAT = 1


def flight_to_dict(flight: Flight) -> dict[str, Any]:
    """The JSON object of a flight (module docstring)."""
    out: dict[str, Any] = {
        "format": FLIGHT_FORMAT,
        "scenario": scenario_to_dict(flight.scenario),
        "policy": flight.policy,
        "options": json_ready(flight.options),
        "sample_seed": flight.sample_seed,
        "design": flight.design,
        "q": flight.q.tolist(),
        "P": flight.P.tolist(),
        "X": complex_to_json(flight.X),
    }
    design = as_design(flight.design)
    if design.key is not None:
        out[design.key] = design.decision_value(flight.fractions).tolist()
    out.update({
        "energy": flight.energy,
        "propulsion_energy": flight.propulsion_energy,
        "wpt_energy": flight.wpt_energy,
        "bits": flight.bits.tolist(),
        "delivered": flight.delivered,
        "shortfall": flight.shortfall.tolist(),
        "replan_times": list(flight.replan_times),
        "replan_cpu_times": list(flight.replan_cpu_times),
        "oracle_energy": flight.oracle_energy,
        "P_requested": flight.P_requested.tolist(),
        "per_slot": {"bits": flight.bits_per_slot.tolist(),
                     "harvested": flight.harvested.tolist(),
                     "spent": flight.spent.tolist(),
                     "stored_energy": flight.stored_energy.tolist(),
                     "wpt_energy": flight.wpt_energy_per_slot.tolist()},
        "slots": json_ready(flight.slots),
        "takeoff_plan": json_ready(flight.takeoff_plan),
        "wall_time": flight.wall_time,
    })
    return out


def _field(obj: dict, name: str) -> Any:
    if name not in obj:
        raise ValueError(f"flight file has no field '{name}'")
    return obj[name]


def _array(obj: dict, name: str, shape: tuple[int, ...], value: Any = None) -> np.ndarray:
    value = _field(obj, name) if value is None else value
    return checked_array(f"flight field '{name}'", value, float, shape)


def _number(obj: dict, name: str, optional: bool = False) -> float | None:
    value = obj.get(name) if optional else _field(obj, name)
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise ValueError(f"flight field '{name}' must be a finite number, got {value!r}")
    return float(value)


def _times(obj: dict, name: str) -> list[float]:
    value = obj.get(name, [])
    if not isinstance(value, list) or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
            or v < 0 for v in value):
        raise ValueError(f"flight field '{name}' must be a list of finite times >= 0 (s)")
    return [float(v) for v in value]


def flight_from_dict(obj: Any) -> Flight:
    """A :class:`Flight` from its JSON object, every field validated (module docstring).

    Raises
    ------
    ValueError
        Naming the missing or invalid field.
    """
    if not isinstance(obj, dict):
        raise ValueError(f"a flight must be a JSON object, got {type(obj).__name__}")
    if obj.get("format") != FLIGHT_FORMAT:
        raise ValueError(f"flight file format {obj.get('format')!r}, expected "
                         f"{FLIGHT_FORMAT}")
    scenario = scenario_from_dict(_field(obj, "scenario"))
    K, M, N = scenario.shape
    design = _field(obj, "design")
    if design not in DESIGNS:
        raise ValueError(f"flight field 'design' = {design!r} must be one of "
                         f"{sorted(DESIGNS)}")
    for name in ("policy",):
        if not isinstance(_field(obj, name), str):
            raise ValueError(f"flight field '{name}' must be a string")
    options = _field(obj, "options")
    if not isinstance(options, dict):
        raise ValueError("flight field 'options' must be an object")
    seed = _field(obj, "sample_seed")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError("flight field 'sample_seed' must be an integer")
    _check_claims(obj["policy"], options, design)
    X = complex_from_json(_field(obj, "X"), "X")
    if X.shape != (N, M, M) or not np.all(np.isfinite(X)):
        raise ValueError(f"flight field 'X' must be finite of shape {(N, M, M)}")
    F = _fractions(obj, as_design(design), N)
    per_slot = _field(obj, "per_slot")
    if not isinstance(per_slot, dict):
        raise ValueError("flight field 'per_slot' must be an object")
    slots = obj.get("slots", [])
    if not isinstance(slots, list) or not all(isinstance(s, dict) for s in slots):
        raise ValueError("flight field 'slots' must be a list of objects")
    delivered = _field(obj, "delivered")
    if not isinstance(delivered, bool):
        raise ValueError("flight field 'delivered' must be true or false")
    takeoff = obj.get("takeoff_plan")
    if takeoff is not None and not isinstance(takeoff, dict):
        raise ValueError("flight field 'takeoff_plan' must be an object or null")
    return Flight(
        scenario=scenario, policy=obj["policy"], options=dict(options), sample_seed=seed,
        design=design, q=_array(obj, "q", (N, 2)), P=_array(obj, "P", (N, K)),
        P_requested=_array(obj, "P_requested", (N, K)), X=X, fractions=F,
        bits_per_slot=_array(per_slot, "per_slot.bits", (N, K), per_slot.get("bits")),
        harvested=_array(per_slot, "per_slot.harvested", (N, K), per_slot.get("harvested")),
        spent=_array(per_slot, "per_slot.spent", (N, K), per_slot.get("spent")),
        stored_energy=_array(per_slot, "per_slot.stored_energy", (N, K),
                             per_slot.get("stored_energy")),
        wpt_energy_per_slot=_array(per_slot, "per_slot.wpt_energy", (N,),
                                   per_slot.get("wpt_energy")),
        energy=_number(obj, "energy"), propulsion_energy=_number(obj, "propulsion_energy"),
        wpt_energy=_number(obj, "wpt_energy"), bits=_array(obj, "bits", (K,)),
        delivered=delivered, shortfall=_array(obj, "shortfall", (K,)),
        replan_times=_times(obj, "replan_times"),
        replan_cpu_times=_times(obj, "replan_cpu_times"), slots=slots, takeoff_plan=takeoff,
        oracle_energy=_number(obj, "oracle_energy", optional=True),
        wall_time=_number(obj, "wall_time"), read_back=True)


def _check_claims(policy: str, options: dict, design: str) -> None:
    """A registered policy's options must be valid for it, and its design the one they
    name."""
    spec = POLICIES.get(policy)
    if spec is None:
        return  # a policy of the caller's own (library use): nothing to check against
    try:
        valid = spec.options(options)
    except ValueError as exc:
        raise ValueError(f"flight field 'options' is not valid for policy {policy}: "
                         f"{exc}") from None
    if valid != options:
        raise ValueError(f"flight field 'options' of policy {policy} lacks "
                         f"{sorted(set(valid) - set(options))}")
    if valid.get("design", "full-duplex") != design:
        raise ValueError(f"flight field 'design' = {design!r}, but policy {policy} with these "
                         f"options flies {valid.get('design', 'full-duplex')!r}")


#: How far a recorded slot split may be from one of its design (round-off of the
#: normalisation in :func:`~casadi_uav.flight.simulator.fly`).
FRACTIONS_TOL = 1e-9


def _fractions(obj: dict, design: Any, N: int) -> np.ndarray:
    """The slot fractions (N, 3) of a flight file: its design's decision value (no key for
    a design without a slot split), each fraction in [0, 1] and every row summing to 1."""
    others = sorted(k for k in (as_design(d).key for d in DESIGNS)
                    if k is not None and k != design.key and k in obj)
    if others:
        raise ValueError(f"a {design.name} flight has no field {others[0]!r}")
    if design.key is None:
        return design.slot_fractions(N)
    shape = np.shape(design.decision_value(np.tile([0.0, 1.0, 0.0], (N, 1))))
    value = _array(obj, design.key, shape)
    F = design.slot_fractions(N, value)
    if np.any(F < -FRACTIONS_TOL) or np.any(F > 1 + FRACTIONS_TOL) or np.any(
            np.abs(np.sum(F, axis=1) - 1.0) > FRACTIONS_TOL):
        raise ValueError(f"flight field '{design.key}' is no slot split of the {design.name} "
                         "design (fractions in [0, 1] summing to 1 in every slot)")
    return F
