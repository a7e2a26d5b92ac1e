"""Compressed ROS depth images (``curvskel.io._compressed``, ``curvskel._kernels.rvl``).

The messages are built with ``tests/depth_codecs.py``, encoders written from
the published descriptions of compressedDepth and RVL; the decoded depth
must be the image encoded, to the unit, and every bad message one line of
CloudFormatError before anything the header announces is allocated.
"""

from __future__ import annotations

import io
import struct
import time
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from curvskel.errors import CloudFormatError
from curvskel.io._compressed import CompressedFormat, compressed_depth, compressed_format
from depth_codecs import compressed_depth_payload, inverse_quantize, png16, rvl_encode
from fuzz import mutate

SOURCE = "rec.db3:/depth#0"
#: Seconds one decode of a tiny mutated message may take (they take milliseconds).
PATIENCE = 3.0


def _msg(data: bytes, fmt: str = "16UC1; compressedDepth png"):
    return SimpleNamespace(format=fmt, data=np.frombuffer(data, np.uint8))


def _rvl_msg(raw, fmt="16UC1; compressedDepth rvl", quant=(0.0, 0.0)):
    return _msg(compressed_depth_payload(raw, codec="rvl", quant=quant), fmt)


def _image(rng, shape=(6, 9), zeros=0.3):
    raw = rng.integers(1, 65536, size=shape).astype(np.uint16)
    raw[rng.random(shape) < zeros] = 0
    return raw


# --- formats ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("16UC1; compressedDepth png", CompressedFormat("16UC1", "compressedDepth png")),
        ("16UC1; compressedDepth rvl", CompressedFormat("16UC1", "compressedDepth rvl")),
        ("32FC1; compressedDepth png", CompressedFormat("32FC1", "compressedDepth png")),
        # Before codecs were named
        (
            "mono16; compressedDepth",
            CompressedFormat("mono16", "compressedDepth png"),
        ),
        ("16UC1; png compressed ", CompressedFormat("16UC1", "png")),  # compressed_image_transport
        ("png", CompressedFormat("16UC1", "png")),
        ("bgr8; jpeg compressed bgr8", None),
        ("jpeg", None),
        ("rgb8; png compressed bgr8", None),
        ("16UC1; compressedDepth zstd", None),
        ("8UC1; compressedDepth png", None),
        ("", None),
    ],
)
def test_the_format_field_decides(text, expected):
    assert compressed_format(text) == expected


# --- RVL ---------------------------------------------------------------------------------------


def test_rvl_hand_computed_example():
    # [0, 0, 5, 7, 0]: 2 zeros -> nibble 2; 2 nonzeros -> 2; 5 - 0 = 5, zigzag 10 = 0b001_010 -> nibbles
    # 0xA (010 and "more"), 0x1; 7 - 5 = 2, zigzag 4 -> 4; 1 zero -> 1; 0 nonzeros -> 0. Seven nibbles
    # 2 2 A 1 4 1 0 and a padding 0 make the word 0x22A14100, little-endian bytes 00 41 a1 22.
    pixels = np.array([[0, 0, 5, 7, 0]], np.uint16)
    stream = bytes.fromhex("0041a122")
    assert rvl_encode(pixels) == stream
    header = struct.pack("<iff", 0, 0, 0) + struct.pack("<II", 5, 1)
    raw, form = compressed_depth(
        _msg(header + stream, "16UC1; compressedDepth rvl"), SOURCE, 5, size=(5, 1)
    )
    np.testing.assert_array_equal(raw, pixels)
    assert raw.dtype == np.uint16 and form.codec == "compressedDepth rvl"


@settings(max_examples=60)
@given(
    arrays(
        np.uint16,
        st.tuples(st.integers(1, 12), st.integers(1, 12)),
        elements=st.one_of(st.just(0), st.just(65535), st.integers(0, 65535)),
    )
)
def test_rvl_round_trip(raw):
    h, w = raw.shape
    got, _ = compressed_depth(_rvl_msg(raw), SOURCE, h * w, size=(w, h))
    np.testing.assert_array_equal(got, raw)


def test_rvl_round_trip_of_a_camera_frame():
    rng = np.random.default_rng(4)
    raw = (600 + rng.integers(-3, 4, size=(120, 160)).cumsum(axis=1)).astype(np.uint16)
    raw[40:60, 10:30] = 0  # a hole without measurement
    payload = compressed_depth_payload(raw, codec="rvl")
    got, _ = compressed_depth(
        _msg(payload, "16UC1; compressedDepth rvl"), SOURCE, raw.size, size=(160, 120)
    )
    np.testing.assert_array_equal(got, raw)
    assert len(payload) < raw.nbytes / 2  # small steps: 1-2 nibbles a pixel instead of 4


# --- compressedDepth png and the inverse depth ---------------------------------------------


def test_png_forms_decode_to_the_image():
    raw = _image(np.random.default_rng(1))
    for fmt, data in (
        ("16UC1; compressedDepth png", compressed_depth_payload(raw)),
        ("mono16; png compressed mono16", png16(raw)),
        ("png", png16(raw)),
    ):
        got, form = compressed_depth(_msg(data, fmt), SOURCE, raw.size, size=(9, 6))
        np.testing.assert_array_equal(got, raw)
        assert got.dtype == np.uint16 and form.encoding in ("16UC1", "mono16")


def test_inverse_depth_hand_computed():
    # Z0 = 100, depth_max = 10: depthQuantA = 100 * 101 = 10100, depthQuantB = 1 - 10100 / 10 = -1009;
    # 1 m -> q = 10100 / 1 - 1009 = 9091, 2 m -> 5050 - 1009 = 4041; back: 10100 / (9091 + 1009) = 1.
    z = np.array([[1.0, 2.0, np.nan]], np.float32)
    q, a, b = inverse_quantize(z)
    assert (a, b) == (10100.0, -1009.0) and q.tolist() == [[9091, 4041, 0]]
    for codec in ("png", "rvl"):
        data = compressed_depth_payload(q, codec=codec, quant=(a, b))
        got, form = compressed_depth(
            _msg(data, f"32FC1; compressedDepth {codec}"), SOURCE, 3, size=(3, 1)
        )
        assert got.dtype == np.float32 and form.encoding == "32FC1"
        np.testing.assert_array_equal(got[0, :2], [1.0, 2.0])
        assert np.isnan(got[0, 2])  # q = 0: no measurement


def test_inverse_depth_error_is_the_quantization_step():
    # dq/dz = -A / z^2, so one step of q is z^2 / A metres: 0.1 mm at 1 m with A = 10100
    z = np.linspace(0.3, 2.0, 200, dtype=np.float32).reshape(10, 20)
    q, a, b = inverse_quantize(z)
    got, _ = compressed_depth(
        _msg(compressed_depth_payload(q, quant=(a, b)), "32FC1; compressedDepth png"),
        SOURCE,
        z.size,
    )
    assert np.all(np.abs(got - z) <= z.astype(np.float64) ** 2 / a * 1.001)


# --- errors --------------------------------------------------------------------------------


def _error(msg, max_pixels=54, size=(9, 6)) -> str:
    with pytest.raises(CloudFormatError) as info:
        compressed_depth(msg, SOURCE, max_pixels, size=size)
    text = str(info.value)
    assert "\n" not in text and SOURCE in text
    return text


def test_bad_messages_are_one_line_naming_the_problem():
    raw = _image(np.random.default_rng(2))
    good = compressed_depth_payload(raw)
    assert "is not a compressed depth image; expected '16UC1; compressedDepth png'" in _error(
        _msg(good, "bgr8; jpeg compressed bgr8")
    )
    assert "colour topic" in _error(_msg(good, "jpeg"))
    assert "truncated or its header is wrong: PNG chunk 'IDAT'" in _error(_msg(good[:60]))
    assert "the message is damaged" in _error(_msg(good[:60]))
    assert "12-byte compressedDepth header" in _error(_msg(good[:7]))
    assert "is not a PNG (it starts with" in _error(_msg(good[:12] + b"JFIF" * 10))
    assert "is 9 x 6 but its CameraInfo is 8 x 6" in _error(_msg(good), size=(8, 6))
    rvl = compressed_depth_payload(raw, codec="rvl")
    assert "RVL stream of a 9 x 6 image is corrupt or truncated: the stream ends" in _error(
        _msg(rvl[:-8], "16UC1; compressedDepth rvl")
    )
    big = rvl[:12] + struct.pack("<II", 100000, 100000) + rvl[20:]
    assert (
        "RVL image size 100000 x 100000 is 10000000000 points, more than the point budget"
        in _error(_msg(big, "16UC1; compressedDepth rvl"), size=None)
    )
    assert "the RVL image size is 0 x 6" in _error(
        _msg(rvl[:12] + struct.pack("<II", 0, 6), "16UC1; compressedDepth rvl"), size=None
    )
    # a 16-bit PNG is expected: an 8-bit one is refused
    buf = io.BytesIO()
    Image.fromarray((raw >> 8).astype(np.uint8)).save(buf, format="PNG")
    assert "single-channel 16-bit depth image is expected; got Pillow mode 'L'" in _error(
        _msg(buf.getvalue(), "png")
    )


def test_a_run_past_the_last_pixel_is_refused():
    stream = rvl_encode(np.array([[0, 0, 0, 0, 0, 0]], np.uint16))  # six zeros, for a 5-pixel image
    data = struct.pack("<iff", 0, 0, 0) + struct.pack("<II", 5, 1) + stream
    assert "a run passes the last pixel at pixel 0 of 5" in _error(
        _msg(data, "16UC1; compressedDepth rvl"), max_pixels=5, size=(5, 1)
    )


# --- fuzz: mutated messages decode to a sound image or one line ------------------------------

_SEEDS = {
    "compressedDepth png": compressed_depth_payload(_image(np.random.default_rng(5))),
    "compressedDepth rvl": compressed_depth_payload(_image(np.random.default_rng(6)), codec="rvl"),
}


class _Choices:
    def __init__(self, data):
        self.data = data

    def randrange(self, a, b=None):
        lo, hi = (0, a) if b is None else (a, b)
        return self.data.draw(st.integers(lo, hi - 1))

    def choice(self, seq):
        return seq[self.data.draw(st.integers(0, len(seq) - 1))]


@pytest.mark.parametrize("codec", sorted(_SEEDS))
@settings(max_examples=80)
@given(data=st.data())
def test_mutated_messages_decode_or_are_refused_in_one_line(codec, data):
    payload = _SEEDS[codec]
    head, body = payload[:12], payload[12:]
    body, _ = mutate("x.png" if codec.endswith("png") else "x.bin", body, _Choices(data))
    t = time.perf_counter()
    try:
        raw, _ = compressed_depth(_msg(head + body, f"16UC1; {codec}"), SOURCE, 54)
    except CloudFormatError as exc:
        assert "\n" not in str(exc)
    else:
        assert raw.dtype == np.uint16 and raw.ndim == 2 and raw.size <= 54
    assert time.perf_counter() - t < PATIENCE
