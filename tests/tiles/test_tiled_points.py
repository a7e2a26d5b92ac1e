"""The per-point output of a tiled run equals the untiled run's, point for point (issue 32).

The survey: the sheet of ``test_tiled`` (36 421 points, four deformations,
one wider than a 15 cm tile, one on a tile border) written as a LAZ file at
UTM offsets (x ~ 500 000 m, y ~ 4 000 000 m, 0.1 mm scale) in point format 3
with intensity, classification, GPS time, colour, point source and an
extra-bytes dimension of its own. The reference is the untiled analysis of
the points ``read_cloud`` reads from it with the same plan, written by the
untiled writers (``points.npz`` and ``write_las_result``). The tiled run's
``points.npz`` must hold the same arrays, bit for bit (the deformation ids
mapped through the critical points: a tiled run numbers deformations tile
by tile), and its ``points.laz`` the same result dimensions with the same
dtypes, every input dimension as the input holds it, and the input's VLRs.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from curvskel import analyze
from curvskel.core.plan import survey_plan
from curvskel.simulate import Bump, dented_sheet
from curvskel.tiles import _cut, _points, analyze_tiled

laspy = pytest.importorskip("laspy")

TILE = 0.15
OFFSET = np.array([500_000.0, 4_000_000.0, 100.0])
RESULT_DIMS = ("deformation", "curvature", "boundary", "height")
#: The survey's CRS, as a LAS 1.4 writer puts it in its WKT record.
WKT = (
    'PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,'
    'AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433],'
    'AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],'
    'PARAMETER["central_meridian",15],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],'
    'PARAMETER["false_northing",0],UNIT["metre",1],AUTHORITY["EPSG","32633"]]'
)


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    bumps = [
        Bump((-0.22, 0.07), -0.006, (0.01, 0.01)),
        Bump((0.0, -0.04), -0.007, (0.012, 0.012)),
        Bump((-0.075, 0.1), 0.005, (0.011, 0.009)),
        Bump((0.27, 0.0), -0.015, (0.04, 0.04)),
    ]
    pts = dented_sheet(bumps, size=(0.9, 0.36), spacing=0.003, rng=5).cloud.points + OFFSET
    n = len(pts)
    rng = np.random.default_rng(0)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = [1e-4] * 3
    header.offsets = [500_000.0, 4_000_000.0, 0.0]
    header.add_extra_dim(laspy.ExtraBytesParams(name="range", type=np.float32))
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(WKT))
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts.T
    las.intensity = rng.integers(0, 65535, n)
    las.classification = rng.integers(0, 10, n)
    las.gps_time = np.arange(n) * 1e-3
    las.red, las.green, las.blue = (rng.integers(0, 65535, n) for _ in range(3))
    las.point_source_id = np.full(n, 7, dtype=np.uint16)
    las.range = rng.random(n).astype(np.float32)
    path = tmp_path_factory.mktemp("survey") / "survey.laz"
    las.write(path)
    return path


@pytest.fixture(scope="module")
def untiled(survey, tmp_path_factory):
    from curvskel.io import read_cloud
    from curvskel.io.output import write_result_files

    cloud = read_cloud(survey)
    plan = survey_plan(cloud.points)
    result = analyze(cloud, plan=plan)
    folder = tmp_path_factory.mktemp("untiled")
    write_result_files(result, folder, las=True, ply=False, outlines=True)
    return plan, result, folder


def _ids(untiled_result, tiled):
    """Untiled deformation id -> tiled id, through the critical points (and -1 -> -1)."""
    tiled_ids = {d["critical_point"]["index"]: d["id"] for d in tiled.deformations}
    mapping = {int(d.id): tiled_ids[int(d.region.critical)] for d in untiled_result.deformations}
    assert len(mapping) == len(tiled.deformations) == untiled_result.n_deformations
    return np.vectorize({**mapping, -1: -1}.get, otypes=[np.int32])


def _same_per_point(folder, survey, untiled, tiled):
    plan, result, ref = untiled
    to_tiled = _ids(result, tiled)
    with np.load(ref / "points.npz") as a, np.load(folder / "points.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            x, y = a[name], b[name]
            assert x.dtype == y.dtype and x.shape == y.shape, name
            if name == "region":
                x = to_tiled(x)
            assert np.array_equal(x, y, equal_nan=True), name
        assert (b["region"] >= 0).sum() > 500 and b["boundary"].sum() > 50  # the dents are in it
    src, want, got = (
        laspy.read(survey),
        laspy.read(ref / "points.laz"),
        laspy.read(folder / "points.laz"),
    )
    for las in (
        want,
        got,
    ):  # the untiled and the tiled file: a copy of the input with the result added
        assert las.header.point_format.id == src.header.point_format.id
        assert las.header.version == src.header.version
        assert np.array_equal(las.header.scales, src.header.scales)
        assert np.array_equal(las.header.offsets, src.header.offsets)
        assert list(las.point_format.dimension_names) == [
            *src.point_format.dimension_names,
            *RESULT_DIMS,
        ]
        for (
            name
        ) in src.point_format.dimension_names:  # every input dimension, as the input holds it
            assert np.array_equal(np.asarray(las[name]), np.asarray(src[name])), name
        assert [
            (v.user_id, v.record_id) for v in las.header.vlrs if v.user_id == "LASF_Projection"
        ] == [(v.user_id, v.record_id) for v in src.header.vlrs if v.user_id == "LASF_Projection"]
    for name in RESULT_DIMS:
        x, y = np.asarray(want[name]), np.asarray(got[name])
        assert x.dtype == y.dtype, name
        assert np.array_equal(to_tiled(x) if name == "deformation" else x, y, equal_nan=True), name
    doc = json.loads((folder / "analysis.json").read_text())
    assert sorted(doc["parameters"]["outputs"]) == [
        "deformations.geojson",
        "deformations.prj",
        "outlines.csv",
        "points.laz",
        "points.npz",
    ]
    _same_outlines(folder, ref, to_tiled)


def _same_outlines(folder, ref, to_tiled):
    """One deformations.geojson for the survey: the untiled one's outlines, in the survey's
    coordinates, with the header's CRS as the legacy crs member and a .prj beside it."""
    want = json.loads((ref / "deformations.geojson").read_text())
    got = json.loads((folder / "deformations.geojson").read_text())
    assert got["crs"] == {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32633"}}
    assert (folder / "deformations.prj").read_text() == WKT
    assert len(got["features"]) == len(want["features"])
    by_id = {f["id"]: f for f in got["features"]}
    for f in want["features"]:
        g = by_id[int(to_tiled(np.array([f["id"]]))[0])]
        assert g["geometry"]["type"] == f["geometry"]["type"]
        a = np.concatenate(
            [np.asarray(r, dtype=float).reshape(-1, 3) for r in _rings(f["geometry"])]
        )
        b = np.concatenate(
            [np.asarray(r, dtype=float).reshape(-1, 3) for r in _rings(g["geometry"])]
        )
        assert a.shape == b.shape and np.allclose(a, b, rtol=0, atol=1e-9)
        # Survey coordinates, not reprojected
        assert a[:, 0].min() > 499_999 and a[:, 1].min() > 3_999_999
        for key in ("depth", "area", "outline_area", "volume", "n_points"):
            assert g["properties"][key] == pytest.approx(f["properties"][key], rel=1e-9, abs=0), key
    a, b = _csv(ref / "outlines.csv"), _csv(folder / "outlines.csv")
    assert a[0] == b[0]  # the same columns, with units
    a_rows = sorted((int(to_tiled(np.array([int(r[0])]))[0]), *r[1:4]) for r in a[1:])
    assert a_rows == sorted(tuple(r[:4]) for r in b[1:])
    xyz = {tuple(r[:4]): np.array(r[4:], dtype=float) for r in b[1:]}
    for r in a[1:]:
        key = (int(to_tiled(np.array([int(r[0])]))[0]), *r[1:4])
        assert np.allclose(np.array(r[4:], dtype=float), xyz[key], rtol=0, atol=1e-9)


def _csv(path):
    import csv

    rows = list(csv.reader(path.open()))
    return [rows[0]] + [[int(r[0]), *r[1:4], *r[4:]] for r in rows[1:]]


def _rings(geometry):
    polys = [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
    return [ring for poly in polys for ring in poly]


def test_per_point_in_process_equals_untiled(survey, untiled, tmp_path, monkeypatch):
    """Several chunks in every pass: the cut, the assembly's buckets and the LAS reads differ."""
    monkeypatch.setattr(_cut, "CUT_CHUNK_POINTS", 10_000)
    monkeypatch.setattr(_points, "ASSEMBLE_CHUNK_POINTS", 7_000)
    monkeypatch.setattr(_points, "READ_CHUNK_POINTS", 4_999)
    res = analyze_tiled(survey, TILE, plan=untiled[0], out=tmp_path / "t", npz=True)
    assert any(t["grown"] > 0 for t in res.tiles)  # the wide dent grew a window
    _same_per_point(tmp_path / "t", survey, untiled, res)
    assert not list((tmp_path / "t" / "tiles").glob("assemble"))  # the buckets are gone


def test_per_point_on_two_workers_equals_untiled(survey, untiled, dask_client, tmp_path):
    res = analyze_tiled(
        survey, TILE, plan=untiled[0], client=dask_client, out=tmp_path / "w", npz=True
    )
    _same_per_point(tmp_path / "w", survey, untiled, res)


def test_per_point_after_a_resume(survey, untiled, tmp_path):
    out = tmp_path / "r"

    def stop(done, total):
        if done == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        analyze_tiled(survey, TILE, plan=untiled[0], out=out, progress=stop, npz=True)
    assert not (out / "points.npz").exists() and not (out / "points.laz").exists()
    res = analyze_tiled(survey, TILE, plan=untiled[0], out=out, resume=True, npz=True)
    assert res.n_reused == 5
    _same_per_point(out, survey, untiled, res)


def test_per_point_of_an_array_survey(tmp_path):
    """A cloud in memory: ``points.npz`` only, equal to the untiled one's."""
    from curvskel.io.output import write_result_files

    pts = dented_sheet(
        [Bump((0.05, 0.0), -0.006, (0.01, 0.01)), Bump((0.15, 0.05), -0.005, (0.012, 0.012))],
        size=(0.45, 0.3),
        spacing=0.003,
        rng=2,
    ).cloud.points
    plan = survey_plan(pts)
    result = analyze(pts, plan=plan)
    (tmp_path / "u").mkdir()
    write_result_files(result, tmp_path / "u", ply=False)
    res = analyze_tiled(pts, TILE, plan=plan, out=tmp_path / "t")
    assert sorted(res.parameters["outputs"]) == [
        "deformations.geojson",
        "outlines.csv",
        "points.npz",
    ]
    # No CRS known
    assert "crs" not in json.loads((tmp_path / "t" / "deformations.geojson").read_text())
    to_tiled = _ids(result, res)
    with np.load(tmp_path / "u" / "points.npz") as a, np.load(tmp_path / "t" / "points.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            x = to_tiled(a[name]) if name == "region" else a[name]
            assert a[name].dtype == b[name].dtype and np.array_equal(x, b[name], equal_nan=True), (
                name
            )


def test_cli_writes_the_per_point_files(survey, tmp_path):
    from click.testing import CliRunner

    from curvskel.cli import cli

    run = CliRunner().invoke(
        cli, ["analyze", str(survey), "--tile", str(TILE), "--report", "--out", str(tmp_path / "o")]
    )
    assert run.exit_code == 0, run.output
    assert "points.laz" in run.output and (tmp_path / "o" / "points.laz").exists()
    got = laspy.read(tmp_path / "o" / "points.laz")
    assert len(got.points) == laspy.open(survey).header.point_count
    doc = json.loads((tmp_path / "o" / "analysis.json").read_text())
    ids = np.asarray(got["deformation"])
    assert sorted(set(ids[ids >= 0].tolist())) == [d["id"] for d in doc["deformations"]]
    html = (tmp_path / "o" / "report.html").read_text()
    assert f"{len(doc['deformations'])} deformations found" in html and "survey report" in html
    _every_deformation_in_survey_coordinates(tmp_path / "o", doc, ids, html)
    assert not (tmp_path / "o" / "points.npz").exists()  # LAS input: points.npz only on request
    run = CliRunner().invoke(
        cli,
        [
            "analyze",
            str(survey),
            "--tile",
            str(TILE),
            "--npz",
            "--resume",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert run.exit_code == 0, run.output
    assert "0 analysed" in run.output  # every tile kept: only the assembly ran again
    with np.load(tmp_path / "o" / "points.npz") as z:
        assert np.array_equal(z["region"], ids) and len(z["points"]) == len(ids)
    assert (
        zipfile.ZipFile(tmp_path / "o" / "points.npz").getinfo("region.npy").compress_type
        == zipfile.ZIP_STORED
    )
    run = CliRunner().invoke(
        cli, ["analyze", str(survey), "--tile", str(TILE), "--no-las", "--out", str(tmp_path / "n")]
    )
    assert run.exit_code == 0, run.output
    assert not (tmp_path / "n" / "points.laz").exists() and (tmp_path / "n" / "points.npz").exists()


def _inside(xy, ring) -> bool:
    """Ray casting: ``xy`` inside the closed ``ring`` (x, y[, z] vertices)."""
    r = np.asarray(ring, dtype=float)[:, :2]
    x0, y0 = r[:-1].T
    x1, y1 = r[1:].T
    cross = (y0 > xy[1]) != (y1 > xy[1])
    at = x0 + (xy[1] - y0) * (x1 - x0) / np.where(cross, y1 - y0, 1.0)
    return bool(np.count_nonzero(cross & (at > xy[0])) % 2)


def _every_deformation_in_survey_coordinates(folder, doc, labels, html):
    """``deformations.geojson`` and ``report.html`` of a tiled run (its own plan) against its
    ``analysis.json`` and ``points.laz``: every deformation once, each outline around its
    critical point in the survey's UTM coordinates, each report row with its kind and points."""
    import re

    found = {d["id"]: d for d in doc["deformations"]}
    # From several tiles
    assert len(found) == 4 and any(d["tile"] != found[0]["tile"] for d in found.values())
    geo = json.loads((folder / "deformations.geojson").read_text())
    assert geo["crs"]["properties"]["name"] == "urn:ogc:def:crs:EPSG::32633"
    assert sorted(f["id"] for f in geo["features"]) == sorted(found)
    for f in geo["features"]:
        d = found[f["id"]]
        xyz = d["critical_point"]["xyz"]
        assert xyz[0] > 499_999 and xyz[1] > 3_999_999  # survey coordinates
        polys = (
            [f["geometry"]["coordinates"]]
            if f["geometry"]["type"] == "Polygon"
            else f["geometry"]["coordinates"]
        )
        assert any(_inside(xyz[:2], poly[0]) for poly in polys), f["id"]
        assert f["properties"]["depth"] == pytest.approx(d["depth"]["value"], rel=1e-12)
        assert f["properties"]["n_points"] == d["n_points"]
    table = next(
        t for t in re.findall(r"<table>.*?</table>", html, flags=re.S) if "<th>kind</th>" in t
    )
    rows = [
        re.findall(r"<td[^>]*>(.*?)</td>", r)
        for r in re.findall(r"<tr>(.*?)</tr>", table.split("<tbody>")[1])
    ]
    assert sorted(int(r[0]) for r in rows) == sorted(found)
    for r in rows:
        d = found[int(r[0])]
        assert r[1] == d["kind"]
        # Its points, every one of them shown
        assert int(r[5]) == int(np.count_nonzero(labels == d["id"]))


def test_crs_from_geotiff_keys(tmp_path):
    """A LAS 1.2 header's GeoTIFF keys: the projected EPSG code (before the datum's), as the
    GeoJSON's legacy crs member; no .prj without WKT (nor pyproj to write it)."""
    from laspy.vlrs.geotiff import GeoKeyEntryStruct
    from laspy.vlrs.known import GeoKeyDirectoryVlr

    from curvskel.io._crs import geojson_crs, las_crs, prj_text

    header = laspy.LasHeader(point_format=1, version="1.2")
    vlr = GeoKeyDirectoryVlr()
    vlr.geo_keys_header.key_directory_version, vlr.geo_keys_header.number_of_keys = 1, 2
    vlr.geo_keys = []
    for kid, value in ((2048, 4326), (3072, 25832)):
        key = GeoKeyEntryStruct()
        key.id, key.tiff_tag_location, key.count, key.value_offset = kid, 0, 1, value
        vlr.geo_keys.append(key)
    header.vlrs.append(vlr)
    las = laspy.LasData(header)
    las.x, las.y, las.z = np.zeros(3), np.zeros(3), np.zeros(3)
    las.write(tmp_path / "k.las")
    crs = las_crs(tmp_path / "k.las")
    assert crs == {"wkt": None, "epsg": 25832}
    assert geojson_crs(crs)["properties"]["name"] == "urn:ogc:def:crs:EPSG::25832"
    try:
        import pyproj  # noqa: F401
    except ImportError:
        assert prj_text(crs) is None
    plain = laspy.LasData(laspy.LasHeader(point_format=1, version="1.2"))
    plain.x, plain.y, plain.z = np.zeros(3), np.zeros(3), np.zeros(3)
    plain.write(tmp_path / "p.las")
    assert las_crs(tmp_path / "p.las") is None and geojson_crs(None) is None
