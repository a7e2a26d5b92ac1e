"""RVL, the run-length / variable-length depth codec of Wilson (2017), decoded (private).

The stream is a sequence of 32-bit little-endian words read as nibbles from
the most significant end. A value is written in 3-bit groups, least
significant group first, each in a nibble whose high bit says another group
follows. The values alternate: a count of zero pixels, a count of nonzero
pixels, then for each nonzero pixel its difference from the previous
nonzero pixel (the first from 0), zigzag-mapped (``(d << 1) ^ (d >> 31)``) so
small differences of either sign are small numbers.

A. D. Wilson, "Fast Lossless Depth Image Compression", Proc. ACM ISS 2017,
pp. 100-105, doi:10.1145/3132272.3134144. ROS's ``compressed_depth_image_transport``
writes it after its 12-byte configuration header and the image's columns and
rows (two uint32).
"""

from __future__ import annotations

import numba
import numpy as np

from . import compiling  # noqa: F401 - numba's compilations timed from the first

#: Nibbles one value may take: 11 carry 33 bits, beyond any pixel count or 16-bit difference.
MAX_NIBBLES = 11
#: Status codes of :func:`rvl_decode`.
OK, ENDS_EARLY, RUN_TOO_LONG, VALUE_TOO_LONG = 0, 1, 2, 3


@numba.njit(cache=True)
def _value(words, at, word, left):  # pragma: no cover - compiled
    """One variable-length value from word ``at`` on; -1 as the value when the stream ends or runs on."""
    value = 0
    for k in range(MAX_NIBBLES):
        if left == 0:
            if at >= words.size:
                return -1, at, word, left, ENDS_EARLY
            word = np.int64(words[at])
            at += 1
            left = 8
        nibble = (word >> 28) & 0xF
        word = (word << 4) & 0xFFFFFFFF
        left -= 1
        value |= (nibble & 0x7) << (3 * k)
        if not nibble & 0x8:
            return value, at, word, left, OK
    return -1, at, word, left, VALUE_TOO_LONG


@numba.njit(cache=True)
def rvl_decode(words, n):  # pragma: no cover - compiled
    """The ``n`` pixels an RVL stream encodes.

    Parameters
    ----------
    words : (M,) ndarray of uint32
        The stream as native integers (read little-endian from the bytes).
    n : int
        Pixels to decode (columns x rows), already held to the caller's budget.

    Returns
    -------
    pixels : (n,) ndarray of uint16
    status : int
        ``OK``, or why the stream is not a valid one of ``n`` pixels:
        ``ENDS_EARLY`` (truncated), ``RUN_TOO_LONG`` (a run passes the last
        pixel), ``VALUE_TOO_LONG`` (a value of more than ``MAX_NIBBLES`` nibbles).
    at : int
        The pixel reached.
    """
    out = np.zeros(n, np.uint16)
    at, word, left = 0, np.int64(0), 0
    i = 0
    previous = 0
    while i < n:
        zeros, at, word, left, status = _value(words, at, word, left)
        if status != OK:
            return out, status, i
        if zeros > n - i:
            return out, RUN_TOO_LONG, i
        i += zeros  # out is zero already
        nonzeros, at, word, left, status = _value(words, at, word, left)
        if status != OK:
            return out, status, i
        if nonzeros > n - i:
            return out, RUN_TOO_LONG, i
        for _ in range(nonzeros):
            positive, at, word, left, status = _value(words, at, word, left)
            if status != OK:
                return out, status, i
            delta = (positive >> 1) ^ -(positive & 1)
            previous = (previous + delta) & 0xFFFF  # the uint16 arithmetic of the reference codec
            out[i] = previous
            i += 1
    return out, OK, i
