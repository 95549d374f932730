"""Tests for affmotion.model.auxiliary.insert_keyframes (paper Section 4.1).

Oracle: numpy.polyfit per matrix entry through the (up to) four neighbouring
keyframes, and scipy.linalg.polar for the rigid case.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from affmotion import Keyframes
from affmotion.model.auxiliary import insert_keyframes


def random_keys(rng, count, dim, rigid=False, times=True):
    linear = []
    for _ in range(count):
        u, _, vt = np.linalg.svd(rng.standard_normal((dim, dim)))
        rotation = u @ vt
        if np.linalg.det(rotation) < 0:
            rotation[:, 0] *= -1
        linear.append(rotation if rigid else rotation @ np.diag(rng.uniform(0.7, 1.4, size=dim)))
    t = np.cumsum(rng.uniform(0.5, 1.5, size=count)) if times else None
    return Keyframes(linear=linear, translation=rng.standard_normal((count, dim)), times=t)


def neighbours(i, count):
    """Indices of the four keyframes around interval i, shifted to stay inside."""
    first = min(max(i - 1, 0), max(count - 4, 0))
    return np.arange(first, min(first + 4, count))


def polyfit_value(times, data, s):
    """Each entry's interpolating polynomial through (times, data) at s, by polyfit."""
    flat = data.reshape(len(times), -1)
    degree = len(times) - 1
    out = np.empty((len(s), flat.shape[1]))
    centre = times.mean()
    for k in range(flat.shape[1]):
        coefficients = np.polyfit(times - centre, flat[:, k], degree)
        out[:, k] = np.polyval(coefficients, np.asarray(s) - centre)
    return out.reshape((len(s),) + data.shape[1:])


def test_counts_and_even_spacing():
    rng = np.random.default_rng(1)
    keys = random_keys(rng, 5, 2)
    counts = [0, 2, 1, 3]
    dense = insert_keyframes(keys, counts)
    assert isinstance(dense, Keyframes)
    assert len(dense) == 5 + 6
    t = keys.times
    expected_times = [t[0]]
    for i, c in enumerate(counts):
        expected_times += [t[i] + (t[i + 1] - t[i]) * j / (c + 1) for j in range(1, c + 2)]
    assert np.allclose(dense.times, expected_times, rtol=0, atol=1e-14)
    for i, c in enumerate(counts):
        inside = (dense.times > t[i]) & (dense.times < t[i + 1])
        assert inside.sum() == c
        steps = np.diff(dense.times[(dense.times >= t[i]) & (dense.times <= t[i + 1])])
        assert np.allclose(steps, (t[i + 1] - t[i]) / (c + 1), rtol=1e-13)
    # The given keyframes are kept exactly, at their own times.
    where = np.searchsorted(dense.times, t)
    assert np.array_equal(dense.times[where], t)
    assert np.array_equal(dense.linear[where], keys.linear)
    assert np.array_equal(dense.translation[where], keys.translation)


def test_single_count_for_all_intervals_and_default_times():
    rng = np.random.default_rng(2)
    keys = random_keys(rng, 4, 3, times=False)
    dense = insert_keyframes(keys, 2)
    assert len(dense) == 4 + 3 * 2
    assert np.allclose(dense.times, np.arange(10) / 3.0, rtol=0, atol=1e-14)  # uniform t_i = i
    explicit = insert_keyframes(keys, 2, times=[0.0, 1.0, 3.0, 4.0])
    assert np.allclose(explicit.times[3:7], [1.0, 5 / 3, 7 / 3, 3.0])
    assert insert_keyframes(keys, 0) == keys.with_times(np.arange(4.0))


@pytest.mark.parametrize("count", [2, 3, 4, 5, 7])
@pytest.mark.parametrize("dim", [2, 3])
def test_general_case_is_the_cubic_through_four_neighbours(count, dim):
    rng = np.random.default_rng(10 * count + dim)
    keys = random_keys(rng, count, dim)
    per = rng.integers(1, 4, size=count - 1)
    dense = insert_keyframes(keys, per)
    t = keys.times
    data = keys.coefficients
    for i in range(count - 1):
        local = neighbours(i, count)
        assert local.size == min(4, count)
        assert local[0] <= max(i - 1, 0) and local[-1] >= min(i + 1, count - 1)
        mask = (dense.times > t[i]) & (dense.times < t[i + 1])
        s = dense.times[mask]
        assert s.size == per[i]
        expected = polyfit_value(t[local], data[local], s)
        got = np.concatenate([dense.linear[mask], dense.translation[mask][:, :, None]], axis=2)
        assert np.allclose(got, expected, rtol=1e-10, atol=1e-10), (i, np.max(np.abs(got - expected)))


def test_polynomial_motion_is_reproduced():
    # Keyframes sampled from a cubic are continued by that very cubic.
    t = np.array([0.0, 0.7, 1.5, 2.0, 3.1, 4.0])
    base = np.random.default_rng(3).standard_normal((4, 2, 3))
    entries = sum(base[k] * t[:, None, None] ** k for k in range(4))
    entries[:, :, :2] += 3 * np.eye(2)
    keys = Keyframes(linear=entries[:, :, :2], translation=entries[:, :, 2], times=t)
    dense = insert_keyframes(keys, 3)
    s = dense.times
    exact = sum(base[k] * s[:, None, None] ** k for k in range(4))
    exact[:, :, :2] += 3 * np.eye(2)
    assert np.allclose(dense.linear, exact[:, :, :2], atol=1e-11)
    assert np.allclose(dense.translation, exact[:, :, 2], atol=1e-11)


@given(seed=st.integers(0, 2**32 - 1), count=st.integers(2, 7), dim=st.sampled_from([2, 3]))
@settings(max_examples=15, deadline=None)
def test_rigid_gives_rotations(seed, count, dim):
    rng = np.random.default_rng(seed)
    # Close rotations, so that the cubic stays far from singular.
    steps = Rotation_steps(rng, count, dim)
    keys = Keyframes(linear=steps, translation=rng.standard_normal((count, dim)), times=np.arange(float(count)))
    general = insert_keyframes(keys, 2)
    dense = insert_keyframes(keys, 2, rigid=True)
    assert np.array_equal(dense.times, general.times)
    eye = np.eye(dim)
    for A in dense.linear:
        assert np.max(np.abs(A.T @ A - eye)) <= 1e-12
        assert abs(np.linalg.det(A) - 1.0) <= 1e-12
    # The rotation is the orthogonal polar factor of the general keyframe; translations unchanged.
    for A, G in zip(dense.linear, general.linear):
        u, _ = scipy.linalg.polar(G)
        assert np.allclose(A, u, atol=1e-12)
    assert np.allclose(dense.translation, general.translation, atol=1e-14)
    where = np.searchsorted(dense.times, keys.times)
    assert np.array_equal(dense.linear[where], keys.linear)


def Rotation_steps(rng, count, dim):
    """Rotations about a slowly turning frame, consecutive ones less than 0.8 rad apart."""
    out = []
    for k in range(count):
        if dim == 2:
            a = 0.6 * k + 0.1 * rng.standard_normal()
            out.append(np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]))
        else:
            from scipy.spatial.transform import Rotation

            out.append(Rotation.from_rotvec([0.5 * k, 0.2 * k, 0.1 * rng.standard_normal()]).as_matrix())
    return out


def test_rigid_docstring_example():
    keys = Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]]])
    dense = insert_keyframes(keys, 1, rigid=True)
    c = np.cos(np.pi / 4)
    assert np.allclose(dense.linear[1], [[c, -c], [c, c]], atol=1e-15)


def test_mirrored_or_singular_raises():
    # The linear midpoint of I and diag(-3, 1) is diag(-1, 1): mirrored.
    mirrored = Keyframes(linear=[np.eye(2), np.diag([-3.0, 1.0])])
    with pytest.raises(ValueError, match="singular or mirrored"):
        insert_keyframes(mirrored, 1, rigid=True)
    insert_keyframes(mirrored, 1)  # fine without rigid
    # I and a half turn: the midpoint of I and -I is 0.
    singular = Keyframes(linear=[np.eye(2), -np.eye(2)])
    with pytest.raises(ValueError, match="singular or mirrored"):
        insert_keyframes(singular, 1, rigid=True)
    # In 3D, a cubic through four keyframes passing through a reflection.
    reflect = Keyframes(linear=[np.eye(3), np.diag([1.0, 1.0, -1.0]), np.diag([1.0, 1.0, -3.0])])
    with pytest.raises(ValueError, match="singular or mirrored"):
        insert_keyframes(reflect, [0, 1], rigid=True)


@pytest.mark.parametrize("counts", [-1, [1, -1, 0], [1.5, 1, 1], 0.5])
def test_bad_counts_raise(counts):
    keys = Keyframes(linear=[np.eye(2)] * 4)
    with pytest.raises(ValueError, match="counts"):
        insert_keyframes(keys, counts)


def test_counts_of_the_wrong_length_are_named():
    from affmotion.model.auxiliary import insert_keyframes

    keys = Keyframes(linear=[np.eye(2)] * 4)
    with pytest.raises(ValueError, match=r"`counts` to be one integer or one per interval \(3\), got shape \(2,\)"):
        insert_keyframes(keys, [1, 2])
