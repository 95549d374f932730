"""Kernel of pure array functions on clamped B-splines.

Everything here works on arrays, is vectorised over evaluation points and
coefficients, and loops only over the degree. No validation: the public layer
checks its input once and calls in here.

Conventions: ``knots`` has length ``n + degree + 1`` for ``n`` coefficients,
stored on axis 0 of ``coefficients`` (any trailing shape). A *span* is an index
``mu`` with ``knots[mu] < knots[mu + 1]``; on it the nonzero B-splines are
``N_{mu-degree}, …, N_mu``.

References
----------
.. [1] L. Piegl, W. Tiller, *The NURBS Book*, 2nd ed., Springer, 1997.
   https://doi.org/10.1007/978-3-642-59223-2
"""

from __future__ import annotations

import numpy as np

__all__ = ["basis_derivatives", "blossom", "elevate", "find_spans", "nonempty_spans", "refine", "span_quadrature"]


def find_spans(knots: np.ndarray, degree: int, x: np.ndarray) -> np.ndarray:
    """Span index ``mu`` with ``knots[mu] <= x < knots[mu+1]`` for each x.

    The right end of the domain belongs to the last span.

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
    degree : int
    x : ndarray, shape (m,)

    Returns
    -------
    spans : ndarray of int, shape (m,)
    """
    n = knots.size - degree - 1
    spans = np.searchsorted(knots, x, side="right") - 1
    return np.clip(spans, degree, n - 1)


def nonempty_spans(knots: np.ndarray, degree: int) -> np.ndarray:
    """Indices of the spans of positive length, shape (S,)."""
    n = knots.size - degree - 1
    mu = np.arange(degree, n)
    return mu[knots[mu] < knots[mu + 1]]


def basis_derivatives(knots: np.ndarray, degree: int, x: np.ndarray, spans: np.ndarray, order: int) -> np.ndarray:
    """Values and derivatives of the nonzero B-splines at each x.

    The triangular scheme of Piegl & Tiller (The NURBS Book, A2.3), vectorised
    over ``x``.

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
    degree : int
    x : ndarray, shape (m,)
    spans : ndarray of int, shape (m,)
        The span of each x (see :func:`find_spans`).
    order : int
        Highest derivative wanted.

    Returns
    -------
    ders : ndarray, shape (m, order + 1, degree + 1)
        ``ders[i, k, j]`` is the k-th derivative of ``N_{spans[i]-degree+j}`` at ``x[i]``.
    """
    p = degree
    m = x.shape[0]
    ndu = np.zeros((m, p + 1, p + 1))
    ndu[:, 0, 0] = 1.0
    left = np.zeros((m, p + 1))
    right = np.zeros((m, p + 1))
    for j in range(1, p + 1):
        left[:, j] = x - knots[spans + 1 - j]
        right[:, j] = knots[spans + j] - x
        saved = np.zeros(m)
        for r in range(j):
            ndu[:, j, r] = right[:, r + 1] + left[:, j - r]
            temp = ndu[:, r, j - 1] / ndu[:, j, r]
            ndu[:, r, j] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        ndu[:, j, j] = saved
    ders = np.zeros((m, order + 1, p + 1))
    ders[:, 0, :] = ndu[:, :, p]
    top = min(order, p)
    for r in range(p + 1):
        a = np.zeros((2, m, p + 1))
        a[0, :, 0] = 1.0
        s1, s2 = 0, 1
        for k in range(1, top + 1):
            dk = np.zeros(m)
            rk, pk = r - k, p - k
            if r >= k:
                a[s2, :, 0] = a[s1, :, 0] / ndu[:, pk + 1, rk]
                dk += a[s2, :, 0] * ndu[:, rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                a[s2, :, j] = (a[s1, :, j] - a[s1, :, j - 1]) / ndu[:, pk + 1, rk + j]
                dk += a[s2, :, j] * ndu[:, rk + j, pk]
            if r <= pk:
                a[s2, :, k] = -a[s1, :, k - 1] / ndu[:, pk + 1, r]
                dk += a[s2, :, k] * ndu[:, r, pk]
            ders[:, k, r] = dk
            s1, s2 = s2, s1
    factor = float(p)
    for k in range(1, top + 1):
        ders[:, k, :] *= factor
        factor *= p - k
    return ders


def blossom(
    knots: np.ndarray, coefficients: np.ndarray, degree: int, spans: np.ndarray, args: np.ndarray
) -> np.ndarray:
    """Evaluate the blossom of the polynomial piece on each span.

    de Boor's recursion with a different argument at each level gives the
    polar form b_mu(args[i, 0], …, args[i, degree-1]) of the piece on span
    ``spans[i]``. It is symmetric in its arguments, and b(x, …, x) is the
    spline's value at x.

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
    coefficients : ndarray, shape (n, ...)
    degree : int
    spans : ndarray of int, shape (m,)
    args : ndarray, shape (m, degree)

    Returns
    -------
    values : ndarray, shape (m, ...)
    """
    p = degree
    trailing = (1,) * (coefficients.ndim - 1)
    points = coefficients[spans[:, None] - p + np.arange(p + 1)]  # (m, p+1, ...)
    for r in range(1, p + 1):
        j = spans[:, None] - p + np.arange(r, p + 1)
        lo = knots[j]
        # Level r takes the arguments from the last one back (Oslo algorithm order):
        # with increasing knot arguments, the extrapolated intermediate values then
        # get weight exactly 0 and the result is a convex combination. The other
        # order is exact in exact arithmetic but unstable for uneven knot spacing.
        alpha = (args[:, p - r : p - r + 1] - lo) / (knots[j + p + 1 - r] - lo)
        alpha = alpha.reshape(alpha.shape + trailing)
        points = (1.0 - alpha) * points[:, :-1] + alpha * points[:, 1:]
    return points[:, 0]


def _spans_for_new_coefficients(
    old_knots: np.ndarray, new_knots: np.ndarray, degree_old: int, degree_new: int
) -> np.ndarray:
    # New coefficient i is the blossom of the spline at new_knots[i+1 : i+degree_new+1],
    # taken on any polynomial piece under the support of the new B-spline i; the
    # piece on the first nonempty new span at or after max(i, degree_new) is one,
    # and it lies inside one old span because the new knots refine the old ones.
    n_new = new_knots.size - degree_new - 1
    start = np.maximum(np.arange(n_new), degree_new)
    nonempty = nonempty_spans(new_knots, degree_new)
    first = nonempty[np.minimum(np.searchsorted(nonempty, start), nonempty.size - 1)]
    return find_spans(old_knots, degree_old, new_knots[first])


def refine(knots: np.ndarray, coefficients: np.ndarray, degree: int, new_knots: np.ndarray) -> np.ndarray:
    """Coefficients of the same spline over a refined knot vector (Oslo algorithm).

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
    coefficients : ndarray, shape (n, ...)
    degree : int
    new_knots : ndarray, shape (n' + degree + 1,)
        A knot vector that contains ``knots`` (with multiplicities) and has
        the same end knots.

    Returns
    -------
    coefficients : ndarray, shape (n', ...)
    """
    p = degree
    n_new = new_knots.size - p - 1
    spans = _spans_for_new_coefficients(knots, new_knots, p, p)
    if p == 0:
        return coefficients[spans].copy()
    args = new_knots[np.arange(n_new)[:, None] + np.arange(1, p + 1)]
    return blossom(knots, coefficients, p, spans, args)


def elevate(knots: np.ndarray, coefficients: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Raise the degree by one without changing the spline.

    Every distinct knot gains one in multiplicity, so continuity is kept. The
    degree-raised blossom is the average of the old blossom over the ways to
    leave out one argument, evaluated at the new knots.

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
    coefficients : ndarray, shape (n, ...)
    degree : int

    Returns
    -------
    knots : ndarray, shape (n' + degree + 2,)
    coefficients : ndarray, shape (n', ...)
    """
    p, q = degree, degree + 1
    values, counts = np.unique(knots, return_counts=True)
    new_knots = np.repeat(values, counts + 1)
    n_new = new_knots.size - q - 1
    spans = _spans_for_new_coefficients(knots, new_knots, p, q)
    args = new_knots[np.arange(n_new)[:, None] + np.arange(1, q + 1)]  # (n', q)
    if p == 0:
        return new_knots, coefficients[spans].copy()
    leave_out = np.array([[k for k in range(q) if k != s] for s in range(q)])  # (q, p)
    sub_args = args[:, leave_out].reshape(n_new * q, p)
    total = blossom(knots, coefficients, p, np.repeat(spans, q), sub_args)
    return new_knots, total.reshape((n_new, q) + coefficients.shape[1:]).mean(axis=1)


def span_quadrature(knots: np.ndarray, degree: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on every nonempty span.

    Parameters
    ----------
    knots : ndarray, shape (n + degree + 1,)
    degree : int
    count : int
        Nodes per span; exact for polynomial integrands of degree ``2*count - 1``.

    Returns
    -------
    spans : ndarray of int, shape (S,)
    nodes : ndarray, shape (S, count)
    weights : ndarray, shape (S, count)
    """
    spans = nonempty_spans(knots, degree)
    x, w = np.polynomial.legendre.leggauss(count)
    lo, hi = knots[spans], knots[spans + 1]
    half = 0.5 * (hi - lo)
    nodes = (0.5 * (lo + hi))[:, None] + half[:, None] * x
    return spans, nodes, half[:, None] * w
