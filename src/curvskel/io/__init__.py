"""Reading point clouds from files, and writing results as PLY.

Readers, by format
------------------
read_cloud
    Any supported file, by extension or ``format=``.
read_ply
    PLY (ASCII / binary), including organized Stanford range grids.
read_pcd
    PCL PCD (VERSION .5 / 0.7; ascii, binary, binary_compressed).
read_xyz
    Delimited text: ``.xyz``, ``.csv``, ``.txt``, ``.pts``.
read_npy
    NumPy ``.npy`` / ``.npz``.
read_las
    LAS / LAZ survey files (laspy + lazrs; ``curvskel[survey]``).
read_e57
    E57 survey files, every scan in the common frame (pye57; ``curvskel[survey]``).
read_depth_image
    16-bit depth PNG / TIFF plus :class:`Intrinsics` (see :func:`read_intrinsics`).
from_depth
    A depth image in memory (array, Open3D ``Image`` / ``RGBDImage``) plus intrinsics.
is_recording
    Whether a path is a ROS bag (``.bag``, ``.db3``, ``.mcap`` or a ROS 2 bag folder).

Depth scales are raw units per metre everywhere, as in Open3D (1000 for
millimetres, 5000 for TUM RGB-D, 1 for metres).

Writers
-------
write_ply
    Points and per-point fields as a PLY file (written atomically).
write_las
    Points, LAS dimensions and extra-bytes dimensions as LAS / LAZ (atomically).

Result folders (the one commit protocol every writer uses)
----------------------------------------------------------
StagedResult
    A result staged inside its folder and moved in whole, replacing the earlier one; a
    commit cut short at any instruction is finished by the next writer.
FolderLock
    The one-writer lock on a result folder (``fcntl.flock``, released when the process dies).
recover
    Finish interrupted commits in a folder (with its lock held), as every writer does first.
replaced_inputs
    Whether writing a result into a folder would replace one of the inputs (refused first).
wants_las
    Whether a result also gets ``points.las`` / ``points.laz`` (asked, or read from a survey file).

Limits
------
DEFAULT_MAX_POINTS
    The point budget every reader holds a file's header to (200 M).
point_budget
    Context manager changing that default for the readers called inside it.

Every reader returns a :class:`~curvskel.cloud.PointCloud` whose ``source`` is
the path, and raises :class:`~curvskel.errors.CloudFormatError` for a missing,
empty, truncated or malformed file, always with a one-line message naming the
file (whatever the file makes a parser or a dependency raise). Every count or
size a header announces is held to the bytes present and to the point budget
``max_points`` before anything is allocated. Unstructured clouds never hold non-finite
points (they are dropped with a warning); organized clouds keep every pixel
and mark non-finite ones invalid.
"""

from __future__ import annotations

import warnings

from ..cloud import PointCloud
from ..errors import CloudFormatError, CurvskelWarning, IntrinsicsError
from ._atomic import StagedResult, recover, replaced_inputs
from ._bag import is_recording
from ._camera import clip_depth
from ._common import (
    DEFAULT_MAX_POINTS as DEFAULT_MAX_POINTS,  # a constant: importable, not in __all__
)
from ._common import check_file, check_units, point_budget, resolve_max_points
from ._convert import _as_intrinsics, as_cloud, from_depth
from ._depth import Intrinsics, read_depth_image, read_intrinsics
from ._lasout import wants_las
from ._lock import FolderLock
from ._pcd import read_pcd
from ._ply import read_ply, write_ply
from ._survey import read_e57, read_las, write_las
from ._text import read_npy, read_xyz

__all__ = [
    "FolderLock",
    "Intrinsics",
    "is_recording",
    "StagedResult",
    "as_cloud",
    "from_depth",
    "point_budget",
    "read_cloud",
    "read_depth_image",
    "read_e57",
    "read_intrinsics",
    "read_las",
    "read_npy",
    "read_pcd",
    "read_ply",
    "read_xyz",
    "recover",
    "replaced_inputs",
    "wants_las",
    "write_las",
    "write_ply",
]

#: File extension (lower case) -> format name.
EXTENSIONS = {
    ".ply": "ply",
    ".pcd": "pcd",
    ".xyz": "xyz",
    ".csv": "xyz",
    ".txt": "xyz",
    ".pts": "xyz",
    ".npy": "npy",
    ".npz": "npy",
    ".png": "depth",
    ".tif": "depth",
    ".tiff": "depth",
    ".las": "las",
    ".laz": "las",
    ".e57": "e57",
}
FORMATS = ("ply", "pcd", "xyz", "npy", "depth", "las", "e57")

_READERS = {
    "ply": read_ply,
    "pcd": read_pcd,
    "xyz": read_xyz,
    "npy": read_npy,
    "las": read_las,
    "e57": read_e57,
}


def read_cloud(
    path,
    *,
    format: str | None = None,
    intrinsics=None,
    units: str | None = None,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    max_points: int | None = None,
) -> PointCloud:
    """Read a point cloud from any supported file.

    Parameters
    ----------
    path : str or os.PathLike
        The file to read.
    format : {"ply", "pcd", "xyz", "npy", "depth", "las", "e57"}, optional
        The file format; by default chosen from the extension (any case):
        ``.ply``; ``.pcd``; ``.xyz``/``.csv``/``.txt``/``.pts``;
        ``.npy``/``.npz``; ``.png``/``.tif``/``.tiff`` (depth image);
        ``.las``/``.laz``; ``.e57`` (the last two need ``curvskel[survey]``).
    intrinsics : Intrinsics, str, os.PathLike or mapping, optional
        Required for depth images: an :class:`Intrinsics`, a path to an
        intrinsics file (see :func:`read_intrinsics`), or a mapping with keys
        ``fx``, ``fy``, ``cx``, ``cy`` and optionally ``depth_scale``,
        ``width``, ``height``; or an Open3D ``PinholeCameraIntrinsic`` or a
        3 x 3 camera matrix. Ignored (with a warning) for other formats.
    units : str, optional
        Length unit of the coordinates; default ``"m"``.
    depth_scale : float, optional
        Depth images: raw units per metre, as Open3D's ``depth_scale`` (1000
        for millimetres, 5000 for TUM RGB-D); overrides the intrinsics' value;
        default 1000. Ignored (with a warning) for other formats.
    max_depth : float, optional
        Points farther than this along z (metres for depth images, the
        cloud's units otherwise) become invalid (organized clouds) or are
        dropped (unstructured ones): the range cut of a depth camera.
    max_points : int, optional
        Point budget: a file whose header announces more points (vertices,
        rows, pixels) is refused before anything is allocated. Default
        :data:`DEFAULT_MAX_POINTS` (200 M), or the value of an enclosing
        :func:`point_budget`.

    Returns
    -------
    PointCloud
        With ``source`` set to ``str(path)``.

    Raises
    ------
    CloudFormatError
        If the file is missing, a directory, empty, has an unknown extension
        (and no ``format``), is malformed for its format, or announces more
        points than ``max_points``.
    IntrinsicsError
        If a depth image is read without ``intrinsics``, with invalid ones, or
        with a depth scale that puts its median depth outside 0.05-20 m.
    ValueError
        If ``format`` is not one of the supported names, or ``max_points`` is
        not an integer >= 1.
    ImportError
        If a LAS/LAZ or E57 file is read without ``curvskel[survey]``.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from curvskel.io import read_cloud
    >>> path = os.path.join(tempfile.mkdtemp(), "cloud.xyz")
    >>> np.savetxt(path, np.random.default_rng(0).random((5, 3)))
    >>> read_cloud(path).n_points
    5
    """
    units = "m" if units is None else check_units(units)
    max_points = resolve_max_points(max_points)
    p = check_file(path)
    if format is None:
        fmt = EXTENSIONS.get(p.suffix.lower())
        if fmt is None and p.suffix.lower() in (".bag", ".mcap", ".db3"):
            raise CloudFormatError(
                f"{str(path)!r} is a ROS recording: analyse its frames with `curvskel "
                f"sequence {str(path)!r} --topic TOPIC` (open_frames in the API)"
            )
        if fmt is None:
            raise CloudFormatError(
                f"{str(path)!r}: unknown extension {p.suffix or '(none)'!r}; supported are "
                f"{', '.join(EXTENSIONS)}; pass format= one of {', '.join(FORMATS)} to read it anyway"
            )
    else:
        if not isinstance(format, str):
            raise TypeError(f"`format` must be a string; got {type(format).__name__}")
        fmt = format.lower().lstrip(".")
        fmt = EXTENSIONS.get("." + fmt, fmt)
        if fmt not in FORMATS:
            raise ValueError(f"`format` must be one of {', '.join(FORMATS)}; got {format!r}")

    if fmt == "depth":
        if intrinsics is None:
            raise IntrinsicsError(
                f"{str(path)!r} is a depth image: camera intrinsics are needed to turn it into "
                f"points; pass `--intrinsics FILE` (JSON or PCL XML) or fx/fy/cx/cy "
                f"(and depth_scale) via `intrinsics=`"
            )
        return read_depth_image(
            path,
            _as_intrinsics(intrinsics),
            depth_scale=depth_scale,
            max_depth=max_depth,
            units=units,
            max_points=max_points,
        )
    for name, value in (("intrinsics", intrinsics), ("depth_scale", depth_scale)):
        if value is not None:
            warnings.warn(
                f"`{name}` only applies to depth images; ignored for {fmt} file {str(path)!r}",
                CurvskelWarning,
                stacklevel=2,
            )
    return clip_depth(_READERS[fmt](path, units=units, max_points=max_points), max_depth)
