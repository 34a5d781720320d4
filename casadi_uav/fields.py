"""The field table of a scenario: one row per field, and the checks every field goes through.

Every field of a scenario is one :class:`FieldSpec`: its kind, unit, the paper's symbol, the
default, whether a scenario file must hold it, its role and its accepted range. This module
holds the rows of the scenario's own fields (:data:`SCENARIO_ROWS`) and of its metadata
(:data:`EXTRA_ROWS`); the rows of the harvester and propulsion models come from the models
themselves (:mod:`casadi_uav.plugins`), and :class:`FieldTable` puts them together in the
order of a scenario file (``casadi_uav.scenario.FIELDS``). Validation (:class:`casadi_uav.
Scenario`, the models), the JSON codec (:mod:`casadi_uav.io`), the README's range table and
docs/formulation.md's table 1.2 (:meth:`FieldTable.markdown`) are all made from the table.
The ranges are physically sensible and small enough that every intermediate of the
evaluator, the channel coefficients, the certified bounds and the solvers stays finite; a
value outside its range raises ``ValueError`` naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["FieldSpec", "FieldTable", "SCENARIO_ROWS", "EXTRA_ROWS", "LOS_MODELS",
           "DURATION_MODES", "MISSION_FIELDS",
           "SIZE_LIMITS", "MAX_CHANNEL_ENTRIES", "COORDINATE_LIMIT", "CHANNEL_LIMIT",
           "SI_CHANNEL_LIMIT", "MIN_CHANNEL_SINGULAR_VALUE", "R_MAX", "R_MIN", "META_MAX_DEPTH",
           "fail", "is_real", "check_int", "check_real", "check_choice", "json_depth",
           "array_of_shape", "number_text", "interval_text"]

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

#: Line-of-sight models of :meth:`casadi_uav.Scenario.generate`: the paper's common real mean,
#: and the steering vector of a half-wavelength linear array towards each device.
LOS_MODELS = ("common", "steering")
#: The duration modes of a scenario (field ``durations``): the paper's fixed time grid, or
#: hover and flight durations as decisions (docs/formulation.md, section 7.5).
DURATION_MODES = ("fixed", "free")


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
            text = f"every {self.entry} <= {number_text(self.high)}{unit}"
        else:
            text = interval_text(self.entry or self.name, self.low, self.high, self.low_in,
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


def number_text(value: float) -> str:
    """A number as short text: 10, 0.001, 1e6, 1e-21 (no '+' and no leading zeros)."""
    text = f"{value:g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return text


def interval_text(name: str, low: float | None, high: float | None, low_in: bool,
              high_in: bool) -> str:
    left = f"{number_text(low)} {'<=' if low_in else '<'} " if low is not None else ""
    right = f" {'<=' if high_in else '<'} {number_text(high)}" if high is not None else ""
    if low is not None and high is None:
        return f"{name} {'>=' if low_in else '>'} {number_text(low)}"
    return f"{left}{name}{right}"


_S = "scenario"
_SIZE = "(zero forcing (7) needs K <= M)"

#: The rows of the scenario's own fields, in the order of a scenario file (module docstring).
#: Ranges: a flight of at most ~11 days, altitudes 1 cm to 10 km, speeds up to Mach 3,
#: powers 1 nW to 1 MW, noise from below thermal noise at 1 Hz up to 100 W, distortion
#: coefficients below 1, and small enough that every intermediate stays finite (e.g.
#: tau d^2 / t^2 <= 1e6 (2e6 m)^2 / (1e-3 s)^2 ~ 4e24 J; noise amplification of zero forcing
#: <= 1 / MIN_CHANNEL_SINGULAR_VALUE^2 = 1e16). The rows of the models' parameters (and
#: their ranges) are in the model classes (:mod:`casadi_uav.harvesters`,
#: :mod:`casadi_uav.propulsions`).
SCENARIO_ROWS: tuple[FieldSpec, ...] = (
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
                   f"{number_text(MIN_CHANNEL_SINGULAR_VALUE)} (zero forcing amplifies the noise "
                   f"by at most 1e16)", shape="(N, K, M)", required=True),
    FieldSpec("H_si", _S, "complex", "", "H_u[n]", "self-interference channel",
              default_text="Rician draw (1.3)", high=SI_CHANNEL_LIMIT, entry="|entry|",
              shape="(N, M, M)", required=True),
    # the mission's time and energy (issue 27; docs/formulation.md, section 7.5): optional,
    # absent from a file at their defaults (the paper's fixed time grid, no battery)
    FieldSpec("durations", _S, "choice", "", "–",
              "fixed: every slot lasts T/N and every flight t (the paper); free: the hover "
              "parts and the flights are decisions, their sum <= T_max (7.5)", "fixed",
              default_text='"fixed"', choices=DURATION_MODES),
    FieldSpec("T_max", _S, "scalar", "s", "T_max",
              "mission-time cap of free durations: hover and flight seconds", None,
              default_text="T + (N + 1) t", low=0.0, high=1e7),
    FieldSpec("battery_wh", _S, "scalar", "Wh", "E_bat",
              "UAV battery capacity: the total energy must fit", None, default_text="– (none)",
              low=0.0, low_in=False, high=1e6),
)

#: The optional scenario fields of the mission (absent from a file at their default).
MISSION_FIELDS = ("durations", "T_max", "battery_wh")

#: The rows of the metadata of a scenario (``Scenario.extras``; top-level keys of a file).
EXTRA_ROWS: tuple[FieldSpec, ...] = (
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
    FieldSpec("channel_gain", "extras", "scalar", "", "β₀",
              "power gain of h at 1 m: h = √β₀ × the Rician draw (1.3; recorded by generate "
              "when not 1)", 1.0, low=0.0, high=1e4, low_in=False),
    FieldSpec("name", "extras", "text", "", "–", "a name of the scenario", default_text="–"),
    FieldSpec("meta", "extras", "object", "", "–", "free-form notes", default_text="–"),
)


# --------------------------------------------------------------------------- validation
def fail(name: str, value: Any, rule: str) -> None:
    raise ValueError(f"Scenario field '{name}' = {value!r} is invalid: {rule}")


def is_real(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer,
                                                              np.floating))


def check_int(spec: FieldSpec, value: Any, check_range: bool = True) -> int:
    """An integer field: typed (an integral float is accepted), then its range."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            fail(spec.name, value, "must be an integer")
    value = int(value)
    if not check_range:
        return value
    if spec.low is not None and value < spec.low:
        fail(spec.name, value, f"must be >= {number_text(spec.low)}")
    if spec.high is not None and value > spec.high:
        fail(spec.name, value, f"must be <= {number_text(spec.high)} (accepted range "
              f"{interval_text(spec.name, spec.low, spec.high, True, True)})")
    return value


def check_real(spec: FieldSpec, value: Any) -> float:
    """A real scalar field: typed, finite, then its range (the message states the range)."""
    if not is_real(value):
        fail(spec.name, value, "must be a real number")
    value = float(value)
    if not math.isfinite(value):
        fail(spec.name, value, "must be finite")
    if not spec.contains(value):
        if spec.low == 0.0 and value < 0 and spec.low_in:
            fail(spec.name, value, f"must be >= 0 (accepted range {spec.range_text})")
        if spec.low is not None and spec.low >= 0 and value <= 0 and not (
                spec.low == 0.0 and spec.low_in):
            fail(spec.name, value, f"must be > 0 (accepted range {spec.range_text})")
        fail(spec.name, value, f"is outside the accepted range {spec.range_text}")
    return value


def check_choice(spec: FieldSpec, value: Any) -> str:
    if not isinstance(value, str) or value not in spec.choices:
        fail(spec.name, value, f"must be one of {list(spec.choices)}")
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


def array_of_shape(name: str, value: Any, shape: tuple[int, ...], dtype: type = float
                    ) -> np.ndarray:
    """A finite array of ``dtype`` and ``shape`` (a new copy), else ``ValueError`` naming it."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        fail(name, value, f"must be an array of {dtype.__name__} numbers")
    if arr.shape != shape:
        fail(name, f"<array of shape {arr.shape}>", f"must have shape {shape}")
    if not np.all(np.isfinite(arr)):
        fail(name, "<array with NaN/inf>", "every entry must be finite")
    return arr




# --------------------------------------------------------------------------- the table
class FieldTable(Sequence):
    """The field table of a scenario file: a sequence of :class:`FieldSpec`, in file order.

    It is assembled on every read from its sources, so a model registered later
    (:mod:`casadi_uav.plugins`) has its rows in the table at once.

    Parameters
    ----------
    sources : sequence
        Each a tuple of rows, or an object whose ``rows()`` returns them (a model registry:
        its object row, its model row and the rows of every registered model).
    """

    def __init__(self, sources: Sequence[Any]) -> None:
        self._sources = tuple(sources)

    def rows(self) -> tuple[FieldSpec, ...]:
        """Every row, in file order."""
        out: list[FieldSpec] = []
        for source in self._sources:
            out.extend(source.rows() if hasattr(source, "rows") else source)
        return tuple(out)

    def __iter__(self) -> Iterator[FieldSpec]:
        return iter(self.rows())

    def __len__(self) -> int:
        return len(self.rows())

    def __getitem__(self, index):
        return self.rows()[index]

    def __repr__(self) -> str:
        return f"FieldTable({[s.name for s in self.rows()]})"

    def spec(self, name: str) -> FieldSpec:
        """The row of field ``name`` (e.g. ``"T"``, ``"harvester.a"``).

        Raises
        ------
        KeyError
            ``name`` is not a field.
        """
        for s in self.rows():
            if s.name == name:
                return s
        raise KeyError(name)

    def group(self, group: str, kinds: tuple[str, ...] | None = None) -> tuple[FieldSpec, ...]:
        """The rows of one group (``"scenario"``, ``"extras"``, ...), optionally of some
        kinds only."""
        return tuple(s for s in self.rows() if s.group == group
                     and (kinds is None or s.kind in kinds))

    def markdown(self, kind: str) -> str:
        """A Markdown table of the rows (the README and docs/formulation.md hold it).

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
            for s in self.rows():
                lines.append(f"| `{s.name}` | {'required' if s.required else 'optional'} | "
                             f"{cell(s.range_text)} |")
        elif kind == "parameters":
            lines = ["| symbol | field | default | unit | role |", "|---|---|---|---|---|"]
            for s in self.rows():
                default = s.default_text if s.default_text is not None else number_text(
                    s.default)
                lines.append(f"| {s.symbol} | `{s.name}` | {cell(default)} | "
                             f"{s.unit or '–'} | {cell(s.role)} |")
        else:
            raise ValueError(f"kind = {kind!r} must be 'ranges' or 'parameters'")
        return "\n".join(lines) + "\n"
