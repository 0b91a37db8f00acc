"""Meshless deformation by shape matching (Mueller et al. 2005) as a Warp simulation loop.

A :class:`ShapeMatching` model holds the static data (rest positions, masses, clusters and
everything precomputed from them, parameters, colliders); a :class:`ShapeMatchingState` holds
what changes (positions, velocities, external forces, per-cluster plastic state);
``model.step(state_in, state_out, dt)`` advances one step without allocating (in place when
both are the same object).

The method, per step of length ``h``, for every cluster ``c`` with member weights ``w_i``:

    x_cm = sum w_i x_i / sum w_i,   p_i = x_i - x_cm,   q_i = x0_i - x0_cm
    A_pq = sum w_i p_i q_i^T,       R = polar part of A_pq (reflection removed)
    rigid:      g_i^c = R q_i + x_cm
    linear:     A = A_pq A_qq^-1 / det(.)^(1/3),  g_i^c = (beta A + (1 - beta) R) q_i + x_cm
    quadratic:  A~ = A~_pq A~_qq^-1 (3x9),         g_i^c = (beta A~ + (1 - beta) [R 0 0]) q~_i + x_cm

then for every particle ``g_i`` is the mean of ``g_i^c`` over its clusters and

    v_i <- v_i + alpha (g_i - x_i) / h + h f_ext,i / m_i,     x_i <- x_i + h v_i

(the paper's integration), followed by damping and collision handling.

Clusters overlap: a particle in ``n_i`` clusters gives each a share ``w_i = m_i / n_i`` of its
mass (as in lattice shape matching), so its goal, the mean over its clusters, is the mass-
weighted mean, and the goals keep the total momentum: sum_i m_i (g_i - x_i) = 0.

Choices beyond the paper, each documented where it acts:

* quadratic mode centres the quadratic monomials of ``q~`` on the cluster (their weighted mean
  is subtracted) and scales them by the cluster's RMS radius. The fitted goals then keep the
  centre of mass (momentum is conserved) and any quadratic deformation field is reproduced
  exactly; the paper's uncentred ``q~`` does neither. The scaling changes nothing but float32
  conditioning.
* plasticity (per cluster, as the paper: yield, creep, maximum, volume-preserving state ``S_p``
  replacing the rest offsets ``q`` by ``S_p q``) is applied through closed forms, so nothing is
  refactorized per step: ``A`` against the plastic rest shape is ``A S_p^-1``.
* linear mode falls back to the rotation for a cluster whose fit has det(A) <= 0.1 (squashed
  below a tenth of its volume, flat or inverted), where ``A / det(A)^(1/3)`` would blow the goal
  up or is undefined.
* moment matrices that a cluster's points barely span (relative eigenvalue below 1e-3 for
  ``A_qq``, 1e-5 for the scaled ``A~_qq``) are pseudo-inverted: the goals at those points are
  what the points determine, and float32 noise is not amplified.

References:
    M. Mueller, B. Heidelberger, M. Teschner, M. Gross. Meshless deformations based on shape
    matching. ACM Transactions on Graphics 24(3) (SIGGRAPH 2005), 471-478.

    A. R. Rivers, D. L. James. FastLSM: fast lattice shape matching for robust real-time
    deformation. ACM Transactions on Graphics 26(3) (SIGGRAPH 2007), 82.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core import validate as V
from .clusters import ClusterSet, lattice_clusters
from .colliders import Box, Plane, Sphere
from .embedding import LatticeEmbedding, fill_mesh

__all__ = ["ShapeMatching", "ShapeMatchingState", "StepGraph", "MODES"]

MODES = ("rigid", "linear", "quadratic")
# relative eigenvalue below which a direction of a cluster's moment matrix is dropped (its points
# do not determine it well enough for float32): A_qq (3x3) and the scaled A~_qq (9x9)
_RANK_TOLERANCE = 1.0e-3
_RANK_TOLERANCE_QUADRATIC = 1.0e-5
_FLOAT32_MIN_MASS = 1.0 / float(np.finfo(np.float32).max)  # smallest mass whose inverse is finite in float32
_CHUNK = 400_000  # memberships per vectorized precompute chunk (bounds host memory)


def _index_list(x: Any) -> Any:
    """``x`` as a 1-d index array for ``V.index_array`` (a single index becomes a list of one)."""
    return x if V.is_warp_array(x) else np.atleast_1d(np.asarray(x))


# ------------------------------------------------------------------------------ state
class ShapeMatchingState:
    """The changing part of a shape-matching simulation, on the model's device.

    Attributes:
        positions: ``wp.array(dtype=wp.vec3)``, shape ``(n,)``: particle positions, in the rest
            positions' length unit ``L``.
        velocities: ``wp.array(dtype=wp.vec3)``, shape ``(n,)``: particle velocities, ``L / s``.
        forces: ``wp.array(dtype=wp.vec3)``, shape ``(n,)``: external forces besides gravity,
            ``M L / s^2`` (``M`` the masses' unit); applied every step as ``h f / m`` and kept
            (zero unless you set them).
        plastic: ``wp.array(dtype=wp.mat33)``, shape ``(C,)``: each cluster's plastic deformation
            state ``S_p`` (det 1; identity until the cluster yields).
    """

    def __init__(self, positions: Any, velocities: Any, forces: Any, plastic: Any):
        self.positions = positions
        self.velocities = velocities
        self.forces = forces
        self.plastic = plastic

    @property
    def particle_count(self) -> int:
        return self.positions.shape[0]

    def assign(self, other: ShapeMatchingState) -> None:
        """Copy ``other``'s arrays into this state (device to device, no allocation)."""
        import warp as wp

        for name in ("positions", "velocities", "forces", "plastic"):
            a, b = getattr(self, name), getattr(other, name)
            if a.shape != b.shape:
                raise ValueError(
                    f"cannot assign a state with {name} of shape {b.shape} to one of shape {a.shape}"
                )
            wp.copy(a, b)


class StepGraph:
    """``steps`` captured steps of one state, replayed by :meth:`launch` (CUDA graph; on CPU
    Warp's experimental CPU graph). The time step and arrays are those captured."""

    def __init__(self, graph: Any, device: Any, steps: int, dt: float):
        self.graph = graph
        self.device = device
        self.steps = steps
        self.dt = dt

    def launch(self, repeat: int = 1) -> None:
        """Replay the captured steps ``repeat`` times (``repeat * steps`` steps in all)."""
        import warp as wp

        for _ in range(V.positive_int("repeat", repeat)):
            wp.capture_launch(self.graph)

    __call__ = launch


# ------------------------------------------------------------------------------ model
class ShapeMatching:
    """Meshless shape-matching model (Mueller et al. 2005) with clusters, plasticity and colliders.

    Args:
        rest_positions: ``(n, 3)`` particle rest positions, finite, in a length unit ``L``.
        masses: ``(n,)`` positive particle masses (default all 1).
        clusters: ``None`` (one cluster of all particles, the paper's basic method),
            ``"lattice"`` (overlapping clusters of a regular grid's neighbourhoods, see
            :func:`lattice_clusters`, with ``cluster_spacing``, ``cluster_width``,
            ``cluster_stride``), a :class:`ClusterSet`, or a sequence of particle-index
            sequences (clusters may overlap; no cluster may be empty or repeat an index).
            Particles in no cluster have goal ``x`` (they fly free).
        mode: ``"rigid"``, ``"linear"`` or ``"quadratic"``.
        alpha: stiffness in (0, 1]: the fraction of the way to the goal covered per step.
        beta: in [0, 1]: blend of the linear / quadratic fit with the rotation (ignored in rigid
            mode).
        gravity: ``(3,)`` acceleration, ``L / s^2``.
        damping: velocity damping rate (1/s, >= 0): after each update ``v <- v / (1 + h damping)``
            (implicit, so any ``h`` is stable).
        cluster_spacing, cluster_width, cluster_stride: lattice parameters for
            ``clusters="lattice"`` (spacing defaults to the largest bounding-box extent / 8).
        plastic_yield: ``c_yield``: plasticity is on when given; a cluster yields when its
            elastic strain ``||S - I||_2`` (``A = R S`` the polar decomposition of its linear fit)
            exceeds it.
        plastic_creep: ``c_creep`` (1/s): rate at which the plastic state follows the strain;
            ``h c_creep`` is clamped to 1.
        plastic_max: ``c_max``: bound on ``||S_p - I||_2`` (default unbounded).
        colliders: sequence of :class:`Plane`, :class:`Sphere`, :class:`Box`.
        ground: height of a ground plane with normal +Y (shorthand for one more :class:`Plane`).
        friction: default Coulomb friction coefficient of colliders (>= 0).
        restitution: default restitution of colliders, in [0, 1].
        pinned: indices of particles held at their rest positions (kinematic).
        chunk_size: clusters with more members are reduced by several threads, one per chunk of
            ``chunk_size`` members (partial sums added in a fixed order: still deterministic).
            Default: no splitting on CPU (one thread per cluster is fastest there), 256 on CUDA
            (so a few huge clusters still fill the GPU).
        device: Warp device (``None`` for Warp's default).

    Raises:
        ValueError: bad shapes, NaN, non-positive masses, empty clusters, indices out of range,
            ``alpha`` outside (0, 1], ``beta`` outside [0, 1], unknown mode.
        TypeError: wrong kinds of arguments.

    Example::

        model = ShapeMatching(points, clusters="lattice", mode="linear", beta=0.5, ground=0.0)
        state = model.state()
        for _ in range(100):
            model.step(state, state, 1.0 / 240.0)

    References:
        M. Mueller, B. Heidelberger, M. Teschner, M. Gross. Meshless deformations based on shape
        matching. ACM Transactions on Graphics 24(3) (SIGGRAPH 2005), 471-478.

        A. R. Rivers, D. L. James. FastLSM: fast lattice shape matching for robust real-time
        deformation. ACM Transactions on Graphics 26(3) (SIGGRAPH 2007), 82.
    """

    def __init__(
        self,
        rest_positions: Any,
        *,
        masses: Any = None,
        clusters: Any = None,
        mode: str = "rigid",
        alpha: float = 1.0,
        beta: float = 0.0,
        gravity: Any = (0.0, -9.81, 0.0),
        damping: float = 0.0,
        cluster_spacing: float | None = None,
        cluster_width: int = 1,
        cluster_stride: int = 1,
        plastic_yield: float | None = None,
        plastic_creep: float = 0.0,
        plastic_max: float | None = None,
        colliders: Sequence[Any] = (),
        ground: float | None = None,
        friction: float = 0.5,
        restitution: float = 0.0,
        pinned: Any = None,
        chunk_size: int | None = None,
        embedding: LatticeEmbedding | None = None,
        device: Any = None,
    ):
        from ..core.device import get_device

        self.device = get_device(device)
        rest = V.points_array("rest_positions", rest_positions)
        n = len(rest)
        if np.abs(rest).max() >= np.finfo(np.float32).max:
            raise ValueError(
                f"rest_positions holds values too large for float32 (max |x| = {np.abs(rest).max():.3g})"
            )
        self.rest_positions = rest
        if masses is None:
            m = np.ones(n)
        else:
            m = V.float_array("masses", masses, (n,))
            bad = np.flatnonzero(m <= 0.0)
            if len(bad):
                raise ValueError(
                    f"masses must be positive, but masses[{int(bad[0])}] = {m[bad[0]]} ({len(bad)} non-positive)"
                )
            tiny = np.flatnonzero(m < _FLOAT32_MIN_MASS)
            if len(tiny):  # 1 / m would overflow float32, and inf * 0 makes NaN in the step
                raise ValueError(
                    f"masses must be at least {_FLOAT32_MIN_MASS:.3g} (1 / m must fit in float32), "
                    f"but masses[{int(tiny[0])}] = {m[tiny[0]]}"
                )
        self.masses = m
        self._mode = V.choice("mode", mode, MODES)
        self.alpha = alpha
        self.beta = beta
        self.gravity = gravity
        self.damping = damping

        # clusters
        if clusters is None:
            cset = ClusterSet(np.array([0, n]), np.arange(n))
        elif isinstance(clusters, str):
            V.choice("clusters", clusters, ("lattice",))
            if cluster_spacing is None:
                extent = float((rest.max(axis=0) - rest.min(axis=0)).max())
                cluster_spacing = extent / 8.0 if extent > 0 else 1.0
            cset = lattice_clusters(rest, cluster_spacing, width=cluster_width, stride=cluster_stride)
        elif isinstance(clusters, ClusterSet):
            cset = clusters
        else:
            if V.is_warp_array(clusters) or isinstance(clusters, np.ndarray) and clusters.ndim != 2:
                raise TypeError(
                    "clusters must be None, 'lattice', a ClusterSet or a sequence of index sequences"
                )
            try:
                cset = ClusterSet.from_lists(list(clusters))
            except TypeError as exc:
                if "clusters[" in str(exc):
                    raise
                raise TypeError(
                    f"clusters must be None, 'lattice', a ClusterSet or a sequence of index sequences, got {type(clusters).__name__}"
                ) from None
        cset.validate(n)
        self.clusters = cset

        # plasticity
        self.plasticity = plastic_yield is not None
        self.plastic_yield = (
            0.0 if plastic_yield is None else V.nonnegative_float("plastic_yield", plastic_yield)
        )
        self.plastic_creep = V.nonnegative_float("plastic_creep", plastic_creep)
        self.plastic_max = (
            math.inf if plastic_max is None else V.nonnegative_float("plastic_max", plastic_max)
        )

        # colliders
        self.friction = V.nonnegative_float("friction", friction)
        self.restitution = V.unit_interval("restitution", restitution)
        cols = list(colliders) if colliders is not None else []
        for k, col in enumerate(cols):
            if not isinstance(col, (Plane, Sphere, Box)):
                raise TypeError(f"colliders[{k}] must be a Plane, Sphere or Box, got {type(col).__name__}")
        if ground is not None:
            if isinstance(ground, bool) or not isinstance(ground, (int, float, np.floating, np.integer)):
                raise TypeError(
                    f"ground must be a number (the height of the ground plane) or None, got {type(ground).__name__}"
                )
            g = float(V.float_array("ground", [ground], (1,))[0])
            cols.append(Plane(point=(0.0, g, 0.0), normal=(0.0, 1.0, 0.0)))
        self.colliders = tuple(cols)

        kinematic = np.zeros(n, dtype=np.int32)
        if pinned is not None:
            idx = V.index_array(
                "pinned",
                _index_list(pinned),
                (None,),
                upper=n,
                upper_name=f"there are {n} particles",
                allow_empty=True,
            )
            kinematic[idx] = 1

        if chunk_size is None:
            chunk_size = 256 if self.device.is_cuda else 0
        elif chunk_size != 0:
            chunk_size = V.positive_int("chunk_size", chunk_size)
        self.chunk_size = int(chunk_size)

        if embedding is not None and not isinstance(embedding, LatticeEmbedding):
            raise TypeError(f"embedding must be a LatticeEmbedding or None, got {type(embedding).__name__}")
        self.embedding = embedding

        self._precompute()
        self._upload(kinematic)

    # ---------------------------------------------------------------- parameters
    @property
    def alpha(self) -> float:
        return self._alpha

    @alpha.setter
    def alpha(self, value: float) -> None:
        self._alpha = V.unit_interval("alpha", value, open_low=True)

    @property
    def beta(self) -> float:
        return self._beta

    @beta.setter
    def beta(self, value: float) -> None:
        self._beta = V.unit_interval("beta", value)

    @property
    def damping(self) -> float:
        return self._damping

    @damping.setter
    def damping(self, value: float) -> None:
        self._damping = V.nonnegative_float("damping", value)

    @property
    def gravity(self) -> np.ndarray:
        return self._gravity.copy()

    @gravity.setter
    def gravity(self, value: Any) -> None:
        self._gravity = V.float_array("gravity", value, (3,))

    @property
    def particle_count(self) -> int:
        return len(self.rest_positions)

    @property
    def cluster_count(self) -> int:
        return len(self.clusters)

    @property
    def membership_count(self) -> int:
        """Total number of (cluster, particle) memberships: the work of one step."""
        return len(self.clusters.members)

    @property
    def mode(self) -> str:
        """``"rigid"``, ``"linear"`` or ``"quadratic"``: fixed at construction (it selects the
        precomputed moments and the kernels), so setting it raises; build a new model instead."""
        return self._mode

    @mode.setter
    def mode(self, value) -> None:
        raise AttributeError(
            f"ShapeMatching.mode is fixed at construction (it is {self._mode!r}); "
            f"build a new model with mode={value!r} instead"
        )

    def __repr__(self) -> str:
        return (
            f"ShapeMatching({self.particle_count} particles, {self.cluster_count} clusters, mode={self.mode!r}, "
            f"alpha={self.alpha}, beta={self.beta}, plasticity={self.plasticity}, device={self.device.alias!r})"
        )

    # ---------------------------------------------------------------- precompute (float64, host)
    def _precompute(self) -> None:
        x0 = self.rest_positions
        cset = self.clusters
        n, C = self.particle_count, self.cluster_count
        members = cset.members.astype(np.int64)
        offsets = cset.offsets
        counts = np.bincount(members, minlength=n)
        share = np.where(counts > 0, self.masses / np.maximum(counts, 1), 0.0)
        self._share = share
        quad = self.mode == "quadratic"

        mass = np.zeros(C)
        centre = np.zeros((C, 3))
        aqq_inv = np.zeros((C, 3, 3))
        full_rank = np.zeros(C, dtype=np.int32)
        if quad:
            sq_mean = np.zeros((C, 3))
            cr_mean = np.zeros((C, 3))
            inv_scale = np.zeros(C)
            aqq9_inv = np.zeros((C, 9, 9))
        lo = 0
        while lo < C:  # chunks of whole clusters, about _CHUNK memberships each
            hi = int(np.searchsorted(offsets, offsets[lo] + _CHUNK, side="right")) - 1
            hi = min(max(hi, lo + 1), C)
            a, b = offsets[lo], offsets[hi]
            seg = offsets[lo:hi] - a
            mem = members[a:b]
            w = share[mem]
            W = np.add.reduceat(w, seg)
            c0 = np.add.reduceat(w[:, None] * x0[mem], seg) / W[:, None]
            rep = np.repeat(np.arange(hi - lo), np.diff(offsets[lo : hi + 1]))
            q = x0[mem] - c0[rep]
            aqq = np.add.reduceat(w[:, None, None] * q[:, :, None] * q[:, None, :], seg)
            mass[lo:hi], centre[lo:hi] = W, c0
            aqq_inv[lo:hi], full_rank[lo:hi] = _pinv_sym(aqq, _RANK_TOLERANCE)
            if quad:
                sq = np.add.reduceat(w[:, None] * q * q, seg) / W[:, None]
                qc = np.stack([q[:, 0] * q[:, 1], q[:, 1] * q[:, 2], q[:, 2] * q[:, 0]], axis=1)
                cr = np.add.reduceat(w[:, None] * qc, seg) / W[:, None]
                rms = np.sqrt(np.add.reduceat(w * (q * q).sum(axis=1), seg) / W)
                s_inv = np.where(rms > 0, 1.0 / np.where(rms > 0, rms, 1.0), 1.0)
                qt = np.concatenate(
                    [q, (q * q - sq[rep]) * s_inv[rep, None], (qc - cr[rep]) * s_inv[rep, None]], axis=1
                )
                aqq9 = np.add.reduceat(w[:, None, None] * qt[:, :, None] * qt[:, None, :], seg)
                sq_mean[lo:hi], cr_mean[lo:hi], inv_scale[lo:hi] = sq, cr, s_inv
                aqq9_inv[lo:hi] = _pinv_sym(aqq9, _RANK_TOLERANCE_QUADRATIC)[0]
            lo = hi
        self._cluster_mass = mass
        self._cluster_rest_centers = centre
        self._aqq_inv = aqq_inv
        self._full_rank = full_rank
        if quad:
            self._sq_mean, self._cr_mean, self._inv_scale, self._aqq9_inv = (
                sq_mean,
                cr_mean,
                inv_scale,
                aqq9_inv,
            )

        # particle -> cluster CSR
        cid = np.repeat(np.arange(C, dtype=np.int64), cset.sizes)
        order = np.argsort(members, kind="stable")
        self._particle_clusters = cid[order].astype(np.int32)
        self._particle_offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=self._particle_offsets[1:])

    def _upload(self, kinematic: np.ndarray) -> None:
        import warp as wp

        from ..core.device import to_warp
        from ..kernels.dynamics import shape_matching as K

        self._K = K
        d = self.device
        C = self.cluster_count

        self._rest_wp = to_warp(self.rest_positions, wp.vec3, d)
        self._share_wp = to_warp(self._share, wp.float32, d)
        self._inverse_masses_wp = to_warp(1.0 / self.masses, wp.float32, d)
        self._member_offsets_wp = to_warp(self.clusters.offsets, wp.int32, d)
        self._members_wp = to_warp(self.clusters.members, wp.int32, d)
        self._particle_offsets_wp = to_warp(self._particle_offsets, wp.int32, d)
        self._particle_clusters_wp = to_warp(self._particle_clusters, wp.int32, d)
        self._cluster_inverse_masses_wp = to_warp(1.0 / self._cluster_mass, wp.float32, d)
        self._aqq_inv_wp = to_warp(self._aqq_inv, wp.mat33, d)
        self._full_rank_wp = to_warp(self._full_rank, wp.int32, d)
        self._centers_wp = wp.zeros(C, dtype=wp.vec3, device=d)
        self._plastic_scratch_wp = wp.zeros(C, dtype=wp.mat33, device=d)

        # reduction chunks: clusters longer than chunk_size are summed by several threads
        sizes = self.clusters.sizes
        chunk = self.chunk_size if self.chunk_size else max(int(sizes.max()), 1)
        per_cluster = np.maximum((sizes + chunk - 1) // chunk, 1)
        cluster_chunk_offsets = np.zeros(C + 1, dtype=np.int64)
        np.cumsum(per_cluster, out=cluster_chunk_offsets[1:])
        chunk_clusters = np.repeat(np.arange(C), per_cluster)
        local = np.arange(len(chunk_clusters)) - cluster_chunk_offsets[chunk_clusters]
        starts = self.clusters.offsets[chunk_clusters] + local * chunk
        chunk_offsets = np.append(starts, self.clusters.offsets[-1])  # chunks tile the members in order
        self.chunk_count = len(chunk_clusters)
        self._chunk_offsets_wp = to_warp(chunk_offsets, wp.int32, d)
        self._chunk_clusters_wp = to_warp(chunk_clusters, wp.int32, d)
        self._cluster_chunk_offsets_wp = to_warp(cluster_chunk_offsets, wp.int32, d)
        self._chunk_sums_wp = wp.zeros(self.chunk_count, dtype=wp.vec3, device=d)
        if self.mode == "quadratic":
            self._chunk_moments_wp = wp.zeros(self.chunk_count, dtype=K.mat39, device=d)
            self._chunk_rest_sums_wp = wp.zeros(self.chunk_count, dtype=K.vec9, device=d)
        else:
            self._chunk_moments_wp = wp.zeros(self.chunk_count, dtype=wp.mat33, device=d)
            self._chunk_rest_sums_wp = wp.zeros(self.chunk_count, dtype=wp.vec3, device=d)
        # the cluster shape selects the kernels' overloads (kernels.dynamics.shape_matching)
        if self.mode == "quadratic":
            shape = K.QuadraticClusters()
            frames = np.c_[self._cluster_rest_centers, self._sq_mean, self._cr_mean, self._inv_scale]
            shape.rest_frames = to_warp(frames, K.vec10, d)
            shape.aqq_inverse = to_warp(self._aqq9_inv, K.mat99, d)
            self._transforms_wp = wp.zeros(C, dtype=K.mat311, device=d)  # folded goal frames
        else:
            shape = K.AffineClusters()
            shape.rest_centers = to_warp(self._cluster_rest_centers, wp.vec3, d)
            shape.linear = int(self.mode == "linear")
            self._transforms_wp = wp.zeros(C, dtype=wp.mat33, device=d)
        self._clusters_wp = shape
        self._kernels = {
            name: K.SHAPE_MATCHING_KERNELS[(name, "quadratic" if self.mode == "quadratic" else "affine")]
            for name in ("moments", "fit", "step", "goals")
        }
        self.kinematic = to_warp(kinematic, wp.int32, d)
        self.kinematic_targets = to_warp(self.rest_positions, wp.vec3, d)
        self._stage_capacity = 0  # staging buffers of set_kinematic / release, grown on demand
        self._goals_wp = None
        self._embedded_wp = None
        if self.embedding is not None:
            emb = self.embedding
            self._embed_idx_wp = to_warp(emb.indices, wp.int32, d)
            self._embed_w_wp = to_warp(emb.weights, wp.float32, d)
            self._embedded_wp = wp.zeros(len(emb.vertices), dtype=wp.vec3, device=d)

        # colliders
        cols = self.colliders
        count = len(cols)
        size = max(count, 1)
        kind = np.zeros(size, np.int32)
        center = np.zeros((size, 3))
        axis = np.zeros((size, 3))
        radius = np.zeros(size)
        rotation = np.tile([0.0, 0.0, 0.0, 1.0], (size, 1))
        fr = np.zeros(size)
        rs = np.zeros(size)
        for k, col in enumerate(cols):
            if isinstance(col, Plane):
                kind[k], center[k], axis[k] = K.COLLIDER_PLANE, col.point, col.normal
            elif isinstance(col, Sphere):
                kind[k], center[k], radius[k] = K.COLLIDER_SPHERE, col.center, col.radius
            else:
                kind[k], center[k], axis[k], rotation[k] = (
                    K.COLLIDER_BOX,
                    col.center,
                    col.half_extents,
                    col.rotation,
                )
            fr[k] = self.friction if col.friction is None else col.friction
            rs[k] = self.restitution if col.restitution is None else col.restitution
        s = K.Colliders()
        s.kind = to_warp(kind, wp.int32, d)
        s.center = to_warp(center, wp.vec3, d)
        s.axis = to_warp(axis, wp.vec3, d)
        s.radius = to_warp(radius, wp.float32, d)
        s.rotation = to_warp(rotation, wp.quat, d)
        s.friction = to_warp(fr, wp.float32, d)
        s.restitution = to_warp(rs, wp.float32, d)
        s.count = count
        self._colliders_wp = s

    # ---------------------------------------------------------------- states
    def state(self, positions: Any = None, velocities: Any = None) -> ShapeMatchingState:
        """A new state: positions (default the rest positions), velocities (default zero), zero
        forces, identity plastic states. Arrays live on the model's device."""
        import warp as wp

        from ..core.device import to_warp

        n, d = self.particle_count, self.device
        x = self.rest_positions if positions is None else V.points_array("positions", positions, n)
        v = np.zeros((n, 3)) if velocities is None else V.points_array("velocities", velocities, n)
        plastic = np.tile(np.eye(3, dtype=np.float32), (self.cluster_count, 1, 1))
        return ShapeMatchingState(
            to_warp(x, wp.vec3, d),
            to_warp(v, wp.vec3, d),
            wp.zeros(n, dtype=wp.vec3, device=d),
            to_warp(plastic, wp.mat33, d),
        )

    def _check_state(self, name: str, state: Any) -> None:
        if not isinstance(state, ShapeMatchingState):
            raise TypeError(
                f"{name} must be a ShapeMatchingState (from model.state()), got {type(state).__name__}"
            )
        if state.positions.shape[0] != self.particle_count or state.plastic.shape[0] != self.cluster_count:
            raise ValueError(
                f"{name} has {state.positions.shape[0]} particles and {state.plastic.shape[0]} clusters, "
                f"but the model has {self.particle_count} and {self.cluster_count}"
            )
        import warp as wp

        # every array is checked (they are public attributes and may have been replaced): a short
        # or mistyped one would be read or written out of bounds by the kernels
        expected = (
            ("positions", self.particle_count, wp.vec3),
            ("velocities", self.particle_count, wp.vec3),
            ("forces", self.particle_count, wp.vec3),
            ("plastic", self.cluster_count, wp.mat33),
        )
        for field, length, dtype in expected:
            arr = getattr(state, field)
            if not V.is_warp_array(arr):
                raise TypeError(f"{name}.{field} must be a wp.array, got {type(arr).__name__}")
            if arr.dtype != dtype:
                raise TypeError(
                    f"{name}.{field} must be a wp.array of {dtype.__name__}, got dtype {getattr(arr.dtype, '__name__', arr.dtype)}"
                )
            if arr.ndim != 1 or arr.shape[0] != length:
                raise ValueError(f"{name}.{field} must have shape ({length},), got {arr.shape}")
            if arr.device != self.device:
                raise ValueError(f"{name} lives on {arr.device}, but the model runs on {self.device}")
            if not arr.is_contiguous:
                raise ValueError(f"{name}.{field} must be contiguous")

    # ---------------------------------------------------------------- kinematic particles
    def set_kinematic(self, indices: Any, positions: Any = None) -> None:
        """Make particles kinematic (pinned or dragged): each step they move to their target
        ``x = target`` with ``v = (target - x_old) / h``, ignoring goals, gravity and colliders;
        they still pull on their clusters. Call again with new ``positions`` to drag them.

        Args:
            indices: ``(k,)`` particle indices.
            positions: ``(k, 3)`` targets (default: the particles' rest positions).

        ``model.kinematic`` (int32, 1 = kinematic) and ``model.kinematic_targets`` (vec3) are the
        device arrays, for writing from kernels without a host round trip. Calling this every frame
        allocates nothing once it has been called with at least as many indices.
        """
        n = self.particle_count
        idx = V.index_array(
            "indices",
            _index_list(indices),
            (None,),
            upper=n,
            upper_name=f"there are {n} particles",
            allow_empty=True,
        )
        if len(idx) == 0:
            return
        targets = (
            self.rest_positions[idx]
            if positions is None
            else V.points_array("positions", positions, len(idx))
        )
        self._scatter_kinematic(idx, targets, 1)

    def release(self, indices: Any = None) -> None:
        """Make particles dynamic again (all of them when ``indices`` is None)."""
        if indices is None:
            self.kinematic.zero_()
            return
        n = self.particle_count
        idx = V.index_array(
            "indices",
            _index_list(indices),
            (None,),
            upper=n,
            upper_name=f"there are {n} particles",
            allow_empty=True,
        )
        if len(idx):
            self._scatter_kinematic(idx, None, 0)

    def _scatter_kinematic(self, idx: np.ndarray, targets: np.ndarray | None, flag: int) -> None:
        """Write kinematic flags (and targets) of ``idx`` on the device through staging buffers
        that are reused between calls (they grow only when more particles are set at once), so
        dragging every frame allocates nothing."""
        import warp as wp

        k = len(idx)
        if k > self._stage_capacity:
            pinned = self.device.is_cuda
            self._stage_idx_host = wp.empty(k, dtype=wp.int32, device="cpu", pinned=pinned)
            self._stage_targets_host = wp.empty(k, dtype=wp.vec3, device="cpu", pinned=pinned)
            if self.device.is_cuda:
                self._stage_idx = wp.empty(k, dtype=wp.int32, device=self.device)
                self._stage_targets = wp.empty(k, dtype=wp.vec3, device=self.device)
            else:
                self._stage_idx, self._stage_targets = self._stage_idx_host, self._stage_targets_host
            self._stage_capacity = k
        self._stage_idx_host.numpy()[:k] = idx
        if targets is not None:
            self._stage_targets_host.numpy()[:k] = targets
        if self.device.is_cuda:
            wp.copy(self._stage_idx, self._stage_idx_host, count=k)
            wp.copy(self._stage_targets, self._stage_targets_host, count=k)
        wp.launch(
            self._K.scatter_kinematic_kernel,
            dim=k,
            inputs=[self._stage_idx, self._stage_targets, flag],
            outputs=[self.kinematic, self.kinematic_targets],
            device=self.device,
        )
        if self.device.is_cuda:
            wp.synchronize_device(self.device)  # the pinned staging buffers are reused next call

    # ---------------------------------------------------------------- stepping
    def _fit(self, positions: Any, plastic_in: Any, plastic_out: Any, dt: float) -> None:
        import warp as wp

        partials = [self._chunk_sums_wp, self._chunk_moments_wp, self._chunk_rest_sums_wp]
        wp.launch(
            self._kernels["moments"],
            dim=self.chunk_count,
            inputs=[
                positions,
                self._rest_wp,
                self._share_wp,
                self._member_offsets_wp,
                self._members_wp,
                self._chunk_offsets_wp,
                self._chunk_clusters_wp,
                self._clusters_wp,
            ],
            outputs=partials,
            device=self.device,
        )
        wp.launch(
            self._kernels["fit"],
            dim=self.cluster_count,
            inputs=[positions, self._member_offsets_wp, self._members_wp, self._cluster_chunk_offsets_wp]
            + partials
            + [
                self._cluster_inverse_masses_wp,
                self._aqq_inv_wp,
                self._full_rank_wp,
                plastic_in,
                self._clusters_wp,
                self._beta,
                int(self.plasticity),
                self.plastic_yield,
                min(dt * self.plastic_creep, 1.0),
                min(self.plastic_max, 1.0e30),
            ],
            outputs=[self._centers_wp, self._transforms_wp, plastic_out],
            device=self.device,
        )

    def step(self, state_in: ShapeMatchingState, state_out: ShapeMatchingState, dt: float) -> None:
        """Advance one step of length ``dt`` (seconds) from ``state_in`` into ``state_out``.

        Three kernel launches, no allocation; ``state_in is state_out`` steps in place. The cluster
        fits read ``state_in``'s positions and plastic states (writing the updated plastic states
        to ``state_out``); each particle then moves to
        ``v' = [v + alpha (g - x) / h + h (gravity + f / m)] / (1 + h damping)``, ``x' = x + h v'``
        and is pushed out of the colliders. The external forces ``f`` are ``state_in.forces``; they
        are not copied to ``state_out``, so when alternating two states set the forces on both.
        """
        import warp as wp

        dt = V.positive_float("dt", dt)
        self._check_state("state_in", state_in)
        if state_out is not state_in:
            self._check_state("state_out", state_out)
        self._fit(state_in.positions, state_in.plastic, state_out.plastic, dt)
        g = wp.vec3(*[float(c) for c in self._gravity])
        wp.launch(
            self._kernels["step"],
            dim=self.particle_count,
            inputs=[
                state_in.positions,
                state_in.velocities,
                state_in.forces,
                self._inverse_masses_wp,
                self._rest_wp,
                self._particle_offsets_wp,
                self._particle_clusters_wp,
                self._clusters_wp,
                self._centers_wp,
                self._transforms_wp,
                self.kinematic,
                self.kinematic_targets,
                self._colliders_wp,
                g,
                self._alpha,
                dt,
                1.0 / (1.0 + dt * self._damping),
            ],
            outputs=[state_out.positions, state_out.velocities],
            device=self.device,
        )

    def simulate(self, state: ShapeMatchingState, dt: float, steps: int) -> None:
        """``steps`` in-place steps of ``state``."""
        for _ in range(V.positive_int("steps", steps)):
            self.step(state, state, dt)

    def goal_positions(self, state: ShapeMatchingState, *, out: Any = None) -> Any:
        """The particles' goal positions ``g_i`` for ``state`` (its plastic state unchanged).

        Returns:
            ``(n, 3)`` float64 numpy, or ``out`` (a ``wp.array`` of vec3 on the model's device)
            when given.
        """
        import warp as wp

        from ..core.device import output_array, to_numpy

        self._check_state("state", state)
        target = output_array(out, self.particle_count, wp.vec3, self.device)
        self._fit(state.positions, state.plastic, self._plastic_scratch_wp, 1.0)
        wp.launch(
            self._kernels["goals"],
            dim=self.particle_count,
            inputs=[
                state.positions,
                self._rest_wp,
                self._particle_offsets_wp,
                self._particle_clusters_wp,
                self._clusters_wp,
                self._centers_wp,
                self._transforms_wp,
            ],
            outputs=[target],
            device=self.device,
        )
        return target if out is not None else to_numpy(target)

    def capture(self, state: ShapeMatchingState, dt: float, steps: int = 1) -> StepGraph:
        """Capture ``steps`` in-place steps of ``state`` as a graph; replay with ``.launch()``.

        On CUDA this is a CUDA graph (one launch replays every kernel of every step). On CPU
        Warp's experimental CPU graph capture is used. The captured graph keeps the arrays and
        ``dt`` given here; parameters changed later (alpha, gravity, ...) need a new capture,
        while device arrays (positions, forces, kinematic targets) can be rewritten in place.

        Raises:
            RuntimeError: graph capture is not available on this device.
        """
        import warp as wp

        dt = V.positive_float("dt", dt)
        steps = V.positive_int("steps", steps)
        self._check_state("state", state)
        wp.load_module(self._K, device=self.device)
        wp.load_module("warpdeform.kernels.math", device=self.device)
        try:
            with wp.ScopedCapture(device=self.device) as cap:
                for _ in range(steps):
                    self.step(state, state, dt)
        except Exception as exc:
            raise RuntimeError(
                f"graph capture of shape-matching steps failed on {self.device}: {exc}"
            ) from exc
        return StepGraph(cap.graph, self.device, steps, dt)

    # ---------------------------------------------------------------- meshes
    @classmethod
    def from_mesh(
        cls,
        mesh: Any,
        *,
        resolution: int = 16,
        cluster_width: int = 1,
        cluster_stride: int = 1,
        density: float = 1000.0,
        device: Any = None,
        **kwargs: Any,
    ) -> ShapeMatching:
        """Fill a triangle mesh with a lattice of particles and embed its vertices.

        The mesh's bounding box is covered by cubic cells, exactly ``resolution`` along its
        longest side (a thousandth of a cell wider than the mesh) and the fewest that cover each
        other side, the lattice centred on the box.
        A cell is kept when its centre is inside the mesh (generalized winding number > 1/2,
        from a BVH in Warp, robust to small holes) or when a mesh vertex lies in it; the
        particles are the corners of the kept cells, each of mass ``density * spacing^3 *
        (kept cells around it) / 8``. Clusters are lattice clusters on the particles (one per
        particle for ``cluster_stride=1``, the ``(2 cluster_width + 1)^3`` lattice neighbourhood,
        as in lattice shape matching). Every vertex is bound to the 8 corners of its cell with
        trilinear weights, so :meth:`embedded_points` reproduces the mesh exactly at rest and
        carries it along with the particles.

        Args:
            mesh: a :class:`warpdeform.Mesh`, an object with ``vertices`` and ``faces`` (e.g. a
                ``trimesh.Trimesh``) or a ``(vertices, faces)`` pair.
            resolution: cells along the longest bounding-box side (>= 1).
            cluster_width, cluster_stride: see :func:`lattice_clusters`.
            density: mass per unit volume (> 0).
            device: Warp device.
            **kwargs: any other :class:`ShapeMatching` keyword (mode, alpha, beta, ground, ...).
        """

        from ..core.device import get_device
        from ..geometry.mesh import Mesh

        if isinstance(mesh, Mesh):
            verts, faces = mesh.vertices, mesh.faces
        elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
            m = Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces))
            verts, faces = m.vertices, m.faces
        elif isinstance(mesh, (tuple, list)) and len(mesh) == 2:
            m = Mesh(*mesh)
            verts, faces = m.vertices, m.faces
        else:
            raise TypeError(
                f"mesh must be a warpdeform.Mesh, an object with vertices and faces, or a (vertices, faces) pair; got {type(mesh).__name__}"
            )
        resolution = V.positive_int("resolution", resolution)
        density = V.positive_float("density", density)
        for key in ("masses", "clusters", "cluster_spacing", "embedding"):
            if key in kwargs:
                raise TypeError(
                    f"from_mesh sets {key} itself; use resolution, cluster_width, cluster_stride, density"
                )
        dev = get_device(device)

        particles, masses, embedding = fill_mesh(verts, faces, resolution, density, dev)
        cset = lattice_clusters(particles, embedding.spacing, width=cluster_width, stride=cluster_stride)
        return cls(particles, masses=masses, clusters=cset, device=dev, embedding=embedding, **kwargs)

    def embedded_points(self, state: ShapeMatchingState, *, out: Any = None) -> Any:
        """The embedded render mesh's vertices for ``state`` (models built by :meth:`from_mesh`).

        p_v = sum_k w_vk x_{corner_k(v)} (trilinear weights of the vertex's rest lattice cell).

        Returns:
            ``(V, 3)`` float64 numpy, or ``out`` (a ``wp.array`` of vec3, length V, on the model's
            device) when given.
        """
        import warp as wp

        from ..core.device import output_array, to_numpy

        if self._embedded_wp is None:
            raise ValueError("this model has no embedded mesh: build it with ShapeMatching.from_mesh")
        self._check_state("state", state)
        target = (
            self._embedded_wp
            if out is None
            else output_array(out, len(self.embedding.vertices), wp.vec3, self.device)
        )
        wp.launch(
            self._K.embed_points_kernel,
            dim=len(self.embedding.vertices),
            inputs=[state.positions, self._embed_idx_wp, self._embed_w_wp],
            outputs=[target],
            device=self.device,
        )
        return target if out is not None else to_numpy(target)


def _pinv_sym(m: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Pseudo-inverses of a stack of symmetric positive semi-definite matrices and a flag that is
    1 where the matrix is full rank. Directions with eigenvalue below ``tolerance`` times the
    largest are dropped: the cluster's points do not determine them (well enough for float32),
    and the fitted goals at those points barely depend on the value chosen. A linear cluster
    that loses a direction has det A = 0 and falls back to its rotation."""
    evals, evecs = np.linalg.eigh(m)
    top = np.maximum(evals[:, -1:], 1e-300)
    keep = evals > tolerance * top
    inv = np.where(keep, 1.0 / np.where(keep, evals, 1.0), 0.0)
    pinv = np.einsum("cij,cj,ckj->cik", evecs, inv, evecs)
    return pinv, keep.all(axis=1).astype(np.int32)
