"""The optimiser on rough, badly scaled and badly placed data (issue: no silent garbage).

Covariance: R* of keyframes scaled by s is s⁴ times theirs, for s from 1e-100 to
1e100; a time offset or a translation of everything changes nothing. Rough
keyframes (a random walk) converge in a bounded number of Newton steps; no
optimisation ends above its start, and ``converged`` is true only when the
stopping rule was met.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from affmotion import Energy, InputError, Keyframes, Rigidity, examples, interpolate, minimize_distortion, optimize

FIG3 = examples.get("fig3")
BASE = minimize_distortion(FIG3.keyframes, FIG3.objective, **FIG3.options)


def random_walk(count: int, seed: int = 0) -> Keyframes:
    """Rough 3D keyframes: rotation vectors and translations random walks, stretches within ±10 %."""
    rng = np.random.default_rng(seed)
    rotations = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.25, size=(count, 3)), axis=0)).as_matrix()
    stretch = rng.uniform(0.9, 1.1, size=(count, 3))
    translation = np.cumsum(rng.normal(size=(count, 3)), axis=0)
    return Keyframes(linear=rotations * stretch[:, None, :], translation=translation, times=np.arange(float(count)))


@settings(max_examples=15, deadline=None)
@given(exponent=st.floats(-100, 100))
@example(exponent=74.59375)  # the value is above 1e300, its bound below
@example(exponent=77.5)
@example(exponent=-76.0)
def test_results_are_covariant_under_scaling(exponent):
    s = 10.0**exponent
    keys = FIG3.keyframes.resolved()
    scaled = Keyframes(linear=keys.linear * s, translation=keys.translation * s, times=keys.times)
    result = minimize_distortion(scaled, FIG3.objective, **FIG3.options)
    assert result.converged
    assert result.ratio == pytest.approx(BASE.ratio, rel=1e-9)
    np.testing.assert_allclose(result.motion.coefficients / s, BASE.motion.coefficients, rtol=0, atol=1e-9)
    assert result.value >= result.lower_bound
    for got, base in ((result.value, BASE.value), (result.lower_bound, BASE.lower_bound)):
        with np.errstate(over="ignore", under="ignore"):
            expected = float(base * np.float64(s) ** 4)
        if 1e-300 < expected < np.inf:  # s⁴ R* is a normal float: to 1e-9
            assert got == pytest.approx(expected, rel=1e-9)
        elif expected == np.inf:
            assert got >= 1e300
        else:  # subnormal or zero
            assert 0.0 <= got <= 1e-290


@pytest.mark.parametrize("offset", [10.0, 1e6, 1e15])
def test_a_time_offset_changes_nothing(offset):
    keys = FIG3.keyframes.resolved()
    options = {k: v for k, v in FIG3.options.items() if k != "times"}
    result = minimize_distortion(keys.with_times(keys.times + offset), FIG3.objective, **options)
    assert result.value == pytest.approx(BASE.value, rel=1e-12)
    assert result.ratio == pytest.approx(BASE.ratio, rel=1e-12)
    assert result.motion.domain == (offset, offset + 3.0)


@pytest.mark.parametrize("shift", [1e3, 1e9])
def test_a_translation_of_everything_changes_nothing(shift):
    ex = examples.get("fig5")  # R* + energy: the energy sees the translation
    keys = ex.keyframes.resolved()
    moved = Keyframes(linear=keys.linear, translation=keys.translation + shift, times=keys.times)
    base = minimize_distortion(keys, ex.objective, **ex.options)
    result = minimize_distortion(moved, ex.objective, **ex.options)
    assert result.value == pytest.approx(base.value, rel=1e-9)
    assert result.ratio == pytest.approx(base.ratio, rel=1e-9) and result.ratio >= 1.0


def test_rough_keyframes_with_three_knots_per_interval_converge_in_a_bounded_number_of_steps():
    # 9 / 16 / 13 steps, none stopped by the stall rule (five steps that change the value by < 5e-9).
    result = minimize_distortion(random_walk(200, seed=2).with_times("uniform"), knots_per_interval=3, refine="uniform")
    for stage in result.stages[1:]:
        assert stage.converged and stage.iterations <= 20, stage
        assert not stage.message.startswith("value converged"), stage


def test_rough_keyframes_converge_in_a_bounded_number_of_steps():
    result = minimize_distortion(random_walk(300), knots_per_interval=2)
    for stage in result.stages[1:]:
        assert stage.converged and stage.iterations <= 30, stage
    assert 1.0 <= result.ratio < 1.02


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**16), order=st.sampled_from([1, 2]), energy=st.sampled_from([0.0, 0.3]))
def test_never_above_the_start_and_converged_means_the_rule_was_met(seed, order, energy):
    rng = np.random.default_rng(seed)
    keys = random_walk(12, seed)
    start = interpolate(keys).insert_knots(keys.times[:-1] + rng.uniform(0.2, 0.8, len(keys) - 1))
    # a random start: the interpolating coefficients disturbed (optimize makes it interpolate first)
    start = start.with_coefficients(start.coefficients + 0.3 * rng.normal(size=start.coefficients.shape))
    objective = Rigidity(order=order) + energy * Energy(rng.normal(size=(3, 3)))
    for max_iter in (2, 50):
        result = optimize(start, keys, objective, max_iter=max_iter)
        history = np.array(result.history)
        assert np.all(np.diff(history) <= 0) and result.value <= result.initial_value
        assert result.value == pytest.approx(objective(result.motion), rel=1e-9, abs=1e-12)
        if result.converged:
            assert result.message != "reached max_iter"
            assert (
                result.gradient_norm <= 1e-6 * result.initial_gradient_norm
                or "rounding" in result.message
                or "converged to 9 digits" in result.message
                or "Newton decrement below tolerance" in result.message
                or "certified" in result.message
            )
        else:
            assert result.iterations == max_iter or any(
                words in result.message for words in ("could not", "no decrease", "only with a damped", "not finite")
            )


def test_a_pipeline_is_converged_only_if_every_stage_is():
    result = minimize_distortion(random_walk(40, 3), knots_per_interval=2, max_iter=2)
    assert not all(stage.converged for stage in result.stages)
    assert not result.converged


def test_degrees_beyond_the_stable_ones_are_refused():
    with pytest.raises(InputError, match="degree` <= 7 for interpolation"):
        interpolate(FIG3.keyframes, 9)
    with pytest.raises(InputError, match=r"final degree \(degree \+ elevate\) <= 25, got 51"):
        minimize_distortion(examples.get("fig1").keyframes, degree=51)
    with pytest.raises(InputError, match="degree <= 25 to optimise, got 26"):
        optimize(BASE.motion.elevate_degree(23), FIG3.keyframes, Rigidity())


# --- certificate-driven refinement -----------------------------------------------------------


def general_keyframes(dim: int, count: int, seed: int) -> Keyframes:
    """Keyframes with large rotations (up to π), stretch and shear of ±30 %."""
    rng = np.random.default_rng(seed)
    if dim == 3:
        rotations = Rotation.from_rotvec(rng.normal(scale=1.2, size=(count, 3))).as_matrix()
    else:
        a = rng.uniform(-np.pi, np.pi, count)
        rotations = np.stack([np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2)
    linear = rotations @ (np.eye(dim) + 0.3 * rng.normal(size=(count, dim, dim)))
    return Keyframes(linear=linear, translation=2 * rng.normal(size=(count, dim)))


@pytest.mark.parametrize(("dim", "seed"), [(2, 1), (3, 2), (2, 3), (3, 3), (2, 5), (3, 7)])
def test_target_ratio_is_reached_on_general_keyframes(dim, seed):
    keys = general_keyframes(dim, 8 if seed < 3 else 10, seed)
    result = minimize_distortion(keys, target_ratio=1.01)
    assert result.target_reached and 1.0 <= result.ratio <= 1.01
    assert result.stages[-1].knots <= (len(keys) - 2) * 2 + 6 * (len(keys) - 1) * 4  # budget, then elevation
    assert np.abs(result.motion(result.times) - keys.matrices).max() <= 1e-12


def test_a_spent_budget_is_reported():
    keys = general_keyframes(2, 8, 1)
    result = minimize_distortion(keys, target_ratio=1.0001, max_knots=7, elevate=0)
    assert result.target_reached is False and result.ratio > 1.0001
    assert result.stages[-1].knots <= 6 + 7 + 7  # the interpolant's knots, the first round, the budget
    assert minimize_distortion(keys, knots_per_interval=1).target_reached is None
    with pytest.raises(InputError, match="target_ratio` >= 1"):
        minimize_distortion(keys, target_ratio=0.99)


@pytest.mark.parametrize("seed", [3, 4, 5])
@pytest.mark.parametrize("knots", [1, 2, 4])
def test_adaptive_knots_are_never_worse_than_uniform(seed, knots):
    keys = general_keyframes(3, 8, seed)
    uniform = minimize_distortion(keys, knots_per_interval=knots)
    adaptive = minimize_distortion(keys, knots_per_interval=knots, refine="adaptive")
    assert adaptive.stages[-1].knots == uniform.stages[-1].knots
    assert adaptive.value <= uniform.value
