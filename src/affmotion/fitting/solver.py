"""Newton on Φ = F + penalty for the fitting: the data term's method for the one Newton of :mod:`affmotion.solve.newton`.

The exact Hessian where it is positive definite; where it is not (R* is not
convex), the Gauss–Newton one, positive semidefinite (and definite with the
data and energy terms), so no shift has to be guessed; where even that is
singular (a marker seen too little, no energy), the diagonal is raised
(:func:`~affmotion.solve.newton.shifted_factor`). Along the step Φ is a known
quartic (F's part quadratic), so the line search is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg as la

from .._kernel.banded import upper_blocks_to_lower_banded
from .._kernel.influence import influence_trace
from ..errors import ComputationError
from ..model.motion import AffineSplineMotion
from ..objectives.assembly import Assembly
from ..objectives.base import Objective
from ..solve.newton import FIT_STALL, Step, Stop, line_search, newton, shifted_factor
from .data_term import _DataTerm


@dataclass
class _Solution:
    coefficients: np.ndarray
    value: float  # Φ
    data: float  # F
    converged: bool
    message: str
    iterations: int
    # The banded Cholesky factor of the last step's Hessian: the exact one if ``exact``, else the
    # Gauss–Newton or shifted one actually used. Always a factor that exists, never None.
    factor: np.ndarray | None = None
    exact: bool = False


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
    banded, _ = upper_blocks_to_lower_banded(blocks)
    factor, info = la.lapack.dpbtrf(banded, lower=1)
    return (factor if info == 0 else None), banded


class _Point(NamedTuple):
    """Φ, F, the Newton direction and its slope at some coefficients, and the factor that gave them."""

    coefficients: np.ndarray
    phi: float
    data: float
    factor: np.ndarray
    exact: bool  # the factor is the exact Hessian's (positive definite)
    direction: np.ndarray
    slope: float


class _FitNewton:
    """Minimising F + penalty as a :class:`~affmotion.solve.newton.Method`.

    Converged when half the Newton decrement gᵀH⁻¹g under the exact Hessian,
    the decrease still to be had, is below ``tol`` of Φ, or the decrement is at
    the rounding level of Φ; with ``quadratic``, one full exact Newton step
    solves the problem.
    """

    stall = FIT_STALL
    _TINY = np.finfo(float).tiny

    def __init__(self, data: _DataTerm, penalty: Objective | None, tol: float, quadratic: bool) -> None:
        self.data, self.penalty, self.tol, self.quadratic = data, penalty, tol, quadratic

    def evaluate(self, c: np.ndarray, iterations: int) -> _Point:
        phi, f, grad, blocks = _assemble(self.data, self.penalty, c, True, False)
        factor, banded = _factor(blocks)
        exact = factor is not None
        if not exact:
            _, _, _, gn_blocks = _assemble(self.data, self.penalty, c, True, True)
            factor, banded = _factor(gn_blocks)
            if factor is None:
                factor = _shifted(banded)
        flat = grad.ravel()
        direction = -la.cho_solve_banded((factor, True), flat, check_finite=False)
        return _Point(c, phi, f, factor, exact, direction, float(flat @ direction))

    def value(self, point: _Point) -> float:
        return point.phi

    def next_value(self, previous: float, decrease: float, point: _Point) -> float:
        return point.phi

    def check(self, point: _Point, history: list[float], iterations: int) -> Stop | None:
        size = max(point.phi, self._TINY)
        if -point.slope <= 2.0 * self.tol * size and point.exact:
            return Stop("Newton decrement below tolerance", True)
        if -point.slope <= 1e-15 * size:
            return Stop("Newton decrement at rounding level", True)
        return None

    def step(self, point: _Point, iterations: int) -> Step | Stop:
        c, data = point.coefficients, self.data
        step = point.direction.reshape(c.shape)
        line = data.line(c, step)
        if self.penalty is not None:
            motion = AffineSplineMotion.construct_fast(data.knots, c, data.degree)
            line = line + self.penalty.step_polynomial(motion, step).sum(axis=0)
        alpha, change = line_search(line, point.slope, 1.0, extrapolate=not point.exact)
        if alpha is None:
            return Stop("line search found no decrease (rounding floor)", point.exact)
        # One full Newton step solves a quadratic: Φ and the factor there are known.
        solved = self.quadratic and alpha == 1.0 and point.exact
        return Step(alpha * step, change, Stop("solved (quadratic)", True) if solved else None)


def _newton(data, penalty, start, max_iter=50, tol=1e-12, quadratic=False) -> _Solution:
    """Minimise F + penalty from ``start`` (n, d, d+1) by the one Newton (:func:`~affmotion.solve.newton.newton`).

    Stops when half the Newton decrement under the exact Hessian is below
    ``tol`` of Φ, or when five steps change Φ by less than 1e-12 relative
    (:data:`~affmotion.solve.newton.FIT_STALL`).
    """
    run = newton(_FitNewton(data, penalty, tol, quadratic), np.array(start, dtype=float), max_iter)
    last = run.point
    # After the step that solved a quadratic, F is taken at the new coefficients; else at the last point.
    f = data.rss(run.x) if run.x is not last.coefficients else last.data
    stop = run.stop
    return _Solution(run.x, run.history[-1], f, stop.converged, stop.message, run.iterations, last.factor, last.exact)


def _shifted(banded: np.ndarray) -> np.ndarray:
    """The factor with the diagonal raised where a pivot fails; :class:`ComputationError` if even that fails.

    A failure is never passed on as None: every solve and every influence
    trace needs a factor that exists.
    """
    if not np.all(np.isfinite(banded)):
        raise ComputationError(
            "The fit's Hessian has non-finite entries (overflow in the data or the objective): cannot factorise it."
        )
    try:
        factor = shifted_factor(banded)
    except la.LinAlgError as error:
        raise ComputationError(
            f"The fit's Hessian could not be factorised even with its diagonal raised: {error}."
        ) from error
    if not np.all(np.isfinite(factor)):
        raise ComputationError("The Cholesky factor of the fit's Hessian is not finite (a pivot underflowed).")
    return factor


def _influence(data: _DataTerm, penalty, solution: _Solution, quadratic: bool = False) -> float:
    """tr S = tr(H⁻¹ H_F) at the solution (exact Hessian; Gauss–Newton where it is not positive definite).

    Where neither is positive definite (a direction no marker and no penalty
    sees, e.g. across a flat cluster without the prior), the shifted factor:
    H_F vanishes along such directions, so the shift does not change the trace.
    With ``quadratic`` the Hessian is the same everywhere and the solve's own
    factor is used.
    """
    factor = solution.factor if (solution.exact or quadratic) else None
    if factor is None:
        *_, blocks = _assemble(data, penalty, solution.coefficients, True, False)
        factor, _ = _factor(blocks)
        if factor is None:
            *_, blocks = _assemble(data, penalty, solution.coefficients, True, True)
            factor, banded = _factor(blocks)
            if factor is None:
                factor = _shifted(banded)
    return influence_trace(factor, data.real_blocks)
