"""Tests for affmotion.model.keyframes against explicit hand computations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from affmotion import Keyframes, parameterize
from affmotion.model.keyframes import frame_distances


def _cube_corners(d):
    return np.array(list(itertools.product([0.0, 1.0], repeat=d)))


def _rms_steps(keys, points):
    """δ_i = sqrt(mean_p |v_{i+1} + A_{i+1} p - v_i - A_i p|^2), point by point."""
    out = []
    for i in range(len(keys) - 1):
        total = 0.0
        for p in points:
            a = keys.translation[i] + keys.linear[i] @ p
            b = keys.translation[i + 1] + keys.linear[i + 1] @ p
            total += float(np.sum((b - a) ** 2))
        out.append(np.sqrt(total / len(points)))
    return np.array(out)


def _hand_times(steps):
    times = np.concatenate([[0.0], np.cumsum(steps)])
    return times / times[-1] * (len(steps))


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _random_keys(seed, M, d):
    rng = np.random.default_rng(seed)
    return Keyframes(linear=rng.normal(size=(M, d, d)), translation=rng.normal(size=(M, d)))


@pytest.mark.parametrize("M", [2, 3, 10])
def test_uniform_is_arange(M):
    keys = _random_keys(1, M, 2)
    times = parameterize(keys)
    np.testing.assert_array_equal(times, np.arange(M, dtype=float))
    assert times.dtype == np.float64
    np.testing.assert_array_equal(parameterize(keys, "uniform"), np.arange(M))


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_frame_distances_unit_cube(d):
    keys = _random_keys(10 + d, 6, d)
    expected = _rms_steps(keys, _cube_corners(d))
    np.testing.assert_allclose(frame_distances(keys), expected, rtol=1e-12, atol=0)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    M=st.integers(2, 9),
    d=st.sampled_from([2, 3]),
    method=st.sampled_from(["chord", "centripetal"]),
)
def test_chord_and_centripetal_by_hand(seed, M, d, method):
    keys = _random_keys(seed, M, d)
    deltas = _rms_steps(keys, _cube_corners(d))
    steps = deltas if method == "chord" else np.sqrt(deltas)
    expected = _hand_times(steps)
    times = parameterize(keys, method)
    assert times.shape == (M,)
    assert times[0] == 0.0
    np.testing.assert_allclose(times[-1], M - 1, rtol=1e-14)
    np.testing.assert_allclose(times, expected, rtol=1e-12, atol=1e-12 * M)
    assert np.all(np.diff(times) > 0)


def test_chord_docstring_example_by_hand():
    # translations only: every corner moves by the translation step: δ = (5, 0.5)
    keys = Keyframes(linear=np.stack([np.eye(2)] * 3), translation=[[0, 0], [3, 4], [3, 4.5]])
    np.testing.assert_allclose(frame_distances(keys), [5.0, 0.5], rtol=1e-14)
    np.testing.assert_allclose(parameterize(keys, "chord"), [0.0, 2 * 5 / 5.5, 2.0], rtol=1e-14)
    np.testing.assert_allclose(
        parameterize(keys, "centripetal"), [0.0, 2 * np.sqrt(5) / (np.sqrt(5) + np.sqrt(0.5)), 2.0], rtol=1e-14
    )


@pytest.mark.parametrize("method", ["chord", "centripetal"])
def test_custom_points(method):
    rng = np.random.default_rng(20)
    keys = _random_keys(21, 5, 3)
    points = rng.normal(size=(7, 3)) * 3
    deltas = _rms_steps(keys, points)
    np.testing.assert_allclose(frame_distances(keys, points), deltas, rtol=1e-12)
    steps = deltas if method == "chord" else np.sqrt(deltas)
    np.testing.assert_allclose(parameterize(keys, method, points=points), _hand_times(steps), rtol=1e-12, atol=1e-12)
    # and they differ from the unit-cube default
    assert not np.allclose(parameterize(keys, method, points=points), parameterize(keys, method))


def test_single_point_is_origin_path():
    keys = _random_keys(22, 4, 2)
    origin_steps = np.linalg.norm(np.diff(keys.translation, axis=0), axis=1)
    np.testing.assert_allclose(frame_distances(keys, [[0.0, 0.0]]), origin_steps, rtol=1e-12)


def test_rotation_only_counts():
    # constant translation, rotation about the origin by steps θ_i: each unit-square corner p
    # moves by 2 sin(θ/2)|p|, and mean |p|^2 over the corners is 1, so δ_i = 2 sin(θ_i / 2)
    angles = np.array([0.0, 0.3, 1.0, 1.2])
    keys = Keyframes(linear=[_rotation(a) for a in angles], translation=np.tile([[2.0, -1.0]], (4, 1)))
    deltas = frame_distances(keys)
    expected = 2 * np.sin(np.diff(angles) / 2)
    np.testing.assert_allclose(deltas, expected, rtol=1e-12)
    assert np.all(deltas > 0.1)
    np.testing.assert_allclose(deltas, _rms_steps(keys, _cube_corners(2)), rtol=1e-12)
    times = parameterize(keys, "chord")
    np.testing.assert_allclose(times, _hand_times(expected), rtol=1e-12)
    assert not np.allclose(times, np.arange(4))


def test_stretch_only_counts():
    scales = [1.0, 2.0, 2.5]
    keys = Keyframes(linear=[s * np.eye(3) for s in scales])
    deltas = frame_distances(keys)
    assert np.all(deltas > 0)
    np.testing.assert_allclose(deltas, _rms_steps(keys, _cube_corners(3)), rtol=1e-12)


@pytest.mark.parametrize("method", ["chord", "centripetal"])
def test_coincident_keyframes_raise(method):
    keys = Keyframes(linear=np.stack([np.eye(2)] * 3), translation=[[0, 0], [1, 0], [1, 0]])
    with pytest.raises(ValueError, match="Keyframes 1 and 2 coincide"):
        parameterize(keys, method)
    # uniform does not care
    np.testing.assert_array_equal(parameterize(keys, "uniform"), [0, 1, 2])


def test_all_coincident_raise():
    keys = Keyframes(linear=np.stack([np.eye(2)] * 3))
    with pytest.raises(ValueError, match="coincide"):
        parameterize(keys, "chord")


def test_coincident_on_points_only():
    # the keyframes differ, but not on the single chosen point (the origin)
    keys = Keyframes(linear=[np.eye(2), 2 * np.eye(2)])
    with pytest.raises(ValueError, match="Keyframes 0 and 1 coincide"):
        parameterize(keys, "chord", points=[[0.0, 0.0]])
    np.testing.assert_array_equal(parameterize(keys, "chord"), [0.0, 1.0])


@pytest.mark.parametrize("method", ["foo", "Chord", "", None, 3])
def test_unknown_method(method):
    keys = _random_keys(30, 3, 2)
    with pytest.raises(ValueError, match="`method` to be one of"):
        parameterize(keys, method)


def test_points_validation():
    keys = _random_keys(31, 3, 2)
    with pytest.raises(ValueError, match="`points`"):
        frame_distances(keys, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="`points`"):
        frame_distances(keys, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="`points`"):
        frame_distances(keys, [[np.nan, 0.0]])


# --- Keyframes.resolved: the times travel with the keyframes -------------------------------


def resolve_times(keys, times):
    return keys.resolved(times).times


def test_resolved_keeps_the_same_object_when_times_are_set():
    keys = _random_keys(45, 4, 2).with_times([0.0, 0.5, 3.0, 3.5])
    assert keys.resolved() is keys
    assert keys.resolved().times.flags.writeable is False


def test_resolve_none_uses_keyframe_times():
    keys = _random_keys(40, 4, 2).with_times([0.0, 0.5, 3.0, 3.5])
    np.testing.assert_array_equal(resolve_times(keys, None), [0.0, 0.5, 3.0, 3.5])


def test_resolve_none_without_times_is_uniform():
    keys = _random_keys(41, 4, 2)
    np.testing.assert_array_equal(resolve_times(keys, None), np.arange(4.0))


@pytest.mark.parametrize("method", ["uniform", "chord", "centripetal"])
def test_resolve_string_is_method(method):
    # a method name overrides the keyframes' own times
    keys = _random_keys(42, 5, 3).with_times([0, 10, 20, 30, 40])
    np.testing.assert_array_equal(resolve_times(keys, method), parameterize(keys, method))


def test_resolve_bad_string():
    keys = _random_keys(43, 3, 2)
    with pytest.raises(ValueError, match="`times` to be an array or one of 'uniform', 'chord', 'centripetal'"):
        resolve_times(keys, "arc")


def test_resolve_array():
    keys = _random_keys(44, 3, 2).with_times([0, 1, 2])
    out = resolve_times(keys, [1, 2, 7])
    np.testing.assert_array_equal(out, [1.0, 2.0, 7.0])
    assert out.dtype == np.float64
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        resolve_times(keys, [0, 2, 2])
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        resolve_times(keys, [0, 2, 1])
    with pytest.raises(ValueError, match=r"`times` to have shape \(3,\)"):
        resolve_times(keys, [0, 1])
    with pytest.raises(ValueError, match="`times` contains NaN"):
        resolve_times(keys, [0, np.nan, 1])
