"""The first run's graph kernels: :func:`.graph._tied_lengths`, :func:`.graph._class_counts` and
:func:`.graph.bounded_dijkstra` in numpy and scipy, for a process whose numba cache does not hold
them yet (:mod:`._first_run`).

The same results, bit for bit (``tests/core/test_graph_numpy.py``):

- the edge lengths are :func:`.edgelength.edge_length`'s expression on arrays
  (the same differences, the same order of the squared sum, IEEE square roots,
  the same float32 test);
- the tied lengths come in the kernel's order (rows in order, each row's edges
  in order);
- the class counts are ``np.bincount``'s integer counts;
- the ring means are the kernel's sums, each row's in its order (the point's value, then its
  neighbours' one at a time: all rows in step, longest first, never numpy's pairwise ``sum``);
- the distances are scipy's Dijkstra (``scipy.sparse.csgraph.dijkstra``,
  ``limit``, ``min_only``) on those lengths: the same sums ``d + w`` and the
  same inclusive limit, and in floating point a node's distance does not depend
  on which of equal keys is settled first (``d + w >= d`` for ``w >= 0``: a
  node settled later never lowers one settled before it), so the distances are
  the kernel's whatever the heap's order of ties.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .edgelength import FLOAT32, STORED, STRUCTURE

__all__ = [
    "edge_lengths",
    "tied_lengths_numpy",
    "class_counts_numpy",
    "dijkstra_numpy",
    "ring_mean_all_numpy",
]


def edge_lengths(points, mode, i, j, w):
    """:func:`.edgelength.edge_length` of the edges ``i[e]``-``j[e]`` stored with weights ``w``."""
    if mode == STORED:
        return w.astype(np.float64)
    dx = points[i, 0] - points[j, 0]
    dy = points[i, 1] - points[j, 1]
    dz = points[i, 2] - points[j, 2]
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    if mode == STRUCTURE:
        return d
    assert mode == FLOAT32
    return np.where(d.astype(np.float32) == w, d, w.astype(np.float64))


def _rows(indptr, edges):
    """The row of each edge position ``edges`` of a CSR graph."""
    return np.searchsorted(indptr, edges, side="right") - 1


def tied_lengths_numpy(indptr, indices, data, points, mode, v, tied):
    """:func:`.graph._tied_lengths` (the same arguments, the same array)."""
    e = np.flatnonzero(data == v)
    assert len(e) == tied
    return edge_lengths(points, mode, _rows(indptr, e), indices[e], data[e])


def class_counts_numpy(data):
    """:func:`.graph._class_counts`: how many edges of each ``uint8`` class (int64, 256)."""
    return np.bincount(data, minlength=256).astype(np.int64)


def dijkstra_numpy(indptr, indices, weights, points, mode, sources, limit, dist) -> bool:
    """:func:`.graph.bounded_dijkstra` (the same arguments; ``dist`` written in place); False,
    with nothing written, for a graph with a negative or NaN length (scipy refuses negative
    ones: the kernel then runs)."""
    n = dist.shape[0]
    lengths = edge_lengths(points, mode, _rows(indptr, np.arange(len(indices))), indices, weights)
    if len(lengths) and not lengths.min() >= 0.0:
        return False
    if len(sources) == 0:
        return True
    g = sp.csr_matrix((lengths, indices, indptr), shape=(n, n))
    dist[:] = dijkstra(g, directed=True, indices=sources, limit=limit, min_only=True)
    return True


def ring_mean_all_numpy(indptr, indices, values, out):
    """:func:`.graph.ring_mean_all` (the same arguments, ``out`` written)."""
    indptr = np.asarray(indptr, dtype=np.int64)
    deg = np.diff(indptr)
    acc = np.array(values, dtype=np.float64)
    rows = np.argsort(-deg, kind="stable")  # longest first: step j's rows a prefix
    first, d = indptr[rows], deg[rows]
    live = len(d) - np.searchsorted(d[::-1], np.arange(int(d[0]) if len(d) else 0), side="right")
    for j, c in enumerate(live.tolist()):
        acc[rows[:c]] += values[indices[first[:c] + j]]
    out[:] = acc / (deg + 1)  # the point itself counts
