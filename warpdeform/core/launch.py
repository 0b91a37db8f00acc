"""Per-element kernel launches recorded once and replayed every frame, split over CPU threads.

Warp runs a CPU kernel on the calling thread. The launch releases the GIL (a ctypes call), so
per-element kernels split into contiguous chunks launched from several Python threads run in
parallel (benchmarks/RESULTS.md has the measured speed-up).
"""

from __future__ import annotations

import itertools
import os
from typing import Any

import numpy as np
import warp as wp

__all__ = ["cpu_threads", "set_cpu_threads", "RecordedLaunch", "MIN_CHUNK", "CHUNKS_PER_THREAD"]

_cpu_threads: int | None = None
_pool: Any = None
MIN_CHUNK = 16384  # fewer elements per thread than this are not worth a thread hand-off
CHUNKS_PER_THREAD = 4


def cpu_threads() -> int:
    """Threads a CPU deformer splits each per-element launch into: :func:`set_cpu_threads`, else
    the environment variable ``WARPDEFORM_CPU_THREADS``, else the number of cores this process
    may run on."""
    if _cpu_threads is not None:
        return _cpu_threads
    env = os.environ.get("WARPDEFORM_CPU_THREADS")
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ValueError(f"WARPDEFORM_CPU_THREADS must be a positive integer, got {env!r}") from None
        if value < 1:
            raise ValueError(f"WARPDEFORM_CPU_THREADS must be a positive integer, got {env!r}")
        return value
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def set_cpu_threads(count: int | None) -> None:
    """Set the CPU thread count of later launches (``None``: back to the default, see
    :func:`cpu_threads`). ``1`` runs every kernel on the calling thread."""
    global _cpu_threads, _pool
    if count is not None:
        from .validate import positive_int

        count = positive_int("count", count)
    _cpu_threads = count
    if _pool is not None:
        _pool.shutdown(wait=True)
        _pool = None


def _thread_pool(workers: int) -> Any:
    global _pool
    if _pool is None or _pool._max_workers < workers:
        from concurrent.futures import ThreadPoolExecutor

        if _pool is not None:
            _pool.shutdown(wait=True)
        _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="warpdeform-cpu")
    return _pool


class RecordedLaunch:
    """One per-element kernel launch, with its arguments packed once and replayed every frame.

    ``split`` marks the arguments indexed by the thread id (arrays whose first axis has one
    entry per element). On CUDA this is one recorded launch. On the CPU, with
    ``threads = min(cpu_threads(), n // MIN_CHUNK) > 1``, it is up to ``CHUNKS_PER_THREAD *
    threads`` recorded launches over contiguous chunks, each passed views ``a[lo:hi]`` of the
    split arrays (the kernel sees its chunk from index 0, which is why only element-indexed
    arrays may be split, and kernels with atomics must not be), taken in turn by the calling
    thread and ``threads - 1`` pool threads; a CPU graph capture in progress gets the single
    launch, and so does a kernel with no split argument. ``grain`` is the number of elements one
    thread index handles (a kernel over blocks of 8 points has ``grain=8``): the minimum chunk is
    ``MIN_CHUNK`` elements, ``MIN_CHUNK // grain`` thread indices. ``block_dim`` is the CUDA
    block size (threads a block; Warp's default 256).
    """

    def __init__(
        self,
        kernel: Any,
        n: int,
        inputs: list,
        outputs: list,
        device: Any,
        split: list[bool],
        *,
        grain: int = 1,
        block_dim: int = 256,
    ):
        args = [*inputs, *outputs]
        if len(split) != len(args):
            raise ValueError(f"split must have one flag per argument ({len(args)}), got {len(split)}")
        n_in = len(inputs)
        self.device = device
        self._whole = wp.launch(
            kernel, dim=n, inputs=inputs, outputs=outputs, device=device, block_dim=block_dim, record_cmd=True
        )
        self._chunks: list = []
        min_chunk = max(1, MIN_CHUNK // max(1, int(grain)))
        # (with no argument split, a chunk's thread ids could not reach its elements: one launch)
        self._threads = max(1, min(cpu_threads(), n // min_chunk)) if device.is_cpu and any(split) else 1
        if self._threads > 1:
            # a few chunks per thread, taken in turn by whichever thread is free: a core that
            # is slowed down (a busy or shared machine) then does less instead of holding up all
            pieces = min(CHUNKS_PER_THREAD * self._threads, n // min_chunk)
            bounds = np.linspace(0, n, pieces + 1).astype(int)
            for lo, hi in zip(bounds[:-1], bounds[1:]):
                part = [a[lo:hi] if s else a for a, s in zip(args, split)]
                self._chunks.append(
                    wp.launch(
                        kernel,
                        dim=int(hi - lo),
                        inputs=part[:n_in],
                        outputs=part[n_in:],
                        device=device,
                        record_cmd=True,
                    )
                )

    def set_param(self, index: int, value: Any) -> None:
        """Replace argument ``index`` (a by-value parameter, e.g. the lattice offsets) in every
        recorded launch."""
        for cmd in [self._whole, *self._chunks]:
            cmd.set_param_at_index(index, value)

    @property
    def threads(self) -> int:
        """Threads one replay uses."""
        return self._threads

    def _drain(self, counter: Any) -> None:
        """Launch chunks until none is left (``next`` on a shared counter is atomic)."""
        chunks = self._chunks
        while True:
            i = next(counter)
            if i >= len(chunks):
                return
            chunks[i].launch()

    def launch(self) -> None:
        if not self._chunks or self.device.is_capturing:
            self._whole.launch()
            return
        counter = itertools.count()
        pool = _thread_pool(self._threads - 1)
        futures = [pool.submit(self._drain, counter) for _ in range(self._threads - 1)]
        self._drain(counter)
        for f in futures:
            f.result()
