"""Candidate CUDA kernels for LBS / DQS at k = 4 (the library's 1-D vec4 influence layout),
measured by ``probe_skinning_lean.py``: the library's vertex kernels without Warp's grid-stride
loop (``grid_stride=False``), and persistent threads that load the next vertex's rest position and
influences while blending the current one (the joint gathers depend on the influence loads: two
round trips a vertex, overlapped with the previous vertex's)."""

from __future__ import annotations

import warp as wp
from warpdeform.kernels.skinning.blend import (
    apply_rows,
    dq_translation,
    dqs_frame,
    influence_group,
    quat_rotate_vec4,
)

_IDX = wp.array(dtype=wp.vec4ui)
_W = wp.array(dtype=wp.vec4)


@wp.kernel(enable_backward=False, grid_stride=False)
def lbs_lean_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: wp.array(dtype=wp.vec4ui),
    joint_weights: wp.array(dtype=wp.vec4),
    rows: wp.array2d(dtype=wp.vec4),
    points: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    jj, ww = influence_group(i, 0, joint_indices, joint_weights)
    r0 = wp.vec4()
    r1 = wp.vec4()
    r2 = wp.vec4()
    for c in range(4):
        w = ww[c]
        if w != 0.0:
            j = jj[c]
            r0 += w * rows[j, 0]
            r1 += w * rows[j, 1]
            r2 += w * rows[j, 2]
    points[i] = apply_rows(r0, r1, r2, rest[i])


@wp.func
def blend4(jj: wp.vec4i, ww: wp.vec4, rows: wp.array2d(dtype=wp.vec4), p: wp.vec3) -> wp.vec3:
    r0 = wp.vec4()
    r1 = wp.vec4()
    r2 = wp.vec4()
    for c in range(4):
        w = ww[c]
        if w != 0.0:
            j = jj[c]
            r0 += w * rows[j, 0]
            r1 += w * rows[j, 1]
            r2 += w * rows[j, 2]
    return apply_rows(r0, r1, r2, p)


@wp.kernel(enable_backward=False, grid_stride=False)
def lbs_pipe_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: wp.array(dtype=wp.vec4ui),
    joint_weights: wp.array(dtype=wp.vec4),
    rows: wp.array2d(dtype=wp.vec4),
    count: int,
    threads: int,
    points: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    k = wp.min(i, count - 1)
    jj, ww = influence_group(k, 0, joint_indices, joint_weights)
    p = rest[k]
    while i < count:
        n = wp.min(i + threads, count - 1)
        jn, wn = influence_group(n, 0, joint_indices, joint_weights)
        pn = rest[n]
        points[i] = blend4(jj, ww, rows, p)
        jj = jn
        ww = wn
        p = pn
        i += threads


@wp.kernel(enable_backward=False, grid_stride=False)
def dqs_lean_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: wp.array(dtype=wp.vec4ui),
    joint_weights: wp.array(dtype=wp.vec4),
    dq: wp.array2d(dtype=wp.vec4),
    points: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    real, dual = dqs_frame(i, joint_indices, joint_weights, dq)
    points[i] = quat_rotate_vec4(real, rest[i]) + dq_translation(real, dual)


@wp.func
def dqs4(jj: wp.vec4i, ww: wp.vec4, dq: wp.array2d(dtype=wp.vec4), p: wp.vec3) -> wp.vec3:
    q0 = dq[jj[0], 0]
    br = ww[0] * q0
    bd = ww[0] * dq[jj[0], 1]
    for c in range(1, 4):
        w = ww[c]
        if w != 0.0:
            j = jj[c]
            qr = dq[j, 0]
            if wp.dot(qr, q0) < 0.0:
                w = -w
            br += w * qr
            bd += w * dq[j, 1]
    inv = 1.0 / wp.length(br)
    real = br * inv
    return quat_rotate_vec4(real, p) + dq_translation(real, bd * inv)


@wp.kernel(enable_backward=False, grid_stride=False)
def dqs_pipe_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: wp.array(dtype=wp.vec4ui),
    joint_weights: wp.array(dtype=wp.vec4),
    dq: wp.array2d(dtype=wp.vec4),
    count: int,
    threads: int,
    points: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    k = wp.min(i, count - 1)
    jj, ww = influence_group(k, 0, joint_indices, joint_weights)
    p = rest[k]
    while i < count:
        n = wp.min(i + threads, count - 1)
        jn, wn = influence_group(n, 0, joint_indices, joint_weights)
        pn = rest[n]
        points[i] = dqs4(jj, ww, dq, p)
        jj = jn
        ww = wn
        p = pn
        i += threads
