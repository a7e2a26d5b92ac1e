"""The first run's pixel graph: :func:`.pixelgraph._grid_spacing` and :func:`.pixelgraph._grid_edges`
in numpy, for a process whose numba cache does not hold them yet (:mod:`._first_run`).

The same numbers, not other ones: the 8 neighbours in the kernels' order, each
distance the kernels' expression (:func:`.edgelength.point_distance`: the pixel
minus its neighbour, squares summed in order, an IEEE square root) over the
step, the median of the sorted distances (``np.sort`` sorts the same values
the kernel's sorting network does: no NaN, absent neighbours +inf), the jump
test ``d <= jump * min(s_i, s_j) * step`` in the kernel's order of operations,
the kept lengths at the floor in float32, each row in neighbour order
(``tests/core/test_pixelgraph_numpy.py``).
"""

from __future__ import annotations

import numpy as np

from .pixelgraph import _DC, _DR, _STEP

__all__ = ["grid_spacing_numpy", "grid_edges_numpy"]


def _neighbours(points, valid, h, w):
    """For each of the 8 steps ``k``: the neighbour's index (-1 where outside the array or
    not valid, or the pixel not valid) and the distance to it, both (h * w,)."""
    r, c = np.divmod(np.arange(h * w), w)
    out = []
    for k in range(8):
        rr, cc = r + _DR[k], c + _DC[k]
        j = np.where((rr >= 0) & (rr < h) & (cc >= 0) & (cc < w), rr * w + cc, -1)
        ok = (j >= 0) & valid
        ok[ok] = valid[j[ok]]
        j = np.where(ok, j, -1)
        d = np.full(h * w, np.inf)
        i = np.flatnonzero(ok)
        dx = points[i, 0] - points[j[i], 0]
        dy = points[i, 1] - points[j[i], 1]
        dz = points[i, 2] - points[j[i], 2]
        d[i] = np.sqrt(dx * dx + dy * dy + dz * dz)
        out.append((j, d))
    return out


def grid_spacing_numpy(points, valid, h, w, out):
    """:func:`.pixelgraph._grid_spacing` (the same arguments, ``out`` written)."""
    valid = np.asarray(valid, dtype=bool)
    nb = _neighbours(points, valid, h, w)
    buf = np.stack([d / _STEP[k] for k, (_, d) in enumerate(nb)], axis=1)  # absent: +inf
    m = np.count_nonzero(np.stack([j >= 0 for j, _ in nb], axis=1), axis=1)
    buf.sort(axis=1)
    out[:] = np.nan
    i = np.flatnonzero(valid & (m > 0))
    out[i] = 0.5 * (buf[i, (m[i] - 1) // 2] + buf[i, m[i] // 2])


def grid_edges_numpy(points, valid, spacing, h, w, jump, floor, indptr, indices, data, fill):
    """:func:`.pixelgraph._grid_edges` (the same arguments, the same arrays written)."""
    valid = np.asarray(valid, dtype=bool)
    nb = _neighbours(points, valid, h, w)
    keep = []
    for k, (j, d) in enumerate(nb):
        kept = j >= 0
        i = np.flatnonzero(kept)
        kept[i] = d[i] <= jump * np.minimum(spacing[i], spacing[j[i]]) * _STEP[k]
        keep.append(kept)
    kept = np.stack(keep, axis=1)  # (pixels, 8): each row's edges in neighbour order
    if not fill:
        rows = np.flatnonzero(valid)
        indptr[rows + 1] = np.count_nonzero(kept[rows], axis=1)
        return
    i, k = np.nonzero(kept)
    js = np.stack([j for j, _ in nb], axis=1)
    ds = np.stack([d for _, d in nb], axis=1)
    indices[:] = js[i, k]
    data[:] = np.maximum(ds[i, k], floor)
