"""Files that other tools open: meshes, exact NURBS (.3dm), USD and glTF animation.

=================  =========================================  ==========================
format             what                                       needs
=================  =========================================  ==========================
.obj .ply .stl     a triangle mesh: a swept surface sampled,  nothing (own writers)
                   or the object at sampled instants
.3dm               the sweep surfaces as exact                ``affmotion[rhino]``
                   ``NurbsSurface``\\ s (or a 3D object's     (rhino3dm)
                   mesh at instants), point trajectories as
                   exact ``NurbsCurve``\\ s
.usda .usdc .usd   the object mesh under an ``Xform``         ``affmotion[usd]``
                   animated by the full affine matrix (or     (usd-core)
                   the rigidified motion: translate/orient);
                   beside it the exact sweeps as
                   ``NurbsPatch``\\ es, trajectories as
                   ``NurbsCurves``
.glb .gltf         the object mesh under a chain of nodes     ``affmotion[gltf]``
                   (rotation, scale, rotation: any affine     (pygltflib)
                   map), or one node of the rigidified
                   motion
=================  =========================================  ==========================

One module per format (and optional dependency): :mod:`~affmotion.export.mesh`,
:mod:`~affmotion.export.rhino`, :mod:`~affmotion.export.usd`,
:mod:`~affmotion.export.gltf`; their public names are importable from here.
:func:`export_file` picks the writer by the suffix from one table.

Conventions
-----------
- **Axes.** The input's axis convention is ``up="z"`` (the keyframe files',
  the default) or ``up="y"``. USD says which in its ``upAxis`` and keeps the
  coordinates; glTF is Y-up by specification and Rhino Z-up, so their
  writers apply the fixed change of basis C (:func:`change_of_basis`; Z-up
  to Y-up is −90° about x, (x, y, z) ↦ (x, z, −y)): points become C p and
  motions C M(t) C⁻¹, so the moved point is C (M(t) p). Mesh files keep the
  input's axes and say which in a comment. Planar data is lifted to z = 0,
  its plane the ground (a planar motion acts on z as the identity).
- **Units.** One length unit for the input (``units``, a key of
  :data:`UNITS`, default ``"m"``), written into each file's own field: USD
  ``metersPerUnit``, the .3dm model unit system, a comment of mesh files;
  glTF is metres by specification, so its writer scales to metres.
- **Time.** The motion's parameter t is the time: one unit lasts
  ``time_scale`` seconds (default 1). USD and glTF sample
  :func:`animation_times` — a grid of ``fps`` samples per second from the
  start of the domain, its end, and every keyframe time exactly. USD time
  codes are frames, ``fps · time_scale · t`` (``timeCodesPerSecond =
  framesPerSecond = fps``, ``startTimeCode`` that of the domain's start:
  :func:`~affmotion.export.usd.time_codes`); glTF times are the seconds
  ``time_scale · t``, not shifted to 0.
- **Motion.** USD and glTF animate the affine motion itself by default
  (USD: the matrix; glTF: a chain of nodes from ``A = U Σ Vᵀ``,
  :func:`svd_factors`); ``mode="rigid"`` the rigidified one.
- **Sweeps.** A sweep sweeps every curve of the object (:meth:`Shape.curves
  <affmotion.model.shapes.Shape.curves>`: each polyline, one surface each) or the
  ``profile`` given; a 3D shape is a mesh with no curves, so its files hold
  the moving mesh (the object at instants) unless a profile is given.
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

import json
import os
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline

from .._compat import moved_attribute
from .._validation import check_array, check_choice
from ..errors import InputError
from ..io import frame_times
from ..model.motion import AffineSplineMotion
from ..model.shapes import Shape
from ..model.sweep import NurbsCurve, SweepSurface, as_profile, sweep
from ._common import (
    UNITS,
    Info,
    animation_times,
    change_of_basis,
    check_time_scale,
    check_units,
    check_up,
    lift,
    move,
    rigidifiable,
)
from .gltf import GLTF_SUFFIXES, export_gltf, svd_factors
from .mesh import MESH_SUFFIXES, export_frames_mesh, export_mesh, export_sweep_mesh
from .rhino import RHINO_SUFFIXES, export_3dm, trajectory_curves
from .usd import USD_SUFFIXES, export_usd

__all__ = [
    "EXPORT_SUFFIXES",
    "GLTF_SUFFIXES",
    "MESH_SUFFIXES",
    "RHINO_SUFFIXES",
    "UNITS",
    "USD_SUFFIXES",
    "animation_times",
    "change_of_basis",
    "export_3dm",
    "export_file",
    "export_frames_mesh",
    "export_gltf",
    "export_mesh",
    "export_sweep_mesh",
    "export_usd",
    "frame_times",
    "load_profiles",
    "rigidifiable",
    "svd_factors",
    "trajectory_curves",
]


@dataclass(frozen=True)
class _Job:
    """One :func:`export_file` call: what to write where, with every option."""

    motion: AffineSplineMotion
    shape: Shape
    path: str | os.PathLike
    content: str | None
    curves: tuple[NurbsCurve, ...]
    fps: float
    mode: str
    time_scale: float
    keyframe_times: np.ndarray | None
    up: str
    units: str
    count: int
    nu: int
    nt: int
    info: Info
    inputs: tuple[str | os.PathLike, ...]

    def sweeps(self) -> list[SweepSurface]:
        return [sweep(self.motion, curve) for curve in self.curves]

    def instants(self) -> np.ndarray:
        return np.linspace(*self.motion.domain, self.count)

    def described(self) -> dict[str, Any]:
        """``info`` with the conventions of a file that has no field of its own for them."""
        return {**dict(self.info or {}), "units": self.units, "up": self.up}


def _write_3dm(job: _Job) -> Path:
    curves = trajectory_curves(job.motion, job.shape.trajectory_points())
    meshes = []
    if not job.curves:  # a mesh without a profile: the moving mesh, at the instants
        vertices, triangles = job.shape.mesh()
        moved = move(job.motion, lift(vertices, 3), job.instants())
        meshes = [(f"object at t = {t:.6g}", m, triangles) for t, m in zip(job.instants(), moved)]
    return export_3dm(
        job.path,
        surface=job.sweeps(),
        curves=curves,
        meshes=meshes,
        up=job.up,
        units=job.units,
        info=job.info,
        inputs=job.inputs,
    )


def _write_mesh(job: _Job) -> Path:
    content = job.content or ("sweep" if job.curves else "frames")
    if content == "sweep":
        if not job.curves:
            raise InputError(
                "A 3D shape is a mesh with no curves to sweep: give a `profile` (affmotion export --profile FILE), "
                "or content='frames' (--content frames) for the moving mesh."
            )
        return export_sweep_mesh(job.sweeps(), job.path, nu=job.nu, nt=job.nt, info=job.described(), inputs=job.inputs)
    vertices, triangles = job.shape.mesh()
    return export_frames_mesh(
        job.motion, vertices, triangles, job.path, count=job.count, info=job.described(), inputs=job.inputs
    )


def _write_usd(job: _Job) -> Path:
    vertices, triangles = job.shape.mesh()
    return export_usd(
        job.motion,
        vertices,
        triangles,
        job.path,
        fps=job.fps,
        rigid=job.mode == "rigid",
        time_scale=job.time_scale,
        keyframe_times=job.keyframe_times,
        up=job.up,
        units=job.units,
        surfaces=job.sweeps(),
        curves=trajectory_curves(job.motion, job.shape.trajectory_points()),
        info=job.info,
        inputs=job.inputs,
    )


def _write_gltf(job: _Job) -> Path:
    vertices, triangles = job.shape.mesh()
    return export_gltf(
        job.motion,
        vertices,
        triangles,
        job.path,
        fps=job.fps,
        mode=job.mode,
        time_scale=job.time_scale,
        keyframe_times=job.keyframe_times,
        up=job.up,
        units=job.units,
        info=job.info,
        inputs=job.inputs,
    )


# The one dispatch table of export_file: suffix -> writer.
_WRITERS: dict[str, Callable[[_Job], Path]] = {
    **dict.fromkeys(RHINO_SUFFIXES, _write_3dm),
    **dict.fromkeys(MESH_SUFFIXES, _write_mesh),
    **dict.fromkeys(USD_SUFFIXES, _write_usd),
    **dict.fromkeys(GLTF_SUFFIXES, _write_gltf),
}

EXPORT_SUFFIXES = tuple(_WRITERS)  # every suffix export_file writes: .3dm, .obj, …, .gltf


def export_file(
    motion: AffineSplineMotion,
    shape: Any,
    path: str | os.PathLike,
    *,
    content: str | None = None,
    profile: Any = None,
    fps: float = 24.0,
    mode: str = "affine",
    time_scale: float = 1.0,
    keyframe_times: ArrayLike | None = None,
    up: str = "z",
    units: str = "m",
    rigid: bool | None = None,
    count: int = 9,
    nu: int = 64,
    nt: int = 64,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a motion moving a shape to one file, its kind chosen by the suffix (``affmotion export``).

    The curves swept are ``profile`` when given, else every curve of the
    shape (:meth:`Shape.curves <affmotion.model.shapes.Shape.curves>`: each
    polyline; none for a 3D mesh), one sweep surface each.

    - ``.3dm``: the sweep surfaces as exact NURBS surfaces — or, for a 3D
      shape without a profile, its mesh at ``count`` instants — and the
      exact trajectories of (up to 64 of) the shape's points;
    - ``.obj``, ``.ply``, ``.stl``: ``content="sweep"``, the sweep surfaces
      sampled nu × nt each; ``content="frames"``, the object at ``count``
      instants; by default the sweep when there are curves, else the frames;
    - ``.usda``, ``.usdc``, ``.usd``: :func:`export_usd` — the moving mesh,
      the sweep surfaces as ``NurbsPatch``\\ es and the trajectories;
    - ``.glb``, ``.gltf``: :func:`export_gltf`.

    See the module's conventions for ``up``, ``units`` and the time.

    Parameters
    ----------
    motion : AffineSplineMotion
    shape : affmotion.model.shapes.Shape
        The moving object (:meth:`~affmotion.model.shapes.Shape.mesh` makes its mesh).
    path : path-like
    content : {"sweep", "frames"}, optional
        What a mesh file holds.
    profile : curve or sequence of curves, optional
        Each a NurbsCurve, a scipy BSpline or a tuple (control_points,
        weights, knots, degree), in the motion's dimension (or planar):
        swept instead of the shape's curves.
    fps : float, default 24
        USD and glTF samples per second.
    mode : {"affine", "rigid"}, default "affine"
        USD and glTF: the affine motion, or the rigidified one.
    time_scale : float, default 1
        Seconds per unit of the motion's parameter.
    keyframe_times : array-like, shape (K,), optional
        Parameters USD and glTF sample exactly (the motion file's
        ``keyframe_times``).
    up : {"z", "y"}, default "z"
    units : str, default "m"
        One of :data:`UNITS`.
    rigid : bool, optional
        Deprecated: ``mode="rigid"``.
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
        For an unknown suffix (the message lists :data:`EXPORT_SUFFIXES`),
        a ``shape`` that is not a Shape, ``content="sweep"`` with nothing to
        sweep, and as the writers do.
    ImportError
        Without the optional package a format needs, naming the ``pip install``.
    """
    content = check_choice(content, "content", ("sweep", "frames", None))
    mode = check_choice(mode, "mode", ("affine", "rigid"))
    if rigid is not None:
        _deprecated("export_file(rigid=...)", "mode='rigid'")
        mode = "rigid" if rigid else mode
    suffix = Path(path).suffix.lower()
    if suffix not in _WRITERS:
        raise InputError(f"Cannot export to {suffix or 'a file without suffix'}: use {', '.join(EXPORT_SUFFIXES)}.")
    shape = _check_shape(shape)
    curves = shape.curves() if profile is None else _profiles(profile)
    keys = None if keyframe_times is None else check_array(keyframe_times, "keyframe_times", ndim=1)
    job = _Job(
        motion, shape, path, content, curves, fps, mode, check_time_scale(time_scale), keys, check_up(up),
        check_units(units), count, nu, nt, info, tuple(inputs),
    )  # fmt: skip
    return _WRITERS[suffix](job)


def _profiles(profile: Any) -> tuple[NurbsCurve, ...]:
    """One profile or several, each as :func:`affmotion.model.sweep.as_profile` takes it."""
    if isinstance(profile, (NurbsCurve, BSpline)) or (
        isinstance(profile, tuple) and len(profile) == 4 and isinstance(profile[3], (int, np.integer))
    ):
        return (as_profile(profile),)
    curves = tuple(as_profile(p) for p in profile)
    if not curves:
        raise InputError("Expected `profile` to hold at least one curve, got none.")
    return curves


def load_profiles(path: str | os.PathLike) -> tuple[NurbsCurve, ...]:
    """Read profile curves from JSON (``affmotion export --profile FILE``).

    The file holds one curve ``{"control_points": [[x, y(, z)], …], "knots":
    […], "degree": p, "weights": […] (optional)}``, a list of such curves,
    ``{"curves": [...]}``, or polylines ``{"polylines": [[[x, y], …], …]}``
    (each a degree-1 curve, as :meth:`Shape.curves
    <affmotion.model.shapes.Shape.curves>` makes them).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    tuple of NurbsCurve

    Raises
    ------
    InputError
        Naming the file and what in it is wrong.
    """
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: cannot read a profile: {error}") from None
    if isinstance(data, dict) and "polylines" in data:
        return Shape.from_dict({"polylines": data["polylines"]}, name=f"{path}").curves()
    items = data.get("curves", data) if isinstance(data, dict) and "control_points" not in data else data
    items = [items] if isinstance(items, dict) else items
    if not isinstance(items, list) or not items:
        raise InputError(f"{path}: expected a curve, a list of curves, {{'curves': [...]}} or {{'polylines': [...]}}.")
    curves = []
    for k, item in enumerate(items):
        if not isinstance(item, dict) or not {"control_points", "knots", "degree"} <= set(item):
            raise InputError(f"{path}: curve {k}: expected fields 'control_points', 'knots', 'degree' (and 'weights').")
        try:
            curves.append(NurbsCurve(item["control_points"], item.get("weights"), item["knots"], item["degree"]))
        except InputError as error:
            raise InputError(f"{path}: curve {k}: {error}") from None
    return tuple(curves)


# --- deprecated names ---------------------------------------------------------------------


def shape_mesh(shape: Any, width: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Deprecated: use :meth:`affmotion.model.shapes.Shape.mesh`."""
    _deprecated("shape_mesh(shape, width)", "shape.mesh(width) (affmotion.model.shapes.Shape)")
    return _check_shape(shape).mesh(width)


def shape_profile(shape: Any) -> NurbsCurve:
    """Deprecated: use :meth:`affmotion.model.shapes.Shape.profile`."""
    _deprecated("shape_profile(shape)", "shape.profile() (affmotion.model.shapes.Shape)")
    return _check_shape(shape).profile()


def __getattr__(name: str) -> Any:
    return moved_attribute(__name__, name)  # export_bundle moved to the demo, which imports this package


def _deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    warnings.warn(
        f"affmotion.export.{old} is deprecated and will be removed in the next release; use {new}.",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def _check_shape(shape: Any) -> Shape:
    if not isinstance(shape, Shape):
        raise InputError(f"Expected `shape` to be an affmotion.model.shapes.Shape, got {type(shape).__name__}.")
    return shape
