"""Accepted ranges of every scenario field (issue 14, items 6 and 14).

Inside the ranges every intermediate stays finite and nothing warns; outside them the value is
an input error naming the field (a ValueError here, exit status 2 on the command line).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from casadi_uav import Scenario, evaluate
from casadi_uav.bounds import certified_bits_upper, certified_diagnosis
from casadi_uav.channel import channel_coefficients
from casadi_uav.cli import EXIT_BAD_INPUT, main
from casadi_uav.io import scenario_to_dict
from casadi_uav.joint import solve_joint
from casadi_uav.sca import solve_sca
from casadi_uav.scenario import (
    BOSHKOVSKA_LOGISTIC,
    CHANNEL_LIMIT,
    COORDINATE_LIMIT,
    FIELDS,
    MIN_CHANNEL_SINGULAR_VALUE,
    R_MAX,
    SCALAR_RANGES,
    SI_CHANNEL_LIMIT,
    SIZE_LIMITS,
)
from casadi_uav.solution import STATUSES

#: Scaling a channel onto its cap: this close below it (round-off of the scaling).
TOP = 1 - 1e-12
#: A small shape for the corner scenarios (cheap solves).
SMALL = {"K": 2, "M": 3, "N": 3}
#: Inside an open end of a range, relatively.
INSIDE = 1e-3


def inside_low(name: str) -> float:
    low, _, low_in, _, _ = SCALAR_RANGES[name]
    return low if low_in else (low + INSIDE if low == 0 else low * (1 + INSIDE))


def inside_high(name: str) -> float:
    _, high, _, high_in, _ = SCALAR_RANGES[name]
    return high if high_in else high * (1 - INSIDE)


def outside_low(name: str) -> float:
    low, _, low_in, _, _ = SCALAR_RANGES[name]
    return (low if not low_in else (-1e-9 if low == 0 else low * (1 - INSIDE)))


def outside_high(name: str) -> float:
    _, high, _, high_in, _ = SCALAR_RANGES[name]
    return high * (1 + INSIDE) if high_in else high


# --------------------------------------------------------------------------- the ranges
def test_paper_defaults_and_property_test_ranges_are_inside():
    Scenario.generate(0)
    for name, (low, high, *_rest) in SCALAR_RANGES.items():
        value = getattr(Scenario.generate(0), name)
        if value is None:  # an optional field at its default (T_max, battery_wh)
            continue
        assert low <= value <= high, name


@pytest.mark.parametrize("name", sorted(SCALAR_RANGES))
def test_each_scalar_accepts_its_range_ends(name):
    for value in (inside_low(name), inside_high(name)):
        assert getattr(Scenario.generate(0, **SMALL, **{name: value}), name) == value


@pytest.mark.parametrize("name", sorted(SCALAR_RANGES))
@pytest.mark.parametrize("where", ["low", "high", "absurd"])
def test_each_scalar_rejects_values_outside_naming_the_field(name, where):
    value = {"low": outside_low, "high": outside_high, "absurd": lambda n: 1e308}[where](name)
    with pytest.raises(ValueError) as info:
        Scenario.generate(0, **SMALL, **{name: value})
    message = str(info.value)
    assert f"'{name}'" in message and "\n" not in message
    assert "range" in message or "0 < eta <= 1" in message


def test_sizes_coordinates_demands_and_channels():
    with pytest.raises(ValueError, match=r"'N'.*<= 4096"):
        Scenario.generate(0, N=SIZE_LIMITS["N"] + 1)
    # M^2 N <= 2^20: K = M = 32 up to N = 1024 (checked before anything is drawn)
    with pytest.raises(ValueError, match=r"'N'.*<= 1024 for M = 32"):
        Scenario.generate(0, K=1, M=32, N=1025)
    with pytest.raises(ValueError, match="'N'"):  # used to be numpy's "maximum dimension"
        Scenario.generate(0, N=99999999999999999999)
    with pytest.raises(ValueError, match=r"'M'.*<= 32"):
        Scenario.generate(0, K=1, M=SIZE_LIMITS["M"] + 1, N=1)
    base = Scenario.generate(0, **SMALL)
    for name in ("q_start", "q_end", "devices"):
        far = np.array(getattr(base, name))
        far.flat[0] = 1.5 * COORDINATE_LIMIT
        with pytest.raises(ValueError, match=f"'{name}'.*within"):
            base.replace(**{name: far})
    with pytest.raises(ValueError, match="'R'.*<= 1e"):
        base.replace(R=[256.0, 2 * R_MAX])
    for name, limit in (("h", "10000"), ("H_si", "10")):
        with pytest.raises(ValueError, match=f"'{name}'.*<= {limit}"):
            base.replace(**{name: 2 * CHANNEL_LIMIT * np.ones_like(getattr(base, name))})
    base.replace(H_si=base.H_si * (SI_CHANNEL_LIMIT * TOP / np.max(np.abs(base.H_si))))  # in
    h = np.array(base.h)
    h[1, 1] = h[1, 0] + 1e-12 * h[1, 1]  # nearly the same channel: noise amplified ~1e24
    with pytest.raises(ValueError, match=r"'h'.*slot\(s\) \[1\].*nearly dependent"):
        base.replace(h=h)
    h[1, 1] = h[1, 0] + 10 * MIN_CHANNEL_SINGULAR_VALUE * base.h[1, 1]  # still accepted
    base.replace(h=h)


# --------------------------------------------------------------------------- finite inside
def corner_scenarios() -> dict[str, Scenario]:
    """All scalars at the bottom / top of their ranges, and each one alone at an end."""
    rng = np.random.default_rng(3)
    out = {
        "all_low": Scenario.generate(0, **SMALL, R=1e-3,
                                     **{n: inside_low(n) for n in SCALAR_RANGES}),
        "all_high": Scenario.generate(0, **SMALL, R=R_MAX,
                                      **{n: inside_high(n) for n in SCALAR_RANGES}),
    }
    for name in SCALAR_RANGES:
        out[f"{name}_low"] = Scenario.generate(1, **SMALL, **{name: inside_low(name)})
        out[f"{name}_high"] = Scenario.generate(1, **SMALL, **{name: inside_high(name)})
    base = Scenario.generate(2, **SMALL)
    out["far_away"] = base.replace(q_start=[-COORDINATE_LIMIT, COORDINATE_LIMIT],
                                   q_end=[COORDINATE_LIMIT, -COORDINATE_LIMIT],
                                   devices=rng.uniform(-COORDINATE_LIMIT, COORDINATE_LIMIT,
                                                       (2, 2)))
    out["strong_channels"] = base.replace(
        h=base.h * (CHANNEL_LIMIT * TOP / np.max(np.abs(base.h))),
        H_si=base.H_si * (SI_CHANNEL_LIMIT * TOP / np.max(np.abs(base.H_si))))
    weak = np.array(base.h)
    weak[:, 1] = weak[:, 0] + 2 * MIN_CHANNEL_SINGULAR_VALUE * base.h[:, 1]
    out["nearly_dependent"] = base.replace(h=weak, sigma2=SCALAR_RANGES["sigma2"][1])
    # the logistic harvester: each parameter at an end, the others Boshkovska's
    for spec in HARVESTER_SPECS:
        for end, value in (("low", spec.low), ("high", spec.high)):
            out[f"{spec.name}_{end}"] = Scenario.generate(
                1, **SMALL, harvester={**BOSHKOVSKA_LOGISTIC, spec.key: value})
    for end in ("low", "high"):
        out[f"harvester_all_{end}"] = Scenario.generate(1, **SMALL, harvester={
            "model": "logistic", **{s.key: getattr(s, end) for s in HARVESTER_SPECS}})
    return out


#: Scalar parameters of the logistic harvester (rows of FIELDS).
HARVESTER_SPECS = [s for s in FIELDS if s.group == "harvester" and s.kind == "scalar"]


CORNERS = corner_scenarios()


@pytest.mark.parametrize("name", sorted(CORNERS))
def test_every_intermediate_is_finite_and_nothing_warns_inside_the_ranges(name):
    sc = CORNERS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (overflow, invalid) fails the test
        coef = channel_coefficients(sc)
        for arr in (coef.gain, coef.noise, coef.interference, coef.harvest):
            assert np.all(np.isfinite(arr)), name
        q = np.linspace(sc.q_start, sc.q_end, sc.N + 2)[1:-1]
        X = np.stack([sc.p_max / (2 * sc.M * (1 + sc.kappa)) * np.eye(sc.M)] * sc.N)
        report = evaluate(sc, q, np.full((sc.N, sc.K), 1e-3 * sc.p_max), X)
        assert np.isfinite(report.energy) and np.all(np.isfinite(report.bits))
        assert np.all(np.isfinite(report.stored_energy))
        assert all(np.isfinite(v) for v in report.violations.values())
        assert not np.any(np.isnan(certified_bits_upper(sc)))
        assert certified_diagnosis(sc).message


@pytest.mark.parametrize("name", sorted(CORNERS))
def test_solvers_return_a_status_at_the_corners(name):
    """No exception and no warning from either solver, whatever the status."""
    sc = CORNERS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        solutions = [solve_joint(sc, ipopt_options={"max_iter": 60})]
        if sc.harvester.model == "linear":  # the SCA refuses the logistic harvester (section 7.2)
            solutions.append(solve_sca(sc, max_outer=1, max_inner=2))
    for sol in solutions:
        assert sol.status in STATUSES
        assert np.isfinite(sol.energy)


def test_sca_at_tiny_noise_returns_a_status():
    """Item 5: sigma^2 = 1e-12 used to raise 'Parameter value must be nonnegative'."""
    sol = solve_sca(Scenario.generate(0, N=4, sigma2=1e-12), max_outer=2, max_inner=4)
    assert sol.status in STATUSES


# --------------------------------------------------------------------------- command line
ABSURD = [("t_move", 1e308), ("L", 1e308), ("kappa", 1e308), ("beta", 1e308), ("T", 1e308),
          ("B", 1e308), ("p_max", 1e308), ("sigma2", 1e-300), ("v_max", 1e308)]


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("field, value", ABSURD)
def test_absurd_scenario_file_values_exit_2_naming_the_field(tmp_path, capsys, field, value):
    obj = scenario_to_dict(Scenario.generate(0, **SMALL))
    obj[field] = value
    path = tmp_path / "absurd.json"
    path.write_text(json.dumps(obj))
    code = main(["solve", "--method", "joint", "--scenario-file", str(path)])
    line = one_line(capsys.readouterr().err)
    assert code == EXIT_BAD_INPUT and f"'{field}'" in line


@pytest.mark.parametrize("argv, needle", [
    (["solve", "--method", "benchmark1", "--t-move", "1e308"], "'t_move'"),
    (["solve", "--method", "benchmark1", "--N", "99999999999999999999"], "--N"),
    (["montecarlo", "--methods", "benchmark1", "--t-move", "1e308", "--serial"], "'t_move'"),
    (["sweep", "--t-values", "1,1e308", "--N", "3"], "--t-values"),
    (["sweep", "--t-min", "1", "--t-max", "1e308", "--N", "3"], "--t-min/--t-max"),
])
def test_absurd_options_exit_2_before_any_solve(argv, needle, capsys, tmp_path):
    code = main(argv + ["--out", str(tmp_path / "out"), "--no-progress"])
    captured = capsys.readouterr()
    assert code == EXIT_BAD_INPUT and needle in one_line(captured.err)
    assert "E =" not in captured.out  # nothing was solved
