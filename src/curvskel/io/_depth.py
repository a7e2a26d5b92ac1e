"""Depth images (16-bit PNG / TIFF) and the pinhole intrinsics that turn them into points."""

from __future__ import annotations

import json
import math
import numbers
import os
import re
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cloud import PointCloud
from ..errors import CloudFormatError, IntrinsicsError
from ._camera import INTEGER_DEPTH_SCALE, check_max_depth, depth_to_cloud
from ._common import (
    check_bytes_present,
    check_file,
    check_point_budget,
    check_units,
    file_errors,
    resolve_max_points,
)

__all__ = ["Intrinsics", "read_depth_image", "read_intrinsics"]

#: Depth scale (raw units per metre) of 16-bit images without one: millimetres (Kinect/OpenNI,
#: RealSense, PCL; Open3D's default).
DEFAULT_DEPTH_SCALE = INTEGER_DEPTH_SCALE
_VALID_IMAGE = "a single-channel 16-bit PNG or TIFF depth image"
_VALID_INTRINSICS = (
    "a JSON object with fx, fy, cx, cy (or Open3D's 'intrinsic_matrix'), or PCL "
    "grabber XML with a <depth> block"
)
#: Integers in an intrinsics JSON longer than this are read as floats (a 400-digit fx is then
#: an infinite fx, reported as such, not an OverflowError).
_MAX_INT_DIGITS = 20
#: Deflate (PNG, TIFF compression 8) never expands data more than 1032-fold.
_DEFLATE_MAX_RATIO = 1032


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth camera.

    Attributes
    ----------
    fx, fy : float
        Focal lengths in pixels (> 0).
    cx, cy : float
        Principal point in pixels (column, row), pixel centres at integers.
    depth_scale : float or None
        Raw depth units per metre (> 0), as Open3D's ``depth_scale``: 1000
        for millimetre images (Kinect/OpenNI, RealSense, PCL), 5000 for the
        TUM RGB-D benchmark, 1 for depth in metres. ``None`` (the default):
        by the image's data type, 1000 for integer depth, 1 for float depth.
    width, height : int or None
        Image size the intrinsics belong to, checked against the image when
        given.

    Raises
    ------
    IntrinsicsError
        If a focal length or the depth scale is not a finite positive number,
        the principal point is not finite, or a size is not a positive integer.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float | None = None
    width: int | None = None
    height: int | None = None

    def __post_init__(self):
        for name in ("fx", "fy", "depth_scale", "cx", "cy"):
            value = getattr(self, name)
            if value is None and name == "depth_scale":
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise IntrinsicsError(f"intrinsics `{name}` must be a number; got {value!r}")
            value = float(value)
            if not math.isfinite(value) or (name in ("fx", "fy", "depth_scale") and value <= 0):
                expected = (
                    "a finite number > 0" if name in ("fx", "fy", "depth_scale") else "finite"
                )
                raise IntrinsicsError(f"intrinsics `{name}` must be {expected}; got {value!r}")
            object.__setattr__(self, name, value)
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
                raise IntrinsicsError(
                    f"intrinsics `{name}` must be a positive integer or None; got {value!r}"
                )
            object.__setattr__(self, name, int(value))


def read_intrinsics(path, *, depth_scale: float | None = None) -> Intrinsics:
    """Read camera intrinsics from a JSON or PCL grabber XML file.

    Parameters
    ----------
    path : str or os.PathLike
        ``.json``: either flat ``{"fx", "fy", "cx", "cy"[, "depth_scale",
        "width", "height"]}`` or Open3D's ``PinholeCameraIntrinsic`` format
        ``{"width", "height", "intrinsic_matrix": [9 numbers, column-major]}``.
        A JSON ``depth_scale`` is Open3D's: raw units per metre.
        ``.xml``: PCL ImageGrabber format, using the ``<depth>`` block's
        ``focal_length_x/y``, ``principal_point_x/y`` and
        ``z_multiplication_factor`` (metres per raw unit: its inverse is the
        depth scale).
    depth_scale : float, optional
        Raw depth units per metre; overrides the file's value. Without either,
        the depth scale stays ``None``: 1000 (millimetres) for the 16-bit
        images of :func:`read_depth_image`.

    Returns
    -------
    Intrinsics

    Raises
    ------
    IntrinsicsError
        If the file is missing, unparsable, lacks a value, or holds invalid
        values (e.g. ``fx <= 0``).

    Notes
    -----
    A wrong depth scale is caught when an image is read: one that puts the
    frame's median depth outside 0.05-20 m is refused.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`path` must be a str or os.PathLike; got {type(path).__name__}")
    p = Path(path)
    if not p.is_file():
        raise IntrinsicsError(f"intrinsics file {str(p)!r} does not exist or is not a file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise IntrinsicsError(f"intrinsics file {str(p)!r} cannot be read: {exc}") from exc
    with file_errors(str(p), "intrinsics", _VALID_INTRINSICS, error=IntrinsicsError):
        if p.suffix.lower() == ".xml" or text.lstrip().startswith("<"):
            values = _parse_pcl_xml(text, str(p))
            if isinstance(values.get("depth_scale"), float) and values["depth_scale"] > 0:
                values["depth_scale"] = 1.0 / values["depth_scale"]  # PCL: metres per unit
        else:
            values = _parse_json(text, str(p))
    if depth_scale is not None:
        values["depth_scale"] = depth_scale
    return Intrinsics(**values)


def _parse_json(text: str, source: str) -> dict:
    try:
        obj = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise IntrinsicsError(f"intrinsics file {source!r} is not valid JSON: {exc}") from exc
    except RecursionError:
        raise IntrinsicsError(
            f"intrinsics file {source!r} is nested too deeply to be the flat "
            f"JSON object of fx, fy, cx, cy it should be"
        ) from None
    if not isinstance(obj, dict):
        raise IntrinsicsError(f"intrinsics file {source!r} must hold a JSON object")
    out: dict = {}
    if "intrinsic_matrix" in obj:
        m = obj["intrinsic_matrix"]
        if (
            not isinstance(m, list)
            or len(m) != 9
            or not all(isinstance(v, numbers.Real) for v in m)
        ):
            raise IntrinsicsError(
                f"{source!r}: 'intrinsic_matrix' must be a list of 9 numbers (3x3, column-major); "
                f"got {m!r}"
            )
        # Column-major K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]: m[2], m[5] are K[2,0], K[2,1].
        if m[2] != 0 or m[5] != 0 or m[8] != 1:
            raise IntrinsicsError(
                f"{source!r}: 'intrinsic_matrix' {m} does not end with the row (0, 0, 1) when read "
                f"column-major as Open3D writes it (is it row-major?)"
            )
        out.update(fx=m[0], fy=m[4], cx=m[6], cy=m[7])
    else:
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in obj]
        if missing:
            raise IntrinsicsError(
                f"intrinsics file {source!r} lacks {', '.join(missing)}; expected keys fx, fy, "
                f"cx, cy (and optionally depth_scale, width, height), or Open3D's "
                f"'intrinsic_matrix'"
            )
        out.update({k: obj[k] for k in ("fx", "fy", "cx", "cy")})
    for k in ("width", "height", "depth_scale"):
        if obj.get(k) is not None:
            out[k] = obj[k]
    return out


def _parse_int(digits: str) -> int | float:
    return int(digits) if len(digits.lstrip("-")) <= _MAX_INT_DIGITS else float(digits)


def _parse_pcl_xml(text: str, source: str) -> dict:
    try:
        # PCL writes two top-level elements (<rgb>, <depth>), which is not one XML document.
        body = re.sub(r"^\s*<\?xml[^>]*\?>", "", text)
        root = ET.fromstring(f"<root>{body}</root>")
    except ET.ParseError as exc:
        raise IntrinsicsError(f"intrinsics file {source!r} is not valid XML: {exc}") from exc
    block = root.find("depth")
    if block is None:
        raise IntrinsicsError(f"{source!r}: PCL intrinsics XML has no <depth> element")
    tags = {
        "fx": "focal_length_x",
        "fy": "focal_length_y",
        "cx": "principal_point_x",
        "cy": "principal_point_y",
        "depth_scale": "z_multiplication_factor",
    }
    out = {}
    for key, tag in tags.items():
        node = block.find(tag)
        if node is None:
            if key == "depth_scale":
                continue
            raise IntrinsicsError(f"{source!r}: <depth> has no <{tag}> element")
        try:
            out[key] = float((node.text or "").strip())
        except ValueError:
            raise IntrinsicsError(
                f"{source!r}: <{tag}> must hold a number; got {node.text!r}"
            ) from None
    return out


def read_depth_image(
    path,
    intrinsics: Intrinsics,
    *,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    units: str = "m",
    max_points: int | None = None,
) -> PointCloud:
    """Back-project a 16-bit depth image (PNG or TIFF) to an organized cloud.

    Parameters
    ----------
    path : str or os.PathLike
        A single-channel 16-bit image; 0 marks pixels without a measurement.
    intrinsics : Intrinsics
        The depth camera's pinhole parameters (and depth scale).
    depth_scale : float, optional
        Raw units per metre (Open3D's convention: 1000 for millimetres, 5000
        for TUM RGB-D); overrides the intrinsics' value. Without either, 1000.
    max_depth : float, optional
        Pixels farther than this (in metres) become invalid.
    units : str, optional
        Unit label of the result; the coordinates are computed in metres, so
        leave this at ``"m"`` unless you know better.
    max_points : int, optional
        Pixel budget: a larger image is refused from its header, before it is
        decoded. Default :data:`DEFAULT_MAX_POINTS` (200 M).

    Returns
    -------
    PointCloud
        Organized ``(H, W)`` cloud in the camera frame, viewpoint (0, 0, 0);
        its ``acquisition`` records the depth scale and the intrinsics.

    Raises
    ------
    CloudFormatError
        If the file is missing, unreadable, corrupt, not a single-channel 16-bit
        image, has more pixels than ``max_points`` (or than Pillow's
        decompression-bomb limit), or, uncompressed, fewer bytes than its
        pixels need; always with a one-line message.
    IntrinsicsError
        If ``intrinsics`` is not an :class:`Intrinsics`, its width/height
        differ from the image size, or the depth scale puts the median depth
        outside 0.05-20 m (``PLAUSIBLE_DEPTH``).
    ValueError
        If ``max_depth`` is not a positive number.

    Notes
    -----
    For the pixel in column :math:`u` and row :math:`v` with raw value
    :math:`d \\neq 0`,

    .. math::

        Z = d / s, \\qquad X = (u - c_x)\\,Z / f_x, \\qquad Y = (v - c_y)\\,Z / f_y,

    with :math:`s` = ``depth_scale``: x to the right, y down the image and z
    along the optical axis (the OpenNI / PCL camera frame, as in PCL's
    ``OpenNIGrabber`` and Open3D's ``create_from_depth_image``).
    """
    units = check_units(units)
    if not isinstance(intrinsics, Intrinsics):
        raise IntrinsicsError(
            f"`intrinsics` must be an Intrinsics (see read_intrinsics); got "
            f"{type(intrinsics).__name__}"
        )
    max_depth = check_max_depth(max_depth)
    limit = resolve_max_points(max_points)
    p = check_file(path)
    source = str(path)
    with file_errors(source, "depth image", _VALID_IMAGE):
        raw = _load_depth(p, source, limit)
    cloud = depth_to_cloud(
        raw, intrinsics, depth_scale=depth_scale, max_depth=max_depth, source=source, units=units
    )
    if cloud.n_valid == 0:
        cut = (
            f" nearer than --max-depth {max_depth:g} m"
            if max_depth is not None and np.any(raw > 0)
            else ""
        )
        raise CloudFormatError(
            f"{source!r} holds no depth measurement{cut} (every pixel is 0 or "
            f"invalid); a depth image needs pixels with a nonzero depth"
        )
    return cloud


def _load_depth(p: Path, source: str, max_points: int) -> np.ndarray:
    """The raw depth values, after checking the image's size from its header alone."""
    expected = "a single-channel 16-bit depth image is expected"
    if p.suffix.lower() in (".tif", ".tiff"):
        arr = _load_tiff(p, source, max_points)
        if arr.ndim != 2 or arr.dtype.kind not in "ui" or arr.dtype.itemsize != 2:
            raise CloudFormatError(
                f"{source!r}: {expected}; got an array of dtype {arr.dtype} and shape {arr.shape}"
            )
    else:
        with open(p, "rb") as fh:
            arr = png_depth(fh, source, max_points, size=p.stat().st_size)
    if np.any(arr < 0):
        raise CloudFormatError(f"{source!r}: depth values must be >= 0; found {arr.min()}")
    return arr


def png_depth(fh, source: str, max_points: int, *, size: int) -> np.ndarray:
    """The pixels of a single-channel 16-bit image (PNG, or what Pillow opens) in the binary stream ``fh``.

    A PNG's chunks are checked against the ``size`` bytes present and its
    header against ``max_points`` before anything is inflated; a depth image
    file and a compressed ROS depth message are read by this one function.
    """
    from PIL import Image

    expected = "a single-channel 16-bit depth image is expected"
    start = fh.tell()
    if fh.read(8) == _PNG_SIGNATURE:
        _check_png_chunks(fh, size, source)
    fh.seek(start)
    try:
        with Image.open(fh) as im:
            mode = im.mode
            width, height = im.size
            check_point_budget(
                width * height, max_points, source, f"the image size {width} x {height}"
            )
            arr = np.asarray(im) if mode.startswith("I") else None
    except Image.DecompressionBombError as exc:
        raise CloudFormatError(
            f"{source!r}: the image header announces more pixels than Pillow's "
            f"decompression-bomb limit ({exc}); a depth camera frame is far smaller"
        ) from exc
    if arr is None:
        raise CloudFormatError(
            f"{source!r}: {expected}; got Pillow mode {mode!r} "
            f"({'8-bit' if mode in ('L', 'P', '1') else 'colour/other'})"
        )
    if arr.ndim != 2:
        raise CloudFormatError(f"{source!r}: {expected}; got shape {arr.shape}")
    if arr.dtype.itemsize > 2 and (arr.min() < 0 or arr.max() > 0xFFFF):
        # Mode "I" is how some Pillow versions decode 16-bit PNGs; values must still fit.
        raise CloudFormatError(
            f"{source!r}: {expected}; got 32-bit values in [{arr.min()}, {arr.max()}]"
        )
    return arr


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_png_chunks(fh, size: int, source: str) -> None:
    """Every PNG chunk's announced length must fit in the ``size`` bytes of ``fh`` (Pillow reads a
    chunk's announced length in one piece: a 4 GB length in a 100-byte file is a MemoryError).

    ``fh`` is just past the signature; where it is left does not matter.
    """
    base = fh.tell() - 8
    idat, raw = 0, 0
    at = 8
    while at + 8 <= size:
        length, kind = struct.unpack(">I4s", fh.read(8))
        check_bytes_present(
            at + 12 + length,
            size,
            source,
            f"PNG chunk {kind.decode('latin-1')!r} at byte {at} ({length} bytes)",
        )
        if kind == b"IHDR" and length >= 10:
            width, height, depth, colour = struct.unpack(">IIBB", fh.read(10))
            channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(colour, 1)
            raw = height * ((width * channels * depth + 7) // 8 + 1)  # filter byte per row
        elif kind == b"IDAT":
            idat += length
        elif kind == b"IEND":
            break
        at += 12 + length
        fh.seek(base + at)
    # the image data is one zlib stream, which cannot expand more than 1032-fold
    check_bytes_present(
        raw,
        _DEFLATE_MAX_RATIO * idat + 64,
        source,
        "the PNG image (IHDR size) from its IDAT data (deflate expands at most "
        f"{_DEFLATE_MAX_RATIO}-fold)",
    )


def _load_tiff(p: Path, source: str, max_points: int) -> np.ndarray:
    """The first page of a TIFF, read only after its header has been held to the budget.

    Only the first image file directory is parsed (``imread`` would walk the
    whole IFD chain); its strips or tiles must lie inside the file, and an
    uncompressed image must hold the bytes its pixels need, before tifffile
    allocates the image.
    """
    import tifffile

    size = p.stat().st_size
    with tifffile.TiffFile(p) as tif:
        page = tif.pages.first
        if tif.pages.is_multipage:  # looks at the next IFD offset only, not the whole chain
            raise CloudFormatError(
                f"{source!r}: TIFF holds more than one image; a depth image is a single page"
            )
        shape = tuple(int(n) for n in page.shape)
        pixels = int(np.prod(shape, dtype=object))
        check_point_budget(pixels, max_points, source, f"the TIFF image size {shape}")
        offsets, counts = page.dataoffsets, page.databytecounts
        segments = int(np.prod(page.chunked, dtype=object))
        if not len(offsets) == len(counts) == segments:
            # tifffile would fill the missing strips with blank pixels: a 640-byte file could
            # describe a gigapixel image
            raise CloudFormatError(
                f"{source!r}: TIFF has {len(offsets)} strip offsets and {len(counts)} strip byte "
                f"counts; its image size {shape} and strip/tile size {page.chunks} need "
                f"{segments} of each"
            )
        for offset, count in zip(offsets, counts, strict=True):
            if int(count) == 0:
                raise CloudFormatError(
                    f"{source!r}: TIFF has an empty strip or tile (byte count "
                    f"0); a valid TIFF stores every strip"
                )
            check_bytes_present(
                int(offset) + int(count), size, source, "a TIFF strip or tile (offset + byte count)"
            )
        stored = sum(int(c) for c in counts)
        need = pixels * (page.dtype.itemsize if page.dtype is not None else 1)
        if page.compression == 1:  # uncompressed: the pixels' bytes are in the file
            check_bytes_present(
                need, stored, source, f"the uncompressed TIFF image of {shape} pixels"
            )
        elif page.compression in (8, 32946):  # deflate
            check_bytes_present(
                need,
                _DEFLATE_MAX_RATIO * stored,
                source,
                f"the deflated TIFF image of {shape} pixels (deflate expands at "
                f"most {_DEFLATE_MAX_RATIO}-fold)",
            )
        return np.asarray(page.asarray(maxworkers=1))
