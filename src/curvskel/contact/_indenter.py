"""The indenter's shape when the user knows it (``indenter="sphere:0.02"``): only that model is fitted.

A robot's engineer knows the tool on the gripper. Inferred from the dent, the shape class is the
weakest part of the estimate where the dent is shallow (a sphere pressed 2 mm read as a punch,
a cube's face as a sphere; ``benchmarks/accuracy/contact.md``), and for an edge the data cannot
tell its peaked pressure from a round one (``docs/user/contact.md``). Given, the class fixes the
model and a known size fixes that parameter.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ._units import METRES_PER_UNIT, metres_per_unit

__all__ = ["Indenter", "parse_indenter", "INDENTERS", "STADIUM_PRESSURE"]

#: The classes a user can name, and what a size after the colon is (None: no size accepted).
INDENTERS = {
    "sphere": "sphere radius",
    "flat_punch": "punch radius",
    "edge": None,
    "cylinder": None,
    "other": None,
}
#: The pressure of the stadium fit (:mod:`curvskel.contact._stadium`) each class without a closed
#: form gets: an edge's (a wedge's, peaked), a cylinder lying on the surface's (round across, Hertz's
#: line contact), or either and both (the shape not known).
STADIUM_PRESSURE = {"edge": "wedge", "cylinder": "round", "other": "free"}
_FORMS = (
    "'sphere', 'sphere:RADIUS', 'flat_punch', 'flat_punch:RADIUS', 'edge', 'cylinder' or 'other' "
    "(RADIUS in metres, or with a unit: 'sphere:20mm')"
)
_SIZE = re.compile(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Zµ]*)\s*")


@dataclass(frozen=True)
class Indenter:
    """An indenter the user named.

    Attributes
    ----------
    shape : {"sphere", "flat_punch", "edge", "cylinder", "other"}
    size : float or None
        The sphere's or the punch's radius in metres, when known.
    """

    shape: str
    size: float | None = None

    def __str__(self) -> str:
        return self.shape if self.size is None else f"{self.shape}:{self.size:g}"

    def size_in(self, units: str) -> float | None:
        """The size in the cloud's ``units`` (None when not known)."""
        if self.size is None:
            return None
        try:
            return self.size / metres_per_unit(units)
        except ValueError:
            raise ValueError(
                f"the indenter's {INDENTERS[self.shape]} is given in metres, and the cloud's units "
                f"{units!r} are not known; read the cloud with units= one of "
                f"{', '.join(sorted(METRES_PER_UNIT))}, or give the indenter without its size"
            ) from None

    def describe(self) -> dict:
        return {"shape": self.shape, "size_m": self.size, "given": True}


def parse_indenter(value) -> Indenter | None:
    """The :class:`Indenter` named by ``value`` (None for None), or a ValueError naming the forms.

    Parameters
    ----------
    value : str, Indenter or None
        ``"sphere"``, ``"sphere:0.02"`` (the radius in metres), ``"sphere:20mm"`` (any unit of
        :data:`~curvskel.contact.METRES_PER_UNIT`), ``"flat_punch"``, ``"flat_punch:0.01"``,
        ``"edge"``, ``"cylinder"`` (one lying on the surface) or ``"other"`` (no closed form: the
        stadium fit with its pressure's shape free).

    Examples
    --------
    >>> parse_indenter("sphere:20mm")
    Indenter(shape='sphere', size=0.02)
    """
    if value is None or isinstance(value, Indenter):
        return value
    if not isinstance(value, str):
        raise ValueError(f"`indenter` must be one of {_FORMS}; got {value!r}")
    name, colon, size = value.strip().lower().partition(":")
    name = name.strip().replace("-", "_").replace(" ", "_")
    if name not in INDENTERS:
        raise ValueError(f"`indenter` must be one of {_FORMS}; got {value!r}")
    if not colon:
        return Indenter(name)
    if INDENTERS[name] is None:
        raise ValueError(
            f"`indenter` {name!r} takes no size; must be one of {_FORMS}; got {value!r}"
        )
    m = _SIZE.fullmatch(size)
    unit = m.group(2) if m else ""
    if m is None or (unit and unit not in METRES_PER_UNIT):
        raise ValueError(f"`indenter` must be one of {_FORMS}; got {value!r}")
    metres = float(m.group(1)) * (METRES_PER_UNIT[unit] if unit else 1.0)
    if not (np.isfinite(metres) and metres > 0):
        raise ValueError(f"the {INDENTERS[name]} in `indenter` must be > 0; got {value!r}")
    return Indenter(name, metres)
