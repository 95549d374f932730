"""Keyframes from a USD stage's time-sampled transforms (``affmotion convert anim.usda``; needs ``affmotion[usd]``).

The keyframes are one prim's local-to-world matrix (its xform ops composed
through its ancestors, as USD computes it) at every time code where the prim
or an ancestor has a transform sample. Times are seconds over the time scale:
``t = time code / timeCodesPerSecond / time_scale``; the matrices are turned
from the stage's ``upAxis`` to ``up`` and from its ``metersPerUnit`` (USD's
fallback 0.01, centimetres, where the stage says nothing) to ``units``
(:func:`~affmotion.io.axes.convert_matrices`) — the inverse of
:func:`affmotion.export.export_usd`, which writes 24 time codes a second, the
input's axes and its units.

Which prim: the one given by path; without one, the prim whose transform
varies in time with no such prim below it, where there is exactly one;
otherwise the error lists them. A stage USD cannot open, or one with fewer
than two samples, is a :class:`~affmotion.errors.FileFormatError` naming the file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import check_positive_int, did_you_mean
from ..errors import FileFormatError, InputError
from ..model.keyframes import Keyframes
from .axes import UNITS, change_of_basis, check_time_scale, check_units, check_up, convert_matrices
from .optional import require

__all__ = ["USD_SUFFIXES", "read_usd"]

USD_SUFFIXES = (".usda", ".usdc", ".usd")


def read_usd(
    path: str | os.PathLike,
    prim: str | None = None,
    *,
    up: str = "z",
    units: str = "m",
    time_scale: float = 1.0,
    every: int = 1,
) -> Keyframes:
    """A prim's world matrices at its transform's time samples, as keyframes (the module's conventions).

    Parameters
    ----------
    path : path-like
        ``.usda``, ``.usdc`` or ``.usd``.
    prim : str, optional
        The prim's path (``/affmotion/motion``); default: the one animated prim with none below it.
    up : {"z", "y"}, default "z"
        The axis that points up in the keyframes.
    units : str, default "m"
        The keyframes' length unit, one of :data:`~affmotion.io.axes.UNITS`.
    time_scale : float, default 1
        Seconds per unit of the keyframes' time t.
    every : int, default 1
        Keep every ``every``-th sample time, from the first.

    Returns
    -------
    Keyframes
        3D homogeneous matrices (M, 4, 4) at increasing times.

    Raises
    ------
    ImportError
        Without usd-core (naming ``pip install 'affmotion[usd]'``).
    FileFormatError
        For a file USD cannot open, or fewer than two samples, naming it.
    InputError
        For a prim the stage does not have or that does not move, or several candidates (listing them).
    """
    up, units, time_scale = check_up(up), check_units(units), check_time_scale(time_scale)
    every = check_positive_int(every, "every", minimum=1)
    source = Path(path)
    Usd, UsdGeom = _modules()
    stage = _open(Usd, source)
    chosen = _pick_prim(UsdGeom, stage, source, prim)
    codes = _sample_codes(UsdGeom, chosen)[::every]
    if codes.size < 2:
        raise FileFormatError(
            f"{source}: {chosen.GetPath()} has {codes.size} transform sample(s) kept; a motion needs at least 2"
        )
    xformable = UsdGeom.Xformable(chosen)
    rows = np.array([np.array(xformable.ComputeLocalToWorldTransform(Usd.TimeCode(float(c)))) for c in codes])
    matrices = np.swapaxes(rows, 1, 2)  # USD multiplies row vectors
    if not np.all(np.isfinite(matrices)):
        raise FileFormatError(f"{source}: {chosen.GetPath()}: its transform is not finite at some sample")
    stage_up = "z" if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else "y"
    scale = float(UsdGeom.GetStageMetersPerUnit(stage)) / UNITS[units]
    per_second = float(stage.GetTimeCodesPerSecond())
    if not (np.isfinite(per_second) and per_second > 0 and np.isfinite(scale) and scale > 0):
        raise FileFormatError(f"{source}: timeCodesPerSecond and metersPerUnit must be positive numbers")
    matrices = convert_matrices(matrices, change_of_basis(stage_up, up), scale)
    return Keyframes(matrices=matrices, times=codes / per_second / time_scale)


def _modules() -> tuple[Any, Any]:
    return tuple(require(name, "usd-core", "usd", "Reading USD") for name in ("pxr.Usd", "pxr.UsdGeom"))


def _open(Usd: Any, source: Path) -> Any:
    if not source.is_file():
        raise FileFormatError(f"{source}: no such file")
    try:
        stage = Usd.Stage.Open(str(source))
    except Exception as error:  # pxr's Tf.ErrorException on any bytes: say so, naming the file
        message = " ".join(str(error).split())[:300]
        raise FileFormatError(f"{source}: USD cannot open it ({message})") from None
    if stage is None:
        raise FileFormatError(f"{source}: USD cannot open it")
    return stage


def _animated(UsdGeom: Any, stage: Any) -> list[Any]:
    """The prims whose own transform may vary in time."""
    out = []
    for item in stage.Traverse():
        xformable = UsdGeom.Xformable(item)
        if xformable and xformable.TransformMightBeTimeVarying():
            out.append(item)
    return out


def _pick_prim(UsdGeom: Any, stage: Any, source: Path, prim: str | None) -> Any:
    animated = _animated(UsdGeom, stage)
    paths = [str(p.GetPath()) for p in animated]
    if prim is not None:
        found = stage.GetPrimAtPath(prim) if prim.startswith("/") else None
        if not found or not UsdGeom.Xformable(found):
            everything = [str(p.GetPath()) for p in stage.Traverse() if UsdGeom.Xformable(p)]
            raise InputError(
                f"{source}: no transformable prim {prim!r}{did_you_mean(prim, everything)} "
                f"(animated: {', '.join(paths) or 'none'})"
            )
        if not any(str(found.GetPath()).startswith(p.rstrip("/") + "/") or str(found.GetPath()) == p for p in paths):
            raise InputError(
                f"{source}: {prim} does not move: neither it nor a prim above it has time-sampled transforms"
            )
        return found
    ends = [p for p in paths if not any(q.startswith(p + "/") for q in paths)]
    if len(ends) != 1:
        what = "no prim has" if not ends else f"{len(ends)} prims have"
        raise InputError(
            f"{source}: {what} time-sampled transforms; say which with `prim` (--prim PATH): {', '.join(ends)}"
        )
    return stage.GetPrimAtPath(ends[0])


def _sample_codes(UsdGeom: Any, prim: Any) -> np.ndarray:
    """Every time code at which the prim's or an ancestor's xform ops have a sample, increasing."""
    codes: set[float] = set()
    item = prim
    while item and not item.IsPseudoRoot():
        xformable = UsdGeom.Xformable(item)
        if xformable:
            for op in xformable.GetOrderedXformOps():
                codes.update(op.GetAttr().GetTimeSamples())
        item = item.GetParent()
    return np.array(sorted(codes), dtype=float)
