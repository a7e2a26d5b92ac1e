"""The first run's curvature from the eigenvalues: :func:`.eigen._finish` in numpy, for a process
whose numba cache does not hold it yet (:mod:`._first_run`).

Element by element the kernel's expressions in its order (``e0 / (e0 + e1 + e2)``, the
orientation's dot product summed x, y, z), the same test of a degenerate row (fewer than 3
points, or a middle eigenvalue at most ``COLLINEAR_RTOL`` of the largest; NaN eigenvalues fail it
as in the kernel), the same flips: the same bits (``tests/core/test_first_run_peers.py``).
"""

from __future__ import annotations

import numpy as np

from .eigen import COLLINEAR_RTOL

__all__ = ["finish_numpy"]


def finish_numpy(points, sizes, evals, normals, target, towards, curvature):
    """:func:`.eigen._finish` (the same arguments, the same arrays written, the same count)."""
    e0, e1, e2 = evals[:, 0], evals[:, 1], evals[:, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = (sizes >= 3) & (e1 > COLLINEAR_RTOL * e2)
        curvature[ok] = e0[ok] / (e0[ok] + e1[ok] + e2[ok])
    n = normals[ok]
    if towards:
        p = points[ok]
        dot = (
            n[:, 0] * (target[0] - p[:, 0])
            + n[:, 1] * (target[1] - p[:, 1])
            + n[:, 2] * (target[2] - p[:, 2])
        )
    else:
        dot = n[:, 0] * target[0] + n[:, 1] * target[1] + n[:, 2] * target[2]
    rows = np.flatnonzero(ok)
    flip = rows[dot < 0]
    normals[flip] = -normals[flip]
    curvature[~ok] = np.nan
    normals[~ok] = np.nan
    return int(np.count_nonzero(~ok & (sizes > 0)))
