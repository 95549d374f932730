"""The validation vocabulary: strict real numbers, one message shape naming where, what was expected and what came."""

from fractions import Fraction

import numpy as np
import pytest

from affmotion import AffineSplineMotion, InputError, Keyframes
from affmotion._validation import (
    Where,
    check_array,
    check_choice,
    check_in_domain,
    check_increasing,
    check_indices,
    check_instance,
    check_mapping,
    check_motion_domain,
    check_number,
    check_positive_int,
    describe,
    did_you_mean,
)
from affmotion.errors import FileFormatError

IN_FILE = Where.file("keys.json").field("keyframes")[2].field("matrix")


# --- where ---------------------------------------------------------------------------------


def test_where_labels_and_paths():
    assert Where("linear").label == "`linear`"
    assert Where("linear")[0][1, 2].path == "linear[0][1][2]"
    assert Where("shape", style="field").field("radii").label == "shape.radii"
    assert Where("polylines", style="quoted")[3].label == "`polylines[3]`"
    assert Where.file("k.json").label == "k.json"
    assert Where.file("k.json").field("weights")[1].label == "k.json: weights[1]"
    assert IN_FILE[1, 0].entry(()) == "keyframes[2].matrix[1][0]"
    assert Where.of(IN_FILE) is IN_FILE and Where.of("t") == Where("t")
    with pytest.raises(ValueError, match="style"):
        Where("x", style="loud")


def test_errors_are_typed_by_where():
    assert type(Where("x").error("a", "b")) is InputError
    assert type(IN_FILE.error("a", "b")) is FileFormatError
    assert str(Where("x").error("a real number", "'1'")) == "Expected `x` to be a real number, got '1'."
    assert str(Where("x").error("shape (2,)", "(3,)", verb="to have")) == "Expected `x` to have shape (2,), got (3,)."
    assert (
        str(IN_FILE.error("a real number", "'1'")) == "keys.json: keyframes[2].matrix: expected a real number, got '1'."
    )
    assert str(Where.file("k.json").problem("nested too deeply")) == "k.json: nested too deeply"


def test_describe_names_the_kind():
    assert describe("1") == "'1' (a string)"
    assert describe(b"1") == "b'1' (bytes)"
    assert describe(True) == describe(np.bool_(True)) == "True (a boolean)"
    assert describe(None) == "None (null)"
    assert describe(1j) == "1j (a complex number)"
    assert describe(10**400) == "an integer of 401 digits (too large for a float)"
    assert describe(10**5000) == "an integer of 5001 digits (too large for a float)"
    assert describe(np.float64(2.5)) == "2.5"
    assert describe((1, 2)) == "a tuple of length 2"
    assert describe(np.zeros(2, bool)) == "an array of booleans (dtype bool)"
    assert describe({}) == "a dict"
    assert describe("x" * 100).startswith("'xxxxx") and "..." in describe("x" * 100)


def test_did_you_mean():
    assert did_you_mean("tme", ["time", "matrix"]) == ' (did you mean "time"?)'
    assert did_you_mean("radiis", ["radius", "radii"], quote="'") == " (did you mean 'radii'?)"
    assert did_you_mean("zzz", ["time"]) == ""


# --- arrays --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, message",
    [
        ([[1, 0, 0], ["0", 1, 0], [0, 0, 1]], r"matrix\[1\]\[0\]: expected a real number, got '0' \(a string\)\.$"),
        ([[1, 0, 0], [0, True, 0], [0, 0, 1]], r"matrix\[1\]\[1\]: expected a real number, got True \(a boolean\)"),
        ([[1, 0, 0], [0, 1, None], [0, 0, 1]], r"matrix\[1\]\[2\]: expected a real number, got None \(null\)"),
        ([[1, 0, 0], [0, 1, 0], [2j, 0, 1]], r"matrix\[2\]\[0\]: expected a real number, got 2j \(a complex number\)"),
        (
            [[1, 0, 0], [0, 10**400, 0], [0, 0, 1]],
            r"matrix\[1\]\[1\]: expected a real number, got an integer of 401 digits \(too large for a float\)",
        ),
        ([[1, 0, 0], [0, 1, {}], [0, 0, 1]], r"matrix\[1\]\[2\]: expected a real number, got a dict"),
        ([[1, 0, 0], [0, 1], [0, 0, 1]], r"matrix: expected an array of shape \(3, 3\), got a ragged list"),
        ("abc", r"matrix: expected an array of shape \(3, 3\), got 'abc' \(a string\)"),
        (np.eye(3, dtype=bool), r"matrix: expected an array of real numbers, got an array of booleans \(dtype bool\)"),
        (np.eye(3) + 0j, r"matrix: expected an array of real numbers, got an array of complex numbers"),
        (np.array([["1"] * 3] * 3), r"matrix: expected an array of real numbers, got an array of strings"),
        ([[1, 0, 0], [0, 1, 0]], r"matrix: expected shape \(3, 3\), got \(2, 3\)\.$"),
        (
            [[1, 0, 0], [0, np.nan, 0], [0, 0, 1]],
            r"matrix: expected finite numbers, got nan at keyframes\[2\]\.matrix\[1\]\[1\]",
        ),
    ],
)
def test_check_array_in_a_file_names_file_field_and_entry(value, message):
    with pytest.raises(FileFormatError, match=r"^keys\.json: keyframes\[2\]\." + message):
        check_array(value, IN_FILE, shape=(3, 3))


@pytest.mark.parametrize(
    "value, message",
    [
        ([["1", "0"], ["0", "1"]], r"^Expected `linear\[0\]\[0\]` to be a real number, got '1' \(a string\)\.$"),
        ([[1, 0], [0, True]], r"^Expected `linear\[1\]\[1\]` to be a real number, got True"),
        ([np.eye(2, dtype=bool)], r"^Expected `linear\[0\]` to be an array of real numbers, got an array of booleans"),
        (np.eye(2, dtype=bool), r"^Expected `linear` to be an array of real numbers, got an array of booleans"),
        (np.eye(2) * 1j, r"^Expected `linear` to be an array of real numbers, got an array of complex numbers"),
        (np.array([[1, None], [0, 1]], dtype=object), r"^Expected `linear\[0\]\[1\]` to be a real number, got None"),
        ([[1, 0], [0, np.inf]], r"^`linear` contains NaN or infinite values \(inf at `linear\[1\]\[1\]`\)\.$"),
        ([[1, 0, 0]], r"^Expected `linear` to have shape \(…, 2\), got \(1, 3\)\.$"),
    ],
)
def test_check_array_for_an_argument(value, message):
    with pytest.raises(InputError, match=message):
        check_array(value, "linear", shape=(None, 2))


def test_check_array_keeps_good_input_and_converts():
    x = np.arange(4.0)
    assert check_array(x, "x") is x  # float64 passes through
    assert check_array([1, 2], "x").dtype == np.float64
    assert np.array_equal(check_array(np.arange(3, dtype=np.int32), "x"), [0, 1, 2])
    assert np.array_equal(check_array([Fraction(1, 2), 2**70], "x"), [0.5, 2.0**70])  # real, and fits a float
    assert check_array(2.5, "t").shape == ()
    assert check_array([[np.float32(1), 2]], "x", shape=(1, 2)).dtype == np.float64
    assert np.isnan(check_array([np.nan], "x", finite=False)[0])
    assert check_array([], "x", ndim=1).shape == (0,)


def test_check_array_refuses_lone_values_and_deep_nesting():
    with pytest.raises(InputError, match=r"^Expected `t` to be a real number, got '5' \(a string\)\.$"):
        check_array("5", "t")
    with pytest.raises(InputError, match=r"^Expected `t` to be a real number, got True \(a boolean\)\.$"):
        check_array(True, "t")
    with pytest.raises(InputError, match=r"^`t` contains NaN or infinite values \(nan\)\.$"):
        check_array(float("nan"), "t")
    deep: list = [1.0]
    for _ in range(70):
        deep = [deep, [1.0]]
    with pytest.raises(InputError, match="at most 64 dimensions, got lists nested more than 64 deep"):
        check_array(deep, "x")


def test_check_array_shapes_with_named_axes_and_signs():
    where = Where("polylines", style="quoted")[0]
    with pytest.raises(
        InputError, match=r"^`polylines\[0\]`: expected an array of shape \(N, 2\) with N >= 2, got shape \(1, 2\)\.$"
    ):
        check_array([[0, 0]], where, shape=("N>=2", 2))
    assert check_array(np.eye(3), "m", shape=("M", "M")).shape == (3, 3)
    with pytest.raises(InputError, match=r"to be an array of shape \(M, M\), got shape \(2, 3\)"):
        check_array(np.zeros((2, 3)), "m", shape=("M", "M"))
    with pytest.raises(InputError, match=r"^Expected `knots` to have shape \(…,\), got \(2, 3\)\.$"):
        check_array(np.zeros((2, 3)), "knots", ndim=1)
    with pytest.raises(
        FileFormatError, match=r"^k\.json: weights: expected non-negative numbers, got -1\.0 at weights\[1\]\[0\]\.$"
    ):
        check_array([[1, 2], [-1, 1]], Where.file("k.json").field("weights"), sign="non-negative")
    with pytest.raises(InputError, match=r"^Expected `w` to be positive numbers, got 0\.0 at `w\[1\]`\.$"):
        check_array([1, 0], "w", sign="positive")
    radii = Where("shape", style="field").field("radii")
    with pytest.raises(InputError, match=r"^shape\.radii: expected 2 positive numbers, got \[1\.0, 2\.0, 3\.0\]\.$"):
        check_array([1, 2, 3], radii, shape=(2,), sign="positive", expected="2 positive numbers")
    with pytest.raises(InputError, match=r"^shape\.radii: expected 2 positive numbers, got \[1\.0, -2\.0\]\.$"):
        check_array([1, -2], radii, shape=(2,), sign="positive", expected="2 positive numbers")
    with pytest.raises(ValueError, match="bad axis"):
        check_array([1], "x", shape=("2N",))


def test_check_indices():
    assert check_indices([[0, 1, 2.0]], "triangles", count=3, shape=("F>=1", 3)).dtype == np.int64
    cases = [
        ([[0, 1]], r"to be an integer array of shape \(F, 3\) with F >= 1, got shape \(1, 2\)"),
        ([[0, 1], [2]], r"to be an integer array of shape \(F, 3\) with F >= 1, got a ragged list"),
        ([[0, True, 2]], r"`triangles\[0\]\[1\]` to be an integer, got True \(a boolean\)"),
        ([[0, "1", 2]], r"`triangles\[0\]\[1\]` to be an integer, got '1' \(a string\)"),
        ([[0, 1.5, 2]], r"to be integer indices, got values of type float64"),
        ([[0, -1, 2]], r"to be non-negative integer indices, got -1"),
        ([[0, 10**30, 2]], r"to be integer indices below 3, got 1000000000000000000000000000000"),
        ([[0, 1, 3]], r"to be integer indices below 3, got 3"),
        (np.ones((1, 3), bool), r"to be an array of integers, got an array of booleans"),
    ]
    for value, message in cases:
        with pytest.raises(InputError, match=message):
            check_indices(value, "triangles", count=3, shape=("F>=1", 3))


# --- single values -----------------------------------------------------------------------


def test_check_number():
    assert check_number(3, "fps", sign="positive") == 3.0 and type(check_number(np.int64(3), "x")) is float
    assert check_number(np.array(2.5), "x") == 2.5
    assert check_number(0, "x", sign="non-negative") == 0.0
    assert np.isinf(check_number(float("inf"), "x", finite=False))
    cases = [
        ("big", "positive", r"^Expected `x` to be a positive number, got 'big' \(a string\)\.$"),
        (True, "positive", r"got True \(a boolean\)"),
        (0, "positive", r"^Expected `x` to be a positive number, got 0\.0\.$"),
        (-1, "non-negative", r"^Expected `x` to be a non-negative number, got -1\.0\.$"),
        (float("nan"), None, r"^Expected `x` to be a finite number, got nan\.$"),
        (10**400, None, r"got an integer of 401 digits \(too large for a float\)"),
        (1j, None, r"got 1j \(a complex number\)"),
        ([1.0], None, r"got a list of length 1"),
        (None, None, r"got None \(null\)"),
    ]
    for value, sign, message in cases:
        with pytest.raises(InputError, match=message):
            check_number(value, "x", sign=sign)


def test_check_positive_int():
    assert check_positive_int(np.int64(3), "n", minimum=1) == 3
    assert check_positive_int(4.0, "n", integral_floats=True) == 4
    for value in (True, 2.0, "3", 0, None):
        with pytest.raises(InputError, match=r"^Expected `n` to be an integer >= 1, got "):
            check_positive_int(value, "n", minimum=1)
    with pytest.raises(
        FileFormatError, match=r"^k\.json: dimension: expected a positive integer, got True \(a boolean\)\.$"
    ):
        check_positive_int(True, Where.file("k.json").field("dimension"), minimum=1, expected="a positive integer")


def test_check_choice_is_strict_about_kinds():
    assert check_choice(np.int64(1), "nu", (0, 1, 2)) == 1
    assert check_choice(None, "dim", (2, 3, None)) is None
    assert check_choice("exact", "method", ("auto", "exact")) == "exact"
    with pytest.raises(InputError, match=r"^Expected `nu` to be one of 0, 1, 2, got True \(a boolean\)\.$"):
        check_choice(True, "nu", (0, 1, 2))
    with pytest.raises(InputError, match=r"^Expected `nu` to be one of 0, 1, 2, got 1\.0\.$"):
        check_choice(1.0, "nu", (0, 1, 2))
    assert check_choice(2, "x", (0.5, 2.0)) == 2.0
    with pytest.raises(InputError, match=r"^Expected `order` 1 \(R\) or 2 \(R\*\), got 3\.$"):
        check_choice(3, "order", (1, 2), expected="1 (R) or 2 (R*)", verb="")
    with pytest.raises(InputError, match=r"^Expected `nu` to be 0, 1 or 2, got '1' \(a string\)\.$"):
        check_choice("1", "nu", (0, 1, 2), expected="0, 1 or 2")
    with pytest.raises(FileFormatError, match=r"^k\.json: version: expected 1, got True \(a boolean\)\.$"):
        check_choice(True, Where.file("k.json").field("version"), (1,))
    with pytest.raises(InputError, match=r"got 'exat' \(did you mean 'exact'\?\)\.$"):
        check_choice("exat", "method", ("auto", "exact"))


def test_check_instance_and_dimension():
    keys = Keyframes(linear=[np.eye(2)] * 2)
    assert check_instance(keys, "keyframes", Keyframes, dim=2) is keys
    with pytest.raises(
        InputError, match=r"^Expected `keyframes` to be an affmotion\.model\.keyframes\.Keyframes, got list\.$"
    ):
        check_instance([], "keyframes", Keyframes)
    with pytest.raises(InputError, match=r"^Expected `keyframes` to be Keyframes, got list\.$"):
        check_instance([], "keyframes", Keyframes, expected="Keyframes")
    with pytest.raises(InputError, match=r"^Expected `keyframes` of dimension 3 like the motion, got dim=2\.$"):
        check_instance(keys, "keyframes", Keyframes, dim=3)


def test_check_mapping_refuses_unknown_fields_with_a_suggestion():
    fields = ("test_vectors", "weights")
    assert check_mapping({"weights": 1}, Where.file("keys.json"), fields=fields) == {"weights": 1}
    with pytest.raises(
        FileFormatError, match=r'^keys\.json: unknown field "test_vector" \(did you mean "test_vectors"\?\)$'
    ):
        check_mapping({"test_vector": 1}, Where.file("keys.json"), fields=fields)
    with pytest.raises(FileFormatError, match=r'unknown field "zz" \(known fields: "test_vectors", "weights"\)'):
        check_mapping({"zz": 1}, Where.file("keys.json"), fields=fields)
    assert check_mapping({"zz": 1}, "x", fields=fields, allow_unknown=True) == {"zz": 1}
    with pytest.raises(InputError, match=r"^Expected `x` to be an object, got a list of length 0\.$"):
        check_mapping([], "x")


def test_orders_domains_motions():
    with pytest.raises(
        InputError, match=r"^Expected `times` to be strictly increasing, got times\[1\] = 1\.0 and times\[2\] = 1\.0\.$"
    ):
        check_increasing(np.array([0, 1, 1]), "times")
    assert np.array_equal(check_in_domain([0.0, 1.0 + 1e-14], (0.0, 1.0)), [0.0, 1.0])
    with pytest.raises(InputError, match=r"^Expected `t` inside the domain \[0, 1\], got values in \[2, 2\]\.$"):
        check_in_domain([2.0], (0.0, 1.0))
    with pytest.raises(InputError, match=r"`t\[0\]` to be a real number, got True"):
        check_in_domain([True], (0.0, 1.0))
    motion = AffineSplineMotion.bezier([np.eye(3), np.eye(3)])
    assert check_motion_domain(motion) == (0.0, 1.0, 2)
    with pytest.raises(InputError, match=r"Expected `m` to act in 3 dimensions, got 2\."):
        check_motion_domain(motion, "m", dims=(3,))


def test_the_modules_share_the_strict_checks():
    from affmotion.analysis import baselines, measures
    from affmotion.model import rigid_projection as rigid

    keys = Keyframes(linear=[np.eye(2), 2 * np.eye(2), np.eye(2)], translation=[[0, 0], [1, 0], [2, 1]])
    motion = baselines.polar(keys)
    for nu in (True, 1.0, "1", 3):
        with pytest.raises(InputError, match=r"Expected `nu` to be 0, 1 or 2 \(derivatives up to the second\), got"):
            motion.linear(0.5, nu)
        with pytest.raises(InputError, match=r"Expected `nu` to be 0, 1 or 2, got"):
            measures.gram(motion, [0.5], nu=nu)
        with pytest.raises(InputError, match=r"Expected `nu` to be 0, 1 or 2, got"):
            rigid.rigidify(motion).linear(0.5, nu)
    with pytest.raises(InputError, match=r"^Expected `order` 1 \(R\) or 2 \(R\*\), got True \(a boolean\)\.$"):
        measures.rigidity(motion, order=True)
    with pytest.raises(InputError, match=r"^Expected `keyframes` to be Keyframes or None, got list\.$"):
        measures.report(motion, [np.eye(3)])
    with pytest.raises(InputError, match=r"^Expected `keyframes` to be Keyframes, got list\.$"):
        baselines.polar([np.eye(3)])
    with pytest.raises(InputError, match=r"`t\[0\]` to be a real number, got '0\.5' \(a string\)"):
        motion.linear(["0.5"])
