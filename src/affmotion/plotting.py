"""Pictures of motions: distortion plots, snapshots along the path, animations.

Every function takes any object of the *motion protocol*: ``linear(t)`` of
shape (..., d, d), ``translation(t)`` of shape (..., d), ``domain`` (a, b)
and ``dim`` — an :class:`~affmotion.AffineSplineMotion` or a baseline motion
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
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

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
_TRAJECTORY_COLOUR = "0.1"
_TRAJECTORY_SAMPLES = 400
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
    """Positions ``v(t) + A(t) x`` of points (N, d) at parameters (m,): shape (m, N, d)."""
    linear = np.asarray(motion.linear(t), dtype=float)
    translation = np.asarray(motion.translation(t), dtype=float)
    return translation[:, None, :] + np.einsum("mij,nj->mni", linear, points)


def _pose(linear: np.ndarray, translation: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, d) under the affine maps (M, d, d), (M, d): shape (M, N, d)."""
    return translation[:, None, :] + np.einsum("mij,nj->mni", linear, points)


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
    limits = _box_limits(points)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_zlim(*limits[2])
    ax.set_box_aspect(tuple(limits[:, 1] - limits[:, 0]))
    from matplotlib.ticker import MaxNLocator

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
    return f"{t:.3g}"


def _new_axes(ax: Any, dim: int, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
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
    if below:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.14), borderaxespad=0.0,
                  fontsize="small", ncols=2)  # fmt: skip
    else:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize="small")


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
    from matplotlib.lines import Line2D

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

    fig, ax = _new_axes(ax, 2, (7.5, 4.5))
    pairs = [(i, j) for i in range(len(q)) for j in range(i, len(q))]
    if np.allclose(np.linalg.norm(q, axis=1), 1.0):  # the values of a rigid motion
        for level in (0.0, 1.0):
            ax.axhline(level, color="0.8", linewidth=0.8, zorder=0)
    for k, (label, m) in enumerate(named.items()):
        lo, hi, _ = dims[label]
        t = np.linspace(lo, hi, samples)
        aq = np.einsum("mij,kj->mki", np.asarray(m.linear(t), float), q)
        g = np.einsum("mki,mli->mkl", aq, aq)
        style = _STYLES[k % len(_STYLES)]
        for p, (i, j) in enumerate(pairs):
            ax.plot(t, g[:, i, j], color=_PAIR_COLOURS[p % len(_PAIR_COLOURS)], linestyle=style,
                    linewidth=1.8 if k == 0 else 1.4, label=f"_{label}:{i}{j}")  # fmt: skip
    handles = [
        Line2D([], [], color=_PAIR_COLOURS[p % len(_PAIR_COLOURS)], linewidth=2,
               label=f"q{str(i + 1).translate(_SUBSCRIPTS)}ᵀAᵀAq{str(j + 1).translate(_SUBSCRIPTS)}")
        for p, (i, j) in enumerate(pairs)
    ]  # fmt: skip
    if len(named) > 1:
        handles += [
            Line2D([], [], color="0.25", linestyle=_STYLES[k % len(_STYLES)], linewidth=1.5, label=label)
            for k, label in enumerate(named)
        ]
    if keytimes is not None and keytimes.size:
        for t in keytimes:
            ax.axvline(t, color="0.4", linestyle=(0, (1, 2)), linewidth=1.2, zorder=1, gid="keyframe")
        handles.append(Line2D([], [], color="0.4", linestyle=(0, (1, 2)), linewidth=1.2, label="keyframes"))
    lo = min(v[0] for v in dims.values())
    hi = max(v[1] for v in dims.values())
    if keytimes is not None and keytimes.size:
        lo, hi = min(lo, float(keytimes.min())), max(hi, float(keytimes.max()))
    pad = 0.012 * (hi - lo)  # keyframe lines at the ends stay visible
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_xlabel("t")
    ax.set_ylabel("inner product qᵢᵀ A(t)ᵀ A(t) qⱼ")
    what = "unit axes" if test_vectors is None else "test vectors"
    ax.set_title(f"Inner products of the {what} under A(t)" if title is None else title)
    ax.grid(True, alpha=0.25)
    _legend_outside(ax, handles)
    return fig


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
    ax : matplotlib Axes, optional
        2D axes for a 2D motion, 3D axes (``projection="3d"``) for a 3D one.

    Returns
    -------
    matplotlib.figure.Figure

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

    vertices, splits = _shape_vertices(shape)
    instants = np.linspace(lo, hi, count)
    frames = _positions(motion, vertices, instants)  # (count, V, d)
    greys = [str(g) for g in np.linspace(0.78, 0.38, count)] if count > 1 else ["0.5"]
    key_frames = None if keys is None else _pose(keys[0], keys[1], vertices)
    paths = None
    if trajectories:
        chosen = _spread_points(shape.points(), 5 if dim == 2 else 4)
        paths = _positions(motion, chosen, np.linspace(lo, hi, _TRAJECTORY_SAMPLES))  # (S, k, d)
    everything = [frames.reshape(-1, dim)]
    everything += [] if key_frames is None else [key_frames.reshape(-1, dim)]
    everything += [] if paths is None else [paths.reshape(-1, dim)]
    everything = np.concatenate(everything)
    below = False
    if dim == 2:
        width, height = _extent(everything)
        below = width > 1.3 * height  # a wide picture: legend underneath, the axes get the full width
        if below:
            size = (8.0, float(np.clip(7.2 * height / width, 2.2, 6.0)) + 2.0)
        else:
            size = (3.2 + float(np.clip(5.0 * width / height, 2.5, 5.0)), 5.5)
    else:
        size = (8.0, 5.5)
    fig, ax = _new_axes(ax, dim, size)

    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [
        Line2D([], [], color="0.55", linewidth=1.2,
               label=f"{count} instants, t = {_time_label(lo)} (light) … {_time_label(hi)} (dark)"
               if count > 1 else f"t = {_time_label(lo)}")
    ]  # fmt: skip
    if dim == 2:
        from matplotlib.collections import LineCollection, PolyCollection

        colours = [g for g in greys for _ in shape.polylines]
        ax.add_collection(LineCollection(_segments(frames, splits), colors=colours, linewidths=0.9, zorder=1))
        if key_frames is not None:
            for k, frame in enumerate(key_frames):
                colour = _KEY_COLOURS[k % len(_KEY_COLOURS)]
                fills = _closed_segments(shape, frame[None], splits)
                if fills:
                    ax.add_collection(PolyCollection(fills, facecolors=colour, alpha=0.15, edgecolors="none", zorder=2))
                ax.add_collection(
                    LineCollection(_segments(frame[None], splits), colors=colour, linewidths=2.0, zorder=3)
                )
        if paths is not None:
            ax.plot(paths[..., 0], paths[..., 1], color=_TRAJECTORY_COLOUR, linewidth=0.8, alpha=0.85, zorder=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.margins(0.05)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        tri = np.asarray(shape.triangles)
        polys = frames[:, tri].reshape(-1, 3, 3)
        faces = np.concatenate([_shaded(frames[i][tri], greys[i], 0.2) for i in range(count)])
        ax.add_collection3d(Poly3DCollection(polys, facecolors=faces, edgecolors="none"))
        if key_frames is not None:
            for k, frame in enumerate(key_frames):
                colour = _KEY_COLOURS[k % len(_KEY_COLOURS)]
                ax.add_collection3d(Poly3DCollection(frame[tri], facecolors=_shaded(frame[tri], colour, 0.55),
                                                     edgecolors=colour, linewidths=0.2))  # fmt: skip
        if paths is not None:
            for p in range(paths.shape[1]):
                ax.plot(paths[:, p, 0], paths[:, p, 1], paths[:, p, 2], color=_TRAJECTORY_COLOUR, linewidth=0.8)
        _set_box(ax, everything)
    if keys is not None:
        key_times = keys[2]
        if len(keys[0]) <= len(_KEY_COLOURS):
            for k in range(len(keys[0])):
                when = "" if key_times is None else f" (t = {_time_label(key_times[k])})"
                colour = _KEY_COLOURS[k]
                handles.append(Patch(facecolor=colour, edgecolor=colour, alpha=0.6, label=f"keyframe {k + 1}{when}"))
        else:
            handles.append(
                Patch(facecolor="tab:blue", edgecolor="tab:blue", alpha=0.6, label=f"{len(keys[0])} keyframes")
            )
    if paths is not None:
        handles.append(Line2D([], [], color=_TRAJECTORY_COLOUR, linewidth=0.8, label="point trajectories"))
    if title is None:
        title = (
            f"The shape along the motion ({count} instant{'s' if count != 1 else ''}"
            + ("" if keys is None else f", {len(keys[0])} keyframe{'s' if len(keys[0]) != 1 else ''}")
            + ")"
        )
    ax.set_title(title)
    _legend_outside(ax, handles, below=below)
    return fig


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
    title : str, optional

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
    mpl = _matplotlib()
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

    from matplotlib import animation
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    dpi = 80
    count = max(2, round(fps * duration))
    steps = 4  # trajectory samples per frame
    dense = np.linspace(lo, hi, (count - 1) * steps + 1)
    vertices, splits = _shape_vertices(shape)
    frames = _positions(motion, vertices, dense[::steps])  # (count, V, d)
    key_frames = None if keys is None else _pose(keys[0], keys[1], vertices)
    paths = _positions(motion, _spread_points(shape.points(), 5 if dim == 2 else 4), dense) if trajectories else None

    everything = [frames.reshape(-1, dim)] + ([] if key_frames is None else [key_frames.reshape(-1, dim)])
    everything += [] if paths is None else [paths.reshape(-1, dim)]
    everything = np.concatenate(everything)
    # No pyplot (no window, nothing to close) and no layout engine (which would lay out every frame);
    # even pixel sizes for H.264.
    if dim == 2:
        width, height = _extent(everything)
        left, right, bottom, top = 0.6, 0.15, 0.5, 0.45 if title else 0.15
        axes_height = float(np.clip((6.0 - left - right) * height / width, 1.6, 4.4))
        pixels = 2 * round((axes_height + bottom + top) * dpi / 2)
        fig = Figure(figsize=(6.0, pixels / dpi), dpi=dpi)
        h = pixels / dpi
        fig.subplots_adjust(left=left / 6.0, right=1 - right / 6.0, bottom=bottom / h, top=1 - top / h)
    else:
        fig = Figure(figsize=(6.0, 4.5), dpi=dpi)
        fig.subplots_adjust(left=0.0, right=0.96, bottom=0.03, top=0.93 if title else 1.0)
    handles: list[Any] = [Line2D([], [], color="0.15", linewidth=1.8, label="shape")]
    if key_frames is not None:
        handles.append(Patch(facecolor="tab:blue", alpha=0.3, label="keyframes"))
    if paths is not None:
        handles.append(Line2D([], [], color=_TRAJECTORY_COLOUR, linewidth=0.8, label="trajectories"))
    key_times = None if keys is None else keys[2]
    near = 0.5 * (hi - lo) / (count - 1) if count > 1 else 0.0

    if dim == 2:
        from matplotlib.collections import LineCollection, PolyCollection

        ax = fig.add_subplot()
        ghosts = []
        if key_frames is not None:
            for k, frame in enumerate(key_frames):
                colour = _KEY_COLOURS[k % len(_KEY_COLOURS)]
                fills = _closed_segments(shape, frame[None], splits)
                if fills:
                    ax.add_collection(PolyCollection(fills, facecolors=colour, alpha=0.08, edgecolors="none", zorder=1))
                ghosts.append(ax.add_collection(LineCollection(_segments(frame[None], splits), colors=colour,
                                                               linewidths=1.4, alpha=0.35, zorder=2)))  # fmt: skip
        body = ax.add_collection(LineCollection(_segments(frames[:1], splits), colors="0.15", linewidths=1.8, zorder=4))
        traces = (
            []
            if paths is None
            else ax.plot(paths[:1, :, 0], paths[:1, :, 1], color=_TRAJECTORY_COLOUR, linewidth=0.8, zorder=3)
        )
        lo_xy, hi_xy = everything.min(axis=0), everything.max(axis=0)
        pad = 0.06 * max(float(np.max(hi_xy - lo_xy)), 1e-9)
        ax.set_xlim(lo_xy[0] - pad, hi_xy[0] + pad)
        ax.set_ylim(lo_xy[1] - pad, hi_xy[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        clock = ax.text(0.98, 0.03, "", transform=ax.transAxes, ha="right", va="bottom", fontsize="medium")

        def update(i: int) -> None:
            body.set_segments(_segments(frames[i : i + 1], splits))
            for p, line in enumerate(traces):
                line.set_data(paths[: i * steps + 1, p, 0], paths[: i * steps + 1, p, 1])
            _light_ghosts(ghosts, key_times, dense[i * steps], near)
            clock.set_text(f"t = {dense[i * steps]:.2f}")

    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax = fig.add_subplot(projection="3d")
        tri = np.asarray(shape.triangles)
        ghosts = []
        if key_frames is not None:
            for k, frame in enumerate(key_frames):
                colour = _KEY_COLOURS[k % len(_KEY_COLOURS)]
                ghosts.append(ax.add_collection3d(Poly3DCollection(frame[tri], facecolors=_shaded(frame[tri], colour, 0.18),
                                                                   edgecolors="none")))  # fmt: skip
        body = Poly3DCollection(
            frames[0][tri], facecolors=_shaded(frames[0][tri], "0.6", 0.9), edgecolors="0.3", linewidths=0.15
        )
        ax.add_collection3d(body)
        traces = [] if paths is None else [
            ax.plot(paths[:1, p, 0], paths[:1, p, 1], paths[:1, p, 2], color=_TRAJECTORY_COLOUR, linewidth=0.8)[0]
            for p in range(paths.shape[1])
        ]  # fmt: skip
        _set_box(ax, everything)
        clock = ax.text2D(0.98, 0.97, "", transform=ax.transAxes, ha="right", va="top", fontsize="medium")

        def update(i: int) -> None:
            polys = frames[i][tri]
            body.set_verts(polys)
            body.set_facecolor(_shaded(polys, "0.6", 0.9))
            for p, line in enumerate(traces):
                line.set_data_3d(
                    paths[: i * steps + 1, p, 0], paths[: i * steps + 1, p, 1], paths[: i * steps + 1, p, 2]
                )
            _light_ghosts(ghosts, key_times, dense[i * steps], near, three_d=True)
            clock.set_text(f"t = {dense[i * steps]:.2f}")

    ax.legend(handles=handles, loc="upper left", fontsize="x-small", framealpha=0.8)
    if title is not None:
        ax.set_title(title)

    if ffmpeg is None:
        writer: Any = _gif_writer(fps)
    else:
        writer = animation.FFMpegWriter(fps=fps, codec="h264")

    def write(temporary: str) -> None:
        with mpl.rc_context({"savefig.bbox": None, **({} if ffmpeg is None else {"animation.ffmpeg_path": ffmpeg})}):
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
            self._images[0].save(self.outfile, save_all=True, append_images=self._images[1:],
                                 duration=round(1000 / self.fps), loop=0)  # fmt: skip

    return _PalettePillowWriter(fps=fps)


def _light_ghosts(
    ghosts: list[Any], key_times: np.ndarray | None, t: float, near: float, three_d: bool = False
) -> None:
    """Brighten the ghost of a keyframe while the current parameter is at its time."""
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
