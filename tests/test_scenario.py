"""Tests of casadi_uav.scenario: paper defaults, determinism, Rician draws, validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from casadi_uav import Scenario
from casadi_uav.scenario import PAPER_DEFAULTS, rician

#: Monte Carlo sample size of the Rician moment test.
RICIAN_SAMPLES = 200_000
#: Monte Carlo tolerance in standard errors.
MC_STANDARD_ERRORS = 5.0


def test_paper_defaults(paper_scenario):
    """Section V parameters (docs/formulation.md, 1.2) are the defaults of Scenario.generate."""
    sc = paper_scenario
    assert (sc.K, sc.M, sc.N) == (4, 4, 8)
    assert (sc.T, sc.B, sc.L, sc.v_max, sc.p_max) == (60.0, 10.0, 2.0, 10.0, 10.0)
    assert (sc.kappa, sc.beta, sc.eta, sc.tau, sc.sigma2, sc.t_move) == (
        0.005, 0.01, 0.6, 0.6, 0.01, 1.0)
    np.testing.assert_array_equal(sc.R, [256.0] * 4)
    np.testing.assert_array_equal(sc.q_start, [-1.0, -1.0])
    np.testing.assert_array_equal(sc.q_end, [1.0, -1.0])
    assert np.all(np.abs(sc.devices) <= 1.0)
    assert sc.h.shape == (8, 4, 4) and sc.H_si.shape == (8, 4, 4)
    assert sc.slot_time == 7.5
    assert sc.shape == (4, 4, 8)
    assert sc.extras["seed"] == 0
    assert sc.extras["k_factor_device"] == 0.1 and sc.extras["k_factor_si"] == 1.0


def test_same_seed_is_bit_identical_and_different_seed_differs():
    a, b, c = Scenario.generate(7), Scenario.generate(7), Scenario.generate(8)
    assert a.equals(b)
    for name in ("devices", "h", "H_si"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
        assert not np.array_equal(getattr(a, name), getattr(c, name))
    assert not a.equals(c)
    assert not a.equals(a.replace(t_move=2.0))
    assert not a.equals("not a scenario")


def test_generate_overrides():
    devices = [[0.1, 0.2], [-0.3, 0.4]]
    sc = Scenario.generate(3, K=2, M=3, N=5, R=100.0, devices=devices, t_move=2.5,
                           q_start=(0.0, 0.0), extras={"name": "custom"})
    assert sc.shape == (2, 3, 5)
    np.testing.assert_array_equal(sc.R, [100.0, 100.0])
    np.testing.assert_array_equal(sc.devices, devices)
    np.testing.assert_array_equal(sc.q_start, [0.0, 0.0])
    assert sc.t_move == 2.5
    assert sc.extras["name"] == "custom" and sc.extras["seed"] == 3
    with pytest.raises(ValueError, match="unknown field"):
        Scenario.generate(0, speed=3.0)


def test_scenario_is_immutable(paper_scenario):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_scenario.T = 1.0
    with pytest.raises(ValueError):
        paper_scenario.h[0, 0, 0] = 0.0


@pytest.mark.parametrize("k_factor", [0.0, 0.1, 1.0, 10.0])
def test_rician_moments(k_factor, rng):
    """CN(mu, nu^2) with mu^2 / nu^2 = K-factor, mu^2 + nu^2 = 1 (docs/formulation.md, 1.3)."""
    samples = rician(rng, (RICIAN_SAMPLES,), k_factor)
    nu2 = 1.0 / (1.0 + k_factor)
    mu = math.sqrt(k_factor * nu2)
    se_mean = math.sqrt(nu2 / 2.0 / RICIAN_SAMPLES)  # per real/imaginary part
    assert abs(np.mean(samples.real) - mu) <= MC_STANDARD_ERRORS * se_mean
    assert abs(np.mean(samples.imag)) <= MC_STANDARD_ERRORS * se_mean
    # |x - mu|^2 is exponential with mean nu^2: relative standard error 1 / sqrt(n).
    variance = np.mean(np.abs(samples - mu) ** 2)
    assert variance == pytest.approx(nu2, rel=MC_STANDARD_ERRORS / math.sqrt(RICIAN_SAMPLES))
    assert np.mean(samples.real**2) == pytest.approx(
        mu**2 + nu2 / 2, rel=2 * MC_STANDARD_ERRORS / math.sqrt(RICIAN_SAMPLES))


@pytest.mark.parametrize("k_factor", [-0.1, float("nan"), float("inf")])
def test_rician_rejects_bad_k_factor(k_factor, rng):
    with pytest.raises(ValueError, match="k_factor"):
        rician(rng, (3,), k_factor)


# --------------------------------------------------------------------------- validation
POSITIVE_FIELDS = ("T", "B", "L", "sigma2", "p_max", "v_max", "t_move", "tau")


@pytest.mark.parametrize("name", POSITIVE_FIELDS)
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_positive_fields_reject_non_positive(paper_scenario, name, value):
    with pytest.raises(ValueError, match=f"'{name}'.*must be > 0"):
        paper_scenario.replace(**{name: value})


@pytest.mark.parametrize("name", POSITIVE_FIELDS + ("kappa", "beta", "eta"))
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_scalars_reject_nan_and_inf(paper_scenario, name, value):
    with pytest.raises(ValueError, match=f"'{name}'.*finite"):
        paper_scenario.replace(**{name: value})


@pytest.mark.parametrize("name", ["T", "kappa"])
@pytest.mark.parametrize("value", ["60", None, True, [1.0]])
def test_scalars_reject_non_numbers(paper_scenario, name, value):
    with pytest.raises(ValueError, match=f"'{name}'.*real number"):
        paper_scenario.replace(**{name: value})


@pytest.mark.parametrize("value", [0.0, -0.2, 1.0000001, 2.0])
def test_eta_outside_unit_interval(paper_scenario, value):
    with pytest.raises(ValueError, match="'eta'"):
        paper_scenario.replace(eta=value)


def test_eta_one_and_zero_impairments_are_valid(paper_scenario):
    sc = paper_scenario.replace(eta=1.0, kappa=0.0, beta=0.0)
    assert (sc.eta, sc.kappa, sc.beta) == (1.0, 0.0, 0.0)


@pytest.mark.parametrize("name", ["kappa", "beta"])
def test_negative_impairments(paper_scenario, name):
    with pytest.raises(ValueError, match=f"'{name}'.*>= 0"):
        paper_scenario.replace(**{name: -1e-9})


def test_K_greater_than_M(paper_scenario):
    with pytest.raises(ValueError, match="'K'.*<= M"):
        paper_scenario.replace(K=5)
    with pytest.raises(ValueError, match="'K'.*<= M"):
        Scenario.generate(0, K=5, M=4)


@pytest.mark.parametrize("name", ["K", "M", "N"])
@pytest.mark.parametrize("value", [0, -1, 2.5, True, "4", float("nan")])
def test_integer_fields(paper_scenario, name, value):
    with pytest.raises(ValueError, match=f"'{name}'"):
        paper_scenario.replace(**{name: value})
    with pytest.raises(ValueError, match=f"'{name}'"):
        Scenario.generate(0, **{name: value})


@pytest.mark.parametrize("R", [[256.0, 256.0, 0.0, 256.0], [256.0, -1.0, 256.0, 256.0]])
def test_R_must_be_positive(paper_scenario, R):
    with pytest.raises(ValueError, match="'R'.*> 0"):
        paper_scenario.replace(R=R)


@pytest.mark.parametrize("name, shape", [
    ("R", (3,)), ("q_start", (3,)), ("q_end", (1, 2)), ("devices", (4, 3)),
    ("h", (8, 4, 3)), ("h", (7, 4, 4)), ("H_si", (8, 4, 5)),
])
def test_wrong_shapes(paper_scenario, name, shape):
    with pytest.raises(ValueError, match=f"'{name}'.*shape"):
        paper_scenario.replace(**{name: np.ones(shape)})


@pytest.mark.parametrize("name", ["R", "q_start", "devices", "h", "H_si"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_arrays_reject_nan_and_inf(paper_scenario, name, bad):
    arr = np.array(getattr(paper_scenario, name))
    arr.flat[0] = bad
    with pytest.raises(ValueError, match=f"'{name}'.*finite"):
        paper_scenario.replace(**{name: arr})


def test_arrays_reject_non_numbers(paper_scenario):
    with pytest.raises(ValueError, match="'devices'"):
        paper_scenario.replace(devices=[["a", "b"]] * 4)


def test_extras_must_be_a_dict(paper_scenario):
    with pytest.raises(ValueError, match="'extras'"):
        paper_scenario.replace(extras=["seed"])


def test_paper_defaults_table_matches_generate():
    sc = Scenario.generate(0)
    for name, value in PAPER_DEFAULTS.items():
        assert getattr(sc, name) == value


def test_equals_with_numpy_extras():
    """(Bug fixed: extras holding a NumPy array made equals() raise ValueError.)"""
    a = Scenario.generate(0, extras={"meta": {"weights": np.array([1.0, 2.0])}})
    assert a.equals(Scenario.generate(0, extras={"meta": {"weights": np.array([1.0, 2.0])}}))
    assert not a.equals(Scenario.generate(0, extras={"meta": {"weights": np.array([1.0, 3.0])}}))
    assert not a.equals(Scenario.generate(0))


def test_extras_keys_are_restricted(paper_scenario):
    """Only the keys generate records, a name and a free-form meta dict (issue 14, item 12)."""
    with pytest.raises(ValueError, match="'extras'.*weights.*meta"):
        Scenario.generate(0, extras={"weights": [1.0]})
    with pytest.raises(ValueError, match="'meta'.*object"):
        paper_scenario.replace(extras={"meta": [1, 2]})
    with pytest.raises(ValueError, match="'name'.*string"):
        paper_scenario.replace(extras={"name": 3})
