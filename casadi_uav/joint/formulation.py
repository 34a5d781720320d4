"""Problem (14) of the paper, one hover slot at a time: one formulation for every duplex design.

A slot n is split into a WPT-only part a_w, a simultaneous part a_s (charging and uploads at
once, with self-interference: the paper's full duplex) and an upload-only part a_u (the UAV
silent), a_w + a_s + a_u = 1; a design (:data:`casadi_uav.model.DESIGNS`) declares which parts
it uses. One beam X[n] and one power P_k[n] serve every part (docs/formulation.md, sections
2.3 and 7.1), with the lifted scalars y_k = trace(D_k X) / c_k (interference-to-noise ratio of
(9), only for designs with a simultaneous part) and w_k = trace(G_k X) (received RF power
before path loss, (11)):

* path gain (1):          r_k = 1 / (L^2 + ||q - q_k||^2);
* (14a), summed:          sum_n (T/N) B [a_s log2(1 + P_k r_k g_k / (c_k (1 + y_k)))
                          + a_u log2(1 + P_k r_k g_k / c_k)] / R_k >= 1;
* lifting:                y_k - trace(D_k X) / c_k = 0,  w_k - trace(G_k X) = 0;
* (14b), a state:         E_k[n] = E_k[n-1] + (T/N)((a_w + a_s) Phi(r_k w_k) - (a_s + a_u) P_k)
                          >= 0, E_k[0] = E0_k (0 in the paper);
* (14d), P_max:           (1 + kappa) trace X / P_max <= 1 (13);
* objective (14):         (T/N)(a_w + a_s)(1 + kappa) trace X per slot (13), plus the
  propulsion (12) and the speed rows (14c)-(14d) shared by every formulation
  (:mod:`casadi_uav.joint.structure`);
* a design with several parts: the fractions are variables in [0, 1] summing to 1 (half
  duplex: one variable alpha = a_w, a_u = 1 - alpha; the hybrid: three and the row
  a_w + a_s + a_u = 1); a design with one part has it fixed at 1, and the expressions of the
  others vanish (the full-duplex NLP is the paper's, term for term).

Two forms of the half-duplex slot (docs/formulation.md, section 7.1): with a harvester linear
in the received power (capability ``LINEAR_HARVEST``, :mod:`casadi_uav.plugins`) the products
e_k = (1 - alpha) P_k and X~ = alpha X (the fixed-trajectory problem is then convex);
otherwise, and for the other designs, the direct variables above.

The harvest Phi and the flight energy are the CasADi forms of the scenario's models
(:meth:`casadi_uav.harvesters.Harvester.casadi_harvest`,
:meth:`casadi_uav.propulsions.Propulsion.casadi_flight_energy`), with their NLP parameters.
Every scenario number is an NLP parameter (:meth:`SlotModel.parameters`). Deviations from the
paper's print (harvested power read as eta r h^T W conj(h); (14b) as a state) are stated once
in docs/formulation.md, section 6.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..channel import channel_coefficients
from ..harvesters import START_NOISE_POWER
from ..model import Design, as_design
from ..model import path_gain as model_path_gain
from ..plugins import LINEAR_HARVEST
from ..scenario import Scenario
from .factor import covariance, default_factor, factor_of, factor_positions
from .forms import choose_forms
from .key import NlpKey
from .parameters import (
    NlpScales,
    Parameter,
    ParameterTable,
    cached_coefficients,
    cached_scales,
    nlp_scales,
)
from .structure import Block, Output, State

__all__ = ["SlotModel", "START_TRACE_X", "START_POWER", "START_NOISE_POWER",
           "start_power_scale", "start_scales", "Y_LOWER", "scenario_parameters",
           "model_parameters", "path_gain", "PART_EPS", "IDLE_WPT_POWER"]

#: Trace of each X[n] in the default start, W (V = 0 is degenerate: start full rank;
#: measured best of several values, docs/performance.md, "Default start").
START_TRACE_X = 0.01
#: Device power of the default start, W.
START_POWER = 0.01
# START_NOISE_POWER (casadi_uav.harvesters): the noise power for which START_TRACE_X and
# START_POWER were chosen, W (the scenario default). At a smaller sigma^2 the optimal powers
# are smaller in proportion, and the start scales with it (:func:`start_power_scale`;
# docs/formulation.md, section 2.7).
#: Lower bound of the lifted interference ratio y (> -1 keeps log(1 + SINR) defined; y >= 0 at
#: any consistent point, so the bound is never active).
Y_LOWER = -0.5
#: A part of a slot shorter than PART_EPS (fraction) carries no decision: P or X is 0 there.
PART_EPS = 1e-12
#: Floor of the part lengths inside the perspectives of the product form (no 0 / 0 at the
#: bounds), 2^-332 (about 1.1e-100): a power of two, and large enough that the derivatives
#: at the floor stay finite (gain / floor and gain e / floor^2 with gain up to ~1e8 / W at
#: the realistic preset; the earlier 1e-300 overflowed there: "NaN detected" in jac_g).
#: Above the floor (every part longer than ~1e-100 of a slot) the expressions are unchanged.
PART_FLOOR = 2.0 ** -332
#: Floor of the arguments of the rate logarithms, the smallest normal double (2.2e-308):
#: log(1 + SINR) unchanged (value and derivatives) at every argument above it, and a finite
#: value (-708) with a zero gradient at a trial point where the argument is not a positive
#: number (CasADi's fmax maps NaN to the floor). Measured at the realistic preset: IPOPT's
#: trial points gave "NaN detected" in g (a bits row) before; none with the floor, and the
#: reference energies are unchanged.
LOG_ARGUMENT_FLOOR = 2.0 ** -1022
#: Slot-average WPT power below which a slot has no beam, W: X is reported as 0 there (this
#: drops at most 1e-12 W of harvest).
IDLE_WPT_POWER = 1e-12


def model_parameters(model: type) -> list[Parameter]:
    """The NLP parameter entries of a harvester or propulsion model class (its
    :meth:`nlp_parameters`: global scalars from the scenario's model instance and the NLP's
    units, :mod:`casadi_uav.plugins`)."""
    group = model.group

    def entry(p):
        return Parameter(p.name, 1, "global", p.unit, lambda s, **c: [
            p.value(getattr(s, group), cached_scales(s, c["cache"]))])

    return [entry(p) for p in model.nlp_parameters()]


def path_gain(q, par: dict, K: int):
    """Path gain (1) of one slot in CasADi, r_k = 1 / (L^2 + ||q - q_k||^2), shape (K,), 1/m^2
    (the same formula as :func:`casadi_uav.model.path_gain`); ``q`` (2,) the hover point,
    ``par`` the slot's parameters (``devices``, ``L2``)."""
    devices = ca.reshape(par["devices"], 2, K)
    diff = ca.repmat(q, 1, K) - devices
    return 1.0 / (par["L2"] + ca.sum1(diff**2).T)


def start_power_scale(scenario: Scenario) -> float:
    """Factor on the powers of a start (default start, jitter), dimensionless in (0, 1]: the
    start hint of the scenario's harvester model
    (:meth:`~casadi_uav.harvesters.Harvester.start_power_scale`): min(1, sigma^2 / 0.01 W)
    for the linear harvester, whose problem is invariant under scaling sigma^2, P and X by
    one factor (a start at 0.01 W far above the optimal powers can use IPOPT's whole
    iteration cap; docs/formulation.md, section 2.7, "Default start"); 1 for the logistic
    one, which saturates at absolute powers.

    Parameters
    ----------
    scenario : Scenario
        Its noise power sigma^2 (W) and harvester are used.

    Returns
    -------
    float
    """
    return scenario.harvester.start_power_scale(scenario)


def start_scales(scenario: Scenario, scales: NlpScales | None = None) -> tuple[float, float]:
    """Factors on the device power and on the beam of a start (the default start's
    START_POWER and START_TRACE_X, the jitters), dimensionless: the NLP's units where it is
    scaled (:class:`NlpScales`), else :func:`start_power_scale`."""
    u = nlp_scales(scenario) if scales is None else scales
    hint = start_power_scale(scenario)  # the harvester's start hint, used where u is 1
    return (u.power if u.power != 1.0 else hint, u.beam if u.beam != 1.0 else hint)


def scenario_parameters(K: int, M: int, N: int, fixed: bool,
                        forms: list[Parameter]) -> list[Parameter]:
    """The parameter entries every design shares, with the slot's quadratic forms.

    Parameters
    ----------
    K, M, N : int
        Devices, antennas, slots.
    fixed : bool
        Fixed-trajectory mode: the trajectory is the slot parameter ``q_fixed`` (m).
    forms : list of Parameter
        The entries of the quadratic forms (:mod:`casadi_uav.joint.forms`), the first slot
        entries.

    Returns
    -------
    list of Parameter
        The last entry is ``E0``, the energy each device holds before the first slot (J;
        context ``initial_energy``, default 0).
    """

    def scalar(name: str, unit: str, read) -> Parameter:
        return Parameter(name, 1, "global", unit, lambda s, **c: [read(s)])

    entries = [
        *forms,
        Parameter("gain_over_noise", K, "slot", "g_k / c_k of (9), per power unit",
                  lambda s, **c: (cached_coefficients(s, c["cache"]).gain
                                  / cached_coefficients(s, c["cache"]).noise).T
                  * cached_scales(s, c["cache"]).power),
    ]
    if fixed:
        entries.append(Parameter("q_fixed", 2, "slot", "fixed hover points q[n], m",
                                 lambda s, **c: np.asarray(c["q_fixed"], float).T))
    entries += [
        Parameter("devices", 2 * K, "global", "device positions q_k (x, y per device), m",
                  lambda s, **c: s.devices.T.reshape(-1, order="F")),
        Parameter("R", K, "global", "demands R_k, bit", lambda s, **c: s.R),
        scalar("dt", "slot time T / N, s", lambda s: s.slot_time),
        scalar("B", "bandwidth, Hz", lambda s: s.B),
        scalar("L2", "altitude squared L^2, m^2", lambda s: s.L**2),
        Parameter("eta", 1, "global", "harvesting efficiency (11), power per beam unit",
                  lambda s, **c: [s.eta * cached_scales(s, c["cache"]).beam
                                  / cached_scales(s, c["cache"]).power]),
        scalar("kappa", "transmit distortion (4)", lambda s: s.kappa),
        scalar("tau", "propulsion coefficient (12), J s^2/m^2", lambda s: s.tau),
        scalar("t_move", "moving time t, s", lambda s: s.t_move),
        scalar("v_max", "speed limit V_max (14d), m/s", lambda s: s.v_max),
        Parameter("p_max", 1, "global", "WPT power limit P_max (14d), beam units",
                  lambda s, **c: [s.p_max / cached_scales(s, c["cache"]).beam]),
        Parameter("wpt_scale", 1, "global", "J per unit of dt (1 + kappa) trace X (the beam "
                  "unit, W)", lambda s, **c: [cached_scales(s, c["cache"]).beam]),
        Parameter("q_start", 2, "global", "start q_ui (14c), m", lambda s, **c: s.q_start),
        Parameter("q_end", 2, "global", "end q_uf (14c), m", lambda s, **c: s.q_end),
    ]
    return entries


def initial_energy_parameter(K: int) -> Parameter:
    """The parameter ``E0`` (K): energy stored in each device before the first slot, J."""
    return Parameter("E0", K, "global", "stored energy before the first slot (14b), power "
                     "units x s", lambda s, **c: np.zeros(K) if c.get("initial_energy") is None
                     else np.asarray(c["initial_energy"], float)
                     / cached_scales(s, c["cache"]).power)


def _plus(a, b):
    """a + b, skipping a constant 0 (so a single-part design keeps the constant 1)."""
    if isinstance(a, float) and a == 0.0:
        return b
    if isinstance(b, float) and b == 0.0:
        return a
    return a + b


def _log(argument):
    """log(argument) of a rate, with the argument floored at :data:`LOG_ARGUMENT_FLOOR`
    (the same value and derivatives wherever the argument is above it)."""
    return ca.log(ca.fmax(argument, LOG_ARGUMENT_FLOOR))


def _scaled(fraction, expr):
    """fraction * expr, or expr itself when the fraction is the constant 1 (a design with a
    single part builds exactly the paper's expressions)."""
    return expr if isinstance(fraction, float) and fraction == 1.0 else fraction * expr


class SlotModel:
    """One hover slot of problem (14) for a duplex design (module docstring).

    Parameters
    ----------
    key : NlpKey
        The structure (:class:`~casadi_uav.joint.key.NlpKey`): the design, the harvester model
        of (11) (docs/formulation.md, section 7.2; a solver is built per model, its parameters
        are NLP parameters), the propulsion model of the flights, the sizes K, M, N (of one
        sampled future), the fixed-trajectory mode (q a parameter) and the factor of X[n]
        (:mod:`casadi_uav.joint.factor`; None: by size, rank-1 only where a rank-1 result can
        be certified, :attr:`Design.certifies_rank1`).
    """

    def __init__(self, key: NlpKey) -> None:
        self.key = key
        self.propulsion = key.propulsion
        self.design: Design = key.design
        self.K, self.M, self.N, self.fixed = key.K, key.M, key.N, key.fixed_trajectory
        self.harvester = key.harvester
        d = self.design
        self.certifies_rank1 = d.certifies_rank1
        self.factor = (default_factor(self.N, self.M, certifies_rank1=self.certifies_rank1)
                       if key.factor is None else key.factor)
        self.n_s = int(factor_positions(self.M, self.factor).size)
        K = self.K
        #: The half-duplex product form (linear harvester; module docstring).
        self.products = d.separates_charging and LINEAR_HARVEST in self.harvester.capabilities
        self.interference = d.uses("simultaneous")
        #: The quadratic forms: [D_k / c_k (9) if a simultaneous part, then G_k (11)].
        self.forms = choose_forms(K, self.M, self.N, interference=self.interference)
        self.n_forms = self.forms.n_forms
        inf = math.inf
        blocks: list[Block] = []
        if d.key is not None:  # the design's decision value: alpha, or the three fractions
            blocks.append(Block(d.key, d.value_rows, 0.0, 1.0))
        blocks.append(Block("e" if self.products else "P", K, 0.0))
        blocks.append(Block("S", self.n_s))
        if self.interference:
            blocks.append(Block("y", K, Y_LOWER, decision=False))
        blocks.append(Block("w", K, decision=False))
        self.blocks = blocks
        self.states = [State("E", K, output="energy", lower=0.0, initial="E0")]
        harvest_forms = (K, 2 * K) if self.interference else (0, K)
        outputs = [Output("bits", K, "sum", 1.0, inf)]  # (14a) / R_k
        if self.interference:
            outputs.append(Output("interference", K, "lifting", forms=(0, K)))  # y - tr(D X)/c
        outputs += [
            Output("harvest", K, "lifting", forms=harvest_forms),  # w - tr(G X) (or of X~)
            Output("energy", K, "state"),  # (14b): loss of E per slot
            # products: (1 + kappa) tr X~ / P_max - alpha <= 0; else (1 + kappa) tr X / P_max
            Output("p_max", 1, "slot", -inf, 0.0 if self.products else 1.0,
                   decision_only=True),
        ]
        if d.value_rows > 1:  # three fractions: a_w + a_s + a_u = 1
            outputs.append(Output("fractions", 1, "slot", 1.0, 1.0, decision_only=True))
        self.outputs = outputs

    # ------------------------------------------------------------- parameters
    def parameters(self, columns: int | None = None) -> ParameterTable:
        """The named parameter table of this shape (:mod:`casadi_uav.joint.parameters`), with
        ``columns`` slot columns (default N; the virtual slots of several sampled futures)."""
        K, M, N = self.K, self.M, self.N
        return ParameterTable(scenario_parameters(K, M, N, self.fixed, self.forms.parameters())
                              + model_parameters(self.harvester)
                              + [initial_energy_parameter(K)]
                              + model_parameters(self.propulsion), columns or N)

    # ------------------------------------------------------------- physics
    def _fractions(self, v: dict):
        """(a_w, a_s, a_u) as expressions of the slot variables, or float constants."""
        d = self.design
        return d.part_fractions(None if d.key is None else v[d.key])

    def slot_physics(self, v: dict, quad: ca.SX, par: dict) -> dict:
        """One slot's outputs (module docstring) from its variables ``v``, its quadratic
        forms ``quad`` and its parameters ``par``."""
        if self.products:
            return self._product_physics(v, quad, par)
        K = self.K
        q, P, s, w = v["q"], v["P"], v["S"], v["w"]
        a_w, a_s, a_u = self._fractions(v)
        r = path_gain(q, par, K)  # (1)
        logs = []
        if self.interference:
            y = v["y"]
            sinr = P * r * par["gain_over_noise"] / (1.0 + y)  # SINR (9): denominator c (1 + y)
            logs.append(_scaled(a_s, _log(1.0 + sinr)))
        if self.design.uses("upload"):
            gain = r * par["gain_over_noise"]  # SINR per W of the silent UAV
            logs.append(_scaled(a_u, _log(1.0 + gain * P)))
        rate = (logs[0] if len(logs) == 1 else logs[0] + logs[1]) / math.log(2.0)
        charge = _plus(a_w, a_s)  # the parts with the beam on
        upload = _plus(a_s, a_u)  # the parts with uploads
        phi = self.harvester.casadi_harvest(r, w, par)  # Phi(p_in) (11), power units
        harvested = _scaled(charge, phi)
        spent = _scaled(upload, P)
        trace_x = ca.sumsqr(s)  # trace(V V^H) = ||S||_F^2
        dt = par["dt"]
        if isinstance(charge, float):
            wpt = (1.0 + par["kappa"]) * trace_x  # P_wpt (13), beam units
            objective = par["wpt_scale"] * dt * wpt
            peak = wpt / par["p_max"]
        else:
            objective = par["wpt_scale"] * dt * (1.0 + par["kappa"]) * charge * trace_x
            peak = (1.0 + par["kappa"]) * trace_x / par["p_max"]
        out = {
            "bits": dt * par["B"] * rate / par["R"],
            "harvest": w - quad[K:] if self.interference else w - quad,
            "energy": -dt * (harvested - spent),
            "p_max": peak,
            "objective": objective,
            "diagnostics": {"rate": rate, "harvested": harvested, "trace_x": trace_x},
        }
        if self.interference:
            out["interference"] = v["y"] - quad[:K]
        if self.design.value_rows > 1:
            out["fractions"] = a_w + a_s + a_u
        return out

    def _product_physics(self, v: dict, quad: ca.SX, par: dict) -> dict:
        """The half-duplex slot in the product form (e = (1 - alpha) P, X~ = alpha X)."""
        K = self.K
        q, alpha, s, w, e = v["q"], v[self.design.key], v["S"], v["w"], v["e"]
        r = path_gain(q, par, K)  # (1)
        upload = 1.0 - alpha
        gain = r * par["gain_over_noise"]  # a_k: SINR per W of upload power
        trace_x = ca.sumsqr(s)  # trace X~
        dt = par["dt"]
        floor = ca.fmax(upload, PART_FLOOR)
        rate = floor * _log(1.0 + gain * e / floor) / math.log(2.0)  # perspective
        harvested = self.harvester.casadi_harvest(r, w, par)  # = alpha eta r trace(G X)
        return {
            "bits": dt * par["B"] * rate / par["R"],
            "harvest": w - quad,
            "energy": -dt * (harvested - e),
            "p_max": (1.0 + par["kappa"]) * trace_x / par["p_max"] - alpha,
            "objective": par["wpt_scale"] * dt * (1.0 + par["kappa"]) * trace_x,
            "diagnostics": {"rate": rate, "harvested": harvested, "trace_x": trace_x},
        }

    def objective(self, sym: dict, var: dict) -> ca.MX:
        """WPT energy (T/N)(1 + kappa) sum_n (a_w + a_s) trace X[n] of (13)-(14), J, written
        in the variables (the factor entries S and the fractions)."""
        scale = sym["wpt_scale"] * sym["dt"] * (1.0 + sym["kappa"])
        if self.products or not self.design.free_fractions:
            return scale * ca.sumsqr(var["S"])
        a_w, a_s, _ = self._fractions(var)
        charge = _plus(a_w, a_s)  # the parts with the beam on, (1, N)
        return scale * ca.sum2(charge * ca.sum1(var["S"] ** 2))

    # ------------------------------------------------------------- decisions
    def start_fractions(self, fractions: np.ndarray | None,
                        source: Design | str | None) -> np.ndarray:
        """Slot fractions (N, 3) of a start of this design from a decision of design
        ``source`` (None: the default start; :meth:`Design.start_fractions`)."""
        return self.design.start_fractions(self.N, fractions,
                                           None if source is None else as_design(source))

    def encode(self, scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
               jitter: float = 0.0, fractions: np.ndarray | None = None,
               source: Design | str | None = None, initial_energy: np.ndarray | None = None,
               scales: NlpScales | None = None) -> dict[str, np.ndarray]:
        """Blocks (rows, N) of a decision (q, P, X[, fractions]), with consistent lifted
        values and states, in the NLP's units (:class:`NlpScales`; 2.6).

        Parameters
        ----------
        scenario : Scenario
        q : ndarray, shape (N, 2)
            Hover points, m.
        P : ndarray, shape (N, K)
            Device powers, W (negative entries are clipped to 0).
        X : ndarray of complex, shape (N, M, M)
            Covariances, W.
        jitter : float
            If > 0, slots whose (charging-part) covariance has trace < jitter get a small
            full-rank addition with that trace, W (V = 0 is a degenerate point of X = V V^H).
        fractions : ndarray, shape (N, 3), optional
            Slot fractions of the decision (:func:`casadi_uav.model.slot_fractions`).
        source : Design or str, optional
            Design of the decision (None: a default start); see :meth:`start_fractions`.
        initial_energy : ndarray, shape (K,), optional
            Energy stored before the first slot, J (default 0).
        scales : NlpScales, optional
            The NLP's units (default :func:`nlp_scales` of the scenario).

        Returns
        -------
        dict of str to ndarray
        """
        M = self.M
        u = nlp_scales(scenario) if scales is None else scales
        F = self.start_fractions(fractions, source)
        a_w, a_u = F[:, 0], F[:, 2]  # (the product form's alpha and 1 - alpha)
        q = np.asarray(q, float)
        P = np.maximum(np.asarray(P, float), 0.0)
        Xs = np.array(X, complex)
        if self.products:
            Xs = a_w[:, None, None] * Xs
        if jitter > 0:
            tr = np.real(np.einsum("nii->n", Xs))
            for n in np.flatnonzero(tr < jitter):
                Xs[n] = Xs[n] + (jitter / M) * np.eye(M)
        s = factor_of(Xs / u.beam, self.factor)
        coef = channel_coefficients(scenario)
        w = np.real(np.einsum("nkij,nji->nk", coef.harvest, Xs)).T
        r = model_path_gain(scenario, q)  # (1), (N, K)
        E0 = np.zeros(self.K) if initial_energy is None else np.asarray(initial_energy, float)
        blocks: dict[str, np.ndarray] = {"q": q.T}
        d = self.design
        if self.products:
            e = a_u[:, None] * P  # upload energy per slot time, W
            harvested = scenario.harvester.harvested(r, w.T, scenario.eta)  # (linear)
            E = np.maximum(E0 + np.cumsum(scenario.slot_time * (harvested - e), axis=0), 0.0)
            blocks.update({d.key: a_w[None, :]}, e=e.T / u.power, S=s, w=w / u.beam,
                          E=E.T / u.power)
            return blocks
        phi = scenario.harvester.harvested(r, w.T, scenario.eta)  # Phi (11), W
        if d.free_fractions:
            harvested = d.charge(F)[:, None] * phi
            spent = d.upload(F)[:, None] * P
        else:
            harvested, spent = phi, P
        E = np.maximum(E0 + np.cumsum(scenario.slot_time * (harvested - spent), axis=0), 0.0)
        if d.key is not None:
            blocks[d.key] = np.atleast_2d(d.decision_value(F).T)  # (rows, N)
        blocks.update(P=P.T / u.power, S=s)
        if self.interference:
            blocks["y"] = (np.real(np.einsum("nkij,nji->nk", coef.interference, Xs))
                           / coef.noise).T
        blocks.update(w=w / u.beam, E=E.T / u.power)
        return blocks

    def decode(self, blocks: dict[str, np.ndarray], scenario: Scenario,
               scales: NlpScales | None = None) -> dict[str, np.ndarray]:
        """The physical decision of named primal blocks (in the NLP's units ``scales``,
        default :func:`nlp_scales` of the scenario): P (N, K), W; X (N, M, M), W; and
        ``alpha`` (N,) for the half-duplex design or ``fractions`` (N, 3) for the hybrid
        (module docstring; a slot without a beam reports X = 0)."""
        u = nlp_scales(scenario) if scales is None else scales
        X = covariance(blocks["S"], self.M, self.factor) * u.beam
        if self.products:
            return self._decode_products(blocks, scenario, X, u)
        P = np.maximum(blocks["P"].T, 0.0) * u.power
        if not self.design.free_fractions:
            return {"P": P, "X": X}
        d = self.design
        trace = np.real(np.einsum("nii->n", X))
        value = blocks[d.key]
        F = d.slot_fractions(self.N, np.clip(value[0] if d.value_rows == 1 else value.T, 0.0,
                                             1.0))
        no_beam = d.charge(F) * trace <= IDLE_WPT_POWER
        X = np.where(no_beam[:, None, None], 0.0, X)
        # the design's idle fractions (half duplex: alpha = 0) only where the slot has neither
        # a beam nor uploads: moving alpha while P stays would change the upload energy
        # (1 - alpha) dt P of (14b)
        F = d.report_idle(F, no_beam & (P.sum(axis=1) <= IDLE_WPT_POWER))
        return {"P": P, "X": X, **d.decision_kwargs(F)}

    def _decode_products(self, blocks: dict, scenario: Scenario, Xs: np.ndarray,
                         u: NlpScales) -> dict:
        """P = e / (1 - alpha), X = X~ / alpha (0 where the part has no time); X is scaled
        down where round-off of X~ / alpha would exceed (1 + kappa) trace X <= P_max."""
        alpha = np.clip(blocks[self.design.key][0], 0.0, 1.0)
        trace = np.real(np.einsum("nii->n", Xs))
        idle = trace <= IDLE_WPT_POWER
        alpha = np.where(idle, 0.0, alpha)
        upload = 1.0 - alpha
        e = np.maximum(blocks["e"].T, 0.0) * u.power
        P = np.where(upload[:, None] > PART_EPS, e / np.maximum(upload, PART_EPS)[:, None], 0.0)
        X = np.where(alpha[:, None, None] > PART_EPS,
                     Xs / np.maximum(alpha, PART_EPS)[:, None, None], 0.0)
        peak = (1.0 + scenario.kappa) * np.real(np.einsum("nii->n", X))
        over = peak > scenario.p_max
        X[over] *= (scenario.p_max / peak[over])[:, None, None]
        return {"P": P, "X": X, self.design.key: alpha}

    def rank1_certificate(self, scenario: Scenario, lam_g: np.ndarray,
                          g_slices: dict[str, slice],
                          scales: NlpScales | None = None) -> np.ndarray:
        """Optimality in X of a rank-1 KKT point of the full-duplex design
        (docs/formulation.md, section 2.2).

        With X[n] = v v^H, a KKT point of the NLP is also one of the problem in X >= 0 if
        and only if, in every slot, the Lagrangian's gradient in X,
        Z[n] = c0[n] I - sum_k (mu_y,k D_k / c_k + mu_w,k G_k) with
        c0[n] = dt (1 + kappa) + lambda_pmax[n] (1 + kappa) / P_max, is positive semidefinite
        (Z[n] v[n] = 0 holds at any KKT point: stationarity in v). mu are the multipliers of
        the lifting rows, lambda_pmax that of (14d).

        Parameters
        ----------
        scenario : Scenario
        lam_g : ndarray, shape (ng,)
            Constraint multipliers of the solve (CasADi's sign: L = f + lam_g^T g).
        g_slices : dict of str to slice
            The rows of each output (:class:`~casadi_uav.joint.structure.Layout`).

        Returns
        -------
        ndarray, shape (N,)
            Smallest eigenvalue of Z[n] relative to c0[n]: >= 0 (up to round-off) certifies
            the slot.
        """
        Z, c0 = self.x_gradient(scenario, lam_g, g_slices, scales)
        return np.linalg.eigvalsh(Z)[:, 0] / c0

    def x_gradient(self, scenario: Scenario, lam_g: np.ndarray, g_slices: dict[str, slice],
                   scales: NlpScales | None = None,
                   forms: tuple[np.ndarray, np.ndarray] | None = None,
                   slots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The Lagrangian's gradient in X of each slot, Z[n], and its scale c0[n] (full
        duplex; :meth:`rank1_certificate`).

        Z[n] PSD in every slot is the optimality of a KKT point in X >= 0; a negative
        eigenvalue in a slot with X[n] = 0 says that charging in that slot lowers the
        Lagrangian (:mod:`casadi_uav.joint.reseed`).

        Parameters
        ----------
        scenario : Scenario
        lam_g : ndarray, shape (ng,)
            Constraint multipliers (CasADi's sign), of the NLP in the units ``scales``.
        g_slices : dict of str to slice
        scales : NlpScales, optional
            The NLP's units (default :func:`nlp_scales` of the scenario).
        forms : (ndarray, ndarray), optional
            D_k / c_k and G_k, each (N, K, M, M) (default from ``channel_coefficients``).
        slots : ndarray of int, optional
            Only these slots (default all).

        Returns
        -------
        Z : ndarray of complex, shape (slots, M, M)
            J per W of X (the energy's units).
        c0 : ndarray, shape (slots,)
            dt (1 + kappa) + lambda_pmax[n] (1 + kappa) / P_max, J/W.
        """
        if not self.certifies_rank1:
            raise ValueError(f"the {self.design.name} design has no rank-1 certificate")
        K, M, N = self.K, self.M, self.N
        lam_g = np.asarray(lam_g, float)
        mu_y = lam_g[g_slices["interference"]].reshape(K, N, order="F")
        mu_w = lam_g[g_slices["harvest"]].reshape(K, N, order="F")
        lam_p = lam_g[g_slices["p_max"]]
        if forms is None:
            coef = channel_coefficients(scenario)
            forms = (coef.interference / coef.noise[:, :, None, None], coef.harvest)
        D, G = forms
        if slots is not None:
            slots = np.asarray(slots, int)
            mu_y, mu_w, lam_p, D, G = (mu_y[:, slots], mu_w[:, slots], lam_p[slots],
                                       D[slots], G[slots])
        # in the NLP's units (2.6) the gradient in X~ = X / beam is beam times this Z, with
        # mu_w divided by beam (the harvest rows are in beam units)
        beam = (nlp_scales(scenario) if scales is None else scales).beam
        mu_w = mu_w / beam
        c0 = scenario.slot_time * (1.0 + scenario.kappa) + lam_p * (1.0 + scenario.kappa) \
            / scenario.p_max
        Z = (c0[:, None, None] * np.eye(M) - np.einsum("kn,nkij->nij", mu_y, D)
             - np.einsum("kn,nkij->nij", mu_w, G))
        return Z, c0

    def reseed_blocks(self, scenario: Scenario, blocks: dict[str, np.ndarray], q: np.ndarray,
                      slots: np.ndarray, X: np.ndarray,
                      scales: NlpScales | None = None) -> dict[str, np.ndarray]:
        """Primal blocks with new beams X in some slots (full duplex;
        :mod:`casadi_uav.joint.reseed`).

        The factor entries S of those slots become the factor of X, their lifted y, w the
        quadratic forms of X (lifting rows exact), and the stored energy E of every later slot
        grows by the extra harvest (the state rows (14b) stay exact), in the NLP's units.

        Parameters
        ----------
        scenario : Scenario
        blocks : dict of str to ndarray
            Named blocks (rows, N) of the iterate (changed in place and returned).
        q : ndarray, shape (N, 2)
            Hover points, m.
        slots : ndarray of int
        X : ndarray of complex, shape (slots, M, M)
            The new covariances, W.
        scales : NlpScales, optional
            The NLP's units (default :func:`nlp_scales` of the scenario).

        Returns
        -------
        dict of str to ndarray
        """
        if not self.certifies_rank1:
            raise ValueError(f"the {self.design.name} design has no re-seeding")
        u = nlp_scales(scenario) if scales is None else scales
        coef = channel_coefficients(scenario)
        slots = np.asarray(slots, int)
        s = factor_of(np.asarray(X, complex) / u.beam, self.factor)
        for i, n in enumerate(slots):
            y = np.real(np.einsum("kij,ji->k", coef.interference[n], X[i])) / coef.noise[n]
            w = np.real(np.einsum("kij,ji->k", coef.harvest[n], X[i]))  # W
            w_old = blocks["w"][:, n] * u.beam
            r = model_path_gain(scenario, q[n: n + 1])[0]  # (1), (K,)
            gain = scenario.harvester.harvest_gain(r, w, w_old, scenario.eta)  # W
            blocks["S"][:, n] = s[:, i]
            blocks["y"][:, n] = y
            blocks["w"][:, n] = w / u.beam
            blocks["E"][:, n:] += (scenario.slot_time * gain / u.power)[:, None]
        return blocks

    def default_decision(self, trace_x: float = START_TRACE_X,
                         power: float = START_POWER) -> dict[str, np.ndarray]:
        """The default start's P and X: X[n] = (trace_x / M) I (W), P = power (W), with the
        design's start fractions (:attr:`casadi_uav.model.Design.start`; its charging part
        radiates X)."""
        X = np.repeat((trace_x / self.M) * np.eye(self.M)[None], self.N, axis=0)
        out = {"P": np.full((self.N, self.K), power), "X": X.astype(complex)}
        if self.design.free_fractions:
            out["fractions"] = self.start_fractions(None, None)
        return out
