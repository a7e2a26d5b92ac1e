"""Deformation regions: seeds by decreasing curvature, hysteresis growth, footprints, boundaries.

This is lines 14-25 of the paper's algorithm, with the decisions the paper
leaves open (see Notes of :func:`find_regions`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._kernels.graph import Smoother, edge_median, largest_component, mask_components, on_boundary
from .._kernels.stats import MAD_TO_SIGMA, median
from .._validation import check_positive, check_positive_int, finite_rows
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
    Footprint,
    Rejection,
    Surface,
    measure_footprint,
)
from .lobes import LOBE_PROMINENCE, split_lobes  # noqa: F401
from .reference import Plane
from .threshold import _median_mad

#: A finer scale's ring is outside a coarser footprint with at most this fraction in it (a noisy edge).
RING_INSIDE_FRACTION = 0.1

__all__ = [
    "Region",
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


def grow_regions(curvature, adjacency, *, seed_threshold: float, boundary_threshold: float) -> NDArray[np.int32]:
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
    pieces = np.empty(n, dtype=np.int32)  # (stored zeros are no edges)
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
    on_boundary(a.indptr, a.indices, a.data, rows, m, hit)  # only the mask's rows are read
    out = np.zeros(m.size, dtype=bool)
    out[rows[hit]] = True
    return out


def find_regions(points, curvature, adjacency, *, seed_threshold: float,
                 boundary_threshold: float, radius: float, valid=None, up=None,
                 footprint_fraction: float = FOOTPRINT_FRACTION, min_points: int = MIN_REGION_POINTS,
                 min_depth: float | None = None, displacement=None, scales=(), noise: float = 0.0,
                 footprint=measure_footprint, survey=None, heights=None, others=None) -> RegionSearch:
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
    survey : mapping, optional
        Numbers known beforehand: the whole-cloud numbers of a survey these
        points are a part of (:meth:`curvskel.core.plan.SurveyPlan.region_numbers`),
        or the curvature's ``median`` and ``sigma`` its thresholds were taken
        from (:func:`~curvskel.core.threshold.hysteresis_thresholds`, which
        :func:`~curvskel.core.pipeline.analyze` passes). Keys, each optional:
        ``median`` and ``sigma`` of the first scale's curvature (the
        candidates' significance), ``edge`` (the median graph edge) and
        ``n_valid`` (the valid points, against each coarser scale's
        ``n_points``). Default: measured on these points.
    others : Others or (B, 3) array_like of float, optional
        The scene's other surfaces (and the camera that saw them): a candidate whose reference ring they take
        the place of over more than ``RING_GAP_DEG`` is rejected (:mod:`curvskel.core._surround`).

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
    candidates = grow_regions(c, adjacency, seed_threshold=seed_threshold,
                              boundary_threshold=boundary_threshold)
    rejected = {r.value: 0 for r in (Rejection.TOO_SMALL, Rejection.TOO_SHALLOW, Rejection.MERGED,
                                     Rejection.NO_RIM)}
    survey = {} if survey is None else survey
    surface, candidates, n_curv = _surface(pts, ok, adjacency, candidates, up=up, fraction=footprint_fraction,
                                           min_depth=min_depth, displacement=displacement, noise=noise,
                                           min_points=min_points, edge=survey.get("edge"), heights=heights,
                                           others=others)
    queue = _queue(c, candidates, n_curv, radius, scales, surface.graph, min_points,
                   survey.get("n_valid", int(np.count_nonzero(ok))), survey.get("median"), survey.get("sigma"))
    claimed, accepted = _measure_all(queue, surface, footprint, rejected, min_points=min_points,
                                     min_depth=min_depth, noise=noise)
    accepted = _split_all(accepted, surface, c, claimed, rejected, min_points=min_points,
                          fraction=footprint_fraction)
    return RegionSearch(_regions(accepted, c, surface.graph, rejected), candidates, rejected)


@dataclass(eq=False)
class _Accepted:
    """A deformation accepted so far: its footprint, the seed it grew from, the scale that
    measured it (a candidate's radius) and the significance of the candidate that found it."""

    footprint: Footprint
    seed: int
    scale: float
    significance: float


def _reject(rejected: dict, reason: Rejection) -> None:
    rejected[reason.value] = rejected.get(reason.value, 0) + 1


def _surface(pts, ok, adjacency, candidates, *, up, fraction, min_depth, displacement, noise, min_points,
             edge=None, heights=None, others=None):
    """The :class:`~curvskel.core.footprint.Surface` every candidate is measured on; with
    ``displacement``, its own candidates added after the curvature's (whose
    number is returned too)."""
    graph = sp.csr_matrix(adjacency)
    ring_mean = Smoother(graph, SMOOTHING_PASSES, points=pts)
    h_ref = None if displacement is None else np.where(ok, np.nan_to_num(np.asarray(displacement, dtype=np.float64)), 0.0)
    hs_ref = None  # the smoothed displacement, once for the seeds and every candidate's footprint
    n_curv = int(candidates.max()) + 1 if candidates.size else 0
    if h_ref is not None:
        hs_ref = ring_mean(h_ref)
        candidates = _displacement_candidates(candidates, hs_ref, ok, graph, min_points)
    elif heights is not None:
        # pooled evidence: patches of smoothed height off the base surface by many deviations of
        # its own smoothed misfit, which curvature alone misses when broad or shallow
        h = np.where(ok, np.nan_to_num(np.asarray(heights, dtype=np.float64)), 0.0)
        candidates = _displacement_candidates(candidates, ring_mean(h), ok, graph, min_points)
    if edge is None:
        edge = edge_median(graph, pts) if graph.nnz else None
    surface = Surface(pts, ok, graph, ring_mean, up=up, fraction=fraction, min_depth=min_depth,
                      displacement=h_ref, smoothed=hs_ref, sensor_noise=float(noise), edge=edge, others=others)
    return surface, candidates, n_curv


def _queue(c, candidates, n_curv, radius, scales, graph, min_points, n_ok, median_c=None, sigma=None):
    """Every scale's candidates, ``(significance, members, radius, member curvature, smallest)``,
    the most significant first; the displacement's candidates (NaN) after the curvature's."""
    queue = [q + (min_points,) for q in _candidates(c, candidates, n_curv, radius, median_c, sigma)]
    for level in scales:
        c_level = level.curvature  # per point, built for this scale's candidates only
        labels = grow_regions(c_level, graph, seed_threshold=level.seed_threshold,
                              boundary_threshold=level.boundary_threshold)
        # a coarser scale's curvature is one value per thinned point: a candidate needs
        # min_points of them, not min_points of the points they stand for
        level_min = min_points * max(1.0, n_ok / max(level.n_points, 1))
        queue += [q + (level_min,) for q in _candidates(
            c_level, labels, int(labels.max()) + 1 if labels.size else 0,
            level.radius, level.median, level.sigma)]
        del c_level, labels
    queue.sort(key=lambda q: (np.isnan(q[0]), -q[0] if not np.isnan(q[0]) else 0.0))
    return queue


def _measure_all(queue, surface, footprint, rejected, *, min_points, min_depth, noise):
    """Each candidate in turn measured by the ``footprint`` stage and accepted, merged or
    rejected; returns the owner of every point (-1: none) and the accepted deformations."""
    claimed = np.full(len(surface.points), -1, dtype=np.int32)  # owners: numbers of accepted deformations
    accepted: list[_Accepted] = []
    for significance, members, r, at, smallest in queue:
        if members.size < smallest:
            _reject(rejected, Rejection.TOO_SMALL)
            continue
        owner = _owner(claimed, members)
        if owner >= 0 and accepted[owner].scale < r and np.count_nonzero(claimed[members] == owner) >= \
                MERGE_OVERLAP * min(members.size, np.asarray(accepted[owner].footprint.indices).size):
            # a deformation already measured at a finer scale, seen again at a coarser
            # scale: its measurement would be merged into it unused (a finer scale, whose nearer
            # ring may measure it better, is measured)
            _reject(rejected, Rejection.MERGED)
            continue
        seed = int(members[np.argmax(np.where(np.isfinite(at), at, -np.inf))])
        measured = footprint(surface, members, r)
        if isinstance(measured, Rejection):
            _reject(rejected, measured)
            continue
        reason = _claim(claimed, accepted, measured, seed, r, significance, surface.graph,
                        min_points=min_points, min_depth=min_depth, noise=noise)
        if reason is not None:
            _reject(rejected, reason)
    return claimed, accepted


def _claim(claimed, accepted, fp: Footprint, seed, r, significance, graph, *, min_points, min_depth, noise):
    """Accept ``fp`` (its points no other deformation's), or merge it into the accepted
    deformation it mostly overlaps; returns why it is no new deformation, or None."""
    foot = fp.indices
    if foot.size < min_points:
        return Rejection.TOO_SMALL
    overlap = claimed[foot]
    taken = overlap >= 0
    owner = _owner(claimed, foot)
    # the same deformation when either footprint lies mostly inside the other
    # (the bottom and the rim of one dent, or one dent seen at two scales)
    if owner >= 0 and np.count_nonzero(overlap == owner) >= MERGE_OVERLAP * min(
            foot.size, np.asarray(accepted[owner].footprint.indices).size):
        acc = accepted[owner]
        mine = foot[(overlap < 0) | (overlap == owner)]  # never another deformation's points
        if r == acc.scale:
            # one scale's partial views of one deformation (its bottom and its rim) add up
            acc.footprint = replace(acc.footprint, indices=np.union1d(acc.footprint.indices, mine))
            claimed[acc.footprint.indices] = owner
        elif (np.isfinite(significance) and r < acc.scale
              and np.count_nonzero(claimed[fp.rim] == owner) <= RING_INSIDE_FRACTION * fp.rim.size
              and (fp.plane.quadric is None or acc.footprint.plane.quadric is not None
                   or acc.footprint.plane.residual > CURVED_RIM_SIGMAS * noise)):
            # a finer scale measures the same deformation from a ring nearer to it (less
            # bent by the shape of the surface around) that lies outside the coarser
            # footprint, so outside the deformation, and is not curved where the farther
            # ring is flat: its footprint and depth stay (a height patch, of no curvature
            # scale, only confirms what a scale measured)
            claimed[acc.footprint.indices] = -1
            acc.footprint = replace(fp, indices=mine)
            acc.scale = r
            claimed[mine] = owner
        return Rejection.MERGED
    foot = foot[~taken]
    depth = fp.depth
    if taken.any():
        mask = np.zeros(len(claimed), dtype=bool)
        mask[foot] = True
        foot = largest_component(mask, graph)
        if foot.size < min_points:
            return Rejection.TOO_SMALL
        # what is left beside another deformation is one only if it is deep itself:
        # its bottom may be the other's
        own = float(np.nanmax(fp.displacement[foot]))
        if not own >= (min_depth if min_depth is not None else DEPTH_SIGMAS * fp.noise):
            return Rejection.TOO_SHALLOW
        if own < abs(depth):
            depth = fp.sign * own
    claimed[foot] = len(accepted)
    accepted.append(_Accepted(replace(fp, indices=foot, depth=depth), seed, r, significance))
    return None


def _split_all(accepted, surface, c, claimed, rejected, *, min_points, fraction):
    """Several contacts close together (a grasp) displace one connected patch: each accepted
    footprint split into its prominent lobes, one deformation per pressing finger."""
    lobes = []
    for acc in accepted:
        parts = split_lobes(acc.footprint, surface.points, surface.graph, min_points=min_points,
                            fraction=fraction, claimed=claimed)
        if len(parts) == 1:
            lobes.append(acc)
            continue
        rejected[Rejection.SPLIT.value] = rejected.get(Rejection.SPLIT.value, 0) + len(parts) - 1
        for part in parts:
            idx = part.indices
            seed = int(idx[np.nanargmax(np.where(np.isfinite(c[idx]), c[idx], -np.inf))])
            lobes.append(_Accepted(part, seed, acc.scale, acc.significance))
    return lobes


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
        regions.append(Region(foot, boundary, critical, fp.plane, fp.sign, fp.depth,
                              fp.noise, acc.seed, float(acc.scale), float(acc.significance)))
    return regions


def _owner(claimed, points):
    """The accepted deformation holding most of ``points``, or -1."""
    taken = claimed[points]
    taken = taken[taken >= 0]
    return int(np.bincount(taken).argmax()) if taken.size else -1


def _candidates(curvature, labels, n_curvature, radius, median_c=None, sigma=None):
    """``(significance, members, radius, the members' curvature)`` of each candidate of one scale
    (their values, not the scale's per-point array: the queue of every scale's candidates
    holds no full-size array).

    Labels from ``n_curvature`` on are the displacement's candidates (NaN
    significance). The median and robust deviation of the scale's curvature
    are computed here when not given.
    """
    if median_c is None:
        finite = curvature[np.isfinite(curvature)]
        median_c, mad = _median_mad(finite) if finite.size else (0.0, 0.0)
        sigma = MAD_TO_SIGMA * mad
    out = []
    if labels.size == 0 or labels.max() < 0:
        return out
    inside = np.flatnonzero(labels >= 0)
    order = inside[np.argsort(labels[inside], kind="stable")]
    bounds_ = np.searchsorted(labels[order], np.arange(int(labels.max()) + 2))
    for label in range(int(labels.max()) + 1):
        members = order[bounds_[label]:bounds_[label + 1]]
        at = curvature[members]
        if label >= n_curvature:
            out.append((float("nan"), members, radius, at))
            continue
        peak = np.nanmax(at) if members.size else -np.inf
        z = (peak - median_c) / sigma if sigma > 0 else float("inf")
        out.append((float(z), members, radius, at))
    return out


def _displacement_candidates(candidates, hs, ok, graph, min_points):
    """Add, after the curvature candidates, the connected patches where the smoothed
    displacement from a reference stands ``DISPLACEMENT_SEED_SIGMAS`` robust deviations
    out of its own noise and that no curvature candidate touches.

    A shallow press moves the surface long before it bends it measurably: with
    a reference scan, the displacement sees it first.
    """
    v = hs[ok]
    med = median(v)
    sigma = MAD_TO_SIGMA * median(np.abs(v - med))
    if sigma <= 0:
        return candidates
    out = candidates.copy()
    next_label = int(candidates.max()) + 1 if candidates.size else 0
    pieces = np.empty(len(hs), dtype=np.int32)
    for sign in (-1, 1):
        mask = ok & (sign * (hs - med) >= DISPLACEMENT_SEED_SIGMAS * sigma)
        idx = np.flatnonzero(mask)
        if idx.size < min_points:
            continue
        mask_components(graph.indptr, graph.indices, graph.data, mask, pieces)
        comp = pieces[idx]
        for k in np.flatnonzero(np.bincount(comp) >= min_points):
            members = idx[comp == k]
            if (out[members] >= 0).any():
                continue  # already a curvature candidate
            out[members] = next_label
            next_label += 1
    return out

