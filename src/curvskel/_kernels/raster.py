"""Binary rasters: the cells of 2-D points, the holes a closed raster encloses, the points that
fall in them (private).

``scipy.ndimage.binary_fill_holes(binary_closing(raster, ones((3, 3)))) & ~closed``
in one compiled pass, the same cells (boolean operations, no rounding; a test
compares them on many rasters): ``scipy.ndimage`` costs 0.2-0.4 s to import
(it parses the docstrings of its 75 functions), a noticeable part of a
command's start, for one small raster per deformation.
"""

from __future__ import annotations

import numba
import numpy as np

from ._first_run import use_peer
from .raster_numpy import closed_holes_numpy
from .stats import bounds


def raster_cells(uv, cell):
    """The cell of each row of ``uv`` at ``cell`` (two cells of margin) and the raster's shape.

    Returns
    -------
    lo : (2,) ndarray of float64
        The column minima (the origin of cell 0).
    ij : (N, 2) ndarray of int64
        ``floor((uv - lo) / cell) + 2``.
    shape : tuple of int
        ``ij.max(axis=0) + 3``, taken from the column maxima of ``uv``:
        ``floor((u - lo) / cell)`` never falls as ``u`` rises (each correctly
        rounded step is monotone), so no second pass over ``ij`` (and no
        integer specialisation of the bounds kernel to load at start-up).
    """
    lo, hi = bounds(uv)
    ij = np.floor((uv - lo) / cell).astype(np.int64) + 2
    return lo, ij, tuple(int(m) for m in np.floor((hi - lo) / cell).astype(np.int64) + 5)


def closed_holes(raster):
    """The closed raster and its holes (:func:`_closed_holes`; on a first run whose numba cache
    lacks it, its numpy peer: :mod:`._first_run`)."""
    peer = use_peer(_closed_holes, int(np.size(raster)))
    return (closed_holes_numpy if peer else _closed_holes)(raster)


@numba.njit(cache=True)
def _closed_holes(raster):  # pragma: no cover - compiled
    """The closed raster and its holes.

    The closing is a dilation then an erosion by the 3 x 3 square with the
    outside of the array False (ndimage's ``border_value=0``: a cell on the
    array's edge never survives the erosion). A hole is a False cell of the
    closed raster that no path of False cells, 4-connected (ndimage's default
    structure in ``binary_fill_holes``), joins to the array's edge.

    Returns
    -------
    closed, holes : (H, W) ndarray of bool
    """
    h, w = raster.shape
    if h * w >= 2**31:
        raise ValueError("closed_holes: a raster of at most 2**31 - 1 cells")
    grown = np.zeros((h, w), dtype=np.bool_)
    for i in range(h):
        for j in range(w):
            if raster[i, j]:
                for a in range(max(i - 1, 0), min(i + 2, h)):
                    for b in range(max(j - 1, 0), min(j + 2, w)):
                        grown[a, b] = True
    closed = np.zeros((h, w), dtype=np.bool_)
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            keep = True
            for a in range(i - 1, i + 2):
                for b in range(j - 1, j + 2):
                    keep &= grown[a, b]
            closed[i, j] = keep
    # flood the False cells from the edge; each cell is pushed at most once
    outside = np.zeros((h, w), dtype=np.bool_)
    stack = np.empty(h * w, dtype=np.int32)  # a cell index (4 bytes a cell at most)
    top = 0
    for i in range(h):
        for j in range(w):
            if (i == 0 or j == 0 or i == h - 1 or j == w - 1) and not closed[i, j]:
                outside[i, j] = True
                stack[top] = i * w + j
                top += 1
    while top > 0:
        top -= 1
        i, j = divmod(stack[top], w)
        for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
            if 0 <= a < h and 0 <= b < w and not closed[a, b] and not outside[a, b]:
                outside[a, b] = True
                stack[top] = a * w + b
                top += 1
    holes = np.zeros((h, w), dtype=np.bool_)
    for i in range(h):
        for j in range(w):
            holes[i, j] = not closed[i, j] and not outside[i, j]
    return closed, holes


@numba.njit(cache=True)
def _mark_holes(
    pts, keep, box_lo, box_hi, origin, axes, uv_lo, cell, h_lo, h_hi, holes, out
):  # pragma: no cover
    """``out[i] = True`` for the ``keep`` points that fall in a hole cell of the raster.

    A point of the axis-aligned box [box_lo, box_hi] (a cheap prefilter) is
    projected on the raster's plane (``axes``: its two in-plane axes and its
    normal, through ``origin``); it is in a hole when its cell (``cell`` wide,
    from ``uv_lo``, offset 2 as the raster) is a hole and its height lies in
    [h_lo, h_hi].
    """
    ni, nj = holes.shape
    for i in range(pts.shape[0]):
        if not (
            keep[i]
            and box_lo[0] <= pts[i, 0] <= box_hi[0]
            and box_lo[1] <= pts[i, 1] <= box_hi[1]
            and box_lo[2] <= pts[i, 2] <= box_hi[2]
        ):
            continue
        rx, ry, rz = pts[i, 0] - origin[0], pts[i, 1] - origin[1], pts[i, 2] - origin[2]
        hc = rx * axes[2, 0] + ry * axes[2, 1] + rz * axes[2, 2]
        if hc < h_lo or hc > h_hi:
            continue
        ci = np.floor((rx * axes[0, 0] + ry * axes[0, 1] + rz * axes[0, 2] - uv_lo[0]) / cell) + 2
        cj = np.floor((rx * axes[1, 0] + ry * axes[1, 1] + rz * axes[1, 2] - uv_lo[1]) / cell) + 2
        if 0 <= ci < ni and 0 <= cj < nj and holes[int(ci), int(cj)]:
            out[i] = True
