"""Square-window neighbourhoods of organized clouds without neighbour lists.

The covariance of every ``w x w`` pixel window comes from running moment
statistics in O(1) per pixel, whatever ``w``: each image row is cut into
blocks of ``w`` pixels, and inside every block the prefix and suffix
statistics (count, mean, centred second moments) are accumulated with
Welford's update; any window of ``w`` consecutive pixels is then one suffix
merged with the next block's prefix (the van Herk / Gil-Werman trick, here for
moments instead of a minimum). The same is done down the columns on the row
results. Merging uses Chan et al.'s pairwise formula, so every statistic stays
centred on its own mean: no sum of squared coordinates is ever formed and
nothing cancels, which is what keeps the result equal to the direct two-pass
computation to float64 round-off.

References
----------
.. [1] Chan, T. F., Golub, G. H., LeVeque, R. J.: Updating formulae and a
   pairwise algorithm for computing sample variances. COMPSTAT 1982, 30-41.
   :doi:`10.1007/978-3-642-51461-6_3`
.. [2] van Herk, M.: A fast algorithm for local minimum and maximum filters on
   rectangular and octagonal kernels. Pattern Recognition Letters 13 (1992),
   517-521. :doi:`10.1016/0167-8655(92)90069-C`
"""

from __future__ import annotations

import numba
import numpy as np

from ._first_run import use_peer
from .edgelength import squared_distance
from .eigen import NO_MOMENTS, add_centred, eig3_moments
from .window_numpy import column_pass_numpy, row_pass_numpy

#: Statistics per pixel: count, mean (3), centred second moments (xx, xy, xz, yy, yz, zz).
_NSTAT = 10
#: Columns per parallel task of the vertical pass: each row of a task reads this many pixels'
#: statistics in one run (640 x 480 frame, 25 x 25 window, same session: 16 columns 16.2-17.6 ms,
#: 32 13.0-13.5 ms, 64 12.7 ms; 32 keeps 10 tasks on a 320-pixel-wide decimated frame).
_COLUMN_CHUNK = 32
#: Windows up to this side are read pixel by pixel (two centred passes), which
#: beats the running moments while a window holds fewer than ~60 pixels
#: (measured on a 640 x 480 frame: 5 x 5 direct 13.5 ms, running 22.6 ms; equal near 9 x 9).
DIRECT_WINDOW = 7


@numba.njit(cache=True, inline="always")
def _merge(x, y, out):  # pragma: no cover - compiled
    """Statistics of the union of two disjoint point sets (Chan et al.); ``out`` may alias ``x`` or ``y``."""
    nx = x[0]
    ny = y[0]
    if ny == 0.0:
        for k in range(_NSTAT):
            out[k] = x[k]
        return
    if nx == 0.0:
        for k in range(_NSTAT):
            out[k] = y[k]
        return
    n = nx + ny
    f = ny / n
    dx = y[1] - x[1]
    dy = y[2] - x[2]
    dz = y[3] - x[3]
    w = nx * f
    m0 = x[1] + dx * f
    m1 = x[2] + dy * f
    m2 = x[3] + dz * f
    s0 = x[4] + y[4] + dx * dx * w
    s1 = x[5] + y[5] + dx * dy * w
    s2 = x[6] + y[6] + dx * dz * w
    s3 = x[7] + y[7] + dy * dy * w
    s4 = x[8] + y[8] + dy * dz * w
    s5 = x[9] + y[9] + dz * dz * w
    out[0] = n
    out[1] = m0
    out[2] = m1
    out[3] = m2
    out[4] = s0
    out[5] = s1
    out[6] = s2
    out[7] = s3
    out[8] = s4
    out[9] = s5


@numba.njit(cache=True, inline="always")
def _clear(evals, normals, counts, i):  # pragma: no cover - compiled
    """Row ``i`` empty: no neighbours, NaN eigenvalues and normal (until computed)."""
    counts[i] = 0
    for k in range(3):
        evals[i, k] = np.nan
        normals[i, k] = np.nan


@numba.njit(cache=True, inline="always")
def _window_of(pre, suf, lo, hi, block, out):  # pragma: no cover - compiled
    """Statistics of elements lo..hi (at most one block long) from the block prefixes and suffixes."""
    if lo // block == hi // block:
        # inside one block: it starts the block (a prefix) or was clipped at
        # the image edge, where it ends the last block (a suffix)
        if lo % block == 0:
            for k in range(_NSTAT):
                out[k] = pre[hi, k]
        else:
            for k in range(_NSTAT):
                out[k] = suf[lo, k]
    else:
        _merge(suf[lo], pre[hi], out)


@numba.njit(cache=True, inline="always")
def _point(points, valid, centre, i, out):  # pragma: no cover - compiled
    """Statistics of the single pixel ``i`` (empty if invalid), coordinates relative to ``centre``."""
    for k in range(_NSTAT):
        out[k] = 0.0
    if valid[i]:
        out[0] = 1.0
        out[1] = points[i, 0] - centre[0]
        out[2] = points[i, 1] - centre[1]
        out[3] = points[i, 2] - centre[2]


@numba.njit(cache=True)
def _row_pass_task(r, points, valid, centre, h, w, half, out):  # pragma: no cover - compiled
    """One index ``r`` of :func:`_row_pass`'s parallel loop."""
    block = 2 * half + 1
    pre = np.zeros((w, _NSTAT))
    suf = np.zeros((w, _NSTAT))
    one = np.zeros(_NSTAT)
    for c in range(w):
        _point(points, valid, centre, r * w + c, one)
        if c % block == 0:
            pre[c, :] = one
        else:
            _merge(pre[c - 1], one, pre[c])
    for c in range(w - 1, -1, -1):
        _point(points, valid, centre, r * w + c, one)
        if c % block == block - 1 or c == w - 1:
            suf[c, :] = one
        else:
            _merge(one, suf[c + 1], suf[c])
    for c in range(w):
        _window_of(pre, suf, max(c - half, 0), min(c + half, w - 1), block, out[r * w + c])


@numba.njit(parallel=True, cache=True)
def _row_pass(points, valid, centre, h, w, half, out):  # pragma: no cover - compiled
    for r in numba.prange(h):  # the body compiled once: see compiling.py
        _row_pass_task(np.int64(r), points, valid, centre, h, w, half, out)


@numba.njit(cache=True)
def _column_pass_task(
    chunk, rows, valid, h, w, half, centre, evals, normals, counts, means
):  # pragma: no cover - compiled
    """One index ``chunk`` of :func:`_column_pass`'s parallel loop."""
    block = 2 * half + 1
    c0 = chunk * _COLUMN_CHUNK
    m = min(w, c0 + _COLUMN_CHUNK) - c0
    # (row, column, statistic): the inner loops run along image rows
    pre = np.zeros((h, m, _NSTAT))
    suf = np.zeros((h, m, _NSTAT))
    s = np.zeros(_NSTAT)
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for r in range(h):
        for j in range(m):
            if r % block == 0:
                pre[r, j, :] = rows[r * w + c0 + j]
            else:
                _merge(pre[r - 1, j], rows[r * w + c0 + j], pre[r, j])
    for r in range(h - 1, -1, -1):
        for j in range(m):
            if r % block == block - 1 or r == h - 1:
                suf[r, j, :] = rows[r * w + c0 + j]
            else:
                _merge(rows[r * w + c0 + j], suf[r + 1, j], suf[r, j])
    for r in range(h):
        lo = max(r - half, 0)
        hi = min(r + half, h - 1)
        for j in range(m):
            i = r * w + c0 + j
            _clear(evals, normals, counts, i)
            if not valid[i]:
                continue
            _window_of(pre[:, j], suf[:, j], lo, hi, block, s)
            n = s[0]
            counts[i] = int(n)
            if means.shape[0]:
                for k in range(3):
                    means[i, k] = s[1 + k] + centre[k]
            if n < 3.0:
                continue
            eig3_moments(s[4], s[5], s[6], s[7], s[8], s[9], n, a, v, evals, normals, i)


@numba.njit(parallel=True, cache=True)
def _column_pass(
    rows, valid, h, w, half, centre, evals, normals, counts, means
):  # pragma: no cover - compiled
    n_chunks = (w + _COLUMN_CHUNK - 1) // _COLUMN_CHUNK
    for chunk in numba.prange(n_chunks):  # the body compiled once: see compiling.py
        _column_pass_task(
            np.int64(chunk), rows, valid, h, w, half, centre, evals, normals, counts, means
        )


def window_pca(points, valid, shape, window, *, means=False):
    """Eigenvalues, smallest-eigenvalue eigenvectors, sizes and (with ``means``;
    else an empty (0, 3) array) centroids of every pixel's window.

    Running moments for windows wider than ``DIRECT_WINDOW``, direct
    two-pass sums below; both are the centred float64 computation.

    ``points`` (H*W, 3) float64, ``valid`` (H*W,) bool, ``window`` odd. Rows of
    invalid pixels are left NaN; the eigenvectors are not yet oriented.
    """
    h, w = shape
    n = h * w
    # every row is written by the kernels (NaN where invalid or degenerate)
    evals = np.empty((n, 3))
    normals = np.empty((n, 3))
    counts = np.empty(n, dtype=np.int64)
    centroids = np.full((n if means else 0, 3), np.nan)
    if not valid.any():
        evals[:] = normals[:] = np.nan
        counts[:] = 0
    elif window <= DIRECT_WINDOW and not means:
        _direct_pass(points, valid, h, w, window // 2, evals, normals, counts)
    else:
        # One shift for the whole frame keeps the running statistics in metres of
        # the scene, not of a survey datum (coordinates of 1e6 m); the covariance
        # does not depend on it.
        centre = points[np.flatnonzero(valid)[0]].copy()
        rows = np.empty((n, _NSTAT))
        # a first run whose numba cache lacks a pass may run its numpy peer, the same pass (_first_run)
        row_pass = row_pass_numpy if use_peer(_row_pass, n) else _row_pass
        row_pass(points, valid, centre, h, w, window // 2, rows)
        column_pass = column_pass_numpy if use_peer(_column_pass, n) else _column_pass
        column_pass(rows, valid, h, w, window // 2, centre, evals, normals, counts, centroids)
    return evals, normals, counts, centroids


@numba.njit(cache=True)
def window_counts(valid, h, w, half, counts):  # pragma: no cover - compiled
    """Valid pixels in each valid pixel's window, from an integral image (exact integers)."""
    integral = np.zeros((h + 1, w + 1), dtype=np.int64)
    for r in range(h):
        run = 0
        for c in range(w):
            run += valid[r * w + c]
            integral[r + 1, c + 1] = integral[r, c + 1] + run
    for r in range(h):
        r0 = max(0, r - half)
        r1 = min(h, r + half + 1)
        for c in range(w):
            i = r * w + c
            if not valid[i]:
                continue
            c0 = max(0, c - half)
            c1 = min(w, c + half + 1)
            counts[i] = integral[r1, c1] - integral[r0, c1] - integral[r1, c0] + integral[r0, c0]


@numba.njit(cache=True)
def window_fill(valid, h, w, half, indptr, out):  # pragma: no cover - compiled
    """Each valid pixel's valid pixels of its window, row-major, into ``out`` at ``indptr``
    (the lists of a window ``Neighborhoods``, built on demand)."""
    for r in range(h):
        for c in range(w):
            i = r * w + c
            if not valid[i]:
                continue
            p = indptr[i]
            for rr in range(max(0, r - half), min(h, r + half + 1)):
                for cc in range(max(0, c - half), min(w, c + half + 1)):
                    j = rr * w + cc
                    if valid[j]:
                        out[p] = j
                        p += 1


@numba.njit(parallel=True, cache=True)
def window_radii(points, valid, h, w, half, rows, out):  # pragma: no cover - compiled
    """Distance from each listed pixel to the farthest valid pixel of its window."""
    for t in numba.prange(rows.shape[0]):
        i = rows[t]
        if not valid[i]:
            out[i] = 0.0
            continue
        r, c = i // w, i % w
        best = 0.0
        for rr in range(max(0, r - half), min(h, r + half + 1)):
            for cc in range(max(0, c - half), min(w, c + half + 1)):
                j = rr * w + cc
                if valid[j]:
                    best = max(best, squared_distance(points, j, i))
        out[i] = np.sqrt(best)


@numba.njit(cache=True)
def window_knn(points, valid, h, w, centres, k, half, nn, dist):  # pragma: no cover - compiled
    """The ``k`` nearest valid pixels (itself included) to each centre within its
    ``(2 half + 1)^2`` window; rows with fewer valid pixels are padded with -1 / inf."""
    for t in range(centres.shape[0]):
        i = centres[t]
        r, c = i // w, i % w
        for q in range(k):
            nn[t, q] = -1
            dist[t, q] = np.inf
        for rr in range(max(0, r - half), min(h, r + half + 1)):
            for cc in range(max(0, c - half), min(w, c + half + 1)):
                j = rr * w + cc
                if not valid[j]:
                    continue
                dx = points[j, 0] - points[i, 0]
                dy = points[j, 1] - points[i, 1]
                dz = points[j, 2] - points[i, 2]
                d = dx * dx + dy * dy + dz * dz
                if d >= dist[t, k - 1]:
                    continue
                q = k - 1  # insertion into the sorted k-buffer
                while q > 0 and dist[t, q - 1] > d:
                    dist[t, q] = dist[t, q - 1]
                    nn[t, q] = nn[t, q - 1]
                    q -= 1
                dist[t, q] = d
                nn[t, q] = j
        for q in range(k):
            dist[t, q] = np.sqrt(dist[t, q])


@numba.njit(cache=True)
def _direct_pass_task(
    r, points, valid, h, w, half, evals, normals, counts
):  # pragma: no cover - compiled
    """One index ``r`` of :func:`_direct_pass`'s parallel loop."""
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    r0, r1 = max(0, r - half), min(h, r + half + 1)
    for c in range(w):
        i = r * w + c
        _clear(evals, normals, counts, i)
        if not valid[i]:
            continue
        c0, c1 = max(0, c - half), min(w, c + half + 1)
        m = 0
        mx = my = mz = 0.0
        for rr in range(r0, r1):
            for cc in range(c0, c1):
                j = rr * w + cc
                if valid[j]:
                    m += 1
                    mx += points[j, 0]
                    my += points[j, 1]
                    mz += points[j, 2]
        counts[i] = m
        if m < 3:
            continue
        mx /= m
        my /= m
        mz /= m
        s = NO_MOMENTS
        for rr in range(r0, r1):
            for cc in range(c0, c1):
                j = rr * w + cc
                if valid[j]:
                    s = add_centred(s, points, j, mx, my, mz)
        eig3_moments(s[0], s[1], s[2], s[3], s[4], s[5], m, a, v, evals, normals, i)


@numba.njit(parallel=True, cache=True)
def _direct_pass(points, valid, h, w, half, evals, normals, counts):  # pragma: no cover - compiled
    """Small windows: each pixel's window read directly, centred in two passes."""
    for r in numba.prange(h):  # the body compiled once: see compiling.py
        _direct_pass_task(np.int64(r), points, valid, h, w, half, evals, normals, counts)


@numba.njit(cache=True, inline="always")
def _step(points, valid, i, j, k, out):  # pragma: no cover - compiled
    """The shorter of the one-sided grid steps from pixel i to its valid neighbours j and k."""
    best = np.inf
    for q in (j, k):
        if q < 0 or not valid[q]:
            continue
        dx = points[q, 0] - points[i, 0]
        dy = points[q, 1] - points[i, 1]
        dz = points[q, 2] - points[i, 2]
        d = dx * dx + dy * dy + dz * dz
        if d < best:
            best = d
            out[0], out[1], out[2] = dx, dy, dz
    return best < np.inf


@numba.njit(cache=True)
def pixel_areas(points, valid, h, w, rows, normals, out):  # pragma: no cover - compiled
    """Surface area of each listed pixel: |du x dv| of its grid steps, or its component
    along the pixel's normal when ``normals`` has rows (NaN without steps)."""
    for t in range(rows.shape[0]):
        i = rows[t]
        r, c = i // w, i % w
        du = np.empty(3)
        dv = np.empty(3)
        ok_u = _step(points, valid, i, i - 1 if c > 0 else -1, i + 1 if c < w - 1 else -1, du)
        ok_v = _step(points, valid, i, i - w if r > 0 else -1, i + w if r < h - 1 else -1, dv)
        if not (valid[i] and ok_u and ok_v):
            out[i] = np.nan
            continue
        x = du[1] * dv[2] - du[2] * dv[1]
        y = du[2] * dv[0] - du[0] * dv[2]
        z = du[0] * dv[1] - du[1] * dv[0]
        if normals.shape[0] and np.isfinite(normals[i, 0]):
            out[i] = abs(x * normals[i, 0] + y * normals[i, 1] + z * normals[i, 2])
        else:
            out[i] = np.sqrt(x * x + y * y + z * z)
