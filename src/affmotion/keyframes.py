"""Affine keyframes: the poses a motion has to pass through (paper eq. 8)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._affine import homogeneous
from ._validation import check_array, check_increasing
from .errors import InputError


class Keyframes:
    """An immutable, validated sequence of M >= 2 affine keyframes in R^d.

    Keyframe i maps ``x`` to ``translation[i] + linear[i] @ x``.

    Parameters
    ----------
    matrices : array-like, shape (M, d+1, d+1), optional
        Homogeneous matrices ``[[A_i, v_i], [0, 1]]``. Give either these or
        ``linear`` with ``translation``.
    linear : array-like, shape (M, d, d), optional
        The linear ('rotational') parts A_i.
    translation : array-like, shape (M, d), optional
        The translations v_i; zero when ``linear`` is given alone.
    times : array-like, shape (M,), optional
        Strictly increasing parameter values t_i. ``None`` leaves the choice to
        :func:`~affmotion.parameterize` or :func:`~affmotion.interpolate`.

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
        self._linear = lin
        self._translation = trans
        self._times = None if times is None else self._check_times(times, lin.shape[0])

    @staticmethod
    def _check_times(times: ArrayLike, count: int) -> np.ndarray:
        values = check_array(times, "times", shape=(count,)).copy()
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

    def with_times(self, times: ArrayLike | None) -> Keyframes:
        """Return the same keyframes with other parameter values.

        Parameters
        ----------
        times : array-like, shape (M,), or None

        Returns
        -------
        Keyframes
        """
        return Keyframes(linear=self._linear, translation=self._translation, times=times)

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
