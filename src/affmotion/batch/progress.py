"""What ``affmotion batch`` shows while it runs: a bar on a terminal, one line per input in a log."""

from __future__ import annotations

from typing import IO, Any

from .report import BatchEntry

__all__ = ["Progress"]


class Progress:
    """What ``affmotion batch`` shows while it runs.

    On a terminal a tqdm bar (done / failed / running, ETA); otherwise one
    line per finished input (``[3/200] ok keys.json 0.12 s``), which logs keep.

    Parameters
    ----------
    stream : text stream
        Where to write.
    bar : bool
        A bar (for a terminal) or a line per input.
    mininterval : float, default 0.1
        Seconds between the bar's redraws at most.
    """

    def __init__(self, stream: IO[str], bar: bool, *, mininterval: float = 0.1) -> None:
        self.stream, self.use_bar, self.mininterval = stream, bar, mininterval
        self.bar: Any = None

    def __call__(self, entry: BatchEntry, counts: dict[str, int]) -> None:
        finished = counts["done"] + counts["failed"]
        if self.use_bar:
            if self.bar is None:
                from tqdm import tqdm  # here: `import affmotion.batch` stays light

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
        """Remove the bar (if one was drawn) from the terminal."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
