"""What the figure and export commands draw besides the motion: the keyframes, their times, the object's shape."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import Scene, load_scene


def keyframes_for(args: argparse.Namespace, info: dict[str, Any]) -> tuple[Scene | None, Any, np.ndarray | None]:
    """The scene of ``--keyframes`` (or None), its keyframes (with their times) to mark, and those times.

    Keyframes without times of their own take the motion file's ``keyframe_times``.
    """
    scene = (
        load_scene(args.keyframes, allow_unknown_fields=args.allow_unknown_fields)
        if getattr(args, "keyframes", None)
        else None
    )
    times = None
    if "keyframe_times" in info:
        times = np.asarray(info["keyframe_times"], dtype=float)
    keys = None
    if scene is not None:
        keys = scene.keyframes
        if keys.times is None and times is not None and times.size == len(keys):
            keys = keys.with_times(times)
        times = keys.times if keys.times is not None else times
    return scene, keys, times


def shape_for(args: argparse.Namespace, scene: Scene | None, dim: int) -> Any:
    """The shape to draw: ``--shape``, else the keyframe file's, else a letter K (2D) or a cube (3D)."""
    from ..model.shapes import Shape

    if getattr(args, "shape", None):
        shape = Shape.primitive(args.shape)
    elif scene is not None and scene.shape is not None:
        shape = scene.shape
    else:
        shape = Shape.primitive("letter_k" if dim == 2 else "cube")
    if shape.dim != dim:
        raise InputError(f"the shape is {shape.dim}D but the motion is {dim}D")
    return shape
