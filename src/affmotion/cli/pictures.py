"""``affmotion plot`` (inner products or a fit's residuals), ``snapshot`` and ``animate``: figures of motions."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io import check_not_input, load_motion_with_info
from .drawing import keyframes_for, shape_for
from .options import add_figure_options, add_picture_options, add_reading_options


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``plot``, ``snapshot`` and ``animate`` subcommands."""
    _add_plot_parser(sub)
    _add_snapshot_parser(sub)
    _add_animate_parser(sub)


def _add_plot_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="plot the inner products of the test vectors (paper FIG. 1(d)–4)",
        description="Plot q_iᵀA(t)ᵀA(t)q_j over t for one or more motions, keyframe times marked.",
    )
    p.add_argument("motions", nargs="+", metavar="MOTION.json", help="motion files to overlay")
    p.add_argument("-o", "--output", required=True, help="figure file: .png, .svg or .pdf")
    p.add_argument("--keyframes", metavar="KEYS", help="keyframe file (test vectors, and needed for --baseline)")
    p.add_argument("--label", action="append", help="legend label of each motion, in order")
    p.add_argument(
        "--initial",
        action="store_true",
        help="overlay the initial C2 cubic interpolant of the keyframes (needs --keyframes)",
    )
    p.add_argument(
        "--baseline",
        action="append",
        choices=("componentwise", "polar", "matrix_log", "rotation_spline"),
        help="overlay a baseline interpolation of the keyframes (repeatable; needs --keyframes)",
    )
    p.add_argument("--title", help="figure title")
    p.add_argument(
        "--residuals", action="store_true", help="a fit's residuals per marker over time (motions from affmotion fit)"
    )
    add_picture_options(p, "150")
    add_reading_options(p)
    p.set_defaults(run=_command_plot)


def _add_snapshot_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("snapshot", help="the object at several instants along its path (paper style)")
    add_figure_options(p, "motion file")
    p.add_argument("--count", type=int, default=9, help="instants to draw (default 9)")
    add_picture_options(p, "150")
    p.set_defaults(run=_command_snapshot)


def _add_animate_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("animate", help="an animation of the object moving (.gif, or .mp4 with affmotion[mp4])")
    add_figure_options(p, "motion file")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24; a GIF at most 50)")
    p.add_argument("--duration", type=float, default=4.0, help="seconds (default 4)")
    add_picture_options(p, "80: 6 inches are 480 pixels")
    p.set_defaults(run=_command_animate)


def _command_plot(args: argparse.Namespace) -> int:
    from ..plotting import inner_products_figure

    inputs = list(args.motions) + ([args.keyframes] if args.keyframes else [])
    check_not_input(args.output, inputs)
    motions = {}
    labels = args.label or []
    infos = []
    for i, path in enumerate(args.motions):
        motion, info = load_motion_with_info(path, allow_unknown_fields=args.allow_unknown_fields)
        motions[labels[i] if i < len(labels) else Path(path).stem] = motion
        infos.append(info)
    if args.residuals:
        return _plot_residuals(args, motions, infos)
    scene, keys, times = keyframes_for(args, infos[0])
    motions.update(_reference_motions(args, keys, times))
    figure = inner_products_figure(
        motions,
        times=times,
        test_vectors=scene.test_vectors if scene else None,
        title=args.title or "Inner products of the test vectors",
        size=args.size,
        dpi=args.dpi,
    )
    _save_picture(figure, args)
    if not args.quiet:
        print(f"figure written to {args.output}")
    return 0


def _plot_residuals(args: argparse.Namespace, motions: dict[str, Any], infos: list[dict[str, Any]]) -> int:
    """``plot --residuals``: the residuals of the fits that made the motions."""
    from ..plotting.residuals import residuals_figure

    fits = [info.get("fit") for info in infos]
    if any(f is None for f in fits):
        missing = args.motions[[f is None for f in fits].index(True)]
        raise InputError(f"--residuals: {missing} was not made by affmotion fit (its info has no fit)")
    figure = residuals_figure(fits, list(motions), title=args.title, size=args.size, dpi=args.dpi)
    _save_picture(figure, args)
    if not args.quiet:
        print(f"figure written to {args.output}")
    return 0


def _reference_motions(args: argparse.Namespace, keys: Any, times: Any) -> dict[str, Any]:
    """The motions ``--initial`` and ``--baseline`` overlay, by legend label; a baseline that cannot be made is skipped."""
    motions = {}
    if args.initial:
        if keys is None:
            raise InputError("--initial needs --keyframes")
        from ..solve.interpolation import interpolate

        motions["initial (C2 interpolant)"] = interpolate(keys, times=times)
    if args.baseline:
        if keys is None:
            raise InputError("--baseline needs --keyframes")
        from ..analysis import baselines

        for name in args.baseline:
            try:
                motions[name] = getattr(baselines, name)(keys, times=times)
            except ValueError as error:
                print(f"affmotion: {name} baseline skipped: {error}", file=sys.stderr)
    return motions


def _save_picture(figure: Any, args: argparse.Namespace) -> None:
    """Save a figure as --dpi says (with --size, uncropped, so that the file has exactly that size), then close it."""
    import matplotlib.pyplot as plt

    from ..plotting import save_figure

    try:
        save_figure(figure, args.output, dpi=args.dpi, crop=args.size is None)
    finally:
        plt.close(figure)  # pyplot keeps its figures alive: a process that calls main() again would pile them up


def _command_snapshot(args: argparse.Namespace) -> int:
    from ..plotting import snapshot_figure

    check_not_input(args.output, [args.motion] + ([args.keyframes] if args.keyframes else []))
    motion, info = load_motion_with_info(args.motion, allow_unknown_fields=args.allow_unknown_fields)
    scene, keys, times = keyframes_for(args, info)
    figure = snapshot_figure(
        motion,
        shape_for(args, scene, motion.dim),
        keyframes=keys,
        times=times,
        count=args.count,
        title=args.title,
        size=args.size,
        dpi=args.dpi,
    )
    _save_picture(figure, args)
    if not args.quiet:
        print(f"figure written to {args.output}")
    return 0


def _command_animate(args: argparse.Namespace) -> int:
    from ..plotting import animate

    check_not_input(args.output, [args.motion] + ([args.keyframes] if args.keyframes else []))
    motion, info = load_motion_with_info(args.motion, allow_unknown_fields=args.allow_unknown_fields)
    scene, keys, times = keyframes_for(args, info)
    animate(
        motion,
        shape_for(args, scene, motion.dim),
        args.output,
        keyframes=keys,
        times=times,
        fps=args.fps,
        duration=args.duration,
        title=args.title,
        size=args.size,
        dpi=args.dpi,
    )
    if not args.quiet:
        print(f"animation written to {args.output}")
    return 0
