"""Device choice and numpy <-> ``wp.array`` conversion: the one place data crosses the API edge.

Every deformer takes ``device=``: ``None`` (Warp's default device), ``"cpu"``, ``"cuda"`` or
``"cuda:N"`` (or a ``wp.Device``). Numpy arrays come in and go out at the API; Warp arrays are
accepted as input and, through ``out=``, as output, so data can stay on the device between frames.
"""

from __future__ import annotations

import itertools
import os
from typing import Any

import numpy as np
import warp as wp

from ._validate import check_shape, is_warp_array, shape_str

__all__ = [
    "get_device",
    "to_warp",
    "to_numpy",
    "output_array",
    "device_name",
    "synchronize",
    "cpu_threads",
    "set_cpu_threads",
    "RecordedLaunch",
]

if not os.environ.get("WARPDEFORM_VERBOSE"):
    wp.config.log_level = wp.LOG_WARNING  # no init banner or per-module compile lines

# numpy trailing shape and scalar type of each Warp dtype we move across the edge
_VEC_SHAPES = {
    wp.vec2: ((2,), np.float32),
    wp.vec3: ((3,), np.float32),
    wp.vec4: ((4,), np.float32),
    wp.quat: ((4,), np.float32),
    wp.mat33: ((3, 3), np.float32),
    wp.mat44: ((4, 4), np.float32),
    wp.vec3d: ((3,), np.float64),
    wp.mat33d: ((3, 3), np.float64),
    wp.float32: ((), np.float32),
    wp.float64: ((), np.float64),
    wp.int32: ((), np.int32),
    wp.uint8: ((), np.uint8),
    wp.uint16: ((), np.uint16),
}


def get_device(device: Any = None) -> "wp.Device":
    """Resolve ``device`` to a ``wp.Device``.

    Args:
        device: ``None`` for Warp's default device, ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or a
            ``wp.Device``.

    Raises:
        ValueError: CUDA was asked for and no CUDA device exists, or the name is unknown.
    """
    if device is not None and not isinstance(device, str) and type(device).__name__ != "Device":
        raise TypeError(f"device must be None, a string such as 'cpu' or 'cuda:0', or a wp.Device; got {type(device).__name__}")
    if isinstance(device, str):
        name = device.strip().lower()
        if name.startswith("cuda"):
            if not wp.is_cuda_available():
                raise ValueError(f"device {device!r} was requested, but CUDA is not available on this machine (use device='cpu')")
            if ":" in name:
                idx = name.split(":", 1)[1]
                if not idx.isdigit() or int(idx) >= wp.get_cuda_device_count():
                    raise ValueError(
                        f"device {device!r} does not exist: this machine has {wp.get_cuda_device_count()} CUDA device(s)"
                    )
        elif name != "cpu":
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
        device = name
    return wp.get_device(device)


def device_name(device: Any = None) -> str:
    """Human-readable name of the device, e.g. ``'cpu (x86_64)'`` or ``'cuda:0 (NVIDIA H100)'``."""
    d = get_device(device)
    if d.is_cuda:
        return f"{d.alias} ({d.name})"
    import platform

    return f"cpu ({platform.processor() or platform.machine()})"


def synchronize(device: Any = None) -> None:
    """Wait for all work on ``device`` to finish."""
    wp.synchronize_device(get_device(device))


def _dtype_info(dtype: Any) -> tuple[tuple[int, ...], Any]:
    try:
        return _VEC_SHAPES[dtype]
    except KeyError:
        raise TypeError(f"unsupported Warp dtype {dtype}") from None


def to_warp(x: Any, dtype: Any, device: Any, *, name: str = "array", shape: tuple[int | None, ...] | None = None) -> Any:
    """Return ``x`` as a ``wp.array`` of ``dtype`` on ``device``.

    ``shape`` is the numpy-side shape (e.g. ``(n, 3)`` for ``wp.vec3``), ``None`` entries free. A
    Warp array that already has this dtype and lives on this device is returned as is (no copy);
    one on another device is copied. A numpy array is cast and uploaded.
    """
    device = get_device(device)
    inner, scalar = _dtype_info(dtype)
    if is_warp_array(x):
        if x.dtype == dtype:
            if shape is not None:
                check_shape(name, tuple(x.shape) + inner, shape)
            if x.device == device and x.is_contiguous:
                return x
            return wp.clone(x, device=device)
        x = x.numpy()  # another dtype (e.g. float32 (n, 3) for vec3): convert through the host
    arr = np.asarray(x)
    if shape is not None:
        check_shape(name, arr.shape, shape)
    if inner and tuple(arr.shape[len(arr.shape) - len(inner):]) != inner:
        raise ValueError(f"{name} must have trailing shape {shape_str(inner)}, got {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=scalar)
    outer = arr.shape[: arr.ndim - len(inner)]
    if len(outer) == 0:
        outer = (1,)
        arr = arr.reshape((1,) + inner)
    return wp.array(arr, dtype=dtype, shape=outer if len(outer) > 1 else outer[0], device=device)


def to_numpy(a: Any, dtype: Any = np.float64) -> np.ndarray:
    """Copy a ``wp.array`` back to the host as numpy of ``dtype`` (``(n, 3)`` for vec3 arrays)."""
    out = a.numpy()
    return out.astype(dtype, copy=False) if dtype is not None else out


def output_array(out: Any, length: int | tuple[int, ...], dtype: Any, device: Any, *, name: str = "out") -> Any:
    """Check a caller-provided output ``wp.array`` (or allocate one when ``out`` is None).

    Raises:
        TypeError: ``out`` is not a Warp array of ``dtype``.
        ValueError: wrong length or device.
    """
    device = get_device(device)
    shape = length if isinstance(length, tuple) else (length,)
    if out is None:
        return wp.empty(shape=shape, dtype=dtype, device=device)
    if not is_warp_array(out):
        raise TypeError(f"{name} must be a wp.array of {dtype.__name__ if hasattr(dtype, '__name__') else dtype}, got {type(out).__name__}")
    if out.dtype != dtype:
        raise TypeError(f"{name} must have dtype {dtype}, got {out.dtype}")
    if tuple(out.shape) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {tuple(out.shape)}")
    if out.device != device:
        raise ValueError(f"{name} lives on {out.device}, but this deformer runs on {device}")
    return out


# ------------------------------------------------------------------------------ CPU threads
# Warp runs a CPU kernel on the calling thread. The launch releases the GIL (a ctypes call), so
# per-element kernels split into contiguous chunks launched from several Python threads run in
# parallel: 1.9x on the two cores of the development machine (benchmarks/RESULTS.md).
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
        from ._validate import positive_int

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
    launch.
    """

    def __init__(self, kernel: Any, n: int, inputs: list, outputs: list, device: Any, split: list[bool]):
        args = [*inputs, *outputs]
        if len(split) != len(args):
            raise ValueError(f"split must have one flag per argument ({len(args)}), got {len(split)}")
        n_in = len(inputs)
        self.device = device
        self._whole = wp.launch(kernel, dim=n, inputs=inputs, outputs=outputs, device=device, record_cmd=True)
        self._chunks: list = []
        self._threads = min(cpu_threads(), n // MIN_CHUNK) if device.is_cpu else 1
        if self._threads > 1:
            # a few chunks per thread, taken in turn by whichever thread is free: a core that
            # is slowed down (a busy or shared machine) then does less instead of holding up all
            pieces = min(CHUNKS_PER_THREAD * self._threads, n // MIN_CHUNK)
            bounds = np.linspace(0, n, pieces + 1).astype(int)
            for lo, hi in zip(bounds[:-1], bounds[1:]):
                part = [a[lo:hi] if s else a for a, s in zip(args, split)]
                self._chunks.append(
                    wp.launch(kernel, dim=int(hi - lo), inputs=part[:n_in], outputs=part[n_in:], device=device, record_cmd=True)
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
