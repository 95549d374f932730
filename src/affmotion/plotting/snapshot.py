"""The snapshot figure: the shape at several instants along the motion, with its keyframe poses and trajectories."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_instance, check_motion_domain, check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import Motion
from ..model.shapes import Shape
from .base import (
    _KEY_COLOURS,
    _TRAJECTORY_COLOUR,
    _check_dpi,
    _check_size,
    _default_samples,
    _extent,
    _legend_outside,
    _matplotlib,
    _new_axes,
    _set_box,
    _shaded,
)
from .scene import (
    _MAX_KEY_POSES,
    _draw_key_poses_2d,
    _draw_key_poses_3d,
    _draw_paths_3d,
    _key_poses,
    _Scene,
    _scene,
    _segments,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["snapshot_figure"]

_INSTANTS_3D = "viridis"  # hue, not lightness, tells the 3D instants apart: the shading changes lightness


def snapshot_figure(
    motion: Motion,
    shape: Shape,
    *,
    keyframes: Keyframes | ArrayLike | None = None,
    times: ArrayLike | None = None,
    count: int = 9,
    trajectories: bool = True,
    max_keyframes: int = _MAX_KEY_POSES,
    title: str | None = None,
    size: ArrayLike | None = None,
    dpi: float | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Draw the shape at several instants along the motion, with keyframes and trajectories.

    The paper's pictures: the shape at ``count`` evenly spaced parameters,
    the keyframe poses in colour, and the paths of a few of the shape's
    points as thin black lines. A 2D shape is drawn as polylines with equal
    axis scales, the instants in grey from light (start) to dark (end); a
    3D one as a shaded, semi-transparent mesh in a cubic axis box, the
    instants in colours from purple (start) through green to yellow (end):
    the shading of the faces changes their lightness, which therefore cannot
    tell the time, while it keeps their hue.

    Of many keyframes only ``max_keyframes`` evenly spread ones are drawn
    (the first and the last among them), each in its own colour; the title
    and the legend say which ("keyframe 376 of 3000").

    Parameters
    ----------
    motion : motion
        Of dimension 2 or 3 (see the module docstring for the protocol).
    shape : Shape
        Of the motion's dimension.
    keyframes : Keyframes or array-like of shape (M, d+1, d+1), optional
        Poses to highlight; each keyframe's matrix is applied to the shape.
    times : array-like, shape (M,), optional
        The keyframes' parameters, shown in the legend; default
        ``keyframes.times``. Without ``keyframes``, the motion's own poses at
        these parameters are highlighted.
    count : int, default 9
        Number of instants drawn (>= 1).
    trajectories : bool, default True
        Draw the paths of up to five (2D) or four (3D) well spread points of
        ``shape.points()``, each sampled at 400 parameters, or at 16 per
        keyframe interval or spline piece where those are more.
    max_keyframes : int, default 9
        Keyframe poses drawn at most (>= 1); above 9 the colours repeat.
    title : str, optional
        Default "The shape along the motion (9 instants, 3 keyframes)" with
        the numbers drawn ("9 of 3000 keyframes" when thinned).
    size : (float, float), optional
        A new figure's width and height in inches; default after the
        picture's aspect.
    dpi : float, optional
        A new figure's resolution; default matplotlib's.
    ax : matplotlib Axes, optional
        2D axes for a 2D motion, 3D axes (``projection="3d"``) for a 3D one.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (that of ``ax`` when given).

    Raises
    ------
    ImportError
        Without matplotlib.
    InputError
        For a motion not of dimension 2 or 3, a shape or keyframes of
        another dimension, times not one per keyframe, ``count`` or
        ``max_keyframes`` < 1, a size or dpi not positive, or axes of the
        wrong kind.

    See Also
    --------
    animate, affmotion.model.shapes.Shape.primitive

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.model.shapes import Shape
    >>> from affmotion.plotting import snapshot_figure
    >>> keys = Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]]], translation=[[0, 0], [3, 1]], times=[0, 1])
    >>> fig = snapshot_figure(interpolate(keys), Shape.primitive("letter_k"), keyframes=keys)
    >>> [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    ['9 instants, t = 0 (light) … 1 (dark)', 'keyframe 1 (t = 0)', 'keyframe 2 (t = 1)', 'point trajectories']
    """
    _matplotlib()
    lo, hi, dim = check_motion_domain(motion, "motion")
    if dim not in (2, 3):
        raise InputError(f"Expected `motion` of dimension 2 or 3 to draw, got dim={dim}.")
    shape = check_instance(shape, "shape", Shape, dim=dim)
    count = check_positive_int(count, "count", minimum=1)
    most = check_positive_int(max_keyframes, "max_keyframes", minimum=1)
    size, dpi = _check_size(size), _check_dpi(dpi)
    keys = _key_poses(motion, keyframes, times, dim, most)

    path_samples = _default_samples(motion, 0 if keys is None else keys.total)  # 400 unless many pieces
    path_times = np.linspace(lo, hi, path_samples) if trajectories else None
    scene = _scene(motion, shape, keys, np.linspace(lo, hi, count), path_times)
    layout, below = _snapshot_layout(scene.all_points) if dim == 2 else ((8.0, 5.5), False)
    fig, ax = _new_axes(ax, dim, size or layout, dpi)
    colours = _instant_colours(count, dim)
    if dim == 2:
        _draw_snapshot_2d(ax, shape, scene, colours)
    else:
        _draw_snapshot_3d(ax, shape, scene, colours)
    ax.set_title(_snapshot_title(scene) if title is None else title)
    _legend_outside(ax, _snapshot_handles(scene, lo, hi, dim), below=below)
    return fig


def _snapshot_layout(points: np.ndarray) -> tuple[tuple[float, float], bool]:
    """Figure size (inches) for a 2D snapshot of the points (P, 2), and whether the legend goes below the axes.

    A wide picture gets the legend underneath, so that the axes keep the full
    width; otherwise the legend sits at the right and the width follows the
    picture's aspect.
    """
    width, height = _extent(points)
    if width > 1.3 * height:
        return (8.0, float(np.clip(7.2 * height / width, 2.2, 6.0)) + 2.0), True
    return (3.2 + float(np.clip(5.0 * width / height, 2.5, 5.0)), 5.5), False


def _instant_colours(count: int, dim: int) -> np.ndarray:
    """RGB colours (count, 3) of the instants, first to last: see :func:`snapshot_figure` for why 3D differs.

    2D: greys from light (0.78) to dark (0.38), the later drawn on top.
    3D: viridis from purple to yellow, whose hue falls strictly with t.
    """
    from matplotlib import colormaps

    if dim == 3:
        return colormaps[_INSTANTS_3D](np.linspace(0.0, 1.0, count) if count > 1 else [0.5])[:, :3]
    grey = np.linspace(0.78, 0.38, count) if count > 1 else np.array([0.5])
    return np.repeat(grey[:, None], 3, axis=1)


def _draw_snapshot_2d(ax: Axes, shape: Shape, scene: _Scene, greys: np.ndarray) -> None:
    """Instants in grey below the keyframe poses, trajectories on top; equal scales on both axes."""
    from matplotlib.collections import LineCollection

    colours = np.repeat(greys, len(shape.polylines), axis=0)
    ax.add_collection(LineCollection(_segments(scene.frames, scene.splits), colors=colours, linewidths=0.9, zorder=1))
    if scene.key_frames is not None:
        _draw_key_poses_2d(ax, shape, scene, fill_alpha=0.15, linewidth=2.0, alpha=None, zorder=2)
    if scene.paths is not None:
        paths = scene.paths
        ax.plot(paths[..., 0], paths[..., 1], color=_TRAJECTORY_COLOUR, linewidth=0.8, alpha=0.85, zorder=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()  # before matplotlib 3.11, adding a collection did not rescale the view
    ax.margins(0.05)
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def _draw_snapshot_3d(ax: Axes, shape: Shape, scene: _Scene, colours: np.ndarray) -> None:
    """All instants as one faint mesh, so that mplot3d sorts all their faces by depth; keyframes opaquer."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    triangles = np.asarray(shape.triangles)
    polys = scene.frames[:, triangles].reshape(-1, 3, 3)
    faces = np.concatenate([_shaded(frame[triangles], c, 0.2) for frame, c in zip(scene.frames, colours)])
    ax.add_collection3d(Poly3DCollection(polys, facecolors=faces, edgecolors="none"))
    if scene.key_frames is not None:
        _draw_key_poses_3d(ax, triangles, scene, alpha=0.55, edges=True)
    if scene.paths is not None:
        _draw_paths_3d(ax, scene.paths)
    _set_box(ax, scene.all_points)


def _snapshot_title(scene: _Scene) -> str:
    """``The shape along the motion (9 instants, 3 keyframes)``."""
    count = len(scene.frames)
    what = f"{count} instant{'s' if count != 1 else ''}"
    if scene.key_frames is not None:
        keys = len(scene.key_frames)
        of = f" of {scene.key_total}" if scene.thinned else ""
        what += f", {keys}{of} keyframe{'s' if keys != 1 or of else ''}"
    return f"The shape along the motion ({what})"


def _snapshot_handles(scene: _Scene, lo: float, hi: float, dim: int) -> list[Any]:
    """Legend entries: the instants, each keyframe (or their number when colours would repeat), trajectories.

    The instants' entry names the colours of the first and the last, as
    :func:`_instant_colours` makes them; in 3D it shows both.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    count = len(scene.frames)
    first, last = ("light", "dark") if dim == 2 else ("purple", "yellow")
    if count > 1:
        instants = f"{count} instants, t = {_time_label(lo)} ({first}) … {_time_label(hi)} ({last})"
    else:
        instants = f"t = {_time_label(lo)}"
    if dim == 2:
        handles: list[Any] = [Line2D([], [], color="0.55", linewidth=1.2, label=instants)]
    else:
        ends = _instant_colours(count, 3)[[0, -1]]
        handles = [(Patch(facecolor=ends[0], alpha=0.6), Patch(facecolor=ends[1], alpha=0.6))]
        handles[0][0].set_label(instants)
    if scene.key_frames is not None:
        keys = len(scene.key_frames)
        of = f" of {scene.key_total}" if scene.thinned else ""
        if keys <= len(_KEY_COLOURS):
            for k, number in enumerate(scene.key_numbers):
                when = "" if scene.key_times is None else f" (t = {_time_label(scene.key_times[k])})"
                colour = _KEY_COLOURS[k]
                label = f"keyframe {number + 1}{of}{when}"
                handles.append(Patch(facecolor=colour, edgecolor=colour, alpha=0.6, label=label))
        else:
            label = f"{keys}{of} keyframes (colours repeat)"
            handles.append(Patch(facecolor="tab:blue", edgecolor="tab:blue", alpha=0.6, label=label))
    if scene.paths is not None:
        handles.append(Line2D([], [], color=_TRAJECTORY_COLOUR, linewidth=0.8, label="point trajectories"))
    return handles


def _time_label(t: float) -> str:
    """A parameter as legends show it: ``0``, ``2.5``, ``0.333``, ``1126`` (no exponent below 10⁶)."""
    return f"{t:.3g}" if abs(t) < 1000 or abs(t) >= 1e6 else f"{t:.0f}"
