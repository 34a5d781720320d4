"""Problem (14) of the paper, one hover slot at a time: the full-duplex formulation.

The physics of one slot n (docs/formulation.md, section 2.3), with the lifted scalars
y_k = trace(D_k X) / c_k (interference-to-noise ratio of (9)) and w_k = trace(G_k X)
(received RF power before path loss, (11)):

* path gain (1):          r_k = 1 / (L^2 + ||q - q_k||^2);
* SINR (9):               P_k r_k g_k / (c_k (1 + y_k));
* (14a), summed:          sum_n (T/N) B log2(1 + SINR_k[n]) / R_k >= 1;
* lifting:                y_k - trace(D_k X) / c_k = 0,  w_k - trace(G_k X) = 0;
* (14b), a state:         E_k[n] = E_k[n-1] + (T/N)(P_hp,k[n] - P_k[n]) >= 0, E_k[0] = 0,
  with P_hp,k = eta r_k w_k (11);
* (14d), P_max:           (1 + kappa) trace X / P_max <= 1 (13);
* objective (14):         (T/N)(1 + kappa) trace X per slot (13), plus the propulsion (12)
  and the speed rows (14c)-(14d) shared by every formulation
  (:mod:`casadi_uav.joint.structure`).

Every scenario number is an NLP parameter (:meth:`FullDuplex.parameters`). Deviations from the
paper's print (harvested power read as eta r h^T W conj(h); (14b) as a state) are stated once
in docs/formulation.md, section 6.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..channel import channel_coefficients
from ..model import harvest_function, logistic
from ..scenario import Scenario
from .factor import covariance, default_factor, factor_of, factor_positions
from .forms import choose_forms
from .parameters import Parameter, ParameterTable, cached_coefficients
from .structure import Block, Output, State

__all__ = ["FullDuplex", "START_TRACE_X", "START_POWER", "START_NOISE_POWER",
           "start_power_scale", "Y_LOWER", "scenario_parameters", "harvester_parameters",
           "harvested_power"]

#: Trace of each X[n] in the default start, W (V = 0 is degenerate: start full rank;
#: measured best of several values, docs/performance.md, "Default start").
START_TRACE_X = 0.01
#: Device power of the default start, W.
START_POWER = 0.01
#: Noise power for which START_TRACE_X and START_POWER were chosen, W (the scenario default).
#: At a smaller sigma^2 the optimal powers are smaller in proportion, and the start scales with
#: it (:func:`start_power_scale`; docs/formulation.md, section 2.7).
START_NOISE_POWER = 0.01
#: Lower bound of the lifted interference ratio y (> -1 keeps log(1 + SINR) defined; y >= 0 at
#: any consistent point, so the bound is never active).
Y_LOWER = -0.5


def harvester_parameters(model: str) -> list[Parameter]:
    """Parameter entries of a harvester model (none for the linear one, which uses eta).

    The logistic model (docs/formulation.md, section 7.2) needs a (1/W), b (W), p_sat (W)
    and Omega = logistic(-a b) (dimensionless, computed in NumPy exactly as the evaluator).
    """
    if model == "linear":
        return []
    if model != "logistic":
        raise ValueError(f"unknown harvester model {model!r}")

    def read(name: str):
        return lambda s, **c: [getattr(_check_harvester(s, model), name)]

    return [
        Parameter("harvest_a", 1, "global", "logistic steepness a, 1/W", read("a")),
        Parameter("harvest_b", 1, "global", "logistic turning point b, W", read("b")),
        Parameter("harvest_p_sat", 1, "global", "saturation power p_sat, W", read("p_sat")),
        Parameter("harvest_omega", 1, "global", "Omega = logistic(-a b)",
                  lambda s, **c: [float(logistic(-s.harvester.a * s.harvester.b))]),
    ]


def _check_harvester(scenario: Scenario, model: str):
    if scenario.harvester.model != model:
        raise ValueError(f"the scenario's harvester is {scenario.harvester.model!r} but the "
                         f"solver was built for {model!r}")
    return scenario.harvester


def harvested_power(model: str, p_in: ca.SX, par: dict) -> ca.SX:
    """Phi(p_in) of the harvester model in CasADi, W (the same formula as
    :func:`casadi_uav.model.harvest_function`); ``par`` holds the slot's parameters."""
    if model == "linear":
        return par["eta"] * p_in
    sigma = 0.5 * (1.0 + ca.tanh(0.5 * par["harvest_a"] * (p_in - par["harvest_b"])))
    omega = par["harvest_omega"]
    return par["harvest_p_sat"] * (sigma - omega) / (1.0 - omega)


def start_power_scale(scenario: Scenario) -> float:
    """Factor on the powers of a start (default start, jitter): min(1, sigma^2 / 0.01 W) for
    the linear harvester, 1 for the logistic one.

    With the linear harvester, (14a)-(14c) are invariant under scaling sigma^2, P and X by one
    factor (SINR (9) is a ratio of powers, harvest and upload energy in (14b) are both linear
    in power), so the scaled start is the image of the default start in the scenario at the
    default noise power. A start at 0.01 W far above the optimal powers can use IPOPT's whole
    iteration cap (docs/formulation.md, section 2.7, "Default start"). The logistic harvester
    saturates at absolute powers, so its start is not scaled.

    Parameters
    ----------
    scenario : Scenario
        Its noise power sigma^2 (W) and harvester are used.

    Returns
    -------
    float
        Dimensionless factor in (0, 1].
    """
    if scenario.harvester.model != "linear":
        return 1.0
    return min(1.0, float(scenario.sigma2) / START_NOISE_POWER)


def scenario_parameters(K: int, M: int, N: int, fixed: bool,
                        forms: list[Parameter]) -> list[Parameter]:
    """The parameter entries every formulation shares, with the slot's quadratic forms.

    Parameters
    ----------
    K, M, N : int
        Devices, antennas, slots.
    fixed : bool
        Fixed-trajectory mode: the trajectory is the slot parameter ``q_fixed`` (m).
    forms : list of Parameter
        The entries of the formulation's quadratic forms (:mod:`casadi_uav.joint.forms`),
        the first slot entries.

    Returns
    -------
    list of Parameter
    """

    def scalar(name: str, unit: str, read) -> Parameter:
        return Parameter(name, 1, "global", unit, lambda s, **c: [read(s)])

    entries = [
        *forms,
        Parameter("gain_over_noise", K, "slot", "g_k / c_k of (9), 1/W",
                  lambda s, **c: (cached_coefficients(s, c["cache"]).gain
                                  / cached_coefficients(s, c["cache"]).noise).T),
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
        scalar("eta", "harvesting efficiency (11)", lambda s: s.eta),
        scalar("kappa", "transmit distortion (4)", lambda s: s.kappa),
        scalar("tau", "propulsion coefficient (12), J s^2/m^2", lambda s: s.tau),
        scalar("t_move", "moving time t, s", lambda s: s.t_move),
        scalar("v_max", "speed limit V_max (14d), m/s", lambda s: s.v_max),
        scalar("p_max", "WPT power limit P_max (14d), W", lambda s: s.p_max),
        Parameter("q_start", 2, "global", "start q_ui (14c), m", lambda s, **c: s.q_start),
        Parameter("q_end", 2, "global", "end q_uf (14c), m", lambda s, **c: s.q_end),
    ]
    return entries


class FullDuplex:
    """The paper's model: the UAV charges and receives at the same time in every slot.

    Parameters
    ----------
    K, M, N : int
        Devices, antennas, slots.
    fixed : bool
        Fixed-trajectory mode (q is a parameter).
    factor : {"full", "triangular"}, optional
        Parametrisation of X[n] (:mod:`casadi_uav.joint.factor`); default by N.
    harvester : {"linear", "logistic"}
        Harvester model of (11) (docs/formulation.md, section 7.2); a solver is built per
        model (the formula differs), its parameters are NLP parameters.
    """

    name = "full-duplex"
    #: Iteration cap of the direct start before the fallback (None: IPOPT's max_iter).
    direct_max_iter = None

    def __init__(self, K: int, M: int, N: int, fixed: bool, factor: str | None = None,
                 harvester: str = "linear") -> None:
        self.K, self.M, self.N, self.fixed = int(K), int(M), int(N), bool(fixed)
        self.harvester = str(harvester)
        self.factor = (default_factor(self.N, self.M, certifies_rank1=True) if factor is None
                       else str(factor))
        self.n_s = int(factor_positions(self.M, self.factor).size)
        K = self.K
        #: The quadratic forms [D_k / c_k (9), then G_k (11)] (:mod:`casadi_uav.joint.forms`).
        self.forms = choose_forms(K, self.M, self.N, interference=True)
        self.n_forms = self.forms.n_forms
        self.blocks = [Block("P", K, 0.0), Block("S", self.n_s), Block("y", K, Y_LOWER),
                       Block("w", K)]
        self.states = [State("E", K, output="energy", lower=0.0)]
        inf = math.inf
        self.outputs = [
            Output("bits", K, "sum", 1.0, inf),  # (14a) / R_k
            Output("interference", K, "lifting", forms=(0, K)),  # y - tr(D X)/c
            Output("harvest", K, "lifting", forms=(K, 2 * K)),  # w - tr(G X)
            Output("energy", K, "state"),  # (14b): loss of E per slot
            Output("p_max", 1, "slot", -inf, 1.0),  # (14d)
        ]
        #: Lifted variable of each lifting output.
        self.lifted = {"interference": "y", "harvest": "w"}

    # ------------------------------------------------------------- parameters
    def parameters(self) -> ParameterTable:
        """The named parameter table of this shape (:mod:`casadi_uav.joint.parameters`)."""
        K, M, N = self.K, self.M, self.N
        return ParameterTable(scenario_parameters(K, M, N, self.fixed, self.forms.parameters())
                              + harvester_parameters(self.harvester), N)

    # ------------------------------------------------------------- physics
    def slot_physics(self, v: dict, quad: ca.SX, par: dict) -> dict:
        """One slot's outputs (module docstring) from its variables ``v``, its quadratic
        forms ``quad`` = [trace(D_k X) / c_k, trace(G_k X)] and its parameters ``par``."""
        K = self.K
        q, P, s, y, w = v["q"], v["P"], v["S"], v["y"], v["w"]
        devices = ca.reshape(par["devices"], 2, K)
        diff = ca.repmat(q, 1, K) - devices
        r = 1.0 / (par["L2"] + ca.sum1(diff**2).T)  # path gain (1)
        sinr = P * r * par["gain_over_noise"] / (1.0 + y)  # SINR (9): denominator c (1 + y)
        rate = ca.log(1.0 + sinr) / math.log(2.0)  # log2(1 + SINR)
        if self.harvester == "linear":
            harvested = par["eta"] * r * w  # P_hp (11), W
        else:
            harvested = harvested_power(self.harvester, r * w, par)  # Phi(p_in), W
        trace_x = ca.sumsqr(s)  # trace(V V^H) = ||S||_F^2
        wpt = (1.0 + par["kappa"]) * trace_x  # P_wpt (13), W
        dt = par["dt"]
        return {
            "bits": dt * par["B"] * rate / par["R"],
            "interference": y - quad[:K],
            "harvest": w - quad[K:],
            "energy": -dt * (harvested - P),
            "p_max": wpt / par["p_max"],
            "objective": dt * wpt,
            "diagnostics": {"rate": rate, "harvested": harvested, "trace_x": trace_x},
        }

    def objective(self, sym: dict, var: dict) -> ca.MX:
        """WPT energy (T/N)(1 + kappa) sum_n trace X[n] of (13)-(14), written in S, J."""
        return sym["dt"] * (1.0 + sym["kappa"]) * ca.sumsqr(var["S"])

    # ------------------------------------------------------------- decisions
    def encode(self, scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
               jitter: float = 0.0, alpha: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Blocks (rows, N) of a decision (q, P, X), with consistent lifted y, w and E.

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
            If > 0, slots with trace X < jitter get a small full-rank factor with
            trace X = jitter W (V = 0 is a degenerate point of X = V V^H).
        alpha : ndarray, optional
            Ignored (a half-duplex decision used as a start: its P and X are taken as they
            are).

        Returns
        -------
        dict of str to ndarray
        """
        M = self.M
        q = np.asarray(q, float)
        P = np.maximum(np.asarray(P, float), 0.0)
        X = np.array(X, complex)
        if jitter > 0:
            tr = np.real(np.einsum("nii->n", X))
            for n in np.flatnonzero(tr < jitter):
                X[n] = X[n] + (jitter / M) * np.eye(M)
        s = factor_of(X, self.factor)
        coef = channel_coefficients(scenario)
        y = (np.real(np.einsum("nkij,nji->nk", coef.interference, X)) / coef.noise).T
        w = np.real(np.einsum("nkij,nji->nk", coef.harvest, X)).T
        r = 1.0 / (scenario.L**2 + np.sum((q[:, None, :] - scenario.devices[None]) ** 2, -1))
        if self.harvester == "linear":
            harvested = scenario.eta * r * w.T
        else:
            harvested = harvest_function(scenario.harvester, scenario.eta, r * w.T)
        E = np.cumsum(scenario.slot_time * (harvested - P), axis=0).T
        E = np.maximum(E, 0.0)
        return {"q": q.T, "P": P.T, "S": s, "y": y, "w": w, "E": E}

    def decode(self, blocks: dict[str, np.ndarray], scenario: Scenario) -> dict[str, np.ndarray]:
        """The decision (P (N, K), W; X (N, M, M), W) of named primal blocks (no ``alpha``:
        full duplex)."""
        return {"P": np.maximum(blocks["P"].T, 0.0),
                "X": covariance(blocks["S"], self.M, self.factor)}

    def rank1_certificate(self, scenario: Scenario, lam_g: np.ndarray,
                          g_slices: dict[str, slice]) -> np.ndarray:
        """Optimality in X of a rank-1 KKT point (docs/formulation.md, section 2.2).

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
        Z, c0 = self.x_gradient(scenario, lam_g, g_slices)
        return np.linalg.eigvalsh(Z)[:, 0] / c0

    def x_gradient(self, scenario: Scenario, lam_g: np.ndarray, g_slices: dict[str, slice],
                   forms: tuple[np.ndarray, np.ndarray] | None = None,
                   slots: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The Lagrangian's gradient in X of each slot, Z[n], and its scale c0[n].

        Z[n] = c0[n] I - sum_k (mu_y,k D_k / c_k + mu_w,k G_k) with
        c0[n] = dt (1 + kappa) + lambda_pmax[n] (1 + kappa) / P_max (see
        :meth:`rank1_certificate`); Z[n] PSD in every slot is the optimality of a KKT point
        in X >= 0, and a negative eigenvalue in a slot with X[n] = 0 says that charging in
        that slot lowers the Lagrangian (:mod:`casadi_uav.joint.reseed`).

        Parameters
        ----------
        scenario : Scenario
        lam_g : ndarray, shape (ng,)
            Constraint multipliers (CasADi's sign).
        g_slices : dict of str to slice
        forms : (ndarray, ndarray), optional
            D_k / c_k and G_k, each (N, K, M, M) (default: from ``channel_coefficients``).
        slots : ndarray of int, optional
            Only these slots (default all).

        Returns
        -------
        Z : ndarray of complex, shape (slots, M, M), W^0 (J/W of energy per unit of X)
        c0 : ndarray, shape (slots,)
        """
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
            mu_y, mu_w, lam_p, D, G = mu_y[:, slots], mu_w[:, slots], lam_p[slots], D[slots], \
                G[slots]
        c0 = scenario.slot_time * (1.0 + scenario.kappa) + lam_p * (1.0 + scenario.kappa) \
            / scenario.p_max
        Z = (c0[:, None, None] * np.eye(M) - np.einsum("kn,nkij->nij", mu_y, D)
             - np.einsum("kn,nkij->nij", mu_w, G))
        return Z, c0

    def reseed_blocks(self, scenario: Scenario, blocks: dict[str, np.ndarray], q: np.ndarray,
                      slots: np.ndarray, X: np.ndarray, s: np.ndarray) -> dict[str, np.ndarray]:
        """Primal blocks with new beams X in some slots (:mod:`casadi_uav.joint.reseed`).

        The factor entries S of those slots become ``s``, their lifted y, w the quadratic
        forms of X (lifting rows exact), and the stored energy E of every later slot grows by
        the extra harvest (the state rows (14b) stay exact).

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
        s : ndarray, shape (free factor entries, slots)
            Their factors (``factor_of(X, self.factor)``).

        Returns
        -------
        dict of str to ndarray
        """
        coef = channel_coefficients(scenario)
        for i, n in enumerate(np.asarray(slots, int)):
            y = np.real(np.einsum("kij,ji->k", coef.interference[n], X[i])) / coef.noise[n]
            w = np.real(np.einsum("kij,ji->k", coef.harvest[n], X[i]))
            r = 1.0 / (scenario.L**2 + np.sum((q[n][None, :] - scenario.devices) ** 2, -1))
            if self.harvester == "linear":
                gain = scenario.eta * r * (w - blocks["w"][:, n])
            else:
                gain = (harvest_function(scenario.harvester, scenario.eta, r * w)
                        - harvest_function(scenario.harvester, scenario.eta,
                                           r * blocks["w"][:, n]))
            blocks["S"][:, n] = s[:, i]
            blocks["y"][:, n] = y
            blocks["w"][:, n] = w
            blocks["E"][:, n:] += scenario.slot_time * gain[:, None]
        return blocks

    def default_decision(self) -> dict[str, np.ndarray]:
        """The default start's P and X: X[n] = (START_TRACE_X / M) I, P = START_POWER."""
        X = np.repeat((START_TRACE_X / self.M) * np.eye(self.M)[None], self.N, axis=0)
        return {"P": np.full((self.N, self.K), START_POWER), "X": X.astype(complex)}
