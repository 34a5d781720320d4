"""Re-seeding collapsed beams: the saddle of X = V V^H at V = 0.

With the factor X[n] = V V^H (:mod:`casadi_uav.joint.factor`), a slot whose beam the
iterates switch off has V -> 0, and IPOPT's Newton steps shrink V geometrically (the
objective and the p_max row are quadratic in V): slots switched off during the search reach
trace X = 1e-20 to 1e-137 W. V = 0 is a stationary point of every slot term (all are
quadratic in V), so when the multipliers later say that the slot should charge -- the
Lagrangian's gradient in X, Z[n] = c0[n] I - sum_k (mu_y,k D_k / c_k + mu_w,k G_k), has a
negative eigenvalue (:meth:`SlotModel.x_gradient`) -- the slot sits on a saddle, and the
inertia-corrected Newton steps grow V only by a bounded factor per iteration: on
K = M = 4, N = 1024, seed 4, one slot needed 217 iterations to grow from trace 1e-137 W
back to 1e-3 W while the rest of the problem had converged (docs/performance.md, "Long
missions: collapsed beams").

:class:`CollapseMonitor` watches the iterates (an IPOPT iteration callback, every
iteration): a slot is *collapsed* when trace X[n] < :data:`RESEED_OFF_TRACE` and the
smallest eigenvalue of Z[n] / c0[n] is below -:data:`RESEED_CERTIFICATE` at
:data:`RESEED_PERSIST` consecutive iterations. IPOPT is then stopped, the collapsed slots get
the beam X[n] = tau u u^H along the eigenvector u of that eigenvalue (the direction of
steepest second-order descent, tau = :data:`RESEED_TRACE`), the lifted values and the stored
energy are made consistent (:meth:`SlotModel.reseed_blocks`), and IPOPT continues from
there with the multipliers of the stop (warm start), at most :data:`MAX_RESEEDS` times per
solve. The problem is unchanged: only the path to a KKT point is.

Only the full-duplex design with one sampled future is watched (:func:`supports_reseed`):
Z[n] above is its X-gradient (the designs with slot fractions scale the terms by them), and
the sampled futures of :mod:`casadi_uav.joint.planning` share slot columns between samples.
"""

from __future__ import annotations

import numpy as np

from ..channel import channel_coefficients
from ..scenario import Scenario
from .parameters import NlpScales

__all__ = ["RESEED_MIN_SLOTS", "RESEED_OFF_TRACE", "RESEED_CERTIFICATE", "RESEED_PERSIST",
           "RESEED_TRACE", "MAX_RESEEDS", "CollapseMonitor", "reseeded_x", "supports_reseed",
           "reseed_default"]

#: Smallest N whose solves are watched by default (below it the iterates and timings of
#: before are kept exactly; paper-size results unchanged).
RESEED_MIN_SLOTS = 256
#: A slot whose trace X is below this is off, W at the default noise power (scaled like the
#: jitter of a start, :func:`~casadi_uav.joint.formulation.start_scales`; charging slots carry
#: 1e-3 to 5 W at the optima measured). Only a deep collapse counts: with 1e-8 W the first
#: re-seed came in the middle of the search (N = 1024, seed 0, iteration 61) and the solve
#: ended 1.1e-3 higher.
RESEED_OFF_TRACE = 1e-12
#: Relative smallest eigenvalue of Z[n] / c0[n] below -RESEED_CERTIFICATE: the slot should
#: charge (converged points measure >= -1.1e-6; see ``JointOptions.rank1_certificate_tol``).
RESEED_CERTIFICATE = 1e-3
#: Consecutive iterations a slot must be collapsed before the solve is stopped.
RESEED_PERSIST = 2
#: Trace of the new beam, W at the default noise power (scaled like RESEED_OFF_TRACE).
RESEED_TRACE = 1e-4
#: Re-seeds per solve at most (the last continuation runs to IPOPT's own end).
MAX_RESEEDS = 8


def supports_reseed(nlp) -> bool:
    """Whether a :class:`~casadi_uav.joint.solver.JointNLP` can be watched: the full-duplex
    design (its X-gradient, :meth:`SlotModel.x_gradient`) with one sampled future."""
    return bool(nlp.formulation.certifies_rank1) and nlp.samples == 1


def reseed_default(nlp, reseed: bool | None) -> bool:
    """``JointOptions.reseed`` for an NLP: None -> N >= :data:`RESEED_MIN_SLOTS`; always
    False where :func:`supports_reseed` is not."""
    if not supports_reseed(nlp):
        return False
    return nlp.N >= RESEED_MIN_SLOTS if reseed is None else bool(reseed)


class CollapseMonitor:
    """Detect collapsed slots from IPOPT's iterates (module docstring).

    Parameters
    ----------
    formulation : SlotModel
        Provides ``x_gradient`` (the full-duplex design).
    layout : Layout
        Offsets of S in x and of the lifting and p_max rows in g (one sample).
    scenario : Scenario
    scales : NlpScales
        The NLP's units (:func:`~casadi_uav.joint.parameters.nlp_scales`).
    power_scale : float
        Factor on the thresholds, which are powers (the beam factor of
        :func:`~casadi_uav.joint.formulation.start_scales`).

    Attributes
    ----------
    flagged : ndarray of int or None
        The collapsed slots when the last check asked IPOPT to stop.
    """

    def __init__(self, formulation, layout, scenario: Scenario, scales: NlpScales,
                 power_scale: float) -> None:
        self.formulation, self.layout, self.scenario = formulation, layout, scenario
        self.scales = scales
        coef = channel_coefficients(scenario)
        self.forms = (coef.interference / coef.noise[:, :, None, None], coef.harvest)
        # trace S^2 is trace X in beam units
        self.off = RESEED_OFF_TRACE * power_scale / scales.beam
        self.count = np.zeros(scenario.N, int)
        self.flagged: np.ndarray | None = None
        self.active = True

    def reset(self, active: bool = True) -> None:
        """Forget the counts (after a re-seed); ``active=False`` stops watching."""
        self.count[:] = 0
        self.flagged = None
        self.active = active

    def should_charge(self, lam_g: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """Per slot of ``slots``: is the smallest eigenvalue of Z[n] / c0[n]
        (:meth:`SlotModel.x_gradient`) below -RESEED_CERTIFICATE? Gershgorin's discs clear
        most slots without an eigenvalue decomposition."""
        Z, c0 = self.formulation.x_gradient(self.scenario, lam_g, self.layout.g_slices,
                                            self.scales, forms=self.forms, slots=slots)
        diagonal = np.real(np.einsum("nii->ni", Z))
        radius = np.sum(np.abs(Z), axis=2) - np.abs(diagonal)
        limit = -RESEED_CERTIFICATE * c0
        result = np.zeros(len(slots), bool)
        doubtful = np.flatnonzero(np.min(diagonal - radius, axis=1) < limit)
        if doubtful.size:
            result[doubtful] = np.linalg.eigvalsh(Z[doubtful])[:, 0] < limit[doubtful]
        return result

    def check(self, x: np.ndarray, lam_g: np.ndarray) -> bool:
        """One iteration: True when IPOPT should stop (``flagged`` set).

        Parameters
        ----------
        x : ndarray, shape (nx,)
            The iterate.
        lam_g : ndarray, shape (ng,)
            Its constraint multipliers (CasADi's sign).
        """
        if not self.active:
            return False
        S = x[self.layout.x_slices["S"]].reshape(-1, self.scenario.N, order="F")
        trace = np.sum(S**2, axis=0)
        off = trace < self.off
        if not np.any(off):
            self.count[:] = 0
            return False
        slots = np.flatnonzero(off)
        collapsed = np.zeros(self.scenario.N, bool)
        collapsed[slots] = self.should_charge(lam_g, slots)
        self.count = np.where(collapsed, self.count + 1, 0)
        if np.any(self.count >= RESEED_PERSIST):
            self.flagged = np.flatnonzero(collapsed)
            return True
        return False


def reseeded_x(nlp, scenario: Scenario, x: np.ndarray, lam_g: np.ndarray, slots: np.ndarray,
               power_scale: float, q_fixed: np.ndarray | None = None,
               scales: NlpScales | None = None) -> np.ndarray:
    """x with a beam of trace RESEED_TRACE * power_scale (W) along the most negative
    eigenvector of Z[n] in each of ``slots`` (lifted values and stored energy consistent).

    Parameters
    ----------
    nlp : JointNLP
        A full-duplex NLP with one sample (:func:`supports_reseed`).
    scenario : Scenario
    x, lam_g : ndarray
        The iterate at the stop and its constraint multipliers.
    slots : ndarray of int
        The collapsed slots.
    power_scale : float
        Factor on RESEED_TRACE (:class:`CollapseMonitor`).
    q_fixed : ndarray, shape (N, 2), optional
        The trajectory of a fixed-trajectory NLP, m.
    scales : NlpScales, optional
        The NLP's units (default :func:`~casadi_uav.joint.parameters.nlp_scales`).

    Returns
    -------
    ndarray, shape (nx,)
    """
    form, layout = nlp.formulation, nlp.layout
    slots = np.asarray(slots, int)
    Z, _ = form.x_gradient(scenario, lam_g, layout.g_slices, scales, slots=slots)
    _, vectors = np.linalg.eigh(Z)
    u = vectors[:, :, 0]  # (slots, M)
    X = (RESEED_TRACE * power_scale) * np.einsum("si,sj->sij", u, u.conj())
    blocks = layout.x_blocks(np.array(x, float))
    q = np.asarray(q_fixed, float) if q_fixed is not None else blocks["q"].T
    blocks = form.reseed_blocks(scenario, blocks, q, slots, X, scales)
    return layout.x_vector(blocks)
