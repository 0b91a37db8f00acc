r"""As-rigid-as-possible (ARAP) deformation of triangle and tetrahedral meshes.

Each vertex ``k`` owns a cell of weighted rest edges and a rotation ``R_k``; the deformed points
``p'`` minimize

.. math:: E(p') = \sum_k \min_{R_k \in SO(3)} \sum_{(a, b) \in \mathcal{C}_k} w_{ab}
    \| (p'_a - p'_b) - R_k (p_a - p_b) \|^2
    \quad\text{s.t.}\quad p'_c = u_c \;(c \in C).

- ``energy="spokes"`` (Sorkine & Alexa 2007): the cell of ``k`` is its one-ring,
  :math:`\mathcal{C}_k = \{(k, j) : j \in N(k)\}`, with the cotangent weights
  :math:`w_{kj} = \tfrac12(\cot\alpha_{kj} + \cot\beta_{kj})` (tets: the volumetric cotangent
  weights :math:`\tfrac16 \sum l_{mn} \cot\theta_{mn}`) or uniform weights.
- ``energy="spokes_and_rims"`` (Chao et al. 2010; libigl's ``ARAP_ENERGY_TYPE_SPOKES_AND_RIMS``,
  its default for triangle meshes): the cell of ``k`` holds every edge of every triangle ``t``
  around ``k``, each with the half-cotangent of the angle facing it in ``t``: the spokes, and the
  rim edges of the one-ring. Triangles only.

The solver alternates (Sorkine & Alexa 2007):

- **local step** (a Warp kernel per cell): :math:`S_k = \sum w_{ab} e_{ab} e'^T_{ab}`,
  :math:`R_k` its rotation (the polar factor of :math:`S_k^T`, normalized by its largest entry
  before the float32 Newton iteration, reflections removed), and the cell energy;
- **global step**: with the rotations fixed the energy is quadratic,
  :math:`-L p' = b` with ``L`` the Laplacian of the weights (negative semi-definite, libigl's sign)
  and, for spokes, :math:`b_i = \sum_j \tfrac{w_{ij}}{2}(R_i + R_j)(p_i - p_j)`; for spokes and rims
  :math:`b_i = \sum_{t \ni i} \tfrac13 (R_a + R_b + R_c) \sum_{(i, d) \in t} c_{t,id} (p_i - p_d)`.
  The constrained vertices are eliminated, ``-L`` restricted to the free vertices is factorized
  once by the constructor, and the right-hand side is assembled by a Warp kernel over each free
  vertex's rows.

It starts from Laplacian editing with the same operator (the global step with every
:math:`R_k = I`, i.e. ``L p' = L p`` with the constraints; libigl's first iteration from the rest
shape) or from ``initial``, and stops when the relative energy decrease falls below ``tol`` or
after ``iterations``. The energy never increases: each step minimizes it over its own variables.

Anderson acceleration (Peng et al. 2018) treats one local/global step as a fixed-point map
``x -> G(x)`` of the free vertices and extrapolates from the last ``m`` steps; an accelerated
iterate whose energy is not below the previous one is replaced by the plain step ``G(x)`` (the
energy safeguard), so the energy stays monotone.

References:
    Sorkine, O., Alexa, M. (2007). As-rigid-as-possible surface modeling. In Proceedings of the
    Eurographics Symposium on Geometry Processing (SGP), 109-116.

    Chao, I., Pinkall, U., Sanan, P., Schroeder, P. (2010). A simple geometric model for elastic
    deformations. ACM Transactions on Graphics 29(4) (SIGGRAPH 2010), 38:1-38:6.

    Peng, Y., Deng, B., Zhang, J., Geng, F., Qin, W., Liu, L. (2018). Anderson acceleration for
    geometry optimization and physics simulation. ACM Transactions on Graphics 37(4)
    (SIGGRAPH 2018), 42:1-42:14.

    Jacobson, A., Panozzo, D., et al. libigl: a simple C++ geometry processing library
    (``arap_precomputation``, ``arap_solve``, ``arap_linear_block``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..core import validate as V
from .laplacian_editing import (
    DEVICE_BACKENDS,
    WEIGHTS,
    check_backend,
    check_components,
    check_mesh,
    constrained_indices,
    elements_of,
    factorize,
    half_cotangents,
    laplacian,
    nested_dissection,
    off_diagonal,
)

__all__ = ["ARAP", "arap_deform", "ENERGIES", "ACCELERATIONS", "MAX_ITERATIONS"]

ENERGIES = ("spokes", "spokes_and_rims")
ACCELERATIONS = (None, "anderson")
MAX_ITERATIONS = 100
"""Iterations of :meth:`ARAP.solve` with ``iterations=None`` when ``tol`` is not reached first."""
_SUM_THREADS = 1024  # threads of the device energy sum


def _split_flags(args: list, per_element: set[int]) -> list[bool]:
    return [i in per_element for i in range(len(args))]


def _spoke_cells(rest: np.ndarray, W: Any) -> dict[str, np.ndarray]:
    """Cells of the spokes energy from the sorted CSR weights ``W``: cell ``k`` = its row."""
    n = W.shape[0]
    a = np.repeat(np.arange(n), np.diff(W.indptr))
    b = W.indices.astype(np.int64)
    return {
        "start": W.indptr[:-1].astype(np.int32),
        "end": W.indptr[1:].astype(np.int32),
        "a": a.astype(np.int32),
        "b": b.astype(np.int32),
        "w": W.data.astype(np.float32),
        "rest": (rest[a] - rest[b]).astype(np.float32),
    }


def _rim_cells(
    rest: np.ndarray, faces: np.ndarray, face_weights: np.ndarray, W: Any
) -> dict[str, np.ndarray]:
    """Cells of the spokes-and-rims energy: the spokes of ``W`` plus, for every face around
    ``k``, its far edge with the face's weight of that edge (the corner ``k``'s half-cotangent)."""
    n = W.shape[0]
    own_s = np.repeat(np.arange(n), np.diff(W.indptr))
    a_s, b_s, w_s = own_s, W.indices.astype(np.int64), W.data
    own_r = faces.reshape(-1).astype(np.int64)  # corner c of face t owns the edge (c+1, c+2)
    a_r = faces[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    b_r = faces[:, [2, 0, 1]].reshape(-1).astype(np.int64)
    w_r = face_weights.reshape(-1)
    own = np.concatenate([own_s, own_r])
    order = np.argsort(own, kind="stable")
    a = np.concatenate([a_s, a_r])[order]
    b = np.concatenate([b_s, b_r])[order]
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(own, minlength=n), out=offsets[1:])
    return {
        "start": offsets[:-1].astype(np.int32),
        "end": offsets[1:].astype(np.int32),
        "a": a.astype(np.int32),
        "b": b.astype(np.int32),
        "w": np.concatenate([w_s, w_r])[order].astype(np.float32),
        "rest": (rest[a] - rest[b]).astype(np.float32),
    }


def _rows(owner: np.ndarray, index: np.ndarray, vectors: np.ndarray, count: int) -> dict[str, np.ndarray]:
    """Group rows ``(index, vector)`` by ``owner`` in ``[0, count)`` (CSR with start/end arrays)."""
    order = np.argsort(owner, kind="stable")
    offsets = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=count), out=offsets[1:])
    return {
        "start": offsets[:-1].astype(np.int32),
        "end": offsets[1:].astype(np.int32),
        "index": index[order].astype(np.int32),
        "vector": np.ascontiguousarray(vectors[order], dtype=np.float32).reshape(-1, 3)
        if vectors.ndim == 2
        else vectors[order].astype(np.float32),
    }


class _CellRotations:
    """The local step alone, numpy in and out: best rotations (and cell energies) of points.

    Used by :meth:`ARAP.energy` and by :class:`~warpdeform.surface.LaplacianEditing`'s
    alternating rotations.
    """

    def __init__(self, cells: dict[str, np.ndarray], n: int, device: Any, center: Any = None):
        import warp as wp

        self.device = device
        self.n = n
        self.center = np.zeros(3) if center is None else np.asarray(center, dtype=np.float64)
        arr = {}
        for key, dtype in (("start", wp.int32), ("end", wp.int32), ("a", wp.int32), ("b", wp.int32)):
            arr[key] = wp.array(cells[key], dtype=dtype, device=device)
        arr["w"] = wp.array(cells["w"], dtype=wp.float32, device=device)
        arr["rest"] = wp.array(cells["rest"], dtype=wp.vec3, device=device)
        self._cells = arr
        self.points = wp.zeros(n, dtype=wp.vec3, device=device)
        self.rotations = wp.zeros(n, dtype=wp.mat33, device=device)
        self.energies = wp.zeros(n, dtype=wp.float32, device=device)

    @classmethod
    def spokes(cls, rest: np.ndarray, W: Any, device: Any) -> _CellRotations:
        center = 0.5 * (rest.min(axis=0) + rest.max(axis=0))
        return cls(_spoke_cells(rest - center, W), len(rest), device, center)

    def inputs(self, points: Any) -> list:
        c = self._cells
        return [points, c["start"], c["end"], c["a"], c["b"], c["w"], c["rest"]]

    def run(self, points: np.ndarray) -> None:
        import warp as wp

        from ..kernels.surface.arap import arap_local_step_kernel

        p = np.asarray(points, dtype=np.float64) - self.center
        self.points.assign(wp.array(p.astype(np.float32), dtype=wp.vec3, device=self.device))
        wp.launch(
            arap_local_step_kernel,
            dim=self.n,
            inputs=self.inputs(self.points),
            outputs=[self.rotations, self.energies],
            device=self.device,
        )

    def fit(self, points: np.ndarray) -> np.ndarray:
        """``(n, 3, 3)`` float64: the rotation of each cell for ``points``."""
        self.run(points)
        return self.rotations.numpy().astype(np.float64)

    def energy(self, points: np.ndarray) -> float:
        """Total energy with the best rotations (float64 sum of the float32 cell energies)."""
        self.run(points)
        return float(np.sum(self.energies.numpy(), dtype=np.float64))


class _GlobalSolve:
    """``Q_ff x = rhs`` for the ``(m, 3)`` float64 device arrays, through the factorization of
    :func:`warpdeform.linalg.factorize` made once.

    - ``"scipy"``: SuperLU on the host (float64), in the constructor's nested-dissection order.
      On the CPU device the Warp arrays are numpy views (no copy); on a CUDA device the
      right-hand side (3 m float64) is copied to the host and the solution back, each call.
    - ``"cholespy"``: CHOLMOD on the CPU (numpy views); on CUDA its triangular solves run on the
      device arrays (no host copy).
    - ``"warp"``: Warp's CG on the device, warm-started from the previous solution.
    - ``"schur"``: dense Schur complements over a dissection of the free vertices
      (:mod:`warpdeform.linalg.schur`), on the device: no triangular solves, no host copy.
    """

    def __init__(self, Q: Any, backend: str, rhs: Any, solution: Any, points: Any = None):
        self.backend = backend
        self.device = rhs.device
        self.rhs = rhs
        self.solution = solution
        on_device = backend in DEVICE_BACKENDS or (backend == "cholespy" and self.device.is_cuda)
        self._fac = factorize(
            Q, backend, ordering="natural", device=self.device if on_device else None, points=points
        )
        if self.device.is_cpu and backend not in DEVICE_BACKENDS:
            self._b, self._x = rhs.numpy(), solution.numpy()  # views of the CPU arrays
        else:
            self._b, self._x = rhs, solution

    def __call__(self) -> None:
        self._fac.solve(self._b, out=self._x)


class ARAP:
    r"""As-rigid-as-possible deformation with the constrained vertices moved, prefactored.

    The constructor validates the mesh and constraints, builds the cells, the right-hand-side
    rows and ``-L`` on the free vertices, factorizes it once and allocates every device buffer;
    :meth:`solve` and :meth:`drag` then only upload the constrained positions and iterate: no
    device allocation and no refactorization (``tests/test_arap.py`` checks it; on the host,
    SuperLU returns each solution in a fresh array that is copied into the buffers). On the CPU
    the per-vertex launches are split over the cores (:mod:`warpdeform.core.launch`).

    Args:
        mesh: a :class:`~warpdeform.geometry.Mesh` (edge-manifold, no duplicated or degenerate
            faces) or a :class:`~warpdeform.geometry.TetMesh` (volumetric ARAP with tet cotangent
            weights; ``energy="spokes"`` only). Isolated vertices are kept at their rest position.
        constrained: ``(k,)`` integer indices of the constrained vertices (fixed and handles), each
            once, at least one in every connected component.
        weights: ``"cotan"`` or ``"uniform"`` edge weights.
        energy: ``"spokes"`` or ``"spokes_and_rims"`` (see the module docstring).
        acceleration: ``None`` or ``"anderson"`` (the default of :meth:`solve`).
        anderson_depth: number ``m`` of stored differences of Anderson acceleration (1 to 8).
        backend: the global solve: ``"scipy"`` (SuperLU, float64, on the host: on a CUDA device
            each iteration copies the 3 n_free float64 right-hand side to the host and the
            solution back), ``"cholespy"`` (CHOLMOD on the CPU; on CUDA cholespy's solver works on
            the device arrays, so the whole iteration stays on the GPU) or ``"warp"`` (Warp's
            conjugate gradients on the device, warm-started from the previous solve; slow on the
            CPU device) or ``"schur"`` (a direct solve by dense Schur complements over a dissection
            of the mesh, :mod:`warpdeform.linalg.schur`: its kernels read a few GB per solve at
            100k vertices at the GPU's bandwidth, with no chain of dependent rows; the fastest
            choice on a GPU up to a few hundred thousand free vertices; slow on the CPU device,
            and its precompute, a dense inverse of the separator's Schur complement, takes
            seconds to minutes). Only energies (and Anderson's small least-squares system) reach the host.
        device: Warp device of the local step and the right-hand side (``None``: Warp's default).

    Attributes:
        last_energies: ``(K,)`` float64, the energy after each iteration of the last solve.
        last_initial_energy: energy of the starting point of the last solve.
        last_times: ``(K,)`` seconds from the start of the last solve's first iteration to the end
            of each iteration, synchronized each iteration on the CPU, with ``tol > 0`` or with
            Anderson acceleration; otherwise (CUDA, ``tol = 0``) the synchronized total divided
            evenly (the loop then never waits for the device).
        last_iterations: iterations the last solve ran.
        last_rejected: Anderson iterates the safeguard replaced by the plain step.
        points: ``(n,)`` ``wp.vec3`` device array of the last result, relative to :attr:`origin`.
        origin: ``(3,)`` float64 centre of the rest shape's bounding box; device points are stored
            relative to it (float32 keeps its precision far from the origin).

    Raises:
        TypeError: ``mesh`` is not a Mesh or TetMesh.
        ValueError: non-manifold edges, duplicated or degenerate elements, a component without a
            constrained vertex, bad constraint indices or options.
        ImportError: ``backend="cholespy"`` without cholespy.
    """

    def __init__(
        self,
        mesh: Any,
        constrained: Any,
        *,
        weights: str = "cotan",
        energy: str = "spokes",
        acceleration: str | None = None,
        anderson_depth: int = 5,
        backend: str = "scipy",
        device: Any = None,
    ):
        import warp as wp

        from ..core.device import get_device
        from ..core.launch import RecordedLaunch

        t0 = time.perf_counter()
        self.mesh = check_mesh(mesh)
        self.weights = V.choice("weights", weights, WEIGHTS)
        self.energy_type = V.choice("energy", energy, ENERGIES)
        self.tets = type(mesh).__name__ == "TetMesh"
        if self.tets and self.energy_type != "spokes":
            raise ValueError(
                "energy='spokes_and_rims' is defined for triangle meshes; use energy='spokes' for a TetMesh"
            )
        self.acceleration = self._check_acceleration(acceleration)
        self.anderson_depth = V.positive_int("anderson_depth", anderson_depth)
        if self.anderson_depth > 8:
            raise ValueError(f"anderson_depth must be at most 8, got {self.anderson_depth}")
        self.backend = check_backend(backend)
        self.device = dev = get_device(device)
        n = self.vertex_count = self.mesh.vertex_count
        self.constrained = constrained_indices(constrained, n)
        self.isolated = check_components(self.mesh, self.constrained)
        rest = np.asarray(self.mesh.vertices, dtype=np.float64)
        self.origin = 0.5 * (rest.min(axis=0) + rest.max(axis=0))
        rest_c = rest - self.origin

        # weights, cells and the system matrix Q = -L
        faces = elements_of(self.mesh)
        if self.energy_type == "spokes_and_rims":
            fw = half_cotangents(rest, faces) if self.weights == "cotan" else np.full(faces.shape, 0.5)
            import scipy.sparse as sp

            pairs_i = faces[:, [1, 2, 0]].reshape(-1)
            pairs_j = faces[:, [2, 0, 1]].reshape(-1)
            w = fw.reshape(-1)
            W = sp.coo_matrix(
                (np.r_[w, w], (np.r_[pairs_i, pairs_j], np.r_[pairs_j, pairs_i])), shape=(n, n)
            ).tocsr()
            W.sum_duplicates()
            W.sort_indices()
            cells = _rim_cells(rest_c, faces, fw, W)
        else:
            W = off_diagonal(laplacian(self.mesh, self.weights))
            cells = _spoke_cells(rest_c, W)
        self._W = W
        fixed = np.zeros(n, dtype=bool)
        fixed[self.constrained] = True
        fixed[self.isolated] = True
        import scipy.sparse as sp

        Q = (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()  # -L
        free = np.flatnonzero(~fixed)
        # the free unknowns in a fill-reducing order: the factor (and the solve) shrink
        free = free[nested_dissection(rest[free], Q[free][:, free])]
        self.free = free.astype(np.int32)
        self.free_count = m = len(free)
        position = np.full(n, -1, dtype=np.int64)
        position[free] = np.arange(m)
        self._Q_free = Q[free][:, free].tocsc()

        # right-hand-side rows of the free vertices
        owner = np.repeat(np.arange(n), np.diff(W.indptr))
        nbr = W.indices.astype(np.int64)
        if self.energy_type == "spokes":
            v = 0.5 * W.data[:, None] * (rest_c[owner] - rest_c[nbr])
            own_sum = np.zeros((n, 3))
            np.add.at(own_sum, owner, v)
            row_owner = np.concatenate([np.arange(n), owner])
            row_index = np.concatenate([np.arange(n), nbr])
            row_vec = np.concatenate([own_sum, v])
        else:
            corner_owner = faces.reshape(-1).astype(np.int64)
            f1 = faces[:, [1, 2, 0]].reshape(-1)
            f2 = faces[:, [2, 0, 1]].reshape(-1)
            w1 = fw[:, [2, 0, 1]].reshape(-1)  # edge (c, c+1) faces corner c+2
            w2 = fw[:, [1, 2, 0]].reshape(-1)  # edge (c, c+2) faces corner c+1
            pc = rest_c[corner_owner]
            row_vec = (w1[:, None] * (pc - rest_c[f1]) + w2[:, None] * (pc - rest_c[f2])) / 3.0
            row_owner = corner_owner
            row_index = np.repeat(np.arange(len(faces)), 3)
        keep = position[row_owner] >= 0
        rows = _rows(position[row_owner[keep]], row_index[keep], row_vec[keep], m)
        nbr_fixed = fixed[nbr] & (position[owner] >= 0)
        frows = _rows(position[owner[nbr_fixed]], nbr[nbr_fixed], W.data[nbr_fixed], m)

        # device buffers
        A = lambda x, dtype: wp.array(x, dtype=dtype, device=dev)  # noqa: E731
        self._rest_points = A(rest_c.astype(np.float32), wp.vec3)
        self.points = wp.clone(self._rest_points)
        self._cells = {k: A(cells[k], wp.int32) for k in ("start", "end", "a", "b")}
        self._cells["w"] = A(cells["w"], wp.float32)
        self._cells["rest"] = A(cells["rest"], wp.vec3)
        self.rotations = wp.zeros(n, dtype=wp.mat33, device=dev)
        self._energies = wp.zeros(n, dtype=wp.float32, device=dev)
        self._faces = A(faces, wp.int32) if self.energy_type == "spokes_and_rims" else None
        self._face_sums = (
            wp.zeros(len(faces), dtype=wp.mat33, device=dev)
            if self.energy_type == "spokes_and_rims"
            else None
        )
        self._rhs_rows = {
            "start": A(rows["start"], wp.int32),
            "end": A(rows["end"], wp.int32),
            "index": A(rows["index"], wp.int32),
            "vector": A(rows["vector"], wp.vec3),
        }
        self._fixed_rows = {
            "start": A(frows["start"], wp.int32),
            "end": A(frows["end"], wp.int32),
            "index": A(frows["index"] if len(frows["index"]) else np.zeros(1, np.int32), wp.int32),
            "weight": A(frows["vector"] if len(frows["vector"]) else np.zeros(1, np.float32), wp.float32),
        }
        self._free_index = A(self.free if m else np.zeros(1, np.int32), wp.int32)
        self._constrained_index = A(self.constrained, wp.int32)
        self._handle_values = wp.zeros(len(self.constrained), dtype=wp.vec3, device=dev)
        self._handle_host = (
            wp.zeros(len(self.constrained), dtype=wp.vec3, device="cpu", pinned=True)
            if dev.is_cuda
            else self._handle_values
        )
        self._rhs = wp.zeros((max(m, 1), 3), dtype=wp.float64, device=dev)
        self._solution = wp.zeros((max(m, 1), 3), dtype=wp.float64, device=dev)
        self._current = wp.zeros((max(m, 1), 3), dtype=wp.float64, device=dev)
        self._energy_history = wp.zeros(MAX_ITERATIONS + 2, dtype=wp.float64, device=dev)
        self._energy_host = wp.zeros(1, dtype=wp.float64, device="cpu", pinned=dev.is_cuda)
        self._anderson: dict[str, Any] | None = None
        self._allocate_anderson()

        # recorded launches (CPU: split over threads where each argument is per element)
        from ..kernels.surface import arap as K

        c = self._cells
        local_args = [
            self.points,
            c["start"],
            c["end"],
            c["a"],
            c["b"],
            c["w"],
            c["rest"],
            self.rotations,
            self._energies,
        ]
        self._local = RecordedLaunch(
            K.arap_local_step_kernel,
            n,
            local_args[:7],
            local_args[7:],
            dev,
            _split_flags(local_args, {1, 2, 7, 8}),
        )
        table = self._face_sums if self.energy_type == "spokes_and_rims" else self.rotations
        r, f = self._rhs_rows, self._fixed_rows
        rhs_args = [table, self.points, r["start"], r["end"], r["index"], r["vector"]]
        rhs_args += [f["start"], f["end"], f["index"], f["weight"], self._rhs]
        self._rhs_launch = (
            RecordedLaunch(
                K.arap_rhs_kernel,
                m,
                rhs_args[:10],
                rhs_args[10:],
                dev,
                _split_flags(rhs_args, {2, 3, 6, 7, 10}),
            )
            if m
            else None
        )
        self._face_launch = (
            RecordedLaunch(
                K.face_rotation_sum_kernel,
                len(faces),
                [self.rotations, self._faces],
                [self._face_sums],
                dev,
                [False, True, True],
            )
            if self.energy_type == "spokes_and_rims"
            else None
        )
        self._scatter_solution = (
            RecordedLaunch(
                K.scatter_free_kernel,
                m,
                [self._solution, self._free_index],
                [self.points],
                dev,
                [True, True, False],
            )
            if m
            else None
        )
        self._scatter_current = (
            RecordedLaunch(
                K.scatter_free_kernel,
                m,
                [self._current, self._free_index],
                [self.points],
                dev,
                [True, True, False],
            )
            if m
            else None
        )
        ad = self._anderson
        self._anderson_update = (
            RecordedLaunch(
                K.anderson_update_kernel,
                m,
                [self._current, self._solution, -1],
                [ad["f_prev"], ad["g_prev"], ad["dF"], ad["dG"]],
                dev,
                [True, True, False, True, True, True, True],
            )
            if m
            else None
        )
        theta = ad["theta"] if dev.is_cuda else ad["theta_host"]
        self._anderson_mix_launch = (
            RecordedLaunch(
                K.anderson_mix_kernel,
                m,
                [self._solution, ad["dG"], theta, 0],
                [self._current],
                dev,
                [True, True, False, False, True],
            )
            if m
            else None
        )
        self._solve = (
            _GlobalSolve(self._Q_free, self.backend, self._rhs, self._solution, rest[free]) if m else None
        )
        self._checker: _CellRotations | None = None
        self.last_energies = np.zeros(0)
        self.last_initial_energy = float("nan")
        self.last_times = np.zeros(0)
        self.last_iterations = 0
        self.last_rejected = 0
        self._has_result = False
        self.precompute_seconds = time.perf_counter() - t0

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _check_acceleration(acceleration: Any) -> str | None:
        if acceleration not in ACCELERATIONS:
            raise ValueError(f"acceleration must be None or 'anderson'; got {acceleration!r}")
        return acceleration

    def _allocate_anderson(self) -> None:
        import warp as wp

        dev, m, depth = self.device, max(self.free_count, 1), self.anderson_depth
        self._anderson = {
            "f_prev": wp.zeros(m, dtype=wp.vec3d, device=dev),
            "g_prev": wp.zeros(m, dtype=wp.vec3d, device=dev),
            "dF": wp.zeros((m, depth), dtype=wp.vec3d, device=dev),
            "dG": wp.zeros((m, depth), dtype=wp.vec3d, device=dev),
            "dots": wp.zeros(16, dtype=wp.float64, device=dev),
            "dots_host": wp.zeros(16, dtype=wp.float64, device="cpu", pinned=dev.is_cuda),
            "theta": wp.zeros(depth, dtype=wp.float64, device=dev),
            "theta_host": wp.zeros(depth, dtype=wp.float64, device="cpu", pinned=dev.is_cuda),
            "gram": np.zeros((depth, depth)),
        }
        if dev.is_cpu:  # numpy views for the dot products (BLAS on the host memory)
            ad = self._anderson
            ad["dF_np"] = ad["dF"].numpy()  # (m, depth, 3)
            ad["f_np"] = ad["f_prev"].numpy()  # (m, 3)

    def _set_constrained(self, positions: Any) -> None:
        import warp as wp

        from ..kernels.surface.arap import set_rows_kernel

        k = len(self.constrained)
        if V.is_warp_array(positions):
            if positions.dtype != wp.vec3 or positions.shape != (k,):
                raise ValueError(
                    f"positions must be a wp.array of {k} wp.vec3, got {positions.shape} {positions.dtype}"
                )
            host = positions.numpy().astype(np.float64)
            V.check_finite("positions", host)
            self._handle_host.numpy()[:] = host - self.origin
        else:
            u = V.points_array("positions", positions, k)
            self._handle_host.numpy()[:] = u - self.origin
        if self.device.is_cuda:
            wp.copy(self._handle_values, self._handle_host)
        wp.launch(
            set_rows_kernel,
            dim=k,
            inputs=[self._handle_values, self._constrained_index],
            outputs=[self.points],
            device=self.device,
        )

    def _local_step(self) -> None:
        """Rotations and cell energies of the current points."""
        self._local.launch()

    def _assemble_rhs(self) -> None:
        if self._face_launch is not None:
            self._face_launch.launch()
        self._rhs_launch.launch()

    def _global_solve(self) -> None:
        self._solve()

    def _iteration_energy(self, slot: int, read: bool) -> float:
        """Sum of the cell energies (float64); stored in the device history on CUDA."""
        import warp as wp

        if self.device.is_cpu:
            return float(np.sum(self._energies.numpy(), dtype=np.float64))
        from ..kernels.surface.arap import strided_sum_kernel

        wp.launch(
            strided_sum_kernel,
            dim=_SUM_THREADS,
            inputs=[self._energies, _SUM_THREADS, slot],
            outputs=[self._energy_history],
            device=self.device,
        )
        if not read:
            return float("nan")
        wp.copy(self._energy_host, self._energy_history, src_offset=slot, count=1)
        wp.synchronize_device(self.device)
        return float(self._energy_host.numpy()[0])

    def _plain_global_step(self) -> None:
        """Right-hand side from the current rotations, solve, scatter into the points."""
        if self.free_count == 0:
            return
        self._assemble_rhs()
        self._global_solve()
        self._scatter_solution.launch()

    # ------------------------------------------------------------------ public API
    def solve(
        self,
        positions: Any,
        *,
        iterations: int | None = None,
        tol: float = 1e-4,
        initial: Any = None,
        acceleration: Any = "default",
        out: Any = None,
    ) -> Any:
        r"""Deform with the constrained vertices at ``positions``.

        Args:
            positions: ``(k, 3)`` float target positions of the constrained vertices, in the order
                of ``constrained`` (or a ``wp.array`` of ``k`` ``wp.vec3``).
            iterations: most local/global iterations (``None``: :data:`MAX_ITERATIONS`).
            tol: stop when the relative energy decrease ``(E_{k-1} - E_k) / |E_{k-1}|`` falls below
                ``tol`` (>= 0; ``0`` runs exactly ``iterations``). (With obtuse triangles some
                cotangent weights are negative and ``E`` can be negative, as in libigl.)
            initial: starting point: ``None`` (Laplacian editing with the same operator:
                ``L p' = L p`` with the constraints), ``"last"`` (the previous result; the rest
                shape before any solve) or an ``(n, 3)`` array (its constrained rows replaced).
            acceleration: ``None`` or ``"anderson"``; by default the constructor's.
            out: optional ``(n, 3)`` numpy float array or ``wp.array`` of ``n`` ``wp.vec3`` on this
                device to write the result into (no allocation).

        Returns:
            ``(n, 3)`` float64 numpy array (or ``out``). :attr:`last_energies` holds the energy
            after each iteration.

        Raises:
            ValueError: wrong shape or non-finite ``positions`` or ``initial``, bad options.
        """
        import warp as wp

        accel = self.acceleration if acceleration == "default" else self._check_acceleration(acceleration)
        if iterations is None:
            iterations = MAX_ITERATIONS
        iterations = V.positive_int("iterations", iterations, minimum=0)
        if iterations > MAX_ITERATIONS:
            raise ValueError(f"iterations must be at most {MAX_ITERATIONS}, got {iterations}")
        tol = V.nonnegative_float("tol", tol)
        if isinstance(initial, str):
            if initial != "last":
                raise ValueError(f"initial must be None, 'last' or an (n, 3) array; got {initial!r}")
            start = "last"
        elif initial is None:
            start = "laplacian"
        else:
            init = V.points_array("initial", initial, self.vertex_count)
            start = "array"
        if start == "array":
            self.points.assign(
                wp.array((init - self.origin).astype(np.float32), dtype=wp.vec3, device=self.device)
            )
        elif start == "laplacian" or not self._has_result:
            wp.copy(self.points, self._rest_points)
        self._set_constrained(positions)
        if start == "laplacian":
            from ..kernels.surface.arap import fill_identity_kernel

            wp.launch(
                fill_identity_kernel, dim=self.vertex_count, outputs=[self.rotations], device=self.device
            )
            self._plain_global_step()
        return self._iterate(iterations, tol, accel, out)

    def drag(self, positions: Any, *, iterations: int = 2, out: Any = None) -> Any:
        """One interactive frame: :meth:`solve` warm-started from the last result, exactly
        ``iterations`` iterations (``tol=0``), with the constructor's acceleration.

        Args:
            positions: ``(k, 3)`` new positions of the constrained vertices.
            iterations: iterations this frame (>= 1).
            out: as in :meth:`solve`.
        """
        iterations = V.positive_int("iterations", iterations)
        return self.solve(positions, iterations=iterations, tol=0.0, initial="last", out=out)

    def _iterate(self, iterations: int, tol: float, accel: str | None, out: Any) -> Any:
        import warp as wp

        from ..kernels.surface import arap as K

        cpu = self.device.is_cpu
        anderson = accel == "anderson" and self.free_count > 0
        # energies come to the host every iteration on the CPU, for the tolerance test and for the
        # Anderson safeguard; otherwise (CUDA, tol = 0, no acceleration) they stay on the device
        # until the end, and the loop runs without a host synchronization
        read = cpu or tol > 0.0 or anderson
        if not cpu:
            self._energy_history.zero_()
        if anderson:
            wp.launch(
                K.gather_free_kernel,
                dim=self.free_count,
                inputs=[self.points, self._free_index],
                outputs=[self._current],
                device=self.device,
            )
        self._local_step()
        e_prev = self._iteration_energy(0, True)
        self.last_initial_energy = e_prev
        energies = []
        times = []
        count = 0  # Anderson columns in use
        slot = -1  # last column written
        have_prev = False
        rejected = 0
        t0 = time.perf_counter()
        for k in range(1, iterations + 1):
            if self.free_count == 0:
                break
            self._assemble_rhs()
            self._global_solve()
            accelerated = False
            if anderson:
                if have_prev:
                    slot = (slot + 1) % self.anderson_depth
                    count = min(count + 1, self.anderson_depth)
                self._anderson_update.set_param(2, slot if have_prev else -1)
                self._anderson_update.launch()
                if have_prev:
                    self._anderson_mix(slot, count)
                    accelerated = True
                else:
                    wp.copy(self._current, self._solution)
                have_prev = True
                self._scatter_current.launch()
            else:
                self._scatter_solution.launch()
            self._local_step()
            e = self._iteration_energy(k, read)
            if accelerated and read and e > e_prev:
                # safeguard: the plain step G(x) instead (its energy is at most the previous one)
                rejected += 1
                wp.copy(self._current, self._solution)
                self._scatter_current.launch()
                self._local_step()
                if not cpu:
                    self._energy_history.zero_()
                e = self._iteration_energy(k, read)
                count, slot = 0, -1  # restart the history from this plain step
            energies.append(e)
            if read:
                times.append(time.perf_counter() - t0)
            # |E| in the test: with obtuse triangles some cotangent weights are negative and the
            # energy (libigl's too) can be below zero
            if tol > 0.0 and (e_prev - e) <= tol * abs(e_prev):
                break
            e_prev = e
        if not read and energies:
            hist = self._energy_history.numpy()  # synchronizes
            total = time.perf_counter() - t0
            energies = [float(v) for v in hist[1 : len(energies) + 1]]
            times = list(total * np.arange(1, len(energies) + 1) / len(energies))
        self.last_energies = np.asarray(energies, dtype=np.float64)
        self.last_times = np.asarray(times, dtype=np.float64)
        self.last_iterations = len(energies)
        self.last_rejected = rejected
        self._has_result = True
        return self._output(out)

    def _anderson_mix(self, slot: int, count: int) -> None:
        """Least-squares coefficients on the host, then the mixed iterate into ``_current``."""
        import warp as wp

        from ..kernels.surface.arap import anderson_dots_kernel

        ad = self._anderson
        if self.device.is_cuda:
            ad["dots"].zero_()
            wp.launch(
                anderson_dots_kernel,
                dim=_SUM_THREADS,
                inputs=[ad["dF"], ad["f_prev"], slot, count, _SUM_THREADS],
                outputs=[ad["dots"]],
                device=self.device,
            )
            wp.copy(ad["dots_host"], ad["dots"])
            wp.synchronize_device(self.device)
            dots = ad["dots_host"].numpy()
        else:
            dots = ad["dots_host"].numpy()
            cols = ad["dF_np"][:, :count]
            np.einsum("ijk,ik->j", cols, ad["dF_np"][:, slot], out=dots[:count])
            np.einsum("ijk,ik->j", cols, ad["f_np"], out=dots[8 : 8 + count])
        G = ad["gram"]
        G[slot, :count] = dots[:count]
        G[:count, slot] = dots[:count]
        M = G[:count, :count]
        rhs = dots[8 : 8 + count]
        scale = max(float(np.trace(M)), 1e-300)
        try:
            theta = np.linalg.solve(M + 1e-10 * scale * np.eye(count), rhs)
        except np.linalg.LinAlgError:
            theta = np.zeros(count)
        th = ad["theta_host"].numpy()
        th[:count] = theta
        if self.device.is_cuda:
            wp.copy(ad["theta"], ad["theta_host"])
        self._anderson_mix_launch.set_param(3, count)
        self._anderson_mix_launch.launch()

    def _output(self, out: Any) -> Any:
        import warp as wp

        if out is None:
            return self.points.numpy().astype(np.float64) + self.origin
        if V.is_warp_array(out):
            if out.dtype != wp.vec3 or out.shape != (self.vertex_count,) or out.device != self.device:
                raise ValueError(
                    f"out must be a wp.array of {self.vertex_count} wp.vec3 on {self.device}, got "
                    f"{out.shape} {out.dtype} on {out.device}"
                )
            from ..kernels.surface.arap import offset_points_kernel

            wp.launch(
                offset_points_kernel,
                dim=self.vertex_count,
                inputs=[self.points, wp.vec3(*self.origin.astype(np.float32))],
                outputs=[out],
                device=self.device,
            )
            return out
        if not isinstance(out, np.ndarray) or out.shape != (self.vertex_count, 3) or out.dtype.kind != "f":
            raise ValueError(f"out must be a float numpy array of shape ({self.vertex_count}, 3)")
        np.add(self.points.numpy(), self.origin, out=out, casting="unsafe")
        return out

    def energy(self, points: Any) -> float:
        r"""The ARAP energy of ``points`` with their best rotations,
        :math:`E = \sum_k \sum_{(a,b) \in \mathcal{C}_k} w_{ab} \|(p'_a - p'_b) - R_k(p_a - p_b)\|^2`.

        Args:
            points: ``(n, 3)`` float vertex positions.

        Returns:
            The energy (float32 cell energies summed in float64). Cotangent weights are negative
            across edges facing obtuse angles (summing to below zero on some non-Delaunay meshes:
            the bumpy plane, Igea, the armadillo), so the energy can be negative, as libigl's.
        """
        p = V.points_array("points", points, self.vertex_count)
        if self._checker is None:
            c = {
                "start": self._cells["start"].numpy(),
                "end": self._cells["end"].numpy(),
                "a": self._cells["a"].numpy(),
                "b": self._cells["b"].numpy(),
                "w": self._cells["w"].numpy(),
                "rest": self._cells["rest"].numpy(),
            }
            self._checker = _CellRotations(c, self.vertex_count, self.device, self.origin)
        return self._checker.energy(p)

    def __repr__(self) -> str:
        return (
            f"ARAP(vertex_count={self.vertex_count}, constrained={len(self.constrained)}, "
            f"energy={self.energy_type!r}, weights={self.weights!r}, acceleration={self.acceleration!r}, "
            f"backend={self.backend!r}, device={self.device.alias!r})"
        )


def arap_deform(mesh: Any, constrained: Any, positions: Any, **kwargs: Any) -> np.ndarray:
    """One-off :class:`ARAP`: ``ARAP(mesh, constrained, **options).solve(positions, ...)``.

    Keyword arguments ``iterations``, ``tol`` and ``initial`` go to :meth:`ARAP.solve`, the rest
    to the constructor.
    """
    solve_kw = {k: kwargs.pop(k) for k in ("iterations", "tol", "initial") if k in kwargs}
    return ARAP(mesh, constrained, **kwargs).solve(positions, **solve_kw)
