"""A survey plan: the whole-cloud decisions of :func:`~curvskel.analyze`, made once and frozen.

:func:`~curvskel.analyze` decides several things from the whole cloud before
it looks for a deformation: the neighbourhood radius (from the spacing and
noise), the base plane (from a sample), the seed and boundary thresholds
(from the histogram of all curvatures), the octree leaf (grown until the
surface is one piece), the median graph edge, the coarser scales of the
ladder with their own thresholds, and every cell grid starts at the
points' lowest corner. A part of the cloud (a survey's tile) would decide
them all differently. :func:`survey_plan` makes these decisions once, on the
whole cloud or on a sample of a survey, and ``analyze(part, plan=plan)``
takes them as they are, so that a deformation is computed from the same
points with the same numbers whichever part holds it
(:mod:`curvskel.tiles`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._kernels.cellgrid import grid_origin
from .._kernels.graph import edge_median
from ..cloud import PointCloud
from ..io import as_cloud
from .adjacency import adjacency_connected
from .curvature import compute_curvature
from .defaults import HISTOGRAM_BINS
from .multiscale import MAX_OCTAVES, CurvatureScale, curvature_scales
from .reference import Plane, fit_plane
from .regions import RegionNumbers
from .scale import ScaleChoice, _neighborhoods
from .threshold import hysteresis_thresholds

__all__ = ["SurveyPlan", "survey_plan", "LEAF_SPACINGS", "PLANE_SAMPLE"]

#: Octree leaf size, in mean point spacings: leaves of 1.25 spacings (about 1.6
#: points a leaf; random points percolate from 0.75) connect every point to its
#: neighbours on even samplings (grids, jittered grids, Poisson-disk, random
#: points); uneven ones grow it until the surface is one piece
#: (:func:`curvskel.core.adjacency.adjacency_connected`).
LEAF_SPACINGS = 1.25
#: Points of the cloud the base plane is fitted to (drawn with ``rng``).
PLANE_SAMPLE = 20_000


def plane_sample(vpts, rng):
    """At most ``PLANE_SAMPLE`` valid points, for the base plane and the search extent."""
    return (
        vpts
        if len(vpts) <= PLANE_SAMPLE
        else vpts[np.random.default_rng(rng).choice(len(vpts), PLANE_SAMPLE, replace=False)]
    )


def base_plane(cloud: PointCloud, sample) -> Plane:
    """The surface's plane, its normal towards the sensor when the cloud has a viewpoint, else
    along the cloud's stated ``up`` (else +z)."""
    up = cloud.up
    if cloud.viewpoint is not None:
        up = cloud.viewpoint - sample.mean(axis=0)
    try:
        return fit_plane(sample, up=up)
    except ValueError as exc:
        raise ValueError(f"the valid points do not span a surface: {exc}") from None


@dataclass(frozen=True, eq=False)
class SurveyPlan:
    """The whole-survey decisions :func:`~curvskel.analyze` takes with ``plan=``.

    Attributes
    ----------
    scale : ScaleChoice
        The neighbourhood radius, with the spacing and noise it came from.
    plane : Plane
        The base plane (heights, the side of dents, normal orientation).
    seed_threshold, boundary_threshold : float
        The hysteresis thresholds of the first scale's curvature.
    median, sigma : float
        Median and robust deviation of the first scale's curvature (each
        candidate's significance).
    leaf : float
        Octree leaf of the adjacency graph.
    edge : float
        Median edge length of that graph (the footprint's enclosure raster).
    n_valid : int
        Valid points the decisions were made on (against each coarser
        scale's ``n_points``: its smallest candidate).
    anchor : (3,) tuple of float
        The corner every cell grid starts at (at or below every point of the survey).
    scales : tuple of CurvatureScale
        The coarser scales, with their thresholds (their ``curvature`` empty).
    extent : float
        The surface's smaller in-plane extent, which bounds the ladder.
    sample : dict
        What the decisions were made on (``rule``, ``n_points``, ...).
    """

    scale: ScaleChoice
    plane: Plane
    seed_threshold: float
    boundary_threshold: float
    median: float
    sigma: float
    leaf: float
    edge: float
    n_valid: int
    anchor: tuple
    scales: tuple = ()
    extent: float = float("nan")
    sample: dict = field(default_factory=dict)

    @property
    def support(self) -> float:
        """How far from a point the curvature it is given looks: the largest radius, plus
        the diagonal of the coarsest thinning voxel (a point takes its voxel's value)."""
        reach = self.scale.radius
        for sc in self.scales:
            reach = max(reach, sc.radius + np.sqrt(3.0) * sc.step)
        return float(reach)

    def region_numbers(self) -> RegionNumbers:
        """The ``survey`` numbers of :func:`~curvskel.core.regions.find_regions`."""
        return RegionNumbers(
            median=self.median, sigma=self.sigma, edge=self.edge, n_valid=self.n_valid
        )

    def to_dict(self) -> dict:
        return {
            "scale": self.scale.to_dict(),
            "plane": {
                "origin": self.plane.origin.tolist(),
                "normal": self.plane.normal.tolist(),
                "axes": self.plane.axes.tolist(),
                "residual": self.plane.residual,
                "n_inliers": self.plane.n_inliers,
            },
            "seed_threshold": self.seed_threshold,
            "boundary_threshold": self.boundary_threshold,
            "median": self.median,
            "sigma": self.sigma,
            "leaf": self.leaf,
            "edge": self.edge,
            "n_valid": self.n_valid,
            "anchor": list(self.anchor),
            "scales": [sc.to_dict() | {"spread": sc.spread} for sc in self.scales],
            "extent": self.extent,
            "support": self.support,
            "sample": self.sample,
        }

    @classmethod
    def from_dict(cls, d: dict) -> SurveyPlan:
        """The plan :meth:`to_dict` wrote (a result's ``parameters["plan"]``), to run again."""
        s = d["scale"]
        p = d["plane"]
        plane = Plane(
            np.asarray(p["origin"], dtype=np.float64),
            np.asarray(p["normal"], dtype=np.float64),
            np.asarray(p["axes"], dtype=np.float64),
            float(p["residual"]),
            int(p["n_inliers"]),
        )
        scales = tuple(
            CurvatureScale(
                float(sc["radius"]),
                np.empty(0),
                (np.empty(0, dtype=np.int32),),
                float(sc["seed"]),
                float(sc["boundary"]),
                float(sc["median"]),
                float(sc["sigma"]),
                float(sc["step"]),
                int(sc["n_points"]),
                float(sc["spread"]),
            )
            for sc in d["scales"]
        )
        return cls(
            ScaleChoice(
                float(s["radius"]), float(s["spacing"]), float(s["noise"]), s["limited_by"]
            ),
            plane,
            float(d["seed_threshold"]),
            float(d["boundary_threshold"]),
            float(d["median"]),
            float(d["sigma"]),
            float(d["leaf"]),
            float(d["edge"]),
            int(d["n_valid"]),
            tuple(float(a) for a in d["anchor"]),
            scales,
            float(d["extent"]),
            dict(d.get("sample", {})),
        )


def survey_plan(
    data,
    *,
    anchor=None,
    extent: float | None = None,
    bins: int = HISTOGRAM_BINS,
    octaves: int = MAX_OCTAVES,
    rng: int = 0,
    sample: dict | None = None,
) -> SurveyPlan:
    """The decisions :func:`~curvskel.analyze` would make on ``data``, frozen for its parts.

    Parameters
    ----------
    data : PointCloud or (N, 3) array_like
        An unstructured cloud: the whole survey when it fits in memory, else
        a sample of it at full density (:func:`curvskel.tiles.plan_tiles`
        takes whole tiles spread over the survey).
    anchor : (3,) array_like of float, optional
        The corner every cell grid starts at; it must lie at or below every
        point of the survey (default: the lowest corner of ``data``).
    extent : float, optional
        The survey's smaller in-plane extent, which bounds the coarser
        scales (default: that of ``data``'s plane sample, as ``analyze``).
    bins : int, optional
        Histogram bins of the thresholds.
    octaves : int, optional
        Coarser scales at most.
    rng : int, optional
        Seed of the samples the spacing, noise and plane are measured on.
    sample : dict, optional
        How ``data`` was drawn from the survey, recorded in the plan.

    Returns
    -------
    SurveyPlan

    Notes
    -----
    Each decision is the one ``analyze`` makes: the automatic radius
    (:func:`~curvskel.core.scale.choose_radius`), the plane of
    ``PLANE_SAMPLE`` points, the hysteresis thresholds of the curvature
    histogram, the octree leaf that keeps the surface in one piece (``data``
    made of separate tiles keeps the leaf of each: a step that joins no
    pieces is not taken), the ladder of coarser scales; all on grids
    anchored at ``anchor``.
    """
    cloud = as_cloud(data)
    if cloud.organized:
        raise ValueError(
            "a survey plan is for unstructured clouds (a survey's points); "
            "an organized frame is analysed whole"
        )
    vpts = cloud.points if cloud.n_valid == cloud.n_points else cloud.points[cloud.valid]
    anchor = vpts.min(axis=0) if anchor is None else np.asarray(anchor, dtype=np.float64).reshape(3)
    with grid_origin(anchor):
        nb, choice = _neighborhoods(cloud, None, None, None, rng)
        pts_sample = plane_sample(vpts, rng)
        plane = base_plane(cloud, pts_sample)
        curv = compute_curvature(cloud.points, nb, direction=plane.normal)
        del nb
        rule = hysteresis_thresholds(curv.curvature, bins=bins)
        connected = adjacency_connected(
            cloud.points, LEAF_SPACINGS * choice.spacing, valid=cloud.valid
        )
        edge = edge_median(connected.graph, cloud.points)
        if extent is None:
            uv = plane.project(pts_sample)
            extent = float(min(np.ptp(uv[:, 0]), np.ptp(uv[:, 1])))
        scales = (
            curvature_scales(
                cloud,
                choice.radius,
                choice.spacing,
                extent=extent,
                direction=plane.normal,
                octaves=octaves,
                bins=bins,
            )
            if octaves
            else []
        )
    frozen = tuple(
        CurvatureScale(
            sc.radius,
            np.empty(0),
            (np.empty(0, dtype=np.int32),),
            sc.seed_threshold,
            sc.boundary_threshold,
            sc.median,
            sc.sigma,
            sc.step,
            sc.n_points,
            sc.spread,
        )
        for sc in scales
    )
    record = (
        {"rule": "the whole cloud", "n_points": int(cloud.n_valid)}
        if sample is None
        else dict(sample)
    )
    return SurveyPlan(
        choice,
        plane,
        float(rule.seed),
        float(rule.boundary),
        float(rule.median),
        float(rule.sigma),
        float(connected.leaf),
        float(edge),
        int(cloud.n_valid),
        tuple(float(a) for a in anchor),
        frozen,
        float(extent),
        record,
    )
