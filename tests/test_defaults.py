"""What the default call does (issue: defaults that never lose to a baseline).

``minimize_distortion(keys)`` refines by the certificate to within
``DEFAULT_TARGET_RATIO`` of the lower bound (knot budget 6 per interval, no
degree elevation); an explicit ``knots_per_interval`` fixes the knots. On
random keyframes with large rotations, stretch and shear (2D and 3D), the
default motion's R* is below that of every baseline: Shoemake–Duff's polar
interpolation, the matrix logarithm and componentwise splines, each measured
independently of our objective (:func:`affmotion.analysis.measures.rigidity`).
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from affmotion import InputError, Keyframes, examples, minimize_distortion
from affmotion.analysis import baselines
from affmotion.analysis.measures import rigidity
from affmotion.cli.options import add_method_options
from affmotion.io import Scene
from affmotion.solve.pipeline import DEFAULT_TARGET_RATIO
from affmotion.tasks import OptimizeOptions
from benchmark_modules import load

large_rotations = load("bench").large_rotations  # the benchmark's keyframes (its table 7)


def _baseline(method, keys: Keyframes) -> float:
    try:
        return rigidity(method(keys), order=2)
    except InputError:  # matrix_log of a keyframe without a real logarithm (a half turn): no motion to beat
        return np.inf


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", range(8))
def test_the_default_beats_every_baseline(seed, dim):
    keys = large_rotations(seed, dim)
    result = minimize_distortion(keys)
    assert result.converged and result.target_reached and result.ratio <= DEFAULT_TARGET_RATIO
    assert all("(certificate)" in s.action for s in result.stages[2:]) and result.motion.degree == 3
    measured = rigidity(result.motion, order=2)
    assert measured == pytest.approx(result.value, rel=1e-9)  # the reported value is the motion's
    for method in (baselines.polar, baselines.matrix_log, baselines.componentwise):
        assert measured < _baseline(method, keys), method.__name__
    assert np.abs(result.motion(result.times) - keys.matrices).max() <= 1e-12


def test_one_knot_per_interval_loses_where_the_default_does_not():
    # Why the default changed: on these keyframes the fixed one-knot rounds are 19 % above polar.
    keys = large_rotations(5, 2)
    fixed = minimize_distortion(keys, knots_per_interval=1)
    polar = rigidity(baselines.polar(keys), order=2)
    assert fixed.value > 1.15 * polar and fixed.target_reached is None
    assert minimize_distortion(keys).value < polar


def test_an_explicit_knot_count_fixes_the_knots():
    keys = large_rotations(0, 3)
    for kpi in (1, 2):
        result = minimize_distortion(keys, knots_per_interval=kpi)
        assert [s.action for s in result.stages[1:]] == [f"insert {len(keys) - 1} knots"] * kpi
        assert result.target_reached is None
    both = minimize_distortion(keys, knots_per_interval=2, target_ratio=1.001)
    assert (both.target_reached and both.ratio <= 1.001) or both.target_reached is False
    none = minimize_distortion(keys, target_ratio=None)
    assert none.target_reached is None and len(none.stages) == 2


def test_no_certificate_no_target():
    # Two keyframes (no knots go in) and rigid keyframes (bound 0: no ratio on any knots) get the plain rounds.
    fig7 = examples.get("fig7")  # rigid keyframes
    plain = minimize_distortion(fig7.keyframes, knots_per_interval=1)
    auto = minimize_distortion(fig7.keyframes)
    assert auto.lower_bound == 0 and auto.target_reached is None
    assert [s.action for s in auto.stages] == [s.action for s in plain.stages]
    fig1 = examples.get("fig1")
    two = minimize_distortion(fig1.keyframes, fig1.objective)
    assert two.target_reached is None and two.motion.degree == 3
    # an explicit target still raises the degree where it is missed, as before
    assert minimize_distortion(fig1.keyframes, fig1.objective, target_ratio=1.01).motion.degree == 5


def test_the_paper_examples_reach_the_default_target():
    for name in ("fig3", "fig4", "fig6"):
        ex = examples.get(name)
        options = {k: v for k, v in ex.options.items() if k != "knots_per_interval"}
        result = minimize_distortion(ex.keyframes, ex.objective, **options)
        fixed = minimize_distortion(ex.keyframes, ex.objective, **ex.options)
        assert result.converged and result.target_reached and result.value < fixed.value, name


def test_the_command_line_and_the_options_share_the_default():
    parser = argparse.ArgumentParser()
    add_method_options(parser)
    assert OptimizeOptions.from_namespace(parser.parse_args([])).target_ratio == "auto"
    assert OptimizeOptions.from_namespace(parser.parse_args(["--target-ratio", "none"])).target_ratio is None
    assert OptimizeOptions.from_namespace(parser.parse_args(["--target-ratio", "1.05"])).target_ratio == 1.05
    given = OptimizeOptions.from_namespace(parser.parse_args(["--knots-per-interval", "2"]))
    assert given.knots_per_interval == 2 and given.target_ratio == "auto"
    keys = large_rotations(1, 2)
    keywords = given.solver_keywords(Scene(keys))
    assert minimize_distortion(keys, **keywords).target_reached is None  # the knots are fixed
    with pytest.raises(SystemExit):
        parser.parse_args(["--target-ratio", "soon"])
    with pytest.raises(InputError, match="--target-ratio"):
        OptimizeOptions(target_ratio="soon")
