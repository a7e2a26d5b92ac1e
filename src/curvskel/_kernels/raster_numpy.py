"""The first run's raster holes: :func:`.raster._closed_holes` in numpy and scipy, for a process
whose numba cache does not hold it yet (:mod:`._first_run`).

Boolean operations only, so "the same" is the same cells: the 3 x 3 dilation
as the OR of the nine shifts of the raster padded with False, the erosion as
the AND of the nine shifts of that (a cell on the array's edge never
survives), and the outside as the 4-connected pieces of the closed raster's
False cells (``scipy.sparse.csgraph.connected_components`` on their grid
graph) that hold a cell of the array's edge; a hole is a False cell of no
such piece (``tests/core/test_raster_numpy.py``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["closed_holes_numpy"]


def _shifts(padded, h, w):
    return [padded[a : a + h, b : b + w] for a in range(3) for b in range(3)]


def closed_holes_numpy(raster):
    """:func:`.raster._closed_holes`: ``(closed, holes)``, the same cells."""
    raster = np.asarray(raster, dtype=bool)
    h, w = raster.shape
    if h * w >= 2**31:
        raise ValueError("closed_holes: a raster of at most 2**31 - 1 cells")
    grown = np.logical_or.reduce(_shifts(np.pad(raster, 1), h, w))
    closed = np.zeros((h, w), dtype=bool)
    if h > 2 and w > 2:
        closed[1:-1, 1:-1] = np.logical_and.reduce(_shifts(grown, h - 2, w - 2))
    free = ~closed
    if h * w == 0:
        return closed, free
    ids = np.arange(h * w).reshape(h, w)
    right = free[:, :-1] & free[:, 1:]
    down = free[:-1, :] & free[1:, :]
    a = np.concatenate([ids[:, :-1][right], ids[:-1, :][down]])
    b = np.concatenate([ids[:, 1:][right], ids[1:, :][down]])
    graph = sp.csr_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(h * w, h * w))
    _, label = connected_components(graph, directed=False)
    edge = np.zeros((h, w), dtype=bool)
    edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
    outside_labels = np.unique(label[(edge & free).ravel()])
    outside = free & np.isin(label, outside_labels).reshape(h, w)
    return closed, free & ~outside
