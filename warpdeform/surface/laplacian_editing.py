r"""Laplacian surface editing: move a few vertices, keep every vertex's Laplacian coordinate.

With the normalized Laplacian :math:`\mathcal{L} = I - D^{-1} W` (``W`` the edge weights, ``D``
their row sums), the rest shape's Laplacian coordinates are :math:`\delta = \mathcal{L} V`, and
the edited shape minimizes

.. math:: E(V') = \sum_i \| T_i \delta_i - \mathcal{L}(V')_i \|^2
    \quad\text{s.t.}\quad v'_c = u_c \;(c \in C)

with the constraints hard (eliminated) or soft (the penalty
:math:`w^2 \sum_{c \in C} \|v'_c - u_c\|^2` added). ``T_i`` says how the coordinates may turn:

- ``rotations=None``: :math:`T_i = I` (plain Laplacian editing: one linear solve; the details keep
  their rest orientation, so they shear under large rotations of the handle);
- ``"alternating"``: :math:`T_i = R_i`, rotations re-fitted to the current solution's one-rings
  (the orthogonal Procrustes fit :math:`R_i = \arg\min_R \sum_j w_{ij} \|e'_{ij} - R e_{ij}\|^2`,
  ARAP's local step) and the linear solve repeated (Su's lecture, "alternating optimization");
- ``"linearized"``: :math:`T_i` the linearized similarity :math:`T_i \delta = s_i \delta + h_i
  \times \delta` of Sorkine et al. (2004), whose ``(s_i, h_i)`` (and a translation) best map the
  rest one-ring :math:`\{v_i\} \cup N(i)` onto the unknown one. They are linear in ``V'``, so the
  energy stays quadratic: one (3n x 3n) solve. The linearization holds for small rotations.

References:
    Sorkine, O., Cohen-Or, D., Lipman, Y., Alexa, M., Roessl, C., Seidel, H.-P. (2004).
    Laplacian surface editing. In Proceedings of the Eurographics/ACM SIGGRAPH Symposium on
    Geometry Processing (SGP), 175-184.

    Botsch, M., Sorkine, O. (2008). On linear variational surface deformation methods. IEEE
    Transactions on Visualization and Computer Graphics 14(1), 213-230.

    Sorkine, O., Alexa, M. (2007). As-rigid-as-possible surface modeling. In Proceedings of the
    Eurographics Symposium on Geometry Processing (SGP), 109-116 (the rotation fit).

This module also holds the checks and operators shared with :mod:`warpdeform.surface.arap`
(mesh topology, constraint indices, components, Laplacians, the factorization).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import validate as V

__all__ = ["LaplacianEditing", "laplacian_edit", "edge_length_error"]

WEIGHTS = ("cotan", "uniform")
ROTATIONS = (None, "alternating", "linearized")
BACKENDS = ("scipy", "cholespy", "warp", "schur")
DEVICE_BACKENDS = ("warp", "schur")  # solve on a Warp device whatever the device (CPU included)
_SHOWN = 8  # indices named in an error message


# ============================================================================ shared checks
def _is_tet_mesh(mesh: Any) -> bool:
    return type(mesh).__name__ == "TetMesh" and hasattr(mesh, "tets")


def check_mesh(mesh: Any, name: str = "mesh") -> Any:
    """Validate a triangle ``Mesh`` (or a ``TetMesh`` when ``tets_ok``) for a global solve.

    Refused, each with a message that names the problem and example indices: non-manifold edges
    (shared by more than two faces), duplicated faces or tets (the same vertices, in any order),
    degenerate faces or tets (a repeated vertex or zero area/volume, whose cotangents are
    infinite). Isolated vertices (used by no face) are accepted: the solvers keep them in place.
    """
    from ..geometry.mesh import Mesh

    if _is_tet_mesh(mesh):
        elements = np.asarray(mesh.tets)
        kind = "tets"
    elif isinstance(mesh, Mesh):
        elements = np.asarray(mesh.faces)
        kind = "faces"
    else:
        hint = " (wrap it with Mesh.from_trimesh)" if type(mesh).__name__ == "Trimesh" else ""
        raise TypeError(
            f"{name} must be a warpdeform.geometry.Mesh or TetMesh, got {type(mesh).__name__}{hint}"
        )
    keys = np.sort(elements, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    if np.any(counts > 1):
        inverse = inverse.reshape(-1)
        group = int(np.flatnonzero(counts > 1)[0])
        a, b = (int(i) for i in np.flatnonzero(inverse == group)[:2])
        extra = int(np.sum(counts[counts > 1] - 1))
        raise ValueError(
            f"{name} has {extra} duplicated {kind}: {kind} {a} and {b} repeat the vertices "
            f"{elements[a].tolist()}; remove the duplicates"
        )
    if kind == "faces":
        bad = np.flatnonzero(mesh.edge_face_counts > 2)
        if len(bad):
            e = mesh.edges[bad[0]].tolist()
            raise ValueError(
                f"{name} has {len(bad)} non-manifold edges (shared by more than two faces), e.g. the edge "
                f"{tuple(e)} in {int(mesh.edge_face_counts[bad[0]])} faces; these solvers need an "
                "edge-manifold mesh"
            )
        degenerate = mesh.degenerate_faces()
    else:
        degenerate = mesh.degenerate_tets()
    if len(degenerate):
        shown = ", ".join(str(int(i)) for i in degenerate[:_SHOWN])
        more = f", ... ({len(degenerate) - _SHOWN} more)" if len(degenerate) > _SHOWN else ""
        what = "zero volume" if kind == "tets" else "zero area"
        raise ValueError(
            f"{name} has {len(degenerate)} degenerate {kind} (a repeated vertex or {what}): [{shown}{more}]; "
            "their cotangent weights are infinite: remove them"
        )
    return mesh


def elements_of(mesh: Any) -> np.ndarray:
    """Faces ``(m, 3)`` or tets ``(T, 4)``, int32."""
    return np.asarray(mesh.tets if _is_tet_mesh(mesh) else mesh.faces, dtype=np.int32)


def vertex_indices(name: str, x: Any, vertex_count: int, *, need: str) -> np.ndarray:
    """Validate ``(k,)`` vertex indices ``x`` (called ``name`` in the messages): integers in range,
    at least one, none repeated (``need`` completes the message for an empty array: what the
    method needs and why)."""
    if V.is_warp_array(x):
        x = x.numpy()
    arr = np.asarray(x) if not isinstance(x, (list, tuple)) or len(x) else np.zeros(0, dtype=np.int32)
    if arr.size == 0:
        raise ValueError(f"{name} is empty: {need}")
    idx = V.index_array(
        name, arr, (None,), upper=vertex_count, upper_name=f"the mesh has {vertex_count} vertices"
    )
    values, counts = np.unique(idx, return_counts=True)
    if np.any(counts > 1):
        v = int(values[np.flatnonzero(counts > 1)[0]])
        where = np.flatnonzero(idx == v)[:2].tolist()
        raise ValueError(
            f"{name} repeats vertex {v} (at positions {where[0]} and {where[1]}); give each vertex once"
        )
    return idx


def constrained_indices(constrained: Any, vertex_count: int) -> np.ndarray:
    """Validate the constrained vertex indices: integers in range, at least one, none repeated."""
    return vertex_indices(
        "constrained",
        constrained,
        vertex_count,
        need="the solution is determined only up to a translation; constrain at least one vertex of "
        "every connected component",
    )


def vertex_graph(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(edges (e, 2) int64, used (n,) bool)``: the unique mesh edges and which vertices an element uses."""
    el = elements_of(mesh)
    n = mesh.vertex_count
    used = np.zeros(n, dtype=bool)
    used[el.ravel()] = True
    return np.asarray(mesh.edges, dtype=np.int64), used


def check_components(mesh: Any, constrained: np.ndarray) -> np.ndarray:
    """Raise when a connected component (of used vertices) holds no constrained vertex; return
    the isolated vertices (used by no element), which the solvers keep in place."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges, used = vertex_graph(mesh)
    n = mesh.vertex_count
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    has = np.zeros(count, dtype=bool)
    has[labels[constrained]] = True
    comp_used = np.zeros(count, dtype=bool)
    comp_used[labels[used]] = True
    bad = np.flatnonzero(comp_used & ~has)
    if len(bad):
        c = int(bad[0])
        members = np.flatnonzero(labels == c)
        real = int(np.count_nonzero(comp_used))
        raise ValueError(
            f"the mesh has {real} connected components and {len(bad)} of them hold no constrained vertex "
            f"(e.g. the component of vertex {int(members[0])}, {len(members)} vertices): its position is "
            "undetermined; constrain at least one vertex of every component"
        )
    return np.flatnonzero(~used).astype(np.int32)


def laplacian(mesh: Any, weights: str) -> Any:
    """The cotangent or uniform Laplacian (n x n CSR float64, negative semi-definite, libigl's sign)."""
    from ..geometry.operators import cotangent_laplacian, uniform_laplacian

    if weights == "cotan":
        return cotangent_laplacian(mesh)
    return uniform_laplacian(mesh)


def half_cotangents(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(m, 3)``: half the cotangent of each corner's angle (the weight of the opposite edge)."""
    p = vertices[faces]
    out = np.empty((len(faces), 3))
    for c in range(3):
        a = p[:, (c + 1) % 3] - p[:, c]
        b = p[:, (c + 2) % 3] - p[:, c]
        out[:, c] = 0.5 * np.einsum("ij,ij->i", a, b) / np.linalg.norm(np.cross(a, b), axis=1)
    return out


def off_diagonal(L: Any) -> Any:
    """``W``: the off-diagonal part of ``L`` (the edge weights), CSR with sorted indices."""
    from scipy.sparse import diags

    W = (L - diags(L.diagonal())).tocsr()
    W.eliminate_zeros()
    W.sort_indices()
    return W


def nested_dissection(points: np.ndarray, A: Any, *, leaf: int | None = None) -> np.ndarray:
    """A fill-reducing elimination order of the symmetric positive definite sparse ``A`` whose
    unknowns sit at ``points``: geometric nested dissection down to parts of ``leaf`` unknowns
    (default ``max(64, m // 16)``: four levels), each part then in SuperLU's minimum-degree order.

    The unknowns are split at the median of the bounding box's longest axis; the unknowns of the
    lower half coupled (through ``A``'s sparsity) to the upper half form the separator; both
    halves are ordered recursively, the separator last. On a surface mesh the separators are
    curves of about ``sqrt(n)`` vertices, so the factor stays near ``O(n log n)`` and never takes
    minimum degree's bad cases (3x the solve time and 13x the factorization on some meshes); the
    parts' minimum-degree orders (``MMD_AT_PLUS_A`` on ``A + A^T``, read from a factorization of
    the part) recover most of what minimum degree gains where it does well. Measured for SuperLU
    in ``benchmarks/RESULTS.md``.

    Returns:
        ``(m,)`` int64 permutation: eliminate unknown ``order[0]`` first.
    """
    import scipy.sparse as sp

    from ..core.sparse import superlu
    from ..linalg.schur import dissection

    A = sp.csr_matrix(A)
    m = A.shape[0]
    leaf = max(64, m // 16) if leaf is None else int(leaf)

    def part_order(S: np.ndarray) -> np.ndarray:
        if len(S) <= 64:
            return S
        try:
            return S[np.argsort(superlu(A[S][:, S]).perm_c)]
        except RuntimeError:  # a singular part (A itself is then singular): keep the order
            return S

    out = [S if separator else part_order(S) for S, separator in dissection(points, A, leaf)]
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def check_backend(backend: Any) -> str:
    backend = V.choice("backend", backend, BACKENDS)
    if backend == "cholespy":
        try:
            import cholespy  # noqa: F401
        except ImportError:
            raise ImportError(
                "backend='cholespy' needs the cholespy package: pip install cholespy (or warpdeform[cholespy])"
            ) from None
    return backend


def factorize(
    A: Any, backend: str, *, ordering: str = "colamd", device: Any = None, points: Any = None
) -> Any:
    """Prefactored solve of the SPD matrix ``A`` through :func:`warpdeform.linalg.factorize`.

    Args:
        ordering: ``"natural"`` when ``A`` is already in a fill-reducing order
            (:func:`nested_dissection`): SuperLU keeps it (``permc_spec="NATURAL"``); otherwise
            the backend's default. cholespy's CHOLMOD orders by itself either way.
        device: the device of the ``"cholespy"`` (CUDA solves), ``"warp"`` (CG) and ``"schur"``
            (dense Schur complements) backends.
        points: ``(m, 3)`` positions of the unknowns, which ``"schur"`` dissects (``None``: it
            dissects the sparsity graph).
    """
    from ..linalg import factorize as linalg_factorize

    options: dict[str, Any] = {}
    if backend == "scipy":
        options["definite"] = True  # SPD: diagonal pivots, no row exchanges
        if ordering == "natural":
            options["permc_spec"] = "NATURAL"
    if (backend == "cholespy" or backend in DEVICE_BACKENDS) and device is not None:
        options["device"] = device
    if backend == "schur" and points is not None:
        options["points"] = points
    # the components were checked against the constraints already (check_components)
    return linalg_factorize(A, backend=backend, check_singular=False, **options)


def edge_length_error(mesh: Any, points: Any) -> float:
    """RMS relative edge-length error ``sqrt(mean(((l'_e - l_e) / l_e)^2))`` over the mesh's edges
    (0 for an isometry; the measure of Botsch & Sorkine 2008's comparisons)."""
    p = V.points_array("points", points, mesh.vertex_count)
    e = np.asarray(mesh.edges)
    rest = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    new = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    return float(np.sqrt(np.mean(((new - rest) / rest) ** 2)))


# ============================================================================ Laplacian editing
class LaplacianEditing:
    r"""Laplacian surface editing of a triangle mesh, prefactored for repeated edits.

    Minimizes :math:`\sum_i \|T_i \delta_i - \mathcal{L}(V')_i\|^2` with the constrained vertices
    at the given positions (see the module docstring for ``T_i``, :math:`\mathcal{L} = I - D^{-1}W`
    and :math:`\delta = \mathcal{L} V`). Hard constraints are eliminated: the normal equations
    :math:`\mathcal{L}^T\mathcal{L}\, V' = \mathcal{L}^T (T\delta)` are solved on the free
    vertices, factorized once here. Soft constraints add
    :math:`w^2 \sum_{c} \|v'_c - u_c\|^2`; each distinct ``soft_weight`` is factorized on its first
    use and kept.

    Args:
        mesh: a :class:`~warpdeform.geometry.Mesh` (edge-manifold, no duplicated or degenerate
            faces; isolated vertices are kept in place).
        constrained: ``(k,)`` integer indices of the constrained (fixed and handle) vertices, each
            once, at least one per connected component.
        weights: ``"cotan"`` (``W_ij = (cot a_ij + cot b_ij) / 2``) or ``"uniform"`` (``W_ij = 1``:
            :math:`\delta_i = v_i - \frac{1}{d_i}\sum_{j \in N(i)} v_j`).
        rotations: ``None``, ``"alternating"`` or ``"linearized"`` (see the module docstring).
        backend: solver of the prefactored systems: ``"scipy"`` (SuperLU, float64), ``"cholespy"``
            or ``"warp"``.
        device: Warp device of the rotation fit (``"alternating"``); ``None``: Warp's default.

    Attributes:
        last_energy: the energy of the last solution (float).

    Raises:
        ValueError: bad topology, constraints or options (each message names the argument).
    """

    def __init__(
        self,
        mesh: Any,
        constrained: Any,
        *,
        weights: str = "cotan",
        rotations: str | None = None,
        backend: str = "scipy",
        device: Any = None,
    ):
        import scipy.sparse as sp

        self.mesh = check_mesh(mesh)
        if _is_tet_mesh(mesh):
            raise TypeError("LaplacianEditing works on triangle meshes; use ARAP for a TetMesh")
        self.weights = V.choice("weights", weights, WEIGHTS)
        if rotations not in ROTATIONS:
            raise ValueError(f"rotations must be None, 'alternating' or 'linearized'; got {rotations!r}")
        self.rotations = rotations
        self.backend = check_backend(backend)
        from ..core.device import get_device

        self.device = get_device(device)
        n = self.mesh.vertex_count
        self.vertex_count = n
        self.constrained = constrained_indices(constrained, n)
        self.isolated = check_components(self.mesh, self.constrained)
        rest = self.mesh.vertices
        W = off_diagonal(laplacian(self.mesh, self.weights))
        d = np.asarray(W.sum(axis=1)).ravel()
        used = np.ones(n, dtype=bool)
        used[self.isolated] = False
        bad = np.flatnonzero(used & ~(d > 0))
        if len(bad):
            raise ValueError(
                f"vertex {int(bad[0])} (and {len(bad) - 1} more) has a non-positive sum of {self.weights} weights "
                f"({d[bad[0]]:.3g}), so its Laplacian coordinate is undefined; use weights='uniform'"
            )
        inv = np.zeros(n)
        inv[used] = 1.0 / d[used]
        eye = sp.diags(used.astype(np.float64))
        self._W = W
        self._op = (eye - sp.diags(inv) @ W).tocsr()  # I - D^-1 W (zero rows for isolated vertices)
        self.delta = np.asarray(self._op @ rest)  # rest Laplacian coordinates, (n, 3)
        hard = np.zeros(n, dtype=bool)
        hard[self.constrained] = True
        hard[self.isolated] = True
        self._hard_fixed = np.flatnonzero(hard)
        self._soft_fixed = self.isolated
        if self.rotations == "linearized":
            M = sp.kron(self._op, sp.identity(3)).tocsr() - self._similarity_operator(rest, W, self.delta)
            self._Q = (M.T @ M).tocsr()
            self._dim = 3
        else:
            self._Q = (self._op.T @ self._op).tocsr()
            self._dim = 1
        self._systems: dict[Any, tuple[Any, np.ndarray, np.ndarray, Any]] = {}
        self._system(None)  # hard constraints: factorized now
        self._fit = None
        if self.rotations == "alternating":
            from .arap import _CellRotations  # the ARAP local step, on the device

            self._fit = _CellRotations.spokes(rest, W, self.device)
        self.last_energy = float("nan")

    # ------------------------------------------------------------------ operators
    @staticmethod
    def _similarity_operator(rest: np.ndarray, W: Any, delta: np.ndarray) -> Any:
        r"""Sparse ``(3n, 3n)`` map ``V' -> (T_i(V') delta_i)_i`` of Sorkine et al. (2004), rows and
        columns interleaved (``3 i + d``).

        Per vertex the rest one-ring ``P = {i} u N(i)`` gives ``A_i`` (3|P| x 7) with
        ``A_i (s, h, t) = (s v_j + h x v_j + t)_j``; the least-squares ``(s, h)`` are the first four
        rows of ``pinv(A_i)`` applied to the stacked unknowns ``v'_j``, and ``T_i delta_i =
        s delta_i + h x delta_i = [delta_i | -[delta_i]_x] (s, h)``.
        """
        import scipy.sparse as sp

        n = len(rest)
        deg = np.diff(W.indptr)
        used = deg > 0
        rows, cols, vals = [], [], []
        for k in np.unique(deg[used]):
            verts = np.flatnonzero(deg == k)
            ring = np.stack([W.indices[W.indptr[v] : W.indptr[v + 1]] for v in verts])  # (b, k)
            ring = np.concatenate([verts[:, None], ring], axis=1)  # (b, k + 1)
            p = rest[ring]  # (b, k+1, 3)
            x, y, z = p[..., 0], p[..., 1], p[..., 2]
            one, zero = np.ones_like(x), np.zeros_like(x)
            A = np.stack(
                [
                    np.stack([x, zero, z, -y, one, zero, zero], axis=-1),
                    np.stack([y, -z, zero, x, zero, one, zero], axis=-1),
                    np.stack([z, y, -x, zero, zero, zero, one], axis=-1),
                ],
                axis=2,
            ).reshape(len(verts), 3 * (k + 1), 7)  # rows ordered (ring point, coordinate)
            P = np.linalg.pinv(A)[:, :4, :]  # (b, 4, 3(k+1)): (s, h) from the stacked v'_j
            dl = delta[verts]  # (b, 3)
            Dm = np.zeros((len(verts), 3, 4))
            Dm[:, :, 0] = dl
            # -[delta]_x : h -> -delta x h = h x delta
            Dm[:, 0, 2], Dm[:, 0, 3] = dl[:, 2], -dl[:, 1]
            Dm[:, 1, 1], Dm[:, 1, 3] = -dl[:, 2], dl[:, 0]
            Dm[:, 2, 1], Dm[:, 2, 2] = dl[:, 1], -dl[:, 0]
            B = Dm @ P  # (b, 3, 3(k+1))
            r = 3 * verts[:, None, None] + np.arange(3)[None, :, None]
            c = (3 * ring[:, :, None] + np.arange(3)[None, None, :]).reshape(len(verts), 1, 3 * (k + 1))
            rows.append(np.broadcast_to(r, B.shape).ravel())
            cols.append(np.broadcast_to(c, B.shape).ravel())
            vals.append(B.ravel())
        if not rows:
            return sp.csr_matrix((3 * n, 3 * n))
        return sp.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)
        ).tocsr()

    def _system(self, soft_weight: float | None) -> tuple[Any, np.ndarray, np.ndarray, Any]:
        """``(factorization, free dofs, fixed dofs, Q_free,fixed)`` for hard constraints (``None``)
        or a soft weight."""
        import scipy.sparse as sp

        key = None if soft_weight is None else float(soft_weight)
        if key in self._systems:
            return self._systems[key]
        n, dim = self.vertex_count, self._dim
        Q = self._Q
        if key is not None:
            S = np.zeros(n * dim)
            for d in range(dim):
                S[dim * self.constrained + d] = key**2
            Q = (Q + sp.diags(S)).tocsr()
        fixed_vertices = self._hard_fixed if key is None else self._soft_fixed
        fixed = np.zeros(n * dim, dtype=bool)
        for d in range(dim):
            fixed[dim * fixed_vertices + d] = True
        free = np.flatnonzero(~fixed)
        fixed = np.flatnonzero(fixed)
        free = free[nested_dissection(self.mesh.vertices[free // dim], Q[free][:, free])]
        Qf = Q[free]
        fac = factorize(Qf[:, free], self.backend, ordering="natural")  # host solves
        self._systems[key] = (fac, free, fixed, Qf[:, fixed].tocsr())
        return self._systems[key]

    # ------------------------------------------------------------------ solve
    def solve(self, positions: Any, *, soft_weight: float | None = None, iterations: int = 5) -> np.ndarray:
        """The edited vertices.

        Args:
            positions: ``(k, 3)`` target positions of the constrained vertices, in their order.
            soft_weight: ``None`` for hard constraints, else the weight ``w > 0`` of the penalty
                ``w^2 ||v'_c - u_c||^2`` (the first call with a new weight factorizes once).
            iterations: solves of ``rotations="alternating"`` (at least 1; the first uses
                ``R_i = I``). Ignored otherwise.

        Returns:
            ``(n, 3)`` float64 vertices. Isolated vertices keep their rest positions.
        """
        u = V.points_array("positions", positions, len(self.constrained))
        w = None if soft_weight is None else V.positive_float("soft_weight", soft_weight)
        iterations = V.positive_int("iterations", iterations)
        fac, free, fixed, Q_fixed = self._system(w)
        n, dim = self.vertex_count, self._dim
        x = self.mesh.vertices.copy()
        if w is None:
            x[self.constrained] = u
        target = self.delta
        steps = iterations if self.rotations == "alternating" else 1
        for step in range(steps):
            if step > 0:
                R = self._fit.fit(x)
                target = np.einsum("nij,nj->ni", R, self.delta)
            if dim == 3:
                rhs = np.zeros(3 * n)
            else:
                rhs = np.asarray(self._op.T @ target)
            if w is not None:
                pen = np.zeros((n, 3))
                pen[self.constrained] = w**2 * u
                rhs = rhs + (pen.reshape(-1) if dim == 3 else pen)
            xv = x.reshape(-1) if dim == 3 else x
            xv[free] = fac.solve(rhs[free] - Q_fixed @ xv[fixed])
        self.last_energy = self._energy(x, target, u, w)
        return x

    def _energy(self, x: np.ndarray, target: np.ndarray, u: np.ndarray, w: float | None) -> float:
        if self._dim == 3:
            M = self._Q  # x^T Q x = ||M x||^2
            xv = x.reshape(-1)
            e = float(xv @ (M @ xv))
        else:
            e = float(np.sum((target - self._op @ x) ** 2))
        if w is not None:
            e += w**2 * float(np.sum((x[self.constrained] - u) ** 2))
        return e

    def __repr__(self) -> str:
        return (
            f"LaplacianEditing(vertex_count={self.vertex_count}, constrained={len(self.constrained)}, "
            f"weights={self.weights!r}, rotations={self.rotations!r}, backend={self.backend!r})"
        )


def laplacian_edit(mesh: Any, constrained: Any, positions: Any, **kwargs: Any) -> np.ndarray:
    """One-off :class:`LaplacianEditing`: ``LaplacianEditing(mesh, constrained, **options).solve(positions)``.

    Keyword arguments ``weights``, ``rotations``, ``backend``, ``device`` go to the constructor,
    ``soft_weight`` and ``iterations`` to :meth:`LaplacianEditing.solve`.
    """
    solve_kw = {k: kwargs.pop(k) for k in ("soft_weight", "iterations") if k in kwargs}
    return LaplacianEditing(mesh, constrained, **kwargs).solve(positions, **solve_kw)
