"""Rigid mode: a smooth, nearly rigid spline motion through rigid keyframes, and its rigid projection.

The paper's §2.3 item 3: interpolate rigid keyframes by an affine spline
motion close to rigid, then map it onto a rigid motion
(:func:`~affmotion.rigidify`, the polar factor). The polynomial motion stays
the exact B-spline / NURBS motion for CAD exports; its rigid projection is the
motion for animation, with the smallest angular-acceleration energy ∫ |ω̇|² dt
we can find.

The rule (what ``minimize_distortion(keyframes, rigid=True)``, i.e. :func:`minimize_rigid`, does, in the problem's own units of
:mod:`affmotion.objectives.normalization`, where R* and S scale alike, so the weights
below are pure numbers):

1. start from the C2 cubic interpolant (natural ends unless ``bc`` says
   otherwise; for two keyframes the linear Bézier motion);
2. insert ``knots_per_interval`` uniform knots into every keyframe interval
   (default 2: with one, ∫ |ω̇|² of the projection is up to 1.0022 times the
   true optimum on the benchmark's sets, with two at most 1.00012, measured
   against the Riemannian cubic of ``benchmarks/riemannian_cubic.py``) and raise the degree to :data:`RIGID_DEGREE` = 5 (for two
   keyframes: raise, then insert), without optimising in between: a cubic C2 spline cannot be both nearly rigid and
   smooth in A'' (it is piecewise linear), a quintic can (measured: R* of the
   best quintic with one knot per interval is 10⁻⁶ of the best cubic's with three);
3. minimise μ R* + S with :class:`~affmotion.Smoothness` (w_v = 0: the
   translation stays the interpolant's natural cubic spline, which already has
   the least ∫ |v''|² through the keyframes) for μ = 1000, 10⁴, …
   (:data:`RIGID_WEIGHTS`), each stage starting from the last, until the
   motion's deviation from rigid, max ‖A(t)ᵀA(t) − I‖₂ sampled on every knot
   span, is at most :data:`RIGID_TOLERANCE` (10⁻⁴, ten times below the
   10⁻³ asked for). The deviation falls like 1/μ, ∫ |ω̇|² of the projection
   hardly changes once μ >= 100.

Keyframes must be rigid: rotations (det > 0) with max |AᵢᵀAᵢ − I| <=
:data:`KEYFRAME_TOLERANCE` (10⁻⁶); others are refused with an InputError naming
the keyframe. The rigid projection meets each keyframe to its own deviation
from rigid (to rounding error for exactly rigid keyframes).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from ..model.rigid_projection import KEYFRAME_TOLERANCE, check_rigid_keyframes, deviation_from_rigid, rigidify
from ..objectives.rigidity import Rigidity
from ..objectives.smoothness import Smoothness
from .interpolation import interpolate
from .stages import DistortionResult, NewtonProgress, Stage, Stages

__all__ = [
    "KEYFRAME_TOLERANCE",
    "RIGID_DEGREE",
    "RIGID_TOLERANCE",
    "RIGID_WEIGHTS",
    "check_rigid_keyframes",
    "deviation_from_rigid",
    "minimize_rigid",
]

RIGID_DEGREE = 5
"""The degree of the rigid mode's motion."""

RIGID_WEIGHTS = (1e3, 1e4, 1e5, 1e6)
"""The weights μ of R* in μ R* + S, raised in turn until the motion is rigid to :data:`RIGID_TOLERANCE`.

The first is 1000: from 10 or 100 the same sets took 2.3 times the Newton steps in all (48 sets of
``bench_rigid.py``, two knots per interval: 200 against 87) for an energy the same to 1e-6."""

RIGID_TOLERANCE = 1e-4
"""max ‖AᵀA − I‖₂ at which the rigid mode stops raising μ."""


def _start(keyframes: Keyframes, bc: str, knots_per_interval: int) -> tuple[AffineSplineMotion, AffineSplineMotion]:
    """The interpolating start and the refined quintic the stages begin from."""
    t = keyframes.times
    j = np.arange(1, knots_per_interval + 1) / (knots_per_interval + 1)
    new = (t[:-1, None] + np.diff(t)[:, None] * j).ravel()
    if len(keyframes) == 2:
        # The linear Bézier motion: raised first, so that the new knots are simple (C4), not C0.
        initial = AffineSplineMotion.bezier(keyframes.coefficients, domain=(t[0], t[1]))
        motion = initial
        while motion.degree < RIGID_DEGREE:
            motion = motion.elevate_degree()
        return initial, motion.insert_knots(new) if new.size else motion
    # Knots first, then the degree: every knot of multiplicity 3 (C2), which measured better than
    # simple inserted knots (C4) on a quintic raised first (fewer Newton steps, lower ∫ |ω̇|²).
    initial = interpolate(keyframes, 3, bc=bc)
    motion = initial.insert_knots(new) if new.size else initial
    while motion.degree < RIGID_DEGREE:
        motion = motion.elevate_degree()
    return initial, motion


def minimize_rigid(
    keyframes: Keyframes,
    *,
    times: ArrayLike | str | None = None,
    bc: str = "natural",
    knots_per_interval: int = 2,
    max_iter: int = 50,
    tol: float = 1e-10,
    damping: float = 1.0,
    callback: Callable[[Stage], None] | None = None,
    on_iteration: Callable[[NewtonProgress], None] | None = None,
) -> DistortionResult:
    """The rigid mode of :func:`~affmotion.minimize_distortion` (``rigid=True``): see the module docstring.

    Parameters
    ----------
    keyframes : Keyframes
        M >= 2 rigid keyframes.
    times, bc, max_iter, tol, damping, callback, on_iteration
        As for :func:`~affmotion.minimize_distortion`.
    knots_per_interval : int, default 2
        Uniform knots inserted into every keyframe interval (0 allowed).

    Returns
    -------
    DistortionResult
        ``motion`` the quintic spline motion (max ‖AᵀA − I‖₂ <= 1e-4 unless
        μ = 10⁶ did not get there), ``rigid_motion`` its rigid projection
        (:func:`~affmotion.rigidify`), ``objective`` the last μ R* + S. The lower
        bound is μ times the R* bound (0 for rigid keyframes) plus 0 for S (none
        known), so ``ratio`` is ``inf``.

    Raises
    ------
    InputError
        For keyframes that are not rigid (:func:`check_rigid_keyframes`), or bad options.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from affmotion import Keyframes, minimize_distortion
    >>> turns = Rotation.from_rotvec([[0, 0, 0], [0.7, 0, 0], [0.7, 0.7, 0], [0.7, 0.7, 0.7]])
    >>> keys = Keyframes(linear=turns.as_matrix(), translation=np.eye(4, 3), times=[0, 1, 2, 3])
    >>> result = minimize_distortion(keys, rigid=True)
    >>> [stage.action for stage in result.stages]
    ['interpolate', 'rigid weight 1000']
    >>> result.motion.degree, bool(deviation_from_rigid(result.motion) <= 1e-4)
    (5, True)
    >>> rigid = result.rigid_motion                 # x -> v(t) + U(t) x, U(t) a rotation
    >>> float(np.abs(rigid([0, 1, 2, 3]) - keys.matrices).max()) < 1e-12
    True
    """
    if not isinstance(keyframes, Keyframes):
        raise InputError(f"Expected `keyframes` to be Keyframes, got {type(keyframes).__name__}.")
    keys = keyframes.resolved(times)
    check_rigid_keyframes(keys)
    knots_per_interval = check_positive_int(knots_per_interval, "knots_per_interval")
    started = time.perf_counter()
    smooth = Smoothness()
    first = RIGID_WEIGHTS[0] * Rigidity() + smooth
    runner = Stages(keys, first, callback, dict(max_iter=max_iter, tol=tol, damping=damping))
    runner.on_iteration = on_iteration
    work = runner.keyframes
    initial, motion = _start(work, bc, knots_per_interval)
    runner.record_start(initial, "interpolate" if len(work) > 2 else "linear", first, started)
    objective = first
    for mu in RIGID_WEIGHTS:
        objective = first if mu == RIGID_WEIGHTS[0] else mu * Rigidity() + smooth
        motion = runner.run(motion, f"rigid weight {mu:g}", objective)
        if deviation_from_rigid(motion) <= RIGID_TOLERANCE:
            break
    restored = motion if runner.units.identity else runner.units.restore(motion)
    return DistortionResult(
        motion=restored,
        value=float(runner.stages[-1].value),
        initial=initial if runner.units.identity else runner.units.restore(initial),
        initial_value=runner.value(objective, initial)[0],
        lower_bound=runner.bound(objective)[0],
        stages=tuple(runner.stages),
        objective=objective,
        keyframes=keys,
        rigid_motion=rigidify(restored),
    )
