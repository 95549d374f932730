"""Helpers of the editor tests: start `affmotion edit` as a subprocess on a free port."""

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import affmotion
from benchmark_modules import load


def start_editor(folder, *arguments, stdin=None):
    """`affmotion edit ...` in ``folder`` on a free port: (root URL, token, process); the caller stops it.

    ``stdin``: bytes for the editor's standard input (``affmotion edit -``).
    """
    package = str(Path(affmotion.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([package, os.environ.get("PYTHONPATH", "")])}
    process = subprocess.Popen(
        [sys.executable, "-m", "affmotion", "edit", *arguments, "--no-browser", "--port", "0"],
        stdin=subprocess.DEVNULL if stdin is None else subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=folder,
        env=env,
        # A suite started in the background (`cmd &`, nohup) ignores SIGINT, and a child inherits that: the
        # editor would then never see the Ctrl-C the tests send it.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    if stdin is not None:
        process.stdin.write(stdin.decode())
        process.stdin.close()
    line = process.stdout.readline()
    found = re.search(r"(http://127\.0\.0\.1:\d+/)([\w-]+)/", line)
    if not found:
        process.kill()
        raise AssertionError(f"affmotion edit did not start: {line!r} {process.communicate(timeout=20)[1]}")
    return found.group(1), found.group(2), process


def long_keyframes(count, dim=2, seed=3):
    """``count`` keyframes of a random walk, one time unit apart: the editing benchmark's (``bench_edit.py``)."""
    return load("bench_edit").long_keyframes(count, dim, seed)
