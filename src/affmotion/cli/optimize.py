"""``affmotion optimize`` (a motion through keyframes) and ``affmotion compare`` (it against the baselines)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..analysis.reports import keyframe_error, stage_table
from ..errors import InputError
from ..io import Scene, check_not_input, json_text
from ..tasks import OptimizeOptions, OptimizeOutcome, run_optimize, stage_count
from .options import KEYS_HELP, add_method_options, add_reading_options, add_rigid_option
from .progress import newton_progress
from .stdio import check_output, check_suffix, file_paths, is_stdio, load_scene_or_stdin, messages_stream, write_text


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``optimize`` and ``compare`` subcommands."""
    _add_optimize_parser(sub)
    _add_compare_parser(sub)


def _add_optimize_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "optimize",
        help="optimise a motion through keyframes",
        description="Interpolate the keyframes, refine and minimise the distortion; write the motion as JSON.",
    )
    p.add_argument("keyframes", metavar="KEYS", help=KEYS_HELP)
    p.add_argument(
        "-o", "--output", required=True, metavar="MOTION.json", help="motion file to write (- for standard output)"
    )
    add_method_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success (warnings still go to stderr)")
    p.add_argument(
        "--json",
        action="store_true",
        help="print a JSON report: output, converged, ratio, target_reached, warnings, keyframe_error, stages, …",
    )
    p.add_argument(
        "--strict", action="store_true", help="exit with 1 when a Newton stage did not converge (the motion is written)"
    )
    add_rigid_option(p)
    add_reading_options(p)
    p.set_defaults(run=_command_optimize)


def _add_compare_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare the optimised motion with the baselines",
        description="One table: distortion measures and evaluation speed of the optimised motion and of "
        "componentwise, polar (Shoemake–Duff) and matrix-log (Alexa) interpolation.",
    )
    p.add_argument("keyframes", metavar="KEYS", help=KEYS_HELP)
    p.add_argument("--markdown", metavar="FILE", help="also write the table as Markdown (- for standard output only)")
    p.add_argument("--json", action="store_true", help="print the table as JSON (Comparison.to_dict)")
    p.add_argument("-q", "--quiet", action="store_true", help="print no table (only --markdown and --json write it)")
    add_method_options(p)
    add_reading_options(p)
    p.set_defaults(run=_command_compare)


def _command_optimize(args: argparse.Namespace) -> int:
    if is_stdio(args.output) and args.json:
        raise InputError("--json and -o - both write to standard output; give -o a file name")
    check_suffix(args.output, (".json",), "a motion")
    inputs = file_paths(args.keyframes)
    check_output(args.output, inputs)
    options = OptimizeOptions.from_namespace(args)
    scene = load_scene_or_stdin(args.keyframes, args)
    with newton_progress(args, stage_count(scene.keyframes, options)) as progress:
        outcome = run_optimize(scene, options, on_iteration=progress)
    where = write_text(args.output, outcome.motion_json(), inputs)
    failed = args.strict and not outcome.converged
    for line in outcome.warnings:  # on stderr even with --quiet: the user must not take the motion for an optimum
        print(f"affmotion: {'error' if failed else 'warning'}: {line}", file=sys.stderr)
    if args.json:
        print(json_text(_json_report(outcome, scene, where)))
    elif not args.quiet:
        _print_summary(outcome, scene, where, messages_stream(args))
    return 1 if failed else 0


def _json_report(outcome: OptimizeOutcome, scene: Scene, where: str) -> dict[str, Any]:
    """What ``optimize --json`` prints: where the motion went, how it converged, and the file's ``info``."""
    result = outcome.result
    return {
        "output": where,
        "converged": result.converged,
        "ratio": outcome.info["ratio"],
        "target_reached": result.target_reached,
        "warnings": list(outcome.warnings),
        "keyframe_error": keyframe_error(result, scene.keyframes),
        "keyframe_times": result.times.tolist(),
        **outcome.info,
    }


def _print_summary(outcome: OptimizeOutcome, scene: Scene, where: str, out: Any) -> None:
    """What ``optimize`` prints: the stage table, how closely the keyframes are met, where the motion went."""
    print(stage_table(outcome.result.stages, ""), file=out)
    print(
        f"keyframes met to {keyframe_error(outcome.result, scene.keyframes):.1e}; motion written to {where}", file=out
    )
    rigid = outcome.info.get("rigid_motion")
    if rigid is not None:
        print(
            f"rigid motion (polar factor): keyframes met to {rigid['keyframe_error']:.1e}, ∫|ω̇|² = "
            f"{rigid['angular_acceleration_energy']:.6g}; before it max |AᵀA − I| = "
            f"{rigid['deviation_from_rigid']:.1e}",
            file=out,
        )


def _command_compare(args: argparse.Namespace) -> int:
    from ..analysis.comparison import compare

    markdown_out = args.markdown is not None and is_stdio(args.markdown)
    if markdown_out and args.json:
        raise InputError("--json and --markdown - both write to standard output; give --markdown a file name")
    inputs = file_paths(args.keyframes)
    if args.markdown and not markdown_out:
        check_not_input(args.markdown, inputs)
    options = OptimizeOptions.from_namespace(args)
    scene = load_scene_or_stdin(args.keyframes, args)
    keywords = options.solver_keywords(scene)
    table = compare(scene.keyframes, objective=options.objective(scene), **keywords)
    if args.json:
        print(json_text(table.to_dict()))
    elif not markdown_out and not args.quiet:
        print(table)
    if args.markdown:
        where = write_text(args.markdown, table.to_markdown() + "\n", inputs)
        if not markdown_out and not args.quiet:
            print(f"table written to {where}", file=sys.stderr if args.json else sys.stdout)
    return 0
