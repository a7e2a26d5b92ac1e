"""The reference surface's nearest-point search against scipy's kd-tree, and its displacement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from curvskel._nearest import ColumnGrid
from curvskel.reference import ReferenceSurface
from strategies import cloud_kinds, make_cloud, seeds


def _check_against_kdtree(ref, queries):
    """Nearest distances equal to the kd-tree's bit for bit; the same point wherever the
    nearest is unique (at exact ties either is the nearest)."""
    rows = np.arange(len(queries))
    nn = ColumnGrid(ref).nearest(queries, rows)
    dist, index = cKDTree(ref).query(queries, k=2)  # the second nearest tells ties apart
    d2 = ((queries - ref[nn]) ** 2).sum(axis=1)
    np.testing.assert_array_equal(np.sqrt(d2), dist[:, 0])
    unique = dist[:, 1] > dist[:, 0]
    np.testing.assert_array_equal(nn[unique], index[unique, 0])
    return nn


@settings(max_examples=40, deadline=None)
@given(seed=seeds, kind=cloud_kinds, n=st.integers(3, 400), spread=st.sampled_from([0.0, 0.01, 0.3, 3.0]),
       offset=st.sampled_from([0.0, 1e6]))
def test_nearest_equals_kdtree(seed, kind, n, spread, offset):
    """Surfaces, blobs and queries from on the surface to far off it (the kd-tree fallback),
    at survey offsets of 1e6."""
    rng = np.random.default_rng(seed)
    ref = make_cloud(seed, n, kind) + offset
    queries = ref[rng.integers(0, n, 300)] + spread * rng.normal(size=(300, 3))
    _check_against_kdtree(ref, queries)


def test_nearest_on_a_pressed_camera_frame_equals_kdtree():
    """The use it is built for: a frame of the pressed sheet against the undeformed one (the
    deepest points 6 mm off it, several columns away), all 9 000+ pixels."""
    from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.006)
    seq = simulate_sequence([Sphere(0.02)], traj, sheet=Sheet(size=(0.2, 0.2)), sampling="camera",
                            camera=Camera(width=160, height=120, fx=143.0, distance=0.3), rng=2)
    ref, frame = seq.frames[0].cloud, seq.frames[-1].cloud
    nn = _check_against_kdtree(ref.points[ref.valid], frame.points[frame.valid])
    assert len(nn) > 9000


def test_nearest_exact_ties_and_degenerate_references():
    grid = np.stack(np.meshgrid(np.arange(40.0), np.arange(30.0)), -1).reshape(-1, 2) * 0.01
    sheet = np.column_stack([grid, np.zeros(len(grid))])
    # queries halfway between grid points: two or four nearest at exactly the same distance
    _check_against_kdtree(sheet, sheet + [0.005, 0.005, 0.0])
    _check_against_kdtree(sheet, sheet + [0.005, 0.0, 0.002])
    line = np.column_stack([np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)])
    _check_against_kdtree(line, np.random.default_rng(1).normal(size=(100, 3)))
    one = np.array([[1.0, 2.0, 3.0]])
    assert (ColumnGrid(one).nearest(np.zeros((4, 3)), np.arange(4)) == 0).all()
    same = np.repeat(one, 5, axis=0)
    assert ColumnGrid(same).nearest(np.zeros((2, 3)), np.arange(2)).tolist() == [0, 0]


def test_displacement_equals_the_plain_kdtree_computation():
    rng = np.random.default_rng(4)
    xy = rng.random((3000, 2))
    ref_pts = np.column_stack([xy, 0.02 * np.sin(4 * xy[:, 0])]) + [5e5, 4e6, 12.0]
    normals = rng.normal(size=(3000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    surf = ReferenceSurface(ref_pts, normals)
    pts = ref_pts[rng.integers(0, 3000, 2000)] + 0.01 * rng.normal(size=(2000, 3))
    valid = rng.random(2000) > 0.1
    pts[~valid] = np.nan
    got = surf.displacement(pts, valid)
    _, nn = cKDTree(ref_pts).query(pts[valid])
    want = np.einsum("ij,ij->i", pts[valid] - ref_pts[nn], normals[nn])
    np.testing.assert_allclose(got[valid], want, rtol=0, atol=1e-15)
    assert np.isnan(got[~valid]).all()


def test_reference_surface_errors():
    pts = np.zeros((4, 3))
    with pytest.raises(ValueError, match="shape of `points`"):
        ReferenceSurface(pts, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN|finite"):
        ReferenceSurface(np.full((4, 3), np.nan), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="at least one point"):
        ReferenceSurface(np.zeros((0, 3)), np.zeros((0, 3)))
