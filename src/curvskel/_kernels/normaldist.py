"""Signed offsets from a point-sampled reference surface: each point's offset from its nearest
reference point along that point's normal (point-to-plane distances).

:meth:`curvskel.core.reference.ReferenceSurface.displacement` finds the nearest
reference points (:mod:`.columngrid`) and measures along their normals here.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _along_normals_task(
    t, points, rows, ref_points, ref_normals, nearest, out
):  # pragma: no cover - compiled
    """One index ``t`` of :func:`_along_normals`'s parallel loop."""
    i, j = rows[t], nearest[t]
    out[i] = (
        (points[i, 0] - ref_points[j, 0]) * ref_normals[j, 0]
        + (points[i, 1] - ref_points[j, 1]) * ref_normals[j, 1]
        + (points[i, 2] - ref_points[j, 2]) * ref_normals[j, 2]
    )


@numba.njit(parallel=True, cache=True)
def _along_normals(
    points, rows, ref_points, ref_normals, nearest, out
):  # pragma: no cover - compiled
    """``out[rows[t]]``: the offset of that point from reference point ``nearest[t]`` along its normal."""
    for t in numba.prange(rows.shape[0]):  # the body compiled once: see compiling.py
        _along_normals_task(np.int64(t), points, rows, ref_points, ref_normals, nearest, out)
