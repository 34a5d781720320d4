"""Tests of casadi_uav.scenario: paper defaults, determinism, Rician draws, validation, the
field table, the propulsion field, the LOS models and the channel statistics."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import os
import warnings

import numpy as np
import pytest

from casadi_uav import Scenario
from casadi_uav import io as io
from casadi_uav.scenario import (
    BOSHKOVSKA_LOGISTIC,
    EXTRA_KEYS,
    FIELDS,
    HARVESTER_MODELS,
    LOS_MODELS,
    META_MAX_DEPTH,
    PAPER_DEFAULTS,
    PROPULSION_MODELS,
    SCALAR_RANGES,
    ZENG_ROTARY_WING,
    ChannelStatistics,
    Harvester,
    Propulsion,
    accepted_range,
    field_table_markdown,
    json_depth,
    rician,
    steering_vectors,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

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
    with pytest.raises(ValueError, match="'R'.*>= 1e-6 bit"):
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


# --------------------------------------------------------------------------- bit-identical draws
#: SHA-256 (first 16 hex digits) of devices, h and H_si as drawn by Scenario.generate before
#: the field table, the LOS models and ChannelStatistics existed (recorded at bc49607).
STORED_DRAWS = {
    (0, ()): ("1ee59a09385c8a56", "b65e093848f1404c", "0ed0b073a3462cda"),
    (1, ()): ("3c12496b89168be0", "a97d03d18b92cc75", "0fb38ce0f2826103"),
    (7, ()): ("b961883410639d8a", "9aade9cad147acd9", "b345795bdaf540c7"),
    (123, ()): ("472c0b0ca8324e7e", "0ee31d8130deea6a", "a9d1394e16ff0157"),
    (5, (("K", 3), ("M", 6), ("N", 12), ("k_factor_device", 2.0), ("k_factor_si", 0.5),
         ("area_half_width", 50.0))): ("03028a6ec8052107", "19949cd35bfa0124",
                                       "470a24ac3cad5752"),
}


def _digest(arr: np.ndarray) -> str:
    return hashlib.sha256(arr.tobytes()).hexdigest()[:16]


@pytest.mark.parametrize("seed, overrides", sorted(STORED_DRAWS))
def test_generate_is_bit_identical_to_the_stored_draws(seed, overrides):
    sc = Scenario.generate(seed, **dict(overrides))
    assert tuple(_digest(getattr(sc, name)) for name in ("devices", "h", "H_si")) == (
        STORED_DRAWS[seed, overrides])
    assert "los" not in sc.extras  # the default model is not recorded (files unchanged)


# --------------------------------------------------------------------------- field table
def test_every_field_has_one_row_in_the_table():
    """Scenario attributes, every model's parameters and the extras keys are exactly the rows
    of FIELDS (a field is added in one place: a model's in its class)."""
    rows = {(s.group, s.key) for s in FIELDS}
    assert len(rows) == len(FIELDS)
    scenario = {f.name for f in dataclasses.fields(Scenario)} - {"extras"}
    assert {k for g, k in rows if g == "scenario"} == scenario
    for registry in (HARVESTER_MODELS, PROPULSION_MODELS):
        keys = {"model"}
        for cls in registry.values():
            assert {s.key for s in cls.fields} == {f.name for f in dataclasses.fields(cls)}
            assert all(s in FIELDS for s in cls.fields)
            keys |= {f.name for f in dataclasses.fields(cls)}
        assert {k for g, k in rows if g == registry.group} == keys
    assert EXTRA_KEYS == tuple(s.name for s in FIELDS if s.group == "extras")
    assert io.KNOWN_FIELDS == tuple(s.name for s in FIELDS if s.group == "scenario") + (
        EXTRA_KEYS)
    for s in FIELDS:
        assert s.kind in ("int", "scalar", "array", "complex", "object", "choice", "text")
        assert s.role and s.symbol, s.name
        if s.kind in ("int", "scalar") and s.default is not None:
            assert s.contains(s.default), s.name  # every default inside its own range


def test_paper_defaults_come_from_the_table():
    assert PAPER_DEFAULTS == {s.name: s.default for s in FIELDS if s.group == "scenario"
                              and s.kind in ("int", "scalar") and s.required}
    assert list(PAPER_DEFAULTS) == ["K", "M", "N", "T", "B", "L", "v_max", "p_max", "kappa",
                                    "beta", "eta", "tau", "sigma2", "t_move"]
    assert SCALAR_RANGES["T"] == (1e-3, 1e6, True, True, "s")
    assert accepted_range("T") == "0.001 <= T <= 1e6 s"
    assert accepted_range("eta") == "0 < eta <= 1"
    assert accepted_range("harvester.a") == "0.001 <= harvester.a <= 1000 1/W"


@pytest.mark.parametrize("kind, path", [("ranges", "README.md"),
                                        ("parameters", "docs/formulation.md")])
def test_docs_hold_exactly_the_generated_table(kind, path):
    """The README's range table and formulation.md's table 1.2 are made from FIELDS.
    Regenerate with: python -c "from casadi_uav.scenario import field_table_markdown as f;
    print(f('ranges'))" (or 'parameters') and paste it over the old table."""
    text = open(os.path.join(ROOT, path), encoding="utf-8").read()
    table = field_table_markdown(kind)
    assert table in text, f"{path} does not hold the generated {kind} table"
    header = table.splitlines()[0]
    assert text.count(header) == 1
    # nothing but the generated rows follows the header
    start = text.index(header)
    block = text[start:].split("\n\n", 1)[0] + "\n"
    assert block == table


def test_field_table_markdown_rejects_unknown_kind():
    with pytest.raises(ValueError, match="kind"):
        field_table_markdown("units")


# --------------------------------------------------------------------------- propulsion
#: Zeng, Xu and Zhang (IEEE TWC 2019), Table I: the primitives of the rotary-wing model.
TABLE_I = {"W": 20.0, "rho": 1.225, "R": 0.4, "A": 0.503, "Omega": 300.0, "U_tip": 120.0,
           "s": 0.05, "d0": 0.6, "delta": 0.012, "k": 0.1, "v0": 4.03}
#: The defaults are Table I's derived values at the printed precision (2 decimals in W).
TABLE_I_DIGITS = 0.005


def test_rotary_wing_defaults_are_zeng_table_one():
    t = TABLE_I
    P0 = t["delta"] / 8 * t["rho"] * t["s"] * t["A"] * t["Omega"] ** 3 * t["R"] ** 3
    Pi = (1 + t["k"]) * t["W"] ** 1.5 / math.sqrt(2 * t["rho"] * t["A"])
    v0 = math.sqrt(t["W"] / (2 * t["rho"] * t["A"]))
    prop = Propulsion.from_value({"model": "rotary-wing"})
    assert abs(prop.P0 - P0) <= TABLE_I_DIGITS and abs(prop.Pi - Pi) <= TABLE_I_DIGITS
    assert abs(prop.v0 - v0) <= TABLE_I_DIGITS
    assert prop.U_tip == t["Omega"] * t["R"] == t["U_tip"]
    assert abs(prop.A - math.pi * t["R"] ** 2) <= 0.0005
    assert (prop.d0, prop.rho, prop.s, prop.A) == (t["d0"], t["rho"], t["s"], t["A"])
    assert prop.P0 + prop.Pi == pytest.approx(168.49, abs=1e-12)  # hover power P(0), W
    assert prop.to_dict() == ZENG_ROTARY_WING


def test_propulsion_subsets_validation_and_defaults():
    assert Propulsion.from_value(None).model == "quadratic"
    assert Propulsion.from_value({"model": "quadratic"}).to_dict() == {"model": "quadratic"}
    prop = Propulsion.from_value({"model": "rotary-wing", "rho": 0.9, "A": 2})
    assert (prop.rho, prop.A, prop.P0) == (0.9, 2.0, ZENG_ROTARY_WING["P0"])
    assert isinstance(prop.A, float) and prop.model == "rotary-wing"
    assert Propulsion.from_value(prop) is prop
    for value, match in [
        ({"model": "quadratic", "P0": 1.0}, r"'propulsion.P0'.*not a parameter.*tau"),
        ({"model": "rotary-wing", "v0": 0.0}, r"'propulsion.v0'.*> 0.*accepted range"),
        ({"model": "rotary-wing", "d0": -1.0}, r"'propulsion.d0'.*>= 0"),
        ({"model": "rotary-wing", "s": 1.5}, r"'propulsion.s'.*outside the accepted range"),
        ({"model": "rotary-wing", "rho": "air"}, r"'propulsion.rho'.*real number"),
        ({"model": "rotary-wing", "A": float("inf")}, r"'propulsion.A'.*finite"),
        ({"model": "rotary-wing", "mass": 2.0}, r"'propulsion'.*unknown key.*mass"),
        ({"model": "fixed-wing"}, r"'propulsion.model'.*one of"),
        ({"P0": 1.0}, r"'propulsion'.*needs a 'model'"),
        ("rotary-wing", r"'propulsion'.*must be an object"),
    ]:
        with pytest.raises(ValueError, match=match):
            Propulsion.from_value(value)


def _rotary_power_and_derivatives(p: Propulsion, V: np.ndarray) -> list[np.ndarray]:
    """P(V), P'(V), P''(V) of Zeng et al.'s (12) in a stable form (test-only: the range
    check). The induced term uses sqrt(1 + x^2) - x = 1 / (sqrt(1 + x^2) + x)."""
    x = V**2 / (2 * p.v0**2)
    S = np.hypot(1.0, x)
    u = np.sqrt(1.0 / (S + x))
    du, d2u = -u / (2 * S), u / (4 * S**2) + u * x / (2 * S**3)
    dx, d2x = V / p.v0**2, 1.0 / p.v0**2
    c = 0.5 * p.d0 * p.rho * p.s * p.A
    return [p.P0 * (1 + 3 * V**2 / p.U_tip**2) + p.Pi * u + c * V**3,
            6 * p.P0 * V / p.U_tip**2 + p.Pi * du * dx + 3 * c * V**2,
            6 * p.P0 / p.U_tip**2 + p.Pi * (d2u * dx**2 + du * d2x) + 6 * c * V]


def test_rotary_wing_ranges_keep_the_power_and_its_derivatives_finite():
    """At every corner of the propulsion ranges, P(V), P' and P'' are finite for every
    0 <= V <= 1e3 m/s (the top of v_max)."""
    specs = [s for s in FIELDS if s.group == "propulsion" and s.kind == "scalar"]
    V = np.concatenate([[0.0], np.logspace(-6, 3, 200)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for corner in itertools.product(*[(s.low, s.high) for s in specs]):
            p = Propulsion.from_value({"model": "rotary-wing", **{
                s.key: v for s, v in zip(specs, corner, strict=True)}})
            for values in _rotary_power_and_derivatives(p, V):
                assert np.all(np.isfinite(values)), corner
    p = Propulsion.from_value({"model": "rotary-wing"})
    power = _rotary_power_and_derivatives(p, np.array([0.0]))[0]
    assert power[0] == pytest.approx(p.P0 + p.Pi, rel=1e-15)


def test_scenario_propulsion_field():
    sc = Scenario.generate(0, propulsion={"model": "rotary-wing", "A": 1.0})
    assert sc.propulsion.A == 1.0 and sc.propulsion.model == "rotary-wing"
    assert Scenario.generate(0).propulsion.model == "quadratic"
    assert not sc.equals(Scenario.generate(0))
    assert sc.equals(Scenario.generate(0, propulsion=Propulsion.from_value(
        {"model": "rotary-wing", "A": 1.0})))
    assert "propulsion=rotary-wing" in repr(sc)
    with pytest.raises(ValueError, match="'propulsion.A'"):
        Scenario.generate(0, propulsion={"model": "rotary-wing", "A": -1.0})
    # the rotary-wing draw is the same draw
    for name in ("devices", "h", "H_si"):
        assert np.array_equal(getattr(sc, name), getattr(Scenario.generate(0), name))


# --------------------------------------------------------------------------- harvester ranges
@pytest.mark.parametrize("change, match", [
    ({"a": 1e300, "b": 1e-300}, r"'harvester.a'.*outside the accepted range"),
    ({"b": 0.0}, r"'harvester.b'.*> 0"),
    ({"p_sat": 1e6}, r"'harvester.p_sat'.*outside the accepted range"),
    ({"p_sat": None}, r"'harvester.p_sat'.*required"),
    ({"a": "steep"}, r"'harvester.a'.*real number"),
])
def test_logistic_harvester_ranges(change, match):
    """Issue 21, item 14: a = 1e300, b = 1e-300 passed the a b <= 700 check, then the NLP's
    Hessian was infinite; Boshkovska's a = 150 /W, b = 0.014 W, p_sat = 0.024 W lie well
    inside."""
    with pytest.raises(ValueError, match=match):
        Harvester.from_value({**BOSHKOVSKA_LOGISTIC, **change})
    Harvester.from_value(BOSHKOVSKA_LOGISTIC)


# --------------------------------------------------------------------------- channels
#: Slots of the Monte-Carlo check of ChannelStatistics.sample.
STAT_SLOTS = 20_000


def test_steering_vectors():
    devices = np.array([[3.0, 4.0], [0.0, -1.0], [-2.0, 0.0]])
    a = steering_vectors(devices, 12.0, 5)
    cos_phi = np.array([3.0 / 13.0, 0.0, -2.0 / math.sqrt(4.0 + 144.0)])
    for k in range(3):
        for m in range(5):
            assert a[k, m] == pytest.approx(np.exp(-1j * np.pi * m * cos_phi[k]), abs=1e-15)
    np.testing.assert_allclose(np.abs(a), 1.0, rtol=1e-15)


def test_steering_los_uses_the_same_draws():
    """Same devices, same scattered parts, same H_si; only the LOS part of h differs."""
    common = Scenario.generate(3, k_factor_device=10.0)
    steer = Scenario.generate(3, k_factor_device=10.0, los="steering")
    assert np.array_equal(common.devices, steer.devices)
    assert np.array_equal(common.H_si, steer.H_si)
    mu = math.sqrt(10.0 / 11.0)
    a = steering_vectors(steer.devices, steer.L, steer.M)
    np.testing.assert_allclose(steer.h - mu * a[None], common.h - mu, rtol=0, atol=1e-15)
    assert steer.extras["los"] == "steering" and "los" not in common.extras
    np.testing.assert_array_equal(steer.channel_statistics().h_mean, mu * a)


@pytest.mark.parametrize("los", LOS_MODELS)
def test_sample_reproduces_generate_bit_for_bit(los):
    sc = Scenario.generate(11, K=3, M=5, N=6, k_factor_device=2.0, k_factor_si=0.5,
                           area_half_width=4.0, los=los)
    rng = np.random.default_rng(11)
    devices = rng.uniform(-4.0, 4.0, size=(3, 2))
    h, H_si = sc.channel_statistics().sample(rng, 6)
    assert devices.tobytes() == sc.devices.tobytes()
    assert h.tobytes() == sc.h.tobytes() and H_si.tobytes() == sc.H_si.tobytes()


@pytest.mark.parametrize("los", LOS_MODELS)
def test_sample_moments_match_the_statistics(los, rng):
    """Monte-Carlo: the mean and the variance of every entry, within MC_STANDARD_ERRORS."""
    stats = Scenario.generate(2, k_factor_device=3.0, los=los).channel_statistics()
    h, H_si = stats.sample(rng, STAT_SLOTS)
    assert h.shape == (STAT_SLOTS, 4, 4) and H_si.shape == (STAT_SLOTS, 4, 4)
    for draws, mean, var in ((h, stats.h_mean, stats.h_scatter_var),
                             (H_si, stats.si_mean, stats.si_scatter_var)):
        se = math.sqrt(var / 2.0 / STAT_SLOTS)  # of the real and of the imaginary part
        err = draws.mean(axis=0) - mean
        assert np.max(np.abs(err.real)) <= MC_STANDARD_ERRORS * se
        assert np.max(np.abs(err.imag)) <= MC_STANDARD_ERRORS * se
        variance = np.mean(np.abs(draws - mean) ** 2, axis=0)
        np.testing.assert_allclose(variance, var,
                                   rtol=MC_STANDARD_ERRORS / math.sqrt(STAT_SLOTS))
        # unit mean power, |a_k[m]| = 1
        np.testing.assert_allclose(np.abs(mean) ** 2 + var, 1.0, rtol=1e-12)


def test_channel_statistics_defaults_without_extras():
    """A scenario without the recorded K-factors (a hand-written file) gets the paper's."""
    sc = Scenario.generate(0).replace(extras={})
    stats = sc.channel_statistics()
    assert stats.h_scatter_var == pytest.approx(1 / 1.1) and stats.si_scatter_var == 0.5
    np.testing.assert_array_equal(stats.h_mean, math.sqrt(0.1 / 1.1))
    assert (stats.K, stats.M) == (4, 4)


def test_channel_statistics_and_los_validation():
    with pytest.raises(ValueError, match="'los'.*one of"):
        Scenario.generate(0, los="ray-traced")
    with pytest.raises(ValueError, match="'los'.*pass los="):
        Scenario.generate(0, extras={"los": "steering"})
    with pytest.raises(ValueError, match="'los'"):
        Scenario.generate(0).replace(extras={"los": 1})
    with pytest.raises(ValueError, match="'k_factor_device'.*>= 0"):
        Scenario.generate(0, k_factor_device=-1.0)
    with pytest.raises(ValueError, match="'seed'.*>= 0"):
        Scenario.generate(-1)
    with pytest.raises(ValueError, match="si_mean"):
        ChannelStatistics(np.ones((2, 3)), 0.5, np.ones((2, 2)), 0.5)
    with pytest.raises(ValueError, match="h_scatter_var"):
        ChannelStatistics(np.ones((2, 3)), -0.5, np.ones((3, 3)), 0.5)
    with pytest.raises(ValueError, match="n_slots"):
        ChannelStatistics(np.ones((2, 3)), 0.5, np.ones((3, 3)), 0.5).sample(
            np.random.default_rng(0), -1)


def test_meta_depth_is_limited():
    deep: dict = {}
    node = deep
    for _ in range(META_MAX_DEPTH):
        node["x"] = {}
        node = node["x"]
    with pytest.raises(ValueError, match="'meta'.*deeper than 32"):
        Scenario.generate(0, extras={"meta": deep})
    Scenario.generate(0, extras={"meta": deep["x"]})  # exactly META_MAX_DEPTH levels
    assert json_depth(deep, 100) == META_MAX_DEPTH + 1
    assert json_depth({"a": [1, {"b": []}]}, 10) == 4 and json_depth(5, 0) == 0
    assert json_depth([[[[1]]]], 2) == 3  # stops beyond the limit
