"""Figures of flights and flight studies (matplotlib's object-oriented API, no pyplot).

* :func:`plot_energy_ratios`       distribution of E / E_oracle per policy, flights that miss
  a demand marked;
* :func:`plot_delivery_vs_samples` fraction of flights delivering every R_k against the
  planning samples S, per policy family;
* :func:`plot_flight_slots`        one flight slot by slot: bits flown against the take-off
  plan (and the oracle), the revealed zero-forcing gain, the WPT energy.

Every function writes a PNG and a PDF with :func:`casadi_uav.plotting.save_figure` (staged
in the result set ``into=`` when given) and returns the paths written. Energies J, bits bit.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..output import ResultSet
from ..plotting import save_figure
from .policies import POLICIES
from .simulator import Flight

__all__ = ["plot_energy_ratios", "plot_delivery_vs_samples", "plot_flight_slots"]


def _family(label: str) -> str:
    """The registry name of a study label (``receding-horizon-S4`` -> ``receding-horizon``)."""
    base, _, tail = label.rpartition("-S")
    return base if base and tail.isdigit() else label


def _color(label: str, index: int) -> str:
    name = _family(label)
    return POLICIES[name].color if name in POLICIES else f"C{index % 10}"


def plot_energy_ratios(rows: Sequence[Mapping[str, Any]], order: Sequence[str],
                       path: str | os.PathLike, *, title: str | None = None,
                       into: ResultSet | None = None) -> list[str]:
    """Box plot (median, quartiles, 5-95 % whiskers) and every flight of E / E_oracle per
    policy (the oracle, 1 by definition, left out); hollow markers: flights that missed a
    demand.

    Parameters
    ----------
    rows : sequence of dict
        Flight rows (``policy``, ``ratio``, ``delivered``) of
        :func:`casadi_uav.flight.study.flight_rows`.
    order : sequence of str
        Policy labels, in order.
    path : str or PathLike
    title : str, optional
    """
    labels = [p for p in order if p != "oracle"
              and any(r["policy"] == p and math.isfinite(r["ratio"]) for r in rows)]
    fig = Figure(figsize=(1.6 + 1.5 * max(1, len(labels)), 3.6))
    ax = fig.subplots()
    rng = np.random.default_rng(0)  # jitter of the points (fixed: same figure, same bytes)
    for i, label in enumerate(labels):
        mine = [r for r in rows if r["policy"] == label and math.isfinite(r["ratio"])]
        ratio = np.array([r["ratio"] for r in mine])
        ok = np.array([bool(r["delivered"]) for r in mine])
        ax.boxplot([ratio], positions=[i], widths=0.5, whis=(5, 95), showfliers=False,
                   medianprops={"color": "black"})
        x = i + rng.uniform(-0.18, 0.18, ratio.size)
        color = _color(label, i)
        ax.scatter(x[ok], ratio[ok], s=9, color=color, alpha=0.7, zorder=3)
        ax.scatter(x[~ok], ratio[~ok], s=16, facecolors="none", edgecolors=color, zorder=3)
    ax.set_xticks(range(len(labels)), labels, rotation=15)
    ax.axhline(1.0, color="grey", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_ylabel("E / E_oracle")
    ax.set_title(title or "energy of each flight against the oracle (perfect CSI, best of its "
                 "starts; hollow: a demand missed)", fontsize=9)
    return save_figure(fig, path, into=into)


def plot_delivery_vs_samples(summary: Sequence[Mapping[str, Any]],
                             samples: Mapping[str, int], path: str | os.PathLike, *,
                             into: ResultSet | None = None) -> list[str]:
    """Fraction of flights that deliver every R_k against the planning samples S.

    Parameters
    ----------
    summary : sequence of dict
        Policy rows (``policy``, ``delivery_rate``, ``ratio_median``) of
        :func:`casadi_uav.flight.study.summarize`.
    samples : mapping
        S of each policy label.
    path : str or PathLike
    """
    fig = Figure(figsize=(7.5, 3.4))
    ax_d, ax_e = fig.subplots(1, 2)
    families: dict[str, list[tuple[int, float, float]]] = {}
    for row in summary:
        label = row["policy"]
        if label == "oracle" or label not in samples:
            continue
        families.setdefault(_family(label), []).append(
            (int(samples[label]), float(row["delivery_rate"]), float(row["ratio_median"])))
    for i, (family, points) in enumerate(sorted(families.items())):
        points.sort()
        s = [p[0] for p in points]
        color = _color(family, i)
        ax_d.plot(s, [100 * p[1] for p in points], "o-", color=color, label=family)
        ax_e.plot(s, [p[2] for p in points], "o-", color=color, label=family)
    for ax in (ax_d, ax_e):
        ax.set_xscale("log", base=2)
        ax.set_xlabel("planning samples S")
    ax_d.set_ylabel("flights delivering every R_k, %")
    ax_d.set_ylim(-3, 103)
    ax_e.set_ylabel("median E / E_oracle")
    ax_d.legend(fontsize=8)
    return save_figure(fig, path, into=into)


def plot_flight_slots(flight: Flight, path: str | os.PathLike, *,
                      oracle: Flight | None = None, into: ResultSet | None = None
                      ) -> list[str]:
    """One flight slot by slot.

    Top: bits uploaded per device and slot as flown (bars), as the take-off plan had them
    (open markers) and by the oracle (crosses). Middle: the revealed zero-forcing gain
    1 / ||z_k||^2 of each device (log scale). Bottom: WPT energy per slot, flown and planned
    at take-off, J.
    """
    s = flight.scenario
    N, K = s.N, s.K
    fig = Figure(figsize=(8.0, 7.0))
    ax_b, ax_g, ax_w = fig.subplots(3, 1, sharex=True)
    slots = np.arange(N)
    width = 0.8 / K
    plan = flight.takeoff_plan or {}
    planned_bits = np.array(plan.get("bits")) if plan.get("bits") is not None else None
    for k in range(K):
        x = slots - 0.4 + (k + 0.5) * width
        color = f"C{k}"
        ax_b.bar(x, flight.bits_per_slot[:, k], width, color=color, label=f"device {k + 1}")
        if planned_bits is not None and planned_bits.shape == (N, K):
            ax_b.scatter(x, planned_bits[:, k], marker="o", facecolors="none",
                         edgecolors="black", s=18, zorder=3,
                         label="take-off plan" if k == 0 else None)
        if oracle is not None:
            ax_b.scatter(x, oracle.bits_per_slot[:, k], marker="x", color="black", s=14,
                         zorder=3, label="oracle" if k == 0 else None)
        gains = [d.get("zf_gain", [math.nan] * K)[k] for d in flight.slots]
        ax_g.plot(slots, gains, "o-", color=color, ms=3)
    ax_b.set_ylabel("bits uploaded")
    ax_b.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_b.set_title(f"{flight.policy}: E = {flight.energy:.3g} J"
                   + (f", E_oracle = {oracle.energy:.3g} J" if oracle is not None else "")
                   + ("" if flight.delivered else
                      f", shortfall {np.sum(flight.shortfall):.0f} bit"), fontsize=9)
    ax_g.set_yscale("log")
    ax_g.set_ylabel("revealed ZF gain 1/||z_k||^2")
    ax_w.bar(slots - 0.2, flight.wpt_energy_per_slot, 0.4, color="tab:red", label="flown")
    if plan.get("wpt_power") is not None and len(plan["wpt_power"]) == N:
        ax_w.bar(slots + 0.2, np.array(plan["wpt_power"]) * s.slot_time, 0.4,
                 color="tab:red", alpha=0.35, label="take-off plan")
    if oracle is not None:
        ax_w.scatter(slots, oracle.wpt_energy_per_slot, marker="x", color="black",
                     label="oracle")
    ax_w.set_ylabel("WPT energy, J")
    ax_w.set_xlabel("slot n")
    ax_w.set_xticks(slots)
    ax_w.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path, into=into)
