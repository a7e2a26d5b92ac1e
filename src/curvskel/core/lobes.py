"""The lobe stage: one footprint pressed by several contacts (a grasp) split into one per contact.

Several fingers close together displace one connected patch of the surface;
its smoothed displacement has one basin per finger, separated by saddles.
:func:`split_lobes` cuts a :class:`~curvskel.core.footprint.Footprint` at
the prominent saddles, gives every point to the nearest basin's core along
the surface, and grows each lobe out to its own edge.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from .._kernels.graph import flood_basins, induced_subgraph
from .footprint import FOOTPRINT_FRACTION, Footprint, _quadric_value, _two_ring

__all__ = ["split_lobes", "LOBE_PROMINENCE", "LOBE_MIN_FRACTION"]

#: A footprint splits into lobes (one per contact of a grasp) where a lobe's
#: bottom lies this fraction of its own depth (and of half the deeper one's)
#: below the saddle joining it to a deeper one (in the smoothed displacement).
LOBE_PROMINENCE = 0.2
#: ... and holds at least this fraction of the footprint: a contact of a grasp,
#: or a dent beside another, covers a good part of their joint footprint;
#: pieces of an object's top cut apart by missing pixels are small.
LOBE_MIN_FRACTION = 0.1
#: The graph is a lattice when this share of a footprint's points have one number of neighbours.
LATTICE_SHARE = 0.8


def split_lobes(
    footprint: Footprint,
    points,
    graph,
    *,
    min_points: int,
    fraction: float = FOOTPRINT_FRACTION,
    claimed=None,
) -> list[Footprint]:
    """The lobes of ``footprint``: one footprint per basin of its displacement.

    Parameters
    ----------
    footprint : Footprint
        A measured footprint (:func:`~curvskel.core.footprint.measure_footprint`).
    points : (N, 3) ndarray of float64
    graph : (N, N) scipy.sparse.csr_matrix
        The adjacency the footprint was measured on.
    min_points : int
        Smallest lobe, in points.
    fraction : float, optional
        A lobe's edge is at this fraction of its own depth (the footprint's rule).
    claimed : (N,) ndarray of int, optional
        Points of other deformations (>= 0), never given to a lobe.

    Returns
    -------
    list of Footprint
        ``[footprint]`` itself when it has one lobe; else one footprint per
        lobe, each with its own points and depth (a quadric fitted over its
        deepest point's two-ring), the rest as the footprint's.

    See Also
    --------
    curvskel.core.footprint.measure_footprint : the footprint split here.
    curvskel.core.regions.find_regions : splits every accepted footprint.

    Notes
    -----
    The basins are found by a priority flood of the smoothed displacement
    from its deepest point up (union-find over the graph): two basins meeting
    at a saddle stay apart when the shallower one's bottom lies at least
    ``max(prominence, LOBE_PROMINENCE * max(its bottom, half the deeper one's))``
    beyond the saddle and holds ``min_points``.
    """
    pts = np.asarray(points, dtype=np.float64)
    parts = _basins(
        np.asarray(footprint.indices, dtype=np.int64),
        footprint.displacement,
        graph,
        pts,
        footprint.prominence,
        min_points,
    )
    if len(parts) == 1 or not _seen_between(footprint, parts, pts, graph):
        return [footprint]
    depths = [_lobe_depth(footprint, part, pts, graph) for part in parts]
    taus = [max(fraction * abs(d), footprint.edge_floor) for d in depths]
    if claimed is None:
        claimed = np.full(graph.shape[0], -1, dtype=np.int32)
    parts = _lobe_fringes(parts, taus, footprint.edge_displacement, graph, pts, claimed)
    return [
        replace(footprint, indices=part, depth=depth)
        for part, depth in zip(parts, depths, strict=True)
    ]


def _seen_between(footprint: Footprint, parts, pts, graph) -> bool:
    """Whether the pass between each two touching lobes was seen: the highest point of one
    lobe next to the other (in the smoothed displacement) has as many neighbours as a point
    inside the surface, not fewer, as one on the surface's edge has. A dent with the finger
    that presses it lying across it is seen only round the finger, and the lobes the flood
    finds along the finger's edge meet there, where the dent's bottom is hidden. Only on a
    lattice (``LATTICE_SHARE`` of the footprint's points with one number of neighbours, a
    frame's pixel graph): elsewhere the number says nothing about an edge."""
    foot = np.asarray(footprint.indices, dtype=np.int64)
    degree = np.diff(graph.indptr)
    counts = np.bincount(degree[foot])
    full = int(counts.argmax())  # a lattice's (a frame's 8): the test needs one
    if counts[full] < LATTICE_SHARE * foot.size:
        return True
    v = np.where(np.isfinite(footprint.displacement), footprint.displacement, -np.inf)
    lobe = np.full(graph.shape[0], -1, dtype=np.int64)
    for i, p in enumerate(parts):
        lobe[p] = i
    rows = np.repeat(np.arange(graph.shape[0]), degree)
    cross = (lobe[rows] >= 0) & (lobe[graph.indices] >= 0) & (lobe[rows] != lobe[graph.indices])
    a, b = rows[cross], graph.indices[cross]
    pairs = np.minimum(lobe[a], lobe[b]) * len(parts) + np.maximum(lobe[a], lobe[b])
    for pair in np.unique(pairs):
        at = a[pairs == pair]
        passing = at[np.argmax(v[at])]
        if degree[passing] < full:
            return False
    return True


def _lobe_depth(footprint: Footprint, part, pts, graph) -> float:
    """A lobe's signed depth: the quadric over its deepest point's two-ring, else its displacement there."""
    v, h, sign = footprint.displacement, footprint.height, footprint.sign
    # a footprint merged from two candidates of one scale holds heights of the first only
    v_part = np.where(np.isfinite(v[part]), v[part], -np.inf)
    deepest = int(part[np.argmax(v_part)])
    nb = _two_ring(graph, deepest)
    nb = nb[np.isin(nb, part) & np.isfinite(h[nb])]
    plane = footprint.plane
    depth = (
        _quadric_value(plane.project(pts[nb]) - plane.project(pts[[deepest]]), h[nb])
        if nb.size
        else float("nan")
    )
    if not sign * depth > 0:
        depth = float(sign * v[deepest])
    return depth


def _basins(foot, v, graph, pts, prominence, min_points):
    """Split a footprint at saddles of the (signed, smoothed) displacement ``v``.

    A lobe is a basin around a maximum of ``v`` that stands at least
    ``max(prominence, LOBE_PROMINENCE * max(its own bottom, half the deeper
    basin's))`` above the saddle to any deeper basin (``prominence`` is the
    noise floor: a basin much shallower than its neighbour is a bump on its
    side, not a contact of its own) and holds at least ``min_points``, in the
    footprint's main connected piece; every point then goes to the lobe whose
    bottom is nearest along the surface, and a lobe left with less than
    ``LOBE_MIN_FRACTION`` of the footprint is shared out again. Returns a list
    of index arrays.
    """
    if foot.size < 2 * min_points:
        return [foot]
    sub = induced_subgraph(graph, foot, points=pts)  # float64 lengths: the nearest lobe's distances
    vals = np.ascontiguousarray(v[foot], dtype=np.float64)
    # compared within the smoothed field itself (smoothing lowers bottoms and saddles alike)
    order = np.argsort(-vals, kind="stable").astype(np.int64)
    root = np.empty(foot.size, dtype=np.int64)
    flood_basins(
        order,
        sub.indptr.astype(np.int64),
        sub.indices.astype(np.int64),
        vals,
        float(prominence),
        LOBE_PROMINENCE,
        root,
    )
    labels, sizes = np.unique(root, return_counts=True)
    big = labels[sizes >= min_points]
    # a lobe is a basin across a saddle: the pieces of a footprint that no edge joins
    # (a depth jump between them) are no separate contacts
    _, piece = connected_components(sub, directed=False)
    main = np.bincount(piece).argmax()
    big = big[piece[big] == main]
    if big.size <= 1:
        return [foot]
    # Each lobe's core is its bottom (within half the prominence of its deepest
    # value); every footprint point then goes to the nearest core along the
    # surface: the contact that presses it most is, for similar fingers, the
    # nearest one, also in the far tails where the field has no saddles. A lobe
    # that ends with less than LOBE_MIN_FRACTION of the footprint is dropped
    # and the points shared out again.
    while True:
        owner = _nearest_lobe(sub, root, vals, big, prominence)
        share = np.array([np.count_nonzero(owner == b) for b in big])
        keep = share >= max(min_points, LOBE_MIN_FRACTION * foot.size)
        if keep.all():
            return [foot[owner == b] for b in big]
        big = big[keep]  # the small ones' points are shared out again
        if big.size <= 1:
            return [foot]


def _nearest_lobe(sub, root, vals, big, prominence):
    """Each footprint point's lobe (a basin label of ``big``): the one whose core is nearest
    along the surface; points no core reaches go with the deepest lobe."""
    core = np.zeros(root.size, dtype=bool)
    for b in big:
        members = root == b
        bottom = vals[members].max()
        core |= members & (vals >= bottom - 0.5 * max(prominence, LOBE_PROMINENCE * bottom))
    sources = np.flatnonzero(core)
    _, _, nearest = dijkstra(
        sub, directed=False, indices=sources, min_only=True, return_predecessors=True
    )
    owner = root[np.where(nearest >= 0, nearest, np.arange(root.size))]
    deepest = big[int(np.argmax([vals[root == b].max() for b in big]))]
    owner[nearest < 0] = deepest
    return owner


def _lobe_fringes(parts, taus, v_edge, graph, pts, claimed):
    """Each lobe of a split footprint out to its own edge.

    The footprint was cut at a fraction of the deepest lobe's depth; a
    shallower lobe's edge is at the same fraction of its own (``taus``). The
    points displaced past the smallest of those thresholds, no other
    deformation's, go to the lobe nearest along the surface, which keeps
    those displaced past its own threshold and connected to it.
    """
    foot = np.concatenate(parts)
    v_edge = np.nan_to_num(v_edge, nan=-np.inf)  # defined where the candidate was measured
    pool = (v_edge >= min(taus)) & (claimed < 0)
    pool[foot] = True
    idx = np.flatnonzero(pool)
    sub = induced_subgraph(graph, idx, points=pts)
    where = np.searchsorted(idx, foot)
    _, _, nearest = dijkstra(
        sub, directed=False, indices=where, min_only=True, return_predecessors=True
    )
    lobe_of = np.full(idx.size, -1, dtype=np.int64)
    starts = np.cumsum([0] + [len(p) for p in parts])
    for i in range(len(parts)):
        lobe_of[where[starts[i] : starts[i + 1]]] = i
    owner = np.where(nearest >= 0, lobe_of[np.maximum(nearest, 0)], -1)
    out = []
    for i, part in enumerate(parts):
        grown = np.union1d(part, idx[(owner == i) & (v_edge[idx] >= taus[i])])
        # the part and what joins it
        _, comp = connected_components(induced_subgraph(graph, grown), directed=False)
        out.append(grown[np.isin(comp, comp[np.searchsorted(grown, part)])])
    return out
