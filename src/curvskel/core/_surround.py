"""Does the reference ring surround a candidate's deepest point? (private; the footprint stage)

A deformation's depth is measured from the surface around it. Where that surface
is seen on one side only -- the candidate lies along its surface's edge: a box
face's occluding edge, the border of a hole, a table's side against a box in
front of it -- the ring's plane is extrapolated over the candidate, and a
depth camera's edge artefacts (mixed pixels pulled towards the background, the
interpolated depth next to a projector's shadow) and the surface's own bend at
its edge (a fillet, a rounded rim) cannot be told from a dent. A dent partly
hidden by the tool pressing it stays surrounded: the tool's body hides a strip
of the ring, about ``2 atan(w / 2d)`` of the turn for a body ``w`` wide at the
ring's distance ``d`` (28 degrees for a 20 mm finger 40 mm away).

Where the camera is known, another surface is placed where the camera saw it in the
ring's plane: along its ray, not straight down onto the plane. The floor seen beyond a
table's far edge lies far behind that edge and far below the table, but its rays cross
the table's plane just beyond the edge, where the table's ring would be; the tool in
front of a dent crosses it behind the tool. Without a camera (a height map, a survey),
the points are projected onto the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["RING_GAP_DEG", "RING_SECTORS", "Others", "blocked_gap_deg", "ring_jackknife"]

#: The largest turn about the deepest point, in degrees, that the reference ring may leave
#: unseen where another surface takes its place. A deepest point at a straight edge of its
#: surface sees half a turn of ring, less ``2 asin(d / R)`` for one ``d`` inside the edge with
#: the ring at ``R`` (a depth camera's mixed pixels, 1-2 pixels from the edge, against a ring
#: some 10 pixels out: 157-169 degrees), a corner more; a tool's body hides a strip (28 degrees
#: for a 20 mm finger 40 mm away). The limit, 135 degrees, is a deepest point 0.38 of the
#: ring's distance inside its surface's edge (``R sin 22.5``).
RING_GAP_DEG = 135.0
#: Sectors of the ring about the deepest point, deleted one at a time by :func:`ring_jackknife`
#: (as many as the contact fit's jackknife deletes of a dent).
RING_SECTORS = 8


@dataclass(frozen=True, eq=False)
class Others:
    """The points of the scene's other surfaces, and the camera centre they were seen from
    (None: unknown, as for a height map); ``band``: per point of the cloud, whether it lies
    in the band beside an occluding edge where the camera misreads depth
    (:mod:`curvskel.core._edge_band`; None: no band), where no depth is read."""

    points: NDArray[np.float64]
    viewpoint: NDArray[np.float64] | None = None
    band: NDArray[np.bool_] | None = None


def _in_plane(plane, others) -> NDArray[np.float64]:
    """``others`` in ``plane``'s coordinates: where their rays from the camera cross the plane
    (dropped where the ray runs away from it or along it), else projected onto it."""
    if not isinstance(others, Others):
        return plane.project(np.asarray(others, dtype=np.float64))
    p, o = others.points, others.viewpoint
    if o is None:
        return plane.project(p)
    n, c = np.asarray(plane.normal, dtype=np.float64), np.asarray(plane.origin, dtype=np.float64)
    along = (p - o) @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = float((c - o) @ n) / along
    ok = np.isfinite(t) & (t > 0)
    return plane.project(o + t[ok, None] * (p[ok] - o))


def blocked_gap_deg(plane, ring_points, centre, others, at_least: float = 0.0) -> float:
    """The widest turn about ``centre`` (in the plane of ``plane``, in degrees) that holds no
    point of ``ring_points`` but some point of ``others`` (the scene's other surfaces: an
    :class:`Others`, or a plain array projected onto the plane) at the ring's distance; 0 when
    every gap of the ring is open to the data's edge.

    A turn where the ring is missing and nothing else is seen either is the edge of the
    data (a frame's border, a sheet's): the surface may go on there, and a deformation cut
    by it (a pothole at the image's bottom) is still measured from the part of the ring seen.
    Only gaps wider than ``at_least`` degrees are looked at (0 is returned when there are
    none): the scene's other points are then projected for the few candidates that need it.
    """
    c = plane.project(np.asarray(centre, dtype=np.float64)[None])[0]
    d = plane.project(ring_points) - c
    r2 = np.einsum("ij,ij->i", d, d)
    d, r2 = d[r2 > 0], r2[r2 > 0]
    if len(d) < 2 or others is None or len(getattr(others, "points", others)) == 0:
        return 0.0
    angles = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(angles, append=angles[0] + 2 * np.pi)  # gaps[i]: from angles[i] to the next
    if np.degrees(gaps.max()) <= at_least:
        return 0.0
    e = _in_plane(plane, others) - c
    # seen where the ring should be (a tool's body, the ground beyond the surface's edge), not
    # nearer (a pothole's sunken bottom cut off by its wall, a fingertip inside its dent)
    re2 = np.einsum("ij,ij->i", e, e)
    near = (re2 >= r2.min()) & (re2 <= r2.max())
    if not near.any():
        return 0.0
    b = np.arctan2(e[near, 1], e[near, 0])
    # the gap each other point falls in: after angles[k - 1] (the last wraps round to the first)
    k = (np.searchsorted(angles, b) - 1) % len(angles)
    return float(np.degrees(gaps[np.unique(k)].max()))


def ring_jackknife(plane, ring_points, centre, refit, sectors: int = RING_SECTORS) -> float:
    r"""The standard error of the ring's reference at ``centre``: the delete-a-sector
    jackknife of its height there.

    The ring's noise measures its points' scatter about the reference, not how well the
    ring fixes that reference at the deepest point. Where the ring surrounds the deepest
    point, leaving a sector out hardly moves it there (a few per cent of the noise on the
    scene zoo's dents). Where it is seen on one side only (the deepest point at the data's
    edge, a frame's corner) the height there is an extrapolation: a tilt the noise
    allows, times the lever arm, and leaving a sector out moves it by that much.

    The ring, in turn about ``centre`` from the end of its widest gap, is cut into
    ``sectors`` runs of as many points each (sectors of the arc it is seen over, so that
    a quarter ring has as many as a whole one); the reference is fitted again without each
    (``refit(keep)``, ``keep`` a mask of ``ring_points``; None: no fit), and
    :math:`\tfrac{K-1}{K}\sum_k(h_k-\bar h)^2` over the K fits estimates its variance
    whatever the misfit's form (Efron & Tibshirani, *An Introduction to the Bootstrap*,
    1993, ch. 11; deleting runs keeps the ring's correlated errors together). Fewer than
    two fits: infinite.
    """
    centre = np.asarray(centre, dtype=np.float64)
    d = plane.project(ring_points) - plane.project(centre[None])[0]
    angle = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(angle, kind="stable")
    gaps = np.diff(angle[order], append=angle[order[0]] + 2.0 * np.pi)
    order = np.roll(order, -(int(np.argmax(gaps)) + 1))  # from the end of the widest gap round
    run = np.empty(len(order), dtype=np.int64)
    run[order] = np.arange(len(order)) * sectors // max(len(order), 1)
    heights = []
    for k in range(min(sectors, len(order))):
        fit = refit(run != k)
        if fit is not None:
            heights.append(float(fit.height(centre[None])[0]))
    if len(heights) < 2:
        return np.inf
    h = np.asarray(heights)
    return float(np.sqrt((len(h) - 1) / len(h) * np.sum((h - h.mean()) ** 2)))
