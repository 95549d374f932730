"""The moving object as glTF 2.0 with a node animation (needs ``affmotion[gltf]``: pygltflib).

A node animated by translation and rotation of the rigidified motion, or by
translation, rotation and scale where the affine motion has no shear.
pygltflib is imported only when a file is written.
"""

from __future__ import annotations

import base64
import os
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_choice, check_motion
from ..errors import ComputationError
from ..io import write_atomic
from ._common import Info, check_mesh, check_suffix, metadata, quaternions, require, rigid_matrices, sample

__all__ = ["GLTF_SUFFIXES", "export_gltf"]

GLTF_SUFFIXES = (".glb", ".gltf")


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
        For another suffix or bad shapes; in rigid mode where det A(t) <= 0
        (ask :func:`rigidifiable` first), naming the sample time t.
    ComputationError
        In affine mode where A(t) shears or is singular, naming the sample
        time t.
    """
    suffix = check_suffix(path, GLTF_SUFFIXES, "glTF")
    mode = check_choice(mode, "mode", ("rigid", "affine"))
    check_motion(motion, dims=(2, 3))
    v, f = check_mesh(vertices, triangles)
    frames, times, matrices = sample(motion, fps)
    channels = _channels(motion, times, matrices, mode, float(shear_tol))
    g = require("pygltflib", "pygltflib", "gltf")
    seconds = (frames / float(fps)).astype(np.float32)
    accessors, views, blob = _buffers(g, v, f, seconds, channels)
    meta = metadata(info)
    meta["motion"] = "rigidified" if mode == "rigid" else "affine (translation, rotation, scale)"
    meta["time"] = "seconds from the start of the motion's domain"
    gltf = g.GLTF2(
        asset=g.Asset(generator=meta["generator"], version="2.0", extras=meta),
        scene=0,
        scenes=[g.Scene(nodes=[0])],
        nodes=[g.Node(name="motion", mesh=0, **{name: value[0].tolist() for name, value in channels.items()})],
        meshes=[
            g.Mesh(name="object", primitives=[g.Primitive(attributes=g.Attributes(POSITION=0), indices=1, material=0)])
        ],
        materials=[g.Material(name="affmotion", doubleSided=True)],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
        animations=[_animation(g, list(channels))],
    )
    if suffix == ".glb":
        gltf.set_binary_blob(blob)
        data: bytes | str = b"".join(gltf.save_to_bytes())
    else:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii")
        data = gltf.gltf_to_json()
    return write_atomic(path, data, inputs=inputs)


def _channels(motion: object, times: np.ndarray, matrices: np.ndarray, mode: str, tol: float) -> dict[str, np.ndarray]:
    """The animated node properties at the samples: translation (F, 3), rotation (F, 4) and, affine, scale (F, 3)."""
    if mode == "rigid":
        matrices = rigid_matrices(motion, times)
        rotations, scales = matrices[:, :3, :3], None
    else:
        rotations, scales = _scale_decomposition(matrices, times, tol)
    channels = {"translation": matrices[:, :3, 3], "rotation": quaternions(rotations)}
    if scales is not None:
        channels["scale"] = scales
    return channels


def _buffers(
    g: ModuleType, vertices: np.ndarray, triangles: np.ndarray, seconds: np.ndarray, channels: dict[str, np.ndarray]
) -> tuple[list[Any], list[Any], bytes]:
    """Accessors and buffer views (0 positions, 1 indices, 2 times, 3… the channels) over one binary blob."""
    blocks: list[tuple[np.ndarray, str, int, int | None]] = [  # data, type, component type, target
        (vertices.astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER),
        (triangles.astype(np.uint32).ravel(), "SCALAR", g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER),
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
    return accessors, views, b"".join(chunks)


def _animation(g: ModuleType, names: list[str]) -> Any:
    """The animation ``"affmotion"``: channel i drives node 0's property names[i] from accessor 3 + i over accessor 2."""
    return g.Animation(
        name="affmotion",
        samplers=[g.AnimationSampler(input=2, output=3 + i, interpolation="LINEAR") for i in range(len(names))],
        channels=[
            g.AnimationChannel(sampler=i, target=g.AnimationChannelTarget(node=0, path=name))
            for i, name in enumerate(names)
        ],
    )
