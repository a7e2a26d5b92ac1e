"""Checks and finishing steps shared by every reader.

Every reader validates its path with :func:`check_file` and builds its result
with :func:`unstructured_cloud` or :func:`organized_cloud`, so the
"missing / directory / empty" messages and the non-finite-point policy are
the same for all formats.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._validation import finite_rows
from ..cloud import PointCloud
from ..errors import CloudFormatError

__all__ = [
    "check_file",
    "check_units",
    "organized_cloud",
    "unpack_rgb",
    "unstructured_cloud",
]


def check_file(path) -> Path:
    """Return ``path`` as a :class:`~pathlib.Path` to an existing, non-empty file.

    Raises
    ------
    TypeError
        If ``path`` is not a string or path-like object.
    CloudFormatError
        If the path does not exist, is a directory, or is an empty file.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a str or os.PathLike; got {type(path).__name__}")
    p = Path(path)
    if not p.exists():
        raise CloudFormatError(f"{str(p)!r}: no such file")
    if p.is_dir():
        raise CloudFormatError(f"{str(p)!r} is a directory; expected a point-cloud file")
    try:
        size = p.stat().st_size
    except OSError as exc:  # pragma: no cover - races and exotic file systems
        raise CloudFormatError(f"{str(p)!r} cannot be read: {exc}") from exc
    if size == 0:
        raise CloudFormatError(f"{str(p)!r} is empty (0 bytes)")
    return p


def read_bytes(path: Path) -> bytes:
    """The whole file, with unreadable files reported as :class:`CloudFormatError`."""
    try:
        return path.read_bytes()
    except OSError as exc:
        raise CloudFormatError(f"{str(path)!r} cannot be read: {exc}") from exc


def check_units(units) -> str:
    """Return ``units`` if it is a non-empty string, else raise naming the parameter."""
    if not isinstance(units, str):
        raise TypeError(f"`units` must be a string such as 'm' or 'mm'; got {type(units).__name__}")
    if not units.strip():
        raise ValueError("`units` must be a non-empty string such as 'm' or 'mm'; got ''")
    return units


def unstructured_cloud(points: NDArray, fields: dict[str, np.ndarray], *, source: str,
                       units: str = "m", viewpoint=None) -> PointCloud:
    """Build an unstructured cloud, dropping points with non-finite coordinates.

    An unstructured cloud has no pixel grid to keep aligned, so a NaN or
    infinite point carries no information: it is removed (together with its
    row of every field) and a :class:`UserWarning` names how many were dropped.

    Raises
    ------
    CloudFormatError
        If no point with finite coordinates is left.
    """
    pts = np.asarray(points, dtype=np.float64)
    finite = finite_rows(pts)
    n_bad = int(pts.shape[0] - np.count_nonzero(finite))
    if n_bad:
        warnings.warn(
            f"{source!r}: dropped {n_bad} of {pts.shape[0]} points with NaN or infinite "
            f"coordinates (an unstructured cloud keeps only finite points)",
            UserWarning, stacklevel=3,
        )
        pts = pts[finite]
        fields = {name: values[finite] for name, values in fields.items()}
    if pts.shape[0] == 0:
        raise CloudFormatError(f"{source!r} contains no points with finite coordinates")
    return PointCloud.from_points(pts, units=units, source=source, fields=fields,
                                  viewpoint=viewpoint)


def organized_cloud(points: NDArray, shape: tuple[int, int], fields: dict[str, np.ndarray], *,
                    source: str, units: str = "m", viewpoint=(0.0, 0.0, 0.0)) -> PointCloud:
    """Build an organized ``(H, W)`` cloud from ``(H*W, 3)`` points in row-major pixel order.

    Pixels with any non-finite coordinate become invalid (NaN); fields keep
    one row per pixel.

    Raises
    ------
    CloudFormatError
        If no pixel holds a valid point.
    """
    h, w = shape
    grid = np.asarray(points, dtype=np.float64).reshape(h, w, 3)
    cloud = PointCloud.from_grid(grid, units=units, source=source, fields=fields,
                                 viewpoint=viewpoint)
    if cloud.n_valid == 0:
        raise CloudFormatError(f"{source!r} is an organized {h}x{w} cloud with no valid point")
    return cloud


def unpack_rgb(fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Add ``red``, ``green``, ``blue`` (uint8) fields unpacked from a packed ``rgb``/``rgba``.

    PCL packs colour into one 32-bit word ``0xAARRGGBB``, stored either as a
    float (``rgb``, type F) whose *bits* are that word, or as an unsigned
    integer (``rgba``, type U). The packed field is kept unchanged; the
    unpacked channels are only added when no field of that name exists.
    """
    for name in ("rgba", "rgb"):
        packed = fields.get(name)
        if packed is None or packed.ndim != 1 or packed.dtype.itemsize != 4:
            continue
        if packed.dtype.kind not in "fui":
            continue
        word = np.ascontiguousarray(packed).view(np.uint32)
        out = dict(fields)
        for channel, shift in (("red", 16), ("green", 8), ("blue", 0)):
            if channel not in out:
                out[channel] = ((word >> np.uint32(shift)) & np.uint32(0xFF)).astype(np.uint8)
        return out
    return fields
