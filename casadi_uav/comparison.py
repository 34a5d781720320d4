"""Several methods on one scenario, side by side (``casadi-uav compare``).

:func:`compare_methods` solves each method of a list on the same scenario and returns a
:class:`Comparison`: the flat record of every method that returned a solution, the best
feasible method, each feasible method's relative gap to it (flagged above :data:`GAP_FLAG`),
the solutions themselves, and the methods whose solver raised. Every method is checked
(known, not repeated, able to take the scenario) before anything is solved. Energies are J.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from .records import (
    SolveFn,
    check_methods,
    check_methods_accept,
    relative_gaps,
    solution_record,
    solve_method,
)
from .scenario import Scenario
from .solution import Solution

__all__ = ["GAP_FLAG", "Comparison", "compare_methods"]

#: A method whose energy is more than this fraction above the best one is flagged.
GAP_FLAG = 0.01


@dataclass
class Comparison:
    """Result of :func:`compare_methods`.

    Attributes
    ----------
    rows : list of dict
        One :func:`casadi_uav.records.solution_record` per method that returned a solution,
        in the order of the methods, with ``gap_to_best`` (relative, None unless feasible)
        and ``gap_flag`` (gap above :data:`GAP_FLAG`).
    best : str or None
        The method with the lowest feasible energy.
    gaps : dict
        ``{method: relative gap to the best}`` of the feasible methods.
    solutions : dict
        ``{method: Solution}`` of the methods that returned one.
    errors : dict
        ``{method: exception}`` of the methods whose solver raised.
    scenario : Scenario
    """

    rows: list[dict]
    best: str | None
    gaps: dict[str, float]
    solutions: dict[str, Solution]
    errors: dict[str, BaseException] = field(default_factory=dict)
    scenario: Scenario | None = None

    @property
    def failures(self) -> list[str]:
        """One text per method without a usable result: its status, or what it raised."""
        out = [f"{m} raised {type(e).__name__}: {e}" for m, e in self.errors.items()]
        out += [f"{m}: {s.status}" for m, s in self.solutions.items() if not s.ok]
        return out

    @property
    def ok(self) -> bool:
        """True when every method returned a usable (success / feasible) result."""
        return not self.failures

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``comparison.json``: ``scenario_seed, best, gap_flag, rows``."""
        seed = self.scenario.extras.get("seed") if self.scenario is not None else None
        return {"scenario_seed": seed, "best": self.best, "gap_flag": GAP_FLAG,
                "rows": self.rows}


def compare_methods(scenario: Scenario, methods: Sequence[str],
                    options: dict[str, Any] | None = None, *,
                    solve_fn: SolveFn = solve_method,
                    on_result: Callable[[str, Solution | BaseException], None] | None = None
                    ) -> Comparison:
    """Solve each method on ``scenario``; records, the best method and the gaps to it.

    Parameters
    ----------
    scenario : Scenario
    methods : sequence of str
        Names of :data:`casadi_uav.METHODS` (checked before any solving).
    options : dict, optional
        ``{method: options}`` (options dataclass or dict of its fields).
    solve_fn : callable
        ``solve_fn(scenario, method, warm_start=None, options=...) -> Solution``; default
        :func:`casadi_uav.records.solve_method`.
    on_result : callable, optional
        Called with ``(method, Solution)`` or ``(method, exception)`` as each method ends
        (e.g. to print progress).

    Returns
    -------
    Comparison

    Raises
    ------
    ValueError
        An unknown or repeated method, or one that cannot take ``scenario`` (before any
        solving).
    """
    methods = check_methods(methods)
    check_methods_accept(methods, scenario)
    options = dict(options or {})
    solutions: dict[str, Solution] = {}
    errors: dict[str, BaseException] = {}
    rows = []
    for method in methods:
        try:
            sol = solve_fn(scenario, method, warm_start=None, options=options.get(method))
        except Exception as exc:  # a solver crash is a result of the comparison, not a stop
            errors[method] = exc
            if on_result is not None:
                on_result(method, exc)
            continue
        solutions[method] = sol
        rows.append(solution_record(sol, method=method))
        if on_result is not None:
            on_result(method, sol)
    best, gaps = relative_gaps(rows)
    for row in rows:
        gap = gaps.get(row["method"])
        row["gap_to_best"] = gap
        row["gap_flag"] = bool(gap is not None and gap > GAP_FLAG)
    return Comparison(rows=rows, best=best, gaps=gaps, solutions=solutions, errors=errors,
                      scenario=scenario)
