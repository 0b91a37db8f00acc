# The four SIGGRAPH 2005 deformation methods of the lecture digest, one animated USD point cache
# each, side by side in one assembly:
#
#   python examples/example_2005_methods.py --device cpu --num-frames 24 --output-path out/methods2005.usdc
#
# 1. ARAP2D (Igarashi et al.): a 2D character outline, written below, triangulated
#    (triangulate_polygon) and posed by dragging handles at its head, hands and feet; a PNG beside
#    the USD file (<name>_arap2d.png) shows the rest shape, the scale-free step and the final pose.
# 2. Rotation-invariant coordinates (Lipman et al.): the deformation survey's bar twisted by 135
#    degrees (a procedural bar without the shared assets), frames from the anchors' motion.
# 3. Volumetric graph Laplacian (Zhou et al.): a closed bar bent by 135 degrees along an arc; its
#    volume is compared with Laplacian editing's.
# 4. Silhouette sketching (Nealen et al.): Spot's back (a sphere without the assets), seen from the
#    side, pushed up by a stroke that grows over the frames.
#
# Each method's frames go to <name>_<method>.usdc; --output-path is the assembly referencing them.
# The self-check at the end: no NaN; handles and anchors met; no ARAP2D triangle flipped and edge
# lengths closer to rest with scale adjustment than without; rotation-invariant forms kept better
# than by Laplacian editing; the volume better than Laplacian editing; the sketched silhouette on
# its stroke and nothing outside the ROI moved.
"""SIGGRAPH 2005 methods: ARAP2D, rotation-invariant coordinates, VGL and silhouette sketching."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from _common import assets_dir, example_parser

import warpdeform as wd
from warpdeform.geometry.measures import signed_volume
from warpdeform.surface.arap2d import ARAP2D, triangulate_polygon
from warpdeform.surface.laplacian_editing import LaplacianEditing
from warpdeform.surface.rotation_invariant import RotationInvariantCoordinates
from warpdeform.surface.sketch import Camera, SilhouetteSketch, edge_silhouette
from warpdeform.surface.survey import SurveyEdit, load_survey
from warpdeform.surface.volumetric_graph import VolumetricGraphLaplacian
from warpdeform.usd import PointCacheWriter, write_assembly

FPS = 24.0


def rotation(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def ease(f: int, frames: int) -> float:
    """0 at the first frame, 1 at the last, smooth in between."""
    t = f / max(frames - 1, 1)
    return 0.5 - 0.5 * np.cos(np.pi * t)


def closed_bar(k: int, rings: int, length: float, half: float) -> wd.Mesh:
    """A closed bar along z with a square section, fan-capped (the fallback shape)."""
    t = np.linspace(-half, half, k + 1)[:-1]
    side = [
        np.column_stack(c)
        for c in ((t, -half + 0 * t), (half + 0 * t, t), (-t, half + 0 * t), (-half + 0 * t, -t))
    ]
    profile = np.concatenate(side)
    m = len(profile)
    V = np.concatenate(
        [np.column_stack([profile, np.full(m, z)]) for z in np.linspace(0.0, length, rings)]
        + [[[0.0, 0.0, 0.0], [0.0, 0.0, length]]]
    )
    F = []
    for r in range(rings - 1):
        for s in range(m):
            a, b = r * m + s, r * m + (s + 1) % m
            F += [[a, b, b + m], [a, b + m, a + m]]
    for s in range(m):
        F += [
            [rings * m, (s + 1) % m, s],
            [rings * m + 1, (rings - 1) * m + s, (rings - 1) * m + (s + 1) % m],
        ]
    return wd.Mesh(V, np.array(F))


def procedural_edit(
    angle_axis, angle: float, *, k: int = 4, rings: int = 31, length: float = 6.0
) -> SurveyEdit:
    """A survey-like edit of a closed bar: one end fixed, the other (the handle) turned; a bend
    (about -x) carries the handle to the end of the arc of the centre line."""
    mesh = closed_bar(k, rings, length, 0.5)
    z = mesh.vertices[:, 2]
    depth = 1.1 * length / (rings - 1)
    labels = np.ones(mesh.vertex_count, dtype=np.int8)
    labels[z < depth] = 0
    labels[z > length - depth] = 2
    M = np.eye(4)
    M[:3, :3] = rotation(angle_axis, angle)
    if angle_axis[2] == 0:  # a bend: carry the end along the arc
        r = length / angle
        M[:3, 3] = np.array([0.0, r * (1 - np.cos(angle)), r * np.sin(angle)]) - M[:3, :3] @ [
            0.0,
            0.0,
            length,
        ]
    return SurveyEdit(mesh, labels, M, "procedural bar")


def survey(name: str, fallback: SurveyEdit) -> SurveyEdit:
    path = assets_dir() / "meshes" / "deformation-survey" / name
    return load_survey(path) if path.with_suffix(".off").is_file() else fallback


def relative_edge_error(rest: np.ndarray, edges: np.ndarray, x: np.ndarray) -> float:
    l0 = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    l1 = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    return float(np.sqrt(np.mean(((l1 - l0) / l0) ** 2)))


# ============================================================================ 1. ARAP2D
# A gingerbread figure: the right half from the crotch up to the neck (counter-clockwise), the head
# as an arc, the left half mirrored
RIGHT_HALF = [
    (0.0, 2.2),
    (0.9, 0.0),
    (2.3, 0.0),
    (1.6, 2.6),
    (1.6, 5.2),
    (4.3, 5.4),
    (4.7, 5.9),
    (4.3, 6.4),
    (1.2, 6.6),
]


def character_outline() -> np.ndarray:
    head = [(1.4 * np.cos(a), 8.4 + 1.4 * np.sin(a)) for a in np.radians(np.linspace(-64.0, 244.0, 24))]
    left = [(-x, y) for x, y in RIGHT_HALF[1:][::-1]]
    return np.array(RIGHT_HALF + head + left)


def part_arap2d(args, path: Path) -> tuple[list[str], dict]:
    V, F = triangulate_polygon(character_outline(), spacing=0.18)
    centers = {
        "head": (0.0, 9.5),
        "right hand": (4.45, 5.9),
        "left hand": (-4.45, 5.9),
        "right foot": (1.6, 0.2),
        "left foot": (-1.6, 0.2),
    }
    groups = {k: np.flatnonzero(np.linalg.norm(V - c, axis=1) < 0.45) for k, c in centers.items()}
    handles = np.concatenate(list(groups.values()))
    arap = ARAP2D(V, F, handles, device=args.device)
    print(
        f"ARAP2D: {len(V)} vertices, {len(F)} triangles, {len(handles)} handles; precompute {arap.precompute_seconds:.3f} s"
    )

    def pose(t: float) -> np.ndarray:
        q = V[handles].copy()
        start = 0
        for name, idx in groups.items():
            p = V[idx]
            if name == "right hand":  # wave: the arm swung up by 70 degrees about the shoulder
                c, s = np.cos(np.radians(70) * t), np.sin(np.radians(70) * t)
                p = (p - [1.4, 6.0]) @ np.array([[c, -s], [s, c]]).T + [1.4, 6.0]
            elif name == "head":
                p = p + t * np.array([-0.9, -0.3])
            elif name == "left foot":
                p = p + t * np.array([-1.4, 0.9])
            elif name == "left hand":
                p = p + t * np.array([0.8, -1.6])
            q[start : start + len(idx)] = p
            start += len(idx)
        return q

    failures, frames, seconds = [], [], []
    with PointCacheWriter(path, F, fps=FPS, double_sided=True) as writer:
        for f in range(args.num_frames):
            q = pose(ease(f, args.num_frames))
            t0 = time.perf_counter()
            x = arap.solve(q)
            seconds.append(time.perf_counter() - t0)
            writer.write(np.column_stack([x, np.zeros(len(x))]))
            frames.append(x)
    x = frames[-1]
    step1 = arap.solve(pose(1.0), scale_adjust=False)
    x = arap.solve(pose(1.0))
    edges = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    e1, e2 = relative_edge_error(V, edges, step1), relative_edge_error(V, edges, x)
    p = x[F]
    area = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    )
    print(
        f"  per drag {1e3 * np.median(seconds):.2f} ms; RMS relative edge-length change: scale-free {e1:.4f}, "
        f"scale-adjusted {e2:.4f}; {int(np.sum(area <= 0))} flipped triangles"
    )
    if not np.all(np.isfinite(x)):
        failures.append("ARAP2D: NaN")
    if np.abs(x[handles] - pose(1.0)).max() > 1e-9:
        failures.append("ARAP2D: handles off their targets")
    if np.any(area <= 0):
        failures.append(f"ARAP2D: {int(np.sum(area <= 0))} triangles flipped")
    if not e2 < e1:
        failures.append(
            f"ARAP2D: scale adjustment did not bring edge lengths closer to rest ({e2:.4f} vs {e1:.4f})"
        )
    png = path.with_suffix(".png")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("  matplotlib not installed: no PNG")
        return failures, {}
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.6))
    for ax, pts, title in zip(axes, (V, step1, x), ("rest", "step 1: scale-free", "step 2: scale-adjusted")):
        ax.triplot(pts[:, 0], pts[:, 1], F, lw=0.3, color="#4060a0")
        ax.plot(*pts[handles].T, "o", ms=2.5, color="#d03030")
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.axis("off")
    fig.suptitle(f"ARAP2D (Igarashi et al. 2005): edge-length RMS {e1:.3f} -> {e2:.3f}")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    print(f"  wrote {png}")
    return failures, {"arap2d_edges": (e1, e2)}


# ============================================================================ 2. rotation-invariant coordinates
def part_rotation_invariant(args, path: Path) -> list[str]:
    edit = survey("bar", procedural_edit((0.0, 0.0, 1.0), 0.75 * np.pi))
    mesh = edit.mesh
    ric = RotationInvariantCoordinates(mesh, device=args.device)
    anchors = edit.constrained
    print(
        f"rotation-invariant coordinates: {edit.name}, {mesh.vertex_count} vertices, {len(anchors)} anchors"
    )
    seconds = []
    with PointCacheWriter(path, mesh.faces, fps=FPS, double_sided=True) as writer:
        for f in range(args.num_frames):
            q = edit.positions(ease(f, args.num_frames))
            t0 = time.perf_counter()
            x = ric.solve(anchors, q)
            seconds.append(time.perf_counter() - t0)
            writer.write(x)
    q = edit.positions(1.0)
    x = ric.solve(anchors, q)
    lap = LaplacianEditing(mesh, anchors).solve(q)
    c0 = ric.coordinates
    scale = np.linalg.norm(c0, axis=1)

    def change(p):
        return float(np.sqrt(np.mean(np.sum((ric.coordinates_of(p) - c0) ** 2, axis=1) / scale**2)))

    ours, theirs = change(x), change(lap)
    print(
        f"  per solve {1e3 * np.median(seconds[1:] or seconds):.1f} ms (the first also factorizes); relative change "
        f"of the local coordinates: {ours:.4f} (Laplacian editing {theirs:.4f}); smallest frame scale "
        f"{ric.min_frame_scale:.3f}"
    )
    failures = []
    if not np.all(np.isfinite(x)):
        failures.append("rotation-invariant: NaN")
    if np.abs(x[anchors] - q).max() > 1e-9:
        failures.append("rotation-invariant: anchors off their targets")
    if not ours < theirs:
        failures.append(
            f"rotation-invariant: local detail changed more ({ours:.4f}) than Laplacian editing ({theirs:.4f})"
        )
    return failures


# ============================================================================ 3. volumetric graph Laplacian
def part_volumetric(args, path: Path) -> list[str]:
    # a clean bend (the centre line onto an arc, length kept): the survey's cylinder edit also
    # shortens the cylinder by 40%, so no method can keep its volume
    edit = procedural_edit((-1.0, 0.0, 0.0), 0.75 * np.pi, k=6, rings=41)
    mesh = edit.mesh
    con = edit.constrained
    vgl = VolumetricGraphLaplacian(mesh, con, device=args.device)
    print(
        f"volumetric graph Laplacian: {edit.name}, {mesh.vertex_count} vertices, graph of {len(vgl.graph_points)} points "
        f"({vgl.lattice_count} lattice); precompute {vgl.precompute_seconds:.2f} s"
    )
    seconds = []
    with PointCacheWriter(path, mesh.faces, fps=FPS) as writer:
        for f in range(args.num_frames):
            t0 = time.perf_counter()
            x = vgl.solve(edit.positions(ease(f, args.num_frames)))
            seconds.append(time.perf_counter() - t0)
            writer.write(x)
    q = edit.positions(1.0)
    x = vgl.solve(q)
    lap = LaplacianEditing(mesh, con).solve(q)
    v0 = signed_volume(mesh.vertices, mesh.faces)
    ours, theirs = signed_volume(x, mesh.faces) / v0, signed_volume(lap, mesh.faces) / v0
    print(
        f"  per solve {1e3 * np.median(seconds):.1f} ms; volume after the bend: VGL {ours:.4f}, Laplacian editing {theirs:.4f}"
    )
    failures = []
    if not np.all(np.isfinite(x)):
        failures.append("VGL: NaN")
    if not abs(ours - 1.0) < abs(theirs - 1.0):
        failures.append(f"VGL: volume kept worse ({ours:.4f}) than by Laplacian editing ({theirs:.4f})")
    if np.abs(x[con] - q).max() > 0.05 * mesh.diagonal:
        failures.append("VGL: constraints far from their targets")
    return failures


# ============================================================================ 4. silhouette sketching
def part_sketch(args, path: Path) -> list[str]:
    spot = assets_dir() / "meshes" / "keenan-crane" / "spot_triangulated.obj"
    if spot.is_file():
        mesh, name = wd.Mesh.load(spot), "spot"
        V = mesh.vertices
        roi = np.flatnonzero((V[:, 2] > 0.15) & (V[:, 2] < 0.85) & (V[:, 1] > 0.0))  # the cow's back
    else:
        import trimesh

        tm = trimesh.creation.uv_sphere(radius=1.0, count=[32, 32])
        mesh, name = wd.Mesh(tm.vertices, tm.faces), "sphere"
        roi = np.flatnonzero(mesh.vertices[:, 1] > 0.4)
    centre = mesh.vertices.mean(axis=0)
    camera = Camera.look_at(centre + [4.0 * mesh.diagonal / 2.5, 0.0, 0.0], centre, (800, 600), fov=35.0)
    sketch = SilhouetteSketch(mesh, roi, camera, device=args.device)
    print(
        f"silhouette sketching: {name}, ROI of {len(roi)} vertices, silhouette chain of {len(sketch.silhouette)} vertices"
    )
    base = sketch.silhouette_pixels
    u = np.linspace(0.0, 1.0, len(base))

    def stroke(t: float) -> np.ndarray:  # the middle of the silhouette raised by up to 30 pixels
        return base + np.column_stack([np.zeros_like(u), -30.0 * t * np.sin(np.pi * u) ** 2])

    seconds = []
    with PointCacheWriter(path, mesh.faces, fps=FPS) as writer:
        for f in range(args.num_frames):
            t0 = time.perf_counter()
            x = sketch.solve(stroke(ease(f, args.num_frames)))
            seconds.append(time.perf_counter() - t0)
            writer.write(x)
    s = stroke(1.0)
    x = sketch.solve(s)
    px, _ = camera.project(x[sketch.silhouette[sketch.constrained_chain]])
    a, b = s[:-1], s[1:]
    d = b - a
    tt = np.clip(np.einsum("pkd,kd->pk", px[:, None] - a[None], d) / np.sum(d * d, axis=1), 0.0, 1.0)
    off = np.sqrt(
        np.min(np.sum((px[:, None] - (a[None] + tt[..., None] * d[None])) ** 2, axis=-1), axis=1)
    ).max()
    outside = np.setdiff1d(np.arange(mesh.vertex_count), roi)
    sil = edge_silhouette(mesh, camera, x)
    print(
        f"  per stroke {1e3 * np.median(seconds):.1f} ms; silhouette vertices {off:.2g} px from the stroke; "
        f"{len(sil)} silhouette edges after the edit; largest move {np.abs(x - mesh.vertices).max():.4f}"
    )
    failures = []
    if not np.all(np.isfinite(x)):
        failures.append("sketch: NaN")
    if off > 1e-6:
        failures.append(f"sketch: silhouette vertices {off:.3g} px off the stroke")
    if not np.array_equal(x[outside], mesh.vertices[outside]):
        failures.append("sketch: vertices outside the ROI moved")
    return failures


def main(argv: list[str] | None = None) -> int:
    parser = example_parser(
        __doc__,
        "methods2005.usdc",
        24,
        frames_help="frames of each edit (24 fps)",
        output_help="USD assembly to write",
    )
    args = parser.parse_args(argv)
    out = Path(args.output_path).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    part = {
        m: out.with_name(f"{out.stem}_{m}{out.suffix}")
        for m in ("arap2d", "rotation_invariant", "volumetric", "sketch")
    }
    failures, _ = part_arap2d(args, part["arap2d"])
    failures += part_rotation_invariant(args, part["rotation_invariant"])
    failures += part_volumetric(args, part["volumetric"])
    failures += part_sketch(args, part["sketch"])
    spacing = [(-40.0, 0.0, 0.0), (-15.0, 0.0, 0.0), (15.0, 0.0, 0.0), (40.0, 0.0, 0.0)]
    write_assembly(
        out,
        [(name, str(file), spacing[k]) for k, (name, file) in enumerate(part.items())],
        fps=FPS,
        end_frame=float(args.num_frames - 1),
    )
    print(f"wrote {out} (referencing {', '.join(p.name for p in part.values())})")
    if failures:
        print("self-check FAILED: " + "; ".join(failures))
        return 1
    print("self-check passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
