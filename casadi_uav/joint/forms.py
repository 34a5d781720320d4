"""The quadratic forms trace(A_k X[n]) of a slot, in two representations (docs/formulation.md,
section 2.5).

Every form the joint NLP needs is trace(A X) = trace(S^T E S) for a Hermitian A and its real
embedding E (:func:`casadi_uav.channel.real_embedding`). The derivative assembly
(:mod:`casadi_uav.joint.derivatives`) needs, per slot, the forms, the products E_k S (for the
Jacobian 2 E_k S) and the weighted sum sum_k mu_k E_k (for the Hessian). Two ways to provide
them, with the same values (tested to round-off):

* :class:`EmbeddedForms` -- generic: every E_k is a parameter ((2M)^2 numbers per form), and
  the products are one dense matrix product S^T [E_1 ... E_Q];
* :class:`StructuredForms` -- the physics of (9) and (11): D_k / c_k = diag(a_k) +
  H_u^H diag(b_k) H_u and G_k = conj(h_k) h_k^T + diag(c_k), so a slot needs only H_u, h and
  three coefficient arrays (2 M^2 + 5 K M numbers instead of 2 K (2M)^2) and the products cost
  O((M + K) M r) per slot instead of streaming every E_k. The formulations use it for large
  arrays (``STRUCTURED_MIN_M``): at K = M = 16 it cuts the parameter vector 18-fold.

Both produce ``products`` laid out as ``product_index`` says.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..channel import real_embedding
from ..model import zero_forcing
from ..scenario import Scenario
from .parameters import Parameter, cached_coefficients, cached_scales

__all__ = ["EmbeddedForms", "StructuredForms", "STRUCTURED_MIN_M", "choose_forms"]

#: Smallest M at which the formulations use :class:`StructuredForms` (docs/performance.md,
#: "Quadratic forms"); smaller arrays keep the embedded matrices (bit for bit the results of
#: before).
STRUCTURED_MIN_M = 8


def choose_forms(K: int, M: int, N: int, interference: bool):
    """The representation a formulation of this shape uses (:data:`STRUCTURED_MIN_M`)."""
    if M >= STRUCTURED_MIN_M:
        return StructuredForms(K, M, N, interference)
    return EmbeddedForms(K, M, N, interference)


class EmbeddedForms:
    """Each form from its embedded matrix E_k, a slot parameter (module docstring).

    Parameters
    ----------
    K, M, N : int
    interference : bool
        True: the 2K forms [D_k / c_k (9), then G_k (11)]; False: the K forms G_k.
    """

    name = "embedded"

    def __init__(self, K: int, M: int, N: int, interference: bool) -> None:
        self.K, self.M, self.N, self.interference = int(K), int(M), int(N), bool(interference)
        self.n_forms = (2 if self.interference else 1) * self.K

    def parameters(self) -> list[Parameter]:
        """The slot parameter ``forms``: vec E_k of every form, per slot."""
        K, M = self.K, self.M
        interference = self.interference

        def forms(s: Scenario, **c: Any) -> np.ndarray:
            N = s.N  # the scenario's slots (several sampled futures are stacked)
            coef = cached_coefficients(s, c["cache"])
            G_emb = real_embedding(coef.harvest).reshape(N, K, (2 * M) ** 2, order="C")
            if not interference:
                return G_emb.reshape(N, -1).T
            D = coef.interference / coef.noise[:, :, None, None] * cached_scales(
                s, c["cache"]).beam  # y = trace(D X) / c with X in beam units
            D_emb = real_embedding(D).reshape(N, K, (2 * M) ** 2, order="C")
            # real_embedding is symmetric, so row- vs column-major flattening agree.
            return np.concatenate([D_emb.reshape(N, -1), G_emb.reshape(N, -1)], axis=1).T

        unit = ("embedded D_k / c_k (9) and G_k (11) per device, 1/W and 1" if interference
                else "embedded G_k (11) per device")
        return [Parameter("forms", self.n_forms * (2 * M) ** 2, "slot", unit, forms)]

    def build(self, S: ca.MX, par: dict, r: int) -> tuple[ca.MX, ca.MX]:
        """(quad (Q,), products): products = S^T [E_1 ... E_Q] (r x 2MQ), dense."""
        M, Q = self.M, self.n_forms
        stacked = ca.reshape(par["forms"], 2 * M, 2 * M * Q)  # [E_1 ... E_Q], each 2M x 2M
        # block k: S^T E_k = (E_k S)^T (E_k symmetric); dense, so that its nonzeros are laid
        # out the same for every factor (a triangular S has structural zeros)
        products = ca.densify(ca.mtimes(S.T, stacked))
        quad = ca.mtimes(ca.reshape(products, 2 * M * r, Q).T, ca.vec(S.T))
        return quad, products

    def product_index(self, k: np.ndarray, i: np.ndarray, j: np.ndarray, r: int) -> np.ndarray:
        """Index of (E_k S)[i, j] among a slot's products (column-major nonzeros)."""
        return (2 * self.M * k + i) * r + j

    def weighted(self, mu: ca.MX, par: dict) -> ca.MX:
        """vec(sum_k mu_k E_k) (4 M^2), column-major."""
        n_emb = (2 * self.M) ** 2
        return ca.mtimes(ca.reshape(par["forms"], n_emb, self.n_forms), mu)


class StructuredForms:
    """The forms of (9) and (11) from H_u, h and coefficient arrays (module docstring).

    D_k / c_k = diag(a_k) + H_u^H diag(b_k) H_u with
    a_km = (kappa |z_k H_u|_m^2 + beta kappa sum_i |z_ki|^2 |H_u,im|^2) / c_k and
    b_ki = beta |z_ki|^2 / c_k (channel.py's D_k regrouped), and
    G_k = conj(h_k) h_k^T + diag(c_k) with c_km = kappa |h_km|^2.
    """

    name = "structured"

    def __init__(self, K: int, M: int, N: int, interference: bool) -> None:
        self.K, self.M, self.N, self.interference = int(K), int(M), int(N), bool(interference)
        self.n_forms = (2 if self.interference else 1) * self.K

    def parameters(self) -> list[Parameter]:
        """Slot parameters: H_u (real, imag), h (real, imag), the coefficients a, b, c."""
        K, M = self.K, self.M

        def hsi(part):
            return lambda s, **c: part(s.H_si).reshape(s.N, M * M, order="F").T

        def dev(part):
            return lambda s, **c: np.swapaxes(part(s.h), 1, 2).reshape(s.N, K * M).T

        def coef_a(s: Scenario, **c: Any) -> np.ndarray:
            Z = zero_forcing(s.h)  # (N, K, M)
            noise = cached_coefficients(s, c["cache"]).noise  # (N, K)
            zHu = np.abs(np.einsum("nkm,nml->nkl", Z, s.H_si)) ** 2
            spread = np.einsum("nki,nim->nkm", np.abs(Z) ** 2, np.abs(s.H_si) ** 2)
            a = (s.kappa * zHu + s.beta * s.kappa * spread) / noise[:, :, None] \
                * cached_scales(s, c["cache"]).beam  # X in beam units
            return np.swapaxes(a, 1, 2).reshape(s.N, K * M).T

        def coef_b(s: Scenario, **c: Any) -> np.ndarray:
            Z = zero_forcing(s.h)
            noise = cached_coefficients(s, c["cache"]).noise
            b = s.beta * np.abs(Z) ** 2 / noise[:, :, None] * cached_scales(
                s, c["cache"]).beam
            return np.swapaxes(b, 1, 2).reshape(s.N, K * M).T

        def coef_c(s: Scenario, **c: Any) -> np.ndarray:
            return np.swapaxes(s.kappa * np.abs(s.h) ** 2, 1, 2).reshape(s.N, K * M).T

        entries = [
            Parameter("h_re", K * M, "slot", "Re h_k[n] (K x M, column-major)", dev(np.real)),
            Parameter("h_im", K * M, "slot", "Im h_k[n]", dev(np.imag)),
            Parameter("coef_c", K * M, "slot", "kappa |h_km|^2 (diagonal of G_k)", coef_c),
        ]
        if self.interference:
            entries = [
                Parameter("hsi_re", M * M, "slot", "Re H_u[n] (column-major)", hsi(np.real)),
                Parameter("hsi_im", M * M, "slot", "Im H_u[n]", hsi(np.imag)),
                Parameter("coef_a", K * M, "slot", "diagonal of D_k / c_k, 1/W", coef_a),
                Parameter("coef_b", K * M, "slot", "beta |z_ki|^2 / c_k, 1/W", coef_b),
            ] + entries
        return entries

    def _blocks(self, par: dict) -> dict:
        K, M = self.K, self.M
        out = {"hr": ca.reshape(par["h_re"], K, M), "hi": ca.reshape(par["h_im"], K, M),
               "c": ca.reshape(par["coef_c"], K, M)}
        if self.interference:
            out.update(Hr=ca.reshape(par["hsi_re"], M, M), Hi=ca.reshape(par["hsi_im"], M, M),
                       a=ca.reshape(par["coef_a"], K, M), b=ca.reshape(par["coef_b"], K, M))
        return out

    def build(self, S: ca.MX, par: dict, r: int) -> tuple[ca.MX, ca.MX]:
        """(quad (Q,), products): products = [E_1 S, ..., E_Q S] (2M x rQ), dense."""
        K, M = self.K, self.M
        p = self._blocks(par)
        Vr, Vi = S[:M, :], S[M:, :]
        ones_r = ca.DM.ones(1, r)
        cols = []  # (Re, Im) of A_k V for every form k, each M x rK (block k: r columns)
        if self.interference:
            Hr, Hi = p["Hr"], p["Hi"]
            Wr = ca.mtimes(Hr, Vr) - ca.mtimes(Hi, Vi)  # W = H_u V
            Wi = ca.mtimes(Hr, Vi) + ca.mtimes(Hi, Vr)
            a_exp = ca.kron(p["a"].T, ones_r)  # (M x rK): block k = a_k in every column
            b_exp = ca.kron(p["b"].T, ones_r)
            Ur, Ui = b_exp * ca.repmat(Wr, 1, K), b_exp * ca.repmat(Wi, 1, K)
            # D_k V = diag(a_k) V + H_u^H diag(b_k) W, with H_u^H = Hr^T - j Hi^T
            cols.append((a_exp * ca.repmat(Vr, 1, K) + ca.mtimes(Hr.T, Ur)
                         + ca.mtimes(Hi.T, Ui),
                         a_exp * ca.repmat(Vi, 1, K) + ca.mtimes(Hr.T, Ui)
                         - ca.mtimes(Hi.T, Ur)))
        hr, hi = p["hr"], p["hi"]
        Tr = ca.mtimes(hr, Vr) - ca.mtimes(hi, Vi)  # T = h V: row k is h_k^T V (1 x r)
        Ti = ca.mtimes(hr, Vi) + ca.mtimes(hi, Vr)
        hr_exp, hi_exp = ca.kron(hr.T, ones_r), ca.kron(hi.T, ones_r)  # block k: h_k
        Tr_row = ca.repmat(ca.reshape(Tr.T, 1, r * K), M, 1)  # block k: h_k^T V, every row
        Ti_row = ca.repmat(ca.reshape(Ti.T, 1, r * K), M, 1)
        c_exp = ca.kron(p["c"].T, ones_r)
        # G_k V = conj(h_k) (h_k^T V) + diag(c_k) V
        cols.append((hr_exp * Tr_row + hi_exp * Ti_row + c_exp * ca.repmat(Vr, 1, K),
                     hr_exp * Ti_row - hi_exp * Tr_row + c_exp * ca.repmat(Vi, 1, K)))
        products = ca.densify(ca.vertcat(ca.horzcat(*[re for re, _ in cols]),
                                         ca.horzcat(*[im for _, im in cols])))  # 2M x rQ
        # trace(S^T E_k S) = sum over block k of (E_k S) .* S
        quad = ca.sum1(ca.reshape(ca.sum1(products * ca.repmat(S, 1, self.n_forms)), r,
                                  self.n_forms)).T
        return quad, products

    def product_index(self, k: np.ndarray, i: np.ndarray, j: np.ndarray, r: int) -> np.ndarray:
        """Index of (E_k S)[i, j] among a slot's products (column-major nonzeros)."""
        return (r * k + j) * 2 * self.M + i

    def weighted(self, mu: ca.MX, par: dict) -> ca.MX:
        """vec(sum_k mu_k E_k) (4 M^2): the real embedding of the Hermitian
        diag(a^T mu_y + c^T mu_w) + H_u^H diag(b^T mu_y) H_u + h^H diag(mu_w) h."""
        K = self.K
        p = self._blocks(par)
        mu_w = mu[K:] if self.interference else mu
        hr, hi = p["hr"], p["hi"]
        scaled_r, scaled_i = hr * ca.repmat(mu_w, 1, self.M), hi * ca.repmat(mu_w, 1, self.M)
        re = ca.mtimes(hr.T, scaled_r) + ca.mtimes(hi.T, scaled_i)
        im = ca.mtimes(hr.T, scaled_i) - ca.mtimes(hi.T, scaled_r)
        diag = ca.mtimes(p["c"].T, mu_w)
        if self.interference:
            mu_y = mu[:K]
            Hr, Hi = p["Hr"], p["Hi"]
            d = ca.mtimes(p["b"].T, mu_y)  # (M,)
            Dr, Di = Hr * ca.repmat(d, 1, self.M), Hi * ca.repmat(d, 1, self.M)
            re = re + ca.mtimes(Hr.T, Dr) + ca.mtimes(Hi.T, Di)
            im = im + ca.mtimes(Hr.T, Di) - ca.mtimes(Hi.T, Dr)
            diag = diag + ca.mtimes(p["a"].T, mu_y)
        re = re + ca.diag(diag)
        embedded = ca.vertcat(ca.horzcat(re, -im), ca.horzcat(im, re))
        return ca.vec(embedded)
