"""The robust noise of a fixed camera's difference image per block, in one compiled pass (private).

:func:`block_noise` is :func:`curvskel.core._pixel_noise._block_noise`'s loop over the image's
blocks, bit for bit its floats (a test compares the two on many images): per block the
absolute differences of horizontally, then vertically, neighbouring pixels (row-major, the
finite ones), their 99th percentile as ``np.quantile`` takes it (linear between the two order
statistics around ``(n - 1) q``), and the mean of those at or below it summed as numpy sums
(:func:`_pairwise`: its pairwise summation, 8 partial sums below 128 values).
"""

from __future__ import annotations

import numba
import numpy as np

#: numpy's pairwise summation works on blocks of this many values (``PW_BLOCKSIZE``).
_PW_BLOCK = 128


@numba.njit("float64(float64[::1], int64, int64)", cache=True, nogil=True)
def _pairwise(a, lo, n):  # pragma: no cover - compiled
    """numpy's pairwise sum of ``a[lo:lo + n]`` (``pairwise_sum`` of its add loops)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= _PW_BLOCK:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a, lo, n2) + _pairwise(a, lo + n2, n - n2)


@numba.njit(cache=True, nogil=True)
def _select(a, n, k):  # pragma: no cover - compiled
    """The ``k``-th smallest of ``a[:n]``, reordering it so that every value after place ``k``
    is at least it (quickselect, median-of-three pivots)."""
    lo, hi = 0, n - 1
    while hi > lo:
        mid = (lo + hi) // 2
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[hi] < a[mid]:
            a[hi], a[mid] = a[mid], a[hi]
        pivot = a[mid]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@numba.njit(cache=True, nogil=True)
def _spread(vals, n, work, trimmed):  # pragma: no cover - compiled
    """``_pixel_noise._spread(vals[:n])`` (``n`` >= 1); ``work`` a scratch array as long."""
    for i in range(n):
        work[i] = vals[i]
    v = (n - 1) * 0.99
    if v >= n - 1:
        lo = hi = n - 1
    else:
        lo = int(np.floor(v))
        hi = lo + 1
    a = _select(work, n, lo)
    b = a
    if hi != lo:
        b = work[hi]
        for i in range(hi, n):  # the next order statistic: the least after the lo-th place
            if work[i] < b:
                b = work[i]
    t = v - np.floor(v) if hi != lo else v - (n - 1)
    diff = b - a
    cut = b - diff * (1.0 - t) if t >= 0.5 else a + diff * t
    m = 0
    for i in range(n):
        if vals[i] <= cut:
            work[m] = vals[i]
            m += 1
    return _pairwise(work, 0, m) / m / trimmed / np.sqrt(2.0)


@numba.njit(cache=True, nogil=True)
def _gather(d, i0, i1, j0, j1, w, out):  # pragma: no cover - compiled
    """The finite |differences| of the pixels of rows ``i0:i1``, columns ``j0:j1``: horizontal
    ones (with the pixel to the right, both in the columns) row-major, then vertical ones."""
    h = d.shape[0]
    n = 0
    for i in range(i0, i1):
        for j in range(j0, min(j1, w - 1)):
            x = abs(d[i, j + 1] - d[i, j])
            if np.isfinite(x):
                out[n] = x
                n += 1
    for i in range(i0, min(i1, h - 1)):
        for j in range(j0, j1):
            x = abs(d[i + 1, j] - d[i, j])
            if np.isfinite(x):
                out[n] = x
                n += 1
    return n


@numba.njit(
    "void(float64[:, ::1], int64, int64, int64, float64, int64, float64[:, ::1])",
    cache=True,
    nogil=True,
)
def block_noise(d, b, r0, c0, trimmed, min_pairs, out):  # pragma: no cover - compiled
    """Fill ``out`` (the shape of ``d``) with each block's ``_spread`` of its neighbour
    differences (the whole image's where a block has fewer than ``min_pairs``): blocks of ``b``
    pixels, the first starting ``r0``, ``c0`` pixels before the image (a crop of a larger one)."""
    h, w = d.shape
    vals = np.empty(2 * h * w)
    work = np.empty(2 * h * w)
    fallback = np.nan
    whole = False  # the whole image's value, taken when a block first needs it
    for a0 in range(-r0, h, b):
        for e0 in range(-c0, w, b):
            i, j = max(a0, 0), max(e0, 0)
            i1, j1 = min(a0 + b, h), min(e0 + b, w)
            m = _gather(d, i, i1, j, j1, w, vals)
            if m >= min_pairs:
                s = _spread(vals, m, work, trimmed)
            else:
                if not whole:
                    n = _gather(d, 0, h, 0, w, w, vals)
                    fallback = _spread(vals, n, work, trimmed) if n > 0 else np.nan
                    whole = True
                s = fallback
            for p in range(i, i1):
                for q in range(j, j1):
                    out[p, q] = s
