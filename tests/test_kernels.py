"""Tests for the compiled rigidity kernels (affmotion._kernel.compiled, numba).

The NumPy formulation of :class:`~affmotion.Rigidity` is one reference; the
from-scratch integrand and finite differences of ``test_objectives`` are the
independent other. The kernels run here on small motions by lowering the
span threshold, so every case is quick.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affmotion import Keyframes, Rigidity, interpolate, optimize
from affmotion._kernel import compiled as _kernels
from affmotion.objectives.assembly import Assembly
from test_objectives import fd_gradient, random_motion, reference_value, rigidity_integrand

pytest.importorskip("numba")


@pytest.fixture
def compiled(monkeypatch):
    """Kernels on for every motion, however small."""
    monkeypatch.setattr(_kernels, "MIN_SPANS", 1)
    assert _kernels._compiled() is not None


def assembled(objective, motion, entries=None, gauss_newton=False, hessian=True, gradient=True):
    acc = Assembly(motion, gradient=gradient, hessian=hessian, entries=entries, gauss_newton=gauss_newton)
    objective.assemble(acc, 1.7)
    return acc


def objectives(dim, rng):
    q = rng.standard_normal((dim + 2, dim))
    w = rng.uniform(0.0, 2.0, size=(dim + 2, dim + 2))
    w[0, 1], w[1, 0] = 0.0, 1.3  # not symmetric, a zero
    return [Rigidity(order=1), Rigidity(order=2), Rigidity(q, w, order=1), Rigidity(q, w, order=2)]


def close(a, b, rtol=1e-12):
    return np.max(np.abs(a - b), initial=0.0) <= rtol * max(np.max(np.abs(b), initial=0.0), 1e-300)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("degree", [2, 3, 5])
@pytest.mark.parametrize("gauss_newton", [False, True])
def test_assembly_matches_numpy(dim, degree, gauss_newton, monkeypatch):
    rng = np.random.default_rng(10 * dim + degree)
    motion = random_motion(rng, degree, dim, spans=7, continuity=1)
    cols = dim + 1
    # Only some linear entries kept, as the optimiser asks; the translation never.
    entries = np.array([r * cols + c for r in range(dim) for c in range(dim) if (r + c) % 3 != 1])
    for objective in objectives(dim, rng):
        for stored in (None, entries):
            monkeypatch.setattr(_kernels, "MIN_SPANS", 10**12)
            reference = assembled(objective, motion, stored, gauss_newton)
            monkeypatch.setattr(_kernels, "MIN_SPANS", 1)
            fast = assembled(objective, motion, stored, gauss_newton)
            assert np.isclose(fast.value, reference.value, rtol=1e-13, atol=0)
            assert close(fast.gradient, reference.gradient)
            assert close(fast.blocks, reference.blocks)


@pytest.mark.parametrize("dim", [2, 3])
def test_value_only_and_gradient_only(dim, monkeypatch):
    rng = np.random.default_rng(dim)
    motion = random_motion(rng, 3, dim, spans=5, continuity=1)
    for objective in objectives(dim, rng):
        monkeypatch.setattr(_kernels, "MIN_SPANS", 10**12)
        reference = assembled(objective, motion, hessian=False)
        monkeypatch.setattr(_kernels, "MIN_SPANS", 1)
        value_only = assembled(objective, motion, hessian=False, gradient=False)
        gradient_only = assembled(objective, motion, hessian=False)
        assert value_only.gradient is None and value_only.blocks is None
        assert np.isclose(value_only.value, reference.value, rtol=1e-13, atol=0)
        assert close(gradient_only.gradient, reference.gradient)


@pytest.mark.parametrize("dim", [2, 3])
def test_values_and_gradient_against_independent_integrand(dim, compiled):
    rng = np.random.default_rng(40 + dim)
    motion = random_motion(rng, 3, dim, spans=4, continuity=1)
    for order in (1, 2):
        objective = Rigidity(order=order)
        expected = reference_value(motion, lambda m, x, order=order: rigidity_integrand(m, x, order))
        assert np.isclose(objective(motion), expected, rtol=1e-12)
        acc = Assembly(motion, hessian=False)
        objective.assemble(acc, 1.0)
        assert np.isclose(acc.value, expected, rtol=1e-12)
        numeric = fd_gradient(objective, motion)
        assert close(acc.gradient, numeric, rtol=1e-7)


@pytest.mark.parametrize("dim", [2, 3])
def test_step_polynomial_matches_numpy_and_differences(dim, monkeypatch):
    rng = np.random.default_rng(70 + dim)
    motion = random_motion(rng, 4, dim, spans=6, continuity=1)
    step = rng.standard_normal(motion.coefficients.shape)
    for objective in objectives(dim, rng):
        monkeypatch.setattr(_kernels, "MIN_SPANS", 10**12)
        reference = objective.step_polynomial(motion, step)
        monkeypatch.setattr(_kernels, "MIN_SPANS", 1)
        fast = objective.step_polynomial(motion, step)
        assert fast.shape == reference.shape
        assert close(fast, reference)
        # The quartic is the exact change along the step.
        alpha = 0.37
        change = objective(motion.with_coefficients(motion.coefficients + alpha * step)) - objective(motion)
        assert np.isclose(fast.sum(axis=0) @ alpha ** np.arange(1, 5), change, rtol=1e-10)


def test_optimize_agrees_with_and_without_kernels(monkeypatch):
    rng = np.random.default_rng(5)
    count = 40
    rotation = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.25, size=(count, 3)), axis=0)).as_matrix()
    keys = Keyframes(
        linear=rotation * rng.uniform(0.9, 1.1, size=(count, 1, 3)), translation=rng.normal(size=(count, 3))
    )
    start = interpolate(keys).insert_knots(np.arange(count - 1) / (count - 1) + 0.5 / (count - 1))
    results = {}
    for threshold in (10**12, 1):
        monkeypatch.setattr(_kernels, "MIN_SPANS", threshold)
        results[threshold] = optimize(start, keys, Rigidity())
    slow, fast = results[10**12], results[1]
    assert slow.converged and fast.converged
    assert abs(fast.iterations - slow.iterations) <= 1
    assert np.isclose(fast.value, slow.value, rtol=1e-10)


def test_threshold_and_switch(monkeypatch):
    motion = random_motion(np.random.default_rng(0), 3, 2, spans=4)
    assert not _kernels.available(motion)  # the paper's sizes stay in NumPy
    monkeypatch.setattr(_kernels, "MIN_SPANS", 4)
    assert _kernels.available(motion)
    monkeypatch.setenv("AFFMOTION_KERNELS", "numpy")
    _kernels._compiled.cache_clear()
    try:
        assert not _kernels.available(motion)
    finally:
        monkeypatch.delenv("AFFMOTION_KERNELS")
        _kernels._compiled.cache_clear()
    assert _kernels.available(motion)


def test_small_problems_do_not_load_numba():
    code = (
        "import sys; from affmotion import minimize_distortion; from affmotion import examples; "
        "minimize_distortion(examples.get('fig5').keyframes); print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
