"""Scenario of problem (14): every parameter, device positions and channel draws.

The defaults are the parameters of Section V of the paper (docs/formulation.md, section 1):
K = M = 4, N = 8, T = 60 s, B = 10 Hz, R_k = 256 bit, L = 2 m, q_ui = [-1, -1],
q_uf = [1, -1], V_max = 10 m/s, P_max = 10 W, kappa = 0.005, beta = 0.01, eta = tau = 0.6,
sigma_0^2 = 0.01 and a moving time t = 1 s.

Every field is one row of :data:`FIELDS`, the one table of scenario fields (its kind, unit,
the paper's symbol, the default, whether a scenario file must hold it, its role and its
accepted range): the scenario's own rows (:mod:`casadi_uav.fields`), then the rows of the
harvester and propulsion models (each model class holds its own, :mod:`casadi_uav.plugins`),
in the order of a scenario file. Validation (:class:`Scenario`, the models), the JSON codec
(:mod:`casadi_uav.io`), the README's range table and docs/formulation.md's table 1.2
(:func:`field_table_markdown`) are all made from it; a value outside its range raises
``ValueError`` naming the field.

The harvester and the propulsion of a scenario are model objects
(:mod:`casadi_uav.harvesters`, :mod:`casadi_uav.propulsions`), read from a dict
``{"model": ..., <parameters>}`` by the registry of their kind.

:meth:`Scenario.channel_statistics` gives what is known of the channels before take-off
(:class:`ChannelStatistics`, :mod:`casadi_uav.statistics`: the Rician means and scattered
variances of h and H_si), from which :meth:`ChannelStatistics.sample` draws exactly as
:meth:`Scenario.generate` does.

Every public name of the modules this one is made of is importable from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .fields import (
    CHANNEL_LIMIT,
    COORDINATE_LIMIT,
    DURATION_MODES,
    EXTRA_ROWS,
    LOS_MODELS,
    MAX_CHANNEL_ENTRIES,
    META_MAX_DEPTH,
    MIN_CHANNEL_SINGULAR_VALUE,
    MISSION_FIELDS,
    R_MAX,
    R_MIN,
    SCENARIO_ROWS,
    SI_CHANNEL_LIMIT,
    SIZE_LIMITS,
    FieldSpec,
    FieldTable,
    array_of_shape,
    check_choice,
    check_int,
    check_real,
    fail,
    is_real,
    json_depth,
    number_text,
)
from .harvesters import BOSHKOVSKA_LOGISTIC, HARVESTER_MODELS, Harvester
from .presets import get_preset
from .propulsions import PROPULSION_MODELS, ZENG_ROTARY_WING, Propulsion
from .statistics import ChannelStatistics, rician, steering_vectors

__all__ = ["Scenario", "Harvester", "Propulsion", "ChannelStatistics", "FieldSpec", "FIELDS",
           "field_spec", "field_table_markdown", "json_depth", "rician", "steering_vectors",
           "PAPER_DEFAULTS", "HARVESTER_MODELS", "PROPULSION_MODELS", "LOS_MODELS",
           "BOSHKOVSKA_LOGISTIC", "ZENG_ROTARY_WING", "SCALAR_RANGES", "accepted_range",
           "EXTRA_KEYS", "SIZE_LIMITS", "MAX_CHANNEL_ENTRIES", "COORDINATE_LIMIT",
           "CHANNEL_LIMIT", "SI_CHANNEL_LIMIT", "MIN_CHANNEL_SINGULAR_VALUE", "R_MAX", "R_MIN",
           "META_MAX_DEPTH", "DURATION_MODES", "MISSION_FIELDS"]

_S = "scenario"
_SIZE = "(zero forcing (7) needs K <= M)"

#: The one table of scenario fields, in the order of a scenario file (module docstring): the
#: scenario's rows, the harvester's and the propulsion's (of every registered model), the
#: metadata's. A live sequence: a model registered later has its rows in it at once.
FIELDS = FieldTable((SCENARIO_ROWS, HARVESTER_MODELS, PROPULSION_MODELS, EXTRA_ROWS))


def field_spec(name: str) -> FieldSpec:
    """The row of :data:`FIELDS` of field ``name`` (e.g. ``"T"``, ``"harvester.a"``).

    Raises
    ------
    KeyError
        ``name`` is not a field.
    """
    return FIELDS.spec(name)


def _specs(group: str, kinds: tuple[str, ...] | None = None) -> tuple[FieldSpec, ...]:
    return FIELDS.group(group, kinds)


#: Section V parameters (integers and scalars only); arrays are drawn by
#: :meth:`Scenario.generate`.
PAPER_DEFAULTS: dict[str, Any] = {s.name: s.default for s in _specs(_S, ("int", "scalar"))
                                  if s.required}
PAPER_R_BITS: float = field_spec("R").default
PAPER_Q_START: tuple[float, float] = field_spec("q_start").default
PAPER_Q_END: tuple[float, float] = field_spec("q_end").default
PAPER_K_FACTOR_DEVICE: float = field_spec("k_factor_device").default
PAPER_K_FACTOR_SI: float = field_spec("k_factor_si").default
#: Accepted range of each real scalar field: (low, high, low included, high included, unit).
SCALAR_RANGES: dict[str, tuple[float, float, bool, bool, str]] = {
    s.name: (s.low, s.high, s.low_in, s.high_in, s.unit) for s in _specs(_S, ("scalar",))}
#: Keys of ``extras`` (top-level keys of a scenario file besides the physical fields):
#: what :meth:`Scenario.generate` records, a ``name`` and a free-form ``meta`` object.
EXTRA_KEYS: tuple[str, ...] = tuple(s.name for s in EXTRA_ROWS)


def accepted_range(name: str) -> str:
    """The accepted range of a field as text, e.g. ``"0.001 <= T <= 1e6 s"``.

    Parameters
    ----------
    name : str
        A field of :data:`FIELDS` (``"T"``, ``"harvester.a"``, ``"propulsion.v0"``, ...).
    """
    return field_spec(name).range_text


def field_table_markdown(kind: str) -> str:
    """A Markdown table made from :data:`FIELDS` (the README and docs/formulation.md hold it).

    Parameters
    ----------
    kind : {"ranges", "parameters"}
        ``"ranges"``: field | in a file (required / optional) | accepted range (README,
        section "Reliability");
        ``"parameters"``: symbol | field | default | unit | role (docs/formulation.md,
        table 1.2).

    Returns
    -------
    str
        The table, one line per field, ending with a newline.
    """
    return FIELDS.markdown(kind)


# --------------------------------------------------------------------------- validation
def _check_sizes(K: int, M: int, N: int) -> None:
    """Integer sizes (already ints) in their ranges, and K <= M (K's own bound follows)."""
    if K < 1:
        fail("K", K, "must be >= 1")
    for name, value in (("M", M), ("N", N)):
        check_int(field_spec(name), value)
    if K > M:
        fail("K", K, f"must be <= M = {M} {_SIZE}")
    if M * M * N > MAX_CHANNEL_ENTRIES:
        fail("N", N, f"must be <= {MAX_CHANNEL_ENTRIES // (M * M)} for M = {M} "
              f"(M² N <= {MAX_CHANNEL_ENTRIES}, the entries of H_si)")


def _check_extras(extras: dict) -> None:
    unknown = [k for k in extras if k not in EXTRA_KEYS]
    if unknown:
        fail("extras", sorted(map(str, unknown)), f"unknown key(s); extras may only hold "
              f"{list(EXTRA_KEYS)} (free-form notes go into extras['meta'], a dict)")
    for key, value in extras.items():
        spec = field_spec(key)
        if spec.kind == "int":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                fail(key, value, "must be an integer")
            check_int(spec, value)
        elif spec.kind == "scalar":
            if not is_real(value):
                fail(key, value, "must be a number")
            check_real(spec, value)
        elif spec.kind == "choice":
            check_choice(spec, value)
        elif spec.kind == "text":
            if not isinstance(value, str):
                fail(key, value, "must be a string")
        elif key == "meta":
            if not isinstance(value, dict):
                fail(key, value, "must be an object (a dict) of free-form notes")
            if json_depth(value, META_MAX_DEPTH) > META_MAX_DEPTH:
                fail(key, "<object>", f"is nested deeper than {META_MAX_DEPTH} levels "
                      "(META_MAX_DEPTH)")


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


# --------------------------------------------------------------------------- the scenario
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
        time t costs E_p = tau d^2 / t^2, J (the quadratic propulsion model).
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
        Harvest model of the devices (a model of :data:`HARVESTER_MODELS`; a dict
        ``{"model": ..., <parameters>}`` is accepted). Default (None) the paper's linear
        eta p_in.
    propulsion : Propulsion
        Propulsion model of the UAV (a model of :data:`PROPULSION_MODELS`; a dict is
        accepted). Default (None) the paper's quadratic (12).
    durations : {"fixed", "free"}
        ``"fixed"`` (default, the paper): every slot lasts T / N and every flight t_move;
        ``"free"``: the hover parts of every slot and the N + 1 flight times are decisions
        whose sum is at most :attr:`mission_time_cap` (docs/formulation.md, section 7.5).
    T_max : float or None
        Mission-time cap of free durations, s (>= 0, finite); None: T + (N + 1) t_move, the
        fixed mission's length (:attr:`mission_time_cap`).
    battery_wh : float or None
        Battery capacity of the UAV, Wh (> 0); None: no battery constraint.
    extras : dict
        Optional metadata, only the keys of :data:`EXTRA_KEYS`: what :meth:`generate`
        records (seed, K-factors, area half width, a non-default LOS model), a ``name`` and
        a free-form ``meta`` dict; kept through JSON round trips (top-level keys of the file).

    Every field must lie in its accepted range (:data:`FIELDS`); otherwise ``ValueError``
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
    harvester: Harvester = None  # (the default model; a dict or None is read by its registry)
    propulsion: Propulsion = None
    durations: str = "fixed"
    T_max: float | None = None
    battery_wh: float | None = None
    extras: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        for spec in _specs(_S, ("int",)):
            object.__setattr__(self, spec.name, check_int(spec, getattr(self, spec.name),
                                                           check_range=False))
        _check_sizes(self.K, self.M, self.N)
        for spec in _specs(_S, ("scalar",)):
            value = getattr(self, spec.name)
            if value is None and not spec.required:  # an optional field at its default
                continue
            object.__setattr__(self, spec.name, check_real(spec, value))
        check_choice(field_spec("durations"), self.durations)
        sizes = {"K": self.K, "M": self.M, "N": self.N}
        for spec in _specs(_S, ("array", "complex")):
            shape = tuple(sizes[d] if d in sizes else int(d)
                          for d in spec.shape.strip("()").replace(" ", "").split(",") if d)
            self._set_array(spec.name, float if spec.kind == "array" else complex, shape)
            self._check_entries(spec)
            if spec.name == "h":
                self._check_zero_forcing()
        object.__setattr__(self, "harvester", HARVESTER_MODELS.from_value(self.harvester))
        object.__setattr__(self, "propulsion", PROPULSION_MODELS.from_value(self.propulsion))
        if not isinstance(self.extras, dict):
            fail("extras", self.extras, "must be a dict")
        _check_extras(self.extras)
        object.__setattr__(self, "extras", dict(self.extras))

    def _check_entries(self, spec: FieldSpec) -> None:
        arr = getattr(self, spec.name)
        if spec.entry == "R_k":
            if np.any(arr < spec.low):
                fail("R", arr.tolist(), f"every R_k must be >= {number_text(spec.low)} bit "
                      f"(accepted range {spec.range_text}; a device with no demand is "
                      "trivially served: leave it out of the scenario)")
            if np.any(arr > spec.high):
                fail("R", arr.tolist(), f"every R_k must be <= {number_text(spec.high)} bit "
                      f"(accepted range {spec.range_text})")
        elif spec.entry == "|coordinate|":
            largest = float(np.max(np.abs(arr)))
            if largest > spec.high:
                fail(spec.name, f"<array with |coordinate| up to {number_text(largest)} m>",
                      f"every coordinate must be within +-{number_text(spec.high)} m")
        elif spec.entry == "|entry|":
            largest = float(np.max(np.abs(arr))) if arr.size else 0.0
            if largest > spec.high:
                fail(spec.name, f"<array with |entry| up to {number_text(largest)}>",
                      f"every |entry| must be <= {number_text(spec.high)}")

    def _check_zero_forcing(self) -> None:
        K = self.K
        # Zero forcing (7) inverts H^H H: the K channels must be independent in every slot
        # (otherwise every solver and the evaluator would crash with "Singular matrix").
        ranks = np.linalg.matrix_rank(self.h)  # (N,), rank of each K x M matrix
        deficient = np.flatnonzero(ranks < K)
        if deficient.size:
            fail("h", f"<array of rank {ranks[deficient].tolist()} in slot(s) "
                  f"{deficient.tolist()}>", f"the K = {K} device channels h_k[n] must be "
                  "linearly independent in every slot (zero forcing (7))")
        # Nearly dependent channels pass the rank test but make zero forcing amplify the noise
        # beyond any finite use (and the NLP coefficients overflow): a floor on s_min.
        s_min = np.linalg.svd(self.h, compute_uv=False)[:, -1]  # (N,), smallest of each slot
        weak = np.flatnonzero(s_min < MIN_CHANNEL_SINGULAR_VALUE)
        if weak.size:
            fail("h", f"<array with smallest singular value {number_text(float(s_min.min()))} in "
                  f"slot(s) {weak.tolist()}>", f"the K = {K} device channels are nearly "
                  f"dependent; each slot's smallest singular value must be >= "
                  f"{number_text(MIN_CHANNEL_SINGULAR_VALUE)} (zero forcing (7) would amplify the "
                  "noise beyond 1e16)")

    def _set_array(self, name: str, dtype: type, shape: tuple[int, ...]) -> None:
        arr = array_of_shape(name, getattr(self, name), shape, dtype)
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
        los: str = "common",
        channel_gain: float = 1.0,
        **overrides: Any,
    ) -> Scenario:
        """Draw a scenario: Section V parameters, random devices and Rician channels.

        One ``numpy.random.default_rng(seed)`` draws, in this order, the devices uniformly in
        ``[-a, a]^2`` with ``a = area_half_width`` (a Poisson point process conditioned on K
        points), then h (N, K, M), then H_si (N, M, M), independent Rician draws per slot
        (:meth:`ChannelStatistics.sample`). The same arguments give a bit-identical
        scenario.

        Parameters
        ----------
        seed : int
            Seed of ``numpy.random.default_rng`` (>= 0).
        k_factor_device : float
            Rician K-factor of the device channels (paper: 0.1).
        k_factor_si : float
            Rician K-factor of the self-interference channel (paper: 1).
        area_half_width : float
            Half side of the square deployment area, m (paper: 1).
        los : {"common", "steering"}
            Line-of-sight part of h: ``"common"`` (the paper's, default) the same real mean
            mu in every entry; ``"steering"`` mu a_k with a_k the steering vector towards
            device k (:func:`steering_vectors`). Both use the same random draws (same
            devices, same scattered parts); H_si always has the common mean. A non-default
            value is recorded in ``extras["los"]``.
        channel_gain : float
            Power gain beta_0 of h at 1 m (paper: 1): h = sqrt(beta_0) x the Rician draw
            (:meth:`ChannelStatistics.rician`), e.g. the free-space gain of a carrier
            (:func:`casadi_uav.presets.reference_gain`). A value other than 1 is recorded in
            ``extras["channel_gain"]``.
        **overrides
            Any field of :class:`Scenario`. ``R`` may be a scalar (same demand for every
            device). Passing ``devices``, ``h`` or ``H_si`` replaces the drawn array;
            ``harvester`` may be a dict such as :data:`BOSHKOVSKA_LOGISTIC`, ``propulsion``
            a dict such as ``{"model": "rotary-wing"}``.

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
                fail(name, value, "must be an integer >= 1")
        K, M, N = int(params["K"]), int(params["M"]), int(params["N"])
        _check_sizes(K, M, N)  # before drawing arrays of that size
        recorded = {"seed": seed, "k_factor_device": k_factor_device,
                    "k_factor_si": k_factor_si, "area_half_width": area_half_width}
        if los != "common":
            recorded["los"] = los
        if channel_gain != 1.0:
            recorded["channel_gain"] = channel_gain
        _check_extras(recorded)  # before drawing: names the argument
        user_extras = overrides.get("extras", {})
        for key in ("los", "channel_gain"):
            if isinstance(user_extras, dict) and key in user_extras:
                fail(key, user_extras[key], f"is recorded by generate: pass {key}=... "
                     f"instead of extras={{'{key}': ...}}")
        rng = np.random.default_rng(seed)
        devices = rng.uniform(-area_half_width, area_half_width, size=(K, 2))
        los_devices, L = devices, 1.0  # (the common model uses neither)
        if los == "steering":  # towards the scenario's devices, from its altitude
            L = check_real(field_spec("L"), params["L"])
            if "devices" in overrides:
                los_devices = array_of_shape("devices", overrides["devices"], (K, 2))
        statistics = ChannelStatistics.rician(los_devices, L, M, k_factor_device, k_factor_si,
                                              los, float(channel_gain))
        h, H_si = statistics.sample(rng, N)
        R = overrides.get("R", PAPER_R_BITS)
        if np.ndim(R) == 0:
            R = np.full(K, float(R))
        extras = {key: (int(value) if key == "seed" else
                        value if key == "los" else float(value))
                  for key, value in recorded.items()}
        if isinstance(user_extras, dict):
            extras.update(user_extras)
        else:
            extras = user_extras  # refused, naming 'extras', by __post_init__
        params.update(
            R=R,
            q_start=overrides.get("q_start", PAPER_Q_START),
            q_end=overrides.get("q_end", PAPER_Q_END),
            devices=overrides.get("devices", devices),
            h=overrides.get("h", h),
            H_si=overrides.get("H_si", H_si),
            harvester=overrides.get("harvester"),
            propulsion=overrides.get("propulsion"),
            **{name: overrides[name] for name in MISSION_FIELDS if name in overrides},
            extras=extras,
        )
        return cls(**params)

    @classmethod
    def preset(cls, name: str, seed: int = 0, *, R: Any = None, **overrides: Any) -> Scenario:
        """Draw a named mission (:data:`casadi_uav.presets.PRESETS`, docs/presets.md).

        Parameters
        ----------
        name : str
            The preset, e.g. ``"realistic"``.
        seed : int
            Seed of the draw (as :meth:`generate`).
        R : float or array, optional
            Demand R_k, bit (a scalar for every device; default the preset's).
        **overrides
            Arguments of :meth:`generate` replacing the preset's (recorded in
            ``extras["meta"]["overrides"]``).

        Returns
        -------
        Scenario
        """
        return cls.generate(seed, **get_preset(name).generate_arguments(seed, R, overrides))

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
    def mission_time_cap(self) -> float:
        """The cap of the mission time with free durations, s: ``T_max``, or by default
        T + (N + 1) t_move (the length of the fixed mission)."""
        if self.T_max is not None:
            return self.T_max
        return self.T + (self.N + 1) * self.t_move

    @property
    def free_durations(self) -> bool:
        """True when the hover and flight durations are decisions (``durations == "free"``)."""
        return self.durations == "free"

    @property
    def battery_joules(self) -> float | None:
        """The battery capacity in J (3600 J per Wh), or None without a battery."""
        return None if self.battery_wh is None else 3600.0 * self.battery_wh

    @property
    def shape(self) -> tuple[int, int, int]:
        """Problem shape (K, M, N)."""
        return (self.K, self.M, self.N)

    def channel_statistics(self) -> ChannelStatistics:
        """The channel statistics known before take-off (:class:`ChannelStatistics`).

        Built from ``extras``: the K-factors ``k_factor_device`` and ``k_factor_si``, the
        LOS model ``los`` and the channel gain ``channel_gain`` that :meth:`generate`
        recorded, with the devices and the altitude L of this scenario. A scenario without
        them (e.g. a hand-written file) gets the paper's K-factors 0.1 and 1, the
        ``"common"`` LOS model and unit gain. With the generator of
        :meth:`generate` after its device draw, ``channel_statistics().sample(rng, N)``
        returns this scenario's ``h`` and ``H_si`` bit for bit.
        """
        return ChannelStatistics.rician(
            self.devices, self.L, self.M,
            self.extras.get("k_factor_device", PAPER_K_FACTOR_DEVICE),
            self.extras.get("k_factor_si", PAPER_K_FACTOR_SI),
            self.extras.get("los", "common"), self.extras.get("channel_gain", 1.0))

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
            elif f.name in ("harvester", "propulsion"):
                if a.to_dict() != b.to_dict():
                    return False
            elif a != b:
                return False
        return True

    def __repr__(self) -> str:
        seed = self.extras.get("seed")
        harvester = ("" if self.harvester.model == HARVESTER_MODELS.default
                     else f", harvester={self.harvester.model}")
        propulsion = ("" if self.propulsion.model == PROPULSION_MODELS.default
                      else f", propulsion={self.propulsion.model}")
        return (f"Scenario(K={self.K}, M={self.M}, N={self.N}, T={self.T}, t_move={self.t_move}, "
                f"R={self.R.tolist()}, seed={seed}{harvester}{propulsion})")
