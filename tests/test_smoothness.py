"""Tests of affmotion.objectives.smoothness: S = ∫ Σ_{i<j} skew(AᵀA'')_ij² dt + w_v ∫ |v''|² dt.

Oracles written here: A, A'' from SciPy's BSpline evaluation of the coefficient
spline, the integrand spelled out with NumPy and integrated span by span by
``scipy.integrate.quad``; derivatives against central differences; for nearly
rigid motions, against ∫ |ω̇|² of the rigid projection.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.spatial.transform import Rotation

from affmotion import (
    AffineSplineMotion,
    Energy,
    InputError,
    Keyframes,
    ReducedProblem,
    Rigidity,
    Smoothness,
    interpolate,
    minimize_distortion,
    optimize,
)
from affmotion.analysis.measures import angular_acceleration_energy

SETTINGS = settings(max_examples=10, deadline=None)


def random_motion(rng, dim=3, degree=3, spans=5):
    inner = np.sort(rng.uniform(0.0, 3.0, spans - 1))
    knots = np.concatenate([[0.0] * (degree + 1), inner, [3.0] * (degree + 1)])
    n = knots.size - degree - 1
    rows = np.concatenate([np.eye(dim), np.zeros((dim, 1))], axis=1)
    coefficients = rows + 0.4 * rng.normal(size=(n, dim, dim + 1))
    return AffineSplineMotion(knots, coefficients, degree)


def reference_integrand(motion, t, translation_weight=0.0):
    """Σ_{i<j} W_ij² + w_v |v''|², written out from the B-spline of the coefficients."""
    d = motion.dim
    rows0, rows2 = motion.bspline(t, 0), motion.bspline(t, 2)
    a, a2 = rows0[..., :d], rows2[..., :d]
    k = np.swapaxes(a, -1, -2) @ a2
    w = 0.5 * (k - np.swapaxes(k, -1, -2))
    iu, ju = np.triu_indices(d, 1)
    return np.sum(w[..., iu, ju] ** 2, axis=-1) + translation_weight * np.sum(rows2[..., d] ** 2, axis=-1)


def reference_value(motion, translation_weight=0.0):
    breaks = motion.breakpoints
    return sum(
        integrate.quad(lambda x: float(reference_integrand(motion, x, translation_weight)), lo, hi, epsabs=1e-13)[0]
        for lo, hi in zip(breaks[:-1], breaks[1:])
    )


@pytest.mark.parametrize("dim, degree, weight", [(2, 3, 0.0), (3, 3, 0.0), (3, 3, 0.7), (3, 5, 0.0), (2, 4, 1.3)])
def test_value_is_exact_quadrature_of_the_integrand(dim, degree, weight):
    rng = np.random.default_rng(dim * 10 + degree)
    motion = random_motion(rng, dim, degree)
    objective = Smoothness(weight)
    assert objective(motion) == pytest.approx(reference_value(motion, weight), rel=1e-11)
    t = np.linspace(0.0, 3.0, 17)
    assert np.allclose(objective.integrand(motion, t), reference_integrand(motion, t, weight), rtol=1e-12, atol=1e-12)
    # 2p − 1 nodes are exact; 2p − 2 are not (the integrand has degree 4p − 4)
    assert objective.nodes_per_span(degree) == 2 * degree - 1


def test_closed_form():
    # A(t) = I + t² J: AᵀA'' = 2J + 2t² I, W_10 = 2 → S = 4 on [0, 1]; v = (t³, 0, ·): ∫ |6t|² = 12
    c = np.zeros((4, 2, 3))
    c[:, :, :2] = np.eye(2)
    c[2:, 0, 1], c[2:, 1, 0] = -1.0 / 3.0, 1.0 / 3.0  # elevated t² (degree 3): control values 0, 0, 1/3, 1
    c[3, 0, 1], c[3, 1, 0] = -1.0, 1.0
    c[3, 0, 2] = 1.0  # v_x = t³
    motion = AffineSplineMotion.bezier(c)
    assert np.allclose(motion.linear(0.5), np.eye(2) + 0.25 * np.array([[0, -1], [1, 0]]))
    assert Smoothness()(motion) == pytest.approx(4.0, rel=1e-13)
    assert Smoothness(0.5)(motion) == pytest.approx(4.0 + 0.5 * 12.0, rel=1e-13)


@pytest.mark.parametrize("weight", [0.0, 0.3])
def test_gradient_and_hessian_against_central_differences(weight):
    rng = np.random.default_rng(3)
    motion = random_motion(rng, 3, 3)
    objective = Smoothness(weight)
    c = motion.coefficients
    x = c.ravel()
    grad = objective.gradient(motion).ravel()
    hess = objective.hessian(motion).toarray()
    assert np.array_equal(hess, hess.T)

    def value(y):
        return objective(motion.with_coefficients(y.reshape(c.shape)))

    def gradient(y):
        return objective.gradient(motion.with_coefficients(y.reshape(c.shape))).ravel()

    h = 1e-5
    for i in rng.choice(x.size, 12, replace=False):
        e = np.zeros(x.size)
        e[i] = h
        # quartic: central differences with one Richardson step are exact up to rounding
        d1 = (value(x + e) - value(x - e)) / (2 * h)
        d2 = (value(x + 2 * e) - value(x - 2 * e)) / (4 * h)
        assert (4 * d1 - d2) / 3 == pytest.approx(grad[i], rel=1e-7, abs=1e-7)
        g1 = (gradient(x + e) - gradient(x - e)) / (2 * h)
        g2 = (gradient(x + 2 * e) - gradient(x - 2 * e)) / (4 * h)
        assert np.allclose((4 * g1 - g2) / 3, hess[i], rtol=1e-7, atol=1e-6)
    # the translation column is active only with a translation weight
    assert objective.active_columns(3)[3] == (weight > 0)


def test_gauss_newton_hessian_is_positive_semidefinite_and_part_of_the_exact_one():
    from affmotion.objectives.assembly import Assembly, blocks_to_sparse

    rng = np.random.default_rng(4)
    motion = random_motion(rng, 3, 3)
    acc = Assembly(motion, gradient=False, hessian=True, gauss_newton=True)
    Smoothness().assemble(acc, 1.0)
    gn = blocks_to_sparse(acc.blocks).toarray()
    assert np.linalg.eigvalsh(gn).min() > -1e-10 * np.abs(gn).max()
    exact = Smoothness().hessian(motion).toarray()
    assert not np.allclose(gn, exact)


def test_step_polynomial_is_the_change_along_a_line():
    rng = np.random.default_rng(5)
    motion = random_motion(rng, 3, 4)
    step = rng.normal(size=motion.coefficients.shape)
    objective = Smoothness(0.2)
    poly = objective.step_polynomial(motion, step)
    assert poly.shape == (motion.breakpoints.size - 1, 4)
    for alpha in (0.1, 0.7, -1.3):
        moved = objective(motion.with_coefficients(motion.coefficients + alpha * step))
        assert poly.sum(axis=0) @ alpha ** np.arange(1, 5) == pytest.approx(moved - objective(motion), rel=1e-11)


@SETTINGS
@given(st.integers(0, 2**32 - 1))
def test_invariant_under_constant_rotations_of_space_and_body(seed):
    rng = np.random.default_rng(seed)
    motion = random_motion(rng, 3, 3, spans=3)
    q1, q2 = Rotation.random(2, random_state=seed).as_matrix()
    c = motion.coefficients
    turned = np.concatenate([q1 @ c[..., :3] @ q2, c[..., 3:]], axis=-1)
    value = Smoothness()(motion)
    assert Smoothness()(motion.with_coefficients(turned)) == pytest.approx(value, rel=1e-10, abs=1e-12)


def test_units():
    # A = a Â, t = τ t̂, v = b v̂: S = a⁴ τ⁻³ Ŝ with the translation weight scaled by b² / a⁴
    rng = np.random.default_rng(6)
    motion = random_motion(rng, 2, 3)
    a, b, tau = 2.0, 0.5, 4.0
    c = motion.coefficients
    scaled = AffineSplineMotion(
        tau * motion.knots, np.concatenate([a * c[..., :2], b * c[..., 2:]], axis=-1), motion.degree
    )
    unit, log_factor = Smoothness(0.3).normalized(a, b, tau)
    assert Smoothness(0.3)(scaled) == pytest.approx(2.0**log_factor * unit(motion), rel=1e-12)


def test_lower_bound_is_the_translation_bound_only():
    rng = np.random.default_rng(7)
    keys = Keyframes(linear=Rotation.random(5, random_state=7).as_matrix(), translation=rng.normal(size=(5, 3)))
    keys = keys.resolved()
    assert Smoothness().lower_bound(keys) == 0.0
    origin = Energy(np.zeros((1, 3)))
    assert Smoothness(2.0).lower_bound(keys) == pytest.approx(2.0 * origin.lower_bound(keys))
    assert np.allclose(Smoothness(2.0).interval_bounds(keys), 2.0 * origin.interval_bounds(keys))


def test_needs_a_c1_motion_and_a_valid_weight():
    keys = Keyframes(linear=Rotation.from_rotvec([[0, 0, 0], [0.5, 0, 0], [0.5, 0.5, 0]]).as_matrix())
    rough = interpolate(keys, 1).elevate_degree()  # degree 2, double knot at t = 1: only C0
    with pytest.raises(InputError, match="needs a C1 motion"):
        ReducedProblem(rough, keys, Smoothness())
    for bad in (-1.0, float("nan"), "1"):
        with pytest.raises(InputError, match="translation_weight"):
            Smoothness(bad)


def test_optimize_and_minimize_distortion_accept_it():
    turns = Rotation.from_rotvec([[0, 0, 0], [0.7, 0, 0], [0.7, 0.7, 0], [0.7, 0.7, 0.7], [1.2, 0.7, 0.7]])
    keys = Keyframes(linear=turns.as_matrix(), translation=np.eye(5, 3), times=[0, 1, 2, 3, 4])
    start = interpolate(keys).insert_knots([0.5, 1.5, 2.5, 3.5])
    result = optimize(start, keys, 100.0 * Rigidity() + Smoothness(0.1))
    assert result.converged and result.value < result.initial_value
    assert np.abs(result.motion([0, 1, 2, 3, 4]) - keys.matrices).max() < 1e-12
    piped = minimize_distortion(keys, 100.0 * Rigidity() + Smoothness())
    assert piped.converged and piped.value < piped.initial_value


def test_agrees_with_the_angular_acceleration_of_the_rigidified_motion():
    # For a nearly rigid motion (max |AᵀA − I| ≈ 1e-4), S (w_v = 0) is ∫ |ω̇|² of its rigid projection,
    # measured independently by adaptive quadrature of the polar factor's derivatives.
    turns = Rotation.from_rotvec([[0, 0, 0], [0.7, 0, 0], [0.7, 0.7, 0], [0.7, 0.7, 0.7], [1.2, 0.7, 0.7]])
    keys = Keyframes(linear=turns.as_matrix(), translation=np.eye(5, 3), times=[0, 1, 2.5, 3, 4])
    result = minimize_distortion(keys, rigid=True)
    omega = angular_acceleration_energy(result.rigid_motion)
    assert Smoothness()(result.motion) == pytest.approx(omega, rel=2e-3)
    # and not for a far from rigid one
    assert Smoothness()(result.initial) != pytest.approx(angular_acceleration_energy(result.initial), rel=0.1)
