"""The scene zoo's generator and scorer (issue "The camera sees a scene").

Not curvskel's detection: ``benchmarks/accuracy/scene_zoo.py`` measures that. The
truth is checked against geometry written out again here: a ray meets the
plane z = 0 at the depth of the line-plane intersection, a box face's points
lie in the face's plane, a can's at its radius, a dent's at the analytic
height, the footprint inside the analytic radius.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

import curvskel
from curvskel.simulate import Fingertip, Sphere
from curvskel.simulate import _scene_zoo as sz
from curvskel.simulate._scene_zoo import Box, Can, SceneSpec, build, score, score_labelled
from curvskel.simulate._zoo_shapes import Cap, Gaussian

MM = 1e-3
FULL = sz.scene_zoo_specs("full")
FAST = sz.scene_zoo_specs("fast")
BY_NAME = {s.name: s for s in FULL}
#: A noise-free camera: the truth's geometry is then exact.
EXACT = {"depth_noise": 0.0, "quantization": 0.0, "resolution": (160, 120)}


def _world(scene):
    """The frame's valid points in the table's frame, and the mask of valid points."""
    cam = sz.camera_of(scene.spec)
    rot, position = cam.pose()
    valid = scene.cloud.valid
    return scene.cloud.points[valid] @ rot + position, valid


def _gauss(x, y, depth, sigma, center):
    return depth * np.exp(-((x - center[0]) ** 2 + (y - center[1]) ** 2) / (2 * sigma**2))


# -- the spec list -----------------------------------------------------------------------------


def test_names_unique_and_every_axis_has_several_scenes():
    names = [s.name for s in FULL]
    assert len(names) == len(set(names))
    for axis in sz.SCENE_AXES:
        assert sum(s.axis == axis for s in FULL) >= 3, axis
    assert [s.name for s in FAST] == [s.name for s in FULL if s.fast]
    assert 8 <= len(FAST) <= 12


def test_camera_angles_and_noise_in_the_issue_s_range():
    frames = [s for s in FULL if s.output == "frame"]
    assert min(s.tilt for s in frames) == 30.0 and max(s.tilt for s in frames) == 60.0
    assert all(1.5e-3 <= s.depth_noise <= 3e-3 and s.quantization > 0 for s in FULL)
    fractions = sorted({s.outliers for s in FULL if s.axis == "outliers" and s.outliers})
    assert fractions[0] == 0.0002 and fractions[-1] == 0.02


def test_bad_spec_is_refused():
    with pytest.raises(ValueError, match="`axis` must be one of"):
        SceneSpec("x", "colour")
    with pytest.raises(ValueError, match="`output` must be one of"):
        SceneSpec("x", "floor", output="mesh")
    with pytest.raises(ValueError, match="needs its `center`"):
        SceneSpec("x", "floor", (Gaussian(-0.01, 0.02),))
    with pytest.raises(ValueError, match="`subset` must be"):
        sz.scene_zoo_specs("all")
    with pytest.raises(ValueError, match="sinks into the table"):
        build(
            SceneSpec(
                "x",
                "indenter",
                (Gaussian(-10 * MM, 5 * MM, center=(0, 0)),),
                indenter=Sphere(0.03, center=(0.0, 0.0)),
                **EXACT,
            )
        )
    with pytest.raises(ValueError, match="not in view"):
        build(SceneSpec("x", "floor", (Gaussian(-10 * MM, 20 * MM, center=(3.0, 0.0)),), **EXACT))


# -- determinism -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["floor-flying-50deg", "outliers-2pct", "plate-clamps-scan"])
def test_build_is_deterministic_per_seed(name):
    spec = dataclasses.replace(BY_NAME[name], resolution=(160, 120))
    a, b = build(spec), build(spec)
    assert np.array_equal(a.cloud.points, b.cloud.points, equal_nan=True)
    assert np.array_equal(a.surface, b.surface) and np.array_equal(a.labels, b.labels)
    other = build(dataclasses.replace(spec, seed=spec.seed + 1000))
    assert not np.array_equal(other.cloud.points, a.cloud.points, equal_nan=True)


@pytest.mark.parametrize("spec", FAST, ids=lambda s: s.name)
def test_fast_scenes_hold_their_truth(spec):
    scene = build(spec)
    n = scene.cloud.n_points
    assert scene.surface.shape == scene.labels.shape == scene.noise.shape == (n,)
    assert scene.surface.dtype == scene.labels.dtype == np.int32
    assert scene.own.shape == (spec.n_deformations, n)
    assert len(scene.depths) == len(scene.visible_depths) == len(scene.hosts)
    # every deformation holds points, all on its host surface; nothing off the valid points
    for g, host in enumerate(scene.hosts):
        assert (scene.labels == g).any()
        assert np.all(scene.surface[scene.labels == g] == host)
    assert np.all(scene.surface[~scene.cloud.valid] == -1)
    assert np.all(scene.labels[~scene.cloud.valid] == -1)
    if spec.output == "frame":
        assert scene.cloud.organized and scene.cloud.viewpoint is not None
    else:
        assert not scene.cloud.organized and scene.cloud.viewpoint is None


# -- geometry ----------------------------------------------------------------------------------


@pytest.mark.parametrize("tilt", [30.0, 47.0, 60.0])
def test_ray_cast_table_depth_is_the_line_plane_intersection(tilt):
    spec = SceneSpec("t", "camera-angle", tilt=tilt, distance=0.7, **EXACT)
    scene = build(spec)
    cam = sz.camera_of(spec)
    rot, position = cam.pose()
    rays = cam.rays()  # camera frame, z = 1
    d = rays @ rot  # the same rays in the table's frame
    # the camera at height distance cos(tilt) sees z = 0 at depth -c_z / d_z
    assert position[2] == pytest.approx(0.7 * math.cos(math.radians(tilt)))
    expected = -position[2] / d[:, 2]
    v = scene.cloud.valid
    assert v.mean() > 0.9
    np.testing.assert_allclose(scene.cloud.points[v, 2], expected[v], rtol=1e-12)
    world, _ = _world(scene)
    np.testing.assert_allclose(world[:, 2], 0.0, atol=1e-12)
    assert np.all(scene.surface[v] == 0)


def test_box_faces_lie_in_their_planes_with_the_analytic_normals():
    yaw = 25.0
    box = Box((0.16, 0.10, 0.12), (0.05, 0.04), yaw)
    scene = build(SceneSpec("t", "objects", boxes=(box,), tilt=45.0, **EXACT))
    world, valid = _world(scene)
    surface = scene.surface[valid]
    a = math.radians(yaw)
    eu, ev = np.array([math.cos(a), math.sin(a), 0.0]), np.array([-math.sin(a), math.cos(a), 0.0])
    normals = {
        "box 0 top": np.array([0.0, 0.0, 1.0]),
        "box 0 side -v": -ev,
        "box 0 side +u": eu,
        "box 0 side -u": -eu,
    }
    seen = 0
    for name, n in normals.items():
        sid = scene.surfaces.index(name)
        pts = world[surface == sid]
        if len(pts) < 30:
            continue
        seen += 1
        centred = pts - pts.mean(axis=0)
        fitted = np.linalg.svd(centred, full_matrices=False)[2][2]
        assert abs(fitted @ n) == pytest.approx(1.0, abs=1e-9), name
        assert np.abs(centred @ n).max() < 1e-9
    assert seen >= 2  # the camera sees the top and at least one side
    top = world[surface == scene.surfaces.index("box 0 top")]
    np.testing.assert_allclose(top[:, 2], 0.12, atol=1e-12)
    local = top[:, :2] - np.array(box.center)
    assert np.abs(local @ eu[:2]).max() <= 0.08 + 1e-9 and np.abs(local @ ev[:2]).max() <= 0.05


def test_dent_height_and_footprint_radius_are_analytic():
    depth, sigma, c = -10 * MM, 20 * MM, (0.02, -0.01)
    scene = build(
        SceneSpec("t", "camera-angle", (Gaussian(depth, sigma, center=c),), tilt=40.0, **EXACT)
    )
    world, valid = _world(scene)
    on = scene.surface[valid] == 0
    x, y, z = world[on].T
    np.testing.assert_allclose(z, _gauss(x, y, depth, sigma, c), atol=1e-10)
    # noise-free: footprint where |d| >= 0.1 |D|, the disc r <= sigma sqrt(2 ln 10)
    r = np.hypot(x - c[0], y - c[1])
    radius = sigma * math.sqrt(2 * math.log(10))
    inside = scene.labels[valid][on] == 0
    assert r[inside].max() <= radius + 1e-9 and r[~inside].min() >= radius - 1e-9
    assert inside.sum() > 150
    # the pixel nearest the centre, ~3 mm off at 160 x 120, sees 1 - exp(-(3/20)^2/2) ~ 1 % less
    assert scene.visible_depths[0] == pytest.approx(depth, rel=2e-2)


def test_cap_footprint_radius_is_analytic():
    depth, a = -8 * MM, 36 * MM
    cap = Cap(depth, a, center=(0.0, 0.0))
    scene = build(SceneSpec("t", "camera-angle", (cap,), tilt=35.0, **EXACT))
    world, valid = _world(scene)
    on = scene.surface[valid] == 0
    r = np.hypot(world[on, 0], world[on, 1])
    # the sphere of radius (a^2 + D^2) / 2|D| is 0.1 |D| above the surface at this radius
    rs = (a * a + depth * depth) / (2 * abs(depth))
    radius = math.sqrt(rs**2 - (rs - 0.9 * abs(depth)) ** 2)
    inside = scene.labels[valid][on] == 0
    assert r[inside].max() <= radius + 1e-9 and r[~inside].min() >= radius - 1e-9


def test_footprint_follows_the_noise_along_the_normal():
    spec = SceneSpec(
        "t",
        "camera-angle",
        (Gaussian(-6 * MM, 20 * MM, center=(0.0, 0.0)),),
        tilt=50.0,
        depth_noise=2.5e-3,
        quantization=2.5e-3,
        resolution=(160, 120),
    )
    scene = build(spec)
    cam = sz.camera_of(spec)
    rot, _ = cam.pose()
    rays = cam.rays()
    v = scene.cloud.valid
    z = scene.depth
    sigma_z = np.sqrt((2.5e-3 * z**2) ** 2 + (2.5e-3 * z**2) ** 2 / 12)
    n_cam = rot @ np.array([0.0, 0.0, 1.0])  # the table's normal in the camera frame
    sigma_n = sigma_z * np.abs(rays @ n_cam)
    np.testing.assert_allclose(scene.noise[v], sigma_n[v], rtol=1e-12)
    expected = np.abs(scene.own[0]) >= np.maximum(0.6 * MM, 2 * sigma_n)
    assert np.array_equal(scene.labels[v] == 0, expected[v])


def test_can_side_lies_at_its_radius_plus_the_dent():
    can = Can(0.05, 0.18, (0.0, 0.03), (Gaussian(-7 * MM, 14 * MM, center=(0.0, 0.09)),))
    scene = build(SceneSpec("t", "on-object", cans=(can,), tilt=38.0, distance=0.6, **EXACT))
    world, valid = _world(scene)
    side = scene.surface[valid] == scene.surfaces.index("can 0 side")
    rho = np.hypot(world[side, 0] - 0.0, world[side, 1] - 0.03)
    disp = scene.own[0][valid][side]
    np.testing.assert_allclose(rho, 0.05 + disp, atol=1e-10)
    assert disp.min() == pytest.approx(-7 * MM, rel=2e-2)  # the pixel nearest the centre
    # the dent faces the camera: its points lie on the camera's side of the axis
    dent = world[side][disp < -3.5 * MM]
    cam_xy = sz.camera_of(scene.spec).pose()[1][:2]
    assert np.all((dent[:, :2] - [0.0, 0.03]) @ (cam_xy - [0.0, 0.03]) > 0)
    top = scene.surface[valid] == scene.surfaces.index("can 0 top")
    np.testing.assert_allclose(world[top, 2], 0.18, atol=1e-12)


@pytest.mark.parametrize(
    "indenter",
    [
        Sphere(0.012, center=(0.0, 0.0)),
        Fingertip(0.009, 0.09, angle=math.radians(45.0), center=(0.0, 0.0), yaw=0.0),
    ],
    ids=["sphere", "finger-45deg"],
)
def test_indenter_rests_in_its_dent_and_hides_its_bottom(indenter):
    depth = -12 * MM
    scene = build(
        SceneSpec(
            "t",
            "indenter",
            (Gaussian(depth, 22 * MM, center=(0.0, 0.0)),),
            indenter=indenter,
            tilt=45.0,
            **{**EXACT, "resolution": (320, 240)},
        )
    )
    geo = scene.parameters["indenter"]
    tip, end = np.array(geo["tip_center"]), np.array(geo["end_center"])
    assert tip[2] == pytest.approx(depth + indenter.radius)  # its lowest point at the dent bottom
    world, valid = _world(scene)
    pts = world[scene.surface[valid] == scene.surfaces.index("indenter")]
    assert len(pts) > 50
    axis = end - tip
    t = np.clip((pts - tip) @ axis / max(axis @ axis, 1e-30), 0.0, 1.0)
    dist = np.linalg.norm(pts - tip - t[:, None] * axis, axis=1)
    np.testing.assert_allclose(dist, indenter.radius, atol=1e-9)
    # the bottom is hidden: the visible extreme is shallower than the analytic one
    assert scene.depths[0] == depth
    assert abs(depth) * 0.6 < abs(scene.visible_depths[0]) < abs(depth) * 0.999


def test_flying_pixels_lie_between_the_two_surfaces():
    spec = dataclasses.replace(BY_NAME["floor-flying-50deg"], **EXACT)
    scene = build(spec)
    clean = build(dataclasses.replace(spec, flying=0.0))
    flying = scene.cloud.valid & (scene.surface == -1)
    assert flying.sum() > 20 and np.array_equal(flying, scene.clutter == sz.CLUTTER["flying"])
    assert not (clean.cloud.valid & (clean.surface == -1)).any()
    h, w = 120, 160
    z_fly = scene.cloud.points[:, 2].reshape(h, w)
    z_clean = clean.cloud.points[:, 2].reshape(h, w)
    rows, cols = np.nonzero(flying.reshape(h, w))
    for r, c in zip(rows, cols, strict=True):
        near = z_clean[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        assert np.nanmin(near) < z_fly[r, c] < np.nanmax(near)


def test_outliers_are_the_stated_fraction():
    spec = dataclasses.replace(BY_NAME["outliers-2pct"], resolution=(160, 120))
    scene = build(spec)
    n_valid = scene.cloud.n_valid
    assert (scene.cloud.valid & (scene.surface == -1)).sum() == round(0.02 * n_valid)
    assert np.array_equal(
        scene.clutter == sz.CLUTTER["outlier"], scene.cloud.valid & (scene.surface == -1)
    )


def test_scans_are_the_frame_s_points_unorganized():
    base = dataclasses.replace(BY_NAME["plate-clamps-scan"], **EXACT)
    frame = build(dataclasses.replace(base, output="frame"))
    scan = build(base)
    cam_scan = build(dataclasses.replace(base, output="scan-camera"))
    world, valid = _world(frame)
    assert scan.cloud.n_points == cam_scan.cloud.n_points == frame.cloud.n_valid
    dist, _ = cKDTree(world).query(scan.cloud.points)
    assert dist.max() < 1e-12
    # the table frame's +z faces the sensor: the plate's points are at z = their displacement
    top = scan.surface == 0
    np.testing.assert_allclose(scan.cloud.points[top, 2], scan.own[0][top], atol=1e-10)
    assert sorted(cam_scan.cloud.points[:, 2]) == pytest.approx(
        sorted(frame.cloud.points[valid, 2]), abs=1e-12
    )


# -- scorer ------------------------------------------------------------------------------------


def _fake(region, depths, kinds=None, ids=None, cloud=None, surface=None):
    kinds = kinds or ["dent" if d < 0 else "bulge" for d in depths]
    ids = ids if ids is not None else list(range(len(depths)))
    defs = [
        SimpleNamespace(id=i, description=SimpleNamespace(depth=d, kind=k))
        for i, d, k in zip(ids, depths, kinds, strict=True)
    ]
    out = SimpleNamespace(region=np.asarray(region, dtype=np.int32), deformations=defs, cloud=cloud)
    if surface is not None:
        out.surface = surface
    return out


@pytest.fixture(scope="module")
def pressed():
    """A finger in its dent beside a box: the truth, the indenter and a box face in one frame."""
    spec = dataclasses.replace(
        BY_NAME["finger-tilted-sideways"],
        resolution=(160, 120),
        boxes=(Box((0.1, 0.08, 0.12), (0.12, 0.06), 20.0),),
    )
    return build(spec)


def test_the_fake_has_the_real_attribute_names():
    names = {f.name for f in dataclasses.fields(curvskel.Analysis)}
    assert {"region", "deformations", "cloud"} <= names


def test_score_of_the_truth_passes(pressed):
    s = score(_fake(pressed.labels, pressed.visible_depths, cloud=pressed.cloud), pressed)
    assert s["passed"] and s["why"] == "" and s["iou"] == [1.0] and s["depth_error"] == [0.0]


def test_score_ignores_found_points_on_other_surfaces(pressed):
    # the found region takes the whole indenter too: on the table's points it is the truth
    region = np.where(
        (pressed.labels == 0) | (pressed.surface == pressed.surfaces.index("indenter")), 0, -1
    )
    s = score(_fake(region, pressed.visible_depths), pressed)
    assert s["iou"] == [1.0] and s["passed"]
    # half of it on the table's own points: IoU = half
    inside = np.flatnonzero(pressed.labels == 0)
    region = pressed.labels.copy()
    region[inside[len(inside) // 2 :]] = -1
    s = score(_fake(region, pressed.visible_depths), pressed)
    assert s["iou"][0] == pytest.approx((len(inside) // 2) / len(inside))
    assert not s["passed"] and "IoU 0.50 < 0.85" in s["why"]


def test_score_names_the_surface_of_a_false_positive(pressed):
    region = pressed.labels.copy()
    face = pressed.surface == pressed.surfaces.index("box 0 top")
    region[face] = 5
    s = score(_fake(region, pressed.visible_depths + (0.12,), ids=[0, 5]), pressed)
    assert s["false_positives"] == [5] and s["fp_surfaces"] == ["box 0 top"]
    assert not s["passed"] and "found 2, expected 1" in s["why"]


def test_score_depth_against_the_visible_depth(pressed):
    d = pressed.visible_depths[0]
    s = score(_fake(pressed.labels, (1.04 * d,)), pressed)
    assert s["passed"] and s["depth_error"] == pytest.approx([0.04])
    s = score(_fake(pressed.labels, (1.06 * d,)), pressed)
    assert not s["passed"] and "depth error 6.0% > 5%" in s["why"]
    s = score(_fake(pressed.labels, (-d,), kinds=["bulge"]), pressed)
    assert not s["passed"] and "found as a bulge" in s["why"]


def test_score_noise_only():
    scene = build(dataclasses.replace(BY_NAME["nothing-table"], resolution=(160, 120)))
    nothing = np.full(scene.cloud.n_points, -1)
    assert score(_fake(nothing, ()), scene)["passed"]
    one = nothing.copy()
    one[:100] = 0
    s = score(_fake(one, (-1e-3,)), scene)
    assert not s["passed"] and s["false_positives"] == [0] and s["fp_surfaces"] == ["table top"]


def test_score_on_a_real_analysis():
    scene = build(dataclasses.replace(BY_NAME["tilt-45deg"], resolution=(160, 120)))
    analysis = curvskel.analyze(scene.cloud)
    s = score(analysis, scene)
    assert s["n_found"] == analysis.n_deformations and s["n_true"] == 1
    assert isinstance(s["passed"], bool) and len(s["iou"]) == 1


# -- labelled real frames (mOSD) ---------------------------------------------------------------


def _mosd_like():
    labels = np.zeros(1000, dtype=np.int64)
    labels[100:700] = 1
    labels[700:850] = 20
    labels[850:1000] = 31
    return labels


def test_score_labelled_counts_by_label_and_skips_absent_surfaces():
    labels = _mosd_like()
    region = np.full(1000, -1)
    region[710:760] = 0  # on the first box
    region[300:320] = 1  # on the table
    region[860:900] = 2  # on the second box
    s = score_labelled(_fake(region, (0.1, -0.01, 0.1)), labels)
    assert (s["on_objects"], s["on_table"], s["elsewhere"]) == (2, 1, 0)
    assert s["table_iou"] is None and s["object_purity"] is None
    assert not s["passed"] and "1 deformation(s) on the table" in s["why"]
    s = score_labelled(_fake(np.full(1000, -1), ()), labels)
    assert s["passed"] and s["n_found"] == 0


def test_score_labelled_table_iou_with_surfaces():
    labels = _mosd_like()
    surface = np.select([labels == 1, labels == 20, labels == 31], [0, 1, 2], -1).astype(np.int32)
    empty = np.full(1000, -1)
    s = score_labelled(_fake(empty, (), surface=surface), labels)
    assert s["table_iou"] == 1.0 and s["object_purity"] == {20: 1.0, 30: 1.0} and s["passed"]
    split = surface.copy()
    split[100:160] = 3  # a tenth of the table on a surface of its own
    s = score_labelled(_fake(empty, (), surface=split), labels)
    assert s["table_iou"] == pytest.approx(540 / 600) and not s["passed"]
    merged = surface.copy()
    merged[850:1000] = 1  # both boxes on one surface
    s = score_labelled(_fake(empty, (), surface=merged), labels)
    assert s["object_purity"][30] == 0.0 and "objects sharing surfaces" in s["why"]


def test_isolate_keeps_only_the_host_surfaces(pressed):
    alone = sz.isolate(pressed)
    indenter = pressed.surfaces.index("indenter")
    assert alone.cloud.organized and alone.cloud.shape == pressed.cloud.shape
    assert set(np.unique(alone.surface).tolist()) == {-1, 0}
    assert not alone.cloud.valid[pressed.surface == indenter].any()
    assert np.array_equal(alone.cloud.valid, pressed.surface == 0)
    assert np.array_equal(alone.labels, pressed.labels)  # the footprint lies on the host
    scan = build(dataclasses.replace(BY_NAME["plate-clamps-scan"], resolution=(160, 120)))
    plate = sz.isolate(scan)
    assert plate.cloud.n_points == (scan.surface == 0).sum() and np.all(plate.surface == 0)
    np.testing.assert_array_equal(plate.cloud.points, scan.cloud.points[scan.surface == 0])


def test_box_top_dent_is_on_the_box_top_at_its_analytic_height():
    spec = dataclasses.replace(BY_NAME["dent-on-box-top"], **EXACT)
    scene = build(spec)
    (box,) = spec.boxes
    (shape,) = box.deformations
    top = scene.surfaces.index("box 0 top")
    assert scene.hosts == (top,)
    world, valid = _world(scene)
    pts = world[scene.surface[valid] == top]
    a = math.radians(box.yaw)
    local = pts[:, :2] - np.array(box.center)
    u = local @ [math.cos(a), math.sin(a)]
    v = local @ [-math.sin(a), math.cos(a)]
    expected = box.size[2] + _gauss(u, v, shape.depth, shape.sigma, shape.center)
    np.testing.assert_allclose(pts[:, 2], expected, atol=1e-10)
    assert np.all(scene.surface[scene.labels == 0] == top)


def test_stray_clusters_float_in_front_of_the_surface():
    spec = dataclasses.replace(BY_NAME["clusters-14"], **EXACT)
    scene = build(spec)
    bare = build(dataclasses.replace(spec, clusters=0))
    blob = scene.cloud.valid & (scene.surface == -1)
    assert blob.sum() >= 14 * 9  # 14 discs of radius >= 2 px hold >= 13 pixels each, some overlap
    z, behind = scene.cloud.points[blob, 2], bare.cloud.points[blob, 2]
    assert np.all(z < 0.8 * behind + 0.05)  # at most 0.8 of the depth behind, +- the spread
    assert np.array_equal(scene.surface[~blob], bare.surface[~blob])


def test_score_labelled_on_a_real_mosd_frame(shared_data):
    from curvskel.io import read_cloud

    path = shared_data / "pcl_data_mosd" / "test0.pcd"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    cloud = read_cloud(path).decimate(4)
    analysis = curvskel.analyze(cloud)
    s = score_labelled(analysis, cloud.fields["label"])
    assert s["n_found"] == analysis.n_deformations
    assert s["on_table"] + s["on_objects"] + s["elsewhere"] == s["n_found"]
    if getattr(analysis, "surface", None) is None:
        assert s["table_iou"] is None and s["object_purity"] is None
    else:
        assert 0.0 <= s["table_iou"] <= 1.0 and set(s["object_purity"]) == {20, 30}
