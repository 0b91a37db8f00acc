"""Kernels of the Schur-complement direct solve (:mod:`warpdeform.linalg.schur`).

Conventions: every right-hand-side array is ``(kp, n)`` float64, one system per row, in the
solver's internal order (the interior unknowns leaf by leaf, then the separator), ``kp`` a
multiple of 3: a thread takes three systems at once (``group`` g: rows 3g, 3g+1, 3g+2), so that
each matrix entry it reads serves three products. Dense blocks are symmetric and stored flat;
entry ``(i, j)`` of a block of size ``m`` at ``offset`` sits at ``offset + j m + i`` (column-major,
the same as row-major for a symmetric block), so the 32 threads of a warp, consecutive ``i``, read
consecutive addresses.
"""

import warp as wp


@wp.func
def three_rows(a: wp.array2d(dtype=wp.float64), g: int, i: int):
    """Entries ``i`` of the rows ``3g, 3g+1, 3g+2`` of ``a``."""
    return wp.vec3d(a[3 * g, i], a[3 * g + 1, i], a[3 * g + 2, i])


@wp.func
def store_three_rows(a: wp.array2d(dtype=wp.float64), g: int, i: int, v: wp.vec3d):
    a[3 * g, i] = v[0]
    a[3 * g + 1, i] = v[1]
    a[3 * g + 2, i] = v[2]


@wp.kernel(enable_backward=False)
def schur_gather_kernel(
    b: wp.array2d(dtype=wp.float64),
    order: wp.array(dtype=wp.int32),
    # outputs
    out: wp.array2d(dtype=wp.float64),
):
    """``out[c, i] = b[c, order[i]]`` for the ``k`` rows of ``b``; rows ``k..kp-1`` of ``out`` are 0."""
    c, i = wp.tid()
    if c < b.shape[0]:
        out[c, i] = b[c, order[i]]
    else:
        out[c, i] = wp.float64(0.0)


@wp.kernel(enable_backward=False)
def schur_scatter_kernel(
    x: wp.array2d(dtype=wp.float64),
    order: wp.array(dtype=wp.int32),
    # outputs
    out: wp.array2d(dtype=wp.float64),
):
    """``out[c, order[i]] = x[c, i]`` for the rows of ``out``."""
    c, i = wp.tid()
    out[c, order[i]] = x[c, i]


@wp.kernel(enable_backward=False)
def schur_leaf_apply_kernel(
    inverses: wp.array(dtype=wp.float64),
    row_leaf: wp.array(dtype=wp.int32),
    leaf_start: wp.array(dtype=wp.int32),
    leaf_size: wp.array(dtype=wp.int32),
    leaf_offset: wp.array(dtype=wp.int64),
    src: wp.array2d(dtype=wp.float64),
    # outputs
    dst: wp.array2d(dtype=wp.float64),
):
    """``dst_D = blockdiag(A_dd^-1) src_D``: interior row ``r`` of leaf ``d`` (local index ``l``)
    gets ``sum_j (A_dd^-1)_{l j} src[start_d + j]`` for three systems."""
    g, r = wp.tid()
    d = row_leaf[r]
    start = leaf_start[d]
    m = leaf_size[d]
    base = leaf_offset[d] + wp.int64(r - start)
    acc = wp.vec3d()
    for j in range(m):
        acc += inverses[base + wp.int64(j) * wp.int64(m)] * three_rows(src, g, start + j)
    store_three_rows(dst, g, r, acc)


@wp.kernel(enable_backward=False)
def schur_sparse_residual_kernel(
    indptr: wp.array(dtype=wp.int32),
    columns: wp.array(dtype=wp.int32),
    values: wp.array(dtype=wp.float64),
    row_base: int,
    column_base: int,
    rhs: wp.array2d(dtype=wp.float64),
    known: wp.array2d(dtype=wp.float64),
    # outputs
    out: wp.array2d(dtype=wp.float64),
):
    """``out[row_base + i] = rhs[row_base + i] - sum_e values[e] known[column_base + columns[e]]``
    over the CSR row ``i`` (the coupling block ``A_SD`` or ``A_DS``), three systems."""
    g, i = wp.tid()
    row = row_base + i
    acc = three_rows(rhs, g, row)
    for e in range(indptr[i], indptr[i + 1]):
        acc -= values[e] * three_rows(known, g, column_base + columns[e])
    store_three_rows(out, g, row, acc)


@wp.kernel(enable_backward=False)
def schur_dense_partial_kernel(
    inverse: wp.array(dtype=wp.float64),
    size: int,
    chunk: int,
    base: int,
    src: wp.array2d(dtype=wp.float64),
    # outputs
    partial: wp.array3d(dtype=wp.float64),
):
    """Chunk ``q`` of the dense product ``S^-1 src_S``: ``partial[q, ., i] = sum_{j in chunk q}
    (S^-1)_{i j} src[base + j]`` for three systems (``S^-1`` symmetric, ``size`` x ``size``)."""
    g, q, i = wp.tid()
    j0 = q * chunk
    j1 = wp.min(j0 + chunk, size)
    acc = wp.vec3d()
    for j in range(j0, j1):
        acc += inverse[wp.int64(j) * wp.int64(size) + wp.int64(i)] * three_rows(src, g, base + j)
    partial[q, 3 * g, i] = acc[0]
    partial[q, 3 * g + 1, i] = acc[1]
    partial[q, 3 * g + 2, i] = acc[2]


@wp.kernel(enable_backward=False)
def schur_dense_reduce_kernel(
    partial: wp.array3d(dtype=wp.float64),
    base: int,
    # outputs
    out: wp.array2d(dtype=wp.float64),
):
    """``out[c, base + i] = sum_q partial[q, c, i]`` (in a fixed order: deterministic)."""
    c, i = wp.tid()
    acc = wp.float64(0.0)
    for q in range(partial.shape[0]):
        acc += partial[q, c, i]
    out[c, base + i] = acc
