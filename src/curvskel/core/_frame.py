"""An organized frame's camera: its centre, its pinhole, its pixels' neighbours (private).

Shared by the scene's shadows (:mod:`curvskel.core._shadow`), the band beside occluding
edges (:mod:`curvskel.core._edge_band`) and a fixed camera's occluders
(:mod:`curvskel.core._occluders`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._kernels.organized import fit_pinhole
from ..cloud import PointCloud

__all__ = ["camera_centre", "frame_camera", "neighbour_slices"]


def camera_centre(cloud: PointCloud) -> NDArray[np.float64]:
    """The point ``cloud`` was seen from: its viewpoint, else the origin."""
    if cloud.viewpoint is None:
        return np.zeros(3)
    return np.asarray(cloud.viewpoint, dtype=np.float64)


def frame_camera(cloud: PointCloud):
    """The pinhole ``(fx, fy, cx, cy)`` of an organized frame, seen from its viewpoint (None for
    an unorganized cloud or a frame no pinhole fits)."""
    if cloud.shape is None:
        return None
    return fit_pinhole(cloud.points - camera_centre(cloud), cloud.valid, cloud.shape)


def neighbour_slices(h: int, w: int):
    """For each of the 8 neighbours of an ``h x w`` image's pixels, the slices ``(here, there)``
    of the pixels that have it and of that neighbour: ``image[there]`` is ``image[here]`` moved
    by one pixel in that direction."""
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                yield (
                    (slice(max(0, -di), h - max(0, di)), slice(max(0, -dj), w - max(0, dj))),
                    (slice(max(0, di), h - max(0, -di)), slice(max(0, dj), w - max(0, -dj))),
                )
