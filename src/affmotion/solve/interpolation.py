"""C2 spline interpolation of affine keyframes (paper Section 2.2 and 4.2).

Every entry of ``[A | v]`` is interpolated by a spline of odd degree with knots
at the parameter values. SciPy's ``make_interp_spline`` solves the banded
collocation system for all d(d+1) entries at once, in time linear in M.
This per-entry interpolant is the start of the optimisation and also the
"naive" baseline of Shoemake and Duff.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
.. [2] K. Shoemake, T. Duff, "Matrix animation and polar decomposition", Proceedings of
   Graphics Interface '92 (1992), 258–264.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import make_interp_spline

from .._validation import check_array, check_choice, check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion

__all__ = ["END_CONDITIONS", "MAX_DEGREE", "interpolate"]

# Measured on the built-in fig3: the keyframe error is 9e-16 (cubic), 1e-14 (5), 4e-13 (7), 6e-11 (9).
MAX_DEGREE = 7

END_CONDITIONS = ("natural", "not-a-knot", "clamped")


def _end_rows(value: ArrayLike, d: int, half: int, name: str) -> np.ndarray:
    """End derivatives as an array (half, d, d+1) of orders 1..half."""
    a = check_array(value, name)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[0] != half or a.shape[2] != d + 1 or a.shape[1] not in (d, d + 1):
        raise InputError(
            f"Expected `{name}` to have shape ({half}, d, d+1) or, for a cubic, (d, d+1) or (d+1, d+1) "
            f"with d = {d}, got {np.shape(value)}."
        )
    if a.shape[1] == d + 1:
        if np.any(a[:, d, :] != 0):
            raise InputError(f"`{name}`: the last row of a derivative of a homogeneous matrix must be zero.")
        a = a[:, :d, :]
    return a


def interpolate(
    keyframes: Keyframes,
    degree: int = 3,
    *,
    times: ArrayLike | str | None = None,
    bc: str = "natural",
    end_derivatives: tuple[ArrayLike, ArrayLike] | None = None,
) -> AffineSplineMotion:
    """The C^(degree-1) spline motion through every keyframe.

    Parameters
    ----------
    keyframes : Keyframes
        M >= 2 keyframes in R^d.
    degree : int, default 3
        Odd degree: 1 (piecewise linear), 3 (C2 cubic), 5 or 7 (``MAX_DEGREE``).
    times : array-like, shape (M,), or {"uniform", "chord", "centripetal"}, optional
        Parameter values; default ``keyframes.times``, else uniform.
    bc : {"natural", "not-a-knot", "clamped"}, default "natural"
        End conditions for degree 2m+1 >= 3: ``"natural"`` sets the
        derivatives of order m+1..2m to zero at both ends (the second
        derivative for a cubic); ``"clamped"`` prescribes the derivatives of
        order 1..m (zero unless ``end_derivatives`` gives them);
        ``"not-a-knot"`` asks for continuity of higher derivatives at the knots
        next to the ends. Ignored for degree 1.
    end_derivatives : (array-like, array-like), optional
        With ``bc="clamped"``: the derivatives at the start and at the end,
        each of shape (m, d, d+1) (or (d, d+1) / homogeneous (d+1, d+1) for a cubic).

    Returns
    -------
    AffineSplineMotion
        Of the given degree, with a knot at every parameter value, meeting
        every keyframe to rounding error.

    Raises
    ------
    InputError
        For an even degree, an unknown end condition, too few keyframes for
        the end condition, or ill-shaped end derivatives.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> angles = np.linspace(0, np.pi / 2, 4)
    >>> rotations = [[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles]
    >>> keys = Keyframes(linear=rotations, translation=[[0, 0], [1, 0], [2, 1], [2, 2]])
    >>> motion = interpolate(keys)
    >>> motion
    <AffineSplineMotion (degree=3, dim=2, coefficients=6, domain=[0, 3])>
    >>> bool(np.allclose(motion([0, 1, 2, 3]), keys.matrices))
    True
    """
    p = check_positive_int(degree, "degree", minimum=1)
    if p % 2 == 0:
        raise InputError(f"Expected an odd `degree` (1, 3, 5, …) so that the knots sit at the keyframes, got {p}.")
    if p > MAX_DEGREE:
        raise InputError(
            f"Expected `degree` <= {MAX_DEGREE} for interpolation, got {p}: the collocation system of higher "
            "degrees is so ill-conditioned that the keyframes are met only to 1e-10 (degree 9) or worse; "
            "interpolate at a low degree and raise it afterwards (elevate_degree is exact)."
        )
    check_choice(bc, "bc", END_CONDITIONS)
    t = keyframes.resolved(times).times
    data = keyframes.coefficients  # (M, d, d+1)
    d = keyframes.dim
    half = (p - 1) // 2
    if end_derivatives is not None and bc != "clamped":
        raise InputError('`end_derivatives` goes with bc="clamped".')
    if p == 1:
        bc_type = None
    elif bc == "not-a-knot":
        bc_type = None
    elif bc == "natural":
        zero = np.zeros(data.shape[1:])
        conditions = [(order, zero) for order in range(half + 1, p)]
        bc_type = (conditions, conditions)
    else:
        if end_derivatives is None:
            start = end = np.zeros((half,) + data.shape[1:])
        else:
            if len(end_derivatives) != 2:
                raise InputError("Expected `end_derivatives` = (start, end).")
            start = _end_rows(end_derivatives[0], d, half, "end_derivatives[0]")
            end = _end_rows(end_derivatives[1], d, half, "end_derivatives[1]")
        bc_type = (
            [(order + 1, start[order]) for order in range(half)],
            [(order + 1, end[order]) for order in range(half)],
        )
    try:
        spline = make_interp_spline(t, data, k=p, bc_type=bc_type, axis=0)
    except (ValueError, np.linalg.LinAlgError) as error:
        raise InputError(
            f"Cannot interpolate {len(keyframes)} keyframes with degree {p} and bc={bc!r}: {error}"
        ) from error
    motion = AffineSplineMotion.construct_fast(spline.t, spline.c, p)
    # Not-a-knot drops the knots next to the ends; put them back (which changes
    # nothing) so that every keyframe parameter is a knot, as the refinement expects.
    missing = np.setdiff1d(t[1:-1], spline.t)
    return motion.insert_knots(missing) if missing.size else motion
