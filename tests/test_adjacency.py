"""Tests of curvskel.adjacency: brute-force voxel 26-adjacency and hand-built pixel grids."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components

from curvskel.adjacency import MIN_EDGE_FRACTION, adjacency_grid, adjacency_voxel
from strategies import clouds, random_graph, seeds


def _edges(g) -> set[tuple[int, int]]:
    """Stored (i, j) entries with i < j, explicit zeros included."""
    coo = sp.coo_matrix(g)
    return {(int(i), int(j)) for i, j in zip(coo.row, coo.col, strict=True) if i < j}


def _brute_voxel_edges(points, leaf, valid=None):
    """i ~ j iff their voxels floor((p - min) / leaf) differ by at most 1 on each axis, i != j."""
    n = len(points)
    idx = np.arange(n) if valid is None else np.flatnonzero(valid)
    vox = np.floor((points[idx] - points[idx].min(axis=0)) / leaf).astype(np.int64)
    close = np.abs(vox[:, None, :] - vox[None, :, :]).max(axis=-1) <= 1
    a, b = np.nonzero(np.triu(close, k=1))
    return {(int(idx[i]), int(idx[j])) for i, j in zip(a, b, strict=True)}


def _check_weights(g, points):
    coo = sp.coo_matrix(g)
    d = np.linalg.norm(points[coo.row] - points[coo.col], axis=1)
    np.testing.assert_allclose(coo.data, d, rtol=1e-14, atol=0)


def _check_symmetric(g):
    assert (abs(g - g.T) > 0).nnz == 0
    assert g.diagonal().max(initial=0) == 0


# --------------------------------------------------------------------- voxel


@pytest.mark.parametrize("seed, n, leaf", [(0, 200, 0.1), (1, 300, 0.25), (2, 100, 0.05), (3, 50, 2.0)])
def test_voxel_equals_brute_force(seed, n, leaf):
    pts = np.random.default_rng(seed).random((n, 3))
    g = adjacency_voxel(pts, leaf)
    assert g.shape == (n, n)
    assert _edges(g) == _brute_voxel_edges(pts, leaf)
    _check_symmetric(g)
    _check_weights(g, pts)
    assert g.nnz == 2 * len(_edges(g))  # no duplicated entries


@given(cloud=clouds(min_points=5, max_points=80), leaf=st.floats(0.05, 1.0))
@settings(max_examples=40)
def test_voxel_property_brute_force(cloud, leaf):
    g = adjacency_voxel(cloud, leaf)
    assert _edges(g) == _brute_voxel_edges(cloud, leaf)
    _check_symmetric(g)
    # points closer than a leaf differ by < leaf on every axis, so by <= 1 voxel
    d = np.linalg.norm(cloud[:, None] - cloud[None], axis=-1)
    a, b = np.nonzero(np.triu(d < leaf, k=1))
    assert {(int(i), int(j)) for i, j in zip(a, b, strict=True)} <= _edges(g)


def test_voxel_with_invalid_points():
    rng = np.random.default_rng(4)
    pts = rng.random((150, 3))
    valid = rng.random(150) < 0.6
    pts[~valid] = np.nan
    g = adjacency_voxel(pts, 0.2, valid=valid)
    assert _edges(g) == _brute_voxel_edges(pts, 0.2, valid)
    deg = np.diff(g.tocsr().indptr)
    assert np.all(deg[~valid] == 0)
    assert not np.isin(g.tocsr().indices, np.flatnonzero(~valid)).any()
    empty = adjacency_voxel(pts, 0.2, valid=np.zeros(150, bool))
    assert empty.shape == (150, 150) and empty.nnz == 0


def test_voxel_coincident_points_get_a_tiny_positive_weight():
    pts = np.array([[0.0, 0, 0], [0.0, 0, 0], [0.5, 0, 0], [3.0, 3, 3]])
    leaf = 1.0
    g = adjacency_voxel(pts, leaf).tocsr()
    assert g[0, 1] == pytest.approx(MIN_EDGE_FRACTION * leaf) and g[0, 1] > 0
    assert g[0, 2] == pytest.approx(0.5)
    assert g[3].nnz == 0
    # csgraph sees the coincident pair as connected
    n_comp, labels = connected_components(g, directed=False)
    assert n_comp == 2 and labels[0] == labels[1] == labels[2]


def test_voxel_known_small_layout():
    # leaf 1, min (0.1, 0.1, 0.1): voxels (0,0,0), (1,1,1), (2,0,0), (1,0,0)
    pts = np.array([[0.1, 0.1, 0.1], [1.9, 1.9, 1.9], [2.5, 0.5, 0.5], [1.2, 0.3, 0.3]])
    g = adjacency_voxel(pts, 1.0)
    # 0-1 diagonal neighbours (1,1,1); 0-2 two voxels apart on x; 1-2 (dx 1, dy 1, dz 1)
    # 3 in voxel (1,0,0) touches all three
    assert _edges(g) == {(0, 1), (1, 2), (0, 3), (1, 3), (2, 3)}


def test_voxel_errors():
    pts = np.random.default_rng(0).random((10, 3))
    with pytest.raises(ValueError, match=r"`leaf` must be a finite number > 0; got 0.0"):
        adjacency_voxel(pts, 0.0)
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\); got \(10, 2\)"):
        adjacency_voxel(pts[:, :2], 0.1)
    with pytest.raises(ValueError, match=r"`valid` must have shape \(10,\); got \(9,\)"):
        adjacency_voxel(pts, 0.1, valid=np.ones(9, bool))
    with pytest.raises(ValueError, match=r"`valid` must have shape \(10,\); got \(12,\)"):
        adjacency_voxel(pts, 0.1, valid=np.ones(12, bool))


@pytest.mark.parametrize("leaf", [1e-10, 1e-300])
def test_voxel_leaf_too_small(leaf):
    # 1e-300 gives 1e300 voxels per axis, past int64: the check must come before the cast
    pts = np.random.default_rng(0).random((10, 3))
    with pytest.raises(ValueError, match=rf"`leaf` = {leaf:g} is too small"):
        adjacency_voxel(pts, leaf)


# ---------------------------------------------------------------------- grid


def _grid_points(h, w, spacing=0.01, tilt=(0.0, 0.0)):
    rr, cc = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    x, y = cc.ravel() * spacing, rr.ravel() * spacing
    return np.column_stack([x, y, tilt[0] * x + tilt[1] * y + 1.0])


def _brute_grid_edges(shape, valid, cut=()):
    """8-neighbour pixel pairs, both valid, neither in ``cut``."""
    h, w = shape
    out = set()
    for a in range(h * w):
        for b in range(a + 1, h * w):
            ra, ca, rb, cb = a // w, a % w, b // w, b % w
            if max(abs(ra - rb), abs(ca - cb)) == 1 and valid[a] and valid[b] and a not in cut and b not in cut:
                out.add((a, b))
    return out


def test_grid_full_counts():
    # H x W grid: H(W-1) + (H-1)W axis edges and 2 (H-1)(W-1) diagonals
    h, w = 4, 5
    g = adjacency_grid(_grid_points(h, w), (h, w))
    assert len(_edges(g)) == h * (w - 1) + (h - 1) * w + 2 * (h - 1) * (w - 1)
    assert _edges(g) == _brute_grid_edges((h, w), np.ones(h * w, bool))


def test_grid_invalid_pixels_and_a_jump():
    #   6 x 7 grid, spacing 1 cm, tilted so edge lengths differ; invalid pixels
    #   0, 41 (corners), 12 (row 1, col 5) as NaN, and pixel 24 (row 3, col 3)
    #   one metre behind the others: its 8 edges are ~100 local spacings long.
    h, w = 6, 7
    pts = _grid_points(h, w, tilt=(0.3, -0.2))
    invalid = [0, 12, 41]
    pts[invalid] = np.nan
    pts[24, 2] += 1.0
    g = adjacency_grid(pts, (h, w))
    valid = np.isfinite(pts).all(axis=1)
    assert g.shape == (h * w, h * w)
    assert _edges(g) == _brute_grid_edges((h, w), valid, cut={24})
    _check_symmetric(g)
    _check_weights(g, pts)
    # the same with an explicit mask (coordinates of masked pixels are ignored)
    pts2 = pts.copy()
    pts2[invalid] = 0.0
    g2 = adjacency_grid(pts2, (h, w), valid=valid)
    assert _edges(g2) == _edges(g)


def test_grid_step_discontinuity_splits_the_graph():
    # left half at depth 1 m, right half at 1.5 m: every edge across the step is cut
    h, w = 5, 8
    pts = _grid_points(h, w)
    right = (np.arange(h * w) % w) >= 4
    pts[right, 2] += 0.5
    g = adjacency_grid(pts, (h, w))
    n_comp, labels = connected_components(g, directed=False)
    assert n_comp == 2
    np.testing.assert_array_equal(labels == labels[w - 1], right)
    # a generous jump ratio keeps them (edge 0.5 m vs spacing 1 cm: ratio ~ 50)
    assert connected_components(adjacency_grid(pts, (h, w), jump_ratio=100.0), directed=False)[0] == 1


def test_grid_weights_diagonal_and_axis():
    g = adjacency_grid(_grid_points(3, 3, spacing=0.5), (3, 3)).tocsr()
    assert g[4, 5] == pytest.approx(0.5)
    assert g[4, 8] == pytest.approx(0.5 * np.sqrt(2))
    assert g[0, 8] == 0


def test_grid_errors():
    pts = _grid_points(3, 4)
    with pytest.raises(ValueError, match=r"`points` must have H\*W = 15 rows for shape \(3, 5\); got 12"):
        adjacency_grid(pts, (3, 5))
    with pytest.raises(ValueError, match=r"`jump_ratio` must be a finite number > 0; got -1.0"):
        adjacency_grid(pts, (3, 4), jump_ratio=-1.0)
    with pytest.raises(ValueError, match=r"`shape` must be an integer >= 1; got 0"):
        adjacency_grid(pts, (0, 4))
    with pytest.raises(ValueError, match=r"`valid` must have 12 entries for shape \(3, 4\); got 11"):
        adjacency_grid(pts, (3, 4), valid=np.ones(11, bool))


def test_grid_spacing_is_the_median_step_length_of_the_valid_neighbours():
    """The compiled median (a sorting network) against numpy's median, pixel by pixel, on a
    rough grid with invalid pixels (so pixels have 0 to 8 valid neighbours)."""
    from curvskel.adjacency import _DC, _DR, _SORT8, _STEP, _grid_spacing

    # the network sorts every 0/1 input, hence every input (the 0-1 principle)
    for bits in range(256):
        v = [(bits >> k) & 1 for k in range(8)]
        for a, b in _SORT8:
            v[a], v[b] = min(v[a], v[b]), max(v[a], v[b])
        assert v == sorted(v)
    rng = np.random.default_rng(2)
    h, w = 23, 31
    pts = _grid_points(h, w) + np.column_stack([np.zeros((h * w, 2)), 0.004 * rng.normal(size=h * w)])
    valid = rng.random(h * w) > 0.35
    out = np.empty(h * w)
    _grid_spacing(pts, valid, h, w, out)
    for i in range(h * w):
        r, c = divmod(i, w)
        steps = [np.linalg.norm(pts[i] - pts[(r + dr) * w + c + dc]) / s
                 for dr, dc, s in zip(_DR, _DC, _STEP, strict=True)
                 if 0 <= r + dr < h and 0 <= c + dc < w and valid[(r + dr) * w + c + dc]]
        if not valid[i] or not steps:
            assert np.isnan(out[i])
        else:
            assert out[i] == pytest.approx(np.median(steps), rel=1e-14)


@given(seed=seeds, n=st.integers(1, 60), degree=st.floats(0.0, 8.0), p=st.floats(0.0, 1.0),
       shuffle=st.booleans())
@settings(max_examples=80)
def test_induced_subgraph_equals_scipy_fancy_indexing(seed, n, degree, p, shuffle):
    from curvskel.adjacency import _induced_subgraph

    rng = np.random.default_rng(seed)
    a = random_graph(rng, n, degree)
    a.data = rng.uniform(0.0, 2.0, a.nnz)
    a.data[rng.random(a.nnz) < 0.1] = 0.0  # explicit zeros are kept, as scipy keeps them
    idx = np.flatnonzero(rng.random(n) < p)
    if shuffle:
        idx = rng.permutation(idx)
    expected = a[idx][:, idx]
    for given_as in (a, a.tocoo()):
        got = _induced_subgraph(given_as, idx)
        assert got.shape == expected.shape
        np.testing.assert_array_equal(got.indptr, expected.indptr)
        np.testing.assert_array_equal(got.indices, expected.indices)  # the same entry order
        np.testing.assert_array_equal(got.data, expected.data)
