"""The first run's numpy peers of the radius PCA, the listed-row PCA, the octree rows, the graph
kernels, the raster holes and the pixel graph against the compiled kernels they stand in for, bit
for bit (``np.array_equal`` on every array written, dtypes too), on clouds with ties, exact planes,
coincident points, coordinates far from the origin and frames with holes; and every peer is wired
to the one rule of ``_kernels._first_run`` (``CURVSKEL_PEERS=always`` runs it, ``0`` never)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from curvskel._kernels import _first_run, eigen, graph, pixelgraph, radius, raster
from curvskel._kernels.edgelength import FLOAT32, STORED, STRUCTURE, length_points
from curvskel._kernels.graph_numpy import (
    class_counts_numpy,
    dijkstra_numpy,
    tied_lengths_numpy,
)
from curvskel._kernels.moments_numpy import pca_visit_numpy, radius_moments_numpy
from curvskel._kernels.pixelgraph_numpy import grid_edges_numpy, grid_spacing_numpy
from curvskel._kernels.raster_numpy import closed_holes_numpy
from curvskel.core.adjacency import adjacency_grid, adjacency_voxel
from curvskel.simulate import dented_sheet


def _clouds():
    rng = np.random.default_rng(11)
    sheet = dented_sheet(size=(0.08, 0.08), spacing=0.002, rng=2).cloud.points
    return {
        "dented sheet": sheet,
        "random volume": rng.random((2500, 3)),
        "quantized (ties)": np.round(rng.random((2500, 3)) * 10) / 10,
        "exact plane": np.c_[rng.random((1500, 2)), np.zeros(1500)],
        "lattice (ties, equal lengths)": np.stack(
            np.meshgrid(np.arange(14.0), np.arange(14.0), np.arange(3.0)), -1
        ).reshape(-1, 3)
        * 0.1,
        "coincident points": np.r_[sheet[:900], sheet[:300]],
        "far from the origin": rng.normal(0, 0.01, (1500, 3)) + 1e5,
        "sparse (rows under 3)": rng.random((300, 3)),
    }


def _radius_of(pts):
    """A radius of about 10 and about 40 neighbours."""
    span = np.ptp(pts, axis=0)
    spacing = (np.prod(span[span > 0]) / len(pts)) ** (1 / max(1, np.count_nonzero(span > 0)))
    return [spacing * 1.6, spacing * 3.2]


def _equal(a, b):
    assert a.dtype == b.dtype
    assert_array_equal(a, b)  # NaN where NaN, the same bits elsewhere (-0.0 == 0.0 aside)
    assert np.array_equal(np.signbit(a), np.signbit(b))


def _run(f, *args):
    """Call ``f`` on copies of ``args``: what it writes."""
    copies = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    ret = f(*copies)
    return ret, copies


@pytest.mark.parametrize("name", list(_clouds()))
def test_the_radius_pca_peer_is_the_kernel(name):
    pts = _clouds()[name]
    n = len(pts)
    idx = np.arange(n)
    for r in _radius_of(pts):
        rc = radius.RadiusCells.build(pts, idx, r, n)
        sorted_pts, keys_u, starts, stops, offsets, r2, order = rc._grid
        gid = idx[order].astype(np.int64)
        # the sums read other coordinates than the membership's (a moved cloud), as pca() may
        for coords in (sorted_pts, sorted_pts[:, [1, 2, 0]] * 3.0 + 7.0):
            outs = [
                _run(
                    f,
                    sorted_pts,
                    keys_u,
                    starts,
                    stops,
                    offsets,
                    r2,
                    gid,
                    np.ascontiguousarray(coords),
                    np.full((n, 3), np.nan),
                    np.full((n, 3), np.nan),
                    np.zeros(n, dtype=np.int64),
                )[1]
                for f in (radius._moments, radius_moments_numpy)
            ]
            for a, b in zip(outs[0][8:], outs[1][8:], strict=True):
                _equal(a, b)
            assert outs[0][10].max() >= 3  # some rows had a PCA


@pytest.mark.parametrize("name", list(_clouds()))
def test_the_listed_pca_peer_is_the_kernel(name):
    pts = _clouds()[name]
    n = len(pts)
    rc = radius.RadiusCells.build(pts, np.arange(n), _radius_of(pts)[1], n)
    indptr, indices = rc.lists()
    rng = np.random.default_rng(0)
    for visit in (np.arange(n), rng.permutation(n), rng.permutation(n)[: n // 3]):
        outs = [
            _run(f, pts, indptr, indices, visit, np.full((n, 3), -1.0), np.full((n, 3), -1.0))[1]
            for f in (eigen._pca_visit, pca_visit_numpy)
        ]
        for a, b in zip(outs[0][4:], outs[1][4:], strict=True):
            _equal(a, b)


def _graphs():
    for name, pts in _clouds().items():
        leaf = _radius_of(pts)[0]
        for lengths in (True, False):
            yield name, pts, leaf, lengths


@pytest.mark.parametrize(("name", "pts", "leaf", "lengths"), list(_graphs()))
def test_the_octree_rows_peer_is_the_kernel(monkeypatch, name, pts, leaf, lengths):
    graphs = []
    for mode in ("0", "always"):
        monkeypatch.setenv("CURVSKEL_PEERS", mode)
        graphs.append(adjacency_voxel(pts, leaf, lengths=lengths))
    a, b = graphs
    assert a.nnz > 0
    for f in ("indptr", "indices", "data"):
        _equal(getattr(a, f), getattr(b, f))


@pytest.mark.parametrize(("name", "pts", "leaf", "lengths"), list(_graphs()))
def test_the_graph_peers_are_the_kernels(name, pts, leaf, lengths):
    g = adjacency_voxel(pts, leaf, lengths=lengths)
    rng = np.random.default_rng(3)
    modes = [length_points(g, pts)]
    if g.data.dtype == np.float32:
        modes.append((np.empty((0, 3)), STORED))
    for P, mode in modes:
        assert mode in (STORED, FLOAT32, STRUCTURE)
        # the tied lengths of the most common weight (ties by construction) and of a rare one
        values, counts = np.unique(g.data, return_counts=True)
        for v in (values[np.argmax(counts)], values[np.argmin(counts)]):
            tied = int(np.count_nonzero(g.data == v))
            _equal(
                graph._tied_lengths(g.indptr, g.indices, g.data, P, mode, v, tied),
                tied_lengths_numpy(g.indptr, g.indices, g.data, P, mode, v, tied),
            )
        # distances from scattered, repeated and no sources, to a limit met exactly by an edge
        n = g.shape[0]
        far = np.full(n, np.inf)
        graph.bounded_dijkstra(g.indptr, g.indices, g.data, P, mode, np.array([0]), np.inf, far)
        reached = np.sort(far[np.isfinite(far)])
        for sources, limit in (
            (rng.choice(n, 5, replace=False), 4 * leaf),
            (np.array([0]), float(reached[len(reached) // 2])),  # a distance met exactly
            (np.r_[rng.choice(n, 40), [0, 0]], 2 * leaf),
            (np.arange(n // 4), 0.0),
            (np.arange(0), 1.0),
            (rng.choice(n, 3, replace=False), np.inf),
        ):
            src = np.asarray(sources, dtype=np.int64)
            d1, d2 = np.full(n, np.inf), np.full(n, np.inf)
            graph.bounded_dijkstra(g.indptr, g.indices, g.data, P, mode, src, limit, d1)
            assert dijkstra_numpy(g.indptr, g.indices, g.data, P, mode, src, limit, d2)
            _equal(d1, d2)
    if g.data.dtype == np.uint8:
        _equal(graph._class_counts(g.data), class_counts_numpy(g.data))


def test_the_dijkstra_peer_leaves_a_negative_length_to_the_kernel():
    import scipy.sparse as sp

    g = sp.csr_matrix(np.array([[0, -1.0], [-1.0, 0]]))
    dist = np.full(2, np.inf)
    assert not dijkstra_numpy(
        g.indptr, g.indices, g.data, np.empty((0, 3)), STORED, np.array([0]), 5.0, dist
    )
    assert np.all(np.isinf(dist))  # nothing written


def test_the_dijkstra_peer_on_equal_lengths_is_the_kernel():
    # a lattice of unit edges: every distance reached by many shortest paths of equal sums,
    # so any order of settling the tied keys is exercised
    h = w = 30
    ids = np.arange(h * w).reshape(h, w)
    a = np.r_[ids[:, :-1].ravel(), ids[:-1, :].ravel(), ids[:-1, :-1].ravel()]
    b = np.r_[ids[:, 1:].ravel(), ids[1:, :].ravel(), ids[1:, 1:].ravel()]
    wts = np.r_[np.ones(len(a) - (h - 1) * (w - 1)), np.full((h - 1) * (w - 1), np.sqrt(2))]
    import scipy.sparse as sp

    g = sp.csr_matrix((np.r_[wts, wts], (np.r_[a, b], np.r_[b, a])), shape=(h * w, h * w))
    for src, limit in (([0], 20.0), ([0, 899, 450], 7.0), ([5], 12.000000000000002)):
        d1, d2 = np.full(h * w, np.inf), np.full(h * w, np.inf)
        s = np.asarray(src, dtype=np.int64)
        graph.bounded_dijkstra(g.indptr, g.indices, g.data, np.empty((0, 3)), STORED, s, limit, d1)
        assert dijkstra_numpy(g.indptr, g.indices, g.data, np.empty((0, 3)), STORED, s, limit, d2)
        _equal(d1, d2)
        assert np.isfinite(d1).sum() > 10


@pytest.mark.parametrize("seed", range(40))
def test_the_raster_peer_is_the_kernel(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 50)), int(rng.integers(1, 50)))
    ras = rng.random(shape) < rng.uniform(0.05, 0.95)
    if seed % 4 == 0 and min(shape) > 8:  # a ring: a hole by construction
        i, j = np.ogrid[: shape[0], : shape[1]]
        r = np.hypot(i - shape[0] / 2, j - shape[1] / 2)
        ras = (r > min(shape) / 4) & (r < min(shape) / 4 + 2)
    want, got = raster._closed_holes(ras), closed_holes_numpy(ras)
    for a, b in zip(want, got, strict=True):
        _equal(a, b)
    if seed % 4 == 0 and min(shape) > 8:
        assert got[1].any()


def _frame():
    from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.006)
    sim = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=96, height=72, fx=90.0, depth_noise=1e-3),
        rng=0,
    )
    return sim.frames[-1].cloud.points.reshape(-1, 3), (72, 96)


@pytest.mark.parametrize("holes", [0.0, 0.2, 0.7, 1.0])
def test_the_pixel_graph_peers_are_the_kernels(monkeypatch, holes):
    pts, (h, w) = _frame()
    pts = pts.copy()
    pts[np.random.default_rng(4).random(len(pts)) < holes] = np.nan
    ok = np.isfinite(pts).all(axis=1)
    s1, s2 = np.empty(h * w), np.empty(h * w)
    pixelgraph._grid_spacing(pts, ok, h, w, s1)
    grid_spacing_numpy(pts, ok, h, w, s2)
    _equal(s1, s2)
    graphs = []
    for mode in ("0", "always"):
        monkeypatch.setenv("CURVSKEL_PEERS", mode)
        graphs.append(adjacency_grid(pts, (h, w)))
    for f in ("indptr", "indices", "data"):
        _equal(getattr(graphs[0], f), getattr(graphs[1], f))
    if holes < 1.0:
        assert graphs[0].nnz > 0
    # the count pass alone, as the kernel writes it
    c1, c2 = np.zeros(h * w + 1, dtype=np.int64), np.zeros(h * w + 1, dtype=np.int64)
    empty = (np.empty(0, np.int32), np.empty(0, np.float32))
    pixelgraph._grid_edges(pts, ok, s1, h, w, 2.0, 1e-6, c1, *empty, False)
    grid_edges_numpy(pts, ok, s1, h, w, 2.0, 1e-6, c2, *empty, False)
    _equal(c1, c2)


def test_every_peer_has_a_cost_and_its_kernel():
    # the rule's table names real dispatchers (a renamed kernel would silently lose its peer)
    import importlib

    for name, per_row in _first_run.PEER_S_PER_ROW.items():
        module, attr = name.rsplit(".", 1)
        kernel = getattr(importlib.import_module(module), attr)
        assert hasattr(kernel, "py_func") and _first_run._name(kernel) == name
        assert 0 < per_row < 1e-3


@pytest.mark.parametrize("seed", range(6))
def test_the_radix_sort_peer_is_the_kernel(seed):
    from curvskel._kernels.cellgrid import _radix_order
    from curvskel._kernels.cells_numpy import radix_order_numpy

    rng = np.random.default_rng(seed)
    top = int(10 ** rng.uniform(1, 12))  # few keys: long runs of ties; many: few
    keys = rng.integers(0, top, int(rng.integers(1, 20000)))
    bits = int(keys.max()).bit_length()
    want = _radix_order(keys.copy(), bits)
    got = radix_order_numpy(keys.copy(), bits)
    for a, b in zip(want, got, strict=True):
        _equal(a, b)


@pytest.mark.parametrize("name", list(_clouds()))
def test_the_largest_piece_peer_is_the_kernel(name):
    from curvskel._kernels.cellgrid import cell_offsets, sort_cells
    from curvskel._kernels.cells_numpy import largest_piece_numpy
    from curvskel._kernels.voxelgraph import _largest_piece

    pts = _clouds()[name]
    for leaf in _radius_of(pts) + [_radius_of(pts)[0] / 3]:  # the last: many pieces
        _, keys_u, starts, stops, dims, _ = sort_cells(pts, np.arange(len(pts)), leaf)
        counts = (stops - starts).astype(np.int32)
        columns = cell_offsets(dims)[::3]
        forward = columns[columns + 1 > 0]
        a1, a2 = np.empty(len(keys_u), np.int32), np.empty(len(keys_u), np.int32)
        assert _largest_piece(keys_u, counts, forward, a1) == largest_piece_numpy(
            keys_u, counts, forward, a2
        )
        _equal(a1, a2)


def test_the_duplicates_peer_is_the_kernel():
    from curvskel._kernels.cells_numpy import duplicates_numpy
    from curvskel._kernels.duplicates import _duplicates

    rng = np.random.default_rng(5)
    base = np.round(rng.random((3000, 3)) * 8) / 8  # many exact repeats
    signed = base.copy()
    signed[::7] *= -1.0  # -0.0 where 0.0
    cases = [base, signed, np.r_[base, [[np.inf, 0, 1]] * 3], rng.random((500, 3)), base[:1]]
    for pts in cases:
        table = np.full(1 << (2 * len(pts)).bit_length(), -1, dtype=np.int32)
        assert _duplicates(pts, table) == duplicates_numpy(pts, table)
    assert duplicates_numpy(base, None) > 100


@pytest.mark.parametrize("holes", [0.0, 0.4, 1.0])
def test_the_window_radii_peer_is_the_kernel(holes):
    from curvskel._kernels.window import window_radii
    from curvskel._kernels.window_numpy import window_radii_numpy

    pts, (h, w) = _frame()
    pts = pts.copy()
    pts[np.random.default_rng(6).random(len(pts)) < holes] = np.nan
    ok = np.isfinite(pts).all(axis=1)
    rng = np.random.default_rng(7)
    for half, rows in (
        (1, np.arange(h * w)),
        (4, rng.permutation(h * w)[:900]),
        (9, [0, h * w - 1]),
    ):
        rows = np.asarray(rows, dtype=np.int64)
        o1, o2 = np.full(h * w, np.nan), np.full(h * w, np.nan)
        window_radii(pts, ok, h, w, half, rows, o1)
        window_radii_numpy(pts, ok, h, w, half, rows, o2)
        _equal(o1, o2)


@pytest.mark.parametrize(("name", "pts", "leaf", "lengths"), list(_graphs())[::2])
def test_the_ring_mean_peer_is_the_kernel(name, pts, leaf, lengths):
    from curvskel._kernels.graph_numpy import ring_mean_all_numpy

    g = adjacency_voxel(pts, leaf, lengths=lengths)
    rng = np.random.default_rng(8)
    values = rng.normal(size=g.shape[0]) * 10.0 ** rng.uniform(-3, 3, g.shape[0]) + 1e4
    o1, o2 = np.empty(g.shape[0]), np.empty(g.shape[0])
    graph.ring_mean_all(g.indptr, g.indices, values, o1)
    ring_mean_all_numpy(g.indptr, g.indices, values, o2)
    _equal(o1, o2)


@pytest.mark.parametrize("name", list(_clouds()))
def test_the_curvature_peer_is_the_kernel(name):
    from curvskel._kernels.curvature_numpy import finish_numpy

    pts = _clouds()[name]
    n = len(pts)
    rc = radius.RadiusCells.build(pts, np.arange(n), _radius_of(pts)[0], n)
    evals, normals, sizes = rc.pca(pts)  # NaN rows, collinear and flat rows among them
    evals[: n // 50] = [0.0, 0.0, 1.0]  # collinear: a middle eigenvalue of 0
    sizes[n // 50 : n // 25] = 0  # empty rows: degenerate, not counted
    for target, towards in (
        (np.array([0.0, 0.0, 1.0]), False),
        (np.array([0.3, -0.2, 0.0]), False),
        (pts.mean(axis=0) + [0.0, 0.0, 2.0], True),
    ):
        runs = [
            _run(f, pts, sizes, evals, normals.copy(), target, towards, np.empty(n))
            for f in (eigen._finish, finish_numpy)
        ]
        assert runs[0][0] == runs[1][0]
        _equal(runs[0][1][3], runs[1][1][3])  # normals
        _equal(runs[0][1][6], runs[1][1][6])  # curvature


def test_every_peer_is_asked_for_where_its_kernel_runs(monkeypatch):
    # the wiring: an analysis of a cloud and of a frame with windows asks the rule about every
    # kernel of the table (a call site that calls its kernel directly would never run the peer)
    import sys

    import curvskel

    asked = set()
    rule = _first_run.use_peer

    def spy(dispatcher, rows):
        asked.add(_first_run._name(dispatcher))
        return rule(dispatcher, rows)

    for mod in list(sys.modules.values()):
        if getattr(mod, "__name__", "").startswith("curvskel") and (
            getattr(mod, "use_peer", None) is rule
        ):
            monkeypatch.setattr(mod, "use_peer", spy)
    monkeypatch.setenv("CURVSKEL_PEERS", "always")
    curvskel.analyze(_clouds()["dented sheet"], up=(0, 0, 1))
    pts, (h, w) = _frame()
    curvskel.analyze(pts.reshape(h, w, 3), window="auto")
    assert set(_first_run.PEER_S_PER_ROW) <= asked
