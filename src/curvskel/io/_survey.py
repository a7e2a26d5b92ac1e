"""Survey formats: LAS / LAZ (laspy, with the lazrs backend for LAZ) and E57 (pye57).

Both are optional (``pip install 'curvskel[survey]'``) and imported only when
such a file is read or written.

Coordinates are read exactly as the file defines them: a LAS point is the
integer record ``X`` times the header's ``scale`` plus its ``offset``, computed
in float64 (:math:`x = X s_x + o_x`), so survey coordinates of 10⁵–10⁶ m keep
every digit the file holds (float32 would keep about 6). E57 stores float64
coordinates, or scaled integers that pye57 turns into float64; each scan is
moved into the file's common frame by its pose.
"""

from __future__ import annotations

import dataclasses
import os
import struct
from pathlib import Path

import numpy as np

from ..cloud import PointCloud
from ..errors import CloudFormatError, OutputError
from ._atomic import atomic_write
from ._common import (
    check_bytes_present,
    check_file,
    check_point_budget,
    check_units,
    file_errors,
    one_line,
    resolve_max_points,
    unstructured_cloud,
)

__all__ = ["read_e57", "read_las", "write_las", "LAS_CHUNK_POINTS"]

#: Points per chunk when a LAS/LAZ file is streamed into the cloud's arrays: the
#: raw records of one chunk (about 30 bytes a point) are all that is held besides them.
LAS_CHUNK_POINTS = 1_000_000
#: Smallest coordinate step a LAS file written for a cloud of another format gets
#: (0.1 mm in metres); coarser when the extent would overflow LAS's 32-bit integers.
LAS_DEFAULT_SCALE = 1e-4
_INT32_SPAN = 2_000_000_000

_VALID_LAS = "a LAS 1.0-1.4 file (LASF signature, header, point records) or its LAZ compression"
_VALID_E57 = "an ASTM E2807 E57 file with at least one scan holding cartesianX/Y/Z"
#: LAS dimensions kept as fields (when the point format has them), and their field names.
_LAS_FIELDS = {
    "intensity": "intensity",
    "classification": "classification",
    "return_number": "return_number",
    "number_of_returns": "number_of_returns",
    "gps_time": "gps_time",
    "red": "red",
    "green": "green",
    "blue": "blue",
}
_E57_FIELDS = {
    "intensity": "intensity",
    "colorRed": "red",
    "colorGreen": "green",
    "colorBlue": "blue",
}


def _require(module: str, what: str):
    """Import ``module`` or say which extra provides it (one line)."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"reading and writing {what} needs {module.split('.')[0]}: "
            f"pip install 'curvskel[survey]'"
        ) from exc


def read_las(path, *, units: str = "m", max_points: int | None = None) -> PointCloud:
    """Read a LAS or LAZ file (LAS 1.0-1.4, any point format).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.las`` or ``.laz`` file. LAZ needs the ``lazrs`` backend
        (installed with ``curvskel[survey]``).
    units : str, optional
        Length unit of the coordinates (LAS keeps it in its CRS record, which
        is not interpreted here); default ``"m"``.
    max_points : int, optional
        Point budget: a header announcing more points is refused before
        anything is allocated. Default :data:`DEFAULT_MAX_POINTS` (200 M).

    Returns
    -------
    PointCloud
        Unstructured, points :math:`X s + o` in float64 (see the module
        notes); ``intensity``, ``classification``, ``return_number``,
        ``number_of_returns``, ``gps_time`` and ``red``/``green``/``blue``
        (uint16, LAS's range) as fields when the point format has them.
        ``acquisition`` records the LAS version, point format, scale, offset
        and compression, which :func:`write_las` reuses so that coordinates
        written back are the ones read.

    Raises
    ------
    CloudFormatError
        If the file is missing, empty, not LAS/LAZ, truncated, or announces
        more points than ``max_points``; one line.
    ImportError
        If laspy (or lazrs for a LAZ file) is not installed.

    Notes
    -----
    The file is streamed ``LAS_CHUNK_POINTS`` at a time into preallocated
    arrays, so reading holds one chunk of raw records beside the cloud.
    """
    units = check_units(units)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    laspy = _require("laspy", "LAS/LAZ files")
    _check_las_layout(p, source)
    with file_errors(source, "LAS/LAZ", _VALID_LAS):
        reader = laspy.open(p)
    with reader:
        if reader.header.are_points_compressed and not laspy.LazBackend.detect_available():
            raise ImportError(
                f"{source!r} is LAZ (compressed LAS): reading it needs lazrs; "
                f"pip install 'curvskel[survey]'"
            )
        with file_errors(source, "LAS/LAZ", _VALID_LAS):
            return _read_las(reader, p, source, units, limit)


#: Bytes of a VLR header (LAS 1.4 spec, table 15) and of an extended one (table 23).
_VLR_HEADER, _EVLR_HEADER = 54, 60
#: Bytes of a LAZ chunk-table entry at most (a point count and a byte count, both 64-bit
#: before compression); every chunk also takes at least one byte of point data.
_LAZ_CHUNK_ENTRY = 16


def _check_las_layout(p: Path, source: str) -> None:
    """The sizes a LAS/LAZ header announces, checked against the file before laspy reads it.

    laspy loops over the announced VLR count, and lazrs allocates the announced
    LAZ chunk table and one chunk of records up front (a corrupt count makes
    the first spin for minutes and the second abort the process), so they are
    bounded by the bytes present here: header size, offset to the point data,
    VLRs and EVLRs within the file, and for LAZ a chunk size no larger than the
    points (:func:`_check_laz_chunk_size`) and a chunk table with no more
    entries than the file can hold (``_LAZ_CHUNK_ENTRY`` bytes each).
    """
    size = p.stat().st_size

    def bad(what: str):
        return CloudFormatError(
            f"{source!r} is not a readable LAS/LAZ file ({what}); a valid file is {_VALID_LAS}"
        )

    try:
        with open(p, "rb") as fh:
            head = fh.read(375)
            if len(head) < 227 or head[:4] != b"LASF":
                raise bad(
                    f"it has {'no LASF signature' if head[:4] != b'LASF' else 'a header shorter than 227 bytes'}"
                )
            minor = head[25]
            header_size, data_offset, n_vlrs = struct.unpack_from("<HII", head, 94)
            if head[24] != 1 or minor > 4:
                raise bad(f"its version is {head[24]}.{minor} (1.0-1.4 are read)")
            if not 227 <= header_size <= min(size, data_offset):
                raise bad(
                    f"its header size {header_size} is not between 227 bytes and the offset to the point "
                    f"data ({data_offset}) within the file's {size} bytes"
                )
            if data_offset > size:
                raise bad(
                    f"its point data would start at byte {data_offset}, after the end of the file ({size} bytes)"
                )
            if n_vlrs * _VLR_HEADER > data_offset - header_size:
                raise bad(
                    f"its header announces {n_vlrs} variable-length records, more than the "
                    f"{data_offset - header_size} bytes before the point data can hold"
                )
            if minor >= 4 and len(head) >= 247:
                evlr_start, n_evlrs = struct.unpack_from("<QI", head, 235)
                if n_evlrs and (evlr_start > size or n_evlrs * _EVLR_HEADER > size - evlr_start):
                    raise bad(
                        f"its header announces {n_evlrs} extended variable-length records at byte "
                        f"{evlr_start}, more than the file's {size} bytes hold"
                    )
            if (
                head[104] & 0xC0 and data_offset + 8 <= size
            ):  # LAZ: the compression bits of the point format
                n_points = struct.unpack_from("<I", head, 107)[0]
                if minor >= 4 and len(head) >= 255:
                    n_points = max(n_points, struct.unpack_from("<Q", head, 247)[0])
                _check_laz_chunk_size(fh, header_size, data_offset, n_points, bad)
                fh.seek(data_offset)
                (table,) = struct.unpack("<q", fh.read(8))
                if table == -1:  # written while streaming: the offset is in the file's last 8 bytes
                    fh.seek(size - 8)
                    (table,) = struct.unpack("<q", fh.read(8))
                if data_offset + 8 <= table <= size - 8:
                    fh.seek(table)
                    _version, n_chunks = struct.unpack("<II", fh.read(8))
                    if n_chunks * _LAZ_CHUNK_ENTRY > size:
                        raise bad(
                            f"its LAZ chunk table announces {n_chunks} chunks, more than the file's "
                            f"{size} bytes can hold"
                        )
    except OSError as exc:
        raise CloudFormatError(f"cannot read {source!r}: {exc.strerror or exc}") from None


#: The LasZip VLR's chunk size that says "variable-sized chunks" (their sizes are in the chunk table).
_LAZ_VARIABLE_CHUNKS = 0xFFFFFFFF


def _check_laz_chunk_size(fh, header_size: int, data_offset: int, n_points: int, bad) -> None:
    """lazrs allocates one chunk of decompressed records (chunk size x record length) up front:
    a chunk larger than the file's points (and than a million) is refused, not allocated."""
    fh.seek(header_size)
    vlrs = fh.read(data_offset - header_size)
    at = vlrs.find(b"laszip encoded")  # the VLR's user id, 2 bytes into its 54-byte header
    if at < 2 or at - 2 + _VLR_HEADER + 16 > len(vlrs):
        return  # no LasZip record: laspy says so
    # After compressor ... options
    (chunk,) = struct.unpack_from("<I", vlrs, at - 2 + _VLR_HEADER + 12)
    if chunk != _LAZ_VARIABLE_CHUNKS and chunk > max(n_points, LAS_CHUNK_POINTS):
        raise bad(f"its LAZ chunk size {chunk} is larger than its {n_points} points")


def _read_las(reader, p: Path, source: str, units: str, limit: int) -> PointCloud:
    header = reader.header
    compressed = bool(header.are_points_compressed)
    n = check_point_budget(int(header.point_count), limit, source, "the header's point count")
    if not compressed:
        check_bytes_present(
            n * header.point_format.size,
            p.stat().st_size - header.offset_to_point_data,
            source,
            f"the header's point count ({n} records of {header.point_format.size} bytes)",
        )
    scale = np.asarray(header.scales, dtype=np.float64)
    offset = np.asarray(header.offsets, dtype=np.float64)
    dims = set(header.point_format.dimension_names)
    kept = {name: field for name, field in _LAS_FIELDS.items() if name in dims}
    pts = np.empty((n, 3), dtype=np.float64)
    fields: dict[str, np.ndarray] = {}
    start = 0
    for chunk in reader.chunk_iterator(LAS_CHUNK_POINTS):
        m = len(chunk)
        if start + m > n:
            raise CloudFormatError(
                f"{source!r} holds more point records than its header's point count {n}"
            )
        for axis, raw in enumerate((chunk.X, chunk.Y, chunk.Z)):
            # the LAS definition, in float64: every digit the integers and the scale hold
            pts[start : start + m, axis] = (
                np.asarray(raw, dtype=np.float64) * scale[axis] + offset[axis]
            )
        for name, field in kept.items():
            values = np.asarray(chunk[name])
            if field not in fields:
                fields[field] = np.empty(n, dtype=values.dtype)
            fields[field][start : start + m] = values
        start += m
    if start != n:
        raise CloudFormatError(
            f"{source!r} is truncated: its header announces {n} points but {start} are present"
        )
    acquisition = {
        "format": "laz" if compressed else "las",
        "las_version": f"{header.version.major}.{header.version.minor}",
        "point_format": int(header.point_format.id),
        "scale": scale.tolist(),
        "offset": offset.tolist(),
    }
    cloud = unstructured_cloud(pts, fields, source=source, units=units)
    return dataclasses.replace(cloud, acquisition=acquisition)


def read_e57(path, *, units: str = "m", max_points: int | None = None) -> PointCloud:
    """Read every scan of an E57 file into one cloud in the file's common frame.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.e57`` file.
    units : str, optional
        Length unit of the coordinates (E57 coordinates are metres by the
        standard); default ``"m"``.
    max_points : int, optional
        Point budget for the sum of the scans' point counts, checked on the
        headers before any scan is read.

    Returns
    -------
    PointCloud
        Unstructured, float64 points of all scans, each moved by its pose
        into the common frame; points flagged invalid by
        ``cartesianInvalidState`` are dropped; ``intensity`` and
        ``red``/``green``/``blue`` as fields when every scan has them.
        ``acquisition`` records the number of scans and points per scan.

    Raises
    ------
    CloudFormatError
        If the file is missing, empty, not E57, holds no scan, or holds
        scans without Cartesian coordinates; one line.
    ImportError
        If pye57 is not installed.
    """
    units = check_units(units)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    pye57 = _require("pye57", "E57 files")
    with file_errors(source, "E57", _VALID_E57):
        return _read_e57(pye57, p, source, units, limit)


def _read_e57(pye57, p: Path, source: str, units: str, limit: int) -> PointCloud:
    e57 = pye57.E57(str(p), mode="r")
    try:
        n_scans = int(e57.scan_count)
        if n_scans == 0:
            raise CloudFormatError(f"{source!r} holds no scan; {_VALID_E57}")
        counts = [int(e57.get_header(i).point_count) for i in range(n_scans)]
        check_point_budget(sum(counts), limit, source, f"the point count of its {n_scans} scan(s)")
        parts, field_parts = [], []
        for i in range(n_scans):
            names = set(e57.get_header(i).point_fields)
            missing = [a for a in ("cartesianX", "cartesianY", "cartesianZ") if a not in names]
            if missing:
                raise CloudFormatError(
                    f"{source!r}: scan {i} has no {', '.join(missing)} (spherical coordinates only?); "
                    f"convert it to Cartesian coordinates (e.g. with CloudCompare) first"
                )
            data = e57.read_scan(
                i,
                ignore_missing_fields=True,
                intensity="intensity" in names,
                colors="colorRed" in names,
                row_column=False,
                transform=True,
            )
            xyz = np.column_stack(
                [
                    np.asarray(data[a], dtype=np.float64)
                    for a in ("cartesianX", "cartesianY", "cartesianZ")
                ]
            )
            keep = np.ones(len(xyz), dtype=bool)
            if "cartesianInvalidState" in data:
                keep = np.asarray(data["cartesianInvalidState"]) == 0
            parts.append(xyz[keep])
            field_parts.append(
                {f: np.asarray(data[k])[keep] for k, f in _E57_FIELDS.items() if k in data}
            )
    finally:
        e57.close()
    common = set.intersection(*(set(fp) for fp in field_parts))
    fields = {f: np.concatenate([fp[f] for fp in field_parts]) for f in sorted(common)}
    cloud = unstructured_cloud(np.concatenate(parts), fields, source=source, units=units)
    return dataclasses.replace(
        cloud, acquisition={"format": "e57", "n_scans": n_scans, "scan_points": counts}
    )


def las_scale_offset(points, acquisition: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The scale and offset a LAS file of ``points`` is written with.

    Those of the LAS file the points were read from (``acquisition``), so
    they are written back exactly; else ``LAS_DEFAULT_SCALE`` (coarser if the
    extent needs it to fit 32-bit integers) and an offset at the lower
    corner rounded down to a whole unit.
    """
    if acquisition and acquisition.get("format") in ("las", "laz"):
        return np.asarray(acquisition["scale"], float), np.asarray(acquisition["offset"], float)
    pts = np.asarray(points, dtype=np.float64)
    finite = pts[np.isfinite(pts).all(axis=1)]
    lo = finite.min(axis=0) if len(finite) else np.zeros(3)
    span = np.ptp(finite, axis=0) if len(finite) else np.zeros(3)
    scale = np.maximum(
        LAS_DEFAULT_SCALE, 10.0 ** np.ceil(np.log10(np.maximum(span, 1e-300) / _INT32_SPAN))
    )
    return scale, np.floor(lo)


def write_las(
    path, points, fields: dict | None = None, *, scale=None, offset=None, extra: dict | None = None
) -> Path:
    """Write points as LAS 1.4 (point format 7 with colour, else 6), or LAZ for a ``.laz`` path.

    Parameters
    ----------
    path : str or os.PathLike
        Destination, ``.las`` or ``.laz``. Its folder must exist.
    points : (N, 3) array_like of float
        Coordinates. Rows with a non-finite coordinate are not written (LAS
        has no invalid point); ``extra`` and ``fields`` are kept aligned.
    fields : dict, optional
        Standard LAS dimensions to fill (``intensity``, ``classification``,
        ``return_number``, ``number_of_returns``, ``gps_time``, ``red``,
        ``green``, ``blue``).
    scale, offset : (3,) array_like, optional
        Header scale and offset; default from :func:`las_scale_offset`.
    extra : dict of str to (N,) ndarray, optional
        Extra-bytes dimensions (e.g. ``deformation`` int32, ``curvature``
        float64), written with their dtype.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    OutputError
        If the file cannot be written; a coordinate does not fit the scale.
    ImportError
        If laspy (or lazrs for ``.laz``) is not installed.
    """
    laspy = _require("laspy", "LAS/LAZ files")
    path = Path(path)
    pts = np.asarray(points, dtype=np.float64)
    finite = np.isfinite(pts).all(axis=1)
    fields = dict(fields or {})
    extra = dict(extra or {})
    if scale is None or offset is None:
        s, o = las_scale_offset(pts)
        scale = s if scale is None else scale
        offset = o if offset is None else offset
    scale = np.asarray(scale, dtype=np.float64)
    offset = np.asarray(offset, dtype=np.float64)
    has_rgb = all(c in fields for c in ("red", "green", "blue"))
    header = laspy.LasHeader(point_format=7 if has_rgb else 6, version="1.4")
    header.scales, header.offsets = scale, offset
    for name, values in extra.items():
        header.add_extra_dim(laspy.ExtraBytesParams(name=name, type=np.asarray(values).dtype))
    las = laspy.LasData(header)
    raw = np.round((pts[finite] - offset) / scale)
    if raw.size and (raw.min() < np.iinfo(np.int32).min or raw.max() > np.iinfo(np.int32).max):
        raise OutputError(
            f"cannot write {str(path)!r}: coordinates do not fit LAS's 32-bit integers "
            f"at scale {scale.tolist()} and offset {offset.tolist()}"
        )
    las.X, las.Y, las.Z = (raw[:, i].astype(np.int32) for i in range(3))
    for name, values in fields.items():
        if name in _LAS_FIELDS:
            las[name] = np.asarray(values)[finite]
    for name, values in extra.items():
        las[name] = np.asarray(values)[finite]
    compress = path.suffix.lower() == ".laz"
    try:
        atomic_write(path, lambda fh: las.write(fh, do_compress=compress))
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or one_line(exc)}") from exc
    return path


def is_survey_path(path) -> bool:
    """True for a ``.las``, ``.laz`` or ``.e57`` path (by extension)."""
    return isinstance(path, (str, os.PathLike)) and Path(path).suffix.lower() in (
        ".las",
        ".laz",
        ".e57",
    )
