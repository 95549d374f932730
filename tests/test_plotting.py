"""Tests for affmotion.plotting: figures, animations and atomic files.

The drawn data are checked against independent computations: inner products
from A(t) matrix by matrix, trajectories from ``AffineSplineMotion.apply``,
keyframe poses from the keyframe matrices applied one point at a time.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from affmotion import Keyframes, interpolate  # noqa: E402
from affmotion.plotting import animate, inner_products_figure, save_figure, snapshot_figure  # noqa: E402
from affmotion.shapes import Shape  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


def _rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


@pytest.fixture(scope="module")
def keys2():
    linear = [np.eye(2), _rot2(1.0) @ np.diag([1.5, 0.8]), _rot2(2.2) @ np.array([[1.0, 0.4], [0.0, 1.2]])]
    return Keyframes(linear=linear, translation=[[0, 0], [3, 1], [5, -1]], times=[0.0, 1.0, 2.5])


@pytest.fixture(scope="module")
def keys3():
    rot = Rotation.from_rotvec([[0, 0, 0], [0.4, 0.2, 0.9], [1.0, -0.3, 1.5]]).as_matrix()
    stretch = [np.eye(3), np.diag([1.4, 0.8, 1.0]), np.diag([0.7, 1.2, 1.3])]
    return Keyframes(
        linear=rot @ np.array(stretch), translation=[[0, 0, 0], [2, 1, 0], [4, 0, 1]], times=[0.0, 1.0, 2.0]
    )


@pytest.fixture(scope="module")
def motion2(keys2):
    return interpolate(keys2)


@pytest.fixture(scope="module")
def motion3(keys3):
    return interpolate(keys3)


class Protocol:
    """A motion of the bare protocol (like the baselines): no `apply`, no spline attributes; counts calls."""

    def __init__(self, motion):
        self._m = motion
        self.calls = 0
        self.domain = motion.domain
        self.dim = motion.dim

    def __call__(self, t):
        return self._m(t)

    def linear(self, t):
        self.calls += 1
        return self._m.linear(t)

    def translation(self, t):
        self.calls += 1
        return self._m.translation(t)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _legend_texts(ax):
    legend = ax.get_legend()
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()]


def _keyframe_lines(ax):
    return [line for line in ax.lines if line.get_gid() == "keyframe"]


# --- inner products ----------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["2d", "3d"])
def test_inner_products_of_one_motion(which, motion2, motion3, keys2, keys3):
    motion, keys = (motion2, keys2) if which == "2d" else (motion3, keys3)
    d = motion.dim
    fig = inner_products_figure(motion, times=keys.times, samples=50)
    assert isinstance(fig, Figure)
    ax, panel = fig.axes
    assert panel.get_xlabel() == "t" and panel.get_label() == "deviation"
    assert ax.get_ylabel() == "inner product qᵢᵀ A(t)ᵀ A(t) qⱼ"
    assert ax.get_title() == "Inner products of the unit axes under A(t)"
    pairs = [(i, j) for i in range(d) for j in range(i, d)]
    assert _legend_texts(ax) == [f"q{'₁₂₃'[i]}ᵀAᵀAq{'₁₂₃'[j]}" for i, j in pairs] + ["keyframes"]
    # keyframe lines at the given times
    assert [line.get_xdata()[0] for line in _keyframe_lines(ax)] == list(keys.times)
    # the curves: g_ij(t) computed matrix by matrix
    curves = [line for line in ax.lines if line.get_label().startswith("_:")]
    assert len(curves) == len(pairs)
    t = np.linspace(*motion.domain, 50)
    for line, (i, j) in zip(curves, pairs):
        np.testing.assert_allclose(line.get_xdata(), t)
        expected = [(a.T @ a)[i, j] for a in (motion.linear(s) for s in t)]
        np.testing.assert_allclose(line.get_ydata(), expected, rtol=1e-12, atol=1e-12)
    lo, hi = ax.get_xlim()
    assert lo < keys.times[0] and hi > keys.times[-1]  # the end lines are not hidden in the frame


def test_inner_products_of_several_motions(motion2, keys2):
    linear = interpolate(keys2, 1)
    fig = inner_products_figure({"cubic": motion2, "linear": Protocol(linear)}, times=keys2.times, title="Compare")
    ax = fig.axes[0]
    assert ax.get_title() == "Compare"
    assert _legend_texts(ax)[-3:] == ["cubic", "linear", "keyframes"]
    styles = {
        line.get_label().split(":")[0]: line.get_linestyle() for line in ax.lines if line.get_label().startswith("_")
    }
    assert styles["_cubic"] == "-" and styles["_linear"] == "--"
    # one colour per pair, shared by both motions
    colours = {}
    for line in ax.lines:
        if line.get_label().startswith("_") and ":" in line.get_label():
            colours.setdefault(line.get_label().split(":")[1], set()).add(line.get_color())
    assert len(colours) == 3 and all(len(c) == 1 for c in colours.values())
    assert len({next(iter(c)) for c in colours.values()}) == 3


def test_inner_products_with_test_vectors_and_axes(motion2):
    fig, ax = plt.subplots()
    q = np.array([[1.0, 1.0], [2.0, 0.0]])
    out = inner_products_figure(motion2, test_vectors=q, samples=20, ax=ax)
    assert out is fig
    assert ax.get_title() == "Inner products of the test vectors under A(t)"
    assert not _keyframe_lines(ax)
    assert _legend_texts(ax) == ["q₁ᵀAᵀAq₁", "q₁ᵀAᵀAq₂", "q₂ᵀAᵀAq₂"]
    g12 = next(line for line in ax.lines if line.get_label() == "_:01")
    t = np.linspace(*motion2.domain, 20)
    np.testing.assert_allclose(g12.get_ydata(), [q[0] @ motion2.linear(s).T @ motion2.linear(s) @ q[1] for s in t])


def test_inner_products_validation(motion2, motion3):
    with pytest.raises(
        ValueError,
        match=r"Expected `motions` to be a motion \(affmotion.Motion.*\), got str",
    ):
        inner_products_figure("motion")
    with pytest.raises(ValueError, match=r"`motions\['b'\]` to be a motion .* got int"):
        inner_products_figure({"a": motion2, "b": 3})
    with pytest.raises(ValueError, match=r"motions` of one dimension, got d=2 and d=3"):
        inner_products_figure({"a": motion2, "b": motion3})
    with pytest.raises(ValueError, match="at least one motion"):
        inner_products_figure({})
    with pytest.raises(ValueError, match=r"Expected `samples` to be an integer >= 2, got 1"):
        inner_products_figure(motion2, samples=1)
    with pytest.raises(ValueError, match=r"Expected `test_vectors` to have shape \(…, 2\), got \(3,\)"):
        inner_products_figure(motion2, test_vectors=[1, 0, 0])
    with pytest.raises(ValueError, match=r"Expected `times` to have shape \(1 dimensions\)|Expected `times`"):
        inner_products_figure(motion2, times=[[0, 1]])


# --- snapshots ---------------------------------------------------------------------------------


def test_snapshot_2d(motion2, keys2):
    shape = Shape.primitive("letter_k")
    fig = snapshot_figure(Protocol(motion2), shape, keyframes=keys2, count=7)
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x", "y")
    assert _legend_texts(ax) == [
        "7 instants, t = 0 (light) … 2.5 (dark)",
        "keyframe 1 (t = 0)", "keyframe 2 (t = 1)", "keyframe 3 (t = 2.5)",
        "point trajectories",
    ]  # fmt: skip
    assert ax.get_aspect() == 1.0
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    instants, *poses = lines
    assert len(instants.get_segments()) == 7
    start = np.linspace(*motion2.domain, 7)
    np.testing.assert_allclose(instants.get_segments()[3], motion2.apply(shape.polylines[0], start[3:4])[0])
    # keyframe poses: each matrix applied to each point
    for matrix, pose in zip(keys2.matrices, poses):
        expected = [matrix[:2, :2] @ p + matrix[:2, 2] for p in shape.polylines[0]]
        np.testing.assert_allclose(pose.get_segments()[0], expected, atol=1e-12)
    # trajectories follow shape points under the motion, densely sampled
    assert len(ax.lines) == 5
    t = np.linspace(*motion2.domain, 400)
    points = shape.points()
    for line in ax.lines:
        xy = np.stack([line.get_xdata(), line.get_ydata()], axis=1)
        start_positions = motion2.apply(points, [t[0]])[0]
        p = points[np.argmin(np.linalg.norm(start_positions - xy[0], axis=1))]
        np.testing.assert_allclose(xy, motion2.apply(p[None], t)[:, 0], atol=1e-12)


def test_snapshot_3d(motion3, keys3):
    shape = Shape.primitive("cube")
    fig = snapshot_figure(motion3, shape, keyframes=keys3, count=5, title="Cube")
    ax = fig.axes[0]
    assert ax.name == "3d"
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x", "y", "z")
    assert ax.get_title() == "Cube"
    assert _legend_texts(ax)[1:] == [
        "keyframe 1 (t = 0)",
        "keyframe 2 (t = 1)",
        "keyframe 3 (t = 2)",
        "point trajectories",
    ]
    meshes = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    assert len(meshes) == 1 + len(keys3)
    assert len(ax.lines) == 4
    # equal scales on all axes: box aspect proportional to the limits
    ranges = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    np.testing.assert_allclose(ax.get_box_aspect() / ax.get_box_aspect()[0], ranges / ranges[0], rtol=1e-6)


def test_snapshot_options(motion2, keys2):
    shape = Shape.primitive("circle")
    fig = snapshot_figure(motion2, shape, trajectories=False, count=1)
    ax = fig.axes[0]
    assert _legend_texts(ax) == ["t = 0"]
    assert not ax.lines
    assert ax.get_title() == "The shape along the motion (1 instant)"
    # keyframes as matrices, times given apart
    fig = snapshot_figure(motion2, shape, keyframes=keys2.matrices, times=[0, 1, 2])
    assert _legend_texts(fig.axes[0])[1:4] == ["keyframe 1 (t = 0)", "keyframe 2 (t = 1)", "keyframe 3 (t = 2)"]
    # times without keyframes highlight the motion's own poses there
    fig = snapshot_figure(motion2, shape, times=keys2.times, trajectories=False)
    poses = [c for c in fig.axes[0].collections if isinstance(c, LineCollection)][1:]
    for matrix, pose in zip(keys2.matrices, poses):
        np.testing.assert_allclose(
            pose.get_segments()[0], shape.polylines[0] @ matrix[:2, :2].T + matrix[:2, 2], atol=1e-9
        )
    # into given axes
    figure, axes = plt.subplots()
    assert snapshot_figure(motion2, shape, ax=axes) is figure


def test_snapshot_is_vectorised(motion2, motion3):
    for motion, shape in ((motion2, Shape.primitive("ellipses")), (motion3, Shape.primitive("sphere"))):
        counting = Protocol(motion)
        snapshot_figure(counting, shape, count=30, times=[0.0, 1.0])
        assert counting.calls <= 6  # a few batched calls, not one per sample


def test_snapshot_validation(motion2, motion3, keys3):
    square = Shape.primitive("square")
    with pytest.raises(ValueError, match=r"Expected `motion` to be a motion .* got ndarray"):
        snapshot_figure(np.eye(3), square)
    with pytest.raises(ValueError, match=r"Expected `shape` of dimension 3 like the motion, got dim=2"):
        snapshot_figure(motion3, square)
    with pytest.raises(ValueError, match=r"Expected `shape` to be an affmotion.shapes.Shape, got list"):
        snapshot_figure(motion2, [[0, 0], [1, 1]])
    with pytest.raises(ValueError, match=r"Expected `keyframes` of dimension 2 like the motion, got dim=3"):
        snapshot_figure(motion2, square, keyframes=keys3)
    with pytest.raises(ValueError, match=r"Expected `times` to have shape \(3,\), one per keyframe, got \(2,\)"):
        snapshot_figure(motion3, Shape.primitive("cube"), keyframes=keys3, times=[0, 1])
    with pytest.raises(ValueError, match=r"Expected `keyframes` to be Keyframes or matrices"):
        snapshot_figure(motion2, square, keyframes=np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match=r"Expected `count` to be an integer >= 1, got 0"):
        snapshot_figure(motion2, square, count=0)
    _, ax = plt.subplots()
    with pytest.raises(ValueError, match=r"Expected `ax` to be 3D axes"):
        snapshot_figure(motion3, Shape.primitive("cube"), ax=ax)
    ax3 = plt.figure().add_subplot(projection="3d")
    with pytest.raises(ValueError, match=r"Expected `ax` to be 2D axes"):
        snapshot_figure(motion2, square, ax=ax3)


# --- files -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("suffix", "check"), [
    (".png", lambda b: b.startswith(PNG)),
    (".svg", lambda b: b"<svg" in b),
    (".pdf", lambda b: b.startswith(b"%PDF")),
])  # fmt: skip
def test_save_figure_formats(tmp_path, motion2, motion3, keys2, suffix, check):
    figures = [
        inner_products_figure(motion2, times=keys2.times),
        snapshot_figure(motion2, Shape.primitive("ellipses"), keyframes=keys2),
        snapshot_figure(motion3, Shape.primitive("ellipsoid", resolution=8)),
    ]
    for k, fig in enumerate(figures):
        out = save_figure(fig, tmp_path / f"figure{k}{suffix}")
        assert out == tmp_path / f"figure{k}{suffix}"
        assert check(out.read_bytes())
        assert plt.fignum_exists(fig.number)  # left open for the caller
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"figure{k}{suffix}" for k in range(3)]


def test_save_figure_png_resolution_and_mode(tmp_path):
    from PIL import Image

    fig = plt.figure(figsize=(2, 1))
    fig.add_subplot().plot([0, 1])
    out = save_figure(fig, str(tmp_path / "small.PNG"))
    with Image.open(out) as image:
        assert image.info["dpi"][0] == pytest.approx(150, abs=0.5)
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_save_figure_errors(tmp_path):
    fig = plt.figure()
    with pytest.raises(ValueError, match=r"Expected `path` to end in .png, .svg or .pdf, got 'plot.jpg'"):
        save_figure(fig, tmp_path / "plot.jpg")
    with pytest.raises(ValueError, match=r"Expected `fig` to be a matplotlib Figure, got Axes"):
        save_figure(fig.add_subplot(), tmp_path / "plot.png")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        save_figure(fig, tmp_path / "missing" / "plot.png")
    assert not list(tmp_path.iterdir())


def test_save_figure_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "plot.png"
    target.write_bytes(b"old picture")
    os.chmod(target, 0o640)
    fig = plt.figure()

    def broken(path, **options):
        with open(path, "wb") as handle:
            handle.write(b"half a pict")
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(fig, target)
    assert target.read_bytes() == b"old picture"
    assert [p.name for p in tmp_path.iterdir()] == ["plot.png"]
    monkeypatch.undo()
    save_figure(fig, target)
    assert target.read_bytes().startswith(PNG)
    assert target.stat().st_mode & 0o777 == 0o640  # an existing file keeps its permissions
    assert [p.name for p in tmp_path.iterdir()] == ["plot.png"]


# --- animations --------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["2d", "3d"])
def test_animate_gif(tmp_path, which, motion2, motion3, keys2, keys3):
    from PIL import Image

    motion, keys, shape = (
        (Protocol(motion2), keys2, Shape.primitive("ellipses"))
        if which == "2d"
        else (Protocol(motion3), keys3, Shape.primitive("box"))
    )
    out = animate(motion, shape, tmp_path / "motion.gif", keyframes=keys, fps=8, duration=0.5, title="Moving")
    assert out == tmp_path / "motion.gif"
    with Image.open(out) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == 4
        assert gif.size[0] == 480 and gif.size[1] % 2 == 0
        assert gif.info["duration"] == pytest.approx(125, abs=10)  # GIF counts in hundredths of a second
        first = np.asarray(gif.convert("RGB"))
        gif.seek(3)
        last = np.asarray(gif.convert("RGB"))
    assert np.any(first != last)  # it moves
    assert [p.name for p in tmp_path.iterdir()] == ["motion.gif"]
    assert motion.calls <= 6  # positions of all frames in a few batched calls
    assert not plt.get_fignums()  # no pyplot figure left behind


def test_animate_without_keyframes_or_trajectories(tmp_path, motion2):
    out = animate(motion2, Shape.primitive("arrow"), tmp_path / "a.gif", fps=4, duration=0.25, trajectories=False)
    from PIL import Image

    with Image.open(out) as gif:
        assert gif.n_frames == 2  # at least the two ends


def test_animate_errors(tmp_path, motion2, motion3):
    arrow = Shape.primitive("arrow")
    with pytest.raises(ValueError, match=r"Expected `path` to end in .gif or .mp4, got 'motion.avi'"):
        animate(motion2, arrow, tmp_path / "motion.avi")
    with pytest.raises(ValueError, match=r"Expected `fps` to be a positive number, got 0"):
        animate(motion2, arrow, tmp_path / "motion.gif", fps=0)
    with pytest.raises(ValueError, match=r"Expected `duration` to be a positive number, got -1"):
        animate(motion2, arrow, tmp_path / "motion.gif", duration=-1)
    with pytest.raises(ValueError, match=r"Expected `shape` of dimension 3"):
        animate(motion3, arrow, tmp_path / "motion.gif")
    assert not list(tmp_path.iterdir())


def test_animate_is_atomic(tmp_path, monkeypatch, motion2):
    target = tmp_path / "motion.gif"
    target.write_bytes(b"old animation")
    calls = []
    original = Figure.savefig

    def flaky(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("renderer crashed")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", flaky)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        animate(motion2, Shape.primitive("square"), target, fps=8, duration=0.5)
    assert target.read_bytes() == b"old animation"
    assert [p.name for p in tmp_path.iterdir()] == ["motion.gif"]


def test_animate_mp4(tmp_path, motion2, keys2):
    pytest.importorskip("imageio_ffmpeg")
    out = animate(motion2, Shape.primitive("letter_k"), tmp_path / "motion.mp4", keyframes=keys2, fps=8, duration=0.5)
    assert out.read_bytes()[4:8] == b"ftyp"
    assert [p.name for p in tmp_path.iterdir()] == ["motion.mp4"]


def test_animate_mp4_needs_imageio_ffmpeg(tmp_path, monkeypatch, motion2):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(ImportError, match=r"MP4 needs imageio-ffmpeg: pip install 'affmotion\[mp4\]'"):
        animate(motion2, Shape.primitive("square"), tmp_path / "motion.mp4")
    assert not list(tmp_path.iterdir())


# --- optional dependency -------------------------------------------------------------------------


def test_missing_matplotlib(monkeypatch, tmp_path, motion2):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    message = r"^Plotting needs matplotlib: pip install 'affmotion\[plot\]'$"
    with pytest.raises(ImportError, match=message):
        inner_products_figure(motion2)
    with pytest.raises(ImportError, match=message):
        snapshot_figure(motion2, Shape.primitive("square"))
    with pytest.raises(ImportError, match=message):
        animate(motion2, Shape.primitive("square"), tmp_path / "a.gif")

    class FigureLike:
        def savefig(self, *args, **kwargs):
            raise AssertionError("not reached")

    with pytest.raises(ImportError, match=message):
        save_figure(FigureLike(), tmp_path / "a.png")


def test_import_is_lazy():
    code = "import sys, affmotion.plotting, affmotion.shapes; print('matplotlib' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"
