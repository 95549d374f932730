"""Tests for affmotion.model.shapes: primitives, JSON round trips, validation, mesh orientation.

Oracles: analytic areas and volumes, the shoelace and divergence-theorem formulas
written out independently, and edge bookkeeping for closed, consistently oriented meshes.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from affmotion.model.shapes import Shape

PLANAR = Shape.names(2)
SPATIAL = Shape.names(3)


def _shoelace(line):
    x, y = line[:, 0], line[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _signed_volume(vertices, triangles):
    """Sum of the signed volumes of the tetrahedra (origin, a, b, c): positive for outward normals."""
    total = 0.0
    for i, j, k in triangles:
        total += float(np.dot(vertices[i], np.cross(vertices[j], vertices[k]))) / 6.0
    return total


# --- primitives ------------------------------------------------------------------------------


def test_names_cover_both_dimensions():
    assert PLANAR == ("square", "circle", "ellipse", "letter_k", "ellipses", "arrow")
    assert SPATIAL == ("cube", "box", "sphere", "ellipsoid", "tetrahedron")
    assert Shape.names() == PLANAR + SPATIAL
    with pytest.raises(ValueError, match="`dim`: expected 2, 3 or None"):
        Shape.names(4)


@pytest.mark.parametrize("name", PLANAR + SPATIAL)
def test_primitive_basics(name):
    shape = Shape.primitive(name)
    dim = 2 if name in PLANAR else 3
    assert shape.dim == dim
    box = shape.bounds()
    assert box.shape == (2, dim)
    np.testing.assert_allclose((box[0] + box[1]) / 2, 0.0, atol=1e-12)  # centred
    assert 0.3 <= np.max(box[1] - box[0]) <= 1.3  # about unit size
    points = shape.points()
    assert points.shape[1] == dim
    assert len(np.unique(points, axis=0)) == len(points)
    if dim == 2:
        assert shape.vertices is None and shape.triangles is None
        assert all(line.shape[1] == 2 and not line.flags.writeable for line in shape.polylines)
    else:
        assert shape.polylines is None
        assert shape.triangles.dtype == np.int64
        assert not shape.vertices.flags.writeable and not shape.triangles.flags.writeable
        np.testing.assert_array_equal(points, shape.vertices)


@pytest.mark.parametrize("name", PLANAR)
def test_planar_primitives_are_closed_counter_clockwise(name):
    for line in Shape.primitive(name).polylines:
        np.testing.assert_array_equal(line[0], line[-1])
        assert _shoelace(line) > 0


def test_planar_sizes():
    assert _shoelace(Shape.primitive("square", size=2.0).polylines[0]) == pytest.approx(4.0)
    # a regular 256-gon inscribed in the circle
    assert _shoelace(Shape.primitive("circle", radius=2.0, resolution=256).polylines[0]) == pytest.approx(
        0.5 * 256 * 4 * np.sin(2 * np.pi / 256)
    )
    ellipse = Shape.primitive("ellipse", radii=[3.0, 1.0], resolution=400)
    assert _shoelace(ellipse.polylines[0]) == pytest.approx(3 * np.pi, rel=1e-3)
    np.testing.assert_allclose(ellipse.bounds(), [[-3, -1], [3, 1]], atol=1e-12)
    np.testing.assert_allclose(Shape.primitive("letter_k", size=2.0).bounds()[:, 1], [-1, 1])
    np.testing.assert_allclose(Shape.primitive("arrow", length=3.0).bounds()[:, 0], [-1.5, 1.5])


def test_ring_of_ellipses():
    ring = Shape.primitive("ellipses", count=8, radius=2.0, radii=[0.3, 0.1], resolution=16)
    assert len(ring.polylines) == 8
    centres = np.array([line[:-1].mean(axis=0) for line in ring.polylines])
    np.testing.assert_allclose(np.linalg.norm(centres, axis=1), 2.0, atol=1e-12)
    angles = np.sort(np.mod(np.arctan2(centres[:, 1], centres[:, 0]), 2 * np.pi))
    np.testing.assert_allclose(np.diff(angles), np.pi / 4, atol=1e-12)
    assert len(ring.points()) == 8 * 16


@pytest.mark.parametrize("name", SPATIAL)
def test_meshes_are_closed_and_outward(name):
    shape = Shape.primitive(name)
    tri = shape.triangles
    directed = Counter(tuple(e) for t in tri for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])))
    assert all(n == 1 for n in directed.values())  # no edge twice in one direction: consistent orientation
    assert all((b, a) in directed for a, b in directed)  # every edge has its twin: closed
    assert _signed_volume(shape.vertices, tri) > 0
    # every face normal points away from the centre (the primitives are convex around the origin)
    v = shape.vertices
    normals = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    assert np.all(np.einsum("fi,fi->f", normals, v[tri].mean(axis=1)) > 0)


def test_mesh_volumes():
    assert _signed_volume(*_mesh("cube", size=2.0)) == pytest.approx(8.0)
    assert _signed_volume(*_mesh("box", sizes=[1.0, 2.0, 3.0])) == pytest.approx(6.0)
    assert _signed_volume(*_mesh("tetrahedron", size=1.0)) == pytest.approx(1 / (6 * np.sqrt(2)))
    coarse = _signed_volume(*_mesh("sphere", radius=1.0, resolution=8))
    fine = _signed_volume(*_mesh("sphere", radius=1.0, resolution=64))
    assert coarse < fine < 4 / 3 * np.pi
    assert fine == pytest.approx(4 / 3 * np.pi, rel=5e-3)
    ellipsoid = _signed_volume(*_mesh("ellipsoid", radii=[1.0, 2.0, 3.0], resolution=64))
    assert ellipsoid == pytest.approx(8 * np.pi, rel=5e-3)
    tetra = Shape.primitive("tetrahedron", size=2.0).vertices
    edges = [np.linalg.norm(tetra[i] - tetra[j]) for i in range(4) for j in range(i + 1, 4)]
    np.testing.assert_allclose(edges, 2.0)


def _mesh(name, **params):
    shape = Shape.primitive(name, **params)
    return shape.vertices, shape.triangles


def test_sphere_resolution_counts():
    sphere = Shape.primitive("sphere", resolution=8)  # 8 segments, 4 bands
    assert sphere.vertices.shape == (2 + 3 * 8, 3)
    assert sphere.triangles.shape == (8 + 2 * 2 * 8 + 8, 3)
    np.testing.assert_allclose(np.linalg.norm(sphere.vertices, axis=1), 0.5)


# --- dictionaries ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", PLANAR + SPATIAL)
@pytest.mark.parametrize("explicit", [False, True])
def test_round_trip_through_json(name, explicit):
    shape = Shape.primitive(name)
    data = json.loads(json.dumps(shape.to_dict(explicit=explicit)))
    back = Shape.from_dict(data)
    assert back == shape
    assert back.to_dict(explicit=explicit) == data
    if not explicit:
        assert data["primitive"] == name
        assert repr(back) == repr(shape)


def test_primitive_dict_records_every_parameter():
    assert Shape.primitive("ellipses", count=5).to_dict() == {
        "primitive": "ellipses", "count": 5, "radius": 0.5, "radii": [0.14, 0.07], "resolution": 32,
    }  # fmt: skip
    assert Shape.from_dict({"primitive": "box", "sizes": [1, 2, 3]}).to_dict() == {
        "primitive": "box",
        "sizes": [1.0, 2.0, 3.0],
    }
    assert Shape.from_dict({"primitive": "circle", "resolution": 12.0}).to_dict()["resolution"] == 12


def test_explicit_forms():
    square = [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]
    shape = Shape.from_dict({"polylines": [square, [[2, 2], [3, 3]]]})
    assert shape.dim == 2 and len(shape.polylines) == 2
    np.testing.assert_array_equal(shape.points(), [[0, 0], [1, 0], [1, 1], [0, 1], [2, 2], [3, 3]])
    assert shape.to_dict() == {"polylines": [[[float(x) for x in p] for p in square], [[2.0, 2.0], [3.0, 3.0]]]}
    mesh = Shape.from_dict(
        {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "triangles": [[0, 2, 1], [0, 1, 3]]}
    )
    assert mesh.dim == 3 and mesh.triangles.tolist() == [[0, 2, 1], [0, 1, 3]]


def test_constructors_copy_their_input():
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    shape = Shape.from_polylines([line])
    line[0, 0] = 5.0
    assert shape.polylines[0][0, 0] == 0.0
    vertices = np.eye(3)
    mesh = Shape.from_mesh(vertices, np.array([[0, 1, 2]]))
    vertices[0, 0] = 7.0
    assert mesh.vertices[0, 0] == 1.0
    assert Shape.from_polylines(np.zeros((2, 3, 2)) + np.arange(3)[:, None]).dim == 2  # an (K, N, 2) array


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.lists(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)), min_size=2, max_size=6), min_size=1, max_size=4
    )
)
def test_any_polylines_round_trip(lines):
    shape = Shape.from_polylines(lines)
    assert Shape.from_dict(json.loads(json.dumps(shape.to_dict()))) == shape
    assert len(shape.points()) == len({p for line in lines for p in line})


# --- immutability and protocol -----------------------------------------------------------------


def test_immutable():
    shape = Shape.primitive("square")
    with pytest.raises(AttributeError):
        shape.dim = 3
    with pytest.raises(AttributeError, match="immutable"):
        shape._polylines = ()
    with pytest.raises(ValueError):
        shape.polylines[0][0, 0] = 1.0
    with pytest.raises(TypeError, match="Shape.from_polylines"):
        Shape()
    assert Shape.__hash__ is None


def test_copy_and_pickle():
    import copy
    import pickle

    for shape in (Shape.primitive("ellipses"), Shape.primitive("sphere"), Shape.from_polylines([[[0, 0], [1, 1]]])):
        assert copy.copy(shape) is shape and copy.deepcopy(shape) is shape
        back = pickle.loads(pickle.dumps(shape))
        assert back == shape and back.to_dict() == shape.to_dict()
        with pytest.raises(AttributeError):
            back._spec = None


def test_equality_and_repr():
    assert Shape.primitive("square") == Shape.from_dict(Shape.primitive("square").to_dict(explicit=True))
    assert Shape.primitive("square") != Shape.primitive("square", size=2)
    assert Shape.primitive("square") != Shape.primitive("cube")
    assert Shape.primitive("square").__eq__("square") is NotImplemented
    assert repr(Shape.primitive("ellipses")) == "<Shape (primitive='ellipses', dim=2, polylines=8, points=256)>"
    assert repr(Shape.from_polylines([[[0, 0], [1, 1]]])) == "<Shape (dim=2, polylines=1, points=2)>"
    assert repr(Shape.primitive("cube")) == "<Shape (primitive='cube', dim=3, vertices=8, triangles=12)>"


# --- validation ------------------------------------------------------------------------------

CUBE = Shape.primitive("cube").to_dict(explicit=True)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([1, 2], r"shape: expected a mapping \(JSON object\), got a list of length 2"),
        ({}, r"shape: expected a field 'polylines', 'vertices' with 'triangles', or 'primitive', got no fields"),
        ({"lines": []}, r"got 'lines'"),
        ({"polylines": [[[0, 0], [1, 1]]], "color": "red"}, r"shape: unexpected field 'color' beside 'polylines'"),
        ({"vertices": CUBE["vertices"]}, r"'triangles' is missing"),
        ({**CUBE, "name": "x"}, r"shape: unexpected field 'name' beside 'vertices' and 'triangles'"),
        ({"polylines": "abc"}, r"shape.polylines: expected a list of polylines"),
        ({"polylines": []}, r"shape.polylines: expected at least one polyline"),
        (
            {"polylines": [[[0, 0], [1, 1]], [[0, 0]]]},
            r"shape.polylines\[1\]: expected an array of shape \(N, 2\) with N >= 2, got shape \(1, 2\)",
        ),
        ({"polylines": [[[0, 0, 0], [1, 1, 1]]]}, r"shape.polylines\[0\]: .* got shape \(2, 3\)"),
        (
            {"polylines": [[[0, 0], [1, "a"]]]},
            r"^shape.polylines\[0\]\[1\]\[1\]: expected a real number, got 'a' \(a string\)\.$",
        ),
        ({"polylines": [[[0, 0], [1, float("nan")]]]}, r"shape.polylines\[0\]: expected finite coordinates"),
        (
            {"vertices": CUBE["vertices"], "triangles": [[0, 1, 9]]},
            r"^shape.triangles: expected integer indices below 8, got 9.$",
        ),
        (
            {"vertices": CUBE["vertices"], "triangles": [[0, -1, 2]]},
            r"shape.triangles: expected non-negative integer indices, got -1",
        ),
        (
            {"vertices": CUBE["vertices"], "triangles": [[0, 1.5, 2]]},
            r"shape.triangles: expected integer indices, got values of type float64",
        ),
        (
            {"vertices": CUBE["vertices"], "triangles": [[0, 1]]},
            r"shape.triangles: expected an integer array of shape \(F, 3\) with F >= 1, got shape \(1, 2\)",
        ),
        ({"vertices": CUBE["vertices"], "triangles": []}, r"shape.triangles: .* got shape \(0,\)"),
        (
            {"vertices": CUBE["vertices"], "triangles": [[0, 1, 2], [3, 3, 4]]},
            r"shape.triangles: expected three distinct corners per triangle, got \[3, 3, 4\] at row 1",
        ),
        ({"vertices": CUBE["vertices"], "triangles": [[0, 1], [2]]}, r"shape.triangles: expected an integer array"),
        (
            {"vertices": [[0, 0], [1, 0], [0, 1]], "triangles": [[0, 1, 2]]},
            r"shape.vertices: expected an array of shape \(N, 3\) with N >= 3, got shape \(3, 2\)",
        ),
        (
            {"primitive": "hexagon"},
            r"shape.primitive: expected one of 'square', 'circle', .*'tetrahedron', got 'hexagon'",
        ),
        ({"primitive": 3}, r"shape.primitive: expected one of .* got 3"),
        (
            {"primitive": "circle", "size": 1},
            r"shape.size: unknown parameter of 'circle'; expected one of 'radius', 'resolution'",
        ),
        ({"primitive": "circle", "radius": -1}, r"shape.radius: expected a positive number, got -1.0"),
        ({"primitive": "circle", "radius": "big"}, r"shape.radius: expected a positive number, got 'big'"),
        ({"primitive": "circle", "radius": True}, r"shape.radius: expected a positive number, got True"),
        ({"primitive": "circle", "resolution": 2}, r"shape.resolution: expected an integer >= 3, got 2"),
        ({"primitive": "circle", "resolution": 7.5}, r"shape.resolution: expected an integer >= 3, got 7.5"),
        ({"primitive": "ellipses", "count": 0}, r"shape.count: expected an integer >= 1, got 0"),
        (
            {"primitive": "ellipse", "radii": [1, 2, 3]},
            r"shape.radii: expected 2 positive numbers, got \[1.0, 2.0, 3.0\]",
        ),
        (
            {"primitive": "ellipsoid", "radii": [1, 0, 1]},
            r"shape.radii: expected 3 positive numbers, got \[1.0, 0.0, 1.0\]",
        ),
        ({"primitive": "box", "sizes": "abc"}, r"shape.sizes: expected 3 positive numbers, got 'abc'"),
    ],
)
def test_from_dict_errors_name_the_field(data, message):
    with pytest.raises(ValueError, match=message):
        Shape.from_dict(data)


def test_from_dict_uses_the_given_name():
    with pytest.raises(ValueError, match=r"^scene.object.triangles: expected integer indices below 8, got 8.$"):
        Shape.from_dict({"vertices": CUBE["vertices"], "triangles": [[0, 1, 8]]}, name="scene.object")


def test_constructor_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"`polylines\[0\]`: expected an array of shape \(N, 2\)"):
        Shape.from_polylines([[[0, 0]]])
    with pytest.raises(ValueError, match=r"`polylines`: expected a list of polylines"):
        Shape.from_polylines(5)
    with pytest.raises(ValueError, match=r"`triangles`: expected integer indices below 3, got 3"):
        Shape.from_mesh(np.eye(3), [[0, 1, 3]])
    with pytest.raises(ValueError, match=r"`vertices`: expected finite coordinates"):
        Shape.from_mesh([[0, 0, 0], [1, 0, 0], [0, np.inf, 0]], [[0, 1, 2]])
    with pytest.raises(ValueError, match=r"`name`: expected one of 'square'"):
        Shape.primitive("Square")
    with pytest.raises(ValueError, match=r"`radius`: unknown parameter of 'cube'; expected one of 'size'"):
        Shape.primitive("cube", radius=1)
    with pytest.raises(ValueError, match=r"`resolution`: expected an integer >= 3, got 2"):
        Shape.primitive("sphere", resolution=2)


# --- what sweeps and exports make of a shape (moved from test_export) ---------------------


def test_mesh_and_profile():
    k = Shape.primitive("letter_k")
    vertices, triangles = k.mesh()
    segments = sum(len(line) - 1 for line in k.polylines)
    assert vertices.shape == (4 * segments, 3) and triangles.shape == (2 * segments, 3) and np.all(vertices[:, 2] == 0)
    corners = vertices[triangles]
    area_z = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])[:, 2]
    assert np.all(area_z > 0)  # counter-clockwise from +z
    profile = k.profile()
    assert profile.degree == 1 and not profile.rational
    np.testing.assert_allclose(profile(np.array(profile.domain)), k.polylines[0][[0, -1]])
    ellipsoid = Shape.primitive("ellipsoid", radii=(0.8, 0.5, 0.3))
    equator = ellipsoid.profile()(np.linspace(0, 1, 50))
    np.testing.assert_allclose((equator[:, 0] / 0.8) ** 2 + (equator[:, 1] / 0.5) ** 2, 1.0, atol=1e-12)
    np.testing.assert_allclose(equator[:, 2], 0.0, atol=1e-15)


def test_mesh_of_a_3d_shape_is_a_writable_copy():
    cube = Shape.primitive("cube")
    vertices, triangles = cube.mesh(width=123.0)  # the width is for strips only
    np.testing.assert_array_equal(vertices, cube.vertices)
    np.testing.assert_array_equal(triangles, cube.triangles)
    vertices[0] = 7.0
    assert cube.vertices[0, 0] != 7.0 and triangles.dtype == np.int64


def test_strip_width_and_degenerate_profile():
    line = Shape.from_polylines([[[0, 0], [2, 0]]])
    vertices, _ = line.mesh(width=0.5)
    np.testing.assert_allclose(np.ptp(vertices[:, 1]), 0.5)
    default, _ = line.mesh()
    np.testing.assert_allclose(np.ptp(default[:, 1]), 0.02 * 2.0)
    for bad in (0, -1.0, np.nan, "wide"):
        with pytest.raises(ValueError, match="`width`"):
            line.mesh(width=bad)
    with pytest.raises(ValueError, match="fewer than two distinct points"):
        Shape.from_polylines([[[1, 1], [1, 1]], [[0, 0], [1, 0]]]).profile()


def test_trajectory_points_are_spread_over_the_points():
    ring = Shape.primitive("ellipses")
    points = ring.points()
    chosen = ring.trajectory_points()
    assert len(points) == 256 and chosen.shape == (64, 2)
    np.testing.assert_array_equal(chosen[[0, -1]], points[[0, -1]])
    assert {tuple(p) for p in chosen} <= {tuple(p) for p in points}
    np.testing.assert_array_equal(Shape.primitive("cube").trajectory_points(100), Shape.primitive("cube").points())
    with pytest.raises(ValueError, match="`limit`"):
        ring.trajectory_points(0)


def test_unknown_names_suggest_the_closest_known_one():
    with pytest.raises(ValueError, match=r"`name`: expected one of .*, got 'Square' \(did you mean 'square'\?\)\.$"):
        Shape.primitive("Square")
    with pytest.raises(
        ValueError, match=r"^shape\.raduis: unknown parameter of 'circle'; .* \(did you mean 'radius'\?\)\.$"
    ):
        Shape.from_dict({"primitive": "circle", "raduis": 1})
    with pytest.raises(
        ValueError, match=r"^shape: expected a field .*, got 'polyline' \(did you mean 'polylines'\?\)\.$"
    ):
        Shape.from_dict({"polyline": [[[0, 0], [1, 1]]]})


def test_from_dict_may_ignore_unknown_fields_but_not_mixed_forms():
    line = [[[0, 0], [1, 1]]]
    assert Shape.from_dict({"polylines": line, "colour": "red"}, allow_unknown_fields=True) == Shape.from_polylines(
        line
    )
    assert Shape.from_dict({"primitive": "circle", "raduis": 1}, allow_unknown_fields=True) == Shape.primitive("circle")
    mesh = {**CUBE, "name": "x"}
    assert Shape.from_dict(mesh, allow_unknown_fields=True) == Shape.from_dict(CUBE)
    with pytest.raises(ValueError, match=r"unexpected field 'vertices' beside 'polylines'"):
        Shape.from_dict({"polylines": line, "vertices": CUBE["vertices"]}, allow_unknown_fields=True)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"polylines": [[[0, 0], [1, True]]]}, r"shape\.polylines\[0\]\[1\]\[1\]: expected a real number, got True"),
        ({"polylines": [[[0, 0], [1, 2j]]]}, r"shape\.polylines\[0\]\[1\]\[1\]: expected a real number, got 2j"),
        ({"polylines": [[[0, 0], [1, 10**400]]]}, r"polylines\[0\]\[1\]\[1\]: .* got an integer of 401 digits"),
        (
            {"vertices": CUBE["vertices"], "triangles": [[0, True, 2]]},
            r"shape\.triangles\[0\]\[1\]: expected an integer, got True",
        ),
        (
            {"primitive": "circle", "radius": 10**400},
            r"shape\.radius: expected a positive number, got an integer of 401",
        ),
        ({"primitive": "circle", "resolution": True}, r"shape\.resolution: expected an integer >= 3, got True"),
        (
            {"primitive": "ellipse", "radii": [1, "2"]},
            r"shape\.radii\[1\]: expected a real number, got '2' \(a string\)",
        ),
    ],
)
def test_from_dict_refuses_what_numpy_would_coerce(data, message):
    with pytest.raises(ValueError, match=message):
        Shape.from_dict(data)


def test_from_dict_names_the_file_given_a_where():
    from affmotion._validation import Where
    from affmotion.errors import FileFormatError

    where = Where.file("keys.json").field("shape")
    with pytest.raises(
        FileFormatError, match=r"^keys\.json: shape\.triangles: expected integer indices below 8, got 8\.$"
    ):
        Shape.from_dict({"vertices": CUBE["vertices"], "triangles": [[0, 1, 8]]}, name=where)


def test_primitive_parameters_accept_integral_floats_and_arrays():
    assert Shape.primitive("circle", resolution=8.0) == Shape.primitive("circle", resolution=8)
    assert Shape.primitive("ellipse", radii=np.array([0.5, 0.2])).to_dict() == {
        "primitive": "ellipse",
        "radii": [0.5, 0.2],
        "resolution": 64,
    }
