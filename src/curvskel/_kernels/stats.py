"""Exact statistics of point arrays, faster than numpy's generic reductions (private).

Medians without numpy's partitioned copy; column bounds and means in one pass.
"""

from __future__ import annotations

import numba
import numpy as np

#: The robust standard deviation of normal data is this many median absolute deviations
#: (1 / Phi^-1(3/4), to four places): the one factor every robust noise estimate uses.
MAD_TO_SIGMA = 1.4826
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


def _range(values):
    """Minimum and maximum of ``values``; NaN, NaN if any is not finite (numpy's SIMD reductions:
    a NaN or an infinity shows in one of them, and a compiled loop that checks every value
    for finiteness cannot be vectorised — 4 times slower on the edge lengths of a frame)."""
    lo, hi = float(values.min()), float(values.max())
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return np.nan, np.nan
    return lo, hi


@numba.njit(cache=True)
def _next_up(values, x, k):  # pragma: no cover - compiled
    """The ``k + 1``-th smallest of ``values`` given that ``x`` is the ``k``-th (0-based)."""
    at_most = 0
    above = np.inf
    for v in values:  # branch-free: half the values fall on either side
        le = v <= x
        at_most += le
        above = min(above, np.inf if le else v)
    return x if at_most > k + 1 else above


def _select(values, k, lo, hi):
    """The ``k``-th smallest (0-based) of finite ``values`` (range ``lo``..``hi``), exactly,
    without copying them all: histogram the values over their range, keep the bin holding
    the ``k``-th, repeat on it until it is small enough to sort (each round narrows the range
    ``_SELECT_BINS`` times)."""
    cur = values
    while cur.size > _SELECT_SORT:
        if lo == hi:
            return lo
        cur, k = _narrow(cur, k, lo, hi)
        lo, hi = _range(cur)
    return float(np.partition(cur, k)[k])  # a copy of the small bin (never of `values` itself)


def order_statistic(values, k: int) -> float:
    """The ``k``-th smallest (0-based) of finite ``values`` of any float dtype, exactly, without
    converting or copying them (float32 edge lengths stay float32); NaN if any is not finite."""
    values = np.ascontiguousarray(values).reshape(-1)
    lo, hi = _range(values)
    if not np.isfinite(lo):
        return float("nan")
    return _select(values, k, lo, hi)


def median(values) -> float:
    """``np.median(values)``, exactly: without its partitioned copy of large arrays (a
    million-point octree graph's edge lengths are 130 MB), 2-4 times faster at every size."""
    values = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    m = values.size
    if m == 0:
        return float("nan")
    lo, hi = _range(values)
    if not np.isfinite(lo):
        return float(np.median(values))  # NaN in, NaN out, as numpy
    if m % 2:
        return _select(values, m // 2, lo, hi)
    lower = _select(values, m // 2 - 1, lo, hi)
    return (lower + float(_next_up(values, lower, m // 2 - 1))) / 2


@numba.njit(cache=True)
def bounds(points):  # pragma: no cover - compiled
    """Column minima and maxima of a 2-D array in one pass (numpy's ``min(axis=0)`` on an
    (N, 3) array walks it column by column, ~10 times slower)."""
    lo = points[0].copy()
    hi = points[0].copy()
    for i in range(1, points.shape[0]):
        for j in range(points.shape[1]):
            v = points[i, j]
            if v < lo[j]:
                lo[j] = v
            elif v > hi[j]:
                hi[j] = v
    return lo, hi


@numba.njit(cache=True)
def column_mean(points):  # pragma: no cover - compiled
    """``points.mean(axis=0)`` of a C-contiguous 2-D array, bit for bit (numpy sums an axis-0
    reduction row after row, as here), in one pass instead of numpy's strided column walks."""
    acc = np.zeros(points.shape[1])
    for i in range(points.shape[0]):
        for j in range(points.shape[1]):
            acc[j] += points[i, j]
    return acc / points.shape[0]


def pca_plane(pts):
    """Centroid, normal and in-plane axes (largest spread first) of ``pts``.

    From the eigenvectors of the centred 3 x 3 scatter matrix (one pass over
    the points, where an SVD of the N x 3 matrix costs several); axis signs
    are fixed so that each axis's largest component is positive.
    """
    origin = column_mean(pts)
    d = pts - origin
    _, vecs = np.linalg.eigh(d.T @ d)
    axes = vecs[:, ::-1].T.copy()  # rows: largest, middle, smallest spread
    axes *= np.where(axes[np.arange(3), np.abs(axes).argmax(axis=1)] < 0, -1.0, 1.0)[:, None]
    return origin, axes[2], axes[:2]


def otsu_threshold(counts, centers) -> float:
    """Otsu's threshold of a histogram: the bin centre whose split maximises the
    between-class variance, its bin in the lower class.

    scikit-image's ``threshold_otsu(hist=(counts, centers))``, operation for
    operation (empty end bins trimmed, counts as float32, the first maximum on
    ties), so the value is the same bit for bit (a test compares them on many
    histograms); here so that the common path does not import ``skimage.filters``
    (0.2 s of a command's start: it loads ``scipy.ndimage``).
    """
    counts = np.asarray(counts)
    centers = np.asarray(centers)
    if counts[0] == 0 or counts[-1] == 0:
        occupied = counts > 0
        start = np.argmax(occupied)
        end = occupied.size - np.argmax(occupied[::-1])
        counts, centers = counts[start:end], centers[start:end]
    counts = counts.astype(np.float32, copy=False)
    weight1 = np.cumsum(counts)
    weight2 = np.cumsum(counts[::-1])[::-1]
    mean1 = np.cumsum(counts * centers) / weight1
    mean2 = (np.cumsum((counts * centers)[::-1]) / weight2[::-1])[::-1]
    variance12 = weight1[:-1] * weight2[1:] * (mean1[:-1] - mean2[1:]) ** 2
    return centers[np.argmax(variance12)]


def otsu_threshold_values(values, bins: int = 256) -> float:
    """``skimage.filters.threshold_otsu(values, nbins=bins)`` of a 1-D float array, bit for bit:
    one value if they are all equal (the smallest where they differ by round-off only, too
    little for ``bins`` distinct bin edges, which skimage refuses), else :func:`otsu_threshold` of ``bins`` equal bins over
    [min, max] and their centres (as ``skimage.exposure.histogram`` bins float data)."""
    values = np.asarray(values).reshape(-1)
    lo, hi = float(values.min()), float(values.max())
    if hi - lo <= bins * np.finfo(np.float64).eps * max(abs(lo), abs(hi)):
        # equal, or equal but for round-off: no room for distinct bin edges (numpy refuses them)
        return values[0] if np.all(values == values[0]) else values.min()
    counts, edges = np.histogram(values, bins=bins, range=None)
    return otsu_threshold(counts, (edges[:-1] + edges[1:]) / 2.0)
