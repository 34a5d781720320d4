"""A battery (issue 27, item 2): ``--battery-wh``, the state of charge, the verdict with a
battery, and the certified battery bound (docs/formulation.md, section 7.5).

The solves here are the paper's scenario (fast); the realistic preset's are marked slow.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from casadi_uav import Scenario
from casadi_uav.bounds import (
    battery_short,
    certified_diagnosis,
    certified_energy_lower,
    certified_infeasible,
)
from casadi_uav.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, build_parser, main
from casadi_uav.cli import _generated as cli_generated
from casadi_uav.cli import _scenario as cli_scenario
from casadi_uav.io import load_solution, save_scenario, solution_from_dict, solution_to_dict
from casadi_uav.model import FEASIBILITY_TOL, evaluate, flight_lengths
from casadi_uav.solution import Solution

WH = 3600.0  # J per Wh


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def parsed(argv):
    args = build_parser().parse_args(argv)
    args.started = 0.0
    return args


# --------------------------------------------------------------------------- the CLI flag
@pytest.mark.parametrize("command", [["solve", "--method", "benchmark1"],
                                     ["compare", "--methods", "benchmark1"],
                                     ["sweep", "--methods", "benchmark1"],
                                     ["montecarlo", "--methods", "benchmark1"]])
def test_battery_flag_becomes_a_scenario_override(command):
    """solve, compare, sweep, montecarlo: --battery-wh is the generated scenario's (and the
    preset's) battery_wh, as --T-max is its T_max."""
    args = parsed([*command, "--N", "3", "--battery-wh", "2.5"])
    assert cli_generated(args)["battery_wh"] == 2.5
    assert cli_scenario(args).equals(Scenario.generate(0, N=3, battery_wh=2.5))
    args = parsed([*command, "--preset", "realistic", "--seed", "1", "--battery-wh", "30"])
    assert cli_scenario(args).equals(Scenario.preset("realistic", 1, battery_wh=30.0))
    assert "battery_wh" not in cli_generated(parsed([*command, "--N", "3"]))


def test_battery_flag_applies_to_a_scenario_file(tmp_path):
    path = tmp_path / "s.json"
    save_scenario(Scenario.generate(1, N=3), path)
    args = parsed(["solve", "--method", "benchmark1", "--scenario-file", str(path),
                   "--battery-wh", "7"])
    assert cli_scenario(args).battery_wh == 7.0
    assert cli_scenario(parsed(["solve", "--method", "benchmark1", "--scenario-file",
                                str(path)])).battery_wh is None


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan", "1e7", "full"])
@pytest.mark.parametrize("command", [["solve", "--method", "benchmark1"],
                                     ["montecarlo", "--methods", "benchmark1"]])
def test_bad_battery_exits_2(command, value, capsys):
    code, _, err = run([*command, "--battery-wh", value], capsys)
    assert code == EXIT_BAD_INPUT
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "--battery-wh" in lines[0], err


def test_montecarlo_and_sweep_record_the_battery(tmp_path, capsys):
    out = tmp_path / "mc"
    code, _, err = run(["montecarlo", "--N", "3", "--n-seeds", "1", "--methods", "benchmark1",
                        "--serial", "--no-progress", "--battery-wh", "1", "--out", str(out)],
                       capsys)
    assert code == EXIT_OK, err
    draw = json.loads((out / "draw_000000.json").read_text())
    assert draw["config"]["scenario"]["battery_wh"] == 1.0


# --------------------------------------------------------------------------- state of charge
def _decision(scenario, seed=0):
    rng = np.random.default_rng(seed)
    N, K, M = scenario.N, scenario.K, scenario.M
    q = np.linspace(scenario.q_start, scenario.q_end, N + 2)[1:-1] + rng.normal(0, 0.1, (N, 2))
    P = rng.uniform(0, 1e-4, (N, K))
    G = rng.normal(size=(N, M, M)) + 1j * rng.normal(size=(N, M, M))
    X = 0.05 * np.einsum("nij,nkj->nik", G, G.conj())
    return q, P, X


@pytest.mark.parametrize("free", [False, True])
@pytest.mark.parametrize("rotary", [False, True])
def test_state_of_charge_ends_at_capacity_minus_energy(free, rotary):
    """2N + 1 values, non-increasing, from the capacity; the last is capacity - energy."""
    s = Scenario.generate(0, N=3, battery_wh=1.0)
    if rotary:
        s = s.replace(propulsion={"model": "rotary-wing"}, battery_wh=50.0)
    if free:
        s = s.replace(durations="free")
    q, P, X = _decision(s)
    timing = {}
    if free:
        timing = {"durations": np.tile([2.0, 0.0, 3.0], (s.N, 1)),
                  "flight_times": np.full(s.N + 1, 1.5)}
    rep = evaluate(s, q, P, X, alpha=np.full(s.N, 0.4), **timing)
    soc = rep.state_of_charge
    assert soc.shape == (2 * s.N + 1,)
    assert soc[-1] == pytest.approx(s.battery_joules - rep.energy, rel=1e-9)
    assert np.all(np.diff(soc) <= 0) and soc[0] <= s.battery_joules
    assert rep.violations["battery"] == max(0.0, rep.energy - s.battery_joules)
    assert evaluate(s.replace(battery_wh=None), q, P, X, alpha=np.full(s.N, 0.4),
                    **timing).state_of_charge is None


def test_state_of_charge_by_hand():
    """The paper's (12) with X = 0: only the flights spend, tau d^2 / t^2 each; slots 0."""
    s = Scenario.generate(0, N=2, battery_wh=1.0)  # 3600 J
    q = np.array([[0.0, -1.0], [0.5, -1.0]])  # start (-1, -1), end (1, -1)
    rep = evaluate(s, q, np.zeros((2, s.K)), np.zeros((2, s.M, s.M), complex))
    d = np.array([1.0, 0.5, 0.5])
    np.testing.assert_allclose(flight_lengths(s, q), d)
    e = s.tau * d**2 / s.t_move**2
    expected = 3600.0 - np.cumsum([e[0], 0.0, e[1], 0.0, e[2]])
    np.testing.assert_allclose(rep.state_of_charge, expected, rtol=1e-15)


def test_state_of_charge_is_written_with_the_solution():
    s = Scenario.generate(0, N=3, battery_wh=1.0)
    q, P, X = _decision(s)
    sol = Solution(s, "joint", q, P, X)
    obj = solution_to_dict(sol)
    assert obj["state_of_charge"] == sol.report.state_of_charge.tolist()
    back = solution_from_dict(json.loads(json.dumps(obj)))
    np.testing.assert_array_equal(back.report.state_of_charge, sol.report.state_of_charge)
    assert "state_of_charge" not in solution_to_dict(Solution(s.replace(battery_wh=None),
                                                              "joint", q, P, X))


def test_no_battery_leaves_the_numbers_unchanged():
    s = Scenario.generate(0, N=3)
    q, P, X = _decision(s)
    plain = evaluate(s, q, P, X)
    battery = evaluate(s.replace(battery_wh=1e6), q, P, X)
    assert plain.energy == battery.energy and "battery" not in plain.violations
    np.testing.assert_array_equal(plain.bits, battery.bits)


# --------------------------------------------------------------------------- the verdict
def test_fixed_solve_above_the_battery_is_not_ok():
    """Fixed durations: the methods minimise energy, the battery only decides feasibility:
    a capacity below the solved energy (but above the bound) gives "failed", not certified;
    one above it "success" with the battery not binding."""
    from casadi_uav.methods import get_method

    s = Scenario.generate(0)
    free_run = get_method("joint").run(s, None)
    assert free_run.status == "success"
    energy = free_run.energy  # 2.105 J measured
    lower = certified_energy_lower(s)
    assert lower < energy  # 0.266 J
    short = s.replace(battery_wh=0.5 * energy / WH)
    sol = get_method("joint").run(short, None)
    assert sol.energy == pytest.approx(energy, rel=1e-9)  # the battery does not change it
    assert sol.status == "failed" and not sol.ok
    assert sol.report.worst_constraint() == "battery"
    assert sol.report.violations["battery"] == pytest.approx(0.5 * energy, rel=1e-9)
    assert not sol.info["infeasibility_certified"]
    roomy = get_method("joint").run(s.replace(battery_wh=2.0 * energy / WH), None)
    assert roomy.status == "success" and roomy.energy == pytest.approx(energy, rel=1e-9)
    assert roomy.report.state_of_charge[-1] == pytest.approx(energy, rel=1e-9)


# --------------------------------------------------------------------------- the bound
def _bound_cases():
    paper = Scenario.generate(0)
    realistic = Scenario.preset("realistic", 0, R=0.25e9)
    return {"paper": paper, "paper-free": paper.replace(durations="free"),
            "realistic": realistic,
            "realistic-free": realistic.replace(durations="free", T_max=570.0)}


def test_bound_holds_at_feasible_points():
    """The bound is below the energy of any evaluator-accepted point we can build cheaply:
    the straight line on the grid (its flights are at least the bound's) and a brute-force
    minimum of the rotary-wing flights over two speeds."""
    for name, s in _bound_cases().items():
        lower = certified_energy_lower(s)
        assert lower is not None and lower > 0, name
        if s.free_durations:
            continue
        from casadi_uav.trajectories import straight_line

        q = straight_line(s)
        zero = (np.zeros((s.N, s.K)), np.zeros((s.N, s.M, s.M), complex))
        assert evaluate(s, q, *zero).energy >= lower, name
    s = _bound_cases()["realistic"]
    prop, D = s.propulsion, float(np.linalg.norm(s.q_end - s.q_start))
    n, t = s.N + 1, s.t_move
    V = np.linspace(0.0, s.v_max, 2001)
    best = min(k * t * prop.power(v1) + (n - k) * t * np.min(prop.power(V[V >= max(
        (D / t - k * v1) / (n - k), 0.0)])) for k in range(n) for v1 in V[::10])
    hover = prop.hover_power(s) * s.T
    assert hover + 0.99 * best <= certified_energy_lower(s) <= hover + best


def test_free_bound_is_the_max_range_energy():
    """Free durations, rotary-wing: D min_v P(v) / v (the max-range speed)."""
    s = _bound_cases()["realistic-free"]
    v = np.linspace(1e-3, s.v_max, 200001)
    per_metre = np.min(s.propulsion.power(v) / v)  # 8.83 J/m near 18 m/s
    D = float(np.linalg.norm(s.q_end - s.q_start))
    assert certified_energy_lower(s) == pytest.approx(D * per_metre, rel=1e-4)
    assert certified_energy_lower(s) <= D * per_metre


def test_plugin_propulsion_has_no_bound():
    from casadi_uav.propulsions import QuadraticPropulsion, register, unregister

    @register
    class Plain(QuadraticPropulsion):
        name = "plain-test"

    try:
        s = Scenario.generate(0, N=3, propulsion={"model": "plain-test"}, battery_wh=1e-9)
        assert certified_energy_lower(s) is None and not battery_short(s)
    finally:
        unregister("plain-test")


@pytest.mark.parametrize("case", ["paper", "paper-free", "realistic", "realistic-free"])
def test_battery_below_the_bound_is_certified(case):
    s = _bound_cases()[case]
    lower = certified_energy_lower(s)
    below = s.replace(battery_wh=(lower * (1 - 1e-6) - 2 * FEASIBILITY_TOL) / WH)
    assert battery_short(below) and certified_infeasible(below)
    d = certified_diagnosis(below)
    assert d.certified and d.battery_short and d.energy_lower == lower
    assert "battery" in d.message and "proved minimum energy" in d.message
    above = s.replace(battery_wh=lower * (1 + 1e-6) / WH)
    assert not battery_short(above)
    assert certified_infeasible(above) == certified_infeasible(s)  # as without a battery


def test_solve_with_a_battery_below_the_bound_exits_1(tmp_path, capsys):
    """The CLI: certified infeasible (not started), exit 1 with the diagnosis; a battery
    above the solved energy: success, not binding."""
    for mode in ("fixed", "free"):
        lower = certified_energy_lower(Scenario.generate(0, durations=mode))
        code, text, err = run(["solve", "--method", "joint-hd", "--battery-wh",
                               f"{0.99 * lower / WH!r}", "--durations", mode, "--no-progress"],
                              capsys)
        assert code == EXIT_FAILED, err
        assert "infeasible" in text and "proved minimum energy" in text, text
        assert "not started" in err, err
    out = tmp_path / "hd.json"
    code, _, err = run(["solve", "--method", "joint-hd", "--battery-wh", "1e-3",
                        "--no-progress", "--out", str(out)], capsys)  # 3.6 J
    assert code == EXIT_OK, err
    sol = load_solution(out)
    assert sol.status == "success" and sol.energy < 3.6
    assert sol.report.violations["battery"] == 0.0
    assert sol.report.state_of_charge[-1] == pytest.approx(3.6 - sol.energy, rel=1e-9)


@pytest.mark.slow
def test_realistic_bound_below_the_solved_energy():
    """The realistic preset, fixed and free durations: the bound is below the solved energy,
    a battery just below the bound is certified infeasible (not started), one above the
    solved energy does not bind and gives the same solve (free: the NLP is solved without
    the battery row first, and that result is kept when it is within the capacity)."""
    from casadi_uav.methods import get_method

    for name in ("realistic", "realistic-free"):
        s = _bound_cases()[name]
        sol = get_method("joint-hd").run(s, None)
        assert sol.ok, name
        lower = certified_energy_lower(s)
        assert lower < sol.energy, name
        below = get_method("joint-hd").run(s.replace(battery_wh=0.999 * lower / WH), None)
        assert below.status == "infeasible" and "not started" in below.solver_status
        capacity = 1.1 * sol.energy
        roomy = get_method("joint-hd").run(s.replace(battery_wh=capacity / WH), None)
        assert roomy.ok and roomy.report.violations["battery"] == 0.0, name
        assert roomy.report.state_of_charge[-1] > 0.05 * capacity  # not binding
        assert lower < roomy.energy, name
        assert roomy.energy == pytest.approx(sol.energy, rel=1e-9)


# --------------------------------------------------------------------------- binding
@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-free", "realistic-free"])
def test_the_battery_binds_in_the_free_nlp(name):
    """Free durations: the battery is a row of the NLP. A capacity 1e-3 above the energy of
    the solve without a battery is met with a state of charge that ends at that margin
    (the battery binds: nothing is left over but the margin; with the battery row in the
    NLP from the start, the paper's case ended "failed" at the iteration cap); a capacity
    1 % below it, above the proved bound, is not met unless at a lower local optimum (and
    is not certified: the bound proves less)."""
    from casadi_uav.methods import get_method

    s = _bound_cases()[name]
    plain = get_method("joint-hd").run(s, None)
    assert plain.status == "success"
    tight = 1.001 * plain.energy
    sol = get_method("joint-hd").run(s.replace(battery_wh=tight / WH), None)
    assert sol.status == "success" and sol.report.violations["battery"] == 0.0
    left = sol.report.state_of_charge[-1]
    assert sol.energy == pytest.approx(plain.energy, rel=1e-9)
    assert left == pytest.approx(tight - plain.energy, rel=1e-6)  # 1e-3 of the energy
    assert sol.info["battery_row"] is False
    lower = certified_energy_lower(s)
    short = 0.99 * plain.energy
    assert lower < short
    below = get_method("joint-hd").run(s.replace(battery_wh=short / WH), None)
    if below.ok:  # only as a lower local optimum the plain solve missed, within the capacity
        assert below.energy <= short * (1.0 + FEASIBILITY_TOL)
    else:  # failed, not certified infeasible (the bound proves less)
        assert below.status == "failed"
