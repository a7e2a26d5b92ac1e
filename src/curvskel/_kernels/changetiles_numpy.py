"""The change gate's pass over a frame, :func:`.changetiles.tile_sums`, in numpy (private).

The same floats as the kernel (``tests/core/test_gate.py`` compares them with ``array_equal``):
the displacement is the same products and sums in the same order, and each tile's sums are
running sums over its pixels in row-major order, the horizontal difference before the
vertical one at each pixel. Here they run over the tiles at once, one pixel place of the
tile after another; a pixel that adds nothing in the kernel (not seen in both, no
neighbour) adds ``0.0`` here, which leaves the running sum as it is: it starts at ``+0.0``
and never becomes ``-0.0``, so ``s + 0.0`` is ``s``.

The reference of the kernel in the tests (``tile * tile`` numpy passes over the tiles: slow
for a frame's every tile, and not used by the gate).
"""

from __future__ import annotations

import numpy as np

from .changetiles import ABS_DIFF, COUNT, NEW, PAIRS, SUM, UNMATCHED

__all__ = ["tile_sums_numpy"]


def tile_sums_numpy(points, frame_valid, ref_valid, normals, offset, h, w, tile, disp, sums):
    """:func:`.changetiles.tile_sums`: ``disp`` and ``sums`` filled the same way."""
    both = frame_valid & ref_valid
    along = (
        points[:, 0] * normals[:, 0]
        + points[:, 1] * normals[:, 1]
        + points[:, 2] * normals[:, 2]
        - offset
    )
    disp[:] = np.where(both, along, np.nan)
    th, tw = sums.shape[:2]

    def padded(a, fill):
        out = np.full((th * tile, tw * tile), fill, dtype=a.dtype)
        out[:h, :w] = a.reshape(h, w)
        return out

    d, b = padded(disp, np.nan), padded(both, False)
    left, above = np.full_like(d, np.nan), np.full_like(d, np.nan)
    left[:, 1:], above[1:, :] = d[:, :-1], d[:-1, :]
    horizontal, vertical = b & ~np.isnan(left), b & ~np.isnan(above)
    with np.errstate(invalid="ignore"):
        terms = (
            np.where(b, d, 0.0),
            np.where(horizontal, np.abs(d - left), 0.0),
            np.where(vertical, np.abs(d - above), 0.0),
        )
    s, dh, dv = (t.reshape(th, tile, tw, tile) for t in terms)
    run, diff = np.zeros((th, tw)), np.zeros((th, tw))
    for di in range(tile):
        for dj in range(tile):
            run = run + s[:, di, :, dj]
            diff = (diff + dh[:, di, :, dj]) + dv[:, di, :, dj]

    def count(mask):
        return mask.reshape(th, tile, tw, tile).sum(axis=(1, 3), dtype=np.float64)

    sums[:, :, SUM], sums[:, :, ABS_DIFF] = run, diff
    sums[:, :, COUNT] = count(b)
    sums[:, :, PAIRS] = count(horizontal) + count(vertical)
    sums[:, :, UNMATCHED] = count(padded(frame_valid != ref_valid, False))
    sums[:, :, NEW] = count(padded(frame_valid & ~ref_valid, False))
