"""What a user holds -> a PointCloud: arrays, Open3D objects, depth images with their camera.

The one place user data and camera descriptions are converted, above the
readers (:mod:`._camera` turns a depth array into points, :mod:`._depth`
reads depth images and intrinsics files).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..cloud import PointCloud
from ..errors import IntrinsicsError
from ._camera import _depth_array, depth_to_cloud, open3d_points
from ._common import check_units
from ._depth import Intrinsics, read_intrinsics

__all__ = ["as_cloud", "from_depth"]


def as_cloud(
    data, *, units: str = "m", intrinsics=None, depth_scale: float | None = None
) -> PointCloud:
    """Turn what a user holds into a :class:`PointCloud` (the one place that does).

    Parameters
    ----------
    data : PointCloud, array_like, Open3D point cloud or depth image
        A :class:`PointCloud` (returned as it is); an ``(N, 3)`` array; an
        ``(H, W, 3)`` organized grid (non-finite = invalid pixel); an object
        with ``.points`` (Open3D's ``geometry.PointCloud``:
        ``np.asarray(pc.points)``) or ``.point.positions`` (Open3D's tensor
        ``t.geometry.PointCloud``), whose colours are kept; or, with
        ``intrinsics``, a depth image (an ``(H, W)`` array, an Open3D
        ``Image`` or ``RGBDImage``; see :func:`curvskel.from_depth`). Open3D
        is never imported: its objects are recognised by these attributes.
    units : str, optional
        Length unit of the coordinates of arrays and point clouds.
    intrinsics : optional
        The camera of a depth image (anything :func:`curvskel.from_depth` takes).
    depth_scale : float, optional
        Raw depth units per metre of a depth image (Open3D's convention).

    Returns
    -------
    PointCloud
        Never a view of the caller's array.

    Raises
    ------
    TypeError
        If ``data`` is a depth image and no ``intrinsics`` are given.
    """
    if isinstance(data, PointCloud):
        return data
    if intrinsics is not None:
        return from_depth(data, intrinsics, depth_scale=depth_scale, units=units)
    if (hasattr(data, "depth") and hasattr(data, "color")) or type(data).__name__ == "Image":
        raise TypeError(
            f"a {type(data).__name__} is a depth image: pass the camera as `intrinsics=` (an "
            "Open3D PinholeCameraIntrinsic, an Intrinsics or fx/fy/cx/cy), or turn it into "
            "points with curvskel.from_depth(depth, intrinsics, depth_scale=...)"
        )
    found = open3d_points(data)
    if found is not None:
        points, fields = found
        return PointCloud.from_points(
            points, units=units, source=type(data).__name__, fields=fields
        )
    arr = np.asarray(data, dtype=np.float64) if not isinstance(data, np.ndarray) else data
    if arr.ndim == 3:
        return PointCloud.from_grid(arr, units=units, source="array")
    return PointCloud.from_points(arr, units=units, source="array")


def from_depth(
    depth,
    intrinsics,
    *,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    units: str = "m",
) -> PointCloud:
    """An organized cloud from a depth image in memory.

    Parameters
    ----------
    depth : (H, W) array_like, or an Open3D ``Image`` / ``RGBDImage``
        Raw depth; 0 and non-finite values mark pixels without a measurement.
        An ``RGBDImage``'s colour (or intensity) becomes the ``red``, ``green``,
        ``blue`` (or ``intensity``) fields.
    intrinsics : Intrinsics, mapping, path, Open3D ``PinholeCameraIntrinsic`` or (3, 3) array_like
        The pinhole camera (see :func:`curvskel.io.read_cloud`); a 3 x 3 matrix
        is ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
    depth_scale : float, optional
        Raw depth units per metre, as Open3D's ``depth_scale``: 1000 for
        millimetres, 5000 for TUM RGB-D, 1 for metres. Default: the intrinsics'
        value, else 1000 for integer depth and 1 for float depth (an Open3D
        ``RGBDImage`` holds float metres already).
    max_depth : float, optional
        Pixels farther than this many metres become invalid (Open3D's ``depth_trunc``).
    units : str, optional
        Unit label of the result (the coordinates are metres).

    Returns
    -------
    PointCloud
        Organized ``(H, W)``, camera frame (x right, y down, z forward),
        viewpoint at the origin; ``acquisition`` records the depth scale used.

    Raises
    ------
    IntrinsicsError
        If the intrinsics are invalid or do not fit the image, or the depth
        scale puts the median depth outside ``PLAUSIBLE_DEPTH`` (0.05-20 m).

    Notes
    -----
    For the pixel in column :math:`u`, row :math:`v` with raw value :math:`d`,

    .. math::

        Z = d / s, \\qquad X = (u - c_x)\\,Z / f_x, \\qquad Y = (v - c_y)\\,Z / f_y,

    with :math:`s` = ``depth_scale``, as Open3D's ``create_from_depth_image``.

    Examples
    --------
    >>> import numpy as np
    >>> from curvskel import from_depth
    >>> depth = np.full((4, 6), 1500, dtype=np.uint16)  # 1.5 m, in millimetres
    >>> cloud = from_depth(depth, {"fx": 500, "fy": 500, "cx": 2.5, "cy": 1.5})
    >>> cloud.shape, float(cloud.grid[0, 0, 2]), cloud.acquisition["depth_scale"]
    ((4, 6), 1.5, 1000.0)
    """
    raw, colour = _depth_array(depth)
    return depth_to_cloud(
        raw,
        _as_intrinsics(intrinsics),
        depth_scale=depth_scale,
        max_depth=max_depth,
        source=type(depth).__name__ if not isinstance(depth, np.ndarray) else "array",
        units=check_units(units),
        colour=colour,
    )


def _as_intrinsics(value) -> Intrinsics:
    """Intrinsics from anything a user may hold: the one place intrinsics are converted."""
    if isinstance(value, Intrinsics):
        return value
    if hasattr(value, "intrinsic_matrix"):  # Open3D's PinholeCameraIntrinsic, never imported
        size = {
            k: int(getattr(value, k))
            for k in ("width", "height")
            if int(getattr(value, k, 0) or 0) > 0
        }
        return _from_matrix(value.intrinsic_matrix, size)
    if not isinstance(value, (str, os.PathLike, Mapping)) and np.shape(value) == (3, 3):
        return _from_matrix(value, {})
    if isinstance(value, (str, os.PathLike)):
        return read_intrinsics(Path(value))
    if isinstance(value, Mapping):
        known = {f.name for f in dataclasses.fields(Intrinsics)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise IntrinsicsError(
                f"`intrinsics` has unknown keys {unknown}; expected {sorted(known)}"
            )
        try:
            return Intrinsics(**value)
        except TypeError as exc:  # a required key is missing
            raise IntrinsicsError(f"`intrinsics` needs fx, fy, cx, cy: {exc}") from exc
    raise IntrinsicsError(
        f"`intrinsics` must be an Intrinsics, a path to an intrinsics file, a mapping with "
        f"fx, fy, cx, cy, an Open3D PinholeCameraIntrinsic or a 3 x 3 camera matrix; got "
        f"{type(value).__name__}"
    )


def _from_matrix(matrix, size: dict) -> Intrinsics:
    k = np.asarray(matrix.numpy() if hasattr(matrix, "numpy") else matrix, dtype=np.float64)
    if k.shape != (3, 3) or not np.allclose(k[2], [0, 0, 1]) or k[1, 0] != 0:
        raise IntrinsicsError(
            f"a camera matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]; got {k.tolist()}"
        )
    return Intrinsics(
        fx=float(k[0, 0]), fy=float(k[1, 1]), cx=float(k[0, 2]), cy=float(k[1, 2]), **size
    )
