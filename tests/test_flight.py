"""Flights without future CSI (casadi_uav/flight, issue 19): the simulator against the
evaluator, the information model (non-anticipativity, causality), the policies' fallbacks,
the oracle against the joint NLP, flight files, the study and the commands."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import casadi_uav.flight.study as study_module
from casadi_uav import Scenario, evaluate, save_scenario, solve_joint
from casadi_uav.executors import SerialExecutor
from casadi_uav.flight.planning import QuantileChannel, Replanner, horizon_scenario
from casadi_uav.flight.policies import _TAKEOFF_CACHE, POLICIES, make_policy
from casadi_uav.flight.records import flight_from_dict, flight_to_dict
from casadi_uav.flight.simulator import (
    Mission,
    SlotAction,
    SlotObservation,
    fly,
    revealed_gains,
    verify_flight,
)
from casadi_uav.flight.study import (
    flight_path,
    fly_study,
    parse_policies,
    study_scenario,
)
from casadi_uav.io import read_json, write_json

#: Recorded and re-evaluated numbers are the same formulas summed in another order.
REL_TOL_REEVALUATED = 1e-9
#: IPOPT's tol 1e-9 leaves the same optimum reached twice equal to about this.
REL_TOL_SAME_OPTIMUM = 1e-7
#: A small mission: 3 slots, the paper's other parameters.
SMALL = {"N": 3}


def _true(seed: int = 0, **overrides) -> Scenario:
    return Scenario.generate(seed, **{**SMALL, **overrides})


@pytest.mark.parametrize("name", list(POLICIES))
def test_recorded_bits_and_energy_are_the_evaluators(name):
    true = _true(1)
    flight = fly(make_policy(name, {"samples": 2} if name == "open-loop" else None), true)
    report = evaluate(true, **flight.decision_fields())
    assert flight.energy == pytest.approx(report.energy, rel=REL_TOL_REEVALUATED)
    assert flight.propulsion_energy == pytest.approx(report.propulsion_energy,
                                                     rel=REL_TOL_REEVALUATED)
    np.testing.assert_allclose(flight.bits, report.bits, rtol=REL_TOL_REEVALUATED)
    np.testing.assert_allclose(flight.bits, flight.bits_per_slot.sum(axis=0),
                               rtol=REL_TOL_REEVALUATED)
    assert verify_flight(flight) == []
    assert flight.delivered == bool(np.all(report.bits >= true.R * (1 - 1e-6)))


def test_oracle_flies_the_joint_optimum_of_the_true_scenario():
    true = Scenario.generate(0)
    flight = fly(make_policy("oracle"), true)
    sol = solve_joint(true)
    assert flight.energy == pytest.approx(sol.energy, rel=REL_TOL_SAME_OPTIMUM)
    np.testing.assert_allclose(flight.q, sol.q, atol=1e-9)
    assert flight.delivered
    # the oracle never asks a device for energy it does not hold (beyond round-off)
    np.testing.assert_allclose(flight.P, flight.P_requested, rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("name", ["receding-horizon", "hedged", "hedged-hd"])
def test_policy_is_non_anticipative(name):
    """Two true scenarios equal on slots 0..n-1 give the same decisions there and the same
    q[0..n]."""
    a = _true(2, N=4)
    n = 2
    other = Scenario.generate(77, N=4)
    b = a.replace(h=np.concatenate([a.h[:n], other.h[n:]]),
                  H_si=np.concatenate([a.H_si[:n], other.H_si[n:]]))
    fa, fb = fly(make_policy(name), a), fly(make_policy(name), b)
    np.testing.assert_array_equal(fa.q[: n + 1], fb.q[: n + 1])
    np.testing.assert_array_equal(fa.P[:n], fb.P[:n])
    np.testing.assert_array_equal(fa.X[:n], fb.X[:n])
    # and the futures differ, so the later slots do
    assert not np.array_equal(fa.P[n:], fb.P[n:])


def test_same_flight_from_same_inputs():
    true = _true(3)
    fa = fly(make_policy("receding-horizon", {"future": "sampled", "samples": 2}), true,
             sample_seed=5)
    fb = fly(make_policy("receding-horizon", {"future": "sampled", "samples": 2}), true,
             sample_seed=5)
    np.testing.assert_array_equal(fa.P, fb.P)
    np.testing.assert_array_equal(fa.q, fb.q)
    fc = fly(make_policy("receding-horizon", {"future": "sampled", "samples": 2}), true,
             sample_seed=6)
    assert not np.array_equal(fa.P, fc.P)


class _Greedy:
    """A policy that asks every device for 1 W in every slot and beams 0.5 W."""

    name, design, anticipative, options = "greedy", "full-duplex", False, {}

    def begin(self, mission):
        self.s = mission.template
        return np.zeros(2)

    def act(self, obs):
        M = self.s.M
        return SlotAction(P=np.ones(self.s.K), X=0.5 / M * np.eye(M), q_next=np.zeros(2))


def test_device_never_spends_more_than_it_holds():
    true = _true(4)
    flight = fly(_Greedy(), true)
    assert np.all(flight.P < flight.P_requested)  # 1 W is far more than any device holds
    assert np.all(flight.stored_energy >= -1e-12)
    # what it sends is exactly what it holds: it ends every slot empty
    np.testing.assert_allclose(flight.stored_energy, 0.0, atol=1e-12)
    report = evaluate(true, **flight.decision_fields())
    assert report.violations["energy_causality"] <= 1e-12
    np.testing.assert_allclose(report.spent, flight.spent, rtol=REL_TOL_REEVALUATED)
    assert verify_flight(flight) == []


def test_next_hover_point_out_of_reach_is_moved_onto_the_reachable_disc():
    true = _true(4, v_max=0.1)

    class Far(_Greedy):
        def act(self, obs):
            a = super().act(obs)
            return SlotAction(P=a.P, X=a.X, q_next=np.array([50.0, 50.0]))

    flight = fly(Far(), true)
    steps = np.linalg.norm(np.diff(flight.q, axis=0), axis=1)
    assert np.all(steps <= true.v_max * true.t_move * (1 + 1e-9))


def test_failed_replan_falls_back_to_the_previous_plan(monkeypatch):
    true = _true(5, N=4)
    calls = []
    original = Replanner.plan

    def failing(self, scenarios, **kw):
        plan = original(self, scenarios, **kw)
        calls.append(scenarios[0].N)
        if len(calls) == 3:  # the re-plan of slot 1 (after take-off and slot 0)
            plan.feasible = False
        return plan

    monkeypatch.setattr(Replanner, "plan", failing)
    policy = make_policy("receding-horizon")
    flight = fly(policy, true)
    assert [s["fallback"] for s in flight.slots] == [False, True, False, False]
    assert flight.slots[1]["plan_status"] == "failed"
    assert len(flight.replan_times) == true.N  # the flight went on to its end
    assert verify_flight(flight) == []


def test_fallback_applies_the_previous_plans_slot():
    true = _true(5, N=4)
    policy = make_policy("receding-horizon")
    q0 = policy.begin(Mission.of(true))
    assert q0.shape == (2,)
    previous = policy.previous
    policy.replanner.plan = lambda *a, **k: _failed(previous)
    obs = SlotObservation(n=0, h=true.h[0], H_si=true.H_si[0], q=q0,
                          stored_energy=np.zeros(true.K), delivered=np.zeros(true.K))
    action = policy.act(obs)
    np.testing.assert_array_equal(action.P, previous.P[0, 0])
    np.testing.assert_array_equal(action.q_next, previous.q[1])
    assert action.info["fallback"]


def _failed(plan):
    return dataclasses.replace(plan, feasible=False, converged=False)


def test_quantile_channels_order_the_gains():
    true = _true(0)
    model = QuantileChannel(true.channel_statistics(), [0.1, 0.5, 0.9])
    zf = [np.exp(np.mean(np.log(revealed_gains(model.channel(p)[0])["zf_gain"])))
          for p in (0.1, 0.5, 0.9)]
    assert zf[0] < zf[1] < zf[2]
    h, H_si = model.future(1, 2, 3)
    assert h.shape == (3, 2, true.K, true.M) and H_si.shape == (3, 2, true.M, true.M)


def test_horizon_scenario_keeps_the_slot_length():
    true = Scenario.generate(0)
    hs = horizon_scenario(true, true.h[5:], true.H_si[5:], q_start=np.array([0.1, 0.2]))
    assert hs.N == 3 and hs.slot_time == pytest.approx(true.slot_time, rel=1e-15)
    np.testing.assert_array_equal(hs.q_start, [0.1, 0.2])


def test_flight_file_round_trip_and_tampering_is_found(tmp_path):
    true = _true(6)
    flight = fly(make_policy("hedged"), true)
    path = tmp_path / "flight.json"
    write_json(path, flight_to_dict(flight))
    back = flight_from_dict(read_json(path))
    assert verify_flight(back) == []
    assert back.scenario.equals(true)
    np.testing.assert_array_equal(back.X, flight.X)
    obj = read_json(path)
    obj["energy"] *= 0.5
    assert verify_flight(flight_from_dict(obj))
    obj = read_json(path)
    obj["P"][0][0] += 1.0
    assert verify_flight(flight_from_dict(obj))
    obj = read_json(path)
    del obj["q"]
    with pytest.raises(ValueError, match="'q'"):
        flight_from_dict(obj)


def test_study_resumes_and_reflies_tampered_flights(tmp_path):
    out = str(tmp_path / "study")
    policies = parse_policies("oracle,receding-horizon")
    kw = {"overrides": {"N": 3}, "executor": SerialExecutor()}
    first = fly_study(out, policies, [0, 1], 1, **kw)
    assert first.flown == 4 and first.reused == 0
    assert {r["policy"] for r in first.summary} == {"oracle", "receding-horizon"}
    oracle_row = next(r for r in first.summary if r["policy"] == "oracle")
    assert oracle_row["ratio_median"] == 1.0 and oracle_row["delivery_rate"] == 1.0
    again = fly_study(out, policies, [0, 1], 1, **kw)
    assert again.flown == 0 and again.reused == 4
    assert again.summary == first.summary
    path = flight_path(out, "receding-horizon", 1, 0)
    obj = read_json(path)
    obj["bits"] = [b + 10 for b in obj["bits"]]
    write_json(path, obj)
    third = fly_study(out, policies, [0, 1], 1, **kw)
    assert third.flown == 1 and third.reused == 3
    assert _untimed(third.summary) == _untimed(first.summary)  # flown again: same flight
    with pytest.raises(ValueError, match="another configuration"):
        fly_study(out, policies, [0, 1], 2, **kw)


def _untimed(rows):
    return [{k: v for k, v in r.items() if not k.startswith("replan")} for r in rows]


def test_study_scenario_realization_zero_is_the_generated_one():
    assert study_scenario(3, 0, {"N": 4}).equals(Scenario.generate(3, N=4))
    r1 = study_scenario(3, 1, {"N": 4})
    assert np.array_equal(r1.devices, Scenario.generate(3, N=4).devices)
    assert not np.array_equal(r1.h, Scenario.generate(3, N=4).h)


def test_parse_policies():
    entries = parse_policies("oracle,open-loop:4,receding-horizon:2,hedged")
    assert [e.label for e in entries] == ["oracle", "open-loop-S4", "receding-horizon-S2",
                                          "hedged"]
    assert entries[2].options == {"samples": 2, "future": "sampled"}
    with pytest.raises(ValueError, match="unknown policy"):
        parse_policies("oracle,nope")
    with pytest.raises(ValueError, match="twice"):
        parse_policies("oracle,oracle")
    with pytest.raises(ValueError, match="no planning samples"):
        parse_policies("oracle:3")


def _cli(*args, cwd=None):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "casadi_uav", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=600)


def test_cli_fly_writes_the_flight_and_is_reproducible(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        r = _cli("fly", "--policy", "receding-horizon", "--seed", "2", "--N", "3", "--out",
                 str(out), "--no-progress")
        assert r.returncode == 0, r.stderr
    obj = json.loads((a / "flight.json").read_text())
    for key in ("scenario", "policy", "options", "q", "P", "X", "energy",
                "propulsion_energy", "bits", "delivered", "shortfall", "replan_times",
                "oracle_energy"):
        assert key in obj
    assert set(obj["X"]) == {"real", "imag"}
    assert obj["oracle_energy"] == pytest.approx(
        solve_joint(Scenario.generate(2, N=3)).energy, rel=REL_TOL_SAME_OPTIMUM)
    other = json.loads((b / "flight.json").read_text())
    assert obj["P"] == other["P"] and obj["q"] == other["q"]
    # a scenario file gives the same flight as the seed it was generated from
    scenario_file = tmp_path / "true.json"
    save_scenario(Scenario.generate(2, N=3), scenario_file)
    c = tmp_path / "c"
    r = _cli("fly", "--policy", "receding-horizon", "--scenario-file", str(scenario_file),
             "--out", str(c), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert json.loads((c / "flight.json").read_text())["P"] == obj["P"]


@pytest.mark.parametrize("args, needle", [
    (["fly", "--policy", "nope", "--out", "X"], "--policy"),
    (["fly", "--policy", "oracle", "--samples", "3", "--out", "X"], "--samples"),
    (["fly", "--policy", "oracle", "--scenario-file", "/nonexistent.json", "--out", "X"],
     "nonexistent"),
    (["fly-study", "--policies", "oracle,nope", "--out", "X"], "nope"),
    (["fly-study", "--n-seeds", "0", "--out", "X"], "--n-seeds"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    args = [a if a != "X" else str(tmp_path / "out") for a in args]
    r = _cli(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_cli_quick_study_runs_and_resumes(tmp_path):
    out = tmp_path / "study"
    r = _cli("fly-study", "--quick", "--serial", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "12 flights flown, 0 read back" in r.stdout
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert [row["policy"] for row in summary] == ["oracle", "oracle-hd", "open-loop",
                                                  "receding-horizon", "hedged", "hedged-hd"]
    for name in ("energy_ratio.png", "flight_slots.png", "summary.csv", "flights.csv"):
        assert (out / name).exists()
    r = _cli("fly-study", "--quick", "--serial", "--out", str(out), "--no-progress",
             "--no-figures")
    assert r.returncode == 0, r.stderr
    assert "0 flights flown, 12 read back and verified" in r.stdout


def test_takeoff_plan_is_shared_by_flights_of_one_mission():
    """An open-loop plan depends on what is known before take-off only: two true channel
    draws of one mission fly the same plan, and the cached plan is the one planned anew."""
    a, b = study_scenario(0, 0, SMALL), study_scenario(0, 1, SMALL)
    fa = fly(make_policy("open-loop", {"samples": 2}), a)
    fb = fly(make_policy("open-loop", {"samples": 2}), b)
    np.testing.assert_array_equal(fa.q, fb.q)
    np.testing.assert_array_equal(fa.P_requested, fb.P_requested)
    _TAKEOFF_CACHE.clear()
    fc = fly(make_policy("open-loop", {"samples": 2}), b)
    np.testing.assert_array_equal(fc.P, fb.P)
    assert fc.energy == fb.energy


def test_study_keeps_going_when_a_flight_raises(tmp_path, monkeypatch):
    out = str(tmp_path / "study")
    policies = parse_policies("oracle,receding-horizon")
    original = study_module.fly

    def crash_on_seed_1(policy, true, **kw):
        if policy.name == "receding-horizon" and true.extras.get("seed") == 1:
            raise RuntimeError("solver crashed")
        return original(policy, true, **kw)

    monkeypatch.setattr(study_module, "fly", crash_on_seed_1)
    kw = {"overrides": {"N": 3}, "executor": SerialExecutor()}
    first = fly_study(out, policies, [0, 1], 1, **kw)
    assert first.flown == 3 and len(first.failed) == 1
    assert "solver crashed" in first.failed[0]["error"]
    failed_file = flight_path(out, "receding-horizon", 1, 0).removesuffix(".json") + \
        ".failed.json"
    assert os.path.exists(failed_file)
    assert next(r for r in first.summary if r["policy"] == "receding-horizon")["flights"] == 1
    monkeypatch.setattr(study_module, "fly", original)
    again = fly_study(out, policies, [0, 1], 1, **kw)
    assert again.flown == 1 and again.reused == 3 and not again.failed
    assert not os.path.exists(failed_file)
