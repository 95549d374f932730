"""The choice of a fit's knots and weights: GCV or the discrepancy principle, and the energy stage F + μ E.

See :mod:`affmotion.fitting` ("The weights μ and λ", "The knots").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .._validation import check_array
from ..errors import InputError
from ..model.motion import AffineSplineMotion
from ..objectives.assembly import Assembly
from ..objectives.base import Objective
from .body import _reach
from .data_term import _DataTerm, _Quadratic
from .solver import _influence, _newton, _Solution


def _uniform_knots(times: np.ndarray, seen_frames: np.ndarray, spans: int, degree: int) -> np.ndarray:
    """Uniform knots (``spans`` spans), without interior knots inside stretches with no data longer than a span."""
    lo, hi = float(times[0]), float(times[-1])
    interior = np.linspace(lo, hi, spans + 1)[1:-1]
    observed = times[seen_frames]
    if observed.size >= 2:
        gaps = np.flatnonzero(np.diff(observed) > (hi - lo) / spans)
        for g in gaps:
            interior = interior[(interior <= observed[g]) | (interior >= observed[g + 1])]
        # Stretches with no data at the ends of the domain.
        interior = interior[(interior >= observed[0]) & (interior <= observed[-1])]
    return np.concatenate([np.full(degree + 1, lo), interior, np.full(degree + 1, hi)])


def _gcv_score(count: int, rss: float, dof: float) -> float:
    return count * rss / max(count - dof, 1e-12) ** 2


def _scale(data: _DataTerm, objective: Objective, coefficients: np.ndarray) -> float:
    """tr H_F / tr H_Ω (Gauss–Newton) at the coefficients: the natural unit of Ω's weight.

    The traces weigh the translations' entries by r² (r = :func:`~affmotion.fitting.body._reach`, a length of
    the body's): they are then those of the Hessians in coefficients of one unit, so the unit scales as F
    does with the data's length unit (a plain trace mixed entries of length² and of 1).
    """
    motion = AffineSplineMotion.construct_fast(data.knots, coefficients, data.degree)
    acc = Assembly(motion, gradient=False, hessian=True, gauss_newton=True)
    objective.assemble(acc, 1.0)
    d = data.d
    metric = np.tile(np.r_[np.ones(d), _reach(data.body[: data.real]) ** 2], d)  # C order: entry (r, c) of [A | v]
    scale_f = float(np.sum(np.diagonal(data.blocks[:, 0], axis1=1, axis2=2) * metric))
    scale_o = float(np.sum(np.diagonal(acc.blocks[:, 0], axis1=1, axis2=2) * metric))
    return scale_f / scale_o if scale_o > 0 else 1.0


@dataclass
class _Choice:
    """A weight chosen for a penalty: its value, the solution there, tr S and the GCV score."""

    weight: float
    solution: _Solution
    dof: float
    gcv: float
    problem: tuple[_DataTerm, Objective | None] | None = None  # the final data term (with its prior) and penalty


def _choose_weight(data, solve_at, mode: str, sigma: float, grid: np.ndarray) -> _Choice:
    """The weight 10^s (in the penalty's unit) by GCV (grid, then bounded Brent) or the discrepancy principle."""
    cache: dict[float, _Choice] = {}

    def at(s: float) -> _Choice:
        s = float(s)
        if s not in cache:
            solution, dof = solve_at(s)
            cache[s] = _Choice(s, solution, dof, _gcv_score(data.count, solution.data, dof))
        return cache[s]

    if mode == "gcv":
        # A grid of log weights, then halving the step around the best point (_REFINE times, two solves each).
        scores = [at(s).gcv for s in grid]
        best = float(grid[int(np.argmin(scores))])
        step = float(abs(grid[1] - grid[0])) / 2.0
        for _ in range(_REFINE):
            for s in (best - step, best + step):
                if grid.min() <= s <= grid.max():
                    at(s)
            best = min(cache.values(), key=lambda c: c.gcv).weight
            step /= 2.0
        return cache[best]

    # The discrepancy principle: F = σ² (N − tr S), F growing with the weight.
    def gap(s: float) -> float:
        choice = at(s)
        return np.log(max(choice.solution.data, 1e-300)) - np.log(sigma**2 * max(data.count - choice.dof, 1e-12))

    lo, hi = float(grid.min()), float(grid.max())
    if gap(hi) <= 0:
        return at(hi)
    if gap(lo) >= 0:
        return at(lo)
    return at(brentq(gap, lo, hi, xtol=0.02))


_REFINE = 2


_ENERGY_GRID = np.arange(-8.0, 2.01, 2.0)


_RIGIDITY_GRID = np.arange(-6.0, 4.01, 2.0)


def _energy_stage(data: _DataTerm, energy: Objective, weight: float | None) -> tuple[float, _Choice]:
    """μ and the minimiser of the convex quadratic F + μ E (μ by GCV unless given)."""
    n, d = data.n, data.d
    zero = np.zeros((n, d, d + 1))
    unit = _scale(data, energy, zero)

    def solve_at(s: float):
        penalty = unit * 10.0**s * energy
        solution = _newton(data, penalty, zero, quadratic=True)
        return solution, _influence(data, penalty, solution, quadratic=True)

    if weight is not None:
        # μ = 0: plain least squares (the diagonal shifted only where the data leave it singular).
        penalty = weight * energy if weight > 0 else None
        solution = _newton(data, penalty, zero, quadratic=True)
        dof = _influence(data, penalty, solution, quadratic=True)
        return weight, _Choice(0.0, solution, dof, _gcv_score(data.count, solution.data, dof))
    choice = _choose_weight(data, solve_at, "gcv", 0.0, _ENERGY_GRID)
    return unit * 10.0**choice.weight, choice


def _choose_knots(times, seen_frames, degree, make_data, energy, weight):
    """Uniform knots, 4 … 16 samples a span, whose energy stage has the least GCV score (the coarsest within 1 %)."""
    T = times.size
    found = []
    for per_span in (16, 11, 8, 6, 4):
        spans = max(1, round((T - 1) / per_span))
        knots = _uniform_knots(times, seen_frames, spans, degree)
        data = make_data(knots)
        if data.n * data.d * (data.d + 1) >= data.count:
            continue
        quadratic = _Quadratic.of(energy, knots, degree, (data.n, data.d, data.d + 1))
        mu, choice = _energy_stage(data, quadratic, weight)
        found.append((choice.gcv, knots, data, mu, choice, quadratic))
        if len(found) >= 2 and found[-1][0] > found[-2][0]:
            break  # past the minimum
    if not found:
        knots = _uniform_knots(times, seen_frames, 1, degree)
        data = make_data(knots)
        quadratic = _Quadratic.of(energy, knots, degree, (data.n, data.d, data.d + 1))
        return (knots, data, *_energy_stage(data, quadratic, weight), quadratic)
    best = min(g for g, *_ in found)
    _, knots, data, mu, choice, quadratic = next(f for f in found if f[0] <= 1.01 * best)
    return knots, data, mu, choice, quadratic


def _check_smoothing(smoothing) -> tuple[str, float]:
    if isinstance(smoothing, str):
        if smoothing != "gcv":
            raise InputError(f'Expected `smoothing` "gcv", a non-negative number or {{"noise": σ}}, got {smoothing!r}.')
        return "gcv", 0.0
    if isinstance(smoothing, dict):
        if set(smoothing) != {"noise"}:
            raise InputError(f'Expected `smoothing` as {{"noise": σ}}, got the keys {sorted(smoothing)}.')
        sigma = smoothing["noise"]
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not (np.isfinite(sigma) and sigma > 0):
            raise InputError(f'Expected a positive, finite noise level in `smoothing={{"noise": σ}}`, got {sigma!r}.')
        return "noise", float(sigma)
    if isinstance(smoothing, bool) or not isinstance(smoothing, (int, float, np.floating, np.integer)):
        raise InputError(f'Expected `smoothing` "gcv", a non-negative number or {{"noise": σ}}, got {smoothing!r}.')
    if not (np.isfinite(smoothing) and smoothing >= 0):
        raise InputError(f"Expected a finite, non-negative `smoothing` (λ), got {smoothing!r}.")
    return "value", float(smoothing)


def _knot_vector(knots, t: np.ndarray, seen_frames: np.ndarray, degree: int) -> np.ndarray:
    lo, hi = float(t[0]), float(t[-1])
    if isinstance(knots, (int, np.integer)) and not isinstance(knots, bool):
        if knots < 1:
            raise InputError(f"Expected a positive number of knot spans in `knots`, got {knots!r}.")
        return _uniform_knots(t, seen_frames, int(knots), degree)
    interior = check_array(knots, "knots", ndim=1)
    if interior.size and (np.any(np.diff(interior) < 0) or interior[0] <= lo or interior[-1] >= hi):
        raise InputError(f"Expected non-decreasing interior `knots` strictly inside ({lo:g}, {hi:g}).")
    values, counts = np.unique(interior, return_counts=True)
    if counts.size and counts.max() > degree - 1:
        raise InputError(
            f"Expected interior `knots` of multiplicity <= {degree - 1} (a C1 motion), but {values[counts.argmax()]:g} "
            f"appears {counts.max()} times."
        )
    return np.concatenate([np.full(degree + 1, lo), interior, np.full(degree + 1, hi)])
