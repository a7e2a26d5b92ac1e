"""The change gate's one pass over a fixed camera's frame (private).

Per pixel seen in both the frame and the reference, the displacement along the reference
normal, ``n . x - offset`` (what :meth:`curvskel.core.change.PixelReference.displacement`
computes at the kept pixels), and per square tile of the image the sums the gate's tests
read: of the displacement, of the pixels, of the absolute differences of horizontally and
vertically neighbouring displacements and of those pairs, and of the pixels seen in only
one of the two images (and in the frame only). One compiled signature; its numpy peer
(:func:`.changetiles_numpy.tile_sums_numpy`) gives the same floats (a test compares them with
``array_equal``).

*Order.* Each tile's sums are running sums over its pixels in row-major order, and at a pixel
the horizontal difference is added before the vertical one: that order fixes the floats. The
kernel keeps it while it walks the image row by row and, in each row, tile by tile: a tile's
running sums are carried in registers over its pixels of the row and stored between rows.
Adding to the array at every pixel, as the kernel did before, took 1.6-1.7 times as long
(2.0 against 1.3 ms on a 640 x 480 frame, 0.42 against 0.24 ms at 320 x 240).
"""

from __future__ import annotations

import numba
import numpy as np

#: The columns of :func:`tile_sums`'s ``sums`` (``NEW``: valid in the frame only, of the ``UNMATCHED``).
SUM, COUNT, ABS_DIFF, PAIRS, UNMATCHED, NEW = range(6)


@numba.njit(cache=True, inline="always", nogil=True)
def _along(points, normals, offset, p):  # pragma: no cover - compiled
    """Pixel ``p``'s displacement along the reference normal, ``n . x - offset``."""
    return (
        points[p, 0] * normals[p, 0]
        + points[p, 1] * normals[p, 1]
        + points[p, 2] * normals[p, 2]
        - offset[p]
    )


@numba.njit(
    "void(float64[:, ::1], boolean[::1], boolean[::1], float64[:, ::1], float64[::1], int64, int64, int64, "
    "float64[::1], float64[:, :, ::1])",
    cache=True,
    nogil=True,
)
def tile_sums(
    points, frame_valid, ref_valid, normals, offset, h, w, tile, disp, sums
):  # pragma: no cover
    """Fill ``disp`` (P,) with the displacement (NaN where not seen in both) and ``sums``
    (ceil(h / tile), ceil(w / tile), 6) with the tiles' sums (columns ``SUM`` ... ``NEW``)."""
    sums[:] = 0.0
    for i in range(h):
        row, ti = i * w, i // tile
        for tj in range(sums.shape[1]):
            j0 = tj * tile
            s, a = sums[ti, tj, SUM], sums[ti, tj, ABS_DIFF]
            n = pairs = unmatched = new = 0
            prev = disp[row + j0 - 1] if j0 > 0 else np.nan
            for p in range(row + j0, row + min(w, j0 + tile)):
                fv, rv = frame_valid[p], ref_valid[p]
                if fv and rv:
                    d = _along(points, normals, offset, p)
                    disp[p] = d
                    s += d
                    n += 1
                    if not np.isnan(prev):
                        a += abs(d - prev)
                        pairs += 1
                    if i > 0:
                        up = disp[p - w]
                        if not np.isnan(up):
                            a += abs(d - up)
                            pairs += 1
                    prev = d
                else:
                    disp[p] = np.nan
                    prev = np.nan
                    if fv != rv:
                        unmatched += 1
                        if fv:
                            new += 1
            sums[ti, tj, SUM], sums[ti, tj, ABS_DIFF] = s, a
            sums[ti, tj, COUNT] += n
            sums[ti, tj, PAIRS] += pairs
            sums[ti, tj, UNMATCHED] += unmatched
            sums[ti, tj, NEW] += new
