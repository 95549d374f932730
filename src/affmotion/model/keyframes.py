"""Affine keyframes: the poses a motion has to pass through, and their parameters (paper eq. 8–10).

A :class:`Keyframes` carries its parameter values t_i once they are known:
``keys.with_times("centripetal")`` resolves them (by
:func:`~affmotion.parameterize`) and every function downstream reads
``keys.times``, so the parameters travel with the keyframes instead of being
passed, and resolved, again at every call.

Parameter values (paper Section 2.2)
------------------------------------
The distance between two consecutive keyframes is measured on the moving
object, so that rotation and stretch count and not only the path of the origin:

    δ_i² = mean over object points p of |v_{i+1} + A_{i+1} p − v_i − A_i p|².

With homogeneous points p̃ = (p, 1) and their second-moment matrix
S = mean p̃ p̃ᵀ this is ``trace(ΔC S ΔCᵀ)`` for ΔC = [ΔA | Δv], which is how it
is computed: the default object, the corners of the unit cube [0, 1]^d, never
has to be enumerated.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .._kernel.affine import homogeneous
from .._validation import check_array, check_choice, check_increasing
from ..errors import InputError

if TYPE_CHECKING:
    from .motion import Motion

__all__ = ["METHODS", "Keyframes", "frame_distances", "interpolation_error", "parameterize"]


class Keyframes:
    """An immutable, validated sequence of M >= 2 affine keyframes in R^d.

    Keyframe i maps ``x`` to ``translation[i] + linear[i] @ x``.

    Parameters
    ----------
    matrices : array-like, shape (M, d+1, d+1), optional
        Homogeneous matrices ``[[A_i, v_i], [0, 1]]``. Give either these or
        ``linear`` with ``translation``.
    linear : array-like, shape (M, d, d), or scipy.spatial.transform.Rotation, optional
        The linear ('rotational') parts A_i; a ``Rotation`` holding M
        rotations gives their matrices (d = 3).
    translation : array-like, shape (M, d), optional
        The translations v_i; zero when ``linear`` is given alone.
    times : array-like, shape (M,), or {"uniform", "chord", "centripetal"}, optional
        Strictly increasing parameter values t_i, or the method that computes
        them (:func:`~affmotion.parameterize`). ``None`` leaves them open:
        whatever needs them then takes uniform ones (t_i = i) unless told otherwise.

    Raises
    ------
    InputError
        On wrong shapes, non-finite entries, fewer than two keyframes, a last
        row other than ``[0, …, 0, 1]``, or times that do not increase.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes
    >>> keys = Keyframes(linear=[np.eye(2), 2 * np.eye(2)], translation=[[0, 0], [1, 0]])
    >>> len(keys), keys.dim, keys.matrices.shape
    (2, 2, (2, 3, 3))
    >>> keys.with_times([0.0, 2.0]).times
    array([0., 2.])
    >>> keys.with_times("chord").times
    array([0., 1.])

    Keyframes index and slice like a sequence, keeping their times:

    >>> three = Keyframes(linear=[np.eye(2)] * 3, translation=[[0, 0], [3, 4], [3, 5]], times="chord")
    >>> three[1:].times
    array([1.66666667, 2.        ])
    >>> three[-1].shape
    (3, 3)
    """

    __slots__ = ("_linear", "_times", "_translation")

    def __init__(
        self,
        matrices: ArrayLike | None = None,
        *,
        linear: ArrayLike | None = None,
        translation: ArrayLike | None = None,
        times: ArrayLike | None = None,
    ) -> None:
        if matrices is not None:
            if linear is not None or translation is not None:
                raise InputError("Give either `matrices` or `linear` (with `translation`), not both.")
            mats = check_array(matrices, "matrices", ndim=3)
            M, rows, cols = mats.shape
            if rows != cols or rows < 2:
                raise InputError(f"Expected `matrices` to have shape (M, d+1, d+1), got {mats.shape}.")
            d = rows - 1
            last = np.zeros(d + 1)
            last[d] = 1.0
            bad = np.flatnonzero(np.any(mats[:, d, :] != last, axis=1))
            if bad.size:
                raise InputError(
                    f"`matrices[{bad[0]}]` is not affine: its last row must be {last.tolist()}, "
                    f"got {mats[bad[0], d].tolist()}."
                )
            lin = mats[:, :d, :d].copy()
            trans = mats[:, :d, d].copy()
        elif linear is not None:
            if isinstance(linear, Rotation):
                if linear.single:
                    raise InputError("Expected `linear` to hold M >= 2 rotations, got a single Rotation.")
                linear = linear.as_matrix()
            lin = check_array(linear, "linear", ndim=3)
            M, d, d2 = lin.shape
            if d != d2 or d < 1:
                raise InputError(f"Expected `linear` to have shape (M, d, d), got {lin.shape}.")
            if translation is None:
                trans = np.zeros((M, d))
            else:
                trans = check_array(translation, "translation", shape=(M, d))
            lin = lin.copy()
            trans = trans.copy()
        else:
            raise InputError("Expected `matrices` of shape (M, d+1, d+1) or `linear` of shape (M, d, d).")
        if lin.shape[0] < 2:
            raise InputError(f"Expected at least 2 keyframes, got {lin.shape[0]}.")
        lin.setflags(write=False)
        trans.setflags(write=False)
        self._set(lin, trans, None)
        self._set(lin, trans, self._check_times(times))

    def _set(self, linear: np.ndarray, translation: np.ndarray, times: np.ndarray | None) -> None:
        object.__setattr__(self, "_linear", linear)
        object.__setattr__(self, "_translation", translation)
        object.__setattr__(self, "_times", times)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable.")

    def _check_times(self, times: ArrayLike | str | None) -> np.ndarray | None:
        if times is None:
            return None
        if isinstance(times, str):
            if times not in METHODS:
                options = ", ".join(repr(m) for m in METHODS)
                raise InputError(f"Expected `times` to be an array or one of {options}, got {times!r}.")
            values = parameterize(self, times)
        else:
            values = check_array(times, "times", shape=(len(self),)).copy()
            check_increasing(values, "times")
        values.setflags(write=False)
        return values

    @property
    def linear(self) -> np.ndarray:
        """ndarray, shape (M, d, d): the linear parts A_i (read-only)."""
        return self._linear

    @property
    def translation(self) -> np.ndarray:
        """ndarray, shape (M, d): the translations v_i (read-only)."""
        return self._translation

    @property
    def matrices(self) -> np.ndarray:
        """ndarray, shape (M, d+1, d+1): homogeneous matrices (a new array)."""
        return homogeneous(self._linear, self._translation)

    @property
    def coefficients(self) -> np.ndarray:
        """ndarray, shape (M, d, d+1): the rows ``[A_i | v_i]`` (a new array)."""
        return np.concatenate([self._linear, self._translation[:, :, None]], axis=2)

    @property
    def times(self) -> np.ndarray | None:
        """ndarray, shape (M,), or None: the parameter values t_i."""
        return self._times

    @property
    def dim(self) -> int:
        """int: the dimension d of the space the object moves in."""
        return self._linear.shape[1]

    def __len__(self) -> int:
        return self._linear.shape[0]

    def with_times(self, times: ArrayLike | str | None) -> Keyframes:
        """The same keyframes with other parameter values.

        Parameters
        ----------
        times : array-like, shape (M,), or {"uniform", "chord", "centripetal"}, or None
            The values, the method that computes them, or None to leave them open.

        Returns
        -------
        Keyframes
        """
        return self._fast(self._linear, self._translation, self._check_times(times))

    def resolved(self, times: ArrayLike | str | None = None) -> Keyframes:
        """These keyframes with definite times: ``times`` if given, else their own, else uniform.

        What the public entry points do once with their ``times=`` argument;
        everything they call then reads ``keys.times``.

        Parameters
        ----------
        times : array-like, shape (M,), or {"uniform", "chord", "centripetal"}, optional

        Returns
        -------
        Keyframes
            With ``times`` set (the same object when nothing changes).
        """
        if times is None:
            return self if self._times is not None else self.with_times("uniform")
        return self.with_times(times)

    @classmethod
    def _fast(cls, linear: np.ndarray, translation: np.ndarray, times: np.ndarray | None) -> Keyframes:
        # Read-only arrays that were checked already: shared, not copied.
        self = cls.__new__(cls)
        self._set(linear, translation, times)
        return self

    def __getitem__(self, index: int | slice | ArrayLike) -> Keyframes | np.ndarray:
        """One keyframe's homogeneous matrix (d+1, d+1), or a selection as Keyframes.

        A slice, boolean mask or integer array selects keyframes (at least
        two, in increasing order) and keeps their times.
        """
        if isinstance(index, int | np.integer):
            return homogeneous(self._linear[index], self._translation[index])
        picked = np.arange(len(self))[index]
        if picked.ndim != 1 or picked.size < 2 or np.any(np.diff(picked) <= 0):
            raise InputError(
                f"Expected a selection of at least 2 keyframes in increasing order, got indices {picked.tolist()}."
            )
        parts = [self._linear[picked], self._translation[picked], None if self._times is None else self._times[picked]]
        for part in parts:
            if part is not None:
                part.setflags(write=False)
        return self._fast(*parts)

    def __iter__(self) -> Iterator[np.ndarray]:
        return (self[i] for i in range(len(self)))

    def __repr__(self) -> str:
        span = "" if self._times is None else f", times=[{self._times[0]:g}, {self._times[-1]:g}]"
        return f"<Keyframes (count={len(self)}, dim={self.dim}{span})>"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Keyframes):
            return NotImplemented
        same_times = (self._times is None and other._times is None) or (
            self._times is not None and other._times is not None and np.array_equal(self._times, other._times)
        )
        return (
            same_times
            and np.array_equal(self._linear, other._linear)
            and np.array_equal(self._translation, other._translation)
        )

    __hash__ = None  # type: ignore[assignment]


METHODS = ("uniform", "chord", "centripetal")


def _unit_cube_moments(d: int) -> np.ndarray:
    # Coordinates of the 2^d corners are independent fair 0/1 variables:
    # E[p_i] = 1/2, E[p_i p_j] = 1/4 (i != j), E[p_i^2] = 1/2.
    moments = np.full((d + 1, d + 1), 0.25)
    moments[np.arange(d), np.arange(d)] = 0.5
    moments[d, :] = moments[:, d] = 0.5
    moments[d, d] = 1.0
    return moments


def frame_distances(keyframes: Keyframes, points: ArrayLike | None = None) -> np.ndarray:
    """Root-mean-square displacement of object points between consecutive keyframes.

    Parameters
    ----------
    keyframes : Keyframes
        M keyframes in R^d.
    points : array-like, shape (N, d), optional
        Points of the moving object. Default: the corners of the unit cube.

    Returns
    -------
    distances : ndarray, shape (M-1,)
        δ_i for each pair of consecutive keyframes.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes
    >>> from affmotion.model.keyframes import frame_distances
    >>> keys = Keyframes(linear=np.stack([np.eye(2)] * 3), translation=[[0, 0], [3, 4], [3, 4.5]])
    >>> frame_distances(keys)
    array([5. , 0.5])
    """
    d = keyframes.dim
    if points is None:
        moments = _unit_cube_moments(d)
    else:
        pts = check_array(points, "points", shape=(None, d))
        if pts.shape[0] == 0:
            raise InputError("Expected `points` to hold at least one point, got none.")
        homog = np.hstack([pts, np.ones((pts.shape[0], 1))])
        moments = homog.T @ homog / pts.shape[0]
    steps = np.diff(keyframes.coefficients, axis=0)  # (M-1, d, d+1)
    squared = np.einsum("mrc,ce,mre->m", steps, moments, steps)
    return np.sqrt(np.maximum(squared, 0.0))


def interpolation_error(motion: Motion, keyframes: Keyframes, times: ArrayLike) -> float:
    """The largest entry of ``|M(t_i) − K_i|`` over the keyframes: how closely ``motion`` interpolates them.

    Parameters
    ----------
    motion : Motion
        Evaluated (called) at ``times``; the caller keeps them inside its domain.
    keyframes : Keyframes
        The M keyframes it should meet; their matrices are (M, d+1, d+1).
    times : array-like, shape (M,)
        The parameters t_i at which it should meet them.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion, Keyframes
    >>> from affmotion.model.keyframes import interpolation_error
    >>> keys = Keyframes(linear=[np.eye(2), np.diag([2.0, 1.0])])
    >>> motion = AffineSplineMotion.bezier(keys.matrices)
    >>> interpolation_error(motion, keys, [0.0, 1.0]), interpolation_error(motion, keys, [0.0, 0.5])
    (0.0, 0.5)
    """
    return float(np.max(np.abs(np.asarray(motion(times)) - keyframes.matrices)))


def parameterize(keyframes: Keyframes, method: str = "uniform", *, points: ArrayLike | None = None) -> np.ndarray:
    """Assign parameter values to keyframes.

    Parameters
    ----------
    keyframes : Keyframes
        M keyframes in R^d.
    method : {"uniform", "chord", "centripetal"}
        ``"uniform"``: t_i = i. ``"chord"``: Δt_i ∝ δ_i. ``"centripetal"``:
        Δt_i ∝ sqrt(δ_i), with δ_i the :func:`frame_distances`. Chord and
        centripetal values are scaled to the uniform range [0, M−1], so that
        the methods are interchangeable without retuning anything else.
    points : array-like, shape (N, d), optional
        Object points the distances are measured on (default: unit cube corners).

    Returns
    -------
    times : ndarray, shape (M,)
        Strictly increasing, from 0 to M−1.

    Raises
    ------
    InputError
        For an unknown method, or, for chord and centripetal, two consecutive
        keyframes that coincide on the object points (zero distance).

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, parameterize
    >>> keys = Keyframes(linear=np.stack([np.eye(2)] * 3), translation=[[0, 0], [3, 4], [3, 4.5]])
    >>> parameterize(keys)
    array([0., 1., 2.])
    >>> parameterize(keys, "chord")
    array([0.        , 1.81818182, 2.        ])
    """
    check_choice(method, "method", METHODS)
    count = len(keyframes)
    if method == "uniform":
        return np.arange(count, dtype=float)
    distances = frame_distances(keyframes, points)
    steps = distances if method == "chord" else np.sqrt(distances)
    scale = np.max(steps)
    if scale == 0 or np.any(steps <= 1e-14 * scale):
        i = int(np.argmin(steps))
        raise InputError(
            f"Keyframes {i} and {i + 1} coincide on the object points, so {method!r} parameters "
            "are undefined; remove the repeat or give `times` explicitly."
        )
    times = np.concatenate([[0.0], np.cumsum(steps)])
    return times * ((count - 1) / times[-1])
