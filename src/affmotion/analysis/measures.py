"""How much a motion distorts the moving object (``docs/math.md`` §4, §9).

Every function here takes any object with the package's motion protocol
(:class:`~affmotion.Motion`): ``linear(t, nu)`` of shape (..., d, d),
``translation(t, nu)``, ``domain``, ``dim`` and evaluation by calling,
``motion(t, nu)`` — :class:`~affmotion.AffineSplineMotion`, the
:mod:`~affmotion.analysis.baselines`, :func:`~affmotion.rigidify`'s rigid motions, or
a user's own.

- :func:`gram`: the inner products ``g_ij(t) = q_iᵀ A(t)ᵀ A(t) q_j`` (and their
  derivatives) that the paper plots;
- :func:`rigidity`: R and R* (eq. 12, 13), exactly for spline motions and by
  adaptive Gauss–Kronrod quadrature of the analytic derivatives otherwise;
- :func:`angular_velocity`, :func:`angular_acceleration`: ω and ω̇ of any
  motion's rigid projection (:func:`~affmotion.rigidify`), and
  :func:`angular_acceleration_energy` ∫ |ω̇|² dt; :func:`point_energy`
  Σ m_i ∫ |x_i''|² dt of test points, for any motion;
- :func:`report`: R, R*, and sampled measures of how far A(t) is from a
  rotation, in one dict.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from math import comb

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import IntegrationWarning

from .._kernel.affine import inner_products
from .._validation import check_array, check_choice, check_instance, check_motion, check_positive_int
from ..errors import InputError
from ..model.keyframes import Keyframes, interpolation_error
from ..model.motion import AffineSplineMotion, Motion
from ..model.rigid_projection import rigidify
from ..objectives.energy import Energy, unit_cube_corners
from ..objectives.rigidity import Rigidity

__all__ = [
    "REPORT_KEYS",
    "angular_acceleration",
    "angular_acceleration_energy",
    "angular_velocity",
    "gram",
    "integrate",
    "path_report",
    "point_energy",
    "report",
    "rigidity",
]

REPORT_KEYS = (
    "R",
    "R*",
    "orthogonality_error",
    "identity_deviation",
    "rotation_distance",
    "det_min",
    "det_max",
    "condition_max",
    "keyframe_error",
)
"""The keys of :func:`report`'s dict, in order."""


def _test_vectors(test_vectors: ArrayLike | None, dim: int) -> np.ndarray:
    if test_vectors is None:
        return np.eye(dim)
    q = check_array(test_vectors, "test_vectors", shape=(None, dim))
    if q.shape[0] == 0:
        raise InputError("Expected at least one test vector in `test_vectors`.")
    return q


def _breakpoints(motion: Motion) -> np.ndarray:
    """The domain split where the motion may be less smooth (its knots or keyframe parameters)."""
    lo, hi = (float(x) for x in motion.domain)
    points = getattr(motion, "breakpoints", None)
    inner = np.asarray(points, dtype=float).ravel() if points is not None else np.empty(0)
    inner = inner[np.isfinite(inner) & (inner > lo) & (inner < hi)]
    return np.unique(np.concatenate([[lo, hi], inner]))


def gram(motion: Motion, t: ArrayLike, test_vectors: ArrayLike | None = None, *, nu: int = 0) -> np.ndarray:
    """Inner products of the moved test vectors, ``g_ij(t) = (A(t) q_i) · (A(t) q_j)``.

    With unit test vectors these are what the paper plots (FIG. 1(d)–4):
    ideally 0 for i ≠ j and a smooth interpolant of the keyframe values on
    the diagonal.

    Parameters
    ----------
    motion : object with the motion protocol
    t : array-like, shape (N,) (any shape works)
        Parameters inside the domain.
    test_vectors : array-like, shape (T, d), optional
        Default: the unit axes.
    nu : {0, 1, 2}, default 0
        Derivative order, by the Leibniz rule
        ``g^(ν) = Σ_α binom(ν, α) (A^(α) q_i) · (A^(ν−α) q_j)``.

    Returns
    -------
    g : ndarray, shape (N, T, T)
        Symmetric in the last two axes.

    Raises
    ------
    InputError
        For an object without the motion protocol, test vectors of the wrong
        dimension, t outside the domain, or another nu.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.analysis.measures import gram
    >>> stretch = AffineSplineMotion.bezier([np.eye(3), np.diag([3.0, 1.0, 1.0])])  # A = diag(1 + 2t, 1)
    >>> gram(stretch, [0.0, 0.5, 1.0])[:, 0, 0]   # |A e_1|² = (1 + 2t)²
    array([1., 4., 9.])
    >>> float(gram(stretch, [0.5], nu=2)[0, 0, 0])   # 2 · |A' e_1|² = 8
    8.0
    """
    check_motion(motion)
    nu = check_choice(nu, "nu", (0, 1, 2), expected="0, 1 or 2")
    q = _test_vectors(test_vectors, motion.dim)
    x = check_array(t, "t")
    return _gram(motion, x, q, nu)


def _gram(motion: Motion, x: np.ndarray, q: np.ndarray, nu: int) -> np.ndarray:
    images = [np.einsum("...rc,ic->...ri", motion.linear(x, k), q) for k in range(nu + 1)]
    g = sum(comb(nu, a) * np.einsum("...ri,...rj->...ij", images[a], images[nu - a]) for a in range(nu + 1))
    return np.asarray(g)


# --- adaptive Gauss–Kronrod -------------------------------------------------------------

# The 15-point Kronrod extension of the 7-point Gauss rule (QUADPACK's qk15), on [-1, 1].
_XK = np.array(
    [
        0.991455371120812639206854697526329,
        0.949107912342758524526189684047851,
        0.864864423359769072789712788640926,
        0.741531185599394439863864773280788,
        0.586087235467691130294144845693013,
        0.405845151377397166906606412076961,
        0.207784955007898467600689403773245,
        0.0,
    ]
)
_WK = np.array(
    [
        0.022935322010529224963732008058970,
        0.063092092629978553290700663189204,
        0.104790010322250183839876322541518,
        0.140653259715525918745189590510238,
        0.169004726639267902826583426598550,
        0.190350578064785409913256402421014,
        0.204432940075298892414161999234649,
        0.209482141084727828012999174891714,
    ]
)
_WG = np.array(
    [
        0.129484966168869693270611432679082,
        0.279705391489276667901467771423780,
        0.381830050505118944950369775488975,
        0.417959183673469387755102040816327,
    ]
)
_KRONROD_NODES = np.concatenate([-_XK[:-1], _XK[::-1]])  # 15 nodes, increasing
_KRONROD_WEIGHTS = np.concatenate([_WK[:-1], _WK[::-1]])
_GAUSS_WEIGHTS = np.zeros(15)  # the 7 Gauss nodes are the odd-numbered Kronrod nodes
_GAUSS_WEIGHTS[1::2] = np.concatenate([_WG[:-1], _WG[::-1]])


def integrate(
    f, breakpoints: np.ndarray, *, epsrel: float = 1e-10, epsabs: float = 0.0, max_intervals: int = 50_000
) -> tuple[float, float]:
    """Adaptive Gauss–Kronrod (7/15) quadrature, vectorised over all intervals.

    Every round evaluates ``f`` once, on the 15 nodes of every open interval,
    and halves the intervals whose error estimate ``|K15 − G7|`` exceeds
    their share (by length) of the tolerance ``max(epsabs, epsrel·|I|)``.
    The estimate is the pessimistic one (no QUADPACK rescaling), so the
    returned error bounds the true error generously for smooth integrands.

    Parameters
    ----------
    f : callable
        Maps parameters, shape (N,), to integrand values, shape (N,).
    breakpoints : ndarray, shape (B,)
        Increasing; integrated piece by piece (put the integrand's kinks here).
    epsrel, epsabs : float
    max_intervals : int
        Give up refining (with an :class:`~scipy.integrate.IntegrationWarning`)
        beyond this many intervals.

    Returns
    -------
    value, error : float
        The integral over [breakpoints[0], breakpoints[-1]] and the error estimate.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion.analysis.measures import integrate
    >>> value, error = integrate(np.exp, np.array([0.0, 1.0]))
    >>> bool(abs(value - (np.e - 1)) < 1e-14), bool(error < 1e-10)
    (True, True)
    """
    lo, hi = breakpoints[:-1].astype(float), breakpoints[1:].astype(float)
    done_value, done_error = 0.0, 0.0
    total_length = float(breakpoints[-1] - breakpoints[0])
    while True:
        half = 0.5 * (hi - lo)
        x = (0.5 * (hi + lo))[:, None] + half[:, None] * _KRONROD_NODES
        y = np.asarray(f(x.ravel()), dtype=float).reshape(x.shape)
        kronrod = half * (y @ _KRONROD_WEIGHTS)
        error = np.abs(kronrod - half * (y @ _GAUSS_WEIGHTS))
        value = done_value + float(kronrod.sum())
        total_error = done_error + float(error.sum())
        tol = max(epsabs, epsrel * abs(value))
        if total_error <= tol or not np.all(np.isfinite(error)):
            return value, total_error
        split = error > tol * (2.0 * half) / total_length
        if not np.any(split):  # pragma: no cover - the shares add up to tol
            return value, total_error
        if lo.size + np.count_nonzero(split) > max_intervals:
            warnings.warn(
                f"Adaptive quadrature stopped at {lo.size} intervals with estimated error {total_error:.3g} "
                f"above the tolerance {tol:.3g}.",
                IntegrationWarning,
                stacklevel=3,
            )
            return value, total_error
        keep = ~split
        done_value += float(kronrod[keep].sum())
        done_error += float(error[keep].sum())
        mid = 0.5 * (lo[split] + hi[split])
        lo, hi = np.concatenate([lo[split], mid]), np.concatenate([mid, hi[split]])


def rigidity(
    motion: Motion,
    order: int = 2,
    test_vectors: ArrayLike | None = None,
    weights: ArrayLike | None = None,
    *,
    method: str = "auto",
    epsrel: float = 1e-10,
) -> float:
    """Rigidity R (``order=1``, eq. 12) or R* (``order=2``, eq. 13) of any motion.

    ``∫ Σ_ij w_ij (d^order/dt^order g_ij(t))² dt`` over the domain, summed over
    all ordered pairs (i, j) as in :class:`~affmotion.Rigidity`.

    Parameters
    ----------
    motion : object with the motion protocol
        Its ``linear(t, nu)`` must give derivatives up to ``order``.
    order : {1, 2}, default 2
    test_vectors : array-like, shape (T, d), optional
        Default: the unit axes.
    weights : array-like, shape (T, T), optional
        Default: all ones.
    method : {"auto", "exact", "quadrature"}, default "auto"
        ``"exact"``: :class:`~affmotion.Rigidity`'s Gauss–Legendre rule, exact
        for an :class:`~affmotion.AffineSplineMotion` (whose integrand is a
        polynomial on every knot span). ``"quadrature"``: adaptive
        Gauss–Kronrod quadrature (:func:`integrate`) of the integrand built
        from the motion's analytic derivatives, piece by piece between its
        ``breakpoints`` (when it has them). ``"auto"``: exact when possible.
    epsrel : float, default 1e-10
        Relative tolerance of the quadrature. An absolute floor of 1e-14
        times the natural scale ``∫ Σ w_ij g_ij² dt / h^(2·order)`` (h the mean
        piece length) keeps rounding noise of (nearly) rigid motions from
        being chased.

    Returns
    -------
    float

    Raises
    ------
    InputError
        For an object without the motion protocol, another order or method,
        ``"exact"`` for a motion that is not an AffineSplineMotion, or bad
        test vectors or weights.

    See Also
    --------
    affmotion.Rigidity, report

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.analysis.measures import rigidity
    >>> stretch = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])  # A = diag(1 + t, 1)
    >>> round(rigidity(stretch, order=1), 12)   # g_11 = (1 + t)²: ∫ (2(1 + t))² dt = 28/3
    9.333333333333
    >>> round(rigidity(stretch, order=1, method="quadrature"), 12)
    9.333333333333
    """
    check_motion(motion)
    order = check_choice(order, "order", (1, 2), expected="1 (R) or 2 (R*)", verb="")
    check_choice(method, "method", ("auto", "exact", "quadrature"))
    if isinstance(epsrel, bool) or not isinstance(epsrel, (int, float)) or not 0 < epsrel < 1:
        raise InputError(f"Expected `epsrel` in (0, 1), got {epsrel!r}.")
    objective = Rigidity(test_vectors, weights, order)
    q, w = objective.resolved(motion.dim)
    spline = isinstance(motion, AffineSplineMotion)
    if method == "exact" and not spline:
        raise InputError(
            f'`method="exact"` needs an AffineSplineMotion, got {type(motion).__name__}; use "quadrature".'
        )
    if spline and method != "quadrature":
        return float(objective.value(motion))
    return _rigidity_quadrature(motion, order, q, w, epsrel)


def _rigidity_quadrature(motion: Motion, order: int, q: np.ndarray, w: np.ndarray, epsrel: float) -> float:
    breaks = _breakpoints(motion)

    def integrand(x: np.ndarray) -> np.ndarray:
        g = _gram(motion, x, q, order)
        return np.einsum("ij,nij->n", w, g**2)

    # The natural scale of the integrand, for an absolute floor (see the docstring).
    scale = _fixed_kronrod(lambda x: np.einsum("ij,nij->n", w, _gram(motion, x, q, 0) ** 2), breaks)
    h = (breaks[-1] - breaks[0]) / (breaks.size - 1)
    epsabs = 1e-14 * abs(scale) / h ** (2 * order)
    value, _ = integrate(integrand, breaks, epsrel=epsrel, epsabs=epsabs)
    return float(value)


def _fixed_kronrod(f, breaks: np.ndarray) -> float:
    """The 15-point Kronrod rule on every piece, added up (no adaptivity)."""
    lo, hi = breaks[:-1], breaks[1:]
    half = 0.5 * (hi - lo)
    x = (0.5 * (hi + lo))[:, None] + half[:, None] * _KRONROD_NODES
    y = np.asarray(f(x.ravel())).reshape(x.shape)
    return float(np.sum(half * (y @ _KRONROD_WEIGHTS)))


# --- angular velocity and acceleration ----------------------------------------------------


def _angular(motion: Motion, t: ArrayLike, nu: int, frame: str) -> np.ndarray:
    """ω (nu = 1) or ω̇ (nu = 2) of the motion's rigid projection, in the space or body frame."""
    check_motion(motion)
    check_choice(frame, "frame", ("space", "body"))
    d = motion.dim
    if d not in (2, 3):
        raise InputError(f"Angular velocities are defined in 2D and 3D, not in R^{d}.")
    x = check_array(t, "t")
    rigid = rigidify(motion)
    flat = x.ravel()
    u, u1 = rigid.linear(flat), rigid.linear(flat, 1)
    ut = np.swapaxes(u, -1, -2)
    body = ut @ u1  # Ω = Uᵀ U' (skew)
    if nu == 2:
        body = ut @ rigid.linear(flat, 2) - body @ body  # Ω̇ = Uᵀ U'' − Ω²
    body = 0.5 * (body - np.swapaxes(body, -1, -2))
    if d == 2:
        return body[:, 1, 0].reshape(x.shape)
    vector = np.stack([body[:, 2, 1], body[:, 0, 2], body[:, 1, 0]], axis=-1)
    if frame == "space":  # ω_space = U ω_body, and likewise ω̇_space = U ω̇_body (as Ω ω = 0)
        vector = np.einsum("nij,nj->ni", u, vector)
    return vector.reshape(x.shape + (3,))


def angular_velocity(motion: Motion, t: ArrayLike, *, frame: str = "space") -> np.ndarray:
    """The angular velocity ω(t) of a motion's rigid projection x ↦ v(t) + U(t) x.

    U(t) is the polar factor of A(t) (:func:`~affmotion.rigidify`; U = A for a
    rigid motion). In the space frame ``U' Uᵀ = [ω]×``, in the body frame
    ``Uᵀ U' = [ω]×``; in 2D the rate θ' of the angle, the same in both.

    Parameters
    ----------
    motion : object with the motion protocol, in 2D or 3D
    t : array-like, shape (...)
        Parameters inside the domain.
    frame : {"space", "body"}, default "space"

    Returns
    -------
    omega : ndarray, shape (..., 3) in 3D, (...) in 2D

    Raises
    ------
    InputError
        For another dimension, t outside the domain, or where det A(t) <= 0.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from affmotion import Keyframes
    >>> from affmotion.analysis.baselines import rotation_spline
    >>> from affmotion.analysis.measures import angular_velocity
    >>> turns = Rotation.from_rotvec([[0, 0, 0], [0, 0, 0.5], [0, 0, 1.0]])   # steadily about z
    >>> motion = rotation_spline(Keyframes(linear=turns.as_matrix()))
    >>> angular_velocity(motion, [0.5, 1.5]).round(12)
    array([[0. , 0. , 0.5],
           [0. , 0. , 0.5]])
    """
    return _angular(motion, t, 1, frame)


def angular_acceleration(motion: Motion, t: ArrayLike, *, frame: str = "space") -> np.ndarray:
    """The angular acceleration ω̇(t) of a motion's rigid projection (see :func:`angular_velocity`).

    In the body frame ``[ω̇]× = Ω̇ = Uᵀ U'' − Ω²`` with ``Ω = Uᵀ U'``; in the
    space frame ω̇ is U times the body one (the two have the same length).

    Parameters
    ----------
    motion : object with the motion protocol, in 2D or 3D
    t : array-like, shape (...)
    frame : {"space", "body"}, default "space"

    Returns
    -------
    alpha : ndarray, shape (..., 3) in 3D, (...) in 2D

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.analysis.measures import angular_acceleration
    >>> # A(t) = [[1, −t], [t, 1]] = sqrt(1 + t²) rot(atan t): θ'' = −2t / (1 + t²)², −1/2 at t = 1
    >>> motion = AffineSplineMotion.bezier([np.eye(3), [[1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    >>> angular_acceleration(motion, [0.0, 1.0]).round(12)
    array([ 0. , -0.5])
    """
    return _angular(motion, t, 2, frame)


def angular_acceleration_energy(motion: Motion, *, epsrel: float = 1e-10) -> float:
    """∫ |ω̇(t)|² dt over the domain, ω̇ the angular acceleration of the rigid projection.

    By adaptive Gauss–Kronrod quadrature (:func:`integrate`) piece by piece
    between the motion's ``breakpoints``; the same for every kind of motion,
    so values of different methods compare.

    Parameters
    ----------
    motion : object with the motion protocol, in 2D or 3D
    epsrel : float, default 1e-10

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.analysis.measures import angular_acceleration_energy
    >>> from scipy.integrate import quad
    >>> # A(t) = [[1, −t], [t, 1]] = sqrt(1 + t²) rot(atan t): θ'' = −2t / (1 + t²)²
    >>> motion = AffineSplineMotion.bezier([np.eye(3), [[1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    >>> exact, _ = quad(lambda t: 4 * t**2 / (1 + t**2) ** 4, 0.0, 1.0, epsabs=1e-14)
    >>> bool(abs(angular_acceleration_energy(motion) - exact) < 1e-12)
    True
    """
    check_motion(motion)

    def integrand(x: np.ndarray) -> np.ndarray:
        alpha = _angular(motion, x, 2, "body")
        return alpha**2 if motion.dim == 2 else np.sum(alpha**2, axis=-1)

    breaks = _breakpoints(motion)
    # An absolute floor in the motion's own units (angles of order 1 per piece of length h), so
    # that the rounding noise of a motion without angular acceleration is not chased.
    h = (breaks[-1] - breaks[0]) / (breaks.size - 1)
    value, _ = integrate(integrand, breaks, epsrel=epsrel, epsabs=1e-14 * (breaks[-1] - breaks[0]) / h**4)
    return float(value)


def point_energy(
    motion: Motion, points: ArrayLike | None = None, masses: ArrayLike | None = None, *, epsrel: float = 1e-10
) -> float:
    """Σ_i m_i ∫ |x_i''(t)|² dt of test points x_i(t) = v(t) + A(t) p_i, for any motion.

    Exactly (:class:`~affmotion.Energy`) for an
    :class:`~affmotion.AffineSplineMotion`, else by adaptive quadrature of the
    analytic second derivatives.

    Parameters
    ----------
    motion : object with the motion protocol
    points : array-like, shape (P, d), optional
        Default the unit cube's corners.
    masses : array-like, shape (P,), optional
        Default ones.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.analysis.measures import point_energy
    >>> c = np.zeros((3, 2, 3)); c[:, :, :2] = np.eye(2); c[2, 0, 2] = 1.0   # v(t) = (t², 0)
    >>> point_energy(AffineSplineMotion.bezier(c), [[0.0, 0.0]])
    4.0
    """
    check_motion(motion)
    energy = Energy(unit_cube_corners(motion.dim) if points is None else points, masses)
    energy.validate(motion.dim)
    if isinstance(motion, AffineSplineMotion):
        return float(energy.value(motion))
    homogeneous = np.hstack([energy.points, np.ones((energy.points.shape[0], 1))])

    def squared(nu: int) -> Callable[[np.ndarray], np.ndarray]:
        """x ↦ Σ_i m_i |x_i^(nu)(x)|²."""

        def of(x: np.ndarray) -> np.ndarray:
            rows = np.concatenate([motion.linear(x, nu), motion.translation(x, nu)[..., None]], axis=-1)
            return np.einsum("p,npr->n", energy.masses, np.einsum("nrc,pc->npr", rows, homogeneous) ** 2)

        return of

    breaks = _breakpoints(motion)
    h = (breaks[-1] - breaks[0]) / (breaks.size - 1)
    # The floor: 1e-14 of the natural scale ∫ Σ m |x'|² / h² (rounding noise of motions without acceleration).
    epsabs = max(1e-14 * abs(_fixed_kronrod(squared(1), breaks)) / h**2, np.finfo(float).tiny)
    value, _ = integrate(squared(2), breaks, epsrel=epsrel, epsabs=epsabs)
    return float(value)


# --- report ------------------------------------------------------------------------------


def report(
    motion: Motion,
    keyframes: Keyframes | None = None,
    *,
    samples: int = 2001,
    times: ArrayLike | str | None = None,
    test_vectors: ArrayLike | None = None,
    weights: ArrayLike | None = None,
) -> dict[str, float | None]:
    """The distortion of a motion in numbers: rigidity and how far A(t) is from a rotation.

    R and R* are integrals (:func:`rigidity`); the other measures are taken
    over ``samples`` equally spaced parameters of the domain, all at once
    (one batched SVD). With σ_k(t) the singular values of A(t):

    ``"R"``, ``"R*"``
        :func:`rigidity` of order 1 and 2 with the given test vectors and weights.
    ``"orthogonality_error"``
        ``max |q̂_iᵀ A(t)ᵀ A(t) q̂_j − q̂_iᵀ q̂_j|`` over i ≠ j, for the test
        vectors normalised to unit length — for the default unit axes, the
        largest off-diagonal inner product ``|g_ij|`` of the paper's plots.
    ``"identity_deviation"``
        ``max ‖A(t)ᵀ A(t) − I‖₂ = max |σ_k² − 1|`` (spectral norm).
    ``"rotation_distance"``
        ``max min_R ‖A(t) − R‖_F`` over rotations R (det R = +1): the
        nearest rotation is ``W diag(1, …, 1, ±1) Vᵀ`` from the SVD, so the
        distance is ``sqrt(Σ (σ_k − 1)²)`` for det A > 0 and has ``σ_min + 1``
        in place of ``σ_min − 1`` for det A < 0.
    ``"det_min"``, ``"det_max"``
        Extremes of det A(t).
    ``"condition_max"``
        ``max σ_max / σ_min`` (``inf`` if A(t) is singular somewhere).
    ``"keyframe_error"``
        ``max_i max |motion(t_i) − keyframe_i|`` (largest entry), only when
        ``keyframes`` are given; else None.

    Parameters
    ----------
    motion : object with the motion protocol
    keyframes : Keyframes, optional
        To measure how well the motion meets them.
    samples : int, default 2001
        Parameters sampled over the domain (ends included), at least 2.
    times : array-like, shape (M,), or str, optional
        The keyframes' parameters; default ``keyframes.times``, else uniform
        (as for :func:`~affmotion.interpolate`).
    test_vectors : array-like, shape (T, d), optional
        For R, R* and the orthogonality error; default the unit axes.
    weights : array-like, shape (T, T), optional
        For R and R*; default all ones.

    Returns
    -------
    dict
        The keys :data:`REPORT_KEYS`, values float (``keyframe_error`` None
        without keyframes).

    Raises
    ------
    InputError
        For an object without the motion protocol, keyframes of another
        dimension or with times outside the domain, fewer than 2 samples, or
        bad test vectors or weights.

    See Also
    --------
    rigidity, gram, affmotion.compare

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.analysis.measures import report
    >>> stretch = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 1.0, 1.0])])  # A = diag(1 + t, 1)
    >>> numbers = report(stretch, samples=11)
    >>> {k: round(v, 6) for k, v in numbers.items() if v is not None}
    {'R': 9.333333, 'R*': 4.0, 'orthogonality_error': 0.0, 'identity_deviation': 3.0, 'rotation_distance': 1.0, 'det_min': 1.0, 'det_max': 2.0, 'condition_max': 2.0}
    """
    check_motion(motion)
    samples = check_positive_int(samples, "samples", minimum=2)
    d = motion.dim
    q = _test_vectors(test_vectors, d)
    if keyframes is not None:
        check_instance(keyframes, "keyframes", Keyframes, expected="Keyframes or None")
        if keyframes.dim != d:
            raise InputError(f"The keyframes are in R^{keyframes.dim}, the motion in R^{d}.")
    elif times is not None:
        raise InputError("`times` goes with `keyframes`.")
    out: dict[str, float | None] = {
        "R": rigidity(motion, 1, q, weights),
        "R*": rigidity(motion, 2, q, weights),
    }
    lo, hi = (float(x) for x in motion.domain)
    x = np.linspace(lo, hi, samples)
    a = np.asarray(motion.linear(x))
    unit = q / np.linalg.norm(q, axis=1, keepdims=True)
    g = inner_products(a, unit) - unit @ unit.T
    off = ~np.eye(q.shape[0], dtype=bool)
    out["orthogonality_error"] = float(np.max(np.abs(g[:, off]))) if off.any() else 0.0
    sigma = np.linalg.svd(a, compute_uv=False)  # (n, d), decreasing
    det = np.linalg.det(a)
    out["identity_deviation"] = float(np.max(np.abs(sigma**2 - 1.0)))
    target = np.ones_like(sigma)
    target[:, -1] = np.where(det < 0, -1.0, 1.0)
    out["rotation_distance"] = float(np.max(np.sqrt(np.sum((sigma - target) ** 2, axis=1))))
    out["det_min"], out["det_max"] = float(det.min()), float(det.max())
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.where(sigma[:, -1] > 0, sigma[:, 0] / sigma[:, -1], np.inf)
    out["condition_max"] = float(np.max(condition))
    out["keyframe_error"] = None
    if keyframes is not None:
        t = keyframes.resolved(times).times
        slack = 1e-12 * max(1.0, hi - lo, abs(lo), abs(hi))
        if t[0] < lo - slack or t[-1] > hi + slack:
            raise InputError(
                f"The keyframe parameters [{t[0]:g}, {t[-1]:g}] leave the motion's domain [{lo:g}, {hi:g}]; "
                "give the `times` the motion was made with."
            )
        out["keyframe_error"] = interpolation_error(motion, keyframes, np.clip(t, lo, hi))
    return out


def path_report(
    motion: Motion,
    keyframes: Keyframes,
    point: ArrayLike | None = None,
    *,
    samples: int = 4001,
) -> dict[str, float]:
    """How far a point's path strays from its keyframe positions: loops and overshoot.

    Parameters
    ----------
    motion : motion protocol
    keyframes : Keyframes
    point : array-like, shape (d,), optional
        The object point followed; default the centre of the unit cube.
    samples : int, default 4001

    Returns
    -------
    dict
        ``path_length``: length of the point's path; ``polygon_length``: of the
        polygon through its keyframe positions; ``length_ratio``: their ratio
        (1 for a path without detours; loops and swings make it larger);
        ``overshoot``: how far the path leaves the bounding box of the keyframe
        positions.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate
    >>> from affmotion.analysis.measures import path_report
    >>> keys = Keyframes(linear=[np.eye(2)] * 3, translation=[[0, 0], [1, 0], [2, 0]])
    >>> numbers = path_report(interpolate(keys), keys)
    >>> round(numbers["length_ratio"], 12), round(numbers["overshoot"], 12)
    (1.0, 0.0)
    """
    check_motion(motion)
    d = keyframes.dim
    p = np.full(d, 0.5) if point is None else check_array(point, "point", shape=(d,))
    lo, hi = motion.domain
    t = np.linspace(lo, hi, int(samples))
    path = np.asarray(motion.linear(t)) @ p + np.asarray(motion.translation(t))
    positions = keyframes.linear @ p + keyframes.translation
    path_length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    polygon_length = float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))
    low, high = positions.min(axis=0), positions.max(axis=0)
    overshoot = float(np.max(np.clip(np.maximum(path - high, low - path), 0.0, None)))
    return {
        "path_length": path_length,
        "polygon_length": polygon_length,
        "length_ratio": path_length / polygon_length if polygon_length > 0 else float("inf"),
        "overshoot": overshoot,
    }
