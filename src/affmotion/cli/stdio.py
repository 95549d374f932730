"""File arguments of the commands: ``-`` for standard input or output, outputs written atomically.

A keyframe or motion argument ``-`` reads standard input; ``-o -`` writes
standard output, and the human messages then go to standard error. An output
file is written atomically (:func:`affmotion.io.write_atomic`) and never over
one of the command's inputs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

from ..errors import InputError
from ..io import (
    Scene,
    check_not_input,
    load_motion_with_info,
    load_scene,
    read_motion_with_info,
    read_scene,
    write_atomic,
    write_atomic_with,
)

# The file name that means standard input or output.
STDIO = "-"


def is_stdio(path: Any) -> bool:
    """Whether a file argument means standard input or output."""
    return str(path) == STDIO


def file_paths(*paths: Any) -> list[str]:
    """The paths that name files (not standard input or output, not None): what an output must not replace."""
    return [str(p) for p in paths if p is not None and not is_stdio(p)]


def messages_stream(args: argparse.Namespace) -> IO[str]:
    """Where the human messages go: standard error when standard output carries the data."""
    return sys.stderr if is_stdio(getattr(args, "output", None)) else sys.stdout


def read_stdin() -> bytes:
    """The bytes of standard input.

    Raises
    ------
    InputError
        When there is no standard input to read (closed: ``affmotion optimize - <&-``).
    """
    stream = sys.stdin
    if stream is None:  # Python's stand-in for a closed file descriptor 0
        raise InputError("-: standard input is closed; give a file name, or pipe the file in (… < keys.json)")
    try:
        return stream.buffer.read()
    except (OSError, ValueError) as error:  # a descriptor that cannot be read, or a closed stream
        raise InputError(f"-: cannot read standard input: {error}") from None


def load_scene_or_stdin(path: str, args: argparse.Namespace) -> Scene:
    """The keyframe file ``path``, or standard input for ``-``."""
    if is_stdio(path):
        return read_scene(read_stdin(), allow_unknown_fields=args.allow_unknown_fields)
    return load_scene(path, allow_unknown_fields=args.allow_unknown_fields)


def load_motion_or_stdin(path: str, args: argparse.Namespace) -> tuple[Any, dict[str, Any]]:
    """The motion file ``path`` and its ``info``, or standard input's for ``-``."""
    if is_stdio(path):
        return read_motion_with_info(read_stdin(), allow_unknown_fields=args.allow_unknown_fields)
    return load_motion_with_info(path, allow_unknown_fields=args.allow_unknown_fields)


def write_text(path: str, text: str, inputs: list[str]) -> str:
    """Write ``text`` to the file ``path`` atomically, or to standard output for ``-``; say where it went."""
    if is_stdio(path):
        return write_pieces(path, [text], inputs)
    check_not_input(path, inputs)
    write_atomic(path, text, inputs=inputs)
    return str(path)


def write_pieces(path: str, pieces: Iterable[str], inputs: list[str]) -> str:
    """Write text made piece by piece (as it is computed) to ``path`` atomically, or to standard output for ``-``.

    Standard output gets each piece at once (a reader of the pipe sees the
    first line before the last is computed); a reader that left ends the
    command with :class:`BrokenPipeError` (exit code 141), before it says
    where the output went. Returns where it went.
    """
    if is_stdio(path):
        out = sys.stdout
        if out is None:  # file descriptor 1 closed (`>&-`): as a reader that left
            raise BrokenPipeError("standard output is closed")
        for piece in pieces:
            out.write(piece)
            out.flush()
        return "standard output"

    def write(temporary: str) -> None:
        with open(temporary, "w", encoding="utf-8", newline="") as stream:
            for piece in pieces:
                stream.write(piece)

    check_not_input(path, inputs)
    write_atomic_with(path, write, inputs=inputs)
    return str(path)


def check_suffix(path: str, allowed: tuple[str, ...], what: str) -> None:
    """Refuse, before any work, an output whose suffix names a format this subcommand cannot write."""
    if is_stdio(path):
        return
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise InputError(
            f"Cannot write {what} as {suffix or 'a file without suffix'} ({path}): use {' or '.join(allowed)}, "
            "or - for standard output."
        )


def check_output(path: str, inputs: list[str]) -> None:
    """Refuse, before any work, an output file that is one of the inputs (standard output is never one)."""
    if not is_stdio(path):
        check_not_input(path, inputs)
