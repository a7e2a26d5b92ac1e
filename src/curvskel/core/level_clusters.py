"""Level curves as clusters: connected pieces of one curvature level and which encloses which.

The paper (Sect. 2, after Eq. 6): "every level curve is computed like a
cluster with the same colour that represents the points of P with a similar
value of curvature (Fig. 1)". :func:`~curvskel.core.levels.curvature_levels`
gives each point its level (band); here the points of one level that touch
on the adjacency graph become one cluster, and the clusters are nested: on a
dent the level curves are rings around its bottom, each enclosing the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from .._kernels.graph import edge_median

__all__ = ["LevelClusters", "level_clusters", "outer_points", "OUTER_CELL_EDGES"]

#: The outer edge of a cloud is found on a grid of cells this many median
#: adjacency edges wide: a point is on it when a cell next to its own is empty.
OUTER_CELL_EDGES = 2.0


@dataclass(frozen=True, eq=False)
class LevelClusters:
    """The level curves of a cloud as clusters, and their nesting.

    Attributes
    ----------
    labels : (N,) ndarray of int32
        Cluster of each point, -1 where the level is undefined (-1).
    level : (K,) ndarray of int32
        The curvature level of each cluster.
    size : (K,) ndarray of int64
        Points per cluster.
    parent : (K,) ndarray of int32
        The cluster that immediately encloses each one: every path on the
        adjacency graph from the cloud's outer edge to the cluster crosses it
        (and it is the nearest such cluster); -1 for a cluster that no other
        encloses (it touches the outer edge, or several paths lead to it).
    outer : (K,) ndarray of bool
        The cluster holds a point of the cloud's outer edge.

    Notes
    -----
    Clusters are numbered by decreasing level, then decreasing size.
    """

    labels: NDArray[np.int32]
    level: NDArray[np.int32]
    size: NDArray[np.int64]
    parent: NDArray[np.int32]
    outer: NDArray[np.bool_]

    @property
    def n_clusters(self) -> int:
        return int(self.level.size)

    def ancestors(self, cluster: int) -> list[int]:
        """The clusters enclosing ``cluster``, innermost first."""
        out = []
        k = int(self.parent[cluster])
        while k >= 0:
            out.append(k)
            k = int(self.parent[k])
        return out

    def children(self, cluster: int) -> NDArray[np.int64]:
        """The clusters ``cluster`` immediately encloses."""
        return np.flatnonzero(self.parent == cluster)

    def depth(self) -> NDArray[np.int64]:
        """How many clusters enclose each one (0 for the outermost)."""
        return np.array([len(self.ancestors(k)) for k in range(self.n_clusters)], dtype=np.int64)

    def to_dict(self) -> dict:
        return {
            "n_clusters": self.n_clusters,
            "level": self.level.tolist(),
            "size": self.size.tolist(),
            "parent": self.parent.tolist(),
            "outer": self.outer.tolist(),
        }


def outer_points(points, adjacency, *, plane=None, valid=None) -> NDArray[np.bool_]:
    """Points on the outer edge of the sampled surface (its border and the rims of its holes).

    The points are projected on ``plane`` (default: their least-squares
    plane) and binned in square cells ``OUTER_CELL_EDGES`` median adjacency
    edges wide; a point is on the edge when one of the 8 cells around its own
    holds no point.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    adjacency : (N, N) sparse matrix
        Euclidean-weighted adjacency (its median edge sets the cell).
    plane : Plane, optional
    valid : (N,) array_like of bool, optional

    Returns
    -------
    (N,) ndarray of bool
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    ok = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool).reshape(-1)
    ok &= np.isfinite(pts).all(axis=1)
    out = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(ok)
    if idx.size < 3:
        out[idx] = True
        return out
    a = sp.csr_matrix(adjacency)
    edges = a.data[a.data > 0]
    if edges.size == 0:
        out[idx] = True
        return out
    # the float64 lengths' median, also of a graph of float32 lengths (no zero weight in it)
    cell = OUTER_CELL_EDGES * (
        edge_median(a, pts)
        if a.data.dtype in (np.float32, np.uint8) and edges.size == a.nnz
        else float(np.median(edges))
    )
    if plane is None:
        from .reference import fit_plane

        plane = fit_plane(pts[idx], trim_sigmas=1e6)
    uv = plane.project(pts[idx])
    ij = np.floor((uv - uv.min(axis=0)) / cell).astype(np.int64) + 1
    width = int(ij[:, 1].max()) + 2
    keys = ij[:, 0] * width + ij[:, 1]
    occupied = np.unique(keys)
    edge = np.zeros(idx.size, dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di == 0 and dj == 0:
                continue
            k = keys + di * width + dj
            pos = np.minimum(np.searchsorted(occupied, k), occupied.size - 1)
            edge |= occupied[pos] != k
    out[idx[edge]] = True
    return out


def level_clusters(levels, adjacency, *, outer=None, points=None, plane=None) -> LevelClusters:
    """Connected clusters of each curvature level on the adjacency graph, and their nesting.

    Parameters
    ----------
    levels : (N,) array_like of int
        Level per point (:func:`~curvskel.core.levels.curvature_levels`; -1 = undefined).
    adjacency : (N, N) sparse matrix
        The octree 26- or pixel 8-adjacency (any non-zero entry is an edge).
    outer : (N,) array_like of bool, optional
        Points on the cloud's outer edge, where "outside" begins; by default
        :func:`outer_points` of ``points`` (required then).
    points : (N, 3) ndarray of float, optional
        The cloud, to find its outer edge.
    plane : Plane, optional
        The plane the outer edge is found on (see :func:`outer_points`).

    Returns
    -------
    LevelClusters

    Notes
    -----
    Eq. (6) of [1]_ defines the level curves
    :math:`S_P(\\Phi) = \\{(x, y, z) : \\Phi(x, y, z) = l\\}`; the text after it
    computes each "like a cluster with the same colour" (Fig. 1). A cluster
    here is a connected component (scipy's ``connected_components``) of the
    graph restricted to the edges whose two points share a level.

    Nesting: cluster A encloses cluster B when every path on the graph from
    the outer edge to B crosses A. That is dominance in the graph of clusters
    (two clusters linked when two of their points are adjacent) from a
    virtual "outside" node linked to every cluster on the outer edge; the
    immediate enclosing cluster is the immediate dominator (networkx's
    ``immediate_dominators``, Cooper, Harvey & Kennedy). On a paraboloid the
    level clusters are a disc and concentric rings, each the parent of the
    one inside it.

    References
    ----------
    .. [1] Mateo, C. M., Gil, P., Torres, F.: Computation of curvature
       skeleton to measure deformations in surfaces. ROBOT 2017.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> chain = sp.diags([1.0, 1.0], [-1, 1], shape=(5, 5), format="csr")  # a path 0-1-2-3-4
    >>> lc = level_clusters([0, 1, 2, 1, 0], chain, outer=[True, False, False, False, True])
    >>> lc.level.tolist(), lc.size.tolist()
    ([2, 1, 1, 0, 0], [1, 1, 1, 1, 1])
    """
    lev = np.asarray(levels).reshape(-1).astype(np.int64)
    n = lev.size
    a = sp.csr_matrix(adjacency)
    if a.shape != (n, n):
        raise ValueError(f"`adjacency` must have shape ({n}, {n}); got {a.shape}")
    if outer is None:
        if points is None:
            raise ValueError(
                "give `outer` (the points on the cloud's outer edge) or `points` to find it"
            )
        outer = outer_points(points, a, plane=plane, valid=lev >= 0)
    outer = np.asarray(outer, dtype=bool).reshape(-1)
    if outer.size != n:
        raise ValueError(f"`outer` must have {n} entries; got {outer.size}")
    coo = a.tocoo()
    keep = (coo.data != 0) & (lev[coo.row] >= 0) & (lev[coo.col] >= 0)
    r, c = coo.row[keep], coo.col[keep]
    same = lev[r] == lev[c]
    defined = np.flatnonzero(lev >= 0)
    labels = np.full(n, -1, dtype=np.int32)
    if defined.size == 0:
        empty = np.empty(0, dtype=np.int32)
        return LevelClusters(
            labels, empty, np.empty(0, dtype=np.int64), empty, np.empty(0, dtype=bool)
        )
    pos = np.full(n, -1, dtype=np.int64)
    pos[defined] = np.arange(defined.size)
    g = sp.csr_matrix(
        (np.ones(int(same.sum())), (pos[r[same]], pos[c[same]])), shape=(defined.size,) * 2
    )
    k, comp = connected_components(g, directed=False)
    comp_level = np.zeros(k, dtype=np.int64)
    comp_level[comp] = lev[defined]
    comp_size = np.bincount(comp, minlength=k)
    order = np.lexsort((-comp_size, -comp_level))  # by decreasing level, then size
    relabel = np.empty(k, dtype=np.int64)
    relabel[order] = np.arange(k)
    labels[defined] = relabel[comp]
    level = comp_level[order].astype(np.int32)
    size = comp_size[order].astype(np.int64)
    is_outer = np.zeros(k, dtype=bool)
    is_outer[labels[outer & (labels >= 0)]] = True
    return LevelClusters(
        labels, level, size, _enclosing(labels, r[~same], c[~same], is_outer, k), is_outer
    )


def _enclosing(labels, r, c, is_outer, k) -> NDArray[np.int32]:
    """The immediate dominator of every cluster from the outside (-1 for none but the outside)."""
    import networkx as nx

    a, b = labels[r].astype(np.int64), labels[c].astype(np.int64)
    pairs = np.unique(np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1), axis=0)
    root = k
    g = nx.DiGraph()
    g.add_nodes_from(range(k + 1))
    g.add_edges_from(map(tuple, pairs.tolist()))
    g.add_edges_from(map(tuple, pairs[:, ::-1].tolist()))
    g.add_edges_from((root, int(i)) for i in np.flatnonzero(is_outer))
    idom = nx.immediate_dominators(g, root)
    parent = np.full(k, -1, dtype=np.int32)
    for node, dom in idom.items():
        if node != root and dom != root:
            parent[node] = dom
    return parent
