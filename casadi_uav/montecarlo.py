"""Monte-Carlo studies: the methods of :data:`casadi_uav.METHODS` over many random draws.

Three parts, kept apart:

* the **plan** (:class:`StudyPlan`): seeds, methods, scenario overrides and options, checked
  before anything runs (unknown, repeated or unsuitable methods, repeated seeds, invalid
  overrides are ``ValueError``), its normalised configuration and one task per draw;
* the **runner** (:func:`run_draw`): one draw, every method, in any process; a task is a
  plain dict and its result a plain dict of numbers and strings (CasADi objects do not
  pickle);
* the **storage** (:class:`casadi_uav.draws.DrawStore`): the study folder, its configuration,
  one file per finished draw (the io codec's solutions, re-verified on resume) and the tables.

:func:`monte_carlo` ties them together on an executor of :mod:`casadi_uav.executors` (this
process, worker processes, or a Dask cluster): the mean, spread (std, quartiles) and win rate
(win = lowest feasible energy on a draw) of each method. Reliability (README, "Reliability"):
a Dask scheduler is reached before the folder is touched; a draw is written whole when it
finishes, so an interrupted study resumes where it stopped; Ctrl-C cancels the pending draws,
keeps the finished ones and raises :class:`StudyInterrupted` (a ``KeyboardInterrupt``) that
counts the finished draws of the study in its folder. Energies are J, times s.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from .draws import DrawStore, draw_record, draw_scenario, study_config
from .executors import Executor, open_executor
from .records import (
    DEFAULT_METHODS,
    SolveFn,
    check_methods,
    check_methods_accept,
    error_record,
    has_errors,
    plain_options,
    progress_bar,
    solution_record,
    solve_method,
    summarize,
    winner,
)
from .scenario import Scenario

__all__ = ["StudyPlan", "run_draw", "MonteCarloResult", "monte_carlo", "StudyInterrupted"]


@dataclass(frozen=True)
class StudyPlan:
    """What a Monte-Carlo study runs: made by :meth:`create`, which checks everything.

    Attributes
    ----------
    seeds : tuple of int
        One draw ``Scenario.generate(seed, **overrides)`` per seed, distinct.
    methods : tuple of str
        The methods, in the order of the tables.
    overrides : dict
        :meth:`Scenario.generate` keywords.
    config : dict
        The normalised configuration (:func:`casadi_uav.draws.study_config`): every option
        of every method, every generate argument.
    """

    seeds: tuple[int, ...]
    methods: tuple[str, ...]
    overrides: dict
    config: dict

    @classmethod
    def create(cls, seeds: Iterable[int], methods: Sequence[str] = DEFAULT_METHODS,
               overrides: dict | None = None, options: dict | None = None) -> StudyPlan:
        """Check and normalise a study.

        Parameters
        ----------
        seeds : iterable of int
        methods : sequence of str
        overrides : dict, optional
        options : dict, optional
            ``{method: options}`` (options dataclass or dict of its fields).

        Raises
        ------
        ValueError
            Repeated seeds; an unknown, repeated or unsuitable method (one that cannot take
            the study's scenarios, e.g. the SCA with a logistic harvester); invalid
            overrides or options (each names the field).
        """
        seeds = tuple(int(s) for s in seeds)
        if len(set(seeds)) != len(seeds):
            raise ValueError("seeds must be distinct")
        methods = check_methods(methods)
        overrides = dict(overrides or {})
        first = draw_scenario(seeds[0] if seeds else 0, overrides)  # validates them
        check_methods_accept(methods, first)
        config = study_config(overrides, methods, plain_options(options))
        return cls(seeds=seeds, methods=methods, overrides=overrides, config=config)

    def scenario(self, seed: int) -> Scenario:
        """The draw of ``seed``."""
        return draw_scenario(seed, self.overrides)

    def task(self, seed: int, solve_fn: SolveFn | None = None) -> dict:
        """The task of :func:`run_draw` for ``seed`` (a plain, picklable dict)."""
        return {"seed": int(seed), "overrides": self.overrides, "methods": list(self.methods),
                "options": self.config["options"], "config": self.config,
                "solve_fn": solve_fn}


def run_draw(task: dict) -> dict:
    """Solve every method on one random draw (runs in a worker process or Dask worker).

    Parameters
    ----------
    task : dict
        ``{"seed": int, "overrides": dict (Scenario.generate keywords), "methods": list,
        "options": {method: dict}, "config": dict, "solve_fn": callable or None}``
        (:meth:`StudyPlan.task`).

    Returns
    -------
    dict
        ``{"seed", "config", "records": {method: record}, "winner", "wall_time" (s),
        "worker_pid"}`` (plain Python values only). Each record is
        :func:`casadi_uav.records.solution_record` plus ``converged`` and ``solution`` (the
        io codec's JSON, :func:`casadi_uav.draws.draw_record`), or
        :func:`casadi_uav.records.error_record` when the solver raised. ``winner`` is the
        method with the lowest feasible energy (None if no method is feasible).
    """
    started = time.perf_counter()
    seed = int(task["seed"])
    solve_fn = task.get("solve_fn") or solve_method
    scenario = draw_scenario(seed, task.get("overrides", {}))
    options = task.get("options", {})
    records: dict[str, dict] = {}
    for method in task["methods"]:
        try:
            sol = solve_fn(scenario, method, warm_start=None, options=options.get(method))
            records[method] = draw_record(sol, {**solution_record(sol, seed=seed,
                                                                  method=method),
                                                "converged": bool(sol.converged)})
        except Exception as exc:  # keep the other methods of this draw
            records[method] = error_record(method, exc, seed=seed)
    return {"seed": seed, "config": task["config"], "records": records,
            "winner": winner(records), "wall_time": time.perf_counter() - started,
            "worker_pid": os.getpid()}


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM, SIGHUP) during a study: pending draws cancelled, finished draws
    kept. Its message is computed from what is on disk, never assumed.

    Attributes
    ----------
    kept : list
        The finished draws of the study in its folder (earlier runs' and this run's): seeds
        (:func:`monte_carlo`) or ``(point, seed)`` pairs (the points of a duplex study).
    out_dir : str or None
    original : BaseException or None
        The interrupt that stopped the study (e.g. a ``KeyboardInterrupt``).
    complete : bool
        The study's result set (its tables, and a duplex study's figures) was committed
        before the interrupt: nothing is left to resume.
    what : str
        What a finished item of the study is ("draw"; "flight" for a flight study).
    """

    def __init__(self, kept: Sequence, out_dir: str | None,
                 original: BaseException | None = None, complete: bool = False,
                 what: str = "draw") -> None:
        self.kept = sorted(kept)
        self.out_dir = out_dir
        self.original = original
        self.complete = bool(complete)
        where = f" in {out_dir}" if out_dir else ""
        if complete:
            text = (f"the study was complete first: {len(self.kept)} finished {what}(s) and "
                    f"its tables written{where}")
        else:
            text = (f"{len(self.kept)} finished {what}(s) kept{where}; the same command "
                    "resumes")
        super().__init__(text)


@dataclass
class MonteCarloResult:
    """Result of :func:`monte_carlo`.

    Attributes
    ----------
    draws : list of dict
        One :func:`run_draw` result per seed, sorted by seed.
    summary : list of dict
        :func:`casadi_uav.records.summarize` of the draws.
    computed, reused : list of int
        Seeds solved in this call and seeds read back from existing draw files.
    out_dir : str or None
        Output folder.
    """

    draws: list[dict]
    summary: list[dict]
    computed: list[int]
    reused: list[int]
    out_dir: str | None = None

    def records(self) -> list[dict]:
        """Flat table: one row per (seed, method), with a ``winner`` flag (no solutions)."""
        rows = []
        for d in self.draws:
            for method, rec in d["records"].items():
                row = {k: v for k, v in rec.items() if k != "solution"}
                rows.append({**row, "seed": d["seed"], "winner": d.get("winner") == method})
        return rows


def monte_carlo(seeds: Iterable[int], out_dir: str | os.PathLike | None = None, *,
                methods: Sequence[str] = DEFAULT_METHODS, overrides: dict | None = None,
                options: dict[str, Any] | None = None, workers: int | None = None,
                parallel: bool = True, scheduler: Any = None,
                executor: Executor | None = None, progress: bool = True,
                solve_fn: SolveFn | None = None) -> MonteCarloResult:
    """Run the methods on random draws ``Scenario.generate(seed, **overrides)``.

    Parameters
    ----------
    seeds : iterable of int
        One draw per seed (distinct).
    out_dir : str or PathLike, optional
        The study folder (:mod:`casadi_uav.draws`): ``study.json``, one file per finished
        draw, ``summary.csv/json`` and ``records.csv``. A folder holding a study with another
        configuration is refused (:class:`casadi_uav.draws.StudyConfigError`, nothing is
        changed). A stored draw that verifies is read back instead of solved (resume).
        ``None``: keep in memory only.
    methods : sequence of str
        Names of :data:`casadi_uav.METHODS`, none repeated; their order is the order of the
        tables and not part of the configuration.
    overrides : dict, optional
        Keywords of :meth:`Scenario.generate` (e.g. ``{"N": 4, "t_move": 1.5}``); with
        ``"preset": name`` the draws are :meth:`Scenario.preset`'s, the other keys overriding
        the preset (:func:`casadi_uav.draws.draw_scenario`).
    options : dict, optional
        ``{method: options}`` (options dataclass or dict of its fields).
    workers : int, optional
        Number of worker processes (default: ``os.cpu_count()``, at most the number of draws
        to solve).
    parallel : bool
        Use worker processes ('spawn' context); ``False`` solves in this process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``"tcp://host:port"``) or a ``distributed.Client``: draws are
        submitted to that cluster instead of local processes.
    executor : casadi_uav.executors.Executor, optional
        Run the draws on this executor (not closed here; e.g. one pool for the many studies
        of :func:`casadi_uav.duplex.duplex_study`); replaces ``workers``, ``parallel`` and
        ``scheduler``.
    progress : bool
        tqdm progress bar on stderr.
    solve_fn : callable, optional
        Replacement of :func:`casadi_uav.records.solve_method`; must be picklable (a
        module-level function) for worker processes.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        A bad plan (:meth:`StudyPlan.create`), before anything runs.
    casadi_uav.executors.SchedulerUnreachable
        ``scheduler`` cannot be reached (before the folder is touched).
    casadi_uav.draws.StudyConfigError
        ``out_dir`` holds a study with another configuration (names the differences).
    StudyInterrupted
        Ctrl-C: pending draws cancelled, finished draw files kept, summary files untouched.
    """
    plan = StudyPlan.create(seeds, methods, overrides, options)
    out = os.fspath(out_dir) if out_dir is not None else None
    store = DrawStore(out, plan.config) if out is not None else None
    own = executor is None
    runner = open_executor(parallel=parallel, workers=workers, scheduler=scheduler) \
        if own else executor
    done: dict[int, dict] = {}
    reused: list[int] = []

    def finish(draw: dict) -> None:
        # one commit per draw (its file, the stale failed copy gone); only then is it counted
        if store is not None:
            store.save(draw)
            draw = _without_solutions(draw)
        done[draw["seed"]] = draw
        bar.update(1)

    try:
        try:
            if store is not None:
                store.open()
                for seed in plan.seeds:
                    draw = store.load(seed, plan.scenario(seed))
                    if draw is not None:
                        done[seed] = _without_solutions(draw)
                        reused.append(seed)
            todo = [s for s in plan.seeds if s not in done]
            with progress_bar(len(plan.seeds), progress, "monte carlo") as bar:
                bar.update(len(reused))
                runner.run(run_draw, [plan.task(s, solve_fn) for s in todo], finish)
        finally:
            if own:
                runner.close()
        draws = [done[s] for s in sorted(done)]
        summary = summarize(draws, plan.methods)
        result = MonteCarloResult(draws=draws, summary=summary, computed=sorted(todo),
                                  reused=sorted(reused), out_dir=out)
        if store is not None:
            store.write_tables(plan.seeds, summary, result.records(), read_back=reused)
    except StudyInterrupted:
        raise
    except KeyboardInterrupt as exc:
        # the line is computed from what was committed: the draw files on disk, and whether
        # the tables' set was completed (a signal during it is held until it is)
        kept = store.finished_seeds(plan.seeds) if store is not None else \
            [s for s, d in done.items() if not has_errors(d)]
        complete = store is not None and store.tables_committed
        raise StudyInterrupted(kept, out, exc, complete=complete) from None
    return result


def _without_solutions(draw: dict) -> dict:
    """A draw as kept in memory when it is stored: its records without their solutions (the
    solutions stay in the draw file; a study of many draws keeps only the numbers)."""
    records = {m: {k: v for k, v in r.items() if k != "solution"} if isinstance(r, dict) else r
               for m, r in draw.get("records", {}).items()}
    return {**draw, "records": records}
