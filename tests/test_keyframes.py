"""Tests for affmotion.model.keyframes: construction, properties, immutability, validation."""

from __future__ import annotations

import numpy as np
import pytest

from affmotion import Keyframes
from affmotion.model.keyframes import homogeneous


def _random_parts(rng, M, d):
    linear = rng.normal(size=(M, d, d))
    translation = rng.normal(size=(M, d))
    return linear, translation


def _by_hand_matrices(linear, translation):
    """Homogeneous matrices built entry by entry, independent of `homogeneous`."""
    M, d, _ = linear.shape
    out = []
    for i in range(M):
        m = np.zeros((d + 1, d + 1))
        for r in range(d):
            for c in range(d):
                m[r, c] = linear[i, r, c]
            m[r, d] = translation[i, r]
        m[d, d] = 1.0
        out.append(m)
    return np.array(out)


# --- construction and properties ---------------------------------------------------


@pytest.mark.parametrize("d", [2, 3, 4])
@pytest.mark.parametrize("M", [2, 3, 7])
def test_from_linear_and_translation(d, M):
    rng = np.random.default_rng(100 + 10 * d + M)
    linear, translation = _random_parts(rng, M, d)
    keys = Keyframes(linear=linear, translation=translation)
    assert len(keys) == M
    assert keys.dim == d
    assert keys.times is None
    np.testing.assert_array_equal(keys.linear, linear)
    np.testing.assert_array_equal(keys.translation, translation)
    assert keys.matrices.shape == (M, d + 1, d + 1)
    np.testing.assert_array_equal(keys.matrices, _by_hand_matrices(linear, translation))
    coeffs = keys.coefficients
    assert coeffs.shape == (M, d, d + 1)
    np.testing.assert_array_equal(coeffs[:, :, :d], linear)
    np.testing.assert_array_equal(coeffs[:, :, d], translation)
    # the coefficient rows are the top d rows of the homogeneous matrices
    np.testing.assert_array_equal(coeffs, keys.matrices[:, :d, :])


@pytest.mark.parametrize("d", [2, 3, 4])
def test_from_matrices(d):
    rng = np.random.default_rng(200 + d)
    M = 5
    linear, translation = _random_parts(rng, M, d)
    mats = _by_hand_matrices(linear, translation)
    times = np.sort(rng.uniform(-3, 3, size=M))
    keys = Keyframes(mats, times=times)
    assert len(keys) == M and keys.dim == d
    np.testing.assert_array_equal(keys.matrices, mats)
    np.testing.assert_array_equal(keys.linear, linear)
    np.testing.assert_array_equal(keys.translation, translation)
    np.testing.assert_array_equal(keys.times, times)
    assert keys.times.dtype == np.float64
    # both constructors give equal objects
    assert keys == Keyframes(linear=linear, translation=translation, times=times)
    assert keys != Keyframes(linear=linear, translation=translation)


def test_matrices_from_nested_lists():
    keys = Keyframes([[[1, 0, 2], [0, 1, 3], [0, 0, 1]], [[0, -1, 0], [1, 0, 0], [0, 0, 1]]])
    np.testing.assert_array_equal(keys.translation, [[2, 3], [0, 0]])
    np.testing.assert_array_equal(keys.linear[1], [[0, -1], [1, 0]])
    assert keys.linear.dtype == np.float64


@pytest.mark.parametrize("d", [2, 3, 4])
def test_linear_alone_means_zero_translation(d):
    rng = np.random.default_rng(300 + d)
    linear = rng.normal(size=(3, d, d))
    keys = Keyframes(linear=linear)
    np.testing.assert_array_equal(keys.translation, np.zeros((3, d)))
    np.testing.assert_array_equal(keys.matrices[:, :d, d], np.zeros((3, d)))


def test_homogeneous_helper_batches():
    rng = np.random.default_rng(4)
    linear, translation = _random_parts(rng, 6, 3)
    np.testing.assert_array_equal(homogeneous(linear, translation), _by_hand_matrices(linear, translation))


def test_repr_mentions_count_and_dim():
    keys = Keyframes(linear=np.stack([np.eye(2)] * 3), times=[0, 1, 5])
    text = repr(keys)
    assert "count=3" in text and "dim=2" in text and "5" in text


def test_unhashable():
    keys = Keyframes(linear=np.stack([np.eye(2)] * 2))
    with pytest.raises(TypeError):
        hash(keys)


# --- immutability --------------------------------------------------------------------


def test_arrays_are_read_only():
    rng = np.random.default_rng(5)
    linear, translation = _random_parts(rng, 4, 3)
    keys = Keyframes(linear=linear, translation=translation, times=[0, 1, 2, 4])
    for array in (keys.linear, keys.translation, keys.times):
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = 42.0


def test_derived_arrays_are_fresh():
    rng = np.random.default_rng(6)
    linear, translation = _random_parts(rng, 3, 2)
    keys = Keyframes(linear=linear, translation=translation)
    mats = keys.matrices
    mats[...] = 0.0
    coeffs = keys.coefficients
    coeffs[...] = 0.0
    np.testing.assert_array_equal(keys.matrices, _by_hand_matrices(linear, translation))
    np.testing.assert_array_equal(keys.coefficients[:, :, :2], linear)


def test_linear_input_is_copied():
    rng = np.random.default_rng(7)
    linear, translation = _random_parts(rng, 4, 3)
    times = np.array([0.0, 1.0, 2.5, 3.0])
    saved = linear.copy(), translation.copy(), times.copy()
    keys = Keyframes(linear=linear, translation=translation, times=times)
    linear[...] = -1.0
    translation[...] = -1.0
    times[...] = -1.0
    np.testing.assert_array_equal(keys.linear, saved[0])
    np.testing.assert_array_equal(keys.translation, saved[1])
    np.testing.assert_array_equal(keys.times, saved[2])
    # the user's arrays stay writeable: the keyframes did not freeze them
    assert linear.flags.writeable and translation.flags.writeable and times.flags.writeable


def test_matrices_input_is_copied():
    rng = np.random.default_rng(8)
    linear, translation = _random_parts(rng, 3, 2)
    mats = _by_hand_matrices(linear, translation)
    saved = mats.copy()
    keys = Keyframes(mats)
    mats[:, :2, :] = 99.0
    np.testing.assert_array_equal(keys.matrices, saved)
    assert mats.flags.writeable


def test_with_times_returns_new_object():
    rng = np.random.default_rng(9)
    linear, translation = _random_parts(rng, 3, 2)
    keys = Keyframes(linear=linear, translation=translation, times=[0, 1, 2])
    other = keys.with_times([0.0, 0.5, 4.0])
    assert other is not keys
    np.testing.assert_array_equal(other.times, [0.0, 0.5, 4.0])
    np.testing.assert_array_equal(keys.times, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(other.linear, keys.linear)
    np.testing.assert_array_equal(other.translation, keys.translation)
    cleared = keys.with_times(None)
    assert cleared.times is None
    np.testing.assert_array_equal(keys.times, [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="`times`"):
        keys.with_times([0, 2, 1])


# --- validation ----------------------------------------------------------------------


def _good(M=3, d=2):
    rng = np.random.default_rng(10)
    return _random_parts(rng, M, d)


@pytest.mark.parametrize(
    "matrices",
    [
        np.zeros((3, 3)),  # ndim 2
        np.zeros((2, 3, 3, 1)),  # ndim 4
        np.zeros(3),
    ],
)
def test_matrices_wrong_ndim(matrices):
    with pytest.raises(ValueError, match="`matrices`"):
        Keyframes(matrices)


def test_matrices_not_square():
    mats = np.zeros((3, 2, 3))
    with pytest.raises(ValueError, match=r"`matrices` to have shape \(M, d\+1, d\+1\)"):
        Keyframes(mats)


def test_matrices_too_small():
    with pytest.raises(ValueError, match="`matrices`"):
        Keyframes(np.ones((3, 1, 1)))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_matrices_not_finite(bad):
    mats = _by_hand_matrices(*_good())
    mats[1, 0, 1] = bad
    with pytest.raises(ValueError, match="`matrices` contains NaN or infinite"):
        Keyframes(mats)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_linear_and_translation_not_finite(bad):
    linear, translation = _good()
    lin = linear.copy()
    lin[0, 0, 0] = bad
    with pytest.raises(ValueError, match="`linear` contains NaN or infinite"):
        Keyframes(linear=lin, translation=translation)
    trans = translation.copy()
    trans[2, 1] = bad
    with pytest.raises(ValueError, match="`translation` contains NaN or infinite"):
        Keyframes(linear=linear, translation=trans)


def test_non_numeric():
    with pytest.raises(ValueError, match=r"Expected `linear\[0\]\[0\]\[0\]` to be a real number, got 'a' \(a string\)"):
        Keyframes(linear=[[["a", "b"], ["c", "d"]]] * 2)


@pytest.mark.parametrize("row, col", [(2, 0), (2, 1), (2, 2)])
def test_matrices_not_affine(row, col):
    mats = _by_hand_matrices(*_good())
    mats[1, row, col] += 0.5
    with pytest.raises(ValueError, match=r"`matrices\[1\]` is not affine"):
        Keyframes(mats)


def test_single_keyframe():
    linear, translation = _good(M=1)
    with pytest.raises(ValueError, match="at least 2 keyframes, got 1"):
        Keyframes(linear=linear, translation=translation)
    with pytest.raises(ValueError, match="at least 2 keyframes, got 1"):
        Keyframes(_by_hand_matrices(linear, translation))


def test_linear_wrong_shapes():
    with pytest.raises(ValueError, match=r"`linear` to have shape \(M, d, d\)"):
        Keyframes(linear=np.zeros((3, 2, 3)))
    with pytest.raises(ValueError, match="`linear`"):
        Keyframes(linear=np.zeros((3, 2)))


def test_translation_wrong_shape():
    linear, translation = _good()
    with pytest.raises(ValueError, match="`translation`"):
        Keyframes(linear=linear, translation=translation[:2])
    with pytest.raises(ValueError, match="`translation`"):
        Keyframes(linear=linear, translation=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="`translation`"):
        Keyframes(linear=linear, translation=np.zeros(3))


@pytest.mark.parametrize(
    "times",
    [
        [0.0, 2.0, 1.0],  # decreasing
        [0.0, 1.0, 1.0],  # repeated
        [3.0, 2.0, 1.0],
        [0.0, 0.0, 0.0],
    ],
)
def test_times_not_increasing(times):
    linear, translation = _good()
    with pytest.raises(ValueError, match="`times` to be strictly increasing"):
        Keyframes(linear=linear, translation=translation, times=times)


@pytest.mark.parametrize("times", [[0.0, 1.0], [0.0, 1.0, 2.0, 3.0], [[0.0, 1.0, 2.0]]])
def test_times_wrong_length(times):
    linear, translation = _good()
    with pytest.raises(ValueError, match=r"`times` to have shape \(3,\)"):
        Keyframes(linear=linear, translation=translation, times=times)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_times_not_finite(bad):
    linear, translation = _good()
    with pytest.raises(ValueError, match="`times` contains NaN"):
        Keyframes(linear=linear, translation=translation, times=[0.0, bad, 2.0])


def test_both_matrices_and_linear():
    linear, translation = _good()
    mats = _by_hand_matrices(linear, translation)
    with pytest.raises(ValueError, match="either `matrices` or `linear`"):
        Keyframes(mats, linear=linear)
    with pytest.raises(ValueError, match="either `matrices` or `linear`"):
        Keyframes(mats, translation=translation)


def test_neither_given():
    with pytest.raises(ValueError, match="`matrices`.*`linear`"):
        Keyframes()
    with pytest.raises(ValueError, match="`matrices`.*`linear`"):
        Keyframes(translation=np.zeros((3, 2)))


# --- times that travel with the keyframes; sequence behaviour ------------------------------


def test_times_by_method_name_and_resolved():
    from affmotion import parameterize

    rng = np.random.default_rng(7)
    keys = Keyframes(linear=np.eye(2) + 0.2 * rng.normal(size=(5, 2, 2)), translation=rng.normal(size=(5, 2)))
    assert keys.times is None
    np.testing.assert_array_equal(keys.with_times("centripetal").times, parameterize(keys, "centripetal"))
    np.testing.assert_array_equal(Keyframes(keys.matrices, times="chord").times, parameterize(keys, "chord"))
    np.testing.assert_array_equal(keys.resolved().times, np.arange(5.0))
    timed = keys.with_times([0, 1, 3, 4, 9])
    assert timed.resolved() is timed
    np.testing.assert_array_equal(timed.resolved("uniform").times, np.arange(5.0))
    with pytest.raises(ValueError, match="one of 'uniform', 'chord', 'centripetal', got 'arc'"):
        keys.with_times("arc")


def test_indexing_and_slicing_keep_times():
    keys = Keyframes(linear=[np.eye(2) * (1 + k) for k in range(5)], translation=np.arange(10.0).reshape(5, 2))
    keys = keys.with_times([0.0, 1.0, 3.0, 4.0, 9.0])
    np.testing.assert_array_equal(keys[2], keys.matrices[2])
    np.testing.assert_array_equal(keys[-1], keys.matrices[4])
    part = keys[1:4]
    assert isinstance(part, Keyframes) and len(part) == 3
    np.testing.assert_array_equal(part.times, [1.0, 3.0, 4.0])
    np.testing.assert_array_equal(part.matrices, keys.matrices[1:4])
    np.testing.assert_array_equal(keys[[0, 2, 4]].times, [0.0, 3.0, 9.0])
    np.testing.assert_array_equal(keys[::2].linear, keys.linear[::2])
    assert [m.shape for m in keys] == [(3, 3)] * 5
    with pytest.raises(ValueError, match="at least 2 keyframes in increasing order"):
        keys[3:4]
    with pytest.raises(ValueError, match="increasing order"):
        keys[::-1]
    with pytest.raises(AttributeError, match="immutable"):
        keys._times = None


def test_scipy_rotations_as_linear_parts():
    from scipy.spatial.transform import Rotation

    rotations = Rotation.from_rotvec([[0, 0, 0], [0.3, 0, 0], [0, 0.5, 0.1]])
    keys = Keyframes(linear=rotations, translation=np.zeros((3, 3)))
    np.testing.assert_allclose(keys.linear, rotations.as_matrix(), rtol=0, atol=0)
    with pytest.raises(ValueError, match="single Rotation"):
        Keyframes(linear=Rotation.identity())


def test_the_pipeline_resolves_times_once(monkeypatch):
    import affmotion.model.keyframes as module
    from affmotion import examples, minimize_distortion

    calls = []
    original = module.parameterize

    def counting(*args, **kwargs):
        calls.append(args[1] if len(args) > 1 else kwargs.get("method"))
        return original(*args, **kwargs)

    monkeypatch.setattr(module, "parameterize", counting)
    ex = examples.get("fig5")
    result = minimize_distortion(ex.keyframes, ex.objective, **{**ex.options, "times": "centripetal"})
    assert calls == ["centripetal"]
    np.testing.assert_array_equal(result.times, result.keyframes.times)
