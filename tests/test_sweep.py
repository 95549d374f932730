"""Sweep surfaces S(u, t) = v(t) + A(t) C(u) (math.md §10)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from affmotion import AffineSplineMotion
from affmotion.model.sweep import NurbsCurve, SweepSurface, as_profile, sweep

# --- helpers: random data and independent references ---------------------------------------


def clamped_knots(rng: np.random.Generator, n: int, degree: int, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    inner = np.sort(rng.uniform(lo, hi, n - degree - 1))
    return np.r_[np.full(degree + 1, lo), inner, np.full(degree + 1, hi)]


def random_motion(
    rng: np.random.Generator, dim: int = 3, degree: int = 3, n: int = 6, domain=(0.0, 2.0)
) -> AffineSplineMotion:
    coefficients = np.concatenate(
        [np.eye(dim) + 0.4 * rng.normal(size=(n, dim, dim)), rng.normal(size=(n, dim, 1))], axis=2
    )
    return AffineSplineMotion(clamped_knots(rng, n, degree, *domain), coefficients, degree)


def random_profile(rng: np.random.Generator, dim: int = 3, degree: int = 2, n: int = 7) -> BSpline:
    return BSpline(clamped_knots(rng, n, degree, -1.0, 3.0), rng.normal(size=(n, dim)), degree)


def random_nurbs(rng: np.random.Generator, dim: int = 3, degree: int = 2, n: int = 7) -> NurbsCurve:
    return NurbsCurve(
        rng.normal(size=(n, dim)), rng.uniform(0.2, 3.0, n), clamped_knots(rng, n, degree, 0.0, 5.0), degree
    )


def nurbs_reference(curve: NurbsCurve, u: np.ndarray) -> np.ndarray:
    """C(u) by SciPy on homogeneous coordinates: Σ w_j N_j c_j / Σ w_j N_j."""
    w = np.ones(curve.control_points.shape[0]) if curve.weights is None else curve.weights
    top = BSpline(curve.knots, curve.control_points * w[:, None], curve.degree)(u)
    return top / BSpline(curve.knots, w, curve.degree)(u)[..., None]


def surface_reference(surface: SweepSurface, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """S(u, t) from SciPy's design matrices: a naive dense tensor product."""
    bu = BSpline.design_matrix(u, surface.knots_u, surface.degree_u).toarray()
    bt = BSpline.design_matrix(t, surface.knots_t, surface.degree_t).toarray()
    w = np.ones(surface.control_points.shape[:2]) if surface.weights is None else surface.weights
    top = np.einsum("mi,mj,ijc->mc", bu, bt, surface.control_points * w[..., None])
    return top / np.einsum("mi,mj,ij->m", bu, bt, w)[:, None]


def uniform_in(domain: tuple[float, float], rng: np.random.Generator, size: int) -> np.ndarray:
    lo, hi = domain
    return np.r_[lo, hi, rng.uniform(lo, hi, size - 2)]


# --- the surface is the swept profile -----------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("degree_u", [1, 2, 3])
@pytest.mark.parametrize("degree_t", [1, 3, 5])
def test_bspline_profile_surface_equals_moved_profile(dim: int, degree_u: int, degree_t: int) -> None:
    rng = np.random.default_rng(100 * dim + 10 * degree_u + degree_t)
    motion = random_motion(rng, dim, degree_t, n=degree_t + 4)
    profile = random_profile(rng, dim, degree_u, n=degree_u + 5)
    surface = sweep(motion, profile)
    u = uniform_in(surface.domain_u, rng, 200)
    t = uniform_in(surface.domain_t, rng, 200)
    moved = motion.apply(profile(u), t)  # (m, m, d): every u at every t
    expected = moved[np.arange(u.size), np.arange(u.size)]  # the pairs (u_i, t_i)
    got = surface(u, t)
    assert got.shape == (u.size, dim)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))
    np.testing.assert_allclose(
        got, surface_reference(surface, u, t), rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max())
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_nurbs_profile_surface_equals_moved_profile(dim: int) -> None:
    rng = np.random.default_rng(7 + dim)
    motion = random_motion(rng, dim)
    profile = random_nurbs(rng, dim, degree=3, n=8)
    np.testing.assert_allclose(
        profile(np.linspace(0, 5, 31)), nurbs_reference(profile, np.linspace(0, 5, 31)), atol=1e-13
    )
    surface = sweep(motion, profile)
    assert surface.rational and surface.weights.shape == (8, motion.coefficients.shape[0])
    np.testing.assert_array_equal(
        surface.weights, np.repeat(profile.weights[:, None], motion.coefficients.shape[0], axis=1)
    )
    u = uniform_in(surface.domain_u, rng, 300)
    t = uniform_in(surface.domain_t, rng, 300)
    moved = motion.apply(profile(u), t)
    expected = moved[np.arange(u.size), np.arange(u.size)]
    scale = max(1.0, np.abs(expected).max())
    np.testing.assert_allclose(surface(u, t), expected, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(surface(u, t), surface_reference(surface, u, t), rtol=0, atol=1e-12 * scale)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dim=st.sampled_from([2, 3]),
    degree_u=st.integers(1, 4),
    degree_t=st.integers(1, 5),
    rational=st.booleans(),
)
def test_sweep_property(seed: int, dim: int, degree_u: int, degree_t: int, rational: bool) -> None:
    rng = np.random.default_rng(seed)
    motion = random_motion(rng, dim, degree_t, n=degree_t + 1 + int(rng.integers(0, 4)))
    n_u = degree_u + 1 + int(rng.integers(0, 4))
    profile = random_nurbs(rng, dim, degree_u, n_u) if rational else random_profile(rng, dim, degree_u, n_u)
    surface = sweep(motion, profile)
    u = uniform_in(surface.domain_u, rng, 50)
    t = uniform_in(surface.domain_t, rng, 50)
    moved = motion.apply(profile(u), t)
    expected = moved[np.arange(u.size), np.arange(u.size)]
    np.testing.assert_allclose(surface(u, t), expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))


def test_profile_as_tuple_and_bspline_match() -> None:
    rng = np.random.default_rng(3)
    motion = random_motion(rng)
    spline = random_profile(rng)
    from_spline = sweep(motion, spline)
    from_tuple = sweep(motion, (spline.c, None, spline.t, spline.k))
    assert from_spline.weights is None and not from_spline.rational
    np.testing.assert_array_equal(from_spline.control_points, from_tuple.control_points)
    np.testing.assert_array_equal(from_spline.knots_u, spline.t)
    np.testing.assert_array_equal(from_spline.knots_t, motion.knots)
    assert (from_spline.degree_u, from_spline.degree_t) == (spline.k, motion.degree)


def test_control_net_is_moved_profile_control_points() -> None:
    rng = np.random.default_rng(4)
    motion = random_motion(rng)
    profile = random_nurbs(rng)
    net = sweep(motion, profile).control_points
    for k, c in enumerate(motion.coefficients):  # naive loop reference: v_k + A_k c_j
        np.testing.assert_allclose(net[:, k], profile.control_points @ c[:, :3].T + c[:, 3], atol=1e-14)


def test_unclamped_profile_knots() -> None:
    rng = np.random.default_rng(5)
    knots = np.arange(10.0)  # uniform, not clamped: domain [knots[3], knots[6]]
    spline = BSpline(knots, rng.normal(size=(6, 3)), 3)
    motion = random_motion(rng)
    surface = sweep(motion, spline)
    assert surface.domain_u == (3.0, 6.0)
    u = uniform_in(surface.domain_u, rng, 40)
    t = uniform_in(surface.domain_t, rng, 40)
    expected = motion.apply(spline(u), t)[np.arange(40), np.arange(40)]
    np.testing.assert_allclose(surface(u, t), expected, atol=1e-12)


def test_motion_refinement_leaves_surface_unchanged() -> None:
    rng = np.random.default_rng(6)
    motion = random_motion(rng)
    profile = random_nurbs(rng)
    refined = motion.insert_knots([0.3, 1.1, 1.1]).elevate_degree(1)
    a, b = sweep(motion, profile), sweep(refined, profile)
    assert b.control_points.shape[1] > a.control_points.shape[1] and b.degree_t == a.degree_t + 1
    u = uniform_in(a.domain_u, rng, 100)
    t = uniform_in(a.domain_t, rng, 100)
    np.testing.assert_allclose(a(u, t), b(u, t), atol=1e-12)


def test_broadcasting_and_scalars() -> None:
    rng = np.random.default_rng(8)
    surface = sweep(random_motion(rng), random_profile(rng))
    u = np.linspace(*surface.domain_u, 4)[:, None]
    t = np.linspace(*surface.domain_t, 3)
    grid = surface(u, t)
    assert grid.shape == (4, 3, 3)
    assert surface(u[2, 0], t[1]).shape == (3,)
    np.testing.assert_array_equal(surface(u[2, 0], t[1]), grid[2, 1])
    with pytest.raises(ValueError, match="`u` and `t` to broadcast"):
        surface(np.zeros(3) + u[0, 0], np.zeros(4) + t[0])


# --- a circle, exactly --------------------------------------------------------------------


def test_circle_nurbs_is_exact() -> None:
    circle = NurbsCurve.circle(1.75, center=(0.5, -1.0))
    u = np.random.default_rng(9).uniform(0, 1, 500)
    np.testing.assert_allclose(np.linalg.norm(circle(u) - [0.5, -1.0], axis=1), 1.75, rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        circle(np.array([0.0, 0.25, 0.5, 0.75, 1.0])),
        [[2.25, -1], [0.5, 0.75], [-1.25, -1], [0.5, -2.75], [2.25, -1]],
        atol=1e-15,
    )


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_circle_under_rigid_motion_stays_on_cylinder() -> None:
    # A fixed rotation about the z axis with a translation along it: a rigid spline motion.
    # The circle around the axis sweeps the cylinder x² + y² = r², z in [0, 3].
    r = 1.3
    rot = rotation_z(0.7)
    heights = [0.0, 0.4, 2.5, 3.0]
    motion = AffineSplineMotion.bezier([np.c_[rot, [0, 0, h]] for h in heights])
    surface = sweep(motion, NurbsCurve.circle(r))
    rng = np.random.default_rng(10)
    u, t = rng.uniform(0, 1, 2000), rng.uniform(0, 1, 2000)
    p = surface(u, t)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[:, 2], motion.translation(t)[:, 2], atol=1e-12)


def test_circle_under_rotation_blend_has_the_predicted_radius() -> None:
    # Linear blend of the identity and a rotation by phi about z: in the xy-plane
    # A(t) = (1 - t) I + t R(phi) acts as multiplication by (1 - t) + t e^{i phi}, so a
    # circle of radius r around the axis stays a circle, of radius r |1 - t + t e^{i phi}|:
    # exactly r at the (rigid) keyframes t = 0, 1, smallest at t = 1/2.
    r, phi = 2.0, 1.9
    motion = AffineSplineMotion.bezier([np.eye(4)[:3], np.c_[rotation_z(phi), [0, 0, 0]]])
    surface = sweep(motion, NurbsCurve.circle(r, center=(0.0, 0.0, 0.5)))
    rng = np.random.default_rng(11)
    u = rng.uniform(0, 1, 1000)
    for t in (0.0, 1.0):
        p = surface(u, t)
        np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), r, rtol=0, atol=1e-12)
    t = rng.uniform(0, 1, 1000)
    p = surface(u, t)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), r * np.abs(1 - t + t * np.exp(1j * phi)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[:, 2], 0.5, atol=1e-15)


def test_planar_profile_is_lifted_for_a_spatial_motion() -> None:
    rng = np.random.default_rng(12)
    motion = random_motion(rng, 3)
    flat = NurbsCurve.circle(1.0)
    lifted = NurbsCurve.circle(1.0, center=(0.0, 0.0, 0.0))
    a, b = sweep(motion, flat), sweep(motion, lifted)
    np.testing.assert_array_equal(a.control_points, b.control_points)
    assert a.dim == 3


# --- meshes -------------------------------------------------------------------------------


def test_mesh_vertices_are_surface_points_on_the_grid() -> None:
    rng = np.random.default_rng(13)
    surface = sweep(random_motion(rng), random_nurbs(rng))
    vertices, triangles = surface.mesh(7, 5)
    assert vertices.shape == (35, 3) and triangles.shape == (2 * 6 * 4, 3)
    assert triangles.dtype.kind == "i" and triangles.min() == 0 and triangles.max() == 34
    u = np.linspace(*surface.domain_u, 7)
    t = np.linspace(*surface.domain_t, 5)
    np.testing.assert_array_equal(vertices.reshape(7, 5, 3), surface(u[:, None], t[None, :]))


def test_mesh_orientation_is_consistent() -> None:
    rng = np.random.default_rng(14)
    surface = sweep(random_motion(rng), random_profile(rng))
    _vertices, triangles = surface.mesh(9, 8)
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == len(edges)  # no directed edge twice: orientations agree
    undirected, counts = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    assert counts.max() == 2
    for a, b in undirected[counts == 2].tolist():  # an inner edge is run through both ways
        assert (a, b) in directed and (b, a) in directed


def test_mesh_normals_follow_su_cross_st() -> None:
    # The cylinder of a rigid lift: ∂S/∂u × ∂S/∂t points outwards (the circle runs
    # counter-clockwise, the lift goes up), so every triangle faces outwards.
    motion = AffineSplineMotion.bezier([np.eye(4)[:3], np.c_[np.eye(3), [0, 0, 2]]])
    vertices, triangles = sweep(motion, NurbsCurve.circle(1.0)).mesh(33, 4)
    corners = vertices[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    centres = corners.mean(axis=1)
    outward = np.einsum("ij,ij->i", normals[:, :2], centres[:, :2])
    assert np.all(outward > 0)


def test_mesh_of_planar_surface_is_lifted() -> None:
    rng = np.random.default_rng(15)
    vertices, _ = sweep(random_motion(rng, 2), random_profile(rng, 2)).mesh(4, 4)
    assert vertices.shape == (16, 3) and np.all(vertices[:, 2] == 0)


# --- validation and immutability -----------------------------------------------------------


def test_dimension_mismatch_names_both() -> None:
    rng = np.random.default_rng(16)
    with pytest.raises(ValueError, match=r"`profile` has points of dimension 3 but the `motion` acts in dimension 2"):
        sweep(random_motion(rng, 2), random_profile(rng, 3))


def test_bad_inputs() -> None:
    rng = np.random.default_rng(17)
    motion = random_motion(rng)
    with pytest.raises(ValueError, match="`profile` to be a scipy.interpolate.BSpline"):
        sweep(motion, "circle")
    with pytest.raises(ValueError, match="`motion` to be an AffineSplineMotion"):
        sweep(None, NurbsCurve.circle())
    with pytest.raises(ValueError, match="coefficients to have shape"):
        sweep(motion, BSpline(np.r_[0, 0, 1, 1.0], np.array([0.0, 1.0]), 1))
    with pytest.raises(ValueError, match="positive `weights`"):
        NurbsCurve(np.zeros((3, 2)), [1.0, 0.0, 1.0], [0, 0, 0, 1, 1, 1], 2)
    with pytest.raises(ValueError, match=r"`knots` to have n \+ degree \+ 1 = 6"):
        NurbsCurve(np.zeros((3, 2)), None, [0, 0, 1, 1], 2)
    with pytest.raises(ValueError, match="`knots` to be non-decreasing"):
        NurbsCurve(np.zeros((3, 2)), None, [0, 0, 0, 1, 0.5, 1], 2)
    with pytest.raises(ValueError, match="`weights` to have shape"):
        NurbsCurve(np.zeros((3, 2)), [1.0, 1.0], [0, 0, 0, 1, 1, 1], 2)
    with pytest.raises(ValueError, match="`radius`"):
        NurbsCurve.circle(-1.0)
    with pytest.raises(ValueError, match="`knots_t`"):
        SweepSurface(np.zeros((2, 2, 3)), None, [0, 0, 1, 1], [0, 0, 1], 1, 1)
    with pytest.raises(ValueError, match=r"`weights` to have shape \(2, 2\)"):
        SweepSurface(np.zeros((2, 2, 3)), np.ones(2), [0, 0, 1, 1], [0, 0, 1, 1], 1, 1)


def test_parameters_outside_the_domains() -> None:
    rng = np.random.default_rng(18)
    surface = sweep(random_motion(rng), random_profile(rng))
    lo_u, hi_u = surface.domain_u
    with pytest.raises(ValueError, match="`u` inside the domain"):
        surface(hi_u + 0.1, 0.5)
    with pytest.raises(ValueError, match="`t` inside the domain"):
        surface(lo_u, -0.5)
    with pytest.raises(ValueError, match="`u` inside the domain"):
        NurbsCurve.circle()(1.5)
    with pytest.raises(ValueError, match="`nu`"):
        surface.mesh(1, 4)


def test_objects_are_immutable() -> None:
    rng = np.random.default_rng(19)
    surface = sweep(random_motion(rng), random_nurbs(rng))
    curve = as_profile(random_profile(rng))
    for obj in (surface, curve):
        with pytest.raises(AttributeError, match="immutable"):
            obj.degree = 4  # type: ignore[misc]
    for array in (
        surface.control_points,
        surface.weights,
        surface.knots_u,
        surface.knots_t,
        curve.control_points,
        curve.knots,
    ):
        with pytest.raises(ValueError):
            array[0] = 1.0
    assert "SweepSurface (degree_u=2, degree_t=3" in repr(surface)


def test_input_arrays_are_copied() -> None:
    rng = np.random.default_rng(20)
    points, weights, knots = rng.normal(size=(4, 2)), np.ones(4), np.r_[0, 0, 0, 0.5, 1, 1, 1.0]
    curve = NurbsCurve(points, weights, knots, 2)
    before = curve(0.3)
    points[:] = 0
    weights[:] = 5
    knots[3] = 0.9
    np.testing.assert_array_equal(curve(0.3), before)
