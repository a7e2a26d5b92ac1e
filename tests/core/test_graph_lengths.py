"""The adjacency graphs' float32 edge lengths: every length the pipeline sums is the float64 one.

References are plain float64 computations: numpy's norm of the coordinate
differences, scipy's Dijkstra on a graph weighted by those, ``np.median``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from curvskel._kernels.graph import Smoother, edge_median, induced_subgraph
from curvskel.core._local import LocalValues
from curvskel.core.adjacency import MIN_EDGE_FRACTION, adjacency_grid, adjacency_voxel
from curvskel.core.skeleton import curvature_skeleton
from strategies import make_cloud, seeds


def _float64_graph(g, points):
    """``g``'s edges weighted by their float64 lengths (numpy's norm)."""
    coo = sp.coo_matrix(g)
    length = np.linalg.norm(points[coo.row] - points[coo.col], axis=1)
    return sp.csr_matrix((length, (coo.row, coo.col)), shape=g.shape)


def _bumpy_sheet(seed, n):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-1.0, 1.0, (n, 2))
    z = 0.3 * np.exp(-4.0 * (xy**2).sum(axis=1)) + 0.01 * rng.normal(size=n)
    return np.column_stack([xy, z]), 2.0 / np.sqrt(n)


@given(seed=seeds, n=st.integers(30, 400), duplicates=st.integers(0, 5))
@settings(max_examples=60, deadline=None)
def test_edge_median_is_the_float64_median(seed, n, duplicates):
    pts, spacing = _bumpy_sheet(seed, n)
    # Coincident points: floor edges
    pts[:duplicates] = pts[n - duplicates :] if duplicates else pts[:0]
    g = adjacency_voxel(pts, 1.25 * spacing)
    assert g.data.dtype == np.float32
    if g.nnz == 0:
        assert np.isnan(edge_median(g, pts))
        return
    ref = _float64_graph(g, pts).data
    floor = np.float64(np.float32(MIN_EDGE_FRACTION * 1.25 * spacing))
    ref = np.maximum(ref, floor)
    assert edge_median(g, pts) == np.median(ref)  # exactly, even count or odd
    # a float64 graph is read as it is
    assert edge_median(_float64_graph(g, pts)) == np.median(_float64_graph(g, pts).data)


@pytest.mark.parametrize("lengths", [True, False])
def test_edge_median_of_a_large_graph_is_the_float64_median(lengths):
    """Over 16 384 rows the tied lengths and the class counts are taken in parallel blocks:
    still numpy's median of the float64 lengths exactly, stored as float32 or as classes."""
    pts, spacing = _bumpy_sheet(7, 60_000)
    g = adjacency_voxel(pts, 1.25 * spacing, lengths=lengths)
    assert g.shape[0] > 3 * 16_384 and g.data.dtype == (np.float32 if lengths else np.uint8)
    ref = _float64_graph(g, pts).data
    assert edge_median(g, pts) == np.median(ref)
    indptr = g.indptr.copy()
    indptr[-1] -= 1  # the last stored entry dropped: an odd count
    odd = sp.csr_matrix((g.data[:-1], g.indices[:-1], indptr), shape=g.shape)
    assert odd.nnz % 2 == 1 and odd.data.dtype == g.data.dtype
    assert edge_median(odd, pts) == np.median(_float64_graph(odd, pts).data)


def test_edge_median_with_many_tied_float32_weights():
    # a grid: most edges are one of two lengths, so thousands share the median's float32 value;
    # tiny offsets make their float64 lengths differ below float32's resolution
    h, w = 60, 70
    rr, cc = np.divmod(np.arange(h * w), w)
    rng = np.random.default_rng(4)
    pts = np.column_stack([cc * 0.01, rr * 0.01, 1e-12 * rng.normal(size=h * w)])
    g = adjacency_grid(pts, (h, w))
    ref = _float64_graph(g, pts).data
    assert np.unique(g.data).size < np.unique(ref).size  # float32 ties that float64 tells apart
    assert edge_median(g, pts) == np.median(ref)


@given(seed=seeds, n=st.integers(50, 500), limit=st.floats(0.05, 3.0))
@settings(max_examples=40, deadline=None)
def test_bounded_distances_equal_scipy_on_float64_lengths(seed, n, limit):
    pts, spacing = _bumpy_sheet(seed, n)
    g = adjacency_voxel(pts, 1.25 * spacing)
    sources = np.random.default_rng(seed).choice(n, 3, replace=False)
    got = Smoother(g, points=pts).distances(sources, limit)
    ref = dijkstra(
        _float64_graph(g, pts), directed=False, indices=sources, min_only=True, limit=limit
    )
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
    np.testing.assert_allclose(got[np.isfinite(got)], ref[np.isfinite(ref)], rtol=1e-12, atol=0)
    # without the points, the stored float32 weights: within their rounding
    approx = Smoother(g).distances(sources, np.inf)
    full = dijkstra(_float64_graph(g, pts), directed=False, indices=sources, min_only=True)
    np.testing.assert_allclose(approx, full, rtol=1e-6)


@given(seed=seeds, n=st.integers(100, 600))
@settings(max_examples=25, deadline=None)
def test_skeleton_lengths_equal_scipy_on_float64_lengths(seed, n):
    pts, spacing = _bumpy_sheet(seed, n)
    g = adjacency_voxel(pts, 1.5 * spacing)
    region = np.flatnonzero((pts[:, :2] ** 2).sum(axis=1) < 0.5)
    if region.size < 5:
        return
    critical = int(region[np.argmax(pts[region, 2])])
    sub = _float64_graph(g, pts)[region][:, region]
    ref = dijkstra(sub, directed=False, indices=int(np.searchsorted(region, critical)))
    skel = curvature_skeleton(pts, g, region, critical, region[:3])
    # Well within the 1e-6 allowed
    np.testing.assert_allclose(skel.distance, ref, rtol=1e-12, atol=0)


def test_coincident_points_get_the_float32_floor_exactly():
    pts = np.array([[0.0, 0, 0], [0.0, 0, 0], [0.3, 0, 0]])
    leaf = 0.7
    g = adjacency_voxel(pts, leaf)
    floor = float(np.float32(MIN_EDGE_FRACTION * leaf))
    assert g[0, 1] == floor > 0
    exact = induced_subgraph(g, np.arange(3), points=pts)
    assert exact.dtype == np.float64
    assert exact[0, 1] == floor and exact[0, 2] == 0.3
    dist = dijkstra(exact, directed=False, indices=1)
    assert dist[0] == floor and dist[2] == 0.3  # through nothing: the direct edge


def test_induced_subgraph_of_a_float64_graph_keeps_its_weights():
    # weights that are no distances (a user's graph) are never replaced by the coordinates'
    pts = make_cloud(3, 30)
    g = _float64_graph(adjacency_voxel(pts, 1.0), pts)
    g.data = np.random.default_rng(0).uniform(1.0, 2.0, g.nnz)
    idx = np.arange(0, 30, 2)
    np.testing.assert_array_equal(
        induced_subgraph(g, idx, points=pts).data, induced_subgraph(g, idx).data
    )


@given(seed=seeds, n=st.integers(1, 200), m=st.integers(0, 50))
@settings(max_examples=60, deadline=None)
def test_local_values_read_like_the_full_array(seed, n, m):
    rng = np.random.default_rng(seed)
    full = np.full(n, np.nan)
    index = np.sort(rng.choice(n, min(m, n), replace=False))
    full[index] = rng.normal(size=index.size)
    full[index[: index.size // 4]] = np.nan  # NaN inside the kept points too
    lv = LocalValues(full[index], index, n, sign=-1)
    ref = -full
    np.testing.assert_array_equal(np.asarray(lv), ref)
    keys = rng.integers(-n, n, size=17)
    np.testing.assert_array_equal(lv[keys], ref[keys])
    k = int(rng.integers(n))
    assert lv[k] == ref[k] or (np.isnan(lv[k]) and np.isnan(ref[k]))
    mask = rng.random(n) < 0.5
    np.testing.assert_array_equal(lv[mask], ref[mask])
    np.testing.assert_array_equal(np.nan_to_num(lv, nan=-np.inf), np.nan_to_num(ref, nan=-np.inf))
    assert len(lv) == n and lv.shape == (n,)
    with pytest.raises(IndexError):
        lv[np.array([n])]


# ------------------------------------------------------- graphs that store no lengths (analyze's)


@given(seed=seeds, n=st.integers(30, 400))
@settings(max_examples=40, deadline=None)
def test_structure_graph_has_the_same_edges_and_float64_lengths(seed, n):
    pts, spacing = _bumpy_sheet(seed, n)
    full = adjacency_voxel(pts, 1.25 * spacing)
    bare = adjacency_voxel(pts, 1.25 * spacing, lengths=False)
    assert (
        bare.data.dtype == np.uint8
        and bare.data.min(initial=1) >= 1
        and bare.data.max(initial=1) <= 254
    )
    # the classes increase with the length (what the median edge relies on)
    coo = sp.coo_matrix(bare)
    order = np.argsort(np.linalg.norm(pts[coo.row] - pts[coo.col], axis=1), kind="stable")
    assert np.all(np.diff(coo.data[order].astype(int)) >= 0)
    np.testing.assert_array_equal(bare.indptr, full.indptr)
    np.testing.assert_array_equal(bare.indices, full.indices)
    ref = _float64_graph(full, pts)
    exact = induced_subgraph(bare, np.arange(n), points=pts)
    assert exact.dtype == np.float64
    np.testing.assert_array_equal(exact.toarray(), ref.toarray())  # bit for bit: numpy's norm here
    if bare.nnz:
        assert edge_median(bare, pts) == np.median(ref.data)
        sources = np.random.default_rng(seed).choice(n, 2, replace=False)
        got = Smoother(bare, points=pts).distances(sources, np.inf)
        np.testing.assert_allclose(
            got, dijkstra(ref, directed=False, indices=sources, min_only=True), rtol=1e-12, atol=0
        )


def test_structure_graph_median_on_ties_and_a_single_length():
    h, w = 40, 50
    rr, cc = np.divmod(np.arange(h * w), w)
    pts = np.column_stack([cc * 0.01, rr * 0.01, np.zeros(h * w)])
    for leaf in (0.0105, 0.013):  # 4-neighbours only (one length), then with the diagonals
        bare = adjacency_voxel(pts, leaf, lengths=False)
        ref = _float64_graph(bare, pts).data
        assert edge_median(bare, pts) == np.median(ref)


def test_structure_graph_with_coincident_points_keeps_its_lengths():
    pts = np.array([[0.0, 0, 0], [0.0, 0, 0], [0.3, 0, 0]])
    g = adjacency_voxel(pts, 0.7, lengths=False)
    assert g.data.dtype == np.float32  # the floor edge needs a stored length
    assert g[0, 1] == float(np.float32(MIN_EDGE_FRACTION * 0.7))


def test_structure_graph_without_points_is_an_error():
    pts, spacing = _bumpy_sheet(1, 100)
    bare = adjacency_voxel(pts, 1.25 * spacing, lengths=False)
    with pytest.raises(ValueError, match="stores no edge lengths"):
        Smoother(bare).distances([0], 1.0)
    with pytest.raises(ValueError, match="give the points"):
        edge_median(bare)
