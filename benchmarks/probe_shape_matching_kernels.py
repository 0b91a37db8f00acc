"""Shape matching, linear against quadratic mode: device time of each kernel of a step (CUDA only:
Warp's kernel timing), to see where the quadratic mode's extra time goes.

    python benchmarks/probe_shape_matching_kernels.py [--device cuda:0] [--particles 1000000] [--steps 20]

The model is ``bench_shape_matching``'s particle sweep (a grid, one lattice cluster per particle,
about 27 memberships each). Printed per mode: milliseconds a step per kernel (summed over its
launches), their total, and the quadratic / linear ratio per kernel name. What the layout predicts
(see benchmarks/RESULTS.md): the goal gather reads 60 bytes of cluster data per membership in linear
mode and 160 in quadratic mode (60 MB and 160 MB at a million clusters, against an H100's 50 MB L2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_shape_matching import clusters_for, grid_points  # noqa: E402


def kernel_times(model, state, dt: float, steps: int) -> dict[str, float]:
    """Milliseconds a step per kernel name over ``steps`` steps after a warm-up."""
    import warp as wp

    model.simulate(state, dt, 3)
    wp.synchronize_device(model.device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    model.simulate(state, dt, steps)
    wp.synchronize_device(model.device)
    per: dict[str, float] = {}
    for r in wp.timing_end():
        per[r.name] = per.get(r.name, 0.0) + r.elapsed / steps
    return per


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--particles", type=int, default=1_000_000)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument(
        "--clusters",
        default=None,
        help="comma-separated lattice cluster counts to sweep (default: one per particle); fewer clusters "
        "shrink the cluster data a step gathers (132 B a cluster in quadratic mode, 48 B in linear) below "
        "the L2 cache",
    )
    args = ap.parse_args(argv)
    import warp as wp

    import warpdeform as wd

    wp.init()
    if not wp.get_device(args.device).is_cuda:
        ap.error("kernel timing needs a CUDA device")
    pts = grid_points(args.particles)
    vel = 0.1 * np.random.default_rng(0).standard_normal(pts.shape)
    targets = [int(c) for c in args.clusters.split(",")] if args.clusters else [args.particles]
    for target in targets:
        clusters = clusters_for(pts, target)
        times = {}
        for mode in ("linear", "quadratic"):
            model = wd.ShapeMatching(
                pts, clusters=clusters, mode=mode, alpha=0.5, beta=0.5, device=args.device
            )
            times[mode] = kernel_times(model, model.state(pts, vel), 1.0 / 240.0, args.steps)
            print(
                f"{mode}: {len(model.clusters):,} clusters, {model.membership_count:,} memberships, "
                f"{sum(times[mode].values()):.3f} ms a step"
            )
            for name, ms in sorted(times[mode].items(), key=lambda kv: -kv[1]):
                print(f"   {ms:8.3f} ms  {name}")
        # kernel names end in a hash of their overloads: compare by the name before it
        base = lambda name: name.rsplit("_", 1)[0]  # noqa: E731
        linear = {base(k): v for k, v in times["linear"].items()}
        total = sum(times["quadratic"].values()) / sum(times["linear"].values())
        print(f"quadratic / linear, {len(model.clusters):,} clusters: {total:.2f}x a step")
        for name, ms in times["quadratic"].items():
            ref = linear.get(base(name))
            print(f"   {base(name)}: {ms / ref:.2f}x" if ref else f"   {name}: (quadratic only)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
