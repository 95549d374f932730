"""Tests for the segmented, locally shifted banded Cholesky factorisation (affmotion._kernel.banded)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
from hypothesis import given, settings
from hypothesis import strategies as st

from affmotion._kernel.banded import shifted_cholesky


def _banded_matrix(rng, size, u, indefinite=()):
    """A symmetric banded matrix in lower storage: diagonally dominant (SPD), minus a bump over the ranges."""
    banded = np.zeros((u + 1, size))
    for offset in range(1, u + 1):
        banded[offset, : size - offset] = rng.normal(size=size - offset)
    row_sums = np.zeros(size)
    for offset in range(1, u + 1):
        row_sums[: size - offset] += np.abs(banded[offset, : size - offset])
        row_sums[offset:] += np.abs(banded[offset, : size - offset])
    banded[0] = row_sums + 1.0 + rng.uniform(0, 1, size)
    for lo, hi in indefinite:
        banded[0, lo:hi] -= 4.0 * u + 4 + row_sums[lo:hi]
    return banded


def _dense_from_lower(band):
    u1, size = band.shape
    out = np.zeros((size, size))
    for offset in range(u1):
        out += np.diag(band[offset, : size - offset], -offset)
    return out


@settings(max_examples=25, deadline=None)
@given(size=st.integers(1, 60), u=st.integers(0, 7), segment=st.integers(1, 20), seed=st.integers(0, 2**16))
def test_positive_definite_matrices_factor_as_lapack_does(size, u, segment, seed):
    u = min(u, size - 1)
    banded = _banded_matrix(np.random.default_rng(seed), size, u)
    factor, tau, failures = shifted_cholesky(banded, np.zeros(size), np.ones(size), segment=segment)
    assert failures == 0 and not tau.any()
    np.testing.assert_allclose(factor, la.cholesky_banded(banded, lower=True), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("segment", [5, 16, None])
def test_indefinite_regions_are_shifted_locally(segment):
    rng = np.random.default_rng(3)
    size, u = 400, 6
    banded = _banded_matrix(rng, size, u, indefinite=[(50, 60), (300, 305)])
    dense = _dense_from_lower(banded)
    dense = dense + np.tril(dense, -1).T
    factor, tau, failures = shifted_cholesky(banded, np.zeros(size), np.full(size, 1e-2), segment=segment)
    assert failures > 0
    lower = _dense_from_lower(factor)
    np.testing.assert_allclose(lower @ lower.T, dense + np.diag(tau), rtol=0, atol=1e-10 * np.abs(dense).max())
    shifted = np.flatnonzero(tau)
    # the shift stays within a bandwidth of the indefinite regions
    near = np.zeros(size, dtype=bool)
    for lo, hi in [(50, 60), (300, 305)]:
        near[max(0, lo - 2 * u) : hi + 2 * u] = True
    assert near[shifted].all()


def test_restarts_cost_a_segment_not_the_whole_matrix(monkeypatch):
    # indefinite all along: restarting from column 0 made this quadratic in the size
    import affmotion._kernel.banded as module

    rng = np.random.default_rng(5)
    size, u, segment = 20_000, 8, 256
    regions = [(k, k + 3) for k in range(100, size - 10, 200)]
    banded = _banded_matrix(rng, size, u, indefinite=regions)
    factored = []
    original = module.lapack.dpbtrf

    def counting(ab, **kwargs):
        factored.append(ab.shape[1])
        return original(ab, **kwargs)

    monkeypatch.setattr(module.lapack, "dpbtrf", counting)
    _, tau, failures = shifted_cholesky(banded, np.zeros(size), np.full(size, 1e-2), segment=segment)
    assert failures >= len(regions)
    # one try of the whole, then every column once, and one segment more per failed pivot
    assert factored[0] == size
    assert sum(factored) <= 2 * size + failures * segment
    assert np.count_nonzero(tau) <= len(regions) * (3 + 2 * u)


def test_positive_definite_matrix_takes_one_lapack_call(monkeypatch):
    import affmotion._kernel.banded as module

    banded = _banded_matrix(np.random.default_rng(8), 3000, 6)
    calls = []
    original = module.lapack.dpbtrf

    def counting(ab, **kwargs):
        calls.append(ab.shape[1])
        return original(ab, **kwargs)

    monkeypatch.setattr(module.lapack, "dpbtrf", counting)
    factor, tau, failures = shifted_cholesky(banded, np.zeros(3000), np.full(3000, 1e-2), segment=256)
    assert calls == [3000] and failures == 0 and not np.any(tau)
    np.testing.assert_allclose(factor, la.cholesky_banded(banded, lower=True), rtol=1e-13, atol=1e-13)
