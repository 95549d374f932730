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

One figure per module, on a shared base:

- :mod:`~affmotion.plotting.base` — the lazy matplotlib import, checks, axes, colours, legends, :func:`save_figure`;
- :mod:`~affmotion.plotting.scene` — the keyframe poses and positions snapshots and animations draw;
- :mod:`~affmotion.plotting.inner_products` — :func:`inner_products_figure`, the distortion figure;
- :mod:`~affmotion.plotting.snapshot` — :func:`snapshot_figure`;
- :mod:`~affmotion.plotting.animation` — :func:`animate`, GIF and MP4;
- :mod:`~affmotion.plotting.residuals` — the residuals of a motion fit;
- :mod:`~affmotion.plotting.display` — the animated SVG a notebook shows.
"""

from __future__ import annotations

# The constants are public as they were in the one module before: the messages and suffixes the figures use.
from .animation import ANIMATION_FORMATS as ANIMATION_FORMATS
from .animation import FFMPEG_MISSING as FFMPEG_MISSING
from .animation import animate
from .base import FIGURE_FORMATS as FIGURE_FORMATS
from .base import MATPLOTLIB_MISSING as MATPLOTLIB_MISSING
from .base import save_figure
from .inner_products import inner_products_figure
from .snapshot import snapshot_figure

__all__ = ["animate", "inner_products_figure", "save_figure", "snapshot_figure"]
