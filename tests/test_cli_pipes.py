"""The command line in pipes, with real subprocesses: streaming output, closed streams, Ctrl-C.

Each subprocess runs the package under test (``PYTHONPATH``) with SIGINT at its
default: a test run started in the background hands its children SIGINT ignored.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import affmotion
from affmotion import AffineSplineMotion
from affmotion.cli import main
from affmotion.io import load_scene, save_motion

PACKAGE_ROOT = str(Path(affmotion.__file__).resolve().parents[1])


def _command(*args):
    return [sys.executable, "-m", "affmotion", *map(str, args)]


def _env():
    return {**os.environ, "PYTHONPATH": PACKAGE_ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _temporaries(folder):
    return sorted(p.name for p in Path(folder).iterdir() if ".tmp" in p.name)


def test_sample_streams_its_first_line_and_a_reader_that_leaves_ends_it_quietly(workspace):
    # 3 million frames take the sampler many seconds: the first line must come long before the last.
    _, _, motion = workspace
    process = subprocess.Popen(
        _command("sample", motion, "-o", "-", "--count", "3000000"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
    )
    first = process.stdout.readline()
    assert first.startswith(b"frame,t,m00,m01,m02,")
    second = process.stdout.readline()
    assert second.startswith(b"0,0.0,1.0,")
    assert process.poll() is None  # still computing: the lines came as they were computed
    process.stdout.close()  # `| head -2` leaves
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141
    assert err == ""  # quietly: no traceback, and not "3000000 frames written"


def test_standard_output_closed_from_the_start_is_a_reader_that_left(workspace):
    _, _, motion = workspace
    done = subprocess.run(
        _command("sample", motion, "-o", "-", "--count", "5"),
        stderr=subprocess.PIPE,
        env=_env(),
        preexec_fn=lambda: os.close(1),  # `>&-`
        timeout=120,
    )
    assert done.returncode == 141 and done.stderr == b""


def test_standard_input_closed_is_an_input_error(tmp_path):
    done = subprocess.run(
        _command("optimize", "-", "-o", tmp_path / "m.json"),
        capture_output=True,
        env=_env(),
        preexec_fn=lambda: os.close(0),  # `<&-`
        timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.decode() == (
        "affmotion: error: -: standard input is closed; give a file name, or pipe the file in (… < keys.json)\n"
    )
    assert not (tmp_path / "m.json").exists()


# A library that catches the KeyboardInterrupt raised inside it and goes on, as usd-core's import does
# (measured: Ctrl-C while `export -o x.usda` imported pxr exited 0 with the file written).
_SWALLOWING_EXPORT = """
import os, signal, sys, time
from affmotion.cli import main
import affmotion.export.gltf as gltf

real = gltf.require

def swallowing(*args):
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)
    except KeyboardInterrupt:
        pass  # swallowed
    return real(*args)

gltf.require = swallowing
sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_that_a_library_swallows_still_exits_130_and_writes_nothing(workspace, tmp_path):
    pytest.importorskip("pygltflib")
    _, _, motion = workspace
    out = tmp_path / "motion.glb"
    done = subprocess.run(
        [sys.executable, "-c", _SWALLOWING_EXPORT, "export", str(motion), "-o", str(out)],
        capture_output=True,
        env=_env(),
        preexec_fn=_default_sigint,
        timeout=120,
    )
    assert done.returncode == 130
    assert done.stderr.decode() == "affmotion: interrupted\n" and done.stdout == b""
    assert not out.exists() and _temporaries(tmp_path) == []


def test_ctrl_c_while_sample_writes_its_file_removes_the_temporary(workspace, tmp_path):
    _, _, motion = workspace
    out = tmp_path / "frames.csv"
    process = subprocess.Popen(
        _command("sample", motion, "-o", out, "--count", "3000000"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
        preexec_fn=_default_sigint,
    )
    deadline = time.monotonic() + 120
    while not _temporaries(tmp_path) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    assert _temporaries(tmp_path) and process.poll() is None  # writing, chunk by chunk
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130
    assert stderr.decode() == "affmotion: interrupted\n" and stdout == b""
    assert not out.exists() and _temporaries(tmp_path) == []


def test_sample_csv_reads_back_in_ten_dimensions(tmp_path, capsys):
    # A 10-dimensional motion has 11 x 11 matrices: `m010` would be m0,10 or m01,0; sample writes m0_10.
    rng = np.random.default_rng(3)
    rows = [np.eye(11)[:10], np.eye(11)[:10] + 0.1 * rng.normal(size=(10, 11))]
    motion_file = save_motion(AffineSplineMotion.bezier(rows), tmp_path / "m.json")
    frames, keys = tmp_path / "frames.csv", tmp_path / "keys.json"
    assert main(["sample", str(motion_file), "-o", str(frames), "--count", "4", "-q"]) == 0
    header = frames.read_text().splitlines()[0].split(",")
    assert header[:4] == ["frame", "t", "m0_0", "m0_1"] and "m0_10" in header and "m10_10" in header
    assert main(["convert", str(frames), "-o", str(keys), "-q"]) == 0
    scene = load_scene(keys)
    motion = AffineSplineMotion.bezier(rows)
    assert scene.keyframes.dim == 10
    assert np.array_equal(scene.keyframes.matrices, motion(np.linspace(0, 1, 4)))
    capsys.readouterr()


# --- conventions ------------------------------------------------------------------------------


def test_every_subcommand_takes_quiet_and_no_subcommand_lists_a_dead_title():
    from affmotion.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    for name, command in sub.choices.items():
        assert "-q" in command._option_string_actions and "--quiet" in command._option_string_actions, name
    assert "--title" not in sub.choices["export"]._option_string_actions  # no export file shows a title
    assert "--title" in sub.choices["snapshot"]._option_string_actions
    help_text = sub.choices["export"].format_help()
    assert "USD time code = 24 * --time-scale * t" in " ".join(help_text.split())  # 24 time codes a second


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["optimize", "KEYS", "-o", "OUT", "--degree", "4"], "--degree"),
        (["optimize", "KEYS", "-o", "OUT", "--knots-per-interval", "-1"], "--knots-per-interval"),
        (["sample", "MOTION", "-o", "OUT", "--count", "1"], "--count"),
        (["animate", "MOTION", "-o", "OUT.gif", "--duration", "0"], "--duration"),
    ],
)
def test_option_errors_name_the_flag_not_the_parameter(workspace, tmp_path, capsys, argv, flag):
    _, keys, motion = workspace
    given = {"KEYS": str(keys), "MOTION": str(motion), "OUT": str(tmp_path / "o.json")}
    argv = [given.get(a, a.replace("OUT", str(tmp_path / "o"))) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"Expected {flag} " in err or f"odd {flag} " in err
    assert "`" not in err


def test_quiet_silences_the_messages(workspace, tmp_path, capsys):
    _, keys, motion = workspace
    assert main(["sample", str(motion), "-o", str(tmp_path / "f.csv"), "--count", "3", "-q"]) == 0
    assert main(["export", str(motion), "-o", str(tmp_path / "m.obj"), "-q"]) == 0
    assert main(["snapshot", str(motion), "-o", str(tmp_path / "s.png"), "-q"]) == 0
    assert main(["compare", str(keys), "--markdown", str(tmp_path / "t.md"), "-q"]) == 0
    assert main(["examples", "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert (tmp_path / "f.csv").exists() and (tmp_path / "t.md").exists() and (tmp_path / "s.png").exists()


def test_examples_writes_one_examples_keyframes(tmp_path, capsys):
    from affmotion import examples

    out = tmp_path / "keys.json"
    assert main(["examples", "fig5", "-o", str(out)]) == 0
    assert capsys.readouterr().out == f"fig5: 5 keyframes written to {out}\n"
    scene, ex = load_scene(out), examples.get("fig5")
    assert np.array_equal(scene.keyframes.matrices, ex.keyframes.matrices)
    assert np.array_equal(scene.test_points, ex.options["energy_points"]) and scene.shape is not None
    assert main(["examples", "fig5"]) == 2
    assert "give both" in capsys.readouterr().err
    assert main(["examples", "fig9", "-o", str(tmp_path / "x.json")]) == 2
    assert "unknown example 'fig9'" in capsys.readouterr().err
