"""The Blender add-on: its zip and helpers here; in Blender (the bpy module, an optional tier) its two operators.

The Blender tier runs where a Python with bpy 5.0.1 is found: ``AFFMOTION_BPY_PYTHON``, or the environment
``scripts/blender_tier.sh`` makes in ``.bpy-venv/``; elsewhere it is skipped. It compares what Blender shows
after the add-on's operators with affmotion's own results computed here.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from affmotion import Keyframes, interpolate, rigidify
from affmotion.blender import ADDON_PACKAGE, addon_source, write_addon
from affmotion.blender import addon as helpers
from affmotion.cli import main
from affmotion.io import load_keyframes, load_motion, save_keyframes, save_motion

ROOT = Path(__file__).resolve().parents[1]
BPY_PYTHON = Path(os.environ.get("AFFMOTION_BPY_PYTHON") or ROOT / ".bpy-venv" / "bin" / "python")


def test_addon_zip_holds_the_package_with_blender_metadata(tmp_path, capsys):
    assert main(["blender-addon", "-o", str(tmp_path / "a.zip")]) == 0
    assert "Install from Disk" in capsys.readouterr().out
    with zipfile.ZipFile(tmp_path / "a.zip") as archive:
        assert archive.namelist() == [f"{ADDON_PACKAGE}/__init__.py"]
        source = archive.read(f"{ADDON_PACKAGE}/__init__.py").decode()
    assert source == addon_source()
    # Blender reads bl_info without running the file: a literal dict, with this affmotion's version.
    tree = ast.parse(source)
    (info,) = [n.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "bl_info"]
    bl_info = ast.literal_eval(info)
    from affmotion import __version__

    assert bl_info["version"] == tuple(int(n) for n in __version__.split(".")[:3])
    assert bl_info["blender"] >= (4, 2, 0) and bl_info["category"] == "Animation"
    # The add-on imports nothing of affmotion: it runs the command.
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not any(name.startswith("affmotion") for name in imported)
    assert main(["blender-addon", "-o", str(tmp_path / "a.tar")]) == 2


def test_addon_helpers_write_keyframes_affmotion_reads_and_find_the_command(tmp_path, monkeypatch):
    matrices = [np.eye(4).tolist(), [[0.0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]]]
    (tmp_path / "k.json").write_text(helpers.keyframes_json(matrices, [0.5, 1.25]))
    keys = load_keyframes(tmp_path / "k.json")
    np.testing.assert_array_equal(keys.matrices, matrices)
    np.testing.assert_array_equal(keys.times, [0.5, 1.25])
    assert helpers.affmotion_command("my-affmotion --flag") == ["my-affmotion", "--flag"]
    monkeypatch.setenv("AFFMOTION_COMMAND", "/opt/x/affmotion")
    assert helpers.affmotion_command("") == ["/opt/x/affmotion"]
    monkeypatch.delenv("AFFMOTION_COMMAND")
    assert helpers.affmotion_command("") == [sys.executable, "-m", "affmotion"]  # affmotion is importable here
    with pytest.raises(RuntimeError, match="affmotion: error: .*missing.json"):
        helpers.run_affmotion(
            [sys.executable, "-m", "affmotion"], ["optimize", str(tmp_path / "missing.json"), "-o", "x.json"]
        )


@pytest.mark.skipif(not BPY_PYTHON.is_file(), reason="Blender tier: no bpy environment (scripts/blender_tier.sh)")
def test_addon_in_blender_optimises_the_selected_object_and_imports_a_motion(tmp_path):
    addon = write_addon(tmp_path / "affmotion_blender.zip")
    rotations = [np.eye(3), np.array([[0.6, -0.8, 0], [0.8, 0.6, 0], [0, 0, 1.0]]), np.diag([1.0, -1.0, -1.0])]
    late = Keyframes(
        linear=[r * s for r, s in zip(rotations, (1.0, 1.2, 0.9))],
        translation=[[0, 0, 0], [1, 0, 0], [2, 1, 0.5]],
        times=[0.5, 1.0, 2.0],
    )
    motion_file = save_motion(interpolate(late), tmp_path / "late.json", keyframe_times=late.times)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "BLENDER_USER_RESOURCES": str(tmp_path / "blender")}
    out = tmp_path / "report.json"
    fps = 30
    stage = tmp_path / "late.usda"
    pytest.importorskip("pxr.Usd")
    assert main(["export", str(motion_file), "-o", str(stage), "--fps", "30"]) == 0
    subprocess.run(
        [str(BPY_PYTHON), str(ROOT / "scripts" / "blender_addon_check.py"), str(addon), str(motion_file), str(out), str(fps), str(stage)],
        env=env, check=True, capture_output=True, timeout=600, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    report = json.loads(out.read_text())
    for mode, extra in (("RIGID", ["--rigid"]), ("AFFINE", [])):
        # The keyframes Blender had (rigid; for the affine mode stretched too), as affmotion reads them.
        keys = Keyframes(matrices=report[mode]["keyframes"], times=np.array(report["key_frames"]) / fps)
        save_keyframes(keys, tmp_path / f"{mode}-keys.json")
        assert (
            main(["optimize", str(tmp_path / f"{mode}-keys.json"), "-o", str(tmp_path / f"{mode}.json"), "-q", *extra])
            == 0
        )
        motion = load_motion(tmp_path / f"{mode}.json")
        expected = rigidify(motion) if mode == "RIGID" else motion
        got = report[mode]
        assert got["result"] == ["FINISHED"]
        frames = np.array(got["frames"])
        np.testing.assert_array_equal(frames, np.arange(1, 32))  # one key per frame, first keyframe to last
        error = np.abs(np.array(got["matrices"]) - expected(frames / fps)).max()
        if mode == "RIGID":  # exact, to Blender's float32
            assert error < 2e-5 and got["dropped"] < 2e-5
        else:  # stretched keyframes: the motion shears between them, Blender drops it, the add-on says how much
            assert 5e-5 < error < 0.2 and got["dropped"] == pytest.approx(error, rel=0.05, abs=2e-5)
        at_keys = np.array(got["matrices"])[np.isin(frames, report["key_frames"])]
        np.testing.assert_allclose(at_keys, keys.matrices, atol=2e-5)  # through the keyframes
    imported = report["import"]
    assert imported["result"] == ["FINISHED"] and imported["fps"] == fps and imported["root"] == "late"
    assert imported["range"] == [15, 60]  # t from 0.5 s to 2 s at 30 fps
    motion = load_motion(motion_file)
    frames = np.array(imported["frames"])
    np.testing.assert_allclose(imported["matrices"], motion(frames / fps), atol=2e-5)  # exact at the frames
    assert "late.json.missing: no such file" in report["missing"]
    # A stage written at 30 fps plays at its real speed in a new (24 fps) scene: Blender reads time codes as
    # frames, and the stage has 24 a second; between the 30 fps samples USD interpolates the matrices linearly.
    played = report["usd"]
    assert played["fps"] == 24 and played["range"] == [12, 48]  # 0.5 s to 2 s
    frames = np.arange(12, 49)
    np.testing.assert_allclose(played["matrices"], motion(frames / 24), atol=1e-3)
    on_samples = frames[(frames * 30) % 24 == 0]  # frames that fall on a 30 fps sample: exact
    np.testing.assert_allclose(np.array(played["matrices"])[on_samples - 12], motion(on_samples / 24), atol=2e-5)
