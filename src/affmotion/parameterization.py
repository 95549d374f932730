"""Parameter values for keyframes (paper Section 2.2).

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

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_array, check_choice
from .errors import InputError

if TYPE_CHECKING:  # Keyframes use `parameterize` to resolve their times; no import cycle at run time
    from .keyframes import Keyframes

__all__ = ["METHODS", "frame_distances", "parameterize"]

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
    >>> from affmotion.parameterization import frame_distances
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
