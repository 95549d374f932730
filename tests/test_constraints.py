"""Tests for affmotion.solve.constraints.InterpolationConstraints.

The oracle is dense linear algebra on SciPy's collocation matrix
(``BSpline.design_matrix``): given the pivot control points, the interpolating
coefficients are C_π = B_π⁻¹ (K − B_free F), so Z = [I; −B_π⁻¹ B_free] and the
reduced derivatives are Zᵀ g and Zᵀ H Z, all computed densely here.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from affmotion import AffineSplineMotion, ComputationError, Energy, InputError, Keyframes, Rigidity, interpolate
from affmotion._kernel import compiled as _kernels
from affmotion.objectives.assembly import Assembly
from affmotion.solve.constraints import InterpolationConstraints


def amax(x):
    """Largest magnitude, 1 for empty arrays (a scale for tolerances)."""
    return float(np.max(np.abs(x), initial=0.0)) or 1.0


def random_keys(rng, count, dim):
    linear = np.eye(dim) + 0.6 * rng.standard_normal((count, dim, dim))
    return Keyframes(linear=linear, translation=3 * rng.standard_normal((count, dim)))


def random_times(rng, count):
    return np.concatenate([[0.0], np.cumsum(rng.uniform(0.4, 2.0, size=count - 1))])


def build(rng, *, dim=2, count=5, degree=3, knots="all", elevate=0, mask="all"):
    """A refined interpolant, its constraints and the dense oracle pieces."""
    keys = random_keys(rng, count, dim)
    t = random_times(rng, count)
    motion = interpolate(keys, degree, times=t)
    if knots == "all":  # one knot in every interval: the decoupled case
        new = t[:-1] + rng.uniform(0.2, 0.8, size=count - 1) * np.diff(t)
    elif knots == "some":  # knots in some intervals only: coupled conditions
        chosen = np.arange(count - 1)[::2]
        new = t[chosen] + rng.uniform(0.2, 0.8, size=chosen.size) * np.diff(t)[chosen]
    elif knots == "one":
        new = t[1:2] + 0.5 * (t[2] - t[1])
    else:
        new = np.array([])
    motion = motion.insert_knots(new)
    if elevate:
        motion = motion.elevate_degree(elevate)
    D = dim * (dim + 1)
    if mask == "all":
        active = np.ones(D, dtype=bool)
    elif mask == "linear":
        active = np.tile(np.r_[np.ones(dim, dtype=bool), False], dim)
    else:
        active = rng.random(D) < 0.6
        active[0] = True
    targets = keys.coefficients.reshape(count, D)
    constraints = InterpolationConstraints(motion.knots, motion.degree, t, targets, active)
    return keys, t, motion, constraints, targets, active


def dense_oracle(motion, t, constraints):
    B = BSpline.design_matrix(t, motion.knots, motion.degree).toarray()
    pivots, free = constraints.pivots, constraints.free
    n = B.shape[1]
    assert np.array_equal(np.sort(np.r_[pivots, free]), np.arange(n))
    assert pivots.size == t.size
    B_piv = B[:, pivots]
    assert np.linalg.cond(B_piv) < 1e8
    Z = np.zeros((n, free.size))
    Z[free] = np.eye(free.size)
    Z[pivots] = -np.linalg.solve(B_piv, B[:, free])
    return B, Z


def dense_hessian(blocks):
    n, width, D, _ = blocks.shape
    H = np.zeros((n * D, n * D))
    for k in range(n):
        for j in range(width):
            if k + j < n:
                H[k * D : (k + 1) * D, (k + j) * D : (k + j + 1) * D] = blocks[k, j]
                if j:
                    H[(k + j) * D : (k + j + 1) * D, k * D : (k + 1) * D] = blocks[k, j].T
    return H


def from_lower_banded(ab):
    u1, N = ab.shape
    H = np.zeros((N, N))
    for k in range(u1):
        idx = np.arange(N - k)
        H[idx + k, idx] = ab[k, : N - k]
        H[idx, idx + k] = ab[k, : N - k]
    return H


def random_blocks(rng, n, width, D):
    blocks = rng.standard_normal((n, width, D, D))
    blocks[:, 0] = blocks[:, 0] + np.swapaxes(blocks[:, 0], 1, 2)
    return blocks


CASES = [
    dict(dim=2, knots="all"),
    dict(dim=3, knots="all"),
    dict(dim=2, knots="some"),
    dict(dim=3, knots="some", mask="linear"),
    dict(dim=2, knots="one", count=6),
    dict(dim=2, knots="none"),
    dict(dim=2, knots="all", degree=5),
    dict(dim=2, knots="some", degree=5, mask="random"),
    dict(dim=3, knots="all", elevate=1, mask="linear"),
    dict(dim=2, knots="some", elevate=2, mask="random"),
    dict(dim=2, knots="all", degree=1),
    dict(dim=2, knots="none", degree=1, count=3),
]


def case_id(case):
    return "-".join(f"{k}={v}" for k, v in case.items())


@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_coefficients_meet_keyframes_and_match_dense_solution(case):
    rng = np.random.default_rng(zlib.crc32(case_id(case).encode()))
    keys, t, motion, constraints, targets, active = build(rng, **case)
    B, _Z = dense_oracle(motion, t, constraints)
    n, D = B.shape[1], targets.shape[1]
    base = motion.coefficients.reshape(n, D) + 0.1 * rng.standard_normal((n, D))
    scale = np.max(np.abs(targets))
    for _ in range(3):
        F = 2.0 * rng.standard_normal((constraints.n_free, int(active.sum())))
        full = constraints.coefficients(F, base)
        assert full.shape == (n, D)
        # Every keyframe met on the optimised entries; the others are the base's.
        assert np.max(np.abs(B @ full[:, active] - targets[:, active])) <= 1e-12 * max(scale, np.max(np.abs(full)))
        assert np.array_equal(full[:, ~active], base[:, ~active])
        assert np.array_equal(full[constraints.free][:, active], F)
        # The dense solution for the same pivots.
        pivot_values = np.linalg.solve(B[:, constraints.pivots], targets[:, active] - B[:, constraints.free] @ F)
        assert np.allclose(
            full[constraints.pivots][:, active], pivot_values, rtol=1e-12, atol=1e-12 * np.max(np.abs(pivot_values))
        )
        assert np.allclose(constraints.free_values(full), F, rtol=0, atol=0)
    # project: pivots recomputed over all entries, the motion then interpolates.
    projected = constraints.project(base)
    assert np.max(np.abs(B @ projected - targets)) <= 1e-12 * max(scale, np.max(np.abs(projected)))
    assert np.array_equal(projected[constraints.free], base[constraints.free])
    moved = motion.with_coefficients(projected.reshape(motion.coefficients.shape))
    assert np.max(np.abs(moved.rows(t) - keys.coefficients)) <= 1e-12 * max(scale, 1.0)


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "numba"])
@pytest.mark.parametrize("case", CASES, ids=case_id)
def test_reduced_gradient_hessian_and_step(case, compiled, monkeypatch):
    # The reduction to banded storage has a compiled twin for large problems: here on every size.
    if compiled and _kernels._compiled() is None:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(_kernels, "MIN_SPANS", 1 if compiled else 10**12)
    rng = np.random.default_rng(zlib.crc32(("g" + case_id(case)).encode()))
    keys, t, motion, constraints, targets, active = build(rng, **case)
    B, Z = dense_oracle(motion, t, constraints)
    n, D = B.shape[1], targets.shape[1]
    Da = int(active.sum())
    # Z itself (the library's sparse map) and the linear part of `coefficients`.
    assert np.allclose(constraints.Z.toarray(), Z, rtol=1e-12, atol=1e-12 * amax(Z))
    assert np.max(np.abs(B @ Z), initial=0.0) <= 1e-12 * amax(Z)
    g = rng.standard_normal((n, D))
    reduced = constraints.reduce_gradient(g)
    assert reduced.shape == (constraints.n_free, Da)
    expected = Z.T @ g[:, active]
    assert np.allclose(reduced, expected, rtol=1e-12, atol=1e-12 * amax(expected))
    base = motion.coefficients.reshape(n, D)
    F = constraints.free_values(base)
    step = rng.standard_normal(F.shape)
    full_step = constraints.step(step)
    assert full_step.shape == (n, D)
    assert np.all(full_step[:, ~active] == 0)
    difference = constraints.coefficients(F + step, base) - constraints.coefficients(F, base)
    assert np.allclose(full_step, difference, rtol=0, atol=1e-12 * max(amax(difference), 1.0))
    assert np.allclose(full_step[:, active], Z @ step, rtol=1e-12, atol=1e-12 * amax(Z @ step))
    # The reduced Hessian, twice (the reduction map is cached), from random and real blocks.
    width = motion.degree + 1
    selector = (np.arange(n)[:, None] * D + np.flatnonzero(active)).ravel()
    Zk = np.kron(Z, np.eye(Da))
    acc = Assembly(motion)
    (Rigidity() + 0.2 * Energy(rng.standard_normal((2, keys.dim)))).assemble(acc, 1.0)
    for blocks in (random_blocks(rng, n, width, D), random_blocks(rng, n, width, D), acc.blocks):
        H = dense_hessian(blocks)
        assert np.allclose(H, H.T)
        reduced_h = Zk.T @ H[np.ix_(selector, selector)] @ Zk
        ab, u = constraints.reduce_hessian(blocks)
        assert ab.shape == (u + 1, constraints.n_free * Da)
        rebuilt = from_lower_banded(ab)
        tol = 1e-11 * amax(reduced_h)
        assert np.max(np.abs(rebuilt - reduced_h), initial=0.0) <= tol
        # Nothing of Zᵀ H Z lies outside the band that was kept.
        i, j = np.indices(reduced_h.shape)
        assert np.max(np.abs(reduced_h[np.abs(i - j) > u]), initial=0.0) <= tol


def test_decoupled_and_coupled_paths_are_both_exercised():
    rng = np.random.default_rng(5)
    for knots, want_coupled in (("all", False), ("some", True), ("none", True)):
        _keys, t, motion, constraints, _targets, _active = build(rng, knots=knots)
        B = BSpline.design_matrix(t, motion.knots, motion.degree).toarray()
        touched = np.count_nonzero(B[:, constraints.pivots], axis=0)
        owned = touched == 1
        assert owned.any()
        assert (not owned.all()) == want_coupled
        if knots == "all":
            # Decoupled: every pivot row of Z has at most p entries (sparse and banded).
            assert np.max(np.diff(constraints.Z.tocsr().indptr)[constraints.pivots]) <= motion.degree


@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(3, 7),
    degree=st.sampled_from([1, 3, 5]),
    knots=st.sampled_from(["all", "some", "one", "none"]),
)
@settings(max_examples=20, deadline=None)
def test_keyframes_met_for_random_unknowns(seed, count, degree, knots):
    rng = np.random.default_rng(seed)
    if knots == "one" and count < 3:
        knots = "all"
    keys, t, motion, constraints, targets, _active = build(rng, count=count, degree=degree, knots=knots)
    n, D = motion.coefficients.shape[0], targets.shape[1]
    F = 5.0 * rng.standard_normal((constraints.n_free, D))
    full = constraints.coefficients(F, motion.coefficients.reshape(n, D))
    moved = motion.with_coefficients(full.reshape(motion.coefficients.shape))
    error = np.max(np.abs(moved.rows(t) - keys.coefficients))
    assert error <= 1e-12 * max(np.max(np.abs(full)), np.max(np.abs(targets)))


def test_errors():
    keys = Keyframes(linear=[np.eye(2)] * 3)
    targets = keys.coefficients.reshape(3, 6)
    active = np.ones(6, dtype=bool)
    line = AffineSplineMotion.bezier([np.eye(3), np.eye(3)])
    # Three conditions on a motion with two control points.
    with pytest.raises(ComputationError, match="insert knots"):
        InterpolationConstraints(line.knots, 1, np.array([0.0, 0.5, 1.0]), targets, active)
    with pytest.raises(InputError, match="outside"):
        InterpolationConstraints(line.knots, 1, np.array([0.0, 0.5, 1.5]), targets, active)
    with pytest.raises(InputError, match="outside"):
        InterpolationConstraints(line.knots, 1, np.array([-0.5, 0.5, 1.0]), targets, active)
