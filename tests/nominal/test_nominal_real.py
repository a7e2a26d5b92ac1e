"""Inspection on a real scan: the Stanford bunny's range scan against itself, nothing changed.

bun000.ply (a Cyberware 512 x 400 range grid, 40,256 points) is split into
its even and odd scan lines: two independent samplings of the same surface
at the same time, as a rescan would be. The odd lines, triangulated, are the
reference mesh; the even lines the scan. Nothing changed between them, so
the distances are the scanner's noise plus the mesh's chord error, and no
deformation may be found, with the scan in place or moved by a known rigid
transform and aligned. Skipped when ../shared is absent.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from curvskel.cloud import PointCloud
from curvskel.io import read_cloud
from curvskel.nominal import analyze_against, mesh_reference, transform_cloud

#: Triangles of the range grid longer than this are jumps across a silhouette, not surface.
MAX_EDGE = 0.005


def _grid_mesh(grid, valid):
    """Two triangles per 2 x 2 cell of valid pixels whose edges are all shorter than MAX_EDGE."""
    h, w = valid.shape
    idx = np.arange(h * w).reshape(h, w)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
    )
    pts, ok = grid.reshape(-1, 3), valid.ravel()
    faces = []
    for f in (np.column_stack([a, c, b]), np.column_stack([b, c, d])):
        f = f[ok[f].all(axis=1)]
        longest = np.max(
            [np.linalg.norm(pts[f[:, i]] - pts[f[:, (i + 1) % 3]], axis=1) for i in range(3)],
            axis=0,
        )
        faces.append(f[longest < MAX_EDGE])
    f = np.vstack(faces)
    used = np.unique(f)
    remap = np.full(h * w, -1)
    remap[used] = np.arange(len(used))
    return pts[used], remap[f]


@pytest.fixture(scope="module")
def bunny(shared_data):
    cloud = read_cloud(shared_data / "stanford_bunny_range" / "bun000.ply")
    grid, valid = cloud.points.reshape(*cloud.shape, 3), cloud.valid.reshape(cloud.shape)
    ref = mesh_reference(_grid_mesh(grid[1::2], valid[1::2]), source="bun000 odd scan lines")
    return ref, PointCloud.from_grid(grid[0::2])


def test_unchanged_bunny_has_no_deformation_and_distances_at_the_noise(bunny):
    ref, scan = bunny
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_against(scan, ref)
    assert result.n_deformations == 0
    d = result.displacement[scan.valid]
    over = np.isfinite(d)
    assert over.mean() > 0.95  # the rest lies beyond the mesh's silhouette edges
    # measured: median |d| 0.05 mm, 99 % within 0.28 mm (the scanner's ~0.1 mm and the chords')
    assert np.median(np.abs(d[over])) < 1e-4
    assert np.percentile(np.abs(d[over]), 99) < 5e-4


def test_moved_bunny_is_aligned_back_and_still_unchanged(bunny):
    ref, scan = bunny
    a = np.radians(2.0)
    motion = np.eye(4)
    motion[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    motion[:3, 3] = [0.005, -0.003, 0.002]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_against(transform_cloud(scan, motion), ref, align=True)
    assert result.n_deformations == 0
    back = np.array(result.parameters["alignment"]["matrix"]) @ motion
    # measured: 0.012 degrees and 27 um left, on a 15 cm bunny with 0.07 mm residual
    assert np.degrees(np.arccos(np.clip((np.trace(back[:3, :3]) - 1) / 2, -1, 1))) < 0.05
    assert np.linalg.norm(back[:3, 3]) < 1e-4
    assert result.parameters["alignment"]["residual"] < 1e-4


def test_pcl_bunny_subsample_lies_on_the_range_scan(shared_data, bunny):
    """bun0.pcd (397 points, PCL's test data) is the same object in the same frame: its points lie
    on bun000's surface to the scanner's noise, except where bun000 did not see (SOURCE.md: a
    subsample of the Stanford bunny, not said to be of this view)."""
    ref, _ = bunny
    pts = read_cloud(shared_data / "pcl_test" / "bun0.pcd").points
    d = ref.displacement(pts)
    over = np.isfinite(d)
    # measured: 89 % over the odd lines' mesh, median |d| 0.15 mm, 90 % within 0.62 mm: the same
    # object in the same frame, sampled from the merged model rather than from this scan
    assert over.mean() > 0.8
    assert np.median(np.abs(d[over])) < 3e-4


def test_odd_lines_as_a_reference_cloud(bunny, shared_data):
    """The odd lines as a cloud: its local surface is its neighbourhood centroids, which lie inside
    a curved surface by about r^2 / 4R. At the scan's automatic radius (9 mm on a bunny curved at
    a few cm) that bias is about 0.5 mm and shows as deformations; at 3 mm (two of the reference's
    1.4 mm spacings) it is ten times smaller and nothing is found."""
    cloud = read_cloud(shared_data / "stanford_bunny_range" / "bun000.ply")
    grid = cloud.points.reshape(*cloud.shape, 3)
    ref, scan = PointCloud.from_grid(grid[1::2]), PointCloud.from_grid(grid[0::2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        coarse = analyze_against(scan, ref)
        fine = analyze_against(scan, ref, reference_radius=0.003)
    # measured: median |d| 0.56 mm and 2 deformations; 0.105 mm and none
    assert np.nanmedian(np.abs(coarse.displacement)) > 3e-4
    assert fine.n_deformations == 0
    assert np.nanmedian(np.abs(fine.displacement)) < 1.5e-4
