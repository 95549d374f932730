"""affmotion for Blender: least-distortion motion through an object's keyframes, and motion files imported.

This file is the add-on itself (``affmotion blender-addon -o affmotion_blender.zip`` packs it as
``affmotion_blender/__init__.py``; Edit > Preferences > Add-ons > Install from Disk installs the zip).
It needs nothing of affmotion inside Blender: it runs the ``affmotion`` command — Blender's own Python
with ``-m affmotion`` where affmotion is installed there, else ``affmotion`` on the PATH, else the
command set in the add-on's preferences — on files in a temporary folder, so a computation that fails
reports its one-line message and leaves the scene as it was.

- **Object > Animation > affmotion: least-distortion motion** (also in the 3D view's sidebar, tab
  affmotion): the active object's world matrix at each of its transform keyframes (location, rotation,
  scale; times frame / scene fps) becomes an affmotion keyframe file; ``affmotion optimize`` finds the
  least-distortion motion through them (``--rigid`` in the rigid mode); ``affmotion sample`` samples it
  at every frame of the scene's rate, and those matrices are written back as the object's location,
  rotation and scale keyframes, one per frame from the first keyframe to the last (the old transform
  keyframes are replaced). Blender's objects have no shear: the rigid mode is exact; in the affine mode
  Blender's decomposition into location, rotation and scale drops each sample's shear, and the
  operator reports the largest matrix entry that changed (also kept as the object's custom property
  ``affmotion_shear_dropped``).
- **File > Import > affmotion motion (.json)**: ``affmotion export`` writes the motion as glTF sampled
  at the scene's frame rate, Blender's glTF importer reads it (the exact affine motion as a chain of
  three objects, the mesh at its end), and the scene's frame range is set to the motion's frames.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

bl_info = {
    "name": "affmotion",
    "author": "affmotion",
    "version": (0, 0, 0),
    "blender": (4, 2, 0),
    "location": "Object > Animation; View3D > Sidebar > affmotion; File > Import > affmotion motion",
    "description": "Least-distortion affine motion through an object's keyframes; import affmotion motion files",
    "category": "Animation",
}

try:
    import bpy
    from bpy.props import EnumProperty, StringProperty
    from bpy_extras.io_utils import ImportHelper
except ImportError:  # outside Blender (the package's own tests import this file): only the helpers below
    bpy = None

TRANSFORM_PATHS = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale")
_TIMEOUT = 600  # seconds for one affmotion command


def affmotion_command(configured: str = "") -> list[str]:
    """The command that runs affmotion: the preference, else ``python -m affmotion``, else ``affmotion`` on PATH."""
    if configured.strip():
        return shlex.split(configured)
    if os.environ.get("AFFMOTION_COMMAND"):
        return shlex.split(os.environ["AFFMOTION_COMMAND"])
    if importlib.util.find_spec("affmotion") is not None:
        return [sys.executable, "-m", "affmotion"]
    found = shutil.which("affmotion")
    if found:
        return [found]
    raise RuntimeError(
        "affmotion is not installed: pip install affmotion into Blender's Python or on the PATH, "
        "or set the command in the add-on's preferences"
    )


def run_affmotion(command: list[str], arguments: list[str]) -> None:
    """Run one affmotion command; RuntimeError with its error line where it fails."""
    try:
        done = subprocess.run(
            command + arguments, capture_output=True, text=True, timeout=_TIMEOUT, stdin=subprocess.DEVNULL
        )
    except (OSError, subprocess.TimeoutExpired) as error:
        raise RuntimeError(f"cannot run {' '.join(command)}: {error}") from None
    if done.returncode != 0:
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        raise RuntimeError(lines[-1] if lines else f"affmotion {arguments[0]} failed (exit {done.returncode})")


def keyframes_json(matrices: list[list[list[float]]], times: list[float]) -> str:
    """An affmotion keyframe file (format affmotion-keyframes, version 1) of 4 × 4 matrices at times."""
    frames = [{"matrix": m, "time": t} for m, t in zip(matrices, times)]
    return json.dumps({"format": "affmotion-keyframes", "version": 1, "dimension": 3, "keyframes": frames})


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


def _fcurves(obj) -> list:
    """The object's F-curves: of its action's slot (Blender 4.4 and later), or of the action (4.2, 4.3)."""
    data = obj.animation_data
    if data is None or data.action is None:
        return []
    if hasattr(data, "action_slot"):
        from bpy_extras import anim_utils

        channelbag = anim_utils.action_get_channelbag_for_slot(data.action, data.action_slot)
        return list(channelbag.fcurves) if channelbag is not None else []
    return list(data.action.fcurves)


def keyframe_frames(obj) -> list[float]:
    """The frames at which the object has a transform keyframe, increasing."""
    frames = {k.co[0] for fc in _fcurves(obj) if fc.data_path in TRANSFORM_PATHS for k in fc.keyframe_points}
    return sorted(frames)


def _world_at(scene, obj, frame: float) -> list[list[float]]:
    scene.frame_set(int(frame // 1), subframe=frame % 1)
    return [list(row) for row in obj.matrix_world]


def _clear_transform_keys(obj) -> None:
    data = obj.animation_data
    for fc in _fcurves(obj):
        if fc.data_path in TRANSFORM_PATHS:
            if hasattr(data, "action_slot"):
                from bpy_extras import anim_utils

                anim_utils.action_get_channelbag_for_slot(data.action, data.action_slot).fcurves.remove(fc)
            else:
                data.action.fcurves.remove(fc)


def write_samples(obj, samples: dict, fps: float) -> float:
    """Key the object's location, rotation and scale at each sample's frame t · fps; the largest change dropped."""
    from mathutils import Matrix

    _clear_transform_keys(obj)
    rotation = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        obj.rotation_mode, "rotation_euler"
    )
    dropped, previous = 0.0, None
    for t, m in zip(samples["times"], samples["matrices"]):
        target = Matrix(m)
        obj.matrix_world = target
        # The angles (or the quaternion's sign) nearest the last sample's, so that the F-curves do not jump.
        if rotation == "rotation_euler" and previous is not None:
            obj.rotation_euler = obj.rotation_euler.to_matrix().to_euler(obj.rotation_mode, previous)
        elif rotation == "rotation_quaternion" and previous is not None:
            quaternion = obj.rotation_quaternion.copy()
            quaternion.make_compatible(previous)
            obj.rotation_quaternion = quaternion
        previous = getattr(obj, rotation).copy() if rotation != "rotation_axis_angle" else None
        # What the keys hold: matrix_basis is composed from location, rotation and scale anew (matrix_world
        # would still be the matrix just set, shear and all).
        held = obj.matrix_basis
        if obj.parent is not None:
            held = obj.parent.matrix_world @ obj.matrix_parent_inverse @ held
        dropped = max(dropped, max(abs(a - b) for ra, rb in zip(held, target) for a, b in zip(ra, rb)))
        for path in ("location", rotation, "scale"):
            obj.keyframe_insert(path, frame=t * fps)
    return dropped


if bpy is not None:

    class AffmotionPreferences(bpy.types.AddonPreferences):
        bl_idname = __package__ or __name__

        command: StringProperty(
            name="affmotion command",
            description="How to run affmotion (empty: Blender's Python -m affmotion where it is installed, "
            "else affmotion on the PATH)",
            default="",
        )

        def draw(self, context):
            self.layout.prop(self, "command")

    def _command(context) -> list[str]:
        addon = context.preferences.addons.get(__package__ or __name__)
        return affmotion_command(addon.preferences.command if addon and addon.preferences else "")

    _MODES = [
        ("AFFINE", "Affine", "The least-distortion affine motion (shear, if any, dropped on the object)"),
        ("RIGID", "Rigid", "Rigid keyframes: the rigid projection of a nearly rigid smooth motion (optimize --rigid)"),
    ]

    class AFFMOTION_OT_optimize(bpy.types.Operator):
        """Replace the active object's transform animation by the least-distortion motion through its keyframes"""

        bl_idname = "affmotion.optimize"
        bl_label = "affmotion: least-distortion motion"
        bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 - Blender reads class annotations as properties

        mode: EnumProperty(name="Motion", items=_MODES, default="AFFINE")
        rigidity: EnumProperty(
            name="Rigidity",
            items=[("rstar", "R*", "Second derivatives (paper eq. 13)"), ("r", "R", "First derivatives (eq. 12)")],
            default="rstar",
        )

        @classmethod
        def poll(cls, context):
            return context.active_object is not None

        def execute(self, context):
            scene, obj = context.scene, context.active_object
            frames = keyframe_frames(obj)
            if len(frames) < 2:
                self.report({"ERROR"}, f"{obj.name} has {len(frames)} transform keyframe(s); affmotion needs 2 or more")
                return {"CANCELLED"}
            fps, current = scene_fps(scene), scene.frame_current
            try:
                command = _command(context)
                matrices = [_world_at(scene, obj, f) for f in frames]
                with tempfile.TemporaryDirectory(prefix="affmotion-") as folder:
                    keys, motion, samples = (str(Path(folder) / n) for n in ("keys.json", "motion.json", "s.json"))
                    Path(keys).write_text(keyframes_json(matrices, [f / fps for f in frames]))
                    rigid = ["--rigid"] if self.mode == "RIGID" else []
                    run_affmotion(command, ["optimize", keys, "-o", motion, "-q", "--rigidity", self.rigidity, *rigid])
                    run_affmotion(command, ["sample", motion, "-o", samples, "--fps", repr(fps), *rigid])
                    data = json.loads(Path(samples).read_text())
            except RuntimeError as error:
                self.report({"ERROR"}, str(error))
                return {"CANCELLED"}
            dropped = write_samples(obj, data, fps)
            obj["affmotion_shear_dropped"] = dropped  # also for scripts: the largest entry change, shear dropped
            scene.frame_set(current)
            self.report({"INFO"}, f"{len(data['times'])} frames keyed on {obj.name}; largest change by Blender's "
                        f"loc/rot/scale (shear dropped): {dropped:.3g}")  # fmt: skip
            return {"FINISHED"}

    class AFFMOTION_OT_import_motion(bpy.types.Operator, ImportHelper):
        """Import an affmotion motion file as an animated object, sampled at the scene's frame rate"""

        bl_idname = "affmotion.import_motion"
        bl_label = "Import affmotion motion"
        bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 - Blender reads class annotations as properties

        filename_ext = ".json"
        filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
        mode: EnumProperty(name="Motion", items=_MODES, default="AFFINE")

        def execute(self, context):
            scene = context.scene
            fps = scene_fps(scene)
            before = set(bpy.data.objects)
            try:
                command = _command(context)
                with tempfile.TemporaryDirectory(prefix="affmotion-") as folder:
                    glb = str(Path(folder) / (Path(self.filepath).stem + ".glb"))
                    mode = ["--mode", "rigid"] if self.mode == "RIGID" else []
                    run_affmotion(command, ["export", self.filepath, "-o", glb, "--fps", repr(fps), *mode])
                    bpy.ops.import_scene.gltf(filepath=glb)
            except RuntimeError as error:
                self.report({"ERROR"}, str(error))
                return {"CANCELLED"}
            new = [o for o in bpy.data.objects if o not in before]
            ranges = [o.animation_data.action.frame_range for o in new if o.animation_data and o.animation_data.action]
            if ranges:
                scene.frame_start = round(min(r[0] for r in ranges))
                scene.frame_end = round(max(r[1] for r in ranges))
            roots = [o for o in new if o.parent is None]
            if len(roots) == 1:
                roots[0].name = Path(self.filepath).stem
            self.report(
                {"INFO"}, f"{Path(self.filepath).name}: frames {scene.frame_start}..{scene.frame_end} at {fps:g} fps"
            )
            return {"FINISHED"}

    class AFFMOTION_PT_panel(bpy.types.Panel):
        bl_label = "affmotion"
        bl_space_type = "VIEW_3D"
        bl_region_type = "UI"
        bl_category = "affmotion"

        def draw(self, context):
            self.layout.operator(AFFMOTION_OT_optimize.bl_idname)
            self.layout.operator(AFFMOTION_OT_import_motion.bl_idname)

    def _import_menu(self, context):
        self.layout.operator(AFFMOTION_OT_import_motion.bl_idname, text="affmotion motion (.json)")

    def _object_menu(self, context):
        self.layout.operator(AFFMOTION_OT_optimize.bl_idname)

    _CLASSES = (AffmotionPreferences, AFFMOTION_OT_optimize, AFFMOTION_OT_import_motion, AFFMOTION_PT_panel)

    def register():
        for cls in _CLASSES:
            bpy.utils.register_class(cls)
        bpy.types.TOPBAR_MT_file_import.append(_import_menu)
        bpy.types.VIEW3D_MT_object_animation.append(_object_menu)

    def unregister():
        bpy.types.VIEW3D_MT_object_animation.remove(_object_menu)
        bpy.types.TOPBAR_MT_file_import.remove(_import_menu)
        for cls in reversed(_CLASSES):
            bpy.utils.unregister_class(cls)
