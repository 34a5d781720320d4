"""Bad input (issue 7): every bad scenario file or argument gives ONE clear line naming the
field, as a ``ScenarioFileError`` (files) or ``ValueError`` (arguments), never a crash."""

from __future__ import annotations

import copy
import json
import os
import re

import numpy as np
import pytest

from casadi_uav import Scenario, Solution, evaluate, save_solution
from casadi_uav.cli import EXIT_BAD_INPUT, main
from casadi_uav.io import REQUIRED_FIELDS, ScenarioFileError, load_scenario, scenario_to_dict
from casadi_uav.joint import solve_joint
from casadi_uav.sca import solve_sca

VALID = Scenario.generate(3, K=2, M=3, N=2)
K, M, N = VALID.K, VALID.M, VALID.N


def names_field(message: str, field: str) -> bool:
    """True when ``field`` appears in ``message`` as a whole name (e.g. 'h' or 'h.real')."""
    return re.search(rf"(?<![\w]){re.escape(field)}(?![\w])", message) is not None


def valid_obj() -> dict:
    return copy.deepcopy(scenario_to_dict(VALID))


def load_error(tmp_path, text: str) -> str:
    """Write ``text`` as a scenario file, load it, return the (one-line) error message."""
    path = tmp_path / "bad.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    return message


def load_obj_error(tmp_path, obj) -> str:
    return load_error(tmp_path, json.dumps(obj))


def changed(**fields) -> dict:
    obj = valid_obj()
    obj.update(fields)
    return obj


def complex_obj(arr) -> dict:
    arr = np.asarray(arr, complex)
    return {"real": arr.real.tolist(), "imag": arr.imag.tolist()}


# --------------------------------------------------------------------------- malformed files
@pytest.mark.parametrize("text", ["{", "", '{"K": 2,', "not json", "[1, 2", '{"K": 2} trailing'])
def test_malformed_json(tmp_path, text):
    assert "malformed JSON" in load_error(tmp_path, text)


def test_truncated_valid_file(tmp_path):
    text = json.dumps(valid_obj(), indent=1)
    assert "malformed JSON" in load_error(tmp_path, text[: len(text) // 2])


@pytest.mark.parametrize("text", ["[1, 2]", "3.5", '"scenario"', "null"])
def test_not_an_object(tmp_path, text):
    assert "must be a JSON object" in load_error(tmp_path, text)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioFileError, match="file not found"):
        load_scenario(tmp_path / "nope.json")


def test_not_utf8(tmp_path):
    path = tmp_path / "bad.json"
    path.write_bytes(b"\xff\xfe{\x00")
    with pytest.raises(ScenarioFileError, match="cannot read"):
        load_scenario(path)


# --------------------------------------------------------------------------- fields
@pytest.mark.parametrize("field", REQUIRED_FIELDS)
def test_missing_field(tmp_path, field):
    obj = valid_obj()
    del obj[field]
    message = load_obj_error(tmp_path, obj)
    assert "missing field" in message and names_field(message, field)


@pytest.mark.parametrize("field, value", [
    ("K", "2"), ("K", True), ("K", 2.5), ("K", None), ("M", [3]), ("N", {"n": 2}),
    ("T", "60"), ("p_max", None), ("eta", False), ("sigma2", [0.01]),
    ("R", "abc"), ("R", [256.0, "x"]), ("R", [True, 1.0]), ("R", {"a": 1}),
    ("devices", [[0.0, "a"], [0.1, 0.2]]), ("q_start", None),
    ("h", [[1.0]]), ("h", {"real": [1.0]}), ("H_si", "matrix"),
])
def test_wrong_type(tmp_path, field, value):
    message = load_obj_error(tmp_path, changed(**{field: value}))
    assert names_field(message, field), message


def test_wrong_type_inside_complex_part(tmp_path):
    obj = valid_obj()
    obj["h"]["real"][0][0][0] = "x"
    message = load_obj_error(tmp_path, obj)
    assert names_field(message, "h.real") and "only numbers" in message


@pytest.mark.parametrize("field, value", [
    ("R", [256.0] * (K + 1)),
    ("R", [[256.0] * K]),
    ("q_start", [-1.0, -1.0, 0.0]),
    ("q_end", [1.0]),
    ("devices", [[0.0, 0.0, 0.0]] * K),
    ("devices", [[0.0, 0.0]] * (K + 1)),
    ("devices", [[0.0, 0.0], [1.0]]),  # ragged
    ("h", complex_obj(np.ones((N - 1, K, M)))),
    ("h", complex_obj(np.ones((N, K, M + 1)))),
    ("H_si", complex_obj(np.ones((N, M, M - 1)))),
    ("h", {"real": np.ones((N, K, M)).tolist(), "imag": np.ones((N, K, M - 1)).tolist()}),
])
def test_wrong_shape(tmp_path, field, value):
    message = load_obj_error(tmp_path, changed(**{field: value}))
    assert names_field(message, field), message
    assert "shape" in message or "ragged" in message


@pytest.mark.parametrize("field, text_value", [
    ("T", "NaN"), ("p_max", "Infinity"), ("L", "-Infinity"), ("kappa", "NaN"),
    ("v_max", "1e999"),
])
def test_non_finite_scalar(tmp_path, field, text_value):
    obj = valid_obj()
    obj[field] = "__BAD__"
    text = json.dumps(obj).replace('"__BAD__"', text_value)
    message = load_error(tmp_path, text)
    assert names_field(message, field) and "finite" in message


@pytest.mark.parametrize("field, path", [
    ("R", (0,)), ("devices", (1, 0)), ("q_end", (1,)), ("h", ("real", 0, 0, 0)),
    ("H_si", ("imag", 1, 2, 0)),
])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_array_entry(tmp_path, field, path, bad):
    obj = valid_obj()
    node = obj[field]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = bad
    message = load_error(tmp_path, json.dumps(obj))  # json writes NaN / Infinity
    assert names_field(message, field) and "finite" in message


@pytest.mark.parametrize("k_value", [M + 1, M + 5])
def test_more_devices_than_antennas(tmp_path, k_value):
    message = load_obj_error(tmp_path, changed(K=k_value))
    assert names_field(message, "K") and f"M = {M}" in message


@pytest.mark.parametrize("field, value, rule", [
    ("T", 0.0, "> 0"), ("T", -60.0, "> 0"), ("B", 0.0, "> 0"), ("L", -2.0, "> 0"),
    ("sigma2", 0.0, "> 0"), ("p_max", -1.0, "> 0"), ("v_max", 0.0, "> 0"),
    ("t_move", 0.0, "> 0"), ("tau", -0.6, "> 0"), ("eta", 0.0, "0 < eta <= 1"),
    ("eta", 1.5, "0 < eta <= 1"), ("kappa", -0.005, ">= 0"), ("beta", -0.01, ">= 0"),
    ("N", 0, ">= 1"), ("M", 0, ">= 1"), ("K", 0, ">= 1"),
    ("R", [256.0, 0.0], ">= 1e-6"), ("R", [-5.0, 256.0], ">= 1e-6"),
])
def test_non_positive_quantities(tmp_path, field, value, rule):
    message = load_obj_error(tmp_path, changed(**{field: value}))
    assert names_field(message, field) and rule in message, message


def test_rank_deficient_channels(tmp_path):
    """Two identical device channels in a slot: zero forcing (7) is undefined. Named 'h'
    (used to crash every solver and the evaluator with LinAlgError 'Singular matrix')."""
    h = np.array(VALID.h)
    h[1, 1] = h[1, 0]
    message = load_obj_error(tmp_path, changed(h=complex_obj(h)))
    assert names_field(message, "h") and "slot(s) [1]" in message
    with pytest.raises(ValueError, match="linearly independent"):
        VALID.replace(h=np.zeros_like(VALID.h))


# --------------------------------------------------------------------------- arguments
@pytest.mark.parametrize("overrides, field", [
    ({"K": 5, "M": 4}, "K"), ({"T": -1.0}, "T"), ({"N": 0}, "N"), ({"eta": 2.0}, "eta"),
    ({"R": -3.0}, "R"), ({"p_max": float("nan")}, "p_max"), ({"speed": 3.0}, "speed"),
])
def test_generate_rejects_bad_parameters(overrides, field):
    with pytest.raises(ValueError) as info:
        Scenario.generate(0, **overrides)
    message = str(info.value)
    assert "\n" not in message and names_field(message, field), message


@pytest.mark.parametrize("name, value", [
    ("q", np.zeros((N + 1, 2))), ("P", np.zeros((N, K + 1))), ("X", np.zeros((N, M, 2))),
    ("q", np.full((N, 2), np.nan)), ("P", [["a"] * K] * N),
])
def test_evaluate_rejects_bad_decision(name, value):
    decision = {"q": np.zeros((N, 2)), "P": np.zeros((N, K)), "X": np.zeros((N, M, M))}
    decision[name] = value
    with pytest.raises(ValueError) as info:
        evaluate(VALID, **decision)
    assert names_field(str(info.value), name), str(info.value)


def test_solver_arguments():
    with pytest.raises(ValueError, match="starts"):
        solve_joint(VALID, starts=0)
    with pytest.raises(ValueError, match="variant"):
        solve_sca(VALID, variant="printed")
    with pytest.raises(ValueError, match="trajectory"):
        solve_sca(VALID, q0=np.zeros((N + 2, 2)))


# --------------------------------------------------------------------------- bounded reads (CLI)
def cli_error(argv, capsys) -> str:
    """Run the command in process; it must exit 2 with one line on stderr (returned)."""
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == EXIT_BAD_INPUT and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("content", ["dev-zero", "deep", "deep-meta"])
def test_solve_scenario_file_unbounded_input_exits_2_naming_the_file(tmp_path, capsys,
                                                                      content):
    """Issue 21, item 9: /dev/zero read until MemoryError; 200,000 nested '[' raised
    RecursionError (exit 1, file not named); a meta nested 600 levels was lost on save."""
    if content == "dev-zero":
        if not os.path.exists("/dev/zero"):
            pytest.skip("no /dev/zero")
        path = "/dev/zero"
    else:
        path = str(tmp_path / f"{content}.json")
        if content == "deep":
            text = "[" * 200_000
        else:
            obj = valid_obj()
            node = obj["meta"] = {}
            for _ in range(600):
                node["x"] = {}
                node = node["x"]
            text = json.dumps(obj)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    line = cli_error(["solve", "--method", "joint", "--scenario-file", path, "--no-progress"],
                     capsys)
    assert path in line and ("larger than the limit" in line or "nested deeper" in line)


def test_figures_with_a_solution_of_iterations_infinity_exits_2(tmp_path, capsys):
    """Issue 21, item 10: 'iterations': Infinity exited 1 with OverflowError."""
    q = np.linspace(VALID.q_start, VALID.q_end, N + 2)[1:-1]
    sol = Solution(VALID, "benchmark1", q, np.zeros((N, K)), np.zeros((N, M, M)))
    folder = tmp_path / "results" / "solutions"
    folder.mkdir(parents=True)
    path = folder / "benchmark1.json"
    save_solution(sol, path)
    text = path.read_text().replace('"iterations": 0', '"iterations": Infinity')
    assert "Infinity" in text
    path.write_text(text)
    line = cli_error(["figures", "--results", str(tmp_path / "results"), "--out",
                      str(tmp_path / "figs")], capsys)
    assert str(path) in line and "'iterations'" in line
    assert not (tmp_path / "figs").exists() or not os.listdir(tmp_path / "figs")
