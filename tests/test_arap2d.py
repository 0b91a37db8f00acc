"""ARAP2D (Igarashi, Moscovich & Hughes 2005) against a dense float64 oracle, the paper's claims
(similarities exact in step 1, rigid motions exact in both steps, bends kept near-isometric by the
scale adjustment), the polygon triangulation helper, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from reference.methods2005 import arap2d as ref_arap2d
from reference.methods2005 import arap2d_step1, arap2d_step2

from warpdeform.surface.arap2d import ARAP2D, arap2d_deform, triangulate_polygon


def grid(nx: int = 16, ny: int = 4, length: float = 4.0, width: float = 1.0):
    """A ``length x width`` bar, ``nx x ny`` cells, each split into two counter-clockwise triangles
    along alternating diagonals."""
    xs, ys = np.linspace(0.0, length, nx + 1), np.linspace(0.0, width, ny + 1)
    V = np.array([[x, y] for y in ys for x in xs])
    F = []
    for j in range(ny):
        for i in range(nx):
            a, b = j * (nx + 1) + i, j * (nx + 1) + i + 1
            c, d = a + nx + 1, b + nx + 1
            F += [[a, b, d], [a, d, c]] if (i + j) % 2 == 0 else [[a, b, c], [b, d, c]]
    return V, np.array(F)


def ends(V: np.ndarray, length: float = 4.0) -> np.ndarray:
    return np.flatnonzero((V[:, 0] < 1e-9) | (V[:, 0] > length - 1e-9))


def rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def arc(p: np.ndarray, angle: float, length: float = 4.0, width: float = 1.0) -> np.ndarray:
    """The isometric bend of the bar's centre line into an arc of ``angle`` (the bar's fibres at
    distance ``y - w/2`` from it keep their distance): the ideal a bend is measured against."""
    R = length / angle
    r = R - (p[:, 1] - 0.5 * width)
    return np.column_stack([r * np.sin(p[:, 0] / R), R - r * np.cos(p[:, 0] / R) + 0.5 * width])


def edge_error(V, F, X) -> float:
    """RMS relative edge-length change."""
    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    rest = np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
    new = np.linalg.norm(X[e[:, 0]] - X[e[:, 1]], axis=1)
    return float(np.sqrt(np.mean(((new - rest) / rest) ** 2)))


def report(a, b) -> str:
    d = np.abs(np.asarray(a) - np.asarray(b))
    i = np.unravel_index(int(np.argmax(d)), d.shape)
    return f"largest difference {d[i]:.3g} at {i}"


# ------------------------------------------------------------------------------- oracle
def test_matches_dense_oracle(device):
    V, F = grid(8, 3)
    h = ends(V)
    rng = np.random.default_rng(3)
    q = V[h] + 0.3 * rng.standard_normal((len(h), 2))
    q[len(h) // 2 :] = (V[h[len(h) // 2 :]] - [4.0, 0.0]) @ rotation(1.1).T + [3.0, 2.0]
    deformer = ARAP2D(V, F, h, device=device)
    x1 = deformer.solve(q, scale_adjust=False)
    r1 = arap2d_step1(V, F, h, q)
    assert np.allclose(x1, r1, atol=1e-9), report(x1, r1)
    x2 = deformer.solve(q)
    assert np.allclose(deformer.intermediate, r1, atol=1e-9)
    r2, Rs = arap2d_step2(V, F, h, q, r1)
    assert np.allclose(x2, r2, atol=1e-9), report(x2, r2)
    cs = deformer.rotations
    assert np.allclose(cs, np.stack([Rs[:, 0, 0], Rs[:, 1, 0]], axis=1), atol=1e-9), report(cs, Rs[:, :, 0])
    assert np.array_equal(x2[h], q)  # hard constraints, exactly


def test_one_off_function_and_out():
    V, F = grid(6, 2)
    h = ends(V)
    q = V[h] + [0.0, 0.5] * (V[h, :1] > 1)
    ref = ref_arap2d(V, F, h, q)
    assert np.allclose(arap2d_deform(V, F, h, q, device="cpu"), ref, atol=1e-9)
    out = np.zeros_like(V)
    deformer = ARAP2D(V, F, h, device="cpu")
    assert deformer.solve(q, out=out) is out and np.allclose(out, ref, atol=1e-9)
    out1 = np.zeros_like(V)
    assert deformer.solve(q, scale_adjust=False, out=out1) is out1
    assert np.allclose(out1, ref_arap2d(V, F, h, q, scale_adjust=False), atol=1e-9)


# ------------------------------------------------------------------------------- invariants
@pytest.mark.parametrize("scale_adjust", [False, True])
def test_rest_handles_give_rest_shape(scale_adjust):
    V, F = grid()
    h = ends(V)
    x = ARAP2D(V, F, h, device="cpu").solve(V[h], scale_adjust=scale_adjust)
    assert np.allclose(x, V, atol=1e-10), report(x, V)


@pytest.mark.parametrize("scale_adjust", [False, True])
def test_rigid_motion_of_all_handles_is_reproduced(scale_adjust):
    # E1 and E2 are zero for v' = R v + t (E1 is similarity invariant, E2 uses the fitted R):
    # the rigid motion is the minimizer, whatever the handles
    V, F = grid()
    rng = np.random.default_rng(0)
    h = rng.choice(len(V), 5, replace=False)
    R, t = rotation(2.3), np.array([-1.5, 4.0])
    x = ARAP2D(V, F, h, device="cpu").solve(V[h] @ R.T + t, scale_adjust=scale_adjust)
    assert np.allclose(x, V @ R.T + t, atol=1e-9), report(x, V @ R.T + t)


def test_uniform_scaling_is_exact_in_step_one_only():
    # v' = s R v + t zeroes E1 (each corner keeps its coordinates in its edge's frame)
    V, F = grid()
    h = ends(V)
    s, R, t = 1.7, rotation(0.4), np.array([0.5, -2.0])
    target = s * V @ R.T + t
    deformer = ARAP2D(V, F, h, device="cpu")
    x1 = deformer.solve(target[h], scale_adjust=False)
    assert np.allclose(x1, target, atol=1e-9), report(x1, target)
    # E1 = x^T G x vanishes up to the rounding of the quadratic form (about eps |G| |x|^2);
    # a deformation that is not a similarity (x2 below) has an E1 many orders above it
    floor = 1e-14 * float(np.sum(x1**2)) * abs(deformer._G).sum(axis=1).max()
    assert deformer.energies(x1)[0] < floor
    # step 2 restores the rest size between the handles: the interior is not a scaled copy
    x2 = deformer.solve(target[h])
    assert np.abs(x2 - target).max() > 0.05
    assert deformer.energies(x2)[0] > 1e6 * floor


def test_bend_keeps_edge_lengths_with_scale_adjustment():
    # Igarashi et al. Sec. 4: the scale-free step lets bent triangles grow or shrink; fitting the
    # rest triangles and solving E2 restores their size. A bend is not an isometry (the inner
    # fibres shorten, the outer ones lengthen), so both are compared with the isometric bend of
    # the centre line: step 2 lands on it, step 1 is far off it.
    V, F = grid(40, 8)
    h = ends(V)
    deformer = ARAP2D(V, F, h, device="cpu")
    for angle in (np.pi / 2, np.pi):
        q = arc(V[h], angle)
        e1 = edge_error(V, F, deformer.solve(q, scale_adjust=False))
        x2 = deformer.solve(q)
        e2 = edge_error(V, F, x2)
        ideal = edge_error(V, F, arc(V, angle))
        assert e2 < 0.7 * e1, (angle, e1, e2)
        assert e2 - ideal < 0.1 * (e1 - ideal), (angle, e1, e2, ideal)
        p = x2[F]
        d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        assert np.all(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0)  # no triangle flipped


def test_clockwise_mesh_is_accepted():
    V, F = grid(6, 2)
    h = ends(V)
    q = V[h] + [0.0, 0.4] * (V[h, :1] > 1)
    a = ARAP2D(V, F[:, ::-1], h, device="cpu").solve(q)
    assert np.allclose(a, ARAP2D(V, F, h, device="cpu").solve(q), atol=1e-9)


# ------------------------------------------------------------------------------- triangulation
def test_triangulate_polygon_fills_a_concave_outline():
    # an L shape (area 3), clockwise, the last point repeating the first
    outline = np.array([[0, 0], [0, 2], [1, 2], [1, 1], [2, 1], [2, 0], [0, 0]], float)
    V, F = triangulate_polygon(outline, spacing=0.2)
    p = V[F]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area2 = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    assert np.all(area2 > 0)
    assert abs(0.5 * area2.sum() - 3.0) < 1e-9
    # the resampled outline first, in its order: its corners at 0, 10, 15, 20, 25, 30 (spacing 0.2)
    corners = [int(np.argmin(np.linalg.norm(V - c, axis=1))) for c in outline[:6]]
    assert corners == [0, 10, 15, 20, 25, 30] and np.allclose(V[corners], outline[:6])
    c = p.mean(axis=1)
    assert not np.any((c[:, 0] > 1) & (c[:, 1] > 1))  # nothing in the notch
    deformer = ARAP2D(V, F, [0, 20], device="cpu")
    assert np.allclose(deformer.solve(V[[0, 20]]), V, atol=1e-10)


def test_triangulate_polygon_with_given_interior_points():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    V, F = triangulate_polygon(square, [[0.5, 0.5]], spacing=1.0)
    assert len(V) == 5 and len(F) == 4


# ------------------------------------------------------------------------------- bad input
def test_bad_vertices_and_triangles():
    V, F = grid(4, 2)
    h = ends(V, 4.0)
    with pytest.raises(ValueError, match=r"vertices must have shape \(n, 2\).*3D points"):
        ARAP2D(np.column_stack([V, np.zeros(len(V))]), F, h)
    with pytest.raises(ValueError, match=r"vertices must have shape \(n, 2\)"):
        ARAP2D(V[:, :1], F, h)
    flipped = F.copy()
    flipped[3] = flipped[3, ::-1]
    with pytest.raises(ValueError, match=r"triangles has 1 flipped triangles \(clockwise.*\[3\]"):
        ARAP2D(V, flipped, h)
    folded = V.copy()
    folded[6] = [2.5, 0.5]  # push an interior vertex across its neighbours' edges
    with pytest.raises(ValueError, match="flipped triangles"):
        ARAP2D(folded, F, h)
    degenerate = np.vstack([F, [[0, 1, 2]]])  # three collinear boundary vertices
    with pytest.raises(ValueError, match="triangles has 1 degenerate faces"):
        ARAP2D(V, degenerate, h)
    with pytest.raises(ValueError, match="triangles contains 99, but the mesh has 15 vertices"):
        ARAP2D(V, np.vstack([F, [[0, 1, 99]]]), h)
    with pytest.raises(ValueError, match=r"vertices \[15\] .* belong to no triangle"):
        ARAP2D(np.vstack([V, [[9.0, 9.0]]]), F, h)
    with pytest.raises(ValueError, match=r"triangles must have shape \(n, 3\)"):
        ARAP2D(V, F[:, :2], h)


def test_bad_handles():
    V, F = grid(4, 2)
    with pytest.raises(ValueError, match="handles is empty"):
        ARAP2D(V, F, [])
    with pytest.raises(ValueError, match="handles contains 15, but the mesh has 15 vertices"):
        ARAP2D(V, F, [0, 15])
    with pytest.raises(ValueError, match="handles contains -1"):
        ARAP2D(V, F, [0, -1])
    with pytest.raises(ValueError, match="handles repeats vertex 4"):
        ARAP2D(V, F, [4, 0, 4])
    with pytest.raises(ValueError, match=r"has 1 handle\(s\), but ARAP2D needs at least two"):
        ARAP2D(V, F, [3])
    with pytest.raises(TypeError, match="handles must be an integer array"):
        ARAP2D(V, F, [0.0, 1.0])
    # two components, the second with one handle
    V2 = np.vstack([V, V + [10.0, 0.0]])
    F2 = np.vstack([F, F + len(V)])
    with pytest.raises(ValueError, match=r"2 connected components.*vertex 15 \(15 vertices\) has 1 handle"):
        ARAP2D(V2, F2, [0, 4, 15])


def test_bad_solve_arguments():
    V, F = grid(4, 2)
    h = ends(V, 4.0)
    deformer = ARAP2D(V, F, h, device="cpu")
    with pytest.raises(ValueError, match=r"handle_positions must have shape \(6, 2\).*3D points"):
        deformer.solve(np.zeros((6, 3)))
    with pytest.raises(ValueError, match=r"handle_positions must have shape \(6, 2\), got \(5, 2\)"):
        deformer.solve(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="handle_positions contains a non-finite value"):
        deformer.solve(np.full((6, 2), np.nan))
    with pytest.raises(TypeError, match="scale_adjust must be a boolean"):
        deformer.solve(V[h], scale_adjust=1)
    with pytest.raises(ValueError, match=r"out must have shape \(15, 2\)"):
        deformer.solve(V[h], out=np.zeros((3, 2)))


def test_bad_outline():
    with pytest.raises(ValueError, match="outline needs at least 3 distinct points"):
        triangulate_polygon([[0, 0], [1, 0], [0, 0]])
    with pytest.raises(ValueError, match="outline intersects itself"):
        triangulate_polygon([[0, 0], [1, 1], [1, 0], [0, 1]])
    with pytest.raises(ValueError, match="outline encloses no area"):
        triangulate_polygon([[0, 0], [1, 0], [2, 0]])
    with pytest.raises(ValueError, match="spacing must be positive"):
        triangulate_polygon([[0, 0], [1, 0], [0, 1]], spacing=0.0)
    with pytest.raises(ValueError, match="interior_points has 1 points outside the outline"):
        triangulate_polygon([[0, 0], [1, 0], [0, 1]], [[2.0, 2.0]])
    with pytest.raises(ValueError, match=r"outline must have shape \(n, 2\).*3D points"):
        triangulate_polygon(np.zeros((4, 3)))


def test_drags_reuse_the_factorizations(monkeypatch):
    import scipy.sparse.linalg

    V, F = grid()
    h = ends(V)
    deformer = ARAP2D(V, F, h, device="cpu")

    def refactorize(*args, **kwargs):
        raise AssertionError("a drag factorized a matrix")

    monkeypatch.setattr(scipy.sparse.linalg, "splu", refactorize)
    for angle in (0.3, 0.6):
        deformer.solve(arc(V[h], angle))
