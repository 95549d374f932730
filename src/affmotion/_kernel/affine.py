"""Array kernels for affine maps ``x ↦ v + A x``: pure functions on checked arrays.

Like :mod:`affmotion._kernel.bspline` this is a kernel layer with no API promise: no
validation, shapes as documented, used by the public modules.
"""

from __future__ import annotations

import numpy as np

__all__ = ["apply_rows", "gram", "homogeneous", "homogeneous_rows", "inner_products", "rows_of"]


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


def gram(a: np.ndarray) -> np.ndarray:
    """``AᵀA`` of stacked matrices, by ``swapaxes(a, -1, -2) @ a``.

    Parameters
    ----------
    a : ndarray, shape (..., r, c)

    Returns
    -------
    ndarray, shape (..., c, c)
    """
    return np.swapaxes(a, -1, -2) @ a


def inner_products(linear: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Gram matrices ``g[n, i, j] = (A_n q_i)ᵀ (A_n q_j)`` of test vectors under stacked linear maps.

    From the images A_n q_i by two einsums; not ``q gram(A) qᵀ``, which rounds differently.

    Parameters
    ----------
    linear : ndarray, shape (n, d, d)
    q : ndarray, shape (T, d)

    Returns
    -------
    ndarray, shape (n, T, T)
    """
    images = np.einsum("nrc,ic->nri", linear, q)
    return np.einsum("nri,nrj->nij", images, images)
