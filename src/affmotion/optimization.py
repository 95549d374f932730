"""Constraint-keeping Newton iteration (paper Section 4.3–4.4).

The interpolation conditions are eliminated (:mod:`affmotion.constraints`), so
every iterate meets the keyframes to rounding error. On the free unknowns the
exact Hessian gives Newton's quadratic convergence near the optimum; away from
it the Hessian may be indefinite and is shifted by a multiple of the identity
until its banded Cholesky factorisation succeeds (Levenberg–Marquardt), and a
backtracking line search makes sure the value never increases.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike
from scipy.linalg import lapack
from threadpoolctl import threadpool_limits

from . import _bspline
from ._validation import check_positive_int
from .constraints import InterpolationConstraints
from .errors import InputError
from .keyframes import Keyframes
from .motion import AffineSplineMotion
from .objectives import Assembly, Objective
from .parameterization import resolve_times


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


def _entry_mask(objective: Objective, dim: int) -> np.ndarray:
    columns = objective.active_columns(dim)
    return np.tile(columns, dim)  # entries (r, c) in C order


def _keyframe_times(keyframes: Keyframes, times: ArrayLike | str | None, motion: AffineSplineMotion) -> np.ndarray:
    t = resolve_times(keyframes, times)
    lo, hi = motion.domain
    if t[0] < lo - 1e-12 * max(1, abs(lo)) or t[-1] > hi + 1e-12 * max(1, abs(hi)):
        raise InputError(
            f"The keyframe times [{t[0]:g}, {t[-1]:g}] lie outside the motion's domain [{lo:g}, {hi:g}]; "
            "pass the `times` the motion was built with."
        )
    return np.clip(t, lo, hi)


def _check_continuity(motion: AffineSplineMotion, objective: Objective) -> None:
    needed = objective.continuity()
    interior = motion.knots[motion.degree + 1 : -motion.degree - 1]
    if interior.size == 0:
        return
    values, counts = np.unique(interior, return_counts=True)
    worst = int(np.argmax(counts))
    smoothness = motion.degree - int(counts[worst])
    if smoothness < needed:
        raise InputError(
            f"The objective needs a C{needed} motion, but at the knot {values[worst]:g} (multiplicity "
            f"{counts[worst]}, degree {motion.degree}) the motion is only C{smoothness}: there the integral "
            "has a part the knot spans do not see. Use a higher degree or simpler knots"
            + (" (degree 1 suits R, order=1, only)." if motion.degree == 1 else ".")
        )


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
        On mismatched dimensions, times outside the domain, bad ``damping``,
        or keyframe conditions that cannot be eliminated.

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
    if not isinstance(motion, AffineSplineMotion):
        raise InputError(f"Expected `motion` to be an AffineSplineMotion, got {type(motion).__name__}.")
    if not isinstance(keyframes, Keyframes):
        raise InputError(f"Expected `keyframes` to be Keyframes, got {type(keyframes).__name__}.")
    if not isinstance(objective, Objective):
        raise InputError(f"Expected `objective` to be an Objective, got {type(objective).__name__}.")
    if keyframes.dim != motion.dim:
        raise InputError(f"The keyframes are in R^{keyframes.dim}, the motion in R^{motion.dim}.")
    objective.validate(motion.dim)
    max_iter = check_positive_int(max_iter, "max_iter")
    if not (0.0 < damping <= 1.0):
        raise InputError(f"Expected `damping` in (0, 1], got {damping!r}.")
    if not (tol >= 0.0):
        raise InputError(f"Expected a non-negative `tol`, got {tol!r}.")
    _check_continuity(motion, objective)
    t = _keyframe_times(keyframes, times, motion)
    n, d, cols = motion.coefficients.shape
    D = d * cols
    targets = keyframes.coefficients.reshape(len(keyframes), D)
    constraints = InterpolationConstraints(motion.knots, motion.degree, t, targets, _entry_mask(objective, d))
    base = constraints.project(motion.coefficients.reshape(n, D))

    with threadpool_limits(limits=1, user_api="blas"):
        return _newton(motion, constraints, base, objective, max_iter, tol, damping)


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


def _regional_step(current, objective, constraints, spans_poly, direction, gradient, damping):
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
    motion = current
    p = motion.degree
    spans = _bspline.nonempty_spans(motion.knots, motion.degree)
    control_alpha = np.full(constraints.n, damping)
    for a in range(p + 1):
        np.minimum.at(control_alpha, spans - p + a, span_alpha)
    if np.all(control_alpha == control_alpha[0]):
        return None  # no better than one shared step length
    step = control_alpha[constraints.free][:, None] * direction
    slope_total = float(gradient.ravel() @ step.ravel())
    if slope_total >= 0:
        return None
    n, d, cols = motion.coefficients.shape
    full = constraints.step(step).reshape(n, d, cols)
    decrease = objective.change(motion, full)
    if decrease <= 1e-4 * slope_total:
        return step, decrease
    return None


def _newton(start, constraints, base, objective, max_iter, tol, damping) -> OptimizationResult:
    n, d, cols = start.coefficients.shape
    free = constraints.free_values(base)
    current = start.with_coefficients(constraints.coefficients(free, base).reshape(n, d, cols))
    entries = np.flatnonzero(constraints.active)
    acc = Assembly(current, entries=entries)
    objective.assemble(acc, 1.0)
    value = acc.value
    history = [value]
    grad_history: list[float] = []
    message = "reached max_iter"
    converged = False
    iterations = 0
    while True:
        gradient = constraints.reduce_gradient(acc.gradient.reshape(n, -1))
        gnorm = float(np.linalg.norm(gradient))
        grad_history.append(gnorm)
        if gradient.size == 0 or gnorm <= tol * grad_history[0] or gnorm == 0.0:
            converged, message = True, "reduced gradient below tolerance"
            break
        banded, _ = constraints.reduce_hessian(acc.blocks)
        # What rounding alone leaves in a gradient of this size of problem:
        # the Hessian's scale times the unknowns' scale times a few eps.
        noise = 100 * np.finfo(float).eps * float(np.max(np.abs(banded[0]))) * max(1.0, float(np.max(np.abs(free))))
        if gnorm <= noise:
            converged, message = True, "reduced gradient at rounding level"
            break
        if iterations >= max_iter:
            break
        try:
            factor, shifted = _locally_shifted_cholesky(banded)
        except la.LinAlgError:
            message = "the Hessian could not be made positive definite"
            break
        g = gradient.ravel()
        direction = -la.cho_solve_banded((factor, True), g, check_finite=False).reshape(free.shape)
        slope = float(g @ direction.ravel())
        if -slope <= np.finfo(float).eps * abs(value):
            # The Newton decrement: the decrease still to be had is below the
            # rounding of the value itself.
            converged, message = True, "Newton decrement at rounding level"
            break
        full_step = constraints.step(direction).reshape(n, d, cols)
        spans_poly = objective.step_polynomial(current, full_step)
        line = spans_poly.sum(axis=0)
        alpha, decrease = _line_search(line, slope, damping, extrapolate=shifted > 0)
        step = None if alpha is None else alpha * direction
        if alpha is None or alpha < damping:
            # Some region wants a shorter step than the others: try damping
            # region by region before settling for the shared step length.
            regional = _regional_step(current, objective, constraints, spans_poly, direction, gradient, damping)
            if regional is not None and (decrease is None or regional[1] < decrease):
                step, decrease = regional
        if step is None:
            message = "line search found no decrease (rounding floor)"
            converged = gnorm <= 1e-6 * grad_history[0]
            break
        free = free + step
        iterations += 1
        current = start.with_coefficients(constraints.coefficients(free, base).reshape(n, d, cols))
        acc = Assembly(current, entries=entries)
        objective.assemble(acc, 1.0)
        # The accumulated changes are more accurate than a fresh evaluation near the optimum.
        value = float(history[-1] + decrease)
        history.append(value)
    return OptimizationResult(
        motion=current,
        value=value,
        initial_value=history[0],
        iterations=iterations,
        gradient_norm=grad_history[-1],
        initial_gradient_norm=grad_history[0],
        converged=converged,
        message=message,
        history=tuple(history),
        gradient_history=tuple(grad_history),
    )
