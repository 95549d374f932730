"""Drive the affmotion add-on in Blender (the bpy module): run by tests/test_blender_addon.py in the bpy environment (scripts/, as pytest would import it for doctests).

Usage: ``python blender_addon_check.py ADDON.zip MOTION.json OUT.json FPS [STAGE.usda]`` with the bpy
environment's Python (the stage, if given, is imported by Blender's own USD importer into a new scene).
Installs the zip as a user would (Preferences > Install from Disk: ``preferences.addon_install``), enables it,
keys a cube at three frames, runs the optimise operator, then imports MOTION.json with the import operator,
and writes what Blender shows (keyframe matrices, the keyed frames' world matrices, the scene's frame range
and frame rate) to OUT.json for the test to compare with affmotion's own results.
"""

from __future__ import annotations

import json
import math
import sys

import bpy


def world(obj) -> list[list[float]]:
    return [list(row) for row in obj.matrix_world]


POSES = [
    (1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    (13, (2.0, 1.0, 0.0), (0.3, 0.0, 1.2)),
    (31, (3.0, -1.0, 1.0), (0.0, 0.5, 2.4)),
]


SCALES = [(1.0, 1.0, 1.0), (1.4, 1.0, 0.8), (1.0, 0.7, 1.2)]  # the affine mode's keyframes stretch


def keyed_cube(scene, stretched: bool):
    """A new cube, active, with location and rotation (and scale) keys at POSES; its world matrices there."""
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    for (frame, location, angles), scale in zip(POSES, SCALES):
        cube.location, cube.rotation_euler = location, angles
        cube.keyframe_insert("location", frame=frame)
        cube.keyframe_insert("rotation_euler", frame=frame)
        if stretched:
            cube.scale = scale
            cube.keyframe_insert("scale", frame=frame)
    keys = []
    for frame, _, _ in POSES:
        scene.frame_set(frame)
        keys.append(world(cube))
    return cube, keys


def main(addon: str, motion: str, out: str, fps: int, usd: str | None = None) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_install(filepath=addon, overwrite=True)
    bpy.ops.preferences.addon_enable(module="affmotion_blender")
    scene = bpy.context.scene
    scene.render.fps = fps
    report = {"key_frames": [p[0] for p in POSES], "fps": fps}
    for mode in ("RIGID", "AFFINE"):  # each on a cube of its own, keyed at the three poses
        cube, keys = keyed_cube(scene, stretched=mode == "AFFINE")
        result = bpy.ops.affmotion.optimize(mode=mode)
        frames = sorted({k.co[0] for fc in _fcurves(cube) for k in fc.keyframe_points})
        matrices = []
        for frame in frames:
            scene.frame_set(int(frame))
            matrices.append(world(cube))
        report[mode] = {
            "keyframes": keys,
            "result": sorted(result),
            "frames": frames,
            "matrices": matrices,
            "dropped": cube["affmotion_shear_dropped"],
        }
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_enable(module="affmotion_blender")
    scene = bpy.context.scene
    scene.render.fps = fps
    result = bpy.ops.affmotion.import_motion(filepath=motion)
    mesh = next(o for o in scene.objects if o.type == "MESH")
    frames = list(range(scene.frame_start, scene.frame_end + 1))
    imported = []
    for frame in frames:
        scene.frame_set(frame)
        imported.append(world(mesh))
    report["import"] = {
        "result": sorted(result),
        "range": [scene.frame_start, scene.frame_end],
        "fps": scene.render.fps,
        "frames": frames,
        "matrices": imported,
        "root": next(o.name for o in scene.objects if o.parent is None),
    }
    try:  # an operator that reports an error raises it when called from Python
        bpy.ops.affmotion.import_motion(filepath=motion + ".missing")
        report["missing"] = "imported"
    except RuntimeError as error:
        report["missing"] = str(error)
    if usd:  # Blender's own USD import of a stage written at another rate than 24 fps, in a new scene
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.wm.usd_import(filepath=usd)
        scene = bpy.context.scene
        mesh = next(o for o in scene.objects if o.type == "MESH")
        frames = list(range(scene.frame_start, scene.frame_end + 1))
        matrices = []
        for frame in frames:
            scene.frame_set(frame)
            matrices.append(world(mesh))
        report["usd"] = {"fps": scene.render.fps, "range": [scene.frame_start, scene.frame_end], "matrices": matrices}
    with open(out, "w") as file:
        json.dump(report, file, allow_nan=False, default=lambda x: None if math.isnan(x) else x)


def _fcurves(obj):
    from bpy_extras import anim_utils

    data = obj.animation_data
    return anim_utils.action_get_channelbag_for_slot(data.action, data.action_slot).fcurves


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), *sys.argv[5:6])
