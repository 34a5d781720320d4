"""Propulsion models: the energy of the UAV's flights and of its hovering.

:class:`Propulsion` is the base of every propulsion model (:mod:`casadi_uav.plugins`), and
:data:`PROPULSION_MODELS` their registry (:func:`register`, :func:`unregister`). Two models:

* :class:`QuadraticPropulsion` (``"quadratic"``) -- the paper's (12): a flight of length d in
  the time t costs E_p = tau d^2 / t^2 (J; ``Scenario.tau``), hovering costs nothing;
* :class:`RotaryWingPropulsion` (``"rotary-wing"``) -- the power model of Zeng, Xu and Zhang
  (IEEE TWC 2019, eq. (12); docs/formulation.md, section 7.4) at speed V (m/s):
  P(V) = P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
  + (1/2) d0 rho s A V^3 (W): a flight of length d in the time t costs t P(d / t), hovering
  costs P(0) = P0 + Pi per second. Every parameter left out takes the value of their Table I
  (:data:`ZENG_ROTARY_WING`).

A model prices a flight of any duration t (:meth:`Propulsion.flight_energy`; the problem of
the paper fixes t to the moving time t_move) and a second of hovering
(:meth:`Propulsion.hover_power`), in NumPy for the evaluator and in CasADi for the joint NLP
(:meth:`Propulsion.casadi_flight_energy` and its Hessian, with :meth:`Propulsion.nlp_parameters`).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .fields import FieldSpec
from .plugins import QUADRATIC_FLIGHT, NlpParameter, PluginModel, Registry

__all__ = ["Propulsion", "QuadraticPropulsion", "RotaryWingPropulsion", "PROPULSION_MODELS",
           "register", "unregister", "ZENG_ROTARY_WING"]


class Propulsion(PluginModel, abc.ABC):
    """Base of the propulsion models (module docstring). Energies in J, powers in W."""

    group = "propulsion"

    @classmethod
    def from_value(cls, value: Any) -> Propulsion:
        """A propulsion model from a model, a dict ``{"model": ..., <parameters>}`` or None (the
        default model; :meth:`casadi_uav.plugins.Registry.from_value`)."""
        return PROPULSION_MODELS.from_value(value)

    # ------------------------------------------------------------- NumPy (the evaluator)
    @abc.abstractmethod
    def flight_energy(self, scenario: Any, length: np.ndarray,
                      duration: float | np.ndarray) -> np.ndarray:
        """Energy of flights of lengths ``length`` (m), each taking ``duration`` (s), J."""

    @abc.abstractmethod
    def hover_power(self, scenario: Any) -> float:
        """Power of hovering in place, W (the energy of a hover of T seconds is T times it)."""

    # ------------------------------------------------------------- CasADi (the joint NLP)
    @classmethod
    @abc.abstractmethod
    def casadi_flight_energy(cls, step2: Any, duration: Any, par: dict) -> Any:
        """Energy of the flights in CasADi, summed, J: ``step2`` their squared lengths
        ||q[n+1] - q[n]||^2 (a row, m^2), ``duration`` their time (s), ``par`` the NLP's
        parameters (the scenario's, e.g. ``tau``, and :meth:`nlp_parameters`)."""

    @classmethod
    def casadi_flight_hessian(cls, d: ca.SX, duration: Any, par: dict) -> ca.SX:
        """The Hessian (2 x 2) of one flight's energy in its step d (2,), by CasADi's AD
        (models whose energy is not twice differentiable somewhere write theirs)."""
        return ca.densify(ca.hessian(cls.casadi_flight_energy(ca.sumsqr(d), duration, par),
                                     d)[0])

    @classmethod
    def flight_curvature(cls, weight: Any, par: dict) -> Any:
        """c such that the Hessian of ``weight`` x a flight's energy in its step is 2 c I, for
        a model whose flight energy is a multiple of ||d||^2 (None: not so; then
        :meth:`casadi_flight_hessian`)."""
        return None

    @classmethod
    def nlp_parameters(cls) -> tuple[NlpParameter, ...]:
        """The global scalars the model adds to the NLP (default none)."""
        return ()


#: The registered propulsion models, by name (the first is the default).
PROPULSION_MODELS = Registry("propulsion", Propulsion, "E_p",
                             "propulsion energy model of the UAV")


def register(cls: type, *, replace: bool = False) -> type:
    """Register a propulsion model class (a class decorator too; :meth:`Registry.register`)."""
    return PROPULSION_MODELS.register(cls, replace=replace)


def unregister(name: str) -> type:
    """Remove the propulsion model ``name`` (not the default); returns its class."""
    return PROPULSION_MODELS.unregister(name)


@register
@dataclass(frozen=True)
class QuadraticPropulsion(Propulsion):
    """The paper's (12): E_p = tau d^2 / t^2 per flight, no hover energy (no parameters of its
    own; tau is the scenario's)."""

    name = "quadratic"
    summary = "(12) with τ"
    uses = ("tau",)
    capabilities = frozenset({QUADRATIC_FLIGHT})

    def flight_energy(self, scenario: Any, length: np.ndarray,
                      duration: float | np.ndarray) -> np.ndarray:
        return scenario.tau * length ** 2 / duration**2

    def hover_power(self, scenario: Any) -> float:
        return 0.0

    @classmethod
    def casadi_flight_energy(cls, step2: Any, duration: Any, par: dict) -> Any:
        if duration.numel() == 1:
            return par["tau"] * ca.sum2(step2) / duration ** 2  # (12)
        return par["tau"] * ca.sum2(step2 / duration ** 2)

    @classmethod
    def flight_curvature(cls, weight: Any, par: dict) -> Any:
        return weight * par["tau"] / par["t_move"] ** 2  # Hess (12) = 2 tau / t^2 I


def _rotary_row(key: str, unit: str, symbol: str, role: str, default: float, low: float,
                high: float) -> FieldSpec:
    return FieldSpec(f"propulsion.{key}", "propulsion", "scalar", unit, symbol,
                     f"{role} (rotary-wing)", default, low=low, high=high)


@register
@dataclass(frozen=True)
class RotaryWingPropulsion(Propulsion):
    """Zeng, Xu and Zhang's rotary-wing power (module docstring).

    The NLP's Hessian of a flight's energy in its step d: 2 E'(s) I + 4 E''(s) d d^T in
    s = ||d||^2 for the smooth terms (blade profile, induced), by CasADi's AD of one flight;
    the parasite term c3 ||d||^3 / t^2 is not twice differentiable in s at d = 0, so its
    Hessian is written directly: 3 c3 / t^2 (||d|| I + d d^T / ||d||), 0 at d = 0 (continuous
    there). Both are tested against CasADi's AD of the whole NLP at d != 0.

    Attributes
    ----------
    P0 : float
        Blade profile power in hover, W (``propulsion.P0``; ranges in the field table).
    Pi : float
        Induced power in hover, W.
    U_tip : float
        Rotor blade tip speed, m/s.
    v0 : float
        Mean rotor induced velocity in hover, m/s.
    d0 : float
        Fuselage drag ratio (dimensionless).
    rho : float
        Air density, kg/m^3.
    s : float
        Rotor solidity (dimensionless).
    A : float
        Rotor disc area, m^2.
    """

    name = "rotary-wing"
    summary = "Zeng, Xu, Zhang (2019), eq. (12)"
    #: From a palm-sized drone to a heavy helicopter, with P(V) and its first two derivatives
    #: finite for every V <= 1e3 m/s (docs/formulation.md, section 1.2); the defaults are
    #: Zeng et al.'s Table I.
    fields = (
        _rotary_row("P0", "W", "P_0", "blade profile power in hover", 79.86, 0.0, 1e6),
        _rotary_row("Pi", "W", "P_i", "induced power in hover", 88.63, 0.0, 1e6),
        _rotary_row("U_tip", "m/s", "U_tip", "rotor blade tip speed", 120.0, 1.0, 1e3),
        _rotary_row("v0", "m/s", "v_0", "mean rotor induced velocity in hover", 4.03, 0.1,
                    1e2),
        _rotary_row("d0", "", "d_0", "fuselage drag ratio", 0.6, 0.0, 1e2),
        _rotary_row("rho", "kg/m^3", "ρ", "air density", 1.225, 1e-3, 1e2),
        _rotary_row("s", "", "s", "rotor solidity", 0.05, 1e-3, 1.0),
        _rotary_row("A", "m^2", "A", "rotor disc area", 0.503, 1e-4, 1e3),
    )

    P0: float | None = None
    Pi: float | None = None
    U_tip: float | None = None
    v0: float | None = None
    d0: float | None = None
    rho: float | None = None
    s: float | None = None
    A: float | None = None

    def power(self, speed: np.ndarray) -> np.ndarray:
        """P(V), W, at speeds V >= 0 (m/s): the induced term computed as
        Pi / sqrt(sqrt(1 + x^2) + x), x = V^2 / (2 v0^2) (the same number as
        Pi (sqrt(1 + x^2) - x)^(1/2), without its cancellation at high speed)."""
        V = np.asarray(speed, float)
        return (self.P0 * (1.0 + 3.0 * V**2 / self.U_tip**2) + self.induced_power(V)
                + 0.5 * self.d0 * self.rho * self.s * self.A * V**3)

    def induced_power(self, speed: np.ndarray) -> np.ndarray:
        """The induced term of P(V), W, at speeds V >= 0 (m/s): Pi / sqrt(sqrt(1 + x^2) + x),
        x = V^2 / (2 v0^2); decreasing in V (the battery bound splits P(V) at it,
        :func:`casadi_uav.bounds.certified_energy_lower`)."""
        x = np.asarray(speed, float) ** 2 / (2.0 * self.v0**2)
        return self.Pi / np.sqrt(np.sqrt(1.0 + x**2) + x)

    def flight_energy(self, scenario: Any, length: np.ndarray,
                      duration: float | np.ndarray) -> np.ndarray:
        return self.power(length / duration) * duration

    def hover_power(self, scenario: Any) -> float:
        return float(self.power(0.0))

    @staticmethod
    def _smooth_energy(step2: Any, t: Any, par: dict) -> Any:
        """Blade-profile and induced energy of a flight with ||d||^2 = step2 in time t, J."""
        V2 = step2 / t**2
        x = V2 / (2.0 * par["prop_v0"] ** 2)
        blade = par["prop_P0"] * (1.0 + 3.0 * V2 / par["prop_U_tip"] ** 2)
        induced = par["prop_Pi"] / ca.sqrt(ca.sqrt(1.0 + x**2) + x)
        return t * (blade + induced)

    @classmethod
    def casadi_flight_energy(cls, step2: Any, duration: Any, par: dict) -> Any:
        t = duration
        parasite = par["prop_c3"] * step2**1.5 / t**2  # c3 V^3 t = c3 ||d||^3 / t^2
        return ca.sum2(cls._smooth_energy(step2, t, par) + parasite)

    @classmethod
    def casadi_flight_hessian(cls, d: ca.SX, duration: Any, par: dict) -> ca.SX:
        step2 = ca.sumsqr(d)
        t = duration
        H = ca.hessian(cls._smooth_energy(step2, t, par), d)[0]
        norm = ca.sqrt(step2)
        outer = ca.if_else(step2 > 0, d @ d.T / norm, ca.SX.zeros(2, 2))
        return H + 3.0 * par["prop_c3"] / t**2 * (norm * ca.SX.eye(2) + outer)

    @classmethod
    def nlp_parameters(cls) -> tuple[NlpParameter, ...]:
        """P0 and Pi (W), U_tip and v0 (m/s) and the parasite coefficient c3 = d0 rho s A / 2
        (W s^3/m^3)."""
        return (
            NlpParameter("prop_P0", "blade profile power in hover P0, W",
                         lambda p, u: float(p.P0)),
            NlpParameter("prop_Pi", "induced power in hover Pi, W", lambda p, u: float(p.Pi)),
            NlpParameter("prop_U_tip", "rotor blade tip speed U_tip, m/s",
                         lambda p, u: float(p.U_tip)),
            NlpParameter("prop_v0", "mean rotor induced velocity v0, m/s",
                         lambda p, u: float(p.v0)),
            NlpParameter("prop_c3", "parasite coefficient d0 rho s A / 2, W s^3/m^3",
                         lambda p, u: 0.5 * p.d0 * p.rho * p.s * p.A),
        )


#: Parameters of the rotary-wing UAV of Zeng, Xu and Zhang (IEEE TWC 2019), Table I (units in
#: the field table): every default of :class:`RotaryWingPropulsion`.
ZENG_ROTARY_WING: dict[str, Any] = {
    "model": RotaryWingPropulsion.name,
    **{s.key: s.default for s in RotaryWingPropulsion.fields}}
