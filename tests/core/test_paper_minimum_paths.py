"""Sect. 4.1's reading along the minimum (Dijkstra) paths of the paper mode, beside the gradient
paths': checked against a plain numpy reading of the same paths, and a scene where the two
readings differ in class (a narrow groove), documented as such."""

from __future__ import annotations

import numpy as np
import pytest

from curvskel import analyze
from curvskel.core.paper import PATH_KINDS
from curvskel.core.transversal import CURVATURE_SLOPE_FLAT, CURVATURE_SLOPE_STEEP
from curvskel.simulate import Bump, dented_sheet


@pytest.fixture(scope="module")
def dent():
    """The simulator's default scene: one round dent 10 mm deep, sigma 15 mm."""
    return analyze(dented_sheet(rng=0).cloud, method="paper")


def _plain_reading(points, curvature, labels, cluster_level, path, reach):
    """Sect. 4.1's reading of one path, point by point in plain numpy (no curvskel code)."""
    xyz = points[path]
    arc = [0.0]
    for k in range(1, len(path)):
        arc.append(arc[-1] + float(np.sqrt(((xyz[k] - xyz[k - 1]) ** 2).sum())))
    arc = np.array(arc)
    euclid = np.sqrt(((xyz - xyz[0]) ** 2).sum(axis=1))
    curv = curvature[path]
    crossed, entries = [], []
    for k, lab in enumerate(labels[path]):
        if not crossed or lab != crossed[-1]:
            crossed.append(int(lab))
            entries.append(k)
    gaps = [
        (curv[entries[i]] - curv[entries[i + 1]]) / (euclid[entries[i + 1]] - euclid[entries[i]])
        for i in range(len(entries) - 1)
    ]
    design = np.column_stack([arc, np.ones_like(arc)])
    slope = -np.linalg.lstsq(design, curv, rcond=None)[0][0]
    rel = slope * reach / curv.max()
    cls = (
        "flat"
        if rel < CURVATURE_SLOPE_FLAT
        else "steep"
        if rel >= CURVATURE_SLOPE_STEEP
        else "smooth"
    )
    levels = [int(cluster_level[c]) if c >= 0 else -1 for c in crossed]
    return crossed, levels, entries, np.array(gaps), arc, rel, cls


def test_minimum_path_reading_matches_plain_numpy(dent):
    assert dent.n_deformations == 1
    d = dent.deformations[0]
    m = d.paper.minimum
    assert m is not None and m.kind == "minimum"
    pts = dent.cloud.points
    c = dent.curvature.curvature
    lc = dent.level_clusters
    reach = dent.parameters["neighborhood"]["reach"]
    assert len(m.profiles) == len(d.skeleton.paths) == 12
    axes = d.region.plane.axes
    for path, prof in zip(d.skeleton.paths, m.profiles, strict=True):
        np.testing.assert_array_equal(prof.indices, path)  # the skeleton's own paths
        crossed, levels, entries, gaps, arc, rel, cls = _plain_reading(
            pts, c, lc.labels, lc.level, path, reach
        )
        assert prof.clusters.tolist() == crossed and prof.levels.tolist() == levels
        assert prof.crossings.tolist() == entries
        assert len(crossed) >= 3  # a 10 mm dent: the path crosses several level curves
        np.testing.assert_allclose(prof.gaps, gaps, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(prof.distance, arc, rtol=1e-12, atol=1e-15)
        assert prof.length == pytest.approx(arc[-1], rel=1e-12)
        assert prof.relative_slope == pytest.approx(rel, rel=1e-9)
        assert prof.slope_class == cls
        assert prof.reached_boundary and path[-1] in set(d.region.boundary_indices.tolist())
    # each path's direction: its boundary point seen from the critical point, in the plane's axes
    ends = np.array([(pts[p[-1]] - pts[p[0]]) @ axes.T for p in d.skeleton.paths])
    np.testing.assert_allclose(m.directions, np.arctan2(ends[:, 1], ends[:, 0]), atol=1e-12)
    # a round dent: one group, one branch, along either set of paths
    assert (m.branches.n_groups, m.branches.n_branches) == (1, 1)
    assert d.paper.branches.n_groups == 1


def test_both_readings_are_named_in_analysis_json(dent):
    d = dent.deformations[0]
    doc = dent.to_dict()["deformations"][0]["paper"]
    # the gradient paths' reading keeps its keys at the top level ...
    assert doc["n_branches"] == d.paper.branches.n_branches
    assert [p["slope_class"] for p in doc["transversal_paths"]] == [
        p.slope_class for p in d.paper.profiles
    ]
    assert doc["paths"] == PATH_KINDS["gradient"] and len(doc["stops"]) == 12
    # ... and the minimum paths' is beside it, named
    mp = doc["minimum_paths"]
    assert mp["paths"] == PATH_KINDS["minimum"]
    assert [p["indices"] for p in mp["transversal_paths"]] == [p.tolist() for p in d.skeleton.paths]
    assert sum(mp["slope_classes"].values()) == mp["n_paths"] == 12


def test_the_reports_steep_and_smooth_are_two_quantities(dent):
    """The report that called this dent's Dijkstra paths "steep" and its gradient paths "smooth"
    compared the height slope of the default description with the curvature slope: read the
    same way, the curvature slope is smooth along both sets of paths."""
    d = dent.deformations[0]
    assert {p.slope_class for p in d.paper.profiles} == {"smooth"}
    assert {p.slope_class for p in d.paper.minimum.profiles} == {"smooth"}
    height_classes = [p.slope_class for p in d.description.paths]
    assert height_classes.count("steep") > len(height_classes) // 2


def test_a_narrow_groove_reads_steeper_along_its_minimum_paths():
    """A case where the two readings differ in class. Across a narrow groove (sigma 6 mm against
    50 mm along it) a minimum path runs straight to the near rim: short, the curvature lost
    within about one neighbourhood radius, steep. The gradient path launched across it turns,
    after its launch, down the curvature along the groove: longer, smooth."""
    res = analyze(
        dented_sheet([Bump((0.0, 0.0), -0.005, (0.05, 0.006))], rng=0).cloud, method="paper"
    )
    assert res.n_deformations == 1
    p = res.deformations[0].paper
    g, m = p.gradient_reading, p.minimum
    assert m.slope_classes["steep"] >= g.slope_classes["steep"] + 2
    differ = []
    for j, gp in enumerate(g.profiles):  # the minimum path nearest in angle to each gradient path
        k = int(np.argmin(np.abs(np.angle(np.exp(1j * (m.directions - g.directions[j]))))))
        mp = m.profiles[k]
        if mp.slope_class == "steep" and gp.slope_class == "smooth":
            differ.append((gp.length, mp.length))
    assert len(differ) >= 2
    assert all(lg > ln for lg, ln in differ)  # the smooth gradient path is the longer one
