"""Transversal profiles across the level curves, the branches they form, and their curvature slope.

What the paper reads off its paths (Sects. 4.1, 5; Figs. 3, 6): the level
curves a path crosses, "the gap between the curvature value and the
Euclidean distance of the critical points", which "determines whether or not
deformation and the degree of slope", and "the number of branches and the
value of slope of them", which "determine how is the deformation: steep,
smooth, flat". The slope here is of curvature against distance along the
path, as the paper's charts plot it; the default description's slope
(:mod:`curvskel.core.describe`) is of the height, a different quantity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import otsu_threshold_values

__all__ = [
    "TransversalProfile",
    "Branches",
    "transversal_profile",
    "branches",
    "CURVATURE_SLOPE_FLAT",
    "CURVATURE_SLOPE_STEEP",
    "BRANCH_LENGTH_RATIO",
    "BRANCH_CURVATURE_RATIO",
]

#: Curvature-slope classes, from the relative slope (the fraction of the peak
#: curvature lost per neighbourhood radius along the path): flat below
#: CURVATURE_SLOPE_FLAT (fades over more than 20 radii) ...
CURVATURE_SLOPE_FLAT = 0.05
#: ... steep from CURVATURE_SLOPE_STEEP (most of the peak lost within one radius:
#: the curvature window's own response to a crease or a step), smooth between.
CURVATURE_SLOPE_STEEP = 0.8
#: Paths form two groups by length when the mean lengths of the two sides of
#: Otsu's split differ by at least this factor (Fig. 6: two dominant paths).
BRANCH_LENGTH_RATIO = 1.5
#: ... and two groups by the curvature they tend to when those differ by at
#: least this factor (Fig. 3: 0.03 against 0.005); as ``describe.GROUP_RATIO``.
BRANCH_CURVATURE_RATIO = 2.0


@dataclass(frozen=True, eq=False)
class TransversalProfile:
    """One path across the level curves.

    Attributes
    ----------
    indices : (L,) ndarray of int64
        The path, from the critical point.
    distance : (L,) ndarray of float64
        Distance along the path (0 at the critical point).
    euclidean : (L,) ndarray of float64
        Straight-line distance of each point from the critical point.
    curvature : (L,) ndarray of float64
    clusters : (C,) ndarray of int64
        The level-curve clusters the path passes through, in order (a run of
        points in one cluster counts once).
    levels : (C,) ndarray of int64
        Their levels.
    crossings : (C,) ndarray of int64
        Position on the path where it enters each cluster: the paper's
        critical points, "points belonging to different level curves" that
        "lie in the transversal path" (Sect. 3).
    gaps : (C - 1,) ndarray of float64
        Curvature lost per unit of Euclidean distance between consecutive
        critical points, :math:`(c_i - c_{i+1}) / (e_{i+1} - e_i)`.
    length : float
        ``distance[-1]``.
    slope : float
        Curvature lost per unit of distance along the path: minus the
        least-squares slope of curvature against distance (units: 1 / length).
    relative_slope : float
        ``slope`` times the neighbourhood radius over the peak curvature: the
        fraction of the peak lost per radius (dimensionless).
    slope_class : str
        ``"flat"``, ``"smooth"`` or ``"steep"`` from ``relative_slope``.
    reached_boundary : bool
        The path ended on the boundary level.
    """

    indices: NDArray[np.int64]
    distance: NDArray[np.float64]
    euclidean: NDArray[np.float64]
    curvature: NDArray[np.float64]
    clusters: NDArray[np.int64]
    levels: NDArray[np.int64]
    crossings: NDArray[np.int64]
    gaps: NDArray[np.float64]
    length: float
    slope: float
    relative_slope: float
    slope_class: str
    reached_boundary: bool

    @property
    def tail_curvature(self) -> float:
        """Median curvature of the outer half of the path (what it "tends to", Fig. 3)."""
        half = self.curvature[len(self.curvature) // 2 :]
        return float(np.nanmedian(half)) if np.isfinite(half).any() else float("nan")

    def to_dict(self) -> dict:
        return {
            "indices": self.indices.tolist(),
            "length": self.length,
            "distance": self.distance.tolist(),
            "euclidean": self.euclidean.tolist(),
            "curvature": [None if not np.isfinite(v) else float(v) for v in self.curvature],
            "clusters": self.clusters.tolist(),
            "levels": self.levels.tolist(),
            "crossings": self.crossings.tolist(),
            "gaps": self.gaps.tolist(),
            "slope": self.slope,
            "relative_slope": self.relative_slope,
            "slope_class": self.slope_class,
            "reached_boundary": self.reached_boundary,
        }


def _slope_class(relative_slope: float) -> str:
    if not np.isfinite(relative_slope) or relative_slope < CURVATURE_SLOPE_FLAT:
        return "flat"
    return "steep" if relative_slope >= CURVATURE_SLOPE_STEEP else "smooth"


def transversal_profile(
    points, curvature, path, clusters, *, radius: float, reached_boundary: bool = True
) -> TransversalProfile:
    """The profile of one path: the level curves it crosses, the gaps, its curvature slope.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    curvature : (N,) ndarray of float
    path : (L,) array_like of int
        From the critical point (a gradient path or a skeleton path).
    clusters : LevelClusters
        The level curves (:func:`~curvskel.core.level_clusters.level_clusters`).
    radius : float
        The curvature's neighbourhood radius (sets ``relative_slope``).
    reached_boundary : bool, optional
        Whether the path ended on the boundary (recorded).

    Returns
    -------
    TransversalProfile

    Notes
    -----
    The paper's conclusions: "The gap, between the curvature value and the
    Euclidean distance of the critical points, determines whether or not
    deformation and the degree of slope". The reading taken: at each critical
    point (where the path enters a new level curve) the curvature and the
    straight-line distance from the path's start are taken; the gap between
    consecutive ones is the curvature lost per distance, and the branch slope
    (Figs. 3, 6: curvature against distance) is the least-squares slope of
    the whole profile. A path that crosses no level curve has no gap: no
    deformation along it.

    Examples
    --------
    >>> from curvskel.core.level_clusters import LevelClusters
    >>> pts = np.column_stack([np.arange(4.0), np.zeros(4), np.zeros(4)])
    >>> lc = LevelClusters(np.array([0, 0, 1, 2], np.int32), np.array([2, 1, 0], np.int32),
    ...                    np.array([2, 1, 1]), np.array([1, 2, -1], np.int32), np.array([0, 0, 1], bool))
    >>> tp = transversal_profile(pts, np.array([0.3, 0.3, 0.2, 0.0]), [0, 1, 2, 3], lc, radius=1.0)
    >>> tp.clusters.tolist(), tp.crossings.tolist(), np.round(tp.gaps, 12).tolist()
    ([0, 1, 2], [0, 2, 3], [0.05, 0.2])
    """
    pts = np.asarray(points, dtype=np.float64)
    c = np.asarray(curvature, dtype=np.float64)
    path = np.asarray(path, dtype=np.int64)
    xyz = pts[path]
    distance = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))])
    euclid = np.linalg.norm(xyz - xyz[0], axis=1)
    curv = c[path]
    lab = clusters.labels[path].astype(np.int64)
    entry = np.flatnonzero(np.concatenate([[True], lab[1:] != lab[:-1]]))
    cl = lab[entry]
    levels = np.where(cl >= 0, clusters.level[np.maximum(cl, 0)], -1).astype(np.int64)
    de = np.diff(euclid[entry])
    gaps = (curv[entry][:-1] - curv[entry][1:]) / np.where(de > 0, de, np.nan)
    length = float(distance[-1])
    fin = np.isfinite(curv)
    slope = 0.0
    if length > 0 and fin.sum() >= 2:
        slope = -float(np.polyfit(distance[fin], curv[fin], 1)[0])
    peak = float(np.nanmax(curv)) if fin.any() else float("nan")
    rel = slope * float(radius) / peak if peak > 0 else float("nan")
    return TransversalProfile(
        path,
        distance,
        euclid,
        curv,
        cl,
        levels,
        entry.astype(np.int64),
        gaps,
        length,
        slope,
        rel,
        _slope_class(rel),
        bool(reached_boundary),
    )


@dataclass(frozen=True, eq=False)
class Branches:
    """The paths of one deformation grouped into branches.

    Attributes
    ----------
    group : (P,) ndarray of int64
        Group of each path: paths of similar length and tail curvature
        (0 = the longest group).
    n_groups : int
    branch : (P,) ndarray of int64
        Branch of each path: a run of paths of one group that are neighbours
        in angle around the critical point.
    n_branches : int
    group_length : list of float
        Mean path length of each group.
    group_curvature : list of float
        Mean tail curvature of each group.
    """

    group: NDArray[np.int64]
    n_groups: int
    branch: NDArray[np.int64]
    n_branches: int
    group_length: list[float]
    group_curvature: list[float]

    def to_dict(self) -> dict:
        return {
            "group": self.group.tolist(),
            "n_groups": self.n_groups,
            "branch": self.branch.tolist(),
            "n_branches": self.n_branches,
            "group_length": self.group_length,
            "group_curvature": self.group_curvature,
        }


def _split(values, ratio, log=False):
    """Two sides of Otsu's split of ``values`` (1 = the larger) when their means differ by ``ratio``."""
    out = np.zeros(len(values), dtype=np.int64)
    v = np.asarray(values, dtype=float)
    fin = np.isfinite(v) & (v > 0)
    if fin.sum() < 2 or np.ptp(v[fin]) <= 0:
        return out
    x = np.log(v[fin]) if log else v[fin]
    # Skimage's threshold_otsu, bit for bit
    t = otsu_threshold_values(x) if fin.sum() > 2 else x.mean()
    hi = np.zeros(len(v), dtype=bool)
    hi[fin] = x > t
    lo = fin & ~hi
    if hi.any() and lo.any() and v[hi].mean() >= ratio * v[lo].mean():
        out[hi] = 1
    return out


def branches(profiles, directions) -> Branches:
    """Group a deformation's paths by length and tail curvature, and count its branches.

    Parameters
    ----------
    profiles : list of TransversalProfile
    directions : (P,) array_like of float
        Launch angle of each path (radians), to order them around the critical point.

    Returns
    -------
    Branches

    Notes
    -----
    Sect. 4.1: "the chart shows the deformation as a set of branches which
    represents several minimum transversal paths. The number of branches and
    the value of slope of them determine how is the deformation". Fig. 3
    groups paths by the curvature they tend to (two groups, 0.03 and 0.005);
    Fig. 6 picks out paths "far from the rest" by length. The reading taken:
    paths are split by length (Otsu on log length, kept when the two means
    differ by ``BRANCH_LENGTH_RATIO``) and by tail curvature (Otsu, kept at
    ``BRANCH_CURVATURE_RATIO``); a group is one combination, and a branch is
    a run of paths of one group consecutive in angle (circularly). A round
    dent has one group and one branch; an elongated one two groups (long
    paths along its major axis, short ones across) and four branches.
    """
    p = len(profiles)
    if p == 0:
        z = np.zeros(0, dtype=np.int64)
        return Branches(z, 0, z, 0, [], [])
    lengths = np.array([t.length for t in profiles])
    tails = np.array([t.tail_curvature for t in profiles])
    key = 2 * (1 - _split(lengths, BRANCH_LENGTH_RATIO, log=True)) + (
        1 - _split(tails, BRANCH_CURVATURE_RATIO)
    )
    uniq = np.unique(key)
    group = np.searchsorted(uniq, key).astype(np.int64)
    order = np.argsort(np.asarray(directions, dtype=float), kind="stable")
    g = group[order]
    starts = np.concatenate([[True], g[1:] != g[:-1]])
    run = np.cumsum(starts) - 1
    if p > 1 and run[-1] > 0 and g[0] == g[-1]:
        run[run == run[-1]] = 0  # the last run goes round into the first
    branch = np.empty(p, dtype=np.int64)
    branch[order] = np.unique(run, return_inverse=True)[1]
    n_groups = int(uniq.size)
    return Branches(
        group,
        n_groups,
        branch,
        int(branch.max()) + 1,
        [float(lengths[group == k].mean()) for k in range(n_groups)],
        [
            float(np.nanmean(tails[group == k]))
            if np.isfinite(tails[group == k]).any()
            else float("nan")
            for k in range(n_groups)
        ],
    )
