"""The commands that run programs of their own: ``examples``, ``demo``, ``batch`` (Dask) and ``edit`` (a web page)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import sys
from collections.abc import Callable
from pathlib import Path

from .. import batch, examples
from ..errors import InputError
from ..io import Scene, check_not_input, keyframes_to_json, load_scene, save_keyframes
from .options import add_fit_options, add_method_options, add_reading_options, add_rigid_option
from .progress import batch_progress
from .stdio import check_suffix, file_paths, is_stdio, load_scene_or_stdin, write_text

_BATCH_DESCRIPTION = (
    "Run one task on every input on a Dask cluster (a local one of -j worker processes, one thread "
    "each, unless --scheduler names a running one) and write one output per input into OUTDIR, with "
    f"{batch.REPORT_JSON} and {batch.REPORT_MARKDOWN}. Inputs whose output is complete and was made from the same bytes "
    "with the same options are skipped (--force recomputes). A bad input does not stop the batch; the exit code "
    f"is 0 when every input is ok, 1 when any failed or did not converge, 2 for bad usage. Needs {batch.INSTALL_HINT}."
)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``examples``, ``demo``, ``batch`` and ``edit`` subcommands."""
    _add_examples_parser(sub)
    _add_demo_parser(sub)
    _add_batch_parser(sub)
    _add_edit_parser(sub)


def _add_examples_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "examples",
        help="list the built-in examples, or write one's keyframes",
        description="List the built-in examples (the paper's FIG. 1-7); with NAME -o KEYS.json write that example's "
        "keyframes, with their times, shape and test points, as a keyframe file (- for standard output).",
    )
    p.add_argument("name", nargs="?", metavar="NAME", help="the example whose keyframes to write (with -o)")
    p.add_argument(
        "-o", "--output", metavar="KEYS.json", help="keyframe file to write (.json, .npy, .npz; - for stdout)"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="with -o: no message")
    p.set_defaults(run=_command_examples)


def _add_demo_parser(sub: argparse._SubParsersAction) -> None:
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


def _add_batch_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="run a task (optimize, fit) over many files, here or on a Dask cluster",
        description=_BATCH_DESCRIPTION,
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="files or globs ('lib/**/*.json': expanded here too)")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder for the outputs and the report")
    p.add_argument(
        "--task", choices=tuple(batch.TASKS), default="optimize", help="what to do with each file (default optimize)"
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
    p.add_argument(
        "--timeout",
        type=float,
        default=batch.DEFAULT_TIMEOUT,
        metavar="SECONDS",
        help="seconds one input may take; past it the input fails (each input runs in a process apart from its "
        "worker, so a reader that crashes or stalls costs that input only; default %(default)g)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress and no summary")
    add_reading_options(p)
    _add_task_options(p)
    p.set_defaults(run=_command_batch)


def _add_optimize_task_options(p: argparse.ArgumentParser) -> None:
    add_method_options(p)
    add_rigid_option(p)
    add_reading_options(p, default=False)


# The options each batch task takes: those of its single-file command.
_TASK_OPTIONS: dict[str, Callable[[argparse.ArgumentParser], None]] = {
    "optimize": _add_optimize_task_options,
    "fit": add_fit_options,
}


def _task_actions(task: str) -> list[argparse.Action]:
    """The options of one batch task, as its single-file command declares them."""
    scratch = argparse.ArgumentParser(add_help=False)
    _TASK_OPTIONS[task](scratch)
    return [action for action in scratch._actions if action.option_strings]


def _add_task_options(parser: argparse.ArgumentParser) -> None:
    """Every task's options on the ``batch`` parser, a group per task; an option two tasks share is added once.

    None has a default here (an option not given is absent from the parsed
    arguments: the task's options object has the defaults), so that an option
    given for another task than ``--task`` is seen (:func:`_check_task_options`).
    """
    for task in batch.TASKS.values():
        group = parser.add_argument_group(f"--task {task.name} (the options of affmotion {task.name})")
        for action in _task_actions(task.name):
            if any(s in parser._option_string_actions for s in action.option_strings):
                continue  # the same option of an earlier task
            action.default = argparse.SUPPRESS
            group._add_action(action)


def _check_task_options(args: argparse.Namespace) -> None:
    """Refuse (usage error) an option of another task than ``--task``: the task would silently ignore it."""
    own = {action.dest for action in _task_actions(args.task)} | {"allow_unknown_fields"}  # that one: every reader's
    for task in batch.TASKS:
        for action in _task_actions(task):
            if action.dest not in own and hasattr(args, action.dest):
                raise InputError(
                    f"batch: {action.option_strings[-1]} is an option of --task {task}; "
                    f"--task {args.task} does not take it"
                )


def _add_edit_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "edit",
        help="edit keyframes in the browser, the motion re-optimised as you drag",
        description="Serve a local web page that shows the keyframes and the least-distortion motion through them; "
        "dragging a keyframe's handles re-optimises the motion at once. Saving writes only the -o file and files "
        "below the working directory, never the keyframe file. Every change is autosaved to a recovery file "
        "(OUT.recovery.json next to -o, else KEYS.recovery.json in the working directory); Ctrl-C saves "
        "the unsaved edits there (and the motion to -o) before exiting, and --resume continues them. "
        "Needs affmotion[editor] (aiohttp).",
    )
    p.add_argument(
        "keyframes", metavar="KEYS", help="keyframe file (.json, .npy, .npz or .csv), or - for standard input"
    )
    p.add_argument("-o", "--output", metavar="MOTION.json", help="motion file the page's save button writes")
    p.add_argument("--port", type=int, default=0, help="port to listen on (default: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: %(default)s, this machine only)")
    p.add_argument("--no-browser", action="store_true", help="only print the address; do not open a browser")
    p.add_argument(
        "--resume", action="store_true", help="continue the edits kept in the recovery file of an earlier session"
    )
    p.add_argument("--knots-per-interval", type=int, default=3, help="knots in every keyframe interval (default: 3)")
    p.add_argument(
        "--rigidity", choices=("r", "rstar"), default="rstar", help="r = R (eq. 12), rstar = R* (eq. 13; default)"
    )
    p.add_argument("--energy", type=float, default=0.0, help="weight of the test points' energy (default: 0)")
    p.add_argument(
        "-q", "--quiet", action="store_true", help="print nothing, not even the address (the browser opens it)"
    )
    add_reading_options(p)
    p.set_defaults(run=_command_edit)


def _command_examples(args: argparse.Namespace) -> int:
    if args.name is None and args.output is None:
        if not args.quiet:
            for name in examples.names():
                print(f"{name}  {examples.get(name).title}")
        return 0
    if args.name is None or args.output is None:
        raise InputError("affmotion examples NAME -o KEYS.json writes one example's keyframes: give both")
    if args.name not in examples.names():
        raise InputError(f"unknown example {args.name!r}; the built-in ones are {', '.join(examples.names())}")
    scene = _example_scene(args.name)
    if is_stdio(args.output):
        write_text(args.output, keyframes_to_json(scene), [])
        return 0
    path = save_keyframes(scene, args.output)
    if not args.quiet:
        print(f"{args.name}: {len(scene.keyframes)} keyframes written to {path}")
    return 0


def _command_demo(args: argparse.Namespace) -> int:
    from ..demo import run as run_demo

    run_demo(
        args.output,
        args.examples or None,
        animate=args.animate,
        export=not args.no_export,
        quiet=args.quiet,
        force=args.force,
    )
    return 0


def _example_scene(name: str) -> Scene:
    """An example's keyframes as a keyframe file holds them: with their times, test vectors, test points and shape."""
    ex = examples.get(name)
    keys = ex.keyframes
    if keys.times is None:  # the parameters the example's optimisation uses (uniform unless it says otherwise)
        keys = keys.with_times(ex.options.get("times", "uniform"))
    rigidity = ex.objective
    return Scene(
        keys,
        test_vectors=getattr(rigidity, "test_vectors", None),
        weights=getattr(rigidity, "weights", None),
        test_points=ex.options.get("energy_points"),
        shape=ex.shape,
    )


def _command_batch(args: argparse.Namespace) -> int:
    if is_stdio(args.output):
        raise InputError("affmotion batch writes a folder of outputs: give -o a folder name, not -")
    if args.retries < 0:
        raise InputError(f"--retries: expected a number >= 0, got {args.retries}")
    task = batch.TASKS[args.task]
    _check_task_options(args)
    task.check_available()
    options = task.options_from_args(args)
    progress = batch_progress(args)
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
            timeout=args.timeout,
            **dataclasses.asdict(options),
        )
    finally:
        if progress is not None:
            progress.close()
        if client is not None:
            client.close()
    if report.left_out:  # on standard error even with --quiet: inputs the user named were not run
        shown = ", ".join(report.left_out[:4]) + (
            f" and {len(report.left_out) - 4} more" if len(report.left_out) > 4 else ""
        )
        print(
            f"affmotion batch: left out {len(report.left_out)} inputs in the output folder {args.output} named like "
            f"its outputs or reports (an output is never taken for an input): {shown}",
            file=sys.stderr,
        )
    if progress is not None and progress.use_bar:  # the bar is gone: say which failed
        for entry in report.entries:
            if entry.status != "ok":
                print(f"{entry.input}: {entry.error}", file=sys.stderr)
    if not args.quiet:
        counts = report.counts()
        print(
            f"{len(report.entries)} inputs: {counts['ok']} ok, {counts['unconverged']} unconverged, "
            f"{counts['failed']} failed ({counts['skipped']} kept from an earlier run) in {report.seconds:.1f} s; "
            f"report in {Path(args.output) / batch.REPORT_MARKDOWN}"
        )
    return report.exit_code


def _command_edit(args: argparse.Namespace) -> int:
    from ..editor import Editor
    from ..editor.protocol import recovery_path
    from ..editor.server import aiohttp_modules
    from ..editor.server import run as serve

    aiohttp_modules()  # "needs aiohttp: pip install 'affmotion[editor]'" before any work
    if args.output is not None:
        if is_stdio(args.output):
            raise InputError("affmotion edit writes its motion file when asked: give -o a file name, not -")
        check_suffix(args.output, (".json",), "a motion")
        check_not_input(args.output, file_paths(args.keyframes))
    if args.port is not None and not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0..65535, got {args.port}")
    source = None if is_stdio(args.keyframes) else args.keyframes
    recovery = recovery_path(args.output, source, Path.cwd())
    if args.resume:
        if not recovery.exists():
            raise InputError(
                f"--resume: there is no recovery file {recovery} (it is removed when a session ends saved)"
            )
        scene = load_scene(recovery, allow_unknown_fields=args.allow_unknown_fields)
    else:
        if recovery.exists():
            raise InputError(
                f"{recovery} holds the unsaved edits of an earlier session: --resume continues them; "
                "delete the file to start afresh"
            )
        scene = load_scene_or_stdin(args.keyframes, args)
    editor = Editor(
        scene,
        source=source,
        output=args.output,
        knots_per_interval=args.knots_per_interval,
        order=1 if args.rigidity == "r" else 2,
        energy=args.energy,
        recovery=recovery,
    )
    if args.resume:
        editor.saved_keys = None  # the recovered edits are not saved anywhere else yet
        if not args.quiet:
            print(f"affmotion edit: resuming the edits in {recovery}", flush=True, file=sys.stderr)
    with contextlib.redirect_stdout(io.StringIO()) if args.quiet else contextlib.nullcontext():
        serve(editor, host=args.host, port=args.port or 0, open_browser=not args.no_browser)
    return 0
