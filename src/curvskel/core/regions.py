"""Deformation regions: seeds by decreasing curvature, hysteresis growth, footprints, boundaries.

This is lines 14-25 of the paper's algorithm, with the decisions the paper
leaves open (see Notes of :func:`find_regions`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._kernels.graph import Smoother, edge_median, mask_components, on_boundary
from .._validation import check_positive, check_positive_int, finite_rows
from ._candidates import _candidates, _displacement_candidates
from ._claims import RING_INSIDE_FRACTION, _measure_all, _reject, _split_all  # noqa: F401 - the constant too
from ._refnoise import attach
from .footprint import (  # noqa: F401 - the constants are part of this module's interface
    CURVED_RIM_SIGMAS,
    DEPTH_SIGMAS,
    DISPLACEMENT_SEED_SIGMAS,
    FOOTPRINT_FRACTION,
    FOOTPRINT_SIGMAS,
    MAX_GROWTH,
    MERGE_OVERLAP,
    MIN_REGION_POINTS,
    SMOOTHING_PASSES,
    Rejection,
    Surface,
    measure_footprint,
)
from .lobes import LOBE_PROMINENCE  # noqa: F401
from .reference import Plane

__all__ = [
    "Region",
    "RegionNumbers",
    "RegionSearch",
    "grow_regions",
    "boundary_points",
    "find_regions",
    "FOOTPRINT_FRACTION",
    "FOOTPRINT_SIGMAS",
    "DEPTH_SIGMAS",
    "MIN_REGION_POINTS",
    "MERGE_OVERLAP",
]


@dataclass(frozen=True, eq=False)
class Region:
    """One deformation's footprint on the cloud.

    Attributes
    ----------
    indices : (M,) ndarray of int64
        Points of the footprint (sorted indices into the cloud).
    boundary_indices : (B,) ndarray of int64
        Footprint points adjacent to a point outside it (sorted); the cloud-wide
        mask of every footprint's boundary is ``Analysis.boundary``.
    critical : int
        Index of the footprint's maximum-curvature point, the critical point.
    plane : Plane
        Local reference plane, fitted to the ring of flat surface around the
        deformation; heights are measured from it.
    sign : int
        -1 for a dent (displaced against the plane normal, i.e. away from the
        sensor), +1 for a bulge.
    depth : float
        Signed displacement at the deepest point, from a local quadric fit
        of the raw heights (negative for a dent).
    noise : float
        Robust standard deviation of the raw heights on the surrounding ring.
    seed_index : int
        The seed point the region grew from (maximum curvature of its candidate).
    radius : float
        Neighbourhood radius of the curvature scale whose candidate measured
        the footprint (the first, or a coarser one of :mod:`curvskel.core.multiscale`).
    significance : float
        The peak curvature of the candidate that found it, above its scale's
        median, in robust deviations (inf where the scale's curvature has no
        spread; NaN for a candidate of the displacement from a reference).
    """

    indices: NDArray[np.int64]
    boundary_indices: NDArray[np.int64]
    critical: int
    plane: Plane
    sign: int
    depth: float
    noise: float
    seed_index: int
    radius: float = float("nan")
    significance: float = float("nan")


@dataclass(frozen=True)
class RegionNumbers:
    """Numbers :func:`find_regions` takes as known instead of measuring them on its points.

    A part of a survey (a tile) is given the whole survey's numbers
    (:meth:`curvskel.core.plan.SurveyPlan.region_numbers`), so that its candidates are weighed
    as the whole cloud's are; :func:`~curvskel.core.pipeline.analyze` passes the ``median``
    and ``sigma`` its :class:`~curvskel.core.threshold.Thresholds` were taken from.

    Attributes
    ----------
    median, sigma : float or None
        Median and robust standard deviation of the first scale's curvature (each
        candidate's significance).
    edge : float or None
        Median edge length of the adjacency graph (the footprint's enclosure raster).
    n_valid : int or None
        Valid points, against each coarser scale's ``n_points`` (its smallest candidate).
    """

    median: float | None = None
    sigma: float | None = None
    edge: float | None = None
    n_valid: int | None = None


@dataclass(frozen=True, eq=False)
class RegionSearch:
    """What :func:`find_regions` found and why candidates were rejected.

    Attributes
    ----------
    regions : list of Region
        Accepted deformations, in decreasing order of seed curvature.
    candidates : (N,) ndarray of int32
        Label of each point's curvature component (-1 = none), before the
        significance tests: the raw output of :func:`grow_regions`.
    rejected : dict of str to int
        Candidates dropped, by reason (``"too_small"``, ``"too_shallow"``, ``"merged"``,
        ``"no_rim"``; ``"rim_not_one_surface"``: the ring straddles two surfaces;
        ``"not_surrounded"``: another surface takes the place of 135 degrees of the ring;
        ``"degenerate"``: a depth not finite, or round-off of zero against a ring with
        no spread), and ``"split"``: extra regions made by splitting a footprint into lobes.
    """

    regions: list[Region]
    candidates: NDArray[np.int32]
    rejected: dict[str, int]


def grow_regions(
    curvature, adjacency, *, seed_threshold: float, boundary_threshold: float
) -> NDArray[np.int32]:
    """Grow a region from every seed over points above the boundary level.

    Parameters
    ----------
    curvature : (N,) array_like of float
        Per-point curvature (NaN = undefined, never part of a region).
    adjacency : (N, N) sparse matrix
        Symmetric adjacency (any non-zero entry is an edge).
    seed_threshold : float
        Seeds are points with curvature >= this (the paper's R).
    boundary_threshold : float
        Regions grow over points with curvature >= this (at most ``seed_threshold``).

    Returns
    -------
    (N,) ndarray of int32
        Region label per point, -1 outside; label 0 holds the highest seed,
        label 1 the highest seed not in region 0, and so on.

    Notes
    -----
    The paper pops the highest-curvature seed from a priority queue, grows
    its region over adjacent points and removes the region's seeds from the
    queue. With the growth criterion ``c >= boundary_threshold`` (hysteresis:
    the region crosses the level curves down to the boundary level, so a
    smooth dent's low-curvature inflection ring joins its bottom and rim),
    the result is exactly the set of connected components of the graph
    restricted to ``c >= boundary_threshold`` that contain a seed, labelled
    by decreasing maximum curvature; that is how it is computed here.
    """
    c = np.asarray(curvature, dtype=np.float64).reshape(-1)
    seed_threshold = float(seed_threshold)
    boundary_threshold = float(boundary_threshold)
    if boundary_threshold > seed_threshold:
        raise ValueError(
            f"`boundary_threshold` ({boundary_threshold:g}) must not exceed `seed_threshold` ({seed_threshold:g})"
        )
    n = c.size
    if adjacency.shape != (n, n):
        raise ValueError(f"`adjacency` must have shape ({n}, {n}); got {adjacency.shape}")
    grow = np.isfinite(c) & (c >= boundary_threshold)
    labels = np.full(n, -1, dtype=np.int32)
    idx = np.flatnonzero(grow)
    if idx.size == 0:
        return labels
    a = adjacency if sp.isspmatrix_csr(adjacency) else sp.csr_matrix(adjacency)
    pieces = np.empty(n, dtype=np.int32)  # mask_components takes a stored zero for no edge
    mask_components(a.indptr, a.indices, a.data, grow, pieces)
    comp = pieces[idx]
    has_seed = np.zeros(comp.max() + 1, dtype=bool)
    peak = np.full(comp.max() + 1, -np.inf)
    cs = c[idx]
    np.maximum.at(peak, comp, cs)
    has_seed[comp[cs >= seed_threshold]] = True
    kept = np.flatnonzero(has_seed)
    order = kept[np.argsort(-peak[kept], kind="stable")]
    relabel = np.full(comp.max() + 1, -1, dtype=np.int32)
    relabel[order] = np.arange(order.size, dtype=np.int32)
    labels[idx] = relabel[comp]
    return labels


def boundary_points(mask, adjacency) -> NDArray[np.bool_]:
    """Points of ``mask`` with at least one adjacent point outside it.

    Parameters
    ----------
    mask : (N,) array_like of bool
        The region.
    adjacency : (N, N) sparse matrix

    Returns
    -------
    (N,) ndarray of bool
    """
    m = np.asarray(mask, dtype=bool).reshape(-1)
    a = sp.csr_matrix(adjacency)
    if a.shape != (m.size, m.size):
        raise ValueError(f"`adjacency` must have shape ({m.size}, {m.size}); got {a.shape}")
    rows = np.flatnonzero(m)
    hit = np.empty(rows.size, dtype=bool)
    # Reads only the mask's rows, not the whole graph
    on_boundary(a.indptr, a.indices, a.data, rows, m, hit)
    out = np.zeros(m.size, dtype=bool)
    out[rows[hit]] = True
    return out


def find_regions(
    points,
    curvature,
    adjacency,
    *,
    seed_threshold: float,
    boundary_threshold: float,
    radius: float,
    valid=None,
    up=None,
    footprint_fraction: float = FOOTPRINT_FRACTION,
    min_points: int = MIN_REGION_POINTS,
    min_depth: float | None = None,
    displacement=None,
    scales=(),
    noise: float = 0.0,
    footprint=measure_footprint,
    survey: RegionNumbers | None = None,
    heights=None,
    others=None,
    displacement_noise=None,
) -> RegionSearch:
    """Deformations of the surface: curvature candidates turned into measured footprints.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    curvature : (N,) ndarray of float
    adjacency : (N, N) sparse matrix
        Euclidean-weighted adjacency (octree 26- or pixel 8-connectivity).
    seed_threshold, boundary_threshold : float
        Hysteresis thresholds of :func:`grow_regions`.
    radius : float
        Neighbourhood radius used for the curvature, in cloud units: a
        curvature candidate is widened by ``radius`` (the curvature of a point
        "sees" that far) and its reference ring is the next ``radius``.
    valid : (N,) array_like of bool, optional
    up : (3,) array_like of float, optional
        Towards the sensor / the outside of the surface; sets the sign of
        heights (dent < 0 < bulge). Default +z.
    footprint_fraction : float, optional
        The footprint is where the displacement exceeds this fraction of the
        depth (and the noise).
    min_points : int, optional
        Smallest footprint kept.
    min_depth : float, optional
        Smallest |depth| kept, in cloud units; by default ``DEPTH_SIGMAS``
        times the noise of the surrounding ring.
    displacement : (N,) array_like of float, optional
        Signed displacement of every point from a known undeformed surface
        (:meth:`curvskel.core.reference.ReferenceSurface.displacement`). When given,
        footprints and depths are measured on it instead of on a plane fitted
        to the ring around each deformation; this sees the far, faint part of
        a deformation that also moved the ring (a sphere's 1/r tail).
    scales : sequence of CurvatureScale, optional
        Coarser curvature scales (:func:`curvskel.core.multiscale.curvature_scales`):
        their candidates join the first scale's, each measured at its own radius.
    noise : float, optional
        Sensor noise (standard deviation, cloud units;
        :func:`curvskel.core.scale.estimate_noise`): a reference ring whose plane
        leaves much more residual than this is curved, and the reference is
        its quadric instead (``CURVED_RIM_SIGMAS``).
    footprint : callable, optional
        The footprint stage: ``footprint(surface, members, radius)`` returns
        the :class:`~curvskel.core.footprint.Footprint` of one candidate (its
        points ``members``, found at curvature radius ``radius``) measured on
        the :class:`~curvskel.core.footprint.Surface`, or the
        :class:`~curvskel.core.footprint.Rejection` saying why it is none.
        Default :func:`~curvskel.core.footprint.measure_footprint`; give
        another to change the footprint rule and keep the search.
    survey : RegionNumbers, optional
        Numbers known beforehand: the whole-cloud numbers of a survey these
        points are a part of, or the curvature's ``median`` and ``sigma`` its
        thresholds were taken from. A number left None (and all of them by
        default) is measured on these points.
    others : Others or (B, 3) array_like of float, optional
        The scene's other surfaces (and the camera that saw them): a candidate whose reference ring they take
        the place of over more than ``RING_GAP_DEG`` is rejected (:mod:`curvskel.core._surround`).
    displacement_noise : tuple, optional
        With ``displacement``, ``(noise, frame_noise, excess)`` as
        :meth:`~curvskel.core.change.PixelReference.displacement` returns them: a fixed
        camera's measured noise of it per point, the frame's own share, and what smoothing
        keeps of it beyond white noise (None from one reference frame). Every footprint is
        tested against it (:mod:`curvskel.core._refnoise`), and with ``excess`` the
        displacement's candidates too; else they stand out of the displacement's robust spread.

    Returns
    -------
    RegionSearch

    See Also
    --------
    grow_regions : the candidates (step 1).
    curvskel.core.footprint.measure_footprint : the footprint of one candidate (steps 2-4).
    curvskel.core.lobes.split_lobes : the split of a footprint pressed by several contacts.
    curvskel.core.skeleton.curvature_skeleton : the minimum paths of each region found.

    Notes
    -----
    1. *Candidates*: :func:`grow_regions` (the paper's priority queue, hysteresis growth).
    2. *Reference*: a plane fitted robustly to the ring of points at graph distance
       ``(radius, 2 radius + ...]`` from the candidate: the flat surface around it.
    3. *Footprint*: PCA curvature at ``radius`` is non-zero up to
       ``radius`` outside the real deformation, so the curvature candidate is
       too wide; a flat-bottomed deformation (a punch, a pothole) curves only
       at its walls, so the candidate may also surround a flat floor. Within
       the candidate widened by ``radius``, plus what it encloses (followed
       outwards while the displacement continues past it), the footprint is
       the connected set of points displaced from the reference plane, on
       the deformation's side, by at least ``max(footprint_fraction * |depth|,
       FOOTPRINT_SIGMAS * noise)``, heights averaged ``SMOOTHING_PASSES``
       times over each point's graph ring (noise: of the raw heights on the
       reference ring). This is the paper's "region of curvature variation"
       measured where the surface actually moved. With ``displacement``, patches
       of significant smoothed displacement are candidates too
       (``DISPLACEMENT_SEED_SIGMAS``), so a shallow press is found before it
       bends the surface measurably.
    4. *Significance*: Otsu's threshold always splits the histogram, so a candidate must
       also be deeper than ``min_depth`` and larger than ``min_points``, and its ring must
       surround it; a flat noisy sheet gives no region.
    5. *Critical point*: the footprint's maximum-curvature point (the paper).

    Candidates of every scale are measured in decreasing order of
    significance (their peak curvature above their scale's median, in robust
    deviations): a deformation is found at the scale where it stands out
    most. Candidates whose footprint lies mostly (``MERGE_OVERLAP``) inside an
    earlier one, or holds most of it, are merged into it (the same
    deformation seen at two scales, or its bottom and its rim); a finer
    scale whose reference ring lies outside a coarser one's footprint (at
    most ``RING_INSIDE_FRACTION`` of it inside: the edge's noise) measures it
    instead, from that nearer ring; a finer ring inside the footprint is on
    the deformation itself and measures only part of it, and so is a finer
    ring that needs a curved reference where the coarser, farther one found
    the surface flat (it is curved by the deformation's own tail). Last, a footprint whose smoothed
    displacement has several basins separated by saddles at least
    ``LOBE_PROMINENCE`` of their own depth deep (several fingers of a grasp,
    two dents side by side) is split into one region per basin.
    """
    pts = np.asarray(points, dtype=np.float64)
    c = np.asarray(curvature, dtype=np.float64)
    radius = check_positive(radius, "radius")
    min_points = check_positive_int(min_points, "min_points", minimum=1)
    ok = finite_rows(pts) if valid is None else np.asarray(valid, dtype=bool)
    candidates = grow_regions(
        c, adjacency, seed_threshold=seed_threshold, boundary_threshold=boundary_threshold
    )
    rejected = {
        r.value: 0
        for r in (Rejection.TOO_SMALL, Rejection.TOO_SHALLOW, Rejection.MERGED, Rejection.NO_RIM)
    }
    survey = RegionNumbers() if survey is None else survey
    surface, candidates, n_curv = _surface(
        pts,
        ok,
        adjacency,
        candidates,
        up=up,
        fraction=footprint_fraction,
        min_depth=min_depth,
        displacement=displacement,
        noise=noise,
        min_points=min_points,
        edge=survey.edge,
        heights=heights,
        others=others,
        displacement_noise=displacement_noise,
    )
    n_valid = int(np.count_nonzero(ok)) if survey.n_valid is None else survey.n_valid
    queue = _queue(
        c,
        candidates,
        n_curv,
        radius,
        scales,
        surface.graph,
        min_points,
        n_valid,
        survey.median,
        survey.sigma,
    )
    claimed, accepted = _measure_all(
        queue, surface, footprint, rejected, min_points=min_points, min_depth=min_depth, noise=noise
    )
    accepted = _split_all(
        accepted, surface, c, claimed, rejected, min_points=min_points, fraction=footprint_fraction
    )
    return RegionSearch(_regions(accepted, c, surface.graph, rejected), candidates, rejected)


def _surface(
    pts,
    ok,
    adjacency,
    candidates,
    *,
    up,
    fraction,
    min_depth,
    displacement,
    noise,
    min_points,
    edge=None,
    heights=None,
    others=None,
    displacement_noise=None,
):
    """The :class:`~curvskel.core.footprint.Surface` every candidate is measured on; with
    ``displacement``, its own candidates added after the curvature's (whose
    number is returned too), and its measured noise attached."""
    graph = sp.csr_matrix(adjacency)
    ring_mean = Smoother(graph, SMOOTHING_PASSES, points=pts)
    h_ref = (
        None
        if displacement is None
        else np.where(ok, np.nan_to_num(np.asarray(displacement, dtype=np.float64)), 0.0)
    )
    hs_ref = (
        None  # the displacement is smoothed once, for its seeds and every candidate's footprint
    )
    n_curv = int(candidates.max()) + 1 if candidates.size else 0
    measured = None
    if h_ref is not None:
        hs_ref = ring_mean(h_ref)
        if displacement_noise is not None:
            measured = attach(ring_mean, ok, *displacement_noise)
        candidates = _displacement_candidates(
            candidates,
            hs_ref,
            ok,
            graph,
            min_points,
            noise=None if measured is None else measured.smoothed,
        )
    elif heights is not None:
        # Patches of smoothed height that stand many deviations of the smoothed misfit off the
        # base surface are candidates too: curvature alone misses a broad or shallow deformation.
        h = np.where(ok, np.nan_to_num(np.asarray(heights, dtype=np.float64)), 0.0)
        candidates = _displacement_candidates(candidates, ring_mean(h), ok, graph, min_points)
    if edge is None:
        edge = edge_median(graph, pts) if graph.nnz else None
    surface = Surface(
        pts,
        ok,
        graph,
        ring_mean,
        up=up,
        fraction=fraction,
        min_depth=min_depth,
        displacement=h_ref,
        smoothed=hs_ref,
        sensor_noise=float(noise),
        edge=edge,
        others=others,
        displacement_noise=measured,
    )
    return surface, candidates, n_curv


def _queue(
    c, candidates, n_curv, radius, scales, graph, min_points, n_ok, median_c=None, sigma=None
):
    """Every scale's candidates, ``(significance, members, radius, member curvature, smallest)``,
    the most significant first; the displacement's candidates (NaN) after the curvature's."""
    queue = [q + (min_points,) for q in _candidates(c, candidates, n_curv, radius, median_c, sigma)]
    for level in scales:
        c_level = level.curvature  # built per point on access, so it is dropped after this scale
        labels = grow_regions(
            c_level,
            graph,
            seed_threshold=level.seed_threshold,
            boundary_threshold=level.boundary_threshold,
        )
        # A coarser scale has one curvature value per thinned point, so a candidate needs
        # min_points of those values, not min_points of the points they stand for.
        level_min = min_points * max(1.0, n_ok / max(level.n_points, 1))
        queue += [
            q + (level_min,)
            for q in _candidates(
                c_level,
                labels,
                int(labels.max()) + 1 if labels.size else 0,
                level.radius,
                level.median,
                level.sigma,
            )
        ]
        del c_level, labels
    queue.sort(key=lambda q: (np.isnan(q[0]), -q[0] if not np.isnan(q[0]) else 0.0))
    return queue


def _regions(accepted, c, graph, rejected):
    """The accepted footprints as :class:`Region` objects: boundary and critical point."""
    regions = []
    for acc in accepted:
        fp = acc.footprint
        if not np.isfinite(fp.depth):
            _reject(rejected, Rejection.DEGENERATE)
            continue
        foot = np.asarray(fp.indices, dtype=np.int64)
        mask = np.zeros(graph.shape[0], dtype=bool)
        mask[foot] = True
        boundary = np.flatnonzero(boundary_points(mask, graph))
        critical = int(foot[np.nanargmax(np.where(np.isfinite(c[foot]), c[foot], -np.inf))])
        regions.append(
            Region(
                foot,
                boundary,
                critical,
                fp.plane,
                fp.sign,
                fp.depth,
                fp.noise,
                acc.seed,
                float(acc.scale),
                float(acc.significance),
            )
        )
    return regions
