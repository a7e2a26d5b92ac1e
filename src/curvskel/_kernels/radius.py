"""Exact fixed-radius neighbourhoods of an unstructured cloud on the hashed cell grid of :mod:`.cellgrid`.

Cells of edge ``radius``: every neighbour of a point lies in its own cell or
one of the 26 around it. The CSR rows are written in two compiled passes
(count, then fill), so the only large array is the result itself (a kd-tree's
``query_pairs`` holds every pair twice in int64 first). The curvature needs
no lists at all: :meth:`RadiusCells.pca` sums each neighbourhood straight
from the cells. Where the grid would be degenerate the rows come from a
kd-tree's pairs (:func:`_scatter_pairs`).
"""

from __future__ import annotations

import numba
import numpy as np

from ._first_run import use_peer
from .cellgrid import (
    _around,
    _index_dtype,
    cell_candidates,
    cell_offsets,
    in_ball,
    sort_cells,
    take_rows,
)
from .eigen import NO_MOMENTS, add_centred, eig3_moments
from .moments_numpy import radius_moments_numpy

__all__ = ["RadiusCells"]


@numba.njit(cache=True)
def _scan_task(
    c, sorted_pts, keys_u, starts, stops, offsets, r2, row_start, relabel, out, counts
):  # pragma: no cover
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
def _scan(
    sorted_pts, keys_u, starts, stops, offsets, r2, row_start, relabel, out, counts
):  # pragma: no cover
    """Count (``row_start`` empty) or write the neighbours of every point.

    Points are visited in cell order (``sorted_pts``), one cell at a time (its
    27 cells looked up once for all its points); the row of sorted point ``s``
    starts at ``row_start[s]`` and its entries are ``relabel`` (the caller's
    indices), so the result is written once, in place.
    """
    for c in numba.prange(keys_u.shape[0]):  # the body compiled once: see compiling.py
        _scan_task(
            np.int64(c),
            sorted_pts,
            keys_u,
            starts,
            stops,
            offsets,
            r2,
            row_start,
            relabel,
            out,
            counts,
        )


@numba.njit(cache=True)
def _moments_task(
    c, sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts
):  # pragma: no cover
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
        eig3_moments(
            sums[0], sums[1], sums[2], sums[3], sums[4], sums[5], m, a, v, evals, normals, g
        )


@numba.njit(parallel=True, cache=True)
def _moments(
    sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts
):  # pragma: no cover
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
        _moments_task(
            np.int64(c),
            sorted_pts,
            keys_u,
            starts,
            stops,
            offsets,
            r2,
            gid,
            coords,
            evals,
            normals,
            counts,
        )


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
        grid = _prepare(
            np.ascontiguousarray(points, dtype=np.float64), np.asarray(idx, dtype=np.int64), radius
        )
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
        # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
        moments = radius_moments_numpy if use_peer(_moments, len(gid)) else _moments
        moments(sorted_pts, keys_u, starts, stops, offsets, r2, gid, coords, evals, normals, counts)
        return evals, normals, counts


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
    _scan(
        sorted_pts,
        keys_u,
        st,
        sp_,
        offsets,
        r2,
        np.zeros(0, dtype=np.int64),
        relabel,
        np.zeros(1, dtype=dtype),
        counts,
    )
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


@numba.njit(cache=True)
def _scatter_pairs(pairs, starts, out):  # pragma: no cover - compiled
    """Counting sort of the symmetric pairs into CSR rows, each row led by its own point."""
    fill = starts[:-1].copy()
    for i in range(fill.shape[0]):
        out[fill[i]] = i
        fill[i] += 1
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        out[fill[a]] = b
        fill[a] += 1
        out[fill[b]] = a
        fill[b] += 1
