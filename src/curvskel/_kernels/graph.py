"""Compiled graph tools on CSR arrays: ring means, a bounded Dijkstra, components, mask growth,
boundary tests, a priority flood, induced subgraphs, and the exact median edge of a float32 graph.

The footprint stage (:mod:`curvskel.core.footprint`) and the lobe split
(:mod:`curvskel.core.lobes`) run these on a frame's adjacency graph, many
times per frame, on the few points near one candidate: each is one compiled
pass over the rows it is given, never over the whole graph.

The adjacency graphs of :mod:`curvskel.core.adjacency` store their edge
lengths as float32, or (``lengths=False``, what ``analyze`` builds) only a
``uint8`` length class per edge; where a length is used,
:func:`~curvskel._kernels.edgelength.edge_length` takes it again from the
coordinates in float64, so distances along the graph are those of float64 weights.

References
----------
.. [1] Dijkstra, E.W.: A note on two problems in connexion with graphs.
   Numerische Mathematik 1, 269-271 (1959). DOI: 10.1007/BF01386390
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ._first_run import use_peer
from .cellgrid import _index_dtype
from .edgelength import FLOAT32, STORED, STRUCTURE, edge_length, length_points
from .graph_numpy import (
    class_counts_numpy,
    dijkstra_numpy,
    ring_mean_all_numpy,
    tied_lengths_numpy,
)
from .stats import median, order_statistic

__all__ = [
    "Smoother",
    "induced_subgraph",
    "largest_component",
    "bounded_dijkstra",
    "component_of",
    "mask_components",
    "grow_mask",
    "grow_in_place",
    "any_edge_into",
    "on_boundary",
    "flood_basins",
    "edge_median",
]


#: Rows (for the tied lengths) or weights (for the class counts) per parallel task.
_BLOCK = 16_384


@numba.njit(cache=True)
def _tied_count(b, indptr, data, v, n, start):  # pragma: no cover - compiled
    """Block ``b`` of :func:`_tied_lengths`' count: its rows' edges of weight ``v``."""
    for e in range(indptr[b * _BLOCK], indptr[min(n, (b + 1) * _BLOCK)]):
        start[b + 1] += data[e] == v


@numba.njit(cache=True)
def _tied_write(
    b, indptr, indices, data, points, mode, v, n, start, out
):  # pragma: no cover - compiled
    """Block ``b`` of :func:`_tied_lengths`' write, from ``start[b]``."""
    m = start[b]
    for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
        for e in range(indptr[i], indptr[i + 1]):
            if data[e] == v:
                out[m] = edge_length(points, mode, i, indices[e], data[e])
                m += 1


@numba.njit(parallel=True, cache=True)
def _tied_lengths(indptr, indices, data, points, mode, v, tied):  # pragma: no cover - compiled
    """The :func:`edge_length` of the ``tied`` edges whose stored weight equals ``v`` (in no
    particular order)."""
    n = indptr.shape[0] - 1
    n_tasks = (n + _BLOCK - 1) // _BLOCK
    start = np.zeros(n_tasks + 1, dtype=np.int64)
    for b in numba.prange(n_tasks):  # the bodies compiled once: see compiling.py
        _tied_count(np.int64(b), indptr, data, v, n, start)
    for b in range(n_tasks):
        start[b + 1] += start[b]
    out = np.empty(tied)
    for b in numba.prange(n_tasks):
        _tied_write(np.int64(b), indptr, indices, data, points, mode, v, n, start, out)
    return out


@numba.njit(cache=True)
def _class_counts(data):  # pragma: no cover - compiled
    """How many edges of each ``uint8`` length class (``np.bincount`` would copy them to int64)."""
    n_tasks = (data.shape[0] + _BLOCK * 64 - 1) // (_BLOCK * 64)
    per = np.zeros((n_tasks, 256), dtype=np.int64)
    for b in range(n_tasks):
        for e in range(b * _BLOCK * 64, min(data.shape[0], (b + 1) * _BLOCK * 64)):
            per[b, data[e]] += 1
    out = np.zeros(256, dtype=np.int64)  # a loop, not numba's sum over an axis (~0.6 s to compile)
    for b in range(n_tasks):
        for c in range(256):
            out[c] += per[b, c]
    return out


def _exact_order_statistics(g, points, mode, ks):
    """The ``ks``-th smallest float64 lengths of a graph of float32 lengths or length classes.
    Both keep the order (``a < b`` gives ``f32(a) <= f32(b)``, and a class no higher), so each
    is among the edges whose weight is the ``k``-th smallest weight, at rank ``k`` minus those
    below them; those edges' lengths are taken once for all the ranks they hold."""
    # a first run whose numba cache lacks a kernel may run its numpy peer (_first_run)
    tied_lengths = tied_lengths_numpy if use_peer(_tied_lengths, g.nnz) else _tied_lengths
    if mode == STRUCTURE:  # 254 classes: their counts
        counts = (class_counts_numpy if use_peer(_class_counts, g.nnz) else _class_counts)(g.data)
        upto = np.cumsum(counts)
        weights = [np.uint8(np.searchsorted(upto, k, side="right")) for k in ks]
        ranks = {v: (int(upto[v] - counts[v]), int(counts[v])) for v in weights}
    else:
        weights = [np.float32(order_statistic(g.data, k)) for k in ks]
        ranks = {
            v: (int(np.count_nonzero(g.data < v)), int(np.count_nonzero(g.data == v)))
            for v in weights
        }
    out = []
    for v in dict.fromkeys(weights):
        below, tied = ranks[v]
        at = [k - below for k, w in zip(ks, weights, strict=True) if w == v]
        lengths = np.partition(tied_lengths(g.indptr, g.indices, g.data, points, mode, v, tied), at)
        out += [float(lengths[a]) for a in at]
    return out


def edge_median(adjacency, points=None) -> float:
    """Median edge length of a graph: ``median(adjacency.data)`` of the float64 lengths, the
    same number for a graph of float32 lengths or without lengths given its ``points``
    (without a float64 copy of the weights); NaN for a graph without edges."""
    g = adjacency if sp.isspmatrix_csr(adjacency) else sp.csr_matrix(adjacency)
    pts, mode = length_points(g, points, need=True)
    m = g.nnz
    if m == 0:
        return float("nan")
    if mode == STORED or (
        mode == FLOAT32 and not (np.isfinite(g.data.min()) and np.isfinite(g.data.max()))
    ):
        return median(g.data)
    if m % 2:
        return _exact_order_statistics(g, pts, mode, [m // 2])[0]
    lower, upper = _exact_order_statistics(g, pts, mode, [m // 2 - 1, m // 2])
    return (lower + upper) / 2


@numba.njit(parallel=True, cache=True)
def ring_mean_all(indptr, indices, values, out):  # pragma: no cover - compiled
    """One pass of the ring mean on every point (:func:`ring_mean_pass` on all rows, without
    the position map: the same sums in the same order)."""
    for i in numba.prange(values.shape[0]):
        acc = values[i]
        for e in range(indptr[i], indptr[i + 1]):
            acc += values[indices[e]]
        out[i] = acc / (indptr[i + 1] - indptr[i] + 1)  # the point itself counts


@numba.njit(cache=True)
def ring_mean_pass(indptr, indices, rows, pos, values, out):  # pragma: no cover - compiled
    """One pass of the ring mean on the points ``rows`` (``pos``: global -> position in rows, or -1)."""
    for t in range(rows.shape[0]):
        i = rows[t]
        acc = values[t]
        for e in range(indptr[i], indptr[i + 1]):
            p = pos[indices[e]]
            if p >= 0:
                acc += values[p]
        out[t] = acc / (indptr[i + 1] - indptr[i] + 1)


#: Children per node of the Dijkstra heap: a 4-ary heap is half as deep as a binary one, and
#: its four children lie side by side in memory (pressed frame: the footprint search's distances
#: 10-13 % faster, the same distances).
_HEAP_ARITY = 4


@numba.njit(cache=True)
def _sift_up(keys, nodes, where, k):  # pragma: no cover - compiled
    key, node = keys[k], nodes[k]
    while k > 0:
        parent = (k - 1) // _HEAP_ARITY
        if keys[parent] <= key:
            break
        keys[k], nodes[k] = keys[parent], nodes[parent]
        where[nodes[k]] = k
        k = parent
    keys[k], nodes[k] = key, node
    where[node] = k


@numba.njit(cache=True)
def _sift_down(keys, nodes, where, size, k):  # pragma: no cover - compiled
    key, node = keys[k], nodes[k]
    while True:
        first = _HEAP_ARITY * k + 1
        if first >= size:
            break
        child, smallest = first, keys[first]
        for c in range(first + 1, min(first + _HEAP_ARITY, size)):
            if keys[c] < smallest:
                child, smallest = c, keys[c]
        if smallest >= key:
            break
        keys[k], nodes[k] = smallest, nodes[child]
        where[nodes[k]] = k
        k = child
    keys[k], nodes[k] = key, node
    where[node] = k


@numba.njit(cache=True)
def bounded_dijkstra(
    indptr, indices, weights, points, mode, sources, limit, dist
):  # pragma: no cover
    """Multi-source shortest distances along the graph, up to ``limit``.

    Edge lengths by :func:`edge_length` (``points``, ``mode``: see :func:`length_points`).

    ``dist`` (all +inf on entry) gets the distance from the nearest source of
    every point within ``limit``; points farther stay +inf (scipy's
    ``dijkstra(..., limit=, min_only=True)``). Indexed 4-ary heap with
    decrease-key: only the points reached are touched, so the cost is that
    of the ball, not of the graph.
    """
    n = dist.shape[0]
    where = np.full(n, -1, dtype=np.int64)  # position in the heap; -2 once settled
    keys = np.empty(n)
    nodes = np.empty(n, dtype=np.int64)
    for s in sources:
        dist[s] = 0.0
        where[s] = -2
    # only sources on the edge of the source set relax anything: the others
    # (inside a footprint, most of them) are settled at 0 and never enter the heap
    size = 0
    for s in sources:
        if where[s] != -2:
            continue  # a repeated source, already in the heap
        for e in range(indptr[s], indptr[s + 1]):
            if dist[indices[e]] != 0.0:
                keys[size], nodes[size] = 0.0, s
                where[s] = size
                size += 1
                break
    while size > 0:
        d, i = keys[0], nodes[0]
        where[i] = -2
        size -= 1
        if size > 0:
            keys[0], nodes[0] = keys[size], nodes[size]
            where[nodes[0]] = 0
            _sift_down(keys, nodes, where, size, 0)
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if where[j] == -2:
                continue
            nd = d + edge_length(points, mode, i, j, weights[e])
            if nd < dist[j] and nd <= limit:
                dist[j] = nd
                if where[j] == -1:
                    keys[size], nodes[size] = nd, j
                    size += 1
                    _sift_up(keys, nodes, where, size - 1)
                else:
                    keys[where[j]] = nd
                    _sift_up(keys, nodes, where, where[j])


@numba.njit(cache=True, inline="always")
def _piece_from(
    indptr, indices, data, nonzero_only, mask, start, marks, unmarked, mark, queue
):  # pragma: no cover - compiled
    """Breadth-first search from ``start`` (marked by the caller) through the points of ``mask``
    whose ``marks`` are ``unmarked``, each marked ``mark`` and written to ``queue`` in visiting
    order (``start`` first); edges of stored weight 0 are crossed unless ``nonzero_only``.
    Returns the number of points written: the one loop of :func:`mask_components` and
    :func:`component_of`."""
    queue[0] = start
    head, tail = 0, 1
    while head < tail:
        i = queue[head]
        head += 1
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if mask[j] and marks[j] == unmarked and (not nonzero_only or data[e] != 0):
                marks[j] = mark
                queue[tail] = j
                tail += 1
    return tail


@numba.njit(cache=True)
def mask_components(indptr, indices, data, mask, labels):  # pragma: no cover - compiled
    """Connected pieces of a symmetric graph restricted to ``mask`` (edges of non-zero weight),
    as ``labels`` (-1 off the mask), numbered as ``scipy.sparse.csgraph.connected_components``
    numbers them: in the order of each piece's smallest point. Returns their number."""
    n = indptr.shape[0] - 1
    queue = np.empty(n, dtype=np.int64)
    for i in range(n):
        labels[i] = -1
    count = 0
    for start in range(n):
        if not mask[start] or labels[start] >= 0:
            continue
        labels[start] = count
        _piece_from(indptr, indices, data, True, mask, start, labels, -1, count, queue)
        count += 1
    return count


@numba.njit(cache=True)
def component_of(indptr, indices, mask, start, seen, queue):  # pragma: no cover - compiled
    """Points of ``mask`` connected to ``start`` through ``mask`` (over every stored edge), in
    visiting order, written to ``queue``; returns their number. ``seen`` (all False) is restored."""
    if not mask[start]:
        return 0
    seen[start] = True
    # every stored edge is crossed: no weights read (`indices` stands in for them)
    tail = _piece_from(indptr, indices, indices, False, mask, start, seen, False, True, queue)
    for t in range(tail):
        seen[queue[t]] = False
    return tail


@numba.njit(cache=True)
def grow_mask(indptr, indices, mask, steps, frontier, nxt):  # pragma: no cover - compiled
    """``mask`` (changed in place) grown by ``steps`` graph steps; ``frontier``, ``nxt``: scratch."""
    size = 0
    for i in range(mask.shape[0]):
        if mask[i]:
            frontier[size] = i
            size += 1
    for _ in range(steps):
        m = 0
        for t in range(size):
            i = frontier[t]
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                if not mask[j]:
                    mask[j] = True
                    nxt[m] = j
                    m += 1
        if m == 0:
            break
        frontier, nxt = nxt, frontier
        size = m


def grow_in_place(indptr, indices, mask, steps) -> None:
    """:func:`grow_mask` with its scratch fronts allocated: int32 whenever the points' numbers
    fit (one compiled signature for every caller)."""
    dtype = _index_dtype(mask.shape[0])
    grow_mask(
        indptr,
        indices,
        mask,
        steps,
        np.empty(mask.shape[0], dtype=dtype),
        np.empty(mask.shape[0], dtype=dtype),
    )


@numba.njit(cache=True)
def any_edge_into(indptr, indices, rows, mask):  # pragma: no cover - compiled
    """Whether any of ``rows`` has a graph neighbour in ``mask``."""
    for i in rows:
        for e in range(indptr[i], indptr[i + 1]):
            if mask[indices[e]]:
                return True
    return False


@numba.njit(cache=True)
def on_boundary(indptr, indices, weights, rows, mask, out):  # pragma: no cover - compiled
    """``out[t]``: whether ``rows[t]`` has a neighbour outside ``mask`` (edges of weight 0 do not count)."""
    for t in range(rows.shape[0]):
        i = rows[t]
        hit = False
        for e in range(indptr[i], indptr[i + 1]):
            if weights[e] != 0 and not mask[indices[e]]:
                hit = True
                break
        out[t] = hit


class Smoother:
    """Mean of each point's values over its graph ring, applied ``passes`` times.

    One pass averages a point with its graph neighbours (about 10-20 points);
    more passes reach the ring's ring and beyond, cutting the noise further
    while blurring over only a few point spacings. :meth:`local` computes it
    on a part of the graph only: exact at every point whose ``passes``-ring
    lies inside that part (the operator is local), and the cost of a small
    deformation does not grow with the size of the cloud.
    """

    def __init__(self, adjacency, passes: int = 1, *, points=None):
        self.graph = sp.csr_matrix(adjacency)
        self.passes = passes
        self._points = points  # where `distances` takes the lengths from
        self._pos = np.full(self.graph.shape[0], -1, dtype=_index_dtype(self.graph.shape[0]))
        self._seen = np.zeros(self.graph.shape[0], dtype=bool)

    def local(self, values, idx):
        """Smoothed ``values`` (given on ``idx``) on ``idx``, exact where the ``passes``-ring is inside ``idx``."""
        steps = self.local_passes(values, idx)
        return steps[-1] if steps else np.array(values, dtype=np.float64)

    def local_passes(self, values, idx):
        """:meth:`local` after 1, 2, ... ``passes`` passes (a list of arrays)."""
        idx = np.asarray(idx, dtype=np.int64)
        self._pos[idx] = np.arange(len(idx))
        out = []
        try:
            cur = np.array(values, dtype=np.float64)
            for _ in range(self.passes):
                nxt = np.empty_like(cur)
                ring_mean_pass(self.graph.indptr, self.graph.indices, idx, self._pos, cur, nxt)
                out.append(nxt)
                cur = nxt
        finally:
            self._pos[idx] = -1
        return out

    def __call__(self, values):
        """Smoothed ``values`` (given on every point) on every point."""
        cur = np.array(values, dtype=np.float64)  # a copy: the passes write into it
        nxt = np.empty_like(cur)
        # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
        peer = use_peer(ring_mean_all, self.passes * (self.graph.nnz + len(cur)))
        ring_mean = ring_mean_all_numpy if peer else ring_mean_all
        for _ in range(self.passes):
            ring_mean(self.graph.indptr, self.graph.indices, cur, nxt)
            cur, nxt = nxt, cur
        return cur

    def expand(self, mask):
        """``mask`` grown by ``passes`` graph steps (a new boolean array)."""
        mask = np.array(mask, dtype=bool)
        grow_in_place(self.graph.indptr, self.graph.indices, mask, self.passes)
        return mask

    def distances(self, sources, limit):
        """Distances along the graph from the nearest of ``sources``, +inf beyond ``limit``."""
        dist = np.full(self.graph.shape[0], np.inf)
        pts, mode = length_points(self.graph, self._points, need=True)
        args = (
            self.graph.indptr,
            self.graph.indices,
            self.graph.data,
            pts,
            mode,
            np.asarray(sources, dtype=np.int64),
            float(limit),
            dist,
        )
        # a first run may take scipy's Dijkstra on the same lengths (_first_run), unless it refuses
        if not (use_peer(bounded_dijkstra, self.graph.nnz) and dijkstra_numpy(*args)):
            bounded_dijkstra(*args)
        return dist

    def component(self, mask, start):
        """Sorted points of ``mask`` connected to ``start`` within it (empty if ``start`` is not in it)."""
        queue = np.empty(np.count_nonzero(mask), dtype=np.int64)  # the piece is within the mask
        m = component_of(self.graph.indptr, self.graph.indices, mask, int(start), self._seen, queue)
        return np.sort(queue[:m])


def largest_component(mask, adjacency):
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return idx
    sub = induced_subgraph(adjacency, idx)
    _, comp = connected_components(sub, directed=False)
    return idx[comp == np.bincount(comp).argmax()]


@numba.njit(cache=True)
def flood_basins(
    order, indptr, indices, v, prominence, fraction, root
):  # pragma: no cover - compiled
    """Priority flood from the highest value down; basins merge unless both are prominent.

    ``root`` (out) gets each node's basin representative. Union-find with the
    basin's peak value at its root.
    """
    m = v.shape[0]
    parent = np.full(m, -1, dtype=np.int64)
    peak = np.empty(m)
    for i in order:
        parent[i] = i
        peak[i] = v[i]
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if parent[j] < 0:  # not flooded yet (lower)
                continue
            ri = i
            while parent[ri] != ri:
                ri = parent[ri]
            rj = j
            while parent[rj] != rj:
                rj = parent[rj]
            if ri == rj:
                continue
            if ri == i:  # i is alone so far: it joins the first basin it touches
                parent[i] = rj
                continue
            # i is a saddle between two basins: the shallower one survives only if prominent
            lo, hi = (ri, rj) if peak[ri] < peak[rj] else (rj, ri)
            if peak[lo] - v[i] < max(prominence, fraction * max(peak[lo], 0.5 * peak[hi])):
                parent[lo] = hi
    for i in range(m):
        r = i
        while parent[r] != r:
            r = parent[r]
        root[i] = r


@numba.njit(cache=True)
def _induced_rows(
    indptr, indices, data, points, mode, idx, pos, out_indptr, out_indices, out_data
):  # pragma: no cover
    """The rows ``idx`` keeping the entries whose column is in ``idx`` (``pos``: column -> new column,
    or -1), in their original order; returns the number of entries written; the entries are
    the :func:`edge_length` of the stored ones."""
    m = 0
    for t in range(idx.shape[0]):
        i = idx[t]
        for e in range(indptr[i], indptr[i + 1]):
            p = pos[indices[e]]
            if p >= 0:
                out_indices[m] = p
                out_data[m] = edge_length(points, mode, i, indices[e], data[e])
                m += 1
        out_indptr[t + 1] = m
    return m


def induced_subgraph(adjacency, idx, *, points=None) -> sp.csr_matrix:
    """``adjacency[idx][:, idx]`` for distinct ``idx``, entries in the same order (scipy's row and
    column fancy indexing passes over the rows twice and builds an intermediate matrix; this
    is one compiled pass, 5-10 times faster on a frame's footprints).

    With ``points``, a graph of float32 lengths or without lengths gives the
    float64 lengths of :func:`edge_length` (for shortest paths); without, its
    stored weights.
    """
    g = adjacency if sp.isspmatrix_csr(adjacency) else sp.csr_matrix(adjacency)
    idx = np.asarray(idx, dtype=np.int64)
    n = g.shape[0]
    pos = np.full(n, -1, dtype=_index_dtype(max(idx.size, 1)))
    pos[idx] = np.arange(idx.size)
    bound = int((g.indptr[idx + 1] - g.indptr[idx]).sum()) if idx.size else 0
    indptr = np.zeros(idx.size + 1, dtype=np.int64)
    indices = np.empty(bound, dtype=_index_dtype(max(idx.size, 1)))
    pts, mode = length_points(g, points)
    data = np.empty(bound, dtype=g.data.dtype if mode == STORED else np.float64)
    m = _induced_rows(g.indptr, g.indices, g.data, pts, mode, idx, pos, indptr, indices, data)
    return sp.csr_matrix((data[:m], indices[:m], indptr), shape=(idx.size, idx.size))
