"""Deformation outlines you can take away: ordered closed rings, in 3-D and on the reference plane.

A deformation is a set of points (its footprint); its outline is the curve
that separates them from the points around them. It is traced on the
Delaunay triangulation of the footprint and its surroundings projected on
the deformation's reference plane, as the 1/2 level of the in/out indicator
(marching triangles): each triangle with inside and outside corners
contributes the segment between the crossings of its two mixed edges, and
each crossing is halfway between the inside and the outside point, but at
most half a point spacing beyond the inside one (at the cloud's border or a
hole, where the next point is far or absent). Every mixed edge is shared by
two triangles, so the segments chain into closed rings; the largest is the
exterior, the rings inside it its holes. The same crossings interpolated
between the 3-D points give the ring on the surface.

The ring's area, by the shoelace formula on the plane, is the footprint's
projected area; :attr:`curvskel.describe.DeformationDescription.area`, the
sum of the points' areas, is the same footprint measured from the point
density (on the surface, so larger by the slope's :math:`1/\\cos`).

Written as ``deformations.geojson`` (one Feature per deformation, geometry
in the cloud's own coordinates, x y z) and ``outlines.csv`` (one row per
ring vertex) by ``curvskel analyze --out``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .reference import Plane

__all__ = ["Outline", "deformation_outline", "outlines", "ring_area", "OUTLINE_NEIGHBORHOOD"]

#: Points within this many spacings of the footprint are its surroundings in the triangulation.
OUTLINE_NEIGHBORHOOD = 3.0


@dataclass(frozen=True, eq=False)
class Outline:
    """The boundary of one deformation.

    Attributes
    ----------
    id : int
        The deformation's id.
    polygons : list of list of int
        Ring indices per polygon, exterior first then its holes (one polygon
        unless the footprint falls apart in projection).
    rings : list of (M, 3) ndarray of float64
        Ordered closed rings on the surface (first vertex not repeated);
        exteriors counter-clockwise and holes clockwise seen from the side
        the plane's normal points to.
    rings_uv : list of (M, 2) ndarray of float64
        The same rings in the plane's coordinates (``plane.project``).
    area : float
        Area enclosed on the plane (exteriors less holes), in the cloud's units squared.
    plane : Plane
        The deformation's reference plane the rings are projected on.
    """

    id: int
    polygons: list
    rings: list
    rings_uv: list
    area: float
    plane: Plane


def ring_area(uv) -> float:
    """Signed shoelace area of a closed ring (positive counter-clockwise)."""
    u, v = np.asarray(uv, dtype=np.float64).T
    return 0.5 * float(np.dot(u, np.roll(v, -1)) - np.dot(v, np.roll(u, -1)))


def _inside_ring(point, uv) -> bool:
    """Even-odd test of a 2-D point against a ring."""
    x, y = point
    u, v = uv[:, 0], uv[:, 1]
    u2, v2 = np.roll(u, -1), np.roll(v, -1)
    crosses = (v > y) != (v2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = u + (y - v) * (u2 - u) / (v2 - v)
    return bool(np.count_nonzero(crosses & (x < xs)) % 2)


def deformation_outline(
    points, members, plane, spacing: float, *, valid=None, id: int = 0
) -> Outline:
    """The outline of the footprint ``members`` (indices into ``points``) over ``plane``.

    Parameters
    ----------
    points : (N, 3) ndarray of float
    members : (M,) array_like of int
        The deformation's points.
    plane : Plane
        Its reference plane (:attr:`curvskel.regions.Region.plane`).
    spacing : float
        Mean point spacing: the surroundings reach ``OUTLINE_NEIGHBORHOOD``
        spacings and a crossing lies at most half a spacing beyond the last inside point.
    valid : (N,) array_like of bool, optional
    id : int, optional

    Returns
    -------
    Outline
    """
    from scipy.spatial import Delaunay, cKDTree

    pts = np.asarray(points, dtype=np.float64)
    members = np.unique(np.asarray(members, dtype=np.int64))
    ok = np.isfinite(pts).all(axis=1) if valid is None else np.asarray(valid, dtype=bool)
    if members.size < 3:
        raise ValueError(f"an outline needs at least 3 points; got {members.size}")
    margin = OUTLINE_NEIGHBORHOOD * spacing
    lo3, hi3 = pts[members].min(axis=0) - margin, pts[members].max(axis=0) + margin
    ok = ok & (pts >= lo3).all(axis=1) & (pts <= hi3).all(axis=1)  # NaN rows compare False
    cand = np.flatnonzero(ok)
    dist, _ = cKDTree(pts[members]).query(pts[cand], k=1, distance_upper_bound=margin, workers=-1)
    near = np.union1d(cand[np.isfinite(dist)], members)
    inside = np.isin(near, members)
    p3 = pts[near]
    uv = plane.project(p3)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    pad = float((hi - lo).max()) + 10 * spacing
    # far corners outside everything: every real point is interior to the triangulation
    box = np.array(
        [
            [lo[0] - pad, lo[1] - pad],
            [hi[0] + pad, lo[1] - pad],
            [hi[0] + pad, hi[1] + pad],
            [lo[0] - pad, hi[1] + pad],
        ]
    )
    n_real = len(uv)
    uv_all = np.vstack([uv, box])
    inside_all = np.concatenate([inside, np.zeros(4, dtype=bool)])
    tri = Delaunay(uv_all, qhull_options="QJ Qbb Qc").simplices
    lab = inside_all[tri]
    mixed = tri[(lab.sum(axis=1) == 1) | (lab.sum(axis=1) == 2)]
    # the two mixed edges of each mixed triangle: one segment of the outline
    edges: dict[tuple[int, int], int] = {}
    segments = []
    for t in mixed:
        ends = []
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            if inside_all[a] != inside_all[b]:
                key = (min(a, b), max(a, b))
                ends.append(edges.setdefault(key, len(edges)))
        segments.append(ends)
    keys = list(edges)
    nbr: list[list[int]] = [[] for _ in keys]
    for e0, e1 in segments:
        nbr[e0].append(e1)
        nbr[e1].append(e0)
    # crossings: halfway, at most half a spacing beyond the inside point
    half = 0.5 * spacing
    cross_uv = np.empty((len(keys), 2))
    cross_3d = np.empty((len(keys), 3))
    for e, (a, b) in enumerate(keys):
        i, o = (a, b) if inside_all[a] else (b, a)
        step = uv_all[o] - uv_all[i]
        s = min(0.5, half / max(float(np.hypot(*step)), 1e-300))
        cross_uv[e] = uv_all[i] + s * step
        cross_3d[e] = p3[i] + (s * (p3[o] - p3[i]) if o < n_real else s * (step @ plane.axes))
    # chain the segments into rings
    seen = np.zeros(len(keys), dtype=bool)
    rings_idx = []
    for start in range(len(keys)):
        if seen[start]:
            continue
        ring, prev, cur = [start], -1, start
        seen[start] = True
        while True:
            ahead = [x for x in nbr[cur] if x != prev]
            nxt = ahead[0] if ahead else nbr[cur][0]
            if nxt == start or seen[nxt]:
                break
            ring.append(nxt)
            seen[nxt] = True
            prev, cur = cur, nxt
        if len(ring) >= 3:
            rings_idx.append(np.array(ring))
    areas = [ring_area(cross_uv[r]) for r in rings_idx]
    order = np.argsort([-abs(a) for a in areas])
    polygons: list[list[int]] = []
    rings: list[np.ndarray] = []
    rings_uv: list[np.ndarray] = []
    for k in order:
        r = rings_idx[k]
        ruv = cross_uv[r]
        host = next(
            (pi for pi, poly in enumerate(polygons) if _inside_ring(ruv[0], rings_uv[poly[0]])),
            None,
        )
        hole = host is not None
        # exteriors counter-clockwise, holes clockwise (RFC 7946)
        if (areas[k] > 0) == hole:
            r = r[::-1]
        rings.append(cross_3d[r])
        rings_uv.append(cross_uv[r])
        if host is not None:
            polygons[host].append(len(rings) - 1)
        else:
            polygons.append([len(rings) - 1])
    area = float(
        sum(
            abs(ring_area(rings_uv[poly[0]])) - sum(abs(ring_area(rings_uv[h])) for h in poly[1:])
            for poly in polygons
        )
    )
    return Outline(int(id), polygons, rings, rings_uv, area, plane)


def outlines(analysis) -> list[Outline]:
    """The outline of every deformation of an :class:`~curvskel.analysis.Analysis`."""
    spacing = float(analysis.parameters["spacing"])
    return [
        deformation_outline(
            analysis.cloud.points,
            d.region.indices,
            d.region.plane,
            spacing,
            valid=analysis.cloud.valid,
            id=d.id,
        )
        for d in analysis.deformations
    ]
