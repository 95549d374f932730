"""The paper's whole pipeline: interpolate, refine, optimise (Sections 4.2–5).

Start from the C2 interpolant (or, for two keyframes, the linear Bézier
motion), add freedom step by step — knots into every keyframe interval, then
degrees — and re-optimise after each step from where the last one ended.
Raising the energy weight gradually afterwards is the paper's continuation
for FIG. 5.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._kernel import bspline as _bspline
from .._validation import check_array, check_choice, check_keyframe_values, check_number, check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from ..objectives.base import Objective
from ..objectives.energy import Energy, unit_cube_corners
from ..objectives.rigidity import Rigidity
from .interpolation import interpolate
from .problem import MAX_DEGREE
from .rigid_mode import minimize_rigid
from .stages import DistortionResult, NewtonProgress, Stage, Stages

__all__ = [
    "DEFAULT_MAX_ITER",
    "DEFAULT_TARGET_RATIO",
    "INSERTIONS",
    "MAX_KNOTS",
    "MAX_KNOTS_PER_INTERVAL",
    "MAX_ONE_BY_ONE",
    "REFINEMENTS",
    "DistortionResult",
    "NewtonProgress",
    "Stage",
    "minimize_distortion",
]

REFINEMENTS = ("uniform", "adaptive", "maximum", "none")
INSERTIONS = ("all", "one")

DEFAULT_TARGET_RATIO = 1.01
"""The ratio value / lower bound the default call refines to (``target_ratio="auto"``). A fixed knot count loses
to Shoemake–Duff's polar interpolation on keyframes with large rotations (one knot per interval: in 58 of 80
random 2D/3D sets, by up to 3.4x); within 1 % of the bound no set of the randomised test loses to polar, matrix
log or componentwise interpolation (tests/test_defaults.py; its cost over the one-knot call: bench.py's table 7)."""

DEFAULT_MAX_ITER = 200
"""Newton steps per stage at most, by default. Most stages converge in 3–30; a stage whose minimum is
degenerate (the bound nearly attained, a flat valley after the certificate's knots) converges only linearly:
fig4 with R at the default target needs 70 in its last round, which 50 cut short as "not converged"."""

MAX_KNOTS_PER_INTERVAL = 64
"""Rounds of refinement at most: each is a Newton run on the whole motion, so the work grows as the square of
the rounds (64 on three keyframes: 7 s), while the ratio to the lower bound stops improving long before (fig3's
first three keyframes: 1.00005 at 8, 1.000004 at 16, 1.0000005 at 32)."""

MAX_KNOTS = 100_000
"""Interior knots at most (``(M - 1) * knots_per_interval``, or ``max_knots``): memory grows by about 18 KiB a
knot (10 000 keyframes at 3 knots per interval, 30 000 knots: 0.5 GiB)."""

MAX_ONE_BY_ONE = 256
"""Knots at most with ``insert="one"``: a Newton run per knot on the whole motion, quadratic in their number
(200 knots: 40 s)."""


def _bisection_order(count: int) -> list[int]:
    # The sub-interval positions j/(count+1), middle ones first, so that the
    # intermediate rounds are spread out too.
    return sorted(range(1, count + 1), key=lambda j: (abs(j / (count + 1) - 0.5), j))


_SAMPLES = 128


def _interval_samples(times: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """Uniform samples of each keyframe interval, shape (I, _SAMPLES)."""
    lo, hi = times[intervals], times[intervals + 1]
    return lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, _SAMPLES)


def _equidistributed_knots(
    motion: AffineSplineMotion, objective: Objective, times: np.ndarray, count: int
) -> np.ndarray:
    """Knots that split every keyframe interval into parts of equal distortion.

    The parts carry equal shares of ∫ sqrt(integrand), so the knots crowd
    where the motion distorts most without piling up at a single maximum.

    Returns
    -------
    knots : ndarray, shape (M-1, count)
    """
    x = _interval_samples(times, np.arange(times.size - 1))
    density = np.sqrt(np.maximum(objective.integrand(motion, x.ravel()).reshape(x.shape), 0.0))
    # A floor keeps flat (rigid) stretches from collapsing the quantiles.
    density += 1e-3 * density.mean(axis=1, keepdims=True) + np.finfo(float).tiny
    mass = np.concatenate(
        [np.zeros((x.shape[0], 1)), np.cumsum(0.5 * (density[:, 1:] + density[:, :-1]) * np.diff(x), axis=1)], axis=1
    )
    mass /= mass[:, -1:]
    targets = np.arange(1, count + 1) / (count + 1)
    rows = np.arange(x.shape[0])[:, None]
    right = np.clip((mass[:, :, None] < targets).sum(axis=1), 1, _SAMPLES - 1)  # (I, count)
    m0, m1 = mass[rows, right - 1], mass[rows, right]
    x0, x1 = x[rows, right - 1], x[rows, right]
    return x0 + (x1 - x0) * (targets - m0) / np.where(m1 > m0, m1 - m0, 1.0)


def _maximum_knots(
    motion: AffineSplineMotion, objective: Objective, times: np.ndarray, intervals: np.ndarray
) -> np.ndarray:
    """Where the integrand is largest on each interval (the paper's rule), away from knots.

    Samples within a quarter of a knot span of a knot are passed over: a knot
    there would add little freedom. One parabolic step refines the best sample.
    """
    x = _interval_samples(times, intervals)
    values = objective.integrand(motion, x.ravel()).reshape(x.shape)
    breaks = motion.breakpoints
    span = np.clip(np.searchsorted(breaks, x, side="right") - 1, 0, breaks.size - 2)
    lo, hi = breaks[span], breaks[span + 1]
    margin = 0.25 * (hi - lo)
    allowed = (x - lo > margin) & (hi - x > margin)
    masked = np.where(allowed, values, -np.inf)
    j = np.clip(np.argmax(masked, axis=1), 1, _SAMPLES - 2)
    rows = np.arange(x.shape[0])
    y0, y1, y2 = masked[rows, j - 1], masked[rows, j], masked[rows, j + 1]
    h = x[:, 1] - x[:, 0]
    curvature = y0 - 2 * y1 + y2
    ok = np.isfinite(curvature) & (curvature < 0)
    shift = np.where(ok, 0.5 * h * (y0 - y2) / np.where(ok, curvature, 1.0), 0.0)
    return x[rows, j] + np.clip(shift, -h, h)


def minimize_distortion(
    keyframes: Keyframes,
    objective: Objective | None = None,
    *,
    degree: int = 3,
    times: ArrayLike | str | None = None,
    bc: str = "natural",
    refine: str = "uniform",
    knots_per_interval: int | None = None,
    insert: str = "all",
    elevate: int | None = None,
    energy: Sequence[float] | None = None,
    energy_points: ArrayLike | None = None,
    energy_masses: ArrayLike | None = None,
    max_iter: int = DEFAULT_MAX_ITER,
    tol: float = 1e-10,
    damping: float = 1.0,
    target_ratio: float | str | None = "auto",
    max_knots: int | None = None,
    callback: Callable[[Stage], None] | None = None,
    on_iteration: Callable[[NewtonProgress], None] | None = None,
    rigid: bool = False,
) -> DistortionResult:
    """Interpolate keyframes by a low-distortion affine spline motion.

    Parameters
    ----------
    keyframes : Keyframes
        M >= 2 keyframes in R^d.
    objective : Objective, optional
        What to minimise; default ``Rigidity(order=2)`` (R*).
    degree : int, default 3
        For M >= 3: the (odd) degree of the interpolating start. For M = 2:
        the degree of the Bézier motion, reached by elevating the linear one
        a degree at a time with Newton after each (FIG. 1, 2).
    times : array-like, shape (M,), or {"uniform", "chord", "centripetal"}, optional
        Keyframe parameters; default ``keyframes.times``, else uniform.
    bc : {"natural", "not-a-knot", "clamped"}, default "natural"
        End conditions of the interpolating start.
    refine : {"uniform", "adaptive", "none"}, default "uniform"
        Where new knots go. ``"uniform"``: after the last round every keyframe
        interval is split into ``knots_per_interval + 1`` equal parts.
        ``"adaptive"``: the parts carry equal shares of ∫ sqrt(integrand) of
        the start's objective, so knots gather where it distorts most. No
        placement beats uniform on every input (measured on random 2D and 3D
        keyframes, either wins about half the time), so ``"adaptive"`` also
        runs the uniform rounds and keeps the better result: never worse than
        uniform with the same knots, at twice the work.
        ``"maximum"``: each round puts a knot where the objective's integrand
        is largest on the interval, away from existing knots — the paper's
        literal rule (Section 4.2), kept as it is (often worse than uniform).
        ``"none"``: no knots (the interpolant, then elevation if asked).
    knots_per_interval : int, optional
        Rounds of refinement; each inserts one knot into every keyframe interval
        (default 1, then the certificate's rounds of ``target_ratio="auto"``;
        given, it fixes the knots unless ``target_ratio`` is given too).
        Ignored for M = 2. At most 64 (:data:`MAX_KNOTS_PER_INTERVAL`), and at
        most 100 000 interior knots in all (:data:`MAX_KNOTS`): beyond, the work
        or the memory is out of all proportion, and an ``InputError`` says so
        before any work.
    insert : {"all", "one"}, default "all"
        ``"all"``: a round inserts its knots together, then Newton — cost linear
        in M. ``"one"``: one knot at a time with Newton after each (the
        paper's FIG. 3 procedure; fine for a handful of keyframes, quadratic for many:
        at most 256 knots, :data:`MAX_ONE_BY_ONE`).
    elevate : int, optional
        Degrees to add afterwards, one at a time, Newton after each; with
        ``target_ratio`` at most this many, only while the target is missed.
        Default 0, or 2 with an explicit ``target_ratio`` (knots alone stall
        above 1.01 on some keyframes with large rotations, where degree 4 or
        5 gets there, at times only after hundreds of Newton steps).
    energy : sequence of float, optional
        Energy weights w, raised in this order: each stage minimises
        ``objective + w * Energy(energy_points, energy_masses)`` from the last result.
    energy_points : array-like, shape (P, d), optional
        Test points for the energy; default the corners of the unit cube.
    energy_masses : array-like, shape (P,), optional
    max_iter, tol, damping
        Passed to :func:`~affmotion.optimize` for every stage; ``max_iter`` default
        :data:`DEFAULT_MAX_ITER` (200).
    target_ratio : float, "auto" or None, default "auto"
        Refine until value / lower bound <= target_ratio (say 1.01: within 1 %
        of what any interpolating motion can reach). ``"auto"`` (the default):
        :data:`DEFAULT_TARGET_RATIO` when ``knots_per_interval`` is not given,
        else none; and none either for two keyframes or a lower bound of 0
        (rigid keyframes: no spline reaches a ratio there, use ``rigid=True``).
        ``None``: the ``knots_per_interval`` rounds alone. After the
        ``knots_per_interval`` rounds, in each further round every keyframe
        interval whose integral exceeds its share of the lower bound gets its
        knot spans halved, then Newton, until the ratio reaches the target or
        the knot budget is spent; then the degree is raised step by step (see
        ``elevate``) while the target is missed.
        :attr:`DistortionResult.target_reached` says which way it ended.
    max_knots : int, optional
        The budget of interior knots for ``target_ratio``; default 6 per
        keyframe interval (at most 100 000, :data:`MAX_KNOTS`).
    callback : callable, optional
        Called with each :class:`Stage` when it ends (progress reports); with
        ``"adaptive"``, those of the adaptive run.
    on_iteration : callable, optional
        Called with a :class:`NewtonProgress` at the start of every Newton
        stage and after each of its steps (with ``"adaptive"``, of both runs).
    rigid : bool, default False
        Rigid mode for rigid keyframes (:mod:`affmotion.solve.rigid_mode`): a quintic
        motion minimising μ R* + :class:`~affmotion.Smoothness`, μ raised until
        max ‖AᵀA − I‖₂ <= 1e-4, and its rigid projection as
        :attr:`DistortionResult.rigid_motion`. Uses ``times``, ``bc``,
        ``knots_per_interval`` (default 2 here), ``max_iter``, ``tol``, ``damping``,
        ``callback`` and ``on_iteration``; refuses the other options and
        keyframes that are not rotations.

    Returns
    -------
    DistortionResult

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, minimize_distortion
    >>> angles = [0.0, 0.6, 1.5, 2.0]
    >>> linear = [np.diag([1 + a / 2, 1]) @ [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles]
    >>> keys = Keyframes(linear=linear, translation=[[0, 0], [1, 0.5], [2, 0], [3, 1]])
    >>> result = minimize_distortion(keys, knots_per_interval=3)
    >>> [stage.action for stage in result.stages]
    ['interpolate', 'insert 3 knots', 'insert 3 knots', 'insert 3 knots']
    >>> print(f"{result.initial_value:.2f} -> {result.value:.2f}, bound {result.lower_bound:.2f}")
    27.22 -> 16.56, bound 16.55
    """
    if isinstance(keyframes, Keyframes):  # the one policy of every command and function (singular, huge)
        check_keyframe_values(keyframes.linear, keyframes.translation, "keyframes")
    auto = isinstance(target_ratio, str) and target_ratio == "auto"
    if rigid:
        given = dict(objective=objective, elevate=elevate, energy=energy, target_ratio=None if auto else target_ratio)
        given.update(energy_points=energy_points, energy_masses=energy_masses, max_knots=max_knots)
        clash = [k for k, v in given.items() if v is not None]
        clash += [
            k for k, v, d in (("degree", degree, 3), ("refine", refine, "uniform"), ("insert", insert, "all")) if v != d
        ]
        if clash:
            raise InputError(
                f"The rigid mode chooses its objective, degree and refinement itself; drop {', '.join(clash)}."
            )
        return minimize_rigid(
            keyframes,
            times=times,
            bc=bc,
            knots_per_interval=2 if knots_per_interval is None else knots_per_interval,
            max_iter=max_iter,
            tol=tol,
            damping=damping,
            callback=callback,
            on_iteration=on_iteration,
        )
    if auto:
        target_ratio = DEFAULT_TARGET_RATIO if knots_per_interval is None else None
    knots_per_interval = 1 if knots_per_interval is None else knots_per_interval
    options = dict(
        degree=degree,
        times=times,
        bc=bc,
        knots_per_interval=knots_per_interval,
        insert=insert,
        elevate=elevate,
        energy=energy,
        energy_points=energy_points,
        energy_masses=energy_masses,
        max_iter=max_iter,
        tol=tol,
        damping=damping,
        target_ratio=target_ratio,
        max_knots=max_knots,
        on_iteration=on_iteration,
        auto=auto,
    )
    if refine == "adaptive" and knots_per_interval and isinstance(keyframes, Keyframes) and len(keyframes) > 2:
        # Both placements, the better kept (the uniform one without progress reports); the
        # keyframe parameters are worked out once for both.
        keyframes, options["times"] = keyframes.resolved(times), None
        uniform = _minimize(keyframes, objective, refine="uniform", callback=None, run="uniform", **options)
        adaptive = _minimize(keyframes, objective, refine="adaptive", callback=callback, **options)
        return adaptive if adaptive.value < uniform.value else uniform
    return _minimize(keyframes, objective, refine=refine, callback=callback, **options)


def _minimize(
    keyframes,
    objective,
    *,
    degree,
    times,
    bc,
    refine,
    knots_per_interval,
    insert,
    elevate,
    energy,
    energy_points,
    energy_masses,
    max_iter,
    tol,
    damping,
    target_ratio,
    max_knots,
    callback,
    on_iteration,
    auto=False,
    run="",
) -> DistortionResult:
    """:func:`minimize_distortion` with one knot placement."""
    degree = check_positive_int(degree, "degree", minimum=1)
    # The default target raises no degree: elevated stages on keyframes with large rotations can creep along
    # a flat valley for hundreds of Newton steps (not converged), and knots alone already beat the baselines.
    default_elevate = 0 if target_ratio is None or auto else 2
    elevate = default_elevate if elevate is None else check_positive_int(elevate, "elevate")
    objective, keys, weights = _checked(keyframes, objective, degree, elevate, times, refine, insert, energy)
    rounds = check_positive_int(knots_per_interval, "knots_per_interval") if refine != "none" else 0
    _check_work(len(keyframes), rounds, insert)
    target, budget = _target(target_ratio, max_knots, len(keyframes))
    runner = Stages(keys, objective, callback, dict(max_iter=max_iter, tol=tol, damping=damping))
    runner.on_iteration, runner.run_name = on_iteration, run
    work = runner.keyframes  # in the problem's own units; every motion below is too
    started = time.perf_counter()
    if len(work) == 2:
        initial = AffineSplineMotion.bezier(work.coefficients, domain=(work.times[0], work.times[1]))
        runner.record_start(initial, "linear", objective, started)
        motion = initial
        for p in range(2, degree + 1):
            motion = runner.run(motion.elevate_degree(), f"elevate to degree {p}", objective)
    else:
        initial = interpolate(work, degree, bc=bc)
        runner.record_start(initial, "interpolate", objective, started)
        motion = _insert_knots(runner, initial, objective, refine, rounds, insert)
    if auto and target is not None and not (len(work) > 2 and runner.bound(objective)[1] > 0):
        # The default target needs a certificate: none for two keyframes (no knots go in), none
        # worth refining to where the bound is 0 (rigid keyframes: the ratio is infinite on any knots).
        target = None
    if target is not None and len(work) > 2:
        motion = _refine_to_target(runner, motion, objective, target, budget)
    for _ in range(elevate):
        if target is not None and runner.stages[-1].ratio <= target:
            break
        motion = runner.run(motion.elevate_degree(), f"elevate to degree {motion.degree + 1}", objective)
    final = objective
    if weights:
        term = Energy(unit_cube_corners(keys.dim) if energy_points is None else energy_points, energy_masses)
        term.validate(keys.dim)
        for w in weights:
            final = objective + w * term
            motion = runner.run(motion, f"energy weight {w:g}", final)
    return DistortionResult(
        motion=motion if runner.units.identity else runner.units.restore(motion),
        value=float(runner.stages[-1].value),
        initial=initial if runner.units.identity else runner.units.restore(initial),
        initial_value=runner.value(final, initial)[0],
        lower_bound=runner.bound(final)[0],
        stages=tuple(runner.stages),
        objective=final,
        keyframes=keys,
        target_reached=None if target is None else bool(runner.stages[-1].ratio <= target),
    )


def _checked(keyframes, objective, degree, elevate, times, refine, insert, energy):
    """The objective (default R*), the keyframes with their times, and the energy weights; checked."""
    if not isinstance(keyframes, Keyframes):
        raise InputError(f"Expected `keyframes` to be Keyframes, got {type(keyframes).__name__}.")
    objective = Rigidity(order=2) if objective is None else objective
    if not isinstance(objective, Objective):
        raise InputError(f"Expected `objective` to be an Objective, got {type(objective).__name__}.")
    objective.validate(keyframes.dim)
    check_choice(refine, "refine", REFINEMENTS)
    check_choice(insert, "insert", INSERTIONS)
    top = degree + elevate
    if top > MAX_DEGREE:
        raise InputError(f"Expected a final degree (degree + elevate) <= {MAX_DEGREE}, got {top}.")
    weights = [] if energy is None else [float(w) for w in check_array(energy, "energy", ndim=1)]
    if any(w < 0 for w in weights):
        raise InputError("Expected non-negative `energy` weights.")
    if len(keyframes) > 2 and degree - 1 < objective.continuity():
        raise InputError(
            f"The objective needs a C{objective.continuity()} motion; the degree-{degree} interpolant is only "
            f"C{degree - 1} at the keyframes. Use degree >= {objective.continuity() + 1} (3 is the paper's)."
        )
    return objective, keyframes.resolved(times), weights


def _insert_knots(
    runner: Stages, initial: AffineSplineMotion, objective: Objective, refine: str, rounds: int, insert: str
) -> AffineSplineMotion:
    """The rounds of knot insertion, Newton after each group of knots."""
    t = runner.keyframes.times
    objective = runner.normalized(objective)[0]  # knots go where the objective in these units says
    order = _bisection_order(rounds)
    intervals = np.arange(t.size - 1)
    planned = _equidistributed_knots(initial, objective, t, rounds) if refine == "adaptive" and rounds else None
    motion = initial
    for r in range(rounds):
        for group in [intervals] if insert == "all" else [np.array([i]) for i in intervals]:
            if refine == "uniform":
                new = t[group] + (t[group + 1] - t[group]) * (order[r] / (rounds + 1))
            elif refine == "adaptive":
                new = planned[group, order[r] - 1]
            else:
                new = _maximum_knots(motion, objective, t, group)
            action = f"insert {new.size} knots" if insert == "all" else f"insert knot {new[0]:.6g}"
            motion = runner.run(motion.insert_knots(new), action, objective)
    return motion


def _check_work(count: int, rounds: int, insert: str) -> None:
    """Refuse knot counts whose work or memory is out of all proportion (:data:`MAX_KNOTS_PER_INTERVAL`,
    :data:`MAX_KNOTS`, :data:`MAX_ONE_BY_ONE`): said before any work, not after minutes of it."""
    if count <= 2:
        return  # no knots are inserted into a Bézier motion
    knots = (count - 1) * rounds
    if rounds > MAX_KNOTS_PER_INTERVAL:
        raise InputError(
            f"Expected `knots_per_interval` <= {MAX_KNOTS_PER_INTERVAL}, got {rounds}: every round is a Newton run "
            "on the whole motion (the work grows as their square) and the ratio to the lower bound stops "
            "improving long before; for a given ratio use `target_ratio`."
        )
    if knots > MAX_KNOTS:
        raise InputError(
            f"Expected at most {MAX_KNOTS} interior knots, got {count - 1} keyframe intervals x "
            f"{rounds} knots_per_interval = {knots} (memory: about 18 KiB a knot); use fewer knots per interval."
        )
    if insert == "one" and knots > MAX_ONE_BY_ONE:
        raise InputError(
            f'Expected at most {MAX_ONE_BY_ONE} knots with insert="one" (a Newton run per knot: the work is '
            f'quadratic in their number), got {knots}; use insert="all".'
        )


def _target(target_ratio, max_knots, count):
    """The checked target ratio (or None) and knot budget."""
    if target_ratio is None:
        return None, 0
    target = check_number(target_ratio, "target_ratio", sign="positive")
    if not target >= 1.0:
        raise InputError(f"Expected `target_ratio` >= 1 (no motion beats the lower bound), got {target_ratio!r}.")
    budget = min(6 * (count - 1), MAX_KNOTS) if max_knots is None else check_positive_int(max_knots, "max_knots")
    if budget > MAX_KNOTS:
        raise InputError(f"Expected a knot budget (`max_knots`) <= {MAX_KNOTS}, got {budget}.")
    return target, budget


def _interval_integrals(motion: AffineSplineMotion, objective: Objective, times: np.ndarray):
    """The objective's integral over every knot span, and the keyframe interval each lies in.

    Returns
    -------
    span_integrals : ndarray, shape (S,)
    spans : ndarray of int, shape (S,)
        The knot index of each span's left end.
    intervals : ndarray of int, shape (S,)
    """
    spans, nodes, weights = _bspline.span_quadrature(
        motion.knots, motion.degree, objective.nodes_per_span(motion.degree)
    )
    values = objective.integrand(motion, nodes.ravel()).reshape(nodes.shape)
    integrals = np.sum(weights * values, axis=1)
    intervals = np.clip(np.searchsorted(times, motion.knots[spans], side="right") - 1, 0, times.size - 2)
    return integrals, spans, intervals


def _refine_to_target(runner: Stages, motion: AffineSplineMotion, objective: Objective, target: float, budget: int):
    """Certificate-driven rounds of knots, until the ratio reaches the target or the budget is spent."""
    t = runner.keyframes.times
    goal = runner.normalized(objective)[0]
    shares = goal.interval_bounds(runner.keyframes)
    inserted = 0
    while runner.stages[-1].ratio > target and inserted < budget:
        integrals, spans, intervals = _interval_integrals(motion, goal, t)
        excess = np.bincount(intervals, weights=integrals, minlength=t.size - 1) - shares
        if not np.max(excess) > 0:
            break  # no interval spends more than its share: the ratio is rounding
        chosen = np.flatnonzero(excess > 0)
        # Every knot span of a chosen interval is halved (as many new knots as it has spans): the
        # freedom grows evenly where the certificate says it is short, as uniform refinement would.
        split = np.isin(intervals, chosen)
        new = 0.5 * (motion.knots[spans[split]] + motion.knots[spans[split] + 1])
        if inserted + new.size > budget:  # the costliest spans first, within the budget
            new = new[np.argsort(-integrals[split])][: budget - inserted]
        motion = runner.run(motion.insert_knots(new), f"insert {new.size} knots (certificate)", objective)
        inserted += new.size
    return motion
