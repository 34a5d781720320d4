"""Scenario of problem (14): every parameter, device positions and channel draws.

The defaults are the parameters of Section V of the paper (docs/formulation.md, section 1):
K = M = 4, N = 8, T = 60 s, B = 10 Hz, R_k = 256 bit, L = 2 m, q_ui = [-1, -1],
q_uf = [1, -1], V_max = 10 m/s, P_max = 10 W, kappa = 0.005, beta = 0.01, eta = tau = 0.6,
sigma_0^2 = 0.01 and a moving time t = 1 s.

Every field is one row of :data:`FIELDS`, the one table of scenario fields: its kind, unit,
the paper's symbol, the default, whether a scenario file must hold it, its role and its
accepted range. Validation (:class:`Scenario`, :class:`Harvester`, :class:`Propulsion`), the
JSON codec (:mod:`casadi_uav.io`), the README's range table and docs/formulation.md's table 1.2
(:func:`field_table_markdown`) are all made from it. The ranges are physically sensible and
small enough that every intermediate of the evaluator, the channel coefficients, the certified
bounds and the solvers stays finite; a value outside its range raises ``ValueError`` naming
the field.

:meth:`Scenario.channel_statistics` gives what is known of the channels before take-off
(:class:`ChannelStatistics`: the Rician means and scattered variances of h and H_si), from
which :meth:`ChannelStatistics.sample` draws exactly as :meth:`Scenario.generate` does.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Scenario", "Harvester", "Propulsion", "ChannelStatistics", "FieldSpec", "FIELDS",
           "field_spec", "field_table_markdown", "json_depth", "rician", "steering_vectors",
           "PAPER_DEFAULTS", "HARVESTER_MODELS", "PROPULSION_MODELS", "LOS_MODELS",
           "BOSHKOVSKA_LOGISTIC", "ZENG_ROTARY_WING", "SCALAR_RANGES", "accepted_range"]

#: Largest number of antennas M (K <= M) and of hover slots N: the sizes at which a solve
#: was measured to finish (``benchmarks/ranges.py``, corners K_high and N_high: K = M = 32,
#: N = 8 in 6.9 s; K = M = 4, N = 4096 in 200-279 s on a loaded 2-core machine; K = M = 64
#: and N = 10,000 did not finish in 300 s).
SIZE_LIMITS = {"M": 32, "N": 4096}
#: Largest M^2 N, the number of entries of H_si (and of the beams X): bounds the scenario
#: and solution files (<= 256 MiB, ``io.MAX_FILE_BYTES``) and the NLP (K = M = 32 up to
#: N = 1024).
MAX_CHANNEL_ENTRIES = 2**20
#: Largest |coordinate| of q_start, q_end and the devices, m (1000 km).
COORDINATE_LIMIT = 1e6
#: Largest |entry| of the small-scale fading h (dimensionless; the generated draws have unit
#: mean power).
CHANNEL_LIMIT = 1e4
#: Largest |entry| of the self-interference channel H_si (dimensionless, unit mean power as
#: generated; the residual SI level after suppression is beta's, (3)). At 10 (20 dB above a
#: typical entry; ``benchmarks/ranges.py`` corner H_si_high) the paper scenario solves in 75
#: iterations; scaled to 100 or 1e4, IPOPT ended at its iteration cap or failed (full
#: duplex must then switch the beam off in every upload slot).
SI_CHANNEL_LIMIT = 10.0
#: Smallest singular value of each slot's K x M device-channel matrix h[n]: zero forcing (7)
#: amplifies the noise by up to 1 / s_min^2, which stays <= 1e16.
MIN_CHANNEL_SINGULAR_VALUE = 1e-8
#: Largest demand R_k, bit (a terabit).
R_MAX = 1e12
#: Smallest demand R_k, bit: where every method was measured to work (paper scenario, seeds
#: 0-2: at 1e-6 bit joint, joint-hd, benchmark1 and sca-paper all end "success" at the
#: small-demand optimum in 44-101 iterations; at 1e-9 joint-hd stops at its iteration cap,
#: at 1e-10 benchmark1 too, at 1e-12 the joint NLP at 0.57 J against 0.267 J, at 1e-30 it
#: fails). A device with no demand is trivially served: leave it out of the scenario.
R_MIN = 1e-6
#: Deepest nesting of the free-form ``meta`` object (a dict holding a list is 2 levels), so
#: that every scenario that loads can be saved again (JSON writers recurse).
META_MAX_DEPTH = 32

#: Known harvester models: the paper's linear eta p_in, and the logistic (saturating) model.
HARVESTER_MODELS = ("linear", "logistic")
#: Known propulsion models: the paper's (12), and Zeng, Xu and Zhang's rotary-wing power.
PROPULSION_MODELS = ("quadratic", "rotary-wing")
#: Line-of-sight models of :meth:`Scenario.generate`: the paper's common real mean, and the
#: steering vector of a half-wavelength linear array towards each device.
LOS_MODELS = ("common", "steering")


# --------------------------------------------------------------------------- the field table
@dataclass(frozen=True)
class FieldSpec:
    """One field of a scenario: a row of :data:`FIELDS`.

    Attributes
    ----------
    name : str
        Field name: a top-level key of a scenario file (``"T"``), or ``"<object>.<key>"`` for a
        parameter of the ``harvester`` or ``propulsion`` object (``"harvester.a"``).
    group : {"scenario", "harvester", "propulsion", "extras"}
        ``"scenario"``: an attribute of :class:`Scenario`; ``"harvester"``/``"propulsion"``: a
        key of that object; ``"extras"``: a key of ``Scenario.extras`` (metadata).
    kind : {"int", "scalar", "array", "complex", "object", "choice", "text"}
        How the value is typed and coded in JSON: an integer, a real number, a real array, a
        complex array (``{"real", "imag"}``), an object (a dict), one of ``choices``, a string.
    unit : str
        Unit of the value (entries of an array), ``""`` when dimensionless.
    symbol : str
        The paper's symbol (or the cited model's).
    role : str
        One line: what the field is.
    default : object
        The value :meth:`Scenario.generate` uses (None: drawn, or no default).
    default_text : str or None
        How the default is written in the parameter table (default: the number).
    low, high : float or None
        Accepted range of the value (of every entry of an array; of |entry| when ``entry``
        starts with ``|``); None: unbounded on that side.
    low_in, high_in : bool
        Whether ``low`` / ``high`` themselves are accepted.
    entry : str or None
        Name of the bounded entry of an array, e.g. ``"R_k"``, ``"|coordinate|"``.
    rule : str
        A further rule, written after the range (e.g. ``"K <= M (zero forcing (7))"``).
    choices : tuple of str
        The accepted values of a ``"choice"`` field.
    shape : str
        Shape of an array, e.g. ``"(N, K, M)"``.
    required : bool
        A scenario file must hold the key; for a model parameter, the model that has it must
        (``harvester.a`` for the logistic harvester); an optional parameter takes
        ``default``.
    """

    name: str
    group: str
    kind: str
    unit: str
    symbol: str
    role: str
    default: Any = None
    default_text: str | None = None
    low: float | None = None
    high: float | None = None
    low_in: bool = True
    high_in: bool = True
    entry: str | None = None
    rule: str = ""
    choices: tuple[str, ...] = ()
    shape: str = ""
    required: bool = False

    @property
    def key(self) -> str:
        """The key inside its object: ``"a"`` for ``"harvester.a"``, else the name."""
        return self.name.split(".", 1)[-1]

    @property
    def range_text(self) -> str:
        """The accepted range as one line, e.g. ``"0.001 <= T <= 1e6 s"``."""
        unit = f" {self.unit}" if self.unit else ""
        if self.kind == "choice":
            text = "one of " + ", ".join(f'"{c}"' for c in self.choices)
        elif self.kind == "text":
            text = "a string"
        elif self.kind == "object" and self.group == "extras":
            text = f"an object nested at most {META_MAX_DEPTH} levels deep"
        elif self.kind == "object":
            text = f'{{"model": ...}} with the {self.name}.* keys below'
        elif self.entry is not None and self.entry.startswith("|"):
            text = f"every {self.entry} <= {_number(self.high)}{unit}"
        else:
            text = _interval(self.entry or self.name, self.low, self.high, self.low_in,
                             self.high_in) + unit
            if self.kind == "int":
                text = f"{text} (integer)"
        return f"{text}; {self.rule}" if self.rule else text

    def contains(self, value: float) -> bool:
        """True when the number ``value`` lies in the accepted range."""
        if self.low is not None and (value < self.low if self.low_in else value <= self.low):
            return False
        if self.high is not None and (value > self.high if self.high_in
                                      else value >= self.high):
            return False
        return True


def _number(value: float) -> str:
    """A number as short text: 10, 0.001, 1e6, 1e-21 (no '+' and no leading zeros)."""
    text = f"{value:g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return text


def _interval(name: str, low: float | None, high: float | None, low_in: bool,
              high_in: bool) -> str:
    left = f"{_number(low)} {'<=' if low_in else '<'} " if low is not None else ""
    right = f" {'<=' if high_in else '<'} {_number(high)}" if high is not None else ""
    if low is not None and high is None:
        return f"{name} {'>=' if low_in else '>'} {_number(low)}"
    return f"{left}{name}{right}"


_S = "scenario"
_SIZE = "(zero forcing (7) needs K <= M)"

#: The one table of scenario fields, in the order of a scenario file (module docstring).
#: Ranges: a flight of at most ~11 days, altitudes 1 cm to 10 km, speeds up to Mach 3,
#: powers 1 nW to 1 MW, noise from below thermal noise at 1 Hz up to 100 W, distortion
#: coefficients below 1, and small enough that every intermediate stays finite (e.g.
#: tau d^2 / t^2 <= 1e6 (2e6 m)^2 / (1e-3 s)^2 ~ 4e24 J; noise amplification of zero forcing
#: <= 1 / MIN_CHANNEL_SINGULAR_VALUE^2 = 1e16). The logistic harvester: Boshkovska et al.
#: measured a = 150 /W, b = 0.014 W, p_sat = 0.024 W; the ranges admit 1e-3..1e6 /W,
#: 1 nW..1 kW and keep the logistic's second derivative a^2 p_sat finite (a = 1e300 made
#: the NLP's Hessian infinite). The rotary-wing model: from a palm-sized drone to
#: a heavy helicopter, with P(V) and its first two derivatives finite for every
#: V <= 1e3 m/s (docs/formulation.md, section 1.2).
FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec("K", _S, "int", "", "K", "devices", 4, low=1, high=SIZE_LIMITS["M"],
              rule="K <= M (zero forcing (7))", required=True),
    FieldSpec("M", _S, "int", "", "M", "UAV antennas", 4, low=1, high=SIZE_LIMITS["M"],
              required=True),
    FieldSpec("N", _S, "int", "", "N", "hover slots", 8, low=1, high=SIZE_LIMITS["N"],
              rule=f"M² N <= {MAX_CHANNEL_ENTRIES} (the entries of H_si)", required=True),
    FieldSpec("T", _S, "scalar", "s", "T",
              "total hover time; slot Δt = T/N (section 6, item 12)", 60.0, low=1e-3,
              high=1e6, required=True),
    FieldSpec("B", _S, "scalar", "Hz", "B", "bandwidth", 10.0, low=1e-3, high=1e9,
              required=True),
    FieldSpec("L", _S, "scalar", "m", "L", "UAV altitude", 2.0, low=1e-2, high=1e4,
              required=True),
    FieldSpec("v_max", _S, "scalar", "m/s", "V_max", "speed limit (14d)", 10.0, low=1e-3,
              high=1e3, required=True),
    FieldSpec("p_max", _S, "scalar", "W", "P_max", "WPT power limit (14d)", 10.0, low=1e-9,
              high=1e6, required=True),
    FieldSpec("kappa", _S, "scalar", "", "κ", "transmit distortion (4)", 0.005, low=0.0,
              high=1.0, high_in=False, required=True),
    FieldSpec("beta", _S, "scalar", "", "β", "receive distortion (3)", 0.01, low=0.0,
              high=1.0, high_in=False, required=True),
    FieldSpec("eta", _S, "scalar", "", "η", "harvesting efficiency (11) (linear harvester)",
              0.6, low=0.0, high=1.0, low_in=False, required=True),
    FieldSpec("tau", _S, "scalar", "J s^2/m^2", "τ",
              "propulsion coefficient of (12) (quadratic propulsion)", 0.6, low=1e-6,
              high=1e6, required=True),
    FieldSpec("sigma2", _S, "scalar", "W", "σ₀²", "receiver noise power", 0.01, low=1e-21,
              high=1e2, required=True),
    FieldSpec("t_move", _S, "scalar", "s", "t",
              "moving time of each flight (section 6, item 11)", 1.0, low=1e-3, high=1e5,
              required=True),
    FieldSpec("R", _S, "array", "bit", "R_k", "demand of device k", 256.0,
              default_text="256 each", low=R_MIN, high=R_MAX, entry="R_k",
              shape="(K,)", required=True),
    FieldSpec("q_start", _S, "array", "m", "q_ui", "start of the trajectory (14c)",
              (-1.0, -1.0), default_text="[-1, -1]", high=COORDINATE_LIMIT,
              entry="|coordinate|", shape="(2,)", required=True),
    FieldSpec("q_end", _S, "array", "m", "q_uf", "end of the trajectory (14c)", (1.0, -1.0),
              default_text="[1, -1]", high=COORDINATE_LIMIT, entry="|coordinate|",
              shape="(2,)", required=True),
    FieldSpec("devices", _S, "array", "m", "q_k", "horizontal device positions",
              default_text="uniform in [-a, a]², a = `area_half_width`",
              high=COORDINATE_LIMIT, entry="|coordinate|", shape="(K, 2)", required=True),
    FieldSpec("h", _S, "complex", "", "h_k[n]", "small-scale fading of the device channels",
              default_text="Rician draw (1.3)", high=CHANNEL_LIMIT, entry="|entry|",
              rule=f"each slot's K x M matrix h[n] has smallest singular value >= "
                   f"{_number(MIN_CHANNEL_SINGULAR_VALUE)} (zero forcing amplifies the noise "
                   f"by at most 1e16)", shape="(N, K, M)", required=True),
    FieldSpec("H_si", _S, "complex", "", "H_u[n]", "self-interference channel",
              default_text="Rician draw (1.3)", high=SI_CHANNEL_LIMIT, entry="|entry|",
              shape="(N, M, M)", required=True),
    FieldSpec("harvester", _S, "object", "", "Φ", "harvest model of the devices (7.2)",
              {"model": "linear"}, default_text='{"model": "linear"} (also when absent)'),
    FieldSpec("harvester.model", "harvester", "choice", "", "–", "harvester model",
              "linear", default_text='"linear"', choices=HARVESTER_MODELS, required=True),
    FieldSpec("harvester.a", "harvester", "scalar", "1/W", "a", "steepness (logistic model)",
              default_text="– (Boshkovska: 150)", low=1e-3, high=1e3, required=True),
    FieldSpec("harvester.b", "harvester", "scalar", "W", "b", "turning point (logistic model)",
              default_text="– (Boshkovska: 0.014)", low=1e-9, high=1e3, required=True),
    FieldSpec("harvester.p_sat", "harvester", "scalar", "W", "p_sat",
              "saturation power (logistic model)", default_text="– (Boshkovska: 0.024)",
              low=1e-9, high=1e3, required=True),
    FieldSpec("propulsion", _S, "object", "", "E_p", "propulsion energy model of the UAV",
              {"model": "quadratic"},
              default_text='{"model": "quadratic"} (also when absent)'),
    FieldSpec("propulsion.model", "propulsion", "choice", "", "–",
              "quadratic: (12) with τ; rotary-wing: Zeng, Xu, Zhang (2019), eq. (12)",
              "quadratic", default_text='"quadratic"', choices=PROPULSION_MODELS,
              required=True),
    FieldSpec("propulsion.P0", "propulsion", "scalar", "W", "P_0",
              "blade profile power in hover (rotary-wing)", 79.86, low=0.0, high=1e6),
    FieldSpec("propulsion.Pi", "propulsion", "scalar", "W", "P_i",
              "induced power in hover (rotary-wing)", 88.63, low=0.0, high=1e6),
    FieldSpec("propulsion.U_tip", "propulsion", "scalar", "m/s", "U_tip",
              "rotor blade tip speed (rotary-wing)", 120.0, low=1.0, high=1e3),
    FieldSpec("propulsion.v0", "propulsion", "scalar", "m/s", "v_0",
              "mean rotor induced velocity in hover (rotary-wing)", 4.03, low=0.1, high=1e2),
    FieldSpec("propulsion.d0", "propulsion", "scalar", "", "d_0",
              "fuselage drag ratio (rotary-wing)", 0.6, low=0.0, high=1e2),
    FieldSpec("propulsion.rho", "propulsion", "scalar", "kg/m^3", "ρ",
              "air density (rotary-wing)", 1.225, low=1e-3, high=1e2),
    FieldSpec("propulsion.s", "propulsion", "scalar", "", "s", "rotor solidity (rotary-wing)",
              0.05, low=1e-3, high=1.0),
    FieldSpec("propulsion.A", "propulsion", "scalar", "m^2", "A",
              "rotor disc area (rotary-wing)", 0.503, low=1e-4, high=1e3),
    FieldSpec("seed", "extras", "int", "", "–", "seed of the draw (recorded by generate)", 0,
              low=0),
    FieldSpec("k_factor_device", "extras", "scalar", "", "K_f",
              "Rician K-factor of h_k[n] (recorded by generate)", 0.1, low=0.0, high=1e6),
    FieldSpec("k_factor_si", "extras", "scalar", "", "K_f,SI",
              "Rician K-factor of H_u[n] (recorded by generate)", 1.0, low=0.0, high=1e6),
    FieldSpec("area_half_width", "extras", "scalar", "m", "a",
              "half side of the deployment area (recorded by generate)", 1.0, low=0.0,
              high=COORDINATE_LIMIT, low_in=False),
    FieldSpec("los", "extras", "choice", "", "–",
              "line-of-sight model of h (1.3; recorded by generate when not common)",
              "common", default_text='"common"', choices=LOS_MODELS),
    FieldSpec("name", "extras", "text", "", "–", "a name of the scenario", default_text="–"),
    FieldSpec("meta", "extras", "object", "", "–", "free-form notes", default_text="–"),
)

_BY_NAME = {spec.name: spec for spec in FIELDS}


def field_spec(name: str) -> FieldSpec:
    """The row of :data:`FIELDS` of field ``name`` (e.g. ``"T"``, ``"harvester.a"``).

    Raises
    ------
    KeyError
        ``name`` is not a field.
    """
    return _BY_NAME[name]


def _specs(group: str, kinds: tuple[str, ...] | None = None) -> tuple[FieldSpec, ...]:
    return tuple(s for s in FIELDS if s.group == group and (kinds is None or s.kind in kinds))


#: Section V parameters (integers and scalars only); arrays are drawn by
#: :meth:`Scenario.generate`.
PAPER_DEFAULTS: dict[str, Any] = {s.name: s.default for s in _specs(_S, ("int", "scalar"))}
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
EXTRA_KEYS: tuple[str, ...] = tuple(s.name for s in _specs("extras"))
#: Parameters of the logistic harvester measured by Boshkovska et al. (a in 1/W, b and p_sat
#: in W).
BOSHKOVSKA_LOGISTIC = {"model": "logistic", "a": 150.0, "b": 0.014, "p_sat": 0.024}
#: Parameters of the rotary-wing UAV of Zeng, Xu and Zhang (IEEE TWC 2019), Table I (units in
#: :data:`FIELDS`); every default of :class:`Propulsion`'s rotary-wing model.
ZENG_ROTARY_WING: dict[str, Any] = {
    "model": "rotary-wing", **{s.key: s.default for s in _specs("propulsion", ("scalar",))}}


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
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    if kind == "ranges":
        lines = ["| field | in a file | accepted range |", "|---|---|---|"]
        for s in FIELDS:
            lines.append(f"| `{s.name}` | {'required' if s.required else 'optional'} | "
                         f"{cell(s.range_text)} |")
    elif kind == "parameters":
        lines = ["| symbol | field | default | unit | role |", "|---|---|---|---|---|"]
        for s in FIELDS:
            default = s.default_text if s.default_text is not None else _number(s.default)
            lines.append(f"| {s.symbol} | `{s.name}` | {cell(default)} | {s.unit or '–'} | "
                         f"{cell(s.role)} |")
    else:
        raise ValueError(f"kind = {kind!r} must be 'ranges' or 'parameters'")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- validation
def _fail(name: str, value: Any, rule: str) -> None:
    raise ValueError(f"Scenario field '{name}' = {value!r} is invalid: {rule}")


def _is_real(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer,
                                                              np.floating))


def _check_int(spec: FieldSpec, value: Any, check_range: bool = True) -> int:
    """An integer field: typed (an integral float is accepted), then its range."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            _fail(spec.name, value, "must be an integer")
    value = int(value)
    if not check_range:
        return value
    if spec.low is not None and value < spec.low:
        _fail(spec.name, value, f"must be >= {_number(spec.low)}")
    if spec.high is not None and value > spec.high:
        _fail(spec.name, value, f"must be <= {_number(spec.high)} (accepted range "
              f"{_interval(spec.name, spec.low, spec.high, True, True)})")
    return value


def _check_real(spec: FieldSpec, value: Any) -> float:
    """A real scalar field: typed, finite, then its range (the message states the range)."""
    if not _is_real(value):
        _fail(spec.name, value, "must be a real number")
    value = float(value)
    if not math.isfinite(value):
        _fail(spec.name, value, "must be finite")
    if not spec.contains(value):
        if spec.low == 0.0 and value < 0 and spec.low_in:
            _fail(spec.name, value, f"must be >= 0 (accepted range {spec.range_text})")
        if spec.low is not None and spec.low >= 0 and value <= 0 and not (
                spec.low == 0.0 and spec.low_in):
            _fail(spec.name, value, f"must be > 0 (accepted range {spec.range_text})")
        _fail(spec.name, value, f"is outside the accepted range {spec.range_text}")
    return value


def _check_choice(spec: FieldSpec, value: Any) -> str:
    if not isinstance(value, str) or value not in spec.choices:
        _fail(spec.name, value, f"must be one of {list(spec.choices)}")
    return value


def json_depth(value: Any, limit: int) -> int:
    """Nesting depth of a JSON-like value (a number 0, ``[1]`` 1, ``{"a": [1]}`` 2).

    Iterative (no recursion), and stops as soon as the depth exceeds ``limit``.

    Parameters
    ----------
    value : object
        Nested dicts, lists and tuples (NumPy arrays count by their number of dimensions).
    limit : int
        Depth beyond which the walk stops.

    Returns
    -------
    int
        The depth, or ``limit + 1`` when it is deeper than ``limit``.
    """
    deepest = 0
    stack = [(value, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children = node.values()
        elif isinstance(node, (list, tuple)):
            children = node
        else:
            if isinstance(node, np.ndarray):
                deepest = max(deepest, depth + node.ndim)
            continue
        depth += 1
        if depth > limit:
            return limit + 1
        deepest = max(deepest, depth)
        stack.extend((child, depth) for child in children
                     if isinstance(child, (dict, list, tuple, np.ndarray)))
    return deepest


def _array_of_shape(name: str, value: Any, shape: tuple[int, ...], dtype: type = float
                    ) -> np.ndarray:
    """A finite array of ``dtype`` and ``shape`` (a new copy), else ``ValueError`` naming it."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        _fail(name, value, f"must be an array of {dtype.__name__} numbers")
    if arr.shape != shape:
        _fail(name, f"<array of shape {arr.shape}>", f"must have shape {shape}")
    if not np.all(np.isfinite(arr)):
        _fail(name, "<array with NaN/inf>", "every entry must be finite")
    return arr


def _check_sizes(K: int, M: int, N: int) -> None:
    """Integer sizes (already ints) in their ranges, and K <= M (K's own bound follows)."""
    if K < 1:
        _fail("K", K, "must be >= 1")
    for name, value in (("M", M), ("N", N)):
        _check_int(_BY_NAME[name], value)
    if K > M:
        _fail("K", K, f"must be <= M = {M} {_SIZE}")
    if M * M * N > MAX_CHANNEL_ENTRIES:
        _fail("N", N, f"must be <= {MAX_CHANNEL_ENTRIES // (M * M)} for M = {M} "
              f"(M² N <= {MAX_CHANNEL_ENTRIES}, the entries of H_si)")


def _check_extras(extras: dict) -> None:
    unknown = [k for k in extras if k not in EXTRA_KEYS]
    if unknown:
        _fail("extras", sorted(map(str, unknown)), f"unknown key(s); extras may only hold "
              f"{list(EXTRA_KEYS)} (free-form notes go into extras['meta'], a dict)")
    for key, value in extras.items():
        spec = _BY_NAME[key]
        if spec.kind == "int":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                _fail(key, value, "must be an integer")
            _check_int(spec, value)
        elif spec.kind == "scalar":
            if not _is_real(value):
                _fail(key, value, "must be a number")
            _check_real(spec, value)
        elif spec.kind == "choice":
            _check_choice(spec, value)
        elif spec.kind == "text":
            if not isinstance(value, str):
                _fail(key, value, "must be a string")
        elif key == "meta":
            if not isinstance(value, dict):
                _fail(key, value, "must be an object (a dict) of free-form notes")
            if json_depth(value, META_MAX_DEPTH) > META_MAX_DEPTH:
                _fail(key, "<object>", f"is nested deeper than {META_MAX_DEPTH} levels "
                      "(META_MAX_DEPTH)")


# --------------------------------------------------------------------------- channels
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
            if not (_is_real(value) and math.isfinite(value) and value >= 0):
                raise ValueError(f"ChannelStatistics.{name} = {value!r} must be a finite "
                                 "number >= 0")
            object.__setattr__(self, name, float(value))

    @classmethod
    def rician(cls, devices: np.ndarray, L: float, M: int, k_factor_device: float,
               k_factor_si: float, los: str = "common") -> ChannelStatistics:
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
        """
        if los not in LOS_MODELS:
            _fail("los", los, f"must be one of {list(LOS_MODELS)}")
        devices = np.asarray(devices, float)
        K = devices.shape[0]
        mu, nu2 = _rician_split(k_factor_device)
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


# --------------------------------------------------------------------------- model objects
def _model_parameters(group: str, value: Any, example: str) -> dict:
    """The dict of a harvester/propulsion object: an object with a known model, known keys."""
    if not isinstance(value, dict):
        _fail(group, value, f"must be an object like {example}")
    keys = {s.key for s in _specs(group)}
    unknown = sorted(set(value) - keys)
    if unknown:
        _fail(group, value, f"has unknown key(s) {unknown}")
    if "model" not in value:
        _fail(group, value, "needs a 'model'")
    return dict(value)


def _check_model_parameters(obj: Any, group: str) -> None:
    """Validate (and normalise to float) the scalar parameters of a harvester/propulsion; a
    missing one is an error if its row is ``required``, else it takes the row's default."""
    for spec in _specs(group, ("scalar",)):
        value = getattr(obj, spec.key)
        if value is None:
            if spec.required:
                _fail(spec.name, value, f"is required by the {obj.model} model")
            value = spec.default
        object.__setattr__(obj, spec.key, _check_real(spec, value))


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
        Steepness, 1/W (logistic only; range in :data:`FIELDS`, ``harvester.a``).
    b : float or None
        Turning point, W (logistic only; ``harvester.b``).
    p_sat : float or None
        Saturation power, W (logistic only; ``harvester.p_sat``).
    """

    model: str = "linear"
    a: float | None = None
    b: float | None = None
    p_sat: float | None = None

    def __post_init__(self) -> None:
        _check_choice(_BY_NAME["harvester.model"], self.model)
        if self.model == "linear":
            given = [s.key for s in _specs("harvester", ("scalar",))
                     if getattr(self, s.key) is not None]
            if given:
                _fail(f"harvester.{given[0]}", getattr(self, given[0]),
                      "is not a parameter of the linear model (it uses eta)")
            return
        _check_model_parameters(self, "harvester")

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
        return cls(**_model_parameters("harvester", value, '{"model": "linear"}'))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the harvester."""
        if self.model == "linear":
            return {"model": "linear"}
        return {"model": self.model, "a": self.a, "b": self.b, "p_sat": self.p_sat}

    @property
    def linear(self) -> bool:
        """True for the paper's linear model."""
        return self.model == "linear"


@dataclass(frozen=True)
class Propulsion:
    """The propulsion energy model of the UAV.

    ``"quadratic"`` is the paper's (12): a flight of length d in the moving time t costs
    E_p = tau d^2 / t^2 (J; ``Scenario.tau``). ``"rotary-wing"`` is the power model of Zeng,
    Xu and Zhang (IEEE TWC 2019, eq. (12)) at speed V (m/s):
    P(V) = P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
    + (1/2) d0 rho s A V^3 (W), so hovering costs P(0) = P0 + Pi. Every parameter left out
    takes the value of their Table I (:data:`ZENG_ROTARY_WING`). The energies are computed by
    :mod:`casadi_uav.model`; this class only holds and validates the data.

    Attributes
    ----------
    model : {"quadratic", "rotary-wing"}
    P0 : float or None
        Blade profile power in hover, W (rotary-wing only; range in :data:`FIELDS`,
        ``propulsion.P0``).
    Pi : float or None
        Induced power in hover, W.
    U_tip : float or None
        Rotor blade tip speed, m/s.
    v0 : float or None
        Mean rotor induced velocity in hover, m/s.
    d0 : float or None
        Fuselage drag ratio (dimensionless).
    rho : float or None
        Air density, kg/m^3.
    s : float or None
        Rotor solidity (dimensionless).
    A : float or None
        Rotor disc area, m^2.
    """

    model: str = "quadratic"
    P0: float | None = None
    Pi: float | None = None
    U_tip: float | None = None
    v0: float | None = None
    d0: float | None = None
    rho: float | None = None
    s: float | None = None
    A: float | None = None

    def __post_init__(self) -> None:
        _check_choice(_BY_NAME["propulsion.model"], self.model)
        if self.model == "quadratic":
            given = [s.key for s in _specs("propulsion", ("scalar",))
                     if getattr(self, s.key) is not None]
            if given:
                _fail(f"propulsion.{given[0]}", getattr(self, given[0]),
                      "is not a parameter of the quadratic model (it uses tau)")
            return
        _check_model_parameters(self, "propulsion")

    @classmethod
    def from_value(cls, value: Any) -> Propulsion:
        """A Propulsion from a Propulsion, a dict ``{"model": ..., ...}`` or None (quadratic).

        Raises
        ------
        ValueError
            Naming the unknown key or the invalid field (``propulsion.<name>``).
        """
        if value is None:
            return cls()
        if isinstance(value, Propulsion):
            return value
        return cls(**_model_parameters("propulsion", value, '{"model": "quadratic"}'))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the propulsion model (every parameter of the rotary-wing one)."""
        if self.model == "quadratic":
            return {"model": "quadratic"}
        return {"model": self.model,
                **{s.key: getattr(self, s.key) for s in _specs("propulsion", ("scalar",))}}

    @property
    def quadratic(self) -> bool:
        """True for the paper's quadratic model (12)."""
        return self.model == "quadratic"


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
        Harvest model of the devices (:class:`Harvester`; a dict is accepted). Default the
        paper's linear eta p_in.
    propulsion : Propulsion
        Propulsion model of the UAV (:class:`Propulsion`; a dict is accepted). Default the
        paper's quadratic (12).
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
    harvester: Harvester = field(default_factory=Harvester)
    propulsion: Propulsion = field(default_factory=Propulsion)
    extras: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        for spec in _specs(_S, ("int",)):
            object.__setattr__(self, spec.name, _check_int(spec, getattr(self, spec.name),
                                                           check_range=False))
        _check_sizes(self.K, self.M, self.N)
        for spec in _specs(_S, ("scalar",)):
            object.__setattr__(self, spec.name, _check_real(spec, getattr(self, spec.name)))
        sizes = {"K": self.K, "M": self.M, "N": self.N}
        for spec in _specs(_S, ("array", "complex")):
            shape = tuple(sizes[d] if d in sizes else int(d)
                          for d in spec.shape.strip("()").replace(" ", "").split(",") if d)
            self._set_array(spec.name, float if spec.kind == "array" else complex, shape)
            self._check_entries(spec)
            if spec.name == "h":
                self._check_zero_forcing()
        object.__setattr__(self, "harvester", Harvester.from_value(self.harvester))
        object.__setattr__(self, "propulsion", Propulsion.from_value(self.propulsion))
        if not isinstance(self.extras, dict):
            _fail("extras", self.extras, "must be a dict")
        _check_extras(self.extras)
        object.__setattr__(self, "extras", dict(self.extras))

    def _check_entries(self, spec: FieldSpec) -> None:
        arr = getattr(self, spec.name)
        if spec.entry == "R_k":
            if np.any(arr < spec.low):
                _fail("R", arr.tolist(), f"every R_k must be >= {_number(spec.low)} bit "
                      f"(accepted range {spec.range_text}; a device with no demand is "
                      "trivially served: leave it out of the scenario)")
            if np.any(arr > spec.high):
                _fail("R", arr.tolist(), f"every R_k must be <= {_number(spec.high)} bit "
                      f"(accepted range {spec.range_text})")
        elif spec.entry == "|coordinate|":
            largest = float(np.max(np.abs(arr)))
            if largest > spec.high:
                _fail(spec.name, f"<array with |coordinate| up to {_number(largest)} m>",
                      f"every coordinate must be within +-{_number(spec.high)} m")
        elif spec.entry == "|entry|":
            largest = float(np.max(np.abs(arr))) if arr.size else 0.0
            if largest > spec.high:
                _fail(spec.name, f"<array with |entry| up to {_number(largest)}>",
                      f"every |entry| must be <= {_number(spec.high)}")

    def _check_zero_forcing(self) -> None:
        K = self.K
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

    def _set_array(self, name: str, dtype: type, shape: tuple[int, ...]) -> None:
        arr = _array_of_shape(name, getattr(self, name), shape, dtype)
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
                _fail(name, value, "must be an integer >= 1")
        K, M, N = int(params["K"]), int(params["M"]), int(params["N"])
        _check_sizes(K, M, N)  # before drawing arrays of that size
        recorded = {"seed": seed, "k_factor_device": k_factor_device,
                    "k_factor_si": k_factor_si, "area_half_width": area_half_width}
        if los != "common":
            recorded["los"] = los
        _check_extras(recorded)  # before drawing: names the argument
        user_extras = overrides.get("extras", {})
        if isinstance(user_extras, dict) and "los" in user_extras:
            _fail("los", user_extras["los"], "is recorded by generate: pass los=... instead "
                  "of extras={'los': ...}")
        rng = np.random.default_rng(seed)
        devices = rng.uniform(-area_half_width, area_half_width, size=(K, 2))
        los_devices, L = devices, 1.0  # (the common model uses neither)
        if los == "steering":  # towards the scenario's devices, from its altitude
            L = _check_real(_BY_NAME["L"], params["L"])
            if "devices" in overrides:
                los_devices = _array_of_shape("devices", overrides["devices"], (K, 2))
        statistics = ChannelStatistics.rician(los_devices, L, M, k_factor_device, k_factor_si,
                                              los)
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

    def channel_statistics(self) -> ChannelStatistics:
        """The channel statistics known before take-off (:class:`ChannelStatistics`).

        Built from ``extras``: the K-factors ``k_factor_device`` and ``k_factor_si`` and the
        LOS model ``los`` that :meth:`generate` recorded, with the devices and the altitude L
        of this scenario. A scenario without them (e.g. a hand-written file) gets the paper's
        K-factors 0.1 and 1 and the ``"common"`` LOS model. With the generator of
        :meth:`generate` after its device draw, ``channel_statistics().sample(rng, N)``
        returns this scenario's ``h`` and ``H_si`` bit for bit.
        """
        return ChannelStatistics.rician(
            self.devices, self.L, self.M,
            self.extras.get("k_factor_device", PAPER_K_FACTOR_DEVICE),
            self.extras.get("k_factor_si", PAPER_K_FACTOR_SI),
            self.extras.get("los", "common"))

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
        harvester = "" if self.harvester.linear else f", harvester={self.harvester.model}"
        propulsion = "" if self.propulsion.quadratic else f", propulsion={self.propulsion.model}"
        return (f"Scenario(K={self.K}, M={self.M}, N={self.N}, T={self.T}, t_move={self.t_move}, "
                f"R={self.R.tolist()}, seed={seed}{harvester}{propulsion})")
