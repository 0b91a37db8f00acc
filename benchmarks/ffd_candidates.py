"""Candidate CUDA kernels for FFD's 4x4x4 power form, measured by ``probe_ffd_lean.py`` before one
moves into ``kernels/space/ffd.py``: the 4-points-a-thread strided kernel without Warp's
grid-stride loop (``grid_stride=False``) and with the points as a ``(4, n/4)`` array (one index
normalization a thread instead of one a point), by value; the same reading the 64 coefficients
from a shared-memory tile (one ``LDS.128`` per 4 coefficients a thread, uniform address: no
per-thread global loads), for control points on the device; and 8 points a thread from the tile.
"""

from __future__ import annotations

from typing import Any

import warp as wp
from warpdeform.kernels.space.ffd import centred_lanes, mat34, mat64x3, power_chain, power_rows4, vec4, vec8


@wp.kernel(enable_backward=False, grid_stride=False)
def lean4_value_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: mat64x3,
    center: wp.vec3,
    axes_inv: wp.mat33,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    rx = vec4(0.0)
    ry = vec4(0.0)
    rz = vec4(0.0)
    for k in range(4):
        x = rest[k, j]
        rx[k] = x[0]
        ry[k] = x[1]
        rz[k] = x[2]
    s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
    d = power_rows4(s, t, u, coeffs)
    for k in range(4):
        points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])


@wp.kernel(enable_backward=False, grid_stride=False)
def lean4_tile_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared")
    if j < count:
        rx = vec4(0.0)
        ry = vec4(0.0)
        rz = vec4(0.0)
        for k in range(4):
            x = rest[k, j]
            rx[k] = x[0]
            ry[k] = x[1]
            rz[k] = x[2]
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        d = power_rows4(s, t, u, c)
        for k in range(4):
            points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])


@wp.kernel(enable_backward=False, grid_stride=False)
def lean8_tile_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared")
    if j < count:
        rx = vec8(0.0)
        ry = vec8(0.0)
        rz = vec8(0.0)
        for k in range(8):
            x = rest[k, j]
            rx[k] = x[0]
            ry[k] = x[1]
            rz[k] = x[2]
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        dx, dy, dz = power_chain(s, t, u, c)
        for k in range(8):
            points[k, j] = wp.vec3(rx[k] + dx[k], ry[k] + dy[k], rz[k] + dz[k])


@wp.kernel(enable_backward=False, grid_stride=False)
def coeffs_to_array_kernel(coeffs: mat64x3, out: wp.array(dtype=wp.vec3)):
    m = wp.tid()
    out[m] = coeffs[m]


@wp.func
def load_lanes4(rest: wp.array2d(dtype=wp.vec3), j: int):
    """The x, y and z lanes of the points ``rest[0..3, j]``."""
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
def deform_store4(
    rx: vec4,
    ry: vec4,
    rz: vec4,
    coeffs: Any,
    center: wp.vec3,
    axes_inv: wp.mat33,
    points: wp.array2d(dtype=wp.vec3),
    j: int,
):
    s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
    d = power_rows4(s, t, u, coeffs)
    for k in range(4):
        points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])


@wp.kernel(enable_backward=False, grid_stride=False)
def pipe4_value_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: mat64x3,
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    """Persistent threads: thread j takes the columns j, j + threads, ..., loading the next
    column's 4 points before evaluating the current ones (their loads in flight during the
    arithmetic)."""
    j = wp.tid()
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        deform_store4(rx, ry, rz, coeffs, center, axes_inv, points, j)
        rx = nx
        ry = ny
        rz = nz
        j = jn


@wp.kernel(enable_backward=False, grid_stride=False)
def pipe4_tile_kernel(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    """:func:`pipe4_value_kernel` with the coefficients in a shared-memory tile, loaded once a
    block."""
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared")
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        deform_store4(rx, ry, rz, c, center, axes_inv, points, j)
        rx = nx
        ry = ny
        rz = nz
        j = jn


@wp.func
def tile_index_base(j: int) -> int:
    """0 for j >= 0, but not provably so: a coefficient index ``k + tile_index_base(j)`` varies
    with the loop's column as far as the compiler knows, so it keeps the shared-memory loads in
    the loop instead of hoisting all 192 coefficients into registers (255 registers)."""
    return (j >> 31) * 4  # (a multiple of 4 vec3, 48 bytes: the loads stay 16-byte aligned, LDS.128)


def pipe4_tile_sign(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared", bounds_check=False)
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        d = power_rows4_shifted(s, t, u, c, tile_index_base(j))
        for k in range(4):
            points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])
        rx = nx
        ry = ny
        rz = nz
        j = jn


@wp.func
def power_rows4_shifted(s: vec4, t: vec4, u: vec4, coeffs: Any, o: int) -> mat34:
    """:func:`power_rows4` reading ``coeffs[k + o]`` (o = 0 at run time)."""
    d = mat34()
    for a0 in range(4):
        y = mat34()
        for b0 in range(4):
            k = (3 - a0) * 16 + (3 - b0) * 4 + o
            for e in range(3):
                z = vec4(coeffs[k + 3][e])
                for c0 in range(3):
                    z = wp.cw_mul(z, u) + vec4(coeffs[k + 2 - c0][e])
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


def loop4_tile_sign(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    """Persistent threads over the columns, the tile loaded once a block, no prefetch."""
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared", bounds_check=False)
    while j < count:
        rx, ry, rz = load_lanes4(rest, j)
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        d = power_rows4_shifted(s, t, u, c, tile_index_base(j))
        for k in range(4):
            points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])
        j += threads


def pipe4_tile_sign2(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    """:func:`pipe4_tile_sign` with an offset of 2 vec3 (24 bytes: 8-byte loads, fewer registers
    held per load)."""
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared", bounds_check=False)
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        d = power_rows4_shifted(s, t, u, c, (j >> 31) * 2)
        for k in range(4):
            points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])
        rx = nx
        ry = ny
        rz = nz
        j = jn


def lean4_tile_nb(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    c = wp.tile_load(coeffs, shape=64, storage="shared", bounds_check=False)
    if j < count:
        rx, ry, rz = load_lanes4(rest, j)
        deform_store4(rx, ry, rz, c, center, axes_inv, points, j)


def pipe4_value_capped(
    rest: wp.array2d(dtype=wp.vec3),
    coeffs: mat64x3,
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        deform_store4(rx, ry, rz, coeffs, center, axes_inv, points, j)
        rx = nx
        ry = ny
        rz = nz
        j = jn


def _variant(func, name: str, registers: int | None = None):
    return wp.kernel(func, enable_backward=False, grid_stride=False, cuda_max_registers=registers, name=name)


VARIANTS = {
    "pipe4 tile sign": _variant(pipe4_tile_sign, "pipe4_tile_sign"),
    "pipe4 tile sign r84": _variant(pipe4_tile_sign, "pipe4_tile_sign_r84", 84),
    "pipe4 tile sign2": _variant(pipe4_tile_sign2, "pipe4_tile_sign2"),
    "pipe4 tile sign2 r80": _variant(pipe4_tile_sign2, "pipe4_tile_sign2_r80", 80),
    "lean4 tile nb": _variant(lean4_tile_nb, "lean4_tile_nb"),
    "lean4 tile nb r64": _variant(lean4_tile_nb, "lean4_tile_nb_r64", 64),
    "lean4 tile nb r56": _variant(lean4_tile_nb, "lean4_tile_nb_r56", 56),
    "pipe4 value r64": _variant(pipe4_value_capped, "pipe4_value_r64", 64),
    "pipe4 value r56": _variant(pipe4_value_capped, "pipe4_value_r56", 56),
}


@wp.func
def power_rows4_planes(s: vec4, t: vec4, u: vec4, planes: Any, o: int) -> mat34:
    """:func:`power_rows4` reading the coefficients component-major: ``planes[e * 16 + k // 4]``
    holds ``C[k..k+3][e]`` (one 16-byte load for a Horner chain's 4 coefficients)."""
    d = mat34()
    for a0 in range(4):
        y = mat34()
        for b0 in range(4):
            q = (3 - a0) * 4 + (3 - b0) + o
            for e in range(3):
                p = planes[e * 16 + q]
                z = vec4(p[3])
                for c0 in range(3):
                    z = wp.cw_mul(z, u) + vec4(p[2 - c0])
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


def pipe4_planes(
    rest: wp.array2d(dtype=wp.vec3),
    planes: wp.array(dtype=wp.vec4),
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    c = wp.tile_load(planes, shape=48, storage="shared", bounds_check=False)
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        d = power_rows4_planes(s, t, u, c, j >> 31)
        for k in range(4):
            points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])
        rx = nx
        ry = ny
        rz = nz
        j = jn


PLANES = {
    "pipe4 planes": _variant(pipe4_planes, "pipe4_planes"),
    "pipe4 planes r80": _variant(pipe4_planes, "pipe4_planes_r80", 80),
    "pipe4 planes r72": _variant(pipe4_planes, "pipe4_planes_r72", 72),
    "pipe4 planes r64": _variant(pipe4_planes, "pipe4_planes_r64", 64),
}


mat48x4 = wp.types.matrix(shape=(48, 4), dtype=wp.float32)


def pipe4_planes_value(
    rest: wp.array2d(dtype=wp.vec3),
    planes: mat48x4,
    center: wp.vec3,
    axes_inv: wp.mat33,
    count: int,
    threads: int,
    points: wp.array2d(dtype=wp.vec3),
):
    j = wp.tid()
    rx, ry, rz = load_lanes4(rest, wp.min(j, count - 1))
    while j < count:
        jn = j + threads
        nx, ny, nz = load_lanes4(rest, wp.min(jn, count - 1))
        s, t, u = centred_lanes(rx, ry, rz, center, axes_inv)
        d = power_rows4_planes(s, t, u, planes, 0)
        for k in range(4):
            points[k, j] = wp.vec3(rx[k] + d[0, k], ry[k] + d[1, k], rz[k] + d[2, k])
        rx = nx
        ry = ny
        rz = nz
        j = jn


PLANES_VALUE = {"pipe4 planes value r64": _variant(pipe4_planes_value, "pipe4_planes_value_r64", 64)}
