"""Check a motion's glTF and USD exports with Blender's own importers: a manual check, not a test.

Imports each file into an empty Blender scene (``bpy.ops.import_scene.gltf``,
``bpy.ops.wm.usd_import``), finds the moving mesh and compares its
``matrix_world`` with the motion's homogeneous matrix M(t) at every sample
of the export and midway between samples (where the importers interpolate:
not exact). It also compares the mesh's vertices in both files and reports
the scene's unit scale, frame rate and frame range.

How Blender maps the files' times to frames (Blender 5.0):

- glTF: seconds x the scene's frame rate (24 in an empty scene), not shifted;
  the seconds are ``time_scale · t``, so frame = 24 · time_scale · t.
- USD: frame = time code = 24 · time_scale · t (our stages have 24 time codes
  a second, samples at the export's fps). Blender reads time codes as frames
  and ignores the stage's ``timeCodesPerSecond`` and ``framesPerSecond``; it
  sets the scene's range to the stage's start and end time codes.

Axes: Blender is Z-up; its glTF importer turns glTF's Y-up back to Z-up, and a
Z-up stage is imported as it is, so both matrices are compared with M(t) in
the input's (Z-up) axes, translations in metres.

Needs ``bpy`` (Blender as a Python module, too heavy for the project's
dependencies: ``pip install bpy`` in a venv of its own, Python 3.11 for bpy
4.2 to 5.0) with numpy and scipy, and affmotion on the path::

    python3 -m venv ~/bpyenv && ~/bpyenv/bin/pip install bpy scipy threadpoolctl tqdm numba
    affmotion demo -o /tmp/demo -q
    PYTHONPATH=src ~/bpyenv/bin/python scripts/check_in_blender.py --demo /tmp/demo
    PYTHONPATH=src ~/bpyenv/bin/python scripts/check_in_blender.py motion.json --glb m.glb --usd m.usda

Exits 1 when an error at the samples exceeds ``--tol``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    import bpy
except ImportError:  # pragma: no cover - a manual check
    sys.exit("check_in_blender.py needs the bpy module (pip install bpy, in a venv of its own).")

from affmotion import rigidify
from affmotion.export import UNITS, animation_times
from affmotion.export.usd import time_codes
from affmotion.io import load_keyframes, load_motion


@dataclass
class Check:
    """What one import showed."""

    file: str
    objects: str = ""
    samples: int = 0
    at_samples: float = math.nan  # max |matrix_world - M(t)| at the export's samples
    midway: float = math.nan  # the same midway between samples (interpolation, not exact)
    frames: str = ""  # the frames of the first and last sample, and the scene's range
    scene: str = ""  # unit system, scale, fps
    notes: list[str] = field(default_factory=list)


def homogeneous(motion: object, times: np.ndarray, metres: float, scaled: bool) -> np.ndarray:
    """M(t) as (m, 4, 4), a planar motion lifted with z kept, the translation in metres.

    ``scaled``: the linear part times ``metres`` too, ``diag(s, s, s, 1) M(t)``, as where the
    file keeps its own units and Blender scales the root (USD); else ``[A | s v]``, as where
    the file's vertices are already in metres (glTF).
    """
    d = motion.dim
    m = np.asarray(motion(times), dtype=float).reshape(len(times), d + 1, d + 1)
    out = np.tile(np.eye(4), (len(times), 1, 1))
    out[:, :d, :d], out[:, :d, 3] = m[:, :d, :d], metres * m[:, :d, d]
    if scaled:
        out[:, :3, :3] *= metres
    return out


def empty_scene() -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        bpy.ops.wm.read_factory_settings(use_empty=True)


def quietly(operator, **options) -> None:
    """Run an import operator with its console chatter (Python's and C's) kept out of the table."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(io.StringIO()):
            os.dup2(null.fileno(), 1)
            result = operator(**options)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    if "FINISHED" not in result:
        raise RuntimeError(f"{operator} returned {result}")


def fps() -> float:
    render = bpy.context.scene.render
    return render.fps / render.fps_base


def scene_text() -> str:
    units = bpy.context.scene.unit_settings
    return f"{units.system.lower()} x{units.scale_length:g}, {fps():g} fps"


def frame_range() -> str:
    scene = bpy.context.scene
    return f"scene {scene.frame_start}..{scene.frame_end}"


def world(obj: object, frame: float) -> np.ndarray:
    """The object's matrix_world (4, 4) at a (fractional) frame."""
    whole = math.floor(frame)
    bpy.context.scene.frame_set(whole, subframe=frame - whole)
    return np.array(obj.matrix_world, dtype=float)


def fcurves(action: object) -> list:
    """An action's F-curves, legacy or layered (Blender 4.4+: layers, strips, channel bags)."""
    curves = list(getattr(action, "fcurves", None) or [])
    for layer in getattr(action, "layers", ()):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", ()):
                curves.extend(bag.fcurves)
    return curves


def chain(obj: object) -> list:
    """The object and its parents, innermost first."""
    out = [obj]
    while out[-1].parent is not None:
        out.append(out[-1].parent)
    return out


def mesh_points(obj: object) -> np.ndarray:
    return np.array([v.co[:] for v in obj.data.vertices], dtype=float)


def compare(
    obj: object, motion: object, times: np.ndarray, frame_of, metres: float, scaled: bool
) -> tuple[float, float]:
    """Max |matrix_world - M(t)| at the times and midway between them (see :func:`homogeneous`)."""
    expected = homogeneous(motion, times, metres, scaled)
    at = max(float(np.max(np.abs(world(obj, frame_of(t)) - m))) for t, m in zip(times, expected))
    mid = 0.5 * (times[1:] + times[:-1])
    expected = homogeneous(motion, mid, metres, scaled)
    midway = max((float(np.max(np.abs(world(obj, frame_of(t)) - m))) for t, m in zip(mid, expected)), default=0.0)
    return at, midway


def check_gltf(path: Path, motion: object, times: np.ndarray, time_scale: float, metres: float, rigid: bool):
    """Import the .glb; the mesh at the end of the node chain motion / motion scale / motion rotation."""
    empty_scene()
    quietly(bpy.ops.import_scene.gltf, filepath=str(path))
    out = Check(path.name, scene=scene_text())
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    if len(meshes) != 1:
        out.notes.append(f"expected one mesh, found {len(meshes)}")
        return out, None, times
    obj = meshes[0]
    names = [o.name for o in chain(obj)]
    out.objects = " < ".join(names)
    if names != (["motion"] if rigid else ["motion rotation", "motion scale", "motion"]):
        out.notes.append("not the node chain motion < motion scale < motion rotation, nor the rigid node motion")
    # The frames Blender keyed: every sample of the file, at seconds x scene fps.
    keyed = sorted(
        {round(k.co[0], 6) for o in chain(obj) if o.animation_data and o.animation_data.action
         for c in fcurves(o.animation_data.action) for k in c.keyframe_points}
    )  # fmt: skip
    keyed_times = np.array(keyed) / (fps() * time_scale)
    if len(keyed_times) == len(times):
        shift = float(np.max(np.abs(keyed_times - times)))
        if shift > 1e-5:
            out.notes.append(f"keyed frames differ from 24·time_scale·t by up to {shift:.3g} in t")
    else:
        out.notes.append(f"{len(keyed_times)} keyed frames, the export has {len(times)} samples")
        times = keyed_times
    out.samples = len(times)
    out.at_samples, out.midway = compare(obj, motion, times, lambda t: fps() * time_scale * t, metres, False)
    out.frames = f"{fps() * time_scale * times[0]:g}..{fps() * time_scale * times[-1]:g} ({frame_range()})"
    return out, mesh_points(obj), times


def check_usd(path: Path, motion: object, times: np.ndarray, metres: float, fps: float, time_scale: float):
    """Import the stage; the mesh that the transform cache of /affmotion/motion moves."""
    empty_scene()
    quietly(bpy.ops.wm.usd_import, filepath=str(path))
    out = Check(path.name, scene=scene_text())
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    moved = [o for o in meshes if any(c.type == "TRANSFORM_CACHE" for c in o.constraints)]
    if len(moved) != 1:
        out.notes.append(f"expected one mesh with a transform cache, found {len(moved)} of {len(meshes)} meshes")
        return out, None
    obj = moved[0]
    paths = [c.object_path for c in obj.constraints if c.type == "TRANSFORM_CACHE"]
    out.objects = " < ".join(o.name for o in chain(obj)) + f" (cache {', '.join(paths)})"
    kinds = sorted(f"{o.name}:{o.type.lower()}" for o in bpy.data.objects if o not in chain(obj))
    out.notes.append("others " + " ".join(kinds))
    patches = [o.name for o in bpy.data.objects if o.name.startswith("sweep_") and o.type == "EMPTY"]
    if patches:
        out.notes.append(f"NurbsPatch not imported ({len(patches)} empties)")
    curves = [o for o in bpy.data.objects if o.type == "CURVES"]
    if curves:
        out.notes.append(f"NurbsCurves: {len(curves[0].data.curves)} curves")
    out.samples = len(times)
    root = chain(obj)[-1]
    out.notes.append(f"root {root.name} scale {root.scale[0]:g}")
    frame_of = lambda t: float(time_codes(t, time_scale))  # noqa: E731
    out.at_samples, out.midway = compare(obj, motion, times, frame_of, metres, True)
    out.frames = f"{frame_of(times[0]):g}..{frame_of(times[-1]):g} ({frame_range()})"
    return out, mesh_points(obj)


def vertex_gap(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Symmetric max nearest-point distance between two point sets (the importers may reorder)."""
    if a is None or b is None or len(a) == 0 or len(b) == 0:
        return math.nan
    from scipy.spatial import cKDTree

    return float(max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max()))


def check(
    motion_file: Path,
    glb: Path | None,
    usd: Path | None,
    *,
    keyframes: Path | None = None,
    export_fps: float = 24.0,
    time_scale: float = 1.0,
    units: str = "m",
    rigid: bool = False,
) -> list[Check]:
    motion = load_motion(motion_file)
    if rigid:  # the exports' --mode rigid / --rigid: the rigidified motion
        motion = rigidify(motion)
    keys = load_keyframes(keyframes).times if keyframes is not None else None
    times = animation_times(motion.domain, export_fps, time_scale, keys)
    metres = UNITS[units]
    rows, points = [], {}
    if glb is not None:
        row, points["glb"], times = check_gltf(glb, motion, times, time_scale, metres, rigid)
        rows.append(row)
    if usd is not None:
        row, points["usd"] = check_usd(usd, motion, times, metres, export_fps, time_scale)
        rows.append(row)
    if len(points) == 2:
        gap = vertex_gap(points["glb"], metres * points["usd"] if points["usd"] is not None else None)
        rows[-1].notes.append(f"vertices glb vs usd {gap:.2g}")
    return rows


def table(rows: list[Check]) -> str:
    head = ["file", "samples", "max|dM| samples", "max|dM| midway", "frames", "scene", "objects; notes"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r.file, str(r.samples), f"{r.at_samples:.2g}", f"{r.midway:.2g}", r.frames, r.scene]
        lines.append("| " + " | ".join([*cells, "; ".join([r.objects, *r.notes])]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("motion", nargs="?", type=Path, help="a motion file (affmotion-motion JSON)")
    parser.add_argument("--glb", type=Path)
    parser.add_argument("--usd", type=Path)
    parser.add_argument("--keyframes", type=Path, help="keyframes whose times the export sampled exactly")
    parser.add_argument("--demo", type=Path, help="a folder of `affmotion demo`: check every figN there")
    parser.add_argument("--fps", type=float, default=24.0, help="the export's samples per second (default 24)")
    parser.add_argument("--time-scale", type=float, default=1.0)
    parser.add_argument("--units", default="m", choices=list(UNITS))
    parser.add_argument("--rigid", action="store_true", help="the files hold the rigidified motion")
    parser.add_argument("--tol", type=float, default=1e-5, help="largest error accepted at the samples")
    args = parser.parse_args(argv)
    print(f"Blender {bpy.app.version_string}")
    rows: list[Check] = []
    if args.demo is not None:
        for motion_file in sorted(args.demo.glob("fig*-motion.json")):
            name = motion_file.name.removesuffix("-motion.json")
            glb, usd, keys = (args.demo / f"{name}{suffix}" for suffix in (".glb", ".usda", "-keyframes.json"))
            files = [path if path.exists() else None for path in (glb, usd, keys)]
            rows += check(motion_file, files[0], files[1], keyframes=files[2])
    elif args.motion is not None:
        options = {"keyframes": args.keyframes, "export_fps": args.fps, "time_scale": args.time_scale}
        rows += check(args.motion, args.glb, args.usd, units=args.units, rigid=args.rigid, **options)
    else:
        parser.error("give a motion file (with --glb and/or --usd) or --demo FOLDER")
    print(table(rows))
    worst = max((r.at_samples for r in rows), default=math.nan)
    ok = bool(rows) and all(r.at_samples <= args.tol for r in rows)
    print(f"{'OK' if ok else 'FAILED'}: max error at the samples {worst:.2g} (tolerance {args.tol:g})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
