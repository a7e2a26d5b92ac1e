"""The side that is up (issue "The camera sees a scene"): the sign of a dent must not depend
on how the same data reached ``analyze``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cloud import PointCloud
from curvskel.core.orientation import ORIENTATION_RULES, orientation
from curvskel.simulate import Camera, Sphere, Trajectory, dented_sheet, simulate_sequence


@pytest.fixture(scope="module")
def pressed_frame():
    """A 160 x 120 camera frame of a sheet pressed 8 mm deep by a sphere (organized, camera
    coordinates: +z points away from the camera, so "up" is -z here)."""
    traj = Trajectory(n_frames=4, approach=1, press=1, hold=1, release=1, max_depth=0.008)
    seq = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=160, height=120, fx=140.0, depth_noise=1.0e-3),
        rng=3,
    )
    return seq.frames[2].cloud


def _depths(result):
    return [d.description.depth for d in result.deformations]


def test_camera_frame_as_grid_array_and_open3d_gives_one_sign(pressed_frame):
    grid = analyze(pressed_frame)
    assert grid.parameters["orientation"]["rule"] == "organized-frame"
    assert grid.n_deformations == 1 and grid.deformations[0].description.kind == "dent"
    points = pressed_frame.points[pressed_frame.valid]
    flat = analyze(points)  # the same frame as a plain (N, 3) array: the camera is at the origin
    assert flat.parameters["orientation"]["rule"] == "origin-in-front"
    assert [np.sign(d) for d in _depths(flat)] == [-1.0]
    # same magnitude within the two engines' difference (pixel graph against the octree graph)
    assert abs(_depths(flat)[0] - _depths(grid)[0]) < 0.1 * abs(_depths(grid)[0])
    o3d = pytest.importorskip("open3d")
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    via = analyze(pc)
    assert via.parameters["orientation"]["rule"] == "origin-in-front"
    assert _depths(via) == _depths(flat)


@pytest.mark.parametrize("offset", [0.0, 5.0, -100.0])
@pytest.mark.parametrize("organized", [True, False])
def test_height_map_is_up_along_z_at_any_offset(offset, organized):
    # a 2 mm lattice with a 6 mm Gaussian dent; the origin lies below, above or in it
    gen = np.random.default_rng(0)
    x, y = np.meshgrid(np.arange(120) * 0.002, np.arange(100) * 0.002)
    r2 = (x - 0.12) ** 2 + (y - 0.1) ** 2
    z = offset - 0.006 * np.exp(-r2 / (2 * 0.015**2)) + gen.normal(0, 2e-4, x.shape)
    grid = np.stack([x, y, z], axis=-1)
    data = grid if organized else grid.reshape(-1, 3)[gen.permutation(x.size)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "which side is up" warning: the lattice says it
        result = analyze(data)
    assert result.parameters["orientation"]["rule"] == "height-map"
    assert len(_depths(result)) == 1
    assert _depths(result)[0] == pytest.approx(-0.006, rel=0.1)


def test_up_given_flips_the_sign():
    cloud = dented_sheet(size=(0.12, 0.12), rng=1).cloud
    down = analyze(cloud)
    up = analyze(cloud, up=(0.0, 0.0, -2.0))  # normalised
    assert up.parameters["orientation"] == {"rule": "up", "viewpoint": None, "up": [0.0, 0.0, -1.0]}
    assert _depths(up) == pytest.approx([-d for d in _depths(down)], rel=1e-9)
    assert [d.description.kind for d in up.deformations] == ["bulge"]


def test_nothing_said_warns_once_and_takes_plus_z():
    sheet = dented_sheet(size=(0.12, 0.12), rng=1).cloud
    bare = PointCloud.from_points(sheet.points)  # no up, no viewpoint, the origin in its plane
    with pytest.warns(UserWarning, match=r"\+z is taken as up.*--up X,Y,Z") as caught:
        result = analyze(bare)
    assert sum("taken as up" in str(w.message) for w in caught) == 1
    assert result.parameters["orientation"]["rule"] == "default-up"
    assert _depths(result) == pytest.approx(_depths(analyze(sheet)))


def test_precedence_of_the_rules():
    pts = np.random.default_rng(0).normal(size=(50, 3)) * [1, 1, 0.01] + [0, 0, 2]
    cloud = PointCloud.from_points(pts)
    assert orientation(cloud, up=(0, 0, 1)).rule == "up"
    assert orientation(cloud, viewpoint=(0, 0, 5)).rule == "viewpoint"
    assert orientation(PointCloud.from_points(pts, up=(0, 0, 1))).rule == "source-up"
    assert orientation(PointCloud.from_points(pts, viewpoint=(0, 0, 5))).rule == "cloud-viewpoint"
    assert orientation(cloud).rule == "origin-in-front"  # the sheet 2 m in front of the origin
    survey = PointCloud.from_points(pts + [5e5, 4e6, -2])
    with pytest.warns(UserWarning):
        assert orientation(survey).rule == "default-up"  # the origin far beside the surface
    assert set(ORIENTATION_RULES) >= {"sensor", "height-map", "organized-frame"}


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"up": (0, 0, 0)}, "zero vector"),
        ({"up": (0, 1)}, "3 finite numbers"),
        ({"viewpoint": (0, np.nan, 1)}, "3 finite numbers"),
        ({"up": (0, 0, 1), "viewpoint": (0, 0, 1)}, "not both"),
    ],
)
def test_bad_orientation_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        analyze(dented_sheet(size=(0.06, 0.06), rng=1).cloud, **kw)


def test_unorganized_pcd_with_the_default_viewpoint_claims_no_sensor(tmp_path):
    from curvskel.io import read_cloud

    pts = np.random.default_rng(0).normal(size=(30, 3))
    body = "\n".join(" ".join(f"{v:.6f}" for v in p) for p in pts)
    for vp, expected in (("0 0 0 1 0 0 0", None), ("1 2 3 1 0 0 0", [1.0, 2.0, 3.0])):
        path = tmp_path / "c.pcd"
        path.write_text(
            "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
            f"WIDTH 30\nHEIGHT 1\nVIEWPOINT {vp}\nPOINTS 30\nDATA ascii\n{body}\n"
        )
        cloud = read_cloud(path)
        assert (
            (cloud.viewpoint is None) if expected is None else cloud.viewpoint.tolist() == expected
        )


def test_a_sequence_says_the_warning_once(tmp_path, capsys):
    from curvskel.cli import main
    from curvskel.simulate import Sheet, write_sequence

    traj = Trajectory(n_frames=4, approach=1, press=1, hold=1, release=1, max_depth=0.006)
    # PLY files: no up
    seq = simulate_sequence(Sphere(0.02), traj, sheet=Sheet(size=(0.1, 0.1)), rng=2)
    scene = write_sequence(seq, tmp_path / "scene")
    assert main(["sequence", str(scene), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert err.count("nothing says which side of this surface is up") == 1
    assert main(["sequence", str(scene), "--out", str(tmp_path / "r2"), "--up", "0,0,1"]) == 0
    assert "which side" not in capsys.readouterr().err
