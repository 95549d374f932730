"""The command line's conventions: convergence reports, progress, stdin/stdout, signals, leftovers, overwrites.

The signal tests run ``python -m affmotion`` as a subprocess on the package under test.
"""

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import affmotion
from affmotion import Keyframes, cli
from affmotion.cli import main
from affmotion.cli import progress as cli_progress
from affmotion.io import load_motion, load_scene, save_keyframes
from affmotion.io.atomic import temporary_host

matplotlib.use("Agg")

PACKAGE_ROOT = str(Path(affmotion.__file__).resolve().parents[1])


def _command(*args):
    return [sys.executable, "-m", "affmotion", *map(str, args)]


def _env():
    # The subprocess imports the package under test, not an installed copy.
    return {**os.environ, "PYTHONPATH": PACKAGE_ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _many_keyframes(path, count, noise=0.0):
    rng = np.random.default_rng(0)
    angles = np.linspace(0, 20, count)
    rotations = np.stack([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles])
    linear = 1.1 * rotations + noise * rng.normal(size=(count, 2, 2))
    return save_keyframes(Keyframes(linear=linear, translation=np.c_[angles, np.sin(angles)]), path)


def _temporaries(folder):
    return sorted(p.name for p in Path(folder).iterdir() if ".tmp" in p.name)


# --- 7: non-convergence is reported ---------------------------------------------------------------


def test_unconverged_stage_warns_on_stderr_naming_the_stage(workspace, capsys):
    folder, keys, _ = workspace
    out = folder / "short.json"
    assert main(["optimize", str(keys), "-o", str(out), "--max-iter", "1"]) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert lines and all(line.startswith("affmotion: warning: stage ") for line in lines)
    assert "stage 2 (insert 3 knots) did not converge: reached max_iter after 1 Newton steps" in lines[0]
    assert "--max-iter" in lines[0]
    assert "motion written" in captured.out
    assert json.loads(out.read_text())["info"]["converged"] is False


def test_json_has_top_level_converged_and_ratio(workspace, capsys):
    folder, keys, _ = workspace
    assert main(["optimize", str(keys), "-o", str(folder / "j.json"), "--json", "--max-iter", "1"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["converged"] is False and report["ratio"] > 1 and report["warnings"]
    assert main(["optimize", str(keys), "-o", str(folder / "j.json"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["converged"] is True and 1 <= report["ratio"] < 2 and report["warnings"] == []


def test_strict_turns_non_convergence_into_exit_1(workspace, capsys):
    folder, keys, _ = workspace
    out = folder / "strict.json"
    assert main(["optimize", str(keys), "-o", str(out), "--max-iter", "1", "--strict", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("affmotion: error: stage 2 (insert 3 knots) did not converge")
    assert out.exists()  # written all the same, marked converged: false
    assert main(["optimize", str(keys), "-o", str(out), "--strict", "--quiet"]) == 0


# --- 8: the progress display -----------------------------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_shows_stage_newton_step_value_gradient_and_time_left(tmp_path, monkeypatch, capsys):
    keys = _many_keyframes(tmp_path / "many.json", 600, noise=0.05)
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(cli_progress, "_PROGRESS_DELAY", 0.0)
    monkeypatch.setattr(
        cli_progress, "_PROGRESS_INTERVAL", 0.0
    )  # draw every step: the stage may take a tenth of a second
    assert main(["optimize", str(keys), "-o", str(tmp_path / "m.json")]) == 0
    shown = terminal.getvalue()
    assert "stage 2/2: insert 599 knots | Newton " in shown and "/200" in shown
    assert ", value " in shown and "|gradient| " in shown and "up to " in shown and "s/step" in shown
    assert "insert 599 knots" in capsys.readouterr().out  # the table still goes to stdout
    assert cli_progress._progress_wanted(cli.build_parser().parse_args(["optimize", "k", "-o", "m"]), terminal)
    for flag in ("--quiet", "--json"):
        assert not cli_progress._progress_wanted(
            cli.build_parser().parse_args(["optimize", "k", "-o", "m", flag]), terminal
        )
    assert not cli_progress._progress_wanted(cli.build_parser().parse_args(["optimize", "k", "-o", "m"]), io.StringIO())


def test_progress_on_a_pseudo_terminal_and_not_in_the_pipe(tmp_path):
    import pty

    keys = _many_keyframes(tmp_path / "many.json", 600, noise=0.05)
    master, slave = pty.openpty()
    # The display waits half a second and redraws at most every tenth: here at once and every step,
    # however fast this machine runs the stage.
    eager = (
        "import sys, affmotion.cli as cli, affmotion.cli.progress as progress; "
        "progress._PROGRESS_DELAY = progress._PROGRESS_INTERVAL = 0.0; sys.exit(cli.main(sys.argv[1:]))"
    )
    command = [sys.executable, "-c", eager, "optimize", str(keys), "-o", str(tmp_path / "m.json")]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=slave, env=_env())
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = process.stdout.read().decode()
    assert process.wait(timeout=120) == 0
    shown = b"".join(chunks).decode()
    assert "stage 2/2: insert 599 knots | Newton " in shown and ", value " in shown and "left" in shown
    assert "\r" not in out and "insert 599 knots" in out


# --- 9: conventions --------------------------------------------------------------------------------


def test_a_reader_that_leaves_early_ends_the_run_quietly(workspace):
    # `affmotion sample m.json -o - | head -1`: standard output closes under the writer. (Closed before
    # the child writes: the end of a pipe closed in the middle of a write is not reported the same way
    # on every kernel.)
    _, _, motion = workspace
    process = subprocess.Popen(
        _command("sample", motion, "-o", "-", "--count", "20000"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
    )
    process.stdout.close()
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141
    assert "Traceback" not in err and "Broken pipe" not in err


def test_dash_is_stdout_and_stdin(workspace, tmp_path, monkeypatch, capsys):
    _, keys, _ = workspace
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(keys.read_bytes())))
    assert main(["optimize", "-", "-o", "-"]) == 0
    captured = capsys.readouterr()
    motion_text = captured.out
    assert json.loads(motion_text)["format"] == "affmotion-motion"
    assert "motion written to standard output" in captured.err  # the table goes to stderr
    assert not (tmp_path / "-").exists()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(motion_text.encode())))
    assert main(["sample", "-", "-o", "-", "--count", "5"]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines()[0].startswith("frame,t,m00") and len(captured.out.splitlines()) == 6
    assert "5 frames written to standard output" in captured.err
    assert main(["optimize", str(keys), "-o", "-", "--json"]) == 2
    assert "both write to standard output" in capsys.readouterr().err


def test_a_pipeline_of_subprocesses(workspace, tmp_path):
    _, keys, _ = workspace
    motion = subprocess.run(
        _command("optimize", "-", "-o", "-"), input=keys.read_bytes(), capture_output=True, env=_env(), check=True
    )
    frames = subprocess.run(
        _command("sample", "-", "-o", "-", "--format", "json", "--count", "4"),
        input=motion.stdout,
        capture_output=True,
        env=_env(),
        check=True,
    )
    assert len(json.loads(frames.stdout)["matrices"]) == 4


def test_debug_works_after_the_subcommand_too(tmp_path):
    with pytest.raises(ValueError):
        main(["optimize", str(tmp_path / "missing.json"), "-o", str(tmp_path / "m.json"), "--debug"])


def test_sample_defaults_to_30_fps(workspace):
    folder, _, motion = workspace
    out = folder / "default.json"
    assert main(["sample", str(motion), "-o", str(out)]) == 0
    times = json.loads(out.read_text())["times"]
    assert np.allclose(np.diff(times), 1 / 30)


def test_compare_json(workspace, capsys):
    _, keys, _ = workspace
    assert main(["compare", str(keys), "--json", "--target-ratio", "1.1"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert set(table["rows"]) == {"componentwise", "polar", "matrix_log", "optimized"}


def test_energy_weights_do_not_swallow_the_keyframe_file(workspace, capsys):
    folder, keys, _ = workspace
    for weights in (["--energy", "0.1,1"], ["--energy", "0.1", "--energy", "1"]):
        assert main(["optimize", *weights, str(keys), "-o", str(folder / "e.json"), "--json"]) == 0
        actions = [stage["action"] for stage in json.loads(capsys.readouterr().out)["stages"]]
        assert actions[-2:] == ["energy weight 0.1", "energy weight 1"]
    assert main(["optimize", str(keys), "-o", str(folder / "e.json"), "--energy", "0.1,x"]) == 2
    assert "expected numbers separated by commas" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["motion.npy", "motion.txt", "motion"])
def test_optimize_refuses_a_suffix_it_cannot_write(workspace, tmp_path, capsys, name):
    _, keys, _ = workspace
    assert main(["optimize", str(keys), "-o", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err
    assert "Cannot write a motion as" in err and ".json" in err and err.count("\n") == 1
    assert not (tmp_path / name).exists()


def test_file_named_outputs_refuse_stdout(workspace, capsys):
    _, _, motion = workspace
    assert main(["snapshot", str(motion), "-o", "-"]) == 2
    assert "cannot write to standard output" in capsys.readouterr().err
    assert main(["demo", "fig1", "-o", "-"]) == 2


def test_ctrl_c_exits_130_with_one_line(tmp_path):
    keys = _many_keyframes(tmp_path / "big.json", 3000, noise=0.05)
    out = tmp_path / "out.json"
    process = subprocess.Popen(
        _command("optimize", keys, "-o", out, "--knots-per-interval", "3"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
        # A test run started in the background inherits SIGINT ignored (and so would the child): undo that.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(3.0)  # well inside the Newton iterations (about 15 s in all)
    assert process.poll() is None
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130
    assert stderr.decode() == "affmotion: interrupted\n" and stdout == b""
    assert not out.exists() and _temporaries(tmp_path) == []


# --- 10: inputs users have -------------------------------------------------------------------------


def test_the_csv_that_sample_writes_reads_as_keyframes(workspace, tmp_path, monkeypatch, capsys):
    _, _, motion = workspace
    frames = tmp_path / "frames.csv"
    assert main(["sample", str(motion), "-o", str(frames), "--count", "6"]) == 0
    assert main(["optimize", str(frames), "-o", str(tmp_path / "again.json"), "--quiet"]) == 0
    keys = load_scene(frames).keyframes
    again = load_motion(tmp_path / "again.json")
    assert np.allclose(again(keys.times), keys.matrices, atol=1e-12)
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(frames.read_bytes())))
    assert main(["convert", "-", "-o", str(tmp_path / "k.npz")]) == 0
    assert np.array_equal(load_scene(tmp_path / "k.npz").keyframes.times, keys.times)


def test_convert_to_numpy_refuses_to_drop_without_force(workspace, tmp_path, capsys):
    _, keys, _ = workspace  # it has a shape
    out = tmp_path / "k.npz"
    assert main(["convert", str(keys), "-o", str(out)]) == 2
    assert "cannot hold the shape" in capsys.readouterr().err and not out.exists()
    assert main(["convert", str(keys), "-o", str(out), "--force"]) == 0
    assert "does not hold the shape" in capsys.readouterr().err and out.exists()


# --- 11: leftovers and overwrites ------------------------------------------------------------------

_SLOW_WRITER = """
import sys, time
from affmotion.io import write_atomic_with

def write(temporary):
    with open(temporary, "w") as stream:
        stream.write("{" + " " * 2_000_000)
        stream.flush()
        print("writing", flush=True)
        time.sleep(120)

write_atomic_with(sys.argv[1], write)
"""


def test_a_later_run_removes_the_temporary_of_a_killed_writer(workspace, tmp_path):
    _, _, motion = workspace
    target = tmp_path / "out.json"
    writer = subprocess.Popen(
        [sys.executable, "-c", _SLOW_WRITER, str(target)], stdout=subprocess.PIPE, text=True, env=_env()
    )
    assert writer.stdout.readline() == "writing\n"
    writer.send_signal(signal.SIGKILL)
    writer.wait(timeout=30)
    stale = _temporaries(tmp_path)
    host = temporary_host()
    assert len(stale) == 1 and stale[0].startswith(f".out.json.affmotion-{host}-{writer.pid}-")
    # A temporary of a running process (this one), one of another machine (whose processes this one
    # cannot see: the dead writer's id, another host), one named as before hosts were, and the user's
    # own files stay.
    alive = tmp_path / f".other.json.affmotion-{host}-{os.getpid()}-abcd1234.tmp.json"
    elsewhere = tmp_path / f".out.json.affmotion-{host}x-{writer.pid}-abcd1234.tmp.json"
    older = tmp_path / f".out.json.affmotion-{writer.pid}-abcd1234.tmp.json"
    mine = tmp_path / ".notes.tmp.json"
    for path in (alive, elsewhere, older, mine):
        path.write_text("{")
    assert main(["sample", str(motion), "-o", str(tmp_path / "frames.csv"), "--count", "3"]) == 0
    assert _temporaries(tmp_path) == sorted([alive.name, elsewhere.name, older.name, mine.name])
    assert not target.exists()


def test_demo_refuses_to_overwrite_files_it_did_not_write(tmp_path, capsys):
    folder = tmp_path / "out"
    folder.mkdir()
    theirs = folder / "fig1-motion.json"
    theirs.write_text("the user's own")
    argv = ["demo", "fig1", "-o", str(folder), "--no-export", "--animate", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Refusing to overwrite fig1-motion.json" in err and "--force" in err
    assert theirs.read_text() == "the user's own" and sorted(p.name for p in folder.iterdir()) == [theirs.name]
    assert main([*argv, "--force"]) == 0
    assert theirs.read_text() != "the user's own"
    manifest = json.loads((folder / ".affmotion-demo.json").read_text())
    assert "fig1-motion.json" in manifest["files"] and "summary.md" in manifest["files"]
    assert main(argv) == 0  # its own files, listed in the manifest: overwritten without --force
