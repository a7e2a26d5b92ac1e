"""The curvature skeleton: minimum paths from the critical point to the boundary (Sect. 3.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from .._kernels.graph import induced_subgraph
from .._validation import MAX_PATHS, check_positive_int
from .defaults import N_PATHS

__all__ = ["Skeleton", "curvature_skeleton", "N_PATHS"]


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Minimum paths through a region from its critical point.

    Attributes
    ----------
    critical : int
        Start of every path (index into the cloud).
    region : (M,) ndarray of int64
        The region's points; paths never leave it.
    distance : (M,) ndarray of float64
        Length of the minimum path from ``critical`` to each region point
        (``inf`` where unreachable inside the region).
    predecessor : (M,) ndarray of int64
        Previous point (cloud index) on that path, -1 at the start or when
        unreachable.
    boundary_indices : (B,) ndarray of int64
        Boundary points reachable from the critical point.
    targets : (P,) ndarray of int64
        The boundary points of the representative paths (the farthest one of
        each angular sector), in order of angle around the critical point.
    paths : list of (L,) ndarray of int64
        Representative paths, ``paths[i][0] == critical`` and
        ``paths[i][-1] == targets[i]``.
    lengths : (P,) ndarray of float64
        Sum of the Euclidean edge lengths of each representative path.
    """

    critical: int
    region: NDArray[np.int64]
    distance: NDArray[np.float64]
    predecessor: NDArray[np.int64]
    boundary_indices: NDArray[np.int64]
    targets: NDArray[np.int64]
    paths: list[NDArray[np.int64]]
    lengths: NDArray[np.float64]

    def path_to(self, target: int) -> NDArray[np.int64]:
        """The minimum path from the critical point to any region point ``target``."""
        pos = np.searchsorted(self.region, target)
        if pos >= self.region.size or self.region[pos] != target:
            raise ValueError(f"point {target} is not in this region")
        if not np.isfinite(self.distance[pos]):
            raise ValueError(
                f"point {target} cannot be reached from the critical point inside the region"
            )
        out = [int(target)]
        while out[-1] != self.critical:
            p = np.searchsorted(self.region, out[-1])
            out.append(int(self.predecessor[p]))
        return np.array(out[::-1], dtype=np.int64)

    def length_to(self, target: int) -> float:
        """Length of the minimum path to region point ``target`` (``inf`` if unreachable)."""
        pos = np.searchsorted(self.region, target)
        if pos >= self.region.size or self.region[pos] != target:
            raise ValueError(f"point {target} is not in this region")
        return float(self.distance[pos])


def _spread_targets(uv_boundary, reach, n_paths):
    """The farthest-reaching boundary point of each of ``n_paths`` equal angular sectors.

    A sector without boundary points takes the point nearest in angle to its
    centre. Returns positions into ``uv_boundary``, in order of angle.
    """
    angle = np.arctan2(uv_boundary[:, 1], uv_boundary[:, 0])
    width = 2 * np.pi / n_paths
    sector = np.minimum(((angle + np.pi) // width).astype(int), n_paths - 1)
    chosen = []
    for k in range(n_paths):
        members = np.flatnonzero(sector == k)
        if members.size:
            best = int(members[np.argmax(reach[members])])
        else:
            goal = -np.pi + (k + 0.5) * width
            best = int(np.argmin(np.abs(np.angle(np.exp(1j * (angle - goal))))))
        if best not in chosen:
            chosen.append(best)
    chosen = np.array(chosen, dtype=np.int64)
    return chosen[np.argsort(angle[chosen], kind="stable")]


def curvature_skeleton(
    points, adjacency, region, critical: int, boundary, *, n_paths: int = N_PATHS, plane=None
) -> Skeleton:
    """Dijkstra minimum paths from the critical point to boundary points, inside the region.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    adjacency : (N, N) sparse matrix
        Euclidean-weighted adjacency of the cloud.
    region : (M,) array_like of int
        Points of the region (cloud indices).
    critical : int
        The start point (the region's maximum-curvature point).
    boundary : (B,) array_like of int
        Boundary points of the region.
    n_paths : int, optional
        Representative paths to extract: the plane around the critical point
        is cut into ``n_paths`` equal angular sectors and each contributes the
        path to its farthest-reaching boundary point (the longest minimum path
        in that direction), so a long narrow arm of the deformation always
        gets its path (the dominant paths of Fig. 6). All paths stay
        available through :meth:`Skeleton.path_to`.
    plane : Plane, optional
        Reference plane whose in-plane axes define the angles; by default
        the PCA plane of the region.

    Returns
    -------
    Skeleton

    Notes
    -----
    FindMinPath of the paper's algorithm (lines 26-30): scipy's Dijkstra on
    the adjacency restricted to the region, so a path never leaves the
    deformation, with edge weights the Euclidean edge lengths; a path's
    length is therefore the sum of its edges.

    See Also
    --------
    curvskel.core.regions.find_regions : the regions, critical points and boundaries.
    curvskel.core.describe.describe_paths : the profiles along the paths.

    References
    ----------
    .. [1] Dijkstra, E.W.: A note on two problems in connexion with graphs.
       Numerische Mathematik 1, 269-271 (1959). DOI: 10.1007/BF01386390
    """
    n_paths = check_positive_int(n_paths, "n_paths", minimum=1, maximum=MAX_PATHS)
    region = np.unique(np.asarray(region, dtype=np.int64))
    boundary = np.unique(np.asarray(boundary, dtype=np.int64))
    pos_c = np.searchsorted(region, critical)
    if pos_c >= region.size or region[pos_c] != critical:
        raise ValueError(f"the critical point {critical} is not in the region")
    sub = induced_subgraph(adjacency, region, points=points)  # float64 lengths of a float32 graph
    dist, pred = dijkstra(sub, directed=False, indices=int(pos_c), return_predecessors=True)
    predecessor = np.where(pred >= 0, region[np.maximum(pred, 0)], -1).astype(np.int64)
    bpos = np.searchsorted(region, boundary)
    inside = (bpos < region.size) & (region[np.minimum(bpos, region.size - 1)] == boundary)
    boundary = boundary[inside]
    bpos = bpos[inside]
    reach = np.isfinite(dist[bpos])
    boundary, bpos = boundary[reach], bpos[reach]
    pts = np.asarray(points, dtype=np.float64)
    if boundary.size:
        if plane is None:
            from .reference import fit_plane

            plane = fit_plane(pts[region], trim_sigmas=1e6)
        uv = plane.project(pts[boundary]) - plane.project(pts[[critical]])
        pick = _spread_targets(uv, dist[bpos], n_paths)
        targets = boundary[pick]
    else:
        targets = np.empty(0, dtype=np.int64)
    skel = Skeleton(int(critical), region, dist, predecessor, boundary, targets, [], np.empty(0))
    paths = [skel.path_to(int(t)) for t in targets]
    lengths = np.array([float(dist[np.searchsorted(region, t)]) for t in targets])
    return Skeleton(int(critical), region, dist, predecessor, boundary, targets, paths, lengths)
