"""The physical model of Sections II-III and the one independent evaluator of problem (14).

NumPy only. Every solver's result is re-checked here (:func:`evaluate`); a result is called
feasible only if the :class:`Report` says so. The formulas are written directly from the
paper's definitions (zero forcing, diag, traces), independently of the coefficient matrices
that the CasADi and cvxpy builders use (:mod:`casadi_uav.channel`).

Conventions (docs/formulation.md, section 1): h_k[n] = ``scenario.h[n, k]``;
W[n] = X[n] + kappa diag(X[n]); the received RF power of (11) is r h^T W conj(h) (real; the
paper prints h^T W h, which is not real for complex h), and the harvested power is
Phi(p_in) of the scenario's harvester: eta p_in (linear, the paper) or the logistic model.

One slot model serves every duplex design (:data:`DESIGNS`; docs/formulation.md, section
7.1): slot n is split into a WPT-only part, a simultaneous part (charging and uploads at once,
with self-interference) and an upload-only part. The paper's full-duplex UAV uses only the
simultaneous part; the half-duplex baseline (``alpha`` given) a WPT part alpha[n] and an upload
part 1 - alpha[n]; the hybrid (``fractions`` given) chooses all three in every slot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .harvesters import logistic
from .scenario import Harvester, Propulsion, Scenario

__all__ = [
    "Report",
    "evaluate",
    "path_gain",
    "zero_forcing",
    "distorted_covariance",
    "sinr",
    "harvested_power",
    "received_power",
    "harvest_function",
    "logistic",
    "wpt_power",
    "flight_lengths",
    "propulsion_energy",
    "rotary_wing_power",
    "hover_energy",
    "uploaded_bits",
    "full_trajectory",
    "check_decision",
    "Design",
    "DESIGNS",
    "as_design",
    "SLOT_PARTS",
    "design_of",
    "slot_fractions",
    "FEASIBILITY_TOL",
    "VIOLATION_UNITS",
    "fixed_durations",
    "flight_energy",
    "check_durations",
    "checked_array",
    "state_of_charge",
]


def full_trajectory(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Trajectory with its fixed ends (14c): q[0] = q_ui, q[1..N], q[N+1] = q_uf.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N + 2, 2), m
    """
    return np.vstack([scenario.q_start[None, :], np.asarray(q, float), scenario.q_end[None, :]])


def path_gain(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Free-space path gain r_k[n] = 1 / (L^2 + ||q[n] - q_k||^2), eq. (1).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N, K), 1/m^2
    """
    q = np.asarray(q, float)
    d2 = np.sum((q[:, None, :] - scenario.devices[None, :, :]) ** 2, axis=-1)
    return 1.0 / (scenario.L**2 + d2)


def zero_forcing(h: np.ndarray) -> np.ndarray:
    """Zero-forcing receivers Z[n] = (H^H H)^{-1} H^H, eq. (7).

    Parameters
    ----------
    h : array of complex, shape (N, K, M)
        ``h[n, k]`` is h_k[n].

    Returns
    -------
    numpy.ndarray of complex, shape (N, K, M)
        ``Z[n, k]`` is the row z_k[n]; z_k[n] h_j[n] = 1 if j = k else 0.
    """
    H = np.swapaxes(np.asarray(h, complex), 1, 2)  # (N, M, K): columns h_k
    HH = np.conj(np.swapaxes(H, 1, 2))  # (N, K, M)
    return np.linalg.solve(HH @ H, HH)


def distorted_covariance(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """W[n] = X[n] + kappa diag(X[n]): covariance of x + e_out, eqs. (4) and (6a).

    Parameters
    ----------
    scenario : Scenario
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray of complex, shape (N, M, M), W
    """
    X = np.asarray(X, complex)
    diag = np.einsum("nii->ni", X)
    W = X.copy()
    idx = np.arange(scenario.M)
    W[:, idx, idx] += scenario.kappa * diag
    return W


def _interference_plus_noise(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """Denominator of (9): z_k (H_u E_out H_u^H + sigma^2 I + E_in) z_k^H, shape (N, K), W.

    E_out = kappa diag(X) (4); E_in = beta diag(H_u W H_u^H), the approximation (6).
    """
    Z = zero_forcing(scenario.h)
    Hu = scenario.H_si
    X = np.asarray(X, complex)
    M = scenario.M
    eye = np.eye(M)
    E_out = scenario.kappa * np.einsum("nii->ni", X)[:, :, None] * eye  # (N, M, M)
    W = distorted_covariance(scenario, X)
    HWH = Hu @ W @ np.conj(np.swapaxes(Hu, 1, 2))
    E_in = scenario.beta * np.einsum("nii->ni", HWH)[:, :, None] * eye
    C = Hu @ E_out @ np.conj(np.swapaxes(Hu, 1, 2)) + scenario.sigma2 * eye + E_in
    return np.real(np.einsum("nkm,nml,nkl->nk", Z, C, np.conj(Z)))


def sinr(scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """SINR_k[n] of eq. (9) with the zero-forcing receiver (7).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    P : array, shape (N, K)
        Device transmit powers P_k[n], W.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances X[n], W.

    Returns
    -------
    numpy.ndarray, shape (N, K), dimensionless
    """
    Z = zero_forcing(scenario.h)
    gain = np.abs(np.einsum("nkm,nkm->nk", Z, scenario.h)) ** 2  # |z_k h_k|^2 = 1 under ZF
    r = path_gain(scenario, q)
    return np.asarray(P, float) * r * gain / _interference_plus_noise(scenario, X)


def _received_quadratic(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """h_k^T W conj(h_k), shape (N, K), W (the received power of (11) before path loss)."""
    W = distorted_covariance(scenario, X)
    h = scenario.h
    return np.real(np.einsum("nkm,nml,nkl->nk", h, W, np.conj(h)))


def received_power(scenario: Scenario, q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Received RF power p_in,k[n] = r_k h_k^T W conj(h_k) of (11), before harvesting.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray, shape (N, K), W
    """
    return path_gain(scenario, q) * _received_quadratic(scenario, X)


def harvest_function(harvester: Harvester, eta: float, p_in: np.ndarray) -> np.ndarray:
    """Harvested power Phi(p_in) of a device, W (docs/formulation.md, section 7.2): the NumPy
    form of the scenario's harvester model (:meth:`casadi_uav.harvesters.Harvester.harvest`).

    Parameters
    ----------
    harvester : Harvester
        A harvester model (:data:`casadi_uav.harvesters.HARVESTER_MODELS`), e.g. the paper's
        linear Phi = eta p_in (11) or the logistic Phi = p_sat (logistic(a (p_in - b)) -
        Omega) / (1 - Omega), Omega = logistic(-a b).
    eta : float
        Efficiency of the linear model (dimensionless).
    p_in : array_like
        Received RF power, W.

    Returns
    -------
    numpy.ndarray, W (0 at p_in = 0, increasing)
    """
    return harvester.harvest(np.asarray(p_in, float), eta)


def harvested_power(scenario: Scenario, q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Harvested power P_hp,k[n] = Phi(r_k h_k^T W conj(h_k)), eq. (11) with the scenario's
    harvester (linear: eta r_k h_k^T W conj(h_k); :meth:`Harvester.harvested`).

    Deviation: the paper prints h^T W h, which is complex; E|y_k|^2 from (10) is
    h^T W conj(h), which is real (docs/formulation.md, section 6).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray, shape (N, K), W
    """
    quad = _received_quadratic(scenario, X)
    return scenario.harvester.harvested(path_gain(scenario, q), quad, scenario.eta)


def wpt_power(scenario: Scenario, X: np.ndarray) -> np.ndarray:
    """P_wpt[n] = trace(X[n] + kappa diag X[n]) = (1 + kappa) trace X[n], eq. (13).

    Parameters
    ----------
    scenario : Scenario
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.

    Returns
    -------
    numpy.ndarray, shape (N,), W
    """
    return (1.0 + scenario.kappa) * np.real(np.einsum("nii->n", np.asarray(X, complex)))


def flight_lengths(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Lengths ||q[n+1] - q[n]|| of the N + 1 flights, n = 0..N (eqs. (12), (14c)).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N + 1,), m
    """
    full = full_trajectory(scenario, q)
    return np.linalg.norm(np.diff(full, axis=0), axis=1)


def rotary_wing_power(propulsion: Propulsion, speed: np.ndarray) -> np.ndarray:
    """Propulsion power of a rotary-wing UAV at speed V, W (Zeng, Xu, Zhang, IEEE TWC 2019,
    their eq. (12); docs/formulation.md, section 7.4):

    P(V) = P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + x^2) - x)^(1/2) + (1/2) d0 rho s A V^3,
    x = V^2 / (2 v0^2) (:meth:`casadi_uav.propulsions.RotaryWingPropulsion.power`).

    Parameters
    ----------
    propulsion : RotaryWingPropulsion
        A rotary-wing model (its parameters P0, Pi in W, U_tip, v0 in m/s, d0, s, rho in
        kg/m^3, A in m^2).
    speed : array_like
        V >= 0, m/s.

    Returns
    -------
    numpy.ndarray, W (P(0) = P0 + Pi, the hover power)
    """
    return propulsion.power(speed)


def propulsion_energy(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Energy of each of the N + 1 flights, J, in the moving time t of each: the scenario's
    propulsion model (:meth:`casadi_uav.propulsions.Propulsion.flight_energy`), e.g. the
    paper's (12), E_p[n] = tau ||q[n+1] - q[n]||^2 / t^2, or P(||q[n+1] - q[n]|| / t) t with
    the rotary-wing power :func:`rotary_wing_power` (docs/formulation.md, section 7.4).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.

    Returns
    -------
    numpy.ndarray, shape (N + 1,), J
    """
    return scenario.propulsion.flight_energy(scenario, flight_lengths(scenario, q),
                                             scenario.t_move)


def hover_energy(scenario: Scenario) -> float:
    """Energy of hovering for the total hover time T, J: the hover power of the scenario's
    propulsion model times T (P(0) T for a rotary-wing UAV, 0 in the paper's quadratic model
    (12), which charges only the flights).

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    float, J
    """
    return float(scenario.propulsion.hover_power(scenario)) * scenario.T


def half_duplex_sinr(scenario: Scenario, q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """SINR_k[n] while the UAV is silent (the upload-only part of a slot): no
    self-interference and no transmit distortion, so (9) becomes P_k r_k / (sigma^2 ||z_k||^2).

    It equals :func:`sinr` with X[n] = 0 (docs/formulation.md, section 7.1).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    P : array, shape (N, K)
        Upload powers, W.

    Returns
    -------
    numpy.ndarray, shape (N, K), dimensionless
    """
    silent = np.zeros((scenario.N, scenario.M, scenario.M), complex)
    return sinr(scenario, q, P, silent)


# --------------------------------------------------------------------------- duplex designs
#: The three parts of a hover slot, in the order of ``fractions[:, i]``: WPT only (a_w: the UAV
#: charges, nobody uploads), simultaneous (a_s: charging and uploads at once, with
#: self-interference, the paper's full duplex) and upload only (a_u: the UAV is silent);
#: a_w + a_s + a_u = 1 (docs/formulation.md, section 7.1).
SLOT_PARTS = ("wpt", "simultaneous", "upload")


#: The parts of a slot with the beam on (the devices charge) and with uploads.
CHARGING_PARTS = ("wpt", "simultaneous")
UPLOADING_PARTS = ("simultaneous", "upload")


@dataclass(frozen=True)
class Design:
    """A duplex design: the parts of a slot it uses (:data:`SLOT_PARTS`), how its decision
    maps to the slot fractions (a_w, a_s, a_u) and what it is called in a decision.

    A design with one part spends every slot in it (its fraction is fixed at 1, no decision);
    a design with two parts decides the fraction of its first part, alpha[n], the second
    gets 1 - alpha[n]; a design with three parts decides all three fractions (they sum to 1).
    Every behaviour that depends on the design is a method or a property here (the evaluator,
    the joint NLP, the codecs and the flights read them; no code tests a design's name).

    Attributes
    ----------
    name : str
        Key of :data:`DESIGNS`.
    parts : tuple of str
        The parts used, in the order of :data:`SLOT_PARTS`.
    key : str or None
        The name of its decision value: the keyword of :func:`evaluate` and the key of a
        solution file (None: no decision, one part).
    start : tuple of float
        Fractions (a_w, a_s, a_u) of every slot of its default start.
    idle : tuple of float or None
        Fractions reported for a slot with neither a beam nor uploads, where the fractions
        are arbitrary (None: reported as they are).
    """

    name: str
    parts: tuple[str, ...]
    key: str | None = None
    start: tuple[float, float, float] = (0.0, 1.0, 0.0)
    idle: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        parts = tuple(self.parts)
        if not parts or parts != tuple(p for p in SLOT_PARTS if p in parts):
            raise ValueError(f"design {self.name!r}: parts {parts} must be distinct names of "
                             f"{SLOT_PARTS}, in that order")
        if (self.key is None) != (len(parts) == 1):
            raise ValueError(f"design {self.name!r}: a design has a decision key exactly when "
                             "it has more than one part")
        object.__setattr__(self, "parts", parts)

    # ------------------------------------------------------------- what it is
    @property
    def free_fractions(self) -> bool:
        """True when the design chooses its slot fractions (more than one part)."""
        return len(self.parts) > 1

    def uses(self, part: str) -> bool:
        """Whether the design has the slot part ``part`` (a name of :data:`SLOT_PARTS`)."""
        return part in self.parts

    @property
    def value_rows(self) -> int:
        """Numbers of its decision per slot: 0 (one part), 1 (alpha, two parts) or 3 (the
        three fractions, with the row a_w + a_s + a_u = 1)."""
        return (0, 0, 1, 3)[len(self.parts)]

    @property
    def certifies_rank1(self) -> bool:
        """True for a design that spends every slot in the simultaneous part alone: its
        Lagrangian's X-gradient is the one of docs/formulation.md, section 2.2, which
        certifies (and re-seeds) rank-1 beams."""
        return self.parts == ("simultaneous",)

    @property
    def separates_charging(self) -> bool:
        """True for a design whose slots charge and upload in separate parts (WPT, then
        upload): its NLP has the product form of docs/formulation.md, section 7.1, for a
        harvester linear in the received power."""
        return self.parts == ("wpt", "upload")

    @property
    def free_duration_form(self) -> str | None:
        """The form of its free-duration NLP (docs/formulation.md, section 7.5): "separate"
        (a WPT part d_w and an upload part d_u per slot), "simultaneous" (one part d_s, the
        beam and the uploads together), None (three parts: one beam and one power over
        parts of free lengths are no product form; no free-duration NLP)."""
        if self.parts == ("wpt", "upload"):
            return "separate"
        if self.parts == ("simultaneous",):
            return "simultaneous"
        return None

    # ------------------------------------------------------------- decisions
    def value_shape(self, N: int) -> tuple[int, ...] | None:
        """Shape of its decision value for N slots: None, (N,) or (N, 3)."""
        return (None, None, (N,), (N, 3))[len(self.parts)]

    def slot_fractions(self, N: int, value: np.ndarray | None = None) -> np.ndarray:
        """The fractions (a_w, a_s, a_u) of every slot from the design's decision value,
        shape (N, 3).

        Parameters
        ----------
        N : int
            Slots.
        value : array, optional
            None (one part), alpha (N,) (two parts) or the fractions (N, 3) (three parts).

        Returns
        -------
        numpy.ndarray, shape (N, 3), dimensionless
        """
        if (value is None) != (self.key is None):
            raise ValueError(f"the {self.name} design takes "
                             f"{'no decision value' if self.key is None else self.key}")
        if len(self.parts) == 3:
            return np.array(value, float)
        out = np.zeros((N, 3))
        if value is None:
            out[:, SLOT_PARTS.index(self.parts[0])] = 1.0
        else:
            alpha = np.asarray(value, float)
            out[:, SLOT_PARTS.index(self.parts[0])] = alpha
            out[:, SLOT_PARTS.index(self.parts[1])] = 1.0 - alpha
        return out

    def decision_value(self, F: np.ndarray) -> np.ndarray | None:
        """The inverse of :meth:`slot_fractions`: None, alpha (N,) or the fractions (N, 3)
        of the slot fractions F (N, 3)."""
        if self.key is None:
            return None
        F = np.asarray(F, float)
        if len(self.parts) == 3:
            return F
        return F[:, SLOT_PARTS.index(self.parts[0])]

    def decision_kwargs(self, F: np.ndarray) -> dict[str, np.ndarray]:
        """The keyword arguments of :func:`evaluate` (and of a :class:`casadi_uav.Solution`)
        of the slot fractions F (N, 3): ``{}``, ``{"alpha": ...}`` or ``{"fractions": ...}``."""
        return {} if self.key is None else {self.key: self.decision_value(F)}

    def part_fractions(self, value):
        """(a_w, a_s, a_u) from a decision value with one column per slot (an expression,
        e.g. CasADi symbols: alpha (1, n), or the three fractions (3, n)), floats where a part
        is fixed."""
        if self.key is None:
            return tuple(1.0 if part in self.parts else 0.0 for part in SLOT_PARTS)
        if len(self.parts) == 3:
            return value[0, :], value[1, :], value[2, :]
        out = {self.parts[0]: value, self.parts[1]: 1.0 - value}
        return tuple(out.get(part, 0.0) for part in SLOT_PARTS)

    def _sum(self, F: np.ndarray, parts: tuple[str, ...]) -> np.ndarray:
        F = np.asarray(F, float)
        columns = [F[:, SLOT_PARTS.index(p)] for p in parts if p in self.parts]
        total = columns[0]
        for column in columns[1:]:
            total = total + column
        return total

    def charge(self, F: np.ndarray) -> np.ndarray:
        """a_w + a_s over its parts: the part of each slot with the beam on, shape (N,)."""
        if not any(p in self.parts for p in CHARGING_PARTS):
            return np.zeros(np.shape(F)[0])
        return self._sum(F, CHARGING_PARTS)

    def upload(self, F: np.ndarray) -> np.ndarray:
        """a_s + a_u over its parts: the part of each slot with uploads, shape (N,)."""
        if not any(p in self.parts for p in UPLOADING_PARTS):
            return np.zeros(np.shape(F)[0])
        return self._sum(F, UPLOADING_PARTS)

    def start_fractions(self, N: int, fractions: np.ndarray | None = None,
                        source: Design | None = None) -> np.ndarray:
        """Slot fractions (N, 3) of a start of this design from a decision of design
        ``source`` with the fractions ``fractions`` (None: the default start,
        :attr:`start`).

        The same design, or a design that has every part of the source (the hybrid has every
        design's), keeps the fractions (clipped to [0, 1]); a two-part design from a design
        with more parts gives the source's charging fraction a_w + a_s to its first part and
        the rest to its second; otherwise the default.
        """
        if fractions is not None and source is not None:
            F = np.clip(np.asarray(fractions, float), 0.0, 1.0)
            if source == self or set(source.parts) <= set(self.parts):
                return F
            if len(self.parts) == 2 and set(self.parts) < set(source.parts):
                charge = np.clip(source.charge(F), 0.0, 1.0)
                return self.slot_fractions(N, charge)
        return np.tile(np.asarray(self.start, float), (N, 1))

    def report_idle(self, F: np.ndarray, idle: np.ndarray) -> np.ndarray:
        """The fractions F (N, 3) with :attr:`idle` in the slots ``idle`` (N,) bool, which
        have neither a beam nor uploads (unchanged when the design has no such rule)."""
        if self.idle is None:
            return F
        return np.where(np.asarray(idle, bool)[:, None], np.asarray(self.idle, float), F)


#: The duplex designs: the paper's full duplex (every slot simultaneous), half duplex (a WPT
#: part alpha[n] and an upload part 1 - alpha[n]) and the hybrid (all three parts free).
DESIGNS: dict[str, Design] = {d.name: d for d in (
    Design("full-duplex", ("simultaneous",)),
    Design("half-duplex", ("wpt", "upload"), key="alpha", start=(0.5, 0.0, 0.5),
           idle=(0.0, 0.0, 1.0)),
    Design("hybrid", SLOT_PARTS, key="fractions", start=(1.0 / 3, 1.0 / 3, 1.0 / 3)),
)}
#: The design of each decision key (None: the design without a decision).
_BY_KEY: dict[str | None, Design] = {d.key: d for d in DESIGNS.values()}


def as_design(design: Design | str) -> Design:
    """A :class:`Design` from itself or its name (a key of :data:`DESIGNS`).

    Raises
    ------
    ValueError
        Naming the unknown design and the known ones.
    """
    if isinstance(design, Design):
        return design
    if isinstance(design, str) and design in DESIGNS:
        return DESIGNS[design]
    raise ValueError(f"unknown design {design!r}; use one of {sorted(DESIGNS)}")


def design_of(alpha: np.ndarray | None = None, fractions: np.ndarray | None = None) -> Design:
    """The design of a decision: ``fractions`` given: hybrid; ``alpha`` given: half duplex;
    neither: full duplex (the design whose :attr:`Design.key` is given)."""
    if alpha is not None and fractions is not None:
        raise ValueError("a decision has either alpha (half duplex) or fractions (hybrid), "
                         "not both")
    return _BY_KEY["fractions" if fractions is not None else
                   "alpha" if alpha is not None else None]


def decision_value(alpha: np.ndarray | None = None,
                   fractions: np.ndarray | None = None) -> np.ndarray | None:
    """The one decision value of ``alpha`` or ``fractions`` (whichever is given)."""
    return fractions if fractions is not None else alpha


def slot_fractions(N: int, alpha: np.ndarray | None = None,
                   fractions: np.ndarray | None = None) -> np.ndarray:
    """The fractions (a_w, a_s, a_u) of every slot of a decision, shape (N, 3).

    Full duplex (neither given): (0, 1, 0); half duplex: (alpha, 0, 1 - alpha); hybrid: the
    given ``fractions`` (N, 3), as they are (:meth:`Design.slot_fractions`).

    Parameters
    ----------
    N : int
        Slots.
    alpha : array, shape (N,), optional
        WPT fractions of a half-duplex decision.
    fractions : array, shape (N, 3), optional
        Fractions of a hybrid decision.

    Returns
    -------
    numpy.ndarray, shape (N, 3), dimensionless
    """
    return design_of(alpha, fractions).slot_fractions(N, decision_value(alpha, fractions))


def _upload_rates(scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
                  F: np.ndarray, design: Design) -> tuple[np.ndarray, np.ndarray,
                                                          np.ndarray | None]:
    """log2 terms of (14a) per slot, weighted by the part lengths: a_s log2(1 + SINR (9)) +
    a_u log2(1 + SINR of the silent UAV); and the two SINRs (each clipped at 0: only a
    non-PSD X makes (9) negative). ``F`` are the fractions clipped to [0, 1]; parts the
    design does not use are skipped (their SINR is None)."""
    rate = np.zeros((scenario.N, scenario.K))
    s_sim = s_silent = None
    if design.uses("simultaneous"):
        s_sim = np.maximum(sinr(scenario, q, P, X), 0.0)
        rate = F[:, 1][:, None] * np.log2(1.0 + s_sim)
    if design.uses("upload"):
        s_silent = half_duplex_sinr(scenario, q, P)
        silent = F[:, 2][:, None] * np.log2(1.0 + s_silent)
        rate = silent if s_sim is None else rate + silent
    return rate, (s_sim if s_sim is not None else s_silent), s_silent


def uploaded_bits(scenario: Scenario, q: np.ndarray, P: np.ndarray, X: np.ndarray,
                  alpha: np.ndarray | None = None,
                  fractions: np.ndarray | None = None) -> np.ndarray:
    """Bits per device, left side of (14a): sum_n (T/N) B [a_s log2(1 + SINR_k[n]) + a_u
    log2(1 + SINR of the silent UAV)], with the slot fractions of the decision's design
    (full duplex: a_s = 1, the paper's sum_n (T/N) B log2(1 + SINR_k[n])).

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points, m.
    P : array, shape (N, K)
        Device powers, W.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.
    alpha : array, shape (N,), optional
        Half duplex: the WPT fraction of each slot (dimensionless, in [0, 1]).
    fractions : array, shape (N, 3), optional
        Hybrid: (a_w, a_s, a_u) of each slot (dimensionless).

    Returns
    -------
    numpy.ndarray, shape (K,), bit
    """
    design = design_of(alpha, fractions)
    F = np.clip(slot_fractions(scenario.N, alpha, fractions), 0.0, 1.0)
    rate = _upload_rates(scenario, np.asarray(q, float), np.asarray(P, float),
                         np.asarray(X, complex), F, design)[0]
    return scenario.slot_time * scenario.B * np.sum(rate, 0)


def check_decision(scenario: Scenario, q, P, X, alpha=None, fractions=None):
    """Convert and validate a decision (q, P, X[, alpha | fractions]); raise ``ValueError`` on
    a bad shape or NaN. Returns the arrays (alpha and fractions only when given)."""
    design_of(alpha, fractions)
    K, M, N = scenario.shape
    fields = [("q", q, float, (N, 2)), ("P", P, float, (N, K)), ("X", X, complex, (N, M, M))]
    if alpha is not None:
        fields.append(("alpha", alpha, float, (N,)))
    if fractions is not None:
        fields.append(("fractions", fractions, float, (N, 3)))
    return tuple(checked_array(*field) for field in fields)


def checked_array(name: str, value, dtype: type, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as an array of ``dtype`` and ``shape``, finite; ``ValueError`` naming it
    (``name``: how the message calls the value). Every decision and record read back is
    converted here."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array: {exc}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


#: Tolerance at which the evaluator calls a point feasible (every violation, in the units of
#: :data:`VIOLATION_UNITS`). The package's own: a tolerance stored in a file is never used.
FEASIBILITY_TOL = 1e-6

#: Units of each entry of :attr:`Report.violations`.
VIOLATION_UNITS = {
    "bits": "fraction of R_k (14a)",
    "energy_causality": "J (14b)",
    "speed": "m/s (14d)",
    "p_max": "W (14d)",
    "X_hermitian": "W, max |X - X^H|",
    "X_psd": "W, -min eigenvalue",
    "P_nonnegative": "W, -min P",
    "fractions": "distance of the slot fractions from {a >= 0, a_w + a_s + a_u = 1} (designs "
                 "that choose them: half duplex, hybrid)",
    "durations": "s: a negative hover part or flight time, a part the design does not use, "
                 "or (fixed durations) the distance from the fixed grid (T/N fractions, t)",
    "mission_time": "s, sum of the hover parts and flight times above T_max (free durations)",
    "battery": "J, the total energy above the battery capacity (battery_wh given)",
}


def state_of_charge(scenario: Scenario, flights: np.ndarray, slots: np.ndarray
                    ) -> np.ndarray | None:
    """The energy left in the battery after each flight and each hover slot, J.

    Parameters
    ----------
    scenario : Scenario
    flights : array, shape (N + 1,)
        Energy of each flight, J.
    slots : array, shape (N,)
        Energy of each hover slot (hover plus WPT), J.

    Returns
    -------
    numpy.ndarray, shape (2N + 1,), J, or None
        3600 ``battery_wh`` minus the cumulative energy in mission order (flight 0, slot 1,
        flight 1, ..., slot N, flight N); None without a battery.
    """
    if scenario.battery_wh is None:
        return None
    spent = np.empty(2 * scenario.N + 1)
    spent[0::2] = np.asarray(flights, float)
    spent[1::2] = np.asarray(slots, float)
    return scenario.battery_joules - np.cumsum(spent)


def fixed_durations(scenario: Scenario, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The durations of the paper's fixed time grid: every slot's parts (T/N) F (N, 3), s,
    and every flight t_move (N + 1,), s (docs/formulation.md, section 7.5)."""
    return (scenario.slot_time * np.asarray(F, float),
            np.full(scenario.N + 1, float(scenario.t_move)))


def check_durations(scenario: Scenario, durations, flight_times) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Convert and validate durations (N, 3) and flight times (N + 1,), s: shapes and
    finiteness (``ValueError``); the ranges are the evaluator's violations."""
    return (checked_array("durations", durations, float, (scenario.N, 3)),
            checked_array("flight_times", flight_times, float, (scenario.N + 1,)))


def flight_energy(scenario: Scenario, lengths: np.ndarray, times: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Energy (J) and speed (m/s) of flights of lengths ``lengths`` (m) in the times ``times``
    (s), each t P(d / t) by the scenario's propulsion model: a flight of length 0 in time 0 is
    a waypoint (energy 0, speed 0); a positive length in time <= 0 has infinite speed."""
    lengths = np.asarray(lengths, float)
    times = np.asarray(times, float)
    moving = times > 0
    safe = np.where(moving, times, 1.0)
    energy = np.where(moving, scenario.propulsion.flight_energy(scenario, lengths, safe), 0.0)
    speed = np.where(moving, lengths / safe, np.where(lengths > 0, np.inf, 0.0))
    return energy, speed


@dataclass
class Report:
    """What :func:`evaluate` finds for a decision (q, P, X). Energies in J, powers in W.

    Attributes
    ----------
    energy, propulsion_energy, wpt_energy : float
        Objective of (14) and its two parts, J (propulsion: the flights plus the hover
        energy).
    propulsion_per_flight : ndarray, shape (N + 1,)
        E_p[n], J.
    hover_energy : float
        Energy of hovering for T, J (0 in the paper's quadratic model).
    wpt_power : ndarray, shape (N,)
        Slot-average WPT power (a_w + a_s) P_wpt[n], W (the paper's P_wpt[n] for full duplex).
    bits : ndarray, shape (K,)
        Uploaded bits, bit.
    sinr : ndarray, shape (N, K)
        SINR (9) of the simultaneous part (clipped at 0: only a non-PSD X makes it negative);
        for a design without a simultaneous part (half duplex), the SINR of the silent UAV.
    harvested, spent : ndarray, shape (N, K)
        Energy harvested (a_w + a_s)(T/N) P_hp,k[n] and spent (a_s + a_u)(T/N) P_k[n] in each
        slot, J.
    stored_energy : ndarray, shape (N, K)
        Cumulative harvested minus spent energy after each slot, J (>= 0 by (14b)).
    speed : ndarray, shape (N + 1,)
        Speed of each flight, m/s.
    violations : dict of str to float
        Worst violation (>= 0) of each constraint, units in ``VIOLATION_UNITS``.
    fractions : ndarray, shape (N, 3)
        (a_w, a_s, a_u) of every slot, as given (full duplex: (0, 1, 0)).
    design : Design
        The design of the decision (:data:`DESIGNS`).
    sinr_silent : ndarray, shape (N, K), or None
        SINR of the upload-only part (the UAV silent), for designs that have one.
    durations : ndarray, shape (N, 3)
        Seconds of every slot's parts (WPT only, simultaneous, upload only): (T/N) x the
        fractions with fixed durations, the decision with free ones (section 7.5).
    flight_times : ndarray, shape (N + 1,)
        Seconds of every flight (t_move with fixed durations).
    mission_time : float
        Hover plus flight seconds, s.
    state_of_charge : ndarray, shape (2N + 1,), or None
        With a battery (``battery_wh`` given): the energy left in it, J, after each flight
        and each hover slot in mission order (flight 0, slot 1, flight 1, ..., slot N,
        flight N), from the capacity 3600 ``battery_wh`` J; the last entry is the capacity
        minus ``energy``. A slot spends its hover energy and its WPT energy. None without a
        battery.
    """

    energy: float
    propulsion_energy: float
    wpt_energy: float
    propulsion_per_flight: np.ndarray
    wpt_power: np.ndarray
    bits: np.ndarray
    sinr: np.ndarray
    harvested: np.ndarray
    spent: np.ndarray
    stored_energy: np.ndarray
    speed: np.ndarray
    violations: dict = field(default_factory=dict)
    fractions: np.ndarray | None = None
    design: Design = field(default_factory=lambda: DESIGNS["full-duplex"])
    sinr_silent: np.ndarray | None = None
    hover_energy: float = 0.0
    durations: np.ndarray | None = None
    flight_times: np.ndarray | None = None
    mission_time: float = 0.0
    state_of_charge: np.ndarray | None = None

    @property
    def max_violation(self) -> float:
        """Largest entry of :attr:`violations` (a NaN entry counts as +inf)."""
        values = np.array(list(self.violations.values()), dtype=float)
        return float(np.max(np.where(np.isnan(values), np.inf, values)))

    def feasible(self, tol: float = FEASIBILITY_TOL) -> bool:
        """True when every constraint of (14) holds to ``tol`` (in the units of each)."""
        return self.max_violation <= tol

    def worst_constraint(self) -> str:
        """Name of the constraint with the largest violation (a NaN entry counts as +inf)."""
        return max(self.violations,
                   key=lambda name: np.inf if np.isnan(self.violations[name])
                   else self.violations[name])

    def to_dict(self) -> dict:
        """Plain-Python (JSON-ready) copy."""
        out = {}
        for key, value in self.__dict__.items():
            if value is None:
                continue
            if isinstance(value, Design):
                value = value.name
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        out["max_violation"] = self.max_violation
        return out


def evaluate(scenario: Scenario, q, P, X, alpha=None, fractions=None, *,
             initial_energy=None, durations=None, flight_times=None) -> Report:
    """Evaluate a decision of problem (14): energy, bits and every constraint.

    One evaluator for every duplex design (docs/formulation.md, sections 1.6 and 7.1): slot n
    (dt = T/N) has a WPT-only part a_w[n], a simultaneous part a_s[n] and an upload-only part
    a_u[n] (:data:`SLOT_PARTS`); one beam X[n] and one power P_k[n] serve every part:

    * bits (14a):  dt B sum_n [a_s log2(1 + SINR (9)) + a_u log2(1 + SINR of the silent UAV)];
    * harvest:     (a_w + a_s) dt Phi(p_in (11)); spent: (a_s + a_u) dt P_k; (14b) on the
      cumulative sums (the charging parts precede the upload-only part within a slot);
    * energy:      propulsion (12) (or the rotary-wing flights and hover, section 7.4) +
      dt sum_n (a_w + a_s)(1 + kappa) trace X[n] (13);
    * P_max (14d): (1 + kappa) trace X[n] <= P_max in every slot with a charging part.

    Parameters
    ----------
    scenario : Scenario
    q : array, shape (N, 2)
        Hover points q_u[1..N], m (q[0] = q_ui and q[N+1] = q_uf are fixed, (14c)).
    P : array, shape (N, K)
        Device transmit powers, W.
    X : array of complex, shape (N, M, M)
        Energy-beam covariances, W.
    alpha : array, shape (N,), optional
        Half duplex: a_w = alpha[n], a_s = 0, a_u = 1 - alpha[n].
    fractions : array, shape (N, 3), optional
        Hybrid: (a_w, a_s, a_u) of every slot. Neither given: the paper's full duplex,
        (0, 1, 0) in every slot.
    initial_energy : array, shape (K,), optional
        Energy each device holds before slot 1, J (default 0: the paper's (14b)).
    durations : array, shape (N, 3), optional
        Seconds of the parts (WPT only, simultaneous, upload only) of every slot. With free
        durations (``scenario.durations == "free"``) they are the decision: bits, harvest,
        upload and WPT energies use them, every hover second costs the hover power P(0)
        (docs/formulation.md, section 7.5), and ``alpha``/``fractions`` are only reported.
        Default (and with fixed durations, where a given value must be the grid): (T/N) x
        the decision's fractions.
    flight_times : array, shape (N + 1,), optional
        Seconds of every flight: with free durations each costs t P(d / t) and must hold
        d <= v_max t; the sum of durations and flight times is at most ``T_max``. Default
        (and with fixed durations): t_move.

    Returns
    -------
    Report

    Raises
    ------
    ValueError
        If an array has the wrong shape or contains NaN/inf, or both alpha and fractions
        are given.
    """
    design = design_of(alpha, fractions)
    checked = check_decision(scenario, q, P, X, alpha, fractions)
    q, P, X = checked[:3]
    F_given = design.slot_fractions(scenario.N, checked[3] if len(checked) > 3 else None)
    grid = fixed_durations(scenario, np.clip(F_given, 0.0, 1.0))
    given = durations is not None or flight_times is not None
    D, t_fly = (check_durations(scenario, grid[0] if durations is None else durations,
                                grid[1] if flight_times is None else flight_times)
                if given else grid)
    if scenario.free_durations:
        return _evaluate_free(scenario, design, q, P, X, F_given, D, t_fly, initial_energy)
    dt = scenario.slot_time
    # Evaluate the physics on the Hermitian part and report asymmetry as its own violation;
    # the fractions are clipped to [0, 1] for the physics, leaving them is a violation.
    Xh = 0.5 * (X + np.conj(np.swapaxes(X, 1, 2)))
    F = np.clip(F_given, 0.0, 1.0)
    charge = design.charge(F)  # a_w + a_s: the parts with the beam on
    upload = design.upload(F)  # a_s + a_u: the parts with uploads
    Pplus = np.maximum(P, 0.0)
    Ep = propulsion_energy(scenario, q)
    p_peak = wpt_power(scenario, Xh)  # power while the beam is on, W
    p_wpt = charge * p_peak  # slot average, W
    rate, s, s_silent = _upload_rates(scenario, q, Pplus, Xh, F, design)
    bits = dt * scenario.B * np.sum(rate, axis=0)
    harvested = dt * charge[:, None] * harvested_power(scenario, q, Xh)
    spent = dt * upload[:, None] * P
    start = np.zeros(scenario.K) if initial_energy is None else np.asarray(initial_energy,
                                                                            float)
    stored = start + np.cumsum(harvested - spent, axis=0)
    speed = flight_lengths(scenario, q) / scenario.t_move
    min_eig = float(np.min(np.linalg.eigvalsh(Xh))) if X.size else 0.0
    charging = charge > 0
    p_over = float(np.max(p_peak[charging] - scenario.p_max)) if np.any(charging) else 0.0
    violations = {
        "bits": float(np.max(np.maximum(0.0, (scenario.R - bits) / scenario.R))),
        "energy_causality": float(max(0.0, -np.min(stored))),
        "speed": float(max(0.0, np.max(speed - scenario.v_max))),
        "p_max": float(max(0.0, p_over)),
        "X_hermitian": float(np.max(np.abs(X - np.conj(np.swapaxes(X, 1, 2))))),
        "X_psd": float(max(0.0, -min_eig)),
        "P_nonnegative": float(max(0.0, -np.min(P))),
    }
    if design.free_fractions:
        violations["fractions"] = float(max(0.0, -np.min(F_given), np.max(F_given) - 1.0,
                                            np.max(np.abs(np.sum(F_given, 1) - 1.0))))
    if given:  # fixed durations: a given value must be the grid
        violations["durations"] = float(max(np.max(np.abs(D - grid[0])),
                                            np.max(np.abs(t_fly - grid[1]))))
    hover = hover_energy(scenario)
    # The flights, then the hover energy (0.0 without one: x + 0.0 is x, so the sum is the
    # paper's to the bit), then the WPT energy of (13).
    propulsion = float(np.sum(Ep)) + hover
    energy = float(propulsion + dt * np.sum(p_wpt))
    if scenario.battery_wh is not None:
        violations["battery"] = float(max(0.0, energy - scenario.battery_joules))
    return Report(
        energy=energy,
        propulsion_energy=propulsion,
        wpt_energy=float(dt * np.sum(p_wpt)),
        propulsion_per_flight=Ep,
        wpt_power=p_wpt,
        bits=bits,
        sinr=s,
        harvested=harvested,
        spent=spent,
        stored_energy=stored,
        speed=speed,
        violations=violations,
        fractions=F_given,
        design=design,
        sinr_silent=s_silent,
        hover_energy=hover,
        durations=grid[0],
        flight_times=grid[1],
        mission_time=float(scenario.T + np.sum(grid[1])),
        state_of_charge=state_of_charge(scenario, Ep, hover / scenario.N + dt * p_wpt),
    )


def _evaluate_free(scenario: Scenario, design: Design, q: np.ndarray, P: np.ndarray,
                   X: np.ndarray, F_given: np.ndarray, D: np.ndarray, t_fly: np.ndarray,
                   initial_energy) -> Report:
    """:func:`evaluate` with free durations (docs/formulation.md, section 7.5): the slot parts
    last D[n] = (d_w, d_s, d_u) s, the flights t_fly s; the same physics as the fixed grid
    with (T/N) a_x replaced by d_x, plus P(0) per hover second and t P(d / t) per flight."""
    Xh = 0.5 * (X + np.conj(np.swapaxes(X, 1, 2)))
    unused = [i for i, part in enumerate(SLOT_PARTS) if not design.uses(part)]
    Dp = np.maximum(D, 0.0)  # the physics on the non-negative part; the rest is a violation
    Dp[:, unused] = 0.0
    charge = Dp[:, 0] + Dp[:, 1]  # seconds with the beam on
    upload = Dp[:, 1] + Dp[:, 2]  # seconds with uploads
    Pplus = np.maximum(P, 0.0)
    p_peak = wpt_power(scenario, Xh)
    rate = np.zeros((scenario.N, scenario.K))
    s_sim = s_silent = None
    if design.uses("simultaneous"):
        s_sim = np.maximum(sinr(scenario, q, Pplus, Xh), 0.0)
        rate = rate + Dp[:, 1][:, None] * np.log2(1.0 + s_sim)
    if design.uses("upload"):
        s_silent = half_duplex_sinr(scenario, q, Pplus)
        rate = rate + Dp[:, 2][:, None] * np.log2(1.0 + s_silent)
    bits = scenario.B * np.sum(rate, axis=0)
    harvested = charge[:, None] * harvested_power(scenario, q, Xh)
    spent = upload[:, None] * P
    start = np.zeros(scenario.K) if initial_energy is None else np.asarray(initial_energy,
                                                                            float)
    stored = start + np.cumsum(harvested - spent, axis=0)
    t_plus = np.maximum(t_fly, 0.0)
    Ep, speed = flight_energy(scenario, flight_lengths(scenario, q), t_plus)
    min_eig = float(np.min(np.linalg.eigvalsh(Xh))) if X.size else 0.0
    charging = charge > 0
    p_over = float(np.max(p_peak[charging] - scenario.p_max)) if np.any(charging) else 0.0
    hover_seconds = float(np.sum(Dp))
    mission = hover_seconds + float(np.sum(t_plus))
    bad_parts = [0.0, float(-np.min(D)), float(-np.min(t_fly))]
    if unused:
        bad_parts.append(float(np.max(np.abs(D[:, unused]))))
    violations = {
        "bits": float(np.max(np.maximum(0.0, (scenario.R - bits) / scenario.R))),
        "energy_causality": float(max(0.0, -np.min(stored))),
        "speed": float(max(0.0, np.max(speed - scenario.v_max))),
        "p_max": float(max(0.0, p_over)),
        "X_hermitian": float(np.max(np.abs(X - np.conj(np.swapaxes(X, 1, 2))))),
        "X_psd": float(max(0.0, -min_eig)),
        "P_nonnegative": float(max(0.0, -np.min(P))),
        "durations": max(bad_parts),
        "mission_time": float(max(0.0, mission - scenario.mission_time_cap)),
    }
    hover_power = float(scenario.propulsion.hover_power(scenario))
    hover = hover_power * hover_seconds
    wpt = float(np.sum(charge * p_peak))
    propulsion = float(np.sum(Ep)) + hover
    energy = propulsion + wpt
    if scenario.battery_wh is not None:
        violations["battery"] = float(max(0.0, energy - scenario.battery_joules))
    slot = np.sum(Dp, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        F = np.where(slot[:, None] > 0, Dp / np.where(slot > 0, slot, 1.0)[:, None], F_given)
    return Report(
        energy=float(energy),
        propulsion_energy=propulsion,
        wpt_energy=wpt,
        propulsion_per_flight=Ep,
        wpt_power=np.where(slot > 0, charge * p_peak / np.where(slot > 0, slot, 1.0), 0.0),
        bits=bits,
        sinr=s_sim if s_sim is not None else s_silent,
        harvested=harvested,
        spent=spent,
        stored_energy=stored,
        speed=speed,
        violations=violations,
        fractions=F,
        design=design,
        sinr_silent=s_silent,
        hover_energy=hover,
        durations=np.array(D, float),
        flight_times=np.array(t_fly, float),
        mission_time=mission,
        state_of_charge=state_of_charge(
            scenario, Ep, hover_power * np.sum(Dp, axis=1) + charge * p_peak),
    )
