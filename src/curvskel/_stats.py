"""Exact order statistics of large arrays without numpy's full partitioned copy (private)."""

from __future__ import annotations

import numba
import numpy as np

_SELECT_BINS = 4096
_SELECT_SORT = 65536


@numba.njit(cache=True)
def _narrow(values, k, lo, hi):  # pragma: no cover - compiled
    """One round of :func:`_select`: the values in the histogram bin over [lo, hi] that holds
    the ``k``-th smallest, and its rank among them."""
    inv = _SELECT_BINS / (hi - lo)
    counts = np.zeros(_SELECT_BINS, dtype=np.int64)
    for v in values:
        counts[min(int((v - lo) * inv), _SELECT_BINS - 1)] += 1
    below = 0
    b = 0
    while below + counts[b] <= k:
        below += counts[b]
        b += 1
    out = np.empty(counts[b], dtype=values.dtype)
    m = 0
    for v in values:
        if min(int((v - lo) * inv), _SELECT_BINS - 1) == b:
            out[m] = v
            m += 1
    return out, k - below


def _select(values, k):
    """The ``k``-th smallest (0-based) of finite ``values``, exactly, without copying them all:
    histogram the values over their range, keep the bin holding the ``k``-th, repeat on it until
    it is small enough to sort (each round narrows the range ``_SELECT_BINS`` times)."""
    cur = values
    while cur.size > _SELECT_SORT:
        lo, hi = float(cur.min()), float(cur.max())
        if lo == hi:
            return lo
        cur, k = _narrow(cur, k, lo, hi)
    return float(np.partition(cur, k)[k])  # a copy of the small bin (never of `values` itself)


def median(values) -> float:
    """``np.median`` of finite ``values``, exactly, without its partitioned copy of them all
    (a million-point octree graph's edge lengths are 130 MB) and 2-3 times faster on them."""
    values = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    m = values.size
    if m == 0:
        return float("nan")
    if m % 2:
        return _select(values, m // 2)
    return (_select(values, m // 2 - 1) + _select(values, m // 2)) / 2
