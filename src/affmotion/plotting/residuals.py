"""The residual figure of a motion fit: each marker's distance to the fitted motion over time (``affmotion plot --residuals``).

Needs matplotlib (``affmotion[plot]``), imported lazily.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import InputError
from .base import _check_dpi, _check_size, _matplotlib

__all__ = ["residuals_figure"]


def residuals_figure(
    fits: Sequence[Mapping[str, Any]],
    names: Sequence[str] | None = None,
    *,
    title: str | None = None,
    size: Sequence[float] | None = None,
    dpi: float | None = None,
) -> Any:
    """A figure of the residuals per marker over time, one panel per fit.

    Parameters
    ----------
    fits : sequence of mapping
        The ``info["fit"]`` of motion files written by ``affmotion fit``
        (``times``, ``labels``, ``residuals`` (T × K, null in gaps), ``residual_rms``,
        ``length_unit``: ``"m"`` or absent for markers, drawn in millimetres; None for a BVH
        joint, drawn in the file's unit).
    names : sequence of str, optional
        Panel titles (default: the fits' sources).
    title : str, optional
    size : (width, height) in inches, optional
    dpi : float, optional

    Returns
    -------
    matplotlib.figure.Figure
        Residuals in millimetres (markers are read in metres), a BVH joint's in its file's unit; gaps
        are left blank; each panel's legend in as many columns as fit inside it.

    Raises
    ------
    InputError
        When a fit lacks its times, labels or residuals.

    Examples
    --------
    >>> fig = residuals_figure([{"times": [0, 1, 2], "labels": ["A"], "residuals": [[0.001], [None], [0.002]]}])
    >>> len(fig.axes), fig.axes[0].get_ylabel()
    (1, 'residual (mm)')
    """
    _matplotlib()
    from matplotlib.figure import Figure

    figsize = _check_size(size) or (8.0, 2.6 * len(fits) + 0.6)
    fig = Figure(figsize=figsize, dpi=_check_dpi(dpi), layout="constrained")
    axes = fig.subplots(len(fits), 1, squeeze=False)[:, 0]
    for i, (ax, fit) in enumerate(zip(axes, fits)):
        for key in ("times", "labels", "residuals"):
            if key not in fit:
                raise InputError(f"Expected the fit's `{key}` to draw its residuals; this fit has none.")
        times = np.asarray(fit["times"], dtype=float)
        residuals = np.array(
            [[np.nan if x is None else x for x in row] for row in fit["residuals"]], dtype=float
        ).reshape(times.size, -1)
        # Markers are read in metres and drawn in millimetres; a BVH joint's test points keep the file's unit.
        scale, unit = (1e3, "mm") if fit.get("length_unit", "m") == "m" else (1.0, "file units")
        for k, label in enumerate(fit["labels"]):
            rms = np.sqrt(np.nanmean(residuals[:, k] ** 2)) if np.isfinite(residuals[:, k]).any() else np.nan
            ax.plot(times, scale * residuals[:, k], lw=0.8, label=f"{label} (RMS {scale * rms:.2f} {unit})")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"residual ({unit})")
        ax.set_ylim(bottom=0.0)
        panel = names[i] if names is not None and i < len(names) else fit.get("source", "")
        ax.set_title(str(panel), fontsize="medium")
        _fitting_legend(fig, ax, len(fit["labels"]))
    if title:
        fig.suptitle(title)
    return fig


def _fitting_legend(fig: Any, ax: Any, count: int) -> None:
    """The legend in the panel's top right, in as many columns (at most 4) as fit inside the panel's width.

    A legend wider than its panel would make the constrained layout shrink the
    panel to make room (to a fifth of the figure with long labels): fewer
    columns, taller, keep the panel its width.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = (fig.canvas if hasattr(fig.canvas, "get_renderer") else FigureCanvasAgg(fig)).get_renderer()
    room = 0.95 * ax.get_window_extent(renderer).width
    for ncols in range(min(4, count), 0, -1):
        legend = ax.legend(fontsize="small", loc="upper right", ncols=ncols)
        if legend.get_window_extent(renderer).width <= room:
            return
    legend.set_loc("upper left")  # one column is still wider: let it run past the right edge, not the left
