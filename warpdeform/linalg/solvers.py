"""Prefactored solves of a sparse symmetric system ``A x = b`` behind one interface.

:func:`factorize` validates ``A`` once, hands it to a backend, and returns a
:class:`Factorization` whose :meth:`~Factorization.solve` takes one right-hand side ``(n,)`` or
many ``(n, k)`` (the columns are independent systems, e.g. the x, y and z coordinates), as often as
wanted, without refactorizing.

Backends (registered by name; :func:`available_backends` lists those usable here):

* ``"scipy"`` (default): SuperLU (``scipy.sparse.linalg.splu``) in float64 with the
  ``MMD_AT_PLUS_A`` column ordering in symmetric mode. On reduced cotangent Laplacians of 10k
  vertices (a grid and an icosphere) it gave 0.4-0.6x the fill of the default ``COLAMD``, a
  factorization up to 2.5x faster and solves 2-5x faster (``MMD_AT_PLUS_A`` *without* symmetric
  mode is pathologically slow: 4 s at 10k rows). Any square symmetric non-singular ``A``. The
  choice on the CPU.
* ``"cholespy"``: sparse Cholesky ``A = L L^T`` (CHOLMOD on the CPU, its own triangular solves on
  CUDA) from the optional ``cholespy`` package; ``A`` symmetric positive definite.
* ``"warp"``: Jacobi-preconditioned conjugate gradients (``warp.optim.linear.cg``) on a
  ``warp.sparse`` BSR matrix on a Warp device, warm-started from the previous solution, so that a
  loop of solves on the GPU never leaves the device; ``A`` symmetric positive definite. Warp's CG is
  unusably slow on the CPU device (its reductions are serial there): use it on CUDA only.

Arrays: numpy in, numpy out, on every backend. A ``wp.array`` of float64 in gives a ``wp.array``
out on the same device; on the ``"warp"`` backend (and ``"cholespy"`` on CUDA) it never leaves the
device, on the others it is copied through the host.

References:
    T. A. Davis, *Direct Methods for Sparse Linear Systems*, SIAM, 2006 (sparse Cholesky, fill-reducing
    orderings).
    X. S. Li, "An overview of SuperLU: algorithms, implementation, and user interface", ACM TOMS 31(3),
    2005.
    J. R. Shewchuk, "An Introduction to the Conjugate Gradient Method Without the Agonizing Pain", 1994.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp

from ..core import validate as V
from . import checks as C

__all__ = [
    "Factorization",
    "ScipyLU",
    "CholespyCholesky",
    "WarpCG",
    "SolveInfo",
    "ConvergenceError",
    "FactorizationError",
    "factorize",
    "available_backends",
    "backend_names",
    "register_backend",
    "validated_matrix",
]

_BACKENDS: dict[str, type[Factorization]] = {}


def register_backend(cls: type[Factorization]) -> type[Factorization]:
    """Class decorator: make ``cls`` available to :func:`factorize` as ``backend=cls.name``."""
    _BACKENDS[cls.name] = cls
    return cls


def backend_names() -> list[str]:
    """Every registered backend, usable here or not."""
    return list(_BACKENDS)


def available_backends() -> list[str]:
    """The registered backends whose packages are installed here (``"scipy"`` and ``"warp"``
    always, ``"cholespy"`` when the optional package is)."""
    return [name for name, cls in _BACKENDS.items() if cls.available()]


class ConvergenceError(RuntimeError):
    """An iterative solve stopped at its iteration limit before reaching its tolerance.

    Attributes:
        info: the :class:`SolveInfo` of the failed solve.
    """

    def __init__(self, message: str, info: SolveInfo):
        super().__init__(message)
        self.info = info


class FactorizationError(ValueError):
    """A direct backend could not factorize the matrix: singular (SuperLU's exact zero pivot) or
    not positive definite (CHOLMOD's test)."""


@dataclass(frozen=True)
class SolveInfo:
    """What an iterative solve did.

    Attributes:
        iterations: conjugate-gradient iterations run.
        residual: the largest residual norm ``||b_j - A x_j||_2`` over the columns ``j`` (the
            recursively updated residual that CG tracks).
        tolerance: the absolute tolerance it was held to, ``max(tol * ||b_j||, atol)`` (the largest
            over the columns).
        rhs_norm: the largest right-hand-side norm ``||b_j||_2``.
        converged: whether every column reached its tolerance.
    """

    iterations: int
    residual: float
    tolerance: float
    rhs_norm: float
    converged: bool


def _as_rows_2d(b: Any) -> Any:
    return b.reshape((1, b.shape[0])) if b.ndim == 1 else b


class Factorization:
    """A prefactored ``(n, n)`` symmetric system; :meth:`solve` as often as wanted.

    Subclasses (the backends) implement ``_solve_host`` (numpy ``(n, k)`` in and out) and, for
    backends that run on a Warp device, ``_solve_rows`` (``wp.array`` of shape ``(k, n)``: one
    right-hand side per row, the layout batched Warp kernels use).

    Attributes:
        name: the backend's registry name.
        n: the system's size.
        device: the ``wp.Device`` the solves run on, or ``None`` for host backends.
        info: the :class:`SolveInfo` of the last solve for iterative backends, else ``None``.
    """

    name: ClassVar[str] = ""
    spd_only: ClassVar[bool] = False  # needs a positive definite A (checked: positive diagonal)
    on_device: ClassVar[bool] = False  # solves wp.arrays on a Warp device without the host

    def __init__(self, A: sp.csr_matrix):
        self.n = int(A.shape[0])
        self.device: Any = None
        self.info: SolveInfo | None = None

    @classmethod
    def available(cls) -> bool:
        """Whether the backend's packages are installed."""
        return True

    @property
    def device_solves(self) -> bool:
        """Whether :meth:`solve` keeps ``wp.array`` input on this factorization's device."""
        return self.on_device and self.device is not None

    def __repr__(self) -> str:
        where = f", device={self.device}" if self.device is not None else ""
        return f"{type(self).__name__}(n={self.n}{where})"

    # ---------------------------------------------------------------- public solve
    def solve(self, b: Any, *, out: Any = None) -> Any:
        """Solve ``A x = b`` for one right-hand side or several at once.

        Args:
            b: ``(n,)`` or ``(n, k)`` right-hand side(s), numpy (any real dtype, computed in
                float64) or a float64 ``wp.array`` (the result is then a ``wp.array`` on the same
                device). Each column is an independent system.
            out: optional output of ``b``'s shape: a float64 numpy array for numpy ``b``, a
                float64 ``wp.array`` (on ``b``'s device) for a ``wp.array`` ``b``.

        Returns:
            ``x`` with ``b``'s shape (``out`` when given).

        Raises:
            ValueError: wrong shape, non-finite numpy entries, a ``wp.array`` on another device
                than an on-device factorization's.
            TypeError: wrong dtype or kind of array.
            ConvergenceError: an iterative backend did not converge (``warp``).
        """
        if V.is_warp_array(b):
            return self._solve_warp_array(b, out)
        arr = V.float_array("b", b)
        self._check_rhs_shape("b", arr.shape)
        x = self._solve_host(arr.reshape(self.n, -1))
        x = x.reshape(arr.shape)
        if out is None:
            return x
        if not isinstance(out, np.ndarray) or out.dtype != np.float64:
            raise TypeError(f"out must be a float64 numpy array for numpy b, got {_describe(out)}")
        V.check_shape("out", out.shape, arr.shape)
        out[...] = x
        return out

    def _check_rhs_shape(self, name: str, shape: tuple[int, ...]) -> None:
        if len(shape) not in (1, 2) or shape[0] != self.n or (len(shape) == 2 and shape[1] < 1):
            raise ValueError(f"{name} must have shape ({self.n},) or ({self.n}, k), got {tuple(shape)}")

    def _solve_warp_array(self, b: Any, out: Any) -> Any:
        import warp as wp

        _check_warp_float64("b", b)
        self._check_rhs_shape("b", tuple(b.shape))
        if out is not None:
            _check_warp_float64("out", out)
            V.check_shape("out", tuple(out.shape), tuple(b.shape))
            if out.device != b.device:
                raise ValueError(f"out lives on {out.device}, but b on {b.device}")
        if not self.device_solves:
            x = self._solve_host(b.numpy().reshape(self.n, -1)).reshape(b.shape)
            if out is None:
                return wp.array(x, dtype=wp.float64, device=b.device)
            out.assign(x)
            return out
        if b.device != self.device:
            raise ValueError(f"b lives on {b.device}, but this factorization solves on {self.device}")
        if out is None:
            out = wp.empty(b.shape, dtype=wp.float64, device=self.device)
        if b.ndim == 1:
            self._solve_rows(_as_rows_2d(b), _as_rows_2d(out))
            return out
        k = b.shape[1]
        b_rows, x_rows = self._row_buffers(k)
        wp.copy(b_rows, b.transpose())
        self._solve_rows(b_rows, x_rows)
        wp.copy(out, x_rows.transpose())
        return out

    def _row_buffers(self, k: int) -> tuple[Any, Any]:
        """``(k, n)`` float64 device buffers for transposing ``(n, k)`` input, made once per ``k``."""
        import warp as wp

        cache = self.__dict__.setdefault("_row_buffer_cache", {})
        if k not in cache:
            cache[k] = (
                wp.empty((k, self.n), dtype=wp.float64, device=self.device),
                wp.empty((k, self.n), dtype=wp.float64, device=self.device),
            )
        return cache[k]

    # ---------------------------------------------------------------- backend hooks
    def _solve_host(self, b: np.ndarray) -> np.ndarray:
        """Solve for float64 ``(n, k)`` numpy ``b``; return ``(n, k)`` float64."""
        raise NotImplementedError

    def _solve_rows(self, b_rows: Any, x_rows: Any) -> None:
        """Solve on ``self.device`` for ``(k, n)`` float64 ``wp.array`` ``b_rows`` (C-contiguous,
        one right-hand side per row) into ``x_rows`` of the same shape."""
        raise NotImplementedError


def _describe(x: Any) -> str:
    if V.is_warp_array(x):
        return f"wp.array of {x.dtype.__name__} with shape {tuple(x.shape)}"
    if isinstance(x, np.ndarray):
        return f"numpy {x.dtype} array"
    return type(x).__name__


def _check_warp_float64(name: str, a: Any) -> None:
    import warp as wp

    if not V.is_warp_array(a):
        raise TypeError(f"{name} must be a wp.array, got {_describe(a)}")
    if a.dtype != wp.float64:
        raise TypeError(f"{name} must be a wp.array of float64, got {a.dtype.__name__}")
    if not a.is_contiguous:
        raise ValueError(f"{name} must be a contiguous wp.array")


# ==================================================================== scipy (SuperLU)
@register_backend
class ScipyLU(Factorization):
    """SuperLU factorization ``P_r A P_c = L U`` of the whole matrix, float64, on the CPU.

    Args:
        A: ``(n, n)`` symmetric non-singular CSR matrix (validated by :func:`factorize`).
        permc_spec: SuperLU's column ordering: ``"MMD_AT_PLUS_A"`` (default: minimum degree on
            the pattern of ``A + A^T``, the right one for symmetric matrices), ``"COLAMD"``,
            ``"MMD_ATA"`` or ``"NATURAL"``.
        definite: ``A`` is positive definite: diagonal pivots without a threshold test. By
            default a small threshold (1e-3) still exchanges rows where a diagonal entry is
            too small (symmetric indefinite matrices). Either way SuperLU runs in symmetric
            mode (:func:`warpdeform.core.sparse.superlu`), which is what makes
            ``MMD_AT_PLUS_A`` fast.

    Raises:
        FactorizationError: ``A`` is singular (SuperLU found an exactly zero pivot).
    """

    name = "scipy"

    def __init__(self, A: sp.csr_matrix, *, permc_spec: str = "MMD_AT_PLUS_A", definite: bool = False):
        super().__init__(A)
        from ..core.sparse import superlu

        self.permc_spec = V.choice(
            "permc_spec", permc_spec, ("MMD_AT_PLUS_A", "COLAMD", "MMD_ATA", "NATURAL")
        )
        try:
            self._lu = superlu(A, permc_spec=self.permc_spec, definite=bool(definite))
        except RuntimeError as exc:  # "Factor is exactly singular"
            raise FactorizationError(f"the matrix is singular: SuperLU stopped with {exc!s}") from None

    @property
    def fill(self) -> int:
        """Non-zeros of the factors ``L`` and ``U`` together."""
        return int(self._lu.L.nnz + self._lu.U.nnz)

    def _solve_host(self, b: np.ndarray) -> np.ndarray:
        return self._lu.solve(b)


# ==================================================================== cholespy (Cholesky)
def _import_cholespy():
    try:
        import cholespy
    except ImportError:
        raise ImportError(
            "the 'cholespy' backend needs the optional package cholespy: "
            "pip install cholespy (or pip install warpdeform[cholespy])"
        ) from None
    return cholespy


@register_backend
class CholespyCholesky(Factorization):
    """Sparse Cholesky factorization ``A = L L^T`` (with a fill-reducing permutation) through
    ``cholespy.CholeskySolverD`` (float64): CHOLMOD on the CPU; on CUDA the factor is computed
    on the CPU and the triangular solves run on the GPU.

    Args:
        A: ``(n, n)`` symmetric positive definite CSR matrix (validated by :func:`factorize`;
            cholespy reads its lower triangle).
        device: ``None`` or ``"cpu"`` for the CPU; ``"cuda"``/``"cuda:N"`` to solve on the GPU.
            On CUDA the matrix is handed to cholespy as ``wp.array`` s through DLPack, and
            ``wp.array`` right-hand sides on that device are solved there without a host copy
            (at most 128 columns at once, cholespy's limit). UNTESTED on CUDA: no GPU was
            available when this was written; the CPU path, ``wp.array`` through DLPack included,
            is tested (``tests/test_linalg.py`` runs the CUDA cases where a GPU is present).

    Raises:
        ImportError: cholespy is not installed.
        FactorizationError: ``A`` is not positive definite (CHOLMOD's test).
    """

    name = "cholespy"
    spd_only = True
    on_device = True

    MAX_CUDA_COLUMNS: ClassVar[int] = 128

    @classmethod
    def available(cls) -> bool:
        return importlib.util.find_spec("cholespy") is not None

    def __init__(self, A: sp.csr_matrix, *, device: Any = None):
        super().__init__(A)
        cholespy = _import_cholespy()
        indptr = A.indptr.astype(np.int32)
        indices = A.indices.astype(np.int32)
        data = np.ascontiguousarray(A.data, dtype=np.float64)
        cuda = False
        if device is not None:
            from ..core.device import get_device

            dev = get_device(device)
            cuda = dev.is_cuda
            if cuda:
                self.device = dev
        if cuda:
            import warp as wp

            # cholespy takes any DLPack array: the CSR arrays on the GPU select its CUDA solver
            args = [wp.array(a, device=self.device) for a in (indptr, indices, data)]
        else:
            args = [indptr, indices, data]
        try:
            self._solver = cholespy.CholeskySolverD(self.n, *args, cholespy.MatrixType.CSR)
        except ValueError as exc:  # "Matrix is not positive definite!"
            raise FactorizationError(
                f"the matrix is not positive definite: cholespy stopped with {exc!s}"
            ) from None

    def _solve_host(self, b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b, dtype=np.float64)
        if self.device is None:
            x = np.empty_like(b)
            self._solver.solve(b, x)
            return x
        import warp as wp

        if b.ndim == 1 or b.shape[1] <= self.MAX_CUDA_COLUMNS:  # already cholespy's (n, k) layout
            b_cols = wp.array(b, dtype=wp.float64, device=self.device)
            x_cols = wp.empty_like(b_cols)
            self._cholespy_solve(b_cols, x_cols)
            return x_cols.numpy()
        b_rows = wp.array(np.ascontiguousarray(b.T), dtype=wp.float64, device=self.device)
        x_rows = wp.empty_like(b_rows)
        self._solve_rows(b_rows, x_rows)
        return x_rows.numpy().T

    def _solve_rows(self, b_rows: Any, x_rows: Any) -> None:
        import warp as wp

        k = b_rows.shape[0]
        if k == 1:
            self._cholespy_solve(b_rows.reshape((self.n,)), x_rows.reshape((self.n,)))
            return
        # cholespy wants (n, k): transpose through buffers kept per k, in blocks of 128 columns
        cache = self.__dict__.setdefault("_column_buffers", {})
        for start in range(0, k, self.MAX_CUDA_COLUMNS):
            stop = min(k, start + self.MAX_CUDA_COLUMNS)
            width = stop - start
            if width not in cache:
                cache[width] = (
                    wp.empty((self.n, width), dtype=wp.float64, device=self.device),
                    wp.empty((self.n, width), dtype=wp.float64, device=self.device),
                )
            b_cols, x_cols = cache[width]
            wp.copy(b_cols, b_rows[start:stop].transpose())
            self._cholespy_solve(b_cols, x_cols)
            wp.copy(x_rows[start:stop].transpose(), x_cols)

    def _cholespy_solve(self, b: Any, x: Any) -> None:
        """cholespy's solve on wp.arrays; on CUDA it may run on another stream than Warp's, so the
        device is synchronized before (b written) and after (x read by Warp's next launch)."""
        import warp as wp

        if self.device is None:
            self._solver.solve(b, x)
            return
        wp.synchronize_device(self.device)
        self._solver.solve(b, x)
        wp.synchronize_device(self.device)


# ==================================================================== Warp (CG)
class _ZeroRightHandSide(Exception):
    """Raised from the CG callback to restart a solve whose warm start must be reset."""

    def __init__(self, columns: np.ndarray):
        super().__init__()
        self.columns = columns


@register_backend
class WarpCG(Factorization):
    """Jacobi-preconditioned conjugate gradients on a Warp device (``warp.optim.linear.cg``).

    Nothing is factorized: the constructor uploads ``A`` as a float64 ``warp.sparse`` BSR matrix
    (1x1 blocks) and its inverse diagonal ``M = diag(A)^-1`` (the preconditioner). Each solve runs
    preconditioned CG on all ``k`` columns at once (``warp.optim.linear.MultiRHSOperator``: one
    sparse product per iteration for all columns, each column with its own step sizes and
    tolerance), starting from the previous solution for the same ``k`` (a warm start: in a loop of
    solves whose right-hand sides change little it converges in few iterations), and stops when
    every column satisfies

        ||b_j - A x_j||_2 <= max(tol * ||b_j||_2, atol).

    A column whose right-hand side is exactly zero is solved by ``x_j = 0``.

    Args:
        A: ``(n, n)`` symmetric positive definite CSR matrix (validated by :func:`factorize`).
        device: the Warp device (``None``: Warp's default). Use CUDA: on the CPU device Warp's CG
            is orders of magnitude slower than the ``"scipy"`` backend. Tested on the CPU device
            only so far (no GPU was available when this was written; the same Warp calls run on
            CUDA, and ``tests/test_linalg.py`` covers ``cuda:0`` where present).
        tol: relative residual tolerance (default 1e-8).
        atol: absolute residual tolerance (default 0: relative only).
        maxiter: iteration limit (``None``: ``n``).
        check_every: iterations between host-side convergence checks (each reads a few numbers
            back); on CUDA the iterations in between run as one captured graph.

    Attributes:
        info: :class:`SolveInfo` of the last solve (iterations, residual, tolerance).

    Raises:
        ConvergenceError: from :meth:`solve`, when ``maxiter`` is reached first.
    """

    name = "warp"
    spd_only = True
    on_device = True

    def __init__(
        self,
        A: sp.csr_matrix,
        *,
        device: Any = None,
        tol: float = 1e-8,
        atol: float = 0.0,
        maxiter: int | None = None,
        check_every: int = 10,
    ):
        super().__init__(A)
        import warp as wp
        import warp.sparse as wps

        from ..core.device import get_device

        self.device = get_device(device)
        self.tol = V.positive_float("tol", tol)
        self.atol = V.nonnegative_float("atol", atol)
        self.maxiter = self.n if maxiter is None else V.positive_int("maxiter", maxiter)
        self.check_every = V.positive_int("check_every", check_every)
        coo = A.tocoo()
        self._A = wps.bsr_from_triplets(
            self.n,
            self.n,
            wp.array(coo.row.astype(np.int32), device=self.device),
            wp.array(coo.col.astype(np.int32), device=self.device),
            wp.array(coo.data, dtype=wp.float64, device=self.device),
        )
        self._inv_diag = 1.0 / A.diagonal()
        self._states: dict[int, dict[str, Any]] = {}

    def _state(self, k: int) -> dict[str, Any]:
        """The CG state for ``k`` columns: operator, preconditioner, buffers (made once per k)."""
        st = self._states.get(k)
        if st is not None:
            return st
        import warp as wp
        from warp.optim.linear import MultiRHSOperator, aslinearoperator, cg

        n = self.n
        b = wp.zeros(k * n, dtype=wp.float64, device=self.device)
        x = wp.zeros(k * n, dtype=wp.float64, device=self.device)  # the warm start
        op = MultiRHSOperator(self._A, k)
        M = aslinearoperator(wp.array(np.tile(self._inv_diag, k), dtype=wp.float64, device=self.device))
        st = {"b": b, "x": x, "x_rows": x.reshape((k, n)), "b_rows": b.reshape((k, n)), "check_zero": True}

        def callback(iteration: int, residual: float, tolerance: float) -> None:
            if iteration == 0 and st["check_zero"]:
                norms = st["cg"].rhs_norm_sq.numpy()
                zero = np.flatnonzero(norms == 0.0)
                if zero.size:
                    raise _ZeroRightHandSide(zero)

        st["cg"] = cg(
            op,
            b,
            x,
            tol=self.tol,
            atol=self.atol,
            maxiter=self.maxiter,
            M=M,
            callback=callback,
            check_every=self.check_every,
            run=False,
        )
        self._states[k] = st
        return st

    def reset(self) -> None:
        """Forget the warm starts: the next solves start from zero."""
        for st in self._states.values():
            st["x"].zero_()

    def _solve_host(self, b: np.ndarray) -> np.ndarray:
        k = b.shape[1]
        st = self._state(k)
        st["b_rows"].assign(np.ascontiguousarray(b.T))
        self._run(st, st["b"])
        return np.ascontiguousarray(st["x_rows"].numpy().T)

    def _solve_rows(self, b_rows: Any, x_rows: Any) -> None:
        import warp as wp

        k = b_rows.shape[0]
        st = self._state(k)
        self._run(st, b_rows.reshape((k * self.n,)))
        wp.copy(x_rows, st["x_rows"])

    def _run(self, st: dict[str, Any], b: Any) -> None:
        solver = st["cg"]
        st["check_zero"] = True
        try:
            iterations, residual, tolerance = solver(b=b)
        except _ZeroRightHandSide as zero:
            for j in zero.columns:
                st["x_rows"][int(j)].zero_()  # A x = 0 is solved by x = 0: start there
            st["check_zero"] = False
            iterations, residual, tolerance = solver(b=b)
        rhs_norms = np.sqrt(solver.rhs_norm_sq.numpy())
        rhs = float(rhs_norms.max())
        # the loop stops early only once every column has converged; at maxiter, check the
        # largest residual against the smallest column tolerance
        converged = iterations < self.maxiter or residual <= max(self.tol * float(rhs_norms.min()), self.atol)
        self.info = SolveInfo(int(iterations), float(residual), float(tolerance), rhs, bool(converged))
        if not converged:
            raise ConvergenceError(
                f"warp CG did not converge in {iterations} iterations: residual {residual:.3g} > tolerance "
                f"{tolerance:.3g} (tol={self.tol:g} relative to ||b|| = {rhs:.3g}, atol={self.atol:g}); raise "
                "maxiter, loosen tol, or use a direct backend ('scipy', 'cholespy')",
                self.info,
            )


# ==================================================================== factorize
def validated_matrix(name: str, A: Any) -> sp.csr_matrix:
    """``A`` checked (sparse or dense, square, real, finite, symmetric) as float64 CSR."""
    M = C.sparse_matrix(name, A)
    C.check_finite_sparse(name, M)
    C.check_symmetric(name, M)
    return M


def _backend_class(backend: Any) -> type[Factorization]:
    if not isinstance(backend, str):
        raise TypeError(f"backend must be a string, one of {backend_names()}, got {type(backend).__name__}")
    try:
        return _BACKENDS[backend]
    except KeyError:
        raise ValueError(f"backend must be one of {backend_names()}, got {backend!r}") from None


def _factorize_checked(A: sp.csr_matrix, backend: str, name: str, options: dict[str, Any]) -> Factorization:
    """Factorize an already validated symmetric CSR matrix (positive diagonal checked here for
    the SPD backends)."""
    cls = _backend_class(backend)
    if cls.spd_only:
        C.check_positive_diagonal(name, A, backend=cls.name)
    try:
        return cls(A, **options)
    except TypeError as exc:
        if "unexpected keyword" in str(exc):
            raise TypeError(f"backend {cls.name!r} does not take that option: {exc}") from None
        raise


def factorize(
    A: Any, *, backend: str = "scipy", check_singular: bool = True, **options: Any
) -> Factorization:
    """Factorize a sparse symmetric matrix once for any number of solves ``A x = b``.

    Args:
        A: ``(n, n)`` matrix, scipy sparse (any format) or dense numpy: square, finite, symmetric
            (to ``1e-12 * max|A|``), non-singular; positive definite for ``"cholespy"`` and
            ``"warp"`` (a cotangent Laplacian ``L`` is negative semi-definite: factorize ``-L``,
            plus a positive definite term or with fixed values, see
            :class:`~warpdeform.linalg.MinQuadWithFixed`).
        backend: ``"scipy"`` (default), ``"cholespy"`` or ``"warp"`` (see the module docstring and
            :func:`available_backends`).
        check_singular: test every connected component of ``A``'s sparsity graph for a constant
            null vector (all rows summing to zero, see :mod:`warpdeform.linalg.checks`) before
            factorizing, and name the first singular one.
        **options: the backend's keyword arguments: ``permc_spec``, ``definite``
            (:class:`ScipyLU`); ``device`` (:class:`CholespyCholesky`); ``device``, ``tol``,
            ``atol``, ``maxiter``, ``check_every`` (:class:`WarpCG`).

    Returns:
        A :class:`Factorization`; ``.solve(b)`` takes ``(n,)`` or ``(n, k)``.

    Raises:
        TypeError: ``A`` is not a matrix or not real; unknown backend option.
        ValueError: not square, empty, non-finite (the entry is named), not symmetric (the largest
            asymmetry is given), a singular component (named), a non-positive diagonal entry for an
            SPD backend, unknown backend.
        FactorizationError: (a ``ValueError``) the backend found ``A`` singular or not positive
            definite.
        ImportError: the backend's optional package is missing.

    References:
        T. A. Davis, *Direct Methods for Sparse Linear Systems*, SIAM, 2006.
    """
    cls = _backend_class(backend)
    M = validated_matrix("A", A)
    if check_singular:
        C.check_components("A", M, np.zeros(0, dtype=np.int64))
    return _factorize_checked(M, cls.name, "A", options)


# the backends of their own modules register on import
from . import schur as _schur  # noqa: E402, F401
