"""Motion fitting (affmotion.fitting): exactness, derivatives, the influence trace, gaps, bad input."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affmotion import (
    AffineSplineMotion,
    Energy,
    InputError,
    Keyframes,
    Rigidity,
    fit,
    fit_markers,
    fitting,
    markers_body,
)
from affmotion._kernel import influence as kernels
from affmotion.fitting.body import _normalised_body
from affmotion.fitting.data_term import _DataTerm, _Quadratic
from affmotion.fitting.rigid_start import _rigidity_stage
from affmotion.fitting.solver import _assemble, _factor
from affmotion.objectives.assembly import blocks_to_sparse

BODY = np.array([[0.10, 0.00, 0.02], [-0.05, 0.08, 0.00], [-0.04, -0.07, 0.03], [0.01, 0.01, -0.09]])


def spline_motion(rng, spans=6, degree=3, domain=(0.0, 2.0)):
    """A random affine spline motion near the identity on uniform knots."""
    lo, hi = domain
    interior = np.linspace(lo, hi, spans + 1)[1:-1]
    knots = np.concatenate([[lo] * (degree + 1), interior, [hi] * (degree + 1)])
    n = knots.size - degree - 1
    c = np.zeros((n, 3, 4))
    c[:, :, :3] = np.eye(3) + 0.2 * rng.normal(size=(n, 3, 3))
    c[:, :, 3] = rng.normal(size=(n, 3))
    return AffineSplineMotion(knots, c, degree)


def markers_of(motion, body, times):
    return motion.apply(body, times)


def rigid_truth(times):
    """A smooth rigid motion: rotation vector and translation from a few sinusoids."""
    rv = np.stack([0.4 * np.sin(1.3 * times), 0.3 * np.cos(0.9 * times + 0.4), 0.5 * np.sin(0.7 * times + 1.0)], 1)
    v = np.stack([0.8 * times, 0.1 * np.sin(2.0 * times), 0.05 * np.cos(1.5 * times)], 1)
    return Rotation.from_rotvec(rv).as_matrix(), v


# --- exact recovery --------------------------------------------------------------------------


@pytest.mark.parametrize("gaps", [False, True])
def test_a_noise_free_motion_in_the_fitting_space_is_recovered_exactly(gaps):
    rng = np.random.default_rng(1)
    truth = spline_motion(rng)
    t = np.linspace(0.0, 2.0, 241)
    m = markers_of(truth, BODY, t)
    if gaps:  # at the start, in the middle and at the end, one marker at a time
        m[:20, 0] = np.nan
        m[100:140, 1] = np.nan
        m[-25:, 2] = np.nan
    result = fit_markers(m, t, body=BODY, knots=truth.knots[4:-4], smoothing=0.0, energy=0.0)
    assert np.abs(result.motion.coefficients - truth.coefficients).max() < 1e-9
    assert np.nanmax(result.residuals) < 1e-10
    # with nothing to smooth, the influence matrix is a projection onto the spline space: tr S = its dimension
    assert result.dof == pytest.approx(truth.coefficients.size, rel=1e-8)


def test_fit_of_poses_recovers_a_motion_in_the_fitting_space():
    rng = np.random.default_rng(2)
    truth = spline_motion(rng, spans=4)
    t = np.linspace(0.0, 2.0, 101)
    poses = Keyframes(matrices=truth(t), times=t)
    result = fit(poses, knots=truth.knots[4:-4], smoothing=0.0, energy=0.0)
    assert np.abs(result.motion(t) - truth(t)).max() < 1e-10
    assert result.body.shape == (8, 3)


# --- the data term ---------------------------------------------------------------------------


def small_problem(seed=3, gaps=True):
    rng = np.random.default_rng(seed)
    truth = spline_motion(rng, spans=3)
    t = np.sort(rng.uniform(0.0, 2.0, 60))
    t[0], t[-1] = 0.0, 2.0
    m = markers_of(truth, BODY, t) + 0.01 * rng.normal(size=(60, 4, 3))
    w = np.ones((60, 4))
    if gaps:
        w[10:20, 1] = 0.0
        m[10:20, 1] = 0.0
    data = _DataTerm(truth.knots, truth.degree, t, m, w, BODY)
    return truth, data, rng


def test_the_data_term_matches_a_direct_sum_and_its_gradient_finite_differences():
    truth, data, rng = small_problem()
    c = truth.coefficients + 0.05 * rng.normal(size=truth.coefficients.shape)
    motion = truth.with_coefficients(c)
    direct = np.sum(data.weights[..., None] * (motion.apply(BODY, data.times) - data.markers) ** 2)
    value, gradient = data.value_gradient(c)
    assert value == pytest.approx(direct, rel=1e-13)
    h = 1e-6
    numeric = np.zeros(c.size)
    for i in range(c.size):
        e = np.zeros(c.size)
        e[i] = h
        numeric[i] = (
            data.value_gradient(c + e.reshape(c.shape))[0] - data.value_gradient(c - e.reshape(c.shape))[0]
        ) / (2 * h)
    assert np.abs(gradient.ravel() - numeric).max() < 1e-6 * max(1.0, np.abs(numeric).max())


def test_the_data_term_hessian_is_the_finite_difference_of_its_gradient():
    truth, data, _rng = small_problem()
    c = truth.coefficients
    hessian = blocks_to_sparse(data.blocks).toarray()
    h = 1e-5
    numeric = np.zeros((c.size, c.size))
    for i in range(c.size):
        e = np.zeros(c.size)
        e[i] = h
        plus = data.value_gradient(c + e.reshape(c.shape))[1].ravel()
        minus = data.value_gradient(c - e.reshape(c.shape))[1].ravel()
        numeric[:, i] = (plus - minus) / (2 * h)
    assert np.abs(hessian - numeric).max() < 1e-6 * np.abs(hessian).max()
    assert np.allclose(hessian, hessian.T)
    assert np.linalg.eigvalsh(hessian).min() > -1e-10 * np.abs(hessian).max()  # positive semidefinite


def test_the_line_polynomial_is_the_exact_change_along_a_step():
    truth, data, rng = small_problem()
    c = truth.coefficients
    step = rng.normal(size=c.shape)
    line = data.line(c, step)
    for alpha in (0.3, -1.2, 2.0):
        change = data.value_gradient(c + alpha * step)[0] - data.value_gradient(c)[0]
        assert line[0] * alpha + line[1] * alpha**2 == pytest.approx(change, rel=1e-10)
    assert line[2] == line[3] == 0.0


def test_the_fixed_quadratic_energy_equals_the_energy():
    truth, _data, rng = small_problem()
    energy = Energy(BODY)
    quadratic = _Quadratic.of(energy, truth.knots, truth.degree, truth.coefficients.shape)
    assert quadratic(truth) == pytest.approx(energy(truth), rel=1e-12)
    assert np.allclose(quadratic.gradient(truth), energy.gradient(truth), rtol=1e-11, atol=1e-11)
    step = rng.normal(size=truth.coefficients.shape)
    assert quadratic.change(truth, step) == pytest.approx(energy.change(truth, step), rel=1e-10)


# --- the influence trace ---------------------------------------------------------------------


def dense_system(seed=4):
    truth, data, _rng = small_problem(seed)
    penalty = 1e-3 * Rigidity() + 1e-4 * Energy(BODY)
    *_, blocks = _assemble(data, penalty, truth.coefficients, True, True)
    return data, blocks


def test_takahashi_sweep_gives_the_trace_of_the_dense_inverse():
    data, blocks = dense_system()
    factor, _ = _factor(blocks)
    h = blocks_to_sparse(blocks).toarray()
    hf = blocks_to_sparse(data.blocks).toarray()
    dense = float(np.trace(np.linalg.solve(h, hf)))
    lb = kernels.factor_blocks(factor, data.n, 12, data.degree)
    assert kernels._sweep(lb, data.blocks) == pytest.approx(dense, rel=1e-10)
    assert kernels._compiled()(lb, np.ascontiguousarray(data.blocks)) == pytest.approx(dense, rel=1e-10)
    assert kernels.influence_trace(factor, data.blocks) == pytest.approx(dense, rel=1e-10)


def test_factor_blocks_rebuild_the_cholesky_factor():
    data, blocks = dense_system()
    factor, _banded = _factor(blocks)
    lb = kernels.factor_blocks(factor, data.n, 12, data.degree)
    n, D, p = data.n, 12, data.degree
    dense = np.zeros((n * D, n * D))
    for j in range(n):
        for delta in range(p + 1):
            if j + delta < n:
                dense[(j + delta) * D : (j + delta + 1) * D, j * D : (j + 1) * D] = lb[j, delta]
    h = blocks_to_sparse(blocks).toarray()
    assert np.abs(dense @ dense.T - h).max() < 1e-10 * np.abs(h).max()


def test_the_fit_reports_the_gcv_score_of_its_dense_influence_matrix():
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 2.0, 121)
    rotation, v = rigid_truth(t)
    m = np.einsum("trc,kc->tkr", rotation, BODY) + v[:, None] + 0.002 * rng.normal(size=(121, 4, 3))
    result = fit_markers(m, t, body=BODY, knots=8, smoothing=1e-5, energy=1e-6)
    # the same problem through the internal stages, in the normalised body coordinates the fit uses
    normalised, frame = _normalised_body(BODY)
    knots = result.motion.knots
    data = _DataTerm(knots, 3, t, m, np.ones((121, 4)), normalised)
    quadratic = _Quadratic.of(Energy(normalised), knots, 3, result.motion.coefficients.shape)
    _, choice = _rigidity_stage(data, Rigidity(), quadratic, 1e-6, None, "value", 1e-5, 50, BODY)
    assert np.abs(choice.solution.coefficients @ frame - result.motion.coefficients).max() < 1e-12
    final, penalty = choice.problem  # the data with the rigid prior's pseudo-observations, and μ E + λ R*
    coefficients = choice.solution.coefficients
    *_, gradient, blocks = _assemble(final, penalty, coefficients, True, False)
    start = np.abs(data.value_gradient(np.zeros_like(coefficients))[1]).max()
    assert np.abs(gradient).max() < 1e-9 * start  # a stationary point
    # tr S = tr(H⁻¹ H_F) with H Φ's exact Hessian and H_F that of the markers alone (not the prior), densely
    h = blocks_to_sparse(blocks).toarray()
    hf = blocks_to_sparse(final.real_blocks).toarray()
    assert np.abs(hf - blocks_to_sparse(data.blocks).toarray()).max() == 0.0
    dof = float(np.trace(np.linalg.solve(h, hf)))
    assert result.dof == pytest.approx(dof, rel=1e-8)
    count = 121 * 4 * 3
    rss = result.data_term
    assert rss == pytest.approx(data.rss(coefficients), rel=1e-12)
    assert result.gcv == pytest.approx(count * rss / (count - dof) ** 2, rel=1e-8)
    assert result.noise == pytest.approx(np.sqrt(rss / (count - dof)), rel=1e-8)


# --- fitting noisy, gappy data ---------------------------------------------------------------


def noisy_cluster(sigma=0.001, seed=6, frames=400):
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 100.0
    rotation, v = rigid_truth(t)
    true = np.einsum("trc,kc->tkr", rotation, BODY) + v[:, None]
    m = true + sigma * rng.normal(size=true.shape)
    gap = np.zeros(m.shape[:2], dtype=bool)
    gap[:15, 0] = True  # start
    gap[150:190, 1] = True  # middle, 40 frames
    gap[-20:, 3] = True  # end
    m[gap] = np.nan
    return t, m, true, gap


def test_gcv_fit_of_a_noisy_cluster_with_gaps_at_start_middle_and_end():
    sigma = 0.001
    t, m, true, gap = noisy_cluster(sigma)
    result = fit_markers(m, t)
    assert result.converged
    # the estimated body is the true one up to a rigid motion: same pairwise distances
    distance = np.linalg.norm(BODY[:, None] - BODY[None], axis=2)
    estimated = np.linalg.norm(result.body[:, None] - result.body[None], axis=2)
    assert np.abs(distance - estimated).max() < 3 * sigma
    error = np.linalg.norm(result.motion.apply(result.body, t) - true, axis=2)
    assert np.sqrt(np.mean(error[~gap] ** 2)) < sigma  # below the noise of one marker (√3 σ)
    for rows, k in ((slice(0, 15), 0), (slice(150, 190), 1), (slice(-20, None), 3)):
        assert np.sqrt(np.mean(error[rows, k] ** 2)) < 3 * sigma
    assert result.noise == pytest.approx(sigma, rel=0.2)
    assert np.isnan(result.residuals[gap]).all() and np.isfinite(result.residuals[~gap]).all()
    assert result.residual_rms.shape == (4,)
    assert 0 < result.lower_bound <= result.value * (1 + 1e-9)


def test_the_noise_level_gives_the_discrepancy_principle():
    sigma = 0.001
    t, m, _, gap = noisy_cluster(sigma, seed=7, frames=300)
    result = fit_markers(m, t, smoothing={"noise": sigma})
    count = 3 * int((~gap).sum())
    assert result.data_term == pytest.approx(sigma**2 * (count - result.dof), rel=0.05)


def test_markers_body_is_the_shape_in_its_principal_frame():
    rng = np.random.default_rng(8)
    rotations = Rotation.random(20, random_state=9).as_matrix()
    frames = np.einsum("trc,kc->tkr", rotations, BODY) + rng.normal(size=(20, 1, 3))
    body = markers_body(frames)
    assert np.abs(body.mean(axis=0)).max() < 1e-12
    spread = body.T @ body
    assert np.abs(spread - np.diag(np.diag(spread))).max() < 1e-12  # principal axes
    assert np.all(np.diff(np.diag(spread)) <= 0)
    # congruent to BODY: a rotation maps one onto the other (measured on the points: SciPy >= 1.17's own rmsd
    # is the square root of a difference of sums, 4e-9 for points that agree to 1e-16)
    rotation, _ = Rotation.align_vectors(body, BODY - BODY.mean(axis=0))
    assert np.abs(rotation.apply(BODY - BODY.mean(axis=0)) - body).max() < 1e-12


def test_frame_rigid_fits_agree_with_scipy_align_vectors():
    rng = np.random.default_rng(10)
    rotations = Rotation.random(6, random_state=11)
    m = np.einsum("trc,kc->tkr", rotations.as_matrix(), BODY) + 0.01 * rng.normal(size=(6, 4, 3))
    w = np.ones((6, 4))
    w[2, 1] = 0.0
    poses, valid = fitting.frame_rigid_fits(m, w, BODY)
    assert valid.all()
    for i in range(6):
        seen = w[i] > 0
        x, y = BODY[seen], m[i, seen]
        expected, _ = Rotation.align_vectors(y - y.mean(0), x - x.mean(0))
        assert np.abs(poses[i, :, :3] - expected.as_matrix()).max() < 1e-10
    w[3, :2] = 0.0  # two markers left: no rotation
    assert not fitting.frame_rigid_fits(m, w, BODY)[1][3]


# --- bad input -------------------------------------------------------------------------------


def test_bad_input_is_named():
    t = np.linspace(0, 1, 50)
    m = np.zeros((50, 4, 3)) + BODY
    with pytest.raises(InputError, match="3 non-collinear markers"):
        fit_markers(m[:, :2], t)
    collinear = np.stack([np.zeros(3), np.ones(3), 2 * np.ones(3)])
    with pytest.raises(InputError, match="non-collinear.*a line"):
        fit_markers(np.zeros((50, 3, 3)) + collinear, t)
    lost = m.copy()
    lost[:, 2] = np.nan
    with pytest.raises(InputError, match="Marker 2 .* NaN in every frame"):
        fit_markers(lost, t)
    with pytest.raises(InputError, match=r"increasing `times`.*times\[10\]"):
        fit_markers(m, np.r_[t[:10], t[8:48]])
    with pytest.raises(InputError, match="shape"):
        fit_markers(m[:, :, 0], t)
    with pytest.raises(InputError, match="smoothing"):
        fit_markers(m, t, smoothing="aic")
    with pytest.raises(InputError, match="noise"):
        fit_markers(m, t, smoothing={"noise": -1.0})
    with pytest.raises(InputError, match="knots"):
        fit_markers(m, t, knots="dense")
    with pytest.raises(InputError, match="knots"):
        fit_markers(m, t, knots=[0.5, 2.0])
    with pytest.raises(InputError, match="degree"):
        fit_markers(m, t, degree=1)
    with pytest.raises(InputError, match="energy"):
        fit_markers(m, t, energy=-1.0)
    every = m.copy()
    every[np.arange(50), np.arange(50) % 4] = np.nan
    with pytest.raises(InputError, match="No frame .* shows every marker"):
        fit_markers(every, t)
    with pytest.raises(InputError, match="Expected `times`"):
        fit(np.tile(np.eye(4), (5, 1, 1)))


def test_long_recordings_choose_their_weights_on_a_central_window(monkeypatch):
    sigma = 0.001
    t, m, true, gap = noisy_cluster(sigma, seed=12, frames=700)
    monkeypatch.setattr(fitting.markers, "_WINDOW", 300)
    result = fit_markers(m, t)
    window = fit_markers(m[200:500], t[200:500], body=result.body)
    assert result.smoothing == window.smoothing and result.energy == window.energy
    # the same knot spacing, over the whole recording
    spacing = np.diff(np.unique(window.motion.knots)).mean()
    assert np.diff(np.unique(result.motion.knots)).mean() == pytest.approx(spacing, rel=0.05)
    error = np.linalg.norm(result.motion.apply(result.body, t) - true, axis=2)
    assert np.sqrt(np.mean(error[~gap] ** 2)) < sigma


def test_rigid_spline_is_near_rigid_and_near_the_fit():
    sigma = 0.001
    t, m, true, gap = noisy_cluster(sigma, seed=13, frames=300)
    result = fit_markers(m, t)
    rigid = fitting.rigid_spline(result)
    a = rigid.linear(t)
    assert np.abs(np.swapaxes(a, 1, 2) @ a - np.eye(3)).max() < 0.01
    fitted = result.motion.apply(result.body, t)
    assert np.sqrt(np.mean(np.sum((rigid.apply(result.body, t) - fitted) ** 2, axis=2))) < sigma
    error = np.linalg.norm(rigid.apply(result.body, t) - true, axis=2)
    assert np.sqrt(np.mean(error[~gap] ** 2)) < sigma


def twisting_motion(T=301, rate=100.0):
    """A rigid motion R(t) = Rot(z, 0.8 t) Rot(x, φ(t)), φ a cubic, about the line through markers 0 and 1 (x axis).

    The least rotation taking the line's direction u(t₀) to u(t) is Rot(z, 0.8 (t − t₀)), so the twist of
    :func:`fitting.twist_bridge` is φ(t) − φ(t₀): a cubic, which its C2 cubic interpolation reproduces.
    """
    t = np.arange(T) / rate
    phi = 0.6 * t - 0.8 * t**2 + 0.5 * t**3
    rotations = (
        Rotation.from_rotvec(np.outer(0.8 * t, [0.0, 0.0, 1.0])) * Rotation.from_rotvec(np.outer(phi, [1.0, 0.0, 0.0]))
    ).as_matrix()
    body = np.array([[0.12, 0.0, 0.0], [-0.12, 0.0, 0.0], [0.03, 0.1, 0.01], [-0.03, -0.1, 0.02]])
    v = np.stack([1.2 * t, 0.1 * np.sin(3 * t), np.full_like(t, 0.9)], 1)
    return t, rotations, v, body


def test_twist_bridge_restores_a_cubic_twist_about_the_seen_pair_and_keeps_the_seen_markers():
    t, rotations, v, body = twisting_motion()
    poses = np.concatenate([rotations, v[..., None]], axis=2)
    seen = np.ones((t.size, 4), bool)
    seen[130:170, 2:] = False
    wrong = poses.copy()
    # Inside the run: turned about the line through markers 0 and 1 (what two markers cannot see), by 0.3 rad.
    u = np.einsum("trc,c->tr", rotations[130:170], [1.0, 0.0, 0.0])
    turn = Rotation.from_rotvec(0.3 * u).as_matrix()
    pivot = np.einsum("trc,c->tr", poses[130:170], np.r_[body[0], 1.0])
    wrong[130:170, :, :3] = turn @ rotations[130:170]
    wrong[130:170, :, 3] = pivot - np.einsum("trc,c->tr", wrong[130:170, :, :3], body[0])
    homog = np.c_[body, np.ones(4)]
    assert np.allclose(np.einsum("trc,kc->tkr", wrong, homog)[:, :2], np.einsum("trc,kc->tkr", poses, homog)[:, :2])
    bridged = fitting.twist_bridge(wrong, seen.sum(1) >= 3, seen, body, t)
    assert np.abs(bridged - poses).max() < 1e-10
    # A run touching the end has no frames after it: left as it is.
    seen[280:, 2:] = False
    wrong[280:] = poses[280:] * 0.5
    assert np.array_equal(fitting.twist_bridge(wrong, seen.sum(1) >= 3, seen, body, t)[280:], wrong[280:])


def test_a_gap_leaving_two_markers_is_filled_from_the_twist_around_it(monkeypatch):
    # Noise-free: the markers outside the gap fit to ~1e-8 m, and the bridge is exact for this cubic twist, so
    # the hidden markers follow to the spline's approximation error of the rotation over the gap: bounded by
    # 1e-4 of the cluster's size (0.24 m). Without the bridge (the twist following the near-rigid start, bridged
    # in affine space) the error is ~100 times as large.
    t, rotations, v, body = twisting_motion()
    true = np.einsum("trc,kc->tkr", rotations, body) + v[:, None]
    markers = true.copy()
    markers[130:170, 2:] = np.nan
    size = np.ptp(body, axis=0).max()
    result = fit_markers(markers, t)
    error = np.linalg.norm(result.motion.apply(result.body, t) - true, axis=2)
    assert error[130:170, 2:].max() < 1e-4 * size
    assert np.sqrt(np.mean(error[:120] ** 2)) < 1e-7
    monkeypatch.setattr(fitting.rigid_start, "twist_bridge", lambda poses, *args, **kwargs: poses)
    unbridged = fit_markers(markers, t)
    before = np.linalg.norm(unbridged.motion.apply(unbridged.body, t) - true, axis=2)
    assert before[130:170, 2:].max() > 10 * error[130:170, 2:].max()
