"""Batch runs (affmotion.batch, ``affmotion batch``) on a LocalCluster of 2 workers and on dask subprocesses.

One cluster serves the module (``cluster``); the command line reaches it with
``--scheduler``, and one test starts its own local cluster with ``-j``.
"""

import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import affmotion
from affmotion import Keyframes, Rigidity, batch, examples, minimize_distortion
from affmotion.cli import main
from affmotion.io import Scene, load_motion_with_info, load_scene, save_keyframes

distributed = pytest.importorskip("distributed")

PACKAGE_ROOT = str(Path(affmotion.__file__).resolve().parents[1])
GOOD = ("fig3", "fig4", "fig5", "fig6", "fig7")


def _slow_scene():
    """Keyframes whose file makes Newton converge slowly: the weights couple the test vectors only across.

    With ``weights = [[0, 1], [1, 0]]`` the rigidity has only the cross term
    (q1ᵀA″ᵀA″q2)², whose Hessian is singular along many directions, so Newton
    converges linearly: this file needs about 200 steps (measured), 50 are allowed.
    """
    rng = np.random.default_rng(4)
    keys = Keyframes(linear=rng.normal(size=(8, 2, 2)), translation=rng.normal(size=(8, 2)))
    return Scene(keys, test_vectors=np.eye(2), weights=np.array([[0.0, 1.0], [1.0, 0.0]]))


def _library(folder):
    """Good keyframe files (the built-in examples), a corrupt one, a NaN one and a non-convergent one."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in GOOD:
        save_keyframes(Scene(examples.get(name).keyframes), folder / f"{name}.json")
    (folder / "corrupt.json").write_text('{"format": "affmotion-keyframes", "version": 1, "keyfr')
    matrices = np.tile(np.eye(3), (4, 1, 1))
    matrices[2, 0, 1] = np.nan
    np.save(folder / "nan.npy", matrices)
    save_keyframes(_slow_scene(), folder / "slow.json")
    return folder


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 worker processes (one thread each) and its client, for the whole module."""
    with batch.local_client(2) as client:
        yield client


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return _library(tmp_path_factory.mktemp("library"))


@pytest.fixture(scope="module")
def first_run(cluster, library, tmp_path_factory):
    """``affmotion batch 'library/*' -o out --scheduler …`` once: (exit code, out folder, report)."""
    out = tmp_path_factory.mktemp("out")
    code = main(["batch", str(library / "*"), "-o", str(out), "--scheduler", cluster.scheduler.address, "-q"])
    return code, out, json.loads((out / batch.REPORT_JSON).read_text())


def _by_name(report):
    return {Path(e["input"]).name: e for e in report["entries"]}


def _single_file_error(path, tmp_path, capsys):
    """The line ``affmotion optimize`` prints for a bad input."""
    capsys.readouterr()
    assert main(["optimize", str(path), "-o", str(tmp_path / "single.json")]) == 2
    return capsys.readouterr().err.strip()


# --- a library with bad files -----------------------------------------------------------


def test_good_outputs_present_loadable_and_those_of_optimize(first_run, library):
    code, out, report = first_run
    assert code == 1  # some inputs failed
    entries = _by_name(report)
    for name in GOOD:
        entry = entries[f"{name}.json"]
        assert entry["status"] == "ok" and entry["converged"] is True and entry["error"] is None
        motion, info = load_motion_with_info(out / f"{name}.motion.json")
        # independently: the same pipeline called directly gives the same motion
        keys = load_scene(library / f"{name}.json").keyframes
        result = minimize_distortion(keys, Rigidity(order=2))
        np.testing.assert_allclose(motion.coefficients, result.motion.coefficients, rtol=0, atol=1e-12)
        np.testing.assert_allclose(motion(result.times), keys.matrices, atol=1e-10)
        assert entry["value"] == pytest.approx(result.value, rel=1e-12) == info["value"]
        record = info["batch"]
        assert record["task"] == "optimize"
        assert record["input_sha256"] == batch.file_sha256(library / f"{name}.json") == entry["input_sha256"]
        assert record["options"] == report["options"]
        assert entry["worker"] and entry["peak_mib"] > 10 and entry["seconds"] > 0
    assert len({entries[f"{name}.json"]["worker"] for name in GOOD}) <= 2


def test_bad_inputs_are_reported_with_the_single_file_commands_error(first_run, library, tmp_path, capsys):
    _, out, report = first_run
    entries = _by_name(report)
    for name in ("corrupt.json", "nan.npy"):
        entry = entries[name]
        assert entry["status"] == "failed" and entry["output"] is None
        assert entry["error"] == _single_file_error(library / name, tmp_path, capsys)
    assert "not valid JSON" in entries["corrupt.json"]["error"]
    assert "expected finite numbers, got nan" in entries["nan.npy"]["error"]
    assert not (out / "corrupt.motion.json").exists() and not (out / "nan.motion.json").exists()
    assert report["counts"] == {"ok": len(GOOD), "unconverged": 1, "failed": 2, "skipped": 0}


def test_non_convergence_is_its_own_status_with_the_warning_and_a_written_motion(first_run):
    _, out, report = first_run
    entry = _by_name(report)["slow.json"]
    assert entry["status"] == "unconverged" and entry["converged"] is False
    assert entry["error"].startswith("affmotion: warning: stage 2 (insert 7 knots) did not converge: reached max_iter")
    _, info = load_motion_with_info(out / "slow.motion.json")
    assert info["converged"] is False and info["stages"][1]["iterations"] == 200


def test_markdown_report_has_a_row_per_input(first_run):
    _, out, report = first_run
    text = (out / batch.REPORT_MARKDOWN).read_text()
    assert "| input | status | value | ratio | converged | seconds | error |" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "input | status" not in line]
    assert len(rows) == len(report["entries"]) == len(GOOD) + 3
    assert any("| failed |" in row and "not valid JSON" in row for row in rows)


def test_rerun_skips_everything_fast_and_force_recomputes(first_run, library):
    _, out, before = first_run
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.motion.json")}
    start = time.perf_counter()
    # no client given: a cluster would be started only if some input needed work
    report = batch.run([library / "*"], out_dir=out)
    assert time.perf_counter() - start < 2.0
    assert all(e.skipped for e in report.entries)
    assert report.exit_code == 1  # the same failures, kept
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.motion.json")} == stamps
    old = _by_name(before)
    for entry in report.entries:
        assert (entry.status, entry.value, entry.error) == tuple(
            old[Path(entry.input).name][k] for k in ("status", "value", "error")
        )


def test_force_recomputes_everything(cluster, library, tmp_path):
    out = tmp_path / "out"
    batch.run([library / "fig3.json", library / "corrupt.json"], out_dir=out, client=cluster)
    stamp = (out / "fig3.motion.json").stat().st_mtime_ns
    report = batch.run([library / "fig3.json", library / "corrupt.json"], out_dir=out, client=cluster, force=True)
    assert not any(e.skipped for e in report.entries)
    assert (out / "fig3.motion.json").stat().st_mtime_ns != stamp
    assert [e.status for e in report.entries] == ["ok", "failed"]


def test_changed_input_or_options_are_recomputed(cluster, tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    for name in ("fig3", "fig4"):
        save_keyframes(Scene(examples.get(name).keyframes), lib / f"{name}.json")
    out = tmp_path / "out"
    batch.run([lib / "*.json"], out_dir=out, client=cluster)
    save_keyframes(Scene(examples.get("fig5").keyframes), lib / "fig4.json")  # new content, same name
    report = batch.run([lib / "*.json"], out_dir=out, client=cluster)
    assert [e.skipped for e in report.entries] == [True, False]  # fig3 kept, fig4 redone
    assert load_motion_with_info(out / "fig4.motion.json")[1]["batch"]["input_sha256"] == batch.file_sha256(
        lib / "fig4.json"
    )
    report = batch.run([lib / "*.json"], out_dir=out, client=cluster, knots_per_interval=2)
    assert not any(e.skipped for e in report.entries)
    assert load_motion_with_info(out / "fig3.motion.json")[1]["options"]["knots_per_interval"] == 2


def test_api_and_command_line_record_the_same_options(cluster, library, tmp_path):
    out = tmp_path / "out"
    assert (
        main(["batch", str(library / "fig3.json"), "-o", str(out), "--scheduler", cluster.scheduler.address, "-q"])
        + main(
            ["batch", str(library / "fig4.json"), "-o", str(out), "--energy", "0.1,1", "--rigidity", "r", "-q"]
            + ["--scheduler", cluster.scheduler.address]
        )
        == 0
    )
    report = batch.run([library / "fig3.json"], out_dir=out)  # API, default options: the CLI's output is kept
    assert report.entries[0].skipped
    options = load_motion_with_info(out / "fig4.motion.json")[1]["batch"]["options"]
    assert options["energy"] == [[0.1, 1.0]] and options["rigidity"] == "r"
    report = batch.run([library / "fig4.json"], out_dir=out, energy=[0.1, 1], rigidity="r")
    assert report.entries[0].skipped


def test_folders_below_the_common_folder_are_kept(cluster, tmp_path):
    for trial in ("a", "b"):
        (tmp_path / "lib" / trial).mkdir(parents=True)
        save_keyframes(Scene(examples.get("fig3").keyframes), tmp_path / "lib" / trial / "keys.json")
    report = batch.run([tmp_path / "lib" / "**" / "*.json"], out_dir=tmp_path / "out", client=cluster)
    assert [Path(e.output).relative_to(tmp_path / "out").as_posix() for e in report.entries] == [
        "a/keys.motion.json",
        "b/keys.motion.json",
    ]


# --- a lost worker ----------------------------------------------------------------------


def test_killing_a_worker_mid_batch_still_yields_every_output(cluster, tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    rng = np.random.default_rng(1)
    for i in range(16):  # about 0.1 s each
        keys = Keyframes(linear=rng.normal(size=(12, 2, 2)), translation=rng.normal(size=(12, 2)))
        save_keyframes(keys, lib / f"k{i:02d}.json")
    pids = cluster.run(os.getpid)
    killed = []

    def kill_one(entry, counts):
        if not killed:
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    report = batch.run(
        [lib / "*.json"], out_dir=tmp_path / "out", client=cluster, progress=kill_one, knots_per_interval=3
    )
    assert killed and report.exit_code == 0
    assert all(e.status == "ok" for e in report.entries)
    for entry in report.entries:
        load_motion_with_info(entry.output)
    cluster.wait_for_workers(2, timeout=30)
    assert killed[0] not in cluster.run(os.getpid).values()  # the nanny started a new worker process
    assert not [p for p in (tmp_path / "out").iterdir() if ".tmp" in p.name]


# --- dask scheduler and dask worker as processes ----------------------------------------


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_existing_cluster_of_dask_processes(library, tmp_path):
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    if dask is None:
        pytest.skip("no dask command")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": PACKAGE_ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    scheduler = subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet
    )
    worker = subprocess.Popen(
        [dask, "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"],
        **quiet,
    )
    try:
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=30)
        out = tmp_path / "out"
        code = main(["batch", str(library / "fig*.json"), "-o", str(out), "--scheduler", address, "-q"])
        assert code == 0
        assert sorted(p.name for p in out.glob("*.motion.json")) == [f"{n}.motion.json" for n in GOOD]
    finally:
        for process in (worker, scheduler):
            process.terminate()
        for process in (worker, scheduler):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()


# --- the command line's own local cluster, progress, usage --------------------------------


def test_local_cluster_of_the_command_line_and_line_progress(library, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["batch", str(library / "fig3.json"), str(library / "corrupt.json"), "-o", str(out), "-j", "1"])
    assert code == 1
    printed = capsys.readouterr().out.splitlines()
    assert sorted(line.split()[0] for line in printed[:2]) == ["[1/2]", "[2/2]"]  # one line per finished input
    assert sorted(line.split()[1] for line in printed[:2]) == ["failed", "ok"]
    assert printed[-1].startswith("2 inputs: 1 ok, 0 unconverged, 1 failed (0 kept from an earlier run)")
    assert (out / "fig3.motion.json").is_file()


def test_all_good_exits_zero(cluster, library, tmp_path):
    code = main(
        ["batch", str(library / "fig[35].json"), "-o", str(tmp_path), "--scheduler", cluster.scheduler.address, "-q"]
    )
    assert code == 0


def test_bar_progress_on_a_terminal_shows_done_failed_running():
    stream = io.StringIO()
    progress = batch.Progress(stream, bar=True, mininterval=0)
    progress(batch.BatchEntry("a.json", "ok", seconds=0.1), {"done": 1, "failed": 0, "running": 2, "total": 4})
    progress(batch.BatchEntry("b.json", "failed"), {"done": 1, "failed": 1, "running": 2, "total": 4})
    progress.close()
    assert "2/4" in stream.getvalue() and "done 1, failed 1, running 2" in stream.getvalue()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["nothing-here-*.json"], "no file matches"),
        (["LIB", "-o", "-"], "give -o a folder name"),
        (["LIB", "--task", "fit", "--smoothing", "lots"], "--smoothing 'lots'"),
        (["LIB", "--retries", "-1"], "--retries"),
        (["LIBDIR"], "is a folder"),
        (["LIB", "--markers", "RASI", "LASI"], "batch: --markers is an option of --task fit; --task optimize does not"),
        (["LIB", "--task", "fit", "--refine", "none"], "--refine is an option of --task optimize; --task fit does not"),
        (["LIB", "--timeout", "0"], "--timeout: expected a positive number of seconds, got 0.0"),
    ],
)
def test_usage_errors_exit_2_with_one_line(library, tmp_path, capsys, argv, message):
    argv = [str(library / "fig3.json") if a == "LIB" else str(library) if a == "LIBDIR" else a for a in argv]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "out")]
    assert main(["batch", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_two_inputs_with_one_output_are_refused(tmp_path):
    save_keyframes(Scene(examples.get("fig3").keyframes), tmp_path / "keys.json")
    save_keyframes(examples.get("fig3").keyframes, tmp_path / "keys.npz")
    with pytest.raises(affmotion.InputError, match=r"keys.json and .*keys.npz would both write"):
        batch.run([tmp_path / "keys.*"], out_dir=tmp_path / "out")


def test_unknown_or_bad_option_is_an_input_error_naming_it(library, tmp_path):
    with pytest.raises(
        affmotion.InputError, match=r"unknown option 'knots_per_intervall'.*did you mean 'knots_per_interval'"
    ):
        batch.run([library / "fig3.json"], out_dir=tmp_path, knots_per_intervall=2)
    with pytest.raises(affmotion.InputError, match=r"--refine: invalid choice: 'sideways'"):
        batch.run([library / "fig3.json"], out_dir=tmp_path, refine="sideways")


def test_without_dask_the_command_names_the_pip_install(library, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    assert main(["batch", str(library / "fig3.json"), "-o", str(tmp_path / "out")]) == 2
    assert "pip install 'affmotion[batch]'" in capsys.readouterr().err


def test_report_is_strict_json_with_every_field(first_run):
    _, out, report = first_run
    json.loads((out / batch.REPORT_JSON).read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the report"))
    assert report["format"] == "affmotion-batch-report" and report["task"] == "optimize"
    fields = {"input", "status", "output", "skipped", "seconds", "value", "ratio", "converged", "error"}
    assert all(fields <= set(e) for e in report["entries"])


def test_a_rerun_chunk_keeps_the_files_it_wrote_since_the_batch_began(library, tmp_path):
    """What a chunk does when Dask reruns it after its worker died: only the files not yet written."""
    options = batch.TASKS["optimize"].options_from_kwargs({})
    jobs = [
        (str(library / f"{n}.json"), str(tmp_path / f"{n}.motion.json"), batch.file_sha256(library / f"{n}.json"))
        for n in ("fig3", "fig4")
    ]
    begun = time.time() - 1
    first = batch.process_files("optimize", jobs[:1], options, begun)
    stamp = (tmp_path / "fig3.motion.json").stat().st_mtime_ns
    again = batch.process_files("optimize", jobs, options, begun)
    assert (tmp_path / "fig3.motion.json").stat().st_mtime_ns == stamp  # kept
    assert again[0]["value"] == first[0]["value"] and again[0]["status"] == "ok"
    assert again[1]["status"] == "ok" and again[1]["worker"] is not None  # computed
    batch.process_files("optimize", jobs[:1], options, time.time() + 60)  # written before "since": recomputed
    assert (tmp_path / "fig3.motion.json").stat().st_mtime_ns != stamp


def test_ctrl_c_writes_the_report_so_far_and_the_next_run_finishes(cluster, library, tmp_path):
    out = tmp_path / "out"
    files = [library / f"{n}.json" for n in GOOD]

    def interrupt(entry, counts):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        batch.run(files, out_dir=out, client=cluster, chunk=1, progress=interrupt)
    report = json.loads((out / batch.REPORT_JSON).read_text())
    assert report["interrupted"] is True
    assert any(e["error"] == "affmotion: interrupted" for e in report["entries"])
    assert sum(e["status"] == "ok" for e in report["entries"]) >= 1
    again = batch.run(files, out_dir=out, client=cluster)
    assert again.exit_code == 0 and any(e.skipped for e in again.entries) and not again.interrupted


def test_chunks_give_every_file_its_own_entry(cluster, library, tmp_path):
    files = [library / f"{n}.json" for n in GOOD] + [library / "corrupt.json"]
    report = batch.run(files, out_dir=tmp_path, client=cluster, chunk=4)
    assert [e.status for e in report.entries] == ["ok"] * len(GOOD) + ["failed"]
    assert len({e.output for e in report.entries[:-1]}) == len(GOOD)
    with pytest.raises(affmotion.InputError, match="chunk of at least 1"):
        batch.run(files, out_dir=tmp_path, chunk=0)


def test_on_a_terminal_a_bar_then_the_failures(cluster, library, tmp_path, monkeypatch, capsys):
    from affmotion.cli import progress

    monkeypatch.setattr(progress, "_on_terminal", lambda stream: True)
    argv = [str(library / "fig3.json"), str(library / "corrupt.json"), "-o", str(tmp_path)]
    assert main(["batch", *argv, "--scheduler", cluster.scheduler.address]) == 1
    captured = capsys.readouterr()
    assert "batch:" in captured.err and "file" in captured.err  # tqdm's bar
    assert f"{library / 'corrupt.json'}: affmotion: error: " in captured.err
    assert "[1/2]" not in captured.out and captured.out.startswith("2 inputs: 1 ok, 0 unconverged, 1 failed")


def test_outputs_inside_the_input_glob_are_not_taken_for_inputs(cluster, tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    save_keyframes(Scene(examples.get("fig3").keyframes), lib / "fig3.json")
    for _ in range(2):  # the second run's glob also matches lib/out/fig3.motion.json and the reports
        report = batch.run([lib / "**" / "*"], out_dir=lib / "out", client=cluster)
        assert [Path(e.input).name for e in report.entries] == ["fig3.json"] and report.exit_code == 0
    assert report.entries[0].skipped
    assert sorted(Path(p).name for p in report.left_out) == sorted(
        ["fig3.motion.json", batch.REPORT_JSON, batch.REPORT_MARKDOWN]
    )


def test_an_input_named_like_an_output_in_the_output_folder_is_left_out_and_never_overwritten(
    cluster, tmp_path, capsys
):
    # `affmotion batch lib/walk.json out/walk.motion.json -o out`: walk.motion.json is the user's keyframe
    # file, and walk.json's output would be out/walk.motion.json. Before: dropped silently, then overwritten.
    lib, out = tmp_path / "lib", tmp_path / "out"
    lib.mkdir()
    out.mkdir()
    save_keyframes(Scene(examples.get("fig3").keyframes), lib / "walk.json")
    theirs = save_keyframes(Scene(examples.get("fig4").keyframes), out / "walk.motion.json").read_bytes()
    argv = ["batch", str(lib / "walk.json"), str(out / "walk.motion.json"), "-o", str(out), "-q"]
    argv += ["--scheduler", cluster.scheduler.address]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"left out 1 inputs in the output folder {out} named like its outputs" in err
    assert str(out / "walk.motion.json") in err
    report = json.loads((out / batch.REPORT_JSON).read_text())
    (entry,) = report["entries"]
    assert entry["input"] == str(lib / "walk.json") and entry["status"] == "failed"
    assert entry["error"].startswith(f"affmotion: error: refusing to overwrite {out / 'walk.motion.json'}: no batch")
    assert report["left_out"] == [str(out / "walk.motion.json")]
    assert (out / "walk.motion.json").read_bytes() == theirs
    (out / "walk.motion.json").rename(tmp_path / "moved.json")  # out of the way: the next run computes it
    assert main(argv[:2] + argv[3:]) == 0
    assert load_motion_with_info(out / "walk.motion.json")[1]["batch"]["input"] == str(lib / "walk.json")


def test_two_batches_into_one_folder_merge_their_reports(cluster, library, tmp_path):
    out = tmp_path / "out"
    batch.run([library / "fig3.json"], out_dir=out, client=cluster)
    batch.run([library / "fig4.json", library / "corrupt.json"], out_dir=out, client=cluster, knots_per_interval=2)
    report = json.loads((out / batch.REPORT_JSON).read_text())
    entries = _by_name(report)
    assert sorted(entries) == ["corrupt.json", "fig3.json", "fig4.json"]
    assert report["options"]["knots_per_interval"] == 2 and report["counts"]["ok"] == 2
    # the entry of the first batch says its options, which are not the report's
    assert entries["fig3.json"]["options"]["knots_per_interval"] is None and "options" not in entries["fig4.json"]
    assert "1 of an earlier batch with another task or options" in (out / batch.REPORT_MARKDOWN).read_text()
    # a rerun of the first batch finds its own entry and output, and keeps them
    again = batch.run([library / "fig3.json"], out_dir=out)
    assert again.entries[0].skipped and again.exit_code == 0
    assert sorted(_by_name(json.loads((out / batch.REPORT_JSON).read_text()))) == sorted(entries)


def test_a_reader_that_crashes_or_hangs_fails_alone(library, tmp_path, monkeypatch):
    # One worker, one chunk: before, the segfault killed the worker and the whole chunk (KilledWorker, the
    # good files after it never written), and the hang stalled the batch for ever.
    tests = str(Path(__file__).resolve().parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([PACKAGE_ROOT, tests, os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("AFFMOTION_SANDBOX_IMPORT", "sandbox_hooks")
    lib = tmp_path / "lib"
    lib.mkdir()
    names = ["a", "segfault", "b", "hang", "c"]
    for name in names:
        save_keyframes(Scene(examples.get("fig3").keyframes), lib / f"{name}.json")
    files = [lib / f"{name}.json" for name in names]
    start = time.perf_counter()
    report = batch.run(files, out_dir=tmp_path / "out", workers=1, chunk=len(files), timeout=10, retries=0)
    assert time.perf_counter() - start < 120
    status = {Path(e.input).stem: (e.status, e.error) for e in report.entries}
    for name in ("a", "b", "c"):
        assert status[name] == ("ok", None)
        load_motion_with_info(tmp_path / "out" / f"{name}.motion.json")
    assert status["segfault"] == (
        "failed",
        f"affmotion: computation failed: {lib / 'segfault.json'}: its process died of SIGSEGV while on it; "
        "the other inputs are not affected",
    )
    assert status["hang"] == (
        "failed",
        f"affmotion: computation failed: {lib / 'hang.json'}: took longer than 10 s (--timeout); stopped",
    )
    assert not (tmp_path / "out" / "segfault.motion.json").exists()
    assert not [p for p in (tmp_path / "out").iterdir() if ".tmp" in p.name]


def test_local_cluster_pins_its_workers_and_leaves_this_process_environment_alone(monkeypatch):
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    before = dict(os.environ)
    with batch.local_client(1) as client:
        (seen,) = client.run(lambda: {k: os.environ.get(k) for k in batch.WORKER_ENVIRONMENT}).values()
        (threads,) = client.nthreads().values()
        blas = client.submit(_blas_threads).result()
    assert seen == batch.WORKER_ENVIRONMENT and threads == 1
    assert blas and set(blas) == {1}  # every BLAS the worker loaded runs one thread
    assert dict(os.environ) == before


def _blas_threads():
    import scipy.linalg  # noqa: F401 (loads SciPy's BLAS too)
    from threadpoolctl import threadpool_info

    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_an_unreachable_scheduler_is_one_clear_error():
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(OSError, match=rf"cannot reach the Dask scheduler at {address}"):
        batch.connect(address, timeout=1)


def _marker_csv(path, seed, frames=150):
    """A 4-marker rigid cluster turning and moving at 100 Hz, 1 mm noise, a gap in one marker: marker CSV."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 100.0
    body = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.08, 0], [0, -0.05, 0.06]])
    turn = Rotation.from_rotvec(np.outer(np.sin(2 * t) + t, [0.2, 0.5, 1.0]))
    markers = np.einsum("tij,kj->tki", turn.as_matrix(), body)
    markers = markers + np.outer(t, [0.5, 0.1, 0.0])[:, None, :] + rng.normal(scale=1e-3, size=markers.shape)
    markers[40:60, 2] = np.nan
    labels = ("A", "B", "C", "D")
    lines = ["time," + ",".join(f"{label}_{axis}" for label in labels for axis in "xyz")]
    for i in range(frames):
        cells = ["" if np.isnan(x) else repr(float(x)) for x in markers[i].ravel()]
        lines.append(",".join([repr(float(t[i]))] + cells))
    Path(path).write_text("\n".join(lines) + "\n")


def test_fit_task_is_the_fit_command_on_every_file(cluster, tmp_path, capsys):
    """batch --task fit writes what affmotion fit writes (bit for bit, but the batch record); a bad file fails alone."""
    lib = tmp_path / "trials"
    lib.mkdir()
    _marker_csv(lib / "a.csv", 1)
    _marker_csv(lib / "b.csv", 2)
    (lib / "broken.csv").write_text("time,A_x,A_y\n0,1,2\n")
    out = tmp_path / "out"
    argv = ["batch", str(lib / "*.csv"), "-o", str(out), "--task", "fit", "--knots", "6", "--smoothing", "1e-3"]
    assert main([*argv, "--scheduler", cluster.scheduler.address, "-q"]) == 1
    report = _by_name(json.loads((out / "batch-report.json").read_text()))
    assert report["a.csv"]["status"] == report["b.csv"]["status"] == "ok"
    assert report["broken.csv"]["status"] == "failed" and report["broken.csv"]["error"]
    single = tmp_path / "a.json"
    assert main(["fit", str(lib / "a.csv"), "-o", str(single), "--knots", "6", "--smoothing", "1e-3", "-q"]) == 0
    ours, info = load_motion_with_info(out / "a.fit.json")
    theirs, their_info = load_motion_with_info(single)
    assert np.array_equal(ours.coefficients, theirs.coefficients) and np.array_equal(ours.knots, theirs.knots)
    assert info["batch"]["task"] == "fit" and info["fit"]["labels"] == their_info["fit"]["labels"]
    assert report["a.csv"]["value"] == pytest.approx(their_info["fit"]["value"], rel=1e-12)


def test_rigid_mode_of_optimize_in_a_batch_is_optimize_rigid(cluster, tmp_path):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    rotvecs = np.cumsum(0.5 * rng.normal(size=(5, 3)), axis=0)
    keys = Keyframes(linear=Rotation.from_rotvec(rotvecs).as_matrix(), translation=rng.normal(size=(5, 3)))
    save_keyframes(keys, tmp_path / "rigid.json")
    single = tmp_path / "single.json"
    assert main(["optimize", str(tmp_path / "rigid.json"), "-o", str(single), "--rigid", "--quiet"]) == 0
    address = ["--scheduler", cluster.scheduler.address]
    assert main(["batch", str(tmp_path / "rigid.json"), "-o", str(tmp_path / "out"), "--rigid", "-q", *address]) == 0
    motion, info = load_motion_with_info(tmp_path / "out" / "rigid.motion.json")
    reference, reference_info = load_motion_with_info(single)
    np.testing.assert_array_equal(motion.coefficients, reference.coefficients)  # the same code, bit for bit
    assert info["rigid_motion"] == reference_info["rigid_motion"] and info["batch"]["options"]["rigid"] is True


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2, reason="needs 2 cores")
def test_local_workers_run_on_a_core_each(cluster):
    cores = sorted(os.sched_getaffinity(0))
    placed = cluster.run(lambda: sorted(os.sched_getaffinity(0)))
    assert sorted(placed.values()) == [[cores[0]], [cores[1]]]


def test_pinning_is_off_when_asked_or_when_workers_outnumber_the_cores(monkeypatch):
    if not hasattr(os, "sched_getaffinity"):
        assert not batch.cluster._pin_workers(1)
        return
    assert batch.cluster._pin_workers(1) and not batch.cluster._pin_workers(len(os.sched_getaffinity(0)) + 1)
    monkeypatch.setenv("AFFMOTION_BATCH_PIN", "0")
    assert not batch.cluster._pin_workers(1)
