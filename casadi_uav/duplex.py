"""Where full duplex pays: the energy ratio E_FD / E_HD over Monte-Carlo draws.

The paper's full-duplex UAV (method ``joint``) against the half-duplex baseline
(``joint-hd``, docs/formulation.md, section 7.1), as the receiver distortion beta (the quality
of the self-interference suppression, (3)) and the transmit distortion kappa (4) vary, for
both harvesters (section 7.2). Every point is a Monte-Carlo study of
:func:`casadi_uav.sweep.monte_carlo` (parallel, resumable: one folder per point under
``out_dir``), on draws ``Scenario.generate(seed, beta=..., kappa=..., harvester=...)`` at
paper size unless overridden.

The half-duplex design has no self-interference: beta does not enter its model at all, so it
is solved once per (harvester, kappa) and compared with the full-duplex result at every beta
(tested: its energy is the same for any beta, bit for bit).

Energies are compared only on draws that both designs serve (a feasible result); the study
also reports, per point, how many draws each design serves at all. A ratio below 1 means
full duplex needs less energy ("pays").
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .io import ResultSet, read_json, write_csv, write_json
from .scenario import BOSHKOVSKA_LOGISTIC
from .sweep import monte_carlo

__all__ = ["DEFAULT_BETAS", "DEFAULT_KAPPAS", "HARVESTERS", "STUDY_STARTS", "DuplexStudy",
           "duplex_study", "pays_threshold", "QUICK"]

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
#: Quick mode (tests, ``--quick``): few draws, three beta values, one kappa, N = 4.
QUICK = {"seeds": (0, 1), "betas": (1e-5, 1e-3, 1e-1), "kappas": (0.005,),
         "overrides": {"N": 4}}


@dataclass
class DuplexStudy:
    """Result of :func:`duplex_study`.

    Attributes
    ----------
    rows : list of dict
        One per (harvester, kappa, beta, seed): ``energy_fd``, ``energy_hd`` (J, NaN when not
        feasible), ``status_fd``, ``status_hd``, ``ratio`` (E_FD / E_HD, NaN unless both are
        feasible).
    summary : list of dict
        One per (harvester, kappa, beta): ``n_draws``, ``n_fd`` and ``n_hd`` (draws each
        design serves), ``n_both``, and over the draws both serve: ``ratio_median``,
        ``ratio_q1``, ``ratio_q3``, ``ratio_min``, ``ratio_max``, ``fd_pays`` (draws with
        ratio < 1).
    thresholds : list of dict
        One per (harvester, kappa): ``beta_pays``, the largest beta of the grid below which
        the median ratio stays < 1 at every grid point (None if full duplex never pays, or
        pays everywhere: then ``pays_everywhere``), and ``beta_cross``, the beta where the
        median ratio crosses 1 (log-linear interpolation between grid points; None if no
        crossing).
    config : dict
        Seeds, betas, kappas, harvesters, overrides, starts.
    """

    rows: list[dict]
    summary: list[dict]
    thresholds: list[dict]
    config: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object written to ``duplex.json``."""
        return {"config": self.config, "rows": self.rows, "summary": self.summary,
                "thresholds": self.thresholds}

    @classmethod
    def from_dict(cls, obj: dict) -> DuplexStudy:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(obj, dict) or "summary" not in obj:
            raise ValueError("a duplex study must be a JSON object with field 'summary'")
        return cls(rows=list(obj.get("rows", [])), summary=list(obj["summary"]),
                   thresholds=list(obj.get("thresholds", [])),
                   config=dict(obj.get("config", {})))

    def save(self, folder: str | os.PathLike, *, into: ResultSet | None = None) -> list[str]:
        """Write ``duplex.json``, ``duplex_summary.csv`` and ``duplex_draws.csv``, all or
        none (with ``into``, staged in that result set)."""
        folder = os.fspath(folder)
        if into is None:
            with ResultSet(folder) as files:
                return self.save(folder, into=files)
        paths = [os.path.join(folder, name) for name in
                 ("duplex.json", "duplex_summary.csv", "duplex_draws.csv")]
        write_json(paths[0], self.to_dict(), into=into)
        write_csv(paths[1], self.summary, into=into)
        write_csv(paths[2], self.rows, into=into)
        return paths

    @classmethod
    def load(cls, path: str | os.PathLike) -> DuplexStudy:
        """Read a ``duplex.json`` written by :meth:`save`."""
        return cls.from_dict(read_json(path))


def _record(draw: dict, method: str) -> tuple[float, str]:
    rec = draw["records"][method]
    feasible = bool(rec.get("feasible"))
    energy = float(rec["energy"]) if feasible and rec.get("energy") is not None else math.nan
    return energy, str(rec.get("status"))


def _point_name(harvester: str, kappa: float, beta: float | None) -> str:
    tail = "hd" if beta is None else f"beta{beta:.3g}"
    return f"{harvester}_kappa{kappa:.3g}_{tail}"


def pays_threshold(betas: Sequence[float], medians: Sequence[float]) -> dict[str, Any]:
    """Where full duplex starts to pay on a grid of beta values.

    Parameters
    ----------
    betas : sequence of float
        Increasing receiver distortions beta.
    medians : sequence of float
        Median E_FD / E_HD at each beta (NaN: no draw served by both).

    Returns
    -------
    dict
        ``beta_pays`` (largest grid beta with median < 1 at it and every smaller grid beta;
        None if the smallest already has median >= 1), ``pays_everywhere`` (median < 1 at
        every grid point) and ``beta_cross`` (log-linear interpolation of the first crossing
        of 1, None if none).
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
            x0, x1 = math.log10(b[i]), math.log10(b[i + 1])
            t = (1.0 - m[i]) / (m[i + 1] - m[i])
            out["beta_cross"] = float(10 ** (x0 + t * (x1 - x0)))
            break
    return out


def duplex_study(seeds: Sequence[int], out_dir: str | os.PathLike, *,
                 betas: Sequence[float] = DEFAULT_BETAS,
                 kappas: Sequence[float] = DEFAULT_KAPPAS,
                 harvesters: Sequence[str] = tuple(HARVESTERS),
                 overrides: dict | None = None, starts: dict[str, int] | None = None,
                 workers: int | None = None, parallel: bool = True,
                 progress: bool = True, write: bool = True) -> DuplexStudy:
    """Run the full-duplex vs half-duplex study (module docstring).

    Parameters
    ----------
    seeds : sequence of int
        Monte-Carlo draws.
    out_dir : str or PathLike
        Folder of the study: one resumable Monte-Carlo folder per point, and the tables
        (:meth:`DuplexStudy.save`).
    betas : sequence of float
        Receiver distortions beta (dimensionless).
    kappas : sequence of float
        Transmit distortions kappa (dimensionless).
    harvesters : sequence of str
        Keys of :data:`HARVESTERS`.
    overrides : dict, optional
        Further fields of :meth:`Scenario.generate` (e.g. ``{"N": 4}``).
    starts : dict, optional
        Starts per harvester (default :data:`STUDY_STARTS`).
    workers, parallel, progress
        As in :func:`casadi_uav.sweep.monte_carlo`.
    write : bool
        Write the tables into ``out_dir`` (:meth:`DuplexStudy.save`); the Monte-Carlo folders
        of the points are written in any case (they make the study resumable).

    Returns
    -------
    DuplexStudy
    """
    seeds = [int(s) for s in seeds]
    betas = sorted(float(b) for b in betas)
    kappas = [float(k) for k in kappas]
    unknown = [h for h in harvesters if h not in HARVESTERS]
    if unknown:
        raise ValueError(f"unknown harvester(s) {unknown}; use {list(HARVESTERS)}")
    if not seeds or not betas or not kappas or not harvesters:
        raise ValueError("seeds, betas, kappas and harvesters must each name at least one")
    starts = {**STUDY_STARTS, **(starts or {})}
    overrides = dict(overrides or {})
    out = os.fspath(out_dir)
    common = {"workers": workers, "parallel": parallel, "progress": progress}
    rows, summary, thresholds = [], [], []
    for harvester in harvesters:
        model = HARVESTERS[harvester]
        options = {"starts": starts[harvester]}
        for kappa in kappas:
            base = {**overrides, "kappa": kappa, "harvester": model}
            hd = monte_carlo(seeds, os.path.join(out, _point_name(harvester, kappa, None)),
                             methods=["joint-hd"], overrides=base,
                             options={"joint-hd": options}, **common)
            hd_by_seed = {d["seed"]: _record(d, "joint-hd") for d in hd.draws}
            medians = []
            for beta in betas:
                fd = monte_carlo(seeds, os.path.join(out, _point_name(harvester, kappa, beta)),
                                 methods=["joint"], overrides={**base, "beta": beta},
                                 options={"joint": options}, **common)
                ratios = []
                n_fd = n_hd = 0
                for draw in fd.draws:
                    e_fd, s_fd = _record(draw, "joint")
                    e_hd, s_hd = hd_by_seed[draw["seed"]]
                    n_fd += math.isfinite(e_fd)
                    n_hd += math.isfinite(e_hd)
                    ratio = e_fd / e_hd if math.isfinite(e_fd) and math.isfinite(e_hd) \
                        else math.nan
                    if math.isfinite(ratio):
                        ratios.append(ratio)
                    rows.append({"harvester": harvester, "kappa": kappa, "beta": beta,
                                 "seed": draw["seed"], "energy_fd": e_fd, "status_fd": s_fd,
                                 "energy_hd": e_hd, "status_hd": s_hd, "ratio": ratio})
                r = np.array(ratios, float)
                stats = dict.fromkeys(("ratio_median", "ratio_q1", "ratio_q3", "ratio_min",
                                       "ratio_max"), math.nan)
                if r.size:
                    q = np.percentile(r, [0, 25, 50, 75, 100])
                    stats.update(ratio_min=float(q[0]), ratio_q1=float(q[1]),
                                 ratio_median=float(q[2]), ratio_q3=float(q[3]),
                                 ratio_max=float(q[4]))
                medians.append(stats["ratio_median"])
                summary.append({"harvester": harvester, "kappa": kappa, "beta": beta,
                                "n_draws": len(fd.draws), "n_fd": int(n_fd),
                                "n_hd": int(n_hd), "n_both": int(r.size), **stats,
                                "fd_pays": int(np.sum(r < 1.0))})
            thresholds.append({"harvester": harvester, "kappa": kappa,
                               **pays_threshold(betas, medians)})
    config = {"seeds": seeds, "betas": betas, "kappas": kappas, "harvesters": list(harvesters),
              "overrides": overrides, "starts": {h: starts[h] for h in harvesters}}
    study = DuplexStudy(rows=rows, summary=summary, thresholds=thresholds, config=config)
    if write:
        study.save(out)
    return study
