"""Tests of curvskel.core.adjacency: brute-force voxel 26-adjacency and hand-built pixel grids."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import connected_components

from curvskel._kernels.cellgrid import _around, around_start, around_walk, cell_offsets
from curvskel.core.adjacency import MIN_EDGE_FRACTION, adjacency_grid, adjacency_voxel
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
    """Stored: the lengths rounded to float32; taken back from the points (every edge of the
    induced subgraph on all points): the float64 lengths of numpy's norm."""
    from curvskel._kernels.graph import induced_subgraph

    coo = sp.coo_matrix(g)
    d = np.linalg.norm(points[coo.row] - points[coo.col], axis=1)
    assert g.data.dtype == np.float32
    np.testing.assert_allclose(coo.data, d, rtol=2.0**-24, atol=0)
    exact = sp.coo_matrix(induced_subgraph(g, np.arange(g.shape[0]), points=points))
    np.testing.assert_array_equal(exact.row, coo.row)
    np.testing.assert_array_equal(exact.col, coo.col)
    assert exact.data.dtype == np.float64
    np.testing.assert_allclose(exact.data, d, rtol=1e-15, atol=0)


def _check_symmetric(g):
    assert (abs(g - g.T) > 0).nnz == 0
    assert g.diagonal().max(initial=0) == 0


# --------------------------------------------------------------------- voxel


@pytest.mark.parametrize(
    "seed, n, leaf", [(0, 200, 0.1), (1, 300, 0.25), (2, 100, 0.05), (3, 50, 2.0)]
)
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
            if (
                max(abs(ra - rb), abs(ca - cb)) == 1
                and valid[a]
                and valid[b]
                and a not in cut
                and b not in cut
            ):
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
    assert (
        connected_components(adjacency_grid(pts, (h, w), jump_ratio=100.0), directed=False)[0] == 1
    )


def test_grid_weights_diagonal_and_axis():
    g = adjacency_grid(_grid_points(3, 3, spacing=0.5), (3, 3)).tocsr()
    assert g[4, 5] == pytest.approx(0.5)
    assert g[4, 8] == pytest.approx(0.5 * np.sqrt(2))
    assert g[0, 8] == 0


def test_grid_errors():
    pts = _grid_points(3, 4)
    with pytest.raises(
        ValueError, match=r"`points` must have H\*W = 15 rows for shape \(3, 5\); got 12"
    ):
        adjacency_grid(pts, (3, 5))
    with pytest.raises(ValueError, match=r"`jump_ratio` must be a finite number > 0; got -1.0"):
        adjacency_grid(pts, (3, 4), jump_ratio=-1.0)
    with pytest.raises(ValueError, match=r"`shape` must be an integer >= 1; got 0"):
        adjacency_grid(pts, (0, 4))
    with pytest.raises(
        ValueError, match=r"`valid` must have 12 entries for shape \(3, 4\); got 11"
    ):
        adjacency_grid(pts, (3, 4), valid=np.ones(11, bool))


def test_grid_spacing_is_the_median_step_length_of_the_valid_neighbours():
    """The compiled median (a sorting network) against numpy's median, pixel by pixel, on a
    rough grid with invalid pixels (so pixels have 0 to 8 valid neighbours)."""
    from curvskel._kernels.pixelgraph import _DC, _DR, _SORT8, _STEP, _grid_spacing

    # the network sorts every 0/1 input, hence every input (the 0-1 principle)
    for bits in range(256):
        v = [(bits >> k) & 1 for k in range(8)]
        for a, b in _SORT8:
            v[a], v[b] = min(v[a], v[b]), max(v[a], v[b])
        assert v == sorted(v)
    rng = np.random.default_rng(2)
    h, w = 23, 31
    pts = _grid_points(h, w) + np.column_stack(
        [np.zeros((h * w, 2)), 0.004 * rng.normal(size=h * w)]
    )
    valid = rng.random(h * w) > 0.35
    out = np.empty(h * w)
    _grid_spacing(pts, valid, h, w, out)
    for i in range(h * w):
        r, c = divmod(i, w)
        steps = [
            np.linalg.norm(pts[i] - pts[(r + dr) * w + c + dc]) / s
            for dr, dc, s in zip(_DR, _DC, _STEP, strict=True)
            if 0 <= r + dr < h and 0 <= c + dc < w and valid[(r + dr) * w + c + dc]
        ]
        if not valid[i] or not steps:
            assert np.isnan(out[i])
        else:
            assert out[i] == pytest.approx(np.median(steps), rel=1e-14)


@given(
    seed=seeds,
    n=st.integers(1, 60),
    degree=st.floats(0.0, 8.0),
    p=st.floats(0.0, 1.0),
    shuffle=st.booleans(),
)
@settings(max_examples=80)
def test_induced_subgraph_equals_scipy_fancy_indexing(seed, n, degree, p, shuffle):
    from curvskel._kernels.graph import induced_subgraph

    rng = np.random.default_rng(seed)
    a = random_graph(rng, n, degree)
    a.data = rng.uniform(0.0, 2.0, a.nnz)
    a.data[rng.random(a.nnz) < 0.1] = 0.0  # explicit zeros are kept, as scipy keeps them
    idx = np.flatnonzero(rng.random(n) < p)
    if shuffle:
        idx = rng.permutation(idx)
    expected = a[idx][:, idx]
    for given_as in (a, a.tocoo()):
        got = induced_subgraph(given_as, idx)
        assert got.shape == expected.shape
        np.testing.assert_array_equal(got.indptr, expected.indptr)
        np.testing.assert_array_equal(got.indices, expected.indices)  # the same entry order
        np.testing.assert_array_equal(got.data, expected.data)


# ------------------------------------------------- connectivity: the leaf grown until one piece


def _scipy_largest_fraction(graph, valid) -> float:
    """Fraction of the valid points in the largest connected component (scipy's csgraph)."""
    n_valid = int(np.count_nonzero(valid))
    if n_valid == 0:
        return 0.0
    _, comp = connected_components(graph, directed=False)
    return float(np.bincount(comp[valid]).max()) / n_valid


def _uniform_sheet(seed, n):
    """``n`` uniformly random points on the unit square (z = 0): mean spacing sqrt(1 / n)."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.random((n, 2)), np.zeros(n)])


def _reference_rows(points, leaf, valid=None, *, lengths=True):
    """CSR ``(indptr, indices, data)`` of the octree graph by numpy brute force, in the row
    order adjacency_voxel documents: the other points of the point's own voxel, then those of
    the 26 around in (x, y, z) voxel order, each voxel's points by index; data the float32
    lengths (at least the float32 floor) or the uint8 length classes."""
    n = len(points)
    idx = np.arange(n) if valid is None else np.flatnonzero(valid)
    vox = np.full((n, 3), -10, dtype=np.int64)
    if idx.size:
        vox[idx] = np.floor((points[idx] - points[idx].min(axis=0)) / leaf).astype(np.int64)
    floor = float(
        max(np.float32(MIN_EDGE_FRACTION * leaf), np.finfo(np.float32).smallest_subnormal)
    )
    classes = 254 / (2.0 * np.sqrt(3.0) * leaf)
    indptr, indices, data = [0], [], []
    ok = np.zeros(n, bool)
    ok[idx] = True
    for i in range(n):
        js = (
            np.flatnonzero(ok & (np.abs(vox - vox[i]).max(axis=1) <= 1))
            if ok[i]
            else np.zeros(0, int)
        )
        js = js[js != i]
        own = (vox[js] == vox[i]).all(axis=1)
        js = js[np.lexsort((js, vox[js, 2], vox[js, 1], vox[js, 0], ~own))]
        dx, dy, dz = (points[i] - points[js]).T
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        indices.extend(js.tolist())
        if lengths:
            data.extend(np.maximum(d, floor).astype(np.float32).tolist())
        else:
            data.extend(
                np.where(
                    d < floor, 255, np.minimum((d * classes).astype(np.int64), 253) + 1
                ).tolist()
            )
        indptr.append(len(indices))
    return (
        np.array(indptr),
        np.array(indices, dtype=np.int64),
        np.array(data, np.float32 if lengths else np.uint8),
    )


def _reference_clouds():
    """Small clouds of every layout the octree meets: ``(name, points, valid or None, spacing)``."""
    rng = np.random.default_rng(11)
    g = np.stack(np.meshgrid(np.arange(15), np.arange(15)), -1).reshape(-1, 2) * 0.01
    sheet = np.column_stack(
        [g + rng.uniform(-0.3e-2, 0.3e-2, g.shape), 1e-3 * rng.normal(size=len(g))]
    )
    uniform = rng.random((300, 3))
    clustered = np.concatenate([c + 0.03 * rng.normal(size=(80, 3)) for c in rng.random((4, 3))])
    # a comb: teeth along y joined only by the spine at high y, so pieces merge late in key order
    teeth = [
        np.column_stack([np.full(30, 0.05 * t), np.arange(30) * 0.01, np.zeros(30)])
        for t in range(6)
    ]
    spine = np.column_stack([np.arange(0.0, 0.26, 0.01), np.full(26, 0.3), np.zeros(26)])
    comb = np.concatenate(teeth + [spine])[rng.permutation(206)]
    # Coincident points
    dup = np.concatenate([sheet[:120], sheet[:40], sheet[:40]])[rng.permutation(200)]
    holed = uniform.copy()
    valid = rng.random(300) > 0.3
    holed[~valid] = np.nan
    return [
        ("sheet", sheet, None, 0.01),
        ("uniform", uniform, None, 300 ** (-1 / 3)),
        ("clustered", clustered, None, 0.02),
        ("comb", comb, None, 0.01),
        ("duplicates", dup, None, 0.01),
        ("invalid", holed, valid, 300 ** (-1 / 3)),
    ]


@pytest.mark.parametrize("case", range(6))
def test_graph_and_pieces_equal_brute_force_and_scipy(case):
    """adjacency_voxel's CSR arrays, entry for entry, against the numpy brute force at leaves
    from below to above the spacing (fragmented to connected), float32 lengths and uint8
    classes; the largest piece (found on the voxels) against scipy's connected components of
    the brute-force graph."""
    from curvskel.core.adjacency import _largest_fraction, _leaf_cells, _valid_rows

    name, pts, valid, s = _reference_clouds()[case]
    n_valid = len(pts) if valid is None else int(valid.sum())
    fractions = []
    for leaf in s * np.array([0.3, 0.6, 0.9, 1.3, 2.0, 3.5]):
        ref = None
        for lengths in (True, False):
            indptr, indices, data = _reference_rows(pts, leaf, valid, lengths=lengths)
            g = adjacency_voxel(pts, leaf, valid=valid, lengths=lengths)
            np.testing.assert_array_equal(g.indptr, indptr)
            np.testing.assert_array_equal(g.indices, indices)
            coincident = lengths or np.any(data == 255)  # then float32 lengths all the same
            expected = _reference_rows(pts, leaf, valid)[2] if coincident else data
            assert g.data.dtype == expected.dtype
            np.testing.assert_array_equal(g.data, expected)
            ref = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=g.shape)
        f = _largest_fraction(_leaf_cells(pts, _valid_rows(pts, valid), leaf), n_valid)
        assert f == _scipy_largest_fraction(
            ref, np.ones(len(pts), bool) if valid is None else valid
        )
        fractions.append(f)
    # The leaves span both
    assert fractions[0] < 1.0 and fractions[-1] == 1.0 or name == "clustered"
    if name == "duplicates":
        assert adjacency_voxel(pts, s, lengths=False).data.dtype == np.float32


@pytest.mark.parametrize("case", range(6))
def test_leaf_choice_equals_a_scipy_reference(case):
    """adjacency_connected's tried leaves, fractions, chosen leaf and graph against the growth
    rule of its Notes re-run on scipy's components of the brute-force graphs."""
    from curvskel.core.adjacency import (
        CONNECTED_FRACTION,
        LEAF_STEP_GAIN,
        MAX_LEAF_GROWTH,
        adjacency_connected,
    )

    _, pts, valid, s = _reference_clouds()[case]
    ok = np.ones(len(pts), bool) if valid is None else valid

    def fraction(leaf):
        indptr, indices, _ = _reference_rows(pts, leaf, valid)
        return _scipy_largest_fraction(
            sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(len(pts), len(pts))), ok
        )

    for first in s * np.array([0.3, 0.8]):
        tried = [(first, fraction(first))]
        chosen = tried[0]
        leaf = first
        while chosen[1] < CONNECTED_FRACTION and leaf * np.sqrt(2) <= MAX_LEAF_GROWTH * first * (
            1 + 1e-12
        ):
            leaf *= np.sqrt(2)
            tried.append((leaf, fraction(leaf)))
            if tried[-1][1] < min(LEAF_STEP_GAIN * chosen[1], CONNECTED_FRACTION):
                break
            chosen = tried[-1]
        res = adjacency_connected(pts, first, valid=valid, lengths=False)
        assert res.tried == tried
        assert (res.leaf, res.largest_fraction) == chosen
        g = adjacency_voxel(pts, chosen[0], valid=valid, lengths=False)
        for attr in ("indptr", "indices", "data"):
            np.testing.assert_array_equal(getattr(res.graph, attr), getattr(g, attr))


def test_largest_piece_of_a_cloud_without_valid_points():
    from curvskel.core.adjacency import _largest_fraction, _leaf_cells, adjacency_connected

    pts = np.full((5, 3), np.nan)
    assert _largest_fraction(_leaf_cells(pts, np.zeros(0, np.int64), 0.1), 0) == 0.0
    res = adjacency_connected(pts, 0.1, valid=np.zeros(5, bool))
    assert res.graph.nnz == 0 and res.largest_fraction == 0.0 and len(res.tried) == 5


def test_uniform_random_points_are_fragmented_at_0_6_spacings():
    # 20 000 uniform points, mean spacing s = sqrt(A / N) = 7.07e-3. The 26-connected leaves
    # percolate at about 0.75 s (adjacency_connected's Notes); at 0.6 s the largest piece holds
    # ~1 % of the points (measured 1.035 %), at 1.2 s all but a handful (99.995 %).
    from curvskel.core.adjacency import CONNECTED_FRACTION, _largest_fraction, _leaf_cells

    n = 20_000
    pts = _uniform_sheet(0, n)
    s = np.sqrt(1.0 / n)
    idx = np.arange(n)
    small = _largest_fraction(_leaf_cells(pts, idx, 0.6 * s), n)
    assert small < 0.05
    assert small == _scipy_largest_fraction(adjacency_voxel(pts, 0.6 * s), np.ones(n, bool))
    assert _largest_fraction(_leaf_cells(pts, idx, 1.2 * s), n) >= CONNECTED_FRACTION


@pytest.mark.parametrize(
    "seed",
    [
        6,
        0,
    ],
)
def test_uniform_random_points_get_a_leaf_that_connects_them(seed):
    """adjacency_connected grows 0.6 s by sqrt(2) until the largest piece holds >= 99 %.

    Measured (largest fraction at 0.6 s, 0.849 s, 1.2 s): seed 6 0.0092, 0.97345, 0.9999, leaf
    1.2 s; seed 0 0.01035, 0.9859, 0.99995, leaf 1.2 s (a step reaching 99 % is taken even when
    the piece grew by less than LEAF_STEP_GAIN: before that rule 13 of 16 runs, seeds 0-7 at
    N = 10 000 and 20 000, stopped at 0.980-0.989)."""
    from curvskel.core.adjacency import CONNECTED_FRACTION, adjacency_connected

    n = 20_000
    pts = _uniform_sheet(seed, n)
    s = np.sqrt(1.0 / n)
    res = adjacency_connected(pts, 0.6 * s)
    assert res.tried[0][0] == 0.6 * s and res.tried[0][1] < 0.05  # fragmented first
    # every tried leaf is the previous times sqrt(2), its fraction scipy's
    leaves = np.array([t[0] for t in res.tried])
    np.testing.assert_allclose(leaves[1:] / leaves[:-1], np.sqrt(2.0), rtol=1e-12)
    for leaf, frac in res.tried:
        assert frac == _scipy_largest_fraction(adjacency_voxel(pts, leaf), np.ones(n, bool))
    assert res.largest_fraction >= CONNECTED_FRACTION
    assert res.leaf == leaves[-1] and res.largest_fraction == res.tried[-1][1]


def test_leaf_growth_stops_at_max_leaf_growth():
    # from 0.2 s: 0.2, 0.283, 0.4, 0.566, 0.8 s (= MAX_LEAF_GROWTH x 0.2 s), every step joining
    # pieces (measured 0.0004, 0.00045, 0.0014, 0.0044, 0.938) but none reaching 0.99
    from curvskel.core.adjacency import CONNECTED_FRACTION, MAX_LEAF_GROWTH, adjacency_connected

    n = 20_000
    s = np.sqrt(1.0 / n)
    res = adjacency_connected(_uniform_sheet(0, n), 0.2 * s)
    assert len(res.tried) == 5  # sqrt(2)**4 = 4 = MAX_LEAF_GROWTH
    assert res.leaf == pytest.approx(MAX_LEAF_GROWTH * 0.2 * s, rel=1e-12)
    assert 0.5 < res.largest_fraction < CONNECTED_FRACTION


def _scan_lines(step=0.3e-3, gap=3e-3, size=0.15):
    """Points ``step`` apart along lines ``gap`` apart (a line profiler), z = 0."""
    x, y = np.meshgrid(np.arange(0.0, size, step), np.arange(0.0, size, gap))
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def test_scan_lines_start_fragmented_and_end_connected():
    # 50 lines of 500 points. Mean spacing sqrt(0.3 mm * 3 mm) = 0.949 mm; the first leaf,
    # 1.25 spacings = 1.186 mm, joins each line (0.3 mm steps) but no two: 50 pieces of 1/50.
    # Lines 3 mm apart fall in voxels floor(3 k / leaf) that step by at most 1 (26-adjacent)
    # for every k only once leaf >= 3 mm: 1.186 * sqrt(2)^3 = 3.354 mm, 4 leaves tried.
    from curvskel.core.adjacency import adjacency_connected

    pts = _scan_lines()
    first = 1.25 * np.sqrt(0.3e-3 * 3e-3)
    res = adjacency_connected(pts, first)
    assert res.tried[0] == (first, 1 / 50)
    assert [round(f, 6) for _, f in res.tried] == [0.02, 0.04, 0.08, 1.0]  # measured
    assert res.leaf >= 3e-3 and res.leaf == pytest.approx(first * 2**1.5, rel=1e-12)
    assert res.largest_fraction == 1.0
    assert connected_components(res.graph, directed=False)[0] == 1


def test_two_separate_sheets_keep_the_first_leaf():
    # two equal 50 x 50 grids (1 cm) one metre apart: the first leaf (1.5 cm) joins each sheet,
    # the next (2.1 cm) joins nothing more (still 1/2), so the first is kept
    from curvskel.core.adjacency import adjacency_connected

    g = np.stack(np.meshgrid(np.arange(50) * 0.01, np.arange(50) * 0.01), -1).reshape(-1, 2)
    a = np.column_stack([g, np.zeros(len(g))])
    pts = np.vstack([a, a + [0.0, 0.0, 1.0]])
    res = adjacency_connected(pts, 0.015)
    assert len(res.tried) == 2
    assert res.leaf == 0.015 and res.tried[1][0] == pytest.approx(0.015 * np.sqrt(2))
    assert res.largest_fraction == 0.5 and res.tried[1][1] == 0.5
    n_comp, labels = connected_components(res.graph, directed=False)
    assert n_comp == 2 and len(set(labels[:2500])) == 1 and len(set(labels[2500:])) == 1


def test_connected_graph_is_adjacency_voxel_at_the_chosen_leaf():
    """The returned graph is exactly adjacency_voxel at the returned leaf; invalid points (NaN
    rows, 15 % of the scan lines) stay isolated and out of the fraction's denominator."""
    from curvskel.core.adjacency import adjacency_connected

    pts = _scan_lines(size=0.09)
    rng = np.random.default_rng(3)
    valid = rng.random(len(pts)) > 0.15
    pts[~valid] = np.nan
    first = 1.25 * np.sqrt(0.3e-3 * 3e-3)
    res = adjacency_connected(pts, first, valid=valid)
    assert res.leaf > first  # it grew
    ref = adjacency_voxel(pts, res.leaf, valid=valid)
    for attr in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(res.graph, attr), getattr(ref, attr))
    assert res.largest_fraction == _scipy_largest_fraction(ref, valid)
    assert np.diff(res.graph.indptr)[~valid].max() == 0


@numba.njit
def _walk_disagrees(keys_u, first, offsets, columns):
    """The first cell from ``first`` on where around_walk and _around differ, or -1."""
    a = np.empty(27, dtype=np.int64)
    b = np.empty(27, dtype=np.int64)
    pos = np.empty(9, dtype=np.int64)
    around_start(keys_u, first, columns, pos)
    for c in range(first, keys_u.shape[0]):
        m = _around(keys_u, c, offsets, a)
        if around_walk(keys_u, c, columns, pos, b) != m:
            return c
        for t in range(m):
            if a[t] != b[t]:
                return c
    return -1


@pytest.mark.parametrize("seed", range(20))
def test_around_walk_finds_the_cells_around_in_order(seed):
    # the column walk (adjacency's lookup) must give what the binary searches give: the same
    # occupied cells, in cell_offsets order, for cells visited in increasing order from any
    # start, on sparse and dense grids (long gaps make the pointers binary-search)
    rng = np.random.default_rng(seed)
    dims = np.array([int(rng.integers(3, 12)) for _ in range(3)], dtype=np.int64)
    cells = np.stack(np.meshgrid(*[np.arange(1, d - 1) for d in dims], indexing="ij"), -1).reshape(
        -1, 3
    )
    keep = cells[rng.random(len(cells)) < rng.choice([0.05, 0.3, 0.9])]
    keys_u = np.unique((keep[:, 0] * dims[1] + keep[:, 1]) * dims[2] + keep[:, 2])
    if keys_u.size == 0:
        return
    offsets = cell_offsets(dims)
    assert _walk_disagrees(keys_u, int(rng.integers(len(keys_u))), offsets, offsets[::3]) == -1
