"""The moving object as a USD stage (needs ``affmotion[usd]``: usd-core).

An ``Xform`` animated by the full affine matrix (``xformOp:transform``) or
by the rigidified motion (``xformOp:translate`` and ``xformOp:orient``),
with the object's ``Mesh`` under it; beside it, unanimated, the exact sweep
surfaces as ``NurbsPatch``\\ es and point trajectories as ``NurbsCurves``.
Time codes are 24 a second of the motion's time (:data:`TIME_CODES_PER_SECOND`). usd-core (``pxr``) is
imported only when a stage is written.
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_motion
from .._version import __version__
from ..errors import InputError
from ..io import json_text, write_atomic_with
from ..model.motion import Motion
from ..model.sweep import NurbsCurve, SweepSurface, as_profile
from ._common import (
    UNITS,
    Info,
    animation_times,
    check_mesh,
    check_suffix,
    check_time_scale,
    check_units,
    check_up,
    comment_lines,
    lift,
    metadata,
    quaternions,
    require,
    sample_chunks,
)

__all__ = ["TIME_CODES_PER_SECOND", "USD_SUFFIXES", "export_usd", "time_codes"]

USD_SUFFIXES = (".usda", ".usdc", ".usd")


def export_usd(
    motion: Motion,
    vertices: ArrayLike,
    triangles: ArrayLike,
    path: str | os.PathLike,
    *,
    fps: float = 24.0,
    rigid: bool = False,
    time_scale: float = 1.0,
    keyframe_times: ArrayLike | None = None,
    up: str = "z",
    units: str = "m",
    surfaces: Iterable[SweepSurface] = (),
    curves: Iterable[Any] = (),
    meters_per_unit: float | None = None,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write the moving object as a USD stage (needs ``affmotion[usd]``).

    ``/affmotion`` (the default prim) holds the ``Xform`` ``/affmotion/motion``
    and under it the ``Mesh`` ``object`` (the vertices as given, in the
    object's frame). The Xform is animated: by default its
    ``xformOp:transform`` holds the full affine matrix at every sample, as a
    double ``matrix4d`` — transposed, because USD multiplies row vectors;
    with ``rigid=True`` the rigidified motion ``x ↦ v(t) + U(t) x``
    (:func:`affmotion.rigidify`) as ``xformOp:translate`` and
    ``xformOp:orient`` (double3 and quatd).

    Beside the Xform, not animated: each sweep surface as the exact
    ``NurbsPatch`` ``/affmotion/sweep_k`` (u the profile's parameter, v = t;
    the same knots, weights and control points — as USD's float3 — with u
    varying fastest in ``points``), and the curves as one ``NurbsCurves``
    ``/affmotion/trajectories``.

    Conventions: 24 time codes a second from t = 0 (:data:`TIME_CODES_PER_SECOND`):
    the sample at the motion's parameter t has the time code
    ``24 · time_scale · t`` (:func:`time_codes`), ``timeCodesPerSecond = 24``
    and ``framesPerSecond = fps``, so it plays at ``time_scale · t`` seconds,
    time offset kept, both where the reader honours ``timeCodesPerSecond``
    (usdview) and where it reads time codes as frames of a 24 fps scene
    (Blender's default). Samples at :func:`animation_times`: a grid of
    ``fps`` per second and every keyframe time exactly (fractional time codes
    where ``fps`` is not 24); ``startTimeCode`` and ``endTimeCode`` are the
    ends of the domain. The samples are made and handed to USD a chunk at a
    time, so memory stays bounded for long motions at high rates. The stage keeps the input's axes and units and says
    which: ``upAxis = up`` and ``metersPerUnit`` of ``units``. What made it is
    in ``customLayerData["affmotion"]`` and the layer's ``doc``.

    Parameters
    ----------
    motion : object with the motion protocol
        ``motion(t)``, ``domain``, ``dim`` (2 or 3; a planar motion keeps z).
    vertices : array-like, shape (V, 3) or (V, 2)
    triangles : array-like of int, shape (F, 3)
    path : path-like
        ``.usda`` (text), ``.usdc`` or ``.usd`` (binary crate).
    fps : float, default 24
        Samples per second.
    rigid : bool, default False
    time_scale : float, default 1
        Seconds per unit of t.
    keyframe_times : array-like, shape (K,), optional
        Parameters sampled exactly (time codes of their own).
    up : {"z", "y"}, default "z"
        The axis pointing up in the input.
    units : str, default "m"
        The input's length unit, one of :data:`~affmotion.export.UNITS`.
    surfaces : iterable of SweepSurface
    curves : iterable
        Each a scipy BSpline, NurbsCurve or tuple (see :func:`export_3dm`).
    meters_per_unit : float, optional
        Deprecated: give ``units``.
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
        For another suffix, bad shapes or options; with ``rigid=True`` where
        det A(t) <= 0 (no rotation is nearest), naming t.
    """
    check_suffix(path, USD_SUFFIXES, "a USD stage")
    check_motion(motion, dims=(2, 3))
    v, f = check_mesh(vertices, triangles)
    up, units, time_scale = check_up(up), check_units(units), check_time_scale(time_scale)
    scale = UNITS[units]
    if meters_per_unit is not None:
        warnings.warn("export_usd(meters_per_unit=...) is deprecated: give units='m', 'mm', ….", DeprecationWarning, 2)
        if not (isinstance(meters_per_unit, (int, float)) and np.isfinite(meters_per_unit) and meters_per_unit > 0):
            raise InputError(f"Expected a positive `meters_per_unit`, got {meters_per_unit!r}.")
        scale = float(meters_per_unit)
    patches = [_check_surface(s) for s in surfaces]
    profiles = [as_profile(c) for c in curves]
    times = animation_times(motion.domain, fps, time_scale, keyframe_times)
    Usd = require("pxr.Usd", "usd-core", "usd")
    UsdGeom = importlib.import_module("pxr.UsdGeom")

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, scale)
    root = UsdGeom.Xform.Define(stage, "/affmotion")
    stage.SetDefaultPrim(root.GetPrim())
    codes = time_codes(times, time_scale)
    _animate(UsdGeom.Xform.Define(stage, "/affmotion/motion"), codes, sample_chunks(motion, times, rigid=rigid), rigid)
    _add_mesh(stage, v, f)
    for k, surface in enumerate(patches):
        _add_patch(stage, f"/affmotion/sweep_{k}", surface)
    if profiles:
        _add_curves(stage, "/affmotion/trajectories", profiles)
    stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(float(codes[0]))
    stage.SetEndTimeCode(float(codes[-1]))
    layer = stage.GetRootLayer()
    _describe(layer, times, rigid, fps, time_scale, up, units, info)
    return write_atomic_with(path, lambda temporary: _usd_export(layer, temporary), inputs=inputs)


def _check_surface(surface: Any) -> SweepSurface:
    if not isinstance(surface, SweepSurface):
        raise InputError(f"Expected `surfaces` to hold SweepSurfaces, got {type(surface).__name__}.")
    if surface.dim > 3:
        raise InputError(f"Expected `surfaces` in at most 3 dimensions for USD, got {surface.dim}.")
    return surface


TIME_CODES_PER_SECOND = 24.0
"""USD time codes per second of every stage written: 24, USD's default and the frame rate of a new Blender scene.

Blender's USD importer (5.0) reads a time code as a frame number and keeps
the scene's frame rate, ignoring the stage's ``timeCodesPerSecond`` and
``framesPerSecond``; with 24 time codes a second a stage plays at its real
speed both there (in a scene at the default 24 fps) and in readers that honour
``timeCodesPerSecond`` (usdview), whatever ``fps`` sampled it. The samples at
``fps`` per second sit at fractional time codes where ``fps`` is not 24.
"""


def time_codes(times: ArrayLike, time_scale: float = 1.0) -> np.ndarray:
    """The USD time codes of motion parameters: ``24 · time_scale · t`` (:data:`TIME_CODES_PER_SECOND`).

    Parameters
    ----------
    times : array-like, shape (F,)
    time_scale : float, default 1
        Seconds per unit of t.

    Returns
    -------
    ndarray, shape (F,)

    Examples
    --------
    >>> time_codes([10.0, 10.5, 13.0])   # keyframes at t = 10..13 play from 10 s on
    array([240., 252., 312.])
    >>> time_codes([0.0, 1 / 30, 2 / 30]).round(12).tolist()   # samples at 30 fps
    [0.0, 0.8, 1.6]
    """
    return np.asarray(times, dtype=float) * (TIME_CODES_PER_SECOND * float(time_scale))


def _animate(xform: Any, codes: np.ndarray, chunks: Iterator[tuple[int, np.ndarray]], rigid: bool) -> None:
    """Time samples at the time codes (F,) of the full matrices, or of translate/orient where ``rigid``.

    ``chunks`` yields ``(start, matrices (m, 4, 4))`` (:func:`sample_chunks`): the
    Python objects USD is given are made a chunk at a time, never for every sample at once.
    """
    from pxr import Gf, Usd, UsdGeom

    precision = UsdGeom.XformOp.PrecisionDouble
    if rigid:
        translate, orient = xform.AddTranslateOp(precision), xform.AddOrientOp(precision)
    else:
        transform = xform.AddTransformOp(precision)
    previous = None
    for start, matrices in chunks:
        part = [Usd.TimeCode(float(code)) for code in codes[start : start + len(matrices)]]
        if rigid:
            quats = quaternions(matrices[:, :3, :3], previous)
            previous = quats[-1]
            for code, v, (x, y, z, w) in zip(part, matrices[:, :3, 3].tolist(), quats.tolist()):
                translate.Set(Gf.Vec3d(*v), code)
                orient.Set(Gf.Quatd(w, Gf.Vec3d(x, y, z)), code)
        else:
            for code, m in zip(part, np.swapaxes(matrices, 1, 2).tolist()):  # USD multiplies row vectors
                transform.Set(Gf.Matrix4d(m), code)


def _add_patch(stage: Any, path: str, surface: SweepSurface) -> None:
    """A ``NurbsPatch`` with the surface's knots, orders, ranges, control points (u fastest) and weights."""
    from pxr import UsdGeom, Vt

    n_u, n_t, _ = surface.control_points.shape
    # USD lists the control points row by row of v, u varying fastest (as RenderMan's NuPatch).
    points = np.swapaxes(lift(surface.control_points, 3), 0, 1).reshape(-1, 3)
    patch = UsdGeom.NurbsPatch.Define(stage, path)
    patch.CreateUVertexCountAttr(int(n_u))
    patch.CreateVVertexCountAttr(int(n_t))
    patch.CreateUOrderAttr(int(surface.degree_u + 1))
    patch.CreateVOrderAttr(int(surface.degree_t + 1))
    patch.CreateUKnotsAttr(Vt.DoubleArray.FromNumpy(np.asarray(surface.knots_u, dtype=float)))
    patch.CreateVKnotsAttr(Vt.DoubleArray.FromNumpy(np.asarray(surface.knots_t, dtype=float)))
    patch.CreateURangeAttr(surface.domain_u)
    patch.CreateVRangeAttr(surface.domain_t)
    patch.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    if surface.weights is not None:
        patch.CreatePointWeightsAttr(Vt.DoubleArray.FromNumpy(np.ascontiguousarray(surface.weights.T).ravel()))
    # Positive weights keep the surface in the convex hull of its control points: a valid extent.
    patch.CreateExtentAttr(
        Vt.Vec3fArray.FromNumpy(np.stack([points.min(axis=0), points.max(axis=0)]).astype(np.float32))
    )
    patch.CreateDoubleSidedAttr(True)


def _add_curves(stage: Any, path: str, curves: list[NurbsCurve]) -> None:
    """One ``NurbsCurves`` prim holding every curve: counts, orders, concatenated knots, ranges, points, weights."""
    from pxr import Gf, UsdGeom, Vt

    prim = UsdGeom.NurbsCurves.Define(stage, path)
    points = np.concatenate([lift(c.control_points, 3) for c in curves])
    prim.CreateCurveVertexCountsAttr(Vt.IntArray([int(c.control_points.shape[0]) for c in curves]))
    prim.CreateOrderAttr(Vt.IntArray([c.degree + 1 for c in curves]))
    prim.CreateKnotsAttr(Vt.DoubleArray.FromNumpy(np.concatenate([c.knots for c in curves])))
    prim.CreateRangesAttr(Vt.Vec2dArray([Gf.Vec2d(*c.domain) for c in curves]))
    prim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    if any(c.rational for c in curves):
        weights = np.concatenate(
            [np.ones(c.control_points.shape[0]) if c.weights is None else c.weights for c in curves]
        )
        prim.CreatePointWeightsAttr(Vt.DoubleArray.FromNumpy(weights))
    prim.CreateWidthsAttr(Vt.FloatArray([0.0]))
    prim.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    prim.CreateExtentAttr(
        Vt.Vec3fArray.FromNumpy(np.stack([points.min(axis=0), points.max(axis=0)]).astype(np.float32))
    )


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


def _describe(
    layer: Any, times: np.ndarray, rigid: bool, fps: float, time_scale: float, up: str, units: str, info: Info
) -> None:
    """What made the stage: the layer's ``documentation`` and ``customLayerData["affmotion"]``."""
    time = (
        f"time code = {TIME_CODES_PER_SECOND!r} · {time_scale!r} · t ({TIME_CODES_PER_SECOND:g} per second; "
        f"samples at {float(fps)!r} per second) for the motion's parameter t; seconds = {time_scale!r} · t"
    )
    layer.documentation = "; ".join(comment_lines(info)) + f"; {'rigidified' if rigid else 'affine'} motion; {time}"
    layer.customLayerData = {
        "affmotion": {
            "version": __version__,
            "motion": "rigidified" if rigid else "affine",
            "domain": f"[{float(times[0])!r}, {float(times[-1])!r}]",
            "time": time,
            "axes": f"{up.upper()}-up, as the input",
            "units": units,
            "info": json_text(metadata(info), indent=None),
        }
    }


def _usd_export(layer: Any, temporary: str) -> None:
    if not layer.Export(temporary):
        raise OSError(f"usd-core could not write {temporary}.")
