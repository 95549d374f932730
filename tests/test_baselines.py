"""Tests of affmotion.analysis.baselines: componentwise, polar (Shoemake–Duff), matrix_log (Alexa)."""

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation, Slerp

from affmotion import AffineSplineMotion, Keyframes, examples, interpolate
from affmotion.analysis.baselines import MatrixLogMotion, PolarMotion, componentwise, expm, matrix_log, polar

BUILDERS = {"componentwise": componentwise, "polar": polar, "matrix_log": matrix_log}


def rot2(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def random_keyframes(seed, d, count=5, rigid=False):
    """Keyframes A_i = R_i S_i (S_i SPD, det > 0), rotating by less than 1.5 rad per step."""
    rng = np.random.default_rng(seed)
    if d == 2:
        rotations = np.stack([rot2(a) for a in np.cumsum(rng.uniform(-1.2, 1.2, count))])
    else:
        steps = Rotation.from_rotvec(rng.normal(scale=0.6, size=(count, 3)))
        rotations = np.stack([np.prod(steps[: i + 1]).as_matrix() for i in range(count)])
    if rigid:
        linear = rotations
    else:
        q = np.linalg.qr(rng.normal(size=(count, d, d)))[0]
        stretch = np.einsum("mij,mj,mkj->mik", q, np.exp(rng.normal(scale=0.3, size=(count, d))), q)
        linear = rotations @ stretch
    times = np.cumsum(np.r_[0.0, rng.uniform(0.5, 1.5, count - 1)])
    return Keyframes(linear=linear, translation=rng.normal(size=(count, d)), times=times)


def derivative(f, t, h=1e-3):
    """Richardson-extrapolated central difference: error O(h^4)."""
    central = lambda step: (f(t + step) - f(t - step)) / (2 * step)  # noqa: E731
    return (4 * central(h / 2) - central(h)) / 3


def relative_error(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


CASES = [(name, d) for name in BUILDERS for d in (2, 3)]


# --- interpolation and smoothness -----------------------------------------------------------


@pytest.mark.parametrize("name, d", CASES)
@pytest.mark.parametrize("times", [None, "chord", "explicit"])
def test_every_keyframe_is_met(name, d, times):
    keys = random_keyframes(1, d)
    given = np.array([0.0, 0.3, 1.9, 2.0, 4.5]) if times == "explicit" else times
    motion = BUILDERS[name](keys, times=given)
    if times is None:
        t = keys.times
    elif times == "chord":
        from affmotion.model.keyframes import parameterize

        t = parameterize(keys, "chord")
    else:
        t = given
    assert motion.domain == (t[0], t[-1])
    assert motion.dim == d
    assert np.max(np.abs(motion(t) - keys.matrices)) <= 1e-10


@pytest.mark.parametrize("name", ["fig1", "fig2", "fig3", "fig4", "fig5", "fig7"])
@pytest.mark.parametrize("method", list(BUILDERS))
def test_paper_examples_are_met(name, method):
    ex = examples.get(name)
    motion = BUILDERS[method](ex.keyframes)
    t = np.arange(len(ex.keyframes), dtype=float) if ex.keyframes.times is None else ex.keyframes.times
    assert np.max(np.abs(motion(t) - ex.keyframes.matrices)) <= 1e-10


@pytest.mark.parametrize("name, d", CASES)
def test_derivatives_match_differences(name, d):
    keys = random_keyframes(2, d)
    motion = BUILDERS[name](keys)
    rng = np.random.default_rng(3)
    # Inside the keyframe intervals, away from the knots.
    lo, hi = keys.times[:-1], keys.times[1:]
    t = lo + (hi - lo) * rng.uniform(0.1, 0.9, lo.size)
    first = motion.linear(t, 1)
    second = motion.linear(t, 2)
    assert relative_error(first, derivative(motion.linear, t)) <= 1e-8
    assert relative_error(second, derivative(lambda x: motion.linear(x, 1), t)) <= 1e-8
    assert relative_error(motion.translation(t, 2), derivative(lambda x: motion.translation(x, 1), t)) <= 1e-8
    # motion() and rows() carry the same derivatives, with a zero last row.
    m2 = motion(t, 2)
    assert np.allclose(m2[:, :d, :d], second) and np.all(m2[:, d] == 0)
    assert np.allclose(motion.rows(t, 1)[..., :d], first)


@pytest.mark.parametrize("name, d", CASES)
def test_c2_at_the_keyframes(name, d):
    keys = random_keyframes(4, d, count=6)
    motion = BUILDERS[name](keys)
    inner = keys.times[1:-1]
    tiny = 1e-12
    scale = np.max(np.abs(motion.linear(inner, 2)))
    # One-sided analytic limits agree (SciPy's RotationSpline solves for the
    # continuity of the angular acceleration iteratively, to a tolerance of 1e-9).
    for nu, tol in ((1, 1e-10), (2, 1e-9 if name == "polar" else 1e-10)):
        left, right = motion.linear(inner - tiny, nu), motion.linear(inner + tiny, nu)
        assert np.max(np.abs(left - right)) <= tol * max(scale, 1.0)
    # Central differences of values across the knot converge to the derivatives:
    # a jump in A' would make the second difference blow up like 1/h, a jump in
    # A'' would leave an error of half the jump; C2 leaves O(h).
    for h in (1e-3, 1e-4):
        first = (motion.linear(inner + h) - motion.linear(inner - h)) / (2 * h)
        second = (motion.linear(inner + h) - 2 * motion.linear(inner) + motion.linear(inner - h)) / h**2
        assert np.max(np.abs(first - motion.linear(inner, 1))) <= 50 * h**2 * max(scale, 1.0)
        assert np.max(np.abs(second - motion.linear(inner, 2))) <= 50 * h * max(scale, 1.0)


# --- hand computations on two keyframes ---------------------------------------------------


def test_componentwise_is_the_cubic_interpolant():
    keys = random_keyframes(5, 3)
    motion = componentwise(keys, bc="not-a-knot")
    assert isinstance(motion, AffineSplineMotion)
    t = np.linspace(*motion.domain, 41)
    assert np.allclose(motion(t), interpolate(keys, bc="not-a-knot")(t), atol=1e-14)
    pair = Keyframes(linear=[np.eye(2), [[2.0, 1.0], [0.0, 3.0]]], times=[0.0, 2.0])
    s = np.linspace(0.0, 2.0, 9)[:, None, None]
    expected = (1 - s / 2) * np.eye(2) + s / 2 * np.array([[2.0, 1.0], [0.0, 3.0]])
    assert np.allclose(componentwise(pair).linear(s[:, 0, 0]), expected, atol=1e-14)


def test_polar_of_a_rotation_pair_is_the_slerp_3d():
    rotations = Rotation.from_rotvec([[0.2, -0.1, 0.3], [1.0, 0.7, -0.4]])
    keys = Keyframes(linear=rotations.as_matrix(), translation=[[0, 0, 0], [1, 2, 3]], times=[0.0, 2.0])
    motion = polar(keys)
    t = np.linspace(0.0, 2.0, 17)
    expected = Slerp([0.0, 2.0], rotations)(t).as_matrix()
    assert np.max(np.abs(motion.linear(t) - expected)) <= 1e-12
    _u, s = motion.factors(t)
    assert np.max(np.abs(s - np.eye(3))) <= 1e-12
    assert np.max(np.abs(motion.translation(t) - np.outer(t / 2, [1, 2, 3]))) <= 1e-12
    # constant angular velocity: A' = A [ω]× with ω fixed
    omega = (rotations[0].inv() * rotations[1]).as_rotvec() / 2.0
    skew = np.cross(np.eye(3), omega)  # rows e_i × ω: the matrix [ω]×
    assert np.allclose(motion.linear(t, 1), motion.linear(t) @ skew, atol=1e-12)


def test_polar_of_a_rotation_pair_is_the_slerp_2d():
    keys = Keyframes(linear=[rot2(0.3), rot2(2.5)], times=[1.0, 3.0])
    t = np.linspace(1.0, 3.0, 11)
    expected = np.stack([rot2(0.3 + 2.2 * (x - 1) / 2) for x in t])
    assert np.max(np.abs(polar(keys).linear(t) - expected)) <= 1e-12
    # the shorter arc: from 170° to −170° through 180°, not back through 0°
    keys = Keyframes(linear=[rot2(np.radians(170)), rot2(np.radians(-170))])
    assert np.allclose(polar(keys).linear(0.5), rot2(np.pi), atol=1e-12)


def test_polar_of_a_stretch_pair_interpolates_the_stretch():
    first, second = np.diag([1.0, 2.0, 0.5]), np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    motion = polar(Keyframes(linear=[first, second]))
    t = np.linspace(0.0, 1.0, 7)[:, None, None]
    assert np.allclose(motion.linear(t[:, 0, 0]), (1 - t) * first + t * second, atol=1e-12)


def test_polar_factors_are_scipys_polar_decomposition():
    keys = random_keyframes(6, 3)
    u, s = polar(keys).factors(keys.times)
    for i, a in enumerate(keys.linear):
        expected_u, expected_s = scipy.linalg.polar(a)
        assert np.allclose(u[i], expected_u, atol=1e-12)
        assert np.allclose(s[i], expected_s, atol=1e-12)


def test_polar_in_2d_equals_3d_about_a_fixed_axis():
    keys = random_keyframes(7, 2, count=6)
    lin = np.zeros((6, 3, 3))
    lin[:, :2, :2], lin[:, 2, 2] = keys.linear, 1.0
    trans = np.hstack([keys.translation, np.zeros((6, 1))])
    flat, spatial = polar(keys), polar(Keyframes(linear=lin, translation=trans, times=keys.times))
    t = np.linspace(*flat.domain, 61)
    for nu in (0, 1, 2):
        assert np.max(np.abs(spatial.linear(t, nu)[:, :2, :2] - flat.linear(t, nu))) <= 1e-12


def test_polar_of_rigid_keyframes_is_rigid():
    keys = random_keyframes(8, 3, rigid=True)
    motion = polar(keys)
    t = np.linspace(*motion.domain, 101)
    a = motion.linear(t)
    assert np.max(np.abs(np.swapaxes(a, 1, 2) @ a - np.eye(3))) <= 1e-12


@pytest.mark.parametrize("d", [2, 3])
def test_matrix_log_of_a_steady_pair_is_exp_tX(d):
    rng = np.random.default_rng(9)
    x = 0.5 * rng.normal(size=(d, d))
    first = scipy.linalg.expm(0.3 * x + 0.2 * np.eye(d))  # commutes with X
    second = first @ scipy.linalg.expm(x)
    motion = matrix_log(Keyframes(linear=[first, second], times=[0.0, 2.0]))
    assert isinstance(motion, MatrixLogMotion)
    t = np.linspace(0.0, 2.0, 13)
    expected = np.stack([first @ scipy.linalg.expm(s / 2 * x) for s in t])
    assert np.max(np.abs(motion.linear(t) - expected)) <= 1e-12 * np.max(np.abs(expected))
    assert np.allclose(motion.linear(t, 1), expected @ x / 2, atol=1e-11)
    assert np.allclose(motion.linear(t, 2), expected @ x @ x / 4, atol=1e-11)


def test_matrix_log_first_derivative_is_the_frechet_derivative():
    motion = matrix_log(random_keyframes(10, 3))
    t = np.linspace(*motion.domain, 9)
    logs, rates = motion.logarithm(t), motion.logarithm(t, 1)
    frechet = np.stack([scipy.linalg.expm_frechet(a, e, compute_expm=False) for a, e in zip(logs, rates)])
    assert relative_error(motion.linear(t, 1), frechet) <= 1e-12


def test_block_exponential_gives_the_second_derivative():
    # The identity the matrix_log derivatives rest on, checked with SciPy alone:
    # expm([[X, X', X''/2], [0, X, X'], [0, 0, X]])[0, 2] = (d²/dt² expm X(t)) / 2.
    rng = np.random.default_rng(11)
    x0, x1, x2 = rng.normal(size=(3, 3, 3))
    path = lambda t: x0 + t * x1 + t**2 * x2  # noqa: E731
    t = 0.4
    big = np.zeros((9, 9))
    for b in range(3):
        big[3 * b : 3 * b + 3, 3 * b : 3 * b + 3] = path(t)
    big[0:3, 3:6] = big[3:6, 6:9] = x1 + 2 * t * x2
    big[0:3, 6:9] = 0.5 * (2 * x2)
    corner = scipy.linalg.expm(big)[0:3, 6:9]
    f = lambda s: scipy.linalg.expm(path(s))  # noqa: E731
    second = derivative(lambda s: derivative(f, s, 1e-2), t, 1e-2)
    assert relative_error(2 * corner, second) <= 1e-7


def test_vectorised_expm_is_accurate():
    rng = np.random.default_rng(12)
    for n in (2, 3, 6, 9):
        for scale in (1e-6, 0.3, 3.0, 20.0):
            b = rng.normal(size=(50, n, n)) * scale / np.sqrt(n)
            sym = 0.5 * (b + np.swapaxes(b, 1, 2))
            lam, q = np.linalg.eigh(sym)
            exact = (q * np.exp(lam)[:, None, :]) @ np.swapaxes(q, 1, 2)
            assert relative_error(expm(sym), exact) <= 1e-12
            reference = scipy.linalg.expm(b)
            assert np.max(np.abs(expm(b) - reference) / np.max(np.abs(reference), axis=(1, 2), keepdims=True)) <= 1e-10
    assert expm(np.zeros((0, 3, 3))).shape == (0, 3, 3)


# --- orientation, singular keyframes, no real logarithm --------------------------------------


@pytest.mark.parametrize("d", [2, 3])
def test_polar_handles_reflected_keyframes_consistently(d):
    keys = random_keyframes(13, d, count=5)
    mirror = np.eye(d)
    mirror[0, 0] = -1.0
    linear = keys.linear.copy()
    linear[3:] = linear[3:] @ mirror  # the last two keyframes reverse orientation
    keys = Keyframes(linear=linear, translation=keys.translation, times=keys.times)
    motion = polar(keys)
    assert motion.reflected.tolist() == [False, False, False, True, True]
    assert np.max(np.abs(motion(keys.times) - keys.matrices)) <= 1e-10
    u, _ = motion.factors(np.linspace(*motion.domain, 51))
    assert np.max(np.abs(np.swapaxes(u, 1, 2) @ u - np.eye(d))) <= 1e-12
    assert np.allclose(np.linalg.det(u), 1.0)
    det = np.linalg.det(motion.linear(np.linspace(*motion.domain, 401)))
    assert det.min() < 0 < det.max()  # crosses a singular matrix between orientations


def test_polar_rejects_singular_keyframes_and_other_dimensions():
    keys = Keyframes(linear=[np.eye(3), np.diag([1.0, 0.0, 2.0]), np.eye(3)])
    with pytest.raises(ValueError, match="Keyframe 1 .* is singular"):
        polar(keys)
    with pytest.raises(ValueError, match="2D and 3D only"):
        polar(Keyframes(linear=[np.eye(4), 2 * np.eye(4)]))


def test_matrix_log_says_when_there_is_no_real_logarithm():
    with pytest.raises(ValueError, match=r"Keyframe 1 has no real logarithm: det A_1 = -1 \(orientation-reversing\)"):
        matrix_log(Keyframes(linear=[np.eye(2), np.diag([1.0, -1.0])]))
    with pytest.raises(ValueError, match="Keyframe 2 has no real logarithm: .*singular"):
        matrix_log(Keyframes(linear=[np.eye(2), np.eye(2), np.diag([1.0, 0.0])]))
    half_turn = np.diag([-1.0, -1.0, 1.0])  # det = 1, but eigenvalue −1
    with pytest.raises(ValueError, match="negative real eigenvalue -1"):
        matrix_log(Keyframes(linear=[np.eye(3), half_turn]))
    # just short of a half turn is fine
    motion = matrix_log(Keyframes(linear=[np.eye(2), rot2(np.pi - 1e-3)]))
    assert np.allclose(motion.linear(0.5), rot2((np.pi - 1e-3) / 2), atol=1e-12)
    # and in four dimensions
    keys = Keyframes(linear=[np.eye(4), scipy.linalg.expm(0.3 * np.random.default_rng(0).normal(size=(4, 4)))])
    assert np.max(np.abs(matrix_log(keys)([0.0, 1.0]) - keys.matrices)) <= 1e-12


# --- options and validation ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["polar", "matrix_log"])
def test_end_conditions(name):
    keys = random_keyframes(17, 3)  # (seed 14 has a keyframe with a negative real eigenvalue)
    lo, hi = keys.times[0], keys.times[-1]
    clamped = BUILDERS[name](keys, bc="clamped")
    assert np.allclose(clamped.translation([lo, hi], 1), 0.0, atol=1e-12)
    natural = BUILDERS[name](keys)
    assert np.allclose(natural.translation([lo, hi], 2), 0.0, atol=1e-12)
    if name == "polar":
        assert np.allclose(clamped.factors([lo, hi], 1)[1], 0.0, atol=1e-12)
        assert np.allclose(natural.factors([lo, hi], 2)[1], 0.0, atol=1e-12)
    else:
        assert np.allclose(clamped.logarithm([lo, hi], 1), 0.0, atol=1e-12)
    knot = BUILDERS[name](keys, bc="not-a-knot")
    assert np.max(np.abs(knot(keys.times) - keys.matrices)) <= 1e-10


@pytest.mark.parametrize("name", list(BUILDERS))
def test_validation(name):
    build = BUILDERS[name]
    keys = random_keyframes(15, 2)
    with pytest.raises(ValueError, match="Expected `keyframes` to be Keyframes, got ndarray"):
        build(keys.matrices)
    with pytest.raises(ValueError, match="Expected `bc` to be one of"):
        build(keys, bc="periodic")
    with pytest.raises(ValueError, match="Expected `times` to have shape"):
        build(keys, times=[0.0, 1.0])
    motion = build(keys)
    with pytest.raises(ValueError, match="inside the domain"):
        motion(keys.times[-1] + 0.1)
    with pytest.raises(ValueError, match="contains NaN"):
        motion.linear([np.nan])


@pytest.mark.parametrize("name", ["polar", "matrix_log"])
def test_shapes_nu_and_immutability(name):
    d = 3
    motion = BUILDERS[name](random_keyframes(16, d))
    lo, hi = motion.domain
    assert motion(lo).shape == (d + 1, d + 1)
    assert motion(np.full((2, 3), lo)).shape == (2, 3, d + 1, d + 1)
    assert motion.linear(np.empty(0), 2).shape == (0, d, d)
    assert motion.translation([lo, hi]).shape == (2, d)
    assert motion(lo)[d, d] == 1.0 and motion(lo, 1)[d, d] == 0.0
    with pytest.raises(ValueError, match="Expected `nu` to be 0, 1 or 2"):
        motion.linear(lo, 3)
    with pytest.raises(AttributeError):
        motion.extra = 1
    with pytest.raises(ValueError, match="read-only"):
        motion.times[0] = 5.0
    cls = PolarMotion if name == "polar" else MatrixLogMotion
    with pytest.raises(TypeError, match="Make a"):
        cls()
    assert repr(motion).startswith(f"<{cls.__name__} (dim=3, keyframes=5")
    assert np.array_equal(motion.breakpoints, motion.times)
