"""The first run's k-NN search: :func:`.knn._knn` in numpy, for a process whose numba cache
does not hold it yet (:mod:`._first_run`).

The same search, not another one: the same cell grid (the caller's
:class:`~.knn.KnnGrid`), the same 27 cells in the same scan order, the same
squared distances (neighbour minus point, ``dx * dx + dy * dy + dz * dz``), the
``k - 1`` nearest by a stable sort of them (so among equal distances the
candidate met first in the scan wins, as in the kernel's stable selection),
the same test of whether a row is settled, and each settled row's PCA by the
kernel's sums in the kernel's order and :func:`eig3_rows`, the kernel's
eigen-solver written on arrays (closed form, Jacobi where two eigenvalues
close up). Bit for bit the kernel's results (``tests/core/test_knn_numpy.py``),
at 16-27 CPU milliseconds per thousand points and no compilation:
numba typing and optimising the kernel takes 8-9 CPU seconds, longer than
the whole warm analysis of a 10 000-point cloud.

The arccos and cosines are the C library's (``math``), as the compiled kernel
calls them, so their last bits cannot depend on numpy's vector dispatch.
"""

from __future__ import annotations

import math

import numpy as np

from .eig3_limits import CLOSED_FORM_GAP, JACOBI_SWEEPS

__all__ = ["knn_numpy", "eig3_rows"]


def _libm(func, x):
    return np.fromiter(map(func, x.tolist()), dtype=np.float64, count=len(x))


def _rotation(app, aqq, apq, arp, arq):
    """:func:`.eigen._rotation` on arrays (``apq`` nonzero where the result is used)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = (aqq - app) / (2.0 * apq)
        t = 1.0 / (np.abs(theta) + np.sqrt(theta * theta + 1.0))
    t = np.where(theta < 0.0, -t, t)
    c = 1.0 / np.sqrt(t * t + 1.0)
    s = t * c
    return app - t * apq, aqq + t * apq, c * arp - s * arq, s * arp + c * arq, c, s


def _jacobi(a00, a01, a02, a11, a12, a22):
    """:func:`.eigen._jacobi` on arrays: ``(evals (n, 3), normals (n, 3))``."""
    n = len(a00)
    one, zero = np.ones(n), np.zeros(n)
    v = [[one, zero, zero], [zero, one, zero], [zero, zero, one]]
    scale = np.abs(a00) + np.abs(a11) + np.abs(a22)
    live = np.ones(n, dtype=bool)
    for _ in range(JACOBI_SWEEPS):
        off = a01 * a01 + a02 * a02 + a12 * a12
        live &= ~(off <= (1e-18 * scale) ** 2)
        if not live.any():
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = {(0, 1): a01, (0, 2): a02, (1, 2): a12}[(p, q)]
            do = live & (apq != 0.0)
            if p == 0 and q == 1:
                n00, n11, n02, n12, c, s = _rotation(a00, a11, a01, a02, a12)
                a00, a11, a02, a12 = (
                    np.where(do, x, y) for x, y in ((n00, a00), (n11, a11), (n02, a02), (n12, a12))
                )
                a01 = np.where(do, 0.0, a01)
            elif p == 0:
                n00, n22, n01, n12, c, s = _rotation(a00, a22, a02, a01, a12)
                a00, a22, a01, a12 = (
                    np.where(do, x, y) for x, y in ((n00, a00), (n22, a22), (n01, a01), (n12, a12))
                )
                a02 = np.where(do, 0.0, a02)
            else:
                n11, n22, n01, n02, c, s = _rotation(a11, a22, a12, a01, a02)
                a11, a22, a01, a02 = (
                    np.where(do, x, y) for x, y in ((n11, a11), (n22, a22), (n01, a01), (n02, a02))
                )
                a12 = np.where(do, 0.0, a12)
            for r in range(3):
                vp, vq = v[r][p], v[r][q]
                v[r][p] = np.where(do, c * vp - s * vq, vp)
                v[r][q] = np.where(do, s * vp + c * vq, vq)
    d = np.stack([a00, a11, a22], axis=1)
    ids = np.tile(np.arange(3), (n, 1))
    for x, y in (
        (0, 1),
        (1, 2),
        (0, 1),
    ):  # the kernel's three compare-swaps (ties stay in index order)
        swap = d[:, x] > d[:, y]
        d[swap, x], d[swap, y] = d[swap, y], d[swap, x].copy()
        ids[swap, x], ids[swap, y] = ids[swap, y], ids[swap, x].copy()
    evals = np.maximum(d, 0.0)
    # (n, col, row)
    cols = np.stack([np.stack([v[r][j] for r in range(3)], axis=1) for j in range(3)], axis=1)
    vec = cols[np.arange(n), ids[:, 0]]
    nx, ny, nz = vec[:, 0], vec[:, 1], vec[:, 2]
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    return evals, np.stack([nx / norm, ny / norm, nz / norm], axis=1)


def eig3_rows(a00, a01, a02, a11, a12, a22):
    """:func:`.eigen.eig3` of the symmetric matrices with these entries (arrays): ``(evals (n, 3)
    ascending, normals (n, 3))``, bit for bit the kernel's."""
    n = len(a00)
    evals, normals = np.empty((n, 3)), np.empty((n, 3))
    off = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off
    jac = (off == 0.0) | (p2 == 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.sqrt(p2 / 6.0)
        det = (
            b00 * (b11 * b22 - a12 * a12)
            - a01 * (a01 * b22 - a12 * a02)
            + a02 * (a01 * a12 - b11 * a02)
        )
        r = det / (2.0 * p * p * p)
    r = np.minimum(1.0, np.maximum(-1.0, r))
    cf = np.flatnonzero(~jac)
    phi = np.full(n, np.nan)
    phi[cf] = _libm(math.acos, r[cf]) / 3.0
    cos2, cos0 = np.full(n, np.nan), np.full(n, np.nan)
    cos2[cf] = _libm(math.cos, phi[cf])
    cos0[cf] = _libm(math.cos, phi[cf] + 2.0943951023931957)  # 2 pi / 3
    l2 = q + 2.0 * p * cos2
    l0 = q + 2.0 * p * cos0
    l1 = 3.0 * q - l0 - l2
    jac |= (l1 - l0 < CLOSED_FORM_GAP * p) | (l2 - l1 < CLOSED_FORM_GAP * p)
    m00, m11, m22 = a00 - l0, a11 - l0, a22 - l0
    x = (a01 * a12 - a02 * m11, a02 * a01 - m00 * a12, m00 * m11 - a01 * a01)
    y = (a01 * m22 - a02 * a12, a02 * a02 - m00 * m22, m00 * a12 - a01 * a02)
    z = (m11 * m22 - a12 * a12, a12 * a02 - a01 * m22, a01 * a12 - m11 * a02)
    nx2, ny2, nz2 = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2] for u in (x, y, z))
    take_x = (nx2 >= ny2) & (nx2 >= nz2)
    take_y = ~take_x & (ny2 >= nz2)
    e = [np.where(take_x, x[a], np.where(take_y, y[a], z[a])) for a in range(3)]
    norm = np.sqrt(np.where(take_x, nx2, np.where(take_y, ny2, nz2)))
    evals[:, 0], evals[:, 1], evals[:, 2] = (
        np.maximum(l0, 0.0),
        np.maximum(l1, 0.0),
        np.maximum(l2, 0.0),
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        normals[:, 0], normals[:, 1], normals[:, 2] = e[0] / norm, e[1] / norm, e[2] / norm
    j = np.flatnonzero(jac)
    if j.size:
        evals[j], normals[j] = _jacobi(a00[j], a01[j], a02[j], a11[j], a12[j], a22[j])
    return evals, normals


def _around(keys_u, cells, offsets):
    """The occupied cells at ``keys_u[c] + offsets`` of each cell ``c`` of ``cells``, in
    ``offsets`` order: ``(pos (n, 27), hit (n, 27))``."""
    want = keys_u[cells][:, None] + offsets[None, :]
    pos = np.searchsorted(keys_u, want)
    hit = pos < len(keys_u)
    hit[hit] = keys_u[pos[hit]] == want[hit]
    return pos, hit


def knn_numpy(
    sorted_pts,
    keys_u,
    starts,
    stops,
    offsets,
    lo,
    edge,
    top,
    slack,
    k,
    relabel,
    cells,
    rowpos,
    out,
    settled,
    evals,
    normals,
    far,
):
    """:func:`.knn._knn` (the same arguments, the same results) in numpy."""
    need = k - 1
    with_moments, with_table, with_far = evals.shape[0] > 0, out.shape[0] > 0, far.shape[0] > 0
    cells = np.asarray(cells, dtype=np.int64)
    pos, hit = _around(keys_u, cells, offsets)
    picked, nbrs, worsts, founds = [], [], [], []
    for t, c in enumerate(cells.tolist()):
        rows = np.arange(starts[c], stops[c])
        rows = rows[rowpos[rows] >= 0]
        if rows.size == 0:
            continue
        around = pos[t][hit[t]]
        lengths = stops[around] - starts[around]
        first = np.cumsum(lengths) - lengths
        cand = np.repeat(starts[around] - first, lengths) + np.arange(int(lengths.sum()))
        own = int(first[np.flatnonzero(around == c)[0]])
        cp = sorted_pts[cand]
        d = cp[None, :, :] - sorted_pts[rows][:, None, :]  # neighbour minus point
        d2 = d[:, :, 0] * d[:, :, 0] + d[:, :, 1] * d[:, :, 1] + d[:, :, 2] * d[:, :, 2]
        d2[np.arange(len(rows)), own + rows - starts[c]] = np.inf  # the point itself, left out
        found = min(len(cand) - 1, need)
        sel = np.argsort(d2, axis=1, kind="stable")[:, :found]
        picked.append(rows)
        founds.append(np.full(len(rows), found))
        if found == need:
            worsts.append(
                d2[np.arange(len(rows)), sel[:, need - 1]]
                if need > 0
                else np.full(len(rows), np.inf)
            )
            nbrs.append(cand[sel])
        else:  # never settled
            worsts.append(np.full(len(rows), np.inf))
            nbrs.append(np.zeros((len(rows), need), dtype=np.int64))
    if not picked:
        return
    rows, nb = np.concatenate(picked), np.concatenate(nbrs)
    worst, found = np.concatenate(worsts), np.concatenate(founds)
    g = np.full(len(rows), np.inf)
    for a in range(3):
        x = sorted_pts[rows, a]
        cell = np.floor((x - lo[a]) / edge).astype(np.int64) + 1  # as _keys numbers it
        low = cell - 1 > 1
        g[low] = np.minimum(g[low], x[low] - (lo[a] + (cell[low] - 2) * edge))
        high = cell + 1 < top[a] + 1
        g[high] = np.minimum(g[high], lo[a] + (cell[high] + 1) * edge - x[high])
    g = g - slack
    ok = (found == need) & ((need == 0) | (g == np.inf) | ((g > 0.0) & (worst <= g * g)))
    settled[rows] = ok
    rows, nb, worst = rows[ok], nb[ok], worst[ok]
    me = relabel[rows]
    if with_table:
        r = rowpos[rows]
        out[r, 0] = me
        out[r, 1:] = relabel[nb]
    if with_far:
        far[me] = np.sqrt(worst)
    if with_moments and len(rows):
        p = [sorted_pts[rows, a] for a in range(3)]
        q = [sorted_pts[:, a][nb] for a in range(3)]  # (rows, need) each
        mean = []
        for a in range(3):
            m = 0.0 + p[a]
            for j in range(need):
                m += q[a][:, j]
            mean.append(m / k)
        d = [p[a] - mean[a] for a in range(3)]
        s = [
            0.0 + d[0] * d[0],
            0.0 + d[0] * d[1],
            0.0 + d[0] * d[2],
            0.0 + d[1] * d[1],
            0.0 + d[1] * d[2],
            0.0 + d[2] * d[2],
        ]
        for j in range(need):
            dx, dy, dz = (q[a][:, j] - mean[a] for a in range(3))
            s[0] += dx * dx
            s[1] += dx * dy
            s[2] += dx * dz
            s[3] += dy * dy
            s[4] += dy * dz
            s[5] += dz * dz
        evals[me], normals[me] = eig3_rows(*(v / k for v in s))  # eig3_moments: each sum over k
