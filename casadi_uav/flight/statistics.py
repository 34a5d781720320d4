"""What is known of the channels before take-off: the Rician statistics of h and H_si.

Stand-in with the interface that :mod:`casadi_uav.scenario` is getting
(``ChannelStatistics``, ``Scenario.channel_statistics()``, ``Scenario.generate(los=...)``);
the flight package uses only :func:`channel_statistics`, :func:`generate` and
:class:`ChannelStatistics` from here, so replacing this module by those is local.

The paper's model (``Scenario.generate``): every entry of h_k[n] is CN(mu, nu^2) with
nu^2 = 1 / (1 + K_f), mu = sqrt(K_f nu^2) (the K-factor K_f = 0.1 for the devices, 1 for the
self-interference channel H_si), independently over the slots. ``los="steering"`` gives each
device its own line-of-sight part, mu a_k with a_k the steering vector of a half-wavelength
linear array (along x, at the centre of the area, altitude L) towards the device
(docs/formulation.md, section 9.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenario import PAPER_K_FACTOR_DEVICE, PAPER_K_FACTOR_SI, Scenario

__all__ = ["ChannelStatistics", "channel_statistics", "generate", "steering_vectors",
           "LOS_MODELS"]

#: Line-of-sight models of the device channels: the paper's common mean, or a steering vector
#: per device.
LOS_MODELS = ("common", "steering")


def _rician_split(k_factor: float) -> tuple[float, float]:
    """(mu, nu^2) of a unit-power Rician K-factor: nu^2 = 1 / (1 + K_f), mu = sqrt(K_f nu^2)."""
    if isinstance(k_factor, bool) or not (isinstance(k_factor, (int, float))
                                          and math.isfinite(k_factor) and k_factor >= 0):
        raise ValueError(f"k_factor = {k_factor!r} must be a finite number >= 0")
    nu2 = 1.0 / (1.0 + k_factor)
    return math.sqrt(k_factor * nu2), nu2


def _scattered(rng: np.random.Generator, shape: tuple[int, ...], variance: float
               ) -> np.ndarray:
    """CN(0, variance) entries: real, then imaginary parts drawn as standard normals (the
    order of :func:`casadi_uav.scenario.rician`)."""
    re = rng.standard_normal(shape)
    im = rng.standard_normal(shape)
    return math.sqrt(variance / 2.0) * (re + 1j * im)


def steering_vectors(devices: np.ndarray, L: float, M: int) -> np.ndarray:
    """Steering vectors a_k of a half-wavelength uniform linear array towards each device.

    The array lies along the x axis at the centre of the area (0, 0), at altitude L:
    a_k[m] = exp(-1j pi m cos(phi_k)), cos(phi_k) = x_k / sqrt(x_k^2 + y_k^2 + L^2),
    m = 0..M-1. Every |a_k[m]| = 1.

    Parameters
    ----------
    devices : array, shape (K, 2)
        Horizontal device positions, m.
    L : float
        Altitude of the array, m.
    M : int
        Number of antennas.

    Returns
    -------
    numpy.ndarray of complex, shape (K, M)
    """
    devices = np.asarray(devices, float)
    cos_phi = devices[:, 0] / np.sqrt(devices[:, 0] ** 2 + devices[:, 1] ** 2 + L**2)
    return np.exp(-1j * np.pi * np.arange(M)[None, :] * cos_phi[:, None])


@dataclass(frozen=True, eq=False)
class ChannelStatistics:
    """Rician means and scattered variances of the channels, the same in every slot.

    h[n] = h_mean + CN(0, h_scatter_var) per entry and H_si[n] = si_mean +
    CN(0, si_scatter_var) per entry, independent over the slots.

    Attributes
    ----------
    h_mean : numpy.ndarray of complex, shape (K, M)
        Mean (line-of-sight part) of h_k[n] = ``h[n, k]`` (dimensionless).
    h_scatter_var : float
        Variance nu^2 of each entry's scattered part (real and imaginary parts nu^2 / 2).
    si_mean : numpy.ndarray of complex, shape (M, M)
        Mean of H_u[n].
    si_scatter_var : float
        Variance of each entry of H_u[n] around its mean.
    """

    h_mean: np.ndarray
    h_scatter_var: float
    si_mean: np.ndarray
    si_scatter_var: float

    def __post_init__(self) -> None:
        for name in ("h_mean", "si_mean"):
            arr = np.array(getattr(self, name), dtype=complex)
            if arr.ndim != 2 or not np.all(np.isfinite(arr)):
                raise ValueError(f"ChannelStatistics.{name} must be a finite 2-D array, got "
                                 f"shape {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        K, M = self.h_mean.shape
        if self.si_mean.shape != (M, M):
            raise ValueError(f"ChannelStatistics.si_mean must have shape {(M, M)}, got "
                             f"{self.si_mean.shape}")
        for name in ("h_scatter_var", "si_scatter_var"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float, np.floating))
                                               and math.isfinite(value) and value >= 0):
                raise ValueError(f"ChannelStatistics.{name} = {value!r} must be a finite "
                                 "number >= 0")
            object.__setattr__(self, name, float(value))

    @classmethod
    def rician(cls, devices: np.ndarray, L: float, M: int, k_factor_device: float,
               k_factor_si: float, los: str = "common") -> ChannelStatistics:
        """The statistics of ``Scenario.generate``'s Rician draws.

        Parameters
        ----------
        devices : array, shape (K, 2)
            Device positions, m (used by ``los="steering"``).
        L : float
            Altitude, m (used by ``los="steering"``).
        M : int
            Number of antennas.
        k_factor_device, k_factor_si : float
            Rician K-factors mu^2 / nu^2 of h and H_si (dimensionless, >= 0).
        los : {"common", "steering"}
            ``"common"``: the paper's model, every entry of h has the same real mean mu;
            ``"steering"``: h_k has the mean mu a_k (:func:`steering_vectors`). H_si always
            has the common mean.
        """
        if los not in LOS_MODELS:
            raise ValueError(f"los = {los!r} must be one of {list(LOS_MODELS)}")
        devices = np.asarray(devices, float)
        K = devices.shape[0]
        mu, nu2 = _rician_split(k_factor_device)
        mu_si, nu2_si = _rician_split(k_factor_si)
        if los == "common":
            h_mean = np.full((K, M), mu, dtype=complex)
        else:
            h_mean = mu * steering_vectors(devices, L, M)
        return cls(h_mean=h_mean, h_scatter_var=nu2,
                   si_mean=np.full((M, M), mu_si, dtype=complex), si_scatter_var=nu2_si)

    @property
    def K(self) -> int:
        """Number of devices."""
        return self.h_mean.shape[0]

    @property
    def M(self) -> int:
        """Number of antennas."""
        return self.h_mean.shape[1]

    def sample(self, rng: np.random.Generator, n_slots: int) -> tuple[np.ndarray, np.ndarray]:
        """Draw the channels of ``n_slots`` slots: first every h, then every H_si.

        With the generator of ``Scenario.generate`` after its device draw, this returns the
        scenario's ``h`` and ``H_si`` bit for bit.

        Parameters
        ----------
        rng : numpy.random.Generator
        n_slots : int
            Number of slots (>= 0).

        Returns
        -------
        h : numpy.ndarray of complex, shape (n_slots, K, M)
        H_si : numpy.ndarray of complex, shape (n_slots, M, M)
        """
        if isinstance(n_slots, bool) or not isinstance(n_slots, (int, np.integer)) or (
                n_slots < 0):
            raise ValueError(f"n_slots = {n_slots!r} must be an integer >= 0")
        K, M = self.h_mean.shape
        h = self.h_mean[None] + _scattered(rng, (int(n_slots), K, M), self.h_scatter_var)
        H_si = self.si_mean[None] + _scattered(rng, (int(n_slots), M, M), self.si_scatter_var)
        return h, H_si


def _los_of(scenario: Scenario) -> str:
    meta = scenario.extras.get("meta", {})
    return str(scenario.extras.get("los", meta.get("los", "common")))


def channel_statistics(scenario: Scenario) -> ChannelStatistics:
    """The channel statistics of a scenario known before take-off (:class:`ChannelStatistics`).

    Built from ``extras``: the K-factors ``k_factor_device`` and ``k_factor_si`` and the LOS
    model that :func:`generate` recorded, with the devices and the altitude L of the scenario.
    A scenario without them (e.g. a hand-written file) gets the paper's K-factors 0.1 and 1
    and the common LOS model.
    """
    return ChannelStatistics.rician(
        scenario.devices, scenario.L, scenario.M,
        float(scenario.extras.get("k_factor_device", PAPER_K_FACTOR_DEVICE)),
        float(scenario.extras.get("k_factor_si", PAPER_K_FACTOR_SI)),
        _los_of(scenario))


def generate(seed: int = 0, *, los: str = "common", **kwargs) -> Scenario:
    """``Scenario.generate(seed, **kwargs)`` with the LOS model ``los``.

    ``"common"`` is ``Scenario.generate`` itself; ``"steering"`` draws the same devices and
    the same scattered parts (one generator, the same order), with the device channels'
    mean mu a_k (:func:`steering_vectors`) instead of mu, and records ``los`` in
    ``extras["meta"]["los"]``.

    Parameters
    ----------
    seed : int
    los : {"common", "steering"}
    **kwargs
        Arguments of ``Scenario.generate`` (K-factors, area, fields).

    Returns
    -------
    Scenario
    """
    if los not in LOS_MODELS:
        raise ValueError(f"los = {los!r} must be one of {list(LOS_MODELS)}")
    base = Scenario.generate(seed, **kwargs)
    if los == "common":
        return base
    rng = np.random.default_rng(seed)
    a = float(kwargs.get("area_half_width", 1.0))
    rng.uniform(-a, a, size=(base.K, 2))  # the device draw of Scenario.generate
    stats = ChannelStatistics.rician(base.devices, base.L, base.M,
                                     float(kwargs.get("k_factor_device",
                                                      PAPER_K_FACTOR_DEVICE)),
                                     float(kwargs.get("k_factor_si", PAPER_K_FACTOR_SI)),
                                     los)
    h, H_si = stats.sample(rng, base.N)
    extras = dict(base.extras)
    extras["meta"] = {**extras.get("meta", {}), "los": los}
    return base.replace(h=h if "h" not in kwargs else base.h,
                        H_si=H_si if "H_si" not in kwargs else base.H_si, extras=extras)
