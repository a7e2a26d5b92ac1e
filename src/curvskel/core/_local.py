"""A per-point array that is NaN off a few points, stored as those points and their values (private).

A footprint's heights are measured on the points its search reached (a few
thousand of a million): kept as full-size float64 arrays, every candidate
measured held 24 MB. :class:`LocalValues` keeps the reached points and their
values; indexing by point gives what the full array gives, NaN elsewhere.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LocalValues"]


class LocalValues:
    """A per-point array of ``size`` points given on the sorted points ``index`` (NaN
    elsewhere), read like the full-size array.

    Integer indexing (a point, or an array of points) looks the points up;
    anything else (a mask, a slice, ``np.asarray``) reads the full-size array
    rebuilt for it.
    """

    __slots__ = ("size", "index", "values")

    def __init__(self, values, index, size: int, sign: float = 1.0):
        """``values`` (times ``sign``) on the sorted points ``index`` of ``size`` points."""
        self.size = int(size)
        self.index = np.asarray(index, dtype=np.int64)
        self.values = np.asarray(values, dtype=np.float64) * sign

    def signed(self, sign: float) -> LocalValues:
        """The same points with their values times ``sign``."""
        return LocalValues(self.values, self.index, self.size, sign)

    @property
    def shape(self) -> tuple[int]:
        return (self.size,)

    def __len__(self) -> int:
        return self.size

    def __array__(self, dtype=None, copy=None):
        out = np.full(self.size, np.nan)
        out[self.index] = self.values
        return out if dtype is None else out.astype(dtype)

    def __getitem__(self, key):
        k = np.asarray(key)
        if k.dtype.kind not in "iu":
            return np.asarray(self)[key]
        k = np.where(k < 0, k + self.size, k)
        if np.any((k < 0) | (k >= self.size)):
            raise IndexError(f"index out of bounds for a per-point array of {self.size} points")
        pos = np.minimum(np.searchsorted(self.index, k), max(self.index.size - 1, 0))
        found = self.index[pos] == k if self.index.size else np.zeros(k.shape, dtype=bool)
        out = np.where(found, self.values[pos] if self.index.size else np.nan, np.nan)
        return float(out) if out.ndim == 0 else out
