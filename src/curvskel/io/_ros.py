"""ROS messages as clouds: ``sensor_msgs/Image`` and ``CompressedImage`` depth, ``CameraInfo``, ``PointCloud2``.

The messages are read by attribute (``msg.encoding``, ``msg.data`` ...), as
rosbags, rospy and rclpy all deliver them, so nothing here imports a ROS
library. ROS 1 spells the camera matrix ``K`` and ROS 2 ``k``; both are read.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import CloudFormatError, CurvskelWarning
from ._camera import clip_depth, depth_to_cloud
from ._common import organized_cloud, unpack_rgb, unstructured_cloud
from ._depth import Intrinsics

__all__ = [
    "DEPTH_ENCODINGS",
    "image_to_cloud",
    "camera_info_intrinsics",
    "pointcloud2_to_cloud",
    "stamp_seconds",
]

#: Depth encodings of ``sensor_msgs/Image`` and their unit (REP 118: 16UC1 in
#: millimetres, 32FC1 in metres; RealSense bags write mono16 millimetres).
DEPTH_ENCODINGS = {
    "16UC1": ("u2", "millimetres (REP 118)"),
    "mono16": ("u2", "millimetres"),
    "32FC1": ("f4", "metres (REP 118)"),
}
#: ``sensor_msgs/PointField`` datatypes.
_POINT_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def stamp_seconds(header) -> float | None:
    """The header stamp in seconds (None when unset, 0)."""
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return None
    sec = getattr(stamp, "sec", getattr(stamp, "secs", 0))
    nsec = getattr(stamp, "nanosec", getattr(stamp, "nsecs", 0))
    value = float(sec) + float(nsec) * 1e-9
    return value if value > 0 else None


def stamp_nanoseconds(header) -> int | None:
    """The header stamp in integer nanoseconds, exact (None when unset, 0)."""
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return None
    value = int(getattr(stamp, "sec", getattr(stamp, "secs", 0))) * 10**9 + int(
        getattr(stamp, "nanosec", getattr(stamp, "nsecs", 0))
    )
    return value if value > 0 else None


def _payload(msg) -> np.ndarray:
    data = msg.data
    return (
        data
        if isinstance(data, np.ndarray) and data.dtype == np.uint8
        else np.frombuffer(bytes(data), np.uint8)
    )


def image_depth(msg, source: str) -> np.ndarray:
    """The ``(H, W)`` raw depth of a ``sensor_msgs/Image`` (uint16 or float32, native byte order)."""
    enc = msg.encoding
    if enc not in DEPTH_ENCODINGS:
        raise CloudFormatError(
            f"{source}: image encoding {enc!r} is not a depth image; expected "
            f"{', '.join(DEPTH_ENCODINGS)} (is this the colour topic?)"
        )
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dtype = np.dtype(DEPTH_ENCODINGS[enc][0]).newbyteorder(">" if msg.is_bigendian else "<")
    data = _payload(msg)
    if h * w == 0 or step < w * dtype.itemsize or data.size < h * step:
        raise CloudFormatError(
            f"{source}: a {w}x{h} {enc} image needs {h} rows of at least "
            f"{w * dtype.itemsize} bytes; got step {step} and {data.size} bytes"
        )
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    return np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(dtype.newbyteorder("="))


def camera_info_intrinsics(msg, source: str) -> Intrinsics:
    """Pinhole intrinsics of a ``sensor_msgs/CameraInfo`` (its K matrix; distortion is not undone)."""
    k = np.asarray(
        getattr(msg, "k", None) if hasattr(msg, "k") else getattr(msg, "K", None), dtype=np.float64
    )
    if k.size != 9 or k[0] <= 0 or k[4] <= 0:
        raise CloudFormatError(
            f"{source}: CameraInfo has no calibration (K = {k.tolist()}); give "
            "--info-topic with a calibrated camera_info topic"
        )
    d = np.asarray(
        getattr(msg, "d", None) if hasattr(msg, "d") else getattr(msg, "D", []), dtype=np.float64
    )
    if d.size and np.any(np.abs(d) > 1e-9):
        warnings.warn(
            f"{source}: the camera's distortion coefficients {d.round(4).tolist()} are not undone; "
            "use the rectified depth topic (image_rect) for exact geometry",
            CurvskelWarning,
            stacklevel=3,
        )
    size = {"width": int(msg.width), "height": int(msg.height)} if msg.width and msg.height else {}
    return Intrinsics(fx=float(k[0]), fy=float(k[4]), cx=float(k[2]), cy=float(k[5]), **size)


def image_to_cloud(
    msg,
    intrinsics: Intrinsics,
    *,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    source: str = "image",
    acquisition: dict | None = None,
):
    """An organized cloud from a depth ``sensor_msgs/Image`` or ``CompressedImage`` and its camera.

    Without ``depth_scale`` (or one in ``intrinsics``) the encoding sets it:
    1000 raw units per metre for 16UC1 / mono16 (millimetres), 1 for 32FC1.
    A ``CompressedImage`` (it has a ``format``) is decoded by
    :func:`~curvskel.io._compressed.compressed_depth`, held to the camera's
    width x height and the point budget.
    """
    if hasattr(msg, "format"):
        from ._common import resolve_max_points
        from ._compressed import compressed_depth

        size = (
            (intrinsics.width, intrinsics.height)
            if intrinsics.width and intrinsics.height
            else None
        )
        budget = resolve_max_points(None)
        raw, form = compressed_depth(
            msg, source, min(budget, size[0] * size[1]) if size else budget, size=size
        )
        encoding = form.encoding
        record = {
            "encoding": encoding,
            "compression": str(msg.format),
            "frame_id": msg.header.frame_id,
        }
    else:
        raw = image_depth(msg, source)
        encoding = msg.encoding
        record = {"encoding": encoding, "frame_id": msg.header.frame_id}
    record.update(acquisition or {})
    if depth_scale is None and intrinsics.depth_scale is None:
        record["depth_scale_from"] = f"{encoding}: {DEPTH_ENCODINGS[encoding][1]}"
    return depth_to_cloud(
        raw,
        intrinsics,
        depth_scale=depth_scale,
        max_depth=max_depth,
        source=source,
        acquisition=record,
    )


def pointcloud2_to_cloud(
    msg,
    *,
    max_depth: float | None = None,
    source: str = "PointCloud2",
    acquisition: dict | None = None,
):
    """A cloud from a ``sensor_msgs/PointCloud2``: organized when ``height > 1``.

    ``x``, ``y``, ``z`` (float32 or float64) are the points, in metres (REP
    103); every other single-valued field is kept (a packed ``rgb``/``rgba``
    also as ``red``, ``green``, ``blue``). Non-finite points are invalid
    pixels (organized) or dropped. The viewpoint is the frame's origin when
    the cloud is organized or its frame is an optical frame (a camera's).
    """
    h, w, step, row = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        kind = _POINT_FIELD_TYPES.get(int(f.datatype))
        if kind is None or int(f.count) != 1 or f.name in names or not f.name:
            continue
        names.append(f.name)
        formats.append(order + kind)
        offsets.append(int(f.offset))
    missing = [c for c in "xyz" if c not in names]
    if missing:
        raise CloudFormatError(
            f"{source}: PointCloud2 has no {', '.join(missing)} field; fields are "
            f"{[f.name for f in msg.fields]}"
        )
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    data = _payload(msg)
    if h * w == 0 or row < w * step or data.size < h * row:
        raise CloudFormatError(
            f"{source}: a {w}x{h} PointCloud2 of {step}-byte points needs {h} rows of "
            f"{row} bytes; got {data.size} bytes"
        )
    records = (
        np.ascontiguousarray(data[: h * row].reshape(h, row)[:, : w * step])
        .view(dtype)
        .reshape(h * w)
    )
    points = np.stack([records[c].astype(np.float64) for c in "xyz"], axis=1)
    fields = unpack_rgb(
        {n: records[n].astype(records[n].dtype.newbyteorder("=")) for n in names if n not in "xyz"}
    )
    frame = str(msg.header.frame_id)
    viewpoint = (0.0, 0.0, 0.0) if h > 1 or "optical" in frame else None
    if h > 1:
        cloud = organized_cloud(points, (h, w), fields, source=source, viewpoint=viewpoint)
    else:
        with warnings.catch_warnings():  # a non-dense PointCloud2 declares its NaN points
            warnings.simplefilter("ignore")
            cloud = unstructured_cloud(points, fields, source=source, viewpoint=viewpoint)
    import dataclasses

    cloud = dataclasses.replace(cloud, acquisition={"frame_id": frame, **(acquisition or {})})
    return clip_depth(cloud, max_depth)
