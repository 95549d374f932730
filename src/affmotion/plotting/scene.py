"""What snapshots and animations draw: the keyframe poses chosen, the positions computed, the keyframes drawn.

A picture is computed first, as positions only (a ``_Scene``), then drawn by small helpers: one for 2D
and one for 3D where they differ. Snapshots and animations share the scene and the keyframe drawing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .._kernel.affine import apply_rows, rows_of
from .._validation import check_array, check_instance
from ..errors import InputError
from ..model.keyframes import Keyframes
from ..model.motion import Motion
from ..model.shapes import Shape
from .base import _KEY_COLOURS, _TRAJECTORY_COLOUR, _shaded, _thin

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

_MAX_KEY_POSES = 9  # keyframe poses a snapshot or an animation draws at most: one colour each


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


def _key_poses(motion: Motion, keyframes: Any, times: ArrayLike | None, dim: int, most: int) -> _KeyPoses | None:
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


def _positions(motion: Motion, points: np.ndarray, t: np.ndarray) -> np.ndarray:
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
    motion: Motion,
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
