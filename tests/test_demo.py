"""The demo (affmotion.demo): its folder of files, and the set of exports per example."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest

from affmotion import AffineSplineMotion, InputError, Keyframes
from affmotion.analysis import baselines
from affmotion.demo import export_bundle, run
from affmotion.export import rigidifiable
from affmotion.model.shapes import Shape

matplotlib.use("Agg")


def test_run_writes_the_files_and_the_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    summary = run(tmp_path / "out", ["fig2"], animate=(), export=False)
    printed = capsys.readouterr().out
    assert "fig2:" in printed and "keyframes met to" in printed and str(summary) in printed
    names = sorted(p.name for p in summary.parent.iterdir())
    assert names == [
        ".affmotion-demo.json",  # the manifest: what the demo wrote here
        "fig2-inner-products.png",
        "fig2-keyframes.json",
        "fig2-motion.json",
        "fig2-snapshot.png",
        "summary.md",
    ]
    lines = summary.read_text().splitlines()
    assert lines[0].startswith("| example | keyframes | dim |") and lines[2].startswith("| fig2 |") and len(lines) == 3


def test_run_quiet_prints_only_where_the_output_went(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run(tmp_path, ["fig1"], animate=(), export=False, quiet=True)
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1 and printed[0].startswith("Figures, motions and the summary table")


def test_run_refuses_a_file_and_unknown_examples(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.write_text("")
    with pytest.raises(InputError, match="exists and is not a folder"):
        run(target, ["fig1"])
    with pytest.raises(InputError, match="fig9"):
        run(tmp_path / "new", ["fig9"])
    assert not (tmp_path / "new").exists()  # nothing made before the names are checked


def test_bundle_writes_gltf_even_where_the_motion_cannot_be_rigidified(tmp_path: Path) -> None:
    # A planar reflection: det A(t) <= 0 from t = 1/2 on, so no rigidified motion; the glTF
    # animates the affine motion itself (a negative scale), so every file is written.
    flip = AffineSplineMotion.bezier([np.eye(3)[:2], np.diag([1.0, -1.0, 1.0])[:2]])
    assert not rigidifiable(flip)
    written = export_bundle(flip, Shape.primitive("letter_k"), tmp_path, "flip")
    assert {"gltf", "sweep", "frames", "usd", "3dm"} <= set(written)
    assert all(path.exists() for path in written.values())


def test_polar_baseline_refuses_singular_keyframes_with_an_input_error() -> None:
    # The demo leaves the polar curve out of its figure on exactly this error type.
    keys = Keyframes(linear=[np.eye(2), np.zeros((2, 2)), np.eye(2)], translation=np.zeros((3, 2)))
    with pytest.raises(InputError):
        baselines.polar(keys)
