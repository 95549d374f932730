"""A motion shown in a notebook: an animated SVG of an object moved by it (Jupyter's ``_repr_html_``).

The SVG animates itself (SMIL ``<animate>`` of each polyline's points, looping),
so it needs no JavaScript, no widget and no running kernel: a saved notebook
still plays it. Planar motions move their shape's polylines; spatial ones the
edges of its mesh (or of its bounding box when the mesh has many), projected
orthographically onto a view from the front, the right and above. The
trajectories of a few of the object's points are drawn as still curves, and
the object at the ends of the domain in grey.
"""

from __future__ import annotations

import html

import numpy as np

from .._validation import check_positive_int
from ..model.motion import Motion
from ..model.shapes import Shape

__all__ = ["motion_html"]

_MAX_EDGES = 240
# Orthographic view of spatial motions: screen x, screen y (up) as rows, from the front, right, above.
_VIEW = np.array([[0.894, 0.447, 0.0], [-0.183, 0.365, 0.913]])


def _outline(shape: Shape) -> list[np.ndarray]:
    """The polylines (each (N, d)) that draw the shape."""
    if shape.dim == 2:
        return list(shape.polylines or ())
    vertices, triangles = shape.mesh()
    edges = np.unique(
        np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1), axis=0
    )
    if len(edges) > _MAX_EDGES:  # the bounding box instead
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
        return [corners[[a, b]] for a, b in pairs]
    return [vertices[[a, b]] for a, b in edges]


def motion_html(
    motion: Motion,
    shape: Shape | None = None,
    *,
    frames: int = 60,
    seconds: float = 3.0,
    width: int = 480,
    height: int = 320,
) -> str:
    """An inline, self-animating SVG of ``shape`` moved by ``motion`` over its domain.

    Parameters
    ----------
    motion : Motion
        Planar or spatial.
    shape : Shape, optional
        Default: the letter K (2D) or the unit cube (3D).
    frames : int, default 60
        Instants sampled uniformly over the domain; the animation loops through them.
    seconds : float, default 3
        Duration of one loop.
    width, height : int
        Size of the picture in pixels.

    Returns
    -------
    str
        HTML: one ``<svg>`` element.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.plotting.display import motion_html
    >>> keys = Keyframes(linear=[np.eye(2), np.diag([2.0, 1.0]), np.eye(2)], translation=[[0, 0], [1, 0], [2, 1]])
    >>> svg = motion_html(interpolate(keys), frames=12)
    >>> svg.startswith("<svg") and svg.count("<animate ") == len(__import__("affmotion").Shape.primitive("letter_k").polylines)
    True
    """
    frames = check_positive_int(frames, "frames", minimum=2)
    d = motion.dim
    shape = shape if shape is not None else Shape.primitive("letter_k" if d == 2 else "cube")
    lines = _outline(shape)
    lo, hi = motion.domain
    t = np.linspace(lo, hi, frames)
    points = np.concatenate(lines)
    moved = motion.apply(points, t)  # (frames, P, d)
    paths = motion.apply(shape.trajectory_points(6), np.linspace(lo, hi, 8 * frames))  # (T, K, d)

    def screen(x: np.ndarray) -> np.ndarray:
        return x if d == 2 else x @ _VIEW.T

    flat, trails = screen(moved), screen(paths)
    every = np.concatenate([flat.reshape(-1, 2), trails.reshape(-1, 2)])
    low, high = every.min(axis=0), every.max(axis=0)
    scale = 0.9 * min(width / max(high[0] - low[0], 1e-12), height / max(high[1] - low[1], 1e-12))
    centre = (low + high) / 2

    def pixels(x: np.ndarray) -> np.ndarray:  # screen (…, 2) → SVG pixels, y down
        return np.stack([width / 2 + scale * (x[..., 0] - centre[0]), height / 2 - scale * (x[..., 1] - centre[1])], -1)

    def points_text(xy: np.ndarray) -> str:
        return " ".join(f"{x:.1f},{y:.1f}" for x, y in xy)

    starts = np.cumsum([0] + [len(line) for line in lines])
    px = pixels(flat)
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" '
        f'style="background:#fff"><title>{html.escape(repr(motion))}</title>'
    ]
    for path in np.moveaxis(pixels(trails), 1, 0):
        parts.append(f'<polyline points="{points_text(path)}" fill="none" stroke="#bbb" stroke-width="1"/>')
    for k in (0, frames - 1):
        for a, b in zip(starts[:-1], starts[1:]):
            parts.append(f'<polyline points="{points_text(px[k, a:b])}" fill="none" stroke="#999" stroke-width="1"/>')
    for a, b in zip(starts[:-1], starts[1:]):
        values = ";".join(points_text(px[k, a:b]) for k in range(frames))
        parts.append(
            f'<polyline points="{points_text(px[0, a:b])}" fill="none" stroke="#1f77b4" stroke-width="2">'
            f'<animate attributeName="points" dur="{seconds:g}s" repeatCount="indefinite" values="{values}"/></polyline>'
        )
    parts.append("</svg>")
    return "".join(parts)
