"""``affmotion fit``: a smooth, low-distortion motion fitted to marker trajectories or joint poses."""

from __future__ import annotations

import argparse
import sys
from typing import IO

from ..tasks import FitOptions, FitOutcome, run_fit
from .options import add_fit_options, add_reading_options
from .stdio import check_output, check_suffix, file_paths, messages_stream, write_text


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``fit`` subcommand."""
    p = sub.add_parser(
        "fit",
        help="fit a smooth, low-distortion motion to marker trajectories (.c3d, .csv) or joint poses (.bvh)",
        description="Approximate noisy, gappy marker trajectories by an affine spline motion: least squares on "
        "the markers plus the rigidity R* and the markers' energy, weights chosen by generalised cross-validation. "
        "The motion file it writes is read by plot, snapshot, animate, export and sample.",
    )
    p.add_argument("data", metavar="DATA", help="markers (.c3d, .csv) or a BVH file (.bvh, with --joint)")
    p.add_argument("-o", "--output", required=True, help="motion file (.json), or - for standard output")
    add_fit_options(p)
    p.add_argument("--strict", action="store_true", help="exit 1 when the Newton iteration did not converge")
    p.add_argument("-q", "--quiet", action="store_true", help="no messages")
    add_reading_options(p)
    p.set_defaults(run=_command_fit)


def _command_fit(args: argparse.Namespace) -> int:
    check_suffix(args.output, (".json",), "a motion")
    inputs = file_paths(args.data)
    check_output(args.output, inputs)
    outcome = run_fit(args.data, FitOptions.from_namespace(args))
    result = outcome.result
    where = write_text(args.output, outcome.motion_json(), inputs)
    failed = args.strict and not result.converged
    for line in outcome.warnings:  # the batch's warning, with the steps it took
        print(
            f"affmotion: {'error' if failed else 'warning'}: {line} after {result.iterations} Newton steps",
            file=sys.stderr,
        )
    if not args.quiet:
        _report(outcome, where, args.rigid, messages_stream(args))
    return 1 if failed else 0


def _length(value: float, unit: str | None) -> str:
    """A length as the fit's messages give it: millimetres for markers (read in metres), else the file's unit."""
    return f"{1e3 * value:.3g} mm" if unit == "m" else f"{value:.3g} (the file's length unit)"


def _report(outcome: FitOutcome, where: str, rigid: bool, out: IO[str]) -> None:
    """The fit's summary: its weights, its noise level and each marker's residual, in units."""
    result, unit = outcome.result, outcome.length_unit
    print(
        f"fitted {len(outcome.labels)} markers over {result.times.size} frames: λ = {result.smoothing:.3g}, "
        f"μ = {result.energy:.3g}, {result.dof:.1f} effective degrees of freedom, "
        f"noise ≈ {_length(result.noise, unit)} per coordinate",
        file=out,
    )
    if rigid:
        print("residuals of the rigidified motion written:", file=out)
    for label, rms in zip(outcome.labels, outcome.residual_rms):
        print(f"  {label:>16}  residual RMS {_length(rms, unit)}", file=out)
    print(f"motion written to {where}" + (" (rigidified)" if rigid else ""), file=out)
