"""Triangle meshes as OBJ, PLY and STL, by affmotion's own writers (no optional package).

OBJ is text with ``repr`` floats and PLY binary doubles, so both read back
exactly; binary STL stores float32. Every file says what made it in its
comments (STL: its 80-byte header).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_array, check_motion, check_positive_int
from ..errors import InputError
from ..io import write_atomic
from ..model.motion import Motion
from ..model.sweep import SweepSurface
from ._common import Info, check_mesh, check_suffix, comment_lines, move

__all__ = ["MESH_SUFFIXES", "export_frames_mesh", "export_mesh", "export_sweep_mesh"]

MESH_SUFFIXES = (".obj", ".ply", ".stl")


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


# suffix -> the file's content from vertices (V, 3), triangles (F, 3) and comment lines
_ENCODERS: dict[str, Callable[[np.ndarray, np.ndarray, list[str]], str | bytes]] = {
    ".obj": _obj_text,
    ".ply": _ply_bytes,
    ".stl": _stl_bytes,
}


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
    suffix = check_suffix(path, MESH_SUFFIXES, "a mesh")
    v, f = check_mesh(vertices, triangles)
    return write_atomic(path, _ENCODERS[suffix](v, f, comment_lines(info)), inputs=inputs)


def export_sweep_mesh(
    surface: SweepSurface | Iterable[SweepSurface],
    path: str | os.PathLike,
    *,
    nu: int = 64,
    nt: int = 64,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write sweep surfaces sampled on an nu × nt grid each (:meth:`SweepSurface.mesh`) as OBJ, PLY or STL.

    Parameters
    ----------
    surface : SweepSurface or iterable of SweepSurface
        Several are written as one mesh, surface k's vertices numbered from
        ``k · nu · nt``.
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
    surfaces = [surface] if isinstance(surface, SweepSurface) else list(surface)
    for s in surfaces:
        if not isinstance(s, SweepSurface):
            raise InputError(f"Expected `surface` to be a SweepSurface or several, got {type(s).__name__}.")
    if not surfaces:
        raise InputError("Expected `surface` to be a SweepSurface or several, got none.")
    check_suffix(path, MESH_SUFFIXES, "a mesh")
    meshes = [s.mesh(nu, nt) for s in surfaces]
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
    vertices = np.concatenate([v for v, _ in meshes])
    triangles = np.concatenate([f + k for (_, f), k in zip(meshes, offsets)])
    return export_mesh(vertices, triangles, path, info=info, inputs=inputs)


def export_frames_mesh(
    motion: Motion,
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
    check_suffix(path, MESH_SUFFIXES, "a mesh")
    if times is None:
        count = check_positive_int(count, "count", minimum=1)
        times = np.linspace(*motion.domain, count)
    t = check_array(times, "times", ndim=1)
    v, f = check_mesh(vertices, triangles)
    moved = move(motion, v, t)
    faces = (f[None] + v.shape[0] * np.arange(t.size)[:, None, None]).reshape(-1, 3)
    info = {**dict(info or {}), "frame_times": t.tolist()}
    return export_mesh(moved.reshape(-1, 3), faces, path, info=info, inputs=inputs)
