"""Shared ``@wp.func`` math used by several feature modules: rotation fits."""

import warp as wp


@wp.func
def max_abs_entry(A: wp.mat33) -> float:
    """Largest absolute entry of ``A`` (used to scale a matrix before a float32 factorization)."""
    s = 0.0
    for i in range(3):
        for j in range(3):
            s = wp.max(s, wp.abs(A[i, j]))
    return s


@wp.func
def rotation_from_covariance(A: wp.mat33) -> wp.mat33:
    """Closest rotation to ``A`` (its polar factor with the reflection removed).

    Uses Warp's SVD ``A = U diag(sigma) V^T`` with det(U) = det(V) = +1 and the sign of det(A)
    carried by sigma[2], so ``U V^T`` is already a proper rotation (det = +1). ``A`` is scaled
    by its largest entry first so the float32 Jacobi sweeps see a well-scaled matrix.
    """
    s = max_abs_entry(A)
    if s == 0.0:
        return wp.identity(n=3, dtype=float)
    U = wp.mat33()
    sigma = wp.vec3()
    V = wp.mat33()
    wp.svd3(A * (1.0 / s), U, sigma, V)
    return U * wp.transpose(V)


@wp.func
def polar_rotation_svd(B: wp.mat33) -> wp.mat33:
    """SVD route for (nearly) singular ``B``: Warp's float32 ``svd3`` (fixed Jacobi sweeps, off by
    up to ~4e-2 when two singular values are close), redone in float64 when ``R^T B`` is not
    symmetric to 1e-5 (it is for the exact factor)."""
    R = rotation_from_covariance(B)
    X = wp.transpose(R) * B
    asym = wp.max(wp.max(wp.abs(X[0, 1] - X[1, 0]), wp.abs(X[0, 2] - X[2, 0])), wp.abs(X[1, 2] - X[2, 1]))
    if asym <= 1.0e-5:
        return R
    U = wp.mat33d()
    sigma = wp.vec3d()
    V = wp.mat33d()
    wp.svd3(wp.mat33d(B), U, sigma, V)
    return wp.mat33(U * wp.transpose(V))


POLAR_ITERATIONS = 12
"""Most Newton steps of the polar rotations (3 to 6 are typical)."""


@wp.func
def cofactor(X: wp.mat33) -> wp.mat33:
    """``cof(X) = det(X) X^-T``: its columns are the cross products of ``X``'s columns (finite for
    singular ``X``). With ``X = U diag(s) V^T`` (``U``, ``V`` rotations), ``cof(X) = U diag(s1 s2,
    s0 s2, s0 s1) V^T``: the same singular vectors."""
    c0 = wp.vec3(X[0, 0], X[1, 0], X[2, 0])
    c1 = wp.vec3(X[0, 1], X[1, 1], X[2, 1])
    c2 = wp.vec3(X[0, 2], X[1, 2], X[2, 2])
    r0 = wp.cross(c1, c2)
    r1 = wp.cross(c2, c0)
    r2 = wp.cross(c0, c1)
    return wp.mat33(r0[0], r1[0], r2[0], r0[1], r1[1], r2[1], r0[2], r1[2], r2[2])


def newton_polar_rotation(scaled: bool, tol: float):
    """A ``@wp.func`` ``(A: mat33) -> mat33``: the rotation ``R`` maximizing ``tr(R^T A)``, ``U V^T``
    for the SVD ``A = U diag(s) V^T`` with ``det U = det V = 1`` and the sign of ``det A`` on
    ``s2`` (the rotation of the polar decomposition, a reflection removed by flipping the axis of
    the smallest singular value), by Newton's iteration.

    ``A`` is scaled by its largest entry (``s0`` is then between 1 and 3) and replaced by
    ``X = A + cof(A)``, whose singular vectors are ``A``'s and whose singular values
    ``(s0 + s1 s2, s1 + s0 s2, s2 + s0 s1)`` are all positive when ``|s2| < s1 / s0``: flat
    inputs (``s2 = 0``: a planar one-ring or cluster) and mild reflections (``s2 < 0``) get a
    well-conditioned matrix with the same answer, and the spread of the singular values shrinks.
    ``X`` is scaled to singular values of root-mean-square 1, then ``X <- (X + X^-T) / 2``
    (``X^-T = cof(X) / det X``), with ``scaled`` Higham's Frobenius scaling
    ``X <- (z X + X^-T / z) / 2``, ``z = (|X^-1|_F / |X|_F)^(1/2)`` (fewer steps when the singular
    values spread far; each step costs more), until the squared Frobenius norm of a step is below
    ``tol``. Newton converges quadratically and, unlike float32 Jacobi SVD, stays accurate when
    singular values are close (the usual case: a cell or cluster near its rest shape). When
    ``det X <= 1e-6`` (an inverted input whose two smallest singular values are close: the
    rotation is ill-determined) :func:`polar_rotation_svd` decides.

    ``scaled`` and ``tol`` are compile-time constants of the returned function.
    """

    @wp.func
    def polar(A: wp.mat33) -> wp.mat33:
        s = max_abs_entry(A)
        if s == 0.0:
            return wp.identity(n=3, dtype=float)
        B = A * (1.0 / s)
        X = B + cofactor(B)
        if wp.determinant(X) <= 1.0e-6:
            return polar_rotation_svd(B)
        X = X * wp.sqrt(3.0 / wp.ddot(X, X))  # singular values of root-mean-square 1
        for _it in range(POLAR_ITERATIONS):
            C = cofactor(X)
            Y = C * (1.0 / (C[0, 0] * X[0, 0] + C[1, 0] * X[1, 0] + C[2, 0] * X[2, 0]))  # X^-T
            D = 0.5 * (Y - X)
            if wp.static(scaled):
                z = wp.sqrt(wp.sqrt(wp.ddot(Y, Y) / wp.ddot(X, X)))
                D = 0.5 * (z * X + (1.0 / z) * Y) - X
            X = X + D
            if wp.ddot(D, D) < tol:
                break
        return X

    return polar


polar_rotation = newton_polar_rotation(True, 1.0e-12)
"""The closest rotation to float32 round-off (:func:`newton_polar_rotation` with Frobenius scaling:
the clusters and frames of shape matching and skinning decomposition, whose fits may be far from
rotations)."""
