"""The rigid mode at the true optimum (issue: an honest solver, item 3).

The least ∫ |ω̇|² dt over all rotation curves through rigid keyframes (free ends) is reached by a
Riemannian cubic, computed here independently of affmotion by multiple shooting
(``benchmarks/riemannian_cubic.py``: ω̈ = ω̇ × ω + c per interval, C² at the keyframes, ω̇ = 0 at the
ends). The shooting is checked against a closed form first: about one fixed axis the cubic is the natural
cubic spline of the angle.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from affmotion import minimize_distortion
from affmotion.analysis.baselines import rotation_spline
from affmotion.analysis.measures import angular_acceleration_energy
from benchmark_modules import load

riemannian_cubic = load("riemannian_cubic").riemannian_cubic
rigid_keyframes = load("bench_rigid").rigid_keyframes


def test_the_shooting_meets_the_closed_form_about_one_axis():
    t = np.array([0.0, 0.7, 1.5, 2.0, 3.1])
    angle = np.array([0.0, 0.8, 0.3, 1.5, 2.4])
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    solution = riemannian_cubic(Rotation.from_rotvec(angle[:, None] * axis).as_matrix(), t, steps=128)
    spline = CubicSpline(t, angle, bc_type="natural")
    exact = sum(quad(lambda x: spline(x, 2) ** 2, a, b)[0] for a, b in zip(t[:-1], t[1:]))
    assert solution.success and solution.residual < 1e-12
    assert solution.energy == pytest.approx(exact, rel=1e-9)
    # the conditions of the cubic: ω̇ = 0 at the start, ω along the axis with the spline's rate
    assert np.abs(solution.omega_dot[0]).max() < 1e-9
    assert np.allclose(solution.omega, spline(t[:-1], 1)[:, None] * axis, atol=1e-8)


@pytest.mark.parametrize(
    ("seed", "count", "step", "spacing"),
    [(0, 6, 1.05, "random"), (1, 6, 0.7, "uniform"), (2, 6, 1.05, "uniform"), (0, 10, 0.35, "random")],
)
def test_the_rigid_mode_is_within_0_2_percent_of_the_optimum(seed, count, step, spacing):
    keys = rigid_keyframes(seed, count, step, spacing)
    optimum = riemannian_cubic(keys.linear, keys.times, steps=128)
    assert optimum.success and optimum.residual < 1e-10
    ours = angular_acceleration_energy(minimize_distortion(keys, rigid=True).rigid_motion)
    theirs = angular_acceleration_energy(rotation_spline(keys))
    # nothing goes below the optimum (a check of the shooting as much as of us) ...
    assert ours >= optimum.energy * (1 - 1e-8) and theirs >= optimum.energy * (1 - 1e-8)
    # ... and we are within 0.2 % of it, never above SciPy's RotationSpline
    assert ours <= 1.002 * optimum.energy
    assert ours <= theirs
