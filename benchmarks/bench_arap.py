"""ARAP: precompute time and time per local/global iteration against libigl's
``arap_precomputation`` / ``arap_solve`` in the same process, with the split of an iteration into
local step (rotation fit and energy), right-hand side and solve, for each solver backend.

    python benchmarks/bench_arap.py [--device cpu|cuda] [--quick] [--backends scipy,cholespy]
                                    [--iterations 5] [--repeats 5] [--energy spokes]

Cases (vertex counts): the deformation-survey cylinder (4.8k) and bumpy plane (40k) with their
``.sel``/``.def`` edits, and Igea (134k; the lowest 5% of the vertices in y fixed, the highest 3%
moved by 15% of the height sideways and 5% forward). ``--quick``: the two survey shapes only.

Timed (wall clock, median of ``--repeats``, our runs and libigl's interleaved so that a busy
machine slows both alike):

* precompute: ``ARAP(...)`` (validation, cotangent weights, cells, factorization, upload, buffer
  allocation) after a warm-up construction on a small mesh (Warp's compile is not counted), and
  ``igl.arap_precomputation``;
* iteration: ``ARAP.solve(initial=start, iterations=K, tol=0)``'s loop time over ``K`` (one local
  step, right-hand side, solve, scatter and the energy sum per iteration, synchronized), and
  ``igl.arap_solve`` with ``max_iter = K`` over ``K``, both from the same starting point (our
  Laplacian-editing start);
* split: the local step, the right-hand side and the solve alone (each synchronized);
* cpu: process CPU time per iteration (all threads; libigl's runs on one), which a busy shared
  machine disturbs less than the wall clock: the work each does.

The energies after ``K`` iterations (ours, evaluated by ``ARAP.energy`` on both results) are
printed as a check. ``--quality`` prints instead, per survey shape, our energy against libigl's after
10 iterations from the same start and the RMS relative edge-length error of Laplacian editing (each
rotation mode) and ARAP on the same edit. (Igea and the armadillo have obtuse triangles, so some
cotangent weights are negative and the ARAP energy, libigl's too, can be negative.) The ratios (libigl time / ours) come last. ``run()`` returns the rows
(``_common.row``) for ``run.py``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from _common import have
from _common import row as make_row

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import warp as wp  # noqa: E402

from warpdeform.core.device import device_name, get_device  # noqa: E402
from warpdeform.geometry.mesh import Mesh  # noqa: E402
from warpdeform.surface.arap import ARAP  # noqa: E402

ASSETS = Path(os.environ.get("WARPDEFORM_ASSETS", Path(__file__).resolve().parents[2] / "shared" / "assets"))


def load_case(name: str) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """``(mesh, constrained, positions)`` of a benchmark case."""
    if name in ("cylinder", "bar", "plane"):
        from warpdeform.surface.survey import load_survey

        edit = load_survey(ASSETS / "meshes" / "deformation-survey" / name)
        return edit.mesh, edit.constrained, edit.positions(1.0)
    path = {"igea": "meshes/cyberware/igea.ply", "armadillo": "meshes/libigl/armadillo.obj"}[name]
    mesh = Mesh.load(ASSETS / path)
    y = mesh.vertices[:, 1]
    lo, hi = np.percentile(y, 5), np.percentile(y, 97)
    fixed, handle = np.flatnonzero(y < lo), np.flatnonzero(y > hi)
    pos = np.concatenate(
        [mesh.vertices[fixed], mesh.vertices[handle] + [0.15 * np.ptp(y), 0.0, 0.05 * np.ptp(y)]]
    )
    return mesh, np.concatenate([fixed, handle]).astype(np.int32), pos


def _igl_energy(energy: str):
    import igl

    return igl.ARAP_ENERGY_TYPE_SPOKES if energy == "spokes" else igl.ARAP_ENERGY_TYPE_SPOKES_AND_RIMS


def bench_case(
    name: str, device, backends: list[str], energy: str, iterations: int, repeats: int, log
) -> list[dict]:
    mesh, b, bc = load_case(name)
    n = mesh.vertex_count
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    use_igl = have("igl")
    rows = []
    igl_pre = igl_it = None
    if use_igl:
        import igl

        F = mesh.faces.astype(np.int64)
    solvers = {}
    pre = {bk: [] for bk in backends}
    igl_pre_t = []
    for r in range(max(1, min(repeats, 3))):  # precompute: up to 3 interleaved repeats
        for bk in backends:
            sync()
            t0 = time.perf_counter()
            a = ARAP(mesh, b, energy=energy, backend=bk, device=device)
            sync()
            pre[bk].append(time.perf_counter() - t0)
            solvers[bk] = a
        if use_igl:
            data = igl.ARAPData()
            data.energy = _igl_energy(energy)
            t0 = time.perf_counter()
            igl.arap_precomputation(mesh.vertices, F, 3, b.astype(np.int32), data)
            igl_pre_t.append(time.perf_counter() - t0)
    start = solvers[backends[0]].solve(bc, iterations=0, tol=0.0)
    per_it = {bk: [] for bk in backends}
    igl_t = []
    cpu_it = {bk: [] for bk in backends}
    igl_cpu = []
    results = {}
    for bk in backends:  # warm-up (first solve on a fresh object)
        solvers[bk].solve(bc, iterations=1, tol=0.0, initial=start)
    if use_igl:
        data.max_iter = iterations
        igl.arap_solve(bc, data, start.copy())
    for _ in range(repeats):
        for bk in backends:
            a = solvers[bk]
            c0 = time.process_time()
            results[bk] = a.solve(bc, iterations=iterations, tol=0.0, initial=start)
            cpu_it[bk].append((time.process_time() - c0) / iterations)  # all threads, whole solve
            per_it[bk].append(a.last_times[-1] / iterations)
        if use_igl:
            U = start.copy()
            t0, c0 = time.perf_counter(), time.process_time()
            U = igl.arap_solve(bc, data, U)
            igl_t.append((time.perf_counter() - t0) / iterations)
            igl_cpu.append((time.process_time() - c0) / iterations)
    if use_igl:
        igl_pre = statistics.median(igl_pre_t)
        igl_it = statistics.median(igl_t)
    first = solvers[backends[0]]
    e_igl = first.energy(U) if use_igl else None
    for bk in backends:
        a = solvers[bk]
        split = {}
        for stage, fn in (("local", a._local_step), ("rhs", a._assemble_rhs), ("solve", a._global_solve)):
            ts = []
            for _ in range(repeats):
                sync()
                t0 = time.perf_counter()
                fn()
                sync()
                ts.append(time.perf_counter() - t0)
            split[stage] = statistics.median(ts)
        t_pre, t_it = statistics.median(pre[bk]), statistics.median(per_it[bk])
        e = a.energy(results[bk])
        extra = dict(
            split={k: v for k, v in split.items()},
            energy=e,
            energy_libigl=e_igl,
            iterations=iterations,
            energy_type=energy,
            precompute=t_pre,
            precompute_libigl=igl_pre,
            cpu_seconds=statistics.median(cpu_it[bk]),
            cpu_seconds_libigl=statistics.median(igl_cpu) if use_igl else None,
        )
        rows.append(
            make_row(
                "arap",
                f"{name} {bk} iteration",
                "warp",
                "frame",
                device=device,
                size=n,
                seconds=t_it,
                repeats=repeats,
                speedup=None,
                **extra,
            )
        )
        log(
            f"{name:9} {n:7d} {bk:9} pre {t_pre:7.3f} s  iter {t_it * 1e3:8.2f} ms  (local {split['local'] * 1e3:6.2f}"
            f"  rhs {split['rhs'] * 1e3:6.2f}  solve {split['solve'] * 1e3:7.2f})  cpu {extra['cpu_seconds'] * 1e3:7.2f} ms"
            f"  E {e:.6g}"
        )
    if use_igl:
        rows.append(
            make_row(
                "arap",
                f"{name} iteration",
                "libigl",
                "call",
                device="cpu",
                size=n,
                seconds=igl_it,
                repeats=repeats,
                speedup=None,
                precompute=igl_pre,
                energy=e_igl,
            )
        )
        log(
            f"{name:9} {n:7d} {'libigl':9} pre {igl_pre:7.3f} s  iter {igl_it * 1e3:8.2f} ms"
            f"{'':49}cpu {statistics.median(igl_cpu) * 1e3:7.2f} ms  E {e_igl:.6g}"
        )
    return rows


def run(
    device,
    *,
    cases=("cylinder", "plane", "igea"),
    backends=("scipy",),
    energy="spokes",
    iterations=5,
    repeats=5,
    log=print,
):
    device = get_device(device)
    # warm-up: compile every kernel once on a small mesh (not timed)
    mesh, b, bc = load_case("cylinder")
    for bk in backends:
        ARAP(mesh, b, energy=energy, backend=bk, device=device).solve(
            bc, iterations=2, tol=0.0, acceleration="anderson"
        )
    rows = []
    for name in cases:
        rows += bench_case(name, device, list(backends), energy, iterations, repeats, log)
    return rows


def quality(cases=("bar", "cylinder", "plane"), iterations: int = 10, log=print) -> list[dict]:
    """Per survey shape: the energy after ``iterations`` ARAP iterations, ours against libigl's from
    the same start (both evaluated by ``ARAP.energy``), and the RMS relative edge-length error
    ``sqrt(mean(((l' - l) / l)^2))`` of Laplacian editing (each rotation mode) and of ARAP (spokes,
    spokes and rims: ``iterations`` iterations and converged to ``tol = 1e-6``) on the same edit."""
    from warpdeform.surface.laplacian_editing import LaplacianEditing, edge_length_error

    out = []
    log(f"\n{'shape':9} {'method':32} {'RMS edge error':>14} {'E ours':>12} {'E libigl':>12} {'ratio':>8}")
    for name in cases:
        mesh, b, bc = load_case(name)
        for rot in (None, "alternating", "linearized"):
            P = LaplacianEditing(mesh, b, rotations=rot, device="cpu").solve(bc)
            rms = edge_length_error(mesh, P)
            out.append({"shape": name, "method": f"laplacian {rot or 'plain'}", "rms": rms})
            log(f"{name:9} {'Laplacian editing, ' + (rot or 'plain'):32} {rms:14.4f}")
        for energy in ("spokes", "spokes_and_rims"):
            a = ARAP(mesh, b, energy=energy, device="cpu")
            start = a.solve(bc, iterations=0, tol=0.0)
            P = a.solve(bc, iterations=iterations, tol=0.0)
            e_ours = a.energy(P)
            e_igl = None
            if have("igl"):
                import igl

                data = igl.ARAPData()
                data.energy = _igl_energy(energy)
                data.max_iter = iterations
                igl.arap_precomputation(
                    mesh.vertices, mesh.faces.astype(np.int64), 3, b.astype(np.int32), data
                )
                e_igl = a.energy(igl.arap_solve(bc, data, start))
            rms = edge_length_error(mesh, P)
            ratio = "-" if e_igl is None else f"{e_ours / e_igl:8.5f}"
            log(
                f"{name:9} {f'ARAP {energy}, {iterations} it':32} {rms:14.4f} {e_ours:12.6g} "
                f"{'-' if e_igl is None else f'{e_igl:12.6g}'} {ratio}"
            )
            Pc = a.solve(bc, iterations=100, tol=1e-6, acceleration="anderson")
            rms_c = edge_length_error(mesh, Pc)
            log(
                f"{name:9} {f'ARAP {energy}, converged ({a.last_iterations} it)':32} {rms_c:14.4f} {a.energy(Pc):12.6g}"
            )
            out.append(
                {
                    "shape": name,
                    "method": f"arap {energy}",
                    "rms": rms,
                    "rms_converged": rms_c,
                    "energy": e_ours,
                    "energy_libigl": e_igl,
                }
            )
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--device", default=None, help="Warp device (default: Warp's default)")
    parser.add_argument("--quick", action="store_true", help="the two survey shapes only")
    parser.add_argument(
        "--backends",
        default=None,
        help="comma-separated: scipy, cholespy, warp, schur (default: scipy and cholespy if installed)",
    )
    parser.add_argument("--iterations", type=int, default=5, help="iterations per timed solve")
    parser.add_argument("--repeats", type=int, default=5, help="timed solves per case (median)")
    parser.add_argument("--energy", default="spokes", choices=["spokes", "spokes_and_rims"])
    parser.add_argument(
        "--cases", default=None, help="comma-separated: cylinder, bar, plane, armadillo, igea"
    )
    parser.add_argument(
        "--quality",
        action="store_true",
        help="only the survey table: libigl energy agreement and RMS edge errors",
    )
    args = parser.parse_args(argv)
    if args.iterations < 1 or args.repeats < 1:
        parser.error("--iterations and --repeats must be at least 1")
    if args.quality:
        quality(iterations=10)
        return 0
    device = get_device(args.device)
    backends = (
        [s.strip() for s in args.backends.split(",") if s.strip()]
        if args.backends
        else ["scipy"] + (["cholespy"] if have("cholespy") else [])
    )
    cases = (
        args.cases.split(",")
        if args.cases
        else (["cylinder", "plane"] if args.quick else ["cylinder", "plane", "igea"])
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"device: {device_name(device)}   warp {wp.__version__}   cores {os.cpu_count()}   load {load:.1f}   "
        f"energy {args.energy}   {args.iterations} iterations per solve, median of {args.repeats}"
    )
    rows = run(
        device,
        cases=cases,
        backends=backends,
        energy=args.energy,
        iterations=args.iterations,
        repeats=args.repeats,
    )
    print("\nratios (libigl time / ours; higher: ours faster)")
    print(
        f"{'case':9} {'vertices':>8} {'backend':9} {'precompute':>10} {'iteration':>10} {'cpu time':>9} {'E / E_libigl':>12}"
    )
    for r in rows:
        if r["impl"] != "warp":
            continue
        x = r["extra"]
        name = r["case"].split()[0]
        base = next((q for q in rows if q["impl"] == "libigl" and q["case"].startswith(name + " ")), None)
        if base is None:
            continue
        bk = r["case"].split()[1]
        print(
            f"{name:9} {r['size']:8d} {bk:9} {x['precompute_libigl'] / x['precompute']:9.2f}x "
            f"{base['seconds'] / r['seconds']:9.2f}x {x['cpu_seconds_libigl'] / x['cpu_seconds']:8.2f}x "
            f"{x['energy'] / x['energy_libigl']:12.5f}"
        )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at the end: {load:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
