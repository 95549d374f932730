"""The demo: the paper's experiments on the built-in examples, end to end (``affmotion demo``, ``make demo``).

For each example (:mod:`affmotion.examples`) :func:`run` minimises the
distortion, prints every stage's value next to the lower bound no
interpolating motion can beat, and writes into one folder:

- ``{name}-keyframes.json`` and ``{name}-motion.json``;
- ``{name}-inner-products.png`` (optimised, initial and — where the
  keyframes allow it — the polar baseline) and ``{name}-snapshot.png``;
- one file of each export kind (:func:`export_bundle`);
- ``{name}.gif`` for the examples to animate;

and ``summary.md``, one table row per example. Figures and animations need
``affmotion[plot]`` (matplotlib), the exports ``affmotion[export]`` (``make
demo`` installs both); a file whose optional package is missing is skipped,
and the demo ends by naming the files it skipped and the ``pip install`` that
brings each.

The folder's manifest ``.affmotion-demo.json`` lists the files the demo
wrote there; a file of the same name as one the demo would write, but not in
the manifest — the user's own — is not overwritten unless ``force``.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import examples
from .analysis import baselines
from .analysis.reports import keyframe_error, markdown_table, motion_info, ratio_text, stage_table
from .errors import InputError
from .export import export_file
from .io import Scene, json_text, save_keyframes, save_motion, write_atomic
from .model.keyframes import Keyframes
from .model.motion import AffineSplineMotion
from .model.shapes import Shape
from .solve.pipeline import DistortionResult, minimize_distortion

__all__ = ["MANIFEST", "export_bundle", "run"]

# In the demo's folder: the files the demo wrote there, so that it never overwrites others.
MANIFEST = ".affmotion-demo.json"
_MANIFEST_FORMAT = "affmotion-demo-manifest"

_SUMMARY_HEADER = (
    "example", "keyframes", "dim", "initial", "optimised", "lower bound", "ratio", "keyframe error", "time (ms)",
)  # fmt: skip


@dataclass(frozen=True)
class _Row:
    """One example's outcome: a line of the summary table."""

    example: examples.Example
    result: DistortionResult
    seconds: float
    error: float


# The files skipped for want of an optional package: the missing package's message ("… pip install …") → files.
_Skipped = dict[str, list[str]]


@contextlib.contextmanager
def _optional(skipped: _Skipped, *files: str) -> Iterator[None]:
    """Skip ``files`` (note them in ``skipped``) when an optional package they need is missing."""
    try:
        yield
    except ImportError as error:
        if "pip install" not in str(error):  # not a missing optional package of ours: a real error
            raise
        skipped.setdefault(str(error), []).extend(files)


def run(
    output: str | os.PathLike = "affmotion-demo",
    names: Iterable[str] | None = None,
    *,
    animate: Iterable[str] = ("fig3", "fig4"),
    export: bool = True,
    quiet: bool = False,
    force: bool = False,
) -> Path:
    """Run the built-in examples and write their keyframes, motions, figures, exports and a summary.

    Parameters
    ----------
    output : path-like, default "affmotion-demo"
        The folder to write into; made (with its parents) if missing.
    names : iterable of str, optional
        Examples to run, in order (default: all of :func:`affmotion.examples.names`).
    animate : iterable of str, default ("fig3", "fig4")
        Examples also written as a GIF animation.
    export : bool, default True
        Write :func:`export_bundle` for each example.
    quiet : bool, default False
        Print only where the output went, not each example's stages.
    force : bool, default False
        Overwrite files of the folder that the demo did not write (that its
        manifest does not list); by default their names are refused.

    Returns
    -------
    Path
        The summary table ``summary.md``.

    Raises
    ------
    InputError
        For an unknown example, an ``output`` that exists and is not a folder,
        or files there the demo would overwrite but did not write (without ``force``).

    Without matplotlib the figures and animations are skipped, without an
    exporter's package its files: the demo says which, and how to get them
    (standard error), and writes the rest.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import tempfile
    >>> from affmotion import demo
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     summary = demo.run(folder, ["fig1"], animate=(), export=False, quiet=True)  # doctest: +ELLIPSIS
    ...     print(summary.read_text().splitlines()[2][:24])
    <BLANKLINE>
    Figures, motions and the summary table (...summary.md) written to .../
    | fig1 | 2 | 2 | 2.66667
    """
    out = Path(output)
    if out.exists() and not out.is_dir():
        raise InputError(f"Cannot write the demo to {out}: it exists and is not a folder.")
    chosen = list(examples.names() if names is None else names)
    for name in chosen:
        examples.get(name)  # InputError for an unknown name, before any work
    animated = set(animate)
    owned = _owned(out)
    planned = {name: _planned_files(name, animate=name in animated, export=export) for name in chosen}
    if not force:
        _refuse_foreign(out, owned, [file for files in planned.values() for file in files] + ["summary.md"])
    out.mkdir(parents=True, exist_ok=True)
    rows, skipped = [], {}
    for name in chosen:
        ex = examples.get(name)
        rows.append(_run_example(ex, out, animate=name in animated, export=export, quiet=quiet, skipped=skipped))
        # After every example, so that an interrupted demo still knows the files it wrote.
        owned |= {file for file in planned[name] if (out / file).exists()}
        _write_manifest(out, owned)
    summary = write_atomic(out / "summary.md", _summary(rows))
    _write_manifest(out, owned | {"summary.md"})
    print(f"\nFigures, motions and the summary table ({summary}) written to {out}/")
    _say_skipped(skipped)
    return summary


def _say_skipped(skipped: _Skipped) -> None:
    """Name the files skipped for want of an optional package, and how to get them (standard error)."""
    if not skipped:
        return
    count = sum(len(files) for files in skipped.values())
    print(f"affmotion demo: skipped {count} files whose optional packages are not installed:", file=sys.stderr)
    for why, files in skipped.items():
        shown = ", ".join(files[:6]) + (f" and {len(files) - 6} more" if len(files) > 6 else "")
        print(f"  {shown}: {why}", file=sys.stderr)
    print("  (all of them: pip install 'affmotion[plot,export]'; make demo installs them)", file=sys.stderr)


def _planned_files(name: str, *, animate: bool, export: bool) -> list[str]:
    """The names of the files the demo may write for the example ``name``."""
    files = [f"{name}-keyframes.json", f"{name}-motion.json", f"{name}-inner-products.png", f"{name}-snapshot.png"]
    if export:
        sweep = bool(examples.get(name).shape.curves())
        files += [filename for filename, _ in _bundle_jobs(name, sweep).values()]
    if animate:
        files.append(f"{name}.gif")
    return files


def _owned(out: Path) -> set[str]:
    """The files the manifest of ``out`` lists: those an earlier demo wrote there."""
    try:
        data = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return set()
    if not (isinstance(data, dict) and data.get("format") == _MANIFEST_FORMAT and isinstance(data.get("files"), list)):
        return set()
    return {name for name in data["files"] if isinstance(name, str)}


def _refuse_foreign(out: Path, owned: set[str], planned: list[str]) -> None:
    """Raise InputError naming the files the demo would overwrite without having written them."""
    manifest = out / MANIFEST
    foreign = [name for name in planned if name not in owned and (out / name).exists()]
    if manifest.exists() and not _is_manifest(manifest):  # a file of the user's under the manifest's name
        foreign.insert(0, MANIFEST)
    if foreign:
        shown = ", ".join(foreign[:4]) + (f" and {len(foreign) - 4} more" if len(foreign) > 4 else "")
        raise InputError(
            f"Refusing to overwrite {shown} in {out}: the demo did not write them (its manifest {MANIFEST} "
            "does not list them). Choose another folder, or force it (--force) to overwrite them."
        )


def _is_manifest(path: Path) -> bool:
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("format") == _MANIFEST_FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def _write_manifest(out: Path, owned: set[str]) -> None:
    data = {"format": _MANIFEST_FORMAT, "version": 1, "files": sorted(owned)}
    write_atomic(out / MANIFEST, json_text(data) + "\n")


def _run_example(
    ex: examples.Example, out: Path, *, animate: bool, export: bool, quiet: bool, skipped: _Skipped
) -> _Row:
    """Optimise one example, write its files, print its stages (unless quiet); note in ``skipped`` what it could not."""
    started = time.perf_counter()
    result = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
    seconds = time.perf_counter() - started
    error = keyframe_error(result, ex.keyframes)
    keys = ex.keyframes.with_times(result.times)
    save_keyframes(Scene(keys, shape=ex.shape), out / f"{ex.name}-keyframes.json")
    info = motion_info(result, {k: v for k, v in ex.options.items() if k != "energy_points"})
    save_motion(result.motion, out / f"{ex.name}-motion.json", info=info, keyframe_times=result.times)
    with _optional(skipped, f"{ex.name}-inner-products.png", f"{ex.name}-snapshot.png"):
        _figures(ex, result, keys, out)
    if export:
        _export_jobs(result.motion, ex.shape, out, ex.name, skipped, info=info, keyframe_times=result.times)
    if animate:
        with _optional(skipped, f"{ex.name}.gif"):
            from .plotting import animate as write_animation

            write_animation(
                result.motion,
                ex.shape,
                out / f"{ex.name}.gif",
                keyframes=keys,
                times=result.times,
                title=f"{ex.name}: optimised motion",
            )
    if not quiet:
        print(f"\n{ex.name}: {ex.title}")
        print(stage_table(result.stages))
        print(f"  keyframes met to {error:.1e}; {seconds * 1e3:.0f} ms; paper: {ex.claim}")
        if ex.options.get("times") == "centripetal":
            print("  " + _parameterization_report(ex))
    return _Row(ex, result, seconds, error)


def _figures(ex: examples.Example, result: DistortionResult, keys: Keyframes, out: Path) -> None:
    """The inner-product plot (optimised, initial, polar where it exists) and the snapshot figure."""
    from .plotting import inner_products_figure, save_figure, snapshot_figure

    compared: dict[str, Any] = {"optimised": result.motion, "initial": result.initial}
    with contextlib.suppress(InputError):  # keyframes without a polar decomposition: no polar curve
        compared["polar (Shoemake–Duff)"] = baselines.polar(keys)
    save_figure(
        inner_products_figure(compared, times=result.times, title=f"{ex.name}: inner products of the unit axes"),
        out / f"{ex.name}-inner-products.png",
    )
    save_figure(
        snapshot_figure(result.motion, ex.shape, keyframes=keys, times=result.times, title=f"{ex.name}: {ex.title}"),
        out / f"{ex.name}-snapshot.png",
    )


def _parameterization_report(ex: examples.Example) -> str:
    """The path of the shape's centre under uniform and under centripetal parameters."""
    from .analysis.measures import path_report

    centre = ex.shape.points().mean(axis=0)
    parts = []
    for times in ("uniform", "centripetal"):
        motion = minimize_distortion(ex.keyframes, ex.objective, **{**ex.options, "times": times}).motion
        numbers = path_report(motion, ex.keyframes, centre)
        parts.append(
            f"{times}: path {numbers['length_ratio']:.3f}× the keyframe polygon, overshoot {numbers['overshoot']:.3f}"
        )
    return "; ".join(parts)


def _summary(rows: Sequence[_Row]) -> str:
    """The Markdown table of ``summary.md``: one row per example."""
    cells = []
    for row in rows:
        ex, result = row.example, row.result
        cells.append(
            [
                ex.name,
                f"{len(ex.keyframes)}",
                f"{ex.keyframes.dim}",
                f"{result.initial_value:.6g}",
                f"{result.value:.6g}",
            ]
            + [
                f"{result.lower_bound:.6g}",
                ratio_text(result.value, result.lower_bound, result.ratio),
                f"{row.error:.1e}",
            ]
            + [f"{row.seconds * 1e3:.0f}"]
        )
    return markdown_table(_SUMMARY_HEADER, cells, align=[None] + ["right"] * 8) + "\n"


def _bundle_jobs(name: str, sweep: bool) -> dict[str, tuple[str, dict[str, Any]]]:
    """The files of :func:`export_bundle`: kind -> (file name, options of export_file).

    ``sweep``: whether the shape has curves to sweep into an OBJ surface (a 3D mesh has none).
    """
    jobs = {
        "3dm": (f"{name}-sweep.3dm", {}),
        "sweep": (f"{name}-sweep.obj", {"content": "sweep"}),
        "frames": (f"{name}-frames.obj", {"content": "frames"}),
        "usd": (f"{name}.usda", {}),
        "gltf": (f"{name}.glb", {}),
    }
    if not sweep:
        del jobs["sweep"]
    return jobs


def export_bundle(
    motion: AffineSplineMotion,
    shape: Shape,
    folder: str | os.PathLike,
    name: str,
    *,
    info: dict[str, Any] | None = None,
    fps: float = 24.0,
    keyframe_times: Any = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> dict[str, Path]:
    """One file of each kind for a motion moving a shape: what the demo writes per example.

    - ``{name}-sweep.3dm``: exact sweep surfaces (a 3D shape: its mesh at
      instants) and trajectories (rhino3dm);
    - ``{name}-sweep.obj``: the same sweep surfaces as a mesh (planar shapes only:
      a 3D shape has no curves to sweep);
    - ``{name}-frames.obj``: the object at nine instants;
    - ``{name}.usda``: the object animated by the full affine matrix, the exact
      sweeps and trajectories (usd-core);
    - ``{name}.glb``: the object animated by the affine motion (pygltflib).

    See :func:`affmotion.export.export_file`. A kind whose optional package
    is missing is skipped (the demo names them).

    Parameters
    ----------
    motion : AffineSplineMotion
    shape : affmotion.model.shapes.Shape
    folder : path-like
        An existing folder.
    name : str
        File stem.
    info : mapping, optional
    fps : float, default 24
    keyframe_times : array-like, optional
        Sampled exactly by the USD and glTF files.
    inputs : iterable of path-like

    Returns
    -------
    dict of str to Path
        The files written, keyed by kind: ``"3dm"``, ``"sweep"``, ``"frames"``,
        ``"usd"``, ``"gltf"``.
    """
    return _export_jobs(
        motion, shape, folder, name, {}, info=info, fps=fps, keyframe_times=keyframe_times, inputs=inputs
    )


def _export_jobs(
    motion: AffineSplineMotion,
    shape: Shape,
    folder: str | os.PathLike,
    name: str,
    skipped: _Skipped,
    *,
    info: dict[str, Any] | None = None,
    fps: float = 24.0,
    keyframe_times: Any = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> dict[str, Path]:
    """:func:`export_bundle`, noting in ``skipped`` the files whose optional package is missing."""
    out = Path(folder)
    inputs = tuple(inputs)
    written: dict[str, Path] = {}
    for kind, (filename, options) in _bundle_jobs(name, sweep=bool(shape.curves())).items():
        with _optional(skipped, filename):
            written[kind] = export_file(
                motion, shape, out / filename, fps=fps, keyframe_times=keyframe_times, info=info, inputs=inputs,
                **options,
            )  # fmt: skip
    return written
