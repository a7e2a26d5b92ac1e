"""Encoders of ROS's compressed depth forms, written for the tests from their descriptions.

They share no code with curvskel's decoders (``curvskel.io._compressed``,
``curvskel._kernels.rvl``), so a round trip checks one against the other.

- ``compressedDepth`` (ROS ``compressed_depth_image_transport``): a 12-byte
  configuration header (int32 format, float32 depthQuantA, float32
  depthQuantB) then the image: a PNG, or for RVL two uint32 (columns, rows)
  and the RVL stream. 16-bit depth is stored as it is; 32FC1 metres as the
  quantized inverse depth ``q = depthQuantA / z + depthQuantB`` (uint16,
  0 for no measurement), with ``depthQuantA = Z0 (Z0 + 1)`` and
  ``depthQuantB = 1 - depthQuantA / depth_max`` (the publisher's
  ``depth_quantization`` Z0 and ``depth_max``).
- RVL (A. D. Wilson, "Fast Lossless Depth Image Compression", ISS 2017,
  doi:10.1145/3132272.3134144): alternating counts of zero and nonzero
  pixels, each nonzero pixel as its zigzag-mapped difference from the
  previous nonzero one; every value in 3-bit groups, low group first, one
  per nibble with the high bit set while more follow; nibbles packed from
  the most significant end of 32-bit little-endian words, the last word
  padded with zero nibbles.
"""

from __future__ import annotations

import io
import struct

import numpy as np
from PIL import Image

#: The header's format field: the publisher writes 0 whatever the codec (the decoder reads the format string).
HEADER_FORMAT = 0


def rvl_encode(pixels) -> bytes:
    """The RVL stream of ``pixels`` (uint16, row-major)."""
    flat = [int(v) for v in np.asarray(pixels, dtype=np.uint16).ravel()]
    nibbles: list[int] = []

    def put(value: int) -> None:
        while True:
            group, value = value & 0x7, value >> 3
            nibbles.append(group | (0x8 if value else 0))
            if not value:
                return

    i, previous, n = 0, 0, len(flat)
    while i < n:
        zeros = 0
        while i + zeros < n and flat[i + zeros] == 0:
            zeros += 1
        put(zeros)
        i += zeros
        nonzeros = 0
        while i + nonzeros < n and flat[i + nonzeros] != 0:
            nonzeros += 1
        put(nonzeros)
        for value in flat[i : i + nonzeros]:
            delta = value - previous
            # Zigzag: 0, -1, 1, -2 ... -> 0, 1, 2, 3 ...
            put(2 * delta if delta >= 0 else -2 * delta - 1)
            previous = value
        i += nonzeros
    nibbles += [0] * (-len(nibbles) % 8)
    words = [
        int("".join(f"{x:x}" for x in nibbles[j : j + 8]), 16) for j in range(0, len(nibbles), 8)
    ]
    return struct.pack(f"<{len(words)}I", *words)


def png16(raw) -> bytes:
    """A 16-bit greyscale PNG of ``raw``."""
    buf = io.BytesIO()
    Image.fromarray(np.asarray(raw, dtype=np.uint16)).save(buf, format="PNG")
    return buf.getvalue()


def inverse_quantize(z, depth_quantization: float = 100.0, depth_max: float = 10.0):
    """``(q, depthQuantA, depthQuantB)`` of float32 metres ``z`` (NaN / beyond ``depth_max``: q = 0)."""
    a = np.float32(depth_quantization) * (np.float32(depth_quantization) + np.float32(1.0))
    b = np.float32(1.0) - a / np.float32(depth_max)
    z = np.asarray(z, dtype=np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        keep = z < np.float32(depth_max)  # NaN compares False
        q = np.where(keep, a / np.where(keep, z, 1) + b, 0)
    return q.astype(np.uint16), float(a), float(b)  # C's float -> unsigned short truncates


def compressed_depth_payload(raw, *, codec: str = "png", quant=(0.0, 0.0)) -> bytes:
    """The ``data`` of a ``compressedDepth`` message: the header, then the PNG or RVL image of ``raw``."""
    raw = np.asarray(raw, dtype=np.uint16)
    header = struct.pack("<iff", HEADER_FORMAT, *quant)
    if codec == "png":
        return header + png16(raw)
    rows, cols = raw.shape
    return header + struct.pack("<II", cols, rows) + rvl_encode(raw)
