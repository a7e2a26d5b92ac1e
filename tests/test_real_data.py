"""Real clouds from ../shared/data: they load and run end to end, with sanity checks.

Skipped when ../shared is absent.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cli import main
from curvskel.io import read_cloud


def _analyze(cloud, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze(cloud, **kw)


def test_table_with_boxes_has_no_false_deformation_on_the_table(shared_data):
    """mOSD test0: a real, noisy flat table (label 1) with two boxes (labels 20, 30).

    The table is truly flat, so the fraction of its points put in a deformation is
    the false-positive floor. Analysed as one surface (``surface="whole"``) the boxes are
    real protrusions of it and must be found as bulges; by default they are surfaces of
    their own (tests/core/test_surfaces.py) and nothing is found.
    """
    cloud = read_cloud(shared_data / "pcl_data_mosd" / "test0.pcd")
    assert _analyze(cloud).n_deformations == 0
    result = _analyze(cloud, surface="whole")
    labels = cloud.fields["label"].astype(int)
    in_region = result.region >= 0
    assert in_region[labels == 1].mean() < 0.01
    assert result.n_deformations >= 1
    owners = [np.bincount(labels[d.region.indices]).argmax() for d in result.deformations]
    assert any(o >= 20 for o in owners)
    for d, owner in zip(result.deformations, owners, strict=True):
        if owner >= 20:
            assert d.description.kind == "bulge" and d.description.depth > 0.005
    assert result.region.shape == (640 * 480,)
    assert not in_region[~cloud.valid].any()


@pytest.mark.parametrize(
    "name", ["pcl_test/table_scene_mug_stereo_textured.pcd", "pcl_data_tutorials/capture0001.pcd"]
)
def test_kinect_frames_run_end_to_end(shared_data, tmp_path, name):
    out = tmp_path / "r"
    assert main(["analyze", str(shared_data / name), "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["input"]["organized"] and doc["input"]["shape"] == [480, 640]
    arrays = np.load(out / "points.npz")
    assert arrays["region"].shape == (480 * 640,)
    assert (arrays["region"][~arrays["valid"]] == -1).all()
    for d in doc["deformations"]:
        assert (arrays["region"] == d["id"]).sum() == d["n_points"]
        assert arrays["valid"][d["critical_point"]["index"]]


def test_tum_depth_png_with_intrinsics(shared_data, tmp_path):
    folder = shared_data / "open3d_tum_rgbd"
    out = tmp_path / "r"
    code = main(
        [
            "analyze",
            str(folder / "TUM_depth.png"),
            "--intrinsics",
            str(folder / "camera_primesense.json"),
            "--depth-scale",
            "5000",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["input"]["n_points"] == 307200
    assert doc["input"]["n_valid"] == 307200 - 58950


def test_depth_tiff_gives_the_same_curvature_as_its_pcd(shared_data):
    """The grabber frame exists as a depth TIFF + XML intrinsics and as an organized PCD."""
    from curvskel import compute_curvature, neighbors_window

    folder = shared_data / "pcl_test" / "grabber_sequences"
    stem = "frame_20121214T142255.814212"
    from_pcd = read_cloud(folder / f"{stem}.pcd")
    from_tiff = read_cloud(folder / f"{stem}_depth.tiff", intrinsics=folder / f"{stem}.xml")
    np.testing.assert_array_equal(from_pcd.valid, from_tiff.valid)
    # the same pixel windows on both, so only the coordinates differ: the PCD stores them
    # as float32 (1.3e-7 m apart at most), which moves curvature by a few 1e-6
    nb = neighbors_window(from_pcd.valid, from_pcd.shape, 5)
    a = compute_curvature(from_pcd.points, nb).curvature
    b = compute_curvature(from_tiff.points, nb).curvature
    np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
    assert np.isfinite(a).sum() > 0.8 * from_pcd.n_valid
    assert np.nanmax(np.abs(a - b)) < 2e-5
    result = _analyze(from_tiff, window=7)
    assert result.region.shape == (480 * 640,)


def test_old_pcd_header_bunny(shared_data):
    cloud = read_cloud(shared_data / "pcl_test" / "bunny.pcd")
    result = _analyze(cloud, k=20)
    assert result.curvature.curvature.shape == (397,)
    assert np.isfinite(result.curvature.curvature).all()


@pytest.mark.parametrize("name", ["dataset1_01", "dataset1_05", "dataset2_01", "dataset3_01"])
def test_road_potholes_against_their_masks(shared_data, name):
    """Real road surfaces with one pothole (Fan et al.): a height field with a hand-made mask.

    The transformed disparity is not metric, so it is read as a height field in pixel
    units (x = column, y = row, z = value / 1000), subsampled 4x. The pothole must be the
    deepest deformation and match the mask (over valid pixels; zero disparity is invalid).
    """
    from PIL import Image

    from curvskel import PointCloud

    folder = shared_data / "fan_stereo_pothole"
    raw = np.asarray(Image.open(folder / f"{name}_disp_tg.png"), dtype=float)[::4, ::4]
    mask = (np.asarray(Image.open(folder / f"{name}_label.png"))[::4, ::4, 0] > 0).ravel()
    h, w = raw.shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    z = np.where(raw > 0, raw / 1000.0, np.nan)
    result = _analyze(
        PointCloud.from_grid(np.stack([u, v, z], axis=-1), units="px", viewpoint=None)
    )
    valid = (raw > 0).ravel()
    truth = mask & valid
    deepest = max(result.deformations, key=lambda d: abs(d.description.depth))
    found = np.zeros(h * w, dtype=bool)
    found[deepest.region.indices] = True
    assert deepest.description.kind == "dent"
    iou = (found & truth).sum() / (found | truth).sum()
    assert iou >= 0.6, iou
    for d in result.deformations:
        if d is not deepest:
            assert abs(d.description.depth) < 0.25 * abs(deepest.description.depth)
            assert not truth[d.region.indices].any()


def test_no_depth_beyond_the_cloud_on_a_partly_occluded_kinect_frame(shared_data, monkeypatch):
    """PCL's milk-carton table scene (Kinect, 640 x 480, 2.5 m across): with `window="auto"`
    two candidates got quadric references, fitted to their rings, that ran off over the
    candidates: "dents" of -21.4 m and -19.2 m (and capture0001 a 1.18 m bulge) before a
    curved reference had to interpolate. No depth may exceed the cloud's own extent.

    The frame is undeformed, and with the edge band (no depth read where the camera misreads
    an edge) nothing is found on it; the quadric rule is checked with the band turned off,
    where candidates beside the carton are still measured."""
    import curvskel.core.scene as scene

    cloud = read_cloud(shared_data / "pcl_test" / "milk_cartoon_all_small_clorox.pcd")
    vp = cloud.points[cloud.valid]
    extent = float(np.linalg.norm(vp.max(axis=0) - vp.min(axis=0)))
    assert _analyze(cloud, window="auto").n_deformations == 0
    monkeypatch.setattr(scene, "edge_band", lambda *args, **kwargs: (None, 0))
    result = _analyze(cloud, window="auto")
    assert result.n_deformations >= 1
    depths = [abs(d.description.depth) for d in result.deformations]
    assert max(depths) < extent, (depths, extent)
