"""Exact k nearest neighbours of an unstructured cloud on the hashed cell grid of :mod:`.cellgrid`.

Cells hold about ``0.75 k`` points, so a point's ``k``-th neighbour on a
surface or in a volume lies within the 27 cells around its own. A cell's
candidates (the points of those 27 cells) are copied once into contiguous
coordinate arrays for all its points; each point's squared distances to
them are one straight, vectorisable loop. The ``k - 1`` nearest are then
selected among the candidates within a guess (1.25 x the previous point's
``k``-th distance): a stable counting pass into as many buckets as
candidates (the squared distances of a surface's neighbours spread about
evenly up to the guess) leaves them nearly sorted, and an insertion into
the sorted head finishes the order. Every step is stable, so among equal
distances the candidate met first in the scan (cells in offset order,
points in cell order) comes first and wins a tie at the ``k``-th place.

While a row's neighbours are at hand in those arrays, the covariance of the
row can be taken too (:class:`KnnMoments`): the sums the gathered kernel
(``eigen.pca_rows``) takes, in its order, so the same bits, without reading
the million rows and their coordinates again.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from ._first_run import use_peer
from .cellgrid import _extent, cell_candidates, cell_offsets, sort_cells, take_rows
from .edgelength import squared_distance
from .eigen import eig3_moments
from .knn_numpy import knn_numpy

__all__ = ["KnnGrid", "KnnMoments", "farthest", "knn_grid", "knn_query", "knn_rows"]

#: Cells a thread takes at a time (the guess carries over from one cell to the next).
_CHUNK = 64


@numba.njit(cache=True, inline="always")
def _partial_sort(keys, vals, n, m):  # pragma: no cover - compiled
    """The ``m`` smallest of ``keys[:n]`` (with their ``vals``) sorted into ``keys[:m]``, stably:
    insertion into the sorted head, each value after the head compared with its last."""
    for i in range(n):
        key, val = keys[i], vals[i]
        if i >= m:
            if key >= keys[m - 1]:
                continue
            j = m - 1
        else:
            j = i
        while j > 0 and keys[j - 1] > key:
            keys[j] = keys[j - 1]
            vals[j] = vals[j - 1]
            j -= 1
        keys[j] = key
        vals[j] = val


@numba.njit(cache=True, inline="always")
def _bucket_pass(keys, vals, n, out_keys, out_vals, bucket):  # pragma: no cover - compiled
    """``keys[:n]`` (non-negative) and their ``vals`` into ``out_*[:n]`` ordered by ``n`` equal
    buckets of ``[0, max key]``, stably (a counting sort; ``bucket`` holds ``n + 1`` counters)."""
    top = 0.0
    for j in range(n):
        top = max(top, keys[j])
    scale = n / top if top > 0.0 else 0.0
    for b in range(n + 1):
        bucket[b] = 0
    for j in range(n):
        bucket[min(np.int64(keys[j] * scale), n - 1) + 1] += 1
    for b in range(n):
        bucket[b + 1] += bucket[b]
    for j in range(n):
        b = min(np.int64(keys[j] * scale), n - 1)
        p = bucket[b]
        out_keys[p] = keys[j]
        out_vals[p] = vals[j]
        bucket[b] = p + 1


@numba.njit(cache=True)
def _knn_chunk(
    chunk,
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
):  # pragma: no cover - compiled
    """Chunk ``chunk`` of :func:`_knn`: the ``k`` nearest points of the sorted points in
    ``cells`` among the 27 cells around their own (those with ``rowpos[s] >= 0``; the others
    are skipped).

    Row ``rowpos[s]`` of ``out`` (unless it has no rows) gets the point itself,
    then the ``k - 1`` nearest others by increasing distance (stable: see the
    module notes), as ``relabel`` indices; ``far[relabel[s]]`` (unless empty)
    the distance to the farthest of them. ``settled[s]``: whether the ``k``-th is provably
    nearer than anything outside those cells (the border of the 3 x 3 x 3
    block lies at least one cell edge away; no border is needed on a side
    beyond which no cell is occupied).

    With ``evals`` and ``normals`` of one row per caller index (else empty),
    a settled row's PCA goes to row ``relabel[s]`` of them: centred sums over
    the point itself and its neighbours in the row's order, as ``pca_rows``.
    """
    need = k - 1
    with_moments = evals.shape[0] > 0
    with_table = out.shape[0] > 0
    with_far = far.shape[0] > 0
    guess = np.inf  # the previous point's k-th distance (squared), widened: a filter
    for task in range(chunk * _CHUNK, min((chunk + 1) * _CHUNK, cells.shape[0])):
        c = cells[task]
        cx, cy, cz, cand, own = cell_candidates(sorted_pts, keys_u, starts, stops, offsets, c)
        n_cand = cand.shape[0]
        d2 = np.empty(n_cand)
        buf_d, buf_j = np.empty(n_cand), np.empty(n_cand, dtype=np.int64)
        sel_d, sel_j = np.empty(n_cand), np.empty(n_cand, dtype=np.int64)
        bucket = np.empty(n_cand + 1, dtype=np.int64)
        mat = np.empty((3, 3))  # the eigen-solver's scratch
        vec = np.empty((3, 3))
        for s in range(starts[c], stops[c]):
            if rowpos[s] < 0:
                continue
            px, py, pz = sorted_pts[s, 0], sorted_pts[s, 1], sorted_pts[s, 2]
            for j in range(n_cand):
                dx = cx[j] - px
                dy = cy[j] - py
                dz = cz[j] - pz
                d2[j] = dx * dx + dy * dy + dz * dz
            me = own + s - starts[c]  # the point itself, left out
            # the candidates within the guess (all of them when it is infinite or too tight)
            n_buf = 0
            for attempt in range(2):
                limit = guess if attempt == 0 else np.inf
                n_buf = 0
                for j in range(n_cand):
                    dj = d2[j]
                    buf_d[n_buf] = dj
                    buf_j[n_buf] = j
                    n_buf += (dj <= limit) & (j != me)
                if n_buf >= need or limit == np.inf:
                    break
            found = min(n_buf, need)
            worst = np.inf
            if found > 0:
                _bucket_pass(buf_d, buf_j, n_buf, sel_d, sel_j, bucket)
                _partial_sort(sel_d, sel_j, n_buf, found)
                if found == need:
                    worst = sel_d[need - 1]
                    guess = worst * 1.5625  # 1.25 x the distance
            g = np.inf
            for a in range(3):
                x = sorted_pts[s, a]
                cell = np.int64(np.floor((x - lo[a]) / edge)) + 1  # as _keys numbers it
                if cell - 1 > 1:
                    g = min(g, x - (lo[a] + (cell - 2) * edge))
                if cell + 1 < top[a] + 1:
                    g = min(g, lo[a] + (cell + 1) * edge - x)
            g -= slack
            ok = found == need and (need == 0 or g == np.inf or (g > 0.0 and worst <= g * g))
            settled[s] = ok
            if ok:
                if with_table:
                    r = rowpos[s]
                    out[r, 0] = relabel[s]
                    for j in range(need):
                        out[r, j + 1] = relabel[cand[sel_j[j]]]
                if with_far:
                    far[relabel[s]] = np.sqrt(worst)
                if with_moments:
                    mx, my, mz = 0.0 + px, 0.0 + py, 0.0 + pz
                    for j in range(need):
                        q = sel_j[j]
                        mx += cx[q]
                        my += cy[q]
                        mz += cz[q]
                    mx /= k
                    my /= k
                    mz /= k
                    dx, dy, dz = px - mx, py - my, pz - mz
                    sxx, sxy, sxz = 0.0 + dx * dx, 0.0 + dx * dy, 0.0 + dx * dz
                    syy, syz, szz = 0.0 + dy * dy, 0.0 + dy * dz, 0.0 + dz * dz
                    for j in range(need):
                        q = sel_j[j]
                        dx, dy, dz = cx[q] - mx, cy[q] - my, cz[q] - mz
                        sxx += dx * dx
                        sxy += dx * dy
                        sxz += dx * dz
                        syy += dy * dy
                        syz += dy * dz
                        szz += dz * dz
                    eig3_moments(
                        sxx, sxy, sxz, syy, syz, szz, k, mat, vec, evals, normals, relabel[s]
                    )


@numba.njit(parallel=True, cache=True)
def _knn(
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
):  # pragma: no cover - compiled
    """:func:`_knn_chunk` over the chunks of ``_CHUNK`` cells, in parallel (the loop's body a
    call, compiled once: numba types a parallel loop's body again for its threads, and the
    index as int64 finds the body's compiled signature there)."""
    for chunk in numba.prange((cells.shape[0] + _CHUNK - 1) // _CHUNK):
        _knn_chunk(
            np.int64(chunk),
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
        )


class KnnMoments:
    """The PCA of k-NN rows taken by the search itself (:func:`knn_query` with ``moments=``):
    ``evals`` (ascending) and ``normals`` (unoriented), one row per caller index (NaN where
    no row was taken), for the coordinate array ``coords`` they were taken from."""

    def __init__(self, coords):
        self.coords = coords
        self.evals = np.full((len(coords), 3), np.nan)
        self.normals = np.full((len(coords), 3), np.nan)

    def of(self, points):
        """``(evals, normals)`` when ``points`` is the very array they were taken from, else None."""
        return (self.evals, self.normals) if points is self.coords else None


@numba.njit(parallel=True, cache=True)
def farthest(points, indptr, indices, rows, last, out):  # pragma: no cover - compiled
    """Distance from each ``points[rows[t]]`` to its farthest listed neighbour; a row ``i``
    with ``last[i]`` (``last`` may be empty) is sorted by increasing distance, so only its
    last entry is measured (the same sum of squares, so the same distance)."""
    for t in numba.prange(rows.shape[0]):
        i = rows[t]
        best = 0.0
        first = indptr[i]
        if last.shape[0] > 0 and last[i] and indptr[i + 1] > first:
            first = indptr[i + 1] - 1
        for j in range(first, indptr[i + 1]):
            best = max(best, squared_distance(points, indices[j], i))
        out[i] = np.sqrt(best)


class KnnGrid(NamedTuple):
    """The hashed cell grid of a k-NN search (:func:`knn_grid`), kept for later queries."""

    k: int
    n: int  # points on the grid
    order: np.ndarray  # grid position -> position into idx
    keys_u: np.ndarray
    starts: np.ndarray
    stops: np.ndarray
    lo: np.ndarray
    edge: float
    top: np.ndarray
    offsets: np.ndarray
    sorted_pts: np.ndarray
    slack: float
    relabel: np.ndarray  # grid position -> caller's index


def knn_grid(points, idx, k, dtype):
    """The cell grid on which :func:`knn_query` finds the ``k`` nearest of the points
    ``points[idx]`` (finite) among themselves, the caller's indices as ``dtype``; None
    when it would be degenerate.

    The cell edge is chosen for about ``0.75 k`` points per occupied cell, which
    puts the ``k``-th neighbour of a point on a surface or in a volume within
    the 27 cells around its own.
    """
    lo, hi, _ = _extent(points, idx, 1.0)
    n = len(idx)
    spans = np.sort(hi - lo)[::-1]
    target = 0.75 * k
    # a first edge as if the points filled the two largest extents (a scan of a surface),
    # then up to two corrections from the cells actually occupied
    area = float(spans[0] * spans[1]) if spans[1] > 0 else float(spans[0] ** 2)
    edge = float(np.sqrt(target * max(area, 1e-300) / n)) if area > 0 else 1.0
    for _ in range(2):
        cells = sort_cells(points, idx, edge, anchored=False)
        if cells is None:
            return None
        per_cell = n / len(cells[1])
        if 0.5 * target <= per_cell <= 2.0 * target:
            break
        edge *= float(np.sqrt(target / per_cell))
    else:
        cells = sort_cells(points, idx, edge, anchored=False)
        if cells is None:
            return None
    order, keys_u, starts, stops, dims, lo = cells
    ids = idx[order]
    return KnnGrid(
        k,
        n,
        order,
        keys_u,
        starts,
        stops,
        lo,
        edge,
        (dims - 3).astype(np.float64),  # sort_cells'
        cell_offsets(dims),
        take_rows(points, ids),  # largest cell numbers
        1e-12 * (float((hi - lo).max()) + edge),
        ids.astype(dtype),
    )


def knn_query(grid: KnnGrid, out, probes=None, visit=None, moments=None, far=None):
    """:func:`knn_rows` on a grid from :func:`knn_grid`: into ``out`` (no rows: no table);
    ``moments`` (a :class:`KnnMoments` of the points; without ``probes``) gets the PCA of
    every settled row, ``far`` (caller's indices, optional) its farthest neighbour's distance.
    A first run whose numba cache lacks the kernel may run its numpy peer, the same search
    (:mod:`._first_run`, :mod:`.knn_numpy`)."""
    n = grid.n
    if visit is not None and probes is None:
        visit[:] = grid.relabel
    if probes is None:
        rowpos, todo = grid.order, np.arange(len(grid.keys_u))
    else:
        sorted_of = np.empty(n, dtype=np.int64)
        sorted_of[grid.order] = np.arange(n)
        at = sorted_of[np.asarray(probes, dtype=np.int64)]
        rowpos = np.full(n, -1, dtype=np.int64)
        rowpos[at] = np.arange(len(at))
        todo = np.unique(np.searchsorted(grid.starts, at, side="right") - 1)  # the probes' cells
    if moments is not None and probes is None:
        evals, normals = moments.evals, moments.normals
    else:
        evals = normals = np.empty((0, 3))
    settled = np.ones(n, dtype=np.bool_)
    search = knn_numpy if use_peer(_knn, n if probes is None else len(probes)) else _knn
    search(
        grid.sorted_pts,
        grid.keys_u,
        grid.starts,
        grid.stops,
        grid.offsets,
        grid.lo,
        grid.edge,
        grid.top,
        grid.slack,
        grid.k,
        grid.relabel,
        todo,
        rowpos,
        out,
        settled,
        evals,
        normals,
        np.empty(0) if far is None else far,
    )
    return np.sort(rowpos[~settled])


def knn_rows(points, idx, k, out, probes=None, visit=None):
    """Exact k nearest neighbours of the points ``points[idx]`` (finite) among themselves,
    on a hashed cell grid, into ``out`` (caller's indices, the point itself first, then by
    increasing distance): row ``j`` for ``idx[j]``, or with ``probes`` (distinct positions into
    ``idx``) row ``j`` for ``idx[probes[j]]`` only.

    Distances are squared sums ``dx * dx + dy * dy + dz * dz`` of the differences
    neighbour minus point, so a settled row's last entry is its farthest by that sum.
    ``visit`` (without ``probes``; ``len(idx)`` entries), when given, gets the rows'
    points ``idx[j]`` in the grid's cell order: a spatial order for later passes over
    the rows.

    The grid is :func:`knn_grid`'s. Returns the rows of ``out`` that could not be
    settled there (left unwritten: a sparse corner, an outlier), or None when
    the grid would be degenerate.
    """
    grid = knn_grid(points, idx, k, out.dtype)
    if grid is None:
        return None
    return knn_query(grid, out, probes, visit)
