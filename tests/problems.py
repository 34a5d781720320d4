"""A catalogue of canonical problems with known answers, shared by the tests.

Every :class:`Problem` is a scenario plus what is known about it without trusting any solver:

* ``feasible``: True when a feasible point is known (a hand-made one, or a recorded optimum
  that the evaluator accepts), False when the certified bounds prove infeasibility, None when
  nothing is known;
* ``energies``: recorded optima per method, J (benchmarks/reference_energies.json and the
  values below), reproduced to ``known_tolerance(method)``;
* ``point``: a hand-made feasible decision, when there is one.

The contract test (``tests/test_methods.py``) runs every method of ``casadi_uav.METHODS`` on
every problem; a new method gets it for free.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from casadi_uav import Scenario
from casadi_uav.joint.key import NlpKey
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC

#: Recorded optima of the IPOPT-based methods must be reproduced to this relative difference
#: (the reference script's). Measured between the Intel Xeon machine the record was made on and
#: an AMD EPYC machine: at most 1e-13 (joint NLP, benchmarks, seeds 0-9).
REL_TOL_KNOWN = 1e-9
#: The SCA's recorded optima, across machines. Its stopping rule (relative change of an outer
#: loop below ``ScaOptions.tol`` = 1e-4) decides after how many loops it stops, and round-off
#: (BLAS, CPU) moves that point: measured at most 1.1e-4 between the Intel Xeon record and an
#: AMD EPYC machine (seeds 0-9, both variants), so a recorded SCA energy is reproducible only
#: to a few stopping tolerances. On one machine it is reproduced exactly.
REL_TOL_KNOWN_SCA = 1e-3


def paper_key(K: int, M: int, N: int, fixed_trajectory: bool = False, *,
              design: str = "full-duplex", harvester: str = "linear",
              propulsion: str = "quadratic", **shaping) -> NlpKey:
    """The structure key of an NLP of shape (K, M, N), by default of the paper's models (full
    duplex, linear harvester, quadratic propulsion): tests that build NLPs by shape."""
    return NlpKey(design, harvester, propulsion, K, M, N, fixed_trajectory=fixed_trajectory,
                  **shaping)


def known_tolerance(method: str) -> float:
    """Relative tolerance at which a recorded optimum of ``method`` is reproduced."""
    return REL_TOL_KNOWN_SCA if method.startswith("sca") else REL_TOL_KNOWN
#: Fraction of P_max used by the charging slot of the hand-made feasible point.
FEASIBLE_CHARGE_FRACTION = 0.9
#: Fraction of the harvested energy the devices spend in the hand-made feasible point.
FEASIBLE_SPEND_FRACTION = 0.5

_REFERENCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "benchmarks",
                          "reference_energies.json")


def hand_feasible_point(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A feasible decision (q, P, X) of (14) built by hand, without any solver.

    Hover points evenly spaced on y = 0 between x = -0.75 m and 0.75 m. Slot 1 only charges:
    X[1] = p I with P_wpt = (1 + kappa) M p = 0.9 P_max (13), P[1] = 0. Slots 2..N only
    upload (X = 0): device k spends half of what it harvested in slot 1, evenly,
    P_k = 0.5 E_k / ((N - 1) T / N), with E_k = (T/N) eta r_k[1] (1 + kappa) p ||h_k[1]||^2 the
    harvested energy (11) for X = p I. Needs N >= 2; whether the bits (14a) suffice depends on
    the scenario (it does, with margin, for the paper scenario).
    """
    N, K, M = scenario.N, scenario.K, scenario.M
    q = np.column_stack([np.linspace(-0.75, 0.75, N), np.zeros(N)])
    p = FEASIBLE_CHARGE_FRACTION * scenario.p_max / ((1.0 + scenario.kappa) * M)
    X = np.zeros((N, M, M), dtype=complex)
    X[0] = p * np.eye(M)
    d2 = np.sum((q[0][None, :] - scenario.devices) ** 2, axis=1)
    r_first = 1.0 / (scenario.L**2 + d2)  # eq. (1)
    harvested = (scenario.slot_time * scenario.eta * r_first * (1.0 + scenario.kappa) * p
                 * np.sum(np.abs(scenario.h[0]) ** 2, axis=1))
    P = np.zeros((N, K))
    P[1:] = FEASIBLE_SPEND_FRACTION * harvested / ((N - 1) * scenario.slot_time)
    return q, P, X


@dataclass(frozen=True)
class Problem:
    """A canonical scenario and what is known about it (module docstring)."""

    name: str
    scenario: Scenario
    feasible: bool | None
    energies: dict = field(default_factory=dict)
    point: tuple | None = None
    description: str = ""


def _reference(seed: int) -> dict[str, float]:
    with open(_REFERENCE, encoding="utf-8") as fh:
        energies = json.load(fh)["energies"]
    return {method: values[str(seed)] for method, values in energies.items()}


def catalogue() -> list[Problem]:
    """Every canonical problem (built fresh; scenarios are immutable)."""
    paper = Scenario.generate(0)
    small = Scenario.generate(1, K=2, M=3, N=3)
    logistic = Scenario.generate(0, harvester=BOSHKOVSKA_LOGISTIC)
    return [
        Problem("paper-seed0", paper, True,
                {**_reference(0), "joint-hybrid": 2.0105422589301623},
                hand_feasible_point(paper),
                "Section V parameters, our channel draw (seed 0), t = 1 s"),
        Problem("small-feasible", small, True, {}, None,
                "K = 2, M = 3, N = 3 (seed 1): cheap, feasible for every method"),
        Problem("logistic-seed0", logistic, True,
                {"joint": 2.2939435970188518, "joint-hd": 3.2789626598206336,
                 "joint-hybrid": 2.274175563788327}, None,
                "the paper scenario with Boshkovska's logistic harvester"),
        Problem("huge-demand", paper.replace(R=np.full(paper.K, 1e6)), False, {}, None,
                "R_k = 1e6 bit: the certified bit bound is far below"),
        Problem("no-power", paper.replace(p_max=1e-6), False, {}, None,
                "P_max = 1e-6 W: nothing can be harvested"),
        Problem("far-device", paper.replace(devices=np.vstack([paper.devices[:-1],
                                                              [[300.0, 300.0]]])), False, {},
                None, "one device 300 m away: its path gain caps its bits"),
        Problem("no-trajectory", paper.replace(q_end=np.array([200.0, 0.0])), False, {}, None,
                "q_uf beyond reach of N + 1 flights at V_max"),
    ]


def problem(name: str) -> Problem:
    """The catalogue problem called ``name``."""
    for p in catalogue():
        if p.name == name:
            return p
    raise KeyError(name)
