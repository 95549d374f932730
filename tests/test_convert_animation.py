"""Keyframes from animation files: glTF and USD round trips, hand-built files read against independent maths, bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affmotion import AffineSplineMotion, FileFormatError, InputError, rigidify
from affmotion.cli import main
from affmotion.export import change_of_basis, export_file
from affmotion.io import load_keyframes, save_motion
from affmotion.io.gltf_animation import read_gltf
from affmotion.io.usd_animation import read_usd
from affmotion.model.shapes import Shape

CUBE = Shape.primitive("cube", size=0.7)


def motion_3d(seed: int = 3, domain=(0.5, 2.0)) -> AffineSplineMotion:
    rng = np.random.default_rng(seed)
    n, p = 6, 3
    knots = np.r_[np.full(p + 1, domain[0]), np.sort(rng.uniform(*domain, n - p - 1)), np.full(p + 1, domain[1])]
    coefficients = np.concatenate([np.eye(3) + 0.3 * rng.normal(size=(n, 3, 3)), 2 * rng.normal(size=(n, 3, 1))], 2)
    return AffineSplineMotion(knots, coefficients, p)


KEY_TIMES = np.array([0.5, 0.93, 1.41, 2.0])


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
@pytest.mark.parametrize("mode", ["affine", "rigid"])
@pytest.mark.parametrize(("up", "units", "time_scale"), [("z", "m", 1.0), ("y", "cm", 0.5)])
def test_gltf_round_trip_gives_the_motion_at_the_keyframe_times(tmp_path, suffix, mode, up, units, time_scale):
    pytest.importorskip("pygltflib")
    motion = motion_3d()
    path = export_file(
        motion, CUBE, tmp_path / f"m{suffix}", fps=30, mode=mode, keyframe_times=KEY_TIMES, up=up, units=units,
        time_scale=time_scale,
    )  # fmt: skip
    keys = read_gltf(path, up=up, units=units, time_scale=time_scale)
    reference = motion if mode == "affine" else rigidify(motion)
    # Every keyframe time is a sample (to float32 seconds), and the matrices are the motion's there.
    nearest = np.abs(keys.times[:, None] - KEY_TIMES[None, :]).min(axis=0)
    assert np.all(nearest <= 1e-6 * KEY_TIMES.max())
    expected = np.asarray(reference(keys.times))
    scale = np.abs(expected).max()
    np.testing.assert_allclose(keys.matrices, expected, rtol=0, atol=3e-7 * scale)  # float32 storage
    assert keys.times.size == pytest.approx(1.5 * 30 * time_scale + 4, abs=2)  # the grid plus the keyframes


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
@pytest.mark.parametrize("mode", ["affine", "rigid"])
def test_usd_round_trip_is_exact(tmp_path, suffix, mode):
    pytest.importorskip("pxr.Usd")
    motion = motion_3d(5)
    path = export_file(motion, CUBE, tmp_path / f"m{suffix}", fps=30, mode=mode, keyframe_times=KEY_TIMES, units="mm")
    keys = read_usd(path, units="mm")
    assert np.all(np.isin(KEY_TIMES, keys.times))
    reference = motion if mode == "affine" else rigidify(motion)
    np.testing.assert_allclose(keys.matrices, reference(keys.times), rtol=0, atol=1e-12)
    # Other units and axes than the file's: translations scaled, the basis changed.
    metres_y = read_usd(path, units="m", up="y")
    c = change_of_basis("z", "y")
    m = np.asarray(reference(keys.times))
    np.testing.assert_allclose(metres_y.matrices[:, :3, :3], c @ m[:, :3, :3] @ c.T, atol=1e-12)
    np.testing.assert_allclose(metres_y.matrices[:, :3, 3], 0.001 * m[:, :3, 3] @ c.T, atol=1e-14)


def test_convert_command_writes_the_keyframes(tmp_path, capsys):
    pytest.importorskip("pygltflib")
    motion = motion_3d()
    motion_file = save_motion(motion, tmp_path / "m.json", keyframe_times=KEY_TIMES)
    assert main(["export", str(motion_file), "-o", str(tmp_path / "m.glb"), "--fps", "12"]) == 0
    assert main(["convert", str(tmp_path / "m.glb"), "-o", str(tmp_path / "k.json"), "--every", "2"]) == 0
    assert "keyframes written" in capsys.readouterr().out
    keys = load_keyframes(tmp_path / "k.json")
    everything = read_gltf(tmp_path / "m.glb")
    np.testing.assert_array_equal(keys.times, everything.times[::2])
    np.testing.assert_allclose(keys.matrices, motion(keys.times), atol=3e-7 * np.abs(motion(keys.times)).max())
    # Options of another kind of file are a usage error naming the flag.
    assert main(["convert", str(tmp_path / "m.glb"), "-o", str(tmp_path / "x.json"), "--prim", "/a"]) == 2
    assert "--prim is for USD files, not for a glTF file" in capsys.readouterr().err
    assert main(["convert", str(tmp_path / "k.json"), "-o", str(tmp_path / "y.json"), "--up", "y"]) == 2
    assert "--up is for glTF and USD files, not for a keyframe file" in capsys.readouterr().err


# --- hand-built files: the readers against maths of their own -------------------------------


def gltf_by_hand(path: Path, *, second_animated: bool = False) -> Path:
    """A parent node (static translation, scale 2) over a child whose rotation is CUBICSPLINE and translation STEP."""
    g = pytest.importorskip("pygltflib")
    times = np.array([0.0, 1.0, 2.5], dtype=np.float32)
    angles = np.array([0.0, 0.6, 1.5])
    q = Rotation.from_rotvec(angles[:, None] * np.array([0.0, 0.0, 1.0])).as_quat().astype(np.float32)
    tangents = np.zeros_like(q)
    rotation = np.stack([tangents, q, tangents], axis=1).reshape(-1, 4)  # in-tangent, value, out-tangent
    steps = np.array([[0, 0, 0], [1, 2, 3], [4, 5, 6]], dtype=np.float32)
    blobs = [times.tobytes(), rotation.astype(np.float32).tobytes(), steps.tobytes()]
    offsets = np.cumsum([0] + [len(b) for b in blobs])
    kinds = [("SCALAR", 3), ("VEC4", 9), ("VEC3", 3)]
    accessors = [
        g.Accessor(bufferView=k, componentType=g.FLOAT, count=count, type=kind,
                   **({"min": [0.0], "max": [2.5]} if k == 0 else {}))
        for k, (kind, count) in enumerate(kinds)
    ]  # fmt: skip
    views = [g.BufferView(buffer=0, byteOffset=int(offsets[k]), byteLength=len(b)) for k, b in enumerate(blobs)]
    channels = [
        g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=1, path="rotation")),
        g.AnimationChannel(sampler=1, target=g.AnimationChannelTarget(node=1, path="translation")),
    ]
    nodes = [
        g.Node(name="parent", children=[1, 2], translation=[0.0, 1.0, 0.0], scale=[2.0, 2.0, 2.0]),
        g.Node(name="child"),
        g.Node(name="other"),
    ]
    if second_animated:
        channels.append(g.AnimationChannel(sampler=1, target=g.AnimationChannelTarget(node=2, path="translation")))
    gltf = g.GLTF2(
        scene=0,
        scenes=[g.Scene(nodes=[0])],
        nodes=nodes,
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=int(offsets[-1]))],
        animations=[
            g.Animation(
                name="clip",
                samplers=[
                    g.AnimationSampler(input=0, output=1, interpolation="CUBICSPLINE"),
                    g.AnimationSampler(input=0, output=2, interpolation="STEP"),
                ],
                channels=channels,
            )
        ],
    )
    gltf.set_binary_blob(b"".join(blobs))
    gltf.save_binary(str(path))
    return path


def test_gltf_hierarchy_cubic_and_step_against_independent_maths(tmp_path):
    path = gltf_by_hand(tmp_path / "hand.glb")
    keys = read_gltf(path, up="y")  # keep glTF's axes: the maths below is in them
    np.testing.assert_allclose(keys.times, [0.0, 1.0, 2.5])
    # With zero tangents the Hermite segment at the keys is the key value: the parent's T·S times the child's T·R.
    angles, steps = [0.0, 0.6, 1.5], [[0, 0, 0], [1, 2, 3], [4, 5, 6]]
    for m, angle, step in zip(keys.matrices, angles, steps):
        child = np.eye(4)
        child[:3, :3] = Rotation.from_rotvec([0, 0, angle]).as_matrix()
        child[:3, 3] = step
        parent = np.diag([2.0, 2.0, 2.0, 1.0])
        parent[:3, 3] = [0, 1, 0]
        np.testing.assert_allclose(m, parent @ child, atol=2e-6)
    # In Z-up (the default) the same matrices turned by the fixed change of basis.
    c = change_of_basis("y", "z")
    z_up = read_gltf(path)
    np.testing.assert_allclose(z_up.matrices[:, :3, :3], c @ keys.matrices[:, :3, :3] @ c.T, atol=1e-12)


def test_gltf_several_animated_nodes_are_listed_and_chosen_by_name(tmp_path):
    path = gltf_by_hand(tmp_path / "two.glb", second_animated=True)
    with pytest.raises(InputError, match=r"two.glb: 2 animated nodes could be meant.*--node NAME.*'child', 'other'"):
        read_gltf(path)
    other = read_gltf(path, "other", up="y")
    np.testing.assert_allclose(other.matrices[:, :3, 3], [[0, 1, 0], [2, 5, 6], [8, 11, 12]], atol=1e-6)
    with pytest.raises(InputError, match=r"no node is named 'chlid' \(did you mean \"child\"\?\)"):
        read_gltf(path, "chlid")
    with pytest.raises(InputError, match="'parent' does not move"):
        read_gltf(path, "parent")


def test_usd_by_hand_against_independent_maths(tmp_path):
    Usd = pytest.importorskip("pxr.Usd")
    from pxr import Gf, UsdGeom

    stage = Usd.Stage.CreateNew(str(tmp_path / "hand.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(30.0)
    root = UsdGeom.Xform.Define(stage, "/root")
    root.AddTranslateOp().Set(Gf.Vec3d(0.0, 100.0, 0.0))
    body = UsdGeom.Xform.Define(stage, "/root/body")
    spin = body.AddRotateZOp()
    move = body.AddTranslateOp()
    for code, angle, x in [(0.0, 0.0, 0.0), (15.0, 45.0, 50.0), (30.0, 90.0, 100.0)]:
        spin.Set(angle, code)
        move.Set(Gf.Vec3d(x, 0.0, 0.0), code)
    UsdGeom.Mesh.Define(stage, "/root/body/mesh")
    stage.Save()
    keys = read_usd(tmp_path / "hand.usda", up="y", units="m")
    np.testing.assert_allclose(keys.times, [0.0, 0.5, 1.0])
    for m, angle, x in zip(keys.matrices, [0.0, 45.0, 90.0], [0.0, 0.5, 1.0]):
        r = Rotation.from_euler("z", angle, degrees=True).as_matrix()
        # USD applies the ops in order to row vectors: rotateZ then translate, so p ↦ T(0, 1 m) (R p + x) here.
        np.testing.assert_allclose(m[:3, :3], r, atol=1e-12)
        np.testing.assert_allclose(m[:3, 3], r @ [x, 0, 0] + [0, 1.0, 0], atol=1e-12)
    assert read_usd(tmp_path / "hand.usda", "/root/body/mesh").times.size == 3  # a child moves with it
    with pytest.raises(InputError, match=r"no transformable prim '/root/bdy'.*animated: /root/body"):
        read_usd(tmp_path / "hand.usda", "/root/bdy")
    with pytest.raises(InputError, match="/root does not move"):
        read_usd(tmp_path / "hand.usda", "/root")


# --- bad files ---------------------------------------------------------------------------


def test_bad_gltf_files_are_refused_naming_the_file(tmp_path, capsys):
    pytest.importorskip("pygltflib")
    good = export_file(motion_3d(), CUBE, tmp_path / "m.gltf", fps=10)
    data = json.loads(good.read_text())

    def variant(name: str, change) -> Path:
        copy = json.loads(json.dumps(data))
        change(copy)
        path = tmp_path / name
        path.write_text(json.dumps(copy))
        return path

    cases = {
        variant("range.gltf", lambda d: d["accessors"][2].update(count=10**9)): "run past the end",
        variant("view.gltf", lambda d: d["accessors"][3].update(bufferView=99)): "bufferView 99 does not exist",
        variant("cycle.gltf", lambda d: d["nodes"][2].update(children=[0])): "no node of its own|cycle",
        variant("sparse.gltf", lambda d: d["accessors"][2].update(sparse={"count": 1, "indices": {}, "values": {}})):
            "sparse",
        variant("noanim.gltf", lambda d: d.pop("animations")): "has no animation",
        variant("absolute.gltf", lambda d: d["buffers"][0].update(uri="/etc/passwd")): "absolute",
    }  # fmt: skip
    (tmp_path / "junk.glb").write_bytes(b"glTF\x02\x00\x00\x00" + bytes(range(256)) * 4)
    cases[tmp_path / "junk.glb"] = "not a readable glTF file"
    (tmp_path / "cut.glb").write_bytes(export_file(motion_3d(), CUBE, tmp_path / "whole.glb").read_bytes()[:300])
    cases[tmp_path / "cut.glb"] = "."
    for path, message in cases.items():
        with pytest.raises(FileFormatError, match=message) as caught:
            read_gltf(path)
        assert str(path) in str(caught.value)
        assert main(["convert", str(path), "-o", str(tmp_path / "k.json")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("affmotion: error: ") and str(path) in err and "Traceback" not in err


def test_gltf_times_that_do_not_increase_are_refused(tmp_path):
    pytest.importorskip("pygltflib")
    good = export_file(motion_3d(), CUBE, tmp_path / "m.gltf", fps=10)
    data = json.loads(good.read_text())
    import base64

    blob = bytearray(base64.b64decode(data["buffers"][0]["uri"].partition(",")[2]))
    view = data["bufferViews"][data["accessors"][2]["bufferView"]]
    start = view.get("byteOffset", 0)
    blob[start + 4 : start + 8] = np.float32(-1.0).tobytes()  # the second key time before the first
    data["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()
    (tmp_path / "back.gltf").write_text(json.dumps(data))
    with pytest.raises(FileFormatError, match=r"back.gltf: channel 0: the key times must increase"):
        read_gltf(tmp_path / "back.gltf")


def test_bad_usd_files_are_refused_naming_the_file(tmp_path, capsys):
    pytest.importorskip("pxr.Usd")
    (tmp_path / "junk.usda").write_text("#usda 1.0\n(\n  this is not usd\n")
    (tmp_path / "junk.usdc").write_bytes(b"PXR-USDC" + bytes(range(256)) * 8)
    (tmp_path / "still.usda").write_text('#usda 1.0\ndef Xform "a"\n{\n}\n')
    cases = {"junk.usda": "USD cannot open it", "junk.usdc": "USD cannot open it", "still.usda": "no prim has"}
    for name, message in cases.items():
        with pytest.raises(InputError, match=message) as caught:
            read_usd(tmp_path / name)
        assert name in str(caught.value)
        assert main(["convert", str(tmp_path / name), "-o", str(tmp_path / "k.json")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("affmotion: error: ") and name in err and "Traceback" not in err
    with pytest.raises(FileFormatError, match="missing.usda: no such file"):
        read_usd(tmp_path / "missing.usda")
