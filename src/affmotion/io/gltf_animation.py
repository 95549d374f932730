"""Keyframes from a glTF 2.0 node animation (``affmotion convert anim.glb``; needs ``affmotion[gltf]``: pygltflib).

The keyframes are one node's world matrix — its local ``T · R · S`` (or its
static ``matrix``) composed through its parents — at the animation's sample
times: every key time of the channels that move the node or one of its
ancestors. Between a channel's keys its sampler's interpolation holds
(``LINEAR``, spherical for rotations; ``STEP``; ``CUBICSPLINE``, Hermite with
the stored tangents); before its first key and after its last it holds the
end value, as the specification says.

Conventions, the inverse of :func:`affmotion.export.export_gltf`: glTF is
Y-up and in metres, so the matrices are converted to the axes ``up`` and the
length ``units`` asked for (``[C A Cᵀ | s C v]`` with C from Y-up to ``up``
and s the units per metre, :func:`~affmotion.io.axes.convert_matrices`), and
the times are ``t = seconds / time_scale``. glTF stores float32: a motion
exported and read back agrees to about 1e-7 relative.

Which node: the one given by name; without a name, the animated node with no
animated node below it when there is exactly one (the mesh-holding end of the
three-node chain affmotion writes, or the one node of a rigid export);
otherwise the error lists the candidates. A file with several animations
needs ``animation`` (a name or an index).

What is refused, as :class:`~affmotion.errors.FileFormatError` naming the
file: what pygltflib cannot parse, a buffer, view or accessor out of range,
sparse accessors, key times that do not increase, output counts that do not
match the inputs, a node hierarchy with cycles or shared children, and fewer
than two sample times.
"""

from __future__ import annotations

import base64
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from .._validation import check_positive_int, did_you_mean
from ..errors import FileFormatError, InputError
from ..model.keyframes import Keyframes
from .axes import UNITS, change_of_basis, check_time_scale, check_units, check_up, convert_matrices
from .optional import require

__all__ = ["GLTF_SUFFIXES", "read_gltf"]

GLTF_SUFFIXES = (".glb", ".gltf")

_PATHS = ("translation", "rotation", "scale")  # what moves a node ("weights" morphs its mesh)
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_COMPONENTS = {  # componentType -> (dtype, divisor of a normalized integer)
    5120: (np.dtype("<i1"), 127.0),
    5121: (np.dtype("<u1"), 255.0),
    5122: (np.dtype("<i2"), 32767.0),
    5123: (np.dtype("<u2"), 65535.0),
    5125: (np.dtype("<u4"), None),
    5126: (np.dtype("<f4"), None),
}


@dataclass(frozen=True)
class _Channel:
    """One animated property of a node: key times (K,), values (K, w) or (K, 3, w) for CUBICSPLINE."""

    node: int
    path: str
    times: np.ndarray
    values: np.ndarray
    interpolation: str


def read_gltf(
    path: str | os.PathLike,
    node: str | None = None,
    *,
    up: str = "z",
    units: str = "m",
    time_scale: float = 1.0,
    animation: str | int | None = None,
    every: int = 1,
) -> Keyframes:
    """A glTF node's world matrices at the animation's sample times, as keyframes (the module's conventions).

    Parameters
    ----------
    path : path-like
        ``.glb`` or ``.gltf`` (buffers embedded or in files beside it).
    node : str, optional
        The node's name; default: the one animated node with no animated node below it.
    up : {"z", "y"}, default "z"
        The axis that points up in the keyframes.
    units : str, default "m"
        The keyframes' length unit, one of :data:`~affmotion.io.axes.UNITS`.
    time_scale : float, default 1
        Seconds per unit of the keyframes' time t.
    animation : str or int, optional
        Which animation, where the file has several.
    every : int, default 1
        Keep every ``every``-th sample time, from the first.

    Returns
    -------
    Keyframes
        3D homogeneous matrices (M, 4, 4) at increasing times.

    Raises
    ------
    ImportError
        Without pygltflib (naming ``pip install 'affmotion[gltf]'``).
    FileFormatError
        For a file that is not a readable glTF animation (see the module), naming it.
    InputError
        For a node or animation the file does not have, or several candidates (listing them).
    """
    up, units, time_scale = check_up(up), check_units(units), check_time_scale(time_scale)
    every = check_positive_int(every, "every", minimum=1)
    source = Path(path)
    gltf = _load(source)
    parents = _parents(gltf, source)
    channels = _channels(gltf, source, _buffers(gltf, source), _pick_animation(gltf, source, animation))
    chosen = _pick_node(gltf, source, parents, {c.node for c in channels}, node)
    chain = _chain(chosen, parents)
    moving = [c for c in channels if c.node in chain]
    times = np.unique(np.concatenate([c.times for c in moving]))[::every]
    if times.size < 2:
        raise FileFormatError(
            f"{source}: the animation of node {_name(gltf, chosen)!r} has {times.size} sample time(s) kept; a motion needs at least 2"
        )
    world = np.broadcast_to(np.eye(4), (times.size, 4, 4))
    for k in reversed(chain):  # root first
        world = world @ _local(gltf.nodes[k], [c for c in moving if c.node == k], times)
    matrices = convert_matrices(world, change_of_basis("y", up), 1.0 / UNITS[units])
    return Keyframes(matrices=matrices, times=times / time_scale)


def _load(source: Path) -> Any:
    pygltflib = require("pygltflib", "pygltflib", "gltf", "Reading glTF")
    if not source.is_file():
        raise FileFormatError(f"{source}: no such file")
    try:
        with warnings.catch_warnings():  # pygltflib warns (to open an issue) on chunks it does not know
            warnings.simplefilter("ignore")
            gltf = pygltflib.GLTF2().load(str(source))
    except Exception as error:  # a third-party parser on any bytes: say so, naming the file
        raise FileFormatError(f"{source}: not a readable glTF file ({type(error).__name__}: {error})") from None
    if gltf is None:
        raise FileFormatError(f"{source}: not a readable glTF file")
    return gltf


def _name(gltf: Any, k: int) -> str:
    return gltf.nodes[k].name or f"node {k}"


def _parents(gltf: Any, source: Path) -> list[int | None]:
    """Each node's parent (None for a root); FileFormatError for a child index out of range or a second parent."""
    count = len(gltf.nodes)
    parents: list[int | None] = [None] * count
    for k, item in enumerate(gltf.nodes):
        for child in item.children or []:
            if not (isinstance(child, int) and 0 <= child < count) or child == k or parents[child] is not None:
                raise FileFormatError(
                    f"{source}: nodes[{k}].children: {child!r} is no node of its own (glTF nodes form trees)"
                )
            parents[child] = k
    for k in range(count):  # a cycle has no root: walking up from it never ends
        seen, j = set(), k
        while j is not None:
            if j in seen:
                raise FileFormatError(f"{source}: the nodes' children form a cycle through node {k}")
            seen.add(j)
            j = parents[j]
    return parents


def _chain(k: int, parents: list[int | None]) -> list[int]:
    """The node and its ancestors, the node first."""
    chain = [k]
    while parents[chain[-1]] is not None:
        chain.append(parents[chain[-1]])
    return chain


def _pick_animation(gltf: Any, source: Path, animation: str | int | None) -> Any:
    animations = gltf.animations or []
    names = [a.name or f"animation {k}" for k, a in enumerate(animations)]
    if not animations:
        raise FileFormatError(f"{source}: has no animation")
    if animation is None:
        if len(animations) > 1:
            raise InputError(
                f"{source}: has {len(animations)} animations; say which with `animation` (--animation NAME; it has: {', '.join(names)})"
            )
        return animations[0]
    if isinstance(animation, int) and not isinstance(animation, bool) and 0 <= animation < len(animations):
        return animations[animation]
    if animation in names:
        return animations[names.index(animation)]
    raise InputError(
        f"{source}: no animation {animation!r}{did_you_mean(str(animation), names)} (it has: {', '.join(names)})"
    )


def _pick_node(gltf: Any, source: Path, parents: list[int | None], animated: set[int], node: str | None) -> int:
    """The node asked for by name, or the one animated node without an animated descendant."""
    if node is not None:
        found = [k for k, item in enumerate(gltf.nodes) if item.name == node]
        names = [_name(gltf, k) for k in range(len(gltf.nodes))]
        if len(found) != 1:
            what = "several nodes are" if found else "no node is"
            raise InputError(f"{source}: {what} named {node!r}{did_you_mean(node, names)} (it has: {', '.join(names)})")
        if not animated & set(_chain(found[0], parents)):
            raise InputError(f"{source}: node {node!r} does not move: neither it nor a node above it is animated")
        return found[0]
    below = {j for k in animated for j in _chain(k, parents)[1:]}  # animated nodes' ancestors
    ends = sorted(k for k in animated if k not in below)
    if len(ends) != 1:
        names = ", ".join(repr(_name(gltf, k)) for k in ends)
        raise InputError(
            f"{source}: {len(ends)} animated nodes could be meant; say which with `node` (--node NAME): {names}"
        )
    return ends[0]


def _buffers(gltf: Any, source: Path) -> list[bytes]:
    """Every buffer's bytes: the GLB binary chunk, a data URI, or a file beside the .gltf."""
    out = []
    for k, buffer in enumerate(gltf.buffers or []):
        uri = buffer.uri
        try:
            if uri is None:
                data = gltf.binary_blob() or b""
            elif uri.startswith("data:"):
                data = base64.b64decode(uri.partition(",")[2], validate=False)
            else:
                relative = Path(unquote(uri))
                if relative.is_absolute():
                    raise FileFormatError(f"{source}: buffers[{k}].uri: {uri!r} is absolute; glTF buffers are relative")
                data = (source.parent / relative).read_bytes()
        except (OSError, ValueError) as error:
            raise FileFormatError(f"{source}: buffers[{k}]: cannot read it ({error})") from None
        if len(data) < (buffer.byteLength or 0):
            raise FileFormatError(
                f"{source}: buffers[{k}] holds {len(data)} bytes, byteLength says {buffer.byteLength}"
            )
        out.append(data)
    return out


def _accessor(gltf: Any, source: Path, buffers: list[bytes], index: Any) -> np.ndarray:
    """Accessor ``index`` as float64 (count, width); normalized integers scaled to [-1, 1]."""
    accessors = gltf.accessors or []
    if not (isinstance(index, int) and 0 <= index < len(accessors)):
        raise FileFormatError(f"{source}: accessor {index!r} does not exist (the file has {len(accessors)})")
    where = f"{source}: accessors[{index}]"
    acc = accessors[index]
    if acc.sparse is not None:
        raise FileFormatError(f"{where}: sparse accessors are not supported")
    if acc.componentType not in _COMPONENTS or acc.type not in ("SCALAR", "VEC3", "VEC4"):
        raise FileFormatError(f"{where}: {acc.type} of component type {acc.componentType} is no animation data")
    dtype, divisor = _COMPONENTS[acc.componentType]
    width, count = _WIDTHS[acc.type], acc.count
    if not (isinstance(count, int) and count >= 0):
        raise FileFormatError(f"{where}: count {count!r} is no count")
    if acc.bufferView is None:
        return np.zeros((count, width))  # the specification: all zeros
    views = gltf.bufferViews or []
    if not (isinstance(acc.bufferView, int) and 0 <= acc.bufferView < len(views)):
        raise FileFormatError(f"{where}: bufferView {acc.bufferView!r} does not exist")
    view = views[acc.bufferView]
    if not (isinstance(view.buffer, int) and 0 <= view.buffer < len(buffers)):
        raise FileFormatError(f"{where}: its buffer {view.buffer!r} does not exist")
    item = dtype.itemsize * width
    stride = view.byteStride or item
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    end = start + (stride * (count - 1) + item if count else 0)
    view_end = (view.byteOffset or 0) + (view.byteLength or 0)
    if start < 0 or stride < item or end > view_end or view_end > len(buffers[view.buffer]):
        raise FileFormatError(f"{where}: {count} items of {item} bytes run past the end of their buffer view or buffer")
    data = np.ndarray(
        (count, width), dtype=dtype, buffer=buffers[view.buffer], offset=start, strides=(stride, dtype.itemsize)
    )
    values = data.astype(float)
    if divisor is not None:
        values = np.maximum(values / divisor, -1.0)
    if not np.all(np.isfinite(values)):
        raise FileFormatError(f"{where}: holds values that are not finite")
    return values


def _channels(gltf: Any, source: Path, buffers: list[bytes], animation: Any) -> list[_Channel]:
    """The animation's channels that move nodes, each checked: increasing times, as many values as times."""
    out = []
    samplers = animation.samplers or []
    for k, channel in enumerate(animation.channels or []):
        target = channel.target
        if target is None or target.path not in _PATHS or target.node is None:
            continue
        if not (isinstance(target.node, int) and 0 <= target.node < len(gltf.nodes)):
            raise FileFormatError(f"{source}: channel {k} targets node {target.node!r}, which does not exist")
        if not (isinstance(channel.sampler, int) and 0 <= channel.sampler < len(samplers)):
            raise FileFormatError(f"{source}: channel {k}: sampler {channel.sampler!r} does not exist")
        sampler = samplers[channel.sampler]
        interpolation = sampler.interpolation or "LINEAR"
        if interpolation not in ("LINEAR", "STEP", "CUBICSPLINE"):
            raise FileFormatError(f"{source}: channel {k}: unknown interpolation {interpolation!r}")
        times = _accessor(gltf, source, buffers, sampler.input)[:, 0]
        values = _accessor(gltf, source, buffers, sampler.output)
        width = 4 if target.path == "rotation" else 3
        per_key = 3 if interpolation == "CUBICSPLINE" else 1
        if times.size == 0 or np.any(np.diff(times) <= 0):
            raise FileFormatError(f"{source}: channel {k}: the key times must increase (and there must be some)")
        if values.shape != (per_key * times.size, width):
            raise FileFormatError(
                f"{source}: channel {k} ({target.path}): {values.shape[0]} values of width {values.shape[1]} "
                f"for {times.size} key times, expected {per_key * times.size} of width {width}"
            )
        if per_key == 3:
            values = values.reshape(times.size, 3, width)
        out.append(_Channel(target.node, target.path, times, values, interpolation))
    if not out:
        raise FileFormatError(f"{source}: its animation moves no node (no translation, rotation or scale channel)")
    return out


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (n, 4) by u (n,), the short way round."""
    dot = np.einsum("ij,ij->i", q0, q1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot).clip(max=1.0)
    angle = np.arccos(dot)
    sin = np.sin(angle)
    near = sin < 1e-9  # (nearly) the same rotation: a straight line is as good and does not divide by 0
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1.0 - u, np.sin((1.0 - u) * angle) / safe)
    b = np.where(near, u, np.sin(u * angle) / safe)
    q = a[:, None] * q0 + b[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _evaluate(channel: _Channel, times: np.ndarray) -> np.ndarray:
    """The channel's value (F, w) at each time, by its interpolation; the end values outside its keys."""
    keys, values = channel.times, channel.values
    points = values[:, 1] if channel.interpolation == "CUBICSPLINE" else values
    if keys.size == 1:
        return np.repeat(points[:1], times.size, axis=0)
    i = np.clip(np.searchsorted(keys, times, side="right") - 1, 0, keys.size - 2)
    span = keys[i + 1] - keys[i]
    u = np.clip((times - keys[i]) / span, 0.0, 1.0)
    if channel.interpolation == "STEP":
        out = np.where((u >= 1.0)[:, None], points[i + 1], points[i])
    elif channel.interpolation == "LINEAR":
        if channel.path == "rotation":
            return _slerp(points[i], points[i + 1], u)
        out = (1.0 - u)[:, None] * points[i] + u[:, None] * points[i + 1]
    else:  # CUBICSPLINE: Hermite with out-tangent of key i and in-tangent of key i + 1, scaled by the span
        u2, u3 = u * u, u * u * u
        out = (
            (2 * u3 - 3 * u2 + 1)[:, None] * points[i]
            + ((u3 - 2 * u2 + u) * span)[:, None] * values[i, 2]
            + (-2 * u3 + 3 * u2)[:, None] * points[i + 1]
            + ((u3 - u2) * span)[:, None] * values[i + 1, 0]
        )
    if channel.path == "rotation":
        out = out / np.linalg.norm(out, axis=1, keepdims=True)
    return out


def _local(item: Any, channels: list[_Channel], times: np.ndarray) -> np.ndarray:
    """A node's local matrices (F, 4, 4): its static ``matrix``, or T · R · S with the animated parts."""
    if item.matrix is not None and not channels:
        return np.broadcast_to(np.asarray(item.matrix, dtype=float).reshape(4, 4).T, (times.size, 4, 4))
    parts = {
        "translation": np.asarray(item.translation or [0.0, 0.0, 0.0], dtype=float),
        "rotation": np.asarray(item.rotation or [0.0, 0.0, 0.0, 1.0], dtype=float),
        "scale": np.asarray(item.scale or [1.0, 1.0, 1.0], dtype=float),
    }
    values = {name: np.broadcast_to(value, (times.size, value.size)) for name, value in parts.items()}
    for channel in channels:
        values[channel.path] = _evaluate(channel, times)
    x, y, z, w = np.moveaxis(values["rotation"] / np.linalg.norm(values["rotation"], axis=1, keepdims=True), 1, 0)
    rotation = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )
    out = np.zeros((times.size, 4, 4))
    out[:, :3, :3] = rotation * values["scale"][:, None, :]
    out[:, :3, 3] = values["translation"]
    out[:, 3, 3] = 1.0
    return out
