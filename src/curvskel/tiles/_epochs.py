"""Two epochs in tiles: a reference scan bucketed into the scan's tiles, compared tile by tile.

``analyze_tiled(after, tile, reference=before, distance=...)`` cuts the
reference into the cells of the scan's tile grid in one chunked pass (LAZ
has no spatial index). Each tile reads the scan's window (its square and
halo, as without a reference) and the reference's over the window grown by
:func:`reference_margin` (the reference's own neighbourhood: the radius its
local surface, or M3C2's normals and cylinders, are measured at), so that
every point of the window that the tile's own points depend on sees all of
the reference it would see in one piece. The per-point measurement is the
one ``curvskel analyze SCAN --reference REF`` makes on one cloud
(:func:`curvskel.nominal.analyze_against`): ``"nearest"``, the point-to-plane
distance to the reference's local surface at the plan's radius;
``"m3c2"``, py4dgeo's M3C2 distance with its LoD95 and significance,
normals at the plan's radius, cylinders of about ``M3C2_POINTS`` points.
:func:`cut_reference` makes the cut (kept on resume) and the settings every tile gets.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._cut import TileGrid, cut_survey, read_cut, read_window, survey_identity

__all__ = [
    "cut_reference",
    "reference_margin",
    "epoch_settings",
    "tile_reference",
    "DISTANCES",
    "REFERENCE_CELLS",
]

#: The second epoch cut into the scan's cells, inside the work folder.
REFERENCE_CELLS = "reference_cells"

DISTANCES = ("nearest", "m3c2")


def _cylinder(plan) -> float:
    from ..nominal import M3C2_POINTS

    return float(min(plan.scale.radius, plan.scale.spacing * np.sqrt(M3C2_POINTS / np.pi)))


def epoch_settings(
    plan, grid: TileGrid, halo: float, distance: str, registration_error: float = 0.0
) -> dict:
    """What every tile measures the reference with (recorded in the result).

    M3C2's cylinders reach ``max_distance`` along the normal: a quarter of the
    survey's extent (as for one cloud), at most the halo (a change deeper than
    the halo is not a deformation of this surface, and every tile reads no
    more than its window).
    """
    if distance not in DISTANCES:
        raise ValueError(f"`distance` must be 'nearest' or 'm3c2'; got {distance!r}")
    out = {"distance": distance, "radius": float(plan.scale.radius)}
    if distance == "m3c2":
        extent = float(np.max(np.subtract(grid.hi, grid.lo)))
        out.update(
            cyl_radius=_cylinder(plan),
            normal_radius=float(plan.scale.radius),
            max_distance=float(min(0.25 * extent, halo)),
            registration_error=float(registration_error),
        )
    out["margin"] = reference_margin(plan, distance)
    return out


def reference_margin(plan, distance: str) -> float:
    """How far beyond the scan's window a tile reads the reference: the radius of the reference's
    local surface (``nearest``), or of M3C2's normals plus its cylinder (``m3c2``)."""
    return float(plan.scale.radius + (_cylinder(plan) if distance == "m3c2" else 0.0))


def tile_reference(cells, grid: TileGrid, rect, pts, plan, settings: dict, source=None):
    """The reference of a tile's window ``rect`` (its points ``pts``): ``(reference, fields)``, the
    reference :func:`curvskel.analyze` takes and the per-point measurements of ``pts``
    (``displacement``; with M3C2 ``m3c2_distance``, ``lod95``, ``significant``)."""
    m = settings["margin"]
    ref, _ = read_window(cells, grid, (rect[0] - m, rect[1] - m, rect[2] + m, rect[3] + m))
    if len(ref) == 0:
        raise ValueError("the reference holds no point over this tile")
    normal = plan.plane.normal
    if settings["distance"] == "nearest":
        from ..core.pipeline import reference_surface

        surface = reference_surface(ref, radius=settings["radius"], direction=normal, units="m")
        return surface, {"displacement": surface.displacement(pts)}
    from ..nominal._m3c2 import FixedDisplacement, m3c2_distances

    d, lod = m3c2_distances(
        pts,
        ref,
        cyl_radius=settings["cyl_radius"],
        normal_radius=settings["normal_radius"],
        max_distance=settings["max_distance"],
        orientation=normal,
        registration_error=settings["registration_error"],
    )
    with np.errstate(invalid="ignore"):
        significant = np.abs(d) > lod
    fixed = FixedDisplacement(pts[:1], normal[None], source, d)
    return fixed, {"displacement": d, "m3c2_distance": d, "lod95": lod, "significant": significant}


def cut_reference(
    reference,
    work: Path,
    grid: TileGrid,
    tile: float,
    identity: dict,
    plan,
    halo: float,
    distance: str,
    registration_error: float,
    resume: bool,
) -> dict:
    """The reference cut into the scan's cells (kept from an interrupted run of the same two epochs)
    and what every tile measures it with."""
    settings = epoch_settings(plan, grid, halo, distance, registration_error)
    if isinstance(reference, (str, os.PathLike)):
        if not Path(reference).is_file():
            raise ValueError(
                f"the reference {os.fspath(reference)!r} does not exist; give the other epoch's file"
            )
        if Path(reference).suffix.lower() in (".stl", ".obj", ".off", ".glb", ".gltf"):
            raise ValueError(
                "--tile compares two epochs of a survey (two clouds); measure against a mesh "
                "without --tile"
            )
    cells = work / REFERENCE_CELLS
    ref_identity = {**survey_identity(reference, tile), "scan": identity, "grid": grid.to_dict()}
    done = read_cut(cells, ref_identity) if resume else None
    ref_grid = (
        cut_survey(reference, cells, tile, ref_identity, grid=grid) if done is None else done[0]
    )
    source = str(reference) if isinstance(reference, (str, os.PathLike)) else "array"
    record = {
        "source": source,
        "n_points": ref_grid.n_points,
        **settings,
        "identity": {k: v for k, v in ref_identity.items() if k not in ("scan", "grid")},
    }
    return {"cells": str(cells), "settings": settings, "source": source, "record": record}
