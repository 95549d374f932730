"""Which files a batch takes as inputs, and where their outputs go."""

from __future__ import annotations

import glob
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from ..errors import InputError
from .report import REPORT_JSON, REPORT_MARKDOWN
from .task import TASKS, Task

__all__ = ["expand_inputs", "made_by_batch", "output_paths"]


def expand_inputs(patterns: Iterable[str | os.PathLike]) -> list[Path]:
    """The input files: paths as given, globs expanded (``**`` spans folders), each file once, in order.

    Raises
    ------
    InputError
        For a glob that matches no file, a folder given as input, or no input at all.

    Examples
    --------
    >>> from affmotion.batch import expand_inputs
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


def made_by_batch(path: Path, out: Path) -> bool:
    """Whether ``path`` is named like a batch's output or report and lies in ``out`` or below it.

    Such an input is left out of the batch (:func:`affmotion.batch.run`, which
    says so): an output there is never taken for an input (a glob over the
    inputs that spans ``out``), and a file named like one would be overwritten
    by another input's output (``out/walk.motion.json`` by ``walk.json``'s).

    Examples
    --------
    >>> from pathlib import Path
    >>> from affmotion.batch.paths import made_by_batch
    >>> made_by_batch(Path("out/a/keys.motion.json"), Path("out")), made_by_batch(Path("out/keys.json"), Path("out"))
    (True, False)
    """
    names = (REPORT_JSON, REPORT_MARKDOWN)
    if not (path.name in names or any(path.name.endswith(task.suffix) for task in TASKS.values())):
        return False
    return out.resolve() in path.resolve().parents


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
