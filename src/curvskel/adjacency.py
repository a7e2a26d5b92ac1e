"""Adjacency graphs: octree-leaf 26-connectivity, or pixel 8-connectivity on organized clouds.

Both return a symmetric ``scipy.sparse`` CSR matrix ``(N, N)`` whose entries
are the Euclidean lengths of the edges, ready for ``scipy.sparse.csgraph``.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from ._validation import as_points, check_positive, check_shape

__all__ = ["adjacency_voxel", "adjacency_grid", "MIN_EDGE_FRACTION", "JUMP_EDGE_RATIO"]

#: Coincident points are joined by an edge this fraction of the leaf size
#: long, because csgraph drops explicit zero weights.
MIN_EDGE_FRACTION = 1e-9
#: On organized clouds an 8-neighbour edge longer than this many times the
#: local pixel spacing crosses a depth discontinuity (a jump edge) and is cut.
JUMP_EDGE_RATIO = 4.0


@numba.njit(cache=True)
def _count_pairs(keys_u, starts, counts, offsets, out_counts):  # pragma: no cover - compiled
    nv = keys_u.shape[0]
    for a in range(nv):
        total = counts[a] * (counts[a] - 1) // 2
        for o in range(offsets.shape[0]):
            kb = keys_u[a] + offsets[o]
            b = np.searchsorted(keys_u, kb)
            if b < nv and keys_u[b] == kb:
                total += counts[a] * counts[b]
        out_counts[a] = total


@numba.njit(cache=True)
def _fill_pairs(keys_u, starts, counts, offsets, order, pos, rows, cols):  # pragma: no cover
    nv = keys_u.shape[0]
    for a in range(nv):
        p = pos[a]
        sa = starts[a]
        for i in range(counts[a]):
            for j in range(i + 1, counts[a]):
                rows[p] = order[sa + i]
                cols[p] = order[sa + j]
                p += 1
        for o in range(offsets.shape[0]):
            kb = keys_u[a] + offsets[o]
            b = np.searchsorted(keys_u, kb)
            if b < nv and keys_u[b] == kb:
                sb = starts[b]
                for i in range(counts[a]):
                    for j in range(counts[b]):
                        rows[p] = order[sa + i]
                        cols[p] = order[sb + j]
                        p += 1


@numba.njit(cache=True)
def _csr_fill(points, rows, cols, indptr, indices, data, floor):  # pragma: no cover - compiled
    fill = indptr[:-1].copy()
    for e in range(rows.shape[0]):
        a = rows[e]
        b = cols[e]
        dx = points[a, 0] - points[b, 0]
        dy = points[a, 1] - points[b, 1]
        dz = points[a, 2] - points[b, 2]
        d = max(np.sqrt(dx * dx + dy * dy + dz * dz), floor)
        indices[fill[a]] = b
        data[fill[a]] = d
        fill[a] += 1
        indices[fill[b]] = a
        data[fill[b]] = d
        fill[b] += 1


def _symmetric(points, rows, cols, n, floor):
    """The symmetric CSR matrix of the unique pairs ``(rows, cols)``, Euclidean weights.

    Built directly (a counting sort in compiled code): the COO route costs
    several copies of the pair lists, the memory peak of a million-point cloud.
    """
    counts = np.bincount(rows, minlength=n) + np.bincount(cols, minlength=n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    dtype = np.int32 if n < np.iinfo(np.int32).max else np.int64
    indices = np.empty(int(indptr[-1]), dtype=dtype)
    data = np.empty(int(indptr[-1]))
    _csr_fill(np.ascontiguousarray(points, dtype=np.float64), rows, cols, indptr, indices, data, float(floor))
    return sp.csr_matrix((data, indices, indptr.astype(dtype)), shape=(n, n))


def adjacency_voxel(points, leaf: float, *, valid=None) -> sp.csr_matrix:
    """Points in the same or 26-neighbouring leaves of a regular octree are adjacent.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates.
    leaf : float
        Edge of a leaf (a voxel), in the cloud's units. Tie it to the point
        spacing: two points closer than ``leaf`` always share an edge.
    valid : (N,) array_like of bool, optional
        Points to connect; the others stay isolated.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(N, N)``, symmetric, entries = Euclidean edge lengths (coincident
        points get ``MIN_EDGE_FRACTION * leaf``).

    Notes
    -----
    The leaves of an octree of fixed depth are the cells of a voxel grid,
    so the "Initialization" loop of the paper's algorithm (every leaf and
    its 3x3x3 block of neighbours, 26-adjacency) is built on the grid
    directly: the points are sorted by voxel key and each non-empty voxel
    looks up its 13 "forward" neighbours by binary search, so every pair is
    found once.
    """
    pts = as_points(points, allow_nonfinite=valid is not None)
    leaf = check_positive(leaf, "leaf")
    n = len(pts)
    if valid is not None and np.shape(valid) != (n,):
        raise ValueError(f"`valid` must have shape ({n},); got {np.shape(valid)}")
    idx = np.arange(n) if valid is None else np.flatnonzero(np.asarray(valid, dtype=bool))
    if idx.size == 0:
        return sp.csr_matrix((n, n))
    sub = pts[idx]
    scaled = np.floor((sub - sub.min(axis=0)) / leaf)
    # check the extent in float, before the int64 cast can overflow
    dims_f = scaled.max(axis=0) + 3
    if float(dims_f[0]) * float(dims_f[1]) * float(dims_f[2]) > 2.0**62:
        raise ValueError(
            f"`leaf` = {leaf:g} is too small for a cloud of extent {np.ptp(sub, axis=0)}; "
            "use a leaf tied to the point spacing"
        )
    cell = scaled.astype(np.int64) + 1  # +1: room for the -1 offset
    dims = cell.max(axis=0) + 2
    keys = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(keys, kind="stable")
    keys_sorted = keys[order]
    keys_u, starts, counts = np.unique(keys_sorted, return_index=True, return_counts=True)
    # the 13 forward offsets of the 26-neighbourhood (the other 13 are their mirrors)
    offs = [(dx * dims[1] + dy) * dims[2] + dz
            for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
            if (dx, dy, dz) > (0, 0, 0)]
    offsets = np.array(offs, dtype=np.int64)
    per_voxel = np.empty(len(keys_u), dtype=np.int64)
    _count_pairs(keys_u, starts, counts, offsets, per_voxel)
    pos = np.concatenate([[0], np.cumsum(per_voxel)])
    rows = np.empty(pos[-1], dtype=np.int64)
    cols = np.empty(pos[-1], dtype=np.int64)
    _fill_pairs(keys_u, starts.astype(np.int64), counts.astype(np.int64), offsets,
                order.astype(np.int64), pos, rows, cols)
    return _symmetric(pts, idx[rows], idx[cols], n, MIN_EDGE_FRACTION * leaf)


#: The 8 pixel neighbours in increasing index order (so CSR rows come out sorted), with their step lengths.
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)
_STEP = np.array([np.sqrt(2), 1.0, np.sqrt(2), 1.0, 1.0, np.sqrt(2), 1.0, np.sqrt(2)])


@numba.njit(cache=True, inline="always")
def _pixel_distance(points, i, j):  # pragma: no cover - compiled
    dx = points[i, 0] - points[j, 0]
    dy = points[i, 1] - points[j, 1]
    dz = points[i, 2] - points[j, 2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(parallel=True, cache=True)
def _grid_spacing(points, valid, h, w, out):  # pragma: no cover - compiled
    """Median distance per pixel step to the valid 8-neighbours (NaN without any)."""
    for r in numba.prange(h):
        buf = np.empty(8)
        for c in range(w):
            i = r * w + c
            out[i] = np.nan
            if not valid[i]:
                continue
            m = 0
            for k in range(8):
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < h and 0 <= cc < w and valid[rr * w + cc]:
                    x = _pixel_distance(points, i, rr * w + cc) / _STEP[k]
                    t = m  # insertion sort: at most 8 values
                    while t > 0 and buf[t - 1] > x:
                        buf[t] = buf[t - 1]
                        t -= 1
                    buf[t] = x
                    m += 1
            if m:
                out[i] = 0.5 * (buf[(m - 1) // 2] + buf[m // 2])


@numba.njit(parallel=True, cache=True)
def _grid_edges(points, valid, spacing, h, w, jump, floor, indptr, indices, data, fill):  # pragma: no cover
    """Count (``fill`` False) or write (True) the kept 8-neighbour edges of every pixel."""
    for r in numba.prange(h):
        for c in range(w):
            i = r * w + c
            if not valid[i]:
                continue
            p = indptr[i] if fill else 0
            for k in range(8):
                rr, cc = r + _DR[k], c + _DC[k]
                if not (0 <= rr < h and 0 <= cc < w):
                    continue
                j = rr * w + cc
                if not valid[j]:
                    continue
                d = _pixel_distance(points, i, j)
                if d <= jump * min(spacing[i], spacing[j]) * _STEP[k]:
                    if fill:
                        indices[p] = j
                        data[p] = max(d, floor)
                    p += 1
            if not fill:
                indptr[i + 1] = p


def adjacency_grid(points, shape: tuple[int, int], *, valid=None,
                   jump_ratio: float = JUMP_EDGE_RATIO) -> sp.csr_matrix:
    """8-connected pixel adjacency of an organized cloud, jump edges cut.

    Parameters
    ----------
    points : (H * W, 3) array_like of float
        Row-major pixel coordinates (NaN for invalid pixels).
    shape : tuple of int
        ``(H, W)``.
    valid : (H * W,) array_like of bool, optional
        Pixel validity; by default the pixels with finite coordinates.
    jump_ratio : float, optional
        An edge longer than ``jump_ratio`` times the local spacing (the
        smaller of its two pixels' median neighbour distance per pixel step,
        times sqrt(2) for diagonals) crosses a depth discontinuity and is
        dropped.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(H * W, H * W)``, symmetric, Euclidean edge lengths.
    """
    h, w = check_shape(shape)
    pts = as_points(points, allow_nonfinite=True)
    if len(pts) != h * w:
        raise ValueError(f"`points` must have H*W = {h * w} rows for shape {(h, w)}; got {len(pts)}")
    jump_ratio = check_positive(jump_ratio, "jump_ratio")
    if valid is not None and np.size(valid) != h * w:
        raise ValueError(f"`valid` must have {h * w} entries for shape {(h, w)}; got {np.size(valid)}")
    ok = np.isfinite(pts).all(axis=1)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool).reshape(-1)
    # Local spacing: median over the (up to 8) neighbours of each pixel of the
    # distance divided by the pixel step (1 or sqrt 2), so that a pixel whose
    # only valid neighbours are diagonal still has one.
    spacing = np.empty(h * w)
    _grid_spacing(pts, ok, h, w, spacing)
    finite = spacing[np.isfinite(spacing)]
    floor = MIN_EDGE_FRACTION * (float(np.median(finite)) if finite.size else 1.0)
    # one compiled pass counts each row's kept edges, a second writes them:
    # rows come out sorted and symmetric (the test is symmetric in i and j)
    indptr = np.zeros(h * w + 1, dtype=np.int64)
    _grid_edges(pts, ok, spacing, h, w, jump_ratio, floor, indptr, np.empty(0, np.int32), np.empty(0), False)
    np.cumsum(indptr, out=indptr)
    indices = np.empty(int(indptr[-1]), dtype=np.int32 if h * w < 2**31 else np.int64)
    data = np.empty(int(indptr[-1]))
    _grid_edges(pts, ok, spacing, h, w, jump_ratio, floor, indptr, indices, data, True)
    g = sp.csr_matrix((data, indices, indptr), shape=(h * w, h * w))
    g.has_sorted_indices = True
    return g
