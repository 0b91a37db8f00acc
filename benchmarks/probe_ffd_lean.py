"""FFD 4x4x4 at 10M points on CUDA: the library's column kernels (by value and through the
shared tile) through ``FFD.deform``, their recorded launches on several grids, and the variants of
``ffd_candidates.py`` (one column a thread; other register caps), each replayed (20 queued
frames, median of 5 batches).

    python benchmarks/probe_ffd_lean.py [--device cuda:0] [--sizes 10000000] [--match NAME,...]

Printed per case: ms a frame, effective bandwidth (24 bytes a point), share of a device copy,
largest deviation from the library's by-value result. A grid "a x b/SM" is a blocks of b threads
for each SM, persistent threads looping over the columns.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import batch_time, probe_device, probe_line  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--sizes", default="10000000")
    ap.add_argument("--match", default="", help="substrings of case names, comma-separated")
    args = ap.parse_args(argv)
    import ffd_candidates as C
    import warp as wp
    from warpdeform.kernels.space import ffd as K

    import warpdeform as wd

    dev, copy, sync = probe_device(args.device)
    rng = np.random.default_rng(0)
    match = [m for m in args.match.split(",") if m]
    sms = dev.sm_count if dev.is_cuda else 1
    for n in (int(s) for s in args.sizes.split(",")):
        n -= n % 4
        lattice = wd.Lattice(np.zeros(3), np.diag([2.0, 2.0, 2.0]), (4, 4, 4))
        ffd = wd.FFD(lattice, rng.uniform(0.1, 1.9, (n, 3)), device=dev)
        cp = lattice.control_points + rng.normal(0.0, 0.05, lattice.control_points.shape)
        cp_dev = wp.array(cp.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev)
        out = wp.empty(n, dtype=wp.vec3, device=dev)
        ref = ffd.deform(cp)
        ffd.deform(cp_dev)  # the device coefficients and their planes
        param = ffd._offsets_device(cp, host_param=True)
        planes, center, axes_inv = ffd._planes, ffd._center32, ffd._axes_inv32
        nb = n // 4
        r4, o4 = (wp.array(ptr=a.ptr, dtype=wp.vec3, shape=(4, nb), device=dev) for a in (ffd._rest, out))

        def recorded(kernel, dim, inputs, block_dim=256):
            cmd = wp.launch(
                kernel, dim=dim, inputs=inputs, outputs=[o4], device=dev, block_dim=block_dim, record_cmd=True
            )
            return cmd.launch

        cases = {
            "library value (deform)": lambda: ffd.deform(cp, out=out),
            "library device (deform)": lambda: ffd.deform(cp_dev, out=out),
            "one column value b256": recorded(C.one_column_value_kernel, nb, [r4, param, center, axes_inv]),
        }
        grids = ((4, 256), (8, 128), (2, 256), (3, 256))
        value = {64: K.ffd_tricubic_power_columns_kernel, **C.VALUE_CAPS}
        shared = {80: K.ffd_tricubic_power_columns_shared_kernel, **C.SHARED_CAPS}
        for label, kernels, data in (("value", value, param), ("shared", shared, planes)):
            for cap, kernel in kernels.items():
                for per_sm, b in grids:
                    threads = min(sms * per_sm * b, -(-nb // b) * b)
                    name = f"columns {label} r{cap or 'auto'} {per_sm}x{b}/SM"
                    cases[name] = recorded(kernel, threads, [r4, data, center, axes_inv, nb, threads], b)
        for kind, fn in cases.items():
            if match and not any(m in kind for m in match):
                continue
            out.zero_()
            fn()
            err = float(np.abs(out.numpy() - ref).max())
            t = batch_time(fn, sync, calls=20, batches=5)
            print(probe_line(n, kind, t, 24, copy, err), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
