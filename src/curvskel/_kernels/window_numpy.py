"""The first run's window passes: :func:`.window._row_pass` and :func:`.window._column_pass` in numpy,
for a process whose numba cache does not hold them yet (:mod:`._first_run`).

The same running moments, not others: blocks of ``2 half + 1`` pixels, the
prefix and suffix statistics of each block by Chan et al.'s merge in the
kernel's order and with its arithmetic (``_merge``'s operations, term by term),
each window one block's suffix merged with the next one's prefix, and the
covariance's eigen-solver :func:`.knn_numpy.eig3_rows` (the kernel's, on
arrays). The kernels scan each image row (column) along the row; here one
scan step is taken for all rows (columns) at once, so each statistic sees the
same operations on the same values: the kernels' results, bit for bit
(``tests/core/test_window_numpy.py``), without the 13 CPU seconds numba takes
to compile the two passes.
"""

from __future__ import annotations

import numpy as np

from .knn_numpy import eig3_rows

__all__ = ["row_pass_numpy", "column_pass_numpy"]

#: Statistics per pixel: count, mean (3), centred second moments (xx, xy, xz, yy, yz, zz).
_NSTAT = 10


def _merge(x, y):
    """:func:`.window._merge` on stacks of statistics (``(..., 10)``)."""
    nx, ny = x[..., 0], y[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        n = nx + ny
        f = ny / n
        dx, dy, dz = y[..., 1] - x[..., 1], y[..., 2] - x[..., 2], y[..., 3] - x[..., 3]
        w = nx * f
        out = np.stack(
            [
                n,
                x[..., 1] + dx * f,
                x[..., 2] + dy * f,
                x[..., 3] + dz * f,
                x[..., 4] + y[..., 4] + dx * dx * w,
                x[..., 5] + y[..., 5] + dx * dy * w,
                x[..., 6] + y[..., 6] + dx * dz * w,
                x[..., 7] + y[..., 7] + dy * dy * w,
                x[..., 8] + y[..., 8] + dy * dz * w,
                x[..., 9] + y[..., 9] + dz * dz * w,
            ],
            axis=-1,
        )
    out = np.where((nx == 0.0)[..., None], y, out)
    return np.where((ny == 0.0)[..., None], x, out)


def _windows(stats, half):
    """The statistics of every window ``[i - half, i + half]`` (clipped) along axis 1 of ``stats``
    (``(m, length, 10)``), from the blocks' prefixes and suffixes, as the kernels take them."""
    length = stats.shape[1]
    block = 2 * half + 1
    pre, suf = np.empty_like(stats), np.empty_like(stats)
    for c in range(length):
        pre[:, c] = stats[:, c] if c % block == 0 else _merge(pre[:, c - 1], stats[:, c])
    for c in range(length - 1, -1, -1):
        suf[:, c] = (
            stats[:, c]
            if c % block == block - 1 or c == length - 1
            else _merge(stats[:, c], suf[:, c + 1])
        )
    at = np.arange(length)
    lo, hi = np.maximum(at - half, 0), np.minimum(at + half, length - 1)
    one = lo // block == hi // block
    out = np.empty_like(stats)
    first = one & (lo % block == 0)
    out[:, first] = pre[:, hi[first]]
    last = one & ~first
    out[:, last] = suf[:, lo[last]]
    out[:, ~one] = _merge(suf[:, lo[~one]], pre[:, hi[~one]])
    return out


def row_pass_numpy(points, valid, centre, h, w, half, out):
    """:func:`.window._row_pass` (the same arguments, the same ``out``) in numpy."""
    one = np.zeros((h * w, _NSTAT))
    one[:, 0] = valid
    ok = np.flatnonzero(valid)
    for a in range(3):
        one[ok, 1 + a] = points[ok, a] - centre[a]
    out[:] = _windows(one.reshape(h, w, _NSTAT), half).reshape(h * w, _NSTAT)


def column_pass_numpy(rows, valid, h, w, half, centre, evals, normals, counts, means):
    """:func:`.window._column_pass` (the same arguments, the same results) in numpy."""
    s = (
        _windows(rows.reshape(h, w, _NSTAT).transpose(1, 0, 2), half)
        .transpose(1, 0, 2)
        .reshape(h * w, _NSTAT)
    )
    counts[:] = 0
    evals[:] = np.nan
    normals[:] = np.nan
    ok = np.flatnonzero(valid)
    n = s[ok, 0]
    counts[ok] = n.astype(np.int64)
    if means.shape[0]:
        for a in range(3):
            means[ok, a] = s[ok, 1 + a] + centre[a]
    ok = ok[n >= 3.0]
    m = s[ok]
    n = m[:, 0]
    evals[ok], normals[ok] = eig3_rows(
        m[:, 4] / n, m[:, 5] / n, m[:, 6] / n, m[:, 7] / n, m[:, 8] / n, m[:, 9] / n
    )


def window_radii_numpy(points, valid, h, w, half, rows, out):
    """:func:`.window.window_radii` (the same arguments, ``out`` written): the largest squared
    distance to a valid pixel of the window (itself included), its square root; 0 for an invalid
    pixel. A maximum of the same squares, so the same number in any order."""
    rows = np.asarray(rows, dtype=np.int64)
    valid = np.asarray(valid, dtype=bool)
    r, c = np.divmod(rows, w)
    best = np.zeros(len(rows))
    for dr in range(-half, half + 1):
        for dc in range(-half, half + 1):
            rr, cc = r + dr, c + dc
            t = np.flatnonzero((rr >= 0) & (rr < h) & (cc >= 0) & (cc < w))
            j = rr[t] * w + cc[t]
            keep = valid[j]
            t, j = t[keep], j[keep]
            i = rows[t]
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            best[t] = np.maximum(best[t], dx * dx + dy * dy + dz * dz)
    out[rows] = np.where(valid[rows], np.sqrt(best), 0.0)
