"""The robustness zoo's generator and scorer.

Not curvskel's detection: ``benchmarks/accuracy/robustness.py`` measures that.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

import curvskel
from curvskel.simulate import _zoo
from curvskel.simulate._zoo import Cap, Compact, Gaussian, Punch, ZooSpec, build, score, zoo_specs

MM = 1e-3
FULL = zoo_specs("full")
FAST = zoo_specs("fast")
BY_NAME = {s.name: s for s in FULL}


def _gauss(x, y, depth, sigma, sigma_minor, angle, center):
    """The anisotropic Gaussian written out again, independently of ``_zoo.Gaussian``."""
    a = math.radians(angle)
    dx, dy = x - center[0], y - center[1]
    p = dx * math.cos(a) + dy * math.sin(a)
    q = -dx * math.sin(a) + dy * math.cos(a)
    return depth * np.exp(-(p**2) / (2 * sigma**2) - q**2 / (2 * sigma_minor**2))


# -- the spec list -----------------------------------------------------------------------------


def test_names_unique_and_every_axis_has_scenes():
    names = [s.name for s in FULL]
    assert len(names) == len(set(names))
    assert 60 <= len(FULL) <= 70
    assert {s.axis for s in FULL} == set(_zoo.AXES)
    # one scene of a million points, not in the fast subset; every other scene at most 300k
    big = [s for s in FULL if s.n_expected > 300_000]
    assert [s.name for s in big] == ["points-1M"] and not big[0].fast


def test_fast_subset_spans_every_axis_with_small_scenes():
    assert 10 <= len(FAST) <= 12
    assert {s.axis for s in FAST} == set(_zoo.AXES)
    assert all(s.n_expected <= 25_000 for s in FAST)
    assert [s.name for s in FAST] == [s.name for s in FULL if s.fast]


def test_point_count_scenes_ask_for_their_count():
    # spacing = sqrt(0.09 m^2 / N) on the 0.3 x 0.3 m sheet, so area / spacing^2 = N
    for label, n in (("20k", 20_000), ("100k", 100_000), ("300k", 300_000), ("1M", 1_000_000)):
        assert BY_NAME[f"points-{label}"].n_expected == n


def test_bad_spec_is_refused():
    with pytest.raises(ValueError, match="`axis` must be one of"):
        ZooSpec("x", "colour")
    with pytest.raises(ValueError, match="needs `radius`"):
        ZooSpec("x", "base", base="cylinder")
    with pytest.raises(ValueError, match="`subset` must be"):
        zoo_specs("all")


# -- generator ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name", ["two-dents-3sigma", "scan-lines-small", "holes-4", "gradient-8x-dent-sparse"]
)
def test_build_is_deterministic(name):
    a, b = build(BY_NAME[name]), build(BY_NAME[name])
    assert np.array_equal(a.cloud.points, b.cloud.points)
    assert np.array_equal(a.displacement, b.displacement) and np.array_equal(a.labels, b.labels)
    other = build(dataclasses.replace(BY_NAME[name], seed=BY_NAME[name].seed + 1000))
    assert not np.array_equal(other.cloud.points[:100], a.cloud.points[:100])


@pytest.mark.parametrize("spec", [s for s in FULL if s.n_expected <= 60_000], ids=lambda s: s.name)
def test_point_count_and_mean_spacing_as_specified(spec):
    scene = build(spec)
    n = scene.cloud.n_points
    assert n == pytest.approx(spec.n_expected, rel=0.10)
    assert math.sqrt(spec.area / n) == pytest.approx(spec.spacing, rel=0.10)
    assert scene.cloud.units == spec.units and not scene.cloud.organized
    assert scene.displacement.shape == scene.labels.shape == (n,)
    assert scene.labels.dtype == np.int32 and len(scene.depths) == len(spec.deformations)
    # every true deformation holds points, and a noise-only scene none
    assert sorted(set(scene.labels.tolist()) - {-1}) == list(range(len(spec.deformations)))


def test_flat_noise_free_height_is_the_analytic_displacement():
    spec = ZooSpec(
        "t",
        "shape",
        (Gaussian(-6 * MM, 11 * MM, 5 * MM, angle=25.0),),
        size=(0.1, 0.1),
        sampling="uniform",
        noise=0.0,
        seed=7,
    )
    scene = build(spec)
    (c,) = scene.parameters["centers"]
    x, y, z = scene.cloud.points.T
    expected = _gauss(x, y, -6 * MM, 11 * MM, 5 * MM, 25.0, c)
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(scene.displacement, expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("base, radius", [("cylinder", 0.5), ("cylinder", 0.3), ("sphere", 1.0)])
def test_curved_base_lies_at_radius_plus_displacement(base, radius):
    def distance(p):  # cylinder axis: the line x = 0, z = -R along y; sphere centre (0, 0, -R)
        if base == "cylinder":
            return np.hypot(p[:, 0], p[:, 2] + radius)
        return np.linalg.norm(p - np.array([0.0, 0.0, -radius]), axis=1)

    flat = build(
        ZooSpec("t", "noise-only", (), base=base, radius=radius, size=(0.2, 0.2), noise=0.0, seed=3)
    )
    np.testing.assert_allclose(distance(flat.cloud.points), radius, rtol=0, atol=1e-12)
    assert np.all(flat.displacement == 0.0) and np.all(flat.labels == -1)
    # convex side up: the panel's top is at z = 0, everything else below
    assert flat.cloud.points[:, 2].max() <= 1e-15
    dented = build(
        ZooSpec(
            "t",
            "base",
            (Gaussian(-7 * MM, 14 * MM),),
            base=base,
            radius=radius,
            size=(0.2, 0.2),
            noise=0.0,
            seed=3,
        )
    )
    np.testing.assert_allclose(
        distance(dented.cloud.points), radius + dented.displacement, rtol=0, atol=1e-12
    )
    assert dented.displacement.min() == pytest.approx(-7 * MM, abs=0.2 * MM)


def test_cylinder_is_parametrised_by_arc_length():
    # u is the arc length: the panel spans an angle size / R around the axis (0.3 / 0.3 = 1 rad)
    scene = build(ZooSpec("t", "noise-only", (), base="cylinder", radius=0.3, noise=0.0, seed=4))
    p = scene.cloud.points
    theta = np.arctan2(p[:, 0], p[:, 2] + 0.3)
    assert theta.min() == pytest.approx(-0.5, abs=0.01)
    assert theta.max() == pytest.approx(0.5, abs=0.01)


def test_tilted_survey_scene_is_displaced_along_its_normal():
    spec = dataclasses.replace(BY_NAME["tilted-22deg-survey"], noise=0.0)
    scene = build(spec)
    normal = _zoo._rotation(spec.tilt, spec.azimuth) @ np.array([0.0, 0.0, 1.0])
    assert math.degrees(math.acos(normal[2])) == pytest.approx(22.0)
    height = (scene.cloud.points - np.asarray(spec.offset)) @ normal
    np.testing.assert_allclose(height, scene.displacement, rtol=0, atol=1e-9)


def test_labels_follow_the_footprint_rule():
    # 2 noise = 0.6 mm decides for the 4 mm dent (10 % = 0.4 mm), 10 % = 1.2 mm for the 12 mm one
    noise = 0.3 * MM
    shapes = (Gaussian(-12 * MM, 14 * MM), Gaussian(-4 * MM, 14 * MM))
    scene = build(
        ZooSpec(
            "t",
            "shape",
            shapes,
            size=(0.2, 0.2),
            layout="pair",
            separation=40 * MM,
            noise=noise,
            seed=11,
        )
    )
    x, y = scene.cloud.points[:, 0], scene.cloud.points[:, 1]  # flat base: (x, y) = (u, v)
    centers = scene.parameters["centers"]
    own = [
        _gauss(x, y, s.depth, s.sigma, s.sigma, 0.0, c)
        for s, c in zip(shapes, centers, strict=True)
    ]
    expected = np.full(len(x), -1)
    best = np.zeros(len(x))
    for i, (s, d) in enumerate(zip(shapes, own, strict=True)):
        take = (np.abs(d) >= max(0.1 * abs(s.depth), 2 * noise)) & (np.abs(d) > best)
        expected[take] = i
        best[take] = np.abs(d[take])
    assert np.array_equal(scene.labels, expected)
    assert (scene.labels == 1).sum() > 0 and (scene.labels == 0).sum() > (scene.labels == 1).sum()
    np.testing.assert_allclose(scene.displacement, own[0] + own[1], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "shape",
    [
        Gaussian(-7.3 * MM, 12 * MM),
        Compact(-5 * MM, 30 * MM),
        Cap(-4 * MM, 25 * MM),
        Punch(-3 * MM, 15 * MM),
        Gaussian(6 * MM, 9 * MM, 4 * MM, angle=70.0),
    ],
    ids=["gaussian", "compact", "cap", "punch", "bulge"],
)
def test_depth_is_the_extreme_of_the_displacement(shape):
    # grid nodes are at (i + 0.5) * 2 mm - 50 mm: (1 mm, -3 mm) is one, so the centre is sampled
    shape = dataclasses.replace(shape, center=(1 * MM, -3 * MM))
    scene = build(
        ZooSpec("t", "shape", (shape,), sampling="grid", size=(0.1, 0.1), noise=0.0, seed=5)
    )
    extreme = scene.displacement.min() if shape.depth < 0 else scene.displacement.max()
    assert scene.depths == (shape.depth,)
    assert abs(extreme - shape.depth) <= 1e-9
    assert np.all(np.abs(scene.displacement) <= abs(shape.depth) + 1e-15)


def test_mm_scene_is_the_m_scene_times_1000():
    m, mm = build(BY_NAME["units-m"]), build(BY_NAME["units-mm"])
    assert m.cloud.units == "m" and mm.cloud.units == "mm"
    assert np.array_equal(mm.cloud.points, m.cloud.points * 1000.0)
    np.testing.assert_allclose(mm.displacement, m.displacement * 1000.0, rtol=1e-15)
    assert mm.noise == pytest.approx(1000.0 * m.noise) and mm.noise == pytest.approx(0.2)
    assert mm.depths == pytest.approx(tuple(1000.0 * d for d in m.depths))
    assert mm.depths == pytest.approx((-7.0,))
    assert np.array_equal(mm.labels, m.labels)


def test_scan_lines_are_0_3_mm_along_and_3_mm_apart():
    scene = build(BY_NAME["scan-lines-small"])
    xy = scene.cloud.points[:, :2]
    nn, _ = cKDTree(xy).query(xy, k=2)
    # the nearer of two neighbours 0.3 mm +- 0.06 mm away along the line: a little under 0.3 mm
    assert np.median(nn[:, 1]) == pytest.approx(0.3 * MM, rel=0.1)
    y = np.sort(xy[:, 1])
    starts = np.flatnonzero(np.diff(y) > 1 * MM) + 1  # the lines are 3 mm apart, +- 0.15 mm
    lines = [part.mean() for part in np.split(y, starts)]
    assert len(lines) == 50  # 150 mm / 3 mm
    assert np.median(np.diff(lines)) == pytest.approx(3 * MM, rel=0.05)


def test_density_gradient_falls_eightfold():
    scene = build(BY_NAME["gradient-8x-dent-dense"])
    t = (scene.cloud.points[:, 0] + 0.15) / 0.3
    # density 8^-t: the first tenth holds 8^0.9 = 6.5 times the points of the last
    ratio = np.count_nonzero(t < 0.1) / np.count_nonzero(t > 0.9)
    assert ratio == pytest.approx(8**0.9, rel=0.15)


def test_holes_are_empty_and_away_from_the_dent():
    spec = BY_NAME["holes-4"]
    scene = build(spec)
    xy = scene.cloud.points[:, :2]
    (c,) = scene.parameters["centers"]
    for h, r in zip(scene.parameters["hole_centers"], spec.holes, strict=True):
        assert np.hypot(*(xy - h).T).min() >= r
        assert math.hypot(h[0] - c[0], h[1] - c[1]) >= spec.deformations[0].reach + r


def test_border_cut_dent_is_cut_by_the_border():
    spec = BY_NAME["border-cut"]
    scene = build(spec)
    (c,) = scene.parameters["centers"]
    assert 0.15 - max(abs(c[0]), abs(c[1])) == pytest.approx(10 * MM)  # 0.5 sigma inside
    pts = scene.cloud.points[scene.labels == 0]
    # the footprint (radius 2.146 sigma = 43 mm) reaches the border on that side
    assert np.abs(pts[:, :2]).max() > 0.15 - 2 * spec.spacing


# -- scorer ------------------------------------------------------------------------------------


def _fake(region, depths, kinds=None, ids=None, cloud=None):
    """A stand-in for :class:`curvskel.Analysis` with only what ``score`` reads."""
    kinds = kinds or ["dent" if d < 0 else "bulge" for d in depths]
    ids = ids if ids is not None else list(range(len(depths)))
    defs = [
        SimpleNamespace(id=i, description=SimpleNamespace(depth=d, kind=k))
        for i, d, k in zip(ids, depths, kinds, strict=True)
    ]
    return SimpleNamespace(
        region=np.asarray(region, dtype=np.int32), deformations=defs, cloud=cloud
    )


def test_the_fake_has_the_real_attribute_names():
    names = {f.name for f in dataclasses.fields(curvskel.Analysis)}
    assert {"region", "deformations", "cloud"} <= names
    fields = {f.name for f in dataclasses.fields(curvskel.Deformation)}
    assert {"id", "description"} <= fields
    fields = {f.name for f in dataclasses.fields(curvskel.DeformationDescription)}
    assert {"depth", "kind"} <= fields


@pytest.fixture(scope="module")
def pair():
    return build(BY_NAME["two-dents-unequal"])


def test_score_of_the_truth_passes(pair):
    s = score(_fake(pair.labels, pair.depths, cloud=pair.cloud), pair)
    assert s["passed"] and s["why"] == ""
    assert s["n_true"] == s["n_found"] == 2
    assert s["iou"] == [1.0, 1.0] and s["depth_error"] == [0.0, 0.0] and s["false_positives"] == []
    assert sorted(m[:2] for m in s["matches"]) == [[0, 0], [1, 1]]


def test_score_follows_ids_not_positions(pair):
    # found deformation ids 7 and 3: truth 0 is region 7, truth 1 region 3
    region = np.select([pair.labels == 0, pair.labels == 1], [7, 3], -1)
    s = score(_fake(region, pair.depths, ids=[7, 3]), pair)
    assert s["passed"] and sorted(m[:2] for m in s["matches"]) == [[0, 7], [1, 3]]


def test_score_spurious_region_is_a_false_positive(pair):
    region = pair.labels.copy()
    free = np.flatnonzero(pair.labels == -1)
    far = free[np.argsort(np.abs(pair.displacement[free]))[:150]]  # 150 undisplaced points
    region[far] = 2
    s = score(_fake(region, pair.depths + (-3e-3,)), pair)
    assert not s["passed"]
    assert s["n_found"] == 3 and s["false_positives"] == [2]
    assert s["iou"] == [1.0, 1.0]
    assert "found 3, expected 2" in s["why"] and "false positive" in s["why"]


def test_score_half_region_fails_on_iou(pair):
    inside = np.flatnonzero(pair.labels == 0)
    n = inside.size
    region = pair.labels.copy()
    region[inside[n // 2 :]] = -1  # keep n // 2 of the n points: IoU = (n // 2) / n
    s = score(_fake(region, pair.depths), pair)
    assert s["iou"][0] == pytest.approx((n // 2) / n) and s["iou"][1] == 1.0
    assert not s["passed"] and "true #0 IoU 0.50 < 0.85" in s["why"]
    assert s["false_positives"] == []


def test_score_depth_and_kind(pair):
    # 6 % too deep fails (limit 5 %); 4 % passes; the sign of the description's depth is not
    # compared (magnitudes are), its kind is
    d0, d1 = pair.depths
    s = score(_fake(pair.labels, (1.06 * d0, 0.96 * d1)), pair)
    assert s["depth_error"] == pytest.approx([0.06, 0.04])
    assert not s["passed"] and s["why"] == "true #0 depth error 6.0% > 5%"
    s = score(_fake(pair.labels, (-d0, d1), kinds=["bulge", "dent"]), pair)
    assert s["depth_error"] == [0.0, 0.0] and s["kind_ok"] == [False, True]
    assert not s["passed"] and s["why"] == "true #0 found as a bulge"


def test_score_missing_deformation(pair):
    region = np.where(pair.labels == 0, 0, -1)
    s = score(_fake(region, pair.depths[:1]), pair)
    assert not s["passed"] and s["iou"] == [1.0, 0.0] and s["depth_error"] == [0.0, None]
    assert s["why"] == "found 1, expected 2; true #1 not found (best IoU 0.00)"


def test_score_noise_only():
    scene = build(BY_NAME["noise-only-flat"])
    nothing = np.full(scene.cloud.n_points, -1)
    s = score(_fake(nothing, ()), scene)
    assert s["passed"] and s["n_true"] == s["n_found"] == 0 and s["why"] == ""
    one = nothing.copy()
    one[:100] = 0
    s = score(_fake(one, (-1e-3,)), scene)
    assert not s["passed"] and s["false_positives"] == [0]


def test_score_counts_only_valid_points(pair):
    # the truth's points made invalid do not count against the found region that misses them
    inside = np.flatnonzero(pair.labels == 0)
    region = pair.labels.copy()
    region[inside[::2]] = -1
    valid = np.ones(len(region), dtype=bool)
    valid[inside[::2]] = False
    s = score(_fake(region, pair.depths, cloud=SimpleNamespace(valid=valid)), pair)
    assert s["iou"] == [1.0, 1.0] and s["passed"]
