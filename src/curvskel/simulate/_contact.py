"""Normal contact of a rigid indenter with an elastic half-space.

Closed forms for a sphere (Hertz) and a flat-ended cylinder (Boussinesq),
and a boundary-element solver for any indenter shape: the surface is a
regular grid of square cells, each carrying a uniform pressure; the
displacement is the (zero-padded FFT) convolution of the pressure with
Love's influence coefficients, and the non-negative pressure that closes the
gap on the contact is found by the constrained conjugate gradient of
Polonsky & Keer [3]_.

Every function here is displacement-controlled: the indenter is pushed a
given ``depth`` into the sheet. The elastic constants then only scale the
pressure (and the load) and never change the shape of the displaced
surface; ``modulus`` is the plane-strain modulus :math:`E^* = E/(1-\\nu^2)`
of the sheet (the indenter is rigid).

Displacements returned here are *magnitudes into the sheet* (positive for a
dent); the simulator's ground truth stores them signed along the sheet
normal, i.e. negated.

References
----------
.. [1] K. L. Johnson, *Contact Mechanics*, Cambridge University Press, 1985,
       Ch. 3 (loading of an elastic half-space: point load, uniform pressure
       on a rectangle, axi-symmetric pressures, rigid flat punch) and Ch. 4
       (Hertz theory). doi:10.1017/CBO9781139171731
.. [2] A. E. H. Love, "The stress produced in a semi-infinite solid by
       pressure on part of the boundary", *Phil. Trans. R. Soc. Lond. A* 228
       (1929) 377-420. doi:10.1098/rsta.1929.0009
.. [3] I. A. Polonsky, L. M. Keer, "A numerical method for solving rough
       contact problems based on the multi-level multi-summation and conjugate
       gradient techniques", *Wear* 231 (1999) 206-219.
       doi:10.1016/S0043-1648(99)00113-1
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft
from numpy.typing import NDArray

from .._validation import check_positive, check_positive_int

__all__ = [
    "ContactSolution",
    "flat_punch_displacement",
    "flat_punch_load",
    "hertz_contact_radius",
    "hertz_displacement",
    "hertz_load",
    "hertz_pressure",
    "influence_coefficients",
    "solve_contact",
]

#: Default relative tolerance of the conjugate-gradient iteration (change of the
#: pressure between iterations, relative to the total load).
CONTACT_TOL = 1e-9
#: Default iteration limit of the conjugate-gradient iteration.
CONTACT_MAX_ITER = 2000
#: Threads of scipy.fft (the 1-D transforms are split between them; results do not change).
FFT_WORKERS = -1
#: Default plane-strain modulus E* = E / (1 - nu^2) of the sheet, in Pa (soft rubber).
DEFAULT_MODULUS = 1.0e6


def _check_depth(depth) -> float:
    if isinstance(depth, bool) or not np.isscalar(depth) or not np.isfinite(depth) or depth < 0:  # type: ignore[operator]  # a non-real scalar raises TypeError
        raise ValueError(f"`depth` must be a finite number >= 0; got {depth!r}")
    return float(depth)  # type: ignore[arg-type]  # a real scalar here


def hertz_contact_radius(radius, depth) -> float:
    """Contact radius :math:`a = \\sqrt{R\\delta}` of a sphere pressed ``depth`` into a half-space."""
    return float(np.sqrt(check_positive(radius, "radius") * _check_depth(depth)))


def hertz_displacement(r, radius, depth) -> NDArray[np.float64]:
    """Surface displacement of an elastic half-space under a rigid sphere (Hertz).

    Parameters
    ----------
    r : array_like of float
        Distance from the axis of the sphere, in the plane of the sheet.
    radius : float
        Sphere radius :math:`R`.
    depth : float
        Indentation :math:`\\delta \\ge 0` (approach of the sphere's lowest point).

    Returns
    -------
    ndarray of float64
        Displacement into the sheet, same shape as ``r``; :math:`\\delta` at
        the axis, decaying like :math:`1/r` far away.

    Notes
    -----
    With contact radius :math:`a = \\sqrt{R\\delta}` and Hertz pressure
    :math:`p = p_0\\sqrt{1 - r^2/a^2}`, :math:`p_0 = 2E^*a/(\\pi R)`, the
    normal surface displacement is (Johnson [1]_, Ch. 3, pressure
    :math:`p_0(1-r^2/a^2)^{1/2}` on a circle)

    .. math::

        u(r) = \\frac{\\pi p_0}{4aE^*}(2a^2 - r^2) = \\delta - \\frac{r^2}{2R},
        \\quad r \\le a,

        u(r) = \\frac{p_0}{2aE^*}\\left[(2a^2 - r^2)\\sin^{-1}\\frac{a}{r}
        + a\\sqrt{r^2 - a^2}\\right]
        = \\frac{\\delta}{\\pi}\\left[\\left(2 - \\frac{r^2}{a^2}\\right)
        \\sin^{-1}\\frac{a}{r} + \\sqrt{\\frac{r^2}{a^2} - 1}\\right],
        \\quad r \\ge a.

    Both give :math:`\\delta/2` and slope :math:`-a/R` at :math:`r = a` (the
    profile is :math:`C^1`; its curvature jumps there), and far away
    :math:`u \\to 4\\delta a/(3\\pi r) = P/(\\pi E^* r)`, the point-load
    (Boussinesq) field of the total load :math:`P`. The sphere is replaced by
    its osculating paraboloid :math:`r^2/2R` (Hertz's assumption
    :math:`a \\ll R`). The outside formula was checked against a direct
    quadrature of the ring-load solution (tests) because we could not check
    the equation number in [1]_ itself.

    References
    ----------
    .. [1] K. L. Johnson, *Contact Mechanics*, Cambridge University Press,
           1985. doi:10.1017/CBO9781139171731

    Examples
    --------
    >>> float(hertz_displacement(0.0, 0.02, 0.001))
    0.001
    """
    radius = check_positive(radius, "radius")
    depth = _check_depth(depth)
    r = np.abs(np.asarray(r, dtype=np.float64))
    if depth == 0.0:
        return np.zeros_like(r)
    a = np.sqrt(radius * depth)
    rho = np.maximum(r / a, 1.0)
    outside = depth / np.pi * ((2.0 - rho**2) * np.arcsin(1.0 / rho) + np.sqrt(rho**2 - 1.0))
    return np.where(r <= a, depth - r**2 / (2.0 * radius), outside)


def hertz_pressure(r, radius, depth, *, modulus=DEFAULT_MODULUS) -> NDArray[np.float64]:
    """Hertz contact pressure :math:`p_0\\sqrt{1 - r^2/a^2}`, :math:`p_0 = 2E^*a/(\\pi R)` (Pa)."""
    radius = check_positive(radius, "radius")
    depth = _check_depth(depth)
    modulus = check_positive(modulus, "modulus")
    r = np.abs(np.asarray(r, dtype=np.float64))
    a = np.sqrt(radius * depth)
    if a == 0.0:
        return np.zeros_like(r)
    p0 = 2.0 * modulus * a / (np.pi * radius)
    return p0 * np.sqrt(np.clip(1.0 - (r / a) ** 2, 0.0, None))


def hertz_load(radius, depth, *, modulus=DEFAULT_MODULUS) -> float:
    """Hertz load :math:`P = \\tfrac43 E^* R^{1/2} \\delta^{3/2}` (N) of a sphere pressed ``depth``."""
    radius = check_positive(radius, "radius")
    depth = _check_depth(depth)
    return float(4.0 / 3.0 * check_positive(modulus, "modulus") * np.sqrt(radius) * depth**1.5)


def flat_punch_displacement(r, radius, depth) -> NDArray[np.float64]:
    """Surface displacement under a rigid flat-ended cylinder (Boussinesq's punch).

    Parameters
    ----------
    r : array_like of float
        Distance from the punch axis.
    radius : float
        Punch radius :math:`a`.
    depth : float
        Indentation :math:`\\delta \\ge 0`.

    Returns
    -------
    ndarray of float64
        Displacement into the sheet, same shape as ``r``.

    Notes
    -----
    The pressure :math:`p = P/(2\\pi a\\sqrt{a^2 - r^2})` (infinite at the
    rim) gives (Johnson [1]_, Ch. 3, rigid flat punch)

    .. math::

        u = \\delta, \\quad r \\le a; \\qquad
        u = \\frac{2\\delta}{\\pi}\\sin^{-1}\\frac{a}{r}, \\quad r > a,

    with load :math:`P = 2aE^*\\delta`; far away
    :math:`u \\to 2\\delta a/(\\pi r) = P/(\\pi E^* r)`.

    References
    ----------
    .. [1] K. L. Johnson, *Contact Mechanics*, Cambridge University Press,
           1985. doi:10.1017/CBO9781139171731

    Examples
    --------
    >>> round(float(flat_punch_displacement(0.02, 0.01, 0.003) / 0.003), 6)  # 2/pi * pi/6
    0.333333
    """
    radius = check_positive(radius, "radius")
    depth = _check_depth(depth)
    r = np.abs(np.asarray(r, dtype=np.float64))
    ratio = np.divide(radius, r, out=np.ones_like(r), where=r > radius)
    return np.where(r <= radius, depth, 2.0 * depth / np.pi * np.arcsin(ratio))


def flat_punch_load(radius, depth, *, modulus=DEFAULT_MODULUS) -> float:
    """Load :math:`P = 2aE^*\\delta` (N) of a rigid flat punch of radius ``a`` pressed ``depth``."""
    radius = check_positive(radius, "radius")
    return float(2.0 * radius * check_positive(modulus, "modulus") * _check_depth(depth))


def _love_primitive(x, y):
    """:math:`G` with :math:`\\partial^2 G/\\partial x\\partial y = 1/\\sqrt{x^2+y^2}`, :math:`G(0,y)=G(x,0)=0`."""
    ax, ay = np.abs(x), np.abs(y)
    with np.errstate(divide="ignore", invalid="ignore"):
        gx = np.where(ax > 0, x * np.arcsinh(y / np.where(ax > 0, ax, 1.0)), 0.0)
        gy = np.where(ay > 0, y * np.arcsinh(x / np.where(ay > 0, ay, 1.0)), 0.0)
    return gx + gy


def influence_coefficients(x, y, spacing) -> NDArray[np.float64]:
    """Displacement at offset ``(x, y)`` from the centre of a square cell under unit pressure.

    Parameters
    ----------
    x, y : array_like of float
        Offsets of the field point from the cell centre (broadcast together).
    spacing : float
        Side :math:`h` of the square cell.

    Returns
    -------
    ndarray of float64
        :math:`K(x, y)` in metres for a unit pressure and :math:`E^* = 1`;
        the displacement is :math:`u = K p / E^*`.

    Notes
    -----
    Love's solution [1]_ for uniform pressure on a rectangle (Johnson [2]_,
    Ch. 3, Eq. (3.25) as commonly quoted) integrates the Boussinesq point
    load :math:`u = P/(\\pi E^* r)` over the cell:

    .. math::

        K(x, y) = \\frac{1}{\\pi}\\int_{x-h/2}^{x+h/2}\\int_{y-h/2}^{y+h/2}
        \\frac{d\\xi\\, d\\eta}{\\sqrt{\\xi^2+\\eta^2}}
        = \\frac{1}{\\pi}\\left[G\\right]_{x-h/2}^{x+h/2}\\left[G\\right]_{y-h/2}^{y+h/2},

    with :math:`G(\\xi,\\eta) = \\xi\\sinh^{-1}(\\eta/|\\xi|) +
    \\eta\\sinh^{-1}(\\xi/|\\eta|)`. At the centre of the cell
    :math:`K = 4h\\ln(1+\\sqrt2)/\\pi`; far away :math:`K \\to h^2/(\\pi r)`.

    References
    ----------
    .. [1] A. E. H. Love, *Phil. Trans. R. Soc. Lond. A* 228 (1929) 377-420.
           doi:10.1098/rsta.1929.0009
    .. [2] K. L. Johnson, *Contact Mechanics*, Cambridge University Press,
           1985. doi:10.1017/CBO9781139171731
    """
    h = check_positive(spacing, "spacing")
    x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    x0, x1, y0, y1 = x - h / 2, x + h / 2, y - h / 2, y + h / 2
    g = (
        _love_primitive(x1, y1)
        - _love_primitive(x0, y1)
        - _love_primitive(x1, y0)
        + _love_primitive(x0, y0)
    )
    return g / np.pi


class _Convolver:
    """Linear (non-periodic) convolution with the influence coefficients on an (ny, nx) grid."""

    def __init__(self, shape: tuple[int, int], spacing: float):
        ny, nx = shape
        self.shape = (ny, nx)
        # padding to >= 2n - 1 makes the circular FFT convolution equal the linear one
        self.padded = (
            sfft.next_fast_len(2 * ny - 1, real=True),
            sfft.next_fast_len(2 * nx - 1, real=True),
        )
        py, px = self.padded
        iy = np.arange(py)
        ix = np.arange(px)
        oy = np.where(iy < ny, iy, iy - py).astype(np.float64) * spacing
        ox = np.where(ix < nx, ix, ix - px).astype(np.float64) * spacing
        kernel = influence_coefficients(ox[None, :], oy[:, None], spacing)
        used = (np.abs(iy) < ny)[:, None] | (iy > py - ny)[:, None]
        used = used & ((ix < nx) | (ix > px - nx))[None, :]
        kernel[~used] = 0.0
        self.self_coefficient = float(kernel[0, 0])
        self.spectrum = sfft.rfft2(kernel)

    def __call__(self, pressure: NDArray[np.float64]) -> NDArray[np.float64]:
        """Displacement of ``(..., ny, nx)`` pressures (a stack is transformed in one batch)."""
        ny, nx = self.shape
        spec = sfft.rfft2(pressure, s=self.padded, workers=FFT_WORKERS)
        return sfft.irfft2(spec * self.spectrum, s=self.padded, workers=FFT_WORKERS)[..., :ny, :nx]


@dataclass(frozen=True, eq=False)
class ContactSolution:
    """Solution of a displacement-controlled contact problem on a grid.

    Attributes
    ----------
    displacement : (ny, nx) ndarray of float64
        Surface displacement into the sheet (m) at the cell centres.
    pressure : (ny, nx) ndarray of float64
        Contact pressure (Pa), >= 0, uniform over each cell.
    contact : (ny, nx) ndarray of bool
        Cells carrying pressure.
    gap : (ny, nx) ndarray of float64
        ``profile - depth + displacement``: >= 0 everywhere, ~0 on the
        contact; ``inf`` where the indenter does not exist.
    load : float
        Total force (N), ``pressure.sum() * spacing**2``.
    spacing : float
        Cell side (m).
    iterations : int
        Conjugate-gradient iterations used.
    converged : bool
        Whether the iteration met its tolerance.
    """

    displacement: NDArray[np.float64]
    pressure: NDArray[np.float64]
    contact: NDArray[np.bool_]
    gap: NDArray[np.float64]
    load: float
    spacing: float
    iterations: int
    converged: bool


class _HalfSpace:
    """The contact solver for one grid; caches the influence spectra it builds."""

    def __init__(self, shape: tuple[int, int], spacing: float):
        self.shape = shape
        self.spacing = spacing
        self._convolvers: dict[tuple[int, int], _Convolver] = {}

    def convolver(self, shape: tuple[int, int]) -> _Convolver:
        if shape not in self._convolvers:
            if len(self._convolvers) > 8:  # windows change with depth; keep memory bounded
                self._convolvers.pop(next(iter(self._convolvers)))
            self._convolvers[shape] = _Convolver(shape, self.spacing)
        return self._convolvers[shape]

    def displacement(self, pressure: NDArray[np.float64]) -> NDArray[np.float64]:
        """Displacement (m) for ``pressure`` given in units of E* (dimensionless)."""
        return self.convolver(self.shape)(pressure)

    def solve(
        self,
        profile,
        depth: float,
        *,
        tol: float = CONTACT_TOL,
        max_iter: int = CONTACT_MAX_ITER,
        initial=None,
    ):
        """Pressure (units of E*) with p >= 0, gap >= 0, p * gap = 0; and iterations, converged.

        Only cells where ``profile < depth`` can touch (the displacement of a
        half-space under non-negative pressure is non-negative, so the gap
        elsewhere stays positive): the iteration runs on their bounding box.
        """
        pressure = np.zeros(self.shape)
        candidates = profile < depth
        if not candidates.any():
            return pressure, 0, True
        rows = np.flatnonzero(candidates.any(axis=1))
        cols = np.flatnonzero(candidates.any(axis=0))
        window = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        cand = candidates[window]
        conv = self.convolver(cand.shape)
        target = np.where(cand, depth - np.where(cand, profile[window], 0.0), 0.0)
        if initial is not None:
            p = np.where(cand, np.maximum(initial[window], 0.0), 0.0)
        else:
            p = np.zeros(cand.shape)
        if not (p > 0).any():
            p = target / (conv.self_coefficient * max(1.0, np.sqrt(cand.sum())))
        p, iterations, converged = _polonsky_keer(conv, p, target, cand, tol, max_iter)
        pressure[window] = p
        return pressure, iterations, converged


def _polonsky_keer(conv, p, target, cand, tol, max_iter):
    """Constrained conjugate gradient of Polonsky & Keer (1999), displacement-controlled.

    Minimises :math:`\\tfrac12 p^TKp - p^T(\\delta - f)` over :math:`p \\ge 0`,
    whose gradient is the gap :math:`g = Kp - (\\delta - f)`. This is the
    algorithm of Sect. 3 of the paper without its load constraint (the
    approach :math:`\\delta` is given instead of the load, so the mean-gap
    shift and the pressure rescaling are dropped).
    """
    t = np.zeros_like(p)
    g_norm_old = 1.0
    restart = True
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is returned
        gap = conv(p) - target
        active = p > 0
        g_norm = float(np.sum(gap[active] ** 2))
        beta = 0.0 if restart else g_norm / g_norm_old
        t = np.where(active, gap + beta * t, 0.0)
        g_norm_old = g_norm
        r = conv(t)
        denom = float(np.sum(r[active] * t[active]))
        tau = float(np.sum(gap[active] * t[active])) / denom if denom > 0 else 0.0
        p_old = p
        p = np.maximum(p - tau * t, 0.0)
        # cells without pressure that the indenter penetrates enter the contact
        entering = (p == 0) & (gap < 0) & cand
        restart = bool(entering.any())
        if restart:
            p = np.where(entering, -tau * gap if tau > 0 else -gap / conv.self_coefficient, p)
        total = float(p.sum())
        if total <= 0:
            break
        if float(np.abs(p - p_old).sum()) <= tol * total and not restart:
            converged = True
            break
    return p, it, converged


def solve_contact(
    profile,
    depth,
    *,
    spacing,
    modulus=DEFAULT_MODULUS,
    tol=CONTACT_TOL,
    max_iter=CONTACT_MAX_ITER,
    initial=None,
) -> ContactSolution:
    """Press a rigid indenter of any shape into an elastic half-space (boundary elements).

    Parameters
    ----------
    profile : (ny, nx) array_like of float
        Height of the indenter's lower surface above the undeformed sheet
        when it just touches, at the cell centres of a regular grid (row =
        y, column = x); ``inf`` where there is no indenter. Usually >= 0
        with minimum 0 at the first point of contact.
    depth : float
        Approach :math:`\\delta \\ge 0` of the indenter (m).
    spacing : float
        Side of the square grid cells (m).
    modulus : float, optional
        Plane-strain modulus :math:`E^* = E/(1-\\nu^2)` of the sheet (Pa);
        only scales ``pressure`` and ``load``.
    tol : float, optional
        Relative change of the pressure field at which the iteration stops.
    max_iter : int, optional
        Iteration limit; a :class:`RuntimeWarning` is issued if reached.
    initial : (ny, nx) array_like of float, optional
        Starting pressure (Pa), e.g. the solution at a nearby depth.

    Returns
    -------
    ContactSolution

    Raises
    ------
    ValueError
        If ``profile`` is not a 2-D array without NaN, or ``depth`` < 0.

    Notes
    -----
    The sheet is an elastic half-space; the cells carry uniform pressures
    :math:`p_j`, and the displacement at cell :math:`i` is
    :math:`u_i = \\sum_j K_{ij} p_j / E^*` with Love's coefficients
    (:func:`influence_coefficients`), evaluated as a linear convolution by
    zero-padded FFT. The contact conditions are (Signorini)

    .. math::

        g_i = f_i - \\delta + u_i \\ge 0, \\qquad p_i \\ge 0, \\qquad p_i g_i = 0,

    solved by the constrained conjugate gradient of Polonsky & Keer [1]_
    without their load constraint (displacement control). Only normal
    displacement is modelled (frictionless contact, in-plane surface
    displacements ignored) and the sheet is infinitely thick and wide.

    References
    ----------
    .. [1] I. A. Polonsky, L. M. Keer, *Wear* 231 (1999) 206-219.
           doi:10.1016/S0043-1648(99)00113-1

    Examples
    --------
    A sphere of radius 2 cm pressed 0.5 mm (Hertz: contact radius 3.16 mm):

    >>> import numpy as np
    >>> x = (np.arange(65) - 32) * 0.0005
    >>> r2 = x[None, :] ** 2 + x[:, None] ** 2
    >>> sol = solve_contact(r2 / (2 * 0.02), 0.0005, spacing=0.0005)
    >>> bool(sol.pressure.min() >= 0), round(float(sol.displacement.max()) / 0.0005, 6)
    (True, 1.0)
    >>> round(sol.load / hertz_load(0.02, 0.0005), 2)  # against Hertz's load
    1.0
    """
    prof = np.asarray(profile, dtype=np.float64)
    if prof.ndim != 2:
        raise ValueError(f"`profile` must be a 2-D array (ny, nx); got shape {prof.shape}")
    if np.isnan(prof).any():
        raise ValueError("`profile` contains NaN; use inf where there is no indenter")
    depth = _check_depth(depth)
    spacing = check_positive(spacing, "spacing")
    modulus = check_positive(modulus, "modulus")
    tol = check_positive(tol, "tol")
    max_iter = check_positive_int(max_iter, "max_iter")
    start = None
    if initial is not None:
        start = np.asarray(initial, dtype=np.float64)
        if start.shape != prof.shape:
            raise ValueError(
                f"`initial` must have the shape of `profile` {prof.shape}; got {start.shape}"
            )
        start = start / modulus
    space = _HalfSpace(prof.shape, spacing)
    p, iterations, converged = space.solve(prof, depth, tol=tol, max_iter=max_iter, initial=start)
    if not converged:
        warnings.warn(
            f"solve_contact did not converge in {max_iter} iterations (tol {tol:g}); "
            f"raise `max_iter` or `tol`",
            RuntimeWarning,
            stacklevel=2,
        )
    u = space.displacement(p)
    with np.errstate(invalid="ignore"):
        gap = prof - depth + u
    return ContactSolution(
        displacement=u,
        pressure=p * modulus,
        contact=p > 0,
        gap=gap,
        load=float(p.sum() * spacing**2 * modulus),
        spacing=spacing,
        iterations=iterations,
        converged=converged,
    )
