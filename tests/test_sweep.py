"""Tests of the t sweep (casadi_uav.sweep), the records and summaries (casadi_uav.records) and
the Monte-Carlo mechanics (casadi_uav.montecarlo: resume, processes, Dask) and determinism.

The Monte-Carlo mechanics are tested with :func:`hand_solve`, a cheap constructive stand-in
for the solvers (charge in slot 1, upload in the other slots); the t sweep runs the real joint
NLP and benchmarks on N = 4.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from casadi_uav import Scenario, Solution
from casadi_uav import trajectories as traj
from casadi_uav.channel import channel_coefficients
from casadi_uav.draws import StudyConfigError, draw_path
from casadi_uav.io import read_csv, read_json, write_json
from casadi_uav.model import path_gain
from casadi_uav.montecarlo import monte_carlo, run_draw
from casadi_uav.records import outer_loop_energies, summarize
from casadi_uav.sweep import DEFAULT_T_VALUES, SweepResult, crossing_points, sweep_t

#: Exact arithmetic of the interpolated crossing.
REL_TOL_CROSSING = 1e-12
#: Statistics of summarize() on hand-made numbers.
REL_TOL_STATS = 1e-12
#: A fixed-trajectory benchmark energy must follow E(t) = E_wpt + E_prop(1 s) / t^2 (eq. (12):
#: only propulsion depends on t); both parts come from separate IPOPT solves (tol ~1e-8).
REL_TOL_BENCHMARK_T_SCALING = 1e-5
#: The joint NLP must not be worse than a benchmark by more than this (relative).
REL_TOL_JOINT_VS_BENCHMARK = 1e-6
#: Margin of the constructive stand-in solution (P and X 1 % above the minimum).
HAND_MARGIN = 1.01
MC_OVERRIDES = {"N": 4}
MC_METHODS = ("benchmark1", "benchmark2", "joint")


def hand_solution(scenario: Scenario, q: np.ndarray, method: str) -> Solution:
    """Constructive point: slot 1 charges (X = x I), slots 2..N upload with X = 0.

    The uploaded bits are split evenly over slots 2..N; P gives exactly that SINR (x margin)
    and x makes every device harvest its upload energy (x margin). Feasible whenever the
    resulting trace X[1] respects P_max.
    """
    N, K, M = scenario.N, scenario.K, scenario.M
    dt = scenario.slot_time
    coeff = channel_coefficients(scenario)
    r = path_gain(scenario, q)
    sinr_needed = 2.0 ** (scenario.R / ((N - 1) * dt * scenario.B)) - 1.0
    P = np.zeros((N, K))
    P[1:] = HAND_MARGIN * sinr_needed[None, :] * coeff.noise[1:] / (r[1:] * coeff.gain[1:])
    need = dt * P.sum(axis=0)
    per_unit_trace = scenario.eta * r[0] * np.real(np.einsum("kii->k", coeff.harvest[0])) / M
    X = np.zeros((N, M, M), complex)
    X[0] = HAND_MARGIN * np.max(need / (dt * per_unit_trace)) / M * np.eye(M)
    return Solution(scenario, method, q, P, X, converged=True)


def hand_solve(scenario: Scenario, method: str, warm_start=None, options=None) -> Solution:
    """Stand-in for solve_method (module level, so worker processes can unpickle it)."""
    q = {"benchmark1": traj.benchmark1, "benchmark2": traj.benchmark2}.get(
        method, lambda sc: 0.5 * traj.benchmark1(sc) + 0.5 * traj.benchmark2(sc))(scenario)
    return hand_solution(scenario, q, method)


def energies_by_seed(result) -> dict:
    return {d["seed"]: {s: r["energy"] for s, r in d["records"].items()} for d in result.draws}


# --------------------------------------------------------------------------- pure helpers
def test_default_sweep_has_eleven_points_from_half_to_three_seconds():
    assert len(DEFAULT_T_VALUES) == 11
    assert DEFAULT_T_VALUES[0] == 0.5 and DEFAULT_T_VALUES[-1] == 3.0


def test_crossing_points_interpolates_linearly():
    # a - b = [2, -1] on [1, 2]: zero at 1 + 2/3.
    (tc,) = crossing_points([1.0, 2.0], [4.0, 1.0], [2.0, 2.0])
    assert tc == pytest.approx(1.0 + 2.0 / 3.0, rel=REL_TOL_CROSSING)
    # exact equality at a grid point counts once; no crossing -> empty
    assert crossing_points([1.0, 2.0, 3.0], [3.0, 2.0, 1.0], [1.0, 2.0, 3.0]) == [2.0]
    assert crossing_points([1.0, 2.0], [1.0, 1.0], [2.0, 3.0]) == []
    # NaN points are skipped: the crossing is found between t = 1 and t = 3
    (tc,) = crossing_points([1.0, 2.0, 3.0], [2.0, math.nan, 0.0], [1.0, 5.0, 1.0])
    assert tc == pytest.approx(2.0, rel=REL_TOL_CROSSING)


def test_outer_loop_energies_takes_last_entry_of_each_outer_loop():
    history = [
        {"outer": 0, "inner": 0, "loop": 0, "energy": 99.0},  # the start: not an outer loop
        {"outer": 0, "inner": 0, "energy": 9.0},
        {"outer": 0, "inner": 1, "energy": 8.0},
        {"outer": 1, "inner": 0, "energy": 7.5},
        {"outer": 1, "inner": 1, "energy": 7.0},
        {"outer": 2, "inner": 0, "energy": None},
        {"outer": 2, "inner": 1, "energy": 6.9},
    ]
    assert outer_loop_energies(history) == [8.0, 7.0, 6.9]


def test_summarize_mean_spread_and_win_rate():
    def draw(seed, a, b, a_ok=True):
        recs = {"a": {"energy": a, "feasible": a_ok, "solve_time": 1.0},
                "b": {"energy": b, "feasible": True, "solve_time": 3.0}}
        feas = {s: r["energy"] for s, r in recs.items() if r["feasible"]}
        return {"seed": seed, "records": recs, "winner": min(feas, key=feas.get)}

    draws = [draw(0, 1.0, 2.0), draw(1, 3.0, 2.0), draw(2, 5.0, 4.0), draw(3, 0.5, 1.0, False)]
    rows = {r["method"]: r for r in summarize(draws)}
    a, b = rows["a"], rows["b"]
    assert a["n_draws"] == 4 and a["n_feasible"] == 3 and b["n_feasible"] == 4
    assert a["wins"] == 1 and b["wins"] == 3
    assert a["win_rate"] == pytest.approx(0.25, rel=REL_TOL_STATS)
    assert a["mean"] == pytest.approx(3.0, rel=REL_TOL_STATS)
    assert a["std"] == pytest.approx(2.0, rel=REL_TOL_STATS)  # sample std of 1, 3, 5
    assert (a["q1"], a["median"], a["q3"]) == pytest.approx((2.0, 3.0, 4.0), rel=REL_TOL_STATS)
    # gaps of a: 0 (best), (3-2)/2, (5-4)/4
    assert a["mean_gap"] == pytest.approx((0.0 + 0.5 + 0.25) / 3, rel=REL_TOL_STATS)
    assert b["mean_solve_time"] == pytest.approx(3.0, rel=REL_TOL_STATS)


def test_hand_solution_is_feasible_on_benchmark1():
    sol = hand_solve(Scenario.generate(3, N=4), "benchmark1")
    assert sol.ok and sol.report.max_violation == 0.0


# --------------------------------------------------------------------------- Monte Carlo
def test_monte_carlo_resumes_only_missing_and_invalid_draws(tmp_path):
    out = tmp_path / "mc"
    seeds = [3, 4, 5, 6]
    first = monte_carlo(seeds, out, methods=MC_METHODS, overrides=MC_OVERRIDES,
                        parallel=False, progress=False, solve_fn=hand_solve)
    assert first.computed == seeds and first.reused == []
    mtimes = {s: os.stat(draw_path(out, s)).st_mtime_ns for s in seeds}
    os.remove(draw_path(out, 5))
    with open(draw_path(out, 6), "w") as fh:  # a torn write: invalid JSON
        fh.write('{"seed": 6, "rec')
    second = monte_carlo(seeds, out, methods=MC_METHODS, overrides=MC_OVERRIDES,
                         parallel=False, progress=False, solve_fn=hand_solve)
    assert second.computed == [5, 6] and second.reused == [3, 4]
    for s in (3, 4):
        assert os.stat(draw_path(out, s)).st_mtime_ns == mtimes[s]
    assert energies_by_seed(second) == energies_by_seed(first)
    # a changed configuration (other N) is refused and changes nothing (issue 14, item 2)
    before = {name: (out / name).read_bytes() for name in os.listdir(out)}
    with pytest.raises(StudyConfigError, match=r"scenario\.N: 4 -> 5"):
        monte_carlo(seeds[:1], out, methods=MC_METHODS, overrides={"N": 5},
                    parallel=False, progress=False, solve_fn=hand_solve)
    assert {name: (out / name).read_bytes() for name in os.listdir(out)} == before
    third = monte_carlo(seeds[:1], tmp_path / "mc_n5", methods=MC_METHODS,
                        overrides={"N": 5}, parallel=False, progress=False,
                        solve_fn=hand_solve)
    assert third.computed == [3]
    # outputs for plotting / tables
    summary = read_csv(out / "summary.csv")
    assert [r["method"] for r in summary] == list(MC_METHODS)
    assert read_json(out / "summary.json")["seeds"] == seeds
    assert read_json(tmp_path / "mc_n5" / "summary.json")["seeds"] == [3]


def test_monte_carlo_records_winner_and_feasibility():
    res = monte_carlo([3], None, methods=MC_METHODS, overrides=MC_OVERRIDES, parallel=False,
                      progress=False, solve_fn=hand_solve)
    (draw,) = res.draws
    feas = {s: r["energy"] for s, r in draw["records"].items() if r["feasible"]}
    assert feas, "the benchmark-1 stand-in is feasible on seed 3"
    assert draw["winner"] == min(feas, key=feas.get)
    rows = {r["method"]: r for r in res.summary}
    assert sum(r["wins"] for r in rows.values()) == 1


@pytest.mark.slow
def test_monte_carlo_process_pool_matches_serial(tmp_path):
    seeds = [3, 4, 7]
    serial = monte_carlo(seeds, None, methods=MC_METHODS, overrides=MC_OVERRIDES,
                         parallel=False, progress=False, solve_fn=hand_solve)
    pooled = monte_carlo(seeds, tmp_path / "pool", methods=MC_METHODS,
                         overrides=MC_OVERRIDES, workers=2, progress=False,
                         solve_fn=hand_solve)
    assert pooled.computed == seeds
    assert all(d["worker_pid"] != os.getpid() for d in pooled.draws)  # really other processes
    assert all(d["worker_pid"] == os.getpid() for d in serial.draws)
    assert energies_by_seed(pooled) == energies_by_seed(serial)  # bit-identical
    assert [d["winner"] for d in pooled.draws] == [d["winner"] for d in serial.draws]


def test_monte_carlo_on_dask_local_cluster_matches_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    seeds = [3, 4]
    serial = monte_carlo(seeds, None, methods=MC_METHODS, overrides=MC_OVERRIDES,
                         parallel=False, progress=False, solve_fn=hand_solve)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp://", host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")  # loopback only
        with distributed.Client(cluster) as client:
            by_client = monte_carlo(seeds, tmp_path / "dask", methods=MC_METHODS,
                                    overrides=MC_OVERRIDES, scheduler=client, progress=False,
                                    solve_fn=hand_solve)
        by_address = monte_carlo(seeds, tmp_path / "dask2", methods=MC_METHODS,
                                 overrides=MC_OVERRIDES, scheduler=cluster.scheduler_address,
                                 progress=False, solve_fn=hand_solve)
    assert energies_by_seed(by_client) == energies_by_seed(serial)
    assert energies_by_seed(by_address) == energies_by_seed(serial)
    assert sorted(os.listdir(tmp_path / "dask")) == sorted(
        [os.path.basename(draw_path(tmp_path, s)) for s in seeds]
        + ["records.csv", "study.json", "summary.csv", "summary.json"])


def test_run_draw_keeps_going_when_a_solver_raises():
    def broken(scenario, method, warm_start=None, options=None):
        if method == "joint":
            raise RuntimeError("solver exploded")
        return hand_solve(scenario, method)

    out = run_draw({"seed": 3, "overrides": MC_OVERRIDES, "methods": list(MC_METHODS),
                    "options": {}, "config": {}, "solve_fn": broken})
    assert out["records"]["joint"]["status"] == "error"
    assert "solver exploded" in out["records"]["joint"]["error"]
    assert out["records"]["benchmark1"]["feasible"]
    write_json(os.devnull, out)  # plain, JSON-ready values only


def test_monte_carlo_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        monte_carlo([1], tmp_path, methods=("nope",), progress=False)
    with pytest.raises(ValueError, match="'K'"):
        monte_carlo([1], tmp_path, overrides={"K": 5}, progress=False)
    with pytest.raises(ValueError, match="distinct"):
        monte_carlo([1, 1], tmp_path, progress=False)


# --------------------------------------------------------------------------- sweep over t
@pytest.fixture(scope="module")
def real_sweep():
    pytest.importorskip("casadi_uav.joint")
    sc = Scenario.generate(0, N=4)
    return sweep_t(sc, [2.0, 0.5, 1.0], ("joint", "benchmark1", "benchmark2"),
                   keep_solutions=True, progress=False)


def test_sweep_sorts_t_and_warm_starts_joint(real_sweep):
    assert real_sweep.config["t_values"] == [0.5, 1.0, 2.0]
    joint = real_sweep.solutions["joint"]
    assert joint[0.5].info["start"] != "warm_start"
    assert joint[1.0].info["start"] == "warm_start"
    assert joint[2.0].info["start"] == "warm_start"
    assert all(r["feasible"] for r in real_sweep.rows)


def test_sweep_benchmark_energy_scales_as_propulsion_over_t_squared(real_sweep):
    for name in ("benchmark1", "benchmark2"):
        sols = real_sweep.solutions[name]
        prop_1s = sols[1.0].report.propulsion_energy
        wpt_1s = sols[1.0].report.wpt_energy
        for t in (0.5, 2.0):
            predicted = wpt_1s + prop_1s / t**2
            assert sols[t].energy == pytest.approx(predicted, rel=REL_TOL_BENCHMARK_T_SCALING)


def test_sweep_joint_beats_benchmarks_and_energy_falls_with_t(real_sweep):
    t, joint = real_sweep.energies("joint")
    for name in ("benchmark1", "benchmark2"):
        _, bench = real_sweep.energies(name)
        assert np.all(joint <= bench * (1 + REL_TOL_JOINT_VS_BENCHMARK))
        assert np.all(np.diff(bench) < 0)
    assert np.all(np.diff(joint) < 0)


def test_sweep_result_round_trips_through_files(real_sweep, tmp_path):
    csv_path, json_path = real_sweep.save(tmp_path)
    back = SweepResult.load(json_path)
    assert back.rows == real_sweep.rows
    rows = read_csv(csv_path)
    assert [r["energy"] for r in rows] == [r["energy"] for r in real_sweep.rows]  # exact


def test_sweep_is_deterministic():
    pytest.importorskip("casadi_uav.joint")
    sc = Scenario.generate(1, N=4)
    runs = [sweep_t(sc, [0.8, 1.6], ("joint", "benchmark2"), progress=False) for _ in range(2)]
    assert [r["energy"] for r in runs[0].rows] == [r["energy"] for r in runs[1].rows]


def test_sweep_records_solver_crash_and_rejects_bad_t():
    def broken(scenario, method, warm_start=None, options=None):
        raise RuntimeError("boom")

    res = sweep_t(Scenario.generate(3, N=4), [1.0], ("joint",), progress=False,
                  solve_fn=broken)
    assert res.rows[0]["status"] == "error" and not res.rows[0]["feasible"]
    with pytest.raises(ValueError, match="t_values"):
        sweep_t(Scenario.generate(3, N=4), [0.0, 1.0], progress=False, solve_fn=broken)


def test_monte_carlo_recomputes_draws_where_a_solver_raised(tmp_path):
    """A crash is not a result: on resume only the draw whose solver raised is solved again."""
    out = tmp_path / "mc"

    def flaky(scenario, method, warm_start=None, options=None):
        if method == "joint" and scenario.extras["seed"] == 4:
            raise RuntimeError("transient crash")
        return hand_solve(scenario, method)

    first = monte_carlo([3, 4], out, methods=MC_METHODS, overrides=MC_OVERRIDES,
                        parallel=False, progress=False, solve_fn=flaky)
    assert first.computed == [3, 4]
    second = monte_carlo([3, 4], out, methods=MC_METHODS, overrides=MC_OVERRIDES,
                         parallel=False, progress=False, solve_fn=hand_solve)
    assert second.computed == [4] and second.reused == [3]
    assert read_json(draw_path(out, 4))["records"]["joint"]["status"] != "error"


def test_monte_carlo_real_solvers_on_a_two_thread_dask_worker(tmp_path):
    """The real joint NLP on a multi-threaded Dask worker equals the serial run bit for bit
    (the solvers are shared by the worker's threads)."""
    distributed = pytest.importorskip("distributed")
    seeds = [3, 4, 5, 6]
    methods = ("joint", "benchmark2")
    serial = monte_carlo(seeds, None, methods=methods, overrides=MC_OVERRIDES,
                         parallel=False, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  protocol="tcp://", host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None) as cluster:
        threaded = monte_carlo(seeds, tmp_path / "dask", methods=methods,
                               overrides=MC_OVERRIDES, scheduler=cluster.scheduler_address,
                               progress=False)
    assert energies_by_seed(threaded) == energies_by_seed(serial)
    for d_serial, d_threaded in zip(serial.draws, threaded.draws, strict=True):
        for method in methods:
            assert (d_threaded["records"][method]["iterations"]
                    == d_serial["records"][method]["iterations"])
