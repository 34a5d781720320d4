"""Figures (matplotlib's object-oriented API, no pyplot): the only module that draws.

* :func:`plot_trajectories`     Fig. 1: horizontal-plane trajectories of the methods;
* :func:`plot_energy_vs_t`      Fig. 2: energy versus moving time t, benchmark crossing marked;
* :func:`plot_convergence`      Fig. 3: SCA energy versus complete outer iteration;
* :func:`plot_energy_breakdown` propulsion (12) versus WPT (13) energy per method;
* :func:`plot_slots`            per-slot trace X[n], P_k[n] and stored energy (14b);
* :func:`plot_monte_carlo`      energy and solve-time spread per method over random draws;
* :func:`plot_pairwise`         energy of one method against another, draw by draw;
* :func:`plot_duplex_ratio`     E_FD / E_HD against beta, per harvester and kappa;
* :func:`plot_duplex_slots`     per-slot charts of a full- and a half-duplex solution.

Every function writes a PNG and a PDF (``path`` with or without a ``.png``/``.pdf`` suffix)
and returns their paths. With ``into=`` a :class:`casadi_uav.io.ResultSet` both files are
staged in that set and written together with its other files (a command's tables and
solutions), all or nothing; without it the two files form a set of their own (atomic,
fsynced, mode from the user's umask like the JSON and CSV results). :func:`render_figure`
gives the bytes of each format. Figures
are :class:`matplotlib.figure.Figure` objects drawn without pyplot, so importing this module
never touches the matplotlib backend. Labels, colours and markers come from
:data:`casadi_uav.METHODS`. Energies are J, powers W, positions m, times s.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure

from .io import FIGURE_FORMATS, ResultSet, read_csv, read_json
from .methods import METHODS
from .model import full_trajectory
from .records import outer_loop_energies
from .scenario import Scenario
from .solution import Solution
from .sweep import crossing_points

__all__ = [
    "render_figure",
    "save_figure",
    "plot_trajectories",
    "plot_energy_vs_t",
    "plot_convergence",
    "plot_energy_breakdown",
    "plot_slots",
    "plot_monte_carlo",
    "plot_pairwise",
    "plot_joint_vs_sca",
    "plot_duplex_ratio",
    "plot_duplex_slots",
]

#: Points closer than this are drawn as one numbered hover point, m.
_SAME_POINT_TOL = 1e-3
#: Resolution of the PNG files, dots per inch.
FIGURE_DPI = 150


def _label(name: str) -> str:
    return METHODS[name].label if name in METHODS else name


def _short(name: str) -> str:
    return METHODS[name].short_label if name in METHODS else name


def _color(name: str, index: int) -> str:
    return METHODS[name].color if name in METHODS else f"C{index % 10}"


def _marker(name: str) -> str:
    return METHODS[name].marker if name in METHODS else "o"


def _subplots(nrows: int = 1, ncols: int = 1, **kwargs: Any):
    """A new Figure and its axes (no pyplot, no global state)."""
    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def render_figure(fig: Figure, formats: Sequence[str] = FIGURE_FORMATS) -> dict[str, bytes]:
    """The bytes of ``fig`` in each format, as :func:`save_figure` writes them.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    formats : sequence of str
        matplotlib format names (default PNG and PDF).

    Returns
    -------
    dict of str to bytes
        Format -> file content. The PDF has no creation date, so the same figure gives the
        same bytes.
    """
    out = {}
    for fmt in formats:
        buffer = io.BytesIO()
        fig.savefig(buffer, format=fmt, dpi=FIGURE_DPI, bbox_inches="tight",
                    metadata={"CreationDate": None} if fmt == "pdf" else None)
        out[fmt] = buffer.getvalue()
    return out


def save_figure(fig: Figure, path: str | os.PathLike, *, into: ResultSet | None = None
                ) -> list[str]:
    """Write ``fig`` as PNG and PDF next to each other, both or neither.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or PathLike
        ``base``, ``base.png`` or ``base.pdf``: writes ``base.png`` and ``base.pdf``.
    into : ResultSet, optional
        Stage both files in this result set (``path`` inside its folder); they are written
        with the rest of the set. Without it, the two files form a set of their own in the
        folder of ``path``.

    Returns
    -------
    list of str
        The two paths (PNG first).
    """
    path = os.fspath(path)
    base, ext = os.path.splitext(path)
    if ext.lower() not in (".png", ".pdf"):
        base = path
    if into is None:
        with ResultSet(os.path.dirname(os.path.abspath(base))) as files:
            return save_figure(fig, base, into=files)
    return [into.add(f"{base}.{fmt}", data) for fmt, data in render_figure(fig).items()]


# --------------------------------------------------------------------------- Fig. 1
def _group_points(points: np.ndarray) -> list[tuple[np.ndarray, list[int]]]:
    """Group hover points that coincide (within _SAME_POINT_TOL); slot numbers from 1."""
    groups: list[tuple[np.ndarray, list[int]]] = []
    for n, p in enumerate(points, start=1):
        for centre, members in groups:
            if np.linalg.norm(p - centre) < _SAME_POINT_TOL:
                members.append(n)
                break
        else:
            groups.append((p, [n]))
    return groups


def _slot_text(members: list[int]) -> str:
    if len(members) > 2 and members == list(range(members[0], members[-1] + 1)):
        return f"{members[0]}-{members[-1]}"
    return ",".join(str(m) for m in members)


def plot_trajectories(scenario: Scenario, solutions: Mapping[str, Solution],
                      path: str | os.PathLike, *, title: str | None = None,
                      into: ResultSet | None = None) -> list[str]:
    """Fig. 1: trajectories of the methods projected on the horizontal plane.

    Draws q_ui -> q[1] -> ... -> q[N] -> q_uf of each solution (14c), the numbered hover
    points (slot n = 1..N; coinciding points share one label, e.g. "1-8"), the devices and the
    start / end points.

    Parameters
    ----------
    scenario : Scenario
        Gives devices, start and end.
    solutions : mapping of str to Solution
        Method name -> solution (any methods of :data:`casadi_uav.METHODS`).
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    fig, ax = _subplots(figsize=(6.4, 5.6))
    offsets = [(6, 6), (6, -12), (-14, 6), (-14, -12), (8, 0)]
    for i, (name, sol) in enumerate(solutions.items()):
        color = _color(name, i)
        full = full_trajectory(scenario, sol.q)
        status = "" if sol.ok else f" [{sol.status}]"
        ax.plot(full[:, 0], full[:, 1], "-", color=color, lw=1.6, alpha=0.85,
                label=f"{_label(name)}: {sol.energy:.4g} J{status}")
        ax.plot(sol.q[:, 0], sol.q[:, 1], _marker(name), color=color, ms=6,
                mec="black", mew=0.5)
        dx, dy = offsets[i % len(offsets)]
        for centre, members in _group_points(sol.q):
            ax.annotate(_slot_text(members), centre, textcoords="offset points",
                        xytext=(dx, dy), fontsize=7, color=color)
    ax.scatter(scenario.devices[:, 0], scenario.devices[:, 1], marker="*", s=180,
               color="black", zorder=5, label="IoT devices")
    for k, dev in enumerate(scenario.devices, start=1):
        ax.annotate(f"D{k}", dev, textcoords="offset points", xytext=(7, -3), fontsize=9)
    ax.plot(*scenario.q_start, "P", color="purple", ms=11, zorder=6, label="start $q_{ui}$")
    ax.plot(*scenario.q_end, "X", color="purple", ms=11, zorder=6, label="end $q_{uf}$")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best", framealpha=0.85)
    ax.set_title(title or f"UAV trajectories (N = {scenario.N}, t = {scenario.t_move:g} s; "
                          "numbers: hover slot)", fontsize=10)
    return save_figure(fig, path, into=into)


# --------------------------------------------------------------------------- Fig. 2
def _sweep_rows(table: Any) -> list[dict]:
    """Rows of a sweep table given as SweepResult, list of dicts, or a .csv/.json path."""
    if hasattr(table, "rows"):
        return list(table.rows)
    if isinstance(table, (str, os.PathLike)):
        p = os.fspath(table)
        if p.endswith(".csv"):
            return read_csv(p)
        obj = read_json(p)
        return list(obj["rows"]) if isinstance(obj, dict) else list(obj)
    return list(table)


def _truthy(value: Any) -> bool:
    return value is True or value in ("True", "true", 1)


def _curves(rows: Sequence[dict]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    curves: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        energy = r.get("energy")
        ok = _truthy(r.get("feasible")) and energy is not None
        curves.setdefault(r.get("method"), []).append(
            (float(r["t_move"]), float(energy) if ok else math.nan))
    return {s: (np.array([p[0] for p in sorted(v)]), np.array([p[1] for p in sorted(v)]))
            for s, v in curves.items()}


def plot_energy_vs_t(sweep_table: Any, path: str | os.PathLike, *,
                     title: str | None = None,
                     into: ResultSet | None = None) -> list[str]:
    """Fig. 2: total UAV energy (14) versus moving time t for each method.

    Infeasible / failed points are left out of the curves (marked with a grey x at the
    bottom). Where benchmark 1 and benchmark 2 cross, the crossing t (linear interpolation,
    :func:`casadi_uav.sweep.crossing_points`) is marked and annotated.

    Parameters
    ----------
    sweep_table : SweepResult, list of dict, or path of sweep.csv / sweep.json
        Rows with ``method, t_move (s), energy (J), feasible``.
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    curves = _curves(_sweep_rows(sweep_table))
    fig, ax = _subplots(figsize=(6.4, 4.6))
    all_e = np.concatenate([e for _, e in curves.values()]) if curves else np.array([])
    finite = all_e[np.isfinite(all_e)]
    bottom = float(finite.min()) if finite.size else 0.0
    for i, (method, (t, e)) in enumerate(curves.items()):
        color = _color(method, i)
        ax.plot(t, e, "-", marker=_marker(method), color=color, ms=5,
                label=_label(method))
        bad = ~np.isfinite(e)
        if bad.any():
            ax.plot(t[bad], np.full(bad.sum(), bottom), "x", color=color, ms=8, mew=2)
    if "benchmark1" in curves and "benchmark2" in curves:
        t1, e1 = curves["benchmark1"]
        t2, e2 = curves["benchmark2"]
        common = np.intersect1d(t1, t2)
        a = e1[np.isin(t1, common)]
        b = e2[np.isin(t2, common)]
        for tc in crossing_points(common, a, b):
            ec = float(np.interp(tc, common, a))
            ax.axvline(tc, color="grey", ls="--", lw=1)
            ax.annotate(f"benchmarks cross\nt = {tc:.2f} s", (tc, ec),
                        textcoords="offset points", xytext=(10, 25), fontsize=8,
                        arrowprops={"arrowstyle": "->", "color": "grey"})
    if finite.size and finite.max() > 4 * max(finite.min(), 1e-12):
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.set_xlabel("moving time t (s)")
    ax.set_ylabel("total UAV energy (J)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    any_bad = any((~np.isfinite(e)).any() for _, e in curves.values())
    ax.set_title(title or ("Energy vs moving time" + (" (x: no feasible point)" if any_bad
                                                      else "")), fontsize=10)
    return save_figure(fig, path, into=into)


# --------------------------------------------------------------------------- Fig. 3
def plot_convergence(histories: Mapping[float, Any], joint_energies: Mapping[float, float] | None,
                     path: str | os.PathLike, *, title: str | None = None,
                     into: ResultSet | None = None) -> list[str]:
    """Fig. 3: SCA energy after each complete outer loop, for several moving times t.

    Parameters
    ----------
    histories : mapping of float to list
        t (s) -> either the energies after each complete outer loop (J) or the raw
        ``Solution.info["history"]`` (list of dicts; reduced by
        :func:`casadi_uav.records.outer_loop_energies`).
    joint_energies : mapping of float to float, optional
        t (s) -> joint NLP energy (J), drawn as dashed reference lines of the same colour;
        when given, a second panel shows the SCA excess over it, %.
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    joint_energies = {float(t): float(e) for t, e in (joint_energies or {}).items()}
    with_ref = any(math.isfinite(e) for e in joint_energies.values())
    fig, axes = _subplots(1, 2 if with_ref else 1, figsize=(11 if with_ref else 6.4, 4.4),
                             squeeze=False)
    ax, gap_ax = axes[0][0], (axes[0][1] if with_ref else None)
    for i, t in enumerate(sorted(histories, key=float)):
        values = list(histories[t])
        if values and isinstance(values[0], dict):
            values = outer_loop_energies(values)
        color = f"C{i % 10}"
        it = np.arange(1, len(values) + 1)
        ax.plot(it, values, "-o", color=color, ms=4, label=f"SCA, t = {float(t):g} s")
        ref = joint_energies.get(float(t))
        if ref is not None and math.isfinite(ref):
            ax.axhline(ref, color=color, ls="--", lw=1)
            gap_ax.plot(it, 100.0 * (np.asarray(values, float) - ref) / ref, "-o",
                        color=color, ms=4, label=f"t = {float(t):g} s")
    ax.set_xlabel("complete outer iteration of SCA")
    ax.set_ylabel("total UAV energy (J)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title or ("SCA convergence (dashed: joint NLP at the same t)" if with_ref
                           else "SCA convergence"), fontsize=10)
    if gap_ax is not None:
        gap_ax.axhline(0.0, color="black", lw=0.8)
        gap_ax.set_xlabel("complete outer iteration of SCA")
        gap_ax.set_ylabel("SCA energy above joint NLP (%)")
        gap_ax.xaxis.get_major_locator().set_params(integer=True)
        gap_ax.grid(True, alpha=0.3)
        gap_ax.legend(fontsize=7)
        gap_ax.set_title("excess over the joint NLP optimum", fontsize=10)
    return save_figure(fig, path, into=into)


# --------------------------------------------------------------------------- breakdown
def plot_energy_breakdown(solutions: Mapping[str, Solution], path: str | os.PathLike, *,
                          title: str | None = None,
                          into: ResultSet | None = None) -> list[str]:
    """Stacked bars of propulsion energy (12) and WPT energy (13) per method.

    Parameters
    ----------
    solutions : mapping of str to Solution
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    names = list(solutions)
    prop = np.array([solutions[n].report.propulsion_energy for n in names])
    wpt = np.array([solutions[n].report.wpt_energy for n in names])
    fig, ax = _subplots(figsize=(max(4.5, 1.4 * len(names) + 1.5), 4.4))
    x = np.arange(len(names))
    ax.bar(x, prop, color="tab:gray", label="propulsion (12)")
    ax.bar(x, wpt, bottom=prop, color="gold", edgecolor="black", lw=0.4, label="WPT (13)")
    for i, n in enumerate(names):
        sol = solutions[n]
        text = f"{prop[i] + wpt[i]:.3g} J" + ("" if sol.ok else f"\n{sol.status}")
        ax.annotate(text, (x[i], prop[i] + wpt[i]), textcoords="offset points",
                    xytext=(0, 3), ha="center", fontsize=8)
    ax.set_xticks(x, [_label(n).replace(" (", "\n(") for n in names], fontsize=8)
    ax.set_ylabel("energy (J)")
    ax.set_ylim(0, 1.18 * float(np.max(prop + wpt)) if len(names) else 1)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_title(title or "Energy breakdown per method", fontsize=10)
    return save_figure(fig, path, into=into)


# --------------------------------------------------------------------------- per slot
def plot_slots(solution: Solution, path: str | os.PathLike, *,
               title: str | None = None,
               into: ResultSet | None = None) -> list[str]:
    """Per-slot chart: charging (trace X[n]), uploads (P_k[n]) and stored energy (14b).

    Parameters
    ----------
    solution : Solution
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    sc = solution.scenario
    r = solution.report
    slots = np.arange(1, sc.N + 1)
    trace_x = np.real(np.einsum("nii->n", solution.X))
    fig, axes = _subplots(3, 1, figsize=(6.4, 7.2), sharex=True)
    axes[0].bar(slots, trace_x, color="gold", edgecolor="black", lw=0.5)
    cap = sc.p_max / (1 + sc.kappa)
    peak = float(np.max(trace_x)) if trace_x.size else 0.0
    if peak >= 0.5 * cap:  # show the cap (14d) only when the beam comes near it
        axes[0].axhline(cap, color="grey", ls=":", lw=1, label="$P_{max}/(1+\\kappa)$")
        axes[0].legend(fontsize=7, loc="upper right")
    else:  # scale to the data, so small beams stay visible
        axes[0].set_ylim(0.0, 1.15 * peak if peak > 0 else 1.0)
        axes[0].text(0.99, 0.95, f"$P_{{max}}/(1+\\kappa)$ = {cap:.3g} W (off scale)",
                     transform=axes[0].transAxes, ha="right", va="top", fontsize=7,
                     color="grey")
    axes[0].set_ylabel("trace X[n] (W)")
    width = 0.8 / sc.K
    for k in range(sc.K):
        axes[1].bar(slots - 0.4 + (k + 0.5) * width, solution.P[:, k], width=width,
                    color=f"C{k}", label=f"device {k + 1}")
    axes[1].set_ylabel("upload power $P_k[n]$ (W)")
    axes[1].legend(fontsize=7, ncol=min(sc.K, 4), loc="best")
    for k in range(sc.K):
        axes[2].plot(slots, r.stored_energy[:, k], "-o", color=f"C{k}", ms=4,
                     label=f"device {k + 1}")
    axes[2].axhline(0.0, color="black", lw=0.6)
    axes[2].set_ylabel("stored energy (J)")
    axes[2].set_xlabel("hover slot n")
    axes[2].set_xticks(slots)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or f"{_label(solution.method)}: E = {solution.energy:.4g} J, "
                          f"{solution.status}", fontsize=10)
    return save_figure(fig, path, into=into)


# --------------------------------------------------------------------------- Monte Carlo
def _draw_values(draws: Sequence[dict], method: str, key: str) -> np.ndarray:
    vals = [float(d["records"][method][key]) for d in draws
            if method in d["records"] and d["records"][method]["feasible"]]
    return np.array(vals, float)


def plot_monte_carlo(draws: Sequence[dict], path: str | os.PathLike, *,
                     methods: Sequence[str] | None = None,
                     title: str | None = None,
                     into: ResultSet | None = None) -> list[str]:
    """Box plots over Monte-Carlo draws: energy (J) and solve time (s) of each method.

    Only feasible results enter the boxes; the tick labels give the number of feasible
    draws and the win rate (win = lowest feasible energy on the draw).

    Parameters
    ----------
    draws : list of dict
        Results of :func:`casadi_uav.montecarlo.run_draw` (``MonteCarloResult.draws``).
    path : str or PathLike
        Output path (PNG + PDF).
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).
    methods : sequence of str, optional
        Order of the boxes (default: order of the first draw).
    title : str, optional

    Returns
    -------
    list of str
        Paths written.
    """
    if methods is None:
        methods = list(draws[0]["records"]) if draws else []
    n = len(draws)
    fig, axes = _subplots(1, 2, figsize=(11, 4.4))
    labels = []
    for s in methods:
        wins = sum(1 for d in draws if d.get("winner") == s)
        feas = len(_draw_values(draws, s, "energy"))
        labels.append(f"{_short(s)}\nfeasible {feas}/{n}\nwins {wins}/{n}")
    for ax, key, unit in ((axes[0], "energy", "total UAV energy (J)"),
                          (axes[1], "solve_time", "solve time (s)")):
        data = [_draw_values(draws, s, key) for s in methods]
        pos = [i for i, v in enumerate(data) if v.size]
        if pos:
            box = ax.boxplot([data[i] for i in pos], positions=pos, widths=0.6,
                             patch_artist=True, showmeans=True)
            for patch, i in zip(box["boxes"], pos, strict=True):
                patch.set_facecolor(_color(methods[i], i))
                patch.set_alpha(0.55)
        ax.set_xticks(range(len(methods)), labels, fontsize=7)
        ax.set_xlim(-0.6, len(methods) - 0.4)
        ax.set_ylabel(unit)
        ax.grid(True, axis="y", alpha=0.3)
    axes[1].set_yscale("log")
    fig.suptitle(title or f"{n} random draws (box: quartiles, triangle: mean)", fontsize=10)
    return save_figure(fig, path, into=into)


def plot_pairwise(draws: Sequence[dict], method_x: str, method_y: str,
                  path: str | os.PathLike, *, title: str | None = None,
                  into: ResultSet | None = None) -> list[str]:
    """Scatter of the energy of ``method_y`` against ``method_x`` on each draw (J).

    Points above the diagonal are draws where ``method_x`` found the lower energy. Draws
    where only one of the two is feasible are listed in the title count but not drawn.

    Parameters
    ----------
    draws : list of dict
        Results of :func:`casadi_uav.montecarlo.run_draw`.
    method_x, method_y : str
        Methods on the horizontal and vertical axes.
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    xs, ys = [], []
    for d in draws:
        rx, ry = d["records"].get(method_x), d["records"].get(method_y)
        if rx and ry and rx["feasible"] and ry["feasible"]:
            xs.append(float(rx["energy"]))
            ys.append(float(ry["energy"]))
    x, y = np.array(xs), np.array(ys)
    fig, ax = _subplots(figsize=(5.2, 5.0))
    ax.scatter(x, y, s=22, color=_color(method_y, 0), edgecolor="black", lw=0.4)
    if x.size:
        lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
        pad = 0.05 * (hi - lo or 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=1, label="equal energy")
        ax.legend(fontsize=8)
    above = int(np.sum(y > x * (1 + 1e-9)))
    ax.set_xlabel(f"{_label(method_x)} energy (J)")
    ax.set_ylabel(f"{_label(method_y)} energy (J)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or f"{x.size}/{len(draws)} draws with both feasible; "
                          f"{above} above the diagonal", fontsize=9)
    return save_figure(fig, path, into=into)


def plot_scaling(rows: Sequence[Mapping[str, float]], path: str | os.PathLike, *,
                 into: ResultSet | None = None) -> list[str]:
    """Log-log plot of build and solve time against the number of slots N.

    Parameters
    ----------
    rows : sequence of mappings
        Each with ``N`` and the median times ``build`` and ``solve`` (s); NaN entries are
        skipped. Produced by ``benchmarks/make_performance_doc.py``.
    path : str or PathLike
        Output path (PNG and PDF are written).
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written (PNG first).
    """
    fig, ax = _subplots(figsize=(5.5, 4.0))
    n = np.array([float(r["N"]) for r in rows])
    for key, label, marker in (("build", "build (nlpsol)", "s"), ("solve", "cold solve", "o")):
        t = np.array([float(r.get(key, math.nan)) for r in rows])
        ok = np.isfinite(t) & (t > 0)
        if np.any(ok):
            ax.loglog(n[ok], t[ok], marker=marker, label=label)
    ax.set_xlabel("number of slots N")
    ax.set_ylabel("median wall time (s)")
    ax.set_title("Joint NLP, K = M = 4")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(fig, path, into=into)


def plot_joint_vs_sca(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike, *,
                      into: ResultSet | None = None) -> list[str]:
    """Joint NLP vs SCA as N grows: whole-process wall time (left) and the SCA's energy gap
    (right), one curve per array size K = M.

    Parameters
    ----------
    rows : sequence of mappings
        Rows of ``benchmarks/joint_vs_sca.py``: ``K``, ``N``, ``joint`` and ``sca`` (dicts
        with ``wall`` in s, or None when not run), ``gap`` (relative, when both finished).
    path : str or PathLike
        Output path (PNG and PDF are written).
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written (PNG first).
    """
    fig, (ax_t, ax_g) = _subplots(1, 2, figsize=(10.0, 4.0))
    sizes = sorted({int(r["K"]) for r in rows})
    for i, size in enumerate(sizes):
        mine = sorted((r for r in rows if int(r["K"]) == size), key=lambda r: r["N"])
        color = f"C{i}"
        for key, style, label in (("joint", "-o", "joint NLP"), ("sca", "--s", "SCA (paper)")):
            pts = [(r["N"], r[key]["wall"]) for r in mine
                   if r.get(key) and not r[key].get("timed_out") and r[key].get("energy")]
            if pts:
                n, t = zip(*pts, strict=True)
                ax_t.loglog(n, t, style, color=color, label=f"{label}, K = M = {size}")
        gaps = [(r["N"], 100.0 * r["gap"]) for r in mine if r.get("gap") is not None]
        if gaps:
            n, g = zip(*gaps, strict=True)
            ax_g.semilogx(n, g, "-o", color=color, label=f"K = M = {size}")
    ax_t.set_xlabel("number of slots N")
    ax_t.set_ylabel("wall time, whole process (s)")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=8)
    ax_g.axhline(0.0, color="k", lw=0.8)
    ax_g.set_xlabel("number of slots N")
    ax_g.set_ylabel("SCA energy above the joint NLP (%)")
    ax_g.grid(True, which="both", alpha=0.3)
    ax_g.legend(fontsize=8)
    return save_figure(fig, path, into=into)


# --------------------------------------------------------------------------- duplex study
def plot_duplex_ratio(study: Any, path: str | os.PathLike, *,
                      title: str | None = None,
                      into: ResultSet | None = None) -> list[str]:
    """E_design / E_baseline (default E_FD / E_HD) against beta, one panel per harvester.

    One curve per transmit distortion kappa (colour) and design (the design's marker): the
    median ratio over the draws that the design and the baseline both serve, with the
    interquartile band (shaded) and the range (thin). Below the dashed line at 1 the design
    needs less energy. Each point is annotated with how many draws the design and the
    baseline served (of the draws).

    Parameters
    ----------
    study : casadi_uav.duplex.DuplexStudy or its ``summary`` (list of dict)
        Rows with ``harvester, kappa, beta, design, baseline, n_draws, n_design,
        n_baseline, n_both, ratio_median, ratio_q1, ratio_q3, ratio_min, ratio_max``.
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    rows = list(study.summary if hasattr(study, "summary") else study)
    harvesters = list(dict.fromkeys(r["harvester"] for r in rows))
    designs = list(dict.fromkeys(r["design"] for r in rows))
    baseline = rows[0]["baseline"] if rows else ""
    fig, axes = _subplots(1, max(1, len(harvesters)), figsize=(5.6 * max(1, len(harvesters)),
                                                               4.6), squeeze=False)
    for ax, harvester in zip(axes[0], harvesters, strict=False):
        mine = [r for r in rows if r["harvester"] == harvester]
        kappas = sorted({float(r["kappa"]) for r in mine})
        for design in designs:
            for i, kappa in enumerate(kappas):
                pts = sorted((r for r in mine if float(r["kappa"]) == kappa
                              and r["design"] == design), key=lambda r: float(r["beta"]))
                b = np.array([float(r["beta"]) for r in pts])

                def col(key, pts=pts):
                    return np.array([math.nan if r.get(key) is None else float(r[key])
                                     for r in pts])

                med, q1, q3 = col("ratio_median"), col("ratio_q1"), col("ratio_q3")
                lo, hi = col("ratio_min"), col("ratio_max")
                color = f"C{i % 10}"
                label = f"kappa = {kappa:g}" if len(designs) == 1 else \
                    f"{_short(design)}, kappa = {kappa:g}"
                ax.plot(b, med, "-", marker=_marker(design), color=color, ms=4, label=label)
                ax.fill_between(b, q1, q3, color=color, alpha=0.25, lw=0)
                ax.plot(b, lo, ":", color=color, lw=0.8)
                ax.plot(b, hi, ":", color=color, lw=0.8)
                if i == len(kappas) - 1:
                    for r, y in zip(pts, med, strict=True):
                        if math.isfinite(y):
                            ax.annotate(f"{r['n_design']}/{r['n_baseline']} of {r['n_draws']}",
                                        (float(r["beta"]), y), textcoords="offset points",
                                        xytext=(0, 7), ha="center", fontsize=6, color=color)
        ax.axhline(1.0, color="black", ls="--", lw=1)
        positive = [float(r["beta"]) for r in mine if float(r["beta"]) > 0]
        if len(positive) < len(mine):  # beta = 0 on the axis: linear up to the least beta
            ax.set_xscale("symlog", linthresh=min(positive, default=1e-6))
        else:
            ax.set_xscale("log")
        ax.set_xlabel("receiver distortion beta (self-interference suppression)")
        ax.set_ylabel("E_FD / E_HD (median, IQR band, range dotted)"
                      if designs == ["joint"] and baseline == "joint-hd" else
                      f"E / E of {_short(baseline)} (median, IQR band, range dotted)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        ax.set_title(f"{harvester} harvester (labels: draws served, design/baseline)",
                     fontsize=9)
    fig.suptitle(title or "Where full duplex pays: below 1, full duplex needs less energy",
                 fontsize=10)
    return save_figure(fig, path, into=into)


def plot_duplex_slots(full: Solution, half: Solution, path: str | os.PathLike, *,
                      title: str | None = None,
                      into: ResultSet | None = None) -> list[str]:
    """Per-slot charts of a full-duplex and a half-duplex solution side by side.

    Top: the beam, trace X[n] (half duplex: its slot average alpha[n] trace X[n], with the WPT
    fraction alpha[n] as markers on a second axis); middle: device powers P_k[n] (half
    duplex: during the upload part); bottom: stored energy (14b) after each slot.

    Parameters
    ----------
    full, half : Solution
        Results of ``joint`` and ``joint-hd`` (``half.alpha`` given) on the same scenario.
    path : str or PathLike
        Output path (PNG + PDF).
    title : str, optional
    into : ResultSet, optional
        Stage the PNG and the PDF in this result set (written with the rest of the set).

    Returns
    -------
    list of str
        Paths written.
    """
    fig, axes = _subplots(3, 2, figsize=(11.5, 7.6), sharex=True)
    for col, sol in enumerate((full, half)):
        sc = sol.scenario
        slots = np.arange(1, sc.N + 1)
        trace_x = np.real(np.einsum("nii->n", sol.X))
        top = axes[0][col]
        average = trace_x if sol.alpha is None else sol.alpha * trace_x
        top.bar(slots, average, color="gold", edgecolor="black", lw=0.5)
        top.set_ylabel("trace X[n] (W)" if sol.alpha is None else
                       "alpha[n] trace X[n] (W, slot average)")
        if sol.alpha is not None:
            share = top.twinx()
            share.plot(slots, sol.alpha, "s", color="tab:purple", ms=5,
                       label="WPT fraction alpha[n]")
            share.set_ylim(-0.05, 1.05)
            share.set_ylabel("alpha[n]", color="tab:purple")
        width = 0.8 / sc.K
        for k in range(sc.K):
            axes[1][col].bar(slots - 0.4 + (k + 0.5) * width, sol.P[:, k], width=width,
                             color=f"C{k}", label=f"device {k + 1}")
            axes[2][col].plot(slots, sol.report.stored_energy[:, k], "-o", color=f"C{k}",
                              ms=3)
        axes[1][col].set_ylabel("upload power P_k[n] (W)")
        axes[1][col].legend(fontsize=6, ncol=min(sc.K, 4), loc="best")
        axes[2][col].axhline(0.0, color="black", lw=0.6)
        axes[2][col].set_ylabel("stored energy (J)")
        axes[2][col].set_xlabel("hover slot n")
        for ax in (axes[0][col], axes[1][col], axes[2][col]):
            ax.grid(True, alpha=0.3)
        design = "half duplex" if sol.alpha is not None else "full duplex"
        axes[0][col].set_title(f"{design} ({_label(sol.method)}): E = {sol.energy:.4g} J, "
                               f"{sol.status}", fontsize=9)
    fig.suptitle(title or "Per slot: full duplex (left) and half duplex (right)", fontsize=10)
    return save_figure(fig, path, into=into)
