"""The first run's cell-grid kernels: :func:`.cellgrid._radix_order`, :func:`.voxelgraph._largest_piece`
and :func:`.duplicates._duplicates` in numpy and scipy, for a process whose numba cache does not hold
them yet (:mod:`._first_run`).

Integer results, so "the same" is the same integers
(``tests/core/test_first_run_peers.py``): the radix sort is a stable sort of the keys,
``np.argsort(kind="stable")`` the one stable order; the largest piece is the largest sum of
points over the 26-connected pieces of the occupied voxels
(``scipy.sparse.csgraph.connected_components`` on the voxels' adjacency, found as the kernel
finds it: the cells at the 27 key offsets), and each voxel's points around the sum over those
27 cells; the duplicates the rows minus the distinct rows (``np.unique`` of the rows with
``-0.0`` made ``0.0``; a row with a NaN equals no row, as in the kernel's comparisons).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .knn_numpy import _around

__all__ = ["radix_order_numpy", "largest_piece_numpy", "duplicates_numpy"]


def radix_order_numpy(keys, bits):
    """:func:`.cellgrid._radix_order`: the stable argsort of ``keys`` and the sorted keys."""
    order = np.argsort(keys, kind="stable")
    return order, keys[order]


def largest_piece_numpy(keys_u, counts, forward, around_points):
    """:func:`.voxelgraph._largest_piece`: the points of the largest piece; ``around_points``
    written (each voxel's points and those of the occupied voxels among its 26 around)."""
    nv = len(keys_u)
    if nv == 0:
        return 0
    # the 27 offsets from the 4 forward columns: the column below each is its mirror image
    forward = np.asarray(forward, dtype=np.int64)
    columns = np.unique(np.r_[forward, -forward - 2, -1])  # the 9 columns' lowest cells
    offsets = (columns[:, None] + np.arange(3)).ravel()
    pos, hit = _around(keys_u, np.arange(nv, dtype=np.int64), offsets)
    a = np.repeat(np.arange(nv), hit.sum(axis=1))
    b = pos[hit]
    counts64 = np.asarray(counts, dtype=np.int64)
    around_points[:] = np.bincount(a, weights=counts64[b], minlength=nv).astype(np.int64)
    graph = sp.csr_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(nv, nv))
    _, label = connected_components(graph, directed=False)
    return int(np.bincount(label, weights=counts64).astype(np.int64).max())


def duplicates_numpy(points, table):
    """:func:`.duplicates._duplicates`: how many rows equal an earlier row."""
    pts = np.asarray(points, dtype=np.float64) + 0.0  # -0.0 -> 0.0
    ok = ~np.isnan(pts).any(axis=1)
    rows = pts[ok]
    if len(rows) == 0:
        return 0
    return int(len(rows) - len(np.unique(rows, axis=0)))
