"""What an earlier run left that a batch keeps: outputs from the same bytes and options, and inputs' own errors.

An output's ``info["batch"]`` records the task, the input's SHA-256 and the
options (:meth:`Task.record`); an output whose record matches is complete and
kept (``force`` recomputes). A failed input is kept from the earlier
``batch-report.json`` only for the input's own error, which the same bytes
would raise again.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import InputError
from ..io import load_motion_with_info
from ..tasks import error_line
from .report import BatchEntry, read_report
from .task import Task

__all__ = [
    "INPUT_ERROR",
    "ResumePlan",
    "batch_info",
    "earlier_entries",
    "file_sha256",
    "kept_entry",
    "kept_info",
    "plan_resume",
]

# How the line of an input's own error begins (exit code 2 of the single-file command).
INPUT_ERROR = "affmotion: error: "
# An output in the way, not the input's error: tried again on the next run (the user may have moved it).
_FOREIGN = f"{INPUT_ERROR}refusing to overwrite "


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def batch_info(output: Path) -> dict[str, Any] | None:
    """The ``info`` of ``output`` if it is a motion file a batch wrote (one with a ``batch`` record), else None."""
    if not output.is_file():
        return None
    try:
        _, info = load_motion_with_info(output)
    except (InputError, OSError, ValueError):
        return None
    return info if isinstance(info.get("batch"), dict) else None


def kept_info(output: Path, task: Task, sha: str, options: Any) -> dict[str, Any] | None:
    """The ``info`` of a complete output made from these bytes with these options, else None."""
    return _matching(batch_info(output), task, sha, options)


def _matching(info: dict[str, Any] | None, task: Task, sha: str, options: Any) -> dict[str, Any] | None:
    """``info`` if its batch record says it was made from these bytes with this task and options, else None."""
    if info is None:
        return None
    record, want = info["batch"], task.record("", sha, options)
    same = all(record.get(k) == want[k] for k in ("task", "input_sha256", "options"))
    return info if same else None


def earlier_entries(out: Path, task: Task, options: Any) -> dict[tuple[str, str], dict[str, Any]]:
    """The entries of the earlier report in ``out`` of this task and options (and version), by (resolved input, SHA-256).

    A report may hold the entries of several batches into the folder (merged,
    each with its own task and options where they differ from the report's):
    only those of this task and these options count. A failed input is kept
    only for an error of the input itself (``affmotion: error: …``, exit code
    2 of the single-file command), which the same bytes would raise again; a
    computation that failed, or a worker lost too often, is tried again.
    """
    data = read_report(out)
    if data is None or data.get("affmotion") != __version__:
        return {}
    wanted = (task.name, options.to_dict())
    kept = {}
    for entry in data["entries"]:
        if not isinstance(entry, dict) or not isinstance(entry.get("input_sha256"), str):
            continue
        own = (entry.get("task") or data.get("task"), entry.get("options") or data.get("options"))
        if own == wanted and isinstance(entry.get("input"), str):
            kept[(str(Path(entry["input"]).resolve()), entry["input_sha256"])] = entry
    return kept


def _seconds(before: dict[str, Any]) -> float | None:
    return before.get("seconds") if isinstance(before.get("seconds"), float) else None


def kept_entry(given: Path, output: Path, info: dict[str, Any], sha: str, before: dict[str, Any]) -> BatchEntry:
    """The entry of an output kept from an earlier run: its numbers from its ``info``, time and warning from the report."""
    converged = bool(info.get("converged", False))
    warning = before.get("error") if isinstance(before.get("error"), str) else None
    return BatchEntry(
        input=str(given),
        status="ok" if converged else "unconverged",
        output=str(output),
        skipped=True,
        seconds=_seconds(before),
        value=info.get("value"),
        ratio=info.get("ratio"),
        converged=converged,
        error=None if converged else (warning or "affmotion: warning: a Newton stage did not converge"),
        input_sha256=sha,
    )


@dataclass
class ResumePlan:
    """Per input: its entry when an earlier run's result is kept (else None), its SHA-256; and the inputs to compute.

    Attributes
    ----------
    entries : list of BatchEntry or None
        Filled for the inputs kept or unreadable; the run fills the others.
    hashes : list of str or None
        None for an input that could not be read.
    todo : list of int
        The indices of the inputs to compute.
    """

    entries: list[BatchEntry | None]
    hashes: list[str | None]
    todo: list[int]


def plan_resume(
    inputs: Sequence[Path], outputs: Sequence[Path], task: Task, options: Any, out: Path, force: bool
) -> ResumePlan:
    """Which inputs an earlier run in ``out`` has done (kept), which cannot be read (failed), which to compute."""
    plan = ResumePlan([None] * len(inputs), [None] * len(inputs), [])
    earlier = {} if force else earlier_entries(out, task, options)
    for i, (given, output) in enumerate(zip(inputs, outputs)):
        try:
            sha = plan.hashes[i] = file_sha256(given)
        except OSError as error:
            plan.entries[i] = BatchEntry(str(given), "failed", error=error_line(error)[1])
            continue
        found = batch_info(output)
        info = None if force else _matching(found, task, sha, options)
        before = earlier.get((str(given.resolve()), sha), {})
        error = before.get("error")
        if found is None and output.exists():  # the user's own file (or another program's)
            plan.entries[i] = BatchEntry(str(given), "failed", error=_foreign(output), input_sha256=sha)
        elif info is not None:
            plan.entries[i] = kept_entry(given, output, info, sha, before)
        elif _own_error(before):
            # the input's own error: the same bytes would raise it again
            plan.entries[i] = BatchEntry(
                str(given), "failed", skipped=True, seconds=_seconds(before), error=error, input_sha256=sha
            )
        else:
            plan.todo.append(i)
    return plan


def _own_error(before: dict[str, Any]) -> bool:
    """Whether an earlier entry failed for the input's own error, which the same bytes would raise again."""
    error = before.get("error")
    own = isinstance(error, str) and error.startswith(INPUT_ERROR) and not error.startswith(_FOREIGN)
    return before.get("status") == "failed" and own


def _foreign(output: Path) -> str:
    return f"{_FOREIGN}{output}: no batch wrote it (it has no batch record); move it, or give -o another folder"
