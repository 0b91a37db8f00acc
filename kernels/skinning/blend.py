"""Skeletal skinning kernels: linear blend skinning (LBS) and dual-quaternion skinning (DQS).

Per frame the joint skinning matrices ``M_j`` (``(J,)`` ``wp.mat44``, column-vector convention,
``p' = M_j [p, 1]``) are first converted once per joint by a tiny kernel over joints:

* for LBS, into three ``vec4`` rows per joint (``(J, 3)`` ``vec4``): blending a 3x4 from
  ``vec4`` rows is what the vertex kernel reads fastest (16-byte loads, no unused fourth row);
* for DQS, into a unit dual quaternion per joint (``(J, 2)`` ``vec4``: real, dual, each
  ``(x, y, z, w)``) plus the joint's symmetric scale/shear factor as three ``vec4`` rows, and
  one flag for the frame telling whether any joint's factor differs from the identity.

The vertex kernels then read the rest point, ``k`` joint indices and ``k`` weights, blend, and write
the skinned point (and normal). Influences come in one of four layouts (see ``LAYOUTS`` and the
accessors below), read four at a time; the choice is measured in ``benchmarks/bench_techniques.py``.
Dual quaternions are stored as two ``vec4`` in Warp's quaternion order ``(x, y, z, w)``.
"""

from typing import Any

import warp as wp

mat34 = wp.types.matrix(shape=(3, 4), dtype=wp.float32)  # CPU LBS joint: the 3x4 affine part

# CPU code generation of this module: Warp's default flags without ``-slp-recursion-max-depth=4``,
# which keeps LLVM from vectorizing the 3x4 blend of the CPU LBS kernels (1.3x slower per vertex
# on a 2-core AVX-512 Xeon, benchmarks/bench_skinning.py; DQS unchanged). CUDA builds are unaffected.
CPU_COMPILER_FLAGS = wp.config.cpu_compiler_flags
if CPU_COMPILER_FLAGS:
    CPU_COMPILER_FLAGS = " ".join(
        f for f in CPU_COMPILER_FLAGS.split() if not f.startswith("-mllvm=-slp-recursion-max-depth")
    )
    wp.set_module_options({"cpu_compiler_flags": CPU_COMPILER_FLAGS})

# CUDA launches of this module without Warp's grid-stride loop (one vertex a thread, an early return
# past the end): the lean entry point measured 17% faster for DQS k=4 at 10M vertices on an H100
# (0.252 -> 0.210 ms), LBS 2.5% (benchmarks/probe_skinning_lean.py, issue 18). No launch here caps
# the block count (max_blocks), which a lean kernel refuses.
wp.set_module_options({"default_grid_stride": False})

# ----------------------------------------------------------------------------------------------
# dual-quaternion helpers


@wp.func
def dq_translation(real: wp.vec4, dual: wp.vec4) -> wp.vec3:
    """Translation ``t = 2 vec(dual * conj(real))`` of a unit dual quaternion, written out:
    ``2 (r_w d_v - d_w r_v + r_v x d_v)``.

    Valid for a real part of unit length; the part of ``dual`` parallel to ``real`` (non-zero
    after blending) does not contribute, so the dual part need not be re-orthogonalized.
    """
    rv = wp.vec3(real[0], real[1], real[2])
    dv = wp.vec3(dual[0], dual[1], dual[2])
    return 2.0 * (real[3] * dv - dual[3] * rv + wp.cross(rv, dv))


@wp.func
def quat_rotate_vec4(real: wp.vec4, v: wp.vec3) -> wp.vec3:
    """Rotate ``v`` by the unit quaternion ``real`` = (x, y, z, w):
    ``v + 2 r_v x (r_v x v + r_w v)``."""
    rv = wp.vec3(real[0], real[1], real[2])
    return v + 2.0 * wp.cross(rv, wp.cross(rv, v) + real[3] * v)


@wp.func
def cofactor3(a0: wp.vec3, a1: wp.vec3, a2: wp.vec3) -> wp.mat33:
    """Cofactor matrix ``det(A) A^{-T}`` of the matrix with rows ``a0, a1, a2``.

    Its rows are ``a1 x a2, a2 x a0, a0 x a1``: finite for singular ``A``,
    and equal to what a face normal (a cross product of two edges) turns into under ``A``.
    """
    c0 = wp.cross(a1, a2)
    c1 = wp.cross(a2, a0)
    c2 = wp.cross(a0, a1)
    # A^{-1} = [c0 c1 c2] / det(A) (as columns), so det(A) A^{-T} has the rows c0, c1, c2
    return wp.mat33(c0[0], c0[1], c0[2], c1[0], c1[1], c1[2], c2[0], c2[1], c2[2])


# ----------------------------------------------------------------------------------------------
# per-frame joint preparation (J threads)


@wp.kernel(enable_backward=False)
def pack_rows_kernel(
    transforms: wp.array(dtype=wp.mat44),
    # outputs
    rows: wp.array2d(dtype=wp.vec4),
):
    """rows[j, r] = row r of the 3x4 affine part of transforms[j] (r = 0, 1, 2)."""
    j = wp.tid()
    m = transforms[j]
    rows[j, 0] = wp.vec4(m[0, 0], m[0, 1], m[0, 2], m[0, 3])
    rows[j, 1] = wp.vec4(m[1, 0], m[1, 1], m[1, 2], m[1, 3])
    rows[j, 2] = wp.vec4(m[2, 0], m[2, 1], m[2, 2], m[2, 3])


@wp.kernel(enable_backward=False)
def pack_mat34_kernel(
    transforms: wp.array(dtype=wp.mat44),
    # outputs
    mats: wp.array(dtype=mat34),
):
    """mats[j] = the 3x4 affine part of transforms[j] (the CPU layout of the LBS joint data)."""
    j = wp.tid()
    m = transforms[j]
    mats[j] = mat34(
        m[0, 0], m[0, 1], m[0, 2], m[0, 3],
        m[1, 0], m[1, 1], m[1, 2], m[1, 3],
        m[2, 0], m[2, 1], m[2, 2], m[2, 3],
    )  # fmt: skip


@wp.kernel(enable_backward=False)
def dual_quaternion_kernel(
    transforms: wp.array(dtype=wp.mat44),
    scale_tolerance: float,
    # outputs
    dq: wp.array2d(dtype=wp.vec4),
    scale_rows: wp.array2d(dtype=wp.vec4),
    frame_scaled: wp.array(dtype=wp.int32),
):
    """Split each skinning matrix as ``M = [R t; 0 1] [S 0; 0 1]`` and encode ``(R, t)`` as a dual
    quaternion.

    The 3x3 part ``A`` is factored by the polar decomposition ``A = R S`` in float64 through the
    SVD ``A = U diag(sigma) V^T`` (Warp: det U = det V = +1, the sign of det A carried by
    sigma[2]): ``R = U V^T`` (a proper rotation), ``S = V diag(sigma) V^T`` (symmetric; it carries
    a reflection when det A < 0). Then

        real = q(R) with real.w >= 0,    dual = 0.5 (t, 0) * real      (Hamilton product)

    A joint with ``max |S - I| <= scale_tolerance`` counts as rigid and stores ``S = I`` exactly;
    any other sets ``frame_scaled[0] = 1`` (the caller zeroes it before the launch), which turns
    on the scale/shear phase of the vertex kernel for the frame. A zero 3x3 part (scale 0, used to
    hide parts of a mesh) takes ``R = I``, ``S = 0``.
    """
    j = wp.tid()
    m = transforms[j]
    A = wp.mat33d(
        wp.float64(m[0, 0]), wp.float64(m[0, 1]), wp.float64(m[0, 2]),
        wp.float64(m[1, 0]), wp.float64(m[1, 1]), wp.float64(m[1, 2]),
        wp.float64(m[2, 0]), wp.float64(m[2, 1]), wp.float64(m[2, 2]),
    )  # fmt: skip
    U = wp.mat33d()
    sigma = wp.vec3d()
    Vm = wp.mat33d()
    wp.svd3(A, U, sigma, Vm)
    R = U * wp.transpose(Vm)
    S = Vm * wp.diag(sigma) * wp.transpose(Vm)
    if wp.abs(sigma[0]) == wp.float64(0.0):  # zero scale (a hidden part): any R fits, take I
        R = wp.identity(n=3, dtype=wp.float64)
        S = A
    q = wp.quat_from_matrix(R)
    if q[3] < wp.float64(0.0):
        q = -q
    t = wp.quatd(wp.float64(m[0, 3]), wp.float64(m[1, 3]), wp.float64(m[2, 3]), wp.float64(0.0))
    d = (t * q) * wp.float64(0.5)
    dq[j, 0] = wp.vec4(float(q[0]), float(q[1]), float(q[2]), float(q[3]))
    dq[j, 1] = wp.vec4(float(d[0]), float(d[1]), float(d[2]), float(d[3]))
    dev = 0.0
    for r in range(3):
        for c in range(3):
            e = float(S[r, c])
            if r == c:
                e = e - 1.0
            dev = wp.max(dev, wp.abs(e))
    rigid = dev <= scale_tolerance
    for r in range(3):
        if rigid:
            scale_rows[j, r] = wp.vec4(
                wp.where(r == 0, 1.0, 0.0), wp.where(r == 1, 1.0, 0.0), wp.where(r == 2, 1.0, 0.0), 0.0
            )
        else:
            scale_rows[j, r] = wp.vec4(float(S[r, 0]), float(S[r, 1]), float(S[r, 2]), 0.0)
    if not rigid:
        frame_scaled[0] = 1  # every writer stores the same value: no atomic needed


# ----------------------------------------------------------------------------------------------
# per-vertex influences, read in groups of four. One overload of the two accessors per layout:
#   scalar:     joint_indices (n, k) int32,    joint_weights (n, k) float32  (any k; padded groups)
#   packed:     joint_indices (n, k/4) vec4i,  joint_weights (n, k/4) vec4   (k a multiple of 4)
#   vec4:       joint_indices (n,) vec4ui,     joint_weights (n,) vec4       (k = 4: two 16-byte loads)
#   compressed: joint_indices (n,) uint32,     joint_weights (n,) vec2ui     (k = 4, J <= 256: the
#               four indices as the bytes of one word, the four weights as 16-bit fixed point
#               w = q / 65535, two per word; 12 bytes per vertex instead of 32)
# Every kernel below is written once against these accessors; Warp specializes it per layout (the
# single-group layouts have a constant group count, so the loops unroll away). Warp resolves an
# overload by dtype, not by dimension, which is why every layout has its own index dtype.
# Influences are stored by decreasing weight (the caller sorts them), so slot 0 is the pivot
# of DQS: the joint of largest weight.

WEIGHT_SCALE = wp.constant(1.0 / 65535.0)


@wp.func
def influence_groups(joint_indices: wp.array2d(dtype=wp.int32)) -> int:
    return (joint_indices.shape[1] + 3) // 4


@wp.func
def influence_groups(joint_indices: wp.array2d(dtype=wp.vec4i)) -> int:
    return joint_indices.shape[1]


@wp.func
def influence_groups(joint_indices: wp.array(dtype=wp.vec4ui)) -> int:
    return 1


@wp.func
def influence_groups(joint_indices: wp.array(dtype=wp.uint32)) -> int:
    return 1


@wp.func
def influence_group(
    i: int, g: int, joint_indices: wp.array2d(dtype=wp.int32), joint_weights: wp.array2d(dtype=wp.float32)
):
    """Slots ``4g .. 4g + 3`` of vertex ``i``; slots past ``k`` read as joint 0 with weight 0."""
    jj = wp.vec4i()
    ww = wp.vec4()
    for c in range(4):
        s = 4 * g + c
        if s < joint_indices.shape[1]:
            jj[c] = joint_indices[i, s]
            ww[c] = joint_weights[i, s]
    return jj, ww


@wp.func
def influence_group(
    i: int, g: int, joint_indices: wp.array2d(dtype=wp.vec4i), joint_weights: wp.array2d(dtype=wp.vec4)
):
    return joint_indices[i, g], joint_weights[i, g]


@wp.func
def influence_group(
    i: int, g: int, joint_indices: wp.array(dtype=wp.vec4ui), joint_weights: wp.array(dtype=wp.vec4)
):
    x = joint_indices[i]
    return wp.vec4i(int(x[0]), int(x[1]), int(x[2]), int(x[3])), joint_weights[i]


@wp.func
def influence_group(
    i: int, g: int, joint_indices: wp.array(dtype=wp.uint32), joint_weights: wp.array(dtype=wp.vec2ui)
):
    x = joint_indices[i]
    q = joint_weights[i]
    m8 = wp.uint32(255)
    m16 = wp.uint32(65535)
    jj = wp.vec4i(
        int(x & m8), int((x >> wp.uint32(8)) & m8), int((x >> wp.uint32(16)) & m8), int(x >> wp.uint32(24))
    )
    ww = wp.vec4(
        float(q[0] & m16), float(q[0] >> wp.uint32(16)), float(q[1] & m16), float(q[1] >> wp.uint32(16))
    )
    return jj, ww * WEIGHT_SCALE


@wp.func
def blend_rows(i: int, joint_indices: Any, joint_weights: Any, rows: wp.array2d(dtype=wp.vec4)):
    """Rows of the blended 3x4 ``sum_j w_ij M_j`` (weight-0 slots skipped)."""
    r0 = wp.vec4()
    r1 = wp.vec4()
    r2 = wp.vec4()
    for g in range(influence_groups(joint_indices)):
        jj, ww = influence_group(i, g, joint_indices, joint_weights)
        for c in range(4):
            w = ww[c]
            if w != 0.0:
                j = jj[c]
                r0 += w * rows[j, 0]
                r1 += w * rows[j, 1]
                r2 += w * rows[j, 2]
    return r0, r1, r2


@wp.func
def blend_mat34_group(A: mat34, jj: wp.vec4i, ww: wp.vec4, mats: wp.array(dtype=mat34)) -> mat34:
    """``A + sum_c ww[c] mats[jj[c]]`` over one group of four influences (weight-0 slots skipped)."""
    for c in range(4):
        w = ww[c]
        if w != 0.0:
            A += w * mats[jj[c]]
    return A


# The blended 3x4 ``sum_j w_ij M_j`` read as whole ``mat34``: the CPU form of :func:`blend_rows`,
# which LLVM vectorizes (a joint's 48 bytes contiguous). One overload per layout: the one-group
# layouts must not go through the runtime group loop, which keeps the accumulator in memory
# (4.5x slower on the CPU).
@wp.func
def blend_mat34(
    i: int,
    joint_indices: wp.array(dtype=wp.vec4ui),
    joint_weights: wp.array(dtype=wp.vec4),
    mats: wp.array(dtype=mat34),
) -> mat34:
    jj, ww = influence_group(i, 0, joint_indices, joint_weights)
    return blend_mat34_group(mat34(), jj, ww, mats)


@wp.func
def blend_mat34(
    i: int,
    joint_indices: wp.array(dtype=wp.uint32),
    joint_weights: wp.array(dtype=wp.vec2ui),
    mats: wp.array(dtype=mat34),
) -> mat34:
    jj, ww = influence_group(i, 0, joint_indices, joint_weights)
    return blend_mat34_group(mat34(), jj, ww, mats)


@wp.func
def blend_mat34(
    i: int,
    joint_indices: wp.array2d(dtype=wp.vec4i),
    joint_weights: wp.array2d(dtype=wp.vec4),
    mats: wp.array(dtype=mat34),
) -> mat34:
    A = mat34()
    for g in range(influence_groups(joint_indices)):
        jj, ww = influence_group(i, g, joint_indices, joint_weights)
        A = blend_mat34_group(A, jj, ww, mats)
    return A


@wp.func
def blend_mat34(
    i: int,
    joint_indices: wp.array2d(dtype=wp.int32),
    joint_weights: wp.array2d(dtype=wp.float32),
    mats: wp.array(dtype=mat34),
) -> mat34:
    A = mat34()
    for g in range(influence_groups(joint_indices)):
        jj, ww = influence_group(i, g, joint_indices, joint_weights)
        A = blend_mat34_group(A, jj, ww, mats)
    return A


@wp.func
def apply_rows(r0: wp.vec4, r1: wp.vec4, r2: wp.vec4, p: wp.vec3) -> wp.vec3:
    """The 3x4 with rows ``r0, r1, r2`` applied to the point ``p``: ``[r . (p, 1)]``."""
    ph = wp.vec4(p[0], p[1], p[2], 1.0)
    return wp.vec3(wp.dot(r0, ph), wp.dot(r1, ph), wp.dot(r2, ph))


@wp.func
def blend_scale(
    i: int, joint_indices: Any, joint_weights: Any, scale_rows: wp.array2d(dtype=wp.vec4)
) -> wp.mat33:
    """Linear blend ``sum_j w_ij S_j`` of the joints' scale/shear factors (phase one of DQS)."""
    s0, s1, s2 = blend_rows(i, joint_indices, joint_weights, scale_rows)
    return wp.mat33(s0[0], s0[1], s0[2], s1[0], s1[1], s1[2], s2[0], s2[1], s2[2])


@wp.func
def dqs_frame(i: int, joint_indices: Any, joint_weights: Any, dq: wp.array2d(dtype=wp.vec4)):
    """The normalized blended dual quaternion ``c_i = b_i / |real(b_i)|`` of vertex ``i``,
    ``b_i = sum_j s_ij w_ij q_j``, ``s_ij = sign(<real_j, real_pivot>)``.

    The pivot is slot 0, the influence of largest weight (influences are stored sorted); every
    other joint's dual quaternion is negated when its real part has a negative dot product with
    the pivot's (antipodality), so all lie on the pivot's hemisphere. The blended real part then
    has length >= the largest weight > 0: the normalization never divides by zero.
    """
    jj, ww = influence_group(i, 0, joint_indices, joint_weights)
    q0 = dq[jj[0], 0]
    br = ww[0] * q0
    bd = ww[0] * dq[jj[0], 1]
    for g in range(influence_groups(joint_indices)):
        if g > 0:
            jj, ww = influence_group(i, g, joint_indices, joint_weights)
        for c in range(4):
            w = ww[c]
            if (g > 0 or c > 0) and w != 0.0:
                j = jj[c]
                qr = dq[j, 0]
                if wp.dot(qr, q0) < 0.0:
                    w = -w
                br += w * qr
                bd += w * dq[j, 1]
    inv = 1.0 / wp.length(br)
    return br * inv, bd * inv


# ----------------------------------------------------------------------------------------------
# per-vertex skinning (n threads); each kernel is instantiated for every influence layout


@wp.kernel(enable_backward=False)
def lbs_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: Any,
    joint_weights: Any,
    rows: wp.array2d(dtype=wp.vec4),
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """p'_i = (sum_j w_ij M_j) [p_i, 1], blending the 3x4 rows of the influencing joints."""
    i = wp.tid()
    r0, r1, r2 = blend_rows(i, joint_indices, joint_weights, rows)
    points[i] = apply_rows(r0, r1, r2, rest[i])


@wp.kernel(enable_backward=False)
def lbs_normals_kernel(
    rest: wp.array(dtype=wp.vec3),
    rest_normals: wp.array(dtype=wp.vec3),
    joint_indices: Any,
    joint_weights: Any,
    rows: wp.array2d(dtype=wp.vec4),
    # outputs
    points: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
):
    """LBS of points, and normals by the cofactor ``det(A) A^{-T}`` of the blended 3x3 ``A``,
    renormalized (a zero result stays zero)."""
    i = wp.tid()
    r0, r1, r2 = blend_rows(i, joint_indices, joint_weights, rows)
    points[i] = apply_rows(r0, r1, r2, rest[i])
    C = cofactor3(wp.vec3(r0[0], r0[1], r0[2]), wp.vec3(r1[0], r1[1], r1[2]), wp.vec3(r2[0], r2[1], r2[2]))
    normals[i] = wp.normalize(C * rest_normals[i])


@wp.kernel(enable_backward=False)
def lbs_cpu_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: Any,
    joint_weights: Any,
    mats: wp.array(dtype=mat34),
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """:func:`lbs_kernel` with the joints as ``(J,)`` ``mat34`` (the CPU layout)."""
    i = wp.tid()
    p = rest[i]
    points[i] = blend_mat34(i, joint_indices, joint_weights, mats) * wp.vec4(p[0], p[1], p[2], 1.0)


@wp.kernel(enable_backward=False)
def lbs_normals_cpu_kernel(
    rest: wp.array(dtype=wp.vec3),
    rest_normals: wp.array(dtype=wp.vec3),
    joint_indices: Any,
    joint_weights: Any,
    mats: wp.array(dtype=mat34),
    # outputs
    points: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
):
    """:func:`lbs_normals_kernel` with the joints as ``(J,)`` ``mat34`` (the CPU layout)."""
    i = wp.tid()
    A = blend_mat34(i, joint_indices, joint_weights, mats)
    p = rest[i]
    points[i] = A * wp.vec4(p[0], p[1], p[2], 1.0)
    C = cofactor3(
        wp.vec3(A[0, 0], A[0, 1], A[0, 2]),
        wp.vec3(A[1, 0], A[1, 1], A[1, 2]),
        wp.vec3(A[2, 0], A[2, 1], A[2, 2]),
    )
    normals[i] = wp.normalize(C * rest_normals[i])


@wp.kernel(enable_backward=False)
def dqs_kernel(
    rest: wp.array(dtype=wp.vec3),
    joint_indices: Any,
    joint_weights: Any,
    dq: wp.array2d(dtype=wp.vec4),
    scale_rows: wp.array2d(dtype=wp.vec4),
    frame_scaled: wp.array(dtype=wp.int32),
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """p'_i = DQB_i( (sum_j w_ij S_j) p_i ): scale/shear blended linearly first (only in frames
    where some joint has one: ``frame_scaled[0] != 0``), then the normalized blended dual
    quaternion applied."""
    i = wp.tid()
    real, dual = dqs_frame(i, joint_indices, joint_weights, dq)
    p = rest[i]
    if frame_scaled[0] != 0:
        p = blend_scale(i, joint_indices, joint_weights, scale_rows) * p
    points[i] = quat_rotate_vec4(real, p) + dq_translation(real, dual)


@wp.kernel(enable_backward=False)
def dqs_normals_kernel(
    rest: wp.array(dtype=wp.vec3),
    rest_normals: wp.array(dtype=wp.vec3),
    joint_indices: Any,
    joint_weights: Any,
    dq: wp.array2d(dtype=wp.vec4),
    scale_rows: wp.array2d(dtype=wp.vec4),
    frame_scaled: wp.array(dtype=wp.int32),
    # outputs
    points: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
):
    """DQS of points; normals by the cofactor of the blended scale/shear (in frames with one),
    then the blended rotation, renormalized."""
    i = wp.tid()
    real, dual = dqs_frame(i, joint_indices, joint_weights, dq)
    p = rest[i]
    n = rest_normals[i]
    if frame_scaled[0] != 0:
        Sb = blend_scale(i, joint_indices, joint_weights, scale_rows)
        p = Sb * p
        n = cofactor3(Sb[0], Sb[1], Sb[2]) * n
    points[i] = quat_rotate_vec4(real, p) + dq_translation(real, dual)
    normals[i] = wp.normalize(quat_rotate_vec4(real, n))


LAYOUTS = {
    "scalar": {"joint_indices": wp.array2d(dtype=wp.int32), "joint_weights": wp.array2d(dtype=wp.float32)},
    "packed": {"joint_indices": wp.array2d(dtype=wp.vec4i), "joint_weights": wp.array2d(dtype=wp.vec4)},
    "vec4": {"joint_indices": wp.array(dtype=wp.vec4ui), "joint_weights": wp.array(dtype=wp.vec4)},
    "compressed": {"joint_indices": wp.array(dtype=wp.uint32), "joint_weights": wp.array(dtype=wp.vec2ui)},
}
# concrete instances, resolved once by the caller: VERTEX_KERNELS[(method, with_normals, layout)];
# method "lbs_cpu" is LBS on (J,) mat34 joints, the layout the CPU reads fastest
VERTEX_KERNELS = {}
for _name, _types in LAYOUTS.items():
    for _method, _normals, _kernel in (
        ("lbs", False, lbs_kernel),
        ("lbs", True, lbs_normals_kernel),
        ("lbs_cpu", False, lbs_cpu_kernel),
        ("lbs_cpu", True, lbs_normals_cpu_kernel),
        ("dqs", False, dqs_kernel),
        ("dqs", True, dqs_normals_kernel),
    ):
        VERTEX_KERNELS[(_method, _normals, _name)] = wp.overload(_kernel, _types)
