"""The numba-compiled rigidity kernels behind :mod:`affmotion._kernels` (private).

Imported only when a problem is large enough to use them; see that module
for the notation and for when they run. Plain loops over spans, nodes and
the small local indices, compiled once and cached on disk.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)


@jit
def _images(basis_node, aq, order, out):
    """out[α, r, i] = Σ_a B[α, a] (A_a q)[r, i]."""
    P, d, T = aq.shape
    for alpha in range(order + 1):
        for r in range(d):
            for i in range(T):
                acc = 0.0
                for a in range(P):
                    acc += basis_node[alpha, a] * aq[a, r, i]
                out[alpha, r, i] = acc


@jit
def _gram_derivative(y, z, binomials, order, out):
    """out[i, j] = Σ_α binom(order, α) Σ_r y[α, r, i] z[order − α, r, j]."""
    d, T = y.shape[1], y.shape[2]
    for i in range(T):
        for j in range(T):
            acc = 0.0
            for alpha in range(order + 1):
                beta = order - alpha
                c = binomials[alpha]
                for r in range(d):
                    acc += c * y[alpha, r, i] * z[beta, r, j]
            out[i, j] = acc


@jit
def _local_images(local_span, q, out):
    """out[a, r, i] = (A_a q_i)[r]."""
    P, d, _ = local_span.shape
    T = q.shape[0]
    for a in range(P):
        for r in range(d):
            for i in range(T):
                acc = 0.0
                for c in range(d):
                    acc += local_span[a, r, c] * q[i, c]
                out[a, r, i] = acc


@jit
def assemble(
    spans,
    basis,
    weights,
    local,
    q,
    w,
    binomials,
    p,
    gradient,
    blocks,
    target,
    terms,
    term_pairs,
    term_coefficients,
    want_gradient,
    want_hessian,
    gauss_newton,
):
    S, m, O, P = basis.shape
    T, d = q.shape
    order = O - 1
    L = P * d
    aq = np.empty((P, d, T))
    y = np.empty((O, d, T))
    g = np.empty((T, T))
    phi = np.empty((T, T))
    x = np.empty((T, P, d))
    grad = np.empty((P, d, d))
    K = np.empty((T, T, L, L))
    second = np.empty((P, P, d, d))
    psi = np.empty((d, d))
    value = 0.0
    for s in range(S):
        _local_images(local[s], q, aq)
        grad[:] = 0.0
        K[:] = 0.0
        second[:] = 0.0
        for node in range(m):
            omega = weights[s, node]
            _images(basis[s, node], aq, order, y)
            _gram_derivative(y, y, binomials, order, g)
            for i in range(T):
                for j in range(T):
                    value += omega * w[i, j] * g[i, j] * g[i, j]
            if not (want_gradient or want_hessian):
                continue
            for i in range(T):
                for j in range(T):
                    phi[i, j] = 2.0 * omega * (w[i, j] * g[i, j] + w[j, i] * g[j, i])
            # X_j[a, r] = Σ_α B[α, a] binom(order, α) Y_(order−α)[r, j]
            for j in range(T):
                for a in range(P):
                    for r in range(d):
                        acc = 0.0
                        for alpha in range(O):
                            acc += basis[s, node, alpha, a] * binomials[alpha] * y[order - alpha, r, j]
                        x[j, a, r] = acc
            if want_gradient:
                for a in range(P):
                    for r in range(d):
                        for c in range(d):
                            acc = 0.0
                            for i in range(T):
                                inner = 0.0
                                for j in range(T):
                                    inner += phi[i, j] * x[j, a, r]
                                acc += q[i, c] * inner
                            grad[a, r, c] += acc
            if want_hessian:
                # K_kl = Σ_nodes 2ω X_k X_lᵀ over the (a, r) index
                flat = x.reshape(T, L)
                for k in range(T):
                    for l in range(k, T):  # K_lk = K_klᵀ
                        for row in range(L):
                            xa = 2.0 * omega * flat[k, row]
                            for col in range(L):
                                K[k, l, row, col] += xa * flat[l, col]
                if not gauss_newton:
                    for c in range(d):
                        for e in range(d):
                            acc = 0.0
                            for i in range(T):
                                for j in range(T):
                                    acc += q[i, c] * phi[i, j] * q[j, e]
                            psi[c, e] = acc
                    for a in range(P):
                        for b in range(P):
                            bb = 0.0
                            for alpha in range(O):
                                bb += basis[s, node, alpha, a] * binomials[alpha] * basis[s, node, order - alpha, b]
                            for c in range(d):
                                for e in range(d):
                                    second[a, b, c, e] += bb * psi[c, e]
        first = spans[s] - p
        if want_gradient:
            for a in range(P):
                for r in range(d):
                    for c in range(d):
                        gradient[first + a, r, c] += grad[a, r, c]
        if not want_hessian:
            continue
        # H[(a,r,c), (b,r',e)] = Σ_(k,l) C[c,e,k,l] K_kl[(a,r), (b,r')] + δ_rr' second[a,b,c,e], C sparse;
        # only the blocks b >= a are stored, and only the entries kept.
        for a in range(P):
            block_row = first + a
            for b in range(a, P):
                for r in range(d):
                    row = a * d + r
                    for c in range(d):
                        u = target[r * d + c]
                        if u < 0:
                            continue
                        for rr in range(d):
                            col = b * d + rr
                            for e in range(d):
                                v = target[rr * d + e]
                                if v < 0:
                                    continue
                                acc = 0.0
                                for t in range(terms[c, e]):
                                    k = term_pairs[c, e, t, 0]
                                    l = term_pairs[c, e, t, 1]
                                    if k <= l:
                                        acc += term_coefficients[c, e, t] * K[k, l, row, col]
                                    else:
                                        acc += term_coefficients[c, e, t] * K[l, k, col, row]
                                if rr == r and not gauss_newton:
                                    acc += second[a, b, c, e]
                                blocks[block_row, b - a, u, v] += acc
    return value


@jit
def step_polynomial(basis, weights, local, step, q, w, binomials):
    S, m, O, P = basis.shape
    T, d = q.shape
    order = O - 1
    out = np.zeros((S, 4))
    aq = np.empty((P, d, T))
    dq = np.empty((P, d, T))
    y = np.empty((O, d, T))
    dy = np.empty((O, d, T))
    g = np.empty((T, T))
    g1a = np.empty((T, T))
    g1b = np.empty((T, T))
    g2 = np.empty((T, T))
    for s in range(S):
        _local_images(local[s], q, aq)
        _local_images(step[s], q, dq)
        for node in range(m):
            omega = weights[s, node]
            _images(basis[s, node], aq, order, y)
            _images(basis[s, node], dq, order, dy)
            _gram_derivative(y, y, binomials, order, g)
            _gram_derivative(y, dy, binomials, order, g1a)
            _gram_derivative(dy, y, binomials, order, g1b)
            _gram_derivative(dy, dy, binomials, order, g2)
            # (g + α G1 + α² G2)² − g² = 2g G1 α + (2g G2 + G1²) α² + 2 G1 G2 α³ + G2² α⁴
            for i in range(T):
                for j in range(T):
                    ww = omega * w[i, j]
                    g1 = g1a[i, j] + g1b[i, j]
                    out[s, 0] += ww * 2.0 * g[i, j] * g1
                    out[s, 1] += ww * (2.0 * g[i, j] * g2[i, j] + g1 * g1)
                    out[s, 2] += ww * 2.0 * g1 * g2[i, j]
                    out[s, 3] += ww * g2[i, j] * g2[i, j]
    return out
