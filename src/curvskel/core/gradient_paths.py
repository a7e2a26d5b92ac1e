"""Paths that follow the gradient: from the critical point down across the level curves (Sect. 3.2).

The paper: "the surface gradient at a point is either zero or perpendicular
to the level curve ... Our critical points are the curve points which follow
the direction of gradient" (Sect. 3.2) and "we generate topographic profiles
in the local maximum gradient directions" (Sect. 5). Our default skeleton
(:mod:`curvskel.core.skeleton`) is the paper's FindMinPath, Dijkstra's
shortest paths; these are the other paths the text describes: steepest
descent of a per-point field, curvature by default, on the adjacency graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._kernels.graph import on_boundary
from .._validation import MAX_PATHS, check_positive_int
from .defaults import N_PATHS

__all__ = [
    "GradientPaths",
    "gradient_paths",
    "epsilon_boundary",
    "STOP_BOUNDARY",
    "STOP_MINIMUM",
    "STOP_EDGE",
]

#: Why a path ended: it reached the stop level (the boundary, c = epsilon) ...
STOP_BOUNDARY = "boundary"
#: ... a point with no lower neighbour (a local minimum above the stop level) ...
STOP_MINIMUM = "minimum"
#: ... or the edge of the points it may visit (the region, the cloud).
STOP_EDGE = "edge"


@dataclass(frozen=True, eq=False)
class GradientPaths:
    """Steepest-descent paths from one start point.

    Attributes
    ----------
    start : int
        The critical point every path starts at.
    directions : (P,) ndarray of float64
        The angle (radians, in the plane's ``(u, v)`` axes) each path was
        launched in.
    paths : list of (L,) ndarray of int64
        Point indices, ``paths[i][0] == start``.
    stops : list of str
        Why each path ended: ``STOP_BOUNDARY``, ``STOP_MINIMUM`` or ``STOP_EDGE``.
    """

    start: int
    directions: NDArray[np.float64]
    paths: list[NDArray[np.int64]]
    stops: list[str]

    @property
    def reached(self) -> NDArray[np.bool_]:
        """Paths that ended on the stop level (the boundary)."""
        return np.array([s == STOP_BOUNDARY for s in self.stops], dtype=bool)


def epsilon_boundary(curvature, adjacency, region, epsilon: float) -> NDArray[np.int64]:
    """The boundary points of a curvature region: where its curvature falls to epsilon.

    Parameters
    ----------
    curvature : (N,) array_like of float
    adjacency : (N, N) sparse matrix
    region : (M,) array_like of int
        The region's points (curvature >= ``epsilon``, as the paper's D').
    epsilon : float
        The curvature threshold (the paper's :math:`\\varepsilon_{otsu}`).

    Returns
    -------
    (B,) ndarray of int64
        Sorted region points with a graph neighbour whose curvature is below
        ``epsilon`` (or undefined).

    Notes
    -----
    Line 27 of the paper's algorithm sends a path to every point of D' with
    "curvature(head(D')) ≡ ε_otsu". On sampled data no curvature equals ε
    exactly; the points where the curvature crosses ε are the region's points
    next to a point below it, which is this set. Unlike the default's
    boundary (:func:`curvskel.core.regions.boundary_points` of the
    footprint: every footprint point next to one outside), a region point on
    the cloud's edge whose curvature is still above ε is not on it.
    """
    c = np.asarray(curvature, dtype=np.float64).reshape(-1)
    a = sp.csr_matrix(adjacency)
    region = np.unique(np.asarray(region, dtype=np.int64))
    high = np.isfinite(c) & (c >= float(epsilon))
    hit = np.empty(region.size, dtype=bool)
    on_boundary(a.indptr, a.indices, a.data, region, high, hit)  # a neighbour outside c >= epsilon
    return region[hit]


def _launch(nbr_of, uv, start, theta, launch, allowed):
    """From ``start`` straight in direction ``theta`` until ``launch`` away in the plane."""
    d = np.array([np.cos(theta), np.sin(theta)])
    path = [start]
    seen = {start}
    while True:
        p = path[-1]
        nbrs = [q for q in nbr_of(p) if allowed[q] and q not in seen]
        if not nbrs:
            return path, False
        step = uv[nbrs] - uv[p]
        norm = np.linalg.norm(step, axis=1)
        cos = (step @ d) / np.where(norm > 0, norm, np.inf)
        q = int(nbrs[int(np.argmax(cos))])
        if cos.max() <= 0:
            return path, len(path) > 1
        path.append(q)
        seen.add(q)
        if (uv[q] - uv[start]) @ d >= launch:
            return path, True


def gradient_paths(
    points,
    field,
    adjacency,
    start: int,
    *,
    n_paths: int = N_PATHS,
    stop: float | None = None,
    allowed=None,
    plane=None,
    launch: float = 0.0,
    max_steps: int | None = None,
) -> GradientPaths:
    """Steepest-descent paths of ``field`` from ``start``, launched in ``n_paths`` directions.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    field : (N,) array_like of float
        The per-point values the paths descend: the curvature (the paper's
        level curves are of curvature), or any other (heights, displacement).
        NaN points are never entered.
    adjacency : (N, N) sparse matrix
        Euclidean-weighted adjacency (the octree 26- or pixel 8-adjacency).
    start : int
        The critical point (the field's maximum in the region).
    n_paths : int, optional
        Launch directions, equally spaced in angle (12 as in the paper's Fig. 3).
    stop : float, optional
        A path ends at the first point whose value is at or below this (the
        boundary level ε); default: only minima and edges end paths.
    allowed : (N,) array_like of bool, optional
        Points a path may visit (a region); default every point with a finite value.
    plane : Plane, optional
        The plane the launch directions are measured in; default the
        least-squares plane of the allowed points (the x-y plane where
        they span none).
    launch : float, optional
        Each path first goes straight in its direction until this far (in
        the plane) from ``start``: at a maximum the gradient vanishes, so the
        direction is set by the launch; the paper mode launches over the
        curvature's neighbourhood radius, the scale below which the
        curvature's gradient is that of the neighbourhood window itself.
        Default 0: one step.
    max_steps : int, optional
        A path stops after this many points (default: the allowed count).

    Returns
    -------
    GradientPaths

    Notes
    -----
    The paper's reading of a gradient path on sampled data: from a point
    ``p`` the path steps to the neighbour ``q`` of steepest descent, the
    largest :math:`(f_p - f_q) / \\lVert p - q \\rVert` among neighbours
    with :math:`f_q < f_p` (D8 flow direction, generalised to any graph).
    Such a path is perpendicular to the level curves (Sect. 3.2: "the surface
    gradient at a point is either zero or perpendicular to the level curve")
    and crosses them in order; on a surface of revolution it runs along a
    radius. It ends at the first point at or below ``stop`` (the boundary
    where :math:`c \\equiv \\varepsilon`), at a local minimum, or where no
    allowed neighbour is left. Paths may share points.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> pts = np.column_stack([np.zeros(5), np.arange(5.0), np.zeros(5)])  # launched along -y, +y
    >>> chain = sp.diags([1.0, 1.0], [-1, 1], shape=(5, 5), format="csr")
    >>> gp = gradient_paths(pts, [0.1, 0.2, 0.5, 0.3, 0.2], chain, 2, n_paths=2)
    >>> [p.tolist() for p in gp.paths], gp.stops
    ([[2, 1, 0], [2, 3, 4]], ['edge', 'edge'])
    """
    n_paths = check_positive_int(n_paths, "n_paths", minimum=1, maximum=MAX_PATHS)
    pts = np.asarray(points, dtype=np.float64)
    f = np.asarray(field, dtype=np.float64).reshape(-1)
    n = f.size
    a = sp.csr_matrix(adjacency)
    if a.shape != (n, n) or pts.shape[0] != n:
        raise ValueError(
            f"`points`, `field` and `adjacency` must describe the same {n} points; got "
            f"{pts.shape[0]} points and a {a.shape} adjacency"
        )
    ok = np.isfinite(f) & (
        np.ones(n, bool) if allowed is None else np.asarray(allowed, dtype=bool).reshape(-1)
    )
    start = int(start)
    if not 0 <= start < n or not ok[start]:
        raise ValueError(f"the start point {start} is not an allowed point with a finite value")
    sel = np.flatnonzero(ok)
    if plane is None:
        from .reference import fit_plane

        try:
            plane = fit_plane(pts[sel], trim_sigmas=1e6)
        except ValueError:  # collinear or too few points: angles in the x-y plane
            plane = None
    uv = np.full((n, 2), np.nan)  # only the allowed points are ever visited
    uv[sel] = plane.project(pts[sel]) if plane is not None else pts[sel, :2]
    indptr, indices, data = a.indptr, a.indices, a.data
    limit = (
        int(ok.sum())
        if max_steps is None
        else check_positive_int(max_steps, "max_steps", minimum=1)
    )
    stop_v = -np.inf if stop is None else float(stop)

    def nbr_of(p):
        s, e = indptr[p], indptr[p + 1]
        return indices[s:e][data[s:e] != 0]

    directions = -np.pi + (np.arange(n_paths, dtype=np.float64) + 0.5) * (2 * np.pi / n_paths)
    paths, stops = [], []
    for theta in directions:
        path, moved = _launch(nbr_of, uv, start, theta, launch, ok)
        why = STOP_EDGE
        if moved and f[path[-1]] <= stop_v:
            why = STOP_BOUNDARY
        elif moved:
            seen = set(path)
            while len(path) < limit:
                p = path[-1]
                nbrs = np.array([q for q in nbr_of(p) if ok[q] and q not in seen], dtype=np.int64)
                if nbrs.size == 0:
                    why = STOP_EDGE
                    break
                rate = (f[p] - f[nbrs]) / np.maximum(
                    np.linalg.norm(pts[nbrs] - pts[p], axis=1), 1e-300
                )
                best = int(np.argmax(rate))
                if rate[best] <= 0:
                    why = STOP_MINIMUM
                    break
                q = int(nbrs[best])
                path.append(q)
                seen.add(q)
                if f[q] <= stop_v:
                    why = STOP_BOUNDARY
                    break
        paths.append(np.array(path, dtype=np.int64))
        stops.append(why)
    return GradientPaths(start, directions, paths, stops)
