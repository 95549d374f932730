"""Constraint-keeping Newton iteration (paper Section 4.3–4.4).

The interpolation conditions are eliminated (:class:`~affmotion.ReducedProblem`),
so every iterate meets the keyframes to rounding error. On the free unknowns
the exact Hessian gives Newton's quadratic convergence near the optimum. Away
from it the Hessian may be indefinite; its banded Cholesky factorisation then
raises the diagonal only in a window around each failed pivot (a local
Levenberg–Marquardt shift), so that regions where the Hessian is positive
definite keep the exact Newton model. Along the step the objective is a known
quartic, so the line search is exact: it takes the damped Newton step, a
stationary point of the quartic or a halving, whichever decreases most (by
Armijo's rule); when a few regions want a much shorter step than the rest,
each control point takes the step length its own spans accept. The value
never increases.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike
from scipy.linalg import lapack
from threadpoolctl import threadpool_limits

from . import _bspline
from ._validation import check_positive_int
from .errors import InputError
from .keyframes import Keyframes
from .motion import AffineSplineMotion
from .objectives import Objective
from .problem import ReducedProblem

__all__ = ["OptimizationResult", "optimize"]


@dataclass(frozen=True)
class OptimizationResult:
    """What :func:`optimize` found.

    Attributes
    ----------
    motion : AffineSplineMotion
        The best iterate; it meets every keyframe to rounding error.
    value : float
        Objective at ``motion``.
    initial_value : float
        Objective at the start (after making it interpolate, if it did not).
    iterations : int
        Newton steps taken.
    gradient_norm : float
        Norm of the reduced gradient (over the free unknowns) at ``motion``.
    initial_gradient_norm : float
        The same at the start.
    converged : bool
    message : str
        Why the iteration stopped.
    history : tuple of float
        Objective after each iteration, the start first; never increasing.
    gradient_history : tuple of float
        Reduced gradient norm after each iteration, the start first.
    """

    motion: AffineSplineMotion
    value: float
    initial_value: float
    iterations: int
    gradient_norm: float
    initial_gradient_norm: float
    converged: bool
    message: str
    history: tuple[float, ...] = field(repr=False)
    gradient_history: tuple[float, ...] = field(repr=False)


def _locally_shifted_cholesky(banded: np.ndarray, max_attempts: int = 100_000):
    """Cholesky factor of H + diag(τ), τ nonzero only where H is indefinite.

    LAPACK reports the first pivot at which the factorisation breaks down;
    the diagonal is raised in a window of one bandwidth around it (from
    1e-3 of the local diagonal, four times more at each repeated failure
    there), and the factorisation tried again.
    Regions where H is positive definite keep the exact Newton model (and its
    quadratic convergence) while others get a Levenberg–Marquardt step: a
    global shift would slow every region to the pace of the worst one.

    Returns
    -------
    factor : ndarray, like ``banded``
    shifted : int
        Number of diagonal entries that were raised.
    """
    u = banded.shape[0] - 1
    size = banded.shape[1]
    diag = banded[0]
    typical = float(np.max(np.abs(diag))) if size else 1.0
    shift = np.zeros(size)
    for _ in range(max_attempts):
        trial = banded.copy()
        trial[0] += shift
        factor, info = lapack.dpbtrf(trial, lower=1)
        if info == 0:
            return factor, int(np.count_nonzero(shift))
        if info < 0:  # pragma: no cover - argument error, cannot happen for our arrays
            raise la.LinAlgError(f"dpbtrf argument {-info} is invalid")
        k = info - 1
        window = slice(max(0, k - u), min(size, k + u + 1))
        local = float(np.max(np.abs(diag[window])))
        floor = 1e-3 * max(local, 1e-12 * typical, 1e-300)
        shift[window] = np.maximum(4.0 * shift[window], floor)
    raise la.LinAlgError("The locally shifted Hessian stayed indefinite.")


def optimize(
    motion: AffineSplineMotion,
    keyframes: Keyframes,
    objective: Objective,
    *,
    times: ArrayLike | str | None = None,
    max_iter: int = 50,
    tol: float = 1e-10,
    damping: float = 1.0,
) -> OptimizationResult:
    """Minimise an objective over the motions that interpolate the keyframes.

    The knots and degree stay those of ``motion``; its coefficients are the
    start. Entries of ``[A | v]`` the objective does not depend on (the
    translation, for rigidity alone) are left as they are.

    Parameters
    ----------
    motion : AffineSplineMotion
        The start. If it does not interpolate the keyframes it is first made
        to, by solving the conditions for the pivot control points.
    keyframes : Keyframes
        M keyframes in the motion's dimension.
    objective : Objective
        E.g. ``Rigidity()`` or ``Rigidity() + 0.1 * Energy(points)``.
    times : array-like, shape (M,), or str, optional
        The keyframes' parameters; default ``keyframes.times``, else uniform.
    max_iter : int, default 50
        Newton steps at most.
    tol : float, default 1e-10
        Stop when the reduced gradient norm falls below ``tol`` times its
        initial value, or when the Newton decrement reaches rounding level.
    damping : float, default 1.0
        The paper's λ in (0, 1]: the first step length tried by the line search.

    Returns
    -------
    OptimizationResult

    Raises
    ------
    InputError
        On mismatched dimensions, times outside the domain, or bad ``damping``.
    ComputationError
        When the keyframe conditions cannot be eliminated.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, Rigidity, interpolate, optimize
    >>> keys = Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]], [[-1, 0], [0, -1]]])
    >>> start = interpolate(keys).insert_knots([0.5, 1.5])
    >>> result = optimize(start, keys, Rigidity(order=1))
    >>> result.converged, result.value < 0.01 * result.initial_value
    (True, True)
    >>> bool(np.allclose(result.motion([0, 1, 2]), keys.matrices, atol=1e-12))
    True
    """
    max_iter = check_positive_int(max_iter, "max_iter")
    if not (0.0 < damping <= 1.0):
        raise InputError(f"Expected `damping` in (0, 1], got {damping!r}.")
    if not (tol >= 0.0):
        raise InputError(f"Expected a non-negative `tol`, got {tol!r}.")
    if not isinstance(keyframes, Keyframes):
        raise InputError(f"Expected `keyframes` to be Keyframes, got {type(keyframes).__name__}.")
    problem = ReducedProblem(motion, keyframes.resolved(times), objective)
    with threadpool_limits(limits=1, user_api="blas"):
        return _newton(problem, max_iter, tol, damping)


def _polyval(c: np.ndarray, alpha):
    """c1 α + c2 α² + c3 α³ + c4 α⁴."""
    return alpha * (c[0] + alpha * (c[1] + alpha * (c[2] + alpha * c[3])))


# How far past the damped Newton step the exact line search may go: a shifted
# (conservative) model in a region of negative curvature asks for too short a step.
_EXTRAPOLATION = 16.0


def _line_search(line: np.ndarray, slope: float, damping: float, extrapolate: bool):
    """Step length along the Newton direction from the exact change polynomial.

    The change f(C + αδ) − f(C) is a known quartic in α, so the search is
    exact: among the damped step, its halvings and the quartic's stationary
    points below it — or, when the Hessian had to be shifted
    (``extrapolate``), below 16 times it, since the shifted model then asks
    for too short a step — the one with the largest Armijo decrease, except
    that the damped step is kept when it gives 90 % of that. Near the optimum
    that is the plain Newton step.

    Returns the step factor and the change, or (None, None) when no step
    length gives an Armijo decrease.
    """
    roots = np.roots([4 * line[3], 3 * line[2], 2 * line[1], line[0]]) if np.any(line[1:]) else np.array([])
    real = roots[np.isreal(roots)].real if roots.size else roots
    reach = _EXTRAPOLATION * damping if extrapolate else damping
    stationary = real[(real > 0) & (real <= reach)]
    candidates = np.concatenate([[damping], stationary, damping * 0.5 ** np.arange(1, 60)])
    values = _polyval(line, candidates)
    ok = values <= 1e-4 * candidates * slope
    if not np.any(ok):
        return None, None
    best = int(np.argmin(np.where(ok, values, np.inf)))
    if ok[0] and values[0] <= 0.9 * values[best]:
        best = 0  # the damped step gives 90 % of the best decrease: keep Newton's step
    return candidates[best], values[best]


def _regional_step(problem, current, spans_poly, direction, gradient, damping):
    """A step whose length varies along the motion, or None.

    Each span takes the longest of damping·2^-k that gives it an Armijo
    decrease by its own change polynomial; each control point takes the
    shortest step of the spans it touches. The mixed step is kept only if it
    is a descent step for the whole objective.
    """
    grid = damping * 0.5 ** np.arange(0, 30)
    c = spans_poly.T[:, :, None]  # (4, S, 1)
    values = grid * (c[0] + grid * (c[1] + grid * (c[2] + grid * c[3])))  # (S, G)
    slope = spans_poly[:, 0:1]
    fine = (values <= 1e-4 * grid * slope) | (slope >= 0)
    first = np.where(fine.any(axis=1), np.argmax(fine, axis=1), grid.size - 1)
    span_alpha = grid[first]
    p = current.degree
    spans = _bspline.nonempty_spans(current.knots, p)
    control_alpha = np.full(current.coefficients.shape[0], damping)
    for a in range(p + 1):
        np.minimum.at(control_alpha, spans - p + a, span_alpha)
    if np.all(control_alpha == control_alpha[0]):
        return None  # no better than one shared step length
    step = control_alpha[problem.control_points()] * direction
    slope_total = float(gradient @ step)
    if slope_total >= 0:
        return None
    decrease = problem.objective.change(current, problem.full_step(step))
    if decrease <= 1e-4 * slope_total:
        return step, decrease
    return None


def _newton(problem: ReducedProblem, max_iter: int, tol: float, damping: float) -> OptimizationResult:
    x = problem.x0.copy()
    evaluation = problem.evaluate(x)
    history = [evaluation.value]
    grad_history: list[float] = []
    message, converged, iterations = "reached max_iter", False, 0
    while True:
        gradient = evaluation.gradient
        grad_history.append(float(np.linalg.norm(gradient)))
        stop = _stopping_rule(problem, x, gradient, grad_history, tol)
        if stop is not None:
            converged, message = True, stop
            break
        if iterations >= max_iter:
            break
        # At the rounding floor of the line search, call it converged if the gradient fell far enough.
        found = _newton_step(problem, x, evaluation, damping, near=grad_history[-1] <= 1e-6 * grad_history[0])
        if isinstance(found, _Stop):
            converged, message = found.converged, found.message
            break
        step, decrease = found
        x = x + step
        iterations += 1
        evaluation = problem.evaluate(x)
        # The accumulated changes are more accurate than a fresh evaluation near the optimum.
        history.append(float(history[-1] + decrease))
    return OptimizationResult(
        motion=evaluation.motion,
        value=history[-1],
        initial_value=history[0],
        iterations=iterations,
        gradient_norm=grad_history[-1],
        initial_gradient_norm=grad_history[0],
        converged=converged,
        message=message,
        history=tuple(history),
        gradient_history=tuple(grad_history),
    )


def _stopping_rule(problem, x, gradient, grad_history, tol) -> str | None:
    """Why to stop before the next step (converged), or None to go on."""
    gnorm = grad_history[-1]
    if gradient.size == 0 or gnorm <= tol * grad_history[0] or gnorm == 0.0:
        return "reduced gradient below tolerance"
    # What rounding alone leaves in a gradient of this size of problem:
    # the Hessian's scale times the unknowns' scale times a few eps.
    banded = problem.banded_hessian(x)
    noise = 100 * np.finfo(float).eps * float(np.max(np.abs(banded[0]))) * max(1.0, float(np.max(np.abs(x))))
    if gnorm <= noise:
        return "reduced gradient at rounding level"
    return None


class _Stop(NamedTuple):
    message: str
    converged: bool


def _newton_step(problem, x, evaluation, damping, near: bool) -> tuple[np.ndarray, float] | _Stop:
    """(step, decrease) of one damped Newton step, or why there is none."""
    try:
        factor, shifted = _locally_shifted_cholesky(problem.banded_hessian(x))
    except la.LinAlgError:
        return _Stop("the Hessian could not be made positive definite", False)
    gradient = evaluation.gradient
    direction = -la.cho_solve_banded((factor, True), gradient, check_finite=False)
    slope = float(gradient @ direction)
    if -slope <= np.finfo(float).eps * abs(evaluation.value):
        # The decrease still to be had is below the rounding of the value itself.
        return _Stop("Newton decrement at rounding level", True)
    current = evaluation.motion
    spans_poly = problem.objective.step_polynomial(current, problem.full_step(direction))
    alpha, decrease = _line_search(spans_poly.sum(axis=0), slope, damping, extrapolate=shifted > 0)
    step = None if alpha is None else alpha * direction
    if alpha is None or alpha < damping:
        # Some region wants a shorter step than the others: try damping
        # region by region before settling for the shared step length.
        regional = _regional_step(problem, current, spans_poly, direction, gradient, damping)
        if regional is not None and (decrease is None or regional[1] < decrease):
            step, decrease = regional
    if step is None:
        return _Stop("line search found no decrease (rounding floor)", near)
    return step, decrease
