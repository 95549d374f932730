"""A moved keyframe's window: the least-distortion motion re-optimised near the move only.

A keyframe's influence on the optimal motion decays along the spline (for the
C2 interpolant by a factor of about 0.27 per keyframe interval), so after a
move the motion far from the moved keyframe is already nearly optimal. On a
thousand keyframes the whole problem costs tens of milliseconds per Newton
step; an editor shows the optimum of a *window* of keyframes around the move
at once and finishes the whole problem afterwards
(:meth:`affmotion.EditSession.settle`).

The window of keyframes ``a .. b`` holds the knot spans ``[t_a, t_b]``. Its
unknowns are the control points whose support lies inside ``[t_a, t_b]``; the
others stay as they are, so the motion outside the window does not change and
stays C^(p-1) across ``t_a`` and ``t_b`` (it keeps its knot vector). The
objective is integrated over the window's spans only: on a clamped copy of the
window (the same piecewise polynomial in the basis of its own knots; a fixed
square map ``T`` takes the slice's control points to it). The keyframe
conditions inside the window are linear in the unknowns and are eliminated by
a null-space basis. A small dense Newton iteration (one Gauss–Newton step,
then the exact Hessian, shifted when indefinite, with an Armijo line search)
runs on what remains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
from scipy.interpolate import BSpline

from ..model.motion import AffineSplineMotion
from ..objectives.assembly import Assembly
from ..objectives.base import Objective

__all__ = ["Window", "window_bounds"]

# Keyframe intervals each side of a move, for one knot per interval (fewer for more knots): the interpolant's
# influence decays to about 0.27^8 = 3e-5 over them, so the window's optimum is close to the whole one.
SPANS_EACH_SIDE = 16
# Newton steps in a window at most: the window is a preview; the whole problem finishes the optimisation.
WINDOW_STEPS = 6
# A window's Newton stops when half its squared decrement falls below this fraction of the window's value.
WINDOW_DECREMENT = 1e-12


def window_bounds(indices: list[int], count: int, knots_per_interval: int) -> tuple[int, int] | None:
    """The keyframes ``(a, b)`` of the window around the moved ``indices``, or None when it would be all of them."""
    each = max(2, -(-SPANS_EACH_SIDE // (knots_per_interval + 1)))
    a, b = max(0, min(indices) - each), min(count - 1, max(indices) + each)
    if b - a >= count - 1 or (b - a) > 4 * each:
        return None
    return a, b


@dataclass(frozen=True)
class Window:
    """What a window re-optimisation reuses while the keyframe times stay: slices, maps, the null space.

    Built by :meth:`of` from the motion's relative knots, degree and keyframe times; ``entries`` are the
    entries of ``[A | v]`` (C order) the objective depends on.
    """

    a: int
    b: int
    first: int  # the slice's control points are first .. first + size - 1 (of the whole motion)
    size: int
    knots: np.ndarray  # the clamped knots of the window's copy (relative)
    to_copy: np.ndarray  # T (size, size): the copy's control points from the slice's
    free: np.ndarray  # slice positions of the unknowns
    keys: np.ndarray  # the keyframes whose conditions involve unknowns
    rows: np.ndarray  # (m, size): their collocation rows over the slice
    null: np.ndarray  # (free, free - m): a basis of the unknowns' changes that keep the conditions
    particular: np.ndarray  # (free, m): the least-norm change of the unknowns that meets a change of them
    entries: np.ndarray
    reduced_to_copy: np.ndarray  # (size, free - m): the copy's control points' change per reduced unknown

    @classmethod
    def of(cls, knots: np.ndarray, degree: int, times: np.ndarray, a: int, b: int, entries: np.ndarray) -> Window:
        p, lo, hi = degree, times[a], times[b]
        start = int(np.searchsorted(knots, lo, side="right")) - 1
        stop = int(np.searchsorted(knots, hi, side="left"))
        first, size = start - p, stop - start + p
        own = knots[first : stop + p + 1]
        copy_knots = np.concatenate([np.full(p + 1, lo), knots[start + 1 : stop], np.full(p + 1, hi)])
        greville = np.lib.stride_tricks.sliding_window_view(copy_knots[1:-1], p).mean(axis=1)[:size]
        to_copy = la.solve(
            BSpline.design_matrix(greville, copy_knots, p).toarray(), BSpline.design_matrix(greville, own, p).toarray()
        )
        j = np.arange(first, first + size)
        free = np.flatnonzero((knots[j] >= lo) & (knots[j + p + 1] <= hi))
        rows = BSpline.design_matrix(times[a : b + 1], own, p).toarray()
        involved = np.flatnonzero(np.abs(rows[:, free]).max(axis=1) > 0)
        rows = rows[involved]
        q, r = la.qr(rows[:, free].T)
        m = involved.size
        null = q[:, m:]
        particular = q[:, :m] @ la.inv(r[:m, :m].T)
        reduced_to_copy = to_copy[:, free] @ null
        return cls(
            a, b, first, size, copy_knots, to_copy, free, a + involved, rows, null, particular, entries, reduced_to_copy
        )

    def copy_motion(self, slice_coefficients: np.ndarray, degree: int, origin: float) -> AffineSplineMotion:
        """The window's clamped copy of the slice (size, d, d+1)."""
        coefficients = np.tensordot(self.to_copy, slice_coefficients, axes=1)
        return AffineSplineMotion.construct_fast(self.knots, coefficients, degree, origin)

    def meet(self, slice_coefficients: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """The slice changed by the least-norm change of its unknowns that meets the keyframes ``targets`` (M, D)."""
        size = self.size
        flat = slice_coefficients.reshape(size, -1)
        residual = targets[self.keys] - self.rows @ flat
        out = flat.copy()
        out[self.free] += self.particular @ residual
        return out.reshape(slice_coefficients.shape)

    def optimize(self, slice_coefficients: np.ndarray, objective: Objective, degree: int, origin: float):
        """Newton on the window's unknowns from a slice that meets the keyframes: (slice, Newton steps taken)."""
        x = np.array(slice_coefficients, dtype=float)
        shape, E = x.shape, self.entries.size
        taken = 0
        while taken < WINDOW_STEPS:
            motion = self.copy_motion(x, degree, origin)
            acc = Assembly(motion, gradient=True, hessian=True, entries=self.entries, gauss_newton=taken == 0)
            objective.assemble(acc, 1.0)
            # Q = T[:, free] N maps the reduced unknowns to the copy's control points, entry by entry (Q ⊗ I_E).
            q = self.reduced_to_copy
            gradient = (q.T @ acc.gradient.reshape(self.size, -1)[:, self.entries]).ravel()
            full = _dense(acc.blocks)  # (size, E, size, E)
            hessian = np.tensordot(np.tensordot(q, full, axes=(0, 0)), q, axes=(2, 0))  # (k, E, E, k)
            hessian = hessian.transpose(0, 1, 3, 2).reshape(q.shape[1] * E, -1)
            direction = -_solve_shifted(hessian, gradient)
            decrease = -float(gradient @ direction)
            if not decrease > 0 or decrease / 2 <= WINDOW_DECREMENT * max(abs(acc.value), 1e-300):
                break
            change = np.zeros((self.size, shape[1] * shape[2]))
            change[np.ix_(self.free, self.entries)] = self.null @ direction.reshape(-1, E)
            change = change.reshape(shape)
            line = objective.step_polynomial(motion, np.tensordot(self.to_copy, change, axes=1)).sum(axis=0)
            alpha = _best_step(line)
            if alpha is None:
                break
            x = x + alpha * change
            taken += 1
        return x, taken


def _dense(blocks: np.ndarray) -> np.ndarray:
    """The symmetric matrix (n, E, n, E) of block-banded upper storage (n, w, E, E) (see :class:`Assembly`)."""
    n, w, E, _ = blocks.shape
    full = np.zeros((n, E, n, E))
    k = np.arange(n)
    for j in range(w):
        rows = k[: n - j]
        full[rows, :, rows + j, :] = blocks[: n - j, j]
        if j:
            full[rows + j, :, rows, :] = np.swapaxes(blocks[: n - j, j], 1, 2)
    return full


def _best_step(line: np.ndarray) -> float | None:
    """The step α in (0, 4] that minimises c1 α + c2 α² + c3 α³ + c4 α⁴ (the objective along the line, exact),
    or None when no step decreases it."""
    c1, c2, c3, c4 = line
    candidates = [1.0] + [
        float(r.real) for r in np.roots([4 * c4, 3 * c3, 2 * c2, c1]) if abs(r.imag) < 1e-12 and 0 < r.real <= 4
    ]
    alphas = np.array(candidates)
    change = alphas * (c1 + alphas * (c2 + alphas * (c3 + alphas * c4)))
    best = int(np.argmin(change))
    return float(alphas[best]) if change[best] < 0 else None


def _solve_shifted(hessian: np.ndarray, gradient: np.ndarray) -> np.ndarray:
    """H⁻¹ g, H shifted by a multiple of the identity until positive definite when it is not."""
    if hessian.size == 0:
        return np.zeros_like(gradient)
    scale = max(float(np.abs(np.diag(hessian)).max()), 1e-300)
    shift = 0.0
    for _ in range(30):
        try:
            factor = la.cho_factor(hessian + shift * np.eye(hessian.shape[0]), lower=True, check_finite=False)
            return la.cho_solve(factor, gradient, check_finite=False)
        except la.LinAlgError:
            shift = max(10 * shift, 1e-10 * scale)
    return gradient / scale
