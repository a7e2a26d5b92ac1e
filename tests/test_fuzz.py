"""Hostile files: every reader ends in a sound cloud or one line of our error (GitHub issue 15).

Two parts. The property-based fuzz tests drive ``tests/fuzz.py``'s structure-aware mutators
with hypothesis: valid seed files of every format, mutated at header fields, sizes and
bodies, truncated; ``read_cloud`` (``read_intrinsics`` for intrinsics files) must return a
sound PointCloud or raise CloudFormatError / IntrinsicsError with a one-line message, never
another exception, never a MemoryError, within a few seconds. They run in-process with a
point budget of 10**6, so a missed size check fails the test rather than the machine. The
longer campaign with the default budget under an address-space limit is
``python -m tests.fuzz --minutes 10`` (benchmarks/tools/fuzz.md).

Then one test per class of failure the issue lists, each with the file built by hand.
"""

from __future__ import annotations

import io
import json
import struct
import time
import warnings
import zipfile
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from curvskel.cli import main
from curvskel.errors import CloudFormatError, IntrinsicsError
from curvskel.io import (
    DEFAULT_MAX_POINTS,
    Intrinsics,
    point_budget,
    read_cloud,
    read_depth_image,
    read_intrinsics,
    read_npy,
    read_pcd,
    read_ply,
    read_xyz,
)
from fuzz import check_result, classify, mutate, read_one, seeds

SEEDS = seeds()
#: Seconds one read of a tiny mutated file may take (they take milliseconds).
PATIENCE = 3.0


class _Choices:
    """The ``randrange`` / ``choice`` the mutators use, answered by hypothesis (so it shrinks)."""

    def __init__(self, data):
        self.data = data

    def randrange(self, a, b=None):
        lo, hi = (0, a) if b is None else (a, b)
        return self.data.draw(st.integers(lo, hi - 1))

    def choice(self, seq):
        return seq[self.randrange(len(seq))]


def _read_mutant(tmp_path, name: str, data: bytes):
    path = tmp_path / f"mutant{name[name.rindex('.') :]}"
    path.write_bytes(data)
    start = time.perf_counter()
    exc = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = read_one(path, max_points=10**6)
        check_result(result)
    except (AssertionError, Exception) as e:  # noqa: B014 - classified below
        exc = e
    return classify(exc), exc, time.perf_counter() - start


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_every_seed_is_read(tmp_path, name):
    outcome, exc, _ = _read_mutant(tmp_path, name, SEEDS[name])
    if name == "depth8.png":  # the 8-bit PNG seed is refused by design
        assert outcome == "our error" and "16-bit depth image is expected" in str(exc)
    else:
        assert outcome == "ok", exc


@pytest.mark.parametrize("name", sorted(SEEDS))
@settings(
    max_examples=80,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_mutated_file_is_read_or_refused_in_one_line(tmp_path, name, data):
    mutant, used = mutate(name, SEEDS[name], _Choices(data))
    outcome, exc, seconds = _read_mutant(tmp_path, name, mutant)
    assert outcome in ("ok", "our error"), f"{used}: {outcome}: {exc!r}"
    assert seconds < PATIENCE, f"{used}: {seconds:.1f} s"


# --- the classes of the issue, one by one ----------------------------------------------------


def _pcd(tmp_path, header: str, body: bytes = b"", name="bad.pcd"):
    path = tmp_path / name
    path.write_bytes(header.encode() + body)
    return path


PCD_HEAD = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"


@pytest.mark.parametrize("key", ["WIDTH", "HEIGHT", "POINTS"])
def test_pcd_bare_size_line(tmp_path, key):
    lines = {"WIDTH": "WIDTH 2", "HEIGHT": "HEIGHT 1", "POINTS": "POINTS 2"}
    lines[key] = key
    path = _pcd(
        tmp_path, PCD_HEAD + "\n".join(lines.values()) + "\nDATA ascii\n", b"1 2 3\n4 5 6\n"
    )
    with pytest.raises(
        CloudFormatError, match=f"header line {key} must hold one integer; got 'nothing'"
    ):
        read_pcd(path)


def test_pcd_count_beyond_c_int(tmp_path):
    head = PCD_HEAD.replace("FIELDS x y z", "FIELDS x y z h").replace("SIZE 4 4 4", "SIZE 4 4 4 4")
    head = head.replace("TYPE F F F", "TYPE F F F F").replace("COUNT 1 1 1", f"COUNT 1 1 1 {2**31}")
    path = _pcd(tmp_path, head + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n", bytes(16))
    with pytest.raises(
        CloudFormatError,
        match=r"field 'h' has COUNT 2147483648; expected 1 to "
        r"2147483647 \(a C int\)",
    ):
        read_pcd(path)


def test_pcd_compressed_size_claim(tmp_path):
    # POINTS 357913941 x 12 bytes = 4 GB announced, with a 10-byte LZF block
    n = 357913941
    head = PCD_HEAD + f"WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA binary_compressed\n"
    path = _pcd(tmp_path, head, struct.pack("<II", 10, n * 12) + bytes(10))
    with pytest.raises(CloudFormatError, match="more than the point budget of 200000000"):
        read_pcd(path)
    # within the budget, the 88-fold LZF bound catches the lie before decompressing
    n = 1000
    path = _pcd(
        tmp_path,
        PCD_HEAD + f"WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA binary_compressed\n",
        struct.pack("<II", 10, n * 12) + bytes(10),
    )
    with pytest.raises(
        CloudFormatError,
        match=r"10 compressed bytes hold 12000; LZF expands at "
        r"most 88-fold",
    ):
        read_pcd(path)


def test_pcd_field_named_like_its_padding(tmp_path):
    head = (
        "VERSION 0.7\nFIELDS x y z _ _pad3\nSIZE 4 4 4 1 4\nTYPE F F F U F\nCOUNT 1 1 1 1 1\n"
        "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
    )
    cloud = read_pcd(_pcd(tmp_path, head, b"1 2 3 0 7\n4 5 6 0 8\n"))
    assert cloud.fields["_pad3"].tolist() == [7.0, 8.0]  # the real field, not the padding


def test_point_budget_is_configurable(tmp_path):
    rows = np.arange(30.0).reshape(10, 3)
    np.savetxt(tmp_path / "a.xyz", rows)
    with pytest.raises(CloudFormatError, match="10 points, more than the point budget of 9"):
        read_cloud(tmp_path / "a.xyz", max_points=9)
    assert read_cloud(tmp_path / "a.xyz", max_points=10).n_points == 10
    with point_budget(5), pytest.raises(CloudFormatError, match="point budget of 5"):
        read_cloud(tmp_path / "a.xyz")
    assert read_cloud(tmp_path / "a.xyz").n_points == 10  # the default is back
    with pytest.raises(ValueError, match="`max_points` must be an integer >= 1; got 0"):
        read_cloud(tmp_path / "a.xyz", max_points=0)
    assert DEFAULT_MAX_POINTS == 200_000_000


@pytest.mark.parametrize("count", ["-99999999999", str(2**63)])
def test_ply_absurd_vertex_count(tmp_path, count):
    path = tmp_path / "bad.ply"
    path.write_bytes(
        f"ply\nformat binary_little_endian 1.0\nelement vertex {count}\nproperty float x\n"
        f"property float y\nproperty float z\nend_header\n".encode()
        + bytes(12)
    )
    with pytest.raises(CloudFormatError, match=r"count >= 0|more than the point budget"):
        read_ply(path)


def test_ascii_ply_announcing_1e11_vertices_is_refused_from_its_size(tmp_path):
    path = tmp_path / "huge.ply"
    path.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 100000000\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n1 2 3\n"
    )
    assert path.stat().st_size < 130
    with pytest.raises(
        CloudFormatError,
        match=r"element counts \(vertex 100000000\) needs "
        r"599999999 bytes but the file holds only 6",
    ):
        read_ply(path)
    path.write_bytes(path.read_bytes().replace(b"100000000", b"100000000000"))
    with pytest.raises(CloudFormatError, match="100000000000 points, more than the point budget"):
        read_ply(path)


def test_ply_range_grid_with_negative_dimensions(tmp_path):
    path = tmp_path / "grid.ply"
    path.write_bytes(
        b"ply\nformat ascii 1.0\nobj_info num_cols -2\nobj_info num_rows -1\n"
        b"element vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        b"element range_grid 2\nproperty list uchar int vertex_indices\nend_header\n"
        b"0 0 1\n1 0 1\n1 0\n1 1\n"
    )
    with pytest.raises(
        CloudFormatError, match=r"'obj_info num_cols -2' / 'num_rows -1' must be >= 1"
    ):
        read_ply(path)


def _npy_bytes(header: bytes, body: bytes = b"") -> bytes:
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + body


def test_npy_huge_shape_is_refused_before_allocation(tmp_path):
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (10000000000, 3), }"
    path = tmp_path / "huge.npy"
    path.write_bytes(_npy_bytes(header.ljust(117) + b"\n", bytes(8)))
    assert path.stat().st_size < 202
    with pytest.raises(
        CloudFormatError, match=r"needs 240000000000 bytes but the file holds only 8"
    ):
        read_npy(path)
    np.save(path, np.zeros((20, 3)))  # the bytes are there: the shape is held to the budget
    with pytest.raises(
        CloudFormatError,
        match=r"shape \(20, 3\) of the array is 20 points, more "
        r"than the point budget of 10",
    ):
        read_npy(path, max_points=10)


@pytest.mark.parametrize(
    "header",
    [
        b"{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3",  # tokenize.TokenError
        b"{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3)) }",  # SyntaxError
    ],
)
def test_npy_unparsable_header(tmp_path, header):
    path = tmp_path / "bad.npy"
    path.write_bytes(_npy_bytes(header + b"\n", bytes(48)))
    with pytest.raises(CloudFormatError) as info:
        read_npy(path)
    message = str(info.value)
    assert "\n" not in message and "bad.npy" in message
    assert "invalid .npy header" in message or "is not a readable NumPy file" in message


def test_npy_header_length_is_large_in_one_line(tmp_path):
    path = tmp_path / "long.npy"
    path.write_bytes(_npy_bytes(b"{" + b" " * 20000 + b"}\n"))
    with pytest.raises(
        CloudFormatError,
        match=r"has a 20003-byte \.npy header; numpy writes a few "
        r"hundred bytes and reads at most 10000$",
    ):
        read_npy(path)


def _npz(tmp_path, **arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_npz_not_a_zip_and_corrupt_members(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_bytes(b"PK\x03\x04" + bytes(40))  # zipfile.BadZipFile
    with pytest.raises(CloudFormatError, match=r"is not a readable NumPy file \(BadZipFile"):
        read_npy(path)
    good = _npz(tmp_path, points=np.ones((4, 3)))
    i = good.index(b"\x93NUMPY") + 60
    path.write_bytes(good[:i] + b"X" + good[i + 1 :])  # CRC no longer matches
    with pytest.raises(CloudFormatError, match=r"bad\.npz"):
        read_npy(path)


def test_npz_deflate_error_and_unsupported_method(tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        b = io.BytesIO()
        np.save(b, np.ones((50, 3)))
        zf.writestr("points.npy", b.getvalue())
    data = bytearray(buf.getvalue())
    start = 30 + len("points.npy")
    data[start : start + 8] = b"\xff" * 8  # zlib.error inside the member
    path = tmp_path / "z.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(CloudFormatError, match=r"z\.npz' is not a readable NumPy file \(error: "):
        read_npy(path)
    data = bytearray(buf.getvalue())
    data[8:10] = struct.pack("<H", 99)  # NotImplementedError (AES method)
    central = data.index(b"PK\x01\x02")
    data[central + 10 : central + 12] = struct.pack("<H", 99)
    path.write_bytes(bytes(data))
    with pytest.raises(CloudFormatError, match=r"NotImplementedError"):
        read_npy(path)


def test_npz_encrypted_member(tmp_path):
    data = bytearray(_npz(tmp_path, points=np.ones((4, 3))))
    data[6] |= 1  # local header flag: encrypted
    central = data.index(b"PK\x01\x02")
    data[central + 8] |= 1
    path = tmp_path / "enc.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(CloudFormatError, match="member 'points.npy' is encrypted"):
        read_npy(path)


def test_npz_points_member_that_is_not_an_array(tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("points.npy", b"just some bytes")
        zf.writestr("other", b"x")
    path = tmp_path / "p.npz"
    path.write_bytes(buf.getvalue())
    with pytest.raises(CloudFormatError, match=r"member 'points.npy' is not a NumPy array"):
        read_npy(path)


def test_npz_member_claiming_more_than_deflate_can_give(tmp_path):
    data = bytearray(_npz(tmp_path, points=np.ones((4, 3))))
    central = data.index(b"PK\x01\x02")
    data[central + 24 : central + 28] = struct.pack("<I", 10**9)  # uncompressed size
    path = tmp_path / "big.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(CloudFormatError, match="more than its compression can give"):
        read_npy(path)


def _png(width: int, height: int, idat: bytes, *, depth=16) -> bytes:
    def chunk(kind, body):
        return (
            struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
        )

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, 0, 0, 0, 0))
        + chunk(b"IDAT", idat)
        + chunk(b"IEND", b"")
    )


def test_png_size_beyond_what_its_data_can_hold(tmp_path):
    path = tmp_path / "big.png"
    path.write_bytes(_png(7700, 7700, zlib.compress(bytes(1000))))
    with pytest.raises(CloudFormatError, match=r"the PNG image \(IHDR size\) from its IDAT data"):
        read_depth_image(path, Intrinsics(500, 500, 0, 0))
    path.write_bytes(_png(100, 100, zlib.compress(bytes(201 * 100))))  # the data is there
    with pytest.raises(
        CloudFormatError,
        match=r"the image size 100 x 100 is 10000 points, more "
        r"than the point budget of 5000",
    ):
        read_depth_image(path, Intrinsics(500, 500, 0, 0), max_points=5000)


def test_png_decompression_bomb_is_our_error(tmp_path, monkeypatch):
    from PIL import Image

    path = tmp_path / "bomb.png"
    path.write_bytes(_png(100, 100, zlib.compress(bytes(201 * 100))))
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)  # 10 000 pixels: over twice the limit
    with pytest.raises(
        CloudFormatError,
        match=r"bomb\.png': the image header announces more "
        r"pixels than Pillow's decompression-bomb limit",
    ):
        read_depth_image(path, Intrinsics(500, 500, 0, 0))


def test_broken_png_is_our_error(tmp_path):
    good = _png(4, 3, zlib.compress(bytes(3 * 9)))
    path = tmp_path / "broken.png"
    path.write_bytes(good[:-20] + b"\x00" * 8 + good[-12:])  # a CRC Pillow checks is wrong
    with pytest.raises(CloudFormatError, match=r"broken\.png"):
        read_depth_image(path, Intrinsics(500, 500, 0, 0))
    path.write_bytes(good[:8] + struct.pack(">I", 2**31) + good[12:])  # chunk length 2 GB
    with pytest.raises(CloudFormatError, match=r"PNG chunk 'IHDR' at byte 8 \(2147483648 bytes\)"):
        read_depth_image(path, Intrinsics(500, 500, 0, 0))


def _tiff(height: int, *, strips: int, compression=None) -> bytes:
    import tifffile

    buf = io.BytesIO()
    tifffile.imwrite(buf, np.full((6, 8), 700, np.uint16), compression=compression, rowsperstrip=2)
    data = bytearray(buf.getvalue())
    t = tifffile.TiffFile(io.BytesIO(bytes(data)))
    tag = t.pages.first.tags["ImageLength"]
    struct.pack_into("<I" if tag.dtype == 4 else "<H", data, tag.valueoffset, height)
    return bytes(data)


def test_tiff_describing_a_huge_blank_image_is_refused_quickly(tmp_path):
    path = tmp_path / "blank.tif"
    path.write_bytes(_tiff(16_000_000, strips=3, compression="zlib"))
    assert path.stat().st_size < 700
    start = time.perf_counter()
    with pytest.raises(
        CloudFormatError,
        match=r"3 strip offsets and 3 strip byte counts; its image "
        r"size \(16000000, 8\) and strip/tile size \(2, 8\) "
        r"need 8000000 of each",
    ):
        read_depth_image(path, Intrinsics(500, 500, 0, 0))
    assert time.perf_counter() - start < PATIENCE


def test_uncompressed_tiff_must_hold_its_pixels(tmp_path):
    import tifffile

    buf = io.BytesIO()
    tifffile.imwrite(buf, np.full((6, 8), 700, np.uint16))
    data = buf.getvalue()
    path = tmp_path / "short.tif"
    path.write_bytes(data)
    t = tifffile.TiffFile(path)
    offset = int(t.pages.first.dataoffsets[0])
    t.close()
    path.write_bytes(data[: offset + 50])  # 50 of the 96 pixel bytes
    with pytest.raises(
        CloudFormatError,
        match=r"short\.tif' is truncated or its header is wrong: a "
        r"TIFF strip or tile",
    ):
        read_depth_image(path, Intrinsics(500, 500, 0, 0))


def test_intrinsics_400_digit_fx_and_deep_nesting(tmp_path):
    path = tmp_path / "k.json"
    path.write_text('{"fx": ' + "9" * 400 + ', "fy": 500, "cx": 1, "cy": 1}')
    with pytest.raises(IntrinsicsError, match=r"`fx` must be a finite number > 0; got inf"):
        read_intrinsics(path)
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(IntrinsicsError, match="nested too deeply"):
        read_intrinsics(path)
    path.write_text(
        json.dumps({"fx": 500, "fy": 500, "cx": 1, "cy": 1, "width": 12345678901234567890123})
    )
    with pytest.raises(IntrinsicsError, match="`width` must be a positive integer or None"):
        read_intrinsics(path)


def test_xyz_with_byte_order_mark(tmp_path):
    pts = np.arange(12.0).reshape(4, 3)
    path = tmp_path / "bom.xyz"
    path.write_bytes("\ufeff".encode() + b"\n".join(b" ".join(b"%g" % v for v in r) for r in pts))
    np.testing.assert_array_equal(read_xyz(path).points, pts)  # the first point is kept
    path = tmp_path / "bom.csv"
    path.write_bytes(
        "\ufeffz,y,x\n".encode() + b"\n".join(b",".join(b"%g" % v for v in r) for r in pts)
    )
    np.testing.assert_array_equal(read_xyz(path).points, pts[:, ::-1])  # columns remapped


def _laz_seed():
    pytest.importorskip("laspy")
    pytest.importorskip("lazrs")
    return bytearray(SEEDS["points.laz"])


def _read_las_error(tmp_path, data: bytes, name="bad.laz") -> str:
    path = tmp_path / name
    path.write_bytes(bytes(data))
    start = time.perf_counter()
    with pytest.raises(CloudFormatError) as err:
        read_cloud(path)
    assert time.perf_counter() - start < PATIENCE
    assert "\n" not in str(err.value) and repr(str(path)) in str(err.value)
    return str(err.value)


def test_las_vlr_count_beyond_the_file(tmp_path):
    # laspy reads the announced VLR count in a loop past the end of the file: minutes for 3e9
    data = _laz_seed()
    struct.pack_into("<I", data, 100, 3_154_116_708)
    assert "announces 3154116708 variable-length records" in _read_las_error(tmp_path, data)


def test_laz_chunk_count_beyond_the_file(tmp_path):
    # lazrs allocates the announced chunk table (16 bytes a chunk) and aborts the process
    # when that fails: 3.4e9 chunks was a 55 GB allocation and SIGABRT
    data = _laz_seed()
    (offset,) = struct.unpack_from("<I", data, 96)
    (table,) = struct.unpack_from("<q", data, offset)
    struct.pack_into("<I", data, table + 4, 3_441_488_684)
    assert "chunk table announces 3441488684 chunks" in _read_las_error(tmp_path, data)


def test_laz_chunk_size_beyond_the_points(tmp_path):
    # lazrs allocates one chunk of records up front: 2e9 points of 34 bytes aborted the process
    data = _laz_seed()
    at = bytes(data).index(b"laszip encoded") - 2 + 54
    struct.pack_into("<I", data, at + 12, 2_013_315_920)
    assert "LAZ chunk size 2013315920 is larger than its 16 points" in _read_las_error(
        tmp_path, data
    )


def test_laz_decoder_panic_is_our_error(tmp_path):
    # a LasZip VLR with no items: lazrs panics (pyo3's PanicException is a BaseException)
    data = _laz_seed()
    at = bytes(data).index(b"laszip encoded")  # the VLR's user id, 2 bytes into its 54-byte header
    record = at - 2 + 54
    # Num_items (LAZ spec: after the two 64-bit EVLR fields)
    struct.pack_into("<H", data, record + 32, 0)
    assert "the decoder failed" in _read_las_error(tmp_path, data)


def test_cli_errors_are_one_line_and_bins_bounded(tmp_path, capsys):
    path = tmp_path / "huge.npy"
    path.write_bytes(
        _npy_bytes(b"{'descr': '<f8', 'fortran_order': False, 'shape': (10000000000, 3), }\n")
    )
    assert main(["analyze", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("curvskel: error: ") and err.count("\n") == 1 and "Traceback" not in err
    np.savetxt(tmp_path / "a.xyz", np.random.default_rng(0).random((50, 3)))
    assert main(["analyze", str(tmp_path / "a.xyz"), "--max-points", "20"]) == 2
    assert "more than the point budget of 20" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "a.xyz"), "--bins", "1000000000"]) == 2
    err = capsys.readouterr().err
    assert err == "curvskel: error: `bins` must be an integer >= 2 and <= 1000000; got 1000000000\n"
    assert main(["analyze", str(tmp_path / "a.xyz"), "--max-points", "0"]) == 2
    err = capsys.readouterr().err  # click's usage error, on the same one line
    assert (
        err.startswith("curvskel: error: Invalid value for '--max-points'") and err.count("\n") == 1
    )


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--levels", "1000000000", "`n_levels` must be an integer >= 2 and <= 10000"),
        ("--n-paths", "1000000000", "`n_paths` must be an integer >= 1 and <= 10000"),
    ],
)
def test_cli_other_absurd_counts(tmp_path, capsys, option, value, message):
    np.savetxt(tmp_path / "a.xyz", np.random.default_rng(0).random((50, 3)))
    assert main(["analyze", str(tmp_path / "a.xyz"), option, value]) == 2
    assert message in capsys.readouterr().err
