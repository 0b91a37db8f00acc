"""FFD kernels against the float64 oracle in tests/reference/ffd.py, and the FFD invariants.

Tolerances: the kernels run in float32, so a point evaluated from control points of magnitude
``scale`` carries an absolute error of a few ulp times ``scale`` (the basis sums to 1); we allow
``3e-5 * scale``. Normals go through a 3x3 inverse transpose of a well-conditioned Jacobian: 1e-4.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from reference import ffd as ref

from warpdeform import FFD, Lattice, ffd

BASES = ["bernstein", "bspline"]
SHAPES = [(4, 4, 4), (2, 5, 3), (6, 3, 7), (3, 4, 2)]


# --------------------------------------------------------------------------- helpers
def random_lattice(rng, shape=(4, 4, 4), basis="bernstein"):
    """A rotated, sheared (non-orthogonal), anisotropic lattice."""
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    shear = np.eye(3) + 0.35 * rng.uniform(-1.0, 1.0, size=(3, 3))
    axes = (shear * rng.uniform(0.6, 2.0, size=3)[:, None]) @ R.T
    origin = rng.normal(size=3)
    return Lattice(origin, axes, shape, basis=basis)


def displaced(rng, lattice, amount=0.12):
    """Rest control points plus a random displacement of ``amount`` times the lattice size."""
    size = np.linalg.norm(lattice.axes, axis=1).mean()
    return lattice.rest_control_points + amount * size * rng.normal(size=lattice.rest_control_points.shape)


def inside_points(rng, lattice, count):
    return ref.to_world(rng.uniform(0.0, 1.0, size=(count, 3)), lattice.origin, lattice.axes)


def unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def assert_close(got, want, tol, what):
    err = np.abs(np.asarray(got) - np.asarray(want))
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= tol, f"{what}: max difference {err.max():.3g} at {worst} (tolerance {tol:.3g})"


def point_tol(cp):
    return 3e-5 * max(1.0, float(np.abs(cp).max()))


# --------------------------------------------------------------------------- lattice geometry
@pytest.mark.parametrize("basis", BASES)
@pytest.mark.parametrize("shape", SHAPES + [(9, 9, 9)])
def test_rest_control_points_match_oracle(shape, basis):
    lat = random_lattice(np.random.default_rng(1), shape, basis)
    want = ref.rest_control_points(lat.origin, lat.axes, shape, basis)
    assert_close(lat.rest_control_points, want, 1e-12, "rest control points")
    assert lat.control_points.shape == shape + (3,)


def test_local_coordinates_match_paper_formula(device):
    rng = np.random.default_rng(2)
    lat = random_lattice(rng)
    pts = ref.to_world(rng.uniform(-0.5, 1.5, size=(300, 3)), lat.origin, lat.axes)
    want = ref.local_coordinates(pts, lat.origin, lat.axes)
    assert_close(lat.local_coordinates(pts), want, 1e-12, "Lattice.local_coordinates")
    got = FFD(lat, pts, outside="extrapolate", device=device).coordinates
    assert_close(got[:, :3], want, 1e-6 * max(1.0, np.abs(want).max()), "device (s, t, u)")
    np.testing.assert_array_equal(got[:, 3], 1.0)


@pytest.mark.parametrize("basis", BASES)
def test_numpy_evaluation_matches_oracle(basis):
    """Lattice.evaluate (the benchmark's numpy baseline, float64) against the dense oracle."""
    rng = np.random.default_rng(3)
    lat = random_lattice(rng, (7, 4, 5), basis)
    cp = displaced(rng, lat)
    c = rng.uniform(-0.3, 1.3, size=(200, 3))
    assert_close(lat.evaluate(c, cp), ref.evaluate(c, cp, basis)[0], 1e-12, "numpy evaluate")


# --------------------------------------------------------------------------- kernels vs oracle
@pytest.mark.parametrize("basis", BASES)
@pytest.mark.parametrize("shape", SHAPES)
def test_deform_matches_oracle(device, shape, basis):
    rng = np.random.default_rng(100 * sum(shape) + BASES.index(basis))
    lat = random_lattice(rng, shape, basis)
    cp = displaced(rng, lat)
    pts = inside_points(rng, lat, 400)
    normals = unit(rng.normal(size=pts.shape))
    got, got_n = FFD(lat, pts, device=device).deform(cp, normals=normals)
    c = ref.local_coordinates(pts, lat.origin, lat.axes)
    want = ref.evaluate(c, cp, basis)[0]
    assert_close(got, want, point_tol(cp), "deformed points")
    want_n = ref.transform_normals(ref.analytic_jacobian_inside(c, cp, lat.axes, basis), normals)
    assert_close(got_n, want_n, 1e-4, "deformed normals")
    # the points-only kernel agrees with the points+normals kernel
    assert_close(FFD(lat, pts, device=device).deform(cp), got, 1e-6, "points-only kernel")


TRICUBIC_PATHS = ["tricubic", "tricubic-array", "power", "power-array", "small", "general"]


@pytest.mark.parametrize("outside", ["falloff", "keep", "extrapolate"])
@pytest.mark.parametrize("path", TRICUBIC_PATHS)
def test_kernel_paths_agree_on_a_tricubic_lattice(device, path, outside):
    """The 4x4x4 fast paths (Bernstein form from the precomputed coordinates, or the centred power
    form from the rest points, the default on GPUs; control points as a kernel parameter from
    numpy, or as a device array), the <=4-functions-per-axis kernel and the any-degree Bernstein
    kernel each match the oracle on the same tricubic lattice, inside and outside the box."""
    rng = np.random.default_rng(31)
    lat = random_lattice(rng)
    cp = displaced(rng, lat)
    pts = ref.to_world(rng.uniform(-0.4, 1.4, size=(300, 3)), lat.origin, lat.axes)
    falloff = 0.6 if outside == "falloff" else 0.0
    f = FFD(lat, pts, outside=outside, falloff=falloff, device=device)
    assert f._path == "tricubic" and f._power  # the power form is the default on every device
    name = path.split("-")[0]
    f._power = name == "power"
    f._path = "tricubic" if name == "power" else name
    arg = wp.array(cp.reshape(-1, 3), dtype=wp.vec3, device=device) if path.endswith("array") else cp
    want = ref.deform(pts, lat.origin, lat.axes, cp, "bernstein", outside, falloff)
    assert_close(f.deform(arg), want, point_tol(cp), f"{path} kernel")
    if name == "power":  # the rest lattice is the identity map, exactly for points inside
        inside = f.inside
        assert np.array_equal(f.deform(lat.rest_control_points)[inside], pts.astype(np.float32)[inside])
        assert f._all_inside == 0
        # only points inside: the kernel skips its inside test
        g = FFD(lat, pts[inside], outside=outside, falloff=falloff, device=device)
        g._power = True
        assert g._all_inside == 1
        assert_close(g.deform(arg), want[inside], point_tol(cp), f"{path} kernel, all inside")


@pytest.mark.parametrize("layout", ["rows", "columns"])
@pytest.mark.parametrize("count", [1, 3, 4, 5, 7, 8, 9, 203])
@pytest.mark.parametrize("outside", ["falloff", "keep", "extrapolate"])
def test_cpu_power_blocks_cover_every_point(monkeypatch, count, outside, layout):
    """On the CPU the power form runs 8 points per thread in SIMD lanes over the first n // 8 * 8
    points (split over threads), then redoes those outside the box from their coordinates, and
    the last n % 8 go to the one-point kernel: every point matches the oracle, for numpy and
    device control points, frame after frame. ``columns`` forces the GPU layout on the CPU
    (persistent threads over the columns of (4, n // 4) views, by value and through a shared
    tile)."""
    import warpdeform.core.launch as launch

    monkeypatch.setattr(launch, "MIN_CHUNK", 2)
    launch.set_cpu_threads(2)
    try:
        rng = np.random.default_rng(41)
        lat = random_lattice(rng)
        pts = ref.to_world(rng.uniform(-0.4, 1.4, size=(count, 3)), lat.origin, lat.axes)
        falloff = 0.6 if outside == "falloff" else 0.0
        f = FFD(lat, pts, outside=outside, falloff=falloff, device="cpu")
        f._block_layout = layout
        assert f._power_path() and f._block_lanes(param=True) == (layout, 4 if layout == "columns" else 8)
        for frame in range(2):
            cp = displaced(rng, lat)
            want = ref.deform(pts, lat.origin, lat.axes, cp, "bernstein", outside, falloff)
            dev_cp = wp.array(cp.reshape(-1, 3), dtype=wp.vec3, device="cpu")
            for arg in (cp, dev_cp):
                assert_close(f.deform(arg), want, point_tol(cp), f"{count} points, frame {frame}")
        inside = f.inside
        assert np.array_equal(f.deform(lat.rest_control_points)[inside], pts.astype(np.float32)[inside])
    finally:
        launch.set_cpu_threads(None)


@pytest.mark.parametrize("count", [4, 9, 203, 1031])
@pytest.mark.parametrize("outside", ["falloff", "keep"])
def test_cpu_device_coefficients_through_the_shared_tile_kernel(count, outside):
    """The CUDA path of device control points, run on the CPU: the coefficients kernel writes the
    (64,) coefficients and their component-major planes (48 vec4: row e * 16 + q = component e of
    coefficients 4q .. 4q + 3), and the columns kernel that reads the planes through a shared tile
    (with the outside and tail launches reading the array) matches the oracle."""
    rng = np.random.default_rng(43)
    lat = random_lattice(rng)
    pts = ref.to_world(rng.uniform(-0.4, 1.4, size=(count, 3)), lat.origin, lat.axes)
    falloff = 0.6 if outside == "falloff" else 0.0
    f = FFD(lat, pts, outside=outside, falloff=falloff, device="cpu")
    f._block_layout = "columns"
    for frame in range(2):
        cp = displaced(rng, lat)
        want = ref.deform(pts, lat.origin, lat.axes, cp, "bernstein", outside, falloff)
        dev_cp = wp.array(cp.reshape(-1, 3), dtype=wp.vec3, device="cpu")
        f._offsets_device(dev_cp, host_param=True)  # fills the device coefficients and planes
        coeffs = f._coeffs.numpy()
        planes = f._planes.numpy().reshape(3, 16, 4)
        assert np.array_equal(planes, coeffs.reshape(16, 4, 3).transpose(2, 0, 1))
        out = wp.empty(count, dtype=wp.vec3, device="cpu")
        f._launch(f._coeffs, out)
        assert_close(out.numpy(), want, point_tol(cp), f"{count} points, frame {frame}")


@pytest.mark.parametrize(
    "path, shape, basis",
    [
        ("tricubic", (4, 4, 4), "bernstein"),
        ("tricubic-array", (4, 4, 4), "bernstein"),
        ("power", (4, 4, 4), "bernstein"),
        ("small", (5, 4, 6), "bspline"),
        ("general", (6, 3, 5), "bernstein"),
    ],
)
def test_replayed_launches_follow_each_frames_control_points(device, monkeypatch, path, shape, basis):
    """A recorded launch is replayed frame after frame (on the CPU split into chunks over three
    threads); each frame's control points reach every chunk, for every kernel family, with
    points and with normals."""
    import warpdeform.core.launch as launch

    monkeypatch.setattr(launch, "MIN_CHUNK", 8)
    launch.set_cpu_threads(3)
    try:
        rng = np.random.default_rng(37)
        lat = random_lattice(rng, shape, basis)
        pts = ref.to_world(rng.uniform(-0.3, 1.3, size=(120, 3)), lat.origin, lat.axes)
        normals = unit(rng.normal(size=pts.shape))
        f = FFD(lat, pts, outside="falloff", falloff=0.4, device=device)
        name = path.split("-")[0]
        f._power = name == "power"
        f._path = "tricubic" if name == "power" else name
        inside = f.inside
        c = ref.local_coordinates(pts[inside], lat.origin, lat.axes)
        for frame in range(3):
            cp = displaced(rng, lat)
            arg = wp.array(cp.reshape(-1, 3), dtype=wp.vec3, device=device) if path.endswith("array") else cp
            want = ref.deform(pts, lat.origin, lat.axes, cp, basis, "falloff", 0.4)
            assert_close(f.deform(arg), want, point_tol(cp), f"{path} points, frame {frame}")
            got, got_n = f.deform(arg, normals=normals)
            assert_close(got, want, point_tol(cp), f"{path} points with normals, frame {frame}")
            want_n = ref.transform_normals(
                ref.analytic_jacobian_inside(c, cp, lat.axes, basis), normals[inside]
            )
            assert_close(got_n[inside], want_n, 1e-4, f"{path} normals, frame {frame}")
    finally:
        launch.set_cpu_threads(None)


def test_lattice_matrix_properties():
    """``matrix`` is ``M = [S T U]`` (edge vectors as columns), ``matrix_inverse`` its inverse;
    both read-only."""
    lat = random_lattice(np.random.default_rng(38))
    np.testing.assert_array_equal(lat.matrix, lat.axes.T)
    assert_close(lat.matrix_inverse @ lat.matrix, np.eye(3), 1e-12, "M^-1 M")
    for m in (lat.matrix, lat.matrix_inverse):
        with pytest.raises(ValueError, match="read-only"):
            m[0, 0] = 1.0


def test_power_basis_reproduces_the_bernstein_polynomial():
    """The centred power-form coefficients give the same trivariate polynomial as the Bernstein
    control values (float64, random offsets, random points in and outside the unit cube)."""
    from warpdeform.space.freeform import _power_basis

    rng = np.random.default_rng(8)
    offsets = rng.normal(size=(64, 3))
    coeffs = _power_basis() @ offsets
    c = rng.uniform(-0.5, 1.5, size=(50, 3))
    want = ref.evaluate(c, offsets.reshape(4, 4, 4, 3), "bernstein")[0]
    p = c - 0.5
    got = np.einsum(
        "na,nb,nc,abcd->nd",
        *(np.vander(p[:, a], 4, increasing=True) for a in range(3)),
        coeffs.reshape(4, 4, 4, 3),
    )
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_high_degree_bernstein_matches_oracle(device):
    rng = np.random.default_rng(4)
    lat = random_lattice(rng, (12, 3, 9), "bernstein")
    cp = displaced(rng, lat, 0.05)
    pts = inside_points(rng, lat, 200)
    got = FFD(lat, pts, device=device).deform(cp)
    want = ref.evaluate(ref.local_coordinates(pts, lat.origin, lat.axes), cp, "bernstein")[0]
    assert_close(got, want, point_tol(cp), "degree (11, 2, 8)")
    # the largest supported degree (the kernels' local basis vectors hold 32 values)
    import importlib

    ffd_module = importlib.import_module("warpdeform.space.freeform")
    kernels = importlib.import_module("warpdeform.kernels.space.ffd")

    assert kernels.MAX_BERNSTEIN_POINTS == ffd_module.MAX_BERNSTEIN_POINTS == 32
    lat = random_lattice(rng, (32, 2, 3), "bernstein")
    cp = displaced(rng, lat, 0.05)
    pts = inside_points(rng, lat, 100)
    normals = unit(rng.normal(size=pts.shape))
    got, got_n = FFD(lat, pts, device=device).deform(cp, normals=normals)
    c = ref.local_coordinates(pts, lat.origin, lat.axes)
    assert_close(got, ref.evaluate(c, cp, "bernstein")[0], point_tol(cp), "degree (31, 1, 2)")
    want_n = ref.transform_normals(ref.analytic_jacobian_inside(c, cp, lat.axes, "bernstein"), normals)
    assert_close(got_n, want_n, 2e-4, "degree (31, 1, 2) normals")


@pytest.mark.parametrize("basis", BASES)
def test_extrapolate_matches_oracle(device, basis):
    rng = np.random.default_rng(5)
    lat = random_lattice(rng, (6, 4, 5), basis)
    cp = displaced(rng, lat, 0.05)
    c = rng.uniform(-0.4, 1.4, size=(300, 3))
    pts = ref.to_world(c, lat.origin, lat.axes)
    normals = unit(rng.normal(size=pts.shape))
    got, got_n = FFD(lat, pts, outside="extrapolate", device=device).deform(cp, normals=normals)
    assert_close(
        got,
        ref.deform(pts, lat.origin, lat.axes, cp, basis, "extrapolate"),
        4 * point_tol(cp),
        "extrapolated",
    )
    J = ref.analytic_jacobian_inside(c, cp, lat.axes, basis)
    assert_close(got_n, ref.transform_normals(J, normals), 2e-4, "extrapolated normals")


# --------------------------------------------------------------------------- invariants
@pytest.mark.parametrize(
    "shape,basis",
    [((4, 4, 4), "bernstein"), ((2, 5, 3), "bernstein"), ((3, 8, 5), "bspline"), ((16, 16, 16), "bspline")],
)
@pytest.mark.parametrize("outside", ["keep", "extrapolate", "falloff"])
def test_identity_lattice_returns_input(device, shape, basis, outside):
    """Linear precision: the undeformed lattice maps every point to itself, inside and out.

    The kernels add the basis-weighted control-point *offsets* to the rest position (zero here),
    so on the device this checks the precomputed coordinates and the rest map; the basis' own
    linear precision is checked by the float64 sum over the rest control points below and, in
    the kernels, by the affine-map test (non-zero offsets)."""
    rng = np.random.default_rng(6)
    lat = random_lattice(rng, shape, basis)
    pts = ref.to_world(rng.uniform(-0.3, 1.3, size=(500, 3)), lat.origin, lat.axes)
    c = ref.local_coordinates(pts, lat.origin, lat.axes)
    assert_close(lat.evaluate(c), pts, 1e-8, "sum B B B P_rest (float64)")
    assert_close(
        ref.evaluate(c, lat.rest_control_points, basis)[0], pts, 1e-8, "oracle sum over rest lattice"
    )
    normals = unit(rng.normal(size=pts.shape))
    falloff = 0.5 if outside == "falloff" else 0.0
    got, got_n = FFD(lat, pts, outside=outside, falloff=falloff, device=device).deform(normals=normals)
    assert_close(got, pts, point_tol(pts) * 2, "identity lattice")
    assert_close(got_n, normals, 2e-5, "identity lattice normals")


@pytest.mark.parametrize("basis", BASES)
def test_affine_map_of_control_points(device, basis):
    """x' = A x + b on every control point moves every inside point by the same affine map and
    its normals by A^-T (the basis is a partition of unity with linear precision)."""
    rng = np.random.default_rng(7)
    lat = random_lattice(rng, (5, 4, 6), basis)
    A = np.eye(3) + 0.4 * rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    cp = lat.rest_control_points @ A.T + b
    pts = ref.to_world(rng.uniform(-0.5, 1.5, size=(400, 3)), lat.origin, lat.axes)
    normals = unit(rng.normal(size=pts.shape))
    ins = lat.contains(pts)
    got, got_n = FFD(lat, pts, device=device).deform(cp, normals=normals)
    assert_close(got[ins], pts[ins] @ A.T + b, point_tol(cp), "affine map, inside points")
    assert_close(got_n[ins], unit(normals[ins] @ np.linalg.inv(A)), 1e-4, "affine map, normals")
    np.testing.assert_array_equal(got[~ins], pts[~ins].astype(np.float32))  # "keep"
    # extrapolation carries the same affine map beyond the box
    got_x = FFD(lat, pts, outside="extrapolate", device=device).deform(cp)
    assert_close(got_x, pts @ A.T + b, 4 * point_tol(cp), "affine map, extrapolated")


@pytest.mark.parametrize("outside", ["keep", "extrapolate", "falloff"])
@pytest.mark.parametrize("basis", BASES)
def test_normals_match_finite_difference_jacobian(device, outside, basis):
    """The kernel's analytic Jacobian (seen through the normals it produces) against central
    differences of the float64 oracle deformation: inside, beyond the box, and in the falloff band."""
    rng = np.random.default_rng(8)
    lat = random_lattice(rng, (5, 4, 6), basis)
    cp = displaced(rng, lat, 0.08)
    size = float(np.linalg.norm(lat.axes, axis=1).mean())
    falloff = 0.6 * size if outside == "falloff" else 0.0
    pts = ref.to_world(rng.uniform(-0.3, 1.3, size=(100, 3)), lat.origin, lat.axes)
    normals = unit(rng.normal(size=pts.shape))
    got_p, got_n = FFD(lat, pts, outside=outside, falloff=falloff, device=device).deform(cp, normals=normals)

    def fn(x):
        return ref.deform(x, lat.origin, lat.axes, cp, basis, outside, falloff)

    J = ref.finite_difference_jacobian(fn, pts, 1e-5 * size)
    assert_close(got_n, ref.transform_normals(J, normals), 3e-4, f"normals vs finite differences ({outside})")
    assert_close(got_p, fn(pts), 4 * point_tol(cp), f"points ({outside})")
    if outside == "falloff":
        assert (~lat.contains(pts)).sum() > 30  # the band is really exercised


def test_oracle_jacobian_matches_finite_differences():
    """The oracle's own basis derivatives agree with finite differences (checks the checker)."""
    rng = np.random.default_rng(9)
    for basis in BASES:
        lat = random_lattice(rng, (6, 5, 4), basis)
        cp = displaced(rng, lat)
        c = rng.uniform(0.05, 0.95, size=(50, 3))
        pts = ref.to_world(c, lat.origin, lat.axes)
        J = ref.finite_difference_jacobian(
            lambda x: ref.deform(x, lat.origin, lat.axes, cp, basis), pts, 1e-6
        )
        assert_close(
            ref.analytic_jacobian_inside(c, cp, lat.axes, basis), J, 1e-6, f"oracle Jacobian ({basis})"
        )


# --------------------------------------------------------------------------- outside the box
def test_keep_leaves_outside_points_and_deforms_boundary_points(device):
    rng = np.random.default_rng(10)
    lat = random_lattice(rng)
    cp = displaced(rng, lat)
    # points exactly on the six faces (one coordinate 0 or 1), corners, and just outside
    c = rng.uniform(0.0, 1.0, size=(60, 3))
    c[np.arange(60), rng.integers(0, 3, 60)] = rng.integers(0, 2, 60)
    c[:8] = np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).reshape(3, -1).T
    on_boundary = ref.to_world(c, lat.origin, lat.axes)
    outside = ref.to_world(c + np.where(c == 1.0, 1e-6, np.where(c == 0.0, -1e-6, 0.0)), lat.origin, lat.axes)
    pts = np.vstack([on_boundary, outside[8:]])
    got = FFD(lat, pts, device=device).deform(cp)
    want_boundary = ref.evaluate(c, cp, "bernstein")[0]
    assert_close(got[:60], want_boundary, point_tol(cp), "boundary points are inside")
    np.testing.assert_array_equal(
        got[60:], pts[60:].astype(np.float32), err_msg="outside points must not move"
    )
    assert np.abs(got[:60] - on_boundary).max() > 0.05  # the boundary really moved


def test_falloff_nearest_point_is_euclidean(device):
    """The band uses the nearest point of the box in world distance (not clamped (s, t, u),
    which differs on a sheared lattice), and the smoothstep weight."""
    rng = np.random.default_rng(11)
    lat = random_lattice(rng)
    pts = ref.to_world(rng.uniform(-0.8, 1.8, size=(300, 3)), lat.origin, lat.axes)
    falloff = 0.8
    f = FFD(lat, pts, outside="falloff", falloff=falloff, device=device)
    coords = f.coordinates
    band = (coords[:, 3] > 0) & (coords[:, 3] < 1)
    assert band.sum() > 50
    want = np.array([ref.nearest_box_coordinates(p, lat.origin, lat.axes) for p in pts[band]])
    assert_close(coords[band, :3], want, 2e-6, "nearest box point")
    d = np.linalg.norm(pts[band] - ref.to_world(want, lat.origin, lat.axes), axis=1)
    assert_close(coords[band, 3], ref.smooth_falloff(d, falloff), 1e-6, "falloff weight")
    clamped = np.clip(ref.local_coordinates(pts[band], lat.origin, lat.axes), 0, 1)
    assert np.abs(clamped - want).max() > 0.05  # clamping would have been wrong here
    # points beyond the band are flagged at rest
    far = np.flatnonzero(coords[:, 3] == 0.0)
    assert len(far) > 10
    for p in pts[far]:
        xc = ref.to_world(ref.nearest_box_coordinates(p, lat.origin, lat.axes)[None], lat.origin, lat.axes)[0]
        assert np.linalg.norm(p - xc) >= falloff - 1e-9


@pytest.mark.parametrize("basis", BASES)
def test_falloff_matches_oracle(device, basis):
    rng = np.random.default_rng(12)
    lat = random_lattice(rng, (5, 6, 4), basis)
    cp = displaced(rng, lat)
    pts = ref.to_world(rng.uniform(-0.5, 1.5, size=(300, 3)), lat.origin, lat.axes)
    got = FFD(lat, pts, outside="falloff", falloff=0.7, device=device).deform(cp)
    want = ref.deform(pts, lat.origin, lat.axes, cp, basis, "falloff", 0.7)
    assert_close(got, want, point_tol(cp), "falloff")
    far = np.abs(want - pts).max(axis=1) == 0.0
    assert far.any()
    np.testing.assert_array_equal(got[far], pts[far].astype(np.float32))


def test_falloff_is_continuous_across_the_box(device):
    """Across the boundary and across the band's outer edge the deformation jumps by O(eps)
    with "falloff"; with "keep" the same probe sees the full displacement jump."""
    rng = np.random.default_rng(13)
    lat = random_lattice(rng)
    cp = displaced(rng, lat, 0.2)
    size = float(np.linalg.norm(lat.axes, axis=1).mean())
    falloff = 0.5 * size
    # boundary points on random faces and the outward face normal there
    c = rng.uniform(0.05, 0.95, size=(100, 3))
    axis = rng.integers(0, 3, 100)
    side = rng.integers(0, 2, 100)
    c[np.arange(100), axis] = side
    xb = ref.to_world(c, lat.origin, lat.axes)
    S, T, U = lat.axes
    face_normals = unit(np.stack([np.cross(T, U), np.cross(U, S), np.cross(S, T)])[axis])
    face_normals *= np.where(side == 1, 1.0, -1.0)[:, None] * np.sign(lat.volume)
    eps = 1e-4 * size
    probes = np.vstack([xb - eps * face_normals, xb + eps * face_normals])
    got = FFD(lat, probes, outside="falloff", falloff=falloff, device=device).deform(cp)
    jump = np.linalg.norm(got[:100] - got[100:], axis=1).max()
    assert jump < 50 * eps, f"falloff: jump {jump:.3g} across the boundary (2 eps = {2 * eps:.3g})"
    kept = FFD(lat, probes, device=device).deform(cp)
    keep_jump = np.linalg.norm(kept[:100] - kept[100:], axis=1).max()
    assert keep_jump > 1000 * eps, "the probe should see the discontinuity of outside='keep'"
    # the outer edge of the band: displacement fades to zero
    edge = xb + falloff * face_normals
    out = np.vstack([edge - eps * face_normals, edge + eps * face_normals])
    got = FFD(lat, out, outside="falloff", falloff=falloff, device=device).deform(cp)
    disp = np.linalg.norm(got - out, axis=1)
    assert disp.max() < 50 * eps, f"displacement {disp.max():.3g} at the band's outer edge"


# --------------------------------------------------------------------------- direct manipulation
@pytest.mark.parametrize("basis", BASES)
def test_fit_reaches_feasible_targets_with_minimal_norm(device, basis):
    rng = np.random.default_rng(14)
    lat = random_lattice(rng, (4, 5, 4), basis)
    pts = inside_points(rng, lat, 200)
    f = FFD(lat, pts, device=device)
    idx = rng.choice(len(pts), 12, replace=False)
    targets = pts[idx] + 0.1 * rng.normal(size=(12, 3))
    new = f.fit(idx, targets)
    got = f.deform(new)
    assert_close(got[idx], targets, point_tol(new), "dragged points")
    # minimal norm: the change equals the pseudo-inverse solution of the oracle basis matrix
    c = ref.local_coordinates(pts[idx], lat.origin, lat.axes)
    A = np.stack(
        [
            np.einsum(
                "i,j,k->ijk", *(ref.axis_basis(c[a : a + 1, q], lat.shape[q], basis)[0][0] for q in range(3))
            ).ravel()
            for a in range(12)
        ]
    )
    want = np.linalg.pinv(A) @ (targets - A @ lat.rest_control_points.reshape(-1, 3))
    assert_close((new - lat.rest_control_points).reshape(-1, 3), want, 1e-4, "minimal-norm change")
    assert (
        np.abs(lat.control_points - lat.rest_control_points).max() == 0.0
    )  # fit does not modify the lattice


def test_fit_free_subset_and_least_squares(device):
    rng = np.random.default_rng(15)
    lat = random_lattice(rng)
    pts = inside_points(rng, lat, 300)
    f = FFD(lat, pts, device=device)
    mask = np.zeros(lat.shape, dtype=bool)
    mask[1:3, 1:3, 1:3] = True  # the 8 inner control points only
    # feasible: 2 points, 8 free control points
    idx = np.array([3, 7])
    targets = pts[idx] + 0.05
    new = f.fit(idx, targets, free=mask)
    assert np.array_equal(new[~mask], lat.rest_control_points[~mask]), "non-free control points moved"
    assert_close(f.deform(new)[idx], targets, point_tol(new), "dragged with a free subset")
    # the same subset given as flat indices and as (i, j, k) triples
    np.testing.assert_allclose(f.fit(idx, targets, free=np.flatnonzero(mask.ravel())), new, atol=1e-12)
    np.testing.assert_allclose(f.fit(idx, targets, free=np.argwhere(mask)), new, atol=1e-12)
    # infeasible (40 targets, 8 unknowns per coordinate): least squares, normal equations hold
    idx = np.arange(40)
    targets = pts[idx] + 0.1 * rng.normal(size=(40, 3))
    new = f.fit(idx, targets, free=mask)
    A = lat.basis_matrix(f.coordinates[idx, :3].astype(np.float64)).toarray()
    r = targets - A @ new.reshape(-1, 3)
    A = A[:, mask.ravel()]
    assert np.abs(A.T @ r).max() < 1e-10, "least-squares normal equations A^T (A dP - r) = 0"
    assert np.abs(r).max() > 1e-3  # really infeasible


def test_fit_regularization_matches_closed_form(device):
    rng = np.random.default_rng(16)
    lat = random_lattice(rng)
    pts = inside_points(rng, lat, 100)
    f = FFD(lat, pts, device=device)
    idx = np.arange(6)
    targets = pts[idx] + 0.2
    lam = 0.05
    new = f.fit(idx, targets, regularization=lam)
    A = lat.basis_matrix(f.coordinates[idx, :3].astype(np.float64)).toarray()
    r = targets - A @ lat.rest_control_points.reshape(-1, 3)
    want = np.linalg.solve(A.T @ A + lam * np.eye(A.shape[1]), A.T @ r)
    assert_close((new - lat.rest_control_points).reshape(-1, 3), want, 1e-9, "Tikhonov solution")
    exact = f.fit(idx, targets)
    assert np.linalg.norm(new - lat.rest_control_points) < np.linalg.norm(exact - lat.rest_control_points)


def test_fit_from_current_control_points_and_band_points(device):
    """fit starts from the lattice's current control points, and can drag falloff-band points."""
    rng = np.random.default_rng(17)
    lat = random_lattice(rng)
    lat.control_points = displaced(rng, lat, 0.05)
    start = lat.control_points.copy()
    pts = ref.to_world(rng.uniform(-0.2, 1.2, size=(200, 3)), lat.origin, lat.axes)
    f = FFD(lat, pts, outside="falloff", falloff=1.0, device=device)
    band = np.flatnonzero((f.coordinates[:, 3] > 0.2) & (f.coordinates[:, 3] < 0.9))[:3]
    inner = np.flatnonzero(f.coordinates[:, 3] == 1.0)[:3]
    idx = np.concatenate([band, inner])
    targets = f.deform()[idx] + 0.05 * rng.normal(size=(len(idx), 3))
    new = f.fit(idx, targets)
    assert_close(f.deform(new)[idx], targets, 2 * point_tol(new), "band and inside points dragged")
    assert np.abs(new - start).max() < 1.0
    np.testing.assert_array_equal(lat.control_points, start)


# --------------------------------------------------------------------------- device and API
def test_out_arrays_stay_on_device(device):
    rng = np.random.default_rng(18)
    lat = random_lattice(rng)
    cp = displaced(rng, lat)
    pts = inside_points(rng, lat, 50)
    normals = unit(rng.normal(size=pts.shape))
    f = FFD(lat, pts, device=device)
    want_p, want_n = f.deform(cp, normals=normals)
    out = wp.empty(50, dtype=wp.vec3, device=device)
    out_n = wp.empty(50, dtype=wp.vec3, device=device)
    cp_dev = wp.array(cp.reshape(-1, 3), dtype=wp.vec3, device=device)
    n_dev = wp.array(normals, dtype=wp.vec3, device=device)
    p, n = f.deform(cp_dev, normals=n_dev, out=out, out_normals=out_n)
    assert p is out and n is out_n
    assert_close(out.numpy(), want_p, 1e-6, "points through out=")
    assert_close(out_n.numpy(), want_n, 1e-6, "normals through out_normals=")
    assert f.deform(cp_dev, out=out) is out
    assert isinstance(f.deform(cp), np.ndarray)
    # rest points given as a wp.array
    g = FFD(lat, wp.array(pts, dtype=wp.vec3, device=device), device=device)
    assert_close(g.deform(cp), want_p, point_tol(cp), "wp.array rest points")


def test_per_frame_deform_allocates_no_device_memory(device, monkeypatch):
    rng = np.random.default_rng(19)
    lat = random_lattice(rng)
    pts = inside_points(rng, lat, 50)
    normals = unit(rng.normal(size=pts.shape))
    f = FFD(lat, pts, device=device)
    f.deform(normals=normals)  # first call with normals allocates the normal buffers
    out = wp.empty(50, dtype=wp.vec3, device=device)

    compute = wp.get_device(device)

    def guarded(name):
        real = getattr(wp, name)

        def allocate(*args, **kwargs):
            # the host copy behind a numpy result (`.numpy()` of a CUDA array) is allowed
            target = kwargs.get("device")
            if compute.is_cuda and target is not None and wp.get_device(target).is_cpu:
                return real(*args, **kwargs)
            raise AssertionError(f"deform allocated a device array (wp.{name})")

        return allocate

    for name in ("empty", "zeros", "clone", "empty_like", "zeros_like", "full"):
        monkeypatch.setattr(wp, name, guarded(name))
    for _ in range(3):
        lat.control_points[1, 1, 1] += 0.01
        f.deform(out=out)
        f.deform(normals=normals)


def test_one_off_ffd_matches_class(device):
    rng = np.random.default_rng(20)
    lat = random_lattice(rng)
    cp = displaced(rng, lat)
    pts = ref.to_world(rng.uniform(-0.2, 1.2, size=(80, 3)), lat.origin, lat.axes)
    normals = unit(rng.normal(size=pts.shape))
    a = ffd(pts, lat, cp, outside="falloff", falloff=0.3, device=device)
    b = FFD(lat, pts, outside="falloff", falloff=0.3, device=device).deform(cp)
    np.testing.assert_array_equal(a, b)
    p, n = ffd(pts, lat, cp, normals=normals, device=device)
    assert p.shape == n.shape == (80, 3)
    lat.control_points = cp  # the lattice's current control points are the default
    np.testing.assert_array_equal(ffd(pts, lat, device=device), FFD(lat, pts, device=device).deform(cp))


def test_lattice_around_encloses_points():
    rng = np.random.default_rng(21)
    pts = rng.normal(size=(100, 3)) * [1.0, 3.0, 0.5]
    lat = Lattice.around(pts, (3, 4, 5), padding=0.1, basis="bspline")
    assert lat.contains(pts).all() and lat.shape == (3, 4, 5) and lat.basis == "bspline"
    c = lat.local_coordinates(pts)
    assert c.min() > 0.0 and c.max() < 1.0
    extent = pts.max(0) - pts.min(0)
    np.testing.assert_allclose(np.diag(lat.axes), extent + 0.2 * extent.max())
    flat = np.c_[pts[:, :2], np.zeros(100)]  # a plane still gets a box
    assert Lattice.around(flat).contains(flat).all()


# --------------------------------------------------------------------------- real meshes
@pytest.mark.parametrize(
    "name,shape,basis",
    [("libigl/bunny.off", (4, 4, 4), "bernstein"), ("libigl/decimated-knight.off", (7, 6, 5), "bspline")],
)
def test_real_mesh(assets, device, name, shape, basis):
    from warpdeform import Mesh

    mesh = Mesh.load(assets / "meshes" / name)
    v = mesh.vertices
    lat = Lattice.around(v, shape, basis=basis)
    rng = np.random.default_rng(22)
    normals = mesh.vertex_normals(device=device)
    f = FFD(lat, v, device=device)
    p, n = f.deform(normals=normals)
    assert_close(p, v, point_tol(v), f"{name}: identity")
    cp = displaced(rng, lat, 0.08)
    p, n = f.deform(cp, normals=normals)
    c = ref.local_coordinates(v, lat.origin, lat.axes)
    assert_close(p, ref.evaluate(c, cp, basis)[0], point_tol(cp), f"{name}: deformed points")
    want_n = ref.transform_normals(ref.analytic_jacobian_inside(c, cp, lat.axes, basis), normals)
    assert_close(n, want_n, 2e-4, f"{name}: deformed normals")
    # a drag through fit moves the chosen vertices where asked
    idx = rng.choice(len(v), 5, replace=False)
    targets = p[idx] + 0.02 * mesh.diagonal * rng.normal(size=(5, 3))
    new = f.fit(idx, targets, control_points=cp)
    assert_close(f.deform(new)[idx], targets, point_tol(new), f"{name}: fit")


# --------------------------------------------------------------------------- bad input
def test_bad_lattices():
    with pytest.raises(ValueError, match="axes are degenerate"):
        Lattice([0, 0, 0], [[1, 0, 0], [0, 1, 0], [1, 1, 0]])
    with pytest.raises(ValueError, match="axes are degenerate"):
        Lattice([0, 0, 0], [[1, 0, 0], [0, 1, 0], [0.5, 0.5, 1e-10]])  # near-zero volume
    with pytest.raises(ValueError, match="axes row T is a zero vector"):
        Lattice([0, 0, 0], [[1, 0, 0], [0, 0, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match=r"shape\[1\] must be at least 2"):
        Lattice([0, 0, 0], np.eye(3), (4, 1, 4))
    with pytest.raises(ValueError, match="shape must have 3 entries"):
        Lattice([0, 0, 0], np.eye(3), (4, 4))
    with pytest.raises(TypeError, match=r"shape\[0\] must be an integer"):
        Lattice([0, 0, 0], np.eye(3), (4.0, 4, 4))
    with pytest.raises(ValueError, match="at most 32 control points per axis"):
        Lattice([0, 0, 0], np.eye(3), (40, 4, 4))
    Lattice([0, 0, 0], np.eye(3), (40, 4, 4), basis="bspline")  # fine with B-splines
    with pytest.raises(ValueError, match="basis must be one of"):
        Lattice([0, 0, 0], np.eye(3), basis="nurbs")
    with pytest.raises(ValueError, match=r"axes must have shape \(3, 3\)"):
        Lattice([0, 0, 0], np.eye(2))
    with pytest.raises(ValueError, match="origin contains a non-finite value"):
        Lattice([0, np.nan, 0], np.eye(3))
    with pytest.raises(ValueError, match="points all coincide"):
        Lattice.around(np.ones((5, 3)))
    with pytest.raises(ValueError, match="points are flat along z"):
        Lattice.around(np.c_[np.random.default_rng(0).normal(size=(5, 2)), np.zeros(5)], padding=0.0)


def test_bad_control_points(device):
    lat = Lattice([0, 0, 0], np.eye(3))
    pts = np.random.default_rng(23).uniform(size=(10, 3))
    f = FFD(lat, pts, device=device)
    bad = lat.rest_control_points.copy()
    bad[1, 2, 3, 0] = np.inf
    with pytest.raises(ValueError, match="control_points contains a non-finite value"):
        f.deform(bad)
    with pytest.raises(ValueError, match="control_points contains a non-finite value"):
        lat.control_points = bad
    lat.control_points[0, 0, 0, 1] = np.nan  # edited in place: caught at the next deform
    with pytest.raises(ValueError, match="lattice.control_points contains a non-finite value"):
        f.deform()
    lat.reset()
    with pytest.raises(ValueError, match=r"control_points must have shape \(4, 4, 4, 3\)"):
        f.deform(np.zeros((4, 4, 3, 3)))
    with pytest.raises(ValueError, match=r"control_points as a wp.array must have shape \(64,\)"):
        f.deform(wp.zeros(63, dtype=wp.vec3, device=device))
    with pytest.raises(TypeError, match="control_points as a wp.array must have dtype"):
        f.deform(wp.zeros(64, dtype=wp.vec4, device=device))


def test_bad_deformer_arguments(device):
    lat = Lattice([0, 0, 0], np.eye(3))
    pts = np.random.default_rng(24).uniform(size=(10, 3))
    with pytest.raises(TypeError, match="lattice must be a warpdeform.Lattice"):
        FFD("lattice", pts)
    with pytest.raises(ValueError, match=r"points must have shape \(n, 3\)"):
        FFD(lat, pts[:, :2])
    with pytest.raises(ValueError, match="points contains a non-finite value"):
        FFD(lat, np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="outside must be one of"):
        FFD(lat, pts, outside="clamp")
    with pytest.raises(ValueError, match="falloff must be positive with outside='falloff'"):
        FFD(lat, pts, outside="falloff")
    with pytest.raises(ValueError, match="is only used with outside='falloff'"):
        FFD(lat, pts, falloff=0.5)
    f = FFD(lat, pts, device=device)
    with pytest.raises(ValueError, match=r"normals must have shape \(10, 3\)"):
        f.deform(normals=np.ones((9, 3)))
    with pytest.raises(ValueError, match=r"out must have shape \(10,\)"):
        f.deform(out=wp.empty(9, dtype=wp.vec3, device=device))
    with pytest.raises(TypeError, match="out must have dtype"):
        f.deform(out=wp.empty(10, dtype=wp.vec4, device=device))
    with pytest.raises(ValueError, match="out_normals was given without normals"):
        f.deform(out_normals=wp.empty(10, dtype=wp.vec3, device=device))


def test_bad_fit_arguments(device):
    lat = Lattice([0, 0, 0], np.eye(3))
    pts = np.random.default_rng(25).uniform(size=(10, 3))
    f = FFD(lat, pts, device=device)
    with pytest.raises(ValueError, match="indices contains 10, but the FFD has 10 points"):
        f.fit([10], [[0, 0, 0]])
    with pytest.raises(ValueError, match="indices contains -1"):
        f.fit([-1], [[0, 0, 0]])
    with pytest.raises(ValueError, match="indices is empty"):
        f.fit(np.zeros(0, dtype=int), np.zeros((0, 3)))
    with pytest.raises(TypeError, match="indices must be an integer array"):
        f.fit([1.0], [[0, 0, 0]])
    with pytest.raises(ValueError, match=r"targets must have shape \(2, 3\)"):
        f.fit([1, 2], [[0, 0, 0]])
    with pytest.raises(ValueError, match="targets contains a non-finite value"):
        f.fit([1], [[0, np.nan, 0]])
    with pytest.raises(ValueError, match="regularization must be non-negative"):
        f.fit([1], [[0, 0, 0]], regularization=-1.0)
    with pytest.raises(ValueError, match="free selects no control points"):
        f.fit([1], [[0, 0, 0]], free=np.zeros((4, 4, 4), dtype=bool))
    with pytest.raises(ValueError, match=r"free as a bool mask must have shape \(4, 4, 4\)"):
        f.fit([1], [[0, 0, 0]], free=np.ones((4, 4), dtype=bool))
    with pytest.raises(ValueError, match="free contains 64, but the lattice has 64 control points"):
        f.fit([1], [[0, 0, 0]], free=[64])
    with pytest.raises(ValueError, match="free contains index 4 on axis 2"):
        f.fit([1], [[0, 0, 0]], free=[[0, 0, 4]])


# --------------------------------------------------------------------------- demo scene
def test_demo_scene_writes_a_point_cache(tmp_path):
    from warpdeform.demos import ffd as scene
    from warpdeform.usd import read_point_cache

    path = tmp_path / "ffd.usdc"
    summary = scene.run(str(path), device="cpu", frames=3, progress=False)
    cache = read_point_cache(path)
    assert cache.points.shape == (3, summary["vertices"], 3) and cache.normals is not None
    assert np.isfinite(cache.points).all() and np.isfinite(cache.normals).all()
    np.testing.assert_allclose(np.linalg.norm(cache.normals, axis=2), 1.0, atol=1e-4)
    assert summary["frames"] == 3 and summary["max_displacement"] > 0.05


# --------------------------------------------------------------------------- review regressions
def test_degenerate_check_is_scale_invariant():
    """The relative-volume test neither divides by an underflowed product (tiny lattices raised
    ZeroDivisionError) nor compares a NaN (huge near-flat lattices passed as valid)."""
    flat = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 1.0, 1e-12]])
    for scale in (1e-110, 1.0, 1e150):
        with pytest.raises(ValueError, match="axes are degenerate"):
            Lattice([0, 0, 0], scale * flat)
        lat = Lattice([0, 0, 0], scale * np.eye(3))  # a valid cube at any scale
        assert lat.shape == (4, 4, 4)


def test_float32_range_is_refused_not_inf(device):
    """The kernels run in float32: geometry or displacements beyond its range raise a ValueError
    instead of returning inf/NaN."""
    with pytest.raises(ValueError, match="points has a coordinate of magnitude 5e\\+38"):
        FFD(Lattice([0, 0, 0], 1e39 * np.eye(3)), np.full((3, 3), 5e38), device=device)
    with pytest.raises(ValueError, match="lattice origin .* outside the float32 range"):
        FFD(Lattice([0, 0, 0], 1e-35 * np.eye(3)), np.zeros((3, 3)), device=device)
    lat = Lattice([0, 0, 0], np.eye(3))
    f = FFD(lat, np.full((3, 3), 0.5), device=device)
    cp = lat.rest_control_points.copy()
    cp[1, 1, 1] = 1e39
    with pytest.raises(ValueError, match="control_points are displaced by up to 1e\\+39"):
        f.deform(cp)
    cp[1, 1, 1] = 0.4
    assert np.isfinite(f.deform(cp)).all()


@pytest.mark.parametrize(
    "shape,basis,c",
    [((32, 2, 2), "bernstein", 10.0), ((4, 4, 4), "bernstein", 1e13), ((8, 4, 4), "bspline", 3e9)],
)
def test_extrapolate_far_outside_raises_instead_of_nan(device, shape, basis, c):
    """Far outside the box the extrapolated polynomials overflow float32 (the identity lattice
    returned NaN: inf * 0 offsets); such points are refused, nearer ones still extrapolate."""
    lat = Lattice([0, 0, 0], np.eye(3), shape, basis=basis)
    pts = np.array([[0.5, 0.5, 0.5], [c, 0.5, 0.5]])
    with pytest.raises(
        ValueError, match=r"points\[1\] lies at lattice coordinates .* too far outside the box"
    ):
        FFD(lat, pts, outside="extrapolate", device=device)
    FFD(lat, pts, device=device)  # "keep" and "falloff" never evaluate there
    near = np.array([[1.2, 0.5, 0.5], [-0.2, 0.5, 0.5]])
    np.testing.assert_allclose(FFD(lat, near, outside="extrapolate", device=device).deform(), near, atol=1e-5)


def test_fit_many_points_stays_small_and_reaches_targets(device):
    """Many dragged points clustered away from some control points make the system
    ill-conditioned; the float32 round-off of the rest positions then must not blow up into
    huge cancelling control-point changes (a 0.01 translation gave |dP| ~ 183 and kernel errors
    ~ 2e-6 before the truncated pseudo-inverse)."""
    rng = np.random.default_rng(26)
    lat = Lattice([0, 0, 0], np.eye(3), (6, 6, 6))
    pts = lat.world(rng.uniform(0.3, 0.7, size=(400, 3)))
    f = FFD(lat, pts, device=device)
    new = f.fit(np.arange(400), pts + 0.01)
    change = np.abs(new - lat.rest_control_points).max()
    assert change < 0.05, f"control points moved by {change:.3g} for a 0.01 translation"
    assert_close(f.deform(new), pts + 0.01, 3e-7, "400 dragged points")


def test_out_aliasing_normals_is_refused(device):
    """out= sharing memory with the normals (input or output) silently returned normals as the
    points; normals may still be transformed in place (out_normals is normals)."""
    rng = np.random.default_rng(27)
    lat = random_lattice(rng)
    cp = displaced(rng, lat)
    pts = inside_points(rng, lat, 20)
    normals = unit(rng.normal(size=pts.shape))
    f = FFD(lat, pts, device=device)
    want_p, want_n = f.deform(cp, normals=normals)
    a = wp.array(normals, dtype=wp.vec3, device=device)
    o = wp.empty(20, dtype=wp.vec3, device=device)
    with pytest.raises(ValueError, match="out must be a different wp.array from normals and out_normals"):
        f.deform(cp, normals=a, out=o, out_normals=o)
    with pytest.raises(ValueError, match="out must be a different wp.array from normals"):
        f.deform(cp, normals=a, out=a)
    view = wp.array(ptr=a.ptr, shape=a.shape, dtype=wp.vec3, device=a.device)  # the same memory
    with pytest.raises(ValueError, match="out must be a different wp.array from normals"):
        f.deform(cp, normals=a, out=view)
    p, n = f.deform(cp, normals=a, out=o, out_normals=a)  # in place
    assert n is a
    assert_close(o.numpy(), want_p, 1e-6, "points")
    assert_close(a.numpy(), want_n, 1e-6, "normals transformed in place")


def test_cuda_block_layouts_by_kind_of_control_points():
    """The default layouts (no GPU needed to choose them): on CUDA columns of 4 points a thread
    for coefficients by value and from the device; on the CPU 8 consecutive rows."""
    rng = np.random.default_rng(5)
    lat = random_lattice(rng)
    f = FFD(lat, rng.uniform(0.0, 1.0, size=(16, 3)), device="cpu")
    assert f._block_lanes(param=True) == ("rows", 8) and f._block_lanes(param=False) == ("rows", 8)

    class FakeCuda:
        is_cuda, is_cpu = True, False

    f.device = FakeCuda()
    assert f._block_lanes(param=True) == ("columns", 4)
    assert f._block_lanes(param=False) == ("columns", 4)
