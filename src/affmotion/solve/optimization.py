"""Constraint-keeping Newton iteration (paper Section 4.3–4.4).

The interpolation conditions are eliminated (:class:`~affmotion.ReducedProblem`),
so every iterate meets the keyframes to rounding error. The first three steps
use the Gauss–Newton Hessian, the others the exact one, whose quadratic
convergence near the optimum is the point of the method. Every control point
has its own Levenberg–Marquardt damping, kept from step to step: it rises
where the banded Cholesky factorisation (:mod:`affmotion._kernel.banded`) meets a
pivot that is not positive and where the quartic along the step shows the
quadratic model was poor, and falls to zero where the model is good, so a few
hard regions never slow down the others. Along the step the objective is a
known quartic, so the line search is exact: the damped Newton step, a
stationary point of the quartic or a halving, whichever decreases most (by
Armijo's rule). When a short shared step would hold everything back, the step
is solved again with more damping where the model was poor, each control point
may take the step length its own spans accept, and the step continues along
the downhill directions of negative curvature of the shifted regions. The
value never increases; the iteration stops at the rounding level of the
gradient or the Newton decrement, when an undamped exact Newton step that the
quartic confirms span by span has a decrement (the decrease still to be had)
below ``tol / 10`` of the value, or when five steps change the value by less
than 5e-9 relative.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits

from .._kernel import bspline as _bspline
from .._kernel.banded import shifted_cholesky
from .._validation import check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from ..objectives.base import Objective
from .problem import ReducedProblem

__all__ = ["Iteration", "OptimizationResult", "optimize"]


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


class Iteration(NamedTuple):
    """Where a Newton iteration stands, as :func:`optimize` reports it to its ``callback``.

    Attributes
    ----------
    iteration : int
        Newton steps taken so far: 0 for the start.
    max_iter : int
        The budget of steps.
    value : float
        The objective now.
    gradient_norm : float
        Norm of the reduced gradient now.
    """

    iteration: int
    max_iter: int
    value: float
    gradient_norm: float


def optimize(
    motion: AffineSplineMotion,
    keyframes: Keyframes,
    objective: Objective,
    *,
    times: ArrayLike | str | None = None,
    max_iter: int = 50,
    tol: float = 1e-10,
    damping: float = 1.0,
    callback: Callable[[Iteration], None] | None = None,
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
        initial value, when the Newton decrement reaches rounding level, or
        when the quadratic model is confirmed (exact Hessian, no damping, the
        full step accepted) and half the Newton decrement, the decrease still
        to be had, is below ``tol / 10`` of the value: the step it would take
        changes only the 11th digit (``tol=0`` turns this off).
    damping : float, default 1.0
        The paper's λ in (0, 1]: the first step length tried by the line search.
    callback : callable, optional
        Called with an :class:`Iteration` at the start and after every Newton
        step (progress displays); it costs nothing the iteration does not
        compute anyway.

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
        return _newton(problem, max_iter, tol, damping, callback)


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


class _Damping:
    """Levenberg–Marquardt damping μ per control point, kept from one Newton iteration to the next.

    The Hessian gets ``μ · |H_ii|`` on its diagonal, control point by control
    point. Where the factorisation meets a pivot that is not positive, the
    shift there grows (×4, from 1e-5) until it is; after each step, a region
    whose quadratic model predicted its actual change well (the quartic's
    c1 + c2 against c1 + … + c4, span by span) has μ divided by 10, and μ
    below 1e-6 becomes 0 — the exact Newton step, and quadratic convergence,
    come back there — while a region whose model was poor gets max(4 μ, 1e-5).
    A few hard regions thus never slow down the others.
    """

    # OFF: below 1e-4 the damping came off too early at M = 10 000 (three knots per interval: 37 steps
    # in the last stage, 28 with 1e-6), where hard regions fell back to indefinite and were damped again.
    FLOOR, GROW, SHRINK, OFF, RETRY = 1e-5, 4.0, 0.1, 1e-6, 16.0

    def __init__(self, problem: ReducedProblem) -> None:
        self.owner = problem.control_points()  # control point of each unknown
        self.mu = np.zeros(problem.constraints.n)
        self.shifted = np.zeros(self.owner.size, dtype=bool)  # the unknowns it shifted

    def factor(self, banded: np.ndarray) -> tuple[np.ndarray, bool]:
        """Cholesky factor of the damped Hessian, and whether it was damped at all."""
        diag = np.abs(banded[0])
        scale = np.maximum(diag, 1e-12 * float(diag.max(initial=0.0)) + np.finfo(float).tiny)
        factor, tau, _ = shifted_cholesky(banded, self.mu[self.owner] * scale, self.FLOOR * scale)
        # What the factorisation had to add stays until the model says it is not needed.
        np.maximum.at(self.mu, self.owner, tau / scale)
        self.shifted = tau > 0
        return factor, bool(np.any(tau))

    @staticmethod
    def poor_spans(spans_poly: np.ndarray) -> np.ndarray:
        """Spans whose quadratic model (c1 + c2) missed their actual change by more than a quarter."""
        model = spans_poly[:, 0] + spans_poly[:, 1]
        error = np.abs(spans_poly[:, 2] + spans_poly[:, 3])
        # A span whose change is a negligible part of the whole cannot hold the step back.
        return (error > 0.25 * np.abs(model)) & (error > 1e-6 * float(np.abs(model).sum()))

    def _control_points(self, current: AffineSplineMotion, spans: np.ndarray) -> np.ndarray:
        p = current.degree
        marked = np.zeros(self.mu.size, dtype=bool)
        for a in range(p + 1):
            marked[spans - p + a] = True
        return marked

    def tighten(self, current: AffineSplineMotion, poor: np.ndarray) -> None:
        """Raise μ where the model was poor, for another try at this iteration's step."""
        spans = _bspline.nonempty_spans(current.knots, current.degree)[poor]
        bad = self._control_points(current, spans)
        self.mu[bad] = np.maximum(self.RETRY * self.mu[bad], self.FLOOR * self.RETRY)

    def update(self, current: AffineSplineMotion, poor: np.ndarray) -> None:
        """After a step: μ shrinks where the model was good and grows where it was poor."""
        spans = _bspline.nonempty_spans(current.knots, current.degree)[poor]
        bad = self._control_points(current, spans)
        self.mu = np.where(bad, np.maximum(self.GROW * self.mu, self.FLOOR), self.SHRINK * self.mu)
        self.mu[self.mu < self.OFF] = 0.0


def _newton(
    problem: ReducedProblem,
    max_iter: int,
    tol: float,
    damping: float,
    callback: Callable[[Iteration], None] | None,
    gauss_newton_steps: int | None = None,
) -> OptimizationResult:
    """The iteration of :func:`optimize` on a problem; fewer ``gauss_newton_steps`` (default 3) suit a
    start known to be near the optimum (:class:`~affmotion.EditSession`), where the exact Hessian converges faster."""
    gauss_newton_steps = _GAUSS_NEWTON if gauss_newton_steps is None else gauss_newton_steps
    x = problem.x0.copy()
    evaluation = problem.evaluate(x, gauss_newton=gauss_newton_steps > 0)
    history = [evaluation.value]
    grad_history: list[float] = []
    message, converged, iterations = "reached max_iter", False, 0
    regions = _Damping(problem)
    while True:
        gradient = evaluation.gradient
        grad_history.append(float(np.linalg.norm(gradient)))
        if callback is not None:
            callback(Iteration(iterations, max_iter, history[-1], grad_history[-1]))
        gauss_newton = iterations < gauss_newton_steps
        stop = _stopping_rule(problem, x, gradient, grad_history, history, tol, gauss_newton)
        if stop is not None:
            converged, message = stop.converged, stop.message
            break
        if iterations >= max_iter:
            break
        found = _newton_step(problem, x, evaluation, damping, regions, gauss_newton, tol)
        if isinstance(found, _Stop):
            # At the rounding floor of the line search, call it converged if the gradient fell far enough.
            converged, message = found.converged or grad_history[-1] <= 1e-6 * grad_history[0], found.message
            break
        step, decrease = found
        x = x + step
        iterations += 1
        evaluation = problem.evaluate(x, gauss_newton=iterations < gauss_newton_steps)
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


class _Stop(NamedTuple):
    message: str
    converged: bool


def _stopping_rule(problem, x, gradient, grad_history, history, tol, gauss_newton) -> _Stop | None:
    """Why to stop before the next step, or None to go on."""
    gnorm = grad_history[-1]
    if gradient.size == 0 or gnorm <= tol * grad_history[0] or gnorm == 0.0:
        return _Stop("reduced gradient below tolerance", True)
    # What rounding alone leaves in a gradient of this size of problem:
    # the Hessian's scale times the unknowns' scale times a few eps.
    banded = problem.banded_hessian(x, gauss_newton)
    noise = 100 * _EPS * float(np.max(np.abs(banded[0]))) * max(1.0, float(np.max(np.abs(x))))
    if gnorm <= noise:
        return _Stop("reduced gradient at rounding level", True)
    # Steps that change only the 10th digit of the value are not worth taking: at a degenerate minimum
    # (a bound that is attained, a flat valley) Newton converges only linearly, and the value is
    # what the user asked for.
    if len(history) > _STALL and history[-1 - _STALL] - history[-1] <= _STALL_DIGITS * abs(history[-1]):
        return _Stop(f"value converged to 9 digits ({_STALL} steps changed it less)", True)
    return None


_EPS = np.finfo(float).eps
_STALL, _STALL_DIGITS = 5, 5e-9
# Steps with the Gauss–Newton Hessian (positive semidefinite: no shift needed) before the exact one.
_GAUSS_NEWTON = 3
# Stop when the Newton decrement says less than this times tol of the value is left.
_DECREMENT = 0.1
# Solves again with more damping where the model was poor, per Newton step.
_RETRIES = 3


def _newton_step(problem, x, evaluation, damping, regions: _Damping, gauss_newton: bool, tol: float = 0.0):
    """(step, decrease) of one damped Newton step, or a _Stop saying why there is none.

    Where the quartic along the step says that a region's quadratic model was
    poor, that region's damping is raised and the step solved again (a
    factorisation and a step polynomial, no new assembly), a few times at
    most: hard regions then take short steps of their own, and the others the
    full Newton step.
    """
    banded = problem.banded_hessian(x, gauss_newton)
    gradient = evaluation.gradient
    current = evaluation.motion
    for attempt in range(_RETRIES + 1):
        try:
            factor, shifted = regions.factor(banded)
        except la.LinAlgError:
            return _Stop("the Hessian could not be made positive definite", False)
        direction = -la.cho_solve_banded((factor, True), gradient, check_finite=False)
        slope = float(gradient @ direction)
        if -slope <= _EPS * abs(evaluation.value):
            # The decrease still to be had is below the rounding of the value itself; with a damped
            # Hessian that says less about the undamped one, so only then is it convergence.
            return _Stop("Newton decrement at rounding level", not (shifted or gauss_newton))
        spans_poly = problem.objective.step_polynomial(current, problem.full_step(direction))
        poor = regions.poor_spans(spans_poly)
        alpha, decrease = _line_search(spans_poly.sum(axis=0), slope, damping, extrapolate=shifted)
        if (
            attempt == 0
            and not (shifted or gauss_newton or poor.any())
            and alpha == damping
            and -0.5 * slope <= _DECREMENT * tol * abs(evaluation.value)
        ):
            # An undamped exact Newton step that the quartic confirms span by span: the model is
            # quadratic here, and half the Newton decrement, -slope / 2, is the decrease still to
            # be had. Once that is far below the value's tolerance, the step is not worth taking.
            return _Stop("Newton decrement below tolerance (the value is converged)", True)
        if (alpha is not None and alpha >= 0.5 * damping) or not poor.any() or attempt == _RETRIES:
            break
        regions.tighten(current, poor)
    regions.update(current, poor)
    step = None if alpha is None else alpha * direction
    if alpha is None or alpha < damping:
        # Some region wants a shorter step than the others: try damping
        # region by region before settling for the shared step length.
        regional = _regional_step(problem, current, spans_poly, direction, gradient, damping)
        if regional is not None and (decrease is None or regional[1] < decrease):
            step, decrease = regional
    if step is None:
        return _Stop("line search found no decrease (rounding floor)", False)
    if regions.shifted.any() and not gauss_newton and (alpha is None or alpha < damping):
        # Only where the shift held the step back: near the optimum Newton's own step is the one to take.
        step, decrease = _negative_curvature(problem, x, step, decrease, banded, regions.shifted, gradient)
    return step, decrease


# Shifted regions larger than this many unknowns are left out of the dense eigenproblems.
_CURVATURE_LIMIT = 600


def _negative_curvature(problem, x, step, decrease, banded, shifted, gradient):
    """The step, continued along the directions of negative curvature of the shifted regions.

    Where the exact Hessian is indefinite, the shift turns Newton's step into
    something like steepest descent, which crawls. In each shifted region (the
    shifted unknowns, split where they are more than a bandwidth apart), the
    eigenvectors of the Hessian restricted to it with negative eigenvalues are
    directions along which the objective falls at second order; the exact
    quartic along their sum (each turned downhill, weighted by its curvature)
    gives the best multiple to add, if it decreases the objective at all.
    """
    u = banded.shape[0] - 1
    unknowns = np.flatnonzero(shifted)
    direction = np.zeros_like(x)
    for region in np.split(unknowns, np.flatnonzero(np.diff(unknowns) > u) + 1):
        if 0 < region.size <= _CURVATURE_LIMIT:
            direction[region] = _downhill_curvature(banded, region, gradient[region])
    if not np.any(direction):
        return step, decrease
    line = problem.line_polynomial(x + step, direction).sum(axis=0)
    if not np.any(line[1:]):
        return step, decrease
    roots = np.roots([4 * line[3], 3 * line[2], 2 * line[1], line[0]])
    roots = roots[np.isreal(roots)].real
    if roots.size == 0:
        return step, decrease
    changes = _polyval(line, roots)
    best = int(np.argmin(changes))
    if changes[best] < 0:
        return step + roots[best] * direction, decrease + float(changes[best])
    return step, decrease


def _downhill_curvature(banded: np.ndarray, region: np.ndarray, gradient: np.ndarray) -> np.ndarray:
    """Σ ± sqrt(λ_k / λ_min) z_k over the negative eigenpairs of H restricted to ``region`` (zeros if none)."""
    u = banded.shape[0] - 1
    offset = region[:, None] - region[None, :]
    inside = (offset >= 0) & (offset <= u)
    dense = np.zeros((region.size, region.size))
    dense[inside] = banded[offset[inside], np.broadcast_to(region[None, :], offset.shape)[inside]]
    dense = np.tril(dense) + np.tril(dense, -1).T
    values, vectors = np.linalg.eigh(dense)
    negative = values < -1e-10 * np.abs(values).max(initial=0.0)
    if not negative.any():
        return np.zeros(region.size)
    signs = -np.sign(gradient @ vectors[:, negative])
    signs[signs == 0] = 1.0
    return vectors[:, negative] @ (signs * np.sqrt(values[negative] / values[negative].min()))
