"""The ``affmotion`` command: a thin layer over the library.

``main(argv)`` returns the exit code: 0 on success, 2 for bad usage or input,
1 for a computation that failed (or, with ``--strict``, did not converge),
130 when interrupted (Ctrl-C). Errors print one line without a traceback
(``--debug``, before or after the subcommand, shows it). A file argument
``-`` is standard input (keyframes, motions) or standard output (``-o -``);
the messages then go to standard error.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from .. import examples
from .._version import __version__
from ..analysis.reports import keyframe_error, motion_info, stage_table
from ..errors import ComputationError, InputError
from ..io import (
    Scene,
    check_not_input,
    frame_times,
    load_motion_with_info,
    load_scene,
    motion_to_json,
    read_motion_with_info,
    read_scene,
    samples_to_text,
    save_keyframes,
    write_atomic,
)
from ..objectives.base import Objective
from ..objectives.rigidity import Rigidity
from ..solve.pipeline import INSERTIONS, REFINEMENTS, DistortionResult, NewtonProgress, minimize_distortion

__all__ = ["build_parser", "main"]

# The file name that means standard input or output.
STDIO = "-"
# The progress display appears only after this many seconds: quick runs never show it.
_PROGRESS_DELAY = 0.5
_PROGRESS_INTERVAL = 0.1  # seconds between redraws at most (tqdm's mininterval)
# Subcommands whose output format comes from the file name: no `-o -` for them.
_NAMED_OUTPUT_ONLY = ("plot", "snapshot", "animate", "export", "demo")


# --- standard input and output ----------------------------------------------------------


def _is_stdio(path: Any) -> bool:
    return str(path) == STDIO


def _files(*paths: Any) -> list[str]:
    """The paths that name files (not standard input or output, not None): what an output must not replace."""
    return [str(p) for p in paths if p is not None and not _is_stdio(p)]


def _messages(args: argparse.Namespace) -> IO[str]:
    """Where the human messages go: standard error when standard output carries the data."""
    return sys.stderr if _is_stdio(getattr(args, "output", None)) else sys.stdout


def _load_scene(path: str, args: argparse.Namespace) -> Scene:
    if _is_stdio(path):
        return read_scene(sys.stdin.buffer.read(), allow_unknown_fields=args.allow_unknown_fields)
    return load_scene(path, allow_unknown_fields=args.allow_unknown_fields)


def _load_motion_with_info(path: str, args: argparse.Namespace):
    if _is_stdio(path):
        return read_motion_with_info(sys.stdin.buffer.read(), allow_unknown_fields=args.allow_unknown_fields)
    return load_motion_with_info(path, allow_unknown_fields=args.allow_unknown_fields)


def _write_text(path: str, text: str, inputs: list[str]) -> str:
    """Write ``text`` to the file ``path`` atomically, or to standard output for ``-``; say where it went."""
    if _is_stdio(path):
        sys.stdout.write(text)
        sys.stdout.flush()
        return "standard output"
    check_not_input(path, inputs)
    write_atomic(path, text, inputs=inputs)
    return str(path)


def _check_suffix(path: str, allowed: tuple[str, ...], what: str) -> None:
    """Refuse, before any work, an output whose suffix names a format this subcommand cannot write."""
    if _is_stdio(path):
        return
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise InputError(
            f"Cannot write {what} as {suffix or 'a file without suffix'} ({path}): use {' or '.join(allowed)}, "
            "or - for standard output."
        )


# --- progress and convergence -----------------------------------------------------------


def _on_terminal(stream: Any) -> bool:
    """Whether ``stream`` is a terminal someone watches (not a log file or pipe)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


def _progress_wanted(args: argparse.Namespace, stream: Any) -> bool:
    """A live display only for a person at a terminal, and not with --quiet or --json."""
    return not args.quiet and not args.json and _on_terminal(stream)


class _Progress:
    """The live display of ``optimize`` on a terminal (tqdm): stage, Newton step, value, gradient norm, time left.

    One bar per Newton stage, over its budget of steps; the time left is
    tqdm's, from the measured time per step, so it bounds the stage from above
    (Newton usually stops before the budget). It appears only after
    ``_PROGRESS_DELAY`` seconds, so quick runs never show it.
    """

    def __init__(self, stages: int, stream: IO[str]) -> None:
        self.stages, self.stream = stages, stream
        self.current: tuple[str, int] | None = None
        self.bar: Any = None

    def _open(self, step: NewtonProgress) -> Any:
        from tqdm import tqdm  # here, not at the top: `affmotion --help` stays fast

        run = f" ({step.run} run)" if step.run else ""
        # A terminal that reports no size (a bare pseudo-terminal) gets a fixed one, or tqdm draws nothing.
        width = _terminal_width(self.stream)
        return tqdm(
            total=step.max_iter,
            desc=f"stage {step.stage}/{max(self.stages, step.stage)}{run}: {step.action}",
            file=self.stream,
            delay=_PROGRESS_DELAY,
            mininterval=_PROGRESS_INTERVAL,
            leave=False,
            ncols=None if width else 160,
            nrows=None if width else 20,
            dynamic_ncols=bool(width),
            unit="step",
            bar_format="{desc} | Newton {n_fmt}/{total_fmt} {bar:10} {elapsed}, up to {remaining} left, "
            "{rate_inv_fmt}{postfix}",
        )

    def __call__(self, step: NewtonProgress) -> None:
        key = (step.run, step.stage)
        if key != self.current:
            # A bar per stage (not tqdm's reset, which draws at once): a stage shorter than the delay stays silent.
            self.close()
            self.current, self.bar = key, self._open(step)
        self.bar.set_postfix_str(f"value {step.value:.10g}, |gradient| {step.gradient_norm:.1e}", refresh=False)
        self.bar.update(step.iteration - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _terminal_width(stream: Any) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):  # no file descriptor (a test's stand-in), or not a terminal
        return 0


@contextlib.contextmanager
def _progress(args: argparse.Namespace, stages: int) -> Iterator[_Progress | None]:
    """The progress display (or None where it is not wanted), closed however the run ends."""
    if not _progress_wanted(args, sys.stderr):
        yield None
        return
    display = _Progress(stages, sys.stderr)
    try:
        yield display
    finally:
        display.close()


def _convergence_warnings(result: DistortionResult, budget: int) -> list[str]:
    """One sentence per stage whose Newton iteration did not converge, naming the stage."""
    lines = []
    for number, stage in enumerate(result.stages, 1):
        if stage.converged:
            continue
        hint = " (raise --max-iter)" if stage.iterations >= budget else ""
        lines.append(
            f"stage {number} ({stage.action}) did not converge: {stage.message or 'stopped'} after "
            f"{stage.iterations} Newton steps{hint}; the motion meets the keyframes but its distortion may "
            "not be minimal"
        )
    return lines


# --- shared option groups ---------------------------------------------------------------


def _add_method_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("method")
    g.add_argument(
        "--rigidity",
        choices=("r", "rstar"),
        default="rstar",
        help="rigidity measure: r = first derivatives (paper eq. 12), rstar = second (eq. 13; default)",
    )
    g.add_argument(
        "--energy",
        type=_weights,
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
    g.add_argument(
        "--times",
        choices=("uniform", "chord", "centripetal"),
        help="keyframe parameters when the file gives none (default uniform)",
    )
    g.add_argument(
        "--bc",
        choices=("natural", "not-a-knot", "clamped"),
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
        default=1,
        metavar="K",
        help="rounds of refinement, one knot into every keyframe interval each (default 1)",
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
    g.add_argument("--max-iter", type=int, default=50, help="Newton steps per stage at most (default 50)")
    g.add_argument(
        "--target-ratio",
        type=float,
        metavar="R",
        help="refine where the certificate says until value / lower bound <= R (e.g. 1.01), or the budget is spent",
    )
    g.add_argument(
        "--max-knots", type=int, metavar="K", help="knot budget of --target-ratio (default 6 per keyframe interval)"
    )


def _weights(text: str) -> list[float]:
    """The energy weights of one --energy: numbers separated by commas."""
    try:
        return [float(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def _objective(args: argparse.Namespace, scene: Scene) -> Objective:
    return Rigidity(scene.test_vectors, scene.weights, order=1 if args.rigidity == "r" else 2)


def _method_options(args: argparse.Namespace, scene: Scene) -> dict[str, Any]:
    options: dict[str, Any] = dict(
        degree=args.degree,
        bc=args.bc,
        refine=args.refine,
        knots_per_interval=args.knots_per_interval,
        insert=args.insert,
        elevate=args.elevate,
        max_iter=args.max_iter,
        target_ratio=args.target_ratio,
        max_knots=args.max_knots,
    )
    if args.times is not None:
        if scene.keyframes.times is not None:
            raise InputError("--times given, but the keyframe file has its own times")
        options["times"] = args.times
    if args.energy:
        options["energy"] = [w for group in args.energy for w in group]
        if scene.test_points is not None:
            options["energy_points"] = scene.test_points
            options["energy_masses"] = scene.masses
    return options


def _stage_count(keys, options: dict[str, Any]) -> int:
    if len(keys) == 2:
        rounds = max(options["degree"] - 1, 0)
    else:
        rounds = 0 if options["refine"] == "none" else options["knots_per_interval"]
        if options["insert"] == "one":
            rounds *= len(keys) - 1
    # A target adds rounds nobody can count beforehand: the bar then counts the planned ones.
    return 1 + rounds + (options["elevate"] or 0) + len(options.get("energy", []))


# --- commands ---------------------------------------------------------------------------


def _optimize(
    args: argparse.Namespace, scene: Scene, options: dict[str, Any], on_iteration: Any = None
) -> tuple[DistortionResult, dict[str, Any]]:
    """The motion of one keyframe file as ``optimize`` makes it, and its file's ``info`` (``batch`` runs it too).

    ``options`` are ``_method_options(args, scene)``; ``args`` carries the
    method options and ``rigid``.
    """
    if args.rigid and args.rigidity != "rstar":
        raise InputError("--rigid minimises R* with the smoothness; drop --rigidity")
    objective = None if args.rigid else _objective(args, scene)
    result = minimize_distortion(scene.keyframes, objective, on_iteration=on_iteration, rigid=args.rigid, **options)
    recorded = {k: v for k, v in options.items() if k not in ("energy_points", "energy_masses")}
    info = motion_info(result, {**recorded, "rigid": True} if args.rigid else recorded)
    if args.rigid:
        from ..analysis.reports import rigid_motion_info

        info["rigid_motion"] = rigid_motion_info(result)
    return result, info


def _command_optimize(args: argparse.Namespace) -> int:
    if _is_stdio(args.output) and args.json:
        raise InputError("--json and -o - both write to standard output; give -o a file name")
    _check_suffix(args.output, (".json",), "a motion")
    inputs = _files(args.keyframes)
    if not _is_stdio(args.output):
        check_not_input(args.output, inputs)
    scene = _load_scene(args.keyframes, args)
    options = _method_options(args, scene)
    stages = 3 if args.rigid else _stage_count(scene.keyframes, options)
    with _progress(args, stages) as progress:
        result, info = _optimize(args, scene, options, on_iteration=progress)
    where = _write_text(args.output, motion_to_json(result.motion, info, keyframe_times=result.times), inputs)
    warnings = _convergence_warnings(result, args.max_iter)
    failed = args.strict and not result.converged
    for line in warnings:  # on stderr even with --quiet: the user must not take the motion for an optimum
        print(f"affmotion: {'error' if failed else 'warning'}: {line}", file=sys.stderr)
    error = keyframe_error(result, scene.keyframes)
    if args.json:
        report = {
            "output": where,
            "converged": result.converged,
            "ratio": info["ratio"],
            "target_reached": result.target_reached,
            "warnings": warnings,
            "keyframe_error": error,
            "keyframe_times": result.times.tolist(),
            **info,
        }
        print(json.dumps(report, indent=1))
    elif not args.quiet:
        out = _messages(args)
        print(stage_table(result.stages, ""), file=out)
        print(f"keyframes met to {error:.1e}; motion written to {where}", file=out)
        if args.rigid:
            rigid = info["rigid_motion"]
            print(
                f"rigid motion (polar factor): keyframes met to {rigid['keyframe_error']:.1e}, ∫|ω̇|² = "
                f"{rigid['angular_acceleration_energy']:.6g}; before it max |AᵀA − I| = "
                f"{rigid['deviation_from_rigid']:.1e}",
                file=out,
            )
    return 1 if failed else 0


def _command_compare(args: argparse.Namespace) -> int:
    from ..analysis.comparison import compare

    markdown_out = args.markdown is not None and _is_stdio(args.markdown)
    if markdown_out and args.json:
        raise InputError("--json and --markdown - both write to standard output; give --markdown a file name")
    inputs = _files(args.keyframes)
    if args.markdown and not markdown_out:
        check_not_input(args.markdown, inputs)
    scene = _load_scene(args.keyframes, args)
    options = _method_options(args, scene)
    table = compare(scene.keyframes, objective=_objective(args, scene), **options)
    if args.json:
        print(json.dumps(table.to_dict(), indent=1, default=_json_value))
    elif not markdown_out:
        print(table)
    if args.markdown:
        where = _write_text(args.markdown, table.to_markdown() + "\n", inputs)
        if not markdown_out:
            print(f"table written to {where}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _json_value(value: Any) -> Any:
    """What json cannot write itself: NumPy numbers and arrays; anything else as its repr."""
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return repr(value)


def _command_convert(args: argparse.Namespace) -> int:
    inputs = _files(args.keyframes)
    if _is_stdio(args.output):
        from ..io import keyframes_to_json

        scene = _load_scene(args.keyframes, args)
        _write_text(args.output, keyframes_to_json(scene), inputs)
        return 0
    _check_suffix(args.output, (".json", ".npy", ".npz"), "keyframes")
    check_not_input(args.output, inputs)
    scene = _load_scene(args.keyframes, args)
    from ..io import dropped_by

    lost = dropped_by(scene, Path(args.output).suffix)
    path = save_keyframes(scene, args.output, inputs=inputs, force=args.force)
    if lost:
        print(
            f"affmotion: warning: {args.output} does not hold the {', '.join(lost)} (dropped, --force)", file=sys.stderr
        )
    print(f"{len(scene.keyframes)} keyframes written to {path}")
    return 0


def _keyframes_for(args: argparse.Namespace, info: dict[str, Any]):
    """The keyframes (with their times) to mark in a figure, and the shape to draw."""
    scene = (
        load_scene(args.keyframes, allow_unknown_fields=args.allow_unknown_fields)
        if getattr(args, "keyframes", None)
        else None
    )
    times = None
    if "keyframe_times" in info:
        times = np.asarray(info["keyframe_times"], dtype=float)
    keys = None
    if scene is not None:
        keys = scene.keyframes
        if keys.times is None and times is not None and times.size == len(keys):
            keys = keys.with_times(times)
        times = keys.times if keys.times is not None else times
    return scene, keys, times


def _shape_for(args: argparse.Namespace, scene: Scene | None, dim: int):
    from ..model.shapes import Shape

    if getattr(args, "shape", None):
        shape = Shape.primitive(args.shape)
    elif scene is not None and scene.shape is not None:
        shape = scene.shape
    else:
        shape = Shape.primitive("letter_k" if dim == 2 else "cube")
    if shape.dim != dim:
        raise InputError(f"the shape is {shape.dim}D but the motion is {dim}D")
    return shape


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
        from ..plotting.residuals import residuals_figure

        fits = [info.get("fit") for info in infos]
        if any(f is None for f in fits):
            missing = args.motions[[f is None for f in fits].index(True)]
            raise InputError(f"--residuals: {missing} was not made by affmotion fit (its info has no fit)")
        figure = residuals_figure(fits, list(motions), title=args.title, size=args.size, dpi=args.dpi)
        _save_picture(figure, args)
        print(f"figure written to {args.output}")
        return 0
    scene, keys, times = _keyframes_for(args, infos[0])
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
    figure = inner_products_figure(
        motions,
        times=times,
        test_vectors=scene.test_vectors if scene else None,
        title=args.title or "Inner products of the test vectors",
        size=args.size,
        dpi=args.dpi,
    )
    _save_picture(figure, args)
    print(f"figure written to {args.output}")
    return 0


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
    scene, keys, times = _keyframes_for(args, info)
    figure = snapshot_figure(
        motion,
        _shape_for(args, scene, motion.dim),
        keyframes=keys,
        times=times,
        count=args.count,
        title=args.title,
        size=args.size,
        dpi=args.dpi,
    )
    _save_picture(figure, args)
    print(f"figure written to {args.output}")
    return 0


def _command_animate(args: argparse.Namespace) -> int:
    from ..plotting import animate

    check_not_input(args.output, [args.motion] + ([args.keyframes] if args.keyframes else []))
    motion, info = load_motion_with_info(args.motion, allow_unknown_fields=args.allow_unknown_fields)
    scene, keys, times = _keyframes_for(args, info)
    animate(
        motion,
        _shape_for(args, scene, motion.dim),
        args.output,
        keyframes=keys,
        times=times,
        fps=args.fps,
        duration=args.duration,
        title=args.title,
        size=args.size,
        dpi=args.dpi,
    )
    print(f"animation written to {args.output}")
    return 0


def _command_export(args: argparse.Namespace) -> int:
    from ..export import export_file, load_profiles

    inputs = [args.motion] + ([args.keyframes] if args.keyframes else []) + ([args.profile] if args.profile else [])
    check_not_input(args.output, inputs)
    motion, info = load_motion_with_info(args.motion, allow_unknown_fields=args.allow_unknown_fields)
    scene, _, times = _keyframes_for(args, info)
    mode = "rigid" if args.rigid else args.mode
    path = export_file(
        motion,
        _shape_for(args, scene, motion.dim),
        args.output,
        content=args.content,
        profile=load_profiles(args.profile) if args.profile else None,
        fps=args.fps,
        mode=mode,
        time_scale=args.time_scale,
        keyframe_times=times,
        up=args.up,
        units=args.units,
        count=args.count,
        info=info,
        inputs=inputs,
    )
    print(f"exported to {path}")
    return 0


def _command_sample(args: argparse.Namespace) -> int:
    if _is_stdio(args.output):
        suffix = f".{args.format or 'csv'}"
    else:
        suffix = Path(args.output).suffix.lower()
        if suffix not in (".csv", ".json"):
            raise InputError(f"cannot write samples as {suffix or 'a file without suffix'}: use .csv or .json")
        if args.format is not None and suffix != f".{args.format}":
            raise InputError(f"--format {args.format} but the output {args.output} is {suffix}")
        check_not_input(args.output, _files(args.motion))
    motion, _ = _load_motion_with_info(args.motion, args)
    fps = 30.0 if args.fps is None and args.count is None else args.fps
    _, times = frame_times(motion.domain, fps, count=args.count)
    if args.rigid:
        from ..model.rigid_projection import rigidify

        motion = rigidify(motion)
    where = _write_text(args.output, samples_to_text(times, motion(times), suffix), _files(args.motion))
    print(f"{times.size} frames written to {where}", file=_messages(args))
    return 0


def _command_batch(args: argparse.Namespace) -> int:
    from .. import batch

    if _is_stdio(args.output):
        raise InputError("affmotion batch writes a folder of outputs: give -o a folder name, not -")
    if args.retries < 0:
        raise InputError(f"--retries: expected a number >= 0, got {args.retries}")
    task = batch.TASKS[args.task]
    task.check_available()
    progress = (
        None
        if args.quiet
        else batch.Progress(sys.stderr if _on_terminal(sys.stderr) else sys.stdout, bar=_on_terminal(sys.stderr))
    )
    client = batch.connect(args.scheduler) if args.scheduler else None
    try:
        report = batch.run(
            args.inputs,
            args.task,
            args.output,
            client,
            workers=args.workers,
            retries=args.retries,
            force=args.force,
            chunk=args.chunk,
            progress=progress,
            **task.options_from_args(args),
        )
    finally:
        if progress is not None:
            progress.close()
        if client is not None:
            client.close()
    counts = report.counts()
    if progress is not None and progress.use_bar:  # the bar is gone: say which failed
        for entry in report.entries:
            if entry.status != "ok":
                print(f"{entry.input}: {entry.error}", file=sys.stderr)
    if not args.quiet:
        print(
            f"{len(report.entries)} inputs: {counts['ok']} ok, {counts['unconverged']} unconverged, "
            f"{counts['failed']} failed ({counts['skipped']} kept from an earlier run) in {report.seconds:.1f} s; "
            f"report in {Path(args.output) / batch.REPORT_MARKDOWN}"
        )
    return report.exit_code


def _command_edit(args: argparse.Namespace) -> int:
    from ..editor import Editor
    from ..editor.server import aiohttp_modules, run

    aiohttp_modules()  # "needs aiohttp: pip install 'affmotion[editor]'" before any work
    if args.output is not None:
        _check_suffix(args.output, (".json",), "a motion")
        check_not_input(args.output, _files(args.keyframes))
    if args.port is not None and not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0..65535, got {args.port}")
    scene = load_scene(args.keyframes, allow_unknown_fields=args.allow_unknown_fields)
    editor = Editor(
        scene,
        source=args.keyframes,
        output=args.output,
        knots_per_interval=args.knots_per_interval,
        order=1 if args.rigidity == "r" else 2,
        energy=args.energy,
    )
    run(editor, host=args.host, port=args.port or 0, open_browser=not args.no_browser)
    return 0


def _fit(args: argparse.Namespace, data_path: str) -> tuple[Any, Any, dict[str, Any], list[str]]:
    """The fit of one data file as ``fit`` makes it: (result, motion to write, its file's ``info``, labels).

    ``batch --task fit`` runs it too.
    """
    from ..fitting import fit, fit_markers, rigid_spline
    from ..io.mocap import load_markers, read_bvh

    smoothing = _fit_smoothing(args.smoothing)
    knots: Any = "auto" if args.knots == "auto" else _fit_knots(args.knots)
    options = {"smoothing": smoothing, "knots": knots, "degree": args.degree}
    if Path(data_path).suffix.lower() == ".bvh":
        if args.joint is None:
            raise InputError(f"{data_path}: a BVH file holds joints; say which with --joint NAME")
        if args.markers:
            raise InputError("--markers picks markers of a .c3d or .csv file; for a BVH file give --joint")
        result = fit(read_bvh(data_path, args.joint), **options)
        labels = [f"test point {k}" for k in range(result.body.shape[0])]
    else:
        if args.joint is not None:
            raise InputError(f"--joint is for BVH files; {data_path} holds markers (pick them with --markers)")
        data = load_markers(data_path, args.markers)
        result = fit_markers(data.markers, data.times, **options)
        labels = list(data.labels)
    motion = rigid_spline(result) if args.rigid else result.motion
    residuals = [[None if not np.isfinite(x) else float(x) for x in row] for row in result.residuals]
    info = {
        "fit": {
            **result.to_dict(),
            "source": str(data_path),
            "labels": labels,
            "options": {"smoothing": args.smoothing, "knots": args.knots, "degree": args.degree, "rigid": args.rigid},
            "times": result.times.tolist(),
            "residuals": residuals,
        },
        "converged": result.converged,
    }
    return result, motion, info, labels


def _command_fit(args: argparse.Namespace) -> int:
    _check_suffix(args.output, (".json",), "a motion")
    inputs = _files(args.data)
    if not _is_stdio(args.output):
        check_not_input(args.output, inputs)
    result, motion, info, labels = _fit(args, args.data)
    where = _write_text(args.output, motion_to_json(motion, info), inputs)
    failed = args.strict and not result.converged
    if not result.converged:
        print(
            f"affmotion: {'error' if failed else 'warning'}: the fit did not converge: {result.message} "
            f"after {result.iterations} Newton steps",
            file=sys.stderr,
        )
    if not args.quiet:
        out = _messages(args)
        print(
            f"fitted {len(labels)} markers over {result.times.size} frames: λ = {result.smoothing:.3g}, "
            f"μ = {result.energy:.3g}, {result.dof:.1f} effective degrees of freedom, "
            f"noise ≈ {result.noise:.3g} per coordinate",
            file=out,
        )
        for label, rms in zip(labels, result.residual_rms):
            print(f"  {label:>16}  residual RMS {rms:.3g}", file=out)
        print(f"motion written to {where}" + (" (rigidified)" if args.rigid else ""), file=out)
    return 1 if failed else 0


def _fit_smoothing(text: str) -> Any:
    """--smoothing: gcv, a number (λ) or noise=σ."""
    if text == "gcv":
        return "gcv"
    try:
        if text.startswith("noise="):
            return {"noise": float(text[len("noise=") :])}
        return float(text)
    except ValueError:
        raise InputError(f"--smoothing {text!r}: expected gcv, a number (λ) or noise=SIGMA") from None


def _fit_knots(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise InputError(f"--knots {text!r}: expected auto or a number of knot spans") from None


def _command_examples(args: argparse.Namespace) -> int:
    for name in examples.names():
        print(f"{name}  {examples.get(name).title}")
    return 0


def _command_demo(args: argparse.Namespace) -> int:
    from ..demo import run

    run(
        args.output,
        args.examples or None,
        animate=args.animate,
        export=not args.no_export,
        quiet=args.quiet,
        force=args.force,
    )
    return 0


# --- the parser -------------------------------------------------------------------------


def _add_reading_options(p: argparse.ArgumentParser, default: Any = argparse.SUPPRESS) -> None:
    # On the main parser (default False) and on each subcommand that reads files (no default of its own,
    # so that the option counts before the subcommand as after it).
    p.add_argument(
        "--allow-unknown-fields",
        action="store_true",
        default=default,
        help="ignore fields of keyframe and motion files that this version does not know (default: refuse them)",
    )


def _add_figure_options(p: argparse.ArgumentParser, motion_help: str) -> None:
    p.add_argument("motion", help=motion_help)
    p.add_argument("-o", "--output", required=True, help="file to write")
    p.add_argument("--keyframes", metavar="KEYS", help="keyframe file: highlights the keyframes and gives the shape")
    p.add_argument("--shape", help="a named shape to draw instead (see affmotion.model.shapes.Shape.names())")
    p.add_argument("--title", help="figure title")
    _add_reading_options(p)


def _add_picture_options(p: argparse.ArgumentParser, dpi: str) -> None:
    """--size and --dpi of the figure subcommands (plot, snapshot, animate)."""
    p.add_argument(
        "--size",
        type=float,
        nargs=2,
        metavar=("W", "H"),
        help="width and height in inches (default: after the picture); the file is exactly W·dpi × H·dpi pixels",
    )
    p.add_argument("--dpi", type=float, help=f"pixels per inch (default {dpi})")


_KEYS_HELP = "keyframe file: .json, .npy, .npz or .csv (t, m00, m01, …); - reads standard input"


def _add_optimize_parser(sub: argparse._SubParsersAction) -> None:
    """The ``optimize`` subcommand."""
    p = sub.add_parser(
        "optimize",
        help="optimise a motion through keyframes",
        description="Interpolate the keyframes, refine and minimise the distortion; write the motion as JSON.",
    )
    p.add_argument("keyframes", metavar="KEYS", help=_KEYS_HELP)
    p.add_argument(
        "-o", "--output", required=True, metavar="MOTION.json", help="motion file to write (- for standard output)"
    )
    _add_method_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success (warnings still go to stderr)")
    p.add_argument(
        "--json",
        action="store_true",
        help="print a JSON report: output, converged, ratio, target_reached, warnings, keyframe_error, stages, …",
    )
    p.add_argument(
        "--strict", action="store_true", help="exit with 1 when a Newton stage did not converge (the motion is written)"
    )
    _add_rigid_option(p)
    _add_reading_options(p)
    p.set_defaults(run=_command_optimize)


def _add_rigid_option(p: argparse.ArgumentParser) -> None:
    """``--rigid`` of ``optimize`` (and of ``batch --task optimize``)."""
    p.add_argument(
        "--rigid",
        action="store_true",
        help="rigid keyframes: a smooth, nearly rigid quintic motion (R* + smoothness) whose rigid projection is "
        'the animation; the file\'s info["rigid_motion"] defines and measures it (affmotion.solve.rigid_mode)',
    )


def _add_compare_parser(sub: argparse._SubParsersAction) -> None:
    """The ``compare`` subcommand."""
    p = sub.add_parser(
        "compare",
        help="compare the optimised motion with the baselines",
        description="One table: distortion measures and evaluation speed of the optimised motion and of "
        "componentwise, polar (Shoemake–Duff) and matrix-log (Alexa) interpolation.",
    )
    p.add_argument("keyframes", metavar="KEYS", help=_KEYS_HELP)
    p.add_argument("--markdown", metavar="FILE", help="also write the table as Markdown (- for standard output only)")
    p.add_argument("--json", action="store_true", help="print the table as JSON (Comparison.to_dict)")
    _add_method_options(p)
    _add_reading_options(p)
    p.set_defaults(run=_command_compare)


def _add_plot_parser(sub: argparse._SubParsersAction) -> None:
    """The ``plot`` subcommand."""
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
    _add_picture_options(p, "150")
    _add_reading_options(p)
    p.set_defaults(run=_command_plot)


def _add_snapshot_parser(sub: argparse._SubParsersAction) -> None:
    """The ``snapshot`` subcommand."""
    p = sub.add_parser("snapshot", help="the object at several instants along its path (paper style)")
    _add_figure_options(p, "motion file")
    p.add_argument("--count", type=int, default=9, help="instants to draw (default 9)")
    _add_picture_options(p, "150")
    p.set_defaults(run=_command_snapshot)


def _add_animate_parser(sub: argparse._SubParsersAction) -> None:
    """The ``animate`` subcommand."""
    p = sub.add_parser("animate", help="an animation of the object moving (.gif, or .mp4 with affmotion[mp4])")
    _add_figure_options(p, "motion file")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24; a GIF at most 50)")
    p.add_argument("--duration", type=float, default=4.0, help="seconds (default 4)")
    _add_picture_options(p, "80: 6 inches are 480 pixels")
    p.set_defaults(run=_command_animate)


def _add_export_parser(sub: argparse._SubParsersAction) -> None:
    """The ``export`` subcommand."""
    p = sub.add_parser(
        "export",
        help="export for other tools: .3dm (exact NURBS), .obj/.ply/.stl, .usda/.usdc/.usd, .glb/.gltf",
        description="Write the motion moving its object to a file other tools open, the kind chosen by the suffix: "
        ".3dm: the sweep of every curve of the object (or of --profile) as exact NURBS surfaces, a 3D object's "
        "mesh at --count instants, and exact point trajectories (needs affmotion[rhino]); .obj/.ply/.stl: the "
        "sweep or the object at sampled instants as a mesh; .usda/.usdc/.usd: the object under a time-sampled "
        "affine transform, the exact sweeps (NurbsPatch) and trajectories (NurbsCurves) (needs affmotion[usd]); "
        ".glb/.gltf: a node animation of the affine motion (needs affmotion[gltf]). Conventions: the motion's "
        "parameter t is time (USD time code = t; glTF seconds = --time-scale * t), every keyframe time is a "
        "sample; the input is --up z (default) or y and in --units (default m); glTF is converted to Y-up metres, "
        ".3dm to Z-up, USD keeps the input's axes and says so.",
    )
    _add_figure_options(p, "motion file")
    p.add_argument(
        "--content",
        choices=("sweep", "frames"),
        default=None,
        help="for meshes: the swept surfaces or the object at --count instants "
        "(default: the sweep when the object has curves or --profile is given, else the frames)",
    )
    p.add_argument("--profile", metavar="FILE", help="JSON curves to sweep instead of the object's own curves")
    p.add_argument("--count", type=int, default=9, help="instants for the moving mesh (default 9)")
    p.add_argument("--fps", type=float, default=24.0, help="samples per second for USD and glTF (default 24)")
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="seconds per unit of the motion's parameter (default 1)",
    )
    p.add_argument("--up", choices=("z", "y"), default="z", help="the axis pointing up in the input (default z)")
    p.add_argument(
        "--units", choices=("m", "cm", "mm", "km", "in", "ft"), default="m", help="the input's length unit (default m)"
    )
    p.add_argument(
        "--mode",
        choices=("affine", "rigid"),
        default="affine",
        help="USD and glTF: the affine motion itself (default) or the rigidified motion",
    )
    p.add_argument("--rigid", action="store_true", help="the same as --mode rigid (kept for old scripts)")
    p.set_defaults(run=_command_export)


def _add_sample_parser(sub: argparse._SubParsersAction) -> None:
    """The ``sample`` subcommand."""
    p = sub.add_parser("sample", help="write per-frame homogeneous matrices as CSV or JSON")
    p.add_argument("motion", help="motion file (- reads standard input)")
    p.add_argument("-o", "--output", required=True, help="file to write: .csv or .json (- for standard output)")
    p.add_argument("--format", choices=("csv", "json"), help="for -o -: what to write (default csv)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--fps", type=float, help="frames per unit of the parameter, from the start (default 30)")
    how.add_argument("--count", type=int, help="this many frames, evenly spaced, ends included")
    p.add_argument(
        "--rigid", action="store_true", help="sample the motion's rigid projection (the polar factor; optimize --rigid)"
    )
    _add_reading_options(p)
    p.set_defaults(run=_command_sample)


def _add_convert_parser(sub: argparse._SubParsersAction) -> None:
    """The ``convert`` subcommand."""
    p = sub.add_parser(
        "convert",
        help="convert a keyframe file (.json, .npy, .npz, .csv or stdin) to .json, .npy or .npz",
        description="Read keyframes in any format affmotion reads and write them as a keyframe file. NumPy files "
        "cannot hold test vectors, weights, test points, masses or a shape (.npy no times either): writing one "
        "that would drop them is refused without --force.",
    )
    p.add_argument("keyframes", metavar="KEYS", help=_KEYS_HELP)
    p.add_argument("-o", "--output", required=True, help="file to write: .json, .npy or .npz (- for JSON on stdout)")
    p.add_argument("--force", action="store_true", help="write a NumPy file even where it drops what it cannot hold")
    _add_reading_options(p)
    p.set_defaults(run=_command_convert)


def _add_batch_parser(sub: argparse._SubParsersAction) -> None:
    """The ``batch`` subcommand."""
    from ..batch import INSTALL_HINT, REPORT_JSON, REPORT_MARKDOWN, TASKS, add_task_options

    p = sub.add_parser(
        "batch",
        help="run a task (optimize, fit) over many files, here or on a Dask cluster",
        description="Run one task on every input on a Dask cluster (a local one of -j worker processes, one thread "
        "each, unless --scheduler names a running one) and write one output per input into OUTDIR, with "
        f"{REPORT_JSON} and {REPORT_MARKDOWN}. Inputs whose output is complete and was made from the same bytes "
        "with the same options are skipped (--force recomputes). A bad input does not stop the batch; the exit code "
        f"is 0 when every input is ok, 1 when any failed or did not converge, 2 for bad usage. Needs {INSTALL_HINT}.",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="files or globs ('lib/**/*.json': expanded here too)")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder for the outputs and the report")
    p.add_argument(
        "--task", choices=tuple(TASKS), default="optimize", help="what to do with each file (default optimize)"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("-j", "--workers", type=int, metavar="N", help="local worker processes (default: the cores)")
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://host:8786) instead of a local cluster"
    )
    p.add_argument(
        "--retries",
        type=int,
        default=2,
        metavar="K",
        help="Dask's retries of a task; on a local cluster also the reruns of a task whose worker died (default 2)",
    )
    p.add_argument("--force", action="store_true", help="recompute inputs whose output is already complete")
    p.add_argument(
        "--chunk",
        type=int,
        metavar="N",
        help="files per Dask task (default: about 8 tasks per worker, 16 files at most)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress and no summary")
    _add_reading_options(p)
    add_task_options(p)
    p.set_defaults(run=_command_batch)


def _add_edit_parser(sub: argparse._SubParsersAction) -> None:
    """The ``edit`` subcommand."""
    p = sub.add_parser(
        "edit",
        help="edit keyframes in the browser, the motion re-optimised as you drag",
        description="Serve a local web page that shows the keyframes and the least-distortion motion through them; "
        "dragging a keyframe's handles re-optimises the motion at once. Saving writes only the -o file and files "
        "below the working directory, never the keyframe file. Needs affmotion[editor] (aiohttp).",
    )
    p.add_argument("keyframes", metavar="KEYS", help="keyframe file (.json, .npy, .npz or .csv)")
    p.add_argument("-o", "--output", metavar="MOTION.json", help="motion file the page's save button writes")
    p.add_argument("--port", type=int, default=0, help="port to listen on (default: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: %(default)s, this machine only)")
    p.add_argument("--no-browser", action="store_true", help="only print the address; do not open a browser")
    p.add_argument("--knots-per-interval", type=int, default=3, help="knots in every keyframe interval (default: 3)")
    p.add_argument(
        "--rigidity", choices=("r", "rstar"), default="rstar", help="r = R (eq. 12), rstar = R* (eq. 13; default)"
    )
    p.add_argument("--energy", type=float, default=0.0, help="weight of the test points' energy (default: 0)")
    _add_reading_options(p)
    p.set_defaults(run=_command_edit)


def _add_fit_parser(sub: argparse._SubParsersAction) -> None:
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
    _add_fit_options(p)
    p.add_argument("--strict", action="store_true", help="exit 1 when the Newton iteration did not converge")
    p.add_argument("-q", "--quiet", action="store_true", help="no messages")
    _add_reading_options(p)
    p.set_defaults(run=_command_fit)


def _add_fit_options(p: argparse.ArgumentParser) -> None:
    """The options of ``fit`` that say how to fit (``batch --task fit`` takes them too)."""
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


def _add_examples_parser(sub: argparse._SubParsersAction) -> None:
    """The ``examples`` subcommand."""
    p = sub.add_parser("examples", help="list the built-in examples")
    p.set_defaults(run=_command_examples)


def _add_demo_parser(sub: argparse._SubParsersAction) -> None:
    """The ``demo`` subcommand."""
    p = sub.add_parser(
        "demo",
        help="optimise the built-in examples; write figures, motions and a summary",
        description="Run the whole pipeline on the built-in examples, print each stage's value next to the lower "
        "bound no interpolating motion can beat, and write figures, motions and a summary table.",
    )
    p.add_argument("examples", nargs="*", metavar="NAME", help="examples to run (default: all)")
    p.add_argument("-o", "--output", default="affmotion-demo", help="folder for the output (default: %(default)s)")
    p.add_argument(
        "--animate",
        nargs="*",
        default=["fig3", "fig4"],
        metavar="NAME",
        help="examples to animate as GIF (default: fig3 fig4)",
    )
    p.add_argument(
        "--no-export", action="store_true", help="skip the exports (.3dm sweep, OBJ meshes, USD and glTF animations)"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print only where the output went")
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite files in the folder that an earlier demo did not write (default: refuse)",
    )
    p.set_defaults(run=_command_demo)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``affmotion`` command."""
    parser = argparse.ArgumentParser(
        prog="affmotion",
        description="Smooth, low-distortion affine spline motions through keyframes (Hyun, Jüttler, Kim 2002).",
    )
    parser.add_argument("--version", action="version", version=f"affmotion {__version__}")
    _add_debug_option(parser, default=False)
    _add_reading_options(parser, default=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_optimize_parser(sub)
    _add_compare_parser(sub)
    _add_plot_parser(sub)
    _add_snapshot_parser(sub)
    _add_animate_parser(sub)
    _add_export_parser(sub)
    _add_sample_parser(sub)
    _add_convert_parser(sub)
    _add_fit_parser(sub)
    _add_examples_parser(sub)
    _add_demo_parser(sub)
    _add_batch_parser(sub)
    _add_edit_parser(sub)
    for subcommand in sub.choices.values():  # --debug before the subcommand or after it
        _add_debug_option(subcommand)
    return parser


def _add_debug_option(p: argparse.ArgumentParser, default: Any = argparse.SUPPRESS) -> None:
    # As --allow-unknown-fields: a default on the main parser only, so that the subcommand's does not overwrite it.
    p.add_argument("--debug", action="store_true", default=default, help="show the full traceback of an error")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    0 ok, 1 failed computation (or unconverged with ``--strict``), 2 bad usage
    or input, 130 interrupted (Ctrl-C), 141 standard output closed by its reader.
    """
    try:
        return _main(argv)
    except KeyboardInterrupt:  # before the arguments were parsed, or while the traceback of --debug printed
        print("affmotion: interrupted", file=sys.stderr)
        return 130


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
        if args.command in _NAMED_OUTPUT_ONLY and _is_stdio(getattr(args, "output", None)):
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
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as error:  # one line (a failure nobody foresaw too), the exit code by the error's type
        if args.debug:
            raise
        code, line = _error_line(error)
        print(line, file=sys.stderr)
        return code


def _error_line(error: BaseException) -> tuple[int, str]:
    """The exit code and the one line the command prints for an error (``affmotion batch`` reports the same line).

    2 and ``affmotion: error: …`` for unusable input (InputError, OSError,
    ImportError); 1 and ``affmotion: computation failed: …`` for anything else,
    naming the type of an error nobody foresaw.

    Examples
    --------
    >>> from affmotion import ComputationError, InputError
    >>> _error_line(InputError("keys.json: empty"))
    (2, 'affmotion: error: keys.json: empty')
    >>> _error_line(ZeroDivisionError("division by zero"))
    (1, 'affmotion: computation failed: ZeroDivisionError: division by zero')
    """
    if isinstance(error, (InputError, OSError, ImportError)):
        return 2, f"affmotion: error: {error}"
    if isinstance(error, ComputationError):
        return 1, f"affmotion: computation failed: {error}"
    return 1, f"affmotion: computation failed: {type(error).__name__}: {error}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
