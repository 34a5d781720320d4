"""Flights without future CSI (casadi_uav/flight, issue 19): the simulator against the
evaluator, the information model (non-anticipativity, causality), the policies' fallbacks,
the oracle against the joint NLP, flight files, the study and the commands."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import types
from collections.abc import Mapping

import numpy as np
import pytest

import casadi_uav.cli_flight as cli_flight
import casadi_uav.flight.study as study_module
from casadi_uav import Scenario, evaluate, save_scenario, solve_joint
from casadi_uav.executors import SerialExecutor
from casadi_uav.flight.planning import QuantileChannel, Replanner, horizon_scenario
from casadi_uav.flight.policies import (
    _TAKEOFF_CACHE,
    MAX_SAMPLES,
    ORACLE_STARTS,
    POLICIES,
    make_policy,
)
from casadi_uav.flight.records import flight_from_dict, flight_to_dict
from casadi_uav.flight.simulator import (
    Prior,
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
from casadi_uav.methods import METHODS
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC

#: Recorded and re-evaluated numbers are the same formulas summed in another order.
REL_TOL_REEVALUATED = 1e-9
#: IPOPT's tol 1e-9 leaves the same optimum reached twice equal to about this.
REL_TOL_SAME_OPTIMUM = 1e-7
#: A small mission: 3 slots, the paper's other parameters.
SMALL = {"N": 3}


def _true(seed: int = 0, **overrides) -> Scenario:
    return Scenario.generate(seed, **{**SMALL, **overrides})


#: Scenario overrides and policy options of the cases every policy flies: the paper's
#: models, the rotary-wing propulsion, the logistic harvester and the hybrid design.
CASES = {
    "paper": ({}, {}),
    "rotary-wing": ({"propulsion": {"model": "rotary-wing"}}, {}),
    "logistic": ({"harvester": BOSHKOVSKA_LOGISTIC}, {}),
    "hybrid": ({}, {"design": "hybrid"}),
}


def _case_options(name: str, case: str) -> dict:
    options = dict(CASES[case][1])
    if name == "open-loop":
        options["samples"] = 2
    if POLICIES[name].anticipative:
        options["starts"] = 2  # (the multi-start oracle has its own test)
    return options


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", list(POLICIES))
def test_recorded_bits_and_energy_are_the_evaluators(name, case):
    """Every policy flies every case (on main the re-planning policies could not fly a
    rotary-wing scenario: the propulsion model never reached their NLP)."""
    true = _true(1, **CASES[case][0])
    flight = fly(make_policy(name, _case_options(name, case)), true)
    assert flight.design == CASES[case][1].get("design", POLICIES[name].defaults.get(
        "design", "full-duplex"))
    report = evaluate(true, **flight.decision_fields())
    assert flight.energy == pytest.approx(report.energy, rel=REL_TOL_REEVALUATED)
    assert flight.propulsion_energy == pytest.approx(report.propulsion_energy,
                                                     rel=REL_TOL_REEVALUATED)
    np.testing.assert_allclose(flight.bits, report.bits, rtol=REL_TOL_REEVALUATED)
    np.testing.assert_allclose(flight.bits, flight.bits_per_slot.sum(axis=0),
                               rtol=REL_TOL_REEVALUATED)
    assert verify_flight(flight) == []
    assert flight.delivered == bool(np.all(report.bits >= true.R * (1 - 1e-6)))


@pytest.mark.slow
def test_oracle_flies_the_best_of_its_starts():
    """The oracle is the joint NLP on the true scenario with ORACLE_STARTS starts (the
    default, then random trajectories), flown as planned: never above the single start."""
    true = Scenario.generate(0)
    flight = fly(make_policy("oracle"), true)
    assert flight.options["starts"] == ORACLE_STARTS >= 8
    sol = solve_joint(true, starts=ORACLE_STARTS)
    assert flight.energy == pytest.approx(sol.energy, rel=REL_TOL_SAME_OPTIMUM)
    np.testing.assert_allclose(flight.q, sol.q, atol=1e-9)
    assert flight.energy <= solve_joint(true).energy * (1 + REL_TOL_SAME_OPTIMUM)
    assert flight.takeoff_plan["start"] == sol.info["start"]
    assert flight.delivered
    # the oracle never asks a device for energy it does not hold (beyond round-off)
    np.testing.assert_allclose(flight.P, flight.P_requested, rtol=1e-6, atol=1e-12)
    one = fly(make_policy("oracle", {"starts": 1}), true)
    assert one.energy == pytest.approx(solve_joint(true).energy, rel=REL_TOL_SAME_OPTIMUM)


@pytest.mark.parametrize("name", ["receding-horizon", "hedged", "hedged-hd"])
def test_policy_is_non_anticipative(name):
    """Two true scenarios equal on slots 0..n-1 give the same decisions there and the same
    q[0..n]; the twins carry different seeds (and names), which no policy is given."""
    a = _true(2, N=4)
    n = 2
    other = Scenario.generate(77, N=4)
    b = a.replace(h=np.concatenate([a.h[:n], other.h[n:]]),
                  H_si=np.concatenate([a.H_si[:n], other.H_si[n:]]),
                  extras={**a.extras, "seed": 77, "name": "the twin"})
    assert a.extras["seed"] != b.extras["seed"]
    fa, fb = fly(make_policy(name), a), fly(make_policy(name), b)
    np.testing.assert_array_equal(fa.q[: n + 1], fb.q[: n + 1])
    np.testing.assert_array_equal(fa.P[:n], fb.P[:n])
    np.testing.assert_array_equal(fa.X[:n], fb.X[:n])
    # and the futures differ, so the later slots do
    assert not np.array_equal(fa.P[n:], fb.P[n:])


def _leaves(root):
    """Every object reachable from ``root`` through attributes, mappings and sequences
    (modules, classes and functions aside)."""
    seen, stack, out = set(), [root], []
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, (type, types.ModuleType, types.FunctionType,
                                                types.BuiltinFunctionType)):
            continue
        seen.add(id(obj))
        out.append(obj)
        if isinstance(obj, (str, bytes, int, float, complex, bool, np.generic, np.ndarray)):
            continue
        if isinstance(obj, Mapping):
            stack.extend(obj.keys())
            stack.extend(obj.values())
        elif isinstance(obj, (list, tuple, set, frozenset)):
            stack.extend(obj)
        if hasattr(obj, "__dict__"):
            stack.extend(vars(obj).values())
    return out


class _Spy:
    """A policy that records everything it is given and lets ``inner`` decide."""

    def __init__(self, inner):
        self.inner, self.name, self.design = inner, inner.name, inner.design
        self.options, self.given = inner.options, []

    def begin(self, prior):
        self.given.append(prior)
        return self.inner.begin(prior)

    def act(self, obs):
        self.given.append(obs)
        return self.inner.act(obs)


@pytest.mark.parametrize("name", ["open-loop", "hedged-hd"])
def test_policy_cannot_reach_the_seed_the_extras_or_future_channels(name):
    """What a causal policy is given (the prior, the observations) holds no Scenario, no
    extras, not the seed of the draw, not its name, and of the channels only the slot's own
    (on main, the mission's template carried the true scenario's extras, seed included: with
    Scenario.generate(seed) it gave the true channels bit for bit)."""
    secret_seed, secret_name = 918273, "secret-draw"
    true = Scenario.generate(secret_seed, N=3, extras={"name": secret_name})
    spy = _Spy(make_policy(name, {"samples": 2} if name == "open-loop" else None))
    fly(spy, true, sample_seed=0)
    assert len(spy.given) == 1 + true.N
    for i, given in enumerate(spy.given):
        leaves = _leaves(given)
        assert not [x for x in leaves if isinstance(x, Scenario)]
        assert not [x for x in leaves if isinstance(x, Mapping) and "seed" in x]
        assert secret_seed not in [x for x in leaves if isinstance(x, (int, np.integer))
                                   and not isinstance(x, bool)]
        assert not [x for x in leaves if isinstance(x, str) and secret_name in x]
        arrays = [x for x in leaves if isinstance(x, np.ndarray) and np.iscomplexobj(x)]
        shown = set()  # the slots whose true channels this object holds
        for n in range(true.N):
            for arr in arrays:
                if arr.shape == true.h[n].shape and np.array_equal(arr, true.h[n]):
                    shown.add(n)
                if arr.shape == true.h.shape and np.array_equal(arr, true.h):
                    shown.add(-1)
        assert shown == (set() if i == 0 else {i - 1})
    prior = spy.given[0]
    with pytest.raises(AttributeError):
        prior.extras  # noqa: B018
    assert prior.scenario(true.h, true.H_si).extras == {}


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

    name, design, options = "greedy", "full-duplex", {}

    def begin(self, prior):
        self.s = prior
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
    q0 = policy.begin(Prior.of(true))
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


@pytest.mark.slow
def test_study_reflies_every_flight_and_replaces_tampered_ones(tmp_path):
    out = str(tmp_path / "study")
    policies = parse_policies("oracle,receding-horizon")
    kw = {"overrides": {"N": 3}, "executor": SerialExecutor()}
    first = fly_study(out, policies, [0, 1], 1, **kw)
    assert first.flown == 4 and first.reused == 0 and first.replaced == 0
    assert {r["policy"] for r in first.summary} == {"oracle", "receding-horizon"}
    oracle_row = next(r for r in first.summary if r["policy"] == "oracle")
    assert oracle_row["ratio_median"] == 1.0 and oracle_row["delivery_rate"] == 1.0
    again = fly_study(out, policies, [0, 1], 1, **kw)  # flown again, reproduced bit for bit
    assert again.flown == 4 and again.reused == 4 and again.replaced == 0
    assert _untimed(again.summary) == _untimed(first.summary)
    path = flight_path(out, "receding-horizon", 1, 0)
    obj = read_json(path)
    obj["bits"] = [b + 10 for b in obj["bits"]]
    write_json(path, obj)
    third = fly_study(out, policies, [0, 1], 1, **kw)
    assert third.flown == 4 and third.reused == 3 and third.replaced == 1
    assert _untimed(third.summary) == _untimed(first.summary)  # flown again: same flight
    assert read_json(path)["bits"] != obj["bits"]  # the tampered file was replaced
    with pytest.raises(ValueError, match="another configuration"):
        fly_study(out, policies, [0, 1], 2, **kw)


def _forge(path, source, **changes):
    """Write the flight file ``source`` (a JSON object) to ``path`` with ``changes``."""
    write_json(path, {**source, **changes})


@pytest.mark.slow
def test_forged_self_consistent_flights_are_never_reported(tmp_path):
    """Issue 26, defect 6: a flight file with the oracle's decisions under open-loop's name
    (every number the evaluator's), an oracle flight with open-loop's decisions, re-plan
    times of 1e-6 s and 50 forged fallbacks pass every check a reader can make; the study
    reports none of them (on main they were reused: open-loop 100 % delivered, the oracle
    above open-loop, "0 ms" re-plans, 50 fallbacks)."""
    out = str(tmp_path / "study")
    policies = parse_policies("oracle,open-loop:2,receding-horizon")
    kw = {"overrides": {"N": 3}, "executor": SerialExecutor()}
    first = fly_study(out, policies, [0, 1], 1, **kw)
    rows = {r["policy"]: r for r in first.summary}
    assert rows["open-loop-S2"]["delivery_rate"] < 1.0  # else (a) below proves nothing
    options = {label: e["options"] for label, e in first.config["policies"].items()}
    oracle0 = read_json(flight_path(out, "oracle", 0, 0))
    open1 = read_json(flight_path(out, "open-loop-S2", 1, 0))
    # (a) the oracle's flight as open-loop's, (b) open-loop's flight as the oracle's
    _forge(flight_path(out, "open-loop-S2", 0, 0), oracle0, policy="open-loop",
           options=options["open-loop-S2"])
    _forge(flight_path(out, "oracle", 1, 0), open1, policy="oracle",
           options=options["oracle"])
    # (c) re-plan times of 1e-6 s, (d) 50 fallbacks
    rh0, rh1 = (read_json(flight_path(out, "receding-horizon", s, 0)) for s in (0, 1))
    _forge(flight_path(out, "receding-horizon", 0, 0), rh0,
           replan_times=[1e-6] * 3, replan_cpu_times=[1e-6] * 3)
    _forge(flight_path(out, "receding-horizon", 1, 0), rh1,
           slots=[{"fallback": True, "plan_status": "failed"}] * 50)
    for path in (flight_path(out, "open-loop-S2", 0, 0), flight_path(out, "oracle", 1, 0),
                 flight_path(out, "receding-horizon", 0, 0),
                 flight_path(out, "receding-horizon", 1, 0)):  # each passes the checks
        assert verify_flight(flight_from_dict(read_json(path))) == []
    again = fly_study(out, policies, [0, 1], 1, **kw)
    # (c) has the true decisions (its times are measured again, never compared)
    assert again.flown == 6 and again.replaced == 3 and again.reused == 3
    assert _untimed(again.summary) == _untimed(first.summary)
    rh = next(r for r in again.summary if r["policy"] == "receding-horizon")
    assert rh["fallbacks"] == rows["receding-horizon"]["fallbacks"] < 50
    times = [t for f in again.flights["receding-horizon"].values() for t in f.replan_times]
    assert 1e-6 not in times and rh["replan_median"] == float(np.median(times))
    for label in ("open-loop-S2", "oracle", "receding-horizon"):  # the files: replaced
        for seed in (0, 1):
            obj = read_json(flight_path(out, label, seed, 0))
            assert obj["policy"] == again.config["policies"][label]["name"]
            assert 1e-6 not in obj["replan_times"] and len(obj["slots"]) == 3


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


@pytest.mark.slow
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
    # issue 26, defect 10: every count option of a policy has an upper bound, checked first
    (["fly", "--policy", "open-loop", "--samples", "65", "--out", "X"],
     f"--samples: 65 is above the bound {MAX_SAMPLES} of --samples"),
    (["fly-study", "--policies", "hedged:99999999999999999999", "--quick", "--out", "X"],
     f"'hedged:99999999999999999999': the samples after ':' must be an integer in "
     f"[1, {MAX_SAMPLES}]"),
    (["fly-study", "--policies", "hedged:" + "9" * 5000, "--quick", "--out", "X"],
     "(5000 digits)': the samples after ':'"),
    # issue 26, defect 8: what a policy cannot fly is refused before flying, named
    (["fly", "--policy", "open-loop", "--samples", "40", "--N", "128", "--out", "X"],
     "policy open-loop cannot fly this scenario: its plans have samples x N = 40 x 128"),
    (["fly-study", "--policies", "oracle,open-loop:40", "--N", "128", "--n-seeds", "1",
      "--realizations", "1", "--out", "X"], "samples x N = 40 x 128 = 5120 slots"),
    # issue 27, item 3: the mission preset of fly
    (["fly", "--policy", "hedged", "--preset", "paper", "--out", "X"],
     "argument --preset: invalid choice: 'paper'"),
    (["fly", "--policy", "hedged", "--preset", "realistic", "--scenario-file", "T.json",
      "--out", "X"], "--preset and --scenario-file exclude each other"),
    (["fly", "--policy", "hedged", "--R", "1e8", "--scenario-file", "T.json", "--out", "X"],
     "--R applies to a generated scenario, not with --scenario-file"),
    (["fly", "--policy", "hedged", "--preset", "realistic", "--R", "0", "--out", "X"],
     "argument --R: '0' must be a finite number > 0"),
    (["fly", "--policy", "hedged", "--preset", "realistic", "--R", "nan", "--out", "X"],
     "argument --R: 'nan' must be a finite number > 0"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    args = [a if a != "X" else str(tmp_path / "out") for a in args]
    r = _cli(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    for name in ("study.json", "flight.json", "flights"):  # refused before anything flew
        assert not (tmp_path / "out" / name).exists()


@pytest.mark.slow
def test_cli_fly_seed_and_scenario_file_exclude_each_other(tmp_path):
    """Rough edge of issue 26: --seed beside --scenario-file was silently ignored."""
    scenario_file = tmp_path / "true.json"
    save_scenario(_true(2), scenario_file)
    r = _cli("fly", "--policy", "hedged", "--scenario-file", str(scenario_file), "--seed",
             "3", "--out", str(tmp_path / "out"), "--no-progress")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--seed and --scenario-file exclude each other" in lines[0]
    assert not (tmp_path / "out" / "flight.json").exists()


def test_cli_fly_refuses_free_durations_before_flying(tmp_path):
    """A flight keeps the fixed time grid: a true scenario with free durations is refused
    (exit 2, one line naming why), nothing flown."""
    scenario_file = tmp_path / "free.json"
    save_scenario(Scenario.preset("realistic", 0, R=1e8, N=3, durations="free"), scenario_file)
    r = _cli("fly", "--policy", "hedged-hd", "--scenario-file", str(scenario_file), "--out",
             str(tmp_path / "out"), "--no-progress")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "policy hedged-hd cannot fly this scenario: its durations " \
        "are free" in lines[0], r.stderr
    assert not (tmp_path / "out" / "flight.json").exists()


@pytest.mark.slow
def test_cli_fly_realistic_preset(tmp_path):
    """Issue 27, item 3: ``fly --preset realistic`` flies the preset's draw of --seed with
    --R (rotary-wing, 915 MHz, kilojoules): the flight is the preset's scenario and the
    evaluator verifies it; its energy is within 5 % of the (full-duplex) oracle's."""
    r = _cli("fly", "--policy", "hedged-hd", "--preset", "realistic", "--seed", "1", "--N",
             "3", "--R", "1e8", "--out", str(tmp_path / "out"), "--no-progress")
    assert r.returncode == 0, r.stderr
    back = flight_from_dict(read_json(tmp_path / "out" / "flight.json"))
    assert back.scenario.equals(Scenario.preset("realistic", 1, R=1e8, N=3))
    assert verify_flight(back) == [] and back.delivered
    assert abs(back.energy / back.oracle_energy - 1) < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("name", ["open-loop", "receding-horizon", "hedged"])
def test_cli_fly_rotary_wing_scenario_file(tmp_path, name):
    """Issue 25 / 26 (defect 8): the re-planning policies fly a rotary-wing scenario file
    (on main: exit 1 after starting, "this solver was built for 'quadratic'")."""
    scenario_file = tmp_path / "rotary.json"
    true = _true(2, propulsion={"model": "rotary-wing"})
    save_scenario(true, scenario_file)
    r = _cli("fly", "--policy", name, *(["--samples", "2"] if name == "open-loop" else []),
             "--scenario-file", str(scenario_file), "--out", str(tmp_path / "out"),
             "--no-progress")
    assert r.returncode == 0, r.stderr
    back = flight_from_dict(read_json(tmp_path / "out" / "flight.json"))
    assert back.scenario.equals(true) and verify_flight(back) == []


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hedged", "oracle-hd"])
def test_cli_fly_certified_infeasible_demand_answers_as_solve(tmp_path, name):
    """Issue 26, defect 9: R = 1e9 bit is certified infeasible; ``fly`` answers as ``solve``
    (the two-line diagnosis, exit 1) and flies nothing (on main: exit 0, "ratio 180.700")."""
    scenario_file = tmp_path / "huge.json"
    save_scenario(Scenario.generate(0, R=1e9), scenario_file)
    r = _cli("fly", "--policy", name, "--scenario-file", str(scenario_file), "--out",
             str(tmp_path / "out"), "--no-progress")
    assert r.returncode == 1, r.stdout + r.stderr
    solve = _cli("solve", "--method", "joint", "--scenario-file", str(scenario_file))
    assert solve.returncode == 1
    diagnosis = [line for line in solve.stdout.splitlines()
                 if line.startswith(("Infeasible (certified)", "Common fraction"))]
    assert len(diagnosis) == 2
    lines = r.stdout.splitlines()
    assert diagnosis[0] in lines  # the certified verdict, word for word
    assert any(line.startswith("Common fraction of R:") for line in lines)
    assert "certified" in r.stderr and "nothing flown" in r.stderr
    assert not (tmp_path / "out" / "flight.json").exists()


@pytest.mark.slow
def test_cli_quick_study_runs_and_resumes(tmp_path):
    out = tmp_path / "study"
    r = _cli("fly-study", "--quick", "--serial", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "12 flights flown; stored flights: 0 reproduced bit for bit, 0 replaced" in \
        r.stdout
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert [row["policy"] for row in summary] == ["oracle", "oracle-hd", "open-loop",
                                                  "receding-horizon", "hedged", "hedged-hd"]
    for name in ("energy_ratio.png", "flight_slots.png", "summary.csv", "flights.csv"):
        assert (out / name).exists()
    assert "failed re-plans" in r.stdout.splitlines()[0]
    r = _cli("fly-study", "--quick", "--serial", "--out", str(out), "--no-progress",
             "--no-figures")
    assert r.returncode == 0, r.stderr
    assert "12 flights flown; stored flights: 12 reproduced bit for bit, 0 replaced" in \
        r.stdout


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


@pytest.mark.slow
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
    row = next(r for r in first.summary if r["policy"] == "receding-horizon")
    assert row["flights"] == 1 and row["failed_flights"] == 1 and row["status"] == "ok"
    monkeypatch.setattr(study_module, "fly", original)
    again = fly_study(out, policies, [0, 1], 1, **kw)
    assert again.flown == 4 and again.reused == 3 and not again.failed
    assert not os.path.exists(failed_file)


def test_policy_whose_every_flight_raises_is_reported_failed(tmp_path, monkeypatch):
    """Issue 26, defect 10: a policy all of whose flights raise keeps its summary row, marked
    failed (on main it was dropped from the summary and the table)."""
    original = study_module.fly

    def crash(policy, true, **kw):
        if policy.name == "receding-horizon":
            raise RuntimeError("solver crashed")
        return original(policy, true, **kw)

    monkeypatch.setattr(study_module, "fly", crash)
    study = fly_study(str(tmp_path / "study"), parse_policies("oracle,receding-horizon"),
                      [0, 1], 1, overrides={"N": 3}, executor=SerialExecutor())
    row = next(r for r in study.summary if r["policy"] == "receding-horizon")
    assert (row["flights"], row["failed_flights"], row["status"]) == (0, 2, "failed")
    summary = read_json(tmp_path / "study" / "summary.json")["summary"]
    assert [r["policy"] for r in summary] == ["oracle", "receding-horizon"]
    table = cli_flight._table(study.summary).splitlines()
    assert "receding-horizon" in table[2] and "failed: all 2 flight(s) raised" in table[2]


def test_study_table_shows_the_failed_replans(tmp_path, monkeypatch):
    """The CLI table has the re-plans that failed and fell back (``fallbacks``)."""
    calls = []
    original = Replanner.plan

    def failing(self, scenarios, **kw):
        plan = original(self, scenarios, **kw)
        calls.append(1)
        if len(calls) == 3:
            plan.feasible = plan.converged = False
        return plan

    monkeypatch.setattr(Replanner, "plan", failing)
    study = fly_study(str(tmp_path / "study"), parse_policies("oracle,receding-horizon"),
                      [0], 1, overrides={"N": 3}, executor=SerialExecutor())
    row = next(r for r in study.summary if r["policy"] == "receding-horizon")
    assert row["fallbacks"] == 1
    table = cli_flight._table(study.summary).splitlines()
    assert table[0].split()[-3:] == ["failed", "re-plans", "raised"]
    assert table[2].split()[-2:] == ["1", "0"]


def test_flight_reader_checks_what_a_file_claims(tmp_path):
    true = _true(6)
    obj = json.loads(json.dumps(flight_to_dict(fly(make_policy("hedged-hd"), true))))
    back = flight_from_dict(obj)
    assert back.read_back and verify_flight(back) == []
    with pytest.raises(ValueError, match="read from a file"):
        study_module.flight_rows({"hedged-hd": {(6, 0): back}}, ["hedged-hd"])
    full = {k: v for k, v in obj.items() if k != "alpha"}
    with pytest.raises(ValueError, match="flies 'half-duplex'"):  # the design of its options
        flight_from_dict({**full, "design": "full-duplex"})
    with pytest.raises(ValueError, match="no field 'alpha'"):
        flight_from_dict({**obj, "design": "full-duplex",
                          "options": {**obj["options"], "design": "full-duplex"}})
    with pytest.raises(ValueError, match="no slot split"):
        flight_from_dict({**obj, "alpha": [1.5] * true.N})
    with pytest.raises(ValueError, match="samples"):
        flight_from_dict({**obj, "options": {**obj["options"], "samples": 10 ** 20}})
    with pytest.raises(ValueError, match="has no option"):
        flight_from_dict({**obj, "options": {**obj["options"], "seed": 3}})
    hybrid = json.loads(json.dumps(flight_to_dict(fly(make_policy("hedged", {
        "design": "hybrid"}), true))))
    assert flight_from_dict(hybrid).design == "hybrid"
    bad = np.array(hybrid["fractions"])
    bad[0] = [0.5, 0.5, 0.5]
    with pytest.raises(ValueError, match="no slot split"):
        flight_from_dict({**hybrid, "fractions": bad.tolist()})


def test_policy_check_names_what_it_cannot_fly(monkeypatch):
    """Issue 26, defect 8: what a policy cannot fly is refused before flying, named: the
    models its design's joint NLP takes, the size of its plans (samples x N slots)."""
    rotary = _true(0, propulsion={"model": "rotary-wing"})
    for name in POLICIES:
        POLICIES[name].check(rotary)  # every policy takes it now
    monkeypatch.setitem(METHODS, "joint", dataclasses.replace(
        METHODS["joint"], propulsion_needs=("quadratic flight energy",)))
    with pytest.raises(ValueError, match="policy hedged cannot fly.*'rotary-wing'"):
        POLICIES["hedged"].check(rotary)
    POLICIES["hedged-hd"].check(rotary)  # joint-hd takes it
    big = Scenario.generate(0, N=128)
    with pytest.raises(ValueError, match="samples x N = 40 x 128 = 5120 slots"):
        POLICIES["open-loop"].check(big, {"samples": 40})
    POLICIES["open-loop"].check(big, {"samples": 32})  # 4096 slots: the limit
    with pytest.raises(ValueError, match=rf"samples = 65 must be an integer in \[1, "
                       rf"{MAX_SAMPLES}\]"):
        POLICIES["open-loop"].check(big, {"samples": 65})
    with pytest.raises(ValueError, match="starts"):
        make_policy("oracle", {"starts": 0})
    with pytest.raises(ValueError, match="start = 'hot'"):
        make_policy("hedged", {"start": "hot"})
