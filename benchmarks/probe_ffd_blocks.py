"""FFD 4x4x4 on CUDA: the one-point power-form kernel against the 8-points-a-thread block kernels
(the CPU path) forced on the GPU (``FFD._blocks_on_device``; by default the device-control-point
path takes them on CUDA since this probe measured it), with the control points from the host (the
64 coefficients by value: constant bank) and from the device (a ``wp.array``: global loads, the
graph-capturable path).

    python benchmarks/probe_ffd_blocks.py [--device cuda:0] [--sizes 1000000,10000000]

The question it answers: on the device path every point loads the 192 coefficient floats; a thread
that evaluates 8 points loads them once for 8. Two layouts of those 8: consecutive rows (the CPU's
SIMD blocks: 96-byte strided accesses across a warp) and strided by n/8 (coalesced; the CUDA
default for device control points). Printed per case: ms a frame (20 queued frames, median
of 5 batches), effective bandwidth (24 bytes a point) and its share of a device copy, and the largest
deviation from the one-point kernel with host control points.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import batch_time, copy_bandwidth  # noqa: E402


def strided_lanes_kernel(lanes: int):
    """A candidate timed beside the library's kernels: ``ffd_tricubic_power_strided_kernel`` with
    ``lanes`` points a thread (thread j takes the points j + k n/lanes) instead of 8. Why: Nsight
    Compute found the by-value one-point kernel issue-bound (89.6% of the issue slots) with 136 of
    its 362 instructions a warp spent loading coefficients (ULDC, LDC), which a thread of several
    points shares, while the 8-point kernel's 209 registers cut the occupancy to 12.5%. Every
    point is taken as inside (this probe's points are). Returns the by-value and the array
    overloads."""
    import warp as wp
    from warpdeform.kernels.space import ffd as K

    vec = wp.types.vector(length=lanes, dtype=wp.float32)

    rows = wp.types.matrix(shape=(3, lanes), dtype=wp.float32)

    @wp.func
    def chain(s: vec, t: vec, u: vec, coeffs: Any):
        # the library's power_chain8 for ``lanes`` lanes, the x, y, z chains as rows of a matrix
        d = rows()
        for a0 in range(4):
            y = rows()
            for b0 in range(4):
                k = (3 - a0) * 16 + (3 - b0) * 4
                for e in range(3):
                    z = vec(coeffs[k + 3][e])
                    for c0 in range(3):
                        z = wp.cw_mul(z, u) + vec(coeffs[k + 2 - c0][e])
                    if b0 == 0:
                        y[e] = z
                    else:
                        y[e] = wp.cw_mul(y[e], t) + z
            for e in range(3):
                if a0 == 0:
                    d[e] = y[e]
                else:
                    d[e] = wp.cw_mul(d[e], s) + y[e]
        return d

    @wp.kernel(enable_backward=False, module="unique")
    def ffd_power_strided_lanes_kernel(
        rest: wp.array(dtype=wp.vec3),
        coeffs: Any,
        center: wp.vec3,
        axes_inv: wp.mat33,
        stride: int,
        points: wp.array(dtype=wp.vec3),
    ):
        j = wp.tid()
        rx = vec(0.0)
        ry = vec(0.0)
        rz = vec(0.0)
        for k in range(lanes):
            x = rest[j + k * stride]
            rx[k] = x[0]
            ry[k] = x[1]
            rz[k] = x[2]
        dx = rx - vec(center[0])
        dy = ry - vec(center[1])
        dz = rz - vec(center[2])
        s = axes_inv[0, 0] * dx + axes_inv[0, 1] * dy + axes_inv[0, 2] * dz
        t = axes_inv[1, 0] * dx + axes_inv[1, 1] * dy + axes_inv[1, 2] * dz
        u = axes_inv[2, 0] * dx + axes_inv[2, 1] * dy + axes_inv[2, 2] * dz
        d = chain(s, t, u, coeffs)
        for k in range(lanes):
            points[j + k * stride] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])

    return (
        wp.overload(ffd_power_strided_lanes_kernel, {"coeffs": K.mat64x3}),
        wp.overload(ffd_power_strided_lanes_kernel, {"coeffs": wp.array(dtype=wp.vec3)}),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--sizes", default="1000000,10000000")
    args = ap.parse_args(argv)
    import warp as wp

    import warpdeform as wd

    wp.init()
    dev = wp.get_device(args.device)
    copy = copy_bandwidth(dev)
    print(f"device {dev.name}: copy {copy / 1e9:,.0f} GB/s")
    rng = np.random.default_rng(0)
    sync = lambda: wp.synchronize_device(dev)  # noqa: E731
    for n in (int(s) for s in args.sizes.split(",")):
        lattice = wd.Lattice(np.zeros(3), np.diag([2.0, 2.0, 2.0]), (4, 4, 4))
        ffd = wd.FFD(lattice, rng.uniform(0.1, 1.9, (n, 3)), device=dev)
        cp = lattice.control_points + rng.normal(0.0, 0.05, lattice.control_points.shape)
        cp_dev = wp.array(cp.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev)
        out = wp.empty(n, dtype=wp.vec3, device=dev)
        ref = ffd.deform(cp)
        cases = [(False, None, "one point"), (True, "rows", "8 rows/thread"), (True, "strided", "8 strided")]
        for blocks, layout, kind in cases:
            ffd._blocks_on_device = blocks
            ffd._block_layout = layout
            ffd._commands.clear()
            for label, arg in (("host cp", cp), ("device cp", cp_dev)):
                ffd.deform(arg, out=out)
                err = float(np.abs(out.numpy() - ref).max())
                t = batch_time(lambda arg=arg: ffd.deform(arg, out=out), sync, calls=20, batches=5)
                report(n, kind, label, t, err, copy)
        # the candidates: 2 and 4 points a thread (n a multiple of 4 here)
        for lanes in (2, 4):
            by_value, by_array = strided_lanes_kernel(lanes)
            nb = n // lanes
            for label, kernel, arg in (("host cp", by_value, cp), ("device cp", by_array, cp_dev)):
                coeffs = ffd._offsets_device(arg, host_param=True)
                if label == "device cp":  # the power-form coefficients computed on the device
                    coeffs = ffd._coeffs
                args = [ffd._rest, coeffs, ffd._center32, ffd._axes_inv32, nb, out]

                def launch(kernel=kernel, args=args, nb=nb):
                    wp.launch(kernel, dim=nb, inputs=args, device=dev)

                launch()
                err = float(np.abs(out.numpy()[: lanes * nb] - ref[: lanes * nb]).max())
                t = batch_time(launch, sync, calls=20, batches=5)
                report(n, f"{lanes} strided (cand.)", label, t, err, copy)
    return 0


def report(n: int, kind: str, label: str, t: float, err: float, copy: float) -> None:
    print(
        f"n={n:>11,} {kind:16} {label:10} {t * 1e3:8.3f} ms {24 * n / t / 1e9:7,.0f} GB/s "
        f"{24 * n / t / copy:5.0%} of copy  max deviation {err:.1e}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
