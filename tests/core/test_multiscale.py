"""Tests of curvskel.core.multiscale (the octave ladder of coarser curvature scales) and of what
analyze does with it: oracles in plain numpy and scipy, a broad shallow dent only the coarser
scales see, the parameters recorded, and the two engines of an organized frame side by side."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curvskel import analyze
from curvskel.core.multiscale import (
    MAX_OCTAVES,
    MAX_RADIUS_EXTENT,
    MIN_SCALE_POINTS,
    MIN_SPREAD_FRACTION,
    curvature_scales,
    scale_radii,
)
from curvskel.core.threshold import hysteresis_thresholds
from curvskel.simulate import Bump, dented_sheet
from curvskel.simulate._zoo import footprint_labels

# ---------------------------------------------------------------------------- scale_radii


def test_scale_radii_edge_cases():
    # the bound is MAX_RADIUS_EXTENT * extent = extent / 6
    assert MAX_RADIUS_EXTENT == pytest.approx(1 / 6)
    assert scale_radii(0.01, 0.1) == []  # 0.02 > 0.1 / 6 = 0.0167: no coarser scale fits
    assert scale_radii(0.01, 0.3, octaves=0) == []
    assert scale_radii(0.01, 100.0, octaves=0) == []
    assert scale_radii(0.01, 100.0, octaves=-2) == []
    # "at most": a radius equal to the bound is kept (2 <= 12 / 6 = 2 exactly in binary)
    assert scale_radii(1.0, 12.0) == [2.0]
    # octaves bound the ladder when the extent does not: 0.02, 0.04, 0.08 (not 0.16)
    assert scale_radii(0.01, 100.0, octaves=3) == pytest.approx([0.02, 0.04, 0.08], rel=1e-15)
    assert len(scale_radii(0.01, 100.0)) == MAX_OCTAVES == 4


# ------------------------------------------------------ curvature_scales: unstructured clouds


def _pca_curvature(points, centres, radius):
    """Plain numpy / scipy: for each centre, the points within ``radius`` (kd-tree ball),
    covariance about their centroid, eigvalsh; curvature l0 / (l0 + l1 + l2) and the in-plane
    spread l1 + l2."""
    balls = cKDTree(points).query_ball_point(centres, radius)
    ev = np.empty((len(centres), 3))
    for i, ball in enumerate(balls):
        d = points[ball] - points[ball].mean(axis=0)
        ev[i] = np.linalg.eigvalsh(d.T @ d / len(ball))
    return ev[:, 0] / ev.sum(axis=1), ev[:, 1] + ev[:, 2]


def _cut_by_border(curvature, spread, valid=None):
    """NaN where the spread is below MIN_SPREAD_FRACTION of the median spread."""
    ok = np.isfinite(spread) if valid is None else valid & np.isfinite(spread)
    typical = np.median(spread[ok])
    return np.where(spread >= MIN_SPREAD_FRACTION * typical, curvature, np.nan), typical


def _voxel_ladder(points, spacing, levels):
    """The thinning of curvature_scales written out with np.unique: level j keeps, of the
    level j-1 representatives (in their order), the first of each voxel of edge spacing * 2**j
    (voxels from the representatives' own minimum); ``owner`` maps every point to its
    representative's position. Yields (representatives, owner) per level."""
    reps = np.arange(len(points))
    owner = np.arange(len(points))
    for j in range(1, levels + 1):
        p = points[reps]
        keys = np.floor((p - p.min(axis=0)) / (spacing * 2**j)).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        reps = reps[first]
        owner = inverse.reshape(-1)[owner]
        yield reps, owner


@pytest.fixture(scope="module")
def sheet():
    """A 30 x 30 cm sheet, 2.5 mm jittered grid (14 641 points), 0.2 mm noise, a 6 mm dent."""
    return dented_sheet(
        [Bump((0.02, -0.01), -0.006, (0.02, 0.02))],
        size=(0.3, 0.3),
        spacing=0.0025,
        noise=0.0002,
        rng=3,
    )


def test_unstructured_scales_equal_the_voxel_oracle(sheet):
    """Radii 24 and 48 mm (extent 0.3 / 6 = 50 mm stops the ladder there), voxels 5 and 10 mm:
    3 765 and 961 representatives. Every point's curvature is that of its voxel's
    representative, from the plain kd-tree + eigvalsh PCA of the representatives (to 1e-12;
    measured 3e-16), NaN exactly where the spread is cut by the border."""
    cloud = sheet.cloud
    pts = cloud.points
    spacing, radius = 0.0025, 0.012
    scales = curvature_scales(cloud, radius, spacing, extent=0.3, direction=(0.0, 0.0, 1.0))
    assert [s.radius for s in scales] == pytest.approx([0.024, 0.048], rel=1e-15)
    previous = np.arange(len(pts))
    ladder = _voxel_ladder(pts, spacing, len(scales))
    for j, ((reps, owner), level) in enumerate(zip(ladder, scales, strict=True), start=1):
        assert level.n_points == reps.size
        assert level.step == pytest.approx(spacing * 2**j, rel=1e-15)
        # hierarchical: chosen among the previous level's representatives. (A flat thinning of
        # the whole cloud at 10 mm picks another point in 6 of the 961 voxels: their balls, and
        # so the curvature of those voxels and of their neighbours, would differ.)
        assert np.isin(reps, previous).all()
        previous = reps
        curv, spread = _pca_curvature(pts[reps], pts[reps], level.radius)
        want_reps, _ = _cut_by_border(curv, spread)
        want = want_reps[owner]
        got = level.curvature
        assert got.shape == (len(pts),)
        # stored as the thinned values and the ladder's steps (int32, shared by the scales)
        assert level.values.shape == (reps.size,) and len(level.links) == j
        assert all(step.dtype == np.int32 for step in level.links)
        assert all(a is b for a, b in zip(level.links, scales[-1].links[:j], strict=True))
        np.testing.assert_allclose(level.values[level.owner], want_reps[owner], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_allclose(
            got[np.isfinite(got)], want[np.isfinite(want)], rtol=0, atol=1e-12
        )
        # the thresholds, median and sigma are those of the representatives' own curvature
        rule = hysteresis_thresholds(want_reps)
        assert level.seed_threshold == pytest.approx(rule.seed, rel=1e-9)
        assert level.boundary_threshold == pytest.approx(rule.boundary, rel=1e-9)
        assert level.median == pytest.approx(rule.median, rel=1e-9)
        assert level.sigma == pytest.approx(rule.sigma, rel=1e-9)
    assert [s.n_points for s in scales] == [3765, 961]  # measured


def test_unstructured_scale_border_band_is_nan_interior_finite(sheet):
    """A disc cut by a straight border at distance d (in radii) keeps a fraction of the full
    disc's in-plane variance: 0.640 at d = 0, 0.687 at 0.1, 0.755 at 0.25, 0.856 at 0.5, 1 at
    d >= 1 (numerical integration of a continuous disc). Against MIN_SPREAD_FRACTION = 0.75 x
    the median: representatives on the border (d <= 0.05 r) are NaN, up to the sampling spread
    of a ball of ~72 (36 on the border) representatives (measured: 4 of 238 and 1 of 120 border
    representatives kept, their spread up to 0.785 of the median); those farther than r from
    it are all finite (measured spreads >= 0.94 of the median), and so is every point farther
    than r + a voxel diagonal from the border (its representative then farther than r)."""
    cloud = sheet.cloud
    pts = cloud.points
    half = 0.15
    scales = curvature_scales(cloud, 0.012, 0.0025, extent=0.3, direction=(0.0, 0.0, 1.0))
    # distance to the nearest edge (the jitter puts a few points up to 0.6 mm outside: < 0)
    border = half - np.abs(pts[:, :2]).max(axis=1)
    for (reps, _), level in zip(_voxel_ladder(pts, 0.0025, len(scales)), scales, strict=True):
        r, c = level.radius, level.curvature
        near, far = reps[border[reps] <= 0.05 * r], reps[border[reps] >= r]
        assert near.size > 100 and far.size > 400
        assert np.isnan(c[near]).mean() >= 0.95  # measured 0.983, 0.992
        assert np.isfinite(c[far]).all()
        inside = border >= r + np.sqrt(2) * level.step
        assert np.isfinite(c[inside]).all()
        # what is NaN lies in the band of one radius along the border (measured: within 0.5 r)
        assert border[np.isnan(c)].max() < r
        assert 0.03 < np.isnan(c).mean() < 0.25  # measured 0.055 and 0.107


def test_unstructured_ladder_stops_below_min_scale_points(sheet):
    # with an extent of 1 m the radii 24, 48, 96 mm all fit (<= 167 mm), but the 20 mm voxels of
    # the third keep (0.3 / 0.02 + 1)^2 ~ 256 representatives < MIN_SCALE_POINTS = 400
    assert MIN_SCALE_POINTS == 400
    scales = curvature_scales(sheet.cloud, 0.012, 0.0025, extent=1.0, direction=(0.0, 0.0, 1.0))
    assert len(scale_radii(0.012, 1.0)) >= 3
    assert len(scales) == 2
    third = list(_voxel_ladder(sheet.cloud.points, 0.0025, 3))[2][0]
    assert third.size < MIN_SCALE_POINTS
    assert curvature_scales(sheet.cloud, 0.012, 0.0025, extent=0.3, octaves=0) == []
    assert curvature_scales(sheet.cloud, 0.012, 0.0025, extent=0.1) == []


# -------------------------------------------------------- curvature_scales: organized clouds


@pytest.fixture(scope="module")
def camera_frame():
    """The peak frame of a sphere (30 mm) pressing 8 mm into a 30 cm sheet, seen by a 160 x 120
    camera (fx 143 px, 0.5 m away; 7 396 valid pixels), as benchmarks/speed/bench_frames.py but small."""
    from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.008)
    seq = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=160, height=120, fx=143.0, depth_noise=1.5e-3),
        rng=0,
    )
    return seq.frames[traj.peak_frame]


def _nearest_kept(n, step):
    """For each of n pixel rows: the kept rows (0, step, ...) nearest to it; ties give two."""
    kept = np.arange(0, n, step)
    d = np.abs(np.arange(n)[:, None] - kept[None, :])
    best = d == d.min(axis=1, keepdims=True)
    return [np.flatnonzero(b) for b in best]


def _check_nearest_kept_pixel(got, sub_values, shape, sub_shape, step, valid):
    """``got`` (every pixel) takes the value of a nearest kept pixel of the decimated grid
    (either of two at a tie), NaN at invalid pixels."""
    h, w = shape
    g = got.reshape(h, w)
    sv = sub_values.reshape(sub_shape)
    rows, cols = _nearest_kept(h, step), _nearest_kept(w, step)
    vmask = valid.reshape(h, w)
    n_checked = 0
    for r in range(h):
        for c in range(w):
            if not vmask[r, c]:
                assert np.isnan(g[r, c])
                continue
            options = sv[np.ix_(rows[r], cols[c])].ravel()
            ok = (np.isnan(options) & np.isnan(g[r, c])) | (np.abs(options - g[r, c]) <= 1e-12)
            assert ok.any(), (r, c, g[r, c], options)
            n_checked += 1
    return n_checked


def test_organized_scales_take_the_nearest_kept_pixel(camera_frame):
    """Radius path: scale j is the decimate(2**j) grid's PCA at radius r 2**j (kd-tree +
    eigvalsh of its valid pixels, border-cut spread NaN); each pixel of the full grid takes the
    value of its nearest kept pixel."""
    from curvskel.core.scale import choose_radius

    cloud = camera_frame.cloud
    choice = choose_radius(cloud)
    scales = curvature_scales(cloud, choice.radius, choice.spacing, extent=0.3)
    assert len(scales) >= 1
    for j, level in enumerate(scales, start=1):
        step = 2**j
        sub = cloud.decimate(step)
        assert level.step == step and level.n_points == sub.n_valid
        assert level.radius == pytest.approx(choice.radius * step, rel=1e-15)
        vi = np.flatnonzero(sub.valid)
        curv, spread = np.full(sub.n_points, np.nan), np.full(sub.n_points, np.nan)
        curv[vi], spread[vi] = _pca_curvature(sub.points[vi], sub.points[vi], level.radius)
        want, _ = _cut_by_border(curv, spread, sub.valid)
        n = _check_nearest_kept_pixel(
            level.curvature, want, cloud.shape, sub.shape, step, cloud.valid
        )
        assert n == cloud.n_valid
        assert np.isnan(want[vi]).any() and np.isfinite(want[vi]).mean() > 0.5


def _window_pca(points, valid, shape, window):
    """Plain numpy: each valid pixel's window x window block (clipped at the image edge), its
    valid pixels' covariance about their centroid, eigvalsh: curvature and in-plane spread."""
    h, w = shape
    half = window // 2
    grid, ok = points.reshape(h, w, 3), valid.reshape(h, w)
    curv, spread = np.full(h * w, np.nan), np.full(h * w, np.nan)
    for r, c in zip(*np.nonzero(ok), strict=True):
        r0, r1, c0, c1 = (
            max(r - half, 0),
            min(r + half + 1, h),
            max(c - half, 0),
            min(c + half + 1, w),
        )
        block = grid[r0:r1, c0:c1][ok[r0:r1, c0:c1]]
        d = block - block.mean(axis=0)
        ev = np.linalg.eigvalsh(d.T @ d / len(block))
        curv[r * w + c] = ev[0] / ev.sum() if ev.sum() > 0 else np.nan
        spread[r * w + c] = ev[1] + ev[2]
    return curv, spread


def test_organized_window_scales_use_the_same_window_on_the_decimated_grid(camera_frame):
    """Window path: the same 7 x 7 pixel window on each decimated grid (every valid pixel of
    the window, gathered in numpy), mapped back to every pixel the same way. Radii 40 and 80
    mm (extent 1 m), steps 2 and 4; step 8 would keep 15 x 20 pixels, fewer than 400."""
    cloud = camera_frame.cloud
    scales = curvature_scales(cloud, 0.02, 0.003, extent=1.0, window=7)
    assert [s.step for s in scales] == [2.0, 4.0]
    for j, level in enumerate(scales, start=1):
        step = 2**j
        sub = cloud.decimate(step)
        curv, spread = _window_pca(sub.points, sub.valid, sub.shape, 7)
        want, _ = _cut_by_border(curv, spread, sub.valid)
        assert (
            _check_nearest_kept_pixel(
                level.curvature, want, cloud.shape, sub.shape, step, cloud.valid
            )
            == cloud.n_valid
        )


# ------------------------------------------------ analyze: a broad shallow dent, parameters


def _broad_dent(seed):
    """A broad shallow dent: Gaussian sigma 60 mm, 4 mm deep, on a 0.5 x 0.5 m sheet sampled
    every 3 mm (28 224 points), 0.25 mm noise. Its truth footprint, by the rule curvskel
    documents (own displacement >= max(10 % of the depth, 2 noise sigma) = 0.5 mm), has the
    radius 60 sqrt(2 ln 8) = 122 mm. The automatic radius is 20 mm: there the dent's
    curvature (depth / sigma^2 ~ 1.1 /m at the bottom, ~ kappa^2 r^2 / 24 = 2e-5 in PCA
    curvature) is far below the noise's (2 sigma^2 / r^2 ~ 3e-4); at the coarser 81 mm (two
    octaves up, on 12.5 mm voxels) it stands out."""
    scene = dented_sheet(
        [Bump((0.0, 0.0), -0.004, (0.06, 0.06))],
        size=(0.5, 0.5),
        spacing=0.003,
        noise=0.00025,
        rng=seed,
    )
    truth = footprint_labels(scene.displacement[None, :], [-0.004], 0.00025) >= 0
    return scene, truth


@pytest.mark.parametrize("seed", [0, 2])
def test_broad_shallow_dent_needs_the_coarser_scales(seed):
    """Measured on seeds 0-7: with octaves=0 (the paper's single scale) the first scale's
    curvature has no candidate on it (its 4 are small noise blobs, rejected: seed 0 4
    'too_shallow', seed 2 2 'too_shallow' and 2 'too_small'), and only the pooled height
    evidence finds it (a patch of smoothed height off the base, significance NaN), measured
    at the first radius: IoU 0.871-0.896, depth -3.84 to -3.88 mm. With the default ladder
    (radii 20, 40, 81 mm) the 81 mm scale measures it: IoU 0.943-0.958 against the truth
    footprint, depth within 1.0 % (seed 0: IoU 0.943, depth -4.01 mm, significance 15.6;
    seed 2: 0.957, -3.96 mm, 13.5); the height patch confirms it and does not replace it.
    At 3 mm deep instead of 4 the ladder alone found it in only 6 of the 8 seeds, which is
    why this test uses 4 mm."""
    scene, truth = _broad_dent(seed)
    single = analyze(scene.cloud, octaves=0)
    assert single.parameters["octaves"] == 0 and len(single.parameters["scales"]) == 1
    assert single.n_deformations == 1 and np.isnan(single.deformations[0].region.significance)
    only = np.zeros(scene.cloud.n_points, dtype=bool)
    only[single.deformations[0].region.indices] = True
    single_iou = (only & truth).sum() / (only | truth).sum()
    assert single_iou >= 0.85
    assert single.deformations[0].description.depth == pytest.approx(-0.004, rel=0.05)

    result = analyze(scene.cloud)
    assert result.parameters["octaves"] == MAX_OCTAVES  # 4, with the automatic scale
    radii = [s["radius"] for s in result.parameters["scales"]]
    assert len(radii) == 3  # 20, 40, 81 mm; 162 mm > 0.5 / 6 = 83 mm
    np.testing.assert_allclose(radii[1:], [2 * radii[0], 4 * radii[0]], rtol=1e-12)
    assert result.n_deformations == 1
    d = result.deformations[0]
    assert d.description.kind == "dent"
    found = np.zeros(scene.cloud.n_points, dtype=bool)
    found[d.region.indices] = True
    iou = (found & truth).sum() / (found | truth).sum()
    assert iou >= 0.85 and iou > single_iou + 0.03
    assert np.isfinite(d.region.significance) and d.region.radius == pytest.approx(radii[2])
    assert d.description.depth == pytest.approx(-0.004, rel=0.05)
    assert d.region.radius in radii and d.region.radius > radii[0]
    # a curvature candidate's significance: its peak is above the scale's seed threshold,
    # itself at least SEED_MADS = 10 robust deviations above the scale's median
    level = result.parameters["scales"][radii.index(d.region.radius)]
    assert level["seed"] >= level["median"] + 10 * level["sigma"] * (1 - 1e-12)
    assert d.region.significance >= 10.0


def test_analysis_json_records_scale_significance_and_adjacency():
    scene, _ = _broad_dent(0)
    result = analyze(scene.cloud)
    doc = json.loads(json.dumps(result.to_dict()))  # JSON-ready, NaN-free
    (dfm,) = doc["deformations"]
    d = result.deformations[0]
    assert dfm["scale"] == {"value": d.region.radius, "unit": "m"}
    assert dfm["significance"] == pytest.approx(d.region.significance, rel=1e-15)
    assert doc["parameters"]["octaves"] == MAX_OCTAVES
    assert [s["radius"] for s in doc["parameters"]["scales"]] == [
        s["radius"] for s in result.parameters["scales"]
    ]
    # unstructured: the octree leaf that keeps the sheet in one piece, with every leaf tried
    adj = doc["parameters"]["adjacency"]
    assert adj["method"] == "octree-26"
    assert set(adj) >= {"leaf", "largest_fraction", "leaves_tried"}
    # a jittered grid is one piece at the first leaf, 1.25 mean spacings: nothing more tried
    assert adj["leaves_tried"] == [[adj["leaf"], adj["largest_fraction"]]]
    assert adj["largest_fraction"] == 1.0
    # the spacing is the grid step 0.5 / 167 = 2.994 mm within a few per cent (measured: the
    # density estimate 3.117 mm, +4.1 %, with the 0.25 mm noise; +4.0 % noise-free)
    assert adj["leaf"] == pytest.approx(1.25 * 0.5 / 167, rel=0.05)
    assert adj["leaf"] == pytest.approx(1.25 * result.parameters["spacing"], rel=1e-12)


def test_a_given_scale_searches_one_scale_and_octaves_are_validated():
    # the default 10 mm deep dent (sigma 15 mm) on a 30 x 30 cm sheet, 3 mm grid: 10 201 points
    scene = dented_sheet(size=(0.3, 0.3), spacing=0.003, rng=1)
    given = analyze(scene.cloud, radius=0.015)
    assert given.parameters["octaves"] == 0  # the paper's single scale
    assert given.parameters["scales"] == [{"radius": 0.015, "step": 1}]
    assert given.n_deformations == 1 and given.deformations[0].region.radius == 0.015
    # octaves given with the radius: the ladder is searched, 30 mm (60 mm > 0.3 / 6 = 50 mm)
    laddered = analyze(scene.cloud, radius=0.015, octaves=2)
    assert laddered.parameters["octaves"] == 2
    assert [s["radius"] for s in laddered.parameters["scales"]] == pytest.approx([0.015, 0.03])
    assert laddered.parameters["scales"][1]["step"] == pytest.approx(
        2 * laddered.parameters["spacing"], rel=1e-12
    )
    with pytest.raises(ValueError, match=r"`octaves` must be an integer >= 0; got -1"):
        analyze(scene.cloud, octaves=-1)
    with pytest.raises(TypeError, match=r"`octaves`"):
        analyze(scene.cloud, octaves=1.5)


def test_a_reference_scan_turns_the_ladder_off():
    # against a reference the displacement's own candidates replace the coarser scales
    scene = dented_sheet(size=(0.12, 0.12), rng=1)
    flat = dented_sheet([], size=(0.12, 0.12), rng=2)
    result = analyze(scene.cloud, reference=flat.cloud)
    assert result.parameters["octaves"] == 0 and len(result.parameters["scales"]) == 1
    assert result.n_deformations == 1


# ------------------------------------------------- both engines of an organized camera frame


def _press_frame(width, height, fx):
    from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.008)
    seq = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=width, height=height, fx=fx, depth_noise=1.5e-3),
        rng=0,
    )
    return seq.frames[traj.peak_frame]


def _footprint(result, i, n):
    mask = np.zeros(n, dtype=bool)
    mask[result.deformations[i].region.indices] = True
    return mask


@pytest.mark.parametrize(
    "camera",
    [
        (160, 120, 143.0),
        (320, 240, 285.0),
    ],
    ids=["160x120", "320x240"],
)
def test_radius_and_window_engines_agree_without_a_reference(camera):
    """The sphere's press at its peak (8 mm) with no reference scan: analyze() (radius balls,
    the default) and analyze(window="auto") (pixel windows spanning the same radius) each find
    one dent, their footprints overlap with IoU >= 0.8 and their depths agree within 10 %.
    Measured (seed 0): 160 x 120 IoU 0.997 (344 / 345 pixels), depths -7.13 / -7.15 mm;
    320 x 240 IoU 0.871 (886 / 1017), -6.90 / -6.99 mm. Before the auto window stood for its
    radius (its reach, the half-diagonal, is sqrt(2) times it) the IoU was 0.90 and 0.72. Without a reference both miss the sheet's slow 1/r tail
    (IoU ~0.2-0.35 against the truth labels), the same way."""
    frame = _press_frame(*camera)
    n = frame.cloud.n_points
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither engine warns on this frame
        by_radius = analyze(frame.cloud)
        by_window = analyze(frame.cloud, window="auto")
    assert by_radius.parameters["neighborhood"]["method"] == "radius"
    assert by_window.parameters["neighborhood"]["method"] == "window"
    assert by_radius.n_deformations == by_window.n_deformations == 1
    assert (
        [d.description.kind for d in by_radius.deformations]
        == [d.description.kind for d in by_window.deformations]
        == ["dent"]
    )
    a, b = _footprint(by_radius, 0, n), _footprint(by_window, 0, n)
    assert (a & b).sum() / (a | b).sum() >= 0.8
    da, db = (
        by_radius.deformations[0].description.depth,
        by_window.deformations[0].description.depth,
    )
    assert abs(da - db) <= 0.1 * max(abs(da), abs(db))
    # both are the press: depth within 15 % of the truth's 8 mm (no reference: measured -7.1)
    assert da == pytest.approx(frame.truth["deformations"][0]["depth"], rel=0.15)
