"""EditSession: moves re-optimised warm, structural edits, undo/redo, refusals; the fast paths it uses."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from affmotion import (
    EditSession,
    Energy,
    InputError,
    Keyframes,
    ReducedProblem,
    Rigidity,
    examples,
    interpolate,
    minimize_distortion,
    optimize,
)
from affmotion._kernel import compiled as _kernels
from affmotion.solve.edit_session import _predictor
from editor_helpers import long_keyframes


def rot2(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


@pytest.fixture(scope="module")
def fig3():
    ex = examples.get("fig3")
    return ex.keyframes.with_times("uniform")


@pytest.fixture(scope="module")
def fig4():
    ex = examples.get("fig4")
    return ex.keyframes.with_times("uniform")


def meets(motion, keys, atol=1e-12):
    return float(np.abs(motion(keys.times) - keys.matrices).max()) <= atol


def state(session):
    return (session.keyframes, session.motion.coefficients.copy(), session.value)


def test_start_is_the_pipeline_result(fig3):
    session = EditSession(fig3, Rigidity(), knots_per_interval=3)
    result = minimize_distortion(fig3, Rigidity(), knots_per_interval=3)
    np.testing.assert_array_equal(session.motion.knots, result.motion.knots)
    assert session.value == pytest.approx(result.value, rel=1e-9)
    assert session.lower_bound == pytest.approx(result.lower_bound, rel=1e-12)
    assert session.ratio == pytest.approx(result.value / result.lower_bound, rel=1e-9)
    assert session.converged and not session.can_undo and not session.can_redo


@pytest.mark.parametrize("name", ["fig3", "fig4"])
def test_move_reaches_the_optimum_a_cold_pipeline_finds(name):
    ex = examples.get(name)
    keys = ex.keyframes.with_times("uniform")
    session = EditSession(keys, ex.objective, knots_per_interval=3)
    d = keys.dim
    rng = np.random.default_rng(1)
    for step in range(5):
        i = step % len(keys)
        turn = rot2(0.03) if d == 2 else Rotation.from_rotvec(rng.normal(0, 0.03, 3)).as_matrix()
        linear = turn @ session.keyframes.linear[i] @ np.diag(1 + 0.02 * rng.standard_normal(d))
        motion = session.move(i, linear=linear, translation=session.keyframes.translation[i] + 0.1)
        assert motion is session.motion
        assert session.converged, session.message
        assert meets(motion, session.keyframes)
        np.testing.assert_array_equal(session.keyframes.linear[i], linear)
    # An independent computation: the whole pipeline from scratch on the final keyframes (same knots).
    cold = minimize_distortion(session.keyframes, ex.objective, knots_per_interval=3)
    np.testing.assert_array_equal(cold.motion.knots, session.motion.knots)
    assert session.value == pytest.approx(cold.value, rel=1e-8)
    assert session.lower_bound == pytest.approx(ex.objective.lower_bound(session.keyframes), rel=1e-12)
    # The reduced gradient nearly vanishes at the session's motion (against its size at the interpolant; R*
    # has nearly flat directions, A -> Q(t) A for rotations Q, where the value converges before the gradient).
    problem = ReducedProblem(session.motion, session.keyframes, ex.objective)
    interior = session.motion.knots[4:-4]
    start = interpolate(session.keyframes).insert_knots(interior[~np.isin(interior, session.keyframes.times)])
    initial = ReducedProblem(start, session.keyframes, ex.objective)
    assert np.linalg.norm(problem.gradient(problem.x0)) <= 1e-5 * np.linalg.norm(initial.gradient(initial.x0))


def test_move_forms_matrix_linear_translation(fig3):
    session = EditSession(fig3, knots_per_interval=1)
    before = session.keyframes
    session.move(2, translation=[1.0, 2.0])
    np.testing.assert_array_equal(session.keyframes.translation[2], [1.0, 2.0])
    np.testing.assert_array_equal(session.keyframes.linear[2], before.linear[2])
    # R* ignores the translation, and the predictor moves the translation rows along:
    # the value stays, the motion still meets the moved keyframe.
    assert session.value == pytest.approx(EditSession(before, knots_per_interval=1).value, rel=1e-9)
    matrix = np.eye(3)
    matrix[:2, :2] = rot2(2.0) @ np.diag([0.8, 1.1])
    matrix[:2, 2] = [4.0, -2.0]
    session.move(-2, matrix)
    np.testing.assert_allclose(session.motion(before.times[2]), matrix, atol=1e-12)
    session.move(0, linear=np.diag([1.2, 0.9]))
    np.testing.assert_array_equal(session.keyframes.translation[0], before.translation[0])
    assert meets(session.motion, session.keyframes)
    # Other keyframes are untouched.
    np.testing.assert_array_equal(session.keyframes.matrices[1], before.matrices[1])


def test_undo_redo_restore_states_exactly(fig3):
    session = EditSession(fig3, knots_per_interval=2)
    states = [state(session)]
    session.move(1, linear=rot2(0.9) @ np.diag([1.3, 0.8]))
    states.append(state(session))
    session.move(2, linear=rot2(1.8))
    states.append(state(session))
    session.remove(1)
    states.append(state(session))
    for expected in reversed(states[:-1]):
        session.undo()
        keys, coefficients, value = expected
        assert session.keyframes == keys
        np.testing.assert_array_equal(session.motion.coefficients, coefficients)
        assert session.value == value
    assert not session.can_undo
    with pytest.raises(InputError, match="Nothing to undo"):
        session.undo()
    for expected in states[1:]:
        session.redo()
        assert session.keyframes == expected[0]
        np.testing.assert_array_equal(session.motion.coefficients, expected[1])
    with pytest.raises(InputError, match="Nothing to redo"):
        session.redo()
    # A new edit after an undo drops the redo history; the session still moves from the restored layout.
    session.undo()
    session.undo()
    assert session.can_redo
    session.move(1, translation=[0.5, 0.5])
    assert not session.can_redo and session.converged
    assert len(session.keyframes) == 4 and meets(session.motion, session.keyframes)


def test_a_drag_is_one_undo_step(fig3):
    session = EditSession(fig3, knots_per_interval=1)
    start = session.keyframes
    for angle in np.linspace(0.8, 1.0, 6):
        session.move(1, linear=rot2(angle), merge=True)
    session.move(2, linear=rot2(2.0), merge=True)  # another keyframe: a new step
    session.undo()
    np.testing.assert_array_equal(session.keyframes.linear[1], rot2(1.0))
    session.undo()
    assert session.keyframes == start
    assert not session.can_undo


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"linear": [[np.nan, 0.0], [0.0, 1.0]]}, "real|finite|NaN"),
        ({"linear": [[1.0, 2.0], [0.5, 1.0]]}, "singular"),
        ({"linear": np.zeros((2, 2))}, "singular"),
        ({"translation": [1.0, np.inf]}, "finite|inf"),
        ({"linear": np.eye(3)}, "shape"),
        ({"matrix": np.eye(3) * 2}, "not affine"),
        ({"matrix": np.eye(3), "linear": np.eye(2)}, "not both"),
        ({}, "Expected `matrix`"),
    ],
)
def test_bad_moves_are_refused_and_the_session_stays(fig3, kwargs, match):
    session = EditSession(fig3, knots_per_interval=1)
    before = state(session)
    with pytest.raises(InputError, match=match):
        session.move(1, **kwargs)
    assert session.keyframes == before[0]
    np.testing.assert_array_equal(session.motion.coefficients, before[1])
    assert not session.can_undo
    session.move(1, linear=rot2(0.9))  # still usable
    assert session.converged


def test_bad_indices_and_structure_are_refused(fig3):
    session = EditSession(fig3, knots_per_interval=1)
    for index in (4, -5, 1.0, True, "1"):
        with pytest.raises(InputError, match="index"):
            session.move(index, linear=np.eye(2))
    with pytest.raises(InputError, match="strictly inside"):
        session.insert(0.0, np.eye(3))
    with pytest.raises(InputError, match="strictly inside"):
        session.insert(1.0, np.eye(3))
    with pytest.raises(InputError, match="singular"):
        session.insert(0.5, np.diag([1.0, 0.0, 1.0]))
    with pytest.raises(InputError, match="increasing"):
        session.retime([0.0, 2.0, 1.0, 3.0])
    with pytest.raises(InputError, match="shape"):
        session.retime([0.0, 1.0])
    two = EditSession(fig3[:2], knots_per_interval=1)
    with pytest.raises(InputError, match="at least 2"):
        two.remove(0)
    with pytest.raises(InputError, match="singular"):
        EditSession(Keyframes(linear=[np.eye(2), np.zeros((2, 2))]))


def test_insert_remove_retime_match_the_pipeline(fig3):
    session = EditSession(fig3, knots_per_interval=2)
    matrix = session.motion(1.5)
    session.insert(1.5, matrix)
    assert len(session.keyframes) == 5
    np.testing.assert_array_equal(session.keyframes.times, [0.0, 1.0, 1.5, 2.0, 3.0])
    expected = minimize_distortion(session.keyframes, Rigidity(), knots_per_interval=2)
    assert session.value == pytest.approx(expected.value, rel=1e-9)
    assert meets(session.motion, session.keyframes)
    session.remove(0)
    np.testing.assert_array_equal(session.keyframes.times, [1.0, 1.5, 2.0, 3.0])
    assert session.motion.domain == (1.0, 3.0)
    session.retime([0.0, 0.4, 1.5, 2.0])
    assert meets(session.motion, session.keyframes)
    expected = minimize_distortion(session.keyframes, Rigidity(), knots_per_interval=2)
    assert session.value == pytest.approx(expected.value, rel=1e-9)
    session.move(1, linear=rot2(1.0))
    assert session.converged and meets(session.motion, session.keyframes)


def test_reconfigure_objective_and_knots(fig3):
    session = EditSession(fig3, knots_per_interval=1)
    session.reconfigure(objective=Rigidity(order=1), knots_per_interval=2)
    assert session.knots_per_interval == 2 and session.objective.order == 1
    expected = minimize_distortion(fig3, Rigidity(order=1), knots_per_interval=2)
    assert session.value == pytest.approx(expected.value, rel=1e-9)
    energy = Rigidity() + 0.1 * Energy([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    session.reconfigure(objective=energy)
    session.move(1, translation=[3.5, 1.5])  # the energy sees the translation
    assert session.converged and meets(session.motion, session.keyframes)
    cold = optimize(
        minimize_distortion(session.keyframes, energy, knots_per_interval=2).motion, session.keyframes, energy
    )
    assert session.value == pytest.approx(cold.value, rel=1e-7)
    session.undo()
    session.undo()
    assert session.objective.order == 1


def test_two_keyframes_bezier(fig3):
    session = EditSession(fig3[:2], degree=3)
    assert session.degree == 3 and session.motion.coefficients.shape[0] == 4
    session.move(1, linear=rot2(1.2) @ np.diag([1.5, 0.7]))
    assert session.converged and meets(session.motion, session.keyframes)
    cold = minimize_distortion(session.keyframes, Rigidity(), degree=3)
    assert session.value == pytest.approx(cold.value, rel=1e-8)


def test_predictor_is_the_refined_interpolant_of_the_keyframes(fig4):
    session = EditSession(fig4, knots_per_interval=3)
    motion = session.motion
    S = _predictor(session.keyframes, motion)
    interior = motion.knots[4:-4]
    refined = interpolate(fig4).insert_knots(interior[~np.isin(interior, fig4.times)])
    np.testing.assert_allclose(np.einsum("nm,mrc->nrc", S, fig4.coefficients), refined.coefficients, atol=1e-12, rtol=0)
    # For two keyframes: the linear Bézier motion elevated.
    two = fig4[:2]
    bezier = minimize_distortion(two, degree=5).motion
    S2 = _predictor(two, bezier)
    t = np.linspace(0, 1, 7)
    c = np.einsum("nm,mrc->nrc", S2, two.coefficients)
    expected = (1 - t)[:, None, None] * two.coefficients[0] + t[:, None, None] * two.coefficients[1]
    np.testing.assert_allclose(bezier.with_coefficients(c).rows(t), expected, atol=1e-12)


def test_retargeted_problem_equals_a_fresh_one(fig4):
    start = interpolate(fig4).insert_knots([0.5, 1.5, 2.5])
    problem = ReducedProblem(start, fig4, Rigidity())
    problem.banded_hessian(problem.x0)  # the reduction map is worked out: the copy shares it
    linear = fig4.linear.copy()
    linear[2] = linear[2] @ np.diag([1.1, 0.9, 1.0])
    moved = Keyframes(linear=linear, translation=fig4.translation, times=fig4.times)
    fast = problem.retargeted(moved, start)
    fresh = ReducedProblem(start, moved, Rigidity())
    np.testing.assert_allclose(fast.x0, fresh.x0, atol=1e-14)
    np.testing.assert_allclose(fast.gradient(fast.x0), fresh.gradient(fresh.x0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast.banded_hessian(fast.x0), fresh.banded_hessian(fresh.x0), rtol=1e-12, atol=1e-12)
    assert meets(fast.motion_at(fast.x0 + 0.01), moved, atol=1e-13)
    # The original is untouched.
    assert meets(problem.motion_at(problem.x0), fig4, atol=1e-13)


def test_forced_kernels_agree_with_numpy(fig4):
    motion = interpolate(fig4).insert_knots([0.5, 1.5, 2.5])
    motion = motion.with_coefficients(
        motion.coefficients + 0.01 * np.random.default_rng(0).standard_normal(motion.coefficients.shape)
    )
    objective = Rigidity(order=2)
    value, gradient, hessian = objective.value(motion), objective.gradient(motion), objective.hessian(motion)
    assert not _kernels.available(motion)
    with _kernels.forced() as there:
        assert there == _kernels.available(motion)
        forced = objective.value(motion), objective.gradient(motion), objective.hessian(motion)
    assert not _kernels.available(motion)
    assert forced[0] == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(forced[1], gradient, rtol=1e-11, atol=1e-11 * np.abs(gradient).max())
    np.testing.assert_allclose(forced[2].toarray(), hessian.toarray(), rtol=1e-11, atol=1e-11 * abs(hessian).max())


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    index=st.integers(0, 3),
    angle=st.floats(-0.3, 0.3),
    stretch=st.tuples(st.floats(0.7, 1.4), st.floats(0.7, 1.4)),
    shift=st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
)
def test_random_moves_keep_keyframes_and_converge(fig3, index, angle, stretch, shift):
    session = _shared_session(fig3)
    keys = session.keyframes
    linear = rot2(angle) @ keys.linear[index] @ np.diag(stretch)
    session.move(index, linear=linear, translation=keys.translation[index] + np.array(shift))
    assert session.converged, session.message
    assert meets(session.motion, session.keyframes)
    assert session.ratio >= 1.0 - 1e-9
    session.undo()
    assert session.keyframes == keys


_SESSIONS = {}


def _shared_session(keys):
    if "fig3" not in _SESSIONS:
        _SESSIONS["fig3"] = EditSession(keys, knots_per_interval=2)
    return _SESSIONS["fig3"]


def test_readme_editing_example_runs(capsys):
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"```py\n(.*?)```", readme, re.S) if "EditSession" in b]
    assert blocks, "the README shows EditSession"
    exec(compile(blocks[0], "README EditSession block", "exec"), {})
    printed = capsys.readouterr().out
    assert "converged True" in printed


def test_merge_never_continues_across_an_undo_or_another_edit(fig3):
    session = EditSession(fig3, knots_per_interval=1)
    start = session.keyframes
    session.move(1, linear=rot2(0.9))
    first = session.keyframes
    session.move(1, linear=rot2(1.0), merge=True)  # the same drag
    session.undo()
    assert session.keyframes == start
    session.redo()
    session.move(1, linear=rot2(1.1), merge=True)  # after a redo: a new step
    session.undo()
    np.testing.assert_array_equal(session.keyframes.linear[1], rot2(1.0))
    session.undo()
    assert session.keyframes == start and first != start


@pytest.fixture(scope="module")
def long_session_pair():
    """Two sessions on the same 120 keyframes (one knot per interval): one for window moves, one for full ones."""
    keys = long_keyframes(120, 2)
    return keys, EditSession(keys, knots_per_interval=1), EditSession(keys, knots_per_interval=1)


def test_window_move_changes_the_motion_near_the_move_only_and_settles_to_the_whole_optimum(long_session_pair):
    keys, windowed, full = long_session_pair
    before = windowed.motion.coefficients
    i, matrix = 60, keys.matrices[60] @ np.diag([1.0, 1.0, 1.0])
    matrix[:2, :2] = rot2(0.2) @ keys.linear[60] @ np.diag([1.1, 0.95])
    matrix[:2, 2] += [0.3, -0.2]
    motion = windowed.move(i, matrix, settle=False)
    assert not windowed.settled
    np.testing.assert_allclose(motion(keys.times[[i]])[0], matrix, atol=1e-12)
    np.testing.assert_allclose(motion(keys.times), windowed.keyframes.matrices, atol=1e-12)
    changed = np.flatnonzero(np.any(motion.coefficients != before, axis=(1, 2)))
    # Only control points between the window's first and last keyframes (8 intervals each side) changed.
    assert (
        changed.size > 0
        and keys.times[44] <= motion.knots[changed[0]]
        and motion.knots[changed[-1] + 4] <= keys.times[76]
    )
    # Its value is the objective's, summed incrementally from the window's change.
    assert windowed.value == pytest.approx(windowed.objective.value(motion), rel=1e-11)
    # Near the optimum already: the whole problem does not get much lower.
    reference = full.move(i, matrix)
    assert full.settled and full.converged
    assert windowed.value >= full.value * (1 - 1e-12)
    assert windowed.value <= full.value * (1 + 1e-5)
    assert windowed.settle()
    assert windowed.settled and windowed.converged and not windowed.settle()  # nothing left to do
    # At rest: the whole problem's optimum, to the tolerance of a full move.
    assert windowed.value == pytest.approx(full.value, rel=1e-9)
    np.testing.assert_allclose(windowed.motion.coefficients, reference.coefficients, atol=1e-4)
    np.testing.assert_allclose(windowed.motion(keys.times), full.keyframes.matrices, atol=1e-12)
    assert windowed.lower_bound == full.lower_bound


def test_settle_is_cancelled_and_a_cancelled_or_superseded_settle_changes_nothing(long_session_pair):
    _, windowed, _ = long_session_pair
    windowed.move(10, translation=windowed.keyframes.translation[10] + [0.2, 0.1], settle=False)
    state = windowed.motion
    assert not windowed.settle(cancel=lambda: True)
    assert windowed.motion is state and not windowed.settled
    # A lower bound asked for while unsettled is the keyframes' own.
    assert windowed.lower_bound == windowed.objective.lower_bound(windowed.keyframes)
    windowed.undo()
    assert windowed.settled  # the state before was settled
    windowed.redo()
    assert windowed.settle() and windowed.converged


def test_move_several_moves_them_together_and_undoes_in_one_step(fig3):
    session = EditSession(fig3, knots_per_interval=2)
    keys = session.keyframes
    shifted = {i: keys.matrices[i] + np.pad([[0, 0, 0.5], [0, 0, -0.25]], ((0, 1), (0, 0))) for i in (1, 2)}
    motion = session.move_several(shifted)
    np.testing.assert_allclose(motion(keys.times[[1, 2]]), [shifted[1], shifted[2]], atol=1e-12)
    assert session.converged
    reference = EditSession(fig3, knots_per_interval=2)
    reference.move(1, shifted[1])
    reference.move(2, shifted[2])
    assert session.value == pytest.approx(reference.value, rel=1e-9)
    session.undo()
    np.testing.assert_array_equal(session.keyframes.matrices, keys.matrices)
    with pytest.raises(InputError, match="mapping"):
        session.move_several({})
    with pytest.raises(InputError, match="singular"):
        session.move_several({1: np.diag([0.0, 1.0, 1.0])})
