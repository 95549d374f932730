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

from .._kernel.affine import apply_rows, rows_of
from .._validation import check_array, check_instance, check_motion_domain, check_number, check_positive_int
from ..errors import InputError
from ..io import write_atomic_with
from ..model.keyframes import Keyframes
from ..model.shapes import Shape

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
_TRACE_STEPS = 4  # trajectory samples per animation frame
_ANIMATION_DPI = 80
_ANIMATION_WIDTH = 6.0  # inches: 480 pixels at 80 dpi
_PNG_DPI = 150  # save_figure's default resolution, which curves are sampled for unless told another
_SAMPLES_PER_PIECE = 16  # inner-product samples per keyframe interval or spline piece, when not given
_SAMPLES = (400, 100_000)  # the fewest and the most of those
_KEYFRAME_LINES_PER_INCH = 4  # denser dotted lines than this make a moiré
_MAX_KEY_POSES = 9  # keyframe poses a snapshot or an animation draws at most: one colour each
_GIF_FPS = 50  # GIF delays are whole hundredths of a second, and viewers stretch those under 0.02 s
_INSTANTS_3D = "viridis"  # hue, not lightness, tells the 3D instants apart: the shading changes lightness
_LIGHT = np.array([-0.35, -0.55, 0.75]) / np.linalg.norm([-0.35, -0.55, 0.75])
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


# --- boundary checks and array kernels ----------------------------------------------------


def _matplotlib() -> Any:
    try:
        import matplotlib
    except ImportError as error:
        raise ImportError(MATPLOTLIB_MISSING) from error
    return matplotlib


class _KeyPoses(NamedTuple):
    """The keyframe poses a picture draws: at most a few of many, evenly spread.

    Attributes
    ----------
    linear : ndarray, shape (M', d, d)
    translation : ndarray, shape (M', d)
    times : ndarray, shape (M',), or None
    numbers : ndarray of int, shape (M',)
        Which of all the keyframes these are (0-based).
    total : int
        How many keyframes there are in all.
    """

    linear: np.ndarray
    translation: np.ndarray
    times: np.ndarray | None
    numbers: np.ndarray
    total: int


def _key_poses(motion: Any, keyframes: Any, times: ArrayLike | None, dim: int, most: int) -> _KeyPoses | None:
    """The poses to highlight, at most ``most`` of them, evenly spread over the keyframes (first and last kept).

    Without keyframes but with times, the motion's own poses at those times.
    """
    if times is not None:
        times = check_array(times, "times", ndim=1)
    if keyframes is None:
        if times is None:
            return None
        total, numbers = len(times), _thin(len(times), most)
        times = times[numbers]
        linear, translation = np.asarray(motion.linear(times), float), np.asarray(motion.translation(times), float)
        return _KeyPoses(linear, translation, times, numbers, total)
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
    numbers = _thin(len(keyframes), most)
    return _KeyPoses(
        np.asarray(keyframes.linear)[numbers],
        np.asarray(keyframes.translation)[numbers],
        None if times is None else times[numbers],
        numbers,
        len(keyframes),
    )


def _thin(count: int, most: int) -> np.ndarray:
    """Indices (k,) of at most ``most`` of ``count`` items, evenly spread, the first and the last among them."""
    if count <= most:
        return np.arange(count)
    if most == 1:
        return np.zeros(1, dtype=int)
    return np.unique(np.round(np.linspace(0, count - 1, most)).astype(int))


def _check_size(size: ArrayLike | None) -> tuple[float, float] | None:
    """A figure size (width, height) in inches, both positive, or None."""
    if size is None:
        return None
    width, height = check_array(size, "size", shape=(2,), sign="positive", expected="(width, height) in inches")
    return float(width), float(height)


def _check_dpi(dpi: float | None) -> float | None:
    """A resolution in dots per inch, positive, or None."""
    return None if dpi is None else check_number(dpi, "dpi", sign="positive")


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
    """A parameter as legends show it: ``0``, ``2.5``, ``0.333``, ``1126`` (no exponent below 10⁶)."""
    return f"{t:.3g}" if abs(t) < 1000 or abs(t) >= 1e6 else f"{t:.0f}"


def _new_axes(ax: Any, dim: int, figsize: tuple[float, float], dpi: float | None = None) -> tuple[Figure, Axes]:
    """The given axes, checked against the dimension, or new ones in a new pyplot figure.

    A new figure (``figsize`` in inches, ``dpi`` None for matplotlib's
    default) uses the constrained layout, which makes room for a legend
    outside the axes.
    """
    import matplotlib.pyplot as plt

    is_3d = getattr(ax, "name", None) == "3d"
    if ax is None:
        fig = plt.figure(figsize=figsize, dpi=dpi, layout="constrained")
        return fig, fig.add_subplot(projection="3d" if dim == 3 else None)
    if not hasattr(ax, "figure") or not hasattr(ax, "plot"):
        raise InputError(f"Expected `ax` to be matplotlib Axes, got {type(ax).__name__}.")
    if dim == 3 and not is_3d:
        raise InputError("Expected `ax` to be 3D axes (projection='3d') for a 3D motion, got 2D axes.")
    if dim == 2 and is_3d:
        raise InputError("Expected `ax` to be 2D axes for a 2D motion, got 3D axes.")
    return ax.figure, ax


def _legend_outside(ax: Axes, handles: list[Any], below: bool = False) -> None:
    """The legend beside the axes, or in two columns below them (a wide picture keeps its width).

    A tuple of artists is one entry showing them side by side, labelled by
    the first.
    """
    from matplotlib.legend_handler import HandlerTuple

    if below:
        place = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.14), "ncols": 2}
    else:
        place = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0)}
    labels = [(h[0] if isinstance(h, tuple) else h).get_label() for h in handles]
    ax.legend(
        handles,
        labels,
        handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)},
        borderaxespad=0.0,
        fontsize="small",
        **place,
    )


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
    key_frames : ndarray, shape (M', V, d), or None
        The vertices under each keyframe pose drawn: at most a few of many.
    key_times : ndarray, shape (M',), or None
        Those keyframes' parameters, when known.
    key_numbers : ndarray of int, shape (M',), or None
        Which of all the keyframes those are (0-based).
    key_total : int
        How many keyframes there are in all (0 without keyframes).
    paths : ndarray, shape (S, k, d), or None
        The trajectories of k tracked points, S samples each.
    all_points : ndarray, shape (P, d)
        Every point above: what the axes must hold.
    """

    frames: np.ndarray
    splits: list[int]
    key_frames: np.ndarray | None
    key_times: np.ndarray | None
    key_numbers: np.ndarray | None
    key_total: int
    paths: np.ndarray | None
    all_points: np.ndarray

    @property
    def thinned(self) -> bool:
        """Whether fewer keyframes are drawn than there are."""
        return self.key_frames is not None and len(self.key_frames) < self.key_total


def _scene(
    motion: Any,
    shape: Shape,
    keys: _KeyPoses | None,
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
    key_frames = key_times = key_numbers = paths = None
    if keys is not None:
        key_frames = apply_rows(rows_of(keys.linear, keys.translation), vertices)
        key_times, key_numbers = keys.times, keys.numbers
    if path_times is not None:
        tracked = _spread_points(shape.points(), 5 if shape.dim == 2 else 4)
        paths = _positions(motion, tracked, path_times)
    drawn = [a.reshape(-1, shape.dim) for a in (frames, key_frames, paths) if a is not None]
    total = 0 if keys is None else keys.total
    return _Scene(frames, splits, key_frames, key_times, key_numbers, total, paths, np.concatenate(drawn))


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
    samples: int | None = None,
    deviation: bool | None = None,
    title: str | None = None,
    size: ArrayLike | None = None,
    dpi: float | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Plot the inner products ``g_ij(t) = q_iᵀ A(t)ᵀ A(t) q_j`` over the domain, and their distance from rigid.

    The distortion plots of the paper (FIG. 1(d)–4, right): for a rigid
    motion and unit test vectors ``g_ii = 1`` and ``g_ij = 0`` for i ≠ j.
    One colour per pair i <= j, one line style per motion (solid for the
    first, then dashed, dash-dotted, dash-dot-dotted); keyframes dotted.

    A nearly rigid motion's curves sit on 0 and 1 however far from rigid
    it is; the panel below therefore shows, on a log scale, the largest
    ``|g_ij(t) − q_iᵀ q_j|`` (a rigid motion keeps every inner product:
    for the unit axes this is the largest entry of ``|AᵀA − I|``).

    Many keyframes stay legible: a curve with more samples than the figure
    has pixels across is drawn as its minimum and maximum in each pixel
    column (the same picture, a bounded number of points), and of more
    keyframes than 4 dotted lines per inch only evenly spread ones
    are drawn, the legend saying how many.

    Parameters
    ----------
    motions : motion or mapping of str to motion
        One motion, or several by label (e.g. ``{"optimised": m, "naive": n}``,
        the first drawn solid), all of one dimension d.
    times : array-like, shape (M,), optional
        Keyframe parameters, drawn as dotted vertical lines labelled "keyframes".
    test_vectors : array-like, shape (K, d), optional
        The vectors ``q_i``, used as given; default the unit axes.
    samples : int, optional
        Parameters per motion, evenly spaced over its domain (>= 2). Default
        16 per keyframe interval or spline piece (``motion.breakpoints``),
        whichever are more, at least 400 and at most 100 000.
    deviation : bool, optional
        Draw the panel of the distance from rigid; default True in a new
        figure, False in given axes (which cannot have it).
    title : str, optional
        Default "Inner products of the unit axes under A(t)".
    size : (float, float), optional
        A new figure's width and height in inches; default (7.5, 6.2), or
        (7.5, 4.5) without the deviation panel.
    dpi : float, optional
        The resolution the figure is meant for (default 150, that of
        :func:`save_figure`'s PNG): a new figure gets it, and the curves are
        resolved to its pixels.
    ax : matplotlib Axes, optional
        Draw into these axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (that of ``ax`` when given); ``fig.axes`` is
        the inner products, then the deviation panel if drawn.

    Raises
    ------
    ImportError
        Without matplotlib.
    InputError
        For an object that is not a motion, motions of different
        dimensions, ill-shaped test vectors or times, ``samples`` < 2, a
        size or dpi not positive, or ``deviation=True`` with ``ax``.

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
    >>> ax, panel = fig.axes
    >>> len(ax.get_legend().get_texts()), panel.get_xlabel(), panel.get_yscale()
    (6, 't', 'log')
    """
    _matplotlib()
    named, domains, d = _named_motions(motions)
    samples = None if samples is None else check_positive_int(samples, "samples", minimum=2)
    q = np.eye(d) if test_vectors is None else check_array(test_vectors, "test_vectors", shape=(None, d))
    if len(q) == 0:
        raise InputError(f"Expected `test_vectors` to have shape (K, {d}) with K >= 1, got {q.shape}.")
    keytimes = None if times is None else check_array(times, "times", ndim=1)
    if keytimes is not None and not keytimes.size:
        keytimes = None  # no lines and no legend entry, as without times
    if deviation and ax is not None:
        raise InputError("Expected `deviation` False or None with `ax`: the deviation panel needs a new figure.")
    size, dpi = _check_size(size), _check_dpi(dpi)

    fig, ax, panel = _inner_product_axes(ax, deviation is not False, size, dpi)
    width = float(fig.get_size_inches()[0])
    columns = int(np.ceil(width * (dpi or _PNG_DPI)))
    pairs = [(i, j) for i in range(len(q)) for j in range(i, len(q))]
    rows, cols = np.array(pairs).T
    if np.allclose(np.linalg.norm(q, axis=1), 1.0):
        _draw_rigid_levels(ax)
    deviations = []
    for k, (label, m) in enumerate(named.items()):
        t = np.linspace(*domains[label], samples or _default_samples(m, 0 if keytimes is None else len(keytimes)))
        g = _inner_products(m, t, q)
        _draw_inner_products(ax, *_envelope(t, g[:, rows, cols], columns), pairs, label, k)
        if panel is not None:
            deviations.append(_draw_deviation(panel, *_envelope(t, _rigid_deviation(g, q), columns), label, k))
    keyframes_label = None
    if keytimes is not None:
        shown = keytimes[_thin(len(keytimes), max(2, int(width * _KEYFRAME_LINES_PER_INCH)))]
        keyframes_label = "keyframes" if len(shown) == len(keytimes) else f"keyframes ({len(shown)} of {len(keytimes)})"
        for axes in (ax, panel) if panel is not None else (ax,):
            _draw_keyframe_lines(axes, shown)
    ax.set_xlim(*_parameter_limits(list(domains.values()), keytimes))
    ax.set_ylabel("inner product qᵢᵀ A(t)ᵀ A(t) qⱼ")
    what = "unit axes" if test_vectors is None else "test vectors"
    ax.set_title(f"Inner products of the {what} under A(t)" if title is None else title)
    ax.grid(True, alpha=0.25)
    _legend_outside(ax, _inner_product_handles(pairs, list(named), keyframes_label))
    if panel is not None:
        _finish_deviation_panel(panel, np.concatenate(deviations), test_vectors is None)
    (ax if panel is None else panel).set_xlabel("t")
    return fig


def _named_motions(motions: Any) -> tuple[dict[str, Any], dict[str, tuple[float, float]], int]:
    """The motions by label (one motion: label ""), their domains, and their one dimension d."""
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
    return named, {label: (lo, hi) for label, (lo, hi, _) in dims.items()}, d


def _inner_product_axes(
    ax: Any, deviation: bool, size: tuple[float, float] | None, dpi: float | None
) -> tuple[Figure, Axes, Axes | None]:
    """The given axes (no panel), or a new figure: the inner products above, the deviation panel below if asked."""
    import matplotlib.pyplot as plt

    if ax is not None:
        fig, ax = _new_axes(ax, 2, (7.5, 4.5))
        return fig, ax, None
    if not deviation:
        fig, ax = _new_axes(None, 2, size or (7.5, 4.5), dpi)
        return fig, ax, None
    fig = plt.figure(figsize=size or (7.5, 6.2), dpi=dpi, layout="constrained")
    ax, panel = fig.subplots(2, 1, sharex=True, height_ratios=(3.0, 1.6))
    panel.set_label("deviation")
    return fig, ax, panel


def _default_samples(motion: Any, keyframes: int) -> int:
    """Enough samples to resolve every one of the keyframe intervals and spline pieces (16 each), 400 … 100 000."""
    pieces = keyframes - 1
    breakpoints = getattr(motion, "breakpoints", None)  # not part of the motion protocol: baselines may lack it
    if breakpoints is not None:
        pieces = max(pieces, np.size(breakpoints) - 1)
    return int(np.clip(_SAMPLES_PER_PIECE * pieces, *_SAMPLES))


def _envelope(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Samples t (n,) and values y (n, ...) reduced to their minimum and maximum in each of ``columns`` bins.

    With more samples than the picture has pixel columns, a line through
    all of them paints in each column the range between its extremes and
    no more; so does a line through each bin's minimum and maximum, in two
    points at the bin's middle, since a continuous curve takes every value
    between the extremes of two neighbouring bins. Returns (t, y) as they
    were for n <= 2 * columns, else arrays of 2 * columns points.
    """
    if len(t) <= 2 * columns:
        return t, y
    starts = np.linspace(0, len(t), columns, endpoint=False).astype(int)
    ends = np.append(starts[1:], len(t)) - 1
    low, high = np.minimum.reduceat(y, starts, axis=0), np.maximum.reduceat(y, starts, axis=0)
    middle = (t[starts] + t[ends]) / 2
    return np.repeat(middle, 2), np.stack([low, high], axis=1).reshape(2 * columns, *y.shape[1:])


def _rigid_deviation(g: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``max_ij |g[m, i, j] − q_iᵀ q_j|`` of Gram matrices g (m, K, K) of test vectors q (K, d): shape (m,)."""
    return np.abs(g - q @ q.T).max(axis=(1, 2))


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
    ax: Axes, t: np.ndarray, values: np.ndarray, pairs: list[tuple[int, int]], label: str, k: int
) -> None:
    """The curves (t (n,), values (n, P), one column per pair) of the k-th motion: colour by pair, style by motion.

    The first motion is drawn a little bolder. Each curve's label
    ``_<motion>:<i><j>`` starts with an underscore, which keeps it out of
    automatic legends while naming it for tests and readers.
    """
    for p, (i, j) in enumerate(pairs):
        ax.plot(
            t,
            values[:, p],
            color=_pair_colour(p),
            linestyle=_motion_style(k),
            linewidth=1.8 if k == 0 else 1.4,
            label=f"_{label}:{i}{j}",
        )


def _draw_deviation(ax: Axes, t: np.ndarray, values: np.ndarray, label: str, k: int) -> np.ndarray:
    """The k-th motion's distance from rigid, values (n,) at t (n,), in its line style; returns what was drawn.

    Exact zeros (at rigid keyframes) are raised to 1e-300, which a log axis
    can place; the panel's limits then cut them off below.
    """
    drawn = np.maximum(values, 1e-300)
    ax.plot(
        t,
        drawn,
        color="0.15",
        linestyle=_motion_style(k),
        linewidth=1.5 if k == 0 else 1.2,
        label=f"_deviation:{label}",
    )
    return drawn


def _finish_deviation_panel(ax: Axes, drawn: np.ndarray, unit_axes: bool) -> None:
    """Log scale over at most 8 decades below the largest value drawn (dips to round-off would squash the rest)."""
    top = float(drawn.max())
    if top <= 1e-300:  # rigid everywhere: an empty panel about round-off
        top = 1e-15
    bottom = max(float(drawn.min()), top * 1e-8)
    if bottom >= top:
        bottom, top = top / 10, top * 10
    ax.set_yscale("log")
    ax.set_ylim(bottom / 1.5, top * 1.5)
    ax.set_ylabel("max |gᵢⱼ − qᵢᵀqⱼ|")
    what = "|AᵀA − I| (largest entry)" if unit_axes else "distance of the inner products from their rigid values"
    ax.set_title(f"Distance from rigid: {what}, log scale", fontsize="medium")
    ax.grid(True, which="major", alpha=0.25)


def _draw_keyframe_lines(ax: Axes, keytimes: np.ndarray) -> None:
    """Dotted vertical lines at the keyframes' parameters, with gid "keyframe" to find them again."""
    for t in keytimes:
        ax.axvline(t, color="0.4", linestyle=_KEYFRAME_STYLE, linewidth=1.2, zorder=1, gid="keyframe")


def _inner_product_handles(pairs: list[tuple[int, int]], labels: list[str], keyframes: str | None) -> list[Any]:
    """Legend entries: one per pair (its colour), one per motion when several (its style), the keyframes (label)."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=_pair_colour(p), linewidth=2, label=_pair_label(i, j)) for p, (i, j) in enumerate(pairs)
    ]
    if len(labels) > 1:
        handles += [
            Line2D([], [], color="0.25", linestyle=_motion_style(k), linewidth=1.5, label=label)
            for k, label in enumerate(labels)
        ]
    if keyframes is not None:
        handles.append(Line2D([], [], color="0.4", linestyle=_KEYFRAME_STYLE, linewidth=1.2, label=keyframes))
    return handles


def snapshot_figure(
    motion: Any,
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
    max_keyframes: int = _MAX_KEY_POSES,
    title: str | None = None,
    size: ArrayLike | None = None,
    dpi: float | None = None,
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
        Poses drawn as ghosts, each brightening while t is at its parameter;
        of many, ``max_keyframes`` evenly spread ones.
    times : array-like, shape (M,), optional
        The keyframes' parameters; default ``keyframes.times``.
    fps : float, default 24
        Frames per second; for a GIF at most 50.
    duration : float, default 4.0
        Seconds; the animation has ``max(2, round(fps * duration))`` frames,
        each shown for 1/fps s. A GIF's frame delays are whole hundredths of
        a second: they alternate (40 and 50 ms at 24 fps) so that every
        frame starts within 5 ms of its time, the total within 10 ms. Most
        viewers stretch delays under 20 ms, hence the limit of 50 fps.
    trajectories : bool, default True
        Trace the paths of up to five (2D) or four (3D) well spread points of
        ``shape.points()`` up to the current parameter.
    max_keyframes : int, default 9
        Keyframe ghosts drawn at most (>= 1), the first and last among them.
    title : str, optional
        Drawn above the axes; none by default.
    size : (float, float), optional
        Width and height in inches (rounded to an even number of pixels,
        which H.264 needs). Default 6 inches wide, and in 2D as high as the
        picture's aspect asks, in 3D 4.5 inches.
    dpi : float, optional
        Pixels per inch; default 80 (480 pixels across).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    InputError
        For another suffix, a GIF above 50 fps, or invalid arguments as in
        :func:`snapshot_figure`.
    ImportError
        Without matplotlib, or without imageio-ffmpeg for ``.mp4``.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.model.shapes import Shape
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
    if suffix == ".gif" and fps > _GIF_FPS:
        raise InputError(
            f"Expected `fps` <= {_GIF_FPS} for a GIF, got {fps:g}: its frames last whole hundredths of a second "
            "and viewers stretch those under 0.02 s; write .mp4 for more."
        )
    duration = check_number(duration, "duration", sign="positive")
    most = check_positive_int(max_keyframes, "max_keyframes", minimum=1)
    size, dpi = _check_size(size), _check_dpi(dpi) or _ANIMATION_DPI
    keys = _key_poses(motion, keyframes, times, dim, most)

    count = max(2, round(fps * duration))
    # Several trajectory samples per frame, so that the traces stay smooth at a low frame rate.
    dense = np.linspace(lo, hi, (count - 1) * _TRACE_STEPS + 1)
    scene = _scene(motion, shape, keys, dense[::_TRACE_STEPS], dense if trajectories else None)
    fig = _animation_figure(scene.all_points, dim, titled=bool(title), size=size, dpi=dpi)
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

    return _write_animation(target, fig, update, count, fps, ffmpeg, dpi)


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


def _animation_figure(
    points: np.ndarray, dim: int, titled: bool, size: tuple[float, float] | None, dpi: float
) -> Figure:
    """A figure whose axes hold the points (P, d), with room for a title if titled.

    Made without pyplot (no window, nothing to close) and without a layout
    engine (which would lay out every frame again): margins are fixed in
    inches. Without a size, it is 6 inches wide, and a 2D figure's height
    follows the picture's aspect. Both sides are rounded to an even number
    of pixels, which H.264 needs.
    """
    from matplotlib.figure import Figure

    width = _ANIMATION_WIDTH if size is None else size[0]
    if dim == 3:
        height = 4.5 if size is None else size[1]
    else:
        left, right, bottom, top = 0.6, 0.15, 0.5, 0.45 if titled else 0.15
        if size is None:
            extent_width, extent_height = _extent(points)
            axes_height = float(np.clip((width - left - right) * extent_height / extent_width, 1.6, 4.4))
            height = axes_height + bottom + top
        else:
            height = size[1]
    width, height = (max(2, 2 * round(side * dpi / 2)) / dpi for side in (width, height))
    fig = Figure(figsize=(width, height), dpi=dpi)
    if dim == 3:
        fig.subplots_adjust(left=0.0, right=0.96, bottom=0.03, top=0.93 if titled else 1.0)
    else:
        fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height)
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
        label = f"{len(scene.key_frames)} of {scene.key_total} keyframes" if scene.thinned else "keyframes"
        handles.append(Patch(facecolor="tab:blue", alpha=0.3, label=label))
    if scene.paths is not None:
        handles.append(Line2D([], [], color=_TRAJECTORY_COLOUR, linewidth=0.8, label="trajectories"))
    return handles


def _write_animation(
    target: Path,
    fig: Figure,
    update: Callable[[int], None],
    count: int,
    fps: float,
    ffmpeg: str | None,
    dpi: float,
) -> Path:
    """Write frames 0 … count-1 atomically: a GIF through Pillow, or H.264 MP4 through the ffmpeg binary given."""
    from matplotlib import animation, rc_context

    writer: Any = _gif_writer(fps, count) if ffmpeg is None else animation.FFMpegWriter(fps=fps, codec="h264")
    # As in Animation.save: savefig.bbox = "tight" (a user's style) would vary the frame size.
    settings = {"savefig.bbox": None, **({} if ffmpeg is None else {"animation.ffmpeg_path": ffmpeg})}

    def write(temporary: str) -> None:
        with rc_context(settings):
            writer.setup(fig, temporary, dpi=dpi)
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


def _gif_delays(count: int, fps: float) -> np.ndarray:
    """Delays (count,) in milliseconds, whole hundredths of a second, of GIF frames meant to last 1/fps each.

    Frame i starts at the hundredth of a second nearest to i / fps, so that
    no frame is more than 5 ms early or late and the delays add up to within
    5 ms of count / fps: at 24 fps they alternate 40 and 50 ms, where a
    constant 40 ms (Pillow's rounding of 1000 / 24 down to a hundredth)
    plays 4 % fast.

    Examples
    --------
    >>> from affmotion.plotting import _gif_delays
    >>> delays = _gif_delays(24, 24)
    >>> delays[:6].tolist(), int(delays.sum())
    ([40, 40, 50, 40, 40, 40], 1000)
    """
    starts = np.floor(np.arange(count + 1) * 100.0 / fps + 0.5)  # in hundredths; floor(x + 0.5) rounds halves up
    return (10 * np.diff(starts)).astype(int)


def _gif_writer(fps: float, count: int) -> Any:
    """A PillowWriter that reduces every frame to a palette as it comes, and keeps exact time.

    Pillow's own conversion of RGB frames while saving a GIF takes most of
    the time of a short animation; a fast octree per frame is several times
    quicker and looks the same for line drawings. The delays are those of
    :func:`_gif_delays`.
    """
    from io import BytesIO

    from matplotlib.animation import PillowWriter
    from PIL import Image

    delays = _gif_delays(count, fps).tolist()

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
                self.outfile,
                save_all=True,
                append_images=self._images[1:],
                duration=delays[: len(self._images)],
                loop=0,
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


def save_figure(fig: Figure, path: str | os.PathLike[str], *, dpi: float | None = None, crop: bool = True) -> Path:
    """Save a figure atomically, the format chosen by the suffix.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Left open: the caller decides when to close it.
    path : str or path-like
        Ending in ``.png``, ``.svg`` or ``.pdf``; the folder must exist.
    dpi : float, optional
        Pixels per inch of a PNG (default 150; also the resolution of
        images inside an SVG or PDF).
    crop : bool, default True
        Trim the white margins (``bbox_inches="tight"``). With False the
        file keeps the figure's size: a PNG is exactly its width and height
        in inches times ``dpi`` pixels.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    InputError
        For another suffix, ``fig`` not a figure, or ``dpi`` not positive.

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
    dpi = _check_dpi(dpi) or _PNG_DPI
    _matplotlib()
    fmt = suffix[1:]
    options: dict[str, Any] = {"format": fmt, "bbox_inches": "tight" if crop else None, "dpi": dpi}
    if fmt == "svg":
        options["metadata"] = {"Date": None}
    else:
        options["metadata"] = {"CreationDate": None}
    from matplotlib import rc_context

    def write(temporary: str) -> None:
        with rc_context({"savefig.bbox": None}):  # uncropped means uncropped, whatever a user's style says
            fig.savefig(temporary, **options)

    return write_atomic_with(target, write)
