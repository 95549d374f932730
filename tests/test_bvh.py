"""The BVH reader (affmotion.io.bvh) and ``affmotion convert walk.bvh --joint J``, against independent computations.

Hand-built files with transforms worked out by hand; the real CMU file (read by path, skipped when absent)
against SciPy's intrinsic Euler angles composed down the hierarchy in float64 and against bvhio's joint
positions (float32: glm); bad files fail fast with FileFormatError, also under truncation and random bytes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affmotion import FileFormatError, InputError
from affmotion.cli import main
from affmotion.io import load_keyframes
from affmotion.io.bvh import load_bvh, parse_bvh, read_bvh
from affmotion.io.mocap import read_bvh as read_bvh_from_mocap

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "131_03.bvh"
needs_real = pytest.mark.skipif(not REAL.is_file(), reason=f"{REAL} is not there")

CHAIN = """\
HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 2 0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 0 1 0
      }
    }
  }
  JOINT LeftLeg
  {
    OFFSET 1 -1 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -4 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.25
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
10 20 30 90 90 0 0 90 0 0 0 0 0 0 0
-1 0 2 0 0 0 0 0 0 0 0 0 30 0 0
"""

# Rz(90) · Rx(90): the columns are the images of e_x, e_y, e_z (x -> y, y -> z, z -> x)
ROOT_1 = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=float)
# ROOT_1 · Rx(90), the chest at frame 1 (its channels Z X Y = 0 90 0)
CHEST_1 = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=float)


def write(tmp_path: Path, text: str, name: str = "walk.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def scipy_world(data) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, J, 3, 3) and positions (T, J, 3), composed independently with SciPy's intrinsic Euler angles."""
    frames, column = data.values.shape[0], 0
    rotations, positions = [], []
    for j, parent in enumerate(data.parents):
        names = data.channels[j]
        values = data.values[:, column : column + len(names)]
        column += len(names)
        axes = "".join(c[0] for c in names if c.endswith("rotation"))
        angles = np.stack([values[:, k] for k, c in enumerate(names) if c.endswith("rotation")], 1)
        local = Rotation.from_euler(axes, angles, degrees=True).as_matrix()  # uppercase: intrinsic
        offset = np.tile(data.offsets[j], (frames, 1))
        for k, c in enumerate(names):
            if c.endswith("position"):
                offset[:, "XYZ".index(c[0])] = values[:, k]
        if parent < 0:
            rotations.append(local)
            positions.append(offset)
        else:
            rotations.append(rotations[parent] @ local)
            positions.append(positions[parent] + np.einsum("fij,fj->fi", rotations[parent], offset))
    return np.stack(rotations, 1), np.stack(positions, 1)


# --- the convention, on hand-built files --------------------------------------------------------------------


def test_hand_built_chain_has_the_transforms_worked_out_by_hand(tmp_path):
    path = write(tmp_path, CHAIN)
    hips, chest, head = (read_bvh(path, j) for j in ("Hips", "Chest", "Head"))
    assert np.allclose(hips.times, [0.0, 0.25, 0.5], rtol=0, atol=0)
    assert np.abs(hips.linear[0] - np.eye(3)).max() == 0 and np.abs(hips.translation[0]).max() == 0
    assert np.abs(hips.linear[1] - ROOT_1).max() < 1e-15
    assert np.abs(hips.translation[1] - [10, 20, 30]).max() == 0  # position channels, not OFFSET + channels
    assert np.abs(chest.linear[1] - CHEST_1).max() < 1e-15
    assert np.abs(chest.translation[1] - [10, 20, 35]).max() < 1e-14  # (10, 20, 30) + ROOT_1 (0, 5, 0)
    assert np.abs(head.translation[1] - [12, 20, 35]).max() < 1e-14  # + CHEST_1 (0, 2, 0)
    assert np.abs(head.linear[1] - CHEST_1).max() < 1e-15
    # frame 2: the leg turned 30 degrees about its own Z; the root only moved
    leg = read_bvh(path, "LeftLeg")
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    assert np.abs(leg.linear[2] - [[c, -s, 0], [s, c, 0], [0, 0, 1]]).max() < 1e-15
    assert np.abs(leg.translation[2] - [0, -1, 2]).max() < 1e-15
    assert read_bvh_from_mocap is read_bvh


def test_rotations_compose_in_the_files_channel_order_as_scipy_intrinsic_angles(tmp_path):
    rng = np.random.default_rng(7)
    angles = rng.uniform(-180, 180, size=(6, 15))
    angles[:, :3] = rng.uniform(-50, 50, size=(6, 3))
    rows = "\n".join(" ".join(repr(float(x)) for x in row) for row in angles)
    text = CHAIN.split("MOTION")[0] + f"MOTION\nFrames: 6\nFrame Time: 0.01\n{rows}\n"
    data = load_bvh(write(tmp_path, text))
    world = data.world_all()
    rotations, positions = scipy_world(data)
    assert np.abs(world[..., :3, :3] - rotations).max() < 1e-13
    assert np.abs(world[..., :3, 3] - positions).max() < 1e-12
    assert np.abs(world[:, 2] - data.world("Head")).max() == 0
    # the extrinsic reading (lowercase) is another convention: the test tells them apart
    extrinsic = Rotation.from_euler("zxy", angles[:, 3:6], degrees=True).as_matrix()
    assert np.abs(world[:, 0, :3, :3] - extrinsic).max() > 0.1


def test_a_position_channel_replaces_that_coordinate_of_the_offset(tmp_path):
    text = """HIERARCHY
ROOT Base
{
  OFFSET 1 2 3
  CHANNELS 1 Yposition
  JOINT Arm
  {
    OFFSET 0 1 0
    CHANNELS 4 Xrotation Xposition Yposition Zposition
    End Site
    {
      OFFSET 0 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
7 90 4 5 6
8 0 0 0 0
"""
    data = load_bvh(write(tmp_path, text))
    world = data.world_all()
    assert np.abs(world[0, 0, :3, 3] - [1, 7, 3]).max() == 0
    assert np.abs(world[0, 1, :3, 3] - [5, 12, 9]).max() == 0  # the arm at (4, 5, 6) in the base frame
    assert np.abs(world[0, 1, :3, :3] - [[1, 0, 0], [0, 0, -1], [0, 1, 0]]).max() < 1e-15
    assert np.abs(world[1, 1, :3, 3] - [1, 8, 3]).max() == 0


def test_every_nth_frame_at_its_frame_time(tmp_path):
    path = write(tmp_path, CHAIN)
    keys = read_bvh(path, "Chest", every=2)
    assert keys.times.tolist() == [0.0, 0.5]
    assert np.abs(keys.matrices - read_bvh(path, "Chest").matrices[[0, 2]]).max() == 0
    with pytest.raises(FileFormatError, match="every 3-th: 1; a motion needs at least 2"):
        read_bvh(path, "Chest", every=3)
    with pytest.raises(InputError, match="`every`"):
        read_bvh(path, "Chest", every=0)


def test_unknown_joint_suggests_the_close_names_and_lists_all(tmp_path):
    path = write(tmp_path, CHAIN)
    with pytest.raises(InputError, match=r"No joint named 'Chset' \(did you mean Chest\?\) in .*walk.bvh; it has Hips"):
        read_bvh(path, "Chset")
    with pytest.raises(InputError, match="it has Hips, Chest, Head, LeftLeg"):
        read_bvh(path, "Tail")


def test_joint_names_with_spaces_and_latin1_bytes(tmp_path):
    text = CHAIN.replace("JOINT Head", "JOINT Bip01 Head").replace("JOINT LeftLeg", "JOINT Bein\xe4")
    path = tmp_path / "walk.bvh"
    path.write_bytes(text.encode("latin-1"))
    assert load_bvh(path).joints == ("Hips", "Chest", "Bip01 Head", "Bein\xe4")


# --- bad files ------------------------------------------------------------------------------------------------

MOTION_AT = CHAIN.index("MOTION")
BAD = [
    ("cut in the hierarchy", CHAIN[:200], "no MOTION line"),
    ("empty", "", "no MOTION line"),
    ("no HIERARCHY", CHAIN.replace("HIERARCHY", "HIERARCH"), "expected 'HIERARCHY'"),
    ("missing brace", CHAIN.replace("  }\n  JOINT LeftLeg", "  JOINT LeftLeg", 1), "joint Hips is not closed"),
    ("extra brace", CHAIN.replace("}\nMOTION", "}\n}\nMOTION"), "line 30: expected ROOT, got '}'"),
    ("JOINT at top level", CHAIN.replace("ROOT Hips", "JOINT Hips"), "expected ROOT, got 'JOINT'"),
    (
        "unknown channel",
        CHAIN.replace("Zrotation Xrotation Yrotation\n  J", "Zrotaton Xrotation Yrotation\n  J", 1),
        "unknown channel 'Zrotaton' of Hips \\(did you mean Zrotation\\?\\)",
    ),
    (
        "channel twice",
        CHAIN.replace("Xrotation Yrotation Zrotation", "Xrotation Xrotation Zrotation"),
        "channel Xrotation given twice for Head",
    ),
    (
        "seven channels",
        CHAIN.replace("CHANNELS 3 Zrotation Yrotation", "CHANNELS 7 Zrotation Yrotation"),
        "a number of channels from 0 to 6",
    ),
    ("bad offset", CHAIN.replace("OFFSET 0 5 0", "OFFSET 0 five 0"), "line 8: expected a number"),
    ("twice the same joint", CHAIN.replace("JOINT LeftLeg", "JOINT Chest"), "a second joint named 'Chest'"),
    ("no Frames", CHAIN.replace("Frames: 3\n", ""), "expected Frames: followed by one value"),
    ("Frames not a count", CHAIN.replace("Frames: 3", "Frames: 3.5"), "Frames: followed by the number of frames"),
    (
        "Frames beyond rows",
        CHAIN.replace("Frames: 3", "Frames: 1000000000"),
        "Frames: 1000000000, but 3 rows of values follow \\(is the file cut\\?\\)",
    ),
    ("rows beyond Frames", CHAIN.replace("Frames: 3", "Frames: 2"), "Frames: 2, but 3 rows of values follow"),
    ("no Frame Time", CHAIN.replace("Frame Time: 0.25\n", ""), "expected Frame Time: followed by one value"),
    ("Frame Time 0", CHAIN.replace("Frame Time: 0.25", "Frame Time: 0"), "expected a positive Frame Time"),
    ("Frame Time < 0", CHAIN.replace("Frame Time: 0.25", "Frame Time: -0.25"), "expected a positive Frame Time"),
    ("Frame Time nan", CHAIN.replace("Frame Time: 0.25", "Frame Time: nan"), "expected a positive Frame Time"),
    ("short row", CHAIN.replace("\n-1 0 2 0", "\n-1 2 0"), "line 35: expected 15 values .*got 14"),
    ("long row", CHAIN.replace("\n-1 0 2 0", "\n-1 0 2 0 0"), "line 35: expected 15 values .*got 16"),
    ("no number", CHAIN.replace("\n-1 0 2 0", "\n-1 abc 2 0"), "line 35: expected a finite number as value 2"),
    ("nan", CHAIN.replace("\n-1 0 2 0", "\n-1 nan 2 0"), "line 35: expected a finite number as value 2"),
    ("overflow", CHAIN.replace("\n-1 0 2 0", "\n-1 1e999 2 0"), "line 35: expected a finite number as value 2"),
    ("underscore", CHAIN.replace("\n-1 0 2 0", "\n-1 1_0 2 0"), "line 35: expected a finite number as value 2"),
    ("half a number", CHAIN.replace("\n-1 0 2 0", "\n-1 1e 2 0"), "line 35: expected a finite number as value 2"),
]


@pytest.mark.parametrize(("text", "match"), [(t, m) for _, t, m in BAD], ids=[name for name, _, _ in BAD])
def test_bad_files_fail_fast_naming_the_file(tmp_path, text, match):
    path = write(tmp_path, text, "bad.bvh")
    start = time.perf_counter()
    with pytest.raises(FileFormatError, match=match) as caught:
        read_bvh(path, "Hips")
    assert time.perf_counter() - start < 1.0
    assert str(caught.value).startswith(str(path))


def test_a_missing_file_and_too_few_frames(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_bvh(tmp_path / "missing.bvh", "Hips")
    one = CHAIN.replace("Frames: 3", "Frames: 1").split("\n10 20")[0] + "\n"
    with pytest.raises(FileFormatError, match=r"1 frame\(s\); a motion needs at least 2"):
        read_bvh(write(tmp_path, one), "Hips")
    assert parse_bvh(one).values.shape == (1, 15)


# --- the real file --------------------------------------------------------------------------------------------


@needs_real
def test_real_file_matches_scipy_and_bvhio_and_is_orthonormal():
    bvhio = pytest.importorskip("bvhio")
    data = load_bvh(REAL)
    assert data.values.shape == (1102, 96) and len(data.joints) == 31 and data.frame_time == 0.0083333
    world = data.world_all()
    rotations, positions = scipy_world(data)
    assert np.abs(world[..., :3, :3] - rotations).max() < 1e-13
    assert np.abs(world[..., :3, 3] - positions).max() < 1e-12
    gram = np.einsum("fjki,fjkl->fjil", world[..., :3, :3], world[..., :3, :3]) - np.eye(3)
    assert np.abs(gram).max() < 1e-12
    root = bvhio.readAsHierarchy(str(REAL))
    layout = [joint for joint, _, _ in root.layout()]
    assert tuple(joint.Name for joint in layout) == data.joints
    scale = np.abs(positions).max()
    for f in range(0, 1102, 100):
        root.loadPose(f)
        theirs = np.array([list(joint.PositionWorld) for joint in layout])
        # bvhio computes in float32 (glm): agreement to its rounding, about 2e-7 of the figure's size
        assert np.abs(theirs - world[f, :, :3, 3]).max() < 1e-6 * scale


@needs_real
def test_real_file_reads_well_under_a_second():
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        keys = read_bvh(REAL, "LeftHip")
        best = min(best, time.perf_counter() - start)
    assert best < 0.5
    assert len(keys) == 1102 and np.array_equal(keys.times, np.arange(1102) * 0.0083333)
    gram = np.einsum("fki,fkl->fil", keys.linear, keys.linear) - np.eye(3)
    assert np.abs(gram).max() < 1e-12


_WORKER = textwrap.dedent(
    """
    import json, os, signal, sys, time
    from affmotion.errors import FileFormatError
    from affmotion.io.bvh import load_bvh

    for path in sys.argv[1:]:
        r, w = os.pipe()
        start = time.monotonic()
        pid = os.fork()
        if pid == 0:  # each read in a process of its own, under this process's memory limit
            os.close(r)
            try:
                load_bvh(path)
                code, message = 0, ""
            except FileFormatError as error:
                code, message = 3, str(error)
            except BaseException as error:
                code, message = 4, repr(error)
            os.write(w, message.encode()[:60000])
            os._exit(code)
        os.close(w)
        status = None
        while time.monotonic() - start < 2.0:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            time.sleep(0.002)
        else:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            status = None
        message = os.read(r, 60000).decode(errors="replace")
        os.close(r)
        code = None if status is None else os.waitstatus_to_exitcode(status)
        outcome = {None: "hang", 0: "read", 3: "FileFormatError"}.get(code, f"crash ({code}): {message}")
        print(json.dumps([path, outcome, message, time.monotonic() - start]), flush=True)
    """
)


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))


@needs_real
def test_cut_and_garbled_real_files_read_or_fail_cleanly(tmp_path):
    """Truncations at every tenth of the file (and the whole file) and 30 copies with random bytes changed (seed 2026).

    One subprocess, started with a 1 GiB address-space limit (``preexec_fn``), imports the reader once and
    reads each file in a forked child of its own with a 2 s timeout: each must read or raise FileFormatError.
    Half of the garbled copies have their bytes changed inside the hierarchy, half anywhere.
    """
    data = REAL.read_bytes()
    hierarchy = data.index(b"MOTION")
    rng = np.random.default_rng(2026)
    paths = []
    for tenth in range(11):  # 0/10 (empty) to 10/10 (the whole file, which reads)
        paths.append(tmp_path / f"cut{tenth}.bvh")
        paths[-1].write_bytes(data[: len(data) * tenth // 10])
    for k in range(30):
        garbled = bytearray(data)
        end = hierarchy if k % 2 else len(data)
        for at in rng.integers(0, end, size=rng.integers(1, 9)):
            garbled[at] = int(rng.integers(0, 256))
        paths.append(tmp_path / f"garbled{k}.bvh")
        paths[-1].write_bytes(bytes(garbled))
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1] / "src"), env.get("PYTHONPATH", "")])
    done = subprocess.run(
        [sys.executable, "-c", _WORKER, *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        preexec_fn=_limit_memory,
    )
    assert done.returncode == 0, done.stderr
    results = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r[0] for r in results] == [str(p) for p in paths]
    for path, outcome, message, _seconds in results:
        assert outcome in ("read", "FileFormatError"), (path, outcome)
        if outcome == "FileFormatError":
            assert message.startswith(path), message
    outcomes = [r[1] for r in results]
    assert outcomes[:10] == ["FileFormatError"] * 10  # every cut loses rows the Frames: line announced
    assert outcomes[10] == "read"
    assert max(r[3] for r in results) < 2.0


# --- the command line -----------------------------------------------------------------------------------------


@needs_real
def test_convert_real_file_then_optimize_rigid_end_to_end(tmp_path, capsys):
    keys = tmp_path / "keys.json"
    assert main(["convert", str(REAL), "--joint", "LeftHip", "--every", "50", "-o", str(keys)]) == 0
    assert "23 keyframes written to" in capsys.readouterr().out
    scene = load_keyframes(keys)
    direct = read_bvh(REAL, "LeftHip", every=50)
    assert np.abs(scene.matrices - direct.matrices).max() == 0  # JSON keeps every digit
    assert np.abs(scene.times - np.arange(0, 1102, 50) * 0.0083333).max() < 1e-15
    gram = np.einsum("fki,fkl->fil", scene.linear, scene.linear) - np.eye(3)
    assert np.abs(gram).max() < 1e-12
    motion = tmp_path / "motion.json"
    assert main(["optimize", str(keys), "--rigid", "-o", str(motion), "-q"]) == 0
    assert motion.is_file()


def test_convert_bvh_conventions(tmp_path, capsys):
    path = write(tmp_path, CHAIN)
    assert main(["convert", str(path), "-o", str(tmp_path / "k.json")]) == 2
    err = capsys.readouterr().err
    assert "say which with --joint NAME (it has 4: Hips, Chest, Head, LeftLeg)" in err
    assert not (tmp_path / "k.json").exists()
    assert main(["convert", str(path), "--joint", "Chest", "-o", "-"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["format"] == "affmotion-keyframes" and out.err == ""
    assert main(["convert", str(path), "--joint", "Chest", "--every", "2", "-o", str(tmp_path / "k.npz"), "-q"]) == 0
    assert capsys.readouterr().out == ""
    assert np.load(tmp_path / "k.npz")["matrices"].shape == (2, 4, 4)
    assert main(["convert", str(path), "--joint", "Chest", "-o", str(path)]) == 2  # never over its input
    assert "Cannot write keyframes as .bvh" in capsys.readouterr().err
    assert main(["convert", str(path), "--joint", "Chest", "--every", "0", "-o", str(tmp_path / "k.json")]) == 2
    assert "`--every`" in capsys.readouterr().err
    assert main(["convert", str(tmp_path / "k.npz"), "--joint", "Chest", "-o", str(tmp_path / "k2.json")]) == 2
    assert "--joint is for BVH files, not for a keyframe file" in capsys.readouterr().err
    bad = write(tmp_path, CHAIN.replace("Frames: 3", "Frames: 9"), "cut.bvh")
    assert main(["convert", str(bad), "--joint", "Hips", "-o", str(tmp_path / "c.json")]) == 2
    assert "cut.bvh: Frames: 9, but 3 rows" in capsys.readouterr().err


def test_fit_reads_the_file_joint_frames(tmp_path, capsys):
    rows = "\n".join(f"{0.1 * i} 0 0 {2.0 * i} 0 0 0 {3.0 * i} 0 0 0 0 0 0 0" for i in range(40))
    path = write(tmp_path, CHAIN.split("MOTION")[0] + f"MOTION\nFrames: 40\nFrame Time: 0.01\n{rows}\n")
    out = tmp_path / "fit.json"
    assert main(["fit", str(path), "--joint", "Chest", "-o", str(out), "-q"]) == 0
    assert out.is_file()
