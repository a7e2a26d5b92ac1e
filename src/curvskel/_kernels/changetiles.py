"""The change gate's one pass over a fixed camera's frame (private).

Per pixel seen in both the frame and the reference, the displacement along the reference
normal, ``n . x - offset`` (what :meth:`curvskel.core.change.PixelReference.displacement`
computes at the kept pixels), and per square tile of the image the sums the gate's tests
read: of the displacement, of the pixels, of the absolute differences of horizontally and
vertically neighbouring displacements and of those pairs, and of the pixels seen in only
one of the two images (and in the frame only). One compiled signature; a test compares it with numpy.
"""

from __future__ import annotations

import numba
import numpy as np

#: The columns of :func:`tile_sums`'s ``sums`` (``NEW``: valid in the frame only, of the ``UNMATCHED``).
SUM, COUNT, ABS_DIFF, PAIRS, UNMATCHED, NEW = range(6)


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
        ti = i // tile
        for j in range(w):
            p = i * w + j
            tj = j // tile
            if frame_valid[p] != ref_valid[p]:
                sums[ti, tj, UNMATCHED] += 1.0
                if frame_valid[p]:
                    sums[ti, tj, NEW] += 1.0
            if frame_valid[p] and ref_valid[p]:
                d = (
                    points[p, 0] * normals[p, 0]
                    + points[p, 1] * normals[p, 1]
                    + points[p, 2] * normals[p, 2]
                    - offset[p]
                )
                disp[p] = d
                sums[ti, tj, SUM] += d
                sums[ti, tj, COUNT] += 1.0
                if j > 0 and not np.isnan(disp[p - 1]):
                    sums[ti, tj, ABS_DIFF] += abs(d - disp[p - 1])
                    sums[ti, tj, PAIRS] += 1.0
                if i > 0 and not np.isnan(disp[p - w]):
                    sums[ti, tj, ABS_DIFF] += abs(d - disp[p - w])
                    sums[ti, tj, PAIRS] += 1.0
            else:
                disp[p] = np.nan
