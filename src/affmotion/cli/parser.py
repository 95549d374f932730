"""The argument parser of the ``affmotion`` command: the subcommands in the order ``--help`` lists them."""

from __future__ import annotations

import argparse

from .._version import __version__
from . import files, fit, optimize, pictures, programs
from .options import add_debug_option, add_reading_options


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``affmotion`` command."""
    parser = argparse.ArgumentParser(
        prog="affmotion",
        description="Smooth, low-distortion affine spline motions through keyframes (Hyun, Jüttler, Kim 2002).",
    )
    parser.add_argument("--version", action="version", version=f"affmotion {__version__}")
    add_debug_option(parser, default=False)
    add_reading_options(parser, default=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for group in (optimize, pictures, files, fit, programs):
        group.add_parsers(sub)
    for subcommand in sub.choices.values():  # --debug before the subcommand or after it
        add_debug_option(subcommand)
        if "-q" not in subcommand._option_string_actions:  # -q on every subcommand, its own help where it has one
            subcommand.add_argument(
                "-q", "--quiet", action="store_true", help="no messages on success (warnings and errors still show)"
            )
    return parser
