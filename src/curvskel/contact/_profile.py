"""Hertz and flat-punch displacement profiles fitted to a measured dent (closed forms).

Both profiles have the form :math:`w(r) = \\delta\\, f(r/a)` with the contact
radius :math:`a` and the indentation :math:`\\delta`:

* Hertz (rigid sphere of radius :math:`R = a^2/\\delta`): :math:`f = 1 - \\rho^2/2`
  inside, :math:`f = [(2-\\rho^2)\\sin^{-1}(1/\\rho) + \\sqrt{\\rho^2-1}]/\\pi` outside;
* Boussinesq's flat punch of radius :math:`a`: :math:`f = 1` inside,
  :math:`f = (2/\\pi)\\sin^{-1}(1/\\rho)` outside

(the simulator's :func:`~curvskel.simulate.hertz_displacement` and
:func:`~curvskel.simulate.flat_punch_displacement`, Johnson's *Contact
Mechanics* Ch. 3-4). The fit adds a plane :math:`b_0 + b_1u + b_2v` for the
reference surface's own offset and tilt, and the centre :math:`(u_0, v_0)`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

__all__ = ["ProfileFit", "fit_profile", "jackknife_covariance", "PROFILES", "JACKKNIFE_SECTORS"]


def _hertz_shape(rho):
    rho = np.asarray(rho, dtype=np.float64)
    out_rho = np.maximum(rho, 1.0)
    outside = ((2.0 - out_rho**2) * np.arcsin(1.0 / out_rho) + np.sqrt(out_rho**2 - 1.0)) / np.pi
    return np.where(rho <= 1.0, 1.0 - 0.5 * rho**2, outside)


def _punch_shape(rho):
    rho = np.asarray(rho, dtype=np.float64)
    return np.where(rho <= 1.0, 1.0, 2.0 / np.pi * np.arcsin(1.0 / np.maximum(rho, 1.0)))


#: The profile of each indenter class, as a function of r / a (1 at the axis).
PROFILES = {"sphere": _hertz_shape, "flat_punch": _punch_shape}
#: Angular sectors around the dent's axis deleted one at a time by :func:`jackknife_covariance`.
JACKKNIFE_SECTORS = 8
#: Where w = delta / 2 in units of a (the start of the fit from the half-depth area).
_HALF_DEPTH_RADIUS = {"sphere": 1.0, "flat_punch": np.sqrt(2.0)}


@dataclass(frozen=True)
class ProfileFit:
    """A closed-form profile fitted to a dent.

    Attributes
    ----------
    shape : {"sphere", "flat_punch"}
    center : (2,) ndarray of float
        Axis of the indenter in the plane's coordinates ``(u, v)``.
    contact_radius : float
        :math:`a`, in the cloud's units.
    indentation : float
        :math:`\\delta > 0`, in the cloud's units.
    baseline : (3,) ndarray of float
        The plane :math:`b_0 + b_1 u + b_2 v` fitted beside the profile.
    covariance : (4, 4) ndarray of float
        Covariance of ``(u0, v0, a, delta)``: :math:`s^2 (J^TJ)^{-1}` with the
        residual variance :math:`s^2` (the measured noise and any misfit).
    rms : float
        Root-mean-square residual.
    n_points : int
    converged : bool
    size : float or None
        The sphere's or the punch's radius when it was given (the fit's :math:`a` then follows
        from :math:`\\delta`: :math:`a = \\sqrt{R\\delta}`, or is the punch's radius), in the
        cloud's units; None when fitted.
    """

    shape: str
    center: NDArray[np.float64]
    contact_radius: float
    indentation: float
    baseline: NDArray[np.float64]
    covariance: NDArray[np.float64]
    rms: float
    n_points: int
    converged: bool
    size: float | None = None

    @property
    def radius_error(self) -> float:
        return float(np.sqrt(max(self.covariance[2, 2], 0.0)))

    @property
    def indentation_error(self) -> float:
        return float(np.sqrt(max(self.covariance[3, 3], 0.0)))

    def predict(self, uv) -> NDArray[np.float64]:
        """The fitted displacement (into the surface) at in-plane points ``(N, 2)``, baseline included."""
        uv = np.asarray(uv, dtype=np.float64)
        r = np.linalg.norm(uv - self.center, axis=1)
        b = self.baseline
        return (
            self.indentation * PROFILES[self.shape](r / self.contact_radius)
            + b[0]
            + b[1] * uv[:, 0]
            + b[2] * uv[:, 1]
        )


def fit_profile(
    uv, w, shape: str, *, center, indentation, half_depth_radius, size=None
) -> ProfileFit:
    """Least-squares fit of one closed-form profile to displacements ``w`` at ``uv``.

    Parameters
    ----------
    uv : (N, 2) ndarray of float
        In-plane coordinates of the points.
    w : (N,) ndarray of float
        Displacement into the surface (> 0 in the dent).
    shape : {"sphere", "flat_punch"}
    center : (2,) array_like
        Starting axis.
    indentation : float
        Starting indentation (> 0).
    half_depth_radius : float
        Radius of the area where ``w`` passes half the indentation: the
        start of :math:`a` (Hertz: :math:`a`; punch: :math:`\\sqrt2 a`).
    size : float, optional
        The sphere's radius :math:`R` or the punch's radius, when known (cloud units): :math:`a`
        is then not a parameter (:math:`a = \\sqrt{R\\delta}` for Hertz, the radius for a punch).

    Returns
    -------
    ProfileFit
    """
    uv = np.asarray(uv, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    f = PROFILES[shape]
    # lengths scaled to the dent so that the solver's steps are balanced
    scale = float(half_depth_radius)
    x = (uv - np.asarray(center, dtype=np.float64)) / scale
    depth_scale = float(indentation)
    y = w / depth_scale

    if size is None:

        def full(t):
            return t

    else:
        known = float(size) / scale
        sphere = shape == "sphere"

        def full(t):  # (u0, v0, delta, plane) -> (u0, v0, log a, delta, plane)
            a = np.sqrt(known * max(t[2], 1e-12) * depth_scale / scale) if sphere else known
            return np.concatenate([t[:2], [np.log(a)], t[2:]])

    def residual(t):
        t = full(t)
        r = np.hypot(x[:, 0] - t[0], x[:, 1] - t[1])
        return t[3] * f(r / np.exp(t[2])) + t[4] + t[5] * x[:, 0] + t[6] * x[:, 1] - y

    start = np.array([0.0, 0.0, np.log(1.0 / _HALF_DEPTH_RADIUS[shape]), 1.0, 0.0, 0.0, 0.0])
    if size is not None:
        start = np.delete(start, 2)
    sol = least_squares(residual, start, method="lm", x_scale="jac")  # MINPACK: QR, not an SVD of J
    n, p = len(y), len(sol.x)
    t = full(sol.x)
    rss = float(np.sum(sol.fun**2))
    s2 = rss / max(n - p, 1)
    jac = sol.jac
    try:
        cov_t = np.linalg.inv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        cov_t = np.full((p, p), np.inf)
    a = float(np.exp(t[2])) * scale
    if size is None:
        # (u0, v0, a, delta) from (t0, t1, log a', delta'): a diagonal Jacobian
        g = np.diag([scale, scale, a, depth_scale])
        cov = g @ cov_t[:4, :4] @ g.T
    else:
        # (u0, v0, a, delta) from (t0, t1, delta'): a = sqrt(R delta) moves with delta, a punch's not
        da = 0.5 * a / max(t[3], 1e-12) if shape == "sphere" else 0.0
        g = np.array([[scale, 0, 0], [0, scale, 0], [0, 0, da], [0, 0, depth_scale]])
        cov = g @ cov_t[:3, :3] @ g.T
    centre = np.asarray(center, dtype=np.float64) + scale * t[:2]
    # the plane in the original coordinates: b0' + b1' (u - c)/s + b2' (v - c)/s, times the depth scale
    b1, b2 = t[5] / scale, t[6] / scale
    b0 = t[4] - b1 * float(np.asarray(center)[0]) - b2 * float(np.asarray(center)[1])
    baseline = depth_scale * np.array([b0, b1, b2])
    return ProfileFit(
        shape=shape,
        center=centre,
        contact_radius=a,
        indentation=float(t[3] * depth_scale),
        baseline=baseline,
        covariance=cov,
        rms=float(np.sqrt(rss / n)) * depth_scale,
        n_points=n,
        converged=bool(sol.success),
        size=None if size is None else float(size),
    )


def jackknife_covariance(
    uv, w, fit: ProfileFit, *, sectors: int = JACKKNIFE_SECTORS
) -> NDArray[np.float64] | None:
    r"""Delete-a-sector jackknife covariance of ``(u0, v0, a, delta)``, or None (too few points).

    The fit's own covariance :math:`s^2(J^TJ)^{-1}` holds when the profile is
    the right one and the residuals are independent. A dent that is not quite
    the closed form (a square punch read as a round one, a rim smoothed by
    the sampling) or noise correlated along the surface (a camera's depth
    steps) leaves residuals that are neither: the parameters then move when a
    part of the dent is left out. The fit is repeated ``sectors`` times, each
    time without the points of one angular sector around the fitted axis, and
    :math:`\tfrac{K-1}{K}\sum_k(\theta_k-\bar\theta)^2` estimates the
    covariance whatever the misfit's form (Efron & Tibshirani, *An
    Introduction to the Bootstrap*, 1993, ch. 11; deleting blocks keeps
    correlated residuals together).
    """
    uv = np.asarray(uv, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    d = uv - fit.center
    sector = (
        np.floor((np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2.0 * np.pi) * sectors).astype(np.int64)
        % sectors
    )
    half = fit.contact_radius * (_HALF_DEPTH_RADIUS[fit.shape])
    thetas = []
    for k in range(sectors):
        keep = sector != k
        if keep.sum() < 10:
            return None
        f = fit_profile(
            uv[keep],
            w[keep],
            fit.shape,
            center=fit.center,
            indentation=fit.indentation,
            half_depth_radius=half,
            size=fit.size,
        )
        if not (f.converged and f.indentation > 0):
            return None
        thetas.append([f.center[0], f.center[1], f.contact_radius, f.indentation])
    t = np.asarray(thetas)
    dev = t - t.mean(axis=0)
    return (sectors - 1) / sectors * (dev.T @ dev)
