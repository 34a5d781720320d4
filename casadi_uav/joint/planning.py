"""Plans of the rest of a mission: parametric steps of the joint NLP for callers that solve
many times (a UAV re-planning in flight; docs/formulation.md, section 2.8).

A plan covers the H slots still ahead. The UAV hovers at its first hover point (fixed), each
device holds some energy (the initial stored energy E0 of (14b)) and has delivered some bits
(the lower bound of its row (14a) drops accordingly). The channels of the slots ahead are given
as S sampled futures (scenarios of H slots that differ only in h and H_si): one NLP over all of
them (:class:`~casadi_uav.joint.structure.Layout` with ``samples``) with

* one trajectory for every sample;
* the decisions of the first ``shared`` slots shared by every sample (``shared = 1``: the
  current slot, whose channel is known, is decided once, the later ones per sample -- the
  receding-horizon step; ``shared = H``: one plan for every sample -- the open-loop plan);
* (14a) and (14b) for each sample, and the objective propulsion (12) plus the mean over the
  samples of their WPT energy.

With one sample it is the ordinary NLP of the H slots. :class:`HorizonPlanner` builds the NLP
once per structure (through :func:`casadi_uav.joint.solver.get_solver`), :meth:`Plan.shifted`
moves a plan's primal and dual vectors onto the horizon one slot shorter for the next warm
start.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model import FEASIBILITY_TOL, Design, evaluate
from ..scenario import Scenario
from .factor import default_factor
from .formulation import START_POWER, START_TRACE_X, start_power_scale
from .key import NlpKey
from .solver import SOLVE_LOCK, JointNLP, _InterruptGuard, get_solver

__all__ = ["HorizonPlanner", "Plan", "stack_samples"]


def stack_samples(scenarios: Sequence[Scenario]) -> Scenario:
    """The S sampled futures (scenarios of H slots, equal but for h and H_si) as one scenario
    of S x H slots (sample-major), with the same slot time.

    Raises
    ------
    ValueError
        When the scenarios differ in anything but their channels.
    """
    first = scenarios[0]
    for other in scenarios[1:]:
        if other.shape != first.shape or not other.replace(h=first.h, H_si=first.H_si).equals(
                first):
            raise ValueError("the sampled futures must be equal but for their channels h and "
                             "H_si")
    if len(scenarios) == 1:
        return first
    n = first.N * len(scenarios)
    return first.replace(N=n, T=first.slot_time * n,
                         h=np.concatenate([s.h for s in scenarios]),
                         H_si=np.concatenate([s.H_si for s in scenarios]))


@dataclass
class Plan:
    """A plan of the H slots ahead over S sampled futures (:class:`HorizonPlanner`).

    Attributes
    ----------
    q : ndarray, shape (H, 2)
        Hover points, m (q[0] the one the UAV hovers at).
    P : ndarray, shape (S, H, K)
        Device powers per sample, W (the shared slots are equal in every sample).
    X : ndarray of complex, shape (S, H, M, M)
        Beams per sample, W.
    fractions : ndarray, shape (S, H, 3)
        Slot fractions (WPT only, simultaneous, upload only) per sample.
    design : Design
    converged : bool
        IPOPT reported success at a finite point.
    feasible : bool
        Every sample's plan passes the evaluator from the stored energy, for the remaining
        demand (at :data:`casadi_uav.model.FEASIBILITY_TOL`).
    solver_status : str
    iterations : int
    solve_time, build_time : float
        s.
    expected_energy : float
        Objective: propulsion plus the mean WPT energy over the samples, J.
    vectors : dict
        ``x``, ``lam_x``, ``lam_g`` of the solve (warm start of the next step).
    layout : Layout
    """

    q: np.ndarray
    P: np.ndarray
    X: np.ndarray
    fractions: np.ndarray
    design: Design
    converged: bool
    feasible: bool
    solver_status: str
    iterations: int
    solve_time: float
    build_time: float
    expected_energy: float
    vectors: dict = field(repr=False, default_factory=dict)
    layout: Any = field(repr=False, default=None)

    @property
    def horizon(self) -> int:
        """Slots planned, H."""
        return int(self.q.shape[0])

    @property
    def samples(self) -> int:
        """Sampled futures, S."""
        return int(self.P.shape[0])

    def current(self) -> dict[str, np.ndarray]:
        """The decisions of the first slot (shared by every sample when ``shared`` >= 1):
        ``P`` (K,) W, ``X`` (M, M) W, ``fractions`` (3,), and the next hover point ``q_next``
        (2,) m (None when H = 1)."""
        return {"P": self.P[0, 0], "X": self.X[0, 0], "fractions": self.fractions[0, 0],
                "q_next": self.q[1] if self.horizon > 1 else None}

    def shifted(self, slots: int = 1) -> dict[str, np.ndarray]:
        """The plan's vectors on the horizon ``slots`` slots shorter: a warm start of the
        next step (:meth:`Layout.shift`)."""
        x, lam_x, lam_g = self.layout.shift(self.vectors["x"], self.vectors["lam_x"],
                                            self.vectors["lam_g"], slots)
        return {"x": x, "lam_x": lam_x, "lam_g": lam_g}


class HorizonPlanner:
    """Plans of the H slots ahead over S sampled futures (module docstring).

    Parameters
    ----------
    key : NlpKey
        The structure of the plan (:class:`~casadi_uav.joint.key.NlpKey`, e.g.
        ``NlpKey.of(scenario, design, samples=S, shared=1)``): its N is the horizon H of
        slots ahead, its ``samples`` the sampled futures S, its ``shared`` the leading slots
        whose decisions every sample shares (at most H), its factor of X default by size
        (never the rank-1 factor with several samples, whose certificate needs one sample).
    """

    def __init__(self, key: NlpKey) -> None:
        if key.factor is None and key.samples > 1:
            key = key.replace(factor=default_factor(key.N))
        t0 = time.perf_counter()
        self.nlp: JointNLP = get_solver(key)
        self.build_time = time.perf_counter() - t0
        self.key = key
        self.K, self.M, self.H, self.samples = key.K, key.M, key.N, key.samples
        self.design = key.design

    # ------------------------------------------------------------- vectors
    def encode(self, scenarios: Sequence[Scenario], q: np.ndarray, P: np.ndarray,
               X: np.ndarray, fractions: np.ndarray | None = None,
               initial_energy: np.ndarray | None = None, jitter: float = 0.0) -> np.ndarray:
        """Primal vector of a plan (q (H, 2); P (S, H, K); X (S, H, M, M); fractions
        (S, H, 3)), with consistent lifted values and states per sample."""
        form, layout = self.nlp.formulation, self.nlp.layout
        parts = []
        for s, scenario in enumerate(scenarios):
            F = None if fractions is None else fractions[s]
            parts.append(form.encode(scenario, q, P[s], X[s], jitter, F,
                                     None if F is None else self.design, initial_energy))
        virtual = {name: (parts[0][name] if name == "q" else
                          np.concatenate([p[name] for p in parts], axis=1))
                   for name in parts[0]}
        return layout.x_vector(layout.from_virtual(virtual))

    def decode(self, scenarios: Sequence[Scenario], x: np.ndarray) -> dict[str, np.ndarray]:
        """q (H, 2), P (S, H, K), X (S, H, M, M), fractions (S, H, 3) of a primal vector."""
        form, layout = self.nlp.formulation, self.nlp.layout
        virtual = layout.to_virtual(layout.x_blocks(x))
        H = self.H
        out: dict[str, list] = {"P": [], "X": [], "fractions": []}
        for s, scenario in enumerate(scenarios):
            blocks = {k: (v if k == "q" else v[:, s * H:(s + 1) * H])
                      for k, v in virtual.items()}
            d = form.decode(blocks, scenario)
            out["P"].append(d["P"])
            out["X"].append(d["X"])
            design = self.design
            out["fractions"].append(design.slot_fractions(
                H, None if design.key is None else d[design.key]))
        return {"q": virtual["q"].T, **{k: np.array(v) for k, v in out.items()}}

    # ------------------------------------------------------------- the step
    def plan(self, scenarios: Sequence[Scenario], *, first_q: np.ndarray | None = None,
             initial_energy: np.ndarray | None = None, bits_lower: np.ndarray | None = None,
             warm: dict | None = None, start: dict | None = None,
             ipopt_options: dict | None = None) -> Plan:
        """Solve the plan of the slots ahead.

        Parameters
        ----------
        scenarios : sequence of Scenario
            S sampled futures of the H slots ahead (equal but for h and H_si; in the shared
            slots their channels should be equal too, e.g. the revealed current channel).
            ``q_start`` of each is the point the UAV flew from (its flight is sunk).
        first_q : ndarray, shape (2,), optional
            The hover point the UAV is at (fixed), m.
        initial_energy : ndarray, shape (K,), optional
            Energy each device holds, J (default 0).
        bits_lower : ndarray, shape (K,), optional
            Remaining demand as a fraction of R_k (default 1; <= 0: delivered).
        warm : dict, optional
            ``x``, ``lam_x``, ``lam_g`` of this layout (e.g. :meth:`Plan.shifted` of the
            previous step): IPOPT's warm start.
        start : dict, optional
            A primal start as a decision (``q``, ``P``, ``X``[, ``fractions``], shapes as in
            :meth:`encode`) when there is no ``warm``; default: the default start on the
            straight line from ``first_q`` to q_uf.
        ipopt_options : dict, optional
            Overrides of the IPOPT options.

        Returns
        -------
        Plan
        """
        if len(scenarios) != self.samples:
            raise ValueError(f"the planner takes {self.samples} sampled futures, got "
                             f"{len(scenarios)}")
        stacked = stack_samples(scenarios)
        nlp = self.nlp
        bounds = nlp.step_bounds(first_q=first_q, bits_lower=bits_lower)
        E0 = None if initial_energy is None else np.maximum(np.asarray(initial_energy, float),
                                                            0.0)
        lam_x0 = lam_g0 = None
        scale = start_power_scale(scenarios[0])
        if warm is not None:
            x0, lam_x0, lam_g0 = warm["x"], warm.get("lam_x"), warm.get("lam_g")
        else:
            if start is None:
                q0 = _straight(scenarios[0], first_q)
                S, H, K, M = self.samples, self.H, self.K, self.M
                X0 = np.broadcast_to((scale * START_TRACE_X / M) * np.eye(M),
                                     (S, H, M, M)).astype(complex)
                form = nlp.formulation
                F0 = (np.broadcast_to(form.start_fractions(None, None), (S, H, 3))
                      if form.design.free_fractions else None)
                start = {"q": q0, "P": np.full((S, H, K), scale * START_POWER), "X": X0,
                         "fractions": F0}
            x0 = self.encode(scenarios, start["q"], start["P"], start["X"],
                             start.get("fractions"), E0, jitter=1e-6 * scale)
        p = nlp.parameters(stacked, initial_energy=E0)
        solver, build = nlp.solver(ipopt_options, warm=lam_x0 is not None)
        args = {"x0": x0, "p": p, "lbx": bounds[0], "ubx": bounds[1], "lbg": bounds[2],
                "ubg": bounds[3]}
        if lam_x0 is not None:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        with SOLVE_LOCK, _InterruptGuard():
            t0 = time.perf_counter()
            out = solver(**args)
            solve_time = time.perf_counter() - t0
            stats = solver.stats()
        x = np.array(out["x"]).ravel()
        finite = bool(np.all(np.isfinite(x)))
        d = self.decode(scenarios, x if finite else np.nan_to_num(np.asarray(x0, float)))
        converged = bool(stats.get("success", False)) and finite
        feasible = finite and all(
            _step_feasible(sc, d["q"], d["P"][s], d["X"][s], d["fractions"][s], E0,
                           bits_lower)
            for s, sc in enumerate(scenarios))
        return Plan(q=d["q"], P=d["P"], X=d["X"], fractions=d["fractions"],
                    design=self.design, converged=converged, feasible=feasible,
                    solver_status=str(stats.get("return_status", "unknown")),
                    iterations=int(stats.get("iter_count", 0)), solve_time=solve_time,
                    build_time=self.build_time + build, expected_energy=float(out["f"]),
                    vectors={"x": x, "lam_x": np.array(out["lam_x"]).ravel(),
                             "lam_g": np.array(out["lam_g"]).ravel()},
                    layout=nlp.layout)


def _straight(scenario: Scenario, first_q: np.ndarray | None) -> np.ndarray:
    """H points from ``first_q`` (default q_start) evenly towards q_end, m."""
    a = scenario.q_start if first_q is None else np.asarray(first_q, float)
    b = scenario.q_end
    H = scenario.N
    t = np.arange(H)[:, None] / H
    return a[None, :] + t * (b - a)[None, :]


def _step_feasible(scenario: Scenario, q, P, X, F, E0, bits_lower) -> bool:
    """The evaluator's verdict on one sample of a plan: from the stored energy E0, for the
    remaining demand bits_lower R (J, fraction)."""
    rep = evaluate(scenario, q, P, X, fractions=F, initial_energy=E0)
    need = scenario.R * (1.0 if bits_lower is None else np.asarray(bits_lower, float))
    short = float(np.max(np.maximum(0.0, (need - rep.bits) / scenario.R)))
    others = max((v for k, v in rep.violations.items() if k != "bits"), default=0.0)
    return max(short, others) <= FEASIBILITY_TOL
