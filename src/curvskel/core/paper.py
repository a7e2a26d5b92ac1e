"""The paper's algorithm as written (``analyze(..., method="paper")``): lines 14-30 and Sect. 3.2-4.1.

Beside the default (ours: hysteresis growth, height footprints, lobe
splits, coarser scales), this runs what Mateo, Gil & Torres describe:

- the deformations D' are the connected sets of points with curvature
  :math:`\\ge \\varepsilon_{otsu}` (lines 14-25; Otsu's threshold is both the
  seed and the growth level);
- their boundary points are where the curvature falls to
  :math:`\\varepsilon` (line 27, :func:`~curvskel.core.gradient_paths.epsilon_boundary`);
- FindMinPath (line 28) is Dijkstra from the critical (maximum-curvature)
  point to those boundary points (:func:`~curvskel.core.skeleton.curvature_skeleton`);
- the transversal paths follow the curvature gradient across the level-curve
  clusters (Sect. 3.2, :mod:`~curvskel.core.gradient_paths`,
  :mod:`~curvskel.core.level_clusters`), with their gaps, curvature slope and
  branches (Sect. 4.1, Figs. 3, 6; :mod:`~curvskel.core.transversal`);
- the same reading is taken along the minimum paths of line 28, as Sect. 4.1
  reads it ("a set of branches which represents several minimum transversal
  paths"): both are kept and named (:class:`PathReading`, ``"gradient"`` and
  ``"minimum"``).

Readings taken where the paper is ambiguous are in :func:`paper_regions` and
:func:`paper_deformations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .defaults import METHODS
from .gradient_paths import GradientPaths, epsilon_boundary, gradient_paths
from .level_clusters import LevelClusters
from .regions import Region, grow_regions
from .skeleton import curvature_skeleton
from .transversal import Branches, TransversalProfile, branches, transversal_profile

__all__ = [
    "PaperDescription",
    "PathReading",
    "read_paths",
    "end_directions",
    "paper_regions",
    "paper_deformations",
    "METHODS",
    "check_method",
    "PATH_KINDS",
]

#: The two sets of paths the paper mode reads Sect. 4.1 off, and what each is.
PATH_KINDS = {
    "gradient": "gradient paths: steepest descent of the curvature (Sect. 3.2, 5)",
    "minimum": "minimum paths: Dijkstra from the critical point to the boundary (line 28)",
}
SLOPE_CLASSES = ("flat", "smooth", "steep")


def check_method(method) -> str:
    """``method`` if it is one of ``METHODS``; a ValueError listing them otherwise."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(
            f"`method` must be one of {', '.join(repr(m) for m in METHODS)}; got {method!r}"
        )
    return method


@dataclass(frozen=True, eq=False)
class PathReading:
    """Sect. 4.1's reading of one set of paths from a critical point to the boundary.

    Attributes
    ----------
    kind : str
        ``"gradient"`` or ``"minimum"`` (see ``PATH_KINDS``).
    directions : (P,) ndarray of float64
        Angle of each path around the critical point (radians, in the
        plane's ``(u, v)`` axes): the launch angle of a gradient path, the
        direction of a minimum path's boundary point.
    profiles : list of TransversalProfile
        Per path: the level-curve clusters crossed, the critical points where
        it enters each, the gaps, the curvature slope and its class.
    branches : Branches
        The paths grouped, and the number of branches.
    """

    kind: str
    directions: NDArray[np.float64]
    profiles: list[TransversalProfile]
    branches: Branches

    @property
    def slope_classes(self) -> dict[str, int]:
        """How many paths fall in each curvature-slope class."""
        found = [p.slope_class for p in self.profiles]
        return {k: found.count(k) for k in SLOPE_CLASSES}

    @property
    def mean_relative_slope(self) -> float | None:
        slopes = [p.relative_slope for p in self.profiles]
        return float(np.nanmean(slopes)) if slopes else None

    def to_dict(self) -> dict:
        return {
            "paths": PATH_KINDS[self.kind],
            "n_paths": len(self.profiles),
            "n_branches": self.branches.n_branches,
            "n_groups": self.branches.n_groups,
            "branches": self.branches.to_dict(),
            "directions": self.directions.tolist(),
            "mean_relative_slope": self.mean_relative_slope,
            "slope_classes": self.slope_classes,
            "transversal_paths": [p.to_dict() for p in self.profiles],
        }


def read_paths(
    points, curvature, paths, clusters: LevelClusters, *, radius: float, directions, reached, kind
) -> PathReading:
    """Sect. 4.1's reading of any paths, each a sequence of point indices from the critical point.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    curvature : (N,) ndarray of float
    paths : list of (L,) array_like of int
        From the critical point (gradient paths, minimum paths, any other).
    clusters : LevelClusters
        The level curves the paths cross.
    radius : float
        The curvature's neighbourhood radius (the unit of the relative slope).
    directions : (P,) array_like of float
        Angle of each path around the critical point (orders them into branches).
    reached : (P,) array_like of bool
        Whether each path ended on the boundary level.
    kind : str
        A key of ``PATH_KINDS``.

    Returns
    -------
    PathReading
    """
    if kind not in PATH_KINDS:
        raise ValueError(f"`kind` must be one of {', '.join(map(repr, PATH_KINDS))}; got {kind!r}")
    profiles = [
        transversal_profile(points, curvature, p, clusters, radius=radius, reached_boundary=bool(r))
        for p, r in zip(paths, reached, strict=True)
    ]
    angles = np.asarray(directions, dtype=np.float64).reshape(-1)
    return PathReading(kind, angles, profiles, branches(profiles, angles))


def end_directions(points, paths, plane) -> NDArray[np.float64]:
    """Angle (radians, in ``plane``'s ``(u, v)`` axes) of each path's last point seen from its first."""
    if not paths:
        return np.empty(0, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    ends = np.array([[p[0], p[-1]] for p in paths], dtype=np.int64)
    d = plane.project(pts[ends[:, 1]]) - plane.project(pts[ends[:, 0]])
    return np.arctan2(d[:, 1], d[:, 0])


@dataclass(frozen=True, eq=False)
class PaperDescription:
    """What the paper reads off one deformation (Sects. 3.2, 4.1, 5).

    Attributes
    ----------
    gradient : GradientPaths
        The transversal paths: steepest descent of the curvature from the
        critical point to the boundary level.
    profiles : list of TransversalProfile
        Per gradient path: the level-curve clusters crossed, the gaps, the curvature slope.
    branches : Branches
        The gradient paths grouped, and the number of branches.
    n_boundary : int
        Boundary points, where the curvature falls to epsilon.
    minimum : PathReading or None
        The same reading along the deformation's minimum (Dijkstra) paths,
        the skeleton's representative paths (``Deformation.skeleton``), as
        Sect. 4.1 takes it; None in a description built without them.

    Notes
    -----
    ``to_dict()`` keeps the gradient paths' reading at the top level (as
    before the minimum paths were read) and adds ``"minimum_paths"``.
    """

    gradient: GradientPaths
    profiles: list[TransversalProfile]
    branches: Branches
    n_boundary: int
    minimum: PathReading | None = None

    @property
    def gradient_reading(self) -> PathReading:
        """The gradient paths' reading as a :class:`PathReading` (``kind="gradient"``)."""
        return PathReading("gradient", self.gradient.directions, self.profiles, self.branches)

    def to_dict(self) -> dict:
        g = self.gradient_reading
        out = {
            "n_boundary": self.n_boundary,
            "n_branches": self.branches.n_branches,
            "n_groups": self.branches.n_groups,
            "branches": self.branches.to_dict(),
            "directions": self.gradient.directions.tolist(),
            "stops": list(self.gradient.stops),
            "mean_relative_slope": g.mean_relative_slope,
            "transversal_paths": [p.to_dict() for p in self.profiles],
            "paths": PATH_KINDS["gradient"],
            "slope_classes": g.slope_classes,
        }
        if self.minimum is not None:
            out["minimum_paths"] = self.minimum.to_dict()
        return out


def paper_regions(
    curvature, adjacency, epsilon: float, *, min_points: int = 1
) -> tuple[list[NDArray[np.int64]], int]:
    """The deformations D' of lines 14-25: connected sets of curvature at least epsilon.

    Parameters
    ----------
    curvature : (N,) array_like of float
    adjacency : (N, N) sparse matrix
    epsilon : float
        :math:`\\varepsilon_{otsu}`, the seed and growth level.
    min_points : int, optional
        Regions with fewer points are dropped (the paper keeps all; 1 keeps all).

    Returns
    -------
    (list of (M,) ndarray of int64, int)
        The regions' sorted points, by decreasing maximum curvature, and how
        many were dropped as too small.

    Notes
    -----
    Lines 14-25: R holds the points with curvature >= ε, by decreasing
    curvature; the head of R starts a candidate list C, and adjacent points
    are added while "curvature(head(D')) ≤ ε_otsu" (line 21). Read
    literally, a seed (curvature > ε) would never grow and every point of R
    would be its own deformation; the reading taken is ``≥ ε``: a region
    grows over adjacent points at or above ε, so it is the connected
    component of {c >= ε} holding its seed
    (:func:`~curvskel.core.regions.grow_regions` with both thresholds ε).
    The text's D' / C mix-up (line 20 adds head(D') to D') is read as
    "move head(C) into D'".
    """
    labels = grow_regions(curvature, adjacency, seed_threshold=epsilon, boundary_threshold=epsilon)
    n = int(labels.max()) + 1 if labels.size else 0
    order = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[order], np.arange(n + 1))
    out, dropped = [], 0
    for k in range(n):
        idx = np.sort(order[starts[k] : starts[k + 1]]).astype(np.int64)
        if idx.size < min_points:
            dropped += 1
            continue
        out.append(idx)
    return out, dropped


def _measure(idx, heights):
    """Depth and sign of a curvature region: the height (or displacement) of its extreme point."""
    h = heights[idx]
    fin = np.isfinite(h)
    if not fin.any():
        return 0.0, -1
    j = int(np.argmax(np.where(fin, np.abs(h), -np.inf)))
    depth = float(h[j])
    return depth, (-1 if depth < 0 else 1)


def paper_deformations(
    points,
    curvature,
    adjacency,
    epsilon: float,
    clusters: LevelClusters,
    plane,
    *,
    heights,
    radius: float,
    min_points: int,
    n_paths: int,
    noise: float = 0.0,
):
    """Regions, boundaries, minimum paths and transversal paths of the paper's algorithm.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    curvature : (N,) ndarray of float
    adjacency : (N, N) sparse matrix
    epsilon : float
        :math:`\\varepsilon_{otsu}`.
    clusters : LevelClusters
        The level curves the transversal paths cross.
    plane : Plane
        The global reference plane (the paper has no local one).
    heights : (N,) ndarray of float
        Heights the depth is read from: above ``plane``, or the displacement
        from a reference scan when one was given.
    radius : float
        The curvature's neighbourhood radius: the launch of the gradient
        paths and the unit of the relative slope.
    min_points : int
        Smallest region kept.
    n_paths : int
        Gradient paths, and representative minimum paths, per region.
    noise : float, optional
        Recorded as each region's noise.

    Returns
    -------
    list of (Region, (B,) ndarray of int64, Skeleton, PaperDescription), dict
        Per deformation, by decreasing peak curvature: its region, its
        boundary points, its minimum paths (FindMinPath, line 28) and what the
        paper reads off it; and the rejected counts (``too_small``).

    Notes
    -----
    The critical point is the region's maximum-curvature point (the head of
    D'). The depth is not in the paper; it is read at the region's point of
    largest |height| (or |displacement|), signed, so that the paper mode can
    be scored like the default. The gradient paths descend the curvature
    (the paper's level curves are of curvature; its "topographic profiles in
    the local maximum gradient directions") inside the region and stop at
    the boundary level ε; each is launched over one neighbourhood radius in
    its direction, since at the maximum the gradient vanishes. Sect. 4.1's
    reading (clusters crossed, gaps, slopes, branches) is taken along both
    the gradient paths and the minimum paths (``PaperDescription.minimum``);
    a minimum path's direction is that of its boundary point.
    """
    c = np.asarray(curvature, dtype=np.float64)
    regions, dropped = paper_regions(c, adjacency, epsilon, min_points=min_points)
    out = []
    allowed = np.zeros(c.size, dtype=bool)
    for idx in regions:
        crit = int(idx[np.nanargmax(c[idx])])
        boundary = epsilon_boundary(c, adjacency, idx, epsilon)
        depth, sign = _measure(idx, heights)
        region = Region(
            idx, boundary, crit, plane, sign, depth, float(noise), crit, float(radius), float("nan")
        )
        allowed[:] = False
        allowed[idx] = True
        # a region point next to one below epsilon is on the boundary level; a path may step onto
        # the point below it too (the crossing), so the allowed set is the region and its ring
        ring = np.unique(adjacency[boundary].indices) if boundary.size else np.empty(0, np.int64)
        allowed[ring] = True
        gp = gradient_paths(
            points,
            c,
            adjacency,
            crit,
            n_paths=n_paths,
            stop=epsilon,
            allowed=allowed,
            plane=plane,
            launch=radius,
        )
        grad = read_paths(
            points,
            c,
            gp.paths,
            clusters,
            radius=radius,
            directions=gp.directions,
            reached=gp.reached,
            kind="gradient",
        )
        skel = curvature_skeleton(
            points, adjacency, idx, crit, boundary, n_paths=n_paths, plane=plane
        )
        minimum = read_paths(
            points,
            c,
            skel.paths,
            clusters,
            radius=radius,
            directions=end_directions(points, skel.paths, plane),
            reached=np.ones(len(skel.paths), dtype=bool),
            kind="minimum",
        )
        desc = PaperDescription(gp, grad.profiles, grad.branches, int(boundary.size), minimum)
        out.append((region, boundary, skel, desc))
    return out, {"too_small": dropped}
