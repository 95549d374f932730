"""Tests for affmotion.objectives: rigidity R, R* (eq. 12, 13) and energy E (eq. 14).

The oracles are written from scratch here: A(t), A'(t), A''(t) come from SciPy's
BSpline evaluation of the coefficient spline (``motion.bspline(x, nu)``), the
integrands g_ij', g_ij'' and |x''|² are spelled out below, and the integrals
are taken span by span with a Gauss rule of far more nodes than needed (and,
for a few cases, by ``scipy.integrate.quad``). Derivatives are checked against
central differences with one Richardson step (exact for the polynomial
objectives up to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.interpolate import CubicSpline

from affmotion import AffineSplineMotion, Energy, Keyframes, Objective, Rigidity, interpolate, minimize_distortion
from affmotion.objectives.base import LinearCombination
from affmotion.objectives.certificate import holladay_bound
from affmotion.solve.constraints import InterpolationConstraints

SETTINGS = settings(max_examples=12, deadline=None)


# --------------------------------------------------------------------------------------
# Random motions and the independent reference computation
# --------------------------------------------------------------------------------------


def random_motion(rng, degree, dim, spans=None, repeated=True, continuity=0):
    """A random motion over non-uniform knots, some interior knots repeated.

    ``continuity`` c limits interior multiplicities to degree - c (so the motion is C^c).
    """
    lo = rng.uniform(-2.0, 1.0)
    length = rng.uniform(0.7, 3.0)
    count = int(rng.integers(1, 5)) if spans is None else spans - 1
    # Non-uniform interior break points with a minimum separation.
    gaps = rng.uniform(0.3, 1.5, size=count + 1)
    breaks = lo + length * np.cumsum(gaps)[:-1] / gaps.sum()
    top = max(1, degree - continuity)
    mult = rng.integers(1, top + 1, size=count) if repeated else np.ones(count, dtype=int)
    interior = np.repeat(breaks, mult)
    knots = np.r_[np.full(degree + 1, lo), interior, np.full(degree + 1, lo + length)]
    n = knots.size - degree - 1
    coefficients = np.zeros((n, dim, dim + 1))
    coefficients[:, :, :dim] = np.eye(dim) + 0.5 * rng.standard_normal((n, dim, dim))
    coefficients[:, :, dim] = rng.standard_normal((n, dim))
    return AffineSplineMotion(knots, coefficients, degree)


def span_nodes(motion, count):
    """Gauss–Legendre nodes/weights on every nonempty span, shape (S, count)."""
    breaks = np.unique(motion.knots)
    x, w = np.polynomial.legendre.leggauss(count)
    lo, hi = breaks[:-1], breaks[1:]
    half = 0.5 * (hi - lo)
    return (0.5 * (lo + hi))[:, None] + half[:, None] * x, half[:, None] * w


def derivatives(motion, x, nu):
    """[A | v]^(nu) at x by SciPy's B-spline evaluation (zeros above the degree)."""
    x = np.asarray(x, dtype=float)
    if nu > motion.degree:
        return np.zeros(x.shape + motion.coefficients.shape[1:])
    return motion.bspline(x, nu=nu)


def rigidity_integrand(motion, x, order, q=None, w=None):
    """Σ_ij w_ij (g_ij^(order))², g_ij = (A q_i)·(A q_j), from scratch."""
    d = motion.dim
    q = np.eye(d) if q is None else np.asarray(q, dtype=float)
    w = np.ones((q.shape[0], q.shape[0])) if w is None else np.asarray(w, dtype=float)
    x = np.ravel(x)
    Y = [derivatives(motion, x, nu)[:, :, :d] @ q.T for nu in range(3)]  # (N, d, T): column i is A^(nu) q_i

    def dot(a, b):  # (N, d, T) x (N, d, T) -> (N, T, T): a_i · b_j
        return np.einsum("nri,nrj->nij", a, b)

    if order == 1:
        g = dot(Y[1], Y[0]) + dot(Y[0], Y[1])
    else:
        g = dot(Y[2], Y[0]) + 2.0 * dot(Y[1], Y[1]) + dot(Y[0], Y[2])
    return np.einsum("ij,nij->n", w, g**2)


def energy_integrand(motion, x, points, masses=None):
    """Σ_i m_i |v'' + A'' p_i|², from scratch."""
    points = np.asarray(points, dtype=float)
    masses = np.ones(points.shape[0]) if masses is None else np.asarray(masses, dtype=float)
    second = derivatives(motion, np.ravel(x), 2)
    accel = np.einsum("nrc,ic->nir", second[:, :, :-1], points) + second[:, None, :, -1]
    return np.einsum("i,nir->n", masses, accel**2)


def reference_spans(motion, integrand, nodes=None):
    """Per-span integrals of an integrand with a high-order Gauss rule."""
    count = 4 * motion.degree + 12 if nodes is None else nodes
    x, w = span_nodes(motion, count)
    return np.sum(w * integrand(motion, x.ravel()).reshape(x.shape), axis=1)


def reference_value(motion, integrand):
    return float(reference_spans(motion, integrand).sum())


def quad_value(motion, integrand):
    breaks = np.unique(motion.knots)
    total = 0.0
    for a, b in zip(breaks[:-1], breaks[1:]):
        value, _ = integrate.quad(lambda s: integrand(motion, [s])[0], a, b, epsabs=0.0, epsrel=1e-13, limit=200)
        total += value
    return total


def make_objective(kind, dim, rng):
    """An objective and its from-scratch integrand."""
    if kind == "R":
        return Rigidity(order=1), lambda m, x: rigidity_integrand(m, x, 1)
    if kind == "R*":
        return Rigidity(order=2), lambda m, x: rigidity_integrand(m, x, 2)
    if kind in ("R-custom", "R*-custom"):
        order = 1 if kind == "R-custom" else 2
        T = dim + 2
        q = rng.standard_normal((T, dim))
        w = rng.uniform(0.0, 2.0, size=(T, T))
        w[0, 1] = 0.0  # not symmetric, some zeros
        w[1, 0] = 1.7
        return Rigidity(q, w, order=order), lambda m, x: rigidity_integrand(m, x, order, q, w)
    if kind == "E":
        points = rng.standard_normal((4, dim))
        masses = rng.uniform(0.1, 2.0, size=4)
        return Energy(points, masses), lambda m, x: energy_integrand(m, x, points, masses)
    if kind == "combo":
        points = rng.standard_normal((3, dim))
        objective = 2.0 * Rigidity(order=1) + 0.3 * Energy(points)
        return objective, lambda m, x: 2.0 * rigidity_integrand(m, x, 1) + 0.3 * energy_integrand(m, x, points)
    raise AssertionError(kind)


KINDS = ["R", "R*", "R-custom", "R*-custom", "E", "combo"]


def rel_close(a, b, rtol):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(np.max(np.abs(b), initial=0.0), 1e-300)
    return np.max(np.abs(a - b), initial=0.0) <= rtol * scale


# --------------------------------------------------------------------------------------
# Values against the independent computation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
def test_values_match_independent_quadrature(kind, dim, degree):
    rng = np.random.default_rng(1000 * degree + 10 * dim + KINDS.index(kind))
    for _ in range(2):
        motion = random_motion(rng, degree, dim)
        objective, integrand = make_objective(kind, dim, rng)
        expected = reference_value(motion, integrand)
        value = objective(motion)
        assert isinstance(value, float)
        if kind in ("E",) and degree == 1:
            assert value == 0.0 and expected == 0.0
            continue
        assert expected > 0
        assert abs(value - expected) <= 1e-10 * abs(expected), (value, expected)
        assert objective.value(motion) == value


@given(
    seed=st.integers(0, 2**32 - 1), degree=st.integers(1, 5), dim=st.sampled_from([2, 3]), kind=st.sampled_from(KINDS)
)
@SETTINGS
def test_values_match_independent_quadrature_hypothesis(seed, degree, dim, kind):
    rng = np.random.default_rng(seed)
    motion = random_motion(rng, degree, dim)
    objective, integrand = make_objective(kind, dim, rng)
    expected = reference_value(motion, integrand)
    assert abs(objective(motion) - expected) <= 1e-10 * abs(expected) + 1e-300


@pytest.mark.parametrize(("kind", "degree", "dim"), [("R", 3, 2), ("R*", 5, 3), ("R*-custom", 4, 2), ("E", 4, 3)])
def test_values_match_scipy_quad(kind, degree, dim):
    rng = np.random.default_rng(7 + degree)
    motion = random_motion(rng, degree, dim, spans=3)
    objective, integrand = make_objective(kind, dim, rng)
    expected = quad_value(motion, integrand)
    assert abs(objective(motion) - expected) <= 1e-10 * abs(expected)


def test_many_spans_use_several_chunks():
    # Enough spans that the assembly works through several chunks.
    rng = np.random.default_rng(3)
    motion = random_motion(rng, 3, 2, spans=1500, repeated=False)
    objective, integrand = make_objective("R", 2, rng)
    expected = reference_value(motion, integrand)
    assert abs(objective(motion) - expected) <= 1e-10 * expected
    # Directional derivative of the gradient against central differences.
    direction = rng.standard_normal(motion.coefficients.shape)
    slope = float(np.sum(objective.gradient(motion) * direction))
    assert abs(slope - fd_directional(objective, motion, direction)) <= 1e-6 * abs(slope)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dim", [2, 3])
def test_integrand_at_random_parameters(kind, dim):
    rng = np.random.default_rng(50 + KINDS.index(kind) + 10 * dim)
    for degree in range(1, 6):
        motion = random_motion(rng, degree, dim)
        objective, integrand = make_objective(kind, dim, rng)
        lo, hi = motion.domain
        t = np.sort(rng.uniform(lo, hi, size=17))
        got = objective.integrand(motion, t)
        expected = integrand(motion, t)
        assert got.shape == (17,)
        assert rel_close(got, expected, 1e-11)


# --------------------------------------------------------------------------------------
# Node counts: exactly enough
# --------------------------------------------------------------------------------------


def test_nodes_per_span_table():
    for p in range(1, 8):
        assert Rigidity(order=1).nodes_per_span(p) == 2 * p
        assert Rigidity(order=2).nodes_per_span(p) == 2 * p - 1
        assert Energy([[0.0, 0.0]]).nodes_per_span(p) == max(1, p - 1)


@pytest.mark.parametrize("kind", ["R", "R*", "E"])
@pytest.mark.parametrize("degree", [3, 4, 5])
def test_one_node_less_is_visibly_inexact(kind, degree, monkeypatch):
    rng = np.random.default_rng(degree * 31 + len(kind))
    motion = random_motion(rng, degree, 2, repeated=False)
    objective, integrand = make_objective(kind, 2, rng)
    expected = reference_value(motion, integrand)
    exact = objective(motion)
    assert abs(exact - expected) <= 1e-10 * expected
    cls = type(objective)
    original = cls.nodes_per_span
    monkeypatch.setattr(cls, "nodes_per_span", lambda self, p: original(self, p) - 1)
    assert objective.nodes_per_span(degree) == original(objective, degree) - 1
    fewer = objective(motion)
    # Beyond the 1e-10 the value tests accept, and far beyond the exact rule's error.
    assert abs(fewer - expected) > 1e-10 * expected, (fewer, expected)
    assert abs(fewer - expected) > 1e3 * max(abs(exact - expected), 1e-15 * expected)


# --------------------------------------------------------------------------------------
# Derivatives
# --------------------------------------------------------------------------------------


def _value_at(objective, motion, coefficients):
    return objective(motion.with_coefficients(coefficients))


def fd_directional(objective, motion, direction, h=1e-3):
    """d/dα f(C + α δ) at 0 by central differences with one Richardson step (exact for quartics)."""
    c = motion.coefficients

    def central(step):
        return (
            _value_at(objective, motion, c + step * direction) - _value_at(objective, motion, c - step * direction)
        ) / (2 * step)

    return (4.0 * central(h) - central(2 * h)) / 3.0


def fd_gradient(objective, motion, h=1e-3):
    c = motion.coefficients
    flat = c.ravel()
    out = np.empty(flat.size)
    for k in range(flat.size):
        e = np.zeros(flat.size)
        e[k] = 1.0
        out[k] = fd_directional(objective, motion, e.reshape(c.shape), h)
    return out.reshape(c.shape)


def fd_hessian(objective, motion, h=1e-3):
    c = motion.coefficients
    size = c.size
    columns = []
    for k in range(size):
        e = np.zeros(size)
        e[k] = 1.0
        e = e.reshape(c.shape)

        def central(step):
            plus = objective.gradient(motion.with_coefficients(c + step * e))
            minus = objective.gradient(motion.with_coefficients(c - step * e))
            return ((plus - minus) / (2 * step)).ravel()

        columns.append((4.0 * central(h) - central(2 * h)) / 3.0)
    return np.array(columns).T


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("degree", "dim"), [(1, 2), (2, 3), (3, 2), (4, 2), (5, 3)])
def test_gradient_and_hessian_against_finite_differences(kind, degree, dim):
    rng = np.random.default_rng(400 + 10 * degree + dim + 100 * KINDS.index(kind))
    motion = random_motion(rng, degree, dim, spans=2 if dim == 3 else 3)
    objective, _ = make_objective(kind, dim, rng)
    n = motion.coefficients.shape[0]
    D = dim * (dim + 1)
    gradient = objective.gradient(motion)
    assert gradient.shape == motion.coefficients.shape
    expected = fd_gradient(objective, motion)
    if np.max(np.abs(expected)) == 0:
        assert np.all(gradient == 0)
    else:
        assert rel_close(gradient, expected, 1e-6)
    hessian = objective.hessian(motion)
    assert sp.issparse(hessian) and isinstance(hessian, sp.sparray)
    assert hessian.shape == (n * D, n * D)
    dense = hessian.toarray()
    assert np.max(np.abs(dense - dense.T)) <= 1e-12 * max(np.max(np.abs(dense)), 1e-300)
    coo = sp.coo_array(hessian)
    nonzero = coo.data != 0
    offsets = np.abs(coo.row[nonzero] - coo.col[nonzero])
    if offsets.size:
        assert offsets.max() < (degree + 1) * D
    expected_h = fd_hessian(objective, motion)
    if np.max(np.abs(expected_h)) == 0:
        assert np.all(dense == 0)
    else:
        assert rel_close(dense, expected_h, 1e-6)


def test_hessian_band_is_used():
    # The band bound is tight: control points p apart are coupled.
    rng = np.random.default_rng(5)
    motion = random_motion(rng, 3, 2, spans=4, repeated=False)
    coo = sp.coo_array(Rigidity().hessian(motion))
    offsets = np.abs(coo.row - coo.col)[coo.data != 0]
    D = 6
    assert offsets.max() >= 3 * D


# --------------------------------------------------------------------------------------
# Linear combinations
# --------------------------------------------------------------------------------------


def test_linear_combination_values_and_derivatives():
    rng = np.random.default_rng(11)
    motion = random_motion(rng, 3, 2)
    f = Rigidity(order=1)
    g = Energy(rng.standard_normal((3, 2)))
    h = Rigidity(order=2)
    a, b = 1.7, 0.4
    combo = a * f + b * g
    assert isinstance(combo, LinearCombination) and isinstance(combo, Objective)
    assert abs(combo(motion) - (a * f(motion) + b * g(motion))) <= 1e-13 * combo(motion)
    assert rel_close(combo.gradient(motion), a * f.gradient(motion) + b * g.gradient(motion), 1e-13)
    dense = (a * f.hessian(motion) + b * g.hessian(motion)).toarray()
    assert rel_close(combo.hessian(motion).toarray(), dense, 1e-13)
    t = np.linspace(*motion.domain, 9)
    assert rel_close(combo.integrand(motion, t), a * f.integrand(motion, t) + b * g.integrand(motion, t), 1e-13)
    # Right multiplication, nested scaling, sums.
    assert abs((f * a)(motion) - a * f(motion)) <= 1e-13 * a * f(motion)
    scaled = 2.0 * combo
    assert abs(scaled(motion) - 2.0 * combo(motion)) <= 1e-13 * scaled(motion)
    total = sum([f, g, h])
    assert abs(total(motion) - (f(motion) + g(motion) + h(motion))) <= 1e-13 * total(motion)
    assert sum([f]) is f
    assert abs((combo + h)(motion) - (combo(motion) + h(motion))) <= 1e-13 * (combo + h)(motion)
    # Integer weights and zero weights.
    assert abs((3 * f + 0 * h)(motion) - 3 * f(motion)) <= 1e-13 * 3 * f(motion)
    assert np.all((0 * f)(motion) == 0.0)


@pytest.mark.parametrize("bad", [-1.0, -1e-300, float("nan"), float("inf"), -float("inf"), -2])
def test_bad_weights_raise_value_error(bad):
    with pytest.raises(ValueError, match="non-negative weight"):
        bad * Rigidity()
    with pytest.raises(ValueError, match="non-negative weight"):
        Rigidity() * bad
    with pytest.raises(ValueError, match="non-negative weight"):
        (Rigidity() + Energy([[0.0, 0.0]])) * bad


@pytest.mark.parametrize("bad", ["2", None, [1.0], True, 1j, np.array([1.0, 2.0])])
def test_non_number_factor_raises_type_error(bad):
    with pytest.raises(TypeError):
        Rigidity() * bad
    with pytest.raises(TypeError):
        (Rigidity() + Rigidity(order=1)) * bad


def test_adding_a_non_objective_raises_type_error():
    with pytest.raises(TypeError):
        Rigidity() + 1.0
    with pytest.raises(TypeError):
        Rigidity() + "x"


# --------------------------------------------------------------------------------------
# Step polynomial and change
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("degree", "dim"), [(1, 2), (2, 2), (3, 3), (4, 2), (5, 2)])
def test_step_polynomial_matches_direct_differences(kind, degree, dim):
    rng = np.random.default_rng(900 + 10 * degree + dim + 100 * KINDS.index(kind))
    motion = random_motion(rng, degree, dim)
    objective, integrand = make_objective(kind, dim, rng)
    step = 0.3 * rng.standard_normal(motion.coefficients.shape)
    poly = objective.step_polynomial(motion, step)
    spans = np.unique(motion.knots).size - 1
    assert poly.shape == (spans, 4)
    base_spans = reference_spans(motion, integrand)
    for alpha in (0.37, 1.0, -0.8, 2.5):
        moved = motion.with_coefficients(motion.coefficients + alpha * step)
        direct = objective(moved) - objective(motion)
        from_poly = float(np.sum(poly @ alpha ** np.arange(1, 5)))
        change = objective.change(motion, alpha * step)
        scale = max(abs(direct), objective(motion), 1e-300)
        assert abs(from_poly - direct) <= 1e-10 * scale
        assert abs(change - direct) <= 1e-10 * scale
        # Span by span against the independent integrals.
        per_span = reference_spans(moved, integrand) - base_spans
        assert rel_close(poly @ alpha ** np.arange(1, 5), per_span, 1e-9)
    if kind == "E":
        assert np.all(poly[:, 2:] == 0)  # quadratic


@pytest.mark.parametrize("kind", ["R", "R*", "E", "combo"])
def test_change_is_accurate_for_tiny_steps(kind):
    # The change is accurate far below the rounding of the value: ε g·δ + ε²/2 δᵀHδ.
    rng = np.random.default_rng(77)
    motion = random_motion(rng, 3, 2, repeated=False)
    objective, _ = make_objective(kind, 2, rng)
    step = rng.standard_normal(motion.coefficients.shape)
    g = objective.gradient(motion).ravel() @ step.ravel()
    curvature = step.ravel() @ (objective.hessian(motion) @ step.ravel())
    for eps in (1e-7, 1e-10, 1e-13):
        expected = eps * g + 0.5 * eps**2 * curvature
        assert abs(objective.change(motion, eps * step) - expected) <= 1e-9 * abs(expected)


# --------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------


def test_bezier_stretch_closed_forms():
    stretch = AffineSplineMotion.bezier([np.eye(2), np.diag([2.0, 1.0])])  # A = diag(1 + t, 1)
    # g_11 = (1 + t)²: R = ∫ (2(1+t))² = 28/3, R* = ∫ 2² = 4.
    assert abs(Rigidity(order=1)(stretch) - 28.0 / 3.0) <= 1e-13
    assert abs(Rigidity(order=2)(stretch) - 4.0) <= 1e-13
    stretch3 = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])
    assert abs(Rigidity(order=1)(stretch3) - 28.0 / 3.0) <= 1e-13
    # The same motion refined and elevated has the same value.
    refined = stretch.elevate_degree(2).insert_knots([0.3, 0.3, 0.7])
    assert abs(Rigidity(order=1)(refined) - 28.0 / 3.0) <= 1e-12
    assert abs(Rigidity(order=2)(refined) - 4.0) <= 1e-12


def test_rigid_motion_has_zero_rigidity():
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    c = np.zeros((4, 2, 3))
    c[:, :, :2] = rot
    c[:, :, 2] = [[0, 0], [1, 2], [3, -1], [4, 4]]  # any translation
    motion = AffineSplineMotion.bezier(c, domain=(0.0, 2.0)).insert_knots([0.5, 1.2])
    assert Rigidity(order=1)(motion) == pytest.approx(0.0, abs=1e-26)
    assert Rigidity(order=2)(motion) == pytest.approx(0.0, abs=1e-26)
    assert np.max(np.abs(Rigidity().gradient(motion))) <= 1e-13


def test_energy_of_parabola():
    c = np.zeros((3, 2, 3))
    c[:, :, :2] = np.eye(2)
    c[2, 0, 2] = 1.0  # the origin moves along x(t) = t²
    motion = AffineSplineMotion.bezier(c)
    assert abs(Energy([[0.0, 0.0]])(motion) - 4.0) <= 1e-13
    assert abs(Energy([[0.0, 0.0]], [2.5])(motion) - 10.0) <= 1e-13
    assert abs(Energy([[0.0, 0.0]])(motion.elevate_degree(2).insert_knots([0.25, 0.6])) - 4.0) <= 1e-12


# --------------------------------------------------------------------------------------
# Lower bounds
# --------------------------------------------------------------------------------------


def test_holladay_bound_order_1_is_polygon_energy():
    rng = np.random.default_rng(21)
    times = np.cumsum(rng.uniform(0.2, 2.0, size=6))
    values = rng.standard_normal((6, 5))
    expected = [
        sum((values[m + 1, k] - values[m, k]) ** 2 / (times[m + 1] - times[m]) for m in range(5)) for k in range(5)
    ]
    assert rel_close(holladay_bound(times, values, 1), expected, 1e-13)


@pytest.mark.parametrize("count", [2, 3, 4, 7])
def test_holladay_bound_order_2_is_natural_spline_energy(count):
    rng = np.random.default_rng(22 + count)
    times = np.cumsum(rng.uniform(0.2, 2.0, size=count))
    values = rng.standard_normal((count, 3))
    expected = []
    for k in range(3):
        spline = CubicSpline(times, values[:, k], bc_type="natural")
        expected.append(
            sum(
                integrate.quad(lambda s: spline(s, 2) ** 2, a, b, epsabs=0.0, epsrel=1e-13)[0]
                for a, b in zip(times[:-1], times[1:])
            )
        )
    got = holladay_bound(times, values, 2)
    assert got.shape == (3,)
    if count == 2:
        assert np.all(np.abs(got) <= 1e-28) and np.all(np.abs(expected) <= 1e-28)
    else:
        assert rel_close(got, expected, 1e-11)


def _gram_values(keys, q, w):
    """Keyframe values of g_ij, flattened as (M, T*T), and the weights."""
    images = np.einsum("mrc,ic->mri", keys.linear, q)
    return np.einsum("mri,mrj->mij", images, images).reshape(len(keys), -1)


def test_rigidity_lower_bound_formula_with_custom_vectors():
    rng = np.random.default_rng(23)
    keys = random_keys(rng, 5, 3)
    times = np.cumsum(rng.uniform(0.3, 1.5, size=5))
    q = rng.standard_normal((4, 3))
    w = rng.uniform(0.0, 1.0, size=(4, 4))
    values = _gram_values(keys, q, w)
    for order in (1, 2):
        expected = 0.0
        for k in range(16):
            if order == 1:
                bound = np.sum(np.diff(values[:, k]) ** 2 / np.diff(times))
            else:
                s = CubicSpline(times, values[:, k], bc_type="natural")
                bound = sum(
                    integrate.quad(lambda x: s(x, 2) ** 2, a, b, epsrel=1e-13)[0] for a, b in zip(times[:-1], times[1:])
                )
            expected += w.ravel()[k] * bound
        got = Rigidity(q, w, order=order).lower_bound(keys.with_times(times))
        assert abs(got - expected) <= 1e-10 * expected
        # keyframes' own times are the default
        assert Rigidity(q, w, order=order).lower_bound(keys.with_times(times)) == got


def random_keys(rng, count, dim, rigid=False):
    linear = []
    for _ in range(count):
        u, _, vt = np.linalg.svd(rng.standard_normal((dim, dim)))
        rotation = u @ vt
        if np.linalg.det(rotation) < 0:
            rotation[:, 0] *= -1
        linear.append(rotation if rigid else rotation @ np.diag(rng.uniform(0.6, 1.6, size=dim)))
    return Keyframes(linear=linear, translation=rng.standard_normal((count, dim)) * 2)


def interpolating_motions(rng, keys, times, count, continuity):
    """Random motions through the keyframes: refined/elevated interpolants, perturbed."""
    M, d = len(keys), keys.dim
    D = d * (d + 1)
    out = []
    for k in range(count):
        motion = interpolate(keys, [3, 5][k % 2], times=times)
        extra = rng.uniform(times[0], times[-1], size=int(rng.integers(1, 2 * M)))
        motion = motion.insert_knots(extra)
        if k % 3 == 2:
            motion = motion.elevate_degree()
        if continuity == 0 and k % 2 == 1:
            present = int(np.sum(motion.knots == extra[0]))
            motion = motion.insert_knots(np.repeat(extra[:1], motion.degree - present))  # a C0 knot
        targets = keys.coefficients.reshape(M, D)
        constraints = InterpolationConstraints(motion.knots, motion.degree, times, targets, np.ones(D, dtype=bool))
        base = motion.coefficients.reshape(-1, D)
        free = constraints.free_values(base)
        free = free + rng.uniform(0.05, 1.0) * rng.standard_normal(free.shape)
        coefficients = constraints.coefficients(free, base).reshape(motion.coefficients.shape)
        moved = motion.with_coefficients(coefficients)
        error = np.max(np.abs(moved.rows(times) - keys.coefficients))
        assert error <= 1e-12 * np.max(np.abs(keys.coefficients)), error
        out.append(moved)
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_lower_bounds_hold_for_interpolating_motions(dim):
    rng = np.random.default_rng(30 + dim)
    keys = random_keys(rng, 5, dim)
    times = np.cumsum(rng.uniform(0.5, 1.5, size=5))
    points = rng.standard_normal((3, dim))
    q = rng.standard_normal((dim + 1, dim))
    w = rng.uniform(0, 1, size=(dim + 1, dim + 1))
    objectives = [Rigidity(order=1), Rigidity(q, w, order=1)]
    smooth_objectives = [Rigidity(order=2), Rigidity(q, w, order=2), Energy(points)]
    for objective in objectives:
        bound = objective.lower_bound(keys.with_times(times))
        assert bound > 0
        for motion in interpolating_motions(rng, keys, times, 6, continuity=0):
            assert objective(motion) >= bound
    # R* and E need g (and the paths) to be C1 for the Holladay bound.
    for objective in smooth_objectives:
        bound = objective.lower_bound(keys.with_times(times))
        assert bound > 0
        for motion in interpolating_motions(rng, keys, times, 6, continuity=1):
            assert objective(motion) >= bound
    # The bounds are attained in the limit: not far below the interpolant's value.
    start = interpolate(keys, times=times)
    assert Rigidity().lower_bound(keys.with_times(times)) <= Rigidity()(start)


def test_energy_lower_bound_formula():
    rng = np.random.default_rng(24)
    keys = random_keys(rng, 4, 2)
    times = np.array([0.0, 0.5, 2.0, 2.5])
    points = rng.standard_normal((3, 2))
    masses = np.array([0.5, 1.0, 2.0])
    expected = 0.0
    for i in range(3):
        path = keys.translation + np.einsum("mrc,c->mr", keys.linear, points[i])
        for r in range(2):
            s = CubicSpline(times, path[:, r], bc_type="natural")
            expected += masses[i] * sum(
                integrate.quad(lambda x: s(x, 2) ** 2, a, b, epsrel=1e-13)[0] for a, b in zip(times[:-1], times[1:])
            )
    assert abs(Energy(points, masses).lower_bound(keys.with_times(times)) - expected) <= 1e-10 * expected


@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_keyframes_have_zero_rigidity_bound(dim):
    rng = np.random.default_rng(40 + dim)
    keys = random_keys(rng, 6, dim, rigid=True)
    for order in (1, 2):
        assert Rigidity(order=order).lower_bound(keys) == 0.0
        q = rng.standard_normal((dim + 2, dim))
        assert Rigidity(q, order=order).lower_bound(keys) == pytest.approx(0.0, abs=1e-20)


def test_combination_lower_bound_is_weighted_sum():
    rng = np.random.default_rng(25)
    keys = random_keys(rng, 4, 2)
    e = Energy(rng.standard_normal((2, 2)))
    combo = 2.0 * Rigidity() + 0.5 * e
    expected = 2.0 * Rigidity().lower_bound(keys) + 0.5 * e.lower_bound(keys)
    assert abs(combo.lower_bound(keys) - expected) <= 1e-13 * expected


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


def test_rigidity_validation_errors():
    with pytest.raises(ValueError, match="span"):
        Rigidity(test_vectors=[[1.0, 0.0], [2.0, 0.0]])
    with pytest.raises(ValueError, match="span"):
        Rigidity(test_vectors=[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="non-negative"):
        Rigidity(weights=[[1.0, -0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="shape"):
        Rigidity(weights=[[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    with pytest.raises(ValueError, match="shape"):
        Rigidity(test_vectors=np.eye(2), weights=np.ones((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        Rigidity(weights=np.ones(3))
    with pytest.raises(ValueError, match="NaN"):
        Rigidity(test_vectors=[[1.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(ValueError, match="NaN"):
        Rigidity(weights=[[1.0, np.inf], [0.0, 1.0]])
    for order in (3, 0, True, "2"):
        with pytest.raises(ValueError, match="order"):
            Rigidity(order=order)


def test_energy_validation_errors():
    with pytest.raises(ValueError, match="non-negative"):
        Energy([[0.0, 0.0], [1.0, 1.0]], masses=[1.0, -1.0])
    with pytest.raises(ValueError, match="shape"):
        Energy([[0.0, 0.0], [1.0, 1.0]], masses=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        Energy([0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        Energy([[0.0, np.nan]])
    with pytest.raises(ValueError, match="NaN"):
        Energy([[0.0, 0.0]], masses=[np.nan])
    with pytest.raises(ValueError, match="at least one"):
        Energy(np.zeros((0, 2)))


def test_dimension_mismatch_between_objective_and_motion():
    rng = np.random.default_rng(26)
    motion = random_motion(rng, 3, 2)
    keys = random_keys(rng, 3, 2)
    rigid3 = Rigidity(test_vectors=np.eye(3))
    energy3 = Energy(np.zeros((1, 3)))
    weights3 = Rigidity(weights=np.ones((3, 3)))
    for objective, message in [
        (rigid3, "R\\^3"),
        (energy3, "R\\^3"),
        (weights3, "shape"),
        (Rigidity() + rigid3, "R\\^3"),
    ]:
        for call in (objective.value, objective.gradient, objective.hessian):
            with pytest.raises(ValueError, match=message):
                call(motion)
        with pytest.raises(ValueError, match=message):
            objective.integrand(motion, [0.5 * sum(motion.domain)])
        with pytest.raises(ValueError, match=message):
            objective.step_polynomial(motion, np.zeros(motion.coefficients.shape))
        with pytest.raises(ValueError, match=message):
            objective.lower_bound(keys)


def test_rigidity_lower_bound_function_matches_the_method():
    from affmotion import rigidity_lower_bound

    rng = np.random.default_rng(11)
    keys = Keyframes(linear=rng.normal(size=(5, 3, 3)) + 2 * np.eye(3), translation=rng.normal(size=(5, 3)))
    vectors, weights = rng.normal(size=(4, 3)), rng.uniform(size=(4, 4))
    for order in (1, 2):
        expected = Rigidity(vectors, weights, order=order).lower_bound(keys.with_times("chord"))
        assert rigidity_lower_bound(keys, vectors, weights, order=order, times="chord") == expected
    assert rigidity_lower_bound(keys) == minimize_distortion(keys, refine="none").lower_bound


# --- the energy from differences: translation-invariant, never negative ---------------------


@pytest.mark.parametrize("degree", [2, 3, 5])
@pytest.mark.parametrize("length", [1e-4, 1.0, 1e4])
def test_energy_of_a_constant_speed_line_is_zero(degree, length):
    c = np.zeros((degree + 1, 2, 3))
    c[:, :, :2] = np.eye(2)
    c[:, 0, 2] = np.linspace(0, 1, degree + 1)  # v(t) = t / length: constant speed
    motion = AffineSplineMotion.bezier(c, domain=(0, length)).insert_knots(length * np.array([0.3, 0.6]))
    value = Energy([[0, 0], [1, 1]])(motion)
    # exact: 0; the scale of one unit of acceleration over the domain is 1 / length³
    assert 0.0 <= value <= 1e-24 / length**3


def test_energy_of_a_quadratic_against_its_closed_form():
    # the origin moves along v(t) = (a t², b t) on [0, h]: ∫ |v''|² = 4 a² h; a point x adds A''x = 0
    a, b, h = 3.0, -2.0, 0.7
    c = np.zeros((3, 2, 3))
    c[:, :, :2] = np.eye(2)
    c[:, :, 2] = [[0, 0], [0, b * h / 2], [a * h**2, b * h]]
    motion = AffineSplineMotion.bezier(c, domain=(0, h)).elevate_degree(2).insert_knots([0.2, 0.5])
    assert Energy([[0.0, 0.0], [5.0, -1.0]], [2.0, 0.5])(motion) == pytest.approx(2.5 * 4 * a**2 * h, rel=1e-13)


@pytest.mark.parametrize("offset", [1e3, 1e6, 1e9])
def test_energy_is_translation_invariant(offset):
    rng = np.random.default_rng(11)
    keys = Keyframes(linear=np.eye(3) + 0.2 * rng.normal(size=(6, 3, 3)), translation=rng.normal(size=(6, 3)))
    motion = interpolate(keys).insert_knots(np.arange(5) + 0.5)
    far = motion.with_coefficients(motion.coefficients + np.r_[np.zeros(3), offset][None, None, :])
    energy = Energy(rng.normal(size=(4, 3)))
    near_value, far_value = energy(motion), energy(far)
    assert far_value == pytest.approx(near_value, rel=1e-16 * offset * 100)
    step = rng.normal(size=motion.coefficients.shape)
    np.testing.assert_allclose(
        energy.step_polynomial(far, step), energy.step_polynomial(motion, step), rtol=1e-14 * offset * 100, atol=0
    )
