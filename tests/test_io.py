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
            r"keyframes\[0\]\.linear\[1\]\[1\]: expected a real number, got 'x' \(a string\)",
        ),
        (
            '{"format": "affmotion-keyframes", "version": 1, "dimension": 2, "keyframes": '
            '[{"linear": [[NaN, 0], [0, 1]]}, {"linear": [[1, 0], [0, 1]]}]}',
            r"keyframes\[0\]\.linear: expected finite numbers, got nan at keyframes\[0\]\.linear\[0\]\[0\]",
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
        (dict(good, version=7), "version: expected one of 1, 2, got 7"),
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
    import affmotion.io.atomic as io_module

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


# --- strict reading: only real numbers, only known fields ----------------------------------


def _frame(**fields):
    return dict(GOOD["keyframes"][0], **fields)


@pytest.mark.parametrize(
    "data, match",
    [
        (
            _with(keyframes=[{"matrix": [["1", "0", "0"], ["0", "1", "0"], ["0", "0", "1"]]}, GOOD["keyframes"][1]]),
            r"^\S*bad\.json: keyframes\[0\]\.matrix\[0\]\[0\]: expected a real number, got '1' \(a string\)\.$",
        ),
        (
            _with(keyframes=[{"linear": [[1, 0], [0, True]]}, GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.linear\[1\]\[1\]: expected a real number, got True \(a boolean\)",
        ),
        (
            _with(keyframes=[{"linear": [[1, 0], [None, 1]]}, GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.linear\[1\]\[0\]: expected a real number, got None \(null\)",
        ),
        (
            _with(keyframes=[GOOD["keyframes"][0], {"linear": [[10**400, 0], [0, 1]]}]),
            r"keyframes\[1\]\.linear\[0\]\[0\]: expected a real number, got an integer of 401 digits \(too large",
        ),
        (
            _with(keyframes=[_frame(translation=[0, "1"]), GOOD["keyframes"][1]]),
            r"keyframes\[0\]\.translation\[1\]: expected a real number, got '1' \(a string\)",
        ),
        (
            _with(keyframes=[_frame(time=True), dict(GOOD["keyframes"][1], time=1)]),
            r"keyframes\[0\]\.time: expected a finite number, got True \(a boolean\)",
        ),
        (
            _with(keyframes=[_frame(time=0), dict(GOOD["keyframes"][1], time=10**400)]),
            r"keyframes\[1\]\.time: expected a finite number, got an integer of 401 digits",
        ),
        (_with(weights=[[1, 0], [0, "1"]]), r"weights\[1\]\[1\]: expected a real number, got '1' \(a string\)"),
        (_with(test_vectors=[[1, 0], [0, False]]), r"test_vectors\[1\]\[1\]: expected a real number, got False"),
        (_with(version=True), r"bad\.json: version: expected 1, got True \(a boolean\)\.$"),
        (_with(version="1"), r"version: expected 1, got '1' \(a string\)"),
        (_with(dimension=True), r"dimension: expected a positive integer, got True \(a boolean\)"),
        (_with(dimension=2.0), r"dimension: expected a positive integer, got 2\.0"),
        ({k: v for k, v in GOOD.items() if k != "dimension"}, r"dimension: missing; expected a positive integer"),
        (_with(format=5), r"format: expected 'affmotion-keyframes', got 5\.$"),
        (
            _with(format="affmotion-motion"),
            r"format: expected 'affmotion-keyframes', got 'affmotion-motion' \(a motion file\)",
        ),
        ("[" * 10**6 + "]" * 10**6, r"bad\.json: nested too deeply \(more than 64 levels of arrays and objects\)$"),
        ('{"a": ' + "[" * 100 + "]" * 100 + "}", r"bad\.json: nested too deeply"),
        ('{"version": 1' + "0" * 5000 + "}", r"bad\.json: a number of 5001 digits; numbers must fit a float$"),
        ('{"version": 1, "version": 1}', r'bad\.json: the field "version" appears twice in one object$'),
        (
            '{"format": "affmotion-keyframes", "version": 1, "dimension": 2, "keyframes": '
            '[{"linear": [[Infinity, 0], [0, 1]]}, {"linear": [[1, 0], [0, 1]]}]}',
            r"keyframes\[0\]\.linear: expected finite numbers, got inf at keyframes\[0\]\.linear\[0\]\[0\]",
        ),
        (
            _with(
                keyframes=[
                    {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "linear": [[1, 0], [0, 1]]},
                    GOOD["keyframes"][1],
                ]
            ),
            r'keyframes\[0\]: expected "matrix" or "linear" \(with "translation"\), got "matrix" together with "linear"\.$',
        ),
        (
            _with(keyframes=[GOOD["keyframes"][0], {"matrix": np.eye(3).tolist(), "translation": [1, 0]}]),
            r'keyframes\[1\]: expected "matrix" or "linear" .*, got "matrix" together with "translation"',
        ),
        (
            _with(keyframes=[GOOD["keyframes"][0], {"matrx": np.eye(3).tolist(), "time": 1}]),
            r'keyframes\[1\]: expected "matrix" or "linear" .*, got the fields "matrx", "time" \(did you mean "matrix"\?\)',
        ),
        (_with(keyframes=[GOOD["keyframes"][0], {}]), r'keyframes\[1\]: expected "matrix" .*, got an empty object'),
        (_with(keyframes=[GOOD["keyframes"][0], 5]), r"keyframes\[1\]: expected an object, got 5\.$"),
        (
            _with(shape={"primitive": "circle", "radius": "big"}),
            r"bad\.json: shape\.radius: expected a positive number, got 'big'",
        ),
        (_with(shape={"primitive": "cube"}), r"bad\.json: shape: expected a 2D shape, got a 3D one"),
    ],
)
def test_reading_refuses_what_numpy_and_json_would_coerce(tmp_path, data, match):
    with pytest.raises(FileFormatError, match=match):
        load_scene(_write(tmp_path, data))


@pytest.mark.parametrize(
    "data, match",
    [
        (_with(test_vector=[[1, 0]]), r'^\S*bad\.json: unknown field "test_vector" \(did you mean "test_vectors"\?\)$'),
        (_with(colour="red"), r'bad\.json: unknown field "colour" \(known fields: "format", "version", .*"shape"\)$'),
        (_with(versoin=1), r'unknown field "versoin" \(did you mean "version"\?\)'),
        (
            _with(keyframes=[_frame(tme=0.0), GOOD["keyframes"][1]]),
            r'bad\.json: keyframes\[0\]: unknown field "tme" \(did you mean "time"\?\)$',
        ),
        (
            _with(shape={"polylines": [[[0, 0], [1, 1]]], "colour": "red"}),
            r"bad\.json: shape: unexpected field 'colour' beside 'polylines'\.$",
        ),
        (
            _with(shape={"primitive": "circle", "raduis": 1}),
            r"bad\.json: shape\.raduis: unknown parameter of 'circle'; .* \(did you mean 'radius'\?\)\.$",
        ),
    ],
)
def test_unknown_fields_are_refused_naming_the_closest_known_one(tmp_path, data, match):
    path = _write(tmp_path, data)
    with pytest.raises(FileFormatError, match=match):
        load_scene(path)
    scene = load_scene(path, allow_unknown_fields=True)  # ignored when allowed
    assert np.array_equal(scene.keyframes.linear, load_keyframes(_write(tmp_path, GOOD, "good.json")).linear)
    assert len(load_keyframes(path, allow_unknown_fields=True)) == 2


def test_allowed_unknown_fields_still_need_the_known_ones_right(tmp_path):
    path = _write(tmp_path, _with(colour="red", version=True))
    with pytest.raises(FileFormatError, match="version: expected 1"):
        load_scene(path, allow_unknown_fields=True)


def test_motion_files_refuse_unknown_fields_and_wrong_types(tmp_path):
    good = json.loads(open(save_motion(AffineSplineMotion.bezier([np.eye(3), np.eye(3)]), tmp_path / "m.json")).read())
    path = _write(tmp_path, dict(good, knot=[0, 1]), "mm.json")
    with pytest.raises(FileFormatError, match=r'mm\.json: unknown field "knot" \(did you mean "knots"\?\)$'):
        load_motion(path)
    for load in (load_motion, load_motion_info):
        load(path, allow_unknown_fields=True)
    from affmotion.io import load_motion_with_info

    motion, info = load_motion_with_info(path, allow_unknown_fields=True)
    assert motion.degree == good["degree"] and "affmotion" in info
    cases = [
        (dict(good, degree=True), r"degree: expected a positive integer, got True \(a boolean\)"),
        (dict(good, version=True), r"version: expected one of 1, 2, got True"),
        (dict(good, knots=[0, 0, "1", 1]), r"knots\[2\]: expected a real number, got '1' \(a string\)"),
        (dict(good, knots=[0, 0, 10**400, 1]), r"knots\[2\]: expected a real number, got an integer of 401 digits"),
        ({k: v for k, v in good.items() if k != "knots"}, r"knots: missing; expected an array"),
        ({k: v for k, v in good.items() if k != "degree"}, r"degree: missing; expected a positive integer"),
        (dict(good, info=[1]), r"info: expected an object, got a list of length 1"),
        (
            dict(good, format="affmotion-keyframes"),
            r"format: expected 'affmotion-motion', got 'affmotion-keyframes' \(a keyframe file\)",
        ),
    ]
    for data, match in cases:
        with pytest.raises(FileFormatError, match=match):
            load_motion(_write(tmp_path, data, "mm.json"))


def _eyes(count=2, d=2, dtype=float):
    return np.tile(np.eye(d + 1, dtype=dtype), (count, 1, 1))


def test_numpy_files_hold_real_numbers_only(tmp_path):
    cases = [
        (
            "bool.npy",
            lambda p: np.save(p, _eyes(dtype=bool)),
            r"bool\.npy: matrices: expected an array of real numbers, got an array of booleans",
        ),
        (
            "complex.npy",
            lambda p: np.save(p, _eyes() + 0j),
            r"complex\.npy: matrices: expected an array of real numbers, got an array of complex",
        ),
        (
            "strtimes.npz",
            lambda p: np.savez(p, matrices=_eyes(), times=np.array(["0", "1"])),
            r"strtimes\.npz: times: expected an array of real numbers, got an array of strings",
        ),
        (
            "booltimes.npz",
            lambda p: np.savez(p, matrices=_eyes(), times=np.array([False, True])),
            r"booltimes\.npz: times: expected an array of real numbers, got an array of booleans",
        ),
        (
            "flat.npz",
            lambda p: np.savez(p, matrices=_eyes(), times=np.zeros((2, 1))),
            r"flat\.npz: times: expected shape \(…,\), got \(2, 1\)",
        ),
        (
            "oblong.npy",
            lambda p: np.save(p, np.zeros((2, 3, 4))),
            r"oblong\.npy: matrices: expected shape \(M, d\+1, d\+1\), got shape \(2, 3, 4\)",
        ),
        (
            "extra.npz",
            lambda p: np.savez(p, matrices=_eyes(), time=np.arange(2.0)),
            r'extra\.npz: unknown array "time" \(did you mean "times"\?\)$',
        ),
    ]
    for name, save, match in cases:
        path = tmp_path / name
        save(path)
        with pytest.raises(FileFormatError, match=match):
            load_scene(path)
    assert len(load_keyframes(tmp_path / "extra.npz", allow_unknown_fields=True)) == 2


def test_numpy_files_that_are_not_numpy_files(tmp_path):
    rng = np.random.default_rng(0)
    import zipfile

    with zipfile.ZipFile(tmp_path / "member.npz", "w") as archive:
        archive.writestr("matrices.npy", b"no array in here")
    np.save(tmp_path / "short.npy", _eyes())
    (tmp_path / "short.npy").write_bytes((tmp_path / "short.npy").read_bytes()[:-10])
    np.save(tmp_path / "objects.npy", np.array([None, 1], dtype=object), allow_pickle=True)
    files = {
        "random.npz": (rng.bytes(500), r"random\.npz: not a NumPy file: it starts with neither"),
        "random.npy": (rng.bytes(500), r"random\.npy: not a NumPy file: it starts with neither"),
        "zipped.npz": (b"PK\x03\x04" + rng.bytes(200), r"zipped\.npz: not a readable NumPy file"),
        "empty.npz": (b"", r"empty\.npz: not a NumPy file"),
    }
    for name, (content, _) in files.items():
        (tmp_path / name).write_bytes(content)
    matches = {name: match for name, (_, match) in files.items()}
    matches["member.npz"] = r"member\.npz: matrices: not a NumPy array \(\.npy\) inside the archive"
    matches["short.npy"] = r"short\.npy: not a readable NumPy file: Failed to read all data"
    matches["objects.npy"] = r"objects\.npy: not a readable NumPy file: Object arrays cannot be loaded"
    for name, match in matches.items():
        with pytest.raises(FileFormatError, match=match):
            load_scene(tmp_path / name)
    with pytest.raises(FileFormatError, match=r"absent\.npz: no such file"):
        load_scene(tmp_path / "absent.npz")


def test_motion_files_carry_keyframe_times_and_version_1_files_still_load(tmp_path):
    from affmotion.io import load_motion_with_info, save_motion

    motion = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])], domain=(1.0, 3.0))
    path = save_motion(motion, tmp_path / "m.json", info={"objective": "R*"}, keyframe_times=[1.0, 3.0])
    data = json.loads(path.read_text())
    assert data["version"] == 2 and data["keyframe_times"] == [1.0, 3.0] and "keyframe_times" not in data["info"]
    loaded, info = load_motion_with_info(path)
    assert info["keyframe_times"] == [1.0, 3.0] and np.array_equal(loaded.knots, motion.knots)
    # version 1: the times in info
    data["version"] = 1
    data["info"]["keyframe_times"] = data.pop("keyframe_times")
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data))
    loaded, info = load_motion_with_info(old)
    assert info["keyframe_times"] == [1.0, 3.0] and np.array_equal(loaded.coefficients, motion.coefficients)
    data["version"] = 2
    data["keyframe_times"] = [3.0, 1.0]
    old.write_text(json.dumps(data))
    with pytest.raises(FileFormatError, match="strictly increasing"):
        load_motion_with_info(old)


# --- CSV keyframes, bytes from standard input, what NumPy files drop, temporaries ---------------


def test_csv_keyframes_read_what_sample_writes(tmp_path):
    from affmotion.io import load_scene

    keys = random_keys(np.random.default_rng(7), count=4, d=3)
    path = tmp_path / "frames.csv"
    path.write_text(samples_to_text(keys.times, keys.matrices, ".csv"))
    back = load_scene(path).keyframes
    assert np.array_equal(back.matrices, keys.matrices) and np.array_equal(back.times, keys.times)
    # The first d rows alone, no frame column, no times, columns in any order, blank lines skipped.
    rows = ["m01,m00,m02,m10,m11,m12", "0,1,0,0,1,0", "", "-1,0,3,1,0,1", "-1,0,5,1,0,0"]
    path.write_text("\n".join(rows) + "\n")
    back = load_scene(path).keyframes
    path.write_text("\n".join(["time," + rows[0], "0," + rows[1], "2.5," + rows[3], "3," + rows[4]]) + "\n")
    assert load_scene(path).keyframes.times.tolist() == [0.0, 2.5, 3.0]
    assert back.times is None and np.array_equal(back.matrices[1], [[0, -1, 3], [1, 0, 1], [0, 0, 1]])


@pytest.mark.parametrize(
    "text, match",
    [
        ("t,m00,m01,m02,m10,m11\n0,1,0,0,0,1\n1,1,0,0,0,1\n", r"incomplete: missing m12"),
        (
            "t,m00,m01,m02,m10,m11,m12\n0,1,0,0,0,1,0\n1,1,x,0,0,1,0\n",
            r"line 3, column m01: expected a real number, got 'x'",
        ),
        ("t,m00,m01,m02,m10,m11,m12\n0,1,0,0,0,1,0\n1,1,0\n", r"line 3: expected 7 columns, got 3"),
        (
            "colour,m00,m01,m02,m10,m11,m12\n0,1,0,0,0,1,0\n1,1,0,0,0,1,0\n",
            r'unknown column "colour" \(known columns: "frame", "t", "time"\)',
        ),
        ("t,time,m00,m01,m02,m10,m11,m12\n0,0,1,0,0,0,1,0\n", r'both "t" and "time"'),
        ("t,m00,m01,m02,m10,m11,m12,m20\n0,1,0,0,0,1,0,0\n", r"whole last matrix row or none of it"),
        ("t,m00,m01,m02,m10,m11,m12\n1,1,0,0,0,1,0\n0,1,0,0,0,1,0\n", r"frames.csv: .*increasing"),
        ("a,b\n1,2\n", r"no matrix columns"),
        ("", r"empty"),
    ],
)
def test_csv_keyframe_errors_name_the_file_line_and_column(tmp_path, text, match):
    from affmotion.io import load_scene

    path = tmp_path / "frames.csv"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=match):
        load_scene(path)


def test_read_scene_tells_the_formats_apart_by_their_bytes(tmp_path):
    from affmotion.io import read_scene

    keys = random_keys(np.random.default_rng(8))
    for suffix in (".json", ".npz"):
        data = save_keyframes(keys, tmp_path / f"k{suffix}").read_bytes()
        assert np.array_equal(read_scene(data).keyframes.times, keys.times)
    npy = save_keyframes(keys, tmp_path / "k.npy", force=True)  # the times dropped
    assert np.array_equal(read_scene(npy.read_bytes()).keyframes.matrices, keys.matrices)
    csv_text = samples_to_text(keys.times, keys.matrices, ".csv").encode()
    assert np.array_equal(read_scene(csv_text).keyframes.matrices, keys.matrices)
    with pytest.raises(FileFormatError, match="<stdin>: empty"):
        read_scene(b"  \n")
    with pytest.raises(FileFormatError, match="<stdin>: not valid JSON"):
        read_scene(b'{"format": ')


def test_numpy_files_refuse_to_drop_what_they_cannot_hold_unless_forced(tmp_path):
    from affmotion.io import dropped_by, load_scene

    keys = random_keys(np.random.default_rng(9), d=2)
    scene = Scene(keys, test_vectors=np.eye(2), masses=None)
    assert dropped_by(scene, ".npy") == ["times", "test vectors"] and dropped_by(scene, ".json") == []
    with pytest.raises(ValueError, match=r"a \.npy file cannot hold the times, test vectors"):
        save_keyframes(scene, tmp_path / "k.npy")
    with pytest.raises(ValueError, match=r"a \.npz file cannot hold the test vectors"):
        save_keyframes(scene, tmp_path / "k.npz")
    assert list(tmp_path.iterdir()) == []
    save_keyframes(keys, tmp_path / "k.npz")  # times only: an .npz holds them
    back = load_scene(save_keyframes(scene, tmp_path / "k.npy", force=True)).keyframes
    assert back.times is None and np.array_equal(back.matrices, keys.matrices)


def test_temporaries_carry_the_pid_and_stale_ones_of_dead_processes_go(tmp_path):
    import os
    import subprocess
    import sys

    from affmotion.io import remove_stale_temporaries, write_atomic_with
    from affmotion.io.atomic import temporary_host

    names = []

    def write(temporary):
        names.append(os.path.basename(temporary))
        with open(temporary, "w") as stream:
            stream.write("{}")

    write_atomic_with(tmp_path / "out.json", write)
    host = temporary_host()  # the machine's name too: a folder shared by machines keeps their writers' temporaries
    assert names[0].startswith(f".out.json.affmotion-{host}-{os.getpid()}-") and names[0].endswith(".tmp.json")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".out.json.affmotion-{host}-{pid}-abcd_123.tmp.json"
    live = tmp_path / f".out.json.affmotion-{host}-{os.getpid()}-abcd_123.tmp.json"
    other = tmp_path / f".out.json.someone-{pid}-abcd_123.tmp.json"
    for path in (stale, live, other):
        path.write_text("{")
    assert remove_stale_temporaries(tmp_path) == [stale]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["out.json", live.name, other.name])


def test_a_failed_write_or_rename_leaves_no_temporary(tmp_path, monkeypatch):
    import affmotion.io.atomic as io_module

    def interrupted(temporary):
        with open(temporary, "w") as stream:
            stream.write("{")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        io_module.write_atomic_with(tmp_path / "out.json", interrupted)
    monkeypatch.setattr(io_module.os, "chmod", lambda *args: (_ for _ in ()).throw(PermissionError("no")))
    with pytest.raises(PermissionError):
        write_atomic(tmp_path / "out.json", "new")
    assert list(tmp_path.iterdir()) == []
