"""Occluders of a fixed camera's frame: patches nearer than the reference whose border is a depth
jump (moved out of :mod:`curvskel.core.change`, whose :meth:`~curvskel.core.change.PixelReference.change`
uses it)."""

from __future__ import annotations

import numpy as np

from ._frame import neighbour_slices

__all__ = ["occluders"]


def occluders(near, both, graph, shape, detached_share):
    """The ``near`` patches (8-connected) whose border pairs with the compared pixels around
    them are depth jumps in the frame's pixel graph (at least ``detached_share`` of them): occluders."""
    from scipy import ndimage

    h, w = shape
    labels, n = ndimage.label(near.reshape(h, w), structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return np.zeros(h * w, dtype=bool), 0
    labels = labels.reshape(-1)
    rows = np.repeat(np.arange(h * w, dtype=np.int64), np.diff(graph.indptr))
    # Sorted: rows in order, indices sorted in each
    keys = rows * (h * w) + graph.indices.astype(np.int64)
    border = np.zeros(n + 1)
    attached = np.zeros(n + 1)
    idx = np.arange(h * w).reshape(h, w)
    outside = both & ~near
    # the counts are sums of ones: exact in any order of the neighbours
    for here, there in neighbour_slices(h, w):
        a, b = idx[here].ravel(), idx[there].ravel()
        sel = near[a] & outside[b]
        a, b = a[sel], b[sel]
        if a.size == 0:
            continue
        want = a.astype(np.int64) * (h * w) + b
        at = np.minimum(np.searchsorted(keys, want), max(keys.size - 1, 0))
        linked = keys[at] == want if keys.size else np.zeros(a.size, dtype=bool)
        np.add.at(border, labels[a], 1.0)
        np.add.at(attached, labels[a], linked.astype(np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        detached = 1.0 - attached / border
    occluder = np.zeros(n + 1, dtype=bool)
    occluder[1:] = (border[1:] > 0) & (detached[1:] >= detached_share)
    return occluder[labels] & near, int(occluder.sum())
