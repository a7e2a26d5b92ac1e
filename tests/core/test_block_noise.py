"""The compiled block noise (_kernels/blocknoise.py) against the plain numpy loop it replaced:
the same floats, bit for bit, on images of every kind the change map meets."""

import numpy as np
import pytest

from curvskel.core._pixel_noise import NOISE_BLOCK_FRACTION, _block_noise, _spread


def _numpy_block_noise(dr, shape, grid=None):
    """The numpy implementation: per block ``_spread`` (np.quantile, np.mean) of the finite
    |differences| of horizontal, then vertical, neighbours; the whole image's below 64 pairs."""
    h, w = shape
    d = dr.reshape(h, w)
    b, r0, c0 = grid or (max(8, int(round(NOISE_BLOCK_FRACTION * min(h, w)))), 0, 0)
    out = np.full((h, w), np.nan)
    dx = np.abs(d[:, 1:] - d[:, :-1])
    dy = np.abs(d[1:, :] - d[:-1, :])
    whole = np.concatenate([dx[np.isfinite(dx)], dy[np.isfinite(dy)]])
    fallback = _spread(whole) if whole.size else np.nan
    for i0 in range(-r0, h, b):
        for j0 in range(-c0, w, b):
            i, j = max(i0, 0), max(j0, 0)
            vals = np.concatenate(
                [dx[i : i0 + b, j : j0 + b].ravel(), dy[i : i0 + b, j : j0 + b].ravel()]
            )
            vals = vals[np.isfinite(vals)]
            out[i : i0 + b, j : j0 + b] = _spread(vals) if vals.size >= 64 else fallback
    return out.reshape(-1)


def _image(rng, kind, h, w):
    d = rng.standard_normal((h, w)) * 10.0 ** rng.uniform(-4, 0)
    if kind == "quantized":  # ties: many equal differences
        d = np.round(d, 3)
    elif kind == "flat":
        d[:] = 0.25
    elif kind == "ramp":  # a smooth deformation plus noise
        yy, xx = np.mgrid[0:h, 0:w]
        d += 1e-2 * np.exp(-((yy - h / 2) ** 2 + (xx - w / 2) ** 2) / (0.1 * h * w))
    d[rng.random((h, w)) < rng.uniform(0.0, 0.9)] = np.nan
    if kind == "half":  # a block without 64 pairs takes the whole image's value
        d[: h // 2] = np.nan
    return d.ravel()


@pytest.mark.parametrize("kind", ["noise", "quantized", "flat", "ramp", "half"])
@pytest.mark.parametrize("with_grid", [False, True])
def test_block_noise_is_the_numpy_loop_bit_for_bit(kind, with_grid):
    rng = np.random.default_rng(abs(hash((kind, with_grid))) % 2**32)
    for _ in range(12):
        h, w = (int(v) for v in rng.integers(2, 160, 2))
        grid = None
        if with_grid:  # a crop of a larger image: its blocks start before it
            b = int(rng.integers(8, 40))
            grid = (b, int(rng.integers(0, b)), int(rng.integers(0, b)))
        d = _image(rng, kind, h, w)
        expected = _numpy_block_noise(d, (h, w), grid)
        got = _block_noise(d, (h, w), grid)
        assert np.array_equal(got, expected, equal_nan=True), (kind, h, w, grid)


def test_block_noise_of_gaussian_noise_is_its_sigma():
    """An independent check of the scale: white noise of sigma 2 mm gives ~2 mm (each 30 x 30
    block's estimate from its ~1800 correlated pairs scatters by a few percent)."""
    rng = np.random.default_rng(3)
    d = rng.normal(0.0, 2e-3, (240, 320)).ravel()
    out = _block_noise(d, (240, 320))
    assert np.all(np.isfinite(out))
    assert abs(np.median(out) / 2e-3 - 1.0) < 0.03
    assert np.allclose(out, 2e-3, rtol=0.12)
