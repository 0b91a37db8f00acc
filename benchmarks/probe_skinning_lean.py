"""LBS / DQS at k = 4 on CUDA, 10M vertices, 64 joints: the library's vertex kernels against the
candidates of ``skinning_candidates.py`` (no grid-stride loop; persistent threads with the next
vertex's loads in flight), each launch recorded once and replayed (20 queued, median of 5).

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

from _common import batch_time, copy_bandwidth  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--sizes", default="10000000")
    ap.add_argument("--joints", type=int, default=64)
    args = ap.parse_args(argv)
    import skinning_candidates as C
    import warp as wp
    from warpdeform.kernels.skinning.blend import VERTEX_KERNELS

    wp.init()
    dev = wp.get_device(args.device)
    copy = copy_bandwidth(dev)
    print(f"device {dev.name}: copy {copy / 1e9:,.0f} GB/s")
    rng = np.random.default_rng(0)
    sync = lambda: wp.synchronize_device(dev)  # noqa: E731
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
        sms = dev.sm_count if dev.is_cuda else 1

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
            lib_inputs = [rest, idx, wts, table] + ([scale_rows, flag] if method == "dqs" else [])
            lib = VERTEX_KERNELS[(method, False, "vec4")]
            cases = {f"library {method}": recorded(lib, n, lib_inputs)}
            cases[f"library {method} b128"] = recorded(lib, n, lib_inputs, 128)
            lean = C.lbs_lean_kernel if method == "lbs" else C.dqs_lean_kernel
            pipe = C.lbs_pipe_kernel if method == "lbs" else C.dqs_pipe_kernel
            for b in (128, 256):
                cases[f"{method} lean b{b}"] = recorded(lean, n, [rest, idx, wts, table], b)
            for per_sm, b in ((8, 256), (4, 256), (16, 128), (8, 128)):
                threads = sms * per_sm * b
                cases[f"{method} pipe {per_sm}x{b}/SM"] = recorded(
                    pipe, threads, [rest, idx, wts, table, n, threads], b
                )
            ref = None
            for kind, fn in cases.items():
                out.zero_()
                fn()
                got = out.numpy()
                ref = got if ref is None else ref
                err = float(np.abs(got - ref).max())
                t = batch_time(fn, sync, calls=20, batches=5)
                print(
                    f"n={n:>11,} {kind:28} {t * 1e3:8.3f} ms {56 * n / t / 1e9:7,.0f} GB/s "
                    f"{56 * n / t / copy:5.0%} of copy  max deviation {err:.1e}",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
