"""k nearest neighbours of listed points: the cell grid, and a kd-tree for the rows it cannot
settle (private; :mod:`curvskel.core.neighbors` is the public side)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._kernels.knn import knn_rows

__all__ = ["KnnCells", "morton_order", "nearest_rows"]

#: kd-tree queries per block (bounds the temporary arrays of a k-NN search).
_QUERY_BLOCK = 65_536


def morton_order(points) -> NDArray[np.int64]:
    """Permutation that sorts ``points`` along a Morton (Z-order) curve.

    Neighbours in space become neighbours in memory, so a kd-tree built and
    queried in this order touches far fewer cache lines: on a million points
    in random order the search runs about twice as fast. The results do not
    depend on it (only the order of equidistant neighbours may change).
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    lo = pts.min(axis=0)
    span = float(np.ptp(pts, axis=0).max()) or 1.0
    q = np.minimum(((pts - lo) / span * (2**21 - 1)).astype(np.uint64), np.uint64(2**21 - 1))
    code = np.zeros(len(pts), dtype=np.uint64)
    for axis in range(3):
        x = q[:, axis]
        x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
        code |= x << np.uint64(axis)
    return np.argsort(code, kind="stable")


def _tree(points):
    # points arrive Morton-sorted: the sliding-midpoint (unbalanced) build is
    # faster and its queries no slower. Imported here: scipy.spatial loads
    # scipy.special and the rotations (0.2 s of a command's start), and the
    # common path (k-NN on the cell grid) does not need it.
    from scipy.spatial import cKDTree

    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def nearest_rows(points, idx, k, out, at=None):
    """The ``k`` nearest of the valid points ``idx`` (the point itself first, then by
    distance; the caller's indices) into ``out``: row ``j`` for ``idx[j]``, or with ``at``
    (distinct positions into ``idx``) for ``idx[at[j]]``. Returns ``out``.
    """
    return _nearest(points, idx, k, out, at)[0]


def _nearest(points, idx, k, out, at=None, visit=None):
    """:func:`nearest_rows`, and the rows (positions into ``out``) the kd-tree answered, and
    whether ``visit`` (``len(idx)`` entries, without ``at``) got the points in the grid's
    cell order (not when the grid is degenerate).

    A cell grid settles (nearly) every row exactly (``_kernels.knn.knn_rows``); a
    kd-tree of the valid points answers the rest, in blocks, so that the
    distances and int64 indices it returns never exist for the whole cloud.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    idx = np.asarray(idx, dtype=np.int64)
    rest = knn_rows(
        pts, idx, k, out, probes=None if at is None else np.asarray(at, dtype=np.int64), visit=visit
    )
    spatial = rest is not None and visit is not None and at is None
    if rest is None:
        rest = np.arange(len(out))
    if rest.size:
        _tree_rows(pts, idx, k, out, rest, rest if at is None else at[rest])
    return out, rest, spatial


def _tree_rows(pts, idx, k, out, rows, at):
    """Rows ``rows`` of ``out``: the ``k`` nearest of the points ``idx[at]`` from a kd-tree of
    the points ``idx``, in blocks (the distances and int64 indices it returns never exist
    for the whole cloud)."""
    order = morton_order(pts[idx])
    tree = _tree(pts[idx[order]])
    back = order.astype(out.dtype)
    target = idx.astype(out.dtype)
    for start in range(0, len(rows), _QUERY_BLOCK):
        block = slice(start, start + _QUERY_BLOCK)
        _, found = tree.query(pts[idx[at[block]]], k=k, workers=-1)
        out[rows[block]] = target[back[found]]


class KnnCells:
    """The k nearest neighbours of a cloud's valid points, implied by the cell grid that found
    them and not listed (a million points' k = 30 table is 114 MB), as ``RadiusCells`` imply
    radius balls: the search takes each row's PCA (``moments``) and the distance to its
    farthest neighbour (``far``); the sorted rows of a few points (:meth:`rows`: the sampled
    probes of the spacing and noise estimates) or all of them (:meth:`lists`) are found
    again on the kept grid, the very rows of the first search (the same cells, scan and
    ties); the few rows the grid cannot settle are the kd-tree's, kept.
    """

    def __init__(self, grid, idx, n, coords, far, tree_rows, tree_table):
        self._grid = grid
        self.idx = idx  # valid points, in the caller's indexing (ascending)
        self.n = n  # rows, valid or not
        self.k = grid.k
        self._coords = coords  # the coordinate array the distances in `far` were measured in
        self._far = far
        self._tree_rows = tree_rows  # caller's indices of the kd-tree's rows (ascending) ...
        self._tree_table = tree_table  # ... and those rows

    @classmethod
    def build(cls, points, idx, k, n, moments):
        """For the points ``points[idx]`` (all valid) of an ``n``-row cloud, their PCA into
        ``moments`` (a ``KnnMoments`` of ``points``); None if the grid is degenerate."""
        from .._kernels.cellgrid import _index_dtype
        from .._kernels.eigen import pca_rows
        from .._kernels.knn import farthest, knn_grid, knn_query

        coords, points = points, np.ascontiguousarray(points, dtype=np.float64)
        grid = knn_grid(points, idx, k, _index_dtype(n))
        if grid is None:
            return None
        far = np.zeros(n)
        rest = knn_query(grid, np.empty((0, k), dtype=grid.relabel.dtype), moments=moments, far=far)
        tree_rows = idx[rest]
        table = np.empty((len(rest), k), dtype=np.int64)
        if rest.size:  # sparse corners, outliers: the kd-tree's rows, their PCA and reach gathered
            _tree_rows(points, idx, k, table, np.arange(len(rest)), rest)
            counts = np.zeros(n, dtype=np.int64)
            counts[tree_rows] = k  # (ascending, as the table's rows)
            indptr = np.concatenate([[0], np.cumsum(counts)])
            pca_rows(
                points, indptr, table.reshape(-1), moments.evals, moments.normals, visit=tree_rows
            )
            farthest(points, indptr, table.reshape(-1), tree_rows, np.zeros(0, dtype=np.bool_), far)
        return cls(grid, idx, n, coords, far, tree_rows, table)

    def counts(self) -> NDArray[np.int64]:
        counts = np.zeros(self.n, dtype=np.int64)
        counts[self.idx] = self.k
        return counts

    def radii(self, points, rows=None):
        """As ``Neighborhoods.radii`` (the distances the search measured), or None for another
        coordinate array than the one searched."""
        if points is not self._coords:
            return None
        if rows is None:
            return self._far.copy()
        out = np.full(self.n, np.nan)
        out[rows] = self._far[rows]
        return out

    def rows(self, rows, k) -> NDArray[np.int64]:
        """The first ``k`` (at most the grid's) of the sorted rows of the valid points ``rows``."""
        return self._query(np.asarray(rows, dtype=np.int64), np.int64)[:, :k]

    def lists(self):
        """``(indptr, indices)`` of every row."""
        table = self._query(None, self._grid.relabel.dtype)
        return np.concatenate([[0], np.cumsum(self.counts())]), table.reshape(-1)

    def _query(self, rows, dtype):
        """The sorted rows of the valid points ``rows`` (None: all), found again on the grid; the
        kd-tree's where the grid cannot settle them (kept from the search)."""
        from .._kernels.knn import knn_query

        probes = None if rows is None else np.searchsorted(self.idx, rows)
        table = np.empty((len(self.idx) if rows is None else len(rows), self.k), dtype=dtype)
        rest = knn_query(self._grid, table, probes)
        if rest.size:
            who = self.idx[rest] if rows is None else rows[rest]
            kept = np.zeros(len(who), dtype=bool)
            if len(self._tree_rows):
                at = np.minimum(np.searchsorted(self._tree_rows, who), len(self._tree_rows) - 1)
                kept = self._tree_rows[at] == who
                table[rest[kept]] = self._tree_table[at[kept]]
            if not kept.all():  # (the search settled them all the same way: not expected)
                lost = rest[~kept]
                _tree_rows(
                    self._coords,
                    self.idx,
                    self.k,
                    table,
                    lost,
                    lost if probes is None else probes[lost],
                )
        return table
