"""The half-duplex and the full-duplex designs with free hover and flight durations
(docs/formulation.md, 7.5).

The full-duplex slot is one simultaneous part d_s[n] (beam and uploads together): the same NLP
with X~ = d_s X, e = d_s P, and the bits d_s log2(1 + a r e / (d_s + tr(D_k X~) / sigma_k^2))
(SINR (9) with its self-interference and distortion); the rest of this docstring describes
the half-duplex slot.

With ``scenario.durations == "free"`` the slot n of the half-duplex design lasts
d_w[n] + d_u[n] seconds -- a WPT-only part d_w (beam X[n], no uploads) and an upload-only part
d_u (powers P[n], the UAV silent) -- and the flight n = 0..N from q[n] to q[n+1] lasts t_n;
every one of them is a decision >= 0. Problem (14) becomes, in the products of the half-duplex
product form (section 7.1), X~ = d_w X (J, the beam's energy covariance) and e = d_u P (J,
the upload energy):

* bits (14a):         sum_n B d_u log2(1 + a_k r_k e_k / d_u) >= R_k (a perspective,
                      a_k = |z_k h_k|^2 / (sigma^2 ||z_k||^2), r_k the path gain (1));
* causality (14b):    sum_{m <= n} (eta r_k trace(G_k X~[m]) - e_k[m]) >= 0 (a state);
* P_max (14d):        (1 + kappa) trace X~ <= P_max d_w;
* speed (14d):        ||q[n+1] - q[n]||^2 <= v_max^2 t_n^2;
* mission time:       sum_n (d_w + d_u) + sum_n t_n <= T_max;
* battery (optional): the total energy <= the capacity;
* objective:          P(0) sum_n (d_w + d_u)  (hover, 0 for the paper's (12))
                      + sum_n t_n P(||q[n+1] - q[n]|| / t_n)  (the propulsion plug-in)
                      + (1 + kappa) sum_n trace X~[n]  (WPT, (13)).

The NLP is dense and small (its derivatives are CasADi's AD), built per scenario, in scaled
units so that IPOPT sees numbers of order one at every scale (the realistic preset has
microjoules of harvest, kilojoules of propulsion and Gbit demands): lengths in units of the
mission's span, durations in slot times T/N and moving times, device energies in the NLP's
power unit (:func:`casadi_uav.joint.parameters.nlp_scales`) times T/N, the beam in its beam
unit times T/N, the objective in units of the fixed grid's hover energy (or the start's).
Guards keep every derivative
finite: the perspective's part length has a floor (:data:`PART_FLOOR_UNITS`), flight times
a positive lower bound (:data:`FLIGHT_FLOOR_UNITS`), and the parasite term's ||d||^3 is
smoothed at d = 0 (:data:`STEP_SMOOTHING`). The energy reported is always the evaluator's.

Starts (:func:`starts`): for a UAV that pays for hovering, fly-hover tours above the devices
in every order, screened (:data:`SCREEN_ITERATIONS`, :data:`SCREEN_KEEP`), with the
fixed-duration solve of the same scenario (feasible whenever T_max >= T + (N + 1) t_move) as
the fallback; when hovering is free, that solve is the one start. The best verified result
wins.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..channel import channel_coefficients, real_embedding
from ..model import Design, as_design, flight_lengths
from ..options import JointOptions
from ..plugins import LINEAR_HARVEST
from ..scenario import Scenario
from ..solution import Solution, better
from ..trajectories import TOUR_LAYOUTS, tour_hover_points, tour_orders
from .key import NlpKey
from .parameters import nlp_scales

__all__ = ["FreeDurationNLP", "solve_free_durations", "starts", "WARM_IPOPT_OPTIONS",
           "PART_FLOOR_UNITS",
           "FLIGHT_FLOOR_UNITS", "STEP_SMOOTHING", "FREE_IPOPT_OPTIONS"]

#: Columns of each beam factor per free-duration form (:attr:`Design.free_duration_form`;
#: None: M, no restriction): 1 for "separate" (the half-duplex NLP as measured against issue
#: 27's prototype, a restriction), M for "simultaneous" (its beam also interferes, (9)).
FREE_BEAM_RANK = {"separate": 1, "simultaneous": None}
#: Floor of the upload part inside the perspective d_u log(1 + c e / d_u), in slot times
#: (no 0 / 0 at d_u = 0; a part shorter than this carries at most 1e-12 of a slot's bits).
PART_FLOOR_UNITS = 1e-12
#: Lower bound of every flight time, in moving times t_move (t P(d / t) is finite there).
FLIGHT_FLOOR_UNITS = 1e-6
#: Smoothing of ||d||^2 in the flight energy, in units of the squared span: the parasite
#: term c3 ||d||^3 / t^2 is not twice differentiable at d = 0 (adds <= c3 (1e-6 span)^3 / t^2).
STEP_SMOOTHING = 1e-12
#: IPOPT options of the free-duration NLP (the package's defaults, :mod:`casadi_uav.joint.
#: solver`, with a monotone barrier: measured 25 % fewer iterations over the starts of the
#: realistic preset, and paper seed 0 solved where the adaptive barrier stopped with
#: "Infeasible_Problem_Detected").
FREE_IPOPT_OPTIONS: dict[str, Any] = {
    "tol": 1e-9,
    "constr_viol_tol": 1e-10,
    "acceptable_iter": 0,
    "max_iter": 3000,
    "mu_strategy": "monotone",
    "honor_original_bounds": "yes",
    "bound_relax_factor": 0.0,
    "print_level": 0,
    "sb": "yes",
}
#: Extra IPOPT options of a run that continues from a point it should keep (a small barrier,
#: no push away from the bounds: measured, a pinned free NLP started at the fixed solve's
#: optimum ends within 4e-9 of its energy; with IPOPT's default push, 1e-4 above it).
WARM_IPOPT_OPTIONS: dict[str, Any] = {"mu_init": 1e-9, "bound_push": 1e-12,
                                      "bound_frac": 1e-12}


def _flight_parameters(scenario: Scenario) -> dict[str, float]:
    """The numbers the propulsion plug-in's CasADi flight energy reads (``tau`` and its
    :meth:`nlp_parameters`, at unit NLP scales)."""
    par = {"tau": scenario.tau, "t_move": scenario.t_move}
    model = scenario.propulsion
    for p in type(model).nlp_parameters():
        par[p.name] = float(p.value(model, None))
    return par


class FreeDurationNLP:
    """The free-duration NLP of one scenario and design (module docstring): half duplex
    (``design`` "half-duplex", parts d_w and d_u) or full duplex ("full-duplex", part d_s).

    Attributes
    ----------
    scenario : Scenario
    units : dict of str to float
        ``length`` (m), ``slot`` (s, T/N), ``flight`` (s, t_move), ``device`` (J, a device
        energy unit), ``beam`` (J, a beam energy unit), ``energy`` (J, the objective's).
    """

    def __init__(self, scenario: Scenario, energy_unit: float, rank: int | None = 1, *,
                 pinned: bool = False, design: Design | str = "half-duplex") -> None:
        if not scenario.free_durations:
            raise ValueError("FreeDurationNLP needs a scenario with durations 'free'")
        if LINEAR_HARVEST not in scenario.harvester.capabilities:
            raise ValueError(f"free durations need a harvester linear in the received power "
                             f"(the {scenario.harvester.name!r} harvester is not)")
        design = as_design(design)
        if design.free_duration_form is None:
            raise ValueError(f"the {design.name} design has no free-duration NLP (one beam "
                             "and one power over three parts of free lengths)")
        self.scenario = s = scenario
        self.design = design
        #: Whether the slot is one simultaneous part d_s (else a WPT and an upload part).
        self.simultaneous = design.free_duration_form == "simultaneous"
        #: Duration variables: (WPT part, upload part), or the one simultaneous part.
        self.duration_parts = ("ds",) if self.simultaneous else ("dw", "du")
        self.key = NlpKey.of(s, design)  # (durations "free": checked there)
        self.key.check(s)
        K, M, N = s.shape
        self.K, self.M, self.N = K, M, N
        self.rank = M if rank is None else int(rank)  # beam factor columns (1: X = v v^H)
        self.pinned = bool(pinned)  # the fixed grid as constraints (a test of the special case)
        u = nlp_scales(s)
        span = max(float(np.linalg.norm(s.q_end - s.q_start)),
                   float(np.ptp(s.devices, axis=0).max()) if K > 1 else 0.0, s.L, 1e-3)
        self.units = {"length": span, "slot": s.slot_time, "flight": s.t_move,
                      "device": u.power * s.slot_time, "beam": u.beam * s.slot_time,
                      "energy": float(energy_unit)}
        t0 = time.perf_counter()
        self._build()
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------- the NLP
    def _build(self) -> None:
        s, U = self.scenario, self.units
        K, M, N = self.K, self.M, self.N
        q = ca.SX.sym("q", 2, N)  # hover points / span
        full_duplex = self.simultaneous
        if full_duplex:  # one part: the beam on and the uploads on (X~ = d_s X, e = d_s P)
            dw = du = ca.SX.sym("ds", N)  # simultaneous parts / slot time
        else:
            dw = ca.SX.sym("dw", N)  # WPT parts / slot time
            du = ca.SX.sym("du", N)  # upload parts / slot time
        tf = ca.SX.sym("t", N + 1)  # flights / t_move
        R = self.rank
        S = ca.SX.sym("S", 2 * M, R * N)  # beam factors: X~[n] / beam = S_n S_n^T (embedded)
        e = ca.SX.sym("e", K, N)  # upload energies / device unit
        coef = channel_coefficients(s)
        a = coef.gain / coef.noise  # (N, K), 1/W: SINR per W of the silent UAV
        G = real_embedding(coef.harvest)  # (N, K, 2M, 2M)
        if full_duplex:  # interference of (9) per noise, in slot times per beam unit
            D = real_embedding(coef.interference)
            interference_ratio = U["beam"] / U["slot"] / coef.noise  # (N, K)
        devices = s.devices / U["length"]
        L2 = (s.L / U["length"]) ** 2
        power_unit = U["device"] / U["slot"]  # W of e / du
        harvest_ratio = s.eta * U["beam"] / U["device"] / U["length"] ** 2
        flight_par = _flight_parameters(s)
        full = ca.horzcat(ca.DM(s.q_start / U["length"]), q, ca.DM(s.q_end / U["length"]))
        bits, causality, p_max, wpt = [], [], [], 0
        stored = ca.SX.zeros(K, 1)
        for n in range(N):
            Sn = S[:, n * R:(n + 1) * R]
            diff = ca.repmat(q[:, n], 1, K) - ca.DM(devices.T)
            r = 1.0 / (L2 + ca.sum1(diff**2).T)  # path gain (1) in 1/span^2, (K,)
            floor = ca.fmax(du[n], PART_FLOOR_UNITS)
            c = ca.DM(a[n]) * r * power_unit / U["length"] ** 2  # SINR per e / du
            if full_duplex:  # SINR (9) = c e / (d_s + tr(D_k X~) / noise), a perspective
                interference = ca.vertcat(*[
                    interference_ratio[n, k] * ca.sum1(ca.sum2(Sn * ca.mtimes(ca.DM(D[n, k]),
                                                                              Sn)))
                    for k in range(K)])
                rate = floor * ca.log1p(c * e[:, n] / (floor + interference)) / math.log(2.0)
            else:
                rate = floor * ca.log1p(c * e[:, n] / floor) / math.log(2.0)
            bits.append(s.B * U["slot"] * rate / ca.DM(s.R))
            quad = ca.vertcat(*[ca.sum1(ca.sum2(Sn * ca.mtimes(ca.DM(G[n, k]), Sn)))
                                for k in range(K)])
            stored = stored + harvest_ratio * r * quad - e[:, n]
            causality.append(stored)
            trace = ca.sumsqr(Sn)
            p_max.append((1.0 + s.kappa) * trace * U["beam"] / (s.p_max * U["slot"]) - dw[n])
            wpt = wpt + (1.0 + s.kappa) * trace * U["beam"]
        steps = full[:, 1:] - full[:, :-1]
        step2 = ca.sum1(steps**2)  # (1, N + 1), span^2
        flights = 0
        speed = []
        for n in range(N + 1):
            d2 = (step2[n] + STEP_SMOOTHING) * U["length"] ** 2  # m^2
            t = tf[n] * U["flight"]
            flights = flights + s.propulsion.casadi_flight_energy(d2, t, flight_par)
            speed.append((step2[n] * U["length"] ** 2 - (s.v_max * t) ** 2)
                         / (s.v_max * U["flight"]) ** 2)
        hover_seconds = U["slot"] * (ca.sum1(dw) if full_duplex
                                     else ca.sum1(dw) + ca.sum1(du))
        hover = float(s.propulsion.hover_power(s)) * hover_seconds
        energy = hover + flights + wpt  # J
        mission = hover_seconds + U["flight"] * ca.sum1(tf)
        cap = max(s.mission_time_cap, U["slot"])
        rows = {
            "bits": sum(bits[1:], bits[0]),  # (K,), >= 1
            "causality": ca.vertcat(*causality),  # (N K,), >= 0
            "p_max": ca.vertcat(*p_max),  # (N,), <= 0
            "speed": ca.vertcat(*speed),  # (N + 1,), <= 0
            "mission": mission / cap,  # <= T_max / cap
        }
        lower = {"bits": np.ones(K), "causality": np.zeros(N * K), "p_max": -np.inf * np.ones(N),
                 "speed": -np.inf * np.ones(N + 1), "mission": [-np.inf]}
        upper = {"bits": np.inf * np.ones(K), "causality": np.inf * np.ones(N * K),
                 "p_max": np.zeros(N), "speed": np.zeros(N + 1),
                 "mission": [s.mission_time_cap / cap]}
        if s.battery_wh is not None:
            rows["battery"] = energy / s.battery_joules
            lower["battery"], upper["battery"] = [-np.inf], [1.0]
        if self.pinned:  # every slot T/N (alpha free inside it), every flight t_move
            rows["grid"] = dw if full_duplex else dw + du
            lower["grid"] = upper["grid"] = np.ones(N)
        self.g = ca.vertcat(*rows.values())
        self.lbg = np.concatenate([np.asarray(lower[k], float) for k in rows])
        self.ubg = np.concatenate([np.asarray(upper[k], float) for k in rows])
        durations = {"ds": dw} if full_duplex else {"dw": dw, "du": du}
        self.parts = {"q": q, **durations, "t": tf, "S": S, "e": e}
        self.x = ca.vertcat(*[ca.vec(v) for v in self.parts.values()])
        self.sizes = {k: v.numel() for k, v in self.parts.items()}
        lbx = {"q": -np.inf, "dw": 0.0, "du": 0.0, "ds": 0.0, "t": FLIGHT_FLOOR_UNITS,
               "S": -np.inf, "e": 0.0}
        self.lbx = np.concatenate([np.full(self.sizes[k], lbx[k]) for k in self.parts])
        self.ubx = np.full(self.x.numel(), np.inf)
        if self.pinned:
            at = sum(self.sizes[k] for k in ("q", *self.duration_parts))
            self.lbx[at:at + N + 1] = self.ubx[at:at + N + 1] = 1.0
        self.f = energy / U["energy"]
        self._solvers: dict[tuple[int | None, bool], Any] = {}

    # ------------------------------------------------------------- decisions
    def encode(self, q: np.ndarray, P: np.ndarray, X: np.ndarray, durations: np.ndarray,
               flight_times: np.ndarray) -> np.ndarray:
        """The vector x of a physical decision: hover points q (N, 2) m, powers P (N, K) W,
        beams X (N, M, M) W, durations (N, 3) s, flight times (N + 1,) s."""
        U = self.units
        if self.simultaneous:
            dw = du = np.maximum(durations[:, 1], 0.0)
        else:
            dw = np.maximum(durations[:, 0], 0.0)
            du = np.maximum(durations[:, 2], 0.0)
        Xs = dw[:, None, None] * np.asarray(X, complex) / U["beam"]  # X~ in beam units
        blocks = []
        for n in range(self.N):
            w, V = np.linalg.eigh(0.5 * (Xs[n] + Xs[n].conj().T))
            F = V * np.sqrt(np.maximum(w, 0.0))[None, :]  # X~ = F F^H
            if self.rank < self.M:  # the leading columns, with the rest's trace on them
                kept = F[:, ::-1][:, :self.rank]
                total, part = np.sum(np.maximum(w, 0.0)), np.sum(np.abs(kept) ** 2)
                F = kept * (math.sqrt(total / part) if part > 0 else 1.0)
            blocks.append(np.vstack([F.real, F.imag]))
        S = np.hstack(blocks)
        e = (du[:, None] * np.maximum(P, 0.0) / U["device"]).T
        parts = {"q": np.asarray(q, float).T / U["length"], "dw": dw / U["slot"],
                 "du": du / U["slot"], "ds": dw / U["slot"],
                 "t": np.maximum(flight_times / U["flight"], FLIGHT_FLOOR_UNITS), "S": S,
                 "e": e}
        return np.concatenate([np.ravel(parts[k], order="F") for k in self.parts])

    def decode(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The physical decision of x: q, P, X, alpha, durations, flight_times (evaluator
        units; a part of zero length carries no P or X)."""
        U, K, M, N = self.units, self.K, self.M, self.N
        out, start = {}, 0
        R = self.rank
        shapes = {"q": (2, N), "dw": (N,), "du": (N,), "ds": (N,), "t": (N + 1,),
                  "S": (2 * M, R * N), "e": (K, N)}
        for k in self.parts:
            size = self.sizes[k]
            out[k] = np.reshape(x[start:start + size], shapes[k], order="F")
            start += size
        full_duplex = self.simultaneous
        if full_duplex:
            dw = du = np.maximum(out["ds"], 0.0) * U["slot"]
        else:
            dw = np.maximum(out["dw"], 0.0) * U["slot"]
            du = np.maximum(out["du"], 0.0) * U["slot"]
        S = out["S"]
        X = np.zeros((N, M, M), complex)
        for n in range(N):
            F = S[:M, n * R:(n + 1) * R] + 1j * S[M:, n * R:(n + 1) * R]
            if dw[n] > 0:
                X[n] = F @ F.conj().T * U["beam"] / dw[n]
        peak = (1.0 + self.scenario.kappa) * np.real(np.einsum("nii->n", X))
        over = peak > self.scenario.p_max  # round-off of X~ / d_w at an active P_max row
        X[over] *= (self.scenario.p_max / peak[over])[:, None, None]
        e = np.maximum(out["e"].T, 0.0) * U["device"]
        P = np.where(du[:, None] > 0, e / np.where(du > 0, du, 1.0)[:, None], 0.0)
        if full_duplex:
            alpha, durations = None, np.column_stack([np.zeros(N), dw, np.zeros(N)])
        else:
            slot = dw + du
            alpha = np.where(slot > 0, dw / np.where(slot > 0, slot, 1.0), 0.0)
            durations = np.column_stack([dw, np.zeros(N), du])
        return {"q": out["q"].T * U["length"], "P": P, "X": X, "alpha": alpha,
                "durations": durations,
                "flight_times": np.maximum(out["t"], 0.0) * U["flight"]}

    def solver(self, max_iter: int | None = None, warm: bool = False) -> Any:
        """The IPOPT solver of this NLP with an iteration cap (built once per cap), with
        :data:`WARM_IPOPT_OPTIONS` when ``warm``."""
        key = (max_iter, bool(warm))
        if key not in self._solvers:
            t0 = time.perf_counter()
            opts = {**FREE_IPOPT_OPTIONS, **(WARM_IPOPT_OPTIONS if warm else {})}
            if max_iter is not None:
                opts["max_iter"] = int(max_iter)
            self._solvers[key] = ca.nlpsol(
                "free_durations", "ipopt", {"x": self.x, "f": self.f, "g": self.g},
                {"print_time": False, "error_on_fail": False,
                 **{"ipopt." + k: v for k, v in opts.items()}})
            self.build_time += time.perf_counter() - t0
        return self._solvers[key]

    def solve(self, x0: np.ndarray, max_iter: int | None = None,
              warm: bool = False) -> tuple[dict, dict]:
        """One IPOPT run from x0: (the decoded decision, the run's stats)."""
        solver = self.solver(max_iter, warm)
        t0 = time.perf_counter()
        res = solver(x0=x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        stats = solver.stats()
        x = np.asarray(res["x"]).ravel()
        g = np.asarray(res["g"]).ravel()
        violation = float(np.max(np.maximum(0.0, np.maximum(self.lbg - g, g - self.ubg)),
                                 initial=0.0))
        stats = {"return_status": stats.get("return_status", ""),
                 "success": bool(stats.get("success", False)),
                 "iterations": int(stats.get("iter_count", 0)),
                 "solve_time": time.perf_counter() - t0, "x": x,
                 "merit": float(res["f"]) + MERIT_WEIGHT * violation}
        return self.decode(x), stats


def _fixed_counterpart(scenario: Scenario) -> Scenario:
    return scenario.replace(durations="fixed", T_max=None, battery_wh=None)


#: Screening of several starts: every start runs SCREEN_ITERATIONS iterations; the starts
#: that have not converged by then are ranked by their merit (scaled objective +
#: MERIT_WEIGHT x the largest scaled constraint violation) and the best SCREEN_KEEP of them
#: continue (up to START_ITERATIONS in all). Measured on the realistic preset at 1 Gbit,
#: seeds 0-4: 80 / 8 finds the best point of running every start to convergence on every
#: seed at half the time; 40 / 6 and 25 / 12 miss it on one or two seeds by 1-3 %; at
#: 0.25 Gbit, seed 0, 80 / 8 (and 80 / 16) end 2.3 % above the prototype, 120 / 8 and every
#: start to convergence 0.7 %.
SCREEN_ITERATIONS = 120
SCREEN_KEEP = 8
MERIT_WEIGHT = 10.0
#: Most device orders of the fly-hover starts (the shortest tours first; K! for K <= 4).
MAX_ORDERS = 24
#: Iteration cap of each of several starts (or ``max_iter`` of the options, if lower; a
#: single start gets ``max_iter``, default IPOPT's 3000): measured on the
#: realistic preset, seeds 0-4, the starts that reach the best point take 50-230 iterations,
#: and a start that needs more than 500 ends elsewhere.
START_ITERATIONS = 500


def starts(scenario: Scenario, fixed: Solution | None = None,
           power: float | None = None, design: Design | str = "half-duplex"
           ) -> list[tuple[str, dict]]:
    """Starts of the free NLP: the fixed-duration solution ``fixed`` on its grid (scaled into
    T_max when the grid is longer; none without ``fixed``), then, for a UAV that pays for
    hovering, fly-hover starts:
    the hover points at the devices in a tour order (``pairs``: slots 2i, 2i + 1 above the
    i-th device of the order; ``cycle``: slot n above device order[n mod K]), every slot a
    third of T/N of WPT and of upload, a full-power isotropic beam, the device power
    ``power`` (W; default the fixed solution's median power), flights at 0.9 v_max. The
    free optimum is far from the grid (it hovers where a slot's channel is best, issue 27),
    and which tour reaches it depends on the
    draw: measured on the realistic preset, seeds 0-4, the best of these starts is within
    1e-6 of a 40-start prototype on every seed, the fixed-grid start alone 2-13 % above."""
    cap = scenario.mission_time_cap
    out = []
    if fixed is not None:
        rep = fixed.report
        D, t = rep.durations.copy(), rep.flight_times.copy()
        total = D.sum() + t.sum()
        if total > cap:
            D, t = D * cap / total, t * cap / total
        out.append(("fixed-grid", {"q": fixed.q, "P": fixed.P, "X": fixed.X, "durations": D,
                                   "flight_times": t}))
    if scenario.propulsion.hover_power(scenario) <= 0:
        return out  # hovering is free: the grid's structure is the optimum's (7.5)
    K, M, N = scenario.shape
    X = np.repeat(((scenario.p_max / (1.0 + scenario.kappa) / M) * np.eye(M))[None], N,
                  axis=0).astype(complex)
    if power is None:
        positive = fixed.P[fixed.P > 0] if fixed is not None else np.zeros(0)
        power = float(np.median(positive)) if positive.size else 1e-3
    P = np.full((N, K), float(power))
    Ds = np.zeros((N, 3))
    if as_design(design).free_duration_form == "simultaneous":  # two thirds of T/N
        Ds[:, 1] = 2.0 * scenario.slot_time / 3.0
    else:
        Ds[:, 0] = Ds[:, 2] = scenario.slot_time / 3.0
    for order in tour_orders(scenario, MAX_ORDERS):
        for layout in TOUR_LAYOUTS:
            q = tour_hover_points(scenario, order, layout)
            lengths = flight_lengths(scenario, q)
            tf = np.maximum(lengths / (0.9 * scenario.v_max), 0.05 * scenario.t_move)
            Dn = Ds.copy()
            mission = Dn.sum() + tf.sum()
            if mission > 0.9 * cap:
                Dn, tf = Dn * 0.9 * cap / mission, tf * 0.9 * cap / mission
            out.append((f"{layout} {''.join(map(str, order))}",
                        {"q": q, "P": P, "X": X, "durations": Dn, "flight_times": tf}))
    return out


def solve_free_durations(scenario: Scenario, fixed_solve: Callable[[Scenario], Solution],
                         options: JointOptions | None = None, *,
                         method: str = "joint-hd", design: Design | str = "half-duplex"
                         ) -> Solution:
    """Solve the half-duplex or the full-duplex design with free durations (module
    docstring).

    With a battery the NLP is first solved without its row: the objective is the energy the
    battery bounds, so a KKT point below the capacity is one of the NLP with the row (the
    row inactive), and the row costs the solve its convergence near the capacity (measured:
    the paper's scenario with a battery 1 % above its energy ended "failed" at the iteration
    cap with the row, "success" without). Only when that result is not ok is the NLP with
    the row solved (the fixed solve of the first pass reused), and the better of the two
    kept (:func:`casadi_uav.solution.better`); ``info["battery_row"]`` says which it is.

    Parameters
    ----------
    scenario : Scenario
        With ``durations == "free"`` and a harvester linear in the received power.
    fixed_solve : callable
        ``fixed_solve(fixed_scenario) -> Solution``: the design's solve of the same
        scenario with fixed durations (e.g. :func:`casadi_uav.joint.run.solve_joint_hd`, with
        its options and warm start), the first start.
    options : JointOptions, optional
        The free NLP uses :data:`FREE_IPOPT_OPTIONS` with the ``max_iter`` of its
        ``ipopt_options``.
    method : str
        Name of the results (``"joint-hd"``, ``"joint"``).
    design : Design or str
        "half-duplex" or "full-duplex" (:attr:`Design.free_duration_form` not None).

    Returns
    -------
    Solution
        Method ``method`` with ``durations`` and ``flight_times`` (and ``alpha``, half
        duplex); the best
        verified run over :func:`starts`; ``info["runs"]`` lists every run, and
        ``info["fixed_energy"]`` the energy of the fixed-duration solve (J) where it ran: the
        first start when hovering is free, else the fallback when no fly-hover start ends
        ok (it is not needed for them: measured, it costs 2-3.5 s of the solve).
    """
    options = JointOptions.coerce(options)
    if scenario.battery_wh is None:
        return _solve_free(scenario, fixed_solve, options, method, design)
    t0 = time.perf_counter()
    solved: dict[str, Solution] = {}

    def fixed_once(fixed_scenario: Scenario) -> Solution:
        """The fixed solve (the same scenario in both passes: no battery) once; the second
        pass gets it at no cost (0 iterations, 0 s build)."""
        if "fixed" in solved:
            return solved["fixed"].replace(iterations=0, build_time=0.0)
        solved["fixed"] = fixed_solve(fixed_scenario)
        return solved["fixed"]

    unbounded = _solve_free(scenario.replace(battery_wh=None), fixed_once, options, method,
                            design)
    first = unbounded.replace(scenario=scenario, info={**unbounded.info, "battery_row": False})
    if first.ok:
        return first
    second = _solve_free(scenario, fixed_once, options, method, design)
    second = second.replace(info={**second.info, "battery_row": True})
    best = better(first, second)
    return best.replace(iterations=first.iterations + second.iterations,
                        build_time=first.build_time + second.build_time,
                        solve_time=time.perf_counter() - t0)


def _solve_free(scenario: Scenario, fixed_solve: Callable[[Scenario], Solution],
                options: JointOptions, method: str, design: Design | str) -> Solution:
    """:func:`solve_free_durations` of one NLP: with the battery row when ``scenario`` has
    a battery."""
    t0 = time.perf_counter()
    hover = float(scenario.propulsion.hover_power(scenario))
    fixed, fixed_time = None, 0.0

    def run_fixed() -> Solution:
        nonlocal fixed, fixed_time
        started = time.perf_counter()
        fixed = fixed_solve(_fixed_counterpart(scenario))
        fixed_time = time.perf_counter() - started
        return fixed

    grid_start = None  # the fixed solve on the grid, once it has run (a start, and a candidate)
    if hover > 0:  # the fly-hover starts first; the fixed solve only if none of them is ok
        # no upload in the start (measured: the fixed solve's median power, 1e-18 W on some
        # draws, found better tours on the realistic preset than the NLP's typical power)
        candidates = starts(scenario, power=0.0, design=design)
        energy_unit = hover * scenario.T  # the fixed grid's hover energy, J
    else:
        candidates = starts(scenario, run_fixed(), design=design)
        first = grid_start = candidates[0][1]
        energy_unit = Solution(scenario, method, first["q"], first["P"], first["X"],
                               alpha=fixed.alpha, durations=first["durations"],
                               flight_times=first["flight_times"]).energy
    nlp = FreeDurationNLP(scenario, energy_unit=max(energy_unit, 1e-12),
                          rank=FREE_BEAM_RANK[as_design(design).free_duration_form],
                          design=design)
    max_iter = dict(options.ipopt_options).get("max_iter")
    best, best_name, runs = None, "", []
    full_cap = min(max_iter or START_ITERATIONS, START_ITERATIONS)
    if len(candidates) == 1:
        screen_cap, full_cap = None, max_iter
    else:
        screen_cap = min(SCREEN_ITERATIONS, full_cap)

    def judge(name: str, decision: dict, stats: dict, previous: int = 0) -> None:
        nonlocal best, best_name
        sol = Solution(scenario, method, decision["q"], decision["P"], decision["X"],
                       converged=stats["success"], solver_status=stats["return_status"],
                       iterations=stats["iterations"], solve_time=stats["solve_time"],
                       alpha=decision["alpha"], durations=decision["durations"],
                       flight_times=decision["flight_times"])
        runs.append({"start": name, "status": sol.status, "energy": sol.energy,
                     "iterations": previous + stats["iterations"],
                     "solve_time": stats["solve_time"], "ipopt": stats["return_status"]})
        if best is None or better(best, sol) is sol:
            best, best_name = sol, name

    pending = []
    for name, start in candidates:
        x0 = nlp.encode(start["q"], start["P"], start["X"], start["durations"],
                        start["flight_times"])
        decision, stats = nlp.solve(x0, screen_cap if screen_cap is not None else full_cap)
        if stats["success"] or screen_cap is None or stats["iterations"] < screen_cap:
            judge(name, decision, stats)  # finished (converged or stopped) in the screening
        else:
            pending.append((stats["merit"], name, stats))
    pending.sort(key=lambda item: item[0])
    for _, name, screened in pending[:SCREEN_KEEP]:
        decision, stats = nlp.solve(screened["x"], max(full_cap - screen_cap, 1))
        stats["solve_time"] += screened["solve_time"]
        judge(name, decision, stats, screened["iterations"])
    if best is None and pending:  # (every start screened out: the best merit's iterate)
        _, name, screened = pending[0]
        judge(name, nlp.decode(screened["x"]), screened)
    if fixed is None and (best is None or not best.ok):  # the fixed grid as the fallback
        name, grid_start = starts(scenario, run_fixed(), design=design)[0]
        decision, stats = nlp.solve(nlp.encode(grid_start["q"], grid_start["P"],
                                               grid_start["X"], grid_start["durations"],
                                               grid_start["flight_times"]), max_iter)
        judge(name, decision, stats)
    if grid_start is not None:  # the start itself: a verified fixed solve is never lost to
        # IPOPT runs that end elsewhere (the result is then the grid, status "feasible")
        judge("fixed-grid start", {**grid_start, "alpha": fixed.alpha},
              {"success": False, "return_status": "Not_Run (the fixed-grid start itself)",
               "iterations": 0, "solve_time": 0.0})
    info = {"start": best_name, "runs": runs, "mission_time": best.report.mission_time}
    if fixed is not None:
        info.update(fixed_energy=fixed.energy, fixed_status=fixed.status,
                    fixed_solve_time=fixed_time)
    return best.replace(info={**best.info, **info},
                        iterations=(fixed.iterations if fixed is not None else 0)
                        + sum(r["iterations"] for r in runs),
                        build_time=(fixed.build_time if fixed is not None else 0.0)
                        + nlp.build_time,
                        solve_time=time.perf_counter() - t0)
