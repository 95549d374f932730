"""Exact NURBS geometry as a Rhino / OpenNURBS ``.3dm`` file (needs ``affmotion[rhino]``: rhino3dm).

Sweep surfaces become ``NurbsSurface``\\ s and point trajectories
(:meth:`AffineSplineMotion.trajectory <affmotion.AffineSplineMotion.trajectory>`)
``NurbsCurve``\\ s with the very same control points, weights and knots;
a moving mesh becomes ``Mesh``\\ es at instants. Rhino is Z-up: Y-up input
is turned to Z-up (exactly: NURBS are affinely invariant); the model's unit
system is the input's. rhino3dm is imported only when a file is written.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline

from .._validation import check_array
from ..errors import InputError
from ..io import json_text, write_atomic_with
from ..model.motion import AffineSplineMotion
from ..model.sweep import NurbsCurve, SweepSurface, as_profile
from ._common import (
    Info,
    change_of_basis,
    check_mesh,
    check_suffix,
    check_units,
    check_up,
    comment_lines,
    lift,
    metadata,
    require,
)

__all__ = ["RHINO_SUFFIXES", "export_3dm", "trajectory_curves"]

RHINO_SUFFIXES = (".3dm",)
# affmotion's unit names (export.UNITS) -> the name of rhino3dm.UnitSystem's member
_RHINO_UNITS = {
    "m": "Meters",
    "cm": "Centimeters",
    "mm": "Millimeters",
    "km": "Kilometers",
    "in": "Inches",
    "ft": "Feet",
}
_RHINO_VERSION = 7  # the .3dm archive version written: Rhino 7 and later open it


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
    return tuple(motion.trajectory(point) for point in lift(x, d))


def _rhino_curve(rhino: ModuleType, curve: NurbsCurve, basis: np.ndarray) -> Any:
    n, p = curve.control_points.shape[0], curve.degree
    out = rhino.NurbsCurve(3, curve.rational, p + 1, n)
    points = lift(curve.control_points, 3) @ basis.T
    weights = np.ones(n) if curve.weights is None else curve.weights
    for i, ((x, y, z), w) in enumerate(zip((points * weights[:, None]).tolist(), weights.tolist())):
        out.Points[i] = rhino.Point4d(x, y, z, w)  # homogeneous (w x, w y, w z, w)
    for i, k in enumerate(curve.knots[1:-1].tolist()):  # OpenNURBS keeps n + degree - 1 knots
        out.Knots[i] = k
    return out


def _rhino_surface(rhino: ModuleType, surface: SweepSurface, basis: np.ndarray) -> Any:
    n_u, n_t, _ = surface.control_points.shape
    p, q = surface.degree_u, surface.degree_t
    out = rhino.NurbsSurface.Create(3, surface.rational, p + 1, q + 1, n_u, n_t)
    points = lift(surface.control_points, 3) @ basis.T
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


def _rhino_mesh(rhino: ModuleType, vertices: np.ndarray, triangles: np.ndarray, basis: np.ndarray) -> Any:
    out = rhino.Mesh()
    for x, y, z in (vertices @ basis.T).tolist():
        out.Vertices.Add(x, y, z)
    for a, b, c in triangles.tolist():
        out.Faces.AddFace(a, b, c)
    out.Normals.ComputeNormals()
    return out


# The layers of a .3dm file and their display colours (RGBA).
_LAYER_COLOURS = {
    "sweeps": (70, 130, 180, 255),
    "trajectories": (220, 120, 30, 255),
    "frames": (120, 120, 120, 255),
    "keyframes": (200, 40, 60, 255),
}


def export_3dm(
    path: str | os.PathLike,
    *,
    surface: SweepSurface | Iterable[SweepSurface] | None = None,
    curves: Iterable[Any] = (),
    meshes: Iterable[tuple[str, ArrayLike, ArrayLike]] = (),
    keyframe_curves: Iterable[tuple[str, Any]] = (),
    keyframe_meshes: Iterable[tuple[str, ArrayLike, ArrayLike]] = (),
    up: str = "z",
    units: str = "m",
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write exact NURBS geometry as a Rhino / OpenNURBS ``.3dm`` file (needs ``affmotion[rhino]``).

    Each sweep surface becomes a ``NurbsSurface`` (u the profile's parameter,
    v = t), each curve a ``NurbsCurve``: the same control points, weights
    and knots, so Rhino evaluates the very same geometry. OpenNURBS keeps
    n + degree − 1 knots, the full vector without its first and last entry.
    Planar geometry is lifted to z = 0. The model's unit system is
    ``units``; Rhino is Z-up, so Y-up input (``up="y"``) is turned by
    :func:`change_of_basis` (exactly: the control points turn, the knots and
    weights stay). The file is a version-7 archive. Each kind of object has
    a layer of its own, so that Rhino shows and hides them apart:
    ``"sweeps"``, ``"trajectories"``, ``"frames"`` (the meshes) and
    ``"keyframes"`` (the object at the keyframes); a layer is made only where
    it has objects.

    Parameters
    ----------
    path : path-like
        ``.3dm``.
    surface : SweepSurface or iterable of SweepSurface, optional
        Named ``"sweep surface"`` (one) or ``"sweep surface k"`` (several).
    curves : iterable
        Each a scipy.interpolate.BSpline (points (n, d)), a NurbsCurve or a
        tuple ``(control_points, weights, knots, degree)`` — e.g. from
        :func:`trajectory_curves`; named ``"trajectory k"``.
    meshes : iterable of (str, array-like (V, 3), array-like (F, 3))
        Named triangle meshes, e.g. the object at instants.
    keyframe_curves : iterable of (str, curve)
        Named curves (as ``curves`` takes them) on the layer ``"keyframes"``:
        the object's curves at the keyframes.
    keyframe_meshes : iterable of (str, array-like (V, 3), array-like (F, 3))
        Named meshes on the layer ``"keyframes"``: a 3D object at the keyframes.
    up : {"z", "y"}, default "z"
        The axis pointing up in the input.
    units : str, default "m"
        The input's length unit (:data:`~affmotion.export.UNITS`), written
        as the model's unit system.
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
    check_suffix(path, RHINO_SUFFIXES, "NURBS geometry")
    surfaces = [] if surface is None else [surface] if isinstance(surface, SweepSurface) else list(surface)
    for s in surfaces:
        if not isinstance(s, SweepSurface):
            raise InputError(f"Expected `surface` to be a SweepSurface or several, got {type(s).__name__}.")
    profiles = [as_profile(c) for c in curves]
    solids = [(str(name), *check_mesh(v, f)) for name, v, f in meshes]
    key_curves = [(str(name), as_profile(c)) for name, c in keyframe_curves]
    key_solids = [(str(name), *check_mesh(v, f)) for name, v, f in keyframe_meshes]
    if not (surfaces or profiles or solids or key_curves or key_solids):
        raise InputError("Nothing to write: give a `surface`, `curves` or `meshes`.")
    basis = change_of_basis(check_up(up), "z")
    units = check_units(units)
    dims = [("surface", s.dim) for s in surfaces] + [("curves", c.dim) for c in profiles]
    dims += [("keyframe_curves", c.dim) for _, c in key_curves]
    for name, dim in dims:
        if dim > 3:
            raise InputError(f"Expected `{name}` in at most 3 dimensions for a .3dm file, got {dim}.")
    rhino = require("rhino3dm", "rhino3dm", "rhino")
    meta = metadata(info)
    text = json_text(meta, indent=None)
    model = rhino.File3dm()
    model.ApplicationName = "affmotion"
    model.ApplicationDetails = "; ".join(comment_lines(info))
    model.ApplicationUrl = "https://pypi.org/project/affmotion/"
    model.Strings["affmotion"] = text
    model.Settings.ModelUnitSystem = getattr(rhino.UnitSystem, _RHINO_UNITS[units])

    layers: dict[str, int] = {}

    def attributes(name: str, layer: str) -> Any:
        if layer not in layers:
            item = rhino.Layer()
            item.Name, item.Color = layer, _LAYER_COLOURS[layer]
            layers[layer] = model.Layers.Add(item)
        a = rhino.ObjectAttributes()
        a.Name = name
        a.LayerIndex = layers[layer]
        a.SetUserString("affmotion", text)
        return a

    for k, s in enumerate(surfaces):
        name = "sweep surface" if len(surfaces) == 1 else f"sweep surface {k}"
        model.Objects.AddSurface(_rhino_surface(rhino, s, basis), attributes(name, "sweeps"))
    for k, curve in enumerate(profiles):
        model.Objects.AddCurve(_rhino_curve(rhino, curve, basis), attributes(f"trajectory {k}", "trajectories"))
    for name, v, f in solids:
        model.Objects.AddMesh(_rhino_mesh(rhino, v, f, basis), attributes(name, "frames"))
    for name, curve in key_curves:
        model.Objects.AddCurve(_rhino_curve(rhino, curve, basis), attributes(name, "keyframes"))
    for name, v, f in key_solids:
        model.Objects.AddMesh(_rhino_mesh(rhino, v, f, basis), attributes(name, "keyframes"))

    def write(temporary: str) -> None:
        if not model.Write(temporary, _RHINO_VERSION):
            raise OSError(f"rhino3dm could not write {path}.")

    return write_atomic_with(path, write, inputs=inputs)
