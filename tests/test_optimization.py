"""Tests for affmotion.solve.optimization.optimize and affmotion.solve.pipeline.minimize_distortion.

Oracles: dense null-space algebra on SciPy's collocation matrix for the reduced
gradient, scipy.optimize.minimize (BFGS) for local optimality, the Holladay
lower bounds, and the paper's claims (FIG. 1, Section 4.2–4.4).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize
from scipy import integrate
from scipy.interpolate import BSpline
from scipy.spatial.transform import Rotation

import affmotion.solve.stages as refinement
from affmotion import (
    DistortionResult,
    Energy,
    Keyframes,
    OptimizationResult,
    Rigidity,
    interpolate,
    minimize_distortion,
    optimize,
)
from affmotion.objectives.base import LinearCombination
from affmotion.solve.constraints import InterpolationConstraints


def rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


FIG3 = Keyframes(
    linear=[
        np.eye(2),
        rot2(0.8) @ np.array([[1.4, 0.3], [0, 0.8]]),
        rot2(1.9) @ np.array([[0.7, -0.2], [0.1, 1.3]]),
        rot2(3.0) @ np.array([[1.2, 0.4], [0.0, 0.9]]),
    ],
    translation=[[0, 0], [3, 1], [5, -1], [8, 0]],
)
_RS = Rotation.from_rotvec([[0, 0, 0], [0.5, 0.3, 0.2], [1.0, -0.4, 0.8], [1.4, 0.2, 1.6]]).as_matrix()
_S = [np.diag(s) for s in ([1, 1, 1], [1.5, 0.8, 1], [0.7, 1.2, 1.4], [1.1, 0.9, 0.6])]
FIG4 = Keyframes(linear=[r @ s for r, s in zip(_RS, _S)], translation=[[0, 0, 0], [2, 1, 0], [4, 0, 1], [6, 1, 1]])
# Four 2D keyframes with rotation and non-uniform scale (the minimize_distortion docstring).
_ANGLES = [0.0, 0.6, 1.5, 2.0]
STRETCH = Keyframes(
    linear=[np.diag([1 + a / 2, 1]) @ rot2(a) for a in _ANGLES],
    translation=[[0, 0], [1, 0.5], [2, 0], [3, 1]],
)


def keyframe_error(motion, keys, times):
    """Largest deviation from the keyframes, relative to their largest entry."""
    return np.max(np.abs(motion.rows(times) - keys.coefficients)) / np.max(np.abs(keys.coefficients))


def unit_corners(dim):
    return np.array(np.meshgrid(*[[0.0, 1.0]] * dim, indexing="ij")).reshape(dim, -1).T


@pytest.fixture
def stage_motions(monkeypatch):
    """Record the motion of every Newton stage that minimize_distortion runs."""
    recorded = []
    original = refinement.optimize

    def spy(*args, **kwargs):
        result = original(*args, **kwargs)
        recorded.append(result)
        return result

    monkeypatch.setattr(refinement, "optimize", spy)
    return recorded


# --------------------------------------------------------------------------------------
# The paper's claims
# --------------------------------------------------------------------------------------


def test_fig1_quarter_turn_becomes_nearly_rigid():
    keys = Keyframes(linear=[np.eye(2), rot2(np.pi / 2)], times=[0, 1])
    t = np.linspace(0.0, 1.0, 4001)
    errors = []
    for p, bound in [(2, 5e-2), (3, 1e-3), (4, 1e-5)]:
        result = minimize_distortion(keys, Rigidity(order=1), degree=p)
        motion = result.motion
        assert motion.degree == p and np.unique(motion.knots).size == 2  # one Bézier piece
        assert [s.action for s in result.stages] == ["linear"] + [f"elevate to degree {k}" for k in range(2, p + 1)]
        assert result.converged
        assert keyframe_error(motion, keys, [0.0, 1.0]) <= 1e-12
        A = motion.linear(t)
        error = np.max(np.abs(np.einsum("tri,trj->tij", A, A) - np.eye(2)))
        assert error < bound, (p, error)
        errors.append(error)
    assert errors[0] > errors[1] > errors[2]


@pytest.mark.parametrize("keys", [STRETCH, FIG3], ids=["stretch", "fig3"])
def test_rstar_close_to_lower_bound(keys):
    result = minimize_distortion(keys, knots_per_interval=3)
    assert isinstance(result, DistortionResult)
    bound = Rigidity().lower_bound(keys)
    assert result.lower_bound == bound
    assert result.lower_bound > 0
    assert result.value >= result.lower_bound
    assert result.ratio == result.value / result.lower_bound
    assert result.ratio <= 1.02, result.ratio
    assert abs(Rigidity()(result.motion) - result.value) <= 1e-9 * result.value
    assert result.initial_value == pytest.approx(Rigidity()(result.initial), rel=1e-14)
    assert result.value < result.initial_value
    assert all(stage.lower_bound == bound for stage in result.stages)


# --------------------------------------------------------------------------------------
# Newton's iteration
# --------------------------------------------------------------------------------------

CONVERGENCE_CASES = [(FIG3, 1), (FIG3, 2), (STRETCH, 2)]


@pytest.mark.parametrize(("keys", "order"), CONVERGENCE_CASES, ids=["fig3-R", "fig3-R*", "stretch-R*"])
def test_quadratic_convergence(keys, order):
    start = interpolate(keys).insert_knots([0.5, 1.5, 2.5])
    # tol=0: no stop on the value's convergence (by the Newton decrement), which comes a step before
    # the gradient falls to 1e-8; this is about the rate of the steps down to the rounding floor.
    result = optimize(start, keys, Rigidity(order=order), tol=0.0)
    assert isinstance(result, OptimizationResult)
    assert result.converged
    assert result.iterations >= 4  # a problem that needs several steps
    g = np.array(result.gradient_history) / result.gradient_history[0]
    assert g.size == result.iterations + 1
    assert result.gradient_norm == result.gradient_history[-1]
    # From the first gradient below 1e-2 (relative) on: g_{k+1} <= C g_k², down to the floor.
    first = int(np.argmax(g <= 1e-2))
    assert g[first] <= 1e-2
    tail = g[first:]
    assert tail.size >= 3, g
    assert tail.size <= 5, g  # linear convergence would need many more steps
    assert tail[-1] <= 1e-8
    # The last three steps square the error up to a constant (which depends
    # on the problem's curvature; fig3 with R needs about 120), or reach the
    # rounding floor of the gradient (about 1e-14 of its start here).
    for a, b in list(zip(tail[:-1], tail[1:]))[-3:]:
        assert b <= 200.0 * a**2 or b <= 1e-13, (a, b, g)
    # The last step at least squares the error.
    assert np.log(tail[-1]) / np.log(tail[-2]) >= 1.6, g


@pytest.mark.parametrize(("keys", "order"), CONVERGENCE_CASES, ids=["fig3-R", "fig3-R*", "stretch-R*"])
def test_values_never_increase(keys, order):
    objective = Rigidity(order=order)
    start = interpolate(keys).insert_knots([0.5, 1.5, 2.5])
    result = optimize(start, keys, objective)
    history = np.array(result.history)
    assert history.size == result.iterations + 1
    assert history[0] == result.initial_value and history[-1] == result.value
    assert np.all(np.diff(history) <= 0)
    assert result.initial_value == pytest.approx(objective(start), rel=1e-13)
    assert abs(result.value - objective(result.motion)) <= 1e-10 * result.value
    # Fresh evaluations of the iterates (stopping after k steps) agree and never increase.
    values = [objective(optimize(start, keys, objective, max_iter=k).motion) for k in range(result.iterations + 1)]
    assert np.all(np.diff(values) <= 1e-12 * values[0])
    assert np.allclose(values, history, rtol=1e-10, atol=0)


def dense_reduced_gradient(motion, keys, times, objective):
    """Zᵀ g over the entries the objective depends on, Z a dense null-space basis of B."""
    B = BSpline.design_matrix(times, motion.knots, motion.degree).toarray()
    n = B.shape[1]
    # Null space of B (n × (n − M)), orthonormal: the reduced gradient vanishes exactly
    # when the projection of the gradient onto it does, whatever the basis.
    _, _, vt = np.linalg.svd(B)
    null = vt[B.shape[0] :].T
    d = motion.dim
    gradient = objective.gradient(motion).reshape(n, -1)
    active = np.tile(objective.active_columns(d), d)
    return null.T @ gradient[:, active]


@pytest.mark.parametrize("keys", [FIG3, FIG4], ids=["fig3", "fig4"])
def test_stationary_point_is_a_local_minimum(keys):
    objective = Rigidity()
    start = interpolate(keys).insert_knots([0.5, 1.5, 2.5])
    times = np.arange(4.0)
    result = optimize(start, keys, objective)
    assert result.converged
    assert result.gradient_norm <= 1e-8 * result.initial_gradient_norm
    assert keyframe_error(result.motion, keys, times) <= 1e-12
    # Independent projected gradient, relative to the same at the start.
    at_start = np.linalg.norm(dense_reduced_gradient(start, keys, times, objective))
    at_end = np.linalg.norm(dense_reduced_gradient(result.motion, keys, times, objective))
    assert at_end <= 1e-7 * at_start
    # BFGS over the same free unknowns, from our result, finds nothing lower.
    motion = result.motion
    n, d, cols = motion.coefficients.shape
    D = d * cols
    active = np.tile(objective.active_columns(d), d)
    constraints = InterpolationConstraints(motion.knots, motion.degree, times, keys.coefficients.reshape(4, D), active)
    base = motion.coefficients.reshape(n, D)
    F0 = constraints.free_values(base)

    def moved(x):
        return motion.with_coefficients(constraints.coefficients(x.reshape(F0.shape), base).reshape(n, d, cols))

    def fun(x):
        return objective(moved(x))

    def jac(x):
        return constraints.reduce_gradient(objective.gradient(moved(x)).reshape(n, D)).ravel()

    assert abs(fun(F0.ravel()) - result.value) <= 1e-10 * result.value
    for x0 in (F0.ravel(), F0.ravel() + 1e-4 * np.random.default_rng(1).standard_normal(F0.size)):
        found = scipy.optimize.minimize(fun, x0, jac=jac, method="BFGS", options=dict(gtol=1e-12, maxiter=500))
        assert found.fun >= result.value * (1 - 1e-9), (found.fun, result.value)


# --------------------------------------------------------------------------------------
# Keyframes stay interpolated
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("keys", [FIG3, FIG4], ids=["fig3", "fig4"])
def test_keyframes_kept_by_manual_stages(keys):
    times = np.arange(4.0)
    objective = Rigidity()
    motion = interpolate(keys)
    assert keyframe_error(motion, keys, times) <= 1e-12
    for r in (0.5, 0.25, 0.75):
        motion = optimize(motion.insert_knots(times[:-1] + r), keys, objective).motion
        assert keyframe_error(motion, keys, times) <= 1e-12
    # One knot at a time (coupled conditions), then elevation, then energy.
    motion = optimize(motion.insert_knots([0.1]), keys, objective).motion
    assert keyframe_error(motion, keys, times) <= 1e-12
    motion = optimize(motion.elevate_degree(), keys, objective).motion
    assert keyframe_error(motion, keys, times) <= 1e-12
    for w in (0.1, 1.0):
        motion = optimize(motion, keys, objective + w * Energy(unit_corners(keys.dim))).motion
        assert keyframe_error(motion, keys, times) <= 1e-12


@pytest.mark.parametrize("insert", ["all", "one"])
@pytest.mark.parametrize("refine", ["uniform", "adaptive", "maximum"])
@pytest.mark.parametrize("keys", [FIG3, FIG4], ids=["fig3", "fig4"])
def test_keyframes_kept_after_every_stage(keys, refine, insert, stage_motions):
    times = np.arange(4.0)
    seen = []
    result = minimize_distortion(
        keys, refine=refine, insert=insert, knots_per_interval=2, elevate=1, energy=[0.1, 1.0], callback=seen.append
    )
    # with "adaptive" the callback follows the adaptive run, which may lose to the uniform one
    assert seen == list(result.stages) if refine != "adaptive" else len(seen) == len(result.stages)
    actions = [s.action for s in result.stages]
    assert actions[0] == "interpolate"
    assert actions[-3:] == ["elevate to degree 4", "energy weight 0.1", "energy weight 1"]
    runs = len(result.stages) - 1
    if refine == "adaptive":  # uniform and adaptive placements both ran; the better one is the result
        assert len(stage_motions) == 2 * runs
        for run in stage_motions[:runs]:
            assert keyframe_error(run.motion, keys, times) <= 1e-12
        won = stage_motions[runs:] if result.motion is stage_motions[-1].motion else stage_motions[:runs]
        assert result.value == min(stage_motions[runs - 1].value, stage_motions[-1].value)
        stage_motions = won
    assert len(stage_motions) == runs
    for stage, run in zip(result.stages[1:], stage_motions):
        assert keyframe_error(run.motion, keys, times) <= 1e-12, stage
        assert stage.value == run.value and stage.iterations == run.iterations
    assert keyframe_error(result.motion, keys, times) <= 1e-12
    assert result.motion is stage_motions[-1].motion
    assert result.motion.degree == 4
    assert result.stages[-1].knots == (2 + 3 * 2) * 2  # interior keyframes + 2 knots per interval, doubled by elevation


# --------------------------------------------------------------------------------------
# Refinement strategies and continuation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("knots_per_interval", [1, 3])
@pytest.mark.parametrize("keys", [FIG3, FIG4], ids=["fig3", "fig4"])
def test_adaptive_not_worse_than_uniform(keys, knots_per_interval):
    uniform = minimize_distortion(keys, refine="uniform", knots_per_interval=knots_per_interval)
    adaptive = minimize_distortion(keys, refine="adaptive", knots_per_interval=knots_per_interval)
    assert uniform.converged and adaptive.converged
    assert uniform.stages[-1].knots == adaptive.stages[-1].knots
    assert adaptive.value <= uniform.value, (adaptive.value, uniform.value)
    # (On these examples it is strictly better: the knots really moved.)
    assert adaptive.value < uniform.value * (1 - 1e-4), (adaptive.value, uniform.value)


@pytest.mark.parametrize("knots_per_interval", [1, 3])
def test_adaptive_knots_equidistribute_sqrt_integrand(knots_per_interval):
    # The docstring's rule: equal shares of ∫ sqrt(integrand of the start) per part.
    result = minimize_distortion(FIG3, refine="adaptive", knots_per_interval=knots_per_interval)
    objective = Rigidity()
    knots = np.unique(result.motion.knots)
    assert knots.size == 4 + 3 * knots_per_interval
    shares = np.array(
        [
            integrate.quad(
                lambda s: np.sqrt(objective.integrand(result.initial, [s])[0]), a, b, epsrel=1e-10, limit=200
            )[0]
            for a, b in zip(knots[:-1], knots[1:])
        ]
    ).reshape(3, knots_per_interval + 1)
    assert np.allclose(shares / shares.mean(axis=1, keepdims=True), 1.0, rtol=0, atol=5e-3), shares
    uniform = np.arange(1, knots_per_interval + 1) / (knots_per_interval + 1)
    assert not np.allclose(knots[1:-1].reshape(-1)[:knots_per_interval], uniform, atol=1e-3)


@pytest.mark.parametrize("keys", [FIG3, FIG4], ids=["fig3", "fig4"])
def test_maximum_refinement_puts_knots_at_the_integrand_maximum(keys):
    result = minimize_distortion(keys, refine="maximum", knots_per_interval=1)
    objective = Rigidity()
    knots = np.unique(result.motion.knots)[1:-1]
    new = np.setdiff1d(knots, [1.0, 2.0])
    assert new.size == 3
    for i, x in enumerate(new):
        # Largest integrand of the start, away (a quarter span) from the existing knots.
        s = np.linspace(i + 0.25, i + 0.75, 2001)[1:-1]
        assert i + 0.2 < x < i + 0.8
        assert objective.integrand(result.initial, [x])[0] >= 0.99 * objective.integrand(result.initial, s).max()


def test_uniform_knots_are_evenly_spaced():
    result = minimize_distortion(FIG3, refine="uniform", knots_per_interval=3)
    interior = np.unique(result.motion.knots)[1:-1]
    assert np.allclose(interior, np.arange(1, 12) / 4.0, rtol=0, atol=1e-15)


def test_energy_continuation(stage_motions):
    corners = unit_corners(2)
    plain = minimize_distortion(FIG3, knots_per_interval=2)
    stage_motions.clear()
    result = minimize_distortion(FIG3, knots_per_interval=2, energy=[0.01, 0.1, 1.0])
    # Each stage minimises R* + w E with its own weight: E falls and R* rises as w grows.
    energies, rigidities = [], []
    for w, stage, run in zip([0.01, 0.1, 1.0], result.stages[-3:], stage_motions[-3:]):
        goal = Rigidity() + w * Energy(corners)
        assert abs(stage.value - goal(run.motion)) <= 1e-9 * stage.value
        assert stage.lower_bound == pytest.approx(goal.lower_bound(FIG3), rel=1e-14)
        energies.append(Energy(corners)(run.motion))
        rigidities.append(Rigidity()(run.motion))
    assert energies[0] > energies[1] > energies[2]
    assert rigidities[0] < rigidities[1] < rigidities[2]
    actions = [s.action for s in result.stages]
    assert actions[-3:] == ["energy weight 0.01", "energy weight 0.1", "energy weight 1"]
    assert actions[:-3] == [s.action for s in plain.stages]
    objective = result.objective
    assert isinstance(objective, LinearCombination)
    weights = [w for w, _ in objective.terms]
    kinds = [type(o) for _, o in objective.terms]
    assert weights == [1.0, 1.0] and kinds == [Rigidity, Energy]
    assert np.array_equal(objective.terms[1][1].points, corners)
    final = Rigidity() + Energy(corners)
    assert abs(result.value - final(result.motion)) <= 1e-9 * result.value
    assert result.lower_bound == pytest.approx(
        Rigidity().lower_bound(FIG3) + Energy(corners).lower_bound(FIG3), rel=1e-14
    )
    assert result.initial_value == pytest.approx(final(result.initial), rel=1e-14)
    energy = Energy(corners)
    assert energy(result.motion) < energy(plain.motion)
    assert result.converged


def test_insert_one_matches_insert_all(stage_motions):
    times = np.arange(4.0)
    for keys in (FIG3, STRETCH):
        for knots_per_interval in (1, 3):
            stage_motions.clear()
            one = minimize_distortion(keys, insert="one", knots_per_interval=knots_per_interval)
            assert one.converged
            assert [s.action for s in one.stages][1:4] == ["insert knot 0.5", "insert knot 1.5", "insert knot 2.5"]
            for run in stage_motions:  # coupled conditions after each single knot
                assert keyframe_error(run.motion, keys, times) <= 1e-12
            every = minimize_distortion(keys, insert="all", knots_per_interval=knots_per_interval)
            assert every.converged
            assert np.array_equal(np.unique(one.motion.knots), np.unique(every.motion.knots))
            assert abs(one.value / every.value - 1) <= 0.03, (one.value, every.value)


# --------------------------------------------------------------------------------------
# Bad input and hard problems
# --------------------------------------------------------------------------------------


def test_dimension_mismatch():
    motion = interpolate(FIG3)
    with pytest.raises(ValueError, match="R\\^3"):
        minimize_distortion(FIG3, Rigidity(test_vectors=np.eye(3)))
    with pytest.raises(ValueError, match="R\\^3"):
        minimize_distortion(FIG3, energy=[1.0], energy_points=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="R\\^3"):
        optimize(motion, FIG3, Energy(np.zeros((2, 3))))
    with pytest.raises(ValueError, match="R\\^3"):
        optimize(motion, FIG4, Rigidity())


@pytest.mark.parametrize("damping", [0.0, -0.5, 1.5, float("nan"), float("inf")])
def test_bad_damping(damping):
    with pytest.raises(ValueError, match="damping"):
        optimize(interpolate(FIG3), FIG3, Rigidity(), damping=damping)
    with pytest.raises(ValueError, match="damping"):
        minimize_distortion(FIG3, damping=damping)


def test_damping_one_half_is_accepted():
    result = optimize(interpolate(FIG3).insert_knots([0.5, 1.5, 2.5]), FIG3, Rigidity(), damping=0.5, max_iter=200)
    assert result.converged and result.value < result.initial_value


def test_bad_arguments():
    motion = interpolate(FIG3)
    with pytest.raises(ValueError, match="Keyframes"):
        minimize_distortion(FIG3.coefficients)
    with pytest.raises(ValueError, match="Keyframes"):
        optimize(motion, FIG3.matrices, Rigidity())
    with pytest.raises(ValueError, match="AffineSplineMotion"):
        optimize(motion.coefficients, FIG3, Rigidity())
    with pytest.raises(ValueError, match="Objective"):
        optimize(motion, FIG3, lambda m: 0.0)
    with pytest.raises(ValueError, match="Objective"):
        minimize_distortion(FIG3, "rigidity")
    with pytest.raises(ValueError, match="outside"):
        optimize(motion, FIG3, Rigidity(), times=[0.0, 1.0, 2.0, 5.0])
    with pytest.raises(ValueError, match="outside"):
        optimize(motion, FIG3, Rigidity(), times=[-1.0, 1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="tol"):
        optimize(motion, FIG3, Rigidity(), tol=-1.0)
    with pytest.raises(ValueError, match="max_iter"):
        optimize(motion, FIG3, Rigidity(), max_iter=-1)
    with pytest.raises(ValueError, match="refine"):
        minimize_distortion(FIG3, refine="random")
    with pytest.raises(ValueError, match="insert"):
        minimize_distortion(FIG3, insert="two")
    with pytest.raises(ValueError, match="energy"):
        minimize_distortion(FIG3, energy=[0.1, -1.0])


def test_one_newton_step_on_a_hard_problem():
    # Knots that do not follow the keyframes and an indefinite Hessian at the start.
    start = interpolate(FIG4).insert_knots(np.linspace(0, 3, 10)[1:-1])
    objective = Rigidity()
    result = optimize(start, FIG4, objective, max_iter=1)
    assert result.converged is False
    assert result.iterations == 1
    assert isinstance(result.message, str) and result.message
    assert result.value <= result.initial_value
    assert abs(result.value - objective(result.motion)) <= 1e-10 * result.initial_value
    assert keyframe_error(result.motion, FIG4, np.arange(4.0)) <= 1e-12
    # max_iter=0 returns the (projected) start.
    none = optimize(start, FIG4, objective, max_iter=0)
    assert none.converged is False and none.iterations == 0 and none.value == none.initial_value


@pytest.mark.parametrize("seed", range(4))
def test_few_newton_steps_on_random_hard_problems_never_raise(seed):
    rng = np.random.default_rng(seed)
    dim = 2 + seed % 2
    rotations = Rotation.from_rotvec(np.cumsum(rng.normal(0, 1.2, (5, 3)), axis=0)).as_matrix()[:, :dim, :dim]
    linear = [r @ (np.eye(dim) + 0.6 * rng.standard_normal((dim, dim))) for r in rotations]
    keys = Keyframes(linear=linear, translation=3 * rng.standard_normal((5, dim)))
    start = interpolate(keys).insert_knots(np.sort(rng.uniform(0.05, 3.95, size=5)))
    objective = [Rigidity(), Rigidity(order=1), Rigidity() + 0.5 * Energy(rng.standard_normal((2, dim)))][seed % 3]
    for max_iter in (1, 2, 3):
        result = optimize(start, keys, objective, max_iter=max_iter)
        assert result.iterations <= max_iter
        assert result.message
        if result.message == "reached max_iter":
            assert result.converged is False and result.iterations == max_iter
        assert result.value <= result.initial_value
        assert abs(result.value - objective(result.motion)) <= 1e-10 * result.initial_value
        assert keyframe_error(result.motion, keys, np.arange(5.0)) <= 1e-12


def test_start_that_misses_the_keyframes_is_projected():
    start = interpolate(FIG3).insert_knots([0.5, 1.5, 2.5])
    rng = np.random.default_rng(3)
    wrong = start.with_coefficients(start.coefficients + 0.3 * rng.standard_normal(start.coefficients.shape))
    assert keyframe_error(wrong, FIG3, np.arange(4.0)) > 1e-3
    result = optimize(wrong, FIG3, Rigidity() + 0.1 * Energy(unit_corners(2)))
    assert result.converged
    assert keyframe_error(result.motion, FIG3, np.arange(4.0)) <= 1e-12


def test_rigid_keyframes_reach_zero():
    keys = Keyframes(linear=[rot2(a) for a in (0.0, 0.5, 1.3, 2.0)], translation=[[0, 0], [1, 0], [2, 1], [3, 0]])
    result = minimize_distortion(keys, Rigidity(order=1), knots_per_interval=2)
    assert result.lower_bound == 0.0
    assert result.value <= 1e-3 * result.initial_value


def test_objectives_refuse_motions_too_rough_for_them():
    # Piecewise linear motions have kinks: R* and E would miss the Dirac part there.
    keys = Keyframes(linear=[np.eye(2), [[1.2, 0.1], [0.0, 0.9]], [[0.0, -1.0], [1.0, 0.0]]])
    with pytest.raises(ValueError, match=r"needs a C1 motion; the degree-1 interpolant is only C0"):
        minimize_distortion(keys, degree=1)
    with pytest.raises(ValueError, match=r"needs a C1 motion, but at the knot 0\.5 \(multiplicity 1, degree 1\)"):
        optimize(interpolate(keys, 1).insert_knots([0.5, 1.5]), keys, Rigidity() + Energy([[0.0, 0.0]]))
    # a double knot in a cubic leaves it C1: fine for R*; a triple one (C0) is not
    cubic = interpolate(keys).insert_knots([0.5, 1.5])
    assert optimize(cubic.insert_knots([0.5]), keys, Rigidity()).converged
    with pytest.raises(ValueError, match=r"only C0"):
        optimize(cubic.insert_knots([0.5, 0.5]), keys, Rigidity())
    # R needs only continuity: degree 1 works, and respects its lower bound
    result = minimize_distortion(keys, Rigidity(order=1), degree=1, knots_per_interval=2)
    assert result.value >= result.lower_bound > 0
