"""``points.las`` / ``points.laz`` of an untiled run: a copy of the LAS/LAZ input with the result added.

The input is written here with laspy at UTM offsets (x ~ 512 000 m, y ~ 4 321 000 m, 0.1 mm
scale) with a WKT CRS record, a point format with scan angle, user data, point source id and
GPS time, colour, and two extra-bytes dimensions of its own. The result file must have the
input's version, point format, scales, offsets and VLRs (and EVLRs), every input dimension as
the file holds it, and the result dimensions equal to the analysis' arrays.
"""

from __future__ import annotations

import numpy as np
import pytest

from curvskel import analyze
from curvskel.io import read_cloud
from curvskel.io._lasout import LAS_RESULT_DIMENSIONS, NotTheInput, copy_las
from curvskel.io.output import write_results
from curvskel.simulate import Bump, dented_sheet

laspy = pytest.importorskip("laspy")
from laspy.vlrs.vlrlist import VLRList  # noqa: E402

RESULT_DIMS = tuple(LAS_RESULT_DIMENSIONS)
WKT = (
    'PROJCS["ETRS89 / UTM zone 32N",GEOGCS["ETRS89",DATUM["European_Terrestrial_Reference_System_1989",'
    'SPHEROID["GRS 1980",6378137,298.257222101]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],'
    'PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",9],'
    'PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],'
    'UNIT["metre",1],AUTHORITY["EPSG","25832"]]'
)


def _sheet():
    scene = dented_sheet(
        [Bump((-0.04, 0.0), -0.010, (0.012, 0.012)), Bump((0.04, 0.0), 0.008, (0.012, 0.012))],
        size=(0.18, 0.12),
        rng=3,
        offset=(512_345.0, 4_321_987.0, 123.0),
    )
    return scene.cloud.points


def _write(path, points, *, point_format, version, evlr=False):
    n = len(points)
    rng = np.random.default_rng(1)
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = [1e-4] * 3
    header.offsets = [512_000.0, 4_321_000.0, 0.0]
    header.add_extra_dims(
        [
            laspy.ExtraBytesParams(name="range", type=np.float32, description="sensor range"),
            laspy.ExtraBytesParams(name="reflectance", type=np.uint16),
        ]
    )
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(WKT))
    header.vlrs.append(
        laspy.VLR(
            user_id="curvskel_test", record_id=42, description="opaque", record_data=b"\x01\x02"
        )
    )
    if evlr:
        header.evlrs = VLRList(
            [
                laspy.VLR(
                    user_id="curvskel_test",
                    record_id=7,
                    description="an EVLR",
                    record_data=b"evlr payload",
                )
            ]
        )
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.T
    las.intensity = rng.integers(0, 65535, n)
    las.classification = rng.integers(0, 20, n)
    las.point_source_id = rng.integers(0, 500, n)
    las.user_data = rng.integers(0, 255, n)
    las.gps_time = 1e8 + np.arange(n) * 1e-4
    if point_format >= 6:
        las.scan_angle = rng.integers(-15000, 15000, n)
    else:
        las.scan_angle_rank = rng.integers(-90, 90, n)
    las.red, las.green, las.blue = (rng.integers(0, 65535, n) for _ in range(3))
    las.range = rng.random(n).astype(np.float32)
    las.reflectance = rng.integers(0, 65535, n)
    las.write(path)
    return path


@pytest.fixture(
    scope="module",
    params=[("laz", 3, "1.2"), ("las", 7, "1.4")],
    ids=["laz-1.2-pf3", "las-1.4-pf7"],
)
def survey(request, tmp_path_factory):
    ext, point_format, version = request.param
    folder = tmp_path_factory.mktemp("copy")
    path = _write(
        folder / f"sheet.{ext}",
        _sheet(),
        point_format=point_format,
        version=version,
        evlr=version == "1.4",
    )
    cloud = read_cloud(path)
    result = analyze(cloud)
    assert result.n_deformations == 2
    write_results(result, folder / "out", las=True, ply=False)
    return path, result, folder / "out" / f"points.{ext}"


def _vlrs(header):
    # The extra-bytes record changes: the result is added to it
    return [
        (v.user_id, v.record_id, bytes(v.record_data_bytes()))
        for v in header.vlrs
        if v.user_id != "LASF_Spec"
    ]


def test_every_input_dimension_vlr_and_the_point_format_are_kept(survey):
    path, _, out = survey
    src, got = laspy.read(path), laspy.read(out)
    assert got.header.point_format.id == src.header.point_format.id
    assert got.header.version == src.header.version
    assert got.header.are_points_compressed == src.header.are_points_compressed
    assert np.array_equal(got.header.scales, src.header.scales)
    assert np.array_equal(got.header.offsets, src.header.offsets)
    assert len(got.points) == len(src.points)
    names = list(src.point_format.dimension_names)
    assert list(got.point_format.dimension_names) == [*names, *RESULT_DIMS]
    for name in (
        names
    ):  # X Y Z, the flags, scan angle, point source, user data, GPS time, colour, own extras
        a, b = np.asarray(src[name]), np.asarray(got[name])
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert {"range", "reflectance", "point_source_id", "user_data", "gps_time"} <= set(names)
    # The WKT CRS and the opaque record, byte for byte
    assert _vlrs(got.header) == _vlrs(src.header)
    assert len(src.header.evlrs or []) == (1 if src.header.version.minor >= 4 else 0)
    assert [(v.user_id, v.record_id, bytes(v.record_data)) for v in got.header.evlrs or []] == [
        (v.user_id, v.record_id, bytes(v.record_data)) for v in src.header.evlrs or []
    ]


def test_the_result_dimensions_are_the_analysis(survey):
    _, result, out = survey
    got = laspy.read(out)
    assert got["deformation"].dtype == np.int32 and np.array_equal(
        got["deformation"], result.region
    )
    assert np.array_equal(got["curvature"], result.curvature.curvature, equal_nan=True)
    assert got["boundary"].dtype == np.uint8 and np.array_equal(
        got["boundary"].astype(bool), result.boundary
    )
    assert np.array_equal(got["height"], result.height)
    assert set(np.unique(got["deformation"])) == {-1, 0, 1}


def test_a_result_analysed_again_replaces_its_result_dimensions(survey, tmp_path):
    _, result, out = survey
    cloud = read_cloud(out)
    again = analyze(cloud)
    write_results(again, tmp_path / "again", las=True, ply=False)
    got = laspy.read(tmp_path / "again" / out.name)
    names = list(got.point_format.dimension_names)
    assert [n for n in names if n in RESULT_DIMS] == list(RESULT_DIMS)  # each once, the new values
    assert np.array_equal(got["deformation"], again.region)
    assert np.array_equal(got["range"], laspy.read(out)["range"])


def test_a_changed_input_gets_a_new_file_of_what_was_analysed(survey, tmp_path):
    """The input rewritten (same count, points moved) after it was read: the copy refuses it and
    a plain LAS 1.4 file of the analysed cloud is written, with the right coordinates."""
    path, _, _ = survey
    moved = tmp_path / path.name
    pts = _sheet()
    _write(moved, pts, point_format=3, version="1.2")
    cloud = read_cloud(moved)
    result = analyze(cloud)
    _write(moved, pts + [0.0, 0.0, 0.25], point_format=3, version="1.2")
    with pytest.raises(NotTheInput):
        copy_las(
            moved,
            tmp_path / "x.las",
            {"deformation": np.int32},
            [{"deformation": result.region}],
            points=cloud.points,
        )
    assert not (tmp_path / "x.las").exists()
    write_results(result, tmp_path / "out", las=True, ply=False)
    got = laspy.read(tmp_path / "out" / f"points{moved.suffix}")
    assert got.header.point_format.id == 7 and got.header.version.minor == 4  # colour: format 7
    assert np.abs(np.column_stack([got.x, got.y, got.z]) - cloud.points).max() <= 0.5e-4 + 1e-9
    assert np.array_equal(got["deformation"], result.region)
    # What the cloud did not hold is not invented
    assert "range" not in got.point_format.dimension_names


def test_copy_takes_the_values_in_any_chunks(survey, tmp_path):
    """The values stream in chunks that do not match the input's reads."""
    path, result, out = survey
    n = len(result.region)
    cuts = [0, 1, 700, 701, 2500, n]
    chunks = ({"deformation": result.region[a:b]} for a, b in zip(cuts[:-1], cuts[1:], strict=True))
    copy_las(path, tmp_path / out.name, {"deformation": np.int32}, chunks, chunk_points=999)
    got = laspy.read(tmp_path / out.name)
    assert np.array_equal(got["deformation"], result.region)
    assert np.array_equal(got.X, laspy.read(path).X)
    short = ({"deformation": result.region[: n - 3]},)
    with pytest.raises(NotTheInput):
        copy_las(path, tmp_path / "short.las", {"deformation": np.int32}, short)
    assert not (tmp_path / "short.las").exists()
