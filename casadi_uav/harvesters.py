"""Harvester models: the received RF power p_in of a device -> its harvested power Phi(p_in).

:class:`Harvester` is the base of every harvester model (:mod:`casadi_uav.plugins`), and
:data:`HARVESTER_MODELS` their registry (:func:`register`, :func:`unregister`). Two models:

* :class:`LinearHarvester` (``"linear"``) -- the paper's (11): Phi(p_in) = eta p_in, eta the
  scenario's efficiency;
* :class:`LogisticHarvester` (``"logistic"``) -- Boshkovska et al.'s saturating model
  (docs/formulation.md, section 7.2): Phi(p_in) = p_sat (sigma(a (p_in - b)) - Omega) /
  (1 - Omega), sigma the logistic function, Omega = sigma(-a b), so Phi(0) = 0 and Phi < p_sat.

A model is used in four places, each through a method of its class: the evaluator
(:meth:`Harvester.harvest`, :meth:`Harvester.harvested`), the joint NLP
(:meth:`Harvester.casadi_harvest`, :meth:`Harvester.nlp_parameters`,
:meth:`Harvester.typical_efficiency`), the starts of the joint NLP
(:meth:`Harvester.start_power_scale`, :meth:`Harvester.start_received_power`) and the
certified bounds (:meth:`Harvester.harvest_cap`, :meth:`Harvester.saturation_power`,
:meth:`Harvester.balance_efficiency`).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .fields import FieldSpec
from .plugins import LINEAR_HARVEST, NlpParameter, PluginModel, Registry

__all__ = ["Harvester", "LinearHarvester", "LogisticHarvester", "HARVESTER_MODELS",
           "register", "unregister", "logistic", "BOSHKOVSKA_LOGISTIC", "START_NOISE_POWER"]

#: Noise power for which the joint NLP's default start (0.01 W beams and powers) was chosen, W
#: (the scenario default; :meth:`LinearHarvester.start_power_scale`, docs/formulation.md,
#: section 2.7).
START_NOISE_POWER = 0.01


def logistic(z: np.ndarray) -> np.ndarray:
    """The logistic function 1 / (1 + exp(-z)), written as (1 + tanh(z / 2)) / 2 (no overflow).

    Parameters
    ----------
    z : array_like

    Returns
    -------
    numpy.ndarray
    """
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, float)))


class Harvester(PluginModel, abc.ABC):
    """Base of the harvester models (module docstring): the harvester of every device.

    Powers in W. In the joint NLP (:meth:`casadi_harvest`) the received power is in the NLP's
    beam units and the harvest in its power units (docs/formulation.md, section 2.6); the
    model's :meth:`nlp_parameters` carry its parameters in those units.
    """

    group = "harvester"

    @classmethod
    def from_value(cls, value: Any) -> Harvester:
        """A harvester model from a model, a dict ``{"model": ..., <parameters>}`` or None (the
        default model; :meth:`casadi_uav.plugins.Registry.from_value`)."""
        return HARVESTER_MODELS.from_value(value)

    # ------------------------------------------------------------- NumPy (the evaluator)
    @abc.abstractmethod
    def harvest(self, p_in: np.ndarray, eta: float) -> np.ndarray:
        """Harvested power Phi(p_in), W: 0 at p_in = 0 and increasing.

        Parameters
        ----------
        p_in : array_like
            Received RF power, W.
        eta : float
            The scenario's efficiency of (11) (dimensionless; read by the models that use it).
        """

    def harvested(self, r: np.ndarray, quad: np.ndarray, eta: float) -> np.ndarray:
        """Phi(r quad), W: the harvest of the path gain r (1/m^2) times the received power
        before path loss quad (W), eq. (11) (:func:`casadi_uav.model.harvested_power`)."""
        return self.harvest(r * quad, eta)

    def harvest_gain(self, r: np.ndarray, w: np.ndarray, w_old: np.ndarray,
                     eta: float) -> np.ndarray:
        """Phi(r w) - Phi(r w_old), W: the extra harvest of a new beam (re-seeding)."""
        return self.harvested(r, w, eta) - self.harvested(r, w_old, eta)

    # ------------------------------------------------------------- CasADi (the joint NLP)
    @classmethod
    @abc.abstractmethod
    def casadi_harvest(cls, r: Any, w: Any, par: dict) -> Any:
        """Phi(r w) in CasADi, in the NLP's power units, from the path gain r and the received
        power before path loss w (beam units); ``par`` holds the NLP's parameters (the
        scenario's, e.g. ``eta`` in power per beam unit, and :meth:`nlp_parameters`)."""

    @classmethod
    def nlp_parameters(cls) -> tuple[NlpParameter, ...]:
        """The global scalars the model adds to the NLP (default none)."""
        return ()

    @abc.abstractmethod
    def typical_efficiency(self, eta: float) -> float:
        """Harvested per received power at the powers of a typical optimum, dimensionless:
        sets the NLP's beam unit (:func:`casadi_uav.joint.parameters.nlp_scales`)."""

    # ------------------------------------------------------------- starts
    def start_power_scale(self, scenario: Any) -> float:
        """Factor on the powers of a start of the joint NLP (default 1; dimensionless)."""
        return 1.0

    def start_received_power(self) -> float | None:
        """A received power, W, at which a last start of the joint NLP puts the median
        device when the default start failed (None: no such start)."""
        return None

    # ------------------------------------------------------------- certified bounds
    def harvest_cap(self, dt: float, r_up: np.ndarray, lam: np.ndarray, trace_cap: float,
                    eta: float) -> np.ndarray:
        """The most a device harvests in a slot at any accepted point, J (docs/formulation.md,
        section 5, step 3): dt Phi(r_up lam trace_cap), Phi increasing.

        Parameters
        ----------
        dt : float
            Slot time, s.
        r_up : ndarray, shape (N, K)
            Path gain bound, 1/m^2.
        lam : ndarray, shape (N, K)
            lambda_max(G_k[n]) (>= 0).
        trace_cap : float
            Largest trace X at an accepted point, W.
        eta : float
        """
        return dt * self.harvest(r_up * lam * trace_cap, eta)

    def saturation_power(self) -> float | None:
        """The supremum of Phi, W (None: unbounded): the harvest per second without a power
        limit."""
        return None

    def balance_efficiency(self, eta: float) -> float | None:
        """c such that Phi(p) = c p (then one beam's harvest of every device together is at
        most c lambda_max(sum_k r_k G_k) trace X: the energy balance of section 5.1, step 6);
        None: the balance does not apply."""
        return None


#: The registered harvester models, by name (the first is the default).
HARVESTER_MODELS = Registry("harvester", Harvester, "Φ", "harvest model of the devices (7.2)")


def register(cls: type, *, replace: bool = False) -> type:
    """Register a harvester model class (a class decorator too; :meth:`Registry.register`)."""
    return HARVESTER_MODELS.register(cls, replace=replace)


def unregister(name: str) -> type:
    """Remove the harvester model ``name`` (not the default); returns its class."""
    return HARVESTER_MODELS.unregister(name)


@register
@dataclass(frozen=True)
class LinearHarvester(Harvester):
    """The paper's (11): Phi(p_in) = eta p_in (no parameters of its own; eta is the
    scenario's)."""

    name = "linear"
    summary = "η p_in (11)"
    uses = ("eta",)
    capabilities = frozenset({LINEAR_HARVEST})

    def harvest(self, p_in: np.ndarray, eta: float) -> np.ndarray:
        return eta * np.asarray(p_in, float)

    def harvested(self, r: np.ndarray, quad: np.ndarray, eta: float) -> np.ndarray:
        return eta * r * quad  # the paper's (11), in this exact order of operations

    def harvest_gain(self, r: np.ndarray, w: np.ndarray, w_old: np.ndarray,
                     eta: float) -> np.ndarray:
        return eta * r * (w - w_old)

    @classmethod
    def casadi_harvest(cls, r: Any, w: Any, par: dict) -> Any:
        return par["eta"] * r * w  # P_hp (11), power units

    def typical_efficiency(self, eta: float) -> float:
        return eta

    def start_power_scale(self, scenario: Any) -> float:
        """min(1, sigma^2 / :data:`START_NOISE_POWER`): (14a)-(14c) are invariant under
        scaling sigma^2, P and X by one factor (SINR (9) is a ratio of powers, harvest and
        upload energy in (14b) are both linear in power), so the scaled start is the image of
        the default start in the scenario at the default noise power (docs/formulation.md,
        section 2.7, "Default start")."""
        return min(1.0, float(scenario.sigma2) / START_NOISE_POWER)

    def harvest_cap(self, dt: float, r_up: np.ndarray, lam: np.ndarray, trace_cap: float,
                    eta: float) -> np.ndarray:
        return dt * eta * r_up * lam * trace_cap

    def balance_efficiency(self, eta: float) -> float | None:
        return eta


@register
@dataclass(frozen=True)
class LogisticHarvester(Harvester):
    """Boshkovska et al.'s saturating model (module docstring; docs/formulation.md, section
    7.2); ``eta`` is not used.

    Attributes
    ----------
    a : float
        Steepness, 1/W (``harvester.a``).
    b : float
        Turning point, W (``harvester.b``).
    p_sat : float
        Saturation power, W (``harvester.p_sat``).
    """

    name = "logistic"
    summary = "saturating, Boshkovska et al. (7.2)"
    #: Boshkovska et al. measured a = 150 /W, b = 0.014 W, p_sat = 0.024 W; the ranges admit
    #: 1e-3..1e3 /W, 1 nW..1 kW and keep the logistic's second derivative a^2 p_sat finite
    #: (a = 1e300 made the NLP's Hessian infinite).
    fields = (
        FieldSpec("harvester.a", "harvester", "scalar", "1/W", "a",
                  "steepness (logistic model)", default_text="– (Boshkovska: 150)", low=1e-3,
                  high=1e3, required=True),
        FieldSpec("harvester.b", "harvester", "scalar", "W", "b",
                  "turning point (logistic model)", default_text="– (Boshkovska: 0.014)",
                  low=1e-9, high=1e3, required=True),
        FieldSpec("harvester.p_sat", "harvester", "scalar", "W", "p_sat",
                  "saturation power (logistic model)", default_text="– (Boshkovska: 0.024)",
                  low=1e-9, high=1e3, required=True),
    )

    a: float | None = None
    b: float | None = None
    p_sat: float | None = None

    def harvest(self, p_in: np.ndarray, eta: float) -> np.ndarray:
        p_in = np.asarray(p_in, float)
        omega = logistic(-self.a * self.b)
        return self.p_sat * (logistic(self.a * (p_in - self.b)) - omega) / (1.0 - omega)

    @classmethod
    def casadi_harvest(cls, r: Any, w: Any, par: dict) -> Any:
        p_in = r * w
        sigma = 0.5 * (1.0 + ca.tanh(0.5 * par["harvest_a"] * (p_in - par["harvest_b"])))
        omega = par["harvest_omega"]
        return par["harvest_p_sat"] * (sigma - omega) / (1.0 - omega)

    @classmethod
    def nlp_parameters(cls) -> tuple[NlpParameter, ...]:
        """a (1/beam unit), b (beam units), p_sat (power units) and Omega = logistic(-a b)
        (dimensionless, computed in NumPy exactly as the evaluator)."""
        return (
            NlpParameter("harvest_a", "logistic steepness a, 1/beam unit",
                         lambda h, u: h.a * u.beam),
            NlpParameter("harvest_b", "logistic turning point b, beam units",
                         lambda h, u: h.b / u.beam),
            NlpParameter("harvest_p_sat", "saturation power p_sat, power units",
                         lambda h, u: h.p_sat / u.power),
            NlpParameter("harvest_omega", "Omega = logistic(-a b)",
                         lambda h, u: float(logistic(-h.a * h.b))),
        )

    def typical_efficiency(self, eta: float) -> float:
        """The larger of its slope Phi'(0) and its secant Phi(b) / b."""
        slope = self.p_sat * self.a * float(logistic(-self.a * self.b))
        secant = float(self.harvest(self.b, eta)) / self.b
        return max(slope, secant)

    def start_received_power(self) -> float | None:
        """Its turning point b: where Phi is steep (large a b) the default small beam sits on
        its flat foot, and IPOPT sees no gradient to harvest (docs/formulation.md, section
        7.2)."""
        return self.b

    def saturation_power(self) -> float | None:
        return self.p_sat


#: Parameters of the logistic harvester measured by Boshkovska et al. (a in 1/W, b and p_sat
#: in W).
BOSHKOVSKA_LOGISTIC = {"model": "logistic", "a": 150.0, "b": 0.014, "p_sat": 0.024}
