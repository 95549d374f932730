"""Objective functions: rigidity R, R* and energy E (paper Section 3, eq. 12–14).

All objectives are polynomials in the control coefficients (R and R* quartic,
E quadratic) whose integrands are, on each knot span, polynomials in t. They
are integrated exactly by Gauss–Legendre quadrature on every span with the
number of nodes the integrand's degree needs (``../notes/math.md`` §4):

========  ===================  =================
measure   integrand degree     nodes per span
========  ===================  =================
R         4p − 2               2p
R*        4p − 4               2p − 1
E         2p − 4               max(1, p − 1)
========  ===================  =================

Derivatives are analytic. A coefficient touches only the spans under its
B-spline, so the Hessian is block banded: its blocks couple control points
k and l only for |k − l| <= p. The assembly works span by span, vectorised
over spans and nodes, in chunks so that memory stays bounded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline

from . import _bspline
from ._validation import check_array
from .errors import InputError
from .keyframes import Keyframes
from .motion import AffineSplineMotion
from .parameterization import resolve_times

# Spans handled at once by the assembly; bounds the temporaries to a few MB.
_CHUNK_NODES = 4096


class Assembly:
    """Accumulated value, gradient and block-banded Hessian of an objective.

    Parameters
    ----------
    motion : AffineSplineMotion
    gradient, hessian : bool
        What to accumulate besides the value.
    entries : array-like of int, optional
        Sorted entries to keep in the Hessian blocks (default all D).

    Attributes
    ----------
    value : float
    gradient : ndarray, shape (n, d, d+1), or None
    blocks : ndarray, shape (n, p+1, E, E), or None
        ``blocks[k, j]`` is the Hessian block coupling control points k and
        k + j over the E stored entries of each control matrix.
    entries : ndarray of int, shape (E,)
        Which of the D = d(d+1) entries (C order) the Hessian blocks hold:
        all by default; the optimiser asks only for those it optimises.
    """

    def __init__(
        self,
        motion: AffineSplineMotion,
        gradient: bool = True,
        hessian: bool = True,
        entries: np.ndarray | None = None,
    ) -> None:
        n, d, cols = motion.coefficients.shape
        p = motion.degree
        self.motion = motion
        self.entries = np.arange(d * cols) if entries is None else np.asarray(entries)
        self.value = 0.0
        self.gradient = np.zeros((n, d, cols)) if gradient else None
        size = self.entries.size
        self.blocks = np.zeros((n, p + 1, size, size)) if hessian else None

    def add_gradient(self, spans: np.ndarray, local: np.ndarray) -> None:
        """Add local gradients, shape (S, p+1, d, d+1), of the given spans."""
        p = self.motion.degree
        for a in range(p + 1):
            # Span indices are distinct, so these fancy-index updates never collide.
            self.gradient[spans - p + a] += local[:, a]

    def add_hessian(self, spans: np.ndarray, local: np.ndarray, entries: np.ndarray | None = None) -> None:
        """Add local Hessians of the given spans.

        Parameters
        ----------
        spans : ndarray of int, shape (S,)
        local : ndarray, shape (S, p+1, E, p+1, E)
            Over the E entries ``entries`` of each control matrix (all D when None).
        entries : ndarray of int, shape (E,), optional
        """
        p = self.motion.degree
        if entries is None:
            entries = np.arange(local.shape[2])
        if entries.size == self.entries.size and np.array_equal(entries, self.entries):
            target = None  # the local entries are the stored ones: plain slices
        else:
            keep = np.isin(entries, self.entries)
            local = local[:, :, keep][:, :, :, :, keep]
            target = np.searchsorted(self.entries, entries[keep])
        for a in range(p + 1):
            rows = spans - p + a
            for b in range(a, p + 1):
                if target is None:
                    self.blocks[rows, b - a] += local[:, a, :, b, :]
                else:
                    self.blocks[rows[:, None, None], b - a, target[:, None], target[None, :]] += local[:, a, :, b, :]


def blocks_to_sparse(blocks: np.ndarray) -> sp.csr_array:
    """The symmetric matrix of block-banded upper storage as a sparse array.

    Parameters
    ----------
    blocks : ndarray, shape (n, w, D, D)
        ``blocks[k, j]`` couples block rows k and k + j (j < w).

    Returns
    -------
    matrix : scipy.sparse.csr_array, shape (n*D, n*D)
    """
    n, w, D, _ = blocks.shape
    k = np.arange(n)[:, None]
    j = np.arange(w)[None, :]
    valid = (k + j) < n
    kk, jj = np.broadcast_to(k, valid.shape)[valid], np.broadcast_to(j, valid.shape)[valid]
    data = blocks[kk, jj]  # (B, D, D)
    e = np.arange(D)
    rows = (kk * D)[:, None, None] + e[None, :, None]
    cols = ((kk + jj) * D)[:, None, None] + e[None, None, :]
    rows = np.broadcast_to(rows, data.shape)
    cols = np.broadcast_to(cols, data.shape)
    off = jj > 0
    all_rows = np.concatenate([rows.ravel(), cols[off].ravel()])
    all_cols = np.concatenate([cols.ravel(), rows[off].ravel()])
    all_data = np.concatenate([data.ravel(), data[off].ravel()])
    return sp.coo_array((all_data, (all_rows, all_cols)), shape=(n * D, n * D)).tocsr()


class Objective:
    """Base class of the objectives: a smooth function of a motion's coefficients.

    Objectives combine linearly: ``2.0 * Rigidity() + 0.1 * Energy(points)``
    is an objective. Subclasses implement :meth:`assemble` and :meth:`integrand`.
    """

    def __call__(self, motion: AffineSplineMotion) -> float:
        return self.value(motion)

    def value(self, motion: AffineSplineMotion) -> float:
        """The objective's value (a float)."""
        acc = Assembly(motion, gradient=False, hessian=False)
        self.assemble(acc, 1.0)
        return acc.value

    def gradient(self, motion: AffineSplineMotion) -> np.ndarray:
        """Gradient with respect to the coefficients, shape (n, d, d+1)."""
        acc = Assembly(motion, gradient=True, hessian=False)
        self.assemble(acc, 1.0)
        return acc.gradient

    def hessian(self, motion: AffineSplineMotion) -> sp.csr_array:
        """Hessian over the C-order flattening of the coefficients.

        Returns
        -------
        hessian : scipy.sparse.csr_array, shape (n*d*(d+1), n*d*(d+1))
            Symmetric and banded with half bandwidth below (p+1)·d(d+1).
        """
        acc = Assembly(motion, gradient=False, hessian=True)
        self.assemble(acc, 1.0)
        return blocks_to_sparse(acc.blocks)

    def assemble(self, acc: Assembly, scale: float) -> None:  # pragma: no cover - abstract
        """Add ``scale`` times the value (and derivatives) to ``acc``."""
        raise NotImplementedError

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:  # pragma: no cover
        """Coefficients of α ↦ f(C + α·step) − f(C), span by span.

        The objectives are polynomials of degree at most four in the
        coefficients, so along a line the change is
        ``c1 α + c2 α² + c3 α³ + c4 α⁴`` on every span. Computing the c's from
        the expansion, never as a difference of two values, keeps the change
        accurate where it is far below the value's rounding (near an optimum),
        and gives the line search the exact objective along the whole line.

        Parameters
        ----------
        motion : AffineSplineMotion
        step : ndarray, shape (n, d, d+1)

        Returns
        -------
        coefficients : ndarray, shape (S, 4)
            ``[c1, c2, c3, c4]`` for each nonempty span, in knot order.
        """
        raise NotImplementedError

    def change(self, motion: AffineSplineMotion, step: np.ndarray) -> float:
        """f(C + step) − f(C), accurate to the rounding of the change itself."""
        return float(self.step_polynomial(motion, step).sum())

    def integrand(self, motion: AffineSplineMotion, t: ArrayLike) -> np.ndarray:  # pragma: no cover - abstract
        """The integrand at parameters t, shape (len(t),)."""
        raise NotImplementedError

    def active_columns(self, dim: int) -> np.ndarray:
        """Which columns of ``[A | v]`` the objective depends on, bool (d+1,)."""
        return np.ones(dim + 1, dtype=bool)

    def continuity(self) -> int:
        """The smoothness C^k of the motion that the objective needs to be finite.

        The value is computed span by span; across a knot where the motion is
        less smooth than this, the true integral has a Dirac part the spans do
        not see, so minimising it there would be meaningless.
        """
        return 0

    def lower_bound(self, keyframes: Keyframes, times: ArrayLike | str | None = None) -> float:  # pragma: no cover
        """A value no motion through the keyframes can go below (see subclasses)."""
        raise NotImplementedError

    def validate(self, dim: int) -> None:
        """Raise InputError when the objective does not fit motions in R^dim."""

    # Linear combinations ------------------------------------------------------------

    def __mul__(self, factor: float) -> Objective:
        factor = _check_factor(factor)
        return LinearCombination(((factor, self),))

    __rmul__ = __mul__

    def __add__(self, other: Objective) -> Objective:
        if not isinstance(other, Objective):
            return NotImplemented
        return LinearCombination(_terms(self) + _terms(other))

    def __radd__(self, other: object) -> Objective:
        # sum([...]) starts from 0.
        if isinstance(other, (int, float)) and other == 0:
            return self
        return NotImplemented


def _check_factor(factor: object) -> float:
    if isinstance(factor, bool) or not isinstance(factor, (int, float, np.floating, np.integer)):
        raise TypeError(f"Objectives are scaled by real numbers, got {type(factor).__name__}.")
    value = float(factor)
    if not np.isfinite(value) or value < 0:
        raise InputError(f"Expected a finite, non-negative weight for an objective, got {factor!r}.")
    return value


def _terms(objective: Objective) -> tuple[tuple[float, Objective], ...]:
    if isinstance(objective, LinearCombination):
        return objective.terms
    return ((1.0, objective),)


class LinearCombination(Objective):
    """A weighted sum of objectives.

    Parameters
    ----------
    terms : sequence of (float, Objective)
        Non-negative weights and their objectives.
    """

    def __init__(self, terms: tuple[tuple[float, Objective], ...]) -> None:
        self.terms = tuple((_check_factor(w), o) for w, o in terms)

    def assemble(self, acc: Assembly, scale: float) -> None:
        for weight, objective in self.terms:
            if weight:
                objective.assemble(acc, scale * weight)

    def integrand(self, motion: AffineSplineMotion, t: ArrayLike) -> np.ndarray:
        return sum(w * o.integrand(motion, t) for w, o in self.terms)

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:
        spans = _bspline.nonempty_spans(motion.knots, motion.degree).size
        total = np.zeros((spans, 4))
        for w, o in self.terms:
            if w:
                total += w * o.step_polynomial(motion, step)
        return total

    def lower_bound(self, keyframes: Keyframes, times: ArrayLike | str | None = None) -> float:
        """The weighted sum of the terms' lower bounds."""
        return float(sum(w * o.lower_bound(keyframes, times) for w, o in self.terms if w))

    def continuity(self) -> int:
        return max((o.continuity() for w, o in self.terms if w), default=0)

    def active_columns(self, dim: int) -> np.ndarray:
        masks = [o.active_columns(dim) for w, o in self.terms if w]
        return np.logical_or.reduce(masks) if masks else np.zeros(dim + 1, dtype=bool)

    def validate(self, dim: int) -> None:
        for _, objective in self.terms:
            objective.validate(dim)

    def __mul__(self, factor: float) -> Objective:
        factor = _check_factor(factor)
        return LinearCombination(tuple((factor * w, o) for w, o in self.terms))

    __rmul__ = __mul__

    def __repr__(self) -> str:
        return " + ".join(f"{w:g} * {o!r}" for w, o in self.terms)


def holladay_bound(times: np.ndarray, values: np.ndarray, order: int) -> np.ndarray:
    """Least ∫ (f^(order))² over all functions with the given values (Holladay).

    For order 1 the minimiser is the polygon through the values, for order 2
    the natural cubic spline; the integral is evaluated in closed form.

    Parameters
    ----------
    times : ndarray, shape (M,)
    values : ndarray, shape (M, K)
        K functions' values at the times.
    order : {1, 2}

    Returns
    -------
    bounds : ndarray, shape (K,)
    """
    h = np.diff(times)[:, None]
    # Values equal up to rounding (rigid keyframes) must give exactly 0.
    spread = values - values.mean(axis=0)
    scale = np.max(np.abs(values), initial=0.0)
    values = np.where(np.abs(spread) <= 64 * np.finfo(float).eps * scale, 0.0, spread)
    if order == 1:
        return np.sum(np.diff(values, axis=0) ** 2 / h, axis=0)
    if times.size < 3:
        return np.zeros(values.shape[1])
    second = CubicSpline(times, values, bc_type="natural", axis=0)(times, 2)  # (M, K)
    lo, hi = second[:-1], second[1:]
    # s'' is linear on each interval: ∫ = h/3 (a² + ab + b²)
    return np.sum(h / 3.0 * (lo**2 + lo * hi + hi**2), axis=0)


def _chunks(count: int, size: int):
    for start in range(0, count, size):
        yield slice(start, min(start + size, count))


@dataclass(frozen=True)
class _SpanData:
    spans: np.ndarray  # (S,)
    weights: np.ndarray  # (S, q)
    basis: np.ndarray  # (S, q, order+1, p+1)
    local: np.ndarray  # (S, p+1, d, d+1)
    step: np.ndarray | None = None  # (S, p+1, d, d+1): local coefficients of a step


def _span_data(motion: AffineSplineMotion, nodes_per_span: int, order: int, step: np.ndarray | None = None):
    """Quadrature data span chunk by span chunk (with a step's local coefficients, if given)."""
    knots, p, coefficients = motion.knots, motion.degree, motion.coefficients
    spans, nodes, weights = _bspline.span_quadrature(knots, p, nodes_per_span)
    q = nodes_per_span
    for part in _chunks(spans.size, max(1, _CHUNK_NODES // q)):
        s = spans[part]
        x = nodes[part].ravel()
        basis = _bspline.basis_derivatives(knots, p, x, np.repeat(s, q), order)
        index = s[:, None] - p + np.arange(p + 1)
        yield _SpanData(
            s,
            weights[part],
            basis.reshape(s.size, q, order + 1, p + 1),
            coefficients[index],
            None if step is None else step[index],
        )


def _point_basis(motion: AffineSplineMotion, t: ArrayLike, order: int) -> _SpanData:
    """Basis data at arbitrary parameters, one 'span' per parameter."""
    x = motion._parameters(t).ravel()
    p = motion.degree
    spans = _bspline.find_spans(motion.knots, p, x)
    basis = _bspline.basis_derivatives(motion.knots, p, x, spans, order)
    local = motion.coefficients[spans[:, None] - p + np.arange(p + 1)]
    return _SpanData(spans, np.ones((x.size, 1)), basis[:, None], local)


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

    def continuity(self) -> int:
        # R* squares second derivatives of AᵀA: A must be C1. R needs only C0.
        return self.order - 1

    @staticmethod
    def _entries(dim: int) -> np.ndarray:
        """Flat indices (r, c < d) of the linear part among the d(d+1) entries."""
        return (np.arange(dim)[:, None] * (dim + 1) + np.arange(dim)).ravel()

    def lower_bound(self, keyframes: Keyframes, times: ArrayLike | str | None = None) -> float:
        """No motion through the keyframes has a lower R (or R*) than this.

        Every g_ij must take its keyframe values q_iᵀ A_iᵀ A_i q_j at the
        keyframe parameters; the polygon (R) or natural cubic spline (R*)
        through them has the least ∫ (g^(order))² of all functions that do
        (Holladay), whatever the degree and knots of the motion.

        Parameters
        ----------
        keyframes : Keyframes
        times : array-like, shape (M,), or str, optional
            As for :func:`~affmotion.interpolate`.

        Returns
        -------
        float
        """
        q, w = self.resolved(keyframes.dim)
        t = resolve_times(keyframes, times)
        images = np.einsum("mrc,ic->mri", keyframes.linear, q)
        gram = np.einsum("mri,mrj->mij", images, images).reshape(len(keyframes), -1)
        return float(w.ravel() @ holladay_bound(t, gram, self.order))

    def nodes_per_span(self, degree: int) -> int:
        """Gauss nodes that integrate the degree-(4p − 2·order) integrand exactly."""
        return max(1, 2 * degree - self.order + 1)

    def _pairs(self) -> list[tuple[int, int, float]]:
        # Leibniz: (a·b)^(o) = Σ_α binom(o, α) a^(α) b^(o−α).
        return [(0, 1, 1.0), (1, 0, 1.0)] if self.order == 1 else [(0, 2, 1.0), (1, 1, 2.0), (2, 0, 1.0)]

    def _images(self, data: _SpanData, q: np.ndarray, local: np.ndarray | None = None):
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
        data = _point_basis(motion, t, self.order)
        y, partner = self._images(data, q)
        g = self._gram_derivative(y, partner)[:, 0]
        return np.einsum("ij,sij->s", w, g**2)

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:
        q, w = self.resolved(motion.dim)
        parts = []
        for data in _span_data(motion, self.nodes_per_span(motion.degree), self.order, step):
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
        for data in _span_data(motion, self.nodes_per_span(p), self.order):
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
                acc.add_hessian(data.spans, self._local_hessian(data, q, w, omega, phi_sym, partner), self._entries(d))

    def _local_hessian(self, data, q, w, omega, phi_sym, partner):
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
        return np.matmul(np.swapaxes(jac, 1, 2), jac).reshape(S, n_local, d, d, n_local, d, d)

    def __repr__(self) -> str:
        name = "R" if self.order == 1 else "R*"
        extra = "" if self.test_vectors is None else f", T={self.test_vectors.shape[0]}"
        return f"Rigidity(order={self.order}{extra})  # {name}"


class Energy(Objective):
    """Energy of test-point trajectories, E = Σ_i m_i ∫ |x_i''(t)|² dt (eq. 14).

    Quadratic in the coefficients: with p̃_i = (p_i, 1) and
    P = Σ_i m_i p̃_i p̃_iᵀ, E = Σ_kl G_kl trace(C_k P C_lᵀ), where
    G_kl = ∫ N_k'' N_l'' dt, taken span by span (the whole integral for C1
    motions, which :func:`~affmotion.optimize` requires).

    Parameters
    ----------
    points : array-like, shape (P, d)
        Test points in the moving object.
    masses : array-like, shape (P,), optional
        Non-negative masses; default ones.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion, Energy
    >>> # the origin moves along x(t) = t² on [0, 1]: ∫ |x''|² = 4
    >>> c = np.zeros((3, 2, 3)); c[:, :, :2] = np.eye(2); c[2, 0, 2] = 1.0
    >>> round(Energy([[0.0, 0.0]])(AffineSplineMotion.bezier(c)), 12)
    4.0
    """

    def __init__(self, points: ArrayLike, masses: ArrayLike | None = None) -> None:
        self.points = check_array(points, "points", ndim=2)
        if self.points.shape[0] == 0:
            raise InputError("Expected at least one point in `points`.")
        count = self.points.shape[0]
        self.masses = np.ones(count) if masses is None else check_array(masses, "masses", shape=(count,))
        if np.any(self.masses < 0):
            raise InputError("Expected non-negative `masses`.")

    def validate(self, dim: int) -> None:
        if self.points.shape[1] != dim:
            raise InputError(f"The energy's test points are in R^{self.points.shape[1]}, the motion in R^{dim}.")

    def continuity(self) -> int:
        # ∫ |x''|² is finite only for C1 trajectories.
        return 1

    def moments(self) -> np.ndarray:
        """P = Σ_i m_i p̃_i p̃_iᵀ, shape (d+1, d+1)."""
        homog = np.hstack([self.points, np.ones((self.points.shape[0], 1))])
        return np.einsum("i,ic,ie->ce", self.masses, homog, homog)

    def lower_bound(self, keyframes: Keyframes, times: ArrayLike | str | None = None) -> float:
        """No motion through the keyframes has a lower E than this.

        Each test point must pass through its keyframe positions; the natural
        cubic spline through them has the least ∫ |x''|² (Holladay).
        """
        self.validate(keyframes.dim)
        t = resolve_times(keyframes, times)
        homog = np.hstack([self.points, np.ones((self.points.shape[0], 1))])
        positions = np.einsum("mrc,ic->mir", keyframes.coefficients, homog)  # (M, P, d)
        bound = holladay_bound(t, positions.reshape(len(keyframes), -1), 2).reshape(self.points.shape)
        return float(self.masses @ bound.sum(axis=1))

    def nodes_per_span(self, degree: int) -> int:
        """Gauss nodes that integrate the degree-(2p − 4) integrand exactly."""
        return max(1, degree - 1)

    def integrand(self, motion: AffineSplineMotion, t: ArrayLike) -> np.ndarray:
        self.validate(motion.dim)
        second = motion.rows(np.ravel(t), 2)  # (len(t), d, d+1)
        homog = np.hstack([self.points, np.ones((self.points.shape[0], 1))])
        accel = np.einsum("src,ic->sir", second, homog)
        return np.einsum("i,sir->s", self.masses, accel**2)

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:
        self.validate(motion.dim)
        spans = _bspline.nonempty_spans(motion.knots, motion.degree).size
        if motion.degree < 2:
            return np.zeros((spans, 4))
        moments = self.moments()
        parts = []
        for data in _span_data(motion, self.nodes_per_span(motion.degree), 2, step):
            curvature = data.basis[:, :, 2]
            gram = np.einsum("sm,sma,smb->sab", data.weights, curvature, curvature)
            # E(C + αδ) − E(C) = 2α Σ G_ab tr(C_a P δ_bᵀ) + α² Σ G_ab tr(δ_a P δ_bᵀ)
            weighted = np.einsum("sab,sbrc,ce->sare", gram, data.step, moments, optimize=True)
            linear = 2.0 * np.einsum("sare,sare->s", weighted, data.local)
            quadratic = np.einsum("sare,sare->s", weighted, data.step)
            parts.append(np.stack([linear, quadratic, np.zeros_like(linear), np.zeros_like(linear)], axis=1))
        return np.concatenate(parts)

    def assemble(self, acc: Assembly, scale: float) -> None:
        motion = acc.motion
        self.validate(motion.dim)
        if motion.degree < 2:
            return  # piecewise linear trajectories have no acceleration inside spans
        d = motion.dim
        moments = scale * self.moments()
        for data in _span_data(motion, self.nodes_per_span(motion.degree), 2):
            curvature = data.basis[:, :, 2]  # (S, m, a)
            gram = np.einsum("sm,sma,smb->sab", data.weights, curvature, curvature)
            weighted = np.einsum("sab,sbrc,ce->sare", gram, data.local, moments, optimize=True)
            acc.value += float(np.einsum("sare,sare->", weighted, data.local))
            if acc.gradient is not None:
                acc.add_gradient(data.spans, 2.0 * weighted)
            if acc.blocks is not None:
                local = 2.0 * np.einsum("sab,rt,ce->sarcbte", gram, np.eye(d), moments)
                n_local = gram.shape[1]
                D = d * (d + 1)
                acc.add_hessian(data.spans, local.reshape(gram.shape[0], n_local, D, n_local, D))

    def __repr__(self) -> str:
        return f"Energy(points={self.points.shape[0]})"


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
    times : array-like, shape (M,), or str, optional
        As for :func:`~affmotion.interpolate`.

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
    return Rigidity(test_vectors, weights, order).lower_bound(keyframes, times)
