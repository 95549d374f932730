"""fit_markers on the hard cases of issue #25: flat 3-marker clusters, length units, whole-cluster blackouts."""

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from affmotion import fit_markers
from affmotion.errors import ComputationError, InputError
from affmotion.fitting import frame_rigid_fits, rigid_spline
from affmotion.fitting.solver import _shifted
from affmotion.solve.problem import MAX_DEGREE

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
PELVIS = ["Daphnee:ASISr", "Daphnee:ASISl", "Daphnee:PSISr", "Daphnee:PSISl"]
THREE = np.array([[0.12, 0.0, 0.0], [-0.12, 0.02, 0.0], [0.0, -0.15, 0.03]])
FOUR = np.array([[0.12, 0.06, 0.00], [-0.12, 0.06, 0.00], [0.045, -0.11, 0.025], [-0.045, -0.11, 0.025]])


def walking(body, frames=400):
    """A smooth rigid motion of ``body`` at 100 Hz (a walk with some sway): times and true marker positions."""
    t = np.arange(frames) / 100.0
    angles = np.stack([0.3 * np.sin(2 * t), 0.2 * np.cos(1.3 * t), 0.5 * np.sin(0.7 * t)], 1)
    rotation = Rotation.from_rotvec(angles).as_matrix()
    translation = np.stack([1.2 * t, 0.1 * np.sin(3 * t), 0.9 + 0.02 * np.cos(2 * t)], 1)
    return t, np.einsum("trc,kc->tkr", rotation, body) + translation[:, None]


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def test_a_three_marker_cluster_fits_to_the_noise_level():
    t, truth = walking(THREE)
    sigma = 1e-3
    markers = truth + np.random.default_rng(1).normal(scale=sigma, size=truth.shape)
    result = fit_markers(markers, t)
    assert result.converged
    # σ per coordinate: a fit that averages the noise out is well inside σ √3 of the truth.
    assert rms(result.motion.apply(result.body, t), truth) < 0.5 * sigma
    assert np.all(result.residual_rms < 2.5 * sigma)
    a = result.motion(t)[:, :3, :3]
    assert np.abs(np.einsum("tki,tkj->tij", a, a) - np.eye(3)).max() < 1e-2  # the unseen normal held rigid
    rigid = rigid_spline(result)(t)[:, :3, :3]
    assert np.abs(np.einsum("tki,tkj->tij", rigid, rigid) - np.eye(3)).max() < 1e-2


def test_a_three_marker_cluster_with_gaps_and_a_high_degree():
    t, truth = walking(THREE, 200)
    markers = truth + np.random.default_rng(2).normal(scale=1e-3, size=truth.shape)
    markers[60:80, 1] = np.nan
    result = fit_markers(markers, t, degree=7)
    assert rms(result.motion.apply(result.body, t), truth) < 1e-3
    # Degree 40 (it crashed on a missing factor): refused by name, past the optimiser's MAX_DEGREE.
    with pytest.raises(InputError, match=f"degree.*<= {MAX_DEGREE}"):
        fit_markers(markers, t, degree=40, knots=4)


def test_two_markers_fit_a_planar_motion():
    t = np.arange(300) / 100.0
    body = np.array([[0.1, 0.02], [-0.12, -0.01]])
    angle = 0.5 * np.sin(1.5 * t)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], 1)
    truth = np.einsum("trc,kc->tkr", rotation, body) + np.stack([t, 0.2 * np.sin(2 * t)], 1)[:, None]
    markers = truth + np.random.default_rng(0).normal(scale=1e-3, size=truth.shape)
    result = fit_markers(markers, t)
    assert rms(result.motion.apply(result.body, t), truth) < 0.5e-3
    a = result.motion(t)[:, :2, :2]
    assert np.abs(np.einsum("tki,tkj->tij", a, a) - np.eye(2)).max() < 1e-2


def test_collinear_markers_are_refused_by_index():
    t, truth = walking(np.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.2, 0.0, 0.0]]), 50)
    with pytest.raises(InputError, match="markers 0, 1, 2"):
        fit_markers(truth, t)


def test_a_failed_factorisation_is_a_computation_error():
    banded = np.ones((4, 8))
    banded[0, 3] = np.nan
    with pytest.raises(ComputationError):
        _shifted(banded)


def test_a_frame_with_only_small_weights_is_not_pulled_to_the_origin():
    # The fill-in of a frame where nothing is seen comes at 10⁻² weight: its rigid fit is still the
    # weighted mean's (it was divided by max(Σw, 1), a centroid at 4 % of the way from the origin).
    _, truth = walking(FOUR, 3)
    weights = np.full((3, 4), 1e-2)
    poses, _ = frame_rigid_fits(truth + 50.0, weights, FOUR)
    carried = np.einsum("trc,kc->tkr", poses, np.c_[FOUR, np.ones(4)])
    assert np.abs(carried - (truth + 50.0)).max() < 1e-9
    _, none = frame_rigid_fits(truth, np.zeros((3, 4)), FOUR)
    assert not none.any()


@pytest.mark.parametrize("body", [FOUR, THREE], ids=["four", "three"])
def test_the_fit_does_not_depend_on_the_length_unit(body):
    t, truth = walking(body, 300)
    markers = truth + np.random.default_rng(3).normal(scale=1e-3, size=truth.shape)
    markers[100:130, 0] = np.nan
    metres = fit_markers(markers, t)
    c0 = metres.motion.coefficients
    for scale in (1000.0, 2.0**10, 2.0**-7):
        other = fit_markers(markers * scale, t)
        c1 = other.motion.coefficients
        assert np.abs(c1[..., :3] - c0[..., :3]).max() < 1e-6 * np.abs(c0[..., :3]).max()
        assert np.abs(c1[..., 3] / scale - c0[..., 3]).max() < 1e-6 * np.abs(c0[..., 3]).max()
        assert np.nanmax(np.abs(other.residuals / scale - metres.residuals)) < 1e-6 * np.nanmax(metres.residuals)
        assert other.smoothing == pytest.approx(metres.smoothing * scale**2, rel=1e-5)  # λ: F grows as length²
        assert other.energy == pytest.approx(metres.energy, rel=1e-5)  # μ: E grows as F does


def gap_oracle(t, truth, a, b):
    """What a smooth motion can do across the gap [a, b) without noise, from the true positions next to it.

    Inside: a C2 cubic through 4 true frames on each side. At an end of the recording, where there is one
    side only: the true position and velocity at the last frame seen, continued linearly (the extrapolation
    of a smoothing spline; a cubic through one side extrapolates the noise's curvature).
    """
    if 0 < a and b < t.size:
        known = np.r_[a - 4 : a, b : b + 4]
        return make_interp_spline(t[known], truth[known], k=3)(t[a:b])
    k = b if a == 0 else a - 1
    velocity = (truth[k + 1] - truth[k - 1]) / (t[k + 1] - t[k - 1])
    return truth[k] + (t[a:b] - t[k])[:, None, None] * velocity


@pytest.mark.parametrize("length", [1, 10, 40, 200])
@pytest.mark.parametrize("where", ["start", "middle", "end"])
def test_a_whole_cluster_blackout_is_bridged(length, where):
    frames = 600
    t, truth = walking(FOUR, frames)
    markers = truth + np.random.default_rng(4).normal(scale=1e-3, size=truth.shape)
    a = {"start": 0, "middle": frames // 2 - length // 2, "end": frames - length}[where]
    b = a + length
    markers[a:b] = np.nan
    result = fit_markers(markers, t)
    fitted = result.motion.apply(result.body, t)
    error = rms(fitted[a:b], truth[a:b])
    oracle = rms(gap_oracle(t, truth, a, b), truth[a:b])
    # Within 2× of the noise-free oracle, up to the noise's share: inside a gap the fit's error at its
    # ends (σ = 1 mm); at an end of the recording the velocity the fit has from noisy data, continued.
    floor = 2e-3 if where == "middle" else 5e-3
    assert error < 2.0 * oracle + floor
    outside = np.r_[0:a, b:frames]
    assert rms(fitted[outside], truth[outside]) < 1e-3  # the fit elsewhere at the noise level
    rigid = rigid_spline(result).apply(result.body, t)
    assert rms(rigid[a:b], truth[a:b]) < 2.0 * oracle + floor + 1e-3  # nothing pulled towards the origin


@pytest.mark.skipif(not (REALDATA / "Vicon.c3d").exists(), reason="real recordings absent")
@pytest.mark.parametrize("length", [1, 10, 40])
def test_a_blackout_of_the_real_pelvis_stays_near_the_full_fit(length):
    from affmotion.io.mocap import read_c3d

    data = read_c3d(REALDATA / "Vicon.c3d", PELVIS)
    m, t = data.markers, data.times
    full = fit_markers(m, t)
    seen = np.flatnonzero(np.all(np.isfinite(m[..., 0]), axis=1))
    a = int(seen[seen.size // 2])
    hidden = m.copy()
    hidden[a : a + length] = np.nan
    part = fit_markers(hidden, t)
    inside = slice(a, a + length)
    gap = rms(part.motion.apply(part.body, t[inside]), full.motion.apply(full.body, t[inside]))
    assert part.converged
    assert gap < {1: 2e-3, 10: 5e-3, 40: 3e-2}[length]
    rigid = rms(rigid_spline(part).apply(part.body, t[inside]), full.motion.apply(full.body, t[inside]))
    assert rigid < {1: 3e-3, 10: 6e-3, 40: 3e-2}[length]
