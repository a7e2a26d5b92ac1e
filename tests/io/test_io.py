"""Tests of curvskel.io against independent readers (pypcd4, plyfile, numpy) and the data tables."""

from __future__ import annotations

import json
import struct
import warnings

import lzf
import numpy as np
import plyfile
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from PIL import Image

import curvskel.io as cio
from curvskel.errors import CloudFormatError, IntrinsicsError, OutputError
from curvskel.io import (
    Intrinsics,
    read_cloud,
    read_depth_image,
    read_intrinsics,
    read_npy,
    read_pcd,
    read_ply,
    read_xyz,
    write_ply,
)

pypcd4 = pytest.importorskip("pypcd4")

GRABBER = "pcl_test/grabber_sequences/frame_20121214T142255.814212"

# (file, (H, W) or None, N, NaN points) from the SOURCE.md tables of /work/shared/data.
PCD_TABLE = [
    ("pcl_test/table_scene_mug_stereo_textured.pcd", (480, 640), 307200, 97920),
    ("pcl_test/milk_cartoon_all_small_clorox.pcd", (480, 640), 307200, 65793),
    (GRABBER + ".pcd", (480, 640), 307200, 35625),
    ("pcl_test/bun0.pcd", None, 397, 0),
    ("pcl_test/sac_plane_test.pcd", None, 3283, 0),
    ("pcl_data_tutorials/region_growing_rgb_tutorial.pcd", (480, 640), 307200, 47353),
    ("pcl_data_tutorials/capture0001.pcd", (480, 640), 307200, 57553),
    ("pcl_data_mosd/test0.pcd", (480, 640), 307200, 118002),
    ("pcl_data_mosd/test9.pcd", (480, 640), 307200, 107601),
    ("pcl_data_mosd/test16.pcd", (480, 640), 307200, 119425),
    ("pcl_data_mosd/learn3.pcd", (480, 640), 307200, 101061),
]
# mOSD label histograms from pcl_data_mosd/SOURCE.md.
MOSD_LABELS = {
    "test0": {0: 118002, 1: 162732, 20: 16630, 30: 9836},
    "test16": {0: 119425, 1: 152513, 20: 17450, 30: 5617, 40: 12195},
}


def real(shared_data, rel):
    path = shared_data / rel
    if not path.is_file():
        pytest.skip(f"{path} not available")
    return path


def pcd_bytes(
    fields,
    sizes,
    types,
    counts,
    width,
    height,
    data_kind,
    body,
    *,
    version="0.7",
    viewpoint="0 0 0 1 0 0 0",
):
    """A PCD file assembled by hand (independent of the reader under test)."""
    lines = [
        f"# .PCD v{version} - Point Cloud Data file format",
        f"VERSION {version}",
        "FIELDS " + " ".join(fields),
        "SIZE " + " ".join(map(str, sizes)),
        "TYPE " + " ".join(types),
        "COUNT " + " ".join(map(str, counts)),
        f"WIDTH {width}",
        f"HEIGHT {height}",
    ]
    if viewpoint is not None:
        lines.append(f"VIEWPOINT {viewpoint}")
    lines += [f"POINTS {width * height}", f"DATA {data_kind}"]
    return ("\n".join(lines) + "\n").encode() + body


# --- public API --------------------------------------------------------------------------


def test_all_lists_public_api():
    # The commit protocol every writer uses
    assert sorted(cio.__all__) == sorted(
        [
            "Intrinsics",
            "as_cloud",
            "from_depth",
            "point_budget",
            "read_cloud",
            "read_depth_image",
            "read_intrinsics",
            "read_npy",
            "read_e57",
            "read_las",
            "read_pcd",
            "read_ply",
            "read_xyz",
            "write_las",
            "write_ply",
            "StagedResult",
            "FolderLock",
            "recover",
            "replaced_inputs",
            "wants_las",
            "is_recording",
        ]
    )
    for name in cio.__all__:
        assert getattr(cio, name).__doc__


# --- real PCD files vs pypcd4 and the tables ---------------------------------------------


@pytest.mark.parametrize(("rel", "shape", "n", "n_nan"), PCD_TABLE)
def test_real_pcd_matches_pypcd4_and_table(shared_data, rel, shape, n, n_nan):
    path = real(shared_data, rel)
    cloud = read_pcd(path)
    ref = pypcd4.PointCloud.from_path(path).pc_data
    xyz = np.column_stack([ref[a] for a in "xyz"]).astype(np.float64)
    ref_nan = ~np.isfinite(xyz).all(axis=1)
    assert cloud.shape == shape
    assert int(ref_nan.sum()) == n_nan
    assert cloud.source == str(path)
    if shape is None:
        assert cloud.n_points == n - n_nan and cloud.valid.all()
        np.testing.assert_array_equal(cloud.points, xyz[~ref_nan])
    else:
        assert cloud.n_points == n and cloud.n_points - cloud.n_valid == n_nan
        np.testing.assert_array_equal(~cloud.valid, ref_nan)
        np.testing.assert_array_equal(cloud.points, np.where(ref_nan[:, None], np.nan, xyz))
        np.testing.assert_array_equal(cloud.viewpoint, [0.0, 0.0, 0.0])
    for name in ref.dtype.names:
        if name not in "xyz":
            np.testing.assert_array_equal(
                cloud.fields[name], ref[name][~ref_nan] if shape is None else ref[name]
            )
            assert cloud.fields[name].dtype == ref[name].dtype


def test_packed_colour_unpacked_like_pypcd4(shared_data):
    for rel, packed in [
        (GRABBER + ".pcd", "rgba"),
        ("pcl_data_tutorials/region_growing_rgb_tutorial.pcd", "rgb"),
    ]:
        cloud = read_pcd(real(shared_data, rel))
        rgb = pypcd4.PointCloud.decode_rgb(cloud.fields[packed])  # (N, 3) uint8
        for i, channel in enumerate(("red", "green", "blue")):
            assert cloud.fields[channel].dtype == np.uint8
            np.testing.assert_array_equal(cloud.fields[channel], rgb[:, i])


@pytest.mark.parametrize("name", sorted(MOSD_LABELS))
def test_mosd_label_histogram(shared_data, name):
    cloud = read_pcd(real(shared_data, f"pcl_data_mosd/{name}.pcd"))
    labels, counts = np.unique(cloud.fields["label"], return_counts=True)
    assert dict(zip(labels.tolist(), counts.tolist(), strict=True)) == MOSD_LABELS[name]
    # label 0 marks exactly the NaN points (mOSD README)
    np.testing.assert_array_equal(cloud.fields["label"] == 0, ~cloud.valid)


def test_version_05_bunny_equals_bun0(shared_data):
    old = read_pcd(real(shared_data, "pcl_test/bunny.pcd"))
    new = read_pcd(real(shared_data, "pcl_test/bun0.pcd"))
    assert old.n_points == 397 and old.fields == {}
    assert old.viewpoint is None  # no VIEWPOINT line in a .5 header
    np.testing.assert_allclose(old.points, new.points, rtol=0, atol=5e-7)


# --- PCD round trips -----------------------------------------------------------------------


def _pypcd4_cloud(records, width, height):
    meta = pypcd4.pypcd4.MetaData(
        fields=records.dtype.names,
        size=[records.dtype[n].itemsize for n in records.dtype.names],
        type=[{"f": "F", "i": "I", "u": "U"}[records.dtype[n].kind] for n in records.dtype.names],
        count=[1] * len(records.dtype.names),
        points=len(records),
        width=width,
        height=height,
    )
    return pypcd4.PointCloud(meta, records)


def _records(n, rng, nan_rows=()):
    rec = np.zeros(
        n,
        dtype=[
            ("x", "f4"),
            ("y", "f4"),
            ("z", "f8"),
            ("intensity", "f4"),
            ("label", "u4"),
            ("ring", "u1"),
            ("t", "i2"),
        ],
    )
    xyz = rng.normal(size=(n, 3))
    xyz[list(nan_rows)] = np.nan
    rec["x"], rec["y"], rec["z"] = xyz.T
    rec["intensity"] = rng.random(n)
    rec["label"] = rng.integers(0, 2**32 - 1, n, dtype=np.uint32)
    rec["ring"] = rng.integers(0, 255, n)
    rec["t"] = rng.integers(-30000, 30000, n)
    return rec


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
@pytest.mark.parametrize("organized", [False, True])
def test_pcd_round_trip_with_pypcd4(tmp_path, encoding, organized):
    rng = np.random.default_rng(1)
    h, w = (6, 7) if organized else (1, 42)
    nan_rows = [3, 17] if organized else []
    rec = _records(h * w, rng, nan_rows)
    path = tmp_path / f"c_{encoding}.pcd"
    _pypcd4_cloud(rec, w, h).save(path, encoding=pypcd4.Encoding(encoding))
    cloud = read_pcd(path)
    # pypcd4 writes ascii with 10 decimals: compare with its own reading of the same file
    ref = pypcd4.PointCloud.from_path(path).pc_data if encoding == "ascii" else rec
    xyz = np.column_stack([ref[a].astype(np.float64) for a in "xyz"])
    assert cloud.shape == ((h, w) if organized else None)
    np.testing.assert_array_equal(cloud.points, xyz)
    np.testing.assert_array_equal(cloud.valid, ~np.isin(np.arange(h * w), nan_rows))
    for name in ("intensity", "label", "ring", "t"):
        assert cloud.fields[name].dtype == rec.dtype[name]
        np.testing.assert_array_equal(cloud.fields[name], ref[name])


def test_pcd_count_and_padding_all_encodings(tmp_path):
    # fields x y z, a 3-float "normal" (COUNT 3), 2 padding bytes "_", an int8 label
    n = 5
    rng = np.random.default_rng(2)
    xyz = rng.normal(size=(n, 3)).astype(np.float32)
    normal = rng.normal(size=(n, 3)).astype(np.float32)
    label = np.arange(n, dtype=np.int8) - 2
    fields, sizes, types, counts = (
        ["x", "y", "z", "normal", "_", "label"],
        [4, 4, 4, 4, 1, 1],
        ["F", "F", "F", "F", "U", "I"],
        [1, 1, 1, 3, 2, 1],
    )
    rec = np.zeros(
        n,
        dtype=[
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("normal", "<f4", 3),
            ("pad", "u1", 2),
            ("label", "i1"),
        ],
    )
    rec["x"], rec["y"], rec["z"] = xyz.T
    rec["normal"], rec["label"] = normal, label
    # column-major: all of field 1, then all of field 2 ...
    column_major = b"".join(np.ascontiguousarray(rec[name]).tobytes() for name in rec.dtype.names)
    comp = lzf.compress(column_major)
    ascii_body = (
        "\n".join(
            " ".join([repr(float(v)) for v in (*xyz[i], *normal[i])] + ["0", "0", str(label[i])])
            for i in range(n)
        ).encode()
        + b"\n"
    )
    bodies = {
        "binary": rec.tobytes(),
        "binary_compressed": struct.pack("<II", len(comp), len(column_major)) + comp,
        "ascii": ascii_body,
    }
    for kind, body in bodies.items():
        path = tmp_path / f"pad_{kind}.pcd"
        path.write_bytes(pcd_bytes(fields, sizes, types, counts, n, 1, kind, body))
        cloud = read_pcd(path)
        np.testing.assert_array_equal(cloud.points, xyz.astype(np.float64))
        assert sorted(cloud.fields) == ["label", "normal"], kind
        assert cloud.fields["normal"].shape == (n, 3) and cloud.fields["label"].dtype == np.int8
        np.testing.assert_array_equal(cloud.fields["normal"], normal)
        np.testing.assert_array_equal(cloud.fields["label"], label)


def test_pcd_minimal_old_header_defaults(tmp_path):
    # VERSION .5 style: no SIZE/TYPE/COUNT/WIDTH/HEIGHT/VIEWPOINT -> F 4 1, HEIGHT 1, WIDTH=POINTS
    path = tmp_path / "old.pcd"
    path.write_text("VERSION .5\nCOLUMNS x y z\nPOINTS 2\nDATA ascii\n1 2 3\n4 5 6\n")
    cloud = read_pcd(path)
    np.testing.assert_array_equal(cloud.points, [[1, 2, 3], [4, 5, 6]])
    assert cloud.shape is None and cloud.viewpoint is None


def test_pcd_unstructured_nan_dropped_with_warning(tmp_path):
    body = b"1 2 3 7\nnan nan nan 8\n4 5 6 9\n"
    path = tmp_path / "nan.pcd"
    path.write_bytes(
        pcd_bytes(
            ["x", "y", "z", "label"],
            [4, 4, 4, 4],
            ["F", "F", "F", "U"],
            [1] * 4,
            3,
            1,
            "ascii",
            body,
            viewpoint="1 2 3 1 0 0 0",
        )
    )
    with pytest.warns(UserWarning, match="dropped 1 of 3 points"):
        cloud = read_pcd(path)
    np.testing.assert_array_equal(cloud.points, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(cloud.fields["label"], [7, 9])
    np.testing.assert_array_equal(cloud.viewpoint, [1, 2, 3])


def test_pcd_ascii_rgb_written_as_uint32_word(tmp_path):
    # PCL >= 1.8 writes a float "rgb" in ascii as the integer value of its bits
    word = np.array([0xFF102030, 0x00FFFFFF], dtype=np.uint32)
    body = f"1 2 3 {word[0]}\n4 5 6 {word[1]}\n".encode()
    path = tmp_path / "rgb.pcd"
    path.write_bytes(
        pcd_bytes(["x", "y", "z", "rgb"], [4] * 4, ["F"] * 4, [1] * 4, 2, 1, "ascii", body)
    )
    cloud = read_pcd(path)
    np.testing.assert_array_equal(cloud.fields["rgb"].view(np.uint32), word)
    np.testing.assert_array_equal(cloud.fields["red"], [0x10, 0xFF])
    np.testing.assert_array_equal(cloud.fields["green"], [0x20, 0xFF])
    np.testing.assert_array_equal(cloud.fields["blue"], [0x30, 0xFF])


# --- PLY -------------------------------------------------------------------------------------


def _vertex_array(n, rng, coord="f4"):
    v = np.zeros(
        n,
        dtype=[
            ("x", coord),
            ("y", coord),
            ("z", coord),
            ("nx", "f4"),
            ("ny", "f4"),
            ("nz", "f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("intensity", "f8"),
            ("label", "i4"),
        ],
    )
    for name in ("x", "y", "z", "nx", "ny", "nz", "intensity"):
        v[name] = rng.normal(size=n)
    for name in ("red", "green", "blue"):
        v[name] = rng.integers(0, 256, n)
    v["label"] = rng.integers(-5, 5, n)
    return v


@pytest.mark.parametrize("coord", ["f4", "f8"])
@pytest.mark.parametrize(("text", "byte_order"), [(True, "="), (False, "<"), (False, ">")])
def test_ply_round_trip_with_plyfile(tmp_path, coord, text, byte_order):
    rng = np.random.default_rng(3)
    v = _vertex_array(30, rng, coord)
    faces = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    path = tmp_path / "c.ply"
    plyfile.PlyData(
        [plyfile.PlyElement.describe(v, "vertex"), plyfile.PlyElement.describe(faces, "face")],
        text=text,
        byte_order=byte_order,
    ).write(str(path))
    cloud = read_ply(path)
    assert cloud.shape is None and cloud.n_points == 30
    np.testing.assert_array_equal(cloud.points, np.column_stack([v[a] for a in "xyz"]))
    assert set(cloud.fields) == set(v.dtype.names) - {"x", "y", "z"}
    for name in cloud.fields:
        assert cloud.fields[name].dtype == v.dtype[name]
        assert cloud.fields[name].dtype.isnative
        np.testing.assert_array_equal(cloud.fields[name], v[name])


def test_ply_unstructured_nonfinite_dropped(tmp_path):
    v = np.array(
        [(0, 0, 0, 1), (np.nan, 0, 0, 2), (1, np.inf, 0, 3), (1, 1, 1, 4)],
        dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("label", "u1")],
    )
    path = tmp_path / "nan.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex")]).write(str(path))
    with pytest.warns(UserWarning, match="dropped 2 of 4 points"):
        cloud = read_ply(path)
    np.testing.assert_array_equal(cloud.points, [[0, 0, 0], [1, 1, 1]])
    np.testing.assert_array_equal(cloud.fields["label"], [1, 4])


@pytest.fixture(scope="module")
def bunny_range(shared_data):
    path = real(shared_data, "stanford_bunny_range/bun000.ply")
    return path, read_ply(path)


def test_bun000_range_grid_is_organized(bunny_range):
    path, cloud = bunny_range
    # independent oracle: walk the ASCII file with plain numpy
    lines = path.read_text().splitlines()
    start = lines.index("end_header") + 1
    vertices = np.array([ln.split() for ln in lines[start : start + 40256]], dtype=np.float64)
    cells = lines[start + 40256 :]
    assert len(cells) == 400 * 512
    filled = [i for i, c in enumerate(cells) if c.split()[0] != "0"]
    index = [int(cells[i].split()[1]) for i in filled]
    assert cloud.shape == (400, 512)
    assert cloud.n_valid == 40256 == len(vertices)
    np.testing.assert_array_equal(np.flatnonzero(cloud.valid), filled)
    np.testing.assert_array_equal(cloud.points[filled], vertices[index].astype(np.float32))
    assert np.isnan(cloud.points[~cloud.valid]).all()
    # documented orientation: file row order kept; y grows with the row, x with the column
    rows, cols = np.divmod(np.flatnonzero(cloud.valid), 512)
    assert np.corrcoef(rows, cloud.points[cloud.valid, 1])[0, 1] > 0.99
    assert np.corrcoef(cols, cloud.points[cloud.valid, 0])[0, 1] > 0.99
    np.testing.assert_allclose(
        np.nanmin(cloud.points, axis=0), [-0.0948, 0.0357, -0.0587], atol=1e-4
    )


def test_real_gypsum_ply(shared_data):
    path = real(shared_data, "fan_pothole_gypsum_laserscan/model3_gt_model_1.ply")
    cloud = read_cloud(path, units="mm")
    ref = plyfile.PlyData.read(str(path))["vertex"].data
    assert cloud.units == "mm" and cloud.n_points == 162677
    np.testing.assert_array_equal(cloud.points, np.column_stack([ref[a] for a in "xyz"]))
    assert sorted(cloud.fields) == ["blue", "green", "red"]
    np.testing.assert_allclose(cloud.points.max(axis=0), [40.56, 31.32, 23.85], atol=0.01)


# --- write_ply ----------------------------------------------------------------------------


def test_write_ply_read_back_with_plyfile(tmp_path):
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(8, 3))
    pts[2] = np.nan
    fields = {
        "mask": rng.random(8) > 0.5,
        "label": np.arange(8, dtype=np.int32),
        "curvature": rng.random(8),
        "normals": rng.normal(size=(8, 3)),
        "uv": rng.random((8, 2)).astype(np.float32),
        "region": np.arange(8),
    }
    before = {k: v.copy() for k, v in fields.items()}
    pts_before = pts.copy()
    for binary in (True, False):
        path = write_ply(
            tmp_path / f"out_{binary}.ply",
            pts,
            fields,
            binary=binary,
            comments=["curvskel test", "second"],
        )
        ply = plyfile.PlyData.read(str(path))
        v = ply["vertex"].data
        assert ply.text is (not binary) and ply.comments == ["curvskel test", "second"]
        assert [p.name for p in ply["vertex"].properties] == [
            "x",
            "y",
            "z",
            "mask",
            "label",
            "curvature",
            "nx",
            "ny",
            "nz",
            "uv_0",
            "uv_1",
            "region",
        ]
        kinds = {p.name: p.val_dtype for p in ply["vertex"].properties}
        assert kinds["x"] == "f8" and kinds["mask"] == "u1" and kinds["label"] == "i4"
        assert kinds["curvature"] == "f8" and kinds["uv_0"] == "f4" and kinds["region"] == "i4"
        np.testing.assert_array_equal(np.column_stack([v[a] for a in "xyz"]), pts)  # NaN kept
        np.testing.assert_array_equal(v["mask"], fields["mask"].astype(np.uint8))
        np.testing.assert_array_equal(
            np.column_stack([v["nx"], v["ny"], v["nz"]]), fields["normals"]
        )
        np.testing.assert_array_equal(v["uv_1"], fields["uv"][:, 1])
        np.testing.assert_array_equal(v["region"], fields["region"])
    np.testing.assert_array_equal(pts, pts_before)
    for k, v in fields.items():
        np.testing.assert_array_equal(v, before[k])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out_False.ply", "out_True.ply"]


def test_write_ply_failure_leaves_previous_file(tmp_path, monkeypatch):
    target = tmp_path / "out.ply"
    target.write_bytes(b"previous")

    def broken(self, stream):
        stream.write(b"ply\nformat binary_little_endian 1.0\n")
        raise OSError("disk full")

    monkeypatch.setattr(plyfile.PlyData, "write", broken)
    with pytest.raises(OutputError, match="disk full"):
        write_ply(target, np.zeros((2, 3)))
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["out.ply"]


def test_write_ply_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\); got \(4, 2\)"):
        write_ply(tmp_path / "a.ply", np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"field 'c' must have shape \(4,\)"):
        write_ply(tmp_path / "a.ply", np.zeros((4, 3)), {"c": np.zeros(3)})
    with pytest.raises(ValueError, match="'x' twice"):
        write_ply(tmp_path / "a.ply", np.zeros((4, 3)), {"x": np.zeros(4)})
    with pytest.raises(TypeError, match="numbers or booleans"):
        write_ply(tmp_path / "a.ply", np.zeros((4, 3)), {"s": np.array(list("abcd"))})
    with pytest.raises(OutputError, match="does not exist"):
        write_ply(tmp_path / "missing" / "a.ply", np.zeros((4, 3)))
    assert list(tmp_path.iterdir()) == []


@given(
    pts=hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 20), st.just(3)),
        elements=st.floats(allow_nan=True, allow_infinity=False, width=64),
    )
)
def test_write_then_read_ply_is_identity_on_finite_rows(tmp_path_factory, pts):
    path = tmp_path_factory.mktemp("ply") / "p.ply"
    write_ply(path, pts, {"index": np.arange(len(pts), dtype=np.int32)})
    finite = np.isfinite(pts).all(axis=1)
    if not finite.any():
        with (
            pytest.raises(CloudFormatError, match="no points with finite"),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore")
            read_ply(path)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cloud = read_ply(path)
    np.testing.assert_array_equal(cloud.points, pts[finite])
    np.testing.assert_array_equal(cloud.fields["index"], np.flatnonzero(finite))


# --- text and numpy ------------------------------------------------------------------------


def test_xyz_whitespace_without_header(tmp_path):
    data = np.random.default_rng(5).normal(size=(10, 4))
    path = tmp_path / "a.xyz"
    np.savetxt(path, data, header="made by numpy")  # '# made by numpy' comment line
    cloud = read_cloud(path)
    np.testing.assert_allclose(cloud.points, data[:, :3], rtol=1e-15)
    np.testing.assert_allclose(cloud.fields["col3"], data[:, 3], rtol=1e-15)


def test_csv_header_names_pick_xyz_columns(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text(
        "# exported\nintensity, Z, x, y\n0.5, 3, 1, 2  # inline comment\n\n0.25, 6, 4, 5\n"
    )
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(cloud.fields["intensity"], [0.5, 0.25])
    assert sorted(cloud.fields) == ["intensity"]


def test_txt_with_commas_and_pts_count_line(tmp_path):
    txt = tmp_path / "a.txt"
    txt.write_text("1,2,3\n4,5,6\n")
    np.testing.assert_array_equal(read_cloud(txt).points, [[1, 2, 3], [4, 5, 6]])
    pts = tmp_path / "a.pts"
    pts.write_text("2\n1 2 3 -10 255 0 0\n4 5 6 -20 0 255 0\n")
    cloud = read_cloud(pts)
    np.testing.assert_array_equal(cloud.points, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(cloud.fields["intensity"], [-10, -20])
    np.testing.assert_array_equal(cloud.fields["green"], [0, 255])


def test_npy_unstructured_and_organized(tmp_path):
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(12, 3))
    np.save(tmp_path / "a.npy", pts)
    cloud = read_cloud(tmp_path / "a.npy")
    np.testing.assert_array_equal(cloud.points, pts)
    assert cloud.shape is None
    grid = rng.normal(size=(3, 4, 3)).astype(np.float32)
    grid[1, 2] = np.nan
    np.save(tmp_path / "g.npy", grid)
    cloud = read_cloud(tmp_path / "g.npy")
    assert cloud.shape == (3, 4) and cloud.n_valid == 11 and not cloud.valid[1 * 4 + 2]
    np.testing.assert_array_equal(cloud.grid, grid.astype(np.float64))


def test_npz_with_fields(tmp_path):
    rng = np.random.default_rng(7)
    grid = rng.normal(size=(2, 5, 3))
    label = np.arange(10).reshape(2, 5)
    colour = rng.integers(0, 255, (2, 5, 3)).astype(np.uint8)
    np.savez(tmp_path / "a.npz", points=grid, label=label, colour=colour, other=np.zeros(7))
    with pytest.warns(UserWarning, match="'other' of shape \\(7,\\)"):
        cloud = read_cloud(tmp_path / "a.npz")
    assert cloud.shape == (2, 5) and sorted(cloud.fields) == ["colour", "label"]
    np.testing.assert_array_equal(cloud.fields["label"], np.arange(10))
    np.testing.assert_array_equal(cloud.fields["colour"], colour.reshape(10, 3))
    np.savez(tmp_path / "single.npz", rng.normal(size=(4, 3)))
    assert read_cloud(tmp_path / "single.npz").n_points == 4
    np.savez(tmp_path / "two.npz", a=np.zeros((4, 3)), b=np.zeros((4, 3)))
    with pytest.raises(CloudFormatError, match="none is named 'points'"):
        read_cloud(tmp_path / "two.npz")


# --- depth images ------------------------------------------------------------------------


def test_depth_tiff_with_xml_equals_organized_pcd(shared_data):
    intr = read_intrinsics(real(shared_data, GRABBER + ".xml"))
    # PCL's z_multiplication_factor 0.001 m per unit is 1000 units per metre (Open3D's depth_scale)
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.depth_scale) == (525, 525, 320, 240, 1000)
    depth = read_cloud(real(shared_data, GRABBER + "_depth.tiff"), intrinsics=intr)
    pcd = read_pcd(real(shared_data, GRABBER + ".pcd"))
    assert depth.shape == pcd.shape == (480, 640)
    assert depth.n_points - depth.n_valid == 35625
    np.testing.assert_array_equal(depth.valid, pcd.valid)
    # PCL computed the PCD in float32: agreement to a few float32 ulps
    np.testing.assert_allclose(
        depth.points[depth.valid], pcd.points[pcd.valid], rtol=4e-7, atol=1e-9
    )
    np.testing.assert_array_equal(depth.viewpoint, [0, 0, 0])


def test_tum_png_with_open3d_json(shared_data):
    intr = read_intrinsics(
        real(shared_data, "open3d_tum_rgbd/camera_primesense.json"), depth_scale=5000
    )
    assert (intr.fx, intr.cx, intr.cy, intr.width, intr.height) == (525, 319.5, 239.5, 640, 480)
    cloud = read_cloud(real(shared_data, "open3d_tum_rgbd/TUM_depth.png"), intrinsics=intr)
    assert cloud.n_points == 307200 and cloud.n_points - cloud.n_valid == 58950
    np.testing.assert_allclose(np.nanmin(cloud.points, 0), [-5.50, -3.92, 1.464], atol=0.005)
    np.testing.assert_allclose(np.nanmax(cloud.points, 0), [4.14, 0.93, 9.331], atol=0.005)
    clipped = read_depth_image(
        real(shared_data, "open3d_tum_rgbd/TUM_depth.png"), intr, max_depth=4.0
    )
    assert clipped.n_valid == int(np.sum(cloud.points[:, 2] <= 4.0))


def test_depth_png_back_projection_formula(tmp_path):
    raw = np.zeros((4, 6), dtype=np.uint16)
    raw[1, 2], raw[3, 5] = 1000, 2500
    Image.fromarray(raw).save(tmp_path / "d.png")
    intr = Intrinsics(fx=2.0, fy=4.0, cx=2.0, cy=1.5, depth_scale=1000)
    cloud = read_depth_image(tmp_path / "d.png", intr)
    assert cloud.shape == (4, 6) and cloud.n_valid == 2
    # X = (u - cx) Z / fx, Y = (v - cy) Z / fy
    np.testing.assert_allclose(cloud.grid[1, 2], [0.0, (1 - 1.5) * 1.0 / 4, 1.0])
    np.testing.assert_allclose(cloud.grid[3, 5], [(5 - 2) * 2.5 / 2, (3 - 1.5) * 2.5 / 4, 2.5])
    flat = tmp_path / "k.json"
    flat.write_text(json.dumps({"fx": 2.0, "fy": 4.0, "cx": 2.0, "cy": 1.5, "depth_scale": 1000}))
    for given_intr in (flat, str(flat), {"fx": 2, "fy": 4, "cx": 2, "cy": 1.5}):
        np.testing.assert_array_equal(
            read_cloud(tmp_path / "d.png", intrinsics=given_intr).points, cloud.points
        )


# --- errors ----------------------------------------------------------------------------------


def _truncated_pcd(tmp_path, kind, cut):
    rec = np.zeros(100, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    rec["x"] = np.arange(100)
    path = tmp_path / f"t_{kind}.pcd"
    _pypcd4_cloud(rec, 100, 1).save(path, encoding=pypcd4.Encoding(kind))
    data = path.read_bytes()
    if isinstance(cut, str):  # "N lines": drop the last N lines of an ascii file
        lines = data.rstrip(b"\n").split(b"\n")
        path.write_bytes(b"\n".join(lines[: -int(cut.split()[0])]) + b"\n")
    else:
        path.write_bytes(data[:-cut])
    return path


@pytest.mark.parametrize(
    ("kind", "cut", "message"),
    [
        ("binary", 30, r"is truncated: .*needs 1200 bytes after the header; found 1170"),
        (
            "binary_compressed",
            30,
            r"is truncated: binary_compressed block says \d+ compressed "
            r"bytes; found \d+",
        ),
        (
            "ascii",
            "5 lines",
            r"is truncated: DATA ascii with POINTS 100 needs 100 data lines; "
            r"found 95",
        ),
        # 10 header lines, so point 100 is on line 110; cutting 20 bytes leaves 2 of its 3 values
        ("ascii", 20, r"is truncated: its last line \(110\) has 2 of the 3 values"),
    ],
)
def test_truncated_pcd(tmp_path, kind, cut, message):
    with pytest.raises(CloudFormatError, match=message):
        read_pcd(_truncated_pcd(tmp_path, kind, cut))


def test_bad_pcd_headers(tmp_path):
    path = tmp_path / "bad.pcd"
    path.write_bytes(
        pcd_bytes(["x", "y", "z"], [4] * 3, ["F"] * 3, [1] * 3, 10, 2, "ascii", b"").replace(
            b"POINTS 20", b"POINTS 21"
        )
    )
    with pytest.raises(CloudFormatError, match=r"POINTS 21 but WIDTH x HEIGHT = 10 x 2 = 20"):
        read_pcd(path)
    path.write_bytes(pcd_bytes(["x", "y", "z"], [4] * 3, ["F"] * 3, [1] * 3, 1, 1, "zipped", b""))
    with pytest.raises(CloudFormatError, match="unknown PCD DATA kind 'zipped'"):
        read_pcd(path)
    path.write_bytes(
        pcd_bytes(["x", "y", "q"], [4] * 3, ["F"] * 3, [1] * 3, 1, 1, "ascii", b"1 2 3\n")
    )
    with pytest.raises(CloudFormatError, match="no 'z' field; fields are x y q"):
        read_pcd(path)
    path.write_bytes(
        pcd_bytes(["x", "y", "z"], [4] * 3, ["F"] * 3, [1] * 3, 2, 1, "ascii", b"1 2 3\n4 five 6\n")
    )
    with pytest.raises(CloudFormatError, match=r"line 13 has a non-numeric value 'five'"):
        read_pcd(path)


def test_missing_directory_empty_unknown(tmp_path):
    with pytest.raises(CloudFormatError, match=r"nope\.pcd'?: no such file"):
        read_cloud(tmp_path / "nope.pcd")
    with pytest.raises(CloudFormatError, match="is a directory"):
        read_cloud(tmp_path)
    (tmp_path / "empty.ply").write_bytes(b"")
    with pytest.raises(CloudFormatError, match=r"empty\.ply' is empty \(0 bytes\)"):
        read_cloud(tmp_path / "empty.ply")
    (tmp_path / "a.obj").write_bytes(b"v 0 0 0\n")
    with pytest.raises(CloudFormatError, match=r"unknown extension '\.obj'.*\.pcd.*pass format="):
        read_cloud(tmp_path / "a.obj")
    with pytest.raises(ValueError, match="`format` must be one of"):
        read_cloud(tmp_path / "a.obj", format="obj")


def test_explicit_format_and_case_insensitive_extension(tmp_path):
    np.savetxt(tmp_path / "pts.dat", np.eye(3))
    cloud = read_cloud(tmp_path / "pts.dat", format="xyz", units="mm")
    assert cloud.units == "mm" and cloud.source == str(tmp_path / "pts.dat")
    with open(tmp_path / "UP.NPY", "wb") as fh:  # np.save(path) would append ".npy"
        np.save(fh, np.eye(3))
    np.testing.assert_array_equal(read_cloud(tmp_path / "UP.NPY").points, np.eye(3))


def test_bad_ply(tmp_path):
    v = np.zeros(50, dtype=[("y", "f4"), ("z", "f4")])
    path = tmp_path / "nox.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex")]).write(str(path))
    with pytest.raises(CloudFormatError, match="no x property; properties are y, z"):
        read_ply(path)
    v = np.zeros(50, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    path = tmp_path / "trunc.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex")]).write(str(path))
    path.write_bytes(path.read_bytes()[:-7])
    # 50 vertices of 3 floats need 600 bytes after the header: refused before plyfile reads
    with pytest.raises(
        CloudFormatError,
        match=r"is truncated or its header is wrong: the PLY "
        r"header's element counts \(vertex 50\) needs 600 "
        r"bytes but the file holds only 593",
    ):
        read_ply(path)
    v["x"] = 0.125  # rows of "0.125 0 0": more than the 6 bytes a row needs at least
    plyfile.PlyData([plyfile.PlyElement.describe(v, "vertex")], text=True).write(str(path))
    path.write_bytes(path.read_bytes().rsplit(b"\n", 3)[0] + b"\n")  # the last 2 rows gone
    with pytest.raises(CloudFormatError, match="is truncated or corrupt: .*early end-of-file"):
        read_ply(path)
    path.write_bytes(b"not a ply\n")
    with pytest.raises(CloudFormatError, match="is not a valid PLY file"):
        read_ply(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1 2 3\n4 5\n", "line 2 has 2 values; expected 3"),
        ("# c\n1 2 3\n4 5 x6\n", "line 3 has a non-numeric value 'x6'"),
        ("1 2\n3 4\n", "has 2 columns per line; expected at least 3"),
    ],
)
def test_bad_text(tmp_path, text, message):
    path = tmp_path / "bad.xyz"
    path.write_text(text)
    with pytest.raises(CloudFormatError, match=message):
        read_xyz(path)


def test_npy_wrong_shape(tmp_path):
    np.save(tmp_path / "a.npy", np.zeros((5, 2)))
    with pytest.raises(CloudFormatError, match=r"shape \(5, 2\); expected \(N, 3\).*\(H, W, 3\)"):
        read_npy(tmp_path / "a.npy")


def test_depth_errors(tmp_path, shared_data):
    raw = np.full((4, 6), 1000, dtype=np.uint16)
    Image.fromarray(raw).save(tmp_path / "d.png")
    with pytest.raises(IntrinsicsError, match="pass `--intrinsics FILE`.*fx/fy/cx/cy"):
        read_cloud(tmp_path / "d.png")
    Image.fromarray(raw.astype(np.uint8)).save(tmp_path / "gray8.png")
    with pytest.raises(
        CloudFormatError, match="16-bit depth image is expected; got Pillow mode 'L'"
    ):
        read_depth_image(tmp_path / "gray8.png", Intrinsics(1, 1, 0, 0))
    Image.fromarray(np.zeros((4, 6, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(CloudFormatError, match="16-bit depth image is expected"):
        read_cloud(tmp_path / "rgb.png", intrinsics=Intrinsics(1, 1, 0, 0))
    with pytest.raises(IntrinsicsError, match=r"`fx` must be a finite number > 0; got 0\.0"):
        Intrinsics(fx=0, fy=1, cx=0, cy=0)
    with pytest.raises(IntrinsicsError, match=r"`depth_scale` must be a finite number > 0"):
        Intrinsics(fx=1, fy=1, cx=0, cy=0, depth_scale=-1)
    with pytest.raises(
        IntrinsicsError,
        match=r"is 6x4 \(width x height\) but the intrinsics "
        r"are for 640x480",
    ):
        read_depth_image(tmp_path / "d.png", Intrinsics(1, 1, 0, 0, width=640, height=480))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"fx": -525, "fy": 525, "cx": 1, "cy": 1}))
    with pytest.raises(IntrinsicsError, match="`fx` must be a finite number > 0; got -525"):
        read_intrinsics(bad)
    bad.write_text(
        json.dumps(
            {"width": 4, "height": 3, "intrinsic_matrix": [525, 0, 319.5, 0, 525, 239.5, 0, 0, 1]}
        )
    )
    with pytest.raises(IntrinsicsError, match="is it row-major"):
        read_intrinsics(bad)
    # the old metres-per-unit meaning in a JSON file: 1000 m per mm is refused at the image
    bad.write_text(json.dumps({"fx": 1, "fy": 1, "cx": 1, "cy": 1, "depth_scale": 0.001}))
    with pytest.raises(
        IntrinsicsError,
        match=r"depth_scale 0\.001 \(intrinsics\) puts the median depth "
        r"at 1e\+06 m, outside 0\.05-20 m.*1000 for millimetre",
    ):
        read_cloud(tmp_path / "d.png", intrinsics=bad)
    with pytest.raises(ValueError, match="`max_depth` must be a finite number > 0"):
        read_depth_image(tmp_path / "d.png", Intrinsics(1, 1, 0, 0), max_depth=0)


def test_depth_image_without_any_measurement_is_refused(tmp_path):
    """An all-zero 16-bit PNG (a camera that saw nothing) and a frame whose every pixel lies
    beyond --max-depth: one CloudFormatError naming the file, not an empty cloud that fails
    later in analyze."""
    from PIL import Image

    from curvskel.errors import CloudFormatError

    intr = cio.Intrinsics(525.0, 525.0, 31.5, 23.5)
    blank = tmp_path / "blank.png"
    Image.fromarray(np.zeros((48, 64), dtype=np.uint16)).save(blank)
    with pytest.raises(
        CloudFormatError, match=r"blank\.png' holds no depth measurement \(every pixel"
    ):
        cio.read_cloud(blank, intrinsics=intr)
    far = tmp_path / "far.png"
    Image.fromarray(np.full((48, 64), 3000, dtype=np.uint16)).save(far)  # 3 m
    assert cio.read_cloud(far, intrinsics=intr).n_valid == 48 * 64
    with pytest.raises(
        CloudFormatError,
        match=r"far\.png' holds no depth measurement nearer than "
        r"--max-depth 2 m",
    ):
        cio.read_cloud(far, intrinsics=intr, max_depth=2.0)
