"""Option groups that several subcommands share: reading files, the method of ``optimize``, fitting, figures.

``batch`` takes the method options of ``optimize`` and the options of ``fit``
from here too, so that a task's options are spelled, checked and documented
alike in the single-file command and in the batch.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..solve.pipeline import DEFAULT_MAX_ITER, DEFAULT_TARGET_RATIO, INSERTIONS, REFINEMENTS
from ..tasks import END_CONDITIONS, LENGTH_UNITS, RIGIDITIES, TIMES

KEYS_HELP = "keyframe file: .json, .npy, .npz or .csv (t, m00, m01, …); - reads standard input"


def add_reading_options(p: argparse.ArgumentParser, default: Any = argparse.SUPPRESS) -> None:
    """``--allow-unknown-fields``."""
    # On the main parser (default False) and on each subcommand that reads files (no default of its own,
    # so that the option counts before the subcommand as after it).
    p.add_argument(
        "--allow-unknown-fields",
        action="store_true",
        default=default,
        help="ignore fields of keyframe and motion files that this version does not know (default: refuse them)",
    )


def add_debug_option(p: argparse.ArgumentParser, default: Any = argparse.SUPPRESS) -> None:
    """``--debug``."""
    # As --allow-unknown-fields: a default on the main parser only, so that the subcommand's does not overwrite it.
    p.add_argument("--debug", action="store_true", default=default, help="show the full traceback of an error")


def add_method_options(p: argparse.ArgumentParser) -> None:
    """How ``optimize`` (``compare``, ``batch --task optimize``) makes the motion: :class:`affmotion.tasks.OptimizeOptions`."""
    g = p.add_argument_group("method")
    g.add_argument(
        "--rigidity",
        choices=RIGIDITIES,
        default="rstar",
        help="rigidity measure: r = first derivatives (paper eq. 12), rstar = second (eq. 13; default)",
    )
    g.add_argument(
        "--energy",
        type=parse_weights,
        action="append",
        metavar="W[,W...]",
        help="after the rigidity, add the energy of the test points with these weights, raised in turn (eq. 14); "
        "comma-separated or repeated: --energy 0.1,1 or --energy 0.1 --energy 1",
    )
    g.add_argument(
        "--degree",
        type=int,
        default=3,
        help="odd degree of the interpolating start (two keyframes: the Bézier degree); default 3",
    )
    g.add_argument("--times", choices=TIMES, help="keyframe parameters when the file gives none (default uniform)")
    g.add_argument(
        "--bc",
        choices=END_CONDITIONS,
        default="natural",
        help="end conditions of the interpolating start (default natural)",
    )
    g.add_argument(
        "--refine",
        choices=REFINEMENTS,
        default="uniform",
        help="where knots go: uniform, adaptive (equal shares of distortion), maximum (paper's rule), none",
    )
    g.add_argument(
        "--knots-per-interval",
        type=int,
        metavar="K",
        help="rounds of refinement, one knot into every keyframe interval each; given, it fixes the knots "
        "(default 1, then the rounds of --target-ratio auto)",
    )
    g.add_argument(
        "--insert",
        choices=INSERTIONS,
        default="all",
        help="all: a round's knots together (linear cost); one: a knot at a time (paper, small inputs)",
    )
    g.add_argument(
        "--elevate",
        type=int,
        metavar="E",
        help="degrees to add after the knots (default 0; with --target-ratio at most 2, while the target is missed)",
    )
    _add_refinement_options(g)


def _add_refinement_options(g: argparse._ArgumentGroup) -> None:
    """Newton's budget and the certificate-driven refinement."""
    g.add_argument(
        "--max-iter",
        type=int,
        default=DEFAULT_MAX_ITER,
        help=f"Newton steps per stage at most (default {DEFAULT_MAX_ITER})",
    )
    g.add_argument(
        "--target-ratio",
        type=_target_ratio,
        metavar="R",
        help="refine where the certificate says until value / lower bound <= R, or the budget is spent; "
        f"auto (default): {DEFAULT_TARGET_RATIO:g} unless --knots-per-interval is given; none: the knots alone",
    )
    g.add_argument(
        "--max-knots", type=int, metavar="K", help="knot budget of --target-ratio (default 6 per keyframe interval)"
    )


def _target_ratio(text: str) -> float | str:
    """--target-ratio: a number, auto or none."""
    if text in ("auto", "none"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, auto or none, got {text!r}") from None


def parse_weights(text: str) -> list[float]:
    """The energy weights of one --energy: numbers separated by commas."""
    try:
        return [float(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def add_rigid_option(p: argparse.ArgumentParser) -> None:
    """``--rigid`` of ``optimize`` (and of ``batch --task optimize``)."""
    p.add_argument(
        "--rigid",
        action="store_true",
        help="rigid keyframes: a smooth, nearly rigid quintic motion (R* + smoothness) whose rigid projection is "
        'the animation; the file\'s info["rigid_motion"] defines and measures it (affmotion.solve.rigid_mode)',
    )


def add_fit_options(p: argparse.ArgumentParser) -> None:
    """The options of ``fit`` that say how to fit (``batch --task fit`` takes them too): :class:`affmotion.tasks.FitOptions`."""
    p.add_argument("--markers", nargs="+", metavar="LABEL", help="the markers of the body (default all in the file)")
    p.add_argument("--joint", metavar="NAME", help="BVH: the joint whose global poses to fit")
    p.add_argument(
        "--smoothing",
        default="gcv",
        metavar="gcv|VALUE|noise=SIGMA",
        help="the rigidity's weight λ: by cross-validation (default), given, or from the noise level (metres)",
    )
    p.add_argument("--knots", default="auto", metavar="auto|N", help="uniform knot spans: chosen (default) or N")
    p.add_argument("--degree", type=int, default=3, help="spline degree (default 3)")
    p.add_argument("--rigid", action="store_true", help="write the rigidified fit (its nearest spline)")
    p.add_argument(
        "--offsets",
        choices=("auto", "none"),
        default="auto",
        help="markers' soft-tissue offsets beside the motion: where cross-validation finds they help (default), never",
    )
    p.add_argument(
        "--units",
        choices=LENGTH_UNITS,
        help="the length unit of the markers' coordinates. Marker CSV: without --units they are taken to be in "
        "metres (a CSV file cannot say its unit). C3D: the file's POINT:UNITS rules; --units must agree with it "
        "(refused otherwise), or gives the unit of a file that names none (default mm). Either way the fit is "
        "made in metres: residuals are reported in mm, noise=SIGMA is in metres",
    )


def add_figure_options(p: argparse.ArgumentParser, motion_help: str, *, title: bool = True) -> None:
    """The motion, output, keyframes, shape and (``title``) title of ``snapshot``, ``animate`` and ``export``."""
    p.add_argument("motion", help=motion_help)
    p.add_argument("-o", "--output", required=True, help="file to write")
    p.add_argument("--keyframes", metavar="KEYS", help="keyframe file: highlights the keyframes and gives the shape")
    p.add_argument("--shape", help="a named shape to draw instead (see affmotion.model.shapes.Shape.names())")
    if title:
        p.add_argument("--title", help="figure title")
    add_reading_options(p)


def add_picture_options(p: argparse.ArgumentParser, dpi: str) -> None:
    """--size and --dpi of the figure subcommands (plot, snapshot, animate)."""
    p.add_argument(
        "--size",
        type=float,
        nargs=2,
        metavar=("W", "H"),
        help="width and height in inches (default: after the picture); the file is exactly W·dpi × H·dpi pixels",
    )
    p.add_argument("--dpi", type=float, help=f"pixels per inch (default {dpi})")
