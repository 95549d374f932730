"""Motion fitting: a smooth, low-distortion affine spline motion from noisy, gappy marker trajectories.

The paper's §2.3 names motion fitting as an application of affine spline
motions. Marker k of a body sits at body coordinates x_k; at time t_i its
world position is v(t_i) + A(t_i) x_k = C(t_i) x̃_k with x̃_k = (x_k, 1) and
C(t) = [A(t) | v(t)] = Σ_j N_j(t) C_j: *linear* in the control coefficients,
with no rotation parameterisation at all. The fit minimises

    Φ(C) = F(C) + μ E(C) + λ Ω(C),    F(C) = Σ_i Σ_k w_ik ‖C(t_i) x̃_k − m_ik‖²,

with Ω the paper's rigidity R* (eq. 13; any :class:`~affmotion.Objective`),
E the energy of the markers' trajectories (eq. 14 with the body coordinates
as test points) and F a quadratic whose Hessian 2 Σ_i w_ik (N(t_i) N(t_i)ᵀ) ⊗
x̃_k x̃_kᵀ is block banded like Ω's (each sample touches p + 1 control
points; the d rows of C decouple in F). A gap (NaN) gets weight w_ik = 0, so
the motion fills it. There are no interpolation constraints: Φ is minimised
over all coefficients by Newton's method on the banded Hessian (the exact
one where it is positive definite, else Gauss–Newton's) with the exact
quartic line search of :mod:`affmotion.solve.optimization`.

**Stages.** (1) *Energy*: the convex quadratic F + μ E, μ by GCV (each μ one
banded solve). (2) *A near-rigid start*: per-frame least-squares rotations
(Kabsch / Söderkvist–Wedin, :func:`frame_rigid_fits`) where at least three
markers are seen, and the spline nearest (with μ E) to the markers they carry.
(3) *Rigidity*: F + μ E + λ Ω, λ by GCV (or as given), every λ solved from
the start of (2). R* is not convex, and from an affine fit a large λ lowers
it by shrinking A(t) (it falls with |A|⁴) rather than by making it rigid;
started from the rigid side, Newton finds the near-rigid minimum. A weak
prior joins the data in (3): pseudo-observations of the start's positions of
the hidden markers in their gaps (weight 10⁻² of a seen marker's) and of the
body's principal axes (10⁻⁴), so that what no marker shows (a gap leaving
fewer than three markers, the direction across a flat cluster, the time past
the last sight of a marker) follows the rigid start instead of drifting.
The prior counts in neither the residuals nor the GCV. (4) *Final solve*, at
the chosen λ: the prior is taken instead from the rigid motion nearest the
fit of (3) (per-frame rigid fits of its markers, the seen ones carrying the
pose), with the body's axes held to it at 10⁻¹ of a marker's weight, so that
the distortion the markers barely see is pulled towards none. Where only two
markers are seen (3D), those rigid fits would leave the rotation about the
line through them (the *twist*) to the fill-in of (3); instead it is
interpolated across by a C2 cubic from the rigid fits of the frames around
(:func:`twist_bridge`), the seen markers keeping the rest of the pose.

**The weights μ and λ.** ``"gcv"`` minimises generalised cross-validation,
V = N · RSS / (N − tr S)², N the number of observed coordinates, over log of
the weight (a grid of even powers of ten in the weight's natural unit, the
ratio of the traces of the Hessians, then two halvings of the step around
the best). S is the influence matrix of the fit at its solution: by the
implicit function theorem the fitted values move with the data as
S = J H⁻¹ 2 Jᵀ W, with H the exact Hessian of Φ there (Gauss–Newton's if it is
not positive definite) and J the data term's Jacobian, so tr S = tr(H⁻¹ H_F)
with H_F = 2 Jᵀ W J: computed exactly from the banded Cholesky factor of H by
Takahashi's recurrence for the band of H⁻¹ (:mod:`affmotion._kernel.influence`),
linear in the number of control points. ``{"noise": σ}`` takes the
discrepancy principle for λ: RSS = σ² (N − tr S). A float is λ itself.

**The knots.** ``"auto"``: uniform in time, 16, 11, 8, 6 or 4 samples a span,
the one whose energy stage has the least GCV score (the coarsest within 1 %
of it); no interior knot is put inside a stretch of time without any marker
longer than a span (the spline bridges it). An int gives that many uniform
spans, an array the interior knots. Recordings longer than 5 000 frames choose
the spacing, μ and λ on their central 5 000 frames and then solve once on all
(the weights of integrals and of sums over frames both grow with the
duration, so they carry over): the cost stays linear in the length.

**The body coordinates** (``body=None``). With an affine motion any affine
change of body coordinates x = B y + b is absorbed by the motion
(A ↦ A B, v ↦ v + A b): the marker positions cannot tell them apart, so a
convention fixes them: the markers' rigid configuration, the Procrustes mean
of the complete frames (each frame rotated onto the first complete one by
the least-squares rotation, averaged, three rounds), centred at its centroid
and turned into its principal axes (decreasing spread, right-handed), so
that a rigid motion has AᵀA = I. The fit itself works in *normalised* body
coordinates, the principal extents made equal (a tenth of the largest at
least): in a flat cluster (pelvis markers) A is otherwise barely seen across
it, and R* would shrink it there for free. R* vanishes for rigid motions in
either coordinates (a constant B turns AᵀA into Bᵀ AᵀA B); the motion
returned is in the body coordinates.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
.. [2] P. Craven, G. Wahba, "Smoothing noisy data with spline functions", Numer. Math. 31, 1979.
   https://doi.org/10.1007/BF01404567
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike
from scipy.interpolate import make_interp_spline
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from .._kernel import bspline as _bspline
from .._kernel.banded import shifted_cholesky
from .._kernel.influence import influence_trace
from .._validation import check_array
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from ..objectives.assembly import Assembly
from ..objectives.base import Objective
from ..objectives.energy import Energy, unit_cube_corners
from ..objectives.rigidity import Rigidity
from ..solve.constraints import _upper_blocks_to_lower_banded
from ..solve.optimization import _line_search

__all__ = ["FitResult", "fit", "fit_markers", "frame_rigid_fits", "markers_body", "rigid_spline", "twist_bridge"]


@dataclass(frozen=True)
class FitResult:
    """What :func:`fit_markers` (or :func:`fit`) found.

    Attributes
    ----------
    motion : AffineSplineMotion
        The fitted motion; marker k is at ``motion.apply(body[k], t)``.
    body : ndarray, shape (K, d)
        The markers' body coordinates (given, or estimated).
    smoothing : float
        λ, the weight of the objective against the data term.
    residual_rms : ndarray, shape (K,)
        Root mean square distance between each marker's fitted and measured
        positions over the frames where it is seen (NaN for none).
    dof : float
        Effective degrees of freedom, tr S of the influence matrix.
    value : float
        The objective (R*, say) of ``motion``, without λ.
    lower_bound : float
        No motion through the fitted poses at the knots has a lower value
        (the objective's certificate, :meth:`~affmotion.Objective.lower_bound`,
        applied to the motion's own poses there): how close to the least
        distortion of those poses the fit is.
    converged : bool
        Whether the Newton iteration at the final λ converged.
    data_term : float
        F, the weighted sum of squared residuals.
    noise : float
        The noise estimate sqrt(F / (N − dof)) per coordinate.
    gcv : float
        V(λ), the generalised cross-validation score.
    times : ndarray, shape (T,)
    residuals : ndarray, shape (T, K)
        Distance of fitted to measured marker positions, NaN in gaps.
    message : str
    iterations : int
        Newton steps at the final λ.
    """

    motion: AffineSplineMotion
    body: np.ndarray
    smoothing: float
    energy: float
    residual_rms: np.ndarray
    dof: float
    value: float
    lower_bound: float
    converged: bool
    data_term: float
    noise: float
    gcv: float
    times: np.ndarray = field(repr=False)
    residuals: np.ndarray = field(repr=False)
    message: str = ""
    iterations: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The scalars and per-marker numbers as JSON-ready Python values (for a motion file's ``info``)."""
        return {
            "smoothing": self.smoothing,
            "energy": self.energy,
            "dof": self.dof,
            "value": self.value,
            "lower_bound": self.lower_bound,
            "converged": self.converged,
            "data_term": self.data_term,
            "noise": self.noise,
            "gcv": self.gcv,
            "iterations": self.iterations,
            "message": self.message,
            "body": self.body.tolist(),
            "residual_rms": [None if not np.isfinite(x) else float(x) for x in self.residual_rms],
        }


# --- input -----------------------------------------------------------------------------------


def _check_markers(markers: ArrayLike, times: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Markers (T, K, d), the weights (T, K) (0 in gaps) and the times (T,), checked."""
    m = np.asarray(markers, dtype=float)
    if m.ndim != 3 or m.shape[2] not in (2, 3):
        raise InputError(f"Expected `markers` to have shape (T, K, d) with d = 2 or 3, got {m.shape}.")
    T, _K, _d = m.shape
    t = check_array(times, "times", shape=(T,))
    if T < 2:
        raise InputError(f"Expected at least 2 frames in `markers`, got {T}.")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(
            f"Expected increasing `times`, but times[{i + 1}] = {t[i + 1]!r} does not exceed times[{i}] = {t[i]!r}."
        )
    if np.any(np.isinf(m)):
        raise InputError("Expected finite marker coordinates or NaN for gaps in `markers`, got infinity.")
    seen = np.all(np.isfinite(m), axis=2)
    never = np.flatnonzero(~seen.any(axis=0))
    if never.size:
        raise InputError(f"Marker {int(never[0])} of `markers` is NaN in every frame: it has no data to fit.")
    return np.where(seen[..., None], m, 0.0), seen.astype(float), t


def markers_body(markers: ArrayLike, rounds: int = 3) -> np.ndarray:
    """The markers' body coordinates by the convention of :func:`fit_markers`.

    The Procrustes mean of the frames that show every marker (each rotated
    onto the first such frame by its least-squares rotation, averaged, and
    again ``rounds`` times), centred at the centroid and turned into its
    principal axes (decreasing spread, right-handed).

    Parameters
    ----------
    markers : array-like, shape (T, K, d)
        NaN for gaps.
    rounds : int, default 3

    Returns
    -------
    body : ndarray, shape (K, d)

    Raises
    ------
    InputError
        When no frame shows every marker, or the markers are fewer than 3 or
        collinear in 3D (coincident in 2D): the motion is not determined.

    Examples
    --------
    >>> import numpy as np
    >>> square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]]) * [2.0, 1.0]
    >>> markers_body(square[None] + [5.0, 3.0]).round(12)   # centred, long axis first
    array([[ 2.,  1.],
           [-2.,  1.],
           [-2., -1.],
           [ 2., -1.]])
    """
    m = np.asarray(markers, dtype=float)
    d = m.shape[2]
    complete = np.flatnonzero(np.all(np.isfinite(m), axis=(1, 2)))
    if complete.size == 0:
        raise InputError("No frame of `markers` shows every marker: give the body coordinates as `body`.")
    frames = m[complete]
    frames = frames - frames.mean(axis=1, keepdims=True)
    _check_spread(frames[0], "the markers")
    reference = frames[0]
    for _ in range(rounds):
        reference = _rotate_onto(frames, reference).mean(axis=0)
    reference = reference - reference.mean(axis=0)
    _, _, vt = np.linalg.svd(reference, full_matrices=False)
    # Each axis points to the side of the first marker that is off it; the last one makes the frame right-handed.
    coordinates = reference @ vt.T
    tol = 1e-12 * float(np.abs(coordinates).max())
    for axis in range(d):
        off = np.flatnonzero(np.abs(coordinates[:, axis]) > tol)
        if off.size and coordinates[off[0], axis] < 0:
            vt[axis] *= -1.0
    if np.linalg.det(vt) < 0:
        vt[-1] *= -1.0
    return reference @ vt.T


def _rotate_onto(frames: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Each centred frame (F, K, d) turned by its least-squares rotation onto the centred reference (K, d)."""
    h = np.einsum("fki,kj->fij", frames, reference)
    u, _, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(u @ vt))
    u[:, :, -1] *= sign[:, None]
    rotation = u @ vt  # frames @ rotation ≈ reference
    return frames @ rotation


# Recordings longer than this many frames choose their knot spacing, μ and λ on a window this long.
_WINDOW = 5_000

# Principal extents of the body below this fraction of the largest are raised to it when normalising.
_THIN = 0.1


def _normalised_body(body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body coordinates y with equal spread along the principal axes, and M with [A_x | v_x] = [A_y | v_y] M.

    x = c + B y with B = V diag(ẽ) / ē: c the centroid, V the principal axes, ẽ the
    principal extents (raised to a tenth of the largest at least), ē their root
    mean square (the overall size is kept). See :func:`fit_markers`.
    """
    _K, d = body.shape
    centre = body.mean(axis=0)
    _, singular, vt = np.linalg.svd(body - centre, full_matrices=True)
    extents = np.zeros(d)
    extents[: singular.size] = singular
    extents = np.maximum(extents, _THIN * extents.max())
    extents = extents / np.sqrt(np.mean(extents**2))
    b = vt.T * extents  # V diag(ẽ/ē)
    normalised = (body - centre) @ np.linalg.inv(b).T
    frame = np.eye(d + 1)
    frame[:d, :d] = np.linalg.inv(b)
    frame[:d, d] = -np.linalg.inv(b) @ centre
    return normalised, frame


def _check_spread(points: np.ndarray, name: str) -> None:
    """Raise unless the (centred) points span at least a line in 2D, a plane in 3D."""
    K, d = points.shape
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    scale = max(float(singular[0]) if singular.size else 0.0, np.finfo(float).tiny)
    rank = int(np.sum(singular > 1e-9 * scale)) if singular[0] > 0 else 0
    if rank < d - 1:
        need = "3 non-collinear markers" if d == 3 else "2 distinct markers"
        raise InputError(
            f"Expected at least {need} for a motion in {d}D, got {K} marker(s) spanning "
            f"{['a point', 'a line', 'a plane'][rank]} ({name})."
        )


# --- the data term ---------------------------------------------------------------------------


class _DataTerm:
    """F(C) = Σ_i Σ_k w_ik ‖C(t_i) x̃_k − m_ik‖² on a knot vector: value, gradient, banded Hessian, line polynomial.

    Frames are grouped by knot span (they are sorted), so every sum over
    frames is a ``np.add.reduceat`` over contiguous runs: no Python loop over
    frames, only over the (p + 1)² local pairs. The first ``real`` points are
    the markers; any after them are the rigid prior's pseudo-observations
    (:func:`_rigid_prior`), which count in the value, gradient and Hessian but
    not in :meth:`rss`, :attr:`count` or :attr:`real_blocks` (what GCV sees).
    """

    def __init__(self, knots: np.ndarray, degree: int, times: np.ndarray, markers, weights, body) -> None:
        self.knots, self.degree = knots, degree
        p = degree
        self.n = knots.size - p - 1
        _T, K, d = markers.shape
        self.d = d
        self.spans = _bspline.find_spans(knots, p, times)
        self.basis = _bspline.basis_derivatives(knots, p, times, self.spans, 0)[:, 0]  # (T, p+1)
        self.index = self.spans[:, None] - p + np.arange(p + 1)  # (T, p+1)
        self.starts = np.flatnonzero(np.r_[True, np.diff(self.spans) > 0])
        self.groups = self.spans[self.starts]
        self.homog = np.concatenate([body, np.ones((K, 1))], axis=1)  # x̃_k, (K, d+1)
        self.markers, self.weights = markers, weights
        self.times, self.body = times, body
        self._targets = np.ascontiguousarray(np.swapaxes(markers, 1, 2))  # (T, d, K)
        self._w = weights[:, None, :]  # (T, 1, K)
        # P_i = Σ_k w_ik x̃_k x̃_kᵀ (T, d+1, d+1)
        moments = np.matmul(np.swapaxes(weights[:, :, None] * self.homog, 1, 2), self.homog)
        cols = d + 1
        rows = np.zeros((self.n, p + 1, cols, cols))
        for a in range(p + 1):
            for b in range(a, p + 1):
                part = (self.basis[:, a] * self.basis[:, b])[:, None, None] * moments
                rows[self.groups - p + a, b - a] += 2.0 * np.add.reduceat(part, self.starts, axis=0)
        D = d * cols
        self.blocks = np.zeros((self.n, p + 1, D, D))
        for r in range(d):
            self.blocks[:, :, r * cols : (r + 1) * cols, r * cols : (r + 1) * cols] = rows
        self.real = K
        self.real_blocks = self.blocks
        self.count = int(weights.sum()) * d  # observed coordinates
        self._cache: tuple[np.ndarray, np.ndarray] | None = None

    def with_prior(self, points: np.ndarray, targets: np.ndarray, weights: np.ndarray) -> _DataTerm:
        """The same data term plus pseudo-observations of ``points`` (V, d) at ``targets`` (T, V, d)."""
        body = np.concatenate([self.body, points])
        markers = np.concatenate([self.markers, targets], axis=1)
        joined = _DataTerm(
            self.knots, self.degree, self.times, markers, np.concatenate([self.weights, weights], 1), body
        )
        joined.real, joined.real_blocks, joined.count = self.real, self.blocks, self.count
        return joined

    def evaluate(self, coefficients: np.ndarray) -> np.ndarray:
        """C(t_i) for every frame, shape (T, d, d+1)."""
        local = coefficients[self.index].reshape(self.index.shape[0], self.index.shape[1], -1)  # (T, p+1, D)
        return np.matmul(self.basis[:, None, :], local).reshape(-1, self.d, self.d + 1)

    def _residuals(self, coefficients: np.ndarray) -> np.ndarray:
        """C(t_i) x̃_k − m_ik as (T, d, K), kept for the coefficients last asked about."""
        if self._cache is not None and self._cache[0] is coefficients:
            return self._cache[1]
        res = np.matmul(self.evaluate(coefficients), self.homog.T) - self._targets
        self._cache = (coefficients, res)
        return res

    def residuals(self, coefficients: np.ndarray) -> np.ndarray:
        """C(t_i) x̃_k − m_ik of the markers, shape (T, K, d) (meaningless where w_ik = 0)."""
        return np.swapaxes(self._residuals(coefficients), 1, 2)[:, : self.real]

    def rss(self, coefficients: np.ndarray) -> float:
        """The markers' part of F (without the prior)."""
        res = self._residuals(coefficients)[:, :, : self.real]
        return float(np.sum(self._w[:, :, : self.real] * res * res))

    def value_gradient(self, coefficients: np.ndarray) -> tuple[float, np.ndarray]:
        res = self._residuals(coefficients)
        weighted = self._w * res
        value = float(np.sum(weighted * res))
        # ∂F/∂C(t_i) = 2 Σ_k w_ik r_ik x̃_kᵀ, spread to the control points by the basis.
        local = 2.0 * np.matmul(weighted, self.homog)  # (T, d, d+1)
        gradient = np.zeros((self.n, self.d, self.d + 1))
        p = self.degree
        for a in range(p + 1):
            gradient[self.groups - p + a] += np.add.reduceat(self.basis[:, a, None, None] * local, self.starts, axis=0)
        return value, gradient

    def line(self, coefficients: np.ndarray, step: np.ndarray) -> np.ndarray:
        """[c1, c2, 0, 0] with F(C + α δ) − F(C) = c1 α + c2 α²."""
        res = self._residuals(coefficients)
        moved = np.matmul(self.evaluate(step), self.homog.T)
        weighted = self._w * moved
        c1 = 2.0 * float(np.sum(weighted * res))
        c2 = float(np.sum(weighted * moved))
        return np.array([c1, c2, 0.0, 0.0])


# --- Newton on Φ = F + λ Ω ---------------------------------------------------------------------


@dataclass
class _Solution:
    coefficients: np.ndarray
    value: float  # Φ
    data: float  # F
    converged: bool
    message: str
    iterations: int
    factor: np.ndarray | None = None  # Cholesky factor of the exact Hessian at the solution (if PD)


def _penalty(terms: list[tuple[float, Objective]]) -> Objective | None:
    """Σ weight · objective over the terms with a positive weight (None for none)."""
    kept = [(w, o) for w, o in terms if w > 0]
    return sum((w * o for w, o in kept), start=0) if kept else None


def _assemble(data: _DataTerm, penalty: Objective | None, coefficients, hessian=True, gauss_newton=False):
    """Φ, F, ∇Φ (n, d, d+1) and the Hessian blocks of Φ at the coefficients."""
    phi, grad = data.value_gradient(coefficients)
    f = data.rss(coefficients)
    blocks = data.blocks.copy() if hessian else None
    if penalty is not None:
        motion = AffineSplineMotion.construct_fast(data.knots, coefficients, data.degree)
        acc = Assembly(motion, gradient=True, hessian=hessian, gauss_newton=gauss_newton)
        penalty.assemble(acc, 1.0)
        phi += acc.value
        grad = grad + acc.gradient
        if hessian:
            blocks += acc.blocks
    return phi, f, grad, blocks


def _factor(blocks: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
    """The lower banded Cholesky factor of the blocks' matrix (None if it is not positive definite), and the banded matrix."""
    banded, _ = _upper_blocks_to_lower_banded(blocks)
    factor, info = la.lapack.dpbtrf(banded, lower=1)
    return (factor if info == 0 else None), banded


def _shifted_factor(banded: np.ndarray) -> np.ndarray:
    """The factor of the banded matrix with its diagonal raised where a pivot is not positive."""
    diag = np.abs(banded[0])
    scale = np.maximum(diag, 1e-12 * float(diag.max(initial=0.0)) + np.finfo(float).tiny)
    factor, _, _ = shifted_cholesky(banded, np.zeros_like(scale), 1e-10 * scale)
    return factor


# Steps whose value changes less than this (relative), this many times in a row, end the iteration.
_STALL, _STALL_DIGITS = 5, 1e-12


def _newton(data, penalty, start, max_iter=50, tol=1e-12, quadratic=False) -> _Solution:
    """Minimise F + penalty from ``start`` (n, d, d+1) by Newton's method with the exact quartic line search.

    The exact Hessian where it is positive definite; where it is not (R* is not
    convex), the Gauss–Newton one, positive semidefinite (and definite with the
    data and energy terms), so no shift has to be guessed. Along the step Φ is a
    known quartic, so the line search is exact. Stops when half the Newton
    decrement gᵀH⁻¹g under the exact Hessian, the decrease still to be had, is
    below ``tol`` of Φ, or when five steps change Φ by less than 1e-12 relative.
    """
    c = np.array(start, dtype=float)
    message, converged = "reached max_iter", False
    iterations = 0
    tiny = np.finfo(float).tiny
    history: list[float] = []
    while True:
        phi, f, grad, blocks = _assemble(data, penalty, c, True, False)
        history.append(phi)
        factor, banded = _factor(blocks)
        exact = factor is not None
        if not exact:
            _, _, _, gn_blocks = _assemble(data, penalty, c, True, True)
            factor, banded = _factor(gn_blocks)
            if factor is None:
                factor = _shifted_factor(banded)
        flat = grad.ravel()
        direction = -la.cho_solve_banded((factor, True), flat, check_finite=False)
        slope = float(flat @ direction)
        if -slope <= 2.0 * tol * max(phi, tiny) and exact:
            converged, message = True, "Newton decrement below tolerance"
            break
        if -slope <= 1e-15 * max(phi, tiny):
            converged, message = True, "Newton decrement at rounding level"
            break
        if len(history) > _STALL and history[-1 - _STALL] - history[-1] <= _STALL_DIGITS * abs(history[-1]):
            converged, message = True, f"value converged ({_STALL} steps changed it less than 1e-12)"
            break
        if iterations >= max_iter:
            break
        step = direction.reshape(c.shape)
        line = data.line(c, step)
        if penalty is not None:
            motion = AffineSplineMotion.construct_fast(data.knots, c, data.degree)
            line = line + penalty.step_polynomial(motion, step).sum(axis=0)
        alpha, change = _line_search(line, slope, 1.0, extrapolate=not exact)
        if alpha is None:
            converged, message = exact, "line search found no decrease (rounding floor)"
            break
        c = c + alpha * step
        iterations += 1
        if quadratic and alpha == 1.0 and exact:
            # One full Newton step solves a quadratic: Φ and the factor there are known.
            phi, f = phi + float(change), data.rss(c)
            converged, message = True, "solved (quadratic)"
            break
    return _Solution(c, phi, f, converged, message, iterations, factor if exact else None)


def _influence(data: _DataTerm, penalty, solution: _Solution) -> float:
    """tr S = tr(H⁻¹ H_F) at the solution (exact Hessian; Gauss–Newton where it is not positive definite)."""
    factor = solution.factor
    if factor is None:
        *_, blocks = _assemble(data, penalty, solution.coefficients, True, False)
        factor, _ = _factor(blocks)
        if factor is None:
            *_, blocks = _assemble(data, penalty, solution.coefficients, True, True)
            factor, banded = _factor(blocks)
            if factor is None:
                factor = _shifted_factor(banded)
    return influence_trace(factor, data.real_blocks)


# --- knots and the energy stage ------------------------------------------------------------------


def _uniform_knots(times: np.ndarray, seen_frames: np.ndarray, spans: int, degree: int) -> np.ndarray:
    """Uniform knots (``spans`` spans), without interior knots inside stretches with no data longer than a span."""
    lo, hi = float(times[0]), float(times[-1])
    interior = np.linspace(lo, hi, spans + 1)[1:-1]
    observed = times[seen_frames]
    if observed.size >= 2:
        gaps = np.flatnonzero(np.diff(observed) > (hi - lo) / spans)
        for g in gaps:
            interior = interior[(interior <= observed[g]) | (interior >= observed[g + 1])]
        # Stretches with no data at the ends of the domain.
        interior = interior[(interior >= observed[0]) & (interior <= observed[-1])]
    return np.concatenate([np.full(degree + 1, lo), interior, np.full(degree + 1, hi)])


def _gcv_score(count: int, rss: float, dof: float) -> float:
    return count * rss / max(count - dof, 1e-12) ** 2


def _scale(data: _DataTerm, objective: Objective, coefficients: np.ndarray) -> float:
    """tr H_F / tr H_Ω (Gauss–Newton) at the coefficients: the natural unit of Ω's weight."""
    motion = AffineSplineMotion.construct_fast(data.knots, coefficients, data.degree)
    acc = Assembly(motion, gradient=False, hessian=True, gauss_newton=True)
    objective.assemble(acc, 1.0)
    scale_f = float(np.trace(data.blocks[:, 0], axis1=1, axis2=2).sum())
    scale_o = float(np.trace(acc.blocks[:, 0], axis1=1, axis2=2).sum())
    return scale_f / scale_o if scale_o > 0 else 1.0


@dataclass
class _Choice:
    """A weight chosen for a penalty: its value, the solution there, tr S and the GCV score."""

    weight: float
    solution: _Solution
    dof: float
    gcv: float
    problem: tuple[_DataTerm, Objective | None] | None = None  # the final data term (with its prior) and penalty


def _choose_weight(data, solve_at, mode: str, sigma: float, grid: np.ndarray) -> _Choice:
    """The weight 10^s (in the penalty's unit) by GCV (grid, then bounded Brent) or the discrepancy principle."""
    cache: dict[float, _Choice] = {}

    def at(s: float) -> _Choice:
        s = float(s)
        if s not in cache:
            solution, dof = solve_at(s)
            cache[s] = _Choice(s, solution, dof, _gcv_score(data.count, solution.data, dof))
        return cache[s]

    if mode == "gcv":
        # A grid of log weights, then halving the step around the best point (_REFINE times, two solves each).
        scores = [at(s).gcv for s in grid]
        best = float(grid[int(np.argmin(scores))])
        step = float(abs(grid[1] - grid[0])) / 2.0
        for _ in range(_REFINE):
            for s in (best - step, best + step):
                if grid.min() <= s <= grid.max():
                    at(s)
            best = min(cache.values(), key=lambda c: c.gcv).weight
            step /= 2.0
        return cache[best]

    # The discrepancy principle: F = σ² (N − tr S), F growing with the weight.
    def gap(s: float) -> float:
        choice = at(s)
        return np.log(max(choice.solution.data, 1e-300)) - np.log(sigma**2 * max(data.count - choice.dof, 1e-12))

    lo, hi = float(grid.min()), float(grid.max())
    if gap(hi) <= 0:
        return at(hi)
    if gap(lo) >= 0:
        return at(lo)
    return at(brentq(gap, lo, hi, xtol=0.02))


_REFINE = 2
_ENERGY_GRID = np.arange(-8.0, 2.01, 2.0)
_RIGIDITY_GRID = np.arange(-6.0, 4.01, 2.0)


def _block_matvec(blocks: np.ndarray, x: np.ndarray) -> np.ndarray:
    """H x for H in block-banded upper storage (n, w, D, D) and x (n, D)."""
    n, w = blocks.shape[:2]
    column = x[:, :, None]
    y = np.matmul(blocks[:, 0], column)[:, :, 0]
    for delta in range(1, w):
        part = blocks[: n - delta, delta]
        y[: n - delta] += np.matmul(part, column[delta:])[:, :, 0]
        y[delta:] += np.matmul(np.swapaxes(part, 1, 2), column[: n - delta])[:, :, 0]
    return y


class _Quadratic(Objective):
    """½ cᵀ H c for a fixed block-banded H: a quadratic objective (E) assembled once, for many solves."""

    def __init__(self, blocks: np.ndarray) -> None:
        self.blocks = blocks

    @classmethod
    def of(cls, objective: Objective, knots: np.ndarray, degree: int, shape: tuple[int, ...]) -> _Quadratic:
        motion = AffineSplineMotion.construct_fast(knots, np.zeros(shape), degree)
        acc = Assembly(motion, gradient=False, hessian=True)
        objective.assemble(acc, 1.0)
        return cls(acc.blocks)

    def assemble(self, acc: Assembly, scale: float) -> None:
        c = acc.motion.coefficients.reshape(self.blocks.shape[0], -1)
        hc = _block_matvec(self.blocks, c)
        acc.value += 0.5 * scale * float(np.sum(c * hc))
        if acc.gradient is not None:
            acc.gradient += scale * hc.reshape(acc.gradient.shape)
        if acc.blocks is not None:
            acc.blocks += scale * self.blocks

    def step_polynomial(self, motion: AffineSplineMotion, step: np.ndarray) -> np.ndarray:
        c = motion.coefficients.reshape(self.blocks.shape[0], -1)
        delta = step.reshape(c.shape)
        hd = _block_matvec(self.blocks, delta)
        out = np.zeros((1, 4))  # the whole change on one row: callers sum over spans
        out[0, 0] = float(np.sum(c * hd))
        out[0, 1] = 0.5 * float(np.sum(delta * hd))
        return out


def _energy_stage(data: _DataTerm, energy: Objective, weight: float | None) -> tuple[float, _Choice]:
    """μ and the minimiser of the convex quadratic F + μ E (μ by GCV unless given)."""
    n, d = data.n, data.d
    zero = np.zeros((n, d, d + 1))
    unit = _scale(data, energy, zero)

    def solve_at(s: float):
        solution = _newton(data, unit * 10.0**s * energy, zero, quadratic=True)
        return solution, influence_trace(solution.factor, data.real_blocks)

    if weight is not None:
        # μ = 0: plain least squares (the diagonal shifted only where the data leave it singular).
        solution = _newton(data, weight * energy if weight > 0 else None, zero, quadratic=True)
        dof = influence_trace(solution.factor, data.real_blocks)
        return weight, _Choice(0.0, solution, dof, _gcv_score(data.count, solution.data, dof))
    choice = _choose_weight(data, solve_at, "gcv", 0.0, _ENERGY_GRID)
    return unit * 10.0**choice.weight, choice


def _choose_knots(times, seen_frames, degree, make_data, energy, weight):
    """Uniform knots, 4 … 16 samples a span, whose energy stage has the least GCV score (the coarsest within 1 %)."""
    T = times.size
    found = []
    for per_span in (16, 11, 8, 6, 4):
        spans = max(1, round((T - 1) / per_span))
        knots = _uniform_knots(times, seen_frames, spans, degree)
        data = make_data(knots)
        if data.n * data.d * (data.d + 1) >= data.count:
            continue
        quadratic = _Quadratic.of(energy, knots, degree, (data.n, data.d, data.d + 1))
        mu, choice = _energy_stage(data, quadratic, weight)
        found.append((choice.gcv, knots, data, mu, choice, quadratic))
        if len(found) >= 2 and found[-1][0] > found[-2][0]:
            break  # past the minimum
    if not found:
        knots = _uniform_knots(times, seen_frames, 1, degree)
        data = make_data(knots)
        quadratic = _Quadratic.of(energy, knots, degree, (data.n, data.d, data.d + 1))
        return (knots, data, *_energy_stage(data, quadratic, weight), quadratic)
    best = min(g for g, *_ in found)
    _, knots, data, mu, choice, quadratic = next(f for f in found if f[0] <= 1.01 * best)
    return knots, data, mu, choice, quadratic


# --- the public functions --------------------------------------------------------------------


def fit_markers(
    markers: ArrayLike,
    times: ArrayLike,
    *,
    body: ArrayLike | None = None,
    objective: Objective | None = None,
    smoothing: str | float | dict = "gcv",
    knots: str | int | ArrayLike = "auto",
    degree: int = 3,
    energy: str | float = "gcv",
    max_iter: int = 50,
) -> FitResult:
    """Fit a smooth, low-distortion affine spline motion to marker trajectories.

    Minimises Σ_ik w_ik ‖v(t_i) + A(t_i) x_k − m_ik‖² + λ Ω over the
    coefficients of a spline motion (see :mod:`affmotion.fitting` for the
    method, the choice of λ and knots, and the convention for ``body``).

    Parameters
    ----------
    markers : array-like, shape (T, K, d)
        Marker positions per frame; NaN (in any coordinate) marks a gap.
    times : array-like, shape (T,)
        Increasing sample times.
    body : array-like, shape (K, d), optional
        Body coordinates x_k of the markers; default :func:`markers_body`.
    objective : Objective, optional
        Ω; default ``Rigidity()`` (R*, eq. 13). E.g. ``Rigidity() + 0.1 * Energy(points)``.
    smoothing : "gcv", float or {"noise": σ}, default "gcv"
        How to choose λ: generalised cross-validation, λ itself, or the
        discrepancy principle for coordinate noise σ (same units as ``markers``).
    knots : "auto", int or array-like, default "auto"
        Knot spans chosen by GCV, a number of uniform spans, or the interior knots.
    degree : int, default 3
    energy : "gcv" or float, default "gcv"
        μ, the weight of the markers' energy E = Σ_k ∫ |x_k''|² (eq. 14 with the
        body coordinates as test points): chosen by the GCV of the convex
        problem F + μ E, or given (0 for none).
    max_iter : int, default 50
        Newton steps at most per λ.

    Returns
    -------
    FitResult

    Raises
    ------
    InputError
        For markers of the wrong shape, a marker NaN in every frame, fewer
        than 3 non-collinear markers in 3D (2 distinct in 2D), times that do
        not increase, a bad ``smoothing`` or ``knots``.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import fit_markers
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> body = np.array([[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1], [0.0, 0.0, 0.0]])
    >>> angle = 0.5 * t
    >>> c, s = np.cos(angle), np.sin(angle)
    >>> rot = np.zeros((101, 3, 3)); rot[:, 0, 0] = c; rot[:, 0, 1] = -s; rot[:, 1, 0] = s
    >>> rot[:, 1, 1] = c; rot[:, 2, 2] = 1.0
    >>> markers = np.einsum("trc,kc->tkr", rot, body) + np.stack([t, t**2, 0 * t], axis=1)[:, None]
    >>> markers = markers + np.random.default_rng(0).normal(scale=1e-4, size=markers.shape)
    >>> markers[40:60, 0] = np.nan                  # a gap of 20 frames in marker 0
    >>> result = fit_markers(markers, t, body=body)
    >>> result.converged, bool(result.residual_rms.max() < 2e-4)
    (True, True)
    >>> truth = np.einsum("trc,c->tr", rot[40:60], body[0]) + np.stack([t, t**2, 0 * t], axis=1)[40:60]
    >>> bool(np.abs(result.motion.apply(body[:1], t[40:60])[:, 0] - truth).max() < 3e-4)   # the gap is filled
    True
    """
    m, w, t = _check_markers(markers, times)
    _T, K, d = m.shape
    if body is None:
        body = markers_body(np.asarray(markers, dtype=float))
    else:
        body = check_array(body, "body", shape=(K, d))
        _check_spread(body, "`body`")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 2:
        raise InputError(f"Expected an integer `degree` >= 2 (R* needs a C1 motion), got {degree!r}.")
    degree = int(degree)
    objective = Rigidity() if objective is None else objective
    if not isinstance(objective, Objective):
        raise InputError(f"Expected `objective` to be an Objective, got {type(objective).__name__}.")
    objective.validate(d)
    mode, value = _check_smoothing(smoothing)
    if energy != "gcv" and (
        isinstance(energy, bool)
        or not isinstance(energy, (int, float, np.floating, np.integer))
        or not (np.isfinite(energy) and energy >= 0)
    ):
        raise InputError(f'Expected `energy` "gcv" or a finite, non-negative weight μ, got {energy!r}.')
    weight = None if energy == "gcv" else float(energy)
    seen_frames = w.any(axis=1)

    normalised, frame = _normalised_body(body)
    marker_energy = Energy(normalised)

    def make_data(k: np.ndarray) -> _DataTerm:
        return _DataTerm(k, degree, t, m, w, normalised)

    if isinstance(knots, str) and knots != "auto":
        raise InputError(f'Expected `knots` "auto", an int or an array of interior knots, got {knots!r}.')
    chooses = isinstance(knots, str) or weight is None or mode != "value"
    if m.shape[0] > _WINDOW and chooses and not isinstance(knots, np.ndarray | list | tuple):
        # Long recordings: the knot spacing, μ and λ are chosen on a central window (the weights
        # of integrals and of sums over frames both grow with the duration, so they carry over).
        lo = (m.shape[0] - _WINDOW) // 2
        part = slice(lo, lo + _WINDOW)
        sub = fit_markers(
            np.asarray(markers, dtype=float)[part],
            t[part],
            body=body,
            objective=objective,
            smoothing=smoothing,
            knots=knots if isinstance(knots, str) else max(1, round(int(knots) * _WINDOW / m.shape[0])),
            degree=degree,
            energy=energy,
            max_iter=max_iter,
        )
        window = sub.motion.knots
        spacing = (window[-1] - window[0]) / max(1, np.unique(window).size - 1)
        spans = int(knots) if not isinstance(knots, str) else max(1, round((t[-1] - t[0]) / spacing))
        return fit_markers(
            markers, t, body=body, objective=objective, smoothing=sub.smoothing, knots=spans,
            degree=degree, energy=sub.energy, max_iter=max_iter,
        )  # fmt: skip
    with threadpool_limits(limits=1, user_api="blas"):
        if isinstance(knots, str):
            knot_vector, data, mu, stage, quadratic = _choose_knots(
                t, seen_frames, degree, make_data, marker_energy, weight
            )
        else:
            knot_vector = _knot_vector(knots, t, seen_frames, degree)
            data = make_data(knot_vector)
            quadratic = _Quadratic.of(marker_energy, knot_vector, degree, (data.n, d, d + 1))
            mu, stage = _energy_stage(data, quadratic, weight)
        lam, choice = _rigidity_stage(data, objective, quadratic, mu, stage, mode, value, max_iter, body)
    solution = choice.solution
    coefficients = solution.coefficients
    res = np.linalg.norm(data.residuals(coefficients), axis=2)
    # Back from the normalised body coordinates to the body's: [A_x | v_x] = [A_y | v_y] M.
    motion = AffineSplineMotion(knot_vector, coefficients @ frame, degree)
    residuals = np.where(w > 0, res, np.nan)
    with np.errstate(invalid="ignore"):
        rms = np.sqrt(np.nanmean(residuals**2, axis=0))
    breaks = motion.breakpoints
    try:
        bound = float(objective.lower_bound(Keyframes(matrices=motion(breaks)).with_times(breaks)))
    except (NotImplementedError, InputError):  # pragma: no cover - objectives without a certificate
        bound = float("nan")
    return FitResult(
        motion=motion,
        body=np.asarray(body, dtype=float),
        smoothing=float(lam),
        energy=float(mu),
        residual_rms=rms,
        dof=float(choice.dof),
        value=float(objective.value(motion)),
        lower_bound=bound,
        converged=bool(solution.converged),
        data_term=float(solution.data),
        noise=float(np.sqrt(solution.data / max(data.count - choice.dof, 1e-12))),
        gcv=float(choice.gcv),
        times=t,
        residuals=residuals,
        message=solution.message,
        iterations=solution.iterations,
    )


def frame_rigid_fits(markers: np.ndarray, weights: np.ndarray, body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame least-squares rigid fits (Kabsch / Söderkvist–Wedin) of the body onto the seen markers.

    Parameters
    ----------
    markers : ndarray, shape (T, K, d)
    weights : ndarray, shape (T, K)
        1 where a marker is seen, 0 in gaps.
    body : ndarray, shape (K, d)

    Returns
    -------
    poses : ndarray, shape (T, d, d+1)
        ``[U_i | v_i]`` with U_i a rotation, minimising Σ_k w_ik ‖U_i x_k + v_i − m_ik‖².
    valid : ndarray of bool, shape (T,)
        Frames where the seen markers determine the rotation (d of them, not collinear in 3D).
    """
    _T, _K, d = markers.shape
    count = weights.sum(axis=1)
    safe = np.maximum(count, 1.0)[:, None]
    body_centre = weights @ body / safe  # (T, d)
    marker_centre = np.einsum("tk,tkr->tr", weights, markers) / safe
    x = body[None] - body_centre[:, None]
    y = markers - marker_centre[:, None]
    h = np.einsum("tk,tki,tkj->tij", weights, y, x)  # Σ w y xᵀ: U = argmax tr(Uᵀ h)
    u, sigma, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(u @ vt))
    u[:, :, -1] *= np.where(sign == 0, 1.0, sign)[:, None]
    rotation = u @ vt
    scale = np.maximum(sigma[:, 0], np.finfo(float).tiny)
    valid = (count >= d) & (sigma[:, d - 2] > 1e-6 * scale) if d == 3 else (count >= d) & (sigma[:, 0] > 0)
    poses = np.concatenate([rotation, (marker_centre - np.einsum("trc,tc->tr", rotation, body_centre))[..., None]], 2)
    return poses, valid


def _rigid_start(data: _DataTerm, penalty: Objective | None, body: np.ndarray) -> np.ndarray:
    """A near-rigid start: the spline nearest (on the markers) to the per-frame rigid fits, with the same penalty.

    Frames where the seen markers do not determine a rotation get no weight
    (the penalty bridges them). One banded solve.
    """
    poses, valid = frame_rigid_fits(data.markers, data.weights, body)  # rigid in the body's own coordinates
    targets = np.einsum("trc,kc->tkr", poses, np.concatenate([body, np.ones((body.shape[0], 1))], axis=1))
    weights = np.repeat(valid[:, None].astype(float), data.weights.shape[1], axis=1)
    projected = _DataTerm(data.knots, data.degree, data.times, targets, weights, data.body)
    zero = np.zeros((data.n, data.d, data.d + 1))
    return _newton(projected, penalty, zero, quadratic=True).coefficients


# The weight of the rigid prior's pseudo-observations against a seen marker's: hidden markers, the body's axes.
_PRIOR, _AXES = 1e-2, 1e-4


def _rigid_prior(data: _DataTerm, rigid: np.ndarray, axis_weight: float = _AXES) -> _DataTerm:
    """Pseudo-observations of where the near-rigid start puts what no marker shows.

    The hidden markers in their gaps (weight 10⁻² of a seen marker's), and the
    points ±e_a of the normalised body's principal axes in every frame (10⁻⁴):
    the directions the data leave free (through a gap that leaves fewer than
    three markers, past the last frame a marker is seen, across a flat cluster)
    then follow the per-frame rigid fits, bridged smoothly, instead of drifting;
    where markers are seen the prior is too weak to move the fit.
    """
    d = data.d
    axes = np.concatenate([np.eye(d), -np.eye(d)])
    points = np.concatenate([data.body, axes])
    homog = np.concatenate([points, np.ones((points.shape[0], 1))], axis=1)
    targets = np.einsum("trc,kc->tkr", data.evaluate(rigid), homog)
    weights = np.concatenate([_PRIOR * (1.0 - data.weights), axis_weight * np.ones((data.times.size, 2 * d))], axis=1)
    return data.with_prior(points, targets, weights)


def _rigidity_stage(data, objective, energy, mu, stage: _Choice, mode, value, max_iter, body) -> tuple[float, _Choice]:
    """λ and the minimiser of F + μ E + λ Ω.

    R* is not convex: from the affine fit of the energy stage, a growing λ
    shrinks A(t) (Ω falls with |A|⁴) instead of making it rigid, and so does a
    continuation from large λ down. So every λ starts from the rigid side,
    :func:`_rigid_start`, and the rigid prior (:func:`_rigid_prior`) joins the data.
    """
    base = energy * mu if mu > 0 else None
    real = data
    rigid = _rigid_start(data, base, body)
    data = _rigid_prior(data, rigid)

    def penalty_at(lam: float) -> Objective:
        return objective * lam if base is None else base + lam * objective

    if mode == "value":
        if value == 0:
            return 0.0, stage
        penalty = penalty_at(value)
        solution = _newton(data, penalty, rigid, max_iter)
        return value, _polish(real, penalty, base, solution, body, max_iter)
    unit = _scale(data, objective, rigid)

    def solve_at(s: float):
        penalty = penalty_at(unit * 10.0**s)
        solution = _newton(data, penalty, rigid, max_iter)
        return solution, _influence(data, penalty, solution)

    choice = _choose_weight(data, solve_at, mode, value, _RIGIDITY_GRID)
    lam = unit * 10.0**choice.weight
    return lam, _polish(real, penalty_at(lam), base, choice.solution, body, max_iter)


# The weight of the body's axes in the prior of the final solve (against a seen marker's).
_POLISH = 0.1


def _polish(data, penalty, energy_term, solution, body, max_iter) -> _Choice:
    """The final solve: the prior taken from the rigid motion nearest the fit, the body's axes held to it firmer.

    The per-frame rigid fits of the fitted markers (the seen ones carrying the
    pose, the filled-in ones at 10⁻² settling what fewer than three seen leave
    open), fitted by a spline with μ E, replace the start as the prior, with
    the body's axes at 10⁻¹ of a marker's weight (instead of 10⁻⁴): the fit is
    pulled towards the best rigid motion the data show rather than towards the
    per-frame fits of the noisy markers, and its distortion across the body,
    which the markers barely see, towards none. Where only two markers are
    seen (3D), the rotation about the line through them, which they do not
    show, is bridged across by :func:`twist_bridge` from the frames around.
    Newton from the solution, at the same λ; tr S and the GCV score are those
    of this final problem.
    """
    fitted = np.swapaxes(np.matmul(data.evaluate(solution.coefficients), data.homog.T), 1, 2)  # the fit's markers
    poses, _ = frame_rigid_fits(fitted, np.where(data.weights > 0, 1.0, _PRIOR), body)
    if data.d == 3:
        _, valid = frame_rigid_fits(fitted, data.weights, body)
        poses = twist_bridge(poses, valid, data.weights > 0, body, data.times)
    homog = np.concatenate([body, np.ones((body.shape[0], 1))], axis=1)
    targets = np.einsum("trc,kc->tkr", poses, homog)
    guide = _DataTerm(data.knots, data.degree, data.times, targets, np.ones_like(data.weights), data.body)
    rigid = _newton(guide, energy_term, solution.coefficients, quadratic=True).coefficients
    prior = _rigid_prior(data, rigid, axis_weight=_POLISH)
    final = _newton(prior, penalty, solution.coefficients, max_iter)
    dof = _influence(prior, penalty, final)
    return _Choice(0.0, final, dof, _gcv_score(data.count, final.data, dof), (prior, penalty))


# Frames with a rigid fit on each side of a two-marker stretch that the twist is interpolated from.
_BRIDGE = 10


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs [a, b) of True in a boolean vector."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _least_rotations(u0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The rotations (n, 3, 3) taking the unit vector u0 to each unit vector u (n, 3) by the least angle (Rodrigues)."""
    k = np.cross(u0, u)
    c = u @ u0
    kx = np.zeros((u.shape[0], 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx = kx - np.swapaxes(kx, 1, 2)
    return np.eye(3) + kx + kx @ kx / (1.0 + c)[:, None, None]


def twist_bridge(
    poses: np.ndarray, valid: np.ndarray, seen: np.ndarray, body: np.ndarray, times: np.ndarray, margin: int = _BRIDGE
) -> np.ndarray:
    """Rigid poses whose unobserved twist, where only two markers are seen, is interpolated across (3D).

    Two markers p, q fix a rigid pose but for the rotation φ about the line
    through them. Over a run of frames seeing just that pair (between frames
    with a rigid fit, ``valid``), the pose U(t) is written as
    U(t) = Rot(u(t), φ(t)) S(t) U(t₀), with u(t) = U(t)(x_q − x_p)/|x_q − x_p|
    the line's direction, S(t) the least rotation taking u(t₀) to u(t) and t₀
    the first frame of the window: φ is then a smooth scalar. It is taken
    from the ``margin`` valid frames on each side, interpolated across the
    run by a C2 cubic spline (``scipy.interpolate.make_interp_spline``, knots
    at those frames, none inside the run), and the pose inside is turned
    about the line, through marker p, to that φ: the seen markers stay where
    they were. Runs without two valid frames on each side (at the ends of the
    recording) are left as they are. Linear in the frames (a loop over runs).

    Parameters
    ----------
    poses : ndarray, shape (T, 3, 4)
        Rigid poses ``[U | v]`` (e.g. :func:`frame_rigid_fits` of fitted markers).
    valid : ndarray of bool, shape (T,)
        Frames whose pose the markers determine.
    seen : ndarray of bool, shape (T, K)
    body : ndarray, shape (K, 3)
    times : ndarray, shape (T,)
    margin : int, default 10

    Returns
    -------
    ndarray, shape (T, 3, 4)

    Examples
    --------
    A constant twist rate ω about the line through markers 0 and 1 (the x
    axis), with the poses inside a run of two markers seen made wrong, is
    restored (a cubic reproduces φ = ω t):

    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> body = np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, -0.05, 0.05]])
    >>> poses = np.zeros((101, 3, 4)); poses[:, :, :3] = Rotation.from_rotvec(np.outer(2.0 * t, [1, 0, 0])).as_matrix()
    >>> seen = np.ones((101, 4), bool); seen[40:60, 2:] = False
    >>> wrong = poses.copy(); wrong[40:60, :, :3] = np.eye(3)
    >>> bridged = twist_bridge(wrong, seen.sum(1) >= 3, seen, body, t)
    >>> bool(np.abs(bridged - poses).max() < 1e-12)
    True
    """
    out = np.array(poses, dtype=float)
    two = (seen.sum(axis=1) == 2) & ~valid
    pair = np.where(two[:, None], seen, False)
    start = np.r_[True, np.any(pair[1:] != pair[:-1], axis=1)]  # runs of one pair
    homog_p = np.ones(4)
    for a0, b0 in _runs(two):
        cuts = [a0, *(a0 + 1 + np.flatnonzero(start[a0 + 1 : b0])).tolist(), b0]
        for a, b in zip(cuts[:-1], cuts[1:]):
            before = np.flatnonzero(valid[max(0, a - margin) : a]) + max(0, a - margin)
            after = np.flatnonzero(valid[b : b + margin]) + b
            if before.size < 2 or after.size < 2:
                continue
            p, q = np.flatnonzero(pair[a])
            window = np.arange(before[0], after[-1] + 1)
            rotation = out[window, :, :3]
            length = np.linalg.norm(body[q] - body[p])
            if length <= 1e-12 * np.abs(body).max():  # coincident markers: no line to twist about
                continue
            axis = (body[q] - body[p]) / length
            u = rotation @ axis  # the line's direction, (n, 3)
            if np.min(u @ u[0]) <= -0.5:  # the line turns by more than 120°: no smooth twist to bridge
                continue
            twist = rotation @ rotation[0].T @ np.swapaxes(_least_rotations(u[0], u), 1, 2)  # Rot(u, φ)
            phi = np.unwrap(np.einsum("tr,tr->t", Rotation.from_matrix(twist).as_rotvec(), u))
            known = np.r_[before, after] - window[0]
            inside = slice(a - window[0], b - window[0])
            bridged = make_interp_spline(times[window][known], phi[known], k=3)(times[a:b])
            turn = Rotation.from_rotvec((bridged - phi[inside])[:, None] * u[inside]).as_matrix()
            homog_p[:3] = body[p]
            pivot = out[a:b] @ homog_p  # marker p's position, kept
            out[a:b, :, :3] = turn @ rotation[inside]
            out[a:b, :, 3] = pivot - out[a:b, :, :3] @ body[p]
    return out


def _check_smoothing(smoothing) -> tuple[str, float]:
    if isinstance(smoothing, str):
        if smoothing != "gcv":
            raise InputError(f'Expected `smoothing` "gcv", a non-negative number or {{"noise": σ}}, got {smoothing!r}.')
        return "gcv", 0.0
    if isinstance(smoothing, dict):
        if set(smoothing) != {"noise"}:
            raise InputError(f'Expected `smoothing` as {{"noise": σ}}, got the keys {sorted(smoothing)}.')
        sigma = smoothing["noise"]
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not (np.isfinite(sigma) and sigma > 0):
            raise InputError(f'Expected a positive, finite noise level in `smoothing={{"noise": σ}}`, got {sigma!r}.')
        return "noise", float(sigma)
    if isinstance(smoothing, bool) or not isinstance(smoothing, (int, float, np.floating, np.integer)):
        raise InputError(f'Expected `smoothing` "gcv", a non-negative number or {{"noise": σ}}, got {smoothing!r}.')
    if not (np.isfinite(smoothing) and smoothing >= 0):
        raise InputError(f"Expected a finite, non-negative `smoothing` (λ), got {smoothing!r}.")
    return "value", float(smoothing)


def _knot_vector(knots, t: np.ndarray, seen_frames: np.ndarray, degree: int) -> np.ndarray:
    lo, hi = float(t[0]), float(t[-1])
    if isinstance(knots, (int, np.integer)) and not isinstance(knots, bool):
        if knots < 1:
            raise InputError(f"Expected a positive number of knot spans in `knots`, got {knots!r}.")
        return _uniform_knots(t, seen_frames, int(knots), degree)
    interior = check_array(knots, "knots", ndim=1)
    if interior.size and (np.any(np.diff(interior) < 0) or interior[0] <= lo or interior[-1] >= hi):
        raise InputError(f"Expected non-decreasing interior `knots` strictly inside ({lo:g}, {hi:g}).")
    values, counts = np.unique(interior, return_counts=True)
    if counts.size and counts.max() > degree - 1:
        raise InputError(
            f"Expected interior `knots` of multiplicity <= {degree - 1} (a C1 motion), but {values[counts.argmax()]:g} "
            f"appears {counts.max()} times."
        )
    return np.concatenate([np.full(degree + 1, lo), interior, np.full(degree + 1, hi)])


def fit(
    poses: Keyframes | ArrayLike,
    times: ArrayLike | None = None,
    *,
    points: ArrayLike | None = None,
    objective: Objective | None = None,
    smoothing: str | float | dict = "gcv",
    knots: str | int | ArrayLike = "auto",
    degree: int = 3,
    energy: str | float = "gcv",
    max_iter: int = 50,
) -> FitResult:
    """Fit a smooth, low-distortion affine spline motion to dense, noisy pose samples.

    The poses are turned into the trajectories of test points (their images
    under each pose) and fitted as markers by :func:`fit_markers` with
    ``body=points``: the residual is measured on the test points.

    Parameters
    ----------
    poses : Keyframes or array-like, shape (T, d+1, d+1)
        Homogeneous pose matrices (``Keyframes`` bring their times); NaN marks a missing pose.
    times : array-like, shape (T,), optional
        Increasing sample times; default the keyframes' times.
    points : array-like, shape (P, d), optional
        Test points; default the corners of the unit cube [−1, 1]^d (not collinear, so
        the residual sees the whole affine map).
    objective, smoothing, knots, degree, energy, max_iter
        As in :func:`fit_markers`.

    Returns
    -------
    FitResult
        ``body`` holds the test points.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, fit
    >>> t = np.linspace(0.0, 2.0, 201)
    >>> c, s = np.cos(t), np.sin(t)
    >>> poses = Keyframes(linear=np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], 1),
    ...                   translation=np.stack([t, np.zeros_like(t)], -1), times=t)
    >>> result = fit(poses)
    >>> bool(np.abs(result.motion(t) - poses.matrices).max() < 1e-4)
    True
    """
    if isinstance(poses, Keyframes):
        if times is None:
            if poses.times is None:
                raise InputError("Expected `times`, or Keyframes with times, for the poses.")
            times = poses.times
        matrices = poses.matrices
    else:
        matrices = np.asarray(poses, dtype=float)
        if matrices.ndim != 3 or matrices.shape[1] != matrices.shape[2] or matrices.shape[1] not in (3, 4):
            raise InputError(f"Expected `poses` of shape (T, d+1, d+1) with d = 2 or 3, got {matrices.shape}.")
        if times is None:
            raise InputError("Expected `times` for the poses.")
    d = matrices.shape[1] - 1
    points = 2.0 * unit_cube_corners(d) - 1.0 if points is None else check_array(points, "points", ndim=2)
    if points.shape[1] != d:
        raise InputError(f"Expected `points` of shape (P, {d}), got {points.shape}.")
    markers = np.einsum("trc,kc->tkr", matrices[:, :d, :d], points) + matrices[:, None, :d, d]
    return fit_markers(
        markers,
        times,
        body=points,
        objective=objective,
        smoothing=smoothing,
        knots=knots,
        degree=degree,
        energy=energy,
        max_iter=max_iter,
    )


def rigid_spline(result: FitResult) -> AffineSplineMotion:
    """The near-rigid spline motion (the fit's knots and degree) nearest to the fit on its markers.

    At every frame, the rigid motion that best carries the body onto the
    fitted markers (the least-squares rotation, :func:`frame_rigid_fits`, of the
    markers seen there, with the fit's fill-in of the hidden ones at 10⁻² of
    their weight: it settles only what fewer than three seen markers leave
    open), then the
    least-squares spline of the markers those rigid motions carry, with the
    fit's energy weight μ: a spline rigid to its approximation error, which a
    motion file can hold (``rigidify`` gives no polynomial spline). Weighing by
    the markers rather than taking the polar factor of A(t) matters for a flat
    cluster: there A(t) is barely seen across it, and its polar factor would
    tilt with that.

    Parameters
    ----------
    result : FitResult

    Returns
    -------
    AffineSplineMotion
    """
    motion = result.motion
    fitted = motion.apply(result.body, result.times)
    weights = np.ones(fitted.shape[:2])
    # The markers seen carry the pose; the fit's fill-in of the hidden ones, at a hundredth of
    # their weight, only settles what the seen ones leave open (fewer than three seen).
    seen = np.isfinite(result.residuals)
    poses, _ = frame_rigid_fits(fitted, np.where(seen, 1.0, _PRIOR), result.body)
    homog = np.concatenate([result.body, np.ones((result.body.shape[0], 1))], axis=1)
    targets = np.einsum("trc,kc->tkr", poses, homog)
    normalised, frame = _normalised_body(result.body)
    data = _DataTerm(motion.knots, motion.degree, result.times, targets, weights, normalised)
    shape = motion.coefficients.shape
    penalty = None
    if result.energy > 0:
        penalty = result.energy * _Quadratic.of(Energy(normalised), motion.knots, motion.degree, shape)
    with threadpool_limits(limits=1, user_api="blas"):
        coefficients = _newton(data, penalty, np.zeros(shape), quadratic=True).coefficients
    return AffineSplineMotion(motion.knots, coefficients @ frame, motion.degree)
