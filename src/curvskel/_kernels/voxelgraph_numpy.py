"""The first run's octree rows: :func:`.voxelgraph._voxel_rows` in numpy, for a process whose numba
cache does not hold it yet (:mod:`._first_run`).

The same rows, not other ones: the 27 voxels around a voxel in the kernel's
order (:func:`.knn_numpy._around` with the 27 offsets, which are the 9 column
offsets of :func:`.cellgrid.around_walk` and the 3 cells of each column), the
voxel itself moved first; each point's row the points of those voxels in
order, itself left out; each length the kernel's expression
(:func:`.edgelength.point_distance`: the point minus its neighbour, squares
summed in order, an IEEE square root) stored as float32 at the floor, or its
class ``1 + min(int(d * classes), 253)`` (255 below the floor). The same
arrays, bit for bit (``tests/core/test_voxelgraph_numpy.py``), all voxels of a
call at once.
"""

from __future__ import annotations

import numpy as np

from .knn_numpy import _around
from .voxelgraph import _CLASS_FLOORED, _CLASSES, _VOXEL_CHUNK

__all__ = ["voxel_rows_numpy"]


def _expand(first, lengths):
    """``concatenate([arange(f, f + n) for f, n in zip(first, lengths)])``."""
    lengths = np.asarray(lengths, dtype=np.int64)
    total = int(lengths.sum())
    begin = np.cumsum(lengths) - lengths
    return np.repeat(np.asarray(first, dtype=np.int64) - begin, lengths) + np.arange(total)


def voxel_rows_numpy(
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
):
    """:func:`.voxelgraph._voxel_rows` (the same arguments, the same arrays written)."""
    if v1 <= v0:
        return
    offsets = (np.asarray(columns, dtype=np.int64)[:, None] + np.arange(3)).ravel()
    centre = int(np.flatnonzero(offsets == 0)[0])
    perm = np.array([centre, *(i for i in range(len(offsets)) if i != centre)])
    voxels = np.arange(v0, v1, dtype=np.int64)
    pos, hit = _around(keys_u, voxels, offsets)
    pos, hit = pos[:, perm], hit[:, perm]
    cell = pos[hit]  # row by row: each voxel's cells, itself first
    of = np.repeat(np.arange(len(voxels)), hit.sum(axis=1))
    starts = np.asarray(starts, dtype=np.int64)
    counts = np.asarray(counts, dtype=np.int64)
    cand = _expand(starts[cell], counts[cell])  # each voxel's candidates, in order
    n_cand = np.bincount(of, weights=counts[cell], minlength=len(voxels)).astype(np.int64)
    cand_first = np.cumsum(n_cand) - n_cand
    # every point s of the voxels, its voxel's candidates, s itself left out
    s = _expand(starts[voxels], counts[voxels])
    vox = np.repeat(np.arange(len(voxels)), counts[voxels])
    u = cand[_expand(cand_first[vox], n_cand[vox])]
    ss = np.repeat(s, n_cand[vox])
    keep = u != ss
    u, ss = u[keep], ss[keep]
    order = np.asarray(order)
    dest = _expand(np.asarray(indptr, dtype=np.int64)[order[s]], n_cand[vox] - 1)
    indices[dest] = order[u]
    a, b = ss - base, u - base
    dx = coords[a, 0] - coords[b, 0]
    dy = coords[a, 1] - coords[b, 1]
    dz = coords[a, 2] - coords[b, 2]
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    if lengths:
        data[dest] = np.maximum(d, floor)
        return
    low = d < floor
    with np.errstate(invalid="ignore"):
        cls = np.minimum((d * classes).astype(np.int64), _CLASSES - 1) + 1
    data[dest] = np.where(low, _CLASS_FLOORED, cls)
    if low.any():
        voxel_of = np.repeat(vox, n_cand[vox] - 1)
        floored[np.unique(voxel_of[low]) // _VOXEL_CHUNK] = True
