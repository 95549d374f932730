"""The true optimum of the rigid mode's energy, computed independently: a Riemannian cubic by multiple shooting.

Among all C² rotation curves R(t) through rigid keyframes R_0, …, R_{M-1} at times t_0 < … < t_{M-1}, with
free ends, the least angular-acceleration energy ∫ |ω̇|² dt (ω the body angular velocity, R' = R [ω]×;
|ω̇| is the same in the space frame) is reached by a Riemannian cubic: on each keyframe interval the
Euler–Lagrange equation d/dt ω̈ = ω̈ × ω integrates once to

    ω̈ = ω̇ × ω + c,    c constant on the interval,

and the boundary terms of the first variation ask for ω and ω̇ continuous at every interior keyframe and
ω̇ = 0 at both ends (the "natural" ends of a cubic spline). So, with 9 unknowns per interval (ω, ω̇ at its
start and its c), the conditions are: every interval ends on the next keyframe (3 each), ω and ω̇ are
continuous (6 per interior keyframe), ω̇ = 0 at both ends (6): 9 per interval again. This module solves that
square system by Newton's method (SciPy's ``least_squares`` with the Jacobian below), integrating all
intervals at once by the classical Runge–Kutta method with a fixed number of steps (4th order: 2 000 steps
of an interval give about 13 digits of the energy), the Jacobian by central differences of the same batched
integration.

Nothing here shares code with affmotion's rigid mode (a quintic spline through penalties and a polar
projection): it is the reference the rigid-mode test and ``bench_rigid.py`` measure against. For keyframes
about one fixed axis the cubic is the natural cubic spline of the angle, which the tests check against
``scipy.interpolate.CubicSpline``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

__all__ = ["RiemannianCubic", "riemannian_cubic"]

STEPS = 256
"""Runge–Kutta steps per keyframe interval."""


class RiemannianCubic(NamedTuple):
    """The shooting solution: its energy ∫ |ω̇|² dt, the unknowns per interval, and how well it solved."""

    energy: float
    omega: np.ndarray  # (n, 3) body angular velocity at each interval's start
    omega_dot: np.ndarray  # (n, 3)
    c: np.ndarray  # (n, 3)
    residual: float  # max |condition| at the solution
    success: bool


def _hat(w: np.ndarray) -> np.ndarray:
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return out


def _rates(state: tuple, c: np.ndarray) -> tuple:
    rotation, omega, omega_dot, _ = state
    return (
        rotation @ _hat(omega),
        omega_dot,
        np.cross(omega_dot, omega) + c,
        np.sum(omega_dot**2, axis=-1),
    )


def _integrate(rotation: np.ndarray, unknowns: np.ndarray, lengths: np.ndarray, steps: int) -> tuple:
    """End states of a batch of intervals: ``unknowns`` (..., 9) = ω, ω̇, c at the start; ``lengths`` (...,)."""
    omega, omega_dot, c = unknowns[..., :3], unknowns[..., 3:6], unknowns[..., 6:]
    state = (rotation, omega, omega_dot, np.zeros(lengths.shape))
    h = (lengths / steps)[..., None]
    scale = (h[..., None], h, h, h[..., 0])
    for _ in range(steps):
        k1 = _rates(state, c)
        k2 = _rates(tuple(s + 0.5 * f * k for s, f, k in zip(state, scale, k1)), c)
        k3 = _rates(tuple(s + 0.5 * f * k for s, f, k in zip(state, scale, k2)), c)
        k4 = _rates(tuple(s + f * k for s, f, k in zip(state, scale, k3)), c)
        state = tuple(s + f / 6 * (a + 2 * b + 2 * d + e) for s, f, a, b, d, e in zip(state, scale, k1, k2, k3, k4))
    return state


def _ends(end_rotation: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(…, 3): the rotation vector from the target keyframe to where an interval ended."""
    shape = end_rotation.shape[:-2]
    relative = np.swapaxes(target, -1, -2) @ end_rotation
    return Rotation.from_matrix(relative.reshape(-1, 3, 3)).as_rotvec().reshape(shape + (3,))


def _end_conditions(state: tuple, targets: np.ndarray) -> np.ndarray:
    """(…, 9): the rotation miss, ω and ω̇ at the end of each interval."""
    return np.concatenate([_ends(state[0], targets), state[1], state[2]], axis=-1)


def _residual(ends: np.ndarray, unknowns: np.ndarray) -> np.ndarray:
    """The 9n conditions from the intervals' end conditions (n, 9) and unknowns (n, 9)."""
    miss = ends[:, :3]
    jumps = ends[:-1, 3:9] - unknowns[1:, :6]
    return np.concatenate([miss.ravel(), jumps.ravel(), unknowns[0, 3:6], ends[-1, 6:9]])


def _jacobian(ends_jacobian: np.ndarray) -> np.ndarray:
    """The dense Jacobian of :func:`_residual` from d(ends_k)/d(unknowns_k), shape (n, 9, 9)."""
    n = ends_jacobian.shape[0]
    jac = np.zeros((9 * n, 9 * n))
    for k in range(n):  # the rotation misses
        jac[3 * k : 3 * k + 3, 9 * k : 9 * k + 9] = ends_jacobian[k, :3]
    row = 3 * n
    for k in range(n - 1):  # ω, ω̇ continuity: ends of k minus starts of k + 1
        jac[row : row + 6, 9 * k : 9 * k + 9] = ends_jacobian[k, 3:9]
        jac[row : row + 6, 9 * (k + 1) : 9 * (k + 1) + 6] -= np.eye(6)
        row += 6
    jac[row : row + 3, 3:6] = np.eye(3)
    jac[row + 3 : row + 6, 9 * (n - 1) : 9 * n] = ends_jacobian[n - 1, 6:9]
    return jac


def riemannian_cubic(
    rotations: np.ndarray, times: np.ndarray, *, steps: int = STEPS, tol: float = 1e-12
) -> RiemannianCubic:
    """The least ∫ |ω̇|² dt over all rotation curves through the keyframes, free ends (see the module docstring).

    Parameters
    ----------
    rotations : ndarray, shape (M, 3, 3)
        Rotation matrices, M >= 2.
    times : ndarray, shape (M,)
        Increasing keyframe times.
    steps : int
        Runge–Kutta steps per interval.
    tol : float
        ``least_squares`` tolerances (``xtol``, ``ftol``, ``gtol``).

    Returns
    -------
    RiemannianCubic
    """
    rotations, times = np.asarray(rotations, float), np.asarray(times, float)
    lengths = np.diff(times)
    n = lengths.size
    starts, targets = rotations[:-1], rotations[1:]
    # The start: constant speed along the geodesic of each interval (ω̇ = 0, c = 0).
    geodesic = Rotation.from_matrix(np.swapaxes(starts, -1, -2) @ targets).as_rotvec() / lengths[:, None]
    x0 = np.concatenate([geodesic, np.zeros((n, 6))], axis=1).ravel()

    def residual(x):
        u = x.reshape(n, 9)
        return _residual(_end_conditions(_integrate(starts, u, lengths, steps), targets), u)

    def jacobian(x):
        u = x.reshape(n, 9)
        delta = 1e-6 * np.maximum(1.0, np.abs(u))  # (n, 9)
        shifted = np.repeat(u[:, None, :], 18, axis=1)  # (n, 18, 9): +δ and −δ for each unknown
        idx = np.arange(9)
        shifted[:, idx, idx] += delta
        shifted[:, 9 + idx, idx] -= delta
        rot = np.repeat(starts[:, None], 18, axis=1)
        tgt = np.repeat(targets[:, None], 18, axis=1)
        ends = _end_conditions(_integrate(rot, shifted, np.repeat(lengths[:, None], 18, axis=1), steps), tgt)
        derivative = (ends[:, :9] - ends[:, 9:]) / (2 * delta[:, :, None])  # (n, unknown, condition)
        return _jacobian(np.swapaxes(derivative, 1, 2))

    solution = least_squares(residual, x0, jac=jacobian, method="lm", xtol=tol, ftol=tol, gtol=tol)
    u = solution.x.reshape(n, 9)
    state = _integrate(starts, u, lengths, steps)
    return RiemannianCubic(
        energy=float(np.sum(state[3])),
        omega=u[:, :3],
        omega_dot=u[:, 3:6],
        c=u[:, 6:],
        residual=float(np.max(np.abs(residual(solution.x)))),
        success=bool(solution.success),
    )
