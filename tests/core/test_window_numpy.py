"""The first run's numpy window passes (``_kernels.window_numpy``) against the compiled kernels they
stand in for, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from curvskel._kernels import window as W
from curvskel._kernels.window_numpy import column_pass_numpy, row_pass_numpy


def _frame(h, w, seed, *, holes=0.0, offset=0.0):
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    z = (
        0.6
        + 0.01 * np.exp(-(((u - w / 2) ** 2 + (v - h / 2) ** 2) / (0.1 * w * w)))
        + rng.normal(0, 5e-4, (h, w))
    )
    pts = (
        np.stack([(u - w / 2) / 300 * z, (v - h / 2) / 300 * z, z], axis=-1).reshape(-1, 3) + offset
    )
    valid = rng.random(h * w) >= holes
    pts[~valid] = np.nan
    return np.ascontiguousarray(pts), valid


def _passes(row_pass, column_pass, pts, valid, h, w, half, with_means):
    n = h * w
    centre = pts[np.flatnonzero(valid)[0]].copy()
    rows = np.empty((n, 10))
    row_pass(pts, valid, centre, h, w, half, rows)
    evals, normals, counts = np.empty((n, 3)), np.empty((n, 3)), np.empty(n, dtype=np.int64)
    means = np.full((n if with_means else 0, 3), np.nan)
    column_pass(rows, valid, h, w, half, centre, evals, normals, counts, means)
    return rows, evals, normals, counts, means


@pytest.mark.parametrize(
    ("h", "w", "half"), [(40, 50, 4), (37, 61, 7), (24, 32, 12), (9, 70, 5), (20, 20, 20)]
)
@pytest.mark.parametrize(("holes", "offset"), [(0.0, 0.0), (0.3, 0.0), (0.9, 0.0), (0.1, 1e6)])
def test_the_numpy_passes_are_the_kernels_bit_for_bit(h, w, half, holes, offset):
    pts, valid = _frame(h, w, h * w + half, holes=holes, offset=offset)
    a = _passes(W._row_pass, W._column_pass, pts, valid, h, w, half, True)
    b = _passes(row_pass_numpy, column_pass_numpy, pts, valid, h, w, half, True)
    assert (a[3] >= 3).sum() > 0  # some windows have a PCA to compare
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y, equal_nan=True)


def test_the_windows_are_the_direct_covariance():
    """Independent of both: a window's covariance is the plain two-pass one of its valid pixels."""
    h, w, half = 30, 40, 4
    pts, valid = _frame(h, w, 2, holes=0.2)
    _, evals, _, counts, means = _passes(
        row_pass_numpy, column_pass_numpy, pts, valid, h, w, half, True
    )
    grid, ok = pts.reshape(h, w, 3), valid.reshape(h, w)
    for r, c in [(0, 0), (15, 20), (29, 39), (3, 37), (20, 2)]:
        win = grid[max(r - half, 0) : r + half + 1, max(c - half, 0) : c + half + 1][
            ok[max(r - half, 0) : r + half + 1, max(c - half, 0) : c + half + 1]
        ]
        i = r * w + c
        if not valid[i]:
            assert counts[i] == 0 and np.isnan(evals[i]).all()
            continue
        assert counts[i] == len(win)
        np.testing.assert_allclose(means[i], win.mean(axis=0), rtol=0, atol=1e-12)
        ref = np.linalg.eigvalsh(np.cov(win.T, bias=True))
        np.testing.assert_allclose(evals[i], ref, rtol=1e-9, atol=1e-18)
