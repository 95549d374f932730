"""Tests for affmotion.model.motion and the B-spline kernel affmotion._kernel.bspline.

The oracles are SciPy's BSpline (evaluation, derivatives, Boehm knot insertion,
design matrices), the Bernstein form written out with binomial coefficients,
and plain loops.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline
from scipy.special import comb

from affmotion import AffineSplineMotion
from affmotion._kernel import bspline as _bspline

GRID = 1000  # interior knots sit at lo + length * k / GRID, k = 1 .. GRID-1
SETTINGS = settings(max_examples=30, deadline=None)


@dataclass
class Spline:
    knots: np.ndarray
    coefficients: np.ndarray
    degree: int
    lo: float
    length: float
    grid: dict  # grid index -> multiplicity of the interior knots

    @property
    def hi(self):
        return self.lo + self.length

    @property
    def scale(self):
        return max(1.0, float(np.abs(self.coefficients).max()))

    def knot(self, k):
        return self.lo + self.length * k / GRID

    def motion(self):
        return AffineSplineMotion(self.knots, self.coefficients, self.degree)


@st.composite
def clamped_splines(draw, degrees=st.integers(1, 5), dims=st.sampled_from([2, 3]), max_interior=5):
    """Random clamped knot vectors with non-uniform, possibly repeated interior knots."""
    p = draw(degrees)
    d = draw(dims)
    lo = draw(st.sampled_from([0.0, -1.5, 2.0, 10.0]))
    length = draw(st.sampled_from([1.0, 0.25, 3.0, 7.5]))
    positions = sorted(draw(st.lists(st.integers(1, GRID - 1), unique=True, max_size=max_interior)))
    grid = {k: draw(st.integers(1, p)) for k in positions}
    interior = [lo + length * k / GRID for k in positions for _ in range(grid[k])]
    knots = np.array([lo] * (p + 1) + interior + [lo + length] * (p + 1))
    n = knots.size - p - 1
    seed = draw(st.integers(0, 2**32 - 1))
    magnitude = 10.0 ** draw(st.integers(-2, 3))
    coefficients = np.random.default_rng(seed).normal(size=(n, d, d + 1)) * magnitude
    return Spline(knots, coefficients, p, lo, length, grid)


@st.composite
def splines_with_insertions(draw):
    spl = draw(clamped_splines())
    existing = list(spl.grid)
    candidates = st.integers(1, GRID - 1)
    if existing:
        candidates = st.one_of(st.sampled_from(existing), candidates)
    wanted = draw(st.lists(candidates, min_size=1, max_size=8))
    counts = dict(spl.grid)
    accepted = []
    for k in wanted:
        if counts.get(k, 0) < spl.degree:
            counts[k] = counts.get(k, 0) + 1
            accepted.append(k)
    assume(accepted)
    return spl, [spl.knot(k) for k in accepted]


def _sample(spl, rng, count=1000):
    """Random parameters in the domain plus the ends and every knot."""
    return np.concatenate([rng.uniform(spl.lo, spl.hi, size=count), spl.knots])


def _limits(knots, coefficients, degree, x, nu):
    """Left and right limits of the nu-th derivative at x.

    SciPy evaluates right-continuously; the left limit is the right limit of
    the reflected spline s -> f(-s), whose nu-th derivative carries (-1)^nu.
    """
    right = BSpline(knots, coefficients, degree)(x, nu)
    left = (-1) ** nu * BSpline(-knots[::-1], coefficients[::-1], degree)(-np.asarray(x), nu)
    return left, right


# --- construction, properties ---------------------------------------------------------


@SETTINGS
@given(spl=clamped_splines())
def test_properties(spl):
    motion = spl.motion()
    n, d, _ = spl.coefficients.shape
    assert motion.degree == spl.degree
    assert motion.dim == d
    assert motion.domain == (spl.lo, spl.hi)
    np.testing.assert_array_equal(motion.knots, spl.knots)
    np.testing.assert_array_equal(motion.coefficients, spl.coefficients)
    np.testing.assert_array_equal(motion.breakpoints, sorted({spl.lo, spl.hi, *(spl.knot(k) for k in spl.grid)}))
    homog = motion.homogeneous_coefficients()
    assert homog.shape == (n, d + 1, d + 1)
    np.testing.assert_array_equal(homog[:, :d, :], spl.coefficients)
    np.testing.assert_array_equal(homog[:, d, :d], 0.0)
    np.testing.assert_array_equal(homog[:, d, d], 1.0)
    assert f"degree={spl.degree}" in repr(motion)


def test_immutable_and_copied():
    rng = np.random.default_rng(1)
    knots = np.r_[0, 0, 0, 0, 0.3, 0.6, 1, 1, 1, 1.0]
    coefficients = rng.normal(size=(6, 2, 3))
    saved_knots, saved_coefficients = knots.copy(), coefficients.copy()
    motion = AffineSplineMotion(knots, coefficients, 3)
    values = motion(np.linspace(0, 1, 11))
    knots[4] = 0.1
    coefficients[...] = 0.0
    np.testing.assert_array_equal(motion.knots, saved_knots)
    np.testing.assert_array_equal(motion.coefficients, saved_coefficients)
    np.testing.assert_array_equal(motion(np.linspace(0, 1, 11)), values)
    assert not motion.knots.flags.writeable
    assert not motion.coefficients.flags.writeable
    with pytest.raises(ValueError):
        motion.coefficients[0, 0, 0] = 1.0


def test_bspline_property():
    rng = np.random.default_rng(2)
    knots = np.r_[0, 0, 0, 0.2, 0.2, 0.7, 1, 1, 1.0]
    coefficients = rng.normal(size=(6, 3, 4))
    motion = AffineSplineMotion(knots, coefficients, 2)
    spline = motion.bspline
    assert isinstance(spline, BSpline)
    assert spline.c.shape == (6, 3, 4)
    assert spline.k == 2
    np.testing.assert_array_equal(spline.t, knots)
    x = rng.uniform(0, 1, size=50)
    np.testing.assert_allclose(spline(x), motion.rows(x), rtol=0, atol=1e-14)
    np.testing.assert_allclose(spline(x), motion(x)[:, :3, :], rtol=0, atol=1e-14)


def test_mutating_bspline_does_not_change_motion():
    rng = np.random.default_rng(3)
    knots = np.r_[0, 0, 0, 0, 0.5, 1, 1, 1, 1.0]
    coefficients = rng.normal(size=(5, 2, 3))
    motion = AffineSplineMotion(knots, coefficients, 3)
    x = np.linspace(0, 1, 17)
    before = [motion(x, nu) for nu in range(3)]
    spline = motion.bspline
    spline.c[...] = 0.0
    spline.t[4] = 0.25
    for nu in range(3):
        np.testing.assert_array_equal(motion(x, nu), before[nu])
    np.testing.assert_array_equal(motion.coefficients, coefficients)
    # a fresh access gives the motion's own data again
    np.testing.assert_array_equal(motion.bspline.c, coefficients)
    np.testing.assert_array_equal(motion.bspline.t, knots)


# --- evaluation -------------------------------------------------------------------------


@SETTINGS
@given(spl=clamped_splines(), seed=st.integers(0, 2**32 - 1))
def test_motion_matches_scipy(spl, seed):
    rng = np.random.default_rng(seed)
    motion = spl.motion()
    d = spl.coefficients.shape[1]
    x = _sample(spl, rng, 200)
    reference = BSpline(spl.knots, spl.coefficients, spl.degree)
    for nu in range(spl.degree + 2):
        mats = motion(x, nu)
        assert mats.shape == (x.size, d + 1, d + 1)
        expected = reference(x, nu) if nu <= spl.degree else np.zeros((x.size, d, d + 1))
        tol = 1e-13 * max(1.0, np.abs(expected).max())
        assert np.abs(mats[:, :d, :] - expected).max() <= tol
        last = np.zeros(d + 1)
        if nu == 0:
            last[d] = 1.0
        np.testing.assert_array_equal(mats[:, d, :], np.broadcast_to(last, (x.size, d + 1)))
        np.testing.assert_array_equal(motion.linear(x, nu), mats[:, :d, :d])
        np.testing.assert_array_equal(motion.translation(x, nu), mats[:, :d, d])
        np.testing.assert_array_equal(motion.rows(x, nu), mats[:, :d, :])


def test_motion_shapes():
    rng = np.random.default_rng(4)
    motion = AffineSplineMotion.bezier(rng.normal(size=(4, 3, 4)), (1.0, 3.0))
    assert motion(2.0).shape == (4, 4)
    assert motion([2.0]).shape == (1, 4, 4)
    assert motion(np.full((2, 5), 1.5)).shape == (2, 5, 4, 4)
    assert motion(np.full((2, 5), 1.5), 2).shape == (2, 5, 4, 4)
    assert motion(np.full((2, 5), 1.5), 7).shape == (2, 5, 4, 4)
    assert motion.linear(np.zeros((2, 5)) + 1.5).shape == (2, 5, 3, 3)
    assert motion.translation(np.zeros((2, 5)) + 1.5).shape == (2, 5, 3)
    np.testing.assert_array_equal(motion(np.full((2, 5), 1.5), 7), 0.0)


def test_motion_domain_ends_and_slack():
    rng = np.random.default_rng(5)
    motion = AffineSplineMotion(np.r_[0, 0, 0, 0.4, 2, 2, 2.0], rng.normal(size=(4, 2, 3)), 2)
    inside = motion([0.0, 2.0])
    assert np.all(np.isfinite(inside))
    np.testing.assert_array_equal(motion([-1e-15, 2.0 + 1e-15]), inside)


@SETTINGS
@given(spl=clamped_splines(), seed=st.integers(0, 2**32 - 1), count=st.integers(1, 6))
def test_apply_and_trajectory(spl, seed, count):
    rng = np.random.default_rng(seed)
    motion = spl.motion()
    d = spl.coefficients.shape[1]
    points = rng.normal(size=(count, d))
    x = _sample(spl, rng, 50)
    positions = motion.apply(points, x)
    assert positions.shape == (x.size, count, d)
    A = motion.linear(x)
    v = motion.translation(x)
    expected = np.empty_like(positions)
    for i in range(x.size):
        for j in range(count):
            expected[i, j] = v[i] + A[i] @ points[j]
    tol = 1e-13 * spl.scale * max(1.0, np.abs(points).max())
    assert np.abs(positions - expected).max() <= tol
    for j in range(count):
        curve = motion.trajectory(points[j])
        assert isinstance(curve, BSpline)
        assert curve.k == spl.degree
        np.testing.assert_array_equal(curve.t, spl.knots)
        control = np.array([c[:, :d] @ points[j] + c[:, d] for c in spl.coefficients])
        np.testing.assert_allclose(curve.c, control, rtol=0, atol=tol)
        assert np.abs(curve(x) - positions[:, j]).max() <= tol


def test_apply_scalar_parameter():
    rng = np.random.default_rng(6)
    motion = AffineSplineMotion.bezier(rng.normal(size=(3, 2, 3)))
    out = motion.apply([[1.0, 2.0]], 0.5)
    assert out.shape == (1, 1, 2)
    np.testing.assert_allclose(out[0, 0], motion.translation(0.5) + motion.linear(0.5) @ [1.0, 2.0], atol=1e-15)
    with pytest.raises(ValueError, match="`points`"):
        motion.apply([[1.0, 2.0, 3.0]], 0.5)
    with pytest.raises(ValueError, match="`point`"):
        motion.trajectory([1.0, 2.0, 3.0])


# --- Bézier ---------------------------------------------------------------------------------


def _bernstein(control_rows, domain, x):
    p = control_rows.shape[0] - 1
    s = (np.asarray(x) - domain[0]) / (domain[1] - domain[0])
    out = np.zeros(s.shape + control_rows.shape[1:])
    for k in range(p + 1):
        weight = comb(p, k, exact=True) * s**k * (1 - s) ** (p - k)
        out += weight[..., None, None] * control_rows[k]
    return out


@pytest.mark.parametrize("p", [1, 2, 3, 6])
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("domain", [(0.0, 1.0), (-2.0, 5.0)])
def test_bezier_matches_bernstein(p, d, domain):
    rng = np.random.default_rng(10 * p + d)
    rows = rng.normal(size=(p + 1, d, d + 1))
    homog = np.zeros((p + 1, d + 1, d + 1))
    homog[:, :d, :] = rows
    homog[:, d, d] = 1.0
    x = rng.uniform(*domain, size=300)
    expected = _bernstein(rows, domain, x)
    for control in (rows, homog):
        motion = AffineSplineMotion.bezier(control, domain)
        assert motion.degree == p
        assert motion.domain == domain
        np.testing.assert_array_equal(motion.knots, [domain[0]] * (p + 1) + [domain[1]] * (p + 1))
        np.testing.assert_array_equal(motion.coefficients, rows)
        assert np.abs(motion.rows(x) - expected).max() <= 1e-13 * np.abs(rows).max()
        np.testing.assert_allclose(motion(domain[0]), homog[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(motion(domain[1]), homog[-1], rtol=0, atol=1e-14)


def test_bezier_default_domain_and_docstring():
    rot = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    motion = AffineSplineMotion.bezier([np.eye(3), rot])
    assert motion.domain == (0.0, 1.0)
    np.testing.assert_allclose(motion(0.5), [[0.5, -0.5, 0], [0.5, 0.5, 0], [0, 0, 1]], atol=1e-15)


def test_bezier_validation():
    good = np.stack([np.eye(3)] * 3)
    bad = good.copy()
    bad[1, 2, 0] = 0.1
    with pytest.raises(ValueError, match="`control_matrices` are not affine"):
        AffineSplineMotion.bezier(bad)
    with pytest.raises(ValueError, match="`control_matrices` to have shape"):
        AffineSplineMotion.bezier(np.zeros((3, 2, 4)))
    with pytest.raises(ValueError, match="`control_matrices`"):
        AffineSplineMotion.bezier(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="at least 2 control matrices"):
        AffineSplineMotion.bezier(good[:1])
    with pytest.raises(ValueError, match="`domain`"):
        AffineSplineMotion.bezier(good, (1.0, 1.0))
    with pytest.raises(ValueError, match="`domain`"):
        AffineSplineMotion.bezier(good, (1.0, 0.0))
    with pytest.raises(ValueError, match="`domain`"):
        AffineSplineMotion.bezier(good, (0.0, 1.0, 2.0))
    with pytest.raises(ValueError, match="`control_matrices` contains NaN"):
        AffineSplineMotion.bezier(np.full((3, 2, 3), np.nan))


# --- knot insertion ---------------------------------------------------------------------------


@SETTINGS
@given(data=splines_with_insertions(), seed=st.integers(0, 2**32 - 1))
def test_insert_knots_keeps_motion(data, seed):
    spl, new = data
    rng = np.random.default_rng(seed)
    old = spl.motion()
    refined = old.insert_knots(rng.permutation(new))
    p = spl.degree
    # knot vector: the old one with the new knots merged in
    np.testing.assert_array_equal(refined.knots, np.sort(np.concatenate([spl.knots, new])))
    assert refined.degree == p
    assert refined.coefficients.shape == (spl.coefficients.shape[0] + len(new),) + spl.coefficients.shape[1:]
    interior = Counter(refined.knots[p + 1 : -p - 1].tolist())
    assert max(interior.values(), default=0) <= p
    x = _sample(spl, rng)
    assert np.abs(refined(x) - old(x)).max() <= 1e-12 * spl.scale
    # the refined motion is a valid motion (passes the public checks)
    AffineSplineMotion(refined.knots, refined.coefficients, p)

    # Boehm's algorithm in SciPy, one knot at a time
    boehm = BSpline(spl.knots, spl.coefficients, p)
    for value in new:
        boehm = boehm.insert_knot(value)
    np.testing.assert_array_equal(refined.knots, boehm.t)
    assert np.abs(refined.coefficients - boehm.c).max() <= 1e-12 * spl.scale


def test_insert_knots_by_hand_linear():
    # degree 1: inserting a knot adds the value at that knot as a control point
    coefficients = np.array([[[0.0, 0, 0], [0, 0, 0]], [[2.0, 0, 4], [0, 2, 0]]])
    motion = AffineSplineMotion([0, 0, 1, 1], coefficients, 1)
    refined = motion.insert_knots([0.25])
    np.testing.assert_array_equal(refined.knots, [0, 0, 0.25, 1, 1])
    np.testing.assert_allclose(refined.coefficients[1], 0.25 * coefficients[1], atol=1e-15)


def test_insert_knots_empty_and_existing():
    motion = AffineSplineMotion.bezier(np.random.default_rng(7).normal(size=(4, 2, 3)))
    assert motion.insert_knots([]) is motion
    twice = motion.insert_knots([0.5, 0.5, 0.5])
    np.testing.assert_array_equal(twice.knots, [0] * 4 + [0.5] * 3 + [1] * 4)
    # at full multiplicity the spline splits into two Bézier pieces meeting at the value
    np.testing.assert_allclose(twice.coefficients[3], motion.rows(0.5), atol=1e-15)


def test_insert_knots_validation():
    knots = np.r_[0, 0, 0, 0.5, 0.5, 1, 1, 1.0]
    motion = AffineSplineMotion(knots, np.zeros((5, 2, 3)), 2)
    for bad in ([0.0], [1.0], [-0.1], [1.5], [0.3, 1.0]):
        with pytest.raises(ValueError, match="new knots `x` strictly inside the domain"):
            motion.insert_knots(bad)
    with pytest.raises(ValueError, match="multiplicity 3 after insertion in `x`"):
        motion.insert_knots([0.5])
    with pytest.raises(ValueError, match="multiplicity 3 after insertion in `x`"):
        motion.insert_knots([0.2, 0.2, 0.2])
    with pytest.raises(ValueError, match="`x` contains NaN"):
        motion.insert_knots([np.nan])


# --- degree elevation ---------------------------------------------------------------------------


@SETTINGS
@given(spl=clamped_splines(), by=st.sampled_from([1, 2]), seed=st.integers(0, 2**32 - 1))
def test_elevate_degree(spl, by, seed):
    rng = np.random.default_rng(seed)
    old = spl.motion()
    p = spl.degree
    high = old.elevate_degree(by)
    q = p + by
    assert high.degree == q
    # every distinct knot gains `by` in multiplicity
    old_counts = Counter(spl.knots.tolist())
    new_counts = Counter(high.knots.tolist())
    assert set(new_counts) == set(old_counts)
    for value, count in old_counts.items():
        assert new_counts[value] == count + by
    assert np.all(np.diff(high.knots) >= 0)
    assert high.coefficients.shape == (high.knots.size - q - 1,) + spl.coefficients.shape[1:]
    AffineSplineMotion(high.knots, high.coefficients, q)  # passes the public checks

    x = _sample(spl, rng)
    assert np.abs(high(x) - old(x)).max() <= 1e-12 * spl.scale

    # derivatives of every order agree (orders > p vanish for the elevated one too).
    # Rounding in the coefficients is amplified by (q-k)/h per order of derivative,
    # h the shortest span, so the tolerance is relative to the larger of the
    # original derivative's size on the sample and that amplification.
    reference = BSpline(spl.knots, spl.coefficients, p)
    h = np.diff(spl.knots)[np.diff(spl.knots) > 0].min()
    sizes = [max(spl.scale, np.abs(reference(x, nu)).max()) for nu in range(p + 1)]

    def tolerance(nu):
        return 1e-11 * sizes[min(nu, p)] + 1e-13 * spl.scale * np.prod([(q - k) / h for k in range(nu)])

    for nu in range(1, q + 1):
        expected = reference(x, nu) if nu <= p else np.zeros((x.size,) + spl.coefficients.shape[1:])
        assert np.abs(high.rows(x, nu) - expected).max() <= tolerance(nu)

    # continuity at the interior knots: the elevated spline has the same left and
    # right limits of every derivative as the original, so it is C^(p-m) at a knot
    # of multiplicity m, and its jumps above that order are the original's
    for k, m in spl.grid.items():
        tau = spl.knot(k)
        for nu in range(p + 1):
            tol = tolerance(nu)
            old_left, old_right = _limits(spl.knots, spl.coefficients, p, tau, nu)
            new_left, new_right = _limits(high.knots, high.coefficients, q, tau, nu)
            assert np.abs(new_left - old_left).max() <= tol
            assert np.abs(new_right - old_right).max() <= tol
            if nu <= p - m:
                assert np.abs(new_right - new_left).max() <= tol
                assert np.abs(old_right - old_left).max() <= tol


def test_limits_helper_sees_jumps():
    # the continuity check above can fail: a knot of full multiplicity p leaves a
    # jump in the first derivative that _limits measures exactly
    motion = AffineSplineMotion.bezier(np.random.default_rng(8).normal(size=(3, 2, 3))).insert_knots([0.5, 0.5])
    coefficients = motion.coefficients.copy()
    coefficients[3] += 1.0  # move the control point after the knot: kink at 0.5
    left, right = _limits(motion.knots, coefficients, 2, 0.5, 0)
    np.testing.assert_allclose(left, right, atol=1e-14)
    left, right = _limits(motion.knots, coefficients, 2, 0.5, 1)
    assert np.abs(left - right).max() > 1.0


def test_elevate_bezier_by_hand():
    # a line from P0 to P1 elevated to degree 2 has control points P0, (P0+P1)/2, P1
    rows = np.random.default_rng(9).normal(size=(2, 2, 3))
    high = AffineSplineMotion.bezier(rows).elevate_degree()
    np.testing.assert_array_equal(high.knots, [0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(high.coefficients, [rows[0], rows.mean(axis=0), rows[1]], atol=1e-15)
    # and to degree 3: P0, (2 P0 + P1)/3, (P0 + 2 P1)/3, P1
    higher = AffineSplineMotion.bezier(rows).elevate_degree(2)
    np.testing.assert_allclose(
        higher.coefficients, [rows[0], (2 * rows[0] + rows[1]) / 3, (rows[0] + 2 * rows[1]) / 3, rows[1]], atol=1e-15
    )


def test_elevate_zero_and_validation():
    motion = AffineSplineMotion.bezier(np.random.default_rng(10).normal(size=(3, 2, 3)))
    same = motion.elevate_degree(0)
    assert same.degree == motion.degree
    np.testing.assert_array_equal(same.coefficients, motion.coefficients)
    for bad in (-1, 1.5, "1", True):
        with pytest.raises(ValueError, match="`by`"):
            motion.elevate_degree(bad)


# --- validation -------------------------------------------------------------------------------


def _coefficients(n, d=2):
    return np.random.default_rng(n).normal(size=(n, d, d + 1))


def test_validation_knots():
    with pytest.raises(ValueError, match="`knots` to be clamped"):
        AffineSplineMotion([0, 0, 0, 0.5, 1, 1, 1.5], _coefficients(4), 2)
    with pytest.raises(ValueError, match="`knots` to be clamped"):
        AffineSplineMotion([0, 0, 0.2, 0.5, 1, 1, 1], _coefficients(4), 2)
    with pytest.raises(ValueError, match="`knots` to be clamped"):
        AffineSplineMotion([1, 1, 1, 1, 1, 1], _coefficients(3), 2)  # empty domain
    with pytest.raises(ValueError, match="`knots` to be non-decreasing"):
        AffineSplineMotion([0, 0, 0, 0.7, 0.3, 1, 1, 1], _coefficients(5), 2)
    with pytest.raises(ValueError, match="`knots` to be non-decreasing"):
        AffineSplineMotion([1, 1, 1, 0, 0, 0], _coefficients(3), 2)
    with pytest.raises(ValueError, match=r"`knots` to have n \+ degree \+ 1 = 8 entries"):
        AffineSplineMotion([0, 0, 0, 1, 1, 1], _coefficients(5), 2)
    with pytest.raises(ValueError, match=r"`knots` to have n \+ degree \+ 1 = 6 entries"):
        AffineSplineMotion([0, 0, 0, 0.5, 1, 1, 1], _coefficients(3), 2)
    with pytest.raises(ValueError, match="multiplicity 3 in `knots`"):
        AffineSplineMotion([0, 0, 0, 0.5, 0.5, 0.5, 1, 1, 1], _coefficients(6), 2)
    with pytest.raises(ValueError, match="`knots` to have shape"):
        AffineSplineMotion(np.zeros((2, 3)), _coefficients(3), 2)
    with pytest.raises(ValueError, match="`knots` contains NaN"):
        AffineSplineMotion([0, 0, 0, np.nan, 1, 1, 1], _coefficients(4), 2)
    # multiplicity equal to the degree is fine
    AffineSplineMotion([0, 0, 0, 0.5, 0.5, 1, 1, 1], _coefficients(5), 2)


def test_validation_coefficients():
    knots = [0, 0, 0, 0.5, 1, 1, 1]
    with pytest.raises(ValueError, match=r"`coefficients` to have shape \(n, d, d\+1\)"):
        AffineSplineMotion(knots, np.zeros((4, 2, 2)), 2)
    with pytest.raises(ValueError, match=r"`coefficients` to have shape \(n, d, d\+1\)"):
        AffineSplineMotion(knots, np.zeros((4, 3, 3)), 2)
    with pytest.raises(ValueError, match="`coefficients`"):
        AffineSplineMotion(knots, np.zeros((4, 6)), 2)
    with pytest.raises(ValueError, match="at least degree \\+ 1 = 3 coefficients"):
        AffineSplineMotion([0, 0, 0, 1, 1], np.zeros((2, 2, 3)), 2)
    bad = _coefficients(4)
    bad[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match="`coefficients` contains NaN or infinite"):
        AffineSplineMotion(knots, bad, 2)
    bad[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match="`coefficients` contains NaN or infinite"):
        AffineSplineMotion(knots, bad, 2)


@pytest.mark.parametrize("degree", [0, -1, 1.0, 2.5, "2", None, True])
def test_validation_degree(degree):
    with pytest.raises(ValueError, match="`degree` to be an integer >= 1"):
        AffineSplineMotion([0, 0, 1, 1], _coefficients(2), degree)


def test_degree_numpy_integer_accepted():
    motion = AffineSplineMotion([0, 0, 1, 1], _coefficients(2), np.int64(1))
    assert motion.degree == 1 and isinstance(motion.degree, int)


def test_validation_evaluation():
    motion = AffineSplineMotion([0, 0, 0, 0.5, 2, 2, 2], _coefficients(4), 2)
    for bad in (-0.01, 2.01, [0.5, 3.0], [[-1.0]]):
        with pytest.raises(ValueError, match=r"`t` inside the domain \[0, 2\]"):
            motion(bad)
    with pytest.raises(ValueError, match="`t` contains NaN"):
        motion([np.nan])
    for nu in (-1, 0.5, "1"):
        with pytest.raises(ValueError, match="`nu` to be an integer >= 0"):
            motion(0.5, nu)
        with pytest.raises(ValueError, match="`nu`"):
            motion.rows(0.5, nu)
    with pytest.raises(ValueError, match="`t` inside the domain"):
        motion.apply([[0.0, 0.0]], [3.0])


# --- the kernel -------------------------------------------------------------------------------


@SETTINGS
@given(spl=clamped_splines(max_interior=6), seed=st.integers(0, 2**32 - 1))
def test_find_spans(spl, seed):
    rng = np.random.default_rng(seed)
    x = _sample(spl, rng, 100)
    spans = _bspline.find_spans(spl.knots, spl.degree, x)
    n = spl.knots.size - spl.degree - 1
    for xi, mu in zip(x, spans):
        assert spl.degree <= mu <= n - 1
        assert spl.knots[mu] < spl.knots[mu + 1]
        if xi < spl.hi:
            assert spl.knots[mu] <= xi < spl.knots[mu + 1]
        else:
            assert mu == n - 1
    expected = [mu for mu in range(spl.degree, n) if spl.knots[mu] < spl.knots[mu + 1]]
    np.testing.assert_array_equal(_bspline.nonempty_spans(spl.knots, spl.degree), expected)


@SETTINGS
@given(spl=clamped_splines(max_interior=6), seed=st.integers(0, 2**32 - 1))
def test_basis_derivatives_vs_scipy(spl, seed):
    rng = np.random.default_rng(seed)
    t, p = spl.knots, spl.degree
    n = t.size - p - 1
    x = _sample(spl, rng, 100)
    spans = _bspline.find_spans(t, p, x)
    order = p + 1
    ders = _bspline.basis_derivatives(t, p, x, spans, order)
    assert ders.shape == (x.size, order + 1, p + 1)
    columns = spans[:, None] - p + np.arange(p + 1)  # (m, p+1)
    rows = np.arange(x.size)[:, None]

    # values: the design matrix, and its nonzeros all sit in the reported columns
    design = BSpline.design_matrix(x, t, p).toarray()
    np.testing.assert_allclose(ders[:, 0, :], design[rows, columns], rtol=0, atol=1e-13)
    np.testing.assert_allclose(ders[:, 0, :].sum(axis=1), 1.0, rtol=0, atol=1e-13)
    outside = design.copy()
    outside[rows, columns] = 0.0
    assert np.all(outside == 0.0)

    # derivatives: SciPy splines with unit coefficient vectors
    full = np.stack([BSpline(t, np.eye(n)[j], p)(x, nu) for j in range(n) for nu in range(p + 1)])
    full = full.reshape(n, p + 1, x.size).transpose(2, 1, 0)  # (m, nu, j)
    for nu in range(p + 1):
        expected = full[:, nu, :][rows, columns]
        tol = 1e-11 * max(1.0, np.abs(full[:, nu, :]).max())
        assert np.abs(ders[:, nu, :] - expected).max() <= tol
    np.testing.assert_array_equal(ders[:, p + 1, :], 0.0)
    # derivatives of a partition of unity sum to zero
    for nu in range(1, p + 1):
        assert np.abs(ders[:, nu, :].sum(axis=1)).max() <= 1e-10 * max(1.0, np.abs(ders[:, nu, :]).max())


def test_basis_derivatives_order_zero():
    t = np.r_[0, 0, 0, 0, 0.3, 0.3, 0.8, 1, 1, 1, 1.0]
    x = np.linspace(0, 1, 23)
    spans = _bspline.find_spans(t, 3, x)
    ders = _bspline.basis_derivatives(t, 3, x, spans, 0)
    assert ders.shape == (23, 1, 4)
    design = BSpline.design_matrix(x, t, 3).toarray()
    np.testing.assert_allclose(
        ders[:, 0, :], design[np.arange(23)[:, None], spans[:, None] - 3 + np.arange(4)], atol=1e-14
    )


@pytest.mark.parametrize("count", [1, 2, 3, 5, 8])
def test_span_quadrature_exact(count):
    rng = np.random.default_rng(count)
    knots = np.r_[[-1.0] * 4, -0.4, -0.4, 0.1, 0.75, 0.75, 0.75, 2.0, [3.0] * 4]
    degree = 3
    spans, nodes, weights = _bspline.span_quadrature(knots, degree, count)
    assert nodes.shape == weights.shape == (spans.size, count)
    np.testing.assert_array_equal(spans, _bspline.nonempty_spans(knots, degree))
    np.testing.assert_array_equal(spans, [3, 5, 6, 9, 10])
    for mu, row in zip(spans, nodes):
        assert np.all((knots[mu] < row) & (row < knots[mu + 1]))
    np.testing.assert_allclose(weights.sum(axis=1), np.diff(np.unique(knots)), rtol=1e-14)
    for _ in range(5):
        poly = np.polynomial.Polynomial(rng.normal(size=2 * count))  # degree 2*count - 1
        antiderivative = poly.integ()
        exact = antiderivative(3.0) - antiderivative(-1.0)
        got = np.sum(weights * poly(nodes))
        assert abs(got - exact) <= 1e-12 * max(1.0, abs(exact), np.abs(poly.coef).sum() * 3.0 ** (2 * count))
        # and per span
        per_span = np.sum(weights * poly(nodes), axis=1)
        expected = antiderivative(knots[spans + 1]) - antiderivative(knots[spans])
        np.testing.assert_allclose(per_span, expected, rtol=1e-11, atol=1e-11 * np.abs(expected).max())
    # one degree more is not integrated exactly (so the test above can tell)
    monomial = np.polynomial.Polynomial([0] * (2 * count) + [1])
    antiderivative = monomial.integ()
    exact = antiderivative(knots[spans + 1]) - antiderivative(knots[spans])
    assert np.abs(np.sum(weights * monomial(nodes), axis=1) - exact).max() > 1e-8


# --- regressions ------------------------------------------------------------------------------


@pytest.mark.parametrize("gap", [1e-3, 1e-6, 1e-9])
def test_refinement_stable_for_uneven_knots(gap):
    # Knots crowded at both ends of the domain. The blossom arguments used to be fed to
    # de Boor's levels in the wrong order, which extrapolates: errors grew like
    # 1/gap^degree (about 1e7 at gap = 1e-6 with unit coefficients).
    rng = np.random.default_rng(11)
    for p in range(1, 6):
        knots = np.r_[[0.0] * (p + 1), gap, 2 * gap, 0.4, 1 - gap, [1.0] * (p + 1)]
        coefficients = rng.normal(size=(knots.size - p - 1, 2, 3))
        motion = AffineSplineMotion(knots, coefficients, p)
        x = np.r_[rng.uniform(0, 1, 300), rng.uniform(0, 3 * gap, 300), 1 - rng.uniform(0, 2 * gap, 300)]
        new = [1.5 * gap, 0.7, 1 - 0.5 * gap] + ([0.4] if p > 1 else [])  # 0.4 repeats a knot
        refined = motion.insert_knots(new)
        boehm = BSpline(knots, coefficients, p)
        for value in new:
            boehm = boehm.insert_knot(value)
        assert np.abs(refined.coefficients - boehm.c).max() <= 1e-12 * np.abs(coefficients).max()
        assert np.abs(refined(x) - motion(x)).max() <= 1e-12 * np.abs(coefficients).max()
        for by in (1, 2):
            high = motion.elevate_degree(by)
            assert np.abs(high(x) - motion(x)).max() <= 1e-12 * np.abs(coefficients).max()


@pytest.mark.parametrize("p", [2, 3, 4])
def test_derivatives_at_full_multiplicity(p):
    # An interior knot of multiplicity p is allowed; SciPy's BSpline.derivative refuses
    # such splines beyond the first derivative, motion(t, nu) must not.
    rng = np.random.default_rng(12)
    knots = np.r_[[0.0] * (p + 1), [0.3] * p, 0.6, [1.0] * (p + 1)]
    coefficients = rng.normal(size=(knots.size - p - 1, 2, 3))
    motion = AffineSplineMotion(knots, coefficients, p)
    x = np.r_[rng.uniform(0, 1, 100), 0.0, 0.3, 0.6, 1.0]
    reference = BSpline(knots, coefficients, p)
    for nu in range(p + 1):
        expected = reference(x, nu)
        assert np.abs(motion.rows(x, nu) - expected).max() <= 1e-11 * max(1.0, np.abs(expected).max())
    # the elevated linear interpolant (double knots at degree 2) has a second derivative
    line = AffineSplineMotion([0, 0, 0.5, 1, 1], coefficients[:3], 1).elevate_degree()
    second = line.rows(np.array([0.25, 0.75]), 2)
    np.testing.assert_allclose(second, 0.0, atol=1e-10)


# --- the motion protocol ----------------------------------------------------------------


def test_every_motion_has_the_protocol_and_is_immutable():
    from affmotion import Keyframes, Motion, interpolate, rigidify
    from affmotion.analysis import baselines

    rng = np.random.default_rng(4)
    keys = Keyframes(linear=np.eye(3) + 0.2 * rng.normal(size=(4, 3, 3)), translation=rng.normal(size=(4, 3)))
    spline = interpolate(keys)
    motions = [spline, baselines.polar(keys), baselines.componentwise(keys), rigidify(spline)]
    t = np.linspace(0, 3, 7)
    for motion in motions:
        assert isinstance(motion, Motion)
        with pytest.raises(AttributeError, match="immutable"):
            motion._anything = None
        # __call__, rows, apply and trajectory agree with linear and translation
        a, v = motion.linear(t, 1), motion.translation(t, 1)
        np.testing.assert_array_equal(motion(t, 1)[:, :3, :3], a)
        np.testing.assert_array_equal(motion(t, 1)[:, 3], 0.0)
        np.testing.assert_array_equal(motion.rows(t, 1)[..., 3], v)
        x = np.array([0.3, -1.0, 2.0])
        expected = motion.linear(t) @ x + motion.translation(t)
        np.testing.assert_allclose(motion.apply(x[None], t)[:, 0], expected, rtol=0, atol=1e-14)
        np.testing.assert_allclose(motion.trajectory(x)(t), expected, rtol=0, atol=1e-13)
    with pytest.raises(AttributeError, match="immutable"):
        spline._knots = None
    assert not isinstance(np.eye(3), Motion)


def test_motion_method_is_a_deprecated_alias_of_calling():
    motion = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])
    with pytest.warns(DeprecationWarning, match="call the motion"):
        old = motion.motion(0.25, 1)
    np.testing.assert_array_equal(old, motion(0.25, 1))
