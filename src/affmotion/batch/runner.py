"""A batch run from start to report: :func:`run` plans it, sends the work to Dask in chunks and gathers the entries."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..tasks import error_line
from .cluster import client_for, distributed_module
from .paths import expand_inputs, made_by_batch, output_paths
from .report import BatchEntry, BatchReport
from .resume import ResumePlan, plan_resume
from .task import Task, task_named
from .work import process_files

__all__ = ["DEFAULT_TIMEOUT", "chunk_size", "run"]

# Seconds a file may take by default (--timeout): far above any file's need (the largest fits, 10^5 frames,
# take under a minute), so that only a stalled reader reaches it.
DEFAULT_TIMEOUT = 1800.0

ProgressCallback = Callable[[BatchEntry, dict[str, int]], None]


def run(
    paths: Iterable[str | os.PathLike],
    task: str = "optimize",
    out_dir: str | os.PathLike = ".",
    client: Any = None,
    *,
    workers: int | None = None,
    retries: int = 2,
    force: bool = False,
    chunk: int | None = None,
    progress: ProgressCallback | None = None,
    timeout: float | None = DEFAULT_TIMEOUT,
    **options: Any,
) -> BatchReport:
    """Run a task over many files on a Dask cluster; write the outputs and the report into ``out_dir``.

    Parameters
    ----------
    paths : iterable of path-like
        Files and globs (``"library/**/*.json"``).
    task : {"optimize", "fit"}, default "optimize"
    out_dir : path-like, default "."
        Made if missing. Outputs mirror the inputs' folders below their common folder.
    client : distributed.Client, optional
        Of an existing cluster (its workers must see the same files). Default:
        a new LocalCluster of ``workers`` processes, started only when some
        input needs work and closed at the end.
    workers : int, optional
        For the local cluster; default the number of cores.
    retries : int, default 2
        Dask's ``retries=`` of every task, and (local cluster) how many times a
        task whose worker died is rerun elsewhere.
    force : bool, default False
        Recompute inputs whose output is already complete and matching.
    chunk : int, optional
        Files per Dask task; default :func:`chunk_size` (about 8 tasks per
        worker thread, at most 16 files each), which spreads Dask's cost of a
        task (milliseconds) over files that take milliseconds themselves.
    progress : callable, optional
        Called as ``progress(entry, counts)`` after each input finishes, with
        ``counts`` of ``done``, ``failed``, ``running`` and ``total``.
    timeout : float or None, default ``DEFAULT_TIMEOUT`` (1800 s)
        Seconds one input may take (None: no limit). Each input runs in a
        process apart from its worker (:mod:`affmotion.batch.sandbox`): one
        that runs longer is stopped, and one whose process dies (a reader's
        segmentation fault) fails alone; both are ``"failed"`` with the reason,
        and the worker goes on with its next file.
    **options
        The task's options, named as ``affmotion optimize``'s with dashes as
        underscores: ``rigidity="r"``, ``knots_per_interval=2``,
        ``energy=[0.1, 1]``, ``max_iter=100``, ``target_ratio=1.01``, …
        (the fields of :class:`affmotion.tasks.OptimizeOptions` or
        :class:`affmotion.tasks.FitOptions`).

    Returns
    -------
    BatchReport
        This run's entries. Also written as ``batch-report.json`` and
        ``batch-report.md`` into ``out_dir``, merged with the report an
        earlier batch into ``out_dir`` left there (its entries of other
        inputs are kept). Inputs inside ``out_dir`` are not run: the report
        lists them as ``left_out``.

    Raises
    ------
    InputError
        For an unknown task or option, a glob matching nothing, two inputs with one output, every input
        named like an output in ``out_dir``, a ``timeout`` that is not a positive number.
    ImportError
        Without dask.distributed (only when there is work to do and no ``client``).

    Examples
    --------
    An input that cannot be read fails alone, before any cluster starts:

    >>> import tempfile
    >>> from affmotion.batch import run
    >>> report = run(["no-such-keys.json"], out_dir=tempfile.mkdtemp(), knots_per_interval=2)
    >>> report.entries[0].status, report.exit_code, report.options["knots_per_interval"]
    ('failed', 1, 2)
    >>> print(report.entries[0].error)
    affmotion: error: [Errno 2] No such file or directory: 'no-such-keys.json'
    """
    start, start_wall = time.perf_counter(), time.time()
    spec = task_named(task)
    if chunk is not None and chunk < 1:
        raise InputError(f"batch: expected a chunk of at least 1 file, got {chunk}")
    spec.check_available()
    opts = spec.options_from_kwargs(options)
    if workers is not None and workers < 1:
        raise InputError(f"batch: expected at least 1 worker, got {workers}")
    if timeout is not None and not (isinstance(timeout, (int, float)) and 0 < timeout < float("inf")):
        raise InputError(f"--timeout: expected a positive number of seconds, got {timeout!r}")
    out = Path(out_dir)
    given = expand_inputs(paths)
    inputs = [p for p in given if not made_by_batch(p, out)]
    left_out = tuple(str(p) for p in given if made_by_batch(p, out))
    if not inputs:
        raise InputError(f"batch: every input is named like an output or report of a batch in {out}")
    out.mkdir(parents=True, exist_ok=True)
    outputs = output_paths(inputs, out, spec)
    plan = plan_resume(inputs, outputs, spec, opts, out, force)
    interrupted = False
    try:
        if plan.todo:
            with client_for(client, workers, retries) as c:
                work = _Work(spec, opts, inputs, outputs, plan, start_wall, timeout)
                _compute(c, work, retries, progress, chunk)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        done = tuple(
            e if e is not None else BatchEntry(str(inputs[i]), "failed", error="affmotion: interrupted")
            for i, e in enumerate(plan.entries)
        )
        seconds = time.perf_counter() - start
        report = BatchReport(spec.name, opts.to_dict(), str(out), done, seconds, interrupted, left_out)
        report.write()
    return report


def chunk_size(files: int, threads: int) -> int:
    """Files per Dask task: enough to amortise a task's cost (milliseconds), few enough to balance the workers.

    About 8 tasks per worker thread, 1 to 16 files each.

    Examples
    --------
    >>> from affmotion.batch import chunk_size
    >>> chunk_size(200, 1), chunk_size(200, 2), chunk_size(20, 2), chunk_size(100_000, 64)
    (16, 12, 1, 16)
    """
    return int(min(max(files // (8 * max(threads, 1)), 1), 16))


@dataclass(frozen=True)
class _Work:
    """The inputs of a run still to compute (``plan.todo``), and where their entries go (``plan.entries``)."""

    spec: Task
    options: Any
    inputs: Sequence[Path]
    outputs: Sequence[Path]
    plan: ResumePlan
    since: float  # the batch's start: a chunk rerun after its worker died keeps the outputs written after it
    timeout: float | None  # seconds per input

    def jobs(self, part: Sequence[int]) -> list[tuple[str, str, str | None]]:
        """``(input, output, sha256)`` of each input of a chunk: the arguments of :func:`process_files`."""
        return [(str(self.inputs[i]), str(self.outputs[i]), self.plan.hashes[i]) for i in part]

    def entries(self, part: Sequence[int], results: Sequence[dict[str, Any]]) -> list[BatchEntry]:
        """The entries of a chunk from the results :func:`process_files` returned."""
        return [
            BatchEntry(input=str(self.inputs[i]), skipped=False, input_sha256=self.plan.hashes[i], **result)
            for i, result in zip(part, results)
        ]

    def failed(self, part: Sequence[int], line: str) -> list[BatchEntry]:
        """The entries of a chunk that could not run: each input failed with ``line``."""
        return [BatchEntry(str(self.inputs[i]), "failed", error=line, input_sha256=self.plan.hashes[i]) for i in part]


def _compute(client: Any, work: _Work, retries: int, progress: ProgressCallback | None, chunk: int | None) -> None:
    """Submit every input of ``work.plan.todo`` in chunks and fill ``work.plan.entries`` as the results come."""
    distributed = distributed_module()
    todo = work.plan.todo
    threads = max(sum(client.nthreads().values()), 1)
    size = chunk or chunk_size(len(todo), threads)
    chunks = [todo[k : k + size] for k in range(0, len(todo), size)]
    futures = client.map(
        process_files,
        [work.spec.name] * len(chunks),
        [work.jobs(part) for part in chunks],
        [work.options] * len(chunks),
        [work.since] * len(chunks),
        [work.timeout] * len(chunks),
        retries=retries,
        pure=False,
    )
    index = {future.key: part for future, part in zip(futures, chunks)}
    counts = {"done": 0, "failed": 0, "running": min(len(todo), threads), "total": len(todo)}
    try:
        for future in distributed.as_completed(futures):
            part = index[future.key]
            try:
                done = work.entries(part, future.result())
            except Exception as error:  # the worker died too often (KilledWorker), or the task could not run
                done = work.failed(part, error_line(error)[1])
            for i, entry in zip(part, done):
                work.plan.entries[i] = entry
                counts["done" if entry.status != "failed" else "failed"] += 1
                counts["running"] = min(len(todo) - counts["done"] - counts["failed"], threads)
                if progress is not None:
                    progress(entry, dict(counts))
            future.release()
    except BaseException:
        client.cancel(futures)
        raise
