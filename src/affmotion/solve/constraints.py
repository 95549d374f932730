"""Elimination of the interpolation conditions (paper Section 4.3).

The conditions ``[A | v](t_i) = keyframe_i`` are linear: ``B C = K`` with B the
M × n collocation matrix. Each condition i is given a *pivot* control point
π_i and solved for it, so that every motion

    C_π = Z_π F + W K,   C_free = F

meets the keyframes exactly, whatever the free coefficients F.

Once every keyframe interval holds an inserted knot, every condition owns a
control point that no other condition touches (the paper's decoupling) and
``Z_π`` has at most p entries per row: the map stays sparse and banded, and so
does the reduced Hessian ``Zᵀ H Z``. Conditions that cannot be decoupled (for
instance while knots are inserted one at a time) are solved jointly by a
column-pivoted QR factorisation of their rows; their pivot rows of Z are then
dense over the control points those conditions touch, which is fine for the
handful of keyframes this is meant for.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
"""

from __future__ import annotations

import copy

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.interpolate import BSpline

from .._kernel import compiled as _kernels
from .._kernel.banded import upper_blocks_to_lower_banded
from ..errors import ComputationError, InputError

__all__ = ["InterpolationConstraints"]

# Above this many block products the reduction of a non-decoupled problem
# would cost more than the problem is worth; refuse with advice instead.
_MAX_REDUCTION_PRODUCTS = 20_000_000


class InterpolationConstraints:
    """The affine map from free coefficients to all coefficients of interpolating motions.

    Parameters
    ----------
    knots : ndarray, shape (n + p + 1,)
    degree : int
    times : ndarray, shape (M,)
        Parameters of the keyframes, inside the knots' domain.
    targets : ndarray, shape (M, D)
        The keyframes' entries ``[A_i | v_i]`` flattened in C order.
    active : ndarray of bool, shape (D,)
        The entries that are optimised; the others stay as they are.

    Raises
    ------
    InputError
        When the conditions are dependent, or too many of them are coupled
        for an affordable elimination.
    """

    def __init__(
        self, knots: np.ndarray, degree: int, times: np.ndarray, targets: np.ndarray, active: np.ndarray
    ) -> None:
        lo, hi = knots[0], knots[-1]
        if times[0] < lo or times[-1] > hi:
            raise InputError(
                f"Keyframe times [{times[0]:g}, {times[-1]:g}] lie outside the motion's domain [{lo:g}, {hi:g}]."
            )
        n = knots.size - degree - 1
        self.n = n
        self.targets = targets
        self.active = active
        design = BSpline.design_matrix(times, knots, degree).tocsr()
        design.eliminate_zeros()
        pivots, rows, weights = self._pivots(design)
        is_pivot = np.zeros(n, dtype=bool)
        is_pivot[pivots] = True
        self.pivots = pivots
        self.free = np.flatnonzero(~is_pivot)
        self.is_pivot = is_pivot
        # rows (M_p × n_free) and weights (M_p × M) express C_π = rows @ F + weights @ K.
        self.pivot_rows = rows
        self.pivot_weights = weights
        position = np.full(n, -1)
        position[self.free] = np.arange(self.free.size)
        # Z (n × n_free): identity on free control points, pivot rows below.
        eye = sp.csr_array((np.ones(self.free.size), (self.free, np.arange(self.free.size))), shape=(n, self.free.size))
        scatter = sp.csr_array((np.ones(pivots.size), (pivots, np.arange(pivots.size))), shape=(n, pivots.size))
        self.Z = (eye + scatter @ rows).tocsr()
        self.Z.sort_indices()
        self._ZT = self.Z.T
        self._map = None
        # Index arrays of the free and pivot entries that are optimised, worked out once.
        self._free_cells = np.ix_(self.free, np.flatnonzero(active))
        self._pivot_cells = np.ix_(pivots, np.flatnonzero(active))
        self._pivot_targets = None

    def with_targets(self, targets: np.ndarray) -> InterpolationConstraints:
        """The same elimination through other keyframe values (M, D), sharing everything else.

        The pivots, Z and the reduction map depend only on the knots, the
        degree, the keyframe times and the active entries; an editor that moves
        keyframes reuses them (unchecked shape).
        """
        other = copy.copy(self)
        other.targets = targets
        other._pivot_targets = None
        return other

    @staticmethod
    def _pivots(design: sp.csr_array):
        """Pivot control points, and the rows and weights expressing them (see the module docstring)."""
        M, n = design.shape
        coo = design.tocoo()
        choice = _own_control_points(coo, M, n)
        decoupled = np.flatnonzero(choice >= 0)
        coupled = np.flatnonzero(choice < 0)
        parts = []
        if decoupled.size:
            parts.append(_solve_decoupled(coo, choice, decoupled, M, n))
        if coupled.size:
            parts.append(_solve_coupled(design.toarray()[coupled], coupled, choice[decoupled], M, n))
        pivots = np.concatenate([p for p, _, _ in parts])
        free = np.setdiff1d(np.arange(n), pivots)
        rows = [r[:, free] for _, r, _ in parts]
        weights = [w for _, _, w in parts]
        if decoupled.size and coupled.size:
            # A decoupled condition may touch a control point chosen as pivot by
            # the coupled ones; substitute that pivot's own expression.
            via = parts[0][1][:, parts[1][0]]
            rows[0] = rows[0] + via @ rows[1]
            weights[0] = weights[0] + via @ weights[1]
        rows = sp.vstack(rows).tocsr()
        weights = sp.vstack(weights).tocsr()
        order = np.argsort(pivots)
        return pivots[order], rows[order], weights[order]

    # --- maps between full and free coefficients --------------------------------------

    @property
    def n_free(self) -> int:
        """Number of free control points."""
        return self.free.size

    def project(self, coefficients: np.ndarray) -> np.ndarray:
        """Coefficients (n, D) with the pivot rows recomputed from the others, all entries."""
        out = coefficients.copy()
        out[self.pivots] = self.pivot_rows @ coefficients[self.free] + self.pivot_weights @ self.targets
        return out

    def free_values(self, coefficients: np.ndarray) -> np.ndarray:
        """The optimised unknowns F, shape (n_free, Da), of full coefficients (n, D)."""
        return coefficients[self.free][:, self.active]

    def coefficients(self, free: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Full coefficients (n, D) from unknowns F (n_free, Da); inactive entries from ``base``."""
        out = base.copy()
        if self._pivot_targets is None:  # W K over the active entries: fixed while the targets are
            self._pivot_targets = self.pivot_weights @ self.targets[:, self.active]
        out[self._free_cells] = free
        out[self._pivot_cells] = self.pivot_rows @ free + self._pivot_targets
        return out

    def step(self, free_step: np.ndarray) -> np.ndarray:
        """The change of all coefficients (n, D) caused by a change (n_free, Da) of the unknowns."""
        out = np.zeros((self.n, self.active.size))
        out[self._free_cells] = free_step
        out[self._pivot_cells] = self.pivot_rows @ free_step
        return out

    def reduce_gradient(self, gradient: np.ndarray) -> np.ndarray:
        """Zᵀ g over the active entries: (n, D) → (n_free, Da)."""
        return self._ZT @ gradient[:, self.active]

    # --- the reduced Hessian ----------------------------------------------------------

    def _reduction_map(self, width: int):
        """The sparse map from Hessian blocks (k, k+j) to reduced blocks (f, f+δ).

        The reduced Hessian is Σ_(k,l) Z[k]ᵀ Z[l] ⊗ H_kl; which block of H lands
        in which reduced block with which factor depends only on Z, so it is
        worked out once and applied to every Newton iteration's Hessian.
        """
        if self._map is not None and self._map[0] == width:
            return self._map[1:]
        Z = self.Z
        n = self.n
        counts = np.diff(Z.indptr)
        k = np.repeat(np.arange(n), width)
        j = np.tile(np.arange(width), n)
        keep = k + j < n
        k, j = k[keep], j[keep]
        source = k * width + j
        l = k + j
        pairs = counts[k] * counts[l]
        total = int(pairs.sum())
        if total > _MAX_REDUCTION_PRODUCTS:
            raise ComputationError(
                "Too many keyframe conditions are coupled for an affordable elimination; insert at least one "
                "knot into every keyframe interval first (insert='all')."
            )
        # Expand every block pair (k, l) into the products of Z's row k and row l entries.
        block = np.repeat(np.arange(k.size), pairs)
        offset = np.arange(total) - np.repeat(np.cumsum(pairs) - pairs, pairs)
        u = offset // counts[l][block]
        v = offset % counts[l][block]
        eu = Z.indptr[k[block]] + u
        ev = Z.indptr[l[block]] + v
        f, g = Z.indices[eu], Z.indices[ev]
        value = Z.data[eu] * Z.data[ev]
        src = source[block]
        # Only upper reduced blocks (f <= g) are kept. Every stored block H_kl
        # (l >= k) stands for the ordered pair (k, l) and, when l > k, for
        # (l, k) with H_lk = H_klᵀ, which lands at (g, f) transposed. Lower
        # landings of (k, k) are dropped: their mirror pair lands upper.
        off_diagonal = (l > k)[block]
        up = f <= g
        down = (f >= g) & off_diagonal
        band = int(np.abs(g - f).max()) + 1 if f.size else 1
        n_free = self.n_free
        shape = (n_free * band, n * width)
        straight = sp.csr_array((value[up], (f[up] * band + (g - f)[up], src[up])), shape=shape)
        flipped = sp.csr_array((value[down], (g[down] * band + (f - g)[down], src[down])), shape=shape)
        self._map = (width, straight, flipped, band)
        return straight, flipped, band

    def reduce_hessian(self, blocks: np.ndarray) -> tuple[np.ndarray, int]:
        """The reduced Hessian Zᵀ H Z in LAPACK lower banded storage.

        Parameters
        ----------
        blocks : ndarray, shape (n, p+1, E, E)
            Block-banded upper storage of H (see :class:`affmotion.objectives.assembly.Assembly`),
            over the active entries (E = Da) or over all D entries.

        Returns
        -------
        banded : ndarray, shape (u + 1, n_free * Da)
            ``banded[i - j, j] = Hr[i, j]`` for i >= j, ready for
            ``scipy.linalg.cholesky_banded(..., lower=True)``.
        u : int
            Half bandwidth.
        """
        n, width, E, _ = blocks.shape
        if E != self.active.sum():
            # Blocks over all D entries: keep the optimised ones.
            act = self.active
            blocks = blocks[:, :, act][:, :, :, act]
            E = blocks.shape[2]
        straight, flipped, band = self._reduction_map(width)
        if _kernels.large(n):
            return _kernels.reduce_to_banded(blocks, straight, flipped, band, self.n_free), band * E - 1
        sub = blocks.reshape(n * width, E * E)
        transposed = blocks.transpose(0, 1, 3, 2).reshape(n * width, E * E)
        reduced = (straight @ sub + flipped @ transposed).reshape(self.n_free, band, E, E)
        return upper_blocks_to_lower_banded(reduced)


def _own_control_points(coo: sp.coo_array, M: int, n: int) -> np.ndarray:
    """For each condition the control point it alone touches, with the largest coefficient; -1 where none."""
    column_count = np.bincount(coo.col, minlength=n)
    own = column_count[coo.col] == 1
    magnitude = np.where(own, np.abs(coo.data), -1.0)
    best = np.full(M, -1.0)
    np.maximum.at(best, coo.row, magnitude)
    choice = np.full(M, -1)
    pick = own & (magnitude == best[coo.row]) & (best[coo.row] > 0)
    choice[coo.row[pick]] = coo.col[pick]  # ties: any of them will do
    return choice


def _solve_decoupled(coo: sp.coo_array, choice: np.ndarray, decoupled: np.ndarray, M: int, n: int):
    """Decoupled rows: C_π = (K_i − Σ_{k≠π} B_ik C_k) / B_iπ, as (pivots, rows (·, n), weights (·, M))."""
    row_of = np.full(M, -1)
    row_of[decoupled] = np.arange(decoupled.size)
    mine = row_of[coo.row] >= 0
    at_pivot = mine & (coo.col == choice[coo.row])
    diag = np.empty(decoupled.size)
    diag[row_of[coo.row[at_pivot]]] = coo.data[at_pivot]
    others = mine & ~at_pivot
    r = row_of[coo.row[others]]
    rows = sp.csr_array((-coo.data[others] / diag[r], (r, coo.col[others])), shape=(decoupled.size, n))
    weights = sp.csr_array((1.0 / diag, (np.arange(decoupled.size), decoupled)), shape=(decoupled.size, M))
    return choice[decoupled], rows, weights


def _solve_coupled(block: np.ndarray, coupled: np.ndarray, taken_pivots: np.ndarray, M: int, n: int):
    """Coupled rows (block: their dense collocation rows), solved jointly by column-pivoted QR.

    Returns (pivots, rows (·, n), weights (·, M)) like :func:`_solve_decoupled`.
    """
    taken = np.zeros(n, dtype=bool)
    taken[taken_pivots] = True
    columns = np.flatnonzero(np.any(block != 0, axis=0) & ~taken)
    if columns.size < coupled.size:
        raise ComputationError(
            f"The {coupled.size} keyframe conditions at parameters that share control points "
            f"have only {columns.size} control points to satisfy them; insert knots."
        )
    _, r, perm = la.qr(block[:, columns], mode="economic", pivoting=True)
    if np.abs(r[coupled.size - 1, coupled.size - 1]) <= 1e-12 * np.abs(r[0, 0]):
        raise ComputationError("The keyframe conditions are dependent: two keyframes share a parameter value.")
    chosen = columns[perm[: coupled.size]]
    rest = block.copy()
    rest[:, chosen] = 0.0
    solve = la.lu_factor(block[:, chosen])
    weights = np.zeros((coupled.size, M))
    weights[:, coupled] = la.lu_solve(solve, np.eye(coupled.size))
    return chosen, sp.csr_array(-la.lu_solve(solve, rest)), sp.csr_array(weights)
