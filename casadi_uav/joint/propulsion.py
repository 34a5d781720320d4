"""Propulsion models in the joint NLP: the flight energy of the N + 1 flights and its exact
derivatives (docs/formulation.md, sections 2.5 and 7.4).

* ``"quadratic"`` -- the paper's (12): E = tau ||d||^2 / t^2 per flight (d = q[n+1] - q[n]);
* ``"rotary-wing"`` -- Zeng, Xu, Zhang (IEEE TWC 2019): E = t P(||d|| / t) with
  P(V) = P0 (1 + 3 V^2 / U_tip^2) + Pi / sqrt(sqrt(1 + x^2) + x) + c3 V^3,
  x = V^2 / (2 v0^2), c3 = d0 rho s A / 2, the same formula as
  :func:`casadi_uav.model.rotary_wing_power`.

The hover energy P(0) T of the rotary-wing model is a constant of the scenario: it is not part
of the NLP's objective (the evaluator adds it). The Hessian of a flight's energy in d is
2 E'(s) I + 4 E''(s) d d^T in s = ||d||^2 for the smooth terms (blade profile, induced), by
CasADi's AD of one flight; the parasite term c3 ||d||^3 / t^2 is not twice differentiable in s
at d = 0, so its Hessian is written directly: 3 c3 / t^2 (||d|| I + d d^T / ||d||), 0 at
d = 0 (continuous there). Both are tested against CasADi's AD of the whole NLP at d != 0.
"""

from __future__ import annotations

import casadi as ca

from ..scenario import Scenario
from .parameters import Parameter

__all__ = ["propulsion_parameters", "flight_energy", "flight_hessian", "MODELS"]

#: Propulsion models the NLP is built for.
MODELS = ("quadratic", "rotary-wing")


def propulsion_parameters(model: str) -> list[Parameter]:
    """Global parameter entries of a propulsion model (none for the quadratic one, which uses
    ``tau``)."""
    if model == "quadratic":
        return []
    if model != "rotary-wing":
        raise ValueError(f"unknown propulsion model {model!r}; use one of {MODELS}")

    def read(name: str):
        def value(s: Scenario, **c) -> list[float]:
            _check(s, model)
            return [float(getattr(s.propulsion, name))]
        return value

    def parasite(s: Scenario, **c) -> list[float]:
        p = _check(s, model)
        return [0.5 * p.d0 * p.rho * p.s * p.A]

    return [
        Parameter("prop_P0", 1, "global", "blade profile power in hover P0, W", read("P0")),
        Parameter("prop_Pi", 1, "global", "induced power in hover Pi, W", read("Pi")),
        Parameter("prop_U_tip", 1, "global", "rotor blade tip speed U_tip, m/s",
                  read("U_tip")),
        Parameter("prop_v0", 1, "global", "mean rotor induced velocity v0, m/s", read("v0")),
        Parameter("prop_c3", 1, "global", "parasite coefficient d0 rho s A / 2, W s^3/m^3",
                  parasite),
    ]


def _check(scenario: Scenario, model: str):
    if scenario.propulsion.model != model:
        raise ValueError(f"the scenario's propulsion is {scenario.propulsion.model!r} but the "
                         f"solver was built for {model!r}")
    return scenario.propulsion


def _smooth_energy(step2, t, sym):
    """Blade-profile and induced energy of a flight with ||d||^2 = step2 in time t, J."""
    V2 = step2 / t**2
    x = V2 / (2.0 * sym["prop_v0"] ** 2)
    blade = sym["prop_P0"] * (1.0 + 3.0 * V2 / sym["prop_U_tip"] ** 2)
    induced = sym["prop_Pi"] / ca.sqrt(ca.sqrt(1.0 + x**2) + x)
    return t * (blade + induced)


def flight_energy(model: str, step: ca.MX, sym: dict) -> ca.MX:
    """Energy of the N + 1 flights, J, from their steps d (2 x (N + 1), m)."""
    step2 = ca.sum1(step**2)  # ||q[n+1] - q[n]||^2 of the N + 1 flights
    if model == "quadratic":
        return sym["tau"] * ca.sum2(step2) / sym["t_move"] ** 2  # (12)
    t = sym["t_move"]
    parasite = sym["prop_c3"] * step2**1.5 / t**2  # c3 V^3 t = c3 ||d||^3 / t^2
    return ca.sum2(_smooth_energy(step2, t, sym) + parasite)


def flight_hessian(model: str, table) -> ca.Function:
    """The Function (d (2,), glob) -> (h_xx, h_xy, h_yy): Hessian in d of one flight's
    energy (module docstring); ``glob`` the global parameters of ``table``."""
    d = ca.SX.sym("d", 2)
    glob = ca.SX.sym("glob", table.rows("global"))
    sym = table.split("global", glob)
    step2 = ca.sumsqr(d)
    t = sym["t_move"]
    if model == "quadratic":
        c = 2.0 * sym["tau"] / t**2
        H = c * ca.SX.eye(2)
    else:
        H = ca.hessian(_smooth_energy(step2, t, sym), d)[0]
        norm = ca.sqrt(step2)
        outer = ca.if_else(step2 > 0, d @ d.T / norm, ca.SX.zeros(2, 2))
        H = H + 3.0 * sym["prop_c3"] / t**2 * (norm * ca.SX.eye(2) + outer)
    return ca.Function("flight_hessian", [d, glob], [H[0, 0], H[0, 1], H[1, 1]],
                       ["d", "glob"], ["h_xx", "h_xy", "h_yy"])

