"""The reference ring must surround the deformation where another surface hides it
(curvskel.core._surround): a dent along a surface's edge against a box is no dent; one cut by
the data's edge, or partly hidden by a finger, is."""

from __future__ import annotations

import numpy as np
import pytest

from curvskel.core._surround import RING_GAP_DEG, Others, blocked_gap_deg, ring_jackknife
from curvskel.core.reference import fit_plane

_SP = 0.003  # sampling step of the table, 3 mm
_DEPTH, _SIGMA = 0.005, 0.008  # the dent: 5 mm deep, Gaussian sigma 8 mm


def _ring(angles_deg, r=1.0):
    a = np.radians(np.asarray(angles_deg, dtype=float))
    return np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(a.size)])


_FLAT = fit_plane(_ring(np.arange(0, 360, 10)), up=(0.0, 0.0, 1.0))


def test_a_full_ring_has_no_gap():
    others = _ring(np.arange(0, 360, 7), r=1.0)
    assert blocked_gap_deg(
        _FLAT, _ring(np.arange(0, 360, 10)), np.zeros(3), others
    ) == pytest.approx(10.0)


def test_a_half_ring_against_another_surface_leaves_half_a_turn():
    ring = _ring(np.arange(90, 271, 5))  # the left half, 90 to 270 degrees
    wall = _ring([0.0, 30.0, -30.0], r=1.0)  # another surface where the right half should be
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), wall) == pytest.approx(180.0)


def test_only_gaps_wider_than_asked_are_looked_at():
    ring = _ring(np.arange(90, 271, 5))
    wall = _ring([0.0], r=1.0)
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), wall, at_least=170.0) == pytest.approx(180.0)
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), wall, at_least=190.0) == 0.0


def test_a_gap_open_to_the_data_edge_is_not_counted():
    ring = _ring(np.arange(90, 271, 5))
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), None) == 0.0
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), np.empty((0, 3))) == 0.0
    # another surface nearer than the ring (a sunken bottom inside the pothole) or beyond it
    inside, beyond = _ring([0.0], r=0.5), _ring([0.0], r=1.5)
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), np.vstack([inside, beyond])) == 0.0


def test_a_narrow_occluder_hides_less_than_the_limit():
    # a 20 mm finger body 40 mm away hides 2 atan(10 / 40) = 28 degrees of the ring
    a = np.arange(0, 360, 2.0)
    hidden = np.abs((a + 180) % 360 - 180) < np.degrees(np.arctan(0.25))
    finger = _ring([0.0], r=0.04)
    gap = blocked_gap_deg(_FLAT, _ring(a[~hidden], r=0.04), np.zeros(3), finger)
    assert gap == pytest.approx(2 * np.degrees(np.arctan(0.25)), abs=4.0)
    assert gap < RING_GAP_DEG


def test_a_surface_seen_beyond_the_edge_takes_the_rings_place_along_the_cameras_rays():
    # a table z = 0 ending at y = 0, seen from a camera above and in front of it; beyond its far
    # edge the camera sees the floor 0.5 m below, through rays that cross the table's plane
    # just beyond the edge, where the table's ring would be
    camera = np.array([0.0, -1.0, 1.0])
    ring = _ring(np.arange(185, 356, 5), r=0.1)  # the near half of the ring (y < 0): on the table
    beyond = _ring(np.arange(5, 176, 5), r=0.1)  # where the far half would be
    s = (-0.5 - camera[2]) / (beyond[:, 2] - camera[2])  # along each ray down to the floor
    floor = camera + s[:, None] * (beyond - camera)
    # Straight up: beyond the ring
    assert np.allclose(floor[:, 2], -0.5) and floor[:, 1].min() > 0.15
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), floor) == 0.0
    gap = blocked_gap_deg(_FLAT, ring, np.zeros(3), Others(floor, camera))
    assert gap == pytest.approx(190.0, abs=1.0)  # 175 to 365 degrees: the ring's gap, filled
    # No camera: projected
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), Others(floor, None)) == 0.0


def test_a_ray_running_away_from_the_plane_places_nothing():
    camera = np.array([0.0, 0.0, 1.0])
    ring = _ring(np.arange(90, 271, 5))
    above_camera = np.array([[1.0, 0.0, 2.0]])  # its ray from the camera never meets z = 0
    assert blocked_gap_deg(_FLAT, ring, np.zeros(3), Others(above_camera, camera)) == 0.0


def _jackknife_and_truth(angles_deg, centre, sigma=0.01, trials=60, seed=5):
    """The median :func:`ring_jackknife` over noisy rings, and the standard deviation of the
    fitted plane's height at ``centre`` over the same rings (Monte Carlo: the truth is 0)."""
    rng = np.random.default_rng(seed)
    clean = _ring(angles_deg)
    est, err = [], []
    for _ in range(trials):
        ring = clean + np.column_stack(
            [np.zeros((len(clean), 2)), sigma * rng.normal(size=len(clean))]
        )
        plane = fit_plane(ring, up=(0.0, 0.0, 1.0))
        err.append(float(plane.height(centre[None])[0]))
        est.append(
            ring_jackknife(
                plane, ring, centre, lambda keep, r=ring: fit_plane(r[keep], up=(0.0, 0.0, 1.0))
            )
        )
    return float(np.median(est)), float(np.std(err))


def test_the_rings_jackknife_measures_the_reference_at_the_deepest_point():
    angles = np.arange(0.0, 360.0, 2.0)
    # surrounded: the plane's error at the centre is the noise over the root of the ring's points
    est, truth = _jackknife_and_truth(angles, np.zeros(3))
    assert truth == pytest.approx(0.01 / np.sqrt(angles.size), rel=0.3)
    assert 0.5 * truth < est < 2.0 * truth
    # a quarter of the ring, the centre at the data's corner: the height there is extrapolated
    quarter = np.arange(0.0, 90.0, 0.5)
    est_q, truth_q = _jackknife_and_truth(quarter, np.zeros(3))
    assert truth_q > 5 * truth
    assert 0.5 * truth_q < est_q < 2.0 * truth_q


# ------------------------------------------------------------------ find_regions on a table


def _table(x_max, dent_x):
    """A table z = 0 from -0.12 to ``x_max`` (m) every 3 mm, a Gaussian dent at (dent_x, 0),
    0.1 mm noise; the fake curvature candidate is the disc r < 1.5 sigma around the dent."""
    rng = np.random.default_rng(3)
    x, y = np.meshgrid(np.arange(-0.12, x_max + 1e-9, _SP), np.arange(-0.12, 0.12 + 1e-9, _SP))
    x, y = x.ravel(), y.ravel()
    r2 = (x - dent_x) ** 2 + y**2
    z = -_DEPTH * np.exp(-r2 / (2 * _SIGMA**2)) + 1e-4 * rng.normal(size=x.size)
    return np.column_stack([x, y, z]), (r2 < (1.5 * _SIGMA) ** 2).astype(np.float64)


def _find(pts, curvature, others):
    from curvskel.core.adjacency import adjacency_voxel
    from curvskel.core.regions import find_regions

    graph = adjacency_voxel(pts, 1.25 * _SP)
    return find_regions(
        pts,
        curvature,
        graph,
        seed_threshold=0.5,
        boundary_threshold=0.1,
        radius=0.012,
        up=(0.0, 0.0, 1.0),
        noise=1e-4,
        others=others,
    )


def _box_beyond(x0):
    """The front wall (x = x0, 0 to 50 mm high) and the top (z = 50 mm) of a box standing
    beyond the table's edge."""
    y, z = np.meshgrid(np.arange(-0.12, 0.12 + 1e-9, _SP), np.arange(0.0, 0.05 + 1e-9, _SP))
    wall = np.column_stack([np.full(y.size, x0), y.ravel(), z.ravel()])
    x, y = np.meshgrid(np.arange(x0, x0 + 0.1, _SP), np.arange(-0.12, 0.12 + 1e-9, _SP))
    top = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.05)])
    return np.vstack([wall, top])


def test_a_dent_along_the_table_edge_against_a_box_is_rejected():
    """The table ends 3 mm past the dent's centre: its ring is the left half turn. With the
    data ending there the dent is measured from the half seen (a pothole at the image's
    border); with a box standing there the surface's edge is no ring: rejected."""
    pts, curvature = _table(x_max=0.003, dent_x=0.0)
    open_edge = _find(pts, curvature, None)
    assert len(open_edge.regions) == 1
    assert open_edge.regions[0].depth == pytest.approx(-_DEPTH, rel=0.15)
    against = _find(pts, curvature, _box_beyond(0.006))
    assert against.regions == []
    assert against.rejected["not_surrounded"] == 1


def test_a_dent_partly_hidden_by_a_finger_is_measured():
    """A 20 mm wide finger body standing over the ring on one side hides ~30 degrees of it:
    the dent is found at the depth it has without the finger."""
    pts, curvature = _table(x_max=0.12, dent_x=0.0)
    alone = _find(pts, curvature, None)
    x, z = np.meshgrid(np.arange(0.01, 0.06, _SP), np.arange(0.0, 0.04, _SP))
    finger = np.column_stack([x.ravel(), np.zeros(x.size), 0.005 + z.ravel()])
    finger = np.vstack([finger + [0.0, dy, 0.0] for dy in np.arange(-0.01, 0.0101, _SP)])
    hidden = _find(pts, curvature, finger)
    assert len(alone.regions) == len(hidden.regions) == 1
    assert hidden.regions[0].depth == alone.regions[0].depth
    assert hidden.rejected.get("not_surrounded", 0) == 0


# -- a projector's shadow counts as the nearer surface's in place of the ring ----------------


def _shadowed_frame():
    """A pinhole camera (f = 200 px, 120 x 160) over a table 1 m away, a box's top 0.8 m away
    over columns 60-79, a band of invalid pixels (its shadow) over columns 80-87, and a hole
    inside the table (a dropout) at rows 90-94, columns 20-24."""
    from curvskel.cloud import PointCloud

    h, w, f = 120, 160, 200.0
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    z = np.where((u >= 60) & (u < 80), 0.8, 1.0)
    pts = np.stack([(u - 79.5) / f * z, (v - 59.5) / f * z, z], axis=-1).reshape(-1, 3)
    labels = np.where((u >= 60) & (u < 80), 1, 0).reshape(-1).astype(np.int32)
    invalid = (((u >= 80) & (u < 88)) | ((v >= 90) & (v < 95) & (u >= 20) & (u < 25))).reshape(-1)
    pts[invalid] = np.nan
    labels[invalid] = -1
    return (
        PointCloud(pts, ~invalid, shape=(h, w), viewpoint=np.zeros(3)),
        labels,
        (u.reshape(-1), v.reshape(-1), f),
    )


def test_a_shadow_between_two_surfaces_is_placed_on_the_farther_one_a_dropout_is_not():
    from curvskel.core._shadow import shadows

    cloud, labels, (u, v, f) = _shadowed_frame()
    pts = shadows(cloud, labels)[0]
    band = (u >= 80) & (u < 88)
    assert len(pts) == int(band.sum())  # the shadow, not the dropout inside the table
    # each on its ray at the table's median range beside the hole (the farther surface)
    beside = cloud.valid & (labels == 0) & (u >= 79) & (u <= 88)
    r = np.median(np.linalg.norm(cloud.points[beside], axis=1))
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), r, rtol=1e-9)
    rays = np.column_stack([(u[band] - 79.5) / f, (v[band] - 59.5) / f, np.ones(int(band.sum()))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    np.testing.assert_allclose(
        np.sort(pts @ np.array([0.0, 0.0, 1.0])), np.sort(r * rays[:, 2]), rtol=1e-9
    )


def test_no_shadow_without_a_pinhole_or_an_organized_grid():
    import dataclasses

    from curvskel.core._shadow import shadows

    cloud, labels, _ = _shadowed_frame()
    scrambled = cloud.points.copy()
    ok = cloud.valid
    scrambled[ok] = scrambled[ok][np.random.default_rng(0).permutation(int(ok.sum()))]
    assert len(shadows(dataclasses.replace(cloud, points=scrambled), labels)[0]) == 0
    assert len(shadows(dataclasses.replace(cloud, shape=None), labels)[0]) == 0
