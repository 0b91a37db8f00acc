r"""A direct solve for GPUs without triangular solves: dense Schur complements over a dissection.

Sparse triangular solves, however well ordered, run as long chains of dependent rows: on a GPU
each row waits for the rows it depends on, and a nested-dissection factor of a 100k-vertex surface
has chains of a few thousand rows (cholespy's CUDA solves of the 134k-vertex Igea take 5.7 ms, for
well under a millisecond of memory traffic). The ``"schur"`` backend trades them for dense
products, which a GPU runs at its memory bandwidth.

The method (substructuring; Saad 2003, Sec. 14.2). Geometric dissection
(:func:`dissection`: recursive median splits, each leaving a vertex separator) splits the
unknowns into *leaves* ``D_1 .. D_p`` that are pairwise uncoupled and the union ``S`` of the
separators. In that order

.. math::

    A = \begin{pmatrix} A_{DD} & A_{DS} \\ A_{SD} & A_{SS} \end{pmatrix},\qquad
    A_{DD} = \mathrm{blockdiag}(A_{11}, \dots, A_{pp}),

and with the Schur complement :math:`\Sigma = A_{SS} - A_{SD} A_{DD}^{-1} A_{DS}` (symmetric
positive definite when ``A`` is) the solve of ``A x = b`` is

.. math::

    y_D = A_{DD}^{-1} b_D,\quad x_S = \Sigma^{-1}(b_S - A_{SD}\, y_D),\quad
    x_D = A_{DD}^{-1}(b_D - A_{DS}\, x_S).

The constructor computes, on the CPU in float64, the dense inverses :math:`A_{dd}^{-1}` (one per
leaf, from a Cholesky factorization) and :math:`\Sigma^{-1}` (:math:`\Sigma` assembled leaf by
leaf from the small dense products over each leaf's separator neighbours), and uploads them. A
solve is then seven kernel launches: two block-diagonal dense products, one dense product with
:math:`\Sigma^{-1}` (split over column chunks, summed in a fixed order: deterministic), two sparse
coupling products, and the gather/scatter between the caller's order and the internal one. Every
launch has one thread per unknown and system triple, with no dependencies between threads.

Cost: the device holds and each solve reads :math:`2\sum_d |D_d|^2 + |S|^2` float64 numbers (on
Igea, 134k vertices, with 512-unknown leaves: 49M entries in the leaves and 146M in
:math:`\Sigma^{-1}`, |S| = 12,077; 1.95 GB a solve, well under a millisecond on an H100). The
leaf size is chosen to minimize that count (``leaf="auto"``). The precompute is dominated by the
dense inverse of :math:`\Sigma`, :math:`O(|S|^3)`: seconds at 100k unknowns on a many-core host,
and the memory grows as about :math:`n^2 / \mathrm{leaf}`: use it for the GPU at up to a few
hundred thousand unknowns; on the CPU, and beyond, the sparse backends are the better choice.

References:
    Y. Saad, *Iterative Methods for Sparse Linear Systems*, 2nd ed., SIAM, 2003, Sec. 14.2 (Schur
    complement, substructuring).
    A. George, "Nested dissection of a regular finite element mesh", SIAM J. Numer. Anal. 10(2),
    1973 (separators of meshes).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from ..core import validate as V
from .solvers import Factorization, FactorizationError, register_backend

__all__ = ["SchurComplement", "dissection", "graph_coordinates"]

LEAF_CANDIDATES = (128, 256, 512, 1024, 2048)


# ============================================================================ dissection
def dissection(points: np.ndarray, A: Any, leaf: int) -> list[tuple[np.ndarray, bool]]:
    """Geometric nested dissection of the unknowns of the symmetric sparse ``A`` sitting at
    ``points``: the parts in post-order, each ``(indices, is_separator)``.

    A set larger than ``leaf`` is split at the median of its bounding box's longest axis; its
    unknowns on the lower side that are coupled (through ``A``'s sparsity) to the upper side
    form the separator, emitted after both halves, which are split in turn. A set that cannot be
    split (every coordinate equal) becomes a leaf. Leaves are pairwise uncoupled: every coupling
    between two of them would cross a split and was cut off by its separator.
    """
    A = sp.csr_matrix(A)
    m = A.shape[0]
    indptr, indices = A.indptr, A.indices
    deg = np.diff(indptr)
    upper = np.zeros(m, dtype=bool)
    out: list[tuple[np.ndarray, bool]] = []
    stack: list[tuple[np.ndarray, bool]] = [(np.arange(m), False)]
    # iterative post-order: a separator is pushed below both halves, so it is popped after them
    while stack:
        S, is_separator = stack.pop()
        if is_separator or len(S) <= leaf:
            out.append((S, is_separator))
            continue
        x = points[S, int(np.argmax(np.ptp(points[S], axis=0)))]
        hi = x > np.median(x)
        if hi.all() or not hi.any():
            out.append((S, False))
            continue
        lower, higher = S[~hi], S[hi]
        upper[higher] = True
        cnt = deg[lower]
        first = np.repeat(indptr[lower], cnt)
        step = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        touching = upper[indices[first + step]]
        upper[higher] = False
        on_cut = np.zeros(len(lower), dtype=bool)
        on_cut[np.repeat(np.arange(len(lower)), cnt)[touching]] = True
        stack.append((lower[on_cut], True))
        stack.append((higher, False))
        stack.append((lower[~on_cut], False))
    return out


def graph_coordinates(A: Any) -> np.ndarray:
    """``(n, 3)`` stand-in coordinates for a matrix without geometry: hop distances in ``A``'s
    sparsity graph from three far-apart unknowns (a double sweep from unknown 0, then the unknown
    farthest from both ends). Unreachable unknowns get distance ``n``."""
    from scipy.sparse.csgraph import shortest_path

    n = A.shape[0]
    G = sp.csr_matrix(A, copy=True)
    G.data = np.ones_like(G.data)

    def hops(i: int) -> np.ndarray:
        d = shortest_path(G, unweighted=True, indices=i, directed=False)
        return np.where(np.isfinite(d), d, n)

    d0 = hops(0)
    a = int(np.argmax(np.where(d0 < n, d0, -1)))
    da = hops(a)
    b = int(np.argmax(np.where(da < n, da, -1)))
    db = hops(b)
    c = int(np.argmax(np.where((da < n) & (db < n), np.minimum(da, db), -1)))
    return np.stack([da, db, hops(c)], axis=1)


# ============================================================================ dense algebra
def _spd_inverse(a: np.ndarray, what: str) -> np.ndarray:
    """The inverse of the symmetric positive definite ``a`` (float64, C-contiguous, overwritten),
    through LAPACK's Cholesky (``dpotrf``, ``dpotri``), made symmetric in place."""
    from scipy.linalg import lapack

    at = a.T  # Fortran-ordered view of the same (symmetric) matrix: LAPACK works in place
    c, info = lapack.dpotrf(at, lower=1, overwrite_a=1, clean=0)
    if info != 0:
        raise FactorizationError(
            f"the matrix is not positive definite: the Cholesky factorization of {what} failed "
            f"at its pivot {info} (LAPACK dpotrf info={info})"
        )
    inv, info = lapack.dpotri(c, lower=1, overwrite_c=1)
    if info != 0:
        raise FactorizationError(f"the inverse of {what} failed (LAPACK dpotri info={info})")
    # inv[i, j] holds the inverse for i >= j: copy the lower triangle up, a block of rows at a time
    m = inv.shape[0]
    for r0 in range(0, m, 1024):
        r1 = min(m, r0 + 1024)
        block = inv[r0:r1, r0:r1]
        block[...] = np.tril(block) + np.tril(block, -1).T
        inv[r0:r1, r1:] = inv[r1:, r0:r1].T
    return np.ascontiguousarray(inv.T)  # symmetric: the C-ordered view, no copy


def _dense_entries(parts: list[tuple[np.ndarray, bool]]) -> int:
    """The float64 numbers a solve over this dissection reads: ``2 sum_d |D_d|^2 + |S|^2``."""
    leaves = np.array([len(S) for S, sep in parts if not sep], dtype=np.int64)
    separator = sum(len(S) for S, sep in parts if sep)
    return int(2 * np.sum(leaves**2) + separator * separator)


# ============================================================================ the backend
@register_backend
class SchurComplement(Factorization):
    """Direct solve on a Warp device by dense Schur complements over a geometric dissection (see
    the module docstring for the method, its cost and its references).

    Args:
        A: ``(n, n)`` symmetric positive definite CSR matrix (validated by
            :func:`~warpdeform.linalg.factorize`).
        device: the Warp device of the solves (``None``: Warp's default). Meant for CUDA; on the
            CPU device it is exact but slower than ``"scipy"``.
        points: ``(n, 3)`` positions of the unknowns (the mesh's vertices for a mesh Laplacian),
            used to dissect; ``None`` takes :func:`graph_coordinates` of ``A``.
        leaf: largest leaf size, or ``"auto"`` (default): the size among 128 to 2048 that needs the
            fewest dense entries.
        max_entries: refuse (``ValueError``) a dissection needing more dense float64 entries
            than this (default 5e8: 4 GB on the device).

    Attributes:
        leaf: the leaf size used; ``separator_size``: ``|S|``; ``leaf_count``: ``p``;
        ``dense_entries``: the float64 numbers the device holds and each solve reads.

    Raises:
        FactorizationError: ``A`` is not positive definite (a leaf block or the Schur complement
            has no Cholesky factorization).
        ValueError: bad ``points``, ``leaf`` or ``max_entries``; a dissection too large.
    """

    name = "schur"
    spd_only = True
    on_device = True

    def __init__(
        self,
        A: sp.csr_matrix,
        *,
        device: Any = None,
        points: Any = None,
        leaf: int | str = "auto",
        max_entries: float = 5e8,
    ):
        super().__init__(A)
        import warp as wp

        from ..core.device import get_device

        self.device = get_device(device)
        n = self.n
        P = graph_coordinates(A) if points is None else V.points_array("points", points, n)
        max_entries = V.positive_float("max_entries", max_entries)
        if isinstance(leaf, str):
            if leaf != "auto":
                raise ValueError(f"leaf must be a positive integer or 'auto', got {leaf!r}")
            best = None
            for cand in LEAF_CANDIDATES:
                parts = dissection(P, A, cand)
                cost = _dense_entries(parts)
                if best is None or cost < best[0]:
                    best = (cost, cand, parts)
            _, self.leaf, parts = best
        else:
            self.leaf = V.positive_int("leaf", leaf)
            parts = dissection(P, A, self.leaf)
        self.dense_entries = _dense_entries(parts)
        if self.dense_entries > max_entries:
            raise ValueError(
                f"the dissection of this {n}-unknown matrix needs {self.dense_entries:,} dense float64 "
                f"entries (more than max_entries={max_entries:.3g}); raise max_entries or use a sparse "
                "backend ('cholespy', 'scipy')"
            )
        leaves = [S for S, sep in parts if not sep and len(S)]
        separator = [S for S, sep in parts if sep and len(S)]
        sizes = np.array([len(S) for S in leaves], dtype=np.int64)
        interior = np.concatenate(leaves) if leaves else np.zeros(0, dtype=np.int64)
        sep_idx = np.concatenate(separator) if separator else np.zeros(0, dtype=np.int64)
        order = np.concatenate([interior, sep_idx]).astype(np.int64)
        nD, s = len(interior), len(sep_idx)
        self.leaf_count, self.separator_size = len(leaves), s
        Ap = A[order][:, order].tocsr()
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        offsets = np.concatenate([[0], np.cumsum(sizes**2)[:-1]]).astype(np.int64)
        inverses = np.empty(int(np.sum(sizes**2)), dtype=np.float64)
        A_DS = Ap[:nD, nD:].tocsr()
        sigma = Ap[nD:, nD:].toarray() if s else None
        for d, (start, m, off) in enumerate(zip(starts, sizes, offsets)):
            block = Ap[start : start + m, start : start + m].toarray()
            inv = _spd_inverse(block, f"leaf {d} ({m} unknowns)")
            inverses[off : off + m * m] = inv.reshape(-1)
            if s:
                coupling = A_DS[start : start + m]
                cols = np.unique(coupling.indices)
                if len(cols):
                    C = coupling[:, cols].toarray()  # (m, |B_d|)
                    sigma[np.ix_(cols, cols)] -= C.T @ (inv @ C)
        sigma_inv = _spd_inverse(sigma, f"the Schur complement ({s} separator unknowns)") if s else None

        # device arrays
        dev = self.device
        arr = lambda x, dtype: wp.array(x, dtype=dtype, device=dev)  # noqa: E731
        self._order = arr(order.astype(np.int32), wp.int32)
        self._nD, self._s = nD, s
        one = lambda x, dtype: x if len(x) else np.zeros(1, dtype)  # noqa: E731
        self._inverses = arr(one(inverses, np.float64), wp.float64)
        row_leaf = np.repeat(np.arange(len(sizes), dtype=np.int32), sizes)
        self._row_leaf = arr(one(row_leaf, np.int32), wp.int32)
        self._leaf_start = arr(one(starts.astype(np.int32), np.int32), wp.int32)
        self._leaf_size = arr(one(sizes.astype(np.int32), np.int32), wp.int32)
        self._leaf_offset = arr(one(offsets, np.int64), wp.int64)
        A_SD = Ap[nD:, :nD].tocsr()
        self._coupling = {}
        for key, M in (("SD", A_SD), ("DS", A_DS)):
            self._coupling[key] = (
                arr(M.indptr.astype(np.int32), wp.int32),
                arr(one(M.indices.astype(np.int32), np.int32), wp.int32),
                arr(one(M.data.astype(np.float64), np.float64), wp.float64),
            )
        self._sigma_inv = arr(sigma_inv.reshape(-1), wp.float64) if s else None
        self._chunks = max(1, min(s, -(-262144 // max(s, 1)))) if s else 0
        self._chunk = -(-s // self._chunks) if s else 0
        self._buffers: dict[int, tuple[Any, ...]] = {}

    def _work(self, kp: int) -> tuple[Any, ...]:
        """Internal ``(kp, n)`` buffers (gathered right-hand side, work, solution) and the dense
        product's partial sums, made once per padded system count."""
        import warp as wp

        if kp not in self._buffers:
            z = lambda *shape: wp.zeros(shape, dtype=wp.float64, device=self.device)  # noqa: E731
            partial = z(max(self._chunks, 1), kp, max(self._s, 1))
            self._buffers[kp] = (z(kp, self.n), z(kp, self.n), z(kp, self.n), partial)
        return self._buffers[kp]

    def _solve_host(self, b: np.ndarray) -> np.ndarray:
        b_rows, x_rows = self._row_buffers(b.shape[1])
        b_rows.assign(np.ascontiguousarray(b.T))
        self._solve_rows(b_rows, x_rows)
        return np.ascontiguousarray(x_rows.numpy().T)

    def _solve_rows(self, b_rows: Any, x_rows: Any) -> None:
        import warp as wp

        from ..kernels.linalg import schur as K

        k = b_rows.shape[0]
        kp = 3 * (-(-k // 3))
        groups = kp // 3
        g, w, x, partial = self._work(kp)
        dev, nD, s, n = self.device, self._nD, self._s, self.n
        wp.launch(K.schur_gather_kernel, dim=(kp, n), inputs=[b_rows, self._order], outputs=[g], device=dev)
        leaf_args = [self._inverses, self._row_leaf, self._leaf_start, self._leaf_size, self._leaf_offset]
        leaf_apply = lambda src, dst: wp.launch(  # noqa: E731
            K.schur_leaf_apply_kernel, dim=(groups, nD), inputs=[*leaf_args, src], outputs=[dst], device=dev
        )
        if not s:  # one leaf, no separator: x = A^-1 b densely
            leaf_apply(g, x)
        else:
            if nD:
                leaf_apply(g, w)  # y_D = A_DD^-1 b_D
            SD, DS = self._coupling["SD"], self._coupling["DS"]
            # w_S = b_S - A_SD y_D
            wp.launch(
                K.schur_sparse_residual_kernel,
                dim=(groups, s),
                inputs=[*SD, nD, 0, g, w],
                outputs=[w],
                device=dev,
            )
            # x_S = Sigma^-1 w_S, in column chunks summed in a fixed order
            wp.launch(
                K.schur_dense_partial_kernel,
                dim=(groups, self._chunks, s),
                inputs=[self._sigma_inv, s, self._chunk, nD, w],
                outputs=[partial],
                device=dev,
            )
            wp.launch(K.schur_dense_reduce_kernel, dim=(kp, s), inputs=[partial, nD], outputs=[x], device=dev)
            if nD:  # x_D = A_DD^-1 (b_D - A_DS x_S)
                wp.launch(
                    K.schur_sparse_residual_kernel,
                    dim=(groups, nD),
                    inputs=[*DS, 0, nD, g, x],
                    outputs=[w],
                    device=dev,
                )
                leaf_apply(w, x)
        wp.launch(K.schur_scatter_kernel, dim=(k, n), inputs=[x, self._order], outputs=[x_rows], device=dev)
