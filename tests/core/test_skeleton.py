"""Tests of curvskel.core.skeleton on grid graphs of known geometry, against scipy and analytic lengths."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from curvskel.core.adjacency import adjacency_grid
from curvskel.core.reference import Plane
from curvskel.core.skeleton import N_PATHS, Skeleton, curvature_skeleton
from strategies import seeds

SQRT2 = np.sqrt(2.0)


def _grid(h, w, spacing):
    """Flat organized grid: pixel (r, c) at (c * spacing, r * spacing, 0)."""
    rr, cc = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    return np.column_stack([cc.ravel() * spacing, rr.ravel() * spacing, np.zeros(h * w)])


def _grid4(h, w, spacing):
    """4-connected grid graph with edge weight ``spacing``, built by hand."""
    ids = np.arange(h * w).reshape(h, w)
    a = np.concatenate([ids[:, :-1].ravel(), ids[:-1, :].ravel()])
    b = np.concatenate([ids[:, 1:].ravel(), ids[1:, :].ravel()])
    data = np.full(2 * a.size, float(spacing))
    return sp.csr_matrix(
        (data, (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(h * w, h * w)
    )


def _boundary(region, adjacency):
    """Region points with a graph neighbour outside the region (brute force on the dense matrix)."""
    dense = adjacency.toarray() != 0
    inside = np.zeros(adjacency.shape[0], bool)
    inside[region] = True
    return np.array([i for i in region if (dense[i] & ~inside).any()], dtype=np.int64)


def _validate_path(adjacency, skel: Skeleton, path, length, points):
    """networkx-style ``validate_path``: contiguous, simple, inside, and of the reported length
    (the float64 distances between its points; the graph stores them rounded to float32)."""
    dense = adjacency.toarray()
    path = np.asarray(path)
    assert path[0] == skel.critical
    assert np.isin(path, skel.region).all()
    assert len(set(path.tolist())) == len(path)
    weights = dense[path[:-1], path[1:]]
    assert np.all(weights > 0), "consecutive points must be adjacent"
    steps = np.linalg.norm(np.diff(points[path], axis=0), axis=1)
    assert steps.sum() == pytest.approx(length, rel=1e-12, abs=1e-15)
    assert weights.sum() == pytest.approx(length, rel=1e-6)  # the stored float32 weights


def _masked_dijkstra(adjacency, region, source, points=None):
    """scipy Dijkstra on the graph with every edge touching a non-region point removed; with
    ``points``, its edges weighted by their float64 lengths (numpy's norm), not the stored
    (float32) weights: a plain float64 computation."""
    if points is not None:
        coo = sp.coo_matrix(adjacency)
        length = np.linalg.norm(points[coo.row] - points[coo.col], axis=1)
        adjacency = sp.csr_matrix((length, (coo.row, coo.col)), shape=coo.shape)
    keep = np.zeros(adjacency.shape[0])
    keep[region] = 1.0
    d = sp.diags(keep)
    masked = sp.csr_matrix(d @ adjacency @ d)
    return dijkstra(masked, directed=False, indices=source)[region]


def _octile(dr, dc, spacing):
    """8-connected grid distance: max(|dr|,|dc|) - min steps straight plus min diagonal ones."""
    a, b = np.abs(dr), np.abs(dc)
    return spacing * (np.maximum(a, b) + (SQRT2 - 1) * np.minimum(a, b))


# -------------------------------------------------------------- analytic lengths


@pytest.mark.parametrize("critical_rc", [(5, 7), (1, 1), (8, 3)])
def test_octile_distances_on_8_grid(critical_rc):
    h, w, s = 10, 14, 0.02
    pts = _grid(h, w, s)
    adj = adjacency_grid(pts, (h, w))
    rr, cc = np.divmod(np.arange(h * w), w)
    # region: the rectangle rows 1..8, cols 1..12 (convex: an octile path stays inside)
    region = np.flatnonzero((rr >= 1) & (rr <= 8) & (cc >= 1) & (cc <= 12))
    critical = critical_rc[0] * w + critical_rc[1]
    boundary = _boundary(region, adj)
    skel = curvature_skeleton(pts, adj, region, critical, boundary)
    expected = _octile(rr[region] - critical_rc[0], cc[region] - critical_rc[1], s)
    np.testing.assert_allclose(skel.distance, expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(
        skel.distance, _masked_dijkstra(adj, region, critical, pts), rtol=1e-12
    )
    np.testing.assert_array_equal(skel.region, region)
    np.testing.assert_array_equal(skel.boundary_indices, boundary)


def test_manhattan_distances_on_4_grid():
    h, w, s = 7, 9, 0.5
    pts = _grid(h, w, s)
    adj = _grid4(h, w, s)
    region = np.arange(h * w)
    critical = 3 * w + 4
    skel = curvature_skeleton(pts, adj, region, critical, [0, w - 1, h * w - 1])
    rr, cc = np.divmod(region, w)
    np.testing.assert_allclose(skel.distance, s * (np.abs(rr - 3) + np.abs(cc - 4)), rtol=1e-12)
    for t, p, length in zip(skel.targets, skel.paths, skel.lengths, strict=True):
        _validate_path(adj, skel, p, length, pts)
        assert p[-1] == t
        # A shortest 4-path has |dr|+|dc| steps
        assert len(p) == abs(t // w - 3) + abs(t % w - 4) + 1


def test_paths_never_leave_the_region():
    # 6 x 7 grid, 4-connected, spacing 1; a wall at column 3, rows 0-3, is outside the region:
    #   . . C # T . .      from C (0,2) to T (0,4) the path must go down to row 4,
    #   . . . # . . .      across and up: 4 + 2 + 4 = 10; through the wall it would be 2
    #   . . . # . . .
    #   . . . # . . .
    #   . . . . . . .
    #   . . . . . . .
    h, w = 6, 7
    pts = _grid(h, w, 1.0)
    adj = _grid4(h, w, 1.0)
    wall = [r * w + 3 for r in range(4)]
    region = np.setdiff1d(np.arange(h * w), wall)
    critical, target = 2, 4
    skel = curvature_skeleton(pts, adj, region, critical, [target])
    assert skel.length_to(target) == pytest.approx(10.0)
    assert dijkstra(adj, indices=critical)[target] == pytest.approx(2.0)
    assert skel.lengths[0] == pytest.approx(10.0)
    _validate_path(adj, skel, skel.paths[0], 10.0, pts)
    assert not np.isin(skel.paths[0], wall).any()
    np.testing.assert_allclose(
        skel.distance, _masked_dijkstra(adj, region, critical, pts), rtol=1e-12
    )


# ------------------------------------------------------------------ disc region


def _disc_setup(radius_px=12, spacing=0.01, size=31):
    pts = _grid(size, size, spacing)
    adj = adjacency_grid(pts, (size, size))
    rr, cc = np.divmod(np.arange(size * size), size)
    c0 = size // 2
    region = np.flatnonzero((rr - c0) ** 2 + (cc - c0) ** 2 <= radius_px**2)
    critical = c0 * size + c0
    return pts, adj, region, critical, _boundary(region, adj)


def test_disc_all_paths_valid_and_equal_scipy():
    pts, adj, region, critical, boundary = _disc_setup()
    skel = curvature_skeleton(pts, adj, region, critical, boundary)
    np.testing.assert_allclose(
        skel.distance, _masked_dijkstra(adj, region, critical, pts), rtol=1e-12
    )
    assert len(skel.paths) == N_PATHS
    assert np.isin(skel.targets, boundary).all()
    for t, p, length in zip(skel.targets, skel.paths, skel.lengths, strict=True):
        assert p[-1] == t
        _validate_path(adj, skel, p, length, pts)
        assert length == pytest.approx(skel.length_to(int(t)), rel=1e-15)
    # path_to works for every region point, and its length is the Dijkstra distance
    for pos, i in enumerate(region):
        _validate_path(adj, skel, skel.path_to(int(i)), skel.distance[pos], pts)
    assert skel.path_to(critical).tolist() == [critical]
    assert skel.predecessor[np.searchsorted(region, critical)] == -1


@pytest.mark.parametrize("n_paths", [12, 5, 1])
def test_disc_targets_spread_in_angle(n_paths):
    pts, adj, region, critical, boundary = _disc_setup()
    # in-plane axes x, y given explicitly, so angles are atan2(dy, dx)
    plane = Plane(
        np.zeros(3), np.array([0.0, 0, 1]), np.array([[1.0, 0, 0], [0, 1.0, 0]]), 0.0, len(region)
    )
    skel = curvature_skeleton(pts, adj, region, critical, boundary, n_paths=n_paths, plane=plane)
    d = pts[boundary] - pts[critical]
    angle = np.arctan2(d[:, 1], d[:, 0])
    # one boundary step: the widest angular gap between consecutive boundary points
    srt = np.sort(angle)
    step = np.max(np.diff(np.concatenate([srt, [srt[0] + 2 * np.pi]])))
    assert step < 0.2
    width = 2 * np.pi / n_paths
    assert len(skel.targets) == n_paths
    tpos = np.searchsorted(boundary, skel.targets)
    np.testing.assert_array_equal(boundary[tpos], skel.targets)
    reach = skel.distance[np.searchsorted(region, boundary)]
    sector = np.minimum(((angle + np.pi) // width).astype(int), n_paths - 1)
    for k in tpos:
        # each target is the farthest-reaching boundary point of its angular sector
        same = sector == sector[k]
        assert reach[k] == pytest.approx(reach[same].max(), rel=1e-12)
    assert sorted(sector[tpos].tolist()) == list(range(n_paths))  # one per sector
    # listed in order of angle around the critical point
    assert np.all(np.diff(angle[tpos]) > 0)


def test_disc_default_plane_spreads_targets():
    # with the region's own PCA plane the in-plane axes are some rotation of x, y:
    # the 12 targets are still 30 degrees apart, up to a boundary step each side
    pts, adj, region, critical, boundary = _disc_setup()
    skel = curvature_skeleton(pts, adj, region, critical, boundary)
    d = pts[skel.targets] - pts[critical]
    angle = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.concatenate([angle, [angle[0] + 2 * np.pi]]))
    # one target per 30-degree sector (of some rotation): neighbours are at most two
    # sectors apart, plus a boundary step
    assert len(skel.targets) == 12
    assert gaps.max() <= 2 * 2 * np.pi / 12 + 0.2


@given(seed=seeds, n_paths=st.integers(1, 20))
@settings(max_examples=25)
def test_property_random_region_paths(seed, n_paths):
    # random connected-ish blob on a 12 x 12 8-grid with random z: weights vary
    rng = np.random.default_rng(seed)
    h = w = 12
    pts = _grid(h, w, 0.1)
    pts[:, 2] = 0.02 * rng.normal(size=h * w)
    adj = adjacency_grid(pts, (h, w), jump_ratio=1e3)
    region = np.flatnonzero(rng.random(h * w) < 0.7)
    critical = int(rng.choice(region))
    boundary = _boundary(region, adj)
    skel = curvature_skeleton(pts, adj, region, critical, boundary, n_paths=n_paths)
    ref = _masked_dijkstra(adj, region, critical, pts)
    np.testing.assert_allclose(skel.distance, ref, rtol=1e-12)
    reach = np.isfinite(ref)
    # only reachable boundary points are kept
    np.testing.assert_array_equal(skel.boundary_indices, np.intersect1d(boundary, region[reach]))
    assert len(skel.targets) <= n_paths and len(skel.paths) == len(skel.targets)
    for t, p, length in zip(skel.targets, skel.paths, skel.lengths, strict=True):
        assert p[-1] == t and t in skel.boundary_indices
        _validate_path(adj, skel, p, length, pts)
    for pos in np.flatnonzero(reach):
        _validate_path(adj, skel, skel.path_to(int(region[pos])), ref[pos], pts)


# ------------------------------------------------------------- edge cases, errors


def test_unreachable_and_foreign_boundary_points():
    # two separate 3 x 3 blocks on a 3 x 7 4-grid (column 3 not in the region)
    h, w = 3, 7
    pts = _grid(h, w, 1.0)
    adj = _grid4(h, w, 1.0)
    rr, cc = np.divmod(np.arange(h * w), w)
    region = np.flatnonzero(cc != 3)
    critical = 1 * w + 1
    far = 1 * w + 6  # in the region, other block
    foreign = 1 * w + 3  # not in the region
    skel = curvature_skeleton(pts, adj, region, critical, [0, far, foreign])
    np.testing.assert_array_equal(skel.boundary_indices, [0])
    np.testing.assert_array_equal(skel.targets, [0])
    assert np.isinf(skel.length_to(far))
    with pytest.raises(ValueError, match=rf"point {far} cannot be reached from the critical point"):
        skel.path_to(far)
    with pytest.raises(ValueError, match=rf"point {foreign} is not in this region"):
        skel.path_to(foreign)
    with pytest.raises(ValueError, match=rf"point {foreign} is not in this region"):
        skel.length_to(foreign)
    with pytest.raises(ValueError, match=r"point 999 is not in this region"):
        skel.length_to(999)


def test_no_boundary_gives_no_paths():
    pts = _grid(3, 3, 1.0)
    skel = curvature_skeleton(pts, _grid4(3, 3, 1.0), np.arange(9), 4, [])
    assert skel.targets.size == 0 and skel.paths == [] and skel.lengths.size == 0
    np.testing.assert_allclose(skel.distance, [2, 1, 2, 1, 0, 1, 2, 1, 2])


def test_errors():
    pts = _grid(3, 3, 1.0)
    adj = _grid4(3, 3, 1.0)
    with pytest.raises(ValueError, match=r"the critical point 8 is not in the region"):
        curvature_skeleton(pts, adj, [0, 1, 2, 3], 8, [0])
    with pytest.raises(ValueError, match=r"the critical point 99 is not in the region"):
        curvature_skeleton(pts, adj, [0, 1, 2, 3], 99, [0])
    with pytest.raises(ValueError, match=r"`n_paths` must be an integer >= 1; got 0"):
        curvature_skeleton(pts, adj, [0, 1, 2, 3], 1, [0], n_paths=0)
