"""What is known of the channels before take-off: Rician statistics, and draws from them.

:class:`ChannelStatistics` holds the Rician means and scattered variances of the device
channels h and of the self-interference channel H_si (docs/formulation.md, section 1.3);
:meth:`ChannelStatistics.sample` draws exactly as :meth:`casadi_uav.Scenario.generate` does.
:func:`rician` and :func:`steering_vectors` are the draws and the line-of-sight model behind
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fields import LOS_MODELS, fail, is_real

__all__ = ["ChannelStatistics", "rician", "steering_vectors", "LOS_MODELS"]


def _scattered(rng: np.random.Generator, shape: tuple[int, ...], variance: float
               ) -> np.ndarray:
    """CN(0, variance) entries: real, then imaginary parts drawn as standard normals."""
    re = rng.standard_normal(shape)
    im = rng.standard_normal(shape)
    return math.sqrt(variance / 2.0) * (re + 1j * im)


def _rician_split(k_factor: float) -> tuple[float, float]:
    """(mu, nu^2) of a unit-power Rician K-factor: nu^2 = 1 / (1 + K_f), mu = sqrt(K_f nu^2)."""
    if not (k_factor >= 0 and math.isfinite(k_factor)):
        raise ValueError(f"k_factor = {k_factor!r} must be a finite number >= 0")
    nu2 = 1.0 / (1.0 + k_factor)
    return math.sqrt(k_factor * nu2), nu2


def rician(rng: np.random.Generator, shape: tuple[int, ...], k_factor: float) -> np.ndarray:
    """Draw i.i.d. Rician fading coefficients CN(mu, nu^2).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    shape : tuple of int
        Shape of the returned array.
    k_factor : float
        Rician K-factor mu^2 / nu^2 (dimensionless, >= 0). Normalised so that
        mu^2 + nu^2 = 1 (unit mean power), with a real LOS mean mu.

    Returns
    -------
    numpy.ndarray of complex128
        Samples with mean mu and variance nu^2 (real and imaginary parts each nu^2 / 2).
    """
    mu, nu2 = _rician_split(k_factor)
    return mu + _scattered(rng, shape, nu2)


def steering_vectors(devices: np.ndarray, L: float, M: int) -> np.ndarray:
    """Steering vectors of a half-wavelength uniform linear array towards each device.

    The array lies along the x axis at the centre of the area (0, 0), at altitude L:
    a_k[m] = exp(-1j pi m cos(phi_k)), cos(phi_k) = x_k / sqrt(x_k^2 + y_k^2 + L^2),
    m = 0..M-1 (docs/formulation.md, section 1.3). Every |a_k[m]| = 1.

    Parameters
    ----------
    devices : array, shape (K, 2)
        Horizontal device positions, m.
    L : float
        Altitude of the array, m (> 0).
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
    """What is known of the channels before take-off: Rician means and scattered variances.

    Every slot's h[n] and H_si[n] are independent draws h[n] = h_mean + CN(0, h_scatter_var)
    per entry and H_si[n] = si_mean + CN(0, si_scatter_var) per entry (docs/formulation.md,
    section 1.3); :meth:`sample` draws them exactly as :meth:`Scenario.generate` does.

    Attributes
    ----------
    h_mean : numpy.ndarray of complex, shape (K, M)
        Mean (line-of-sight part) of h_k[n] = ``h[n, k]`` (dimensionless).
    h_scatter_var : float
        Variance nu^2 of each entry's scattered part (real and imaginary parts nu^2 / 2 each).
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
            if not (is_real(value) and math.isfinite(value) and value >= 0):
                raise ValueError(f"ChannelStatistics.{name} = {value!r} must be a finite "
                                 "number >= 0")
            object.__setattr__(self, name, float(value))

    @classmethod
    def rician(cls, devices: np.ndarray, L: float, M: int, k_factor_device: float,
               k_factor_si: float, los: str = "common", gain: float = 1.0
               ) -> ChannelStatistics:
        """The statistics of :meth:`Scenario.generate`'s Rician draws.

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
            ``"steering"``: h_k has the mean mu a_k (:func:`steering_vectors`). H_si always has
            the common mean.
        gain : float
            Power gain beta_0 of h at 1 m (> 0; 1 in the paper): the mean of h is sqrt(beta_0)
            times the unit-power one and its scattered variance beta_0 nu^2 (docs/formulation.md,
            section 1.3). H_si keeps unit power.
        """
        if los not in LOS_MODELS:
            fail("los", los, f"must be one of {list(LOS_MODELS)}")
        devices = np.asarray(devices, float)
        K = devices.shape[0]
        mu, nu2 = _rician_split(k_factor_device)
        if gain != 1.0:  # (1.0: the unit-power numbers, bit for bit)
            mu, nu2 = math.sqrt(gain) * mu, gain * nu2
        mu_si, nu2_si = _rician_split(k_factor_si)
        if los == "common":
            h_mean = np.full((K, M), mu, dtype=complex)
        else:
            h_mean = mu * steering_vectors(devices, L, M)
        return cls(h_mean=h_mean, h_scatter_var=nu2, si_mean=np.full((M, M), mu_si,
                                                                     dtype=complex),
                   si_scatter_var=nu2_si)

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

        With the generator of :meth:`Scenario.generate` after its device draw, this returns
        the scenario's ``h`` and ``H_si`` bit for bit.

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
        h = self._draw(self.h_mean, self.h_scatter_var, rng, (int(n_slots), K, M))
        H_si = self._draw(self.si_mean, self.si_scatter_var, rng, (int(n_slots), M, M))
        return h, H_si

    @staticmethod
    def _draw(mean: np.ndarray, variance: float, rng: np.random.Generator,
              shape: tuple[int, ...]) -> np.ndarray:
        # mean + scattered: the complex sum rician() computes for a real mean mu (mu + 0j)
        return mean[None] + _scattered(rng, shape, variance)
