"""Depth frames in memory: the depth-scale convention (Open3D's), back-projection, Open3D objects.

References: the pinhole formula worked by hand, Open3D's own back-projection
where Open3D is installed, and PCL's organized PCD of the same grabber frame.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel import analyze, as_cloud, from_depth
from curvskel.cli import main
from curvskel.errors import IntrinsicsError
from curvskel.io import Intrinsics, read_cloud
from curvskel.simulate import Bump, dented_sheet

GRABBER = "pcl_test/grabber_sequences/frame_20121214T142255.814212"


def test_from_depth_back_projection_by_hand():
    raw = np.zeros((4, 6), dtype=np.uint16)
    raw[1, 2], raw[3, 5] = 1000, 2500
    before = raw.copy()
    cloud = from_depth(raw, {"fx": 2.0, "fy": 4.0, "cx": 2.0, "cy": 1.5})
    np.testing.assert_array_equal(raw, before)  # the caller's array is left alone
    assert cloud.shape == (4, 6) and cloud.n_valid == 2
    # integer depth without a scale: millimetres, Z = d / 1000; X = (u - cx) Z / fx, Y = (v - cy) Z / fy
    np.testing.assert_allclose(cloud.grid[1, 2], [0.0, (1 - 1.5) * 1.0 / 4, 1.0])
    np.testing.assert_allclose(cloud.grid[3, 5], [(5 - 2) * 2.5 / 2, (3 - 1.5) * 2.5 / 4, 2.5])
    assert cloud.acquisition["depth_scale"] == 1000 and cloud.viewpoint.tolist() == [0, 0, 0]
    # TUM's 5000 units per metre, float metres, and the range cut
    tum = from_depth(raw * 5, {"fx": 2.0, "fy": 4.0, "cx": 2.0, "cy": 1.5}, depth_scale=5000)
    np.testing.assert_allclose(tum.points, cloud.points, rtol=1e-15, equal_nan=True)
    metres = from_depth(
        raw / 1000.0, np.array([[2.0, 0, 2.0], [0, 4.0, 1.5], [0, 0, 1]]), max_depth=2.0
    )
    assert metres.acquisition["depth_scale"] == 1.0 and metres.n_valid == 1
    np.testing.assert_allclose(metres.grid[1, 2], cloud.grid[1, 2])


def test_implausible_depth_scale_is_refused_with_the_common_values():
    raw = np.full((4, 6), 878, dtype=np.uint16)  # the grabber frame's median, in millimetres
    with pytest.raises(
        IntrinsicsError,
        match=r"depth_scale 1 \(given\) puts the median depth at 878 m, "
        r"outside 0\.05-20 m.*1000 for millimetre depth.*5000 for the "
        r"TUM RGB-D benchmark",
    ):
        from_depth(raw, Intrinsics(500, 500, 3, 2), depth_scale=1)
    with pytest.raises(
        IntrinsicsError, match=r"depth_scale 1e\+06 \(given\) puts the median depth at 0\.000878 m"
    ):
        from_depth(raw, Intrinsics(500, 500, 3, 2), depth_scale=1e6)
    with pytest.raises(IntrinsicsError, match="`depth_scale` must be a finite number > 0"):
        from_depth(raw, Intrinsics(500, 500, 3, 2), depth_scale=-1)


def test_cli_depth_scale_is_open3ds(shared_data, tmp_path, capsys):
    tiff, xml = shared_data / f"{GRABBER}_depth.tiff", shared_data / f"{GRABBER}.xml"
    # the old meaning (metres per unit) is refused, in one line naming the scale and the common values
    assert (
        main(
            [
                "analyze",
                str(tiff),
                "--fx",
                "525",
                "--fy",
                "525",
                "--cx",
                "320",
                "--cy",
                "240",
                "--depth-scale",
                "0.001",
                "--out",
                str(tmp_path / "bad"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert err.startswith("curvskel: error: ") and "\n" not in err
    assert (
        "depth_scale 0.001 (given) puts the median depth at 8.78e+05 m" in err
        and "1000 for millimetre" in err
    )
    assert not (tmp_path / "bad").exists()
    # Open3D's 1000 equals the PCL grabber XML (z_multiplication_factor 0.001 m) and PCL's own PCD
    given = read_cloud(
        tiff, intrinsics={"fx": 525, "fy": 525, "cx": 320, "cy": 240}, depth_scale=1000
    )
    from_xml = read_cloud(tiff, intrinsics=xml)
    np.testing.assert_array_equal(given.points, from_xml.points)
    pcd = read_cloud(shared_data / f"{GRABBER}.pcd")
    np.testing.assert_allclose(
        given.points[given.valid], pcd.points[pcd.valid], rtol=4e-7, atol=1e-9
    )


def test_tum_frame_with_open3d_json_and_scale(shared_data, tmp_path):
    folder = shared_data / "open3d_tum_rgbd"
    out = tmp_path / "r"
    assert (
        main(
            [
                "analyze",
                str(folder / "TUM_depth.png"),
                "--intrinsics",
                str(folder / "camera_primesense.json"),
                "--depth-scale",
                "5000",
                "--max-depth",
                "4",
                "--window",
                "auto",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = json.loads((out / "analysis.json").read_text())
    acq = doc["input"]["acquisition"]
    assert (
        acq["depth_scale"] == 5000 and acq["depth_scale_from"] == "given" and acq["max_depth"] == 4
    )
    z = np.load(out / "points.npz")["points"][:, 2]
    # SOURCE.md: the room is at 1.46-9.33 m with Open3D's 5000; 4 m is the cut
    assert 1.46 <= np.nanmin(z) < 1.47 and np.nanmax(z) <= 4.0


class _Legacy:
    """Stands in for open3d.geometry.PointCloud: ``points`` and ``colors`` convert with np.asarray."""

    def __init__(self, points, colors=None):
        self.points = points
        self.colors = colors if colors is not None else np.zeros((0, 3))


class _Tensor:
    """Stands in for open3d.t.geometry.PointCloud: ``pc.point.positions.numpy()``."""

    class _Map:
        def __init__(self, positions):
            self.positions = _Tensor._T(positions)

    class _T:
        def __init__(self, a):
            self.a = a

        def numpy(self):
            return self.a

    def __init__(self, positions):
        self.point = self._Map(positions)


class _Pinhole:
    """Stands in for open3d.camera.PinholeCameraIntrinsic."""

    def __init__(self, width, height, fx, fy, cx, cy):
        self.width, self.height = width, height
        self.intrinsic_matrix = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])


class Image:
    """Stands in for open3d.geometry.Image: an array through the buffer protocol."""

    def __init__(self, a):
        self.a = a

    def __array__(self, dtype=None, copy=None):
        return self.a


class _RGBD:
    def __init__(self, depth, color):
        self.depth, self.color = Image(depth), Image(color)


@pytest.fixture(scope="module")
def sheet():
    return dented_sheet(
        [Bump((0.0, 0.0), -0.006, (0.012, 0.012))], size=(0.1, 0.1), noise=0.0002, rng=4
    )


def test_open3d_point_clouds_by_duck_typing(sheet):
    pts = sheet.cloud.points
    rgb = np.random.default_rng(0).random((len(pts), 3))
    legacy = as_cloud(_Legacy(pts.copy(), rgb))
    assert legacy.source == "_Legacy" and sorted(legacy.fields) == ["blue", "green", "red"]
    np.testing.assert_array_equal(legacy.fields["red"], np.rint(rgb[:, 0] * 255).astype(np.uint8))
    single = pts.astype(np.float32)  # Open3D's tensor clouds are often float32
    for obj, same in ((_Legacy(pts.copy()), pts), (_Tensor(single), single)):
        got, ref = analyze(obj, radius=0.01), analyze(same, radius=0.01)
        assert got.n_deformations == ref.n_deformations == 1
        assert got.deformations[0].description.depth == ref.deformations[0].description.depth


def test_open3d_depth_images_by_duck_typing():
    raw = np.full((30, 40), 800, dtype=np.uint16)
    raw[10:20, 15:25] = 820  # a 2 cm step
    colour = np.zeros((30, 40, 3), np.uint8)
    colour[..., 1] = 200
    k = _Pinhole(40, 30, 50.0, 50.0, 19.5, 14.5)
    ref = from_depth(raw, {"fx": 50.0, "fy": 50.0, "cx": 19.5, "cy": 14.5})
    img = as_cloud(Image(raw), intrinsics=k)
    np.testing.assert_array_equal(img.points, ref.points)
    # an RGBDImage (Open3D's holds float metres): its colour comes along
    rgbd = as_cloud(_RGBD(raw / 1000.0, colour), intrinsics=k)
    np.testing.assert_allclose(rgbd.points, ref.points, rtol=1e-15)
    assert rgbd.fields["green"].tolist() == [200] * 1200
    with pytest.raises(
        TypeError, match=r"a Image is a depth image: pass the camera as `intrinsics=`.*from_depth"
    ):
        as_cloud(Image(raw))
    with pytest.raises(IntrinsicsError, match="is 40x30 .* but the intrinsics are for 64x48"):
        from_depth(raw, _Pinhole(64, 48, 50.0, 50.0, 19.5, 14.5))


def test_real_open3d_objects(sheet):
    o3d = pytest.importorskip("open3d")
    pts = sheet.cloud.points
    ref = analyze(pts, radius=0.01)
    legacy = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    tensor = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts))  # float64 kept
    for obj in (legacy, tensor):
        got = analyze(obj, radius=0.01)
        assert got.n_deformations == 1
        assert got.deformations[0].description.depth == ref.deformations[0].description.depth
    # a depth image with its PinholeCameraIntrinsic: the points Open3D itself back-projects
    raw = np.full((48, 64), 900, dtype=np.uint16)
    raw[::7, ::5] = 0
    raw[20:30, 20:40] = 930
    k = o3d.camera.PinholeCameraIntrinsic(64, 48, 60.0, 61.0, 31.5, 23.5)
    image = o3d.geometry.Image(raw)
    mine = from_depth(image, k, depth_scale=1000)
    theirs = np.asarray(
        o3d.geometry.PointCloud.create_from_depth_image(image, k, depth_scale=1000.0).points
    )
    # Open3D works in float32
    np.testing.assert_allclose(mine.points[mine.valid], theirs, rtol=1e-6)
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(np.zeros((48, 64, 3), np.uint8)), image, convert_rgb_to_intensity=False
    )
    from_rgbd = as_cloud(rgbd, intrinsics=k)
    assert from_rgbd.acquisition["depth_scale"] == 1.0  # Open3D's RGBDImage holds metres
    np.testing.assert_allclose(from_rgbd.points, mine.points, rtol=1e-6, equal_nan=True)
    tensor_image = o3d.t.geometry.Image(o3d.core.Tensor(raw))
    np.testing.assert_array_equal(from_depth(tensor_image, k).points, mine.points)
