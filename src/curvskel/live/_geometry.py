"""What the viewers draw of a frame: per deformation its outline rings and skeleton paths, in the
cloud's frame, and per-point colours (shared by the Rerun recording and the ROS 2 result bag)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.outline import outlines

__all__ = ["DeformationGeometry", "frame_geometry", "diverging", "sequential"]


@dataclass(frozen=True)
class DeformationGeometry:
    """One deformation's drawable parts: its ``track`` id, outline ``rings`` ((M, 3) each,
    closed: first vertex not repeated) and skeleton ``paths`` ((L, 3) each, critical point first)."""

    track: int
    id: int
    rings: list
    paths: list


def frame_geometry(a, summary) -> list[DeformationGeometry]:
    """The geometry of an analysed frame's deformations, with the tracks of its ``summary``."""
    if a is None or not a.deformations:
        return []
    pts = a.cloud.points
    tracks = {d["id"]: d["track"] for d in summary.deformations}
    out = []
    for d, o in zip(a.deformations, outlines(a), strict=True):
        paths = [pts[np.asarray(p, dtype=np.int64)] for p in d.skeleton.paths if len(p) >= 2]
        out.append(
            DeformationGeometry(int(tracks.get(d.id, d.id)), int(d.id), list(o.rings), paths)
        )
    return out


def diverging(values, limit: float) -> NDArray[np.uint8]:
    """RGB per value: blue (-limit, into the surface) through white (0) to red (+limit); NaN grey."""
    v = np.asarray(values, dtype=np.float64)
    t = np.clip(np.nan_to_num(v / max(limit, 1e-12)), -1.0, 1.0)
    rgb = np.empty((v.size, 3))
    rgb[:, 0] = np.where(t < 0, 1 + t, 1.0)
    rgb[:, 1] = 1 - np.abs(t)
    rgb[:, 2] = np.where(t > 0, 1 - t, 1.0)
    rgb[~np.isfinite(v)] = 0.5
    return (255 * rgb).astype(np.uint8)


def sequential(values, top: float) -> NDArray[np.uint8]:
    """RGB per value from dark blue (0) through green to yellow (``top`` and above); NaN grey."""
    v = np.asarray(values, dtype=np.float64)
    t = np.clip(np.nan_to_num(v / max(top, 1e-12)), 0.0, 1.0)
    rgb = np.stack([t**1.5, 0.15 + 0.75 * t, 0.5 * (1 - t) + 0.1 * t], axis=1)
    rgb[~np.isfinite(v)] = 0.5
    return (255 * np.clip(rgb, 0, 1)).astype(np.uint8)
