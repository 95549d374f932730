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
from affmotion.model.shapes import Shape  # noqa: E402
from affmotion.plotting import animate, inner_products_figure, save_figure, snapshot_figure  # noqa: E402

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


MANY = 3000


@pytest.fixture(scope="module")
def many2():
    """3 000 keyframes of a random planar walk, turning and stretching: far more than a figure has room for."""
    rng = np.random.default_rng(12)
    angles = np.cumsum(rng.normal(0, 0.3, MANY))
    linear = np.array([_rot2(a) for a in angles]) * (1 + 0.3 * rng.random((MANY, 1, 2)))
    translation = np.cumsum(rng.normal(0, 1, (MANY, 2)), axis=0)
    return Keyframes(linear=linear, translation=translation, times=np.linspace(0, 30, MANY))


@pytest.fixture(scope="module")
def many3():
    rng = np.random.default_rng(13)
    rotations = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.1, (MANY, 3)), axis=0)).as_matrix()
    translation = np.cumsum(rng.normal(0, 0.5, (MANY, 3)), axis=0)
    return Keyframes(linear=rotations, translation=translation, times=np.arange(MANY, dtype=float))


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


def _inner_product_curves(ax):
    return [line for line in ax.lines if line.get_label().startswith("_") and ":" in line.get_label()]


def test_inner_products_of_many_keyframes_stay_bounded_and_faithful(many2):
    """12 (a): at 3 000 keyframes, a bounded number of artists and points, and the curves' extremes kept."""
    motion = interpolate(many2)
    fig = inner_products_figure(motion, times=many2.times)
    ax, panel = fig.axes
    columns = int(np.ceil(7.5 * 150))  # the figure's width in pixels at save_figure's 150 dpi
    curves = _inner_product_curves(ax)
    assert len(curves) == 3
    assert all(len(line.get_xdata()) <= 2 * columns for line in curves + panel.lines)
    keyframe_lines = _keyframe_lines(ax)
    assert len(keyframe_lines) == 30  # 4 per inch of 7.5 inches, not 3 000
    assert _legend_texts(ax)[-1] == "keyframes (30 of 3000)"
    drawn = [line.get_xdata()[0] for line in keyframe_lines]
    assert drawn[0] == many2.times[0] and drawn[-1] == many2.times[-1] and set(drawn) <= set(many2.times)
    assert len(ax.lines) + len(panel.lines) <= 2 * 30 + 3 + 1 + 2  # curves, keyframe lines, deviation, levels
    # 16 samples per keyframe interval, reduced to each pixel column's extremes: computed here matrix by matrix
    t = np.linspace(*motion.domain, 16 * (MANY - 1))
    a = motion.linear(t)
    gram = np.matmul(np.swapaxes(a, 1, 2), a)
    for line, (i, j) in zip(curves, [(0, 0), (0, 1), (1, 1)]):
        x, y = line.get_xdata(), line.get_ydata()
        assert np.all(np.diff(x) >= 0)
        assert y.max() == pytest.approx(gram[:, i, j].max(), abs=1e-12)
        assert y.min() == pytest.approx(gram[:, i, j].min(), abs=1e-12)
        low, high = y.reshape(-1, 2).T  # per column: minimum, then maximum, of the samples in it
        for k in (0, 1, columns // 2, columns - 1):  # column k holds samples k n / columns … (k + 1) n / columns
            in_bin = gram[k * len(t) // columns : (k + 1) * len(t) // columns, i, j]
            assert (low[k], high[k]) == pytest.approx((in_bin.min(), in_bin.max()), abs=1e-12)


def test_inner_products_of_few_keyframes_draw_every_sample(motion2, keys2):
    fig = inner_products_figure(motion2, times=keys2.times)  # the default: 400 samples, all drawn
    curves = _inner_product_curves(fig.axes[0])
    np.testing.assert_array_equal(curves[0].get_xdata(), np.linspace(*motion2.domain, 400))
    assert len(_keyframe_lines(fig.axes[0])) == 3


def _deviation_expected(motion, t, q):
    """max over i, j of |q_iᵀ A(t)ᵀ A(t) q_j − q_iᵀ q_j|, one A(t) at a time."""
    return [np.max(np.abs(q @ motion.linear(s).T @ motion.linear(s) @ q.T - q @ q.T)) for s in t]


def test_deviation_panel_shows_a_nearly_rigid_motion(keys3):
    """12 (c): fig5's kind of motion (rigid keyframes) looks rigid on the 0–1 axis; the log panel shows how far."""
    rotations = Rotation.from_rotvec(np.outer(np.linspace(0, 1, 5), [0.4, 0.9, 1.6])).as_matrix()
    keys = Keyframes(linear=rotations, translation=np.zeros((5, 3)), times=np.arange(5.0))
    cubic, linear = interpolate(keys), interpolate(keys, 1)
    fig = inner_products_figure({"cubic": cubic, "linear": linear}, times=keys.times, samples=41)
    ax, panel = fig.axes
    assert panel.get_yscale() == "log"
    assert panel.get_ylabel() == "max |gᵢⱼ − qᵢᵀqⱼ|"
    assert "|AᵀA − I|" in panel.get_title()
    assert panel.get_shared_x_axes().joined(ax, panel)
    assert len(_keyframe_lines(panel)) == 5
    t = np.linspace(0, 4, 41)
    lines = {line.get_label(): line for line in panel.lines if line.get_label().startswith("_deviation:")}
    assert sorted(lines) == ["_deviation:cubic", "_deviation:linear"]
    assert lines["_deviation:cubic"].get_linestyle() == "-" and lines["_deviation:linear"].get_linestyle() == "--"
    for name, motion in (("_deviation:cubic", cubic), ("_deviation:linear", linear)):
        expected = np.maximum(_deviation_expected(motion, t, np.eye(3)), 1e-300)
        np.testing.assert_allclose(lines[name].get_xdata(), t)
        np.testing.assert_allclose(lines[name].get_ydata(), expected, rtol=1e-9, atol=1e-15)
    # small against the 0–1 axis above, yet inside the panel's limits
    top = max(lines[name].get_ydata().max() for name in lines)
    assert 1e-4 < top < 0.1
    bottom, upper = panel.get_ylim()
    assert bottom < 1e-3 * top and upper > top


def test_deviation_panel_with_test_vectors_and_options(motion2):
    q = np.array([[1.0, 1.0], [2.0, 0.0]])
    fig = inner_products_figure(motion2, test_vectors=q, samples=30)
    panel = fig.axes[1]
    assert "distance of the inner products from their rigid values" in panel.get_title()
    (line,) = [line for line in panel.lines if line.get_label() == "_deviation:"]
    t = np.linspace(*motion2.domain, 30)
    np.testing.assert_allclose(line.get_ydata(), _deviation_expected(motion2, t, q), rtol=1e-9)
    assert len(inner_products_figure(motion2, deviation=False).axes) == 1
    _, ax = plt.subplots()
    assert len(inner_products_figure(motion2, ax=ax).axes) == 1  # given axes: no panel by default
    with pytest.raises(ValueError, match=r"Expected `deviation` False or None with `ax`"):
        inner_products_figure(motion2, ax=ax, deviation=True)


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
    with pytest.raises(ValueError, match=r"Expected `shape` to be an affmotion.model.shapes.Shape, got list"):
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


def _thinned(count, most=9):
    """The keyframes a picture keeps of ``count``: ``most`` evenly spread indices, first and last included."""
    return [round(k * (count - 1) / (most - 1)) for k in range(most)]


def test_snapshot_of_many_keyframes_draws_a_few_2d(many2):
    """12 (b): 3 000 keyframes, 9 poses drawn (not 3 000), and the title and legend say which."""
    shape = Shape.primitive("letter_k")
    motion = interpolate(many2)
    fig = snapshot_figure(motion, shape, keyframes=many2)
    ax = fig.axes[0]
    assert ax.get_title() == "The shape along the motion (9 instants, 9 of 3000 keyframes)"
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1 + 9  # the instants, then one outline per pose drawn
    assert len(ax.collections) <= 1 + 2 * 9  # and at most a fill per pose
    chosen = _thinned(MANY)
    assert chosen[0] == 0 and chosen[-1] == MANY - 1
    for k, pose in zip(chosen, lines[1:]):
        matrix = many2.matrices[k]
        np.testing.assert_allclose(
            pose.get_segments()[0], shape.polylines[0] @ matrix[:2, :2].T + matrix[:2, 2], atol=1e-9
        )
    texts = _legend_texts(ax)
    assert texts[1] == "keyframe 1 of 3000 (t = 0)"
    assert texts[-2] == "keyframe 3000 of 3000 (t = 30)"
    assert texts[1:-1] == [f"keyframe {k + 1} of 3000 (t = {many2.times[k]:.3g})" for k in chosen]


def test_snapshot_of_many_keyframes_draws_a_few_3d(many3):
    fig = snapshot_figure(interpolate(many3), Shape.primitive("cube"), keyframes=many3, count=5)
    ax = fig.axes[0]
    assert len([c for c in ax.collections if isinstance(c, Poly3DCollection)]) == 1 + 9
    texts = _legend_texts(ax)
    assert texts[-2] == "keyframe 3000 of 3000 (t = 2999)"  # no exponent for a time of four digits
    # more than the colours: one entry says how many, and that the colours repeat
    fig = snapshot_figure(interpolate(many3), Shape.primitive("cube"), keyframes=many3, count=2, max_keyframes=12)
    assert len([c for c in fig.axes[0].collections if isinstance(c, Poly3DCollection)]) == 1 + 12
    assert "12 of 3000 keyframes (colours repeat)" in _legend_texts(fig.axes[0])
    with pytest.raises(ValueError, match=r"Expected `max_keyframes` to be an integer >= 1, got 0"):
        snapshot_figure(interpolate(many3), Shape.primitive("cube"), keyframes=many3, max_keyframes=0)


def test_animation_of_many_keyframes_draws_a_few_ghosts(tmp_path, many2, monkeypatch):
    from affmotion.plotting import animation as plotting

    drawn = []
    original = plotting._draw_key_poses_2d
    monkeypatch.setattr(plotting, "_draw_key_poses_2d", lambda *a, **k: drawn.append(original(*a, **k)) or drawn[-1])
    animate(interpolate(many2), Shape.primitive("arrow"), tmp_path / "a.gif", keyframes=many2, fps=4, duration=0.5)
    assert len(drawn) == 1 and len(drawn[0]) == 9


def _hues(rgb):
    from matplotlib.colors import rgb_to_hsv

    return rgb_to_hsv(np.clip(np.asarray(rgb)[..., :3], 0, 1))[..., 0] * 360


def test_snapshot_colours_follow_time_as_the_legend_says_3d(motion3, keys3, monkeypatch):
    """12 (d): 3D instants go from purple to yellow in time order, face by face, whatever the shading."""
    from mpl_toolkits.mplot3d import art3d

    made = []

    class Recording(art3d.Poly3DCollection):
        def __init__(self, verts, *args, **kwargs):
            made.append((np.asarray(verts), np.asarray(kwargs["facecolors"])))
            super().__init__(verts, *args, **kwargs)

    monkeypatch.setattr(art3d, "Poly3DCollection", Recording)
    shape = Shape.primitive("ellipsoid", resolution=10)
    count = 6
    fig = snapshot_figure(motion3, shape, keyframes=keys3, count=count)
    assert _legend_texts(fig.axes[0])[0] == "6 instants, t = 0 (purple) … 2 (yellow)"
    verts, colours = made[0]  # the instants, first of all meshes
    triangles = np.asarray(shape.triangles)
    faces = len(triangles)
    times = np.linspace(*motion3.domain, count)
    for k, s in enumerate(times):  # block k of faces is the shape at the k-th time
        expected = motion3.apply(shape.vertices, [s])[0][triangles]
        np.testing.assert_allclose(verts[k * faces : (k + 1) * faces], expected, atol=1e-12)
    hues = _hues(colours).reshape(count, faces)
    assert np.ptp(hues, axis=1).max() < 1e-6  # the shading keeps each instant's hue
    assert np.all(np.diff(hues[:, 0]) < -5)  # and hue falls strictly with t
    assert 260 < hues[0, 0] < 300  # purple
    assert 45 < hues[-1, 0] < 65  # yellow


def test_snapshot_greys_follow_time_as_the_legend_says_2d(motion2):
    shape = Shape.primitive("letter_k")
    fig = snapshot_figure(motion2, shape, count=5, trajectories=False)
    instants = fig.axes[0].collections[0]
    grey = instants.get_colors()[:, :3].reshape(5, len(shape.polylines), 3)
    assert np.ptp(grey, axis=2).max() == 0  # greys
    assert np.all(np.diff(grey[:, 0, 0]) < 0)  # light to dark, in time order
    assert _legend_texts(fig.axes[0])[0] == "5 instants, t = 0 (light) … 2.5 (dark)"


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


def _gif_delays_read_back(path):
    from PIL import Image

    with Image.open(path) as gif:
        delays = []
        for i in range(gif.n_frames):
            gif.seek(i)
            delays.append(gif.info["duration"])
    return np.array(delays)


@pytest.mark.parametrize(("fps", "duration"), [(24, 1.0), (30, 0.5), (12.5, 0.8)])
def test_animate_gif_keeps_time(tmp_path, motion2, fps, duration):
    """12 (e): a GIF's delays are whole hundredths; they add up to the duration asked for, to 10 ms."""
    out = animate(motion2, Shape.primitive("arrow"), tmp_path / "a.gif", fps=fps, duration=duration, size=(2, 1.5))
    delays = _gif_delays_read_back(out)
    count = round(fps * duration)
    assert len(delays) == count
    assert np.all(delays % 10 == 0)
    assert abs(delays.sum() - 1000 * duration) <= 10
    starts = np.concatenate([[0], np.cumsum(delays)[:-1]])
    assert np.abs(starts - 1000 * np.arange(count) / fps).max() <= 5  # each frame within 5 ms of its time
    if fps == 24:
        assert set(delays) == {40, 50}  # not 40 ms throughout, which played 4 % fast


def test_animate_gif_refuses_more_than_50_fps(tmp_path, motion2):
    with pytest.raises(ValueError, match=r"Expected `fps` <= 50 for a GIF, got 60: .* write .mp4 for more"):
        animate(motion2, Shape.primitive("arrow"), tmp_path / "a.gif", fps=60)
    assert not list(tmp_path.iterdir())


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


# --- sizes and resolutions ---------------------------------------------------------------------


def _pixels(path):
    from PIL import Image

    with Image.open(path) as image:
        return image.size, image.info.get("dpi")


def test_figures_take_size_and_dpi(tmp_path, motion2, motion3, keys2, keys3):
    """12 (f): size in inches times dpi is the PNG's size in pixels, uncropped."""
    figures = {
        "inner": inner_products_figure(motion2, times=keys2.times, size=(5, 3), dpi=80),
        "inner-flat": inner_products_figure(motion2, deviation=False, size=(4, 2.5), dpi=60),
        "snap2": snapshot_figure(motion2, Shape.primitive("letter_k"), keyframes=keys2, size=(4, 3), dpi=50),
        "snap3": snapshot_figure(motion3, Shape.primitive("cube"), keyframes=keys3, size=(5, 4), dpi=40),
    }
    expected = {"inner": (400, 240), "inner-flat": (240, 150), "snap2": (200, 150), "snap3": (200, 160)}
    for name, fig in figures.items():
        assert fig.dpi == {"inner": 80, "inner-flat": 60, "snap2": 50, "snap3": 40}[name]
        dpi = fig.dpi
        size, written_dpi = _pixels(save_figure(fig, tmp_path / f"{name}.png", dpi=dpi, crop=False))
        assert size == expected[name], name
        assert written_dpi[0] == pytest.approx(dpi, abs=0.5)
    # a higher dpi scales the pixels
    large, _ = _pixels(save_figure(figures["inner"], tmp_path / "large.png", dpi=160, crop=False))
    assert large == (800, 480)


def test_figures_fit_into_their_size(tmp_path, motion2, keys2):
    """Uncropped, nothing falls off the edge: the constrained layout keeps the legend inside the figure."""
    fig = inner_products_figure(motion2, times=keys2.times, size=(6, 4), dpi=50)
    fig.canvas.draw()
    box = fig.get_tightbbox(fig.canvas.get_renderer())
    assert box.x0 >= -1e-6 and box.y0 >= -1e-6 and box.x1 <= 6 + 1e-6 and box.y1 <= 4 + 1e-6


def test_animation_size_and_dpi(tmp_path, motion2, motion3):
    from PIL import Image

    for motion, shape in ((motion2, Shape.primitive("arrow")), (motion3, Shape.primitive("cube"))):
        out = animate(motion, shape, tmp_path / "a.gif", fps=4, duration=0.5, size=(4, 3), dpi=50)
        with Image.open(out) as gif:
            assert gif.size == (200, 150)
        out = animate(motion, shape, tmp_path / "b.gif", fps=4, duration=0.5, dpi=40)  # 6 inches wide
        with Image.open(out) as gif:
            assert gif.size[0] == 240 and gif.size[1] % 2 == 0
    out = animate(motion2, Shape.primitive("arrow"), tmp_path / "odd.gif", fps=4, duration=0.5, size=(3.01, 2.01))
    with Image.open(out) as gif:
        assert gif.size == (240, 160)  # 240.8 × 160.8 pixels at 80 dpi, rounded to even numbers


def test_size_and_dpi_validation(motion2, tmp_path):
    with pytest.raises(ValueError, match=r"Expected `size` to be \(width, height\) in inches"):
        inner_products_figure(motion2, size=(0, 3))
    with pytest.raises(ValueError, match=r"Expected `size` to be \(width, height\) in inches"):
        snapshot_figure(motion2, Shape.primitive("arrow"), size=(4,))
    with pytest.raises(ValueError, match=r"Expected `dpi` to be a positive number, got -1"):
        animate(motion2, Shape.primitive("arrow"), tmp_path / "a.gif", dpi=-1)
    with pytest.raises(ValueError, match=r"Expected `dpi` to be a positive number, got 0"):
        save_figure(plt.figure(), tmp_path / "a.png", dpi=0)
    assert not list(tmp_path.iterdir())


def test_cli_figures_take_size_and_dpi(tmp_path, motion2, keys2):
    """--size W H and --dpi on plot, snapshot and animate; the files have exactly that many pixels."""
    from affmotion.cli import main
    from affmotion.io import Scene, save_keyframes, save_motion

    motion, keys = tmp_path / "motion.json", tmp_path / "keys.json"
    save_motion(motion2, motion, keyframe_times=keys2.times)
    save_keyframes(Scene(keys2), keys)
    common = ["--keyframes", str(keys), "--size", "5", "3", "--dpi", "40"]
    assert main(["plot", str(motion), *common, "-o", str(tmp_path / "plot.png")]) == 0
    assert main(["snapshot", str(motion), *common, "-o", str(tmp_path / "snap.png")]) == 0
    assert (
        main(["animate", str(motion), *common, "--fps", "4", "--duration", "0.5", "-o", str(tmp_path / "a.gif")]) == 0
    )
    for name in ("plot.png", "snap.png", "a.gif"):
        assert _pixels(tmp_path / name)[0] == (200, 120), name
    # --dpi alone: the default size, cropped, at that resolution
    assert main(["snapshot", str(motion), "--dpi", "72", "-o", str(tmp_path / "dpi.png")]) == 0
    assert _pixels(tmp_path / "dpi.png")[1][0] == pytest.approx(72, abs=0.5)
    assert main(["plot", str(motion), "--size", "5", "-o", str(tmp_path / "bad.png")]) == 2  # W and H both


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
    code = "import sys, affmotion.plotting, affmotion.model.shapes; print('matplotlib' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"
