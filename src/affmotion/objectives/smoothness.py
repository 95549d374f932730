"""Smoothness of a near-rigid motion: S, a quartic stand-in for the angular-acceleration energy ∫ |ω̇|² dt.

Derivation
----------
For a rotation R(t), the body-frame angular velocity is the skew matrix
Ω = Rᵀ R' (Ω x = ω × x). Differentiating R' = R Ω once more,

    Rᵀ R'' = Ω² + Ω̇,

where Ω² is symmetric and Ω̇ skew: the skew part of Rᵀ R'' is exactly the
angular acceleration Ω̇ (and |ω̇| is the same in the body and the world frame,
since ω̇_world = R (Ω ω + ω̇) = R ω̇). For an affine motion x ↦ v(t) + A(t) x
near a rotation, the same expression

    K(t) = A(t)ᵀ A''(t),     W(t) = skew K = (K − Kᵀ) / 2,

is a polynomial of degree 2 in the control coefficients (A and A'' are both
linear in them), so

    S = ∫ Σ_{i<j} W_ij(t)² dt  +  w_v ∫ |v''(t)|² dt

is a polynomial of degree 4 in the coefficients, like R*: the exact Gauss
quadrature, the banded exact Newton step and the exact quartic line search of
:func:`~affmotion.optimize` apply unchanged. Σ_{i<j} W_ij² = ½ ‖W‖²_F is
|ω̇|² for a rigid motion in 3D (W = [ω̇]×) and θ̈² in 2D, so for rigid motions
S is the angular-acceleration energy ∫ |ω̇|² dt plus w_v times the energy of
the origin's trajectory.

On a knot span A has degree p and A'' degree p − 2 in t, so K has degree
2p − 2 and the integrand 4p − 4: Gauss–Legendre with 2p − 1 nodes per span
(exact to degree 4p − 3) integrates it exactly, as for R*. The translation
term is :class:`~affmotion.Energy` of the origin (degree 2p − 4).

Derivatives. With X_j[a, r] = ½ (B0_a A''[r, j] − B2_a A[r, j]) at a node
(B0, B2 the B-spline values and second derivatives of the span's control
points a), the Jacobian of W_ij with respect to the entry (r, c) of A_a is
δ_ci X_j[a, r] − δ_cj X_i[a, r]. The Hessian is 2 Σ ω (Jᵀ J + Σ_{i<j} W_ij ∇²W_ij)
with the constant second derivatives

    ∂²W_ij / ∂A_a[r, c] ∂A_b[r', c'] = δ_rr' ½ (B0_a B2_b − B0_b B2_a)(δ_ci δ_c'j − δ_cj δ_c'i),

so Σ_{i<j} W_ij ∇²W_ij = δ_rr' ½ (B0_a B2_b − B0_b B2_a) W_cc'.

Units: with A = a Â, t = t₀ + τ t̂, v = c + b v̂, the first term scales by
a⁴ τ⁻³ and the second by b² τ⁻³ (:mod:`affmotion.objectives.normalization`).

Lower bound. The translation term has Holladay's bound (the natural cubic
spline through the keyframe translations, :func:`~affmotion.objectives.certificate.energy_lower_bound`);
for the rotational term no bound better than 0 is known to us (the minimum of
∫ |ω̇|² over rotations through given keyframes has no closed form), so
:meth:`Smoothness.lower_bound` adds 0 for it: a valid bound, not a certificate
of near-optimality (value / bound is then ``inf`` when w_v = 0).

Kernels. The NumPy assembly below is linear in the number of spans (a few
batched products per chunk of 4096 nodes); there is no numba kernel for it
(:mod:`affmotion._kernel.compiled` serves the rigidity only). Measured on random rigid
keyframes at degree 5 in 3D with the Hessian: about 55 µs per span from 400 to
16 000 spans, some 3.3 times the compiled R* kernel's time (so a Newton step of
the rigid mode spends most of its assembly here on large problems; paper-size
problems never reach the kernels' threshold anyway).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._kernel.affine import gram
from .._validation import check_number
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from .assembly import Assembly, SpanData, point_basis, span_data
from .base import Objective
from .energy import Energy

__all__ = ["Smoothness"]


class Smoothness(Objective):
    """Smoothness S = ∫ |skew(AᵀA'')|² dt + w_v ∫ |v''|² dt: ∫ |ω̇|² (+ w_v ∫ |v''|²) for rigid motions.

    A polynomial of degree 4 in the coefficients (see the module docstring for
    the derivation), so it combines with :class:`~affmotion.Rigidity` in
    :func:`~affmotion.optimize` and :func:`~affmotion.minimize_distortion`:
    ``Rigidity() * 1e3 + Smoothness()`` keeps a motion near rigid and makes
    its rotation smooth. ``|skew K|²`` means Σ_{i<j} W_ij², W = (K − Kᵀ)/2.
    Needs a C1 motion (A'' and v'' square integrable across knots).

    Parameters
    ----------
    translation_weight : float, default 0.0
        w_v >= 0, the weight of ∫ |v''(t)|² dt (units of 1 / length²). With 0
        the translation is left as it is (the C2 interpolant's natural cubic
        spline already has the least ∫ |v''|² through the keyframes).

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion, Smoothness
    >>> # A(t) = I + t² J, J = [[0, -1], [1, 0]], on [0, 1]: AᵀA'' = 2J + 2t² I, W_10 = 2
    >>> c = np.zeros((3, 2, 3)); c[:, :, :2] = np.eye(2); c[2, 0, 1], c[2, 1, 0] = -1.0, 1.0
    >>> round(Smoothness()(AffineSplineMotion.bezier(c)), 12)
    4.0
    """

    def __init__(self, translation_weight: float = 0.0) -> None:
        self.translation_weight = check_number(translation_weight, "translation_weight", sign="non-negative")

    def _translation(self, dim: int) -> Energy:
        return Energy(np.zeros((1, dim)))

    def active_columns(self, dim: int) -> np.ndarray:
        mask = np.ones(dim + 1, dtype=bool)
        mask[dim] = self.translation_weight > 0
        return mask

    def continuity(self) -> int:
        return 1

    def nodes_per_span(self, degree: int) -> int:
        """Gauss nodes that integrate the degree-(4p − 4) integrand exactly."""
        return max(1, 2 * degree - 1)

    def normalized(self, linear: float, translation: float, time: float) -> tuple[Objective, float]:
        weight = self.translation_weight * translation**2 / linear**4
        return Smoothness(weight), 4.0 * np.log2(linear) - 3.0 * np.log2(time)

    def lower_bound(self, keyframes: Keyframes) -> float:
        """w_v times Holladay's bound of the translation; 0 for the rotational term (none better known)."""
        if not self.translation_weight:
            return 0.0
        return self.translation_weight * self._translation(keyframes.dim).lower_bound(keyframes)

    def interval_bounds(self, keyframes: Keyframes) -> np.ndarray:
        if not self.translation_weight:
            return np.zeros(len(keyframes) - 1)
        return self.translation_weight * self._translation(keyframes.dim).interval_bounds(keyframes)

    # --- the rotational term --------------------------------------------------------

    @staticmethod
    def _skew(data: SpanData, local: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A, A'' (S, m, d, d) at the nodes and W = skew(AᵀA'') (S, m, d, d)."""
        local = data.local if local is None else local
        d = local.shape[2]
        linear = local[..., :d]
        a0 = np.einsum("sma,sarc->smrc", data.basis[:, :, 0], linear)
        a2 = np.einsum("sma,sarc->smrc", data.basis[:, :, 2], linear)
        k = np.swapaxes(a0, -1, -2) @ a2
        return a0, a2, 0.5 * (k - np.swapaxes(k, -1, -2))

    def integrand(self, motion: AffineSplineMotion, t: ArrayLike) -> np.ndarray:
        data = point_basis(motion, t, 2)
        _, _, w = self._skew(data)
        out = 0.5 * np.sum(w[:, 0] ** 2, axis=(1, 2))
        if self.translation_weight:
            out = out + self.translation_weight * self._translation(motion.dim).integrand(motion, t)
        return out

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:
        parts = []
        for data in span_data(motion, self.nodes_per_span(motion.degree), 2, step):
            a0, a2, w = self._skew(data)
            b0, b2, w2 = self._skew(data, data.step)  # skew(ΔᵀΔ''): the α² part
            k1 = np.swapaxes(a0, -1, -2) @ b2 + np.swapaxes(b0, -1, -2) @ a2
            w1 = 0.5 * (k1 - np.swapaxes(k1, -1, -2))
            # ½‖W + α W1 + α² W2‖² − ½‖W‖², term by term
            terms = np.stack(
                [
                    np.sum(w * w1, axis=(2, 3)),
                    np.sum(w * w2, axis=(2, 3)) + 0.5 * np.sum(w1**2, axis=(2, 3)),
                    np.sum(w1 * w2, axis=(2, 3)),
                    0.5 * np.sum(w2**2, axis=(2, 3)),
                ],
                axis=-1,
            )
            parts.append(np.einsum("sm,smk->sk", data.weights, terms))
        total = np.concatenate(parts) if parts else np.zeros((0, 4))
        if self.translation_weight:
            total = total + self.translation_weight * self._translation(motion.dim).step_polynomial(motion, step)
        return total

    def assemble(self, acc: Assembly, scale: float) -> None:
        motion = acc.motion
        d, p = motion.dim, motion.degree
        if p >= 2:
            for data in span_data(motion, self.nodes_per_span(p), 2):
                self._assemble_span(acc, data, scale, d)
        if self.translation_weight:
            self._translation(d).assemble(acc, scale * self.translation_weight)

    def _assemble_span(self, acc: Assembly, data: SpanData, scale: float, d: int) -> None:
        a0, a2, w = self._skew(data)
        omega = scale * data.weights  # (S, m)
        acc.value += float(0.5 * np.einsum("sm,smij->", omega, w**2))
        if acc.gradient is None and acc.blocks is None:
            return
        b0, b2 = data.basis[:, :, 0], data.basis[:, :, 2]  # (S, m, a)
        S, _, n_local = b0.shape
        # ∂(½‖W‖²)/∂A = −A'' W,  ∂/∂A'' = A W  (W skew)
        if acc.gradient is not None:
            ga0 = -a2 @ w
            ga2 = a0 @ w
            local = np.zeros(data.local.shape)
            local[..., :d] = np.einsum("sm,sma,smrc->sarc", omega, b0, ga0) + np.einsum(
                "sm,sma,smrc->sarc", omega, b2, ga2
            )
            acc.add_gradient(data.spans, local)
        if acc.blocks is not None:
            # X_j[a, r] = ½ (B0_a A''[r, j] − B2_a A[r, j]);  ∂W_ij/∂A_a[r, c] = δ_ci X_j[a, r] − δ_cj X_i[a, r]
            x = 0.5 * (b0[:, :, None, :, None] * a2.transpose(0, 1, 3, 2)[:, :, :, None, :])
            x -= 0.5 * (b2[:, :, None, :, None] * a0.transpose(0, 1, 3, 2)[:, :, :, None, :])  # (S, m, j, a, r)
            # Gauss–Newton part 2 Σ_m ω Σ_{i<j} ∇W_ij ∇W_ijᵀ, expanded (the pairs i < j are half of all i ≠ j):
            # block (c, c') = δ_cc' Σ_j K_jj − K_c'c with K_jk[(a, r), (b, r')] = Σ_m 2ω X_j[a, r] X_k[b, r'].
            L = n_local * d
            flat = x.reshape(S, -1, d * L) * np.sqrt(2.0 * np.maximum(omega, 0.0))[:, :, None]
            k = gram(flat).reshape(S, d, n_local, d, d, n_local, d)
            hessian = np.empty((S, n_local, d, d, n_local, d, d))
            np.negative(k.transpose(0, 2, 3, 4, 5, 6, 1), out=hessian)  # (s, a, r, c, b, r', c') = −K_c'c
            diagonal = np.einsum("sjarjbt->sarbt", k)
            for c in range(d):
                hessian[:, :, :, c, :, :, c] += diagonal
            if not acc.gauss_newton:
                # 2 Σ_{i<j} W_ij ∇²W_ij = δ_rr' (B0_a B2_b − B0_b B2_a) W_cc'
                weighted = np.swapaxes(b0 * omega[:, :, None], 1, 2)  # (S, a, m)
                cross = np.matmul(weighted, (b2[:, :, :, None, None] * w[:, :, None]).reshape(S, -1, n_local * d * d))
                cross = cross.reshape(S, n_local, n_local, d, d).transpose(0, 1, 3, 2, 4)  # (s, a, c, b, e)
                second = cross - cross.transpose(0, 3, 2, 1, 4)
                for r in range(d):
                    hessian[:, :, r, :, :, r, :] += second
            hessian = hessian.reshape(S, n_local, d * d, n_local, d * d)
            for a in range(n_local):  # the diagonal blocks symmetric to the last bit (only b >= a are stored)
                block = hessian[:, a, :, a, :]
                block += np.swapaxes(block, 1, 2).copy()
                block *= 0.5
            entries = (np.arange(d)[:, None] * (d + 1) + np.arange(d)).ravel()
            acc.add_hessian(data.spans, hessian, entries)

    def __repr__(self) -> str:
        return f"Smoothness(translation_weight={self.translation_weight:g})"
