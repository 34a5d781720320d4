"""Tests of casadi_uav.plotting: every figure writes non-empty PNG and PDF files, both or
neither, on its own or as part of a result set (casadi_uav.io.ResultSet).

Solutions are built by hand (constructive points from tests/test_sweep.py's helper, copied
here in reduced form) so the plotting tests do not depend on the solvers.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

from casadi_uav import Scenario, Solution
from casadi_uav import trajectories as traj
from casadi_uav.io import ResultSet, write_json
from casadi_uav.output import STAGED_SUFFIX
from casadi_uav.plotting import (
    plot_convergence,
    plot_energy_breakdown,
    plot_energy_vs_t,
    plot_joint_vs_sca,
    plot_monte_carlo,
    plot_pairwise,
    plot_slots,
    plot_trajectories,
    render_figure,
    save_figure,
)
from casadi_uav.sweep import SweepResult

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PDF_MAGIC = b"%PDF"
#: A real figure is at least this large; an empty canvas PNG of our size is ~5 kB.
MIN_FIGURE_BYTES = 8_000


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.generate(3, N=4)


def _solution(scenario: Scenario, q: np.ndarray, method: str) -> Solution:
    rng = np.random.default_rng(7)
    P = rng.uniform(0.0, 0.5, size=(scenario.N, scenario.K))
    X = np.zeros((scenario.N, scenario.M, scenario.M), complex)
    X[0] = 2.0 * np.eye(scenario.M)
    return Solution(scenario, method, q, P, X, converged=True)


@pytest.fixture(scope="module")
def solutions(scenario) -> dict:
    return {
        "joint": _solution(scenario, 0.5 * traj.benchmark2(scenario) + [0.0, 0.2], "joint"),
        "benchmark1": _solution(scenario, traj.benchmark1(scenario), "benchmark1"),
        "benchmark2": _solution(scenario, traj.benchmark2(scenario), "benchmark2"),
    }


def _check_written(paths, folder) -> None:
    assert [os.path.splitext(p)[1] for p in paths] == [".png", ".pdf"]
    with open(paths[0], "rb") as fh:
        assert fh.read(8) == PNG_MAGIC
    with open(paths[1], "rb") as fh:
        assert fh.read(4) == PDF_MAGIC
    for p in paths:
        assert os.path.getsize(p) > MIN_FIGURE_BYTES
    leftovers = [n for n in os.listdir(folder) if n.startswith(".")]  # staged, temporary
    assert leftovers == []


@pytest.mark.slow
def test_trajectories_figure(scenario, solutions, tmp_path):
    paths = plot_trajectories(scenario, solutions, tmp_path / "fig1.png")
    assert paths == [str(tmp_path / "fig1.png"), str(tmp_path / "fig1.pdf")]
    _check_written(paths, tmp_path)


def _sweep_rows() -> list[dict]:
    # benchmark 2 is cheaper below t = sqrt(5) s, benchmark 1 above (interpolated: 2.36 s)
    t = [0.5, 1.0, 2.0, 3.0]
    rows = []
    for i, tv in enumerate(t):
        rows += [{"t_move": tv, "method": "benchmark1", "energy": 10.0 / tv**2 + 1.0,
                  "feasible": True},
                 {"t_move": tv, "method": "benchmark2", "energy": 5.0 / tv**2 + 2.0,
                  "feasible": True},
                 {"t_move": tv, "method": "joint", "energy": 3.0 / tv**2 + 0.5,
                  "feasible": i != 1}]  # one infeasible point, drawn as a marker
    return rows


@pytest.mark.slow
def test_energy_vs_t_from_rows_csv_and_json(tmp_path):
    result = SweepResult(rows=_sweep_rows())
    csv_path, json_path = result.save(tmp_path / "data")
    for i, table in enumerate((result, result.rows, csv_path, json_path)):
        paths = plot_energy_vs_t(table, tmp_path / f"fig2_{i}")
        _check_written(paths, tmp_path)


@pytest.mark.slow
def test_convergence_from_energies_and_raw_history(tmp_path):
    raw = [{"outer": k, "inner": j, "energy": 10.0 / (k + 1) + j} for k in range(4)
           for j in (1, 0)]
    histories = {0.5: [12.0, 9.0, 8.5, 8.4], 1.0: raw}
    paths = plot_convergence(histories, {0.5: 8.3, 1.0: 2.4}, tmp_path / "fig3")
    _check_written(paths, tmp_path)
    paths = plot_convergence(histories, None, tmp_path / "fig3_noref.pdf")
    assert paths[0] == str(tmp_path / "fig3_noref.png")
    _check_written(paths, tmp_path)


@pytest.mark.slow
def test_breakdown_and_slots(solutions, tmp_path):
    _check_written(plot_energy_breakdown(solutions, tmp_path / "breakdown"), tmp_path)
    _check_written(plot_slots(solutions["joint"], tmp_path / "slots"), tmp_path)


def test_save_figure_creates_folder_and_keeps_other_suffixes(tmp_path):
    fig = Figure()
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    target = tmp_path / "new" / "deeper" / "name.v2"
    paths = save_figure(fig, target)
    assert paths == [str(target) + ".png", str(target) + ".pdf"]
    assert all(os.path.getsize(p) > 0 for p in paths)


@pytest.mark.slow
def test_saved_figures_are_byte_identical_across_saves(tmp_path):
    """The same figure saved twice (seconds apart) gives the same PNG and PDF bytes."""
    import time

    contents = []
    for name in ("first", "second"):
        fig = Figure()
        ax = fig.subplots()
        ax.plot([0, 1], [0, 2])
        paths = save_figure(fig, tmp_path / name)
        contents.append([open(p, "rb").read() for p in paths])
        time.sleep(1.1)  # a creation date in seconds would differ
    assert contents[0] == contents[1]


def _draws() -> list[dict]:
    draws = []
    for seed in range(5):
        recs = {s: {"energy": 2.0 + 0.1 * seed + off, "feasible": not (s == "b" and seed == 0),
                    "solve_time": 0.1 * (1 + seed) * (1 + off)}
                for s, off in (("a", 0.0), ("b", 0.3), ("c", 1.0))}
        feas = {s: r["energy"] for s, r in recs.items() if r["feasible"]}
        draws.append({"seed": seed, "records": recs, "winner": min(feas, key=feas.get)})
    return draws


def test_monte_carlo_figures(tmp_path):
    draws = _draws()
    _check_written(plot_monte_carlo(draws, tmp_path / "mc"), tmp_path)
    _check_written(plot_pairwise(draws, "a", "b", tmp_path / "pair"), tmp_path)


def test_joint_vs_sca_figure_skips_sizes_the_sca_did_not_finish(tmp_path):
    rows = []
    for size in (4, 8):
        for n in (8, 16, 32):
            joint = {"wall": 0.1 * n, "energy": 2.0}
            sca = ({"wall": 1.0 * n, "energy": 2.2, "timed_out": False} if n < 32 or size == 4
                   else {"wall": 600.0, "timed_out": True})
            row = {"K": size, "N": n, "joint": joint, "sca": sca}
            if not sca["timed_out"]:
                row["gap"] = 0.1
            rows.append(row)
    rows.append({"K": 8, "N": 64, "joint": {"wall": 6.4, "energy": 2.0}, "sca": None})
    _check_written(plot_joint_vs_sca(rows, tmp_path / "jvs"), tmp_path)


@pytest.mark.slow
def test_importing_the_package_leaves_the_matplotlib_backend_alone():
    """No module forces a backend or imports pyplot on import (the CLI sets Agg itself)."""
    code = ("import sys, casadi_uav, casadi_uav.plotting, casadi_uav.cli; "
            "print('matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def _line_figure(slope: float) -> Figure:
    fig = Figure()
    fig.subplots().plot([0, 1], [0, slope])
    return fig


def test_render_figure_gives_the_bytes_save_figure_writes(tmp_path):
    rendered = render_figure(_line_figure(2.0))
    assert list(rendered) == ["png", "pdf"]
    assert rendered["png"].startswith(PNG_MAGIC) and rendered["pdf"].startswith(PDF_MAGIC)
    paths = save_figure(_line_figure(2.0), tmp_path / "line")
    assert [open(p, "rb").read() for p in paths] == [rendered["png"], rendered["pdf"]]


@pytest.mark.slow
def test_figures_in_a_result_set_appear_with_the_rest_of_it(scenario, solutions, tmp_path):
    with ResultSet(tmp_path) as files:
        write_json(tmp_path / "table.json", {"rows": []}, into=files)
        paths = plot_trajectories(scenario, solutions, tmp_path / "fig1", into=files)
        paths += plot_slots(solutions["joint"], tmp_path / "slots", into=files)
        assert not any(os.path.exists(p) for p in paths)  # staged, not yet in place
        assert len([n for n in os.listdir(tmp_path) if n.endswith(STAGED_SUFFIX)]) == 5
    assert files.written == [str(tmp_path / "table.json"), *paths]
    _check_written(paths[:2], tmp_path)
    _check_written(paths[2:], tmp_path)


def test_figures_of_a_failed_set_are_not_written(tmp_path):
    old = save_figure(_line_figure(1.0), tmp_path / "fig")
    before = [open(p, "rb").read() for p in old]
    with pytest.raises(RuntimeError):
        with ResultSet(tmp_path) as files:
            save_figure(_line_figure(3.0), tmp_path / "fig", into=files)
            raise RuntimeError("a later figure failed")
    assert [open(p, "rb").read() for p in old] == before
    assert sorted(os.listdir(tmp_path)) == ["fig.pdf", "fig.png"]
