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

from affmotion import AffineSplineMotion, InputError, __version__, examples, minimize_distortion, rigidify
from affmotion.demo import export_bundle
from affmotion.export import (
    EXPORT_SUFFIXES,
    animation_times,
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
    svd_factors,
    trajectory_curves,
)
from affmotion.model.shapes import Shape
from affmotion.model.sweep import NurbsCurve, sweep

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
    # 24 time codes a second (Blender reads them as frames of its default 24 fps scene), samples at fps
    assert stage.GetTimeCodesPerSecond() == 24.0 and stage.GetFramesPerSecond() == fps
    assert stage.GetStartTimeCode() == 0.5 * 24 and stage.GetEndTimeCode() == 2.0 * 24
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    prim = stage.GetPrimAtPath("/affmotion/motion")
    xform = UsdGeom.Xformable(prim)
    op = xform.GetOrderedXformOps()
    assert [o.GetOpName() for o in op] == ["xformOp:transform"]
    samples = np.array(op[0].GetAttr().GetTimeSamples())
    times = frame_times(motion.domain, fps)[1]
    np.testing.assert_allclose(samples, times * 24, rtol=1e-15)
    for code, t in zip(samples, times):
        theirs = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(code)))
        ours = motion(t).T  # USD: row vectors
        assert relative_error(theirs, ours) <= 1e-12, t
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
    samples = np.array(xform.GetOrderedXformOps()[0].GetAttr().GetTimeSamples())
    _, times = frame_times(motion.domain, 20)
    np.testing.assert_allclose(samples, times * 24, rtol=1e-15)  # 24 time codes a second, samples at 20 fps
    assert samples[-1] == pytest.approx(1.07 * 24, rel=1e-15) and stage.GetEndTimeCode() == samples[-1]
    for code, t in zip(samples, times):
        m = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(code))).T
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
    _, times = frame_times(motion.domain, 24)
    for t in times:
        theirs = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(24 * t)))
        assert relative_error(theirs, rigid(t).T) <= 1e-12, t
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


def channels(gltf, accessor) -> tuple[np.ndarray, dict[tuple[int, str], np.ndarray]]:
    """The animation's input times and its outputs keyed by (node, property)."""
    (animation,) = gltf.animations
    out, times = {}, None
    for channel in animation.channels:
        sampler = animation.samplers[channel.sampler]
        assert sampler.interpolation == "LINEAR"
        t = accessor(sampler.input)
        assert times is None or np.array_equal(times, t)
        times = t
        out[(channel.target.node, channel.target.path)] = accessor(sampler.output)
    return times, out


def trs(translation=None, rotation=None, scale=None) -> np.ndarray:
    """The local matrix T R S (4, 4) of a glTF node's properties, as the glTF specification composes them."""
    m = np.eye(4)
    if rotation is not None:
        x, y, z, w = np.asarray(rotation, dtype=float)  # glTF quaternions are (x, y, z, w); written out by hand
        m[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    if scale is not None:
        m[:3, :3] = m[:3, :3] * np.asarray(scale, dtype=float)
    if translation is not None:
        m[:3, 3] = translation
    return m


def world_matrices(gltf, accessor) -> tuple[np.ndarray, np.ndarray]:
    """Sample times and the mesh node's world matrices (F, 4, 4): the local TRS matrices composed root to mesh."""
    times, values = channels(gltf, accessor)
    parent = {child: k for k, node in enumerate(gltf.nodes) for child in (node.children or [])}
    (mesh_node,) = [k for k, node in enumerate(gltf.nodes) if node.mesh is not None]
    chain = [mesh_node]
    while chain[-1] in parent:
        chain.append(parent[chain[-1]])
    out = []
    for i in range(len(times)):
        world = np.eye(4)
        for k in reversed(chain):  # parent · child · grandchild
            node = gltf.nodes[k]
            props = {
                p: values[(k, p)][i] if (k, p) in values else getattr(node, p)
                for p in ("translation", "rotation", "scale")
            }
            world = world @ trs(**props)
        out.append(world)
    return times.astype(float), np.array(out)


Z_TO_Y = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])  # glTF's axes from Z-up ones


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_rigid_animation(tmp_path: Path, suffix: str) -> None:
    pytest.importorskip("pygltflib")
    motion = random_motion(11, domain=(1.0, 2.25))
    vertices, triangles = cube()
    path = export_gltf(motion, vertices, triangles, tmp_path / f"r{suffix}", fps=12, mode="rigid", info=INFO)
    gltf, accessor = read_gltf(path)
    assert gltf.asset.version == "2.0" and gltf.asset.generator == f"affmotion {__version__}"
    assert gltf.asset.extras["affmotion"] == __version__ and gltf.asset.extras["value"] == 0.125
    (node,) = gltf.nodes
    assert node.mesh == 0
    primitive = gltf.meshes[node.mesh].primitives[0]
    c = Z_TO_Y[:3, :3]
    # The cube's vertices split at its edges (a normal per face), each triangle's corners where they were.
    index = accessor(primitive.indices).reshape(-1, 3).astype(int)
    np.testing.assert_array_equal(
        accessor(primitive.attributes.POSITION)[index], (vertices @ c.T)[triangles].astype(np.float32)
    )
    check_normals(accessor(primitive.attributes.POSITION), index, accessor(primitive.attributes.NORMAL))

    times, values = channels(gltf, accessor)
    assert sorted(values) == [(0, "rotation"), (0, "translation")]
    _, t = frame_times(motion.domain, 12)
    np.testing.assert_allclose(times, t, rtol=1e-7)  # seconds = t: from 1.0, not shifted to 0
    expected = Z_TO_Y @ rigidify(motion)(t) @ Z_TO_Y.T
    q = values[(0, "rotation")].astype(float)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0)  # no sign flips between samples
    _, world = world_matrices(gltf, accessor)
    np.testing.assert_allclose(world, expected, rtol=0, atol=1e-6 * np.abs(expected).max())
    assert node.translation == pytest.approx(values[(0, "translation")][0].tolist())


def gltf_motion_error(gltf, accessor, motion, times, basis=Z_TO_Y, scale=1.0) -> float:
    """max |world − s·C M(t) C⁻¹| over the samples, relative to the largest entry."""
    expected = basis @ lift_4(motion(times)) @ basis.T
    expected[:, :3, 3] *= scale
    _, world = world_matrices(gltf, accessor)
    return float(np.abs(world - expected).max() / np.abs(expected).max())


def lift_4(m: np.ndarray) -> np.ndarray:
    if m.shape[-1] == 4:
        return m
    out = np.zeros(m.shape[:-2] + (4, 4))
    out[..., :2, :2], out[..., :2, 3] = m[..., :2, :2], m[..., :2, 2]
    out[..., 2, 2] = out[..., 3, 3] = 1
    return out


@pytest.mark.parametrize("name", ["fig3", "fig4", "fig7"])
def test_gltf_affine_node_chain_is_the_motion_at_every_sample(tmp_path: Path, name: str) -> None:
    # Optimised motions shear (fig3, fig4 by up to 3e-2): the chain rotation U, scale Σ,
    # rotation Vᵀ still holds them, composed by hand from the file's local TRS matrices.
    pytest.importorskip("pygltflib")
    ex = examples.get(name)
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    vertices, triangles = ex.shape.mesh()
    path = export_gltf(result.motion, vertices, triangles, tmp_path / "a.glb", keyframe_times=result.times, info=INFO)
    gltf, accessor = read_gltf(path)
    assert [n.name for n in gltf.nodes] == ["motion", "motion scale", "motion rotation"]
    assert gltf.nodes[0].children == [1] and gltf.nodes[1].children == [2] and gltf.nodes[2].mesh == 0
    times, values = channels(gltf, accessor)
    assert sorted(values) == [(0, "rotation"), (0, "translation"), (1, "scale"), (2, "rotation")]
    expected_times = animation_times(result.motion.domain, 24, 1.0, result.times)
    np.testing.assert_array_equal(times, expected_times.astype(np.float32))
    assert np.all(np.isin(result.times.astype(np.float32), times))  # every keyframe time is a sample
    assert gltf_motion_error(gltf, accessor, result.motion, expected_times) < 5e-7  # float32
    # In Y-up coordinates the mesh's world point is C (M(t) p).
    _, world = world_matrices(gltf, accessor)
    primitive = gltf.meshes[0].primitives[0]
    p = accessor(primitive.attributes.POSITION).astype(float)[accessor(primitive.indices).reshape(-1, 3).astype(int)]
    k = int(np.argmin(np.abs(expected_times - result.times[1])))
    theirs = p @ world[k, :3, :3].T + world[k, :3, 3]
    d = ex.keyframes.dim
    moved = np.c_[result.motion.apply(vertices[:, :d], [result.times[1]])[0], vertices[:, d:]]  # planar: z stays
    np.testing.assert_allclose(theirs, (moved @ Z_TO_Y[:3, :3].T)[triangles], atol=1e-5)
    assert gltf.asset.extras["motion"].startswith("affine")


def test_gltf_affine_reflection_is_one_negative_scale(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    mirror = np.diag([1.0, 1.0, -1.0])
    shear = np.array([[1.0, 0.7, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    motion = AffineSplineMotion.bezier([np.c_[mirror, [0, 0, 0]], np.c_[2 * mirror @ shear, [1, 0, 0]]])
    gltf, accessor = read_gltf(export_gltf(motion, *cube(), tmp_path / "m.glb", fps=4))
    times, values = channels(gltf, accessor)
    assert np.all(np.sum(values[(1, "scale")] < 0, axis=1) == 1)
    assert gltf_motion_error(gltf, accessor, motion, times) < 5e-7


def test_svd_factors_are_rotations_and_continuous() -> None:
    rng = np.random.default_rng(3)
    motion = random_motion(30)
    t = np.linspace(*motion.domain, 200)
    a = motion.linear(t)
    u, sigma, v = svd_factors(a)
    np.testing.assert_allclose(np.einsum("fij,fj,fkj->fik", u, sigma, v), a, atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(u), 1.0) and np.testing.assert_allclose(np.linalg.det(v), 1.0)
    assert np.max(np.abs(np.diff(u, axis=0))) < 1 and np.max(np.abs(np.diff(v, axis=0))) < 1  # no flips
    # A rotation has Σ = I: U and V stay put rather than spin (here U = R, V = I throughout).
    r = Rotation.from_rotvec(rng.normal(size=(50, 3)) * 0.01).as_matrix()
    u, sigma, v = svd_factors(np.cumprod(np.ones(50))[:, None, None] * r)
    np.testing.assert_allclose(sigma, 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("fij,fkj->fik", u, v), r, atol=1e-12)
    assert np.max(np.abs(np.diff(v, axis=0))) < 0.05


def test_gltf_keeps_the_time_offset_and_scales_time(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    motion = random_motion(15, domain=(10.0, 13.0))
    keys = [10.0, 10.52773897, 12.0131, 13.0]
    gltf, accessor = read_gltf(
        export_gltf(motion, *cube(), tmp_path / "t.glb", fps=24, time_scale=0.5, keyframe_times=keys)
    )
    times, _ = channels(gltf, accessor)
    expected = animation_times(motion.domain, 24, 0.5, keys)
    np.testing.assert_array_equal(times, (0.5 * expected).astype(np.float32))  # 5 s to 6.5 s, 12 samples a second
    assert times[0] == 5.0 and times[-1] == 6.5 and np.all(np.isin(np.float32(0.5) * np.float32(keys), times))
    assert gltf_motion_error(gltf, accessor, motion, expected) < 5e-7


def test_gltf_units_and_y_up_input(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    motion = random_motion(16)
    vertices, triangles = cube()
    gltf, accessor = read_gltf(export_gltf(motion, vertices, triangles, tmp_path / "u.glb", units="mm", up="y"))
    times, _ = channels(gltf, accessor)
    primitive = gltf.meshes[0].primitives[0]
    p = accessor(primitive.attributes.POSITION)[accessor(primitive.indices).reshape(-1, 3).astype(int)]
    np.testing.assert_allclose(p, vertices[triangles] * 1e-3, rtol=1e-6)  # metres; Y-up input is not turned
    assert gltf_motion_error(gltf, accessor, motion, times, basis=np.eye(4), scale=1e-3) < 5e-7
    assert gltf.asset.extras["units"].endswith("mm") and "Y-up input" in gltf.asset.extras["axes"]


def test_gltf_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    motion = random_motion(12)
    with pytest.raises(ValueError, match="`mode` to be one of 'affine', 'rigid'"):
        export_gltf(motion, *cube(), tmp_path / "x.glb", mode="matrix")
    with pytest.raises(ValueError, match=r"use \.glb, \.gltf"):
        export_gltf(motion, *cube(), tmp_path / "x.fbx")
    flip = AffineSplineMotion.bezier([np.eye(4)[:3], np.diag([1.0, -1.0, 1.0, 1.0])[:3]])
    with pytest.raises(ValueError, match=r"Cannot rigidify at t = 0\.5"):
        export_gltf(flip, *cube(), tmp_path / "x.glb", fps=2, mode="rigid")
    export_gltf(flip, *cube(), tmp_path / "x.glb", fps=2)  # affine: a zero scale at t = 1/2 is fine
    with pytest.raises(ValueError, match="`up` to be 'z' or 'y'"):
        export_gltf(motion, *cube(), tmp_path / "x.glb", up="x")
    with pytest.raises(ValueError, match="`units` to be one of m, cm, mm"):
        export_gltf(motion, *cube(), tmp_path / "x.glb", units="furlong")
    with pytest.raises(ValueError, match="`time_scale`"):
        export_gltf(motion, *cube(), tmp_path / "x.glb", time_scale=0)
    with pytest.warns(DeprecationWarning, match="shear_tol"):
        export_gltf(motion, *cube(), tmp_path / "x.glb", shear_tol=1e-9)
    monkeypatch.setitem(sys.modules, "pygltflib", None)
    with pytest.raises(ImportError, match=r"pip install 'affmotion\[gltf\]'"):
        export_gltf(motion, *cube(), tmp_path / "x.glb")


# --- deprecated shape adapters and the demo's set of files -------------------------------


def test_deprecated_shape_adapters() -> None:
    # Moved to affmotion.model.shapes.Shape.mesh and .profile (tests in test_shapes.py).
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
    written = export_bundle(result.motion, ex.shape, tmp_path, name, info=info, keyframe_times=result.times)
    planar = ex.shape.dim == 2  # a 3D shape is a mesh: no curves to sweep, its files move the mesh
    assert sorted(written) == ["3dm", "frames", "gltf"] + ["sweep"] * planar + ["usd"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"{name}-sweep.3dm", f"{name}-frames.obj", f"{name}.usda", f"{name}.glb"] + [f"{name}-sweep.obj"] * planar
    )
    _, model, objects = read_3dm(written["3dm"])
    assert json.loads(model.Strings["affmotion"])["value"] == result.value
    if planar:
        surface = sweep(result.motion, ex.shape.curves()[0])
        srf = objects["sweep surface"].Geometry
        u, t = np.linspace(*surface.domain_u, 7), np.linspace(*surface.domain_t, 7)
        theirs = np.array([[p.X, p.Y, p.Z] for p in (srf.PointAt(a, b) for a, b in zip(u, t))])
        np.testing.assert_allclose(theirs[:, :2], surface(u, t), rtol=0, atol=1e-12 * np.abs(theirs).max())
        comments, _, _ = parse_obj(written["sweep"])
        assert f"value: {result.value!r}" in comments
    else:
        assert not any(n.startswith("sweep surface") for n in objects)
        assert sum(n.startswith("object at t = ") for n in objects) == 9
    _Usd, UsdGeom, stage = open_usd(written["usd"])
    assert stage.GetPrimAtPath("/affmotion/motion/object").IsA(UsdGeom.Mesh)
    gltf, _ = read_gltf(written["gltf"])
    assert gltf.nodes[2].mesh == 0 and gltf.asset.extras["value"] == result.value


def test_export_file_chooses_by_suffix(tmp_path: Path) -> None:
    ex = examples.get("fig5")
    motion = minimize_distortion(ex.keyframes, ex.objective, **ex.options).motion
    circle = NurbsCurve.circle(0.3, (0.0, 0.0, 0.1))
    surface = sweep(motion, circle)
    _, v, _ = parse_obj(export_file(motion, ex.shape, tmp_path / "s.obj", profile=circle, nu=5, nt=4))
    np.testing.assert_array_equal(v, surface.mesh(5, 4)[0])
    vertices, _ = ex.shape.mesh()
    for kwargs in ({"content": "frames"}, {}):  # the cube has no curves: by default its mesh moves
        comments, v, _ = parse_obj(export_file(motion, ex.shape, tmp_path / "f.obj", count=3, **kwargs))
        moved = motion.apply(vertices, np.linspace(*motion.domain, 3))
        np.testing.assert_allclose(v.reshape(3, -1, 3), moved, atol=1e-14)
        assert "units: m" in comments and "up: z" in comments
    with pytest.raises(ValueError, match="no curves to sweep: give a `profile`"):
        export_file(motion, ex.shape, tmp_path / "x.obj", content="sweep")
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
    corners = (vertices @ Z_TO_Y[:3, :3].T)[triangles].astype(np.float32)  # Y-up
    np.testing.assert_array_equal(mesh.vertices[mesh.faces], corners)
    # trimesh reads the file's normals: one per face of the cube, each its face's own.
    np.testing.assert_allclose(
        mesh.vertex_normals[mesh.faces], np.repeat(mesh.face_normals[:, None], 3, axis=1), atol=1e-6
    )


def check_normals(positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray) -> None:
    """Unit normals, each on the outside of every triangle that uses its vertex (within 60° of its face)."""
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    p = positions.astype(float)[triangles]
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    assert np.all(np.einsum("fj,fcj->fc", face, normals[triangles]) >= np.cos(np.radians(60)) - 1e-6)


def test_gltf_normals_smooth_a_sphere_and_split_a_cube(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    sphere = Shape.primitive("sphere")
    v, f = np.array(sphere.vertices), np.array(sphere.triangles)
    gltf, accessor = read_gltf(export_gltf(random_motion(2), v, f, tmp_path / "s.glb", up="y"))
    primitive = gltf.meshes[0].primitives[0]
    positions, normals = accessor(primitive.attributes.POSITION), accessor(primitive.attributes.NORMAL)
    index = accessor(primitive.indices).reshape(-1, 3).astype(int)
    assert len(positions) == len(v)  # smooth: no vertex split
    check_normals(positions, index, normals)
    radial = positions / np.linalg.norm(positions, axis=1, keepdims=True)  # the sphere's own normal
    assert np.min(np.einsum("ij,ij->i", radial, normals)) > np.cos(np.radians(10))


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
    with pytest.raises(ValueError, match="`shape` to be an affmotion.model.shapes.Shape"):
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


# --- issue 12: units, time, every curve, the exact sweep in USD ---------------------------


@pytest.mark.parametrize("units", ["m", "mm", "in"])
def test_every_exporter_writes_its_units(tmp_path: Path, units: str) -> None:
    for module in ("rhino3dm", "pxr.Usd", "pygltflib"):
        pytest.importorskip(module)
    rhino3dm = pytest.importorskip("rhino3dm")
    ex = examples.get("fig3")
    motion = minimize_distortion(ex.keyframes, ex.objective, **ex.options).motion
    model = rhino3dm.File3dm.Read(str(export_file(motion, ex.shape, tmp_path / "u.3dm", units=units)))
    names = {"m": "Meters", "mm": "Millimeters", "in": "Inches"}
    assert model.Settings.ModelUnitSystem == getattr(rhino3dm.UnitSystem, names[units])
    _, UsdGeom, stage = open_usd(export_file(motion, ex.shape, tmp_path / "u.usda", units=units))
    assert UsdGeom.GetStageMetersPerUnit(stage) == {"m": 1.0, "mm": 0.001, "in": 0.0254}[units]
    gltf, accessor = read_gltf(export_file(motion, ex.shape, tmp_path / "u.glb", units=units))
    vertices, triangles = ex.shape.mesh()
    scale = {"m": 1.0, "mm": 0.001, "in": 0.0254}[units]
    primitive = gltf.meshes[0].primitives[0]
    index = accessor(primitive.indices).reshape(-1, 3).astype(int)
    np.testing.assert_allclose(
        accessor(primitive.attributes.POSITION)[index], (scale * vertices @ Z_TO_Y[:3, :3].T)[triangles], atol=1e-7
    )
    comments, _, _ = parse_obj(export_file(motion, ex.shape, tmp_path / "u.obj", units=units, nu=3, nt=3))
    assert f"units: {units}" in comments


def test_usd_time_codes_are_the_keyframe_times(tmp_path: Path) -> None:
    # Keyframes at t = 10..13, 0.5 s per unit of t, 24 fps: they play from 5 s to 6.5 s, frames 120..156
    # (not time codes 0..72), each keyframe time a sample of its own.
    pytest.importorskip("pxr.Usd")
    motion = random_motion(17, domain=(10.0, 13.0))
    keys = np.array([10.0, 10.52773897, 11.61361732, 12.16806127, 13.0])
    path = export_usd(motion, *cube(), tmp_path / "k.usda", fps=24, time_scale=0.5, keyframe_times=keys)
    Usd, UsdGeom, stage = open_usd(path)
    assert stage.GetStartTimeCode() == 120.0 and stage.GetEndTimeCode() == 156.0
    assert stage.GetTimeCodesPerSecond() == 24.0 and stage.GetFramesPerSecond() == 24.0
    xform = UsdGeom.Xformable(stage.GetPrimAtPath("/affmotion/motion"))
    samples = np.array(xform.GetOrderedXformOps()[0].GetAttr().GetTimeSamples())
    seconds = samples / stage.GetTimeCodesPerSecond()
    np.testing.assert_allclose(seconds, 0.5 * animation_times(motion.domain, 24, 0.5, keys), rtol=1e-15)
    codes = keys * 12.0  # 24 frames a second, half a second per unit of t
    assert np.all(np.isin(codes, samples))
    assert np.allclose(np.diff(samples[~np.isin(samples, codes)])[:3], 1.0)  # a sample every frame
    for t, code in zip(keys, codes):
        theirs = np.array(xform.ComputeLocalToWorldTransform(Usd.TimeCode(float(code)))).T
        np.testing.assert_allclose(theirs, motion(t), rtol=0, atol=1e-13 * np.abs(motion(t)).max())


def test_animation_times_hold_every_keyframe_time_exactly() -> None:
    keys = [0.0, 0.52773897, 2.61361732, 2.6251, 3.16806127, 4.0]
    times = animation_times((0.0, 4.0), 24, 1.0, keys)
    assert np.all(np.isin(keys, times)) and np.all(np.diff(times) > 0)
    grid = frame_times((0.0, 4.0), 24)[1]
    assert set(times) - set(keys) <= set(grid) and len(times) >= len(grid)
    assert np.min(np.diff(times)) > 1e-3 / 24
    np.testing.assert_array_equal(animation_times((0.0, 4.0), 24), grid)  # without keyframes: the frame grid


def test_sweeps_sweep_every_curve_of_the_object(tmp_path: Path) -> None:
    rhino3dm = pytest.importorskip("rhino3dm")
    ex = examples.get("fig3")  # eight ellipses: eight surfaces, not one
    motion = minimize_distortion(ex.keyframes, ex.objective, **ex.options).motion
    curves = ex.shape.curves()
    assert len(curves) == 8
    model = rhino3dm.File3dm.Read(str(export_file(motion, ex.shape, tmp_path / "r.3dm")))
    objects = {o.Attributes.Name: o.Geometry for o in model.Objects}
    rng = np.random.default_rng(18)
    for k, curve in enumerate(curves):
        srf = objects[f"sweep surface {k}"]
        u, t = rng.uniform(*curve.domain, 20), rng.uniform(*motion.domain, 20)
        theirs = np.array([[p.X, p.Y, p.Z] for p in (srf.PointAt(a, b) for a, b in zip(u, t))])
        ours = np.array([motion.apply(curve(a)[None], [b])[0, 0] for a, b in zip(u, t)])  # v(t) + A(t) C(u)
        np.testing.assert_allclose(theirs[:, :2], ours, atol=1e-12)
    _, v, f = parse_obj(export_file(motion, ex.shape, tmp_path / "s.obj", nu=4, nt=3))
    assert len(v) == 8 * 4 * 3 and len(f) == 8 * 2 * 3 * 2
    cube_ex = examples.get("fig5")  # a mesh: the moving mesh, not a tube through the bounding box
    cube_motion = minimize_distortion(cube_ex.keyframes, cube_ex.objective, **cube_ex.options).motion
    model = rhino3dm.File3dm.Read(str(export_file(cube_motion, cube_ex.shape, tmp_path / "c.3dm", count=4)))
    kinds = sorted({o.Attributes.Name.rsplit(" ", 1)[0].split(" at ")[0] for o in model.Objects})
    assert kinds == ["object", "trajectory"]
    meshes = [o.Geometry for o in model.Objects if o.Attributes.Name.startswith("object at")]
    t = np.linspace(*cube_motion.domain, 4)
    vertices, _ = cube_ex.shape.mesh()
    for mesh, moved in zip(meshes, cube_motion.apply(vertices, t)):
        theirs = np.array([[p.X, p.Y, p.Z] for p in mesh.Vertices])
        np.testing.assert_allclose(theirs, moved, atol=1e-6)  # rhino3dm meshes keep float vertices
    # A profile given explicitly is swept instead.
    circle = NurbsCurve.circle(0.2, (0.0, 0.0, 0.5))
    model = rhino3dm.File3dm.Read(str(export_file(cube_motion, cube_ex.shape, tmp_path / "p.3dm", profile=circle)))
    assert "sweep surface" in {o.Attributes.Name for o in model.Objects}


def test_3dm_y_up_input_is_turned_to_z_up(tmp_path: Path) -> None:
    rhino3dm = pytest.importorskip("rhino3dm")
    curve = NurbsCurve(np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]]), None, [0, 0, 1, 1], 1)
    model = rhino3dm.File3dm.Read(str(export_3dm(tmp_path / "y.3dm", curves=[curve], up="y")))
    (obj,) = model.Objects
    p = obj.Geometry.PointAt(1.0)
    assert (p.X, p.Y, p.Z) == (0.0, 0.0, 2.0)  # up is up


def de_boor_surface(knots_u, p, knots_v, q, homogeneous, u, v) -> np.ndarray:
    """A tensor-product NURBS surface point, evaluated with scipy's BSpline (no affmotion code)."""
    from scipy.interpolate import BSpline

    n_u, n_v, c = homogeneous.shape
    along_u = BSpline(knots_u, homogeneous.reshape(n_u, n_v * c), p)(u).reshape(n_v, c)
    h = BSpline(knots_v, along_u, q)(v)
    return h[:3] / h[3]


def test_usd_holds_the_exact_sweeps_and_trajectories(tmp_path: Path) -> None:
    pytest.importorskip("pxr.Usd")
    from scipy.interpolate import BSpline

    ex = examples.get("fig3")
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    motion = result.motion
    profile = NurbsCurve.circle(0.3, (0.1, 0.0))  # rational: weights read back too
    path = export_file(motion, ex.shape, tmp_path / "x.usda", profile=[profile, ex.shape.curves()[0]])
    _, UsdGeom, stage = open_usd(path)
    rng = np.random.default_rng(19)
    for k, curve in enumerate([profile, ex.shape.curves()[0]]):
        surface = sweep(motion, curve)
        patch = UsdGeom.NurbsPatch(stage.GetPrimAtPath(f"/affmotion/sweep_{k}"))
        n_u, n_v = patch.GetUVertexCountAttr().Get(), patch.GetVVertexCountAttr().Get()
        p, q = patch.GetUOrderAttr().Get() - 1, patch.GetVOrderAttr().Get() - 1
        knots_u, knots_v = np.array(patch.GetUKnotsAttr().Get()), np.array(patch.GetVKnotsAttr().Get())
        assert (p, q) == (surface.degree_u, surface.degree_t)
        np.testing.assert_array_equal(knots_u, surface.knots_u)
        np.testing.assert_array_equal(knots_v, surface.knots_t)
        assert tuple(patch.GetVRangeAttr().Get()) == motion.domain
        points = np.array(patch.GetPointsAttr().Get(), dtype=float).reshape(n_v, n_u, 3)  # u varies fastest
        weights = patch.GetPointWeightsAttr().Get()
        w = np.ones((n_v, n_u)) if weights is None else np.array(weights).reshape(n_v, n_u)
        assert (weights is not None) == curve.rational
        homogeneous = np.swapaxes(np.concatenate([points * w[..., None], w[..., None]], axis=-1), 0, 1)
        u, t = rng.uniform(*surface.domain_u, 30), rng.uniform(*surface.domain_t, 30)
        theirs = np.array([de_boor_surface(knots_u, p, knots_v, q, homogeneous, a, b) for a, b in zip(u, t)])
        ours = surface(u, t)
        np.testing.assert_allclose(theirs[:, :2], ours, rtol=0, atol=1e-6 * np.abs(ours).max())  # float3 points
        assert np.all(theirs[:, 2] == 0)
    trajectories = UsdGeom.NurbsCurves(stage.GetPrimAtPath("/affmotion/trajectories"))
    counts = np.array(trajectories.GetCurveVertexCountsAttr().Get())
    orders = np.array(trajectories.GetOrderAttr().Get())
    knots = np.array(trajectories.GetKnotsAttr().Get())
    points = np.array(trajectories.GetPointsAttr().Get(), dtype=float)
    chosen = ex.shape.trajectory_points()
    assert len(counts) == len(chosen)
    t = np.linspace(*motion.domain, 11)
    k0 = p0 = 0
    for count, order, x in zip(counts, orders, chosen):
        curve = BSpline(knots[k0 : k0 + count + order], points[p0 : p0 + count], order - 1)
        np.testing.assert_allclose(curve(t)[:, :2], motion.apply(x[None], t)[:, 0], atol=1e-6)
        k0, p0 = k0 + count + order, p0 + count


def test_3dm_layers_hold_sweeps_trajectories_frames_and_keyframes(tmp_path: Path) -> None:
    rhino3dm = pytest.importorskip("rhino3dm")
    ex = examples.get("fig3")
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    path = export_file(result.motion, ex.shape, tmp_path / "k.3dm", keyframe_times=result.times)
    model = rhino3dm.File3dm.Read(str(path))
    layer_of = {o.Attributes.Name: model.Layers[o.Attributes.LayerIndex].Name for o in model.Objects}
    assert sorted({layer.Name for layer in model.Layers}) == ["keyframes", "sweeps", "trajectories"]
    assert all(layer_of[n] == "sweeps" for n in layer_of if n.startswith("sweep surface"))
    assert all(layer_of[n] == "trajectories" for n in layer_of if n.startswith("trajectory"))
    polylines = ex.shape.curves()
    keyed = [o for o in model.Objects if layer_of[o.Attributes.Name] == "keyframes"]
    assert len(keyed) == len(result.times) * len(polylines)
    for obj in keyed:  # the object's polyline vertices moved by M(t_k), read from Rhino's control points
        name = obj.Attributes.Name
        k, j = int(name.split()[1]), int(name.split()[-1])
        points = np.array([[p.X, p.Y] for p in obj.Geometry.Points])
        expected = result.motion.apply(polylines[j].control_points, [result.times[k]])[0]
        np.testing.assert_allclose(points, expected, atol=1e-12)
    # A 3D shape without a profile: the moving mesh on "frames", the mesh at each keyframe on "keyframes".
    cube_path = export_file(random_motion(3), Shape.primitive("cube"), tmp_path / "c.3dm", keyframe_times=[0.0, 1.5])
    cube_model = rhino3dm.File3dm.Read(str(cube_path))
    layers = sorted(cube_model.Layers[o.Attributes.LayerIndex].Name for o in cube_model.Objects)
    assert layers.count("keyframes") == 2 and layers.count("frames") == 9


@pytest.mark.parametrize("kind", ["general", "rigid", "uniform scale", "two equal", "reflection"])
def test_compiled_svd_alignment_matches_the_python_steps(kind: str) -> None:
    import affmotion.export.gltf as gltf_module

    if gltf_module._compiled_alignment() is None:
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(7)
    r = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.2, size=(300, 3)), axis=0)).as_matrix()
    stretch = {
        "general": np.exp(np.cumsum(rng.normal(scale=0.05, size=(300, 1, 3)), axis=0)),
        "rigid": np.ones(3),
        "uniform scale": np.linspace(0.5, 2.0, 300)[:, None, None],
        "two equal": np.array([1.0, 1.0, 1.5]),
        "reflection": np.array([1.0, -1.0, 1.0]),
    }[kind]
    a = r * stretch
    start = (Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix(), np.eye(3))
    compiled = svd_factors(a, start, compiled=True)
    python = svd_factors(a, start, compiled=False)
    for ours, theirs in zip(compiled, python):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
    u, sigma, v = compiled
    np.testing.assert_allclose(np.einsum("fij,fj,fkj->fik", u, sigma, v), a, atol=1e-13)
