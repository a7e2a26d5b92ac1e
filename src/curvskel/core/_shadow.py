"""Where a frame sees nothing between two surfaces: the shadow of the nearer one (private; the scene).

A depth camera sees no depth where its projector's light or its second view is
hidden by a nearer object: a band of invalid pixels beside the object's edge,
on the surface behind it (a box's shadow on the table). The ring rule
(:mod:`curvskel.core._surround`) counts a turn of the ring where another
surface is seen instead; a turn where nothing is seen is the data's edge, where
the surface may go on. A shadow is neither: the surface goes on under it, but
it is hidden there by the object beside it, and a dent in its place is the
surface's edge artefact (depth pulled towards the shadow, interpolated beside
it). So the invalid pixels of a hole bordered by two surfaces or more are
placed where the farther of them would be seen along their rays, and count as
the nearer surface's in place of the ring. A hole inside one surface (a
specular spot, a dropout) borders one surface and stays the data's edge.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ._frame import camera_centre, frame_camera, neighbour_slices

__all__ = ["shadows"]


def shadows(
    cloud: PointCloud, labels, camera=None
) -> tuple[NDArray[np.float64], NDArray[np.bool_] | None]:
    """The invalid pixels of ``cloud`` (an organized frame) in holes bordered by two surfaces
    or more of ``labels`` (per point, -1 for none), each placed along its ray at the median
    range of the farthest of those surfaces' border pixels (``(0, 3)`` for an unorganized
    cloud, a frame whose valid pixels no pinhole fits, or one without such holes), and per
    point whether it is one of those pixels (None where there are none). ``camera``: the
    frame's ``(fx, fy, cx, cy)`` where already fitted (:func:`~curvskel.core._frame.frame_camera`)."""
    found = _shadows(cloud, labels, camera)
    if found is None:
        return np.empty((0, 3)), None
    o, (fx, fy, cx, cy), shadow, r = found
    assert cloud.shape is not None  # _shadows() found an organized frame's holes
    v, u = np.divmod(shadow, cloud.shape[1])
    rays = np.column_stack([(u - cx) / fx, (v - cy) / fy, np.ones(shadow.size)])
    mask = np.zeros(cloud.n_points, dtype=bool)
    mask[shadow] = True
    return o + rays / np.linalg.norm(rays, axis=1, keepdims=True) * r[shadow, None], mask


def _shadows(cloud: PointCloud, labels, camera=None):
    """``(camera centre, (fx, fy, cx, cy), the shadow pixels, per pixel the range to place
    them at)``, or None (see :func:`shadows`)."""
    from scipy import ndimage

    if cloud.shape is None or cloud.n_valid == cloud.n_points:
        return None
    h, w = cloud.shape
    o = camera_centre(cloud)
    if camera is None:  # an organized PCD has no intrinsics
        camera = frame_camera(cloud)
    if camera is None:
        return None
    holes, n = ndimage.label(~cloud.valid.reshape(h, w), structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return None
    labels = np.asarray(labels).reshape(-1)
    rng = np.linalg.norm(cloud.points - o, axis=1)
    index = np.arange(h * w).reshape(h, w)
    borders = []
    for here, there in neighbour_slices(h, w):  # each surface pixel beside a hole, per hole
        a, b = holes[there], index[here]
        sel = (a > 0) & (labels[b] >= 0)
        borders.append(np.column_stack([a[sel], b[sel]]))
    pairs = np.unique(np.concatenate(borders), axis=0)
    hole_ids, surf_ids, ranges = pairs[:, 0], labels[pairs[:, 1]], rng[pairs[:, 1]]
    depth = np.full(n + 1, np.nan)
    kinds = np.unique(np.column_stack([hole_ids, surf_ids]), axis=0)  # (hole, surface) pairs
    between = np.flatnonzero(np.bincount(kinds[:, 0], minlength=n + 1) >= 2)
    starts = np.searchsorted(hole_ids, np.arange(n + 2))  # np.unique sorted the pairs by hole
    for hole in between:  # only the holes between two surfaces or more: a frame's few shadows
        at = slice(starts[hole], starts[hole + 1])
        depth[hole] = max(
            float(np.median(ranges[at][surf_ids[at] == s])) for s in np.unique(surf_ids[at])
        )
    r = depth[holes.reshape(-1)]
    shadow = np.flatnonzero(np.isfinite(r) & (holes.reshape(-1) > 0))
    if shadow.size == 0:
        return None
    return o, camera, shadow, r
