"""PLY reading and writing with plyfile, including Stanford/Cyberware range grids."""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from .._validation import as_points
from ..cloud import PointCloud
from ..errors import CloudFormatError, CurvskelWarning, OutputError
from ._atomic import atomic_write
from ._common import (
    check_bytes_present,
    check_file,
    check_point_budget,
    check_units,
    file_errors,
    one_line,
    organized_cloud,
    resolve_max_points,
    unstructured_cloud,
)

__all__ = ["read_ply", "write_ply"]

_AXES = ("x", "y", "z")
_VALID = (
    "a PLY file: 'ply', a 'format' line, 'element' and 'property' lines, 'end_header', "
    "then the data of each element"
)


def read_ply(path, *, units: str = "m", max_points: int | None = None) -> PointCloud:
    """Read a ``.ply`` file (ASCII or binary, either byte order).

    Parameters
    ----------
    path : str or os.PathLike
        The file to read.
    units : str, optional
        Length unit of the coordinates (PLY has no unit field).
    max_points : int, optional
        Point budget: a header announcing more vertices (or range-grid cells)
        is refused before anything is allocated. Default
        :data:`DEFAULT_MAX_POINTS` (200 M).

    Returns
    -------
    PointCloud
        The ``vertex`` element's ``x``, ``y``, ``z`` (float or double) as
        float64 points; every other scalar vertex property (``red``, ``nx``,
        ``intensity`` ...) in ``fields``, native byte order, file dtype. With a
        ``range_grid`` element the cloud is organized (see Notes); otherwise it
        is unstructured and vertices with non-finite coordinates are dropped
        with a warning.

    Raises
    ------
    CloudFormatError
        If the file is missing, empty, not a PLY file, truncated or corrupt,
        has no ``vertex`` element or no ``x``/``y``/``z`` property, has a
        ``range_grid`` inconsistent with its ``obj_info num_cols/num_rows``, or
        announces more vertices than ``max_points`` or more element rows than
        its bytes can hold; always with a one-line message.

    Notes
    -----
    Range scans from the Stanford 3D Scanning Repository (Cyberware) carry
    ``obj_info num_cols W`` and ``obj_info num_rows H`` and an element
    ``range_grid`` of ``H * W`` cells, each a list of 0 or 1 vertex indices.
    Cell ``i`` is grid row ``i // W``, column ``i % W``: the file order is kept,
    with no flip. In ``bun000.ply`` this makes y grow with the row index and x
    with the column index, the same orientation as a camera-frame organized
    cloud from a depth sensor (y down the image). Empty cells become invalid
    NaN pixels; fields of empty cells hold NaN (float) or 0 (integer). If a
    cell lists several vertices only the first is used, with a warning. The
    scanner position is not stored in camera coordinates, so ``viewpoint``
    is ``None``.

    List properties (such as a vertex's ``vertex_indices``) cannot be
    per-point fields and are skipped with a warning; faces are ignored.
    """
    units = check_units(units)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    with file_errors(source, "PLY", _VALID):
        return _read_ply(p, source, units, limit)


def _check_header(p: Path, source: str, max_points: int) -> None:
    """Hold every element count of the header to the budget and to the bytes present.

    The header is parsed by plyfile's own parser; nothing of the body is read.
    A binary row takes at least its scalar properties plus each list's length
    field; an ASCII row at least a character and a separator per property.
    """
    import plyfile

    with open(p, "rb") as fh:
        try:
            header = plyfile.PlyData._parse_header(fh)
        except plyfile.PlyHeaderParseError as exc:
            raise CloudFormatError(f"{source!r} is not a valid PLY file: {one_line(exc)}") from exc
        body = os.fstat(fh.fileno()).st_size - fh.tell()
    need = 0
    for el in header.elements:
        if el.count < 0:
            raise CloudFormatError(
                f"{source!r}: PLY header says 'element {el.name} {el.count}'; a valid file has a "
                f"count >= 0 there"
            )
        if el.name in ("vertex", "range_grid"):
            check_point_budget(
                el.count, max_points, source, f"the PLY header's 'element {el.name}' count"
            )
        if header.text:
            row = max(1, 2 * len(el.properties))
        else:
            row = sum(
                np.dtype(
                    prop.list_dtype()[0]
                    if isinstance(prop, plyfile.PlyListProperty)
                    else prop.dtype()
                ).itemsize
                for prop in el.properties
            )
        need += el.count * row
    check_bytes_present(
        need - (1 if header.text and need else 0),
        body,
        source,
        "the PLY header's element counts ("
        + ", ".join(f"{el.name} {el.count}" for el in header.elements)
        + ")",
    )


def _read_ply(p: Path, source: str, units: str, max_points: int) -> PointCloud:
    import plyfile

    _check_header(p, source, max_points)
    try:
        with warnings.catch_warnings():
            # plyfile warns "loadtxt: input contained no data" for every empty range-grid cell
            warnings.filterwarnings("ignore", message="loadtxt: input contained no data")
            ply = plyfile.PlyData.read(str(p))
    except (plyfile.PlyParseError, ValueError, EOFError, IndexError, UnicodeDecodeError) as exc:
        raise CloudFormatError(f"{source!r} is truncated or corrupt: {one_line(exc)}") from exc

    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise CloudFormatError(
            f"{source!r}: PLY file has no 'vertex' element; elements are {names or 'none'}"
        )
    vertex = ply["vertex"]
    props = {prop.name: prop for prop in vertex.properties}
    missing = [a for a in _AXES if a not in props]
    if missing:
        raise CloudFormatError(
            f"{source!r}: PLY 'vertex' element has no {'/'.join(missing)} propert"
            f"{'y' if len(missing) == 1 else 'ies'}; properties are {', '.join(props) or 'none'}"
        )
    data = vertex.data
    if any(isinstance(props[a], plyfile.PlyListProperty) for a in _AXES):
        raise CloudFormatError(f"{source!r}: vertex x/y/z must be scalar properties, not lists")
    points = np.column_stack([np.asarray(data[a], dtype=np.float64) for a in _AXES])
    fields: dict[str, np.ndarray] = {}
    skipped = []
    for name, prop in props.items():
        if name in _AXES:
            continue
        if isinstance(prop, plyfile.PlyListProperty):
            skipped.append(name)
            continue
        values = np.asarray(data[name])
        fields[name] = np.array(values, dtype=values.dtype.newbyteorder("="), copy=True)
    if skipped:
        warnings.warn(
            f"{source!r}: skipped vertex list properties {skipped} (not per-point scalars)",
            CurvskelWarning,
            stacklevel=2,
        )

    if "range_grid" in names:
        return _range_grid_cloud(ply, points, fields, source=source, units=units)
    if len(points) == 0:
        raise CloudFormatError(f"{source!r}: PLY 'vertex' element has 0 vertices")
    return unstructured_cloud(points, fields, source=source, units=units)


def _range_grid_cloud(ply, points, fields, *, source: str, units: str) -> PointCloud:
    info = {}
    for line in ply.obj_info:
        parts = line.split()
        if len(parts) == 2:
            info[parts[0]] = parts[1]
    try:
        cols, rows = int(info["num_cols"]), int(info["num_rows"])
    except (KeyError, ValueError):
        raise CloudFormatError(
            f"{source!r} has a 'range_grid' element but no integer 'obj_info num_cols' / "
            f"'obj_info num_rows' lines giving its shape"
        ) from None
    if cols < 1 or rows < 1:
        raise CloudFormatError(
            f"{source!r}: 'obj_info num_cols {cols}' / 'num_rows {rows}' must be >= 1 (the range "
            f"grid's width and height in cells)"
        )
    grid_el = ply["range_grid"]
    if "vertex_indices" not in [prop.name for prop in grid_el.properties]:
        raise CloudFormatError(f"{source!r}: 'range_grid' element has no 'vertex_indices' list")
    cells = grid_el.data["vertex_indices"]
    if len(cells) != rows * cols:
        raise CloudFormatError(
            f"{source!r}: 'range_grid' has {len(cells)} cells but num_rows x num_cols = "
            f"{rows} x {cols} = {rows * cols}"
        )
    lengths = np.fromiter((len(c) for c in cells), dtype=np.int64, count=len(cells))
    filled = np.flatnonzero(lengths)
    if np.any(lengths > 1):
        warnings.warn(
            f"{source!r}: {int(np.sum(lengths > 1))} range-grid cells list more than "
            f"one vertex; the first is used",
            CurvskelWarning,
            stacklevel=3,
        )
    index = np.fromiter((cells[i][0] for i in filled), dtype=np.int64, count=len(filled))
    n = len(points)
    if index.size and (index.min() < 0 or index.max() >= n):
        raise CloudFormatError(
            f"{source!r}: 'range_grid' refers to vertex {int(index.max())} (or a negative index) "
            f"but the file has {n} vertices"
        )
    if len(np.unique(index)) != n:
        warnings.warn(
            f"{source!r}: the range grid places {len(np.unique(index))} of the {n} "
            f"vertices; the others are not in the organized cloud",
            CurvskelWarning,
            stacklevel=3,
        )
    grid_points = np.full((rows * cols, 3), np.nan)
    grid_points[filled] = points[index]
    grid_fields = {}
    for name, values in fields.items():
        fill = np.nan if values.dtype.kind == "f" else 0
        out = np.full((rows * cols, *values.shape[1:]), fill, dtype=values.dtype)
        out[filled] = values[index]
        grid_fields[name] = out
    # The scanner's position is not recorded in the file in camera coordinates.
    return organized_cloud(
        grid_points, (rows, cols), grid_fields, source=source, units=units, viewpoint=None
    )


def write_ply(
    path,
    points,
    fields: Mapping[str, np.ndarray] | None = None,
    *,
    binary: bool = True,
    comments: Iterable[str] = (),
) -> Path:
    """Write points and per-point fields to a PLY file.

    Parameters
    ----------
    path : str or os.PathLike
        Destination. Its directory must exist.
    points : (N, 3) array_like of float
        Coordinates, written as ``double``. NaN rows are written as NaN, so an
        organized cloud keeps its pixel order.
    fields : dict of str to (N,) or (N, k) array_like, optional
        Extra vertex properties. bool becomes ``uchar``; other numeric dtypes
        keep their width (int64/uint64 are narrowed to int32/uint32 when the
        values fit, else written as double with a warning; float16 becomes
        float). A ``normals`` array of shape (N, 3) is written as
        ``nx ny nz``; any other (N, k) array as ``name_0 ... name_{k-1}``.
    binary : bool, optional
        Binary little-endian (default) or ASCII.
    comments : iterable of str, optional
        Header comment lines (no newlines).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        If ``points`` is not (N, 3), a field has the wrong number of rows or
        more than 2 dimensions, a property name is not a single word or
        clashes with another, or a comment contains a newline.
    TypeError
        If a field is not numeric or boolean.
    OutputError
        If the file cannot be written (missing directory, permissions ...).

    Notes
    -----
    The data is written in full to a temporary file in the destination
    directory, which then replaces ``path`` (``os.replace``), so a failure
    never leaves a half-written file behind.

    Examples
    --------
    >>> import numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "out.ply")
    >>> points = np.random.default_rng(0).random((4, 3))
    >>> _ = write_ply(path, points, {"label": np.arange(4, dtype=np.int32)})
    >>> cloud = read_ply(path)
    >>> bool(np.array_equal(cloud.points, points)), cloud.fields["label"].tolist()
    (True, [0, 1, 2, 3])
    """
    import plyfile

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a str or os.PathLike; got {type(path).__name__}")
    pts = as_points(points, "points", allow_nonfinite=True)
    columns: list[tuple[str, np.ndarray]] = [(a, pts[:, i]) for i, a in enumerate(_AXES)]
    for name, values in (fields or {}).items():
        columns.extend(_field_columns(str(name), values, len(pts)))
    seen = set()
    for name, _ in columns:
        if not name or any(ch.isspace() for ch in name):
            raise ValueError(f"PLY property names must be non-empty single words; got {name!r}")
        if name in seen:
            raise ValueError(
                f"`fields` would write the PLY property {name!r} twice (or clash "
                f"with x/y/z); rename the field"
            )
        seen.add(name)
    comments = [str(c) for c in comments] if not isinstance(comments, str) else [comments]
    for c in comments:
        if "\n" in c or "\r" in c:
            raise ValueError(f"`comments` must be single lines; got {c!r}")

    vertex = np.empty(len(pts), dtype=[(name, values.dtype.str) for name, values in columns])
    for name, values in columns:
        vertex[name] = values
    ply = plyfile.PlyData(
        [plyfile.PlyElement.describe(vertex, "vertex")],
        text=not binary,
        byte_order="<",
        comments=comments,
    )

    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise OutputError(
            f"cannot write {str(target)!r}: directory {str(directory)!r} does not exist"
        )
    try:
        atomic_write(target, ply.write)
    except OSError as exc:
        raise OutputError(f"cannot write {str(target)!r}: {exc}") from exc
    return target


def _field_columns(name: str, values, n: int) -> list[tuple[str, np.ndarray]]:
    arr = np.asarray(values)
    if arr.ndim == 0 or arr.shape[0] != n or arr.ndim > 2:
        raise ValueError(
            f"field {name!r} must have shape ({n},) or ({n}, k), one row per point; got {arr.shape}"
        )
    arr = _ply_dtype(name, arr)
    if arr.ndim == 1:
        return [(name, arr)]
    if name == "normals" and arr.shape[1] == 3:
        return [(f"n{a}", arr[:, i]) for i, a in enumerate(_AXES)]
    return [(f"{name}_{j}", arr[:, j]) for j in range(arr.shape[1])]


def _ply_dtype(name: str, arr: np.ndarray) -> np.ndarray:
    """``arr`` in a dtype PLY can store (never a view that could mutate the caller's array)."""
    kind = arr.dtype.kind
    if kind == "b":
        return arr.astype(np.uint8)
    if kind == "f":
        if arr.dtype.itemsize == 2:
            return arr.astype(np.float32)
        if arr.dtype.itemsize > 8:
            return arr.astype(np.float64)
        return arr.astype(arr.dtype.newbyteorder("<"))
    if kind in "iu":
        if arr.dtype.itemsize <= 4:
            return arr.astype(arr.dtype.newbyteorder("<"))
        for target in (np.int32, np.uint32):
            info = np.iinfo(target)
            if arr.size == 0 or (arr.min() >= info.min and arr.max() <= info.max):
                return arr.astype(target)
        warnings.warn(
            f"field {name!r} has 64-bit integers beyond the 32-bit range PLY can "
            f"store; written as double",
            CurvskelWarning,
            stacklevel=4,
        )
        return arr.astype(np.float64)
    raise TypeError(f"field {name!r} must hold numbers or booleans; got dtype {arr.dtype}")
