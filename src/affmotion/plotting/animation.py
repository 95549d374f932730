"""The animation: the shape moving along the motion, written atomically as a GIF (Pillow) or an MP4 (ffmpeg).

MP4 output needs imageio-ffmpeg (``pip install 'affmotion[mp4]'``), imported
when an MP4 is asked for.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_instance, check_motion_domain, check_number, check_positive_int
from ..errors import InputError
from ..io import write_atomic_with
from ..model.keyframes import Keyframes
from ..model.motion import Motion
from ..model.shapes import Shape
from .base import _TRAJECTORY_COLOUR, _check_dpi, _check_size, _extent, _matplotlib, _set_box, _shaded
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

__all__ = ["animate"]

FFMPEG_MISSING = "MP4 needs imageio-ffmpeg: pip install 'affmotion[mp4]'"
ANIMATION_FORMATS = (".gif", ".mp4")
_TRACE_STEPS = 4  # trajectory samples per animation frame
_ANIMATION_DPI = 80
_ANIMATION_WIDTH = 6.0  # inches: 480 pixels at 80 dpi
_GIF_FPS = 50  # GIF delays are whole hundredths of a second, and viewers stretch those under 0.02 s


def animate(
    motion: Motion,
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
    >>> from affmotion.plotting.animation import _gif_delays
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
