"""Skeletal skinning on the device: linear blend skinning (LBS) and dual-quaternion skinning (DQS).

A :class:`Skinning` uploads the rest pose and the skin (joint indices and weights) once; each
frame only the joint skinning matrices travel. :func:`skin` is the one-off form. The weight
helpers :func:`normalize_weights` and :func:`limit_influences` prepare skins that do not yet
satisfy the convex-weight rule (non-negative, rows summing to one).

Conventions: points ``(n, 3)``; ``joint_indices`` and ``joint_weights`` ``(n, k)`` (``k``
influences per vertex, unused slots weight 0); skinning matrices ``(J, 4, 4)`` acting on column
vectors, ``M_j = world_j @ inverse_bind_j`` (UsdSkel's and glTF's convention), so
``p' = M_j @ [p, 1]``. Quaternions are ``(x, y, z, w)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import validate as V

__all__ = [
    "Skinning",
    "skin",
    "normalize_weights",
    "limit_influences",
    "quantize_weights",
    "METHODS",
    "WEIGHT_TOLERANCE",
]

METHODS = ("lbs", "dqs")
WEIGHT_TOLERANCE = 1e-4  # |sum_j w_ij - 1| allowed without normalize=True
_AFFINE_TOLERANCE = 1e-6  # |last row - (0, 0, 0, 1)| allowed in a skinning matrix
# max |S_j - I| below which a joint counts as rigid in DQS: skipping S_j moves a point by at most
# this much relative to its distance from the origin, so it stays at a few float32 ulps
# CUDA threads a block of the per-vertex kernels: DQS k=4 at 10M vertices on an H100 0.221 ms at 128
# against 0.228 at Warp's default 256 (LBS 0.234 / 0.235; benchmarks/probe_skinning_lean.py)
VERTEX_BLOCK = 128
_SCALE_TOLERANCE = 5e-7


# ------------------------------------------------------------------------------------ weights
def normalize_weights(weights: Any) -> np.ndarray:
    """Make every row of ``weights`` convex: negative entries set to zero, then each row divided
    by its sum, ``w_ij <- max(w_ij, 0) / sum_l max(w_il, 0)``.

    Args:
        weights: ``(n, k)`` skinning weights (sparse slots or a dense ``(n, J)`` matrix).

    Returns:
        ``(n, k)`` float64 weights, non-negative, rows summing to 1.

    Raises:
        ValueError: a row has no positive weight (nothing to normalize), NaN/inf, wrong shape.
    """
    w = V.float_array("weights", weights, (None, None))
    w = np.maximum(w, 0.0)
    sums = w.sum(axis=1)
    empty = np.flatnonzero(sums <= 0.0)
    if len(empty):
        raise ValueError(
            f"weights row {int(empty[0])} has no positive weight, so it cannot be normalized ({len(empty)} such rows)"
        )
    return w / sums[:, None]


def limit_influences(indices: Any, weights: Any, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Keep the ``k`` largest influences per vertex and renormalize them.

    Args:
        indices: ``(n, m)`` integer joint indices, or ``None`` when ``weights`` is a dense
            ``(n, J)`` matrix whose column ``j`` is joint ``j`` (libigl's layout).
        weights: ``(n, m)`` weights matching ``indices`` (or dense ``(n, J)``).
        k: influences to keep per vertex (>= 1). With ``k > m`` the rows are padded with
            index-0, weight-0 slots.

    Returns:
        ``(indices, weights)``: ``(n, k)`` int32 and float64, each row sorted by decreasing
        weight (ties keep their original order) and renormalized as in :func:`normalize_weights`.

    Raises:
        ValueError: shapes disagree, negative indices, or a row has no positive weight.
    """
    k = V.positive_int("k", k)
    w = V.float_array("weights", weights, (None, None))
    if indices is None:
        idx = np.broadcast_to(np.arange(w.shape[1], dtype=np.int32), w.shape)
    else:
        idx = V.index_array("indices", indices, (None, None))
        if idx.shape != w.shape:
            raise ValueError(f"indices and weights must have the same shape, got {idx.shape} and {w.shape}")
    order = np.argsort(-w, axis=1, kind="stable")[:, :k]
    kept_w = np.take_along_axis(w, order, axis=1)
    kept_i = np.take_along_axis(idx, order, axis=1)
    if kept_w.shape[1] < k:
        pad = k - kept_w.shape[1]
        kept_w = np.concatenate([kept_w, np.zeros((len(w), pad))], axis=1)
        kept_i = np.concatenate([kept_i, np.zeros((len(w), pad), dtype=kept_i.dtype)], axis=1)
    return np.ascontiguousarray(kept_i, dtype=np.int32), normalize_weights(kept_w)


def quantize_weights(weights: Any) -> np.ndarray:
    """16-bit fixed-point weights whose rows sum to exactly 65535 (``w_ij ~ q_ij / 65535``).

    Each weight is rounded down, then the rows' shortfalls are made up by rounding up the entries
    with the largest remainders, so every ``|q_ij / 65535 - w_ij| < 1 / 65535`` and the dequantized
    rows stay convex: a rigid motion is still reproduced exactly by LBS (up to float32 rounding).

    Args:
        weights: ``(n, k)`` convex weights (non-negative, rows summing to 1).

    Returns:
        ``(n, k)`` uint32 array of values in ``[0, 65535]``.
    """
    w = V.float_array("weights", weights, (None, None))
    if (w < 0.0).any() or np.abs(w.sum(axis=1) - 1.0).max(initial=0.0) > WEIGHT_TOLERANCE:
        raise ValueError("weights must be convex (non-negative rows summing to 1) to be quantized")
    scaled = np.clip(w, 0.0, 1.0) * 65535.0
    q = np.floor(scaled).astype(np.int64)
    short = 65535 - q.sum(axis=1)  # in [0, k) up to the 1e-4 tolerance of the row sums
    order = np.argsort(-(scaled - q), axis=1, kind="stable")
    bump = np.arange(w.shape[1])[None, :] < short[:, None]
    ranked = np.take_along_axis(q, order, axis=1) + bump
    np.put_along_axis(q, order, ranked, axis=1)
    return np.clip(q, 0, 65535).astype(np.uint32)


def _check_weights(w: np.ndarray) -> None:
    """Raise unless the weights are convex (within :data:`WEIGHT_TOLERANCE`)."""
    if (w < 0.0).any():
        i, s = (int(x) for x in np.argwhere(w < 0.0)[0])
        raise ValueError(
            f"joint_weights has a negative weight ({w[i, s]:.6g}) at vertex {i}, slot {s}; "
            "pass normalize=True (or use normalize_weights) to clip and renormalize"
        )
    err = np.abs(w.sum(axis=1) - 1.0)
    bad = np.flatnonzero(err > WEIGHT_TOLERANCE)
    if len(bad):
        i = int(bad[np.argmax(err[bad])])
        raise ValueError(
            f"joint_weights rows must sum to 1 (within {WEIGHT_TOLERANCE:g}), but {len(bad)} do not: row {i} sums to "
            f"{w[i].sum():.6g}; pass normalize=True (or use normalize_weights)"
        )


def _skin_arrays(
    n: int, joint_indices: Any, joint_weights: Any, normalize: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(n, k)`` int32 indices and float64 weights (1-D inputs mean k = 1)."""
    idx = V.index_array("joint_indices", joint_indices)
    w = V.float_array("joint_weights", joint_weights)
    if idx.ndim == 1:
        idx = idx[:, None]
    if w.ndim == 1:
        w = w[:, None]
    if idx.ndim != 2 or idx.shape[0] != n:
        raise ValueError(f"joint_indices must have shape ({n}, k), one row per point; got {idx.shape}")
    if w.shape != idx.shape:
        raise ValueError(f"joint_weights must have the shape of joint_indices {idx.shape}, got {w.shape}")
    if normalize:
        w = normalize_weights(w)
    else:
        _check_weights(w)
    return np.ascontiguousarray(idx), w


# ------------------------------------------------------------------------------------ Skinning
class Skinning:
    """Per-frame skeletal skinning of one mesh on one device.

    Linear blend skinning (``method="lbs"``)::

        p'_i = (sum_j w_ij M_j) [p_i, 1]
        n'_i = normalize(cof(A_i) n_i),   A_i = sum_j w_ij M_j[:3, :3],  cof(A) = det(A) A^{-T}

    Dual-quaternion skinning (``method="dqs"``, Kavan et al. 2007), once per joint and frame
    ``M_j`` is split as ``[R_j t_j; 0 1] [S_j 0; 0 1]`` by the polar decomposition of its 3x3 part
    (``R_j`` a rotation, ``S_j`` symmetric scale/shear) and ``(R_j, t_j)`` becomes the unit dual
    quaternion ``q_j = r_j + eps (1/2) t_j r_j``. Per vertex::

        s_ij = sign(<r_j, r_pivot>)                 pivot: the influence of largest weight
        b_i  = sum_j s_ij w_ij q_j,   c_i = b_i / |real(b_i)|
        p'_i = c_i ( (sum_j w_ij S_j) p_i )          scale/shear blended linearly first
        n'_i = normalize(rot(c_i) cof(sum_j w_ij S_j) n_i)

    This is the two-phase scheme of Kavan et al. (2008, section 5): the scale/shear part is
    blended linearly and applied in the rest frame, the rigid part blended with dual
    quaternions; with rigid skinning matrices it is plain DQS. Rigid joints (``|S_j - I| <=
    5e-7``, a few float32 ulps) skip the first phase. The sign correction keeps every real part on the pivot's
    hemisphere, so ``|real(b_i)| >= max_j w_ij > 0``: no NaN, also for 180-degree twists
    (at exactly 180 degrees between two joints the hemisphere test is a tie decided by rounding:
    DQS itself is discontinuous there). A reflection (``det M_j < 0``) stays in ``S_j``, along
    its smallest singular direction; when that direction is not unique (a plain mirror,
    singular values ``1, 1, -1``) the split is the SVD's choice, deterministic but arbitrary, and
    blends with a mirrored joint depend on it. For ``det M_j > 0`` UsdSkel's ``dualQuaternion``
    method uses the same pivot and the same split (the tests check agreement with
    ``UsdSkel.SkinPoints`` for rigid, scaled and sheared matrices); for mirrored joints UsdSkel
    splits differently and the results differ.

    Influences are stored sorted by decreasing weight (slot 0 is the pivot), as one ``vec4ui`` /
    ``vec4`` pair per vertex when ``k = 4`` (two 16-byte loads), ``(n, k/4)`` of them when ``k`` is
    another multiple of 4, ``(n, k)`` int32 / float32 otherwise; with ``compress=True`` as four
    byte indices in one uint32 and four 16-bit fixed-point weights in two (12 bytes a vertex
    instead of 32: less memory traffic; see ``benchmarks/RESULTS.md`` for the measured speed and
    error). The joint matrices travel as three ``vec4`` rows per joint (LBS; on the CPU one 3x4
    matrix, which LLVM vectorizes) or two ``vec4`` per joint (DQS), converted once per frame by a kernel over joints. On the CPU each frame's vertex
    launch is split over :func:`warpdeform.core.launch.cpu_threads` threads. A frame allocates nothing on the device
    (the buffers for ``J`` joints are made by the first frame or by ``joint_count=``), so with
    device-side transforms and ``out=`` it can be captured in a CUDA graph.

    Args:
        points: ``(n, 3)`` rest positions, in the space the skinning matrices map from (the
            bind space: ``M_j = world_j @ inverse_bind_j``).
        joint_indices: ``(n, k)`` integer joint indices (``(n,)`` for one influence).
        joint_weights: ``(n, k)`` weights; non-negative, rows summing to 1 within 1e-4, unless
            ``normalize=True``. Slots with weight 0 are skipped (their index must still be valid).
        method: ``"lbs"`` or ``"dqs"``; :meth:`deform` can override it per call.
        normals: optional ``(n, 3)`` rest normals; when given, :meth:`deform` returns
            ``(points, normals)``.
        normalize: clip negative weights to 0 and renormalize rows instead of raising.
        joint_count: optional number of joints; when given, every joint buffer is allocated
            here and :meth:`deform` requires exactly this many matrices. Otherwise buffers are
            sized by the first frame (and re-sized only if the joint count changes).
        compress: store the influences compressed (at most 4 per vertex, joint indices below
            256): weights rounded to multiples of 1/65535 with rows still summing to 1
            (:func:`quantize_weights`), so each weight moves by less than 1.6e-5.
        device: Warp device (``None``: Warp's default).

    Attributes:
        vertex_count: ``n``.
        influence_count: ``k``.
        min_joint_count: ``max(joint_indices) + 1``, the fewest matrices a frame may have.
        compressed: whether the influences are stored compressed.
        weight_error: largest ``|stored - given|`` weight (0 unless compressed).

    Raises:
        ValueError: wrong shapes, NaN/inf, negative indices, weights that are not convex.
        TypeError: non-numeric arrays or float joint indices.

    References:
        L. Kavan, S. Collins, J. Zara, C. O'Sullivan, "Skinning with Dual Quaternions", ACM
        SIGGRAPH Symposium on Interactive 3D Graphics and Games (I3D), 2007.
        L. Kavan, S. Collins, J. Zara, C. O'Sullivan, "Geometric Skinning with Approximate Dual
        Quaternion Blending", ACM Transactions on Graphics 27(4), 2008.
        N. Magnenat-Thalmann, R. Laperriere, D. Thalmann, "Joint-dependent local deformations for
        hand animation and object grasping", Graphics Interface 1988 (linear blend skinning).
    """

    def __init__(
        self,
        points: Any,
        joint_indices: Any,
        joint_weights: Any,
        *,
        method: str = "lbs",
        normals: Any = None,
        normalize: bool = False,
        joint_count: int | None = None,
        compress: bool = False,
        device: Any = None,
    ):
        import warp as wp

        from ..core.device import get_device, to_warp

        self.method = V.choice("method", method, METHODS)
        self.device = get_device(device)
        rest = V.points_array("points", points)
        n = len(rest)
        idx, w = _skin_arrays(n, joint_indices, joint_weights, bool(normalize))
        self.vertex_count = n
        self.influence_count = idx.shape[1]
        self.min_joint_count = int(idx.max()) + 1
        self.has_normals = normals is not None

        self._rest = to_warp(rest, wp.vec3, self.device, name="points")
        # slot 0 holds the largest weight (the DQS pivot; the first on ties, as UsdSkel picks it)
        order = np.argsort(-w, axis=1, kind="stable")
        idx = np.take_along_axis(idx, order, axis=1)
        w = np.take_along_axis(w, order, axis=1)
        self.compressed = bool(compress)
        self.weight_error = 0.0
        self._commands: dict = {}  # recorded launches per (method, transforms, out, out_normals)
        self._indices, self._weights, self._layout = self._pack_influences(idx, w)
        self._points = wp.empty(n, dtype=wp.vec3, device=self.device)
        self._rest_normals = None
        self._normals = None
        if normals is not None:
            nrm = V.points_array("normals", normals, n)
            self._rest_normals = to_warp(nrm, wp.vec3, self.device, name="normals")
            self._normals = wp.empty(n, dtype=wp.vec3, device=self.device)

        self._joint_count = None
        self._fixed_joint_count = None
        if joint_count is not None:
            jc = V.positive_int("joint_count", joint_count)
            if jc < self.min_joint_count:
                raise ValueError(
                    f"joint_indices contains {self.min_joint_count - 1}, but joint_count is {jc}"
                )
            self._fixed_joint_count = jc
            self._joint_buffers(jc)

    def _pack_influences(self, idx: np.ndarray, w: np.ndarray) -> tuple[Any, Any, str]:
        """Upload the (sorted) influences in the layout the vertex kernels read fastest."""
        import warp as wp

        n, k = idx.shape
        d = self.device
        if self.compressed:
            if k > 4:
                raise ValueError(
                    f"compress=True stores at most 4 influences per vertex, got k={k} (see limit_influences)"
                )
            if self.min_joint_count > 256:
                raise ValueError(
                    f"compress=True stores joint indices as bytes (at most 256 joints), but joint_indices contains {self.min_joint_count - 1}"
                )
            if k < 4:  # pad with weight-0 slots on joint 0
                idx = np.concatenate([idx, np.zeros((n, 4 - k), dtype=idx.dtype)], axis=1)
                w = np.concatenate([w, np.zeros((n, 4 - k))], axis=1)
            q = quantize_weights(w)
            self.weight_error = float(np.abs(q / 65535.0 - w).max()) if n else 0.0
            u = idx.astype(np.uint32)
            words = u[:, 0] | (u[:, 1] << 8) | (u[:, 2] << 16) | (u[:, 3] << 24)
            pairs = np.stack([q[:, 0] | (q[:, 1] << 16), q[:, 2] | (q[:, 3] << 16)], axis=1).astype(np.uint32)
            return (
                wp.array(words, dtype=wp.uint32, device=d),
                wp.array(pairs, dtype=wp.vec2ui, device=d),
                "compressed",
            )
        w32 = w.astype(np.float32)
        if k == 4:  # one 16-byte load each
            ii = wp.array(idx.astype(np.uint32), dtype=wp.vec4ui, device=d)
            return ii, wp.array(w32, dtype=wp.vec4, device=d), "vec4"
        if k % 4 == 0:  # four influences per 16-byte load
            ii = wp.array(idx.reshape(n, k // 4, 4), dtype=wp.vec4i, device=d)
            return ii, wp.array(w32.reshape(n, k // 4, 4), dtype=wp.vec4, device=d), "packed"
        return wp.array(idx, dtype=wp.int32, device=d), wp.array(w32, dtype=wp.float32, device=d), "scalar"

    def __repr__(self) -> str:
        return (
            f"Skinning(vertex_count={self.vertex_count}, influence_count={self.influence_count}, "
            f"method={self.method!r}, normals={self.has_normals}, "
            f"{'compressed=True, ' if self.compressed else ''}device={self.device.alias!r})"
        )

    # -------------------------------------------------------------------------------- buffers
    def _joint_buffers(self, count: int) -> None:
        """Allocate the per-joint buffers for ``count`` joints (only when the count changes)."""
        if self._joint_count == count:
            return
        import warp as wp

        d = self.device
        self._staging = wp.empty(count, dtype=wp.mat44, device=d)
        if d.is_cuda:  # pinned host copy, written by numpy and sent with one async copy
            self._host = wp.empty(count, dtype=wp.mat44, device="cpu", pinned=True)
            self._host_view = self._host.numpy().reshape(count, 4, 4)
            self._copied = wp.Event(d)
            d.stream.record_event(self._copied)
        else:
            self._host_view = self._staging.numpy().reshape(count, 4, 4)  # shares memory
        self._rows = wp.empty((count, 3), dtype=wp.vec4, device=d)
        if d.is_cpu:  # the CPU LBS kernels read a joint's 3x4 as one mat34 (vectorized by LLVM)
            from ..kernels.skinning.blend import mat34

            self._mats = wp.empty(count, dtype=mat34, device=d)
        self._dq = wp.empty((count, 2), dtype=wp.vec4, device=d)
        self._scale_rows = wp.empty((count, 3), dtype=wp.vec4, device=d)
        self._frame_scaled = wp.zeros(1, dtype=wp.int32, device=d)
        self._joint_count = count
        self._commands.clear()

    def _launches(self, method: str, M: Any, points: Any, normals: Any) -> list:
        """The frame's work (joint kernel, vertex kernel; for DQS first the frame flag's reset) as
        callables, recorded once per combination of method and arrays and replayed after: this
        skips Warp's per-launch argument packing. On the CPU the vertex launch is split over
        threads (:class:`warpdeform.core.launch.RecordedLaunch`)."""
        key = (method, id(M), id(points), id(normals))
        entry = self._commands.get(key)
        if entry is not None:
            return entry[0]
        import warp as wp

        from ..core.launch import RecordedLaunch
        from ..kernels.skinning import blend as K

        d, J, n = self.device, self._joint_count, self.vertex_count
        cpu_lbs = method == "lbs" and d.is_cpu
        vertex = K.VERTEX_KERNELS[("lbs_cpu" if cpu_lbs else method, normals is not None, self._layout)]
        rest = [self._rest] if normals is None else [self._rest, self._rest_normals]
        outs = [points] if normals is None else [points, normals]
        if cpu_lbs:
            joint = [
                wp.launch(
                    K.pack_mat34_kernel, dim=J, inputs=[M], outputs=[self._mats], device=d, record_cmd=True
                ).launch
            ]
            joint_data = [self._mats]
        elif method == "lbs":
            joint = [
                wp.launch(
                    K.pack_rows_kernel, dim=J, inputs=[M], outputs=[self._rows], device=d, record_cmd=True
                ).launch
            ]
            joint_data = [self._rows]
        else:
            joint = [
                self._frame_scaled.zero_,
                wp.launch(
                    K.dual_quaternion_kernel,
                    dim=J,
                    inputs=[M, _SCALE_TOLERANCE],
                    outputs=[self._dq, self._scale_rows, self._frame_scaled],
                    device=d,
                    record_cmd=True,
                ).launch,
            ]
            joint_data = [self._dq, self._scale_rows, self._frame_scaled]
        inputs = [*rest, self._indices, self._weights, *joint_data]
        split = [True] * (len(rest) + 2) + [False] * len(joint_data) + [True] * len(outs)
        vertex_launch = RecordedLaunch(vertex, n, inputs, outs, d, split, block_dim=VERTEX_BLOCK)
        cmds = [*joint, vertex_launch.launch]
        if len(self._commands) >= 8:  # a caller passing fresh arrays every frame: keep a few
            self._commands.pop(next(iter(self._commands)))
        self._commands[key] = (cmds, (M, points, normals))  # the arrays stay alive with their ids
        return cmds

    def _check_joint_count(self, count: int) -> None:
        if count < self.min_joint_count:
            raise ValueError(
                f"joint_indices contains {self.min_joint_count - 1}, but transforms has {count} joints"
            )
        if self._fixed_joint_count is not None and count != self._fixed_joint_count:
            raise ValueError(
                f"transforms must hold joint_count={self._fixed_joint_count} matrices, got {count}"
            )

    def _upload(self, transforms: Any) -> Any:
        """``transforms`` as a ``(J,)`` ``wp.mat44`` array on the device, without allocating."""
        import warp as wp

        if V.is_warp_array(transforms) and transforms.dtype == wp.mat44:
            if transforms.ndim != 1:
                raise ValueError(f"transforms must be a 1-D wp.array of mat44, got shape {transforms.shape}")
            if transforms.device != self.device:
                raise ValueError(
                    f"transforms lives on {transforms.device}, but this Skinning runs on {self.device}"
                )
            self._check_joint_count(transforms.shape[0])
            self._joint_buffers(transforms.shape[0])
            return transforms if transforms.is_contiguous else wp.clone(transforms)
        M = V.float_array("transforms", transforms, (None, 4, 4))
        d = self.device
        self._check_joint_count(len(M))
        last = np.abs(M[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
        if (last > _AFFINE_TOLERANCE).any():
            j = int(np.argmax(last))
            raise ValueError(
                f"transforms[{j}] is not affine: its last row is {M[j, 3].tolist()}, expected [0, 0, 0, 1]"
            )
        self._joint_buffers(len(M))
        if self.device.is_cuda:
            wp.synchronize_event(self._copied)  # the previous frame's copy has left the buffer
            self._host_view[...] = M
            wp.copy(self._staging, self._host, stream=d.stream)
            d.stream.record_event(self._copied)
        else:
            self._host_view[...] = M
        return self._staging

    # -------------------------------------------------------------------------------- deform
    def deform(
        self, transforms: Any, *, method: str | None = None, out: Any = None, out_normals: Any = None
    ) -> Any:
        """Skin the rest pose with one frame of joint skinning matrices.

        Args:
            transforms: ``(J, 4, 4)`` skinning matrices (``world_j @ inverse_bind_j``, column
                vectors), numpy, or a ``(J,)`` ``wp.array`` of ``wp.mat44`` on this device (used
                in place, not checked for NaN). ``J >= max(joint_indices) + 1``; the last row
                must be ``(0, 0, 0, 1)``.
            method: ``"lbs"`` or ``"dqs"`` for this call (default: the constructor's).
            out: optional ``wp.array`` of ``vec3`` (length n, this device) for the points; the
                data then stays on the device and ``out`` itself is returned.
            out_normals: the same for the normals (only when rest normals were given).

        Returns:
            Skinned points, and ``(points, normals)`` when rest normals were given. Each result is
            the ``wp.array`` passed for it, or else a new float64 ``(n, 3)`` numpy array.
        """
        import warp as wp

        from ..core.device import output_array, to_numpy

        m = self.method if method is None else V.choice("method", method, METHODS)
        if out_normals is not None and not self.has_normals:
            raise ValueError(
                "out_normals was given, but this Skinning has no rest normals (pass normals= at construction)"
            )
        points = (
            self._points
            if out is None
            else output_array(out, self.vertex_count, wp.vec3, self.device, name="out")
        )
        normals = None
        if self.has_normals:
            normals = (
                self._normals
                if out_normals is None
                else output_array(out_normals, self.vertex_count, wp.vec3, self.device, name="out_normals")
            )
        M = self._upload(transforms)
        for launch in self._launches(m, M, points, normals):
            launch()
        p = out if out is not None else to_numpy(points)
        if normals is None:
            return p
        return p, (out_normals if out_normals is not None else to_numpy(normals))


def skin(
    points: Any,
    joint_indices: Any,
    joint_weights: Any,
    transforms: Any,
    *,
    method: str = "lbs",
    normals: Any = None,
    normalize: bool = False,
    joint_count: int | None = None,
    compress: bool = False,
    device: Any = None,
) -> Any:
    """One-off :class:`Skinning`: ``points`` (and ``normals``) skinned by ``transforms``.

    Args:
        points: ``(n, 3)`` rest positions.
        joint_indices: ``(n, k)`` integer joint indices.
        joint_weights: ``(n, k)`` convex weights (or any non-negative ones with ``normalize=True``).
        transforms: ``(J, 4, 4)`` skinning matrices ``world_j @ inverse_bind_j`` (column vectors).
        method: ``"lbs"`` or ``"dqs"`` (see :class:`Skinning` for the formulas).
        normals: optional ``(n, 3)`` rest normals.
        normalize: renormalize the weights instead of rejecting non-convex rows.
        joint_count, compress: as for :class:`Skinning`.
        device: Warp device.

    Returns:
        ``(n, 3)`` float64 skinned points, or ``(points, normals)`` when ``normals`` is given.
    """
    s = Skinning(
        points,
        joint_indices,
        joint_weights,
        method=method,
        normals=normals,
        normalize=normalize,
        joint_count=joint_count,
        compress=compress,
        device=device,
    )
    return s.deform(transforms)
