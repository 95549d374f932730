"""The benchmarks' PCA gap filler (after Gløersen & Federolf 2016) on synthetic markers whose truth is known."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from benchmark_modules import load

pca_filler = load("pca_filler")


def rigid_markers(count=6, frames=400, seed=0):
    """A rigid body of ``count`` markers (about 6 cm apart) turning by up to ±25° and walking 2 m: (T, K, 3), metres."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 100.0
    body = rng.normal(scale=0.06, size=(count, 3))
    rotvec = np.stack([0.4 * np.sin(4.4 * t), 0.3 * np.sin(2.5 * t + 1), 0.2 * np.cos(3.1 * t)], axis=1)
    position = np.stack([0.5 * t, 0.1 * np.sin(t), 1.0 + 0 * t], axis=1)
    return np.einsum("trc,kc->tkr", Rotation.from_rotvec(rotvec).as_matrix(), body) + position[:, None]


def test_a_30_frame_gap_of_a_rigid_body_is_filled_to_a_millimetre_and_nothing_seen_moves():
    truth = rigid_markers()
    data = truth.copy()
    data[150:180, 2] = np.nan
    filled = pca_filler.fill_gaps_pca(data)
    travel = np.ptp(truth[150:180, 2], axis=0).max()
    error = np.linalg.norm(filled[150:180, 2] - truth[150:180, 2], axis=1).max()
    assert travel > 0.1 and error < 2e-3  # the marker travels > 10 cm through the gap, the fill is within 2 mm
    seen = np.isfinite(data)
    assert np.array_equal(filled[seen], data[seen])


def test_markers_linear_in_a_two_dimensional_motion_are_rebuilt_to_the_missing_weight_squared():
    """The paper's weighting: with the missing marker weighted w, its fill is exact to O(w²) of its motion."""
    rng = np.random.default_rng(1)
    latent = np.stack([np.sin(np.linspace(0, 9, 300)), np.cos(np.linspace(0, 5, 300)) ** 3], axis=1)
    truth = (latent @ rng.normal(size=(2, 15))).reshape(300, 5, 3) + rng.normal(size=(5, 3))
    data = truth.copy()
    data[100:140, 4] = np.nan
    errors = []
    for weight in (0.2, 0.02):
        filled = pca_filler.fill_gaps_pca(data, sigma=10.0, missing_weight=weight)
        errors.append(np.abs(filled[100:140, 4] - truth[100:140, 4]).max() / np.ptp(truth[:, 4]))
    assert errors[1] < 1e-3
    assert errors[1] < errors[0] / 20  # ~ w²: 100 times smaller for a weight 10 times smaller


def test_the_fill_agrees_with_a_least_squares_regression_on_the_other_markers():
    """An independent reconstruction: marker 3 regressed (affinely) on the others over the complete frames."""
    truth = rigid_markers(count=5, seed=2)
    data = truth.copy()
    data[200:230, 3] = np.nan
    filled = pca_filler.fill_gaps_pca(data, sigma=1.0, min_cum_sv=0.9999)
    donors = np.delete(truth, 3, axis=1).reshape(truth.shape[0], -1)
    design = np.hstack([donors, np.ones((truth.shape[0], 1))])
    train = np.ones(truth.shape[0], bool)
    train[200:230] = False
    coefficients, *_ = np.linalg.lstsq(design[train], truth[train, 3], rcond=None)
    regression = design[200:230] @ coefficients
    assert np.abs(filled[200:230, 3] - regression).max() < 2e-4
    assert np.abs(filled[200:230, 3] - truth[200:230, 3]).max() < 2e-4


def test_units_scale_out_and_the_lab_origin_does_not_matter():
    truth = rigid_markers(seed=3)
    data = truth.copy()
    data[50:90, 0] = np.nan
    data[300:310, 4] = np.nan
    filled = pca_filler.fill_gaps_pca(data)
    in_mm = pca_filler.fill_gaps_pca(1e3 * data, sigma=200.0)
    moved = pca_filler.fill_gaps_pca(data + [50.0, -20.0, 3.0])
    np.testing.assert_allclose(in_mm, 1e3 * filled, rtol=1e-9)
    np.testing.assert_allclose(moved - [50.0, -20.0, 3.0], filled, atol=1e-9)


def test_a_frame_no_donor_sees_stays_unfilled_and_scattered_gaps_in_every_marker_are_filled():
    truth = rigid_markers(count=6, seed=1)
    data = truth.copy()
    data[100:110] = np.nan  # every marker at once: nothing to read those frames from
    rng = np.random.default_rng(5)
    scattered = rng.random(data.shape[:2]) < 0.05  # and gaps in every marker, as the benchmark's samples
    scattered[95:115] = False
    data[scattered] = np.nan
    filled = pca_filler.fill_gaps_pca(data)
    assert np.isnan(filled[100:110]).all()
    assert np.isfinite(filled[scattered]).all()
    error = np.linalg.norm(filled[scattered] - truth[scattered], axis=1)
    assert np.sqrt(np.mean(error**2)) < 2e-3 and error.max() < 5e-3


def test_three_donors_cannot_carry_an_offset_out_of_their_plane_five_can():
    """A linear method: three donors give two columns of the rotation linearly, the third is their cross product."""
    truth = rigid_markers(count=6, seed=0)
    data = truth.copy()
    data[150:180, 2] = np.nan
    errors = {}
    for count in (4, 6):  # the missing marker and 3 or 5 donors
        filled = pca_filler.fill_gaps_pca(data[:, :count])
        errors[count] = np.linalg.norm(filled[150:180, 2] - truth[150:180, 2], axis=1).max()
    assert errors[6] < 2e-3 and errors[4] > 5 * errors[6]


def test_markers_must_be_t_by_k_by_3():
    with pytest.raises(ValueError, match=r"shape \(T, K, 3\), got \(10, 3\)"):
        pca_filler.fill_gaps_pca(np.zeros((10, 3)))
