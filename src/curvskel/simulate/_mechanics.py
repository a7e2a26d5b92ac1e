"""Displacement fields of the pressing scenes, one per depth command.

A :class:`Mechanics` turns the indenters and a depth command into a
:class:`DepthField`: every indenter's own displacement (its *contribution*)
on the fine simulation grid and at any point, and which indenter touches
where. Three ways:

* a lone :class:`~curvskel.simulate.Sphere` or :class:`FlatPunch` in elastic
  mode: the closed forms (Hertz, Boussinesq), exact at every point;
* any other elastic scene: the boundary-element solver of ``_contact`` on the
  grid (contributions are the displacements of each indenter's share of the
  pressure, so they add up to the total);
* profile mode: each indenter's depth times a sculpting falloff of the
  distance to its lowest points; the surface follows the deepest one.

Fields are in the *reference* frame of the indenters (before any sliding):
the half-space is translation invariant, so a slid scene is the same field
moved along.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ._contact import (
    CONTACT_MAX_ITER,
    CONTACT_TOL,
    _HalfSpace,
    flat_punch_displacement,
    flat_punch_load,
    hertz_displacement,
    hertz_load,
)
from ._indenters import FlatPunch, Sphere, falloff

__all__ = ["DepthField", "Grid", "Mechanics", "footprint_labels"]

#: Profile mode: a point is in contact where the indenter is within this
#: fraction of its depth from the sheet (or inside it).
PROFILE_CONTACT_TOL = 0.01
#: Depth fields (and contact solutions, the warm starts) kept in memory.
FIELD_CACHE = 4


@dataclass(frozen=True)
class Grid:
    """Regular grid of square cells; ``origin`` is the centre of cell (0, 0), rows along y."""

    origin: tuple[float, float]
    spacing: float
    shape: tuple[int, int]

    @property
    def x(self) -> NDArray[np.float64]:
        return self.origin[0] + self.spacing * np.arange(self.shape[1], dtype=np.float64)

    @property
    def y(self) -> NDArray[np.float64]:
        return self.origin[1] + self.spacing * np.arange(self.shape[0], dtype=np.float64)

    def xy(self) -> NDArray[np.float64]:
        """``(ny, nx, 2)`` cell centres."""
        gx, gy = np.meshgrid(self.x, self.y)
        return np.stack([gx, gy], axis=-1)

    def sample(self, values, xy, *, order: int = 1) -> NDArray[np.float64]:
        """Bilinear (``order=1``) or nearest-cell (``order=0``) values at points ``(..., 2)``."""
        xy = np.asarray(xy, dtype=np.float64)
        coords = np.stack(
            [
                (xy[..., 1] - self.origin[1]) / self.spacing,
                (xy[..., 0] - self.origin[0]) / self.spacing,
            ]
        ).reshape(2, -1)
        out = ndimage.map_coordinates(
            np.asarray(values, dtype=np.float64), coords, order=order, mode="nearest"
        )
        return out.reshape(xy.shape[:-1])

    def describe(self) -> dict:
        return {"origin": list(self.origin), "spacing": self.spacing, "shape": list(self.shape)}


@dataclass(frozen=True, eq=False)
class DepthField:
    """Every indenter's displacement for one depth command (magnitudes into the sheet).

    Attributes
    ----------
    penetration : (K,) ndarray
        Depth of each indenter below the undeformed sheet (0 if not touching).
    contributions : (K, ny, nx) ndarray
        Each indenter's displacement on the grid.
    owner : (ny, nx) ndarray of int
        Indenter touching each cell, -1 for none.
    pressure : (ny, nx) ndarray or None
        Contact pressure (Pa) in elastic mode.
    loads : (K,) ndarray or None
        Force of each indenter (N) in elastic mode.
    """

    penetration: NDArray[np.float64]
    contributions: NDArray[np.float64]
    owner: NDArray[np.int64]
    pressure: NDArray[np.float64] | None
    loads: NDArray[np.float64] | None
    _mechanics: Mechanics
    _depth: float

    @property
    def key(self) -> float:
        """The depth command this field stands for (equal keys, equal fields)."""
        return self._depth

    def total(self, contributions) -> NDArray[np.float64]:
        """The sheet's displacement from the contributions (``axis 0`` = indenter)."""
        if self._mechanics.mode == "profile":
            return (
                contributions.max(axis=0)
                if len(contributions)
                else np.zeros(contributions.shape[1:])
            )
        return contributions.sum(axis=0)

    def at(self, xy) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """``(contributions (N, K), owner (N,))`` at reference-frame points ``(N, 2)``."""
        return self._mechanics.at(self, np.asarray(xy, dtype=np.float64))


def footprint_labels(contributions, penetration, sigma, fraction, n_sigmas) -> NDArray[np.int32]:
    """Label of the deformation each point belongs to, -1 for none.

    A point is in a footprint where the *total* displacement (what a sensor
    can see) passes ``max(fraction * penetration[i], n_sigmas * sigma)``, and
    it belongs to the touching indenter ``i`` whose own contribution
    displaces it most (the lowest index on ties). With one indenter this is
    simply ``|displacement| >= max(fraction * depth, n_sigmas * sigma)``;
    with several close together (a grasp) their overlapping tails form one
    connected patch, split between the fingers. Indenters not touching
    (penetration 0) hold nothing. ``contributions`` is ``(..., K)``,
    ``sigma`` broadcasts to ``(...)``.
    """
    c = np.asarray(contributions, dtype=np.float64)
    pen = np.asarray(penetration, dtype=np.float64)
    sig = np.asarray(sigma, dtype=np.float64)
    labels = np.full(c.shape[:-1], -1, dtype=np.int32)
    touching = np.flatnonzero(pen > 0)
    if touching.size == 0:
        return labels
    with np.errstate(invalid="ignore"):
        own = np.abs(c[..., touching])
        # argmax keeps the lowest index on ties
        owner = touching[np.argmax(own, axis=-1)]
        total = np.abs(c.sum(axis=-1))
        inside = total >= np.maximum(fraction * pen[owner], n_sigmas * sig)
    labels[inside] = owner[inside]
    return labels


class Mechanics:
    """Builds (and caches) the :class:`DepthField` of each depth command."""

    def __init__(
        self,
        indenters,
        grid: Grid,
        *,
        mode: str,
        modulus: float,
        falloff_kind: str = "smooth",
        falloff_radius=None,
    ):
        self.indenters = tuple(indenters)
        self.grid = grid
        self.mode = mode
        self.modulus = modulus
        self.falloff_kind = falloff_kind
        self.lifts = np.array([ind.lift for ind in self.indenters])
        lone = len(self.indenters) == 1 and isinstance(self.indenters[0], (Sphere, FlatPunch))
        self.method = "profile" if mode == "profile" else ("closed_form" if lone else "bem")
        if falloff_radius is None:
            self.falloff_radii = np.array([3.0 * ind.size for ind in self.indenters])
        else:
            self.falloff_radii = np.full(len(self.indenters), float(falloff_radius))
        self._cache: dict[float, DepthField] = {}
        self._xy = grid.xy()
        self._profiles = None
        if self.method != "closed_form":
            self._profiles = np.stack([ind.profile(self._xy) for ind in self.indenters])
        if self.method == "profile":
            self._core = np.stack([ind.core_distance(self._xy) for ind in self.indenters])
        if self.method == "bem":
            heights = self._profiles + self.lifts[:, None, None]
            self._union = heights.min(axis=0)
            self._union_owner = np.where(np.isfinite(self._union), heights.argmin(axis=0), -1)
            self._space = _HalfSpace(grid.shape, grid.spacing)
            self._solved: dict[float, NDArray[np.float64]] = {}

    def field(self, depth: float) -> DepthField:
        # every depth at which nothing touches gives the same (zero) field
        depth = max(float(depth), float(self.lifts.min()))
        if depth not in self._cache:
            # a trajectory visits its depths in order: a few recent fields cover the hold
            # phases, and memory stays bounded (a field is K grids)
            while len(self._cache) >= FIELD_CACHE:
                self._cache.pop(next(iter(self._cache)))
            self._cache[depth] = self._build(depth)
        return self._cache[depth]

    def _build(self, depth: float) -> DepthField:
        pen = np.maximum(depth - self.lifts, 0.0)
        k = len(self.indenters)
        shape = self.grid.shape
        if not (pen > 0).any():
            return DepthField(
                pen,
                np.zeros((k, *shape)),
                np.full(shape, -1),
                None if self.method == "profile" else np.zeros(shape),
                None if self.method == "profile" else np.zeros(k),
                self,
                depth,
            )
        if self.method == "closed_form":
            contrib, owner = self._closed_form(self._xy, pen)
            ind = self.indenters[0]
            load = (
                hertz_load(ind.radius, pen[0], modulus=self.modulus)
                if isinstance(ind, Sphere)
                else flat_punch_load(ind.radius, pen[0], modulus=self.modulus)
            )
            return DepthField(pen, contrib[None], owner, None, np.array([load]), self, depth)
        if self.method == "profile":
            contrib = np.stack(
                [self._profile_contribution(i, self._core[i], pen[i]) for i in range(k)]
            )
            owner = self._profile_owner(self._profiles, contrib, pen)
            return DepthField(pen, contrib, owner, None, None, self, depth)
        return self._bem(depth, pen)

    # -- elastic, closed forms -------------------------------------------------------------
    def _closed_form(self, xy, pen):
        ind = self.indenters[0]
        r = np.linalg.norm(xy - np.asarray(ind.center), axis=-1)
        if isinstance(ind, Sphere):
            u = hertz_displacement(r, ind.radius, pen[0])
            a = np.sqrt(ind.radius * pen[0])
        else:
            u = flat_punch_displacement(r, ind.radius, pen[0])
            a = ind.radius if pen[0] > 0 else 0.0
        owner = np.where((r <= a) & (pen[0] > 0), 0, -1)
        return u, owner

    # -- elastic, boundary elements --------------------------------------------------------
    def _bem(self, depth, pen) -> DepthField:
        initial = None
        if self._solved:
            nearest = min(self._solved, key=lambda d: abs(d - depth))
            initial = self._solved[nearest] * np.sqrt(depth / nearest)
        p, _, converged = self._space.solve(
            self._union, depth, tol=CONTACT_TOL, max_iter=CONTACT_MAX_ITER, initial=initial
        )
        if not converged:
            warnings.warn(
                f"the contact solver did not converge at depth {depth:g} m in "
                f"{CONTACT_MAX_ITER} iterations; try another `grid_spacing`",
                RuntimeWarning,
                stacklevel=4,
            )
        while len(self._solved) >= FIELD_CACHE:
            self._solved.pop(next(iter(self._solved)))
        self._solved[depth] = p
        owner = np.where(p > 0, self._union_owner, -1)
        k = len(self.indenters)
        contrib = np.stack(
            [self._space.displacement(np.where(owner == i, p, 0.0)) for i in range(k)]
        )
        contrib = np.maximum(contrib, 0.0)  # FFT round-off far from the contact
        loads = (
            np.array([p[owner == i].sum() for i in range(k)]) * self.grid.spacing**2 * self.modulus
        )
        return DepthField(pen, contrib, owner, p * self.modulus, loads, self, depth)

    # -- profile mode ----------------------------------------------------------------------
    def _profile_contribution(self, i, core_distance, pen):
        if pen <= 0:
            return np.zeros(core_distance.shape)
        return pen * falloff(core_distance, self.falloff_radii[i], kind=self.falloff_kind)

    def _profile_owner(self, profiles, contrib, pen):
        total = contrib.max(axis=0)
        column = (-1,) + (1,) * (profiles.ndim - 1)  # (K, 1, ...) against (K, ...)
        with np.errstate(invalid="ignore"):
            gap = profiles - pen.reshape(column) + total
        scale = PROFILE_CONTACT_TOL * max(float(pen.max()), 1e-300)
        touching = (gap <= scale) & (pen > 0).reshape(column)
        best = np.argmin(np.where(touching, gap, np.inf), axis=0)
        return np.where(touching.any(axis=0), best, -1)

    # -- at points -------------------------------------------------------------------------
    def at(self, fld: DepthField, xy):
        n = xy.shape[0]
        k = len(self.indenters)
        if not (fld.penetration > 0).any():
            return np.zeros((n, k)), np.full(n, -1)
        if self.method == "closed_form":
            u, owner = self._closed_form(xy, fld.penetration)
            return u[:, None], owner
        if self.method == "profile":
            contrib = np.stack(
                [
                    self._profile_contribution(i, ind.core_distance(xy), fld.penetration[i])
                    for i, ind in enumerate(self.indenters)
                ]
            )
            profiles = np.stack([ind.profile(xy) for ind in self.indenters])
            owner = self._profile_owner(profiles, contrib, fld.penetration)
            return contrib.T, owner
        contrib = np.stack([self.grid.sample(fld.contributions[i], xy) for i in range(k)], axis=1)
        owner = np.rint(self.grid.sample(fld.owner.astype(np.float64), xy, order=0)).astype(
            np.int64
        )
        return contrib, owner
