"""Free hover and flight durations (issue 27, item 1; docs/formulation.md, section 7.5).

The evaluator on hand-computable cases, the fixed grid as the special case (old energies
unchanged), the scenario fields and their codec, and bad input.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from casadi_uav import Scenario
from casadi_uav.io import scenario_from_dict, scenario_to_dict, solution_from_dict, solution_to_dict
from casadi_uav.model import evaluate
from casadi_uav.solution import Solution

#: Zeng, Xu and Zhang's Table I, written out (the known answer of P(V), W).
P0, PI, U_TIP, V0, C3 = 79.86, 88.63, 120.0, 4.03, 0.5 * 0.6 * 1.225 * 0.05 * 0.503


def rotor_power(V: float) -> float:
    x = V**2 / (2 * V0**2)
    return (P0 * (1 + 3 * V**2 / U_TIP**2) + PI * math.sqrt(math.sqrt(1 + x**2) - x)
            + C3 * V**3)


def one_device(**fields) -> Scenario:
    """K = M = 1, N = 2, a rotary-wing UAV: every term has a closed form."""
    return Scenario.generate(0, K=1, M=1, N=2, propulsion={"model": "rotary-wing"},
                             **fields)


# --------------------------------------------------------------------------- the fields
def test_fields_defaults_and_codec():
    s = Scenario.generate(0)
    assert (s.durations, s.T_max, s.battery_wh) == ("fixed", None, None)
    assert s.mission_time_cap == s.T + (s.N + 1) * s.t_move == 69.0
    obj = scenario_to_dict(s)
    assert not {"durations", "T_max", "battery_wh"} & set(obj)  # files as before
    free = s.replace(durations="free", T_max=50.0, battery_wh=2.5)
    obj = scenario_to_dict(free)
    assert (obj["durations"], obj["T_max"], obj["battery_wh"]) == ("free", 50.0, 2.5)
    back = scenario_from_dict(obj)
    assert back.equals(free) and back.mission_time_cap == 50.0
    assert back.battery_joules == 9000.0


@pytest.mark.parametrize("fields, needle", [
    ({"durations": "loose"}, "'durations'"),
    ({"T_max": -1.0}, "'T_max'"),
    ({"T_max": math.inf}, "'T_max'"),
    ({"T_max": math.nan}, "'T_max'"),
    ({"battery_wh": 0.0}, "'battery_wh'"),
    ({"battery_wh": -3.0}, "'battery_wh'"),
])
def test_bad_fields_are_refused(fields, needle):
    with pytest.raises(ValueError, match=needle):
        Scenario.generate(0, **fields)


# --------------------------------------------------------------------------- the evaluator
def test_free_evaluator_known_answer():
    s = one_device(durations="free", T_max=200.0)
    h2 = abs(s.h[0, 0, 0]) ** 2, abs(s.h[1, 0, 0]) ** 2
    dev = s.devices[0]
    q = np.array([dev, dev + [3.0, 4.0]])  # above the device, then 5 m away
    x, p = 0.5, 1e-3
    X = np.full((2, 1, 1), x, complex)
    P = np.full((2, 1), p)
    alpha = np.array([0.5, 0.5])  # reported only: the durations are the decision
    D = np.array([[10.0, 0.0, 5.0], [2.0, 0.0, 7.0]])  # (d_w, d_s, d_u), s
    t = np.array([20.0, 1.0, 15.0])
    rep = evaluate(s, q, P, X, alpha=alpha, durations=D, flight_times=t)
    r = 1 / (s.L**2 + np.array([0.0, 25.0]))
    lengths = np.linalg.norm(np.diff(np.vstack([s.q_start, q, s.q_end]), axis=0), axis=1)
    flights = sum(tn * rotor_power(d / tn) for d, tn in zip(lengths, t, strict=True))
    hover = (P0 + PI) * D.sum()
    wpt = (1 + s.kappa) * x * D[:, 0].sum()
    assert rep.energy == pytest.approx(flights + hover + wpt, rel=1e-12)
    assert rep.hover_energy == pytest.approx(hover, rel=1e-12)
    assert rep.wpt_energy == pytest.approx(wpt, rel=1e-12)
    bits = s.B * sum(D[n, 2] * math.log2(1 + p * r[n] * h2[n] / s.sigma2) for n in range(2))
    assert rep.bits[0] == pytest.approx(bits, rel=1e-12)
    harvest = s.eta * (1 + s.kappa) * x * r * np.array(h2) * D[:, 0]
    np.testing.assert_allclose(rep.harvested[:, 0], harvest, rtol=1e-12)
    np.testing.assert_allclose(rep.spent[:, 0], p * D[:, 2], rtol=1e-12)
    np.testing.assert_allclose(rep.speed, lengths / t, rtol=1e-12)
    assert rep.mission_time == pytest.approx(D.sum() + t.sum())
    np.testing.assert_array_equal(rep.durations, D)
    np.testing.assert_array_equal(rep.flight_times, t)
    assert rep.violations["mission_time"] == 0.0 and rep.violations["durations"] == 0.0
    # the speed limit, the mission-time cap and the design's parts
    slow = evaluate(s, q, P, X, alpha=alpha, durations=D, flight_times=[20.0, 0.1, 15.0])
    assert slow.violations["speed"] == pytest.approx(5.0 / 0.1 - s.v_max)
    late = evaluate(s.replace(T_max=50.0), q, P, X, alpha=alpha, durations=D,
                    flight_times=t)
    assert late.violations["mission_time"] == pytest.approx(D.sum() + t.sum() - 50.0)
    mixed = evaluate(s, q, P, X, alpha=alpha, durations=D + [[0.0, 1.0, 0.0]] * 2,
                     flight_times=t)
    assert mixed.violations["durations"] == 1.0  # half duplex has no simultaneous part
    negative = evaluate(s, q, P, X, alpha=alpha, durations=D, flight_times=[20.0, -1.0, 15.0])
    assert negative.violations["durations"] == 1.0


def test_a_zero_slot_and_a_zero_flight_are_a_waypoint():
    s = one_device(durations="free")
    q = np.array([s.devices[0], s.devices[0]])
    X = np.zeros((2, 1, 1), complex)
    P = np.zeros((2, 1))
    D = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    t = np.array([30.0, 0.0, 30.0])  # no flight between two equal hover points
    rep = evaluate(s, q, P, X, alpha=np.zeros(2), durations=D, flight_times=t)
    assert rep.propulsion_per_flight[1] == 0.0 and rep.speed[1] == 0.0
    assert rep.hover_energy == 0.0
    moved = evaluate(s, q + [[0.0, 0.0], [1.0, 0.0]], P, X, alpha=np.zeros(2), durations=D,
                     flight_times=t)
    assert moved.speed[1] == math.inf and moved.violations["speed"] == math.inf


def test_fixed_grid_is_the_special_case():
    """A free scenario at the fixed grid prices the fixed mission: equal energy (to round-off),
    equal bits; the fixed scenario's own evaluation is unchanged by given grid durations."""
    fixed = Scenario.preset("realistic", 3, R=2.5e8)
    free = fixed.replace(durations="free")
    rng = np.random.default_rng(1)
    N, K, M = fixed.N, fixed.K, fixed.M
    q = rng.uniform(-100, 100, (N, 2))
    P = rng.uniform(0, 1e-5, (N, K))
    V = rng.standard_normal((N, M, M)) + 1j * rng.standard_normal((N, M, M))
    X = V @ np.conj(np.swapaxes(V, 1, 2)) * 0.1
    alpha = rng.uniform(0, 1, N)
    base = evaluate(fixed, q, P, X, alpha=alpha)
    grid = evaluate(fixed, q, P, X, alpha=alpha, durations=base.durations,
                    flight_times=base.flight_times)
    assert grid.energy == base.energy and np.array_equal(grid.bits, base.bits)
    assert grid.violations["durations"] == 0.0
    np.testing.assert_allclose(base.durations.sum(axis=1), fixed.slot_time, rtol=1e-15)
    np.testing.assert_array_equal(base.flight_times, np.full(N + 1, fixed.t_move))
    pinned = evaluate(free, q, P, X, alpha=alpha, durations=base.durations,
                      flight_times=base.flight_times)
    assert pinned.energy == pytest.approx(base.energy, rel=1e-9)
    np.testing.assert_allclose(pinned.bits, base.bits, rtol=1e-9)
    np.testing.assert_allclose(pinned.stored_energy, base.stored_energy, rtol=1e-9,
                               atol=1e-18)
    assert pinned.mission_time == pytest.approx(free.mission_time_cap)
    assert pinned.violations["mission_time"] <= 1e-9
    off = evaluate(fixed, q, P, X, alpha=alpha, durations=base.durations * 0.5,
                   flight_times=base.flight_times)
    assert off.violations["durations"] > 0  # fixed durations must be the grid


def test_solution_carries_durations_and_round_trips():
    fixed = Scenario.generate(0, N=3)
    q = np.zeros((3, 2))
    P = np.zeros((3, 4))
    X = np.zeros((3, 4, 4), complex)
    sol = Solution(fixed, "joint", q, P, X)
    np.testing.assert_array_equal(sol.durations, [[0, 20, 0]] * 3)
    np.testing.assert_array_equal(sol.flight_times, [1.0] * 4)
    obj = solution_to_dict(sol)
    assert obj["durations"] == [[0.0, 20.0, 0.0]] * 3 and obj["flight_times"] == [1.0] * 4
    assert solution_from_dict(obj).energy == sol.energy
    obj["durations"] = [[0.0, 10.0, 0.0]] * 3
    with pytest.raises(ValueError, match="durations"):
        solution_from_dict(obj)  # not the grid of a fixed-duration scenario
    free = fixed.replace(durations="free", T_max=30.0)
    D = np.array([[0.0, 5.0, 0.0]] * 3)
    fs = Solution(free, "joint", q, P, X, durations=D, flight_times=[2.0] * 4)
    back = solution_from_dict(solution_to_dict(fs))
    np.testing.assert_array_equal(back.durations, D)
    assert back.energy == fs.energy and back.report.mission_time == 23.0


# --------------------------------------------------------------------------- the NLP
def _check_free(sol, scenario):
    assert sol.ok, (sol.status, sol.report.violations)
    rep = sol.report
    assert rep.feasible() and sol.method == "joint-hd"
    assert rep.durations.shape == (scenario.N, 3) and np.all(rep.durations[:, 1] == 0.0)
    assert rep.flight_times.shape == (scenario.N + 1,)
    assert rep.mission_time <= scenario.mission_time_cap + 1e-6
    assert np.all(rep.speed <= scenario.v_max + 1e-6)
    # the stored solution re-evaluates to the same numbers
    back = solution_from_dict(solution_to_dict(sol))
    assert back.energy == sol.energy and back.ok


@pytest.mark.slow
def test_free_solve_at_the_realistic_preset():
    from casadi_uav.joint.run import solve_joint_hd

    s = Scenario.preset("realistic", 3, R=2.5e8, durations="free", T_max=570.0)
    sol = solve_joint_hd(s)
    _check_free(sol, s)
    # the fixed grid's hover alone costs P(0) T = 80.9 kJ; the fixed solve is only the
    # fallback of the fly-hover starts here, and did not run
    assert sol.energy < 0.5 * (P0 + PI) * s.T
    assert "fixed_energy" not in sol.info and len(sol.info["runs"]) == 48
    assert sol.report.mission_time < 0.5 * s.mission_time_cap


@pytest.mark.slow
def test_free_solve_at_paper_size_uses_the_cap():
    """The paper's (12) has no hover cost and cheaper flights the longer they take: free
    durations use all of T_max and beat the fixed grid."""
    from casadi_uav.joint.run import solve_joint_hd

    s = Scenario.generate(0, durations="free")
    sol = solve_joint_hd(s)
    _check_free(sol, s)
    assert sol.energy <= sol.info["fixed_energy"] * (1 + 1e-9)
    assert sol.report.mission_time == pytest.approx(s.mission_time_cap, rel=1e-6)


def test_other_methods_refuse_free_durations():
    from casadi_uav.methods import get_method

    s = Scenario.generate(0, N=3, durations="free")
    for name in ("joint-hybrid", "benchmark1", "sca-paper"):
        with pytest.raises(ValueError, match="fixed durations only"):
            get_method(name).check_scenario(s)
    logistic = s.replace(harvester={"model": "logistic", "a": 150.0, "b": 0.014,
                                    "p_sat": 0.024})
    for name in ("joint", "joint-hd"):
        get_method(name).check_scenario(s)
        with pytest.raises(ValueError, match="harvester"):
            get_method(name).check_scenario(logistic)


def test_the_hybrid_has_no_free_duration_nlp():
    from casadi_uav.joint.durations import FreeDurationNLP

    s = Scenario.generate(0, N=3, durations="free")
    with pytest.raises(ValueError, match="hybrid design has no free-duration NLP"):
        FreeDurationNLP(s, 1.0, design="hybrid")


# --------------------------------------------------------------------------- the CLI
def _run(argv, capsys):
    from casadi_uav.cli import main

    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.slow
def test_cli_free_durations_done_when(tmp_path, capsys):
    """The issue's "done when": the preset on the command line, and a scenario file holding
    "durations": "free", "T_max": 570 (here at 0.25 Gbit, the quick case)."""
    from casadi_uav.io import load_solution, save_scenario

    out = tmp_path / "F.json"
    code, text, err = _run(["solve", "--method", "joint-hd", "--preset", "realistic", "--seed",
                            "3", "--R", "2.5e8", "--durations", "free", "--no-progress",
                            "--out", str(out)], capsys)
    assert code == 0, err
    assert "mission time" in text
    sol = load_solution(out)  # re-verified by the evaluator on load
    _check_free(sol, sol.scenario)
    obj = solution_to_dict(sol)
    assert len(obj["durations"]) == 8 and len(obj["flight_times"]) == 9
    assert sol.scenario.mission_time_cap == 570.0
    path = tmp_path / "mission.json"
    save_scenario(Scenario.preset("realistic", 3, R=2.5e8), path)
    import json

    data = json.loads(path.read_text())
    data.update(durations="free", T_max=570)
    path.write_text(json.dumps(data))
    out2 = tmp_path / "G.json"
    code, _, err = _run(["solve", "--method", "joint-hd", "--scenario-file", str(path),
                         "--no-progress", "--out", str(out2)], capsys)
    assert code == 0, err
    sol2 = load_solution(out2)
    assert sol2.scenario.free_durations and sol2.energy == pytest.approx(sol.energy, rel=1e-9)


@pytest.mark.parametrize("argv, needle", [
    (["solve", "--method", "joint-hd", "--durations", "loose"], "--durations"),
    (["solve", "--method", "joint-hd", "--T-max", "-1"], "--T-max"),
    (["solve", "--method", "joint-hd", "--T-max", "inf"], "--T-max"),
    (["solve", "--method", "joint-hybrid", "--durations", "free"], "fixed durations only"),
    (["compare", "--methods", "joint-hd,benchmark1", "--durations", "free"],
     "fixed durations only"),
])
def test_cli_bad_duration_input_exits_2(argv, needle, capsys):
    code, _, err = _run(argv, capsys)
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], err


def test_scenario_file_with_bad_durations_exits_2(tmp_path, capsys):
    import json

    from casadi_uav.io import save_scenario

    path = tmp_path / "s.json"
    save_scenario(Scenario.generate(0, N=3), path)
    for key, value, needle in (("durations", "sometimes", "durations"),
                               ("T_max", -5, "T_max"), ("T_max", "long", "T_max"),
                               ("battery_wh", 0, "battery_wh")):
        data = json.loads(path.read_text())
        data[key] = value
        bad = tmp_path / f"bad_{key}.json"
        bad.write_text(json.dumps(data))
        code, _, err = _run(["solve", "--method", "joint-hd", "--scenario-file", str(bad)],
                            capsys)
        assert code == 2 and needle in err, err


@pytest.mark.slow
def test_pinned_free_nlp_reproduces_the_fixed_solve():
    """The fixed mode is the special case: the free NLP with every slot pinned to T/N and
    every flight to t_move, started from the fixed solve without a push from the bounds,
    ends at its energy (to 1e-8: both NLPs stop at tol 1e-9 on a scaled objective)."""
    from casadi_uav.joint.durations import FreeDurationNLP
    from casadi_uav.joint.run import solve_joint_hd

    fixed_s = Scenario.preset("realistic", 3, R=2.5e8)
    fixed = solve_joint_hd(fixed_s)
    assert fixed.ok
    free_s = fixed_s.replace(durations="free")
    nlp = FreeDurationNLP(free_s, fixed.energy, rank=free_s.M, pinned=True)
    rep = fixed.report
    decision, stats = nlp.solve(nlp.encode(fixed.q, fixed.P, fixed.X, rep.durations,
                                           rep.flight_times), warm=True)
    sol = Solution(free_s, "joint-hd", decision["q"], decision["P"], decision["X"],
                   alpha=decision["alpha"], durations=decision["durations"],
                   flight_times=decision["flight_times"], converged=stats["success"])
    assert sol.ok and stats["success"]
    np.testing.assert_allclose(sol.durations.sum(axis=1), fixed_s.slot_time, rtol=1e-9)
    np.testing.assert_allclose(sol.flight_times, fixed_s.t_move, rtol=1e-12)
    assert sol.energy == pytest.approx(fixed.energy, rel=1e-8)


def test_free_durations_are_never_certified_infeasible():
    """The certified bounds are of the fixed grid: with free durations nothing is certified
    (a demand the fixed grid cannot meet may fit in T_max)."""
    from casadi_uav.bounds import certified_diagnosis, certified_infeasible

    s = Scenario.generate(0, R=1e6)  # far beyond the fixed grid's certified bound
    assert certified_infeasible(s)
    free = s.replace(durations="free", T_max=1e6)
    assert not certified_infeasible(free)
    diagnosis = certified_diagnosis(free)
    assert not diagnosis.certified and "NOT proved" in diagnosis.message


@pytest.mark.slow
def test_cli_too_short_a_mission_exits_1(tmp_path, capsys):
    code, text, err = _run(["solve", "--method", "joint-hd", "--preset", "realistic", "--seed",
                            "3", "--R", "1e9", "--durations", "free", "--T-max", "100",
                            "--no-progress", "--out", str(tmp_path / "F.json")], capsys)
    assert code == 1
    assert "NOT proved" in text + err


@pytest.mark.parametrize("design", ["half-duplex", "full-duplex"])
@pytest.mark.parametrize("preset", ["paper", "realistic"])
def test_the_free_nlp_agrees_with_the_evaluator_on_free_decisions(preset, design):
    """Issue 27 (done when): the CasADi expressions of the free-duration NLP against the
    evaluator at random free decisions (hover points, powers, beams, durations and flight
    times drawn, not solved): the energy (J), each device's bits (fraction of R_k), the
    mission time and the energy each device holds after each slot, at the paper's scale and
    the realistic one (metres to hundreds of metres, microwatts to kilowatts, Gbit)."""
    import casadi as ca

    from casadi_uav.joint.durations import FreeDurationNLP

    rng = np.random.default_rng(7)
    base = (Scenario.generate(1) if preset == "paper"
            else Scenario.preset("realistic", 1, R=1e9))
    s = base.replace(durations="free", T_max=2.0 * base.mission_time_cap)
    K, M, N = s.K, s.M, s.N
    nlp = FreeDurationNLP(s, energy_unit=1.0, rank=M, design=design)  # rank M: X exact
    fg = ca.Function("fg", [nlp.x], [nlp.f, nlp.g])
    half = float(np.max(np.abs(s.devices)))
    for _ in range(3):
        q = rng.uniform(-half, half, (N, 2))
        P = rng.uniform(0.1, 1.0, (N, K)) * s.p_max / K * 1e-3
        A = rng.normal(size=(N, M, M)) + 1j * rng.normal(size=(N, M, M))
        X = np.einsum("nij,nkj->nik", A, A.conj())
        X *= (0.5 * s.p_max / (1 + s.kappa) / np.real(np.einsum("nii->n", X)))[:, None, None]
        D = np.zeros((N, 3))
        if design == "full-duplex":  # one part: the beam (and its interference, (9)) on
            D[:, 1] = rng.uniform(0.2, 1.0, N) * s.slot_time
            kwargs = {}
        else:
            D[:, 0] = rng.uniform(0.2, 1.0, N) * s.slot_time
            D[:, 2] = rng.uniform(0.2, 1.0, N) * s.slot_time
            kwargs = {"alpha": D[:, 0] / D.sum(axis=1)}
        t = rng.uniform(0.5, 1.5, N + 1) * s.t_move
        rep = evaluate(s, q, P, X, durations=D, flight_times=t, **kwargs)
        f, g = (np.asarray(v, float).ravel() for v in fg(nlp.encode(q, P, X, D, t)))
        assert f[0] * nlp.units["energy"] == pytest.approx(rep.energy, rel=1e-9)
        assert g[:K] == pytest.approx(rep.bits / s.R, rel=1e-9)
        held = g[K:K + N * K].reshape(N, K) * nlp.units["device"]  # J after each slot
        scale = np.abs(rep.stored_energy).max()
        assert held == pytest.approx(rep.stored_energy, rel=1e-7, abs=1e-9 * scale)
        cap = max(s.mission_time_cap, s.slot_time)
        assert g[K + N * K + N + N + 1] * cap == pytest.approx(rep.mission_time, rel=1e-12)


def test_a_verified_fixed_grid_start_is_never_lost(monkeypatch):
    """Nothing lost: when every IPOPT run of the free NLP ends at a point the evaluator
    rejects, the fixed solve it started from (feasible for the free scenario: T_max is the
    grid's mission time) is the result, status "feasible", priced by the evaluator."""
    from casadi_uav.joint import durations as free
    from casadi_uav.joint.run import solve_joint_hd

    s = Scenario.generate(0, N=3).replace(durations="free")
    fixed = solve_joint_hd(s.replace(durations="fixed"))
    assert fixed.ok
    real_solve = free.FreeDurationNLP.solve

    def failing(self, x0, max_iter=None, warm=False):
        decision, stats = real_solve(self, x0, 1, warm)
        decision = {**decision, "P": decision["P"] * 0.0}  # no uploads: every R_k missed
        return decision, {**stats, "success": False, "return_status": "Restoration_Failed"}

    monkeypatch.setattr(free.FreeDurationNLP, "solve", failing)
    sol = solve_joint_hd(s)
    assert sol.status == "feasible" and sol.ok
    assert sol.info["start"] == "fixed-grid start"
    assert sol.energy == pytest.approx(fixed.energy, rel=1e-12)
    np.testing.assert_allclose(sol.durations.sum(axis=1), s.slot_time, rtol=1e-12)
    assert any(r["status"] == "failed" for r in sol.info["runs"])


@pytest.mark.slow
def test_full_duplex_free_solve_at_paper_size():
    """The full-duplex design with free durations (one simultaneous part per slot): the
    result the evaluator verifies, no WPT-only or upload-only part, all of T_max used (the
    paper's (12)), and at most the fixed grid's energy (the grid is its first start); the
    pinned NLP from the fixed solve ends at the fixed energy (the special case)."""
    from casadi_uav.joint.durations import FreeDurationNLP
    from casadi_uav.joint.run import solve_joint

    s = Scenario.generate(0, durations="free")
    sol = solve_joint(s)
    assert sol.status == "success" and sol.method == "joint" and sol.design.name == "full-duplex"
    assert sol.report.feasible()
    np.testing.assert_array_equal(sol.durations[:, [0, 2]], 0.0)
    assert sol.energy <= sol.info["fixed_energy"] * (1 + 1e-9)
    assert sol.report.mission_time == pytest.approx(s.mission_time_cap, rel=1e-6)
    fixed_s = s.replace(durations="fixed")
    fixed = solve_joint(fixed_s)
    assert fixed.ok
    nlp = FreeDurationNLP(s, fixed.energy, rank=s.M, pinned=True, design="full-duplex")
    rep = fixed.report
    decision, stats = nlp.solve(nlp.encode(fixed.q, fixed.P, fixed.X, rep.durations,
                                           rep.flight_times), warm=True)
    pinned = Solution(s, "joint", decision["q"], decision["P"], decision["X"],
                      durations=decision["durations"], flight_times=decision["flight_times"],
                      converged=stats["success"])
    assert pinned.ok and stats["success"]
    np.testing.assert_allclose(pinned.durations[:, 1], s.slot_time, rtol=1e-9)
    assert pinned.energy == pytest.approx(fixed.energy, rel=1e-8)
