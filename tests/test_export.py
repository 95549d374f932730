"""Exports read back by the tools that open them: meshes, .3dm, USD, glTF."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affmotion import (
    AffineSplineMotion,
    ComputationError,
    InputError,
    __version__,
    examples,
    minimize_distortion,
    rigidify,
)
from affmotion.demo import export_bundle
from affmotion.export import (
    EXPORT_SUFFIXES,
    export_3dm,
    export_file,
    export_frames_mesh,
    export_gltf,
    export_mesh,
    export_sweep_mesh,
    export_usd,
    frame_times,
    rigidifiable,
    shape_mesh,
    shape_profile,
    trajectory_curves,
)
from affmotion.shapes import Shape
from affmotion.sweep import NurbsCurve, sweep

INFO = {
    "objective": "Rigidity(order=2)",
    "value": 0.125,
    "lower_bound": np.float64(0.0625),
    "times": np.array([0.0, 1.0]),
}


# --- fixtures -----------------------------------------------------------------------------


def clamped_knots(rng: np.random.Generator, n: int, degree: int, lo: float, hi: float) -> np.ndarray:
    return np.r_[np.full(degree + 1, lo), np.sort(rng.uniform(lo, hi, n - degree - 1)), np.full(degree + 1, hi)]


def random_motion(seed: int, dim: int = 3, degree: int = 3, n: int = 6, domain=(0.0, 1.5)) -> AffineSplineMotion:
    rng = np.random.default_rng(seed)
    coefficients = np.concatenate(
        [np.eye(dim) + 0.3 * rng.normal(size=(n, dim, dim)), 2 * rng.normal(size=(n, dim, 1))], axis=2
    )
    return AffineSplineMotion(clamped_knots(rng, n, degree, *domain), coefficients, degree)


def cube() -> tuple[np.ndarray, np.ndarray]:
    shape = Shape.primitive("cube", size=0.7)
    return np.array(shape.vertices), np.array(shape.triangles)


def parse_obj(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    comments, vertices, faces = [], [], []
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:]])
        elif line.startswith("f "):
            faces.append([int(x) - 1 for x in line.split()[1:]])
    return comments, np.array(vertices), np.array(faces)


def ply_header(path: Path) -> list[str]:
    data = path.read_bytes()
    return data[: data.index(b"end_header\n")].decode("ascii").splitlines()


# --- frame times --------------------------------------------------------------------------


def test_frame_times() -> None:
    frames, times = frame_times((0.5, 1.5), 4)
    np.testing.assert_array_equal(frames, [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(times, [0.5, 0.75, 1.0, 1.25, 1.5])
    frames, times = frame_times((0.0, 1.0), 2.5)
    np.testing.assert_allclose(frames, [0, 1, 2, 2.5])
    assert times[-1] == 1.0 and np.all(np.diff(times) > 0)
    with pytest.raises(ValueError, match="`fps`"):
        frame_times((0.0, 1.0), 0)


# --- meshes -------------------------------------------------------------------------------


def test_obj_round_trips_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    vertices = rng.normal(size=(50, 3)) * 10.0 ** rng.integers(-8, 8, size=(50, 1))
    triangles = rng.integers(0, 50, size=(80, 3))
    path = export_mesh(vertices, triangles, tmp_path / "m.obj", info=INFO)
    comments, v, f = parse_obj(path)
    np.testing.assert_array_equal(v, vertices)  # repr floats: bit for bit
    np.testing.assert_array_equal(f, triangles)
    assert comments[0] == f"made by affmotion {__version__}"
    assert (
        "objective: Rigidity(order=2)" in comments and "value: 0.125" in comments and "lower_bound: 0.0625" in comments
    )
    assert "times: [0.0, 1.0]" in comments


def test_obj_planar_vertices_are_lifted(tmp_path: Path) -> None:
    _, v, _ = parse_obj(export_mesh([[0.5, 1.0], [2.0, 3.0], [1.0, -1.0]], [[0, 1, 2]], tmp_path / "flat.obj"))
    np.testing.assert_array_equal(v, [[0.5, 1.0, 0.0], [2.0, 3.0, 0.0], [1.0, -1.0, 0.0]])


def test_meshes_read_by_trimesh(tmp_path: Path) -> None:
    trimesh = pytest.importorskip("trimesh")
    vertices, triangles = cube()
    vertices = vertices + np.array([0.1, 1e-3, 12.345678901234567])
    for suffix in (".obj", ".ply", ".stl"):
        path = export_mesh(vertices, triangles, tmp_path / f"cube{suffix}", info=INFO)
        mesh = trimesh.load(path, process=False, force="mesh")
        if suffix == ".stl":  # float32, and vertices repeated per triangle
            np.testing.assert_allclose(mesh.vertices.reshape(-1, 3, 3), vertices[triangles], rtol=1e-7)
            assert len(mesh.faces) == len(triangles)
            mesh.merge_vertices()
        else:
            np.testing.assert_array_equal(mesh.vertices, vertices)
            np.testing.assert_array_equal(mesh.faces, triangles)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0  # outward, as given


def test_ply_and_stl_say_what_made_them(tmp_path: Path) -> None:
    vertices, triangles = cube()
    header = ply_header(export_mesh(vertices, triangles, tmp_path / "c.ply", info=INFO))
    assert header[:2] == ["ply", "format binary_little_endian 1.0"]
    assert f"comment made by affmotion {__version__}" in header and "comment value: 0.125" in header
    stl = (export_mesh(vertices, triangles, tmp_path / "c.stl", info=INFO)).read_bytes()
    assert stl[:80].startswith(f"made by affmotion {__version__}".encode()) and not stl.startswith(b"solid")
    assert struct.unpack("<I", stl[80:84])[0] == len(triangles) and len(stl) == 84 + 50 * len(triangles)
    normals = np.frombuffer(stl[84:], dtype=[("n", "<f4", (3,)), ("c", "<f4", (3, 3)), ("a", "<u2")])["n"]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-6)


def test_sweep_mesh_is_the_surface_mesh(tmp_path: Path) -> None:
    surface = sweep(random_motion(2), NurbsCurve.circle(0.5))
    _, v, f = parse_obj(export_sweep_mesh(surface, tmp_path / "s.obj", nu=9, nt=6, info=INFO))
    vertices, triangles = surface.mesh(9, 6)
    np.testing.assert_array_equal(v, vertices)
    np.testing.assert_array_equal(f, triangles)


def test_frames_mesh_is_the_object_at_the_instants(tmp_path: Path) -> None:
    motion = random_motion(3)
    vertices, triangles = cube()
    comments, v, f = parse_obj(export_frames_mesh(motion, vertices, triangles, tmp_path / "f.obj", count=5, info=INFO))
    times = np.linspace(*motion.domain, 5)
    np.testing.assert_allclose(v.reshape(5, -1, 3), motion.apply(vertices, times), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(
        f.reshape(5, -1, 3) - (len(vertices) * np.arange(5))[:, None, None],
        np.broadcast_to(triangles, (5,) + triangles.shape),
    )
    assert any(c.startswith("frame_times: [0.0,") for c in comments)
    planar = random_motion(4, dim=2)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    _, v, _ = parse_obj(
        export_frames_mesh(planar, square, [[0, 1, 2], [0, 2, 3]], tmp_path / "p.obj", times=[0.0, 0.7])
    )
    np.testing.assert_allclose(v.reshape(2, 4, 3)[..., :2], planar.apply(square, [0.0, 0.7]), atol=1e-14)
    assert np.all(v[:, 2] == 0)


def test_mesh_errors(tmp_path: Path) -> None:
    vertices, triangles = cube()
    with pytest.raises(ValueError, match=r"Cannot write a mesh as \.off: use \.obj, \.ply, \.stl"):
        export_mesh(vertices, triangles, tmp_path / "c.off")
    with pytest.raises(ValueError, match="`triangles` to index the 8 vertices"):
        export_mesh(vertices, triangles + 1, tmp_path / "c.obj")
    with pytest.raises(ValueError, match="`triangles` to be integers"):
        export_mesh(vertices, triangles.astype(float), tmp_path / "c.obj")
    with pytest.raises(ValueError, match="`vertices`"):
        export_mesh(np.zeros((8, 4)), triangles, tmp_path / "c.obj")
    with pytest.raises(ValueError, match="`info` to be a mapping"):
        export_mesh(vertices, triangles, tmp_path / "c.obj", info=[1, 2])
    source = tmp_path / "in.obj"
    source.write_text("keep me")
    with pytest.raises(ValueError, match="it is an input file"):
        export_mesh(vertices, triangles, source, inputs=[source])
    assert source.read_text() == "keep me"


# --- Rhino / OpenNURBS --------------------------------------------------------------------


def read_3dm(path: Path):
    rhino3dm = pytest.importorskip("rhino3dm")
    model = rhino3dm.File3dm.Read(str(path))
    assert model is not None
    return rhino3dm, model, {obj.Attributes.Name: obj for obj in model.Objects}


@pytest.mark.parametrize("rational", [True, False])
def test_3dm_sweep_surface_and_trajectories_read_back_exactly(tmp_path: Path, rational: bool) -> None:
    pytest.importorskip("rhino3dm")
    rng = np.random.default_rng(5)
    motion = random_motion(5, degree=3, n=7, domain=(0.25, 2.0))
    if rational:
        profile = NurbsCurve.circle(0.8, center=(0.2, -0.1, 0.3))
    else:
        profile = NurbsCurve(rng.normal(size=(6, 3)), None, clamped_knots(rng, 6, 2, -1.0, 1.0), 2)
    surface = sweep(motion, profile)
    points = rng.normal(size=(4, 3))
    curves = trajectory_curves(motion, points)
    path = export_3dm(tmp_path / "sweep.3dm", surface=surface, curves=curves + (profile,), info=INFO)
    _, _model, objects = read_3dm(path)
    assert sorted(objects) == ["sweep surface"] + [f"trajectory {k}" for k in range(5)]

    srf = objects["sweep surface"].Geometry
    assert srf.IsValid and srf.IsRational == rational
    assert (srf.Degree(0), srf.Degree(1)) == (surface.degree_u, surface.degree_t)
    assert (srf.Points.CountU, srf.Points.CountV) == surface.control_points.shape[:2]
    np.testing.assert_array_equal(list(srf.KnotsU), surface.knots_u[1:-1])
    np.testing.assert_array_equal(list(srf.KnotsV), surface.knots_t[1:-1])
    u = rng.uniform(*surface.domain_u, 200)
    t = rng.uniform(*surface.domain_t, 200)
    theirs = np.array([[p.X, p.Y, p.Z] for p in (srf.PointAt(a, b) for a, b in zip(u, t))])
    ours = surface(u, t)
    np.testing.assert_allclose(theirs, ours, rtol=0, atol=1e-12 * np.abs(ours).max())

    for k in range(len(curves)):
        crv = objects[f"trajectory {k}"].Geometry
        assert crv.IsValid and not crv.IsRational and crv.Degree == motion.degree
        np.testing.assert_array_equal(list(crv.Knots), motion.knots[1:-1])
        theirs = np.array([[p.X, p.Y, p.Z] for p in (crv.PointAt(x) for x in t)])
        np.testing.assert_allclose(
            theirs, motion.apply(points[k : k + 1], t)[:, 0], rtol=0, atol=1e-12 * np.abs(theirs).max()
        )
    crv = objects["trajectory 4"].Geometry  # the profile itself, rational or not
    assert crv.IsRational == rational
    uu = rng.uniform(*profile.domain, 50)
    theirs = np.array([[p.X, p.Y, p.Z] for p in (crv.PointAt(x) for x in uu)])
    np.testing.assert_allclose(theirs, profile(uu), rtol=0, atol=1e-14)
    if rational:
        assert crv.IsCircle()


def test_3dm_metadata_and_planar_lift(tmp_path: Path) -> None:
    pytest.importorskip("rhino3dm")
    motion = random_motion(6, dim=2)
    surface = sweep(motion, NurbsCurve.circle(1.0))
    path = export_3dm(tmp_path / "flat.3dm", surface=surface, curves=trajectory_curves(motion, [[1.0, 2.0]]), info=INFO)
    _, model, objects = read_3dm(path)
    assert model.ApplicationName == "affmotion" and f"affmotion {__version__}" in model.ApplicationDetails
    meta = json.loads(model.Strings["affmotion"])
    assert meta["affmotion"] == __version__ and meta["value"] == 0.125 and meta["times"] == [0.0, 1.0]
    assert json.loads(objects["sweep surface"].Attributes.GetUserString("affmotion")) == meta
    srf = objects["sweep surface"].Geometry
    rng = np.random.default_rng(6)
    u, t = rng.uniform(0, 1, 50), rng.uniform(*motion.domain, 50)
    theirs = np.array([[p.X, p.Y, p.Z] for p in (srf.PointAt(a, b) for a, b in zip(u, t))])
    np.testing.assert_allclose(theirs[:, :2], surface(u, t), rtol=0, atol=1e-12 * np.abs(theirs).max())
    assert np.all(theirs[:, 2] == 0)


def test_3dm_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    surface = sweep(random_motion(7), NurbsCurve.circle(1.0))
    with pytest.raises(ValueError, match="Nothing to write"):
        export_3dm(tmp_path / "x.3dm")
    with pytest.raises(ValueError, match=r"use \.3dm"):
        export_3dm(tmp_path / "x.igs", surface=surface)
    with pytest.raises(ValueError, match="`motion` to be an AffineSplineMotion"):
        trajectory_curves(rigidify(random_motion(7)), [[0.0, 0, 0]])
    monkeypatch.setitem(sys.modules, "rhino3dm", None)
    with pytest.raises(ImportError, match=r"pip install 'affmotion\[rhino\]'"):
        export_3dm(tmp_path / "x.3dm", surface=surface)
    assert not (tmp_path / "x.3dm").exists()


# --- USD ----------------------------------------------------------------------------------


def open_usd(path: Path):
    Usd = pytest.importorskip("pxr.Usd")
    from pxr import UsdGeom

    stage = Usd.Stage.Open(str(path))
    assert stage is not None
    return Usd, UsdGeom, stage


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.mark.parametrize("suffix", [".usda", ".usdc", ".usd"])
def test_usd_affine_transform_matches_motion(tmp_path: Path, suffix: str) -> None:
    pytest.importorskip("pxr.Usd")
    motion = random_motion(8, domain=(0.5, 2.0))
    vertices, triangles = cube()
    fps = 10.0
    path = export_usd(motion, vertices, triangles, tmp_path / f"m{suffix}", fps=fps, info=INFO)
    Usd, UsdGeom, stage = open_usd(path)
    assert stage.GetTimeCodesPerSecond() == fps and stage.GetFramesPerSecond() == fps
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == 15
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    prim = stage.GetPrimAtPath("/affmotion/motion")
    xform = UsdGeom.Xformable(prim)
    op = xform.GetOrderedXformOps()
    assert [o.GetOpName() for o in op] == ["xformOp:transform"]
    samples = op[0].GetAttr().GetTimeSamples()
    assert samples == list(range(16))
    for frame in samples:
        theirs = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(frame)))
        ours = motion(0.5 + frame / fps).T  # USD: row vectors
        assert relative_error(theirs, ours) <= 1e-12, frame
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/affmotion/motion/object"))
    np.testing.assert_allclose(np.array(mesh.GetPointsAttr().Get()), vertices, rtol=1e-7)
    np.testing.assert_array_equal(np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), triangles)
    assert set(np.array(mesh.GetFaceVertexCountsAttr().Get()).tolist()) == {3}
    data = stage.GetRootLayer().customLayerData["affmotion"]
    assert data["version"] == __version__ and data["motion"] == "affine"
    assert json.loads(data["info"])["objective"] == "Rigidity(order=2)"
    assert f"affmotion {__version__}" in stage.GetRootLayer().documentation


def test_usd_fractional_last_frame_and_planar_motion(tmp_path: Path) -> None:
    pytest.importorskip("pxr.Usd")
    motion = random_motion(9, dim=2, domain=(0.0, 1.07))
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    path = export_usd(motion, square, [[0, 1, 2], [0, 2, 3]], tmp_path / "flat.usda", fps=20)
    Usd, UsdGeom, stage = open_usd(path)
    xform = UsdGeom.Xformable(stage.GetPrimAtPath("/affmotion/motion"))
    samples = xform.GetOrderedXformOps()[0].GetAttr().GetTimeSamples()
    assert (
        samples[:-1] == list(range(22)) and samples[-1] == pytest.approx(21.4) and stage.GetEndTimeCode() == samples[-1]
    )
    frames, times = frame_times(motion.domain, 20)
    for frame, t in zip(frames, times):
        m = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(frame))).T
        h = motion(t)
        assert relative_error(m[np.ix_([0, 1, 3], [0, 1, 3])], h) <= 1e-12
        np.testing.assert_array_equal(m[2], [0, 0, 1, 0])
        np.testing.assert_array_equal(m[:, 2], [0, 0, 1, 0])


def test_usd_rigid_translate_orient(tmp_path: Path) -> None:
    pytest.importorskip("pxr.Usd")
    ex = examples.get("fig7")
    motion = minimize_distortion(ex.keyframes, ex.objective, **ex.options).motion
    vertices, triangles = ex.shape.mesh()
    path = export_usd(motion, vertices, triangles, tmp_path / "rigid.usdc", fps=24, rigid=True, info=INFO)
    Usd, UsdGeom, stage = open_usd(path)
    xform = UsdGeom.Xformable(stage.GetPrimAtPath("/affmotion/motion"))
    assert [o.GetOpName() for o in xform.GetOrderedXformOps()] == ["xformOp:translate", "xformOp:orient"]
    assert all(o.GetPrecision() == UsdGeom.XformOp.PrecisionDouble for o in xform.GetOrderedXformOps())
    rigid = rigidify(motion)
    frames, times = frame_times(motion.domain, 24)
    for frame, t in zip(frames, times):
        theirs = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(frame)))
        assert relative_error(theirs, rigid(t).T) <= 1e-12, frame
    assert stage.GetRootLayer().customLayerData["affmotion"]["motion"] == "rigidified"


def test_usd_passes_usd_validators(tmp_path: Path) -> None:
    pytest.importorskip("pxr.Usd")
    validation = pytest.importorskip("pxr.UsdValidation")
    vertices, triangles = cube()
    path = export_usd(random_motion(10), vertices, triangles, tmp_path / "v.usda")
    _, _, stage = open_usd(path)
    registry = validation.ValidationRegistry()
    errors = validation.ValidationContext(registry.GetOrLoadAllValidators()).Validate(stage)
    assert [(e.GetName(), e.GetMessage()) for e in errors] == []


def test_usd_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    vertices, triangles = cube()
    flip = AffineSplineMotion.bezier([np.eye(4)[:3], np.diag([1.0, 1.0, -1.0, 1.0])[:3]])  # det A(1/2) = 0
    with pytest.raises(ValueError, match=r"Cannot rigidify at t = 0\.5"):
        export_usd(flip, vertices, triangles, tmp_path / "x.usda", fps=4, rigid=True)
    with pytest.raises(ValueError, match=r"use \.usda, \.usdc, \.usd"):
        export_usd(flip, vertices, triangles, tmp_path / "x.usdz")
    with pytest.raises(ValueError, match="to be a motion"):
        export_usd(object(), vertices, triangles, tmp_path / "x.usda")
    monkeypatch.setitem(sys.modules, "pxr.Usd", None)
    with pytest.raises(ImportError, match=r"pip install 'affmotion\[usd\]'"):
        export_usd(flip, vertices, triangles, tmp_path / "x.usda")


# --- glTF ---------------------------------------------------------------------------------


def read_gltf(path: Path):
    pygltflib = pytest.importorskip("pygltflib")
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    if blob is None:  # .gltf: the buffer is a data URI
        import base64

        blob = base64.b64decode(gltf.buffers[0].uri.split(",", 1)[1])
    sizes = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}
    kinds = {pygltflib.FLOAT: "<f4", pygltflib.UNSIGNED_INT: "<u4"}

    def accessor(index: int) -> np.ndarray:
        a = gltf.accessors[index]
        view = gltf.bufferViews[a.bufferView]
        start = (view.byteOffset or 0) + (a.byteOffset or 0)
        data = np.frombuffer(blob, dtype=kinds[a.componentType], count=a.count * sizes[a.type], offset=start)
        return data.reshape(a.count, sizes[a.type]) if sizes[a.type] > 1 else data

    return gltf, accessor


def channels(gltf, accessor) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    (animation,) = gltf.animations
    out, times = {}, None
    for channel in animation.channels:
        sampler = animation.samplers[channel.sampler]
        assert channel.target.node == 0 and sampler.interpolation == "LINEAR"
        t = accessor(sampler.input)
        assert times is None or np.array_equal(times, t)
        times = t
        out[channel.target.path] = accessor(sampler.output)
    return times, out


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_rigid_animation(tmp_path: Path, suffix: str) -> None:
    pytest.importorskip("pygltflib")
    motion = random_motion(11, domain=(1.0, 2.25))
    vertices, triangles = cube()
    path = export_gltf(motion, vertices, triangles, tmp_path / f"r{suffix}", fps=12, info=INFO)
    gltf, accessor = read_gltf(path)
    assert gltf.asset.version == "2.0" and gltf.asset.generator == f"affmotion {__version__}"
    assert gltf.asset.extras["affmotion"] == __version__ and gltf.asset.extras["value"] == 0.125
    node = gltf.nodes[gltf.scenes[gltf.scene].nodes[0]]
    assert node.mesh == 0
    primitive = gltf.meshes[node.mesh].primitives[0]
    np.testing.assert_array_equal(accessor(primitive.attributes.POSITION), vertices.astype(np.float32))
    np.testing.assert_array_equal(accessor(primitive.indices).reshape(-1, 3), triangles)

    times, values = channels(gltf, accessor)
    assert sorted(values) == ["rotation", "translation"]
    frames, t = frame_times(motion.domain, 12)
    np.testing.assert_allclose(times, frames / 12, rtol=1e-7)
    rigid = rigidify(motion)
    expected = rigid(t)
    np.testing.assert_allclose(
        values["translation"], expected[:, :3, 3], rtol=1e-6, atol=1e-6 * np.abs(expected[:, :3, 3]).max()
    )
    q = values["rotation"].astype(float)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0)  # no sign flips between samples
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), expected[:, :3, :3], atol=1e-6)
    assert node.translation == pytest.approx(values["translation"][0].tolist())


def test_gltf_affine_mode_without_shear(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    # A(t) = R diag(s(t)): a rotation times a scaling that passes through a reflection-free
    # range; columns stay orthogonal, so translation/rotation/scale is exact.
    rot = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    control = [
        np.c_[rot @ np.diag(s), v]
        for s, v in (([1, 1, 1], [0, 0, 0]), ([2, 0.5, 1.5], [1, 2, 3]), ([0.7, 1.2, 3.0], [2, 0, 1]))
    ]
    motion = AffineSplineMotion.bezier(control)
    vertices, triangles = cube()
    gltf, accessor = read_gltf(
        export_gltf(motion, vertices, triangles, tmp_path / "a.glb", fps=8, mode="affine", info=INFO)
    )
    _times, values = channels(gltf, accessor)
    assert sorted(values) == ["rotation", "scale", "translation"]
    _, t = frame_times(motion.domain, 8)
    rs = Rotation.from_quat(values["rotation"].astype(float)).as_matrix() * values["scale"].astype(float)[:, None, :]
    np.testing.assert_allclose(rs, motion.linear(t), rtol=0, atol=1e-6 * np.abs(motion.linear(t)).max())
    np.testing.assert_allclose(values["translation"], motion.translation(t), rtol=1e-6, atol=1e-6)
    assert gltf.asset.extras["motion"].startswith("affine")


def test_gltf_affine_reflection_is_a_negative_scale(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    mirror = np.diag([1.0, 1.0, -1.0])
    motion = AffineSplineMotion.bezier([np.c_[mirror, [0, 0, 0]], np.c_[2 * mirror, [1, 0, 0]]])
    gltf, accessor = read_gltf(export_gltf(motion, *cube(), tmp_path / "m.glb", fps=4, mode="affine"))
    _, values = channels(gltf, accessor)
    assert np.all(values["scale"][:, 2] < 0)
    _, t = frame_times(motion.domain, 4)
    rs = Rotation.from_quat(values["rotation"].astype(float)).as_matrix() * values["scale"].astype(float)[:, None, :]
    np.testing.assert_allclose(rs, motion.linear(t), atol=1e-6)


def test_gltf_refuses_shear_naming_the_time(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    shear = np.array([[1.0, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]])
    motion = AffineSplineMotion.bezier([np.eye(4)[:3], shear])
    with pytest.raises(ComputationError, match=r"shear at t = 0\.25: columns 0 and 1 .* mode='rigid'"):
        export_gltf(motion, *cube(), tmp_path / "s.glb", fps=4, mode="affine")
    assert not (tmp_path / "s.glb").exists()
    path = export_gltf(motion, *cube(), tmp_path / "s.glb", fps=4, mode="rigid")  # rigidified: fine
    assert path.exists()


def test_gltf_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    motion = random_motion(12)
    with pytest.raises(ValueError, match="`mode` to be one of 'rigid', 'affine'"):
        export_gltf(motion, *cube(), tmp_path / "x.glb", mode="matrix")
    with pytest.raises(ValueError, match=r"use \.glb, \.gltf"):
        export_gltf(motion, *cube(), tmp_path / "x.fbx")
    flip = AffineSplineMotion.bezier([np.eye(4)[:3], np.diag([1.0, -1.0, 1.0, 1.0])[:3]])
    with pytest.raises(ValueError, match=r"Cannot rigidify at t = 0\.5"):
        export_gltf(flip, *cube(), tmp_path / "x.glb", fps=2)
    with pytest.raises(ComputationError, match=r"singular at t = 0\.5"):
        export_gltf(flip, *cube(), tmp_path / "x.glb", fps=2, mode="affine")
    monkeypatch.setitem(sys.modules, "pygltflib", None)
    with pytest.raises(ImportError, match=r"pip install 'affmotion\[gltf\]'"):
        export_gltf(motion, *cube(), tmp_path / "x.glb")


# --- deprecated shape adapters and the demo's set of files -------------------------------


def test_deprecated_shape_adapters() -> None:
    # Moved to affmotion.shapes.Shape.mesh and .profile (tests in test_shapes.py).
    k = Shape.primitive("letter_k")
    with pytest.warns(DeprecationWarning, match=r"shape\.mesh\(width\)"):
        vertices, triangles = shape_mesh(k)
    np.testing.assert_array_equal(vertices, k.mesh()[0])
    np.testing.assert_array_equal(triangles, k.mesh()[1])
    with pytest.warns(DeprecationWarning, match=r"shape\.profile\(\)"):
        profile = shape_profile(k)
    np.testing.assert_array_equal(profile.control_points, k.profile().control_points)
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="`shape`"):
        shape_mesh("cube")


def test_deprecated_export_bundle_is_the_demo_one() -> None:
    import affmotion.export

    with pytest.warns(DeprecationWarning, match=r"affmotion\.demo\.export_bundle"):
        moved = affmotion.export.export_bundle
    assert moved is export_bundle
    with pytest.raises(AttributeError, match="no attribute 'export_bundles'"):
        affmotion.export.export_bundles


@pytest.mark.parametrize("name", ["fig1", "fig4"])
def test_export_bundle_writes_one_of_each(tmp_path: Path, name: str) -> None:
    for module in ("rhino3dm", "pxr.Usd", "pygltflib"):
        pytest.importorskip(module)
    ex = examples.get(name)
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    info = {"objective": repr(result.objective), "value": result.value}
    written = export_bundle(result.motion, ex.shape, tmp_path, name, info=info)
    assert sorted(written) == ["3dm", "frames", "gltf", "sweep", "usd"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"{name}-sweep.3dm", f"{name}-sweep.obj", f"{name}-frames.obj", f"{name}.usda", f"{name}.glb"]
    )
    _, model, objects = read_3dm(written["3dm"])
    assert "sweep surface" in objects and json.loads(model.Strings["affmotion"])["value"] == result.value
    surface = sweep(result.motion, ex.shape.profile())
    srf = objects["sweep surface"].Geometry
    u, t = np.linspace(*surface.domain_u, 7), np.linspace(*surface.domain_t, 7)
    theirs = np.array([[p.X, p.Y, p.Z] for p in (srf.PointAt(a, b) for a, b in zip(u, t))])
    np.testing.assert_allclose(theirs[:, : ex.keyframes.dim], surface(u, t), rtol=0, atol=1e-12 * np.abs(theirs).max())
    comments, _, _ = parse_obj(written["sweep"])
    assert f"value: {result.value!r}" in comments
    _Usd, UsdGeom, stage = open_usd(written["usd"])
    assert stage.GetPrimAtPath("/affmotion/motion/object").IsA(UsdGeom.Mesh)
    gltf, _ = read_gltf(written["gltf"])
    assert gltf.nodes[0].mesh == 0 and gltf.asset.extras["value"] == result.value


def test_export_file_chooses_by_suffix(tmp_path: Path) -> None:
    ex = examples.get("fig5")
    motion = minimize_distortion(ex.keyframes, ex.objective, **ex.options).motion
    surface = sweep(motion, ex.shape.profile())
    _, v, _ = parse_obj(export_file(motion, ex.shape, tmp_path / "s.obj", nu=5, nt=4))
    np.testing.assert_array_equal(v, surface.mesh(5, 4)[0])
    vertices, _ = ex.shape.mesh()
    _, v, _ = parse_obj(export_file(motion, ex.shape, tmp_path / "f.obj", content="frames", count=3))
    np.testing.assert_allclose(v.reshape(3, -1, 3), motion.apply(vertices, np.linspace(*motion.domain, 3)), atol=1e-14)
    with pytest.raises(ValueError, match=r"Cannot export to \.fbx: use \.3dm, \.obj"):
        export_file(motion, ex.shape, tmp_path / "x.fbx")
    with pytest.raises(ValueError, match="`content` to be one of"):
        export_file(motion, ex.shape, tmp_path / "x.obj", content="both")


def test_glb_read_by_trimesh(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    trimesh = pytest.importorskip("trimesh")
    vertices, triangles = cube()
    path = export_gltf(random_motion(13), vertices, triangles, tmp_path / "c.glb")
    scene = trimesh.load(path, process=False)
    (mesh,) = scene.geometry.values()
    np.testing.assert_array_equal(mesh.vertices, vertices.astype(np.float32))
    np.testing.assert_array_equal(mesh.faces, triangles)


# --- the package --------------------------------------------------------------------------


def test_importing_export_imports_no_optional_package() -> None:
    code = (
        "import sys, affmotion.export; "
        "print([m for m in ('rhino3dm', 'pxr', 'pygltflib') if any(k.split('.')[0] == m for k in sys.modules)])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_export_file_knows_every_writer_suffix(tmp_path: Path) -> None:
    import affmotion.export as export

    assert EXPORT_SUFFIXES == (".3dm", *export.MESH_SUFFIXES, *export.USD_SUFFIXES, *export.GLTF_SUFFIXES)
    assert set(export.__all__) >= {"export_file", "export_mesh", "export_3dm", "export_usd", "export_gltf"}
    ex = examples.get("fig1")
    motion = minimize_distortion(ex.keyframes, ex.objective, **ex.options).motion
    with pytest.raises(ValueError, match="`shape` to be an affmotion.shapes.Shape"):
        export_file(motion, "letter_k", tmp_path / "x.obj")
    with pytest.raises(ValueError, match="Cannot export to a file without suffix"):
        export_file(motion, ex.shape, tmp_path / "x")


def test_rigidifiable_says_whether_the_rigid_exports_can_sample() -> None:
    flip = AffineSplineMotion.bezier([np.eye(4)[:3], np.diag([1.0, -1.0, 1.0, 1.0])[:3]])  # det A(t) <= 0 from t = 1/2
    assert not rigidifiable(flip, fps=2) and not rigidifiable(flip, fps=3)
    half_turn = AffineSplineMotion.bezier([np.eye(4)[:3], np.diag([-1.0, -1.0, 1.0, 1.0])[:3]])  # det A(1/2) = 0
    assert not rigidifiable(half_turn, fps=2) and rigidifiable(half_turn, fps=3)
    for motion, fps in ((flip, 3), (half_turn, 2), (half_turn, 3), (random_motion(14), 24)):
        try:
            rigidify(motion)(frame_times(motion.domain, fps)[1])
        except InputError:
            assert not rigidifiable(motion, fps)
        else:
            assert rigidifiable(motion, fps)
    with pytest.raises(ValueError, match="to be a motion"):
        rigidifiable(object())
