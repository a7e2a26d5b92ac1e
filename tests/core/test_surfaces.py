"""The scene split into surfaces (issue "The camera sees a scene"): depth-jump pieces,
outliers, crease faces, and the choice of which surfaces to analyse."""

from __future__ import annotations

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cloud import PointCloud
from curvskel.core.surfaces import fold_curvature, scene_pieces
from curvskel.simulate import _scene_zoo as zoo
from curvskel.simulate import dented_sheet


@pytest.mark.parametrize("turn", [20.0, 45.0, 90.0, 120.0])
def test_fold_curvature_matches_the_closed_form(turn):
    # A unit disc folded along y by a normal turn t: with a = x cos(t/2), b = |x| sin(t/2),
    # E[x^2] = E[y^2] = 1/4 and E|x| = 4 / (3 pi), the covariance is diagonal with
    # 1/4, cos^2(t/2) / 4 and sin^2(t/2) (1/4 - 16 / (9 pi^2)); its smallest over the sum.
    h = np.radians(turn) / 2
    ev = np.array([0.25, np.cos(h) ** 2 / 4, np.sin(h) ** 2 * (0.25 - 16 / (9 * np.pi**2))])
    assert fold_curvature(turn) == pytest.approx(ev.min() / ev.sum(), abs=2e-4)


def _two_level_grid(n_outliers=0, seed=0):
    """An organized 60 x 80 frame seen from the origin: a plane 1 m away on the left half and
    one 1.5 m away on the right (a depth jump), with isolated outlier pixels."""
    gen = np.random.default_rng(seed)
    v, u = np.mgrid[0:60, 0:80].astype(float)
    z = np.where(u < 40, 1.0, 1.5) + gen.normal(0, 5e-4, u.shape)
    grid = np.stack([(u - 40) / 100 * z, (v - 30) / 100 * z, z], axis=-1)
    far = gen.choice(60 * 80, n_outliers, replace=False)
    flat = grid.reshape(-1, 3)
    flat[far] *= gen.uniform(0.3, 0.6, (n_outliers, 1))  # on their rays, in front of both
    return PointCloud.from_grid(grid), far


def test_pieces_are_cut_at_depth_jumps_and_outliers_counted():
    cloud, far = _two_level_grid(n_outliers=25)
    pieces = scene_pieces(cloud, min_points=30)
    assert pieces.n_outliers == 25
    assert np.all(pieces.labels[far] == -1)
    left = (np.arange(cloud.n_points) % 80) < 40
    keep = np.ones(cloud.n_points, dtype=bool)
    keep[far] = False
    assert len(pieces.sizes) == 2
    assert set(np.unique(pieces.labels[left & keep])) == {
        int(pieces.labels[np.flatnonzero(left & keep)[0]])
    }
    assert pieces.sizes.sum() == cloud.n_valid - 25


def test_each_surface_gets_its_own_analysis():
    cloud, _ = _two_level_grid()
    result = analyze(cloud)
    assert len(result.surfaces) == 2 and all(s.excluded is None for s in result.surfaces)
    assert result.n_deformations == 0
    # each plane's own noise (the depth jump is not a deformation, nor in either statistic)
    assert all(s.noise < 2e-3 for s in result.surfaces)
    assert set(np.unique(result.surface[cloud.valid])) == {0, 1}
    # noise reaches each plane's seed somewhere, and those candidates are rejected, said in words
    why = result.to_dict()["why_nothing"]
    assert why.startswith(
        "candidates were found, none kept (largest curvature against the seed threshold: "
    )
    assert "smaller than min_points (too_small)" in why


def test_outliers_do_not_change_what_is_found():
    scene = dented_sheet(size=(0.16, 0.16), rng=2)
    clean = analyze(scene.cloud)
    gen = np.random.default_rng(5)
    pts = scene.cloud.points
    lo, hi = pts.min(axis=0) - [0, 0, 0.05], pts.max(axis=0) + [0, 0, 0.05]
    n = int(0.02 * len(pts))
    stray = gen.uniform(lo, hi, (n, 3))
    noisy = PointCloud.from_points(np.vstack([pts, stray]), up=(0, 0, 1))
    result = analyze(noisy)
    assert result.n_deformations == clean.n_deformations == 1
    assert result.deformations[0].description.depth == pytest.approx(
        clean.deformations[0].description.depth, rel=0.05
    )
    # the stray points farther from the sheet than the octree graph's longest edge (two
    # leaves of 1.25 spacings across a diagonal, 2 sqrt(3) 2.5 mm = 8.7 mm) are on no surface
    from scipy.spatial import cKDTree

    off = cKDTree(pts).query(stray)[0] > 0.01
    assert off.sum() > 0.7 * n
    assert np.all(result.surface[len(pts) :][off] == -1)
    assert result.n_outliers >= off.sum()
    assert np.count_nonzero(result.region[len(pts) :][off] >= 0) == 0


@pytest.fixture(scope="module")
def box_scene():
    spec = {s.name: s for s in zoo.scene_zoo_specs()}["box-beside"]
    return zoo.build(spec)


def test_a_box_beside_the_dent_is_its_own_surface_not_a_deformation(box_scene):
    result = analyze(box_scene.cloud)
    scored = zoo.score(result, box_scene)
    assert scored["passed"], scored["why"]
    analysed = [s for s in result.surfaces if s.excluded is None]
    assert len(analysed) >= 2
    table = result.deformations[0].surface
    truth = box_scene.surface
    on_table = truth[result.surface == table]
    assert np.mean(on_table == 0) > 0.99  # the dent's surface is the table top (truth id 0)


def test_choosing_a_surface(box_scene):
    cloud = box_scene.cloud
    whole = analyze(cloud, surface="whole")
    assert whole.surface is None and whole.surfaces == ()
    largest = analyze(cloud, surface="largest")
    assert sum(s.excluded is None for s in largest.surfaces) == 1
    dent = analyze(cloud).deformations[0]
    index = int(dent.region.critical)
    w = cloud.shape[1]
    by_pixel = analyze(cloud, surface=f"pixel:{index % w},{index // w}")
    by_point = analyze(cloud, surface="at:" + ",".join(f"{v:.9g}" for v in cloud.points[index]))
    for r in (by_pixel, by_point):
        assert r.n_deformations == 1
        assert sum(s.excluded is None for s in r.surfaces) == 1
    mask = analyze(cloud).surface == dent.surface
    by_mask = analyze(cloud, surface=mask)
    assert by_mask.n_deformations == 1
    assert by_mask.deformations[0].description.depth == pytest.approx(
        dent.description.depth, rel=0.05
    )


@pytest.mark.parametrize(
    "surface, match",
    [
        ("everything", "`surface` must be"),
        ("at:1,2", "needs 3 comma-separated"),
        ("pixel:9999,0", "U must be a column"),
        ("box:10,10,10,11,11,11", "at least 20 are needed"),
        (np.zeros(5, dtype=bool), "shape"),
    ],
)
def test_bad_surface_choices(box_scene, surface, match):
    with pytest.raises(ValueError, match=match):
        analyze(box_scene.cloud, surface=surface)


def test_pixel_choice_needs_a_grid():
    with pytest.raises(ValueError, match="needs an organized frame"):
        analyze(dented_sheet(size=(0.06, 0.06), rng=1).cloud, surface="pixel:1,1")


def test_mosd_table_is_one_surface_with_nothing_on_it(shared_data):
    from curvskel.io import read_cloud

    cloud = read_cloud(shared_data / "pcl_data_mosd" / "test0.pcd")
    label = cloud.fields["label"].reshape(-1)
    result = analyze(cloud)
    table = label == 1
    iou = max(
        np.sum((result.surface == s.id) & table) / np.sum((result.surface == s.id) | table)
        for s in result.surfaces
    )
    assert iou >= 0.95
    assert result.n_deformations == 0
    # each box is its own surface (or surfaces): none of them shares one with the table
    tops = {
        int(np.bincount(label[result.surface == s.id]).argmax())
        for s in result.surfaces
        if s.excluded is None
    }
    assert {1, 20, 30} <= tops


def test_mosd_box_face_edge_is_no_dent(shared_data):
    """learn3: one box face's occluding edge droops 5-14 mm over its last pixels (the depth
    camera's edge, the table behind). Before the ring had to surround a candidate, five dents
    were reported along it, each with its ring on the face's side only (a gap of 170-340
    degrees where the table takes the ring's place); none is now, on the boxes or the table,
    and the rejection is counted."""
    from curvskel.io import read_cloud

    cloud = read_cloud(shared_data / "pcl_data_mosd" / "learn3.pcd")
    label = cloud.fields["label"].reshape(-1)
    result = analyze(cloud)
    on_objects = [d for d in result.deformations if np.median(label[d.region.indices]) >= 20]
    assert on_objects == []
    assert result.n_deformations == 0
    assert result.rejected["not_surrounded"] >= 1
    why = result.why_nothing()
    assert why.startswith("candidates were found, none kept")
    assert "along a surface's edge, another surface in place of the ring (not_surrounded)" in why


@pytest.mark.parametrize("window", [None, "auto"])
def test_the_far_edge_of_a_table_is_no_bulge(shared_data, window):
    """PCL's stereo mug table: its far edge, with the wall seen beyond it, read as three
    3.4-6.1 mm bulges (both engines) while the other surfaces were projected straight down
    onto the ring's plane, where the wall behind the edge fell off the ring. Placed along the
    camera's rays, the wall takes the ring's place beyond the edge."""
    from curvskel.io import read_cloud

    cloud = read_cloud(shared_data / "pcl_test" / "table_scene_mug_stereo_textured.pcd")
    result = analyze(cloud, window=window)
    assert result.n_deformations == 0
    assert result.rejected["not_surrounded"] >= 3


def test_the_corner_of_a_kinect_frame_is_no_dent(shared_data):
    """mOSD test0 with pixel windows: the table's bottom-right corner, 1 px from the frame's
    border, sits 4.2 mm low (5.6 noise deviations of its ring), measured from a ring seen over
    a quarter turn. The ring's plane is extrapolated there; its jackknife error at the corner
    is twice the noise, and the depth is not significant against both."""
    from curvskel.io import read_cloud

    cloud = read_cloud(shared_data / "pcl_data_mosd" / "test0.pcd")
    result = analyze(cloud, window="auto")
    assert result.n_deformations == 0
    assert result.rejected["too_shallow"] >= 1


@pytest.mark.parametrize("window", [None, "auto"])
def test_a_dent_cut_by_the_frames_corner_is_still_found(window):
    """A 8 mm Gaussian dent (sigma 15 mm) centred on the corner pixel of a 160 x 120 frame of
    a wall 0.8 m away (0.5 mm noise): its ring is seen over a quarter turn, and the depth
    (over 10 deviations of the noise and the extrapolation both) keeps it."""
    rng = np.random.default_rng(0)
    f, z0 = 140.0, 0.8
    v, u = np.mgrid[0:120, 0:160].astype(float)
    cx, cy = 79.5, 59.5
    z = z0 + 5e-4 * rng.normal(size=u.shape)
    x, y = (u - cx) * z / f, (v - cy) * z / f
    xd, yd = (158 - cx) * z0 / f, (118 - cy) * z0 / f
    z = z + 0.008 * np.exp(-((x - xd) ** 2 + (y - yd) ** 2) / (2 * 0.015**2))
    cloud = PointCloud.from_grid(np.stack([(u - cx) * z / f, (v - cy) * z / f, z], axis=-1))
    result = analyze(cloud, window=window)
    assert result.n_deformations == 1
    d = result.deformations[0]
    assert d.description.kind == "dent"
    assert d.description.depth == pytest.approx(-0.008, rel=0.15)


def test_command_line_surface_up_and_the_surface_array(tmp_path, capsys):
    import json

    from curvskel.cli import main

    cloud, _ = _two_level_grid()
    path = tmp_path / "frame.npy"
    np.save(path, cloud.grid)
    out = tmp_path / "r"
    assert (
        main(
            [
                "analyze",
                str(path),
                "--surface",
                "largest",
                "--up",
                "0,0,-1",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["parameters"]["scene"]["surface"] == "largest"
    assert doc["parameters"]["orientation"] == {
        "rule": "up",
        "viewpoint": None,
        "up": [0.0, 0.0, -1.0],
    }
    assert [s["excluded"] for s in doc["surfaces"]] == [None, "not_selected"]
    surface = np.load(out / "points.npz")["surface"]
    assert surface.shape == (cloud.n_points,) and set(np.unique(surface)) == {0, 1}
    mask = tmp_path / "mask.npy"
    np.save(mask, surface == 1)
    assert main(["analyze", str(path), "--surface", f"mask:{mask}", "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["surfaces"][0]["n_points"] == int(
        np.sum(surface == 1)
    )
    for bad, match in (
        (["--up", "0,0"], "three comma-separated numbers"),
        (["--surface", "pixel:1"], "needs 2 comma-separated"),
        (["--surface", f"mask:{tmp_path / 'none.npy'}"], "mask:FILE must be a .npy file"),
    ):
        assert main(["analyze", str(path), *bad]) == 2
        assert match in capsys.readouterr().err


def test_a_table_cut_in_two_by_an_occluder_is_one_surface():
    # a plane 1 m from the camera, tilted, with a bar 0.4 m in front of it across the image
    # (the robot's arm): the depth jumps cut the table into a left and a right piece
    gen = np.random.default_rng(1)
    v, u = np.mgrid[0:80, 0:120].astype(float)
    z = 1.0 + 0.002 * (v - 40) + gen.normal(0, 4e-4, u.shape)
    bar = (u >= 55) & (u < 65)
    z = np.where(bar, 0.6 + gen.normal(0, 4e-4, u.shape), z)
    grid = np.stack([(u - 60) / 120 * z, (v - 40) / 120 * z, z], axis=-1)
    result = analyze(PointCloud.from_grid(grid))
    left, right = (u < 50).reshape(-1), (u >= 70).reshape(-1)
    assert len(set(np.unique(result.surface[left]))) == 1
    assert np.unique(result.surface[left]).tolist() == np.unique(result.surface[right]).tolist()
    assert result.surface[bar.reshape(-1)][0] != result.surface[left][0]
    assert result.n_deformations == 0


@pytest.mark.parametrize(
    "name", ["finger-vertical", "finger-tilted-away", "finger-tilted-sideways"]
)
def test_the_pressing_finger_is_left_out_and_its_dent_measured_on_the_table(name):
    # the crease band around the finger is as wide as the probe's neighbourhoods and holds
    # most of the visible dent: its table points are given back to the table, the finger's not;
    # a finger lying across its dent leaves two basins along its edge, one dent (no lobes)
    scene = zoo.build({s.name: s for s in zoo.scene_zoo_specs()}[name])
    result = analyze(scene.cloud)
    scored = zoo.score(result, scene)
    assert scored["passed"], scored["why"]
    finger = scene.surface == scene.surfaces.index("indenter")
    table = result.deformations[0].surface
    assert not np.any(finger & (result.surface == table))
    # nearly all the dent's visible points are on the table's surface (before: a fifth of them)
    dent = scene.labels == 0
    assert np.mean(result.surface[dent] == table) > 0.9
    assert abs(result.deformations[0].description.depth - scene.visible_depths[0]) < 0.05 * abs(
        scene.visible_depths[0]
    )


def _can_side(dent=-0.007, noise=3e-4, seed=0):
    """The visible half of a can (R 60 mm, axis along y, facing +z) with a Gaussian dent along
    its normal at the front (sigma 14 mm), and noise along the normal."""
    gen = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(-0.05, 0.05, 120), np.linspace(-0.06, 0.06, 140))
    x, y = x.ravel(), y.ravel()
    theta = np.arcsin(x / 0.06)
    d = dent * np.exp(-((0.06 * theta) ** 2 + y**2) / (2 * 0.014**2))
    r = 0.06 + d + gen.normal(0.0, noise, x.size)
    pts = np.column_stack([r * np.sin(theta), y, r * np.cos(theta)])
    return pts, d


def test_a_curved_surface_is_its_own_base():
    """Heights over the can's own quadric against the analytic dent: the can's side is 30 mm off
    its plane, the dent 7 mm; over the quadric the undeformed side is within the noise and the
    dent is its own depth, within 4 of the noise's deviations. A flat sheet keeps its plane."""
    from curvskel.core._base import curved_heights
    from curvskel.core.reference import fit_plane

    noise = 3e-4
    pts, d = _can_side(noise=noise)
    plane = fit_plane(pts, up=(0, 0, 1))
    h = curved_heights(pts, np.ones(len(pts), bool), plane.height(pts), noise, plane.normal)
    assert h is not None
    away = np.abs(d) < 1e-5
    assert np.sqrt(np.mean(h[away] ** 2)) < 1.5 * noise
    # fitted robustly, the quadric is pulled by the dent's tail only (a fifth of the surface's
    # points lie within its two sigmas): 0.5 mm at its middle, within the dent's 7
    assert np.sqrt(np.mean((h - d) ** 2)) < 2 * noise
    centre = np.argmin(d)
    assert abs(h[centre] - d[centre]) < 4 * noise
    flat = pts.copy()
    flat[:, 2] = np.random.default_rng(1).normal(0.0, noise, len(pts))
    plane = fit_plane(flat, up=(0, 0, 1))
    assert (
        curved_heights(flat, np.ones(len(pts), bool), plane.height(flat), noise, plane.normal)
        is None
    )


@pytest.mark.parametrize("name", ["dent-on-can", "dent-on-can-beside-box"])
def test_a_dent_on_a_can_is_found_over_the_cans_own_shape(name):
    """The scene zoo's dents on a can: over the can's plane the dent drowned in the can's own
    7 mm misfit and was never a candidate (0 found on both before); over its quadric it is one
    dent on the can, as deep as the truth within 5 %."""
    scene = zoo.build({s.name: s for s in zoo.scene_zoo_specs()}[name])
    result = analyze(scene.cloud)
    assert result.n_deformations == 1
    found = result.deformations[0]
    dent = scene.labels == 0
    assert np.mean(dent[found.region.indices]) > 0.9
    assert abs(found.description.depth - scene.depths[0]) < 0.05 * abs(scene.depths[0])
    scored = zoo.score(result, scene)
    assert scored["iou"][0] > 0.8
    # the can's surface records its base; the table is flat
    can = result.surfaces[found.surface]
    assert can.base == "quadric" and can.to_dict("m")["base"] == "quadric"
    table = max(result.surfaces, key=lambda s: s.n_points)
    assert table.base == "plane"
