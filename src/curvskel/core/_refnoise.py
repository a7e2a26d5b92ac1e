"""A fixed camera's noise of the displacement, as the footprint test reads it on a ring.

:mod:`curvskel.core.change` measures the difference's noise per pixel (locally, continuous on
quantized depth, with the depth step's floor) and the frame's own share of it;
:func:`~curvskel.core.footprint.measure_footprint` reads them here when the surface carries
them, else the ring's robust spread as before.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import MAD_TO_SIGMA, median

__all__ = ["RefNoise", "attach", "ring_noise", "own_noise", "smoothed_floor"]


class RefNoise(NamedTuple):
    """Per point the displacement's noise (``raw``; 0 where unknown), the frame's own share of
    it (``frame``: the part that is not the reference's, nor the rounding where the reference's
    is averaged), and what the footprint's smoother leaves of unit white noise (``gain``)."""

    raw: NDArray[np.float64]
    frame: NDArray[np.float64]
    gain: float
    excess: float | None = None

    @property
    def smoothed(self) -> NDArray[np.float64] | None:
        """Per point the smoothed displacement's noise: the white noise's share the smoother
        leaves, times what the reference frames showed of the noise's correlated part (None
        where they could not show it: one reference frame)."""
        return None if self.excess is None else self.gain * self.excess * self.raw


def attach(smoother, valid, noise, frame_noise, excess=None) -> RefNoise:
    """The :class:`RefNoise` of ``noise``, ``frame_noise`` and ``excess`` (as
    :meth:`~curvskel.core.change.PixelReference.displacement` returns them) on a surface whose
    smoother is ``smoother``: its gain on unit white noise, measured once."""
    ok = np.asarray(valid, dtype=bool)
    white = np.where(ok, np.random.default_rng(0).standard_normal(len(ok)), 0.0)
    s = smoother(white)[ok]
    gain = float(MAD_TO_SIGMA * median(np.abs(s))) if s.size else 1.0
    raw = np.where(ok, np.nan_to_num(noise), 0.0)
    return RefNoise(raw, np.where(ok, np.nan_to_num(frame_noise), 0.0), gain, excess)


def ring_noise(surface, h, rim) -> float:
    """The raw displacement's noise on the ring: the measured one, else its robust spread."""
    noise = surface.displacement_noise
    if noise is None:
        return MAD_TO_SIGMA * median(np.abs(h[rim] - median(h[rim])))
    return median(noise.raw[rim])


def own_noise(surface, rim, default: float) -> float:
    """The frame's own noise on the ring (the footprint ends where the surface moved beyond
    twice it), else ``default``."""
    noise = surface.displacement_noise
    return default if noise is None else median(noise.frame[rim])


def smoothed_floor(surface, raw: float) -> float:
    """The smoothed displacement's noise that ``raw`` gives (0 without a measured noise)."""
    noise = surface.displacement_noise
    return 0.0 if noise is None else noise.gain * (noise.excess or 1.0) * raw
