"""Settings of the solvers, as documented frozen dataclasses (one place for every default).

* :class:`JointOptions` -- the joint NLP (:func:`casadi_uav.solve_joint`, the benchmarks);
* :class:`ScaOptions`   -- the two-loop SCA of Algorithm 1 (:func:`casadi_uav.solve_sca`).

Each validates itself on construction (a bad value raises ``ValueError`` naming the field)
and converts to and from a plain dict (:meth:`to_dict`, :meth:`from_dict`), so options can
travel to worker processes and into result files. Every solver reads its ``options`` argument
(None, an instance or a dict, plus overriding fields) with the one coercion
``JointOptions.coerce`` / ``ScaOptions.coerce``. Change one with
``dataclasses.replace(options, starts=4)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["JointOptions", "ScaOptions", "FACTORS", "SCA_SOLVERS"]

#: Parametrisations of X[n] = V V^H of the joint NLP (docs/formulation.md, section 2.2).
FACTORS = ("triangular", "full", "rank1")
#: Conic solvers the SCA sub-problems support.
SCA_SOLVERS = ("CLARABEL", "SCS")


def _positive_int(owner: str, name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{owner}.{name} = {value!r} must be an integer >= 1")
    return int(value)


def _positive_float(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            value > 0 and math.isfinite(value)):
        raise ValueError(f"{owner}.{name} = {value!r} must be a finite number > 0")
    return float(value)


def _int(owner: str, name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{owner}.{name} = {value!r} must be an integer")
    return int(value)


class _Options:
    """Plain-dict conversion shared by the option classes."""

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (JSON-ready)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = dict(value) if isinstance(value, Mapping) else value
        return out

    @classmethod
    def coerce(cls, value: Any = None, **fields: Any) -> Any:
        """Options of this class from None (the defaults), an instance or a dict of (some)
        fields, with ``fields`` overriding them: the one coercion of every solver's options.

        Raises
        ------
        TypeError
            ``value`` is none of these.
        ValueError
            An unknown or invalid field (named).
        """
        if value is None:
            value = cls()
        elif isinstance(value, Mapping):
            value = cls.from_dict(value)
        elif not isinstance(value, cls):
            raise TypeError(f"options must be {cls.__name__}, a dict or None, got "
                            f"{type(value).__name__}")
        if fields:
            value = cls.from_dict({**value.to_dict(), **fields})
        return value

    @classmethod
    def from_dict(cls, values: Mapping[str, Any] | None) -> Any:
        """Build from a dict of (some) fields; an unknown key raises ``ValueError``."""
        values = dict(values or {})
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{cls.__name__} has no option(s) {unknown}; known: "
                             f"{sorted(known)}")
        return cls(**values)


@dataclass(frozen=True)
class JointOptions(_Options):
    """Options of the joint NLP (CasADi + IPOPT).

    Attributes
    ----------
    starts : int
        Number of starts: the default start, then ``starts - 1`` random trajectories
        (:func:`casadi_uav.trajectories.random_trajectory` with ``default_rng(seed)``). The
        best verified result is returned, so more starts never give a worse energy.
        Default 1.
    seed : int
        Seed of the random trajectories of the extra starts. Default 0.
    ipopt_options : mapping of str to value
        Overrides of :data:`casadi_uav.joint.solver.DEFAULT_IPOPT_OPTIONS` (e.g.
        ``{"max_iter": 800}``). A solver is built once per distinct set of overrides.
        Default: none.
    factor : {"full", "triangular", "rank1"} or None
        Parametrisation of X[n] (:data:`FACTORS`). None picks by size and design
        (:func:`casadi_uav.joint.factor.default_factor`). Default None.
    start_trace_x : float
        Trace of every X[n] in the default start, W, at the default noise power (scaled by
        ``start_power_scale`` below it; docs/formulation.md, section 2.7). Default 0.01.
    start_power : float
        Device power P_k[n] of the default start, W (scaled the same way). Default 0.01.
    start_jitter : float
        Trace of the small full-rank beam given to slots without one when a joint solve
        starts from a fixed-trajectory optimum (or another factor continues a result), W
        (scaled the same way): X = V V^H is degenerate at V = 0. Default 1e-4.
    warm_jitter : float
        The same for a warm start from a decision without NLP vectors, W. Default 1e-6.
    free_fraction_iteration_cap : int or None
        IPOPT iteration cap of the first (direct) try of a design that chooses its slot
        fractions (half duplex, hybrid) before the fixed-stage fallback runs: in a slot with
        neither a beam nor uploads the fractions are a flat direction along which IPOPT can
        creep (docs/formulation.md, section 7.1). None: IPOPT's ``max_iter``. Default 150.
    rank1_certificate_tol : float
        A rank-1 result (factor "rank1") is certified when every slot's relative smallest
        eigenvalue of the X-gradient of the Lagrangian is >= -rank1_certificate_tol;
        otherwise the triangular factor continues from it (docs/formulation.md, section 2.2).
        Converged rank-1 points measured between -1.1e-6 and 0 (round-off of the
        multipliers). Default 1e-5.
    reseed : bool or None
        Re-seed beams that collapsed in slots that should charge, and continue IPOPT warm
        (:mod:`casadi_uav.joint.reseed`; the problem is unchanged, only the path to a KKT
        point). None: from N = 256 slots on (``RESEED_MIN_SLOTS``), for the full-duplex
        design with one sampled future; True: at every N (same designs); False: never (the
        iterates of before). Default None.
    """

    starts: int = 1
    seed: int = 0
    ipopt_options: Mapping[str, Any] = field(default_factory=dict)
    factor: str | None = None
    start_trace_x: float = 0.01
    start_power: float = 0.01
    start_jitter: float = 1e-4
    warm_jitter: float = 1e-6
    free_fraction_iteration_cap: int | None = 150
    rank1_certificate_tol: float = 1e-5
    reseed: bool | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "starts", _positive_int("JointOptions", "starts", self.starts))
        object.__setattr__(self, "seed", _int("JointOptions", "seed", self.seed))
        for name in ("start_trace_x", "start_power", "start_jitter", "warm_jitter"):
            object.__setattr__(self, name, _positive_float("JointOptions", name,
                                                           getattr(self, name)))
        if self.free_fraction_iteration_cap is not None:
            object.__setattr__(self, "free_fraction_iteration_cap", _positive_int(
                "JointOptions", "free_fraction_iteration_cap",
                self.free_fraction_iteration_cap))
        tol = self.rank1_certificate_tol
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol):
            raise ValueError(f"JointOptions.rank1_certificate_tol = {tol!r} must be a finite "
                             "number")
        object.__setattr__(self, "rank1_certificate_tol", float(tol))
        if not isinstance(self.ipopt_options, Mapping):
            raise ValueError(f"JointOptions.ipopt_options = {self.ipopt_options!r} must be a "
                             "mapping of IPOPT option names to values")
        object.__setattr__(self, "ipopt_options", dict(self.ipopt_options))
        if self.factor is not None and self.factor not in FACTORS:
            raise ValueError(f"JointOptions.factor = {self.factor!r}: unknown factor; use one "
                             f"of {FACTORS} or None")
        if self.reseed is not None and not isinstance(self.reseed, bool):
            raise ValueError(f"JointOptions.reseed = {self.reseed!r} must be True, False or "
                             "None")


@dataclass(frozen=True)
class ScaOptions(_Options):
    """Options of the two-loop SCA (Algorithm 1, cvxpy + Clarabel).

    The surrogate variant ("paper" or "conservative") is part of the method name
    (``sca-paper``, ``sca-conservative``), not an option.

    Attributes
    ----------
    max_outer : int
        Cap on complete outer loops (steps 3-9 of Algorithm 1), per start. Default 20.
    max_inner : int
        Cap on solves of each inner loop (steps 3-5 and 6-8). Default 30.
    tol : float
        Relative-change tolerance of the stopping rules of steps 5, 8 and 10 (> 0).
        Default 1e-4.
    solver : {"CLARABEL", "SCS"}
        Conic solver of the sub-problems. Default "CLARABEL".
    verbose : bool
        Print one line per conic solve. Default False.
    starts : int
        Number of SCA runs: the default initial trajectory first, then ``starts - 1``
        random trajectories with ``default_rng(seed)``. Default 1.
    seed : int
        Seed of the random initial trajectories. Default 0.
    """

    max_outer: int = 20
    max_inner: int = 30
    tol: float = 1e-4
    solver: str = "CLARABEL"
    verbose: bool = False
    starts: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("max_outer", "max_inner", "starts"):
            object.__setattr__(self, name, _positive_int("ScaOptions", name, getattr(self, name)))
        object.__setattr__(self, "seed", _int("ScaOptions", "seed", self.seed))
        tol = self.tol
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (
                tol > 0 and math.isfinite(tol)):
            raise ValueError(f"ScaOptions.tol = {tol!r} must be a finite number > 0")
        object.__setattr__(self, "tol", float(tol))
        if not isinstance(self.solver, str) or self.solver.upper() not in SCA_SOLVERS:
            raise ValueError(f"ScaOptions.solver = {self.solver!r} is not supported; use one "
                             f"of {SCA_SOLVERS}")
        object.__setattr__(self, "solver", self.solver.upper())
        object.__setattr__(self, "verbose", bool(self.verbose))
