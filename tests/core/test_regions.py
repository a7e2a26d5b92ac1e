"""Tests of curvskel.core.regions.grow_regions and boundary_points against plain reference implementations.

(find_regions is tested elsewhere.)
"""

from __future__ import annotations

import heapq
from collections import deque

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from curvskel.core.regions import boundary_points, grow_regions
from strategies import graphs_with_curvature, random_graph, seeds


def _reference_grow(curvature, adjacency, seed_threshold, boundary_threshold):
    """The paper's loop, written out: pop the highest unlabelled seed from a
    priority queue, breadth-first grow its region over adjacent points with
    curvature >= boundary_threshold, label regions 0, 1, ... in pop order."""
    c = np.asarray(curvature, float)
    n = c.size
    dense = adjacency.toarray() != 0
    grow = np.isfinite(c) & (c >= boundary_threshold)
    labels = np.full(n, -1, dtype=np.int64)
    heap = [(-c[i], i) for i in range(n) if np.isfinite(c[i]) and c[i] >= seed_threshold]
    heapq.heapify(heap)
    label = 0
    while heap:
        _, s = heapq.heappop(heap)
        if labels[s] != -1:
            continue
        labels[s] = label
        queue = deque([s])
        while queue:
            i = queue.popleft()
            for j in np.flatnonzero(dense[i]):
                if grow[j] and labels[j] == -1:
                    labels[j] = label
                    queue.append(j)
        label += 1
    return labels


def _reference_boundary(mask, adjacency):
    dense = adjacency.toarray() != 0
    m = np.asarray(mask, bool)
    return np.array([bool(m[i] and (dense[i] & ~m).any()) for i in range(m.size)])


def _radial_grid(size=21):
    """8-connected grid graph and each pixel's distance (in pixels) from the centre."""
    ids = np.arange(size * size).reshape(size, size)
    rows, cols = [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = ids[: size - dy, max(0, -dx) : size - max(0, dx)]  # pixel (y, x) ...
        b = ids[dy:, max(0, dx) : size - max(0, -dx)]  # ... and (y + dy, x + dx)
        rows.append(a.ravel())
        cols.append(b.ravel())
    r, c = np.concatenate(rows), np.concatenate(cols)
    adj = sp.csr_matrix(
        (np.ones(2 * r.size), (np.concatenate([r, c]), np.concatenate([c, r]))),
        shape=(size * size, size * size),
    )
    yy, xx = np.divmod(np.arange(size * size), size)
    half = size // 2
    return adj, np.hypot(yy - half, xx - half)


# --------------------------------------------------------------- grow_regions


@given(data=graphs_with_curvature(), seed_t=st.floats(0.3, 0.95), frac=st.floats(0.0, 1.0))
@settings(max_examples=50)
def test_grow_equals_priority_queue_bfs(data, seed_t, frac):
    adjacency, curvature = data
    boundary_t = frac * seed_t
    got = grow_regions(curvature, adjacency, seed_threshold=seed_t, boundary_threshold=boundary_t)
    assert got.dtype == np.int32
    np.testing.assert_array_equal(got, _reference_grow(curvature, adjacency, seed_t, boundary_t))


@pytest.mark.parametrize("seed", range(5))
def test_grow_regions_are_connected_disjoint_and_ordered(seed):
    rng = np.random.default_rng(seed)
    n = 200
    adjacency = random_graph(rng, n, 2.5)
    c = rng.random(n) ** 2
    labels = grow_regions(c, adjacency, seed_threshold=0.7, boundary_threshold=0.3)
    np.testing.assert_array_equal(labels, _reference_grow(c, adjacency, 0.7, 0.3))
    n_lab = labels.max() + 1
    assert n_lab >= 2
    # labels 0..L-1 all used, each region holds a seed, is above the boundary level,
    # and its maximum curvature decreases with the label
    peaks = [c[labels == k].max() for k in range(n_lab)]
    assert all(p >= 0.7 for p in peaks)
    assert np.all(np.diff(peaks) < 0)
    assert np.all(c[labels >= 0] >= 0.3)
    # every seed is in a region; no edge joins two regions, nor a region and a
    # growable point left outside
    assert np.all(labels[c >= 0.7] >= 0)
    coo = sp.coo_matrix(adjacency)
    la, lb = labels[coo.row], labels[coo.col]
    assert np.all((la == lb) | (la < 0) | (lb < 0))
    assert not np.any((la >= 0) & (lb < 0) & (c[coo.col] >= 0.3))


def test_hysteresis_joins_centre_ring_and_rim():
    # A smooth dent seen in curvature: bottom (r < 2) high, inflection ring
    # (2 <= r < 5) low but above the boundary level, rim (5 <= r < 7) high, flat outside.
    adj, r = _radial_grid()
    c = np.select([r < 2, r < 5, r < 7], [0.9, 0.3, 0.8], default=0.05)
    one = grow_regions(c, adj, seed_threshold=0.5, boundary_threshold=0.2)
    np.testing.assert_array_equal(one, np.where(r < 7, 0, -1))
    # with the boundary level above the ring, bottom and rim are two regions,
    # the bottom (max 0.9) first
    two = grow_regions(c, adj, seed_threshold=0.5, boundary_threshold=0.4)
    np.testing.assert_array_equal(two, np.select([r < 2, (r >= 5) & (r < 7)], [0, 1], default=-1))
    # a ring below the seed level never seeds on its own
    ring_only = np.where((r >= 2) & (r < 5), 0.3, 0.05)
    np.testing.assert_array_equal(
        grow_regions(ring_only, adj, seed_threshold=0.5, boundary_threshold=0.2), -1
    )


def test_grow_nan_and_equal_thresholds():
    # chain 0-1-2-3-4: the NaN at 2 cuts it
    adj = sp.csr_matrix(np.eye(5, k=1) + np.eye(5, k=-1))
    c = np.array([0.9, 0.6, np.nan, 0.6, 0.8])
    np.testing.assert_array_equal(
        grow_regions(c, adj, seed_threshold=0.6, boundary_threshold=0.6), [0, 0, -1, 1, 1]
    )
    np.testing.assert_array_equal(
        grow_regions(np.full(5, np.nan), adj, seed_threshold=0.5, boundary_threshold=0.1), [-1] * 5
    )


def test_grow_explicit_zero_is_not_an_edge():
    a = sp.csr_matrix((np.zeros(2), ([0, 1], [1, 0])), shape=(3, 3))
    assert a.nnz == 2
    got = grow_regions([0.9, 0.8, 0.1], a, seed_threshold=0.5, boundary_threshold=0.5)
    np.testing.assert_array_equal(got, [0, 1, -1])


def test_grow_errors():
    adj = sp.csr_matrix((4, 4))
    with pytest.raises(
        ValueError, match=r"`boundary_threshold` \(0.5\) must not exceed `seed_threshold` \(0.2\)"
    ):
        grow_regions(np.zeros(4), adj, seed_threshold=0.2, boundary_threshold=0.5)
    with pytest.raises(ValueError, match=r"`adjacency` must have shape \(5, 5\); got \(4, 4\)"):
        grow_regions(np.zeros(5), adj, seed_threshold=0.5, boundary_threshold=0.2)


# ------------------------------------------------------------ boundary_points


@given(seed=seeds, n=st.integers(1, 60), degree=st.floats(0.0, 5.0), p=st.floats(0.0, 1.0))
@settings(max_examples=50)
def test_boundary_points_brute_force(seed, n, degree, p):
    rng = np.random.default_rng(seed)
    adjacency = random_graph(rng, n, degree)
    adjacency.data *= rng.uniform(0.1, 2.0, adjacency.nnz)  # weights do not matter
    mask = rng.random(n) < p
    got = boundary_points(mask, adjacency)
    assert got.dtype == np.bool_
    np.testing.assert_array_equal(got, _reference_boundary(mask, adjacency))


def test_boundary_points_of_a_disc():
    # on the 8-connected grid, the boundary of the digital disc r <= 5 is the set of
    # its pixels with an 8-neighbour at r > 5
    adj, r = _radial_grid()
    mask = r <= 5
    got = boundary_points(mask, adj)
    size = 21
    yy, xx = np.divmod(np.arange(size * size), size)
    expected = np.zeros(size * size, bool)
    for i in np.flatnonzero(mask):
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if np.hypot(yy[i] + dy - 10, xx[i] + dx - 10) > 5:
                    expected[i] = True
    np.testing.assert_array_equal(got, expected)
    assert got[mask].sum() < mask.sum() and not got[~mask].any()


def test_boundary_points_explicit_zero_and_whole_graph():
    a = sp.csr_matrix((np.array([0.0, 0.0, 1.0, 1.0]), ([0, 1, 1, 2], [1, 0, 2, 1])), shape=(3, 3))
    # the stored 0 between 0 and 1 is not an edge; 1-2 is
    np.testing.assert_array_equal(boundary_points([True, False, False], a), [False, False, False])
    np.testing.assert_array_equal(boundary_points([False, True, False], a), [False, True, False])
    # a mask covering everything has no boundary
    assert not boundary_points(np.ones(3, bool), a).any()


# ------------------------------------------- compiled graph primitives of the footprint search


@given(
    seed=seeds,
    n=st.integers(1, 80),
    degree=st.floats(0.0, 6.0),
    n_src=st.integers(1, 60),
    limit=st.floats(0.1, 5.0),
)
@settings(max_examples=60)
def test_bounded_distances_equal_scipy_dijkstra(seed, n, degree, n_src, limit):
    from scipy.sparse.csgraph import dijkstra

    from curvskel._kernels.graph import Smoother

    rng = np.random.default_rng(seed)
    a = random_graph(rng, n, degree)
    a.data = rng.uniform(0.1, 2.0, a.nnz)
    a = sp.csr_matrix(a.maximum(a.T))  # symmetric weights, as the adjacency builders make them
    # Repeated ones, and (many of them) sources inside the source set
    sources = rng.integers(0, n, n_src)
    expected = dijkstra(a, directed=False, indices=sources, limit=limit, min_only=True)
    got = Smoother(a, 1).distances(sources, limit)
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(expected))
    np.testing.assert_allclose(got[np.isfinite(got)], expected[np.isfinite(expected)], rtol=1e-14)


@given(seed=seeds, n=st.integers(1, 80), degree=st.floats(0.0, 6.0), passes=st.integers(0, 4))
@settings(max_examples=60)
def test_ring_mean_equals_the_sparse_matrix_average(seed, n, degree, passes):
    from curvskel._kernels.graph import Smoother

    rng = np.random.default_rng(seed)
    a = random_graph(rng, n, degree)
    values = rng.normal(size=n) * 10.0 ** rng.integers(-3, 4)
    smoother = Smoother(a, passes)
    got = smoother(values)
    # the mean over the point and its graph ring, `passes` times: (I + pattern) / (degree + 1)
    ring = (sp.eye(n) + (a != 0)).tocsr()
    expected = values.copy()
    for _ in range(passes):
        expected = (ring @ expected) / np.asarray(ring.sum(axis=1)).ravel()
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(values).max())
    # the whole cloud at once gives exactly what the same computation on all its points gives
    np.testing.assert_array_equal(got, smoother.local(values, np.arange(n)))


@given(
    seed=seeds,
    n=st.integers(1, 80),
    degree=st.floats(0.0, 4.0),
    p=st.floats(0.0, 1.0),
    steps=st.integers(0, 4),
)
@settings(max_examples=60)
def test_component_and_expand_equal_scipy(seed, n, degree, p, steps):
    from scipy.sparse.csgraph import connected_components

    from curvskel._kernels.graph import Smoother

    rng = np.random.default_rng(seed)
    a = random_graph(rng, n, degree)
    mask = rng.random(n) < p
    start = int(rng.integers(0, n))
    smoother = Smoother(a, steps)
    got = smoother.component(mask, start)
    if not mask[start]:
        assert got.size == 0
    else:
        idx = np.flatnonzero(mask)
        _, comp = connected_components(a[idx][:, idx], directed=False)
        np.testing.assert_array_equal(got, idx[comp == comp[np.searchsorted(idx, start)]])
    # steps graph steps out of the mask: every point within `steps` hops (matrix powers)
    reach = mask.astype(np.float64)
    hop = (a != 0).astype(np.float64)
    for _ in range(steps):
        reach = reach + hop @ reach
    np.testing.assert_array_equal(smoother.expand(mask), reach > 0)
    assert not smoother._seen.any()  # the component search leaves its scratch clean


@pytest.mark.parametrize("kind", ["uniform", "few_values", "outliers", "lognormal"])
def test_exact_median_selection_equals_numpy(kind):
    from curvskel._kernels.stats import median

    rng = np.random.default_rng(3)
    make = {
        "uniform": lambda n: rng.random(n),
        "few_values": lambda n: rng.integers(0, 5, n).astype(float),
        "outliers": lambda n: np.concatenate([np.ones(n), [0.0, 1e9]]),
        "lognormal": lambda n: np.exp(rng.normal(0, 10, n)),
    }[kind]
    for n in (1, 2, 3, 1000, 65537, 200001, 200002):
        v = make(n)
        before = v.copy()
        assert median(v) == float(np.median(v))
        np.testing.assert_array_equal(v, before)  # the values (a graph's weights) are not reordered


def test_column_bounds_and_mean_equal_numpy_bit_for_bit():
    from curvskel._kernels.stats import bounds, column_mean

    rng = np.random.default_rng(4)
    for n in (1, 2, 17, 5000, 40001):
        # survey-scale offsets: the summation order shows in the last bits
        p = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-3, 4) + rng.normal(size=3) * 1e6
        lo, hi = bounds(p)
        np.testing.assert_array_equal(lo, p.min(axis=0))
        np.testing.assert_array_equal(hi, p.max(axis=0))
        np.testing.assert_array_equal(column_mean(p), p.mean(axis=0))
        ij = np.floor(p[:, :2]).astype(np.int64)
        np.testing.assert_array_equal(bounds(ij)[1], ij.max(axis=0))


# ----------------------------------------- find_regions: degenerate and two-surface rejections


def _tilted_exact_grid(depth=0.0):
    """A 101 x 101 grid, 2 mm, exactly flat (or with a Gaussian dent of ``depth``, sigma 10 mm,
    at its centre), turned by a random rotation and moved to (100, -50, 20) m (survey-like
    coordinates: round-off ~1e-14 m); a fake curvature field 1 in the disc r < 20 mm, else 0."""
    from strategies import rotation_from_quaternion

    rot = rotation_from_quaternion(np.random.default_rng(0).normal(size=4))
    g = np.arange(-50, 51) * 0.002
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    local = np.column_stack([x, y, -depth * np.exp(-(x**2 + y**2) / (2 * 0.01**2))])
    pts = local @ rot.T + np.array([100.0, -50.0, 20.0])
    curvature = (np.hypot(x, y) < 0.02).astype(np.float64)
    return pts, curvature, rot[:, 2]


def _find_on_grid(pts, curvature, up):
    from curvskel.core.adjacency import adjacency_voxel
    from curvskel.core.regions import find_regions

    graph = adjacency_voxel(pts, 0.0025)
    return find_regions(
        pts, curvature, graph, seed_threshold=0.5, boundary_threshold=0.1, radius=0.008, up=up
    )


def test_exactly_flat_tilted_grid_is_degenerate_not_a_deformation():
    """No noise at all: the reference ring's residual is 0, so the depth limit (3 x noise) is 0
    and any round-off would be 'significant'. The heights are float64 round-off of 100 m
    coordinates (< 1e-12 m here), below ROUNDOFF_HEIGHT x 100 m = 1e-10 m: degenerate."""
    from curvskel.core.reference import fit_plane

    pts, curvature, up = _tilted_exact_grid()
    assert np.abs(fit_plane(pts, up=up).height(pts)).max() < 1e-12  # the data: flat to round-off
    search = _find_on_grid(pts, curvature, up)
    assert search.regions == []
    assert search.rejected["degenerate"] == 1
    assert sum(v for k, v in search.rejected.items() if k != "degenerate") == 0
    assert search.candidates.max() == 0  # there was one candidate: the disc


@pytest.mark.parametrize("depth", [1e-4, 1e-7])
def test_exact_grid_with_a_real_dent_is_found(depth):
    """The control: the same exact grid with a dent 0.1 mm or 0.1 um deep (1e3 x above the
    round-off bound) is one region whose depth is the dent's (measured -9.906e-5 and -9.906e-8:
    the quadric at the bottom over its 2-ring, 0.94 % shallow on the 10 mm Gaussian)."""
    pts, curvature, up = _tilted_exact_grid(depth)
    search = _find_on_grid(pts, curvature, up)
    assert len(search.regions) == 1 and "degenerate" not in search.rejected
    region = search.regions[0]
    assert region.sign == -1
    assert region.depth == pytest.approx(-depth, rel=0.02)


_SP = 0.003  # the table and box sampling step
_BOX = (0.0, 0.1, -0.05, 0.05)  # x0, x1, y0, y1 of the 10 x 10 cm box, 0.1 m high
_DENT_X = -0.025  # a dent on the table, 25 mm from the box's wall at x = 0


def _grid(x0, x1, y0, y1):
    x, y = np.meshgrid(np.arange(x0, x1 + 1e-9, _SP), np.arange(y0, y1 + 1e-9, _SP))
    return x.ravel(), y.ravel()


def _table_scene(with_box):
    """A 30 x 30 cm table (z = 0) sampled every 3 mm, with a Gaussian dent (5 mm deep, sigma
    10 mm) at (-25 mm, 0) and 0.1 mm noise; with a box: the table under it removed, its top
    (z = 0.1 m) and its four walls sampled too (so the graph climbs them). The fake curvature
    candidate is the table's disc r < 15 mm around the dent."""
    rng = np.random.default_rng(1)
    x, y = _grid(-0.15, 0.15, -0.15, 0.15)
    under = (x > _BOX[0]) & (x < _BOX[1]) & (y > _BOX[2]) & (y < _BOX[3])
    keep = ~under if with_box else np.ones(x.size, bool)
    parts = [np.column_stack([x[keep], y[keep], np.zeros(keep.sum())])]
    if with_box:
        bx, by = _grid(*_BOX)
        parts.append(np.column_stack([bx, by, np.full(bx.size, 0.1)]))
        z = np.arange(_SP, 0.1 - 1e-9, _SP)
        for xw in _BOX[:2]:
            yy, zz = np.meshgrid(np.arange(_BOX[2], _BOX[3] + 1e-9, _SP), z)
            parts.append(np.column_stack([np.full(yy.size, xw), yy.ravel(), zz.ravel()]))
        for yw in _BOX[2:]:
            xx, zz = np.meshgrid(np.arange(_BOX[0], _BOX[1] + 1e-9, _SP), z)
            parts.append(np.column_stack([xx.ravel(), np.full(xx.size, yw), zz.ravel()]))
    pts = np.vstack(parts)
    table = pts[:, 2] == 0.0
    r2 = (pts[:, 0] - _DENT_X) ** 2 + pts[:, 1] ** 2
    pts[table, 2] -= 0.005 * np.exp(-r2[table] / (2 * 0.01**2))
    pts[:, 2] += 1e-4 * rng.normal(size=len(pts))
    curvature = ((r2 < 0.015**2) & table).astype(np.float64)
    return pts, curvature, table


@pytest.mark.parametrize(
    "scale",
    [
        0.07,
        0.08,
    ],
)
def test_ring_straddling_table_and_box_is_rejected(scale):
    """Scale 70 mm: the reference ring, graph distances (scale, 2 scale + 3 edges] from the
    candidate (scipy's Dijkstra below, the rule of _measure), reaches 25 - 15 = 10 mm to the
    wall, up its 100 mm and 35 mm onto the box top: measured 7.3 % of the ring on the top and
    28 % on the wall (the rejected counts printed: {'rim_not_one_surface': 1}, the rest 0). Its heights' 5-95 % range (0 to 0.1 m) is far above half the 5 mm depth:
    'rim_not_one_surface'. Without the box the same candidate is a 4.9 mm dent."""
    from scipy.sparse.csgraph import dijkstra

    from curvskel.core.adjacency import adjacency_voxel
    from curvskel.core.regions import find_regions

    pts, curvature, table = _table_scene(with_box=True)
    graph = adjacency_voxel(pts, 1.25 * _SP)
    reach = 2 * scale + 3 * np.median(graph.data)
    d = dijkstra(
        graph,
        directed=False,
        indices=np.flatnonzero(curvature > 0),
        min_only=True,
        limit=reach * (1 + 1e-9),
    )
    ring = (d > scale) & (d <= reach)
    top = pts[:, 2] > 0.099
    # More than the 5 % percentile on the box top: measured 0.073, 0.087
    assert top[ring].mean() > 0.05
    assert table[ring].mean() > 0.5  # most of it on the table
    search = find_regions(
        pts,
        curvature,
        graph,
        seed_threshold=0.5,
        boundary_threshold=0.1,
        radius=scale,
        up=(0.0, 0.0, 1.0),
    )
    assert search.regions == []
    assert search.rejected["rim_not_one_surface"] == 1
    assert sum(search.rejected.values()) == 1

    pts, curvature, _ = _table_scene(with_box=False)
    graph = adjacency_voxel(pts, 1.25 * _SP)
    search = find_regions(
        pts,
        curvature,
        graph,
        seed_threshold=0.5,
        boundary_threshold=0.1,
        radius=scale,
        up=(0.0, 0.0, 1.0),
    )
    assert "rim_not_one_surface" not in search.rejected and len(search.regions) == 1
    assert search.regions[0].depth == pytest.approx(-0.005, rel=0.05)  # measured -4.88, -4.86 mm


@pytest.mark.parametrize("amplitude, want_degree", [(0.5e-3, 3), (1e-3, 4)])
def test_local_reference_climbs_the_polynomial_ladder_only_as_far_as_the_noise(
    amplitude, want_degree
):
    """A reference ring (annulus 45-75 mm, 2 000 points, noise 0.1 mm) on several bases: a
    plane stays a plane (its residual is the noise); a cylinder R 0.5 m takes the quadric; an
    egg-crate wave (wavelength 200 mm) that no quadric follows takes the lowest polynomial
    degree leaving at most CURVED_RIM_SIGMAS noise deviations, found independently by numpy
    least squares on the explicit monomials (0.5 mm: residuals 1.81, 1.60, 1.15 sigma for
    degrees 1-3, a cubic; 1 mm: 3.30, 2.77, 1.64, 1.06, a quartic); white noise of 1 mm,
    which no smooth surface explains, keeps the plane."""
    from curvskel.core.footprint import CURVED_RIM_SIGMAS, MAX_REFERENCE_DEGREE, _local_reference
    from curvskel.core.reference import fit_plane

    rng = np.random.default_rng(11)
    r = np.sqrt(rng.uniform(0.045**2, 0.075**2, 2000))
    t = rng.uniform(0, 2 * np.pi, 2000)
    x, y = r * np.cos(t), r * np.sin(t)
    sigma = 1e-4
    noise = rng.normal(0.0, sigma, x.size)
    k = 2 * np.pi / 0.2
    wave = amplitude * np.cos(k * x + 0.7) * np.cos(k * y + 0.3) + noise
    candidate = np.column_stack([0.01 * rng.standard_normal((50, 2)), np.zeros(50)])

    def degree_of(z):
        pts = np.column_stack([x, y, z])
        ref = _local_reference(pts, fit_plane(pts, up=(0, 0, 1)), sigma, candidate)
        return 1 if ref.quadric is None else {6: 2, 10: 3, 15: 4}[len(ref.quadric)]

    def lstsq_residual(z, degree):
        terms = [(d - j, j) for d in range(degree + 1) for j in range(d + 1)]
        a = np.column_stack([(x / 0.075) ** p * (y / 0.075) ** q for p, q in terms])
        res = z - a @ np.linalg.lstsq(a, z, rcond=None)[0]
        return 1.4826 * np.median(np.abs(res - np.median(res)))

    assert degree_of(noise) == 1
    assert degree_of(0.5 - np.sqrt(0.5**2 - x**2) + noise) == 2
    assert lstsq_residual(wave, 2) > CURVED_RIM_SIGMAS * sigma
    want = next(
        d
        for d in range(3, MAX_REFERENCE_DEGREE + 1)
        if lstsq_residual(wave, d) <= CURVED_RIM_SIGMAS * sigma
    )
    assert want == want_degree
    assert degree_of(wave) == want
    assert degree_of(rng.normal(0.0, 1e-3, x.size)) == 1


def test_a_curved_reference_that_would_extrapolate_is_no_reference():
    """A ring on one side of its candidate (the rest occluded: a depth frame's shadow) fitted by
    a quadric: over the ring (a half annulus 45-75 mm on a cylinder R 0.5 m, noise 0.1 mm) the
    quadric departs from the ring's plane by at most ~5.6 mm (75^2 / 2R / 2 about the plane),
    but over a candidate 0.3 m away on the other side it would depart by ~90 mm (x^2 / 2R):
    an extrapolation, so the plane is the reference. The same quadric around a candidate in
    the ring's middle is kept (it interpolates)."""
    from curvskel.core.footprint import CURVED_REFERENCE_REACH, _extrapolates, _local_reference
    from curvskel.core.reference import fit_plane

    rng = np.random.default_rng(5)
    sigma = 1e-4
    r = np.sqrt(rng.uniform(0.045**2, 0.075**2, 2000))
    t = rng.uniform(0.5 * np.pi, 1.5 * np.pi, 2000)  # x <= 0 only
    x, y = r * np.cos(t), r * np.sin(t)
    pts = np.column_stack([x, y, x**2 / 1.0 + rng.normal(0.0, sigma, x.size)])
    plane = fit_plane(pts, up=(0, 0, 1))
    inside = np.column_stack([0.01 * rng.standard_normal((50, 2)) - [0.06, 0.0], np.zeros(50)])
    inside[:, 2] = inside[:, 0] ** 2
    far = inside + [0.36, 0.0, 0.0]
    far[:, 2] = far[:, 0] ** 2
    kept = _local_reference(pts, plane, sigma, inside)
    assert kept.quadric is not None and len(kept.quadric) == 6  # the cylinder's quadric
    assert not _extrapolates(kept, pts, inside, sigma)
    # the same fit read 0.3 m out: its departure there is the parabola's, ~x^2
    flat = fit_plane(pts, up=(0, 0, 1))
    departure = np.abs(flat.height(far) - kept.height(far))
    ring = np.abs(flat.height(pts) - kept.height(pts))
    assert departure.max() > 10 * CURVED_REFERENCE_REACH * ring.max()
    assert _extrapolates(kept, pts, far, sigma)
    assert _local_reference(pts, plane, sigma, far).quadric is None


@pytest.mark.parametrize("seed", range(6))
def test_mask_components_number_pieces_as_scipy_does(seed):
    """The compiled pieces of a graph restricted to a mask are scipy's connected components of
    the induced subgraph (stored zeros removed), label for label: the same numbering, in the
    order of each piece's smallest point, which breaks ties between equal peaks in grow_regions."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from curvskel._kernels.graph import mask_components

    rng = np.random.default_rng(seed)
    n = 3000
    rows = rng.integers(0, n, 4000)
    cols = np.clip(rows + rng.integers(-40, 41, 4000), 0, n - 1)  # local edges: many pieces
    w = rng.integers(1, 4, 4000).astype(np.float32)
    a = sp.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    a = (a + a.T).tocsr()
    a.data[a.data <= 1] = 0  # stored zeros (symmetric, as the values are): no edges
    assert (a.data == 0).any()
    mask = rng.random(n) > 0.3
    labels = np.empty(n, dtype=np.int32)
    count = mask_components(a.indptr, a.indices, a.data, mask, labels)
    idx = np.flatnonzero(mask)
    sub = a[idx][:, idx]
    sub.eliminate_zeros()
    want_count, want = connected_components(sub, directed=False)
    assert count == want_count
    np.testing.assert_array_equal(labels[idx], want)
    assert (labels[~mask] == -1).all()


def test_find_regions_takes_the_thresholds_median_and_sigma_as_it_would_measure_them():
    """``analyze`` hands ``find_regions`` its thresholds' curvature median and sigma (``survey``)
    instead of having them measured again: they equal numpy's median and 1.4826 MAD of the
    finite curvature exactly, and the search finds the same regions, depths and rejections."""
    from curvskel.core.adjacency import adjacency_connected
    from curvskel.core.curvature import compute_curvature
    from curvskel.core.neighbors import neighbors_knn
    from curvskel.core.regions import RegionNumbers, find_regions
    from curvskel.core.threshold import hysteresis_thresholds
    from curvskel.simulate import Bump, dented_sheet

    sheet = dented_sheet(
        [Bump((0.04, -0.03), -0.008, (0.01, 0.01)), Bump((-0.04, 0.04), -0.005, (0.008, 0.008))],
        size=(0.2, 0.2),
        spacing=0.002,
        noise=0.00005,
        rng=5,
    )
    pts = sheet.cloud.points
    c = compute_curvature(pts, neighbors_knn(pts, 20), direction=(0.0, 0.0, 1.0)).curvature
    rule = hysteresis_thresholds(c)
    finite = c[np.isfinite(c)]
    assert rule.median == np.median(finite)
    assert rule.sigma == 1.4826 * np.median(np.abs(finite - np.median(finite)))
    graph = adjacency_connected(pts, 1.5 * 0.002).graph
    kw = dict(
        seed_threshold=rule.seed, boundary_threshold=rule.boundary, radius=0.008, up=(0.0, 0.0, 1.0)
    )
    measured = find_regions(pts, c, graph, **kw)
    given = find_regions(
        pts, c, graph, survey=RegionNumbers(median=rule.median, sigma=rule.sigma), **kw
    )
    assert len(measured.regions) == 2  # both dents
    assert given.rejected == measured.rejected
    for a, b in zip(given.regions, measured.regions, strict=True):
        np.testing.assert_array_equal(a.indices, b.indices)
        assert a.depth == b.depth
