"""``affmotion fit``: a smooth, low-distortion motion fitted to marker trajectories or joint poses."""

from __future__ import annotations

import argparse
import sys

from ..tasks import FitOptions, run_fit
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
        out = messages_stream(args)
        print(
            f"fitted {len(outcome.labels)} markers over {result.times.size} frames: λ = {result.smoothing:.3g}, "
            f"μ = {result.energy:.3g}, {result.dof:.1f} effective degrees of freedom, "
            f"noise ≈ {result.noise:.3g} per coordinate",
            file=out,
        )
        for label, rms in zip(outcome.labels, result.residual_rms):
            print(f"  {label:>16}  residual RMS {rms:.3g}", file=out)
        print(f"motion written to {where}" + (" (rigidified)" if args.rigid else ""), file=out)
    return 1 if failed else 0
