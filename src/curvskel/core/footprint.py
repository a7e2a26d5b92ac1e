"""The footprint stage: where one candidate's surface moved, measured from the flat ring around it.

:func:`measure_footprint` takes a candidate of :func:`~curvskel.core.regions.grow_regions`
(seeded by curvature, or by a displacement from a reference) and returns a
:class:`Footprint` -- its reference plane (or curved reference), depth and
footprint points -- or the :class:`Rejection` saying why it is none.
:func:`~curvskel.core.regions.find_regions` calls it once per candidate and
takes another stage with the same signature as ``footprint=``: the seam
where the footprint rule can be swapped without touching the search (its
records, :class:`Surface`, :class:`Footprint` and :class:`Rejection`, are
defined in :mod:`curvskel.core._footprint_types`).

The constants below are the stage's rules; :mod:`curvskel.core.regions`
re-exports the ones a user tunes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._kernels.graph import any_edge_into, largest_component
from .._kernels.raster import _mark_holes, closed_holes, raster_cells
from .._kernels.stats import MAD_TO_SIGMA, bounds, column_mean, median
from ._footprint_types import Footprint, Rejection, Surface
from ._local import LocalValues
from ._refnoise import own_noise, ring_noise, smoothed_floor
from ._surround import RING_GAP_DEG, blocked_gap_deg, ring_jackknife
from .defaults import FOOTPRINT_FRACTION, MIN_REGION_POINTS
from .reference import _quadric_design, fit_plane, fit_quadric

__all__ = [
    "Footprint",
    "Rejection",
    "Surface",
    "measure_footprint",
    "FOOTPRINT_FRACTION",
    "FOOTPRINT_SIGMAS",
    "DEPTH_SIGMAS",
    "MIN_REGION_POINTS",
    "MERGE_OVERLAP",
    "MAX_GROWTH",
    "DISPLACEMENT_SEED_SIGMAS",
    "SMOOTHING_PASSES",
]

#: A footprint is where the surface moved by FOOTPRINT_FRACTION of the depth (:mod:`.defaults`)
#: and by this many deviations of the sensor noise (the simulator's truth uses the same rule).
FOOTPRINT_SIGMAS = 2.0
#: A deformation must be deeper (or higher) than this many deviations of the ring's noise (and of
#: the ring's reference at the deepest point: :func:`~curvskel.core._surround.ring_jackknife`).
DEPTH_SIGMAS = 3.0
#: A footprint this much inside an accepted one is the same deformation (a dent's bottom, rim).
MERGE_OVERLAP = 0.5
#: A footprint running past the widened candidate is followed out this many times, a scale each.
MAX_GROWTH = 6
#: With a reference scan, patches of smoothed displacement this many robust deviations beyond
#: its noise are candidates too, and a deformation must be this deep in that noise.
DISPLACEMENT_SEED_SIGMAS = 6.0
#: Heights are averaged over the graph ring this many times before the footprint test (Smoother).
SMOOTHING_PASSES = 4
#: The depth is fitted over the footprint's bottom: this fraction of its narrower semi-axis.
BOTTOM_PATCH = 0.35
#: Raster cell of the enclosure test, in median graph edges.
ENCLOSURE_CELL_EDGES = 1.5
#: The ring must be one surface: its heights' 5-95th percentile spread about the fit at most this
#: fraction of the depth (a ring across a table and a box top on it spreads by the whole step).
RIM_SPREAD_DEPTH = 0.5
#: The reference ring is curved (a panel, a pipe) when its plane leaves more
#: residual than this many deviations of the sensor noise ...
CURVED_RIM_SIGMAS = 1.5
#: ... and a quadric leaves at most this fraction of the plane's (half its variance),
#: unless it is a bowl around the candidate: principal curvatures of one sign, the
#: smaller at least this fraction of the larger (a cylinder's is 0).
QUADRIC_RESIDUAL_RATIO = 0.7
BOWL_RATIO = 0.25
#: A wavy ring that no quadric follows may be fitted by a polynomial of degree 3 up
#: to this (a quartic: 15 coefficients), if it is explained down to the sensor noise.
MAX_REFERENCE_DEGREE = 4
#: A curved reference must interpolate, not extrapolate: over the candidate it may depart
#: from the ring's plane at most this many times as far as it does over the ring itself
#: (plus three noise deviations). Inside a ring that surrounds it a quadric's departure
#: stays within about its range on the ring (a bowl's bottom reaches some 1-2 times it); a
#: ring on one side of a candidate (the rest occluded, or off the data) leaves the
#: polynomial unconstrained there, where it runs off by metres.
CURVED_REFERENCE_REACH = 2.0
#: A depth within this fraction of the coordinates' magnitude is float64
#: round-off of zero (some 4 500 units in the last place), never a deformation.
ROUNDOFF_HEIGHT = 1e-12
_MIN_RIM_POINTS = 12
#: Ring points needed for a cubic or quartic reference: some 6 per coefficient.
_POLYNOMIAL_RIM_POINTS = 8 * _MIN_RIM_POINTS


def measure_footprint(surface: Surface, members, radius: float) -> Footprint | Rejection:
    """Reference plane, depth and footprint of one candidate, or why it is none: the footprint stage.

    The footprint may run past the widened candidate (a sphere's displacement
    decays slowly, as 1/r): while displaced points continue beyond it, the
    search area is widened by another ``radius`` around the footprint and the
    reference ring moves out with it, up to ``MAX_GROWTH`` times.

    Everything is computed on the points the search reaches (plus the
    smoothing's reach around them), never on the whole cloud; the full-size
    arrays returned are NaN elsewhere. With ``surface.displacement`` (from a
    reference, the same for every candidate) ``surface.smoothed`` holds its
    ring mean over the whole cloud, computed once for all the candidates: it
    equals, bit for bit, the local smoothing on every point the search reads
    (each lies ``passes`` graph steps inside the smoothed part).
    Without a displacement the reference is the ring's plane, or its quadric
    where the ring is curved (:func:`_local_reference`); a ring whose heights
    spread by more than ``RIM_SPREAD_DEPTH`` of the depth straddles two
    surfaces and is rejected.

    Parameters
    ----------
    surface : Surface
        The cloud, its graph and the rules, shared by every candidate.
    members : (K,) ndarray of int64
        The candidate's points (a region of :func:`curvskel.core.regions.grow_regions`).
    radius : float
        Neighbourhood radius of the candidate's curvature, in cloud units: the
        candidate is widened by ``radius`` and its reference ring lies beyond.

    Returns
    -------
    Footprint or Rejection
        The measured footprint, or why there is none (``NO_RIM``,
        ``DEGENERATE``, ``RIM_NOT_ONE_SURFACE``, ``TOO_SHALLOW``, ``NOT_SURROUNDED``).

    See Also
    --------
    curvskel.core.regions.find_regions : calls this (or the ``footprint=`` given) per candidate.
    curvskel.core.lobes.split_lobes : splits a footprint pressed by several contacts.
    curvskel.core.reference.fit_plane : the reference ring's plane.
    """
    pts, graph, ring_mean = surface.points, surface.graph, surface.smoother
    footprint_fraction, heights, edge = surface.fraction, surface.displacement, surface.edge
    cell = ENCLOSURE_CELL_EDGES * edge if edge else radius
    ring_width = radius + 3.0 * edge if edge else 2 * radius
    n = len(pts)
    grow_from = members
    area = np.zeros(n, dtype=bool)
    inner_mask = np.zeros(n, dtype=bool)
    inner_mask[members] = True
    reach = radius + ring_width
    band = getattr(surface.others, "band", None)
    for step in range(MAX_GROWTH + 1):
        area, enclosed, rim = _search_area(surface, grow_from, area, radius, reach, cell)
        if rim.size < _MIN_RIM_POINTS:
            return Rejection.NO_RIM
        plane = _ring_reference(surface, rim, members)
        if plane is None:
            return Rejection.NO_RIM
        inner_mask |= enclosed
        inner = np.flatnonzero(inner_mask)
        local, h, hs, passes = _smoothed_heights(surface, plane, inner_mask, area, rim)
        noise = plane.residual if heights is None else ring_noise(surface, h, rim)
        rim_hs = hs[rim]
        noise_s = MAD_TO_SIGMA * median(np.abs(rim_hs - median(rim_hs)))
        # no depth read beside an occluding edge, where the camera misreads it (_edge_band),
        # and no footprint there
        readable = inner if band is None else inner[~band[inner]]
        if readable.size == 0:
            return Rejection.NOT_SURROUNDED
        deepest, sign, depth = _deepest(surface, plane, readable, h, hs)
        reason = _insignificant(surface, plane, depth, h, rim, noise, noise_s, radius)
        if reason is not None:
            return reason
        hs_edge, noise_edge = _edge_heights(surface, passes, local, rim, depth, noise, noise_s, hs)
        # the smoothed heights carry less noise than the raw ones: never test below 3 of their sigmas
        floor = max(FOOTPRINT_SIGMAS * own_noise(surface, rim, noise), 3.0 * noise_edge)
        tau = max(footprint_fraction * abs(depth), floor)
        moved = np.zeros(n, dtype=bool)  # hs is read on `local` only (defined there)
        moved[local[sign * hs_edge[local] >= tau]] = True
        if band is not None:
            moved &= ~band
        foot = ring_mean.component(area & moved, deepest)
        if foot.size == 0:  # the deepest point is not displaced enough itself
            foot = largest_component(area & moved, graph)
        rim_moved = np.zeros(n, dtype=bool)
        rim_moved[rim[moved[rim]]] = True
        if (
            step == MAX_GROWTH
            or foot.size == 0
            or not any_edge_into(graph.indptr, graph.indices, foot, rim_moved)
        ):
            break
        grow_from = foot
    if blocked_gap_deg(plane, pts[rim], pts[deepest], surface.others, RING_GAP_DEG) > RING_GAP_DEG:
        return Rejection.NOT_SURROUNDED  # the depth would be the ring's plane extrapolated
    if (
        heights is None
        and surface.min_depth is None
        and abs(depth)
        < DEPTH_SIGMAS
        * np.hypot(
            noise,
            ring_jackknife(
                plane,
                pts[rim],
                pts[deepest],
                lambda keep: (
                    _ring_reference(surface, rim[keep], members)
                    if np.count_nonzero(keep) >= _MIN_RIM_POINTS
                    else None
                ),
            ),
        )
    ):
        # Not against the ring's own uncertainty there (extrapolated past its edge)
        return Rejection.TOO_SHALLOW
    if heights is None and foot.size >= 2 * _MIN_RIM_POINTS:
        depth = _bottom_depth(pts[foot], h[foot], plane, sign, depth)
    if (
        surface.smoothed is None
    ):  # heights NaN off `local`: kept there only, not as full-size arrays
        return Footprint(
            foot,
            plane,
            sign,
            depth,
            noise,
            hs.signed(sign),
            h,
            4.0 * noise_s,
            rim,
            hs_edge.signed(sign),
            floor,
        )
    return Footprint(
        foot, plane, sign, depth, noise, sign * hs, h, 4.0 * noise_s, rim, sign * hs_edge, floor
    )


# -- the steps of measure_footprint, in its order ------------------------------------------


def _search_area(surface: Surface, grow_from, area, radius, reach, cell):
    """The candidate (or the footprint so far) widened by ``radius`` along the surface, plus
    what it encloses; the points it newly encloses; the reference ring around it."""
    pts, ok = surface.points, surface.valid
    dist = surface.smoother.distances(grow_from, reach)
    # the per-step sets are index arrays into the points the search reached
    # (sorted, as boolean masks would give them): no pass over the whole cloud each
    reached = np.flatnonzero(dist < np.inf)
    d_reached = dist[reached]
    widened = area.copy()
    widened[reached[d_reached <= radius]] = True
    # a flat-bottomed deformation (a punch, a pothole) curves only at its walls:
    # what the widened candidate encloses belongs to it too
    enclosed = _enclosed(pts, ok, widened, cell, radius)
    area = widened | enclosed
    rim = reached[(d_reached <= reach) & ~area[reached] & ok[reached]]
    return area, enclosed, rim


def _ring_reference(surface: Surface, rim, members):
    """The ring's plane (its quadric or polynomial where curved, without a displacement);
    None when no plane fits it."""
    pts = surface.points
    try:
        plane = fit_plane(pts[rim], up=surface.up)
    except ValueError:
        return None
    if surface.displacement is None:
        plane = _local_reference(pts[rim], plane, surface.sensor_noise, pts[members])
    return plane


def _smoothed_heights(surface: Surface, plane, inner_mask, area, rim):
    """Raw and smoothed heights over ``plane`` (or the given displacement) where the search
    reads them, the points they are defined on, and the smoothing's passes (None when the
    displacement was smoothed once for every candidate)."""
    pts, ok, ring_mean, heights = (
        surface.points,
        surface.valid,
        surface.smoother,
        surface.displacement,
    )
    n = len(pts)
    # the smoothed heights are needed on the area, the candidate and the rim; there
    # they read raw heights up to `passes` graph steps out (a bound in steps, not in
    # length: one long edge across a depth jump would make a length bound span the frame)
    near = inner_mask | area
    near[rim] = True
    passes = None
    if surface.smoothed is None:
        local = np.flatnonzero(ring_mean.expand(near) & ok)
        h_local = plane.height(pts[local]) if heights is None else heights[local]
        passes = ring_mean.local_passes(h_local, local)
        h = LocalValues(h_local, local, n)
        hs = LocalValues(passes[-1] if passes else h_local, local, n)
    else:
        local = np.flatnonzero(near & ok)  # the points read below
        h, hs = heights, surface.smoothed  # type: ignore[assignment]  # full-size arrays read as LocalValues do
    return local, h, hs, passes


def _deepest(surface: Surface, plane, inner, h, hs):
    """The deepest point of the candidate (largest smoothed height), the side it lies on
    (-1 dent, +1 bulge) and the depth there (a quadric over its two-ring)."""
    pts, graph = surface.points, surface.graph
    # points sharing an octree leaf have the same graph ring, hence the same
    # smoothed height: break such ties by the raw height, not by point order
    top = np.abs(hs[inner])
    # a point with no graph neighbour (a pixel whose edges are all depth jumps) is not
    # smoothed at all: its spike is no deformation's bottom
    top = np.where(np.isfinite(top) & (graph.indptr[inner + 1] > graph.indptr[inner]), top, -np.inf)
    tied = inner[top >= top.max() * (1 - 1e-9)]
    deepest = int(tied[np.argmax(np.abs(np.nan_to_num(h[tied])))])
    sign = 1 if hs[deepest] > 0 else -1
    nb = _two_ring(graph, deepest)
    depth = _quadric_value(plane.project(pts[nb]) - plane.project(pts[[deepest]]), h[nb])
    if sign * depth <= 0:
        depth = float(hs[deepest])
    return deepest, sign, depth


def _insignificant(surface: Surface, plane, depth, h, rim, noise, noise_s, radius):
    """Why ``depth`` measures no deformation (a :class:`Rejection`), or None."""
    heights, min_depth = surface.displacement, surface.min_depth
    if min_depth is not None:
        limit = float(min_depth)
    elif heights is None:
        limit = DEPTH_SIGMAS * noise
    else:
        # against a reference the depth is a difference of two smoothed surfaces:
        # its noise is that of the smoothed displacement (not below a fixed camera's measure of it)
        limit = DISPLACEMENT_SEED_SIGMAS * max(noise_s, smoothed_floor(surface, noise))
    if not np.isfinite(depth):
        return Rejection.DEGENERATE
    # a ring with no spread (exact synthetic data, collinear scan lines) makes any
    # depth "significant": below round-off of the coordinates it is zero
    if abs(depth) <= ROUNDOFF_HEIGHT * max(float(np.abs(plane.origin).max()), radius):
        return Rejection.DEGENERATE
    if heights is None:
        lo_q, hi_q = np.percentile(h[rim], [5.0, 95.0])
        if hi_q - lo_q > RIM_SPREAD_DEPTH * abs(depth):
            # no one surface around to measure a deformation from (its depth means nothing)
            return Rejection.RIM_NOT_ONE_SURFACE
    if abs(depth) < limit:
        return Rejection.TOO_SHALLOW
    return None


def _edge_heights(surface: Surface, passes, local, rim, depth, noise, noise_s, hs):
    """The smoothed heights the footprint edge is tested on, and their noise on the ring."""
    hs_edge, noise_edge = hs, noise_s
    if passes is not None and surface.displacement is None:
        # the footprint edge is blurred by every pass: it is tested after the fewest
        # passes whose smoothed noise is a third of the threshold or less (steep walls
        # stay sharp); the lobes and the deepest point keep all the passes
        need = max(surface.fraction * abs(depth), FOOTPRINT_SIGMAS * noise)
        for p in passes[:-1]:
            rim_p = p[np.searchsorted(local, rim)]
            noise_p = MAD_TO_SIGMA * median(np.abs(rim_p - median(rim_p)))
            if 3.0 * noise_p <= need:
                hs_edge = LocalValues(p, local, len(surface.points))
                noise_edge = noise_p
                break
    return hs_edge, noise_edge


def _bottom_depth(foot_pts, h, plane, sign, depth):
    """The depth from a quadric fitted over the footprint's bottom, else ``depth``.

    The bottom is the disc of radius ``BOTTOM_PATCH`` times the footprint's
    narrower semi-axis (twice the root of its smaller in-plane variance)
    around the height-weighted centre of its deepest 5 % of points. Near its
    bottom a smooth deformation is a quadric (a Gaussian's quartic term over
    a third of its half-width at 10 % of its depth is about 1 % of the
    depth), so the fit averages the noise of the bottom's many points where
    the two-ring of one noisy deepest point holds a few tens.
    """
    uv = plane.project(foot_pts)
    var = np.linalg.eigvalsh(np.cov(uv.T))[0]
    reach = BOTTOM_PATCH * 2.0 * np.sqrt(max(var, 0.0))
    depth_side = sign * h
    top = np.argsort(-depth_side)[: max(_MIN_RIM_POINTS, len(h) // 20)]
    weights = np.maximum(depth_side[top], 0.0)
    if not weights.sum() > 0:
        return depth
    centre = weights @ uv[top] / weights.sum()
    patch = np.linalg.norm(uv - centre, axis=1) <= reach
    if np.count_nonzero(patch) < 2 * _MIN_RIM_POINTS:
        return depth
    fitted = _quadric_value(uv[patch] - centre, h[patch])
    return fitted if sign * fitted > 0 else depth


def _enclosed(pts, ok, mask, cell, scale):
    """Valid points outside ``mask`` that ``mask`` surrounds, seen along its mean plane.

    The mask's points are rasterised in their PCA plane at ``cell`` (gaps of
    one cell closed); cells enclosed by the raster but not in it are holes,
    and the valid points that fall in a hole, within ``2 * scale`` of the
    plane's span of heights, are returned.
    """
    out = np.zeros(len(pts), dtype=bool)
    idx = np.flatnonzero(mask & ok)
    if idx.size < 3:
        return out
    sub = pts[idx]
    origin = column_mean(sub)
    _, _, vt = np.linalg.svd(sub - origin, full_matrices=False)
    uv = (sub - origin) @ vt[:2].T
    lo, ij, shape = raster_cells(uv, cell)
    if shape[0] * shape[1] > 50_000_000:  # a degenerate cell size; no enclosure test
        return out
    raster = np.zeros(shape, dtype=bool)
    raster[ij[:, 0], ij[:, 1]] = True
    holes = closed_holes(raster)[1]  # ndimage's closing (3 x 3) and fill_holes, cell for cell
    if not holes.any():
        return out
    h_sub = (sub - origin) @ vt[2]
    # A hole point projects inside the raster and lies within 2 * scale of the
    # heights' span: it is inside the mask's bounding box widened by that span,
    # 2 * scale and the raster's slack, which rules out most of the cloud cheaply.
    pad = float(np.ptp(h_sub)) + 2 * scale + 4 * cell
    box_lo, box_hi = bounds(sub)
    _mark_holes(
        pts,
        ok & ~mask,
        box_lo - pad,
        box_hi + pad,
        origin,
        np.ascontiguousarray(vt),
        lo,
        float(cell),
        float(h_sub.min() - 2 * scale),
        float(h_sub.max() + 2 * scale),
        holes,
        out,
    )
    return out


def _local_reference(rim_pts, plane, sensor_noise, candidate_pts):
    """The ring's plane, or its quadric (:func:`curvskel.core.reference.fit_quadric`) where the
    ring is curved: the plane leaves more than ``CURVED_RIM_SIGMAS`` sensor-noise deviations
    of residual and the quadric removes at least half its residual variance. A quadric
    that is a bowl around the candidate, on its side (the deformation's own tail curving
    the ring: a pressed sheet's 1/r tail, a dent's skirt), is no base. Where no quadric
    serves, a wavy ring of at least ``_POLYNOMIAL_RIM_POINTS`` points takes the lowest
    polynomial degree, up to ``MAX_REFERENCE_DEGREE``, that leaves no more residual than
    ``CURVED_RIM_SIGMAS`` of the sensor noise: the surface is then explained down to its
    noise. Otherwise the plane stays."""
    if plane.residual <= CURVED_RIM_SIGMAS * sensor_noise or len(rim_pts) < 4 * _MIN_RIM_POINTS:
        return plane
    try:
        quad = fit_quadric(rim_pts, plane)
    except ValueError:
        return plane
    if (
        quad.residual <= QUADRIC_RESIDUAL_RATIO * plane.residual
        and not _bowl_around(quad, candidate_pts)
        and not _extrapolates(quad, rim_pts, candidate_pts, sensor_noise)
    ):
        return quad
    if len(rim_pts) >= _POLYNOMIAL_RIM_POINTS:
        # a wavy base (an egg-crate panel, a pressed sheet's ripples) that no quadric follows:
        # the lowest degree that fits the ring to within the sensor's noise, if any
        for degree in range(3, MAX_REFERENCE_DEGREE + 1):
            try:
                poly = fit_quadric(rim_pts, plane, degree=degree)
            except ValueError:
                break
            if poly.residual <= CURVED_RIM_SIGMAS * sensor_noise:
                # the lowest such degree, if it interpolates: a higher one would run off further
                return plane if _extrapolates(poly, rim_pts, candidate_pts, sensor_noise) else poly
    return plane


def _extrapolates(curved, rim_pts, candidate_pts, sensor_noise):
    """Whether the curved reference departs from its plane over the candidate by more than
    ``CURVED_REFERENCE_REACH`` times its departure over the ring (plus three noise deviations):
    a polynomial run off outside the points it was fitted to."""
    flat = replace(curved, quadric=None)
    ring = np.abs(flat.height(rim_pts) - curved.height(rim_pts))
    inside = np.abs(flat.height(candidate_pts) - curved.height(candidate_pts))
    return bool(inside.max() > CURVED_REFERENCE_REACH * ring.max() + 3.0 * sensor_noise)


def _bowl_around(quad, candidate_pts):
    """Whether ``quad``'s quadric is a bowl (both principal curvatures of one sign, the
    smaller at least ``BOWL_RATIO`` of the larger) on the candidate's side of the plane,
    whose bottom lies within the candidate's extent."""
    c = quad.quadric
    hess = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
    k = np.linalg.eigvalsh(hess)
    side = np.sign(
        median(quad.height(candidate_pts) + _quadric_design(quad.project(candidate_pts)) @ c)
    )
    # a dent's tail lowers the ring towards it: a minimum (positive curvatures), a bulge's a maximum
    if side == 0 or not np.all(-side * k > 0) or np.abs(k).min() < BOWL_RATIO * np.abs(k).max():
        return False
    bottom = np.linalg.solve(hess, -c[1:3])
    uv = quad.project(candidate_pts)
    centre = uv.mean(axis=0)
    extent = np.sqrt(((uv - centre) ** 2).sum(axis=1).max())
    return bool(np.hypot(*(bottom - centre)) <= extent)


def _two_ring(graph, i):
    """Point ``i``, its graph neighbours and theirs: a small patch for the depth fit."""
    ring = graph.indices[graph.indptr[i] : graph.indptr[i + 1]]
    two = (
        np.concatenate([graph.indices[graph.indptr[j] : graph.indptr[j + 1]] for j in ring])
        if ring.size
        else ring
    )
    return np.unique(np.concatenate([[i], ring, two]))


def _quadric_value(uv, h):
    """Value at (0, 0) of the least-squares quadric h(u, v) (falls back to the mean)."""
    if len(h) >= 10:
        coef, *_ = np.linalg.lstsq(_quadric_design(uv), h, rcond=None)
        if np.isfinite(coef[0]):
            return float(coef[0])
    return float(np.mean(h))
