"""The one registry of solution methods: :data:`METHODS`, by name.

Every front end reads it: the CLI's choices, the sweep and Monte-Carlo method lists, the
plot labels, colours and markers. A :class:`Method` maps a name to its solve callable, its
options class, its labels and style, and its capabilities. Adding a method is one entry here
plus its solve function; the contract test (``tests/test_methods.py``) then checks it on the
catalogue of problems (``tests/problems.py``) for free.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .fhc import check_scenario as _fhc_check
from .fhc import solve_fhc
from .joint import (
    solve_benchmark,
    solve_fixed_trajectory,
    solve_joint,
    solve_joint_hd,
    solve_joint_hybrid,
)
from .model import Design, as_design
from .options import JointOptions, ScaOptions
from .plugins import CAPABILITIES, LINEAR_HARVEST, QUADRATIC_FLIGHT
from .scenario import Scenario
from .solution import Solution

__all__ = ["Method", "METHODS", "get_method"]

#: solve(scenario, options, warm_start) -> Solution
SolveFn = Callable[[Scenario, Any, "Solution | None"], Solution]
#: solve_fixed(scenario, q, options) -> Solution at the given trajectory q (N, 2), m
FixedFn = Callable[[Scenario, Any, Any], Solution]


@dataclass(frozen=True)
class Method:
    """One solution method of problem (14) and what it can do.

    Attributes
    ----------
    name : str
        Registry key, also ``Solution.method`` of its results.
    label : str
        Legend label.
    short_label : str
        Tick label of box plots.
    color, marker : str
        Matplotlib colour and marker, the same in every figure.
    solve : callable
        ``solve(scenario, options, warm_start) -> Solution``.
    options_type : type
        Its options dataclass (:class:`~casadi_uav.options.JointOptions` or
        :class:`~casadi_uav.options.ScaOptions`).
    description : str
        One line for ``--help``.
    solve_fixed : callable or None
        Capability "fixed trajectory": ``solve_fixed(scenario, q, options)`` optimises the
        rest at a given trajectory; None if the method has no such mode.
    warm_start : bool
        Capability: accepts a previous result as warm start.
    multi_start : bool
        Capability: ``options.starts > 1`` runs extra random starts.
    harvester_needs, propulsion_needs : tuple of str
        Capabilities (:data:`casadi_uav.plugins.CAPABILITIES`) the scenario's harvester and
        propulsion models must have (default none: every model); :meth:`run` refuses a
        scenario whose model lacks one with a ``ValueError`` naming the model.
    free_durations : bool
        Capability: solves scenarios with free hover and flight durations
        (``scenario.durations == "free"``, docs/formulation.md, section 7.5); the other
        methods refuse them.
    design : Design
        The duplex design of its results (:data:`casadi_uav.model.DESIGNS`; its name is
        accepted): what a result read back under its name must carry
        (:func:`casadi_uav.records.read_solution`).
    scenario_check : callable or None
        ``scenario_check(scenario)`` raises a ``ValueError`` naming what the method needs of
        the scenario beyond its models (e.g. free durations); None: nothing more.
    """

    name: str
    label: str
    short_label: str
    color: str
    marker: str
    solve: SolveFn
    options_type: type
    description: str
    solve_fixed: FixedFn | None = None
    warm_start: bool = False
    multi_start: bool = False
    harvester_needs: tuple[str, ...] = ()
    propulsion_needs: tuple[str, ...] = ()
    free_durations: bool = False
    design: Design | str = "full-duplex"

    def __post_init__(self) -> None:
        object.__setattr__(self, "design", as_design(self.design))
    scenario_check: Callable[[Scenario], None] | None = None

    def options(self, value: Any = None, **fields: Any) -> Any:
        """This method's options from None, an options object or a dict, plus ``fields``.

        Raises
        ------
        ValueError
            An unknown or invalid field (named), or ``starts > 1`` for a method without
            multi-start.
        """
        try:
            value = self.options_type.coerce(value, **fields)
        except TypeError as exc:
            raise TypeError(f"method {self.name}: {exc}") from None
        if getattr(value, "starts", 1) > 1 and not self.multi_start:
            raise ValueError(f"method {self.name} has no multi-start; starts must be 1")
        return value

    def run(self, scenario: Scenario, options: Any = None, *,
            warm_start: Solution | None = None) -> Solution:
        """Solve ``scenario`` with this method.

        Parameters
        ----------
        scenario : Scenario
        options : options dataclass, dict or None
            See :meth:`options`.
        warm_start : Solution, optional
            Used only by methods with the warm-start capability (ignored otherwise).

        Returns
        -------
        Solution
        """
        opts = self.options(options)
        self.check_scenario(scenario)
        return self.solve(scenario, opts, warm_start if self.warm_start else None)

    def check_scenario(self, scenario: Scenario) -> None:
        """Raise ``ValueError`` when this method cannot solve ``scenario``: its harvester or
        its propulsion model lacks a capability the method needs (naming the model), or
        :attr:`scenario_check` refuses it."""
        for kind, needs in (("harvester", self.harvester_needs),
                            ("propulsion", self.propulsion_needs)):
            model = getattr(scenario, kind)
            missing = [c for c in needs if c not in model.capabilities]
            if missing:
                raise ValueError(f"method {self.name} needs a {kind} model with "
                                 f"{' and '.join(repr(c) for c in missing)} "
                                 f"({'; '.join(CAPABILITIES[c] for c in missing)}); the "
                                 f"scenario's {kind} '{model.model}' does not have it")
        if scenario.free_durations:
            if not self.free_durations:
                takers = [m.name for m in METHODS.values() if m.free_durations]
                raise ValueError(f"method {self.name} solves fixed durations only; free "
                                 f"durations (durations = 'free'): {', '.join(takers)}")
        if self.scenario_check is not None:
            self.scenario_check(scenario)

    def takes(self, scenario: Scenario) -> bool:
        """Whether this method can solve ``scenario`` (:meth:`check_scenario` passes)."""
        try:
            self.check_scenario(scenario)
        except ValueError:
            return False
        return True

    def option_fields(self) -> tuple[str, ...]:
        """Names of the fields of this method's options."""
        return tuple(f.name for f in dataclasses.fields(self.options_type))


def _joint(scenario: Scenario, options: JointOptions, warm_start: Solution | None) -> Solution:
    return solve_joint(scenario, options, warm_start=warm_start)


def _joint_fixed(scenario: Scenario, q, options: JointOptions) -> Solution:
    return solve_fixed_trajectory(scenario, q, options)


def _joint_hd(scenario: Scenario, options: JointOptions, warm_start: Solution | None
              ) -> Solution:
    return solve_joint_hd(scenario, options, warm_start=warm_start)


def _joint_hd_fixed(scenario: Scenario, q, options: JointOptions) -> Solution:
    return solve_fixed_trajectory(scenario, q, options, method="joint-hd",
                                  design="half-duplex")


def _joint_hybrid(scenario: Scenario, options: JointOptions, warm_start: Solution | None
                  ) -> Solution:
    return solve_joint_hybrid(scenario, options, warm_start=warm_start)


def _joint_hybrid_fixed(scenario: Scenario, q, options: JointOptions) -> Solution:
    return solve_fixed_trajectory(scenario, q, options, method="joint-hybrid",
                                  design="hybrid")


# The SCA (and cvxpy) are imported when first run: a joint-only process starts 1.4 s sooner.
def _sca(variant: str) -> SolveFn:
    def solve(scenario: Scenario, options: ScaOptions, warm_start: Solution | None) -> Solution:
        from .sca import solve_sca

        return solve_sca(scenario, options, variant=variant)

    solve.__name__ = f"solve_sca_{variant}"
    return solve


def _sca_fixed(variant: str) -> FixedFn:
    def solve(scenario: Scenario, q, options: ScaOptions) -> Solution:
        from .sca import solve_sca_fixed_trajectory

        return solve_sca_fixed_trajectory(scenario, q, options, variant=variant)

    solve.__name__ = f"solve_sca_fixed_{variant}"
    return solve


def _benchmark(name: str) -> SolveFn:
    def solve(scenario: Scenario, options: JointOptions, warm_start: Solution | None
              ) -> Solution:
        return solve_benchmark(scenario, name, options)

    solve.__name__ = f"solve_{name}"
    return solve


#: What the SCA needs of the models: its surrogates are linear in the harvest, its trajectory
#: SOCP (24) is built on the quadratic flight energy (12) (``casadi_uav.sca``).
_SCA_NEEDS = {"harvester_needs": (LINEAR_HARVEST,), "propulsion_needs": (QUADRATIC_FLIGHT,)}

#: Every method, by name, in the order of tables and legends.
def _linear_harvest_when_free(name: str) -> Callable[[Scenario], None]:
    """The check of a method whose free-duration NLP needs a harvester linear in the received
    power (the products of docs/formulation.md, section 7.5)."""

    def check(scenario: Scenario) -> None:
        if scenario.free_durations and LINEAR_HARVEST not in scenario.harvester.capabilities:
            raise ValueError(f"method {name} with free durations needs a harvester model with "
                             f"{LINEAR_HARVEST!r}; the scenario's harvester "
                             f"'{scenario.harvester.model}' does not have it")

    return check


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("joint", "joint NLP (IPOPT)", "joint NLP", "tab:red", "o", _joint, JointOptions,
           "problem (14) jointly in (q, P, X), CasADi + IPOPT (our method; also with free "
           "durations)",
           solve_fixed=_joint_fixed, warm_start=True, multi_start=True, free_durations=True,
           scenario_check=_linear_harvest_when_free("joint")),
    Method("joint-hd", "joint NLP, half duplex", "joint HD", "tab:purple", "P", _joint_hd,
           JointOptions, "half-duplex baseline: each slot split into a WPT part and an upload "
           "part, CasADi + IPOPT (also with free durations)", solve_fixed=_joint_hd_fixed,
           warm_start=True, multi_start=True, design="half-duplex", free_durations=True,
           scenario_check=_linear_harvest_when_free("joint-hd")),
    Method("joint-hybrid", "joint NLP, hybrid duplex", "joint hybrid", "tab:brown", "X",
           _joint_hybrid, JointOptions, "hybrid design: each slot split into WPT-only, "
           "simultaneous and upload-only parts, started from the better of joint and joint-hd, "
           "CasADi + IPOPT", solve_fixed=_joint_hybrid_fixed, warm_start=True,
           multi_start=True, design="hybrid"),
    Method("sca-paper", "SCA, paper (Alg. 1)", "SCA paper", "tab:blue", "s", _sca("paper"),
           ScaOptions, "the paper's two-loop SCA, surrogates (18), (23) as printed",
           solve_fixed=_sca_fixed("paper"), multi_start=True, **_SCA_NEEDS),
    Method("sca-conservative", "SCA, conservative", "SCA cons.", "tab:cyan", "D",
           _sca("conservative"), ScaOptions,
           "the two-loop SCA with surrogates that are true bounds",
           solve_fixed=_sca_fixed("conservative"), multi_start=True, **_SCA_NEEDS),
    Method("benchmark1", "benchmark 1 (hover at centre)", "bench. 1", "tab:green", "^",
           _benchmark("benchmark1"), JointOptions,
           "Section V benchmark 1: hover at [0, 0], optimal P and X"),
    Method("benchmark2", "benchmark 2 (line y = 0)", "bench. 2", "tab:orange", "v",
           _benchmark("benchmark2"), JointOptions,
           "Section V benchmark 2: N points on y = 0, optimal P and X"),
    Method("benchmark-fhc", "fly-hover-communicate (Zeng et al.)", "FHC", "tab:olive", "*",
           solve_fhc, JointOptions,
           "fly-hover-communicate baseline: shortest tour, each device served alone above it, "
           "durations optimised (free durations only)", scenario_check=_fhc_check,
           free_durations=True, design="half-duplex"),
)}


def get_method(name: str) -> Method:
    """The :class:`Method` called ``name``.

    Raises
    ------
    ValueError
        Naming the unknown method and the known ones.
    """
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method '{name}'; expected one of "
                         f"{', '.join(METHODS)}") from None
