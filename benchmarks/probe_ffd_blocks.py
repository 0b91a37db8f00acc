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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import batch_time, copy_bandwidth  # noqa: E402


def rolled_kernel():
    """A candidate for the device-control-point path, timed beside the library's kernels: the
    strided 8-points-a-thread evaluation with the outer Horner loop kept rolled (a runtime trip
    count), so that the compiler cannot hoist all 192 coefficient loads. ptxas for sm_90 gives the
    library's array-coefficient kernels 128 (one point) and 254 (8 strided) registers against 32
    for the by-value one-point kernel: a quarter and an eighth of the occupancy. Every point is
    taken as inside (this probe's points are)."""
    import warp as wp
    from warpdeform.kernels.space import ffd as K

    @wp.kernel(enable_backward=False, module="unique")
    def ffd_power_strided_rolled_kernel(
        rest: wp.array(dtype=wp.vec3),
        coeffs: wp.array(dtype=wp.vec3),
        center: wp.vec3,
        axes_inv: wp.mat33,
        stride: int,
        outer: int,
        points: wp.array(dtype=wp.vec3),
    ):
        j = wp.tid()
        rx = K.vec8(0.0)
        ry = K.vec8(0.0)
        rz = K.vec8(0.0)
        for k in range(8):
            x = rest[j + k * stride]
            rx[k] = x[0]
            ry[k] = x[1]
            rz[k] = x[2]
        s, t, u = K.centred_lanes(rx, ry, rz, center, axes_inv)
        dispx = K.vec8(0.0)
        dispy = K.vec8(0.0)
        dispz = K.vec8(0.0)
        for a0 in range(outer):  # 4 at run time: not unrolled
            Yx = K.vec8(0.0)
            Yy = K.vec8(0.0)
            Yz = K.vec8(0.0)
            for b0 in range(4):
                k0 = (3 - a0) * 16 + (3 - b0) * 4
                c = coeffs[k0 + 3]
                Zx = K.vec8(c[0])
                Zy = K.vec8(c[1])
                Zz = K.vec8(c[2])
                for c0 in range(3):
                    c = coeffs[k0 + 2 - c0]
                    Zx = K.horner8(Zx, u, c[0])
                    Zy = K.horner8(Zy, u, c[1])
                    Zz = K.horner8(Zz, u, c[2])
                Yx = wp.cw_mul(Yx, t) + Zx
                Yy = wp.cw_mul(Yy, t) + Zy
                Yz = wp.cw_mul(Yz, t) + Zz
            dispx = wp.cw_mul(dispx, s) + Yx
            dispy = wp.cw_mul(dispy, s) + Yy
            dispz = wp.cw_mul(dispz, s) + Yz
        for k in range(8):
            points[j + k * stride] = wp.vec3(rx[k] + dispx[k], ry[k] + dispy[k], rz[k] + dispz[k])

    return ffd_power_strided_rolled_kernel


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
        # the rolled candidate (device control points; n a multiple of 8 here)
        kernel = rolled_kernel()
        ffd._offsets_device(cp_dev, host_param=True)  # the power-form coefficients, on the device
        coeffs = ffd._coeffs
        nb = n // 8
        args = [ffd._rest, coeffs, ffd._center32, ffd._axes_inv32, nb, 4, out]
        launch = lambda: wp.launch(kernel, dim=nb, inputs=args, device=dev)  # noqa: E731
        launch()
        err = float(np.abs(out.numpy()[: 8 * nb] - ref[: 8 * nb]).max())
        report(n, "8 strided rolled", "device cp", batch_time(launch, sync, calls=20, batches=5), err, copy)
    return 0


def report(n: int, kind: str, label: str, t: float, err: float, copy: float) -> None:
    print(
        f"n={n:>11,} {kind:16} {label:10} {t * 1e3:8.3f} ms {24 * n / t / 1e9:7,.0f} GB/s "
        f"{24 * n / t / copy:5.0%} of copy  max deviation {err:.1e}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
