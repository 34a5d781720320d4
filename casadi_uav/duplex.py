"""Where full duplex pays: the energy of duplex designs relative to a baseline, over draws.

The designs are methods of :data:`casadi_uav.METHODS`, by name: by default the paper's
full-duplex UAV (``joint``) against the half-duplex baseline (``joint-hd``,
docs/formulation.md, section 7.1); any further design (e.g. a hybrid) is added to
``designs``. The study measures E_design / E_baseline over Monte-Carlo draws as the receiver
distortion beta (the quality of the self-interference suppression, (3)) and the transmit
distortion kappa (4) vary, for both harvesters (section 7.2). Every point is a resumable
Monte-Carlo study of :func:`casadi_uav.montecarlo.monte_carlo` (one folder per design and
point under ``out_dir``), on draws ``Scenario.generate(seed, beta=..., kappa=...,
harvester=...)`` at paper size unless overridden; all points share one executor (the worker
processes start once).

A design without self-interference (:data:`BETA_FREE`: beta does not enter its model at all)
is solved once per (harvester, kappa) and compared at every beta (tested: its energy is the
same for any beta, bit for bit).

A design composed of others (:data:`COMPOSED`: the hybrid, which starts from the better of full
and half duplex, docs/formulation.md, section 7.1) is solved at each point from the stored,
re-evaluated solutions of its source designs on the same draw (they are not solved again;
a source draw that is missing or does not verify is solved as part of the composed solve).

Energies are compared only on draws that both designs serve (a feasible result); the study
also reports, per point, how many draws each design serves at all. A ratio below 1 means the
design needs less energy than the baseline ("pays").
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .draws import DrawStore, decode_solution, draw_path
from .executors import Executor, open_executor
from .interrupts import HeldSignals
from .io import ResultSet, read_json, write_csv, write_json
from .joint import solve_joint_hybrid
from .methods import get_method
from .montecarlo import MonteCarloResult, StudyInterrupted, StudyPlan, monte_carlo
from .records import check_methods, check_methods_accept, has_errors, solve_method
from .scenario import BOSHKOVSKA_LOGISTIC, PAPER_DEFAULTS, Scenario
from .solution import Solution

__all__ = ["DEFAULT_BETAS", "DEFAULT_KAPPAS", "HARVESTERS", "STUDY_STARTS", "DEFAULT_DESIGNS",
           "BASELINE", "BETA_FREE", "COMPOSED", "DuplexStudy", "duplex_study", "pays_threshold",
           "QUICK", "TABLE_FILES", "point_names"]

#: Receiver distortions beta of the study: 1e-5 to 1e-1, log spaced (9 points).
DEFAULT_BETAS = tuple(float(b) for b in np.logspace(-5, -1, 9))
#: Transmit distortions kappa of the study: ideal, two better than the paper, the paper.
DEFAULT_KAPPAS = (0.0, 1e-4, 1e-3, 0.005)
#: The harvesters compared: the paper's linear model and Boshkovska et al.'s logistic one.
HARVESTERS: dict[str, dict | None] = {"linear": None, "logistic": dict(BOSHKOVSKA_LOGISTIC)}
#: Starts of each solve, per harvester: with the logistic harvester single starts land on
#: different local optima (4 starts lowered the energy on 3 of 12 feasible draws of seeds
#: 0-9, by up to 5.2 %; docs/performance.md, "Half duplex"); with the linear one 4 starts
#: changed no energy by more than 1e-10 (seeds 0-9, both designs).
STUDY_STARTS = {"linear": 1, "logistic": 4}
#: The designs compared by default: the paper's full duplex and the half-duplex baseline.
DEFAULT_DESIGNS = ("joint", "joint-hd")
#: The design the others are compared with (E_design / E_baseline).
BASELINE = "joint-hd"
#: Designs without self-interference: beta does not enter their model (docs/formulation.md,
#: section 7.1), so each is solved once per (harvester, kappa).
BETA_FREE = ("joint-hd",)
#: Designs solved from the stored results of other designs at the same point and draw: the
#: hybrid starts from the better of joint and joint-hd (``solve_joint_hybrid(designs=...)``).
COMPOSED = {"joint-hybrid": ("joint", "joint-hd")}
#: Quick mode (tests, ``--quick``): few draws, three beta values, one kappa, N = 4.
QUICK = {"seeds": (0, 1), "betas": (1e-5, 1e-3, 1e-1), "kappas": (0.005,),
         "overrides": {"N": 4}}
#: Fields of the scenario that are the study's own axes (not overrides).
_AXES = ("beta", "kappa", "harvester")
#: The tables of a duplex study in its folder (:meth:`DuplexStudy.save`).
TABLE_FILES = ("duplex.json", "duplex_summary.csv", "duplex_draws.csv")


@dataclass
class DuplexStudy:
    """Result of :func:`duplex_study`.

    Attributes
    ----------
    rows : list of dict
        One per (harvester, kappa, beta, seed): ``energy_<design>`` (J, NaN when not
        feasible) and ``status_<design>`` of every design, and ``ratio_<design>``
        (E_design / E_baseline, NaN unless both are feasible) of every design but the
        baseline.
    summary : list of dict
        One per (harvester, kappa, beta, design other than the baseline): ``design``,
        ``baseline``, ``n_draws``, ``n_design`` and ``n_baseline`` (draws each serves),
        ``n_both``, and over the draws both serve: ``ratio_median``, ``ratio_q1``,
        ``ratio_q3``, ``ratio_min``, ``ratio_max``, ``pays`` (draws with ratio < 1).
    thresholds : list of dict
        One per (harvester, kappa, design other than the baseline): ``beta_pays``, the
        largest beta of the grid below which the median ratio stays < 1 at every grid point
        (None if the design never pays, or pays everywhere: then ``pays_everywhere``), and
        ``beta_cross``, the beta where the median ratio crosses 1 (log-linear interpolation
        between grid points; None if no crossing).
    config : dict
        Seeds, designs, baseline, betas, kappas, harvesters, overrides, starts.
    example : dict
        The draw of the per-slot chart, from the study's stored solutions (no new solve):
        ``seed``, ``harvester``, ``kappa``, ``beta`` (the grid point nearest the paper's
        beta and kappa, first harvester) and ``solutions`` ``{design: Solution}`` (the
        designs that returned one). Not written to ``duplex.json``.
    folder : str or None
        The study folder (its point folders hold the solutions, :meth:`solutions_at`).
    """

    rows: list[dict]
    summary: list[dict]
    thresholds: list[dict]
    config: dict = field(default_factory=dict)
    example: dict = field(default_factory=dict)
    folder: str | None = None

    def solutions_at(self, seed: int, harvester: str, kappa: float, beta: float
                     ) -> dict[str, Solution]:
        """The stored solutions of every design on one draw of one grid point.

        Read from the point folders under :attr:`folder` and verified like a resumed draw
        (:meth:`casadi_uav.draws.DrawStore.load`); nothing is solved.

        Parameters
        ----------
        seed : int
            A seed of the study.
        harvester : str
        kappa, beta : float
            Values of the study's grid.

        Returns
        -------
        dict
            ``{design: Solution}`` of the designs whose draw is stored, finished and
            verifies.

        Raises
        ------
        ValueError
            A seed or point that is not part of the study.
        """
        c = self.config
        if self.folder is None or seed not in c["seeds"] or harvester not in c["harvesters"] \
                or kappa not in c["kappas"] or beta not in c["betas"]:
            raise ValueError(f"seed {seed}, {harvester}, kappa = {kappa!r}, beta = {beta!r} is "
                             "not a draw of this study (or the study has no folder)")
        out = {}
        for design in c["designs"]:
            spec = _point_spec(c, self.folder, (harvester, kappa, beta, design))
            plan = StudyPlan.create(spec["seeds"], spec["methods"], spec["overrides"],
                                    spec["options"])
            draw = DrawStore(spec["out_dir"], plan.config).load(seed, plan.scenario(seed))
            if draw is not None:
                out[design] = decode_solution(draw["records"][design]["solution"],
                                              plan.scenario(seed), design)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON object written to ``duplex.json``."""
        return {"config": self.config, "rows": self.rows, "summary": self.summary,
                "thresholds": self.thresholds}

    @classmethod
    def from_dict(cls, obj: dict) -> DuplexStudy:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(obj, dict) or not isinstance(obj.get("summary"), list):
            raise ValueError("a duplex study must be a JSON object with a list 'summary'")
        return cls(rows=list(obj.get("rows", [])), summary=list(obj["summary"]),
                   thresholds=list(obj.get("thresholds", [])),
                   config=dict(obj.get("config", {})))

    def save(self, folder: str | os.PathLike, *, into: ResultSet | None = None) -> list[str]:
        """Write :data:`TABLE_FILES` (``duplex.json``, ``duplex_summary.csv``,
        ``duplex_draws.csv``), all or none.

        Parameters
        ----------
        folder : str or PathLike
        into : ResultSet, optional
            Stage the files in this result set (written with the rest of it); without it
            the three files are a set of their own.

        Returns
        -------
        list of str
            The three paths.
        """
        folder = os.fspath(folder)
        if into is None:
            with ResultSet(folder) as files:
                return self.save(folder, into=files)
        paths = [os.path.join(folder, name) for name in TABLE_FILES]
        write_json(paths[0], self.to_dict(), into=into)
        write_csv(paths[1], self.summary, into=into)
        write_csv(paths[2], self.rows, into=into)
        return paths

    @classmethod
    def load(cls, path: str | os.PathLike) -> DuplexStudy:
        """Read a ``duplex.json`` written by :meth:`save` (its folder is the study's)."""
        study = cls.from_dict(read_json(path))
        study.folder = os.path.dirname(os.path.abspath(os.fspath(path)))
        return study


def pays_threshold(betas: Sequence[float], medians: Sequence[float]) -> dict[str, Any]:
    """Where a design starts to pay on a grid of beta values.

    Parameters
    ----------
    betas : sequence of float
        Increasing receiver distortions beta (>= 0).
    medians : sequence of float
        Median E_design / E_baseline at each beta (NaN: no draw served by both).

    Returns
    -------
    dict
        ``beta_pays`` (largest grid beta with median < 1 at it and every smaller grid beta;
        None if the smallest already has median >= 1), ``pays_everywhere`` (median < 1 at
        every grid point) and ``beta_cross`` (the first crossing of 1, interpolated
        log-linearly, or linearly from beta = 0; None if none).
    """
    b = np.asarray(betas, float)
    m = np.asarray(medians, float)
    ok = np.isfinite(m)
    b, m = b[ok], m[ok]
    out: dict[str, Any] = {"beta_pays": None, "pays_everywhere": bool(m.size and np.all(m < 1)),
                           "beta_cross": None}
    below = m < 1.0
    if below.size and below[0]:
        last = int(np.argmin(below)) - 1 if not below.all() else below.size - 1
        out["beta_pays"] = float(b[last])
    for i in range(m.size - 1):
        if (m[i] - 1.0) * (m[i + 1] - 1.0) < 0:
            t = (1.0 - m[i]) / (m[i + 1] - m[i])
            if b[i] > 0:
                x0, x1 = math.log10(b[i]), math.log10(b[i + 1])
                out["beta_cross"] = float(10 ** (x0 + t * (x1 - x0)))
            else:
                out["beta_cross"] = float(b[i] + t * (b[i + 1] - b[i]))
            break
    return out


def _distinct(name: str, values: Sequence[float]) -> list[float]:
    values = [float(v) for v in values]
    if not values:
        raise ValueError(f"{name} must name at least one value")
    repeated = sorted({v for v in values if values.count(v) > 1})
    if repeated:
        raise ValueError(f"{name} repeat {', '.join(f'{v:g}' for v in repeated)}")
    return values


def _point_name(harvester: str, kappa: float, beta: float | None, design: str) -> str:
    """Folder of one point's Monte-Carlo study (names from the registry and numbers only)."""
    where = "" if beta is None else f"_beta{float(beta)!r}"
    return f"{harvester}_kappa{float(kappa)!r}{where}_{design}"


def point_names(designs: Sequence[str], betas: Sequence[float], kappas: Sequence[float],
                harvesters: Sequence[str]) -> list[str]:
    """The folders of a study's points (one Monte-Carlo folder per design and grid point,
    relative to the study folder), in the order they are run."""
    names = []
    for harvester in harvesters:
        for kappa in kappas:
            for design in designs:
                grid = [None] if design in BETA_FREE else sorted(float(b) for b in betas)
                names += [_point_name(harvester, kappa, beta, design) for beta in grid]
    return names


def _point_spec(config: dict, folder: str, point: tuple) -> dict[str, Any]:
    """The :func:`casadi_uav.montecarlo.monte_carlo` arguments of one design at one point
    ``(harvester, kappa, beta, design)`` of a study (``beta`` ignored for a beta-free
    design; a composed design solves from its sources' folders at the same point)."""
    harvester, kappa, beta, design = point
    beta = None if design in BETA_FREE else beta
    base = {**config["overrides"], "kappa": kappa, "harvester": HARVESTERS[harvester]}
    if beta is not None:
        base["beta"] = beta
    fields = {"starts": config["starts"][harvester]} if get_method(design).multi_start else {}
    spec = {"seeds": config["seeds"],
            "out_dir": os.path.join(folder, _point_name(harvester, kappa, beta, design)),
            "methods": [design], "overrides": base, "options": {design: fields}}
    if design in COMPOSED and all(d in config["designs"] for d in COMPOSED[design]):
        sources = {d: os.path.join(folder, _point_name(
            harvester, kappa, None if d in BETA_FREE else beta, d)) for d in COMPOSED[design]}
        spec["solve_fn"] = functools.partial(_composed_solve, sources=sources)
    return spec


def _stored_solution(folder: str, design: str, scenario: Scenario) -> Solution | None:
    """The stored solution of ``design`` on the draw of ``scenario`` in a point folder,
    decoded on the regenerated scenario (re-evaluated, its verdict recomputed), or None when
    the draw is missing, failed or does not decode."""
    path = draw_path(folder, int(scenario.extras["seed"]))
    if not os.path.exists(path):
        return None
    try:
        record = read_json(path)["records"][design]
        if record.get("status") == "error":
            return None
        return decode_solution(record["solution"], scenario, design)
    except (ValueError, KeyError, TypeError):
        return None


def _composed_solve(scenario: Scenario, method: str, warm_start: Any = None,
                    options: Any = None, *, sources: dict[str, str]) -> Solution:
    """Solve of a composed design (:data:`COMPOSED`) on one draw from the stored solutions of
    its source designs in their point folders (``sources``: design -> folder)."""
    if method != "joint-hybrid":
        return solve_method(scenario, method, options=options)
    given = {}
    for design, folder in sources.items():
        sol = _stored_solution(folder, design, scenario)
        if sol is not None:
            given[design] = sol
    return solve_joint_hybrid(scenario, get_method(method).options(options), designs=given)


def _energy(draw: dict, design: str) -> tuple[float, str]:
    rec = draw["records"][design]
    feasible = bool(rec.get("feasible"))
    energy = float(rec["energy"]) if feasible and rec.get("energy") is not None else math.nan
    return energy, str(rec.get("status"))


def _nearest(grid: Sequence[float], value: float) -> float:
    return min(grid, key=lambda x: (abs(x - value), x))


def duplex_study(seeds: Sequence[int], out_dir: str | os.PathLike, *,
                 designs: Sequence[str] = DEFAULT_DESIGNS, baseline: str = BASELINE,
                 betas: Sequence[float] = DEFAULT_BETAS,
                 kappas: Sequence[float] = DEFAULT_KAPPAS,
                 harvesters: Sequence[str] = tuple(HARVESTERS),
                 overrides: dict | None = None, starts: dict[str, int] | None = None,
                 workers: int | None = None, parallel: bool = True,
                 executor: Executor | None = None, progress: bool = True,
                 write: bool = True) -> DuplexStudy:
    """Run the duplex study (module docstring).

    Parameters
    ----------
    seeds : sequence of int
        Monte-Carlo draws (distinct).
    out_dir : str or PathLike
        Folder of the study: one resumable Monte-Carlo folder per design and point, and the
        tables (:meth:`DuplexStudy.save`).
    designs : sequence of str
        Names of :data:`casadi_uav.METHODS` compared (at least two, none repeated, the
        baseline among them).
    baseline : str
        The design the others are compared with.
    betas : sequence of float
        Receiver distortions beta (dimensionless, distinct; sorted before use).
    kappas : sequence of float
        Transmit distortions kappa (dimensionless, distinct).
    harvesters : sequence of str
        Keys of :data:`HARVESTERS` (distinct).
    overrides : dict, optional
        Further fields of :meth:`Scenario.generate` (e.g. ``{"N": 4}``), not beta, kappa or
        the harvester (the study's axes).
    starts : dict, optional
        Starts per harvester (default :data:`STUDY_STARTS`) for the designs with multi-start.
    workers, parallel
        As in :func:`casadi_uav.montecarlo.monte_carlo`.
    executor : casadi_uav.executors.Executor, optional
        Run every point on it (not closed here); replaces ``workers`` and ``parallel``.
    progress : bool
        Progress bars on stderr.
    write : bool
        Write the tables into ``out_dir`` (:meth:`DuplexStudy.save`); the Monte-Carlo folders
        of the points are written in any case (they make the study resumable).

    Returns
    -------
    DuplexStudy

    Raises
    ------
    ValueError
        Bad input, found before any solving: an unknown or repeated design, harvester, beta
        or kappa, an invalid scenario at some point, a design that cannot take a harvester.
    casadi_uav.montecarlo.StudyInterrupted
        Ctrl-C; ``kept`` lists the finished draws of every point as ``(point, seed)``.
    """
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError("seeds must name at least one draw, each once")
    designs = check_methods(designs)
    if len(designs) < 2 or baseline not in designs:
        raise ValueError(f"designs must name at least two methods, the baseline {baseline!r} "
                         f"among them; got {list(designs)}")
    betas = sorted(_distinct("betas", betas))
    kappas = _distinct("kappas", kappas)
    harvesters = list(harvesters)
    unknown = [h for h in harvesters if h not in HARVESTERS]
    if unknown or not harvesters or len(set(harvesters)) != len(harvesters):
        raise ValueError(f"harvesters must name each of {list(HARVESTERS)} at most once, "
                         f"got {harvesters}")
    overrides = dict(overrides or {})
    axes = [k for k in _AXES if k in overrides]
    if axes:
        raise ValueError(f"overrides must not set {', '.join(axes)}: the study's axes")
    starts = {**STUDY_STARTS, **(starts or {})}
    for harvester in harvesters:
        for kappa in kappas:
            for beta in betas:
                sc = Scenario.generate(seeds[0], **overrides, beta=beta, kappa=kappa,
                                       harvester=HARVESTERS[harvester])
                check_methods_accept(designs, sc)

    points: list[tuple[str, float, float | None, str]] = []
    for harvester in harvesters:
        for kappa in kappas:
            for design in designs:
                grid = [None] if design in BETA_FREE else betas
                points += [(harvester, kappa, beta, design) for beta in grid]

    config = {"seeds": seeds, "designs": list(designs), "baseline": baseline, "betas": betas,
              "kappas": kappas, "harvesters": harvesters, "overrides": overrides,
              "starts": {h: starts[h] for h in harvesters}}
    folder = os.fspath(out_dir)

    def point_study(point) -> dict[str, Any]:
        return _point_spec(config, folder, point)

    example_at = (harvesters[0], _nearest(kappas, PAPER_DEFAULTS["kappa"]),
                  _nearest(betas, PAPER_DEFAULTS["beta"]))
    results: dict[tuple, MonteCarloResult] = {}
    own = executor is None
    runner = open_executor(parallel=parallel, workers=workers) if own else executor
    try:
        for point in points:
            try:
                results[point] = monte_carlo(**point_study(point), executor=runner,
                                             progress=progress)
            except StudyInterrupted as exc:
                with HeldSignals(deliver=False):  # counting the kept draws: a second
                    kept = _kept(points, results, point, exc, point_study)  # signal waits
                raise StudyInterrupted(kept, os.fspath(out_dir), exc.original) from None
    finally:
        if own:
            runner.close()

    def draw_of(harvester, kappa, beta, design) -> dict[int, dict]:
        point = (harvester, kappa, None if design in BETA_FREE else beta, design)
        return {d["seed"]: d for d in results[point].draws}

    rows, summary, thresholds = [], [], []
    others = [d for d in designs if d != baseline]
    medians: dict[tuple, list[float]] = {}
    for harvester in harvesters:
        for kappa in kappas:
            for beta in betas:
                by_design = {d: draw_of(harvester, kappa, beta, d) for d in designs}
                ratios: dict[str, list[float]] = {d: [] for d in others}
                served = dict.fromkeys(designs, 0)
                for seed in seeds:
                    row: dict[str, Any] = {"harvester": harvester, "kappa": kappa,
                                           "beta": beta, "seed": seed}
                    energy = {}
                    for d in designs:
                        energy[d], row[f"status_{d}"] = _energy(by_design[d][seed], d)
                        row[f"energy_{d}"] = energy[d]
                        served[d] += math.isfinite(energy[d])
                    for d in others:
                        both = math.isfinite(energy[d]) and math.isfinite(energy[baseline])
                        ratio = energy[d] / energy[baseline] if both else math.nan
                        row[f"ratio_{d}"] = ratio
                        if both:
                            ratios[d].append(ratio)
                    rows.append(row)
                for d in others:
                    r = np.array(ratios[d], float)
                    stats = dict.fromkeys(("ratio_median", "ratio_q1", "ratio_q3",
                                           "ratio_min", "ratio_max"), math.nan)
                    if r.size:
                        q = np.percentile(r, [0, 25, 50, 75, 100])
                        stats.update(ratio_min=float(q[0]), ratio_q1=float(q[1]),
                                     ratio_median=float(q[2]), ratio_q3=float(q[3]),
                                     ratio_max=float(q[4]))
                    medians.setdefault((harvester, kappa, d), []).append(
                        stats["ratio_median"])
                    summary.append({"harvester": harvester, "kappa": kappa, "beta": beta,
                                    "design": d, "baseline": baseline, "n_draws": len(seeds),
                                    "n_design": int(served[d]),
                                    "n_baseline": int(served[baseline]),
                                    "n_both": int(r.size), **stats,
                                    "pays": int(np.sum(r < 1.0))})
            for d in others:
                thresholds.append({"harvester": harvester, "kappa": kappa, "design": d,
                                   "baseline": baseline,
                                   **pays_threshold(betas, medians[(harvester, kappa, d)])})
    harvester, kappa, beta = example_at
    study = DuplexStudy(rows=rows, summary=summary, thresholds=thresholds, config=config,
                        folder=folder)
    example = {"seed": seeds[0], "harvester": harvester, "kappa": kappa, "beta": beta,
               "solutions": study.solutions_at(seeds[0], harvester, kappa, beta)}
    study.example = example
    if write:
        study.save(out_dir)
    return study


def _kept(points: list, results: dict, stopped: tuple, exc: StudyInterrupted, point_study
          ) -> list[tuple[str, int]]:
    """The finished draws of every point of an interrupted study, as (point, seed)."""
    kept = []
    for point in points:
        name = _point_name(*point)
        if point in results:
            kept += [(name, d["seed"]) for d in results[point].draws if not has_errors(d)]
        elif point == stopped:
            kept += [(name, seed) for seed in exc.kept]
        else:  # not reached in this run: what earlier runs left (by file name)
            spec = point_study(point)
            if os.path.isdir(spec["out_dir"]):
                plan = StudyPlan.create(spec["seeds"], spec["methods"], spec["overrides"],
                                        spec["options"])
                store = DrawStore(spec["out_dir"], plan.config)
                kept += [(name, seed) for seed in store.finished_seeds(spec["seeds"])]
    return kept
