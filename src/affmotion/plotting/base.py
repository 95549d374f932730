"""What every figure of :mod:`affmotion.plotting` shares: matplotlib imported lazily, checks, axes, colours, saving.

matplotlib is optional (``pip install 'affmotion[plot]'``): :func:`_matplotlib`
imports it when a figure is drawn, never when this module is imported. Here
are the checks of a figure's size and resolution, the choice of evenly spread
items (:func:`_thin`), the sample count of curves, the shading of 3D faces,
the axes (new or given, a 3D box of one scale), the legend outside the axes,
and :func:`save_figure`, which writes a figure atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_array, check_number
from ..errors import InputError
from ..io import write_atomic_with
from ..model.motion import Motion

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["save_figure"]

MATPLOTLIB_MISSING = "Plotting needs matplotlib: pip install 'affmotion[plot]'"
FIGURE_FORMATS = (".png", ".svg", ".pdf")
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
_TRAJECTORY_COLOUR = "0.1"
_PNG_DPI = 150  # save_figure's default resolution, which curves are sampled for unless told another
_SAMPLES_PER_PIECE = 16  # inner-product samples per keyframe interval or spline piece, when not given
_SAMPLES = (400, 100_000)  # the fewest and the most of those
_LIGHT = np.array([-0.35, -0.55, 0.75]) / np.linalg.norm([-0.35, -0.55, 0.75])


def _matplotlib() -> Any:
    try:
        import matplotlib
    except ImportError as error:
        raise ImportError(MATPLOTLIB_MISSING) from error
    return matplotlib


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


def _default_samples(motion: Motion, keyframes: int) -> int:
    """Enough samples to resolve every one of the keyframe intervals and spline pieces (16 each), 400 … 100 000."""
    pieces = keyframes - 1
    breakpoints = getattr(motion, "breakpoints", None)  # not part of the motion protocol: baselines may lack it
    if breakpoints is not None:
        pieces = max(pieces, np.size(breakpoints) - 1)
    return int(np.clip(_SAMPLES_PER_PIECE * pieces, *_SAMPLES))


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
