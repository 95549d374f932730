"""Tests for affmotion.ReducedProblem: the objective on the free unknowns, against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as so

from affmotion import Energy, InputError, Keyframes, ReducedProblem, Rigidity, examples, interpolate, optimize


def _problem(objective=None, seed=0, count=5):
    rng = np.random.default_rng(seed)
    keys = Keyframes(
        linear=np.eye(3) + 0.3 * rng.normal(size=(count, 3, 3)), translation=rng.normal(size=(count, 3))
    ).with_times(np.cumsum(rng.uniform(0.5, 1.5, count)))
    start = interpolate(keys).insert_knots(0.5 * (keys.times[1:] + keys.times[:-1]))
    objective = Rigidity() + 0.1 * Energy([[0.0, 0, 0], [1, 0, 0], [0, 1, 1]]) if objective is None else objective
    return keys, start, ReducedProblem(start, keys, objective)


def test_every_point_is_an_interpolating_motion():
    keys, _, problem = _problem()
    x = problem.x0 + np.random.default_rng(1).normal(size=problem.size)
    motion = problem.motion_at(x)
    assert np.abs(motion(keys.times) - keys.matrices).max() <= 1e-13


def test_gradient_and_hessian_against_finite_differences():
    _, _, problem = _problem(seed=2)
    rng = np.random.default_rng(3)
    x = problem.x0 + 0.05 * rng.normal(size=problem.size)
    direction = rng.normal(size=problem.size)
    h = 1e-5
    # central differences of the value along a direction, and of the gradient
    slope = (problem.value(x + h * direction) - problem.value(x - h * direction)) / (2 * h)
    assert problem.gradient(x) @ direction == pytest.approx(slope, rel=1e-7)
    curvature = (problem.gradient(x + h * direction) - problem.gradient(x - h * direction)) / (2 * h)
    np.testing.assert_allclose(problem.hessian(x) @ direction, curvature, rtol=0, atol=1e-6 * np.abs(curvature).max())


def test_hessian_is_symmetric_banded_and_matches_the_banded_storage():
    _, _, problem = _problem(Rigidity(), seed=4, count=12)
    hessian = problem.hessian(problem.x0).toarray()
    banded = problem.banded_hessian(problem.x0)
    u = banded.shape[0] - 1
    np.testing.assert_array_equal(hessian, hessian.T)
    rows, cols = np.nonzero(hessian)
    assert np.abs(rows - cols).max() <= u < problem.size / 3
    for k in range(u + 1):
        np.testing.assert_array_equal(np.diagonal(hessian, -k), banded[k, : problem.size - k])


def test_value_and_gradient_come_from_one_assembly():
    _, _, problem = _problem(seed=5)
    value, gradient = problem.value_and_gradient(problem.x0)
    assert value == pytest.approx(problem.value(problem.x0), rel=1e-13)
    np.testing.assert_array_equal(gradient, problem.gradient(problem.x0))


def test_a_generic_optimizer_on_the_reduced_problem_finds_what_optimize_finds():
    ex = examples.get("fig3")
    keys = ex.keyframes.resolved()
    start = interpolate(keys).insert_knots(np.arange(len(keys) - 1) + 0.5)
    problem = ReducedProblem(start, keys, ex.objective)
    theirs = so.minimize(
        problem.value_and_gradient, problem.x0, jac=True, hess=problem.hessian, method="trust-constr", tol=1e-14
    )
    ours = optimize(start, keys, ex.objective)
    assert ours.value <= theirs.fun * (1 + 1e-9)
    assert theirs.fun == pytest.approx(ours.value, rel=1e-8)


def test_errors_name_the_problem():
    keys, start, _ = _problem(Rigidity())
    with pytest.raises(InputError, match="outside the motion's domain"):
        ReducedProblem(start, keys.with_times(keys.times + 100.0), Rigidity())
    with pytest.raises(InputError, match="R\\^2, the motion in R\\^3"):
        ReducedProblem(start, Keyframes(linear=[np.eye(2)] * 5), Rigidity())
    with pytest.raises(InputError, match="to be an Objective"):
        ReducedProblem(start, keys, "R*")


def test_hessian_vector_product_is_the_sparse_product():
    _, _, problem = _problem(seed=6, count=9)
    rng = np.random.default_rng(7)
    x = problem.x0 + 0.1 * rng.normal(size=problem.size)
    v = rng.normal(size=problem.size)
    np.testing.assert_allclose(problem.hessian_vector(x, v), problem.hessian(x) @ v, rtol=1e-13, atol=1e-13)
