"""The 8-connected pixel graph of an organized cloud: local spacing, kept edges, edge ratios.

:func:`curvskel.core.adjacency.adjacency_grid` measures each pixel's spacing
(:func:`_grid_spacing`, the median distance per pixel step to its valid
8-neighbours) and keeps the edges no longer than a multiple of it
(:func:`_grid_edges`, a count pass then a write pass); the scene's surfaces
(:mod:`curvskel.core.surfaces`) compare each edge with the sensor's angular
pitch (:func:`_edge_ratios`).
"""

from __future__ import annotations

import numba
import numpy as np

from .edgelength import point_distance

#: The 8 pixel neighbours in increasing index order (so CSR rows come out sorted), with their step lengths.
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)
_STEP = np.array([np.sqrt(2), 1.0, np.sqrt(2), 1.0, 1.0, np.sqrt(2), 1.0, np.sqrt(2)])


#: Batcher's odd-even merge sort of 8 values: 19 compare-exchanges, no data-dependent branch
#: (an insertion sort of the up to 8 neighbour distances mispredicted most of its branches).
_SORT8 = np.array(
    [
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (1, 2),
        (5, 6),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
        (2, 4),
        (3, 5),
        (1, 2),
        (3, 4),
        (5, 6),
    ],
    dtype=np.int64,
)


@numba.njit(parallel=True, cache=True)
def _grid_spacing(points, valid, h, w, out):  # pragma: no cover - compiled
    """Median distance per pixel step to the valid 8-neighbours (NaN without any)."""
    for r in numba.prange(h):
        buf = np.empty(8)
        for c in range(w):
            i = r * w + c
            out[i] = np.nan
            if not valid[i]:
                continue
            m = 0
            for k in range(8):
                rr, cc = r + _DR[k], c + _DC[k]
                if 0 <= rr < h and 0 <= cc < w and valid[rr * w + cc]:
                    buf[m] = point_distance(points, i, rr * w + cc) / _STEP[k]
                    m += 1
            if m:
                for k in range(m, 8):
                    buf[k] = np.inf  # absent neighbours sort last
                for t in range(_SORT8.shape[0]):
                    a, b = buf[_SORT8[t, 0]], buf[_SORT8[t, 1]]
                    buf[_SORT8[t, 0]] = min(a, b)
                    buf[_SORT8[t, 1]] = max(a, b)
                out[i] = 0.5 * (buf[(m - 1) // 2] + buf[m // 2])


@numba.njit(parallel=True, cache=True)
def _grid_edges(
    points, valid, spacing, h, w, jump, floor, indptr, indices, data, fill
):  # pragma: no cover
    """Count (``fill`` False) or write (True) the kept 8-neighbour edges of every pixel."""
    for r in numba.prange(h):
        for c in range(w):
            i = r * w + c
            if not valid[i]:
                continue
            p = indptr[i] if fill else 0
            for k in range(8):
                rr, cc = r + _DR[k], c + _DC[k]
                if not (0 <= rr < h and 0 <= cc < w):
                    continue
                j = rr * w + cc
                if not valid[j]:
                    continue
                d = point_distance(points, i, j)
                if d <= jump * min(spacing[i], spacing[j]) * _STEP[k]:
                    if fill:
                        indices[p] = j
                        data[p] = max(d, floor)
                    p += 1
            if not fill:
                indptr[i + 1] = p


@numba.njit(cache=True)
def _edge_ratios(indptr, indices, data, ranges, width, out):  # pragma: no cover - compiled
    """Each edge's length over its pixel step (1, or sqrt 2 for a diagonal) and its nearer range."""
    for i in range(indptr.shape[0] - 1):
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            d = abs(j - i)
            step = 1.0 if d == 1 or d == width else np.sqrt(2.0)
            out[e] = data[e] / (step * min(ranges[i], ranges[j]))
