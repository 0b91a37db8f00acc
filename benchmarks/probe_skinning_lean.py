"""LBS / DQS at k = 4 on CUDA, 10M vertices, 64 joints: the library's vertex kernels (no
grid-stride loop) at several block sizes against the same kernels with Warp's grid-stride loop
(``skinning_candidates.py``), each launch recorded once and replayed (20 queued, median of 5).

    python benchmarks/probe_skinning_lean.py [--device cuda:0] [--sizes 10000000]

Printed per case: ms a launch, effective bandwidth (56 bytes a vertex: rest 12, influences 32,
output 12), its share of a device copy, largest deviation from the library kernel.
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
    ap.add_argument("--joints", type=int, default=64)
    args = ap.parse_args(argv)
    import skinning_candidates as C
    import warp as wp
    from warpdeform.kernels.skinning.blend import VERTEX_KERNELS

    dev, copy, sync = probe_device(args.device)
    rng = np.random.default_rng(0)
    J = args.joints
    for n in (int(s) for s in args.sizes.split(",")):
        w = rng.uniform(0.0, 1.0, (n, 4)).astype(np.float32)
        w[rng.uniform(size=n) < 0.3, 3] = 0.0
        w = -np.sort(-w, axis=1)
        w /= w.sum(axis=1, keepdims=True)
        rest = wp.array(rng.normal(size=(n, 3)).astype(np.float32), dtype=wp.vec3, device=dev)
        idx = wp.array(rng.integers(0, J, (n, 4)).astype(np.uint32), dtype=wp.vec4ui, device=dev)
        wts = wp.array(w, dtype=wp.vec4, device=dev)
        rows = wp.array(rng.normal(size=(J, 3, 4)).astype(np.float32), dtype=wp.vec4, device=dev)
        q = rng.normal(size=(J, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        dq = np.stack([q, rng.normal(size=(J, 4)) * 0.1], axis=1).astype(np.float32)
        dq = wp.array(dq, dtype=wp.vec4, device=dev)
        scale_rows = wp.zeros((J, 3), dtype=wp.vec4, device=dev)
        flag = wp.zeros(1, dtype=wp.int32, device=dev)
        out = wp.empty(n, dtype=wp.vec3, device=dev)

        def recorded(kernel, dim, inputs, block_dim=256):
            cmd = wp.launch(
                kernel,
                dim=dim,
                inputs=inputs,
                outputs=[out],
                device=dev,
                block_dim=block_dim,
                record_cmd=True,
            )
            return cmd.launch

        for method in ("lbs", "dqs"):
            table = rows if method == "lbs" else dq
            inputs = [rest, idx, wts, table] + ([scale_rows, flag] if method == "dqs" else [])
            lib = VERTEX_KERNELS[(method, False, "vec4")]
            cases = {f"library {method} b{b}": recorded(lib, n, inputs, b) for b in (128, 256, 64)}
            cases[f"{method} grid-stride b256"] = recorded(C.GRID_STRIDE[method], n, inputs)
            ref = None
            for kind, fn in cases.items():
                out.zero_()
                fn()
                got = out.numpy()
                ref = got if ref is None else ref
                err = float(np.abs(got - ref).max())
                t = batch_time(fn, sync, calls=20, batches=5)
                print(probe_line(n, kind, t, 56, copy, err), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
