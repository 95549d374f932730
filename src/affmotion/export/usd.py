"""The moving object as a USD stage (needs ``affmotion[usd]``: usd-core).

An ``Xform`` animated by the full affine matrix (``xformOp:transform``) or
by the rigidified motion (``xformOp:translate`` and ``xformOp:orient``),
with the object's ``Mesh`` under it; frame k is time code k. usd-core
(``pxr``) is imported only when a stage is written.
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_motion
from .._version import __version__
from ..errors import InputError
from ..io import write_atomic_with
from ._common import (
    Info,
    check_mesh,
    check_suffix,
    comment_lines,
    metadata,
    quaternions,
    require,
    rigid_matrices,
    sample,
)

__all__ = ["USD_SUFFIXES", "export_usd"]

USD_SUFFIXES = (".usda", ".usdc", ".usd")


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
    check_suffix(path, USD_SUFFIXES, "a USD stage")
    check_motion(motion, dims=(2, 3))
    v, f = check_mesh(vertices, triangles)
    if not (isinstance(meters_per_unit, (int, float)) and math.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise InputError(f"Expected a positive `meters_per_unit`, got {meters_per_unit!r}.")
    frames, times, matrices = sample(motion, fps)
    if rigid:
        matrices = rigid_matrices(motion, times)
    Usd = require("pxr.Usd", "usd-core", "usd")
    UsdGeom = importlib.import_module("pxr.UsdGeom")

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    root = UsdGeom.Xform.Define(stage, "/affmotion")
    stage.SetDefaultPrim(root.GetPrim())
    _animate(UsdGeom.Xform.Define(stage, "/affmotion/motion"), frames, matrices, rigid)
    _add_mesh(stage, v, f)
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(frames[-1]))
    layer = stage.GetRootLayer()
    _describe(layer, times, rigid, info)
    return write_atomic_with(path, lambda temporary: _usd_export(layer, temporary), inputs=inputs)


def _animate(xform: Any, frames: np.ndarray, matrices: np.ndarray, rigid: bool) -> None:
    """Time samples at frames (F,) of the full matrices (F, 4, 4), or of translate/orient where ``rigid``."""
    from pxr import Gf, Usd, UsdGeom

    precision = UsdGeom.XformOp.PrecisionDouble
    codes = [Usd.TimeCode(float(k)) for k in frames]
    if rigid:
        translate, orient = xform.AddTranslateOp(precision), xform.AddOrientOp(precision)
        quats = quaternions(matrices[:, :3, :3]).tolist()
        for code, m, (x, y, z, w) in zip(codes, matrices, quats):
            translate.Set(Gf.Vec3d(*m[:3, 3].tolist()), code)
            orient.Set(Gf.Quatd(w, Gf.Vec3d(x, y, z)), code)
    else:
        transform = xform.AddTransformOp(precision)
        for code, m in zip(codes, np.swapaxes(matrices, 1, 2).tolist()):  # USD multiplies row vectors
            transform.Set(Gf.Matrix4d(m), code)


def _add_mesh(stage: Any, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """The ``Mesh`` ``/affmotion/motion/object``: vertices (V, 3), triangles (F, 3), double-sided."""
    from pxr import UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, "/affmotion/motion/object")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(vertices.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(triangles.shape[0], 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(triangles.astype(np.int32).ravel()))
    extent = np.stack([vertices.min(axis=0), vertices.max(axis=0)]).astype(np.float32)
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(extent))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(True)


def _describe(layer: Any, times: np.ndarray, rigid: bool, info: Info) -> None:
    """What made the stage: the layer's ``documentation`` and ``customLayerData["affmotion"]``."""
    layer.documentation = (
        "; ".join(comment_lines(info)) + f"; {'rigidified' if rigid else 'affine'} motion, time = a + frame / fps"
    )
    layer.customLayerData = {
        "affmotion": {
            "version": __version__,
            "motion": "rigidified" if rigid else "affine",
            "domain": f"[{float(times[0])!r}, {float(times[-1])!r}]",
            "info": json.dumps(metadata(info)),
        }
    }


def _usd_export(layer: Any, temporary: str) -> None:
    if not layer.Export(temporary):
        raise OSError(f"usd-core could not write {temporary}.")
