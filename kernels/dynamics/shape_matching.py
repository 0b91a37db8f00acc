"""Meshless shape matching kernels (Mueller et al. 2005): cluster fits, goals, integration.

One step is three launches:

1. ``cluster_moments_kernel``: one thread per chunk of a cluster's CSR segment of member
   particles (on CPU a chunk is the whole cluster) sums, in one pass, the weighted offsets and
   the moment matrix;
2. ``cluster_fit_kernel``: one thread per cluster adds its chunks, forms the centre of mass and
   ``A_pq``, takes the polar part and writes the cluster's goal transform (3x3; in quadratic
   mode the 3x9 folded with the rest frame into a 3x11, :func:`stored_transform`) and its
   updated plastic state;
3. ``particle_step_kernel``: one thread per particle walks its CSR segment of clusters, averages
   the goals, integrates (symplectic Euler, as the paper) and resolves collisions. Each thread
   reads and writes only its own particle, so it may run in place (``positions_in is
   positions_out``). No atomics: results are deterministic.

Each kernel is written once for every mode: the cluster shape (:class:`AffineClusters` for the
rigid and linear modes, :class:`QuadraticClusters` for the quadratic one) selects the overloads
of :func:`rest_coordinates`, :func:`linear_block` and :func:`goal_transform`, as the skinning
kernels select their influence layout; :data:`SHAPE_MATCHING_KERNELS` holds the instances.

Conventions: every cluster ``c`` has weights ``w_i = m_i / n_i`` (a particle's mass shared
equally by the ``n_i`` clusters holding it), rest centre ``c0 = sum w_i x0_i / sum w_i`` and
rest offsets ``q_i = x0_i - c0``. Quaternions are ``(x, y, z, w)``.
"""

from typing import Any

import warp as wp

from ..math import polar_rotation

vec9 = wp.types.vector(length=9, dtype=wp.float32)
mat39 = wp.types.matrix(shape=(3, 9), dtype=wp.float32)
mat99 = wp.types.matrix(shape=(9, 9), dtype=wp.float32)
vec10 = wp.types.vector(length=10, dtype=wp.float32)
mat311 = wp.types.matrix(shape=(3, 11), dtype=wp.float32)

# linear mode: a cluster whose fitted A has det(A) at or below this (compressed below a tenth of
# its volume, flattened or inverted) falls back to its rotation; dividing by det^(1/3) there would
# blow the goal up (the paper's normalization is undefined for det <= 0)
LINEAR_DET_MIN = 0.1

COLLIDER_PLANE = 0
COLLIDER_SPHERE = 1
COLLIDER_BOX = 2


@wp.struct
class Colliders:
    """Static obstacles, one entry per collider (arrays of length >= 1, ``count`` used).

    kind: 0 plane, 1 sphere, 2 box. center: plane point, sphere or box centre. axis: plane unit
    normal, box half extents. radius: sphere radius. rotation: box orientation (x, y, z, w).
    """

    kind: wp.array(dtype=wp.int32)
    center: wp.array(dtype=wp.vec3)
    axis: wp.array(dtype=wp.vec3)
    radius: wp.array(dtype=wp.float32)
    rotation: wp.array(dtype=wp.quat)
    friction: wp.array(dtype=wp.float32)
    restitution: wp.array(dtype=wp.float32)
    count: wp.int32


@wp.func
def quadratic_coordinates(
    q: wp.vec3, square_mean: wp.vec3, cross_mean: wp.vec3, inverse_scale: float
) -> vec9:
    """``q~ = [qx, qy, qz, (qx^2, qy^2, qz^2, qx qy, qy qz, qz qx) - their cluster mean) / s]``.

    Centring the quadratic monomials (weighted mean zero over the cluster) keeps the goals'
    centre of mass on the particles' and makes quadratic fields exactly representable; dividing
    by the cluster's RMS radius ``s`` keeps the 9x9 moment matrix well scaled in float32.
    """
    r = vec9()
    r[0] = q[0]
    r[1] = q[1]
    r[2] = q[2]
    r[3] = (q[0] * q[0] - square_mean[0]) * inverse_scale
    r[4] = (q[1] * q[1] - square_mean[1]) * inverse_scale
    r[5] = (q[2] * q[2] - square_mean[2]) * inverse_scale
    r[6] = (q[0] * q[1] - cross_mean[0]) * inverse_scale
    r[7] = (q[1] * q[2] - cross_mean[1]) * inverse_scale
    r[8] = (q[2] * q[0] - cross_mean[2]) * inverse_scale
    return r


@wp.func
def spectral_norm(M: wp.mat33) -> float:
    """Largest singular value."""
    U = wp.mat33()
    sigma = wp.vec3()
    V = wp.mat33()
    wp.svd3(M, U, sigma, V)
    return wp.max(wp.max(wp.abs(sigma[0]), wp.abs(sigma[1])), wp.abs(sigma[2]))


@wp.func
def plastic_update(
    A: wp.mat33, Sp: wp.mat33, plastic_yield: float, creep_dt: float, plastic_max: float
) -> wp.mat33:
    """One step of the paper's plasticity for a cluster whose linear fit (against its plastic
    rest shape ``S_p q``) is ``A = R S`` (polar decomposition, ``S`` symmetric).

    if ||S - I||_2 > c_yield:  S_p <- [I + h c_creep (S - I)] S_p
                               if ||S_p - I||_2 > c_max:  S_p <- I + c_max (S_p - I) / ||S_p - I||_2
                               S_p <- S_p / det(S_p)^(1/3)
    An inverted or flat cluster (det A <= 0) keeps its state.
    """
    if wp.determinant(A) <= 0.0:
        return Sp
    R = polar_rotation(A)
    S = wp.transpose(R) * A
    identity = wp.identity(n=3, dtype=float)
    E = 0.5 * (S + wp.transpose(S)) - identity
    if spectral_norm(E) <= plastic_yield:
        return Sp
    result = (identity + creep_dt * E) * Sp
    D = result - identity
    norm = spectral_norm(D)
    if norm > plastic_max:
        result = identity + D * (plastic_max / norm)
    det = wp.determinant(result)
    if det > 0.0:
        result = result * wp.pow(det, -1.0 / 3.0)
    return result


# ------------------------------------------------------------------------------ cluster shapes
# The moment, fit, step and goal kernels are written once against the overloaded accessors
# below, one overload per cluster shape type (the rest coordinates a goal transform acts on);
# `wp.overload` instantiates each kernel per type (SHAPE_MATCHING_KERNELS at the end).
#   AffineClusters:    rigid and linear modes, q = x0 - c0 (3 coordinates), 3x3 transforms;
#   QuadraticClusters: quadratic mode, q~ (9 coordinates, quadratic_coordinates), 3x9 transforms.


@wp.struct
class AffineClusters:
    """Rigid and linear clusters: rest centres ``c0`` and the mode (``linear``: 1 linear, 0 rigid)."""

    rest_centers: wp.array(dtype=wp.vec3)
    linear: wp.int32


@wp.struct
class QuadraticClusters:
    """Quadratic clusters: per cluster its rest frame, one ``vec10`` read in one load,
    ``(c0, mean (qx^2, qy^2, qz^2), mean (qx qy, qy qz, qz qx), 1 / s)`` (see
    :func:`quadratic_coordinates`), and the pseudo-inverse of the 9x9 moment matrix ``A~_qq``."""

    rest_frames: wp.array(dtype=vec10)
    aqq_inverse: wp.array(dtype=mat99)


@wp.func
def rest_coordinates(clusters: AffineClusters, c: int, x0: wp.vec3) -> wp.vec3:
    """``q = x0 - c0``: the rest offset of a particle at ``x0`` in cluster ``c``."""
    return x0 - clusters.rest_centers[c]


@wp.func
def rest_coordinates(clusters: QuadraticClusters, c: int, x0: wp.vec3) -> vec9:
    """``q~`` of a particle at ``x0`` in cluster ``c`` (:func:`quadratic_coordinates`)."""
    f = clusters.rest_frames[c]
    return quadratic_coordinates(
        x0 - wp.vec3(f[0], f[1], f[2]), wp.vec3(f[3], f[4], f[5]), wp.vec3(f[6], f[7], f[8]), f[9]
    )


@wp.func
def linear_block(apq: wp.mat33) -> wp.mat33:
    """The 3x3 linear part ``A_pq`` of a cluster's moment matrix (all of it for affine clusters)."""
    return apq


@wp.func
def linear_block(apq: mat39) -> wp.mat33:
    """The first three columns of the 3x9 ``A~_pq``: the linear ``A_pq``."""
    A = wp.mat33()
    for r in range(3):
        for t in range(3):
            A[r, t] = apq[r, t]
    return A


@wp.func
def goal_transform(
    clusters: AffineClusters,
    c: int,
    apq: wp.mat33,
    rigid: wp.mat33,
    aqq_inverse: wp.array(dtype=wp.mat33),
    beta: float,
) -> wp.mat33:
    """Rigid: ``G = R S_p``. Linear: ``A = A_pq A_qq^-1``, ``G = beta A / det(A)^(1/3) + (1 - beta) R S_p``
    (``A`` against the plastic rest ``S_p q`` is ``A S_p^-1`` and has the same determinant since
    det S_p = 1, so its normalized goal transform ``beta A' S_p`` is ``beta A / det(A)^(1/3)``);
    a cluster with det(A) <= LINEAR_DET_MIN keeps ``R S_p``."""
    # one return at the end: returns from inside the branches made the fit kernel slower on the CPU
    G = rigid
    if clusters.linear != 0:
        A = apq * aqq_inverse[c]
        d = wp.determinant(A)
        if d > LINEAR_DET_MIN:
            G = beta * (A * wp.pow(d, -1.0 / 3.0)) + (1.0 - beta) * rigid
    return G


@wp.func
def goal_transform(
    clusters: QuadraticClusters,
    c: int,
    apq: mat39,
    rigid: wp.mat33,
    aqq_inverse: wp.array(dtype=wp.mat33),
    beta: float,
) -> mat39:
    """``M = beta A~ + (1 - beta) [R S_p 0 0]``, ``A~ = A~_pq A~_qq^-1`` (3x9).

    The fitted ``A~ q~`` does not change when the rest shape is replaced by its plastic image
    (a linear re-parameterization of q~), so plasticity acts through the rigid part only."""
    G = beta * (apq * clusters.aqq_inverse[c])
    for r in range(3):
        for t in range(3):
            G[r, t] = G[r, t] + (1.0 - beta) * rigid[r, t]
    return G


@wp.func
def stored_transform(clusters: AffineClusters, c: int, cm: wp.vec3, G: wp.mat33) -> wp.mat33:
    """What the step's goal gather reads of an affine cluster besides its centre: ``G`` itself."""
    return G


@wp.func
def stored_transform(clusters: QuadraticClusters, c: int, cm: wp.vec3, G: mat39) -> mat311:
    """A quadratic cluster's goal map folded into one 3x11 ``F = [c0 | t | H]`` (132 bytes, one
    read per membership in the gather instead of 160 from three arrays):

        g(x0) = x_cm + G q~ = t + H m(q),   q = x0 - c0,
        m(q) = (qx, qy, qz, qx^2, qy^2, qz^2, qx qy, qy qz, qz qx)

    with ``H = [G_lin | G_quad / s]`` and ``t = x_cm - G_quad mu / s`` (``mu`` the monomials'
    cluster means, ``1 / s`` the inverse RMS radius of :func:`quadratic_coordinates`)."""
    f = clusters.rest_frames[c]
    inv_s = f[9]
    F = mat311()
    t = wp.vec3(cm[0], cm[1], cm[2])
    for r in range(3):
        F[r, 0] = f[r]
        for k in range(3):
            F[r, 2 + k] = G[r, k]
        for k in range(3, 9):
            h = G[r, k] * inv_s
            F[r, 2 + k] = h
            t[r] = t[r] - h * f[k]  # f[3..8]: the means of the six quadratic monomials
    for r in range(3):
        F[r, 1] = t[r]
    return F


@wp.func
def cluster_goal(
    clusters: AffineClusters,
    c: int,
    x0: wp.vec3,
    cluster_centers: wp.array(dtype=wp.vec3),
    cluster_transforms: wp.array(dtype=wp.mat33),
) -> wp.vec3:
    """``x_cm + G (x0 - c0)``: cluster ``c``'s goal for the particle at rest position ``x0``."""
    return cluster_centers[c] + cluster_transforms[c] * (x0 - clusters.rest_centers[c])


@wp.func
def cluster_goal(
    clusters: QuadraticClusters,
    c: int,
    x0: wp.vec3,
    cluster_centers: wp.array(dtype=wp.vec3),
    cluster_transforms: wp.array(dtype=mat311),
) -> wp.vec3:
    """``t + H m(x0 - c0)`` from the folded frame of :func:`stored_transform` (the centre is in
    ``t``: ``cluster_centers`` is not read)."""
    F = cluster_transforms[c]
    q = x0 - wp.vec3(F[0, 0], F[1, 0], F[2, 0])
    m = vec9(q[0], q[1], q[2], q[0] * q[0], q[1] * q[1], q[2] * q[2], q[0] * q[1], q[1] * q[2], q[2] * q[0])
    g = wp.vec3(F[0, 1], F[1, 1], F[2, 1])
    for k in range(9):
        g += wp.vec3(F[0, 2 + k], F[1, 2 + k], F[2, 2 + k]) * m[k]
    return g


# ------------------------------------------------------------------------------ cluster fits
@wp.kernel(enable_backward=False)
def cluster_moments_kernel(
    positions: wp.array(dtype=wp.vec3),
    rest_positions: wp.array(dtype=wp.vec3),
    particle_share: wp.array(dtype=wp.float32),
    member_offsets: wp.array(dtype=wp.int32),
    members: wp.array(dtype=wp.int32),
    chunk_offsets: wp.array(dtype=wp.int32),
    chunk_clusters: wp.array(dtype=wp.int32),
    clusters: Any,
    # outputs
    chunk_sums: wp.array(dtype=wp.vec3),
    chunk_moments: Any,
    chunk_rest_sums: Any,
):
    """One pass over a chunk of a cluster's members (a whole cluster unless it was split):

    s = sum w_i d_i,   M = sum w_i d_i q_i^T,   Q = sum w_i q_i,   d_i = x_i - x_ref

    with ``q_i`` the rest coordinates (:func:`rest_coordinates`: 3 affine, 9 quadratic, so M is
    3x3 or 3x9) and ``x_ref`` the cluster's first member (float32 accuracy independent of the
    distance to the origin). ``Q`` is zero in exact arithmetic; carrying its float32 value makes
    ``A_pq = M - (x_cm - x_ref) Q^T`` exact to round-off.
    """
    k = wp.tid()
    c = chunk_clusters[k]
    ref = positions[members[member_offsets[c]]]
    s = wp.vec3()
    M = chunk_moments.dtype()
    Q = chunk_rest_sums.dtype()
    for j in range(chunk_offsets[k], chunk_offsets[k + 1]):
        i = members[j]
        w = particle_share[i]
        d = w * (positions[i] - ref)
        q = rest_coordinates(clusters, c, rest_positions[i])
        s += d
        M += wp.outer(d, q)
        Q += w * q
    chunk_sums[k] = s
    chunk_moments[k] = M
    chunk_rest_sums[k] = Q


@wp.kernel(enable_backward=False)
def cluster_fit_kernel(
    positions: wp.array(dtype=wp.vec3),
    member_offsets: wp.array(dtype=wp.int32),
    members: wp.array(dtype=wp.int32),
    cluster_chunk_offsets: wp.array(dtype=wp.int32),
    chunk_sums: wp.array(dtype=wp.vec3),
    chunk_moments: Any,
    chunk_rest_sums: Any,
    cluster_inverse_masses: wp.array(dtype=wp.float32),
    cluster_aqq_inverse: wp.array(dtype=wp.mat33),
    cluster_full_rank: wp.array(dtype=wp.int32),
    plastic_in: wp.array(dtype=wp.mat33),
    clusters: Any,
    beta: float,
    plastic: int,
    plastic_yield: float,
    creep_dt: float,
    plastic_max: float,
    # outputs
    cluster_centers: wp.array(dtype=wp.vec3),
    cluster_transforms: Any,
    plastic_out: wp.array(dtype=wp.mat33),
):
    """Fit of one cluster from its chunk moments: goal transform ``G`` with ``g_i = x_cm + G q_i``
    (:func:`goal_transform`: 3x3 rigid / linear, 3x9 quadratic) and the updated plastic state.

    x_cm = x_ref + s / W;  A_pq = sum w_i (x_i - x_cm) q_i^T = M - (x_cm - x_ref) Q^T
    R = polar(A S_p^T) with A the linear block of A_pq (:func:`linear_block`)
    plasticity (:func:`plastic_update`) from the linear fit ``A A_qq^-1`` against ``S_p q``.
    """
    c = wp.tid()
    s = wp.vec3()
    M = chunk_moments.dtype()
    Q = chunk_rest_sums.dtype()
    for k in range(cluster_chunk_offsets[c], cluster_chunk_offsets[c + 1]):
        s += chunk_sums[k]
        M += chunk_moments[k]
        Q += chunk_rest_sums[k]
    dcm = s * cluster_inverse_masses[c]
    cm = positions[members[member_offsets[c]]] + dcm
    apq = M - wp.outer(dcm, Q)
    apq3 = linear_block(apq)
    Sp = plastic_in[c]
    R = polar_rotation(apq3 * wp.transpose(Sp))
    G = goal_transform(clusters, c, apq, R * Sp, cluster_aqq_inverse, beta)
    if plastic != 0 and cluster_full_rank[c] != 0:
        A = apq3 * cluster_aqq_inverse[c]
        Sp = plastic_update(A * wp.inverse(Sp), Sp, plastic_yield, creep_dt, plastic_max)
    cluster_centers[c] = cm
    cluster_transforms[c] = stored_transform(clusters, c, cm, G)
    plastic_out[c] = Sp


@wp.func
def particle_goal(
    i: int,
    x: wp.vec3,
    rest_positions: wp.array(dtype=wp.vec3),
    particle_offsets: wp.array(dtype=wp.int32),
    particle_clusters: wp.array(dtype=wp.int32),
    clusters: Any,
    cluster_centers: wp.array(dtype=wp.vec3),
    cluster_transforms: Any,
) -> wp.vec3:
    """Mean over the particle's clusters of ``x_cm + G q``; ``x`` itself when it has none."""
    start = particle_offsets[i]
    end = particle_offsets[i + 1]
    if end == start:
        return x
    x0 = rest_positions[i]
    g = wp.vec3()
    for k in range(start, end):
        g += cluster_goal(clusters, particle_clusters[k], x0, cluster_centers, cluster_transforms)
    return g / float(end - start)


@wp.func
def collider_contact(colliders: Colliders, k: int, x: wp.vec3) -> wp.vec4:
    """``(n, phi)``: outward unit normal and signed distance of ``x`` to collider ``k``
    (negative inside the obstacle; a plane's solid side is behind its normal)."""
    kind = colliders.kind[k]
    center = colliders.center[k]
    if kind == COLLIDER_PLANE:
        n = colliders.axis[k]
        return wp.vec4(n[0], n[1], n[2], wp.dot(x - center, n))
    if kind == COLLIDER_SPHERE:
        d = x - center
        length = wp.length(d)
        n = wp.vec3(0.0, 1.0, 0.0)
        if length > 0.0:
            n = d / length
        return wp.vec4(n[0], n[1], n[2], length - colliders.radius[k])
    # box: signed distance to the nearest face when inside; outside, a positive bound
    rot = colliders.rotation[k]
    half = colliders.axis[k]
    local = wp.quat_rotate_inv(rot, x - center)
    best = -1.0e30
    axis = 0
    for a in range(3):
        da = wp.abs(local[a]) - half[a]
        if da > best:
            best = da
            axis = a
    nl = wp.vec3()
    if local[axis] >= 0.0:
        nl[axis] = 1.0
    else:
        nl[axis] = -1.0
    n = wp.quat_rotate(rot, nl)
    return wp.vec4(n[0], n[1], n[2], best)


@wp.func
def advance_particle(
    i: int,
    x: wp.vec3,
    v: wp.vec3,
    g: wp.vec3,
    force: wp.vec3,
    inverse_mass: float,
    kinematic: wp.array(dtype=wp.int32),
    kinematic_targets: wp.array(dtype=wp.vec3),
    colliders: Colliders,
    gravity: wp.vec3,
    alpha: float,
    dt: float,
    damping_factor: float,
) -> wp.spatial_vector:
    """The paper's integration plus damping and collisions; returns ``(x_new, v_new)`` packed.

    v <- [v + alpha (g - x) / h + h (gravity + f / m)] / (1 + h damping);  x <- x + h v
    then for each collider the particle penetrates: x is projected onto its surface, the normal
    velocity into the obstacle is reflected with the restitution, and the tangential velocity
    loses mu times the normal velocity change (Coulomb friction, clamped at zero).
    Kinematic particles move to their target: x = target, v = (target - x) / h.
    """
    if kinematic[i] != 0:
        target = kinematic_targets[i]
        vk = (target - x) / dt
        return wp.spatial_vector(target, vk)
    vn_ = (v + alpha * (g - x) / dt + dt * (gravity + force * inverse_mass)) * damping_factor
    xn = x + dt * vn_
    for k in range(colliders.count):
        contact = collider_contact(colliders, k, xn)
        phi = contact[3]
        if phi < 0.0:
            n = wp.vec3(contact[0], contact[1], contact[2])
            xn = xn - phi * n
            vn = wp.dot(vn_, n)
            if vn < 0.0:
                e = colliders.restitution[k]
                vt = vn_ - vn * n
                vt_length = wp.length(vt)
                if vt_length > 0.0:
                    vt = vt * wp.max(0.0, 1.0 - colliders.friction[k] * (1.0 + e) * (-vn) / vt_length)
                vn_ = vt - e * vn * n
    return wp.spatial_vector(xn, vn_)


@wp.kernel(enable_backward=False)
def particle_step_kernel(
    positions_in: wp.array(dtype=wp.vec3),
    velocities_in: wp.array(dtype=wp.vec3),
    forces: wp.array(dtype=wp.vec3),
    inverse_masses: wp.array(dtype=wp.float32),
    rest_positions: wp.array(dtype=wp.vec3),
    particle_offsets: wp.array(dtype=wp.int32),
    particle_clusters: wp.array(dtype=wp.int32),
    clusters: Any,
    cluster_centers: wp.array(dtype=wp.vec3),
    cluster_transforms: Any,
    kinematic: wp.array(dtype=wp.int32),
    kinematic_targets: wp.array(dtype=wp.vec3),
    colliders: Colliders,
    gravity: wp.vec3,
    alpha: float,
    dt: float,
    damping_factor: float,
    # outputs
    positions_out: wp.array(dtype=wp.vec3),
    velocities_out: wp.array(dtype=wp.vec3),
):
    """Goal, integration and collisions of one particle."""
    i = wp.tid()
    x = positions_in[i]
    g = particle_goal(
        i,
        x,
        rest_positions,
        particle_offsets,
        particle_clusters,
        clusters,
        cluster_centers,
        cluster_transforms,
    )
    r = advance_particle(
        i,
        x,
        velocities_in[i],
        g,
        forces[i],
        inverse_masses[i],
        kinematic,
        kinematic_targets,
        colliders,
        gravity,
        alpha,
        dt,
        damping_factor,
    )
    positions_out[i] = wp.spatial_top(r)
    velocities_out[i] = wp.spatial_bottom(r)


@wp.kernel(enable_backward=False)
def goals_kernel(
    positions: wp.array(dtype=wp.vec3),
    rest_positions: wp.array(dtype=wp.vec3),
    particle_offsets: wp.array(dtype=wp.int32),
    particle_clusters: wp.array(dtype=wp.int32),
    clusters: Any,
    cluster_centers: wp.array(dtype=wp.vec3),
    cluster_transforms: Any,
    # outputs
    goals: wp.array(dtype=wp.vec3),
):
    """Goal positions alone."""
    i = wp.tid()
    goals[i] = particle_goal(
        i,
        positions[i],
        rest_positions,
        particle_offsets,
        particle_clusters,
        clusters,
        cluster_centers,
        cluster_transforms,
    )


# concrete instances, resolved once by the model: SHAPE_MATCHING_KERNELS[(kernel, shape)] with
# kernel "moments", "fit", "step" or "goals" and shape "affine" (rigid, linear) or "quadratic"
CLUSTER_SHAPES = {
    "affine": {
        "clusters": AffineClusters,
        "chunk_moments": wp.array(dtype=wp.mat33),
        "chunk_rest_sums": wp.array(dtype=wp.vec3),
        "cluster_transforms": wp.array(dtype=wp.mat33),
    },
    "quadratic": {
        "clusters": QuadraticClusters,
        "chunk_moments": wp.array(dtype=mat39),
        "chunk_rest_sums": wp.array(dtype=vec9),
        "cluster_transforms": wp.array(dtype=mat311),  # the folded goal frames (stored_transform)
    },
}
SHAPE_MATCHING_KERNELS = {}
for _shape, _types in CLUSTER_SHAPES.items():
    for _name, _kernel, _generic in (
        ("moments", cluster_moments_kernel, ("clusters", "chunk_moments", "chunk_rest_sums")),
        ("fit", cluster_fit_kernel, ("clusters", "chunk_moments", "chunk_rest_sums", "cluster_transforms")),
        ("step", particle_step_kernel, ("clusters", "cluster_transforms")),
        ("goals", goals_kernel, ("clusters", "cluster_transforms")),
    ):
        SHAPE_MATCHING_KERNELS[(_name, _shape)] = wp.overload(_kernel, {a: _types[a] for a in _generic})


@wp.kernel(enable_backward=False)
def embed_points_kernel(
    positions: wp.array(dtype=wp.vec3),
    corner_indices: wp.array(dtype=wp.int32, ndim=2),
    corner_weights: wp.array(dtype=wp.float32, ndim=2),
    # outputs
    points: wp.array(dtype=wp.vec3),
):
    """Embedded vertex = trilinear blend of its lattice cell's 8 corner particles."""
    v = wp.tid()
    p = wp.vec3()
    for k in range(8):
        p += corner_weights[v, k] * positions[corner_indices[v, k]]
    points[v] = p


@wp.kernel(enable_backward=False)
def winding_inside_kernel(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    max_dist: float,
    # outputs
    inside: wp.array(dtype=wp.int32),
):
    """1 where the mesh's generalized winding number at the point exceeds 1/2."""
    i = wp.tid()
    query = wp.mesh_query_point_sign_winding_number(mesh, points[i], max_dist)
    inside[i] = 0
    if query.result:
        if query.sign < 0.0:
            inside[i] = 1


@wp.kernel(enable_backward=False)
def scatter_kinematic_kernel(
    indices: wp.array(dtype=wp.int32),
    targets: wp.array(dtype=wp.vec3),
    flag: int,
    # outputs
    kinematic: wp.array(dtype=wp.int32),
    kinematic_targets: wp.array(dtype=wp.vec3),
):
    """Set ``kinematic[indices[t]] = flag`` and, when making particles kinematic, their targets."""
    t = wp.tid()
    i = indices[t]
    kinematic[i] = flag
    if flag != 0:
        kinematic_targets[i] = targets[t]
