"""The numba-compiled rigidity kernels behind :mod:`affmotion._kernel.compiled` (private).

Imported only when a problem is large enough to use them; see that module
for the notation and for when they run. Plain loops over spans, nodes and
the small local indices, compiled once and cached on disk.

The local arrays are flat 2-D scratch arrays whose last index runs over
contiguous memory (a test vector's image y[α, i·d + r], a local gradient
X[j, a·d + r], a product K[k·T + l, row·L + col]): the innermost loops then
have a fixed unit stride, which LLVM vectorises, where 4-D indexing of
3-element axes would leave scalar code full of index arithmetic. The
Hessian of a span is first combined into one L × L matrix M_ce per block
(c, e) of linear entries, then added into ``blocks`` by a gather plan worked
out once per call.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)
# The steps of :func:`assemble`, compiled into it (Numba IR inlining): no call per node.
inline = numba.njit(cache=True, nogil=True, inline="always")


@jit
def _local_images(local_span, q, out):
    """out[a, i·d + r] = (A_a q_i)[r]."""
    P, d, _ = local_span.shape
    T = q.shape[0]
    for a in range(P):
        for i in range(T):
            for r in range(d):
                acc = 0.0
                for c in range(d):
                    acc += local_span[a, r, c] * q[i, c]
                out[a, i * d + r] = acc


@jit
def _images(basis_node, aq, out):
    """out[α, i·d + r] = Σ_a B[α, a] (A_a q_i)[r]: Y_α, flat."""
    O, P = basis_node.shape
    n = aq.shape[1]
    out[:, :] = 0.0
    for alpha in range(O):
        for a in range(P):
            coefficient = basis_node[alpha, a]
            for k in range(n):
                out[alpha, k] += coefficient * aq[a, k]


@jit
def _hessian_plan(P, d, W, E, target):
    """Where each stored Hessian entry of a span comes from.

    The entry H[(a,r,c), (b,r',e)] (b ≥ a, both linear entries kept) is
    M_ce[(a,r), (b,r')]; the plan's n-th entry adds the flat M value src[n]
    to the flat offset dst[n] of ``blocks[first:]``. Worked out once per
    call, so the per-span scatter is one branch-free gather loop.
    """
    L = P * d
    dst = np.empty(P * P * d**4, dtype=np.uint64)
    src = np.empty(P * P * d**4, dtype=np.uint64)
    n = 0
    for a in range(P):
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
                            dst[n] = ((a * W + (b - a)) * E + u) * E + v
                            src[n] = (c * d + e) * L * L + row * L + col
                            n += 1
    return dst[:n], src[:n]


@inline
def _partners(y, binomials, partner):
    """partner[α, k] = binom(order, α) y[order − α, k]: P_α = binom(order, α) Y_(order−α), flat."""
    O = y.shape[0]
    order = O - 1
    for alpha in range(O):
        c_alpha = binomials[alpha]
        for k in range(y.shape[1]):
            partner[alpha, k] = c_alpha * y[order - alpha, k]


@inline
def _gram(y, partner, g):
    """g[i, j] = G_ij = Σ_α Σ_r Y_α[r, i] P_α[r, j]."""
    T = g.shape[0]
    O = y.shape[0]
    d = y.shape[1] // T
    for i in range(T):
        for j in range(T):
            acc = 0.0
            for alpha in range(O):
                for r in range(d):
                    acc += y[alpha, i * d + r] * partner[alpha, j * d + r]
            g[i, j] = acc


@inline
def _add_value(value, omega, w, g):
    """value + Σ_ij ω w_ij G_ij², each term added onto the running sum ``value`` in turn, as one loop would."""
    T = g.shape[0]
    for i in range(T):
        for j in range(T):
            value += omega * w[i, j] * g[i, j] * g[i, j]
    return value


@inline
def _weights_of_gram(omega, w, g, phi):
    """phi[i, j] = Φ̄_ij = 2ω (w_ij G_ij + w_ji G_ji), the integrand's derivative in G_ij and G_ji."""
    T = g.shape[0]
    for i in range(T):
        for j in range(T):
            phi[i, j] = 2.0 * omega * (w[i, j] * g[i, j] + w[j, i] * g[j, i])


@inline
def _local_gradients(basis_node, partner, x):
    """x[j, a·d + r] = X_j[a, r] = Σ_α B[α, a] P_α[r, j]."""
    O, P = basis_node.shape
    T = x.shape[0]
    d = x.shape[1] // P
    x[:, :] = 0.0
    for j in range(T):
        for alpha in range(O):
            for a in range(P):
                coefficient = basis_node[alpha, a]
                for r in range(d):
                    x[j, a * d + r] += coefficient * partner[alpha, j * d + r]


@inline
def _add_weighted_gradients(phi, x, z):
    """z[i] += Σ_j Φ̄_ij X_j: the gradient is Σ_i q_ic Σ_j Φ̄_ij X_j[a, r]; q_ic is applied once per span."""
    T, L = x.shape
    for i in range(T):
        for j in range(T):
            coefficient = phi[i, j]
            for k in range(L):
                z[i, k] += coefficient * x[j, k]


@inline
def _add_products(omega, x, K3):
    """K_kl += 2ω X_k X_lᵀ over the (a, r) index, for l ≥ k (K_lk = K_klᵀ is filled in per span)."""
    T, L = x.shape
    for k in range(T):
        for l in range(k, T):  # K_lk = K_klᵀ
            pair = K3[k * T + l]
            xl = x[l]
            for row in range(L):
                xa = 2.0 * omega * x[k, row]
                # 1-D views indexed by the loop variable alone: no negative-index
                # wraparound check, so LLVM vectorises the loop
                out = pair[row]
                for col in range(L):
                    out[col] += xa * xl[col]


@inline
def _add_second(basis_node, binomials, phi, q, qphi, psi, bb, second):
    """second[a, b, c, e] += Σ_α B[α, a] binom(order, α) B[order − α, b] · Σ_ij q_ic Φ̄_ij q_je (b ≥ a).

    The Hessian's term of G's own second derivative, left out by Gauss–Newton.
    """
    O, P = basis_node.shape
    order = O - 1
    T, d = q.shape
    for i in range(T):
        for e in range(d):
            acc = 0.0
            for j in range(T):
                acc += phi[i, j] * q[j, e]
            qphi[i, e] = acc
    for c in range(d):
        for e in range(d):
            acc = 0.0
            for i in range(T):
                acc += q[i, c] * qphi[i, e]
            psi[c * d + e] = acc
    for a in range(P):
        for b in range(a, P):
            acc = 0.0
            for alpha in range(O):
                acc += basis_node[alpha, a] * binomials[alpha] * basis_node[order - alpha, b]
            bb[a, b] = acc
    for a in range(P):
        for b in range(a, P):
            coefficient = bb[a, b]
            row = second[a * P + b]
            for k in range(d * d):
                row[k] += coefficient * psi[k]


@inline
def _add_gradient(q, z, first, gradient):
    """gradient[first + a, r, c] += Σ_i q_ic z[i, a·d + r]: the span's gradient, added in place."""
    T, d = q.shape
    P = z.shape[1] // d
    for a in range(P):
        for r in range(d):
            for c in range(d):
                acc = 0.0
                for i in range(T):
                    acc += q[i, c] * z[i, a * d + r]
                gradient[first + a, r, c] += acc


@inline
def _symmetrize(K, T, L):
    """K_kl = K_lkᵀ for l < k, from the products :func:`_add_products` made."""
    for k in range(T):
        for l in range(k):  # K_kl = K_lkᵀ
            for row in range(L):
                for col in range(L):
                    K[k * T + l, row * L + col] = K[l * T + k, col * L + row]


@inline
def _combine(K, second, terms, term_pairs, term_coefficients, gauss_newton, T, P, d, M):
    """M_ce = Σ_kl C[c, e, k, l] K_kl + δ_rr' second[a, b, c, e] (the latter without Gauss–Newton).

    Combined here with unit stride, the few terms of each block (c, e) leave a single gather per stored entry.
    """
    L = P * d
    M[:, :] = 0.0
    for c in range(d):
        for e in range(d):
            block = M[c * d + e]
            for t in range(terms[c, e]):
                coefficient = term_coefficients[c, e, t]
                pair = K[term_pairs[c, e, t, 0] * T + term_pairs[c, e, t, 1]]
                for k in range(L * L):
                    block[k] += coefficient * pair[k]
            if not gauss_newton:
                for a in range(P):
                    for b in range(a, P):
                        extra = second[a * P + b, c * d + e]
                        for r in range(d):
                            block[(a * d + r) * L + b * d + r] += extra


@inline
def _gather(flat_blocks, base, dst, src, flat_M):
    """flat_blocks[base + dst[t]] += flat_M[src[t]]: the span's Hessian into ``blocks`` by the plan."""
    for t in range(dst.size):
        flat_blocks[np.uint64(base) + dst[t]] += flat_M[src[t]]


@jit
def assemble(
    spans,
    basis,
    weights,
    coefficients,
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
    """The rigidity of the spans ``spans``, returned, with its gradient and Hessian added in place.

    Span by span: the images Y_α at each node, G, the value; then the local gradients X_j, which give
    the gradient (through z) and the Hessian (through the products K_kl and, without Gauss–Newton, the
    term ``second``), combined per span into M and gathered into ``blocks``.
    """
    S, m, O, P = basis.shape
    T, d = q.shape
    L = P * d
    W, E = blocks.shape[1], blocks.shape[2]
    aq = np.empty((P, T * d))
    y = np.empty((O, T * d))
    partner = np.empty((O, T * d))  # P_α = binom(order, α) Y_(order−α)
    g = np.empty((T, T))
    phi = np.empty((T, T))
    x = np.empty((T, L))  # X_j[a·d + r]
    z = np.empty((T, L))  # Σ_nodes Σ_j Φ̄_ij X_j
    bb = np.empty((P, P))
    psi = np.empty(d * d)
    qphi = np.empty((T, d))
    K = np.empty((T * T, L * L))  # K_kl, flat
    K3 = K.reshape(T * T, L, L)  # the same memory, K3[k·T + l, row, col]
    second = np.empty((P * P, d * d))  # second[a, b, c, e]
    M = np.empty((d * d, L * L))  # M_ce = Σ_kl C[c, e, k, l] K_kl + δ_rr' second[a, b, c, e]
    flat_M = M.reshape(-1)
    flat_blocks = blocks.reshape(-1)
    span_size = W * E * E
    # (empty without the Hessian: no entry is kept then)
    dst, src = _hessian_plan(P, d, W, E, target)
    value = 0.0
    for s in range(S):
        first = spans[s] - p
        _local_images(coefficients[first : first + P], q, aq)  # the span's control matrices, read in place
        z[:, :] = 0.0
        if want_hessian:
            K[:, :] = 0.0
            second[:, :] = 0.0
        for node in range(m):
            omega = weights[s, node]
            basis_node = basis[s, node]
            _images(basis_node, aq, y)
            _partners(y, binomials, partner)
            _gram(y, partner, g)
            value = _add_value(value, omega, w, g)
            if not (want_gradient or want_hessian):
                continue
            _weights_of_gram(omega, w, g, phi)
            _local_gradients(basis_node, partner, x)
            if want_gradient:
                _add_weighted_gradients(phi, x, z)
            if want_hessian:
                _add_products(omega, x, K3)
                if not gauss_newton:
                    _add_second(basis_node, binomials, phi, q, qphi, psi, bb, second)
        if want_gradient:
            _add_gradient(q, z, first, gradient)
        if not want_hessian:
            continue
        _symmetrize(K, T, L)
        _combine(K, second, terms, term_pairs, term_coefficients, gauss_newton, T, P, d, M)
        _gather(flat_blocks, first * span_size, dst, src, flat_M)
    return value


@jit
def step_polynomial(spans, p, basis, weights, coefficients, step, q, w, binomials):
    S, m, O, P = basis.shape
    T, d = q.shape
    order = O - 1
    out = np.zeros((S, 4))
    aq = np.empty((P, T * d))
    dq = np.empty((P, T * d))
    y = np.empty((O, T * d))
    dy = np.empty((O, T * d))
    for s in range(S):
        first = spans[s] - p
        _local_images(coefficients[first : first + P], q, aq)
        _local_images(step[first : first + P], q, dq)
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        c4 = 0.0
        for node in range(m):
            omega = weights[s, node]
            _images(basis[s, node], aq, y)
            _images(basis[s, node], dq, dy)
            for i in range(T):
                for j in range(T):
                    # g(C + αδ)_ij = g + α G1 + α² G2, from the bilinear form
                    g0 = 0.0
                    g1 = 0.0
                    g2 = 0.0
                    for alpha in range(O):
                        beta = order - alpha
                        c_alpha = binomials[alpha]
                        for r in range(d):
                            ya = y[alpha, i * d + r]
                            da = dy[alpha, i * d + r]
                            yb = c_alpha * y[beta, j * d + r]
                            db = c_alpha * dy[beta, j * d + r]
                            g0 += ya * yb
                            g1 += ya * db + da * yb
                            g2 += da * db
                    # (g + α G1 + α² G2)² − g² = 2g G1 α + (2g G2 + G1²) α² + 2 G1 G2 α³ + G2² α⁴
                    ww = omega * w[i, j]
                    c1 += ww * 2.0 * g0 * g1
                    c2 += ww * (2.0 * g0 * g2 + g1 * g1)
                    c3 += ww * 2.0 * g1 * g2
                    c4 += ww * g2 * g2
        out[s, 0] = c1
        out[s, 1] = c2
        out[s, 2] = c3
        out[s, 3] = c4
    return out


@jit
def _add_reduced(blocks, indptr, indices, data, r_out, f, delta, transpose, out):
    E = blocks.shape[1]
    for p in range(indptr[r_out], indptr[r_out + 1]):
        c = indices[p]
        v = data[p]
        for e1 in range(E):
            row = f * E + e1
            # Row ``row`` of ``out`` (the transpose of the banded storage) is contiguous over col − row.
            target = out[row]
            for e2 in range(E):
                col = (f + delta) * E + e2
                if col >= row:  # lower storage: H[col, row] = H[row, col]
                    h = blocks[c, e2, e1] if transpose else blocks[c, e1, e2]
                    target[col - row] += v * h


@jit
def reduce_to_banded(
    blocks, straight_indptr, straight_indices, straight_data, flipped_indptr, flipped_indices, flipped_data, band, out
):
    """out += (Zᵀ H Z) in the transpose of lower banded storage, out[j, i − j] = H[i, j]; see
    :func:`affmotion._kernel.compiled.reduce_to_banded`."""
    for r_out in range(straight_indptr.size - 1):
        f = r_out // band
        delta = r_out - f * band
        _add_reduced(blocks, straight_indptr, straight_indices, straight_data, r_out, f, delta, False, out)
        _add_reduced(blocks, flipped_indptr, flipped_indices, flipped_data, r_out, f, delta, True, out)
