"""FFD 4x4x4 at 10M points on CUDA: the library's block kernels against the candidates of
``ffd_candidates.py`` (no grid-stride loop, (4, n/4) views, coefficients from a shared-memory
tile), by value and from a device array, each launch recorded once and replayed (20 queued
frames, median of 5 batches).

    python benchmarks/probe_ffd_lean.py [--device cuda:0] [--sizes 10000000] [--only NAME,...]

Printed per case: ms a frame, effective bandwidth (24 bytes a point), share of a device copy,
largest deviation from the library's by-value result.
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
    ap.add_argument("--only", default="", help="exact case names, comma-separated")
    ap.add_argument("--match", default="", help="substrings of case names, comma-separated")
    args = ap.parse_args(argv)
    import ffd_candidates as C
    import warp as wp

    import warpdeform as wd

    wp.init()
    dev = wp.get_device(args.device)
    copy = copy_bandwidth(dev)
    print(f"device {dev.name}: copy {copy / 1e9:,.0f} GB/s")
    rng = np.random.default_rng(0)
    sync = lambda: wp.synchronize_device(dev)  # noqa: E731
    only = set(filter(None, args.only.split(",")))
    match = [m for m in args.match.split(",") if m]
    for n in (int(s) for s in args.sizes.split(",")):
        n -= n % 8
        lattice = wd.Lattice(np.zeros(3), np.diag([2.0, 2.0, 2.0]), (4, 4, 4))
        ffd = wd.FFD(lattice, rng.uniform(0.1, 1.9, (n, 3)), device=dev)
        cp = lattice.control_points + rng.normal(0.0, 0.05, lattice.control_points.shape)
        cp_dev = wp.array(cp.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=dev)
        out = wp.empty(n, dtype=wp.vec3, device=dev)
        ref = ffd.deform(cp)
        param = ffd._offsets_device(cp, host_param=True)
        coeffs = wp.array(
            np.frombuffer(bytes(param), dtype=np.float32).reshape(64, 3), dtype=wp.vec3, device=dev
        )
        center, axes_inv = ffd._center32, ffd._axes_inv32

        def views(lanes):
            return [
                wp.array(ptr=a.ptr, dtype=wp.vec3, shape=(lanes, n // lanes), device=dev)
                for a in (ffd._rest, out)
            ]

        r4, o4 = views(4)
        r8, o8 = views(8)
        nb4, nb8 = n // 4, n // 8

        def recorded(kernel, dim, inputs, outputs, block_dim=256):
            cmd = wp.launch(
                kernel,
                dim=dim,
                inputs=inputs,
                outputs=outputs,
                device=dev,
                block_dim=block_dim,
                record_cmd=True,
            )
            return cmd.launch

        def padded(m, b):
            return -(-m // b) * b

        cases = {
            "library value": lambda: ffd.deform(cp, out=out),
            "library device": lambda: ffd.deform(cp_dev, out=out),
            "lean4 value": recorded(C.lean4_value_kernel, nb4, [r4, param, center, axes_inv], [o4]),
            "lean4 value b128": recorded(C.lean4_value_kernel, nb4, [r4, param, center, axes_inv], [o4], 128),
            "lean4 value b512": recorded(C.lean4_value_kernel, nb4, [r4, param, center, axes_inv], [o4], 512),
        }
        for b in (128, 256, 512):
            cases[f"lean4 tile b{b}"] = recorded(
                C.lean4_tile_kernel, padded(nb4, b), [r4, coeffs, center, axes_inv, nb4], [o4], b
            )
        cases["lean8 tile b128"] = recorded(
            C.lean8_tile_kernel, padded(nb8, 128), [r8, coeffs, center, axes_inv, nb8], [o8], 128
        )
        sms = dev.sm_count if dev.is_cuda else 1
        grids = ((3, 256), (4, 256), (5, 128), (6, 128), (8, 128), (10, 64), (2, 256))
        for name, kernel in C.VARIANTS.items():
            if name.startswith("lean4 tile"):
                for b in (128, 256):
                    cases[f"{name} b{b}"] = recorded(
                        kernel, padded(nb4, b), [r4, coeffs, center, axes_inv, nb4], [o4], b
                    )
                continue
            data = param if "value" in name else coeffs
            for per_sm, b in grids:
                threads = sms * per_sm * b
                cases[f"{name} {per_sm}x{b}/SM"] = recorded(
                    kernel, threads, [r4, data, center, axes_inv, nb4, threads], [o4], b
                )
        for per_sm, b in grids[:1]:
            threads = sms * per_sm * b
            cases[f"pipe4 value {per_sm}x{b}/SM"] = recorded(
                C.pipe4_value_kernel, threads, [r4, param, center, axes_inv, nb4, threads], [o4], b
            )
        c64 = np.frombuffer(bytes(param), dtype=np.float32).reshape(16, 4, 3)  # (k // 4, k % 4, e)
        planes = wp.array(
            np.ascontiguousarray(c64.transpose(2, 0, 1)).reshape(48, 4), dtype=wp.vec4, device=dev
        )
        for name, kernel in C.PLANES.items():
            for per_sm, b in ((8, 128), (7, 128), (4, 256), (2, 256)):
                threads = sms * per_sm * b
                cases[f"{name} {per_sm}x{b}/SM"] = recorded(
                    kernel, threads, [r4, planes, center, axes_inv, nb4, threads], [o4], b
                )
        to_array = recorded(C.coeffs_to_array_kernel, 64, [param], [coeffs], 64)
        tile256 = cases["lean4 tile b256"]
        cases["value via array + lean4 tile b256"] = lambda: (to_array(), tile256())
        for kind, fn in cases.items():
            if (only or match) and kind not in only and not any(m in kind for m in match):
                continue
            out.zero_()
            fn()
            err = float(np.abs(out.numpy() - ref).max())
            t = batch_time(fn, sync, calls=20, batches=5)
            print(
                f"n={n:>11,} {kind:36} {t * 1e3:8.3f} ms {24 * n / t / 1e9:7,.0f} GB/s "
                f"{24 * n / t / copy:5.0%} of copy  max deviation {err:.1e}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
