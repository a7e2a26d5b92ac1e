"""Coarser curvature scales: an octave ladder above the automatic radius.

A bend of curvature :math:`\\kappa` seen by a neighbourhood of radius
:math:`r` gives a PCA curvature of about :math:`\\kappa^2 r^2 / 24`, the
sensor noise :math:`2\\sigma^2 / r^2`: the signal-to-noise ratio grows as
:math:`r^4` until the neighbourhood is as wide as the deformation, and falls
beyond. No single radius serves a 1 cm dent and a 20 cm one, so
:func:`curvature_scales` measures the curvature again at twice, four times ...
the automatic radius, each on a cloud thinned to keep about the same number of
points per neighbourhood (the work of all the coarser scales together is about
a third of the first). Every scale has its own thresholds, from its own
curvature distribution, and :func:`curvskel.core.regions.find_regions` takes the
candidates of all of them, the most significant first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._kernels.cellgrid import _index_dtype, sort_cells, take_rows
from .curvature import compute_curvature
from .defaults import HISTOGRAM_BINS
from .neighbors import neighbors_radius, neighbors_window
from .threshold import hysteresis_thresholds

__all__ = [
    "CurvatureScale",
    "curvature_scales",
    "scale_radii",
    "MAX_OCTAVES",
    "MAX_RADIUS_EXTENT",
    "MIN_SCALE_POINTS",
    "MIN_SPREAD_FRACTION",
]

#: Coarser scales searched above the automatic radius, each twice the one before ...
MAX_OCTAVES = 4
#: ... while the radius is at most this fraction of the surface's smaller
#: in-plane extent (a neighbourhood wider than that sees the whole sheet's
#: border, not a deformation on it) ...
MAX_RADIUS_EXTENT = 1.0 / 6.0
#: ... and the thinned cloud keeps at least this many points.
MIN_SCALE_POINTS = 400
#: A coarser scale sees only points whose neighbourhood spreads over the
#: surface at least this fraction of the scale's median in-plane variance
#: (lambda1 + lambda2): a neighbourhood cut by the border of the data has a
#: curvature of its shape, not of the surface's, and at a wide radius the
#: border band is a large part of the cloud. A half disc keeps 0.64 of a full
#: disc's in-plane variance, a quarter disc (a corner) 0.28; invalid pixels
#: scattered through a disc (holes in the data) keep about all of it.
MIN_SPREAD_FRACTION = 0.75


@dataclass(frozen=True, eq=False)
class CurvatureScale:
    """The curvature of the cloud at one coarser scale of the ladder.

    Attributes
    ----------
    radius : float
        Neighbourhood radius, in cloud units (for a pixel window, the radius
        the window spans at the frame's typical depth).
    values : (M,) ndarray of float64
        The thinned cloud's curvature, one value per thinned point (per pixel
        of the decimated grid): NaN where undefined or where the
        neighbourhood is cut by the border of the data (``MIN_SPREAD_FRACTION``).
    links : tuple of ndarray of int
        The thinning from the cloud to this scale, one step per array: the
        first gives, per point of the cloud, its thinned point at the first
        coarser scale (-1 where the point is invalid); each next one, per
        thinned point of the scale before, its own at the next scale. The
        scales of one ladder share their steps (a voxel ladder thins each
        scale's points again), so all of them together hold about one int32
        per point, not a float64 per point and scale. An organized cloud's
        scale has one step (each pixel's nearest kept pixel).
    seed_threshold, boundary_threshold : float
        Hysteresis thresholds of this scale
        (:func:`curvskel.core.threshold.hysteresis_thresholds` of its own curvature).
    median, sigma : float
        Median and robust deviation (1.4826 MAD) of this scale's curvature:
        a candidate's significance is its peak's distance from the median in
        sigmas.
    step : float
        Thinning: voxel edge in cloud units, or the pixel step of an organized cloud.
    n_points : int
        Valid points of the thinned cloud.
    spread : float
        The thinned cloud's median in-plane variance (``MIN_SPREAD_FRACTION``
        of it marks a neighbourhood cut by the border of the data).
    """

    radius: float
    values: NDArray[np.float64]
    links: tuple
    seed_threshold: float
    boundary_threshold: float
    median: float
    sigma: float
    step: float
    n_points: int
    spread: float = float("nan")

    @property
    def owner(self) -> NDArray[np.integer]:
        """(N,) int: per point of the cloud, the thinned point that stands for it (its voxel's,
        or its nearest kept pixel's), as a position in ``values``; -1 where invalid. Built
        from ``links`` on each access."""
        at = self.links[0]
        for step in self.links[1:]:
            at = np.append(step, -1)[at]  # -1 (an invalid point) takes the appended -1
        return at

    @property
    def curvature(self) -> NDArray[np.float64]:
        """(N,) float64: per point of the cloud, the curvature of the thinned point that stands
        for it (``values[owner]``), NaN where invalid; built on each access, the values pulled
        back through ``links`` from the coarsest step (no full-size temporaries)."""
        v = self.values
        for step in reversed(self.links):
            v = np.append(v, np.nan)[step]  # -1 (an invalid point) takes the appended NaN
        return v

    def to_dict(self) -> dict:
        return {
            "radius": self.radius,
            "seed": self.seed_threshold,
            "boundary": self.boundary_threshold,
            "median": self.median,
            "sigma": self.sigma,
            "step": self.step,
            "n_points": self.n_points,
        }


def scale_radii(radius: float, extent: float, *, octaves: int = MAX_OCTAVES) -> list[float]:
    """The coarser radii ``radius * 2**j`` for ``j`` from 1 to ``octaves`` that fit ``MAX_RADIUS_EXTENT * extent``.

    Parameters
    ----------
    radius : float
        The first scale's radius.
    extent : float
        The cloud's smaller in-plane extent, in the same units.
    octaves : int, optional
        Coarser scales at most.

    Returns
    -------
    list of float
        Ascending; empty when not even ``2 * radius`` fits.

    Examples
    --------
    >>> scale_radii(0.01, 0.3)
    [0.02, 0.04]
    """
    out = []
    for j in range(1, int(octaves) + 1):
        r = float(radius) * 2.0**j
        if r > MAX_RADIUS_EXTENT * float(extent) * (1 + 1e-9):  # 0.12 / 6 is 0.0199999...
            break
        out.append(r)
    return out


def _voxel_groups(points, idx, cell):
    """One representative per voxel of edge ``cell`` of ``points[idx]`` (the first of its
    points in the order of ``idx``: index order at the first level, the previous level's
    voxel order at the next), as positions into ``idx`` in voxel order, and for each point
    the number of its voxel; None when the grid would be too fine to number
    (:func:`curvskel._kernels.cellgrid.sort_cells`, the grid of the octree and the radius search)."""
    cells = sort_cells(points, idx, cell)
    if cells is None:
        return None
    order, _, starts, stops, _, _ = cells
    voxel = np.empty(len(idx), dtype=np.int64)
    voxel[order] = np.repeat(np.arange(len(starts)), stops - starts)
    return order[starts], voxel


def _whole(field, valid, typical=None):
    """The field's curvature, NaN where the neighbourhood spreads less than
    ``MIN_SPREAD_FRACTION`` of the median in-plane variance (``typical``, measured here when
    not given: cut by the data's border); and that median."""
    spread = field.eigenvalues[:, 1] + field.eigenvalues[:, 2]
    if typical is None:
        ok = valid & np.isfinite(spread)
        typical = float(np.median(spread[ok])) if ok.any() else 0.0
    return np.where(spread >= MIN_SPREAD_FRACTION * typical, field.curvature, np.nan), typical


def curvature_scales(
    cloud,
    radius: float,
    spacing: float,
    *,
    extent: float,
    window: int | None = None,
    direction=None,
    octaves: int = MAX_OCTAVES,
    bins: int = HISTOGRAM_BINS,
    frozen=None,
) -> list[CurvatureScale]:
    """The cloud's curvature at the coarser scales of the ladder (:func:`scale_radii`).

    Parameters
    ----------
    cloud : PointCloud
    radius : float
        The first (automatic) radius; the ladder doubles it.
    spacing : float
        Mean point spacing; scale ``j`` thins the cloud to ``spacing * 2**j``.
    extent : float
        Smaller in-plane extent of the surface, which bounds the ladder.
    window : int, optional
        Organized clouds analysed with pixel windows: each scale uses the
        same window on the grid decimated by ``2**j``; otherwise radius
        neighbourhoods of ``radius * 2**j``.
    direction : (3,) array_like, optional
        Normal orientation for unstructured clouds (organized ones face their viewpoint).
    octaves : int, optional
        Most coarser scales.
    bins : int, optional
        Histogram bins of each scale's Otsu threshold.
    frozen : sequence of CurvatureScale, optional
        The ladder decided beforehand on a whole survey
        (:class:`~curvskel.core.plan.SurveyPlan`): exactly these radii, with
        their thresholds, median, deviation, spread and point count, on this
        part of it (``extent``, ``octaves`` and ``bins`` are then unused, and
        no scale is left out).

    Returns
    -------
    list of CurvatureScale
        Coarsest last; scales whose thinned cloud keeps fewer than
        ``MIN_SCALE_POINTS`` points are left out.

    Notes
    -----
    Thinning keeps real points (one per voxel, or every ``2**j``-th pixel of
    every ``2**j``-th row), never averages, so the noise the thresholds are
    measured against is the sensor's. At twice the radius and twice the
    spacing a neighbourhood holds as many points as at the first scale, and
    its noise curvature is a quarter (:math:`2\\sigma^2 / r^2`).
    """
    n = cloud.n_points
    valid = cloud.valid
    vidx = np.flatnonzero(valid)
    out: list[CurvatureScale] = []
    reps = np.arange(vidx.size)  # positions into vidx of the current thinned cloud
    links: tuple = ()  # the voxel ladder's steps so far (CurvatureScale.links)
    radii = (
        scale_radii(radius, extent, octaves=octaves)
        if frozen is None
        else [sc.radius for sc in frozen]
    )
    for j, r in enumerate(radii, start=1):
        step = 2**j
        typical = None if frozen is None else frozen[j - 1].spread
        if cloud.organized:
            h, w = cloud.shape
            if step >= min(h, w):
                break
            sub = cloud.decimate(step)
            if sub.n_valid < MIN_SCALE_POINTS:
                break
            hs, ws = sub.shape
            nb = (
                neighbors_window(sub.valid, sub.shape, window)
                if window is not None
                else neighbors_radius(sub.points, r, valid=sub.valid, shape=sub.shape)
            )
            field = (
                compute_curvature(sub.points, nb, viewpoint=cloud.viewpoint)
                if cloud.viewpoint is not None
                else compute_curvature(sub.points, nb, direction=direction)
            )
            field_c, typical = _whole(field, sub.valid, typical)
            # every pixel takes the curvature of the nearest kept pixel
            rows = np.minimum((np.arange(h) + step // 2) // step, hs - 1)
            cols = np.minimum((np.arange(w) + step // 2) // step, ws - 1)
            owner_of = np.where(valid, (rows[:, None] * ws + cols[None, :]).reshape(-1), -1)
            values, steps = field_c, (owner_of.astype(_index_dtype(field_c.size)),)
            sub_c = field_c[sub.valid]
            thinned, n_sub = float(step), sub.n_valid
        else:
            cell = spacing * step
            groups = _voxel_groups(cloud.points, vidx[reps], cell)
            if groups is None or (frozen is None and groups[0].size < MIN_SCALE_POINTS):
                break
            first, inverse = groups
            reps = reps[first]
            if not links:  # the first step is per point of the cloud
                step_of = np.full(n, -1, dtype=_index_dtype(first.size))
                step_of[vidx] = inverse
            else:
                step_of = inverse.astype(_index_dtype(first.size))
            links = steps = links + (step_of,)
            sub_pts = take_rows(cloud.points, vidx[reps])
            nb = neighbors_radius(sub_pts, r)
            field = compute_curvature(sub_pts, nb, direction=direction)
            sub_c, typical = _whole(field, np.ones(len(sub_pts), dtype=bool), typical)
            values = sub_c
            thinned, n_sub = cell, int(reps.size)
        if frozen is not None:  # the survey's decisions, on this part of it
            f = frozen[j - 1]
            out.append(
                CurvatureScale(
                    r,
                    values,
                    steps,
                    f.seed_threshold,
                    f.boundary_threshold,
                    f.median,
                    f.sigma,
                    thinned,
                    f.n_points,
                    f.spread,
                )
            )
            continue
        if not np.isfinite(sub_c).any():
            break
        rule = hysteresis_thresholds(sub_c, bins=bins)
        out.append(
            CurvatureScale(
                r,
                values,
                steps,
                rule.seed,
                rule.boundary,
                rule.median,
                rule.sigma,
                thinned,
                n_sub,
                typical,
            )
        )
    return out
