"""Timing helpers and the result-row format shared by the benchmark scripts and ``run.py``
(``from _common import ...``: the scripts run as ``python benchmarks/bench_X.py``, which puts this
folder on ``sys.path``; ``run.py`` puts it there itself).

A benchmark measurement is one plain dict (a *row*, made by :func:`row`), so that a script can
print it, ``run.py`` can write it to JSON, and the tables and plot can be rebuilt from that JSON on
another machine. Keys:

* ``bench``: the benchmark (``"ffd"``, ``"skinning"``, ``"shape_matching"``, ...);
* ``case``: what was computed (``"lbs k=4"``, ``"bernstein 4x4x4"``, ``"rigid 1M clusters"``);
* ``impl``: who computed it (``"warp"``, ``"numpy"``, ``"usdskel"``, ``"usdskel_mt"``, ``"libigl"``);
* ``timing``: what the seconds cover: ``"frame"`` (the public per-frame call, end to end,
  synchronized), ``"graph"`` (the same frame replayed from a captured graph: device time),
  ``"kernel"`` (the vertex kernel alone, queued launches), ``"step"`` / ``"step-graph"``
  (one simulation step, plain launches / graph replay), ``"call"`` (a CPU baseline's call);
* ``device``, ``size`` (items: vertices, points, particles), ``seconds`` (median), ``repeats``;
* ``throughput`` (items per second) and ``unit`` (what an item is);
* ``bytes_per_item`` and ``bandwidth`` (bytes/s: the bytes an item must move once over the time)
  where the kernel is memory-bound, else ``None``;
* ``speedup``: on a baseline row, baseline seconds / Warp seconds for the same problem (higher:
  Warp faster); ``err``: largest difference to the reference, where checked;
* ``extra``: anything else (a dict).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def median_time(
    fn: Callable, repeats: int, *, setup: Callable | None = None, sync: Callable | None = None
) -> float:
    """Median seconds of ``fn()`` over ``repeats`` calls after one untimed warm-up.

    ``setup()`` runs untimed before each call and its result is passed to ``fn``; ``sync()``
    (e.g. ``wp.synchronize_device``) runs before the clock starts and inside the timed region
    after ``fn``, so device work is counted.
    """
    times = []
    for r in range(repeats + 1):
        arg = setup() if setup else None
        if sync:
            sync()
        t0 = time.perf_counter()
        fn(arg) if setup else fn()
        if sync:
            sync()
        if r:
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def batch_time(fn: Callable, sync: Callable, *, calls: int = 20, batches: int = 5) -> float:
    """Median over ``batches`` of (time of ``calls`` back-to-back calls, one sync at the end) /
    ``calls``: the device's time per call once launch latency is hidden by queueing (one untimed
    warm-up call first)."""
    fn()
    sync()
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        sync()
        times.append((time.perf_counter() - t0) / calls)
    return statistics.median(times)


def probe_device(name: str) -> tuple[Any, float, Callable]:
    """For the ``probe_*.py`` scripts: initialize Warp, return the device ``name``, its copy
    bandwidth (bytes/s, printed) and a function that synchronizes it."""
    import warp as wp

    wp.init()
    dev = wp.get_device(name)
    copy = copy_bandwidth(dev)
    print(f"device {dev.name}: copy {copy / 1e9:,.0f} GB/s")
    return dev, copy, lambda: wp.synchronize_device(dev)


def probe_line(n: int, kind: str, seconds: float, bytes_per_item: int, copy: float, err: float) -> str:
    """One probe result: ms a call, effective bandwidth, share of the copy, deviation."""
    bw = bytes_per_item * n / seconds
    return (
        f"n={n:>11,} {kind:36} {seconds * 1e3:8.3f} ms {bw / 1e9:7,.0f} GB/s "
        f"{bw / copy:5.0%} of copy  max deviation {err:.1e}"
    )


def copy_bandwidth(device: Any, *, mib: int = 256, repeats: int = 20) -> float:
    """Bytes per second of a device-to-device ``wp.copy`` of a ``mib``-MiB array, read and write
    both counted (2 x bytes / time), median of 3 batches of ``repeats`` queued copies: the memory
    ceiling the kernels' effective bandwidth is compared with. On the CPU device this is a memcpy
    on one thread."""
    import warp as wp

    src = wp.zeros((mib << 20) // 16, dtype=wp.vec4, device=device)
    dst = wp.empty_like(src)
    t = batch_time(lambda: wp.copy(dst, src), lambda: wp.synchronize_device(device), calls=repeats, batches=3)
    return 2.0 * src.size * 16 / t


def host_to_device_bandwidth(device: Any, *, pinned: bool, mib: int = 256, repeats: int = 5) -> float:
    """Bytes per second of a host-to-device ``wp.copy`` of ``mib`` MiB from a CPU array that is
    pageable (``pinned=False``: the driver stages it through its own pinned buffer) or page-locked
    (``wp.empty(..., device="cpu", pinned=True)``: direct DMA); bytes counted once, median of
    ``repeats`` synchronized copies. ``device`` must be a CUDA device."""
    import warp as wp

    host = wp.zeros((mib << 20) // 16, dtype=wp.vec4, device="cpu", pinned=pinned)
    dst = wp.empty(host.shape, dtype=wp.vec4, device=device)
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    t = median_time(lambda: wp.copy(dst, host), repeats, sync=sync)
    return host.size * 16 / t


def row(
    bench: str,
    case: str,
    impl: str,
    timing: str,
    *,
    device: Any,
    size: int,
    seconds: float,
    repeats: int,
    unit: str = "vertices/s",
    bytes_per_item: float | None = None,
    speedup: float | None = None,
    err: float | None = None,
    **extra: Any,
) -> dict:
    """One measurement as a plain, JSON-ready dict (keys: see the module docstring)."""
    seconds = float(seconds)
    bw = bytes_per_item * size / seconds if bytes_per_item and seconds > 0 else None
    return {
        "bench": bench,
        "case": case,
        "impl": impl,
        "timing": timing,
        "device": str(device),
        "size": int(size),
        "seconds": seconds,
        "repeats": int(repeats),
        "throughput": size / seconds if seconds > 0 else None,
        "unit": unit,
        "bytes_per_item": bytes_per_item,
        "bandwidth": bw,
        "speedup": None if speedup is None else float(speedup),
        "err": None if err is None else float(err),
        "extra": extra,
    }


def find(rows: list[dict], **match: Any) -> dict | None:
    """The first row whose keys equal every ``match`` item (``None`` if there is none)."""
    for r in rows:
        if all(r.get(k) == v for k, v in match.items()):
            return r
    return None


def have(module: str) -> bool:
    """Whether ``module`` imports (optional baselines: pxr, igl, matplotlib)."""
    import importlib

    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True
