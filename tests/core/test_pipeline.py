"""End-to-end detection on generated sheets, scored against their ground truth."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import curvskel
from curvskel import analyze
from curvskel.simulate import Bump, dented_sheet

SPACING = 0.002  # 2 mm sampling, the test condition
NOISE = 0.0005  # 0.5 mm, the worst noise the tests must handle


def _mask(n, idx):
    m = np.zeros(n, dtype=bool)
    m[idx] = True
    return m


def _match(result, scene):
    """For each true bump: (IoU, deformation) of the best-overlapping detection."""
    out = []
    for b in range(len(scene.bumps)):
        truth = scene.labels == b
        best, best_d = 0.0, None
        for d in result.deformations:
            m = _mask(len(truth), d.region.indices)
            iou = (m & truth).sum() / (m | truth).sum()
            if iou > best:
                best, best_d = iou, d
        out.append((best, best_d))
    return out


def _quiet_analyze(cloud, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze(cloud, **kw)


SCENES = {
    # name: (bumps, kwargs); depths 8-20 mm, sigma 12-30 mm (footprint radius 26-64 mm,
    # i.e. at least 13 point spacings: the footprint edge is only resolved to about one spacing)
    "round_medium": ([Bump((0.0, 0.0), -0.010, (0.015, 0.015))], {}),
    "round_small": ([Bump((0.02, -0.01), -0.008, (0.012, 0.012))], {}),
    "round_large": ([Bump((0.0, 0.0), -0.020, (0.030, 0.030))], {}),
    "elongated_3to1": ([Bump((0.0, 0.0), -0.010, (0.030, 0.010), angle=0.4)], {}),
    "elongated_2to1": ([Bump((0.0, 0.0), -0.010, (0.024, 0.012), angle=-1.0)], {}),
    "two_dents": (
        [Bump((-0.07, 0.0), -0.010, (0.015, 0.015)), Bump((0.07, 0.03), -0.008, (0.012, 0.012))],
        {},
    ),
    "tilted_offset": (
        [Bump((0.0, 0.0), -0.010, (0.015, 0.015))],
        {"normal": (0.3, 0.2, 1.0), "offset": (120.0, -40.0, 3.0)},
    ),
    "bulge": ([Bump((0.0, 0.0), 0.010, (0.015, 0.015))], {}),
}


@pytest.fixture(
    scope="module",
    params=[(name, noise) for name in SCENES for noise in (0.0, NOISE)],
    ids=lambda p: f"{p[0]}-noise{p[1] * 1000:g}mm",
)
def scored(request):
    name, noise = request.param
    bumps, kw = SCENES[name]
    scene = dented_sheet(bumps, spacing=SPACING, noise=noise, rng=7, **kw)
    return name, scene, _quiet_analyze(scene.cloud)


def test_number_of_deformations(scored):
    name, scene, result = scored
    assert result.n_deformations == len(scene.bumps), result.summary()


def test_footprint_iou(scored):
    name, scene, result = scored
    for iou, _ in _match(result, scene):
        assert iou >= 0.9, f"{name}: IoU {iou:.3f}"


def test_critical_point_inside_true_footprint(scored):
    name, scene, result = scored
    for b, (_, d) in enumerate(_match(result, scene)):
        assert scene.labels[d.region.critical] == b


def test_depth_kind_and_centre(scored):
    name, scene, result = scored
    for b, (_, d) in enumerate(_match(result, scene)):
        bump = scene.bumps[b]
        desc = d.description
        assert desc.kind == ("dent" if bump.depth < 0 else "bulge")
        # true depth: the bump's amplitude along the normal (the sheet is otherwise flat)
        assert desc.depth == pytest.approx(bump.depth, rel=0.08)
        # the centroid of a symmetric footprint is the bump centre, in sheet coordinates
        local = scene.cloud.points[d.region.indices].mean(axis=0)
        truth_pts = scene.cloud.points[scene.labels == b].mean(axis=0)
        assert np.linalg.norm(desc.centroid - truth_pts) < 2 * SPACING
        assert np.linalg.norm(local - truth_pts) < 2 * SPACING


def test_area_and_volume_against_truth(scored):
    name, scene, result = scored
    if name == "tilted_offset":
        pytest.skip("truth areas are computed in sheet coordinates (covered by the flat scenes)")
    cell = SPACING**2  # a jittered grid: one point per spacing^2 of sheet
    for b, (_, d) in enumerate(_match(result, scene)):
        truth = scene.labels == b
        true_area = truth.sum() * cell
        true_volume = scene.displacement[truth].sum() * cell
        assert d.description.area == pytest.approx(true_area, rel=0.12)
        assert d.description.volume == pytest.approx(true_volume, rel=0.12)


def test_homogeneity(scored):
    name, scene, result = scored
    for b, (_, d) in enumerate(_match(result, scene)):
        sx, sy = scene.bumps[b].sigma
        if max(sx, sy) / min(sx, sy) >= 3:
            assert not d.description.homogeneous, d.description.length_cv
            major, minor = d.description.axes
            assert major / minor > 2.4
        elif sx == sy:
            assert d.description.homogeneous, d.description.length_cv
            major, minor = d.description.axes
            assert major / minor < 1.2


def test_paths_are_valid_minimum_paths(scored):
    """Contiguous, from the critical point to boundary points, inside the region, length = the sum
    of the float64 distances along it."""
    name, scene, result = scored
    from curvskel.core.adjacency import adjacency_voxel

    pts = scene.cloud.points
    graph = adjacency_voxel(pts, result.parameters["adjacency"]["leaf"]).tocsr()
    for d in result.deformations:
        region = set(d.region.indices.tolist())
        boundary = set(d.region.boundary_indices.tolist())
        assert len(d.description.paths) == result.parameters["n_paths"]
        for p in d.description.paths:
            idx = p.indices
            assert idx[0] == d.region.critical
            assert idx[-1] in boundary
            assert set(idx.tolist()) <= region
            edges = [graph[a, b] for a, b in zip(idx[:-1], idx[1:], strict=True)]
            assert all(e > 0 for e in edges), "consecutive path points must be adjacent"
            # the float64 lengths between the path's points; the graph stores them rounded to float32
            steps = np.linalg.norm(np.diff(pts[idx], axis=0), axis=1)
            assert p.length == pytest.approx(float(np.sum(steps)), rel=1e-12)
            assert p.length == pytest.approx(float(np.sum(edges)), rel=1e-6)
            assert p.length == pytest.approx(d.skeleton.length_to(int(idx[-1])), rel=1e-12)


@pytest.mark.parametrize("noise", [0.0, 0.0002, NOISE])
@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.4, -0.3, 1.0)], ids=["level", "tilted"])
def test_flat_sheet_has_no_deformation(noise, normal):
    scene = dented_sheet([], spacing=SPACING, noise=noise, normal=normal, rng=3)
    result = _quiet_analyze(scene.cloud)
    assert result.n_deformations == 0
    assert (result.region == -1).all()
    assert "no deformation" in result.summary()


def test_result_records_parameters_and_version():
    scene = dented_sheet(size=(0.12, 0.12), rng=1)
    result = _quiet_analyze(scene.cloud)
    p = result.parameters
    assert p["curvskel_version"] == curvskel.__version__
    assert p["neighborhood"]["automatic"] is True
    choice = p["neighborhood"]["choice"]
    assert choice["radius"] == p["neighborhood"]["value"]
    # the noise estimate recovers the simulated 0.5 mm within 20 %
    assert choice["noise"] == pytest.approx(0.0005, rel=0.2)
    assert choice["spacing"] == pytest.approx(SPACING, rel=0.25)
    # repeating the run with the recorded scale reproduces it exactly
    again = _quiet_analyze(scene.cloud, radius=p["neighborhood"]["value"])
    np.testing.assert_array_equal(again.region, result.region)
    np.testing.assert_array_equal(again.curvature.curvature, result.curvature.curvature)


def test_explicit_k_and_thresholds_override_automatics():
    scene = dented_sheet(size=(0.15, 0.15), rng=2)
    result = _quiet_analyze(scene.cloud, k=200, seed_threshold=0.004, boundary_threshold=0.002)
    assert (
        result.parameters["neighborhood"] == pytest.approx(result.parameters["neighborhood"])
        and result.parameters["neighborhood"]["method"] == "knn"
    )
    assert result.parameters["neighborhood"]["value"] == 200
    assert result.thresholds.seed == 0.004 and result.thresholds.boundary == 0.002
    assert result.n_deformations == 1


def test_input_is_not_modified():
    scene = dented_sheet(size=(0.12, 0.12), rng=4)
    pts = scene.cloud.points.copy()
    pts.setflags(write=False)
    result = _quiet_analyze(pts)
    np.testing.assert_array_equal(pts, scene.cloud.points)
    assert result.cloud.points is not pts


@settings(max_examples=4)
@given(
    angles=st.tuples(*[st.floats(-np.pi, np.pi)] * 3),
    shift=st.tuples(*[st.floats(-100.0, 100.0)] * 3),
)
def test_rigid_motion_keeps_curvature_and_regions(angles, shift):
    from scipy.spatial.transform import Rotation

    scene = dented_sheet(size=(0.14, 0.14), rng=5)
    radius = 0.015
    base = _quiet_analyze(scene.cloud, radius=radius)
    rot = Rotation.from_euler("xyz", angles).as_matrix()
    moved = scene.cloud.points @ rot.T + np.array(shift)
    # up given: a plain array in front of the origin would face it (curvskel.core.orientation)
    other = _quiet_analyze(moved, radius=radius, up=(0.0, 0.0, 1.0))
    np.testing.assert_allclose(other.curvature.curvature, base.curvature.curvature, atol=1e-9)
    assert other.n_deformations == base.n_deformations == 1
    a, b = base.deformations[0], other.deformations[0]
    # the octree grid is axis-aligned, so the graph (and the footprint edge) moves by
    # at most a point or two per boundary step; sizes agree to a few percent
    assert abs(a.region.indices.size - b.region.indices.size) <= 0.05 * a.region.indices.size
    # with "up" +z, turning the sheet over turns a dent into a bulge
    flipped = (rot @ scene.normal)[2] < 0
    assert (b.description.kind != a.description.kind) == flipped
    assert abs(b.description.depth) == pytest.approx(abs(a.description.depth), rel=0.03)
    assert b.description.area == pytest.approx(a.description.area, rel=0.05)


def test_permutation_of_points_permutes_results():
    scene = dented_sheet(size=(0.14, 0.14), rng=6)
    perm = np.random.default_rng(0).permutation(scene.cloud.n_points)
    base = _quiet_analyze(scene.cloud, radius=0.015)
    other = _quiet_analyze(scene.cloud.points[perm], radius=0.015)
    np.testing.assert_allclose(
        other.curvature.curvature, base.curvature.curvature[perm], atol=1e-12
    )
    np.testing.assert_array_equal(other.levels, base.levels[perm])
    np.testing.assert_array_equal(other.region >= 0, base.region[perm] >= 0)
    np.testing.assert_array_equal(other.boundary, base.boundary[perm])


# --- bad input -------------------------------------------------------------------------------


def test_too_few_points():
    with pytest.raises(ValueError, match="at least 20 are needed"):
        analyze(np.random.default_rng(0).random((10, 3)))


def test_nan_coordinates_in_an_array():
    pts = dented_sheet(size=(0.05, 0.05), rng=0).cloud.points.copy()
    pts[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite coordinates.*first at index 3"):
        analyze(pts)
    pts[3, 1] = np.inf
    with pytest.raises(ValueError, match="NaN or infinite"):
        analyze(pts)


def test_wrong_shape():
    with pytest.raises(ValueError, match=r"must have shape \(N, 3\); got \(30, 2\)"):
        analyze(np.zeros((30, 2)))


def test_conflicting_and_absurd_parameters():
    pts = dented_sheet(size=(0.05, 0.05), rng=0).cloud.points
    with pytest.raises(ValueError, match="at most one of `k`, `radius` and `window`"):
        analyze(pts, k=10, radius=0.01)
    with pytest.raises(ValueError, match="`window` needs an organized cloud"):
        analyze(pts, window=5)
    with pytest.raises(ValueError, match="`radius` must be a finite number > 0; got -0.01"):
        analyze(pts, radius=-0.01)
    with pytest.raises(ValueError, match="`k` must be an integer >= 3; got 2"):
        analyze(pts, k=2)
    with pytest.raises(ValueError, match="`footprint_fraction` must be a number in"):
        analyze(pts, footprint_fraction=1.5)
    with pytest.raises(ValueError, match="`n_paths` must be an integer >= 1"):
        analyze(pts, n_paths=0)
    with pytest.raises(ValueError, match="must not exceed the seed threshold"):
        analyze(pts, seed_threshold=0.001, boundary_threshold=0.01)


def test_coincident_points():
    with (
        pytest.raises(ValueError, match="all valid points coincide"),
        pytest.warns(UserWarning, match="49 duplicate point"),
    ):
        analyze(np.ones((50, 3)))


def test_collinear_cloud():
    t = np.linspace(0.0, 1.0, 200)
    line = np.column_stack([t, 2 * t, -t])
    with pytest.raises(ValueError, match="collinear"):
        analyze(line, k=10)


def test_duplicate_points_warn_and_still_work():
    pts = dented_sheet(size=(0.12, 0.12), rng=0).cloud.points
    doubled = np.vstack([pts, pts[:500]])
    with pytest.warns(UserWarning, match="500 duplicate point"):
        result = analyze(doubled)
    assert result.n_deformations == 1


@pytest.fixture(scope="module")
def pressed_sphere():
    from curvskel.simulate import Sheet, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=8, approach=2, press=3, hold=2, release=1, max_depth=0.008)
    return simulate_sequence([Sphere(0.02)], traj, sheet=Sheet(size=(0.2, 0.2)), noise=NOISE, rng=3)


def test_reference_scan_measures_a_pressed_elastic_sheet(pressed_sphere):
    """A sphere pressed 8 mm into an elastic half-space (Hertz): its displacement fades as 1/r,
    so the ring around the dent has moved too; measured from the undeformed first frame the
    footprint matches the truth (|u| >= max(10 % depth, 2 sigma))."""
    first, peak = pressed_sphere.frames[0], pressed_sphere.frames[5]
    result = _quiet_analyze(peak.cloud, reference=first.cloud)
    assert result.n_deformations == 1
    d = result.deformations[0]
    truth = peak.labels >= 0
    found = _mask(len(truth), d.region.indices)
    assert (found & truth).sum() / (found | truth).sum() >= 0.85
    assert d.description.depth == pytest.approx(peak.truth["deformations"][0]["depth"], rel=0.05)
    # the per-point displacement is the truth's, up to the noise of both scans
    err = result.displacement - peak.displacement
    assert np.sqrt(np.mean(err**2)) < 1.6 * NOISE
    assert result.parameters["reference"] is not None


@pytest.mark.parametrize("options", [{"k": 60}, {"radius": 0.012}])
def test_reference_scan_with_explicit_neighbourhoods(pressed_sphere, options):
    first, peak = pressed_sphere.frames[0], pressed_sphere.frames[5]
    result = _quiet_analyze(peak.cloud, reference=first.cloud, **options)
    assert result.n_deformations == 1
    assert result.deformations[0].description.depth == pytest.approx(-0.008, rel=0.1)


def test_reference_scan_of_an_unpressed_frame_gives_nothing(pressed_sphere):
    first, second = pressed_sphere.frames[0], pressed_sphere.frames[1]  # both before contact
    result = _quiet_analyze(second.cloud, reference=first.cloud)
    assert result.n_deformations == 0


def test_three_finger_grasp_gives_three_deformations():
    """Three fingertips 2 cm apart pressed 8 mm: their displacement fields merge into one
    patch, which splits at its saddles into one deformation per finger."""
    from curvskel.simulate import Sheet, Trajectory, hand_grasp, simulate_sequence

    traj = Trajectory(n_frames=8, approach=2, press=3, hold=2, release=1, max_depth=0.008)
    seq = simulate_sequence(
        list(hand_grasp(3)), traj, sheet=Sheet(size=(0.2, 0.2)), noise=NOISE, rng=1
    )
    first, peak = seq.frames[0], seq.frames[5]
    result = _quiet_analyze(peak.cloud, reference=first.cloud)
    assert result.n_deformations == 3
    owners = set()
    for d in result.deformations:
        found = _mask(len(peak.labels), d.region.indices)
        ious = [
            (found & (peak.labels == k)).sum() / (found | (peak.labels == k)).sum()
            for k in range(3)
        ]
        owners.add(int(np.argmax(ious)))
        assert max(ious) >= 0.6
        assert d.description.depth == pytest.approx(-0.008, rel=0.1)
    assert owners == {0, 1, 2}


def test_small_user_scale_on_noisy_data_warns():
    # k = 30 at 2 mm spacing reaches ~6 mm: 0.5 mm noise alone gives c ~ 2 sigma^2 / r^2 ~ 0.014
    scene = dented_sheet(size=(0.12, 0.12), noise=NOISE, rng=2)
    with pytest.warns(UserWarning, match="sensor noise .* alone gives curvature"):
        result = analyze(scene.cloud, k=30)
    assert result.parameters["noise_curvature"] == pytest.approx(
        2 * result.parameters["noise"] ** 2 / result.parameters["neighborhood"]["reach"] ** 2
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        analyze(scene.cloud)  # the automatic scale does not warn


def test_count_duplicates_matches_numpy_unique():
    from curvskel._validation import count_duplicates

    rng = np.random.default_rng(4)
    pts = rng.random((5000, 3))
    pts = np.vstack([pts, pts[rng.integers(0, 5000, 700)], [[0.0, 0.0, 0.0], [-0.0, 0.0, -0.0]]])
    # 700 repeats (some twice) + the signed zero
    expected = len(pts) - len(np.unique(pts + 0.0, axis=0))
    assert count_duplicates(pts) == expected
    assert count_duplicates(rng.random((1000, 3))) == 0


def test_finite_rows_matches_numpy():
    from curvskel._validation import finite_rows

    rng = np.random.default_rng(9)
    pts = rng.normal(size=(3000, 3))
    flat = pts.reshape(-1)
    flat[rng.integers(0, flat.size, 400)] = rng.choice([np.nan, np.inf, -np.inf], 400)
    np.testing.assert_array_equal(finite_rows(pts), np.isfinite(pts).all(axis=1))
    view = pts[::3, [2, 0, 1]]  # not contiguous
    np.testing.assert_array_equal(finite_rows(view), np.isfinite(view).all(axis=1))
    assert finite_rows(np.empty((0, 3))).shape == (0,)


@pytest.fixture(scope="module")
def camera_press():
    from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=8, approach=2, press=3, hold=2, release=1, max_depth=0.008)
    return simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        camera=Camera(depth_noise=1.5e-3),
        rng=5,
    )


def test_window_auto_spans_the_automatic_radius(camera_press):
    from curvskel.core.scale import window_for_radius

    frame = camera_press.frames[5]
    result = _quiet_analyze(frame.cloud, window="auto")
    nb = result.parameters["neighborhood"]
    choice = nb["choice"]
    assert nb["method"] == "window" and nb["automatic"]
    assert nb["value"] == choice["window"] == window_for_radius(choice["radius"], choice["spacing"])
    # half-width in pixels = radius / pixel spacing, rounded; odd
    assert nb["value"] == 2 * round(choice["radius"] / choice["spacing"]) + 1
    with pytest.raises(ValueError, match="odd number of pixels or 'auto'"):
        analyze(frame.cloud, window="big")


def test_window_auto_measures_a_camera_press_like_the_radius(camera_press):
    """The fast path (image windows) against the truth of a simulated depth camera, and
    against the default automatic radius on the same frame."""
    first, peak = camera_press.frames[0], camera_press.frames[5]
    truth = peak.labels >= 0
    ious = {}
    for name, kw in (("window", {"window": "auto"}), ("radius", {})):
        result = _quiet_analyze(peak.cloud, reference=first.cloud, **kw)
        assert result.n_deformations == 1, name
        d = result.deformations[0]
        found = _mask(len(truth), d.region.indices)
        ious[name] = (found & truth).sum() / (found | truth).sum()
        assert d.description.depth == pytest.approx(
            peak.truth["deformations"][0]["depth"], rel=0.1
        ), name
        # the area of what was found, in m^2: pixel cells for windows, pi r^2 / n for the radius
        found_area = peak.truth["deformations"][0]["area"] * found.sum() / truth.sum()
        assert d.description.area == pytest.approx(found_area, rel=0.15), name
    assert ious["window"] >= 0.8
    assert ious["window"] >= ious["radius"] - 0.05
    # before contact: nothing
    assert (
        _quiet_analyze(
            camera_press.frames[1].cloud, reference=first.cloud, window="auto"
        ).n_deformations
        == 0
    )


def test_sequence_chooses_the_auto_window_once(camera_press):
    from curvskel.sequence import analyze_sequence

    clouds = [f.cloud for f in camera_press.frames]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = analyze_sequence(clouds, reference="first", window="auto", keep_analyses=True)
    window = seq.parameters["options"]["window"]
    assert isinstance(window, int) and window % 2 == 1
    assert seq.parameters["scale_choice"]["window"] == window
    assert {a.parameters["neighborhood"]["value"] for a in seq.analyses} == {window}
    assert all(a.parameters["neighborhood"]["method"] == "window" for a in seq.analyses)
    # the press is found, and nothing before contact
    assert seq.frames[5].n_deformations == 1 and seq.frames[0].n_deformations == 0


def test_scale_chosen_beforehand_equals_the_auto_window_and_is_reused(camera_press):
    """analyze(scale=choice) is analyze(window=choice.window) with the choice's spacing and
    noise recorded instead of measured again (what analyze_sequence does for every frame)."""
    from curvskel.core.scale import choose_window

    first, peak = camera_press.frames[0].cloud, camera_press.frames[5].cloud
    choice = choose_window(first.points, valid=first.valid, shape=first.shape)
    assert choose_window(first) == choice  # a PointCloud gives its own points, validity and shape
    given = _quiet_analyze(peak, scale=choice)
    plain = _quiet_analyze(peak, window=choice.window)
    assert given.n_deformations == plain.n_deformations == 1
    np.testing.assert_array_equal(
        given.deformations[0].region.indices, plain.deformations[0].region.indices
    )
    assert given.deformations[0].description.depth == plain.deformations[0].description.depth
    np.testing.assert_array_equal(given.curvature.curvature, plain.curvature.curvature)
    nb = given.parameters["neighborhood"]
    assert nb["automatic"] and nb["choice"]["window"] == choice.window
    assert (
        given.parameters["spacing"] == choice.spacing and given.parameters["noise"] == choice.noise
    )
    # the frame's own estimates differ from the reference frame's (other pixels, other noise draw)
    assert plain.parameters["noise"] != choice.noise


def test_scale_errors(camera_press):
    from curvskel.core.scale import choose_radius, choose_window

    cloud = camera_press.frames[0].cloud
    choice = choose_window(cloud.points, valid=cloud.valid, shape=cloud.shape)
    with pytest.raises(ValueError, match="either `scale` or `k`"):
        analyze(cloud, scale=choice, k=10)
    with pytest.raises(TypeError, match="ScaleChoice"):
        analyze(cloud, scale=0.01)
    flat = cloud.points[cloud.valid]
    with pytest.raises(ValueError, match="pixel window, which needs an organized cloud"):
        analyze(flat, scale=choice)
    # a radius choice works on the unstructured points
    radius = choose_radius(flat)
    assert _quiet_analyze(flat, scale=radius).parameters["neighborhood"]["value"] == radius.radius
    with pytest.raises(ValueError, match="come from the PointCloud"):
        choose_radius(cloud, shape=cloud.shape)


def test_decimate_keeps_every_step_th_pixel_and_its_fields(camera_press):
    from curvskel import PointCloud

    frame = camera_press.frames[5].cloud
    h, w = frame.shape
    rng = np.random.default_rng(0)
    fields = {"intensity": rng.random(h * w), "rgb": rng.integers(0, 255, (h * w, 3))}
    cloud = PointCloud(
        points=frame.points,
        valid=frame.valid,
        shape=frame.shape,
        fields=fields,
        units="m",
        source="frame 5",
        viewpoint=frame.viewpoint,
    )
    before = cloud.points.copy()
    for step in (2, 3, 7):
        small = cloud.decimate(step)
        rows, cols = len(range(0, h, step)), len(range(0, w, step))
        assert small.shape == (rows, cols) and small.decimation == step
        np.testing.assert_array_equal(small.grid, frame.grid[::step, ::step])
        np.testing.assert_array_equal(
            small.valid, frame.valid.reshape(h, w)[::step, ::step].ravel()
        )
        np.testing.assert_array_equal(
            small.fields["rgb"], fields["rgb"].reshape(h, w, 3)[::step, ::step].reshape(-1, 3)
        )
        np.testing.assert_array_equal(
            small.fields["intensity"], fields["intensity"].reshape(h, w)[::step, ::step].ravel()
        )
        assert small.describe()["decimation"] == step and small.source == "frame 5"
        np.testing.assert_array_equal(small.viewpoint, frame.viewpoint)
        # a result index maps back to the sensor pixel of the same point
        i = np.flatnonzero(small.valid)[::997]
        full = step * (i // cols) * w + step * (i % cols)
        np.testing.assert_array_equal(small.points[i], frame.points[full])
    assert cloud.decimate(2).decimate(3).decimation == 6
    assert cloud.decimate(1) is cloud
    np.testing.assert_array_equal(cloud.points, before)  # the input is left alone
    for bad in (0, -2, 2.0, True, "2"):
        with pytest.raises((ValueError, TypeError), match="`step` must be an integer >= 1"):
            cloud.decimate(bad)
    with pytest.raises(ValueError, match="less than 2 pixels"):
        cloud.decimate(min(h, w))
    with pytest.raises(ValueError, match="only an organized"):
        PointCloud.from_points(frame.points[frame.valid]).decimate(2)
    flat = PointCloud.from_points(frame.points[frame.valid])
    assert flat.decimate(1) is flat  # a no-op for any cloud


def test_decimated_frames_measure_the_press_like_the_full_frame(camera_press):
    """Every second pixel: the depth and the footprint against the simulation's truth, taken at
    the same pixels, and against the full-resolution analysis of the same frame."""
    first, peak = camera_press.frames[0], camera_press.frames[5]
    true_depth = peak.truth["deformations"][0]["depth"]
    full = _quiet_analyze(peak.cloud, reference=first.cloud, window="auto")
    small_peak, small_first = peak.cloud.decimate(2), first.cloud.decimate(2)
    result = _quiet_analyze(small_peak, reference=small_first, window="auto")
    assert result.n_deformations == 1 and result.cloud.decimation == 2
    assert result.to_dict()["input"]["decimation"] == 2  # recorded with the result
    d = result.deformations[0]
    assert d.description.depth == pytest.approx(true_depth, rel=0.1)
    assert d.description.depth == pytest.approx(full.deformations[0].description.depth, rel=0.05)
    # a pixel of the decimated grid stands for step^2 sensor pixels: the same area
    assert d.description.area == pytest.approx(full.deformations[0].description.area, rel=0.15)
    h, w = peak.cloud.shape
    truth = (peak.labels.reshape(h, w)[::2, ::2] >= 0).ravel()
    found = _mask(truth.size, d.region.indices)
    assert (found & truth).sum() / (found | truth).sum() >= 0.75
    assert (
        _quiet_analyze(
            camera_press.frames[1].cloud.decimate(2), reference=small_first, window="auto"
        ).n_deformations
        == 0
    )


def test_sequence_decimates_every_frame_and_the_reference(camera_press):
    from curvskel.sequence import analyze_sequence

    clouds = [f.cloud for f in camera_press.frames[:6]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = analyze_sequence(
            clouds, reference=clouds[0], window="auto", decimate=2, keep_analyses=True
        )
    assert seq.parameters["decimate"] == 2
    h, w = clouds[0].shape
    assert {a.cloud.shape for a in seq.analyses} == {((h + 1) // 2, (w + 1) // 2)}
    assert seq.frames[5].n_deformations == 1 and seq.frames[0].n_deformations == 0
    for bad in (0, 1.5, True):
        with pytest.raises((ValueError, TypeError), match="`decimate` must be an integer >= 1"):
            analyze_sequence(clouds, decimate=bad)
