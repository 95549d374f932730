"""Array kernels for affine maps ``x ↦ v + A x``: pure functions on checked arrays.

Like :mod:`affmotion._kernel.bspline` this is a kernel layer with no API promise: no
validation, shapes as documented, used by the public modules.
"""

from __future__ import annotations

import numpy as np

__all__ = ["apply_rows", "homogeneous", "homogeneous_rows", "rows_of"]


def homogeneous_rows(rows: np.ndarray, derivative: bool = False) -> np.ndarray:
    """Append the last row of homogeneous matrices to their top rows.

    Parameters
    ----------
    rows : ndarray, shape (..., d, d+1)
        ``[A | v]``.
    derivative : bool, default False
        Append ``[0, …, 0]`` (a derivative of a motion) instead of ``[0, …, 0, 1]``.

    Returns
    -------
    matrices : ndarray, shape (..., d+1, d+1)
    """
    last = np.zeros(rows.shape[-1])
    if not derivative:
        last[-1] = 1.0
    # One concatenation: much faster for many matrices than zero-filling and assigning.
    return np.concatenate([rows, np.broadcast_to(last, (*rows.shape[:-2], 1, rows.shape[-1]))], axis=-2)


def rows_of(linear: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """``[A | v]`` from A (..., d, d) and v (..., d): shape (..., d, d+1)."""
    return np.concatenate([linear, translation[..., None]], axis=-1)


def homogeneous(linear: np.ndarray, translation: np.ndarray, derivative: bool = False) -> np.ndarray:
    """Stack linear parts and translations into homogeneous matrices.

    Parameters
    ----------
    linear : ndarray, shape (..., d, d)
    translation : ndarray, shape (..., d)
    derivative : bool, default False
        Last row ``[0, …, 0]`` instead of ``[0, …, 0, 1]``.

    Returns
    -------
    matrices : ndarray, shape (..., d+1, d+1)
        ``[[A, v], [0, 1]]``.
    """
    return homogeneous_rows(rows_of(linear, translation), derivative)


def apply_rows(rows: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Images ``v + A x`` of points under stacked affine maps.

    Parameters
    ----------
    rows : ndarray, shape (..., d, d+1)
        ``[A | v]``.
    points : ndarray, shape (N, d)

    Returns
    -------
    images : ndarray, shape (..., N, d)
    """
    return np.einsum("...rc,nc->...nr", rows[..., :-1], points) + rows[..., None, :, -1]
