"""Rigid indenters for the pressing scenes, and sculpting falloffs.

Every indenter is described in the sheet's own frame (x, y in the plane of
the undeformed sheet, z along its normal, towards the indenter) by

* ``profile(xy)``: the height of its lower surface above its lowest point,
  ``inf`` where the body does not cover ``(x, y)``;
* ``core_distance(xy)``: the in-plane distance to its lowest point(s) (a
  point, a segment or a polygon), used by the sculpting ("profile") mode;
* ``reach``: the largest in-plane distance of the body from ``center``;
* ``size``: a characteristic length (radius, half side).

``lift`` is the height of the lowest point above the sheet when the
trajectory's depth command is 0: that indenter touches ``lift`` later.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._validation import check_positive, check_positive_int

__all__ = ["Cube", "FlatPunch", "Fingertip", "Sphere", "falloff", "hand_grasp", "FALLOFFS"]

#: Sculpting falloffs, as functions of t = 1 - distance / radius in [0, 1].
#: Blender's proportional-editing curves (``calculatePropRatio`` in
#: ``source/blender/editors/transform/transform_generics.cc``) plus the
#: biweight (1 - s^2)^2 of s = distance / radius.
FALLOFFS: dict[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
    "smooth": lambda t: 3.0 * t**2 - 2.0 * t**3,
    "sphere": lambda t: np.sqrt(np.clip(2.0 * t - t**2, 0.0, None)),
    "root": np.sqrt,
    "sharp": lambda t: t**2,
    "linear": lambda t: t,
    "inverse_square": lambda t: t * (2.0 - t),
    "biweight": lambda t: (1.0 - (1.0 - t) ** 2) ** 2,
}


def falloff(distance, radius, *, kind: str = "smooth") -> NDArray[np.float64]:
    """Weight of a sculpting falloff: 1 at distance 0, 0 from ``radius`` on.

    Parameters
    ----------
    distance : array_like of float
        Distance from the displaced element (>= 0).
    radius : float
        Falloff radius (Blender's "proportional size").
    kind : {"smooth", "sphere", "root", "sharp", "linear", "inverse_square", "biweight"}
        The curve.

    Returns
    -------
    ndarray of float64
        Weights in [0, 1], same shape as ``distance``.

    Notes
    -----
    With :math:`t = \\max(0, 1 - d/R)`, Blender's proportional-editing
    falloffs [1]_ are *smooth* :math:`3t^2 - 2t^3` (the default, a
    :math:`C^1` smoothstep: flat at the centre and at the rim), *sphere*
    :math:`\\sqrt{2t - t^2}`, *root* :math:`\\sqrt t`, *sharp* :math:`t^2`,
    *linear* :math:`t` and *inverse_square* :math:`t(2 - t)`; *biweight* is
    :math:`(1 - s^2)^2` with :math:`s = d/R`.

    References
    ----------
    .. [1] Blender Foundation, Blender manual, "Proportional Editing";
           source ``transform_generics.cc``, function ``calculatePropRatio``.
           https://docs.blender.org/manual/en/latest/editors/3dview/controls/proportional_editing.html

    Examples
    --------
    >>> falloff([0.0, 0.5, 1.0, 2.0], 1.0).tolist()
    [1.0, 0.5, 0.0, 0.0]
    """
    radius = check_positive(radius, "radius")
    if kind not in FALLOFFS:
        raise ValueError(f"`kind` must be one of {', '.join(FALLOFFS)}; got {kind!r}")
    d = np.asarray(distance, dtype=np.float64)
    t = np.clip(1.0 - d / radius, 0.0, 1.0)
    return np.clip(FALLOFFS[kind](t), 0.0, 1.0)


def check_vector(value, name: str, n: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats, or raise naming ``name``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"`{name}` must be {n} numbers; got {value!r}") from None
    if arr.shape != (n,):
        raise ValueError(f"`{name}` must be {n} numbers; got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"`{name}` must be finite; got {value!r}")
    return tuple(float(v) for v in arr)


def check_nonnegative(value, name: str) -> float:
    """``value`` as a finite float >= 0, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a number >= 0; got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"`{name}` must be a finite number >= 0; got {value!r}")
    return value


def check_angle(value, name: str, low: float = -np.inf, high: float = np.inf) -> float:
    """``value`` as a finite float (radians) in [low, high], or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be an angle in radians; got {value!r}")
    value = float(value)
    if not np.isfinite(value) or not low <= value <= high:
        raise ValueError(f"`{name}` must be an angle in [{low:g}, {high:g}] radians; got {value!r}")
    return value


def _xy(xy) -> NDArray[np.float64]:
    arr = np.asarray(xy, dtype=np.float64)
    if arr.shape[-1:] != (2,):
        raise ValueError(f"`xy` must have shape (..., 2); got {arr.shape}")
    return arr


def _segment_distance(xy, a, b) -> NDArray[np.float64]:
    ab = b - a
    length2 = float(ab @ ab)
    if length2 == 0.0:
        return np.linalg.norm(xy - a, axis=-1)
    t = np.clip(((xy - a) @ ab) / length2, 0.0, 1.0)
    return np.linalg.norm(xy - (a + t[..., None] * ab), axis=-1)


def _hull_distance(xy, vertices) -> NDArray[np.float64]:
    """Distance from ``xy`` to the convex hull of 2-D ``vertices`` (0 inside)."""
    v = np.asarray(vertices, dtype=np.float64)
    centre = v.mean(axis=0)
    order = np.argsort(np.arctan2(v[:, 1] - centre[1], v[:, 0] - centre[0]))
    v = v[order]
    spread = np.ptp(v, axis=0).max() if len(v) > 1 else 0.0
    if len(v) == 1 or spread == 0.0:
        return np.linalg.norm(xy - v[0], axis=-1)
    d = np.full(xy.shape[:-1], np.inf)
    inside = np.ones(xy.shape[:-1], dtype=bool)
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        d = np.minimum(d, _segment_distance(xy, a, b))
        edge = b - a
        cross = edge[0] * (xy[..., 1] - a[1]) - edge[1] * (xy[..., 0] - a[0])
        inside &= cross >= -1e-12 * spread**2
    area2 = sum(
        v[i, 0] * v[(i + 1) % len(v), 1] - v[(i + 1) % len(v), 0] * v[i, 1] for i in range(len(v))
    )
    if abs(area2) <= 1e-12 * spread**2:  # collinear: a segment
        inside[:] = False
    return np.where(inside, 0.0, d)


class _Indenter:
    """Shared behaviour; subclasses are frozen dataclasses with ``center`` and ``lift``."""

    center: tuple[float, float]
    lift: float

    def describe(self) -> dict:
        """A JSON-ready description (type and every parameter)."""
        out: dict = {"type": type(self).__name__}
        for name in self.__dataclass_fields__:  # type: ignore[attr-defined]  # the subclasses are dataclasses
            value = getattr(self, name)
            out[name] = (
                [list(r) if isinstance(r, tuple) else r for r in value]
                if isinstance(value, tuple)
                else value
            )
        return out

    def _local(self, xy) -> NDArray[np.float64]:
        return _xy(xy) - np.asarray(self.center)


@dataclass(frozen=True)
class _Round(_Indenter):
    """Fields, checks and extent shared by the axially symmetric indenters."""

    radius: float
    center: tuple[float, float] = (0.0, 0.0)
    lift: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "radius", check_positive(self.radius, "radius"))
        object.__setattr__(self, "center", check_vector(self.center, "center", 2))
        object.__setattr__(self, "lift", check_nonnegative(self.lift, "lift"))

    @property
    def size(self) -> float:
        return self.radius

    @property
    def reach(self) -> float:
        return self.radius


@dataclass(frozen=True)
class Sphere(_Round):
    """A rigid ball (or a ball-ended tool) of ``radius``, lowest point above ``center``.

    Attributes
    ----------
    radius : float
    center : (float, float)
        Position of the lowest point on the sheet.
    lift : float
        Height of the lowest point above the sheet at depth command 0.
    """

    def profile(self, xy) -> NDArray[np.float64]:
        """:math:`R - \\sqrt{R^2 - r^2}` for :math:`r \\le R`, ``inf`` outside."""
        r2 = np.sum(self._local(xy) ** 2, axis=-1)
        inside = r2 <= self.radius**2
        return np.where(
            inside, self.radius - np.sqrt(np.where(inside, self.radius**2 - r2, 0.0)), np.inf
        )

    def core_distance(self, xy) -> NDArray[np.float64]:
        return np.linalg.norm(self._local(xy), axis=-1)


@dataclass(frozen=True)
class FlatPunch(_Round):
    """A rigid flat-ended cylinder of ``radius`` pressed end-first (axis along the sheet normal).

    Attributes
    ----------
    radius : float
    center : (float, float)
    lift : float
    """

    def profile(self, xy) -> NDArray[np.float64]:
        r2 = np.sum(self._local(xy) ** 2, axis=-1)
        return np.where(r2 <= self.radius**2, 0.0, np.inf)

    def core_distance(self, xy) -> NDArray[np.float64]:
        return np.maximum(np.linalg.norm(self._local(xy), axis=-1) - self.radius, 0.0)


def _rotation(axis, angle) -> NDArray[np.float64]:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


_CUBE_PRESETS = {
    "face": np.eye(3),
    "edge": _rotation((1.0, 0.0, 0.0), np.pi / 4),
    # the body diagonal (1, 1, 1) onto the sheet normal: a vertex points down
    "corner": _rotation(np.cross((1.0, 1.0, 1.0), (0.0, 0.0, 1.0)), np.arccos(1.0 / np.sqrt(3.0))),
}


@dataclass(frozen=True)
class Cube(_Indenter):
    """A rigid cube pressed face, edge or corner first, or in any orientation.

    Attributes
    ----------
    side : float
    center : (float, float)
        In-plane position of the cube's centre.
    orientation : {"face", "edge", "corner"} or (3, 3) rotation matrix
        "face": a face parallel to the sheet; "edge": rotated 45 degrees about
        x, an edge along x first; "corner": the body diagonal along the
        normal, a vertex first. A matrix maps the cube's axes to the sheet
        frame (columns = cube axes); it must be a rotation.
    yaw : float
        Extra rotation about the sheet normal (radians), applied last.
    lift : float
    """

    side: float
    center: tuple[float, float] = (0.0, 0.0)
    orientation: object = "face"
    yaw: float = 0.0
    lift: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "side", check_positive(self.side, "side"))
        object.__setattr__(self, "center", check_vector(self.center, "center", 2))
        object.__setattr__(self, "yaw", check_angle(self.yaw, "yaw"))
        object.__setattr__(self, "lift", check_nonnegative(self.lift, "lift"))
        if isinstance(self.orientation, str):
            if self.orientation not in _CUBE_PRESETS:
                raise ValueError(
                    f"`orientation` must be one of {', '.join(_CUBE_PRESETS)} or a "
                    f"(3, 3) rotation matrix; got {self.orientation!r}"
                )
        else:
            m = np.asarray(self.orientation, dtype=np.float64)
            if (
                m.shape != (3, 3)
                or not np.allclose(m @ m.T, np.eye(3), atol=1e-9)
                or np.linalg.det(m) <= 0
            ):
                raise ValueError(
                    "`orientation` must be a (3, 3) rotation matrix (orthonormal, "
                    f"determinant +1); got {self.orientation!r}"
                )
            object.__setattr__(
                self, "orientation", tuple(tuple(float(v) for v in row) for row in m)
            )

    @property
    def rotation(self) -> NDArray[np.float64]:
        """The cube's axes in the sheet frame (columns)."""
        base = (
            _CUBE_PRESETS[self.orientation]
            if isinstance(self.orientation, str)
            else np.asarray(self.orientation)
        )
        return _rotation((0.0, 0.0, 1.0), self.yaw) @ base

    @property
    def size(self) -> float:
        return self.side / 2

    @property
    def reach(self) -> float:
        return self.side * np.sqrt(3.0) / 2

    def _vertices(self) -> NDArray[np.float64]:
        corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return corners * (self.side / 2) @ self.rotation.T

    def profile(self, xy) -> NDArray[np.float64]:
        q = self._local(xy)
        rot = self.rotation
        half = self.side / 2
        lower = np.full(q.shape[:-1], -np.inf)
        upper = np.full(q.shape[:-1], np.inf)
        inside = np.ones(q.shape[:-1], dtype=bool)
        for k in range(3):
            for sign in (-1.0, 1.0):
                n = sign * rot[:, k]
                rhs = half - q[..., 0] * n[0] - q[..., 1] * n[1]
                if abs(n[2]) < 1e-12:  # a vertical face: a condition on (x, y) only
                    inside &= rhs >= -1e-12 * self.side
                elif n[2] < 0:
                    lower = np.maximum(lower, rhs / n[2])
                else:
                    upper = np.minimum(upper, rhs / n[2])
        inside &= lower <= upper + 1e-12 * self.side
        zmin = self._vertices()[:, 2].min()
        return np.where(inside, np.maximum(lower - zmin, 0.0), np.inf)

    def core_distance(self, xy) -> NDArray[np.float64]:
        v = self._vertices()
        low = v[v[:, 2] <= v[:, 2].min() + 1e-9 * self.side, :2]
        return _hull_distance(self._local(xy), low)


@dataclass(frozen=True)
class Fingertip(_Indenter):
    """A finger pad: a capsule of ``radius`` whose axis rises at ``angle`` from the sheet.

    Attributes
    ----------
    radius : float
        Radius of the capsule (the finger's half thickness).
    length : float
        Distance between the centres of its two hemispherical ends.
    angle : float
        Elevation of the axis above the sheet, radians in [0, pi/2]: 0 lays
        the finger flat (a line contact), pi/2 presses it straight down.
    center : (float, float)
        Position on the sheet below the tip's centre (the first contact
        point when ``angle > 0``).
    yaw : float
        Direction of the axis (tip towards palm) in the sheet plane, radians
        from x.
    lift : float
    """

    radius: float
    length: float
    angle: float = np.pi / 6
    center: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    lift: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "radius", check_positive(self.radius, "radius"))
        object.__setattr__(self, "length", check_positive(self.length, "length"))
        object.__setattr__(self, "angle", check_angle(self.angle, "angle", 0.0, np.pi / 2))
        object.__setattr__(self, "center", check_vector(self.center, "center", 2))
        object.__setattr__(self, "yaw", check_angle(self.yaw, "yaw"))
        object.__setattr__(self, "lift", check_nonnegative(self.lift, "lift"))

    @property
    def size(self) -> float:
        return self.radius

    @property
    def reach(self) -> float:
        return self.length * np.cos(self.angle) + self.radius

    @property
    def axis(self) -> NDArray[np.float64]:
        """Unit vector from the tip's centre to the other end's centre."""
        c = np.cos(self.angle)
        return np.array([c * np.cos(self.yaw), c * np.sin(self.yaw), np.sin(self.angle)])

    def profile(self, xy) -> NDArray[np.float64]:
        # the capsule is a cylinder between two balls; the lowest point of the
        # union along a vertical line is the lowest of the parts' lowest points
        # (where the cylinder's lowest point lies beyond the end planes, the
        # ball there is lower)
        q = self._local(xy)
        rho, e = self.radius, self.axis
        ends = (np.zeros(3), self.length * e)
        best = np.full(q.shape[:-1], np.inf)
        for end in ends:
            d2 = np.sum((q - end[:2]) ** 2, axis=-1)
            hit = d2 <= rho**2
            best = np.minimum(
                best, np.where(hit, end[2] - np.sqrt(np.where(hit, rho**2 - d2, 0.0)), np.inf)
            )
        a = 1.0 - e[2] ** 2
        if a > 1e-12:
            qe = q @ e[:2]
            b = -2.0 * e[2] * qe
            c = np.sum(q**2, axis=-1) - qe**2 - rho**2
            disc = b**2 - 4 * a * c
            ok = disc >= 0
            s = (-b - np.sqrt(np.where(ok, disc, 0.0))) / (2 * a)  # height above the tip centre
            t = qe + s * e[2]
            ok &= (t >= 0) & (t <= self.length)
            best = np.minimum(best, np.where(ok, s, np.inf))
        # relative to the lowest point: the tip ball's bottom, rho below its centre
        return np.where(np.isfinite(best), np.maximum(best + rho, 0.0), np.inf)

    def core_distance(self, xy) -> NDArray[np.float64]:
        q = self._local(xy)
        if self.angle > 1e-12:
            return np.linalg.norm(q, axis=-1)
        return _segment_distance(q, np.zeros(2), self.length * self.axis[:2])


def hand_grasp(
    n_fingers: int = 4,
    *,
    center=(0.0, 0.0),
    spacing: float = 0.02,
    radius: float = 0.008,
    length: float = 0.04,
    angle: float = np.pi / 6,
    yaw: float = 0.0,
    arc: float = 0.01,
    lifts=None,
) -> tuple[Fingertip, ...]:
    """Fingertips side by side, as when a hand presses a flat object.

    Parameters
    ----------
    n_fingers : int
        Number of fingers (2-5 for a hand).
    center : (float, float)
        Centre of the row of fingertips on the sheet.
    spacing : float
        Distance between neighbouring fingertips, across the fingers.
    radius, length, angle : float
        Each finger's :class:`Fingertip` shape.
    yaw : float
        Direction of the fingers (tip towards palm), radians from x.
    arc : float
        The outermost tips sit ``arc`` closer to the palm than the middle
        ones (a hand's fingertips lie on an arc).
    lifts : sequence of float, optional
        Per-finger ``lift`` (they touch one after another); default all 0.

    Returns
    -------
    tuple of Fingertip
    """
    n = check_positive_int(n_fingers, "n_fingers")
    spacing = check_positive(spacing, "spacing")
    arc = check_nonnegative(arc, "arc")
    cx, cy = check_vector(center, "center", 2)
    lifts = [0.0] * n if lifts is None else list(lifts)
    if len(lifts) != n:
        raise ValueError(f"`lifts` must have one value per finger ({n}); got {len(lifts)}")
    forward = np.array([np.cos(yaw), np.sin(yaw)])
    across = np.array([-np.sin(yaw), np.cos(yaw)])
    half = (n - 1) / 2
    out = []
    for i in range(n):
        lateral = (i - half) * spacing
        back = arc * ((i - half) / half) ** 2 if half > 0 else 0.0
        pos = np.array([cx, cy]) + lateral * across + back * forward
        out.append(Fingertip(radius, length, angle, (float(pos[0]), float(pos[1])), yaw, lifts[i]))
    return tuple(out)
