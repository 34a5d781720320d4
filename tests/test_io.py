"""Tests of casadi_uav.io: exact JSON round trips, atomic writes, clear errors."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from casadi_uav import Scenario, load_scenario, save_scenario
from casadi_uav.io import (
    REQUIRED_FIELDS,
    ScenarioFileError,
    complex_from_json,
    complex_to_json,
    read_json,
    scenario_from_dict,
    scenario_to_dict,
    write_json,
)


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
