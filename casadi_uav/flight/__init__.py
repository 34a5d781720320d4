"""Flying without future CSI (docs/formulation.md, section 9).

The paper plans a mission with every slot's channels known before take-off; a UAV learns
them on arrival at each hover point. This package flies causal policies slot by slot on true
channel draws and judges them against the perfect-CSI optimum:

* :mod:`~casadi_uav.flight.planning`  -- horizon scenarios, planning channels (sampled
  futures, quantile channels) and the re-planner over the joint NLP's parametric steps;
* :mod:`~casadi_uav.flight.simulator` -- the information model (:class:`Prior`,
  :class:`SlotObservation`, the :class:`Policy` protocol) and the simulator of one flight
  (:func:`fly`, :class:`Flight`, :func:`verify_flight`);
* :mod:`~casadi_uav.flight.policies`  -- the policies and their registry :data:`POLICIES`;
* :mod:`~casadi_uav.flight.records`   -- flight files (JSON) and back;
* :mod:`~casadi_uav.flight.study`     -- the resumable flight study (:func:`fly_study`);
* :mod:`~casadi_uav.flight.figures`   -- its figures (imported on its own: matplotlib).

Example::

    from casadi_uav import Scenario
    from casadi_uav.flight import fly, make_policy

    flight = fly(make_policy("hedged-hd"), Scenario.generate(3))
    print(flight.energy, flight.delivered, flight.replan_times)
"""

from .policies import POLICIES, get_policy, make_policy, policy_names
from .records import flight_from_dict, flight_to_dict
from .simulator import (
    Flight,
    OracleFactory,
    Policy,
    Prior,
    SlotAction,
    SlotObservation,
    fly,
    verify_flight,
)
from .study import fly_study, parse_policies, study_scenario

__all__ = ["POLICIES", "get_policy", "make_policy", "policy_names", "fly", "Flight", "Prior",
           "Policy", "OracleFactory", "SlotAction", "SlotObservation", "verify_flight",
           "flight_to_dict", "flight_from_dict", "fly_study", "parse_policies",
           "study_scenario"]
