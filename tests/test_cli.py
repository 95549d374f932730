"""The command line, end to end, by calling ``main``."""

import json

import matplotlib
import numpy as np
import pytest

from affmotion import examples
from affmotion.cli import main
from affmotion.io import load_motion, load_motion_info, save_keyframes

matplotlib.use("Agg")

PNG = b"\x89PNG\r\n\x1a\n"


def test_optimize_writes_a_motion_that_meets_the_keyframes(workspace, capsys):
    folder, keys, _motion = workspace
    out = folder / "again.json"
    assert main(["optimize", str(keys), "-o", str(out), "--knots-per-interval", "2", "--refine", "adaptive"]) == 0
    printed = capsys.readouterr().out
    assert "insert 3 knots" in printed and "bound" in printed and "keyframes met to" in printed
    result = load_motion(out)
    info = load_motion_info(out)
    expected = examples.get("fig3").keyframes.matrices
    assert np.max(np.abs(result(info["keyframe_times"]) - expected)) < 1e-12
    assert info["value"] >= info["lower_bound"] > 0
    assert info["options"]["refine"] == "adaptive"


def test_optimize_json_output(workspace, capsys):
    folder, keys, _ = workspace
    assert (
        main(["optimize", str(keys), "-o", str(folder / "j.json"), "--json", "--rigidity", "r", "--energy", "0.1"]) == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert report["stages"][-1]["action"] == "energy weight 0.1"
    assert report["keyframe_error"] < 1e-12


def test_no_progress_display_off_a_terminal(tmp_path, capsys):
    from affmotion import Keyframes

    angles = np.linspace(0, 20, 220)
    linear = np.stack([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles]) * 1.1
    path = save_keyframes(Keyframes(linear=linear, translation=np.c_[angles, np.sin(angles)]), tmp_path / "many.json")
    assert main(["optimize", str(path), "-o", str(tmp_path / "m.json")]) == 0
    assert capsys.readouterr().err == ""  # stderr is no terminal here: no redraws in logs
    assert main(["optimize", str(path), "-o", str(tmp_path / "m.json"), "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")


def test_plot_snapshot_animate_sample(workspace):
    folder, keys, motion = workspace
    png = folder / "gram.png"
    assert (
        main(["plot", str(motion), "--keyframes", str(keys), "--initial", "--baseline", "polar", "-o", str(png)]) == 0
    )
    assert png.read_bytes().startswith(PNG)
    assert main(["plot", str(motion), "--initial", "-o", str(folder / "x.png")]) == 2  # needs --keyframes
    svg = folder / "snap.svg"
    assert main(["snapshot", str(motion), "--keyframes", str(keys), "-o", str(svg)]) == 0
    assert b"<svg" in svg.read_bytes()[:2000]
    gif = folder / "anim.gif"
    assert (
        main(["animate", str(motion), "--keyframes", str(keys), "-o", str(gif), "--fps", "6", "--duration", "0.5"]) == 0
    )
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames > 1
    csv_path = folder / "frames.csv"
    assert main(["sample", str(motion), "-o", str(csv_path), "--count", "7"]) == 0
    rows = csv_path.read_text().splitlines()
    assert len(rows) == 8 and rows[0].startswith("frame,t,m00")
    json_path = folder / "frames.json"
    assert main(["sample", str(motion), "-o", str(json_path), "--fps", "10"]) == 0
    data = json.loads(json_path.read_text())
    assert np.allclose(np.diff(data["times"]), 0.1) and len(data["matrices"]) == 31


def test_sample_ends_on_the_domain_end(workspace):
    folder, _, motion = workspace
    lo, hi = load_motion(motion).domain
    fps = 2.5 / (hi - lo) * 3  # (b - a) * fps = 7.5: a shorter last frame
    path = folder / "fractional.json"
    assert main(["sample", str(motion), "-o", str(path), "--fps", repr(fps)]) == 0
    times = json.loads(path.read_text())["times"]
    assert len(times) == 9 and times[0] == lo and times[-1] == hi
    assert np.allclose(np.diff(times[:-1]), 1 / fps) and np.isclose(times[-1] - times[-2], 0.5 / fps)


def test_compare_prints_table_and_markdown(workspace, capsys):
    folder, keys, _ = workspace
    md = folder / "table.md"
    assert main(["compare", str(keys), "--markdown", str(md)]) == 0
    printed = capsys.readouterr().out
    for method in ("componentwise", "polar", "matrix_log", "optimized"):
        assert method in printed
    assert md.read_text().startswith("|")


def test_examples_and_demo(tmp_path, capsys):
    assert main(["examples"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in examples.names())
    out = tmp_path / "demo"
    assert main(["demo", "fig1", "fig5", "fig6", "-o", str(out), "--animate", "fig1"]) == 0
    printed = capsys.readouterr().out
    assert "fig5" in printed and "energy weight" in printed and str(out) in printed
    assert "uniform: path" in printed and "centripetal: path" in printed  # the FIG. 6 comparison
    names = {p.name for p in out.iterdir()}
    for stem in ("fig1", "fig5"):
        assert {
            f"{stem}-motion.json",
            f"{stem}-keyframes.json",
            f"{stem}-inner-products.png",
            f"{stem}-snapshot.png",
        } <= names
    assert "fig1.gif" in names and "summary.md" in names
    assert (out / "fig1-snapshot.png").read_bytes().startswith(PNG)
    assert "| fig5 |" in (out / "summary.md").read_text()


@pytest.mark.parametrize(
    "argv, code, message",
    [
        (["optimize", "missing.json", "-o", "m.json"], 2, "no such file"),
        (["demo", "fig9"], 2, "unknown example 'fig9'"),
        (["sample", "m.json", "-o", "m.json", "--count", "3"], 2, "it is an input file"),
        (["optimize"], 2, "required"),
        (["frobnicate"], 2, "invalid choice"),
    ],
)
def test_errors_exit_nonzero_without_traceback(tmp_path, monkeypatch, capsys, argv, code, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == code
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_malformed_input_is_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "affmotion-keyframes", "version": 1, "dimension": 2, "keyframes": []}')
    assert main(["optimize", str(bad), "-o", str(tmp_path / "m.json")]) == 2
    err = capsys.readouterr().err
    assert "bad.json: keyframes: expected at least 2 keyframes, got 0" in err
    assert not (tmp_path / "m.json").exists()


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError):
        main(["--debug", "optimize", str(tmp_path / "missing.json"), "-o", str(tmp_path / "m.json")])


def test_times_conflict_is_reported(workspace, capsys):
    folder, _, _ = workspace
    from affmotion import Keyframes

    timed = save_keyframes(
        Keyframes(linear=[np.eye(2)] * 3, translation=[[0, 0], [1, 0], [2, 1]], times=[0, 1, 3]), folder / "timed.json"
    )
    assert main(["optimize", str(timed), "-o", str(folder / "t.json"), "--times", "chord"]) == 2
    assert "has its own times" in capsys.readouterr().err


def test_python_dash_m(tmp_path):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "affmotion", "examples"], capture_output=True, text=True, check=False)
    assert done.returncode == 0 and "fig3" in done.stdout


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".usda", ".glb", ".3dm"])
def test_export_writes_files_other_tools_open(workspace, suffix):
    folder, keys, motion = workspace
    out = folder / f"export{suffix}"
    assert main(["export", str(motion), "--keyframes", str(keys), "-o", str(out)]) == 0
    data = out.read_bytes()
    assert len(data) > 100
    if suffix == ".glb":
        assert data[:4] == b"glTF"
    if suffix == ".usda":
        assert data.startswith(b"#usda")
    if suffix == ".obj":
        assert b"affmotion" in data[:500]  # what made it


def test_export_refuses_unknown_suffix_and_exports_the_affine_motion(workspace, capsys):
    folder, keys, motion = workspace
    assert main(["export", str(motion), "-o", str(folder / "x.abc")]) == 2
    assert ".abc" in capsys.readouterr().err
    # fig3's optimised motion shears; glTF holds it as a node chain (the default mode).
    assert main(["export", str(motion), "--keyframes", str(keys), "-o", str(folder / "a.glb")]) == 0
    assert main(["export", str(motion), "--keyframes", str(keys), "--mode", "rigid", "-o", str(folder / "r.glb")]) == 0
    assert main(["export", str(motion), "--units", "furlong", "-o", str(folder / "u.glb")]) == 2
    assert "--units" in capsys.readouterr().err


def _raw_file(folder, name, content):
    path = folder / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


def _bad_keyframes(tmp_path, name, **changes):
    data = {
        "format": "affmotion-keyframes",
        "version": 1,
        "dimension": 2,
        "keyframes": [{"linear": [[1, 0], [0, 1]]}, {"linear": [[2, 0], [0, 1]], "translation": [1, 0]}],
    }
    data.update(changes)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "make, message",
    [
        (
            lambda p: _bad_keyframes(p, "keys.json", test_vector=[[1, 0]]),
            'keys.json: unknown field "test_vector" (did you mean "test_vectors"?)',
        ),
        (
            lambda p: _bad_keyframes(
                p, "keys.json", keyframes=[{"linear": [[10**400, 0], [0, 1]]}, {"linear": [[1, 0], [0, 1]]}]
            ),
            "keys.json: keyframes[0].linear[0][0]: expected a real number, got an integer of 401 digits",
        ),
        (
            lambda p: _bad_keyframes(p, "keys.json", version=True),
            "keys.json: version: expected 1, got True (a boolean).",
        ),
        (
            lambda p: _raw_file(p, "keys.json", "[" * 10**6 + "]" * 10**6),
            "keys.json: nested too deeply",
        ),
        (
            lambda p: _raw_file(p, "keys.npz", np.random.default_rng(1).bytes(300)),
            "keys.npz: not a NumPy file",
        ),
        (
            lambda p: _raw_file(p, "keys.npz", b"PK\x03\x04" + bytes(300)),
            "keys.npz: not a readable NumPy file",
        ),
    ],
)
def test_bad_keyframe_files_exit_2_with_one_line_naming_the_file(tmp_path, capsys, make, message):
    path = make(tmp_path)
    assert main(["optimize", str(path), "-o", str(tmp_path / "m.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("affmotion: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and message in err
    assert not (tmp_path / "m.json").exists()


def test_allow_unknown_fields_before_or_after_the_subcommand(workspace, tmp_path, capsys):
    _, keys, motion = workspace
    data = json.loads(keys.read_text())
    data["colour"] = "red"
    data["keyframes"][0]["note"] = "first"
    extra = tmp_path / "extra.json"
    extra.write_text(json.dumps(data))
    out = tmp_path / "m.json"
    assert main(["optimize", str(extra), "-o", str(out), "--quiet"]) == 2
    assert 'extra.json: unknown field "colour"' in capsys.readouterr().err
    assert main(["optimize", str(extra), "-o", str(out), "--quiet", "--allow-unknown-fields"]) == 0
    assert main(["--allow-unknown-fields", "compare", str(extra)]) == 0
    assert main(["snapshot", str(motion), "--keyframes", str(extra), "-o", str(tmp_path / "s.png")]) == 2
    assert (
        main(
            [
                "snapshot",
                str(motion),
                "--keyframes",
                str(extra),
                "-o",
                str(tmp_path / "s.png"),
                "--allow-unknown-fields",
            ]
        )
        == 0
    )
    moved = json.loads(motion.read_text())
    moved["comment"] = "made elsewhere"
    odd = tmp_path / "odd-motion.json"
    odd.write_text(json.dumps(moved))
    capsys.readouterr()
    assert main(["sample", str(odd), "-o", str(tmp_path / "f.csv"), "--count", "3"]) == 2
    assert 'odd-motion.json: unknown field "comment"' in capsys.readouterr().err
    assert main(["sample", str(odd), "-o", str(tmp_path / "f.csv"), "--count", "3", "--allow-unknown-fields"]) == 0
    assert main(["--allow-unknown-fields", "plot", str(odd), "-o", str(tmp_path / "p.png")]) == 0
