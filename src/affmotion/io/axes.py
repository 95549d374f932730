"""Axes, length units and time scale of the files other tools read and write: one vocabulary for exports and readers.

The exports (:mod:`affmotion.export`) write the input's axes (``up``) and
units into each file or convert them to the format's own (glTF: Y-up metres);
the readers of animation files (:mod:`~affmotion.io.gltf_animation`,
:mod:`~affmotion.io.usd_animation`) convert back with the same functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import check_number
from ..errors import InputError

__all__ = ["UNITS", "change_of_basis", "check_time_scale", "check_units", "check_up", "convert_matrices"]

# The length units a file may declare: name -> metres per unit. Every format has a field for
# each of them (USD metersPerUnit, the .3dm unit system; glTF is metres by specification).
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0, "in": 0.0254, "ft": 0.3048}
_UNIT_NAMES = {"metres": "m", "meters": "m", "centimetres": "cm", "centimeters": "cm", "millimetres": "mm",
               "millimeters": "mm", "kilometres": "km", "kilometers": "km", "inches": "in", "feet": "ft"}  # fmt: skip


def check_units(units: Any) -> str:
    """The unit name (a key of :data:`UNITS`) of ``units``, also spelt out ("metres", "millimeters")."""
    name = _UNIT_NAMES.get(units, units) if isinstance(units, str) else units
    if name not in UNITS:
        raise InputError(f"Expected `units` to be one of {', '.join(UNITS)}, got {units!r}.")
    return name


def check_up(up: Any) -> str:
    """``"z"`` or ``"y"``: which axis of the input points up."""
    if up not in ("z", "y"):
        raise InputError(f"Expected `up` to be 'z' or 'y' (the axis that points up in the input), got {up!r}.")
    return up


def check_time_scale(time_scale: Any) -> float:
    """A positive, finite number of seconds per unit of the motion's parameter."""
    return check_number(
        time_scale, "time_scale", sign="positive", expected="a positive number of seconds per unit of t"
    )


def change_of_basis(source: str, target: str) -> np.ndarray:
    """The rotation C (3, 3) taking coordinates with ``source`` up to coordinates with ``target`` up.

    Z-up to Y-up is −90° about x: (x, y, z) ↦ (x, z, −y), so +z goes to +y and
    +y (forward in a Z-up scene) to −z, as Blender's glTF exporter does; Y-up
    to Z-up is its inverse (transpose). A point p becomes C p and a motion
    matrix M becomes C M C⁻¹, so that the moved point C (M p) is the same.
    """
    if source == target:
        return np.eye(3)
    z_to_y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return z_to_y if (source, target) == ("z", "y") else z_to_y.T


def convert_matrices(matrices: np.ndarray, basis: np.ndarray, scale: float) -> np.ndarray:
    """Homogeneous matrices (F, 4, 4) in new axes and units: ``[C A Cᵀ | s C v]``.

    ``basis`` C (3, 3) is a rotation (:func:`change_of_basis`) and ``scale`` s
    the new units per old unit: the moved point ``s C (M p)`` of the point
    ``s C p`` is the same point in the new coordinates.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.eye(4)[None].copy(); m[0, :3, 3] = [1.0, 2.0, 3.0]
    >>> convert_matrices(m, change_of_basis("y", "z"), 100.0)[0, :3, 3].tolist()   # Y-up metres to Z-up cm
    [100.0, -300.0, 200.0]
    """
    out = np.zeros_like(matrices, dtype=float)
    out[:, :3, :3] = basis @ matrices[:, :3, :3] @ basis.T
    out[:, :3, 3] = scale * matrices[:, :3, 3] @ basis.T
    out[:, 3, 3] = 1.0
    return out
