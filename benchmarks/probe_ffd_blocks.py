"""FFD 4x4x4 on CUDA: the one-point power-form kernel against the 8-points-a-thread block kernels
(the CPU path) forced on the GPU (``FFD._blocks_on_device``; by default the device-control-point
path takes them on CUDA since this probe measured it), with the control points from the host (the
64 coefficients by value: constant bank) and from the device (a ``wp.array``: global loads, the
graph-capturable path).

    python benchmarks/probe_ffd_blocks.py [--device cuda:0] [--sizes 1000000,10000000]

The question it answers: on the device path every point loads the 192 coefficient floats; a thread
that evaluates 8 points loads them once for 8. Two layouts of those 8: consecutive rows (the CPU's
SIMD blocks: 96-byte strided accesses across a warp) and the CUDA default, 4 points a thread in
columns of (4, n/4) views with persistent threads (coalesced; by value and through a shared
tile: see probe_ffd_lean.py for its candidates). Printed per
case: ms a frame (20 queued frames, median of 5 batches), effective bandwidth (24 bytes a point)
and its share of a device copy, and the largest deviation from the one-point kernel with host
control points.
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
    ap.add_argument("--sizes", default="1000000,10000000")
    args = ap.parse_args(argv)
    import warp as wp

    import warpdeform as wd

    dev, copy, sync = probe_device(args.device)
    rng = np.random.default_rng(0)
    for n in (int(s) for s in args.sizes.split(",")):
        lattice = wd.Lattice(np.zeros(3), np.diag([2.0, 2.0, 2.0]), (4, 4, 4))
        ffd = wd.FFD(lattice, rng.uniform(0.1, 1.9, (n, 3)), device=dev)
        cp = lattice.control_points + rng.normal(0.0, 0.05, lattice.control_points.shape)
        cp_dev = wp.array(cp.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev)
        out = wp.empty(n, dtype=wp.vec3, device=dev)
        ref = ffd.deform(cp)
        cases = [
            (False, None, "one point"),
            (True, "rows", "8 rows/thread"),
            (True, "columns", "4 columns"),
        ]
        for blocks, layout, kind in cases:
            ffd._blocks_on_device = blocks
            ffd._block_layout = layout
            ffd._commands.clear()
            for label, arg in (("host cp", cp), ("device cp", cp_dev)):
                ffd.deform(arg, out=out)
                err = float(np.abs(out.numpy() - ref).max())
                t = batch_time(lambda arg=arg: ffd.deform(arg, out=out), sync, calls=20, batches=5)
                print(probe_line(n, f"{kind} {label}", t, 24, copy, err))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
