"""Rigidity of a motion: R and R* (paper Section 3, eq. 12 and 13).

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._kernel import compiled as _kernels
from .._kernel.affine import gram
from .._validation import check_array
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from .assembly import Assembly, SpanData, point_basis, quadrature, span_data
from .base import Objective
from .certificate import gram_lower_bound

__all__ = ["Rigidity", "rigidity_lower_bound"]


class Rigidity(Objective):
    """Rigidity of the motion: R (``order=1``, eq. 12) or R* (``order=2``, eq. 13).

    ``∫ Σ_ij w_ij (d^order/dt^order  q_iᵀ A(t)ᵀ A(t) q_j)² dt`` over the domain,
    the sum running over all ordered pairs (i, j) exactly as in the paper.
    Both vanish for rigid motions; only the linear part A(t) enters. The
    integral is taken span by span, which is the whole of it when the motion
    is C1 for R* (C0 for R); :func:`~affmotion.optimize` refuses rougher ones.

    Parameters
    ----------
    test_vectors : array-like, shape (T, d), optional
        Vectors spanning R^d; default the unit axes.
    weights : array-like, shape (T, T), optional
        Non-negative weights w_ij; default all ones.
    order : {1, 2}, default 2

    Raises
    ------
    InputError
        For test vectors that do not span R^d, negative or non-finite
        weights, weights of the wrong shape, or another order.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion, Rigidity
    >>> stretch = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])
    >>> round(Rigidity(order=1)(stretch), 12)   # g_11 = (1 + t)², ∫ (2(1+t))² dt = 28/3
    9.333333333333
    """

    def __init__(self, test_vectors: ArrayLike | None = None, weights: ArrayLike | None = None, order: int = 2) -> None:
        if order not in (1, 2) or isinstance(order, bool):
            raise InputError(f"Expected `order` 1 (R) or 2 (R*), got {order!r}.")
        self.order = int(order)
        self.test_vectors = None if test_vectors is None else check_array(test_vectors, "test_vectors", ndim=2)
        if self.test_vectors is not None:
            T, d = self.test_vectors.shape
            if np.linalg.matrix_rank(self.test_vectors) < d:
                raise InputError(f"Expected `test_vectors` to span R^{d}; the {T} given span less.")
        self.weights = None if weights is None else check_array(weights, "weights", ndim=2)
        if self.weights is not None:
            if self.weights.shape[0] != self.weights.shape[1]:
                raise InputError(f"Expected `weights` to have shape (T, T), got {self.weights.shape}.")
            if np.any(self.weights < 0):
                raise InputError("Expected non-negative `weights`.")
            if self.test_vectors is not None and self.weights.shape[0] != self.test_vectors.shape[0]:
                raise InputError(
                    f"Expected `weights` of shape ({self.test_vectors.shape[0]}, {self.test_vectors.shape[0]}) "
                    f"for {self.test_vectors.shape[0]} test vectors, got {self.weights.shape}."
                )

    def resolved(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        """Test vectors (T, d) and weights (T, T) for motions in R^dim."""
        self.validate(dim)
        q = np.eye(dim) if self.test_vectors is None else self.test_vectors
        w = np.ones((q.shape[0], q.shape[0])) if self.weights is None else self.weights
        return q, w

    def validate(self, dim: int) -> None:
        if self.test_vectors is not None and self.test_vectors.shape[1] != dim:
            raise InputError(
                f"The rigidity's test vectors are in R^{self.test_vectors.shape[1]}, the motion in R^{dim}."
            )
        if self.weights is not None and self.test_vectors is None and self.weights.shape[0] != dim:
            raise InputError(
                f"Expected `weights` of shape ({dim}, {dim}) for the {dim} unit axes, got {self.weights.shape}."
            )

    def active_columns(self, dim: int) -> np.ndarray:
        mask = np.ones(dim + 1, dtype=bool)
        mask[dim] = False
        return mask

    def normalized(self, linear: float, translation: float, time: float) -> tuple[Objective, float]:
        # g = linear² ĝ, d/dt = d/dt̂ / time, dt = time dt̂
        return self, 4.0 * np.log2(linear) + (1 - 2 * self.order) * np.log2(time)

    def continuity(self) -> int:
        # R* squares second derivatives of AᵀA: A must be C1. R needs only C0.
        return self.order - 1

    @staticmethod
    def _entries(dim: int) -> np.ndarray:
        """Flat indices (r, c < d) of the linear part among the d(d+1) entries."""
        return (np.arange(dim)[:, None] * (dim + 1) + np.arange(dim)).ravel()

    def lower_bound(self, keyframes: Keyframes) -> float:
        """No motion through the keyframes has a lower R (or R*) than this.

        Every g_ij must take its keyframe values q_iᵀ A_iᵀ A_i q_j at the
        keyframe parameters; the polygon (R) or natural cubic spline (R*)
        through them has the least ∫ (g^(order))² of all functions that do
        (Holladay), whatever the degree and knots of the motion. See
        :mod:`affmotion.objectives.certificate`.

        Parameters
        ----------
        keyframes : Keyframes
            With their ``times`` (uniform when unset).

        Returns
        -------
        float
        """
        q, w = self.resolved(keyframes.dim)
        return gram_lower_bound(keyframes, q, w, self.order)

    def interval_bounds(self, keyframes: Keyframes) -> np.ndarray:
        q, w = self.resolved(keyframes.dim)
        return gram_lower_bound(keyframes, q, w, self.order, per_interval=True)

    def nodes_per_span(self, degree: int) -> int:
        """Gauss nodes that integrate the degree-(4p − 2·order) integrand exactly."""
        return max(1, 2 * degree - self.order + 1)

    def _pairs(self) -> list[tuple[int, int, float]]:
        # Leibniz: (a·b)^(o) = Σ_α binom(o, α) a^(α) b^(o−α).
        return [(0, 1, 1.0), (1, 0, 1.0)] if self.order == 1 else [(0, 2, 1.0), (1, 1, 2.0), (2, 0, 1.0)]

    def _images(self, data: SpanData, q: np.ndarray, local: np.ndarray | None = None):
        """Y[s, m, α, r, i] = (A^(α)(t_m) q_i)_r and the Leibniz partners Ỹ."""
        d = q.shape[1]
        local = data.local if local is None else local
        images = np.einsum("sarc,ic->sari", local[..., :d], q)
        y = np.einsum("smga,sari->smgri", data.basis, images)
        partner = np.stack([c * y[:, :, b] for _, b, c in self._pairs()], axis=2)  # Ỹ_α = c·Y_(o−α)
        return y, partner

    def _gram_derivative(self, y: np.ndarray, partner: np.ndarray) -> np.ndarray:
        # g_ij^(o) = Σ_α Σ_r Y_α,r,i Ỹ_α,r,j
        return np.einsum("smgri,smgrj->smij", y[:, :, : self.order + 1], partner)

    def integrand(self, motion: AffineSplineMotion, t: ArrayLike) -> np.ndarray:
        q, w = self.resolved(motion.dim)
        data = point_basis(motion, t, self.order)
        y, partner = self._images(data, q)
        g = self._gram_derivative(y, partner)[:, 0]
        return np.einsum("ij,sij->s", w, g**2)

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:
        q, w = self.resolved(motion.dim)
        if _kernels.available(motion):
            quadrature_chunks = quadrature(motion, self.nodes_per_span(motion.degree), self.order)
            return _kernels.rigidity_step_polynomial(motion, step, quadrature_chunks, q, w, self.order)
        parts = []
        for data in span_data(motion, self.nodes_per_span(motion.degree), self.order, step):
            y, partner = self._images(data, q)
            dy, dpartner = self._images(data, q, data.step)
            g = self._gram_derivative(y, partner)
            # g(C + αδ) = g + α G1 + α² G2, from the bilinear form.
            g1 = self._gram_derivative(y, dpartner) + self._gram_derivative(dy, partner)
            g2 = self._gram_derivative(dy, dpartner)
            # (g + α G1 + α² G2)² − g² = 2g G1 α + (2g G2 + G1²) α² + 2 G1 G2 α³ + G2² α⁴
            terms = np.stack([2.0 * g * g1, 2.0 * g * g2 + g1**2, 2.0 * g1 * g2, g2**2], axis=-1)
            parts.append(np.einsum("sm,ij,smijk->sk", data.weights, w, terms, optimize=True))
        return np.concatenate(parts) if parts else np.zeros((0, 4))

    def assemble(self, acc: Assembly, scale: float) -> None:
        motion = acc.motion
        d, p = motion.dim, motion.degree
        q, w = self.resolved(d)
        if _kernels.available(motion):
            _kernels.rigidity_assemble(
                acc, quadrature(motion, self.nodes_per_span(p), self.order), q, w, self.order, scale
            )
            return
        for data in span_data(motion, self.nodes_per_span(p), self.order):
            y, partner = self._images(data, q)
            g = self._gram_derivative(y, partner)  # (S, m, T, T)
            omega = scale * data.weights  # (S, m)
            acc.value += float(np.einsum("sm,ij,smij->", omega, w, g**2, optimize=True))
            if acc.gradient is None and acc.blocks is None:
                continue
            phi = 2.0 * omega[:, :, None, None] * w * g
            phi_sym = phi + np.swapaxes(phi, 2, 3)
            basis = data.basis[:, :, : self.order + 1]  # (S, m, α, a)
            if acc.gradient is not None:
                # ∂/∂A_a[r,c] = Σ_m Σ_α B_α,a Σ_i q_ic Σ_j Φ̄_ij Ỹ_α,r,j
                z = np.einsum("smij,smgrj->smgri", phi_sym, partner)
                local = np.zeros(data.local.shape)
                local[..., :d] = np.einsum("smga,ic,smgri->sarc", basis, q, z, optimize=True)
                acc.add_gradient(data.spans, local)
            if acc.blocks is not None:
                local = self._local_hessian(data, q, w, omega, phi_sym, partner, acc.gauss_newton)
                acc.add_hessian(data.spans, local, self._entries(d))

    def _local_hessian(self, data, q, w, omega, phi_sym, partner, gauss_newton=False):
        S, m, _, n_local = data.basis.shape
        T, d = q.shape
        basis = data.basis[:, :, : self.order + 1]
        # Gauss–Newton part Σ 2 ω w_ij ∇g_ij ∇g_ijᵀ with
        # ∇g_ij[a,r,c] = Σ_α B_α,a (q_ic Ỹ_α,r,j + q_jc Ỹ_α,r,i).
        # ∇g_ij = ∇g_ji, so the pairs i <= j suffice, weighted by w_ij + w_ji.
        bp = np.einsum("smga,smgrj->smjar", basis, partner)  # (S, m, j, a, r)
        if T == d and np.array_equal(q, np.eye(d)):
            hessian = self._gauss_newton_unit_axes(bp.reshape(S, m, T, -1), w, omega, n_local, d)
        else:
            hessian = self._gauss_newton(bp, q, w, omega, n_local, d)
        if gauss_newton:
            return hessian.reshape(S, n_local, d * d, n_local, d * d)
        # Second-order part Σ Φ_ij ∇²g_ij = δ_rr' Σ_m Σ_α B_α,a B̃_α,b (qᵀ Φ̄ q)_cc'
        psi = np.einsum("ic,smij,je->smce", q, phi_sym, q, optimize=True)
        partner_basis = np.stack([c * data.basis[:, :, b] for _, b, c in self._pairs()], axis=2)
        second = np.einsum("smga,smgb,smce->sacbe", basis, partner_basis, psi, optimize=True)
        for r in range(d):
            hessian[:, :, r, :, :, r, :] += second
        return hessian.reshape(S, n_local, d * d, n_local, d * d)

    @staticmethod
    def _gauss_newton_unit_axes(X, w, omega, n_local, d):
        """Σ_ij 2ω w_ij ∇g_ij ∇g_ijᵀ for the unit axes, where ∇g_ij[x,c] = δ_ic X_j[x] + δ_jc X_i[x].

        Expanded with w̄ = w + wᵀ: the block (c, e) is
        δ_ce Σ_j w̄_cj Σ_m 2ω X_j X_jᵀ + w̄_ec Σ_m 2ω X_e X_cᵀ — two small
        batched products, a quarter of the arithmetic of forming ∇g.
        """
        S, m, T, L = X.shape
        wbar = w + w.T
        weighted = X * (2.0 * omega)[:, :, None, None]
        # K[s, (e, x), (c, y)] = Σ_m 2ω X_e[x] X_c[y]
        flat = X.reshape(S, m, T * L)
        K = np.matmul(np.swapaxes(weighted.reshape(S, m, T * L), 1, 2), flat).reshape(S, T, L, T, L)
        out = K.transpose(0, 2, 3, 4, 1) * wbar.T[None, None, :, None, :]  # (s, x, c, y, e): w̄_ec K[e,x,c,y]
        gram = K[:, np.arange(T), :, np.arange(T), :].transpose(1, 0, 2, 3)  # (S, j, x, y) = Σ_m 2ω X_j X_jᵀ
        diagonal = np.einsum("cj,sjxy->scxy", wbar, gram)
        for c in range(T):
            out[:, :, c, :, c] += diagonal[:, c]
        return out.reshape(S, n_local, d, d, n_local, d, d)

    @staticmethod
    def _gauss_newton(bp, q, w, omega, n_local, d):
        """Σ_ij 2ω w_ij ∇g_ij ∇g_ijᵀ for general test vectors, through the Jacobian of the pairs i <= j."""
        S, _m, T = bp.shape[:3]
        upper_i, upper_j = np.triu_indices(T)
        jac = (
            q[upper_i][:, None, None, :] * bp[:, :, upper_j, :, :, None]
            + q[upper_j][:, None, None, :] * bp[:, :, upper_i, :, :, None]
        )  # (S, m, pairs, a, r, c)
        pair_weight = np.where(upper_i == upper_j, 1.0, 2.0) * 0.5 * (w + w.T)[upper_i, upper_j]
        jac *= np.sqrt(2.0 * omega[:, :, None] * pair_weight)[..., None, None, None]
        jac = jac.reshape(S, -1, n_local * d * d)
        return gram(jac).reshape(S, n_local, d, d, n_local, d, d)

    def __repr__(self) -> str:
        extra = "" if self.test_vectors is None else f", T={self.test_vectors.shape[0]}"
        return f"Rigidity(order={self.order}{extra})"


def rigidity_lower_bound(
    keyframes: Keyframes,
    test_vectors: ArrayLike | None = None,
    weights: ArrayLike | None = None,
    order: int = 2,
    times: ArrayLike | str | None = None,
) -> float:
    """The least R (``order=1``) or R* (``order=2``) any motion through the keyframes can have.

    Holladay's theorem applied to the keyframes' inner products (see
    :meth:`Rigidity.lower_bound`): whatever the degree and knots, no
    interpolating motion goes below this, so ``value / bound`` certifies how
    close to optimal a result is.

    Parameters
    ----------
    keyframes : Keyframes
    test_vectors : array-like, shape (T, d), optional
    weights : array-like, shape (T, T), optional
    order : {1, 2}, default 2
    times : array-like, shape (M,), or {"uniform", "chord", "centripetal"}, optional
        The keyframe parameters; default ``keyframes.times``, else uniform.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, rigidity_lower_bound
    >>> keys = Keyframes(linear=[np.eye(2), np.diag([2.0, 1.0])])
    >>> rigidity_lower_bound(keys, order=1)   # g_11 goes from 1 to 4 in unit time: (4 − 1)² / 1
    9.0
    """
    return Rigidity(test_vectors, weights, order).lower_bound(keyframes.resolved(times))
