"""The ``affmotion`` command: a thin layer over the library.

``main(argv)`` returns the exit code: 0 on success, 2 for bad usage or input,
1 for a computation that failed (or, with ``--strict``, did not converge),
130 when interrupted (Ctrl-C). Errors print one line without a traceback
(``--debug``, before or after the subcommand, shows it). A file argument
``-`` is standard input (keyframes, motions) or standard output (``-o -``);
the messages then go to standard error.

The work is the library's (:mod:`affmotion.tasks`, :mod:`affmotion.batch`, …);
the modules here parse and print. ``dispatch`` runs the command (exit codes,
the one-line errors), ``parser`` builds the parser from the command groups
``optimize`` (optimize, compare), ``pictures`` (plot, snapshot, animate),
``files`` (export, sample, convert), ``fit`` and ``programs`` (examples, demo,
batch, edit), with the option groups they share in ``options``; ``stdio``
handles ``-`` and the outputs, ``progress`` the live displays, ``drawing``
the keyframes and shape a figure shows.
"""

from __future__ import annotations

from .dispatch import main
from .parser import build_parser

__all__ = ["build_parser", "main"]
