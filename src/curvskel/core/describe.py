"""Numbers that say how a surface was deformed: path profiles and deformation descriptors (Sect. 4.1)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import median, otsu_threshold_values
from .neighbors import Neighborhoods
from .regions import Region
from .skeleton import Skeleton

__all__ = [
    "PathProfile",
    "DeformationDescription",
    "describe_paths",
    "describe_region",
    "point_areas",
    "HOMOGENEOUS_CV",
    "DOMINANT_RATIO",
    "GROUP_RATIO",
    "SLOPE_FLAT",
    "SLOPE_STEEP",
]

#: Path lengths with a coefficient of variation at most this are homogeneous
#: (a round deformation, §4.1); above it the deformation is heterogeneous.
HOMOGENEOUS_CV = 0.2
#: A path at least this many times the median path length is dominant (Fig. 6).
DOMINANT_RATIO = 1.5
#: Points per step of the area division (its integer temporaries stay small).
_AREA_BLOCK = 65_536
#: Paths split into two groups when the groups' typical curvatures differ
#: by at least this factor (Fig. 3 shows 0.03 vs 0.005).
GROUP_RATIO = 2.0
#: Slope classes from the steepest height gradient (rise over run) along a path:
#: flat below SLOPE_FLAT (about 3 degrees), steep from SLOPE_STEEP (about
#: 20 degrees), smooth in between.
SLOPE_FLAT = 0.05
SLOPE_STEEP = 0.35


@dataclass(frozen=True, eq=False)
class PathProfile:
    """One minimum path and what the surface does along it.

    Attributes
    ----------
    indices : (L,) ndarray of int64
        Points from the critical point to the boundary point.
    distance : (L,) ndarray of float64
        Cumulative Euclidean distance along the path (0 at the critical point).
    curvature : (L,) ndarray of float64
        Curvature of each point.
    height : (L,) ndarray of float64
        Signed height above the deformation's reference plane.
    length : float
        ``distance[-1]``: the sum of the path's edge lengths.
    slope : float
        Steepest rise over run, |dh| / |d(in-plane distance)|, over steps of
        half the curvature scale (the tangent of the steepest slope angle).
    slope_class : str
        ``"flat"``, ``"smooth"`` or ``"steep"``.
    tail_curvature : float
        Median curvature of the outer half of the path, the value the path
        "tends to" in Fig. 3.
    group : int
        Group of paths with similar tail curvature (0 = the more curved).
    dominant : bool
        Far longer than the others (``DOMINANT_RATIO`` times the median).
    """

    indices: NDArray[np.int64]
    distance: NDArray[np.float64]
    curvature: NDArray[np.float64]
    height: NDArray[np.float64]
    length: float
    slope: float
    slope_class: str
    tail_curvature: float
    group: int
    dominant: bool

    def to_dict(self) -> dict:
        return {
            "indices": self.indices.tolist(),
            "length": self.length,
            "distance": self.distance.tolist(),
            "curvature": _nan_list(self.curvature),
            "height": self.height.tolist(),
            "slope": self.slope,
            "slope_class": self.slope_class,
            "tail_curvature": _nan_float(self.tail_curvature),
            "group": self.group,
            "dominant": self.dominant,
        }


@dataclass(frozen=True, eq=False)
class DeformationDescription:
    """Descriptors of one deformation, in the cloud's units.

    Attributes
    ----------
    kind : str
        ``"dent"`` (pressed in, away from the sensor / below the sheet) or ``"bulge"``.
    depth : float
        Signed displacement of the deepest point from the reference plane.
    area : float
        Footprint area (sum of per-point areas).
    volume : float
        Signed displaced volume, sum of area x height over the footprint.
    centroid : (3,) ndarray of float64
        Area-weighted centre of the footprint.
    axes : (2,) ndarray of float64
        Semi-axes (major, minor) of the footprint's equivalent ellipse (the
        uniform ellipse with the same second moments).
    axis_directions : (2, 3) ndarray of float64
        Unit directions of those axes.
    path_lengths : (P,) ndarray of float64
    length_cv : float
        Coefficient of variation (std / mean) of the path lengths.
    homogeneous : bool
        ``length_cv <= HOMOGENEOUS_CV``: a round, homogeneous deformation.
    group_curvature : list of float
        Mean tail curvature of each path group.
    dominant_paths : list of int
        Positions (in ``paths``) of dominant paths.
    paths : list of PathProfile
    """

    kind: str
    depth: float
    area: float
    volume: float
    centroid: NDArray[np.float64]
    axes: NDArray[np.float64]
    axis_directions: NDArray[np.float64]
    path_lengths: NDArray[np.float64]
    length_cv: float
    homogeneous: bool
    group_curvature: list[float] = field(default_factory=list)
    dominant_paths: list[int] = field(default_factory=list)
    paths: list[PathProfile] = field(default_factory=list)


def _nan_float(x):
    return None if not np.isfinite(x) else float(x)


def _nan_list(a):
    return [None if not np.isfinite(v) else float(v) for v in a]


def point_areas(
    points, neighborhoods: Neighborhoods, *, rows=None, normals=None
) -> NDArray[np.float64]:
    """Surface area each point stands for, from its neighbourhood's density.

    For a fixed radius ``r`` a neighbourhood with ``n`` points covers a disc
    of area :math:`\\pi r^2`, so each point stands for :math:`\\pi r^2 / n`.
    For k nearest neighbours the disc reaches the farthest neighbour at
    distance :math:`\\rho`, with :math:`n - 1` points strictly inside, the
    usual unbiased density estimate: :math:`\\pi \\rho^2 / (n - 1)`. An image
    window is a square, not a disc (that estimate would be :math:`\\pi/2` too
    large), and a grid knows its own cells: a pixel stands for
    :math:`|\\Delta_u \\times \\Delta_v|`, its steps to the next pixel along
    the row and the column (the shorter side, so a depth jump on one side is
    not counted), projected on the pixel's fitted tangent plane when its
    ``normals`` are given (sensor noise tilts single cells and would add
    area). NaN where the neighbourhood has fewer than 3 points (or a
    pixel has no valid neighbour along a row or a column), and outside
    ``rows`` (indices) when given.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    neighborhoods : Neighborhoods
        The neighbourhoods the curvature was computed on.
    rows : (R,) array_like of int, optional
        Only these points (the others NaN).
    normals : (N, 3) ndarray of float, optional
        Per-point normals: a grid cell is projected on its tangent plane.

    Returns
    -------
    (N,) ndarray of float64
        Area per point, in squared cloud units.
    """
    sizes = neighborhoods.sizes
    if rows is None:
        rows = np.flatnonzero(sizes >= 3)
    else:
        rows = np.unique(np.asarray(rows, dtype=np.int64))
        rows = rows[sizes[rows] >= 3]
    if neighborhoods.grid is not None:
        from .._kernels.window import pixel_areas

        valid, (h, w) = neighborhoods.grid
        nrm = (
            np.empty((0, 3)) if normals is None else np.ascontiguousarray(normals, dtype=np.float64)
        )
        out = np.full(len(sizes), np.nan)
        pixel_areas(np.ascontiguousarray(points, dtype=np.float64), valid, h, w, rows, nrm, out)
        return out
    if neighborhoods.method == "radius":
        r = neighborhoods.parameters["radius"]
        out = np.full(len(sizes), np.nan)
        out[rows] = np.pi * r * r / sizes[rows]
        return out
    # pi rho^2 / (size - 1) in place in the radii (NaN off `rows`): no full-size temporaries
    out = neighborhoods.radii(points, rows)
    np.square(out, out=out)
    out *= np.pi
    for start in range(0, rows.size, _AREA_BLOCK):
        block = rows[start : start + _AREA_BLOCK]
        out[block] /= sizes[block] - 1
    return out


def _slope(distance, height, step):
    if distance[-1] <= 0:
        return 0.0
    step = min(step, distance[-1])
    grid = np.arange(0.0, distance[-1] + 1e-12 * distance[-1], step)
    if grid[-1] < distance[-1]:
        grid = np.append(grid, distance[-1])
    h = np.interp(grid, distance, height)
    return float(np.max(np.abs(np.diff(h)) / np.diff(grid))) if grid.size > 1 else 0.0


def _slope_class(slope):
    if slope < SLOPE_FLAT:
        return "flat"
    return "steep" if slope >= SLOPE_STEEP else "smooth"


def _groups(tails):
    """Two groups by Otsu on the tail curvatures when they differ enough, else one."""
    groups = np.zeros(len(tails), dtype=int)
    finite = np.isfinite(tails)
    if finite.sum() < 4 or np.ptp(tails[finite]) <= 0:
        return groups, [float(np.nanmean(tails))] if finite.any() else []
    t = otsu_threshold_values(tails[finite])  # skimage's threshold_otsu, bit for bit
    hi = finite & (tails > t)
    lo = finite & ~hi
    if (
        hi.sum() >= 2
        and lo.sum() >= 2
        and tails[hi].mean() >= GROUP_RATIO * max(tails[lo].mean(), 1e-300)
    ):
        groups[lo] = 1
        return groups, [float(tails[hi].mean()), float(tails[lo].mean())]
    return groups, [float(np.nanmean(tails))]


def describe_paths(
    points, curvature, skeleton: Skeleton, plane, *, radius: float, displacement=None
) -> list[PathProfile]:
    """Profiles (distance, curvature, height) and slope of each representative path.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    curvature : (N,) ndarray of float
    skeleton : Skeleton
        The deformation's minimum paths (:func:`~curvskel.core.skeleton.curvature_skeleton`).
    plane : Plane
        The reference the heights are measured from.
    radius : float
        The curvature neighbourhood radius: the slope is measured over steps
        of half of it, where the height is meaningful, not between noisy
        adjacent points.
    displacement : (N,) array_like of float, optional
        Per-point displacement from a reference surface, the heights instead
        of those above ``plane``.

    Returns
    -------
    list of PathProfile
        One per representative path, in the skeleton's order.

    See Also
    --------
    describe_region : the whole deformation's description, these profiles included.
    """
    pts = np.asarray(points, dtype=np.float64)
    c = np.asarray(curvature, dtype=np.float64)
    raw = []
    for path in skeleton.paths:
        steps = np.linalg.norm(np.diff(pts[path], axis=0), axis=1)
        dist = np.concatenate([[0.0], np.cumsum(steps)])
        height = plane.height(pts[path]) if displacement is None else np.asarray(displacement)[path]
        half = c[path[len(path) // 2 :]]
        tail = float(np.nanmedian(half)) if np.isfinite(half).any() else np.nan
        raw.append((path, dist, c[path], height, tail))
    tails = np.array([r[4] for r in raw], dtype=float)
    groups, _ = _groups(tails) if raw else (np.zeros(0, int), [])
    lengths = np.array([r[1][-1] for r in raw])
    med = median(lengths) if lengths.size else 0.0
    out = []
    for i, (path, dist, curv, height, tail) in enumerate(raw):
        run = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(plane.project(pts[path]), axis=0), axis=1))]
        )
        slope = _slope(run, height, 0.5 * radius)
        out.append(
            PathProfile(
                path,
                dist,
                curv,
                height,
                float(dist[-1]),
                slope,
                _slope_class(slope),
                tail,
                int(groups[i]),
                bool(med > 0 and dist[-1] >= DOMINANT_RATIO * med),
            )
        )
    return out


def describe_region(
    points,
    curvature,
    region: Region,
    skeleton: Skeleton,
    areas,
    *,
    radius: float,
    displacement=None,
) -> DeformationDescription:
    """Depth, area, volume, centroid, ellipse axes and path statistics of one deformation.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    curvature : (N,) ndarray of float
    region : Region
        The deformation's footprint (:func:`~curvskel.core.regions.find_regions`).
    skeleton : Skeleton
        Its minimum paths (:func:`~curvskel.core.skeleton.curvature_skeleton`).
    areas : (N,) array_like of float
        The surface area each point stands for (:func:`point_areas`).
    radius : float
        The curvature neighbourhood radius (see :func:`describe_paths`).
    displacement : (N,) array_like of float, optional
        Per-point displacement from a reference surface: the heights, for the
        volume and the path profiles, instead of those above the region's
        reference plane.

    Returns
    -------
    DeformationDescription

    See Also
    --------
    describe_paths : the profile and slope of each path.
    curvskel.core.skeleton.curvature_skeleton : the paths described.
    """
    pts = np.asarray(points, dtype=np.float64)
    idx = region.indices
    plane = region.plane
    a = np.asarray(areas, dtype=np.float64)[idx]
    a = np.where(np.isfinite(a), a, np.nanmedian(a) if np.isfinite(a).any() else 0.0)
    h = plane.height(pts[idx]) if displacement is None else np.asarray(displacement)[idx]
    area = float(a.sum())
    volume = float((a * h).sum())
    w = a / area if area > 0 else np.full(len(idx), 1.0 / len(idx))
    centroid = (w[:, None] * pts[idx]).sum(axis=0)
    uv = plane.project(pts[idx])
    d = uv - (w[:, None] * uv).sum(axis=0)
    cov = (w[:, None, None] * d[:, :, None] * d[:, None, :]).sum(axis=0)
    evals, evecs = np.linalg.eigh(cov)
    # A uniform ellipse with semi-axis s has variance s^2 / 4 along it.
    axes = 2.0 * np.sqrt(np.maximum(evals[::-1], 0.0))
    directions = evecs[:, ::-1].T @ plane.axes
    paths = describe_paths(
        pts, curvature, skeleton, plane, radius=radius, displacement=displacement
    )
    lengths = np.array([p.length for p in paths])
    mean = float(lengths.mean()) if lengths.size else 0.0
    cv = float(lengths.std() / mean) if mean > 0 else 0.0
    _, group_curv = _groups(np.array([p.tail_curvature for p in paths])) if paths else (None, [])
    return DeformationDescription(
        kind="dent" if region.sign < 0 else "bulge",
        depth=float(region.depth),
        area=area,
        volume=volume,
        centroid=centroid,
        axes=axes,
        axis_directions=directions,
        path_lengths=lengths,
        length_cv=cv,
        homogeneous=bool(cv <= HOMOGENEOUS_CV),
        group_curvature=group_curv,
        dominant_paths=[i for i, p in enumerate(paths) if p.dominant],
        paths=paths,
    )
