"""A banded Cholesky factorisation that shifts the diagonal where the matrix is indefinite (private kernel).

LAPACK's ``dpbtrf`` stops at the first pivot that is not positive. Starting
again from column 0 after each raise of the diagonal costs O(failures · N u²),
quadratic in the size for a Hessian with indefinite regions all along it. Here
the matrix is factored in segments of columns: a segment starts from the
Schur complement its predecessor leaves (only the top-left u × u block
changes), so a failed pivot costs one more factorisation of its own segment,
and the whole costs O(N u²) plus O(failures · segment · u²). A matrix that
needs no new shift is factored by one LAPACK call.

No API promise: shapes as documented.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg as la
from scipy.linalg import lapack

__all__ = ["shifted_cholesky", "upper_blocks_to_lower_banded"]


def shifted_cholesky(
    banded: np.ndarray,
    shift: np.ndarray,
    floor: np.ndarray,
    *,
    segment: int | None = None,
    max_failures: int = 1_000_000,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Lower banded Cholesky factor of H + diag(τ), τ raised only where a pivot fails.

    Parameters
    ----------
    banded : ndarray, shape (u + 1, N)
        H in LAPACK lower banded storage, ``banded[i - j, j] = H[i, j]``.
    shift : ndarray, shape (N,)
        The starting τ (not changed).
    floor : ndarray, shape (N,)
        Positive: where pivot k fails for the j-th time, τ on the window
        [k − u, k + u] (as far as it is not factored yet) becomes at least
        4^(j−1) · floor. Counting per pivot keeps the failures of neighbouring
        pivots, whose windows overlap, from multiplying each other's shifts.
    segment : int, optional
        Columns per segment (at least u + 1 are used); default max(8 (u + 1), 256).
    max_failures : int
        Give up (``LinAlgError``) after this many failed pivots.

    Returns
    -------
    factor : ndarray, shape (u + 1, N)
        L in lower banded storage, H + diag(τ) = L Lᵀ.
    shift : ndarray, shape (N,)
        The τ used.
    failures : int
        How many pivots failed.
    """
    u1, size = banded.shape
    u = u1 - 1
    # A segment must hold at least u columns: the rows below it couple to its last u columns only.
    width = max(segment or max(8 * u1, 256), u1)
    tau = np.array(shift, dtype=float)
    tries = np.zeros(size, dtype=int)
    # Most calls need no new shift: then one LAPACK call over everything does it. Where a pivot
    # fails instead, the columns before it form a positive definite leading block; the first
    # segment stops short of the shift's window [k − u, k + u] around the failed pivot k.
    # (Trials are made in Fortran order, so that LAPACK factors them in place instead of copying.)
    trial = np.array(banded, order="F")
    trial[0] += tau
    lower, info = lapack.dpbtrf(trial, lower=1, overwrite_ab=1)
    if info == 0:
        return lower, tau, 0
    factor = np.zeros_like(banded)
    first = info - 1 - u if info - 1 - u >= u1 else width
    failures = 0
    carry = None  # Schur correction (u × u) of the next segment's top-left block
    start = 0
    while start < size:
        stop = min(size, start + (first if start == 0 else width))
        while True:
            trial = np.array(banded[:, start:stop], order="F")
            trial[0] += tau[start:stop]
            if carry is not None:
                _subtract_lower(trial, carry)
            lower, info = lapack.dpbtrf(trial, lower=1, overwrite_ab=1)
            if info == 0:
                break
            if info < 0:  # pragma: no cover - argument error, cannot happen for these arrays
                raise la.LinAlgError(f"dpbtrf argument {-info} is invalid")
            failures += 1
            if failures > max_failures:
                raise la.LinAlgError("The shifted Hessian stayed indefinite.")
            k = start + info - 1
            window = slice(max(start, k - u), min(size, k + u + 1))
            tau[window] = np.maximum(tau[window], floor[window] * 4.0 ** tries[k])
            tries[k] += 1
        factor[:, start:stop] = lower
        if stop < size:
            carry = _coupling(banded, lower, stop, u, factor)
        start = stop
    return factor, tau, failures


@functools.lru_cache(maxsize=64)
def _triangle(count: int, u1: int) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and columns (offset, j) of the lower band entries of a count × count block (cached: read-only)."""
    offset, j = np.meshgrid(np.arange(min(u1, count)), np.arange(count), indexing="ij")
    keep = offset + j < count
    offset, j = offset[keep], j[keep]
    offset.setflags(write=False)
    j.setflags(write=False)
    return offset, j


def _dense_lower(band: np.ndarray, first: int, count: int) -> np.ndarray:
    """The dense (count × count) lower triangle of band storage, columns first .. first + count − 1."""
    offset, j = _triangle(count, band.shape[0])
    out = np.zeros((count, count))
    out[j + offset, j] = band[offset, first + j]
    return out


def _subtract_lower(trial: np.ndarray, block: np.ndarray) -> None:
    """trial's top-left block (lower storage) −= block (dense, symmetric, c × c), in place."""
    offset, j = _triangle(min(block.shape[0], trial.shape[1]), trial.shape[0])
    trial[offset, j] -= block[j + offset, j]


def _coupling(banded: np.ndarray, lower: np.ndarray, stop: int, u: int, factor: np.ndarray) -> np.ndarray:
    """L21 (rows stop .. stop + u − 1, the segment's last u columns) into ``factor``; returns L21 L21ᵀ.

    H21 L11ᵀ = L21 with L11 the segment factor's last u × u block: the rows
    below the segment touch no earlier column.
    """
    rows = min(u, banded.shape[1] - stop)
    cols = min(u, lower.shape[1])
    l11 = _dense_lower(lower, lower.shape[1] - cols, cols)
    # H21[i, j] = H[stop + i, stop − cols + j], inside the band where cols + i − j <= u
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    offset = cols + i - j
    keep = offset <= u
    h21 = np.zeros((rows, cols))
    h21[keep] = banded[offset[keep], stop - cols + j[keep]]
    l21 = la.solve_triangular(l11, h21.T, lower=True, check_finite=False).T
    factor[offset[keep], stop - cols + j[keep]] = l21[keep]
    return l21 @ l21.T


def upper_blocks_to_lower_banded(reduced: np.ndarray) -> tuple[np.ndarray, int]:
    """Block-banded upper storage (N, band, Da, Da) → LAPACK lower banded (u+1, N·Da)."""
    nb, band, Da, _ = reduced.shape
    u = band * Da - 1
    ab = np.zeros((u + 1, nb * Da))
    source, target = _banded_layout(nb, band, Da)
    ab.ravel()[target] = reduced.ravel()[source]
    return ab, u


@functools.lru_cache(maxsize=8)
def _banded_layout(nb: int, band: int, Da: int) -> tuple[np.ndarray, np.ndarray]:
    """Where each entry of the block storage goes in the flat lower banded array (it depends on shapes only).

    Every Newton step of a problem reduces a Hessian of the same shape: working
    the indices out once saves most of the reduction's time.
    """
    f = np.arange(nb)[:, None, None, None]
    delta = np.arange(band)[None, :, None, None]
    e = np.arange(Da)[None, None, :, None]
    e2 = np.arange(Da)[None, None, None, :]
    row = f * Da + e  # block (f, f+δ), entry (e, e2): H[row, col]
    col = (f + delta) * Da + e2
    # Lower storage wants i >= j: the transpose entry H[col, row] = H[row, col].
    i, j = np.broadcast_arrays(col, row)
    keep = (i >= j) & (np.broadcast_to(f + delta, i.shape) < nb)
    source = np.flatnonzero(keep.ravel())
    target = ((i - j) * (nb * Da) + j)[keep]
    source.setflags(write=False)
    target.setflags(write=False)
    return source, target
