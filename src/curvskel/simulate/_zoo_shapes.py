"""The robustness zoo's vocabulary: deformation shapes and the :class:`ZooSpec` of a scene
(its constants, documented in :mod:`curvskel.simulate._zoo`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

AXES = ("sampling", "shape", "scale", "base", "units", "noise-only")
BASES = ("flat", "cylinder", "sphere", "wavy")
SAMPLINGS = ("poisson", "grid", "jittered", "uniform", "scan-lines", "gradient")
LAYOUTS = ("random", "pair", "border")

#: The truth footprint, as curvskel documents it: where a deformation's own
#: displacement is at least this fraction of its depth ...
FOOTPRINT_FRACTION = 0.1
#: ... and at least this many noise deviations.
FOOTPRINT_SIGMAS = 2.0
#: A deformation's reach: the radius beyond which it displaces the surface by
#: less than this fraction of its depth. Random positions keep the reach (not
#: only the footprint) inside the sheet and apart from the other deformations
#: and the holes, so no tail is cut where the scene does not say so.
REACH_FRACTION = 0.01
#: Extra clearance, in mean spacings, between a reach and the sheet's border.
MARGIN_SPACINGS = 2.0
_MAX_TRIES = 10_000

#: PASS criteria of :func:`score`.
PASS_IOU = 0.85
PASS_DEPTH_ERROR = 0.05
#: A found deformation overlapping every true one less than this is a false
#: positive; pairs at least this are candidates for the greedy matching.
MATCH_IOU = 0.1

#: Scan lines: along-line jitter (fraction of the point step), across-line
#: jitter (fraction of the step, standard deviation) and the spread of each
#: line's position (fraction of the line gap): a line profiler is regular
#: along its line, the lines a little less so.
_LINE_ALONG_JITTER = 0.1
_LINE_ACROSS_JITTER = 0.1
_LINE_WOBBLE = 0.05


# -- deformation shapes ------------------------------------------------------------------------


@dataclass(frozen=True)
class Gaussian:
    """A Gaussian dent (``depth < 0``) or bulge, round or elongated.

    Attributes
    ----------
    depth : float
        Signed displacement at the centre (m).
    sigma : float
        Standard deviation along the major axis (m).
    sigma_minor : float or None
        Standard deviation across it; ``None`` for a round one.
    angle : float
        Major axis from the u axis, degrees.
    center : (float, float) or None
        Position in the parameter domain; ``None``: drawn by the layout.
    """

    depth: float
    sigma: float
    sigma_minor: float | None = None
    angle: float = 0.0
    center: tuple[float, float] | None = None

    def own(self, du, dv) -> NDArray[np.float64]:
        """Displacement at offsets ``(du, dv)`` from the centre."""
        a = math.radians(self.angle)
        p = du * math.cos(a) + dv * math.sin(a)
        q = -du * math.sin(a) + dv * math.cos(a)
        s2 = self.sigma if self.sigma_minor is None else self.sigma_minor
        return self.depth * np.exp(-0.5 * ((p / self.sigma) ** 2 + (q / s2) ** 2))

    @property
    def reach(self) -> float:
        return self.sigma * math.sqrt(2.0 * math.log(1.0 / REACH_FRACTION))


@dataclass(frozen=True)
class Compact:
    """A smooth dent of compact support, ``depth * cos^2(pi r / (2 radius))`` for ``r < radius``.

    Attributes
    ----------
    depth, radius : float
        Signed depth at the centre and support radius (m).
    center : (float, float) or None
    """

    depth: float
    radius: float
    center: tuple[float, float] | None = None

    def own(self, du, dv) -> NDArray[np.float64]:
        t = np.hypot(du, dv) / self.radius
        return np.where(t < 1.0, self.depth * np.cos(0.5 * np.pi * np.minimum(t, 1.0)) ** 2, 0.0)

    @property
    def reach(self) -> float:
        return self.radius


@dataclass(frozen=True)
class Cap:
    """The cap of a sphere pressed ``|depth|`` into the surface, meeting it at ``radius``.

    The rim, where the sphere meets the surface at an angle, is rounded by a
    quadratic smooth maximum of width ``rim * |depth|`` in height (a ball's
    imprint in a real sheet has no sharp crease either).

    Attributes
    ----------
    depth, radius : float
        Signed depth at the centre and footprint radius of the sharp cap (m);
        ``radius`` must exceed ``2 |depth|``.
    rim : float
        Rim rounding, a fraction of the depth.
    center : (float, float) or None
    """

    depth: float
    radius: float
    rim: float = 0.1
    center: tuple[float, float] | None = None

    def __post_init__(self):
        if self.radius <= 2 * abs(self.depth):
            raise ValueError(
                f"Cap `radius` must exceed 2 |depth| = {2 * abs(self.depth)}; got {self.radius}"
            )

    @property
    def sphere_radius(self) -> float:
        return (self.radius**2 + self.depth**2) / (2.0 * abs(self.depth))

    def own(self, du, dv) -> NDArray[np.float64]:
        rs, d, k = self.sphere_radius, abs(self.depth), self.rim * abs(self.depth)
        r = np.minimum(np.hypot(du, dv), rs)
        h = np.sqrt(rs * rs - r * r) - (rs - d)  # sphere height above the surface, < 0 outside
        smooth = np.maximum(h, 0.0) + np.maximum(k - np.abs(h), 0.0) ** 2 / (4.0 * k)
        return math.copysign(1.0, self.depth) * smooth

    @property
    def reach(self) -> float:
        rs, d, k = self.sphere_radius, abs(self.depth), self.rim * abs(self.depth)
        return math.sqrt(rs * rs - (rs - d - k) ** 2)  # where the sphere is k below the surface


@dataclass(frozen=True)
class Punch:
    """A flat punch: a flat floor of ``radius`` and walls of ``wall`` width (smootherstep).

    Attributes
    ----------
    depth, radius : float
        Signed depth of the floor and its radius (m).
    wall : float or None
        Wall width; ``None``: ``radius / 4``.
    center : (float, float) or None
    """

    depth: float
    radius: float
    wall: float | None = None
    center: tuple[float, float] | None = None

    @property
    def _wall(self) -> float:
        return self.radius / 4.0 if self.wall is None else self.wall

    def own(self, du, dv) -> NDArray[np.float64]:
        t = np.clip((self.radius + self._wall - np.hypot(du, dv)) / self._wall, 0.0, 1.0)
        return self.depth * t**3 * (t * (6.0 * t - 15.0) + 10.0)

    @property
    def reach(self) -> float:
        return self.radius + self._wall


_SHAPES = {"gaussian": Gaussian, "compact": Compact, "cap": Cap, "punch": Punch}


def _shape_dict(shape) -> dict:
    out: dict = {"shape": next(k for k, v in _SHAPES.items() if isinstance(shape, v))}
    out.update({k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(shape).items()})
    return out


# -- specs and scenes --------------------------------------------------------------------------


@dataclass(frozen=True)
class ZooSpec:
    """One scene of the zoo: every parameter that generates it (lengths in metres).

    Attributes
    ----------
    name : str
        Unique name.
    axis : str
        What the scene varies, one of :data:`AXES`.
    deformations : tuple of Gaussian, Compact, Cap or Punch
        Empty for a noise-only scene.
    base : str
        ``"flat"``, ``"cylinder"``, ``"sphere"`` or ``"wavy"``.
    radius : float or None
        Cylinder or sphere radius.
    wave : (float, float)
        Amplitude and wavelength of the ``"wavy"`` base.
    tilt, azimuth : float
        Rotation of the scene: its normal tilted by ``tilt`` degrees towards
        the direction ``azimuth`` degrees from x.
    offset : (float, float, float)
        Translation of the scene.
    sampling : str
        ``"poisson"`` (Poisson disk), ``"grid"`` (cell centres),
        ``"jittered"`` (grid, each point uniform within +-0.5 spacing),
        ``"uniform"`` (uniform random), ``"scan-lines"`` (a line profiler:
        lines along u, ``line_gap`` apart, points ``spacing**2 / line_gap``
        apart along them) or ``"gradient"`` (Poisson disk thinned so that the
        density falls ``gradient`` times, exponentially, from -u to +u).
    size : (float, float)
        Parameter domain.
    spacing : float
        Mean spacing ``sqrt(area / N)``.
    line_gap, gradient : float
        See ``sampling``.
    holes : tuple of float
        Radii of circular holes without data, placed at random away from every
        deformation's reach.
    noise : float
        Standard deviation of the Gaussian noise along the normal.
    layout : str
        ``"random"``: deformations without a ``center`` at random interior
        positions, their reaches inside the sheet and apart; ``"pair"``: two
        deformations ``separation`` apart, in a random direction; ``"border"``:
        one deformation whose centre lies ``inset`` inside a random side.
    separation, inset : float
        See ``layout``.
    units : str
        ``"m"`` or ``"mm"`` (everything x 1000).
    seed : int
        Seed of every random draw (layout, holes, sampling, noise, point order).
    fast : bool
        Member of the fast subset (unit tests, quick runs).
    """

    name: str
    axis: str
    deformations: tuple = (Gaussian(-0.010, 0.020),)
    base: str = "flat"
    radius: float | None = None
    wave: tuple[float, float] = (0.001, 0.12)
    tilt: float = 0.0
    azimuth: float = 0.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sampling: str = "poisson"
    size: tuple[float, float] = (0.3, 0.3)
    spacing: float = 0.002
    line_gap: float = 0.003
    gradient: float = 8.0
    holes: tuple[float, ...] = ()
    noise: float = 3e-4
    layout: str = "random"
    separation: float = 0.0
    inset: float = 0.0
    units: str = "m"
    seed: int = 0
    fast: bool = False

    def __post_init__(self):
        for name, value, allowed in (
            ("axis", self.axis, AXES),
            ("base", self.base, BASES),
            ("sampling", self.sampling, SAMPLINGS),
            ("layout", self.layout, LAYOUTS),
            ("units", self.units, ("m", "mm")),
        ):
            if value not in allowed:
                raise ValueError(f"`{name}` must be one of {allowed}; got {value!r}")
        if self.base in ("cylinder", "sphere") and not (self.radius and self.radius > 0):
            raise ValueError(f"a {self.base} base needs `radius` > 0; got {self.radius!r}")
        if self.layout == "pair" and len(self.deformations) != 2:
            raise ValueError(f"layout 'pair' needs 2 deformations; got {len(self.deformations)}")
        if self.layout == "border" and len(self.deformations) != 1:
            raise ValueError(f"layout 'border' needs 1 deformation; got {len(self.deformations)}")

    @property
    def area(self) -> float:
        """Sampled area: the domain minus the holes (which lie inside it, apart)."""
        return self.size[0] * self.size[1] - sum(math.pi * r * r for r in self.holes)

    @property
    def n_expected(self) -> int:
        """``area / spacing**2``, the number of points the sampling aims at."""
        return int(round(self.area / self.spacing**2))

    @property
    def scale(self) -> float:
        return 1000.0 if self.units == "mm" else 1.0

    def describe(self) -> str:
        """A short line: base, sampling, noise and deformations (in mm)."""
        base = self.base + (f" R {self.radius:g} m" if self.radius else "")
        if self.base == "wavy":
            base += f" a {self.wave[0] * 1e3:g} mm L {self.wave[1] * 1e3:g} mm"
        if self.tilt:
            base += f", tilt {self.tilt:g} deg"
        if any(self.offset):
            base += " + offset"
        samp = f"{self.sampling} {self.spacing * 1e3:.3g} mm"
        if self.sampling == "scan-lines":
            step = self.spacing**2 / self.line_gap
            samp = f"scan lines {step * 1e3:.2g} x {self.line_gap * 1e3:g} mm"
        if self.sampling == "gradient":
            samp += f" (density falling {self.gradient:g}x along u)"
        if self.holes:
            samp += f", {len(self.holes)} holes"
        parts = [
            base,
            samp,
            f"{self.size[0]:g}x{self.size[1]:g} m",
            f"noise {self.noise * 1e3:g} mm",
        ]
        for s in self.deformations:
            d = _shape_dict(s)
            dims = ", ".join(
                f"{k} {v * 1e3:.3g}"
                for k, v in d.items()
                if k in ("sigma", "sigma_minor", "radius", "wall") and v is not None
            )
            parts.append(
                f"{d['shape']} D {s.depth * 1e3:+g} mm ({dims} mm"
                + (f", {s.angle:g} deg)" if getattr(s, "angle", 0) else ")")
            )
        if self.layout != "random":
            parts.append(
                self.layout
                + (
                    f" {self.separation * 1e3:g} mm"
                    if self.layout == "pair"
                    else f" inset {self.inset * 1e3:g} mm"
                )
            )
        if self.units == "mm":
            parts.append("in mm")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        """JSON-ready: every field, deformations as dicts."""
        out = {}
        for k, v in asdict(self).items():
            out[k] = list(v) if isinstance(v, tuple) else v
        out["deformations"] = [_shape_dict(s) for s in self.deformations]
        return out
