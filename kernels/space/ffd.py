"""Free-form deformation kernels (Sederberg & Parry 1986): lattice evaluation per point.

Layout shared by every kernel:

- ``coords[i] = (s, t, u, w)``: the point's lattice coordinates and its region weight, computed
  once by :func:`ffd_local_coordinates_kernel`. ``w == 1``: evaluate the lattice at ``(s, t, u)``
  (inside the box, or everywhere with ``outside="extrapolate"``); ``w == 0``: the point keeps its
  rest position; ``0 < w < 1``: falloff band outside the box, ``(s, t, u)`` is then the nearest
  point of the box (in world distance) and the displacement there is faded out.
- ``offsets``: control-point displacements ``P_ijk - P_ijk^rest``, flat, index
  ``(i * ny + j) * nz + k`` (C order of a ``(nx, ny, nz, 3)`` array).
- ``axes``: the matrix ``M = [S T U]`` whose *columns* are the lattice edge vectors, so the rest
  position of lattice coordinates ``c`` is ``origin + M c``.

The kernels evaluate the deformation as rest position plus displacement,

    X(c) = origin + M c + sum_ijk B_i(s) B_j(t) B_k(u) (P_ijk - P_ijk^rest),

which equals ``sum B B B P`` exactly because the basis reproduces linear functions (the rest
lattice maps every point to itself), but keeps float32 round-off proportional to the
displacement instead of to the coordinates' magnitude (a mesh far from the origin, or a
polynomial extrapolated far outside the box, would otherwise lose digits).

Basis per axis with ``n`` control points: Bernstein of degree ``n - 1``; with ``bspline != 0`` and
``n > 4``, uniform cubic B-splines on the clamped knot vector ``U_j = clamp((j - 3) / (n - 3), 0, 1)``,
``j = 0 .. n + 3`` (with ``n <= 4`` the clamped B-spline is the Bernstein basis). Outside ``[0, 1]``
both evaluate the polynomial of the end span (extrapolation).

The deform kernels (points; points and normals) are written once; the basis enters through a
``@wp.struct`` describing it (:class:`LocalBasis`, :class:`BernsteinBasis`,
:class:`TricubicBasis`) and the ``evaluate`` / ``evaluate_jacobian`` overloads for each, as the
skinning kernels take their influence layouts. :data:`FFD_DEFORM` and
:data:`FFD_DEFORM_NORMALS` hold the concrete instances. The 4x4x4 power-form kernel (the fast
path for points-only frames) reads the rest points instead of the coordinates and stays
separate; on the CPU it runs 8 points per thread in SIMD lanes (:func:`ffd_tricubic_power_block_kernel`).
"""

from typing import Any

import warp as wp

# Bernstein axes with more than 4 control points are evaluated with local vectors of this length.
MAX_BERNSTEIN_POINTS = 32
vec_basis = wp.types.vector(length=MAX_BERNSTEIN_POINTS, dtype=wp.float32)

# modes of ffd_local_coordinates_kernel
OUTSIDE_KEEP = wp.constant(0)
OUTSIDE_EXTRAPOLATE = wp.constant(1)
OUTSIDE_FALLOFF = wp.constant(2)

# the 64 control-point offsets of a 4x4x4 lattice as one kernel parameter (see FFD_DEFORM["tricubic-param"])
mat64x3 = wp.types.matrix(shape=(64, 3), dtype=wp.float32)
# (the CUDA shared-tile column kernel reads the same 192 power-form coefficients component-major,
# as 48 vec4 "planes": row ``e * 16 + q`` holds the x, y or z (e = 0, 1, 2) of coefficients
# 4q .. 4q + 3, one Horner chain; ffd_power_coefficients_kernel writes them)

# largest float32 below 1: a falloff-band weight never reads as "inside"
BAND_WEIGHT_MAX = wp.constant(0.99999994)


# --------------------------------------------------------------------------- basis functions
@wp.func
def bernstein4(x: float, n: int):
    """Bernstein basis of degree ``n - 1 <= 3`` at ``x`` and its derivative, zero-padded to 4."""
    y = 1.0 - x
    if n == 2:
        return wp.vec4(y, x, 0.0, 0.0), wp.vec4(-1.0, 1.0, 0.0, 0.0)
    if n == 3:
        return wp.vec4(y * y, 2.0 * x * y, x * x, 0.0), wp.vec4(-2.0 * y, 2.0 * (y - x), 2.0 * x, 0.0)
    return (
        wp.vec4(y * y * y, 3.0 * x * y * y, 3.0 * x * x * y, x * x * x),
        wp.vec4(-3.0 * y * y, 3.0 * y * (y - 2.0 * x), 3.0 * x * (2.0 * y - x), 3.0 * x * x),
    )


@wp.func
def clamped_knot(j: int, spans: int) -> float:
    """Knot ``U_j`` of the clamped uniform cubic knot vector with ``spans`` spans on [0, 1]."""
    return wp.clamp(float(j - 3) / float(spans), 0.0, 1.0)


@wp.func
def bspline_cubic4(x: float, n: int):
    """The 4 non-zero clamped cubic B-splines at ``x`` (``n > 4`` control points), their
    derivatives, and the index of the first one.

    Triangular Cox-de Boor scheme (Piegl & Tiller, The NURBS Book, A2.2) on the span
    ``U_k <= x < U_{k+1}`` (clamped to the first/last span outside [0, 1], which extends
    the end polynomials); derivatives from the degree-2 values:
    ``N'_{a,3} = 3 N_{a,2} / (U_{a+3} - U_a) - 3 N_{a+1,2} / (U_{a+4} - U_{a+1})``.
    """
    spans = n - 3
    span = wp.clamp(int(wp.floor(x * float(spans))), 0, spans - 1)
    k = span + 3
    N = wp.vec4(1.0, 0.0, 0.0, 0.0)
    Nm = wp.vec4(0.0, 0.0, 0.0, 0.0)
    left = wp.vec4(0.0, 0.0, 0.0, 0.0)
    right = wp.vec4(0.0, 0.0, 0.0, 0.0)
    for j in range(1, 4):
        left[j] = x - clamped_knot(k + 1 - j, spans)
        right[j] = clamped_knot(k + j, spans) - x
        saved = 0.0
        for r in range(j):
            temp = N[r] / (right[r + 1] + left[j - r])
            N[r] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        N[j] = saved
        if j == 2:
            Nm = wp.vec4(N[0], N[1], N[2], 0.0)
    dN = wp.vec4(0.0, 0.0, 0.0, 0.0)
    for r in range(4):
        d = 0.0
        if r > 0:
            d += Nm[r - 1] / (clamped_knot(k + r, spans) - clamped_knot(k + r - 3, spans))
        if r < 3:
            d -= Nm[r] / (clamped_knot(k + r + 1, spans) - clamped_knot(k + r - 2, spans))
        dN[r] = 3.0 * d
    return span, N, dN


@wp.func
def axis_basis4(x: float, n: int, bspline: int):
    """Basis of one axis with at most 4 non-zero functions: (first index, values, derivatives)."""
    if bspline != 0 and n > 4:
        return bspline_cubic4(x, n)
    b, db = bernstein4(x, n)
    return 0, b, db


@wp.func
def bernstein_n(x: float, n: int):
    """Bernstein basis of degree ``d = n - 1`` (``n <= MAX_BERNSTEIN_POINTS``) and its derivative.

    Raised degree by degree, ``B_r^j = (1 - x) B_r^{j-1} + x B_{r-1}^{j-1}``; the derivative
    from degree ``d - 1``: ``B_r^d' = d (B_{r-1}^{d-1} - B_r^{d-1})``.
    """
    d = n - 1
    b = vec_basis()
    db = vec_basis()
    b[0] = 1.0
    y = 1.0 - x
    for j in range(1, d + 1):
        if j == d:
            for r in range(d + 1):
                v = 0.0
                if r > 0:
                    v = b[r - 1]
                if r < d:
                    v -= b[r]
                db[r] = float(d) * v
        r = j
        while r > 0:
            b[r] = y * b[r] + x * b[r - 1]
            r -= 1
        b[0] = y * b[0]
    return b, db


# --------------------------------------------------------------------------- lattice bases
# The deform kernels are written once against `evaluate` / `evaluate_jacobian`, overloaded by
# the type of the lattice's basis description below; `wp.overload` instantiates each kernel once
# per basis type (see FFD_DEFORM and FFD_DEFORM_NORMALS at the end of this module).


@wp.struct
class LocalBasis:
    """At most 4 non-zero functions per axis: Bernstein of degree <= 3, or (``bspline != 0``)
    clamped cubic B-splines on the axes with more than 4 control points."""

    nx: int
    ny: int
    nz: int
    bspline: int


@wp.struct
class BernsteinBasis:
    """Bernstein basis of any degree per axis (at most ``MAX_BERNSTEIN_POINTS`` points per axis)."""

    nx: int
    ny: int
    nz: int


@wp.struct
class TricubicBasis:
    """The default 4x4x4 lattice (tricubic Bernstein; a 4x4x4 clamped B-spline is the same basis),
    evaluated fully unrolled: every control-point offset at a compile-time index."""

    pass


# --------------------------------------------------------------------------- lattice evaluation
# `evaluate` and `evaluate_jacobian` stay separate bodies: taking the value from the Jacobian
# version left its unused derivative sums in the points-only kernels (slower on the CPU).
@wp.func
def evaluate(c: wp.vec3, values: wp.array(dtype=wp.vec3), basis: LocalBasis) -> wp.vec3:
    """sum_ijk B_i(s) B_j(t) B_k(u) V_ijk of the flat values V, at most 4 functions per axis (unrolled)."""
    nx = basis.nx
    ny = basis.ny
    nz = basis.nz
    fs, bs, dbs = axis_basis4(c[0], nx, basis.bspline)
    ft, bt, dbt = axis_basis4(c[1], ny, basis.bspline)
    fu, bu, dbu = axis_basis4(c[2], nz, basis.bspline)
    X = wp.vec3(0.0, 0.0, 0.0)
    for a in range(4):
        i = wp.min(fs + a, nx - 1)  # padded entries have zero weight
        Y = wp.vec3(0.0, 0.0, 0.0)
        for b in range(4):
            j = wp.min(ft + b, ny - 1)
            base = (i * ny + j) * nz
            Z = wp.vec3(0.0, 0.0, 0.0)
            for e in range(4):
                Z += bu[e] * values[base + wp.min(fu + e, nz - 1)]
            Y += bt[b] * Z
        X += bs[a] * Y
    return X


@wp.func
def evaluate(c: wp.vec3, values: wp.array(dtype=wp.vec3), basis: BernsteinBasis) -> wp.vec3:
    """Bernstein sum B B B V for any degrees (up to MAX_BERNSTEIN_POINTS points per axis)."""
    nx = basis.nx
    ny = basis.ny
    nz = basis.nz
    bs, dbs = bernstein_n(c[0], nx)
    bt, dbt = bernstein_n(c[1], ny)
    bu, dbu = bernstein_n(c[2], nz)
    X = wp.vec3(0.0, 0.0, 0.0)
    for i in range(nx):
        Y = wp.vec3(0.0, 0.0, 0.0)
        for j in range(ny):
            base = (i * ny + j) * nz
            Z = wp.vec3(0.0, 0.0, 0.0)
            for k in range(nz):
                Z += bu[k] * values[base + k]
            Y += bt[j] * Z
        X += bs[i] * Y
    return X


@wp.func
def bernstein_cubic(x: float) -> wp.vec4:
    """The 4 cubic Bernstein polynomials (1-x)^3, 3x(1-x)^2, 3x^2(1-x), x^3."""
    y = 1.0 - x
    return wp.vec4(y * y * y, 3.0 * x * y * y, 3.0 * x * x * y, x * x * x)


@wp.func
def evaluate(c: wp.vec3, values: Any, basis: TricubicBasis) -> wp.vec3:
    """Tricubic Bernstein sum of 64 values, fully unrolled: a point costs 64 + 16 + 4 vec3
    multiply-adds and reads only its 16-byte (s, t, u, w).

    ``values`` is either a device array of 64 vec3 (capturable in a CUDA graph) or a ``mat64x3``
    passed by value. On CUDA kernel parameters live in the constant bank, and with every index a
    compile-time constant the multiply-adds read them as constant operands: no load instruction
    per control point (192 scalar loads per point with a global array), leaving the point's
    16-byte read and 12-byte write as the only memory traffic. A graph capture would freeze a
    by-value parameter, so captured frames use the array form."""
    bs = bernstein_cubic(c[0])
    bt = bernstein_cubic(c[1])
    bu = bernstein_cubic(c[2])
    X = wp.vec3(0.0, 0.0, 0.0)
    for a in range(4):
        Y = wp.vec3(0.0, 0.0, 0.0)
        for b in range(4):
            base = a * 16 + b * 4
            Z = (
                bu[0] * values[base]
                + bu[1] * values[base + 1]
                + bu[2] * values[base + 2]
                + bu[3] * values[base + 3]
            )
            Y += bt[b] * Z
        X += bs[a] * Y
    return X


@wp.func
def evaluate_jacobian(c: wp.vec3, values: wp.array(dtype=wp.vec3), basis: LocalBasis):
    """Y(s, t, u) = sum B B B V and D = [dY/ds dY/dt dY/du] (columns), at most 4 functions per axis."""
    nx = basis.nx
    ny = basis.ny
    nz = basis.nz
    fs, bs, dbs = axis_basis4(c[0], nx, basis.bspline)
    ft, bt, dbt = axis_basis4(c[1], ny, basis.bspline)
    fu, bu, dbu = axis_basis4(c[2], nz, basis.bspline)
    X = wp.vec3(0.0, 0.0, 0.0)
    Xs = wp.vec3(0.0, 0.0, 0.0)
    Xt = wp.vec3(0.0, 0.0, 0.0)
    Xu = wp.vec3(0.0, 0.0, 0.0)
    for a in range(4):
        i = wp.min(fs + a, nx - 1)
        Y = wp.vec3(0.0, 0.0, 0.0)
        Yt = wp.vec3(0.0, 0.0, 0.0)
        Yu = wp.vec3(0.0, 0.0, 0.0)
        for b in range(4):
            j = wp.min(ft + b, ny - 1)
            base = (i * ny + j) * nz
            Z = wp.vec3(0.0, 0.0, 0.0)
            Zu = wp.vec3(0.0, 0.0, 0.0)
            for e in range(4):
                p = values[base + wp.min(fu + e, nz - 1)]
                Z += bu[e] * p
                Zu += dbu[e] * p
            Y += bt[b] * Z
            Yt += dbt[b] * Z
            Yu += bt[b] * Zu
        X += bs[a] * Y
        Xs += dbs[a] * Y
        Xt += bs[a] * Yt
        Xu += bs[a] * Yu
    return X, wp.matrix_from_cols(Xs, Xt, Xu)


@wp.func
def evaluate_jacobian(c: wp.vec3, values: wp.array(dtype=wp.vec3), basis: BernsteinBasis):
    """Bernstein Y = sum B B B V and D = [dY/ds dY/dt dY/du] for any degrees."""
    nx = basis.nx
    ny = basis.ny
    nz = basis.nz
    bs, dbs = bernstein_n(c[0], nx)
    bt, dbt = bernstein_n(c[1], ny)
    bu, dbu = bernstein_n(c[2], nz)
    X = wp.vec3(0.0, 0.0, 0.0)
    Xs = wp.vec3(0.0, 0.0, 0.0)
    Xt = wp.vec3(0.0, 0.0, 0.0)
    Xu = wp.vec3(0.0, 0.0, 0.0)
    for i in range(nx):
        Y = wp.vec3(0.0, 0.0, 0.0)
        Yt = wp.vec3(0.0, 0.0, 0.0)
        Yu = wp.vec3(0.0, 0.0, 0.0)
        for j in range(ny):
            base = (i * ny + j) * nz
            Z = wp.vec3(0.0, 0.0, 0.0)
            Zu = wp.vec3(0.0, 0.0, 0.0)
            for k in range(nz):
                p = values[base + k]
                Z += bu[k] * p
                Zu += dbu[k] * p
            Y += bt[j] * Z
            Yt += dbt[j] * Z
            Yu += bt[j] * Zu
        X += bs[i] * Y
        Xs += dbs[i] * Y
        Xt += bs[i] * Yt
        Xu += bs[i] * Yu
    return X, wp.matrix_from_cols(Xs, Xt, Xu)


# --------------------------------------------------------------------------- falloff and normals
@wp.func
def falloff_weight(d: float, falloff: float) -> float:
    """w(d) = 1 - smoothstep(d / falloff) = (1 - r)^2 (1 + 2 r), r = d / falloff in [0, 1]."""
    r = wp.clamp(d / falloff, 0.0, 1.0)
    return (1.0 - r) * (1.0 - r) * (1.0 + 2.0 * r)


@wp.func
def falloff_weight_derivative(d: float, falloff: float) -> float:
    """dw/dd = -6 r (1 - r) / falloff (zero at both ends of the band)."""
    r = wp.clamp(d / falloff, 0.0, 1.0)
    return -6.0 * r * (1.0 - r) / falloff


@wp.func
def band_point(x: wp.vec3, xc: wp.vec3, disp: wp.vec3, falloff: float) -> wp.vec3:
    """x' = x + w(|x - x_c|) disp, with x_c the nearest point of the box and disp its displacement."""
    return x + falloff_weight(wp.length(x - xc), falloff) * disp


@wp.func
def tangent_projector(c: wp.vec3, axes: wp.mat33) -> wp.mat33:
    """Orthogonal projector onto the directions of the box feature (face, edge, corner) that
    holds ``c``: the columns of M whose coordinate is strictly inside (0, 1). It is the
    Jacobian of the nearest-point map in that feature's region."""
    free = 0
    a = wp.vec3(0.0, 0.0, 0.0)
    b = wp.vec3(0.0, 0.0, 0.0)
    cols = wp.transpose(axes)  # rows of cols are S, T, U
    for k in range(3):
        if c[k] > 0.0 and c[k] < 1.0:
            if free == 0:
                a = cols[k]
            else:
                b = cols[k]
            free += 1
    if free == 3:
        return wp.identity(n=3, dtype=float)
    if free == 2:
        nrm = wp.normalize(wp.cross(a, b))
        return wp.identity(n=3, dtype=float) - wp.outer(nrm, nrm)
    if free == 1:
        e = wp.normalize(a)
        return wp.outer(e, e)
    return wp.mat33(0.0)


@wp.func
def inverse_transpose_apply(J: wp.mat33, n: wp.vec3) -> wp.vec3:
    """normalize(J^-T n), through the cofactor matrix: J^-T = cof(J) / det(J), and
    cof(J) n = n_0 (j1 x j2) + n_1 (j2 x j0) + n_2 (j0 x j1) for the columns j0, j1, j2 of J."""
    cols = wp.transpose(J)
    j0 = cols[0]
    j1 = cols[1]
    j2 = cols[2]
    c12 = wp.cross(j1, j2)
    m = n[0] * c12 + n[1] * wp.cross(j2, j0) + n[2] * wp.cross(j0, j1)
    if wp.dot(j0, c12) < 0.0:
        m = -m
    length = wp.length(m)
    if length > 0.0:
        return m / length
    return m


@wp.func
def band_normal(
    n: wp.vec3,
    x: wp.vec3,
    xc: wp.vec3,
    c: wp.vec3,
    disp: wp.vec3,
    ddisp: wp.mat33,
    axes: wp.mat33,
    axes_inv: wp.mat33,
    falloff: float,
) -> wp.vec3:
    """Normal of a falloff-band point through the inverse transpose of the world Jacobian J.

    With the displacement field Y(c) = sum B B B (P - P^rest) and dY = [dY/ds dY/dt dY/du]:
    x' = x + w(d) Y(c(x)) with d = |x - x_c|. In the region of a box feature the nearest point
    moves with dx_c/dx = P (:func:`tangent_projector`) and dd/dx = (x - x_c)^T / d, so
    J = I + w'(d) Y (x - x_c)^T / d + w(d) dY M^-1 P.
    (Inside the box X = X0 + M c + Y(c), J = (M + dY) M^-1, and J^-T n = (M + dY)^-T (M^T n).)
    """
    r = x - xc
    d = wp.length(r)
    J = wp.identity(n=3, dtype=float) + falloff_weight(d, falloff) * (ddisp * axes_inv) * tangent_projector(
        c, axes
    )
    if d > 0.0:
        J += wp.outer(disp, r) * (falloff_weight_derivative(d, falloff) / d)
    return inverse_transpose_apply(J, n)


@wp.func
def unit_or_zero(n: wp.vec3) -> wp.vec3:
    length = wp.length(n)
    if length > 0.0:
        return n / length
    return n


# --------------------------------------------------------------------------- kernels
@wp.func
def closest_box_point(q: wp.vec3d, G: wp.mat33d) -> wp.vec3d:
    """argmin over c in [0, 1]^3 of (c - q)^T G (c - q), G = M^T M: the lattice coordinates of the
    point of the box nearest (in world distance) to the point with coordinates q.

    Exact enumeration of the 26 boundary features: each coordinate fixed at 0, fixed at 1 or free;
    the free ones minimize the quadratic on the feature's affine hull
    (G_ff delta_f = -G_fx delta_x, delta = c - q), and a candidate counts when its free coordinates
    lie in [0, 1]. The optimum lies in the relative interior of one feature, where it is also the
    minimum over that feature's hull, so the best feasible candidate is the optimum.
    """
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    best = wp.vec3d(wp.clamp(q[0], zero, one), wp.clamp(q[1], zero, one), wp.clamp(q[2], zero, one))
    e = best - q
    best_f = wp.dot(e, G * e)
    for code in range(26):  # code 26 (all free) is the interior, not a boundary feature
        state = wp.vec3i(code % 3, (code // 3) % 3, code // 9)  # 0: at 0, 1: at 1, 2: free
        delta = wp.vec3d(zero, zero, zero)
        nfree = 0
        fa = -1
        fb = -1
        for k in range(3):
            if state[k] == 2:
                if nfree == 0:
                    fa = k
                else:
                    fb = k
                nfree += 1
            else:
                delta[k] = wp.float64(state[k]) - q[k]
        if nfree == 1:
            rhs = zero
            for k in range(3):
                if k != fa:
                    rhs -= G[fa, k] * delta[k]
            delta[fa] = rhs / G[fa, fa]
        elif nfree == 2:
            fx = 3 - fa - fb
            ra = -G[fa, fx] * delta[fx]
            rb = -G[fb, fx] * delta[fx]
            det = G[fa, fa] * G[fb, fb] - G[fa, fb] * G[fa, fb]
            delta[fa] = (G[fb, fb] * ra - G[fa, fb] * rb) / det
            delta[fb] = (G[fa, fa] * rb - G[fa, fb] * ra) / det
        c = q + delta
        ok = True
        for k in range(3):
            if state[k] == 2 and (c[k] < zero or c[k] > one):
                ok = False
        if ok:
            f = wp.dot(delta, G * delta)
            if f < best_f:
                best_f = f
                best = c
    return best


@wp.kernel(enable_backward=False)
def ffd_local_coordinates_kernel(
    points: wp.array(dtype=wp.vec3d),
    origin: wp.vec3d,
    axes: wp.mat33d,
    axes_inv: wp.mat33d,
    mode: int,
    falloff: wp.float64,
    tolerance: wp.float64,
    # outputs
    coords: wp.array(dtype=wp.vec4),
):
    """(s, t, u) = M^-1 (x - X0) in float64, the region weight w, and for the falloff band the
    nearest point of the box (see :func:`closest_box_point`).

    Points within ``tolerance`` (lattice units) of the box count as inside and are clamped onto it.
    """
    i = wp.tid()
    r = points[i] - origin
    q = axes_inv * r
    lo = -tolerance
    hi = wp.float64(1.0) + tolerance
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    inside = q[0] >= lo and q[0] <= hi and q[1] >= lo and q[1] <= hi and q[2] >= lo and q[2] <= hi
    if inside:
        coords[i] = wp.vec4(
            float(wp.clamp(q[0], zero, one)),
            float(wp.clamp(q[1], zero, one)),
            float(wp.clamp(q[2], zero, one)),
            1.0,
        )
        return
    if mode == OUTSIDE_EXTRAPOLATE:
        coords[i] = wp.vec4(float(q[0]), float(q[1]), float(q[2]), 1.0)
        return
    if mode == OUTSIDE_KEEP:
        coords[i] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        return
    c = closest_box_point(q, wp.transpose(axes) * axes)
    d = wp.length(axes * c - r)
    if d >= falloff:
        coords[i] = wp.vec4(0.0, 0.0, 0.0, 0.0)
        return
    rr = d / falloff
    w = float((one - rr) * (one - rr) * (one + wp.float64(2.0) * rr))
    coords[i] = wp.vec4(float(c[0]), float(c[1]), float(c[2]), wp.clamp(w, 1.0e-30, BAND_WEIGHT_MAX))


@wp.kernel(enable_backward=False)
def ffd_offsets_kernel(
    control_points: wp.array(dtype=wp.vec3),
    rest_control_points: wp.array(dtype=wp.vec3),
    # outputs
    offsets: wp.array(dtype=wp.vec3),
):
    """offsets = P - P^rest (for control points that already live on the device)."""
    i = wp.tid()
    offsets[i] = control_points[i] - rest_control_points[i]


@wp.kernel(enable_backward=False)
def ffd_deform_kernel(
    coords: wp.array(dtype=wp.vec4),
    rest: wp.array(dtype=wp.vec3),
    offsets: Any,
    basis: Any,
    origin: wp.vec3,
    axes: wp.mat33,
    falloff: float,
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """Deformed points ``X0 + M c + Y(c)``, ``Y = sum B B B (P - P^rest)`` evaluated by the
    ``evaluate`` overload of the basis type (falloff band: :func:`band_point`; ``w == 0``: the
    rest position). One instance per basis type: :data:`FFD_DEFORM`."""
    i = wp.tid()
    q = coords[i]
    w = q[3]
    if w == 0.0:
        points[i] = rest[i]
        return
    c = wp.vec3(q[0], q[1], q[2])
    xc = origin + axes * c
    disp = evaluate(c, offsets, basis)
    if w == 1.0:
        points[i] = xc + disp
    else:
        points[i] = band_point(rest[i], xc, disp, falloff)


@wp.kernel(enable_backward=False)
def ffd_deform_normals_kernel(
    coords: wp.array(dtype=wp.vec4),
    rest: wp.array(dtype=wp.vec3),
    normals_in: wp.array(dtype=wp.vec3),
    offsets: wp.array(dtype=wp.vec3),
    basis: Any,
    origin: wp.vec3,
    axes: wp.mat33,
    axes_inv: wp.mat33,
    falloff: float,
    # outputs
    points: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
):
    """Deformed points and unit normals (inverse transpose of the analytic Jacobian from the
    ``evaluate_jacobian`` overload of the basis type). One instance per basis type:
    :data:`FFD_DEFORM_NORMALS`."""
    i = wp.tid()
    q = coords[i]
    w = q[3]
    if w == 0.0:
        points[i] = rest[i]
        normals[i] = unit_or_zero(normals_in[i])
        return
    c = wp.vec3(q[0], q[1], q[2])
    xc = origin + axes * c
    disp, ddisp = evaluate_jacobian(c, offsets, basis)
    if w == 1.0:
        points[i] = xc + disp
        normals[i] = inverse_transpose_apply(axes + ddisp, wp.transpose(axes) * normals_in[i])
    else:
        x = rest[i]  # read only in the falloff band
        points[i] = band_point(x, xc, disp, falloff)
        normals[i] = band_normal(normals_in[i], x, xc, c, disp, ddisp, axes, axes_inv, falloff)


_vec3_array = wp.array(dtype=wp.vec3)
# concrete instances, keyed by the FFD's kernel family: "tricubic" (4x4x4 lattice, offsets as a
# device array), "tricubic-param" (the same, offsets as a mat64x3 kernel parameter), "small" (at
# most 4 functions per axis), "general" (Bernstein of any degree)
FFD_DEFORM = {
    "tricubic": wp.overload(ffd_deform_kernel, {"offsets": _vec3_array, "basis": TricubicBasis}),
    "tricubic-param": wp.overload(ffd_deform_kernel, {"offsets": mat64x3, "basis": TricubicBasis}),
    "small": wp.overload(ffd_deform_kernel, {"offsets": _vec3_array, "basis": LocalBasis}),
    "general": wp.overload(ffd_deform_kernel, {"offsets": _vec3_array, "basis": BernsteinBasis}),
}
FFD_DEFORM_NORMALS = {
    "small": wp.overload(ffd_deform_normals_kernel, {"basis": LocalBasis}),
    "general": wp.overload(ffd_deform_normals_kernel, {"basis": BernsteinBasis}),
}


@wp.kernel(enable_backward=False)
def ffd_tricubic_power_kernel(
    coords: wp.array(dtype=wp.vec4),
    rest: wp.array(dtype=wp.vec3),
    coeffs: Any,
    center: wp.vec3,
    origin: wp.vec3,
    axes: wp.mat33,
    axes_inv: wp.mat33,
    all_inside: int,
    falloff: float,
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """The 4x4x4 lattice as one tricubic polynomial in the centred power basis, evaluated
    straight from the rest point: the fast path (arithmetic-bound). On the CPU it takes the
    points left over by :func:`ffd_tricubic_power_block_kernel` (the last ``n % 8``).

    With ``(s, t, u) = M^-1 (x - X0)`` (float32) and ``s' = s - 1/2`` (likewise t', u'),

        disp(s, t, u) = sum_abc C_abc s'^a t'^b u'^c,    C = (T (x) T (x) T) (P - P^rest)

    where ``T`` maps the cubic Bernstein basis to powers of ``s - 1/2`` (the host or
    :func:`ffd_power_coefficients_kernel` converts the 64 offsets once per frame). Horner's
    rule needs 63 + 15 + 3 vec3 multiply-adds a point against the Bernstein form's 84 plus its basis
    functions (see benchmarks/RESULTS.md for what that buys); centring keeps the float32 error at the
    Bernstein form's (the plain power basis loses two digits to cancellation). A point inside
    the box reads only its 12-byte rest position and writes ``x + disp``; only points outside
    (in float32) read their precomputed ``(s, t, u, w)`` and take the keep / extrapolate /
    falloff rules of :func:`ffd_deform_kernel`. With ``all_inside != 0`` (every point inside
    by the precomputed coordinates) the inside test is skipped: a point that float32 rounding
    puts a few ulps outside is evaluated there, continuously.
    """
    i = wp.tid()
    x = rest[i]
    # centred lattice coordinates (s', t', u') = M^-1 (x - X_c), X_c = X0 + M (1/2, 1/2, 1/2)
    p = axes_inv * (x - center)
    w = 1.0
    if all_inside == 0:  # uniform: skipped when every point is known to be inside the box
        h = 0.5
        inside = wp.abs(p[0]) <= h and wp.abs(p[1]) <= h and wp.abs(p[2]) <= h
        if not inside:
            q = coords[i]
            w = q[3]
            if w == 0.0:
                points[i] = x
                return
            p = wp.vec3(q[0] - h, q[1] - h, q[2] - h)
    # Horner in u, then t, then s; every coefficient index is a compile-time constant (the
    # by-value form then reads them as constant-bank operands, see evaluate(..., TricubicBasis))
    s = p[0]
    t = p[1]
    u = p[2]
    # (the leading terms start the chains: 0 * t + Z is not folded by the compiler under IEEE
    # rules, so starting from zero would cost 15 multiply-adds more)
    disp = wp.vec3(0.0, 0.0, 0.0)
    for a0 in range(4):
        Y = wp.vec3(0.0, 0.0, 0.0)
        for b0 in range(4):
            k = (3 - a0) * 16 + (3 - b0) * 4
            Z = ((coeffs[k + 3] * u + coeffs[k + 2]) * u + coeffs[k + 1]) * u + coeffs[k]
            if b0 == 0:  # unrolled: a compile-time choice, no branch
                Y = Z
            else:
                Y = Y * t + Z
        if a0 == 0:
            disp = Y
        else:
            disp = disp * s + Y
    if w == 1.0:
        points[i] = x + disp
    else:
        points[i] = band_point(x, origin + axes * (p + wp.vec3(0.5, 0.5, 0.5)), disp, falloff)


@wp.kernel(enable_backward=False)
def ffd_power_coefficients_kernel(
    control_points: wp.array(dtype=wp.vec3),
    rest_control_points: wp.array(dtype=wp.vec3),
    basis: wp.array2d(dtype=wp.float32),
    # outputs
    coeffs: wp.array(dtype=wp.vec3),
    planes: wp.array(dtype=wp.float32),
):
    """coeffs[m] = sum_l basis[m, l] (P_l - P^rest_l): the centred power-basis coefficients of a
    4x4x4 lattice whose control points live on the device (64 threads, ``basis`` 64 x 64), also
    written component-major to ``planes`` (192 floats, ``planes[e * 64 + m] = coeffs[m][e]``: the
    48-vec4 planes of the CUDA shared-tile column kernel). The sum is unrolled (constant trip
    counts), so its 64 independent loads are in flight together rather than one at a time."""
    m = wp.tid()
    acc = wp.vec3(0.0, 0.0, 0.0)
    for a in range(16):
        for b in range(4):
            l = 4 * a + b
            acc += basis[m, l] * (control_points[l] - rest_control_points[l])
    coeffs[m] = acc
    for e in range(3):
        planes[e * 64 + m] = acc[e]


FFD_POWER_ARRAY = wp.overload(ffd_tricubic_power_kernel, {"coeffs": wp.array(dtype=wp.vec3)})
FFD_POWER_PARAM = wp.overload(ffd_tricubic_power_kernel, {"coeffs": mat64x3})


# --------------------------------------------------------------------------- CPU: 8 points per thread
# Warp runs a CPU kernel as a scalar loop over the thread ids, so the 189 multiply-adds of the
# power form cost 189 scalar instructions a point. Evaluating 8 points per thread in vec8
# registers (one lane per point: the coefficients are scalars broadcast to all lanes) lets the
# compiler emit 8-wide SIMD for the same Horner chain; the per-point arrays are read and written
# as blocks of 8 rows (mat8x3 views of the same memory). Precomputed data: none for the points
# inside the box; the indices of those outside (4 bytes each) for ffd_power_outside_kernel.
POWER_BLOCK = 8
vec8 = wp.types.vector(length=POWER_BLOCK, dtype=wp.float32)
mat8x3 = wp.types.matrix(shape=(POWER_BLOCK, 3), dtype=wp.float32)


vec4 = wp.types.vector(length=4, dtype=wp.float32)


@wp.func
def horner_lanes(acc: Any, x: Any, c: float):
    """acc * x + c, lane by lane (any lane vector type: vec8 on the CPU, vec4 or vec8 on CUDA)."""
    return wp.cw_mul(acc, x) + type(acc)(c)


@wp.func
def power_eval(p: wp.vec3, coeffs: Any) -> wp.vec3:
    """One point's centred power form (the Horner order of :func:`ffd_tricubic_power_kernel`)."""
    disp = wp.vec3(0.0, 0.0, 0.0)
    for a0 in range(4):
        Y = wp.vec3(0.0, 0.0, 0.0)
        for b0 in range(4):
            k = (3 - a0) * 16 + (3 - b0) * 4
            Z = ((coeffs[k + 3] * p[2] + coeffs[k + 2]) * p[2] + coeffs[k + 1]) * p[2] + coeffs[k]
            if b0 == 0:
                Y = Z
            else:
                Y = Y * p[1] + Z
        if a0 == 0:
            disp = Y
        else:
            disp = disp * p[0] + Y
    return disp


@wp.func
def centred_lanes(rx: Any, ry: Any, rz: Any, center: wp.vec3, axes_inv: wp.mat33):
    """The centred lattice coordinates ``(s', t', u') = M^-1 (x - X_c)`` of a group of points
    given as their x, y and z lanes (three lane vectors, e.g. vec8)."""
    dx = rx - type(rx)(center[0])
    dy = ry - type(ry)(center[1])
    dz = rz - type(rz)(center[2])
    s = axes_inv[0, 0] * dx + axes_inv[0, 1] * dy + axes_inv[0, 2] * dz
    t = axes_inv[1, 0] * dx + axes_inv[1, 1] * dy + axes_inv[1, 2] * dz
    u = axes_inv[2, 0] * dx + axes_inv[2, 1] * dy + axes_inv[2, 2] * dz
    return s, t, u


@wp.func
def power_chain(s: Any, t: Any, u: Any, coeffs: Any):
    """The centred power form's displacement of a group of points at once, lane by lane (the Horner
    order of :func:`ffd_tricubic_power_kernel`; each coefficient is read once for the group; the
    lanes are those of ``s``, ``t``, ``u``: vec8 or vec4): returns the x, y and z components as
    three lane vectors."""
    dispx = type(s)(0.0)
    dispy = type(s)(0.0)
    dispz = type(s)(0.0)
    for a0 in range(4):
        Yx = type(s)(0.0)
        Yy = type(s)(0.0)
        Yz = type(s)(0.0)
        for b0 in range(4):
            k = (3 - a0) * 16 + (3 - b0) * 4
            c = coeffs[k + 3]
            Zx = type(s)(c[0])
            Zy = type(s)(c[1])
            Zz = type(s)(c[2])
            for c0 in range(3):
                c = coeffs[k + 2 - c0]
                Zx = horner_lanes(Zx, u, c[0])
                Zy = horner_lanes(Zy, u, c[1])
                Zz = horner_lanes(Zz, u, c[2])
            if b0 == 0:  # unrolled: a compile-time choice, no branch
                Yx = Zx
                Yy = Zy
                Yz = Zz
            else:
                Yx = wp.cw_mul(Yx, t) + Zx
                Yy = wp.cw_mul(Yy, t) + Zy
                Yz = wp.cw_mul(Yz, t) + Zz
        if a0 == 0:
            dispx = Yx
            dispy = Yy
            dispz = Yz
        else:
            dispx = wp.cw_mul(dispx, s) + Yx
            dispy = wp.cw_mul(dispy, s) + Yy
            dispz = wp.cw_mul(dispz, s) + Yz
    return dispx, dispy, dispz


@wp.kernel(enable_backward=False)
def ffd_tricubic_power_block_kernel(
    rest: wp.array(dtype=mat8x3),
    coeffs: Any,
    center: wp.vec3,
    axes_inv: wp.mat33,
    # outputs
    points: wp.array(dtype=mat8x3),
):
    """:func:`ffd_tricubic_power_kernel` for 8 consecutive points per thread (the CPU path), all
    taken as inside the box: the same centred power form and Horner order, lane by lane in vec8
    (no per-lane branch: one in this kernel, even never taken, kept clang from vectorizing it;
    5x slower). The points outside the box are then redone by :func:`ffd_power_outside_kernel`.
    With ``coeffs`` a device array it is about 5x slower too (loads in the chain): the CPU path
    passes the by-value ``mat64x3`` except during a graph capture."""
    b = wp.tid()
    XT = wp.transpose(rest[b])  # rows: the 8 points' x, y, z
    s, t, u = centred_lanes(XT[0], XT[1], XT[2], center, axes_inv)
    dispx, dispy, dispz = power_chain(s, t, u, coeffs)
    points[b] = wp.transpose(wp.matrix_from_rows(XT[0] + dispx, XT[1] + dispy, XT[2] + dispz))


mat34 = wp.types.matrix(shape=(3, 4), dtype=wp.float32)


@wp.func
def chain_coefficients(coeffs: mat64x3, q: int, e: int) -> vec4:
    """Component e of the 4 coefficients ``4q .. 4q + 3`` of Horner chain q, from the (64, 3)
    by-value layout."""
    k = 4 * q
    return vec4(coeffs[k][e], coeffs[k + 1][e], coeffs[k + 2][e], coeffs[k + 3][e])


@wp.func
def chain_coefficients(planes: Any, q: int, e: int) -> vec4:
    """The same from the component-major planes (a shared tile of 48 vec4, row ``e * 16 + q``):
    one 16-byte load."""
    return planes[e * 16 + q]


@wp.func
def power_rows4(s: vec4, t: vec4, u: vec4, coeffs: Any, o: int) -> mat34:
    """:func:`power_chain` for 4 lanes with the x, y and z chains as the rows of a 3x4 matrix, one
    component's Horner steps after the other (the order ptxas schedules into the fewest
    registers), each chain's coefficients from :func:`chain_coefficients` (by value the (64, 3)
    :data:`mat64x3`; through a shared tile the component-major rows). ``o`` offsets the chain
    index: 0, by value a compile-time 0 and for the tile a run-time 0 that the compiler cannot
    prove (see :func:`ffd_tricubic_power_columns_shared_kernel`)."""
    d = mat34()
    for a0 in range(4):
        y = mat34()
        for b0 in range(4):
            q = (3 - a0) * 4 + (3 - b0) + o
            for e in range(3):
                c = chain_coefficients(coeffs, q, e)
                z = vec4(c[3])
                for c0 in range(3):
                    z = wp.cw_mul(z, u) + vec4(c[2 - c0])
                if b0 == 0:
                    y[e] = z
                else:
                    y[e] = wp.cw_mul(y[e], t) + z
        for e in range(3):
            if a0 == 0:
                d[e] = y[e]
            else:
                d[e] = wp.cw_mul(d[e], s) + y[e]
    return d


@wp.func
def column_lanes(rest: wp.array2d(dtype=wp.vec3), j: int):
    """The x, y and z lanes (three vec4) of the 4 points ``rest[0..3, j]``."""
    rx = vec4(0.0)
    ry = vec4(0.0)
    rz = vec4(0.0)
    for k in range(4):
        x = rest[k, j]
        rx[k] = x[0]
        ry[k] = x[1]
        rz[k] = x[2]
    return rx, ry, rz


@wp.func
def store_column(rx: vec4, ry: vec4, rz: vec4, d: mat34, points: wp.array2d(dtype=wp.vec3), j: int):
    """``points[k, j] = x_k + d_k`` for the 4 points of column j (lanes rx, ry, rz)."""
    for k in range(4):
        points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])


# The CUDA power-form kernels (4 points a thread, persistent threads: see benchmarks/RESULTS.md,
# issue 18). Thread j of ``threads`` takes the columns j, j + threads, ... below ``count`` of the
# (4, n // 4) views of the points (the points c + k n/4, k = 0..3, of column c: each lane's
# accesses are coalesced across a warp), loading each column's 4 points while the previous
# column's are evaluated (the loads in flight during its arithmetic), with no grid-stride loop;
# every point is taken as inside and ffd_power_outside_kernel redoes the rest. Measured on an H100
# at 10M points (benchmarks/probe_ffd_lean.py): by value 0.100 ms, 81% of a device copy (the
# earlier 4-points-a-thread kernel, with Warp's grid-stride loop and one index a point: 0.124 ms);
# from a device array through the shared tile 0.103 ms (the earlier 8 points a thread with
# global loads of the coefficients: 0.201 ms).
@wp.kernel(enable_backward=False, grid_stride=False, cuda_max_registers=64)
def ffd_tricubic_power_columns_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: mat64x3,
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    # outputs
    points: wp.array2d(dtype=wp.vec3),
):
    """The power form with the coefficients by value (constant-bank operands, which ptxas keeps in
    uniform registers): 64 registers (uncapped 72: 0.104 ms), 4 blocks of 256 threads an SM; the
    component-major layout of the shared kernel is slower here (0.104-0.105 ms)."""
    j = wp.tid()
    rx, ry, rz = column_lanes(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = column_lanes(rest, wp.min(jn, count - 1))
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        store_column(rx, ry, rz, power_rows4(s, t, u, coeffs, 0), points, j)
        rx = nx
        ry = ny
        rz = nz
        j = jn


@wp.kernel(enable_backward=False, grid_stride=False, cuda_max_registers=80)
def ffd_tricubic_power_columns_shared_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    planes: wp.array(dtype=wp.vec4),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    # outputs
    points: wp.array2d(dtype=wp.vec3),
):
    """The power form with the coefficients in device memory (the graph-capturable path): each
    block loads the 48 component-major coefficient rows (vec4 planes) once into a shared-memory
    tile, which the threads read with uniform-address 16-byte loads (48 a column instead of 192
    global loads); 80 registers, 2 blocks of 256 threads an SM (72 registers or 4 blocks: 0.105-0.123
    ms). Every thread of a block must reach the tile load: launch a multiple of the block size. The
    run-time zero offset ``j >> 31`` of :func:`power_rows4` keeps ptxas from hoisting all 192
    coefficients out of the loop into registers (255 registers, 0.140 ms)."""
    j = wp.tid()
    tile = wp.tile_load(planes, shape=48, storage="shared", bounds_check=False)
    rx, ry, rz = column_lanes(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = column_lanes(rest, wp.min(jn, count - 1))
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        store_column(rx, ry, rz, power_rows4(s, t, u, tile, j >> 31), points, j)
        rx = nx
        ry = ny
        rz = nz
        j = jn


@wp.kernel(enable_backward=False)
def ffd_power_outside_kernel(
    indices: wp.array(dtype=wp.int32),
    coords: wp.array(dtype=wp.vec4),
    rest: wp.array(dtype=wp.vec3),
    coeffs: Any,
    origin: wp.vec3,
    axes: wp.mat33,
    falloff: float,
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """The points ``indices`` (outside the box) from their precomputed ``(s, t, u, w)``, with the
    region rules of :func:`ffd_tricubic_power_kernel`: after the block kernel, on the CPU."""
    i = indices[wp.tid()]
    q = coords[i]
    x = rest[i]
    w = q[3]
    if w == 0.0:
        points[i] = x
        return
    h = 0.5
    disp = power_eval(wp.vec3(q[0] - h, q[1] - h, q[2] - h), coeffs)
    if w == 1.0:
        points[i] = x + disp
    else:
        points[i] = band_point(x, origin + axes * wp.vec3(q[0], q[1], q[2]), disp, falloff)


FFD_POWER_BLOCK_ARRAY = wp.overload(ffd_tricubic_power_block_kernel, {"coeffs": wp.array(dtype=wp.vec3)})
FFD_POWER_BLOCK_PARAM = wp.overload(ffd_tricubic_power_block_kernel, {"coeffs": mat64x3})
FFD_POWER_OUTSIDE_ARRAY = wp.overload(ffd_power_outside_kernel, {"coeffs": wp.array(dtype=wp.vec3)})
FFD_POWER_OUTSIDE_PARAM = wp.overload(ffd_power_outside_kernel, {"coeffs": mat64x3})
