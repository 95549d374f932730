"""The live displays of the commands: Newton's progress for ``optimize``, the files of ``batch``.

Both show only to a person at a terminal: a log file or a pipe gets no bar
(``batch`` then writes one line per file).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from typing import IO, Any

from ..batch import Progress
from ..solve.pipeline import NewtonProgress

# The progress display appears only after this many seconds: quick runs never show it.
_PROGRESS_DELAY = 0.5
_PROGRESS_INTERVAL = 0.1  # seconds between redraws at most (tqdm's mininterval)


def _on_terminal(stream: Any) -> bool:
    """Whether ``stream`` is a terminal someone watches (not a log file or pipe)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


def _progress_wanted(args: argparse.Namespace, stream: Any) -> bool:
    """A live display only for a person at a terminal, and not with --quiet or --json."""
    return not args.quiet and not args.json and _on_terminal(stream)


def _terminal_width(stream: Any) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):  # no file descriptor (a test's stand-in), or not a terminal
        return 0


class NewtonProgressBar:
    """The live display of ``optimize`` on a terminal (tqdm): stage, Newton step, value, gradient norm, time left.

    One bar per Newton stage, over its budget of steps; the time left is
    tqdm's, from the measured time per step, so it bounds the stage from above
    (Newton usually stops before the budget). It appears only after
    ``_PROGRESS_DELAY`` seconds, so quick runs never show it.
    """

    def __init__(self, stages: int, stream: IO[str]) -> None:
        self.stages, self.stream = stages, stream
        self.current: tuple[str, int] | None = None
        self.bar: Any = None

    def _open(self, step: NewtonProgress) -> Any:
        from tqdm import tqdm  # here, not at the top: `affmotion --help` stays fast

        run = f" ({step.run} run)" if step.run else ""
        # A terminal that reports no size (a bare pseudo-terminal) gets a fixed one, or tqdm draws nothing.
        width = _terminal_width(self.stream)
        return tqdm(
            total=step.max_iter,
            desc=f"stage {step.stage}/{max(self.stages, step.stage)}{run}: {step.action}",
            file=self.stream,
            delay=_PROGRESS_DELAY,
            mininterval=_PROGRESS_INTERVAL,
            leave=False,
            ncols=None if width else 160,
            nrows=None if width else 20,
            dynamic_ncols=bool(width),
            unit="step",
            bar_format="{desc} | Newton {n_fmt}/{total_fmt} {bar:10} {elapsed}, up to {remaining} left, "
            "{rate_inv_fmt}{postfix}",
        )

    def __call__(self, step: NewtonProgress) -> None:
        key = (step.run, step.stage)
        if key != self.current:
            # A bar per stage (not tqdm's reset, which draws at once): a stage shorter than the delay stays silent.
            self.close()
            self.current, self.bar = key, self._open(step)
        self.bar.set_postfix_str(f"value {step.value:.10g}, |gradient| {step.gradient_norm:.1e}", refresh=False)
        self.bar.update(step.iteration - self.bar.n)

    def close(self) -> None:
        """Remove the bar of the current stage (if one was drawn)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@contextlib.contextmanager
def newton_progress(args: argparse.Namespace, stages: int) -> Iterator[NewtonProgressBar | None]:
    """The progress display of ``optimize`` (or None where it is not wanted), closed however the run ends."""
    if not _progress_wanted(args, sys.stderr):
        yield None
        return
    display = NewtonProgressBar(stages, sys.stderr)
    try:
        yield display
    finally:
        display.close()


def batch_progress(args: argparse.Namespace) -> Progress | None:
    """The display of ``batch``: a bar on a terminal's standard error, else a line per file on standard output.

    None with ``--quiet``.
    """
    if args.quiet:
        return None
    bar = _on_terminal(sys.stderr)
    return Progress(sys.stderr if bar else sys.stdout, bar=bar)
