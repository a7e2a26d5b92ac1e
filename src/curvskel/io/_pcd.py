"""Reader for PCL's PCD format (VERSION .5 and 0.7; ascii, binary, binary_compressed).

The header parser is our own: ``pypcd4`` rejects ``VERSION .5`` headers and
old files omit lines that PCL itself fills with defaults. The format is
described in PCL's "The PCD (Point Cloud Data) file format" tutorial [1]_.

References
----------
.. [1] Point Cloud Library, "The PCD (Point Cloud Data) file format",
       https://pointclouds.org/documentation/tutorials/pcd_file_format.html
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from ..cloud import PointCloud
from ..errors import CloudFormatError, CurvskelWarning
from ._common import (
    check_bytes_present,
    check_file,
    check_point_budget,
    check_units,
    file_errors,
    organized_cloud,
    read_bytes,
    resolve_max_points,
    unpack_rgb,
    unstructured_cloud,
)

__all__ = ["read_pcd"]

#: Longest header we look through for the ``DATA`` line before giving up.
_MAX_HEADER_BYTES = 1 << 16

_KINDS = {"F": "f", "I": "i", "U": "u"}
_SIZES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}
_DATA_KINDS = ("ascii", "binary", "binary_compressed")
#: PCL stores COUNT in a C int.
_MAX_COUNT = 2**31 - 1
#: LZF's longest back-reference copies 264 bytes for 3 bytes of input, so a block never
#: decompresses to more than 88 times its size: a header claiming more is lying.
_LZF_MAX_RATIO = 88
#: What the error messages say a valid file holds.
_VALID = (
    "a PCL PCD file: header lines FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, POINTS, "
    "DATA ascii|binary|binary_compressed, then the points"
)


@dataclass(frozen=True)
class _Header:
    fields: tuple[str, ...]
    sizes: tuple[int, ...]
    types: tuple[str, ...]
    counts: tuple[int, ...]
    width: int
    height: int
    points: int
    viewpoint: tuple[float, ...] | None
    data: str
    data_offset: int

    @property
    def record_size(self) -> int:
        """Bytes of one point (computed in Python ints: no numpy dtype of absurd size)."""
        return sum(size * count for size, count in zip(self.sizes, self.counts, strict=True))

    @property
    def names(self) -> tuple[str, ...]:
        """Field names with each padding ``_`` renamed to a name no other field has."""
        taken, out = set(self.fields), []
        for i, name in enumerate(self.fields):
            if name == "_":
                name = f"_pad{i}"
                while name in taken:
                    name = "_" + name
                taken.add(name)
            out.append(name)
        return tuple(out)

    @property
    def padding(self) -> frozenset[str]:
        return frozenset(n for n, f in zip(self.names, self.fields, strict=True) if f == "_")

    def dtype(self) -> np.dtype:
        """Little-endian structured dtype of one point."""
        formats = []
        for size, kind, count in zip(self.sizes, self.types, self.counts, strict=True):
            base = f"<{_KINDS[kind]}{size}"
            formats.append(base if count == 1 else (base, (count,)))
        return np.dtype({"names": list(self.names), "formats": formats})


def read_pcd(path, *, units: str = "m", max_points: int | None = None) -> PointCloud:
    """Read a PCL ``.pcd`` file.

    Parameters
    ----------
    path : str or os.PathLike
        The file to read.
    units : str, optional
        Length unit of the coordinates (PCD has no unit field; PCL uses metres).
    max_points : int, optional
        Point budget: a header announcing more points is refused before
        anything is allocated. Default :data:`DEFAULT_MAX_POINTS` (200 M).

    Returns
    -------
    PointCloud
        Organized ``(HEIGHT, WIDTH)`` when ``HEIGHT > 1`` (NaN points become
        invalid pixels), unstructured otherwise (non-finite points dropped with
        a warning). Every field other than ``x``, ``y``, ``z`` and padding
        ``_`` is kept in ``fields`` with its file dtype, shape ``(N,)`` or
        ``(N, COUNT)``; a packed ``rgb``/``rgba`` is kept and also unpacked to
        ``red``, ``green``, ``blue`` (uint8). ``viewpoint`` is the translation
        part of ``VIEWPOINT``.

    Raises
    ------
    CloudFormatError
        If the file is missing, empty, has a malformed header (unknown
        ``DATA`` kind, ``POINTS != WIDTH * HEIGHT``, missing ``x``/``y``/``z``,
        unsupported TYPE/SIZE, ``COUNT`` beyond a C int), announces more points
        than ``max_points`` or more bytes than it holds, or is corrupt in any
        other way; always with a one-line message.

    Notes
    -----
    Header defaults follow PCL for old (``VERSION .5``) files: ``TYPE F``,
    ``SIZE 4``, ``COUNT 1``, ``HEIGHT 1``, ``WIDTH = POINTS`` (and ``POINTS =
    WIDTH * HEIGHT`` when ``POINTS`` is absent). ``COLUMNS`` is accepted as an
    old spelling of ``FIELDS``. Binary data is little-endian and stored point
    by point; ``binary_compressed`` data is two ``uint32`` (compressed size,
    uncompressed size) followed by an LZF block which decompresses to the
    fields one after the other (all of field 1, then all of field 2, ...).
    In ascii files a float ``rgb`` written as an integer (PCL >= 1.8 writes the
    packed word as ``uint32`` text) is read back as those bits, so it unpacks
    to the same colour as a binary file. The orientation quaternion of
    ``VIEWPOINT`` is not applied to the points
    (PCL does not apply it either; many OpenNI files carry ``0 0 0 0 1 0 0``,
    a 180 degree turn about x, while their points are in the camera frame).
    """
    units = check_units(units)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    with file_errors(source, "PCD", _VALID):
        return _read_pcd(read_bytes(p), source, units, limit)


def _read_pcd(raw: bytes, source: str, units: str, max_points: int) -> PointCloud:
    header = _parse_header(raw, source, max_points)
    body = memoryview(raw)[header.data_offset :]
    if header.data == "ascii":
        first_line = raw.count(b"\n", 0, header.data_offset) + 1
        columns = _read_ascii(bytes(body), header, source, first_line)
    elif header.data == "binary":
        columns = _read_binary(body, header, source)
    else:
        columns = _read_compressed(body, header, source)

    points = np.column_stack([columns[c].astype(np.float64) for c in ("x", "y", "z")])
    fields = {
        name: values
        for name, values in columns.items()
        if name not in ("x", "y", "z") and name not in header.padding
    }
    fields = unpack_rgb(fields)
    vp = header.viewpoint
    if header.height > 1:
        return organized_cloud(
            points,
            (header.height, header.width),
            fields,
            source=source,
            units=units,
            viewpoint=(0.0, 0.0, 0.0) if vp is None else vp[:3],
        )
    # every PCD writer puts the default VIEWPOINT 0 0 0 1 0 0 0 in the header: for an
    # unorganized cloud it says nothing about where the sensor was
    said = vp[:3] if vp is not None and tuple(vp) != _DEFAULT_VIEWPOINT else None
    return unstructured_cloud(points, fields, source=source, units=units, viewpoint=said)


_DEFAULT_VIEWPOINT = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def _parse_header(raw: bytes, source: str, max_points: int) -> _Header:
    entries, data_offset = _header_entries(raw, source)
    fields, sizes, types, counts = _field_layout(entries, source)
    width, height, npoints = _point_counts(entries, source, max_points)
    return _Header(
        tuple(fields),
        tuple(sizes),
        tuple(types),
        tuple(counts),
        width,
        height,
        npoints,
        _viewpoint(entries, source),
        _data_kind(entries, source),
        data_offset,
    )


def _header_entries(raw: bytes, source: str) -> tuple[dict[str, list[str]], int]:
    """The header's lines (key -> values, COLUMNS read as FIELDS) and where the data start."""
    entries: dict[str, list[str]] = {}
    offset = 0
    data_offset = None
    while offset < min(len(raw), _MAX_HEADER_BYTES):
        end = raw.find(b"\n", offset)
        end = len(raw) if end < 0 else end + 1
        line = raw[offset:end].decode("ascii", errors="replace").strip()
        offset = end
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        key = key.upper()
        if key == "COLUMNS":
            key = "FIELDS"
        entries[key] = values
        if key == "DATA":
            data_offset = offset
            break
    if data_offset is None:
        raise CloudFormatError(
            f"{source!r} is not a PCD file: no 'DATA' line in its header "
            f"(looked through the first {min(len(raw), _MAX_HEADER_BYTES)} bytes)"
        )
    return entries, data_offset


def _ints(entries, key: str, source: str) -> list[int] | None:
    if key not in entries:
        return None
    try:
        return [int(v) for v in entries[key]]
    except ValueError:
        raise CloudFormatError(
            f"{source!r}: header line {key} must hold integers; got {' '.join(entries[key])!r}"
        ) from None


def _one_int(entries, key: str, source: str) -> int | None:
    values = _ints(entries, key, source)
    if values is not None and len(values) != 1:
        raise CloudFormatError(
            f"{source!r}: header line {key} must hold one integer; got "
            f"{' '.join(entries[key]) or 'nothing'!r}"
        )
    return None if values is None else values[0]


def _field_layout(entries, source: str):
    """FIELDS, SIZE, TYPE and COUNT (PCL's defaults where absent), checked: supported types,
    distinct names, x, y and z of one value each."""
    fields = entries.get("FIELDS")
    if not fields:
        raise CloudFormatError(f"{source!r}: PCD header has no FIELDS line")
    n = len(fields)
    sizes, counts = _ints(entries, "SIZE", source), _ints(entries, "COUNT", source)
    types = [t.upper() for t in entries["TYPE"]] if "TYPE" in entries else None
    sizes = [4] * n if sizes is None else sizes
    counts = [1] * n if counts is None else counts
    types = ["F"] * n if types is None else types
    for key, values in (("SIZE", sizes), ("TYPE", types), ("COUNT", counts)):
        if len(values) != n:
            raise CloudFormatError(
                f"{source!r}: PCD header lists {n} FIELDS ({' '.join(fields)}) but {len(values)} "
                f"{key} entries"
            )
    for name, size, kind, count in zip(fields, sizes, types, counts, strict=True):
        if kind not in _SIZES or size not in _SIZES[kind]:
            raise CloudFormatError(
                f"{source!r}: field {name!r} has unsupported TYPE {kind} SIZE {size}; expected "
                f"F with SIZE 4/8, or I/U with SIZE 1/2/4/8"
            )
        if not 1 <= count <= _MAX_COUNT:
            raise CloudFormatError(
                f"{source!r}: field {name!r} has COUNT {count}; expected 1 to {_MAX_COUNT} (a C int)"
            )
    named = [f for f in fields if f != "_"]
    if len(set(named)) != len(named):
        raise CloudFormatError(f"{source!r}: PCD header repeats a field name: {' '.join(fields)}")
    for axis in ("x", "y", "z"):
        if axis not in fields:
            raise CloudFormatError(
                f"{source!r}: PCD file has no {axis!r} field; fields are {' '.join(fields)}"
            )
        if counts[fields.index(axis)] != 1:
            raise CloudFormatError(f"{source!r}: field {axis!r} must have COUNT 1")
    return fields, sizes, types, counts


def _point_counts(entries, source: str, max_points: int) -> tuple[int, int, int]:
    """WIDTH, HEIGHT and POINTS, consistent and within the point budget."""
    width, height, npoints = (_one_int(entries, k, source) for k in ("WIDTH", "HEIGHT", "POINTS"))
    height = 1 if height is None else height
    if npoints is None:
        if width is None:
            raise CloudFormatError(f"{source!r}: PCD header has neither POINTS nor WIDTH")
        npoints = width * height
    width = npoints // max(height, 1) if width is None else width
    if width < 0 or height < 1 or npoints < 0:
        raise CloudFormatError(
            f"{source!r}: PCD header has WIDTH {width}, HEIGHT {height}, POINTS {npoints}; "
            f"expected WIDTH >= 0, HEIGHT >= 1"
        )
    if npoints != width * height:
        raise CloudFormatError(
            f"{source!r}: PCD header says POINTS {npoints} but WIDTH x HEIGHT = {width} x {height} "
            f"= {width * height}"
        )
    if npoints == 0:
        raise CloudFormatError(f"{source!r}: PCD header says POINTS 0; the file holds no points")
    check_point_budget(npoints, max_points, source, "the PCD header's POINTS")
    return width, height, npoints


def _viewpoint(entries, source: str):
    viewpoint = None
    if "VIEWPOINT" in entries:
        try:
            viewpoint = tuple(float(v) for v in entries["VIEWPOINT"])
        except ValueError:
            viewpoint = ()
        if len(viewpoint) != 7:
            raise CloudFormatError(
                f"{source!r}: VIEWPOINT must hold 7 numbers (tx ty tz qw qx qy qz); got "
                f"{' '.join(entries['VIEWPOINT'])!r}"
            )
    return viewpoint


def _data_kind(entries, source: str) -> str:
    data = entries["DATA"][0].lower() if entries["DATA"] else ""
    if data not in _DATA_KINDS:
        raise CloudFormatError(
            f"{source!r}: unknown PCD DATA kind {data!r}; expected one of {', '.join(_DATA_KINDS)}"
        )
    return data


def _split_columns(records: np.ndarray) -> dict[str, np.ndarray]:
    """Per-field native-endian arrays (copies, so nothing aliases the file buffer)."""
    out = {}
    for name in records.dtype.names or ():
        values = records[name]
        out[name] = np.array(values, dtype=values.dtype.base.newbyteorder("="), copy=True)
    return out


def _read_binary(body: memoryview, header: _Header, source: str) -> dict[str, np.ndarray]:
    size = header.record_size
    need = header.points * size
    if len(body) < need:
        raise CloudFormatError(
            f"{source!r} is truncated: DATA binary with POINTS {header.points} x "
            f"{size} bytes per point needs {need} bytes after the header; found "
            f"{len(body)} (about {len(body) // size} points)"
        )
    dtype = header.dtype()
    records = np.frombuffer(body, dtype=dtype, count=header.points)
    return _split_columns(records)


def _read_compressed(body: memoryview, header: _Header, source: str) -> dict[str, np.ndarray]:
    import lzf  # python-neo-lzf, a hard dependency of curvskel

    if len(body) < 8:
        raise CloudFormatError(
            f"{source!r} is truncated: DATA binary_compressed needs an 8-byte size prefix after "
            f"the header; found {len(body)} bytes"
        )
    compressed_size, uncompressed_size = struct.unpack("<II", body[:8])
    expected = header.points * header.record_size
    if uncompressed_size != expected:
        raise CloudFormatError(
            f"{source!r} is corrupt: binary_compressed block says {uncompressed_size} uncompressed "
            f"bytes but POINTS {header.points} x {header.record_size} bytes per point = {expected}"
        )
    if len(body) - 8 < compressed_size:
        raise CloudFormatError(
            f"{source!r} is truncated: binary_compressed block says {compressed_size} compressed "
            f"bytes; found {len(body) - 8}"
        )
    if uncompressed_size > _LZF_MAX_RATIO * compressed_size:
        raise CloudFormatError(
            f"{source!r} is corrupt: binary_compressed block says {compressed_size} compressed bytes "
            f"hold {uncompressed_size}; LZF expands at most {_LZF_MAX_RATIO}-fold, so a valid block "
            f"of that size holds at most {_LZF_MAX_RATIO * compressed_size}"
        )
    dtype = header.dtype()
    try:
        data = lzf.decompress(bytes(body[8 : 8 + compressed_size]), uncompressed_size)
    except ValueError as exc:
        raise CloudFormatError(
            f"{source!r} is truncated or corrupt: LZF decompression failed ({exc})"
        ) from exc
    if data is None or len(data) != uncompressed_size:
        found = 0 if data is None else len(data)
        raise CloudFormatError(
            f"{source!r} is truncated or corrupt: LZF block decompressed to {found} bytes; "
            f"expected {uncompressed_size}"
        )
    out, start = {}, 0
    for name, (ftype, *_) in (dtype.fields or {}).items():
        stop = start + header.points * ftype.itemsize
        count = header.points * (ftype.itemsize // ftype.base.itemsize)
        values = np.frombuffer(data, dtype=ftype.base, count=count, offset=start)
        values = values.reshape((header.points, *ftype.shape))
        out[name] = np.array(values, dtype=ftype.base.newbyteorder("="), copy=True)
        start = stop
    return out


def _read_ascii(
    body: bytes, header: _Header, source: str, first_line: int
) -> dict[str, np.ndarray]:
    ncols = sum(header.counts)
    # every value takes at least a digit and a separator
    check_bytes_present(
        header.points * ncols * 2 - 1,
        len(body),
        source,
        f"DATA ascii with POINTS {header.points} of {ncols} values each",
    )
    text = body.decode("ascii", errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if len(lines) < header.points:
        raise CloudFormatError(
            f"{source!r} is truncated: DATA ascii with POINTS {header.points} needs "
            f"{header.points} data lines; found {len(lines)}"
        )
    if len(lines) > header.points:
        warnings.warn(
            f"{source!r}: {len(lines) - header.points} lines after the {header.points} points "
            f"the header announces were ignored",
            CurvskelWarning,
            stacklevel=3,
        )
        lines = lines[: header.points]
    tokens = " ".join(lines).split()
    values = None
    if len(tokens) == header.points * ncols:
        try:
            values = np.array(tokens, dtype=np.float64).reshape(header.points, ncols)
        except ValueError:
            pass
    if values is None:
        _raise_bad_ascii(text, ncols, source, first_line)
    out, col = {}, 0
    for name, size, kind, count in zip(
        header.names, header.sizes, header.types, header.counts, strict=True
    ):
        block = values[:, col] if count == 1 else values[:, col : col + count]
        col += count
        if name in ("rgb", "rgba") and kind == "F" and size == 4 and _integer_words(block):
            # PCL >= 1.8 writes a float-packed colour in ascii as its uint32 bit pattern,
            # because opaque colours are NaN as floats; keep the bits, not the number.
            out[name] = block.astype(np.uint32).view(np.float32)
            continue
        out[name] = np.array(block, dtype=np.dtype(f"{_KINDS[kind]}{size}"), copy=True)
    return out


def _integer_words(values: np.ndarray) -> bool:
    """True when ``values`` look like uint32 bit patterns written as integers."""
    return bool(
        values.ndim == 1
        and np.isfinite(values).all()
        and values.max() >= 1
        and values.min() >= 0
        and values.max() < 2**32
        and np.array_equal(values, np.floor(values))
    )


def _raise_bad_ascii(text: str, ncols: int, source: str, first_line: int) -> NoReturn:
    """Locate the first malformed data line (slow path, only on error)."""
    lines = text.splitlines()
    last = max((i for i, ln in enumerate(lines) if ln.strip()), default=-1)
    for i, line in enumerate(lines):
        parts = line.split()
        if not parts:
            continue
        lineno = first_line + i
        if len(parts) < ncols and i == last:
            raise CloudFormatError(
                f"{source!r} is truncated: its last line ({lineno}) has {len(parts)} of the "
                f"{ncols} values of a point"
            )
        if len(parts) != ncols:
            raise CloudFormatError(
                f"{source!r}: line {lineno} has {len(parts)} values; expected {ncols} "
                f"(the sum of COUNT)"
            )
        for token in parts:
            try:
                float(token)
            except ValueError:
                raise CloudFormatError(
                    f"{source!r}: line {lineno} has a non-numeric value {token!r}"
                ) from None
    raise CloudFormatError(f"{source!r}: DATA ascii section could not be parsed as numbers")
