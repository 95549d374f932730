"""The band of the inverse of a block-banded SPD matrix, for the trace of an influence matrix (private kernel).

:func:`influence_trace` gives tr(H⁻¹ K) for symmetric matrices H (positive
definite) and K of the same block-banded pattern, from the banded Cholesky
factor H = L Lᵀ, with Takahashi's recurrence for the entries of Z = H⁻¹
inside the band: from Z L = L⁻ᵀ (upper triangular, diagonal blocks L_jj⁻ᵀ),
column block j of it reads, for i >= j,

    Z_ij L_jj + Σ_{k=j+1}^{j+p} Z_ik L_kj = δ_ij L_jj⁻ᵀ,

so sweeping j from the last block to the first needs only the p × p blocks
of Z already found below and right of (j, j): O(n (pD)³) work and O(pD)²
memory, exactly (no sampling). The NumPy sweep is the reference; a numba
copy of the same loop runs on large problems. No API promise.

References
----------
.. [1] K. Takahashi, J. Fagan, M.-S. Chen, "Formation of a sparse bus impedance matrix and its
   application to short circuit study", Proc. 8th PICA Conference, 1973.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg as la

from . import compiled as _kernels

__all__ = ["factor_blocks", "influence_trace"]

# From this many block columns on, the compiled sweep runs (when numba is there).
_NUMBA_BLOCKS = 48


def factor_blocks(factor: np.ndarray, n: int, D: int, p: int) -> np.ndarray:
    """The blocks L_{j+δ, j} (δ = 0..p) of a lower banded Cholesky factor, shape (n + p, p + 1, D, D).

    ``factor`` is LAPACK lower banded storage (u + 1, n D) with u = (p + 1) D − 1;
    block rows past the last are zero (padding for the sweep).
    """
    u = factor.shape[0] - 1
    delta = np.arange(p + 1)[:, None, None]
    r = np.arange(D)[None, :, None]
    c = np.arange(D)[None, None, :]
    offset = delta * D + r - c  # (p+1, D, D)
    valid = (offset >= 0) & (offset <= u)
    out = np.zeros((n + p, p + 1, D, D))
    j = np.arange(n)[:, None, None, None]
    col = j * D + c  # (n, 1, 1, D) broadcast
    rows_exist = (j + delta[None]) < n
    mask = valid[None] & rows_exist
    values = factor[np.broadcast_to(np.where(valid, offset, 0)[None], mask.shape), np.broadcast_to(col, mask.shape)]
    out[:n] = np.where(mask, values, 0.0)
    return out


def influence_trace(factor: np.ndarray, blocks: np.ndarray) -> float:
    """tr(H⁻¹ K) from H's lower banded Cholesky factor and K's block-banded upper storage.

    Parameters
    ----------
    factor : ndarray, shape ((p + 1) D, n D)
        L in LAPACK lower banded storage, H = L Lᵀ, H block banded with p off-diagonal blocks.
    blocks : ndarray, shape (n, p + 1, D, D)
        ``blocks[j, δ] = K[j, j + δ]`` (the :class:`~affmotion.objectives.assembly.Assembly` layout).

    Returns
    -------
    float
    """
    n, w, D, _ = blocks.shape
    p = w - 1
    lb = factor_blocks(factor, n, D, p)
    if n >= _NUMBA_BLOCKS and _kernels.large(_kernels.MIN_SPANS):
        return float(_compiled()(lb, np.ascontiguousarray(blocks)))
    return _sweep(lb, blocks)


def _sweep(lb: np.ndarray, blocks: np.ndarray) -> float:
    """The reference: Takahashi's sweep in NumPy, one block column at a time."""
    n, w, D, _ = blocks.shape
    p = w - 1
    pD = p * D
    window = np.zeros((pD, pD))  # Z over the block indices j+1 .. j+p (zero past the end)
    total = 0.0
    for j in range(n - 1, -1, -1):
        ljj = lb[j, 0]
        lcol = lb[j, 1:].reshape(pD, D) if p else np.zeros((0, D))
        inv_t = la.solve_triangular(ljj, np.eye(D), lower=True, trans="T")  # L_jj⁻ᵀ
        # Z_below = −W Lcol L_jj⁻¹
        below = -la.solve_triangular(ljj, (window @ lcol).T, lower=True, trans="T").T
        diag = la.solve_triangular(ljj, (inv_t - below.T @ lcol).T, lower=True, trans="T").T
        diag = 0.5 * (diag + diag.T)
        total += float(np.sum(diag * blocks[j, 0]))
        for delta in range(1, p + 1):
            if j + delta < n:
                total += 2.0 * float(np.sum(below[(delta - 1) * D : delta * D].T * blocks[j, delta]))
        if p:
            shifted = np.empty_like(window)
            shifted[:D, :D] = diag
            shifted[:D, D:] = below[: pD - D].T
            shifted[D:, :D] = below[: pD - D]
            shifted[D:, D:] = window[: pD - D, : pD - D]
            window = shifted
    return total


@functools.cache
def _compiled():
    """The numba copy of :func:`_sweep` (compiled once per machine, cached on disk)."""
    from . import influence_numba as _fit_numba

    return _fit_numba.sweep
