"""Tests of curvskel.core.neighbors against brute-force numpy references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curvskel.core._spacing import SPACING_SAMPLE
from curvskel.core.neighbors import (
    Neighborhoods,
    neighbors_knn,
    neighbors_radius,
    neighbors_window,
    point_spacing,
)
from strategies import clouds, seeds


def _rows(nb: Neighborhoods) -> list[list[int]]:
    return [sorted(int(j) for j in nb[i]) for i in range(nb.n_points)]


def _brute_knn(points, k, valid=None):
    """k smallest distances by a full sort; invalid points excluded and given []."""
    n = len(points)
    ok = np.ones(n, bool) if valid is None else np.asarray(valid, bool)
    idx = np.flatnonzero(ok)
    out = [[] for _ in range(n)]
    for i in idx:
        d = np.linalg.norm(points[idx] - points[i], axis=1)
        out[i] = sorted(int(j) for j in idx[np.argsort(d, kind="stable")[:k]])
    return out


def _brute_radius(points, radius, valid=None):
    n = len(points)
    ok = np.ones(n, bool) if valid is None else np.asarray(valid, bool)
    out = [[] for _ in range(n)]
    for i in np.flatnonzero(ok):
        d = np.linalg.norm(points - points[i], axis=1)
        out[i] = [int(j) for j in np.flatnonzero(ok & (d <= radius))]
    return out


def _brute_window(valid, shape, window):
    h, w = shape
    grid = np.asarray(valid, bool).reshape(h, w)
    half = window // 2
    out = []
    for r in range(h):
        for c in range(w):
            if not grid[r, c]:
                out.append([])
                continue
            out.append(
                [
                    rr * w + cc
                    for rr in range(max(0, r - half), min(h, r + half + 1))
                    for cc in range(max(0, c - half), min(w, c + half + 1))
                    if grid[rr, cc]
                ]
            )
    return out


# ----------------------------------------------------------------------------- knn


@pytest.mark.parametrize("seed, n, k", [(0, 60, 3), (1, 200, 10), (2, 150, 30), (3, 40, 40)])
def test_knn_equals_brute_force_sort(seed, n, k):
    pts = np.random.default_rng(seed).random((n, 3))
    nb = neighbors_knn(pts, k)
    assert nb.method == "knn" and nb.parameters == {"k": k}
    assert nb.n_points == n
    np.testing.assert_array_equal(nb.sizes, np.full(n, k))
    assert _rows(nb) == _brute_knn(pts, k)


def test_knn_includes_the_point_itself_first():
    pts = np.random.default_rng(4).random((100, 3))
    nb = neighbors_knn(pts, 7)
    # distance 0 to itself is strictly the smallest when points are distinct
    np.testing.assert_array_equal([nb[i][0] for i in range(100)], np.arange(100))


def test_knn_with_invalid_points():
    rng = np.random.default_rng(5)
    pts = rng.random((80, 3))
    valid = rng.random(80) < 0.7
    pts[~valid] = np.nan  # invalid pixels of an organized cloud hold NaN
    nb = neighbors_knn(pts, 6, valid=valid)
    rows = _rows(nb)
    assert rows == _brute_knn(pts, 6, valid)
    assert all(rows[i] == [] for i in np.flatnonzero(~valid))
    assert not np.isin(nb.indices, np.flatnonzero(~valid)).any()


@given(cloud=clouds(min_points=10, max_points=60), k=st.integers(3, 10))
@settings(max_examples=30)
def test_knn_property_distances_are_the_k_smallest(cloud, k):
    # Tie-robust form of the brute-force check: the k-th returned distance
    # equals the k-th smallest distance, and every returned one is <= it.
    nb = neighbors_knn(cloud, k)
    for i in range(len(cloud)):
        d_all = np.sort(np.linalg.norm(cloud - cloud[i], axis=1))
        d_nb = np.linalg.norm(cloud[nb[i]] - cloud[i], axis=1)
        assert len(set(nb[i].tolist())) == k
        np.testing.assert_allclose(np.sort(d_nb), d_all[:k], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("kind", ["survey_sheet", "blob", "clusters", "line", "grid_ties"])
def test_knn_cell_grid_equals_kdtree(kind):
    """The cell-grid k-NN against scipy's kd-tree on whole clouds: a sheet at survey offsets,
    a 3-D blob with sparse tails (rows the grid cannot settle go to the kd-tree), dense
    clusters (more candidates than the filter's buffer), a line, an exact grid (ties)."""
    from scipy.spatial import cKDTree

    from curvskel._kernels.knn import knn_rows

    rng = np.random.default_rng(11)
    k = 12
    if kind == "survey_sheet":
        pts = np.column_stack([rng.random((4000, 2)), 0.002 * rng.normal(size=4000)]) + [
            4e5,
            5e6,
            90.0,
        ]
    elif kind == "blob":
        pts = rng.normal(size=(4000, 3))
    elif kind == "clusters":
        pts = np.vstack([rng.random((3000, 3)), 0.5 + 1e-4 * rng.normal(size=(600, 3))])
    elif kind == "line":
        pts = np.column_stack([rng.random(2000), np.zeros(2000), np.zeros(2000)])
    else:
        g = np.stack(np.meshgrid(np.arange(40.0), np.arange(50.0)), -1).reshape(-1, 2)
        pts = np.column_stack([g, np.zeros(len(g))]) * 0.01
    nb = neighbors_knn(pts, k)
    table = nb.indices.reshape(-1, k)
    dist, index = cKDTree(pts).query(pts, k=k + 1)
    np.testing.assert_array_equal(table[:, 0], np.arange(len(pts)))  # the point itself first
    got = np.linalg.norm(pts[table] - pts[:, None], axis=2)
    np.testing.assert_array_equal(got, dist[:, :k])  # the k smallest distances, in order
    if kind != "grid_ties":  # no ties: the same points in the same order as the kd-tree
        np.testing.assert_array_equal(table, index[:, :k])
    out = np.empty((len(pts), k), dtype=np.int32)
    rest = knn_rows(pts, np.arange(len(pts)), k, out)
    # the grid settles nearly every row itself (a Gaussian blob's sparse tails go to the tree)
    assert rest.size < (0.15 if kind == "blob" else 0.05) * len(pts)


# -------------------------------------------------------------------------- radius


@pytest.mark.parametrize("seed, n, radius", [(0, 100, 0.05), (1, 200, 0.2), (2, 50, 2.0)])
def test_radius_equals_brute_force_norm(seed, n, radius):
    pts = np.random.default_rng(seed).random((n, 3))
    nb = neighbors_radius(pts, radius)
    assert nb.method == "radius" and nb.parameters == {"radius": radius, "search": "cell-grid"}
    assert _rows(nb) == _brute_radius(pts, radius)
    # each row is led by the point itself
    np.testing.assert_array_equal([nb[i][0] for i in range(n)], np.arange(n))


def test_radius_isolated_point_lists_only_itself():
    pts = np.array([[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]])
    nb = neighbors_radius(pts, 0.5)
    assert _rows(nb) == [[0, 1], [0, 1], [2]]


def test_radius_with_invalid_points():
    rng = np.random.default_rng(6)
    pts = rng.random((90, 3))
    valid = rng.random(90) < 0.6
    pts[~valid] = np.nan
    nb = neighbors_radius(pts, 0.25, valid=valid)
    assert _rows(nb) == _brute_radius(pts, 0.25, valid)
    assert not np.isin(nb.indices, np.flatnonzero(~valid)).any()
    np.testing.assert_array_equal(nb.sizes[~valid], 0)


@given(cloud=clouds(min_points=5, max_points=60), radius=st.floats(0.05, 1.5))
@settings(max_examples=30)
def test_radius_property_brute_force(cloud, radius):
    nb = neighbors_radius(cloud, radius)
    d = np.linalg.norm(cloud[:, None, :] - cloud[None, :, :], axis=-1)
    for i in range(len(cloud)):
        got = set(nb[i].tolist())
        # points within rounding of the radius may go either way (ties aside)
        sure_in = set(np.flatnonzero(d[i] <= radius * (1 - 1e-12)).tolist())
        maybe = set(np.flatnonzero(d[i] <= radius * (1 + 1e-12)).tolist())
        assert sure_in <= got <= maybe
        assert i in got


# -------------------------------------------------------------------------- window

#   pixel ids of the 3 x 4 grid      validity (x = invalid)
#    0  1  2  3                       .  x  .  .
#    4  5  6  7                       .  .  .  .
#    8  9 10 11                       .  .  x  .
_VALID_3x4 = np.array([1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 0, 1], dtype=bool)
# Hand-built 3x3 windows: valid pixels within one row and one column, row-major.
_WINDOW3_3x4 = [
    [0, 4, 5],
    [],
    [2, 3, 5, 6, 7],
    [2, 3, 6, 7],
    [0, 4, 5, 8, 9],
    [0, 2, 4, 5, 6, 8, 9],
    [2, 3, 5, 6, 7, 9, 11],
    [2, 3, 6, 7, 11],
    [4, 5, 8, 9],
    [4, 5, 6, 8, 9],
    [],
    [6, 7, 11],
]


def test_window_hand_built_reference():
    nb = neighbors_window(_VALID_3x4, (3, 4), 3)
    assert nb.method == "window" and nb.parameters == {"window": 3}
    assert [nb[i].tolist() for i in range(12)] == _WINDOW3_3x4
    assert not np.isin(nb.indices, [1, 10]).any()


def test_window_5_covers_whole_small_grid():
    # every pixel of a 3 x 4 grid is within 2 rows and 2 columns of pixel 5 (row 1, col 1)
    nb = neighbors_window(_VALID_3x4, (3, 4), 5)
    assert nb[5].tolist() == [0, 2, 3, 4, 5, 6, 7, 8, 9, 11]
    assert [nb[i].tolist() for i in range(12)] == _brute_window(_VALID_3x4, (3, 4), 5)


@given(seed=seeds, h=st.integers(1, 9), w=st.integers(1, 9), window=st.sampled_from([3, 5, 7]))
@settings(max_examples=30)
def test_window_property_brute_force(seed, h, w, window):
    valid = np.random.default_rng(seed).random(h * w) < 0.7
    nb = neighbors_window(valid, (h, w), window)
    assert [nb[i].tolist() for i in range(h * w)] == _brute_window(valid, (h, w), window)


# ------------------------------------------------------------------------- spacing


#: Interior point of a square grid of step h: its 24 nearest others are the rest of
#: its 5 x 5 block, the farthest a corner at sqrt(8) h, so the density estimate
#: pi d^2 / (24 - 1/3) per point gives a spacing of sqrt(8 pi / (24 - 1/3)) h = 1.031 h
#: (the points of the border, with larger discs, are fewer than half).
GRID_SPACING_FACTOR = np.sqrt(8 * np.pi / (24 - 1 / 3))


@pytest.mark.parametrize("h", [0.013, 1.0, 250.0])
def test_point_spacing_regular_grid(h):
    ii, jj = np.meshgrid(np.arange(25), np.arange(30), indexing="ij")
    pts = np.column_stack([ii.ravel() * h, jj.ravel() * h, np.full(ii.size, 3.0)])
    assert point_spacing(pts) == pytest.approx(GRID_SPACING_FACTOR * h, rel=1e-12)


def test_point_spacing_sampled_large_grid_and_duplicates():
    # more than SPACING_SAMPLE points: the sampled estimate is still exact on a grid
    side = int(np.ceil(np.sqrt(SPACING_SAMPLE))) + 5
    ii, jj = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    pts = np.column_stack([ii.ravel() * 0.5, jj.ravel() * 0.5, np.zeros(ii.size)])
    assert len(pts) > SPACING_SAMPLE
    assert point_spacing(pts) == pytest.approx(GRID_SPACING_FACTOR * 0.5, rel=1e-12)
    # every point twice: duplicates count as points, twice the density. The 24 nearest
    # others are the twin, 8 + 8 at steps 1 and sqrt(2), and 7 of the 8 at step 2, so
    # the spacing is sqrt(4 pi / (24 - 1/3)) h = 0.729 h (~ 1.031 h / sqrt(2)).
    ii, jj = np.meshgrid(np.arange(20), np.arange(20), indexing="ij")
    small = np.column_stack([ii.ravel() * 0.5, jj.ravel() * 0.5, np.zeros(ii.size)])
    assert point_spacing(np.vstack([small, small])) == pytest.approx(
        np.sqrt(4 * np.pi / (24 - 1 / 3)) * 0.5, rel=1e-12
    )


@pytest.mark.parametrize("sampling", ["grid", "jittered", "poisson", "random"])
def test_point_spacing_does_not_depend_on_the_sampling_pattern(sampling):
    """The same density sampled four ways: the mean spacing sqrt(A / N) within 4 %,
    where the nearest-neighbour distance ranges from 0.5 (random) to 1 (grid) of it."""
    from curvskel.simulate._camera import sample_poisson, sample_uniform

    gen = np.random.default_rng(4)
    size, s = 0.3, 0.002
    if sampling in ("grid", "jittered"):
        g = (np.arange(int(size / s)) + 0.5) * s
        x, y = np.meshgrid(g, g)
        xy = np.column_stack([x.ravel(), y.ravel()])
        if sampling == "jittered":
            xy = xy + gen.uniform(-0.5, 0.5, xy.shape) * s
    else:
        xy = (sample_poisson if sampling == "poisson" else sample_uniform)((size, size), s, gen)
    pts = np.column_stack([xy, 1e-4 * gen.standard_normal(len(xy))])
    truth = np.sqrt(size * size / len(pts))
    assert point_spacing(pts) == pytest.approx(truth, rel=0.04)


def test_scan_lines_spacing_and_noise_are_measured_on_two_dimensional_neighbourhoods():
    """Points 0.3 mm apart along lines 3 mm apart: the 25 and 12 nearest points lie on one
    line (collinear), so both estimates grow the neighbourhood until it spans several lines."""
    from curvskel.core.neighbors import planar_rows
    from curvskel.core.scale import estimate_noise

    gen = np.random.default_rng(2)
    lines = [
        np.column_stack([np.full(400, x), np.arange(400) * 3e-4]) for x in np.arange(40) * 3e-3
    ]
    xy = np.vstack(lines)
    sigma = 5e-5
    pts = np.column_stack([xy, sigma * gen.standard_normal(len(xy))])
    truth = np.sqrt(np.ptp(xy[:, 0]) * np.ptp(xy[:, 1]) / len(pts))  # 0.949 mm
    assert point_spacing(pts) == pytest.approx(truth, rel=0.06)
    # the 12-point fit along one line sees no noise at all (the old failure)
    assert estimate_noise(pts) == pytest.approx(sigma, rel=0.1)
    _, _, k = planar_rows(pts, np.arange(len(pts)), np.arange(0, len(pts), 7), 12)
    assert k > 12


def test_spacing_and_noise_from_the_cell_grid_equal_the_kdtree_computation():
    """The sampled nearest neighbours of the scale estimates come from the cell grid (outliers
    far off the sheet from the kd-tree): the same numbers as the plain kd-tree computation."""
    from scipy.spatial import cKDTree

    from curvskel._kernels.eigen import pca_rows as _pca
    from curvskel.core._nearest import nearest_rows
    from curvskel.core._spacing import PLANAR_RATIO, SPACING_K
    from curvskel.core.scale import NOISE_K, estimate_noise

    rng = np.random.default_rng(12)
    n = SPACING_SAMPLE + 5000
    pts = np.column_stack([rng.random((n, 2)), 0.001 * rng.normal(size=n)]) + [3e5, 2e6, 40.0]
    pts[:50] += rng.normal(size=(50, 3))  # outliers: rows the grid leaves to the kd-tree
    idx = np.arange(n)
    tree = cKDTree(pts)

    def planar(centres, k):
        # the rule of planar_rows, on kd-tree rows: k doubled (2k - 1) until the median
        # middle-to-largest principal variance reaches PLANAR_RATIO
        while True:
            _, nn = tree.query(pts[centres], k=k)
            evals = np.empty((len(nn), 3))
            _pca(pts, np.arange(0, nn.size + 1, k), nn.reshape(-1), evals, np.empty((len(nn), 3)))
            if np.median(evals[:, 1] / evals[:, 2]) >= PLANAR_RATIO:
                return nn, evals, k
            k = 2 * k - 1

    at = np.random.default_rng(0).choice(n, SPACING_SAMPLE, replace=False)
    nn, _, k = planar(at, SPACING_K)
    far = np.linalg.norm(pts[nn[:, -1]] - pts[at], axis=1)
    want = np.sqrt(np.pi * np.median(far**2 / (k - 1 - 1 / 3)))
    assert point_spacing(pts, rng=0) == pytest.approx(want, rel=1e-12)
    centres = np.random.default_rng(0).choice(n, 20_000, replace=False)
    _, evals, k = planar(centres, NOISE_K)
    assert estimate_noise(pts, rng=0) == pytest.approx(
        np.sqrt(np.median(evals[:, 0]) * k / (k - 3)), rel=1e-12
    )
    # Outliers
    rows = nearest_rows(pts, idx, NOISE_K, np.empty((50, NOISE_K), dtype=np.int64), np.arange(50))
    np.testing.assert_array_equal(rows, cKDTree(pts).query(pts[:50], k=NOISE_K)[1])


def test_point_spacing_uses_only_valid_points():
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.1, 0, 0], [np.nan, 0, 0]])
    valid = np.array([True, True, False, False])
    assert point_spacing(pts, valid=valid) == pytest.approx(1.0)


# -------------------------------------------------------------------------- errors


def test_errors_k():
    pts = np.random.default_rng(0).random((10, 3))
    with pytest.raises(ValueError, match=r"`k` must be an integer >= 3; got 2"):
        neighbors_knn(pts, 2)
    with pytest.raises(
        ValueError, match=r"`k` must not exceed the number of valid points \(10\); got 11"
    ):
        neighbors_knn(pts, 11)
    valid = np.arange(10) < 4
    with pytest.raises(ValueError, match=r"number of valid points \(4\); got 5"):
        neighbors_knn(pts, 5, valid=valid)
    with pytest.raises(TypeError, match=r"`k` must be an integer"):
        neighbors_knn(pts, 3.5)


@pytest.mark.parametrize("radius", [0.0, -1.0, np.nan, np.inf])
def test_errors_radius(radius):
    pts = np.random.default_rng(0).random((10, 3))
    with pytest.raises(ValueError, match=r"`radius` must be a finite number > 0"):
        neighbors_radius(pts, radius)


def test_errors_window():
    with pytest.raises(ValueError, match=r"`window` must be odd \(3, 5, 7 \.\.\.\); got 4"):
        neighbors_window(np.ones(12, bool), (3, 4), 4)
    with pytest.raises(ValueError, match=r"`window` must be an integer >= 3; got 1"):
        neighbors_window(np.ones(12, bool), (3, 4), 1)
    with pytest.raises(
        ValueError, match=r"`valid` must have 12 entries for shape \(3, 4\); got 11"
    ):
        neighbors_window(np.ones(11, bool), (3, 4), 3)
    with pytest.raises(ValueError, match=r"`shape` must be an integer >= 1; got 0"):
        neighbors_window(np.ones(12, bool), (0, 4), 3)


@pytest.mark.parametrize("func, arg", [(neighbors_knn, 3), (neighbors_radius, 0.1)])
def test_errors_shapes(func, arg):
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\); got \(10, 2\)"):
        func(np.zeros((10, 2)), arg)
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\); got \(30,\)"):
        func(np.zeros(30), arg)
    pts = np.random.default_rng(0).random((10, 3))
    with pytest.raises(ValueError, match=r"`valid` must have shape \(10,\); got \(9,\)"):
        func(pts, arg, valid=np.ones(9, bool))
    bad = pts.copy()
    bad[3] = np.nan
    with pytest.raises(
        ValueError, match=r"1 point\(s\) with NaN or infinite coordinates \(first at index 3\)"
    ):
        func(bad, arg)
    with pytest.raises(ValueError, match=r"`points` marked valid must have finite coordinates"):
        func(bad, arg, valid=np.ones(10, bool))


def test_errors_point_spacing():
    with pytest.raises(ValueError, match=r"at least 2 valid points are needed .*; got 1"):
        point_spacing(np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"all valid points coincide"):
        point_spacing(np.ones((5, 3)))


# --- organized clouds: the pixel-window radius search equals the kd-tree ----------------------


def _camera_cloud(rng, h=60, w=80, f=70.0):
    """A pinhole view (camera at the origin, +z forward) of a tilted, bumpy plane with holes."""
    v, u = np.mgrid[0:h, 0:w].astype(float)
    x, y = (u - w / 2) / f, (v - h / 2) / f  # ray directions (x/z, y/z)
    z = 1.0 / (1.0 - 0.3 * x - 0.2 * y) + 0.02 * np.sin(8 * x) * np.cos(6 * y)
    z = z + rng.normal(0, 0.002, z.shape)
    pts = np.stack([x * z, y * z, z], axis=-1).reshape(-1, 3)
    valid = rng.random(h * w) > 0.1
    # a foreground object: a block of pixels much nearer the camera (depth discontinuity)
    block = ((v > 20) & (v < 35) & (u > 30) & (u < 50)).reshape(-1)
    pts[block] *= 0.6
    pts[~valid] = np.nan
    return pts, valid, (h, w)


@pytest.mark.parametrize("radius", [0.01, 0.03, 0.08])
def test_pixel_window_radius_equals_kdtree(radius):
    pts, valid, shape = _camera_cloud(np.random.default_rng(3))
    fast = neighbors_radius(pts, radius, valid=valid, shape=shape)
    slow = neighbors_radius(pts, radius, valid=valid)
    assert fast.parameters["search"] == "pixel-window" and slow.parameters["search"] == "cell-grid"
    np.testing.assert_array_equal(fast.indptr, slow.indptr)
    for i in np.flatnonzero(valid):
        assert fast[i][0] == i
        assert set(fast[i].tolist()) == set(slow[i].tolist())


def test_non_pinhole_grid_falls_back_to_the_cell_grid():
    # an organized grid that is not a camera view (a height map): the general search answers
    rng = np.random.default_rng(4)
    x, y = np.meshgrid(np.arange(30.0), np.arange(20.0))
    pts = np.column_stack([x.ravel(), y.ravel(), rng.normal(0, 0.1, 600)])
    nb = neighbors_radius(pts, 2.5, valid=np.ones(600, bool), shape=(20, 30))
    assert nb.parameters["search"] == "cell-grid"


def test_real_frame_pixel_window_equals_kdtree(shared_data):
    from curvskel.io import read_cloud

    cloud = read_cloud(shared_data / "pcl_data_mosd" / "test9.pcd")
    fast = neighbors_radius(cloud.points, 0.01, valid=cloud.valid, shape=cloud.shape)
    slow = neighbors_radius(cloud.points, 0.01, valid=cloud.valid)
    assert fast.parameters["search"] == "pixel-window"
    np.testing.assert_array_equal(fast.indptr, slow.indptr)
    for i in np.flatnonzero(cloud.valid)[::499]:
        assert set(fast[i].tolist()) == set(slow[i].tolist())


def test_degenerate_cell_grid_falls_back_to_kdtree():
    # a radius 1e-13 of the extent would need more than 2**62 cells: the kd-tree answers
    rng = np.random.default_rng(8)
    pts = rng.random((200, 3)) * 1e6
    pts[1] = pts[0] + 1e-8
    nb = neighbors_radius(pts, 1e-7)
    assert nb.parameters["search"] == "kd-tree"
    assert set(nb[0].tolist()) == {0, 1} and nb.sizes[2] == 1


@pytest.mark.parametrize("edge", [0.05, 0.3, 2.0, 1e-5])
def test_sort_cells_groups_points_by_their_numpy_cell(edge):
    """The compiled cell keys equal the plain numpy formula (floor of the offset from the lowest
    corner, cells numbered from 1), at a survey offset and on a subset; each cell's run holds
    exactly the points with its key, in input order within the cell (numpy's stable argsort:
    the radix sort of keys below 2**44, the quicksort of wider ones, here edge 1e-5)."""
    from curvskel._kernels.cellgrid import sort_cells

    rng = np.random.default_rng(3)
    pts = rng.random((3000, 3)) * [4.0, 3.0, 0.2] + [5e5, -2e6, 80.0]
    idx = np.flatnonzero(rng.random(3000) > 0.2)
    order, keys_u, starts, stops, dims, lo = sort_cells(pts, idx, edge)
    sub = pts[idx]
    np.testing.assert_array_equal(lo, sub.min(axis=0))
    cell = np.floor((sub - sub.min(axis=0)) / edge).astype(np.int64) + 1
    np.testing.assert_array_equal(dims, cell.max(axis=0) + 2)
    keys = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    assert (int(keys.max()).bit_length() > 44) == (edge < 1e-3)  # both sorts are exercised
    np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    np.testing.assert_array_equal(keys_u, np.unique(keys))
    for c in range(len(keys_u)):
        np.testing.assert_array_equal(
            np.sort(order[starts[c] : stops[c]]), np.flatnonzero(keys == keys_u[c])
        )
    assert sort_cells(pts, idx, 1e-14) is None  # more than 2**62 cells


def test_cells_around_equal_a_plain_lookup():
    """The run-continuing lookup of the 27 (or 1 + 26) cells around a cell finds exactly the
    occupied ones, in offsets order, including runs that end past the last key."""
    from curvskel._kernels.cellgrid import _around

    rng = np.random.default_rng(6)
    for trial in range(30):
        keys = np.unique(rng.integers(0, 400, rng.integers(1, 200)))
        dims = (1, 7, 5) if trial % 2 else (1, 10, 9)
        offs = [
            (dx * dims[1] + dy) * dims[2] + dz
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            for dz in (-1, 0, 1)
        ]
        if trial % 3 == 0:  # the voxel adjacency's order: the cell itself, then the 26
            offs = [0] + [o for o in offs if o != 0]
        offsets = np.array(offs, dtype=np.int64)
        where = {int(k): i for i, k in enumerate(keys)}
        out = np.empty(27, dtype=np.int64)
        for c in range(len(keys)):
            m = _around(keys, c, offsets, out)
            expected = [where[int(keys[c] + o)] for o in offs if int(keys[c] + o) in where]
            assert out[:m].tolist() == expected


# ------------------------------------------------------ windows without neighbour lists


def _camera_frame():
    from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.006)
    seq = simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        camera=Camera(width=96, height=72, fx=86.0, distance=0.3),
        rng=2,
    )
    return seq.frames[-1].cloud


def test_window_rows_are_implied_and_match_the_listed_rows():
    cloud = _camera_frame()
    pts = cloud.points
    lazy = neighbors_window(cloud.valid, cloud.shape, 7)
    listed = neighbors_window(cloud.valid, cloud.shape, 7)
    listed.indptr  # noqa: B018 - build the lists on this one only
    brute = _brute_window(cloud.valid, cloud.shape, 7)
    np.testing.assert_array_equal(lazy.sizes, [len(r) for r in brute])
    rows = np.flatnonzero(cloud.valid)[::7]
    far = lazy.radii(pts, rows)
    ref = np.array([np.linalg.norm(pts[brute[i]] - pts[i], axis=1).max() for i in rows])
    np.testing.assert_allclose(far[rows], ref, rtol=1e-12)
    assert np.isnan(np.delete(far, rows)).all()
    ok = cloud.valid
    means = neighbors_window(cloud.valid, cloud.shape, 7).means(pts)
    ref_means = np.array([pts[brute[i]].mean(axis=0) for i in np.flatnonzero(ok)])
    np.testing.assert_allclose(means[ok], ref_means, rtol=0, atol=1e-12)
    assert np.isnan(means[~ok]).all()
    np.testing.assert_allclose(listed.means(pts)[ok], ref_means, rtol=0, atol=1e-12)


def test_organized_spacing_and_noise_match_the_kdtree():
    from curvskel.core.scale import estimate_noise

    cloud = _camera_frame()
    kd = point_spacing(cloud.points, valid=cloud.valid)
    # the 5 x 5 window holds the 25 nearest pixels of a frame's flat sheet, near enough
    assert point_spacing(cloud.points, valid=cloud.valid, shape=cloud.shape) == pytest.approx(
        kd, rel=0.03
    )
    noise_kd = estimate_noise(cloud.points, valid=cloud.valid)
    assert estimate_noise(cloud.points, valid=cloud.valid, shape=cloud.shape) == pytest.approx(
        noise_kd, rel=0.02
    )


def test_spacing_and_noise_read_an_existing_knn_table():
    from curvskel.core.scale import estimate_noise

    rng = np.random.default_rng(8)
    pts = np.column_stack([rng.random((3000, 2)), 1e-3 * rng.standard_normal(3000)])
    valid = rng.random(3000) > 0.1
    nb = neighbors_knn(pts, 16, valid=valid)
    assert point_spacing(pts, valid=valid, neighborhoods=nb) == point_spacing(pts, valid=valid)
    assert estimate_noise(pts, valid=valid, neighborhoods=nb) == pytest.approx(
        estimate_noise(pts, valid=valid), rel=1e-12
    )
    # a table too small for the noise fit (k < NOISE_K) is not used: same answer
    small = neighbors_knn(pts, 5, valid=valid)
    assert estimate_noise(pts, valid=valid, neighborhoods=small) == estimate_noise(pts, valid=valid)


@pytest.mark.parametrize("radius", [0.004, 0.012, 0.03])
def test_pixel_window_radius_rows_are_implied_and_bit_identical_to_the_lists(radius):
    """On a pinhole frame the radius rows are implied by the pixel windows: the curvature is
    summed from the windows (nothing listed) and equals the gathered kernel on the listed
    rows bit for bit; sizes, lists and the kd-tree's sets agree."""
    from checks import assert_implied_rows_match_the_lists

    cloud = _camera_frame()
    pts, ok = cloud.points, cloud.valid
    nb = neighbors_radius(pts, radius, valid=ok, shape=cloud.shape)
    assert nb.parameters["search"] == "pixel-window"
    assert_implied_rows_match_the_lists(pts, nb)
    kd = neighbors_radius(pts, radius, valid=ok)  # no shape: the cell grid
    for i in np.flatnonzero(ok)[::37]:
        assert set(nb[i]) == set(kd[i])


@pytest.mark.parametrize("seed", range(6))
def test_knn_passes_in_spatial_order_change_nothing(seed):
    # the k-NN rows carry a spatial visiting order and which rows are sorted by distance
    # (their last entry the farthest); radii and the PCA use them and must give the same
    # numbers bit for bit as a full scan in row order: a sheet with outliers (rows the
    # kd-tree answers), invalid points, duplicates
    from curvskel._kernels.eigen import pca_rows

    rng = np.random.default_rng(seed)
    n = 3000
    pts = np.column_stack([rng.random((n, 2)), 1e-3 * rng.standard_normal(n)])
    pts[:40] = rng.random((40, 3)) * 4  # far outliers
    pts[50:60] = pts[60:70]  # coincident points
    valid = rng.random(n) > 0.1 if seed % 2 else None
    nb = neighbors_knn(pts, 12, valid=valid)
    ok = np.ones(n, bool) if valid is None else valid
    assert nb.visit is not None and np.array_equal(np.sort(nb.visit), np.arange(n))
    assert not nb.by_distance[~ok].any()
    # the outliers' rows come from the kd-tree, not sorted by our own sums
    assert (~nb.by_distance[ok]).any() or seed % 2
    d = pts[nb.indices.reshape(-1, 12)] - pts[np.flatnonzero(ok)][:, None, :]
    want = np.zeros(n)
    want[ok] = np.sqrt(
        (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]).max(axis=1)
    )
    assert np.array_equal(nb.radii(pts), want)
    rows = np.flatnonzero(ok)[::3]
    assert np.array_equal(nb.radii(pts, rows)[rows], want[rows])
    ev_a, nr_a, ev_b, nr_b = (np.empty((n, 3)) for _ in range(4))
    pca_rows(pts, nb.indptr, nb.indices, ev_a, nr_a, visit=nb.visit)
    pca_rows(pts, nb.indptr, nb.indices, ev_b, nr_b)
    assert np.array_equal(ev_a, ev_b, equal_nan=True) and np.array_equal(nr_a, nr_b, equal_nan=True)
    assert np.isnan(ev_a[~ok]).all()


@pytest.mark.parametrize("layout", ["random", "scan-lines"])
def test_choose_radius_reads_the_noise_rows_off_the_spacing_search(layout):
    """choose_radius searches the sampled probes' nearest once (the spacing's SPACING_K rows, grown
    on scan lines) and the noise reads their first NOISE_K: the same spacing and noise as the two
    estimates searching on their own (more probes than SPACING_SAMPLE, so both draw the sample)."""
    from curvskel.core.scale import choose_radius, estimate_noise

    gen = np.random.default_rng(21)
    if layout == "random":
        xy = gen.random((SPACING_SAMPLE + 4000, 2))
    else:  # 0.3 mm along lines 3 mm apart: both estimates grow their neighbourhoods
        xy = np.vstack(
            [
                np.column_stack([np.full(400, x), np.arange(400) * 3e-4])
                for x in np.arange(60) * 3e-3
            ]
        )
    pts = np.column_stack([xy, 4e-5 * gen.standard_normal(len(xy))])
    choice = choose_radius(pts, rng=3)
    assert choice.spacing == point_spacing(pts, rng=3)
    assert choice.noise == estimate_noise(pts, rng=3)
    assert choice.noise == pytest.approx(4e-5, rel=0.1)


@pytest.mark.parametrize("kind", ["survey_sheet", "blob", "grid"])
def test_knn_rows_of_analyze_are_implied_by_the_grid_and_equal_the_listed_search(kind):
    """``analyze``'s k-NN (``_knn_with_moments``) lists nothing: its rows are implied by the grid
    that found them. Found again, a few (the spacing's probes) or all of them, they are the listed
    search's rows exactly (ties included: the same cells and scan); its radii and areas are the
    listed rows' bit for bit; the spacing and noise read off it are the listed table's."""
    from scipy.spatial import cKDTree

    from curvskel.core._spacing import _knn_rows
    from curvskel.core.describe import point_areas
    from curvskel.core.neighbors import _knn_with_moments
    from curvskel.core.scale import estimate_noise

    rng = np.random.default_rng(8)
    if kind == "survey_sheet":
        pts = np.column_stack([rng.random((6000, 2)), 0.003 * rng.normal(size=6000)]) + [
            4e5,
            5e6,
            90.0,
        ]
    elif kind == "blob":  # sparse tails: rows the kd-tree answers
        pts = rng.normal(size=(5000, 3))
    else:  # an exact grid: equal distances everywhere
        g = np.stack(np.meshgrid(np.arange(60.0), np.arange(50.0)), -1).reshape(-1, 2) * 0.01
        pts = np.column_stack([g, 0.02 * np.sin(7 * g[:, 0])])
    valid = rng.random(len(pts)) > 0.1
    pts[~valid] = np.nan
    listed = neighbors_knn(pts, 20, valid=valid)
    nb = _knn_with_moments(pts, 20, valid=valid)
    assert nb.balls is not None and nb._indptr is None  # nothing listed
    np.testing.assert_array_equal(nb.sizes, listed.sizes)
    np.testing.assert_array_equal(nb.radii(pts), listed.radii(pts))
    probes = np.flatnonzero(valid)[::7]
    np.testing.assert_array_equal(nb.radii(pts, probes), listed.radii(pts, probes))
    np.testing.assert_array_equal(point_areas(pts, nb), point_areas(pts, listed))
    for k in (12, 20):
        np.testing.assert_array_equal(
            _knn_rows(nb, len(pts), probes, k), _knn_rows(listed, len(pts), probes, k)
        )
    assert nb._indptr is None  # the probes' rows did not list the others
    assert point_spacing(pts, valid=valid, neighborhoods=nb) == point_spacing(
        pts, valid=valid, neighborhoods=listed
    )
    assert estimate_noise(pts, valid=valid, neighborhoods=nb) == estimate_noise(
        pts, valid=valid, neighborhoods=listed
    )
    # all rows, listed on demand: the listed search's, and the kd-tree's nearest distances
    np.testing.assert_array_equal(nb.indptr, listed.indptr)
    np.testing.assert_array_equal(nb.indices, listed.indices)
    ok = np.flatnonzero(valid)
    d_tree = cKDTree(pts[ok]).query(pts[ok], k=20)[0]
    table = nb.indices.reshape(-1, 20)
    np.testing.assert_allclose(
        np.linalg.norm(pts[table] - pts[ok, None], axis=2), d_tree, rtol=1e-12, atol=1e-12
    )
    # another coordinate array than the one searched: its radii are measured on the rows
    moved = pts + 1.0
    np.testing.assert_allclose(nb.radii(moved)[ok], listed.radii(pts)[ok], rtol=1e-9)


def test_analyze_at_k_lists_no_neighbour_table(monkeypatch):
    """The k-NN table of ``analyze(k=...)`` is never listed (114 MB for a million points at k = 30):
    the probes of the scale estimates are found again on the grid, the areas read its distances."""
    from curvskel import analyze
    from curvskel.core._nearest import KnnCells

    def listed(self):
        raise AssertionError("the k-NN rows were listed")

    monkeypatch.setattr(KnnCells, "lists", listed)
    rng = np.random.default_rng(3)
    xy = rng.random((30_000, 2)) * 0.2
    z = -0.004 * np.exp(
        -((xy - 0.1) ** 2).sum(axis=1) / (2 * 0.015**2)
    ) + 1e-5 * rng.standard_normal(len(xy))
    result = analyze(np.column_stack([xy, z]), k=30)
    assert len(result.deformations) == 1
    assert result.deformations[0].description.depth == pytest.approx(-0.004, rel=0.15)  # a dent


def test_take_rows_is_numpy_row_indexing():
    """The grids' parallel copy of rows equals numpy's ``points[rows]``: any order, repeats, an
    empty selection, float32 or strided input (copied as float64), never a view."""
    from curvskel._kernels.cellgrid import take_rows

    rng = np.random.default_rng(4)
    pts = rng.normal(size=(5000, 3)) * 1e6
    for rows in (
        rng.permutation(5000),
        rng.integers(0, 5000, 7000),
        np.arange(0),
        np.array([4999, 0, 4999]),
    ):
        got = take_rows(pts, rows)
        np.testing.assert_array_equal(got, pts[rows])
        assert got.flags.c_contiguous and not np.shares_memory(got, pts)
    wide = rng.random((300, 6)).astype(np.float32)[:, ::2]  # strided float32 columns
    np.testing.assert_array_equal(
        take_rows(wide, np.arange(300)[::-1]), wide[::-1].astype(np.float64)
    )


@pytest.mark.parametrize("kind", ["window", "radius", "knn"])
def test_uniform_is_whether_every_neighbour_has_the_points_label(kind):
    """`Neighborhoods.uniform` against the rows listed and compared label by label, with labels
    large enough that their squares reach 1e12 and invalid points among them."""
    rng = np.random.default_rng(5)
    h, w = 24, 30
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.column_stack([u.ravel(), v.ravel(), 0.05 * rng.standard_normal(h * w)])
    valid = rng.random(h * w) > 0.1
    # blocks of labels, some of them -1 and some near 1e6, so that most rows hold one label
    labels = ((v // 8) * 4 + (u // 8)).ravel().astype(np.int64)
    labels = np.where(labels % 3 == 0, 10**6 - labels, labels)
    labels[labels == 5] = -1
    if kind == "window":
        nb = neighbors_window(valid, (h, w), 5)
    elif kind == "radius":
        nb = neighbors_radius(pts, 2.3, valid=valid)
    else:
        nb = neighbors_knn(pts, 9, valid=valid)
    got = nb.uniform(labels)
    want = np.zeros(h * w, dtype=bool)
    for i in range(h * w):
        row = nb[i]
        want[i] = row.size > 0 and bool(np.all(labels[row] == labels[i]))
    np.testing.assert_array_equal(got[valid], want[valid])
    assert 0.2 < want[valid].mean() < 0.95  # both answers are tested
