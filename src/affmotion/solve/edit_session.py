"""Interactive editing: keyframes that move, a least-distortion motion re-optimised at once.

The paper (Section 5) calls its method "sufficient for interactive motion
design": after a small change of the keyframes the last optimum is a start
close to the new one, and Newton's method converges quadratically from there.
:class:`EditSession` holds everything that does not change while keyframe
*values* change — the knots and degree, the elimination of the keyframe
conditions and its Hessian reduction map, the quadrature basis, the BLAS
thread limit, the compiled kernels — so that a move costs the Newton steps
and nothing else:

1. the moved keyframe's change ΔK is spread over the motion by the linear map
   S of the C2 interpolant (the predictor: ``C + S ΔK`` meets the new
   keyframes and is smooth, where changing the pivot control points alone
   would put a kink into the motion);
2. the constraint-keeping Newton iteration of :func:`~affmotion.optimize`, with one
   Gauss–Newton step before the exact Hessian (three from a cold start),
   runs from there on the same knots.

Structural edits (a keyframe inserted or removed, other times, another
objective or number of knots) rebuild the session with the whole pipeline of
:func:`~affmotion.minimize_distortion`. Every state is kept for
:meth:`EditSession.undo` / :meth:`EditSession.redo`.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import make_interp_spline
from threadpoolctl import ThreadpoolController

from .._kernel import bspline as _bspline
from .._kernel import compiled as _kernels
from .._validation import check_array, check_increasing, check_keyframe_values, check_number, check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion
from ..objectives.base import Objective
from ..objectives.normalization import Normalization
from ..objectives.rigidity import Rigidity
from .edit_window import Window, window_bounds
from .optimization import Iteration, OptimizationResult, run_newton
from .pipeline import minimize_distortion
from .problem import ReducedProblem

__all__ = ["EditSession"]

# Newton steps with the Gauss–Newton Hessian after a move: one (optimize takes three from a cold start).
# The predicted start is near the optimum, where the exact Hessian converges quadratically, but R*'s
# exact Hessian is often indefinite there (nearly flat directions A -> Q(t) A, Q a rotation), and the
# shift that then takes decays only by 10 a step; one positive semidefinite step first avoids most of
# that. Measured over 200 small moves: median 3 / 4 / 3 / 4 steps on fig3 / fig4 / fig6 / fig7, against
# 3 / 5 / 4 / 6 with none and 4 / 5 / 4 / 5 with three (and a lighter tail than either).
_GAUSS_NEWTON_STEPS = 1


# A session re-optimises in the keyframes' own units (the pipeline that starts it works in units of its own):
# their sizes and time spacing must stay within this factor of 1, where values, gradients and Hessians of R*
# (the fourth power of the sizes, the inverse cube of the times) are normal floats.
EDITABLE = 1e100


@functools.cache
def _threadpools() -> ThreadpoolController:
    """The process's BLAS libraries, found once (finding them is what costs in ``threadpool_limits``)."""
    return ThreadpoolController()


_BLAS_LOCK = threading.Lock()
_BLAS_USERS = [0, None]  # how many optimisations run now (any thread), and the limit they share


@contextlib.contextmanager
def _one_blas_thread():
    """BLAS on one thread while any session optimises: the limit is the process's, so the first in sets it
    and the last out lifts it (a settle() in another thread must not lift it under a move)."""
    with _BLAS_LOCK:
        if _BLAS_USERS[0] == 0:
            _BLAS_USERS[1] = _threadpools().limit(limits=1, user_api="blas")
        _BLAS_USERS[0] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_USERS[0] -= 1
            if _BLAS_USERS[0] == 0:
                _BLAS_USERS[1].restore_original_limits()
                _BLAS_USERS[1] = None


@dataclass(frozen=True)
class _Layout:
    """What a session keeps while keyframe values change: fixed knots, times, objective, elimination."""

    objective: Objective
    knots_per_interval: int
    degree: int
    times: np.ndarray  # (M,)
    knots: np.ndarray  # the refined knot vector
    predictor: np.ndarray | None  # (n, M): coefficients of the interpolant of unit keyframe data
    problem: list  # [ReducedProblem]: the latest, whose elimination (and reduction map) is reused
    windows: dict  # (a, b) -> Window: the windows of moves so far (they depend only on the times)


@dataclass(frozen=True)
class _State:
    """One state of the session (immutable); the undo history is a list of these."""

    keyframes: Keyframes
    motion: AffineSplineMotion
    value: float
    lower_bound: float
    converged: bool
    iterations: int
    message: str
    layout: _Layout
    action: str
    settled: bool = True  # False after a window re-optimisation, until settle() finishes the whole problem


class _Cancelled(Exception):
    """Raised inside the Newton iteration of :meth:`EditSession.settle` to stop it."""


class EditSession:
    """An editing session: keyframes that change, and the least-distortion motion through them.

    The motion lives on a fixed knot vector: the C2 interpolant's (knots at the
    keyframes, of degree ``degree``) with every keyframe interval split into
    ``knots_per_interval + 1`` equal parts — the knots of
    ``minimize_distortion(keyframes, objective, knots_per_interval=…)``, whose
    result is the session's first motion. :meth:`move` re-optimises on these
    knots from the last optimum.

    Parameters
    ----------
    keyframes : Keyframes
        M >= 2 keyframes in R^d, with their times (uniform when unset).
    objective : Objective, optional
        What is minimised; default ``Rigidity()`` (R*).
    knots_per_interval : int, default 3
        Knots inserted into every keyframe interval (ignored for M = 2).
    degree : int, default 3
        Odd degree of the interpolant (for M = 2: of the Bézier motion).
    max_iter : int, default 50
        Newton steps per edit at most.
    tol : float, default 1e-10
        As for :func:`~affmotion.optimize`.
    history : int, default 1000
        States kept for :meth:`undo`.

    Raises
    ------
    InputError
        As :func:`~affmotion.minimize_distortion`, and for keyframes with a
        singular linear part.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import EditSession, Keyframes
    >>> def rotation(angle):
    ...     return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    >>> keys = Keyframes(linear=[rotation(a) for a in (0.0, 0.8, 1.9, 3.0)],
    ...                  translation=[[0, 0], [3, 1], [5, -1], [8, 0]])
    >>> session = EditSession(keys, knots_per_interval=3)
    >>> motion = session.move(1, linear=rotation(0.9) @ np.diag([1.2, 0.9]))
    >>> session.converged, bool(np.allclose(motion(1.0)[:2, :2], rotation(0.9) @ np.diag([1.2, 0.9]), atol=1e-12))
    (True, True)
    >>> session.ratio >= 1.0
    True
    >>> _ = session.undo()
    >>> bool(np.allclose(session.motion(1.0)[:2, :2], rotation(0.8), atol=1e-12))
    True
    """

    def __init__(
        self,
        keyframes: Keyframes,
        objective: Objective | None = None,
        knots_per_interval: int = 3,
        degree: int = 3,
        *,
        max_iter: int = 50,
        tol: float = 1e-10,
        history: int = 1000,
    ) -> None:
        if not isinstance(keyframes, Keyframes):
            raise InputError(f"Expected `keyframes` to be Keyframes, got {type(keyframes).__name__}.")
        self._max_iter = check_positive_int(max_iter, "max_iter")
        self._tol = check_number(tol, "tol", sign="non-negative")
        self._history = check_positive_int(history, "history")
        keyframes = keyframes.resolved()
        check_keyframe_values(keyframes.linear, keyframes.translation, "keyframes")
        objective = Rigidity() if objective is None else objective
        self._state = _build(keyframes, objective, knots_per_interval, degree, "start")
        self._undo: list[_State] = []
        self._redo: list[_State] = []
        self._last = ""  # the last edit, if it was a move ("move i"): what merge=True may continue
        self._lock = threading.Lock()  # settle() may run in another thread: the state changes under it
        # Load (and on a new machine compile) the kernels, and work out the reduction map, now
        # rather than at the first move.
        self._optimize(self._state.layout.problem[0])

    # --- what the session holds ------------------------------------------------------

    @property
    def keyframes(self) -> Keyframes:
        """Keyframes: the current keyframes, with their times."""
        return self._state.keyframes

    @property
    def motion(self) -> AffineSplineMotion:
        """AffineSplineMotion: the current motion; it meets every keyframe to rounding error."""
        return self._state.motion

    @property
    def objective(self) -> Objective:
        """Objective: what is minimised."""
        return self._state.layout.objective

    @property
    def knots_per_interval(self) -> int:
        """int: knots inserted into every keyframe interval."""
        return self._state.layout.knots_per_interval

    @property
    def degree(self) -> int:
        """int: the degree of the motion."""
        return self._state.motion.degree

    @property
    def value(self) -> float:
        """float: the objective at :attr:`motion`."""
        return self._state.value

    @property
    def lower_bound(self) -> float:
        """float: what no motion through the keyframes can beat (the certificate)."""
        state = self._state
        if np.isnan(state.lower_bound):  # a window move leaves it to be worked out when asked
            fresh = dataclasses.replace(state, lower_bound=state.layout.objective.lower_bound(state.keyframes))
            with self._lock:
                if self._state is state:
                    self._state = fresh
            return fresh.lower_bound
        return state.lower_bound

    @property
    def ratio(self) -> float:
        """float: value / lower bound; 1 is optimal, ``inf`` for a zero bound and a positive value."""
        bound, value = self.lower_bound, self._state.value
        return value / bound if bound > 0 else (1.0 if value == 0 else float("inf"))

    @property
    def converged(self) -> bool:
        """bool: whether the last optimisation converged."""
        return self._state.converged

    @property
    def iterations(self) -> int:
        """int: Newton steps of the last edit."""
        return self._state.iterations

    @property
    def message(self) -> str:
        """str: why the last Newton iteration stopped."""
        return self._state.message

    @property
    def can_undo(self) -> bool:
        """bool: whether :meth:`undo` has a state to go back to."""
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        """bool: whether :meth:`redo` has a state to go forward to."""
        return bool(self._redo)

    def __repr__(self) -> str:
        keys = self._state.keyframes
        return (
            f"<EditSession (keyframes={len(keys)}, dim={keys.dim}, degree={self.degree}, "
            f"knots_per_interval={self.knots_per_interval}, ratio={self.ratio:.4g})>"
        )

    # --- edits ---------------------------------------------------------------------

    def move(
        self,
        index: int,
        matrix: ArrayLike | None = None,
        *,
        linear: ArrayLike | None = None,
        translation: ArrayLike | None = None,
        merge: bool = False,
        settle: bool = True,
    ) -> AffineSplineMotion:
        """Give keyframe ``index`` a new value and re-optimise from the last motion.

        Parameters
        ----------
        index : int
            The keyframe, from 0 (negative counts from the end).
        matrix : array-like, shape (d+1, d+1), optional
            The new homogeneous matrix; or give its parts:
        linear : array-like, shape (d, d), optional
            The new linear part (default: unchanged).
        translation : array-like, shape (d,), optional
            The new translation (default: unchanged).
        merge : bool, default False
            This move continues the previous edit if that was a move of the same
            keyframe (a drag): :meth:`undo` then goes back to before the whole drag.
        settle : bool, default True
            Re-optimise the whole problem before returning. With False, on many
            keyframes only a window of keyframes around the move is re-optimised
            (milliseconds at any M; the motion outside it does not change) and
            :attr:`settled` is False until :meth:`settle` finishes the whole problem.

        Returns
        -------
        AffineSplineMotion
            The new motion (also :attr:`motion`).

        Raises
        ------
        InputError
            For an index out of range, ill-shaped or non-finite values, a
            matrix that is not affine or a singular linear part. The session
            is then unchanged.
        """
        keys = self._state.keyframes
        i = _check_index(index, len(keys))
        lin, trans = _new_value(keys, i, matrix, linear, translation)
        new_linear, new_translation = keys.linear.copy(), keys.translation.copy()
        new_linear[i], new_translation[i] = lin, trans
        new_linear.setflags(write=False)
        new_translation.setflags(write=False)
        return self._move(Keyframes._fast(new_linear, new_translation, keys.times), [i], merge, settle)

    def move_several(
        self, changes: Mapping[int, ArrayLike], *, merge: bool = False, settle: bool = True
    ) -> AffineSplineMotion:
        """Give several keyframes new values at once (one edit); as :meth:`move`.

        Parameters
        ----------
        changes : mapping of int to array-like
            Keyframe index -> its new homogeneous matrix (d+1, d+1), or a pair (linear, translation).
        merge, settle : bool
            As for :meth:`move`; ``merge`` continues a previous move of the same keyframes.
        """
        new, moved = _moved_keyframes(self._state.keyframes, changes)
        return self._move(new, moved, merge, settle)

    def _move(self, new: Keyframes, moved: list[int], merge: bool, settle: bool) -> AffineSplineMotion:
        """The edit of :meth:`move` and :meth:`move_several`: keyframes ``moved`` (sorted) have their ``new`` values."""
        state = self._state
        keys = state.keyframes
        _check_editable(new)
        layout = state.layout
        start = state.motion.coefficients
        if layout.predictor is not None:
            change = _matrices(new, moved) - _matrices(keys, moved)
            start = start + np.tensordot(layout.predictor[:, moved], change, axes=1)
        bounds = None if settle else window_bounds(moved, len(keys), layout.knots_per_interval)
        if bounds is None:
            fresh = self._settled_state(new, state.motion.with_coefficients(start), layout, state.action)
        else:
            with _one_blas_thread():  # small dense algebra: threads cost more than they give
                fresh = self._window_state(state, new, start, bounds)
        action = "move " + ",".join(map(str, moved))
        # Only a move right after a move of the same keyframes continues it (not one after an undo).
        continued = merge and self._undo and self._last == action
        with self._lock:
            self._push(dataclasses.replace(fresh, action=action), record=not continued)
        self._last = action
        return self._state.motion

    @property
    def settled(self) -> bool:
        """bool: whether the motion is the optimum of the whole problem (False after ``move(..., settle=False)``)."""
        return self._state.settled

    def settle(self, cancel: Callable[[], bool] | None = None) -> bool:
        """Re-optimise the whole problem from the current motion (after window moves); keeps the undo step.

        Safe to run in another thread than the edits: it works on the state it
        started from and replaces the current state only if that is still it.

        Parameters
        ----------
        cancel : callable, optional
            Asked between Newton steps; True stops the iteration.

        Returns
        -------
        bool
            Whether the state was replaced (False: already settled, cancelled, or edited meanwhile).
        """
        state = self._state
        if state.settled:
            return False

        def stop(_: Iteration) -> None:
            if self._state is not state or (cancel is not None and cancel()):
                raise _Cancelled

        try:
            fresh = self._settled_state(state.keyframes, state.motion, state.layout, state.action, stop)
        except _Cancelled:
            return False
        with self._lock:
            if self._state is not state:
                return False
            self._state = fresh
        return True

    def _settled_state(self, keys: Keyframes, start: AffineSplineMotion, layout: _Layout, action: str, callback=None):
        problem = layout.problem[0].retargeted(keys, start)
        bound = layout.objective.lower_bound(keys)
        result = self._optimize(problem, bound, callback)
        layout.problem[0] = problem  # its reduction map is worked out now: the next move reuses it
        return _State(
            keys,
            result.motion,
            result.value,
            bound,
            result.converged,
            result.iterations,
            result.message,
            layout,
            action,
        )

    def _window_state(self, state: _State, keys: Keyframes, start: np.ndarray, bounds: tuple[int, int]) -> _State:
        """The state after re-optimising the window ``bounds`` of keyframes (see :mod:`.edit_window`)."""
        layout, motion = state.layout, state.motion
        window = layout.windows.get(bounds)
        if window is None:
            d = keys.dim
            entries = np.flatnonzero(np.tile(layout.objective.active_columns(d), d))
            window = Window.of(motion.relative_knots, motion.degree, motion.relative(keys.times), *bounds, entries)
            layout.windows[bounds] = window
        part = slice(window.first, window.first + window.size)
        p, origin = motion.degree, motion.origin
        targets = np.zeros((len(keys), keys.dim * (keys.dim + 1)))
        targets[window.keys] = _matrices(keys, window.keys).reshape(window.keys.size, -1)
        predicted = motion.coefficients[part].copy()  # only the unknowns move: the rest is shared with outside
        predicted[window.free] = start[part][window.free]
        with _kernels.forced():
            met = window.meet(predicted, targets)
            optimum, steps = window.optimize(met, layout.objective, p, origin)
            old = motion.coefficients[part]
            # The value changes only on the window's spans: the change there, computed as such (accurate).
            change = layout.objective.change(
                window.copy_motion(old, p, origin), np.tensordot(window.to_copy, optimum - old, axes=1)
            )
        coefficients = motion.coefficients.copy()
        coefficients[part] = optimum
        message = f"window of keyframes {bounds[0]}..{bounds[1]} re-optimised; the whole problem pending"
        return _State(
            keys,
            motion.with_coefficients(coefficients),
            state.value + change,
            np.nan,
            False,
            steps,
            message,
            layout,
            state.action,
            settled=False,
        )

    def insert(self, t: float, matrix: ArrayLike) -> AffineSplineMotion:
        """Insert a keyframe at parameter ``t`` (strictly between the first and last times, at no other).

        Parameters
        ----------
        t : float
        matrix : array-like, shape (d+1, d+1)

        Returns
        -------
        AffineSplineMotion
            The motion re-optimised with the new keyframe (the whole pipeline).
        """
        keys = self._state.keyframes
        t = check_number(t, "t")
        times = keys.times
        if not (times[0] < t < times[-1]) or np.any(times == t):
            raise InputError(
                f"Expected `t` strictly inside ({times[0]:g}, {times[-1]:g}) and at no keyframe's time, got {t:g}."
            )
        lin, trans = _check_matrix(matrix, keys.dim, "matrix")
        at = int(np.searchsorted(times, t))
        new = Keyframes(
            linear=np.insert(keys.linear, at, lin, axis=0),
            translation=np.insert(keys.translation, at, trans, axis=0),
            times=np.insert(times, at, t),
        )
        return self._rebuild(new, action=f"insert {at}")

    def remove(self, index: int) -> AffineSplineMotion:
        """Remove keyframe ``index`` (at least two stay) and re-optimise (the whole pipeline)."""
        keys = self._state.keyframes
        i = _check_index(index, len(keys))
        if len(keys) <= 2:
            raise InputError("Cannot remove a keyframe: a motion needs at least 2.")
        keep = np.delete(np.arange(len(keys)), i)
        return self._rebuild(keys[keep], action=f"remove {i}")

    def retime(self, times: ArrayLike, *, merge: bool = False) -> AffineSplineMotion:
        """Give the keyframes other parameters (strictly increasing, shape (M,)) and re-optimise.

        ``merge``: this retime continues the previous edit if that was a retime (a drag of a time
        handle): :meth:`undo` then goes back to before the whole drag.
        """
        keys = self._state.keyframes
        times = check_array(times, "times", shape=(len(keys),))
        check_increasing(times, "times")
        continued = merge and self._undo and self._last == "retime"
        motion = self._rebuild(keys.with_times(times), action="retime", record=not continued)
        self._last = "retime"
        return motion

    def reconfigure(
        self,
        objective: Objective | None = None,
        knots_per_interval: int | None = None,
        degree: int | None = None,
    ) -> AffineSplineMotion:
        """Another objective, number of knots or degree (None keeps the current one); re-optimises."""
        layout = self._state.layout
        return self._rebuild(
            self._state.keyframes,
            objective=layout.objective if objective is None else objective,
            knots_per_interval=layout.knots_per_interval if knots_per_interval is None else knots_per_interval,
            degree=layout.degree if degree is None else degree,
            action="reconfigure",
        )

    def undo(self) -> AffineSplineMotion:
        """Go back to the state before the last edit; returns its motion.

        Raises
        ------
        InputError
            When there is nothing to undo.
        """
        if not self._undo:
            raise InputError("Nothing to undo.")
        with self._lock:
            self._redo.append(self._state)
            self._state = self._undo.pop()
        self._last = ""
        return self._state.motion

    def redo(self) -> AffineSplineMotion:
        """Redo the last edit that :meth:`undo` took back; returns its motion.

        Raises
        ------
        InputError
            When there is nothing to redo.
        """
        if not self._redo:
            raise InputError("Nothing to redo.")
        with self._lock:
            self._undo.append(self._state)
            self._state = self._redo.pop()
        self._last = ""
        return self._state.motion

    # --- internals -----------------------------------------------------------------

    def _optimize(self, problem: ReducedProblem, bound: float = -np.inf, callback=None) -> OptimizationResult:
        """Newton from the problem's start (one Gauss–Newton step), compiled kernels, one BLAS thread; converged
        by the one rule (:class:`~affmotion.solve.newton.Convergence`) with the certificate ``bound``."""
        with _one_blas_thread(), _kernels.forced():
            return run_newton(problem, self._max_iter, self._tol, 1.0, callback, _GAUSS_NEWTON_STEPS, lower_bound=bound)

    def _push(self, state: _State, record: bool = True) -> None:
        if record:
            self._undo.append(self._state)
            del self._undo[: -self._history]
        self._redo.clear()
        self._state = state

    def _rebuild(self, keyframes: Keyframes, action: str, record: bool = True, **changes) -> AffineSplineMotion:
        layout = self._state.layout
        options = dict(objective=layout.objective, knots_per_interval=layout.knots_per_interval, degree=layout.degree)
        options.update(changes)
        state = _build(keyframes, action=action, **options)
        with self._lock:
            self._push(state, record=record)
        self._last = ""
        return self._state.motion


def _build(keyframes: Keyframes, objective: Objective, knots_per_interval: int, degree: int, action: str) -> _State:
    """A session's state from scratch: the whole pipeline, then what moves reuse."""
    kpi = check_positive_int(knots_per_interval, "knots_per_interval")
    _check_editable(keyframes)
    with _kernels.forced():
        result = minimize_distortion(keyframes, objective, degree=degree, knots_per_interval=kpi)
    motion = result.motion
    problem = ReducedProblem(motion, result.keyframes, result.objective)
    layout = _Layout(
        result.objective,
        kpi,
        degree,
        result.keyframes.times,
        motion.relative_knots,
        _predictor(result.keyframes, motion),
        [problem],
        {},
    )
    return _State(
        result.keyframes,
        motion,
        result.value,
        result.lower_bound,
        result.converged,
        sum(stage.iterations for stage in result.stages),
        result.stages[-1].message,
        layout,
        action,
    )


def _predictor(keyframes: Keyframes, motion: AffineSplineMotion) -> np.ndarray | None:
    """S (n, M): the coefficients over the motion's knots of the spline that interpolates unit data.

    The start pipeline's motion is the interpolant refined (M >= 3), or the
    linear Bézier motion elevated (M = 2); S is the same linear map applied to
    the M unit vectors, so ``S @ ΔK`` is the change of that start for a change
    ΔK of the keyframes: a smooth change that meets the new keyframes exactly.
    None when the motion's knots are not a refinement of it (then the pivots
    alone take the change).
    """
    # As the motion's knots count them: from its origin (times far from 0 keep their digits).
    t, M, p, own = motion.relative(keyframes.times), len(keyframes), motion.degree, motion.relative_knots
    unit = np.eye(M)
    if M == 2:
        knots, coefficients = np.repeat(t, 2), unit
        for q in range(1, p):
            knots, coefficients = _bspline.elevate(knots, coefficients, q)
    else:
        zero = np.zeros(M)
        conditions = [(order, zero) for order in range((p - 1) // 2 + 1, p)]
        spline = make_interp_spline(t, unit, k=p, bc_type=(conditions, conditions) if p > 1 else None, axis=0)
        knots, coefficients = spline.t, spline.c
    if knots.size == own.size and np.array_equal(knots, own):
        return coefficients
    if not np.all(np.isin(knots, own)):
        return None
    return _bspline.refine(knots, coefficients, p, own)


def _check_editable(keyframes: Keyframes) -> None:
    """Refuse keyframes whose sizes or time spacing are beyond :data:`EDITABLE` of 1 (see there)."""
    units = Normalization.of(keyframes)
    for what, unit in (("linear parts", units.linear), ("translations", units.translation), ("times", units.time)):
        if not 1 / EDITABLE <= unit <= EDITABLE:
            raise InputError(
                f"The editor works in the keyframes' own units: their {what} must be of a size (spacing) between "
                f"{1 / EDITABLE:g} and {EDITABLE:g}, got about {unit:.3g}; scale them (minimize_distortion "
                "takes any size)."
            )


def _check_index(index: object, count: int) -> int:
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise InputError(f"Expected `index` to be an integer, got {index!r}.")
    if not -count <= int(index) < count:
        raise InputError(f"Expected `index` in [0, {count}), got {index}: there are {count} keyframes.")
    return int(index) % count


def _check_matrix(matrix: ArrayLike, d: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Linear part (d, d) and translation (d,) of a checked affine homogeneous matrix (d+1, d+1)."""
    m = check_array(matrix, name, shape=(d + 1, d + 1))
    last = np.zeros(d + 1)
    last[d] = 1.0
    if not np.array_equal(m[d], last):
        raise InputError(f"`{name}` is not affine: its last row must be {last.tolist()}, got {m[d].tolist()}.")
    check_keyframe_values(m[:d, :d], m[:d, d], name)
    return m[:d, :d], m[:d, d]


def _matrices(keys: Keyframes, indices) -> np.ndarray:
    """``[A_i | v_i]`` (k, d, d+1) of some keyframes only (:attr:`Keyframes.coefficients` makes all M)."""
    return np.concatenate([keys.linear[indices], keys.translation[indices][:, :, None]], axis=2)


def _moved_keyframes(keys: Keyframes, changes: Mapping[int, ArrayLike]) -> tuple[Keyframes, list[int]]:
    """The keyframes with ``changes`` (index -> matrix or (linear, translation)) made, and the sorted indices."""
    if not isinstance(changes, Mapping) or not changes:
        raise InputError("Expected `changes`: a mapping of keyframe indices to their new values.")
    lin, trans = keys.linear.copy(), keys.translation.copy()
    moved = []
    for index, value in changes.items():
        i = _check_index(index, len(keys))
        if isinstance(value, tuple) and len(value) == 2:
            lin[i] = check_array(value[0], "linear", shape=(keys.dim, keys.dim))
            trans[i] = check_array(value[1], "translation", shape=(keys.dim,))
            check_keyframe_values(lin[i], trans[i], "linear")
        else:
            lin[i], trans[i] = _check_matrix(value, keys.dim, "matrix")
        moved.append(i)
    if len(set(moved)) != len(moved):
        raise InputError("Expected each keyframe at most once in `changes`.")
    lin.setflags(write=False)
    trans.setflags(write=False)
    return Keyframes._fast(lin, trans, keys.times), sorted(moved)


def _new_value(keys: Keyframes, i: int, matrix, linear, translation) -> tuple[np.ndarray, np.ndarray]:
    d = keys.dim
    if matrix is not None:
        if linear is not None or translation is not None:
            raise InputError("Give either `matrix` or `linear` / `translation`, not both.")
        return _check_matrix(matrix, d, "matrix")
    if linear is None and translation is None:
        raise InputError("Expected `matrix`, `linear` or `translation`: the keyframe's new value.")
    lin = keys.linear[i] if linear is None else check_array(linear, "linear", shape=(d, d))
    trans = keys.translation[i] if translation is None else check_array(translation, "translation", shape=(d,))
    check_keyframe_values(lin, trans, "linear" if linear is not None else "translation")
    return lin, trans
