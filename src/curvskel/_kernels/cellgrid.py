"""The hashed cell grid of an unstructured cloud: its points sorted by cell, the cells around a cell.

Cells of edge ``edge`` (a search radius, an octree leaf): every point within
that distance of a point lies in its own cell or one of the 26 around it.
The points are sorted by cell key (:func:`sort_cells`), and the 27 cells
around a cell are looked up once for all its points (:func:`_around`), or
walked column by column over consecutive cells (:func:`around_walk`).
:mod:`.radius` finds fixed-radius neighbourhoods on it, :mod:`.knn` the k
nearest neighbours, :mod:`.voxelgraph` the octree's 26-adjacency.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar

import numba
import numpy as np

from ._first_run import use_peer
from .cells_numpy import radix_order_numpy

__all__ = [
    "around_start",
    "around_walk",
    "cell_candidates",
    "cell_offsets",
    "current_origin",
    "grid_origin",
    "sort_cells",
    "take_rows",
]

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
    token = _ORIGIN.set(
        None if origin is None else np.asarray(origin, dtype=np.float64).reshape(3).copy()
    )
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
            raise ValueError(
                f"the grid origin {origin.tolist()} lies above a point's coordinates "
                f"(lowest corner {lo.tolist()}); give a corner at or below every point"
            )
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
        # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
        radix_order = radix_order_numpy if use_peer(_radix_order, len(keys)) else _radix_order
        order, keys_sorted = radix_order(keys, bits)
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
    return np.array(
        [
            (dx * dims[1] + dy) * dims[2] + dz
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            for dz in (-1, 0, 1)
        ],
        dtype=np.int64,
    )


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
