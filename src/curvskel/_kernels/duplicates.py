"""Exact duplicate rows of a cloud, found by an open-addressing hash of their coordinates.

:func:`curvskel._validation.count_duplicates` counts them (the analysis warns of
repeated points): one compiled pass, no sorted copy of the cloud.
"""

from __future__ import annotations

import numba
import numpy as np

from . import compiling  # noqa: F401 - numba's compilations timed from the first


@numba.njit(cache=True)
def _duplicates(points, table):  # pragma: no cover - compiled
    """Rows equal to an earlier row, by an open-addressing hash of their coordinates
    (``table``: a power of two of at least twice the rows, filled with -1)."""
    n = points.shape[0]
    size = table.shape[0]
    value = np.empty(3)
    bits = value.view(np.uint64)
    count = 0
    for i in range(n):
        hsh = np.uint64(1469598103934665603)
        for k in range(3):
            value[k] = points[i, k] + 0.0  # -0.0 -> 0.0: one bit pattern per value
            hsh = (hsh ^ bits[k]) * np.uint64(1099511628211)
            hsh ^= hsh >> np.uint64(29)
        slot = np.int64(hsh & np.uint64(size - 1))
        while True:
            j = table[slot]
            if j < 0:
                table[slot] = i
                break
            if (
                points[j, 0] == points[i, 0]
                and points[j, 1] == points[i, 1]
                and points[j, 2] == points[i, 2]
            ):
                count += 1
                break
            slot = (slot + 1) & (size - 1)
    return count
