"""Batch runs: one task (optimise, fit) over a whole library of files, on this machine or a Dask cluster.

:func:`run` expands files and globs, skips every input whose output is
complete and was made from the same bytes with the same options, sends the
rest to a ``dask.distributed`` cluster (a :class:`distributed.LocalCluster` of
worker processes with one thread each, BLAS pinned to one thread, unless a
``client`` of an existing cluster is given) and returns a :class:`BatchReport`,
which it also writes as ``batch-report.json`` and ``batch-report.md`` into the
output folder. ``affmotion batch`` is the same on the command line.

Outputs
-------
An input ``DIR/sub/keys.json`` becomes ``OUT/sub/keys.motion.json`` (the
folders below the inputs' common folder are kept). Each output is written
atomically (a temporary file beside it, then a rename), and its ``info``
holds a ``batch`` record: the task, the input's path, the SHA-256 of its bytes
and the task's options. A later run with the same task and options skips the
inputs whose output has that record (resumable after a crash or Ctrl-C);
``force=True`` recomputes.

Failures
--------
A bad input never stops the batch: its entry gets status ``"failed"`` and the
one line ``affmotion optimize`` would print for it (``affmotion: error: …``).
An input on which Newton's method did not converge in its budget gets status
``"unconverged"``: its motion is written (it meets the keyframes; its file says
``converged: false``) and the error column holds the command's warning line.
Both make the command exit with 1. A worker process that dies (killed, out of
memory) costs a rerun of its tasks on another worker, not a result: the Dask
scheduler reschedules them by itself, up to ``retries`` + 1 attempts for a
local cluster (Dask's ``distributed.scheduler.allowed-failures``; an existing
cluster keeps its own setting), and an exception escaping a task (not one of
the input's: those are caught and reported) is retried by Dask's own
``retries=`` of ``Client.submit``.

Files go to Dask in chunks (:func:`chunk_size`: about 8 tasks per worker
thread, at most 16 files each), so that Dask's cost of a task, a few
milliseconds, is spread over files that take milliseconds themselves; a chunk
rerun after its worker died redoes only the files it had not written.

Tasks
-----
``TASKS`` maps a name to a :class:`Task`. ``optimize`` takes exactly the
method options of ``affmotion optimize`` (parsed by the same code,
:func:`affmotion.cli._add_method_options`); ``fit`` takes those of ``affmotion
fit`` (:func:`affmotion.cli._add_fit_options`) and runs the same code
(:func:`affmotion.cli._fit`) on marker (.c3d, .csv) and BVH files.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import glob
import hashlib
import json
import logging
import math
import os
import resource
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

from . import cli
from ._version import __version__
from .errors import InputError
from .io import load_motion_with_info, load_scene, motion_to_json, write_atomic

__all__ = [
    "TASKS",
    "BatchEntry",
    "BatchReport",
    "Progress",
    "Task",
    "chunk_size",
    "connect",
    "expand_inputs",
    "file_sha256",
    "local_client",
    "process_files",
    "process_one",
    "run",
]

REPORT_FORMAT = "affmotion-batch-report"
REPORT_VERSION = 1
REPORT_JSON = "batch-report.json"
REPORT_MARKDOWN = "batch-report.md"
STATUSES = ("ok", "unconverged", "failed")
INSTALL_HINT = "pip install 'affmotion[batch]'"
# Environment of local worker processes, set before they start (Dask's distributed.nanny.pre-spawn-environ):
# one BLAS / OpenMP / numba thread each (a worker is one core), and glibc's heap trimmed only above 32 MiB.
# Dask's own 64 KiB trim threshold returns memory to the system after every task, and a task thread (not the
# main thread: its own malloc arena) then faults its pages in again: measured 290 page faults and +10 % time
# per paper-size file.
WORKER_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "MALLOC_TRIM_THRESHOLD_": str(32 << 20),
}


# --- the report -------------------------------------------------------------------------


@dataclass(frozen=True)
class BatchEntry:
    """What became of one input.

    Attributes
    ----------
    input : str
        The input file, as given (or as its glob expanded).
    status : {"ok", "unconverged", "failed"}
        ``"unconverged"``: the output is written but a Newton stage used up its budget.
    output : str or None
        The output file (None when it failed).
    skipped : bool
        True when the result of an earlier run was kept instead of recomputed:
        a complete output from the same input bytes and options, or the
        input's own error (``affmotion: error: …``) on the same bytes, options
        and affmotion version, from the earlier ``batch-report.json``.
    seconds : float or None
        Wall time of the task on its worker.
    cpu_seconds : float or None
        CPU time of the task's thread: below ``seconds`` when the worker had
        to wait for a core (a loaded machine) or for the disk.
    value, ratio : float or None
        The final objective value and value / lower bound (None for a zero bound).
    converged : bool or None
        Whether every Newton stage converged.
    error : str or None
        The line the single-file command prints: its error, or its warnings
        (joined by `` | ``) for ``"unconverged"``.
    worker : str or None
        ``host:pid`` of the worker process that ran it.
    peak_mib : float or None
        The peak resident memory of that worker process so far (MiB), read after the task.
    input_sha256 : str or None
        The SHA-256 of the input's bytes (None when it could not be read).
    """

    input: str
    status: str
    output: str | None = None
    skipped: bool = False
    seconds: float | None = None
    cpu_seconds: float | None = None
    value: float | None = None
    ratio: float | None = None
    converged: bool | None = None
    error: str | None = None
    worker: str | None = None
    peak_mib: float | None = None
    input_sha256: str | None = None


@dataclass(frozen=True)
class BatchReport:
    """The outcome of a batch run, one :class:`BatchEntry` per input in the order given.

    Attributes
    ----------
    task : str
    options : dict
        The task's options, as recorded in every output's ``info["batch"]``.
    out_dir : str
    entries : tuple of BatchEntry
    seconds : float
        Wall time of the whole run (cluster start-up included).
    interrupted : bool
        True when the run was interrupted (Ctrl-C): the inputs not finished
        are ``"failed"`` with the error ``affmotion: interrupted`` and are
        computed by the next run.
    """

    task: str
    options: dict[str, Any]
    out_dir: str
    entries: tuple[BatchEntry, ...]
    seconds: float = 0.0
    interrupted: bool = field(default=False)

    def counts(self) -> dict[str, int]:
        """How many inputs ended in each status, and how many were ``skipped``."""
        counts = {status: sum(e.status == status for e in self.entries) for status in STATUSES}
        counts["skipped"] = sum(e.skipped for e in self.entries)
        return counts

    @property
    def ok(self) -> bool:
        """Whether every input has a converged output."""
        return not self.interrupted and all(e.status == "ok" for e in self.entries)

    @property
    def exit_code(self) -> int:
        """0 when every input is ``ok``, else 1 (what ``affmotion batch`` returns)."""
        return 0 if self.ok else 1

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``batch-report.json``."""
        return {
            "format": REPORT_FORMAT,
            "version": REPORT_VERSION,
            "affmotion": __version__,
            "task": self.task,
            "options": self.options,
            "out_dir": self.out_dir,
            "seconds": self.seconds,
            "interrupted": self.interrupted,
            "counts": self.counts(),
            "entries": [asdict(e) for e in self.entries],
        }

    def to_markdown(self) -> str:
        """The table of ``batch-report.md``: input, status, value, ratio, converged, seconds, error.

        Examples
        --------
        >>> from affmotion.batch import BatchEntry, BatchReport
        >>> entry = BatchEntry("a.json", "failed", error="affmotion: error: a.json: empty")
        >>> print(BatchReport("optimize", {}, "out", (entry,)).to_markdown())
        # affmotion batch: optimize
        <BLANKLINE>
        1 inputs: 0 ok, 0 unconverged, 1 failed (0 kept from an earlier run)
        <BLANKLINE>
        | input | status | value | ratio | converged | seconds | error |
        |---|---|---|---|---|---|---|
        | a.json | failed |  |  |  |  | affmotion: error: a.json: empty |
        """
        c = self.counts()
        lines = [
            f"# affmotion batch: {self.task}",
            "",
            f"{len(self.entries)} inputs: {c['ok']} ok, {c['unconverged']} unconverged, {c['failed']} failed "
            f"({c['skipped']} kept from an earlier run)" + (" — interrupted" if self.interrupted else ""),
            "",
            "| input | status | value | ratio | converged | seconds | error |",
            "|---|---|---|---|---|---|---|",
        ]
        for e in self.entries:
            status = f"{e.status} (kept)" if e.skipped else e.status
            cells = [
                e.input,
                status,
                _number(e.value, ".10g"),
                _number(e.ratio, ".4f"),
                "" if e.converged is None else ("yes" if e.converged else "no"),
                _number(e.seconds, ".3f"),
                e.error or "",
            ]
            lines.append("| " + " | ".join(cell.replace("|", "\\|").replace("\n", " ") for cell in cells) + " |")
        return "\n".join(lines) + "\n"

    def write(self, folder: str | os.PathLike | None = None) -> tuple[Path, Path]:
        """Write ``batch-report.json`` and ``batch-report.md`` atomically into ``folder`` (default ``out_dir``)."""
        where = Path(self.out_dir if folder is None else folder)
        data = json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"
        return write_atomic(where / REPORT_JSON, data), write_atomic(where / REPORT_MARKDOWN, self.to_markdown())


def _number(value: float | None, spec: str) -> str:
    return "" if value is None else format(value, spec)


# --- tasks ------------------------------------------------------------------------------


class _OptionParser(argparse.ArgumentParser):
    """A parser of task options that raises InputError instead of exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"batch: {message}")


class Task:
    """One kind of batch task: its options, its output's name, and the work on one file.

    A task's options are those of its single-file command; :meth:`add_options`
    puts them on a parser and :meth:`options_from_args` takes them back as a
    JSON dict (what the outputs record). :meth:`run_one` runs on a worker.
    """

    name = ""
    suffix = ".json"  # of the outputs: ``keys.json`` -> ``keys{suffix}``

    def check_available(self) -> None:
        """Raise InputError when this installation cannot run the task."""

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        """Add the task's options to ``parser``."""

    def option_names(self) -> list[str]:
        """The ``dest`` of every option :meth:`add_options` adds."""
        parser = _OptionParser(add_help=False)
        self.add_options(parser)
        return [a.dest for a in parser._actions]

    def options_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        """The task's options from parsed command-line arguments, as outputs record them.

        A repeated list option is recorded as one list (``--energy 0.1
        --energy 1`` as ``--energy 0.1,1``: the same weights raised in turn),
        so that both spellings skip each other's outputs.
        """
        options = {name: getattr(args, name) for name in self.option_names() if hasattr(args, name)}
        for name, value in options.items():
            if isinstance(value, list) and all(isinstance(group, list) for group in value):
                options[name] = [[item for group in value for item in group]]
        return options

    def options_from_kwargs(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """The task's options from keyword arguments named like the options' ``dest`` (``max_iter=20``).

        They are turned into command-line words and parsed by the same parser,
        so that they are checked exactly as on the command line.
        """
        parser = _OptionParser(prog=f"affmotion batch --task {self.name}", add_help=False)
        self.add_options(parser)
        actions = {a.dest: a for a in parser._actions if a.option_strings}
        argv: list[str] = []
        for name, value in options.items():
            if name not in actions:
                close = difflib.get_close_matches(name, list(actions), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise InputError(f"unknown option {name!r} of the {self.name} task{hint}; it has {', '.join(actions)}")
            action, flag = actions[name], actions[name].option_strings[-1]
            if value is None:
                continue
            if isinstance(action, argparse._StoreTrueAction):
                argv += [flag] if value else []
            elif isinstance(action, argparse._AppendAction):  # energy=[0.1, 1] or [[0.1], [1]]: --energy 0.1,1
                groups = value if isinstance(value, (list, tuple)) else [value]
                words = [w for g in groups for w in (g if isinstance(g, (list, tuple)) else [g])]
                argv += [flag, ",".join(str(w) for w in words)]
            else:
                argv += [flag, str(value)]
        return self.options_from_args(parser.parse_args(argv))

    def run_one(
        self, path: str, options: dict[str, Any], record: dict[str, Any]
    ) -> tuple[str, dict[str, Any], list[str]]:
        """Do the work on one input: the output's text (``record`` in its ``info["batch"]``), a summary, warnings.

        The summary has ``value``, ``ratio`` and ``converged``; the caller
        writes the text (atomically).
        """
        raise NotImplementedError


class _OptimizeTask(Task):
    """``affmotion optimize`` on every file: the same options (``--rigid`` too), the same code, the same motion files.

    The files' ``info`` has a ``batch`` record besides.
    """

    name = "optimize"
    suffix = ".motion.json"

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        cli._add_method_options(parser)
        cli._add_rigid_option(parser)
        cli._add_reading_options(parser, default=False)

    def run_one(
        self, path: str, options: dict[str, Any], record: dict[str, Any]
    ) -> tuple[str, dict[str, Any], list[str]]:
        args = argparse.Namespace(**options)
        scene = load_scene(path, allow_unknown_fields=bool(options.get("allow_unknown_fields")))
        result, info = cli._optimize(args, scene, cli._method_options(args, scene))
        info["batch"] = record
        text = motion_to_json(result.motion, info, keyframe_times=result.times)
        summary = {"value": result.value, "ratio": info["ratio"], "converged": result.converged}
        return text, summary, cli._convergence_warnings(result, args.max_iter)


class _FitTask(Task):
    """``affmotion fit`` on every file (markers in .c3d or .csv, poses in .bvh): the same options, the same code.

    The files' ``info`` has a ``batch`` record besides.
    """

    name = "fit"
    suffix = ".fit.json"

    def add_options(self, parser: argparse.ArgumentParser) -> None:
        cli._add_fit_options(parser)

    def options_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        options = super().options_from_args(args)
        # Checked here, before any work, so that a bad value is a usage error and not a failure of every file.
        cli._fit_smoothing(options["smoothing"])
        if options["knots"] != "auto":
            cli._fit_knots(options["knots"])
        return options

    def run_one(
        self, path: str, options: dict[str, Any], record: dict[str, Any]
    ) -> tuple[str, dict[str, Any], list[str]]:
        result, motion, info, _ = cli._fit(argparse.Namespace(**options), path)
        info["batch"] = record
        text = motion_to_json(motion, info)
        ratio = result.value / result.lower_bound if result.lower_bound > 0 else None
        summary = {"value": result.value, "ratio": ratio, "converged": result.converged}
        return text, summary, [] if result.converged else [f"the fit did not converge: {result.message}"]


TASKS: dict[str, Task] = {task.name: task for task in (_OptimizeTask(), _FitTask())}


def _task(name: str) -> Task:
    if name not in TASKS:
        raise InputError(f"unknown batch task {name!r}; the tasks are {', '.join(TASKS)}")
    return TASKS[name]


def add_task_options(parser: argparse.ArgumentParser) -> None:
    """Every task's options on one parser (for ``affmotion batch``); an option two tasks share is added once."""
    for task in TASKS.values():
        scratch = _OptionParser(add_help=False)
        task.add_options(scratch)
        if len(scratch._actions) == 0:
            continue
        group = parser.add_argument_group(f"--task {task.name} (the options of affmotion {task.name})")
        for action in scratch._actions:
            if any(s in parser._option_string_actions for s in action.option_strings):
                continue  # the same option of an earlier task
            group._add_action(action)


# --- on a worker ------------------------------------------------------------------------


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _peak_mib() -> float:
    """This process's peak resident set size so far, in MiB (ru_maxrss: KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1 << 20) if sys.platform == "darwin" else peak / 1024


def process_one(task: str, path: str, output: str, options: dict[str, Any]) -> dict[str, Any]:
    """Run one task on one input and write its output atomically: what a worker does for each file.

    Every error of the input is caught and returned as the line the
    single-file command prints; BLAS is held to one thread.

    Parameters
    ----------
    task : str
        A name in ``TASKS``.
    path, output : str
        The input file and the output file to write.
    options : dict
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
        spec = _task(task)
        with threadpool_limits(limits=1):
            sha = file_sha256(path)
            text, summary, warnings = spec.run_one(path, options, _record(spec, path, sha, options))
            Path(output).parent.mkdir(parents=True, exist_ok=True)
            write_atomic(output, text, inputs=[path])
        entry.update(summary, output=str(output), status="ok" if summary["converged"] else "unconverged")
        if warnings:
            entry["error"] = " | ".join(f"affmotion: warning: {line}" for line in warnings)
    except Exception as error:  # the input's failure, never the batch's
        entry.update(status="failed", error=cli._error_line(error)[1])
    entry["seconds"] = time.perf_counter() - start
    entry["cpu_seconds"] = time.thread_time() - cpu
    entry["peak_mib"] = _peak_mib()
    return entry


def _record(task: Task, path: str, sha: str, options: dict[str, Any]) -> dict[str, Any]:
    """What an output's ``info["batch"]`` says of how it was made."""
    return {"task": task.name, "input": str(path), "input_sha256": sha, "options": options}


# --- on the client ----------------------------------------------------------------------


def expand_inputs(patterns: Iterable[str | os.PathLike]) -> list[Path]:
    """The input files: paths as given, globs expanded (``**`` spans folders), each file once, in order.

    Raises
    ------
    InputError
        For a glob that matches no file, a folder given as input, or no input at all.

    Examples
    --------
    >>> expand_inputs([])
    Traceback (most recent call last):
    ...
    affmotion.errors.InputError: batch: no input files given
    """
    found: list[Path] = []
    seen: set[Path] = set()
    for pattern in patterns:
        text = os.fspath(pattern)
        if glob.has_magic(text):
            matches = [Path(m) for m in sorted(glob.glob(text, recursive=True)) if Path(m).is_file()]
            if not matches:
                raise InputError(f"batch: no file matches {text!r}")
        elif Path(text).is_dir():
            raise InputError(f"batch: {text} is a folder; give its files or a glob such as '{Path(text) / '*.json'}'")
        else:
            matches = [Path(text)]  # a missing file is that input's failure, not the batch's
        for match in matches:
            key = match.resolve()
            if key not in seen:
                seen.add(key)
                found.append(match)
    if not found:
        raise InputError("batch: no input files given")
    return found


def _made_by_batch(path: Path, out: Path) -> bool:
    """Whether ``path`` is a batch's output or report in ``out`` (a glob over the inputs that spans ``out``)."""
    names = (REPORT_JSON, REPORT_MARKDOWN)
    if not (path.name in names or any(path.name.endswith(task.suffix) for task in TASKS.values())):
        return False
    return path.resolve().parent == out.resolve() or out.resolve() in path.resolve().parents


def output_paths(inputs: Sequence[Path], out_dir: Path, task: Task) -> list[Path]:
    """Where each input's output goes: ``out_dir`` / (folders below the inputs' common folder) / stem + suffix.

    Raises
    ------
    InputError
        When two inputs would write the same output (``keys.json`` and ``keys.npz`` side by side).
    """
    folders = [p.resolve().parent for p in inputs]
    base = Path(os.path.commonpath(folders))
    outputs, owner = [], {}
    for given, folder in zip(inputs, folders):
        out = out_dir / folder.relative_to(base) / (given.name.rsplit(".", 1)[0] + task.suffix)
        if out in owner:
            raise InputError(f"batch: {owner[out]} and {given} would both write {out}; rename one of them")
        owner[out] = given
        outputs.append(out)
    return outputs


def _kept(output: Path, task: Task, sha: str, options: dict[str, Any]) -> dict[str, Any] | None:
    """The ``info`` of a complete output made from these bytes with these options, else None."""
    if not output.is_file():
        return None
    try:
        _, info = load_motion_with_info(output)
    except (InputError, OSError, ValueError):
        return None
    record = info.get("batch")
    if not isinstance(record, dict):
        return None
    want = _record(task, "", sha, options)
    same = all(record.get(k) == want[k] for k in ("task", "input_sha256", "options"))
    return info if same else None


def _earlier_entries(out: Path, task: Task, options: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    """The entries of the earlier report in ``out`` (same task, options, version), by (resolved input, SHA-256).

    A failed input is kept only for an error of the input itself
    (``affmotion: error: …``, exit code 2 of the single-file command), which
    the same bytes would raise again; a computation that failed, or a worker
    lost too often, is tried again.
    """
    try:
        data = json.loads((out / REPORT_JSON).read_text(encoding="utf-8"))
        if (data.get("format"), data.get("affmotion"), data.get("task"), data.get("options")) != (
            REPORT_FORMAT,
            __version__,
            task.name,
            options,
        ):
            return {}
        return {
            (str(Path(entry["input"]).resolve()), entry["input_sha256"]): entry
            for entry in data["entries"]
            if isinstance(entry, dict) and entry.get("input_sha256")
        }
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return {}  # no report, or not one of ours: nothing is kept


_INPUT_ERROR = "affmotion: error: "


def _kept_entry(given: Path, output: Path, info: dict[str, Any], sha: str, before: dict[str, Any]) -> BatchEntry:
    """The entry of an output kept from an earlier run: its numbers from its ``info``, time and warning from the report."""
    converged = bool(info.get("converged", False))
    warning = before.get("error") if isinstance(before.get("error"), str) else None
    return BatchEntry(
        input=str(given),
        status="ok" if converged else "unconverged",
        output=str(output),
        skipped=True,
        seconds=before.get("seconds") if isinstance(before.get("seconds"), float) else None,
        value=info.get("value"),
        ratio=info.get("ratio"),
        converged=converged,
        error=None if converged else (warning or "affmotion: warning: a Newton stage did not converge"),
        input_sha256=sha,
    )


@contextlib.contextmanager
def local_client(workers: int | None = None, *, retries: int = 2) -> Iterator[Any]:
    """A ``distributed.Client`` of a new :class:`distributed.LocalCluster`, closed on exit.

    ``workers`` processes (default: the number of cores) with one thread each,
    BLAS, OpenMP and numba held to one thread (``WORKER_ENVIRONMENT``); a task
    whose worker dies is rerun elsewhere, ``retries`` times at most (Dask's
    ``distributed.scheduler.allowed-failures``). Every task goes to a worker's
    queue at once (``worker-saturation: inf``: no round trip to the scheduler
    between short tasks; idle workers steal queued ones). The dashboard, if
    bokeh is installed, is on a free port. On Linux, with at least as many
    cores as workers, worker k runs on the k-th core this process may use
    (``os.sched_setaffinity``): the same file then costs a worker about the
    CPU time it costs a plain loop (1.03–1.06 of it, against 1.10–1.21
    unpinned, benchmarks/bench_batch.py). ``AFFMOTION_BATCH_PIN=0`` turns that
    off (for two batches at once on one machine, whose workers would share
    the first cores).

    Raises
    ------
    ImportError
        Without dask.distributed, naming the ``pip install`` to run.
    """
    distributed = _distributed()
    import dask

    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise InputError(f"batch: expected at least 1 worker, got {n}")
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **WORKER_ENVIRONMENT}
    settings = {
        "distributed.scheduler.allowed-failures": retries,
        "distributed.scheduler.worker-saturation": float("inf"),
        "distributed.nanny.pre-spawn-environ": environ,
    }
    # Dask's nanny puts the workers' environment (and PYTHONHASHSEED, its parent's pid) into this process's
    # os.environ before it spawns one (at start and after a worker died); the caller gets its own back at the end.
    saved = dict(os.environ)
    try:
        with dask.config.set(settings):
            cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port (no warning when 8787 is taken); no dashboard without bokeh
                silence_logs=logging.ERROR,
                env=dict(WORKER_ENVIRONMENT),  # over the caller's own values too (pre-spawn-environ yields to them)
            )
            try:
                client = distributed.Client(cluster)
                try:
                    if _pin_workers(n):
                        client.register_plugin(_pin_to_core_plugin(distributed), name="affmotion-pin-to-core")
                    yield client
                finally:
                    client.close()
            finally:
                cluster.close()
    finally:
        for name in set(os.environ) - set(saved):
            del os.environ[name]
        os.environ.update(saved)


def _pin_workers(workers: int) -> bool:
    """Whether local workers get a core each: Linux, enough cores, and not ``AFFMOTION_BATCH_PIN=0``."""
    if os.environ.get("AFFMOTION_BATCH_PIN", "1") == "0" or not hasattr(os, "sched_setaffinity"):
        return False
    return workers <= len(os.sched_getaffinity(0))


def _pin_to_core_plugin(distributed: Any) -> Any:
    """A worker plugin: local worker ``name`` k runs on the k-th core this process may use (one core each)."""

    class PinToCore(distributed.WorkerPlugin):
        def setup(self, worker: Any) -> None:
            cores = sorted(os.sched_getaffinity(0))
            if isinstance(worker.name, int):
                os.sched_setaffinity(0, {cores[worker.name % len(cores)]})

    return PinToCore()


def connect(address: str, timeout: float = 10.0) -> Any:
    """A ``distributed.Client`` of the running scheduler at ``address`` (``tcp://host:8786``)."""
    distributed = _distributed()
    try:
        return distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as error:
        raise OSError(f"batch: cannot reach the Dask scheduler at {address}: {error}") from None


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ImportError(f"affmotion batch needs dask.distributed: {INSTALL_HINT}") from None
    return distributed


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
    progress: Callable[[BatchEntry, dict[str, int]], None] | None = None,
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
    **options
        The task's options, named as ``affmotion optimize``'s with dashes as
        underscores: ``rigidity="r"``, ``knots_per_interval=2``,
        ``energy=[0.1, 1]``, ``max_iter=100``, ``target_ratio=1.01``, …

    Returns
    -------
    BatchReport
        Also written as ``batch-report.json`` and ``batch-report.md`` into ``out_dir``.

    Raises
    ------
    InputError
        For an unknown task or option, a glob matching nothing, two inputs with one output.
    ImportError
        Without dask.distributed (only when there is work to do and no ``client``).

    Examples
    --------
    An input that cannot be read fails alone, before any cluster starts:

    >>> import tempfile
    >>> report = run(["no-such-keys.json"], out_dir=tempfile.mkdtemp(), knots_per_interval=2)
    >>> report.entries[0].status, report.exit_code, report.options["knots_per_interval"]
    ('failed', 1, 2)
    >>> print(report.entries[0].error)
    affmotion: error: [Errno 2] No such file or directory: 'no-such-keys.json'
    """
    start, start_wall = time.perf_counter(), time.time()
    spec = _task(task)
    if chunk is not None and chunk < 1:
        raise InputError(f"batch: expected a chunk of at least 1 file, got {chunk}")
    spec.check_available()
    opts = spec.options_from_kwargs(options)
    if workers is not None and workers < 1:
        raise InputError(f"batch: expected at least 1 worker, got {workers}")
    out = Path(out_dir)
    inputs = [p for p in expand_inputs(paths) if not _made_by_batch(p, out)]
    if not inputs:
        raise InputError(f"batch: every input is an output or report of a batch in {out}")
    out.mkdir(parents=True, exist_ok=True)
    outputs = output_paths(inputs, out, spec)
    entries: list[BatchEntry | None] = [None] * len(inputs)
    hashes: list[str | None] = [None] * len(inputs)
    earlier = {} if force else _earlier_entries(out, spec, opts)
    todo: list[int] = []
    for i, (given, output) in enumerate(zip(inputs, outputs)):
        try:
            sha = hashes[i] = file_sha256(given)
        except OSError as error:
            entries[i] = BatchEntry(str(given), "failed", error=cli._error_line(error)[1])
            continue
        info = None if force else _kept(output, spec, sha, opts)
        before = earlier.get((str(given.resolve()), sha), {})
        error = before.get("error")
        if info is not None:
            entries[i] = _kept_entry(given, output, info, sha, before)
        elif before.get("status") == "failed" and isinstance(error, str) and error.startswith(_INPUT_ERROR):
            # the input's own error: the same bytes would raise it again
            seconds = before.get("seconds") if isinstance(before.get("seconds"), float) else None
            entries[i] = BatchEntry(str(given), "failed", skipped=True, seconds=seconds, error=error, input_sha256=sha)
        else:
            todo.append(i)
    interrupted = False
    try:
        if todo:
            with _client_for(client, workers, retries) as c:
                _compute(c, spec, opts, todo, inputs, outputs, hashes, entries, retries, progress, chunk, start_wall)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        done = tuple(
            e if e is not None else BatchEntry(str(inputs[i]), "failed", error="affmotion: interrupted")
            for i, e in enumerate(entries)
        )
        report = BatchReport(spec.name, opts, str(out), done, time.perf_counter() - start, interrupted)
        report.write()
    return report


@contextlib.contextmanager
def _client_for(client: Any, workers: int | None, retries: int) -> Iterator[Any]:
    if client is not None:
        yield client
        return
    with local_client(workers, retries=retries) as made:
        yield made


def chunk_size(files: int, threads: int) -> int:
    """Files per Dask task: enough to amortise a task's cost (milliseconds), few enough to balance the workers.

    About 8 tasks per worker thread, 1 to 16 files each.

    Examples
    --------
    >>> chunk_size(200, 1), chunk_size(200, 2), chunk_size(20, 2), chunk_size(100_000, 64)
    (16, 12, 1, 16)
    """
    return int(min(max(files // (8 * max(threads, 1)), 1), 16))


def process_files(
    task: str, jobs: Sequence[tuple[str, str, str]], options: dict[str, Any], since: float = math.inf
) -> list[dict[str, Any]]:
    """:func:`process_one` for each ``(input, output, sha256)`` of a chunk: one Dask task.

    An output already written since ``since`` (a time stamp, the batch's
    start) from the same bytes and options is kept, not recomputed: a chunk
    rerun after its worker died redoes only the files it had not finished.
    """
    spec = _task(task)
    results = []
    for path, output, sha in jobs:
        target = Path(output)
        info = None
        with contextlib.suppress(OSError):
            if target.stat().st_mtime >= since:
                info = _kept(target, spec, sha, options)
        if info is not None:
            entry = asdict(_kept_entry(Path(path), target, info, sha, {}))
            results.append({k: v for k, v in entry.items() if k not in ("input", "skipped", "input_sha256")})
        else:
            results.append(process_one(task, path, output, options))
    return results


def _compute(
    client: Any,
    spec: Task,
    opts: dict[str, Any],
    todo: list[int],
    inputs: Sequence[Path],
    outputs: Sequence[Path],
    hashes: Sequence[str | None],
    entries: list[BatchEntry | None],
    retries: int,
    progress: Callable[[BatchEntry, dict[str, int]], None] | None,
    chunk: int | None,
    since: float,
) -> None:
    """Submit every input of ``todo`` in chunks and fill ``entries`` as the results come."""
    distributed = _distributed()
    threads = max(sum(client.nthreads().values()), 1)
    size = chunk or chunk_size(len(todo), threads)
    chunks = [todo[k : k + size] for k in range(0, len(todo), size)]
    futures = client.map(
        process_files,
        [spec.name] * len(chunks),
        [[(str(inputs[i]), str(outputs[i]), hashes[i]) for i in part] for part in chunks],
        [opts] * len(chunks),
        [since] * len(chunks),
        retries=retries,
        pure=False,
    )
    index = {future.key: part for future, part in zip(futures, chunks)}
    counts = {"done": 0, "failed": 0, "running": min(len(todo), threads), "total": len(todo)}
    try:
        for future in distributed.as_completed(futures):
            part = index[future.key]
            try:
                results = future.result()
                done = [
                    BatchEntry(input=str(inputs[i]), skipped=False, input_sha256=hashes[i], **result)
                    for i, result in zip(part, results)
                ]
            except Exception as error:  # the worker died too often (KilledWorker), or the task could not run
                line = cli._error_line(error)[1]
                done = [BatchEntry(str(inputs[i]), "failed", error=line, input_sha256=hashes[i]) for i in part]
            for i, entry in zip(part, done):
                entries[i] = entry
                counts["done" if entry.status != "failed" else "failed"] += 1
                counts["running"] = min(len(todo) - counts["done"] - counts["failed"], threads)
                if progress is not None:
                    progress(entry, dict(counts))
            future.release()
    except BaseException:
        client.cancel(futures)
        raise


# --- progress on the command line -------------------------------------------------------


class Progress:
    """What ``affmotion batch`` shows while it runs.

    On a terminal a tqdm bar (done / failed / running, ETA); otherwise one
    line per finished input (``[3/200] ok keys.json 0.12 s``), which logs keep.
    """

    def __init__(self, stream: IO[str], bar: bool, *, mininterval: float = 0.1) -> None:
        self.stream, self.use_bar, self.bar, self.mininterval = stream, bar, None, mininterval

    def __call__(self, entry: BatchEntry, counts: dict[str, int]) -> None:
        finished = counts["done"] + counts["failed"]
        if self.use_bar:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(
                    total=counts["total"],
                    file=self.stream,
                    unit="file",
                    desc="batch",
                    leave=False,
                    mininterval=self.mininterval,
                    ncols=120,
                )
            self.bar.set_postfix_str(
                f"done {counts['done']}, failed {counts['failed']}, running {counts['running']}", refresh=False
            )
            self.bar.update(finished - self.bar.n)
            return
        seconds = "" if entry.seconds is None else f" {entry.seconds:.2f} s"
        error = f": {entry.error}" if entry.error else ""
        print(f"[{finished}/{counts['total']}] {entry.status} {entry.input}{seconds}{error}", file=self.stream)
        self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
