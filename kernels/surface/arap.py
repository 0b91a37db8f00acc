"""As-rigid-as-possible kernels: the local step (per-cell rotation fit and energy), the
right-hand side of the global step, the packing between the mesh's vertices and the free unknowns
of the prefactored solve, and the vector updates of Anderson acceleration.

Layout shared with :mod:`warpdeform.surface.arap`:

- A *cell* ``k`` (one per vertex) owns a list of weighted rest edges ``(a, b, w, e_ab)``,
  ``e_ab = p_a - p_b``, stored flat and addressed by ``cell_start[k]:cell_end[k]``. For the
  "spokes" energy the list holds the one-ring edges ``(k, j)``; for "spokes and rims" it also
  holds the far edge of every triangle around ``k``. The cell energy is
  ``E_k = sum w ||(p'_a - p'_b) - R_k e_ab||^2``.
- The right-hand side of free unknown ``i`` is ``b_i = sum_r T[index_r] v_r`` over its rows
  ``rhs_start[i]:rhs_end[i]`` (``T`` is the per-vertex rotation table, or per-face sums of the
  corner rotations for "spokes and rims"), plus ``sum_f w_if p'_f`` over its constrained
  neighbours ``f`` (the fixed part moved to the right-hand side).

Start and end arrays are separate (not one offsets array) so that a CPU launch can be split into
contiguous chunks that each see their own slice of every per-element array from index 0.
"""

import warp as wp

from ..math import newton_polar_rotation

cell_rotation = newton_polar_rotation(False, 1.0e-6)
"""The cell rotation: plain Newton steps (a one-ring's covariance is close to a rotation times a
near-isotropic stretch: scaling would cost more than it saves) stopped once a step is below 1e-3
in Frobenius norm (the error after it is about half its square, ~5e-7, float32 round-off)."""


@wp.kernel(enable_backward=False)
def arap_local_step_kernel(
    points: wp.array(dtype=wp.vec3),
    cell_start: wp.array(dtype=wp.int32),
    cell_end: wp.array(dtype=wp.int32),
    edge_a: wp.array(dtype=wp.int32),
    edge_b: wp.array(dtype=wp.int32),
    edge_weight: wp.array(dtype=wp.float32),
    edge_rest: wp.array(dtype=wp.vec3),
    # outputs
    rotations: wp.array(dtype=wp.mat33),
    energies: wp.array(dtype=wp.float32),
):
    """Per cell k: ``A_k = sum w e'_ab e_ab^T`` (the transpose of Sorkine & Alexa's covariance
    ``S_k = sum w e_ab e'_ab^T``, so ``R_k = V U^T`` for ``S_k = U Sigma V^T`` is the polar factor
    of ``A_k``), ``R_k`` from :func:`cell_rotation`, and the cell energy
    ``E_k = sum w ||e'_ab - R_k e_ab||^2`` from a second pass over the cell's edges."""
    k = wp.tid()
    lo = cell_start[k]
    hi = cell_end[k]
    A = wp.mat33(0.0)
    for r in range(lo, hi):
        A += edge_weight[r] * wp.outer(points[edge_a[r]] - points[edge_b[r]], edge_rest[r])
    R = cell_rotation(A)
    e = wp.float32(0.0)
    for r in range(lo, hi):
        d = points[edge_a[r]] - points[edge_b[r]] - R * edge_rest[r]
        e += edge_weight[r] * wp.dot(d, d)
    rotations[k] = R
    energies[k] = e


@wp.kernel(enable_backward=False)
def face_rotation_sum_kernel(
    rotations: wp.array(dtype=wp.mat33),
    faces: wp.array(dtype=wp.int32, ndim=2),
    # outputs
    face_sums: wp.array(dtype=wp.mat33),
):
    """Per triangle t = (a, b, c): ``R_a + R_b + R_c``, the rotations of the three cells whose
    "spokes and rims" energy holds t's edges."""
    t = wp.tid()
    face_sums[t] = rotations[faces[t, 0]] + rotations[faces[t, 1]] + rotations[faces[t, 2]]


@wp.kernel(enable_backward=False)
def arap_rhs_kernel(
    table: wp.array(dtype=wp.mat33),
    points: wp.array(dtype=wp.vec3),
    rhs_start: wp.array(dtype=wp.int32),
    rhs_end: wp.array(dtype=wp.int32),
    rhs_index: wp.array(dtype=wp.int32),
    rhs_vector: wp.array(dtype=wp.vec3),
    fixed_start: wp.array(dtype=wp.int32),
    fixed_end: wp.array(dtype=wp.int32),
    fixed_index: wp.array(dtype=wp.int32),
    fixed_weight: wp.array(dtype=wp.float32),
    # outputs
    rhs: wp.array2d(dtype=wp.float64),
):
    """Per free unknown i, row i of the right-hand side ``(m, 3)`` of the reduced system
    ``Q_ff x_f = rhs`` in float64: ``rhs_i = sum_r T[index_r] v_r + sum_f w_if p'_f``."""
    i = wp.tid()
    b = wp.vec3(0.0)
    for r in range(rhs_start[i], rhs_end[i]):
        b += table[rhs_index[r]] * rhs_vector[r]
    out = wp.vec3d(b)
    for r in range(fixed_start[i], fixed_end[i]):
        out += wp.float64(fixed_weight[r]) * wp.vec3d(points[fixed_index[r]])
    rhs[i, 0] = out[0]
    rhs[i, 1] = out[1]
    rhs[i, 2] = out[2]


@wp.kernel(enable_backward=False)
def scatter_free_kernel(
    unknowns: wp.array2d(dtype=wp.float64),
    free_index: wp.array(dtype=wp.int32),
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """``points[free_index[i]] = unknowns[i]`` (float64 ``(m, 3)`` unknowns back into the float32
    points)."""
    i = wp.tid()
    points[free_index[i]] = wp.vec3(float(unknowns[i, 0]), float(unknowns[i, 1]), float(unknowns[i, 2]))


@wp.kernel(enable_backward=False)
def gather_free_kernel(
    points: wp.array(dtype=wp.vec3),
    free_index: wp.array(dtype=wp.int32),
    # outputs
    unknowns: wp.array2d(dtype=wp.float64),
):
    """``unknowns[i] = points[free_index[i]]`` (the free part of the current iterate)."""
    i = wp.tid()
    p = points[free_index[i]]
    unknowns[i, 0] = wp.float64(p[0])
    unknowns[i, 1] = wp.float64(p[1])
    unknowns[i, 2] = wp.float64(p[2])


@wp.kernel(enable_backward=False)
def set_rows_kernel(
    values: wp.array(dtype=wp.vec3),
    index: wp.array(dtype=wp.int32),
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """``points[index[i]] = values[i]`` (the constrained positions)."""
    i = wp.tid()
    points[index[i]] = values[i]


@wp.kernel(enable_backward=False)
def offset_points_kernel(
    points: wp.array(dtype=wp.vec3),
    offset: wp.vec3,
    # outputs
    out: wp.array(dtype=wp.vec3),
):
    """``out[i] = points[i] + offset`` (device points are stored relative to the rest shape's
    centre, which keeps float32 precision far from the origin)."""
    i = wp.tid()
    out[i] = points[i] + offset


@wp.func
def row3(a: wp.array2d(dtype=wp.float64), i: int) -> wp.vec3d:
    return wp.vec3d(a[i, 0], a[i, 1], a[i, 2])


@wp.kernel(enable_backward=False)
def anderson_update_kernel(
    current: wp.array2d(dtype=wp.float64),
    mapped: wp.array2d(dtype=wp.float64),
    slot: int,
    # outputs
    previous_residual: wp.array(dtype=wp.vec3d),
    previous_mapped: wp.array(dtype=wp.vec3d),
    history_residual: wp.array2d(dtype=wp.vec3d),
    history_mapped: wp.array2d(dtype=wp.vec3d),
):
    """One Anderson history update (Peng et al. 2018, with ``G`` one local/global step).

    With ``f = G(x) - x`` (``mapped - current``), stores ``dF = f - f_prev`` and
    ``dG = G(x) - G(x_prev)`` in column ``slot`` (when ``slot >= 0``), then ``f_prev = f`` and
    ``G_prev = G(x)``. Histories are ``(m, depth)``: element-major, so CPU launches split by rows.
    """
    i = wp.tid()
    g = row3(mapped, i)
    f = g - row3(current, i)
    if slot >= 0:
        history_residual[i, slot] = f - previous_residual[i]
        history_mapped[i, slot] = g - previous_mapped[i]
    previous_residual[i] = f
    previous_mapped[i] = g


vec8d = wp.types.vector(length=8, dtype=wp.float64)
ANDERSON_MAX_DEPTH = 8
"""Most stored differences of Anderson acceleration (the width of the dot accumulators)."""


@wp.kernel(enable_backward=False)
def anderson_dots_kernel(
    history_residual: wp.array2d(dtype=wp.vec3d),
    residual: wp.array(dtype=wp.vec3d),
    slot: int,
    count: int,
    stride: int,
    # outputs
    dots: wp.array(dtype=wp.float64),
):
    """Rows of the Anderson least-squares system: ``dots[j] += <dF_slot, dF_j>`` and
    ``dots[8 + j] += <dF_j, f>`` for the ``count`` stored columns, each thread over the elements
    ``t, t + stride, ...`` with one atomic add per sum (``dots`` zeroed before)."""
    t = wp.tid()
    n = residual.shape[0]
    gram = vec8d()
    proj = vec8d()
    i = t
    while i < n:
        new = history_residual[i, slot]
        f = residual[i]
        for j in range(count):
            col = history_residual[i, j]
            gram[j] = gram[j] + wp.dot(new, col)
            proj[j] = proj[j] + wp.dot(col, f)
        i += stride
    for j in range(count):
        wp.atomic_add(dots, j, gram[j])
        wp.atomic_add(dots, 8 + j, proj[j])


@wp.kernel(enable_backward=False)
def anderson_mix_kernel(
    mapped: wp.array2d(dtype=wp.float64),
    history_mapped: wp.array2d(dtype=wp.vec3d),
    coefficients: wp.array(dtype=wp.float64),
    count: int,
    # outputs
    mixed: wp.array2d(dtype=wp.float64),
):
    """The Anderson iterate ``x = G(x_k) - sum_j theta_j dG_j`` over ``count`` columns."""
    i = wp.tid()
    x = row3(mapped, i)
    for j in range(count):
        x -= coefficients[j] * history_mapped[i, j]
    mixed[i, 0] = x[0]
    mixed[i, 1] = x[1]
    mixed[i, 2] = x[2]


@wp.kernel(enable_backward=False)
def fill_identity_kernel(
    # outputs
    rotations: wp.array(dtype=wp.mat33),
):
    """``rotations[k] = I`` (the rotations of the rest shape)."""
    k = wp.tid()
    rotations[k] = wp.identity(n=3, dtype=float)


@wp.kernel(enable_backward=False)
def strided_sum_kernel(
    values: wp.array(dtype=wp.float32),
    stride: int,
    slot: int,
    # outputs
    total: wp.array(dtype=wp.float64),
):
    """``total[slot] += sum_k values[t + k stride]`` per thread t, in float64 (a two-level sum:
    ``stride`` threads, one atomic add each; ``total[slot]`` zeroed before)."""
    t = wp.tid()
    s = wp.float64(0.0)
    i = t
    n = values.shape[0]
    while i < n:
        s += wp.float64(values[i])
        i += stride
    wp.atomic_add(total, slot, s)
