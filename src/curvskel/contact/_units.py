"""Lengths in metres and the elastic constants: what turns a cloud's units into newtons and pascals."""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["METRES_PER_UNIT", "metres_per_unit", "plane_strain_modulus"]

#: Length units a cloud may be in, and their size in metres.
METRES_PER_UNIT = {
    "m": 1.0,
    "cm": 1e-2,
    "mm": 1e-3,
    "um": 1e-6,
    "µm": 1e-6,
    "micron": 1e-6,
    "in": 0.0254,
    "inch": 0.0254,
    "ft": 0.3048,
    "km": 1e3,
}


def metres_per_unit(units: str) -> float:
    """The size of one ``units`` in metres, or a ValueError that says how to fix it."""
    key = str(units).strip().lower()
    if key in ("metre", "meter", "metres", "meters"):
        key = "m"
    if key in ("millimetre", "millimeter", "millimetres", "millimeters"):
        key = "mm"
    if key not in METRES_PER_UNIT:
        raise ValueError(
            f"forces and moduli need lengths in metres, and the cloud's units {units!r} are not "
            f"known; read the cloud with units= one of {', '.join(sorted(METRES_PER_UNIT))}"
        )
    return METRES_PER_UNIT[key]


def _check_number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):  # type: ignore[call-overload]  # numpy's stubs list no numbers.Real
        raise ValueError(f"`{name}` must be a finite number; got {value!r}")
    return float(value)


def plane_strain_modulus(modulus=None, youngs=None, poisson=None) -> float | None:
    """The plane-strain modulus :math:`E^* = E/(1-\\nu^2)` (Pa) from either form, or None.

    Parameters
    ----------
    modulus : float, optional
        :math:`E^*` itself, in Pa (the simulator's ``modulus``).
    youngs, poisson : float, optional
        Young's modulus :math:`E` (Pa) and Poisson's ratio :math:`\\nu`, both
        or neither.

    Returns
    -------
    float or None
        None when nothing is given.

    Raises
    ------
    ValueError
        A modulus that is not > 0, a Poisson ratio outside (-1, 0.5], one of
        ``youngs`` and ``poisson`` without the other, or both forms.

    Notes
    -----
    A rigid indenter on an elastic half-space feels only the combination
    :math:`E^* = E/(1-\\nu^2)` (Johnson, *Contact Mechanics*, Eq. (4.22) with a
    rigid body). The incompressible limit :math:`\\nu = 0.5` of a rubber is
    accepted (:math:`E^* = 4E/3`); :math:`\\nu \\le -1` or :math:`> 0.5` is not an
    elastic solid.

    Examples
    --------
    >>> round(plane_strain_modulus(youngs=1.0e6, poisson=0.5) / 1e6, 4)
    1.3333
    """
    if modulus is not None and (youngs is not None or poisson is not None):
        raise ValueError(
            "give either `modulus` (the plane-strain E*) or `youngs` and `poisson`, not both"
        )
    if modulus is not None:
        m = _check_number(modulus, "modulus")
        if m <= 0:
            raise ValueError(f"`modulus` (E*, Pa) must be > 0; got {m!r}")
        return m
    if youngs is None and poisson is None:
        return None
    if youngs is None or poisson is None:
        missing = "poisson" if poisson is None else "youngs"
        raise ValueError(f"`youngs` and `poisson` go together; `{missing}` is missing")
    e = _check_number(youngs, "youngs")
    nu = _check_number(poisson, "poisson")
    if e <= 0:
        raise ValueError(f"`youngs` (E, Pa) must be > 0; got {e!r}")
    if not -1.0 < nu <= 0.5:
        raise ValueError(f"`poisson` must lie in (-1, 0.5] for a stable elastic solid; got {nu!r}")
    return e / (1.0 - nu * nu)
