"""cvxpy builders of the convex sub-problems of Algorithm 1 (Section IV) and their surrogates.

Every builder is constructed ONCE per run with cvxpy ``Parameter`` objects (DPP, checked with
``problem.is_dcp(dpp=True)``) and re-solved by updating parameter values; products of two
parameters are precomputed in NumPy, so the compiled problem data are reused.

* :class:`PowerBeamSDP`       loop 1, problem (19) in (P, X, t, e) for a fixed trajectory: an SDP
  (X[n] Hermitian PSD) with exponential cones for the rate (15a).
* :class:`TrajectorySOCP`     loop 2, problem (24) in (q, r, f) for fixed (P, X): an SOCP with
  exponential cones for the bits (14a) (log(1 + a r) is concave in r).
* :class:`UniformStartFeasibility`  the second "(24)" of Sec. IV-C: min 0 s.t. (16), (17), (15c),
  (14b) with the uniform SINR t fixed, which makes (16) linear.
* :class:`ScheduleRestriction`  the phase-1 start used when the uniform start is infeasible
  (docs/formulation.md, section 6, item 6): a convex restriction of the fixed-trajectory
  problem with the interference-plus-noise of (9) fixed to a budget per slot (see its docstring).

Conventions shared by all builders (deviations from the paper, one line each):

* objectives are energies in J: loop 1 minimises (T/N) sum_n P_wpt[n] (the paper's (19) omits the
  factor T/N, docs/formulation.md, section 6, item 3; same minimiser);
* loop 2 minimises sum_{n=0}^{N} E_p[n]: the paper's (24) sums from n = 1, which omits the first
  flight q_ui -> q[1], but E_p[0] depends on q[1] (it is part of (14)), so it is included;
* bits are demanded with a relative safety margin ``BITS_MARGIN`` (R_k (1 + 1e-7)) and the
  stored energy of (14b) must be >= ``ENERGY_MARGIN`` = 1e-6 J, so that the accuracy of the
  cone solver (often "AlmostSolved", ~1e-7) does not show up as a violation at the
  evaluator's 1e-6.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .channel import ChannelCoefficients
from .scenario import Scenario

__all__ = [
    "BITS_MARGIN",
    "SINR_FLOOR",
    "ENERGY_MARGIN",
    "SubproblemResult",
    "PowerBeamSDP",
    "TrajectorySOCP",
    "UniformStartFeasibility",
    "ScheduleRestriction",
    "bilinear_taylor",
    "bilinear_upper_bound",
    "bilinear_upper_bound_linear",
    "inverse_lower_bound",
    "interference_plus_noise",
    "harvest_trace",
    "interference_cap",
    "uniform_sinr",
    "solver_options",
    "fallback_options",
    "margins_for",
]

#: Relative safety margin on the bits: the sub-problems demand R_k (1 + BITS_MARGIN).
BITS_MARGIN = 1e-7
#: Safety margin on the stored energy of (14b) in the sub-problems, J (cone-solver accuracy is
#: ~1e-7 J when Clarabel ends "AlmostSolved"; the evaluator's tolerance is 1e-6 J).
ENERGY_MARGIN = 1e-6
#: Below this SINR a slot counts as "not uploading" for the conservative surrogate of (16): the
#: AM-GM bound needs t_bar > 0, so the interference-cap bound is used instead.
SINR_FLOOR = 1e-7

#: cvxpy status strings that count as a solved sub-problem.
_SOLVED = ("optimal", "optimal_inaccurate")


def solver_options(solver: str) -> dict:
    """Keyword arguments of ``problem.solve`` for a supported solver.

    Parameters
    ----------
    solver : str
        ``"CLARABEL"`` (default of the project) or ``"SCS"``.

    Returns
    -------
    dict
        Clarabel: its defaults (1e-8 on gap and feasibility; tighter settings were tried and
        made it stall at worse points, "AlmostSolved"); SCS: eps 1e-8, at most 50000
        iterations (SCS is first order: expect violations near 1e-6; ``evaluate`` judges).
    """
    name = solver.upper()
    if name == "CLARABEL":
        # warm_start=False: a fresh Clarabel instance per solve. Re-using the cached instance
        # (cvxpy's default) keeps the first data's equilibration and was seen to end in
        # "AlmostSolved" on later parameter values; fresh instances also make every solve
        # independent of the history (same inputs, same outputs).
        return {"solver": cp.CLARABEL, "warm_start": False}
    if name == "SCS":
        return {"solver": cp.SCS, "eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 50000,
                "warm_start": False}
    raise ValueError(f"solver {solver!r} is not supported; use 'CLARABEL' or 'SCS'")


# --------------------------------------------------------------------------- surrogates (NumPy)
def bilinear_taylor(t, e, t_bar, e_bar):
    """First-order Taylor form of t e at (t_bar, e_bar), the right side of (18) and (23).

    t_bar e_bar + e_bar (t - t_bar) + t_bar (e - e_bar). NOT a bound in either direction
    (docs/formulation.md, section 6, item 5): t e - taylor = (t - t_bar)(e - e_bar) takes
    both signs.

    Parameters
    ----------
    t, e : array_like
        The two factors (broadcast together). In (18): SINR t (dimensionless) and the
        denominator e of (9), W; in (23): path gain r, 1/m^2, and f = L^2 + d^2, m^2.
    t_bar, e_bar : array_like
        Expansion point, same units as ``t`` and ``e``.

    Returns
    -------
    ndarray
        The Taylor form, units of t e (W in (18), dimensionless in (23)).
    """
    t, e, t_bar, e_bar = map(np.asarray, (t, e, t_bar, e_bar))
    return t_bar * e_bar + e_bar * (t - t_bar) + t_bar * (e - e_bar)


def bilinear_upper_bound(t, e, t_bar, e_bar):
    """Convex UPPER bound of t e: (c t^2 + e^2 / c) / 2 with c = e_bar / t_bar (formulation.md 3.3).

    Bound direction: t e <= (c t^2 + e^2/c)/2 for every real t, e and c > 0, because the
    difference is (sqrt(c) t - e / sqrt(c))^2 / 2 >= 0; equality at e = c t, in particular at
    (t_bar, e_bar). So P r g >= bound implies (16), P r g >= t e (conservative). Needs
    t_bar, e_bar > 0.

    Parameters
    ----------
    t : array_like
        SINR of (9), dimensionless.
    e : array_like
        Denominator of (9) (interference plus noise), W.
    t_bar, e_bar : array_like
        Expansion point (> 0), same units as ``t`` and ``e``.

    Returns
    -------
    ndarray
        The upper bound of t e, W.
    """
    t, e, t_bar, e_bar = map(np.asarray, (t, e, t_bar, e_bar))
    c = e_bar / t_bar
    return 0.5 * (c * t**2 + e**2 / c)


def bilinear_upper_bound_linear(t, e_cap):
    """Linear UPPER bound of t e for t >= 0 and e <= e_cap: t e <= e_cap t.

    Used for (16) in slots with t_bar < ``SINR_FLOOR`` (no upload), where the AM-GM bound of
    :func:`bilinear_upper_bound` is undefined; tight at t = 0, so P = 0, t = 0 stays feasible.
    ``e_cap`` is :func:`interference_cap` (a true upper bound on the denominator of (9)).
    """
    return np.asarray(e_cap) * np.asarray(t)


def inverse_lower_bound(f, f_bar):
    """Tangent (affine) LOWER bound of 1/f at f_bar > 0: 1/f >= 2/f_bar - f/f_bar^2.

    Bound direction: 1/f is convex on f > 0, so it lies above its tangent; equality at
    f = f_bar. Hence r <= 2/f_bar - f/f_bar^2 implies r <= 1/f, i.e. (21) r f <= 1
    (conservative). With r_bar = 1/f_bar this is exactly (23) (f_bar r + r_bar f <= 2).

    Parameters
    ----------
    f : array_like
        L^2 + ||q - q_k||^2 of (22), m^2 (> 0).
    f_bar : array_like
        Expansion point (> 0), m^2.

    Returns
    -------
    ndarray
        The lower bound of 1/f (a path gain, eq. (1)), 1/m^2.
    """
    f, f_bar = np.asarray(f), np.asarray(f_bar)
    return 2.0 / f_bar - f / f_bar**2


# --------------------------------------------------------------------------- NumPy helpers
def interference_plus_noise(coeffs: ChannelCoefficients, X: np.ndarray) -> np.ndarray:
    """Denominator of (9), c_k[n] + trace(D_k[n] X[n]), shape (N, K), W."""
    return coeffs.noise + np.real(np.einsum("nkij,nji->nk", coeffs.interference, X))


def harvest_trace(coeffs: ChannelCoefficients, X: np.ndarray) -> np.ndarray:
    """trace(G_k[n] X[n]): harvested power (11) before the factor eta r_k[n].

    Parameters
    ----------
    coeffs : ChannelCoefficients
        :func:`casadi_uav.channel.channel_coefficients` of the scenario (harvest matrices G).
    X : ndarray, shape (N, M, M), complex
        Energy-signal covariances, W.

    Returns
    -------
    ndarray, shape (N, K)
        trace(G_k[n] X[n]), W per unit path gain; eta r_k[n] times it is the harvested
        power of (11), W.
    """
    return np.real(np.einsum("nkij,nji->nk", coeffs.harvest, X))


def interference_cap(scenario: Scenario, coeffs: ChannelCoefficients) -> np.ndarray:
    """Upper bound of the denominator of (9) under (15c), shape (N, K), W.

    trace(D X) <= lambda_max(D) trace X and (1 + kappa) trace X <= P_max (15c), so
    c + trace(D X) <= c + lambda_max(D) P_max / (1 + kappa).
    """
    lam = np.linalg.eigvalsh(coeffs.interference)[..., -1]
    return coeffs.noise + lam * scenario.p_max / (1.0 + scenario.kappa)


def uniform_sinr(scenario: Scenario) -> np.ndarray:
    """Uniform initial SINR of Sec. IV-C: sum_n (T/N) B log2(1 + t) = R_k, shape (K,).

    t_k = 2^(R_k (1 + BITS_MARGIN) / (T B)) - 1 (with the bits margin of this module); +inf
    when that overflows (a demand far beyond T B bits: the start problem then has no data a
    cone solver accepts, and the start falls back to phase 1).
    """
    with np.errstate(over="ignore"):
        return np.expm1(scenario.R * (1.0 + BITS_MARGIN) * math.log(2.0)
                        / (scenario.T * scenario.B))


def _coefficient_rows(A: np.ndarray) -> np.ndarray:
    """Rows [vec Re A_k, vec Im A_k] (row-major) so that trace(A_k X) = row_k @ xvec(X).

    For Hermitian A and X: trace(A X) = sum_ij A_ij conj(X_ij) = <Re A, Re X> + <Im A, Im X>.
    """
    K = A.shape[0]
    return np.concatenate([np.real(A).reshape(K, -1), np.imag(A).reshape(K, -1)], axis=1)


@dataclass
class SubproblemResult:
    """Outcome of one conic solve.

    Attributes
    ----------
    status : str
        cvxpy status (``"optimal"``, ``"infeasible"``, ``"solver_error"``, ...).
    solved : bool
        True for ``optimal`` / ``optimal_inaccurate``.
    objective : float
        Sub-problem objective, J (NaN if not solved).
    wall_time : float
        Wall time of the ``solve`` call, s.
    values : dict of str to ndarray
        Variable values (empty if not solved).
    compile_time : float
        Of ``wall_time``, cvxpy's compilation of the last attempt, s: the canonicalisation on
        a problem's first solve, only the parameter update (DPP) on later ones. NaN if unknown.
    solver_time : float
        Of ``wall_time``, the conic solver's own time of the last attempt, s (NaN if unknown).
    """

    status: str
    solved: bool
    objective: float
    wall_time: float
    values: dict
    compile_time: float = float("nan")
    solver_time: float = float("nan")


def fallback_options(options: dict) -> list[dict]:
    """Retry settings tried in order when a solve ends in a solver error or an inaccurate
    infeasibility certificate: Clarabel with a shorter maximal step (0.9), then without
    equilibration, then with 1000 instead of 200 iterations. Nothing is loosened: the same
    tolerances, and ``evaluate`` judges the point.
    """
    if options.get("solver") != cp.CLARABEL:
        return []
    return [dict(options, max_step_fraction=0.9), dict(options, equilibrate_enable=False),
            dict(options, max_iter=1000)]


def _solve(problem: cp.Problem, options: dict, variables: dict, first: int = 0
           ) -> SubproblemResult:
    start = time.perf_counter()
    attempts = [options, *fallback_options(options)][first:] or [options]
    attempt = 0
    for attempt in range(len(attempts)):  # noqa: B007 - attempt is reported below
        try:
            with warnings.catch_warnings():  # "inaccurate" is recorded in the status instead
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                # cvxpy's own complex2real step warns for 1 x 1 Hermitian variables (M = 1)
                warnings.filterwarnings("ignore", message="Initializing a Constant with a nest")
                problem.solve(**attempts[attempt])
            status = str(problem.status)
        except cp.error.SolverError as exc:
            status = f"solver_error: {exc}"
        except ValueError as exc:  # cvxpy refuses NaN/inf data (e.g. an overflowing start)
            status = f"invalid_data: {exc}"
            break
        if status in _SOLVED or status == "infeasible":  # a clean certificate is believed
            break
    if attempt + first > 0:
        status = f"{status} (retry {attempt + first})"
    wall = time.perf_counter() - start
    solved = status.split(" ")[0] in _SOLVED
    values = {}
    if solved:
        values = {name: np.array(var.value) for name, var in variables.items()}
        if any(not np.all(np.isfinite(v)) for v in values.values()):
            solved, status, values = False, "nan_solution", {}
    objective = float(problem.value) if solved else float("nan")
    compile_time = getattr(problem, "compilation_time", None)
    stats = problem.solver_stats if problem.status is not None else None
    solver_time = getattr(stats, "solve_time", None) if stats is not None else None
    return SubproblemResult(status=status, solved=solved, objective=objective, wall_time=wall,
                            values=values,
                            compile_time=float("nan") if compile_time is None
                            else float(compile_time),
                            solver_time=float("nan") if solver_time is None
                            else float(solver_time))


class _BeamBlock:
    """Variables P (N, K) >= 0 and X[n] Hermitian PSD, with the affine expressions of (9)-(15c).

    ``den`` is the denominator of (9) (left side of (17)), ``harvest_tr`` is trace(G X) of (11),
    ``wpt_energy`` is (T/N) sum_n P_wpt[n] of (13)-(14), J; ``constraints`` holds X >> 0 and
    (15c).
    """

    def __init__(self, scenario: Scenario, coeffs: ChannelCoefficients):
        N, K, M = scenario.N, scenario.K, scenario.M
        self.P = cp.Variable((N, K), nonneg=True, name="P")
        self.X = [cp.Variable((M, M), hermitian=True, name=f"X{n}") for n in range(N)]
        xvec = [cp.hstack([cp.vec(cp.real(Xn), order="C"), cp.vec(cp.imag(Xn), order="C")])
                for Xn in self.X]
        den_rows, harvest_rows = [], []
        for n in range(N):
            den_rows.append(_coefficient_rows(coeffs.interference[n]) @ xvec[n])
            harvest_rows.append(_coefficient_rows(coeffs.harvest[n]) @ xvec[n])
        self.den = coeffs.noise + cp.vstack(den_rows)
        self.harvest_tr = cp.vstack(harvest_rows)
        trace = cp.hstack([cp.real(cp.trace(Xn)) for Xn in self.X])
        self.wpt_power = (1.0 + scenario.kappa) * trace  # (13)
        self.wpt_energy = scenario.slot_time * cp.sum(self.wpt_power)
        self.constraints = [Xn >> 0 for Xn in self.X]
        self.constraints.append(self.wpt_power <= scenario.p_max)  # (15c)

    def causality(self, scenario: Scenario, eta_r: cp.Parameter, floor=ENERGY_MARGIN
                  ) -> cp.Constraint:
        """(14b): cumulative (T/N)(eta r trace(G X) - P) >= floor (default ENERGY_MARGIN), J."""
        dt = scenario.slot_time
        return (cp.cumsum(dt * (cp.multiply(eta_r, self.harvest_tr) - self.P), axis=0)
                >= floor)

    def values(self) -> tuple[np.ndarray, np.ndarray]:
        X = np.array([Xn.value for Xn in self.X], dtype=complex)
        return np.array(self.P.value, float), X


def _bits_rhs(scenario: Scenario) -> np.ndarray:
    """R_k (1 + BITS_MARGIN) ln 2 / ((T/N) B): right side of (15a)/(14a) in nats per slot sum."""
    return scenario.R * (1.0 + BITS_MARGIN) * math.log(2.0) / (scenario.slot_time * scenario.B)


def margins_for(scenario: Scenario, bits=None, stored=None) -> tuple[np.ndarray, np.ndarray]:
    """Right sides of (14a) (nats, per device) and of (14b) (J, per slot and device).

    Default: R_k (1 + BITS_MARGIN) and ENERGY_MARGIN. Given the current iterate's true
    ``bits`` (K,) and ``stored`` energy (N, K), each margin is lowered to what the iterate has
    (never below R_k, resp. 0), so the current iterate stays feasible for the next
    sub-problem: this is what makes the conservative descent monotone despite the margins.
    """
    bits_target = scenario.R * (1.0 + BITS_MARGIN)
    stored_floor = np.full((scenario.N, scenario.K), ENERGY_MARGIN)
    if bits is not None:
        bits_target = np.maximum(scenario.R, np.minimum(bits_target, bits))
    if stored is not None:
        stored_floor = np.maximum(0.0, np.minimum(stored_floor, stored))
    nats = bits_target * math.log(2.0) / (scenario.slot_time * scenario.B)
    return nats, stored_floor


def _check_dpp(problem: cp.Problem, name: str) -> None:
    if not problem.is_dcp(dpp=True):
        raise RuntimeError(f"{name} is not DPP; it would be recompiled at every solve")


# --------------------------------------------------------------------------- loop 1: (19)
class PowerBeamSDP:
    """Loop 1 of Algorithm 1: problem (19) in (P, X, t, e) for a fixed trajectory (an SDP).

    minimise (T/N) sum_n P_wpt[n]  s.t.  (15a) sum_n log(1 + t_k[n]) >= R_k ln2 / ((T/N) B),
    (17) c_k + trace(D_k X) <= e_k, (15c), (14b), X[n] >> 0, P, t, e >= 0, and a convex
    stand-in for (16) P r g >= t e:

    * ``variant="paper"``: (18) exactly as printed, P r g >= e_bar t + t_bar e - t_bar e_bar
      (not a bound, docs/formulation.md, section 6, item 5: iterates can be infeasible);
    * ``variant="conservative"``: P r g >= (c t^2 + e^2/c)/2, c = e_bar/t_bar
      (:func:`bilinear_upper_bound`) where t_bar >= ``SINR_FLOOR``, else P r g >= e_cap t
      (:func:`bilinear_upper_bound_linear`); both imply (16), so every solution is feasible.

    Parameters
    ----------
    scenario : Scenario
    coeffs : ChannelCoefficients
        :func:`casadi_uav.channel.channel_coefficients` of ``scenario``.
    variant : {"paper", "conservative"}
    solver : str
        See :func:`solver_options`.
    """

    def __init__(self, scenario: Scenario, coeffs: ChannelCoefficients, variant: str,
                 solver: str = "CLARABEL"):
        if variant not in ("paper", "conservative"):
            raise ValueError(f"variant {variant!r} must be 'paper' or 'conservative'")
        N, K = scenario.N, scenario.K
        self.scenario, self.coeffs, self.variant = scenario, coeffs, variant
        self.options = solver_options(solver)
        self.e_cap = interference_cap(scenario, coeffs)
        beam = _BeamBlock(scenario, coeffs)
        self.beam = beam
        self.signal_gain = cp.Parameter((N, K), nonneg=True, name="r_g")  # r_k[n] |z_k h_k|^2
        self.eta_r = cp.Parameter((N, K), nonneg=True, name="eta_r")  # eta r_k[n]
        self.bits_rhs = cp.Parameter(K, nonneg=True, name="bits_rhs")
        self.stored_floor = cp.Parameter((N, K), nonneg=True, name="stored_floor")
        cons = list(beam.constraints)
        cons.append(beam.causality(scenario, self.eta_r, self.stored_floor))  # (14b)
        if variant == "paper":
            self.t = cp.Variable((N, K), nonneg=True, name="t")
            self.e = cp.Variable((N, K), nonneg=True, name="e")
            self.e_bar = cp.Parameter((N, K), nonneg=True, name="e_bar")
            self.t_bar = cp.Parameter((N, K), nonneg=True, name="t_bar")
            self.te_bar = cp.Parameter((N, K), nonneg=True, name="t_bar_e_bar")
            t, e = self.t, self.e
            cons.append(cp.multiply(self.signal_gain, beam.P)
                        >= cp.multiply(self.e_bar, self.t)
                        + cp.multiply(self.t_bar, self.e) - self.te_bar)  # (18)
        else:
            # Scaled variables t = t_scale tau, e = e_scale eps (t_scale = t_bar, e_scale = e_bar
            # where uploading), so the surrogate row is O(1) at the expansion point:
            # AM-GM:  (r g / (t_bar e_bar)) P >= (tau^2 + eps^2) / 2  <=>  P r g >=
            #         (c t^2 + e^2/c)/2 with c = e_bar/t_bar;
            # linear: (r g / e_cap) P >= tau (t_scale = 1)  <=>  P r g >= e_cap t.
            # Without the scaling Clarabel stalls ("AlmostSolved") when t_bar is ~1e-4.
            self.tau = cp.Variable((N, K), nonneg=True, name="tau")
            self.eps = cp.Variable((N, K), nonneg=True, name="eps")
            self.t_scale = cp.Parameter((N, K), nonneg=True, name="t_scale")
            self.e_scale = cp.Parameter((N, K), nonneg=True, name="e_scale")
            self.signal_coef = cp.Parameter((N, K), nonneg=True, name="r_g_over_bar")
            self.w_quad = cp.Parameter((N, K), nonneg=True, name="w_quad")
            self.w_lin = cp.Parameter((N, K), nonneg=True, name="w_lin")
            t = cp.multiply(self.t_scale, self.tau)
            e = cp.multiply(self.e_scale, self.eps)
            cons.append(cp.multiply(self.signal_coef, beam.P)
                        >= 0.5 * cp.multiply(self.w_quad, cp.square(self.tau) + cp.square(self.eps))
                        + cp.multiply(self.w_lin, self.tau))  # conservative (16)
        self._t_expr, self._e_expr = t, e
        cons.append(cp.sum(cp.log1p(t), axis=0) >= self.bits_rhs)  # (15a)
        cons.append(beam.den <= e)  # (17)
        self.set_margins()
        self.problem = cp.Problem(cp.Minimize(beam.wpt_energy), cons)
        _check_dpp(self.problem, "problem (19)")
        self._variables = {}

    def set_margins(self, bits=None, stored=None) -> None:
        """Set the right sides of (15a) and (14b), see :func:`margins_for`."""
        self.bits_rhs.value, self.stored_floor.value = margins_for(self.scenario, bits, stored)

    def set_trajectory(self, path_gain: np.ndarray) -> None:
        """Set r_k[n] (eq. (1)) of the fixed trajectory, shape (N, K), 1/m^2."""
        self._signal_gain = np.asarray(path_gain) * self.coeffs.gain
        self.signal_gain.value = self._signal_gain
        self.eta_r.value = self.scenario.eta * np.asarray(path_gain)

    def set_point(self, t_bar: np.ndarray, e_bar: np.ndarray) -> None:
        """Set the expansion point (t_bar, e_bar) of (18) or of the conservative surrogate.

        Call :meth:`set_trajectory` first (the conservative coefficients use r g).
        """
        t_bar = np.maximum(np.asarray(t_bar, float), 0.0)
        e_bar = np.maximum(np.asarray(e_bar, float), 0.0)
        if self.variant == "paper":
            self.t_bar.value, self.e_bar.value = t_bar, e_bar
            self.te_bar.value = t_bar * e_bar  # product of two parameters, precomputed (DPP)
            return
        uploading = (t_bar >= SINR_FLOOR) & (e_bar > 0)
        t_scale = np.where(uploading, t_bar, 1.0)
        e_scale = np.where(uploading, e_bar, self.e_cap)
        self.t_scale.value, self.e_scale.value = t_scale, e_scale
        self.signal_coef.value = self._signal_gain / np.where(uploading, t_bar * e_bar,
                                                              self.e_cap)
        self.w_quad.value = uploading.astype(float)
        self.w_lin.value = 1.0 - uploading

    def solve(self, first_setting: int = 0) -> SubproblemResult:
        """Solve (19) at the current parameters; values P (N, K), X (N, M, M), t, e (N, K).

        ``first_setting`` > 0 starts at that entry of :func:`fallback_options`.
        """
        result = _solve(self.problem, self.options, self._variables, first_setting)
        if result.solved:
            result.values["P"], result.values["X"] = self.beam.values()
            result.values["t"] = np.array(self._t_expr.value, float)
            result.values["e"] = np.array(self._e_expr.value, float)
        return result


# --------------------------------------------------------------------------- loop 2: (24)
class TrajectorySOCP:
    """Loop 2 of Algorithm 1: problem (24) in (q, r, f) for fixed (P, X) (an SOCP + exp cones).

    minimise sum_{n=0}^{N} tau ||q[n+1] - q[n]||^2 / t^2 (deviation: the paper sums from n = 1,
    omitting the first flight, which depends on q[1]) s.t.
    (22) L^2 + ||q[n] - q_k||^2 <= f_k[n]; (23) f_bar r + r_bar f <= 1 + r_bar f_bar;
    (20b) ||q[n+1] - q[n]|| <= V_max t for n = 0..N with (14c) q[0] = q_ui, q[N+1] = q_uf;
    (14a) sum_n log(1 + a_k[n] r_k[n]) >= R_k ln2/((T/N) B) with a = P g / (c + trace(D X))
    (SINR (9) is linear in r); (14b) cumulative (T/N)(eta trace(G X) r - P) >= 0 (linear in r).

    The two variants differ only in the expansion point: ``"paper"`` uses the solver's (r, f)
    (step 7 as printed); ``"conservative"`` uses f_bar = L^2 + d^2 and r_bar = 1/f_bar, for
    which (23) is the tangent bound :func:`inverse_lower_bound` and implies (21).

    Parameters
    ----------
    scenario : Scenario
    solver : str
        See :func:`solver_options`.
    """

    def __init__(self, scenario: Scenario, solver: str = "CLARABEL"):
        N, K = scenario.N, scenario.K
        self.scenario = scenario
        self.options = solver_options(solver)
        self.q = cp.Variable((N, 2), name="q")
        self.r = cp.Variable((N, K), nonneg=True, name="r")
        self.f = cp.Variable((N, K), name="f")
        self.snr_per_gain = cp.Parameter((N, K), nonneg=True, name="a")  # P g / den
        # Not sign-constrained: a slightly non-PSD X from the cone solver can give a trace(G X)
        # of -1e-9; clipping it at 0 would make (14b) here disagree with evaluate.
        self.harvest_coef = cp.Parameter((N, K), name="dt_eta_trGX")
        self.spent = cp.Parameter((N, K), nonneg=True, name="dt_P")
        self.f_bar = cp.Parameter((N, K), nonneg=True, name="f_bar")
        self.r_bar = cp.Parameter((N, K), nonneg=True, name="r_bar")
        self.rhs23 = cp.Parameter((N, K), nonneg=True, name="one_plus_rf_bar")
        self.bits_rhs = cp.Parameter(K, nonneg=True, name="bits_rhs")
        self.stored_floor = cp.Parameter((N, K), nonneg=True, name="stored_floor")
        full = cp.vstack([scenario.q_start[None, :], self.q, scenario.q_end[None, :]])
        flights = full[1:, :] - full[:-1, :]
        propulsion = scenario.tau / scenario.t_move**2 * cp.sum_squares(flights)  # (12)
        #: ||q[n+1] - q[n]||, m, n = 0..N: the left side of (20b).
        self.flight_norms = cp.norm(flights, 2, axis=1)
        #: Propulsion energy (12) summed over the N + 1 flights, J.
        self.propulsion = propulsion
        cons = [self.flight_norms <= scenario.v_max * scenario.t_move]  # (20b)
        for k in range(K):
            cons.append(cp.sum(cp.square(self.q - scenario.devices[k][None, :]), axis=1)
                        + scenario.L**2 <= self.f[:, k])  # (22)
        cons.append(cp.multiply(self.f_bar, self.r) + cp.multiply(self.r_bar, self.f)
                    <= self.rhs23)  # (23)
        cons.append(cp.sum(cp.log1p(cp.multiply(self.snr_per_gain, self.r)), axis=0)
                    >= self.bits_rhs)  # (14a)
        cons.append(cp.cumsum(cp.multiply(self.harvest_coef, self.r) - self.spent, axis=0)
                    >= self.stored_floor)  # (14b)
        self.set_margins()
        self.problem = cp.Problem(cp.Minimize(propulsion), cons)
        _check_dpp(self.problem, "problem (24)")
        self._variables = {"q": self.q, "r": self.r, "f": self.f}

    def set_margins(self, bits=None, stored=None) -> None:
        """Set the right sides of (14a) and (14b), see :func:`margins_for`."""
        self.bits_rhs.value, self.stored_floor.value = margins_for(self.scenario, bits, stored)

    def set_powers(self, coeffs: ChannelCoefficients, P: np.ndarray, X: np.ndarray) -> None:
        """Set the fixed (P, X) of loop 2: a = P g / den (9), (T/N) eta trace(G X), (T/N) P."""
        sc = self.scenario
        P = np.maximum(np.asarray(P, float), 0.0)
        den = interference_plus_noise(coeffs, X)
        # A slightly non-PSD X from the cone solver can make the denominator of (9) <= 0 when
        # the noise is tiny (sigma^2 <= 1e-10): no SINR credit there, as in the evaluator.
        with np.errstate(divide="ignore", invalid="ignore"):
            self.snr_per_gain.value = np.where(den > 0, P * coeffs.gain / den, 0.0)
        self.harvest_coef.value = sc.slot_time * sc.eta * harvest_trace(coeffs, X)
        self.spent.value = sc.slot_time * P

    def set_point(self, r_bar: np.ndarray, f_bar: np.ndarray) -> None:
        """Set the expansion point (r_bar, f_bar) of (23)."""
        r_bar = np.maximum(np.asarray(r_bar, float), 0.0)
        f_bar = np.maximum(np.asarray(f_bar, float), 0.0)
        self.r_bar.value, self.f_bar.value = r_bar, f_bar
        self.rhs23.value = 1.0 + r_bar * f_bar  # product of two parameters, precomputed (DPP)

    def solve(self, first_setting: int = 0) -> SubproblemResult:
        """Solve (24) at the current parameters; values q (N, 2), r, f (N, K).

        ``first_setting`` > 0 starts at that entry of :func:`fallback_options`.
        """
        return _solve(self.problem, self.options, self._variables, first_setting)


# --------------------------------------------------------------------------- initialisation
class UniformStartFeasibility:
    """The second "(24)" of Sec. IV-C: find (P, X, e) with the uniform SINR t of (15a) fixed.

    minimise 0 s.t. (16) P r g >= t e (linear: t is fixed), (17), (15c), (14b), X >> 0.
    Often infeasible (docs/formulation.md, section 6, item 6); the status tells.

    Parameters
    ----------
    scenario : Scenario
    coeffs : ChannelCoefficients
    solver : str
    """

    def __init__(self, scenario: Scenario, coeffs: ChannelCoefficients,
                 solver: str = "CLARABEL"):
        N, K = scenario.N, scenario.K
        self.scenario, self.coeffs = scenario, coeffs
        self.options = solver_options(solver)
        self.t_uniform = uniform_sinr(scenario)
        beam = _BeamBlock(scenario, coeffs)
        self.beam = beam
        self.e = cp.Variable((N, K), nonneg=True, name="e")
        self.signal_gain = cp.Parameter((N, K), nonneg=True, name="r_g")
        self.eta_r = cp.Parameter((N, K), nonneg=True, name="eta_r")
        cons = list(beam.constraints)
        cons.append(cp.multiply(self.signal_gain, beam.P)
                    >= cp.multiply(np.tile(self.t_uniform, (N, 1)), self.e))  # (16)
        cons.append(beam.den <= self.e)  # (17)
        cons.append(beam.causality(scenario, self.eta_r))  # (14b)
        self.problem = cp.Problem(cp.Minimize(0), cons)
        _check_dpp(self.problem, "uniform-start problem")

    def solve(self, path_gain: np.ndarray) -> SubproblemResult:
        """Solve at the trajectory with path gains ``path_gain`` (N, K); values P, X, e."""
        self.signal_gain.value = np.asarray(path_gain) * self.coeffs.gain
        self.eta_r.value = self.scenario.eta * np.asarray(path_gain)
        result = _solve(self.problem, self.options, {"e": self.e})
        if result.solved:
            result.values["P"], result.values["X"] = self.beam.values()
            result.values["t"] = np.tile(self.t_uniform, (self.scenario.N, 1))
        return result


class ScheduleRestriction:
    """Phase-1 start: a convex restriction of the fixed-trajectory problem (formulation.md 3.4).

    An energy-ordered schedule with n_c charging slots: slots n < n_c may charge and upload,
    slots n >= n_c only upload (X[n] = 0). With the denominator of (9) bounded by a budget
    e_hat_k[n] (the cap of :func:`interference_cap` in charging slots, which (15c) implies, and
    exactly c_k[n] in upload slots, where X[n] = 0), SINR_k[n] >= P_k[n] r_k[n] g_k[n] / e_hat,
    so (T/N) B sum_n log2(1 + P r g / e_hat) >= R_k (concave in P) implies (14a). Every solution
    is therefore a feasible point of (14) at that trajectory (a restriction, not a relaxation).
    It minimises (T/N) sum P_wpt subject to that, (15c) and (14b); n_c = 1..N are tried.

    X[n] = m_n Y[n] with a 0/1 parameter m_n (Y[n] >> 0, (15c) on Y), so one compiled problem
    serves every schedule without the degenerate cone "X >> 0, trace X <= 0".

    Why this is a sound fallback: (a) devices are charged before they must send, which is what
    the uniform start lacks (nothing is harvested before slot 1); (b) the restriction family is
    exhaustive in the limit: for ANY feasible (P*, X*) of the fixed-trajectory problem, the
    budgets e_hat = den(X*) give a restriction that contains (P*, X*); the schedules pick the
    budgets of the time-separated solutions (charge first, then upload) that are typical. It is not
    guaranteed feasible for every feasible scenario (no convex restriction of a non-convex
    problem can be), so the caller reports "infeasible" with a diagnosis when all n_c fail.

    Parameters
    ----------
    scenario : Scenario
    coeffs : ChannelCoefficients
    solver : str
    """

    def __init__(self, scenario: Scenario, coeffs: ChannelCoefficients,
                 solver: str = "CLARABEL"):
        N, K = scenario.N, scenario.K
        self.scenario, self.coeffs = scenario, coeffs
        self.options = solver_options(solver)
        self.e_cap = interference_cap(scenario, coeffs)
        beam = _BeamBlock(scenario, coeffs)  # its X[n] play the role of Y[n]
        self.beam = beam
        self.charging = cp.Parameter(N, nonneg=True, name="m")
        self.snr_per_power = cp.Parameter((N, K), nonneg=True, name="r_g_over_e_hat")
        self.eta_r_charging = cp.Parameter((N, K), nonneg=True, name="m_eta_r")
        dt = scenario.slot_time
        cons = list(beam.constraints)  # Y >> 0 and (15c) on Y
        cons.append(cp.sum(cp.log1p(cp.multiply(self.snr_per_power, beam.P)), axis=0)
                    >= _bits_rhs(scenario))  # (14a) with SINR >= P r g / e_hat
        cons.append(cp.cumsum(dt * (cp.multiply(self.eta_r_charging, beam.harvest_tr) - beam.P),
                              axis=0) >= ENERGY_MARGIN)  # (14b) with X = m Y
        energy = dt * cp.sum(cp.multiply(self.charging, beam.wpt_power))
        self.problem = cp.Problem(cp.Minimize(energy), cons)
        _check_dpp(self.problem, "phase-1 problem")

    def budgets(self, n_charge: int) -> np.ndarray:
        """Budgets e_hat (N, K), W, of the schedule with ``n_charge`` leading charging slots."""
        charging = (np.arange(self.scenario.N) < n_charge)[:, None]
        return np.where(charging, self.e_cap, self.coeffs.noise)

    def solve(self, path_gain: np.ndarray, n_charge: int) -> SubproblemResult:
        """Solve for one schedule at path gains ``path_gain`` (N, K); values P, X."""
        mask = (np.arange(self.scenario.N) < n_charge).astype(float)
        self.charging.value = mask
        self.snr_per_power.value = np.asarray(path_gain) * self.coeffs.gain / self.budgets(
            n_charge)
        self.eta_r_charging.value = self.scenario.eta * np.asarray(path_gain) * mask[:, None]
        result = _solve(self.problem, self.options, {})
        if result.solved:
            P, Y = self.beam.values()
            result.values["P"], result.values["X"] = P, Y * mask[:, None, None]
        return result
