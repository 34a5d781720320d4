"""Property-based tests (hypothesis, derandomized): solvers never crash or lie; corrupted
scenario files give a ValueError naming the field; same inputs give bit-identical outputs.

Every ``@settings`` is derandomized with an explicit ``max_examples`` and no example database,
so the default run tries the same cases every time (numbers per test in ``*_EXAMPLES``).
"""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from casadi_uav import Scenario, evaluate
from casadi_uav.bounds import certified_bits_upper, trajectory_possible
from casadi_uav.diagnosis import diagnose
from casadi_uav.io import (
    REQUIRED_FIELDS,
    SCALAR_FIELDS,
    ScenarioFileError,
    load_scenario,
    scenario_to_dict,
)
from casadi_uav.joint import solve_joint
from casadi_uav.sca import solve_sca
from casadi_uav.solution import FEASIBILITY_TOL, STATUSES, Solution

#: Hypothesis examples of the solve_joint property.
JOINT_EXAMPLES = 30
#: Hypothesis examples of the solve_sca property (each SCA run costs many conic solves).
SCA_EXAMPLES = 8
#: Hypothesis examples of the solve_sca property at the full sizes (M <= 6, N <= 12).
SCA_LARGE_EXAMPLES = 3
#: Hypothesis examples of the scenario-file corruption property.
CORRUPTION_EXAMPLES = 300
#: Outer/inner caps of the SCA runs in the property (keeps the file fast; a capped run must
#: still return an honest status).
SCA_MAX_OUTER = 2
SCA_MAX_INNER = 5

COMMON_SETTINGS = dict(derandomize=True, database=None, deadline=None,
                       suppress_health_check=[HealthCheck.too_slow,
                                              HealthCheck.function_scoped_fixture])


@st.composite
def scenarios(draw, max_m: int = 6, max_n: int = 12) -> Scenario:
    """Random valid scenarios: K <= M <= max_m, N <= max_n, physical parameters in sensible
    ranges around Section V (some have a speed limit too low to reach q_uf: honest
    infeasibility, not filtered out)."""
    M = draw(st.integers(1, max_m))
    K = draw(st.integers(1, M))
    N = draw(st.integers(1, max_n))
    seed = draw(st.integers(0, 2**16))
    params = dict(
        T=draw(st.floats(5.0, 200.0)),
        B=draw(st.floats(1.0, 50.0)),
        L=draw(st.floats(0.5, 5.0)),
        v_max=draw(st.floats(0.3, 20.0)),
        p_max=draw(st.floats(0.1, 30.0)),
        kappa=draw(st.floats(0.0, 0.05)),
        beta=draw(st.floats(0.0, 0.05)),
        eta=draw(st.floats(0.1, 1.0)),
        tau=draw(st.floats(0.05, 2.0)),
        sigma2=draw(st.floats(1e-3, 0.1)),
        t_move=draw(st.floats(0.3, 3.0)),
        R=draw(st.floats(5.0, 600.0)),
    )
    return Scenario.generate(seed, K=K, M=M, N=N,
                             k_factor_device=draw(st.floats(0.0, 3.0)),
                             k_factor_si=draw(st.floats(0.0, 3.0)),
                             area_half_width=draw(st.floats(0.2, 2.0)), **params)


def check_honest(scenario: Scenario, sol: Solution) -> None:
    """A result is a Solution; 'success'/'feasible' only if the evaluator agrees; a scenario
    proved infeasible (certified bound or unreachable end point) is never reported ok."""
    assert isinstance(sol, Solution)
    assert sol.status in STATUSES
    independent = evaluate(scenario, sol.q, sol.P, sol.X)
    if sol.status in ("success", "feasible"):
        assert independent.feasible(FEASIBILITY_TOL), (sol.summary(), independent.violations)
        assert np.all(independent.bits <= certified_bits_upper(scenario))
    bound = certified_bits_upper(scenario)
    proved = (not trajectory_possible(scenario)
              or bool(np.any(bound < scenario.R * (1 - FEASIBILITY_TOL))))
    if proved:
        assert not sol.ok, sol.summary()
        assert sol.status == "infeasible", sol.summary()  # proved -> said so
    if sol.status == "infeasible":  # never without a diagnosis
        assert isinstance(sol.info.get("diagnosis"), dict), sol.summary()
        assert sol.info["diagnosis"]["message"]
    event(f"{sol.method}: status {sol.status}" + ("; proved infeasible" if proved else ""))


@pytest.mark.slow
@settings(max_examples=JOINT_EXAMPLES, **COMMON_SETTINGS)
@given(scenario=scenarios())
def test_solve_joint_never_crashes_or_lies(scenario):
    check_honest(scenario, solve_joint(scenario))


@settings(max_examples=SCA_EXAMPLES, **COMMON_SETTINGS)
@given(scenario=scenarios(max_m=3, max_n=4), variant=st.sampled_from(["paper",
                                                                       "conservative"]))
def test_solve_sca_never_crashes_or_lies(scenario, variant):
    sol = solve_sca(scenario, variant=variant, max_outer=SCA_MAX_OUTER, max_inner=SCA_MAX_INNER)
    check_honest(scenario, sol)


# --------------------------------------------------------------------------- corrupted files
VALID = Scenario.generate(3, K=2, M=3, N=2)
VALID_DICT = scenario_to_dict(VALID)
#: Scalars that may be negative-tested (every scalar has a sign rule in Scenario).
POSITIVE_FIELDS = SCALAR_FIELDS + ("R",)


def names_field(message: str, field: str) -> bool:
    """True when ``field`` appears in ``message`` as a whole name (e.g. 'h' or 'h.real')."""
    return re.search(rf"(?<![\w]){re.escape(field)}(?![\w])", message) is not None


def _leaf_paths(value, path=()):
    """Index paths to the numeric leaves of a nested list / real-imag object."""
    if isinstance(value, dict):
        for key in sorted(value):
            yield from _leaf_paths(value[key], path + (key,))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _leaf_paths(item, path + (i,))
    else:
        yield path


def _set(obj, path, new):
    for key in path[:-1]:
        obj = obj[key]
    obj[path[-1]] = new


def _get(obj, path):
    for key in path:
        obj = obj[key]
    return obj


@st.composite
def corruptions(draw):
    """(kind, field, JSON text) of one corrupted copy of VALID's file."""
    kind = draw(st.sampled_from(["delete", "wrong_type", "nan", "inf", "wrong_shape", "k_gt_m",
                                 "negative", "truncate", "unknown", "out_of_range"]))
    obj = copy.deepcopy(VALID_DICT)
    field = draw(st.sampled_from(REQUIRED_FIELDS))
    if kind == "delete":
        del obj[field]
    elif kind == "wrong_type":
        obj[field] = draw(st.sampled_from(["abc", None, True, {"a": 1}, [["x"]]]))
        if field in SCALAR_FIELDS and isinstance(obj[field], list):
            obj[field] = [1.0, 2.0]
    elif kind in ("nan", "inf"):
        bad = math.nan if kind == "nan" else draw(st.sampled_from([math.inf, -math.inf]))
        if field in SCALAR_FIELDS:
            obj[field] = bad
        else:
            leaves = list(_leaf_paths(obj[field]))
            _set(obj[field], draw(st.sampled_from(leaves)), bad)
    elif kind == "wrong_shape":
        if field in SCALAR_FIELDS:
            field = draw(st.sampled_from(["R", "q_start", "q_end", "devices", "h", "H_si"]))
        target = obj[field] if not isinstance(obj[field], dict) else obj[field][
            draw(st.sampled_from(["real", "imag"]))]
        # Drop the last entry at a random depth (outer list or a nested row).
        depth = draw(st.integers(0, 3))
        node = target
        for _ in range(depth):
            if isinstance(node, list) and node and isinstance(node[0], list):
                node = node[-1]
        node.pop()
    elif kind == "k_gt_m":
        field = "K"
        obj["K"] = obj["M"] + draw(st.integers(1, 3))
    elif kind == "negative":
        field = draw(st.sampled_from(POSITIVE_FIELDS))
        if field == "R":
            obj["R"][draw(st.integers(0, len(obj["R"]) - 1))] = -draw(st.floats(0.0, 100.0))
        else:
            obj[field] = -abs(obj[field]) - draw(st.floats(0.0, 10.0))
    elif kind == "unknown":  # a misspelt or unknown top-level field (issue 14, item 12)
        field = draw(st.sampled_from([f"{field}_", field.upper() + "x", "notes", "sigma_2"]))
        obj[field] = draw(st.sampled_from([1.0, "x", [1, 2], {"a": 1}]))
    elif kind == "out_of_range":  # absurd but finite (issue 14, item 6)
        field = draw(st.sampled_from(SCALAR_FIELDS))
        obj[field] = draw(st.sampled_from([1e308, 1e30, -1e308]))
    text = json.dumps(obj, indent=1)
    if kind == "truncate":
        field = ""
        text = text[: draw(st.integers(0, len(text.rstrip()) - 1))]
    return kind, field, text


@settings(max_examples=CORRUPTION_EXAMPLES, **COMMON_SETTINGS)
@given(case=corruptions())
def test_corrupted_scenario_file_names_the_field(case, tmp_path):
    kind, field, text = case
    event(kind)
    path = tmp_path / "scenario.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioFileError) as info:  # a ValueError subclass; nothing else
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    if kind == "truncate":
        assert "malformed JSON" in message
    else:
        assert names_field(message, field), (kind, field, message)


# --------------------------------------------------------------------------- determinism
def test_solve_joint_bit_identical_twice():
    scenario = Scenario.generate(5, K=3, M=4, N=5)
    a, b = solve_joint(scenario), solve_joint(scenario)
    assert a.ok
    for name in ("q", "P", "X"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.energy == b.energy


def test_solve_joint_bit_identical_with_random_starts():
    scenario = Scenario.generate(6, K=2, M=3, N=4)
    a = solve_joint(scenario, starts=3, seed=11)
    b = solve_joint(scenario, starts=3, seed=11)
    for name in ("q", "P", "X"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize("variant", ["paper", "conservative"])
def test_solve_sca_bit_identical_twice(variant):
    scenario = Scenario.generate(5, K=2, M=3, N=3)
    a = solve_sca(scenario, variant=variant, max_outer=SCA_MAX_OUTER, max_inner=SCA_MAX_INNER)
    b = solve_sca(scenario, variant=variant, max_outer=SCA_MAX_OUTER, max_inner=SCA_MAX_INNER)
    for name in ("q", "P", "X"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.slow
def test_diagnose_bit_identical_twice():
    scenario = Scenario.generate(1, K=2, M=3, N=3, R=1e6)
    a = diagnose(scenario, budget_solves=3, search_solves=0)
    b = diagnose(scenario, budget_solves=3, search_solves=0)
    assert a.to_dict() == b.to_dict()


def test_solve_joint_fresh_solver_matches_cached():
    """A freshly built nlpsol (ipopt_options forces a new build) gives the same bits."""
    scenario = Scenario.generate(5, K=3, M=4, N=5)
    cached = solve_joint(scenario)
    fresh = solve_joint(scenario, ipopt_options={"print_level": 0})
    for name in ("q", "P", "X"):
        assert np.array_equal(getattr(cached, name), getattr(fresh, name)), name


_DIGEST_SCRIPT = """
import hashlib, numpy as np
from casadi_uav import Scenario
from casadi_uav.joint import solve_joint
sol = solve_joint(Scenario.generate(7, K=2, M=3, N=4))
print(hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                              for a in (sol.q, sol.P, sol.X))).hexdigest())
"""


def test_solve_joint_identical_in_a_new_process():
    """Same inputs, another interpreter (other hash seed): bit-identical q, P, X."""
    import hashlib
    import os
    import subprocess
    import sys

    sol = solve_joint(Scenario.generate(7, K=2, M=3, N=4))
    here = hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                   for a in (sol.q, sol.P, sol.X))).hexdigest()
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", _DIGEST_SCRIPT], capture_output=True,
                         text=True, check=True, env=env)
    assert out.stdout.strip() == here


@pytest.mark.slow
@settings(max_examples=SCA_LARGE_EXAMPLES, **COMMON_SETTINGS)
@given(scenario=scenarios(), variant=st.sampled_from(["paper", "conservative"]))
def test_solve_sca_never_crashes_or_lies_up_to_m6_n12(scenario, variant):
    """The same property at the sizes of the issue (K <= M <= 6, N <= 12), fewer examples."""
    sol = solve_sca(scenario, variant=variant, max_outer=SCA_MAX_OUTER, max_inner=SCA_MAX_INNER)
    check_honest(scenario, sol)
