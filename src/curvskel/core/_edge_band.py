"""The band beside an occluding edge where a depth camera misreads depth (private; the scene).

A depth camera reads each pixel's depth over a patch of the image around it: the
correlation window of a structured-light or stereo camera, the spread of a time-of-flight
pixel's light. Beside an edge where a nearer surface hides a farther one, and beside the
nearer surface's shadow on it, that patch straddles the two, and the farther surface's
pixels there read the wrong depth by millimetres over a few pixels. On the four mOSD frames
the table's pixels at a box's edge read a median 2.0-2.7 mm too far, one in twenty
5.6-6.8 mm, and are back to the table's own scatter 3-4 pixels in. Along the edge that is
the shape of a thin dent.

How wide the band is depends on the camera, so it is measured on the frame
(:func:`edge_band`). Each surface pixel within ``2 BAND_MAX_PX`` of such an edge is
compared with a plane of its surface's interior (the pixels farther in, fitted around it
by normalized convolution, Knutsson & Westin, CVPR 1993), and the residuals of the pixels
at each distance from the edge with those of the pixels ``BAND_MAX_PX`` to
``2 BAND_MAX_PX`` in: the band ends where, from there on, each distance's 10th, 50th and
90th percentiles agree with the farther pixels' within ``BAND_SIGMAS`` standard errors.
A simulated frame with independent pixel noise has no band; a frame with one gets it
whatever its camera. A deformation's depth is not read in the band
(:func:`curvskel.core.footprint.measure_footprint`): a dent beside the tool pressing it
reaches beyond the band, an edge's misreading does not.
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ._frame import camera_centre, frame_camera, neighbour_slices
from .adjacency import JUMP_EDGE_RATIO

__all__ = [
    "BAND_MAX_PX",
    "BAND_NOISE",
    "BAND_RESOLUTION",
    "BAND_SIGMAS",
    "edge_band",
]

#: The widest band looked for, in pixels: half the correlation window of a structured-light
#: or stereo depth camera (7-11 pixels wide for Kinect-class cameras) with room to spare.
BAND_MAX_PX = 8
#: A distance's percentile differs from the interior's beyond this many standard errors of
#: the difference: 3 percentiles at 8 distances are 24 comparisons, which a frame without a
#: band fails by chance once in about 700 frames (normal tails).
BAND_SIGMAS = 4.0
#: ... and by more than this many deviations of the interior's noise: where a pixel's
#: misreading is smaller than its noise, the noise model still describes it.
BAND_NOISE = 1.0
#: The smallest misreading looked for, as a fraction of the range: a micrometre at a metre, far
#: below any depth camera's noise (0.1 mm at a metre and more) and far above the rounding of
#: the interior fit (1e-13 of the range on a noiseless frame, which would otherwise make a band).
BAND_RESOLUTION = 1e-6
#: Fewer edge pixels than this at a distance say nothing of it (its percentiles' errors are
#: then 10 % of the noise or more).
BAND_MIN_PIXELS = 100
_PERCENTILES = (0.1, 0.5, 0.9)


def edge_band(
    cloud: PointCloud, labels, hidden, shadow: NDArray[np.bool_] | None, camera=None
) -> tuple[NDArray[np.bool_] | None, int]:
    """The pixels of ``cloud``'s surfaces (``labels`` per point, -1 for none) too near an
    occluding edge or a shadow for their depth to be read, and the band's width
    in pixels; ``(None, 0)`` for an unorganized cloud, a frame no pinhole fits, or one with
    no band. ``hidden, shadow``: the shadows' invalid pixels placed on the surface they
    fall on, and per point whether it is one (:func:`curvskel.core._shadow.shadows`);
    ``camera``: the frame's ``(fx, fy, cx, cy)`` where already fitted
    (:func:`~curvskel.core._frame.frame_camera`)."""
    if cloud.shape is None:
        return None, 0
    h, w = cloud.shape
    o = camera_centre(cloud)
    if camera is None:
        camera = frame_camera(cloud)
    if camera is None:
        return None, 0
    lab = np.where(cloud.valid, np.asarray(labels).reshape(-1), -1).reshape(h, w)
    with np.errstate(invalid="ignore"):
        rng = np.linalg.norm(cloud.points - o, axis=1).reshape(h, w)
    edge = _occluded_edge(lab, rng, JUMP_EDGE_RATIO / camera[0])
    if shadow is not None:  # beside a shadow, on the surface it falls on (not the nearer one)
        flat = np.full(h * w, np.nan)
        flat[shadow] = np.linalg.norm(np.asarray(hidden, dtype=np.float64) - o, axis=1)
        placed = flat.reshape(h, w)
        for here, there in neighbour_slices(h, w):
            with np.errstate(invalid="ignore"):
                farther = rng[here] >= placed[there] * (1.0 - JUMP_EDGE_RATIO / camera[0])
            edge[here] |= (lab[here] >= 0) & farther
    if np.count_nonzero(edge) < BAND_MIN_PIXELS:
        return None, 0
    dist = _distance_within(lab, edge, 2 * BAND_MAX_PX)
    near = dist < 2 * BAND_MAX_PX
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (cloud.points[:, 2] - o[2]).reshape(h, w)
        residual = _interior_residual(lab, 1.0 / depth, dist, near)
        # from inverse depth to range: along the ray, in the cloud's units
        residual = (depth - 1.0 / (1.0 / depth - residual)) * rng / depth
    width = _band_width(dist[near], residual[near], BAND_RESOLUTION * float(np.median(rng[near])))
    if width == 0:
        return None, 0
    return (dist < width).reshape(-1), width


def _distance_within(lab, edge, limit: int) -> NDArray[np.int64]:
    """Per pixel the chessboard distance to the nearest pixel of ``edge`` along pixels of its
    own surface (``limit`` where that is ``limit`` or more, or off every surface)."""
    h, w = lab.shape
    dist = np.full((h, w), limit, dtype=np.int64)
    dist[edge] = 0
    front = edge.copy()
    for k in range(1, limit):
        grown = np.zeros((h, w), dtype=bool)
        for here, there in neighbour_slices(h, w):
            grown[here] |= front[there] & (lab[here] == lab[there])
        front = grown & (dist == limit) & (lab >= 0)
        if not front.any():
            break
        dist[front] = k
    return dist


def _occluded_edge(lab, rng, jump_per_range) -> NDArray[np.bool_]:
    """Pixels of a surface beside (8-neighbours) a pixel of another surface nearer to the
    camera by more than a depth jump (``JUMP_EDGE_RATIO`` pixel spacings at its range)."""
    edge = np.zeros(lab.shape, dtype=bool)
    for here, there in neighbour_slices(*lab.shape):
        a, b = lab[here], lab[there]
        with np.errstate(invalid="ignore"):
            nearer = rng[there] < rng[here] * (1.0 - jump_per_range)
        edge[here] |= (a >= 0) & (b >= 0) & (a != b) & nearer
    return edge


def _interior_residual(lab, q, dist, near) -> NDArray[np.float64]:
    """At the pixels of ``near``, the residual of ``q`` (the inverse depth) from the plane
    ``q = a + b u + c v`` fitted to its surface's pixels ``BAND_MAX_PX`` or more from an edge
    in a ``4 BAND_MAX_PX + 1`` square around it (NaN where that fit is degenerate). A plane
    in space has an inverse depth linear in the pixel's coordinates, its range does not."""
    from scipy import ndimage

    out = np.full(lab.shape, np.nan)
    half = 2 * BAND_MAX_PX
    rows, cols = np.nonzero(near)
    ids = lab[rows, cols]
    order = np.argsort(ids, kind="stable")
    rows, cols, ids = rows[order], cols[order], ids[order]
    bounds = np.flatnonzero(np.diff(ids)) + 1
    size = 2 * half + 1
    for rr, cc, sid in zip(
        np.split(rows, bounds), np.split(cols, bounds), ids[np.r_[0, bounds]], strict=True
    ):
        if rr.size < BAND_MIN_PIXELS:  # a small surface's few pixels hardly move the percentiles
            continue
        r0, r1 = max(rr.min() - half, 0), min(rr.max() + half + 1, lab.shape[0])
        c0, c1 = max(cc.min() - half, 0), min(cc.max() + half + 1, lab.shape[1])
        crop = (slice(r0, r1), slice(c0, c1))
        weight = ((lab[crop] == sid) & (dist[crop] >= BAND_MAX_PX)).astype(np.float64)
        r = np.where(weight > 0, q[crop], 0.0)
        v, u = np.mgrid[0 : r1 - r0, 0 : c1 - c0].astype(np.float64)
        v -= v.mean()
        u -= u.mean()
        terms = [weight, weight * u, weight * v, weight * u * u, weight * u * v, weight * v * v]
        terms += [weight * r, weight * u * r, weight * v * r]
        m = [ndimage.uniform_filter(t, size=size, mode="constant") for t in terms]
        at = (rr - r0, cc - c0)
        s1, su, sv, suu, suv, svv, sr, sur, svr = (x[at] for x in m)
        # the fit's value at the pixel, [1 u v] A^-1 b, by the cofactors of the symmetric A
        c11, c12, c13 = suu * svv - suv * suv, sv * suv - su * svv, su * suv - sv * suu
        c22, c23, c33 = s1 * svv - sv * sv, su * sv - s1 * suv, s1 * suu - su * su
        det = s1 * c11 + su * c12 + sv * c13
        x, y = u[at], v[at]
        fit = (
            (c11 + c12 * x + c13 * y) * sr
            + (c12 + c22 * x + c23 * y) * sur
            + (c13 + c23 * x + c33 * y) * svr
        )
        # ten interior pixels at least, not all on a line
        ok = (s1 * size * size >= 10) & (np.abs(det) > 1e-12 * s1**3)
        with np.errstate(divide="ignore", invalid="ignore"):
            out[rr, cc] = np.where(ok, q[rr, cc] - fit / det, np.nan)
    return out


def _band_width(dist, residual, resolution: float) -> int:
    """The band's width: one more than the largest distance (pixels, below ``BAND_MAX_PX``)
    whose residuals' percentiles differ from those ``BAND_MAX_PX`` to ``2 BAND_MAX_PX`` in,
    beyond their sampling error and by more than ``BAND_NOISE`` noise deviations, the noise
    taken as ``resolution`` at least (0: none differs)."""
    ok = np.isfinite(residual)
    dist, residual = dist[ok], residual[ok]
    inside = residual[dist >= BAND_MAX_PX]
    if inside.size < BAND_MIN_PIXELS:
        return 0
    q_in = np.quantile(inside, _PERCENTILES)
    sigma = max(1.4826 * float(np.median(np.abs(inside - q_in[1]))), resolution)
    if not sigma > 0:
        return 0
    p = np.asarray(_PERCENTILES)
    # the standard error of a sample's p-quantile, sigma sqrt(p (1 - p) / n) / phi(z_p)
    normal = NormalDist()
    spread = sigma * np.sqrt(p * (1 - p)) / np.array([normal.pdf(normal.inv_cdf(x)) for x in p])
    width = 0
    for k in range(BAND_MAX_PX):
        at = residual[dist == k]
        if at.size < BAND_MIN_PIXELS:
            continue
        se = spread * np.sqrt(1.0 / at.size + 1.0 / inside.size)
        shift = np.abs(np.quantile(at, _PERCENTILES) - q_in)
        if np.any((shift > BAND_SIGMAS * se) & (shift > BAND_NOISE * sigma)):
            width = k + 1
    return width
