"""Tests of affmotion.model.rigid_projection: the rigid projection x ↦ v(t) + U(t) x."""

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from affmotion import AffineSplineMotion, Keyframes, examples, interpolate, minimize_distortion
from affmotion.analysis.baselines import componentwise, matrix_log, polar
from affmotion.analysis.measures import report, rigidity
from affmotion.model.rigid_projection import RigidMotion, rigidify
from test_baselines import derivative, random_keyframes, relative_error


@pytest.mark.parametrize("d", [2, 3])
def test_rigidify_of_rigid_keyframes_is_orthogonal_and_meets_them(d):
    keys = random_keyframes(40, d, count=6, rigid=True)
    base = componentwise(keys)
    rigid = rigidify(base)
    t = np.linspace(*rigid.domain, 2001)
    u = rigid.linear(t)
    assert np.max(np.abs(np.swapaxes(u, 1, 2) @ u - np.eye(d))) <= 1e-12
    assert np.allclose(np.linalg.det(u), 1.0, atol=1e-12)
    assert np.max(np.abs(rigid(keys.times) - keys.matrices)) <= 1e-12
    assert np.array_equal(rigid.translation(t), base.translation(t))
    # the base motion itself is far from rigid between the keyframes
    a = base.linear(t)
    assert np.max(np.abs(np.swapaxes(a, 1, 2) @ a - np.eye(d))) > 1e-2


def test_rigidify_of_the_paper_rigid_example():
    ex = examples.get("fig7")
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    rigid = rigidify(result.motion)
    u = rigid.linear(np.linspace(*rigid.domain, 1001))
    assert np.max(np.abs(np.swapaxes(u, 1, 2) @ u - np.eye(3))) <= 1e-12
    assert np.max(np.abs(rigid(result.times) - ex.keyframes.matrices)) <= 1e-12
    numbers = report(rigid, ex.keyframes, times=result.times)
    assert numbers["R*"] <= 1e-20 and numbers["rotation_distance"] <= 1e-12


@pytest.mark.parametrize("build", [componentwise, polar, matrix_log])
def test_polar_factor_is_scipys(build):
    motion = build(examples.get("fig4").keyframes)
    rigid = rigidify(motion)
    t = np.linspace(*motion.domain, 13)
    expected = np.stack([scipy.linalg.polar(a)[0] for a in motion.linear(t)])
    assert np.max(np.abs(rigid.linear(t) - expected)) <= 1e-12
    # keyframes that are not rigid are not met: only their rotation is kept
    assert report(rigid, examples.get("fig4").keyframes)["keyframe_error"] > 0.1


@pytest.mark.parametrize("d", [2, 3, 4])
def test_derivatives_match_differences(d):
    motion = interpolate(random_keyframes(41, 3) if d == 3 else _general_keyframes(d))
    rigid = rigidify(motion)
    rng = np.random.default_rng(42)
    t = rng.uniform(*motion.domain, 6)
    first, second = rigid.linear(t, 1), rigid.linear(t, 2)
    assert relative_error(first, derivative(rigid.linear, t)) <= 1e-8
    assert relative_error(second, derivative(lambda x: rigid.linear(x, 1), t)) <= 1e-8
    # U' = U Ω with Ω skew
    omega = np.swapaxes(rigid.linear(t), 1, 2) @ first
    assert np.max(np.abs(omega + np.swapaxes(omega, 1, 2))) <= 1e-12 * max(1.0, np.max(np.abs(omega)))
    assert np.array_equal(rigid.translation(t, 2), motion.translation(t, 2))
    m1 = rigid(t, 1)
    assert np.allclose(m1[:, :d, :d], first) and np.all(m1[:, d] == 0)
    assert np.allclose(rigid.rows(t, 2)[..., :d], second)


def _general_keyframes(d, count=4):
    rng = np.random.default_rng(43 + d)
    linear = np.stack([scipy.linalg.expm(0.4 * rng.normal(size=(d, d))) for _ in range(count)])
    return Keyframes(linear=linear, translation=rng.normal(size=(count, d)))


def test_rotation_in_3d_and_angles_in_2d():
    keys = random_keyframes(44, 3, rigid=True)
    rigid = rigidify(polar(keys))
    t = np.linspace(*rigid.domain, 9)
    rotations = rigid.rotation(t)
    assert isinstance(rotations, Rotation) and len(rotations) == 9
    assert np.allclose(rotations.as_matrix(), rigid.linear(t), atol=1e-12)
    single = rigid.rotation(t[3])
    assert single.single and np.allclose(single.as_matrix(), rigid.linear(t[3]), atol=1e-12)
    angles = [0.0, 1.0, 2.5, -2.9]
    flat = rigidify(
        componentwise(Keyframes(linear=[[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles]))
    )
    assert np.allclose(flat.rotation([0.0, 1.0, 2.0, 3.0]), angles, atol=1e-12)
    assert flat.rotation(0.5).shape == ()
    with pytest.raises(ValueError, match="1-D for Rotation"):
        rigid.rotation(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="not in R\\^4"):
        rigidify(interpolate(_general_keyframes(4))).rotation(0.5)


def test_orientation_reversal_raises_where_it_happens():
    motion = AffineSplineMotion.bezier([np.eye(3), np.diag([-1.0, 1.0, 1.0])])  # det A(t) = 1 − 2t
    rigid = rigidify(motion)  # fine to make
    assert np.allclose(rigid.linear([0.0, 0.25]), np.eye(2))
    with pytest.raises(ValueError, match="Cannot rigidify at t = 0.75: det A\\(t\\) = -0.5 <= 0"):
        rigid.linear([0.25, 0.75])
    with pytest.raises(ValueError, match="Cannot rigidify at t = 0.5"):
        rigid(0.5)


def test_rigid_motion_protocol_and_validation():
    base = polar(random_keyframes(45, 2))
    rigid = rigidify(base)
    assert isinstance(rigid, RigidMotion) and rigid.base is base
    assert rigid.domain == base.domain and rigid.dim == 2
    assert np.array_equal(rigid.breakpoints, base.times)
    assert rigid(0.5).shape == (3, 3) and rigid(np.zeros((2, 4))).shape == (2, 4, 3, 3)
    assert repr(rigid).startswith("<RigidMotion (dim=2") and "PolarMotion" in repr(rigid)
    with pytest.raises(AttributeError, match="immutable"):
        rigid._base = None
    with pytest.raises(ValueError, match="to be a motion"):
        rigidify(np.eye(3))
    with pytest.raises(ValueError, match="Expected `nu` to be 0, 1 or 2"):
        rigid.linear(0.5, 3)
    # idempotent
    twice = rigidify(rigid)
    t = np.linspace(*rigid.domain, 7)
    assert np.allclose(twice.linear(t), rigid.linear(t), atol=1e-14)
    assert rigidity(rigid) <= 1e-20
