"""linalg: factorize and MinQuadWithFixed on every backend, against scipy's spsolve, a dense
float64 oracle and libigl's min_quad_with_fixed; invariants; every error path.

Warp's CG is unusably slow on the CPU device, so its tests use systems of a few hundred rows.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from warpdeform import linalg as la
from warpdeform.core.validate import is_warp_array
from warpdeform.linalg import checks

BACKENDS = la.available_backends()
# tolerance of the iterative backend (relative residual) and the comparisons that follow from it
CG_TOL = 1e-12


def _options(backend: str, device: str = "cpu") -> dict:
    return {"device": device, "tol": CG_TOL} if backend == "warp" else {}


def _assert_close(name, got, want, atol):
    got, want = np.asarray(got), np.asarray(want)
    err = np.abs(got - want)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= atol, f"{name}: largest difference {err.max():.3g} at {worst} (atol {atol:.3g})"


def icosphere(subdivisions: int = 2):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def planar_grid(n: int = 9, seed: int = 0):
    """An n x n vertex grid in the z = 0 plane, interior vertices jittered (triangles stay
    positively oriented), two triangles per cell."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    v = np.stack([xs.ravel(), ys.ravel(), np.zeros(n * n)], axis=1)
    interior = (xs.ravel() > 0) & (xs.ravel() < 1) & (ys.ravel() > 0) & (ys.ravel() < 1)
    v[interior, :2] += rng.uniform(-0.2, 0.2, size=(interior.sum(), 2)) / (n - 1)
    f = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            f += [[a, b, c], [a, c, d]]
    return v, np.array(f, dtype=np.int64), np.flatnonzero(~interior)


def cotmatrix(V, F):
    """The cotangent Laplacian (negative semi-definite, libigl's sign) of warpdeform.geometry;
    libigl's own is the oracle in the tests marked so."""
    from warpdeform.geometry import Mesh, cotangent_laplacian

    return cotangent_laplacian(Mesh(V, F))


def massmatrix(V, F):
    from warpdeform.geometry import Mesh, mass_matrix

    return mass_matrix(Mesh(V, F))


def dense_min_quad(Q, fixed, values, l):
    """Oracle: the reduced system solved densely in float64 (numpy), x[fixed] = values."""
    Q = np.asarray(Q.todense())
    n = Q.shape[0]
    u = np.setdiff1d(np.arange(n), fixed)
    x = np.zeros((n, values.shape[1]))
    x[fixed] = values
    x[u] = np.linalg.solve(Q[np.ix_(u, u)], -l[u] - Q[np.ix_(u, fixed)] @ values)
    return x


@pytest.fixture(scope="module")
def sphere_system():
    """-L on a 162-vertex icosphere, 8 fixed vertices, fixed values and a linear term (k = 3)."""
    V, F = icosphere(2)
    L = cotmatrix(V, F)
    rng = np.random.default_rng(1)
    fixed = rng.choice(len(V), 8, replace=False)
    values = V[fixed] + rng.normal(scale=0.1, size=(8, 3))
    l = rng.normal(scale=0.01, size=(len(V), 3))
    return -L, fixed, values, l


# ---------------------------------------------------------------------------- factorize
@pytest.mark.parametrize("backend", BACKENDS)
def test_factorize_matches_spsolve_for_one_and_many_columns(backend):
    V, F = icosphere(2)
    A = (-cotmatrix(V, F) + 0.1 * massmatrix(V, F)).tocsr()  # SPD: mass-shifted -L
    rng = np.random.default_rng(0)
    b = rng.normal(size=(len(V), 3))
    want = sla.spsolve(A.tocsc(), b)
    fac = la.factorize(A, backend=backend, **_options(backend))
    atol = 1e-9 * np.abs(want).max()
    _assert_close(f"{backend} (n, 3)", fac.solve(b), want, atol)
    _assert_close(f"{backend} (n,)", fac.solve(b[:, 1]), want[:, 1], atol)
    # reusable: a second, different right-hand side with the same factorization
    _assert_close(f"{backend} again", fac.solve(-2.0 * b), -2.0 * want, 2 * atol)
    out = np.empty_like(b)
    assert fac.solve(b, out=out) is out


def test_factorize_accepts_dense_and_any_sparse_format():
    A = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 2.0]])
    b = np.array([1.0, 2.0, 3.0])
    want = np.linalg.solve(A, b)
    for M in (A, sp.csc_matrix(A), sp.coo_matrix(A), sp.csr_array(A), sp.lil_matrix(A)):
        for backend in BACKENDS:
            _assert_close(
                f"{type(M).__name__} {backend}",
                la.factorize(M, backend=backend, **_options(backend)).solve(b),
                want,
                1e-10,
            )


def test_scipy_backend_handles_symmetric_indefinite_systems():
    A = sp.csr_matrix(np.array([[1.0, 2.0], [2.0, 1.0]]))  # eigenvalues 3 and -1
    _assert_close("indefinite", la.factorize(A).solve([3.0, 3.0]), [1.0, 1.0], 1e-14)


def test_scipy_orderings_agree():
    V, F = icosphere(2)
    A = (-cotmatrix(V, F) + sp.eye(len(V))).tocsr()
    b = np.random.default_rng(2).normal(size=len(V))
    want = sla.spsolve(A.tocsc(), b)
    for spec in ("MMD_AT_PLUS_A", "COLAMD", "MMD_ATA", "NATURAL"):
        _assert_close(spec, la.factorize(A, permc_spec=spec).solve(b), want, 1e-11)


def test_available_backends_and_registry():
    assert BACKENDS[:1] == ["scipy"] and "warp" in BACKENDS
    assert set(la.solvers.backend_names()) == {"scipy", "cholespy", "warp", "schur"}
    assert la.factorize(sp.eye(3)).name == "scipy"


# ---------------------------------------------------------------------------- MinQuadWithFixed
@pytest.mark.parametrize("backend", BACKENDS)
def test_min_quad_with_fixed_matches_dense_oracle(backend, sphere_system):
    Q, fixed, values, l = sphere_system
    want = dense_min_quad(Q, fixed, values, l)
    solver = la.MinQuadWithFixed(Q, fixed, backend=backend, **_options(backend))
    x = solver.solve(l, values)
    assert x.shape == (Q.shape[0], 3) and x.dtype == np.float64
    assert np.array_equal(x[fixed], values)  # exactly, not to a tolerance
    _assert_close(backend, x, want, 1e-9)
    # one column at a time gives the same columns; no linear term means l = 0
    _assert_close(f"{backend} column", solver.solve(l[:, 2], values[:, 2]), want[:, 2], 1e-9)
    _assert_close(
        f"{backend} l=None", solver.solve(None, values), dense_min_quad(Q, fixed, values, 0 * l), 1e-9
    )


def test_backends_agree_with_each_other(sphere_system):
    Q, fixed, values, l = sphere_system
    results = {b: la.MinQuadWithFixed(Q, fixed, backend=b, **_options(b)).solve(l, values) for b in BACKENDS}
    for b, x in results.items():
        _assert_close(f"{b} vs scipy", x, results["scipy"], 1e-9)


@pytest.mark.parametrize("backend", ["scipy", "cholespy"])
def test_min_quad_with_fixed_matches_libigl_on_the_knight(backend, assets):
    igl = pytest.importorskip("igl")
    if backend not in BACKENDS:
        pytest.skip(f"{backend} not installed")
    from warpdeform.geometry import Mesh

    mesh = Mesh.load(assets / "meshes" / "libigl" / "decimated-knight.off")
    V, F = mesh.vertices, mesh.faces
    L = igl.cotmatrix(V, F)
    n = len(V)
    rng = np.random.default_rng(3)
    fixed = np.sort(rng.choice(n, n // 20, replace=False))
    values = V[fixed] + rng.normal(scale=0.05, size=(len(fixed), 3))
    l = rng.normal(scale=1e-3, size=(n, 3))
    # libigl: min trace(1/2 Z' A Z + Z' B) s.t. Z(known, :) = Y; A = -L positive semi-definite
    want = igl.min_quad_with_fixed(-L, l, fixed.astype(np.int64), values, pd=True)
    x = la.MinQuadWithFixed(-L, fixed, backend=backend).solve(l, values)
    assert np.array_equal(x[fixed], values)
    _assert_close(f"knight {backend} vs libigl", x, want, 1e-10 * np.abs(want).max())


def test_our_cotangent_laplacian_gives_libigls_solution(assets):
    igl = pytest.importorskip("igl")
    from warpdeform.geometry import Mesh, cotangent_laplacian

    mesh = Mesh.load(assets / "meshes" / "libigl" / "decimated-knight.off")
    fixed = np.arange(0, mesh.vertex_count, 25)
    values = mesh.vertices[fixed] * 1.1
    want = igl.min_quad_with_fixed(
        -igl.cotmatrix(mesh.vertices, mesh.faces), np.zeros((mesh.vertex_count, 3)), fixed, values, pd=True
    )
    x = la.min_quad_with_fixed(-cotangent_laplacian(mesh), fixed, values)
    _assert_close("ours vs libigl", x, want, 1e-9)


def test_harmonic_interpolation_reproduces_an_affine_function():
    # On a planar mesh the cotangent Laplacian annihilates linear functions (L p = 0 for
    # p(v) = a . v + c at interior vertices), so with the boundary fixed to p the minimizer of
    # 1/2 x^T (-L) x is p itself, whatever the jitter of the interior vertices.
    V, F, boundary = planar_grid(9)
    a = np.array([[0.3, -1.2, 0.0], [2.0, 0.5, 0.0]]).T  # (3, 2): two affine functions at once
    p = V @ a + np.array([0.7, -0.1])
    for backend in BACKENDS:
        x = la.MinQuadWithFixed(-cotmatrix(V, F), boundary, backend=backend, **_options(backend)).solve(
            None, p[boundary]
        )
        _assert_close(f"affine {backend}", x, p, 1e-10)


def test_solution_is_the_constrained_minimum(sphere_system):
    Q, fixed, values, l = sphere_system
    solver = la.MinQuadWithFixed(Q, fixed)
    x = solver.solve(l, values)
    # stationary on the unknowns: (Q x + l)_u = 0
    _assert_close("gradient on unknowns", (Q @ x + l)[solver.unknown], 0.0, 1e-10)
    # and a minimum: any admissible perturbation (zero on fixed rows) raises the energy
    e0 = solver.energy(x, l)
    rng = np.random.default_rng(4)
    for _ in range(3):
        d = rng.normal(scale=1e-3, size=x.shape)
        d[fixed] = 0
        assert np.all(solver.energy(x + d, l) > e0)
    assert isinstance(solver.energy(x[:, 0], l[:, 0]), float)


def test_mass_shifted_system_needs_no_fixed_vertex():
    V, F = icosphere(1)
    Q = -cotmatrix(V, F) + 1e-2 * massmatrix(V, F)
    l = np.random.default_rng(5).normal(size=len(V))
    x = la.MinQuadWithFixed(Q, []).solve(l)
    _assert_close("no fixed", x, sla.spsolve(Q.tocsc(), -l), 1e-10)


def test_everything_fixed_returns_the_values():
    Q = -cotmatrix(*icosphere(0))
    fixed = np.arange(Q.shape[0])[::-1].copy()
    values = np.random.default_rng(6).normal(size=(len(fixed), 2))
    solver = la.MinQuadWithFixed(Q, fixed)
    assert solver.factorization is None
    x = solver.solve(np.ones((len(fixed), 2)), values)
    assert np.array_equal(x[fixed], values)


def test_every_component_with_a_fixed_vertex_is_fine():
    # two spheres in one matrix, one fixed vertex on each
    Qa = -cotmatrix(*icosphere(1))
    n = Qa.shape[0]
    Q = sp.block_diag([Qa, Qa], format="csr")
    x = la.MinQuadWithFixed(Q, [0, n + 5]).solve(None, [1.0, 2.0])
    _assert_close("component 1 constant", x[:n], 1.0, 1e-12)
    _assert_close("component 2 constant", x[n:], 2.0, 1e-12)


# ---------------------------------------------------------------------------- Warp arrays
def test_warp_arrays_in_and_out(device, sphere_system):
    import warp as wp

    Q, fixed, values, l = sphere_system
    want = dense_min_quad(Q, fixed, values, l)
    for backend in BACKENDS:
        opts = {"device": device, "tol": CG_TOL} if backend == "warp" else {}
        if backend == "cholespy" and device != "cpu":
            opts = {"device": device}
        solver = la.MinQuadWithFixed(Q, fixed, backend=backend, **opts)
        lw = wp.array(l, dtype=wp.float64, device=device)
        vw = wp.array(values, dtype=wp.float64, device=device)
        x = solver.solve(lw, vw)
        assert is_warp_array(x) and x.device == wp.get_device(device) and x.shape == (Q.shape[0], 3)
        got = x.numpy()
        assert np.array_equal(got[fixed], values)
        _assert_close(f"{backend} on {device}", got, want, 1e-9)
        out = wp.empty(Q.shape[0], dtype=wp.float64, device=device)
        assert solver.solve(lw[:, 0].contiguous(), vw[:, 0].contiguous(), out=out) is out
        _assert_close(f"{backend} on {device}, one column", out.numpy(), want[:, 0], 1e-9)
        # factorize: wp.array b -> wp.array x on the same device
        fac = solver.factorization
        bw = wp.array(np.ones((fac.n, 2)), dtype=wp.float64, device=device)
        xb = fac.solve(bw)
        assert is_warp_array(xb) and xb.shape == (fac.n, 2)


def test_warp_cg_reports_and_warm_starts(device):
    V, F = icosphere(1)
    A = (-cotmatrix(V, F) + sp.eye(len(V))).tocsr()
    b = np.random.default_rng(7).normal(size=(len(V), 3))
    fac = la.factorize(A, backend="warp", device=device, tol=1e-10)
    x = fac.solve(b)
    info = fac.info
    assert info.converged and info.iterations > 0
    assert info.residual <= info.tolerance <= 1e-10 * info.rhs_norm * (1 + 1e-12)
    _assert_close("cg", x, sla.spsolve(A.tocsc(), b), 1e-8)
    fac.solve(b)  # warm start from the solution: converged before the first iteration
    assert fac.info.iterations == 0
    fac.reset()
    fac.solve(b)
    assert fac.info.iterations == info.iterations


def test_warp_cg_zero_right_hand_side_after_a_warm_start():
    V, F = icosphere(1)
    A = (-cotmatrix(V, F) + sp.eye(len(V))).tocsr()
    b = np.random.default_rng(8).normal(size=(len(V), 2))
    fac = la.factorize(A, backend="warp", device="cpu", tol=1e-10)
    fac.solve(b)
    b[:, 1] = 0.0  # the warm start of column 1 is now far from its solution, x = 0
    x = fac.solve(b)
    assert np.all(x[:, 1] == 0.0)
    _assert_close("column 0", x[:, 0], sla.spsolve(A.tocsc(), b[:, 0]), 1e-8)


def test_warp_cg_raises_when_not_converged():
    V, F = icosphere(1)
    A = (-cotmatrix(V, F) + 1e-3 * sp.eye(len(V))).tocsr()
    fac = la.factorize(A, backend="warp", device="cpu", tol=1e-12, maxiter=3, check_every=1)
    with pytest.raises(la.ConvergenceError, match=r"did not converge in 3 iterations: residual") as err:
        fac.solve(np.random.default_rng(9).normal(size=len(V)))
    assert err.value.info.iterations == 3 and not err.value.info.converged


# ---------------------------------------------------------------------------- errors
def test_factorize_rejects_bad_matrices():
    with pytest.raises(TypeError, match="A must be a scipy sparse matrix or a 2-D numpy array, got list"):
        la.factorize([[1.0]])
    with pytest.raises(ValueError, match=r"A must be square, got shape \(2, 3\)"):
        la.factorize(sp.random(2, 3, density=1.0))
    with pytest.raises(ValueError, match="A is empty"):
        la.factorize(sp.csr_matrix((0, 0)))
    with pytest.raises(ValueError, match=r"A must be a 2-D matrix, got an array of shape \(3,\)"):
        la.factorize(np.ones(3))
    with pytest.raises(TypeError, match="A must have a real dtype, got complex128"):
        la.factorize(sp.eye(3, dtype=complex))
    A = sp.eye(4, format="lil")
    A[2, 1] = A[1, 2] = np.nan
    with pytest.raises(
        ValueError, match=r"A contains a non-finite entry A\[1, 2\] = nan \(2 non-finite entries in all\)"
    ):
        la.factorize(A)
    B = sp.eye(4, format="lil") * 2
    B[3, 0], B[0, 3] = 0.5, 0.25
    with pytest.raises(
        ValueError,
        match=r"A is not symmetric: A\[0, 3\] = 0\.25 but A\[3, 0\] = 0\.5 \(largest asymmetry 0\.25",
    ):
        la.factorize(B)


def test_factorize_rejects_bad_backends_and_options():
    with pytest.raises(
        ValueError, match=r"backend must be one of \['scipy', 'cholespy', 'warp', 'schur'\], got 'cholmod'"
    ):
        la.factorize(sp.eye(3), backend="cholmod")
    with pytest.raises(TypeError, match="backend must be a string"):
        la.factorize(sp.eye(3), backend=None)
    with pytest.raises(TypeError, match="backend 'scipy' does not take that option"):
        la.factorize(sp.eye(3), device="cuda")
    with pytest.raises(ValueError, match="permc_spec must be one of"):
        la.factorize(sp.eye(3), permc_spec="AMD")
    with pytest.raises(ValueError, match="tol must be positive"):
        la.factorize(sp.eye(3), backend="warp", device="cpu", tol=0.0)


def test_singular_matrices_are_named_before_factorizing():
    L = cotmatrix(*icosphere(1))  # 42 vertices
    with pytest.raises(ValueError, match="component of 42 vertices containing vertex 0 has no fixed vertex"):
        la.factorize(-L)
    Q = sp.block_diag([-L, -L], format="csr")
    with pytest.raises(
        ValueError, match=r"component of 42 vertices containing vertex 42 has no fixed vertex"
    ):
        la.MinQuadWithFixed(Q, [3])
    with pytest.raises(ValueError, match=r"containing vertex 0 .*\(2 such components in all\)"):
        la.MinQuadWithFixed(Q, [])
    # singular for another reason than constants: SuperLU's exact zero pivot
    S = sp.csr_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]) + np.diag([0.0, 0.0]))
    with pytest.raises(la.FactorizationError, match="the matrix is singular: SuperLU"):
        la.factorize(S, check_singular=False)
    assert checks.singular_components(-L + 1e-3 * sp.eye(42), np.zeros(0, np.int64)) == []


def test_spd_backends_reject_indefinite_matrices():
    L = cotmatrix(*icosphere(1))
    for backend in BACKENDS:
        if backend == "scipy":
            continue
        with pytest.raises(
            ValueError,
            match=rf"A\[0, 0\] = -?[0-9.e-]+ is not positive, but the '{backend}' backend .*pass -L",
        ):
            la.factorize(L - sp.eye(42), backend=backend, **_options(backend))
        with pytest.raises(
            ValueError, match=rf"Q\[\d+, \d+\] = .* is not positive, but the '{backend}' backend"
        ):
            la.MinQuadWithFixed(L, [0], backend=backend, **_options(backend))


def test_cholespy_reports_a_matrix_that_is_not_positive_definite():
    if "cholespy" not in BACKENDS:
        pytest.skip("cholespy not installed")
    A = sp.csr_matrix(np.array([[1.0, 2.0], [2.0, 1.0]]))  # positive diagonal, eigenvalue -1
    with pytest.raises(la.FactorizationError, match="not positive definite: cholespy stopped"):
        la.factorize(A, backend="cholespy")
    with pytest.raises(
        ValueError, match=r"Q_uu \(Q without the fixed rows and columns\): the matrix is not positive"
    ):
        la.MinQuadWithFixed(sp.block_diag([A, sp.eye(1)]), [2], backend="cholespy")


def test_missing_cholespy_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "cholespy", None)
    with pytest.raises(ImportError, match=r"pip install cholespy \(or pip install warpdeform\[cholespy\]\)"):
        la.factorize(sp.eye(3), backend="cholespy")


def test_fixed_indices_are_checked():
    Q = -cotmatrix(*icosphere(0))  # 12 vertices
    with pytest.raises(TypeError, match="fixed must be an integer array, got dtype float64"):
        la.MinQuadWithFixed(Q, [0.0, 1.0])
    with pytest.raises(ValueError, match="fixed contains 12, but the matrix has 12 rows"):
        la.MinQuadWithFixed(Q, [0, 12])
    with pytest.raises(ValueError, match="fixed contains -1, but indices must be non-negative"):
        la.MinQuadWithFixed(Q, [-1])
    with pytest.raises(ValueError, match=r"fixed contains 3 more than once \(at positions 1, 3\)"):
        la.MinQuadWithFixed(Q, [0, 3, 5, 3])
    with pytest.raises(ValueError, match=r"fixed must have shape \(n,\)"):
        la.MinQuadWithFixed(Q, [[0, 1]])


def test_solve_arguments_are_checked():
    import warp as wp

    Q = -cotmatrix(*icosphere(0))
    solver = la.MinQuadWithFixed(Q, [0, 5])
    with pytest.raises(
        ValueError, match=r"values must have shape \(2,\) or \(2, k\): one row per fixed index, got \(3,\)"
    ):
        solver.solve(None, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="values is required: 2 rows are fixed"):
        solver.solve(np.zeros(12))
    with pytest.raises(ValueError, match=r"l must have shape \(12,\) or \(12, k\), got \(11,\)"):
        solver.solve(np.zeros(11), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"l has shape \(12, 3\) but values \(2,\)"):
        solver.solve(np.zeros((12, 3)), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"values contains a non-finite value \(nan\)"):
        solver.solve(None, [1.0, np.nan])
    with pytest.raises(ValueError, match=r"out must have shape \(12,\)"):
        solver.solve(None, [1.0, 2.0], out=np.empty(11))
    with pytest.raises(TypeError, match="values is list but the other argument a wp.array"):
        solver.solve(wp.zeros(12, dtype=wp.float64, device="cpu"), [1.0, 2.0])
    with pytest.raises(TypeError, match="l must be a wp.array of float64, got float32"):
        solver.solve(
            wp.zeros(12, dtype=wp.float32, device="cpu"), wp.zeros(2, dtype=wp.float64, device="cpu")
        )
    fac = solver.factorization
    with pytest.raises(ValueError, match=r"b must have shape \(10,\) or \(10, k\), got \(12,\)"):
        fac.solve(np.zeros(12))
    with pytest.raises(TypeError, match="b must be a real-valued array"):
        fac.solve(np.array(["a"] * 10))
    with pytest.raises(TypeError, match="out must be a float64 numpy array for numpy b"):
        fac.solve(np.zeros(10), out=np.zeros(10, dtype=np.float32))


def test_warp_backend_keeps_arrays_on_its_device():
    import warp as wp

    A = (-cotmatrix(*icosphere(0)) + sp.eye(12)).tocsr()
    fac = la.factorize(A, backend="warp", device="cpu")
    if not wp.is_cuda_available():
        pytest.skip("needs a CUDA device to put b elsewhere")
    with pytest.raises(ValueError, match="b lives on cuda:0, but this factorization solves on cpu"):
        fac.solve(wp.zeros(12, dtype=wp.float64, device="cuda:0"))


def test_more_argument_errors():
    import warp as wp

    Q = -cotmatrix(*icosphere(0))
    solver = la.MinQuadWithFixed(Q, [0, 5])
    with pytest.raises(ValueError, match=r"l is empty \(shape \(12, 0\)\)"):
        solver.solve(np.zeros((12, 0)), np.zeros((2, 0)))
    with pytest.raises(TypeError, match="out must be a float64 numpy array for numpy input"):
        solver.solve(None, [1.0, 2.0], out=[0.0] * 12)
    with pytest.raises(ValueError, match=r"x must have shape \(12,\) or \(12, k\), got \(3,\)"):
        solver.energy(np.zeros(3))
    strided = wp.zeros((12, 2), dtype=wp.float64, device="cpu")[:, 0]
    with pytest.raises(ValueError, match="l must be a contiguous wp.array"):
        solver.solve(strided, wp.zeros(2, dtype=wp.float64, device="cpu"))
    with pytest.raises(TypeError, match="out must be a wp.array, got numpy float64 array"):
        solver.factorization.solve(wp.zeros(10, dtype=wp.float64, device="cpu"), out=np.zeros(10))


def test_option_errors_are_not_blamed_on_the_reduced_matrix():
    Q = -cotmatrix(*icosphere(0))
    with pytest.raises(ValueError, match="^tol must be positive"):
        la.MinQuadWithFixed(Q, [0], backend="warp", device="cpu", tol=-1.0)


# ---------------------------------------------------------------------------- Schur complements
def _mesh_system(subdivisions: int = 3):
    V, F = icosphere(subdivisions)
    return V, (-cotmatrix(V, F) + 0.01 * massmatrix(V, F)).tocsr()


def test_schur_dissection_partitions_into_uncoupled_leaves():
    from warpdeform.linalg.schur import dissection

    V, A = _mesh_system(3)
    parts = dissection(V, A, 100)
    allidx = np.sort(np.concatenate([S for S, _ in parts]))
    assert np.array_equal(allidx, np.arange(len(V)))  # every unknown exactly once
    leaf_of = np.full(len(V), -1)
    leaves = [S for S, sep in parts if not sep]
    assert len(leaves) > 4 and max(len(S) for S in leaves) <= 100
    for d, S in enumerate(leaves):
        leaf_of[S] = d
    C = A.tocoo()
    both = (leaf_of[C.row] >= 0) & (leaf_of[C.col] >= 0)
    assert np.all(leaf_of[C.row][both] == leaf_of[C.col][both]), "two leaves are coupled"
    # the separators are a small part of a surface mesh
    assert 0 < sum(len(S) for S, sep in parts if sep) < 0.5 * len(V)


@pytest.mark.parametrize("leaf", ["auto", 40, 300, 100000])
def test_schur_matches_spsolve_for_every_leaf_size_and_system_count(leaf):
    V, A = _mesh_system(3)
    rng = np.random.default_rng(11)
    fac = la.factorize(A, backend="schur", device="cpu", points=V, leaf=leaf)
    if leaf == 100000:
        assert fac.separator_size == 0 and fac.leaf_count == 1
    else:
        assert fac.separator_size > 0 and fac.leaf_count > 1
    for k in (1, 2, 3, 4, 7):
        b = rng.normal(size=(len(V), k))
        want = sla.spsolve(A.tocsc(), b).reshape(b.shape)
        _assert_close(f"leaf {leaf}, k {k}", fac.solve(b), want, 1e-10 * np.abs(want).max())


def test_schur_without_points_dissects_the_graph_and_handles_components():
    V, A = _mesh_system(2)
    B = sp.block_diag([A, 2.0 * A], format="csr")  # two components: unreachable hop distances
    fac = la.factorize(B, backend="schur", device="cpu", leaf=50)
    assert fac.separator_size > 0
    b = np.random.default_rng(3).normal(size=(B.shape[0], 3))
    want = sla.spsolve(B.tocsc(), b)
    _assert_close("two components", fac.solve(b), want, 1e-10 * np.abs(want).max())


def test_schur_is_deterministic_and_keeps_warp_arrays_on_device(device):
    import warp as wp

    V, A = _mesh_system(2)
    fac = la.factorize(A, backend="schur", device=device, points=V, leaf=64)
    b = wp.array(np.random.default_rng(5).normal(size=(3, len(V))), dtype=wp.float64, device=device)
    x1, x2 = wp.empty_like(b), wp.empty_like(b)
    fac._solve_rows(b, x1)
    fac._solve_rows(b, x2)
    assert np.array_equal(x1.numpy(), x2.numpy())  # fixed summation order: the same bits
    want = sla.spsolve(A.tocsc(), b.numpy().T).T
    _assert_close("rows", x1.numpy(), want, 1e-10 * np.abs(want).max())
    xw = fac.solve(wp.array(b.numpy().T.copy(), dtype=wp.float64, device=device))
    assert is_warp_array(xw) and xw.device == wp.get_device(device)


def test_schur_errors_are_named():
    V, A = _mesh_system(1)
    with pytest.raises(ValueError, match="leaf must be a positive integer or 'auto'"):
        la.factorize(A, backend="schur", device="cpu", leaf="big")
    with pytest.raises(ValueError, match="leaf"):
        la.factorize(A, backend="schur", device="cpu", leaf=0)
    with pytest.raises(ValueError, match="points"):
        la.factorize(A, backend="schur", device="cpu", points=V[:-1])
    with pytest.raises(ValueError, match=r"needs [\d,]+ dense float64 entries .*max_entries"):
        la.factorize(A, backend="schur", device="cpu", max_entries=100)
    # positive diagonal, indefinite: a leaf block or the Schur complement has no Cholesky factor
    M = sp.csr_matrix(np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(la.FactorizationError, match="not positive definite: the Cholesky factorization"):
        la.factorize(M, backend="schur", device="cpu")
    big = sp.kron(sp.eye(40), M, format="csr") + sp.diags(np.full(80, 1e-3))  # indefinite blocks
    with pytest.raises(la.FactorizationError, match="not positive definite"):
        la.factorize(
            big, backend="schur", device="cpu", points=np.random.default_rng(0).normal(size=(80, 3)), leaf=8
        )


def test_schur_on_a_real_mesh_matches_superlu(assets):
    """The cheburashka (6.7k vertices): the fixed-value system of a mesh from the wild."""
    from warpdeform.geometry.mesh import Mesh

    mesh = Mesh.load(assets / "meshes" / "libigl" / "cheburashka.off")
    V, F = mesh.vertices, mesh.faces
    fixed = np.flatnonzero(V[:, 1] < np.percentile(V[:, 1], 5))
    Q = -cotmatrix(V, F)
    free = np.setdiff1d(np.arange(len(V)), fixed)
    A = Q[free][:, free].tocsr()
    fac = la.factorize(A, backend="schur", device="cpu", points=V[free])
    assert fac.leaf_count > 1 and fac.separator_size > 0
    b = np.random.default_rng(8).normal(size=(len(free), 3))
    want = sla.spsolve(A.tocsc(), b)
    _assert_close("cheburashka", fac.solve(b), want, 1e-9 * np.abs(want).max())
