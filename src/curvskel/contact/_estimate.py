"""The contact behind one measured deformation: region, area, indentation, indenter, force or modulus."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._fit_window import window_points as _window_points
from ._indenter import STADIUM_PRESSURE, parse_indenter
from ._pressure import PressureMap, closed_form_pressure, deconvolve_pressure
from ._profile import ProfileFit, fit_profile, jackknife_covariance
from ._stadium import fit_stadium
from ._units import METRES_PER_UNIT, metres_per_unit

__all__ = ["ContactEstimate", "estimate_contact", "FIT_WINDOW", "SHAPE_MISFIT", "MIN_FIT_POINTS"]

#: The fit uses the points within this many footprint semi-major axes of the dent's centre
#: (the elastic fall-off decays as 1/r: the far field sets the baseline).
FIT_WINDOW = 2.0
#: A closed form (sphere, flat punch) describes the dent when its systematic misfit (the residual in
#: the dent beyond that of the flat ring around it) is at most this fraction of the indentation; else
#: the indenter is "other". Measured on the benchmark's presses (benchmarks/accuracy/contact.py): 0-0.05 for
#: the right closed form (up to 0.09 in the shallowest frames), 0.13-0.25 for a cube's edge or a
#: cylinder on its side.
SHAPE_MISFIT = 0.08
#: Below this 2 ln likelihood ratio (about 3 sigma) the fit cannot tell a sphere from a flat punch.
SHAPE_EVIDENCE = 9.0
#: The load of an "other" indenter is deconvolved from the fall-off on cells of this many point
#: spacings, with the pressure where the surface moved by at least this fraction of the indentation
#: (a Hertz contact's rim moves by 1/2 of it, a punch's by all of it).
LOAD_SPACINGS = 2.0
LOAD_CANDIDATE_FRACTION = 0.5
#: The noise alone drops about one point of a cloud as another body (``_pressed_surface``); this many
#: within the dent's footprint (a chance of 0.4 % from a Poisson count of mean 1) mean a body hides it.
HIDDEN_POINTS = 5
#: Fewer points than this in the fit window: no contact estimate.
MIN_FIT_POINTS = 30
_KNOWN = set(METRES_PER_UNIT) | {
    "metre",
    "meter",
    "metres",
    "meters",
    "millimetre",
    "millimeter",
    "millimetres",
    "millimeters",
}
#: Uncertainties are reported as one standard deviation.
_SHAPES = ("sphere", "flat_punch")


@dataclass(frozen=True, eq=False)
class ContactEstimate:
    """The contact of one deformation, estimated from the measured surface.

    Lengths are in the cloud's units (``units``), forces in newtons,
    moduli and pressures in pascals; every ``*_error`` is one standard
    deviation from the fit (the measured noise and misfit), None where it
    cannot be known.

    Attributes
    ----------
    deformation : int
        The deformation's id.
    shape : {"sphere", "flat_punch", "other", "edge", "cylinder"}
        The indenter class whose closed form fits the dent best, or "other"
        (an edge, a corner, a finger) when neither fits within ``SHAPE_MISFIT``;
        or the class the user gave (``shape_given``; "edge" and "cylinder" only then).
    size, size_error : float
        Sphere radius :math:`R = a^2/\\delta`, punch radius :math:`a`, or for
        "other", "edge" and "cylinder" the radius of the disc with the contact's area. A radius
        the user gave is reported with error 0.
    indentation, indentation_error : float
        Approach :math:`\\delta > 0` of the indenter into the surface.
    contact_radius, contact_radius_error : float
    contact_area, contact_area_error : float
        :math:`\\pi a^2` of the closed form; for "other" the cells carrying
        pressure in the deconvolution.
    center : (3,) ndarray of float
        The contact's centre on the reference surface.
    misfit : dict of str to float
        Systematic misfit of each closed form, as a fraction of the indentation.
    n_points : int
        Points used.
    force, force_error : float or None
        Newtons: given, or from the modulus.
    modulus, modulus_error : float or None
        Plane-strain :math:`E^*` in Pa: given, or from the force.
    source : {"modulus", "force", None}
        Which of the two was given.
    pressure : PressureMap or None
        The pressure (units of :math:`E^*`; Pa with ``pressure_pa``): the closed form's, or for
        "other" the deconvolved one.
    fit : ProfileFit or None
        The closed form chosen (None for "other").
    units : str
    evidence : float or None
        :math:`2\\ln` of the likelihood ratio of the chosen closed form against the other one
        (:math:`\\Delta RSS / s^2`); below ``SHAPE_EVIDENCE`` the data cannot tell a sphere from
        a punch, and the area's and force's errors are widened to cover both.
    hidden : bool
        Another body (the tool in view) hides the dent's middle: the fit used the visible
        fall-off (the load from it holds), the indentation is what is seen of it (a lower bound,
        no error) and the area's error is the area itself. With a sphere or a punch given, that
        closed form is fitted to the visible points instead (its errors the fit's).
    load_spread : float
        Half the difference of the two closed forms' compliance loads (m²) when the evidence
        is weak, else 0: added to :attr:`compliance_load_error`.
    shape_given : bool
        The indenter's class (and size, when ``fit.size`` is set) was given
        (``with_contact(indenter=...)``), not inferred: only that model was fitted.
    """

    deformation: int
    shape: str
    size: float
    size_error: float | None
    indentation: float
    indentation_error: float | None
    contact_radius: float
    contact_radius_error: float | None
    contact_area: float
    contact_area_error: float | None
    center: NDArray[np.float64]
    misfit: dict
    n_points: int
    units: str
    force: float | None = None
    force_error: float | None = None
    modulus: float | None = None
    modulus_error: float | None = None
    source: str | None = None
    pressure: PressureMap | None = None
    fit: ProfileFit | None = None
    evidence: float | None = None
    load_spread: float = 0.0
    hidden: bool = False
    shape_given: bool = False

    @property
    def compliance_load(self) -> float:
        """Force per unit :math:`E^*` (m²): :math:`\\tfrac43 a\\delta` (Hertz), :math:`2a\\delta` (punch), or the
        deconvolved load; force = modulus x this."""
        m = metres_per_unit(self.units)
        if self.shape == "sphere":
            return 4.0 / 3.0 * self.contact_radius * self.indentation * m * m
        if self.shape == "flat_punch":
            return 2.0 * self.contact_radius * self.indentation * m * m
        return 0.0 if self.pressure is None else self.pressure.load * m * m

    @property
    def compliance_load_error(self) -> float | None:
        """One standard deviation of :attr:`compliance_load` (closed forms; None for "other")."""
        if self.fit is None:
            return None
        c = self.fit.covariance[2:, 2:]
        g = np.array([self.indentation, self.contact_radius])  # d(a delta)/d(a, delta)
        rel = float(np.sqrt(max(g @ c @ g, 0.0))) / (self.contact_radius * self.indentation)
        return float(np.hypot(rel * self.compliance_load, self.load_spread))

    def pressure_pa(self) -> NDArray[np.float64] | None:
        """The pressure map in Pa (needs the modulus)."""
        if self.pressure is None or self.modulus is None:
            return None
        return self.pressure.pressure * self.modulus

    def with_force_or_modulus(self, *, modulus=None, force=None) -> ContactEstimate:
        """The estimate completed by a modulus (its force) or a force (its modulus)."""
        load, load_err = self.compliance_load, self.compliance_load_error
        rel = (load_err / load) if load_err is not None and load > 0 else None
        if modulus is not None:
            f = modulus * load
            return replace(
                self,
                modulus=float(modulus),
                modulus_error=None,
                force=float(f),
                force_error=None if rel is None else float(rel * f),
                source="modulus",
            )
        if force is not None:
            if load <= 0:
                return replace(self, force=float(force), source="force")
            e = force / load
            return replace(
                self,
                force=float(force),
                force_error=None,
                modulus=float(e),
                modulus_error=None if rel is None else float(rel * e),
                source="force",
            )
        return self

    def to_dict(self) -> dict:
        """The ``contact`` block of a deformation in ``analysis.json``."""
        u = self.units

        def q(value, error, unit):
            return {"value": value, "error": error, "unit": unit}

        out = {
            "area": q(self.contact_area, self.contact_area_error, f"{u}^2"),
            "indentation": q(self.indentation, self.indentation_error, u),
            "contact_radius": q(self.contact_radius, self.contact_radius_error, u),
            "indenter": {
                "shape": self.shape,
                "size": q(self.size, self.size_error, u),
                "size_is": {"sphere": "sphere radius", "flat_punch": "punch radius"}.get(
                    self.shape, "radius of the disc of the contact's area"
                ),
                "shape_is": "given" if self.shape_given else "inferred",
                "size_given": self.fit is not None and self.fit.size is not None,
            },
            "center": {"value": self.center.tolist(), "unit": u},
            "misfit": self.misfit,
            "shape_evidence": self.evidence,
            "n_points": self.n_points,
            "force": q(self.force, self.force_error, "N"),
            "modulus": q(self.modulus, self.modulus_error, "Pa"),
            "given": self.source,
            "hidden_by_another_body": self.hidden,
            "model": "rigid frictionless indenter on an elastic half-space, small strain",
        }
        if self.pressure is not None:
            p = self.pressure
            out["pressure"] = {
                "grid_spacing": p.spacing,
                "unit": u,
                "load_per_modulus": p.load,
                "peak": None if self.modulus is None else float(p.pressure.max() * self.modulus),
                "peak_unit": "Pa",
                "residual_rms": p.residual_rms,
                **_cropped(p),
            }
        return out

    def summary(self) -> dict:
        """Flat, JSON-ready: the ``sequence.csv`` columns (cloud units) and, under ``fit``, the lengths in
        metres the stiffness fit over a sequence needs (None in unknown units)."""
        out = self.row()
        if self.units.strip().lower() in _KNOWN:
            m = metres_per_unit(self.units)
            out["fit"] = {
                "shape": self.shape,
                "indentation_m": self.indentation * m,
                "contact_radius_m": self.contact_radius * m,
                "size_m": self.size * m,
                "size_error_m": None if self.size_error is None else self.size_error * m,
                "load_per_modulus": self.compliance_load,
            }
        else:
            out["fit"] = None
        return out

    def row(self) -> dict:
        """Flat columns for ``sequence.csv``."""
        return {
            "contact_shape": self.shape,
            "contact_area": self.contact_area,
            "contact_area_error": self.contact_area_error,
            "indentation": self.indentation,
            "indentation_error": self.indentation_error,
            "indenter_size": self.size,
            "indenter_size_error": self.size_error,
            "force": self.force,
            "force_error": self.force_error,
            "modulus": self.modulus,
            "modulus_error": self.modulus_error,
        }


def _cropped(p: PressureMap, margin: int = 2) -> dict:
    """The map's cells under pressure and a margin: ``origin`` (u, v of its cell [0, 0] on the
    reference plane) and ``per_modulus`` rows (pressure / E*, 4 significant digits)."""
    rows, cols = np.nonzero(p.pressure > 0)
    if rows.size == 0:
        return {"origin": None, "per_modulus": []}
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, p.pressure.shape[0])
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, p.pressure.shape[1])
    crop = p.pressure[r0:r1, c0:c1]
    return {
        "origin": [float(p.origin[0] + c0 * p.spacing), float(p.origin[1] + r0 * p.spacing)],
        "per_modulus": [[float(f"{v:.4g}") for v in row] for row in crop],
    }


def _edge_length(mask) -> int:
    """Cell edges between ``mask`` and the rest (the perimeter in cells)."""
    m = np.pad(np.asarray(mask, dtype=bool), 1)
    return int(np.count_nonzero(m[1:] != m[:-1]) + np.count_nonzero(m[:, 1:] != m[:, :-1]))


def _misfit(fit: ProfileFit, uv, w, window: float) -> float:
    """Systematic misfit of a fit as a fraction of its indentation: the residual in the dent beyond the
    residual on the outer ring of the window (the noise, measured on the same points)."""
    if not fit.indentation > 0:
        return float("inf")
    model = fit.predict(uv)
    base = fit.baseline[0] + fit.baseline[1] * uv[:, 0] + fit.baseline[2] * uv[:, 1]
    res2 = (w - model) ** 2
    inner = (model - base) >= 0.25 * fit.indentation
    outer = np.linalg.norm(uv - fit.center, axis=1) >= 0.8 * window
    if inner.sum() < 3 or outer.sum() < 3:
        return float("inf")
    return float(np.sqrt(max(res2[inner].mean() - res2[outer].mean(), 0.0)) / fit.indentation)


def _model_covariance(fit: ProfileFit, uv, w, misfit: float) -> NDArray[np.float64]:
    r"""The covariance of ``(u0, v0, a, delta)`` with the model's own error in it.

    The fit's covariance is the noise's alone. Two terms add what the closed form
    does not describe: the delete-a-sector jackknife
    (:func:`~curvskel.contact._profile.jackknife_covariance`), whose variances replace the
    fit's where larger (correlations from the jackknife), and the systematic misfit
    :math:`m` (the residual in the dent beyond the noise, a fraction of the indentation):
    a profile off by :math:`m\delta` at the rim, where :math:`|\partial w/\partial a|
    \approx \delta/a` (Hertz: exactly, at :math:`r = a`), moves the rim by about
    :math:`m a` and the indentation by :math:`m\delta`; both are added in quadrature. With the
    size given the rim is tied to the indentation (:math:`a = \sqrt{R\delta}`, or the punch's
    radius), and the misfit moves it only through :math:`\delta`.
    """
    cov = np.array(fit.covariance, dtype=np.float64)
    jack = jackknife_covariance(uv, w, fit)
    if jack is not None and np.all(np.isfinite(jack)):
        sd = np.sqrt(np.maximum(np.diag(jack), 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = np.where(np.outer(sd, sd) > 0, jack / np.outer(sd, sd), np.eye(4))
        sd = np.sqrt(np.maximum(np.diag(cov), np.diag(jack)))
        cov = corr * np.outer(sd, sd)
    m = misfit if np.isfinite(misfit) else 0.0
    if fit.size is None:
        cov[2, 2] += (m * fit.contact_radius) ** 2
        cov[3, 3] += (m * fit.indentation) ** 2
        return cov
    # a known size: the rim follows the indentation (a = sqrt(R delta)), or is the punch's
    da = 0.5 * fit.contact_radius / fit.indentation if fit.shape == "sphere" else 0.0
    tie = np.array([0.0, 0.0, da, 1.0])
    return cov + np.outer(tie, tie) * (m * fit.indentation) ** 2


def estimate_contact(
    analysis, deformation, *, modulus=None, force=None, indenter=None
) -> ContactEstimate | None:
    """The contact of one deformation of an :class:`~curvskel.Analysis` (None: too few points, or
    the closed form given does not fit).

    Parameters
    ----------
    analysis : Analysis
    deformation : Deformation
        One of ``analysis.deformations``.
    modulus : float, optional
        Plane-strain modulus :math:`E^*` (Pa): the force follows.
    force : float, optional
        The force (N) pressing this contact: the modulus follows.
    indenter : str or Indenter, optional
        The indenter's shape when it is known (:func:`~curvskel.contact.parse_indenter`):
        ``"sphere"``, ``"sphere:0.02"`` (radius in metres, or ``"sphere:20mm"``),
        ``"flat_punch"``, ``"flat_punch:0.01"``, ``"edge"``, ``"cylinder"`` or ``"other"``. Only
        that model is fitted, a known radius is not a parameter, and the estimate's
        ``shape_given`` is True.

    Returns
    -------
    ContactEstimate or None

    Raises
    ------
    ValueError
        An ``indenter`` in none of the accepted forms, or a known radius for a cloud in unknown
        units.

    Notes
    -----
    The displacement into the surface :math:`w` (the deformation's sign
    times its height over the local reference, or the displacement from a
    reference scan) is fitted around the dent, within ``FIT_WINDOW``
    footprint semi-axes, by the Hertz and flat-punch profiles
    (:mod:`curvskel.contact._profile`); the one with the smaller residual is
    kept if its misfit beyond the noise is within ``SHAPE_MISFIT`` of the
    indentation. Its contact radius :math:`a` and indentation
    :math:`\\delta` give the area :math:`\\pi a^2`, the sphere radius
    :math:`a^2/\\delta` and the force :math:`\\tfrac43E^*a\\delta`
    (:math:`=\\tfrac43E^*R^{1/2}\\delta^{3/2}`) or :math:`2E^*a\\delta`. The
    pressure is deconvolved (:mod:`curvskel.contact._pressure`); for an
    indenter of another shape it gives the contact area (the cells under
    pressure) and the force (:math:`E^*` times its load).
    """
    units = analysis.cloud.units
    spec = parse_indenter(indenter)
    size_known = None
    if spec is not None and spec.size is not None:
        size_known = spec.size_in(units)
    d = deformation.description
    cand, uv, w, ruv, rw, other_uv = _window_points(analysis, deformation)
    fin = np.isfinite(w)
    uv, w, cand = uv[fin], w[fin], cand[fin]
    rf = np.isfinite(rw)
    ruv, rw = ruv[rf], rw[rf]
    if rw.size < 3:
        return None
    # start: the centroid of the deepest part, its depth, the radius of its half-depth area
    depth0 = float(np.percentile(rw, 98))
    if not depth0 > 0:
        return None
    deep = rw >= 0.5 * depth0
    centre0 = ruv[deep].mean(axis=0)
    area_per_point = d.area / max(deformation.region.indices.size, 1)
    half_radius = float(np.sqrt(max(deep.sum(), 1) * area_per_point / np.pi))
    window = FIT_WINDOW * max(float(d.axes[0]), half_radius)
    near = np.linalg.norm(uv - centre0, axis=1) <= window
    if near.sum() < MIN_FIT_POINTS:
        return None
    fuv, fw = uv[near], w[near]
    noise = float(deformation.region.noise) if np.isfinite(deformation.region.noise) else 0.0
    shapes = _SHAPES if spec is None else tuple(s for s in _SHAPES if s == spec.shape)
    fits = {
        s: fit_profile(
            fuv,
            fw,
            s,
            center=centre0,
            indentation=depth0,
            half_depth_radius=half_radius,
            size=size_known,
        )
        for s in shapes
    }
    misfit = {s: _misfit(f, fuv, fw, window) for s, f in fits.items()}
    # a tool in front of the contact: the dent's middle is not seen, only its fall-off
    hidden = (
        int(np.count_nonzero(np.linalg.norm(other_uv - centre0, axis=1) <= float(d.axes[0])))
        >= HIDDEN_POINTS
    )
    runner: ProfileFit | None = None
    evidence: float | None = None
    if spec is None:
        best = min(_SHAPES, key=lambda s: fits[s].rms)
        fit = fits[best]
        good = fit.converged and fit.indentation > 0 and misfit[best] <= SHAPE_MISFIT and not hidden
        runner = fits["flat_punch" if best == "sphere" else "sphere"]
        evidence = float(fit.n_points * (runner.rms**2 - fit.rms**2) / max(fit.rms**2, 1e-300))
    elif shapes:  # the closed form given: kept whatever its misfit (which widens its errors)
        best, fit = shapes[0], fits[shapes[0]]
        good = fit.converged and fit.indentation > 0
        if not good:
            return None
    else:
        good = False
    spacing = float(np.sqrt(area_per_point))
    at: dict[str, Any] = {
        "center": fit.center if good else centre0,
        "window": window,
        "indentation": fit.indentation if good else depth0,
    }
    plane = deformation.region.plane
    a_err: float | None
    if good:
        fit = replace(fit, covariance=_model_covariance(fit, fuv, fw, misfit[best]))
        a, delta = fit.contact_radius, fit.indentation
        # the closed form's own pressure: its force is the fit's, and no deconvolution noise
        pressure = closed_form_pressure(best, fit.center, a, delta, window=window, spacing=spacing)
        cov = fit.covariance
        a_err, d_err = fit.radius_error, fit.indentation_error
        area, area_err = np.pi * a * a, 2.0 * np.pi * a * a_err
        if size_known is not None:  # given, not measured
            size, size_err = size_known, 0.0
        elif best == "sphere":
            size = a * a / delta
            g = np.array([2.0 * a / delta, -a * a / delta**2])
            size_err = float(np.sqrt(max(g @ cov[2:, 2:] @ g, 0.0)))
        else:
            size, size_err = a, a_err
        centre = plane.origin + fit.center @ plane.axes
        spread = 0.0
        if (
            evidence is not None and runner is not None and evidence < SHAPE_EVIDENCE
        ) and runner.indentation > 0:  # a sphere or a punch: cover both
            area_err = float(np.hypot(area_err, abs(area - np.pi * runner.contact_radius**2) / 2.0))
            m2 = metres_per_unit(units) ** 2 if units.strip().lower() in _KNOWN else 1.0
            k = {"sphere": 4.0 / 3.0, "flat_punch": 2.0}
            spread = (
                abs(
                    k[best] * a * delta
                    - k[runner.shape] * runner.contact_radius * runner.indentation
                )
                * m2
                / 2.0
            )
        est = ContactEstimate(
            deformation.id,
            best,
            float(size),
            size_err,
            float(delta),
            d_err,
            float(a),
            a_err,
            float(area),
            float(area_err),
            centre,
            misfit,
            int(near.sum()),
            units,
            pressure=pressure,
            fit=fit,
            evidence=evidence,
            load_spread=spread,
            hidden=hidden,
            shape_given=spec is not None,
        )
    else:
        # a stadium of smooth-edged pressure through the half-space: area, load and indentation together
        # (not when a tool hides the middle: its shape there is not seen, the fall-off alone sets the load)
        stadium = (
            None
            if hidden
            else fit_stadium(
                fuv,
                fw,
                center=centre0,
                window=window,
                indentation=at["indentation"],
                spacing=spacing,
                pressure="free" if spec is None else STADIUM_PRESSURE[spec.shape],
            )
        )
        if stadium is not None:
            pressure, area, area_err, delta = (
                stadium.pressure,
                stadium.area,
                stadium.area_error,
                stadium.indentation,
            )
            centre = plane.origin + stadium.center @ plane.axes
        else:  # hidden, or too few cells at half the depth for a stadium: the free deconvolution
            pressure = deconvolve_pressure(
                fuv, fw, spacing=spacing, fall_off_only=hidden, hidden=hidden, **at
            )
            area = pressure.contact_area
            # the load from the fall-off alone, on coarser cells: what the noise inside the contact and the
            # positivity bias it brings do not touch (the far field sets the load)
            load = deconvolve_pressure(
                fuv,
                fw,
                spacing=LOAD_SPACINGS * spacing,
                fall_off_only=True,
                candidate_fraction=LOAD_CANDIDATE_FRACTION,
                hidden=hidden,
                **at,
            ).load
            pressure = replace(pressure, load=load)
            # the contact's edge is known to half a cell: its perimeter times half a cell
            area_err = _edge_length(pressure.contact) * pressure.spacing**2 / 2.0
            # the indentation: the deepest displacement of the surface, net of the fitted baseline
            delta = float(
                np.percentile(fw, 99.5)
                - np.median(fw[np.linalg.norm(fuv - centre0, axis=1) > 0.9 * window])
            )
            centre = plane.origin + centre0 @ plane.axes
        a = float(np.sqrt(area / np.pi))
        a_err = area_err / (2.0 * np.pi * a) if a > 0 else None
        if (
            hidden
        ):  # the contact itself is not seen: its area is not measured, its depth is a lower bound
            area_err = max(area_err, area)
            a_err = area_err / (2.0 * np.pi * a) if a > 0 else None
        est = ContactEstimate(
            deformation.id,
            "other" if spec is None else spec.shape,
            a,
            a_err,
            delta,
            noise if noise > 0 and not hidden else None,
            a,
            a_err,
            float(area),
            float(area_err),
            centre,
            misfit,
            int(near.sum()),
            units,
            pressure=pressure,
            hidden=hidden,
            shape_given=spec is not None,
        )
    if modulus is not None or force is not None:
        metres_per_unit(units)  # forces need lengths in metres
        est = est.with_force_or_modulus(modulus=modulus, force=force)
    return est
