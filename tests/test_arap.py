"""ARAP: the local step and right-hand side against the float64 oracle, monotone energy (plain and
Anderson), rigid invariance, libigl's arap_solve on the deformation-survey shapes, volumetric ARAP
on tets, warm-started dragging without allocation, and every bad input."""

from __future__ import annotations

import numpy as np
import pytest
import reference.arap as ref
import warp as wp
from conftest import ASSETS
from warpdeform.kernels.math import polar_rotation
from warpdeform.kernels.surface.arap import cell_rotation

from warpdeform.geometry.mesh import Mesh
from warpdeform.surface.arap import ARAP, MAX_ITERATIONS, arap_deform
from warpdeform.surface.laplacian_editing import edge_length_error

try:
    import igl
except ImportError:  # pragma: no cover - libigl is a test extra
    igl = None

SURVEY = ASSETS / "meshes" / "deformation-survey" if ASSETS is not None else None


def tube(rings: int = 9, segments: int = 10, radius: float = 1.0, height: float = 4.0) -> Mesh:
    """Open cylinder along z, ring-major vertices, each quad split in two (consistently oriented)."""
    th = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    z = np.linspace(0.0, height, rings)
    V = np.array([[radius * np.cos(t), radius * np.sin(t), h] for h in z for t in th])
    F = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            F += [[a, b, d], [a, d, c]]
    return Mesh(V, np.array(F))


def tet_block(nx: int = 2, ny: int = 2, nz: int = 4) -> object:
    """A box of nx * ny * nz cubes, each split into six tets around its main diagonal."""
    from warpdeform.geometry.tetmesh import TetMesh

    idx = lambda i, j, k: (k * (ny + 1) + j) * (nx + 1) + i  # noqa: E731
    V = np.array([[i, j, k] for k in range(nz + 1) for j in range(ny + 1) for i in range(nx + 1)], float)
    T = []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                c = [idx(i + a, j + b, k + d) for d in (0, 1) for b in (0, 1) for a in (0, 1)]
                # corners c[0]..c[7] (x fastest); six tets sharing the diagonal c0 - c7
                for p in ((1, 3), (3, 2), (2, 6), (6, 4), (4, 5), (5, 1)):
                    T.append([c[0], c[p[0]], c[p[1]], c[7]])
    T = np.array(T)
    vol = np.einsum(
        "ij,ij->i", V[T[:, 1]] - V[T[:, 0]], np.cross(V[T[:, 2]] - V[T[:, 0]], V[T[:, 3]] - V[T[:, 0]])
    )
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    return TetMesh(V, T)


def twist(P: np.ndarray, angle: float, lift: float = 0.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = P @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    out[:, 2] += lift
    return out


def tube_edit(mesh: Mesh, segments: int = 10, angle: float = 1.2, lift: float = 0.5):
    n = mesh.vertex_count
    bottom = np.arange(segments)
    top = np.arange(n - segments, n)
    constrained = np.concatenate([bottom, top])
    pos = np.concatenate([mesh.vertices[bottom], twist(mesh.vertices[top], angle, lift)])
    return constrained, pos


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=1,
    ).reshape(n, 3, 3)  # fmt: skip


def report(name, got, want):
    d = np.abs(np.asarray(got) - np.asarray(want))
    i = np.unravel_index(np.argmax(d), d.shape)
    return f"{name}: largest difference {d[i]:.3g} at {i}"


# ------------------------------------------------------------------------------- oracle checks
@pytest.mark.parametrize("energy", ["spokes", "spokes_and_rims"])
def test_local_step_and_energy_match_oracle(device, energy):
    mesh = tube()
    rng = np.random.default_rng(0)
    P = mesh.vertices @ random_rotations(rng, 1)[0].T + 0.05 * rng.normal(size=mesh.vertices.shape)
    a = ARAP(mesh, [0], energy=energy, device=device)
    a.points.assign(wp.array((P - a.origin).astype(np.float32), dtype=wp.vec3, device=a.device))
    a._local_step()
    cell = ref.cells(mesh.vertices, mesh.faces, energy)
    want_R = ref.best_rotations(mesh.vertices, P, cell)
    got_R = a.rotations.numpy()
    assert np.abs(got_R - want_R).max() < 2e-4, report("rotations", got_R, want_R)
    np.testing.assert_allclose(np.linalg.det(got_R), 1.0, atol=1e-5)
    want_E = ref.energy(mesh.vertices, P, cell, want_R)
    assert a.energy(P) == pytest.approx(want_E, rel=1e-4)


@pytest.mark.parametrize("energy", ["spokes", "spokes_and_rims"])
def test_rhs_matches_oracle(device, energy):
    mesh = tube()
    rng = np.random.default_rng(1)
    constrained, pos = tube_edit(mesh)
    a = ARAP(mesh, constrained, energy=energy, device=device)
    R = random_rotations(rng, mesh.vertex_count)
    a.rotations.assign(wp.array(R.astype(np.float32), dtype=wp.mat33, device=a.device))
    a._set_constrained(pos)
    a._assemble_rhs()
    b = ref.rhs(mesh.vertices, mesh.faces, R, energy)
    Q = ref.laplacian(mesh.vertices, mesh.faces, energy)
    free = a.free
    # the kernel works relative to the origin: sum_j Q_ij o = 0 for every row, so only the fixed
    # part moves with the shift (it is evaluated on the shifted constrained points)
    fixed_part = Q[np.ix_(free, constrained)] @ (pos - a.origin)
    want = b[free] - fixed_part
    got = a._rhs.numpy()
    assert np.abs(got - want).max() < 1e-4 * np.abs(want).max(), report("rhs", got, want)


@pytest.mark.parametrize("energy", ["spokes", "spokes_and_rims"])
def test_solve_matches_oracle_loop(device, energy):
    mesh = tube()
    constrained, pos = tube_edit(mesh)
    P_ref, E_ref = ref.solve(mesh.vertices, mesh.faces, constrained, pos, 4, energy_type=energy)
    a = ARAP(mesh, constrained, energy=energy, device=device)
    P = a.solve(pos, iterations=4, tol=0.0)
    assert a.last_iterations == 4
    assert np.abs(P - P_ref).max() < 1e-4 * mesh.diagonal, report("points", P, P_ref)
    np.testing.assert_allclose(a.last_energies, E_ref, rtol=1e-3)
    np.testing.assert_array_equal(P[constrained], pos.astype(np.float32).astype(np.float64))


# ------------------------------------------------------------------------------- invariants
@pytest.mark.parametrize("energy", ["spokes", "spokes_and_rims"])
@pytest.mark.parametrize("acceleration", [None, "anderson"])
def test_energy_never_increases(energy, acceleration):
    mesh = tube(rings=12)
    constrained, pos = tube_edit(mesh, angle=2.5, lift=1.0)
    a = ARAP(mesh, constrained, energy=energy, acceleration=acceleration, device="cpu")
    a.solve(pos, iterations=30, tol=0.0)
    E = np.r_[a.last_initial_energy, a.last_energies]
    assert len(E) == 31
    rises = np.diff(E) / E[:-1]
    assert rises.max() <= 1e-5, (
        f"energy rose by a relative {rises.max():.3g} at iteration {rises.argmax() + 1}"
    )
    assert E[-1] < 0.9 * E[0]


def test_anderson_converges_faster_than_plain():
    mesh = tube(rings=14)
    constrained, pos = tube_edit(mesh, angle=2.5, lift=1.0)
    plain = ARAP(mesh, constrained, device="cpu")
    fast = ARAP(mesh, constrained, acceleration="anderson", device="cpu")
    plain.solve(pos, iterations=40, tol=0.0)
    fast.solve(pos, iterations=40, tol=0.0)
    floor = min(plain.last_energies.min(), fast.last_energies.min())
    # iterations to come within 1e-3 (relative) of the lowest energy either reached
    reach = lambda E: int(np.argmax(E <= floor * (1 + 1e-3)))  # noqa: E731
    assert fast.last_energies[-1] <= plain.last_energies[-1] * (1 + 1e-6)
    assert reach(fast.last_energies) < reach(plain.last_energies)


def test_rigidly_moved_constraints_give_the_rigid_motion(device):
    # E = 0 is reached exactly by p' = R p + t, the global minimum the iterations converge to
    # (Laplacian editing, L p' = L p, is not rotation-equivariant: the start is not rigid)
    mesh = tube()
    rng = np.random.default_rng(2)
    R = random_rotations(rng, 1)[0]
    t = np.array([0.3, -2.0, 1.0])
    constrained = np.array([0, 3, 47, 89])
    want = mesh.vertices @ R.T + t
    for energy in ("spokes", "spokes_and_rims"):
        a = ARAP(mesh, constrained, energy=energy, acceleration="anderson", device=device)
        P = a.solve(want[constrained], iterations=40, tol=0.0)
        assert np.abs(P - want).max() < 1e-4 * mesh.diagonal, report("rigid", P, want)
        assert a.last_energies[-1] < 1e-8 * a.last_initial_energy


def test_tol_stops_early_and_zero_runs_all():
    mesh = tube()
    constrained, pos = tube_edit(mesh)
    a = ARAP(mesh, constrained, device="cpu")
    a.solve(pos, iterations=50, tol=1e-2)
    k = a.last_iterations
    assert 1 <= k < 50
    E = np.r_[a.last_initial_energy, a.last_energies]
    assert (E[-2] - E[-1]) < 1e-2 * E[-2]
    assert np.all((E[:-2] - E[1:-1]) >= 1e-2 * E[:-2])
    a.solve(pos, iterations=7, tol=0.0)
    assert a.last_iterations == 7 and len(a.last_energies) == 7 and len(a.last_times) == 7
    assert np.all(np.diff(a.last_times) >= 0)


def test_initial_guess_and_output_arrays():
    mesh = tube()
    constrained, pos = tube_edit(mesh)
    a = ARAP(mesh, constrained, device="cpu")
    P10 = a.solve(pos, iterations=10, tol=0.0)
    P5 = a.solve(pos, iterations=5, tol=0.0)
    P5b = a.solve(pos, iterations=5, tol=0.0, initial=P5)
    assert np.abs(P5b - P10).max() < 1e-5 * mesh.diagonal
    out = np.zeros((mesh.vertex_count, 3))
    assert a.solve(pos, iterations=2, tol=0.0, out=out) is out
    wout = wp.zeros(mesh.vertex_count, dtype=wp.vec3, device="cpu")
    assert a.solve(pos, iterations=2, tol=0.0, out=wout) is wout
    np.testing.assert_allclose(wout.numpy(), out, atol=1e-5 * mesh.diagonal)
    np.testing.assert_allclose(arap_deform(mesh, constrained, pos, iterations=2, tol=0.0), out, atol=1e-5)


def test_drag_warm_starts_and_allocates_nothing(monkeypatch):
    mesh = tube()
    constrained, _ = tube_edit(mesh)
    a = ARAP(mesh, constrained, acceleration="anderson", device="cpu")
    frames = [tube_edit(mesh, angle=1.2 * f / 6, lift=0.5 * f / 6)[1] for f in range(1, 7)]
    a.drag(frames[0], iterations=2)  # warm-up

    def refuse(*args, **kwargs):
        raise AssertionError("a per-frame call allocated a Warp array or refactorized")

    import warpdeform.surface.arap as mod

    for name in ("zeros", "empty", "array", "clone", "zeros_like", "empty_like"):
        monkeypatch.setattr(wp, name, refuse)
    monkeypatch.setattr(mod, "factorize", refuse)
    out = np.zeros((mesh.vertex_count, 3))
    energies = []
    for pos in frames:
        a.drag(pos, iterations=3, out=out)
        assert a.last_iterations == 3
        energies.append(a.last_energies[-1])
    monkeypatch.undo()
    # the warm-started frames approach the converged solution of the last frame
    full = ARAP(mesh, constrained, device="cpu")
    P = full.solve(frames[-1], iterations=60, tol=0.0)
    assert energies[-1] <= full.energy(P) * 1.2
    assert edge_length_error(mesh, out) == pytest.approx(edge_length_error(mesh, P), rel=0.2)


@pytest.mark.parametrize("backend", ["cholespy", "warp", "schur"])
def test_other_backends_match_scipy(device, backend):
    if backend == "cholespy":
        pytest.importorskip("cholespy")
    mesh = tube()
    constrained, pos = tube_edit(mesh)
    P1 = ARAP(mesh, constrained, device=device).solve(pos, iterations=5, tol=0.0)
    for accel in (None, "anderson"):
        a = ARAP(mesh, constrained, backend=backend, acceleration=accel, device=device)
        P2 = a.solve(pos, iterations=5, tol=0.0, acceleration=None)
        assert np.abs(P1 - P2).max() < 1e-5 * mesh.diagonal, report(f"{backend} vs scipy", P2, P1)
        a.drag(pos, iterations=2)
        assert np.isfinite(a.last_energies).all() and len(a.last_energies) == 2


# ------------------------------------------------------------------------------- tets
def test_volumetric_arap_matches_oracle_and_rigid_motion():
    tm = tet_block()
    n = tm.vertex_count
    bottom = np.flatnonzero(tm.vertices[:, 2] == 0)
    top = np.flatnonzero(tm.vertices[:, 2] == tm.vertices[:, 2].max())
    constrained = np.concatenate([bottom, top])
    pos = np.concatenate([tm.vertices[bottom], twist(tm.vertices[top] - [1, 1, 0], 0.8, 0.3) + [1, 1, 0]])
    a = ARAP(tm, constrained, device="cpu")
    P = a.solve(pos, iterations=4, tol=0.0)
    P_ref, E_ref = ref.solve(tm.vertices, np.asarray(tm.tets), constrained, pos, 4)
    assert np.abs(P - P_ref).max() < 1e-4 * tm.diagonal, report("tet points", P, P_ref)
    np.testing.assert_allclose(a.last_energies, E_ref, rtol=1e-3)
    R = random_rotations(np.random.default_rng(3), 1)[0]
    want = tm.vertices @ R.T + 1.0
    P = a.solve(want[constrained], iterations=40, tol=0.0, acceleration="anderson")
    assert np.abs(P - want).max() < 1e-4 * tm.diagonal, report("tet rigid", P, want)
    assert n == len(P)
    with pytest.raises(ValueError, match="spokes_and_rims"):
        ARAP(tm, constrained, energy="spokes_and_rims")


@pytest.mark.skipif(igl is None, reason="libigl not installed")
def test_volumetric_arap_matches_libigl():
    tm = tet_block()
    bottom = np.flatnonzero(tm.vertices[:, 2] == 0)
    top = np.flatnonzero(tm.vertices[:, 2] == tm.vertices[:, 2].max())
    constrained = np.concatenate([bottom, top]).astype(np.int32)
    pos = np.concatenate([tm.vertices[bottom], twist(tm.vertices[top] - [1, 1, 0], 0.8, 0.3) + [1, 1, 0]])
    a = ARAP(tm, constrained, device="cpu")
    init = a.solve(pos, iterations=0, tol=0.0)
    P = a.solve(pos, iterations=6, tol=0.0)
    d = igl.ARAPData()
    d.energy = igl.ARAP_ENERGY_TYPE_SPOKES
    d.max_iter = 6
    igl.arap_precomputation(tm.vertices, np.asarray(tm.tets, dtype=np.int64), 3, constrained, d)
    U = igl.arap_solve(pos, d, init)
    assert a.energy(P) == pytest.approx(a.energy(U), rel=1e-3)


# ------------------------------------------------------------------------------- libigl, survey
@pytest.mark.skipif(igl is None or SURVEY is None, reason="libigl or the shared assets missing")
@pytest.mark.parametrize("name", ["cylinder", "bar"])
@pytest.mark.parametrize("energy", ["spokes", "spokes_and_rims"])
def test_energy_matches_libigl_on_survey_shapes(name, energy):
    from warpdeform.surface.survey import load_survey

    edit = load_survey(SURVEY / name)
    b, bc = edit.constrained, edit.positions(1.0)
    a = ARAP(edit.mesh, b, energy=energy, device="cpu")
    init = a.solve(bc, iterations=0, tol=0.0)
    P = a.solve(bc, iterations=5, tol=0.0)
    d = igl.ARAPData()
    d.energy = igl.ARAP_ENERGY_TYPE_SPOKES if energy == "spokes" else igl.ARAP_ENERGY_TYPE_SPOKES_AND_RIMS
    d.max_iter = 5
    igl.arap_precomputation(edit.mesh.vertices, edit.mesh.faces.astype(np.int64), 3, b.astype(np.int32), d)
    U = igl.arap_solve(bc, d, init)
    ours, theirs = a.energy(P), a.energy(U)
    assert ours == pytest.approx(theirs, rel=0.01), f"{name} {energy}: ours {ours:.6g}, libigl {theirs:.6g}"
    assert a.last_energies[-1] == pytest.approx(ours, rel=1e-4)


# ------------------------------------------------------------------------------- bad input
def test_bad_meshes_are_refused():
    mesh = tube()
    V, F = mesh.vertices, mesh.faces
    with pytest.raises(ValueError, match=r"duplicated faces: faces 0 and 160"):
        ARAP(Mesh(V, np.vstack([F, F[:1]])), [0])
    with pytest.raises(ValueError, match="non-manifold edges"):
        extra = np.vstack([V, [[5.0, 5.0, 5.0]]])
        ARAP(Mesh(extra, np.vstack([F, [[F[0, 0], F[0, 2], len(V)]]])), [0])
    with pytest.raises(ValueError, match="degenerate faces"):
        flat = V.copy()
        flat[F[0, 2]] = 0.5 * (V[F[0, 0]] + V[F[0, 1]])
        ARAP(Mesh(flat, F), [0])
    with pytest.raises(TypeError, match="Mesh or TetMesh"):
        ARAP(np.zeros((3, 3)), [0])


def test_isolated_vertices_stay_in_place():
    mesh = tube()
    constrained, pos = tube_edit(mesh)
    V = np.vstack([mesh.vertices, [[9.0, 9.0, 9.0]]])
    a = ARAP(Mesh(V, mesh.faces), constrained)
    P = a.solve(pos, iterations=3, tol=0.0)
    np.testing.assert_allclose(P[-1], [9.0, 9.0, 9.0], atol=1e-5)
    base = ARAP(mesh, constrained).solve(pos, iterations=3, tol=0.0)
    np.testing.assert_allclose(P[:-1], base, atol=1e-5)


def test_components_without_constraints_are_refused():
    mesh = tube()
    n = mesh.vertex_count
    two = Mesh(np.vstack([mesh.vertices, mesh.vertices + 10.0]), np.vstack([mesh.faces, mesh.faces + n]))
    with pytest.raises(
        ValueError, match=r"2 connected components and 1 of them hold no constrained vertex.*vertex 90"
    ):
        ARAP(two, [0, 5])
    ARAP(two, [0, n])  # one constraint per component is enough


@pytest.mark.parametrize(
    ("constrained", "match"),
    [
        ([], "constrained is empty"),
        ([0, 90], "constrained contains 90, but the mesh has 90 vertices"),
        ([-1, 3], "constrained contains -1"),
        ([3, 5, 3], r"constrained repeats vertex 3 \(at positions 0 and 2\)"),
        ([1.0, 2.0], "constrained must be an integer array"),
    ],
)
def test_bad_constraints(constrained, match):
    with pytest.raises((ValueError, TypeError), match=match):
        ARAP(tube(), constrained)


def test_bad_positions_and_options():
    mesh = tube()
    constrained, pos = tube_edit(mesh)
    a = ARAP(mesh, constrained)
    bad = pos.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"positions contains a non-finite value \(nan\) at index \(3, 1\)"):
        a.solve(bad)
    with pytest.raises(ValueError, match=r"positions must have shape \(20, 3\), got \(19, 3\)"):
        a.solve(pos[:-1])
    with pytest.raises(ValueError, match=r"initial must have shape \(90, 3\)"):
        a.solve(pos, initial=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="tol must be non-negative"):
        a.solve(pos, tol=-1.0)
    with pytest.raises(ValueError, match=f"iterations must be at most {MAX_ITERATIONS}"):
        a.solve(pos, iterations=MAX_ITERATIONS + 1)
    with pytest.raises(ValueError, match="acceleration must be None or 'anderson'"):
        a.solve(pos, acceleration="nesterov")
    with pytest.raises(ValueError, match="energy must be one of 'spokes', 'spokes_and_rims'"):
        ARAP(mesh, constrained, energy="elements")
    with pytest.raises(ValueError, match="weights must be one of 'cotan', 'uniform'"):
        ARAP(mesh, constrained, weights="mean")
    with pytest.raises(ValueError, match="backend must be one of"):
        ARAP(mesh, constrained, backend="eigen")
    with pytest.raises(ValueError, match=r"out must be a float numpy array of shape \(90, 3\)"):
        a.solve(pos, out=np.zeros((3, 3)))


# ------------------------------------------------------------------------------- kernels
@wp.kernel(enable_backward=False)
def _fit_kernel(A: wp.array(dtype=wp.mat33), scaled: int, R: wp.array(dtype=wp.mat33)):
    i = wp.tid()
    if scaled != 0:
        R[i] = polar_rotation(A[i])
    else:
        R[i] = cell_rotation(A[i])


@pytest.mark.parametrize("scaled", [0, 1], ids=["cell_rotation", "polar_rotation"])
def test_rotation_fit_on_flat_reflected_and_scaled_cells(device, scaled):
    # both Newton variants (plain steps for ARAP cells, Frobenius-scaled for clusters and frames)
    # argmax tr(R^T A) over SO(3): U diag(1, 1, det(U V^T)) V^T (numpy SVD, float64)
    rng = np.random.default_rng(4)
    Rs = random_rotations(rng, 6 * 50)
    S = np.eye(3) + 0.2 * rng.normal(size=(300, 3, 3))
    S = 0.5 * (S + S.transpose(0, 2, 1))
    A = Rs @ S
    A[50:100, :, 2] = 0.0  # flat cells: rank 2 (a planar one-ring)
    A[100:150] = A[100:150] @ np.diag([1.0, 1.0, -0.2])  # mild reflections
    A[150:200] *= 1e-9  # tiny and huge scales
    A[200:250] *= 1e9
    A[250] = 0.0  # no edges: identity
    want = np.array([ref.closest_rotation(a) if np.any(a) else np.eye(3) for a in A])
    a = wp.array(A.astype(np.float32), dtype=wp.mat33, device=device)
    r = wp.empty(len(A), dtype=wp.mat33, device=device)
    wp.launch(_fit_kernel, dim=len(A), inputs=[a, scaled], outputs=[r], device=device)
    got = r.numpy()
    assert np.abs(got - want).max() < 1e-5, report("rotations", got, want)


def test_thread_split_launches_match_one_thread(monkeypatch):
    import warpdeform.core.launch as launch

    mesh = tube(rings=12)
    constrained, pos = tube_edit(mesh, angle=2.0, lift=0.5)
    one = ARAP(mesh, constrained, energy="spokes_and_rims", acceleration="anderson", device="cpu")
    monkeypatch.setattr(launch, "MIN_CHUNK", 8)
    launch.set_cpu_threads(2)
    try:
        split = ARAP(mesh, constrained, energy="spokes_and_rims", acceleration="anderson", device="cpu")
        assert split._local.threads == 2 and split._anderson_update.threads == 2
        P2 = split.solve(pos, iterations=12, tol=0.0)
    finally:
        launch.set_cpu_threads(None)
    P1 = one.solve(pos, iterations=12, tol=0.0)
    assert np.abs(P1 - P2).max() < 1e-5 * mesh.diagonal, report("split vs one thread", P2, P1)
    np.testing.assert_allclose(split.last_energies, one.last_energies, rtol=1e-5)


def test_nested_dissection_is_a_permutation_that_reduces_fill():
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    from warpdeform.surface.laplacian_editing import laplacian, nested_dissection

    mesh = tube(rings=40, segments=40)
    Q = -laplacian(mesh, "cotan")
    Q = (Q + 1e-3 * np.abs(Q).max() * sp.identity(Q.shape[0])).tocsr()
    order = nested_dissection(mesh.vertices, Q, leaf=16)
    np.testing.assert_array_equal(np.sort(order), np.arange(mesh.vertex_count))
    fill = lambda M: sla.splu(M.tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0).L.nnz  # noqa: E731
    assert fill(Q[order][:, order]) < 0.7 * fill(Q)
    # the default: four levels, minimum-degree parts, no worse than dissecting down to 16 unknowns
    hybrid = nested_dissection(mesh.vertices, Q)
    np.testing.assert_array_equal(np.sort(hybrid), np.arange(mesh.vertex_count))
    assert fill(Q[hybrid][:, hybrid]) <= fill(Q[order][:, order])


def test_bad_tet_meshes_are_refused():
    from warpdeform.geometry.tetmesh import TetMesh

    tm = tet_block(1, 1, 2)
    V, T = tm.vertices, np.asarray(tm.tets)
    with pytest.raises(ValueError, match=r"duplicated tets: tets 0 and 12"):
        ARAP(TetMesh(V, np.vstack([T, T[:1, [1, 0, 2, 3]]])), [0])
    flat = V.copy()
    flat[T[0, 3]] = flat[T[0, 0]]
    with pytest.raises(ValueError, match=r"degenerate tets \(a repeated vertex or zero volume\)"):
        ARAP(TetMesh(flat, T), [0])


def test_reduction_kernels_match_numpy(device):
    # the energy sum and Anderson's dot products that CUDA devices run instead of numpy
    from warpdeform.kernels.surface import arap as K

    rng = np.random.default_rng(5)
    e = rng.random(5000).astype(np.float32)
    total = wp.zeros(4, dtype=wp.float64, device=device)
    wp.launch(
        K.strided_sum_kernel,
        dim=64,
        inputs=[wp.array(e, device=device), 64, 2],
        outputs=[total],
        device=device,
    )
    assert total.numpy()[2] == pytest.approx(e.astype(np.float64).sum(), rel=1e-12)
    m, depth, count, slot = 700, 5, 4, 2
    dF = rng.normal(size=(m, depth, 3))
    f = rng.normal(size=(m, 3))
    dots = wp.zeros(16, dtype=wp.float64, device=device)
    wp.launch(
        K.anderson_dots_kernel,
        dim=32,
        inputs=[
            wp.array(dF, dtype=wp.vec3d, device=device),
            wp.array(f, dtype=wp.vec3d, device=device),
            slot,
            count,
            32,
        ],
        outputs=[dots],
        device=device,
    )
    got = dots.numpy()
    np.testing.assert_allclose(got[:count], np.einsum("ijk,ik->j", dF[:, :count], dF[:, slot]), rtol=1e-12)
    np.testing.assert_allclose(got[8 : 8 + count], np.einsum("ijk,ik->j", dF[:, :count], f), rtol=1e-12)
