"""The moving object as glTF 2.0 with a node animation (needs ``affmotion[gltf]``: pygltflib).

glTF animates a node's translation, rotation and scale only, which compose
to ``T R S``: no shear. Any affine map is still a chain of three nodes,
from the singular value decomposition ``A = U Σ Vᵀ``: a parent with the
translation v and the rotation U, a child with the scale Σ, a grandchild
with the rotation Vᵀ holding the mesh, so the world matrix of the mesh is
``T(v) U Σ Vᵀ = M(t)`` (:func:`svd_factors`). glTF is Y-up and in metres by
specification: the writer converts the input's axes (``up``) and units.
pygltflib is imported only when a file is written.
"""

from __future__ import annotations

import base64
import functools
import os
import warnings
from collections.abc import Callable, Iterable
from itertools import permutations
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_choice, check_motion
from ..errors import InputError
from ..io import write_atomic
from ..model.motion import Motion
from ._common import (
    UNITS,
    Info,
    animation_times,
    change_of_basis,
    check_mesh,
    check_suffix,
    check_time_scale,
    check_units,
    check_up,
    crease_normals,
    metadata,
    quaternions,
    require,
    sample_chunks,
)

__all__ = ["GLTF_SUFFIXES", "export_gltf", "svd_factors"]

GLTF_SUFFIXES = (".glb", ".gltf")

_PERMUTATIONS = [np.array(p) for p in permutations(range(3))]
_PERMUTATION_SIGNS = [float(np.linalg.det(np.eye(3)[p])) for p in _PERMUTATIONS]


def _best_signs(dots: np.ndarray, parity: float) -> np.ndarray:
    """Signs (3,) maximising Σ signs · dots with product ``parity`` (flip the least costly where it is wrong)."""
    signs = np.where(dots < 0, -1.0, 1.0)
    if np.prod(signs) != parity:
        k = int(np.argmin(np.abs(dots)))
        signs[k] = -signs[k]
    return signs


def _aligned(u: np.ndarray, s: np.ndarray, v: np.ndarray, u0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, ...]:
    """Of the signed permutations of one SVD (rotations u, v kept rotations), the one nearest u0, v0."""
    best, score = None, -np.inf
    for perm, parity in zip(_PERMUTATIONS, _PERMUTATION_SIGNS):
        up, vp = u[:, perm], v[:, perm]
        cu, cv = np.einsum("ij,ij->j", u0, up), np.einsum("ij,ij->j", v0, vp)
        du, dv = _best_signs(cu, parity), _best_signs(cv, parity)
        value = float(du @ cu + dv @ cv)
        if value > score:
            best, score = (up * du, s[perm] * du * dv, vp * dv), value
    u, s, v = best
    # Where singular values coincide, U and V may turn together within their eigenspace
    # without changing U Σ Vᵀ: take the turn nearest the previous sample (Procrustes), so
    # a rigid or uniformly scaled motion does not spin its factors from sample to sample.
    tol = 1e-12 * max(1.0, float(np.max(np.abs(s))))
    groups: list[list[int]] = []
    for i in np.argsort(s):
        if groups and abs(s[i] - s[groups[-1][-1]]) <= tol:
            groups[-1].append(int(i))
        else:
            groups.append([int(i)])
    for g in (g for g in groups if len(g) > 1):
        m = u[:, g].T @ u0[:, g] + v[:, g].T @ v0[:, g]
        a, _, bt = np.linalg.svd(m)
        q = a @ bt
        if np.linalg.det(q) < 0:
            a[:, -1] = -a[:, -1]
            q = a @ bt
        u[:, g], v[:, g] = u[:, g] @ q, v[:, g] @ q
    return u, s, v


# From this many matrices on, svd_factors aligns them with the compiled loop (when numba imports): the
# Python loop costs about 0.5 ms a matrix (10 s here), the compiled one about 25 µs once compiled, and
# compiling it the first time (then cached on disk) about 20 s of CPU.
_COMPILED_FROM = 20_000


@functools.cache
def _compiled_alignment() -> Callable[..., None] | None:
    """The compiled alignment loop (:mod:`._svd_numba`), or None without numba or with AFFMOTION_KERNELS=numpy."""
    if os.environ.get("AFFMOTION_KERNELS", "").lower() == "numpy":
        return None
    try:
        from ._svd_numba import align
    except ImportError:
        return None
    return align


def svd_factors(
    linear: ArrayLike, previous: tuple[np.ndarray, np.ndarray] | None = None, *, compiled: bool | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A = U diag(σ) Vᵀ`` with rotations U, V, chosen to vary continuously from matrix to matrix.

    The factors a glTF node chain animates. numpy's SVD gives orthogonal
    U, V of either determinant and σ sorted; here the last columns are
    negated where needed so that det U = det V = +1, which leaves at most
    one σ negative (where det A < 0). Then, from matrix to matrix, the
    columns are permuted and negated (U and V alike, which keeps
    ``U diag(σ) Vᵀ``) to stay nearest the previous factors, and within
    equal singular values U and V turn together to the nearest — so that
    interpolating the factors between samples does not jump.

    Parameters
    ----------
    linear : array-like, shape (F, 3, 3)
        The matrices A, in order.
    previous : (ndarray (3, 3), ndarray (3, 3)), optional
        The factors U, V of the matrix before the first, where these
        continue a sequence factored in pieces (default: the identity).
    compiled : bool, optional
        Align with the compiled loop (numba; the same steps, to rounding)
        or the Python one; default: compiled from 20 000 matrices on. Where
        numba does not import, always the Python loop.

    Returns
    -------
    u : ndarray, shape (F, 3, 3)
        Rotations.
    sigma : ndarray, shape (F, 3)
        Signed singular values.
    v : ndarray, shape (F, 3, 3)
        Rotations; ``u[k] @ diag(sigma[k]) @ v[k].T`` is ``linear[k]`` to rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion.export import svd_factors
    >>> a = np.array([[[2.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]])
    >>> u, sigma, v = svd_factors(a)
    >>> bool(np.allclose(u[0] * sigma[0] @ v[0].T, a[0])), float(np.linalg.det(u[0]).round(12)), int((sigma < 0).sum())
    (True, 1.0, 1)
    """
    a = np.asarray(linear, dtype=float)
    u, s, vt = np.linalg.svd(a)
    v = np.swapaxes(vt, -1, -2).copy()
    du, dv = np.sign(np.linalg.det(u)), np.sign(np.linalg.det(v))
    u[:, :, 2] *= du[:, None]
    v[:, :, 2] *= dv[:, None]
    s[:, 2] *= du * dv
    # The first sample as near the identity as it can be, or as the piece before ends.
    previous_u, previous_v = (np.eye(3), np.eye(3)) if previous is None else previous
    use = len(a) >= _COMPILED_FROM if compiled is None else compiled
    kernel = _compiled_alignment() if use else None
    if kernel is not None:
        kernel(u, s, v, np.ascontiguousarray(previous_u, dtype=float), np.ascontiguousarray(previous_v, dtype=float))
        return u, s, v
    for k in range(len(a)):
        u[k], s[k], v[k] = _aligned(u[k], s[k], v[k], previous_u, previous_v)
        previous_u, previous_v = u[k], v[k]
    return u, s, v


def export_gltf(
    motion: Motion,
    vertices: ArrayLike,
    triangles: ArrayLike,
    path: str | os.PathLike,
    *,
    fps: float = 24.0,
    mode: str = "affine",
    time_scale: float = 1.0,
    keyframe_times: ArrayLike | None = None,
    up: str = "z",
    units: str = "m",
    shear_tol: float | None = None,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write the moving object as glTF 2.0 with a node animation (needs ``affmotion[gltf]``).

    ``mode="affine"`` (the default) animates the affine motion itself by a
    chain of three nodes — ``"motion"`` (translation v(t), rotation U(t)),
    its child ``"motion scale"`` (scale Σ(t)) and its grandchild
    ``"motion rotation"`` (rotation V(t)ᵀ) holding the mesh ``"object"`` —
    with ``A(t) = U Σ Vᵀ`` (:func:`svd_factors`; a reflection shows as one
    negative scale). ``mode="rigid"`` animates the rigidified motion
    (:func:`affmotion.rigidify`) on the one node ``"motion"``.

    Conventions: glTF is Y-up and in metres. The input's points and motion
    are in the axes ``up`` and the length ``units``; with the change of
    basis C (:func:`change_of_basis`, ``up`` to Y) and the metres per unit s,
    the file holds the vertices ``s C p`` and the world matrix
    ``[C A(t) Cᵀ | s C v(t)]``, so the mesh's world point is ``s C (M(t) p)``.
    The animation samples :func:`animation_times` (a grid of ``fps`` per
    second and every keyframe time exactly); its times are the seconds
    ``time_scale · t`` — the motion's own parameter, not shifted to 0. The
    interpolation is linear (spherical for rotations): exact at the
    samples, close between them. glTF stores float32. ``asset.generator``
    and ``asset.extras`` say what made the file and the conventions.

    Parameters
    ----------
    motion : object with the motion protocol
        ``motion(t)``, ``domain``, ``dim`` (2 or 3; a planar motion keeps z,
        and its plane is the ground: z up).
    vertices : array-like, shape (V, 3) or (V, 2)
    triangles : array-like of int, shape (F, 3)
    path : path-like
        ``.glb`` (binary) or ``.gltf`` (JSON with the data embedded).
    fps : float, default 24
        Samples per second.
    mode : {"affine", "rigid"}, default "affine"
    time_scale : float, default 1
        Seconds per unit of t.
    keyframe_times : array-like, shape (K,), optional
        Parameters sampled exactly.
    up : {"z", "y"}, default "z"
        The axis pointing up in the input.
    units : str, default "m"
        The input's length unit, one of :data:`~affmotion.export.UNITS`.
    shear_tol : None
        Deprecated and ignored: the affine mode no longer needs the motion
        free of shear.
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
        For another suffix, bad shapes or options; in rigid mode where
        det A(t) <= 0 (ask :func:`rigidifiable` first), naming the sample time t.
    """
    suffix = check_suffix(path, GLTF_SUFFIXES, "glTF")
    mode = check_choice(mode, "mode", ("affine", "rigid"))
    if shear_tol is not None:
        warnings.warn(
            "export_gltf(shear_tol=...) is deprecated and ignored: the affine mode animates any affine map.",
            DeprecationWarning,
            stacklevel=2,
        )
    check_motion(motion, dims=(2, 3))
    up, units, time_scale = check_up(up), check_units(units), check_time_scale(time_scale)
    v, f = check_mesh(vertices, triangles)
    times = animation_times(motion.domain, fps, time_scale, keyframe_times)
    seconds = (time_scale * times).astype(np.float32)
    if np.any(np.diff(seconds) <= 0):
        raise InputError(
            f"The sample times {time_scale:g} · t are too close together for glTF's float32 near "
            f"t = {times[-1]:g}: lower `fps`."
        )
    g = require("pygltflib", "pygltflib", "gltf")
    basis, scale = change_of_basis(up, "y"), UNITS[units]
    nodes, targets = _nodes(mode, _channels(motion, times, mode, basis, scale))
    v, f, normals = crease_normals(v, f)  # shading: smooth within 60°, split at sharper edges
    channels = [value for _, _, value in targets]
    accessors, views, blob = _buffers(g, scale * v @ basis.T, f, seconds, channels, normals @ basis.T)
    meta = metadata(info)
    meta["motion"] = "rigidified" if mode == "rigid" else "affine: nodes translation·rotation U, scale Σ, rotation Vᵀ"
    meta["time"] = f"seconds = {time_scale!r} · t, the motion's parameter t (not shifted to 0)"
    meta["axes"] = f"Y-up; converted from {up.upper()}-up input"
    meta["units"] = f"metres; converted from {units}"
    gltf = g.GLTF2(
        asset=g.Asset(generator=meta["generator"], version="2.0", extras=meta),
        scene=0,
        scenes=[g.Scene(nodes=[0])],
        nodes=[g.Node(**node) for node in nodes],
        meshes=[
            g.Mesh(
                name="object",
                primitives=[
                    g.Primitive(attributes=g.Attributes(POSITION=0, NORMAL=3 + len(channels)), indices=1, material=0)
                ],
            )
        ],
        materials=[g.Material(name="affmotion", doubleSided=True)],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
        animations=[_animation(g, [(node, name) for node, name, _ in targets])],
    )
    if suffix == ".glb":
        gltf.set_binary_blob(blob)
        data: bytes | str = b"".join(gltf.save_to_bytes())
    else:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii")
        data = gltf.gltf_to_json()
    return write_atomic(path, data, inputs=inputs)


def _channels(motion: Motion, times: np.ndarray, mode: str, basis: np.ndarray, scale: float) -> list[np.ndarray]:
    """The animated values (float32) at the samples, in glTF's axes and metres, computed a chunk at a time.

    Rigid: translation (F, 3), rotation (F, 4). Affine: translation, rotation U
    (F, 4), scale Σ (F, 3), rotation Vᵀ (F, 4) (:func:`svd_factors`). Only the
    float32 results are kept for every sample; the float64 matrices, factors
    and quaternions exist for one chunk at a time (:func:`sample_chunks`), each
    chunk continuing the factors and quaternion signs of the one before.
    """
    widths = (3, 4) if mode == "rigid" else (3, 4, 3, 4)
    compiled = len(times) >= _COMPILED_FROM  # by the whole animation's length, not a chunk's
    out = [np.empty((len(times), w), dtype=np.float32) for w in widths]
    factors, quats = None, [None, None]
    for start, matrices in sample_chunks(motion, times, rigid=mode == "rigid"):
        stop = start + len(matrices)
        linear = basis @ matrices[:, :3, :3] @ basis.T
        out[0][start:stop] = scale * matrices[:, :3, 3] @ basis.T
        if mode == "rigid":
            rotations = [linear]
        else:
            u, sigma, v = svd_factors(linear, factors, compiled=compiled)
            factors = (u[-1], v[-1])
            out[2][start:stop] = sigma
            rotations = [u, np.swapaxes(v, 1, 2)]
        for k, (column, rotation) in enumerate(zip((1, 3), rotations)):
            q = quaternions(rotation, quats[k])
            quats[k] = q[-1]
            out[column][start:stop] = q
    return out


def _nodes(mode: str, channels: list[np.ndarray]) -> tuple[list[dict[str, Any]], list[tuple[int, str, np.ndarray]]]:
    """The nodes (keyword arguments, at their first sample) and the animated ``(node, path, values)``."""
    if mode == "rigid":
        targets = [(0, "translation", channels[0]), (0, "rotation", channels[1])]
        return [{"name": "motion", "mesh": 0, **_first(targets, 0)}], targets
    paths = ("translation", "rotation", "scale", "rotation")
    targets = [(node, path, value) for node, path, value in zip((0, 0, 1, 2), paths, channels)]
    nodes = [
        {"name": "motion", "children": [1], **_first(targets, 0)},
        {"name": "motion scale", "children": [2], **_first(targets, 1)},
        {"name": "motion rotation", "mesh": 0, **_first(targets, 2)},
    ]
    return nodes, targets


def _first(targets: list[tuple[int, str, np.ndarray]], node: int) -> dict[str, list[float]]:
    """The node's properties at the first sample, as glTF stores them (float32)."""
    return {name: value[0].astype(np.float32).astype(float).tolist() for k, name, value in targets if k == node}


def _buffers(
    g: ModuleType,
    vertices: np.ndarray,
    triangles: np.ndarray,
    seconds: np.ndarray,
    channels: list[np.ndarray],
    normals: np.ndarray,
) -> tuple[list[Any], list[Any], bytes]:
    """Accessors and buffer views (0 positions, 1 indices, 2 times, 3… the channels, then the normals) over one blob."""
    blocks: list[tuple[np.ndarray, str, int, int | None]] = [  # data, type, component type, target
        (vertices.astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER),
        (triangles.astype(np.uint32).ravel(), "SCALAR", g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER),
        (seconds, "SCALAR", g.FLOAT, None),
    ] + [(value.astype(np.float32), "VEC4" if value.shape[1] == 4 else "VEC3", g.FLOAT, None) for value in channels]
    blocks.append((normals.astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER))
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
    return accessors, views, b"".join(chunks)


def _animation(g: ModuleType, targets: list[tuple[int, str]]) -> Any:
    """The animation ``"affmotion"``: channel i drives targets[i] = (node, property) from accessor 3 + i over accessor 2."""
    return g.Animation(
        name="affmotion",
        samplers=[g.AnimationSampler(input=2, output=3 + i, interpolation="LINEAR") for i in range(len(targets))],
        channels=[
            g.AnimationChannel(sampler=i, target=g.AnimationChannelTarget(node=node, path=name))
            for i, (node, name) in enumerate(targets)
        ],
    )
