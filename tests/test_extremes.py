"""Extreme numbers (issue 22, item 5): normalised or refused with a clear error, never NaN called converged.

Keyframes scaled by 1e-290 … 1e250 pose the problem of ordinary ones (the
units are found without squaring the entries); beyond 1e300, or with a linear
part below 1e-300, they are refused. A singular keyframe is refused by every
command and every function that computes a motion through keyframes, naming
the file and the keyframe. No stage ends above its start.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from affmotion import FileFormatError, InputError, Keyframes, examples, minimize_distortion, optimize
from affmotion.cli import main
from affmotion.io import Scene, load_scene, save_keyframes

FIG3 = examples.get("fig3")
BASE = minimize_distortion(FIG3.keyframes, FIG3.objective, **FIG3.options)


def scaled(keys: Keyframes, s: float, linear: bool = True, translation: bool = True) -> Keyframes:
    keys = keys.resolved()
    return Keyframes(
        linear=keys.linear * (s if linear else 1.0),
        translation=keys.translation * (s if translation else 1.0),
        times=keys.times,
    )


@pytest.mark.parametrize("s", [1e-290, 1e-200, 1e200, 1e250])
@pytest.mark.parametrize("part", ["both", "linear"])
def test_keyframes_of_any_size_are_optimised_alike(s, part):
    # At main: x 1e-200 came back unoptimised (0 steps, ratio 1.0 "converged"), x 1e250 as a NaN motion.
    keys = scaled(FIG3.keyframes, s, translation=part == "both")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning (overflow in a square) on the way
        result = minimize_distortion(keys, FIG3.objective, **FIG3.options)
    assert result.converged
    assert [stage.iterations for stage in result.stages] == [stage.iterations for stage in BASE.stages]
    assert result.ratio == pytest.approx(BASE.ratio, rel=1e-9)
    assert np.all(np.isfinite(result.motion.coefficients))
    np.testing.assert_allclose(result.motion.coefficients[..., :-1] / s, BASE.motion.coefficients[..., :-1], atol=1e-9)


@pytest.mark.parametrize("s", [1e301, 1e305])
def test_keyframes_beyond_1e300_are_refused(s):
    # At main: x 1e300 gave a NaN motion, converged: true.
    keys = scaled(FIG3.keyframes, s / 3.0, linear=False)
    with pytest.raises(InputError, match=r"`keyframes\[\d\]` to have entries of magnitude at most 1e\+300"):
        minimize_distortion(keys)
    with pytest.raises(InputError, match="at most 1e"):
        optimize(BASE.motion, keys, FIG3.objective)


def test_subnormal_linear_parts_are_refused():
    keys = scaled(FIG3.keyframes, 1e-305, translation=False)
    with pytest.raises(InputError, match=r"`keyframes\[0\]` to have a linear part of size at least 1e-300"):
        minimize_distortion(keys)


SINGULAR = Keyframes(linear=[np.eye(2), np.diag([1.0, 1e-9]), np.eye(2) * 2], translation=[[0, 0], [1, 0], [2, 1]])


@pytest.mark.parametrize("call", ["minimize_distortion", "optimize", "rigid"])
def test_a_singular_keyframe_is_refused_by_every_function(call):
    # At main minimize_distortion and optimize took it silently while EditSession refused it.
    with pytest.raises(InputError, match=r"`keyframes\[1\]` to have a regular linear part .*singular values"):
        if call == "optimize":
            optimize(BASE.motion.insert_knots([]), SINGULAR.with_times([0.0, 1.5, 3.0]), FIG3.objective)
        else:
            minimize_distortion(SINGULAR, rigid=call == "rigid")


@pytest.mark.parametrize("suffix", [".json", ".npy", ".npz", ".csv"])
def test_a_keyframe_file_with_a_singular_keyframe_is_refused_naming_file_and_keyframe(tmp_path, suffix):
    path = tmp_path / f"keys{suffix}"
    if suffix == ".csv":
        m = SINGULAR.matrices
        rows = ["m00,m01,m02,m10,m11,m12"] + [",".join(str(v) for v in mat[:2].ravel()) for mat in m]
        path.write_text("\n".join(rows) + "\n")
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            save_keyframes(Scene(SINGULAR), path, force=True)
    field = "matrices" if suffix in (".npy", ".npz") else "keyframes"
    with pytest.raises(FileFormatError, match=rf"keys\{suffix}: {field}\[1\]: expected a regular linear part"):
        load_scene(path)


@pytest.mark.parametrize(
    "argv",
    [
        ["optimize", "KEYS", "-o", "OUT/m.json"],
        ["compare", "KEYS"],
        ["convert", "KEYS", "-o", "OUT/k.npz"],
        ["batch", "KEYS", "-o", "OUT", "-j", "1"],
        ["plot", "MOTION", "--keyframes", "KEYS", "-o", "OUT/p.png"],
    ],
)
def test_every_command_refuses_a_singular_keyframe_alike(tmp_path, capsys, argv):
    keys = tmp_path / "keys.json"
    save_keyframes(Scene(SINGULAR), keys)
    motion = tmp_path / "m.json"
    (tmp_path / "OUT").mkdir()
    good = tmp_path / "good.json"
    save_keyframes(Scene(FIG3.keyframes), good)
    assert main(["optimize", str(good), "-o", str(motion), "--quiet"]) == 0
    capsys.readouterr()
    args = [
        a.replace("KEYS", str(keys)).replace("MOTION", str(motion)).replace("OUT", str(tmp_path / "OUT")) for a in argv
    ]
    if argv[0] == "batch":
        pytest.importorskip("distributed")
        code = main(args + ["--quiet"])
        report = json.loads((tmp_path / "OUT" / "batch-report.json").read_text())
        assert code == 1 and "keyframes[1]: expected a regular linear part" in report["entries"][0]["error"]
        return
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2
    assert f"affmotion: error: {keys}: keyframes[1]: expected a regular linear part" in err


def test_edit_refuses_a_singular_keyframe_file_as_the_others_do(tmp_path, capsys, monkeypatch):
    pytest.importorskip("aiohttp")
    import affmotion.editor.server

    monkeypatch.setattr(affmotion.editor.server, "run", lambda *a, **k: pytest.fail("the editor was served"))
    keys = tmp_path / "keys.json"
    save_keyframes(Scene(SINGULAR), keys)
    assert main(["edit", str(keys), "--no-browser"]) == 2
    assert f"affmotion: error: {keys}: keyframes[1]: expected a regular linear part" in capsys.readouterr().err


@pytest.mark.parametrize("knots_per_interval", [1, 2, 3])
@pytest.mark.parametrize("short", [1e-6, 1e-9])
def test_no_stage_ends_above_its_start(knots_per_interval, short):
    # Times [0, 1, 1 + 1e-9, 2 + 1e-9]: at main the stage after the first insertion ended 7e-9 above the
    # interpolant after 0 steps (its gradient counted as at rounding level against the short interval's
    # Hessian entries, and eliminating the keyframe conditions on the new knots moved the start by rounding).
    keys = FIG3.keyframes.resolved().with_times(np.array([0.0, 1.0, 1.0 + short, 2.0 + short]))
    result = minimize_distortion(keys, FIG3.objective, knots_per_interval=knots_per_interval, max_iter=3)
    values = [stage.value for stage in result.stages]
    assert all(later <= earlier for earlier, later in zip(values, values[1:])), values
    assert result.value < result.initial_value
    assert np.abs(result.motion(keys.times) - keys.matrices).max() <= 1e-12 * np.abs(keys.matrices).max()


def test_a_start_that_misses_the_keyframes_is_not_kept():
    # With a 1e-12 interval the C2 interpolant itself misses the keyframes by 8e-5; the stages' results
    # meet them to rounding, and are kept even where their value is above the interpolant's.
    keys = FIG3.keyframes.resolved().with_times(np.array([0.0, 1.0, 1.0 + 1e-12, 2.0 + 1e-12]))
    result = minimize_distortion(keys, FIG3.objective, knots_per_interval=1, max_iter=3)
    assert np.abs(result.motion(keys.times) - keys.matrices).max() <= 1e-12 * np.abs(keys.matrices).max()
    assert not result.converged


@pytest.mark.parametrize("name", ["fig3", "fig4", "fig6", "fig7"])
@pytest.mark.parametrize("knots_per_interval", [1, 3])
def test_a_stage_without_steps_keeps_its_start(name, knots_per_interval):
    # max_iter=0: each stage only inserts knots, which changes nothing, and eliminates the keyframe conditions
    # on the new knots, which changes the value by rounding; at main 9 of 12 such runs ended above the start.
    ex = examples.get(name)
    options = {**ex.options, "knots_per_interval": knots_per_interval, "max_iter": 0}
    result = minimize_distortion(ex.keyframes, ex.objective, **options)
    values = [stage.value for stage in result.stages]
    assert all(later <= earlier for earlier, later in zip(values, values[1:])), values
    assert result.value <= result.initial_value
    assert np.abs(result.motion(result.times) - result.keyframes.matrices).max() <= 1e-12


@pytest.mark.parametrize("offset", [1e6, 1e12, 1e15, -1e15])
@pytest.mark.parametrize("knots_per_interval", [1, 3])
def test_a_motion_at_any_time_offset_re_evaluates_to_its_value(tmp_path, offset, knots_per_interval):
    # At main the motion's absolute knots lost the spacing's digits: Rigidity()(result.motion) was 8e-5 (1e12)
    # and 3.6 % (1e15) off the reported value. Now the motion counts its knots from an origin.
    keys = FIG3.keyframes.resolved()
    options = {**{k: v for k, v in FIG3.options.items() if k != "times"}, "knots_per_interval": knots_per_interval}
    base = minimize_distortion(keys, FIG3.objective, **options)
    result = minimize_distortion(keys.with_times(keys.times + offset), FIG3.objective, **options)
    assert result.motion.origin == offset and result.motion.domain == (offset, offset + 3.0)
    np.testing.assert_array_equal(result.motion.relative_knots, base.motion.knots)
    assert FIG3.objective(result.motion) == pytest.approx(result.value, rel=1e-13)
    assert result.value == pytest.approx(base.value, rel=1e-13)
    assert np.abs(result.motion(result.times) - keys.matrices).max() <= 1e-12
    # the motion file keeps the origin: it reads back bit for bit
    from affmotion.io import load_motion, save_motion

    loaded = load_motion(save_motion(result.motion, tmp_path / "m.json"))
    assert loaded.origin == offset
    np.testing.assert_array_equal(loaded.relative_knots, result.motion.relative_knots)
    assert FIG3.objective(loaded) == FIG3.objective(result.motion)


def test_an_edit_session_far_from_time_zero_edits_as_one_at_zero():
    from affmotion import EditSession

    keys = FIG3.keyframes.resolved()
    near, far = (
        EditSession(keys.with_times(keys.times + off), FIG3.objective, knots_per_interval=2) for off in (0, 1e15)
    )
    for session in (near, far):
        session.move(1, linear=keys.linear[1] * 1.05)
    assert far.converged and far.value == pytest.approx(near.value, rel=1e-12)
    np.testing.assert_allclose(far.motion.coefficients, near.motion.coefficients, atol=1e-12)
    assert FIG3.objective(far.motion) == pytest.approx(far.value, rel=1e-12)


def test_a_motion_with_an_origin_is_the_shifted_motion():
    from affmotion import AffineSplineMotion

    motion = BASE.motion
    shifted = AffineSplineMotion(motion.knots, motion.coefficients, motion.degree, origin=1e15)
    assert shifted.domain == (1e15, 1e15 + 3.0) and shifted.origin == 1e15
    np.testing.assert_array_equal(shifted.knots, 1e15 + motion.knots)
    t = np.array([0.0, 0.75, 1.5, 3.0])
    np.testing.assert_array_equal(shifted(1e15 + t), motion(t))
    refined = shifted.insert_knots([1e15 + 0.25]).elevate_degree()
    assert refined.origin == 1e15
    np.testing.assert_allclose(refined(1e15 + t), motion(t), atol=1e-13)
    assert FIG3.objective(refined) == pytest.approx(FIG3.objective(motion), rel=1e-13)


# --- huge knot counts: refused before any work, the limit in the message ---------------------------------


@pytest.mark.parametrize(
    ("keys", "options", "match"),
    [
        (FIG3.keyframes[:3], {"knots_per_interval": 1000}, r"`knots_per_interval` <= 64, got 1000"),
        (FIG3.keyframes[:3], {"knots_per_interval": 65}, r"`knots_per_interval` <= 64, got 65"),
        (
            Keyframes(linear=np.tile(np.eye(2), (2002, 1, 1)), translation=np.zeros((2002, 2))),
            {"knots_per_interval": 50},
            r"at most 100000 interior knots, got 2001 keyframe intervals x 50",
        ),
        (
            Keyframes(linear=np.tile(np.eye(2), (100, 1, 1)), translation=np.zeros((100, 2))),
            {"knots_per_interval": 3, "insert": "one"},
            r"at most 256 knots with insert=\"one\"",
        ),
        (FIG3.keyframes, {"target_ratio": 1.01, "max_knots": 200_000}, r"`max_knots`\) <= 100000"),
    ],
)
def test_huge_knot_counts_are_refused_at_once(keys, options, match):
    # At main --knots-per-interval 1000 on 3 keyframes ran past 60 s without a word.
    import time

    started = time.perf_counter()
    with pytest.raises(InputError, match=match):
        minimize_distortion(keys, **options)
    assert time.perf_counter() - started < 1.0


def test_the_command_line_refuses_1000_knots_per_interval(tmp_path, capsys):
    keys = save_keyframes(Scene(FIG3.keyframes[:3]), tmp_path / "keys.json")
    assert main(["optimize", str(keys), "-o", str(tmp_path / "m.json"), "--knots-per-interval", "1000"]) == 2
    assert "--knots-per-interval <= 64, got 1000" in capsys.readouterr().err  # the option as typed
    assert not (tmp_path / "m.json").exists()


# --- an energy weight of 1e308, values beyond a double: no warning, exact ratios, strict JSON -------------


def strict(text: str):
    return json.loads(text, parse_constant=lambda word: pytest.fail(f"{word} in the JSON"))


def test_an_energy_weight_of_1e308_is_normalised_like_any_other(tmp_path, capsys):
    # At main: RuntimeWarnings (overflow in NumPy's companion matrix), then LinAlgError, exit 1.
    keys = save_keyframes(Scene(FIG3.keyframes), tmp_path / "keys.json")
    out = tmp_path / "m.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(["optimize", str(keys), "-o", str(out), "--energy", "1e308", "--json"])
    report = strict(capsys.readouterr().out)
    assert code == 0 and report["converged"]
    assert report["value"] is None and report["value_nonfinite"] == "inf"
    assert report["ratio"] == pytest.approx(1.0, abs=1e-9)
    assert strict(out.read_text())["info"]["stages"][-1]["value_nonfinite"] == "inf"


def test_values_beyond_a_double_print_exact_ratios_and_strict_json(tmp_path, capsys):
    # Keyframes x 1e100: R* = 1e400 x that of the unscaled ones. At main the table printed `nan` for the
    # ratios (inf / inf) and --json and the motion file held `Infinity`.
    keys = save_keyframes(Scene(scaled(FIG3.keyframes, 1e100)), tmp_path / "keys.json")
    out = tmp_path / "m.json"
    assert main(["optimize", str(keys), "-o", str(out), "--knots-per-interval", "1"]) == 0
    table = capsys.readouterr().out
    assert "nan" not in table and f"{BASE.ratio:.4f}" in table and "inf" in table
    info = strict(out.read_text())["info"]
    assert info["value"] is None and info["value_nonfinite"] == "inf"
    assert info["lower_bound_nonfinite"] == "inf" and info["ratio"] == pytest.approx(BASE.ratio, rel=1e-9)
    assert main(["optimize", str(keys), "-o", str(out), "--knots-per-interval", "1", "--json"]) == 0
    report = strict(capsys.readouterr().out)
    assert report["stages"][0]["value_nonfinite"] == "inf" and report["stages"][-1]["ratio"] == pytest.approx(
        BASE.ratio
    )
    assert main(["compare", str(keys), "--json", "--knots-per-interval", "1"]) == 0
    rows = strict(capsys.readouterr().out)["rows"]
    assert rows["optimized"]["R*"] is None and rows["optimized"]["R*_nonfinite"] == "inf"


def test_every_json_writer_is_strict():
    from affmotion.io import json_text, motion_to_json

    info = {"value": float("inf"), "stages": [{"lower_bound": -np.inf, "ratio": np.float64("nan")}]}
    for text in (json_text(info), motion_to_json(BASE.motion, info)):
        data = strict(text)
        data = data.get("info", data)
        assert data["value"] is None and data["value_nonfinite"] == "inf"
        assert data["stages"][0] == {
            "lower_bound": None,
            "lower_bound_nonfinite": "-inf",
            "ratio": None,
            "ratio_nonfinite": "nan",
        }


def test_the_batch_report_and_the_editor_write_strict_json(tmp_path):
    from affmotion.batch.report import BatchEntry, BatchReport

    entries = (BatchEntry("a.json", "ok", value=float("inf"), ratio=1.2),)
    report = BatchReport("optimize", {}, str(tmp_path), entries)
    path, _ = report.write()
    entry = strict(path.read_text())["entries"][0]
    assert entry["value"] is None and entry["value_nonfinite"] == "inf"
    from affmotion.editor import Editor
    from affmotion.io import json_text

    editor = Editor(Scene(FIG3.keyframes), knots_per_interval=1)
    assert strict(json_text(editor.state()))["converged"]
    assert strict(editor.motion_json())["info"]["converged"]


@pytest.mark.parametrize("s", [1e-100, 1e100])
def test_compare_on_keyframes_beyond_a_double_warns_nothing_and_claims_nothing(s):
    # At main: RuntimeWarnings from the certificate's squares (and a NaN bound: inf - inf), from the
    # measures' quadratures and from SciPy's logm; "R* vs opt" said +0.0 % (0 / 0) or inf (inf / inf).
    from affmotion import compare
    from affmotion.io import json_text

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = compare(scaled(FIG3.keyframes, s))
    assert table.lower_bounds["R*"] == (np.inf if s > 1 else 0.0)
    assert all(table.ratio(method) is None for method in ("componentwise", "polar", "matrix_log"))
    ratio = table["optimized"].result.ratio
    assert 1.0 <= ratio < 1.01 and f"Optimized R* / lower bound = {ratio:.4f}." in str(table)
    strict(json_text(table.to_dict()))


@pytest.mark.parametrize("s", [1e-50, 1e50])
def test_the_certificate_is_covariant_without_overflow(s):
    bound = FIG3.objective.lower_bound(scaled(FIG3.keyframes, s))
    assert bound == pytest.approx(BASE.lower_bound * s**4, rel=1e-12)


@pytest.mark.parametrize("s", [1e-150, 1e150])
def test_the_editor_refuses_keyframes_it_cannot_edit_in_their_own_units(s):
    # An EditSession re-optimises in the keyframes' own units: x 1e150 would overflow R* (1e600), x 1e-150
    # underflow it (at main the moves then stopped at once, called converged, or on NaN).
    from affmotion import EditSession

    with pytest.raises(InputError, match=r"editor works in the keyframes' own units: their linear parts"):
        EditSession(scaled(FIG3.keyframes, s))
    session = EditSession(FIG3.keyframes.resolved(), knots_per_interval=1)
    with pytest.raises(InputError, match="editor works in the keyframes' own units"):
        session.move(1, linear=session.keyframes.linear[1] * 1e250)
