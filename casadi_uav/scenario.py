"""Scenario of problem (14): every parameter, device positions and channel draws.

The defaults are the parameters of Section V of the paper (docs/formulation.md, section 1):
K = M = 4, N = 8, T = 60 s, B = 10 Hz, R_k = 256 bit, L = 2 m, q_ui = [-1, -1],
q_uf = [1, -1], V_max = 10 m/s, P_max = 10 W, kappa = 0.005, beta = 0.01, eta = tau = 0.6,
sigma_0^2 = 0.01 and a moving time t = 1 s.

Every field has an accepted range (:data:`SCALAR_RANGES`, :data:`SIZE_LIMITS`,
:data:`COORDINATE_LIMIT`, :data:`CHANNEL_LIMIT`, :data:`MIN_CHANNEL_SINGULAR_VALUE`,
:data:`R_MAX`; the table is in the README, section "Reliability"): physically sensible, and
small enough that every intermediate of the evaluator, the channel coefficients, the certified
bounds and the solvers stays finite. A value outside it raises ``ValueError`` naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Scenario", "Harvester", "rician", "PAPER_DEFAULTS", "HARVESTER_MODELS",
           "BOSHKOVSKA_LOGISTIC", "SCALAR_RANGES", "accepted_range"]

#: Section V parameters (scalars only); arrays are drawn by :meth:`Scenario.generate`.
PAPER_DEFAULTS: dict[str, Any] = {
    "K": 4,
    "M": 4,
    "N": 8,
    "T": 60.0,
    "B": 10.0,
    "L": 2.0,
    "v_max": 10.0,
    "p_max": 10.0,
    "kappa": 0.005,
    "beta": 0.01,
    "eta": 0.6,
    "tau": 0.6,
    "sigma2": 0.01,
    "t_move": 1.0,
}
PAPER_R_BITS = 256.0
PAPER_Q_START = (-1.0, -1.0)
PAPER_Q_END = (1.0, -1.0)
PAPER_K_FACTOR_DEVICE = 0.1
PAPER_K_FACTOR_SI = 1.0

_SCALARS = ("T", "B", "L", "v_max", "p_max", "kappa", "beta", "eta", "tau", "sigma2", "t_move")

#: Accepted range of each scalar field: (low, high, low included, high included, unit).
#: Physically sensible (a flight of at most ~11 days, altitudes 1 cm to 10 km, speeds up to
#: Mach 3, powers 1 nW to 1 MW, noise from below thermal noise at 1 Hz up to 100 W,
#: distortion coefficients below 1) and small enough that every intermediate stays finite
#: (e.g. tau d^2 / t^2 <= 1e6 (2e6 m)^2 / (1e-3 s)^2 ~ 4e24 J; noise amplification of zero
#: forcing <= 1 / MIN_CHANNEL_SINGULAR_VALUE^2 = 1e16).
SCALAR_RANGES: dict[str, tuple[float, float, bool, bool, str]] = {
    "T": (1e-3, 1e6, True, True, "s"),
    "B": (1e-3, 1e9, True, True, "Hz"),
    "L": (1e-2, 1e4, True, True, "m"),
    "v_max": (1e-3, 1e3, True, True, "m/s"),
    "p_max": (1e-9, 1e6, True, True, "W"),
    "kappa": (0.0, 1.0, True, False, ""),
    "beta": (0.0, 1.0, True, False, ""),
    "eta": (0.0, 1.0, False, True, ""),
    "tau": (1e-6, 1e6, True, True, "J s^2/m^2"),
    "sigma2": (1e-21, 1e2, True, True, "W"),
    "t_move": (1e-3, 1e5, True, True, "s"),
}
#: Largest number of antennas M (K <= M) and of hover slots N.
SIZE_LIMITS = {"M": 64, "N": 10_000}
#: Largest |coordinate| of q_start, q_end and the devices, m (1000 km).
COORDINATE_LIMIT = 1e6
#: Largest |entry| of the small-scale fading h and of the self-interference channel H_si
#: (dimensionless; the generated draws have unit mean power).
CHANNEL_LIMIT = 1e4
#: Smallest singular value of each slot's K x M device-channel matrix h[n]: zero forcing (7)
#: amplifies the noise by up to 1 / s_min^2, which stays <= 1e16.
MIN_CHANNEL_SINGULAR_VALUE = 1e-8
#: Largest demand R_k, bit (a terabit).
R_MAX = 1e12
#: Keys of ``extras`` (top-level keys of a scenario file besides the physical fields):
#: what :meth:`Scenario.generate` records, a ``name`` and a free-form ``meta`` object.
EXTRA_KEYS = ("seed", "k_factor_device", "k_factor_si", "area_half_width", "name", "meta")


def _number(value: float) -> str:
    return f"{value:g}"


def accepted_range(name: str) -> str:
    """The accepted range of a scalar field as text, e.g. ``"0.001 <= T <= 1e+06 s"``."""
    low, high, low_in, high_in, unit = SCALAR_RANGES[name]
    text = (f"{_number(low)} {'<=' if low_in else '<'} {name} {'<=' if high_in else '<'} "
            f"{_number(high)}")
    return f"{text} {unit}".rstrip()


def _check_scalar_range(name: str, value: float) -> None:
    low, high, low_in, high_in, _ = SCALAR_RANGES[name]
    if name == "eta":
        if not 0 < value <= 1:
            _fail(name, value, "must satisfy 0 < eta <= 1")
        return
    if low == 0.0 and low_in and value < 0:
        _fail(name, value, f"must be >= 0 (accepted range {accepted_range(name)})")
    if low > 0 and value <= 0:
        _fail(name, value, f"must be > 0 (accepted range {accepted_range(name)})")
    below = value < low if low_in else value <= low
    above = value > high if high_in else value >= high
    if below or above:
        _fail(name, value, f"is outside the accepted range {accepted_range(name)}")


def _check_sizes(K: int, M: int, N: int) -> None:
    """Integer sizes (already ints): 1 <= K <= M <= SIZE_LIMITS["M"], 1 <= N <= limit."""
    if K < 1:
        _fail("K", K, "must be >= 1")
    if M < 1:
        _fail("M", M, "must be >= 1")
    if N < 1:
        _fail("N", N, "must be >= 1")
    if M > SIZE_LIMITS["M"]:
        _fail("M", M, f"must be <= {SIZE_LIMITS['M']} (accepted range 1 <= M <= "
              f"{SIZE_LIMITS['M']})")
    if N > SIZE_LIMITS["N"]:
        _fail("N", N, f"must be <= {SIZE_LIMITS['N']} (accepted range 1 <= N <= "
              f"{SIZE_LIMITS['N']})")
    if K > M:
        _fail("K", K, f"must be <= M = {M} (zero forcing (7) needs K <= M)")


def _check_extras(extras: dict) -> None:
    unknown = [k for k in extras if k not in EXTRA_KEYS]
    if unknown:
        _fail("extras", sorted(map(str, unknown)), f"unknown key(s); extras may only hold "
              f"{list(EXTRA_KEYS)} (free-form notes go into extras['meta'], a dict)")
    if "meta" in extras and not isinstance(extras["meta"], dict):
        _fail("meta", extras["meta"], "must be an object (a dict) of free-form notes")
    if "name" in extras and not isinstance(extras["name"], str):
        _fail("name", extras["name"], "must be a string")
    if "seed" in extras and (isinstance(extras["seed"], bool)
                             or not isinstance(extras["seed"], (int, np.integer))):
        _fail("seed", extras["seed"], "must be an integer")
    for key in ("k_factor_device", "k_factor_si", "area_half_width"):
        if key in extras:
            value = extras[key]
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                 np.floating)):
                _fail(key, value, "must be a number")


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
    if not (k_factor >= 0 and math.isfinite(k_factor)):
        raise ValueError(f"k_factor = {k_factor!r} must be a finite number >= 0")
    nu2 = 1.0 / (1.0 + k_factor)
    mu = math.sqrt(k_factor * nu2)
    re = rng.standard_normal(shape)
    im = rng.standard_normal(shape)
    return mu + math.sqrt(nu2 / 2.0) * (re + 1j * im)


#: Known harvester models: the paper's linear eta p_in, and the logistic (saturating) model.
HARVESTER_MODELS = ("linear", "logistic")
#: Parameters of the logistic harvester measured by Boshkovska et al. (a in 1/W, b and p_sat
#: in W).
BOSHKOVSKA_LOGISTIC = {"model": "logistic", "a": 150.0, "b": 0.014, "p_sat": 0.024}


@dataclass(frozen=True)
class Harvester:
    """The energy harvester of every device: received RF power p_in -> harvested power.

    ``"linear"`` is the paper's (11): Phi(p_in) = eta p_in. ``"logistic"`` saturates
    (docs/formulation.md, section 7.2):
    Phi(p_in) = p_sat (sigma(a (p_in - b)) - Omega) / (1 - Omega), sigma the logistic
    function, Omega = sigma(-a b), so Phi(0) = 0 and Phi < p_sat; ``eta`` is not used then.

    Attributes
    ----------
    model : {"linear", "logistic"}
    a : float or None
        Steepness, 1/W (logistic only, > 0).
    b : float or None
        Turning point, W (logistic only, > 0).
    p_sat : float or None
        Saturation power, W (logistic only, > 0).
    """

    model: str = "linear"
    a: float | None = None
    b: float | None = None
    p_sat: float | None = None

    def __post_init__(self) -> None:
        if self.model not in HARVESTER_MODELS:
            _fail("harvester.model", self.model, f"must be one of {list(HARVESTER_MODELS)}")
        names = ("a", "b", "p_sat")
        if self.model == "linear":
            given = [n for n in names if getattr(self, n) is not None]
            if given:
                _fail(f"harvester.{given[0]}", getattr(self, given[0]),
                      "is not a parameter of the linear model (it uses eta)")
            return
        for name in names:
            value = getattr(self, name)
            if value is None:
                _fail(f"harvester.{name}", value, "is required by the logistic model")
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                 np.floating)):
                _fail(f"harvester.{name}", value, "must be a real number")
            value = float(value)
            if not (math.isfinite(value) and value > 0):
                _fail(f"harvester.{name}", value, "must be a finite number > 0")
            object.__setattr__(self, name, value)
        if self.a * self.b > 700.0:
            _fail("harvester.a", self.a, f"times b = {self.b} must be <= 700 (exp(a b) must "
                  "stay finite)")

    @classmethod
    def from_value(cls, value: Any) -> Harvester:
        """A Harvester from a Harvester, a dict ``{"model": ..., ...}`` or None (linear).

        Raises
        ------
        ValueError
            Naming the unknown key or the invalid field (``harvester.<name>``).
        """
        if value is None:
            return cls()
        if isinstance(value, Harvester):
            return value
        if not isinstance(value, dict):
            _fail("harvester", value, 'must be an object like {"model": "linear"}')
        unknown = sorted(set(value) - {"model", "a", "b", "p_sat"})
        if unknown:
            _fail("harvester", value, f"has unknown key(s) {unknown}")
        if "model" not in value:
            _fail("harvester", value, "needs a 'model'")
        return cls(**value)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the harvester."""
        if self.model == "linear":
            return {"model": "linear"}
        return {"model": self.model, "a": self.a, "b": self.b, "p_sat": self.p_sat}

    @property
    def linear(self) -> bool:
        """True for the paper's linear model."""
        return self.model == "linear"


def _same_value(a: Any, b: Any) -> bool:
    """Exact equality of nested extras (NumPy arrays compared as arrays, not elementwise)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and bool(np.array_equal(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_value(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _fail(name: str, value: Any, rule: str) -> None:
    raise ValueError(f"Scenario field '{name}' = {value!r} is invalid: {rule}")


@dataclass(frozen=True, eq=False)
class Scenario:
    """One instance of problem (14).

    Attributes
    ----------
    K : int
        Number of ground IoT devices (K <= M, zero forcing (7) needs it).
    M : int
        Number of UAV antennas.
    N : int
        Number of hover slots (>= 1).
    T : float
        Total hover time, s; each slot lasts T / N.
    B : float
        Bandwidth, Hz.
    L : float
        UAV altitude, m.
    v_max : float
        Maximum UAV speed V_max, m/s (14d).
    p_max : float
        Maximum WPT power P_max, W (14d).
    kappa : float
        Transmitter distortion coefficient (4), dimensionless, >= 0.
    beta : float
        Receiver distortion coefficient (3), dimensionless, >= 0.
    eta : float
        Energy-harvesting efficiency (11), 0 < eta <= 1.
    tau : float
        Propulsion energy coefficient of (12), J s^2 / m^2: a flight of length d in the moving
        time t costs E_p = tau d^2 / t^2, J.
    sigma2 : float
        Receiver noise power sigma_0^2, W.
    t_move : float
        Moving time t between consecutive hover points, s.
    R : numpy.ndarray, shape (K,)
        Bits each device must upload, bit.
    q_start, q_end : numpy.ndarray, shape (2,)
        Start q_ui and end q_uf of the trajectory (14c), m.
    devices : numpy.ndarray, shape (K, 2)
        Horizontal device positions q_k, m.
    h : numpy.ndarray of complex, shape (N, K, M)
        Small-scale fading h_k[n] = ``h[n, k]`` (dimensionless).
    H_si : numpy.ndarray of complex, shape (N, M, M)
        Self-interference channel H_u[n] (dimensionless).
    harvester : Harvester
        Harvest model of the devices (:class:`Harvester`; a dict is accepted). Default the
        paper's linear eta p_in.
    extras : dict
        Optional metadata, only the keys of :data:`EXTRA_KEYS`: what :meth:`generate`
        records (seed, K-factors, area half width), a ``name`` and a free-form ``meta`` dict;
        kept through JSON round trips (top-level keys of the file).

    Every field must lie in its accepted range (module docstring); otherwise ``ValueError``
    names the field.
    """

    K: int
    M: int
    N: int
    T: float
    B: float
    L: float
    v_max: float
    p_max: float
    kappa: float
    beta: float
    eta: float
    tau: float
    sigma2: float
    t_move: float
    R: np.ndarray
    q_start: np.ndarray
    q_end: np.ndarray
    devices: np.ndarray
    h: np.ndarray
    H_si: np.ndarray
    harvester: Harvester = field(default_factory=Harvester)
    extras: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        for name in ("K", "M", "N"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    _fail(name, value, "must be an integer")
            object.__setattr__(self, name, int(value))
        _check_sizes(self.K, self.M, self.N)
        for name in _SCALARS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                 np.floating)):
                _fail(name, value, "must be a real number")
            value = float(value)
            if not math.isfinite(value):
                _fail(name, value, "must be finite")
            object.__setattr__(self, name, value)
            _check_scalar_range(name, value)

        K, M, N = self.K, self.M, self.N
        self._set_array("R", float, (K,))
        if np.any(self.R <= 0):
            _fail("R", self.R.tolist(), "every R_k must be > 0 (bit)")
        if np.any(self.R > R_MAX):
            _fail("R", self.R.tolist(), f"every R_k must be <= {_number(R_MAX)} bit (accepted "
                  f"range 0 < R_k <= {_number(R_MAX)} bit)")
        for name, shape in (("q_start", (2,)), ("q_end", (2,)), ("devices", (K, 2))):
            self._set_array(name, float, shape)
            if np.any(np.abs(getattr(self, name)) > COORDINATE_LIMIT):
                _fail(name, f"<array with |coordinate| up to "
                      f"{_number(float(np.max(np.abs(getattr(self, name)))))} m>",
                      f"every coordinate must be within +-{_number(COORDINATE_LIMIT)} m")
        self._set_array("h", complex, (N, K, M))
        self._check_channel("h")
        # Zero forcing (7) inverts H^H H: the K channels must be independent in every slot
        # (otherwise every solver and the evaluator would crash with "Singular matrix").
        ranks = np.linalg.matrix_rank(self.h)  # (N,), rank of each K x M matrix
        deficient = np.flatnonzero(ranks < K)
        if deficient.size:
            _fail("h", f"<array of rank {ranks[deficient].tolist()} in slot(s) "
                  f"{deficient.tolist()}>", f"the K = {K} device channels h_k[n] must be "
                  "linearly independent in every slot (zero forcing (7))")
        # Nearly dependent channels pass the rank test but make zero forcing amplify the noise
        # beyond any finite use (and the NLP coefficients overflow): a floor on s_min.
        s_min = np.linalg.svd(self.h, compute_uv=False)[:, -1]  # (N,), smallest of each slot
        weak = np.flatnonzero(s_min < MIN_CHANNEL_SINGULAR_VALUE)
        if weak.size:
            _fail("h", f"<array with smallest singular value {_number(float(s_min.min()))} in "
                  f"slot(s) {weak.tolist()}>", f"the K = {K} device channels are nearly "
                  f"dependent; each slot's smallest singular value must be >= "
                  f"{_number(MIN_CHANNEL_SINGULAR_VALUE)} (zero forcing (7) would amplify the "
                  "noise beyond 1e16)")
        self._set_array("H_si", complex, (N, M, M))
        self._check_channel("H_si")
        object.__setattr__(self, "harvester", Harvester.from_value(self.harvester))
        if not isinstance(self.extras, dict):
            _fail("extras", self.extras, "must be a dict")
        _check_extras(self.extras)
        object.__setattr__(self, "extras", dict(self.extras))

    def _check_channel(self, name: str) -> None:
        largest = float(np.max(np.abs(getattr(self, name)))) if getattr(self, name).size else 0.0
        if largest > CHANNEL_LIMIT:
            _fail(name, f"<array with |entry| up to {_number(largest)}>",
                  f"every |entry| must be <= {_number(CHANNEL_LIMIT)}")

    def _set_array(self, name: str, dtype: type, shape: tuple[int, ...]) -> None:
        value = getattr(self, name)
        try:
            arr = np.array(value, dtype=dtype)
        except (TypeError, ValueError):
            _fail(name, value, f"must be an array of {dtype.__name__} numbers")
        if arr.shape != shape:
            _fail(name, f"<array of shape {arr.shape}>", f"must have shape {shape}")
        if not np.all(np.isfinite(arr)):
            _fail(name, "<array with NaN/inf>", "every entry must be finite")
        arr.setflags(write=False)
        object.__setattr__(self, name, arr)

    # ------------------------------------------------------------------ construction
    @classmethod
    def generate(
        cls,
        seed: int = 0,
        *,
        k_factor_device: float = PAPER_K_FACTOR_DEVICE,
        k_factor_si: float = PAPER_K_FACTOR_SI,
        area_half_width: float = 1.0,
        **overrides: Any,
    ) -> Scenario:
        """Draw a scenario: Section V parameters, random devices and Rician channels.

        Devices are placed uniformly in ``[-a, a]^2`` with ``a = area_half_width`` (a Poisson
        point process conditioned on K points); h_k[n] and H_u[n] are independent Rician draws
        per slot (:func:`rician`). The same arguments give a bit-identical scenario.

        Parameters
        ----------
        seed : int
            Seed of ``numpy.random.default_rng``.
        k_factor_device : float
            Rician K-factor of the device channels (paper: 0.1).
        k_factor_si : float
            Rician K-factor of the self-interference channel (paper: 1).
        area_half_width : float
            Half side of the square deployment area, m (paper: 1).
        **overrides
            Any field of :class:`Scenario`. ``R`` may be a scalar (same demand for every
            device). Passing ``devices``, ``h`` or ``H_si`` replaces the drawn array;
            ``harvester`` may be a dict such as :data:`BOSHKOVSKA_LOGISTIC`.

        Returns
        -------
        Scenario
        """
        unknown = set(overrides) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"Scenario.generate got unknown field(s): {sorted(unknown)}")
        params: dict[str, Any] = dict(PAPER_DEFAULTS)
        params.update({k: v for k, v in overrides.items() if k in PAPER_DEFAULTS})
        for name in ("K", "M", "N"):
            value = params[name]
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                _fail(name, value, "must be an integer >= 1")
        K, M, N = int(params["K"]), int(params["M"]), int(params["N"])
        _check_sizes(K, M, N)  # before drawing arrays of that size
        if isinstance(area_half_width, bool) or not isinstance(
                area_half_width, (int, float, np.integer, np.floating)) or not (
                0 < area_half_width <= COORDINATE_LIMIT):
            _fail("area_half_width", area_half_width,
                  f"must be a number in (0, {_number(COORDINATE_LIMIT)}] m")
        rng = np.random.default_rng(seed)
        devices = rng.uniform(-area_half_width, area_half_width, size=(K, 2))
        h = rician(rng, (N, K, M), k_factor_device)
        H_si = rician(rng, (N, M, M), k_factor_si)
        R = overrides.get("R", PAPER_R_BITS)
        if np.ndim(R) == 0:
            R = np.full(K, float(R))
        extras = {
            "seed": int(seed),
            "k_factor_device": float(k_factor_device),
            "k_factor_si": float(k_factor_si),
            "area_half_width": float(area_half_width),
        }
        extras.update(overrides.get("extras", {}))
        params.update(
            R=R,
            q_start=overrides.get("q_start", PAPER_Q_START),
            q_end=overrides.get("q_end", PAPER_Q_END),
            devices=overrides.get("devices", devices),
            h=overrides.get("h", h),
            H_si=overrides.get("H_si", H_si),
            harvester=overrides.get("harvester"),
            extras=extras,
        )
        return cls(**params)

    def replace(self, **changes: Any) -> Scenario:
        """Return a copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            Fields of :class:`Scenario` to change, e.g. ``t_move=2.0``.
        """
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ derived values
    @property
    def slot_time(self) -> float:
        """Hover time per slot T / N, s."""
        return self.T / self.N

    @property
    def shape(self) -> tuple[int, int, int]:
        """Problem shape (K, M, N)."""
        return (self.K, self.M, self.N)

    def equals(self, other: Scenario) -> bool:
        """Exact (bit-identical) equality of every field and array."""
        if not isinstance(other, Scenario):
            return False
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.shape != b.shape or not np.array_equal(a, b):
                    return False
            elif f.name == "extras":
                if not _same_value(a, b):
                    return False
            elif f.name == "harvester":
                if a.to_dict() != b.to_dict():
                    return False
            elif a != b:
                return False
        return True

    def __repr__(self) -> str:
        seed = self.extras.get("seed")
        harvester = "" if self.harvester.linear else f", harvester={self.harvester.model}"
        return (f"Scenario(K={self.K}, M={self.M}, N={self.N}, T={self.T}, t_move={self.t_move}, "
                f"R={self.R.tolist()}, seed={seed}{harvester})")
