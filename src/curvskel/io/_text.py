"""Readers for plain arrays: delimited text (xyz/csv/txt/pts) and NumPy ``.npy``/``.npz``."""

from __future__ import annotations

import math
import re
import warnings
import zipfile
from pathlib import Path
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
    one_line,
    organized_cloud,
    read_bytes,
    resolve_max_points,
    unstructured_cloud,
)

__all__ = ["read_npy", "read_xyz"]

_NUMBER = re.compile(
    r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf|infinity)$", re.IGNORECASE
)
#: Column names of Leica-style ``.pts`` files without a header, by column count.
_PTS_NAMES = {
    4: ["intensity"],
    6: ["red", "green", "blue"],
    7: ["intensity", "red", "green", "blue"],
}
_VALID_TEXT = "one point per line, 3 or more numbers separated by spaces or commas"
_VALID_NPY = (
    "an (N, 3) or (H, W, 3) numeric array written by numpy.save, or a numpy.savez "
    "archive holding one as 'points'"
)
#: Longest .npy header accepted (numpy's own default for np.load; numpy writes < 200 bytes).
_MAX_NPY_HEADER = 10_000
#: Deflate never expands more than 1032-fold, so a member claiming more is lying.
_DEFLATE_MAX_RATIO = 1032


def read_xyz(path, *, units: str = "m", max_points: int | None = None) -> PointCloud:
    """Read points from delimited text (``.xyz``, ``.csv``, ``.txt``, ``.pts``).

    Parameters
    ----------
    path : str or os.PathLike
        The file to read: one point per line.
    units : str, optional
        Length unit of the coordinates.
    max_points : int, optional
        Point budget: a file with more data lines is refused before they are
        parsed. Default :data:`DEFAULT_MAX_POINTS` (200 M).

    Returns
    -------
    PointCloud
        Unstructured cloud; columns beyond the coordinates are float64
        ``fields`` named from the header, or ``col3``, ``col4`` ... (0-based
        column index) without one. Rows with non-finite coordinates are
        dropped with a warning.

    Raises
    ------
    CloudFormatError
        If the file is missing or empty, has fewer than 3 columns, a row with
        a different number of values than the first (ragged) or a
        non-numeric value -- the message gives the line number -- or a header
        whose length differs from the data's, or more lines than
        ``max_points``; always with a one-line message.

    Notes
    -----
    A UTF-8 byte-order mark at the start of the file is ignored. Values are separated by commas when the first data line contains one
    (always so for ``.csv``), otherwise by whitespace. ``#`` starts a comment
    (whole line or end of line). If the first non-comment line is not all
    numbers it is a header of column names; the coordinates are the columns
    named ``x``, ``y``, ``z`` (any case) when present, otherwise the first
    three. A ``.pts`` file's leading single-number line (the point count) is
    skipped, and its extra columns are named ``intensity`` / ``red``,
    ``green``, ``blue`` by the usual PTS layouts (4, 6 or 7 columns).
    """
    units = check_units(units)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    with file_errors(source, "text point", _VALID_TEXT):
        return _read_xyz(p, source, units, limit)


def _read_xyz(p: Path, source: str, units: str, max_points: int) -> PointCloud:
    # "utf-8-sig": a byte-order mark is not part of the first value (nor of a header name)
    text = read_bytes(p).decode("utf-8-sig", errors="replace")
    rows: list[tuple[int, str]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if body:
            rows.append((lineno, body))
    if not rows:
        raise CloudFormatError(f"{source!r} holds no data lines (only comments or blank lines)")
    comma = p.suffix.lower() == ".csv" or "," in rows[0][1]

    def split(s: str) -> list[str]:
        return [t.strip() for t in s.split(",")] if comma else s.split()

    names = None
    header_line, first = rows[0][0], split(rows[0][1])
    if not all(_NUMBER.match(t) for t in first):
        names = [t.strip().strip("\"'") for t in first]
        rows = rows[1:]
    elif len(first) == 1 and len(rows) > 1 and len(split(rows[1][1])) >= 3:
        rows = rows[1:]  # a PTS-style point-count line
        if float(first[0]) != len(rows):
            warnings.warn(
                f"{source!r}: first line announces {first[0]} points; found {len(rows)}",
                CurvskelWarning,
                stacklevel=4,
            )
    if not rows:
        raise CloudFormatError(f"{source!r} has a header line but no data lines")
    check_point_budget(len(rows), max_points, source, "the number of data lines")

    ncols = len(split(rows[0][1]))
    try:
        values = np.loadtxt(
            [r for _, r in rows],
            dtype=np.float64,
            ndmin=2,
            delimiter="," if comma else None,
            comments=None,
        )
    except ValueError:
        values = None
    if values is None or values.shape[1] != ncols:
        _raise_bad_row(rows, split, ncols, source)
    if ncols < 3:
        raise CloudFormatError(
            f"{source!r} has {ncols} column{'s' if ncols != 1 else ''} per line; expected at "
            f"least 3 (x y z)"
        )
    if names is None:
        extra = _PTS_NAMES.get(ncols) if p.suffix.lower() == ".pts" else None
        names = ["x", "y", "z"] + (extra or [f"col{i}" for i in range(3, ncols)])
    elif len(names) != ncols:
        raise CloudFormatError(
            f"{source!r}: header (line {header_line}) names {len(names)} "
            f"columns but the data has {ncols}"
        )
    lower = [n.lower() for n in names]
    axes = [lower.index(a) for a in "xyz"] if all(a in lower for a in "xyz") else [0, 1, 2]
    fields = {}
    for j, name in enumerate(names):
        if j in axes:
            continue
        key = name or f"col{j}"
        while key in fields:
            key = f"{key}_{j}"
        fields[key] = np.ascontiguousarray(values[:, j])
    return unstructured_cloud(values[:, axes], fields, source=source, units=units)


def _raise_bad_row(rows, split, ncols: int, source: str) -> NoReturn:
    for lineno, body in rows:
        tokens = split(body)
        if len(tokens) != ncols:
            raise CloudFormatError(
                f"{source!r}: line {lineno} has {len(tokens)} values; expected {ncols} like "
                f"the first data line (ragged rows)"
            )
        for token in tokens:
            try:
                float(token)
            except ValueError:
                raise CloudFormatError(
                    f"{source!r}: line {lineno} has a non-numeric value {token!r}"
                ) from None
    raise CloudFormatError(f"{source!r} could not be parsed as a table of numbers")


def read_npy(path, *, units: str = "m", max_points: int | None = None) -> PointCloud:
    """Read points saved with :func:`numpy.save` (``.npy``) or :func:`numpy.savez` (``.npz``).

    Parameters
    ----------
    path : str or os.PathLike
        The file to read.
    units : str, optional
        Length unit of the coordinates.
    max_points : int, optional
        Point budget: a header announcing more points is refused before the
        array is allocated. Default :data:`DEFAULT_MAX_POINTS` (200 M).

    Returns
    -------
    PointCloud
        An ``(N, 3)`` array gives an unstructured cloud (non-finite rows
        dropped with a warning); an ``(H, W, 3)`` array an organized one
        (non-finite pixels invalid, viewpoint (0, 0, 0): a camera-frame grid
        is assumed, as in :meth:`PointCloud.from_grid`). From an ``.npz`` the
        points are the
        array ``points`` if present, else the only array; every other array
        whose leading dimensions match (``N``, or ``(H, W)``, flattened to
        ``H * W``) becomes a field. Arrays that do not match are skipped with a
        warning.

    Raises
    ------
    CloudFormatError
        If the file is missing, empty, not a NumPy file, needs pickling
        (object arrays are refused: ``allow_pickle=False``), has no unique
        points array, or the points have a shape other than (N, 3) /
        (H, W, 3) or a non-numeric dtype; a header announcing more points than
        ``max_points`` or more bytes than the file (or zip member) holds, an
        encrypted or corrupt archive; always with a one-line message.

    Notes
    -----
    Every header is read with numpy's own :func:`numpy.lib.format.read_array_header_1_0`
    / ``_2_0`` (at most 10 000 bytes, numpy's default) and its shape held to
    the bytes present before the array is allocated; a zip member's declared
    size is held to the budget and, when deflated, to 1032 times its
    compressed size (deflate's largest expansion).
    """
    units = check_units(units)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    with file_errors(source, "NumPy", _VALID_NPY):
        return _read_npy(p, source, units, limit)


def _npy_header(fh, source: str, what: str, have: int) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of the ``.npy`` stream ``fh`` (at its start), checked against ``have`` bytes."""
    fmt = np.lib.format
    if fh.read(6) != fmt.MAGIC_PREFIX:
        raise CloudFormatError(
            f"{source!r}: {what} is not a NumPy array (no \\x93NUMPY magic); {_VALID_NPY}"
        )
    version = tuple(fh.read(2))
    readers = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}
    if version not in readers:
        raise CloudFormatError(
            f"{source!r}: {what} has .npy format version {'.'.join(map(str, version))}; numpy "
            f"writes 1.0 or 2.0"
        )
    length_bytes = 2 if version == (1, 0) else 4
    start = fh.tell()
    length = int.from_bytes(fh.read(length_bytes), "little")
    if length > _MAX_NPY_HEADER:
        raise CloudFormatError(
            f"{source!r}: {what} has a {length}-byte .npy header; numpy writes a few hundred "
            f"bytes and reads at most {_MAX_NPY_HEADER}"
        )
    fh.seek(start)
    try:
        shape, _, dtype = readers[version](fh, max_header_size=_MAX_NPY_HEADER)
    except (ValueError, SyntaxError) as exc:  # tokenize.TokenError is an Exception too
        raise CloudFormatError(
            f"{source!r}: {what} has an invalid .npy header ({one_line(exc)})"
        ) from exc
    if dtype.hasobject:
        raise CloudFormatError(
            f"{source!r}: {what} holds Python objects (dtype {dtype}), which would need "
            f"unpickling; save plain numeric arrays"
        )
    check_bytes_present(
        math.prod(shape) * dtype.itemsize,
        have - fh.tell(),
        source,
        f"{what}'s header (shape {shape}, dtype {dtype})",
    )
    return tuple(shape), dtype


def _point_shape(
    shape: tuple[int, ...], dtype: np.dtype, source: str, what: str, max_points: int
) -> tuple[int, ...]:
    """The leading shape of a points array: ``(N,)`` or ``(H, W)``."""
    if dtype.kind not in "fiu":
        raise CloudFormatError(f"{source!r}: points must be a numeric array; got dtype {dtype}")
    lead: tuple[int, ...]
    if len(shape) == 2 and shape[1] == 3:
        lead = shape[:1]
    elif len(shape) == 3 and shape[2] == 3:
        lead = shape[:2]
    else:
        raise CloudFormatError(
            f"{source!r}: points array has shape {shape}; expected (N, 3) for an "
            f"unstructured cloud or (H, W, 3) for an organized one"
        )
    check_point_budget(math.prod(lead), max_points, source, f"the shape {shape} of {what}")
    return lead


def _read_npy(p: Path, source: str, units: str, max_points: int) -> PointCloud:
    with open(p, "rb") as fh:
        start = fh.read(6)
        fh.seek(0)
        if start.startswith(b"PK"):
            return _read_npz(p, source, units, max_points)
        shape, dtype = _npy_header(fh, source, "the file", p.stat().st_size)
        lead = _point_shape(shape, dtype, source, "the array", max_points)
        fh.seek(0)
        arr = np.lib.format.read_array(fh, allow_pickle=False, max_header_size=_MAX_NPY_HEADER)
    return _npy_cloud(arr, lead, {}, source, units)


def _read_npz(p: Path, source: str, units: str, max_points: int) -> PointCloud:
    budget = max_points * 3 * 8  # bytes: the points of the budget as float64
    with zipfile.ZipFile(p) as zf:
        members = {}
        for info in zf.infolist():
            if info.is_dir():
                continue
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            what = f"member {info.filename!r}"
            if info.flag_bits & 0x1:
                raise CloudFormatError(
                    f"{source!r}: .npz {what} is encrypted; numpy.savez writes plain members"
                )
            if info.file_size > budget:
                raise CloudFormatError(
                    f"{source!r}: .npz {what} says it holds {info.file_size} bytes, more than the "
                    f"{budget} of the point budget ({max_points} points); raise max_points= "
                    f"(--max-points) for a larger file"
                )
            ratio = {zipfile.ZIP_STORED: 1, zipfile.ZIP_DEFLATED: _DEFLATE_MAX_RATIO}.get(
                info.compress_type
            )
            if ratio is not None and info.file_size > ratio * info.compress_size + 64:
                raise CloudFormatError(
                    f"{source!r}: .npz {what} says {info.compress_size} compressed bytes hold "
                    f"{info.file_size}; more than its compression can give, so the archive is "
                    f"corrupt"
                )
            members[name] = info
        keys = list(members)
        if "points" in keys:
            key = "points"
        elif len(keys) == 1:
            key = keys[0]
        else:
            raise CloudFormatError(
                f"{source!r}: .npz holds {len(keys)} arrays ({', '.join(keys) or 'none'}) and "
                f"none is named 'points'; save the coordinates as `points=`"
            )
        headers: dict = {}  # member name -> (shape, dtype), None where unreadable (not `key`'s)
        for name, info in members.items():
            with zf.open(info) as fh:
                try:
                    headers[name] = _npy_header(
                        fh, source, f".npz member {info.filename!r}", info.file_size
                    )
                except CloudFormatError:
                    if name == key:
                        raise
                    headers[name] = None
        shape, dtype = headers[key]
        lead = _point_shape(
            shape, dtype, source, f".npz member {members[key].filename!r}", max_points
        )
        arrays = {}
        for name, info in members.items():
            header = headers[name]
            if name != key and (
                header is None or header[0][: len(lead)] != lead or header[1].kind not in "biuf"
            ):
                what = "which is not an array" if header is None else f"of shape {header[0]}"
                warnings.warn(
                    f"{source!r}: array {name!r} {what} does not match the points' "
                    f"leading shape {lead} and was skipped",
                    CurvskelWarning,
                    stacklevel=4,
                )
                continue
            with zf.open(info) as fh:
                arrays[name] = np.lib.format.read_array(
                    fh, allow_pickle=False, max_header_size=_MAX_NPY_HEADER
                )
    arr = arrays.pop(key)
    return _npy_cloud(arr, lead, arrays, source, units)


def _npy_cloud(
    arr: np.ndarray, lead: tuple[int, ...], extra: dict[str, np.ndarray], source: str, units: str
) -> PointCloud:
    shape = lead if len(lead) == 2 else None
    n = math.prod(lead)
    fields = {
        name: np.array(values.reshape(n, *values.shape[len(lead) :]), copy=True)
        for name, values in extra.items()
    }
    points = arr.reshape(n, 3).astype(np.float64)
    if shape is not None:
        return organized_cloud(points, shape, fields, source=source, units=units)
    return unstructured_cloud(points, fields, source=source, units=units)
