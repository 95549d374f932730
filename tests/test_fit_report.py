"""What `affmotion fit` reports: the residuals of the motion it writes, in units, and a residual plot that keeps its axes."""

import json

import numpy as np
import pytest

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
