"""The contact of an indenter of no closed form: a stadium of smooth-edged pressure fitted through the half-space.

An edge, a finger or a cylinder lying on the surface presses a contact that is
neither Hertz's disc nor a punch's: long or round, with a pressure peaked
along its middle (a wedge's, logarithmic) or rounded (a cylinder's). What the
indenters have in common is their edge: an indenter that is smooth where the
contact ends (anything but a punch's sharp rim) leaves a pressure that
vanishes as the square root of the distance to that edge (Johnson, *Contact
Mechanics*, 1985, §5.2). The contact here is a stadium (the points within
:math:`b` of a segment of length :math:`\\ell` at angle :math:`\\theta`: a disc
for :math:`\\ell = 0`, a strip for a long one) carrying

.. math::

    p = \\alpha \\sqrt{1-\\rho^2} + \\beta \\cosh^{-1}(1/\\rho), \\qquad
    \\rho = d/b, \\quad \\alpha, \\beta \\ge 0,

with :math:`d` the distance to the segment: Hertz's pressure (and a lying
cylinder's across it) and a cone's or a wedge's, both with the square-root
edge. The displacement of the half-space under it (Love's influence
coefficients, :func:`~curvskel.simulate.influence_coefficients`, by FFT on a
grid finer than the points, read at the points themselves by bilinear
interpolation) is fitted to the measured displacement at the points: across a
strip a few point spacings wide the displacement changes by much of the
indentation within one spacing, so a model read at the centres of the points'
cells would be off by that at each point. :math:`\\alpha, \\beta` and a plane
come by non-negative least squares, the
stadium (centre, angle, :math:`b`, :math:`\\ell`) by trust-region least
squares. The contact area is :math:`2b\\ell + \\pi b^2`, the load
:math:`\\int p`, the indentation the largest displacement of the fit. Only the points
seen are fitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft
from numpy.typing import NDArray
from scipy import ndimage
from scipy.optimize import least_squares, nnls

from ..simulate._contact import influence_coefficients
from ._pressure import PressureMap, _bin

__all__ = ["StadiumFit", "fit_stadium", "FINE_SIDE"]

#: The pressure is drawn on cells up to 3 times finer than the points' cells, at most this many a side.
FINE_SIDE = 192
#: Fits whose 2 ln likelihood ratio to the best is below this (about 3 sigma) the data cannot tell apart.
EQUIVALENT = 9.0
#: Data cells a side at most (the points' spacing is coarsened past it).
STADIUM_GRID_SIDE = 160
_SUB = 3


@dataclass(frozen=True, eq=False)
class StadiumFit:
    """A stadium contact fitted to a dent (lengths in the cloud's units, pressure per unit E*).

    Attributes
    ----------
    center : (2,) ndarray of float
    angle : float
        Of the stadium's segment, radians from the plane's u axis.
    half_width, length : float
        :math:`b` and :math:`\\ell`.
    area, area_error : float
        :math:`2b\\ell + \\pi b^2` and one standard deviation: the fit's covariance, scaled by its
        residual, and half the spread of the areas of the fits (from a disc, a strip and a narrower
        strip) that the data cannot tell from the best (:data:`EQUIVALENT`).
    indentation : float
        The largest displacement of the fitted surface.
    load : float
        :math:`\\int p\\,dA` (force over :math:`E^*`, cloud units squared).
    cone_share : float
        The share of the load in the cone-like (peaked) term.
    pressure : PressureMap
    converged : bool
    """

    center: NDArray[np.float64]
    angle: float
    half_width: float
    length: float
    area: float
    area_error: float
    indentation: float
    load: float
    cone_share: float
    pressure: PressureMap
    converged: bool


class _Forward:
    """Displacement on the data cells of pressure drawn on cells ``sub`` times finer (FFT convolution)."""

    def __init__(self, origin, h: float, n: int, sub: int):
        self.h, self.sub, self.n = h, sub, n
        self.hf = h / sub
        nf = n * sub
        self.nf = nf
        self.size = sfft.next_fast_len(2 * nf)
        k = np.arange(self.size)
        k = np.where(k <= self.size // 2, k, k - self.size) * self.hf
        self.kernel = sfft.rfft2(influence_coefficients(k[None, :], k[:, None], self.hf))
        off = (
            np.arange(nf) + 0.5
        ) / sub - 0.5  # fine-cell centres, in coarse cells from cell 0's centre
        self.u, self.v = np.meshgrid(origin[0] + off * h, origin[1] + off * h)

    def fine(self, p):
        s = (self.size, self.size)
        return sfft.irfft2(sfft.rfft2(p, s=s) * self.kernel, s=s)[: self.nf, : self.nf]

    def at(self, p, rc):
        """The displacement of fine-cell pressure ``p`` at fine-grid coordinates ``rc`` (2, N):
        bilinear between fine-cell centres."""
        return ndimage.map_coordinates(self.fine(p), rc, order=1, mode="nearest")

    def bases(self, t):
        """The two pressures (Hertz-like, cone-like) of stadium ``t = (u0, v0, angle, b, length)``."""
        u0, v0, th, b, length = t
        du, dv = self.u - u0, self.v - v0
        c, s = np.cos(th), np.sin(th)
        along = np.clip(np.abs(c * du + s * dv) - length / 2.0, 0.0, None)
        across = -s * du + c * dv
        rho2 = (along**2 + across**2) / (b * b)
        inside = rho2 < 1.0
        p1 = np.zeros_like(rho2)
        p2 = np.zeros_like(rho2)
        p1[inside] = np.sqrt(1.0 - rho2[inside])
        # The cone's log tip, cell-averaged
        rho = np.sqrt(np.maximum(rho2[inside], (0.5 * self.hf / b) ** 2))
        p2[inside] = np.arccosh(1.0 / np.minimum(rho, 1.0))
        return p1, p2


def _area_sigma(fwd: _Forward, rc, plane, t, coef, s2: float, h: float, terms) -> float:
    """One sigma of the stadium's area :math:`2b\\ell + \\pi b^2`: :math:`\\sqrt{g^T (J^TJ)^{-1} g\\, s^2}`
    with :math:`J` the model's derivatives at the points in all 10 parameters (the stadium's 5, both
    pressure amplitudes and the plane, each free) and :math:`s^2` the residual variance.

    Not the trust-region solver's Jacobian: there the non-negative least squares re-solves the
    amplitudes at each step, and where one of them is held at 0 (a pure wedge, a pure round) the
    covariance is that of a model whose pressure shape is known, about half the spread that fits
    on noisy data show (measured on a cube edge's half-space displacement, 2 mm points, 0.5 mm
    noise: 8-10 % against 16-20 % at 6-8 mm; ``docs/user/contact.md``). With the pressure's
    shape given (``terms``: the one amplitude left), the other amplitude is not a parameter.
    """
    k1, k2 = (fwd.at(q, rc) for q in fwd.bases(t))
    c = np.concatenate([coef[:2], coef[2:5] - coef[5:8]])

    def model(tt):
        q1, q2 = fwd.bases(tt)
        if not q1.any():
            return None
        return c[0] * fwd.at(q1, rc) + c[1] * fwd.at(q2, rc) + plane @ c[2:]

    steps = np.array([0.05 * h, 0.05 * h, 5e-3, 0.03 * t[3], 0.05 * h])
    cols = []
    for i, step in enumerate(steps):
        up, down = t.copy(), t.copy()
        up[i] += step
        down[i] = max(down[i] - step, 0.0) if i >= 3 else down[i] - step
        mu, md = model(up), model(down)
        if mu is None or md is None:
            return float("inf")
        cols.append((mu - md) / (up[i] - down[i]))
    jac = np.column_stack(cols + [k for k, on in zip((k1, k2), terms, strict=True) if on] + [plane])
    g = np.zeros(jac.shape[1])  # d area / d (u0, v0, angle, b, length, ...)
    g[3], g[4] = 2.0 * t[4] + 2.0 * np.pi * t[3], 2.0 * t[3]
    try:
        cov = np.linalg.pinv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        return float("inf")
    return float(np.sqrt(max(float(g @ cov @ g), 0.0)))


#: The amplitudes each pressure keeps (Hertz-like, cone-like): an edge's is a wedge's, a lying
#: cylinder's round across, and with the shape not known both are free.
PRESSURES = {"free": (True, True), "round": (True, False), "wedge": (False, True)}


def fit_stadium(
    uv, w, *, center, window: float, indentation: float, spacing: float, pressure: str = "free"
) -> StadiumFit | None:
    """Fit a stadium of smooth-edged pressure to displacements ``w`` (into the surface) at ``uv``.

    ``pressure`` is ``"free"`` (both terms), ``"round"`` (:math:`\\beta = 0`: a cylinder lying on
    the surface) or ``"wedge"`` (:math:`\\alpha = 0`: an edge). Returns None when the dent has
    fewer than 3 cells at half its depth.
    """
    terms = PRESSURES[pressure]
    uv = np.asarray(uv, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    center = np.asarray(center, dtype=np.float64)
    h = max(float(spacing), 2.0 * window / STADIUM_GRID_SIDE)
    n = int(np.ceil(2.0 * window / h)) + 1
    origin = center - h * (n - 1) / 2.0
    mean, count = _bin(uv, w, origin, h, (n, n))
    data = count > 0
    fwd = _Forward(origin, h, n, max(1, min(_SUB, FINE_SIDE // n)))
    # the model at the points themselves, not at their cells' centres: across a strip a few cells
    # wide the displacement changes by much of the indentation within one cell
    inside = np.all((uv >= origin - h / 2.0) & (uv < origin + h * (n - 0.5)), axis=1)
    y = w[inside]
    rc = np.vstack([(uv[inside, 1] - fwd.v[0, 0]) / fwd.hf, (uv[inside, 0] - fwd.u[0, 0]) / fwd.hf])
    su, sv = (uv[inside, 0] - center[0]) / window, (uv[inside, 1] - center[1]) / window
    plane = np.column_stack([np.ones(len(y)), su, sv]) * indentation

    def linear(t):
        p1, p2 = fwd.bases(t)
        if not p1.any():
            return None, None, p1, p2
        ks = [fwd.at(q, rc) if on else None for q, on in zip((p1, p2), terms, strict=True)]
        a = np.column_stack([k for k in ks if k is not None] + [plane, -plane])
        q, r = np.linalg.qr(a)
        c, _ = nnls(r, q.T @ y)
        coef = np.zeros(8)  # (alpha, beta, plane, -plane), the amplitude left out at 0
        coef[[i for i, on in enumerate(terms) if on] + list(range(2, 8))] = c
        return coef, a @ c - y, p1, p2

    def residual(t):
        r = linear(t)[1]
        return np.full(len(y), 1e3 * np.sqrt(np.mean(y**2))) if r is None else r

    # start: the moments of the cells at half the depth or more
    deep = data & (mean >= 0.5 * indentation)
    if deep.sum() < 3:
        return None
    dr, dc = np.nonzero(deep)
    du, dv = origin[0] + dc * h, origin[1] + dr * h
    vals, vecs = np.linalg.eigh(np.cov(np.vstack([du, dv])) + np.eye(2) * h * h / 12.0)
    th0 = float(np.arctan2(vecs[1, 1], vecs[0, 1]))
    major, minor = np.sqrt(3.0 * vals[1]), np.sqrt(3.0 * vals[0])  # half-extents of a uniform patch
    lo = np.array([center[0] - window, center[1] - window, th0 - np.pi, h / 8.0, 0.0])
    hi = np.array([center[0] + window, center[1] + window, th0 + np.pi, window, 2.0 * window])
    sols = []
    starts = [(0.0, np.sqrt(major * minor))] + [
        (2.0 * max(major - minor, 0.0), f * minor) for f in (1.0, 0.5)
    ]
    for length0, b0 in starts:  # a disc, and a strip as wide as the deep part or half of it
        start = np.clip(
            [du.mean(), dv.mean(), th0, max(b0, h / 2.0), length0], lo + 1e-12, hi - 1e-12
        )
        sol = least_squares(
            residual,
            start,
            bounds=(lo, hi),
            x_scale=[h, h, 0.3, h, h],
            diff_step=1e-3,
            max_nfev=200,
        )
        sols.append(sol)
    best = min(sols, key=lambda x: x.cost)
    t = best.x
    coef, resid, p1, p2 = linear(t)
    if coef is None:
        return None
    b, length = float(t[3]), float(t[4])
    area = 2.0 * b * length + np.pi * b * b
    # one sigma: the Cramer-Rao bound of the whole model at the fit, the noise from the residual
    s2 = float(np.sum(resid**2)) / max(len(y) - 8 - sum(terms), 1)
    area_err = _area_sigma(fwd, rc, plane, t, coef, s2, h, terms)
    # the starts' solutions the data cannot tell from the best (2 ln LR = delta RSS / s^2 below
    # EQUIVALENT): their spread of area is the model's ambiguity (a narrow peaked strip or a wider round one)
    areas = [
        2.0 * x.x[3] * x.x[4] + np.pi * x.x[3] ** 2
        for x in sols
        if 2.0 * (x.cost - best.cost) <= EQUIVALENT * s2
    ]
    area_err = float(np.hypot(area_err, (max(areas) - min(areas)) / 2.0))
    p = coef[0] * p1 + coef[1] * p2
    load = float(p.sum() * fwd.hf**2)
    depth = float(fwd.fine(p).max())
    share = float(coef[1] * p2.sum() * fwd.hf**2 / load) if load > 0 else 0.0
    rms = float(np.sqrt(np.mean(resid**2)))
    f_origin = np.array([fwd.u[0, 0], fwd.v[0, 0]])
    return StadiumFit(
        center=t[:2].copy(),
        angle=float(t[2]),
        half_width=b,
        length=length,
        area=float(area),
        area_error=area_err,
        indentation=depth,
        load=load,
        cone_share=share,
        pressure=PressureMap(f_origin, fwd.hf, p, load, rms),
        converged=bool(best.success),
    )
