"""Tests of casadi_uav.presets and Scenario.preset: the realistic mission's values, its
reproducibility, its channel gain and the statistics that describe it (docs/presets.md)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from casadi_uav import Scenario, evaluate, load_scenario, save_scenario
from casadi_uav.presets import PRESETS, get_preset, noise_power, reference_gain
from casadi_uav.scenario import ZENG_ROTARY_WING

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Relative agreement of values computed two ways (round-off only).
REL_TOL = 1e-12
#: The preset's h against sqrt(beta_0) x the unit-power draw, relative: the same random
#: numbers combined in another order (at most 3.9e-16 measured on seeds 0-2).
SAME_DRAW_REL = 4e-15
#: Monte-Carlo slots of the channel-power check, and its tolerance in standard errors.
MC_SLOTS = 20_000
MC_STANDARD_ERRORS = 5.0

# Written out here, independent of the package: c, the 915 MHz carrier, -174 dBm/Hz + 60 dB
# (1 MHz) + 6 dB noise figure = -108 dBm.
WAVELENGTH = 299_792_458.0 / 915e6
BETA0 = (WAVELENGTH / (4.0 * math.pi)) ** 2
SIGMA2 = 10.0 ** (-10.8) * 1e-3


def test_realistic_values():
    sc = Scenario.preset("realistic", seed=0)
    assert (sc.K, sc.M, sc.N) == (4, 4, 8)
    assert (sc.L, sc.B, sc.p_max, sc.v_max, sc.t_move, sc.T) == (30.0, 1e6, 10.0, 20.0, 10.0,
                                                                 480.0)
    assert (sc.kappa, sc.beta, sc.eta) == (0.005, 0.01, 0.6)  # the paper's hardware
    assert sc.sigma2 == pytest.approx(SIGMA2, rel=REL_TOL)
    assert sc.extras["channel_gain"] == pytest.approx(BETA0, rel=REL_TOL)
    assert BETA0 == pytest.approx(6.80e-4, rel=1e-3)
    np.testing.assert_array_equal(sc.R, [1e9] * 4)  # the default demand
    np.testing.assert_array_equal(sc.q_start, [-100.0, -100.0])
    np.testing.assert_array_equal(sc.q_end, [100.0, -100.0])
    assert np.all(np.abs(sc.devices) <= 100.0) and np.max(np.abs(sc.devices)) > 50.0
    assert sc.propulsion.to_dict() == ZENG_ROTARY_WING
    assert sc.extras["area_half_width"] == 100.0
    assert sc.extras["k_factor_device"] == 0.1 and sc.extras["k_factor_si"] == 1.0
    assert sc.extras["meta"] == {"preset": "realistic", "carrier_hz": 915e6,
                                 "noise_figure_db": 6.0}
    assert sc.extras["name"] == "realistic mission, seed 0, R_k = 1e+09 bit"
    assert reference_gain(915e6) == pytest.approx(BETA0, rel=REL_TOL)
    assert noise_power(1e6, 6.0) == pytest.approx(SIGMA2, rel=REL_TOL)


def test_realistic_is_the_unit_draw_times_the_gain():
    """Same devices and H_si as the unit-power draw of the same seed, h = sqrt(beta_0) x its
    h (the construction examples/rotary_wing.py used before the preset)."""
    for seed in (0, 1, 7):
        sc = Scenario.preset("realistic", seed=seed, R=2.5e8)
        unit = Scenario.generate(seed, area_half_width=100.0, L=30.0)
        assert sc.devices.tobytes() == unit.devices.tobytes()
        assert sc.H_si.tobytes() == unit.H_si.tobytes()
        np.testing.assert_allclose(sc.h, math.sqrt(BETA0) * unit.h, rtol=SAME_DRAW_REL, atol=0)
        np.testing.assert_array_equal(sc.R, [2.5e8] * 4)


def test_preset_is_reproducible():
    a = Scenario.preset("realistic", seed=4, R=5e8)
    assert a.equals(Scenario.preset("realistic", seed=4, R=5e8))
    assert not np.array_equal(a.h, Scenario.preset("realistic", seed=5, R=5e8).h)


def test_statistics_reproduce_the_preset_bit_for_bit():
    sc = Scenario.preset("realistic", seed=3)
    rng = np.random.default_rng(3)
    devices = rng.uniform(-100.0, 100.0, size=(4, 2))
    h, H_si = sc.channel_statistics().sample(rng, sc.N)
    assert devices.tobytes() == sc.devices.tobytes()
    assert h.tobytes() == sc.h.tobytes() and H_si.tobytes() == sc.H_si.tobytes()


def test_statistics_describe_the_preset_channel_power(rng):
    """Mean and variance of the statistics are beta_0 times the unit ones; Monte Carlo: the
    mean power of h is beta_0, that of H_si 1."""
    stats = Scenario.preset("realistic", seed=0).channel_statistics()
    unit = Scenario.generate(0).channel_statistics()
    np.testing.assert_allclose(stats.h_mean, math.sqrt(BETA0) * unit.h_mean, rtol=REL_TOL)
    assert stats.h_scatter_var == pytest.approx(BETA0 * unit.h_scatter_var, rel=REL_TOL)
    np.testing.assert_array_equal(stats.si_mean, unit.si_mean)
    assert stats.si_scatter_var == unit.si_scatter_var
    h, H_si = stats.sample(rng, MC_SLOTS)
    for draws, power in ((h, BETA0), (H_si, 1.0)):
        values = np.abs(draws) ** 2
        se = float(np.std(values)) / math.sqrt(values.size)
        assert abs(float(np.mean(values)) - power) <= MC_STANDARD_ERRORS * se


def test_the_gain_is_a_reference_gain():
    """beta_0 scales the harvested power (11) and the SINR of the silent UAV (9) at one
    decision, as a reference gain at 1 m does (docs/formulation.md, section 1.3)."""
    sc = Scenario.preset("realistic", seed=2)
    unit = sc.replace(h=sc.h / math.sqrt(sc.extras["channel_gain"]))
    N, K, M = sc.N, sc.K, sc.M
    q = np.linspace(sc.q_start, sc.q_end, N + 2)[1:-1]
    P = np.full((N, K), 1e-5)
    X = np.repeat((np.eye(M) * 2.0)[None], N, axis=0).astype(complex)
    alpha = np.full(N, 0.5)
    a, b = evaluate(sc, q, P, X, alpha=alpha), evaluate(unit, q, P, X, alpha=alpha)
    gain = sc.extras["channel_gain"]
    np.testing.assert_allclose(a.harvested, gain * b.harvested, rtol=1e-10)
    np.testing.assert_allclose(a.sinr_silent, gain * b.sinr_silent, rtol=1e-10)


def test_overrides_and_extras():
    sc = Scenario.preset("realistic", seed=1, R=[1e8, 2e8, 3e8, 4e8], L=50.0,
                         extras={"name": "mine"})
    assert sc.L == 50.0 and sc.v_max == 20.0
    np.testing.assert_array_equal(sc.R, [1e8, 2e8, 3e8, 4e8])
    assert sc.extras["name"] == "mine"
    assert sc.extras["meta"]["overrides"] == ["L"] and sc.extras["meta"]["preset"] == "realistic"
    weak = Scenario.preset("realistic", seed=1, channel_gain=1e-4)
    assert weak.extras["channel_gain"] == 1e-4
    # the preset's own arguments are not changed by a call
    assert get_preset("realistic").arguments["L"] == 30.0


def test_bad_preset_input_names_the_problem():
    with pytest.raises(ValueError, match="unknown preset 'nope'.*realistic"):
        Scenario.preset("nope")
    with pytest.raises(ValueError, match="unknown field.*'altitude'"):
        Scenario.preset("realistic", altitude=3.0)
    for bad in (0.0, -1.0, 1e5, math.nan):
        with pytest.raises(ValueError, match="'channel_gain'"):
            Scenario.preset("realistic", channel_gain=bad)
    with pytest.raises(ValueError, match="'channel_gain'.*pass channel_gain="):
        Scenario.generate(0, extras={"channel_gain": 0.5})
    with pytest.raises(ValueError, match="'channel_gain'"):
        Scenario.generate(0).replace(extras={"channel_gain": "high"})


def test_generate_records_no_unit_gain():
    assert "channel_gain" not in Scenario.generate(0).extras
    assert Scenario.generate(0, channel_gain=0.25).extras["channel_gain"] == 0.25


def test_channel_gain_is_kept_through_json(tmp_path):
    sc = Scenario.preset("realistic", seed=6, R=5e8)
    save_scenario(sc, tmp_path / "realistic.json")
    loaded = load_scenario(tmp_path / "realistic.json")
    assert loaded.equals(sc)
    stats, again = sc.channel_statistics(), loaded.channel_statistics()
    np.testing.assert_array_equal(again.h_mean, stats.h_mean)
    assert again.h_scatter_var == stats.h_scatter_var


def test_docs_hold_every_preset_table():
    text = open(os.path.join(ROOT, "docs", "presets.md"), encoding="utf-8").read()
    for preset in PRESETS.values():
        assert f"## `{preset.name}`" in text
        assert preset.table_markdown() in text, f"docs/presets.md lacks the {preset.name} table"


@pytest.mark.slow
def test_a_start_that_ends_feasible_is_polished_at_the_realistic_scale():
    """Issue 27, item 5: seed 6 at 0.25 Gbit, fixed durations: the fixed-stage run ends
    Restoration_Failed at a verified point (92232.11 J, "feasible"); the polish (one warm run
    from it) converges, lower in energy."""
    from casadi_uav import METHODS

    sol = METHODS["joint-hd"].run(Scenario.preset("realistic", 6, R=2.5e8))
    assert sol.status == "success" and sol.info["start_strategy"] == "polish"
    assert sol.info["polished_status"] == "Restoration_Failed"
    assert sol.energy == pytest.approx(92229.93, rel=1e-6) and sol.energy < 92232.11
