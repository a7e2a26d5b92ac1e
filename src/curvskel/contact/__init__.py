"""Contact mechanics read back from a measured deformation: contact area, indentation, indenter,
force or stiffness (issue 33).

After :func:`~curvskel.analyze` has found a dent, the displacement of the
surface around it is what a rigid indenter pressed into an elastic
half-space leaves: :func:`estimate_contact` fits Hertz's sphere and
Boussinesq's flat punch to it (closed forms), and deconvolves the pressure
with the half-space influence coefficients of the simulator (non-negative
least squares) for an indenter of any other shape. With the plane-strain
modulus :math:`E^*` it gives the force and the pressure in pascals; with the
force, :math:`E^*`; over a sequence with a force per frame,
:func:`fit_stiffness` fits the force-indentation law and :math:`E^*` with its
confidence interval.

Limits: an elastic half-space (a thin sheet on a hard table is stiffer than
this says), frictionless contact, small strain (indentation small against
the indenter's size); see the README's "Contact mechanics".

estimate_contact
    The :class:`ContactEstimate` of one deformation.
with_contact
    An :class:`~curvskel.Analysis` whose deformations carry their contact
    (the ``contact`` block of ``analysis.json``).
plane_strain_modulus
    :math:`E^* = E/(1-\\nu^2)`, checked.
parse_indenter, Indenter
    The indenter's shape (and size) when the user knows it: only that model is fitted.
read_forces, ForceRecord, fit_stiffness, StiffnessFit
    Forces per frame and the stiffness over a sequence.
deconvolve_pressure, PressureMap, fit_profile, ProfileFit
    The two estimators.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

from ..errors import CurvskelWarning
from ._estimate import FIT_WINDOW, SHAPE_MISFIT, ContactEstimate, estimate_contact
from ._indenter import Indenter, parse_indenter
from ._pressure import PressureMap, deconvolve_pressure
from ._profile import ProfileFit, fit_profile
from ._stiffness import ForceFileError, ForceRecord, StiffnessFit, fit_stiffness, read_forces
from ._units import metres_per_unit, plane_strain_modulus

__all__ = [
    "ContactEstimate",
    "ContactModel",
    "estimate_contact",
    "with_contact",
    "plane_strain_modulus",
    "Indenter",
    "parse_indenter",
    "metres_per_unit",
    "ForceRecord",
    "ForceFileError",
    "read_forces",
    "StiffnessFit",
    "fit_stiffness",
    "PressureMap",
    "deconvolve_pressure",
    "ProfileFit",
    "fit_profile",
]


@dataclass(frozen=True)
class ContactModel:
    """What a run knows of the mechanics: the modulus, or the forces per frame (or neither), and the
    indenter's shape when it is known.

    Attributes
    ----------
    modulus : float or None
        Plane-strain :math:`E^*` (Pa).
    forces : ForceRecord or None
    indenter : Indenter or None
        The indenter's class and size (a string such as ``"sphere:0.02"`` is parsed by
        :func:`parse_indenter`); None: inferred from each dent.
    """

    modulus: float | None = None
    forces: ForceRecord | None = None
    indenter: Indenter | None = None

    def __post_init__(self):
        object.__setattr__(self, "indenter", parse_indenter(self.indenter))
        if self.modulus is not None:
            object.__setattr__(self, "modulus", plane_strain_modulus(modulus=self.modulus))
        if self.modulus is not None and self.forces is not None:
            raise ValueError(
                "give the modulus (the force follows) or the forces (the modulus follows), not both"
            )

    def describe(self) -> dict:
        return {
            "modulus": self.modulus,
            "forces": None if self.forces is None else self.forces.describe(),
            "indenter": None if self.indenter is None else self.indenter.describe(),
            "fit_window": FIT_WINDOW,
            "shape_misfit": SHAPE_MISFIT,
        }


def with_contact(analysis, *, modulus=None, youngs=None, poisson=None, force=None, indenter=None):
    """The analysis with each deformation's contact estimated (``Deformation.contact``).

    Parameters
    ----------
    analysis : Analysis
    modulus : float, optional
        Plane-strain modulus :math:`E^*` (Pa); or ``youngs`` and ``poisson``.
    youngs, poisson : float, optional
        Young's modulus (Pa) and Poisson's ratio: :math:`E^* = E/(1-\\nu^2)`.
    force : float, optional
        The force (N) pressing the surface: given to the deformation with
        the largest contact (a warning when there are several).
    indenter : str or Indenter, optional
        The indenter's shape when it is known, instead of inferring it from each dent:
        ``"sphere"``, ``"sphere:RADIUS"``, ``"flat_punch"``, ``"flat_punch:RADIUS"``, ``"edge"``,
        ``"cylinder"`` (lying on the surface) or ``"other"`` (:func:`parse_indenter`). RADIUS is in
        metres, or with a unit (``"sphere:20mm"``), whatever the cloud's units. Only that model is
        fitted; a known radius is not fitted, and the errors shrink by what its fit cost.

    Returns
    -------
    Analysis
        A new analysis (the input is not modified); ``parameters["contact"]``
        records the model (``indenter``: the shape given, or None when inferred).

    Raises
    ------
    ValueError
        For a modulus <= 0, a Poisson ratio outside (-1, 0.5], a force that is
        not a finite number >= 0, lengths in unknown units, or an ``indenter`` in none of the
        accepted forms.

    Examples
    --------
    >>> import numpy as np, curvskel
    >>> from curvskel.simulate import hertz_displacement
    >>> g = np.linspace(-0.06, 0.06, 121)
    >>> x, y = np.meshgrid(g, g)
    >>> z = -hertz_displacement(np.hypot(x, y), 0.02, 0.004)
    >>> res = with_contact(curvskel.analyze(np.dstack([x, y, z])), modulus=1e6)
    >>> c = res.deformations[0].contact
    >>> c.shape, round(c.size / 0.02, 2), round(c.force / 47.7, 2)  # Hertz: R = 2 cm, 4/3 E* R^0.5 d^1.5 = 47.7 N
    ('sphere', 1.0, 1.0)
    """
    e_star = plane_strain_modulus(modulus, youngs, poisson)
    spec = parse_indenter(indenter)
    if force is not None:
        if (
            isinstance(force, bool)
            or not isinstance(force, (int, float))
            or not force == force
            or force < 0
            or force == float("inf")
        ):
            raise ValueError(f"`force` must be a finite number of newtons >= 0; got {force!r}")
        if e_star is not None:
            raise ValueError(
                "give the modulus (the force follows) or the force (the modulus follows), not both"
            )
    estimates = [
        estimate_contact(analysis, d, modulus=e_star, indenter=spec) for d in analysis.deformations
    ]
    if force is not None:
        found = [i for i, e in enumerate(estimates) if e is not None]
        if len(found) > 1:
            warnings.warn(
                f"{len(found)} contacts share the one force given: it is given to the largest",
                CurvskelWarning,
                stacklevel=2,
            )
        if found:
            big = max(found, key=lambda i: estimates[i].compliance_load)
            estimates[big] = estimates[big].with_force_or_modulus(force=float(force))
    defs = [replace(d, contact=e) for d, e in zip(analysis.deformations, estimates, strict=True)]
    params = dict(analysis.parameters)
    params["contact"] = {
        "modulus": e_star,
        "force": force,
        "indenter": None if spec is None else spec.describe(),
        "fit_window": FIT_WINDOW,
        "shape_misfit": SHAPE_MISFIT,
    }
    return replace(analysis, deformations=defs, parameters=params)
