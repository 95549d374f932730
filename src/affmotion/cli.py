"""The ``affmotion`` command: a thin layer over the library.

``main(argv)`` returns the exit code: 0 on success, 2 for bad usage or input,
1 for a computation that failed. Errors print one line without a traceback
(``--debug`` shows it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__, examples
from .refinement import DistortionResult, minimize_distortion


class _UsageError(Exception):
    """Bad input: exit code 2."""


def _format_ratio(result_value: float, bound: float) -> str:
    if bound > 0:
        return f"{result_value / bound:.4f}"
    return "— (bound 0)"


def _run_example(name: str, quiet: bool) -> tuple[examples.Example, DistortionResult, float]:
    ex = examples.get(name)
    started = time.perf_counter()
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    seconds = time.perf_counter() - started
    if not quiet:
        print(f"\n{ex.name}: {ex.title}")
        print(f"  {'stage':<24} {'knots':>5} {'deg':>3} {'value':>12} {'bound':>12} {'ratio':>12} {'newton':>6}")
        for stage in result.stages:
            print(
                f"  {stage.action:<24} {stage.knots:>5} {stage.degree:>3} {stage.value:>12.6g} "
                f"{stage.lower_bound:>12.6g} {_format_ratio(stage.value, stage.lower_bound):>12} {stage.iterations:>6}"
            )
        error = float(np.max(np.abs(result.motion.motion(result.times) - ex.keyframes.matrices)))
        print(f"  keyframes met to {error:.1e}; {seconds * 1e3:.0f} ms; paper: {ex.claim}")
    return ex, result, seconds


def _command_examples(args: argparse.Namespace) -> int:
    for name in examples.names():
        ex = examples.get(name)
        print(f"{name}  {ex.title}")
    return 0


def _command_demo(args: argparse.Namespace) -> int:
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise _UsageError(f"--output {out} exists and is not a folder.")
    names = args.examples or list(examples.names())
    rows = []
    for name in names:
        ex, result, seconds = _run_example(name, args.quiet)
        error = float(np.max(np.abs(result.motion.motion(result.times) - ex.keyframes.matrices)))
        rows.append((ex, result, seconds, error))
    out.mkdir(parents=True, exist_ok=True)
    summary = out / "summary.md"
    lines = [
        "| example | keyframes | dim | initial | optimised | lower bound | ratio | keyframe error | time (ms) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for ex, result, seconds, error in rows:
        lines.append(
            f"| {ex.name} | {len(ex.keyframes)} | {ex.keyframes.dim} | {result.initial_value:.6g} | {result.value:.6g} "
            f"| {result.lower_bound:.6g} | {_format_ratio(result.value, result.lower_bound)} | {error:.1e} | {seconds * 1e3:.0f} |"
        )
    _write_text(summary, "\n".join(lines) + "\n")
    print(f"\nSummary table written to {summary}")
    return 0


def _write_text(path: Path, text: str) -> None:
    """Write atomically: a temporary file in the same folder, then a rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``affmotion`` command."""
    parser = argparse.ArgumentParser(
        prog="affmotion",
        description="Smooth, low-distortion affine spline motions through keyframes (Hyun, Jüttler, Kim 2002).",
    )
    parser.add_argument("--version", action="version", version=f"affmotion {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("examples", help="list the built-in examples")
    p.set_defaults(run=_command_examples)

    p = sub.add_parser(
        "demo",
        help="optimise the built-in examples and write a summary",
        description="Run the whole pipeline (interpolate, refine, Newton) on the built-in examples, print each "
        "stage's value next to the lower bound no interpolating motion can beat, and write a summary table.",
    )
    p.add_argument("examples", nargs="*", metavar="NAME", help="examples to run (default: all; see 'affmotion examples')")
    p.add_argument("-o", "--output", default="affmotion-demo", help="folder for the output (default: %(default)s)")
    p.add_argument("-q", "--quiet", action="store_true", help="print only where the output went")
    p.set_defaults(run=_command_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        for name in getattr(args, "examples", None) or []:
            if name not in examples.names():
                raise _UsageError(f"unknown example {name!r}; the built-in ones are {', '.join(examples.names())}")
        return args.run(args)
    except (_UsageError, ValueError, OSError) as error:
        if args.debug:
            raise
        print(f"affmotion: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:  # a computation that failed
        if args.debug:
            raise
        print(f"affmotion: computation failed: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
