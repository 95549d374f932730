"""What an earlier run left that a batch keeps: outputs from the same bytes and options, and inputs' own errors.

An output's ``info["batch"]`` records the task, the input's SHA-256 and the
options (:meth:`Task.record`); an output whose record matches is complete and
kept (``force`` recomputes). A failed input is kept from the earlier
``batch-report.json`` only for the input's own error, which the same bytes
would raise again.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import InputError
from ..io import load_motion_with_info
from ..tasks import error_line
from .report import REPORT_FORMAT, REPORT_JSON, BatchEntry
from .task import Task

__all__ = ["INPUT_ERROR", "ResumePlan", "earlier_entries", "file_sha256", "kept_entry", "kept_info", "plan_resume"]

# How the line of an input's own error begins (exit code 2 of the single-file command).
INPUT_ERROR = "affmotion: error: "


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def kept_info(output: Path, task: Task, sha: str, options: Any) -> dict[str, Any] | None:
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
    want = task.record("", sha, options)
    same = all(record.get(k) == want[k] for k in ("task", "input_sha256", "options"))
    return info if same else None


def earlier_entries(out: Path, task: Task, options: Any) -> dict[tuple[str, str], dict[str, Any]]:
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
            options.to_dict(),
        ):
            return {}
        return {
            (str(Path(entry["input"]).resolve()), entry["input_sha256"]): entry
            for entry in data["entries"]
            if isinstance(entry, dict) and entry.get("input_sha256")
        }
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return {}  # no report, or not one of ours: nothing is kept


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
        info = None if force else kept_info(output, task, sha, options)
        before = earlier.get((str(given.resolve()), sha), {})
        error = before.get("error")
        if info is not None:
            plan.entries[i] = kept_entry(given, output, info, sha, before)
        elif before.get("status") == "failed" and isinstance(error, str) and error.startswith(INPUT_ERROR):
            # the input's own error: the same bytes would raise it again
            plan.entries[i] = BatchEntry(
                str(given), "failed", skipped=True, seconds=_seconds(before), error=error, input_sha256=sha
            )
        else:
            plan.todo.append(i)
    return plan
