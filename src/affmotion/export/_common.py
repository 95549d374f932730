"""What the exporters share: optional imports, provenance, checks, lifting to 3D, sampling.

A private kernel of :mod:`affmotion.export` (no API promise): the writer
modules import from here, and only from here, across the package.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .._kernel.affine import apply_rows
from .._validation import check_array, check_motion, check_number
from .._version import __version__
from ..errors import InputError
from ..io import frame_times, json_data, json_text, optional
from ..io.axes import UNITS, change_of_basis, check_time_scale, check_units, check_up
from ..model.motion import Motion

__all__ = [
    "CHUNK",
    "UNITS",
    "Info",
    "animation_times",
    "change_of_basis",
    "check_mesh",
    "check_suffix",
    "check_time_scale",
    "check_units",
    "check_up",
    "comment_lines",
    "crease_normals",
    "lift",
    "lift_matrices",
    "metadata",
    "move",
    "quaternions",
    "require",
    "rigid_matrices",
    "rigidifiable",
    "sample",
    "sample_chunks",
]

Info = Mapping[str, Any] | None


def animation_times(
    domain: tuple[float, float], fps: float, time_scale: float = 1.0, keyframe_times: ArrayLike | None = None
) -> np.ndarray:
    """The parameters an animation samples: a regular grid and every keyframe time, exactly.

    The grid is :func:`affmotion.io.frame_times` at ``fps · time_scale``
    samples per unit of t (``fps`` per second when one unit lasts
    ``time_scale`` seconds), from the start a of the domain to its end b.
    Every keyframe time inside [a, b] is added as it is, so the animation
    passes through the keyframes exactly; a grid point closer than 1/1000 of
    a frame to a keyframe time is dropped, so that no two samples nearly
    coincide.

    Parameters
    ----------
    domain : (float, float)
    fps : float
        Samples per second, > 0.
    time_scale : float, default 1
        Seconds per unit of the motion's parameter.
    keyframe_times : array-like, shape (K,), optional

    Returns
    -------
    times : ndarray, shape (F,)
        Increasing parameters t, from a to b.

    Raises
    ------
    InputError
        As :func:`affmotion.io.frame_times`; for keyframe times that are not
        finite numbers.

    Examples
    --------
    >>> from affmotion.export import animation_times
    >>> animation_times((10.0, 11.0), fps=4, keyframe_times=[10.0, 10.3, 11.0]).tolist()
    [10.0, 10.25, 10.3, 10.5, 10.75, 11.0]
    """
    rate = check_number(fps, "fps", sign="positive") * check_time_scale(time_scale)
    _, grid = frame_times(domain, rate)
    if keyframe_times is None:
        return grid
    keys = check_array(keyframe_times, "keyframe_times", ndim=1)
    a, b = grid[0], grid[-1]
    keys = keys[(keys >= a) & (keys <= b)]
    if keys.size == 0:
        return grid
    keep = _distance_to_sorted(grid, np.sort(keys)) > 1e-3 / rate
    return np.unique(np.concatenate([grid[keep], keys]))


def _distance_to_sorted(points: np.ndarray, sorted_keys: np.ndarray) -> np.ndarray:
    """The distance (F,) of each point to the nearest of the sorted keys (K,), in O((F + K) log K) memory O(F).

    The nearest key is one of the two beside the point's place in the sorted
    keys, so no F × K table of differences is needed (at 200 fps and 3 000
    keyframes such a table alone asked for 13 GiB).
    """
    place = np.searchsorted(sorted_keys, points)
    left = sorted_keys[np.clip(place - 1, 0, sorted_keys.size - 1)]
    right = sorted_keys[np.clip(place, 0, sorted_keys.size - 1)]
    return np.minimum(np.abs(points - left), np.abs(points - right))


def require(module: str, package: str, extra: str) -> ModuleType:
    """Import an optional dependency of an export, or say which ``pip install`` brings it."""
    return optional.require(module, package, extra, "This export")


def _jsonable(value: Any) -> Any:
    """A copy made of strict JSON types only (numpy scalars and arrays become numbers and lists, a number
    beyond a double null with a flag: :func:`affmotion.io.json_data`)."""
    return json_data(value)


def metadata(info: Info) -> dict[str, Any]:
    """``{"generator": "affmotion X", "affmotion": X, **info}`` in JSON types."""
    if info is not None and not isinstance(info, Mapping):
        raise InputError(f"Expected `info` to be a mapping (objective, value, …), got {type(info).__name__}.")
    return {"generator": f"affmotion {__version__}", "affmotion": __version__, **_jsonable(dict(info or {}))}


def comment_lines(info: Info) -> list[str]:
    """One-line comments: who made the file, then ``key: value`` for each entry of ``info``."""
    meta = metadata(info)
    lines = [f"made by affmotion {__version__}"]
    for key, value in meta.items():
        if key in ("generator", "affmotion"):
            continue
        text = value if isinstance(value, str) else json_text(value, indent=None)
        lines.append(" ".join(f"{key}: {text}".split()))  # no newlines inside a comment
    return lines


def check_suffix(path: str | os.PathLike, allowed: tuple[str, ...], what: str) -> str:
    """The lower-case suffix of ``path``; InputError naming the allowed ones when it is not one of them."""
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise InputError(f"Cannot write {what} as {suffix or 'a file without suffix'}: use {', '.join(allowed)}.")
    return suffix


def lift(points: np.ndarray, dim: int) -> np.ndarray:
    """Points (..., d) padded with zeros to (..., dim); unchanged when d >= dim."""
    extra = dim - points.shape[-1]
    if extra <= 0:
        return points
    return np.concatenate([points, np.zeros(points.shape[:-1] + (extra,))], axis=-1)


def check_mesh(vertices: ArrayLike, triangles: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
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
    return lift(v, 3), f


# Above this many corner pairs meeting at vertices (Σ degree² over the vertices) the normals are
# smooth everywhere instead of split at creases: a fan of 10⁵ triangles would ask for 10¹⁰ pairs.
_MAX_CORNER_PAIRS = 20_000_000


def crease_normals(
    vertices: np.ndarray, triangles: np.ndarray, crease_degrees: float = 60.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vertex normals, the mesh split where faces meet at more than ``crease_degrees``.

    Each corner of a triangle gets the area-weighted sum of the normals of the
    triangles around its vertex that lie within ``crease_degrees`` of its own
    triangle's (so that the built-in sphere and ellipsoid, whose neighbouring
    faces meet at up to 45°, are smooth and a cube's faces flat), and corners of
    one vertex with the same normal share one vertex again. A corner whose
    sum vanishes takes its triangle's normal, and a degenerate triangle's
    +z, so that every normal has length 1 (as glTF requires).

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
    triangles : ndarray of int, shape (F, 3)
    crease_degrees : float, default 60

    Returns
    -------
    vertices : ndarray, shape (W, 3)
        The vertices used by the triangles, repeated where a crease splits them.
    triangles : ndarray of int, shape (F, 3)
    normals : ndarray, shape (W, 3)

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion.model.shapes import Shape
    >>> cube = Shape.primitive("cube")
    >>> v, f, n = crease_normals(np.array(cube.vertices), np.array(cube.triangles))
    >>> v.shape, sorted({tuple(x) for x in n.round(12).tolist()})[:2]   # 6 faces of 4 corners, each flat
    ((24, 3), [(-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)])
    """
    if triangles.size == 0:
        return vertices, triangles, np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    face = np.cross(
        vertices[triangles[:, 1]] - vertices[triangles[:, 0]], vertices[triangles[:, 2]] - vertices[triangles[:, 0]]
    )
    length = np.linalg.norm(face, axis=1)
    unit = np.where(length[:, None] > 0, face / np.where(length > 0, length, 1.0)[:, None], [0.0, 0.0, 1.0])
    corners = triangles.ravel()
    corner_face = np.repeat(np.arange(len(triangles)), 3)
    order = np.argsort(corners, kind="stable")
    starts = np.searchsorted(corners[order], corners[order], side="left")
    degree = np.bincount(corners)[corners[order]]
    total = int(degree.sum())
    sums = np.zeros((corners.size, 3))
    if total <= _MAX_CORNER_PAIRS:
        first = np.repeat(np.arange(corners.size), degree)  # position in `order` of the corner
        offset = np.arange(total) - np.repeat(np.cumsum(degree) - degree, degree)
        second = starts[first] + offset
        a, b = corner_face[order[first]], corner_face[order[second]]
        near = np.einsum("ij,ij->i", unit[a], unit[b]) >= np.cos(np.radians(crease_degrees)) - 1e-12
        for axis in range(3):
            sums[order, axis] = np.bincount(first, weights=face[b, axis] * near, minlength=corners.size)
    else:
        smooth = np.zeros((len(vertices), 3))
        np.add.at(smooth, corners, face[corner_face])
        sums = smooth[corners]
    size = np.linalg.norm(sums, axis=1)
    normals = np.where(size[:, None] > 1e-300, sums / np.where(size > 1e-300, size, 1.0)[:, None], unit[corner_face])
    keys = np.concatenate([corners[:, None].astype(float), np.round(normals, 9)], axis=1)
    _, first_of, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return vertices[corners[first_of]], inverse.reshape(-1, 3).astype(np.int64), normals[first_of]


def lift_matrices(matrices: np.ndarray) -> np.ndarray:
    """Homogeneous matrices (m, d+1, d+1), d = 2 or 3, as (m, 4, 4); a planar one keeps z."""
    d = matrices.shape[-1] - 1
    if d == 3:
        return matrices
    out = np.zeros(matrices.shape[:-2] + (4, 4))
    out[..., :2, :2] = matrices[..., :2, :2]
    out[..., :2, 3] = matrices[..., :2, 2]
    out[..., 2, 2] = out[..., 3, 3] = 1.0
    return out


# Samples evaluated, converted and written at a time by the animation writers: a long motion at a
# high rate (3 000 keyframes at 200 fps: 600 000 samples) never has all its matrices, nor the
# Python objects a writer makes of them, in memory at once (that took 1-3 GiB).
CHUNK = 8192


def sample(
    motion: Motion, fps: float, time_scale: float = 1.0, keyframe_times: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The sample times (F,) of :func:`animation_times` and the motion's matrices (F, 4, 4) there."""
    times = animation_times(motion.domain, fps, time_scale, keyframe_times)
    return times, lift_matrices(np.asarray(motion(times), dtype=float).reshape(len(times), *(motion.dim + 1,) * 2))


def sample_chunks(
    motion: Motion, times: np.ndarray, *, rigid: bool = False, size: int = CHUNK
) -> Iterator[tuple[int, np.ndarray]]:
    """The motion's (or its rigidified motion's) matrices (m, 4, 4) at ``times``, ``size`` samples at a time.

    Yields ``(start, matrices)``: the matrices at ``times[start:start + m]``.
    InputError in rigid mode where det A(t) <= 0, naming t.
    """
    if rigid:
        from ..model.rigid_projection import rigidify

        motion = rigidify(motion)
    shape = (motion.dim + 1,) * 2
    for start in range(0, len(times), size):
        part = times[start : start + size]
        yield start, lift_matrices(np.asarray(motion(part), dtype=float).reshape(len(part), *shape))


def move(motion: Motion, vertices: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions ``v(t) + A(t) x`` (m, V, 3) of vertices (V, 3); a planar motion keeps z."""
    d = motion.dim
    matrices = lift_matrices(np.asarray(motion(times), dtype=float).reshape(-1, d + 1, d + 1))
    return apply_rows(matrices[:, :3, :], vertices)


def rigid_matrices(motion: Motion, times: np.ndarray) -> np.ndarray:
    """The rigidified motion's homogeneous matrices (m, 4, 4); InputError where det A(t) <= 0."""
    from ..model.rigid_projection import rigidify

    return lift_matrices(np.asarray(rigidify(motion)(times), dtype=float))


def quaternions(rotations: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices (m, 3, 3), signs chosen so neighbours are close.

    ``previous`` (4,): the quaternion before the first, as where the rotations
    continue a chunk already written; the first then takes its sign from it.
    """
    q = Rotation.from_matrix(rotations).as_quat()
    if q.shape[0] == 0:
        return q
    if previous is not None and float(q[0] @ previous) < 0:
        q[0] = -q[0]
    if q.shape[0] > 1:
        flips = np.cumprod(np.where(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0, -1.0, 1.0))
        q[1:] *= flips[:, None]
    return q


def rigidifiable(motion: Motion, fps: float = 24.0) -> bool:
    """Whether the rigidified motion exists at every animation sample (det A(t) > 0 there).

    :func:`affmotion.rigidify` needs det A(t) > 0; the rigid USD and glTF
    exports evaluate it at the samples of :func:`affmotion.io.frame_times`
    (``motion.domain``, ``fps``). Ask this first instead of catching the
    error of the export.

    Parameters
    ----------
    motion : object with the motion protocol
    fps : float, default 24

    Returns
    -------
    bool
        True where every sample has det A(t) > 0 (and no zero singular value).

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.export import rigidifiable
    >>> half_turn = AffineSplineMotion.bezier([np.eye(3)[:2], np.diag([-1.0, -1.0, 1.0])[:2]])  # A(1/2) = 0
    >>> rigidifiable(half_turn, fps=4), rigidifiable(half_turn, fps=3)
    (False, True)
    """
    check_motion(motion, dims=(2, 3))
    _, times = frame_times(motion.domain, fps)
    d = motion.dim
    a = np.asarray(motion.linear(times), dtype=float).reshape(-1, d, d)
    smallest = np.linalg.svd(a, compute_uv=False)[:, -1]
    return bool(np.all(np.linalg.det(a) > 0) and np.all(smallest > 0))
