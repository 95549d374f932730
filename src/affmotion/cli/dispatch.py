"""Running the command: parse, check what no subcommand can do, run it, turn an error into one line and a code."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import traceback
from collections.abc import Iterator

from .. import examples
from ..errors import InputError
from ..io.atomic import clear_interrupt, note_interrupt
from ..tasks import error_line
from .parser import build_parser
from .stdio import is_stdio

# Subcommands whose output format comes from the file name: no `-o -` for them.
_NAMED_OUTPUT_ONLY = ("plot", "snapshot", "animate", "export", "demo", "blender-addon")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    0 ok, 1 failed computation (or unconverged with ``--strict``), 2 bad usage
    or input, 130 interrupted (Ctrl-C), 141 standard output closed by its reader.
    """
    try:
        with _interrupts() as interrupted:
            code = _main(argv)
        if interrupted.is_set() and code != 130:  # an interrupt that a library swallowed: the command finished
            print("affmotion: interrupted", file=sys.stderr)
            return 130
        return code
    except KeyboardInterrupt:  # before the arguments were parsed, or while the traceback of --debug printed
        print("affmotion: interrupted", file=sys.stderr)
        return 130


@contextlib.contextmanager
def _interrupts() -> Iterator[threading.Event]:
    """SIGINT raises KeyboardInterrupt as Python's own handler does, and is remembered (the event yielded).

    Remembered because a library may catch the KeyboardInterrupt and go on
    (usd-core does, in its import): from the first SIGINT on, no output file
    is committed (:func:`affmotion.io.atomic.note_interrupt`), and a command
    that finishes all the same exits 130. Only where Python's handler is in
    place (the main thread; not under ``nohup``, whose SIGINT is ignored).
    """
    interrupted = threading.Event()
    clear_interrupt()
    if threading.current_thread() is not threading.main_thread():
        yield interrupted
        return
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield interrupted
        return

    def handler(signum: int, frame: object) -> None:
        interrupted.set()
        note_interrupt()
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield interrupted
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        clear_interrupt()


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        for name in (getattr(args, "examples", None) or []) + (getattr(args, "animate", None) or []):
            if name not in examples.names():
                raise InputError(f"unknown example {name!r}; the built-in ones are {', '.join(examples.names())}")
        if args.command in _NAMED_OUTPUT_ONLY and is_stdio(getattr(args, "output", None)):
            raise InputError(
                f"affmotion {args.command} cannot write to standard output (-o -): "
                "the file name says what to write; give one"
            )
        return args.run(args)
    except KeyboardInterrupt:
        # Ctrl-C: the shell's code for death by SIGINT (128 + 2) and one line; a file being written
        # was removed on the way out (affmotion.io.write_atomic_with).
        if args.debug:
            traceback.print_exc()
        print("affmotion: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of standard output left (`affmotion sample m.json -o - | head`): stop quietly, as
        # a Unix tool killed by SIGPIPE would (128 + 13), and keep Python from complaining at exit.
        if sys.stdout is not None:  # None: descriptor 1 was closed from the start (`>&-`)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as error:  # one line (a failure nobody foresaw too), the exit code by the error's type
        if args.debug:
            raise
        code, line = error_line(error)
        print(_flags_named(line, parser, args.command), file=sys.stderr)
        return code


def _flags_named(line: str, parser: argparse.ArgumentParser, command: str) -> str:
    """An error line whose library parameters (`` `degree` ``) are written as the subcommand's options (``--degree``).

    Only the options that take a number or a list of them (a ``type``): their
    values reach the library as the parameter of the same name, while a file
    option's name (``--keyframes``) is also what a file's own fields are called.
    """
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    for action in sub._actions:
        if action.option_strings and action.type is not None:
            line = line.replace(f"`{action.dest}`", action.option_strings[-1])
    return line
