"""The one structure key of the joint NLP: everything that shapes a symbolic NLP, as one value.

An NLP of the joint method is built once per structure and reused for every scenario of that
structure (every scenario number is a parameter; docs/formulation.md, section 2.6). What
shapes it -- the duplex design, the harvester and propulsion models, the sizes K, M and the
horizon N, the mode and the other NLP-shaping options -- is one frozen :class:`NlpKey`:
:func:`~casadi_uav.joint.solver.get_solver` caches by it, :class:`~casadi_uav.joint.solver.
JointNLP`, :class:`~casadi_uav.joint.formulation.SlotModel`, the planners and the checks of a
scenario against a built NLP take it. :meth:`NlpKey.of` reads the models and the sizes from a
scenario, so a caller cannot forget a part.

A new NLP-shaping option is one field here (with its default, so every existing key keeps its
meaning) plus the code that reads it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..harvesters import HARVESTER_MODELS
from ..model import Design, as_design
from ..options import FACTORS
from ..propulsions import PROPULSION_MODELS
from ..scenario import DURATION_MODES, Scenario

__all__ = ["NlpKey"]


def _size(name: str, value: Any, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"NlpKey.{name} = {value!r} must be an integer >= {low}")
    return int(value)


@dataclass(frozen=True)
class NlpKey:
    """What shapes one joint NLP (module docstring).

    Attributes
    ----------
    design : Design
        The duplex design (a :class:`casadi_uav.model.Design`; its name is accepted).
    harvester : type
        The harvester model class the NLP is built for (scenarios must use it; its name, or
        an instance, is accepted: :data:`casadi_uav.harvesters.HARVESTER_MODELS`).
    propulsion : type
        The propulsion model class of the flights (scenarios must use it; its name or an
        instance is accepted: :data:`casadi_uav.propulsions.PROPULSION_MODELS`).
    K, M : int
        Devices and antennas.
    N : int
        Slots of the horizon (of each sampled future).
    fixed_trajectory : bool
        The trajectory is a parameter (the benchmarks' mode). Default False.
    factor : {"full", "triangular", "rank1"} or None
        Parametrisation of X[n] (:mod:`casadi_uav.joint.factor`); None: the design's default
        for the size. Default None.
    samples : int
        Sampled futures of the N slots sharing one trajectory (:mod:`casadi_uav.joint.planning`).
        Default 1.
    shared : int
        Leading slots whose decisions every sample shares (0 with one sample). Default 0.
    durations : {"fixed", "free"}
        The scenario's duration mode (``Scenario.durations``): ``"free"`` NLPs are the
        free-duration formulation (:mod:`casadi_uav.joint.durations`, half and full duplex).
        Default ``"fixed"`` (every key of before).
    """

    design: Design
    harvester: type
    propulsion: type
    K: int
    M: int
    N: int
    fixed_trajectory: bool = False
    factor: str | None = None
    samples: int = 1
    shared: int = 0
    durations: str = "fixed"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "design", as_design(self.design))
        set_(self, "harvester", HARVESTER_MODELS.model_class(self.harvester))
        set_(self, "propulsion", PROPULSION_MODELS.model_class(self.propulsion))
        for name in ("K", "M", "N", "samples"):
            set_(self, name, _size(name, getattr(self, name)))
        set_(self, "fixed_trajectory", bool(self.fixed_trajectory))
        if self.factor is not None and self.factor not in FACTORS:
            raise ValueError(f"NlpKey.factor = {self.factor!r}: unknown factor; use one of "
                             f"{FACTORS} or None")
        shared = _size("shared", self.shared, 0) if self.samples > 1 else 0
        if shared > self.N:
            raise ValueError(f"NlpKey.shared = {shared} must be at most N = {self.N}")
        set_(self, "shared", shared)
        if self.fixed_trajectory and self.samples > 1:
            raise ValueError("sampled futures need the joint mode (a free trajectory)")
        if self.durations not in DURATION_MODES:
            raise ValueError(f"NlpKey.durations = {self.durations!r}: use one of "
                             f"{DURATION_MODES}")
        if self.durations == "free" and not (self.design.free_duration_form is not None
                                             and not self.fixed_trajectory
                                             and self.samples == 1):
            raise ValueError("free durations are formulated for the half-duplex and the "
                             "full-duplex designs in the joint mode with one sample "
                             "(docs/formulation.md, 7.5)")

    @classmethod
    def of(cls, scenario: Scenario, design: Design | str = "full-duplex",
           **shaping: Any) -> NlpKey:
        """The key of an NLP for ``scenario``: its models and sizes (K, M, N), the design, and
        the NLP-shaping fields ``shaping`` (e.g. ``fixed_trajectory=True``, ``samples=3``;
        ``N=...`` for another horizon)."""
        sizes = {"K": scenario.K, "M": scenario.M, "N": scenario.N}
        sizes.update({k: shaping.pop(k) for k in ("K", "M", "N") if k in shaping})
        shaping.setdefault("durations", scenario.durations)
        return cls(design=design, harvester=type(scenario.harvester),
                   propulsion=type(scenario.propulsion), **sizes, **shaping)

    @classmethod
    def paper(cls, K: int, M: int, N: int, design: Design | str = "full-duplex",
              **shaping: Any) -> NlpKey:
        """The key of an NLP of shape (K, M, N) with the paper's models (the default ones of
        the registries: the linear harvester (11), the quadratic propulsion (12)), e.g. for
        benchmarks by size."""
        return cls(design, HARVESTER_MODELS.default, PROPULSION_MODELS.default, K, M, N,
                   **shaping)

    def replace(self, **changes: Any) -> NlpKey:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def n_virtual(self) -> int:
        """Slots of the scenarios the NLP takes: N, or samples x N (the stacked futures)."""
        return self.N * self.samples

    def check(self, scenario: Scenario) -> None:
        """Raise ``ValueError`` naming the part in which ``scenario`` does not fit an NLP of
        this key (its shape, with the stacked sampled futures, or a model)."""
        expected = (self.K, self.M, self.n_virtual)
        if scenario.shape != expected:
            raise ValueError(f"scenario shape {scenario.shape} does not match the solver's "
                             f"(K, M, N) = {expected}")
        if scenario.durations != self.durations:
            raise ValueError(f"the scenario's durations are {scenario.durations!r} but this "
                             f"NLP was built for {self.durations!r} ones")
        for kind in ("harvester", "propulsion"):
            model, built = getattr(scenario, kind), getattr(self, kind)
            if type(model) is not built:
                raise ValueError(f"the scenario's {kind} is {model.name!r} but this solver "
                                 f"was built for {built.name!r}")
