"""The report of a batch run: one entry per input, written as ``batch-report.json`` and ``batch-report.md``."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from .._version import __version__
from ..analysis.reports import markdown_table
from ..io import json_text, write_atomic

__all__ = [
    "REPORT_FORMAT",
    "REPORT_JSON",
    "REPORT_MARKDOWN",
    "REPORT_VERSION",
    "STATUSES",
    "BatchEntry",
    "BatchReport",
    "earlier_entries_kept",
    "read_report",
]

REPORT_FORMAT = "affmotion-batch-report"
REPORT_VERSION = 1
REPORT_JSON = "batch-report.json"
REPORT_MARKDOWN = "batch-report.md"
STATUSES = ("ok", "unconverged", "failed")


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
    task, options : str and dict, or None
        Set only on an entry an earlier batch into the same folder left in
        the report (:meth:`BatchReport.write` merges them) when that batch ran
        another task or other options than the report's own.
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
    task: str | None = None
    options: dict[str, Any] | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BatchEntry:
        """An entry of a ``batch-report.json`` (its known fields)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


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
    left_out : tuple of str
        Inputs given (or matched by a glob) in ``out_dir`` and named like a
        batch's outputs or reports: not run (an output is never taken for an input).
    """

    task: str
    options: dict[str, Any]
    out_dir: str
    entries: tuple[BatchEntry, ...]
    seconds: float = 0.0
    interrupted: bool = field(default=False)
    left_out: tuple[str, ...] = ()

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
            "left_out": list(self.left_out),
            "entries": [_entry_dict(e) for e in self.entries],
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
        other = sum(e.task is not None or e.options is not None for e in self.entries)
        summary = (
            f"{len(self.entries)} inputs: {c['ok']} ok, {c['unconverged']} unconverged, {c['failed']} failed "
            f"({c['skipped']} kept from an earlier run)"
            + (f"; {other} of an earlier batch with another task or options" if other else "")
            + (" — interrupted" if self.interrupted else "")
        )
        if self.left_out:
            summary += (
                f"\n\n{len(self.left_out)} inputs in {self.out_dir} named like its outputs left out: "
                + ", ".join(self.left_out)
            )
        header = ["input", "status", "value", "ratio", "converged", "seconds", "error"]
        table = markdown_table(header, [_cells(e) for e in self.entries])
        return "\n".join([f"# affmotion batch: {self.task}", "", summary, "", table]) + "\n"

    def write(self, folder: str | os.PathLike | None = None) -> tuple[Path, Path]:
        """Write ``batch-report.json`` and ``batch-report.md`` atomically into ``folder`` (default ``out_dir``).

        The report already there (of an earlier batch into the folder, or of
        one running at the same time) is merged, under a lock: its entries of
        inputs this report does not have are kept, after this report's, each
        with its task and options where they differ from this report's.
        """
        where = Path(self.out_dir if folder is None else folder)
        with _locked(where):
            merged = replace(self, entries=self.entries + earlier_entries_kept(where, self))
            data = json_text(merged.to_dict()) + "\n"  # strict: a value beyond a double is null, flagged
            return write_atomic(where / REPORT_JSON, data), write_atomic(where / REPORT_MARKDOWN, merged.to_markdown())


def _entry_dict(entry: BatchEntry) -> dict[str, Any]:
    data = asdict(entry)
    for name in ("task", "options"):  # only on an entry of another batch's task or options
        if data[name] is None:
            del data[name]
    return data


def read_report(folder: Path) -> dict[str, Any] | None:
    """The ``batch-report.json`` of ``folder`` as JSON data, or None when there is none of ours."""
    try:
        data = json.loads((folder / REPORT_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != REPORT_FORMAT or not isinstance(data.get("entries"), list):
        return None
    return data


def earlier_entries_kept(folder: Path, report: BatchReport) -> tuple[BatchEntry, ...]:
    """The entries of the report in ``folder`` whose inputs ``report`` does not have, with their task and options."""
    data = read_report(folder)
    if data is None:
        return ()
    mine = {str(Path(e.input).resolve()) for e in report.entries}
    kept = []
    for item in data["entries"]:
        try:
            entry = BatchEntry.from_dict(item)
        except TypeError:
            continue  # not an entry of ours
        if str(Path(entry.input).resolve()) in mine:
            continue
        task = entry.task or data.get("task")
        options = entry.options if entry.options is not None else data.get("options")
        same = (task, options) == (report.task, report.options)
        kept.append(replace(entry, task=None if same else task, options=None if same else options))
    return tuple(kept)


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """Hold the folder's report lock (``.batch-report.lock``): two batches merge their reports one after the other."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with open(folder / ".batch-report.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _cells(entry: BatchEntry) -> list[str]:
    """One input's row of ``batch-report.md``."""
    return [
        entry.input,
        f"{entry.status} (kept)" if entry.skipped else entry.status,
        _number(entry.value, ".10g"),
        _number(entry.ratio, ".4f"),
        "" if entry.converged is None else ("yes" if entry.converged else "no"),
        _number(entry.seconds, ".3f"),
        entry.error or "",
    ]


def _number(value: float | None, spec: str) -> str:
    return "" if value is None else format(value, spec)
