"""Sweep surfaces: a profile curve carried along by an affine spline motion (``docs/math.md`` §10).

For a profile ``C(u) = Σ_j R_j(u) c_j`` — a B-spline, or a NURBS with weights
``w_j`` and rational basis ``R_j = w_j N_j / Σ_i w_i N_i`` — and a motion
``[A(t) | v(t)] = Σ_k M_k(t) [A_k | v_k]`` the swept surface

    S(u, t) = v(t) + A(t) C(u)
            = Σ_j Σ_k w_j N_j(u) M_k(t) (v_k + A_k c_j) / Σ_j w_j N_j(u)

is a tensor-product B-spline (NURBS) surface: control net ``v_k + A_k c_j``,
weights ``w_j`` (constant in t, because ``Σ_k M_k = 1``), degree (profile
degree, motion degree) and the two knot vectors. It is exact: a CAD tool
reading the net evaluates the very same surface.

A planar profile under a spatial motion is lifted to the plane z = 0;
otherwise the profile's dimension must be the motion's.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
.. [2] L. Piegl, W. Tiller, *The NURBS Book*, 2nd ed., Springer, 1997.
   https://doi.org/10.1007/978-3-642-59223-2
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline

from .._kernel import bspline as _bspline
from .._validation import check_array, check_in_domain, check_positive_int
from ..errors import InputError
from .motion import AffineSplineMotion

__all__ = ["NurbsCurve", "SweepSurface", "as_profile", "sweep"]


# --- kernel: pure array functions, no validation -------------------------------------------


def _basis(knots: np.ndarray, degree: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (m, degree+1) and values (m, degree+1) of the nonzero B-splines at each x."""
    spans = _bspline.find_spans(knots, degree, x)
    values = _bspline.basis_derivatives(knots, degree, x, spans, 0)[:, 0, :]
    return spans[:, None] - degree + np.arange(degree + 1), values


def _homogeneous(points: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
    """(..., d) points and (...) weights to (..., d+1) homogeneous points (w x, w)."""
    if weights is None:
        return np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1)
    return np.concatenate([points * weights[..., None], weights[..., None]], axis=-1)


def _evaluate_curve(knots: np.ndarray, degree: int, net: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Points (m, d) of the curve with homogeneous control points ``net`` (n, d+1) at x (m,)."""
    index, values = _basis(knots, degree, x)
    h = np.einsum("mi,mic->mc", values, net[index])
    return h[:, :-1] / h[:, -1:]


def _evaluate_surface(
    knots_u: np.ndarray,
    degree_u: int,
    knots_t: np.ndarray,
    degree_t: int,
    net: np.ndarray,
    u: np.ndarray,
    t: np.ndarray,
) -> np.ndarray:
    """Points (m, d) of the surface with homogeneous net (n_u, n_t, d+1) at the pairs (u, t), each (m,)."""
    iu, bu = _basis(knots_u, degree_u, u)
    it, bt = _basis(knots_t, degree_t, t)
    h = np.einsum("mi,mj,mijc->mc", bu, bt, net[iu[:, :, None], it[:, None, :]])
    return h[:, :-1] / h[:, -1:]


def _grid_triangles(nu: int, nt: int) -> np.ndarray:
    """Triangles (2 (nu-1)(nt-1), 3) of a nu × nt grid of vertices numbered i * nt + j.

    Each quad (i, j) becomes (i, j) → (i+1, j) → (i+1, j+1) and (i, j) → (i+1, j+1) → (i, j+1):
    counter-clockwise seen from the side ∂/∂u × ∂/∂t points to.
    """
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nt - 1), indexing="ij")
    a = (i * nt + j).ravel()
    b, c, d = a + nt, a + nt + 1, a + 1
    return np.stack([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)], axis=1).reshape(-1, 3)


def _lift(points: np.ndarray, dim: int) -> np.ndarray:
    """Pad points (..., d) with zeros to (..., dim)."""
    extra = dim - points.shape[-1]
    if extra <= 0:
        return points
    return np.concatenate([points, np.zeros(points.shape[:-1] + (extra,))], axis=-1)


def _check_knots(knots: ArrayLike, degree: int, count: int, name: str) -> np.ndarray:
    t = check_array(knots, name, ndim=1)
    if t.size != count + degree + 1:
        raise InputError(
            f"Expected `{name}` to have n + degree + 1 = {count + degree + 1} entries for {count} control points "
            f"of degree {degree}, got {t.size}."
        )
    if np.any(np.diff(t) < 0):
        raise InputError(f"Expected `{name}` to be non-decreasing.")
    if not t[degree] < t[count]:
        raise InputError(f"Expected `{name}` to span a domain [knots[degree], knots[n]] of positive length.")
    return t


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


# --- NURBS profile curves -----------------------------------------------------------------


class NurbsCurve:
    """An immutable NURBS (or, without weights, B-spline) curve.

    ``C(u) = Σ_j w_j N_j(u) c_j / Σ_j w_j N_j(u)`` with B-splines ``N_j`` of
    the given degree over the knot vector, on the domain
    ``[knots[degree], knots[n]]``.

    Parameters
    ----------
    control_points : array-like, shape (n, d)
        Euclidean control points ``c_j`` (not multiplied by the weights).
    weights : array-like, shape (n,), or None
        Positive weights ``w_j``; None for a polynomial B-spline curve.
    knots : array-like, shape (n + degree + 1,)
        Non-decreasing; need not be clamped.
    degree : int
        Polynomial degree >= 1.

    Raises
    ------
    InputError
        On shapes that do not fit, decreasing knots, an empty domain, or
        weights that are not positive.

    See Also
    --------
    sweep : carry a profile curve along a motion.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion.model.sweep import NurbsCurve
    >>> circle = NurbsCurve.circle(2.0)
    >>> circle
    <NurbsCurve (degree=2, dim=2, control_points=9, rational=True)>
    >>> points = circle(np.linspace(0.0, 1.0, 7))
    >>> np.linalg.norm(points, axis=1).round(12)
    array([2., 2., 2., 2., 2., 2., 2.])
    """

    __slots__ = ("_control_points", "_degree", "_knots", "_weights")

    def __init__(self, control_points: ArrayLike, weights: ArrayLike | None, knots: ArrayLike, degree: int) -> None:
        p = check_positive_int(degree, "degree", minimum=1)
        c = check_array(control_points, "control_points", ndim=2)
        n, d = c.shape
        if d < 1 or n < p + 1:
            raise InputError(
                f"Expected `control_points` to have shape (n, d) with n >= degree + 1 = {p + 1}, got {c.shape}."
            )
        w = None
        if weights is not None:
            w = check_array(weights, "weights", shape=(n,))
            if np.any(w <= 0):
                raise InputError(f"Expected positive `weights`, got a minimum of {np.min(w)!r}.")
        t = _check_knots(knots, p, n, "knots")
        self._init(c, w, t, p)

    def _init(self, c: np.ndarray, w: np.ndarray | None, t: np.ndarray, p: int) -> None:
        object.__setattr__(self, "_control_points", _frozen(c))
        object.__setattr__(self, "_weights", None if w is None else _frozen(w))
        object.__setattr__(self, "_knots", _frozen(t))
        object.__setattr__(self, "_degree", int(p))

    @classmethod
    def construct_fast(
        cls, control_points: np.ndarray, weights: np.ndarray | None, knots: np.ndarray, degree: int
    ) -> NurbsCurve:
        """Build a curve without validation, for internal calls on checked data."""
        self = cls.__new__(cls)
        self._init(control_points, weights, knots, degree)
        return self

    @classmethod
    def from_bspline(cls, spline: BSpline) -> NurbsCurve:
        """The (non-rational) curve of a SciPy spline with coefficients of shape (n, d).

        Raises
        ------
        InputError
            For scalar splines or coefficients of more than two axes.
        """
        if not isinstance(spline, BSpline):
            raise InputError(f"Expected a scipy.interpolate.BSpline, got {type(spline).__name__}.")
        t, c, k = np.asarray(spline.t, dtype=float), np.asarray(spline.c, dtype=float), int(spline.k)
        n = t.size - k - 1
        if c.ndim != 2:
            raise InputError(
                f"Expected the profile spline's coefficients to have shape (n, d) of points, got {c.shape}."
            )
        return cls(c[:n], None, t, k)

    @classmethod
    def circle(cls, radius: float = 1.0, center: ArrayLike = (0.0, 0.0)) -> NurbsCurve:
        """The exact full circle as a rational quadratic NURBS (9 control points, 4 arcs).

        Parameters
        ----------
        radius : float, default 1
        center : array-like, shape (2,) or (3,), default (0, 0)
            In 3D the circle lies in the plane z = center[2], parallel to xy.

        Returns
        -------
        NurbsCurve
            Degree 2, knots (0, 0, 0, ¼, ¼, ½, ½, ¾, ¾, 1, 1, 1), weights 1 and
            √2/2 alternating, starting at ``center + (radius, 0)`` and going
            counter-clockwise. The parameter is not proportional to the angle.
        """
        r = float(radius)
        if not (np.isfinite(r) and r > 0):
            raise InputError(f"Expected a positive `radius`, got {radius!r}.")
        m = check_array(center, "center", ndim=1)
        if m.size not in (2, 3):
            raise InputError(f"Expected `center` to have shape (2,) or (3,), got {m.shape}.")
        square = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]], dtype=float)
        points = _lift(r * square, m.size) + m
        weights = np.tile([1.0, np.sqrt(0.5)], 5)[:9]
        knots = np.array([0, 0, 0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 1, 1, 1], dtype=float)
        return cls.construct_fast(points, weights, knots, 2)

    # --- properties ---------------------------------------------------------------------

    @property
    def control_points(self) -> np.ndarray:
        """ndarray, shape (n, d): the Euclidean control points (read-only)."""
        return self._control_points

    @property
    def weights(self) -> np.ndarray | None:
        """ndarray, shape (n,), or None: the weights of a rational curve (read-only)."""
        return self._weights

    @property
    def knots(self) -> np.ndarray:
        """ndarray, shape (n + degree + 1,): the knot vector (read-only)."""
        return self._knots

    @property
    def degree(self) -> int:
        """int: the polynomial degree."""
        return self._degree

    @property
    def dim(self) -> int:
        """int: the dimension of the control points."""
        return self._control_points.shape[1]

    @property
    def rational(self) -> bool:
        """bool: whether the curve has weights."""
        return self._weights is not None

    @property
    def domain(self) -> tuple[float, float]:
        """(float, float): ``(knots[degree], knots[n])``."""
        n = self._control_points.shape[0]
        return float(self._knots[self._degree]), float(self._knots[n])

    def __call__(self, u: ArrayLike) -> np.ndarray:
        """Points of the curve.

        Parameters
        ----------
        u : array-like, shape (...)
            Parameters inside the domain.

        Returns
        -------
        points : ndarray, shape (..., d)
        """
        x = check_in_domain(u, self.domain, "u")
        net = _homogeneous(self._control_points, self._weights)
        return _evaluate_curve(self._knots, self._degree, net, x.ravel()).reshape(x.shape + (self.dim,))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable.")

    def __repr__(self) -> str:
        return (
            f"<NurbsCurve (degree={self._degree}, dim={self.dim}, "
            f"control_points={self._control_points.shape[0]}, rational={self.rational})>"
        )


def as_profile(profile: Any) -> NurbsCurve:
    """A profile given as a BSpline, a NurbsCurve or a tuple (control_points, weights, knots, degree).

    Raises
    ------
    InputError
        For anything else; for a tuple, as :class:`NurbsCurve` does.
    """
    if isinstance(profile, NurbsCurve):
        return profile
    if isinstance(profile, BSpline):
        return NurbsCurve.from_bspline(profile)
    if isinstance(profile, (tuple, list)) and len(profile) == 4:
        return NurbsCurve(*profile)
    raise InputError(
        "Expected `profile` to be a scipy.interpolate.BSpline, a NurbsCurve or a tuple "
        f"(control_points, weights, knots, degree), got {type(profile).__name__}."
    )


# --- the surface --------------------------------------------------------------------------


class SweepSurface:
    """An immutable tensor-product B-spline or NURBS surface S(u, t).

    ``S(u, t) = Σ_j Σ_k w_j N_j(u) M_k(t) P_jk / Σ_j Σ_k w_j N_j(u) M_k(t)``
    with B-splines ``N_j`` (degree_u, knots_u) and ``M_k`` (degree_t, knots_t).
    :func:`sweep` makes one from a motion and a profile; the constructor
    takes the data directly.

    Parameters
    ----------
    control_points : array-like, shape (n_u, n_t, d)
        Euclidean control net ``P_jk``.
    weights : array-like, shape (n_u, n_t), or None
        Positive weights; None for a polynomial surface.
    knots_u : array-like, shape (n_u + degree_u + 1,)
    knots_t : array-like, shape (n_t + degree_t + 1,)
    degree_u, degree_t : int
        Degrees >= 1.

    Raises
    ------
    InputError
        On shapes that do not fit, decreasing knots, empty domains or
        weights that are not positive.

    See Also
    --------
    sweep

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.interpolate import BSpline
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.model.sweep import sweep
    >>> lift = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 2]])   # x ↦ x + (0, 0, 2)
    >>> motion = AffineSplineMotion.bezier([np.eye(4)[:3], lift])
    >>> segment = BSpline([0, 0, 1, 1], [[0.0, 0, 0], [1, 0, 0]], 1)
    >>> surface = sweep(motion, segment)
    >>> surface
    <SweepSurface (degree_u=1, degree_t=1, control_points=(2, 2), dim=3, rational=False)>
    >>> surface(0.5, 0.25)
    array([0.5, 0. , 0.5])
    >>> vertices, triangles = surface.mesh(3, 2)
    >>> vertices.shape, triangles.shape
    ((6, 3), (4, 3))
    """

    __slots__ = ("_control_points", "_degree_t", "_degree_u", "_knots_t", "_knots_u", "_weights")

    def __init__(
        self,
        control_points: ArrayLike,
        weights: ArrayLike | None,
        knots_u: ArrayLike,
        knots_t: ArrayLike,
        degree_u: int,
        degree_t: int,
    ) -> None:
        p = check_positive_int(degree_u, "degree_u", minimum=1)
        q = check_positive_int(degree_t, "degree_t", minimum=1)
        c = check_array(control_points, "control_points", ndim=3)
        n_u, n_t, d = c.shape
        if d < 1 or n_u < p + 1 or n_t < q + 1:
            raise InputError(
                f"Expected `control_points` to have shape (n_u, n_t, d) with n_u >= degree_u + 1 = {p + 1} "
                f"and n_t >= degree_t + 1 = {q + 1}, got {c.shape}."
            )
        w = None
        if weights is not None:
            w = check_array(weights, "weights", shape=(n_u, n_t))
            if np.any(w <= 0):
                raise InputError(f"Expected positive `weights`, got a minimum of {np.min(w)!r}.")
        tu = _check_knots(knots_u, p, n_u, "knots_u")
        tt = _check_knots(knots_t, q, n_t, "knots_t")
        self._init(c, w, tu, tt, p, q)

    def _init(self, c: np.ndarray, w: np.ndarray | None, tu: np.ndarray, tt: np.ndarray, p: int, q: int) -> None:
        for name, value in (
            ("_control_points", _frozen(c)),
            ("_weights", None if w is None else _frozen(w)),
            ("_knots_u", _frozen(tu)),
            ("_knots_t", _frozen(tt)),
            ("_degree_u", int(p)),
            ("_degree_t", int(q)),
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def construct_fast(
        cls,
        control_points: np.ndarray,
        weights: np.ndarray | None,
        knots_u: np.ndarray,
        knots_t: np.ndarray,
        degree_u: int,
        degree_t: int,
    ) -> SweepSurface:
        """Build a surface without validation, for internal calls on checked data."""
        self = cls.__new__(cls)
        self._init(control_points, weights, knots_u, knots_t, degree_u, degree_t)
        return self

    # --- properties ---------------------------------------------------------------------

    @property
    def control_points(self) -> np.ndarray:
        """ndarray, shape (n_u, n_t, d): the Euclidean control net (read-only)."""
        return self._control_points

    @property
    def weights(self) -> np.ndarray | None:
        """ndarray, shape (n_u, n_t), or None: the weights of a rational surface (read-only)."""
        return self._weights

    @property
    def knots_u(self) -> np.ndarray:
        """ndarray, shape (n_u + degree_u + 1,): the knot vector in u (the profile's)."""
        return self._knots_u

    @property
    def knots_t(self) -> np.ndarray:
        """ndarray, shape (n_t + degree_t + 1,): the knot vector in t (the motion's)."""
        return self._knots_t

    @property
    def degree_u(self) -> int:
        """int: the degree in u."""
        return self._degree_u

    @property
    def degree_t(self) -> int:
        """int: the degree in t."""
        return self._degree_t

    @property
    def dim(self) -> int:
        """int: the dimension d of the points."""
        return self._control_points.shape[2]

    @property
    def rational(self) -> bool:
        """bool: whether the surface has weights."""
        return self._weights is not None

    @property
    def domain_u(self) -> tuple[float, float]:
        """(float, float): ``(knots_u[degree_u], knots_u[n_u])``."""
        return float(self._knots_u[self._degree_u]), float(self._knots_u[self._control_points.shape[0]])

    @property
    def domain_t(self) -> tuple[float, float]:
        """(float, float): ``(knots_t[degree_t], knots_t[n_t])``."""
        return float(self._knots_t[self._degree_t]), float(self._knots_t[self._control_points.shape[1]])

    # --- evaluation ---------------------------------------------------------------------

    def __call__(self, u: ArrayLike, t: ArrayLike) -> np.ndarray:
        """Points of the surface, evaluated from its control net.

        Parameters
        ----------
        u, t : array-like, broadcastable to a common shape (...)
            Parameters inside ``domain_u`` and ``domain_t``.

        Returns
        -------
        points : ndarray, shape (..., d)

        Raises
        ------
        InputError
            For parameters outside the domains or shapes that do not broadcast.
        """
        x = check_in_domain(u, self.domain_u, "u")
        y = check_in_domain(t, self.domain_t, "t")
        try:
            x, y = np.broadcast_arrays(x, y)
        except ValueError:
            raise InputError(
                f"Expected `u` and `t` to broadcast together, got shapes {x.shape} and {y.shape}."
            ) from None
        net = _homogeneous(self._control_points, self._weights)
        out = _evaluate_surface(self._knots_u, self._degree_u, self._knots_t, self._degree_t, net, x.ravel(), y.ravel())
        return out.reshape(x.shape + (self.dim,))

    def mesh(self, nu: int = 64, nt: int = 64) -> tuple[np.ndarray, np.ndarray]:
        """A triangle mesh on an even nu × nt grid of parameters (the domain's edges included).

        Parameters
        ----------
        nu, nt : int, default 64
            Grid points in u and in t, each >= 2.

        Returns
        -------
        vertices : ndarray, shape (nu * nt, 3)
            ``S(u_i, t_j)`` at row ``i * nt + j``; a planar surface is lifted
            to z = 0.
        triangles : ndarray of int, shape (2 (nu-1)(nt-1), 3)
            Two per grid cell, all oriented alike: counter-clockwise seen from
            the side the normal ∂S/∂u × ∂S/∂t points to, so every inner edge
            is run through once in each direction. Cells where the surface is
            degenerate give triangles of zero area; they are kept, so the
            numbering stays that of the grid.
        """
        nu = check_positive_int(nu, "nu", minimum=2)
        nt = check_positive_int(nt, "nt", minimum=2)
        u = np.linspace(*self.domain_u, nu)
        t = np.linspace(*self.domain_t, nt)
        net = _homogeneous(self._control_points, self._weights)
        uu, tt = np.meshgrid(u, t, indexing="ij")
        points = _evaluate_surface(
            self._knots_u, self._degree_u, self._knots_t, self._degree_t, net, uu.ravel(), tt.ravel()
        )
        return _lift(points, 3), _grid_triangles(nu, nt)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable.")

    def __repr__(self) -> str:
        n_u, n_t, d = self._control_points.shape
        return (
            f"<SweepSurface (degree_u={self._degree_u}, degree_t={self._degree_t}, control_points=({n_u}, {n_t}), "
            f"dim={d}, rational={self.rational})>"
        )


def sweep(motion: AffineSplineMotion, profile: Any) -> SweepSurface:
    """The exact surface swept by a profile curve under an affine spline motion.

    ``S(u, t) = v(t) + A(t) C(u)``: control net ``v_k + A_k c_j``, the
    profile's weights ``w_j`` in u (the same for every k), degree (profile
    degree, motion degree), knots (profile's, motion's) — see the module
    docstring for why this is exact.

    Parameters
    ----------
    motion : AffineSplineMotion
        In R^d.
    profile : scipy.interpolate.BSpline, NurbsCurve, or tuple
        A B-spline curve with coefficients (n, d') or a NURBS, also given as a
        tuple ``(control_points, weights, knots, degree)``. A planar profile
        (d' = 2) under a spatial motion (d = 3) is lifted to z = 0; otherwise
        d' must equal d.

    Returns
    -------
    SweepSurface
        With ``control_points`` (n_u, n_t, d) and ``weights`` (n_u, n_t) for
        a rational profile (None otherwise).

    Raises
    ------
    InputError
        For a profile of another dimension than the motion's (other than a
        planar profile in space), or a profile that is not a curve.

    Examples
    --------
    A circle of radius 1 shifted along z sweeps a cylinder:

    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.model.sweep import NurbsCurve, sweep
    >>> up = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3]])
    >>> cylinder = sweep(AffineSplineMotion.bezier([np.eye(4)[:3], up]), NurbsCurve.circle(1.0))
    >>> cylinder.control_points.shape, cylinder.weights.shape
    ((9, 2, 3), (9, 2))
    >>> p = cylinder(np.linspace(0, 1, 5), 0.5)
    >>> np.hypot(p[:, 0], p[:, 1]).round(12), p[:, 2]
    (array([1., 1., 1., 1., 1.]), array([1.5, 1.5, 1.5, 1.5, 1.5]))
    """
    if not isinstance(motion, AffineSplineMotion):
        raise InputError(f"Expected `motion` to be an AffineSplineMotion, got {type(motion).__name__}.")
    curve = as_profile(profile)
    d, dp = motion.dim, curve.dim
    if dp != d and not (dp == 2 and d == 3):
        raise InputError(
            f"The `profile` has points of dimension {dp} but the `motion` acts in dimension {d}: "
            "give a profile of the motion's dimension (or a planar one for a spatial motion, lifted to z = 0)."
        )
    c = _lift(curve.control_points, d)
    coefficients = motion.coefficients
    net = np.einsum("kab,jb->jka", coefficients[..., :-1], c) + coefficients[None, :, :, -1]
    weights = None
    if curve.weights is not None:
        weights = np.repeat(curve.weights[:, None], coefficients.shape[0], axis=1)
    return SweepSurface.construct_fast(net, weights, curve.knots, motion.knots, curve.degree, motion.degree)
