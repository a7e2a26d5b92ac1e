"""The compiled symmetric 3x3 eigen-solver shared by the curvature kernels, and the curvature
(surface variation) and oriented normals from its eigenvalues (:func:`_finish`).

Called, not inlined, by the kernels: inlining it into each parallel kernel
made the first (compiling) run after installation 2.5 times longer (10.2 s ->
4.2 s for the k-NN kernel) and the warm runs no faster.
"""

from __future__ import annotations

import numba
import numpy as np

from ._first_run import use_peer
from .eig3_limits import CLOSED_FORM_GAP, JACOBI_SWEEPS
from .moments_numpy import pca_visit_numpy

#: A neighbourhood whose middle eigenvalue is at most this fraction of the
#: largest is collinear (or has fewer than 3 distinct points): no plane and no
#: curvature can be fitted to it, and it gets NaN.
COLLINEAR_RTOL = 1e-10


@numba.njit(cache=True, inline="always")
def _rotation(app, aqq, apq, arp, arq):  # pragma: no cover - compiled
    """One Jacobi rotation zeroing ``a[p, q]`` (``apq``, nonzero) of a symmetric 3x3 ``a``:
    the new ``a[p, p]``, ``a[q, q]``, ``a[r, p]``, ``a[r, q]`` (``r`` the third index) and the
    rotation's cosine and sine."""
    theta = (aqq - app) / (2.0 * apq)
    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
    if theta < 0.0:
        t = -t
    c = 1.0 / np.sqrt(t * t + 1.0)
    s = t * c
    return app - t * apq, aqq + t * apq, c * arp - s * arq, s * arp + c * arq, c, s


@numba.njit(cache=True)
def _jacobi(a, v, evals, normals, i):  # pragma: no cover - compiled
    """Cyclic Jacobi: eigenvalues and eigenvectors to full float64 accuracy,
    also for clustered eigenvalues, of the symmetric 3x3 ``a`` (read, not changed; ``v``
    unused).

    The matrix and the rotations' product are scalars, not 3x3 arrays: the same
    arithmetic in the same order as the array form it replaces (rotations of the
    pairs (0, 1), (0, 2), (1, 2) each sweep, the eigenvector matrix's columns
    ``p`` and ``q`` rotated after each), so the same bits, and a kernel numba
    compiles in a third of the time (each array element access was typed and
    lowered apart: 1.9 s of a first run).
    """
    a00, a01, a02, a11, a12, a22 = a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2]
    v00, v01, v02 = 1.0, 0.0, 0.0
    v10, v11, v12 = 0.0, 1.0, 0.0
    v20, v21, v22 = 0.0, 0.0, 1.0
    scale = abs(a00) + abs(a11) + abs(a22)
    for _ in range(JACOBI_SWEEPS):
        off = a01 * a01 + a02 * a02 + a12 * a12
        if off <= (1e-18 * scale) ** 2:
            break
        if a01 != 0.0:  # (p, q) = (0, 1), r = 2
            a00, a11, a02, a12, c, s = _rotation(a00, a11, a01, a02, a12)
            a01 = 0.0
            v00, v01 = c * v00 - s * v01, s * v00 + c * v01
            v10, v11 = c * v10 - s * v11, s * v10 + c * v11
            v20, v21 = c * v20 - s * v21, s * v20 + c * v21
        if a02 != 0.0:  # (0, 2), r = 1
            a00, a22, a01, a12, c, s = _rotation(a00, a22, a02, a01, a12)
            a02 = 0.0
            v00, v02 = c * v00 - s * v02, s * v00 + c * v02
            v10, v12 = c * v10 - s * v12, s * v10 + c * v12
            v20, v22 = c * v20 - s * v22, s * v20 + c * v22
        if a12 != 0.0:  # (1, 2), r = 0
            a11, a22, a01, a02, c, s = _rotation(a11, a22, a12, a01, a02)
            a12 = 0.0
            v01, v02 = c * v01 - s * v02, s * v01 + c * v02
            v11, v12 = c * v11 - s * v12, s * v11 + c * v12
            v21, v22 = c * v21 - s * v22, s * v21 + c * v22
    # ascending diagonal, ties kept in index order (the array form's three compare-swaps)
    d0, d1, d2 = a00, a11, a22
    i0, i1, i2 = 0, 1, 2
    if d0 > d1:
        i0, i1, d0, d1 = i1, i0, d1, d0
    if d1 > d2:
        i1, i2, d1, d2 = i2, i1, d2, d1
    if d0 > d1:
        i0, i1, d0, d1 = i1, i0, d1, d0
    evals[i, 0] = max(d0, 0.0)  # round-off can push lambda_0 a hair below 0
    evals[i, 1] = max(d1, 0.0)
    evals[i, 2] = max(d2, 0.0)
    if i0 == 0:
        nx, ny, nz = v00, v10, v20
    elif i0 == 1:
        nx, ny, nz = v01, v11, v21
    else:
        nx, ny, nz = v02, v12, v22
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    normals[i, 0] = nx / norm
    normals[i, 1] = ny / norm
    normals[i, 2] = nz / norm


@numba.njit(cache=True)
def eig3(a, v, evals, normals, i):  # pragma: no cover - compiled
    """Eigenvalues (ascending, into ``evals[i]``) and the unit eigenvector of the
    smallest (into ``normals[i]``) of the symmetric 3x3 ``a``, which may be destroyed.

    Closed form first (the trigonometric solution of the characteristic
    cubic, Smith 1961; the eigenvector as the largest cross product of two
    rows of :math:`A - \\lambda_0 I`), as in Kopp's hybrid solver. The arccos
    makes the error grow as :math:`\\sqrt{\\epsilon}` when two eigenvalues
    close up, so there (gaps below ``CLOSED_FORM_GAP`` of the spread) and for
    diagonal matrices it falls back to Jacobi; either way the result agrees
    with LAPACK's ``eigh`` to about 1e-15 relative to the trace.

    References: Smith, O. K.: Eigenvalues of a symmetric 3 x 3 matrix.
    Commun. ACM 4 (1961) 168. :doi:`10.1145/355578.366316`; Kopp, J.:
    Efficient numerical diagonalization of hermitian 3x3 matrices. Int. J.
    Mod. Phys. C 19 (2008) 523-548. :doi:`10.1142/S0129183108012303`
    """
    a00, a01, a02 = a[0, 0], a[0, 1], a[0, 2]
    a11, a12, a22 = a[1, 1], a[1, 2], a[2, 2]
    off = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off
    if off == 0.0 or p2 == 0.0:
        _jacobi(a, v, evals, normals, i)
        return
    p = np.sqrt(p2 / 6.0)
    det = (
        b00 * (b11 * b22 - a12 * a12)
        - a01 * (a01 * b22 - a12 * a02)
        + a02 * (a01 * a12 - b11 * a02)
    )
    r = det / (2.0 * p * p * p)
    r = min(1.0, max(-1.0, r))
    phi = np.arccos(r) / 3.0
    l2 = q + 2.0 * p * np.cos(phi)
    l0 = q + 2.0 * p * np.cos(phi + 2.0943951023931957)  # 2 pi / 3
    l1 = 3.0 * q - l0 - l2
    if l1 - l0 < CLOSED_FORM_GAP * p or l2 - l1 < CLOSED_FORM_GAP * p:
        _jacobi(a, v, evals, normals, i)
        return
    # eigenvector of l0: orthogonal to the rows of A - l0 I
    m00, m11, m22 = a00 - l0, a11 - l0, a22 - l0
    x0 = a01 * a12 - a02 * m11
    x1 = a02 * a01 - m00 * a12
    x2 = m00 * m11 - a01 * a01
    y0 = a01 * m22 - a02 * a12
    y1 = a02 * a02 - m00 * m22
    y2 = m00 * a12 - a01 * a02
    z0 = m11 * m22 - a12 * a12
    z1 = a12 * a02 - a01 * m22
    z2 = a01 * a12 - m11 * a02
    nx2 = x0 * x0 + x1 * x1 + x2 * x2
    ny2 = y0 * y0 + y1 * y1 + y2 * y2
    nz2 = z0 * z0 + z1 * z1 + z2 * z2
    if nx2 >= ny2 and nx2 >= nz2:
        e0, e1, e2, norm = x0, x1, x2, np.sqrt(nx2)
    elif ny2 >= nz2:
        e0, e1, e2, norm = y0, y1, y2, np.sqrt(ny2)
    else:
        e0, e1, e2, norm = z0, z1, z2, np.sqrt(nz2)
    evals[i, 0] = max(l0, 0.0)
    evals[i, 1] = max(l1, 0.0)
    evals[i, 2] = max(l2, 0.0)
    normals[i, 0] = e0 / norm
    normals[i, 1] = e1 / norm
    normals[i, 2] = e2 / norm


#: Second-moment sums (sxx, sxy, sxz, syy, syz, szz) of no point yet.
NO_MOMENTS = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@numba.njit(cache=True, inline="always")
def add_centred(s, points, q, mx, my, mz):  # pragma: no cover - compiled
    """The second-moment sums ``s`` plus point ``points[q]`` centred on (mx, my, mz).

    The second pass of every centred covariance here (gathered rows, image
    windows, radius balls), so all of them sum in the same order.
    """
    dx = points[q, 0] - mx
    dy = points[q, 1] - my
    dz = points[q, 2] - mz
    return (
        s[0] + dx * dx,
        s[1] + dx * dy,
        s[2] + dx * dz,
        s[3] + dy * dy,
        s[4] + dy * dz,
        s[5] + dz * dz,
    )


@numba.njit(cache=True, inline="always")
def eig3_moments(
    sxx, sxy, sxz, syy, syz, szz, m, a, v, evals, normals, i
):  # pragma: no cover - compiled
    """:func:`eig3` of the covariance whose centred second moments (sums) over ``m`` points are given."""
    a[0, 0], a[0, 1], a[0, 2] = sxx / m, sxy / m, sxz / m
    a[1, 0], a[1, 1], a[1, 2] = sxy / m, syy / m, syz / m
    a[2, 0], a[2, 1], a[2, 2] = sxz / m, syz / m, szz / m
    eig3(a, v, evals, normals, i)


@numba.njit(cache=True)
def _pca_visit(points, indptr, indices, visit, evals, normals):  # pragma: no cover - compiled
    n = visit.shape[0]
    block = 1024
    for b in range((n + block - 1) // block):
        a = np.empty((3, 3))
        v = np.empty((3, 3))
        for t in range(b * block, min(n, (b + 1) * block)):
            i = visit[t]
            start, stop = indptr[i], indptr[i + 1]
            m = stop - start
            if m < 3:
                for k in range(3):
                    evals[i, k] = np.nan
                    normals[i, k] = np.nan
                continue
            # Centre first (two passes) so that coordinates far from the origin
            # (survey offsets of 1e6 m) lose nothing to cancellation.
            mx = 0.0
            my = 0.0
            mz = 0.0
            for j in range(start, stop):
                q = indices[j]
                mx += points[q, 0]
                my += points[q, 1]
                mz += points[q, 2]
            mx /= m
            my /= m
            mz /= m
            s = NO_MOMENTS
            for j in range(start, stop):
                s = add_centred(s, points, indices[j], mx, my, mz)
            eig3_moments(s[0], s[1], s[2], s[3], s[4], s[5], m, a, v, evals, normals, i)


def pca_rows(points, indptr, indices, evals, normals, visit=None):
    """Eigenvalues (ascending) and smallest-eigenvalue eigenvectors of the covariance of every
    CSR row ``indices[indptr[i]:indptr[i + 1]]`` of ``points`` into ``evals[i]``, ``normals[i]``
    (NaN for rows of fewer than 3 points).

    ``visit`` (a permutation of the rows) is the order the rows are computed in, not what
    they are: rows visited in a spatial order read neighbours their predecessors just read
    (a million k-NN rows in a randomly ordered cloud gather 30 M coordinates from random
    places otherwise); each row's sums are the same, bit for bit, in any order.
    """
    if visit is None:
        visit = np.arange(indptr.shape[0] - 1, dtype=np.int64)
    # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
    pca = pca_visit_numpy if use_peer(_pca_visit, int(indptr[-1])) else _pca_visit
    pca(points, indptr, indices, visit, evals, normals)


@numba.njit(cache=True)
def _finish(
    points, sizes, evals, normals, target, towards, curvature
):  # pragma: no cover - compiled
    """Curvature from the eigenvalues, NaN for degenerate rows, normals oriented.

    ``towards``: flip each normal to face the point ``target`` (a viewpoint),
    else to have a non-negative component along the direction ``target``.
    Returns the number of degenerate (non-empty) rows.
    """
    # one light pass: serial (a parallel kernel would cost more to compile, on
    # the first run after installing, than it saves on a million points)
    n = sizes.shape[0]
    bad = 0
    for i in range(n):
        m = sizes[i]
        if m >= 3 and evals[i, 1] > COLLINEAR_RTOL * evals[i, 2]:
            curvature[i] = evals[i, 0] / (evals[i, 0] + evals[i, 1] + evals[i, 2])
            if towards:
                dot = (
                    normals[i, 0] * (target[0] - points[i, 0])
                    + normals[i, 1] * (target[1] - points[i, 1])
                    + normals[i, 2] * (target[2] - points[i, 2])
                )
            else:
                dot = (
                    normals[i, 0] * target[0]
                    + normals[i, 1] * target[1]
                    + normals[i, 2] * target[2]
                )
            if dot < 0:
                for k in range(3):
                    normals[i, k] = -normals[i, k]
        else:
            curvature[i] = np.nan
            for k in range(3):
                normals[i, k] = np.nan
            if m > 0:
                bad += 1
    return bad
