"""Tests of casadi_uav.io: exact JSON round trips, atomic writes, clear errors, bounded reads,
validated solutions and rows read back."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from casadi_uav import (
    Scenario,
    Solution,
    load_scenario,
    load_solution,
    save_scenario,
    save_solution,
)
from casadi_uav.io import (
    INFO_MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_JSON_DEPTH,
    REQUIRED_FIELDS,
    Column,
    ScenarioFileError,
    complex_from_json,
    complex_to_json,
    read_csv,
    read_json,
    read_rows,
    scenario_from_dict,
    scenario_to_dict,
    write_csv,
    write_json,
)
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC, META_MAX_DEPTH, ZENG_ROTARY_WING


@pytest.fixture
def scenario_file(tmp_path, paper_scenario):
    path = tmp_path / "scenario.json"
    save_scenario(paper_scenario, path)
    return path


def _edit(path, change):
    obj = json.loads(path.read_text())
    change(obj)
    path.write_text(json.dumps(obj))


@pytest.mark.parametrize("seed, overrides", [(0, {}), (5, {"K": 2, "M": 3, "N": 2}),
                                             (9, {"R": 1000.0, "t_move": 0.37})])
def test_scenario_round_trip_is_exact(tmp_path, seed, overrides):
    scenario = Scenario.generate(seed, **overrides)
    path = tmp_path / "s.json"
    save_scenario(scenario, path)
    loaded = load_scenario(path)
    assert loaded.equals(scenario)
    assert loaded.h.tobytes() == scenario.h.tobytes()
    # save_scenario / scenario_to_dict go through the same code.
    save_scenario(scenario, tmp_path / "t.json")
    assert load_scenario(tmp_path / "t.json").equals(scenario)
    assert scenario_from_dict(scenario_to_dict(scenario)).equals(scenario)


def test_scenario_json_field_names(scenario_file):
    obj = json.loads(scenario_file.read_text())
    assert set(REQUIRED_FIELDS) <= set(obj)
    assert set(obj["h"]) == {"real", "imag"}
    assert np.array(obj["h"]["real"]).shape == (8, 4, 4)
    assert obj["seed"] == 0  # extras are written at the top level


def test_name_and_meta_are_kept(scenario_file, tmp_path):
    _edit(scenario_file, lambda o: o.update(name="field trial", meta={"a": [1, 2]}))
    loaded = load_scenario(scenario_file)
    assert loaded.extras["name"] == "field trial"
    assert loaded.extras["meta"] == {"a": [1, 2]}
    again = tmp_path / "again.json"
    save_scenario(loaded, again)
    assert load_scenario(again).equals(loaded)


@pytest.mark.parametrize("key", ["sigma_2", "notes", "harvester_model", "P_max"])
def test_unknown_top_level_field_is_an_error_naming_it(scenario_file, key):
    """A misspelt or unknown field must not be solved with other physics (issue 14, item
    12)."""
    _edit(scenario_file, lambda o: o.update({key: 1.0}))
    with pytest.raises(ScenarioFileError, match=f"unknown field.*{key}.*'meta'") as info:
        load_scenario(scenario_file)
    assert "\n" not in str(info.value)


def test_misspelt_field_names_both_the_unknown_and_the_missing(scenario_file):
    _edit(scenario_file, lambda o: o.update(sigma_2=o.pop("sigma2")))
    with pytest.raises(ScenarioFileError, match="unknown field.*sigma_2.*missing.*sigma2"):
        load_scenario(scenario_file)


def test_files_of_earlier_versions_still_load(tmp_path):
    """Every key Scenario.generate ever wrote into a file is still accepted."""
    obj = scenario_to_dict(Scenario.generate(4, N=2))
    assert {"seed", "k_factor_device", "k_factor_si", "area_half_width"} <= set(obj)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(obj))
    assert load_scenario(path).equals(Scenario.generate(4, N=2))


def test_malformed_json(scenario_file):
    scenario_file.write_text('{"K": 4, ')
    with pytest.raises(ScenarioFileError, match="malformed JSON"):
        load_scenario(scenario_file)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioFileError, match="not found"):
        load_scenario(tmp_path / "nope.json")


@pytest.mark.parametrize("name", ["K", "t_move", "devices", "H_si"])
def test_missing_field_is_named(scenario_file, name):
    _edit(scenario_file, lambda o: o.pop(name))
    with pytest.raises(ScenarioFileError, match=f"missing field.*{name}"):
        load_scenario(scenario_file)


@pytest.mark.parametrize("name, value", [("T", "60"), ("kappa", None), ("N", True),
                                         ("sigma2", [0.01])])
def test_wrong_scalar_type_is_named(scenario_file, name, value):
    _edit(scenario_file, lambda o: o.update({name: value}))
    with pytest.raises(ScenarioFileError, match=f"'{name}' must be a number"):
        load_scenario(scenario_file)


@pytest.mark.parametrize("name, value, message", [
    ("devices", [[0.0, "x"]] * 4, "'devices' must contain only numbers"),
    ("R", [256, 256, [1], 256], "'R'"),
    ("h", [[1.0]], "'h' must be an object"),
    ("h", {"real": [1.0]}, "'h' must be an object"),
    ("H_si", {"real": [[1.0, 2.0]], "imag": [[1.0]]}, "'H_si'"),
    ("T", -60.0, "'T'.*must be > 0"),
    ("R", [256, 256, 256], "'R'.*shape"),
])
def test_bad_field_value_is_named(scenario_file, name, value, message):
    _edit(scenario_file, lambda o: o.update({name: value}))
    with pytest.raises(ScenarioFileError, match=message) as info:
        load_scenario(scenario_file)
    assert os.fspath(scenario_file) in str(info.value)


def test_root_must_be_object(scenario_file):
    scenario_file.write_text("[1, 2]")
    with pytest.raises(ScenarioFileError, match="JSON object"):
        load_scenario(scenario_file)


def test_complex_json_round_trip(rng):
    arr = rng.standard_normal((2, 3)) + 1j * rng.standard_normal((2, 3))
    back = complex_from_json(json.loads(json.dumps(complex_to_json(arr))))
    assert back.tobytes() == arr.tobytes()


def test_write_json_is_atomic_and_leaves_no_temporary_files(tmp_path):
    path = tmp_path / "sub" / "out.json"
    write_json(path, {"a": 1})
    write_json(path, {"a": np.arange(3), "b": np.float64(0.1), "c": np.int64(7),
                      "d": np.bool_(True)})
    assert read_json(path) == {"a": [0, 1, 2], "b": 0.1, "c": 7, "d": True}
    assert sorted(os.listdir(path.parent)) == ["out.json"]


def test_write_json_non_finite_values(tmp_path):
    """NaN -> null and +-inf -> "inf"/"-inf" for Python floats, NumPy scalars and arrays alike.

    (Bug fixed: NumPy scalars and arrays with NaN/inf used to raise ValueError.)
    """
    path = tmp_path / "nan.json"
    write_json(path, {"py": float("nan"), "np": np.float64("inf"), "f32": np.float32("-inf"),
                      "arr": np.array([1.0, np.nan, -np.inf]),
                      "cplx": np.array([np.inf + 1j])})
    assert read_json(path) == {"py": None, "np": "inf", "f32": "-inf",
                               "arr": [1.0, None, "-inf"],
                               "cplx": {"real": ["inf"], "imag": [1.0]}}


def test_failed_write_keeps_old_file(tmp_path):
    path = tmp_path / "keep.json"
    write_json(path, {"a": 1})
    with pytest.raises(TypeError):
        write_json(path, {"a": object()})
    assert read_json(path) == {"a": 1}
    assert sorted(os.listdir(tmp_path)) == ["keep.json"]


def test_interrupted_atomic_write_keeps_old_file(tmp_path, monkeypatch):
    """If the final rename fails, the old content survives and the temporary file is removed."""
    path = tmp_path / "keep.json"
    write_json(path, {"a": 1})

    def broken_replace(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk gone"):
        write_json(path, {"a": 2})
    monkeypatch.undo()
    assert read_json(path) == {"a": 1}
    assert sorted(os.listdir(tmp_path)) == ["keep.json"]


def test_numpy_extras_round_trip(tmp_path):
    scenario = Scenario.generate(2, extras={"meta": {"weights": np.array([0.5, 0.25]),
                                                     "n": np.int64(3)}})
    save_scenario(scenario, tmp_path / "x.json")
    loaded = load_scenario(tmp_path / "x.json")
    assert loaded.extras["meta"] == {"weights": [0.5, 0.25], "n": 3}
    assert loaded.equals(scenario)


# --------------------------------------------------------------------------- files of before
DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
#: Scenario files written by the package before the field table (at bc49607), and the
#: Scenario.generate call that wrote each.
OLD_FILES = {
    "scenario_seed4_N2.json": lambda: Scenario.generate(4, N=2),
    "scenario_logistic_seed2.json": lambda: Scenario.generate(
        2, K=2, M=3, N=2, harvester=BOSHKOVSKA_LOGISTIC, k_factor_device=2.0,
        extras={"name": "logistic", "meta": {"a": [1, 2]}}),
}


@pytest.mark.parametrize("name", sorted(OLD_FILES))
def test_files_written_before_load_equal_and_save_byte_identical(name, tmp_path):
    path = os.path.join(DATA, name)
    loaded = load_scenario(path)
    assert loaded.equals(OLD_FILES[name]())
    save_scenario(loaded, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == open(path, "rb").read()


# --------------------------------------------------------------------------- propulsion, los
def test_propulsion_round_trip_and_default_not_written(tmp_path, scenario_file):
    sc = Scenario.generate(1, N=3, propulsion={"model": "rotary-wing", "v0": 5.5})
    obj = scenario_to_dict(sc)
    assert obj["propulsion"] == {**ZENG_ROTARY_WING, "v0": 5.5}
    save_scenario(sc, tmp_path / "rw.json")
    assert load_scenario(tmp_path / "rw.json").equals(sc)
    assert "propulsion" not in json.loads(scenario_file.read_text())  # quadratic: absent
    _edit(scenario_file, lambda o: o.update(propulsion={"model": "rotary-wing"}))
    loaded = load_scenario(scenario_file)
    assert loaded.propulsion.to_dict() == ZENG_ROTARY_WING  # every default
    _edit(scenario_file, lambda o: o.update(propulsion={"model": "quadratic"}))
    assert load_scenario(scenario_file).propulsion.model == "quadratic"
    assert "propulsion" not in scenario_to_dict(load_scenario(scenario_file))


@pytest.mark.parametrize("value, message", [
    ({"model": "rotary-wing", "rho": -1.0}, r"'propulsion.rho'.*>= 0|'propulsion.rho'.*> 0"),
    ({"model": "rotary-wing", "U_tip": 1e9}, r"'propulsion.U_tip'.*accepted range"),
    ({"model": "jet"}, r"'propulsion.model'"),
    ({"model": "rotary-wing", "Cd": 1.0}, r"'propulsion'.*unknown key.*Cd"),
    ([1, 2], r"'propulsion'.*object"),
])
def test_bad_propulsion_in_a_file_names_the_field(scenario_file, value, message):
    _edit(scenario_file, lambda o: o.update(propulsion=value))
    with pytest.raises(ScenarioFileError, match=message) as info:
        load_scenario(scenario_file)
    assert os.fspath(scenario_file) in str(info.value) and "\n" not in str(info.value)


def test_los_is_kept_through_json(tmp_path):
    sc = Scenario.generate(5, N=2, k_factor_device=4.0, los="steering")
    save_scenario(sc, tmp_path / "los.json")
    loaded = load_scenario(tmp_path / "los.json")
    assert loaded.equals(sc) and loaded.extras["los"] == "steering"
    np.testing.assert_array_equal(loaded.channel_statistics().h_mean,
                                  sc.channel_statistics().h_mean)
    obj = scenario_to_dict(sc)
    obj["los"] = "ray-traced"
    (tmp_path / "bad.json").write_text(json.dumps(obj))
    with pytest.raises(ScenarioFileError, match="'los'"):
        load_scenario(tmp_path / "bad.json")


# --------------------------------------------------------------------------- bounded reads
def test_read_json_size_cap_names_the_file(tmp_path):
    path = tmp_path / "big.json"
    path.write_text(json.dumps({"a": list(range(100))}))
    with pytest.raises(ScenarioFileError, match=r"big.json: larger than the limit of 64 "):
        read_json(path, max_bytes=64)
    assert read_json(path, max_bytes=path.stat().st_size) == {"a": list(range(100))}
    sparse = tmp_path / "sparse.json"  # a regular file over the cap: refused before reading
    with open(sparse, "wb") as fh:
        fh.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(ScenarioFileError, match="larger than the limit"):
        read_json(sparse)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_read_json_of_an_endless_device_stops_at_the_cap():
    with pytest.raises(ScenarioFileError, match="/dev/zero: larger than the limit"):
        read_json("/dev/zero", max_bytes=3 * 2**20 + 5)  # more than one chunk
    with pytest.raises(ScenarioFileError, match="/dev/zero: larger than the limit"):
        load_scenario("/dev/zero")


@pytest.mark.parametrize("depth, ok", [(MAX_JSON_DEPTH, True), (MAX_JSON_DEPTH + 1, False),
                                       (200_000, False)])
def test_read_json_depth_limit(tmp_path, depth, ok):
    """200,000 nested '[' used to escape as RecursionError without the file's name."""
    path = tmp_path / "deep.json"
    path.write_text("[" * depth + "]" * depth)
    if ok:
        assert read_json(path) is not None
        return
    with pytest.raises(ScenarioFileError, match=r"deep.json: nested deeper than 64") as info:
        load_scenario(path)
    assert "\n" not in str(info.value)


def test_deep_meta_is_refused_at_load_and_the_limit_saves(tmp_path, scenario_file):
    """A meta nested 500-700 levels used to load, solve, and then fail on save."""
    def nest(levels):
        obj = {}
        node = obj
        for _ in range(levels - 1):
            node["x"] = {}
            node = node["x"]
        return obj

    for levels in (META_MAX_DEPTH + 1, 600):
        _edit(scenario_file, lambda o, n=levels: o.update(meta=nest(n)))
        with pytest.raises(ScenarioFileError, match="'meta'.*deeper|nested deeper"):
            load_scenario(scenario_file)
    _edit(scenario_file, lambda o: o.update(meta=nest(META_MAX_DEPTH)))
    loaded = load_scenario(scenario_file)
    save_scenario(loaded, tmp_path / "again.json")
    assert load_scenario(tmp_path / "again.json").equals(loaded)


# --------------------------------------------------------------------------- solutions read back
@pytest.fixture
def solution_file(tmp_path, paper_scenario, paper_feasible_point):
    q, P, X = paper_feasible_point
    sol = Solution(paper_scenario, "joint", q, P, X, converged=True, iterations=12,
                   build_time=0.5, solve_time=1.25, info={"history": [1.0, 0.5]})
    path = tmp_path / "sol.json"
    save_solution(sol, path)
    return path


@pytest.mark.parametrize("name, value, message", [
    ("iterations", "__INF__", "'iterations' must be a finite integer >= 0"),
    ("iterations", -1, "'iterations' must be a finite integer >= 0"),
    ("iterations", 2.5, "'iterations' must be a finite integer >= 0"),
    ("iterations", "12", "'iterations'"),
    ("build_time", -0.5, "'build_time' must be a finite number >= 0"),
    ("solve_time", "__NAN__", "'solve_time' must be a finite number >= 0"),
    ("converged", "yes", "'converged' must be true or false"),
    ("feasible", 1, "'feasible' must be true or false"),
    ("method", "", "'method' must be a non-empty string"),
    ("method", 7, "'method' must be a non-empty string"),
    ("status", None, "'status'"),
    ("solver_status", ["x"], "'solver_status' must be a string"),
    ("energy", "abc", "'energy' must be a number"),
    ("bits", "many", "'bits' must be a list of numbers"),
    ("violations", [1.0], "'violations' must be an object of numbers"),
    ("q", np.zeros((9, 2)).tolist(), r"'q' has shape \(9, 2\), but its scenario needs \(8, 2\)"),
    ("P", np.zeros((8, 3)).tolist(), r"'P' has shape \(8, 3\).*\(8, 4\)"),
    ("X", {"real": np.zeros((8, 4, 3)).tolist(), "imag": np.zeros((8, 4, 3)).tolist()},
     r"'X' has shape \(8, 4, 3\).*\(8, 4, 4\)"),
    ("alpha", [0.5] * 7, r"'alpha' has shape \(7,\).*\(8,\)"),
    ("alpha", ["x"] * 8, "'alpha' must contain only numbers"),
    ("q", [[float("nan"), 0.0]] * 8, "'q': every entry must be finite"),
    ("info", [1, 2], "'info' must be an object"),
    ("history", [1], "unknown field.*history"),
])
def test_solution_fields_are_validated(solution_file, name, value, message):
    """Results read back are validated like scenario files (issue 21, item 10)."""
    obj = json.loads(solution_file.read_text())
    obj[name] = value
    text = json.dumps(obj).replace('"__INF__"', "Infinity").replace('"__NAN__"', "NaN")
    solution_file.write_text(text)
    with pytest.raises(ScenarioFileError, match=message) as info:
        load_solution(solution_file)
    assert os.fspath(solution_file) in str(info.value) and "\n" not in str(info.value)


def test_solution_info_depth_is_limited(solution_file):
    obj = json.loads(solution_file.read_text())
    deep: list = []
    for _ in range(INFO_MAX_DEPTH):
        deep = [deep]
    obj["info"] = {"history": deep}
    solution_file.write_text(json.dumps(obj))
    with pytest.raises(ScenarioFileError, match="'info' is nested deeper than 32"):
        load_solution(solution_file)


def test_solution_round_trip_with_every_field(solution_file, tmp_path):
    sol = load_solution(solution_file)
    assert (sol.method, sol.iterations, sol.build_time, sol.solve_time) == (
        "joint", 12, 0.5, 1.25)
    assert sol.status == "success" and sol.info == {"history": [1.0, 0.5]}
    obj = json.loads(solution_file.read_text())
    obj["iterations"] = 12.0  # an integral float is an integer
    obj.pop("converged")
    solution_file.write_text(json.dumps(obj))
    assert load_solution(solution_file).iterations == 12


def test_a_forged_certificate_is_not_believed(solution_file):
    """Issue 21, item 2: P x 10 and info.diagnosis.certified = true on a feasible scenario
    made the status 'infeasible' (certified); the certified bounds do not confirm it."""
    obj = json.loads(solution_file.read_text())
    obj["P"] = (10 * np.array(obj["P"])).tolist()
    obj["info"] = {"diagnosis": {"certified": True, "message": "forged"}}
    solution_file.write_text(json.dumps(obj))
    sol = load_solution(solution_file)
    assert sol.status == "failed"
    assert sol.info["diagnosis"]["certified"] is False
    assert sol.info["infeasibility_certified"] is False


def test_a_true_certificate_is_recomputed_not_read(tmp_path, paper_scenario,
                                                    paper_feasible_point):
    """A certified-infeasible demand gets its diagnosis recomputed from the certified
    bounds: nothing of the stored one is read (issue 26: a forged message or P_max beside a
    true certificate was kept)."""
    sc = paper_scenario.replace(R=np.full(4, 1e9))
    sol = Solution(sc, "joint", *paper_feasible_point)
    assert sol.status == "infeasible"
    path = tmp_path / "inf.json"
    save_solution(sol, path)
    obj = json.loads(path.read_text())
    obj["info"]["diagnosis"].update(note="forged", message="forged", min_p_max=1e-9)
    path.write_text(json.dumps(obj))
    loaded = load_solution(path)
    assert loaded.status == "infeasible" and loaded.info["diagnosis"] == sol.info["diagnosis"]


# --------------------------------------------------------------------------- rows read back
ROW_COLUMNS = {"t_move": Column("number", low=0.0), "method": Column("text"),
               "energy": Column("stored", low=0.0), "converged": Column("bool", required=False),
               "status": Column("choice", choices=("success", "failed")),
               "iterations": Column("int", low=0, required=False)}


def test_read_rows_accepts_valid_rows():
    rows = [{"t_move": 1.0, "method": "joint", "energy": 0.27, "status": "success"},
            {"t_move": 2, "method": "sca-paper", "energy": None, "status": "failed",
             "converged": False, "iterations": 3},
            {"t_move": 3.0, "method": "x", "energy": "inf", "status": "failed"}]
    out = read_rows(rows, ROW_COLUMNS, "sweep.json")
    assert out == rows and out[0] is not rows[0]


@pytest.mark.parametrize("row, message", [
    ({"t_move": "abc"}, r"rows\[1\] field 't_move' must be a number, got 'abc'"),
    ({"t_move": float("inf")}, r"rows\[1\] field 't_move' must be finite"),
    ({"energy": -5.0}, r"rows\[1\] field 'energy' must satisfy 0 <= value, got -5.0"),
    ({"method": ""}, r"rows\[1\] field 'method' must be a non-empty string"),
    ({"status": "great"}, r"rows\[1\] field 'status' must be one of"),
    ({"converged": 1}, r"rows\[1\] field 'converged' must be true or false"),
    ({"iterations": 2.0}, r"rows\[1\] field 'iterations' must be an integer"),
    ({"iterations": True}, r"rows\[1\] field 'iterations' must be an integer"),
    ({"extra": 1}, r"rows\[1\] has unknown field\(s\) extra"),
])
def test_read_rows_names_the_file_row_and_field(row, message):
    good = {"t_move": 1.0, "method": "joint", "energy": 0.27, "status": "success"}
    with pytest.raises(ScenarioFileError, match=r"^sweep.json: " + message):
        read_rows([good, {**good, **row}], ROW_COLUMNS, "sweep.json")


def test_read_rows_structure_errors():
    with pytest.raises(ScenarioFileError, match=r"f.json: rows\[0\] is missing field 't_move'"):
        read_rows([{"method": "joint"}], ROW_COLUMNS, "f.json")
    with pytest.raises(ScenarioFileError, match="f.json: draws must be a list"):
        read_rows({"a": 1}, ROW_COLUMNS, "f.json", what="draws")
    with pytest.raises(ScenarioFileError, match=r"f.json: rows\[0\] must be an object"):
        read_rows([3], ROW_COLUMNS, "f.json")
    assert read_rows([{"t_move": 1.0, "method": "m", "energy": 1.0, "status": "success",
                       "x": 2}], ROW_COLUMNS, "f.json", allow_unknown=True)[0]["x"] == 2


def test_read_csv_round_trip_and_size_cap(tmp_path):
    path = tmp_path / "t.csv"
    write_csv(path, [{"a": 1, "b": 0.1, "c": "x"}, {"a": 2, "b": None, "c": True}])
    assert read_csv(path) == [{"a": 1, "b": 0.1, "c": "x"}, {"a": 2, "b": None, "c": True}]
    with pytest.raises(ScenarioFileError, match=r"t.csv: larger than the limit of 10 bytes"):
        read_csv(path, max_bytes=10)
