"""One ordered table of the NLP parameters: it yields both the CasADi symbols and the vector p.

Every number of a scenario enters the joint NLP as a parameter, so one built solver serves
every scenario of its shape (docs/formulation.md, section 2.6). A :class:`Parameter` names
one entry, its shape, unit and how to read its value from a scenario; a
:class:`ParameterTable` lays the entries out in order. The same table gives

* the symbols: ``table.symbols[name]`` (MX, shape (rows, cols)) and ``table.p`` (their
  concatenation, the ``p`` of ``nlpsol``);
* the numeric vector: ``table.vector(scenario, **context)`` in exactly that order.

Entries of kind ``"slot"`` have one column per slot; they are the rows of one symbol
(``table.slot_symbol``, (rows, N)), so p starts with the slot data slot by slot. Entries of
kind ``"global"`` are shared by every slot and follow in table order.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..channel import ChannelCoefficients, channel_coefficients
from ..scenario import Scenario

__all__ = ["Parameter", "ParameterTable", "cached_coefficients", "NlpScales", "nlp_scales",
           "cached_scales", "TYPICAL_POWER", "TYPICAL_BEAM", "SCALE_DEAD_BAND"]

#: The typical device power and beam trace of the paper's scenario (medians over seeds 0-199
#: of :func:`nlp_scales`' estimates), W.
TYPICAL_POWER = 0.067
TYPICAL_BEAM = 0.58
#: A scenario whose typical power (or beam) is within 2^SCALE_DEAD_BAND of the paper's keeps
#: the unit scale (the NLP of every such scenario is the one of before, number for number;
#: over the paper's seeds 0-199 the estimates stay within 2^1.8).
SCALE_DEAD_BAND = 6.0


def cached_coefficients(scenario: Scenario, context: dict) -> ChannelCoefficients:
    """Channel coefficients of a scenario, computed once per parameter vector (``context``
    is the ``cache`` dict that :meth:`ParameterTable.vector` passes to every value)."""
    if "coefficients" not in context:
        context["coefficients"] = channel_coefficients(scenario)
    return context["coefficients"]


@dataclass(frozen=True)
class NlpScales:
    """Units of the NLP's power variables (docs/formulation.md, section 2.6): a device power
    P_k is ``power`` x its variable (W; the stored energy E is in ``power`` J per W), a beam X
    is ``beam`` x its variable (W; so are w = tr(G X) and the lifted harvest).

    Both are powers of 2 (scaling by them is exact in floating point) and 1 for every
    scenario whose typical powers are within 2^:data:`SCALE_DEAD_BAND` of the paper's.
    """

    power: float = 1.0
    beam: float = 1.0

    @property
    def unit(self) -> bool:
        """True when the NLP is unscaled."""
        return self.power == 1.0 and self.beam == 1.0


def _power_of_two(ratio: float) -> float:
    exponent = math.log2(ratio) if ratio > 0 and math.isfinite(ratio) else 0.0
    return 1.0 if abs(exponent) <= SCALE_DEAD_BAND else float(2.0 ** round(exponent))


def nlp_scales(scenario: Scenario, coefficients: ChannelCoefficients | None = None
               ) -> NlpScales:
    """The units of the NLP's powers for a scenario (:class:`NlpScales`).

    Estimates, from the scenario alone: the typical device power, the P that gives an SINR
    of 1 at the typical path gain, P_typ = median_(n,k)(c_k / g_k) (L^2 + d^2) (W; d^2 the
    median squared distance of the devices from their centroid, (1), (9)); and the typical
    beam that harvests it, X_typ = P_typ M / (eta_eff r median ||h_k||^2) (W; (11); eta_eff
    the harvester model's :meth:`~casadi_uav.harvesters.Harvester.typical_efficiency`: eta
    for the linear harvester, the larger of its slope Phi'(0) and its secant Phi(b) / b for
    the logistic one), at most P_max (no feasible beam is larger, (14d); at eta = 1e-300
    the estimate was 1e300 W and the NLP's derivatives NaN). Each, divided by the paper's
    (:data:`TYPICAL_POWER`, :data:`TYPICAL_BEAM`), is rounded to a power of 2 outside the dead
    band.

    Parameters
    ----------
    scenario : Scenario
    coefficients : ChannelCoefficients, optional
        The scenario's (computed if not given).

    Returns
    -------
    NlpScales
    """
    coef = channel_coefficients(scenario) if coefficients is None else coefficients
    with np.errstate(divide="ignore", invalid="ignore"):
        noise_over_gain = float(np.median(coef.noise / coef.gain))
    centre = scenario.devices.mean(axis=0)
    spread = float(np.median(np.sum((scenario.devices - centre) ** 2, axis=1)))
    gain = 1.0 / (scenario.L**2 + spread)
    power = noise_over_gain / gain
    efficiency = scenario.harvester.typical_efficiency(scenario.eta)
    channel = float(np.median(np.sum(np.abs(scenario.h) ** 2, axis=2)))
    beam = min(power * scenario.M / (efficiency * gain * channel), scenario.p_max)
    return NlpScales(_power_of_two(power / TYPICAL_POWER), _power_of_two(beam / TYPICAL_BEAM))


def cached_scales(scenario: Scenario, context: dict) -> NlpScales:
    """:func:`nlp_scales` of a scenario, once per parameter vector (see
    :func:`cached_coefficients`)."""
    if "scales" not in context:
        context["scales"] = context.get("fixed_scales") or nlp_scales(
            scenario, cached_coefficients(scenario, context))
    return context["scales"]

ValueFn = Callable[..., Any]


@dataclass(frozen=True)
class Parameter:
    """One named block of the NLP parameter vector.

    Attributes
    ----------
    name : str
        Symbol name, e.g. ``"dt"``.
    rows : int
        Rows of the block (per slot for ``kind == "slot"``).
    kind : {"slot", "global"}
        ``"slot"``: one column per slot; ``"global"``: one column.
    unit : str
        Unit and meaning, for humans.
    value : callable
        ``value(scenario, **context)`` -> array of shape (rows,) for a global entry or
        (rows, N) for a slot entry.
    """

    name: str
    rows: int
    kind: str
    unit: str
    value: ValueFn

    def __post_init__(self) -> None:
        if self.kind not in ("slot", "global"):
            raise ValueError(f"parameter {self.name}: kind {self.kind!r} must be 'slot' or "
                             "'global'")


class ParameterTable:
    """The ordered parameter entries of one NLP shape.

    Parameters
    ----------
    entries : sequence of Parameter
        In the order of the vector p.
    N : int
        Number of slots (columns of the slot entries).
    """

    def __init__(self, entries: Sequence[Parameter], N: int) -> None:
        names = [e.name for e in entries]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate parameter names in {names}")
        self.entries = tuple(entries)
        self.N = int(N)
        # All slot entries are rows of ONE symbol (rows x N), so that a slot's parameters are
        # one contiguous column: mapping over the slots then needs no copy of the data (a
        # vertical concatenation of (rows x N) symbols is a transpose in CasADi's MX).
        self.slot_symbol = ca.MX.sym("slot_par", self.rows("slot"), self.N)
        self.symbols: dict[str, ca.MX] = {}
        offset = 0
        for e in self.entries:
            if e.kind == "slot":
                self.symbols[e.name] = self.slot_symbol[offset: offset + e.rows, :]
                offset += e.rows
            else:
                self.symbols[e.name] = ca.MX.sym(e.name, e.rows, 1)
        self.p = ca.veccat(self.slot_symbol,
                           *[self.symbols[e.name] for e in self.entries if e.kind == "global"])

    def names(self, kind: str) -> list[str]:
        """Names of the entries of one kind, in table order."""
        return [e.name for e in self.entries if e.kind == kind]

    def rows(self, kind: str) -> int:
        """Total rows of the entries of one kind (per slot for ``"slot"``)."""
        return sum(e.rows for e in self.entries if e.kind == kind)

    def stacked(self, kind: str) -> ca.MX:
        """The symbols of one kind stacked vertically ((rows, N) or (rows, 1))."""
        if kind == "slot":
            return self.slot_symbol
        return ca.vertcat(*[self.symbols[name] for name in self.names(kind)])

    def split(self, kind: str, column: Any) -> dict[str, Any]:
        """Split a stacked column (SX or MX) of one kind into named pieces."""
        out, start = {}, 0
        for e in self.entries:
            if e.kind == kind:
                out[e.name] = column[start: start + e.rows]
                start += e.rows
        return out

    def vector(self, scenario: Scenario, **context: Any) -> np.ndarray:
        """The numeric parameter vector p of a scenario, in table order.

        Parameters
        ----------
        scenario : Scenario
        **context
            Extra inputs of the value functions (e.g. ``q_fixed``).

        Returns
        -------
        ndarray, shape (size of p,)
        """
        slot_parts, global_parts = [], []
        for e in self.entries:
            value = np.asarray(e.value(scenario, **context), float)
            shape = (e.rows, self.N) if e.kind == "slot" else (e.rows,)
            if value.shape != shape and not (e.kind == "global" and value.size == e.rows):
                raise ValueError(f"parameter {e.name} has shape {value.shape}, expected {shape}")
            if e.kind == "slot":
                slot_parts.append(value)
            else:
                global_parts.append(value.ravel())
        slot = np.vstack(slot_parts) if slot_parts else np.zeros((0, self.N))
        return np.concatenate([slot.reshape(-1, order="F"), *global_parts])
