"""Shape matching (Mueller et al. 2005): the Warp step against a naive float64 oracle, plus the
physical invariants of the method."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import warp as wp
from reference.shape_matching import ReferenceModel, reference_fit, reference_lattice_clusters, reference_step

import warpdeform as wd
from warpdeform.dynamics import Box, ClusterSet, Plane, Sphere, lattice_clusters

MODES = ["rigid", "linear", "quadratic"]


def _random_body(seed: int = 0, n: int = 60, cluster_count: int = 6, size: int = 20):
    rng = np.random.default_rng(seed)
    x0 = rng.random((n, 3))
    clusters = [np.sort(rng.choice(n, size, replace=False)) for _ in range(cluster_count)] + [np.arange(n)]
    masses = rng.uniform(0.5, 2.0, n)
    return rng, x0, clusters, masses


def _deformed(rng, x0, amount=0.3, noise=0.02):
    A = np.eye(3) + amount * rng.standard_normal((3, 3))
    return x0 @ A.T + noise * rng.standard_normal(x0.shape)


def _procrustes_residual(x: np.ndarray, x0: np.ndarray) -> float:
    """Largest distance of x from the best rigid motion of x0 (Kabsch, reflection excluded)."""
    a, b = x0 - x0.mean(0), x - x.mean(0)
    U, _, Vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(U @ Vt))
    R = U @ np.diag([1, 1, d]) @ Vt
    return float(np.abs(b - a @ R.T).max())


def _report(name, got, want):
    err = np.abs(np.asarray(got) - np.asarray(want))
    where = np.unravel_index(np.argmax(err), err.shape)
    return f"{name}: max |warp - reference| = {err.max():.3e} at {where}"


# ------------------------------------------------------------------------------ oracle
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("plastic", [False, True], ids=["elastic", "plastic"])
def test_step_matches_reference(device, mode, plastic):
    """Five steps with overlapping clusters, masses, gravity, damping and a ground plane."""
    rng, x0, clusters, masses = _random_body(1)
    params = dict(mode=mode, alpha=0.7, beta=0.6, damping=0.5, gravity=(0.0, -9.81, 0.0))
    if plastic:
        params.update(plastic_yield=0.05, plastic_creep=20.0, plastic_max=0.5)
    model = wd.ShapeMatching(
        x0,
        masses=masses,
        clusters=clusters,
        ground=-0.05,
        friction=0.4,
        restitution=0.2,
        device=device,
        **params,
    )
    ref = ReferenceModel(
        x0,
        masses,
        clusters,
        colliders=[
            dict(kind="plane", point=np.array([0, -0.05, 0]), normal=(0, 1, 0), friction=0.4, restitution=0.2)
        ],
        **{k: v for k, v in params.items()},
    )
    x, v = _deformed(rng, x0), 0.3 * rng.standard_normal(x0.shape)
    state = model.state(x, v)
    Sp = np.tile(np.eye(3), (len(clusters), 1, 1))
    dt = 0.01
    for _ in range(5):
        model.step(state, state, dt)
        x, v, Sp = reference_step(ref, x, v, Sp, dt)
    got_x, got_v, got_S = state.positions.numpy(), state.velocities.numpy(), state.plastic.numpy()
    assert np.abs(got_x - x).max() < 2e-5, _report("positions", got_x, x)
    # velocities carry the goal error divided by h
    assert np.abs(got_v - v).max() < 2e-3, _report("velocities", got_v, v)
    assert np.abs(got_S - Sp).max() < 1e-5, _report("plastic states", got_S, Sp)
    if plastic:
        assert np.abs(Sp - np.eye(3)).max() > 0.02  # the clusters did yield
        assert (x[:, 1] >= -0.05 - 1e-9).all()


def test_colliders_and_kinematic_match_reference(device):
    """Sphere, rotated box and plane with friction and restitution; one pinned, one dragged particle."""
    rng, x0, clusters, masses = _random_body(2)
    x0 = x0 + np.array([0.0, 0.3, 0.0])
    q = np.array([0.2, -0.1, 0.3, 0.9])
    q /= np.linalg.norm(q)
    cols = [
        Plane(point=(0, 0.2, 0), normal=(0.1, 1.0, 0.0), friction=0.8, restitution=0.0),
        Sphere(center=(0.5, 0.2, 0.5), radius=0.25, friction=0.3, restitution=0.5),
        Box(center=(0.2, 0.4, 0.8), half_extents=(0.2, 0.1, 0.15), rotation=q, friction=0.1, restitution=0.9),
    ]
    ref_cols = [
        dict(
            kind="plane", point=np.array([0, 0.2, 0]), normal=(0.1, 1.0, 0.0), friction=0.8, restitution=0.0
        ),
        dict(kind="sphere", center=np.array([0.5, 0.2, 0.5]), radius=0.25, friction=0.3, restitution=0.5),
        dict(
            kind="box",
            center=np.array([0.2, 0.4, 0.8]),
            half_extents=(0.2, 0.1, 0.15),
            rotation=q,
            friction=0.1,
            restitution=0.9,
        ),
    ]
    model = wd.ShapeMatching(
        x0,
        masses=masses,
        clusters=clusters,
        mode="linear",
        alpha=0.5,
        beta=0.3,
        colliders=cols,
        pinned=[3],
        device=device,
    )
    model.set_kinematic([7], [[0.4, 0.9, 0.4]])
    kin = np.zeros(len(x0), bool)
    kin[[3, 7]] = True
    targets = x0.copy()
    targets[7] = [0.4, 0.9, 0.4]
    ref = ReferenceModel(
        x0,
        masses,
        clusters,
        mode="linear",
        alpha=0.5,
        beta=0.3,
        colliders=ref_cols,
        kinematic=kin,
        targets=targets,
    )
    x, v = x0.copy(), np.tile([0.0, -2.0, 0.0], (len(x0), 1)) + 0.5 * rng.standard_normal(x0.shape)
    state = model.state(x, v)
    Sp = np.tile(np.eye(3), (len(clusters), 1, 1))
    hits = np.zeros(len(x0), bool)
    for _ in range(8):
        model.step(state, state, 0.01)
        x, v, Sp = reference_step(ref, x, v, Sp, 0.01)
        for col in ref_cols:
            from reference.shape_matching import collider_contact

            hits |= np.array(
                [collider_contact(col, xi)[1] > -1e-9 and collider_contact(col, xi)[1] < 1e-6 for xi in x]
            )
    got_x, got_v = state.positions.numpy(), state.velocities.numpy()
    assert np.abs(got_x - x).max() < 2e-5, _report("positions", got_x, x)
    assert np.abs(got_v - v).max() < 2e-3, _report("velocities", got_v, v)
    assert hits.sum() >= 5, "the scene should bring several particles into contact"
    np.testing.assert_allclose(got_x[3], x0[3], atol=1e-6)
    np.testing.assert_allclose(got_x[7], [0.4, 0.9, 0.4], atol=1e-6)
    model.release([7])
    assert model.kinematic.numpy()[[3, 7]].tolist() == [1, 0]


@pytest.mark.parametrize("mode", MODES)
def test_goal_positions_match_reference_with_plastic_state(device, mode):
    """Goals for a given (non-identity) plastic state: checks the closed forms against the
    oracle's explicit re-fit to the plastic rest shape S_p q."""
    rng, x0, clusters, masses = _random_body(3)
    model = wd.ShapeMatching(x0, masses=masses, clusters=clusters, mode=mode, beta=0.6, device=device)
    ref = ReferenceModel(x0, masses, clusters, mode=mode, beta=0.6)
    x = _deformed(rng, x0)
    Sp = np.eye(3) + 0.2 * rng.standard_normal((len(clusters), 3, 3))
    Sp /= np.cbrt(np.linalg.det(Sp))[:, None, None]
    state = model.state(x)
    state.plastic.assign(Sp.astype(np.float32))
    got = model.goal_positions(state)
    want, _ = reference_fit(ref, x, Sp, 0.01)
    assert np.abs(got - want).max() < 5e-6, _report("goals", got, want)
    np.testing.assert_array_equal(state.plastic.numpy(), Sp.astype(np.float32))  # unchanged


def test_lattice_clusters_match_brute_force():
    rng = np.random.default_rng(4)
    pts = rng.random((300, 3)) * [1.0, 0.6, 0.3]
    cs = lattice_clusters(pts, 0.2, width=1)
    want = reference_lattice_clusters(pts, 0.2, width=1)
    assert len(cs) == len(want)
    for c in range(len(cs)):
        np.testing.assert_array_equal(np.sort(cs[c]), want[c])
    # strided centres still cover every particle
    cs2 = lattice_clusters(pts, 0.1, width=1, stride=3)
    assert np.unique(cs2.members).size == len(pts)
    assert len(cs2) < len(lattice_clusters(pts, 0.1, width=1))


# ------------------------------------------------------------------------------ invariants
@pytest.mark.parametrize("mode", MODES)
def test_momentum_conserved_without_external_forces(device, mode):
    """sum_i m_i (g_i - x_i) = 0 for every cluster (the goals share its centre of mass, with the
    particle mass split over overlapping clusters), so the total momentum never changes."""
    rng, x0, clusters, masses = _random_body(5)
    model = wd.ShapeMatching(
        x0, masses=masses, clusters=clusters, mode=mode, alpha=0.8, beta=0.7, gravity=(0, 0, 0), device=device
    )
    x, v = _deformed(rng, x0, 0.4, 0.05), 0.2 * rng.standard_normal(x0.shape) + [1.0, -0.5, 0.3]
    state = model.state(x, v)
    p0 = masses @ v
    scale = float(masses @ np.linalg.norm(v, axis=1))
    for _ in range(30):
        model.step(state, state, 0.005)
    p = masses @ state.velocities.numpy()
    assert np.abs(p - p0).max() < 1e-4 * scale, (
        f"momentum drift {np.abs(p - p0).max():.3e} (scale {scale:.3f})"
    )
    # and not trivially so: the goals did change the velocities
    assert np.abs(state.velocities.numpy() - v).max() > 0.5


def test_rigid_mode_returns_to_rest_shape(device):
    """A perturbed body in rigid mode (lattice clusters) settles to its rest shape up to a rigid motion."""
    rng = np.random.default_rng(6)
    g = np.stack(np.meshgrid(*[np.arange(k) * 0.1 for k in (6, 4, 3)], indexing="ij"), -1).reshape(-1, 3)
    model = wd.ShapeMatching(
        g,
        clusters="lattice",
        cluster_spacing=0.1,
        mode="rigid",
        alpha=0.5,
        damping=20.0,
        gravity=(0, 0, 0),
        device=device,
    )
    x = g + 0.03 * rng.standard_normal(g.shape)
    state = model.state(x, 0.2 * rng.standard_normal(g.shape))
    before = _procrustes_residual(x, g)
    model.simulate(state, 0.01, 400)
    after = _procrustes_residual(state.positions.numpy(), g)
    assert before > 0.03
    assert after < 1e-4, f"residual from rest shape after settling: {after:.3e} (before {before:.3e})"


@pytest.mark.parametrize("clusters", ["one", "lattice"])
def test_quadratic_mode_reproduces_quadratic_deformation(device, clusters):
    """x = T(x0) with T quadratic: the quadratic fit (beta = 1) reproduces it exactly, g = x."""
    rng = np.random.default_rng(7)
    x0 = rng.random((200, 3))
    L = np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    Q = 0.4 * rng.standard_normal((3, 6))

    def T(p):
        mono = np.stack(
            [
                p[:, 0] ** 2,
                p[:, 1] ** 2,
                p[:, 2] ** 2,
                p[:, 0] * p[:, 1],
                p[:, 1] * p[:, 2],
                p[:, 2] * p[:, 0],
            ],
            1,
        )
        return p @ L.T + mono @ Q.T + np.array([0.3, -1.0, 2.0])

    kw = dict(clusters="lattice", cluster_spacing=0.3) if clusters == "lattice" else {}
    model = wd.ShapeMatching(x0, mode="quadratic", beta=1.0, gravity=(0, 0, 0), device=device, **kw)
    x = T(x0)
    state = model.state(x)
    goals = model.goal_positions(state)
    assert np.abs(goals - x).max() < 2e-5, _report("goals vs imposed quadratic field", goals, x)
    # with alpha = 1 a step lands on the goals: the deformed body does not move
    model.step(state, state, 0.01)
    assert np.abs(state.positions.numpy() - x).max() < 2e-5
    # a linear fit cannot reproduce it (the test would notice a broken quadratic part)
    lin = wd.ShapeMatching(x0, mode="linear", beta=1.0, device=device, **kw)
    assert np.abs(lin.goal_positions(lin.state(x)) - x).max() > 1e-2


def test_free_fall_matches_discrete_and_continuous_solution(device):
    """Symplectic Euler: v_n = v0 + n h g and y_n = y0 + h sum_k v_k, i.e.
    y_n = y0 + v0 t + g t^2 / 2 + g h t / 2 (t = n h): the exact trajectory up to O(h)."""
    rng = np.random.default_rng(8)
    x0 = rng.random((50, 3))
    v0 = np.array([0.5, 2.0, -0.3])
    gvec = np.array([0.0, -9.81, 0.0])
    T = 0.5
    errors = []
    for h in (1 / 50, 1 / 100):
        model = wd.ShapeMatching(
            x0, mode="linear", beta=0.5, clusters="lattice", cluster_spacing=0.3, device=device
        )
        state = model.state(x0, np.tile(v0, (50, 1)))
        n = int(round(T / h))
        model.simulate(state, h, n)
        t = n * h
        discrete = x0 + v0 * t + gvec * t * t / 2 + gvec * h * t / 2
        got = state.positions.numpy()
        assert np.abs(got - discrete).max() < 1e-4, _report(
            f"h={h}: positions vs discrete formula", got, discrete
        )
        # float32 round-off in g - x, divided by h, is the velocity noise floor
        np.testing.assert_allclose(state.velocities.numpy(), np.tile(v0 + gvec * t, (50, 1)), atol=1e-3)
        errors.append(np.abs(got - (x0 + v0 * t + gvec * t * t / 2)).max())
    # first order: halving h halves the error against the continuous solution
    assert errors[0] == pytest.approx(9.81 * (1 / 50) * T / 2, rel=1e-2)
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=2e-2)


@pytest.mark.parametrize("mode", MODES)
def test_alpha_one_large_dt_stays_bounded(device, mode):
    """The paper's stability claim: with alpha = 1 a step lands on the goals (plus the body's
    motion), so even huge steps with gravity and a ground never blow up: the body keeps its size
    and its shape error does not grow."""
    rng = np.random.default_rng(9)
    g = np.stack(np.meshgrid(*[np.arange(k) * 0.1 for k in (5, 4, 3)], indexing="ij"), -1).reshape(-1, 3)
    size = np.abs(g - g.mean(0)).max()
    for dt in (0.5, 5.0, 50.0):
        model = wd.ShapeMatching(
            g,
            clusters="lattice",
            cluster_spacing=0.1,
            mode=mode,
            alpha=1.0,
            beta=0.5,
            ground=-1.0,
            device=device,
        )
        x = g + 0.1 * rng.standard_normal(g.shape)
        state = model.state(x)
        residuals = []
        for _ in range(30):
            model.step(state, state, dt)
            x = state.positions.numpy()
            assert np.isfinite(x).all()
            assert x[:, 1].min() >= -1.0 - 1e-4 * dt * dt
            residuals.append(_procrustes_residual(x, g))
        spread = np.abs(x - x.mean(0)).max()
        assert spread < 3 * size, f"dt={dt}: spread {spread:.3g} vs size {size:.3g}"
        # undamped, the shape error oscillates (|eigenvalues| = 1 for alpha = 1) but stays bounded
        assert max(residuals) < 2 * size, f"dt={dt}: shape error {max(residuals):.3g} vs size {size:.3g}"


def test_plasticity_leaves_permanent_deformation(device):
    """Stretched past the yield point, a plastic body keeps part of the stretch; an elastic one
    returns to its rest shape."""
    g = np.stack(np.meshgrid(*[np.arange(k) * 0.1 for k in (8, 3, 3)], indexing="ij"), -1).reshape(-1, 3)
    stretch = np.diag([1.5, 1 / np.sqrt(1.5), 1 / np.sqrt(1.5)])
    results = {}
    for plastic in (False, True):
        kw = dict(plastic_yield=0.1, plastic_creep=50.0, plastic_max=0.4) if plastic else {}
        model = wd.ShapeMatching(
            g,
            clusters="lattice",
            cluster_spacing=0.1,
            mode="rigid",
            alpha=0.3,
            damping=10.0,
            gravity=(0, 0, 0),
            device=device,
            **kw,
        )
        state = model.state(g @ stretch.T)
        model.simulate(state, 0.01, 400)
        x = state.positions.numpy()
        results[plastic] = (_procrustes_residual(x, g), np.ptp(x[:, 0]), state.plastic.numpy())
    elastic, plastic = results[False], results[True]
    assert elastic[0] < 1e-3, f"elastic body did not recover: residual {elastic[0]:.3e}"
    assert plastic[0] > 0.05, f"plastic body recovered (residual {plastic[0]:.3e})"
    assert plastic[1] > np.ptp(g[:, 0]) * 1.1  # still longer than at rest
    Sp = plastic[2]
    dev = np.array([np.linalg.norm(S - np.eye(3), 2) for S in Sp])
    assert dev.max() > 0.1 and dev.max() <= 0.4 + 1e-4  # yielded, bounded by plastic_max
    np.testing.assert_allclose(np.linalg.det(Sp), 1.0, atol=1e-4)  # volume preserving


# ------------------------------------------------------------------------------ API behaviour
def test_in_place_equals_out_of_place_and_is_deterministic(device):
    rng, x0, clusters, masses = _random_body(10)
    model = wd.ShapeMatching(
        x0, masses=masses, clusters=clusters, mode="quadratic", beta=0.5, ground=0.0, device=device
    )
    x, v = _deformed(rng, x0), rng.standard_normal(x0.shape)
    a, b, c = model.state(x, v), model.state(x, v), model.state()
    for _ in range(5):
        model.step(a, a, 0.01)
        model.step(b, c, 0.01)
        b, c = c, b
    np.testing.assert_array_equal(a.positions.numpy(), b.positions.numpy())
    np.testing.assert_array_equal(a.velocities.numpy(), b.velocities.numpy())


@pytest.mark.parametrize("mode", MODES)
def test_split_reductions_match_whole_clusters(device, mode):
    """Clusters reduced in chunks of 7 members (several threads per cluster, as on CUDA) give the
    same step as one thread per cluster, up to float32 summation order."""
    rng, x0, clusters, masses = _random_body(14)
    x, v = _deformed(rng, x0), rng.standard_normal(x0.shape)
    results = []
    for chunk in (0, 7):
        model = wd.ShapeMatching(
            x0,
            masses=masses,
            clusters=clusters,
            mode=mode,
            beta=0.5,
            chunk_size=chunk,
            device=device,
            plastic_yield=0.05,
            plastic_creep=10.0,
        )
        assert model.chunk_count == (len(clusters) if chunk == 0 else sum(-(-len(c) // 7) for c in clusters))
        state = model.state(x, v)
        model.simulate(state, 0.01, 3)
        results.append((state.positions.numpy(), state.plastic.numpy()))
    assert np.abs(results[0][0] - results[1][0]).max() < 1e-5, _report(
        "positions", results[1][0], results[0][0]
    )
    assert np.abs(results[0][1] - results[1][1]).max() < 1e-5


@pytest.mark.parametrize("mode", MODES)
def test_capture_replays_steps(device, mode):
    """Graph capture (CUDA graph; Warp's CPU graph on CPU) replays exactly the captured steps, in
    every mode (the cluster data reach the kernels as a struct of arrays)."""
    rng, x0, clusters, masses = _random_body(11)
    model = wd.ShapeMatching(
        x0, masses=masses, clusters=clusters, mode=mode, beta=0.5, ground=0.0, device=device
    )
    x, v = _deformed(rng, x0), rng.standard_normal(x0.shape)
    ref, cap = model.state(x, v), model.state(x, v)
    try:
        graph = model.capture(cap, 0.01, steps=3)
    except RuntimeError as exc:  # a clear error is acceptable where capture is unsupported
        assert "graph capture" in str(exc)
        pytest.skip(str(exc))
    np.testing.assert_array_equal(cap.positions.numpy(), x.astype(np.float32))  # capturing runs nothing
    graph.launch(repeat=2)
    model.simulate(ref, 0.01, 6)
    np.testing.assert_allclose(cap.positions.numpy(), ref.positions.numpy(), atol=1e-6)


def test_external_forces_and_state_assign(device):
    x0 = np.random.default_rng(12).random((20, 3))
    model = wd.ShapeMatching(x0, masses=np.full(20, 2.0), gravity=(0, 0, 0), device=device)
    state = model.state()
    state.forces.assign(np.tile([4.0, 0.0, 0.0], (20, 1)).astype(np.float32))  # a = f / m = 2
    model.simulate(state, 0.1, 10)
    np.testing.assert_allclose(state.velocities.numpy()[:, 0], 2.0, atol=1e-5)
    other = model.state()
    other.assign(state)
    np.testing.assert_array_equal(other.positions.numpy(), state.positions.numpy())


# ------------------------------------------------------------------------------ meshes
def _check_embedding(mesh, device, resolution):
    model = wd.ShapeMatching.from_mesh(mesh, resolution=resolution, mode="linear", beta=0.5, device=device)
    state = model.state()
    verts = np.asarray(mesh.vertices)
    got = model.embedded_points(state)
    scale = np.abs(verts).max()
    assert np.abs(got - verts).max() < 2e-6 * scale, _report("embedded rest mesh", got, verts)
    # trilinear weights are linear-exact: a rigid motion of the particles moves the mesh rigidly
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    moved = model.state(model.rest_positions @ R.T + [1.0, 2.0, 3.0])
    out = wd.to_warp(np.zeros_like(verts), wp.vec3, device)
    model.embedded_points(moved, out=out)
    want = verts @ R.T + [1.0, 2.0, 3.0]
    assert np.abs(out.numpy() - want).max() < 1e-5 * (scale + 3), _report(
        "embedded moved mesh", out.numpy(), want
    )
    w = model.embedding.weights
    assert (w >= -1e-12).all() and np.allclose(w.sum(1), 1.0)
    return model


def test_from_mesh_procedural_sphere(device):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    model = _check_embedding(sphere, device, 10)
    # interior filled: the particle lattice holds about the ball's volume of cells
    h = model.embedding.spacing
    filled = model.masses.sum() / 1000.0
    assert 4 / 3 * np.pi * 0.5**3 < filled < (1.0 + 2 * h) ** 3


def test_from_mesh_strided_clusters_and_bad_input():
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 0.5, 0.5))
    dense = wd.ShapeMatching.from_mesh(box, resolution=8, device="cpu")
    sparse = wd.ShapeMatching.from_mesh(box, resolution=8, cluster_stride=2, device="cpu")
    assert sparse.particle_count == dense.particle_count
    assert sparse.cluster_count < dense.cluster_count / 4
    assert np.unique(sparse.clusters.members).size == sparse.particle_count  # everyone is in a cluster
    with pytest.raises(ValueError, match="resolution must be at least 1, got 0"):
        wd.ShapeMatching.from_mesh(box, resolution=0, device="cpu")
    with pytest.raises(TypeError, match="from_mesh sets masses itself"):
        wd.ShapeMatching.from_mesh(box, masses=np.ones(3), device="cpu")
    with pytest.raises(TypeError, match="mesh must be a warpdeform.Mesh"):
        wd.ShapeMatching.from_mesh("box.obj", device="cpu")


@pytest.mark.parametrize(
    "name", ["meshes/libigl/decimated-knight.off", "meshes/keenan-crane/spot_triangulated.obj"]
)
def test_from_mesh_real_meshes(device, assets, name):
    mesh = wd.Mesh.load(assets / name)
    model = _check_embedding(mesh, device, 12)
    assert model.particle_count > 100
    # a drop onto the ground stays above it and the embedded mesh follows
    lo = mesh.vertices[:, 1].min()
    model2 = wd.ShapeMatching.from_mesh(
        mesh, resolution=8, mode="linear", beta=0.3, alpha=0.5, ground=lo - 0.1 * mesh.diagonal, device=device
    )
    state = model2.state()
    model2.simulate(state, 1 / 120, 30)
    pts = model2.embedded_points(state)
    assert np.isfinite(pts).all()
    assert pts[:, 1].mean() < mesh.vertices[:, 1].mean()


# ------------------------------------------------------------------------------ bad input
def test_bad_input_messages():
    x0 = np.random.default_rng(13).random((10, 3))
    with pytest.raises(ValueError, match=r"clusters\[1\] is empty"):
        wd.ShapeMatching(x0, clusters=[[0, 1, 2], []], device="cpu")
    with pytest.raises(ValueError, match=r"clusters\[0\] contains 10, but there are 10 particles"):
        wd.ShapeMatching(x0, clusters=[[0, 10]], device="cpu")
    with pytest.raises(ValueError, match=r"clusters\[0\] contains -1"):
        wd.ShapeMatching(x0, clusters=[[-1, 2]], device="cpu")
    with pytest.raises(ValueError, match=r"clusters\[1\] lists particle 2 more than once"):
        wd.ShapeMatching(x0, clusters=[[0, 1], [2, 2, 3]], device="cpu")
    with pytest.raises(TypeError, match=r"clusters\[0\] must hold integer"):
        wd.ShapeMatching(x0, clusters=[[0.0, 1.0]], device="cpu")
    with pytest.raises(ValueError, match="clusters is empty"):
        wd.ShapeMatching(x0, clusters=[], device="cpu")
    with pytest.raises(ValueError, match=r"masses must be positive, but masses\[4\] = 0.0"):
        wd.ShapeMatching(x0, masses=[1.0] * 4 + [0.0] + [1.0] * 5, device="cpu")
    with pytest.raises(ValueError, match=r"masses must have shape \(10,\)"):
        wd.ShapeMatching(x0, masses=np.ones(3), device="cpu")
    with pytest.raises(ValueError, match=r"alpha must be in \(0, 1\], got 0.0"):
        wd.ShapeMatching(x0, alpha=0.0, device="cpu")
    with pytest.raises(ValueError, match=r"alpha must be in \(0, 1\], got 1.5"):
        wd.ShapeMatching(x0, alpha=1.5, device="cpu")
    with pytest.raises(ValueError, match=r"beta must be in \[0, 1\], got -0.1"):
        wd.ShapeMatching(x0, beta=-0.1, device="cpu")
    bad = x0.copy()
    bad[3, 1] = np.nan
    with pytest.raises(
        ValueError, match=r"rest_positions contains a non-finite value \(nan\) at index \(3, 1\)"
    ):
        wd.ShapeMatching(bad, device="cpu")
    with pytest.raises(ValueError, match=r"rest_positions must have shape \(n, 3\)"):
        wd.ShapeMatching(x0[:, :2], device="cpu")
    with pytest.raises(ValueError, match="mode must be one of 'rigid', 'linear', 'quadratic'; got 'cubic'"):
        wd.ShapeMatching(x0, mode="cubic", device="cpu")
    with pytest.raises(ValueError, match="damping must be non-negative"):
        wd.ShapeMatching(x0, damping=-1.0, device="cpu")
    with pytest.raises(ValueError, match=r"pinned contains 12, but there are 10 particles"):
        wd.ShapeMatching(x0, pinned=[12], device="cpu")
    with pytest.raises(TypeError, match=r"colliders\[0\] must be a Plane, Sphere or Box"):
        wd.ShapeMatching(x0, colliders=[(0, 1, 0)], device="cpu")
    with pytest.raises(ValueError, match="Sphere.radius must be positive"):
        Sphere(center=(0, 0, 0), radius=0.0)
    with pytest.raises(ValueError, match="Plane.normal must be a non-zero vector"):
        Plane(normal=(0, 0, 0))
    with pytest.raises(ValueError, match="Box.half_extents must be positive"):
        Box(half_extents=(1, -1, 1))
    model = wd.ShapeMatching(x0, device="cpu")
    state = model.state()
    with pytest.raises(ValueError, match="dt must be positive, got -0.1"):
        model.step(state, state, -0.1)
    with pytest.raises(ValueError, match="positions contains a non-finite value"):
        model.state(np.full((10, 3), np.inf))
    other = wd.ShapeMatching(x0[:5], device="cpu").state()
    with pytest.raises(
        ValueError, match="state_in has 5 particles and 1 clusters, but the model has 10 and 1"
    ):
        model.step(other, other, 0.1)
    with pytest.raises(TypeError, match="state_out must be a ShapeMatchingState"):
        model.step(state, "x", 0.1)
    with pytest.raises(ValueError, match="no embedded mesh"):
        model.embedded_points(state)
    with pytest.raises(ValueError, match=r"ClusterSet|offsets must be"):
        ClusterSet([0, 5], [1, 2])
    with pytest.raises(TypeError, match="ClusterSet members must be an integer array, got dtype float64"):
        ClusterSet([0, 2], [0.5, 1.7])  # used to truncate to [0, 1] silently


def test_demo_scene_writes_point_cache(tmp_path):
    from warpdeform.demos import shape_matching as scene
    from warpdeform.usd import read_point_cache

    path = tmp_path / "shape_matching.usdc"
    summary = scene.run(str(path), device="cpu", frames=3, progress=False)
    cache = read_point_cache(path)
    assert cache.points.shape == (3, summary["vertices"], 3)
    assert np.isfinite(cache.points).all()
    assert summary["lowest_point"] >= -1e-5
    assert cache.points[-1][:, 1].mean() < cache.points[0][:, 1].mean()  # falling


# ------------------------------------------------------------------------------ review regressions
def test_step_checks_every_state_array(device):
    """State arrays are public attributes; a replaced one of the wrong length, dtype or kind must
    be refused before a kernel reads or writes it out of bounds (this used to segfault)."""
    x0 = np.random.default_rng(20).random((10, 3))
    model = wd.ShapeMatching(x0, clusters=[[0, 1, 2, 3], [3, 4, 5, 6, 7, 8, 9]], device=device)
    cases = [
        (
            "velocities",
            wp.zeros(3, dtype=wp.vec3, device=device),
            ValueError,
            r"state_in.velocities must have shape \(10,\), got \(3,\)",
        ),
        (
            "forces",
            wp.zeros(10, dtype=wp.float32, device=device),
            TypeError,
            "state_in.forces must be a wp.array of vec3f",
        ),
        (
            "plastic",
            wp.zeros(2, dtype=wp.vec3, device=device),
            TypeError,
            "state_in.plastic must be a wp.array of mat33f",
        ),
        (
            "plastic",
            wp.zeros(1, dtype=wp.mat33, device=device),
            ValueError,
            r"state_in.plastic must have shape \(2,\)|1 clusters",
        ),
        ("forces", np.zeros((10, 3)), TypeError, "state_in.forces must be a wp.array"),
    ]
    for field, arr, exc, msg in cases:
        state = model.state()
        setattr(state, field, arr)
        with pytest.raises(exc, match=msg):
            model.step(state, state, 0.01)
    good, bad = model.state(), model.state()
    bad.velocities = wp.zeros(4, dtype=wp.vec3, device=device)
    with pytest.raises(ValueError, match=r"state_out.velocities must have shape \(10,\)"):
        model.step(good, bad, 0.01)
    with pytest.raises(ValueError, match=r"state.velocities must have shape \(10,\)"):
        model.goal_positions(bad)


def test_empty_index_lists_are_accepted():
    """pinned=[], set_kinematic([]) and release([]) are no-ops (an empty list used to be refused
    as a float64 index array)."""
    x0 = np.random.default_rng(21).random((6, 3))
    model = wd.ShapeMatching(x0, pinned=[], device="cpu")
    assert not model.kinematic.numpy().any()
    model.set_kinematic([])
    model.set_kinematic((), np.zeros((0, 3)))
    model.release([])
    assert not model.kinematic.numpy().any()
    model.set_kinematic([2])
    model.release(())
    assert model.kinematic.numpy().tolist() == [0, 0, 1, 0, 0, 0]


def test_lattice_clusters_refuse_overflowing_cell_keys():
    """A spacing so small that the lattice's cell keys would overflow int64 used to give wrong
    clusters silently (10 points in 2 clusters at spacing 1e-17)."""
    pts = np.random.default_rng(22).random((10, 3))
    with pytest.raises(ValueError, match="spacing 1e-17 is too small for the points' extent"):
        lattice_clusters(pts, 1e-17)
    with pytest.raises(ValueError, match="too small"):
        wd.ShapeMatching(pts, clusters="lattice", cluster_spacing=1e-300, device="cpu")
    assert len(lattice_clusters(pts, 1e-6)) == 10  # fine lattices that fit still work


def test_from_mesh_lattice_is_centred_on_the_mesh():
    """Exactly `resolution` cells along the longest side, the lattice centred on the bounding box:
    a dense box mesh gets a symmetric particle lattice of the box's mass (an extra layer of cells
    used to stick out past the maximum side, doubling the mass at resolution 8)."""
    import trimesh

    box = trimesh.creation.box(extents=(1.0, 0.5, 0.5))
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.05)
    for res in (1, 2, 8, 30):
        model = wd.ShapeMatching.from_mesh((v, f), resolution=res, density=1000.0, device="cpu")
        p = model.rest_positions
        h = model.embedding.spacing
        assert np.ptp(p[:, 0]) == pytest.approx(res * h, rel=1e-9), (
            f"res={res}: {np.ptp(p[:, 0]) / h:.3f} cells along x"
        )
        np.testing.assert_allclose(
            p.min(0) + p.max(0), 0.0, atol=1e-9 * res
        )  # symmetric about the box centre
        if res > 1:  # one cell cannot be thinner than it is long
            assert model.masses.sum() == pytest.approx(1000.0 * 0.25, rel=1e-2), (
                f"res={res}: mass {model.masses.sum():.2f}"
            )
        assert np.abs(model.embedded_points(model.state()) - v).max() < 1e-6


def test_masses_and_positions_that_overflow_float32_are_refused():
    x0 = np.random.default_rng(23).random((4, 3))
    with pytest.raises(ValueError, match=r"masses must be at least .* but masses\[1\] = 1e-45"):
        wd.ShapeMatching(x0, masses=[1.0, 1e-45, 1.0, 1.0], device="cpu")
    with pytest.raises(ValueError, match="rest_positions holds values too large for float32"):
        wd.ShapeMatching(x0 * 1e39, device="cpu")


@contextlib.contextmanager
def counting_warp_arrays(monkeypatch):
    """Yields a list that gets one entry per ``wp.array`` constructed inside the block."""
    created = []
    original = wp.array.__init__

    def counting(self, *args, **kwargs):
        created.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(wp.array, "__init__", counting)
    try:
        yield created
    finally:
        monkeypatch.setattr(wp.array, "__init__", original)


@pytest.mark.parametrize("mode", MODES)
def test_per_frame_calls_allocate_no_arrays(device, mode, monkeypatch):
    """step (in place and ping-pong), simulate, goal_positions(out=) and embedded_points(out=)
    construct no Warp array."""
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.5)
    model = wd.ShapeMatching.from_mesh(
        mesh,
        resolution=4,
        mode=mode,
        beta=0.5,
        plastic_yield=0.01,
        plastic_creep=5.0,
        ground=-0.6,
        device=device,
    )
    a, b = model.state(), model.state()
    out = wp.zeros(len(mesh.vertices), dtype=wp.vec3, device=device)
    goals = wp.zeros(model.particle_count, dtype=wp.vec3, device=device)
    model.step(a, b, 0.01)  # compile outside the check
    model.embedded_points(a, out=out)
    model.goal_positions(a, out=goals)
    with counting_warp_arrays(monkeypatch) as created:
        for _ in range(3):
            model.step(a, b, 0.01)
            model.step(b, a, 0.01)
            model.simulate(a, 0.01, 2)
            model.embedded_points(a, out=out)
            model.goal_positions(a, out=goals)
    assert not created, f"{len(created)} Warp arrays were created by per-frame calls"
    assert np.isfinite(a.positions.numpy()).all()


def test_from_mesh_refuses_huge_lattices():
    import trimesh

    with pytest.raises(
        ValueError, match=r"resolution 100000 gives a lattice of 100000 x 100000 x 100000 cells"
    ):
        wd.ShapeMatching.from_mesh(trimesh.creation.box(), resolution=100_000, device="cpu")


def test_dragging_every_frame_allocates_nothing_and_moves_the_particles(device, monkeypatch):
    """set_kinematic / release per frame reuse their staging buffers (no Warp array created),
    and the dragged particles land exactly on their targets."""
    rng = np.random.default_rng(7)
    rest = rng.uniform(-0.5, 0.5, size=(64, 3))
    model = wd.ShapeMatching(rest, gravity=(0.0, 0.0, 0.0), device=device)
    state = model.state()
    drag = np.array([3, 10, 42])
    model.set_kinematic(drag, rest[drag])  # sizes the staging buffers
    model.step(state, state, 0.01)
    with counting_warp_arrays(monkeypatch) as created:
        for frame in range(3):
            target = rest[drag] + [0.0, 0.05 * (frame + 1), 0.0]
            model.set_kinematic(drag, target)
            model.step(state, state, 0.01)
            model.release(drag[:1])
            model.set_kinematic(drag[:1], target[:1])
    assert not created, f"{len(created)} Warp arrays were created while dragging"
    np.testing.assert_allclose(state.positions.numpy()[drag], target, atol=1e-6)
    flags = model.kinematic.numpy()
    assert flags[drag].tolist() == [1, 1, 1] and flags.sum() == 3
    model.release()
    assert model.kinematic.numpy().sum() == 0


def test_mode_is_fixed_at_construction():
    """The mode selects the precomputed moments and kernels: changing it afterwards is refused, not
    silently ignored, and the model keeps stepping in its own mode."""
    pts = np.random.default_rng(3).random((20, 3))
    model = wd.ShapeMatching(pts, mode="linear", device="cpu")
    with pytest.raises(AttributeError, match="mode is fixed at construction.*mode='quadratic'"):
        model.mode = "quadratic"
    assert model.mode == "linear"
    state = model.state()
    model.step(state, state, 1.0 / 240.0)
    assert np.isfinite(state.positions.numpy()).all()
