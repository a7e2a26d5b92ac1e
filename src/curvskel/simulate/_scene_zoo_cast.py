"""A ray caster over the scene zoo's analytic primitives (:mod:`curvskel.simulate._scene_zoo`).

Every primitive answers, for one ray origin and ``(P, 3)`` directions scaled
so that the ray parameter ``s`` is the camera depth, its first front hit
``s`` (``inf`` where the ray misses it), the hit's coordinates on its own
surface (``(u, v)``, in which its deformations are written) and its unit
outward normal (of the undeformed surface). :func:`cast` keeps the nearest.

A face or a can side may carry the zoo's dents and bulges as a displacement
along its normal. Its visible point is the *first* root of
``phi(s) = height(s) - displacement(u(s), v(s))`` between the two shells the
displaced surface lies between, found by :data:`MARCH_SAMPLES` samples and
refined by :data:`MARCH_BISECTIONS` bisections (so a bulge hides what lies
behind it, and a dent's far wall is seen where the near one does not hide it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._scene_zoo_shapes import MARCH_BISECTIONS, MARCH_CLEARANCE, MARCH_SAMPLES

__all__ = ["Face", "Side", "Disc", "Ball", "Capsule", "Hits", "cast", "own_sum"]

#: Rays along which the deformations displace the surface by less than this
#: (m) at every sample keep the undeformed surface's hit.
_NEGLIGIBLE = 1e-10


def own_sum(shapes, centres, u, v) -> NDArray[np.float64]:
    """Sum of the shapes' own displacements at surface coordinates ``(u, v)``."""
    out = np.zeros(np.broadcast(u, v).shape)
    for shape, (cu, cv) in zip(shapes, centres, strict=True):
        out += shape.own(u - cu, v - cv)
    return out


def _bounds(shapes) -> tuple[float, float]:
    """Lowest and highest displacement the shapes can sum to (each is within 0..its depth)."""
    lo = sum(min(s.depth, 0.0) for s in shapes) - MARCH_CLEARANCE
    hi = sum(max(s.depth, 0.0) for s in shapes) + MARCH_CLEARANCE
    return lo, hi


def _first_root(phi, sa, sb) -> NDArray[np.float64]:
    """First ``s`` in ``[sa, sb]`` where ``phi`` (positive at ``sa``) reaches 0; NaN if it does not."""
    t = np.linspace(0.0, 1.0, MARCH_SAMPLES + 1)
    s = sa[:, None] + (sb - sa)[:, None] * t[None, :]
    below = phi(s, slice(None)) <= 0.0
    below[:, 0] = False
    k = np.argmax(below, axis=1)
    ok = below[np.arange(len(sa)), k]
    rows = np.flatnonzero(ok)
    lo, hi = s[rows, k[rows] - 1], s[rows, k[rows]]
    for _ in range(MARCH_BISECTIONS):
        mid = 0.5 * (lo + hi)
        neg = phi(mid, rows) <= 0.0
        hi = np.where(neg, mid, hi)
        lo = np.where(neg, lo, mid)
    out = np.full(len(sa), np.nan)
    out[rows] = hi
    return out


@dataclass(frozen=True, eq=False)
class Face:
    """A rectangle ``origin + u eu + v ev`` (``|u| <= half[0]``, ``|v| <= half[1]``), seen from +n.

    ``shapes`` displace it along ``n`` (their ``center`` ignored: ``centres`` are used).
    """

    surface: int
    origin: NDArray[np.float64]
    eu: NDArray[np.float64]
    ev: NDArray[np.float64]
    half: tuple[float, float]
    shapes: tuple = ()
    centres: tuple = ()

    @property
    def n(self) -> NDArray[np.float64]:
        return np.cross(self.eu, self.ev)

    def displacement(self, u, v) -> NDArray[np.float64]:
        return own_sum(self.shapes, self.centres, u, v)

    def hit(self, o, d):
        n = self.n
        rel = o - self.origin
        w0, u0, v0 = rel @ n, rel @ self.eu, rel @ self.ev
        dn, du, dv = d @ n, d @ self.eu, d @ self.ev
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(dn < 0.0, -w0 / dn, np.inf)
        s = np.where(s > 0.0, s, np.inf)
        if self.shapes:
            lo, hi = _bounds(self.shapes)
            front = np.flatnonzero((dn < 0.0) & (w0 > hi))
            sa, sb = (hi - w0) / dn[front], (lo - w0) / dn[front]
            ss = sa[:, None] + (sb - sa)[:, None] * np.linspace(0.0, 1.0, MARCH_SAMPLES + 1)
            moved = (
                np.abs(self.displacement(u0 + ss * du[front, None], v0 + ss * dv[front, None])).max(
                    axis=1
                )
                > _NEGLIGIBLE
            )
            rays = front[moved]
            dnr, dur, dvr = dn[rays], du[rays], dv[rays]

            def phi(sv, rows):
                def col(a):
                    return a[rows][:, None] if sv.ndim == 2 else a[rows]

                return (
                    w0 + sv * col(dnr) - self.displacement(u0 + sv * col(dur), v0 + sv * col(dvr))
                )

            root = _first_root(phi, sa[moved], sb[moved])
            s[rays] = np.where(np.isfinite(root), root, np.inf)
        with np.errstate(invalid="ignore"):
            u, v = u0 + s * du, v0 + s * dv
            inside = (np.abs(u) <= self.half[0]) & (np.abs(v) <= self.half[1])
        s = np.where(inside, s, np.inf)
        return s, np.column_stack([u, v]), np.broadcast_to(n, d.shape)


@dataclass(frozen=True, eq=False)
class Side:
    """The side of a vertical cylinder: axis through ``center`` (x, y), from ``z0`` up ``height``.

    Surface coordinates: ``u`` the arc length from the meridian at angle
    ``theta0`` (radians from x), ``v`` the height above ``z0``. ``shapes``
    displace it radially.
    """

    surface: int
    center: tuple[float, float]
    z0: float
    height: float
    radius: float
    theta0: float = 0.0
    shapes: tuple = ()
    centres: tuple = ()

    def displacement(self, u, v) -> NDArray[np.float64]:
        return own_sum(self.shapes, self.centres, u, v)

    def _coords(self, o, d, s):
        x = o[0] - self.center[0] + s * d[..., 0]
        y = o[1] - self.center[1] + s * d[..., 1]
        ang = np.angle(np.exp(1j * (np.arctan2(y, x) - self.theta0)))
        return x, y, self.radius * ang, o[2] - self.z0 + s * d[..., 2]

    def _entry(self, o, d, rho):
        qx, qy = o[0] - self.center[0], o[1] - self.center[1]
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2.0 * (qx * d[:, 0] + qy * d[:, 1])
        c = qx * qx + qy * qy - rho * rho
        disc = b * b - 4.0 * a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (-b - np.sqrt(np.where(disc >= 0, disc, 0.0))) / (2.0 * a)
            closest = -b / (2.0 * a)
        return np.where((disc >= 0) & (a > 0), s, np.nan), closest

    def hit(self, o, d):
        if not self.shapes:
            s, _ = self._entry(o, d, self.radius)
        else:
            lo, hi = _bounds(self.shapes)
            sa, _ = self._entry(o, d, self.radius + hi)
            sb, closest = self._entry(o, d, self.radius + lo)
            sb = np.where(np.isfinite(sb), sb, closest)
            s = np.full(len(d), np.nan)
            rows = np.flatnonzero(np.isfinite(sa) & (sa > 0))
            dr = d[rows]

            def phi(sv, sel):
                dd = dr[sel][:, None, :] if sv.ndim == 2 else dr[sel]
                x, y, u, v = self._coords(o, dd, sv)
                return np.hypot(x, y) - self.radius - self.displacement(u, v)

            s[rows] = _first_root(phi, sa[rows], sb[rows])
        with np.errstate(invalid="ignore"):
            x, y, u, v = self._coords(o, d, s)
            ok = np.isfinite(s) & (s > 0) & (v >= 0.0) & (v <= self.height)
        rho = np.hypot(x, y)
        with np.errstate(invalid="ignore", divide="ignore"):
            normal = np.column_stack([x / rho, y / rho, np.zeros_like(x)])
        return np.where(ok, s, np.inf), np.column_stack([u, v]), normal


@dataclass(frozen=True, eq=False)
class Disc:
    """A horizontal disc of ``radius`` at ``center`` (x, y, z), seen from above."""

    surface: int
    center: NDArray[np.float64]
    radius: float

    def hit(self, o, d):
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(d[:, 2] < 0.0, (self.center[2] - o[2]) / d[:, 2], np.inf)
            u = o[0] + s * d[:, 0] - self.center[0]
            v = o[1] + s * d[:, 1] - self.center[1]
            ok = (s > 0) & (u * u + v * v <= self.radius**2)
        return (
            np.where(ok, s, np.inf),
            np.column_stack([u, v]),
            np.broadcast_to(np.array([0.0, 0.0, 1.0]), d.shape),
        )


def _sphere_entry(o, d, c, r):
    q = o - c
    a = np.einsum("ij,ij->i", d, d)
    b = 2.0 * (d @ q)
    disc = b * b - 4.0 * a * (q @ q - r * r)
    with np.errstate(invalid="ignore"):
        s = (-b - np.sqrt(np.where(disc >= 0, disc, 0.0))) / (2.0 * a)
    return np.where((disc >= 0) & (s > 0), s, np.inf)


@dataclass(frozen=True, eq=False)
class Ball:
    """A sphere."""

    surface: int
    center: NDArray[np.float64]
    radius: float

    def hit(self, o, d):
        s = _sphere_entry(o, d, self.center, self.radius)
        with np.errstate(invalid="ignore"):
            p = o + s[:, None] * d
        normal = (p - self.center) / self.radius
        return s, p[:, :2], normal


@dataclass(frozen=True, eq=False)
class Capsule:
    """A capsule: the cylinder of ``radius`` around segment ``a``-``b`` and balls at both ends."""

    surface: int
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    radius: float

    def hit(self, o, d):
        axis = self.b - self.a
        length = float(np.linalg.norm(axis))
        e = axis / length
        q = o - self.a
        dp = d - (d @ e)[:, None] * e
        qp = q - (q @ e) * e
        aa = np.einsum("ij,ij->i", dp, dp)
        bb = 2.0 * (dp @ qp)
        disc = bb * bb - 4.0 * aa * (qp @ qp - self.radius**2)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = (-bb - np.sqrt(np.where(disc >= 0, disc, 0.0))) / (2.0 * aa)
            t = (q @ e) + s * (d @ e)
            s = np.where((disc >= 0) & (aa > 0) & (s > 0) & (t >= 0) & (t <= length), s, np.inf)
        for end in (self.a, self.b):
            s = np.minimum(s, _sphere_entry(o, d, end, self.radius))
        with np.errstate(invalid="ignore"):
            p = o + s[:, None] * d
            t = np.clip((p - self.a) @ e, 0.0, length)
        normal = (p - self.a - t[:, None] * e) / self.radius
        return s, p[:, :2], normal


@dataclass(frozen=True, eq=False)
class Hits:
    """What each ray sees first.

    Attributes
    ----------
    depth : (P,) ndarray of float64
        Camera depth of the hit, NaN where the ray sees nothing.
    primitive : (P,) ndarray of int64
        Index of the primitive hit, -1 none.
    surface : (P,) ndarray of int32
        Its surface id, -1 none.
    coords : (P, 2) ndarray of float64
        The hit's coordinates on that primitive's surface.
    normal : (P, 3) ndarray of float64
        Outward unit normal of the undeformed surface there.
    """

    depth: NDArray[np.float64]
    primitive: NDArray[np.int64]
    surface: NDArray[np.int32]
    coords: NDArray[np.float64]
    normal: NDArray[np.float64]


def cast(origin, dirs, primitives) -> Hits:
    """The first primitive each ray ``origin + s dirs`` meets, and where."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    n = len(d)
    best = np.full(n, np.inf)
    prim = np.full(n, -1, dtype=np.int64)
    surface = np.full(n, -1, dtype=np.int32)
    coords = np.full((n, 2), np.nan)
    normal = np.full((n, 3), np.nan)
    for i, p in enumerate(primitives):
        s, c, nrm = p.hit(o, d)
        closer = s < best
        best[closer] = s[closer]
        prim[closer] = i
        surface[closer] = p.surface
        coords[closer] = c[closer]
        normal[closer] = np.asarray(nrm)[closer]
    depth = np.where(np.isfinite(best), best, np.nan)
    return Hits(depth, prim, surface, coords, normal)
