"""The footprint stage, the lobe split and the graph kernels under them, on tiny hand-made
inputs whose results are worked out in the comments (SciPy ``test_shortest_path.py`` style)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from numpy.testing import assert_allclose, assert_array_equal

from curvskel._kernels.graph import Smoother, flood_basins, induced_subgraph, largest_component
from curvskel._kernels.raster import closed_holes, raster_cells
from curvskel.core.adjacency import adjacency_grid
from curvskel.core.footprint import (
    SMOOTHING_PASSES,
    Footprint,
    Rejection,
    Surface,
    measure_footprint,
)
from curvskel.core.lobes import split_lobes
from curvskel.core.reference import Plane
from curvskel.core.regions import find_regions

# ------------------------------------------------------------------ raster kernel


@pytest.mark.parametrize("seed", range(60))
def test_closed_holes_is_ndimage_cell_for_cell(seed):
    # the compiled closing + fill replaces scipy.ndimage (0.2-0.4 s to import) and must give
    # the same cells: random rasters of every density, rings (holes by construction), True
    # cells on the array's edge (the erosion's border) and 1-cell-wide arrays
    ndimage = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
    raster = rng.random(shape) < rng.uniform(0.05, 0.9)
    if seed % 3 == 0 and min(shape) > 6:
        raster[:] = False
        i, j = np.ogrid[: shape[0], : shape[1]]
        r = np.hypot(i - shape[0] / 2, j - shape[1] / 2)
        raster |= (r > min(shape) / 4) & (r < min(shape) / 4 + 2)
    closed, holes = closed_holes(raster)
    want = ndimage.binary_closing(raster, structure=np.ones((3, 3), bool))
    assert_array_equal(closed, want)
    assert_array_equal(holes, ndimage.binary_fill_holes(want) & ~want)


@pytest.mark.parametrize("seed", range(40))
def test_raster_shape_from_the_largest_coordinates_is_the_largest_cell(seed):
    # raster_cells takes the raster's shape from the column maxima of uv, not from a pass
    # over the cells; it must equal the plain numpy ij.max(axis=0) + 3 (and ij the plain
    # floor), whatever the offset, spread and cell size (values on cell borders included)
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 3000))
    cell = float(10.0 ** rng.uniform(-4, 0))
    uv = rng.normal(size=(n, 2)) * 10.0 ** rng.uniform(-3, 1) + rng.normal(
        size=2
    ) * 10.0 ** rng.uniform(0, 6)
    if seed % 2:  # exactly on cell borders
        uv = np.round(uv / cell) * cell
    lo, ij, shape = raster_cells(uv, cell)
    plain = np.floor((uv - uv.min(axis=0)) / cell).astype(np.int64) + 2
    assert_array_equal(lo, uv.min(axis=0))
    assert_array_equal(ij, plain)
    assert shape == tuple(int(m) for m in plain.max(axis=0) + 3)


def test_closed_holes_of_a_ring():
    # a 7 x 7 square ring of width 1 inside a 2-cell margin: closing keeps it, its 5 x 5
    # inside minus nothing is the hole (25 cells); a gap of one cell is closed first
    raster = np.zeros((11, 11), dtype=bool)
    raster[2:9, 2:9] = True
    raster[3:8, 3:8] = False
    raster[2, 5] = False  # one-cell gap, closed by the 3 x 3 closing
    closed, holes = closed_holes(raster)
    assert closed[2, 5]
    assert holes.sum() == 25 and holes[3:8, 3:8].all()


# ------------------------------------------------------------------ graph kernels

#     1.0     2.0
#  0 ----- 1 ----- 2
#  |               | 0.5
#  +------ 3 ------+
#    4.0   | 1.0
#          4
EDGES = [(0, 1, 1.0), (1, 2, 2.0), (0, 3, 4.0), (2, 3, 0.5), (3, 4, 1.0)]


def _graph(edges, n):
    rows, cols, w = zip(*edges, strict=True)
    g = sp.coo_matrix((w, (rows, cols)), shape=(n, n))
    return (g + g.T).tocsr()


def _path(n):
    """0 - 1 - ... - n-1, unit edges."""
    return _graph([(i, i + 1, 1.0) for i in range(n - 1)], n)


G = _graph(EDGES, 5)
# from 0: 1 directly (1), 2 through 1 (1 + 2 = 3), 3 through 2 (3 + 0.5 = 3.5, not 4 directly),
# 4 through 3 (3.5 + 1 = 4.5)
FROM_0 = [0.0, 1.0, 3.0, 3.5, 4.5]


def test_bounded_dijkstra_distances():
    assert_allclose(Smoother(G).distances([0], np.inf), FROM_0)


@pytest.mark.parametrize(
    "limit, expected",
    [
        (3.5, [0.0, 1.0, 3.0, 3.5, np.inf]),  # the limit itself is within reach
        (3.4, [0.0, 1.0, 3.0, np.inf, np.inf]),
        (0.0, [0.0, np.inf, np.inf, np.inf, np.inf]),
    ],
)
def test_bounded_dijkstra_stops_at_the_limit(limit, expected):
    assert_array_equal(Smoother(G).distances([0], limit), expected)


def test_bounded_dijkstra_nearest_of_several_sources():
    # from {0, 4}: 3 is 1 from 4, 2 is 1.5 from 4 (through 3), 1 is 1 from 0
    assert_allclose(Smoother(G).distances([0, 4], np.inf), [0.0, 1.0, 1.5, 1.0, 0.0])


def test_ring_mean_one_pass():
    # each point averaged with its neighbours (itself counts): 0: (0 + 3) / 2, 1: (0 + 3 + 6) / 3,
    # 2: (3 + 6) / 2
    assert_allclose(Smoother(_path(3), 1)(np.array([0.0, 3.0, 6.0])), [1.5, 3.0, 4.5])


def test_ring_mean_local_equals_global_inside_the_part():
    values = np.array([0.0, 3.0, 6.0, 9.0, 12.0, 15.0])
    smoother = Smoother(_path(6), 2)
    everywhere = smoother(values)
    part = np.arange(6)
    assert_allclose(smoother.local(values[part], part), everywhere)


def test_component_and_mask_growth():
    smoother = Smoother(_path(6), 2)
    mask = np.array([True, True, False, True, True, True])
    assert_array_equal(smoother.component(mask, 4), [3, 4, 5])  # 2 is out of the mask
    assert_array_equal(smoother.component(mask, 2), [])  # a start outside the mask
    # two steps out from {0}: {0, 1, 2}
    assert_array_equal(
        smoother.expand(np.eye(6, dtype=bool)[0]), [True, True, True, False, False, False]
    )


def test_largest_component_and_induced_subgraph():
    mask = np.array([True, True, False, True, True, True])
    assert_array_equal(largest_component(mask, _path(6)), [3, 4, 5])
    sub = induced_subgraph(G, np.array([1, 2, 3]))
    # 1-2 (2.0) and 2-3 (0.5) stay, 0 and 4 with their edges go
    assert_array_equal(sub.toarray(), [[0.0, 2.0, 0.0], [2.0, 0.0, 0.5], [0.0, 0.5, 0.0]])


def test_flood_two_basins_stay_apart_across_a_deep_saddle():
    # values 1 3 1 3 1 on a path: peaks at 1 and 3, saddle at 2 (1 below both peaks, more than
    # max(prominence 0.5, 0.2 * 3)): two basins, the saddle joins the first it touches
    v = np.array([1.0, 3.0, 1.0, 3.0, 1.0])
    g = _path(5)
    root = np.empty(5, dtype=np.int64)
    order = np.argsort(-v, kind="stable").astype(np.int64)
    flood_basins(order, g.indptr.astype(np.int64), g.indices.astype(np.int64), v, 0.5, 0.2, root)
    assert_array_equal(root, [1, 1, 1, 3, 3])
    # a prominence above the saddle's depth merges them into the deeper (the first) basin
    flood_basins(order, g.indptr.astype(np.int64), g.indices.astype(np.int64), v, 2.5, 0.2, root)
    assert_array_equal(root, [1, 1, 1, 1, 1])


# ------------------------------------------------------------------ the lobe split


def _chain_footprint(v):
    """A dent footprint over a straight chain of unit-spaced points along x: heights -v."""
    n = len(v)
    plane = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, n)
    return Footprint(
        indices=np.arange(n, dtype=np.int64),
        plane=plane,
        sign=-1,
        depth=-float(v.max()),
        noise=0.0,
        displacement=v.astype(np.float64),
        height=-v.astype(np.float64),
        prominence=1.0,
        rim=np.array([], dtype=np.int64),
        edge_displacement=v.astype(np.float64),
        edge_floor=0.5,
    )


def test_two_contacts_split_into_two_lobes():
    # two bumps of 8 at x = 10 and x = 29, zero between: the saddle lies 8 below both, more than
    # max(prominence 1, 0.2 * 8): two lobes. Each point goes to the nearer core (the peaks: within
    # 0.5 * max(1, 1.6) of 8), so 0-19 and 20-39. A lobe's depth is the mean height over its
    # deepest point's two-ring (fewer than 10 points, no quadric): -(6 + 7 + 8 + 7 + 6) / 5 = -6.8.
    x = np.arange(40)
    v = np.maximum(0, 8 - np.abs(x - 10)) + np.maximum(0, 8 - np.abs(x - 29)).astype(np.float64)
    points = np.column_stack([x, np.zeros(40), -v]).astype(np.float64)
    fp = _chain_footprint(v.astype(np.float64))
    lobes = split_lobes(fp, points, _path(40), min_points=5)
    assert [lobe.indices.tolist() for lobe in lobes] == [list(range(20)), list(range(20, 40))]
    assert_allclose([lobe.depth for lobe in lobes], [-6.8, -6.8])
    assert all(lobe.plane is fp.plane and lobe.sign == -1 for lobe in lobes)


def test_one_contact_is_its_own_lobe():
    x = np.arange(40)
    v = np.maximum(0, 8 - np.abs(x - 20) / 2).astype(np.float64)
    fp = _chain_footprint(v)
    points = np.column_stack([x, np.zeros(40), -v]).astype(np.float64)
    assert split_lobes(fp, points, _path(40), min_points=5) == [fp]


# ------------------------------------------------------------------ measure_footprint


def _pit_surface(size=21, half=3, depth=1.0, step=None):
    """A ``size`` x ``size`` unit grid at z = 0 with a flat-bottomed square pit (a punch) of
    ``2 half + 1`` points a side, ``depth`` deep at its centre; ``step`` raises the x >= 0 half."""
    i, j = np.mgrid[0:size, 0:size]
    c = size // 2
    z = np.where((np.abs(i - c) <= half) & (np.abs(j - c) <= half), -depth, 0.0)
    if step is not None:
        z = z + np.where(j >= c, step, 0.0)
    grid = np.stack([j.astype(float), i.astype(float), z], axis=-1)
    points = grid.reshape(-1, 3)
    graph = adjacency_grid(points, (size, size))
    surface = Surface(
        points,
        np.ones(len(points), bool),
        graph,
        Smoother(graph, SMOOTHING_PASSES),
        edge=float(np.median(graph.data)),
    )
    pit = np.flatnonzero(((np.abs(i - c) <= half) & (np.abs(j - c) <= half)).reshape(-1))
    return surface, pit


@pytest.mark.parametrize("radius, side", [(1.0, 7), (1.5, 9)])
def test_flat_bottomed_pit_footprint(radius, side):
    # Exact data, no noise: the edge is tested after one pass of the 3 x 3 ring mean, at 10 % of
    # the depth (0.1). That pass lowers the pit's 8-neighbours outside it by 1/9 (a corner) to 1/3
    # (a side), the next ring not at all. The footprint is also bounded by the candidate widened
    # by `radius` along the surface (3-D edge lengths): the pit's wall is 1 deep, so the sheet's
    # first ring lies sqrt(2) (sides) and sqrt(3) (corners) away from the pit.
    # - radius 1: nothing outside the pit is within reach: the footprint is the 7 x 7 pit;
    # - radius 1.5: the sides are; the corners, displaced too and adjacent, make the search grow
    #   once more: the 9 x 9 square of the pit and its 8-neighbours (the next ring did not move).
    # The depth is the flat bottom's, -1; the reference ring is the flat sheet (z = 0, normal
    # +z), so the pit is a dent.
    surface, pit = _pit_surface()
    fp = measure_footprint(surface, pit, radius)
    assert isinstance(fp, Footprint)
    i, j = np.divmod(fp.indices, 21)
    lo = 10 - side // 2
    assert fp.indices.size == side * side
    assert (i.min(), i.max(), j.min(), j.max()) == (lo, lo + side - 1, lo, lo + side - 1)
    assert fp.sign == -1
    assert fp.depth == pytest.approx(-1.0, abs=1e-9)
    assert fp.noise == pytest.approx(0.0, abs=1e-12)
    assert_allclose(fp.plane.normal, [0.0, 0.0, 1.0], atol=1e-12)
    assert np.all(np.isin(pit, fp.indices)) and not np.isin(fp.rim, fp.indices).any()


def test_flat_sheet_is_degenerate():
    # no displacement anywhere: a depth of zero is float round-off, never a deformation
    surface, pit = _pit_surface(depth=0.0)
    assert measure_footprint(surface, pit, 1.0) is Rejection.DEGENERATE


def test_candidate_without_surrounding_surface_has_no_rim():
    # the candidate covers the whole 7 x 7 sheet: no ring of flat surface around it
    surface, _ = _pit_surface(size=7, half=3)
    assert measure_footprint(surface, np.arange(49), 1.0) is Rejection.NO_RIM


def test_shallower_than_min_depth():
    surface, pit = _pit_surface()
    shallow = Surface(
        surface.points,
        surface.valid,
        surface.graph,
        surface.smoother,
        min_depth=2.0,
        edge=surface.edge,
    )
    assert measure_footprint(shallow, pit, 1.0) is Rejection.TOO_SHALLOW


def test_ring_across_a_step_is_not_one_surface():
    # the sheet's x >= 10 half is 5 higher: the ring around the pit holds both levels, whose
    # spread (5) exceeds half the pit's depth
    surface, pit = _pit_surface(step=5.0)
    assert measure_footprint(surface, pit, 1.0) is Rejection.RIM_NOT_ONE_SURFACE


def test_rejection_values_are_the_rejected_keys():
    assert {r.value for r in Rejection} == {
        "no_rim",
        "degenerate",
        "rim_not_one_surface",
        "too_shallow",
        "not_surrounded",
        "too_small",
        "merged",
        "split",
    }


# ------------------------------------------------------------------ the seam in find_regions


def _pit_cloud():
    surface, pit = _pit_surface()
    curvature = np.zeros(len(surface.points))
    curvature[pit] = 0.1  # the pit is the one curvature candidate
    return surface, pit, curvature


def test_find_regions_takes_another_footprint_stage():
    surface, pit, curvature = _pit_cloud()
    calls = []

    def nothing_moved(surf, members, scale):
        calls.append((surf, members.copy(), scale))
        return Rejection.TOO_SHALLOW

    kw = dict(seed_threshold=0.05, boundary_threshold=0.05, radius=1.0)
    found = find_regions(surface.points, curvature, surface.graph, footprint=nothing_moved, **kw)
    assert found.regions == [] and found.rejected["too_shallow"] == 1
    ((surf, members, scale),) = calls
    assert isinstance(surf, Surface) and scale == 1.0
    assert_array_equal(np.sort(members), pit)

    default = find_regions(surface.points, curvature, surface.graph, **kw)
    same = find_regions(surface.points, curvature, surface.graph, footprint=measure_footprint, **kw)
    (a,), (b,) = default.regions, same.regions
    assert_array_equal(a.indices, b.indices) and a.depth == b.depth
    assert a.indices.size == 49  # the pit itself at scale 1 (above)
