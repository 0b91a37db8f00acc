"""The SIGGRAPH 2005 methods: precompute and per-drag times at about 1k, 10k and 100k vertices (ARAP2D:
triangles), against plain numpy/scipy implementations of the same per-drag solve.

    python benchmarks/bench_2005.py [--device cpu|cuda] [--quick] [--repeats N]

Shapes (procedural): ARAP2D a 4 x 1 rectangle triangulated by ``triangulate_polygon``, both short
sides the handles, dragged into a bend; the 3D methods a UV sphere of radius 1, the caps below
z = -0.8 (fixed) and above z = 0.8 (moved: turned by 60 degrees about x and lifted).

Timed (medians after a warm-up, which includes Warp's compile):

* precompute: the constructor (validation, operators, factorization, uploads);
* per drag: ``ARAP2D.solve`` (step 1 solve, per-triangle fit kernel, step 2 solve),
  ``RotationInvariantCoordinates.solve`` (the anchor set's factorizations cached: frame solve,
  polar kernel, right-hand side kernel, position solve), ``VolumetricGraphLaplacian.solve``
  (group fit, transform kernel, right-hand side, solve), ``SilhouetteSketch.solve`` (arc-length
  match, two alternating Laplacian-editing solves of the ROI, a quarter of the sphere);
* baselines, plain numpy/scipy versions of the same per-drag computation on the same matrices:
  ``splu`` (scipy's default COLAMD order) of the reduced systems, the per-element work vectorized
  in numpy (2D rotation fit by ``arctan2``, polar factors by batched ``np.linalg.svd``, transform
  blend by ``scipy.spatial.transform.Rotation``), right-hand sides by sparse products and
  ``np.add.at``. Their precompute is the factorization alone (the matrices are shared), so the
  precompute ratio is an upper bound on what the constructor's own work costs. The silhouette
  sketch has no baseline (it is Laplacian editing, timed in ``bench_techniques.py``).

The ratio printed last is baseline time / ours for each per-drag solve (higher: ours faster); the
target is ARAP2D at 10k triangles under 10 ms a drag on the CPU.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _common import median_time, row  # noqa: E402

SIZES = (1_000, 10_000, 100_000)


def rotation(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def method_rows(
    device: str,
    label: str,
    case: str,
    size: int,
    *,
    pre: float,
    pre_repeats: int,
    ours: float,
    repeats: int,
    action: str = "drag",
    theirs: float | None = None,
    err: float | None = None,
    bpre: float | None = None,
    **extra,
) -> tuple[list[dict], dict]:
    """One method's rows (precompute, ours per ``action``, the numpy baseline's when measured) and
    its entry of the printed summary."""
    common = dict(device=device, size=size, **extra)
    rows = [
        row("methods2005", f"{label} precompute", "warp", "call", seconds=pre, repeats=pre_repeats, **common),
        row("methods2005", f"{label} {action}", "warp", "frame", seconds=ours, repeats=repeats, **common),
    ]
    if theirs is not None:
        rows.append(
            row(
                "methods2005",
                f"{label} {action}",
                "numpy",
                "call",
                seconds=theirs,
                repeats=repeats,
                speedup=theirs / ours,
                err=err,
                precompute=bpre,
                **common,
            )
        )
    summary = {"case": case, "pre": pre, "ours": ours, "base_pre": bpre, "base": theirs, "err": err}
    return rows, summary


def timed(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


# ============================================================================ ARAP2D
def rectangle(triangles: int):
    from warpdeform.surface.arap2d import triangulate_polygon

    # a 4 x 1 rectangle: about 2 * 4 / (sqrt(3)/2 h^2) triangles for spacing h
    h = np.sqrt(8.0 / (np.sqrt(3.0) / 2.0 * triangles))
    return triangulate_polygon(np.array([[0, 0], [4, 0], [4, 1], [0, 1]], float), spacing=h)


class NumpyARAP2D:
    """Igarashi et al.'s two steps with scipy's ``splu`` and numpy (the baseline)."""

    def __init__(self, V, F, handles):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        from warpdeform.surface.arap2d import edge_operator, scale_free_operator

        n = len(V)
        self.V, self.F, self.h = V, F, handles
        A = scale_free_operator(V, F)
        G = (A.T @ A).tocsr()
        fixed1 = np.stack([2 * handles, 2 * handles + 1], axis=1).ravel()
        free1 = np.setdiff1d(np.arange(2 * n), fixed1)
        self.free1, self.fixed1 = free1, fixed1
        self.G_uf = G[free1][:, fixed1].tocsr()
        self.lu1 = splu(G[free1][:, free1].tocsc())
        D = edge_operator(n, F)
        H = (D.T @ D).tocsr()
        free2 = np.setdiff1d(np.arange(n), handles)
        self.free2, self.Dt = free2, D.T.tocsr()
        self.H_uf = H[free2][:, handles].tocsr()
        self.lu2 = splu(H[free2][:, free2].tocsc())
        r = V[F] - V[F].mean(axis=1, keepdims=True)
        self.rest_centered = r
        self.rest_edges = np.roll(r, -1, axis=1) - r
        del sp

    def solve(self, q):
        n = len(self.V)
        x = np.empty(2 * n)
        x[self.fixed1] = q.ravel()
        x[self.free1] = self.lu1.solve(-(self.G_uf @ q.ravel()))
        x1 = x.reshape(n, 2)
        p = x1[self.F] - x1[self.F].mean(axis=1, keepdims=True)
        r = self.rest_centered
        th = np.arctan2(
            np.sum(r[..., 0] * p[..., 1] - r[..., 1] * p[..., 0], axis=1), np.einsum("tcd,tcd->t", r, p)
        )
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        e = self.rest_edges
        f = np.stack([c * e[..., 0] - s * e[..., 1], s * e[..., 0] + c * e[..., 1]], axis=-1).reshape(-1, 2)
        rhs = self.Dt @ f
        out = np.empty((n, 2))
        out[self.h] = q
        out[self.free2] = self.lu2.solve(rhs[self.free2] - self.H_uf @ q)
        return out


def bench_arap2d(device: str, triangles: int, repeats: int) -> tuple[list[dict], dict]:
    from warpdeform.surface.arap2d import ARAP2D

    V, F = rectangle(triangles)
    h = np.flatnonzero((V[:, 0] < 1e-9) | (V[:, 0] > 4 - 1e-9))
    q = V[h].copy()
    right = q[:, 0] > 2
    c, s = np.cos(1.2), np.sin(1.2)
    q[right] = (q[right] - [4.0, 0.0]) @ np.array([[c, -s], [s, c]]).T + [3.2, 1.8]
    ARAP2D(V, F, h, device=device).solve(q)  # warm-up: Warp's compile
    pre = statistics.median(timed(lambda: ARAP2D(V, F, h, device=device))[0] for _ in range(3))
    arap = ARAP2D(V, F, h, device=device)
    ours = median_time(lambda: arap.solve(q), repeats)
    bpre, base = timed(lambda: NumpyARAP2D(V, F, h))
    theirs = median_time(lambda: base.solve(q), repeats)
    err = float(np.abs(arap.solve(q) - base.solve(q)).max())
    m = len(F)
    return method_rows(
        device,
        f"ARAP2D {m} triangles",
        f"ARAP2D {m} tri",
        m,
        pre=pre,
        pre_repeats=3,
        ours=ours,
        repeats=repeats,
        theirs=theirs,
        err=err,
        bpre=bpre,
        unit="triangles/s",
    )


# ============================================================================ 3D shapes
def sphere(vertices: int):
    import trimesh

    from warpdeform.geometry.mesh import Mesh

    c = max(8, int(round(np.sqrt(vertices / 2.0))))  # a c x c UV sphere has about 2 c^2 vertices
    tm = trimesh.creation.uv_sphere(radius=1.0, count=[c, c])
    return Mesh(tm.vertices, tm.faces)


def caps_edit(mesh):
    z = mesh.vertices[:, 2]
    fixed, handle = np.flatnonzero(z < -0.8), np.flatnonzero(z > 0.8)
    con = np.concatenate([fixed, handle])
    q = mesh.vertices[con].copy()
    top = np.arange(len(fixed), len(con))
    q[top] = (q[top] - [0.0, 0.0, 0.9]) @ rotation([1.0, 0.0, 0.0], np.radians(60)).T + [0.0, -0.6, 1.0]
    return con, q


def polar(X: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(X)
    R = U @ Vt
    bad = np.linalg.det(R) < 0
    U[bad, :, -1] *= -1
    R[bad] = U[bad] @ Vt[bad]
    return R


class NumpyRIC:
    """Lipman et al.'s two solves with ``splu`` and numpy, on the library's matrices."""

    def __init__(self, ric, anchors):
        from scipy.sparse.linalg import splu

        n = ric.vertex_count
        fixed3 = (3 * anchors[:, None] + np.arange(3)).ravel()
        free3 = np.setdiff1d(np.arange(3 * n), fixed3)
        Q = ric._frame_Q
        self.lu_f = splu(Q[free3][:, free3].tocsc())
        self.Qf_uf, self.free3, self.fixed3 = Q[free3][:, fixed3].tocsr(), free3, fixed3
        P = ric._position_Q
        free = np.setdiff1d(np.arange(n), anchors)
        self.lu_p = splu(P[free][:, free].tocsc())
        self.P_uf, self.free, self.anchors = P[free][:, anchors].tocsr(), free, anchors
        self.ric = ric
        self.owner = np.repeat(np.arange(n), np.diff(ric.offsets))

    def solve(self, q, frames):
        ric, n = self.ric, self.ric.vertex_count
        values = np.transpose(frames, (0, 2, 1)).reshape(-1, 3)
        X = np.empty((3 * n, 3))
        X[self.fixed3] = values
        X[self.free3] = self.lu_f.solve(-(self.Qf_uf @ values))
        F = polar(np.transpose(X.reshape(n, 3, 3), (0, 2, 1)))
        t = np.einsum("kdc,kc->kd", F[self.owner], ric.coordinates)  # F_i c_ij per directed edge
        lin = np.zeros((n, 3))
        np.add.at(lin, self.owner, t)
        np.add.at(lin, ric.neighbors, -t)
        x = np.empty((n, 3))
        x[self.anchors] = q
        x[self.free] = self.lu_p.solve(-lin[self.free] - self.P_uf @ q)
        return x


class NumpyVGL:
    """Zhou et al.'s solve with ``splu`` and numpy on the library's matrices (the baseline)."""

    def __init__(self, vgl):
        from scipy.sparse.linalg import splu

        self.vgl = vgl
        self.lu = splu(vgl._Q.tocsc())
        self.rows = np.concatenate([np.arange(vgl.vertex_count), np.arange(len(vgl.graph_points))])

    def solve(self, q):
        from scipy.spatial.transform import Rotation

        vgl = self.vgl
        R = vgl.group_rotations(q)
        R0 = R[vgl._reference_group]
        omega = Rotation.from_matrix(R0.T @ R).as_rotvec()
        w = vgl.blend_weights[self.rows] @ omega
        T = R0 @ Rotation.from_rotvec(w).as_matrix()
        targets = np.einsum("nij,nj->ni", T, vgl._details)
        rhs = vgl._B @ targets + vgl._BS @ q
        return self.lu.solve(rhs)[: vgl.vertex_count]


def bench_3d(device: str, vertices: int, repeats: int) -> tuple[list[dict], list[dict]]:
    from warpdeform.surface.rotation_invariant import RotationInvariantCoordinates
    from warpdeform.surface.sketch import Camera, SilhouetteSketch
    from warpdeform.surface.volumetric_graph import VolumetricGraphLaplacian

    mesh = sphere(vertices)
    n = mesh.vertex_count
    con, q = caps_edit(mesh)
    rows, summary = [], []

    # rotation-invariant coordinates
    pre, ric = timed(lambda: RotationInvariantCoordinates(mesh, device=device))
    first, _ = timed(lambda: ric.solve(con, q))  # factorizes this anchor set
    ours = median_time(lambda: ric.solve(con, q), repeats)
    bpre, base = timed(lambda: NumpyRIC(ric, con))
    frames = ric.anchor_rotations(con, q) @ ric.frames[con]
    theirs = median_time(lambda: base.solve(q, frames), repeats)
    err = float(np.abs(ric.solve(con, q) - base.solve(q, frames)).max())
    r, entry = method_rows(
        device,
        f"RIC {n}",
        f"RIC {n} v",
        n,
        pre=pre + first,
        pre_repeats=1,
        ours=ours,
        repeats=repeats,
        action="solve",
        theirs=theirs,
        err=err,
        bpre=bpre,
    )
    rows += r
    summary.append(entry)

    # volumetric graph Laplacian
    pre, vgl = timed(lambda: VolumetricGraphLaplacian(mesh, con, device=device))
    ours = median_time(lambda: vgl.solve(q), repeats)
    bpre, base = timed(lambda: NumpyVGL(vgl))
    theirs = median_time(lambda: base.solve(q), repeats)
    err = float(np.abs(vgl.solve(q) - base.solve(q)).max())
    N = len(vgl.graph_points)
    r, entry = method_rows(
        device,
        f"VGL {n}",
        f"VGL {n} v ({N} pts)",
        n,
        pre=pre,
        pre_repeats=1,
        ours=ours,
        repeats=repeats,
        action="solve",
        theirs=theirs,
        err=err,
        bpre=bpre,
        graph_points=N,
    )
    rows += r
    summary.append(entry)

    # silhouette sketch: a quarter of the sphere seen from the side
    view = np.eye(4)
    view[2, 3] = -5.0  # the camera at z = 5 looking down -z
    f = 1.0 / np.tan(np.radians(20.0))
    P = np.array([[f * 0.75, 0, 0, 0], [0, f, 0, 0], [0, 0, -1.002, -0.2002], [0, 0, -1.0, 0]])
    camera = Camera(view, P, (800, 600))
    roi = np.flatnonzero(mesh.vertices[:, 0] > 0.3)
    pre, sketch = timed(lambda: SilhouetteSketch(mesh, roi, camera, device=device))
    stroke = sketch.silhouette_pixels + [8.0, 0.0]
    ours = median_time(lambda: sketch.solve(stroke), repeats)
    r, entry = method_rows(
        device,
        f"sketch {n}",
        f"sketch {n} v (ROI {len(roi)})",
        len(roi),
        pre=pre,
        pre_repeats=1,
        ours=ours,
        repeats=repeats,
        action="stroke",
    )
    rows += r
    summary.append(entry)
    return rows, summary


def run(device: str = "cpu", quick: bool = False, *, repeats: int = 7) -> dict:
    """All measurements as ``_common.row`` dicts (``{"rows": [...], "notes": [...]}``)."""
    from warpdeform.core.device import device_name

    print(f"device: {device_name(device)}")
    sizes = SIZES[:2] if quick else SIZES
    rows, summary = [], []
    for size in sizes:
        r, s = bench_arap2d(device, size, repeats)
        rows += r
        summary.append(s)
        print(f"  ARAP2D {size}: done", flush=True)
    for size in sizes:
        r, s = bench_3d(device, size, repeats if size < 50_000 else max(3, repeats // 2))
        rows += r
        summary += s
        print(f"  3D methods {size}: done", flush=True)
    print(
        f"\n{'case':34s} {'precompute s':>12s} {'drag ms':>9s} {'base pre s':>11s} {'base ms':>9s} {'max diff':>9s}"
    )
    for s in summary:
        bp = f"{s['base_pre']:11.3f}" if s["base_pre"] is not None else f"{'-':>11s}"
        bt = f"{1e3 * s['base']:9.2f}" if s["base"] is not None else f"{'-':>9s}"
        er = f"{s['err']:9.1e}" if s["err"] is not None else f"{'-':>9s}"
        print(f"{s['case']:34s} {s['pre']:12.3f} {1e3 * s['ours']:9.2f} {bp} {bt} {er}")
    notes = []
    ten = [
        s for s in summary if s["case"].startswith("ARAP2D") and 5_000 < int(s["case"].split()[1]) < 20_000
    ]
    if ten:
        ms = 1e3 * ten[0]["ours"]
        notes.append(
            f"ARAP2D at {ten[0]['case'].split()[1]} triangles: {ms:.2f} ms a drag (target < 10 ms): {'met' if ms < 10 else 'MISSED'}"
        )
    ratios = ", ".join(f"{s['case']}: {s['base'] / s['ours']:.2f}x" for s in summary if s["base"] is not None)
    notes.append(f"per-drag ratio numpy/scipy baseline / ours: {ratios}")
    return {"rows": rows, "notes": notes}


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--quick", action="store_true", help="1k and 10k only")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    result = run(args.device, args.quick, repeats=args.repeats)
    print()
    for note in result["notes"]:
        print(note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
