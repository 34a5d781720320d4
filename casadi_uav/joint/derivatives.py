"""Exact sparse derivatives of the joint NLP, assembled from the mapped slot Functions.

IPOPT gets the constraint Jacobian and the Hessian of the Lagrangian explicitly (``jac_g``,
``hess_lag``; docs/formulation.md, section 2.5). Both are the same derivatives CasADi's AD
gives (``tests/test_joint.py::test_custom_derivatives_match_casadi_ad``), built from

* the exact symbolic per-slot Jacobian and Hessian of the SX slot function (quadratic forms
  held fixed: they enter the outputs linearly, with constant coefficients);
* the quadratic forms trace(E_k X) = trace(S^T E_k S) (:mod:`casadi_uav.joint.forms`):
  the lifting rows' Jacobian -2 E_k S from the products E_k S, and Hessian blocks
  I_r (x) (-2 sum_k mu_k E_k), mu_k the multiplier of form k's lifting row;
* the constant +-1 of the running states and the analytic propulsion/speed terms in q,

mapped over the slots and scattered into the global sparse matrices by constant selection
matrices (:func:`assembly`), so the cost of building stays linear in N.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .factor import factor_columns, factor_positions
from .structure import Layout, SlotFunctions, SymbolicNLP

__all__ = ["assembly", "constraint_jacobian", "lagrangian_hessian", "flight_hessian"]


def assembly(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray, src: np.ndarray,
             n_src: int, vals: np.ndarray) -> tuple[ca.Sparsity, ca.DM]:
    """Sparse matrix assembly: entry e of the result at (rows[e], cols[e]) receives
    vals[e] * source[src[e]] (duplicates summed).

    Parameters
    ----------
    n_rows, n_cols : int
        Shape of the result.
    rows, cols, src : ndarray of int
        Position and source index of each contribution.
    n_src : int
        Length of the source vector.
    vals : ndarray
        Constant factor of each contribution.

    Returns
    -------
    sparsity : casadi.Sparsity
        Sparsity of the result.
    selection : casadi.DM, shape (nnz, n_src)
        The result's nonzeros (CasADi column-major order) are ``selection @ source``.
    """
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)
    keys = cols * n_rows + rows
    uniq, inverse = np.unique(keys, return_inverse=True)
    sp = ca.Sparsity.triplet(n_rows, n_cols, (uniq % n_rows).tolist(),
                             (uniq // n_rows).tolist())
    # Sum duplicate (position, source) pairs before building the selection matrix.
    pair = inverse.astype(np.int64) * n_src + np.asarray(src, np.int64)
    pair_u, pair_inv = np.unique(pair, return_inverse=True)
    pair_vals = np.bincount(pair_inv, weights=np.asarray(vals, float))
    selection = ca.DM.triplet((pair_u // n_src).tolist(), (pair_u % n_src).tolist(),
                              ca.DM(pair_vals), int(uniq.size), int(n_src))
    return sp, selection


class _Indices:
    """Global indices of the slot variables and slot outputs, per (virtual) slot."""

    def __init__(self, formulation, layout: Layout) -> None:
        NV, N = layout.n_virtual, layout.N
        gs = layout.g_slices
        self.z = layout.z_index()  # (n_z, NV)
        v = np.arange(NV)
        c_rows = []
        for o in layout.outputs:
            k = np.arange(o.rows)[:, None]
            if o.kind == "sum":  # one row per entry and sample
                c_rows.append(gs[o.name].start + o.rows * (v // N)[None, :] + k)
            else:
                c_rows.append(gs[o.name].start + o.rows * v[None, :] + k)
        self.c = np.vstack(c_rows)  # (n_c, NV) global row of slot output i at virtual slot v
        # slot output row of each quadratic form (its lifting row)
        self.form_row = np.empty(formulation.n_forms, np.int64)
        for o in layout.outputs:
            if o.kind == "lifting":
                start, stop = o.forms
                self.form_row[start:stop] = layout.c_offset(o.name) + np.arange(o.rows)
        positions = factor_positions(formulation.M, formulation.factor)
        self.positions = positions
        self.s_offset = layout.z_offset("S")
        M = formulation.M
        self.pos_i, self.pos_j = positions % (2 * M), positions // (2 * M)


def constraint_jacobian(formulation, layout: Layout, nlp: SymbolicNLP,
                        fns: SlotFunctions) -> ca.Function:
    """The Function (x, p) -> (g, jac_g) given to IPOPT as ``jac_g``."""
    N, M, Q = layout.N, formulation.M, formulation.n_forms
    NV = layout.n_virtual
    idx = _Indices(formulation, layout)
    jac_map = fns.jac.map(NV)(nlp.z, nlp.slot_par, nlp.glob)
    jsp = fns.jac.sparsity_out(0)
    jr, jc = (np.array(v) for v in jsp.get_triplet())
    nnz_j = jr.size
    rows = [idx.c[jr, :].T.ravel()]
    cols = [idx.z[jc, :].T.ravel()]
    src = [np.arange(nnz_j * NV)]
    vals = [np.ones(nnz_j * NV)]
    n_src = nnz_j * NV
    sources = [jac_map.nz[:], ca.MX.ones(1)]
    one = n_src
    n_src += 1
    # running states: +1 at state[n], -1 at state[n-1] (within each sample)
    later = np.arange(NV) % N > 0  # virtual slots with a previous slot in their sample
    for s in layout.states:
        c_off = layout.c_offset(s.output)
        s_rows = idx.c[c_off: c_off + s.rows, :]
        s_index = layout.block_index(s.name)  # (rows, NV)
        previous = np.flatnonzero(later)
        rows += [s_rows.ravel(), s_rows[:, previous].ravel()]
        cols += [s_index.ravel(), s_index[:, previous - 1].ravel()]
        src += [np.full(s.rows * NV, one), np.full(s.rows * previous.size, one)]
        vals += [np.ones(s.rows * NV), -np.ones(s.rows * previous.size)]
    # d (lifted - quad_k) / d S = -2 E_k S, from the products: (E_k S)[i, j], j < r, is
    # entry product_index(k, i, j) of a slot's products.
    positions = idx.positions
    r = factor_columns(M, formulation.factor)  # used columns of S
    n_prod = r * 2 * M * Q  # products per slot
    forms = np.arange(Q)
    local = formulation.forms.product_index(forms[:, None], idx.pos_i[None, :],
                                            idx.pos_j[None, :], r)  # (Q, n_s)
    for n in range(NV):
        rows.append(np.repeat(idx.c[idx.form_row, n], positions.size))
        cols.append(np.tile(idx.z[idx.s_offset + np.arange(positions.size), n], Q))
        src.append(n_src + n * n_prod + local.ravel())
        vals.append(np.full(local.size, -2.0))
    sources.append(ca.vec(nlp.products))  # dense: vec = its nonzeros, column-major
    n_src += n_prod * NV
    if not layout.fixed:
        q_index = layout.block_index("q")  # (2, N)
        flights = np.arange(N + 1)
        speed_rows = layout.g_slices["speed"].start + flights
        for coord in range(2):
            ahead = flights < N  # d speed_i / d q[i]
            behind = flights >= 1  # d speed_i / d q[i-1]
            rows += [speed_rows[ahead], speed_rows[behind]]
            cols += [q_index[coord, flights[ahead]], q_index[coord, flights[behind] - 1]]
            src += [n_src + 2 * flights[ahead] + coord, n_src + 2 * flights[behind] + coord]
            vals += [np.ones(ahead.sum()), -np.ones(behind.sum())]
        sources.append(ca.vec(2.0 * nlp.step * nlp.speed_scale))
        n_src += 2 * (N + 1)
    jac_sp, jac_sel = assembly(layout.ng, layout.nx, np.concatenate(rows), np.concatenate(cols),
                               np.concatenate(src), n_src, np.concatenate(vals))
    jac = ca.MX(jac_sp, ca.mtimes(jac_sel, ca.vertcat(*sources)))
    return ca.Function("nlp_jac_g", [nlp.x, nlp.p], [nlp.g, jac], ["x", "p"],
                       ["g", "jac_g_x"])


def flight_hessian(propulsion: type, table) -> ca.Function:
    """The Function (d (2,), glob) -> (h_xx, h_xy, h_yy): the Hessian in d of one flight's
    energy in the moving time t (the propulsion model's
    :meth:`~casadi_uav.propulsions.Propulsion.casadi_flight_hessian`); ``glob`` the global
    parameters of ``table``."""
    d = ca.SX.sym("d", 2)
    glob = ca.SX.sym("glob", table.rows("global"))
    sym = table.split("global", glob)
    H = propulsion.casadi_flight_hessian(d, sym["t_move"], sym)
    return ca.Function("flight_hessian", [d, glob], [H[0, 0], H[0, 1], H[1, 1]],
                       ["d", "glob"], ["h_xx", "h_xy", "h_yy"])


def lagrangian_hessian(formulation, layout: Layout, nlp: SymbolicNLP, fns: SlotFunctions,
                       table) -> ca.Function:
    """The Function (x, p, lam_f, lam_g) -> triu(Hessian of the Lagrangian) (``hess_lag``)."""
    N, M = layout.N, formulation.M
    S, NV = layout.samples, layout.n_virtual
    idx = _Indices(formulation, layout)
    gs = layout.g_slices
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", layout.ng)
    per_slot = {}
    weights = []
    for o in layout.outputs:
        lam = lam_g[gs[o.name]]
        if o.kind == "sum":
            per_slot[o.name] = (ca.repmat(lam, 1, N) if S == 1 else ca.horzcat(*[
                ca.repmat(lam[k * o.rows: (k + 1) * o.rows], 1, N) for k in range(S)]))
        else:
            per_slot[o.name] = ca.reshape(lam, o.rows, NV)
        weights.append(per_slot[o.name])
    # the objective is the mean over the samples of their WPT energies
    weights.append(ca.repmat(lam_f if S == 1 else lam_f / S, 1, NV))
    hess_map = fns.hess.map(NV)(nlp.z, nlp.slot_par, nlp.glob, ca.vertcat(*weights))
    hsp = fns.hess.sparsity_out(0)
    hr, hc = (np.array(v) for v in hsp.get_triplet())
    nnz_h = hr.size
    h_rows = idx.z[hr, :].T.ravel()
    h_cols = idx.z[hc, :].T.ravel()
    keep = h_rows <= h_cols
    rows = [h_rows[keep]]
    cols = [h_cols[keep]]
    src = [np.arange(nnz_h * NV)[keep]]
    vals = [np.ones(int(keep.sum()))]
    n_src = nnz_h * NV
    sources = [hess_map.nz[:]]
    # S block of the quadratic forms: the Lagrangian holds -sum_k mu_k quad_k (mu_k the
    # multiplier of quad_k's lifting row), whose Hessian in column j of S is -2 A,
    # A = sum_k mu_k E_k (the same A for all j).
    mu = []
    for o in layout.outputs:
        if o.kind == "lifting":
            mu.append((o.forms[0], per_slot[o.name]))
    mu = ca.vertcat(*[m for _, m in sorted(mu, key=lambda item: item[0])])
    weighted = fns.quad_hess.map(NV)(mu, nlp.slot_par)
    n_emb = (2 * M) ** 2
    positions = idx.positions
    pos_i, pos_j = idx.pos_i, idx.pos_j
    pairs = [(a, b) for a in range(positions.size) for b in range(positions.size)
             if pos_j[a] == pos_j[b] and a <= b]  # same column of S, upper triangle
    pa = np.array([a for a, _ in pairs])
    pb = np.array([b for _, b in pairs])
    local = pos_i[pa] + 2 * M * pos_i[pb]  # entry (i_a, i_b) of A, column-major
    for n in range(NV):
        ga = idx.z[idx.s_offset + pa, n]
        gb = idx.z[idx.s_offset + pb, n]
        rows.append(np.minimum(ga, gb))
        cols.append(np.maximum(ga, gb))
        src.append(n_src + n * n_emb + local)
        vals.append(np.full(local.size, -2.0))
    sources.append(weighted.nz[:])
    n_src += n_emb * NV
    if not layout.fixed:
        # flight i joins q[i-1] and q[i] by d_i = q[i] - q[i-1]; its energy and speed row
        # have the Hessian [[H_i, -H_i], [-H_i, H_i]] in (q[i-1], q[i]), with
        # H_i = lam_f Hess E(d_i) + 2 lam_speed_i / (V_max t)^2 I
        # (the propulsion model's; quadratic (12): Hess E = 2 tau / t^2 I)
        q_index = layout.block_index("q")
        flights = np.arange(N + 1)
        ahead = flights < N  # q[i] is a variable
        behind = flights >= 1  # q[i-1] is a variable
        both = ahead & behind
        sym = table.symbols
        lam_speed = lam_g[gs["speed"]]
        curvature = formulation.propulsion.flight_curvature(lam_f, sym)
        if curvature is not None:  # Hess E = 2 c I (the quadratic (12): c = tau / t^2)
            pairs = [(0, 0, None), (1, 1, None)]
            entry = {None: 2.0 * (curvature + lam_speed * nlp.speed_scale)}
        else:
            h = flight_hessian(formulation.propulsion, table).map(N + 1)(nlp.step, nlp.glob)
            speed = 2.0 * lam_speed * nlp.speed_scale
            hxx, hxy, hyy = (ca.vec(v) for v in h)  # (N + 1) columns of the map
            entry = {"xx": lam_f * hxx + speed, "xy": lam_f * hxy, "yy": lam_f * hyy + speed}
            pairs = [(0, 0, "xx"), (1, 1, "yy"), (0, 1, "xy")]
        bases = {}
        for name, value in entry.items():  # one source of N + 1 values per entry
            bases[name] = n_src
            sources.append(ca.vec(value))
            n_src += N + 1
        for c1, c2, name in pairs:
            base = bases[name]
            rows += [q_index[c1, flights[ahead]], q_index[c1, flights[behind] - 1],
                     q_index[c1, flights[both] - 1]]
            cols += [q_index[c2, flights[ahead]], q_index[c2, flights[behind] - 1],
                     q_index[c2, flights[both]]]
            src += [base + flights[ahead], base + flights[behind], base + flights[both]]
            vals += [np.ones(ahead.sum()), np.ones(behind.sum()), -np.ones(both.sum())]
            if c1 != c2:  # the other cross entry: (q[i-1]_y, q[i]_x)
                rows.append(q_index[c2, flights[both] - 1])
                cols.append(q_index[c1, flights[both]])
                src.append(base + flights[both])
                vals.append(-np.ones(both.sum()))
    hess_sp, hess_sel = assembly(layout.nx, layout.nx, np.concatenate(rows),
                                 np.concatenate(cols), np.concatenate(src), n_src,
                                 np.concatenate(vals))
    hess = ca.MX(hess_sp, ca.mtimes(hess_sel, ca.vertcat(*sources)))
    return ca.Function("nlp_hess_l", [nlp.x, nlp.p, lam_f, lam_g], [hess],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
