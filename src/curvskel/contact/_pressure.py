"""The contact pressure behind a measured displacement: non-negative deconvolution on a grid.

The forward model is the simulator's (:mod:`curvskel.simulate._contact`):
uniform pressure on square cells of an elastic half-space, Love's influence
coefficients :func:`~curvskel.simulate.influence_coefficients`. Here it is
run the other way: given the displacement measured on the cells, the
non-negative pressure that reproduces it in least squares,

.. math::

    \\min_{p \\ge 0,\\ b} \\sum_i n_i \\Big(\\sum_j K_{ij} p_j + b_0 + b_1 u_i + b_2 v_i - w_i\\Big)^2,

with :math:`n_i` the points averaged in cell :math:`i` (the weight of a mean
of :math:`n_i` equally noisy points) and the plane :math:`b` for the
reference surface's offset and tilt. The pressure may only sit where the
surface moved by at least ``CANDIDATE_FRACTION`` of the indentation: at
the rim of a contact the displacement is a large fraction of the
indentation (1/2 for Hertz, 1 for a flat punch, :math:`2/\\pi` for a cone),
and without that bound the noise of the flat surface far away would be
explained by scattered pressure. Solved by Lawson-Hanson
(:func:`scipy.optimize.nnls`), the plane as two non-negative halves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.optimize import nnls

from ..simulate._contact import influence_coefficients

__all__ = [
    "PressureMap",
    "deconvolve_pressure",
    "closed_form_pressure",
    "CANDIDATE_FRACTION",
    "MAX_CANDIDATE_CELLS",
]

#: Pressure cells are those where the smoothed displacement reaches this fraction of the indentation.
CANDIDATE_FRACTION = 0.3
#: At most this many pressure cells (the grid is coarsened until they fit): the dense
#: influence matrix is (data cells x pressure cells).
MAX_CANDIDATE_CELLS = 600
#: Data cells per grid side at most (the grid is coarsened past it).
MAX_GRID_SIDE = 96


@dataclass(frozen=True, eq=False)
class PressureMap:
    """Pressure on a regular grid of the reference plane.

    Attributes
    ----------
    origin : (2,) ndarray of float
        ``(u, v)`` of the centre of cell ``[0, 0]`` (rows along v).
    spacing : float
        Cell side, cloud units.
    pressure : (ny, nx) ndarray of float
        Pressure in units of :math:`E^*` (multiply by the modulus for Pa); 0
        outside the candidate cells.
    load : float
        :math:`\\sum_j p_j h^2`: force over :math:`E^*`, in cloud units squared.
    residual_rms : float
        RMS misfit of the displacement on the data cells (cloud units,
        weighted by points per cell).
    """

    origin: NDArray[np.float64]
    spacing: float
    pressure: NDArray[np.float64]
    load: float
    residual_rms: float

    @property
    def contact(self) -> NDArray[np.bool_]:
        return self.pressure > 0

    @property
    def contact_area(self) -> float:
        return float(self.contact.sum() * self.spacing**2)


def _bin(uv, w, origin, spacing, shape):
    col = np.rint((uv[:, 0] - origin[0]) / spacing).astype(np.int64)
    row = np.rint((uv[:, 1] - origin[1]) / spacing).astype(np.int64)
    ok = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
    flat = row[ok] * shape[1] + col[ok]
    count = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
    total = np.bincount(flat, weights=w[ok], minlength=shape[0] * shape[1]).reshape(shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return mean, count


def deconvolve_pressure(
    uv,
    w,
    *,
    center,
    window,
    indentation,
    spacing,
    candidate_fraction: float = CANDIDATE_FRACTION,
    fall_off_only: bool = False,
    hidden: bool = False,
) -> PressureMap:
    """Non-negative pressure (in units of E*) whose half-space displacement fits ``w``.

    Parameters
    ----------
    uv : (N, 2) ndarray of float
        In-plane coordinates of the points.
    w : (N,) ndarray of float
        Displacement into the surface.
    center : (2,) array_like
        Centre of the dent.
    window : float
        Half side of the square grid around ``center``.
    indentation : float
        The dent's indentation (sets the candidate cells).
    spacing : float
        Grid cell side to start from (coarsened to keep the problem small).
    candidate_fraction : float, optional
        Pressure only where the smoothed displacement reaches this fraction of ``indentation``.
    fall_off_only : bool, optional
        Fit only the cells outside the pressure cells: the elastic fall-off,
        which does not depend on the indenter's shape (and is what stays in
        view when the tool hides its contact). The load is then as well
        determined as the far field; the map is smeared.
    hidden : bool, optional
        The contact is hidden from view (the tool in front of it): the
        cells no point sees, enclosed by cells that some point sees, may
        carry pressure too.

    Returns
    -------
    PressureMap
    """
    uv = np.asarray(uv, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    center = np.asarray(center, dtype=np.float64)
    h = max(float(spacing), 2.0 * window / MAX_GRID_SIDE)
    while True:
        n_side = int(np.ceil(2.0 * window / h)) + 1
        shape = (n_side, n_side)
        origin = center - h * (n_side - 1) / 2.0
        mean, count = _bin(uv, w, origin, h, shape)
        # candidates from a smoothed displacement: a noisy cell alone is not a contact
        filled = np.where(count > 0, mean, 0.0)
        weight = ndimage.uniform_filter((count > 0).astype(np.float64), 3)
        smooth = np.divide(
            ndimage.uniform_filter(filled, 3), weight, out=np.zeros(shape), where=weight > 0
        )
        cand = smooth >= candidate_fraction * indentation
        if (
            hidden
        ):  # cells no point sees, enclosed by cells some point sees: the surface under the tool
            cand |= ndimage.binary_fill_holes(count > 0) & (count == 0)
        if cand.sum() <= MAX_CANDIDATE_CELLS:
            break
        h *= np.sqrt(cand.sum() / MAX_CANDIDATE_CELLS) * 1.05
    data = (count > 0) & ~cand if fall_off_only else count > 0
    ci = np.argwhere(cand)
    di = np.argwhere(data)
    if ci.size == 0 or di.size == 0:
        return PressureMap(origin, h, np.zeros(shape), 0.0, float("nan"))
    dy = (di[:, None, 0] - ci[None, :, 0]) * h
    dx = (di[:, None, 1] - ci[None, :, 1]) * h
    kmat = influence_coefficients(dx, dy, h)
    su = origin[0] + di[:, 1] * h - center[0]
    sv = origin[1] + di[:, 0] * h - center[1]
    plane = np.column_stack([np.ones(len(di)), su / window, sv / window]) * indentation
    wt = np.sqrt(count[data].astype(np.float64))
    a = np.hstack([kmat, plane, -plane]) * wt[:, None]
    b = mean[data] * wt
    x, _ = nnls(a, b, maxiter=50 * a.shape[1])
    p = np.zeros(shape)
    p[cand] = x[: len(ci)]
    resid = a @ x - b
    rms = float(np.sqrt(np.sum(resid**2) / np.sum(wt**2)))
    return PressureMap(origin, h, p, float(p.sum() * h * h), rms)


def closed_form_pressure(
    shape: str, center, contact_radius: float, indentation: float, *, window: float, spacing: float
) -> PressureMap:
    """The pressure (units of :math:`E^*`) of a Hertz or flat-punch contact on a grid like
    :func:`deconvolve_pressure`'s.

    Hertz: :math:`p = \\tfrac{2\\delta}{\\pi a}\\sqrt{1 - r^2/a^2}` (:math:`p_0 = 2E^*a/\\pi R`);
    the punch: :math:`p = \\delta / (\\pi\\sqrt{a^2 - r^2})`, integrable but infinite at the rim,
    so every map is scaled to its closed-form load (:math:`\\tfrac43 a\\delta`, :math:`2a\\delta`)
    on the cells.
    """
    h = max(float(spacing), 2.0 * window / MAX_GRID_SIDE)
    n_side = int(np.ceil(2.0 * window / h)) + 1
    center = np.asarray(center, dtype=np.float64)
    origin = center - h * (n_side - 1) / 2.0
    g = (np.arange(n_side) - (n_side - 1) / 2.0) * h
    r = np.hypot(g[None, :], g[:, None])
    a, d = float(contact_radius), float(indentation)
    inside = r < a
    if shape == "sphere":
        p = np.where(
            inside, 2.0 * d / (np.pi * a) * np.sqrt(np.clip(1.0 - (r / a) ** 2, 0.0, None)), 0.0
        )
        load = 4.0 / 3.0 * a * d
    else:
        rr = np.minimum(r, a - h / 4.0) if a > h / 4.0 else r
        p = np.where(inside, d / (np.pi * np.sqrt(np.maximum(a * a - rr * rr, 1e-300))), 0.0)
        load = 2.0 * a * d
    total = p.sum() * h * h
    if total > 0:
        p = p * (load / total)
    return PressureMap(origin, h, p, float(load) if total > 0 else 0.0, float("nan"))
