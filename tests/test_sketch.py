"""Silhouette sketching (Nealen et al. 2005): cameras (projection round trips, USD), edge
silhouettes, arc-length matching against a naive ray construction, the paper's claims (an
unchanged stroke changes nothing, an offset stroke moves the silhouette by the offset, nothing
outside the ROI moves), and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from reference.methods2005 import pixel_ray_at_depth

from warpdeform.geometry.mesh import Mesh
from warpdeform.surface.sketch import Camera, SilhouetteSketch, edge_silhouette, silhouette_edit

SIZE = (800, 600)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """World-to-camera matrix of a camera at ``eye`` looking at ``target`` (down its -z)."""
    eye = np.asarray(eye, float)
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    M = np.eye(4)
    M[0, :3], M[1, :3], M[2, :3] = r, u, -f
    M[:3, 3] = -M[:3, :3] @ eye
    return M


def perspective(fovy: float, aspect: float, near: float = 0.1, far: float = 100.0) -> np.ndarray:
    f = 1.0 / np.tan(fovy / 2.0)
    P = np.zeros((4, 4))
    P[0, 0], P[1, 1] = f / aspect, f
    P[2, 2], P[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
    P[3, 2] = -1.0
    return P


def orthographic(half_height: float, aspect: float, near: float = 0.1, far: float = 100.0) -> np.ndarray:
    P = np.eye(4)
    P[0, 0], P[1, 1] = 1.0 / (half_height * aspect), 1.0 / half_height
    P[2, 2], P[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
    return P


def sphere(count: int = 32) -> Mesh:
    """A UV sphere of radius 1 about z, ``count`` rings and segments (poles merged)."""
    import trimesh

    tm = trimesh.creation.uv_sphere(radius=1.0, count=[count, count])
    return Mesh(tm.vertices, tm.faces)


@pytest.fixture(scope="module")
def scene():
    mesh = sphere()
    camera = Camera(look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), perspective(np.radians(40), 4 / 3), SIZE)
    roi = np.flatnonzero(mesh.vertices[:, 0] > 0.3)
    return mesh, camera, roi


def normal_offset(polyline: np.ndarray, d: float) -> np.ndarray:
    """The polyline moved by ``d`` pixels along its (vertex-averaged) normals."""
    t = np.gradient(polyline, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return polyline + d * np.column_stack([t[:, 1], -t[:, 0]])


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    t = np.clip(np.einsum("pkd,kd->pk", points[:, None] - a[None], d) / np.sum(d * d, axis=1), 0.0, 1.0)
    return np.sqrt(
        np.min(np.sum((points[:, None] - (a[None] + t[..., None] * d[None])) ** 2, axis=-1), axis=1)
    )


# ------------------------------------------------------------------------------- camera
@pytest.mark.parametrize("kind", ["perspective", "orthographic"])
def test_project_and_unproject_round_trip(kind):
    P = perspective(np.radians(50), 4 / 3) if kind == "perspective" else orthographic(2.0, 4 / 3)
    camera = Camera(look_at([1.0, 2.0, 6.0], [0.0, 0.5, 0.0]), P, SIZE)
    assert camera.orthographic == (kind == "orthographic")
    rng = np.random.default_rng(2)
    p = rng.uniform(-1.0, 1.0, (20, 3))
    px, depth = camera.project(p)
    assert np.allclose(camera.unproject(px, depth), p, atol=1e-10)
    for k in range(5):
        ref = pixel_ray_at_depth(camera.view, camera.projection, SIZE, px[k] + 3.0, depth[k])
        assert np.allclose(camera.unproject(px[k : k + 1] + 3.0, depth[k : k + 1])[0], ref, atol=1e-10)
    # the point looked at is at the image centre, in front of the camera
    c, d = camera.project([[0.0, 0.5, 0.0]])
    assert np.allclose(c[0], [400.0, 300.0]) and d[0] > 0
    assert np.allclose(camera.forward, -np.array([1.0, 1.5, 6.0]) / np.linalg.norm([1.0, 1.5, 6.0]))


def test_camera_from_usd_matches_its_frustum():
    from pxr import Gf, Usd, UsdGeom

    stage = Usd.Stage.CreateInMemory()
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0.5, 0.0, 5.0))
    cam.GetHorizontalApertureAttr().Set(36.0)
    cam.GetVerticalApertureAttr().Set(27.0)
    cam.GetFocalLengthAttr().Set(35.0)
    camera = Camera.from_usd(cam.GetPrim(), SIZE)
    assert not camera.orthographic and np.allclose(camera.center, [0.5, 0.0, 5.0])
    px, depth = camera.project([[0.5, 0.0, 0.0], [0.5 + 18.0 / 35.0 * 5.0, 0.0, 0.0]])
    # on the axis: the image centre; at x = (aperture / 2) / focal * distance: the right edge
    assert np.allclose(px, [[400.0, 300.0], [800.0, 300.0]]) and np.allclose(depth, 5.0)
    with pytest.raises(ValueError, match="camera must be a UsdGeom.Camera prim"):
        Camera.from_usd(stage.DefinePrim("/NotACamera", "Xform"), SIZE)


def test_edge_silhouette_of_a_sphere_is_the_ring_next_to_its_equator():
    # seen along z, the faces of the band across the equator are exactly edge-on (normal . z = 0,
    # counted back-facing): the silhouette is the closed ring of vertices just above the equator
    mesh = sphere(33)
    camera = Camera(look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]), orthographic(1.5, 4 / 3), SIZE)
    sil = edge_silhouette(mesh, camera)
    z = mesh.vertices[:, 2]
    ring = np.min(z[z > 1e-9])
    assert np.allclose(z[sil.ravel()], ring)
    assert np.all(np.bincount(sil.ravel())[np.unique(sil)] == 2)  # a closed loop
    assert len(np.unique(sil)) == np.count_nonzero(np.isclose(z, ring))


# ------------------------------------------------------------------------------- the paper's claims
def test_stroke_equal_to_the_silhouette_changes_nothing(scene):
    mesh, camera, roi = scene
    sketch = SilhouetteSketch(mesh, roi, camera, device="cpu")
    assert len(sketch.silhouette) > 10 and sketch.constrained_chain.sum() >= len(sketch.silhouette) - 2
    x = sketch.solve(sketch.silhouette_pixels)
    assert np.allclose(x, mesh.vertices, atol=1e-7), np.abs(x - mesh.vertices).max()
    # the same stroke drawn the other way round
    assert np.allclose(sketch.solve(sketch.silhouette_pixels[::-1]), mesh.vertices, atol=1e-7)


@pytest.mark.parametrize("offset", ["translate", "normal"])
def test_offset_stroke_moves_the_silhouette_by_the_offset(scene, offset):
    mesh, camera, roi = scene
    sketch = SilhouetteSketch(mesh, roi, camera, device="cpu")
    d = 12.0
    base = sketch.silhouette_pixels
    stroke = base + [d, 0.0] if offset == "translate" else normal_offset(base, d)
    x = sketch.solve(stroke)
    c = sketch.constrained_chain
    px, depth = camera.project(x[sketch.silhouette])
    moved = np.linalg.norm(px[c] - base[c], axis=1)
    if offset == "translate":
        assert np.allclose(px[c] - base[c], [d, 0.0], atol=1e-9)
    else:  # arc-length matching slides the points along the longer stroke a little
        assert np.all(np.abs(moved - d) < 0.15 * d), (moved.min(), moved.max())
    assert np.all(distance_to_polyline(px[c], stroke) < 1e-9)
    assert np.allclose(depth, sketch.depth)  # in the view plane
    # the deformed mesh's own silhouette in the ROI now lies on the stroke
    sil = np.unique(edge_silhouette(mesh, camera, x))
    sil = sil[np.isin(sil, roi) & ~np.isin(sil, sketch.boundary)]
    new_px, _ = camera.project(x[sil])
    assert np.all(distance_to_polyline(new_px, stroke) < 0.5), distance_to_polyline(new_px, stroke).max()
    # nothing outside the ROI, nor its boundary, moves
    outside = np.setdiff1d(np.arange(mesh.vertex_count), roi)
    assert np.array_equal(x[outside], mesh.vertices[outside])
    assert np.array_equal(x[sketch.boundary], mesh.vertices[sketch.boundary])
    # the interior follows smoothly: the ROI moved, but less than the stroke far from it
    assert np.abs(x - mesh.vertices).max() < 2.0 * np.linalg.norm(
        camera.unproject([[d, 0.0]], [5.0]) - camera.unproject([[0.0, 0.0]], [5.0])
    )


def test_one_off_function_and_options(scene):
    mesh, camera, roi = scene
    stroke = SilhouetteSketch(mesh, roi, camera, device="cpu").silhouette_pixels + [6.0, 0.0]
    a = silhouette_edit(mesh, roi, stroke, camera, device="cpu")
    b = silhouette_edit(mesh, roi, stroke, camera, rotations="linearized")
    c = silhouette_edit(mesh, roi, stroke, camera, rotations=None)
    for x in (a, b, c):
        assert np.abs(x - mesh.vertices).max() > 0.01
    out = np.zeros_like(mesh.vertices)
    assert SilhouetteSketch(mesh, roi, camera, device="cpu").solve(stroke, out=out) is out and np.allclose(
        out, a
    )


# ------------------------------------------------------------------------------- bad input
def test_bad_input(scene):
    mesh, camera, roi = scene
    sketch = SilhouetteSketch(mesh, roi, camera, device="cpu")
    with pytest.raises(ValueError, match="stroke needs at least two points, got 1"):
        sketch.solve([[1.0, 2.0]])
    with pytest.raises(ValueError, match=r"stroke must have shape \(s, 2\).*got \(4, 3\)"):
        sketch.solve(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="stroke has zero length"):
        sketch.solve([[5.0, 5.0], [5.0, 5.0]])
    with pytest.raises(ValueError, match="stroke contains a non-finite value"):
        sketch.solve([[5.0, np.nan], [5.0, 5.0]])
    away = Camera(look_at([0.0, 0.0, 5.0], [0.0, 0.0, 10.0]), camera.projection, SIZE)
    with pytest.raises(ValueError, match="camera does not see the ROI: all .* behind the camera"):
        SilhouetteSketch(mesh, roi, away)
    aside = Camera(look_at([0.0, 0.0, 5.0], [-4.0, 0.0, 0.0]), camera.projection, SIZE)
    with pytest.raises(ValueError, match="camera does not see the ROI: all .* outside the image"):
        SilhouetteSketch(mesh, roi, aside)
    front = np.flatnonzero(mesh.vertices[:, 2] > 0.7)  # a cap facing the camera: no silhouette
    with pytest.raises(ValueError, match="the ROI has no silhouette from this camera"):
        SilhouetteSketch(mesh, front, camera)
    with pytest.raises(TypeError, match="camera must be a warpdeform.surface.sketch.Camera"):
        SilhouetteSketch(mesh, roi, (camera.view, camera.projection))
    with pytest.raises(ValueError, match="roi is empty"):
        SilhouetteSketch(mesh, [], camera)
    n = mesh.vertex_count
    with pytest.raises(ValueError, match=f"roi contains {n}, but the mesh has {n} vertices"):
        SilhouetteSketch(mesh, [0, n], camera)
    with pytest.raises(ValueError, match="roi holds no whole triangle"):
        SilhouetteSketch(mesh, [0, 40], camera)
    with pytest.raises(ValueError, match=r"view must have shape \(4, 4\)"):
        Camera(np.eye(3), camera.projection, SIZE)
    with pytest.raises(ValueError, match="image_size must be two positive pixel counts"):
        Camera(camera.view, camera.projection, (800, 0))
    with pytest.raises(ValueError, match=r"out must have shape"):
        sketch.solve(sketch.silhouette_pixels, out=np.zeros((3, 3)))


def test_strokes_reuse_the_factorization(scene, monkeypatch):
    import scipy.sparse.linalg

    mesh, camera, roi = scene
    sketch = SilhouetteSketch(mesh, roi, camera, device="cpu")

    def refactorize(*args, **kwargs):
        raise AssertionError("a stroke factorized a matrix")

    monkeypatch.setattr(scipy.sparse.linalg, "splu", refactorize)
    for d in (4.0, 8.0):
        sketch.solve(sketch.silhouette_pixels + [d, 0.0])


def test_camera_look_at_matches_the_reference_matrices():
    """Camera.look_at builds the same view and projection as the test's own look_at / perspective /
    orthographic, and the point it looks at lands in the image centre."""
    eye, target = [1.0, 2.0, 6.0], [0.0, 0.5, 0.0]
    cam = Camera.look_at(eye, target, SIZE, fov=50.0, near=0.2, far=50.0)
    np.testing.assert_allclose(cam.view, look_at(eye, target), atol=1e-12)
    np.testing.assert_allclose(cam.projection, perspective(np.radians(50), 4 / 3, 0.2, 50.0), atol=1e-12)
    px, depth = cam.project(np.array([target]))
    np.testing.assert_allclose(px[0], [400.0, 300.0], atol=1e-9)
    np.testing.assert_allclose(depth[0], np.linalg.norm(np.subtract(target, eye)), rtol=1e-12)
    ortho = Camera.look_at(eye, target, SIZE, half_height=1.5)
    assert ortho.orthographic and not cam.orthographic
    np.testing.assert_allclose(ortho.projection, orthographic(1.5, 4 / 3), atol=1e-12)


def test_camera_look_at_bad_input():
    with pytest.raises(ValueError, match="eye and target must differ"):
        Camera.look_at([1.0, 0.0, 0.0], [1.0, 0.0, 0.0], SIZE)
    with pytest.raises(ValueError, match="up .* must not be parallel to the view direction"):
        Camera.look_at([0.0, 5.0, 0.0], [0.0, 0.0, 0.0], SIZE)
    with pytest.raises(ValueError, match=r"fov must be a vertical field of view in degrees in \(0, 180\)"):
        Camera.look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], SIZE, fov=180.0)
    with pytest.raises(ValueError, match="near and far must satisfy 0 < near < far"):
        Camera.look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], SIZE, near=2.0, far=1.0)
    with pytest.raises(ValueError, match="half_height must be positive"):
        Camera.look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], SIZE, half_height=0.0)
    with pytest.raises(ValueError, match="eye contains a non-finite value"):
        Camera.look_at([np.nan, 0.0, 5.0], [0.0, 0.0, 0.0], SIZE)
    with pytest.raises(ValueError, match="image_size must be two positive pixel counts"):
        Camera.look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], (0, 600))
