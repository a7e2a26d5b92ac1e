"""Exact fixed-radius and k-nearest neighbourhoods of an unstructured cloud on a hashed cell grid.

Cells of edge ``radius``: every neighbour of a point lies in its own cell or
one of the 26 around it. Points are sorted by cell, the 27 cells around a
cell are looked up once for all its points (:func:`_around`), and the CSR
rows are written in two compiled passes (count, then fill), so the only
large array is the result itself (a kd-tree's
``query_pairs`` holds every pair twice in int64 first). The curvature needs
no lists at all: :meth:`RadiusCells.pca` sums each neighbourhood straight
from the cells. :mod:`.knn` finds exact k nearest neighbours on the same grid.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar

import numba
import numpy as np

from .eigen import NO_MOMENTS, add_centred, eig3_moments

__all__ = ["RadiusCells", "around_start", "around_walk", "cell_candidates", "cell_offsets", "current_origin", "grid_origin",
           "sort_cells", "take_rows"]

#: The corner every cell grid of this context is anchored at (None: each grid at its points'
#: lowest corner); set by :func:`grid_origin`.
_ORIGIN: ContextVar = ContextVar("curvskel_grid_origin", default=None)


def current_origin():
    """The origin set by the innermost :func:`grid_origin` (a copy), or None."""
    o = _ORIGIN.get()
    return None if o is None else o.copy()


@contextmanager
def grid_origin(origin):
    """``with grid_origin(corner):`` every cell grid of :func:`sort_cells` (radius
    neighbourhoods, octree leaves, thinning voxels) starts at ``corner`` instead of its
    points' lowest corner, so that a part of a cloud is cut into the very cells of the
    whole (a survey's tiles: :mod:`curvskel.tiles`). None leaves the grids as they are."""
    token = _ORIGIN.set(None if origin is None else np.asarray(origin, dtype=np.float64).reshape(3).copy())
    try:
        yield
    finally:
        _ORIGIN.reset(token)


@numba.njit(cache=True)
def first_at_least(keys, lo, key):  # pragma: no cover - compiled
    """The first position ``p >= lo`` of the sorted ``keys`` with ``keys[p] >= key`` (or the
    length): ``lo + np.searchsorted(keys[lo:], key)``, one compiled binary search for every
    caller (numba's ``searchsorted`` compiled apart at each of them, ~0.4 s a first run)."""
    hi = keys.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, inline="always")
def _around(keys_u, c, offsets, out):  # pragma: no cover - compiled
    """The occupied cells among those at ``keys_u[c] + offsets`` (the 27 around cell ``c``), in
    ``offsets`` order, into ``out``; returns how many.

    A key one above the previous one needs no search: in the sorted, unique
    ``keys_u`` it can only sit right at the previous key's insertion point, or
    just after the previous key itself (the three cells of a column along the
    last axis are such runs, so 9 binary searches serve 27 cells).
    """
    nv = keys_u.shape[0]
    m = 0
    pos = 0
    prev = keys_u[c] + offsets[0] - 2  # no run to continue at the start
    for o in range(offsets.shape[0]):
        key = keys_u[c] + offsets[o]
        if key == prev + 1:
            if pos < nv and keys_u[pos] == prev:
                pos += 1  # past the previous key, found
        else:
            pos = first_at_least(keys_u, 0, key)
        if pos < nv and keys_u[pos] == key:
            out[m] = pos
            m += 1
        prev = key
    return m


#: Steps a column pointer of :func:`around_walk` takes one at a time before it binary-searches.
_WALK_STEPS = 8


@numba.njit(cache=True, inline="always")
def around_start(keys_u, c, columns, pos):  # pragma: no cover - compiled
    """Start the column pointers of :func:`around_walk` at cell ``c``: ``pos[q]`` is where the
    key ``keys_u[c] + columns[q]`` sits in ``keys_u`` (``columns`` = ``cell_offsets(dims)[::3]``,
    the lowest cell of each of the 9 columns along the last axis)."""
    for q in range(columns.shape[0]):
        pos[q] = first_at_least(keys_u, 0, keys_u[c] + columns[q])


@numba.njit(cache=True, inline="always")
def around_walk(keys_u, c, columns, pos, out):  # pragma: no cover - compiled
    """:func:`_around` with ``offsets = cell_offsets(dims)``, the same cells in the same order,
    for cells ``c`` visited in increasing order after :func:`around_start`.

    The 27 cells are 9 columns of 3 keys in a row; as ``c`` grows, each column's
    lowest key grows too, so its position in the sorted ``keys_u`` is found by
    stepping the column's pointer ``pos[q]`` forward from the previous cell's (a
    step or two: the neighbouring rows hold about as many cells) where
    :func:`_around` binary-searches 9 times a cell (a million-point octree graph:
    0.8 M voxels, 7 M searches of ~20 scattered probes each).
    """
    nv = keys_u.shape[0]
    m = 0
    for q in range(columns.shape[0]):
        key = keys_u[c] + columns[q]
        p = pos[q]
        steps = 0
        while p < nv and keys_u[p] < key:
            p += 1
            steps += 1
            if steps == _WALK_STEPS and p < nv and keys_u[p] < key:
                p = first_at_least(keys_u, p, key)
                break
        pos[q] = p
        for dz in range(3):
            if p < nv and keys_u[p] == key + dz:
                out[m] = p
                m += 1
                p += 1
    return m


@numba.njit(cache=True, inline="always")
def cell_candidates(sorted_pts, keys_u, starts, stops, offsets, c):  # pragma: no cover - compiled
    """The points of the cells around cell ``c`` (:func:`_around`), copied into contiguous
    coordinate arrays in scan order (cells in ``offsets`` order, points in cell order):
    ``(x, y, z, t, own)``, ``t`` their sorted indices, ``own`` where cell ``c``'s points start."""
    around = np.empty(offsets.shape[0], dtype=np.int64)
    m = _around(keys_u, c, offsets, around)
    n = 0
    for q in range(m):
        n += stops[around[q]] - starts[around[q]]
    cx, cy, cz = np.empty(n), np.empty(n), np.empty(n)
    cand = np.empty(n, dtype=np.int64)
    j = 0
    own = 0
    for q in range(m):
        d = around[q]
        if d == c:
            own = j
        for t in range(starts[d], stops[d]):
            cx[j], cy[j], cz[j] = sorted_pts[t, 0], sorted_pts[t, 1], sorted_pts[t, 2]
            cand[j] = t
            j += 1
    return cx, cy, cz, cand, own


@numba.njit(cache=True, inline="always")
def in_ball(pts, t, px, py, pz, r2):  # pragma: no cover - compiled
    """Whether point ``pts[t]`` lies within sqrt(``r2``) of (px, py, pz): the one membership test of
    every radius search here (listed rows and implied PCA alike), so their rows agree exactly."""
    dx = pts[t, 0] - px
    dy = pts[t, 1] - py
    dz = pts[t, 2] - pz
    return dx * dx + dy * dy + dz * dz <= r2


@numba.njit(cache=True)
def _scan_task(c, sorted_pts, keys_u, starts, stops, offsets, r2, row_start, relabel, out, counts):  # pragma: no cover
    """One index ``c`` of :func:`_scan`'s parallel loop."""
    n = sorted_pts.shape[0]
    fill = row_start.shape[0] == n
    around = np.empty(offsets.shape[0], dtype=np.int64)
    m = _around(keys_u, c, offsets, around)
    for s in range(starts[c], stops[c]):
        px, py, pz = sorted_pts[s, 0], sorted_pts[s, 1], sorted_pts[s, 2]
        p = row_start[s] if fill else 0
        if fill:
            out[p] = relabel[s]  # the point itself first
            p += 1
        n_found = 0
        for q in range(m):
            d = around[q]
            for t in range(starts[d], stops[d]):
                if t == s:
                    continue
                if in_ball(sorted_pts, t, px, py, pz, r2):
                    if fill:
                        out[p] = relabel[t]
                        p += 1
                    n_found += 1
        counts[s] = n_found + 1


@numba.njit(parallel=True, cache=True)
def _scan(sorted_pts, keys_u, starts, stops, offsets, r2, row_start, relabel, out, counts):  # pragma: no cover
    """Count (``row_start`` empty) or write the neighbours of every point.

    Points are visited in cell order (``sorted_pts``), one cell at a time (its
    27 cells looked up once for all its points); the row of sorted point ``s``
    starts at ``row_start[s]`` and its entries are ``relabel`` (the caller's
    indices), so the result is written once, in place.
    """
    for c in numba.prange(keys_u.shape[0]):  # the body compiled once: see compiling.py
        _scan_task(np.int64(c), sorted_pts, keys_u, starts, stops, offsets, r2, row_start, relabel, out, counts)


@numba.njit(cache=True)
def _moments_task(c, sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts):  # pragma: no cover
    """One index ``c`` of :func:`_moments`'s parallel loop."""
    cx, cy, cz, cand, own = cell_candidates(sorted_pts, keys_u, starts, stops, offsets, c)
    n_cand = cand.shape[0]
    members = np.empty(n_cand, dtype=np.int64)
    d2 = np.empty(n_cand)
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for s in range(starts[c], stops[c]):
        px, py, pz = sorted_pts[s, 0], sorted_pts[s, 1], sorted_pts[s, 2]
        me = own + s - starts[c]  # the point itself: first, not again
        for j in range(n_cand):  # a straight loop: vectorised
            dx = cx[j] - px
            dy = cy[j] - py
            dz = cz[j] - pz
            d2[j] = dx * dx + dy * dy + dz * dz
        d2[me] = np.inf  # r2 is finite
        n_in = 0
        for j in range(n_cand):
            members[n_in] = cand[j]
            n_in += d2[j] <= r2
        g = gid[s]
        m = n_in + 1
        counts[g] = m
        if m < 3:
            for k in range(3):
                evals[g, k] = np.nan
                normals[g, k] = np.nan
            continue
        # the gathered kernel's sums start at 0.0 and take the point itself first
        mx, my, mz = 0.0 + coords[s, 0], 0.0 + coords[s, 1], 0.0 + coords[s, 2]
        for i in range(n_in):
            t = members[i]
            mx += coords[t, 0]
            my += coords[t, 1]
            mz += coords[t, 2]
        mx /= m
        my /= m
        mz /= m
        sums = add_centred(NO_MOMENTS, coords, s, mx, my, mz)
        for i in range(n_in):
            sums = add_centred(sums, coords, members[i], mx, my, mz)
        eig3_moments(sums[0], sums[1], sums[2], sums[3], sums[4], sums[5], m, a, v, evals, normals, g)


@numba.njit(parallel=True, cache=True)
def _moments(sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts):  # pragma: no cover
    """PCA of every point's radius neighbourhood straight from the cells, nothing listed.

    Membership is decided on ``sorted_pts`` exactly as :func:`_scan` does, and
    the neighbours are visited in the order its rows are written (the point
    itself, then the 27 cells in ``offsets`` order), so the sums over
    ``coords`` (the coordinates in the sorted order; row ``gid[s]`` of the
    output) are those of the gathered kernel (``eigen.pca_rows`` on the listed
    rows), bit for bit. ``counts[gid[s]]``: the row sizes.

    A cell's candidates (the points of its 27 cells) are copied once into
    contiguous arrays; each of its points tests them all in one straight loop
    (squared distances as :func:`in_ball` sums them), keeps the members in a
    buffer, and both centred passes read only that buffer.
    """
    for c in numba.prange(keys_u.shape[0]):  # the body compiled once: see compiling.py
        _moments_task(np.int64(c), sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts)


@numba.njit(cache=True)
def _same_rows(points, rows, block):  # pragma: no cover - compiled
    """Whether ``points[rows]`` equals ``block`` (NaN-free), without gathering it."""
    for s in range(rows.shape[0]):
        for a in range(3):
            if points[rows[s], a] != block[s, a]:
                return False
    return True


class RadiusCells:
    """The radius neighbourhoods of a cloud's valid points, implied by a hashed cell grid.

    Nothing is listed until :meth:`lists` is called: :meth:`pca` computes each
    neighbourhood's covariance eigen-decomposition straight from the cells
    (the default scale of an unstructured cloud lists 100-450 neighbours a
    point: 0.5 GB and more for a million points). Rows, membership and sums are
    those of the listed rows.
    """

    def __init__(self, grid, idx, n):
        self._grid = grid
        self.idx = idx  # valid points, in the caller's indexing
        self.n = n  # rows, valid or not

    @classmethod
    def build(cls, points, idx, radius, n):
        """For the points ``points[idx]`` (all valid) of an ``n``-row cloud; None if the grid is degenerate."""
        grid = _prepare(np.ascontiguousarray(points, dtype=np.float64), np.asarray(idx, dtype=np.int64), radius)
        return None if grid is None else cls(grid, idx, n)

    def lists(self):
        """CSR ``(indptr, indices)`` over all ``n`` rows (invalid rows empty), in the caller's indexing."""
        local_ptr, local = _fill(self._grid)
        counts = np.zeros(self.n, dtype=np.int64)
        counts[self.idx] = np.diff(local_ptr)
        indptr = np.concatenate([[0], np.cumsum(counts)])
        indices = self.idx.astype(local.dtype)[local] if len(self.idx) != self.n else local
        return indptr, indices

    def counts(self):
        """Row sizes (the point itself included; 0 for invalid rows), without listing the rows."""
        found, _ = _count(self._grid)
        out = np.zeros(self.n, dtype=np.int64)
        out[self.idx[self._grid[-1]]] = found
        return out

    def pca(self, points):
        """Eigenvalues (ascending), unoriented smallest-eigenvalue eigenvectors and sizes of every
        row, from the coordinates ``points`` (NaN rows where fewer than 3 neighbours, or invalid)."""
        sorted_pts, keys_u, starts, stops, offsets, r2, order = self._grid
        evals = np.full((self.n, 3), np.nan)
        normals = np.full((self.n, 3), np.nan)
        counts = np.zeros(self.n, dtype=np.int64)
        gid = self.idx[order].astype(np.int64)
        pts = np.ascontiguousarray(points, dtype=np.float64)
        # in the cells' order, so that the scans read neighbours from memory nearby, not at
        # random places of a randomly ordered cloud: the grid's own copy when the coordinates
        # are those it was built from (the usual case: no second copy of the cloud)
        coords = sorted_pts if _same_rows(pts, gid, sorted_pts) else pts[gid]
        _moments(sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts)
        return evals, normals, counts


def _extent(points, idx, edge):
    """Lowest and highest corners of ``points[idx]`` and the largest cell number
    ``floor((p - lo) / edge)`` per axis: numpy's minimum and maximum of each gathered column
    (contiguous, vectorised: 48 ms at a million points in random order where the compiled
    pass it replaces took 85 ms, and 1.1-1.5 s to compile on a first run), and the largest
    cell number as that of ``hi``: ``x -> floor((x - lo) / edge)`` never decreases (IEEE
    subtraction, division by a positive edge and floor are monotone), so it is the same
    number as the largest over the points, bit for bit."""
    pts = np.asarray(points, dtype=np.float64)
    idx = np.asarray(idx, dtype=np.int64)
    lo, hi = np.empty(3), np.empty(3)
    for a in range(3):
        col = np.take(pts[:, a], idx)
        lo[a], hi[a] = col.min(), col.max()
    return lo, hi, np.floor((hi - lo) / edge)


@numba.njit(cache=True)
def _keys(points, idx, lo, edge, d1, d2, out):  # pragma: no cover - compiled
    for s in range(idx.shape[0]):
        i = idx[s]
        c0 = np.int64(np.floor((points[i, 0] - lo[0]) / edge)) + 1  # +1: room for the -1 offset
        c1 = np.int64(np.floor((points[i, 1] - lo[1]) / edge)) + 1
        c2 = np.int64(np.floor((points[i, 2] - lo[2]) / edge)) + 1
        out[s] = (c0 * d1 + c1) * d2 + c2


#: Digits of the radix sort of cell keys, and the widest keys it sorts (4 passes); wider keys
#: (a grid of more than 2**44 cells) take numpy's quicksort and :func:`_sort_runs`.
_RADIX_DIGIT = 11
_RADIX_BITS = 44


@numba.njit(cache=True)
def _radix_order(keys, bits):  # pragma: no cover - compiled
    """The stable argsort of the non-negative ``keys`` (below ``2**bits``; overwritten) and the
    sorted keys: a least-significant-digit radix sort, ``_RADIX_DIGIT`` bits a pass (a
    million keys of 18 bits: 0.02 s, where numpy's quicksort alone takes 0.04 s)."""
    n = keys.shape[0]
    order = np.arange(n)
    order_next = np.empty(n, dtype=np.int64)
    keys_next = np.empty(n, dtype=np.int64)
    size = 1 << _RADIX_DIGIT
    shift = 0
    while shift < bits:
        count = np.zeros(size + 1, dtype=np.int64)
        for i in range(n):
            count[((keys[i] >> shift) & (size - 1)) + 1] += 1
        for d in range(size):
            count[d + 1] += count[d]
        for i in range(n):
            d = (keys[i] >> shift) & (size - 1)
            p = count[d]
            count[d] = p + 1
            order_next[p] = order[i]
            keys_next[p] = keys[i]
        order, order_next = order_next, order
        keys, keys_next = keys_next, keys
        shift += _RADIX_DIGIT
    return order, keys


@numba.njit(cache=True)
def _sort_runs(order, first):  # pragma: no cover - compiled
    """Sort ``order`` (distinct indices) within each run ``first[i - 1]:first[i]`` (from 0, to
    the end), in place: insertion for short runs, numba's quicksort for long ones."""
    n_runs = first.shape[0] + 1
    for r in range(n_runs):
        lo = 0 if r == 0 else first[r - 1]
        hi = order.shape[0] if r == n_runs - 1 else first[r]
        if hi - lo > 32:
            order[lo:hi].sort()
            continue
        for i in range(lo + 1, hi):
            x = order[i]
            j = i
            while j > lo and order[j - 1] > x:
                order[j] = order[j - 1]
                j -= 1
            order[j] = x


def sort_cells(points, idx, edge, *, anchored: bool = True):
    """The points ``points[idx]`` (finite, at least one) grouped by their cell of a grid of cubes of edge ``edge``.

    Returns ``(order, keys_u, starts, stops, dims, lo)``: ``idx[order]`` are the points in cell
    order; ``keys_u`` the occupied cells' keys ``(i * dims[1] + j) * dims[2] + k`` (cell numbers
    from 1, so that the key offsets of the 26 cells around any cell stay in the grid), cell
    ``c`` holding the sorted points ``starts[c]:stops[c]``; ``lo`` the grid's lowest corner
    (cell numbers ``floor((p - lo) / edge) + 1``, at most ``dims - 2``). None when the grid
    would have more than 2**62 cells (``edge`` tiny against the extent). The keys are computed
    in one compiled pass (a million points: 8 MB, where the coordinates' floor and integer
    copies were 80 MB of temporaries). Inside :func:`grid_origin` (and ``anchored``) ``lo``
    is that origin, which must not lie above any of the points.
    """
    lo, hi, top = _extent(points, idx, float(edge))
    origin = _ORIGIN.get() if anchored else None
    if origin is not None:
        if np.any(origin > lo):
            raise ValueError(f"the grid origin {origin.tolist()} lies above a point's coordinates "
                             f"(lowest corner {lo.tolist()}); give a corner at or below every point")
        lo = origin
        top = np.floor((hi - lo) / float(edge))
    dims_f = top + 3  # in float, before an int64 cast could overflow
    if float(dims_f[0]) * float(dims_f[1]) * float(dims_f[2]) > 2.0**62:
        return None
    dims = top.astype(np.int64) + 3
    keys = np.empty(len(idx), dtype=np.int64)
    _keys(points, idx, lo, float(edge), dims[1], dims[2], keys)
    bits = int(keys.max()).bit_length() if len(keys) else 0
    radix = bits <= _RADIX_BITS  # keys of a few digits (a grid of up to 2**44 cells): a radix sort
    if radix:
        order, keys_sorted = _radix_order(keys, bits)
    else:  # numpy's (vectorised) quicksort, then each cell's points put back in index order
        order = np.argsort(keys, kind="quicksort")
        keys_sorted = keys[order]
    del keys
    first = np.flatnonzero(keys_sorted[1:] != keys_sorted[:-1]) + 1
    if not radix:
        _sort_runs(order, first)
    starts = np.concatenate([[0], first]).astype(np.int64)
    stops = np.concatenate([first, [len(keys_sorted)]]).astype(np.int64)
    return order, keys_sorted[starts], starts, stops, dims, lo


def cell_offsets(dims):
    """Key offsets of the 27 cells around a cell (itself included) of a grid of ``dims``,
    in (x, y, z) order with z fastest."""
    return np.array([(dx * dims[1] + dy) * dims[2] + dz
                     for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)], dtype=np.int64)


@numba.njit(cache=True)
def _take_rows(points, rows, out):  # pragma: no cover - compiled
    for i in range(rows.shape[0]):
        r = rows[i]
        for a in range(points.shape[1]):
            out[i, a] = points[r, a]


def take_rows(points, rows, out=None):
    """``points[rows]`` of a 2-D float64 array, as a new C-contiguous array (or into ``out``,
    float64, ``len(rows)`` rows): the cell order's copy of the points every grid reads.
    numpy's fancy indexing of rows goes through its general iterator on one core (a million
    rows in cell order: 0.16 s); this is a parallel copy (0.03 s)."""
    rows = np.asarray(rows, dtype=np.int64)
    if out is None:
        out = np.empty((len(rows), points.shape[1]), dtype=np.float64)
    _take_rows(np.asarray(points, dtype=np.float64), rows, out)
    return out


def _index_dtype(n: int):
    """Index dtype of CSR rows over ``n`` points."""
    return np.int32 if n < np.iinfo(np.int32).max else np.int64


def _prepare(points, idx, radius):
    """Points ``points[idx]`` sorted by their cell of edge ``radius``, the cells' keys and ranges,
    the 27 key offsets; None when the grid would be degenerate (radius tiny against the extent)."""
    cells = sort_cells(points, idx, radius)
    if cells is None:
        return None
    order, keys_u, starts, stops, dims, _ = cells
    offsets = cell_offsets(dims)
    sorted_pts = take_rows(points, idx[order])
    r2 = float(radius) * float(radius)
    return sorted_pts, keys_u, starts, stops, offsets, r2, order


def _count(grid):
    """Row sizes of the sorted points of the prepared grid (the counting pass of :func:`_scan`)
    and the caller's indices of the sorted points, in the CSR index dtype."""
    sorted_pts, keys_u, st, sp_, offsets, r2, order = grid
    dtype = _index_dtype(len(sorted_pts))
    counts = np.empty(len(sorted_pts), dtype=np.int64)
    relabel = order.astype(dtype)
    _scan(sorted_pts, keys_u, st, sp_, offsets, r2, np.zeros(0, dtype=np.int64), relabel,
          np.zeros(1, dtype=dtype), counts)
    return counts, relabel


def _fill(grid):
    """CSR rows of the prepared grid, in the order of ``points`` given to :func:`_prepare`."""
    sorted_pts, keys_u, st, sp_, offsets, r2, order = grid
    n = len(sorted_pts)
    counts, relabel = _count(grid)
    # rows in the caller's order: row of point order[s] holds counts[s] entries
    counts_orig = np.empty(n, dtype=np.int64)
    counts_orig[order] = counts
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts_orig, out=indptr[1:])
    out = np.empty(int(indptr[-1]), dtype=relabel.dtype)
    _scan(sorted_pts, keys_u, st, sp_, offsets, r2, indptr[:-1][order], relabel, out, counts)
    return indptr, out
