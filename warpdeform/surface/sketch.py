r"""Silhouette sketching (Nealen, Sorkine, Alexa & Cohen-Or 2005): draw a new silhouette, and the
region of interest follows it.

The user picks a region of interest (ROI) on the mesh and draws a stroke in the image. The
ROI's *edge silhouette* from the camera (the mesh edges between a front-facing and a
back-facing triangle) is traced as a chain of vertices; chain and stroke are both parametrized
by their arc length in the image, and chain vertex ``i`` (at the fraction :math:`t_i` of the
chain's length) is sent to the stroke point at the same fraction, moving in the view plane
through it (its depth along the viewing direction kept). Those vertices become hard
constraints of a Laplacian surface edit of the ROI, the vertices of the ROI next to the rest of
the mesh stay fixed, and the Laplacian coordinates are rotated with the surface (Sorkine et al.
2004, rotations re-fitted from the solution, :class:`~warpdeform.surface.LaplacianEditing`):

.. math:: \min_{V'} \sum_{i \in \text{ROI}} \| R_i \delta_i - \mathcal{L}(V')_i \|^2
    \quad\text{s.t.}\quad v'_s = \Pi^{-1}_{z_s}(\text{stroke}(t_s)) \;(s \in \text{chain}),
    \quad v'_b = v_b \;(b \in \partial\,\text{ROI}),

with :math:`\Pi^{-1}_{z}` the point of the pixel's viewing ray at view depth ``z``.

Conventions: cameras follow OpenGL and USD. ``view`` maps world to camera coordinates and
``projection`` camera to clip coordinates, both acting on column vectors; the camera looks down
its ``-z`` axis; normalized device coordinates span ``[-1, 1]``. Image coordinates are pixels with
the origin at the top-left corner, ``u`` to the right and ``v`` down:
:math:`u = (x_{ndc} + 1) w / 2`, :math:`v = (1 - y_{ndc}) h / 2`.

References:
    Nealen, A., Sorkine, O., Alexa, M., Cohen-Or, D. (2005). A sketch-based interface for
    detail-preserving mesh editing. ACM Transactions on Graphics 24(3) (Proc. SIGGRAPH 2005),
    1142-1147.

    Sorkine, O., Cohen-Or, D., Lipman, Y., Alexa, M., Roessl, C., Seidel, H.-P. (2004).
    Laplacian surface editing. In Proceedings of the Eurographics/ACM SIGGRAPH Symposium on
    Geometry Processing (SGP), 175-184.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import validate as V

__all__ = ["Camera", "SilhouetteSketch", "silhouette_edit", "edge_silhouette"]


# ============================================================================ camera
class Camera:
    """A pinhole (perspective) or orthographic camera and the image it renders.

    Args:
        view: ``(4, 4)`` world-to-camera matrix (column vectors, ``p_cam = view @ [p, 1]``);
            the camera looks down its ``-z`` axis.
        projection: ``(4, 4)`` camera-to-clip matrix (OpenGL convention: normalized device
            coordinates in ``[-1, 1]``), perspective or orthographic (last row ``[0, 0, 0, 1]``).
        image_size: ``(width, height)`` of the image in pixels.

    Attributes:
        center: ``(3,)`` the eye (perspective) in world coordinates.
        forward: ``(3,)`` unit viewing direction in world coordinates.
        orthographic: whether the projection is orthographic.
    """

    def __init__(self, view: Any, projection: Any, image_size: Any):
        self.view = V.float_array("view", view, (4, 4))
        self.projection = V.float_array("projection", projection, (4, 4))
        size = V.float_array("image_size", image_size, (2,))
        if np.any(size <= 0):
            raise ValueError(
                f"image_size must be two positive pixel counts (width, height), got {size.tolist()}"
            )
        self.image_size = size
        if abs(np.linalg.det(self.view[:3, :3])) < 1e-12:
            raise ValueError(
                "view must be an invertible world-to-camera transform (its 3x3 part is singular)"
            )
        self.orthographic = bool(np.allclose(self.projection[3], [0.0, 0.0, 0.0, 1.0]))
        inv = np.linalg.inv(self.view)
        self.center = inv[:3, 3].copy()
        f = -inv[:3, 2]
        self.forward = f / np.linalg.norm(f)

    @classmethod
    def look_at(
        cls,
        eye: Any,
        target: Any,
        image_size: Any,
        *,
        up: Any = (0.0, 1.0, 0.0),
        fov: float = 40.0,
        half_height: float | None = None,
        near: float = 0.1,
        far: float = 100.0,
    ) -> Camera:
        """A camera at ``eye`` looking at ``target``, ``up`` pointing up in the image.

        The view is ``[r u -f | -R eye]`` with ``f`` the unit direction to the target,
        ``r = f x up / |f x up|`` and ``u = r x f``. The projection is OpenGL's: perspective with
        vertical field of view ``fov`` (degrees), ``[[c/a, 0, 0, 0], [0, c, 0, 0], [0, 0, (F + N)/(N - F),
        2 F N/(N - F)], [0, 0, -1, 0]]`` with ``c = 1 / tan(fov / 2)`` and ``a`` the image's
        width over height; with ``half_height`` set, orthographic instead, showing
        ``[-half_height, half_height]`` vertically about the view axis.

        Raises:
            ValueError: ``eye`` equal to ``target``, ``up`` parallel to the view direction,
                ``fov`` outside (0, 180), a non-positive ``half_height``, or not ``0 < near < far``.
        """
        eye = V.float_array("eye", eye, (3,))
        target = V.float_array("target", target, (3,))
        up = V.float_array("up", up, (3,))
        size = V.float_array("image_size", image_size, (2,))
        f = target - eye
        if np.linalg.norm(f) == 0.0:
            raise ValueError(f"eye and target must differ, both are {eye.tolist()}")
        f = f / np.linalg.norm(f)
        r = np.cross(f, up)
        if np.linalg.norm(r) <= 1e-9 * max(np.linalg.norm(up), 1e-300):
            raise ValueError(f"up {up.tolist()} must not be parallel to the view direction {f.tolist()}")
        r = r / np.linalg.norm(r)
        u = np.cross(r, f)
        view = np.eye(4)
        view[0, :3], view[1, :3], view[2, :3] = r, u, -f
        view[:3, 3] = -view[:3, :3] @ eye
        near, far = V.real("near", near), V.real("far", far)
        if not 0.0 < near < far:
            raise ValueError(f"near and far must satisfy 0 < near < far, got near={near}, far={far}")
        aspect = size[0] / size[1] if np.all(size > 0) else 1.0  # the constructor refuses bad sizes
        P = np.zeros((4, 4))
        if half_height is None:
            fov = V.real("fov", fov)
            if not 0.0 < fov < 180.0:
                raise ValueError(f"fov must be a vertical field of view in degrees in (0, 180), got {fov}")
            c = 1.0 / np.tan(np.radians(fov) / 2.0)
            P[0, 0], P[1, 1] = c / aspect, c
            P[2, 2], P[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
            P[3, 2] = -1.0
        else:
            h = V.positive_float("half_height", half_height)
            P[0, 0], P[1, 1] = 1.0 / (h * aspect), 1.0 / h
            P[2, 2], P[2, 3] = -2.0 / (far - near), -(far + near) / (far - near)
            P[3, 3] = 1.0
        return cls(view, P, size)

    @classmethod
    def from_usd(cls, camera: Any, image_size: Any, time: Any = None) -> Camera:
        """The camera of a ``UsdGeom.Camera`` prim (or a ``Usd.Prim`` of one) at ``time`` (default:
        the default time code): USD's row-vector view and projection matrices, transposed."""
        try:
            from pxr import Usd, UsdGeom
        except ImportError:
            raise ImportError("Camera.from_usd needs OpenUSD: pip install usd-core") from None
        cam = UsdGeom.Camera(camera) if not isinstance(camera, UsdGeom.Camera) else camera
        if not cam or not cam.GetPrim().IsValid():
            raise ValueError(f"camera must be a UsdGeom.Camera prim, got {camera!r}")
        frustum = cam.GetCamera(Usd.TimeCode.Default() if time is None else time).frustum
        view = np.array(frustum.ComputeViewMatrix(), dtype=np.float64).T
        projection = np.array(frustum.ComputeProjectionMatrix(), dtype=np.float64).T
        return cls(view, projection, image_size)

    def _clip(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        homo = np.column_stack([points, np.ones(len(points))])
        cam = homo @ self.view.T
        return cam, cam @ self.projection.T

    def project(self, points: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(pixels (k, 2), depth (k,))``: image coordinates of world ``points`` (``(k, 3)``) and
        their view depth (distance in front of the camera along ``forward``; negative behind)."""
        p = V.points_array("points", points)
        cam, clip = self._clip(p)
        w = np.where(np.abs(clip[:, 3]) > 1e-300, clip[:, 3], 1e-300)
        ndc = clip[:, :2] / w[:, None]
        W, H = self.image_size
        return np.column_stack([(ndc[:, 0] + 1.0) * 0.5 * W, (1.0 - ndc[:, 1]) * 0.5 * H]), -cam[:, 2]

    def visible(self, points: Any) -> np.ndarray:
        """``(k,)`` bool: in front of the camera and inside the image (the view frustum's sides)."""
        p = V.points_array("points", points)
        cam, clip = self._clip(p)
        w = clip[:, 3]
        inside = np.all(np.abs(clip[:, :2]) <= np.abs(w)[:, None], axis=1)
        return inside & (-cam[:, 2] > 0) & (w > 0)

    def unproject(self, pixels: Any, depth: Any) -> np.ndarray:
        """``(k, 3)`` world points on the viewing rays of ``pixels`` (``(k, 2)``) at view depths
        ``depth`` (``(k,)``): the inverse of :meth:`project`."""
        px = V.float_array("pixels", pixels, (None, 2))
        z = -V.float_array("depth", depth, (len(px),))
        W, H = self.image_size
        nx, ny = 2.0 * px[:, 0] / W - 1.0, 1.0 - 2.0 * px[:, 1] / H
        P = self.projection
        # (P_r - ndc_r P_3) . (x, y, z, 1) = 0 for r = x, y: two linear equations in (x, y)
        rx = P[0][None, :] - nx[:, None] * P[3][None, :]
        ry = P[1][None, :] - ny[:, None] * P[3][None, :]
        A = np.stack([rx[:, :2], ry[:, :2]], axis=1)
        b = -np.stack([rx[:, 2] * z + rx[:, 3], ry[:, 2] * z + ry[:, 3]], axis=1)
        xy = np.linalg.solve(A, b[..., None])[..., 0]
        cam = np.column_stack([xy, z, np.ones(len(z))])
        return (cam @ np.linalg.inv(self.view).T)[:, :3]

    def __repr__(self) -> str:
        kind = "orthographic" if self.orthographic else "perspective"
        return f"Camera({kind}, image_size={tuple(int(s) for s in self.image_size)}, center={self.center.round(4).tolist()})"


# ============================================================================ silhouettes
def _edge_faces(mesh: Any) -> np.ndarray:
    """``(e, 2)`` the two faces of each edge of ``mesh.edges`` (``-1`` on boundary edges)."""
    _, inverse, counts = mesh._edge_data
    order = np.argsort(inverse, kind="stable")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = np.full((len(counts), 2), -1)
    out[:, 0] = order[start] // 3
    two = counts >= 2
    out[two, 1] = order[start[two] + 1] // 3
    return out


def edge_silhouette(mesh: Any, camera: Camera, points: Any = None) -> np.ndarray:
    """``(s, 2)`` the edge silhouette of ``mesh`` from ``camera``: edges shared by a front-facing
    and a back-facing triangle (a face is front-facing when its normal points towards the eye,
    or against ``forward`` for an orthographic camera). ``points`` replaces the vertices."""
    p = mesh.vertices if points is None else V.points_array("points", points, mesh.vertex_count)
    f = mesh.faces
    normal = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    if camera.orthographic:
        front = normal @ -camera.forward > 0
    else:
        front = np.einsum("fd,fd->f", normal, camera.center - p[f].mean(axis=1)) > 0
    ef = _edge_faces(mesh)
    inner = ef[:, 1] >= 0
    sil = inner.copy()
    sil[inner] = front[ef[inner, 0]] != front[ef[inner, 1]]
    return np.asarray(mesh.edges)[sil]


def _longest_chain(edges: np.ndarray, pixels: np.ndarray, n: int) -> np.ndarray:
    """The vertex path between the two ends of the longest (in image length) connected piece of
    ``edges``, by two Dijkstra sweeps (exact for a chain or a tree; half of a closed loop)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components, dijkstra

    length = np.maximum(np.linalg.norm(pixels[edges[:, 0]] - pixels[edges[:, 1]], axis=1), 1e-12)
    G = sp.coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    G = G.maximum(G.T)
    _, labels = connected_components(G, directed=False)
    on = np.unique(edges)
    sizes = np.bincount(labels[edges[:, 0]], weights=length, minlength=labels.max() + 1)
    piece = int(np.argmax(sizes))
    members = on[labels[on] == piece]
    d0 = dijkstra(G, directed=False, indices=int(members[0]))
    a = int(members[np.argmax(np.where(np.isinf(d0[members]), -1, d0[members]))])
    d1, pred = dijkstra(G, directed=False, indices=a, return_predecessors=True)
    b = int(members[np.argmax(np.where(np.isinf(d1[members]), -1, d1[members]))])
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], dtype=np.int64)


# ============================================================================ the editor
class SilhouetteSketch:
    """Silhouette sketching on one ROI from one camera, prefactored for repeated strokes.

    The constructor finds the ROI's edge silhouette and traces its longest chain
    (:attr:`silhouette`), fixes the ROI's boundary, and factorizes the Laplacian edit of the ROI
    with the chain's vertices and the boundary as hard constraints
    (:class:`~warpdeform.surface.LaplacianEditing`). :meth:`solve` matches a stroke to the
    chain by arc length and solves.

    Args:
        mesh: a :class:`~warpdeform.geometry.Mesh` (edge-manifold, no degenerate faces).
        roi: ``(r,)`` integer indices of the region-of-interest vertices, each once. The ROI's
            triangles are those with three ROI vertices; its boundary (ROI vertices with a
            neighbour outside) stays fixed, and nothing outside the ROI moves.
        camera: a :class:`Camera` that sees the ROI.
        rotations: ``"alternating"`` (rotations re-fitted from the solution, default),
            ``"linearized"`` or ``None`` (see :class:`~warpdeform.surface.LaplacianEditing`).
        iterations: solves of ``"alternating"`` (the first without rotations).
        weights: ``"cotan"`` or ``"uniform"`` Laplacian weights.
        device: Warp device of the rotation fit.

    Attributes:
        silhouette: ``(c,)`` int64 mesh vertices of the silhouette chain, in image order.
        silhouette_pixels: ``(c, 2)`` their image coordinates.
        depth: ``(c,)`` their view depths (kept by the edit).
        constrained_chain: ``(c,)`` bool: the chain vertices constrained to the stroke (those on
            the ROI's boundary stay fixed instead).
        boundary: ROI vertices fixed as the ROI's boundary.

    Raises:
        ValueError: bad ROI, a camera that sees no ROI vertex, no silhouette edge in the ROI.
        TypeError: ``camera`` is not a :class:`Camera`.
    """

    def __init__(
        self,
        mesh: Any,
        roi: Any,
        camera: Camera,
        *,
        rotations: str | None = "alternating",
        iterations: int = 2,
        weights: str = "cotan",
        device: Any = None,
    ):
        from ..geometry.mesh import Mesh
        from .laplacian_editing import LaplacianEditing, check_mesh, vertex_indices

        self.mesh = check_mesh(mesh)
        if not isinstance(camera, Camera):
            raise TypeError(
                f"camera must be a warpdeform.surface.sketch.Camera (view, projection, image_size), got "
                f"{type(camera).__name__}; a USD camera prim goes through Camera.from_usd"
            )
        self.camera = camera
        n = self.mesh.vertex_count
        roi_idx = vertex_indices("roi", roi, n, need="give the region-of-interest vertices to edit")
        self.iterations = V.positive_int("iterations", iterations)
        in_roi = np.zeros(n, dtype=bool)
        in_roi[roi_idx] = True
        seen = camera.visible(self.mesh.vertices[roi_idx])
        if not seen.any():
            _, depth = camera.project(self.mesh.vertices[roi_idx])
            where = "behind the camera" if np.all(depth <= 0) else "outside the image"
            raise ValueError(
                f"camera does not see the ROI: all {len(roi_idx)} ROI vertices are {where}; aim the camera at it"
            )
        faces = self.mesh.faces
        roi_faces = faces[in_roi[faces].all(axis=1)]
        if len(roi_faces) == 0:
            raise ValueError("roi holds no whole triangle (no face has all three vertices in the ROI)")
        e = np.asarray(self.mesh.edges)
        crossing = in_roi[e[:, 0]] != in_roi[e[:, 1]]
        on_boundary = np.zeros(n, dtype=bool)
        on_boundary[e[crossing].ravel()] = True
        on_boundary &= in_roi
        self.boundary = np.flatnonzero(on_boundary)

        pixels, depth = camera.project(self.mesh.vertices)
        sil = edge_silhouette(self.mesh, camera)
        in_faces = np.zeros(n, dtype=bool)
        in_faces[roi_faces.ravel()] = True
        sil = sil[in_faces[sil].all(axis=1) & camera.visible(self.mesh.vertices)[sil].all(axis=1)]
        if len(sil) == 0:
            raise ValueError(
                "the ROI has no silhouette from this camera (no ROI edge between a front- and a back-facing "
                "triangle in view); choose a ROI across the outline, or another view"
            )
        chain = _longest_chain(sil, pixels, n)
        self.silhouette = chain
        self.silhouette_pixels = pixels[chain]
        self.depth = depth[chain]
        if np.any(self.depth <= 0):
            raise ValueError(
                "the silhouette chain passes behind the camera; move the camera away from the ROI"
            )
        self.constrained_chain = ~on_boundary[chain]
        length = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(self.silhouette_pixels, axis=0), axis=1))]
        )
        if length[-1] <= 0:
            raise ValueError("the silhouette chain has zero length in the image")
        self._fraction = length / length[-1]

        # the ROI as its own mesh: boundary and constrained chain vertices are its constraints
        local = np.full(n, -1)
        used = np.unique(roi_faces)
        local[used] = np.arange(len(used))
        self._roi_vertices = used
        sub = Mesh(self.mesh.vertices[used], local[roi_faces])
        fixed = np.concatenate(
            [local[self.boundary[local[self.boundary] >= 0]], local[chain[self.constrained_chain]]]
        )
        self._fixed_local = fixed
        self._boundary_count = int(np.count_nonzero(local[self.boundary] >= 0))
        self._editor = LaplacianEditing(sub, fixed, weights=weights, rotations=rotations, device=device)

    def targets(self, stroke: Any) -> np.ndarray:
        """``(c, 3)`` world targets of the chain vertices for ``stroke`` (``(s, 2)`` pixels): the
        stroke point at each vertex's arc-length fraction, at the vertex's view depth. The chain is
        reversed first when the stroke runs the other way (its start nearer the chain's end)."""
        s = V.float_array("stroke", stroke)
        if s.ndim != 2 or s.shape[1] != 2:
            raise ValueError(
                f"stroke must have shape (s, 2): a polyline of image points (pixels), got {s.shape}"
            )
        if len(s) < 2:
            raise ValueError(f"stroke needs at least two points, got {len(s)}")
        seg = np.linalg.norm(np.diff(s, axis=0), axis=1)
        total = float(seg.sum())
        if total <= 0:
            raise ValueError("stroke has zero length (all its points coincide)")
        t = np.concatenate([[0.0], np.cumsum(seg)]) / total
        ends = self.silhouette_pixels[[0, -1]]
        forward = np.linalg.norm(s[0] - ends[0]) + np.linalg.norm(s[-1] - ends[1])
        backward = np.linalg.norm(s[0] - ends[1]) + np.linalg.norm(s[-1] - ends[0])
        fraction = self._fraction if forward <= backward else 1.0 - self._fraction
        uv = np.column_stack([np.interp(fraction, t, s[:, 0]), np.interp(fraction, t, s[:, 1])])
        return self.camera.unproject(uv, self.depth)

    def solve(self, stroke: Any, *, out: Any = None) -> np.ndarray:
        """The mesh with the ROI's silhouette moved onto ``stroke``.

        Args:
            stroke: ``(s, 2)`` image points (pixels), ``s >= 2``, of the new silhouette.
            out: optional ``(n, 3)`` float64 numpy array.

        Returns:
            ``(n, 3)`` float64 vertices; only ROI vertices off its boundary move.
        """
        target = self.targets(stroke)
        if out is not None:
            if not isinstance(out, np.ndarray) or out.dtype != np.float64:
                raise TypeError(f"out must be a float64 numpy array, got {type(out).__name__}")
            V.check_shape("out", out.shape, (self.mesh.vertex_count, 3))
        x = self.mesh.vertices.copy() if out is None else out
        if out is not None:
            out[...] = self.mesh.vertices
        sub = self._editor.mesh.vertices
        positions = np.concatenate(
            [sub[self._fixed_local[: self._boundary_count]], target[self.constrained_chain]]
        )
        moved = self._editor.solve(positions, iterations=self.iterations)
        x[self._roi_vertices] = moved
        return x

    def __repr__(self) -> str:
        return (
            f"SilhouetteSketch(roi={len(self._roi_vertices)} vertices, silhouette={len(self.silhouette)} vertices, "
            f"boundary={len(self.boundary)}, {self.camera!r})"
        )


def silhouette_edit(mesh: Any, roi: Any, stroke: Any, camera: Camera, **kwargs: Any) -> np.ndarray:
    """One-off :class:`SilhouetteSketch`: ``SilhouetteSketch(mesh, roi, camera, **options).solve(stroke)``."""
    return SilhouetteSketch(mesh, roi, camera, **kwargs).solve(stroke)
