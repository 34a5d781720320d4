"""One solution object that every method returns (joint NLP, SCA, benchmarks).

A :class:`Solution` holds the decision (q, P, X), the independent :func:`~casadi_uav.evaluate`
report computed from it, the solver's own status, and timings. ``status`` is the project's
verdict, never the solver's alone:

* ``"success"``    the solver converged and the evaluator finds the point feasible;
* ``"feasible"``   the evaluator finds the point feasible but the solver did not report
  convergence (e.g. iteration cap): usable, possibly sub-optimal;
* ``"infeasible"`` the scenario (or the sub-problem) was found infeasible; ``info["diagnosis"]``
  explains;
* ``"failed"``     the solver failed and the point is not feasible; ``solver_status`` says why.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .model import Report, evaluate
from .scenario import Scenario

__all__ = ["Solution", "FEASIBILITY_TOL", "verdict"]

#: Default tolerance of :meth:`Report.feasible` used to call a result feasible.
FEASIBILITY_TOL = 1e-6

STATUSES = ("success", "feasible", "infeasible", "failed")


def verdict(solver_converged: bool, report: Report, tol: float = FEASIBILITY_TOL) -> str:
    """Project status from the solver's convergence flag and the evaluator's report."""
    if report.feasible(tol):
        return "success" if solver_converged else "feasible"
    return "failed"


@dataclass
class Solution:
    """Result of one method on one scenario.

    Attributes
    ----------
    scenario : Scenario
    method : str
        ``"joint"``, ``"sca-paper"``, ``"sca-conservative"``, ``"benchmark1"``, ...
    q : ndarray, shape (N, 2)
        Hover points, m.
    P : ndarray, shape (N, K)
        Device powers, W.
    X : ndarray of complex, shape (N, M, M)
        Energy-beam covariances, W.
    status : str
        One of ``STATUSES`` (see module docstring).
    solver_status : str
        The solver's own status string (e.g. IPOPT's ``return_status``).
    iterations : int
        Solver iterations (IPOPT iterations; SCA: total conic solves).
    build_time, solve_time : float
        Wall time to build the solver and to solve, s.
    info : dict
        Method-specific extras (history, marginal bit cost, ranks, start used, diagnosis...).
    tol : float
        Feasibility tolerance used for ``status``.
    report : Report
        Computed by :func:`evaluate` from (q, P, X) on construction.
    """

    scenario: Scenario
    method: str
    q: np.ndarray
    P: np.ndarray
    X: np.ndarray
    status: str
    solver_status: str = ""
    iterations: int = 0
    build_time: float = 0.0
    solve_time: float = 0.0
    info: dict = field(default_factory=dict)
    tol: float = FEASIBILITY_TOL
    report: Report = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status {self.status!r} is not one of {STATUSES}")
        self.q = np.array(self.q, float)
        self.P = np.array(self.P, float)
        self.X = np.array(self.X, complex)
        self.report = evaluate(self.scenario, self.q, self.P, self.X)
        if self.status in ("success", "feasible") and not self.report.feasible(self.tol):
            # Never call a point feasible that the evaluator rejects.
            self.status = "failed"

    # --------------------------------------------------------------- convenience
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

    # --------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """Solution JSON object (see :mod:`casadi_uav.io`)."""
        from .io import complex_to_json, scenario_to_dict

        r = self.report
        return {
            "scenario": scenario_to_dict(self.scenario),
            "method": self.method,
            "q": self.q.tolist(),
            "P": self.P.tolist(),
            "X": complex_to_json(self.X),
            "energy": r.energy,
            "propulsion_energy": r.propulsion_energy,
            "wpt_energy": r.wpt_energy,
            "status": self.status,
            "solver_status": self.solver_status,
            "iterations": int(self.iterations),
            "build_time": float(self.build_time),
            "solve_time": float(self.solve_time),
            "max_violation": r.max_violation,
            "violations": dict(r.violations),
            "feasible": bool(self.feasible),
            "bits": r.bits.tolist(),
            "tol": self.tol,
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> Solution:
        """Rebuild a solution from its JSON object (the report is recomputed)."""
        from .io import complex_from_json, scenario_from_dict

        if not isinstance(obj, dict):
            raise ValueError("a solution must be a JSON object")
        for key in ("scenario", "method", "q", "P", "X", "status"):
            if key not in obj:
                raise ValueError(f"solution is missing field '{key}'")
        scenario = scenario_from_dict(obj["scenario"])
        return cls(
            scenario=scenario,
            method=str(obj["method"]),
            q=np.array(obj["q"], float),
            P=np.array(obj["P"], float),
            X=complex_from_json(obj["X"], "X"),
            status=str(obj["status"]),
            solver_status=str(obj.get("solver_status", "")),
            iterations=int(obj.get("iterations", 0)),
            build_time=float(obj.get("build_time", 0.0)),
            solve_time=float(obj.get("solve_time", 0.0)),
            info=dict(obj.get("info", {})),
            tol=float(obj.get("tol", FEASIBILITY_TOL)),
        )

    def save(self, path: str | os.PathLike, *, replace_with_failure: bool = False) -> str:
        """Write the solution JSON to ``path`` atomically; return the path written.

        An existing result is never silently replaced by a failed run: when this solution is
        not ``ok`` (status ``failed``/``infeasible``) and ``path`` already exists, it is written
        next to it as ``<name>.failed.json`` instead (unless ``replace_with_failure``).

        Parameters
        ----------
        path : str or PathLike
            Destination file.
        replace_with_failure : bool
            Overwrite an existing file even with a failed result.

        Returns
        -------
        str
            The path actually written.
        """
        from .io import write_json

        path = os.fspath(path)
        if not self.ok and os.path.exists(path) and not replace_with_failure:
            stem = path[:-5] if path.endswith(".json") else path
            path = stem + ".failed.json"
        write_json(path, self.to_dict())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Solution:
        """Read a solution JSON file."""
        from .io import ScenarioFileError, read_json

        try:
            return cls.from_dict(read_json(path))
        except ScenarioFileError:
            raise
        except (ValueError, TypeError) as exc:
            raise ScenarioFileError(f"{os.fspath(path)}: {exc}") from None
