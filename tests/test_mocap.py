"""Motion-capture readers (affmotion.io.mocap) and the fit command line, on files the libraries wrote themselves."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affmotion import FileFormatError, InputError, rigidify
from affmotion.cli import main
from affmotion.io import load_motion
from affmotion.io.mocap import load_markers, read_bvh, read_c3d, read_markers_csv

ezc3d = pytest.importorskip("ezc3d")
bvhio = pytest.importorskip("bvhio")

LABELS = ("RASI", "LASI", "RPSI", "LPSI")
BODY = np.array([[0.12, 0.05, 0.0], [-0.12, 0.05, 0.0], [0.05, -0.10, 0.02], [-0.05, -0.10, 0.02]])


def cluster(frames=300, sigma=0.001, seed=0):
    """A rigid four-marker cluster moving smoothly, with noise; gaps at the start, middle and end (metres)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 100.0
    rv = np.stack([0.3 * np.sin(1.1 * t), 0.2 * np.cos(0.8 * t), 0.6 * np.sin(0.5 * t + 0.3)], 1)
    v = np.stack([1.2 * t, 0.02 * np.sin(6.0 * t), 0.95 + 0.01 * np.cos(6.0 * t)], 1)
    true = np.einsum("trc,kc->tkr", Rotation.from_rotvec(rv).as_matrix(), BODY) + v[:, None]
    m = true + sigma * rng.normal(size=true.shape)
    m[:10, 0] = np.nan
    m[120:160, 2] = np.nan
    m[-12:, 3] = np.nan
    return t, m, true


def write_c3d(path, markers, rate=100.0, units="mm", labels=LABELS):
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    scale = {"mm": 1000.0, "m": 1.0, "cm": 100.0}[units]
    points = np.ones((4, markers.shape[1], markers.shape[0]))
    points[:3] = np.transpose(markers * scale, (2, 1, 0))
    c3d["data"]["points"] = points
    c3d.write(str(path))


@pytest.mark.parametrize("units", ["mm", "m", "cm"])
def test_read_c3d_written_by_ezc3d(tmp_path, units):
    t, m, _ = cluster(50)
    write_c3d(tmp_path / "trial.c3d", m, units=units)
    data = read_c3d(tmp_path / "trial.c3d")
    assert data.labels == LABELS
    assert np.allclose(data.times, t)
    assert np.array_equal(np.isnan(data.markers), np.isnan(m))
    assert np.nanmax(np.abs(data.markers - m)) < 1e-6  # C3D stores 32-bit floats
    picked = read_c3d(tmp_path / "trial.c3d", ["LPSI", "RASI"])
    assert picked.labels == ("LPSI", "RASI")
    assert np.array_equal(np.isnan(picked.markers), np.isnan(m[:, [3, 0]]))


def test_c3d_errors_name_the_problem(tmp_path):
    _t, m, _ = cluster(20)
    write_c3d(tmp_path / "trial.c3d", m)
    with pytest.raises(InputError, match=r"No marker labelled 'LAS' \(did you mean LASI\?\)"):
        read_c3d(tmp_path / "trial.c3d", ["RASI", "LAS"])
    (tmp_path / "bad.c3d").write_bytes(b"not a c3d file at all")
    with pytest.raises(FileFormatError, match="bad.c3d"):
        read_c3d(tmp_path / "bad.c3d")
    with pytest.raises(FileFormatError, match="no such file"):
        read_c3d(tmp_path / "missing.c3d")
    with pytest.raises(InputError, match="use .c3d or .csv"):
        load_markers(tmp_path / "trial.trc")


def test_read_bvh_written_by_bvhio(tmp_path):
    import glm
    from SpatialTransform import Transform

    root = bvhio.Joint("Hips", restPose=Transform(position=glm.vec3(0, 0, 0)))
    spine = bvhio.Joint("Spine", restPose=Transform(position=glm.vec3(0, 10, 0)))
    root.attach(spine)
    angles = 0.05 * np.arange(12)
    for f, a in enumerate(angles):
        root.setKeyframe(
            f, Transform(position=glm.vec3(float(f), 2.0, 0.0), rotation=glm.angleAxis(a, glm.vec3(0, 1, 0)))
        )
        spine.setKeyframe(f, Transform(rotation=glm.angleAxis(2 * a, glm.vec3(1, 0, 0))))
    bvhio.writeHierarchy(str(tmp_path / "walk.bvh"), root, 1 / 120)
    poses = read_bvh(tmp_path / "walk.bvh", "Hips")
    assert len(poses) == 12 and np.allclose(poses.times, np.arange(12) / 120)
    expected = Rotation.from_rotvec(angles[:, None] * [0, 1, 0]).as_matrix()
    assert np.abs(poses.linear - expected).max() < 1e-6
    assert np.abs(poses.translation - np.stack([np.arange(12), 2 * np.ones(12), np.zeros(12)], 1)).max() < 1e-6
    # the child's global transform is what the library itself says of its points
    spine_poses = read_bvh(tmp_path / "walk.bvh", "Spine")
    reread = bvhio.readAsHierarchy(str(tmp_path / "walk.bvh"))
    joint = reread.filter("Spine")[0]
    for f in (0, 5, 11):
        reread.loadPose(f)
        point = joint.pointToWorld(glm.vec3(0.3, -0.2, 0.7))
        ours = spine_poses.matrices[f] @ [0.3, -0.2, 0.7, 1.0]
        assert np.abs(ours[:3] - np.array(point)).max() < 1e-5
    with pytest.raises(InputError, match="No joint named 'Spin' .*did you mean Spine"):
        read_bvh(tmp_path / "walk.bvh", "Spin")


def test_marker_csv_round_trip_and_errors(tmp_path):
    t, m, _ = cluster(30)
    header = "time," + ",".join(f"{label}_{axis}" for label in LABELS for axis in "xyz")
    lines = [header]
    for i in range(30):
        cells = ["" if np.isnan(x) else repr(float(x)) for x in m[i].ravel()]
        lines.append(",".join([repr(float(t[i]))] + cells))
    (tmp_path / "m.csv").write_text("\n".join(lines) + "\n")
    data = read_markers_csv(tmp_path / "m.csv")
    assert data.labels == LABELS
    assert np.array_equal(np.isnan(data.markers), np.isnan(m))
    assert np.nanmax(np.abs(data.markers - m)) == 0.0
    (tmp_path / "bad.csv").write_text("time,A_x,A_y\n0,1,2\n")
    with pytest.raises(FileFormatError, match="marker 'A' has no z column"):
        read_markers_csv(tmp_path / "bad.csv")
    (tmp_path / "bad2.csv").write_text("time,A_x,A_y,A_z\n0,1,2,oops\n")
    with pytest.raises(FileFormatError, match="line 2, column 'A_z': 'oops' is not a number"):
        read_markers_csv(tmp_path / "bad2.csv")
    (tmp_path / "inf.csv").write_text("time,A_x,A_y,A_z\n0,1,2,3\n0.01,1e400,2,3\n")
    with pytest.raises(FileFormatError, match="line 3, column 'A_x': '1e400' is not a number"):
        read_markers_csv(tmp_path / "inf.csv")  # beyond a float: refused as the keyframe reader does
    (tmp_path / "bad3.csv").write_text("frame,A_x,A_y,A_z\n0,1,2,3\n")
    with pytest.raises(FileFormatError, match="no `time`"):
        read_markers_csv(tmp_path / "bad3.csv")


# --- the command line ------------------------------------------------------------------------


def test_fit_command_writes_a_motion_the_other_commands_read(tmp_path, capsys):
    import matplotlib.pyplot as plt

    figures_before = set(plt.get_fignums())
    t, m, true = cluster()
    write_c3d(tmp_path / "trial.c3d", m)
    out = tmp_path / "pelvis.json"
    assert main(["fit", str(tmp_path / "trial.c3d"), "--markers", *LABELS, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "RASI" in printed and "motion written to" in printed
    motion = load_motion(out)
    info = json.loads(out.read_text())["info"]["fit"]
    assert info["labels"] == list(LABELS) and len(info["residuals"]) == t.size
    assert info["residuals"][0][0] is None  # a gap
    body = np.array(info["body"])
    error = np.linalg.norm(motion.apply(body, t) - true, axis=2)
    assert np.sqrt(np.mean(error**2)) < 0.002
    assert main(["plot", str(out), "--residuals", "-o", str(tmp_path / "residuals.png")]) == 0
    assert (tmp_path / "residuals.png").stat().st_size > 0
    assert main(["sample", str(out), "-o", str(tmp_path / "frames.csv"), "--fps", "50"]) == 0
    assert main(["plot", str(out), "-o", str(tmp_path / "inner.png")]) == 0
    assert main(["snapshot", str(out), "-o", str(tmp_path / "snapshot.png")]) == 0
    assert main(["export", str(out), "-o", str(tmp_path / "sweep.obj")]) == 0
    assert (tmp_path / "snapshot.png").stat().st_size > 0 and (tmp_path / "sweep.obj").stat().st_size > 0
    assert set(plt.get_fignums()) <= figures_before  # plot and snapshot close their figures


def test_fit_command_rigid_and_bad_input(tmp_path, capsys):
    t, m, _true = cluster(200)
    write_c3d(tmp_path / "trial.c3d", m)
    out = tmp_path / "rigid.json"
    assert main(["fit", str(tmp_path / "trial.c3d"), "-o", str(out), "--rigid", "--smoothing", "noise=0.001"]) == 0
    motion = load_motion(out)
    a = motion.linear(t)
    assert np.abs(np.swapaxes(a, 1, 2) @ a - np.eye(3)).max() < 0.02
    assert rigidify(motion).linear(t).shape == (200, 3, 3)
    capsys.readouterr()
    assert main(["fit", str(tmp_path / "trial.c3d"), "--markers", "RASI", "LAS", "-o", str(tmp_path / "x.json")]) == 2
    assert "No marker labelled 'LAS'" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "trial.c3d"), "-o", str(tmp_path / "x.json"), "--smoothing", "lots"]) == 2
    assert "--smoothing 'lots'" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "trial.c3d"), "-o", str(tmp_path / "x.glb")]) == 2
    assert main(["fit", str(tmp_path / "trial.c3d"), "-o", str(tmp_path / "trial.c3d")]) == 2  # never over its input
    assert main(["fit", str(tmp_path / "trial.c3d"), "--markers", "RASI", "LASI", "-o", str(tmp_path / "x.json")]) == 2
    assert "at least 3 non-collinear markers" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()
    assert main(["plot", str(out), "--residuals", "-o", str(tmp_path / "r.png")]) == 0
