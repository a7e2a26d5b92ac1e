"""Tests of the paper's items: level-curve clusters, gradient paths, transversal profiles,
branches, the c = epsilon boundary, the paper mode of analyze, and the boundary-growth onset.

Analytic surfaces: a radial field (level curves are concentric circles, gradient paths radii),
round and elliptic Gaussian dents (one branch group; two), a smoothed step (an abrupt slope).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from curvskel import analyze
from curvskel.core.adjacency import adjacency_voxel
from curvskel.core.gradient_paths import STOP_BOUNDARY, epsilon_boundary, gradient_paths
from curvskel.core.level_clusters import LevelClusters, level_clusters, outer_points
from curvskel.core.levels import curvature_levels, level_edges
from curvskel.core.paper import paper_regions
from curvskel.core.reference import Plane
from curvskel.core.transversal import (
    CURVATURE_SLOPE_STEEP,
    TransversalProfile,
    branches,
    transversal_profile,
)
from curvskel.sequence.tracking import onset_boundary_growth

H = 0.002  # point spacing (m)
XY_PLANE = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, 0)


def _sheet(half=0.06, seed=0):
    """A jittered grid of spacing H on [-half, half]^2 (x, y) and its octree adjacency."""
    rng = np.random.default_rng(seed)
    g = np.arange(-half, half + 1e-9, H)
    x, y = np.meshgrid(g, g)
    x = x.ravel() + rng.uniform(-0.3, 0.3, x.size) * H
    y = y.ravel() + rng.uniform(-0.3, 0.3, y.size) * H
    return x, y


def _cloud(z, x, y, noise=1e-5, seed=0):
    return np.column_stack([x, y, z + np.random.default_rng(seed).normal(0, noise, z.size)])


# -- level clusters -------------------------------------------------------------------------


def _radial_levels():
    x, y = _sheet()
    pts = np.column_stack([x, y, np.zeros_like(x)])
    r = np.hypot(x, y)
    c = 1.0 / (1.0 + (r / 0.015) ** 2)
    # 5 levels on [0.1, 1]: edges geomspace(0.1, 1, 5) -> c = 0.1 at r = 0.045 m etc.
    return pts, r, c, curvature_levels(c, 0.1, n_levels=5), adjacency_voxel(pts, 1.25 * H)


def test_radial_field_gives_concentric_nested_rings():
    pts, r, c, lev, graph = _radial_levels()
    lc = level_clusters(lev, graph, points=pts)
    assert lc.n_clusters == 5  # one disc and four rings, nothing broken
    np.testing.assert_array_equal(lc.level, [4, 3, 2, 1, 0])
    # ring k spans the radii where c crosses its band edges: c = 1 / (1 + (r / 0.015)^2)
    # level L >= 1 holds edges[L - 1] <= c < edges[L], edges = geomspace(0.1, max c, 5)[:-1]
    edges = level_edges(c, 0.1, 5)
    r_edge = 0.015 * np.sqrt(1.0 / edges - 1.0)  # the radius where c equals each edge
    for k in range(5):
        rk, lv = r[lc.labels == k], lc.level[k]
        assert rk.max() <= (r_edge[lv - 1] if lv > 0 else np.inf) + 1e-9
        assert rk.min() >= (r_edge[lv] if lv < 4 else 0.0) - 1e-9
    np.testing.assert_array_equal(lc.parent, [1, 2, 3, 4, -1])  # each ring encloses the next
    np.testing.assert_array_equal(lc.outer, [False, False, False, False, True])
    assert lc.ancestors(0) == [1, 2, 3, 4]
    np.testing.assert_array_equal(lc.depth(), [4, 3, 2, 1, 0])


def _brute_parent(lc: LevelClusters, graph, outer):
    """Innermost enclosing cluster by removal: A encloses B iff without A's points no path joins
    B to the outer edge."""
    n = lc.labels.size
    enclosers = {b: [] for b in range(lc.n_clusters)}
    for a in range(lc.n_clusters):
        keep = lc.labels != a
        d = sp.diags(keep.astype(float))
        g = sp.csr_matrix(d @ graph @ d)
        _, comp = connected_components(g, directed=False)
        reach = np.zeros(comp.max() + 1, bool)
        reach[comp[outer & keep]] = True
        for b in range(lc.n_clusters):
            if b != a and not reach[comp[np.flatnonzero(lc.labels == b)[0]]]:
                enclosers[b].append(a)
    del n
    parent = np.full(lc.n_clusters, -1)
    for b, enc in enclosers.items():
        if enc:  # the innermost encloser is the one enclosed by all the others
            parent[b] = max(enc, key=lambda a: len(enclosers[a]))
    return parent


def test_nesting_matches_removal_oracle_on_two_dents():
    # rings several points wide: a ring one point wide does not separate on an 8-connected
    # sampling (a diagonal step crosses it), and then encloses nothing, as the oracle agrees
    x, y = _sheet(half=0.06, seed=3)
    pts = np.column_stack([x, y, np.zeros_like(x)])
    c = np.exp(-((x - 0.025) ** 2 + y**2) / 2e-4) + 0.6 * np.exp(
        -((x + 0.025) ** 2 + (y - 0.01) ** 2) / 1.5e-4
    )
    lev = curvature_levels(c, 0.05, n_levels=4)
    graph = adjacency_voxel(pts, 1.25 * H)
    outer = outer_points(pts, graph)
    lc = level_clusters(lev, graph, outer=outer)
    np.testing.assert_array_equal(lc.parent, _brute_parent(lc, graph, outer))
    # two dents: two separate top-level discs, each in a ring nested in the one flat cluster
    assert (lc.level == 0).sum() == 1 and lc.outer[lc.level == 0].all()
    flat = int(np.flatnonzero(lc.level == 0)[0])
    tops = np.flatnonzero(lc.level == 3)
    assert tops.size == 2  # one bottom disc per dent, each in rings inside the flat cluster
    for k in tops:
        assert lc.ancestors(k)[-1] == flat and len(lc.ancestors(k)) >= 2


def test_outer_points_are_the_border():
    x, y = _sheet(half=0.03)
    pts = np.column_stack([x, y, np.zeros_like(x)])
    o = outer_points(pts, adjacency_voxel(pts, 1.25 * H))
    edge = np.maximum(np.abs(x), np.abs(y))
    assert (edge[o] > 0.03 - 2.5 * OUTER_CELL_WIDTH).all()
    assert o[edge > 0.03 - 0.5 * H].mean() > 0.95


OUTER_CELL_WIDTH = 2 * H  # OUTER_CELL_EDGES median edges of about H


def test_level_clusters_errors():
    graph = sp.identity(3, format="csr")
    with pytest.raises(ValueError, match="give `outer`"):
        level_clusters([0, 1, 0], graph)
    with pytest.raises(ValueError, match="`adjacency` must have shape"):
        level_clusters([0, 1], graph, outer=[True, True])


# -- gradient paths -------------------------------------------------------------------------


def test_gradient_paths_of_a_radial_field_run_along_radii():
    pts, r, c, _, graph = _radial_levels()
    start = int(np.argmin(r))
    gp = gradient_paths(pts, c, graph, start, stop=0.1, plane=XY_PLANE, launch=3 * H)
    assert len(gp.paths) == 12 and gp.reached.all()
    for theta, path in zip(gp.directions, gp.paths, strict=True):
        d = pts[path, :2] - pts[start, :2]
        end = d[-1] / np.linalg.norm(d[-1])
        # along a radius: every point within 2 spacings of the ray through its end (a step to a
        # graph neighbour turns up to ~22 degrees off the gradient, as D8 flow directions) ...
        assert np.abs(d @ np.array([-end[1], end[0]])).max() <= 2 * H
        # ... in the launch direction, ending where c first falls to 0.1: r = 0.045 m
        assert abs(np.angle(np.exp(1j * (np.arctan2(end[1], end[0]) - theta)))) < np.radians(25)
        assert 0.045 - 1e-9 <= r[path[-1]] <= 0.045 + 1.5 * H
        assert np.all(np.diff(c[path][1:]) < 0)  # descending after the launch


def test_gradient_path_on_a_chain_and_its_stops():
    # Along y: launched at -90, +90 deg
    pts = np.column_stack([np.zeros(6), np.arange(6.0), np.zeros(6)])
    chain = sp.diags([1.0, 1.0], [-1, 1], shape=(6, 6), format="csr")
    f = [0.1, 0.3, 0.9, 0.5, 0.2, 0.4]
    gp = gradient_paths(pts, f, chain, 2, n_paths=2, plane=XY_PLANE)
    assert [p.tolist() for p in gp.paths] == [[2, 1, 0], [2, 3, 4]]
    assert gp.stops == ["edge", "minimum"]  # 4 is a local minimum: 0.4 at 5 is higher
    gp = gradient_paths(pts, f, chain, 2, n_paths=2, plane=XY_PLANE, stop=0.35)
    assert gp.stops == [STOP_BOUNDARY, STOP_BOUNDARY] and [p[-1] for p in gp.paths] == [1, 4]
    with pytest.raises(ValueError, match="start point 9"):
        gradient_paths(pts, f, chain, 9)


def test_epsilon_boundary_matches_brute_force():
    rng = np.random.default_rng(4)
    x, y = _sheet(half=0.02, seed=4)
    pts = np.column_stack([x, y, np.zeros_like(x)])
    graph = adjacency_voxel(pts, 1.25 * H)
    c = np.exp(-(x**2 + y**2) / 2e-4) + rng.normal(0, 0.01, x.size)
    eps = 0.3
    regions, _ = paper_regions(c, graph, eps)
    dense = graph.toarray() != 0
    for reg in regions:
        got = epsilon_boundary(c, graph, reg, eps)
        want = [i for i in reg if (dense[i] & (c < eps)).any()]
        np.testing.assert_array_equal(got, want)
        assert (c[got] >= eps).all()


def test_paper_regions_are_the_components_above_epsilon():
    x, y = _sheet(half=0.04, seed=5)
    pts = np.column_stack([x, y, np.zeros_like(x)])
    graph = adjacency_voxel(pts, 1.25 * H)
    c = np.exp(-((x - 0.015) ** 2 + y**2) / 1e-4) + 0.6 * np.exp(-((x + 0.018) ** 2 + y**2) / 5e-5)
    regions, dropped = paper_regions(c, graph, 0.2, min_points=5)
    above = np.flatnonzero(c >= 0.2)
    sub = graph[above][:, above]
    k, comp = connected_components(sub, directed=False)
    want = sorted((np.sort(above[comp == j]) for j in range(k)), key=lambda idx: -c[idx].max())
    assert dropped == sum(len(w) < 5 for w in want)
    want = [w for w in want if len(w) >= 5]
    assert len(regions) == len(want) == 2
    for got, w in zip(regions, want, strict=True):
        np.testing.assert_array_equal(got, w)


# -- transversal profiles, slope, branches ---------------------------------------------------


def test_gaps_and_slope_of_a_linear_profile():
    # c = 1 - 10 d along a straight path: every gap and the slope are 10 per unit length
    n = 11
    pts = np.column_stack([np.linspace(0, 0.09, n), np.zeros(n), np.zeros(n)])
    c = 1.0 - 10.0 * pts[:, 0]
    lev = curvature_levels(c, 0.1, n_levels=4)
    chain = sp.diags([1.0, 1.0], [-1, 1], shape=(n, n), format="csr")
    lc = level_clusters(lev, chain, outer=np.arange(n) == n - 1)
    tp = transversal_profile(pts, c, np.arange(n), lc, radius=0.02)
    assert tp.levels.tolist() == sorted(tp.levels.tolist(), reverse=True) and len(
        tp.clusters
    ) == len(set(lev))
    np.testing.assert_allclose(tp.gaps, 10.0, rtol=1e-9)
    assert tp.slope == pytest.approx(10.0, rel=1e-9)
    assert tp.relative_slope == pytest.approx(10.0 * 0.02 / 1.0, rel=1e-9)
    assert tp.slope_class == "smooth"


def _profile(length, tail):
    d = np.linspace(0, length, 5)
    c = np.array([1.0, 0.5, tail, tail, tail])
    z = np.zeros(5, dtype=np.int64)
    return TransversalProfile(
        z, d, d, c, z[:1], z[:1], z[:1], np.zeros(0), float(length), 0.0, 0.0, "flat", True
    )


def test_branches_of_equal_paths_are_one():
    b = branches([_profile(0.02, 0.01) for _ in range(12)], np.linspace(-3, 3, 12))
    assert (b.n_groups, b.n_branches) == (1, 1)


def test_branches_of_an_elongated_set_are_two_groups_and_four_arms():
    angles = -np.pi + (np.arange(12) + 0.5) * np.pi / 6
    lengths = 0.01 * (1 + np.abs(np.cos(angles)) ** 8 * 2)  # long only near 0 and pi
    b = branches([_profile(v, 0.01) for v in lengths], angles)
    assert b.n_groups == 2 and b.n_branches == 4
    assert b.group_length[0] > 1.5 * b.group_length[1]


def test_branches_of_fig3_groups_by_tail_curvature():
    # Fig. 3: group 1 = paths 1, 2, 4, 6, 8, 11 (tend to 0.03), group 2 = 3, 5, 7, 9, 10, 12 (0.005)
    tails = [0.03 if k in (1, 2, 4, 6, 8, 11) else 0.005 for k in range(1, 13)]
    b = branches([_profile(0.02, t) for t in tails], np.arange(12.0))
    assert b.n_groups == 2
    assert b.group_curvature == pytest.approx([0.03, 0.005])
    # runs in angle order: [1 2] [3] [4] [5] [6] [7] [8] [9 10] [11] [12]
    assert b.n_branches == 10


# -- the paper mode end to end ---------------------------------------------------------------


@pytest.fixture(scope="module")
def big_sheet():
    return _sheet(half=0.1)


def test_paper_mode_paraboloid_equal_branches(big_sheet):
    x, y = big_sheet
    res = analyze(_cloud(10.0 * (x**2 + y**2), x, y), method="paper")
    assert res.parameters["method"] == "paper"
    assert res.n_deformations == 1
    d = res.deformations[0]
    pts = res.cloud.points
    assert np.hypot(*pts[d.region.critical, :2]) < 2 * H  # the maximum curvature: the apex
    gp = d.paper.gradient
    assert gp.reached.all()  # every path descends to the boundary level
    ends = np.array([np.linalg.norm(pts[p[-1], :2] - pts[p[0], :2]) for p in gp.paths])
    assert ends.std() / ends.mean() < 0.1  # a circle of c = epsilon around the apex
    for p in gp.paths:  # along radii: within 3 spacings of the ray through the end (the PCA
        dd = pts[p, :2] - pts[p[0], :2]  # curvature of a noisy cloud wobbles the descent)
        u = dd[-1] / np.linalg.norm(dd[-1])
        assert np.abs(dd @ np.array([-u[1], u[0]])).max() <= 3 * H
    assert (d.paper.branches.n_groups, d.paper.branches.n_branches) == (1, 1)
    # boundary: where c falls to epsilon, exactly the epsilon boundary of the curvature region
    eps = res.thresholds.seed
    assert res.thresholds.boundary == eps == pytest.approx(res.thresholds.otsu)
    graph = adjacency_voxel(pts, res.parameters["adjacency"]["leaf"])
    np.testing.assert_array_equal(
        d.region.boundary_indices,
        epsilon_boundary(res.curvature.curvature, graph, d.region.indices, eps),
    )
    np.testing.assert_array_equal(
        res.boundary, np.isin(np.arange(len(pts)), d.region.boundary_indices)
    )
    doc = res.to_dict()
    assert doc["parameters"]["method"] == "paper"
    assert doc["deformations"][0]["paper"]["n_branches"] == 1
    assert doc["level_clusters"]["n_clusters"] == res.level_clusters.n_clusters


def test_paper_mode_elliptic_dent_two_groups(big_sheet):
    x, y = big_sheet
    z = -0.01 * np.exp(-0.5 * ((x / 0.03) ** 2 + (y / 0.015) ** 2))
    res = analyze(_cloud(z, x, y), method="paper")
    assert res.n_deformations == 1
    b = res.deformations[0].paper.branches
    assert b.n_groups == 2 and b.n_branches == 4


def test_paper_mode_step_is_abrupt_and_a_dent_is_not(big_sheet):
    x, y = big_sheet
    step = analyze(_cloud(0.004 / (1 + np.exp(-x / 0.0005)), x, y), method="paper")
    dent = analyze(_cloud(-0.01 * np.exp(-0.5 * (x**2 + y**2) / 0.02**2), x, y), method="paper")
    assert step.n_deformations == 1 and dent.n_deformations == 1
    s_step = [p.relative_slope for p in step.deformations[0].paper.profiles]
    s_dent = [p.relative_slope for p in dent.deformations[0].paper.profiles]
    # across the step the curvature window's response falls from its peak within one radius
    assert max(s_step) >= CURVATURE_SLOPE_STEEP > max(s_dent)
    assert max(s_step) > 2 * max(s_dent)
    assert "steep" in [p.slope_class for p in step.deformations[0].paper.profiles]
    assert "steep" not in [p.slope_class for p in dent.deformations[0].paper.profiles]


def test_default_mode_records_its_method_and_nothing_of_the_paper(analysis):
    assert analysis.parameters["method"] == "default"
    doc = analysis.to_dict()
    assert "level_clusters" not in doc and all("paper" not in d for d in doc["deformations"])


def test_method_errors():
    x, y = np.meshgrid(np.arange(20.0), np.arange(20.0))
    pts = _cloud(np.zeros(400), x.ravel(), y.ravel())
    with pytest.raises(ValueError, match="`method` must be one of 'default', 'paper'; got 'ours'"):
        analyze(pts, method="ours")
    with pytest.raises(ValueError, match="`boundary_threshold` has no meaning with method='paper'"):
        analyze(pts, method="paper", boundary_threshold=0.01)
    with pytest.raises(ValueError, match="method='paper' runs the paper's single curvature scale"):
        analyze(pts, method="paper", octaves=2)


# -- the boundary-growth onset (Fig. 5) --------------------------------------------------------


def test_onset_boundary_growth():
    rng = np.random.default_rng(0)
    approach = 50 + rng.integers(-4, 5, 10)  # noise regions: a count that wanders by a few points
    press = 50 + np.cumsum(rng.integers(20, 40, 20))
    hold = press[-1] + rng.integers(-4, 5, 15)
    series = np.concatenate([approach, press, hold])
    assert onset_boundary_growth(series) == 10
    spike = series.copy()
    spike[4] += 200  # one frame's false burst, gone the next frame: not a contact
    assert onset_boundary_growth(spike) == 10
    assert onset_boundary_growth(approach) is None
    assert onset_boundary_growth([5]) is None
