"""Argument checks shared by every public function.

Validation happens once, at the public boundary; messages name the
parameter, what was expected and what was received.
"""

from __future__ import annotations

import numbers
from typing import Literal, overload

import numpy as np
from numpy.typing import NDArray

from ._kernels import compiling  # noqa: F401 - numba's compilations timed from the first
from ._kernels._first_run import use_peer
from ._kernels.cells_numpy import duplicates_numpy
from ._kernels.duplicates import _duplicates

__all__ = [
    "MAX_BINS",
    "MAX_LEVELS",
    "MAX_PATHS",
    "as_points",
    "check_positive",
    "check_positive_int",
    "check_fraction",
    "check_shape",
    "count_duplicates",
    "finite_rows",
    "valid_subset",
]


def as_points(
    points, name: str = "points", *, allow_nonfinite: bool = False
) -> NDArray[np.float64]:
    """Return ``points`` as a C-contiguous ``(N, 3) float64`` array (a copy if needed).

    Raises ``ValueError`` on a wrong shape or, unless ``allow_nonfinite``, on
    NaN / infinite coordinates, naming the offending count and the fix.
    """
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"`{name}` must be an array of numbers of shape (N, 3); got {type(points).__name__}"
        ) from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"`{name}` must have shape (N, 3); got {arr.shape}")
    arr = np.ascontiguousarray(arr)
    if not allow_nonfinite:
        bad = ~finite_rows(arr)
        n_bad = int(bad.sum())
        if n_bad:
            first = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"`{name}` has {n_bad} point(s) with NaN or infinite coordinates "
                f"(first at index {first}); remove them first, e.g. "
                f"points[np.isfinite(points).all(axis=1)], or load the file as an organized cloud "
                f"where non-finite points are treated as invalid pixels"
            )
    return arr


def valid_subset(points, valid):
    """``points`` as :func:`as_points` returns them (non-finite rows allowed where ``valid`` is
    given) and the rows of the valid ones (all rows without ``valid``), raising unless ``valid``
    is one flag per point and the points it marks are finite."""
    pts = as_points(points, allow_nonfinite=valid is not None)
    if valid is None:
        return pts, np.arange(len(pts))
    valid = np.asarray(valid, dtype=bool)
    if valid.shape != (len(pts),):
        raise ValueError(f"`valid` must have shape ({len(pts)},); got {valid.shape}")
    if not finite_rows(pts)[valid].all():  # (no copy of the valid points)
        raise ValueError("`points` marked valid must have finite coordinates")
    return pts, np.flatnonzero(valid)


def finite_rows(points) -> NDArray[np.bool_]:
    """Which rows of the ``(N, 3)`` ``points`` have three finite coordinates:
    ``np.isfinite(points).all(axis=1)`` column by column (no (N, 3) temporary; a million
    rows 9 ms, where a compiled pass took 4 ms and 0.2-0.3 s to compile on a first run,
    ``benchmarks/COMPILE.md``)."""
    pts = np.asarray(points, dtype=np.float64)
    out = np.isfinite(pts[:, 0])
    out &= np.isfinite(pts[:, 1])
    out &= np.isfinite(pts[:, 2])
    return out


@overload
def check_positive(value, name: str, *, allow_none: Literal[False] = ...) -> float: ...
@overload
def check_positive(value, name: str, *, allow_none: bool) -> float | None: ...
def check_positive(value, name: str, *, allow_none: bool = False) -> float | None:
    """Return ``value`` as a float, raising ``ValueError`` unless it is finite and > 0."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a positive number; got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"`{name}` must be a finite number > 0; got {value!r}")
    return value


#: Largest histogram bins, curvature levels and skeleton paths accepted: far beyond any use
#: (the defaults are 256, 8 and 12), and small enough that the arrays and loops they size stay
#: cheap (``bins=10**9`` would ask for 7.5 GiB of bin edges).
MAX_BINS = 1_000_000
MAX_LEVELS = 10_000
MAX_PATHS = 10_000


@overload
def check_positive_int(
    value,
    name: str,
    *,
    minimum: int = 1,
    maximum: int | None = None,
    allow_none: Literal[False] = ...,
) -> int: ...
@overload
def check_positive_int(
    value, name: str, *, minimum: int = 1, maximum: int | None = None, allow_none: bool
) -> int | None: ...
def check_positive_int(
    value, name: str, *, minimum: int = 1, maximum: int | None = None, allow_none: bool = False
) -> int | None:
    """Return ``value`` as an int, raising unless it is an integer in ``[minimum, maximum]``."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer >= {minimum}; got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}; got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"`{name}` must be an integer >= {minimum} and <= {maximum}; got {value}")
    return value


def check_fraction(value, name: str, *, inclusive_zero: bool = False) -> float:
    """Return ``value`` as a float in (0, 1) (or [0, 1) with ``inclusive_zero``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a number in (0, 1); got {value!r}")
    value = float(value)
    low_ok = value >= 0 if inclusive_zero else value > 0
    if not (np.isfinite(value) and low_ok and value < 1):
        raise ValueError(
            f"`{name}` must be a number in {'[0' if inclusive_zero else '(0'}, 1); got {value!r}"
        )
    return value


def check_shape(shape, name: str = "shape") -> tuple[int, int]:
    """Return ``shape`` as ``(H, W)`` of positive ints, or raise naming ``name``."""
    try:
        h, w = shape
    except (TypeError, ValueError):
        raise ValueError(
            f"`{name}` must be a pair (H, W) of positive integers; got {shape!r}"
        ) from None
    return check_positive_int(h, name), check_positive_int(w, name)


def count_duplicates(points) -> int:
    """How many rows of the finite (M, 3) ``points`` repeat an earlier row exactly (-0.0 == 0.0)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    size = 1 << max(1, 2 * len(pts) - 1).bit_length()  # a power of two >= 2 M
    table = np.full(size, -1, dtype=np.int32 if size < 2**31 else np.int64)
    # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
    duplicates = duplicates_numpy if use_peer(_duplicates, len(pts)) else _duplicates
    return int(duplicates(pts, table))
