"""Checks and finishing steps shared by every reader.

Every reader validates its path with :func:`check_file` and builds its result
with :func:`unstructured_cloud` or :func:`organized_cloud`, so the
"missing / directory / empty" messages and the non-finite-point policy are
the same for all formats.

The guards against hostile files live here too, one of each:

* :func:`file_errors`, the one error boundary every reader runs its parsing
  in: whatever a file makes a parser or a dependency raise leaves as a
  one-line :class:`~curvskel.errors.CloudFormatError` (or
  :class:`~curvskel.errors.IntrinsicsError`) naming the file;
* :func:`check_point_budget`, the point budget (:data:`DEFAULT_MAX_POINTS`,
  ``max_points=`` on every reader, ``--max-points`` on the command line) that
  every count a header announces is held to before anything is allocated;
* :func:`check_bytes_present`, the check that the bytes a header announces
  are in the file before they are read.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import stat
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._validation import check_positive_int, finite_rows
from ..cloud import PointCloud
from ..errors import CloudFormatError, CurvskelError, CurvskelWarning, one_line

__all__ = [
    "DEFAULT_MAX_POINTS",
    "check_bytes_present",
    "check_file",
    "check_point_budget",
    "check_units",
    "file_errors",
    "one_line",
    "organized_cloud",
    "point_budget",
    "resolve_max_points",
    "unpack_rgb",
    "unstructured_cloud",
]

#: Largest number of points (vertices, rows, pixels) a reader accepts unless told otherwise:
#: generous (a 200-megapoint cloud needs about 5 GB as float64 coordinates alone, and
#: ``analyze`` about 300 bytes a point) but finite, so no header can ask for terabytes.
DEFAULT_MAX_POINTS = 200_000_000

_MAX_POINTS = contextvars.ContextVar("curvskel_max_points", default=DEFAULT_MAX_POINTS)


@contextlib.contextmanager
def point_budget(max_points: int) -> Iterator[int]:
    """Within the ``with`` block, readers called without ``max_points=`` use ``max_points``.

    This is how the command line's ``--max-points`` reaches the readers that
    the sequence and sweep commands call on its behalf.
    """
    token = _MAX_POINTS.set(check_positive_int(max_points, "max_points"))
    try:
        yield _MAX_POINTS.get()
    finally:
        _MAX_POINTS.reset(token)


def resolve_max_points(max_points) -> int:
    """The point budget: ``max_points`` if given (an integer >= 1), else the current default."""
    if max_points is None:
        return _MAX_POINTS.get()
    return check_positive_int(max_points, "max_points")


def check_point_budget(n: int, max_points: int, source: str, what: str) -> int:
    """Raise unless ``0 <= n <= max_points``; ``what`` says where the count comes from."""
    if n < 0:
        raise CloudFormatError(f"{source!r}: {what} is {n}; a valid file has a count >= 0 there")
    if n > max_points:
        raise CloudFormatError(
            f"{source!r}: {what} is {n} points, more than the point budget of {max_points}; "
            f"a valid file of that size is read with a larger max_points= (--max-points)"
        )
    return n


def check_bytes_present(need: int, have: int, source: str, what: str) -> None:
    """Raise unless the ``need`` bytes that ``what`` announces fit in the ``have`` present."""
    if need > have:
        raise CloudFormatError(
            f"{source!r} is truncated or its header is wrong: {what} needs {need} bytes but the "
            f"file holds only {have} there"
        )


@contextlib.contextmanager
def file_errors(
    source: str, kind: str, valid: str, *, error: type[CurvskelError] = CloudFormatError
) -> Iterator[None]:
    """The one error boundary of every reader.

    Anything raised inside the block by a parser or a dependency (numpy,
    plyfile, zipfile, zlib, Pillow, tifffile, json ...) leaves as ``error``
    with one line naming ``source``, that it is not a readable ``kind`` file
    and what a ``valid`` one is; curvskel's own errors pass through with
    their message made one line. A ``MemoryError`` (data that really is
    there but does not fit) is reported the same way, naming the budget.
    Warnings turned into errors by the caller's filter, ``KeyboardInterrupt``
    and ``SystemExit`` pass through unchanged.
    """
    try:
        yield
    except CurvskelError as exc:
        message = str(exc)
        if message != one_line(message):
            raise type(exc)(one_line(message)) from exc
        raise
    except Warning:
        raise
    except MemoryError:
        raise error(
            f"{source!r}: reading this {kind} file needs more memory than is available; "
            f"lower the point budget (max_points=, --max-points) to refuse such files early"
        ) from None
    except RecursionError:
        raise error(
            f"{source!r} is not a readable {kind} file: it is nested too deeply; a valid file "
            f"is {valid}"
        ) from None
    except Exception as exc:
        detail = one_line(exc) or "no detail"
        raise error(
            f"{source!r} is not a readable {kind} file ({type(exc).__name__}: {detail}); a valid "
            f"file is {valid}"
        ) from exc
    except BaseException as exc:
        if type(exc).__name__ != "PanicException":  # KeyboardInterrupt, SystemExit ...
            raise
        # pyo3's PanicException (a BaseException): a Rust decoder (lazrs) gave up on the data
        raise error(
            f"{source!r} is not a readable {kind} file (the decoder failed: {one_line(exc) or 'no detail'}); "
            f"a valid file is {valid}"
        ) from exc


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
    try:  # one stat: a name over the file system's limit or a loop of links is an OSError here
        st = p.stat()
    except (FileNotFoundError, NotADirectoryError):
        raise CloudFormatError(f"{str(p)!r}: no such file") from None
    except OSError as exc:
        raise CloudFormatError(
            f"{str(p)!r} cannot be read: {exc.strerror or one_line(exc)}"
        ) from None
    if stat.S_ISDIR(st.st_mode):
        raise CloudFormatError(f"{str(p)!r} is a directory; expected a point-cloud file")
    size = st.st_size
    if size == 0:
        raise CloudFormatError(f"{str(p)!r} is empty (0 bytes)")
    return p


def read_bytes(path: Path) -> bytes:
    """The whole file, with unreadable files reported as :class:`CloudFormatError`."""
    try:
        return path.read_bytes()
    except OSError as exc:
        raise CloudFormatError(f"{str(path)!r} cannot be read: {one_line(exc)}") from exc


def check_units(units) -> str:
    """Return ``units`` if it is a non-empty string, else raise naming the parameter."""
    if not isinstance(units, str):
        raise TypeError(f"`units` must be a string such as 'm' or 'mm'; got {type(units).__name__}")
    if not units.strip():
        raise ValueError("`units` must be a non-empty string such as 'm' or 'mm'; got ''")
    return units


def unstructured_cloud(
    points: NDArray, fields: dict[str, np.ndarray], *, source: str, units: str = "m", viewpoint=None
) -> PointCloud:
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
            CurvskelWarning,
            stacklevel=3,
        )
        pts = pts[finite]
        fields = {name: values[finite] for name, values in fields.items()}
    if pts.shape[0] == 0:
        raise CloudFormatError(f"{source!r} contains no points with finite coordinates")
    return PointCloud.from_points(
        pts, units=units, source=source, fields=fields, viewpoint=viewpoint
    )


def organized_cloud(
    points: NDArray,
    shape: tuple[int, int],
    fields: dict[str, np.ndarray],
    *,
    source: str,
    units: str = "m",
    viewpoint=(0.0, 0.0, 0.0),
) -> PointCloud:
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
    cloud = PointCloud.from_grid(
        grid, units=units, source=source, fields=fields, viewpoint=viewpoint
    )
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
