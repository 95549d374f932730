"""Tests of the rigid mode (affmotion.solve.rigid_mode), the rotation_spline baseline, the angular measures and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from affmotion import InputError, Keyframes, compare, minimize_distortion, rigidify
from affmotion.analysis.baselines import polar, rotation_spline
from affmotion.analysis.measures import (
    angular_acceleration,
    angular_acceleration_energy,
    angular_velocity,
    point_energy,
)
from affmotion.cli import main
from affmotion.io import load_motion, load_motion_info
from affmotion.solve.rigid_mode import RIGID_TOLERANCE, check_rigid_keyframes, deviation_from_rigid


def random_rigid(seed, count=6, step=0.7, uniform=True):
    """The issue's generator: rotation vectors a random walk with steps of `step` rad, times 0…5."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(count - 1, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    rotvecs = np.concatenate([np.zeros((1, 3)), np.cumsum(step * directions, axis=0)])
    if uniform:
        times = np.linspace(0.0, 5.0, count)
    else:
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, count - 1))])
        times *= 5.0 / times[-1]
    linear = Rotation.from_rotvec(rotvecs).as_matrix()
    return Keyframes(linear=linear, translation=rng.normal(size=(count, 3)), times=times)


def dense_deviation(motion, count=20001):
    a = motion.linear(np.linspace(*motion.domain, count))
    return float(np.abs(np.linalg.svd(a, compute_uv=False) ** 2 - 1).max())


@pytest.fixture(scope="module")
def results():
    return {seed: minimize_distortion(random_rigid(seed, uniform=seed % 2 == 0), rigid=True) for seed in range(4)}


# --- the rigid mode --------------------------------------------------------------------


def test_keyframes_met_by_both_motions_and_nearly_rigid(results):
    for seed, result in results.items():
        keys = random_rigid(seed, uniform=seed % 2 == 0)
        assert np.abs(result.motion(keys.times) - keys.matrices).max() <= 1e-12
        assert np.abs(result.rigid_motion(keys.times) - keys.matrices).max() <= 1e-12
        assert result.motion.degree == 5 and result.converged
        # the target 1e-3, with the mode's own margin; measured densely, not by the mode's sampler
        assert dense_deviation(result.motion) <= 1.01 * RIGID_TOLERANCE
        rigid = result.rigid_motion.linear(np.linspace(0, 5, 101))
        assert np.allclose(np.swapaxes(rigid, 1, 2) @ rigid, np.eye(3), atol=1e-13)
        assert np.allclose(rigid, rigidify(result.motion).linear(np.linspace(0, 5, 101)), atol=0)
        assert result.stages[0].action == "interpolate"
        assert all(s.action.startswith("rigid weight") for s in result.stages[1:])


def test_smoother_than_rotation_spline(results):
    ratios = []
    for seed, result in results.items():
        keys = random_rigid(seed, uniform=seed % 2 == 0)
        ours = angular_acceleration_energy(result.rigid_motion)
        theirs = angular_acceleration_energy(rotation_spline(keys))
        ratios.append(ours / theirs)
    assert max(ratios) < 1.0 and np.median(ratios) < 0.95, ratios


def test_scale_free():
    keys = random_rigid(1)
    result = minimize_distortion(keys, rigid=True)
    later = Keyframes(linear=keys.linear, translation=1e3 * keys.translation, times=1e3 * keys.times + 1e6)
    moved = minimize_distortion(later, rigid=True)
    t = np.linspace(0, 5, 11)
    assert np.allclose(moved.rigid_motion.linear(1e3 * t + 1e6), result.rigid_motion.linear(t), atol=1e-8)
    assert np.abs(moved.rigid_motion(later.times) - later.matrices).max() <= 1e-12 * 1e3


def test_two_keyframes_and_2d():
    two = Keyframes(linear=Rotation.from_rotvec([[0, 0, 0], [0.3, 1.0, 0]]).as_matrix(), translation=np.eye(2, 3))
    result = minimize_distortion(two, rigid=True)
    assert np.abs(result.rigid_motion([0, 1]) - two.matrices).max() <= 1e-12
    assert dense_deviation(result.motion) <= 1.01 * RIGID_TOLERANCE
    angles = [0.0, 0.8, 2.0, 2.5, 4.0]
    planar = Keyframes(linear=[[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles])
    flat = minimize_distortion(planar, rigid=True)
    assert np.abs(flat.rigid_motion(flat.times) - planar.matrices).max() <= 1e-12
    # in 2D the optimum is the natural cubic spline of the angle (∫ θ''² is least): S reaches it
    second = CubicSpline(flat.times, angles, bc_type="natural")(flat.times, 2)  # θ'' is piecewise linear
    a, b, h = second[:-1], second[1:], np.diff(flat.times)
    least = float(np.sum(h * (a * a + a * b + b * b) / 3))
    assert angular_acceleration_energy(flat.rigid_motion) == pytest.approx(least, rel=2e-3)


def test_refuses_non_rigid_keyframes_and_foreign_options():
    keys = random_rigid(0)
    linear = keys.linear.copy()
    linear[2] *= 1.01
    with pytest.raises(InputError, match="keyframe 2 has max"):
        minimize_distortion(Keyframes(linear=linear, translation=keys.translation, times=keys.times), rigid=True)
    reflected = keys.linear.copy()
    reflected[3] = -reflected[3]
    with pytest.raises(InputError, match=r"keyframe 3 .*det -1"):
        check_rigid_keyframes(Keyframes(linear=reflected))
    with pytest.raises(InputError, match="drop degree, refine"):
        minimize_distortion(keys, rigid=True, degree=5, refine="adaptive")
    with pytest.raises(InputError, match="drop objective"):
        from affmotion import Rigidity

        minimize_distortion(keys, Rigidity(), rigid=True)


def test_deviation_from_rigid_samples_every_span():
    result = minimize_distortion(random_rigid(2), rigid=True)
    sampled = deviation_from_rigid(result.motion)
    assert sampled <= dense_deviation(result.motion) * (1 + 1e-9)
    assert sampled == pytest.approx(dense_deviation(result.motion), rel=0.05)


# --- rotation_spline baseline -----------------------------------------------------------


def test_rotation_spline_is_scipys():
    keys = random_rigid(5, uniform=False)
    motion = rotation_spline(keys)
    reference = RotationSpline(keys.times, Rotation.from_matrix(keys.linear))
    t = np.linspace(0, 5, 57)
    assert np.allclose(motion.linear(t), reference(t).as_matrix(), atol=1e-14)
    assert np.allclose(motion.translation(t), CubicSpline(keys.times, keys.translation, bc_type="natural")(t))
    assert np.abs(motion(keys.times) - keys.matrices).max() <= 1e-12
    assert np.allclose(motion.linear(t), polar(keys).linear(t), atol=1e-12)
    # second derivatives by differences
    h = 1e-4
    t = np.linspace(0.3, 4.7, 9)
    second = (motion.linear(t + h) - 2 * motion.linear(t) + motion.linear(t - h)) / h**2
    assert np.allclose(motion.linear(t, 2), second, atol=1e-5)
    with pytest.raises(InputError, match="`rotation_spline` needs rigid keyframes"):
        rotation_spline(Keyframes(linear=[np.eye(3), 2 * np.eye(3)]))


# --- angular velocity and acceleration ---------------------------------------------------


def test_angular_velocity_and_acceleration_closed_form_about_one_axis():
    angles = np.array([0.0, 0.4, 1.5, 1.9, 3.0])
    turns = Rotation.from_rotvec(np.outer(angles, [0, 0, 1.0]))
    motion = rotation_spline(Keyframes(linear=turns.as_matrix(), times=[0, 1, 2, 3, 4]))
    theta = CubicSpline([0, 1, 2, 3, 4], angles, bc_type=((1, 0.4), (1, 1.1)))  # RotationSpline's end rates
    t = np.linspace(0, 4, 33)
    assert np.allclose(angular_velocity(motion, t), np.outer(theta(t, 1), [0, 0, 1]), atol=1e-9)
    assert np.allclose(angular_acceleration(motion, t), np.outer(theta(t, 2), [0, 0, 1]), atol=1e-8)


def test_angular_measures_against_differences_of_the_rigid_projection():
    result = minimize_distortion(random_rigid(3), rigid=True)
    motion = result.initial  # affine, far from rigid: the measures use its polar factor
    rigid = rigidify(motion)
    t = np.linspace(0.2, 4.8, 7)
    h = 1e-5
    # U' Uᵀ = [ω]× (space frame), by differences of U
    du = (rigid.linear(t + h) - rigid.linear(t - h)) / (2 * h)
    omega_hat = du @ np.swapaxes(rigid.linear(t), 1, 2)
    omega = np.stack([omega_hat[:, 2, 1], omega_hat[:, 0, 2], omega_hat[:, 1, 0]], axis=-1)
    assert np.allclose(angular_velocity(motion, t), omega, atol=1e-8)
    d_omega = (angular_velocity(motion, t + h) - angular_velocity(motion, t - h)) / (2 * h)
    assert np.allclose(angular_acceleration(motion, t), d_omega, atol=1e-6)
    body = angular_acceleration(motion, t, frame="body")
    assert np.allclose(np.einsum("nij,nj->ni", rigid.linear(t), body), angular_acceleration(motion, t), atol=1e-12)
    with pytest.raises(InputError, match="frame"):
        angular_velocity(motion, t, frame="world")


def test_point_energy_matches_the_exact_energy():
    from affmotion import Energy

    result = minimize_distortion(random_rigid(3), rigid=True)
    points = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5]])
    exact = Energy(points).value(result.motion)
    assert point_energy(result.motion, points) == exact
    # the quadrature path, on a motion that is not a spline: the rigid projection, against the spline value
    assert point_energy(result.rigid_motion, points) == pytest.approx(exact, rel=1e-3)


# --- compare ------------------------------------------------------------------------------


def test_compare_has_the_rigid_rows_and_columns():
    keys = random_rigid(0)
    table = compare(keys, methods=("polar", "rotation_spline", "rigid"))
    assert table["rotation_spline"].report["identity_deviation"] < 1e-13
    rigid = table["rigid"]
    assert rigid.report["identity_deviation"] <= 1e-3
    assert rigid.report["angular_acceleration_energy"] < table["rotation_spline"].report["angular_acceleration_energy"]
    assert rigid.report["angular_acceleration_energy"] == pytest.approx(
        angular_acceleration_energy(rigid.result.rigid_motion)
    )
    data = table.to_dict()
    assert {"angular_acceleration_energy", "point_energy"} <= set(data["rows"]["rigid"])
    assert "∫|ω̇|²" in str(table)
    # by default for rigid keyframes only
    assert compare(keys, speed_samples=100, target_ratio=None).methods[-2:] == ("rotation_spline", "rigid")


# --- command line -------------------------------------------------------------------------


def _write_keys(path, keys):
    frames = [
        {"linear": a.tolist(), "translation": v.tolist(), "time": float(t)}
        for a, v, t in zip(keys.linear, keys.translation, keys.times)
    ]
    path.write_text(json.dumps({"format": "affmotion-keyframes", "version": 1, "dimension": 3, "keyframes": frames}))


def test_cli_optimize_rigid(tmp_path, capsys):
    keys = random_rigid(1)
    _write_keys(tmp_path / "keys.json", keys)
    out = tmp_path / "motion.json"
    assert main(["optimize", str(tmp_path / "keys.json"), "-o", str(out), "--rigid"]) == 0
    text = capsys.readouterr().out
    assert "rigid motion (polar factor): keyframes met to" in text
    info = load_motion_info(out)
    rigid = info["rigid_motion"]
    assert info["options"]["rigid"] is True
    assert rigid["deviation_from_rigid"] <= 1e-3 and rigid["keyframe_error"] <= 1e-12
    motion = rigidify(load_motion(out))
    assert rigid["angular_acceleration_energy"] == pytest.approx(angular_acceleration_energy(motion), rel=1e-12)
    assert np.abs(motion(keys.times) - keys.matrices).max() <= 1e-12
    # --json carries it too
    assert main(["optimize", str(tmp_path / "keys.json"), "-o", str(tmp_path / "m2.json"), "--rigid", "--json"]) == 0
    assert "rigid_motion" in json.loads(capsys.readouterr().out)


def test_cli_optimize_rigid_refuses(tmp_path, capsys):
    keys = random_rigid(1)
    linear = keys.linear.copy()
    linear[1] *= 2.0
    _write_keys(tmp_path / "keys.json", Keyframes(linear=linear, translation=keys.translation, times=keys.times))
    assert main(["optimize", str(tmp_path / "keys.json"), "-o", str(tmp_path / "m.json"), "--rigid"]) == 2
    err = capsys.readouterr().err
    assert "needs rigid keyframes, but keyframe 1" in err and "Traceback" not in err
    assert not (tmp_path / "m.json").exists()
    _write_keys(tmp_path / "ok.json", keys)
    assert (
        main(["optimize", str(tmp_path / "ok.json"), "-o", str(tmp_path / "m.json"), "--rigid", "--degree", "5"]) == 2
    )
    assert "drop degree" in capsys.readouterr().err
    assert (
        main(["optimize", str(tmp_path / "ok.json"), "-o", str(tmp_path / "m.json"), "--rigid", "--rigidity", "r"]) == 2
    )
    assert "drop --rigidity" in capsys.readouterr().err
    assert (
        main(["optimize", str(tmp_path / "ok.json"), "-o", str(tmp_path / "m.json"), "--rigid", "--energy", "1"]) == 2
    )
    assert "drop energy" in capsys.readouterr().err
    assert not (tmp_path / "m.json").exists()


def test_cli_sample_rigid(tmp_path, capsys):
    keys = random_rigid(2)
    _write_keys(tmp_path / "keys.json", keys)
    assert main(["optimize", str(tmp_path / "keys.json"), "-o", str(tmp_path / "m.json"), "--rigid", "-q"]) == 0
    assert main(["sample", str(tmp_path / "m.json"), "-o", str(tmp_path / "f.json"), "--count", "11", "--rigid"]) == 0
    capsys.readouterr()
    data = json.loads((tmp_path / "f.json").read_text())
    frames = np.array(data["matrices"])
    expected = rigidify(load_motion(tmp_path / "m.json"))(np.array(data["times"]))
    assert np.allclose(data["times"], np.linspace(0, 5, 11)) and np.allclose(frames, expected, atol=1e-15)
    a = frames[:, :3, :3]
    assert np.allclose(np.swapaxes(a, 1, 2) @ a, np.eye(3), atol=1e-13)


def test_readme_rigid_example_prints_what_it_says(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Rigid keyframes") :]
    block = re.search(r"```py\n(.*?)```", section, re.S).group(1)
    exec(compile(block, "README rigid block", "exec"), {})
    quoted = re.search(r"# (\d+\.\d+ vs RotationSpline \d+\.\d+)", block).group(1)
    assert capsys.readouterr().out.strip() == quoted


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    count=st.integers(3, 12),
    step=st.sampled_from([0.2, 0.7, 1.2]),
    uniform=st.booleans(),
)
def test_rigid_mode_invariants_on_random_rigid_keyframes(seed, count, step, uniform):
    keys = random_rigid(seed, count=count, step=step, uniform=uniform)
    result = minimize_distortion(keys, rigid=True)
    assert np.abs(result.motion(keys.times) - keys.matrices).max() <= 1e-12
    assert np.abs(result.rigid_motion(keys.times) - keys.matrices).max() <= 1e-12
    assert dense_deviation(result.motion, 4001) <= 1e-3
    ours = angular_acceleration_energy(result.rigid_motion)
    assert ours <= 1.1 * angular_acceleration_energy(rotation_spline(keys))


def test_cli_plot_with_the_rotation_spline_baseline(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    keys = random_rigid(2)
    _write_keys(tmp_path / "keys.json", keys)
    assert main(["optimize", str(tmp_path / "keys.json"), "-o", str(tmp_path / "m.json"), "--rigid", "-q"]) == 0
    args = ["plot", str(tmp_path / "m.json"), "--keyframes", str(tmp_path / "keys.json"), "-o", str(tmp_path / "p.png")]
    assert main([*args, "--baseline", "rotation_spline"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 0
