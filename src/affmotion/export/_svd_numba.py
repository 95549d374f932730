"""The sequential alignment of :func:`affmotion.export.svd_factors`, compiled (private; numba).

The same steps as ``gltf._aligned`` for every sample in turn — the signed
permutation of the SVD nearest the previous factors (U and V kept
rotations), then the Procrustes turn within equal singular values — as one
loop that numba compiles, because the Python loop costs about half a
millisecond a sample (5 minutes for the 600 000 samples of 3 000 keyframes
at 200 fps). Used by ``svd_factors`` for long sequences when numba imports;
the tests check it against the Python steps.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["align"]

# itertools.permutations(range(3)) in its order, and each permutation matrix's determinant
_PERMUTATIONS = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]])
_PARITIES = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


@numba.njit(cache=True)
def _best_signs(dots: np.ndarray, parity: float) -> np.ndarray:
    signs = np.where(dots < 0, -1.0, 1.0)
    if signs[0] * signs[1] * signs[2] != parity:
        k = np.argmin(np.abs(dots))
        signs[k] = -signs[k]
    return signs


@numba.njit(cache=True)
def _procrustes(u: np.ndarray, v: np.ndarray, u0: np.ndarray, v0: np.ndarray, group: np.ndarray) -> None:
    """Turn the columns ``group`` of u and v together to those of u0 and v0 (in place), a rotation."""
    n = group.size
    m = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            for r in range(3):
                m[i, j] += u[r, group[i]] * u0[r, group[j]] + v[r, group[i]] * v0[r, group[j]]
    a, _, bt = np.linalg.svd(m)
    q = a @ bt
    if np.linalg.det(q) < 0:
        a[:, n - 1] = -a[:, n - 1]
        q = a @ bt
    gu = np.empty((3, n))
    gv = np.empty((3, n))
    for j in range(n):
        gu[:, j] = u[:, group[j]]
        gv[:, j] = v[:, group[j]]
    tu, tv = gu @ q, gv @ q
    for j in range(n):
        u[:, group[j]] = tu[:, j]
        v[:, group[j]] = tv[:, j]


@numba.njit(cache=True)
def _align_one(u: np.ndarray, s: np.ndarray, v: np.ndarray, u0: np.ndarray, v0: np.ndarray) -> None:
    best = -np.inf
    bu, bs, bv = u.copy(), s.copy(), v.copy()
    for p in range(6):
        perm, parity = _PERMUTATIONS[p], _PARITIES[p]
        up, vp, sp = np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
        for j in range(3):
            up[:, j], vp[:, j], sp[j] = u[:, perm[j]], v[:, perm[j]], s[perm[j]]
        cu, cv = np.zeros(3), np.zeros(3)
        for j in range(3):
            for r in range(3):
                cu[j] += u0[r, j] * up[r, j]
                cv[j] += v0[r, j] * vp[r, j]
        du, dv = _best_signs(cu, parity), _best_signs(cv, parity)
        value = du @ cu + dv @ cv
        if value > best:
            best = value
            for j in range(3):
                bu[:, j], bv[:, j], bs[j] = up[:, j] * du[j], vp[:, j] * dv[j], sp[j] * du[j] * dv[j]
    u[:], s[:], v[:] = bu, bs, bv
    tol = 1e-12 * max(1.0, np.max(np.abs(s)))
    order = np.argsort(s)
    start = 0
    for i in range(1, 4):  # the runs of equal singular values in sorted order
        if i == 3 or abs(s[order[i]] - s[order[i - 1]]) > tol:
            if i - start > 1:
                _procrustes(u, v, u0, v0, order[start:i].copy())
            start = i


@numba.njit(cache=True)
def align(u: np.ndarray, s: np.ndarray, v: np.ndarray, u0: np.ndarray, v0: np.ndarray) -> None:
    """Align the factors (F, 3, 3), (F, 3), (F, 3, 3) in place, each to the one before (the first to u0, v0)."""
    pu, pv = u0.copy(), v0.copy()
    for k in range(u.shape[0]):
        _align_one(u[k], s[k], v[k], pu, pv)
        pu, pv = u[k].copy(), v[k].copy()
