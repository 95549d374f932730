"""Pictures of motions: distortion plots, snapshots along the path, animations.

Every function takes any object of the motion protocol
(:class:`affmotion.Motion`), of which it uses ``linear(t)`` of shape
(..., d, d), ``translation(t)`` of shape (..., d), ``domain`` (a, b) and
``dim`` — an :class:`~affmotion.AffineSplineMotion` or a baseline motion
alike. Object points move as ``x ↦ v(t) + A(t) x``.

matplotlib is optional (``pip install 'affmotion[plot]'``) and imported only
when a function here is called; MP4 output also needs imageio-ffmpeg
(``pip install 'affmotion[mp4]'``). Files are written atomically: into a
temporary file in the target's folder, then moved onto the target, so that a
failure leaves an existing file as it was.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ._affine import apply_rows, rows_of
from ._validation import check_array, check_instance, check_motion_domain, check_number, check_positive_int
from .errors import InputError
from .io import write_atomic_with
from .keyframes import Keyframes
from .shapes import Shape

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["animate", "inner_products_figure", "save_figure", "snapshot_figure"]

MATPLOTLIB_MISSING = "Plotting needs matplotlib: pip install 'affmotion[plot]'"
FFMPEG_MISSING = "MP4 needs imageio-ffmpeg: pip install 'affmotion[mp4]'"
FIGURE_FORMATS = (".png", ".svg", ".pdf")
ANIMATION_FORMATS = (".gif", ".mp4")

_KEY_COLOURS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
)
_PAIR_COLOURS = _KEY_COLOURS + ("tab:gray",)
_STYLES = ("-", "--", "-.", (0, (6, 2, 1, 2, 1, 2)))  # never dotted: dotted marks keyframes
_KEYFRAME_STYLE = (0, (1, 2))
_TRAJECTORY_COLOUR = "0.1"
_TRAJECTORY_SAMPLES = 400
_TRACE_STEPS = 4  # trajectory samples per animation frame
_ANIMATION_DPI = 80
_LIGHT = np.array([-0.35, -0.55, 0.75]) / np.linalg.norm([-0.35, -0.55, 0.75])
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


# --- boundary checks and array kernels ----------------------------------------------------


def _matplotlib() -> Any:
    try:
        import matplotlib
    except ImportError as error:
        raise ImportError(MATPLOTLIB_MISSING) from error
    return matplotlib


def _key_poses(
    motion: Any, keyframes: Any, times: ArrayLike | None, dim: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """Linear parts (M, d, d), translations (M, d) and times (M,) or None of the poses to highlight.

    Without keyframes but with times, the motion's own poses at those times.
    """
    if times is not None:
        times = check_array(times, "times", ndim=1)
    if keyframes is None:
        if times is None:
            return None
        return np.asarray(motion.linear(times), float), np.asarray(motion.translation(times), float), times
    if not isinstance(keyframes, Keyframes):
        try:
            keyframes = Keyframes(keyframes)
        except ValueError as error:
            raise InputError(
                f"Expected `keyframes` to be Keyframes or matrices of shape (M, d+1, d+1): {error}"
            ) from None
    check_instance(keyframes, "keyframes", Keyframes, dim=dim)
    if times is None:
        times = keyframes.times
    elif times.shape != (len(keyframes),):
        raise InputError(f"Expected `times` to have shape ({len(keyframes)},), one per keyframe, got {times.shape}.")
    return np.asarray(keyframes.linear), np.asarray(keyframes.translation), times


def _positions(motion: Any, points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Positions ``v(t) + A(t) x`` of points (N, d) at parameters (m,): shape (m, N, d).

    Built from ``linear`` and ``translation`` rather than ``motion.apply``:
    the motion protocol promises only those two, and plotting takes any
    object of the protocol, not just subclasses of ``MotionBase``.
    """
    linear = np.asarray(motion.linear(t), dtype=float)
    translation = np.asarray(motion.translation(t), dtype=float)
    return apply_rows(rows_of(linear, translation), points)


def _spread_points(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` well spread points: the one farthest from the centroid, then farthest-point sampling."""
    if len(points) <= count:
        return points
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(count - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return points[chosen]


def _shape_vertices(shape: Shape) -> tuple[np.ndarray, list[int]]:
    """All vertices of the shape (V, d) and, in 2D, where its polylines split."""
    if shape.dim == 2:
        lengths = [len(line) for line in shape.polylines]
        return np.concatenate(shape.polylines), list(np.cumsum(lengths)[:-1])
    return np.asarray(shape.vertices), []


def _segments(frames: np.ndarray, splits: list[int]) -> list[np.ndarray]:
    """Polylines of every frame (m, V, 2), frame by frame."""
    return [line for frame in frames for line in np.split(frame, splits)]


def _closed_segments(shape: Shape, frames: np.ndarray, splits: list[int]) -> list[np.ndarray]:
    """The closed polylines (a polygon, not a segment) of every frame (m, V, 2): the ones that get a fill."""
    closed = [np.array_equal(line[0], line[-1]) and len(line) > 3 for line in shape.polylines]
    return [line for frame in frames for line, c in zip(np.split(frame, splits), closed) if c]


def _shaded(triangles: np.ndarray, colour: Any, alpha: float) -> np.ndarray:
    """RGBA face colours (F, 4) of triangles (F, 3, 3), lit from a fixed direction."""
    from matplotlib.colors import to_rgb

    normal = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = normal / np.where(length > 0, length, 1.0)
    light = 0.5 + 0.5 * np.clip(normal @ _LIGHT, 0.0, 1.0)
    rgba = np.empty((len(triangles), 4))
    rgba[:, :3] = np.clip(np.asarray(to_rgb(colour))[None, :] * light[:, None] + 0.1 * (1 - light[:, None]), 0, 1)
    rgba[:, 3] = alpha
    return rgba


def _box_limits(points: np.ndarray, margin: float = 0.06, flattest: float = 0.5) -> np.ndarray:
    """Limits (3, 2) of a box holding the points, each side at least ``flattest`` of the longest.

    With ``set_box_aspect`` of the side lengths, all axes keep one scale while
    a long, thin motion does not sit in a mostly empty cube.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    half = (1 + margin) * np.maximum(half, flattest * max(float(half.max()), 1e-9))
    return np.stack([centre - half, centre + half], axis=1)


def _set_box(ax: Axes, points: np.ndarray) -> None:
    """Fit 3D axes to the points (P, 3): limits from :func:`_box_limits`, one scale on all axes, labels."""
    from matplotlib.ticker import MaxNLocator

    limits = _box_limits(points)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_zlim(*limits[2])
    ax.set_box_aspect(tuple(limits[:, 1] - limits[:, 0]))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def _extent(points: np.ndarray) -> tuple[float, float]:
    """Width and height of the bounding box of 2D points, neither zero."""
    size = points.max(axis=0) - points.min(axis=0)
    floor = max(float(size.max()), 1e-9) * 0.05
    return max(float(size[0]), floor), max(float(size[1]), floor)


def _time_label(t: float) -> str:
    """A parameter as legends show it: ``0``, ``2.5``, ``0.333``."""
    return f"{t:.3g}"


def _new_axes(ax: Any, dim: int, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """The given axes, checked against the dimension, or new ones in a new pyplot figure.

    A new figure uses the constrained layout, which makes room for a legend
    outside the axes.
    """
    import matplotlib.pyplot as plt

    is_3d = getattr(ax, "name", None) == "3d"
    if ax is None:
        fig = plt.figure(figsize=figsize, layout="constrained")
        return fig, fig.add_subplot(projection="3d" if dim == 3 else None)
    if not hasattr(ax, "figure") or not hasattr(ax, "plot"):
        raise InputError(f"Expected `ax` to be matplotlib Axes, got {type(ax).__name__}.")
    if dim == 3 and not is_3d:
        raise InputError("Expected `ax` to be 3D axes (projection='3d') for a 3D motion, got 2D axes.")
    if dim == 2 and is_3d:
        raise InputError("Expected `ax` to be 2D axes for a 2D motion, got 3D axes.")
    return ax.figure, ax


def _legend_outside(ax: Axes, handles: list[Any], below: bool = False) -> None:
    """The legend beside the axes, or in two columns below them (a wide picture keeps its width)."""
    if below:
        place = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.14), "ncols": 2}
    else:
        place = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0)}
    ax.legend(handles=handles, borderaxespad=0.0, fontsize="small", **place)


# --- what snapshots and animations draw ---------------------------------------------------
# A picture is computed first, as positions only (a _Scene), then drawn by small helpers: one for 2D
# and one for 3D where they differ. Snapshots and animations share the scene and the keyframe drawing.


@dataclass(frozen=True)
class _Scene:
    """The positions a snapshot or an animation draws, computed before any drawing.

    Attributes
    ----------
    frames : ndarray, shape (m, V, d)
        The shape's vertices at each instant drawn.
    splits : list of int
        Where the polylines of a 2D shape split the vertex list (empty in 3D).
    key_frames : ndarray, shape (M, V, d), or None
        The vertices under each keyframe pose.
    key_times : ndarray, shape (M,), or None
        The keyframes' parameters, when known.
    paths : ndarray, shape (S, k, d), or None
        The trajectories of k tracked points, S samples each.
    all_points : ndarray, shape (P, d)
        Every point above: what the axes must hold.
    """

    frames: np.ndarray
    splits: list[int]
    key_frames: np.ndarray | None
    key_times: np.ndarray | None
    paths: np.ndarray | None
    all_points: np.ndarray


def _scene(
    motion: Any,
    shape: Shape,
    keys: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None,
    instants: np.ndarray,
    path_times: np.ndarray | None,
) -> _Scene:
    """The shape at the instants (m,) and under the keyframe poses, and trajectories sampled at path_times.

    ``keys`` as from :func:`_key_poses`; ``path_times`` None for no
    trajectories. The trajectories follow up to five (2D) or four (3D) well
    spread points of ``shape.points()``.
    """
    vertices, splits = _shape_vertices(shape)
    frames = _positions(motion, vertices, instants)
    key_frames = key_times = paths = None
    if keys is not None:
        linear, translation, key_times = keys
        key_frames = apply_rows(rows_of(linear, translation), vertices)
    if path_times is not None:
        tracked = _spread_points(shape.points(), 5 if shape.dim == 2 else 4)
        paths = _positions(motion, tracked, path_times)
    drawn = [a.reshape(-1, shape.dim) for a in (frames, key_frames, paths) if a is not None]
    return _Scene(frames, splits, key_frames, key_times, paths, np.concatenate(drawn))


def _key_colour(k: int) -> str:
    return _KEY_COLOURS[k % len(_KEY_COLOURS)]


def _draw_key_poses_2d(
    ax: Axes, shape: Shape, scene: _Scene, *, fill_alpha: float, linewidth: float, alpha: float | None, zorder: int
) -> list[Any]:
    """Each keyframe pose in its colour, closed polylines faintly filled; returns the outlines, one per pose."""
    from matplotlib.collections import LineCollection, PolyCollection

    outlines = []
    for k, frame in enumerate(scene.key_frames):
        colour = _key_colour(k)
        fills = _closed_segments(shape, frame[None], scene.splits)
        if fills:
            ax.add_collection(
                PolyCollection(fills, facecolors=colour, alpha=fill_alpha, edgecolors="none", zorder=zorder)
            )
        segments = _segments(frame[None], scene.splits)
        outline = LineCollection(segments, colors=colour, linewidths=linewidth, alpha=alpha, zorder=zorder + 1)
        outlines.append(ax.add_collection(outline))
    return outlines


def _draw_key_poses_3d(ax: Axes, triangles: np.ndarray, scene: _Scene, *, alpha: float, edges: bool) -> list[Any]:
    """Each keyframe pose as a shaded mesh in its colour, with thin edges or none; returns the meshes."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    meshes = []
    for k, frame in enumerate(scene.key_frames):
        colour = _key_colour(k)
        edge_style = {"edgecolors": colour, "linewidths": 0.2} if edges else {"edgecolors": "none"}
        faces = frame[triangles]
        meshes.append(
            ax.add_collection3d(Poly3DCollection(faces, facecolors=_shaded(faces, colour, alpha), **edge_style))
        )
    return meshes


def _draw_paths_3d(ax: Axes, paths: np.ndarray) -> list[Any]:
    """One line per tracked point of paths (S, k, 3); returns the lines."""
    return [ax.plot(*paths[:, p].T, color=_TRAJECTORY_COLOUR, linewidth=0.8)[0] for p in range(paths.shape[1])]


# --- figures ------------------------------------------------------------------------------


def inner_products_figure(
    motions: Any,
    *,
    times: ArrayLike | None = None,
    test_vectors: ArrayLike | None = None,
    samples: int = 400,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Plot the inner products ``g_ij(t) = q_iᵀ A(t)ᵀ A(t) q_j`` over the domain.

    The distortion plots of the paper (FIG. 1(d)–4, right): for a rigid
    motion and unit test vectors ``g_ii = 1`` and ``g_ij = 0`` for i ≠ j.
    One colour per pair i <= j, one line style per motion (solid for the
    first, then dashed, dash-dotted, dash-dot-dotted); keyframes dotted.

    Parameters
    ----------
    motions : motion or mapping of str to motion
        One motion, or several by label (e.g. ``{"optimised": m, "naive": n}``,
        the first drawn solid), all of one dimension d.
    times : array-like, shape (M,), optional
        Keyframe parameters, drawn as dotted vertical lines labelled "keyframes".
    test_vectors : array-like, shape (K, d), optional
        The vectors ``q_i``, used as given; default the unit axes.
    samples : int, default 400
        Parameters per motion, evenly spaced over its domain (>= 2).
    title : str, optional
        Default "Inner products of the unit axes under A(t)".
    ax : matplotlib Axes, optional
        Draw into these axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (that of ``ax`` when given).

    Raises
    ------
    ImportError
        Without matplotlib.
    InputError
        For an object that is not a motion, motions of different
        dimensions, ill-shaped test vectors or times, or ``samples`` < 2.

    See Also
    --------
    snapshot_figure, save_figure

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.plotting import inner_products_figure
    >>> keys = Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]], np.diag([2.0, 1])], times=[0, 1, 2])
    >>> fig = inner_products_figure({"cubic": interpolate(keys), "linear": interpolate(keys, 1)}, times=keys.times)
    >>> ax = fig.axes[0]
    >>> ax.get_xlabel(), len(ax.get_legend().get_texts())
    ('t', 6)
    """
    _matplotlib()
    if isinstance(motions, Mapping):
        if not motions:
            raise InputError("Expected `motions` to hold at least one motion, got an empty mapping.")
        named = {str(label): m for label, m in motions.items()}
    else:
        named = {"": motions}
    dims = {}
    for label, m in named.items():
        where = f"motions[{label!r}]" if label else "motions"
        dims[label] = check_motion_domain(m, where)
    d = next(iter(dims.values()))[2]
    for label, (_, _, dim) in dims.items():
        if dim != d:
            raise InputError(f"Expected `motions` of one dimension, got d={d} and d={dim} (for {label!r}).")
    samples = check_positive_int(samples, "samples", minimum=2)
    q = np.eye(d) if test_vectors is None else check_array(test_vectors, "test_vectors", shape=(None, d))
    if len(q) == 0:
        raise InputError(f"Expected `test_vectors` to have shape (K, {d}) with K >= 1, got {q.shape}.")
    keytimes = None if times is None else check_array(times, "times", ndim=1)
    if keytimes is not None and not keytimes.size:
        keytimes = None  # no lines and no legend entry, as without times

    fig, ax = _new_axes(ax, 2, (7.5, 4.5))
    pairs = [(i, j) for i in range(len(q)) for j in range(i, len(q))]
    if np.allclose(np.linalg.norm(q, axis=1), 1.0):
        _draw_rigid_levels(ax)
    for k, (label, m) in enumerate(named.items()):
        lo, hi, _ = dims[label]
        t = np.linspace(lo, hi, samples)
        _draw_inner_products(ax, t, _inner_products(m, t, q), pairs, label, k)
    if keytimes is not None:
        _draw_keyframe_lines(ax, keytimes)
    ax.set_xlim(*_parameter_limits([dims[label][:2] for label in named], keytimes))
    ax.set_xlabel("t")
    ax.set_ylabel("inner product qᵢᵀ A(t)ᵀ A(t) qⱼ")
    what = "unit axes" if test_vectors is None else "test vectors"
    ax.set_title(f"Inner products of the {what} under A(t)" if title is None else title)
    ax.grid(True, alpha=0.25)
    _legend_outside(ax, _inner_product_handles(pairs, list(named), keytimes is not None))
    return fig


def _inner_products(motion: Any, t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Gram matrices ``g[m, i, j] = q_iᵀ A(t_m)ᵀ A(t_m) q_j`` of test vectors q (K, d): shape (m, K, K)."""
    aq = np.einsum("mij,kj->mki", np.asarray(motion.linear(t), float), q)
    return np.einsum("mki,mli->mkl", aq, aq)


def _parameter_limits(domains: list[tuple[float, float]], keytimes: np.ndarray | None) -> tuple[float, float]:
    """The t-axis limits: all domains and keyframe times, padded so that lines at the ends stay visible."""
    lo = min(a for a, _ in domains)
    hi = max(b for _, b in domains)
    if keytimes is not None:
        lo, hi = min(lo, float(keytimes.min())), max(hi, float(keytimes.max()))
    pad = 0.012 * (hi - lo)
    return lo - pad, hi + pad


def _pair_colour(p: int) -> str:
    return _PAIR_COLOURS[p % len(_PAIR_COLOURS)]


def _motion_style(k: int) -> Any:
    return _STYLES[k % len(_STYLES)]


def _pair_label(i: int, j: int) -> str:
    """``q₁ᵀAᵀAq₂`` for the 0-based pair (0, 1)."""
    return f"q{str(i + 1).translate(_SUBSCRIPTS)}ᵀAᵀAq{str(j + 1).translate(_SUBSCRIPTS)}"


def _draw_rigid_levels(ax: Axes) -> None:
    """Faint lines at 0 and 1: the values a rigid motion gives for unit test vectors."""
    for level in (0.0, 1.0):
        ax.axhline(level, color="0.8", linewidth=0.8, zorder=0)


def _draw_inner_products(
    ax: Axes, t: np.ndarray, g: np.ndarray, pairs: list[tuple[int, int]], label: str, k: int
) -> None:
    """The curves of the k-th motion: colour by pair, line style by motion, the first a little bolder.

    Each curve's label ``_<motion>:<i><j>`` starts with an underscore, which
    keeps it out of automatic legends while naming it for tests and readers.
    """
    for p, (i, j) in enumerate(pairs):
        ax.plot(
            t,
            g[:, i, j],
            color=_pair_colour(p),
            linestyle=_motion_style(k),
            linewidth=1.8 if k == 0 else 1.4,
            label=f"_{label}:{i}{j}",
        )


def _draw_keyframe_lines(ax: Axes, keytimes: np.ndarray) -> None:
    """Dotted vertical lines at the keyframes' parameters, with gid "keyframe" to find them again."""
    for t in keytimes:
        ax.axvline(t, color="0.4", linestyle=_KEYFRAME_STYLE, linewidth=1.2, zorder=1, gid="keyframe")


def _inner_product_handles(pairs: list[tuple[int, int]], labels: list[str], keyframes: bool) -> list[Any]:
    """Legend entries: one per pair (its colour), one per motion when several (its style), the keyframes."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=_pair_colour(p), linewidth=2, label=_pair_label(i, j)) for p, (i, j) in enumerate(pairs)
    ]
    if len(labels) > 1:
        handles += [
            Line2D([], [], color="0.25", linestyle=_motion_style(k), linewidth=1.5, label=label)
            for k, label in enumerate(labels)
        ]
    if keyframes:
        handles.append(Line2D([], [], color="0.4", linestyle=_KEYFRAME_STYLE, linewidth=1.2, label="keyframes"))
    return handles


def snapshot_figure(
    motion: Any,
    shape: Shape,
    *,
    keyframes: Keyframes | ArrayLike | None = None,
    times: ArrayLike | None = None,
    count: int = 9,
    trajectories: bool = True,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Draw the shape at several instants along the motion, with keyframes and trajectories.

    The paper's pictures: the shape at ``count`` evenly spaced parameters in
    grey (light at the start, dark at the end), the keyframe poses in colour,
    and the paths of a few of the shape's points as thin black lines. A 2D
    shape is drawn as polylines with equal axis scales, a 3D one as a
    shaded, semi-transparent mesh in a cubic axis box.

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
        Number of instants drawn in grey (>= 1).
    trajectories : bool, default True
        Draw the paths of up to five (2D) or four (3D) well spread points of
        ``shape.points()``, each sampled at 400 parameters.
    title : str, optional
        Default "The shape along the motion (9 instants, 3 keyframes)" with
        the numbers drawn.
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
        another dimension, times not one per keyframe, ``count`` < 1, or
        axes of the wrong kind.

    See Also
    --------
    animate, affmotion.shapes.Shape.primitive

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.shapes import Shape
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
    keys = _key_poses(motion, keyframes, times, dim)

    path_times = np.linspace(lo, hi, _TRAJECTORY_SAMPLES) if trajectories else None
    scene = _scene(motion, shape, keys, np.linspace(lo, hi, count), path_times)
    size, below = _snapshot_layout(scene.all_points) if dim == 2 else ((8.0, 5.5), False)
    fig, ax = _new_axes(ax, dim, size)
    greys = [str(g) for g in np.linspace(0.78, 0.38, count)] if count > 1 else ["0.5"]
    if dim == 2:
        _draw_snapshot_2d(ax, shape, scene, greys)
    else:
        _draw_snapshot_3d(ax, shape, scene, greys)
    ax.set_title(_snapshot_title(scene) if title is None else title)
    _legend_outside(ax, _snapshot_handles(scene, lo, hi), below=below)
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


def _draw_snapshot_2d(ax: Axes, shape: Shape, scene: _Scene, greys: list[str]) -> None:
    """Instants in grey below the keyframe poses, trajectories on top; equal scales on both axes."""
    from matplotlib.collections import LineCollection

    colours = [g for g in greys for _ in shape.polylines]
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


def _draw_snapshot_3d(ax: Axes, shape: Shape, scene: _Scene, greys: list[str]) -> None:
    """All instants as one faint mesh, so that mplot3d sorts all their faces by depth; keyframes opaquer."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    triangles = np.asarray(shape.triangles)
    polys = scene.frames[:, triangles].reshape(-1, 3, 3)
    faces = np.concatenate([_shaded(frame[triangles], grey, 0.2) for frame, grey in zip(scene.frames, greys)])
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
        what += f", {keys} keyframe{'s' if keys != 1 else ''}"
    return f"The shape along the motion ({what})"


def _snapshot_handles(scene: _Scene, lo: float, hi: float) -> list[Any]:
    """Legend entries: the grey instants, each keyframe (or their number when colours would repeat), trajectories."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    count = len(scene.frames)
    if count > 1:
        instants = f"{count} instants, t = {_time_label(lo)} (light) … {_time_label(hi)} (dark)"
    else:
        instants = f"t = {_time_label(lo)}"
    handles: list[Any] = [Line2D([], [], color="0.55", linewidth=1.2, label=instants)]
    if scene.key_frames is not None:
        keys = len(scene.key_frames)
        if keys <= len(_KEY_COLOURS):
            for k in range(keys):
                when = "" if scene.key_times is None else f" (t = {_time_label(scene.key_times[k])})"
                colour = _KEY_COLOURS[k]
                handles.append(Patch(facecolor=colour, edgecolor=colour, alpha=0.6, label=f"keyframe {k + 1}{when}"))
        else:
            handles.append(Patch(facecolor="tab:blue", edgecolor="tab:blue", alpha=0.6, label=f"{keys} keyframes"))
    if scene.paths is not None:
        handles.append(Line2D([], [], color=_TRAJECTORY_COLOUR, linewidth=0.8, label="point trajectories"))
    return handles


# --- animation ----------------------------------------------------------------------------


def animate(
    motion: Any,
    shape: Shape,
    path: str | os.PathLike[str],
    *,
    keyframes: Keyframes | ArrayLike | None = None,
    times: ArrayLike | None = None,
    fps: float = 24,
    duration: float = 4.0,
    trajectories: bool = True,
    title: str | None = None,
) -> Path:
    """Write an animation of the shape moving under the motion.

    Each frame shows the shape at one parameter (evenly spaced over the
    domain, first and last included), the keyframe poses as faint coloured
    ghosts, the trajectories of a few points traced up to the current
    parameter, and the current ``t``. The axes stay fixed over all frames.

    Parameters
    ----------
    motion : motion
        Of dimension 2 or 3.
    shape : Shape
        Of the motion's dimension.
    path : str or path-like
        Ending in ``.gif`` (written with Pillow) or ``.mp4`` (H.264 via the
        ffmpeg binary of imageio-ffmpeg). The folder must exist.
    keyframes : Keyframes or array-like of shape (M, d+1, d+1), optional
        Poses drawn as ghosts, each brightening while t is at its parameter.
    times : array-like, shape (M,), optional
        The keyframes' parameters; default ``keyframes.times``.
    fps : float, default 24
        Frames per second.
    duration : float, default 4.0
        Seconds; the animation has ``max(2, round(fps * duration))`` frames.
    trajectories : bool, default True
        Trace the paths of up to five (2D) or four (3D) well spread points of
        ``shape.points()`` up to the current parameter.
    title : str, optional
        Drawn above the axes; none by default.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    InputError
        For another suffix, or invalid arguments as in :func:`snapshot_figure`.
    ImportError
        Without matplotlib, or without imageio-ffmpeg for ``.mp4``.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.shapes import Shape
    >>> from affmotion.plotting import animate
    >>> keys = Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]]], translation=[[0, 0], [3, 1]], times=[0, 1])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     out = animate(interpolate(keys), Shape.primitive("arrow"), pathlib.Path(folder) / "arrow.gif",
    ...                   keyframes=keys, fps=4, duration=0.5)
    ...     out.name, out.stat().st_size > 0
    ('arrow.gif', True)
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise InputError(f"Expected `path` to end in .gif or .mp4, got {target.name!r}.")
    _matplotlib()
    ffmpeg = None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError as error:
            raise ImportError(FFMPEG_MISSING) from error
        ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    lo, hi, dim = check_motion_domain(motion, "motion")
    if dim not in (2, 3):
        raise InputError(f"Expected `motion` of dimension 2 or 3 to animate, got dim={dim}.")
    shape = check_instance(shape, "shape", Shape, dim=dim)
    fps = check_number(fps, "fps", sign="positive")
    duration = check_number(duration, "duration", sign="positive")
    keys = _key_poses(motion, keyframes, times, dim)

    count = max(2, round(fps * duration))
    # Several trajectory samples per frame, so that the traces stay smooth at a low frame rate.
    dense = np.linspace(lo, hi, (count - 1) * _TRACE_STEPS + 1)
    scene = _scene(motion, shape, keys, dense[::_TRACE_STEPS], dense if trajectories else None)
    fig = _animation_figure(scene.all_points, dim, titled=bool(title))
    ax = fig.add_subplot(projection="3d" if dim == 3 else None)
    moving = _draw_animation_2d(ax, shape, scene) if dim == 2 else _draw_animation_3d(ax, shape, scene)
    ax.legend(handles=_animation_handles(scene), loc="upper left", fontsize="x-small", framealpha=0.8)
    if title is not None:
        ax.set_title(title)
    near = 0.5 * (hi - lo) / (count - 1)  # half a frame: a keyframe lights up in the frame nearest its time

    def update(i: int) -> None:
        t = dense[i * _TRACE_STEPS]
        moving.move(i, i * _TRACE_STEPS + 1)
        _light_ghosts(moving.ghosts, scene.key_times, t, near, three_d=dim == 3)
        moving.clock.set_text(f"t = {t:.2f}")

    return _write_animation(target, fig, update, count, fps, ffmpeg)


class _Moving(NamedTuple):
    """What changes from frame to frame of an animation.

    Attributes
    ----------
    move : callable
        ``move(i, shown)`` puts the shape at frame i and draws the first
        ``shown`` samples of each trajectory.
    ghosts : list of matplotlib artists
        One per keyframe, brightened while t is at the keyframe's parameter.
    clock : matplotlib Text
        Shows the current t.
    """

    move: Callable[[int, int], None]
    ghosts: list[Any]
    clock: Any


def _animation_figure(points: np.ndarray, dim: int, titled: bool) -> Figure:
    """A figure 6 inches (480 pixels) wide whose axes hold the points (P, d), with room for a title if titled.

    Made without pyplot (no window, nothing to close) and without a layout
    engine (which would lay out every frame again): margins are fixed in
    inches. A 2D figure's height follows the picture's aspect, rounded to an
    even number of pixels, which H.264 needs.
    """
    from matplotlib.figure import Figure

    if dim == 3:
        fig = Figure(figsize=(6.0, 4.5), dpi=_ANIMATION_DPI)
        fig.subplots_adjust(left=0.0, right=0.96, bottom=0.03, top=0.93 if titled else 1.0)
        return fig
    width, height = _extent(points)
    left, right, bottom, top = 0.6, 0.15, 0.5, 0.45 if titled else 0.15
    axes_height = float(np.clip((6.0 - left - right) * height / width, 1.6, 4.4))
    inches = 2 * round((axes_height + bottom + top) * _ANIMATION_DPI / 2) / _ANIMATION_DPI
    fig = Figure(figsize=(6.0, inches), dpi=_ANIMATION_DPI)
    fig.subplots_adjust(left=left / 6.0, right=1 - right / 6.0, bottom=bottom / inches, top=1 - top / inches)
    return fig


def _draw_animation_2d(ax: Axes, shape: Shape, scene: _Scene) -> _Moving:
    """The first frame: keyframe ghosts under the trajectories under the shape, in limits fixed for all frames."""
    from matplotlib.collections import LineCollection

    ghosts = []
    if scene.key_frames is not None:
        ghosts = _draw_key_poses_2d(ax, shape, scene, fill_alpha=0.08, linewidth=1.4, alpha=0.35, zorder=1)
    first = _segments(scene.frames[:1], scene.splits)
    body = ax.add_collection(LineCollection(first, colors="0.15", linewidths=1.8, zorder=4))
    paths = scene.paths
    traces = []
    if paths is not None:
        traces = ax.plot(paths[:1, :, 0], paths[:1, :, 1], color=_TRAJECTORY_COLOUR, linewidth=0.8, zorder=3)
    _fix_limits_2d(ax, scene.all_points)
    clock = ax.text(0.98, 0.03, "", transform=ax.transAxes, ha="right", va="bottom", fontsize="medium")

    def move(i: int, shown: int) -> None:
        body.set_segments(_segments(scene.frames[i : i + 1], scene.splits))
        for p, line in enumerate(traces):
            line.set_data(paths[:shown, p, 0], paths[:shown, p, 1])

    return _Moving(move, ghosts, clock)


def _fix_limits_2d(ax: Axes, points: np.ndarray) -> None:
    """Equal scales and limits holding the points (P, 2) with a margin: fixed, so that the frames do not jump."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = 0.06 * max(float(np.max(hi - lo)), 1e-9)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def _draw_animation_3d(ax: Axes, shape: Shape, scene: _Scene) -> _Moving:
    """The first frame: faint keyframe ghosts, the shaded shape, trajectories; the box fixed for all frames."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    triangles = np.asarray(shape.triangles)
    ghosts = []
    if scene.key_frames is not None:
        ghosts = _draw_key_poses_3d(ax, triangles, scene, alpha=0.18, edges=False)
    first = scene.frames[0][triangles]
    body = Poly3DCollection(first, facecolors=_shaded(first, "0.6", 0.9), edgecolors="0.3", linewidths=0.15)
    ax.add_collection3d(body)
    paths = scene.paths
    traces = [] if paths is None else _draw_paths_3d(ax, paths[:1])
    _set_box(ax, scene.all_points)
    clock = ax.text2D(0.98, 0.97, "", transform=ax.transAxes, ha="right", va="top", fontsize="medium")

    def move(i: int, shown: int) -> None:
        faces = scene.frames[i][triangles]
        body.set_verts(faces)
        body.set_facecolor(_shaded(faces, "0.6", 0.9))  # the light stays put while the faces turn
        for p, line in enumerate(traces):
            line.set_data_3d(*paths[:shown, p].T)

    return _Moving(move, ghosts, clock)


def _animation_handles(scene: _Scene) -> list[Any]:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [Line2D([], [], color="0.15", linewidth=1.8, label="shape")]
    if scene.key_frames is not None:
        handles.append(Patch(facecolor="tab:blue", alpha=0.3, label="keyframes"))
    if scene.paths is not None:
        handles.append(Line2D([], [], color=_TRAJECTORY_COLOUR, linewidth=0.8, label="trajectories"))
    return handles


def _write_animation(
    target: Path, fig: Figure, update: Callable[[int], None], count: int, fps: float, ffmpeg: str | None
) -> Path:
    """Write frames 0 … count-1 atomically: a GIF through Pillow, or H.264 MP4 through the ffmpeg binary given."""
    from matplotlib import animation, rc_context

    writer: Any = _gif_writer(fps) if ffmpeg is None else animation.FFMpegWriter(fps=fps, codec="h264")
    # As in Animation.save: savefig.bbox = "tight" (a user's style) would vary the frame size.
    settings = {"savefig.bbox": None, **({} if ffmpeg is None else {"animation.ffmpeg_path": ffmpeg})}

    def write(temporary: str) -> None:
        with rc_context(settings):
            writer.setup(fig, temporary, dpi=_ANIMATION_DPI)
            try:
                for i in range(count):
                    update(i)
                    writer.grab_frame()
            except BaseException:
                if ffmpeg is not None:  # end the ffmpeg process; the partial file is removed
                    with contextlib.suppress(Exception):
                        writer.finish()
                raise
            writer.finish()

    return write_atomic_with(target, write)


def _gif_writer(fps: float) -> Any:
    """A PillowWriter that reduces every frame to a palette as it comes.

    Pillow's own conversion of RGB frames while saving a GIF takes most of
    the time of a short animation; a fast octree per frame is several times
    quicker and looks the same for line drawings.
    """
    from io import BytesIO

    from matplotlib.animation import PillowWriter
    from PIL import Image

    class _PalettePillowWriter(PillowWriter):
        def setup(self, fig: Any, outfile: Any, dpi: float | None = None) -> None:
            super().setup(fig, outfile, dpi=dpi)
            self._images: list[Any] = []

        def grab_frame(self, **savefig_kwargs: Any) -> None:
            buffer = BytesIO()
            self.fig.savefig(buffer, **{**savefig_kwargs, "format": "rgba", "dpi": self.dpi})
            frame = Image.frombuffer("RGBA", self.frame_size, buffer.getbuffer(), "raw", "RGBA", 0, 1)
            self._images.append(frame.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE))

        def finish(self) -> None:
            self._images[0].save(
                self.outfile, save_all=True, append_images=self._images[1:], duration=round(1000 / self.fps), loop=0
            )

    return _PalettePillowWriter(fps=fps)


def _light_ghosts(
    ghosts: list[Any], key_times: np.ndarray | None, t: float, near: float, three_d: bool = False
) -> None:
    """Brighten the ghost of each keyframe while t is within ``near`` of its time; dim it again after.

    2D ghosts are outlines (alpha and width change), 3D ghosts meshes (the
    faces' alpha changes, keeping their shading).
    """
    if key_times is None:
        return
    for ghost, when in zip(ghosts, key_times):
        here = abs(t - when) <= near
        if three_d:
            colours = ghost.get_facecolor()
            colours[:, 3] = 0.45 if here else 0.18
            ghost.set_facecolor(colours)
        else:
            ghost.set_alpha(0.9 if here else 0.35)
            ghost.set_linewidth(2.4 if here else 1.4)


# --- files --------------------------------------------------------------------------------


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Save a figure atomically, the format chosen by the suffix.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Left open: the caller decides when to close it.
    path : str or path-like
        Ending in ``.png`` (150 dpi), ``.svg`` or ``.pdf``; the folder must exist.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    InputError
        For another suffix, or ``fig`` not a figure.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import tempfile, pathlib
    >>> import matplotlib.pyplot as plt
    >>> from affmotion.plotting import save_figure
    >>> fig, ax = plt.subplots()
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     save_figure(fig, pathlib.Path(folder) / "plot.png").read_bytes()[:4]
    b'\\x89PNG'
    >>> plt.close(fig)
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in FIGURE_FORMATS:
        raise InputError(f"Expected `path` to end in .png, .svg or .pdf, got {target.name!r}.")
    if not hasattr(fig, "savefig"):
        raise InputError(f"Expected `fig` to be a matplotlib Figure, got {type(fig).__name__}.")
    _matplotlib()
    fmt = suffix[1:]
    options: dict[str, Any] = {"format": fmt, "bbox_inches": "tight"}
    if fmt == "png":
        options["dpi"] = 150
    elif fmt == "svg":
        options["metadata"] = {"Date": None}
    else:
        options["metadata"] = {"CreationDate": None}
    return write_atomic_with(target, lambda temporary: fig.savefig(temporary, **options))
