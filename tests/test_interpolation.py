"""Tests for affmotion.solve.interpolation against per-entry SciPy interpolation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, make_interp_spline

from affmotion import Keyframes, interpolate, parameterize

SCIPY_BC = {"natural": "natural", "not-a-knot": None, "clamped": "clamped"}


def _keys(seed, M, d, times=None):
    rng = np.random.default_rng(seed)
    return Keyframes(linear=rng.normal(size=(M, d, d)), translation=rng.normal(size=(M, d)) * 3, times=times)


def _random_times(seed, M):
    rng = np.random.default_rng(seed)
    return rng.uniform(-2, 2) + np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 2.0, size=M - 1))])


def _limits(motion, x, nu):
    """Exact left and right limits of the nu-th derivative (left: reflected spline)."""
    t, c, k = motion.knots, motion.coefficients, motion.degree
    right = BSpline(t, c, k)(x, nu)
    left = (-1) ** nu * BSpline(-t[::-1], c[::-1], k)(-np.asarray(x), nu)
    return left, right


def _scale(keys):
    return max(1.0, np.abs(keys.coefficients).max())


CASES = [(2, "natural")] + [(M, bc) for M in (4, 7, 20) for bc in ("natural", "not-a-knot", "clamped")]


@pytest.mark.parametrize("M, bc", CASES)
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("uniform", [True, False])
def test_entrywise_scipy(M, bc, d, uniform):
    seed = 1000 * M + 10 * d + uniform
    keys = _keys(seed, M, d)
    times = np.arange(M, dtype=float) if uniform else _random_times(seed, M)
    motion = interpolate(keys, times=None if uniform else times, bc=bc)
    assert motion.degree == 3
    assert motion.domain == (times[0], times[-1])
    rng = np.random.default_rng(seed + 1)
    x = np.concatenate([rng.uniform(times[0], times[-1], size=500), times])
    rows = motion.rows(x)
    data = keys.coefficients
    worst = 0.0
    for r in range(d):
        for c in range(d + 1):
            entry = make_interp_spline(times, data[:, r, c], k=3, bc_type=SCIPY_BC[bc])
            worst = max(worst, np.abs(rows[:, r, c] - entry(x)).max())
            for nu in (1, 2):
                # derivatives as well, relative to their size
                expected = entry(x, nu)
                got = motion.rows(x, nu)[:, r, c]
                assert np.abs(got - expected).max() <= 1e-11 * max(1.0, np.abs(expected).max())
    assert worst <= 1e-12 * _scale(keys)


@pytest.mark.parametrize("bc", ["natural", "not-a-knot", "clamped"])
@pytest.mark.parametrize("degree", [1, 3, 5])
def test_keyframes_met_and_knots(bc, degree):
    M, d = 9, 3
    keys = _keys(7 + degree, M, d)
    times = _random_times(8 + degree, M)
    motion = interpolate(keys, degree, times=times, bc=bc)
    assert motion.degree == degree
    values = motion(times)
    assert np.abs(values - keys.matrices).max() <= 1e-12 * _scale(keys)
    # a knot at every parameter value, each interior one simple
    expected_knots = np.r_[[times[0]] * (degree + 1), times[1:-1], [times[-1]] * (degree + 1)]
    np.testing.assert_array_equal(motion.knots, expected_knots)
    assert np.all(np.isin(times, motion.knots))


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    M=st.integers(4, 12),
    d=st.sampled_from([2, 3]),
    bc=st.sampled_from(["natural", "not-a-knot", "clamped"]),
)
def test_interpolates_random(seed, M, d, bc):
    keys = _keys(seed, M, d)
    times = _random_times(seed, M)
    motion = interpolate(keys.with_times(times), bc=bc)  # times from the keyframes
    assert motion.domain == (times[0], times[-1])
    assert np.abs(motion(times) - keys.matrices).max() <= 1e-12 * _scale(keys)
    assert np.all(np.isin(times, motion.knots))


@pytest.mark.parametrize("bc", ["natural", "not-a-knot", "clamped"])
def test_c2_but_not_c3(bc):
    M, d = 8, 2
    keys = _keys(30, M, d)
    times = _random_times(31, M)
    motion = interpolate(keys, times=times, bc=bc)
    rng = np.random.default_rng(32)
    x = rng.uniform(times[0], times[-1], 400)
    sizes = [max(1.0, np.abs(motion.rows(x, nu)).max()) for nu in range(4)]
    third_jumps = []
    for tau in times[1:-1]:
        for nu in range(3):
            left, right = _limits(motion, tau, nu)
            assert np.abs(left - right).max() <= 1e-11 * sizes[nu]
        left, right = _limits(motion, tau, 3)
        third_jumps.append(np.abs(left - right).max())
        # central differences agree with the exact limits: the second derivative does not jump
        h = 1e-7
        assert np.abs(motion(tau - h, 2) - motion(tau + h, 2)).max() <= 1e-5 * sizes[2]
    third_jumps = np.array(third_jumps)
    if bc == "not-a-knot":
        # not-a-knot: the third derivative is continuous at the second and second-last keyframe
        assert third_jumps[0] <= 1e-9 * sizes[3] and third_jumps[-1] <= 1e-9 * sizes[3]
        assert np.all(third_jumps[1:-1] > 1e-3 * sizes[3])
    else:
        assert np.all(third_jumps > 1e-3 * sizes[3])


def test_natural_and_clamped_end_conditions_cubic():
    keys = _keys(40, 6, 3)
    times = _random_times(41, 6)
    natural = interpolate(keys, times=times, bc="natural")
    clamped = interpolate(keys, times=times, bc="clamped")
    ends = times[[0, -1]]
    size = _scale(keys)
    assert np.abs(natural(ends, 2)).max() <= 1e-11 * size
    assert np.abs(clamped(ends, 1)).max() <= 1e-11 * size
    assert np.abs(natural(ends, 1)).max() > 1e-3  # so the checks can fail
    assert np.abs(clamped(ends, 2)).max() > 1e-3


def test_two_keyframes_natural_is_linear():
    keys = _keys(42, 2, 2)
    motion = interpolate(keys, times=[1.0, 3.0])
    x = np.linspace(1, 3, 11)
    s = (x - 1) / 2
    expected = (1 - s)[:, None, None] * keys.matrices[0] + s[:, None, None] * keys.matrices[1]
    assert np.abs(motion(x) - expected).max() <= 1e-13 * _scale(keys)


# --- other degrees ---------------------------------------------------------------------------


@pytest.mark.parametrize("M", [2, 3, 6])
def test_degree_one_piecewise_linear(M):
    keys = _keys(50 + M, M, 3)
    times = _random_times(51 + M, M)
    motion = interpolate(keys, 1, times=times)
    np.testing.assert_array_equal(motion.knots, np.r_[times[0], times, times[-1]])
    assert np.abs(motion.coefficients - keys.coefficients).max() <= 1e-14 * _scale(keys)
    mids = 0.5 * (times[:-1] + times[1:])
    expected = 0.5 * (keys.matrices[:-1] + keys.matrices[1:])
    assert np.abs(motion(mids) - expected).max() <= 1e-13 * _scale(keys)
    # at a quarter of each interval: 3/4 of the left one and 1/4 of the right one
    quarters = 0.75 * times[:-1] + 0.25 * times[1:]
    expected = 0.75 * keys.matrices[:-1] + 0.25 * keys.matrices[1:]
    assert np.abs(motion(quarters) - expected).max() <= 1e-13 * _scale(keys)
    for bc in ("natural", "not-a-knot", "clamped"):  # ignored for degree 1
        np.testing.assert_array_equal(interpolate(keys, 1, times=times, bc=bc).coefficients, motion.coefficients)


@pytest.mark.parametrize("bc", ["natural", "clamped"])
@pytest.mark.parametrize("M", [2, 3, 6, 10])
def test_degree_five(bc, M):
    d = 2
    keys = _keys(60 + M, M, d)
    times = _random_times(61 + M, M)
    motion = interpolate(keys, 5, times=times, bc=bc)
    assert motion.degree == 5
    size = _scale(keys)
    assert np.abs(motion(times) - keys.matrices).max() <= 1e-12 * size
    ends = times[[0, -1]]
    orders = (3, 4) if bc == "natural" else (1, 2)
    rng = np.random.default_rng(62)
    x = rng.uniform(times[0], times[-1], 300)
    for nu in orders:
        scale_nu = max(1.0, np.abs(motion.rows(x, nu)).max())
        assert np.abs(motion(ends, nu)).max() <= 1e-10 * scale_nu
    # per entry, SciPy with the same end conditions
    conditions = [(nu, 0.0) for nu in orders]
    for r in range(d):
        for c in range(d + 1):
            entry = make_interp_spline(times, keys.coefficients[:, r, c], k=5, bc_type=(conditions, conditions))
            assert np.abs(motion.rows(x)[:, r, c] - entry(x)).max() <= 1e-12 * size
    # C4 at the keyframes
    sizes = [max(1.0, np.abs(motion.rows(x, nu)).max()) for nu in range(5)]
    for tau in times[1:-1]:
        for nu in range(5):
            left, right = _limits(motion, tau, nu)
            assert np.abs(left - right).max() <= 1e-10 * sizes[nu]


def test_degree_five_not_a_knot():
    keys = _keys(70, 8, 2)
    motion = interpolate(keys, 5, bc="not-a-knot")
    assert np.abs(motion(np.arange(8.0)) - keys.matrices).max() <= 1e-12 * _scale(keys)
    np.testing.assert_array_equal(motion.knots, np.r_[[0.0] * 6, np.arange(1.0, 7.0), [7.0] * 6])


# --- parameters and end derivatives -----------------------------------------------------------


@pytest.mark.parametrize("method", ["uniform", "chord", "centripetal"])
def test_times_as_method(method):
    keys = _keys(80, 6, 3)
    expected_times = parameterize(keys, method)
    motion = interpolate(keys, times=method)
    explicit = interpolate(keys, times=expected_times)
    np.testing.assert_array_equal(motion.knots, explicit.knots)
    np.testing.assert_array_equal(motion.coefficients, explicit.coefficients)
    assert np.all(np.isin(expected_times, motion.knots))
    assert np.abs(motion(expected_times) - keys.matrices).max() <= 1e-12 * _scale(keys)
    # the string wins over the keyframes' own times
    other = interpolate(keys.with_times(np.arange(6.0) * 10), times=method)
    np.testing.assert_array_equal(other.knots, motion.knots)


def test_times_default_uniform():
    keys = _keys(81, 5, 2)
    motion = interpolate(keys)
    assert motion.domain == (0.0, 4.0)
    np.testing.assert_array_equal(np.unique(motion.knots), np.arange(5.0))


@pytest.mark.parametrize("d", [2, 3])
def test_clamped_end_derivatives(d):
    rng = np.random.default_rng(90 + d)
    keys = _keys(91 + d, 6, d)
    times = _random_times(92 + d, 6)
    start, end = rng.normal(size=(d, d + 1)), rng.normal(size=(d, d + 1))
    motion = interpolate(keys, times=times, bc="clamped", end_derivatives=(start, end))
    size = max(_scale(keys), np.abs(start).max(), np.abs(end).max())
    assert np.abs(motion.rows(times[0], 1) - start).max() <= 1e-11 * size
    assert np.abs(motion.rows(times[-1], 1) - end).max() <= 1e-11 * size
    assert np.abs(motion(times) - keys.matrices).max() <= 1e-12 * _scale(keys)
    # per entry against SciPy
    x = rng.uniform(times[0], times[-1], 200)
    for r in range(d):
        for c in range(d + 1):
            entry = make_interp_spline(
                times, keys.coefficients[:, r, c], k=3, bc_type=([(1, start[r, c])], [(1, end[r, c])])
            )
            assert np.abs(motion.rows(x)[:, r, c] - entry(x)).max() <= 1e-12 * size
    # homogeneous derivative matrices (last row zero) give the same motion
    hom_start, hom_end = np.zeros((d + 1, d + 1)), np.zeros((d + 1, d + 1))
    hom_start[:d], hom_end[:d] = start, end
    homog = interpolate(keys, times=times, bc="clamped", end_derivatives=(hom_start, hom_end))
    np.testing.assert_array_equal(homog.coefficients, motion.coefficients)
    assert np.abs(homog(times[0], 1) - hom_start).max() <= 1e-11 * size
    assert np.abs(homog(times[-1], 1) - hom_end).max() <= 1e-11 * size
    # zero end derivatives are the default for clamped
    zero = interpolate(keys, times=times, bc="clamped", end_derivatives=(np.zeros((d, d + 1)),) * 2)
    np.testing.assert_allclose(zero.coefficients, interpolate(keys, times=times, bc="clamped").coefficients, atol=1e-14)


def test_clamped_end_derivatives_degree_five():
    d = 2
    rng = np.random.default_rng(95)
    keys = _keys(96, 5, d)
    start, end = rng.normal(size=(2, d, d + 1)), rng.normal(size=(2, d, d + 1))
    motion = interpolate(keys, 5, bc="clamped", end_derivatives=(start, end))
    size = max(_scale(keys), np.abs(start).max(), np.abs(end).max())
    for order in (1, 2):
        assert np.abs(motion.rows(0.0, order) - start[order - 1]).max() <= 1e-10 * size
        assert np.abs(motion.rows(4.0, order) - end[order - 1]).max() <= 1e-10 * size
    assert np.abs(motion(np.arange(5.0)) - keys.matrices).max() <= 1e-12 * _scale(keys)
    with pytest.raises(ValueError, match=r"`end_derivatives\[0\]` to have shape \(2, d, d\+1\)"):
        interpolate(keys, 5, bc="clamped", end_derivatives=(start[0], end))


# --- validation -----------------------------------------------------------------------------


@pytest.mark.parametrize("degree", [2, 4, 6])
def test_even_degree_raises(degree):
    with pytest.raises(ValueError, match="odd `degree`"):
        interpolate(_keys(100, 8, 2), degree)


@pytest.mark.parametrize("degree", [0, -1, 3.0, "3", None])
def test_bad_degree_raises(degree):
    with pytest.raises(ValueError, match="`degree` to be an integer >= 1"):
        interpolate(_keys(101, 5, 2), degree)


@pytest.mark.parametrize("bc", ["periodic", "Natural", "not_a_knot", "", None])
def test_bad_bc_raises(bc):
    with pytest.raises(ValueError, match="`bc` to be one of"):
        interpolate(_keys(102, 5, 2), bc=bc)


@pytest.mark.parametrize("bc", ["natural", "not-a-knot"])
def test_end_derivatives_need_clamped(bc):
    d = 2
    zero = np.zeros((d, d + 1))
    with pytest.raises(ValueError, match='`end_derivatives` goes with bc="clamped"'):
        interpolate(_keys(103, 5, d), bc=bc, end_derivatives=(zero, zero))


def test_end_derivatives_bad_shapes():
    keys = _keys(104, 5, 2)
    zero = np.zeros((2, 3))
    with pytest.raises(ValueError, match=r"`end_derivatives\[1\]` to have shape"):
        interpolate(keys, bc="clamped", end_derivatives=(zero, np.zeros((2, 2))))
    with pytest.raises(ValueError, match=r"`end_derivatives\[0\]` to have shape"):
        interpolate(keys, bc="clamped", end_derivatives=(np.zeros((3, 4)), zero))
    with pytest.raises(ValueError, match="`end_derivatives` = \\(start, end\\)"):
        interpolate(keys, bc="clamped", end_derivatives=(zero,))
    homog = np.zeros((3, 3))
    homog[2, 2] = 1.0
    with pytest.raises(ValueError, match=r"`end_derivatives\[0\]`: the last row .* must be zero"):
        interpolate(keys, bc="clamped", end_derivatives=(homog, zero))
    with pytest.raises(ValueError, match=r"`end_derivatives\[1\]` contains NaN"):
        interpolate(keys, bc="clamped", end_derivatives=(zero, np.full((2, 3), np.nan)))


@pytest.mark.parametrize("M", [2, 3])
def test_not_a_knot_needs_four(M):
    with pytest.raises(ValueError, match=f"Cannot interpolate {M} keyframes with degree 3 and bc='not-a-knot'"):
        interpolate(_keys(105, M, 2), bc="not-a-knot")


def test_bad_times():
    keys = _keys(106, 4, 2)
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        interpolate(keys, times=[0, 1, 1, 2])
    with pytest.raises(ValueError, match=r"`times` to have shape \(4,\)"):
        interpolate(keys, times=[0, 1, 2])
    with pytest.raises(ValueError, match="`times` to be an array or one of"):
        interpolate(keys, times="arc-length")
