"""The half-duplex baseline, one hover slot at a time (docs/formulation.md, section 7.1).

Slot n (dt = T/N) is split in time: a WPT part alpha[n] dt, in which the UAV radiates the
beam X[n] and the devices harvest but nobody uploads, and an upload part (1 - alpha[n]) dt,
in which the UAV is silent and receives with zero forcing (7): no self-interference and no
transmit distortion, so SINR_k = P_k r_k g_k / c_k.

Two forms, chosen by the harvester (measured on seeds 0-9 of the paper scenario,
docs/performance.md, "Half duplex"):

Linear harvester: the products e_k = (1 - alpha) P_k (W; upload energy per slot time) and
X~ = alpha X (factor S of X~; W), so that the fixed-trajectory problem is convex in
(alpha, e, X~):

* (14a), summed:   sum_n dt B (1 - alpha) log2(1 + a_k e_k / (1 - alpha)) / R_k >= 1 with
  a_k = r_k g_k / c_k (a perspective: concave, and -> 0 as alpha -> 1);
* lifting:         w_k - trace(G_k X~) = 0;
* (14b), a state:  E_k[n] = E_k[n-1] + dt (H_k - e_k) >= 0, with the harvested power
  H_k = eta r_k w_k (linear) or alpha Phi(r_k w_k / alpha) (the perspective of the logistic
  Phi; bounded as alpha -> 0 because w_k <= lambda_max(G_k) alpha P_max / (1 + kappa));
* peak power:      (1 + kappa) trace X~ / P_max - alpha <= 0 ((1 + kappa) trace X <= P_max
  during the WPT part);
* objective:       dt (1 + kappa) trace X~ per slot (= alpha dt (1 + kappa) trace X), plus
  the shared propulsion (12).

alpha in [0, 1] are simple bounds; IPOPT keeps its iterates strictly inside them, so the
perspectives are evaluated at alpha in (0, 1) only (the arguments are floored at
:data:`PART_FLOOR` all the same, so no NaN can arise at the bounds).
:meth:`HalfDuplex.decode` returns the physical decision: P = e / (1 - alpha), X = X~ / alpha
(0 where the part has no time).

Logistic harvester: the direct variables (alpha, P, S of X, w = trace(G X)): bits
(1 - alpha) dt B log2(1 + a_k P_k), harvest alpha Phi(r_k w_k), spent (1 - alpha) dt P_k,
objective alpha dt (1 + kappa) trace X, peak (1 + kappa) trace X / P_max <= 1. Bilinear,
without divisions: with the saturating Phi the perspective alpha Phi(r w~ / alpha) of the
product form made IPOPT stall (restoration failures) where this form converges.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..channel import channel_coefficients
from ..model import harvest_function
from ..scenario import Scenario
from .factor import covariance, default_factor, factor_of, factor_positions
from .forms import choose_forms
from .formulation import (
    START_POWER,
    START_TRACE_X,
    harvested_power,
    harvester_parameters,
    scenario_parameters,
)
from .parameters import ParameterTable
from .structure import Block, Output, State

__all__ = ["HalfDuplex", "START_ALPHA", "PART_EPS"]

#: WPT fraction of every slot in the default start (dimensionless).
START_ALPHA = 0.5
#: A part of a slot shorter than PART_EPS (fraction) carries no decision: P or X is 0 there.
PART_EPS = 1e-12
#: Floor of the part lengths inside the perspectives (no 0 / 0 at the bounds).
PART_FLOOR = 1e-300
#: Slot-average WPT power below which a slot has no WPT part, W: alpha is reported as 0 there
#: (alpha is undetermined in a slot without a beam; this drops at most 1e-12 W of harvest).
IDLE_WPT_POWER = 1e-12
#: IPOPT iteration cap of the direct start before the fixed-stage fallback runs. A slot with
#: neither a beam nor uploads leaves alpha undetermined (a flat direction); IPOPT can then
#: creep for thousands of iterations (seed 3 of the paper scenario: 3000 without converging,
#: while the fallback converges in 57). Direct starts that converge take 22-47 iterations on
#: seeds 0-9 (docs/performance.md, "Half duplex").
DIRECT_MAX_ITER = 150


class HalfDuplex:
    """The half-duplex UAV: each slot splits into a WPT part and an upload part.

    Parameters
    ----------
    K, M, N : int
        Devices, antennas, slots.
    fixed : bool
        Fixed-trajectory mode (q is a parameter).
    factor : {"full", "triangular"}, optional
        Parametrisation of X~[n] = alpha[n] X[n] (:mod:`casadi_uav.joint.factor`).
    harvester : {"linear", "logistic"}
        Harvester model (docs/formulation.md, section 7.2).
    """

    name = "half-duplex"
    #: Iteration cap of the direct start (:data:`DIRECT_MAX_ITER`).
    direct_max_iter = DIRECT_MAX_ITER

    def __init__(self, K: int, M: int, N: int, fixed: bool, factor: str | None = None,
                 harvester: str = "linear") -> None:
        self.K, self.M, self.N, self.fixed = int(K), int(M), int(N), bool(fixed)
        self.harvester = str(harvester)
        self.factor = default_factor(self.N) if factor is None else str(factor)
        self.n_s = int(factor_positions(self.M, self.factor).size)
        K = self.K
        #: The product form (linear harvester) or the direct form (module docstring).
        self.products = self.harvester == "linear"
        #: The quadratic forms G_k (11) (:mod:`casadi_uav.joint.forms`).
        self.forms = choose_forms(K, self.M, self.N, interference=False)
        self.n_forms = self.forms.n_forms
        power = "e" if self.products else "P"
        self.blocks = [Block("alpha", 1, 0.0, 1.0), Block(power, K, 0.0), Block("S", self.n_s),
                       Block("w", K)]
        self.states = [State("E", K, output="energy", lower=0.0)]
        inf = math.inf
        self.outputs = [
            Output("bits", K, "sum", 1.0, inf),  # (14a) / R_k
            Output("harvest", K, "lifting", forms=(0, K)),  # w - tr(G X~) (or of X)
            Output("energy", K, "state"),  # (14b): loss of E per slot
            # products: (1 + kappa) tr X~ / P_max - alpha <= 0; direct: (1 + kappa) tr X / P_max
            Output("p_max", 1, "slot", -inf, 0.0 if self.products else 1.0),
        ]
        self.lifted = {"harvest": "w"}

    # ------------------------------------------------------------- parameters
    def parameters(self) -> ParameterTable:
        """The named parameter table of this shape (:mod:`casadi_uav.joint.parameters`)."""
        K, M, N = self.K, self.M, self.N
        return ParameterTable(scenario_parameters(K, M, N, self.fixed, self.forms.parameters())
                              + harvester_parameters(self.harvester), N)

    # ------------------------------------------------------------- physics
    def slot_physics(self, v: dict, quad: ca.SX, par: dict) -> dict:
        """One slot's outputs (module docstring)."""
        K = self.K
        q, alpha, s, w = v["q"], v["alpha"], v["S"], v["w"]
        devices = ca.reshape(par["devices"], 2, K)
        diff = ca.repmat(q, 1, K) - devices
        r = 1.0 / (par["L2"] + ca.sum1(diff**2).T)  # path gain (1)
        upload = 1.0 - alpha
        gain = r * par["gain_over_noise"]  # a_k: SINR per W of upload power
        trace_x = ca.sumsqr(s)  # trace X~ (products) or trace X (direct)
        dt = par["dt"]
        if self.products:
            e = v["e"]
            floor = ca.fmax(upload, PART_FLOOR)
            rate = floor * ca.log(1.0 + gain * e / floor) / math.log(2.0)  # perspective
            harvested = par["eta"] * r * w  # = alpha eta r trace(G X), W
            spent = e
            peak = (1.0 + par["kappa"]) * trace_x / par["p_max"] - alpha
            wpt_energy = dt * (1.0 + par["kappa"]) * trace_x
        else:
            P = v["P"]
            rate = upload * ca.log(1.0 + gain * P) / math.log(2.0)
            harvested = alpha * harvested_power(self.harvester, r * w, par)
            spent = upload * P
            peak = (1.0 + par["kappa"]) * trace_x / par["p_max"]
            wpt_energy = dt * (1.0 + par["kappa"]) * alpha * trace_x
        return {
            "bits": dt * par["B"] * rate / par["R"],
            "harvest": w - quad,
            "energy": -dt * (harvested - spent),
            "p_max": peak,
            "objective": wpt_energy,
            "diagnostics": {"rate": rate, "harvested": harvested, "trace_x": trace_x},
        }

    def objective(self, sym: dict, var: dict) -> ca.MX:
        """WPT energy sum_n alpha[n] (T/N)(1 + kappa) trace X[n], J: (T/N)(1 + kappa) ||S||^2
        in the product form."""
        scale = sym["dt"] * (1.0 + sym["kappa"])
        if self.products:
            return scale * ca.sumsqr(var["S"])
        return scale * ca.sum2(var["alpha"] * ca.sum1(var["S"] ** 2))

    # ------------------------------------------------------------- decisions
    def encode(self, scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
               jitter: float = 0.0, alpha: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Blocks (rows, N) of a decision (q, P, X, alpha), with consistent w and E.

        Parameters
        ----------
        scenario : Scenario
        q : ndarray, shape (N, 2)
            Hover points, m.
        P : ndarray, shape (N, K)
            Upload powers during the upload part, W (negative entries clipped to 0).
        X : ndarray of complex, shape (N, M, M)
            Beams during the WPT part, W.
        jitter : float
            If > 0, slots with trace(alpha X) < jitter get a small full-rank addition with
            that trace, W (V = 0 is a degenerate point of the factor).
        alpha : ndarray, shape (N,), optional
            WPT fractions (default :data:`START_ALPHA` in every slot, e.g. for a start from a
            full-duplex result).

        Returns
        -------
        dict of str to ndarray
        """
        M, N = self.M, self.N
        alpha = np.full(N, START_ALPHA) if alpha is None else np.clip(
            np.asarray(alpha, float), 0.0, 1.0)
        q = np.asarray(q, float)
        P = np.maximum(np.asarray(P, float), 0.0)
        scale = alpha if self.products else np.ones(N)
        Xs = scale[:, None, None] * np.array(X, complex)
        if jitter > 0:
            tr = np.real(np.einsum("nii->n", Xs))
            for n in np.flatnonzero(tr < jitter):
                Xs[n] = Xs[n] + (jitter / M) * np.eye(M)
        e = (1.0 - alpha)[:, None] * P  # upload energy per slot time, W
        s = factor_of(Xs, self.factor)
        coef = channel_coefficients(scenario)
        w = np.real(np.einsum("nkij,nji->nk", coef.harvest, Xs))
        r = 1.0 / (scenario.L**2 + np.sum((q[:, None, :] - scenario.devices[None]) ** 2, -1))
        if self.products:
            harvested = scenario.eta * r * w
        else:
            harvested = alpha[:, None] * harvest_function(scenario.harvester, scenario.eta,
                                                          r * w)
        E = np.maximum(np.cumsum(scenario.slot_time * (harvested - e), axis=0), 0.0)
        power = {"e": e.T} if self.products else {"P": P.T}
        return {"q": q.T, "alpha": alpha[None, :], **power, "S": s, "w": w.T, "E": E.T}

    def decode(self, blocks: dict[str, np.ndarray], scenario: Scenario) -> dict[str, np.ndarray]:
        """The physical decision of named primal blocks: alpha (N,), P (N, K) during the upload
        part, X (N, M, M) during the WPT part (module docstring). X is scaled down where
        round-off of X~ / alpha would exceed (1 + kappa) trace X <= P_max."""
        alpha = np.clip(blocks["alpha"][0], 0.0, 1.0)
        Xs = covariance(blocks["S"], self.M, self.factor)
        trace = np.real(np.einsum("nii->n", Xs))
        if not self.products:
            P = np.maximum(blocks["P"].T, 0.0)
            no_beam = alpha * trace <= IDLE_WPT_POWER
            Xs = np.where(no_beam[:, None, None], 0.0, Xs)
            # alpha is reported as 0 only where the slot has neither a beam nor uploads: moving
            # alpha while P stays would change the upload energy (1 - alpha) dt P of (14b)
            idle = no_beam & (P.sum(axis=1) <= IDLE_WPT_POWER)
            return {"P": P, "X": Xs, "alpha": np.where(idle, 0.0, alpha)}
        idle = trace <= IDLE_WPT_POWER
        alpha = np.where(idle, 0.0, alpha)
        upload = 1.0 - alpha
        e = np.maximum(blocks["e"].T, 0.0)
        P = np.where(upload[:, None] > PART_EPS, e / np.maximum(upload, PART_EPS)[:, None], 0.0)
        X = np.where(alpha[:, None, None] > PART_EPS,
                     Xs / np.maximum(alpha, PART_EPS)[:, None, None], 0.0)
        peak = (1.0 + scenario.kappa) * np.real(np.einsum("nii->n", X))
        over = peak > scenario.p_max
        X[over] *= (scenario.p_max / peak[over])[:, None, None]
        return {"P": P, "X": X, "alpha": alpha}

    def default_decision(self) -> dict[str, np.ndarray]:
        """The default start: alpha = START_ALPHA, X = (START_TRACE_X / M) I during the WPT
        part, P = START_POWER during the upload part."""
        X = np.repeat((START_TRACE_X / self.M) * np.eye(self.M)[None], self.N, axis=0)
        return {"P": np.full((self.N, self.K), START_POWER), "X": X.astype(complex),
                "alpha": np.full(self.N, START_ALPHA)}
