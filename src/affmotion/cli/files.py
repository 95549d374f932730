"""``affmotion export`` (files for other tools), ``sample`` (per-frame matrices) and ``convert`` (keyframe files)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .._validation import check_positive_int
from ..errors import InputError
from ..io import Scene, check_not_input, frame_times, load_motion_with_info, sample_text, save_keyframes
from ..io.bvh import load_bvh, read_bvh
from ..model.keyframes import Keyframes
from .drawing import keyframes_for, shape_for
from .options import KEYS_HELP, add_figure_options, add_reading_options
from .stdio import (
    check_suffix,
    file_paths,
    is_stdio,
    load_motion_or_stdin,
    load_scene_or_stdin,
    messages_stream,
    write_pieces,
    write_text,
)

_EXPORT_DESCRIPTION = (
    "Write the motion moving its object to a file other tools open, the kind chosen by the suffix: "
    ".3dm: the sweep of every curve of the object (or of --profile) as exact NURBS surfaces, a 3D object's "
    "mesh at --count instants, and exact point trajectories (needs affmotion[rhino]); .obj/.ply/.stl: the "
    "sweep or the object at sampled instants as a mesh; .usda/.usdc/.usd: the object under a time-sampled "
    "affine transform, the exact sweeps (NurbsPatch) and trajectories (NurbsCurves) (needs affmotion[usd]); "
    ".glb/.gltf: a node animation of the affine motion (needs affmotion[gltf]). Conventions: the motion's "
    "parameter t is time (glTF seconds = --time-scale * t; USD time code = 24 * --time-scale * t, 24 time codes "
    "a second, samples at --fps), every keyframe time is a "
    "sample; the input is --up z (default) or y and in --units (default m); glTF is converted to Y-up metres, "
    ".3dm to Z-up, USD keeps the input's axes and says so."
)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``export``, ``sample`` and ``convert`` subcommands."""
    _add_export_parser(sub)
    _add_sample_parser(sub)
    _add_convert_parser(sub)
    _add_blender_addon_parser(sub)


def _add_export_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export for other tools: .3dm (exact NURBS), .obj/.ply/.stl, .usda/.usdc/.usd, .glb/.gltf",
        description=_EXPORT_DESCRIPTION,
    )
    add_figure_options(p, "motion file", title=False)  # no file kind shows a title
    p.add_argument(
        "--content",
        choices=("sweep", "frames"),
        default=None,
        help="for meshes: the swept surfaces or the object at --count instants "
        "(default: the sweep when the object has curves or --profile is given, else the frames)",
    )
    p.add_argument("--profile", metavar="FILE", help="JSON curves to sweep instead of the object's own curves")
    p.add_argument("--count", type=int, default=9, help="instants for the moving mesh (default 9)")
    p.add_argument(
        "--fps",
        type=float,
        default=24.0,
        help="samples per second for USD and glTF (default 24); USD keeps 24 time codes a second at any --fps",
    )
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
    add_reading_options(p)
    p.set_defaults(run=_command_sample)


def _add_convert_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="convert keyframes (.json, .npy, .npz, .csv or stdin), or an animation (.glb/.gltf, .usda/.usdc/.usd, "
        ".bvh), to .json, .npy or .npz",
        description="Read keyframes in any format affmotion reads and write them as a keyframe file. NumPy files "
        "cannot hold test vectors, weights, test points, masses or a shape (.npy no times either): writing one "
        "that would drop them is refused without --force. Animations become keyframes at their sample times: "
        "glTF (.glb/.gltf): the world matrix of the node --node (composed through its parents; default: the one "
        "animated node with no animated node below it), converted from glTF's Y-up metres to --up and --units, "
        "t = seconds / --time-scale; USD (.usda/.usdc/.usd): the world transform of the prim --prim at its time "
        "samples, t = time code / timeCodesPerSecond / --time-scale, converted from the stage's upAxis and "
        "metersPerUnit to --up and --units; BVH (.bvh): the world transforms of the joint --joint at its frames, "
        "t = frame index * Frame Time: the file's own joint frames (OFFSET, then the rotations in the CHANNELS "
        "order, degrees, intrinsic), rigid to rounding (optimize --rigid takes them), lengths in the file's units. "
        "Where a file animates several nodes or prims and none is named, the message lists them.",
    )
    p.add_argument(
        "keyframes", metavar="KEYS", help=KEYS_HELP + "; or an animation: .glb, .gltf, .usda, .usdc, .usd, .bvh"
    )
    p.add_argument("-o", "--output", required=True, help="file to write: .json, .npy or .npz (- for JSON on stdout)")
    p.add_argument("--force", action="store_true", help="write a NumPy file even where it drops what it cannot hold")
    p.add_argument("--node", metavar="NAME", help="glTF: the node whose world matrices become the keyframes")
    p.add_argument("--animation", metavar="NAME", help="glTF: which animation, where the file has several")
    p.add_argument(
        "--prim", metavar="PATH", help="USD: the prim (/path/to/it) whose world transforms become the keyframes"
    )
    p.add_argument("--joint", metavar="NAME", help="BVH: the joint whose world transforms become the keyframes")
    p.add_argument(
        "--every", type=int, metavar="N", help="animations: keep every N-th frame or sample, from the first (default 1)"
    )
    p.add_argument(
        "--up", choices=("z", "y"), default=None, help="glTF, USD: the axis pointing up in the keyframes (default z)"
    )
    p.add_argument(
        "--units",
        choices=("m", "cm", "mm", "km", "in", "ft"),
        default=None,
        help="glTF, USD: the keyframes' length unit (default m)",
    )
    p.add_argument(
        "--time-scale", type=float, default=None, metavar="SECONDS", help="glTF, USD: seconds per unit of t (default 1)"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no messages")
    add_reading_options(p)
    p.set_defaults(run=_command_convert)


def _add_blender_addon_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "blender-addon",
        help="write the Blender add-on (least-distortion motion on the selected object; import motion files)",
        description="Write the affmotion add-on for Blender 4.2 and later as a zip. Install it in Blender with "
        "Edit > Preferences > Add-ons > Install from Disk. It runs affmotion (Blender's Python -m affmotion where "
        "affmotion is installed there, else affmotion on the PATH, else the command in its preferences): Object > "
        "Animation > affmotion: least-distortion motion replaces the active object's transform keyframes by the "
        "least-distortion motion through them, keyed at every frame; File > Import > affmotion motion imports a "
        "motion file sampled at the scene's frame rate and sets the scene's frame range.",
    )
    p.add_argument("-o", "--output", required=True, metavar="ZIP", help="the zip to write (.zip)")
    p.add_argument("-q", "--quiet", action="store_true", help="no messages")
    p.set_defaults(run=_command_blender_addon)


def _command_blender_addon(args: argparse.Namespace) -> int:
    from ..blender import write_addon

    check_suffix(args.output, (".zip",), "the Blender add-on")
    path = write_addon(args.output)
    if not args.quiet:
        print(f"Blender add-on written to {path}; install it with Edit > Preferences > Add-ons > Install from Disk")
    return 0


def _command_export(args: argparse.Namespace) -> int:
    from ..export import export_file, load_profiles

    inputs = [args.motion] + ([args.keyframes] if args.keyframes else []) + ([args.profile] if args.profile else [])
    check_not_input(args.output, inputs)
    motion, info = load_motion_with_info(args.motion, allow_unknown_fields=args.allow_unknown_fields)
    scene, _, times = keyframes_for(args, info)
    mode = "rigid" if args.rigid else args.mode
    path = export_file(
        motion,
        shape_for(args, scene, motion.dim),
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
    if not args.quiet:
        print(f"exported to {path}")
    return 0


def _command_sample(args: argparse.Namespace) -> int:
    if is_stdio(args.output):
        suffix = f".{args.format or 'csv'}"
    else:
        suffix = Path(args.output).suffix.lower()
        if suffix not in (".csv", ".json"):
            raise InputError(f"cannot write samples as {suffix or 'a file without suffix'}: use .csv or .json")
        if args.format is not None and suffix != f".{args.format}":
            raise InputError(f"--format {args.format} but the output {args.output} is {suffix}")
        check_not_input(args.output, file_paths(args.motion))
    motion, _ = load_motion_or_stdin(args.motion, args)
    fps = 30.0 if args.fps is None and args.count is None else args.fps
    _, times = frame_times(motion.domain, fps, count=args.count)
    if args.rigid:
        from ..model.rigid_projection import rigidify

        motion = rigidify(motion)
    # Evaluated chunk by chunk as the text is written: `sample -o - | head` gets its first line at once.
    where = write_pieces(args.output, sample_text(times, motion, suffix), file_paths(args.motion))
    if not args.quiet:
        print(f"{times.size} frames written to {where}", file=messages_stream(args))
    return 0


# The options of each kind of animation file convert reads: suffixes -> (kind, its options).
_ANIMATION_OPTIONS = {
    ".glb": ("glTF", ("node", "animation", "every", "up", "units", "time_scale")),
    ".gltf": ("glTF", ("node", "animation", "every", "up", "units", "time_scale")),
    ".usda": ("USD", ("prim", "every", "up", "units", "time_scale")),
    ".usdc": ("USD", ("prim", "every", "up", "units", "time_scale")),
    ".usd": ("USD", ("prim", "every", "up", "units", "time_scale")),
    ".bvh": ("BVH", ("joint", "every")),
}
_ALL_ANIMATION_OPTIONS = ("node", "animation", "prim", "joint", "every", "up", "units", "time_scale")


def _refuse_options(args: argparse.Namespace, allowed: tuple[str, ...], what: str) -> None:
    """InputError naming the first option given that the input does not take, and the files that take it."""
    for name in _ALL_ANIMATION_OPTIONS:
        if name not in allowed and getattr(args, name) is not None:
            flag = "--" + name.replace("_", "-")
            kinds = dict.fromkeys(kind for kind, options in _ANIMATION_OPTIONS.values() if name in options)
            raise InputError(f"{flag} is for {' and '.join(kinds)} files, not for {what} ({args.keyframes})")


def _convert_input(args: argparse.Namespace) -> Scene | Keyframes:
    """The keyframes to write: a keyframe file's (or standard input's), or an animation's sampled transforms."""
    suffix = "" if is_stdio(args.keyframes) else Path(args.keyframes).suffix.lower()
    if suffix not in _ANIMATION_OPTIONS:
        _refuse_options(args, (), "a keyframe file")
        return load_scene_or_stdin(args.keyframes, args)
    kind, allowed = _ANIMATION_OPTIONS[suffix]
    _refuse_options(args, allowed, f"a {kind} file")
    every = 1 if args.every is None else check_positive_int(args.every, "--every", minimum=1)
    frame = {"up": args.up or "z", "units": args.units or "m", "time_scale": args.time_scale or 1.0, "every": every}
    if args.time_scale is not None and not args.time_scale > 0:
        raise InputError(f"--time-scale: expected a positive number of seconds, got {args.time_scale}")
    if kind == "glTF":
        from ..io.gltf_animation import read_gltf

        return read_gltf(args.keyframes, args.node, animation=args.animation, **frame)
    if kind == "USD":
        from ..io.usd_animation import read_usd

        return read_usd(args.keyframes, args.prim, **frame)
    if args.joint is None:
        data = load_bvh(args.keyframes)
        raise InputError(
            f"{args.keyframes}: a BVH file holds joints; say which with --joint NAME "
            f"(it has {len(data.joints)}: {', '.join(data.joints)})"
        )
    return read_bvh(args.keyframes, args.joint, every=every)


def _command_convert(args: argparse.Namespace) -> int:
    inputs = file_paths(args.keyframes)
    if is_stdio(args.output):
        from ..io import keyframes_to_json

        write_text(args.output, keyframes_to_json(_convert_input(args)), inputs)
        return 0
    check_suffix(args.output, (".json", ".npy", ".npz"), "keyframes")
    check_not_input(args.output, inputs)
    scene = _convert_input(args)
    from ..io import dropped_by

    lost = dropped_by(scene, Path(args.output).suffix)
    path = save_keyframes(scene, args.output, inputs=inputs, force=args.force)
    if lost:
        print(
            f"affmotion: warning: {args.output} does not hold the {', '.join(lost)} (dropped, --force)", file=sys.stderr
        )
    if not args.quiet:
        count = len(scene) if isinstance(scene, Keyframes) else len(scene.keyframes)
        print(f"{count} keyframes written to {path}")
    return 0
