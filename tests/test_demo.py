"""The demo (affmotion.demo): its folder of files, and the set of exports per example."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import affmotion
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


ROOT = Path(__file__).resolve().parents[1]

# A bare `pip install affmotion`: none of the optional packages of the figures and exports.
_BARE = """
import sys
for name in ("matplotlib", "pxr", "rhino3dm", "pygltflib"):
    sys.modules[name] = None  # import name now raises ImportError
from affmotion.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_without_the_optional_packages_the_demo_writes_the_rest_and_names_what_it_skipped(tmp_path: Path) -> None:
    # Before: the demo failed on matplotlib after writing 2 files, and skipped exports without a word.
    package = str(Path(affmotion.__file__).resolve().parents[1])
    done = subprocess.run(
        [sys.executable, "-c", _BARE, "demo", "fig1", "-o", str(tmp_path / "out"), "--animate", "fig1", "-q"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": package + os.pathsep + os.environ.get("PYTHONPATH", "")},
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == [
        ".affmotion-demo.json", "fig1-frames.obj", "fig1-keyframes.json", "fig1-motion.json", "fig1-sweep.obj",
        "summary.md",
    ]  # fmt: skip
    lines = done.stderr.splitlines()
    assert lines[0] == "affmotion demo: skipped 6 files whose optional packages are not installed:"
    assert lines[1:-1] == [
        "  fig1-inner-products.png, fig1-snapshot.png, fig1.gif: Plotting needs matplotlib: pip install "
        "'affmotion[plot]'",
        "  fig1-sweep.3dm: This export needs the optional package 'rhino3dm': pip install 'affmotion[rhino]'",
        "  fig1.usda: This export needs the optional package 'usd-core': pip install 'affmotion[usd]'",
        "  fig1.glb: This export needs the optional package 'pygltflib': pip install 'affmotion[gltf]'",
    ]
    assert "pip install 'affmotion[plot,export]'" in lines[-1]


def test_the_environment_of_make_demo_has_every_package_the_demo_writes_with() -> None:
    # On a fresh clone `make demo` wrote 42 files of 63: its environment had no exporter.
    makefile = (ROOT / "Makefile").read_text()
    recipe = makefile.split("$(STAMP):", 1)[1].split("\n\n", 1)[0]
    (extras,) = re.findall(r"pip install --quiet -e '\.\[([a-z0-9,]+)\]'", recipe)
    optional = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    installed = {
        re.split(r"[<>=\[ ]", requirement)[0] for extra in extras.split(",") for requirement in optional[extra]
    }
    # what the demo's files need: the figures and animations, and each export kind of export_bundle
    assert {"matplotlib", "rhino3dm", "usd-core", "pygltflib"} <= installed
