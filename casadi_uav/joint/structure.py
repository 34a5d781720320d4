"""The stage structure every joint-NLP formulation shares (docs/formulation.md, section 2).

A formulation (:class:`casadi_uav.joint.formulation.SlotModel`) only describes one hover
slot: its variables (:class:`Block`), its running states (:class:`State`), the rows it adds
to the constraints (:class:`Output`) and their physics. This module turns that description
into the NLP over N slots, the same way for every formulation:

* x = [q (joint mode), the slot blocks, the states], each block (rows x N) column-major;
* g = the outputs in order (an output of kind ``"sum"`` is summed over the slots into one
  row per entry, the others give rows x N), then the N + 1 speed rows (14d) in joint mode;
* a state s (e.g. the stored energy E of (14b)) obeys s[n] = s[n-1] - loss[n], starting from
  a parameter (the energy stored before the first slot, 0 in the paper), written as the
  equality rows s[n] - s[n-1] + loss[n] = 0 (kind ``"state"``);
* an output of kind ``"lifting"`` is lifted - trace(E_k X) for the quadratic forms k it
  names, computed from the factor S (:mod:`casadi_uav.joint.factor`) by one dense product;
* the trajectory terms are shared: propulsion (12) in the objective and the speed rows
  (14d), which couple neighbouring slots only.

Per-slot expressions are CasADi Functions mapped over the N slots, so building stays cheap
as N grows; the exact derivatives are assembled from them in
:mod:`casadi_uav.joint.derivatives`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .factor import factor_columns, factor_matrix

__all__ = ["Block", "State", "Output", "Layout", "SlotFunctions", "slot_functions",
           "SymbolicNLP", "symbolic_nlp"]

INF = math.inf


@dataclass(frozen=True)
class Block:
    """A per-slot variable block: ``rows`` entries in every slot, with simple bounds.

    ``decision`` marks a decision of the slot (powers, beam, fractions): in an NLP over
    several sampled futures (:class:`Layout`, ``samples``), the first ``shared`` slots have one
    copy of it for every sample; lifted values (``decision=False``) always have one copy per
    sample.
    """

    name: str
    rows: int
    lower: float = -INF
    upper: float = INF
    decision: bool = True


@dataclass(frozen=True)
class State:
    """A running state (rows per slot): state[n] = state[n-1] - output[n], with state[-1] the
    parameter ``initial`` (e.g. the energy stored before the first slot) or 0.

    ``output`` names the slot :class:`Output` (kind ``"state"``) that is the loss per slot;
    ``final_lower`` bounds the state after the last slot (e.g. the cumulative bits >= 1).
    """

    name: str
    rows: int
    output: str
    lower: float = 0.0
    upper: float = INF
    final_lower: float | None = None
    initial: str | None = None


@dataclass(frozen=True)
class Output:
    """Rows a slot adds to the constraints g.

    Attributes
    ----------
    name : str
    rows : int
    kind : {"sum", "slot", "lifting", "state"}
        ``"sum"``: summed over the slots, one row per entry, bounds on the sum;
        ``"slot"``: one row per entry and slot; ``"lifting"``: lifted - quadratic form, = 0;
        ``"state"``: the loss of a :class:`State` (the state rows are = 0).
    lower, upper : float
        Bounds of the rows (``"sum"``, ``"slot"``).
    forms : tuple of int
        ``"lifting"``: the range [start, stop) of the slot's quadratic forms it lifts.
    decision_only : bool
        The rows depend on decision blocks and scenario constants only (not on the channel):
        in slots shared by several samples they are bounded once (the copies of the other
        samples are free rows, so no constraint appears twice).
    """

    name: str
    rows: int
    kind: str
    lower: float = 0.0
    upper: float = 0.0
    forms: tuple[int, int] = (0, 0)
    decision_only: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("sum", "slot", "lifting", "state"):
            raise ValueError(f"output {self.name}: unknown kind {self.kind!r}")


class Layout:
    """Offsets of the variable blocks in x and of the constraint blocks in g.

    An NLP may plan over ``samples`` sampled futures of the same N slots that share one
    trajectory (docs/formulation.md, section 2.8): the slots of sample s are the virtual slots
    v = s N + m, m = 0..N-1 (every slot function is mapped over the N_v = samples N virtual
    slots); the decision blocks of the first ``shared`` slots have one copy for all samples,
    every other block one per sample; the states run per sample; a "sum" output has one row
    per entry and sample. With one sample this is the plain N-slot NLP.

    Parameters
    ----------
    N : int
        Slots.
    fixed : bool
        Fixed-trajectory mode (q is a parameter, no speed rows).
    blocks : list of Block
        The formulation's per-slot variables (without q).
    states : list of State
    outputs : list of Output
    samples : int
        Sampled futures (default 1).
    shared : int
        Leading slots whose decisions every sample shares (0..N; only with samples > 1).
    """

    def __init__(self, N: int, fixed: bool, blocks: list[Block], states: list[State],
                 outputs: list[Output], samples: int = 1, shared: int = 0) -> None:
        self.N, self.fixed = int(N), bool(fixed)
        self.samples = int(samples)
        self.shared = int(shared) if self.samples > 1 else 0
        if self.samples < 1 or not 0 <= self.shared <= self.N:
            raise ValueError(f"samples = {samples} must be >= 1 and shared = {shared} in "
                             f"0..{self.N}")
        if fixed and self.samples > 1:
            raise ValueError("sampled futures need the joint mode (a free trajectory)")
        self.n_virtual = self.N * self.samples
        self.slot_blocks = ([] if fixed else [Block("q", 2)]) + list(blocks)
        self.states = list(states)
        self.outputs = list(outputs)
        self.x_slices: dict[str, slice] = {}
        start = 0
        for b in self.slot_blocks + self.states:
            self.x_slices[b.name] = slice(start, start + b.rows * self.columns(b))
            start += b.rows * self.columns(b)
        self.nx = start
        self.g_slices: dict[str, slice] = {}
        start = 0
        for o in self.outputs:
            length = o.rows * (self.samples if o.kind == "sum" else self.n_virtual)
            self.g_slices[o.name] = slice(start, start + length)
            start += length
        if not self.fixed:
            self.g_slices["speed"] = slice(start, start + self.N + 1)
            start += self.N + 1
        self.ng = start

    # ------------------------------------------------------------- columns
    def columns(self, block: Block | State) -> int:
        """Columns of a block in x: N for q, ``shared + samples (N - shared)`` for a decision
        block, samples N otherwise (states, lifted values)."""
        if isinstance(block, Block) and block.name == "q":
            return self.N
        if isinstance(block, Block) and block.decision:
            return self.shared + self.samples * (self.N - self.shared)
        return self.n_virtual

    def column_map(self, block: Block | State) -> np.ndarray:
        """The block column of each virtual slot v = s N + m, shape (N_v,)."""
        v = np.arange(self.n_virtual)
        s, m = v // self.N, v % self.N
        if isinstance(block, Block) and block.name == "q":
            return m
        if isinstance(block, Block) and block.decision:
            return np.where(m < self.shared, m,
                            self.shared + s * (self.N - self.shared) + (m - self.shared))
        return v

    def identity(self, block: Block | State) -> bool:
        """True when the block has one column per virtual slot, in order."""
        return self.columns(block) == self.n_virtual and (
            self.samples == 1 or not (isinstance(block, Block) and (
                block.name == "q" or (block.decision and self.shared > 0))))

    def block_index(self, name: str) -> np.ndarray:
        """Global x index of every entry of a block, shape (rows, its columns)."""
        block = next(b for b in self.slot_blocks + self.states if b.name == name)
        sl = self.x_slices[name]
        return np.arange(sl.start, sl.stop).reshape(block.rows, self.columns(block),
                                                    order="F")

    def z_index(self) -> np.ndarray:
        """Global x index of each slot variable in each virtual slot, shape (n_z, N_v)."""
        return np.vstack([self.block_index(b.name)[:, self.column_map(b)]
                          for b in self.slot_blocks])

    def z_offset(self, name: str) -> int:
        """Offset of a slot block inside the stacked slot variables z."""
        offset = 0
        for b in self.slot_blocks:
            if b.name == name:
                return offset
            offset += b.rows
        raise KeyError(name)

    def c_offset(self, name: str) -> int:
        """Offset of an output inside the stacked slot outputs c."""
        offset = 0
        for o in self.outputs:
            if o.name == name:
                return offset
            offset += o.rows
        raise KeyError(name)

    def bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbx, ubx, lbg, ubg): simple bounds of every block and row (shape-only)."""
        lbx, ubx = np.full(self.nx, -INF), np.full(self.nx, INF)
        for b in self.slot_blocks + self.states:
            lbx[self.x_slices[b.name]] = b.lower
            ubx[self.x_slices[b.name]] = b.upper
        for s in self.states:
            if s.final_lower is not None:  # the last column of each sample's state
                index = self.block_index(s.name)
                lbx[index[:, self.N - 1:: self.N].ravel()] = s.final_lower
        lbg, ubg = np.zeros(self.ng), np.zeros(self.ng)
        for o in self.outputs:
            if o.kind in ("sum", "slot"):
                lbg[self.g_slices[o.name]] = o.lower
                ubg[self.g_slices[o.name]] = o.upper
            if o.decision_only and self.shared and self.samples > 1:
                rows = np.arange(self.g_slices[o.name].start,
                                 self.g_slices[o.name].stop).reshape(o.rows, self.n_virtual,
                                                                     order="F")
                v = np.arange(self.n_virtual)
                copies = rows[:, (v >= self.N) & (v % self.N < self.shared)].ravel()
                lbg[copies], ubg[copies] = -INF, INF
        if not self.fixed:
            lbg[self.g_slices["speed"]], ubg[self.g_slices["speed"]] = -INF, 1.0
        return lbx, ubx, lbg, ubg

    # ------------------------------------------------------------- vectors
    def x_vector(self, blocks: dict[str, np.ndarray]) -> np.ndarray:
        """x from named blocks, each of shape (rows, its columns)."""
        return np.concatenate([np.asarray(blocks[b.name], float).reshape(-1, order="F")
                               for b in self.slot_blocks + self.states])

    def x_blocks(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Named blocks (rows, columns) of a primal vector x."""
        x = np.asarray(x, float).ravel()
        return {b.name: x[self.x_slices[b.name]].reshape(b.rows, self.columns(b), order="F")
                for b in self.slot_blocks + self.states}

    def to_virtual(self, blocks: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Named blocks with one column per virtual slot (rows, N_v); q keeps (2, N)."""
        return {b.name: (blocks[b.name] if isinstance(b, Block) and b.name == "q"
                         else blocks[b.name][:, self.column_map(b)])
                for b in self.slot_blocks + self.states}

    def from_virtual(self, virtual: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Inverse of :meth:`to_virtual`: a shared column takes sample 0's value."""
        out = {}
        for b in self.slot_blocks + self.states:
            value = np.asarray(virtual[b.name], float)
            if isinstance(b, Block) and b.name == "q":
                out[b.name] = value
                continue
            column = np.zeros((b.rows, self.columns(b)))
            cmap = self.column_map(b)
            column[:, cmap[::-1]] = value[:, ::-1]  # the first (sample 0) copy wins
            out[b.name] = column
        return out

    def shifted(self, slots: int = 1) -> Layout:
        """The layout of the same NLP with the first ``slots`` slots removed (a mission
        re-planned ``slots`` slots later; as many shared slots, at most the rest)."""
        if not 0 <= slots < self.N:
            raise ValueError(f"can shift by 0..{self.N - 1} slots, not {slots}")
        return Layout(self.N - slots, self.fixed, [b for b in self.slot_blocks
                                                   if b.name != "q"], self.states,
                      self.outputs, self.samples, min(self.shared, self.N - slots))

    def shift(self, x: np.ndarray, lam_x: np.ndarray | None = None,
              lam_g: np.ndarray | None = None, slots: int = 1):
        """Primal and dual vectors of a solution moved onto the horizon ``slots`` slots
        shorter (:meth:`shifted`): the first ``slots`` columns of every block and of every
        per-slot row are dropped (per sample; a newly shared slot takes sample 0's values),
        the summed rows keep their multipliers, and the speed rows drop the first ``slots``
        flights. A warm start of the re-planned mission.

        Parameters
        ----------
        x : ndarray, shape (nx,)
        lam_x : ndarray, shape (nx,), optional
        lam_g : ndarray, shape (ng,), optional
        slots : int
            Slots flown since the solution was planned.

        Returns
        -------
        tuple
            (x, lam_x, lam_g) of the shorter layout (None where not given).
        """
        short = self.shifted(slots)
        N, S = self.N, self.samples
        keep = np.arange(self.n_virtual) % N >= slots  # virtual slots of the new horizon

        def cut(vector: np.ndarray) -> np.ndarray:
            virtual = self.to_virtual(self.x_blocks(vector))
            moved = {k: (v[:, slots:] if k == "q" else v[:, keep]) for k, v in virtual.items()}
            return short.x_vector(short.from_virtual(moved))

        x_out = cut(x)
        lam_x_out = None if lam_x is None else cut(lam_x)
        lam_g_out = None
        if lam_g is not None:
            lam_g = np.asarray(lam_g, float).ravel()
            parts = []
            for o in self.outputs:
                rows = lam_g[self.g_slices[o.name]]
                if o.kind == "sum":
                    parts.append(rows)
                else:
                    parts.append(rows.reshape(o.rows, N * S, order="F")[:, keep]
                                 .reshape(-1, order="F"))
            if not self.fixed:
                parts.append(lam_g[self.g_slices["speed"]][slots:])
            lam_g_out = np.concatenate(parts)
        return x_out, lam_x_out, lam_g_out


@dataclass
class SlotFunctions:
    """The per-slot Functions (mapped over the slots by :func:`symbolic_nlp`).

    * ``quad`` (MX): s, slot_par -> quad (Q) = [trace(E_k X)]_k and ``products``, the
      entries of E_k S (2M x r, r the used columns of S) laid out as the formulation's
      ``forms.product_index`` says, so d quad_k / d S = 2 E_k S;
    * ``quad_hess`` (MX): mu (Q), slot_par -> vec(sum_k mu_k E_k) (4M^2): the Hessian of
      sum_k mu_k quad_k in each column of S is 2 sum_k mu_k E_k;
    * ``slot`` (SX): z, quad, slot_par, glob -> c (the stacked outputs), the slot's objective
      term, then the formulation's diagnostics;
    * ``jac`` (SX): z, slot_par, glob -> dc/dz with ``quad`` held fixed (it enters c
      linearly, so nothing is lost);
    * ``hess`` (SX): z, slot_par, glob, weights -> Hessian in z of weights . [c, objective]
      with ``quad`` held fixed.
    """

    quad: ca.Function
    quad_hess: ca.Function
    slot: ca.Function
    jac: ca.Function
    hess: ca.Function
    diagnostics: tuple[str, ...]


def slot_functions(formulation: Any, layout: Layout, table: Any) -> SlotFunctions:
    """Build the per-slot Functions of a formulation (see :class:`SlotFunctions`).

    Parameters
    ----------
    formulation : object
        Provides ``M``, ``factor``, ``n_forms``, ``n_s`` and
        ``slot_physics(v, quad, par)`` -> dict with one SX column per output name,
        ``"objective"`` and ``"diagnostics"`` (a dict of named SX columns).
    layout : Layout
    table : ParameterTable
        Slot entries (kind "slot") and global entries of the parameter vector.
    """
    M, Q = formulation.M, formulation.n_forms
    v = {b.name: ca.SX.sym(b.name, b.rows) for b in layout.slot_blocks}
    z = ca.vertcat(*v.values())
    quad = ca.SX.sym("quad", Q)
    slot_par = ca.SX.sym("slot_par", table.rows("slot"))
    glob = ca.SX.sym("glob", table.rows("global"))
    par = dict(table.split("slot", slot_par))
    par.update(table.split("global", glob))
    if layout.fixed:
        v["q"] = par["q_fixed"]
    phys = formulation.slot_physics(v, quad, par)
    c = ca.vertcat(*[phys[o.name] for o in layout.outputs])
    objective = phys["objective"]
    diagnostics = phys.get("diagnostics", {})
    weights = ca.SX.sym("weights", c.numel() + 1)
    lagrangian = ca.dot(weights, ca.vertcat(c, objective))
    hess = ca.hessian(lagrangian, z)[0]
    jac = ca.jacobian(c, z)
    names = ["z", "slot_par", "glob"]

    # Quadratic forms in MX (:mod:`casadi_uav.joint.forms`): S (2M x r) from its free entries
    # by a constant selection; the forms' data are rows of the slot's parameter column.
    s_mx = ca.MX.sym("S", formulation.n_s)
    slot_par_mx = ca.MX.sym("slot_par", table.rows("slot"))
    par_mx = table.split("slot", slot_par_mx)
    S_mx = factor_matrix(s_mx, M, formulation.factor)  # the r used columns of S
    r = factor_columns(M, formulation.factor)
    quad_mx, products = formulation.forms.build(S_mx, par_mx, r)
    mu = ca.MX.sym("mu", Q)
    weighted = formulation.forms.weighted(mu, par_mx)  # vec(sum_k mu_k E_k)
    return SlotFunctions(
        quad=ca.Function("slot_quad", [s_mx, slot_par_mx], [quad_mx, products],
                         ["s", "slot_par"], ["quad", "products"]),
        quad_hess=ca.Function("slot_quad_hess", [mu, slot_par_mx], [weighted],
                              ["mu", "slot_par"], ["weighted"]),
        slot=ca.Function("slot", [z, quad, slot_par, glob],
                         [c, objective, *diagnostics.values()],
                         ["z", "quad", "slot_par", "glob"],
                         ["c", "objective", *diagnostics.keys()]),
        jac=ca.Function("slot_jac", [z, slot_par, glob], [jac], names, ["jac"]),
        hess=ca.Function("slot_hess", [z, slot_par, glob, weights], [hess],
                         names + ["weights"], ["hess"]),
        diagnostics=tuple(diagnostics.keys()))


@dataclass
class SymbolicNLP:
    """The NLP of a formulation over N slots, in CasADi symbols.

    Attributes
    ----------
    x, p, g, f : casadi.MX
        Variables, parameters, constraints and objective.
    z, slot_par, glob : casadi.MX
        The slot variables (n_z x N), slot parameters and global parameters as mapped.
    products : casadi.MX
        S^T [E_1 ... E_Q] of every slot, mapped (for the Jacobian).
    step : casadi.MX
        q[n+1] - q[n] of the N + 1 flights (2 x N + 1); zeros in fixed mode.
    propulsion : casadi.MX
        Propulsion energy (12), J.
    sums, states, diagnostics : dict of casadi.MX
        Each "sum" output summed over the slots; each state (rows x N); each diagnostic of
        the slot function (rows x N).
    speed_scale : casadi.MX
        1 / (V_max t)^2 of the speed rows (14d), s^2/m^2.
    """

    x: ca.MX
    p: ca.MX
    g: ca.MX
    f: ca.MX
    z: ca.MX
    slot_par: ca.MX
    glob: ca.MX
    products: ca.MX
    step: ca.MX
    propulsion: ca.MX
    sums: dict
    states: dict
    diagnostics: dict
    speed_scale: ca.MX


def symbolic_nlp(formulation: Any, layout: Layout, table: Any,
                 fns: SlotFunctions) -> SymbolicNLP:
    """Assemble x, g and f of a formulation over its N slots (module docstring), or over its
    N_v virtual slots of several sampled futures (:class:`Layout`).

    The objective is the propulsion energy (12) plus ``formulation.objective(sym, var)`` (the
    WPT energy written directly in the variables, e.g. the factor entries S, so evaluating f
    and its gradient does not evaluate the slot map); over several samples, the mean of the
    samples' WPT energies.
    """
    N, S, NV = layout.N, layout.samples, layout.n_virtual
    sym = table.symbols
    blocks = layout.slot_blocks + layout.states
    var = {b.name: ca.MX.sym(b.name, b.rows, layout.columns(b)) for b in blocks}
    if layout.fixed:
        q = sym["q_fixed"]
    else:
        q = var["q"]
    # each block with one column per virtual slot (the shared columns repeated)
    virtual = {b.name: var[b.name] if layout.identity(b) else
               var[b.name][:, layout.column_map(b).tolist()] for b in blocks}
    z = ca.vertcat(*[virtual[b.name] for b in layout.slot_blocks])
    slot_par = table.stacked("slot")
    glob = table.stacked("global")
    quad, products = fns.quad.map(NV)(virtual["S"], slot_par)
    slot_out = fns.slot.map(NV)(z, quad, slot_par, glob)
    c = slot_out[0]
    diagnostics = dict(zip(fns.diagnostics, slot_out[2:], strict=True))

    g, sums, states = [], {}, {}
    state_of = {st.output: st for st in layout.states}
    offset = 0
    for o in layout.outputs:
        rows = c[offset: offset + o.rows, :]
        offset += o.rows
        if o.kind == "sum":
            sums[o.name] = (ca.sum2(rows) if S == 1 else
                            ca.vertcat(*[ca.sum2(rows[:, k * N: (k + 1) * N])
                                         for k in range(S)]))
            g.append(sums[o.name])
        elif o.kind == "state":
            st = state_of[o.name]
            value = var[st.name]
            first = ca.MX.zeros(st.rows, 1) if st.initial is None else sym[st.initial]
            previous = ca.horzcat(*[part for k in range(S)
                                    for part in (first, value[:, k * N: k * N + N - 1])])
            states[st.name] = value
            g.append(ca.vec(value - previous + rows))
        else:
            g.append(ca.vec(rows))
    q_full = ca.horzcat(sym["q_start"], q, sym["q_end"])
    step = q_full[:, 1:] - q_full[:, :-1]
    step2 = ca.sum1(step**2)  # ||q[n+1] - q[n]||^2 of the N + 1 flights
    # the propulsion model's energy of the flights, each in the moving time t: (12), or 7.4
    propulsion = formulation.propulsion.casadi_flight_energy(ca.sum1(step**2),
                                                             sym["t_move"], sym)
    speed_scale = 1.0 / (sym["v_max"] * sym["t_move"]) ** 2
    if not layout.fixed:
        g.append(ca.vec(step2) * speed_scale)  # (14d), speed
    wpt = formulation.objective(sym, virtual)
    objective = propulsion + (wpt if S == 1 else wpt / S)
    x = ca.veccat(*[var[b.name] for b in blocks])
    return SymbolicNLP(x=x, p=table.p, g=ca.veccat(*g), f=objective, z=z,
                       slot_par=slot_par, glob=glob, products=products,
                       step=step, propulsion=propulsion, sums=sums, states=states,
                       diagnostics=diagnostics, speed_scale=speed_scale)
