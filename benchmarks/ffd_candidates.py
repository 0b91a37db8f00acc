"""Variants of FFD's CUDA column kernels (``kernels/space/ffd.py``) that ``probe_ffd_lean.py``
times beside them: the by-value chain without persistent threads (one column a thread), and the
library's two kernels compiled with other register caps. They reuse the library's functions, so
each differs from a library kernel in one choice only.

The candidates that issue 18's measurements compared before the library took the winners (the
grid-stride 4-points-a-thread kernel, vec3 shared tiles with and without persistence, the hoisted
tile at 255 registers, 2-vec3 offsets, 8 points a thread from a tile, the component-major layout
by value) are in this file's history, commit 0a42fa3; benchmarks/RESULTS.md has their numbers.
"""

from __future__ import annotations

import warp as wp
from warpdeform.kernels.space.ffd import (
    centred_lanes,
    column_lanes,
    ffd_tricubic_power_columns_kernel,
    ffd_tricubic_power_columns_shared_kernel,
    mat64x3,
    power_rows4,
    store_column,
)


@wp.kernel(enable_backward=False, grid_stride=False)
def one_column_value_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: mat64x3,
    center: wp.vec3,
    axes_inv: wp.mat33,
    points: wp.array2d(dtype=wp.vec3),
):
    """One column of 4 points a thread (no persistent loop, no prefetch), by value."""
    j = wp.tid()
    rx, ry, rz = column_lanes(rest, j)
    s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
    store_column(rx, ry, rz, power_rows4(s, t, u, coeffs, 0), points, j)


def _recompiled(kernel, name: str, registers: int | None):
    """``kernel``'s Python function compiled again with another register cap (None: ptxas's
    choice)."""
    return wp.kernel(
        kernel.func, enable_backward=False, grid_stride=False, cuda_max_registers=registers, name=name
    )


# by value: the library caps at 64 registers
VALUE_CAPS = {
    r: _recompiled(ffd_tricubic_power_columns_kernel, f"columns_value_r{r or 0}", r) for r in (None, 56)
}
# through the shared tile: the library caps at 80
SHARED_CAPS = {
    r: _recompiled(ffd_tricubic_power_columns_shared_kernel, f"columns_shared_r{r or 0}", r)
    for r in (None, 72, 64)
}
