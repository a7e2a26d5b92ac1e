"""Structure-aware fuzzing of every reader: valid seed files, mutators, and a campaign.

The seeds are small valid files of every format curvskel reads, written by the
project's own writers (``write_ply``) or by the libraries users write them
with (``numpy.save``/``savez``, Pillow, tifffile), or assembled by hand (PCD in
its three encodings, a Stanford range grid, intrinsics). The mutators know
where each format keeps its sizes: they rewrite header numbers (PCD/PLY
header lines, the ``.npy`` header dict, a PNG's IHDR with its CRC fixed, TIFF
tag values, zip size/flag/method fields, the PCD ``binary_compressed`` size
prefix), delete or repeat header tokens, and flip, overwrite, insert,
duplicate or truncate bytes anywhere.

Used twice:

* ``tests/test_fuzz.py`` drives the mutators with hypothesis (bounded example
  counts, in-process, a small point budget);
* ``python -m tests.fuzz --minutes 10`` (from the repository root) runs a
  campaign: every input is read by a worker process with an address-space
  limit (``RLIMIT_AS``: its size after imports plus 2 GiB) and a per-input
  timeout; outcomes are classified (ok / our error / multi-line message /
  other exception by type / MemoryError / timeout / crash) and written as a
  table to ``benchmarks/tools/fuzz.md`` with the machine and date. Inputs that did
  not end in "ok" or "our error" are kept in ``benchmarks/fuzz_failures/``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import random
import re
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from collections import Counter
from pathlib import Path

import numpy as np

#: The format name of each seed's extension, for the table.
FORMAT_OF = {
    ".pcd": "PCD",
    ".ply": "PLY",
    ".npy": "NPY",
    ".npz": "NPZ",
    ".xyz": "XYZ/CSV/TXT/PTS",
    ".csv": "XYZ/CSV/TXT/PTS",
    ".txt": "XYZ/CSV/TXT/PTS",
    ".pts": "XYZ/CSV/TXT/PTS",
    ".png": "PNG",
    ".tif": "TIFF",
    ".json": "intrinsics JSON/XML",
    ".xml": "intrinsics JSON/XML",
    ".las": "LAS",
    ".laz": "LAZ",
    ".e57": "E57",
}

#: Numbers a header might be rewritten to: zero, negative, C-int and 64-bit edges, huge.
INTERESTING = [
    0,
    1,
    2,
    3,
    -1,
    -99999999999,
    255,
    256,
    65535,
    65536,
    2**31 - 1,
    2**31,
    2**32 - 1,
    2**32,
    2**63 - 1,
    2**63,
    10**11,
    10**18,
    10**400,
]
#: Seconds after which a read counts as a hang-like failure even though it ended.
SLOW = 3.0
INTERESTING_TEXT = ["", "nan", "inf", "-0", "1e9", "0x10", "3.5", "x", "-", "99999999999999999999"]


# --- seeds --------------------------------------------------------------------------------


def _pcd(kind: str, *, organized: bool = False) -> bytes:
    rng = np.random.default_rng(3)
    w, h = (6, 4) if organized else (24, 1)
    n = w * h
    xyz = rng.random((n, 3)).astype("<f4")
    rgb = rng.integers(0, 2**24, n).astype("<u4")
    hist = rng.random((n, 2)).astype("<f4")
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        "FIELDS x y z rgb _ hist\nSIZE 4 4 4 4 1 4\nTYPE F F F U U F\nCOUNT 1 1 1 1 2 2\n"
        f"WIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n"
    )
    pad = np.zeros((n, 2), "<u1")
    if kind == "ascii":
        rows = [
            " ".join(
                [*(f"{v:.6g}" for v in xyz[i]), str(rgb[i]), "0 0", *(f"{v:.6g}" for v in hist[i])]
            )
            for i in range(n)
        ]
        return (header + "\n".join(rows) + "\n").encode()
    if kind == "binary":
        rec = np.zeros(
            n,
            dtype=[
                ("x", "<f4"),
                ("y", "<f4"),
                ("z", "<f4"),
                ("rgb", "<u4"),
                ("_", "<u1", (2,)),
                ("hist", "<f4", (2,)),
            ],
        )
        rec["x"], rec["y"], rec["z"], rec["rgb"], rec["hist"] = *xyz.T, rgb, hist
        return header.encode() + rec.tobytes()
    import lzf

    cols = b"".join(a.tobytes() for a in (xyz[:, 0], xyz[:, 1], xyz[:, 2], rgb, pad, hist))
    packed = lzf.compress(cols)
    return header.encode() + struct.pack("<II", len(packed), len(cols)) + packed


def _ply(text: bool, *, faces: bool = False) -> bytes:
    from curvskel.io import write_ply

    pts = np.random.default_rng(4).random((20, 3))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.ply"
        write_ply(path, pts, {"intensity": np.arange(20, dtype=np.uint8)}, binary=not text)
        data = path.read_bytes()
    if faces:  # an extra element with a list property (a mesh)
        head, body = data.split(b"end_header\n", 1)
        head += b"element face 2\nproperty list uchar int vertex_indices\n"
        tail = (
            b"3 0 1 2\n3 1 2 3\n"
            if text
            else struct.pack("<Biii", 3, 0, 1, 2) + struct.pack("<Biii", 3, 1, 2, 3)
        )
        data = head + b"end_header\n" + body + tail
    return data


def _range_grid() -> bytes:
    rows, cols = 3, 4
    cells = [1 if (i % 3) else 0 for i in range(rows * cols)]
    nv = sum(cells)
    lines = [
        "ply",
        "format ascii 1.0",
        f"obj_info num_cols {cols}",
        f"obj_info num_rows {rows}",
        f"element vertex {nv}",
        "property float x",
        "property float y",
        "property float z",
        f"element range_grid {rows * cols}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    lines += [f"{i * 0.1:.2f} {i * 0.05:.2f} 1.0" for i in range(nv)]
    k = 0
    for c in cells:
        lines.append(f"1 {k}" if c else "0")
        k += c
    return ("\n".join(lines) + "\n").encode()


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _npz(compressed: bool) -> bytes:
    rng = np.random.default_rng(5)
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(
        buf,
        points=rng.random((30, 3)),
        label=np.arange(30, dtype=np.int32),
        normals=rng.random((30, 3)).astype(np.float32),
    )
    return buf.getvalue()


def _png(*, sixteen: bool = True) -> bytes:
    from PIL import Image

    raw = np.arange(48, dtype=np.uint16).reshape(6, 8) * 37 + 500
    buf = io.BytesIO()
    Image.fromarray(raw if sixteen else raw.astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _tiff(compression=None) -> bytes:
    import tifffile

    raw = np.arange(48, dtype=np.uint16).reshape(6, 8) * 37 + 500
    buf = io.BytesIO()
    tifffile.imwrite(buf, raw, compression=compression, rowsperstrip=2)
    return buf.getvalue()


def _las(suffix: str) -> bytes:
    """A LAS 1.2 (point format 3: GPS time and RGB) or LAZ file of 16 points written by laspy."""
    import laspy

    rng = np.random.default_rng(7)
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = np.full(3, 1e-3), np.array([512_000.0, 4_321_000.0, 100.0])
    las = laspy.LasData(header)
    raw = rng.integers(0, 100_000, (16, 3)).astype(np.int32)
    las.X, las.Y, las.Z = raw.T
    las.intensity = np.arange(16, dtype=np.uint16) * 300
    las.classification = np.full(16, 2, dtype=np.uint8)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"s{suffix}"
        las.write(str(path))
        return path.read_bytes()


def _e57() -> bytes:
    """An E57 file of one 16-point scan written by pye57."""
    import pye57

    pts = np.random.default_rng(8).random((16, 3))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.e57"
        e57 = pye57.E57(str(path), mode="w")
        e57.write_scan_raw(
            {"cartesianX": pts[:, 0], "cartesianY": pts[:, 1], "cartesianZ": pts[:, 2]}
        )
        e57.close()
        return path.read_bytes()


def _survey_seeds() -> dict[str, bytes]:
    """LAS, LAZ and E57 seeds where laspy (with lazrs) and pye57 are installed (curvskel[survey])."""
    out = {}
    for name, make in (
        ("points.las", lambda: _las(".las")),
        ("points.laz", lambda: _las(".laz")),
        ("scan.e57", _e57),
    ):
        try:
            out[name] = make()
        except ImportError:
            pass
    return out


def seeds() -> dict[str, bytes]:
    """Name (with the extension that picks the reader) -> bytes of a valid file."""
    rng = np.random.default_rng(6)
    pts = rng.random((12, 3))
    text = "\n".join(" ".join(f"{v:.5f}" for v in row) for row in pts) + "\n"
    return {
        **_survey_seeds(),
        "ascii.pcd": _pcd("ascii"),
        "binary.pcd": _pcd("binary"),
        "compressed.pcd": _pcd("binary_compressed"),
        "organized.pcd": _pcd("binary", organized=True),
        "organized_compressed.pcd": _pcd("binary_compressed", organized=True),
        "binary.ply": _ply(False),
        "ascii.ply": _ply(True),
        "mesh.ply": _ply(False, faces=True),
        "mesh_ascii.ply": _ply(True, faces=True),
        "range_grid.ply": _range_grid(),
        "points.npy": _npy(pts),
        "grid.npy": _npy(rng.random((4, 5, 3)).astype(np.float32)),
        "stored.npz": _npz(False),
        "deflated.npz": _npz(True),
        "plain.xyz": text.encode(),
        "header.csv": (
            "x,y,z,intensity\n"
            + "\n".join(",".join(f"{v:.4f}" for v in (*row, i)) for i, row in enumerate(pts))
            + "\n"
        ).encode(),
        "bom.txt": ("\ufeff" + text).encode("utf-8"),
        "count.pts": (
            f"{len(pts)}\n"
            + "\n".join(" ".join(f"{v:.4f}" for v in (*row, 7)) for row in pts)
            + "\n"
        ).encode(),
        "depth.png": _png(),
        "depth8.png": _png(sixteen=False),
        "depth.tif": _tiff(),
        "depth_zlib.tif": _tiff("zlib"),
        "intrinsics.json": json.dumps(
            {
                "fx": 525.0,
                "fy": 525.0,
                "cx": 3.5,
                "cy": 2.5,
                "depth_scale": 1000.0,
                "width": 8,
                "height": 6,
            }
        ).encode(),
        "open3d.json": json.dumps(
            {"width": 8, "height": 6, "intrinsic_matrix": [525.0, 0, 0, 0, 525.0, 0, 3.5, 2.5, 1]}
        ).encode(),
        "intrinsics.xml": (
            b"<?xml version='1.0'?>\n<rgb><focal_length_x>525</focal_length_x></rgb>\n"
            b"<depth><focal_length_x>525</focal_length_x><focal_length_y>525"
            b"</focal_length_y><principal_point_x>3.5</principal_point_x>"
            b"<principal_point_y>2.5</principal_point_y><z_multiplication_factor>"
            b"0.001</z_multiplication_factor></depth>\n"
        ),
    }


# --- mutators -----------------------------------------------------------------------------


def _interesting(rng) -> str:
    if rng.randrange(4) == 0:
        return rng.choice(INTERESTING_TEXT)
    return str(rng.choice(INTERESTING))


def _header_end(data: bytes) -> int:
    """Where a text header ends (PCD DATA line, PLY end_header, NPY dict), else a guess."""
    for marker in (b"end_header\n", b"\nDATA "):
        i = data.find(marker)
        if i >= 0:
            j = data.find(b"\n", i + 1)
            return len(data) if j < 0 else j + 1
    if data.startswith(b"\x93NUMPY"):
        return min(len(data), 10 + int.from_bytes(data[8:10], "little"))
    return min(len(data), 400)


def m_header_number(data: bytes, rng) -> bytes:
    """Rewrite one number of the text header (sizes, counts, shape, fields)."""
    end = _header_end(data)
    numbers = list(re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", data[:end]))
    if not numbers:
        return m_bytes(data, rng)
    m = rng.choice(numbers)
    return data[: m.start()] + _interesting(rng).encode() + data[m.end() :]


def m_header_token(data: bytes, rng) -> bytes:
    """Delete, repeat or swap a token of the header (a bare ``WIDTH``, a lost SIZE entry ...)."""
    end = _header_end(data)
    tokens = list(re.finditer(rb"[^\s]+", data[:end]))
    if not tokens:
        return m_bytes(data, rng)
    t = rng.choice(tokens)
    op = rng.randrange(4)
    if op == 0:
        return data[: t.start()] + data[t.end() :]
    if op == 1:
        return data[: t.end()] + b" " + data[t.start() : t.end()] + data[t.end() :]
    if op == 2:
        words = [
            b"_",
            b"x",
            b"points",
            b"ascii",
            b"binary",
            b"binary_compressed",
            b"F",
            b"U",
            b"I",
            b"list",
            b"uchar",
            b"double",
            b"(",
            b"{",
            b"'<f8'",
            b"True",
            b"object",
            b"O",
        ]
        return data[: t.start()] + rng.choice(words) + data[t.end() :]
    lines = data[:end].split(b"\n")
    i = rng.randrange(len(lines))
    lines.insert(i, lines[rng.randrange(len(lines))])
    return b"\n".join(lines) + data[end:]


def m_word(data: bytes, rng) -> bytes:
    """Overwrite an aligned 2/4/8-byte word with an interesting integer (binary sizes, tags)."""
    if len(data) < 8:
        return m_bytes(data, rng)
    width = rng.choice([2, 4, 8])
    fmt = {2: "H", 4: "I", 8: "Q"}[width]
    limit = 2 ** (8 * width) - 1
    value = min(abs(rng.choice(INTERESTING)), limit)
    value = value if rng.randrange(3) else rng.randrange(limit + 1)
    off = rng.randrange(0, (len(data) - width) // width + 1) * width
    order = rng.choice("<>")
    return data[:off] + struct.pack(order + fmt, value) + data[off + width :]


def m_bytes(data: bytes, rng) -> bytes:
    """Flip bits, set bytes, insert, delete or duplicate a chunk."""
    b = bytearray(data)
    op = rng.randrange(5)
    if not b:
        return bytes([rng.randrange(256)])
    i = rng.randrange(len(b))
    if op == 0:
        for _ in range(1 + rng.randrange(4)):
            j = rng.randrange(len(b))
            b[j] ^= 1 << rng.randrange(8)
    elif op == 1:
        b[i] = rng.choice([0, 0xFF, 0x7F, 0x80, ord("\n"), ord(" "), ord("-"), ord("9")])
    elif op == 2:
        b[i:i] = bytes(rng.randrange(256) for _ in range(1 + rng.randrange(16)))
    elif op == 3:
        del b[i : i + 1 + rng.randrange(64)]
    else:
        n = 1 + rng.randrange(min(len(b), 256))
        b[i:i] = b[rng.randrange(len(b)) :][:n]
    return bytes(b)


def m_truncate(data: bytes, rng) -> bytes:
    """Cut the file short (anywhere; often just after the header)."""
    if len(data) < 2:
        return data
    cut = _header_end(data) if rng.randrange(3) == 0 else rng.randrange(1, len(data))
    return data[: max(1, cut)]


def m_png_ihdr(data: bytes, rng) -> bytes:
    """Rewrite the PNG IHDR (width, height, bit depth, colour type) and fix its CRC."""
    if not data.startswith(b"\x89PNG") or len(data) < 33:
        return m_word(data, rng)
    w, h, depth, colour = struct.unpack(">IIBB", data[16:26])
    field = rng.randrange(4)
    if field < 2:
        value = rng.choice([0, 1, 7700, 20000, 65535, 100000, 2**31 - 1, 2**32 - 1])
        w, h = (value, h) if field == 0 else (w, value)
    elif field == 2:
        depth = rng.choice([1, 2, 4, 8, 16, 32, 0])
    else:
        colour = rng.choice([0, 2, 3, 4, 6, 7])
    chunk = b"IHDR" + struct.pack(">IIBB", w, h, depth, colour) + data[26:29]
    return data[:12] + chunk + struct.pack(">I", zlib.crc32(chunk)) + data[33:]


def m_zip_field(data: bytes, rng) -> bytes:
    """Rewrite a size, flag, method or CRC field of a zip local or central header."""
    heads = [(m.start(), m.group()) for m in re.finditer(rb"PK\x03\x04|PK\x01\x02", data)]
    if not heads:
        return m_word(data, rng)
    off, sig = rng.choice(heads)
    # (offset in the header, width): flags, method, crc, compressed size, uncompressed size
    fields = (
        [(6, 2), (8, 2), (14, 4), (18, 4), (22, 4), (26, 2)]
        if sig == b"PK\x03\x04"
        else [(8, 2), (10, 2), (16, 4), (20, 4), (24, 4), (28, 2), (42, 4)]
    )
    pos, width = rng.choice(fields)
    limit = 2 ** (8 * width) - 1
    value = rng.choice([0, 1, 8, 12, 14, 99, limit, limit // 2, rng.randrange(limit + 1)])
    fmt = "<H" if width == 2 else "<I"
    at = off + pos
    return data[:at] + struct.pack(fmt, value) + data[at + width :]


def m_tiff_tag(data: bytes, rng) -> bytes:
    """Rewrite the value of one tag of the first TIFF IFD (sizes, strips, compression)."""
    if data[:2] not in (b"II", b"MM") or len(data) < 16:
        return m_word(data, rng)
    order = "<" if data[:2] == b"II" else ">"
    ifd = struct.unpack(order + "I", data[4:8])[0]
    if ifd + 2 > len(data):
        return m_word(data, rng)
    n = struct.unpack(order + "H", data[ifd : ifd + 2])[0]
    entries = [ifd + 2 + 12 * i for i in range(n) if ifd + 14 + 12 * i <= len(data)]
    if not entries:
        return m_word(data, rng)
    at = rng.choice(entries)
    part = rng.randrange(3)
    if part == 0:  # the value / offset
        value = rng.choice([0, 1, 2, 5, 8, 16, 100, 65535, 2**31, 2**32 - 1, 10**6])
        return data[: at + 8] + struct.pack(order + "I", value) + data[at + 12 :]
    if part == 1:  # the count
        value = rng.choice([0, 1, 2, 3, 1000, 2**20, 2**32 - 1])
        return data[: at + 4] + struct.pack(order + "I", value) + data[at + 8 :]
    value = rng.choice([0, 1, 2, 3, 4, 5, 7, 16, 17])  # the type
    return data[: at + 2] + struct.pack(order + "H", value) + data[at + 4 :]


def m_pcd_compressed(data: bytes, rng) -> bytes:
    """Rewrite the compressed / uncompressed sizes after a binary_compressed DATA line."""
    i = data.find(b"DATA binary_compressed\n")
    if i < 0:
        return m_header_number(data, rng)
    at = i + len(b"DATA binary_compressed\n") + 4 * rng.randrange(2)
    value = rng.choice([0, 1, 8, 2**16, 2**31, 2**32 - 1, rng.randrange(2**32)])
    return data[:at] + struct.pack("<I", value) + data[at + 4 :]


#: LAS 1.2-1.4 public header fields: (offset, struct format) of the version, header size,
#: offset to point data, VLR count, point format, record length, legacy point count, scale
#: and offset of x, and (1.4) the 64-bit point count.
LAS_HEADER_FIELDS = [
    (24, "<B"),
    (25, "<B"),
    (94, "<H"),
    (96, "<I"),
    (100, "<I"),
    (104, "<B"),
    (105, "<H"),
    (107, "<I"),
    (131, "<d"),
    (155, "<d"),
    (247, "<Q"),
]


def m_las_header(data: bytes, rng) -> bytes:
    """Rewrite one field of a LAS public header (sizes, counts, point format, scale)."""
    if not data.startswith(b"LASF") or len(data) < 227:
        return m_word(data, rng)
    at, fmt = rng.choice(
        [f for f in LAS_HEADER_FIELDS if f[0] + struct.calcsize(f[1]) <= len(data)]
    )
    if fmt == "<d":
        value = rng.choice([0.0, -1.0, 1e-300, 1e300, float("nan"), float("inf"), 1e-3])
    else:
        limit = 2 ** (8 * struct.calcsize(fmt)) - 1
        value = min(
            limit,
            rng.choice(
                [
                    0,
                    1,
                    2,
                    3,
                    5,
                    6,
                    10,
                    11,
                    99,
                    227,
                    375,
                    2**31,
                    2**32 - 1,
                    2**40,
                    limit,
                    rng.randrange(limit + 1),
                ]
            ),
        )
    return data[:at] + struct.pack(fmt, value) + data[at + struct.calcsize(fmt) :]


MUTATORS = {
    "header-number": m_header_number,
    "header-token": m_header_token,
    "word": m_word,
    "bytes": m_bytes,
    "truncate": m_truncate,
    "png-ihdr": m_png_ihdr,
    "zip-field": m_zip_field,
    "tiff-tag": m_tiff_tag,
    "pcd-compressed": m_pcd_compressed,
    "las-header": m_las_header,
}
#: Which mutators fit which seed (every seed also gets the generic ones).
TARGETED = {
    ".png": ["png-ihdr"],
    ".npz": ["zip-field"],
    ".tif": ["tiff-tag"],
    ".pcd": ["pcd-compressed"],
    ".las": ["las-header"],
    ".laz": ["las-header"],
}


def mutators_for(name: str) -> list[str]:
    ext = Path(name).suffix
    generic = ["header-number", "header-token", "word", "bytes", "truncate"]
    return generic + TARGETED.get(ext, []) * 3  # the targeted ones more often


def mutate(name: str, data: bytes, rng, *, rounds: int | None = None) -> tuple[bytes, list[str]]:
    """Apply 1-3 mutations fitting ``name`` to ``data``; ``rng`` needs ``randrange``/``choice``."""
    rounds = 1 + rng.randrange(3) if rounds is None else rounds
    used = []
    for _ in range(rounds):
        which = rng.choice(mutators_for(name))
        data = MUTATORS[which](data, rng)
        used.append(which)
    return data, used


# --- reading one input and judging the outcome ----------------------------------------------


def read_one(path: Path, max_points: int | None = None):
    """Read ``path`` with the reader its extension picks (depth images with fixed intrinsics)."""
    from curvskel.io import Intrinsics, read_cloud, read_intrinsics

    if path.suffix in (".json", ".xml"):
        return read_intrinsics(path)
    intr = Intrinsics(525.0, 525.0, 3.5, 2.5) if path.suffix in (".png", ".tif") else None
    return read_cloud(path, intrinsics=intr, max_points=max_points)


def check_result(result) -> None:
    """Raise ``AssertionError`` unless ``result`` is a sound PointCloud or Intrinsics."""
    from curvskel import PointCloud
    from curvskel.io import Intrinsics

    if isinstance(result, Intrinsics):
        # depth_scale None: taken from the image's data type when it is read
        assert (
            result.fx > 0
            and result.fy > 0
            and (result.depth_scale is None or result.depth_scale > 0)
        )
        return
    assert isinstance(result, PointCloud), type(result)
    pts = result.points
    assert pts.ndim == 2 and pts.shape[1] == 3 and pts.dtype == np.float64
    assert result.n_points == len(pts) >= 1 and result.n_valid >= 1
    if result.organized:
        h, w = result.shape
        assert h * w == len(pts)
    else:
        assert np.isfinite(pts).all()
    for values in result.fields.values():
        assert len(values) == len(pts)


def classify(exc: BaseException | None) -> str:
    """The outcome class of a read that raised ``exc`` (``None``: it returned)."""
    from curvskel.errors import CurvskelError

    if exc is None:
        return "ok"
    if isinstance(exc, MemoryError):
        return "MemoryError"
    if isinstance(exc, CurvskelError):
        message = str(exc)
        if "\n" in message or "\r" in message:
            return "multi-line message"
        if "needs more memory than is available" in message:
            return "MemoryError (reported)"
        return "our error"


def cause(exc: BaseException | None) -> str | None:
    """The dependency exception our error wraps, when it came through the boundary's fallback."""
    from curvskel.errors import CurvskelError

    if (
        isinstance(exc, CurvskelError)
        and exc.__cause__ is not None
        and "is not a readable" in str(exc)
    ):
        return type(exc.__cause__).__name__
    return None
    return f"traceback: {type(exc).__name__}"


def _worker() -> None:  # pragma: no cover - runs in the campaign's subprocess
    """Read paths from stdin, one a line; answer one JSON line each."""
    import logging
    import resource
    import warnings

    import curvskel.io  # noqa: F401  (imports before the limit is set)

    logging.disable(logging.WARNING)  # tifffile logs every malformed tag it meets

    limit_gib = float(os.environ.get("CURVSKEL_FUZZ_GIB", "2"))
    with open("/proc/self/status") as fh:
        vm = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize"))
    limit = vm + int(limit_gib * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    print(json.dumps({"ready": True, "rlimit_as": limit, "baseline": vm}), flush=True)
    for line in sys.stdin:
        path = Path(line.strip())
        start = time.perf_counter()
        exc = None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = read_one(path)
            check_result(result)
        except BaseException as e:  # noqa: BLE001 - classifying everything is the point
            exc = e
        outcome = classify(exc)
        detail = "" if exc is None else f"{type(exc).__name__}: {str(exc)[:300]}"
        wrapped = cause(exc)
        del exc
        print(
            json.dumps(
                {
                    "outcome": outcome,
                    "seconds": time.perf_counter() - start,
                    "detail": detail,
                    "wrapped": wrapped,
                }
            ),
            flush=True,
        )


class _Worker:
    def __init__(self, gib: float):
        env = dict(os.environ, CURVSKEL_FUZZ_GIB=str(gib))
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import sys; sys.path.insert(0, 'tests'); import fuzz; fuzz._worker()",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
            cwd=Path(__file__).resolve().parents[1],
        )
        self.info = json.loads(self.proc.stdout.readline())

    def ask(self, path: Path, timeout: float) -> dict:
        import selectors

        self.proc.stdin.write(f"{path}\n")
        self.proc.stdin.flush()
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout):
            self.close()
            return {"outcome": "timeout", "seconds": timeout, "detail": ""}
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            return {"outcome": f"crash (exit {code})", "seconds": 0.0, "detail": ""}
        return json.loads(line)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def campaign(
    minutes: float,
    *,
    seed: int = 0,
    timeout: float = 10.0,
    gib: float = 2.0,
    out: Path | None = None,
) -> dict:
    """Mutate every seed in turn until ``minutes`` are up; return the counts (and write them)."""
    root = Path(__file__).resolve().parents[1]
    out = root / "benchmarks" / "tools" / "fuzz.md" if out is None else out
    keep = root / "benchmarks" / "fuzz_failures"
    rng = random.Random(seed)
    corpus = seeds()
    names = sorted(corpus)
    counts: dict[str, Counter] = {}
    slowest: dict[str, float] = {}
    wrapped: dict[str, Counter] = {}
    failures = []
    worker = _Worker(gib)
    info = worker.info
    start = time.monotonic()
    tried = 0
    with tempfile.TemporaryDirectory() as tmp:
        while time.monotonic() - start < minutes * 60:
            name = names[tried % len(names)]
            data, used = mutate(name, corpus[name], rng)
            path = Path(tmp) / f"input{Path(name).suffix}"
            path.write_bytes(data)
            if not worker.alive():
                worker = _Worker(gib)
            answer = worker.ask(path, timeout)
            if answer["outcome"] in ("ok", "our error") and answer["seconds"] > SLOW:
                answer["outcome"] = f"slow (> {SLOW:g} s)"
            if answer["outcome"].startswith(("timeout", "crash")):
                worker.close()
            fmt = FORMAT_OF[Path(name).suffix]
            counts.setdefault(fmt, Counter())[answer["outcome"]] += 1
            if answer.get("wrapped"):
                wrapped.setdefault(fmt, Counter())[answer["wrapped"]] += 1
            slowest[fmt] = max(slowest.get(fmt, 0.0), answer["seconds"])
            if answer["outcome"] not in ("ok", "our error"):
                keep.mkdir(parents=True, exist_ok=True)
                kept = keep / f"{len(failures):04d}_{name}"
                kept.write_bytes(data)
                failures.append({"file": kept.name, "seed": name, "mutations": used, **answer})
            tried += 1
    worker.close()
    elapsed = time.monotonic() - start
    result = {
        "inputs": tried,
        "seconds": elapsed,
        "counts": {k: dict(v) for k, v in counts.items()},
        "wrapped": {k: dict(v) for k, v in wrapped.items()},
        "slowest": slowest,
        "failures": failures,
        "rlimit_as": info["rlimit_as"],
        "baseline": info["baseline"],
        "timeout": timeout,
        "seed": seed,
    }
    out.write_text(_report(result))
    return result


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(
                line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")
            )
    except (OSError, StopIteration):
        pass
    try:
        with open("/proc/meminfo") as fh:
            mem = int(fh.readline().split()[1]) / 2**20
    except (OSError, ValueError, IndexError):
        mem = float("nan")
    return f"{cpu}, {os.cpu_count()} cores, {mem:.1f} GiB, Python {platform.python_version()}"


def _report(r: dict) -> str:
    import curvskel

    classes = ["ok", "our error"]
    for c in r["counts"].values():
        for k in c:
            if k not in classes:
                classes.append(k)
    bad = [c for c in classes if c not in ("ok", "our error")]
    lines = [
        "# Fuzz campaign of the readers",
        "",
        f"`python -m tests.fuzz --minutes {r['seconds'] / 60:.0f}` (seed {r['seed']}), "
        f"{time.strftime('%Y-%m-%d %H:%M %Z')}, curvskel {curvskel.__version__}, on {_machine()}.",
        "",
        f"{r['inputs']} mutated inputs in {r['seconds'] / 60:.1f} min, read by a worker process "
        f"limited to {r['rlimit_as'] / 2**30:.2f} GiB of address space (RLIMIT_AS: "
        f"{r['baseline'] / 2**30:.2f} GiB after imports + 2 GiB), {r['timeout']:g} s per input. "
        "Outcome classes: *ok* (a sound PointCloud / Intrinsics), *our error* (a one-line "
        "CloudFormatError / IntrinsicsError), and the failure classes: a multi-line message, "
        "another exception's traceback (by type), MemoryError (raw, or reported as ours), "
        f"slow (ended, but after more than {SLOW:g} s), timeout, crash (the worker killed, e.g. "
        "by the limit).",
        "",
        "| reader | inputs | " + " | ".join(classes) + " | slowest (s) |",
        "|---|---:|" + "---:|" * len(classes) + "---:|",
    ]
    for fmt in sorted(r["counts"]):
        c = r["counts"][fmt]
        lines.append(
            f"| {fmt} | {sum(c.values())} | "
            + " | ".join(str(c.get(k, 0)) for k in classes)
            + f" | {r['slowest'][fmt]:.2f} |"
        )
    total = Counter()
    for c in r["counts"].values():
        total.update(c)
    lines.append(
        f"| **all** | {sum(total.values())} | "
        + " | ".join(str(total.get(k, 0)) for k in classes)
        + f" | {max(r['slowest'].values()):.2f} |"
    )
    lines.append("")
    lines.append(
        "Of the *our error* outcomes, those that came through the error boundary's fallback "
        "(a dependency's exception reworded as one line naming the file and what a valid "
        "file is, rather than a check of our own that names the exact field), by the "
        "exception wrapped:"
    )
    lines.append("")
    for fmt in sorted(r["wrapped"]):
        items = sorted(r["wrapped"][fmt].items(), key=lambda kv: -kv[1])
        lines.append(f"- {fmt}: " + ", ".join(f"{k} {v}" for k, v in items))
    if not r["wrapped"]:
        lines.append("- none")
    lines.append("")
    if bad:
        lines.append("Failures (inputs kept in `benchmarks/fuzz_failures/`):")
        lines.append("")
        for f in r["failures"][:50]:
            lines.append(
                f"- `{f['file']}` ({', '.join(f['mutations'])}): {f['outcome']} {f['detail'][:200]}"
            )
    else:
        lines.append("No input ended in a failure class.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tests.fuzz", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds per input")
    parser.add_argument("--gib", type=float, default=2.0, help="address space above the baseline")
    parser.add_argument(
        "--out", type=Path, default=None, help="report (default benchmarks/tools/fuzz.md)"
    )
    args = parser.parse_args(argv)
    r = campaign(args.minutes, seed=args.seed, timeout=args.timeout, gib=args.gib, out=args.out)
    total = Counter()
    for c in r["counts"].values():
        total.update(c)
    print(f"{r['inputs']} inputs in {r['seconds']:.0f} s: {dict(total)}")
    return 0 if set(total) <= {"ok", "our error"} else 1


if __name__ == "__main__":
    sys.exit(main())
