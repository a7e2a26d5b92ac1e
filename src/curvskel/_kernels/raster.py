"""Binary rasters: the cells of 2-D points, the holes a closed raster encloses (private).

``scipy.ndimage.binary_fill_holes(binary_closing(raster, ones((3, 3)))) & ~closed``
in one compiled pass, the same cells (boolean operations, no rounding; a test
compares them on many rasters): ``scipy.ndimage`` costs 0.2-0.4 s to import
(it parses the docstrings of its 75 functions), a noticeable part of a
command's start, for one small raster per deformation.
"""

from __future__ import annotations

import numba
import numpy as np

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


@numba.njit(cache=True)
def closed_holes(raster):  # pragma: no cover - compiled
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
