"""LAS / LAZ and E57: coordinates against the files' own definition, the analysis against NPY.

The test files are written here with laspy and pye57 from a simulated dented
sheet placed at survey coordinates (UTM-like, 10^5-10^6 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cli import main
from curvskel.errors import CloudFormatError
from curvskel.io import read_cloud, write_las
from curvskel.simulate import Bump, dented_sheet

laspy = pytest.importorskip("laspy")
pye57 = pytest.importorskip("pye57")

#: A UTM-like origin: coordinates there need 12 significant digits at 0.1 mm.
SURVEY_OFFSET = np.array([512_000.0, 4_321_000.0, 100.0])
LAS_SCALE = np.array([1e-4, 1e-4, 1e-4])


@pytest.fixture(scope="module")
def sheet():
    """A dent and a bulge on an 18 x 12 cm sheet (5551 points) at about (512 345, 4 321 987, 123) m."""
    scene = dented_sheet(
        [Bump((-0.04, 0.0), -0.010, (0.012, 0.012)), Bump((0.04, 0.0), 0.008, (0.012, 0.012))],
        size=(0.18, 0.12),
        rng=3,
        offset=(512_345.0, 4_321_987.0, 123.0),
    )
    return scene.cloud.points


def _las_integers(points):
    """The LAS records of ``points`` at LAS_SCALE / SURVEY_OFFSET, and the float64 points they define."""
    raw = np.round((points - SURVEY_OFFSET) / LAS_SCALE).astype(np.int32)
    return raw, raw * LAS_SCALE + SURVEY_OFFSET  # x = X * scale + offset (LAS 1.4 spec, sect. 2.2)


def _write_las(path, raw, *, n=None):
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = LAS_SCALE, SURVEY_OFFSET
    las = laspy.LasData(header)
    las.X, las.Y, las.Z = raw[:, 0], raw[:, 1], raw[:, 2]
    k = np.arange(len(raw))
    las.intensity = (k * 7) % 65536
    las.classification = np.where(k % 3 == 0, 2, 11).astype(np.uint8)
    las.red, las.green, las.blue = (k % 256) * 256, np.full(len(k), 300), (k * 5) % 65536
    las.write(str(path))
    return path


@pytest.fixture(scope="module")
def files(sheet, tmp_path_factory):
    d = tmp_path_factory.mktemp("survey")
    raw, points = _las_integers(sheet)
    np.save(d / "reference.npy", points)
    _write_las(d / "sheet.las", raw)
    _write_las(d / "sheet.laz", raw)
    return d, raw, points


@pytest.mark.parametrize("name", ["sheet.las", "sheet.laz"])
def test_las_coordinates_are_the_records_times_scale_plus_offset(files, name):
    d, raw, points = files
    cloud = read_cloud(d / name)
    assert np.array_equal(cloud.points, points)  # bit for bit: float64, no float32 on the way
    k = np.arange(len(raw))
    assert np.array_equal(cloud.fields["intensity"], (k * 7) % 65536)
    assert np.array_equal(cloud.fields["classification"], np.where(k % 3 == 0, 2, 11))
    assert np.array_equal(cloud.fields["red"], (k % 256) * 256)
    assert cloud.fields["red"].dtype == np.uint16
    acq = cloud.acquisition
    assert acq["format"] == name[-3:] and acq["scale"] == LAS_SCALE.tolist()
    assert acq["offset"] == SURVEY_OFFSET.tolist()


def test_las_keeps_the_digits_float32_would_lose(files):
    d, _, points = files
    cloud = read_cloud(d / "sheet.laz")
    # float32 has a step of 0.5 m at 4.3e6 m: the 12 cm of northings would collapse to 1-2
    # values; the records' 0.1 mm steps keep hundreds of distinct ones
    assert np.unique(cloud.points[:, 1].astype(np.float32)).size <= 2
    assert np.unique(cloud.points[:, 1]).size > 500
    assert np.abs(cloud.points - points).max() == 0.0


def test_survey_curvature_equals_the_float64_reference(files):
    d, _, _ = files
    las = analyze(read_cloud(d / "sheet.laz"))
    ref = analyze(read_cloud(d / "reference.npy"))
    c, c_ref = las.curvature.curvature, ref.curvature.curvature
    assert np.array_equal(np.isnan(c), np.isnan(c_ref))
    assert np.nanmax(np.abs(c - c_ref)) <= 1e-9
    assert las.n_deformations == ref.n_deformations == 2
    assert np.array_equal(las.region, ref.region)


def test_e57_scans_are_moved_by_their_pose_in_float64(sheet, tmp_path):
    # scanners store points in the scanner frame (pye57 writes them as float32) and the
    # survey position in the scan's pose; the common frame is local + translation in float64
    local = (sheet - SURVEY_OFFSET).astype(np.float32)
    half = len(local) // 2
    path = tmp_path / "two_scans.e57"
    e57 = pye57.E57(str(path), mode="w")
    for part in (slice(0, half), slice(half, None)):
        e57.write_scan_raw(
            {
                "cartesianX": local[part, 0],
                "cartesianY": local[part, 1],
                "cartesianZ": local[part, 2],
                "intensity": np.linspace(0, 1, len(local))[part].astype(np.float32),
            },
            rotation=np.array([1.0, 0, 0, 0]),
            translation=SURVEY_OFFSET,
        )
    e57.close()
    expected = local.astype(np.float64) + SURVEY_OFFSET
    np.save(tmp_path / "reference.npy", expected)
    cloud = read_cloud(path)
    assert np.array_equal(cloud.points, expected)
    assert cloud.acquisition == {
        "format": "e57",
        "n_scans": 2,
        "scan_points": [half, len(local) - half],
    }
    assert np.allclose(cloud.fields["intensity"], np.linspace(0, 1, len(local)), atol=1e-6)
    c = analyze(cloud).curvature.curvature
    c_ref = analyze(read_cloud(tmp_path / "reference.npy")).curvature.curvature
    assert np.nanmax(np.abs(c - c_ref)) <= 1e-9


def test_las_point_budget_is_held_before_reading(files):
    d, raw, _ = files
    with pytest.raises(
        CloudFormatError,
        match=rf"point count is {len(raw)} points, more than the point "
        r"budget of 100",
    ):
        read_cloud(d / "sheet.laz", max_points=100)


def test_truncated_and_foreign_las_are_one_line_errors(files, tmp_path):
    d, _, _ = files
    data = (d / "sheet.las").read_bytes()
    (tmp_path / "cut.las").write_bytes(data[: len(data) // 2])
    with pytest.raises(CloudFormatError, match=r"cut\.las' is truncated or its header is wrong"):
        read_cloud(tmp_path / "cut.las")
    (tmp_path / "text.las").write_text("x y z\n1 2 3\n")
    with pytest.raises(
        CloudFormatError,
        match=r"text\.las' is not a readable LAS/LAZ file .*a valid file "
        r"is a LAS 1\.0-1\.4 file",
    ) as err:
        read_cloud(tmp_path / "text.las")
    assert "\n" not in str(err.value)
    (tmp_path / "junk.e57").write_bytes(b"ASTM-E57" + bytes(200))
    with pytest.raises(CloudFormatError, match=r"junk\.e57' is not a readable E57 file"):
        read_cloud(tmp_path / "junk.e57")


def test_missing_extra_is_named(files, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "laspy", None)  # as if not installed
    with pytest.raises(ImportError, match=r"needs laspy: pip install 'curvskel\[survey\]'"):
        read_cloud(files[0] / "sheet.las")


def test_write_las_round_trip_keeps_scale_offset_and_extra_bytes(files, tmp_path):
    _, raw, points = files
    pts = points.copy()
    pts[5] = np.nan  # LAS has no invalid point: the row is left out, the others stay aligned
    label = np.arange(len(pts), dtype=np.int32) % 4 - 1
    curv = np.linspace(0, 0.3, len(pts))
    path = write_las(
        tmp_path / "out.laz",
        pts,
        {"classification": np.full(len(pts), 6, np.uint8)},
        scale=LAS_SCALE,
        offset=SURVEY_OFFSET,
        extra={"deformation": label, "curvature": curv},
    )
    las = laspy.read(str(path))
    keep = np.arange(len(pts)) != 5
    assert np.array_equal(las.X, raw[keep, 0]) and np.array_equal(las.Z, raw[keep, 2])
    assert np.array_equal(las["deformation"], label[keep]) and las["deformation"].dtype == np.int32
    assert np.array_equal(las["curvature"], curv[keep])
    assert set(las.classification) == {6}


def test_cli_analyze_laz_writes_points_laz_with_the_result(files, tmp_path):
    d, raw, points = files
    out = tmp_path / "result"
    assert main(["analyze", str(d / "sheet.laz"), "--out", str(out), "--quiet"]) == 0
    las = laspy.read(str(out / "points.laz"))
    npz = np.load(out / "points.npz")
    # Written back as read
    assert np.array_equal(las.X, raw[:, 0]) and np.array_equal(las.Y, raw[:, 1])
    assert np.array_equal(las["deformation"], npz["region"])
    assert np.array_equal(las["curvature"], npz["curvature"], equal_nan=True)
    assert np.array_equal(las["boundary"].astype(bool), npz["boundary"])
    assert np.array_equal(las.intensity, read_cloud(d / "sheet.laz").fields["intensity"])
    assert set(np.unique(npz["region"])) == {-1, 0, 1}
    # other inputs: only when asked
    assert (
        main(["analyze", str(d / "reference.npy"), "--out", str(tmp_path / "npy"), "--quiet"]) == 0
    )
    assert not (tmp_path / "npy" / "points.las").exists()
    assert (
        main(
            [
                "analyze",
                str(d / "reference.npy"),
                "--out",
                str(tmp_path / "npy"),
                "--quiet",
                "--las",
            ]
        )
        == 0
    )
    las = laspy.read(str(tmp_path / "npy" / "points.las"))
    # 0.1 mm steps
    assert np.abs(np.column_stack([las.x, las.y, las.z]) - points).max() <= 0.5e-4 + 1e-9


def test_cli_las_without_out_is_refused(files, capsys):
    assert main(["analyze", str(files[0] / "reference.npy"), "--las"]) == 2
    assert capsys.readouterr().err.strip() == (
        "curvskel: error: --las needs --out DIR (points.las is written beside the results)"
    )
