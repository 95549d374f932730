"""What `affmotion fit` reports: the residuals of the motion it writes, in units, and a residual plot that keeps its axes."""

import json
from pathlib import Path

import numpy as np
import pytest

from affmotion import InputError
from affmotion.cli import main
from affmotion.io import load_motion

pytest.importorskip("ezc3d")
from test_mocap import LABELS, cluster, write_c3d


def _printed_rms(text: str) -> dict[str, str]:
    return {line.split()[0]: line.split("residual RMS ")[1] for line in text.splitlines() if "residual RMS" in line}


@pytest.mark.parametrize("rigid", [False, True])
def test_the_file_and_the_messages_hold_the_written_motions_residuals(tmp_path, capsys, rigid):
    t, m, _true = cluster(200)
    write_c3d(tmp_path / "trial.c3d", m)
    out = tmp_path / "fit.json"
    assert main(["fit", str(tmp_path / "trial.c3d"), "-o", str(out), *(["--rigid"] if rigid else [])]) == 0
    printed = capsys.readouterr().out
    info = json.loads(out.read_text())["info"]["fit"]
    motion, body = load_motion(out), np.array(info["body"])
    # An independent computation: the written motion's distance to each seen marker (the C3D is float32).
    distance = np.linalg.norm(motion.apply(body, t) - m, axis=2)
    expected = np.sqrt(np.nanmean(distance**2, axis=0))
    np.testing.assert_allclose(info["residual_rms"], expected, rtol=1e-3, atol=1e-6)
    stored = np.array([[np.nan if x is None else x for x in row] for row in info["residuals"]])
    assert np.array_equal(np.isnan(stored), np.isnan(m[..., 0]))
    assert info["length_unit"] == "m"
    assert ("fit_residual_rms" in info) == rigid
    if rigid:  # the rigidified spline fits a little worse than the affine fit it came from
        assert np.all(np.array(info["residual_rms"]) >= np.array(info["fit_residual_rms"]) * (1 - 1e-9))
        assert "residuals of the rigidified motion" in printed
    shown = _printed_rms(printed)
    assert set(shown) == set(LABELS)
    for k, label in enumerate(LABELS):
        assert shown[label] == f"{1e3 * info['residual_rms'][k]:.3g} mm"
    assert "mm per coordinate" in printed


def test_a_bvh_fit_reports_in_the_files_unit(tmp_path, capsys):
    path = tmp_path / "walk.bvh"
    path.write_text(
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 60\nFrame Time: 0.02\n"
        + "".join(f"{0.1 * i} 0 0 {i} {0.5 * i} 0\n" for i in range(60))
    )
    out = tmp_path / "hips.json"
    assert main(["fit", str(path), "--joint", "Hips", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "(the file's length unit)" in printed and " mm" not in printed
    info = json.loads(out.read_text())["info"]["fit"]
    assert info["length_unit"] is None
    assert main(["plot", str(out), "--residuals", "-o", str(tmp_path / "r.png")]) == 0


def test_long_labels_keep_the_residual_panel_wide():
    pytest.importorskip("matplotlib")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from affmotion.plotting.residuals import residuals_figure

    labels = [f"Subject01:LongMarkerName{k:02d}" for k in range(10)]
    residuals = (np.random.default_rng(0).random((40, 10)) * 2e-3).tolist()
    fig = residuals_figure([{"times": list(range(40)), "labels": labels, "residuals": residuals}])
    FigureCanvasAgg(fig).draw()
    ax = fig.axes[0]
    assert ax.get_position().width > 0.75  # the legend did not squeeze the panel
    assert ax.get_ylabel() == "residual (mm)"
    legend = ax.get_legend().get_window_extent()
    assert legend.width <= ax.get_window_extent().width


def test_segments_and_a_filled_c3d(tmp_path, capsys):
    import ezc3d

    t, m, true = cluster(200)
    other = m[:, :2] + np.array([0.0, 0.5, 0.0])  # two more markers of another body, for "untouched"
    labels = (*LABELS, "X1", "X2")
    write_c3d(tmp_path / "trial.c3d", np.concatenate([m, other], axis=1), labels=labels)
    folder, filled = tmp_path / "fits", tmp_path / "filled.c3d"
    args = ["fit", str(tmp_path / "trial.c3d"), "--segment", "pelvis=RASI,LASI,RPSI,LPSI", "-o", str(folder)]
    assert main([*args, "--filled", str(filled)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("pelvis: fitted 4 markers") and f"filled recording written to {filled}" in printed
    motion = load_motion(folder / "pelvis.json")
    body = np.array(json.loads((folder / "pelvis.json").read_text())["info"]["fit"]["body"])
    original, written = ezc3d.c3d(str(tmp_path / "trial.c3d")), ezc3d.c3d(str(filled))
    before, after = original["data"]["points"], written["data"]["points"]
    gaps = np.isnan(before[0, :4])
    assert gaps.any() and not np.isnan(after[0, :4]).any()  # every gap of the segment filled
    fitted = 1e3 * np.transpose(motion.apply(body, t), (2, 1, 0))  # millimetres, (3, K, T) like the file
    np.testing.assert_allclose(after[:3, :4][:, gaps], fitted[:, gaps], atol=1e-3)  # float32 in the file
    assert np.array_equal(after[:3, :4][:, ~gaps], before[:3, :4][:, ~gaps])  # seen samples kept
    assert np.array_equal(after[:, 4:], before[:, 4:], equal_nan=True)  # the other body untouched
    assert np.all(written["data"]["meta_points"]["residuals"][0, :4][gaps] == 0)  # filled samples are valid
    # the filled samples are near the truth: the fit bridges the gaps
    error = np.linalg.norm(after[:3, :4][:, gaps] / 1e3 - np.transpose(true, (2, 1, 0))[:, gaps], axis=0)
    assert error.max() < 0.01
    smooth = tmp_path / "smooth.c3d"
    assert main([*args, "--filled", str(smooth), "--smooth-markers", "-q"]) == 0
    np.testing.assert_allclose(ezc3d.c3d(str(smooth))["data"]["points"][:3, :4], fitted, atol=1e-3)


def test_segment_and_filled_usage_errors(tmp_path, capsys):
    _t, m, _ = cluster(60)
    write_c3d(tmp_path / "trial.c3d", m)
    data = str(tmp_path / "trial.c3d")
    bad = [
        (["--segment", "pelvis"], "expected NAME=LABEL"),
        (["--segment", "a=RASI,LASI,RPSI", "--segment", "a=LPSI,RASI,LASI"], "given twice"),
        (["--segment", "../up=RASI,LASI,RPSI"], "becomes a file name"),
        (["--segment", "a=RASI,LASI,RPSI", "--markers", "RASI"], "drop --markers"),
        (["--smooth-markers"], "give --filled"),
        (["--filled", data], "it is an input file"),
    ]
    for extra, message in bad:
        output = str(tmp_path / ("out.json" if "--segment" not in extra else "fits"))
        assert main(["fit", data, "-o", output, *extra]) == 2, extra
        assert message in capsys.readouterr().err, extra
    assert main(["fit", data, "--segment", "a=RASI,LASI,RPSI", "-o", str(tmp_path / "one.json")]) == 2
    assert "-o is a folder" in capsys.readouterr().err


def test_a_filled_csv_changes_only_the_filled_cells(tmp_path):
    from affmotion.io.filled import write_filled

    source = tmp_path / "m.csv"
    source.write_text("time,A_x,A_y,A_z,B_x,B_y,B_z\n0.0,1,2,3,4,5,6\n0.1,,,,4.5,5,6\n0.2,nan,2,3,4,5,6.25\n")
    fill = np.array([[9.0, 9.0, 9.0], [7.0, 8.0, 9.0], [1.5, 2.5, 3.5]])
    write_filled(source, tmp_path / "f.csv", {"A": fill})
    assert (tmp_path / "f.csv").read_text().splitlines() == [
        "time,A_x,A_y,A_z,B_x,B_y,B_z",
        "0.0,1,2,3,4,5,6",
        "0.1,7.0,8.0,9.0,4.5,5,6",
        "0.2,1.5,2.5,3.5,4,5,6.25",
    ]
    write_filled(source, tmp_path / "s.csv", {"A": fill}, replace_seen=True)
    assert (tmp_path / "s.csv").read_text().splitlines()[1] == "0.0,9.0,9.0,9.0,4,5,6"
    with pytest.raises(Exception, match="no marker labelled 'C'"):
        write_filled(source, tmp_path / "g.csv", {"C": fill})
    with pytest.raises(Exception, match="is a .csv file too"):
        write_filled(source, tmp_path / "g.c3d", {"A": fill})


REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


def test_markers_of_several_bodies_are_not_fitted_as_one(tmp_path, capsys):
    t, m, _ = cluster(200)
    swinging = m[:, :3] + np.stack([0.3 * np.sin(4 * t), 0 * t, 0 * t], axis=1)[:, None]  # another body, moving
    write_c3d(tmp_path / "two.c3d", np.concatenate([m, swinging], axis=1), labels=(*LABELS, "F1", "F2", "F3"))
    assert main(["fit", str(tmp_path / "two.c3d"), "-o", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "do not move as one body" in err and "RASI, LASI, RPSI, LPSI, F1, F2, F3" in err
    assert not (tmp_path / "x.json").exists()
    # naming one body's markers fits it
    assert main(["fit", str(tmp_path / "two.c3d"), "--markers", *LABELS, "-o", str(tmp_path / "x.json"), "-q"]) == 0


@pytest.mark.skipif(not (REALDATA / "Vicon.c3d").exists(), reason="needs ../shared/realdata")
def test_a_whole_real_recording_is_refused_and_its_clusters_pass_the_check():
    from affmotion.io.mocap import read_c3d
    from affmotion.tasks import _check_one_body

    trial = read_c3d(REALDATA / "Vicon.c3d")
    with pytest.raises(InputError, match=r"its 51 markers do not move as one body"):
        _check_one_body(trial.markers, trial.labels, "Vicon.c3d")
    for cluster_labels in (["ASISr", "ASISl", "PSISr", "PSISl"], ["LARMm", "LARMl", "LARM_elb", "LARM_ant"]):
        part = read_c3d(REALDATA / "Vicon.c3d", [f"Daphnee:{label}" for label in cluster_labels])
        _check_one_body(part.markers, part.labels, "Vicon.c3d")  # skin markers of one segment: one body


def test_a_noise_level_in_millimetres_is_questioned(tmp_path, capsys):
    _t, m, _ = cluster(120)
    write_c3d(tmp_path / "trial.c3d", m)
    args = ["fit", str(tmp_path / "trial.c3d"), "-o", str(tmp_path / "x.json"), "--smoothing"]
    assert main([*args, "noise=1"]) == 0  # a warning, not a refusal: the fit is still made
    assert "noise=1 is 1 m per coordinate" in capsys.readouterr().err
    assert main([*args, "noise=0.001"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_errors_about_the_data_name_the_file(tmp_path, capsys):
    _t, m, _ = cluster(60)
    write_c3d(tmp_path / "trial.c3d", m)
    assert main(["fit", str(tmp_path / "trial.c3d"), "--markers", "RASI", "LASI", "-o", str(tmp_path / "x.json")]) == 2
    assert capsys.readouterr().err.startswith(f"affmotion: error: {tmp_path / 'trial.c3d'}: Expected at least 3")


def test_a_filled_csv_counts_frames_as_the_reader_does(tmp_path):
    from affmotion.io.filled import write_filled
    from affmotion.io.mocap import read_markers_csv

    source = tmp_path / "m.csv"
    source.write_text("time,A_x,A_y,A_z\n0.0,1,2,3\n\n0.1,,,\n,,,\n0.2,4,5,6\n")
    frames = read_markers_csv(source).markers.shape[0]
    assert frames == 3  # blank rows are not frames
    write_filled(source, tmp_path / "f.csv", {"A": np.arange(9.0).reshape(3, 3)})
    filled = read_markers_csv(tmp_path / "f.csv").markers[:, 0]
    np.testing.assert_array_equal(filled, [[1, 2, 3], [3, 4, 5], [4, 5, 6]])
