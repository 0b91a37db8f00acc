"""The library's LBS / DQS vertex kernels (``kernels/skinning/blend.py``, compiled without Warp's
grid-stride loop) compiled again with it, for ``probe_skinning_lean.py`` to time side by side: one
choice apart, from the same functions.

Persistent threads that load the next vertex's influences while blending the current one were
measured too (0.209 / 0.234 ms for DQS / LBS at 10M vertices on an H100: no better than the lean
kernels); they are in this file's history, commit 0a42fa3.
"""

from __future__ import annotations

import warp as wp
from warpdeform.kernels.skinning.blend import LAYOUTS, dqs_kernel, lbs_kernel

GRID_STRIDE = {
    method: wp.overload(
        wp.kernel(kernel.func, enable_backward=False, grid_stride=True, name=f"{method}_grid_stride_kernel"),
        LAYOUTS["vec4"],
    )
    for method, kernel in (("lbs", lbs_kernel), ("dqs", dqs_kernel))
}
