"""The first run's neighbourhood PCA: :func:`.eigen._pca_visit` (listed rows) and
:func:`.radius._moments` (radius balls straight from the cells) in numpy, for a process whose
numba cache does not hold them yet (:mod:`._first_run`).

The same sums, not other ones: each row's mean is ``0.0`` plus its points'
coordinates one at a time in the row's order, divided by its size; its centred
second moments start at ``0.0`` and add the points' centred products in that
order (:func:`.eigen.add_centred`); the covariance is each sum over the size and
its eigen-decomposition :func:`.knn_numpy.eig3_rows`, the kernel's solver on
arrays. Rows are summed in step, longest first (``j``-th point of every row
that has one, one vector addition a step), never by numpy's pairwise ``sum``,
so every row's additions are the kernel's, in its order: bit for bit
(``tests/core/test_moments_numpy.py``).

The radius balls are the kernel's: the cells around a cell in the same order
(:func:`.knn_numpy._around`), candidates in scan order, the squared distances
as the kernel takes them (candidate minus point), ``<= r2``, the point itself
first and not again.
"""

from __future__ import annotations

import numpy as np

from .knn_numpy import _around, eig3_rows

__all__ = ["pca_csr", "pca_visit_numpy", "radius_moments_numpy"]


def pca_csr(points, first, sizes, flat, out, evals, normals):
    """The PCA of rows ``flat[first[r]:first[r] + sizes[r]]`` of ``points`` into rows ``out[r]``
    of ``evals``, ``normals`` (NaN for rows of fewer than 3 points), the kernel's sums."""
    first = np.asarray(first, dtype=np.int64)
    sizes = np.asarray(sizes, dtype=np.int64)
    out = np.asarray(out, dtype=np.int64)
    small = sizes < 3
    evals[out[small]] = np.nan
    normals[out[small]] = np.nan
    keep = np.flatnonzero(~small)
    if keep.size == 0:
        return
    order = keep[np.argsort(-sizes[keep], kind="stable")]  # longest first: step j's rows a prefix
    first, sizes, out = first[order], sizes[order], out[order]
    longest = int(sizes[0])
    # live[j]: how many rows have a j-th point (a prefix of the rows, longest first)
    live = len(sizes) - np.searchsorted(sizes[::-1], np.arange(longest), side="right")
    cols = [np.ascontiguousarray(points[:, a], dtype=np.float64) for a in range(3)]
    mean = [np.zeros(len(sizes)) for _ in range(3)]
    for j in range(longest):
        q = flat[first[: live[j]] + j]
        for a in range(3):
            mean[a][: live[j]] += cols[a][q]
    mean = [m / sizes for m in mean]
    s = [np.zeros(len(sizes)) for _ in range(6)]
    for j in range(longest):
        c = live[j]
        q = flat[first[:c] + j]
        dx, dy, dz = (cols[a][q] - mean[a][:c] for a in range(3))
        s[0][:c] += dx * dx
        s[1][:c] += dx * dy
        s[2][:c] += dx * dz
        s[3][:c] += dy * dy
        s[4][:c] += dy * dz
        s[5][:c] += dz * dz
    evals[out], normals[out] = eig3_rows(*(v / sizes for v in s))  # eig3_moments: each sum / m


def pca_visit_numpy(points, indptr, indices, visit, evals, normals):
    """:func:`.eigen._pca_visit` (the same arguments, the same results)."""
    visit = np.asarray(visit, dtype=np.int64)
    first = np.asarray(indptr, dtype=np.int64)[visit]
    sizes = np.asarray(indptr, dtype=np.int64)[visit + 1] - first
    pca_csr(points, first, sizes, indices, visit, evals, normals)


def radius_moments_numpy(
    sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts
):
    """:func:`.radius._moments` (the same arguments, the same results)."""
    cells = np.arange(len(keys_u), dtype=np.int64)
    pos, hit = _around(keys_u, cells, offsets)
    rows, flats, sizes = [], [], []
    for c in cells.tolist():
        around = pos[c][hit[c]]
        lengths = stops[around] - starts[around]
        begin = np.cumsum(lengths) - lengths
        cand = np.repeat(starts[around] - begin, lengths) + np.arange(int(lengths.sum()))
        own = int(begin[np.flatnonzero(around == c)[0]])
        mine = np.arange(starts[c], stops[c])
        cp = sorted_pts[cand]
        px, py, pz = (sorted_pts[mine, a][:, None] for a in range(3))
        dx = cp[None, :, 0] - px
        dy = cp[None, :, 1] - py
        dz = cp[None, :, 2] - pz
        d2 = dx * dx + dy * dy + dz * dz
        d2[np.arange(len(mine)), own + mine - starts[c]] = np.inf  # the point itself, first
        r, j = np.nonzero(d2 <= r2)  # row by row, candidates in scan order
        n_in = np.bincount(r, minlength=len(mine))
        # each row: the point itself, then its members
        at = np.cumsum(n_in + 1) - (n_in + 1)
        flat = np.empty(int((n_in + 1).sum()), dtype=np.int64)
        flat[at] = mine
        member = np.ones(len(flat), dtype=bool)
        member[at] = False
        flat[member] = cand[j]
        rows.append(mine)
        flats.append(flat)
        sizes.append(n_in + 1)
    mine, flat, size = np.concatenate(rows), np.concatenate(flats), np.concatenate(sizes)
    g = np.asarray(gid, dtype=np.int64)[mine]
    counts[g] = size
    pca_csr(coords, np.cumsum(size) - size, size, flat, g, evals, normals)
