"""The octree's 26-adjacency on the occupied voxels of :mod:`.cellgrid`: its rows and its largest piece.

:func:`curvskel.core.adjacency.adjacency_voxel` sorts the points into voxels
(the leaves of an octree of fixed depth) and calls these: :func:`_largest_piece`
finds the graph's connected pieces on the voxels alone (union-find), and
:func:`_voxel_rows` writes every point's row (the points of its own voxel and
of the 26 around it) with its edge lengths or length classes.
"""

from __future__ import annotations

import numba
import numpy as np

from .cellgrid import around_start, around_walk
from .edgelength import point_distance

#: Length classes of a graph that stores no lengths (``lengths=False``): an edge joins two
#: points of neighbouring leaves, so it is shorter than 2 sqrt(3) leaves; that span in
#: ``_CLASSES`` equal classes, 1 the shortest (never 0: csgraph drops zero entries).
_CLASSES = 254
_CLASS_FLOORED = 255
_LONGEST_EDGE_LEAVES = 2.0 * np.sqrt(3.0)


#: Consecutive voxels per parallel task of the row passes (each task walks one set of
#: column pointers through them).
_VOXEL_CHUNK = 256


@numba.njit(cache=True)
def _voxel_rows_task(
    task,
    coords,
    base,
    v0,
    v1,
    keys_u,
    starts,
    counts,
    order,
    columns,
    indptr,
    indices,
    data,
    floor,
    lengths,
    classes,
    floored,
):  # pragma: no cover - compiled
    """One index ``task`` of :func:`_voxel_rows`'s parallel loop."""
    around = np.empty(3 * columns.shape[0], dtype=np.int64)
    pos = np.empty(columns.shape[0], dtype=np.int64)
    first = v0 + task * _VOXEL_CHUNK
    around_start(keys_u, first, columns, pos)
    for a in range(first, min(first + _VOXEL_CHUNK, v1)):
        m = around_walk(keys_u, a, columns, pos, around)
        # the voxel itself first, the others in their order
        me = 0
        while around[me] != a:
            me += 1
        for t in range(me, 0, -1):
            around[t] = around[t - 1]
        around[0] = a
        sa = starts[a]
        ca = counts[a]
        for s in range(sa, sa + ca):
            p = indptr[order[s]]
            for t in range(m):
                b = around[t]
                for u in range(starts[b], starts[b] + counts[b]):
                    if u == s:
                        continue
                    indices[p] = order[u]
                    d = point_distance(coords, s - base, u - base)
                    if lengths:
                        data[p] = max(d, floor)
                    elif d < floor:  # the length's class (255: coincident points)
                        data[p] = _CLASS_FLOORED
                        floored[task] = True
                    else:
                        data[p] = min(int(d * classes), _CLASSES - 1) + 1
                    p += 1


@numba.njit(parallel=True, cache=True)
def _voxel_rows(
    coords,
    base,
    v0,
    v1,
    keys_u,
    starts,
    counts,
    order,
    columns,
    indptr,
    indices,
    data,
    floor,
    lengths,
    classes,
    floored,
):  # pragma: no cover - compiled
    """Write the row of every point of voxels ``v0:v1``: the other points of its voxel, then those of the 26 around it,
    with their lengths (``lengths``) or length classes (``uint8``: 1 + length * ``classes``,
    at most ``_CLASSES``; ``_CLASS_FLOORED`` for an edge shorter than ``floor``, and then
    ``floored[task]`` set).

    ``coords[s - base]`` is the point ``order[s]``, the points in voxel order: the lengths
    are read from memory nearby, not at random places of a randomly ordered cloud (reading
    the caller's order, the pass over a million-point sheet took 1.4 times as long). Voxels are taken
    ``_VOXEL_CHUNK`` consecutive ones a task, their 27 around found by walking the column
    pointers of :func:`~curvskel._kernels.cellgrid.around_walk` (``columns``: its 9 column
    offsets), in ``cell_offsets`` order with the voxel itself moved first, so its points
    come first in a row. A point's row is written only by its own voxel's task, so the rows
    need no pair list and no locking.
    """
    for task in numba.prange(
        (v1 - v0 + _VOXEL_CHUNK - 1) // _VOXEL_CHUNK
    ):  # the body compiled once: see compiling.py
        _voxel_rows_task(
            np.int64(task),
            coords,
            base,
            v0,
            v1,
            keys_u,
            starts,
            counts,
            order,
            columns,
            indptr,
            indices,
            data,
            floor,
            lengths,
            classes,
            floored,
        )


@numba.njit(cache=True)
def _find(parent, a):  # pragma: no cover - compiled
    """Root of ``a`` in the union-find forest ``parent``, halving the path on the way."""
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@numba.njit(cache=True)
def _largest_piece(keys_u, counts, forward, around_points):  # pragma: no cover - compiled
    """Points in the largest connected piece of the octree graph of the occupied voxels
    ``keys_u`` (``counts`` points each), found on the voxels, not on the points' edges; and
    into ``around_points`` the points of the 27 voxels around each (itself included: a
    point's degree plus one).

    The points of a voxel are all adjacent to each other and to every point of the 26
    voxels around, so the pieces of the point graph are the 26-connected pieces of the
    occupied voxels, each holding the sum of its voxels' points. Union-find with path
    halving over the voxels in key order, each joined to the occupied voxels after it:
    the next one in its column and those of the 4 columns after its own (``forward``,
    walked by :func:`~curvskel._kernels.cellgrid.around_walk`). A million-point sheet:
    0.6 M voxels, 0.02-0.03 s (10 M points: 0.27 s), where the union-find over the graph's
    14 M point edges took 0.10 s (3.5 s) and needed the edges written first. The degrees are
    summed over the same pairs, each counted for both voxels (the count pass that walked all
    27 voxels around each again: 0.04 s at 1 M points, 0.4-0.7 s at 10 M).
    """
    nv = keys_u.shape[0]
    parent = np.arange(nv)
    for a in range(
        nv
    ):  # a loop: a slice assignment compiles numba's shape check and its message (~2.5 s)
        around_points[a] = counts[a]
    pos = np.empty(forward.shape[0], dtype=np.int64)
    after = np.empty(3 * forward.shape[0] + 1, dtype=np.int64)
    around_start(keys_u, 0, forward, pos)
    for a in range(nv):
        m = around_walk(keys_u, a, forward, pos, after)
        if a + 1 < nv and keys_u[a + 1] == keys_u[a] + 1:
            after[m] = a + 1
            m += 1
        for t in range(m):
            around_points[a] += counts[after[t]]
            around_points[after[t]] += counts[a]
            ra = _find(parent, a)
            rb = _find(parent, after[t])
            if ra != rb:  # the lower root stays the root
                parent[max(ra, rb)] = min(ra, rb)
    size = np.zeros(nv, dtype=np.int64)
    best = 0
    for a in range(nv):
        r = _find(parent, a)
        size[r] += counts[a]
        best = max(best, size[r])
    return best
