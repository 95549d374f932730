"""What a worker does: a task on one input (:func:`process_one`), or on each input of a chunk (:func:`process_files`)."""

from __future__ import annotations

import contextlib
import math
import os
import resource
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..io import write_atomic
from ..tasks import error_line
from .resume import file_sha256, kept_entry, kept_info
from .sandbox import sandbox_for_thread
from .task import task_named

__all__ = ["process_files", "process_one"]


def _peak_mib() -> float:
    """This process's peak resident set size so far, in MiB (ru_maxrss: KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1 << 20) if sys.platform == "darwin" else peak / 1024


def process_one(task: str, path: str, output: str, options: Any) -> dict[str, Any]:
    """Run one task on one input and write its output atomically: what a worker does for each file.

    Every error of the input is caught and returned as the line the
    single-file command prints; BLAS is held to one thread.

    Parameters
    ----------
    task : str
        A name in ``TASKS``.
    path, output : str
        The input file and the output file to write.
    options : OptimizeOptions or FitOptions
        The task's options (:meth:`Task.options_from_kwargs`).

    Returns
    -------
    dict
        The fields of a :class:`BatchEntry` but ``input`` and ``skipped``.
    """
    from threadpoolctl import threadpool_limits

    start, cpu = time.perf_counter(), time.thread_time()
    entry: dict[str, Any] = {"output": None, "error": None, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        spec = task_named(task)
        with threadpool_limits(limits=1):
            sha = file_sha256(path)
            text, summary, warnings = spec.run_one(path, options, spec.record(path, sha, options))
            Path(output).parent.mkdir(parents=True, exist_ok=True)
            write_atomic(output, text, inputs=[path])
        entry.update(summary, output=str(output), status="ok" if summary["converged"] else "unconverged")
        if warnings:
            entry["error"] = " | ".join(f"affmotion: warning: {line}" for line in warnings)
    except Exception as error:  # the input's failure, never the batch's
        entry.update(status="failed", error=error_line(error)[1])
    entry["seconds"] = time.perf_counter() - start
    entry["cpu_seconds"] = time.thread_time() - cpu
    entry["peak_mib"] = _peak_mib()
    return entry


def process_files(
    task: str,
    jobs: Sequence[tuple[str, str, str]],
    options: Any,
    since: float = math.inf,
    timeout: float | None = None,
) -> list[dict[str, Any]]:
    """:func:`process_one` for each ``(input, output, sha256)`` of a chunk, each in this thread's sandbox: one Dask task.

    Each input runs in a process apart (:class:`affmotion.batch.sandbox.Sandbox`):
    one that crashes it, or runs past ``timeout`` seconds (None: no limit),
    fails alone, with the reason, and the next input gets a new process. An
    output already written since ``since`` (a time stamp, the batch's start)
    from the same bytes and options is kept, not recomputed: a chunk rerun
    after its worker died redoes only the files it had not finished.
    """
    spec = task_named(task)
    sandbox = sandbox_for_thread()
    results = []
    for path, output, sha in jobs:
        target = Path(output)
        info = None
        with contextlib.suppress(OSError):
            if target.stat().st_mtime >= since:
                info = kept_info(target, spec, sha, options)
        if info is not None:
            entry = asdict(kept_entry(Path(path), target, info, sha, {}))
            results.append({k: v for k, v in entry.items() if k not in ("input", "skipped", "input_sha256")})
        else:
            results.append(sandbox.run(task, path, output, options, timeout=timeout))
    return results
