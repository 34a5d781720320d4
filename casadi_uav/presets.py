"""Named missions: the arguments of :meth:`casadi_uav.Scenario.generate` for a real system.

A preset is data: the fields it sets, the demand it uses unless told, and the table of its
values with their sources (docs/presets.md holds :meth:`Preset.table_markdown` of every preset;
a test keeps them equal). :meth:`casadi_uav.Scenario.preset` draws one::

    Scenario.preset("realistic", seed=3, R=1e9)          # R_k = 1 Gbit for every device
    Scenario.preset("realistic", seed=3, L=50.0)         # any argument of generate overrides

The registry :data:`PRESETS` lists them by name; :func:`get_preset` finds one (a
``ValueError`` names an unknown one). This module imports nothing of the package, so the
scenario module can offer the presets without an import cycle.

``"realistic"`` -- the mission of examples/rotary_wing.py: the paper's K = M = 4, N = 8,
kappa, beta, eta and Rician K-factors, at a realistic scale, with the rotary-wing UAV of Zeng,
Xu and Zhang (IEEE TWC 2019, Table I): devices over 200 m x 200 m, altitude 30 m, a 915 MHz
link of 1 MHz bandwidth, the thermal noise of a 6 dB receiver, P_max = 10 W, v_max = 20 m/s,
flights of 10 s and 8 hover slots of 60 s (docs/presets.md). The package's path gain (1) is
1 / (L^2 + d^2), a unit gain at 1 m; the free-space gain at 1 m of the carrier,
beta_0 = (lambda / 4 pi)^2 (:func:`reference_gain`), enters as the scenario's recorded
``channel_gain``: h = sqrt(beta_0) x the unit-power Rician draw, and
``Scenario.channel_statistics()`` describes those channels (docs/formulation.md, section 1.3).
The self-interference channel keeps the paper's unit-power draw.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Preset", "PRESETS", "get_preset", "reference_gain", "noise_power",
           "SPEED_OF_LIGHT", "NOISE_DENSITY_DBM_HZ", "REALISTIC_CARRIER_HZ",
           "REALISTIC_NOISE_FIGURE_DB", "REALISTIC_AREA_HALF_WIDTH", "REALISTIC_FIELDS",
           "REALISTIC_DEMAND"]

#: Speed of light, m/s.
SPEED_OF_LIGHT = 299_792_458.0
#: Thermal noise density k T0 at T0 = 290 K, dBm/Hz.
NOISE_DENSITY_DBM_HZ = -174.0


def reference_gain(carrier_hz: float) -> float:
    """Free-space channel power gain at 1 m, (lambda / (4 pi))^2 (Friis, isotropic antennas).

    Parameters
    ----------
    carrier_hz : float
        Carrier frequency, Hz (> 0).

    Returns
    -------
    float
        beta_0, dimensionless (6.80e-4, -31.7 dB, at 915 MHz).
    """
    if not (carrier_hz > 0 and math.isfinite(carrier_hz)):
        raise ValueError(f"carrier_hz = {carrier_hz!r} must be a finite number > 0 (Hz)")
    wavelength = SPEED_OF_LIGHT / carrier_hz
    return (wavelength / (4.0 * math.pi)) ** 2


def noise_power(bandwidth_hz: float, noise_figure_db: float) -> float:
    """Receiver noise power k T0 B F, W.

    Parameters
    ----------
    bandwidth_hz : float
        B, Hz (> 0).
    noise_figure_db : float
        F, dB.

    Returns
    -------
    float
        sigma^2, W (1.58e-14 W, -108 dBm, for B = 1 MHz and F = 6 dB).
    """
    if not (bandwidth_hz > 0 and math.isfinite(bandwidth_hz)):
        raise ValueError(f"bandwidth_hz = {bandwidth_hz!r} must be a finite number > 0 (Hz)")
    dbm = NOISE_DENSITY_DBM_HZ + 10.0 * math.log10(bandwidth_hz) + noise_figure_db
    return 10.0 ** ((dbm - 30.0) / 10.0)


@dataclass(frozen=True)
class Preset:
    """One named mission.

    Attributes
    ----------
    name : str
        Registry key (``Scenario.preset(name, ...)``).
    description : str
        One line, for listings and ``--help``.
    arguments : Mapping
        Keyword arguments of :meth:`casadi_uav.Scenario.generate` (fields and draw
        settings, units of :data:`casadi_uav.scenario.FIELDS`), without the seed and R.
    demand : float
        R_k of every device when the caller gives none, bit.
    meta : Mapping
        Notes recorded in the scenario's ``extras["meta"]`` (with ``"preset": name``).
    rows : tuple of (str, str, str)
        The table of docs/presets.md: quantity, value, source.
    """

    name: str
    description: str
    arguments: Mapping[str, Any]
    demand: float
    meta: Mapping[str, Any] = field(default_factory=dict)
    rows: tuple[tuple[str, str, str], ...] = ()

    def generate_arguments(self, seed: int, R: Any = None,
                           overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The keyword arguments of :meth:`Scenario.generate` (besides the seed) for one draw.

        Parameters
        ----------
        seed : int
            Seed of the draw (only named in ``extras["name"]``).
        R : float or array, optional
            Demand R_k, bit (a scalar for every device; default :attr:`demand`).
        overrides : mapping, optional
            Arguments of ``generate`` replacing the preset's (an ``extras`` dict is merged
            into the preset's; ``extras["meta"]`` then lists the overridden names).

        Returns
        -------
        dict
        """
        overrides = dict(overrides or {})
        demand = self.demand if R is None else R
        kwargs: dict[str, Any] = {key: (dict(value) if isinstance(value, Mapping) else value)
                                  for key, value in self.arguments.items()}
        user_extras = overrides.pop("extras", None)
        kwargs.update(overrides)
        demand_text = (f"{float(demand):g} bit" if not hasattr(demand, "__len__")
                       else "per device")
        meta = {"preset": self.name, **dict(self.meta)}
        if overrides:
            meta["overrides"] = sorted(overrides)
        extras: dict[str, Any] = {"name": f"{self.name} mission, seed {seed}, R_k = "
                                          f"{demand_text}", "meta": meta}
        if isinstance(user_extras, Mapping):
            extras.update(user_extras)
        elif user_extras is not None:
            extras = user_extras  # refused, naming 'extras', by the scenario's validation
        kwargs.update(R=demand, extras=extras)
        return kwargs

    def table_markdown(self) -> str:
        """The Markdown table of :attr:`rows` (docs/presets.md holds it), ending with a newline."""
        lines = ["| quantity | value | source |", "|---|---|---|"]
        lines += [f"| {q} | {v} | {s} |" for q, v, s in self.rows]
        return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- realistic
#: Carrier of the WPT beam and of the uplink, Hz (the 902-928 MHz ISM band).
REALISTIC_CARRIER_HZ = 915e6
#: Noise figure of the UAV's receiver, dB.
REALISTIC_NOISE_FIGURE_DB = 6.0
#: Half side of the square the devices are drawn in, m (devices over 200 m x 200 m).
REALISTIC_AREA_HALF_WIDTH = 100.0
#: Scalar fields of the realistic mission (units of :data:`casadi_uav.scenario.FIELDS`):
#: altitude L (m), bandwidth B (Hz), P_max (W), v_max (m/s), flight time t (s), hover time T
#: (s).
REALISTIC_FIELDS: dict[str, float] = {"L": 30.0, "B": 1e6, "p_max": 10.0, "v_max": 20.0,
                                      "t_move": 10.0, "T": 480.0}
#: Default demand R_k of the realistic mission, bit (the sweep of examples/rotary_wing.py
#: goes from 0.25 to 1.25 Gbit).
REALISTIC_DEMAND = 1e9



def _sci(value: float) -> str:
    """``value`` with 3 significant digits and a plain exponent, e.g. ``6.80e-4``."""
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


_A = REALISTIC_AREA_HALF_WIDTH
_BETA0 = reference_gain(REALISTIC_CARRIER_HZ)
_SIGMA2 = noise_power(REALISTIC_FIELDS["B"], REALISTIC_NOISE_FIGURE_DB)

_REALISTIC = Preset(
    name="realistic",
    description="rotary-wing UAV (Zeng et al.) over 200 m x 200 m at 30 m, 915 MHz, 1 MHz, "
                "Gbit demands",
    arguments={"area_half_width": _A, "sigma2": _SIGMA2, "q_start": (-_A, -_A),
               "q_end": (_A, -_A), "propulsion": {"model": "rotary-wing"},
               "channel_gain": _BETA0, **REALISTIC_FIELDS},
    demand=REALISTIC_DEMAND,
    meta={"carrier_hz": REALISTIC_CARRIER_HZ,
          "noise_figure_db": REALISTIC_NOISE_FIGURE_DB},
    rows=(
        ("devices", "K = 4, uniform in 200 m x 200 m (`area_half_width` = 100 m)",
         "sensors spread over a field or a site that one flight serves"),
        ("start, end", "(-100, -100) m to (100, -100) m", "the paper's corners, scaled"),
        ("altitude L", "30 m", "above trees and most buildings, below the 120 m ceiling of "
         "the EU open category and of FAA Part 107"),
        ("carrier", "915 MHz", "the ISM band of commercial RF power transfer and of sub-GHz "
         "IoT links; beam and uplink share it, as the paper's self-interference model "
         "assumes"),
        ("gain at 1 m, β₀ (`channel_gain`)",
         f"(λ/4π)² = {_sci(_BETA0)} ({10 * math.log10(_BETA0):.1f} dB), "
         f"λ = {SPEED_OF_LIGHT / REALISTIC_CARRIER_HZ:.3f} m",
         "free space, isotropic antennas (Friis). The path gain (1) is 1/(L² + d²), a unit "
         "gain at 1 m, so β₀ enters the channels: h = √β₀ × the Rician draw. This is exactly "
         "a reference gain: the harvested power (11) and the SINR (9) both scale with β₀ "
         "(the zero-forcing vector scales with 1/√β₀)"),
        ("bandwidth B", "1 MHz", "the 1 MHz channel of IEEE 802.11ah (Wi-Fi HaLow), the "
         "sub-GHz IoT mode of Wi-Fi"),
        ("noise σ₀²", f"-174 dBm/Hz + 60 dB + 6 dB = -108 dBm = {_sci(_SIGMA2)} W",
         "thermal noise at 290 K over 1 MHz, noise figure 6 dB (a low-cost receiver)"),
        ("P_max", "10 W (40 dBm)", "the paper's value. It is above what an unlicensed 915 MHz "
         "transmitter may radiate in the US (FCC 15.247: 1 W conducted, 4 W EIRP), so it "
         "needs an experimental or licensed setting"),
        ("UAV", "rotary wing, Zeng et al.'s Table I (2 kg)",
         "P(0) = 168.5 W, P_min = 126.0 W at 10.2 m/s (docs/formulation.md, section 1.2)"),
        ("v_max", "20 m/s", "the top speed of 1.4-2 kg camera quadcopters (e.g. DJI Phantom "
         "4: 20 m/s in sport mode)"),
        ("moving time t", "10 s", "at v_max a flight can cross 200 m; at 10.2 m/s it covers "
         "102 m; the 141 m from the start to the centre (benchmark 1) takes 7.1 s"),
        ("hover time T", "480 s (N = 8 slots of 60 s)", "the mission lasts T + 9 t = 9.5 min; "
         "its 92-95 kJ (26 Wh) fit the 81-89 Wh battery of such a quadcopter"),
        ("demand R_k", "1 Gbit per device unless given (`R`); examples/rotary_wing.py sweeps "
         "0.25, 0.5, 1, 1.25 Gbit", "31-156 MB, e.g. 60-300 camera-trap photos of 0.5 MB, or "
         "0.5-2.7 h of 16-bit audio at 8 kHz from an acoustic monitor"),
        ("κ, β, η, K-factors, K = M = 4, N = 8", "the paper's",
         "the hardware model is not changed. η = 0.6 (linear) is optimistic at the microwatts "
         "harvested here. H_u keeps the paper's unit-power draw (0 dB coupling before the "
         "distortion factors)"),
    ),
)

#: Every preset, by name.
PRESETS: dict[str, Preset] = {p.name: p for p in (_REALISTIC,)}


def get_preset(name: str) -> Preset:
    """The :class:`Preset` called ``name``.

    Raises
    ------
    ValueError
        Naming the unknown preset and the known ones.
    """
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    return PRESETS[name]
