"""Files that other tools open: meshes, exact NURBS (.3dm), USD and glTF animation.

=================  =========================================  ==========================
format             what                                       needs
=================  =========================================  ==========================
.obj .ply .stl     a triangle mesh: a swept surface sampled,  nothing (own writers)
                   or the object at sampled instants
.3dm               the sweep surface as an exact              ``affmotion[rhino]``
                   ``NurbsSurface``, point trajectories as    (rhino3dm)
                   exact ``NurbsCurve``\\ s
.usda .usdc .usd   the object mesh under an ``Xform``         ``affmotion[usd]``
                   animated by the full affine matrix (or     (usd-core)
                   the rigidified motion as translate/orient)
.glb .gltf         the object mesh on a node animated by      ``affmotion[gltf]``
                   translation/rotation (rigidified), or      (pygltflib)
                   translation/rotation/scale where the
                   motion has no shear
=================  =========================================  ==========================

Conventions
-----------
- Planar data is lifted to z = 0 (a planar motion acts on z as the identity):
  every file here is three-dimensional.
- For USD and glTF the motion's parameter is time in seconds: frame k is at
  ``t = a + k / fps`` on the domain [a, b], and the end b is always a sample
  (a last, fractional frame when ``(b − a) · fps`` is not a whole number).
  USD time codes are frame numbers (``timeCodesPerSecond = fps``); glTF
  times are the seconds ``t − a``.
- Every file says what made it: the affmotion version and the ``info`` given
  (objective, value, …) — in an OBJ/PLY comment, the STL header, USD
  ``customLayerData`` and ``doc``, glTF ``asset.generator`` and
  ``asset.extras``, and the 3dm application details, document user text and
  each object's user strings.
- Every file is written through :func:`affmotion.io.write_atomic`: atomically,
  and never onto one of the ``inputs``.
- Optional packages are imported when needed; without them the error names
  the ``pip install`` to run.
"""

from __future__ import annotations

import base64
import importlib
import json
import math
import os
import struct
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline
from scipy.spatial.transform import Rotation

from ._affine import apply_rows
from ._validation import check_array, check_choice, check_motion, check_positive_int
from ._version import __version__
from .errors import ComputationError, InputError
from .io import frame_times, write_atomic, write_atomic_with
from .motion import AffineSplineMotion
from .shapes import Shape
from .sweep import NurbsCurve, SweepSurface, _lift, as_profile

__all__ = [
    "GLTF_SUFFIXES",
    "MESH_SUFFIXES",
    "USD_SUFFIXES",
    "export_3dm",
    "export_bundle",
    "export_file",
    "export_frames_mesh",
    "export_gltf",
    "export_mesh",
    "export_sweep_mesh",
    "export_usd",
    "frame_times",
    "shape_mesh",
    "shape_profile",
    "trajectory_curves",
]

MESH_SUFFIXES = (".obj", ".ply", ".stl")
USD_SUFFIXES = (".usda", ".usdc", ".usd")
GLTF_SUFFIXES = (".glb", ".gltf")
_RHINO_VERSION = 7  # the .3dm archive version written: Rhino 7 and later open it

Info = Mapping[str, Any] | None


# --- shared helpers -----------------------------------------------------------------------


def _require(module: str, package: str, extra: str) -> ModuleType:
    """Import an optional dependency, or say which ``pip install`` brings it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(
            f"This export needs the optional package {package!r}: pip install 'affmotion[{extra}]'"
        ) from error


def _jsonable(value: Any) -> Any:
    """A copy made of JSON types only (numpy scalars and arrays become numbers and lists)."""
    return json.loads(json.dumps(value, default=_json_default))


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (tuple, set, frozenset)):
        return list(value)
    return repr(value)


def _metadata(info: Info) -> dict[str, Any]:
    """``{"generator": "affmotion X", "affmotion": X, **info}`` in JSON types."""
    if info is not None and not isinstance(info, Mapping):
        raise InputError(f"Expected `info` to be a mapping (objective, value, …), got {type(info).__name__}.")
    return {"generator": f"affmotion {__version__}", "affmotion": __version__, **_jsonable(dict(info or {}))}


def _comment_lines(info: Info) -> list[str]:
    """One-line comments: who made the file, then ``key: value`` for each entry of ``info``."""
    meta = _metadata(info)
    lines = [f"made by affmotion {__version__}"]
    for key, value in meta.items():
        if key in ("generator", "affmotion"):
            continue
        text = value if isinstance(value, str) else json.dumps(value)
        lines.append(" ".join(f"{key}: {text}".split()))  # no newlines inside a comment
    return lines


def _suffix(path: str | os.PathLike, allowed: tuple[str, ...], what: str) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise InputError(f"Cannot write {what} as {suffix or 'a file without suffix'}: use {', '.join(allowed)}.")
    return suffix


def _check_mesh(vertices: ArrayLike, triangles: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 2 or 3) lifted to (V, 3); triangles (F, 3) of valid indices as int64."""
    v = check_array(vertices, "vertices", ndim=2)
    if v.shape[1] not in (2, 3) or v.shape[0] == 0:
        raise InputError(f"Expected `vertices` to have shape (V, 3) or (V, 2) with V >= 1, got {v.shape}.")
    f = np.asarray(triangles)
    if f.ndim != 2 or f.shape[1] != 3 or not (f.size == 0 or np.issubdtype(f.dtype, np.integer)):
        raise InputError(f"Expected `triangles` to be integers of shape (F, 3), got {f.dtype} of shape {f.shape}.")
    f = f.astype(np.int64)
    if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
        raise InputError(
            f"Expected `triangles` to index the {v.shape[0]} vertices, got indices in [{f.min()}, {f.max()}]."
        )
    return _lift(v, 3), f


def _lift_matrices(matrices: np.ndarray) -> np.ndarray:
    """Homogeneous matrices (m, d+1, d+1), d = 2 or 3, as (m, 4, 4); a planar one keeps z."""
    d = matrices.shape[-1] - 1
    if d == 3:
        return matrices
    out = np.zeros(matrices.shape[:-2] + (4, 4))
    out[..., :2, :2] = matrices[..., :2, :2]
    out[..., :2, 3] = matrices[..., :2, 2]
    out[..., 2, 2] = out[..., 3, 3] = 1.0
    return out


def _sample(motion: object, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    frames, times = frame_times(motion.domain, fps)
    return frames, times, _lift_matrices(np.asarray(motion(times), dtype=float))


def _move(motion: object, vertices: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions ``v(t) + A(t) x`` (m, V, 3) of vertices (V, 3); a planar motion keeps z."""
    d = motion.dim
    matrices = _lift_matrices(np.asarray(motion(times), dtype=float).reshape(-1, d + 1, d + 1))
    return apply_rows(matrices[:, :3, :], vertices)


def _rigid_matrices(motion: object, times: np.ndarray) -> np.ndarray:
    """The rigidified motion's homogeneous matrices (m, 4, 4); InputError where det A(t) <= 0."""
    from .rigid import rigidify

    return _lift_matrices(np.asarray(rigidify(motion)(times), dtype=float))


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (m, 3, 3), signs chosen so neighbours are close."""
    q = Rotation.from_matrix(rotations).as_quat()
    if q.shape[0] > 1:
        flips = np.cumprod(np.where(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0, -1.0, 1.0))
        q[1:] *= flips[:, None]
    return q


# --- meshes -------------------------------------------------------------------------------


def _obj_text(vertices: np.ndarray, triangles: np.ndarray, comments: list[str]) -> str:
    lines = [f"# {c}" for c in comments]
    lines += ["v " + " ".join(map(repr, row)) for row in vertices.tolist()]
    lines += ["f " + " ".join(map(str, row)) for row in (triangles + 1).tolist()]
    return "\n".join(lines) + "\n"


def _ply_bytes(vertices: np.ndarray, triangles: np.ndarray, comments: list[str]) -> bytes:
    header = (
        ["ply", "format binary_little_endian 1.0"]
        + [f"comment {c}" for c in comments]
        + [
            f"element vertex {vertices.shape[0]}",
            "property double x",
            "property double y",
            "property double z",
            f"element face {triangles.shape[0]}",
            "property list uchar int vertex_indices",
            "end_header",
        ]
    )
    faces = np.zeros(triangles.shape[0], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = triangles
    return ("\n".join(header) + "\n").encode("ascii", "replace") + vertices.astype("<f8").tobytes() + faces.tobytes()


def _stl_bytes(vertices: np.ndarray, triangles: np.ndarray, comments: list[str]) -> bytes:
    # Binary STL: the 80-byte header must not start with "solid" (that marks ASCII STL).
    header = "; ".join(comments).encode("ascii", "replace")[:80].ljust(80, b" ")
    corners = vertices[triangles]  # (F, 3, 3)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    records = np.zeros(
        triangles.shape[0], dtype=[("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")]
    )
    records["normal"] = normals
    records["corners"] = corners
    return header + struct.pack("<I", triangles.shape[0]) + records.tobytes()


def export_mesh(
    vertices: ArrayLike,
    triangles: ArrayLike,
    path: str | os.PathLike,
    *,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a triangle mesh as OBJ, PLY or STL (chosen by the suffix).

    OBJ is text with every coordinate written by ``repr`` and PLY is binary
    with doubles, so both read back exactly; binary STL stores float32. The
    first lines of OBJ and the comments of PLY say what made the file
    (affmotion version, then each entry of ``info``); STL keeps that in its
    80-byte header, cut to fit.

    Parameters
    ----------
    vertices : array-like, shape (V, 3) or (V, 2)
        Planar vertices are lifted to z = 0.
    triangles : array-like of int, shape (F, 3)
        Vertex indices (from 0), counter-clockwise seen from outside.
    path : path-like
        ``.obj``, ``.ply`` or ``.stl``.
    info : mapping, optional
        How the geometry was made (objective, value, …).
    inputs : iterable of path-like
        Files that must not be overwritten.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        For another suffix, bad shapes or indices out of range, or a path
        that is one of ``inputs``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from affmotion.export import export_mesh
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> path = export_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], folder / "t.obj", info={"value": 0.5})
    >>> lines = path.read_text().splitlines()
    >>> lines[0].startswith("# made by affmotion ")
    True
    >>> for line in lines[1:]:
    ...     print(line)
    # value: 0.5
    v 0.0 0.0 0.0
    v 1.0 0.0 0.0
    v 0.0 1.0 0.0
    f 1 2 3
    """
    suffix = _suffix(path, MESH_SUFFIXES, "a mesh")
    v, f = _check_mesh(vertices, triangles)
    comments = _comment_lines(info)
    if suffix == ".obj":
        data: str | bytes = _obj_text(v, f, comments)
    elif suffix == ".ply":
        data = _ply_bytes(v, f, comments)
    else:
        data = _stl_bytes(v, f, comments)
    return write_atomic(path, data, inputs=inputs)


def export_sweep_mesh(
    surface: SweepSurface,
    path: str | os.PathLike,
    *,
    nu: int = 64,
    nt: int = 64,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a sweep surface sampled on an nu × nt grid (:meth:`SweepSurface.mesh`) as OBJ, PLY or STL.

    Parameters
    ----------
    surface : SweepSurface
    path : path-like
        ``.obj``, ``.ply`` or ``.stl``.
    nu, nt : int, default 64
        Grid points in the profile's parameter u and in t.
    info : mapping, optional
    inputs : iterable of path-like

    Returns
    -------
    Path
    """
    if not isinstance(surface, SweepSurface):
        raise InputError(f"Expected `surface` to be a SweepSurface, got {type(surface).__name__}.")
    _suffix(path, MESH_SUFFIXES, "a mesh")
    vertices, triangles = surface.mesh(nu, nt)
    return export_mesh(vertices, triangles, path, info=info, inputs=inputs)


def export_frames_mesh(
    motion: object,
    vertices: ArrayLike,
    triangles: ArrayLike,
    path: str | os.PathLike,
    *,
    count: int = 9,
    times: ArrayLike | None = None,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write the object at sampled instants as one mesh (the paper's snapshot figures, in 3D).

    Copy k of the object is ``v(t_k) + A(t_k) x`` for its vertices x; its
    vertices are numbered from ``k * V``. The times go into the comments.

    Parameters
    ----------
    motion : object with the motion protocol
        ``motion(t)``, ``domain``, ``dim`` (2 or 3): an AffineSplineMotion, a
        baseline, a rigidified motion, ….
    vertices : array-like, shape (V, 3) or (V, 2)
        The object in its own frame. Planar vertices are lifted to z = 0, and
        a planar motion acts on z as the identity.
    triangles : array-like of int, shape (F, 3)
    path : path-like
        ``.obj``, ``.ply`` or ``.stl``.
    count : int, default 9
        Instants evenly spaced over the domain, ends included (ignored when
        ``times`` is given).
    times : array-like, shape (m,), optional
        The instants.
    info : mapping, optional
    inputs : iterable of path-like

    Returns
    -------
    Path
    """
    check_motion(motion, dims=(2, 3))
    _suffix(path, MESH_SUFFIXES, "a mesh")
    if times is None:
        count = check_positive_int(count, "count", minimum=1)
        times = np.linspace(*motion.domain, count)
    t = check_array(times, "times", ndim=1)
    v, f = _check_mesh(vertices, triangles)
    moved = _move(motion, v, t)
    faces = (f[None] + v.shape[0] * np.arange(t.size)[:, None, None]).reshape(-1, 3)
    info = {**dict(info or {}), "frame_times": t.tolist()}
    return export_mesh(moved.reshape(-1, 3), faces, path, info=info, inputs=inputs)


# --- Rhino / OpenNURBS --------------------------------------------------------------------


def trajectory_curves(motion: AffineSplineMotion, points: ArrayLike) -> tuple[BSpline, ...]:
    """The exact trajectories of object points (paper eq. 7): one B-spline curve per point.

    Parameters
    ----------
    motion : AffineSplineMotion
    points : array-like, shape (N, d)
        In the motion's dimension (planar points under a spatial motion are
        lifted to z = 0).

    Returns
    -------
    tuple of scipy.interpolate.BSpline
        ``motion.trajectory(x)`` for each point x: the motion's knots and
        degree, control points ``v_k + A_k x`` (n, d).

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.export import trajectory_curves
    >>> shift = np.array([[1.0, 0, 2], [0, 1, 0]])
    >>> (curve,) = trajectory_curves(AffineSplineMotion.bezier([np.eye(3)[:2], shift]), [[1.0, 1.0]])
    >>> curve(0.5)
    array([2., 1.])
    """
    if not isinstance(motion, AffineSplineMotion):
        raise InputError(f"Expected `motion` to be an AffineSplineMotion, got {type(motion).__name__}.")
    x = check_array(points, "points", ndim=2)
    d = motion.dim
    if x.shape[1] != d and not (x.shape[1] == 2 and d == 3):
        raise InputError(f"The `points` have dimension {x.shape[1]} but the `motion` acts in dimension {d}.")
    return tuple(motion.trajectory(point) for point in _lift(x, d))


def _rhino_curve(rhino: ModuleType, curve: NurbsCurve) -> Any:
    n, p = curve.control_points.shape[0], curve.degree
    out = rhino.NurbsCurve(3, curve.rational, p + 1, n)
    points = _lift(curve.control_points, 3)
    weights = np.ones(n) if curve.weights is None else curve.weights
    for i, ((x, y, z), w) in enumerate(zip((points * weights[:, None]).tolist(), weights.tolist())):
        out.Points[i] = rhino.Point4d(x, y, z, w)  # homogeneous (w x, w y, w z, w)
    for i, k in enumerate(curve.knots[1:-1].tolist()):  # OpenNURBS keeps n + degree - 1 knots
        out.Knots[i] = k
    return out


def _rhino_surface(rhino: ModuleType, surface: SweepSurface) -> Any:
    n_u, n_t, _ = surface.control_points.shape
    p, q = surface.degree_u, surface.degree_t
    out = rhino.NurbsSurface.Create(3, surface.rational, p + 1, q + 1, n_u, n_t)
    points = _lift(surface.control_points, 3)
    weights = np.ones((n_u, n_t)) if surface.weights is None else surface.weights
    homogeneous = (points * weights[..., None]).tolist()
    w = weights.tolist()
    for i in range(n_u):
        for j in range(n_t):
            x, y, z = homogeneous[i][j]
            out.Points[i, j] = rhino.Point4d(x, y, z, w[i][j])
    for i, k in enumerate(surface.knots_u[1:-1].tolist()):
        out.KnotsU[i] = k
    for j, k in enumerate(surface.knots_t[1:-1].tolist()):
        out.KnotsV[j] = k
    return out


def export_3dm(
    path: str | os.PathLike,
    *,
    surface: SweepSurface | None = None,
    curves: Iterable[Any] = (),
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write exact NURBS geometry as a Rhino / OpenNURBS ``.3dm`` file (needs ``affmotion[rhino]``).

    The sweep surface becomes a ``NurbsSurface`` (u the profile's parameter,
    v = t), each curve a ``NurbsCurve``: the same control points, weights
    and knots, so Rhino evaluates the very same geometry. OpenNURBS keeps
    n + degree − 1 knots, the full vector without its first and last entry.
    Planar geometry is lifted to z = 0. The file is a version-7 archive.

    Parameters
    ----------
    path : path-like
        ``.3dm``.
    surface : SweepSurface, optional
        Named ``"sweep surface"``.
    curves : iterable
        Each a scipy.interpolate.BSpline (points (n, d)), a NurbsCurve or a
        tuple ``(control_points, weights, knots, degree)`` — e.g. from
        :func:`trajectory_curves`; named ``"trajectory k"``.
    info : mapping, optional
        Stored as JSON in the document user text ``"affmotion"`` and each
        object's user string ``"affmotion"``, and summarised in the file's
        application details.
    inputs : iterable of path-like

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        Without rhino3dm; the message names ``pip install 'affmotion[rhino]'``.
    InputError
        For another suffix, nothing to write, or geometry of more than three
        dimensions.
    """
    _suffix(path, (".3dm",), "NURBS geometry")
    if surface is not None and not isinstance(surface, SweepSurface):
        raise InputError(f"Expected `surface` to be a SweepSurface, got {type(surface).__name__}.")
    profiles = [as_profile(c) for c in curves]
    if surface is None and not profiles:
        raise InputError("Nothing to write: give a `surface`, `curves`, or both.")
    dims = ([("surface", surface.dim)] if surface is not None else []) + [("curves", c.dim) for c in profiles]
    for name, dim in dims:
        if dim > 3:
            raise InputError(f"Expected `{name}` in at most 3 dimensions for a .3dm file, got {dim}.")
    rhino = _require("rhino3dm", "rhino3dm", "rhino")
    meta = _metadata(info)
    text = json.dumps(meta)
    model = rhino.File3dm()
    model.ApplicationName = "affmotion"
    model.ApplicationDetails = "; ".join(_comment_lines(info))
    model.ApplicationUrl = "https://pypi.org/project/affmotion/"
    model.Strings["affmotion"] = text

    def attributes(name: str) -> Any:
        a = rhino.ObjectAttributes()
        a.Name = name
        a.SetUserString("affmotion", text)
        return a

    if surface is not None:
        model.Objects.AddSurface(_rhino_surface(rhino, surface), attributes("sweep surface"))
    for k, curve in enumerate(profiles):
        model.Objects.AddCurve(_rhino_curve(rhino, curve), attributes(f"trajectory {k}"))

    def write(temporary: str) -> None:
        if not model.Write(temporary, _RHINO_VERSION):
            raise OSError(f"rhino3dm could not write {path}.")

    return write_atomic_with(path, write, inputs=inputs)


# --- USD ----------------------------------------------------------------------------------


def export_usd(
    motion: object,
    vertices: ArrayLike,
    triangles: ArrayLike,
    path: str | os.PathLike,
    *,
    fps: float = 24.0,
    rigid: bool = False,
    meters_per_unit: float = 1.0,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write the moving object as a USD stage (needs ``affmotion[usd]``).

    ``/affmotion`` (the default prim) holds the ``Xform`` ``/affmotion/motion``
    and under it the ``Mesh`` ``object`` (the vertices as given, in the
    object's frame). The Xform is animated at ``fps``: by default its
    ``xformOp:transform`` holds the full affine matrix at every frame, as a
    double ``matrix4d`` — transposed, because USD multiplies row vectors;
    with ``rigid=True`` the rigidified motion ``x ↦ v(t) + U(t) x``
    (:func:`affmotion.rigidify`) as ``xformOp:translate`` and
    ``xformOp:orient`` (double3 and quatd). Frame k is time code k; the stage
    has ``timeCodesPerSecond = framesPerSecond = fps``, start and end time
    codes, up axis Z, ``metersPerUnit``, and says what made it in ``customLayerData["affmotion"]``
    and its ``doc``.

    Parameters
    ----------
    motion : object with the motion protocol
        ``motion(t)``, ``domain`` (in seconds), ``dim`` (2 or 3; a planar
        motion keeps z).
    vertices : array-like, shape (V, 3) or (V, 2)
    triangles : array-like of int, shape (F, 3)
    path : path-like
        ``.usda`` (text), ``.usdc`` or ``.usd`` (binary crate).
    fps : float, default 24
    rigid : bool, default False
    meters_per_unit : float, default 1
        The length of the motion's unit in metres (stage metadata).
    info : mapping, optional
    inputs : iterable of path-like

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        Without usd-core; the message names ``pip install 'affmotion[usd]'``.
    InputError
        For another suffix or bad shapes; with ``rigid=True`` where
        det A(t) <= 0 (no rotation is nearest), naming t.
    """
    _suffix(path, USD_SUFFIXES, "a USD stage")
    check_motion(motion, dims=(2, 3))
    v, f = _check_mesh(vertices, triangles)
    if not (isinstance(meters_per_unit, (int, float)) and math.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise InputError(f"Expected a positive `meters_per_unit`, got {meters_per_unit!r}.")
    frames, times, matrices = _sample(motion, fps)
    if rigid:
        matrices = _rigid_matrices(motion, times)
    Usd = _require("pxr.Usd", "usd-core", "usd")
    UsdGeom, Gf, Vt = (importlib.import_module(f"pxr.{m}") for m in ("UsdGeom", "Gf", "Vt"))

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    root = UsdGeom.Xform.Define(stage, "/affmotion")
    stage.SetDefaultPrim(root.GetPrim())
    xform = UsdGeom.Xform.Define(stage, "/affmotion/motion")
    precision = UsdGeom.XformOp.PrecisionDouble
    codes = [Usd.TimeCode(float(k)) for k in frames]
    if rigid:
        translate, orient = xform.AddTranslateOp(precision), xform.AddOrientOp(precision)
        quats = _quaternions(matrices[:, :3, :3]).tolist()
        for code, m, (x, y, z, w) in zip(codes, matrices, quats):
            translate.Set(Gf.Vec3d(*m[:3, 3].tolist()), code)
            orient.Set(Gf.Quatd(w, Gf.Vec3d(x, y, z)), code)
    else:
        transform = xform.AddTransformOp(precision)
        for code, m in zip(codes, np.swapaxes(matrices, 1, 2).tolist()):
            transform.Set(Gf.Matrix4d(m), code)

    mesh = UsdGeom.Mesh.Define(stage, "/affmotion/motion/object")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(f.shape[0], 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.astype(np.int32).ravel()))
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([v.min(axis=0), v.max(axis=0)]).astype(np.float32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(True)

    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(frames[-1]))
    layer = stage.GetRootLayer()
    meta = _metadata(info)
    layer.documentation = (
        "; ".join(_comment_lines(info)) + f"; {'rigidified' if rigid else 'affine'} motion, time = a + frame / fps"
    )
    layer.customLayerData = {
        "affmotion": {
            "version": __version__,
            "motion": "rigidified" if rigid else "affine",
            "domain": f"[{float(times[0])!r}, {float(times[-1])!r}]",
            "info": json.dumps(meta),
        }
    }
    return write_atomic_with(path, lambda temporary: _usd_export(layer, temporary), inputs=inputs)


def _usd_export(layer: Any, temporary: str) -> None:
    if not layer.Export(temporary):
        raise OSError(f"usd-core could not write {temporary}.")


# --- glTF ---------------------------------------------------------------------------------


def _scale_decomposition(matrices: np.ndarray, times: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (m, 3, 3) and scales (m, 3) with A = R diag(s); ComputationError where A(t) shears or is singular."""
    a = matrices[:, :3, :3]
    gram = np.einsum("mri,mrj->mij", a, a)
    s = np.sqrt(np.einsum("mii->mi", gram))
    if np.any(s.min(axis=1) <= 0):
        k = int(np.argmax(s.min(axis=1) <= 0))
        raise ComputationError(f"A(t) is singular at t = {times[k]:g}: glTF cannot scale by zero there.")
    cosines = gram / (s[:, :, None] * s[:, None, :]) - np.eye(3)
    worst = np.abs(cosines).reshape(len(a), -1).max(axis=1)
    if np.any(worst > tol):
        k = int(np.argmax(worst > tol))
        i, j = np.unravel_index(int(np.argmax(np.abs(cosines[k]))), (3, 3))
        raise ComputationError(
            f"The motion has shear at t = {times[k]:g}: columns {i} and {j} of A(t) meet at cos = {cosines[k, i, j]:.3g}, "
            f"more than shear_tol = {tol:g}. glTF animates translation, rotation and scale only: export with "
            "mode='rigid' (the rigidified motion), or as USD, which keeps the full matrix."
        )
    s[:, 2] *= np.sign(np.linalg.det(a))
    return a / s[:, None, :], s


def export_gltf(
    motion: object,
    vertices: ArrayLike,
    triangles: ArrayLike,
    path: str | os.PathLike,
    *,
    fps: float = 24.0,
    mode: str = "rigid",
    shear_tol: float = 1e-9,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write the moving object as glTF 2.0 with a node animation (needs ``affmotion[gltf]``).

    One node ``"motion"`` carries the mesh ``"object"`` (double-sided) and
    an animation ``"affmotion"`` sampled at ``fps`` with linear
    interpolation (spherical for the rotation): ``mode="rigid"`` animates
    translation and rotation of the rigidified motion (:func:`affmotion.rigidify`);
    ``mode="affine"`` the affine motion decomposed per sample as
    ``A = R diag(s)`` into translation, rotation and scale, which exists only
    where the columns of A(t) are orthogonal (no shear); a reflection shows
    as a negative z scale. glTF stores float32. The times are seconds from
    the start of the domain; ``asset.generator`` and ``asset.extras`` say
    what made the file.

    Parameters
    ----------
    motion : object with the motion protocol
        ``motion(t)``, ``domain`` (in seconds), ``dim`` (2 or 3; a planar
        motion keeps z).
    vertices : array-like, shape (V, 3) or (V, 2)
    triangles : array-like of int, shape (F, 3)
    path : path-like
        ``.glb`` (binary) or ``.gltf`` (JSON with the data embedded).
    fps : float, default 24
    mode : {"rigid", "affine"}, default "rigid"
    shear_tol : float, default 1e-9
        In affine mode, the largest |cosine| of the angle between two
        columns of A(t) accepted as no shear.
    info : mapping, optional
    inputs : iterable of path-like

    Returns
    -------
    Path

    Raises
    ------
    ImportError
        Without pygltflib; the message names ``pip install 'affmotion[gltf]'``.
    InputError
        For another suffix or bad shapes; in rigid mode where det A(t) <= 0;
        in affine mode where A(t) shears or is singular — each naming the
        sample time t.
    """
    suffix = _suffix(path, GLTF_SUFFIXES, "glTF")
    mode = check_choice(mode, "mode", ("rigid", "affine"))
    check_motion(motion, dims=(2, 3))
    v, f = _check_mesh(vertices, triangles)
    frames, times, matrices = _sample(motion, fps)
    if mode == "rigid":
        matrices = _rigid_matrices(motion, times)
        rotations, scales = matrices[:, :3, :3], None
    else:
        rotations, scales = _scale_decomposition(matrices, times, float(shear_tol))
    g = _require("pygltflib", "pygltflib", "gltf")

    seconds = (frames / float(fps)).astype(np.float32)
    channels = {"translation": matrices[:, :3, 3], "rotation": _quaternions(rotations)}
    if scales is not None:
        channels["scale"] = scales
    blocks: list[tuple[np.ndarray, str, int, int | None]] = [  # data, type, component type, target
        (v.astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER),
        (f.astype(np.uint32).ravel(), "SCALAR", g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER),
        (seconds, "SCALAR", g.FLOAT, None),
    ] + [
        (value.astype(np.float32), "VEC4" if name == "rotation" else "VEC3", g.FLOAT, None)
        for name, value in channels.items()
    ]
    views, accessors, chunks, offset = [], [], [], 0
    for k, (data, kind, component, target) in enumerate(blocks):
        raw = np.ascontiguousarray(data).tobytes()
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(raw), target=target))
        bounds: dict[str, Any] = {}
        if k in (0, 2):  # POSITION and animation input need min and max
            flat = data.reshape(len(data), -1)
            bounds = {"min": flat.min(axis=0).astype(float).tolist(), "max": flat.max(axis=0).astype(float).tolist()}
        accessors.append(g.Accessor(bufferView=k, componentType=component, count=len(data), type=kind, **bounds))
        chunks.append(raw)
        offset += len(raw)  # every block is 4-byte data, so offsets stay aligned
    blob = b"".join(chunks)

    first = {"translation": channels["translation"][0].tolist(), "rotation": channels["rotation"][0].tolist()}
    if scales is not None:
        first["scale"] = scales[0].tolist()
    names = list(channels)
    animation = g.Animation(
        name="affmotion",
        samplers=[g.AnimationSampler(input=2, output=3 + i, interpolation="LINEAR") for i in range(len(names))],
        channels=[
            g.AnimationChannel(sampler=i, target=g.AnimationChannelTarget(node=0, path=name))
            for i, name in enumerate(names)
        ],
    )
    meta = _metadata(info)
    meta["motion"] = "rigidified" if mode == "rigid" else "affine (translation, rotation, scale)"
    meta["time"] = "seconds from the start of the motion's domain"
    gltf = g.GLTF2(
        asset=g.Asset(generator=meta["generator"], version="2.0", extras=meta),
        scene=0,
        scenes=[g.Scene(nodes=[0])],
        nodes=[g.Node(name="motion", mesh=0, **first)],
        meshes=[
            g.Mesh(name="object", primitives=[g.Primitive(attributes=g.Attributes(POSITION=0), indices=1, material=0)])
        ],
        materials=[g.Material(name="affmotion", doubleSided=True)],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
        animations=[animation],
    )
    if suffix == ".glb":
        gltf.set_binary_blob(blob)
        data: bytes | str = b"".join(gltf.save_to_bytes())
    else:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii")
        data = gltf.gltf_to_json()
    return write_atomic(path, data, inputs=inputs)


# --- objects of the built-in shapes, and one of each file ---------------------------------


def shape_mesh(shape: Any, width: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Deprecated: use :meth:`affmotion.shapes.Shape.mesh`."""
    _deprecated("shape_mesh(shape, width)", "shape.mesh(width)")
    return _check_shape(shape).mesh(width)


def shape_profile(shape: Any) -> NurbsCurve:
    """Deprecated: use :meth:`affmotion.shapes.Shape.profile`."""
    _deprecated("shape_profile(shape)", "shape.profile()")
    return _check_shape(shape).profile()


def _deprecated(old: str, new: str) -> None:
    warnings.warn(
        f"affmotion.export.{old} is deprecated and will be removed in the next release; use {new} "
        "(affmotion.shapes.Shape).",
        DeprecationWarning,
        stacklevel=3,
    )


def _check_shape(shape: Any) -> Shape:
    if not isinstance(shape, Shape):
        raise InputError(f"Expected `shape` to be an affmotion.shapes.Shape, got {type(shape).__name__}.")
    return shape


def export_file(
    motion: AffineSplineMotion,
    shape: Any,
    path: str | os.PathLike,
    *,
    content: str = "sweep",
    fps: float = 24.0,
    rigid: bool = False,
    mode: str = "rigid",
    count: int = 9,
    nu: int = 64,
    nt: int = 64,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a motion moving a shape to one file, its kind chosen by the suffix (``affmotion export``).

    - ``.3dm``: the sweep of :meth:`Shape.profile <affmotion.shapes.Shape.profile>` as an exact NURBS surface
      and the exact trajectories of (up to 64 of) the shape's points;
    - ``.obj``, ``.ply``, ``.stl``: ``content="sweep"``, that sweep surface
      sampled nu × nt; ``content="frames"``, the object at ``count`` instants;
    - ``.usda``, ``.usdc``, ``.usd``: :func:`export_usd` (``rigid``, ``fps``);
    - ``.glb``, ``.gltf``: :func:`export_gltf` (``mode``, ``fps``).

    Parameters
    ----------
    motion : AffineSplineMotion
    shape : affmotion.shapes.Shape
        The moving object (:meth:`~affmotion.shapes.Shape.mesh` makes its mesh).
    path : path-like
    content : {"sweep", "frames"}, default "sweep"
        What a mesh file holds.
    fps : float, default 24
    rigid : bool, default False
        USD: the rigidified motion as translate/orient instead of the matrix.
    mode : {"rigid", "affine"}, default "rigid"
        glTF: see :func:`export_gltf`.
    count : int, default 9
    nu, nt : int, default 64
    info : mapping, optional
    inputs : iterable of path-like

    Returns
    -------
    Path

    Raises
    ------
    InputError
        For an unknown suffix (the message lists the known ones), and as
        the writers do.
    ImportError
        Without the optional package a format needs, naming the ``pip install``.
    """
    from .sweep import sweep

    content = check_choice(content, "content", ("sweep", "frames"))
    shape = _check_shape(shape)
    suffix = Path(path).suffix.lower()
    known = (".3dm",) + MESH_SUFFIXES + USD_SUFFIXES + GLTF_SUFFIXES
    if suffix not in known:
        raise InputError(f"Cannot export to {suffix or 'a file without suffix'}: use {', '.join(known)}.")
    if suffix == ".3dm":
        surface = sweep(motion, shape.profile())
        curves = trajectory_curves(motion, shape.trajectory_points())
        return export_3dm(path, surface=surface, curves=curves, info=info, inputs=inputs)
    if suffix in MESH_SUFFIXES and content == "sweep":
        return export_sweep_mesh(sweep(motion, shape.profile()), path, nu=nu, nt=nt, info=info, inputs=inputs)
    vertices, triangles = shape.mesh()
    if suffix in MESH_SUFFIXES:
        return export_frames_mesh(motion, vertices, triangles, path, count=count, info=info, inputs=inputs)
    if suffix in USD_SUFFIXES:
        return export_usd(motion, vertices, triangles, path, fps=fps, rigid=rigid, info=info, inputs=inputs)
    return export_gltf(motion, vertices, triangles, path, fps=fps, mode=mode, info=info, inputs=inputs)


def export_bundle(
    motion: AffineSplineMotion,
    shape: Any,
    folder: str | os.PathLike,
    name: str,
    *,
    info: Info = None,
    fps: float = 24.0,
    inputs: Iterable[str | os.PathLike] = (),
) -> dict[str, Path]:
    """One file of each kind for a motion moving a shape: what the demo writes per example.

    - ``{name}-sweep.3dm``: exact sweep surface and trajectories (rhino3dm);
    - ``{name}-sweep.obj``: the same sweep surface as a mesh;
    - ``{name}-frames.obj``: the object at nine instants;
    - ``{name}.usda``: the object animated by the full affine matrix (usd-core);
    - ``{name}.glb``: the object animated by the rigidified motion (pygltflib).

    See :func:`export_file`. A kind whose optional package is missing is
    skipped, as is the glTF file where det A(t) <= 0 (no rigidification).

    Parameters
    ----------
    motion : AffineSplineMotion
    shape : affmotion.shapes.Shape
    folder : path-like
        An existing folder.
    name : str
        File stem.
    info : mapping, optional
    fps : float, default 24
    inputs : iterable of path-like

    Returns
    -------
    dict of str to Path
        The files written, keyed by kind: ``"3dm"``, ``"sweep"``, ``"frames"``,
        ``"usd"``, ``"gltf"``.
    """
    out = Path(folder)
    jobs = {
        "3dm": (f"{name}-sweep.3dm", {}),
        "sweep": (f"{name}-sweep.obj", {"content": "sweep"}),
        "frames": (f"{name}-frames.obj", {"content": "frames"}),
        "usd": (f"{name}.usda", {}),
        "gltf": (f"{name}.glb", {}),
    }
    written: dict[str, Path] = {}
    for kind, (filename, options) in jobs.items():
        try:
            written[kind] = export_file(motion, shape, out / filename, fps=fps, info=info, inputs=inputs, **options)
        except ImportError:
            continue
        except ValueError as error:
            if kind == "gltf" and "rigidify" in str(error):
                continue
            raise
    return written
