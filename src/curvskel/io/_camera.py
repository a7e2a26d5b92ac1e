"""Depth-camera frames: the depth scale, back-projection, and Open3D objects by duck typing.

Every depth frame curvskel reads — a depth PNG/TIFF, a ROS depth image, an
in-memory array, an Open3D ``Image``/``RGBDImage`` — becomes points here, so
the depth-scale convention, its plausibility check and the pinhole formula
live in one place. Open3D is never imported: its objects are recognised by
what they hold (``.points``, ``.point.positions``, ``.depth``,
``.intrinsic_matrix``).
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ..errors import IntrinsicsError

__all__ = ["PLAUSIBLE_DEPTH", "COMMON_DEPTH_SCALES"]

#: Median depth (metres) a camera frame may have; a depth scale that puts it
#: outside is refused (a mm image read as metres, or the other way round).
PLAUSIBLE_DEPTH = (0.05, 20.0)
#: Raw depth units per metre assumed for integer depth without a stated scale:
#: millimetres (Kinect, RealSense, PCL grabbers, ROS 16UC1 per REP 118; Open3D's default).
INTEGER_DEPTH_SCALE = 1000.0
#: ... and for floating-point depth (ROS 32FC1, Open3D's float images): metres.
FLOAT_DEPTH_SCALE = 1.0
COMMON_DEPTH_SCALES = (
    "1000 for millimetre depth (Kinect, RealSense, PCL, ROS 16UC1), "
    "5000 for the TUM RGB-D benchmark, 1 for depth in metres (ROS 32FC1)"
)


def check_depth_scale(value, name: str = "depth_scale") -> float:
    """A depth scale (raw units per metre) as a finite float > 0."""
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise IntrinsicsError(
            f"`{name}` must be a finite number > 0 (raw depth units per metre, as in "
            f"Open3D: {COMMON_DEPTH_SCALES}); got {value!r}"
        )
    return float(value)


def check_max_depth(value) -> float | None:
    if value is None:
        return None
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"`max_depth` must be a finite number > 0 (metres); got {value!r}")
    return float(value)


def default_depth_scale(raw: np.ndarray) -> float:
    """The depth scale of raw depth that does not state one: by its data type."""
    return FLOAT_DEPTH_SCALE if raw.dtype.kind == "f" else INTEGER_DEPTH_SCALE


def depth_to_cloud(
    raw: NDArray,
    intrinsics,
    *,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    source: str = "depth",
    units: str = "m",
    acquisition: dict | None = None,
    colour: NDArray | None = None,
) -> PointCloud:
    """Back-project an ``(H, W)`` raw depth image to an organized cloud in the camera frame.

    ``depth_scale`` (raw units per metre) overrides the intrinsics' one; without
    either it follows the data type (:func:`default_depth_scale`). Raw 0 and
    non-finite values are pixels without a measurement. The scale actually used,
    where it came from and the intrinsics are recorded in the cloud's
    ``acquisition`` (beside what the caller passes there).

    Raises
    ------
    IntrinsicsError
        If the image size differs from the intrinsics' or the depth scale puts
        the median depth outside :data:`PLAUSIBLE_DEPTH`.
    """
    raw = np.asarray(raw)
    if raw.ndim != 2 or raw.dtype.kind not in "uif":
        raise ValueError(
            f"a depth image must be an (H, W) array of numbers; got dtype {raw.dtype} and shape "
            f"{raw.shape}"
        )
    h, w = raw.shape
    if (intrinsics.width is not None and intrinsics.width != w) or (
        intrinsics.height is not None and intrinsics.height != h
    ):
        raise IntrinsicsError(
            f"{source!r} is {w}x{h} (width x height) but the intrinsics are for "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    if depth_scale is not None:
        scale, origin = check_depth_scale(depth_scale), "given"
    elif intrinsics.depth_scale is not None:
        scale, origin = intrinsics.depth_scale, "intrinsics"
    else:
        scale = default_depth_scale(raw)
        origin = "float depth: metres" if raw.dtype.kind == "f" else "integer depth: millimetres"
    max_depth = check_max_depth(max_depth)
    values = raw.astype(np.float64)
    invalid = ~np.isfinite(values) | (values <= 0)
    # the product with 1/scale (0.001 for millimetres) keeps the coordinates of earlier
    # versions, which multiplied by metres per unit, bit for bit; raw / scale differs by an ulp
    z = values * (1.0 / scale)
    _check_plausible(z[~invalid], scale, origin, source)
    if max_depth is not None:
        invalid |= z > max_depth
    z[invalid] = np.nan
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    grid = np.empty((h, w, 3))
    grid[..., 0] = (u - intrinsics.cx) * z / intrinsics.fx
    grid[..., 1] = (v - intrinsics.cy) * z / intrinsics.fy
    grid[..., 2] = z
    record = {
        "depth_scale": scale,
        "depth_scale_from": origin,
        "max_depth": max_depth,
        "intrinsics": {
            "fx": intrinsics.fx,
            "fy": intrinsics.fy,
            "cx": intrinsics.cx,
            "cy": intrinsics.cy,
        },
    }
    record.update(acquisition or {})
    fields = {} if colour is None else _colour_fields(colour, (h, w))
    cloud = PointCloud.from_grid(
        grid, units=units, source=source, fields=fields, viewpoint=(0.0, 0.0, 0.0)
    )
    return _with_acquisition(cloud, record)


def _check_plausible(z: NDArray, scale: float, origin: str, source: str) -> None:
    if z.size == 0:
        return
    median = float(np.median(z))
    lo, hi = PLAUSIBLE_DEPTH
    if not lo <= median <= hi:
        raise IntrinsicsError(
            f"{source!r}: depth_scale {scale:g} ({origin}) puts the median depth at {median:.4g} m, outside "
            f"{lo:g}-{hi:g} m; depth_scale is raw units per metre, as in Open3D: {COMMON_DEPTH_SCALES}; "
            f"pass the right one (--depth-scale, or depth_scale=)"
        )


def _colour_fields(colour, shape) -> dict[str, np.ndarray]:
    arr = np.asarray(colour)
    n = shape[0] * shape[1]
    if arr.shape[:2] != tuple(shape):
        raise ValueError(
            f"the colour image is {arr.shape[:2]} but the depth image is {tuple(shape)}"
        )
    if arr.dtype.kind == "f":  # Open3D's float colour in [0, 1]
        arr = np.clip(np.rint(arr * 255.0), 0, 255).astype(np.uint8)
    if arr.ndim == 2:
        return {"intensity": arr.reshape(n)}
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        flat = arr.reshape(n, arr.shape[2]).astype(np.uint8)
        return {"red": flat[:, 0], "green": flat[:, 1], "blue": flat[:, 2]}
    raise ValueError(f"the colour image must be (H, W), (H, W, 3) or (H, W, 4); got {arr.shape}")


def _with_acquisition(cloud: PointCloud, record: dict) -> PointCloud:
    import dataclasses

    return dataclasses.replace(cloud, acquisition={**(cloud.acquisition or {}), **record})


def clip_depth(cloud: PointCloud, max_depth: float | None) -> PointCloud:
    """Points farther than ``max_depth`` along z: invalid (organized) or dropped (unstructured)."""
    max_depth = check_max_depth(max_depth)
    if max_depth is None:
        return cloud
    import dataclasses

    far = cloud.valid & (cloud.points[:, 2] > max_depth)
    record = {**(cloud.acquisition or {}), "max_depth": max_depth}
    if cloud.organized:
        points = cloud.points.copy()
        points[far] = np.nan
        return dataclasses.replace(
            cloud, points=points, valid=cloud.valid & ~far, acquisition=record
        )
    keep = ~far
    return dataclasses.replace(
        cloud,
        points=cloud.points[keep],
        valid=cloud.valid[keep],
        fields={k: v[keep] for k, v in cloud.fields.items()},
        acquisition=record,
    )


def _depth_array(obj) -> tuple[np.ndarray, np.ndarray | None]:
    """The raw depth (and colour, if any) of an array, an Open3D ``Image`` or ``RGBDImage``."""
    colour = None
    if hasattr(obj, "depth") and hasattr(obj, "color"):  # Open3D RGBDImage (legacy or tensor)
        colour = _image_array(obj.color)
        obj = obj.depth
    return _image_array(obj), colour


def _image_array(obj) -> np.ndarray:
    if hasattr(obj, "as_tensor"):  # open3d.t.geometry.Image: an (H, W, C) tensor
        obj = obj.as_tensor()
    if hasattr(obj, "numpy") and not isinstance(obj, np.ndarray):  # an Open3D / torch tensor
        obj = obj.cpu().numpy() if hasattr(obj, "cpu") else obj.numpy()
    arr = np.asarray(obj)  # a legacy open3d.geometry.Image exposes its buffer
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    return arr


def open3d_points(obj) -> tuple[np.ndarray, dict] | None:
    """The points (and colours) of an Open3D point cloud, legacy or tensor; None for anything else."""
    if hasattr(obj, "point") and hasattr(obj.point, "positions"):  # open3d.t.geometry.PointCloud
        pts = _image_array(obj.point.positions)
        try:
            colours = _image_array(obj.point.colors)
        except (AttributeError, KeyError, RuntimeError):
            colours = None
    elif hasattr(obj, "points") and not isinstance(obj, (PointCloud, np.ndarray)):
        pts = np.asarray(obj.points)
        colours = np.asarray(obj.colors) if hasattr(obj, "colors") else None
    else:
        return None
    fields = {}
    if (
        colours is not None
        and colours.ndim == 2
        and colours.shape[0] == pts.shape[0]
        and pts.shape[0]
    ):
        fields = _colour_fields(colours[:, None, :], (pts.shape[0], 1))
    return pts, fields
