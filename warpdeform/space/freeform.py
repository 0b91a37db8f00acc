"""Free-form deformation (FFD): a lattice of control points deforms the space it encloses.

A :class:`Lattice` is a parallelepiped with corner ``X0`` and edge vectors ``S, T, U`` holding
``l+1 x m+1 x n+1`` control points ``P_ijk``. A point ``X`` of the box has lattice coordinates
(Sederberg & Parry 1986)

    s = (T x U) . (X - X0) / ((T x U) . S),   t = (U x S) . (X - X0) / ((U x S) . T),
    u = (S x T) . (X - X0) / ((S x T) . U),

i.e. ``(s, t, u) = M^-1 (X - X0)`` with ``M = [S T U]`` (columns), and is deformed to

    X' = sum_ijk B_i(s) B_j(t) B_k(u) P_ijk

with Bernstein polynomials ``B_i^l(s) = C(l, i) s^i (1 - s)^(l - i)`` (``basis="bernstein"``, any
degree per axis) or clamped uniform cubic B-splines (``basis="bspline"``: local support, so large
lattices stay cheap). :class:`FFD` precomputes ``(s, t, u)`` once on the device and then evaluates
the lattice per frame in one Warp kernel; :meth:`FFD.fit` is direct manipulation (drag points of
the model, solve for the control points).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core import validate as V

__all__ = ["Lattice", "FFD", "ffd"]

BASES = ("bernstein", "bspline")
OUTSIDE_MODES = ("keep", "extrapolate", "falloff")
_OUTSIDE_CODE = {"keep": 0, "extrapolate": 1, "falloff": 2}
MAX_BERNSTEIN_POINTS = 32  # kernels.ffd.MAX_BERNSTEIN_POINTS (kept here so Lattice needs no Warp)
_MIN_RELATIVE_VOLUME = 1e-8  # |det M| / (|S| |T| |U|) below this is a degenerate lattice
_INSIDE_TOLERANCE = 1e-9  # lattice units: points this close to the box count as inside
_CHUNK = 1 << 15  # points per block in the numpy evaluation
# CUDA launches of the "columns" power-form kernels: threads a block, and resident threads an SM
# by value (64 registers) / through the shared tile (80 registers): the fastest of the grids
# measured by benchmarks/probe_ffd_lean.py on an H100
COLUMN_BLOCK = 256
COLUMN_THREADS_PER_SM = {True: 1024, False: 512}
# The kernels run in float32: geometry beyond these magnitudes would over- or underflow there.
_FLOAT32_LARGEST = 1e30  # points, origin, edge lengths, control-point displacements
_FLOAT32_SMALLEST = 1e-30  # edge lengths
# outside="extrapolate": the largest amplification prod_a sum_i |B_i(c_a)| of the control-point
# offsets' float32 round-off (2^24 = 1 / float32 epsilon: beyond it round-off exceeds the
# displacement itself, and far enough out the polynomials overflow float32 into inf and NaN)
_MAX_EXTRAPOLATION_GAIN = float(2**24)
# FFD.fit: singular values below this fraction of the largest are treated as zero (truncated SVD)
_FIT_RCOND = 1e-6


# --------------------------------------------------------------------------- 1-D bases (numpy)
@functools.lru_cache(maxsize=1)
def _power_basis() -> np.ndarray:
    """``(64, 64)`` float64 map from a 4x4x4 lattice's flat control values (index
    ``(i * 4 + j) * 4 + k``) to the coefficients ``C_abc`` (index ``(a * 4 + b) * 4 + c``) of
    ``s'^a t'^b u'^c``, ``s' = s - 1/2``: the tensor product of the cubic Bernstein-to-centred-power
    change of basis ``B_i(s) = sum_a T[i, a] s'^a``."""
    x = np.array([-0.5, -0.25, 0.0, 0.25, 0.5])  # samples of s' in [-1/2, 1/2]
    s = x + 0.5
    bern = np.stack([(1 - s) ** 3, 3 * s * (1 - s) ** 2, 3 * s**2 * (1 - s), s**3], axis=1)  # (5, 4)
    vander = np.vander(x, 4, increasing=True)  # (5, 4): powers of s'
    T = np.linalg.lstsq(vander, bern, rcond=None)[0].T  # B_i = sum_a T[i, a] s'^a (exact: cubics)
    basis = np.einsum("ia,jb,kc->abcijk", T, T, T).reshape(64, 64)
    basis.setflags(write=False)
    return basis


def _clamped_knots(n: int) -> np.ndarray:
    """Clamped uniform cubic knot vector for ``n > 4`` control points: ``n + 4`` knots on [0, 1]."""
    spans = n - 3
    return np.clip((np.arange(n + 4) - 3) / spans, 0.0, 1.0)


def _axis_rest(n: int, bspline: bool) -> np.ndarray:
    """Rest parameter of each control point along one axis.

    Bernstein: ``i / (n - 1)`` (Sederberg & Parry). Cubic B-spline: the Greville abscissae
    ``(U_{i+1} + U_{i+2} + U_{i+3}) / 3``, the positions that make the spline reproduce the
    identity (linear precision); for ``n <= 4`` both coincide.
    """
    if not bspline or n <= 4:
        return np.arange(n) / (n - 1)
    U = _clamped_knots(n)
    return (U[1 : n + 1] + U[2 : n + 2] + U[3 : n + 3]) / 3.0


def _axis_basis(x: np.ndarray, n: int, bspline: bool) -> tuple[np.ndarray, np.ndarray]:
    """Vectorized float64 basis of one axis: ``first`` (k,) index of the first non-zero function
    and ``values`` (k, c) of the c non-zero functions (c = n for Bernstein, 4 for B-splines).
    Outside [0, 1] the end polynomials are extended (the same convention as the kernels)."""
    x = np.asarray(x, dtype=np.float64)
    if not bspline or n <= 4:
        d = n - 1
        i = np.arange(n)
        coef = np.array([math.comb(d, int(r)) for r in i], dtype=np.float64)
        values = coef * x[:, None] ** i * (1.0 - x[:, None]) ** (d - i)
        return np.zeros(len(x), dtype=np.int64), values
    U = _clamped_knots(n)
    spans = n - 3
    span = np.clip(np.floor(x * spans).astype(np.int64), 0, spans - 1)
    k = span + 3
    N = np.zeros((len(x), 4))
    N[:, 0] = 1.0
    left = np.zeros((len(x), 4))
    right = np.zeros((len(x), 4))
    for j in range(1, 4):
        left[:, j] = x - U[k + 1 - j]
        right[:, j] = U[k + j] - x
        saved = np.zeros(len(x))
        for r in range(j):
            temp = N[:, r] / (right[:, r + 1] + left[:, j - r])
            N[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        N[:, j] = saved
    return span, N


# --------------------------------------------------------------------------- lattice
class Lattice:
    """A parallelepiped lattice of control points for free-form deformation.

    Rest control points sit on a regular grid of the box,

        P_ijk = X0 + (i/l) S + (j/m) T + (k/n) U,   l, m, n = shape - 1,

    for ``basis="bernstein"``; for ``basis="bspline"`` the fractions ``i/l`` are replaced by the
    Greville abscissae of the clamped cubic knot vector (equal to ``i/l`` when an axis has at most
    4 points), so the undeformed lattice reproduces the identity for either basis.

    Args:
        origin: ``(3,)`` corner ``X0`` of the box, world units.
        axes: ``(3, 3)`` edge vectors, rows ``S, T, U``; need not be orthogonal, but must span a
            volume (relative volume ``|det| / (|S| |T| |U|) >= 1e-8``).
        shape: control points per axis ``(l+1, m+1, n+1)``, each at least 2. Bernstein: degree
            ``shape - 1`` per axis, at most 32 points per axis. B-spline: cubic when an axis has
            more than 4 points (degree ``shape - 1`` otherwise).
        basis: ``"bernstein"`` (Sederberg & Parry) or ``"bspline"`` (clamped uniform cubic).

    Attributes:
        control_points: ``shape + (3,)`` float64, writable in place (``lat.control_points[1, 2, 3]
            += d``) or by assignment (validated: shape, finite).
        rest_control_points: ``shape + (3,)`` float64, read-only.

    References:
        T. W. Sederberg and S. R. Parry, "Free-form deformation of solid geometric models",
        SIGGRAPH 1986. L. Piegl and W. Tiller, "The NURBS Book", 2nd ed., Springer 1997 (B-spline
        evaluation, Greville abscissae).
    """

    def __init__(self, origin: Any, axes: Any, shape: Sequence[int] = (4, 4, 4), *, basis: str = "bernstein"):
        self._origin = V.float_array("origin", origin, (3,))
        self._axes = V.float_array("axes", axes, (3, 3))
        self._basis = V.choice("basis", basis, BASES)
        self._shape = _check_lattice_shape(shape, self._basis)
        peak = np.abs(self._axes).max(axis=1)
        for name, m in zip("STU", peak):
            if m == 0.0:
                raise ValueError(f"axes row {name} is a zero vector: the lattice is degenerate (zero volume)")
        # unit edge directions first (scaled by the row's largest entry so that neither the norm
        # nor the determinant over- or underflows for very large or very small lattices)
        scaled = self._axes / peak[:, None]
        directions = scaled / np.linalg.norm(scaled, axis=1)[:, None]
        with np.errstate(over="ignore", under="ignore"):
            volume = float(np.linalg.det(self._axes))
        relative = abs(float(np.linalg.det(directions)))
        if relative < _MIN_RELATIVE_VOLUME:
            raise ValueError(
                f"axes are degenerate: the lattice volume is {volume:.3g} (relative {relative:.3g}, "
                f"need >= {_MIN_RELATIVE_VOLUME:g}); S, T, U must be linearly independent"
            )
        self._origin.setflags(write=False)
        self._axes.setflags(write=False)
        self._matrix = np.ascontiguousarray(self._axes.T)  # M = [S T U] as columns
        self._matrix_inv = np.linalg.inv(self._matrix)
        self._matrix.setflags(write=False)
        self._matrix_inv.setflags(write=False)
        bs = self._basis == "bspline"
        grids = np.meshgrid(*[_axis_rest(n, bs) for n in self._shape], indexing="ij")
        params = np.stack(grids, axis=-1)  # shape + (3,)
        self._rest = self._origin + params @ self._axes
        self._rest.setflags(write=False)
        self._control_points = self._rest.copy()

    @classmethod
    def around(
        cls, points: Any, shape: Sequence[int] = (4, 4, 4), *, padding: float = 0.05, basis: str = "bernstein"
    ) -> Lattice:
        """An axis-aligned lattice enclosing ``points``.

        The bounding box grows by ``padding`` times its largest extent on every side (so flat
        point sets, e.g. a plane, still get a box of non-zero volume).

        Args:
            points: ``(n, 3)`` points to enclose.
            shape: control points per axis.
            padding: margin as a fraction of the largest extent, >= 0.
            basis: ``"bernstein"`` or ``"bspline"``.
        """
        pts = V.points_array("points", points)
        padding = V.nonnegative_float("padding", padding)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        extent = hi - lo
        largest = float(extent.max())
        if largest == 0.0:
            raise ValueError("points all coincide: a lattice around them would have zero volume")
        pad = padding * largest
        size = extent + 2.0 * pad
        if (size <= 0.0).any():
            axis = "xyz"[int(np.argmin(size))]
            raise ValueError(f"points are flat along {axis}: use padding > 0 to give the lattice a volume")
        return cls(lo - pad, np.diag(size), shape, basis=basis)

    # ------------------------------------------------------------------ properties
    @property
    def origin(self) -> np.ndarray:
        """``(3,)`` corner ``X0`` (read-only)."""
        return self._origin

    @property
    def axes(self) -> np.ndarray:
        """``(3, 3)`` edge vectors as rows ``S, T, U`` (read-only)."""
        return self._axes

    @property
    def matrix(self) -> np.ndarray:
        """``(3, 3)`` float64 ``M = [S T U]``, the edge vectors as columns (read-only): the rest
        position of lattice coordinates ``c`` is ``X0 + M c``."""
        return self._matrix

    @property
    def matrix_inverse(self) -> np.ndarray:
        """``(3, 3)`` float64 ``M^-1`` (read-only): lattice coordinates ``c = M^-1 (X - X0)``."""
        return self._matrix_inv

    @property
    def shape(self) -> tuple[int, int, int]:
        """Control points per axis."""
        return self._shape

    @property
    def basis(self) -> str:
        return self._basis

    @property
    def degrees(self) -> tuple[int, int, int]:
        """Polynomial degree per axis."""
        if self._basis == "bspline":
            return tuple(min(3, n - 1) for n in self._shape)  # type: ignore[return-value]
        return tuple(n - 1 for n in self._shape)  # type: ignore[return-value]

    @property
    def control_point_count(self) -> int:
        return int(np.prod(self._shape))

    @property
    def rest_control_points(self) -> np.ndarray:
        """``shape + (3,)`` float64 rest positions (read-only)."""
        return self._rest

    @property
    def control_points(self) -> np.ndarray:
        """``shape + (3,)`` float64 current positions; edit in place or assign."""
        return self._control_points

    @control_points.setter
    def control_points(self, value: Any) -> None:
        self._control_points[...] = self.check_control_points(value)

    def reset(self) -> None:
        """Put every control point back at its rest position."""
        self._control_points[...] = self._rest

    @property
    def volume(self) -> float:
        """Signed volume ``det [S T U]`` of the box."""
        return float(np.linalg.det(self._matrix))

    def check_control_points(self, value: Any, name: str = "control_points") -> np.ndarray:
        """Validate control points given as ``shape + (3,)`` or ``(l*m*n, 3)``; returns
        ``shape + (3,)`` float64. Raises ``ValueError`` for other shapes and NaN/inf."""
        arr = V.float_array(name, value)
        if arr.shape == (self.control_point_count, 3):
            arr = arr.reshape(self._shape + (3,))
        if arr.shape != self._shape + (3,):
            raise ValueError(
                f"{name} must have shape {self._shape + (3,)} (or ({self.control_point_count}, 3)), got {arr.shape}"
            )
        return arr

    # ------------------------------------------------------------------ geometry (numpy, float64)
    def local_coordinates(self, points: Any) -> np.ndarray:
        """``(n, 3)`` lattice coordinates ``(s, t, u) = M^-1 (X - X0)`` of ``points`` (float64);
        the box is ``[0, 1]^3``."""
        pts = V.points_array("points", points)
        return (pts - self._origin) @ self._matrix_inv.T

    def world(self, local: Any) -> np.ndarray:
        """``(n, 3)`` rest positions ``X0 + M c`` of lattice coordinates ``c``."""
        c = V.points_array("local", local)
        return self._origin + c @ self._axes

    def contains(self, points: Any) -> np.ndarray:
        """``(n,)`` bool: inside the box or on its boundary."""
        c = self.local_coordinates(points)
        tol = _INSIDE_TOLERANCE
        return ((c >= -tol) & (c <= 1.0 + tol)).all(axis=1)

    def _local_basis(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat control-point indices and tensor-product weights, each ``(k, cs * ct * cu)``."""
        bs = self._basis == "bspline"
        (fs, ws), (ft, wt), (fu, wu) = (_axis_basis(local[:, a], self._shape[a], bs) for a in range(3))
        nx, ny, nz = self._shape
        i = fs[:, None] + np.arange(ws.shape[1])
        j = ft[:, None] + np.arange(wt.shape[1])
        k = fu[:, None] + np.arange(wu.shape[1])
        flat = (i[:, :, None, None] * ny + j[:, None, :, None]) * nz + k[:, None, None, :]
        weights = ws[:, :, None, None] * wt[:, None, :, None] * wu[:, None, None, :]
        return flat.reshape(len(local), -1), weights.reshape(len(local), -1)

    def basis_matrix(self, local: Any) -> Any:
        """``scipy.sparse.csr_matrix`` ``(k, l*m*n)`` W with ``X'(c_a) = (W @ P)[a]`` for the flat
        control points ``P`` (C order), float64. Used by :meth:`FFD.fit`."""
        import scipy.sparse as sp

        c = V.points_array("local", local)
        flat, weights = self._local_basis(c)
        rows = np.repeat(np.arange(len(c)), flat.shape[1])
        return sp.csr_matrix(
            (weights.ravel(), (rows, flat.ravel())), shape=(len(c), self.control_point_count)
        )

    def evaluate(self, local: Any, control_points: Any = None) -> np.ndarray:
        """Vectorized float64 numpy evaluation ``X'(s, t, u) = sum B_i B_j B_k P_ijk`` at ``(k, 3)``
        lattice coordinates (polynomials extended outside [0, 1]); the CPU baseline of the kernels.

        Blocks of 32k points: the basis per axis, their outer products, then one matrix product
        with the control points (Bernstein lattices up to 512 control points) or one gather of the
        64 control points each point touches (B-splines, larger Bernstein lattices).
        """
        c = V.points_array("local", local)
        P = (
            self._control_points if control_points is None else self.check_control_points(control_points)
        ).reshape(-1, 3)
        out = np.empty((len(c), 3))
        bs = self._basis == "bspline"
        dense = not bs or max(self._shape) <= 4  # every basis function is non-zero: one matrix product
        if dense and self.control_point_count <= 512:
            for lo in range(0, len(c), _CHUNK):
                block = c[lo : lo + _CHUNK]
                ws, wt, wu = (_axis_basis(block[:, a], self._shape[a], bs)[1] for a in range(3))
                W = (ws[:, :, None, None] * wt[:, None, :, None] * wu[:, None, None, :]).reshape(
                    len(block), -1
                )
                out[lo : lo + len(block)] = W @ P
            return out
        for lo in range(0, len(c), _CHUNK):
            block = c[lo : lo + _CHUNK]
            flat, weights = self._local_basis(block)
            out[lo : lo + len(block)] = np.einsum("kc,kcd->kd", weights, P[flat])
        return out

    def __repr__(self) -> str:
        return (
            f"Lattice(origin={self._origin.tolist()}, axes={self._axes.tolist()}, shape={self._shape}, "
            f"basis={self._basis!r})"
        )


def _check_lattice_shape(shape: Any, basis: str) -> tuple[int, int, int]:
    try:
        items = tuple(shape)
    except TypeError:
        raise TypeError(f"shape must be a sequence of 3 integers, got {type(shape).__name__}") from None
    if len(items) != 3:
        raise ValueError(f"shape must have 3 entries (control points per axis), got {len(items)}: {items}")
    out = []
    for a, n in enumerate(items):
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
            raise TypeError(f"shape[{a}] must be an integer, got {type(n).__name__}")
        if n < 2:
            raise ValueError(f"shape[{a}] must be at least 2 (control points per axis), got {int(n)}")
        if basis == "bernstein" and n > MAX_BERNSTEIN_POINTS:
            raise ValueError(
                f"shape[{a}] is {int(n)}, but the Bernstein basis supports at most {MAX_BERNSTEIN_POINTS} "
                f"control points per axis (degree {MAX_BERNSTEIN_POINTS - 1}); use basis='bspline' for large lattices"
            )
        out.append(int(n))
    return tuple(out)  # type: ignore[return-value]


def _check_float32_range(lattice: Lattice, rest: np.ndarray) -> None:
    """Raise ``ValueError`` for points or lattices the float32 kernels cannot represent."""
    largest = float(np.abs(rest).max())
    if largest > _FLOAT32_LARGEST:
        raise ValueError(
            f"points has a coordinate of magnitude {largest:.3g}: beyond the float32 range of the kernels "
            f"(at most {_FLOAT32_LARGEST:g})"
        )
    corner = float(np.abs(lattice.origin).max())
    peak = np.abs(lattice.axes).max(axis=1)
    if corner > _FLOAT32_LARGEST or peak.max() > _FLOAT32_LARGEST or peak.min() < _FLOAT32_SMALLEST:
        raise ValueError(
            f"lattice origin {lattice.origin.tolist()} / edge vectors of magnitude {peak.min():.3g} .. "
            f"{peak.max():.3g} are outside the float32 range of the kernels (origin at most "
            f"{_FLOAT32_LARGEST:g}, edges between {_FLOAT32_SMALLEST:g} and {_FLOAT32_LARGEST:g})"
        )


def _check_extrapolation(lattice: Lattice, rest: np.ndarray) -> None:
    """``outside="extrapolate"``: refuse points so far outside the box that the float32 kernels
    would return round-off or overflow (inf, NaN) instead of the extrapolated polynomial.

    The gain ``prod_a sum_i |B_i(c_a)|`` bounds how much the evaluation amplifies the relative
    round-off of the control-point offsets; it is 1 inside the box (a non-negative partition of
    unity) and grows like ``|c|^degree`` outside it.
    """
    local = lattice.local_coordinates(rest)
    tol = _INSIDE_TOLERANCE
    rows = np.flatnonzero(((local < -tol) | (local > 1.0 + tol)).any(axis=1))
    bs = lattice.basis == "bspline"
    for lo in range(0, len(rows), _CHUNK):
        block = rows[lo : lo + _CHUNK]
        c = local[block]
        with np.errstate(over="ignore", invalid="ignore"):
            gain = np.ones(len(block))
            for a in range(3):
                gain *= np.abs(_axis_basis(c[:, a], lattice.shape[a], bs)[1]).sum(axis=1)
        bad = ~(gain <= _MAX_EXTRAPOLATION_GAIN)
        if bad.any():
            k = int(np.argmax(np.where(np.isfinite(gain), gain, np.inf)))
            raise ValueError(
                f"points[{int(block[k])}] lies at lattice coordinates {np.round(c[k], 3).tolist()}, too far "
                f"outside the box for outside='extrapolate' with degrees {lattice.degrees}: the polynomials "
                f"amplify float32 round-off there by {gain[k]:.3g} (at most {_MAX_EXTRAPOLATION_GAIN:.3g}); "
                f"use a larger lattice, lower degrees, or outside='falloff'"
            )


def _basis_structs(K: Any, shape: tuple[int, int, int], bspline: int) -> dict[str, Any]:
    """The kernels' basis description per kernel family ("tricubic", "small", "general"; see
    ``kernels.space.ffd.FFD_DEFORM``) for a lattice of ``shape``."""
    nx, ny, nz = shape
    local = K.LocalBasis()
    local.nx, local.ny, local.nz, local.bspline = nx, ny, nz, bspline
    bernstein = K.BernsteinBasis()
    bernstein.nx, bernstein.ny, bernstein.nz = nx, ny, nz
    return {"tricubic": K.TricubicBasis(), "small": local, "general": bernstein}


# --------------------------------------------------------------------------- deformer
class FFD:
    """Free-form deformation of a fixed set of points by a lattice, on a Warp device.

    Precompute once (``FFD(lattice, points)``: the points' lattice coordinates, on the device),
    then deform per frame with only the control points:

        X'(X) = sum_ijk B_i(s) B_j(t) B_k(u) P_ijk                (inside the box)

    Points outside the box ``[0, 1]^3`` follow ``outside``:

    - ``"keep"``: they stay at their rest positions.
    - ``"extrapolate"``: the polynomials (end spans for B-splines) are evaluated beyond [0, 1].
      Outside the box the float32 round-off of the control-point offsets is amplified by
      ``prod_a sum_i |B_i(c_a)|`` (1 inside, growing like ``|c|^degree``): high degrees lose
      digits quickly away from the box, and points where the gain exceeds ``2^24`` (round-off
      larger than the displacement, then float32 overflow) are refused with a ``ValueError``.
    - ``"falloff"``: a point X at world distance d from the box moves by the displacement of the
      nearest point ``X_c`` of the box, faded out over ``falloff`` world units,
      ``X' = X + w(d) (X'(c) - X_c)``, ``w(d) = 1 - smoothstep(d / falloff)``. The deformation is
      then continuous across the box boundary (w = 1 there) and the band's outer edge.

    The kernels evaluate ``X0 + M c + sum B B B (P - P^rest)`` (equal by linear precision), so the
    float32 round-off scales with the displacement, not with the coordinates' magnitude.

    Points on the boundary (within 1e-9 lattice units) are inside. Normals, when asked, follow the
    inverse transpose of the deformation's Jacobian, computed analytically in the kernel from the
    basis derivatives: ``n' = normalize(J^-T n)``, ``J = D M^-1``, ``D = [dX'/ds dX'/dt dX'/du]``.

    Args:
        lattice: the :class:`Lattice` (its geometry is fixed; its control points are read per call).
        points: ``(n, 3)`` rest points, world units (numpy or ``wp.array``).
        outside: ``"keep"``, ``"extrapolate"`` or ``"falloff"``.
        falloff: width of the falloff band, world units; required (> 0) with ``outside="falloff"``.
        device: Warp device (``None``: Warp's default).

    Raises:
        ValueError: bad ``outside``/``falloff``; points, lattice or (per call) control-point
            displacements beyond the float32 range of the kernels (magnitudes above 1e30, edges
            below 1e-30); with ``"extrapolate"``, points too far outside the box (see above).

    References:
        T. W. Sederberg and S. R. Parry, "Free-form deformation of solid geometric models",
        SIGGRAPH 1986. W. M. Hsu, J. F. Hughes and H. Kaufman, "Direct manipulation of free-form
        deformations", SIGGRAPH 1992 (:meth:`fit`).
    """

    def __init__(
        self,
        lattice: Lattice,
        points: Any,
        *,
        outside: str = "keep",
        falloff: float = 0.0,
        device: Any = None,
    ):
        import warp as wp

        from ..core.device import get_device, to_warp
        from ..kernels.space import ffd as K

        if not isinstance(lattice, Lattice):
            raise TypeError(f"lattice must be a warpdeform.Lattice, got {type(lattice).__name__}")
        self.lattice = lattice
        self.outside = V.choice("outside", outside, OUTSIDE_MODES)
        self.falloff = V.nonnegative_float("falloff", falloff)
        if self.outside == "falloff" and self.falloff <= 0.0:
            raise ValueError(
                f"falloff must be positive with outside='falloff' (world units), got {self.falloff}"
            )
        if self.outside != "falloff" and self.falloff != 0.0:
            raise ValueError(
                f"falloff={self.falloff} is only used with outside='falloff', but outside={self.outside!r}"
            )
        self.device = get_device(device)
        rest = points.numpy() if V.is_warp_array(points) else points
        rest = V.points_array("points", rest)
        _check_float32_range(lattice, rest)
        if self.outside == "extrapolate":
            _check_extrapolation(lattice, rest)
        self.vertex_count = len(rest)
        n = self.vertex_count
        dev = self.device

        self._shape = lattice.shape
        self._bspline = 1 if lattice.basis == "bspline" else 0
        # kernel family: "tricubic" (4x4x4, fully unrolled fast path), "small" (at most 4 non-zero
        # functions per axis: low-degree Bernstein, every B-spline), "general" (Bernstein, any degree)
        if self._shape == (4, 4, 4):
            self._path = "tricubic"
            # points-only frames evaluate the centred power form from the rest points (on the
            # CPU 8 points per thread in SIMD lanes: ffd_tricubic_power_block_kernel)
            self._power = True
        elif self._bspline == 1 or max(self._shape) <= 4:
            self._path = "small"
        else:
            self._path = "general"
        M, M_inv = lattice.matrix, lattice.matrix_inverse
        self._origin32 = wp.vec3(*lattice.origin.astype(np.float32))
        self._axes32 = wp.mat33(*M.astype(np.float32).ravel())
        self._axes_inv32 = wp.mat33(*M_inv.astype(np.float32).ravel())
        self._bases = _basis_structs(K, self._shape, self._bspline)
        self._center32 = wp.vec3(*(lattice.origin + M @ np.full(3, 0.5)).astype(np.float32))

        self._rest = to_warp(rest, wp.vec3, dev, name="points")
        self._coords = wp.empty(n, dtype=wp.vec4, device=dev)
        rest64 = wp.array(rest, dtype=wp.vec3d, device=dev)
        wp.launch(
            K.ffd_local_coordinates_kernel,
            dim=n,
            inputs=[
                rest64,
                wp.vec3d(*lattice.origin),
                wp.mat33d(*M.ravel()),
                wp.mat33d(*M_inv.ravel()),
                _OUTSIDE_CODE[self.outside],
                wp.float64(self.falloff if self.falloff > 0 else 1.0),
                wp.float64(_INSIDE_TOLERANCE),
            ],
            outputs=[self._coords],
            device=dev,
        )
        del rest64
        # every point inside the box (the usual lattice around a mesh): the power kernel skips its test
        self._all_inside = int(bool(lattice.contains(rest).all())) if n else 1
        # per frame the kernels read the control-point displacements P - P^rest (see kernels.ffd)
        self._rest_cp_host = lattice.rest_control_points.reshape(-1, 3)
        self._rest_cp = wp.array(self._rest_cp_host.astype(np.float32), dtype=wp.vec3, device=dev)
        self._offsets_host = np.empty((lattice.control_point_count, 3), dtype=np.float64)
        self._offsets_host32 = np.empty((lattice.control_point_count, 3), dtype=np.float32)
        self._offsets = wp.empty(lattice.control_point_count, dtype=wp.vec3, device=dev)
        self._coeffs: Any = None  # power-form coefficients of device-side control points
        self._planes: Any = None  # the same, component-major (48 vec4 planes, see kernels.space.ffd)
        self._commands: dict = {}  # recorded (and on the CPU, thread-split) launches per buffers
        self._out = wp.empty(n, dtype=wp.vec3, device=dev)
        self._normals_in: Any = None  # allocated on the first call with normals, then reused
        self._normals_out: Any = None
        self._coords_host: np.ndarray | None = None  # read back on the first fit
        # the power form's points that the block kernels redo, by points a thread (see _launch_blocks)
        self._outside_blocks: dict[int, Any] = {}
        # The several-points-a-thread kernels on CUDA: None = always (4 points a thread, persistent
        # threads: 0.135 -> 0.100 ms by value, 0.415 -> 0.104 ms from the device at 10M points on an
        # H100); False forces the one-point kernel (benchmarks/probe_ffd_lean.py)
        self._blocks_on_device: bool | None = None
        # their layout: None = "columns" on CUDA (thread j takes the columns j, j + T, ... of the
        # (4, n // 4) views: the points c + k n/4 of column c, coalesced), "rows" (8 consecutive
        # points a thread, the CPU's SIMD blocks) elsewhere; either forces one on any device
        self._block_layout: str | None = None
        self._rest_host = rest

    # ------------------------------------------------------------------ precomputed data
    @property
    def coordinates(self) -> np.ndarray:
        """``(n, 4)`` float32 precomputed ``(s, t, u, w)``: lattice coordinates (the nearest box
        point's for the falloff band) and the region weight (1 evaluated, 0 at rest, between:
        falloff band)."""
        if self._coords_host is None:
            self._coords_host = self._coords.numpy()
            self._coords_host.setflags(write=False)
        return self._coords_host

    @property
    def inside(self) -> np.ndarray:
        """``(n,)`` bool: the points inside the box (or on its boundary)."""
        return self.lattice.contains(self._rest_host)

    # ------------------------------------------------------------------ per frame
    def _offsets_device(self, control_points: Any, host_param: bool = False) -> Any:
        """Upload ``P - P^rest`` (float32) into the preallocated offsets buffer and return it;
        with ``host_param`` (4x4x4 lattice, numpy control points) return them as a ``mat64x3``
        kernel parameter instead."""
        import warp as wp

        from ..kernels.space import ffd as K

        if V.is_warp_array(control_points):
            if control_points.dtype != wp.vec3:
                raise TypeError(
                    f"control_points as a wp.array must have dtype wp.vec3, got {control_points.dtype}"
                )
            if tuple(control_points.shape) != (self.lattice.control_point_count,):
                raise ValueError(
                    f"control_points as a wp.array must have shape ({self.lattice.control_point_count},) "
                    f"(flat, C order), got {tuple(control_points.shape)}"
                )
            if control_points.device != self.device:
                raise ValueError(
                    f"control_points lives on {control_points.device}, but this FFD runs on {self.device}"
                )
            if host_param and self._power_path():  # straight to power-form coefficients
                if self._coeffs is None:
                    self._coeffs = wp.empty(64, dtype=wp.vec3, device=self.device)
                    self._planes = wp.empty(48, dtype=wp.vec4, device=self.device)
                    self._planes_flat = wp.array(
                        ptr=self._planes.ptr, dtype=wp.float32, shape=192, device=self.device
                    )  # (a view: self._planes owns the memory)
                    self._power_basis = wp.array(
                        _power_basis().astype(np.float32), dtype=wp.float32, device=self.device
                    )
                wp.launch(
                    K.ffd_power_coefficients_kernel,
                    dim=64,
                    inputs=[control_points, self._rest_cp, self._power_basis],
                    outputs=[self._coeffs, self._planes_flat],
                    device=self.device,
                )
                if self.device.is_cpu and not self.device.is_capturing:
                    # host memory, written synchronously: by value (the block kernel reads a
                    # mat64x3 parameter about 5x faster than the array)
                    return K.mat64x3.from_buffer_copy(self._coeffs.numpy())
                return self._coeffs
            wp.launch(
                K.ffd_offsets_kernel,
                dim=len(self._offsets),
                inputs=[control_points, self._rest_cp],
                outputs=[self._offsets],
                device=self.device,
            )
            return self._offsets
        if control_points is None:
            cp = self.lattice.control_points
            V.check_finite("lattice.control_points", cp)
        else:
            cp = self.lattice.check_control_points(control_points)
        np.subtract(cp.reshape(-1, 3), self._rest_cp_host, out=self._offsets_host)
        largest = max(-float(self._offsets_host.min()), float(self._offsets_host.max()))
        if largest > _FLOAT32_LARGEST:
            raise ValueError(
                f"control_points are displaced by up to {largest:.3g} from the rest lattice: beyond the "
                f"float32 range of the kernels (at most {_FLOAT32_LARGEST:g})"
            )
        if host_param:
            # 4x4x4 points-only: the offsets (or their power form) travel as a kernel parameter
            if self._power_path():
                return K.mat64x3.from_buffer_copy((_power_basis() @ self._offsets_host).astype(np.float32))
            self._offsets_host32[...] = self._offsets_host
            return K.mat64x3.from_buffer_copy(self._offsets_host32)
        self._offsets_host32[...] = self._offsets_host
        self._offsets.assign(self._offsets_host32)
        return self._offsets

    def deform(
        self, control_points: Any = None, *, normals: Any = None, out: Any = None, out_normals: Any = None
    ) -> Any:
        """Deformed points (and unit normals when ``normals`` is given).

        Args:
            control_points: ``shape + (3,)`` or ``(l*m*n, 3)`` numpy, or a flat ``wp.array`` of
                vec3 on this device (used without a copy); ``None``: the lattice's current ones.
            normals: optional ``(n, 3)`` rest normals (numpy or ``wp.array`` of vec3).
            out: optional ``wp.array`` of vec3, length n, on this device: receives the points
                and is returned instead of numpy (data stays on the device).
            out_normals: the same for the normals.

        Returns:
            points ``(n, 3)`` float64 numpy (or ``out``); with ``normals``, a tuple
            ``(points, normals)``.
        """
        import warp as wp

        from ..core.device import output_array, to_numpy, to_warp

        dev = self.device
        n = self.vertex_count
        param = (
            normals is None
            and self._path == "tricubic"
            and (self._power_path() or not V.is_warp_array(control_points))
        )
        offsets = self._offsets_device(control_points, host_param=param)
        target = self._out if out is None else output_array(out, n, wp.vec3, dev, name="out")
        if normals is None:
            if out_normals is not None:
                raise ValueError("out_normals was given without normals")
            self._launch(offsets, target)
            return target if out is not None else to_numpy(target)

        if V.is_warp_array(normals):
            nin = to_warp(normals, wp.vec3, dev, name="normals", shape=(n, 3))
        else:
            nrm = V.points_array("normals", normals, n)
            if self._normals_in is None:
                self._normals_in = wp.empty(n, dtype=wp.vec3, device=dev)
                self._normals_host32 = np.empty((n, 3), dtype=np.float32)
            self._normals_host32[...] = nrm
            self._normals_in.assign(self._normals_host32)
            nin = self._normals_in
        if out_normals is None:
            if self._normals_out is None:
                self._normals_out = wp.empty(n, dtype=wp.vec3, device=dev)
            ntarget = self._normals_out
        else:
            ntarget = output_array(out_normals, n, wp.vec3, dev, name="out_normals")
        if out is not None and target.ptr in (nin.ptr, ntarget.ptr):
            # the kernel writes point i before it reads normal i: the normals would be lost or wrong
            raise ValueError("out must be a different wp.array from normals and out_normals")
        self._launch(offsets, target, nin, ntarget)
        pts = target if out is not None else to_numpy(target)
        nrm_out = ntarget if out_normals is not None else to_numpy(ntarget)
        return pts, nrm_out

    def _launch(self, offsets: Any, points: Any, normals_in: Any = None, normals: Any = None) -> None:
        """One launch of the deform kernel for these (validated, on-device) buffers."""

        from ..kernels.space import ffd as K

        param = isinstance(offsets, K.mat64x3)
        if normals_in is None and self._power_path():
            kernel = K.FFD_POWER_PARAM if param else K.FFD_POWER_ARRAY
            args = [self._coords, self._rest, offsets, self._center32, self._origin32]
            args += [self._axes32, self._axes_inv32, self._all_inside, float(self.falloff)]
            outputs = [points]
            forced = self._blocks_on_device
            blocks = forced is not False or self.device.is_cpu
            # (on CUDA the first block launch uploads the outside points' indices: not in a capture)
            first_in_capture = (
                self.device.is_cuda
                and self.device.is_capturing
                and self._block_lanes(param)[1] not in self._outside_blocks
            )
            if blocks and points.is_contiguous and not first_in_capture:
                self._launch_blocks(kernel, args, points, param, offsets)
                return
        elif normals_in is None:
            # one generic kernel, instantiated per basis; a 4x4x4 lattice's offsets come as a
            # by-value mat64x3 from numpy control points (see _offsets_device)
            kernel = K.FFD_DEFORM["tricubic-param" if param else self._path]
            args = [self._coords, self._rest, offsets, self._bases[self._path]]
            args += [self._origin32, self._axes32, float(self.falloff)]
            outputs = [points]
        else:
            # a tricubic lattice has at most 4 functions per axis: the "small" kernel
            family = "general" if self._path == "general" else "small"
            kernel = K.FFD_DEFORM_NORMALS[family]
            args = [self._coords, self._rest, normals_in, offsets, self._bases[family]]
            args += [self._origin32, self._axes32, self._axes_inv32, float(self.falloff)]
            outputs = [points, normals]
        key = (
            kernel,
            id(points),
            id(normals_in),
            id(normals),
            None if param else id(offsets),
        )
        entry = self._commands.get(key)
        # every kernel's arguments start with the per-point arrays coords, rest (, normals_in),
        # then the offsets: the one by-value argument replaced per frame (set_param below)
        per_point = 3 if normals_in is not None else 2
        if entry is None:
            from ..core.launch import RecordedLaunch

            split = [True] * per_point + [False] * (len(args) - per_point) + [True] * len(outputs)
            cmd = RecordedLaunch(kernel, self.vertex_count, args, outputs, self.device, split)
            if len(self._commands) >= 8:  # a caller passing fresh arrays every frame: keep a few
                self._commands.pop(next(iter(self._commands)))
            self._commands[key] = (cmd, (points, normals_in, normals, offsets))  # the ids stay valid
        else:
            cmd = entry[0]
            if param:  # by value: this frame's offsets
                cmd.set_param(per_point, offsets)
        cmd.launch()

    def _launch_blocks(self, kernel: Any, args: list, points: Any, param: bool, offsets: Any) -> None:
        """The power-form launch in blocks of ``L`` points a thread (:meth:`_block_lanes`): the first
        ``L * (n // L)`` points by the block kernel (every point taken as inside; on the CPU mat8x3
        views of the per-point arrays), then those of them outside the box by their precomputed
        coordinates, the last ``n % L`` by ``kernel``."""
        import warp as wp

        from ..kernels.space import ffd as K

        key = ("blocks", kernel, id(points), None if param else id(offsets))
        entry = self._commands.get(key)
        if entry is None:
            from ..core.launch import RecordedLaunch

            layout, L = self._block_lanes(param)
            n, dev = self.vertex_count, self.device
            nb = n // L
            cmds = []  # (recorded launch, index of the offsets argument)
            if nb and layout == "columns":
                rest_c, points_c = (
                    wp.array(ptr=a.ptr, dtype=wp.vec3, shape=(L, nb), device=dev)
                    for a in (self._rest, points)
                )
                block = (
                    K.ffd_tricubic_power_columns_kernel
                    if param
                    else K.ffd_tricubic_power_columns_shared_kernel
                )
                bd = COLUMN_BLOCK
                # persistent threads, a multiple of the block (the shared tile's load needs every
                # thread of a block)
                per_device = dev.sm_count * COLUMN_THREADS_PER_SM[param] if dev.is_cuda else nb + bd
                threads = min(per_device, -(-nb // bd) * bd)
                coeffs = offsets if param else self._planes  # by value: (64, 3); else component-major
                block_args = [rest_c, coeffs, self._center32, self._axes_inv32, nb, threads]
                cmd = RecordedLaunch(block, threads, block_args, [points_c], dev, [False] * 7, block_dim=bd)
                cmds.append((cmd, 1))
            elif nb:
                rest_b, points_b = (
                    wp.array(ptr=a.ptr, dtype=K.mat8x3, shape=nb, device=dev) for a in (self._rest, points)
                )
                block = K.FFD_POWER_BLOCK_PARAM if param else K.FFD_POWER_BLOCK_ARRAY
                block_args = [rest_b, offsets, self._center32, self._axes_inv32]
                split = [True, False, False, False, True]
                cmds.append((RecordedLaunch(block, nb, block_args, [points_b], dev, split, grain=L), 1))
            if nb:  # either layout took every point as inside: redo those outside the box
                outside = self._outside_blocks.get(L)
                if outside is None:
                    w = self.coordinates[: nb * L, 3]
                    keep = (w != 1.0) | ~self.lattice.contains(self._rest_host[: nb * L])
                    idx = np.flatnonzero(keep).astype(np.int32)
                    outside = self._outside_blocks[L] = wp.array(idx, dtype=wp.int32, device=dev)
                if len(outside):
                    fix = K.FFD_POWER_OUTSIDE_PARAM if param else K.FFD_POWER_OUTSIDE_ARRAY
                    fix_args = [outside, self._coords, self._rest, offsets]
                    fix_args += [self._origin32, self._axes32, float(self.falloff)]
                    split = [True] + [False] * 7
                    cmds.append((RecordedLaunch(fix, len(outside), fix_args, [points], dev, split), 3))
            if n > nb * L:
                lo = nb * L
                tail = [self._coords[lo:], self._rest[lo:], *args[2:]]
                split = [True, True] + [False] * (len(args) - 2) + [True]
                cmds.append((RecordedLaunch(kernel, n - lo, tail, [points[lo:]], dev, split), 2))
            if len(self._commands) >= 8:
                self._commands.pop(next(iter(self._commands)))
            self._commands[key] = (cmds, (points, offsets))  # the views' memory and the ids stay valid
        else:
            cmds = entry[0]
            if param:
                for cmd, index in cmds:
                    cmd.set_param(index, offsets)
        for cmd, _ in cmds:
            cmd.launch()

    def _block_lanes(self, param: bool) -> tuple[str, int]:
        """The block launch's layout and points a thread: ``("columns", 4)`` on CUDA (by value and
        from the device), ``("rows", 8)`` on the CPU; ``_block_layout`` forces one on any device
        (the tests run both on the CPU). ``param`` (coefficients by value or not) does not change
        the layout now; it is kept for the callers that key on it."""
        layout = self._block_layout
        if layout is None:
            layout = "columns" if self.device.is_cuda else "rows"
        return layout, 4 if layout == "columns" else 8

    def _power_path(self) -> bool:
        """Whether points-only frames take the power-form kernel (4x4x4 lattice; on the CPU in
        blocks of 8 points)."""
        return self._path == "tricubic" and getattr(self, "_power", False)

    # ------------------------------------------------------------------ direct manipulation
    def _affine_rows(self, indices: np.ndarray) -> tuple[Any, np.ndarray]:
        """Deformed positions of the points ``indices`` as ``x'_a = b_a + (A @ P)_a`` (float64):
        returns A (sparse ``(k, l*m*n)``) and the offsets b ``(k, 3)``.

        Inside (w = 1): A_a = W(c_a), b_a = 0. At rest (w = 0): A_a = 0, b_a = x_a. Falloff band:
        x'_a = x_a + w(d_a) (W(c_a) P - x_c), so A_a = w W(c_a), b_a = x_a - w x_c.
        """
        import scipy.sparse as sp

        coords = self.coordinates[indices].astype(np.float64)
        c, region = coords[:, :3], coords[:, 3]
        x = self._rest_host[indices]
        W = self.lattice.basis_matrix(c)
        scale = np.where(region == 1.0, 1.0, 0.0)
        offset = np.where((region == 0.0)[:, None], x, 0.0)
        band = (region > 0.0) & (region < 1.0)
        if band.any():
            xc = self.lattice.world(c[band])
            d = np.linalg.norm(x[band] - xc, axis=1)
            r = np.clip(d / self.falloff, 0.0, 1.0)
            w = (1.0 - r) ** 2 * (1.0 + 2.0 * r)
            scale[band] = w
            offset[band] = x[band] - w[:, None] * xc
        return sp.diags(scale) @ W, offset

    def fit(
        self,
        indices: Any,
        targets: Any,
        *,
        free: Any = None,
        regularization: float = 0.0,
        control_points: Any = None,
    ) -> np.ndarray:
        """Direct manipulation: control points that move the points ``indices`` to ``targets``.

        The deformed points are affine in the control points, ``x'(P) = b + A P`` (A: the basis
        weights of each point's lattice coordinates). From the current control points P0 this
        solves for the change ``dP`` of the ``free`` control points

            minimize  |A_f dP - r|^2 + regularization * |dP|^2,   r = targets - x'(P0),

        taking the minimal-norm solution (Hsu, Hughes & Kaufman 1992: the pseudo-inverse
        ``dP = A_f^+ r``): exact when the targets are reachable, least squares otherwise (a point
        that no free control point influences, e.g. one kept at rest outside the box, only adds
        to the residual). Solved
        per coordinate with ``scipy.linalg.lstsq`` in float64 (with regularization, on the
        stacked system ``[A_f; sqrt(lambda) I] dP = [r; 0]``). Singular values below ``1e-6``
        times the largest count as zero (truncated pseudo-inverse): a direction that moves the
        points a million times less than the control points is dropped, since resolving it
        would only amplify the float32 round-off of the targets' residual into huge, cancelling
        control-point changes (many dragged points, high degrees, points clustered far from
        some control points).

        Args:
            indices: ``(k,)`` int indices of the dragged points, in ``[0, n)``.
            targets: ``(k, 3)`` where they should go, world units.
            free: control points allowed to move: bool mask of ``shape``, ``(q,)`` flat indices
                (C order) or ``(q, 3)`` ``(i, j, k)`` triples; ``None``: all.
            regularization: lambda >= 0, damps the change (``0``: exact minimal-norm solution).
            control_points: starting control points P0 (default: the lattice's current ones).

        Returns:
            ``shape + (3,)`` float64 new control points (the lattice is not modified; assign
            ``lattice.control_points = result`` to keep them).

        References:
            W. M. Hsu, J. F. Hughes and H. Kaufman, "Direct manipulation of free-form
            deformations", SIGGRAPH 1992.
        """
        import scipy.linalg

        lat = self.lattice
        idx = V.index_array(
            "indices",
            indices,
            (None,),
            upper=self.vertex_count,
            upper_name=f"the FFD has {self.vertex_count} points",
        )
        tgt = V.points_array("targets", targets, len(idx))
        lam = V.nonnegative_float("regularization", regularization)
        P0 = (
            lat.control_points if control_points is None else lat.check_control_points(control_points)
        ).reshape(-1, 3)
        V.check_finite("control_points", P0)
        cols = self._free_columns(free)

        A, b = self._affine_rows(idx)
        residual = tgt - (b + A @ P0)
        A = A.tocsc()[:, cols]
        used = np.flatnonzero(np.diff(A.indptr) > 0)  # control points that move some selected point
        new = P0.copy()
        if len(used) == 0:
            return new.reshape(lat.shape + (3,))
        Ad = A[:, used].toarray()
        rhs = residual
        if lam > 0.0:
            Ad = np.vstack([Ad, math.sqrt(lam) * np.eye(len(used))])
            rhs = np.vstack([residual, np.zeros((len(used), 3))])
        delta, *_ = scipy.linalg.lstsq(Ad, rhs, cond=_FIT_RCOND, lapack_driver="gelsd")
        new[cols[used]] += delta
        return new.reshape(lat.shape + (3,))

    def _free_columns(self, free: Any) -> np.ndarray:
        lat = self.lattice
        count = lat.control_point_count
        if free is None:
            return np.arange(count)
        arr = free.numpy() if V.is_warp_array(free) else np.asarray(free)
        if arr.dtype == np.bool_:
            if arr.shape not in (lat.shape, (count,)):
                raise ValueError(
                    f"free as a bool mask must have shape {lat.shape} (or ({count},)), got {arr.shape}"
                )
            cols = np.flatnonzero(arr.ravel())
        elif arr.ndim == 2:
            trip = V.index_array("free", arr, (None, 3))
            for a in range(3):
                if trip.size and trip[:, a].max() >= lat.shape[a]:
                    raise ValueError(
                        f"free contains index {int(trip[:, a].max())} on axis {a}, but the lattice has {lat.shape[a]} points there"
                    )
            cols = (
                np.ravel_multi_index(tuple(trip.T), lat.shape) if trip.size else np.zeros(0, dtype=np.int64)
            )
        else:
            cols = V.index_array(
                "free",
                arr,
                (None,),
                upper=count,
                upper_name=f"the lattice has {count} control points",
                allow_empty=True,
            )
        cols = np.unique(cols)
        if len(cols) == 0:
            raise ValueError("free selects no control points")
        return cols.astype(np.int64)


def ffd(
    points: Any,
    lattice: Lattice,
    control_points: Any = None,
    *,
    normals: Any = None,
    outside: str = "keep",
    falloff: float = 0.0,
    device: Any = None,
) -> Any:
    """One-off :class:`FFD`: ``points`` deformed by ``lattice`` (its current control points, or
    ``control_points``), ``X' = sum_ijk B_i(s) B_j(t) B_k(u) P_ijk`` at each point's lattice
    coordinates. For repeated frames build an :class:`FFD` once instead (this precomputes the
    coordinates on every call).

    Args:
        points: ``(n, 3)`` rest points (numpy or ``wp.array``).
        lattice: the :class:`Lattice`.
        control_points: ``shape + (3,)`` or ``(l*m*n, 3)``; ``None``: ``lattice.control_points``.
        normals: optional ``(n, 3)`` rest normals, deformed by the inverse transpose Jacobian.
        outside, falloff, device: as for :class:`FFD`.

    Returns:
        ``(n, 3)`` float64 numpy points, or ``(points, normals)`` when ``normals`` is given.

    References:
        T. W. Sederberg and S. R. Parry, "Free-form deformation of solid geometric models",
        SIGGRAPH 1986.
    """
    return FFD(lattice, points, outside=outside, falloff=falloff, device=device).deform(
        control_points, normals=normals
    )
