"""The distortion figure: the inner products ``q_iᵀ A(t)ᵀ A(t) q_j`` over the domain, and their distance from rigid."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_array, check_motion_domain, check_positive_int
from ..errors import InputError
from ..model.motion import Motion
from .base import (
    _KEY_COLOURS,
    _PNG_DPI,
    _check_dpi,
    _check_size,
    _default_samples,
    _legend_outside,
    _matplotlib,
    _new_axes,
    _thin,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["inner_products_figure"]

_PAIR_COLOURS = _KEY_COLOURS + ("tab:gray",)
_STYLES = ("-", "--", "-.", (0, (6, 2, 1, 2, 1, 2)))  # never dotted: dotted marks keyframes
_KEYFRAME_STYLE = (0, (1, 2))
_KEYFRAME_LINES_PER_INCH = 4  # denser dotted lines than this make a moiré
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def inner_products_figure(
    motions: Motion | Mapping[str, Motion],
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


def _named_motions(
    motions: Motion | Mapping[str, Motion],
) -> tuple[dict[str, Motion], dict[str, tuple[float, float]], int]:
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


def _inner_products(motion: Motion, t: np.ndarray, q: np.ndarray) -> np.ndarray:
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
