"""What a fixed camera's pixels say of its noise, and the footprint stage that reads it.

Quantized depth shows its step in the values present (:func:`depth_step`); the noise of a
frame's difference from its reference is measured per block of the image, robustly, from the
differences of neighbouring pixels (which a smooth deformation barely changes)
(:mod:`curvskel.core.change` measures it; :mod:`curvskel.core._refnoise` attaches it to the
surface the candidates and the footprint test read).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import median

__all__ = ["depth_step", "smoothing_excess"]

#: The local noise of the difference is measured in square blocks of this fraction of the
#: image's shorter side (8 x 8 blocks over a frame).
NOISE_BLOCK_FRACTION = 1.0 / 8.0


def depth_step(z, valid=None) -> NDArray[np.float64]:
    """Per pixel the step between neighbouring depth levels present in the data around its depth.

    Quantized depth (16-bit millimetres, a disparity's inverse) takes few values:
    the gap between consecutive distinct depths is the step. A running median
    over 15 levels keeps an isolated gap (few pixels at that depth) from
    counting; unquantized depth gives gaps far below its noise.
    """
    z = np.asarray(z, dtype=np.float64)
    ok = np.isfinite(z) if valid is None else (np.asarray(valid, dtype=bool) & np.isfinite(z))
    out = np.zeros(len(z))
    levels, inverse = np.unique(z[ok], return_inverse=True)
    if levels.size < 2:
        return out
    # Levels a round-off apart (a step times a scale in floating point) are one level.
    apart = np.diff(levels) > 1e-9 * np.abs(levels[1:])
    cluster = np.concatenate([[0], np.cumsum(apart)])
    levels = levels[np.concatenate([[True], apart])]
    inverse = cluster[inverse]
    if levels.size < 2:
        return out
    gaps = np.diff(levels)
    gap = np.minimum(np.concatenate([gaps[:1], gaps]), np.concatenate([gaps, gaps[-1:]]))
    if gap.size >= 15:
        from scipy.ndimage import median_filter

        gap = median_filter(gap, size=15, mode="nearest")
    out[ok] = gap[inverse]
    return out


#: The mean of a standard normal's |x| below its 99th percentile of |x| (a = 2.5758), over the
#: 99 %: 2 (phi(0) - phi(a)) / 0.99.
_TRIMMED_MEAN_ABS = (
    2.0 * (1.0 - math.exp(-0.5 * 2.5758293035489004**2)) / math.sqrt(2.0 * math.pi) / 0.99
)


#: The root mean square of a standard normal's x below its 99th percentile of |x| (a = 2.5758),
#: over the 99 %: sqrt((0.99 - 2 a phi(a)) / 0.99).
_TRIMMED_RMS = math.sqrt(
    (
        0.99
        - 2.0
        * 2.5758293035489004
        * math.exp(-0.5 * 2.5758293035489004**2)
        / math.sqrt(2.0 * math.pi)
    )
    / 0.99
)


def _spread(vals) -> float:
    """Standard deviation of a difference of two pixels' noises from their |difference|: the
    mean of the smallest 99 % (continuous on quantized values, where a median jumps between
    steps; the largest 1 % are edges), over its value for Gaussian noise, over sqrt 2."""
    cut = np.quantile(vals, 0.99)
    return float(np.mean(vals[vals <= cut]) / _TRIMMED_MEAN_ABS / np.sqrt(2.0))


def _block_noise(dr, shape, grid=None) -> NDArray[np.float64]:
    """Per pixel the robust standard deviation of ``dr`` in its block (:func:`_spread` of the
    absolute differences of horizontally, then vertically, neighbouring pixels: a smooth change
    barely enters them; a block with fewer than 64 pairs takes the whole image's value);
    ``grid``: (block, first row, first column) of a crop's image's blocks (core._gate). One
    compiled pass (:func:`curvskel._kernels.blocknoise.block_noise`, numpy's floats bit for bit)."""
    from .._kernels.blocknoise import block_noise

    h, w = shape
    b, r0, c0 = grid or (max(8, int(round(NOISE_BLOCK_FRACTION * min(h, w)))), 0, 0)
    out = np.full((h, w), np.nan)
    d = np.ascontiguousarray(np.asarray(dr, dtype=np.float64).reshape(h, w))
    block_noise(d, int(b), int(r0), int(c0), _TRIMMED_MEAN_ABS, 64, out)
    return out.reshape(-1)


def _block_median(values, shape) -> NDArray[np.float64]:
    """Per pixel the median of ``values`` (NaN ignored) in its image block."""
    h, w = shape
    v = values.reshape(h, w)
    b = max(8, int(round(NOISE_BLOCK_FRACTION * min(h, w))))
    out = np.full((h, w), np.nan)
    finite = values[np.isfinite(values)]
    fallback = median(finite) if finite.size else np.nan
    for i0 in range(0, h, b):
        for j0 in range(0, w, b):
            blk = v[i0 : i0 + b, j0 : j0 + b]
            blk = blk[np.isfinite(blk)]
            out[i0 : i0 + b, j0 : j0 + b] = median(blk) if blk.size >= 64 else fallback
    return out.reshape(-1)


def smoothing_excess(ranges, shape, passes: int) -> float | None:
    """How much more of the frames' differences than of white noise a smoothing keeps: the
    correlated part of a depth camera's noise, measured over undeformed frames (None with
    fewer than two).

    Consecutive frames' range differences (at most four pairs) and a white noise on the same
    pixels are each smoothed by a 3 x 3 mean ``passes`` times (the footprint's ring mean over
    the pixel graph, away from depth jumps). Each smoothed spread is taken relative to the
    spread its neighbouring pixels' differences give, which is what the change's noise measures
    (:func:`_block_noise`) and what a smooth part of the noise does not enter. The ratio is 1
    for white noise and grows with the smooth part (a frame-to-frame wobble of the depth over
    tens of pixels), which the smoothing keeps and the neighbours' differences do not see.
    The median over the pairs, at least 1.
    """
    from scipy.ndimage import uniform_filter

    ranges = np.asarray(ranges, dtype=np.float64)
    if ranges.shape[0] < 2:
        return None
    h, w = shape

    def smoothed(v, m):
        out = np.where(m, v, 0.0)
        weight = uniform_filter(m.astype(np.float64), size=3, mode="constant")
        for _ in range(passes):
            with np.errstate(invalid="ignore", divide="ignore"):
                out = np.where(m, uniform_filter(out, size=3, mode="constant") / weight, 0.0)
        return out[m]

    # a root mean square of the smallest 99 % (the largest are flicker and edges), over its
    # value for Gaussian noise: a median, or a mean of |x|, of quantized differences (0 or a
    # step, mostly) is not calibrated as it is for the smoothed, continuous values
    def spread(v):
        a = np.abs(v - median(v))
        a = a[a <= np.quantile(a, 0.99)]
        return float(np.sqrt(np.mean(a * a)) / _TRIMMED_RMS)

    def neighbours(v):  # the spread of one pixel's value, from its neighbours' differences
        dd = np.concatenate([(v[:, 1:] - v[:, :-1]).ravel(), (v[1:, :] - v[:-1, :]).ravel()])
        dd = dd[np.isfinite(dd)]
        return spread(dd) / np.sqrt(2.0) if dd.size else 0.0

    white_noise = np.random.default_rng(0).standard_normal((h, w))
    ratios = []
    for i in range(min(4, ranges.shape[0] - 1)):
        d = (ranges[i + 1] - ranges[i]).reshape(h, w)
        m = np.isfinite(d)
        if np.count_nonzero(m) < 64:
            continue
        raw, white = neighbours(d), neighbours(np.where(m, white_noise, np.nan))
        if raw <= 0:
            continue
        gain = spread(smoothed(white_noise, m)) / white
        ratios.append(spread(smoothed(d, m)) / (raw * gain))
    return max(1.0, float(np.median(ratios))) if ratios else None
