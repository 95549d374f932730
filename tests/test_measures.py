"""Tests of affmotion.analysis.measures: gram, rigidity (exact and by quadrature), report, integrate."""

import warnings

import numpy as np
import pytest
from numpy.polynomial import Chebyshev
from scipy.integrate import IntegrationWarning, quad

from affmotion import AffineSplineMotion, Keyframes, Rigidity, examples, interpolate, minimize_distortion
from affmotion.analysis.baselines import componentwise, matrix_log, polar
from affmotion.analysis.measures import REPORT_KEYS, gram, integrate, report, rigidity
from affmotion.model.rigid_projection import rigidify
from test_baselines import derivative, random_keyframes, relative_error


def chebyshev_rigidity(motion, order, q=None, w=None, degree=60):
    """Reference R / R* from values of A(t) alone.

    On every keyframe interval each g_ij is analytic, so its Chebyshev
    interpolant of high degree converges geometrically; differentiate and
    integrate the polynomial exactly. Independent of the motions' derivative code.
    """
    d = motion.dim
    q = np.eye(d) if q is None else np.asarray(q)
    w = np.ones((q.shape[0],) * 2) if w is None else np.asarray(w)
    total = 0.0
    breaks = np.unique(np.r_[motion.domain, getattr(motion, "breakpoints", [])])
    for lo, hi in zip(breaks[:-1], breaks[1:]):
        x = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.cos(np.pi * np.arange(degree + 1) / degree)
        images = motion.linear(x) @ q.T
        g = np.einsum("nri,nrj->nij", images, images)
        for i in range(q.shape[0]):
            for j in range(q.shape[0]):
                series = Chebyshev.fit(x, g[:, i, j], degree, domain=[lo, hi]).deriv(order)
                square = (series**2).integ()
                total += w[i, j] * (square(hi) - square(lo))
    return total


# --- gram --------------------------------------------------------------------------------------


@pytest.mark.parametrize("build", [componentwise, polar, matrix_log])
def test_gram_is_the_inner_products_of_the_moved_vectors(build):
    keys = random_keyframes(20, 3)
    motion = build(keys)
    rng = np.random.default_rng(21)
    t = rng.uniform(*motion.domain, 7)
    a = motion.linear(t)
    assert np.allclose(gram(motion, t), np.swapaxes(a, 1, 2) @ a, atol=1e-13)
    q = rng.normal(size=(4, 3))
    g = gram(motion, t, q)
    assert g.shape == (7, 4, 4)
    expected = np.einsum("ic,nrc,nre,je->nij", q, a, a, q)
    assert np.allclose(g, expected, atol=1e-12)
    assert gram(motion, t[0]).shape == (3, 3)


@pytest.mark.parametrize("build", [componentwise, polar, matrix_log])
def test_gram_derivatives_match_differences(build):
    motion = build(random_keyframes(22, 2))
    t = np.array([0.4, 1.3, 2.2])
    assert relative_error(gram(motion, t, nu=1), derivative(lambda x: gram(motion, x), t)) <= 1e-8
    assert relative_error(gram(motion, t, nu=2), derivative(lambda x: gram(motion, x, nu=1), t)) <= 1e-8


def test_gram_validation():
    motion = componentwise(random_keyframes(23, 2))
    with pytest.raises(ValueError, match="to be a motion .*lacks __call__, linear, translation, domain, dim"):
        gram(np.eye(3), [0.0])
    with pytest.raises(ValueError, match=r"Expected `test_vectors` to have shape \(…, 2\)"):
        gram(motion, [0.0], np.eye(3))
    with pytest.raises(ValueError, match="Expected `nu` to be 0, 1 or 2"):
        gram(motion, [0.0], nu=3)


# --- rigidity ------------------------------------------------------------------------------------


def _refined_motion():
    keys = random_keyframes(24, 3, count=4)
    return minimize_distortion(keys, knots_per_interval=2).motion


@pytest.mark.parametrize("order", [1, 2])
def test_rigidity_of_a_spline_motion_is_rigidity_objective(order):
    rng = np.random.default_rng(25)
    q = rng.normal(size=(4, 3))
    w = rng.uniform(0.0, 2.0, size=(4, 4))
    for motion in (interpolate(random_keyframes(26, 3)), _refined_motion()):
        assert rigidity(motion, order) == Rigidity(order=order)(motion)
        assert rigidity(motion, order, q, w) == Rigidity(q, w, order)(motion)
        assert rigidity(motion, order, method="exact") == Rigidity(order=order)(motion)


@pytest.mark.parametrize("order", [1, 2])
def test_quadrature_path_reproduces_the_exact_value(order):
    rng = np.random.default_rng(27)
    for motion in (interpolate(random_keyframes(28, 3)), _refined_motion(), interpolate(random_keyframes(29, 2), 5)):
        q = rng.normal(size=(3, motion.dim))
        exact = Rigidity(order=order)(motion)
        assert abs(rigidity(motion, order, method="quadrature") - exact) <= 1e-8 * exact
        exact_q = Rigidity(q, order=order)(motion)
        assert abs(rigidity(motion, order, q, method="quadrature") - exact_q) <= 1e-8 * exact_q


class _Generic:
    """An AffineSplineMotion seen only through the protocol (no knots, no breakpoints)."""

    def __init__(self, motion):
        self._m = motion
        self.domain, self.dim = motion.domain, motion.dim
        self.linear, self.translation = motion.linear, motion.translation

    def __call__(self, t, nu=0):
        return self._m(t, nu)


def test_quadrature_without_breakpoints_still_converges():
    motion = interpolate(random_keyframes(30, 2))
    exact = Rigidity()(motion)
    assert abs(rigidity(_Generic(motion)) - exact) <= 1e-8 * exact


@pytest.mark.parametrize("build", [polar, matrix_log])
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("order", [1, 2])
def test_rigidity_of_baselines_agrees_with_a_dense_reference(build, d, order):
    motion = build(random_keyframes(31, d))
    reference = chebyshev_rigidity(motion, order)
    assert abs(rigidity(motion, order) - reference) <= 1e-6 * reference


def test_rigidity_of_baselines_agrees_with_scipy_quad():
    # a second, coarser reference: scipy.integrate.quad of (g'')² with g'' from
    # second differences of values (the stencil kept inside the domain; g'' is
    # continuous, so straddling a keyframe costs only O(h))
    motion = polar(random_keyframes(32, 3, count=3))
    h = 1e-3
    lo, hi = motion.domain

    def integrand(t):
        c = min(max(t, lo + h), hi - h)
        g = gram(motion, np.array([c - h, c, c + h]))
        return float(np.sum(((g[2] - 2 * g[1] + g[0]) / h**2) ** 2))

    reference = quad(integrand, lo, hi, points=motion.times[1:-1], epsabs=0, epsrel=1e-9, limit=200)[0]
    assert abs(rigidity(motion) - reference) <= 1e-5 * reference


def test_rigidity_of_rigid_motions_is_zero_without_warnings():
    keys = random_keyframes(33, 3, rigid=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for motion in (polar(keys), matrix_log(keys), rigidify(componentwise(keys))):
            assert rigidity(motion) <= 1e-20
            assert rigidity(motion, 1) <= 1e-20


def test_rigidity_validation():
    motion = polar(random_keyframes(34, 2))
    with pytest.raises(ValueError, match="Expected `order` 1 .R. or 2 .R\\*., got 3"):
        rigidity(motion, 3)
    with pytest.raises(ValueError, match='needs an AffineSplineMotion, got PolarMotion; use "quadrature"'):
        rigidity(motion, method="exact")
    with pytest.raises(ValueError, match="Expected `method` to be one of"):
        rigidity(motion, method="simpson")
    with pytest.raises(ValueError, match="test vectors are in R\\^3, the motion in R\\^2"):
        rigidity(motion, test_vectors=np.eye(3))
    with pytest.raises(ValueError, match="to be a motion"):
        rigidity("not a motion")
    with pytest.raises(ValueError, match="Expected `epsrel` in"):
        rigidity(motion, epsrel=0.0)


# --- integrate -----------------------------------------------------------------------------


def test_integrate_is_exact_for_polynomials_and_accurate_for_smooth_functions():
    breaks = np.array([0.0, 0.3, 1.0, 2.5])
    for k in range(0, 24, 3):
        value, _error = integrate(lambda x: x**k, breaks)
        assert value == pytest.approx(2.5 ** (k + 1) / (k + 1), rel=1e-14)
    value, _ = integrate(lambda x: np.exp(np.sin(3 * x)), np.array([0.0, 2.0]), epsrel=1e-13)
    expected = quad(lambda x: np.exp(np.sin(3 * x)), 0.0, 2.0, epsabs=0, epsrel=1e-13)[0]
    assert value == pytest.approx(expected, rel=1e-13)
    # a kink the breakpoints do not know about: adaptivity finds it
    value, _ = integrate(lambda x: np.abs(x - 0.37), np.array([0.0, 1.0]))
    assert value == pytest.approx((0.37**2 + 0.63**2) / 2, rel=1e-10)


def test_integrate_warns_when_it_gives_up():
    with pytest.warns(IntegrationWarning, match="stopped at"):
        integrate(lambda x: np.abs(x - 0.37) ** 0.5, np.array([0.0, 1.0]), epsrel=1e-14, max_intervals=8)


# --- report ------------------------------------------------------------------------------------


def test_report_of_a_stretch_by_hand():
    # A(t) = diag(1 + t, 1) on [0, 1]: g_11 = (1 + t)²
    motion = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])
    numbers = report(motion, samples=101)
    assert tuple(numbers) == REPORT_KEYS
    assert numbers["R"] == pytest.approx(28 / 3, rel=1e-13)
    assert numbers["R*"] == pytest.approx(4.0, rel=1e-13)
    assert numbers["orthogonality_error"] == 0.0
    assert numbers["identity_deviation"] == pytest.approx(3.0)
    assert numbers["rotation_distance"] == pytest.approx(1.0)
    assert (numbers["det_min"], numbers["det_max"]) == pytest.approx((1.0, 2.0))
    assert numbers["condition_max"] == pytest.approx(2.0)
    assert numbers["keyframe_error"] is None


class _Mirror:
    """A(t) = rot(t) diag(2 + t, −1) on [0, 1]: det < 0 throughout, derivatives by hand."""

    domain, dim = (0.0, 1.0), 2

    def linear(self, t, nu=0):
        t = np.asarray(t, dtype=float)
        r = np.moveaxis(np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]), (0, 1), (-2, -1))
        jr = np.moveaxis(np.array([[-np.sin(t), -np.cos(t)], [np.cos(t), -np.sin(t)]]), (0, 1), (-2, -1))
        d = np.zeros(t.shape + (2, 2))
        d[..., 0, 0], d[..., 1, 1] = 2.0 + t, -1.0
        d1 = np.zeros_like(d)
        d1[..., 0, 0] = 1.0
        return (r @ d, jr @ d + r @ d1, -r @ d + 2.0 * jr @ d1)[nu]

    def translation(self, t, nu=0):
        return np.zeros(np.shape(t) + (2,))

    def __call__(self, t, nu=0):
        out = np.zeros(np.shape(t) + (3, 3))
        out[..., :2, :2] = self.linear(t, nu)
        out[..., 2, 2] = 1.0 if nu == 0 else 0.0
        return out


def test_report_rotation_distance_against_brute_force():
    mirror = _Mirror()
    t = np.linspace(0.0, 1.0, 11)
    assert relative_error(mirror.linear(t, 2), derivative(lambda x: mirror.linear(x, 1), t)) <= 1e-9
    numbers = report(mirror, samples=11)
    # the nearest rotation by search over all angles
    angles = np.linspace(-np.pi, np.pi, 400001)
    rotations = np.stack([np.cos(angles), -np.sin(angles), np.sin(angles), np.cos(angles)], axis=1).reshape(-1, 2, 2)
    brute = max(np.min(np.linalg.norm(a - rotations, axis=(1, 2))) for a in mirror.linear(t))
    assert numbers["rotation_distance"] == pytest.approx(brute, rel=1e-8)
    assert numbers["det_max"] == pytest.approx(-2.0) and numbers["det_min"] == pytest.approx(-3.0)
    assert numbers["condition_max"] == pytest.approx(3.0)
    assert numbers["identity_deviation"] == pytest.approx(8.0)
    # g_11 = (2 + t)², g_22 = 1, g_12 = 0: R = ∫ (2(2 + t))² = 4 (27 − 8) / 3, R* = ∫ 2² = 4
    assert numbers["R"] == pytest.approx(76 / 3, rel=1e-10)
    assert numbers["R*"] == pytest.approx(4.0, rel=1e-10)


def test_report_of_a_singular_motion_has_infinite_condition():
    motion = AffineSplineMotion.bezier([np.eye(3), np.diag([-1.0, 1.0, 1.0])])  # A(1/2) = diag(0, 1)
    numbers = report(motion, samples=11)
    assert numbers["condition_max"] == np.inf
    assert numbers["det_min"] == pytest.approx(-1.0) and numbers["det_max"] == pytest.approx(1.0)


def test_report_orthogonality_error_uses_unit_test_vectors():
    keys = random_keyframes(35, 3, rigid=True)
    motion = polar(keys)
    skew = np.array([[2.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.5, 3.0]])
    numbers = report(motion, test_vectors=skew)
    assert numbers["orthogonality_error"] <= 1e-13  # a rigid motion keeps every angle
    stretch = AffineSplineMotion.bezier([np.eye(3), np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])])
    g = gram(stretch, np.linspace(0, 1, 2001))
    assert report(stretch)["orthogonality_error"] == pytest.approx(np.max(np.abs(g[:, 0, 1])))


def test_report_keyframe_error():
    keys = random_keyframes(36, 2)
    motion = matrix_log(keys)
    assert report(motion, keys)["keyframe_error"] <= 1e-12
    uniform = Keyframes(linear=keys.linear, translation=keys.translation)
    uniform_motion = polar(uniform)
    assert report(uniform_motion, uniform)["keyframe_error"] <= 1e-12
    assert report(uniform_motion, uniform, times="chord")["keyframe_error"] > 1e-3


def test_report_on_the_paper_examples():
    ex = examples.get("fig4")
    numbers = report(polar(ex.keyframes), ex.keyframes)
    assert numbers["orthogonality_error"] <= 1e-12  # no shear: polar keeps the axes orthogonal
    assert numbers["keyframe_error"] <= 1e-12
    assert numbers["R*"] > Rigidity().lower_bound(ex.keyframes)


def test_report_validation():
    motion = polar(random_keyframes(37, 2))
    with pytest.raises(ValueError, match="to be a motion"):
        report(object())
    with pytest.raises(ValueError, match="keyframes are in R\\^3, the motion in R\\^2"):
        report(motion, random_keyframes(37, 3))
    with pytest.raises(ValueError, match="`times` goes with `keyframes`"):
        report(motion, times="uniform")
    with pytest.raises(ValueError, match="Expected `samples` to be an integer >= 2"):
        report(motion, samples=1)
    keys = random_keyframes(37, 2)
    with pytest.raises(ValueError, match="leave the motion's domain"):
        report(motion, keys, times=keys.times + 10.0)


@pytest.mark.parametrize("name", ["fig6", "fig7"])
def test_centripetal_parameters_avoid_the_overshoot_of_uniform_ones(name):
    # The paper's FIG. 6-7 claim, measured on the path of the shape's centre.
    from affmotion.analysis.measures import path_report

    ex = examples.get(name)
    centre = ex.shape.points().mean(axis=0)
    numbers = {}
    for times in ("uniform", "centripetal"):
        motion = minimize_distortion(ex.keyframes, ex.objective, **{**ex.options, "times": times}).motion
        numbers[times] = path_report(motion, ex.keyframes, centre)
    assert numbers["uniform"]["length_ratio"] > 1.2
    assert numbers["centripetal"]["length_ratio"] < 1.01
    assert numbers["uniform"]["overshoot"] > 5 * numbers["centripetal"]["overshoot"]


def test_path_report_of_a_straight_path_and_a_detour():
    from affmotion.analysis.measures import path_report

    keys = Keyframes(linear=[np.eye(2)] * 2, translation=[[0, 0], [2, 0]], times=[0, 1])
    straight = AffineSplineMotion.bezier(keys.coefficients)
    numbers = path_report(straight, keys, [0.0, 0.0])
    assert numbers["path_length"] == pytest.approx(2.0, rel=1e-12)
    assert numbers["length_ratio"] == pytest.approx(1.0, rel=1e-12) and numbers["overshoot"] == 0.0
    # (1, 1) as the middle control point: a parabola with apex height 0.5
    middle = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    bulge = AffineSplineMotion.bezier(np.stack([keys.coefficients[0], middle, keys.coefficients[1]]))
    numbers = path_report(bulge, keys, [0.0, 0.0])
    assert numbers["overshoot"] == pytest.approx(0.5, abs=1e-6)
    assert numbers["length_ratio"] > 1.1
