"""Keyframe and motion files: round trips, every error path, atomic writes."""

import json

import numpy as np
import pytest

from affmotion import AffineSplineMotion, Keyframes, interpolate
from affmotion.io import (
    FileFormatError,
    Scene,
    frame_times,
    load_keyframes,
    load_motion,
    load_motion_info,
    load_scene,
    samples_to_text,
    save_keyframes,
    save_motion,
    write_atomic,
)


def random_keys(rng, count=5, d=2, times=True):
    linear = rng.normal(size=(count, d, d)) + 2 * np.eye(d)
    translation = rng.normal(size=(count, d))
    t = np.cumsum(rng.uniform(0.5, 1.5, count)) if times else None
    return Keyframes(linear=linear, translation=translation, times=t)


@pytest.mark.parametrize("suffix", [".json", ".npy", ".npz"])
@pytest.mark.parametrize("d", [2, 3])
def test_keyframes_round_trip_exactly(tmp_path, suffix, d):
    keys = random_keys(np.random.default_rng(d), d=d, times=suffix != ".npy")
    path = save_keyframes(keys, tmp_path / f"keys{suffix}")
    back = load_keyframes(path)
    assert np.array_equal(back.linear, keys.linear)
    assert np.array_equal(back.translation, keys.translation)
    if suffix == ".npy":
        assert back.times is None
    else:
        assert np.array_equal(back.times, keys.times)


def test_scene_extras_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    keys = random_keys(rng, d=3)
    scene = Scene(
        keys,
        test_vectors=rng.normal(size=(4, 3)),
        weights=rng.uniform(size=(4, 4)),
        test_points=rng.normal(size=(2, 3)),
        masses=np.array([1.0, 2.5]),
    )
    back = load_scene(save_keyframes(scene, tmp_path / "scene.json"))
    for name in ("test_vectors", "weights", "test_points", "masses"):
        assert np.array_equal(getattr(back, name), getattr(scene, name))


def test_documented_example_reads(tmp_path):
    text = """{
      "format": "affmotion-keyframes", "version": 1, "dimension": 2,
      "keyframes": [
        {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "time": 0.0},
        {"linear": [[0, -1], [1, 0]], "translation": [3, 1], "time": 1.0}
      ],
      "test_vectors": [[1, 0], [0, 1]],
      "weights": [[1, 1], [1, 1]]
    }"""
    path = tmp_path / "k.json"
    path.write_text(text)
    keys = load_keyframes(path)
    assert np.array_equal(keys.matrices[1], [[0, -1, 3], [1, 0, 1], [0, 0, 1]])
    assert np.array_equal(keys.times, [0.0, 1.0])


def test_motion_round_trips_exactly(tmp_path):
    rng = np.random.default_rng(2)
    motion = interpolate(random_keys(rng, count=6, d=3)).insert_knots(rng.uniform(1, 5, 4)).elevate_degree()
    path = save_motion(motion, tmp_path / "m.json", info={"value": 1.25, "keyframe_times": [0.0, 1.0]})
    back = load_motion(path)
    assert back.degree == motion.degree
    assert np.array_equal(back.knots, motion.knots)
    assert np.array_equal(back.coefficients, motion.coefficients)  # bit for bit
    info = load_motion_info(path)
    assert info["value"] == 1.25 and info["keyframe_times"] == [0.0, 1.0] and "affmotion" in info


def _write(tmp_path, data, name="bad.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


GOOD = {
    "format": "affmotion-keyframes",
    "version": 1,
    "dimension": 2,
    "keyframes": [
        {"linear": [[1, 0], [0, 1]], "translation": [0, 0]},
        {"linear": [[2, 0], [0, 1]], "translation": [1, 0]},
    ],
}


def _with(**changes):
    data = json.loads(json.dumps(GOOD))
    data.update(changes)
    return data


@pytest.mark.parametrize(
    "data, match",
    [
        ("{not json", r"bad\.json: not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        (_with(version=2), r"version: expected 1, got 2"),
        ({k: v for k, v in GOOD.items() if k != "version"}, r"version: missing"),
        (_with(format="something"), r"format: expected 'affmotion-keyframes'"),
        (_with(dimension="two"), r"dimension: expected a positive integer"),
        (_with(keyframes=GOOD["keyframes"][:1]), r"keyframes: expected at least 2 keyframes, got 1"),
        (_with(keyframes="none"), r"keyframes: missing or not a list"),
        (_with(keyframes=[{"linear": [[1, 0], [0, 1]]}, {"foo": 1}]), r'keyframes\[1\]: expected "matrix" or "linear"'),
        (
            _with(keyframes=[{"linear": [[1, 0, 0], [0, 1, 0]]}, GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.linear: expected shape \(2, 2\), got \(2, 3\)",
        ),
        (
            _with(keyframes=[{"linear": [[1, 0], [0, "x"]]}, GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.linear: expected numbers",
        ),
        (
            '{"format": "affmotion-keyframes", "version": 1, "dimension": 2, "keyframes": '
            '[{"linear": [[NaN, 0], [0, 1]]}, {"linear": [[1, 0], [0, 1]]}]}',
            r"keyframes\[0\]\.linear: contains NaN",
        ),
        (
            _with(keyframes=[{"matrix": [[1, 0, 0], [0, 1, 0], [1, 0, 1]]}, GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.matrix: last row must be",
        ),
        (
            _with(keyframes=[dict(GOOD["keyframes"][0], time=0.0), GOOD["keyframes"][1]]),
            r"a time for every keyframe or for none",
        ),
        (
            _with(keyframes=[dict(GOOD["keyframes"][0], time=1.0), dict(GOOD["keyframes"][1], time=1.0)]),
            r"keyframes: Expected `times` to be strictly increasing",
        ),
        (
            _with(keyframes=[dict(GOOD["keyframes"][0], time="soon"), GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.time: expected a finite number",
        ),
        (_with(test_vectors=[[1, 0, 0]]), r"test_vectors: expected shape \(…, 2\)"),
        (_with(weights=[[1, -1], [1, 1]]), r"weights: expected non-negative"),
        (_with(masses=[1, 2]), r'masses: given without "test_points"'),
        (_with(test_points=[[0, 0]], masses=[1, 2]), r"masses: expected shape \(1,\)"),
    ],
)
def test_malformed_keyframe_files_name_file_and_field(tmp_path, data, match):
    with pytest.raises(FileFormatError, match=match):
        load_scene(_write(tmp_path, data))


def test_missing_file_and_unknown_suffix(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        load_scene(tmp_path / "absent.json")
    with pytest.raises(FileFormatError, match=r"unknown keyframe file type '\.txt'"):
        load_scene(_write(tmp_path, "x", "keys.txt"))


def test_numpy_errors(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((3, 3)))
    with pytest.raises(FileFormatError, match=r"flat\.npy: matrices: expected shape \(M, d\+1, d\+1\)"):
        load_scene(tmp_path / "flat.npy")
    np.savez(tmp_path / "other.npz", frames=np.zeros((2, 3, 3)))
    with pytest.raises(FileFormatError, match="matrices: missing; the archive holds frames"):
        load_scene(tmp_path / "other.npz")
    mats = np.tile(np.eye(3), (2, 1, 1))
    mats[0, 2, 0] = 1.0
    np.save(tmp_path / "notaffine.npy", mats)
    with pytest.raises(FileFormatError, match="not affine"):
        load_scene(tmp_path / "notaffine.npy")
    (tmp_path / "junk.npy").write_bytes(b"not numpy")
    with pytest.raises(FileFormatError, match="not a NumPy file"):
        load_scene(tmp_path / "junk.npy")


def test_malformed_motion_files(tmp_path):
    good = json.loads(open(save_motion(AffineSplineMotion.bezier([np.eye(3), np.eye(3)]), tmp_path / "m.json")).read())
    cases = [
        (dict(good, version=7), "version: expected 1, got 7"),
        (dict(good, degree=0), "degree: expected a positive integer"),
        (dict(good, coefficients=[[[1, 0, 0]]]), r"coefficients: expected shape \(…, 2, 3\)"),
        (dict(good, knots=[0, 0, 1]), r"knots/coefficients: Expected `knots` to have"),
        (dict(good, format="affmotion-keyframes"), "format: expected 'affmotion-motion'"),
    ]
    for data, match in cases:
        with pytest.raises(FileFormatError, match=match):
            load_motion(_write(tmp_path, data, "mm.json"))


def test_atomic_write_never_replaces_an_input(tmp_path):
    source = tmp_path / "keys.json"
    source.write_text("precious")
    with pytest.raises(ValueError, match="it is an input file"):
        write_atomic(tmp_path / "." / "keys.json", "new", inputs=[source])
    assert source.read_text() == "precious"


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    target.write_text("old")
    import affmotion.io as io_module

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(io_module.os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        write_atomic(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_frame_times_and_text():
    assert np.allclose(frame_times((0.0, 1.0), fps=4)[1], [0, 0.25, 0.5, 0.75, 1.0])
    # The end is always the last sample: a shorter last frame where (b - a) * fps is not whole.
    frames, times = frame_times((0.0, 1.1), fps=4)
    assert np.allclose(times, [0, 0.25, 0.5, 0.75, 1.0, 1.1]) and times[-1] == 1.1
    assert np.allclose(frames, [0, 1, 2, 3, 4, 4.4])
    frames, times = frame_times((1.0, 2.0), count=3)
    assert np.allclose(times, [1.0, 1.5, 2.0]) and np.array_equal(frames, [0, 1, 2])
    assert frame_times((0.0, 1.0), count=3.0)[1].size == 3
    for bad in (
        dict(fps=0),
        dict(fps=True),
        dict(fps=np.inf),
        dict(count=1),
        dict(count=2.5),
        dict(),
        dict(fps=2, count=3),
    ):
        with pytest.raises(ValueError):
            frame_times((0.0, 1.0), **bad)
    with pytest.raises(ValueError, match="`domain`"):
        frame_times((1.0, 0.0), fps=2)
    motion = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])
    t = np.array([0.0, 0.5])
    csv_text = samples_to_text(t, motion(t), ".csv").splitlines()
    assert csv_text[0].startswith("frame,t,m00,m01,m02")
    assert csv_text[2].split(",")[2] == "1.5"
    data = json.loads(samples_to_text(t, motion(t), ".json"))
    assert np.array_equal(data["matrices"], motion(t))
    with pytest.raises(ValueError, match="use .csv or .json"):
        samples_to_text(t, motion(t), ".txt")
