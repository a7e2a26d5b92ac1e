"""Adjacency graphs: octree-leaf 26-connectivity, or pixel 8-connectivity on organized clouds.

Both return a symmetric ``scipy.sparse`` CSR matrix ``(N, N)`` whose entries
are the Euclidean lengths of the edges, ready for ``scipy.sparse.csgraph``.
The lengths are stored as float32: a million-point octree graph has 14
million edges, and float64 lengths were 110 of its 170 MB; with
``lengths=False`` (what :func:`~curvskel.core.pipeline.analyze` builds) only a
``uint8`` length class per edge. Where lengths are summed (the skeleton's and
the footprint's shortest paths, the median edge), they are taken again from
the coordinates in float64 (:func:`curvskel._kernels.edgelength.edge_length`): the
same distances as float64 weights, bit for bit. The compiled passes that write the rows are
in :mod:`curvskel._kernels.voxelgraph` and :mod:`curvskel._kernels.pixelgraph`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .._kernels._first_run import use_peer
from .._kernels.cellgrid import _index_dtype, cell_offsets, sort_cells, take_rows
from .._kernels.cells_numpy import largest_piece_numpy
from .._kernels.pixelgraph import _grid_edges, _grid_spacing
from .._kernels.pixelgraph_numpy import grid_edges_numpy, grid_spacing_numpy
from .._kernels.stats import median
from .._kernels.voxelgraph import (
    _CLASSES,
    _LONGEST_EDGE_LEAVES,
    _VOXEL_CHUNK,
    _largest_piece,
    _voxel_rows,
)
from .._kernels.voxelgraph_numpy import voxel_rows_numpy
from .._validation import as_points, check_positive, check_shape, finite_rows

__all__ = [
    "adjacency_voxel",
    "adjacency_connected",
    "ConnectedAdjacency",
    "adjacency_grid",
    "MIN_EDGE_FRACTION",
    "JUMP_EDGE_RATIO",
    "CONNECTED_FRACTION",
    "MAX_LEAF_GROWTH",
]

#: Coincident points are joined by an edge this fraction of the leaf size
#: long (rounded to float32, so that the stored weight is the floor exactly),
#: because csgraph drops explicit zero weights.
MIN_EDGE_FRACTION = 1e-9
#: On organized clouds an 8-neighbour edge longer than this many times the
#: local pixel spacing crosses a depth discontinuity (a jump edge) and is cut.
JUMP_EDGE_RATIO = 4.0
#: The automatic octree leaf grows until the largest connected piece of the
#: graph holds at least this fraction of the valid points ...
CONNECTED_FRACTION = 0.99
#: ... by a factor sqrt(2) a step, up to this many times the first leaf, and
#: only while a step still joins pieces (the largest grows by LEAF_STEP_GAIN).
MAX_LEAF_GROWTH = 4.0
LEAF_STEP_GAIN = 1.02


#: Runs of voxels written one after the other (each of ``_VOXEL_CHUNK`` voxels a parallel task),
#: each with its own copy of the coordinates it reads (in voxel order: an eighth of the cloud's
#: and a margin, not all).
_SLABS = 8


def _point_degrees(starts, counts, order, around_points, indptr):
    """Each point's degree into ``indptr[point + 1]``: the points of the 27 voxels around its
    own (``around_points``, of :func:`~curvskel._kernels.voxelgraph._largest_piece`) but itself
    (numpy: a voxel's points are ``order[starts[a]:starts[a] + counts[a]]``; no kernel to
    compile on a first run)."""
    counts = counts.astype(np.int64)
    first = np.cumsum(counts) - counts  # where each voxel's run starts in the concatenation
    s = np.arange(int(counts.sum()), dtype=np.int64) + np.repeat(
        starts.astype(np.int64) - first, counts
    )
    indptr[order[s] + 1] = np.repeat(around_points - 1, counts)


def adjacency_voxel(points, leaf: float, *, valid=None, lengths: bool = True) -> sp.csr_matrix:
    """Points in the same or 26-neighbouring leaves of a regular octree are adjacent.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates.
    leaf : float
        Edge of a leaf (a voxel), in the cloud's units. Tie it to the point
        spacing: two points closer than ``leaf`` always share an edge.
    valid : (N,) array_like of bool, optional
        Points to connect; the others stay isolated.
    lengths : bool, optional
        False: store no lengths, only each edge's length class (``uint8``,
        1-254, increasing with the length: a quarter of the float32 lengths'
        memory); every tool of :mod:`curvskel._kernels.graph` given the
        points takes the lengths from the coordinates, and the classes find
        the median edge without them. A cloud with coincident points (whose
        edge needs the floor length) gets its float32 lengths all the same.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(N, N)``, symmetric, entries = Euclidean edge lengths as float32
        (coincident points get ``MIN_EDGE_FRACTION * leaf``, rounded to float32).

    Notes
    -----
    The leaves of an octree of fixed depth are the cells of a voxel grid,
    so the "Initialization" loop of the paper's algorithm (every leaf and
    its 3x3x3 block of neighbours, 26-adjacency) is built on the grid
    directly: the points are sorted by voxel key and each non-empty voxel
    looks up its 26 neighbours by binary search; each point's row (the
    other points of its voxel and of those 26) is written directly. The
    26-adjacency of octree leaves is that of the voxel cloud connectivity of
    [1]_ (PCL's supervoxels).

    See Also
    --------
    adjacency_connected : the leaf grown until the surface is one piece.
    adjacency_grid : the pixel adjacency of organized clouds.

    References
    ----------
    .. [1] Papon, J., Abramov, A., Schoeler, M., Wörgötter, F.: Voxel cloud
       connectivity segmentation - supervoxels for point clouds. IEEE
       Conference on Computer Vision and Pattern Recognition (CVPR), 2013.
    """
    pts = np.ascontiguousarray(as_points(points, allow_nonfinite=valid is not None))
    leaf = check_positive(leaf, "leaf")
    idx = _valid_rows(pts, valid)
    return _voxel_graph(pts, leaf, _leaf_cells(pts, idx, leaf), lengths)


def _valid_rows(pts, valid):
    """The rows of the points to connect (int64): all, or those of ``valid``."""
    n = len(pts)
    if valid is not None and np.shape(valid) != (n,):
        raise ValueError(f"`valid` must have shape ({n},); got {np.shape(valid)}")
    return np.arange(n) if valid is None else np.flatnonzero(np.asarray(valid, dtype=bool))


@dataclass(frozen=True, eq=False)
class _Leaves:
    """The occupied leaves of a cloud's valid points (:func:`_leaf_cells`): the points in leaf
    order ``point_ids`` (rows of the cloud, in its index dtype), the leaves' sorted keys ``keys_u``, where
    their points start and how many (``starts``, ``counts``), the grid's ``dims``; the points
    of the 27 leaves around each (``around``) and the points of the graph's largest piece
    (``largest``), both of :func:`~curvskel._kernels.voxelgraph._largest_piece`."""

    point_ids: np.ndarray
    keys_u: np.ndarray
    starts: np.ndarray
    counts: np.ndarray
    dims: np.ndarray
    around: np.ndarray
    largest: int


def _leaf_cells(pts, idx, leaf):
    """The occupied leaves (:class:`_Leaves`) of the points ``pts[idx]`` at ``leaf`` (None
    without points); a clear error where the leaf is too small for the cloud."""
    if idx.size == 0:
        return None
    cells = sort_cells(pts, np.asarray(idx, dtype=np.int64), leaf)  # (no copy of the int64 rows)
    if cells is None:
        raise ValueError(
            f"`leaf` = {leaf:g} is too small for a cloud of extent {np.ptp(pts[idx], axis=0)}; "
            "use a leaf tied to the point spacing"
        )
    order, keys_u, starts, stops, dims, _ = cells
    dtype = _index_dtype(len(pts))  # per voxel: where its points start, how many, how many around
    counts = (stops - starts).astype(dtype)
    starts = starts.astype(dtype)
    del stops
    columns = cell_offsets(dims)[::3]
    forward = columns[columns + 1 > 0]  # the 4 columns after the voxel's own
    around = np.empty(len(keys_u), dtype=dtype)
    # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
    piece = largest_piece_numpy if use_peer(_largest_piece, len(keys_u)) else _largest_piece
    largest = int(piece(keys_u, counts, forward, around))
    return _Leaves(idx[order].astype(dtype), keys_u, starts, counts, dims, around, largest)


def _voxel_graph(pts, leaf, leaves, lengths):
    """The graph of :func:`adjacency_voxel` on the points' ``leaves`` (:func:`_leaf_cells`)."""
    n = len(pts)
    if leaves is None:
        return sp.csr_matrix((n, n))
    keys_u, starts, counts, around_points = (
        leaves.keys_u,
        leaves.starts,
        leaves.counts,
        leaves.around,
    )
    columns = cell_offsets(leaves.dims)[::3]  # the 9 columns of 3 voxels around a voxel
    # rows written straight from the voxels (no list of pairs, which was the memory peak of a
    # million-point cloud), int32 indices and row pointers whenever they fit
    dtype = _index_dtype(n)
    if (
        int(np.dot(counts.astype(np.int64), around_points - 1)) > np.iinfo(dtype).max
    ):  # more edges than int32 counts
        dtype = np.int64
    point_ids = leaves.point_ids
    indptr = np.zeros(n + 1, dtype=dtype)
    _point_degrees(starts, counts, point_ids, around_points, indptr)
    np.cumsum(indptr, out=indptr)
    indices = np.empty(int(indptr[-1]), dtype=dtype)
    floor = _floor(MIN_EDGE_FRACTION * leaf)
    classes = _CLASSES / (_LONGEST_EDGE_LEAVES * leaf)
    # the voxels in _SLABS runs, each with a copy of the coordinates its rows read (its own
    # points and those of the voxels around), in voxel order: a few MB, not a second cloud
    nv = len(keys_u)
    edges = np.linspace(0, nv, _SLABS + 1).astype(np.int64)
    reach = (leaves.dims[1] + 1) * leaves.dims[2] + 1  # the largest key offset of the 26 around
    lo = starts[np.searchsorted(keys_u, keys_u[edges[:-1]] - reach)]
    # The first voxel past each run's reach
    ends = np.searchsorted(keys_u, keys_u[edges[1:] - 1] + reach, side="right")
    hi = np.where(ends < nv, starts[np.minimum(ends, nv - 1)], len(point_ids))
    buffer = np.empty((int(np.max(hi - lo)), 3))
    floored = np.zeros((nv + _VOXEL_CHUNK - 1) // _VOXEL_CHUNK, dtype=np.bool_)
    # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
    voxel_rows = voxel_rows_numpy if use_peer(_voxel_rows, int(indptr[-1])) else _voxel_rows
    for stored in (lengths, True):
        data = np.empty(int(indptr[-1]), dtype=np.float32 if stored else np.uint8)
        for k in range(_SLABS):
            if edges[k] == edges[k + 1]:
                continue
            coords = buffer[: hi[k] - lo[k]]
            take_rows(pts, point_ids[lo[k] : hi[k]], out=coords)
            voxel_rows(
                coords,
                lo[k],
                edges[k],
                edges[k + 1],
                keys_u,
                starts,
                counts,
                point_ids,
                columns,
                indptr,
                indices,
                data,
                floor,
                stored,
                classes,
                floored,
            )
        if stored or not floored.any():  # coincident points: their floor is stored
            break
    return sp.csr_matrix((data, indices, indptr), shape=(n, n))


def _floor(length: float) -> float:
    """The edge length of coincident points: ``length`` rounded to float32 (and above 0), so
    that the stored weight is exactly the length every user of the graph takes."""
    return float(max(np.float32(length), np.finfo(np.float32).smallest_subnormal))


@dataclass(frozen=True, eq=False)
class ConnectedAdjacency:
    """The octree adjacency at the smallest leaf that keeps the surface in one piece.

    Attributes
    ----------
    graph : scipy.sparse.csr_matrix
        :func:`adjacency_voxel` at ``leaf``.
    leaf : float
        The leaf used, in the cloud's units.
    largest_fraction : float
        Fraction of the valid points in the graph's largest connected piece.
    tried : list of (float, float)
        Every leaf built and its largest fraction, in order.
    """

    graph: sp.csr_matrix
    leaf: float
    largest_fraction: float
    tried: list


def _largest_fraction(leaves, n_valid) -> float:
    """Fraction of the ``n_valid`` valid points in the largest connected piece of the graph
    on ``leaves`` (:func:`_leaf_cells`); invalid points are pieces of their own, never the
    largest."""
    return 0.0 if leaves is None else leaves.largest / n_valid


def adjacency_connected(
    points,
    leaf: float,
    *,
    valid=None,
    fraction: float = CONNECTED_FRACTION,
    max_growth: float = MAX_LEAF_GROWTH,
    lengths: bool = True,
) -> ConnectedAdjacency:
    """:func:`adjacency_voxel` with the leaf grown until the surface is one piece.

    Parameters
    ----------
    points : (N, 3) array_like of float
    leaf : float
        First leaf to try (``LEAF_SPACINGS`` mean spacings in :func:`~curvskel.core.pipeline.analyze`).
    valid : (N,) array_like of bool, optional
    fraction : float, optional
        The largest connected piece must hold this fraction of the valid points.
    max_growth : float, optional
        Largest leaf, as a multiple of ``leaf``.
    lengths : bool, optional
        As :func:`adjacency_voxel`'s.

    Returns
    -------
    ConnectedAdjacency

    Notes
    -----
    Two points closer than the leaf are always adjacent, so a leaf of a
    spacing or two connects a surface sampled evenly. Uneven samplings do
    not connect so: uniformly random points are at the percolation threshold
    of the 26-connected leaves when the leaf is 0.75 of their mean spacing,
    scan lines need a leaf as wide as the gap between lines, a density
    gradient the spacing of its sparsest part. The leaf is therefore grown by
    :math:`\\sqrt 2` while the largest piece holds less than ``fraction`` of
    the points and the step joined pieces (the largest grew by at least
    ``LEAF_STEP_GAIN``, or reached ``fraction``); a cloud of truly separate
    surfaces keeps its first leaf. Only clouds that need it pay for the wider
    leaf, whose graph ring (and so the height smoothing) is wider too. A leaf's
    largest piece is found on its occupied leaves alone (the points of a leaf
    are all adjacent, so the pieces of the graph are those of the 26-connected
    leaves), and only the chosen leaf's edges are written.
    """
    pts = np.ascontiguousarray(as_points(points, allow_nonfinite=valid is not None))
    leaf = check_positive(leaf, "leaf")
    idx = _valid_rows(pts, valid)
    # each leaf's pieces come from its voxels alone: only the chosen leaf's edges are written
    leaves = _leaf_cells(pts, idx, leaf)
    best = (leaves, leaf, _largest_fraction(leaves, idx.size))
    tried = [(leaf, best[2])]
    step = leaf
    while best[2] < fraction and step * np.sqrt(2.0) <= max_growth * leaf * (1 + 1e-12):
        step *= np.sqrt(2.0)
        leaves = _leaf_cells(pts, idx, step)
        f = _largest_fraction(leaves, idx.size)
        tried.append((step, f))
        if f < min(LEAF_STEP_GAIN * best[2], fraction):
            break  # the pieces stay apart: separate surfaces, not a sparse sampling
        best = (leaves, step, f)
    del leaves, idx  # the graph is written from the chosen leaf's voxels alone
    graph = _voxel_graph(pts, best[1], best[0], lengths)
    return ConnectedAdjacency(graph, float(best[1]), best[2], tried)


def adjacency_grid(
    points, shape: tuple[int, int], *, valid=None, jump_ratio: float = JUMP_EDGE_RATIO
) -> sp.csr_matrix:
    """8-connected pixel adjacency of an organized cloud, jump edges cut.

    Parameters
    ----------
    points : (H * W, 3) array_like of float
        Row-major pixel coordinates (NaN for invalid pixels).
    shape : tuple of int
        ``(H, W)``.
    valid : (H * W,) array_like of bool, optional
        Pixel validity; by default the pixels with finite coordinates.
    jump_ratio : float, optional
        An edge longer than ``jump_ratio`` times the local spacing (the
        smaller of its two pixels' median neighbour distance per pixel step,
        times sqrt(2) for diagonals) crosses a depth discontinuity and is
        dropped.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(H * W, H * W)``, symmetric, Euclidean edge lengths as float32.
    """
    h, w = check_shape(shape)
    pts = as_points(points, allow_nonfinite=True)
    if len(pts) != h * w:
        raise ValueError(
            f"`points` must have H*W = {h * w} rows for shape {(h, w)}; got {len(pts)}"
        )
    jump_ratio = check_positive(jump_ratio, "jump_ratio")
    if valid is not None and np.size(valid) != h * w:
        raise ValueError(
            f"`valid` must have {h * w} entries for shape {(h, w)}; got {np.size(valid)}"
        )
    ok = finite_rows(pts)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool).reshape(-1)
    # Local spacing: median over the (up to 8) neighbours of each pixel of the
    # distance divided by the pixel step (1 or sqrt 2), so that a pixel whose
    # only valid neighbours are diagonal still has one.
    spacing = np.empty(h * w)
    # a first run whose numba cache lacks a kernel may run its numpy peer (_first_run)
    grid_spacing = grid_spacing_numpy if use_peer(_grid_spacing, h * w) else _grid_spacing
    grid_edges = grid_edges_numpy if use_peer(_grid_edges, 2 * h * w) else _grid_edges
    grid_spacing(pts, ok, h, w, spacing)
    finite = spacing[np.isfinite(spacing)]
    floor = _floor(MIN_EDGE_FRACTION * (median(finite) if finite.size else 1.0))
    # one compiled pass counts each row's kept edges, a second writes them:
    # rows come out sorted and symmetric (the test is symmetric in i and j)
    indptr = np.zeros(h * w + 1, dtype=np.int64)
    grid_edges(
        pts,
        ok,
        spacing,
        h,
        w,
        jump_ratio,
        floor,
        indptr,
        np.empty(0, np.int32),
        np.empty(0, np.float32),
        False,
    )
    np.cumsum(indptr, out=indptr)
    indices = np.empty(int(indptr[-1]), dtype=_index_dtype(h * w))
    data = np.empty(int(indptr[-1]), dtype=np.float32)
    grid_edges(pts, ok, spacing, h, w, jump_ratio, floor, indptr, indices, data, True)
    g = sp.csr_matrix((data, indices, indptr), shape=(h * w, h * w))
    g.has_sorted_indices = True
    return g
