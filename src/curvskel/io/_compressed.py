"""Compressed ROS depth images: ``sensor_msgs/CompressedImage`` as ``compressedDepth`` (PNG or RVL) or PNG.

What a message holds is decided by its ``format`` field alone, as ROS's
``compressed_depth_image_transport`` decides it: the encoding before the
``;`` (16UC1 / mono16 raw depth, 32FC1 metres), then

- ``compressedDepth png`` (or a bare ``compressedDepth``, older versions):
  a 12-byte configuration header (int32 format, float32 depthQuantA,
  float32 depthQuantB), then a PNG;
- ``compressedDepth rvl``: the same header, two uint32 (columns, rows),
  then the RVL stream (:mod:`curvskel._kernels.rvl`);
- ``png`` without ``compressedDepth`` (``compressed_image_transport``, or
  a bare ``"png"``): a 16-bit single-channel PNG and nothing else.

A 32FC1 image is stored as quantized inverse depth ``q`` (uint16) and
decoded as ``depthQuantA / (q - depthQuantB)`` metres; ``q = 0`` is a pixel
without a measurement. Every size is held to the pixel budget (the camera's
width x height) before anything is inflated or allocated.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import CloudFormatError
from ._common import check_bytes_present, check_point_budget, file_errors

__all__ = ["CompressedFormat", "compressed_format", "compressed_depth", "COMPRESSED_FORMATS"]

#: The configuration header compressed_depth_image_transport writes before the image.
CONFIG_HEADER = struct.Struct("<iff")
#: The size an RVL image starts with: columns, rows.
RVL_SIZE = struct.Struct("<II")
#: The forms of a compressed depth image that are read, for messages.
COMPRESSED_FORMATS = (
    "'16UC1; compressedDepth png'",
    "'16UC1; compressedDepth rvl'",
    "the same with 32FC1",
    "a 16-bit 'png' ('16UC1; png compressed')",
)
_RAW_DEPTH = ("16UC1", "mono16")
_VALID = "a 12-byte compressedDepth header and a 16-bit PNG or an RVL stream, or a 16-bit PNG"
#: The fix a damaged message's error names.
_DAMAGED = (
    "the message is damaged (a recording cut short?); `curvskel sequence` skips such a frame and "
    "lists it in sequence.json"
)


@dataclass(frozen=True)
class CompressedFormat:
    """What a ``CompressedImage``'s ``format`` says.

    Attributes
    ----------
    encoding : str
        The depth encoding of the decoded image: ``16UC1``, ``mono16`` or ``32FC1``.
    codec : str
        ``"compressedDepth png"``, ``"compressedDepth rvl"`` or ``"png"``.
    """

    encoding: str
    codec: str


def compressed_format(text: str) -> CompressedFormat | None:
    """The depth form a ``CompressedImage`` format names; None for anything else (JPEG, colour)."""
    text = str(text).strip()
    head, sep, rest = text.partition(";")
    head = head.strip()
    if not sep:  # a bare codec name
        head, rest = "", head
    words = rest.split()
    if "compressedDepth" in words:
        after = words[words.index("compressedDepth") + 1 :]
        codec = {None: "png", "png": "png", "rvl": "rvl"}.get(after[0] if after else None)
        if codec is None or head not in _RAW_DEPTH + ("32FC1",):
            return None
        return CompressedFormat(head, f"compressedDepth {codec}")
    if words[:1] == ["png"] and head in _RAW_DEPTH + ("",):
        return CompressedFormat(head or "16UC1", "png")
    return None


def compressed_depth(
    msg, source: str, max_pixels: int, *, size: tuple[int, int] | None = None
) -> tuple[np.ndarray, CompressedFormat]:
    """The ``(H, W)`` raw depth of a ``sensor_msgs/CompressedImage`` and its form.

    uint16 for 16UC1 / mono16, float32 metres (NaN where invalid) for 32FC1.
    ``size`` (width, height), the camera's, is what the image header must
    announce; it is checked, like ``max_pixels``, before the image is inflated.

    Raises
    ------
    CloudFormatError
        If the format is not a compressed depth form, or the data is
        truncated, corrupt, or larger than ``max_pixels``; one line.
    """
    form = compressed_format(msg.format)
    if form is None:
        raise CloudFormatError(
            f"{source}: CompressedImage format {msg.format!r} is not a compressed depth "
            f"image; expected {', '.join(COMPRESSED_FORMATS)} (is this the colour topic?)"
        )
    data = msg.data
    data = (
        bytes(data)
        if not isinstance(data, np.ndarray)
        else data.astype(np.uint8, copy=False).tobytes()
    )
    with file_errors(source, f"{form.codec} depth image", _VALID):
        if form.codec == "png":
            return _png(data, source, max_pixels, size, "the PNG"), form
        check_bytes_present(
            CONFIG_HEADER.size + 1,
            len(data),
            source,
            f"the {CONFIG_HEADER.size}-byte compressedDepth header and its image",
        )
        _, quant_a, quant_b = CONFIG_HEADER.unpack_from(data)
        body = data[CONFIG_HEADER.size :]
        raw = (
            _png(body, source, max_pixels, size, "the image after the compressedDepth header")
            if form.codec == "compressedDepth png"
            else _rvl(body, source, max_pixels, size)
        )
        if form.encoding == "32FC1":
            return _inverse_depth(raw, np.float32(quant_a), np.float32(quant_b)), form
        return raw, form


def _check_size(cols: int, rows: int, size, source: str, what: str) -> None:
    if size is not None and (cols, rows) != tuple(size):
        raise CloudFormatError(
            f"{source}: {what} is {cols} x {rows} but its CameraInfo is {size[0]} x {size[1]} "
            f"(width x height); the message is damaged, or give the right --info-topic"
        )


def _png(data: bytes, source: str, max_pixels: int, size, what: str) -> np.ndarray:
    from ._depth import _PNG_SIGNATURE, _check_png_chunks, png_depth

    if data[:8] != _PNG_SIGNATURE:
        raise CloudFormatError(
            f"{source}: {what} is not a PNG (it starts with {data[:8].hex()}, not the PNG "
            f"signature); the message is not the compressed depth its format says"
        )
    if data[12:16] == b"IHDR" and len(data) >= 24:
        cols, rows = struct.unpack_from(">II", data, 16)
        _check_size(cols, rows, size, source, what)
    fh = io.BytesIO(data)
    fh.seek(8)
    try:
        _check_png_chunks(fh, len(data), source)
    except CloudFormatError as exc:
        raise CloudFormatError(f"{exc}; {_DAMAGED}") from None
    arr = png_depth(io.BytesIO(data), source, max_pixels, size=len(data))
    return arr.astype(np.uint16, copy=False)


def _rvl(data: bytes, source: str, max_pixels: int, size) -> np.ndarray:
    from .._kernels.rvl import ENDS_EARLY, OK, RUN_TOO_LONG, rvl_decode

    check_bytes_present(RVL_SIZE.size, len(data), source, "the RVL image size (columns, rows)")
    cols, rows = RVL_SIZE.unpack_from(data)
    _check_size(cols, rows, size, source, "the RVL image")
    n = check_point_budget(cols * rows, max_pixels, source, f"the RVL image size {cols} x {rows}")
    if n == 0:
        raise CloudFormatError(
            f"{source}: the RVL image size is {cols} x {rows}; a depth image has pixels"
        )
    stream = data[RVL_SIZE.size :]
    words = np.frombuffer(stream[: len(stream) // 4 * 4], dtype="<u4").astype(np.uint32)
    pixels, status, reached = rvl_decode(words, n)
    if status != OK:
        why = {ENDS_EARLY: "the stream ends", RUN_TOO_LONG: "a run passes the last pixel"}.get(
            int(status), "a value is longer than any pixel count"
        )
        raise CloudFormatError(
            f"{source}: the RVL stream of a {cols} x {rows} image is corrupt or truncated: "
            f"{why} at pixel {reached} of {n}; {_DAMAGED}"
        )
    return pixels.reshape(rows, cols)


def _inverse_depth(q: np.ndarray, quant_a: np.float32, quant_b: np.float32) -> np.ndarray:
    """Metres from quantized inverse depth, in float32 as the reference decoder computes them."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        z = quant_a / (q.astype(np.float32) - quant_b)
    return np.where(q == 0, np.float32(np.nan), z).astype(np.float32)
