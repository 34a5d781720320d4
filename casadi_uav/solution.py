"""One immutable result object that every method returns (joint NLP, SCA, benchmarks).

A :class:`Solution` holds the decision (q, P, X), the solver's own claims (did it converge,
its status text, iterations, timings) and what the package concludes from them. That
conclusion, ``status``, is never the solver's alone: it is derived on construction, always
by :func:`verdict`, from the solver's convergence flag, the independent evaluator
(:func:`casadi_uav.evaluate`) and the certified bounds (:mod:`casadi_uav.bounds`):

* ``"success"``    the solver converged and the evaluator finds the point feasible;
* ``"feasible"``   the evaluator finds the point feasible but the solver did not report
  convergence (e.g. iteration cap): usable, possibly sub-optimal;
* ``"infeasible"`` the point is not feasible and the certified bounds PROVE that no point is;
* ``"failed"``     the point is not feasible and nothing is proved; ``solver_status`` says why.

A result that is not feasible carries ``info["diagnosis"]`` (at least the certified part) and
``info["infeasibility_certified"]``. Serialisation is in :mod:`casadi_uav.io`.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .bounds import certified_diagnosis
from .model import FEASIBILITY_TOL, Design, Report, evaluate
from .scenario import Scenario

__all__ = ["Solution", "FEASIBILITY_TOL", "STATUSES", "verdict", "better"]

#: The project statuses (module docstring).
STATUSES = ("success", "feasible", "infeasible", "failed")
#: Fields whose change needs a new evaluation of the decision.
_DECISION_FIELDS = ("scenario", "q", "P", "X", "alpha", "fractions", "durations",
                    "flight_times")
#: Relative distance from the fixed grid at which given durations of a fixed-duration
#: scenario are refused (they are then not the grid but another decision).
GRID_REL_TOL = 1e-12


def verdict(converged: bool, report: Report, certified_infeasible: bool,
            tol: float = FEASIBILITY_TOL) -> str:
    """The project status of a result (module docstring); the only place statuses are set.

    Parameters
    ----------
    converged : bool
        The solver reports convergence (IPOPT success; SCA stopping rule met).
    report : Report
        The evaluator's report of the decision.
    certified_infeasible : bool
        The certified bounds prove the scenario infeasible.
    tol : float
        Feasibility tolerance (units of ``model.VIOLATION_UNITS``).

    Returns
    -------
    str
        One of :data:`STATUSES`.
    """
    if report.feasible(tol):
        return "success" if converged else "feasible"
    return "infeasible" if certified_infeasible else "failed"


def _frozen_array(value: Any, dtype: type) -> np.ndarray:
    arr = np.array(value, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of one method on one scenario (immutable; :meth:`replace` returns a new one).

    Attributes
    ----------
    scenario : Scenario
    method : str
        A name of :data:`casadi_uav.METHODS` (e.g. ``"joint"``, ``"sca-paper"``).
    q : ndarray, shape (N, 2)
        Hover points, m.
    P : ndarray, shape (N, K)
        Device powers, W.
    X : ndarray of complex, shape (N, M, M)
        Energy-beam covariances, W.
    converged : bool
        The solver's own convergence claim (input of :func:`verdict`).
    solver_status : str
        The solver's own status text (e.g. IPOPT's ``return_status``).
    iterations : int
        Solver iterations (IPOPT iterations; SCA: total conic solves).
    build_time, solve_time : float
        Wall time to build the solver and to solve, s.
    info : dict
        Method-specific extras (history, marginal bit cost, ranks, start used, diagnosis...).
        A copy owned by this solution; the package never changes it after construction.
    alpha : ndarray, shape (N,), or None
        Half-duplex designs (method ``joint-hd``): the WPT fraction of each slot; then ``P``
        is the upload power during the upload part and ``X`` the beam during the WPT part
        (docs/formulation.md, section 7.1). None for the other designs.
    fractions : ndarray, shape (N, 3), or None
        Hybrid designs (method ``joint-hybrid``): the fractions (WPT only, simultaneous,
        upload only) of every slot; ``X`` is the beam of the charging parts and ``P`` the
        power of the upload parts. None for the other designs.
    durations : ndarray, shape (N, 3)
        Seconds of every slot's parts (WPT only, simultaneous, upload only): the decision
        with free durations (``scenario.durations == "free"``); with fixed ones the grid
        (T/N) x the fractions (given or not; a given value other than the grid is refused).
    flight_times : ndarray, shape (N + 1,)
        Seconds of every flight: the decision with free durations, else t_move.
    status : str
        Derived by :func:`verdict` on construction (module docstring).
    report : Report
        Computed by :func:`casadi_uav.evaluate` from (q, P, X) on construction.
    """

    scenario: Scenario
    method: str
    q: np.ndarray
    P: np.ndarray
    X: np.ndarray
    converged: bool = False
    solver_status: str = ""
    iterations: int = 0
    build_time: float = 0.0
    solve_time: float = 0.0
    info: dict = field(default_factory=dict)
    alpha: np.ndarray | None = None
    fractions: np.ndarray | None = None
    durations: np.ndarray | None = None
    flight_times: np.ndarray | None = None
    status: str = field(init=False)
    report: Report = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "q", _frozen_array(self.q, float))
        set_(self, "P", _frozen_array(self.P, float))
        set_(self, "X", _frozen_array(self.X, complex))
        set_(self, "method", str(self.method))
        set_(self, "converged", bool(self.converged))
        set_(self, "solver_status", str(self.solver_status))
        set_(self, "iterations", int(self.iterations))
        set_(self, "build_time", float(self.build_time))
        set_(self, "solve_time", float(self.solve_time))
        set_(self, "info", dict(self.info or {}))
        if self.alpha is not None:
            set_(self, "alpha", _frozen_array(self.alpha, float))
        if self.fractions is not None:
            set_(self, "fractions", _frozen_array(self.fractions, float))
        timing = {}
        if self.scenario.free_durations:
            timing = {"durations": self.durations, "flight_times": self.flight_times}
        set_(self, "report", evaluate(self.scenario, self.q, self.P, self.X, self.alpha,
                                      self.fractions, **timing))
        for name in ("durations", "flight_times"):
            given, used = getattr(self, name), getattr(self.report, name)
            if given is not None and not self.scenario.free_durations:
                given = np.asarray(given, float)
                if given.shape != used.shape or not np.allclose(given, used, rtol=GRID_REL_TOL,
                                                                atol=0.0):
                    raise ValueError(f"{name} of a scenario with fixed durations must be its "
                                     "grid ((T/N) x the fractions, t_move)")
            set_(self, name, _frozen_array(used, float))
        self._judge()

    def _judge(self) -> None:
        """Set ``status`` by :func:`verdict`; attach the certified diagnosis when not ok.

        Whether infeasibility is proved is always recomputed from the scenario (the certified
        bounds are cheap): a claim in ``info`` (e.g. read from a file) is never believed. A
        diagnosis already in ``info`` is kept only when it agrees with the recomputed
        certificate (it may carry verified numbers of :func:`casadi_uav.diagnose`)."""
        if self.report.feasible(self.tol):
            object.__setattr__(self, "status", verdict(self.converged, self.report, False,
                                                       self.tol))
            return
        diagnosis = certified_diagnosis(self.scenario, self.tol)
        certified = diagnosis.certified
        stored = self.info.get("diagnosis")
        if not (isinstance(stored, dict) and stored.get("certified") is certified):
            self.info["diagnosis"] = diagnosis.to_dict()
        self.info["infeasibility_certified"] = certified
        object.__setattr__(self, "status", verdict(self.converged, self.report, certified,
                                                   self.tol))

    # --------------------------------------------------------------- changes
    def replace(self, **changes: Any) -> Solution:
        """A new solution with some fields changed (the verdict is applied again).

        Changing ``scenario``, ``q``, ``P`` or ``X`` re-evaluates the decision; other changes
        (iterations, timings, info, ...) keep the report.

        Parameters
        ----------
        **changes
            Fields of :class:`Solution` (not ``status`` or ``report``, which are derived).
        """
        bad = sorted(set(changes) & {"status", "report"})
        if bad:
            raise ValueError(f"{bad} are derived by the verdict and cannot be set")
        if any(name in changes for name in _DECISION_FIELDS):
            scenario = changes.get("scenario", self.scenario)
            if not scenario.free_durations or not self.scenario.free_durations:
                # the grid of the new scenario (or free durations from scratch)
                for name in ("durations", "flight_times"):
                    changes.setdefault(name, None)
            return dataclasses.replace(self, **changes)
        new = copy.copy(self)
        info = changes.pop("info", None)
        object.__setattr__(new, "info", dict(self.info if info is None else info))
        for name, value in changes.items():
            if name not in {f.name for f in dataclasses.fields(self) if f.init}:
                raise TypeError(f"Solution has no field {name!r}")
            if name in ("alpha", "fractions"):
                raise TypeError(f"{name} is part of the decision")  # pragma: no cover
            object.__setattr__(new, name, type(getattr(self, name))(value))
        new._judge()
        return new

    # --------------------------------------------------------------- convenience
    @property
    def tol(self) -> float:
        """Feasibility tolerance of ``status``: always the package's own
        (:data:`casadi_uav.model.FEASIBILITY_TOL`)."""
        return FEASIBILITY_TOL

    @property
    def design(self) -> Design:
        """The duplex design of the decision (:data:`casadi_uav.model.DESIGNS`)."""
        return self.report.design

    @property
    def slot_fractions(self) -> np.ndarray:
        """(a_w, a_s, a_u) of every slot, shape (N, 3) (full duplex: (0, 1, 0))."""
        return self.report.fractions

    @property
    def feasible(self) -> bool:
        """True when the evaluator finds (q, P, X) feasible at ``tol``."""
        return self.report.feasible(self.tol)

    @property
    def ok(self) -> bool:
        """True for status ``success`` or ``feasible``."""
        return self.status in ("success", "feasible")

    @property
    def energy(self) -> float:
        """Total UAV energy of (14), J (from the evaluator)."""
        return self.report.energy

    @property
    def max_violation(self) -> float:
        """Worst constraint violation found by the evaluator."""
        return self.report.max_violation

    def summary(self) -> str:
        """One line: method, status, energy and violation."""
        r = self.report
        return (f"{self.method:>16s}  {self.status:>10s}  E = {r.energy:.6g} J "
                f"(prop {r.propulsion_energy:.4g}, WPT {r.wpt_energy:.4g})  "
                f"viol = {r.max_violation:.1e}  iters = {self.iterations}  "
                f"t = {self.solve_time:.3g} s")


def better(a: Solution, b: Solution) -> Solution:
    """The better of two results: ok beats not ok, then the lower energy; among results
    that are not ok, the smaller max violation (``a`` on ties).

    Parameters
    ----------
    a, b : Solution

    Returns
    -------
    Solution
        ``a`` or ``b`` itself.
    """
    if b.ok != a.ok:
        return b if b.ok else a
    if not b.ok:
        return b if b.max_violation < a.max_violation else a
    return b if b.energy < a.energy else a
