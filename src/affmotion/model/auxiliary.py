"""Auxiliary keyframes between given ones (paper Section 4.1).

When keyframes are too far apart for the optimisation, extra ones are put
between them: for a general affine motion, the cubic through the four
neighbouring keyframes evaluated at the new parameter; for a motion meant to
be rigid, that cubic's rotation (the orthogonal polar factor).

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BarycentricInterpolator

from .._validation import check_array
from ..errors import InputError
from .keyframes import Keyframes

__all__ = ["insert_keyframes"]


def insert_keyframes(
    keyframes: Keyframes,
    counts: int | ArrayLike = 1,
    *,
    times: ArrayLike | str | None = None,
    rigid: bool = False,
) -> Keyframes:
    """Add evenly spaced auxiliary keyframes inside each keyframe interval.

    Parameters
    ----------
    keyframes : Keyframes
        M >= 2 keyframes.
    counts : int or array-like of int, shape (M-1,), default 1
        How many keyframes to add to each interval.
    times : array-like, shape (M,), or str, optional
        Parameters of the given keyframes (default ``keyframes.times``, else uniform).
    rigid : bool, default False
        Replace the linear part of each new keyframe by its orthogonal polar
        factor, so that a rigid keyframe sequence stays rigid.

    Returns
    -------
    Keyframes
        The given and the new keyframes in parameter order, with ``times`` set.

    Raises
    ------
    InputError
        For negative counts, or with ``rigid=True`` a new keyframe whose
        linear part is singular or reverses orientation.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes
    >>> from affmotion.model.auxiliary import insert_keyframes
    >>> keys = Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]]])
    >>> dense = insert_keyframes(keys, 1, rigid=True)
    >>> dense.times
    array([0. , 0.5, 1. ])
    >>> np.round(dense.linear[1] * np.sqrt(2), 12)
    array([[ 1., -1.],
           [ 1.,  1.]])
    """
    t = keyframes.resolved(times).times
    M = len(keyframes)
    per = np.asarray(counts)
    if per.ndim > 1 or (per.ndim == 1 and per.size != M - 1):
        raise InputError(f"Expected `counts` to be one integer or one per interval ({M - 1}), got shape {per.shape}.")
    per = np.broadcast_to(per, (M - 1,))
    if not np.issubdtype(per.dtype, np.integer) or np.any(per < 0):
        raise InputError(f"Expected `counts` to be non-negative integers, one per interval ({M - 1}), got {counts!r}.")
    data = keyframes.coefficients
    new_times, new_rows = [], []
    for i in np.flatnonzero(per):
        # The four neighbours i-1 .. i+2, shifted to stay inside the sequence.
        first = int(np.clip(i - 1, 0, max(M - 4, 0)))
        local = slice(first, min(first + 4, M))
        curve = BarycentricInterpolator(t[local], data[local], axis=0)
        s = t[i] + (t[i + 1] - t[i]) * np.arange(1, per[i] + 1) / (per[i] + 1)
        new_times.append(s)
        new_rows.append(curve(s))
    if not new_times:
        return keyframes.with_times(t)
    s = np.concatenate(new_times)
    rows = np.concatenate(new_rows)
    if rigid:
        d = keyframes.dim
        # Orthogonal polar factor U = W Vᵀ of A = W Σ Vᵀ, for all new keyframes at once.
        w, sigma, vt = np.linalg.svd(rows[:, :, :d])
        orientation = np.linalg.det(rows[:, :, :d])
        bad = (orientation <= 1e-12 * sigma[:, 0] ** d) | (sigma[:, -1] <= 1e-12 * sigma[:, 0])
        if np.any(bad):
            k = int(np.argmax(bad))
            raise InputError(
                f"The auxiliary keyframe at t = {s[k]:g} is singular or mirrored; it has no rotation to keep. "
                "Add keyframes closer together or use rigid=False."
            )
        rows[:, :, :d] = w @ vt
    all_times = np.concatenate([t, s])
    all_rows = np.concatenate([data, rows])
    order = np.argsort(all_times, kind="stable")
    all_rows = check_array(all_rows[order], "keyframes")
    return Keyframes(linear=all_rows[:, :, :-1], translation=all_rows[:, :, -1], times=all_times[order])
