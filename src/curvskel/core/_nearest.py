"""k nearest neighbours of listed points: the cell grid, and a kd-tree for the rows it cannot
settle (private; :mod:`curvskel.core.neighbors` is the public side)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._kernels.knn import knn_rows

__all__ = ["morton_order", "nearest_rows"]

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


def _nearest(points, idx, k, out, at=None, visit=None, moments=None):
    """:func:`nearest_rows`, and the rows (positions into ``out``) the kd-tree answered, and
    whether ``visit`` (``len(idx)`` entries, without ``at``) got the points in the grid's
    cell order (not when the grid is degenerate). ``moments`` (a ``KnnMoments``, without
    ``at``) gets the PCA of the rows the grid settled.

    A cell grid settles (nearly) every row exactly (``_kernels.knn.knn_rows``); a
    kd-tree of the valid points answers the rest, in blocks, so that the
    distances and int64 indices it returns never exist for the whole cloud.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    idx = np.asarray(idx, dtype=np.int64)
    rest = knn_rows(pts, idx, k, out, probes=None if at is None else np.asarray(at, dtype=np.int64),
                    visit=visit, moments=moments)
    spatial = rest is not None and visit is not None and at is None
    if rest is None:
        rest = np.arange(len(out))
    if rest.size:
        order = morton_order(pts[idx])
        tree = _tree(pts[idx[order]])
        back = order.astype(out.dtype)
        target = idx.astype(out.dtype)
        for start in range(0, len(rest), _QUERY_BLOCK):
            rows = rest[start:start + _QUERY_BLOCK]
            _, found = tree.query(pts[idx[rows if at is None else at[rows]]], k=k, workers=-1)
            out[rows] = target[back[found]]
    return out, rest, spatial
