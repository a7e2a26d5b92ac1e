"""The length of a graph's edge, taken where a graph is built and where it is read again.

The adjacency graphs of :mod:`curvskel.core.adjacency` store their edge
lengths as float32, or (``lengths=False``, what ``analyze`` builds) only a
``uint8`` length class per edge; where a length is used, :func:`edge_length`
takes it again from the coordinates in float64 (:func:`point_distance`, the
one expression of a length), so distances along the graph are those of
float64 weights. :func:`length_points` tells the kernels of :mod:`.graph`
which of the three a graph needs.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "edge_length",
    "point_distance",
    "squared_distance",
    "length_points",
    "NO_POINTS",
    "STORED",
    "FLOAT32",
    "STRUCTURE",
]

#: The ``points`` of a kernel that reads the stored weights as they are.
NO_POINTS = np.empty((0, 3))
#: How a kernel takes an edge's length (:func:`edge_length`): the stored weight, the
#: coordinates' distance checked against a float32 weight, or the distance of a graph that
#: stores no lengths (its ``uint8`` entries are length classes, 1-254, increasing with the
#: length: :func:`curvskel.core.adjacency.adjacency_voxel` with ``lengths=False``).
STORED, FLOAT32, STRUCTURE = 0, 1, 2


@numba.njit(cache=True, inline="always")
def squared_distance(points, i, j):  # pragma: no cover - compiled
    """The squared distance of points ``i`` and ``j``, summed in one fixed order (the same
    value either way round: a difference and its negation square alike)."""
    dx = points[i, 0] - points[j, 0]
    dy = points[i, 1] - points[j, 1]
    dz = points[i, 2] - points[j, 2]
    return dx * dx + dy * dy + dz * dz


@numba.njit(cache=True, inline="always")
def point_distance(points, i, j):  # pragma: no cover - compiled
    """The distance of points ``i`` and ``j``: the one expression of an edge's length, where a
    graph is built and where its lengths are taken again."""
    return np.sqrt(squared_distance(points, i, j))


@numba.njit(cache=True, inline="always")
def edge_length(points, mode, i, j, w):  # pragma: no cover - compiled
    """Length of the edge ``i``-``j`` stored with weight ``w``. ``STORED``: ``w``. ``FLOAT32``:
    the float64 distance of the points when ``w`` is its float32 rounding, else ``w`` itself
    (a floor given to coincident points, or a weight that is no distance). ``STRUCTURE``:
    the distance."""
    if mode == STORED:
        return np.float64(w)
    d = point_distance(points, i, j)
    if mode == STRUCTURE:
        return d
    return d if np.float32(d) == w else np.float64(w)


def length_points(adjacency, points, *, need: bool = False):
    """The ``points`` and the mode to give the kernels for ``adjacency``'s lengths
    (:func:`edge_length`): the coordinates (float64, C-contiguous) and ``FLOAT32`` when its
    weights are float32 lengths, ``STRUCTURE`` when it stores length classes (``uint8``), else
    ``NO_POINTS`` and ``STORED`` (a graph of float64 weights is read as it is). ``need``: an
    error for a graph without lengths and no points."""
    dtype = adjacency.data.dtype
    if dtype == np.uint8 and points is None and need:
        raise ValueError(
            "this adjacency graph stores no edge lengths (built with lengths=False): "
            "give the points to take them from"
        )
    if points is None or dtype not in (np.float32, np.uint8):
        return NO_POINTS, STORED
    return np.ascontiguousarray(points, dtype=np.float64), (
        FLOAT32 if dtype == np.float32 else STRUCTURE
    )
