"""Files that other tools open: meshes, exact NURBS (.3dm), USD and glTF animation.

=================  =========================================  ==========================
format             what                                       needs
=================  =========================================  ==========================
.obj .ply .stl     a triangle mesh: a swept surface sampled,  nothing (own writers)
                   or the object at sampled instants
.3dm               the sweep surface as an exact              ``affmotion[rhino]``
                   ``NurbsSurface``, point trajectories as    (rhino3dm)
                   exact ``NurbsCurve``\\ s
.usda .usdc .usd   the object mesh under an ``Xform``         ``affmotion[usd]``
                   animated by the full affine matrix (or     (usd-core)
                   the rigidified motion as translate/orient)
.glb .gltf         the object mesh on a node animated by      ``affmotion[gltf]``
                   translation/rotation (rigidified), or      (pygltflib)
                   translation/rotation/scale where the
                   motion has no shear
=================  =========================================  ==========================

One module per format (and optional dependency): :mod:`~affmotion.export.mesh`,
:mod:`~affmotion.export.rhino`, :mod:`~affmotion.export.usd`,
:mod:`~affmotion.export.gltf`; their public names are importable from here.
:func:`export_file` picks the writer by the suffix from one table.

Conventions
-----------
- Planar data is lifted to z = 0 (a planar motion acts on z as the identity):
  every file here is three-dimensional.
- For USD and glTF the motion's parameter is time in seconds: frame k is at
  ``t = a + k / fps`` on the domain [a, b], and the end b is always a sample
  (a last, fractional frame when ``(b − a) · fps`` is not a whole number):
  :func:`affmotion.io.frame_times`, re-exported here as :func:`frame_times`.
  USD time codes are frame numbers (``timeCodesPerSecond = fps``); glTF
  times are the seconds ``t − a``.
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

import os
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import check_choice
from ..errors import InputError
from ..io import frame_times
from ..motion import AffineSplineMotion
from ..shapes import Shape
from ..sweep import NurbsCurve, sweep
from ._common import Info, rigidifiable
from .gltf import GLTF_SUFFIXES, export_gltf
from .mesh import MESH_SUFFIXES, export_frames_mesh, export_mesh, export_sweep_mesh
from .rhino import RHINO_SUFFIXES, export_3dm, trajectory_curves
from .usd import USD_SUFFIXES, export_usd

__all__ = [
    "EXPORT_SUFFIXES",
    "GLTF_SUFFIXES",
    "MESH_SUFFIXES",
    "RHINO_SUFFIXES",
    "USD_SUFFIXES",
    "export_3dm",
    "export_file",
    "export_frames_mesh",
    "export_gltf",
    "export_mesh",
    "export_sweep_mesh",
    "export_usd",
    "frame_times",
    "rigidifiable",
    "trajectory_curves",
]


@dataclass(frozen=True)
class _Job:
    """One :func:`export_file` call: what to write where, with every option."""

    motion: AffineSplineMotion
    shape: Shape
    path: str | os.PathLike
    content: str
    fps: float
    rigid: bool
    mode: str
    count: int
    nu: int
    nt: int
    info: Info
    inputs: tuple[str | os.PathLike, ...]


def _write_3dm(job: _Job) -> Path:
    surface = sweep(job.motion, job.shape.profile())
    curves = trajectory_curves(job.motion, job.shape.trajectory_points())
    return export_3dm(job.path, surface=surface, curves=curves, info=job.info, inputs=job.inputs)


def _write_mesh(job: _Job) -> Path:
    if job.content == "sweep":
        surface = sweep(job.motion, job.shape.profile())
        return export_sweep_mesh(surface, job.path, nu=job.nu, nt=job.nt, info=job.info, inputs=job.inputs)
    vertices, triangles = job.shape.mesh()
    return export_frames_mesh(
        job.motion, vertices, triangles, job.path, count=job.count, info=job.info, inputs=job.inputs
    )


def _write_usd(job: _Job) -> Path:
    vertices, triangles = job.shape.mesh()
    return export_usd(
        job.motion, vertices, triangles, job.path, fps=job.fps, rigid=job.rigid, info=job.info, inputs=job.inputs
    )


def _write_gltf(job: _Job) -> Path:
    vertices, triangles = job.shape.mesh()
    return export_gltf(
        job.motion, vertices, triangles, job.path, fps=job.fps, mode=job.mode, info=job.info, inputs=job.inputs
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
    content: str = "sweep",
    fps: float = 24.0,
    rigid: bool = False,
    mode: str = "rigid",
    count: int = 9,
    nu: int = 64,
    nt: int = 64,
    info: Info = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a motion moving a shape to one file, its kind chosen by the suffix (``affmotion export``).

    - ``.3dm``: the sweep of :meth:`Shape.profile <affmotion.shapes.Shape.profile>` as an exact NURBS surface
      and the exact trajectories of (up to 64 of) the shape's points;
    - ``.obj``, ``.ply``, ``.stl``: ``content="sweep"``, that sweep surface
      sampled nu × nt; ``content="frames"``, the object at ``count`` instants;
    - ``.usda``, ``.usdc``, ``.usd``: :func:`export_usd` (``rigid``, ``fps``);
    - ``.glb``, ``.gltf``: :func:`export_gltf` (``mode``, ``fps``).

    Parameters
    ----------
    motion : AffineSplineMotion
    shape : affmotion.shapes.Shape
        The moving object (:meth:`~affmotion.shapes.Shape.mesh` makes its mesh).
    path : path-like
    content : {"sweep", "frames"}, default "sweep"
        What a mesh file holds.
    fps : float, default 24
    rigid : bool, default False
        USD: the rigidified motion as translate/orient instead of the matrix.
    mode : {"rigid", "affine"}, default "rigid"
        glTF: see :func:`export_gltf`.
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
        a ``shape`` that is not a Shape, and as the writers do.
    ImportError
        Without the optional package a format needs, naming the ``pip install``.
    """
    content = check_choice(content, "content", ("sweep", "frames"))
    suffix = Path(path).suffix.lower()
    if suffix not in _WRITERS:
        raise InputError(f"Cannot export to {suffix or 'a file without suffix'}: use {', '.join(EXPORT_SUFFIXES)}.")
    job = _Job(motion, _check_shape(shape), path, content, fps, rigid, mode, count, nu, nt, info, tuple(inputs))
    return _WRITERS[suffix](job)


# --- deprecated names ---------------------------------------------------------------------


def shape_mesh(shape: Any, width: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Deprecated: use :meth:`affmotion.shapes.Shape.mesh`."""
    _deprecated("shape_mesh(shape, width)", "shape.mesh(width) (affmotion.shapes.Shape)")
    return _check_shape(shape).mesh(width)


def shape_profile(shape: Any) -> NurbsCurve:
    """Deprecated: use :meth:`affmotion.shapes.Shape.profile`."""
    _deprecated("shape_profile(shape)", "shape.profile() (affmotion.shapes.Shape)")
    return _check_shape(shape).profile()


def __getattr__(name: str) -> Any:
    if name == "export_bundle":  # moved to the demo, imported on first use (the demo imports this package)
        _deprecated("export_bundle", "affmotion.demo.export_bundle")
        from ..demo import export_bundle

        return export_bundle
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    warnings.warn(
        f"affmotion.export.{old} is deprecated and will be removed in the next release; use {new}.",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def _check_shape(shape: Any) -> Shape:
    if not isinstance(shape, Shape):
        raise InputError(f"Expected `shape` to be an affmotion.shapes.Shape, got {type(shape).__name__}.")
    return shape
