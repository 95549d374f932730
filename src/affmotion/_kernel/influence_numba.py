"""The numba copy of Takahashi's sweep in :mod:`affmotion._kernel.influence` (private; imported only for large fits)."""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)


@jit
def lower_solve_t(ljj, rhs):
    # X with L_jjᵀ X = rhs (back substitution), rhs (D, m)
    D, m = rhs.shape
    x = rhs.copy()
    for i in range(D - 1, -1, -1):
        for k in range(i + 1, D):
            lki = ljj[k, i]
            for col in range(m):
                x[i, col] -= lki * x[k, col]
        inv = 1.0 / ljj[i, i]
        for col in range(m):
            x[i, col] *= inv
    return x


@jit
def sweep(lb, blocks):
    n, w, D, _ = blocks.shape
    p = w - 1
    pD = p * D
    window = np.zeros((pD, pD))
    shifted = np.zeros((pD, pD))
    eye = np.eye(D)
    total = 0.0
    for j in range(n - 1, -1, -1):
        ljj = lb[j, 0].copy()
        lcol = lb[j, 1:].copy().reshape(pD, D)
        inv_t = lower_solve_t(ljj, eye)
        below = -lower_solve_t(ljj, (window @ lcol).T.copy()).T.copy()
        rhs = inv_t - below.T.copy() @ lcol
        diag = lower_solve_t(ljj, rhs.T.copy()).T.copy()
        diag = 0.5 * (diag + diag.T)
        total += np.sum(diag * blocks[j, 0])
        for delta in range(1, p + 1):
            if j + delta < n:
                total += 2.0 * np.sum(below[(delta - 1) * D : delta * D].T * blocks[j, delta])
        if p:
            shifted[:D, :D] = diag
            shifted[:D, D:] = below[: pD - D].T
            shifted[D:, :D] = below[: pD - D]
            shifted[D:, D:] = window[: pD - D, : pD - D]
            window, shifted = shifted, window
    return total
