"""Descriptors: slope classes, path groups, dominant paths, areas, ellipse axes, volume."""

from __future__ import annotations

import numpy as np
import pytest

from curvskel import adjacency_grid, curvature_skeleton, fit_plane, neighbors_radius, point_areas
from curvskel.core.describe import DOMINANT_RATIO, describe_paths, describe_region
from curvskel.core.regions import Region

H = 0.001  # grid spacing


def _grid(n, height_fn):
    ax = (np.arange(n) - (n - 1) / 2) * H
    x, y = np.meshgrid(ax, ax)
    z = height_fn(x, y)
    return np.column_stack([x.ravel(), y.ravel(), z.ravel()]), (n, n)


def _disc_skeleton(points, shape, radius, extra=None):
    graph = adjacency_grid(points, shape)
    rho = np.hypot(points[:, 0], points[:, 1])
    mask = rho <= radius
    if extra is not None:
        mask |= extra
    region = np.flatnonzero(mask)
    from curvskel import boundary_points

    boundary = np.flatnonzero(boundary_points(mask, graph))
    critical = int(np.argmin(rho))
    plane = fit_plane(np.column_stack([points[:, :2], np.zeros(len(points))]))
    return graph, region, boundary, critical, plane


@pytest.mark.parametrize("slope, expected", [(0.02, "flat"), (0.2, "smooth"), (0.6, "steep")])
def test_slope_class_of_a_cone(slope, expected):
    # a cone h = -slope * (R - rho): the height grows by `slope` per unit of path length
    # (radial paths; octile zig-zags on the grid only lower the measured gradient slightly)
    R = 0.03
    pts, shape = _grid(81, lambda x, y: -slope * np.maximum(R - np.hypot(x, y), 0.0))
    graph, region, boundary, critical, plane = _disc_skeleton(pts, shape, R)
    skel = curvature_skeleton(pts, graph, region, critical, boundary, plane=plane)
    profiles = describe_paths(pts, np.full(len(pts), 0.01), skel, plane, radius=0.006)
    assert len(profiles) == 12
    for p in profiles:
        assert p.slope_class == expected
        assert p.slope == pytest.approx(slope, rel=0.12)
        # the height profile starts at the bottom and ends near the rim
        assert p.height[0] == pytest.approx(-slope * R, rel=0.05)
        np.testing.assert_allclose(p.distance[-1], p.length)


def test_two_groups_of_paths_by_tail_curvature():
    # paths to the right tend to curvature 0.03, to the left to 0.005 (the paper's Fig. 3 groups)
    R = 0.03
    pts, shape = _grid(81, lambda x, y: np.zeros_like(x))
    graph, region, boundary, critical, plane = _disc_skeleton(pts, shape, R)
    curv = np.where(pts[:, 0] > 0, 0.03, 0.005)
    skel = curvature_skeleton(pts, graph, region, critical, boundary, plane=plane)
    profiles = describe_paths(pts, curv, skel, plane, radius=0.006)
    for p in profiles:
        end = pts[p.indices[-1]]
        assert p.group == (0 if end[0] > 0 else 1)
        assert p.tail_curvature == (0.03 if end[0] > 0 else 0.005)


def test_one_group_when_tails_are_similar():
    R = 0.02
    pts, shape = _grid(61, lambda x, y: np.zeros_like(x))
    graph, region, boundary, critical, plane = _disc_skeleton(pts, shape, R)
    curv = np.where(pts[:, 0] > 0, 0.012, 0.010)  # ratio 1.2 < GROUP_RATIO
    skel = curvature_skeleton(pts, graph, region, critical, boundary, plane=plane)
    assert {p.group for p in describe_paths(pts, curv, skel, plane, radius=0.006)} == {0}


def test_dominant_path_towards_a_long_arm():
    R = 0.015
    pts, shape = _grid(101, lambda x, y: np.zeros_like(x))
    arm = (pts[:, 0] > 0) & (pts[:, 0] < 0.045) & (np.abs(pts[:, 1]) <= 0.003)
    graph, region, boundary, critical, plane = _disc_skeleton(pts, shape, R, extra=arm)
    skel = curvature_skeleton(pts, graph, region, critical, boundary, plane=plane)
    profiles = describe_paths(pts, np.full(len(pts), 0.01), skel, plane, radius=0.006)
    lengths = np.array([p.length for p in profiles])
    dominant = [p.dominant for p in profiles]
    assert sum(dominant) >= 1
    for p in profiles:
        assert p.dominant == (p.length >= DOMINANT_RATIO * np.median(lengths))
    longest = profiles[int(np.argmax(lengths))]
    assert longest.dominant and pts[longest.indices[-1], 0] > 0.03


def test_point_areas_on_a_regular_grid():
    pts, _ = _grid(101, lambda x, y: np.zeros_like(x))
    inner = np.hypot(pts[:, 0], pts[:, 1]) < 0.03  # away from the grid's border
    for r in (0.003, 0.005):
        areas = point_areas(pts, neighbors_radius(pts, r))
        # each grid point stands for H^2 of surface; a disc of radius r holds ~ pi r^2 / H^2 points
        assert np.median(areas[inner]) == pytest.approx(H * H, rel=0.05)


def test_point_areas_of_image_windows_are_pixel_cells():
    from curvskel import neighbors_window

    # a plane z = 0.5 x sampled on a grid of step H: every pixel stands for H * H * sqrt(1 + 0.5^2)
    pts, shape = _grid(41, lambda x, y: 0.5 * x)
    valid = np.ones(len(pts), dtype=bool)
    valid[5] = False
    for window in (5, 25):
        areas = point_areas(pts, neighbors_window(valid, shape, window))
        ok = np.flatnonzero(valid)
        np.testing.assert_allclose(areas[ok], H * H * np.sqrt(1.25), rtol=1e-9)
        assert np.isnan(areas[5])
    # a depth jump on one side of a pixel is not counted: the shorter step is taken
    jumped = pts.copy()
    jumped[:, 2] += np.where(np.arange(len(pts)) % shape[1] >= shape[1] // 2, 0.2, 0.0)
    areas = point_areas(jumped, neighbors_window(valid, shape, 5))
    np.testing.assert_allclose(areas[ok], H * H * np.sqrt(1.25), rtol=1e-9)
    # noise along z tilts single cells; on the fitted tangent plane (the window normals) the
    # cells of a noisy level grid add up to the flat area again
    level, _ = _grid(41, lambda x, y: np.zeros_like(x))
    noisy = level + np.column_stack(
        [np.zeros((len(level), 2)), 0.5 * H * np.random.default_rng(3).standard_normal(len(level))]
    )
    nb = neighbors_window(np.ones(len(level), bool), shape, 9)
    raw = point_areas(noisy, nb)
    flat = point_areas(noisy, nb, normals=np.tile([0.0, 0.0, 1.0], (len(level), 1)))
    assert np.mean(raw) > 1.1 * H * H  # |du x dv| of tilted cells
    assert np.mean(flat) == pytest.approx(H * H, rel=0.05)
    # only the rows asked for
    some = point_areas(pts, neighbors_window(valid, shape, 5), rows=[0, 7])
    assert np.isfinite(some[[0, 7]]).all() and np.isnan(np.delete(some, [0, 7])).all()


def test_region_descriptors_of_an_elliptic_plateau():
    # a flat-topped elliptic dent of depth 5 mm, semi-axes 30 x 12 mm: area pi a b, volume -area * 5 mm
    a, b, depth = 0.030, 0.012, -0.005
    inside = lambda x, y: (x / a) ** 2 + (y / b) ** 2 <= 1.0  # noqa: E731
    pts, shape = _grid(101, lambda x, y: np.where(inside(x, y), depth, 0.0))
    foot = np.flatnonzero(inside(pts[:, 0], pts[:, 1]))
    graph = adjacency_grid(pts, shape, jump_ratio=1e6)
    from curvskel import boundary_points

    mask = np.zeros(len(pts), dtype=bool)
    mask[foot] = True
    boundary = np.flatnonzero(boundary_points(mask, graph))
    plane = fit_plane(pts[~mask])
    critical = int(foot[np.argmin(np.hypot(pts[foot, 0], pts[foot, 1]))])
    region = Region(foot, boundary, critical, plane, -1, depth, 0.0, critical)
    skel = curvature_skeleton(pts, graph, foot, critical, boundary, plane=plane)
    areas = np.full(len(pts), H * H)
    desc = describe_region(pts, np.full(len(pts), 0.01), region, skel, areas, radius=0.004)
    assert desc.kind == "dent"
    assert desc.area == pytest.approx(np.pi * a * b, rel=0.02)
    assert desc.volume == pytest.approx(np.pi * a * b * depth, rel=0.02)
    np.testing.assert_allclose(desc.axes, [a, b], rtol=0.03)
    assert abs(desc.axis_directions[0] @ [1.0, 0.0, 0.0]) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(desc.centroid[:2], [0.0, 0.0], atol=1e-9)
    assert not desc.homogeneous  # 30 vs 12 mm paths
    lengths = np.sort(desc.path_lengths)
    assert lengths[0] == pytest.approx(b, rel=0.15) and lengths[-1] == pytest.approx(a, rel=0.15)


def test_fit_plane_against_svd_and_collinear_points():
    # the plane of a noisy, tilted patch: the normal is the SVD's least singular vector
    rng = np.random.default_rng(12)
    uv = rng.random((500, 2))
    pts = (
        np.column_stack([uv, 0.3 * uv[:, 0] - 0.2 * uv[:, 1] + 1e-4 * rng.standard_normal(500)])
        + 1e3
    )
    plane = fit_plane(pts)
    ref = np.linalg.svd(pts - pts.mean(axis=0))[2][2]
    assert abs(abs(plane.normal @ ref) - 1.0) < 1e-9
    # a thin but real strip (1e-4 aspect) is a plane; points on a line are not
    strip = np.column_stack([rng.random(200), 1e-4 * rng.random(200), np.zeros(200)])
    fit_plane(strip)
    line = np.outer(rng.random(50), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="collinear"):
        fit_plane(line)
