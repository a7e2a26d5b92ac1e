"""The deformations' outlines as files: ``deformations.geojson`` and ``outlines.csv``.

The rings themselves are traced by :func:`curvskel.core.outline.outlines`;
this module only writes them (see the README's output files).
"""

from __future__ import annotations

import json

from numpy.typing import NDArray

from ..core.outline import Outline, outlines
from ._tables import csv_text, unit_headers

__all__ = ["outlines_csv", "outlines_geojson", "outline_feature", "feature_collection"]


def _closed(ring: NDArray) -> list:
    return [*ring.tolist(), ring[0].tolist()]


def outline_feature(d, o: Outline, units: str) -> dict:
    """The GeoJSON Feature of deformation ``d`` (a :class:`~curvskel.core.pipeline.Deformation`) and its outline ``o``."""
    polys = [[_closed(o.rings[i]) for i in poly] for poly in o.polygons]
    geometry = (
        {"type": "Polygon", "coordinates": polys[0]}
        if len(polys) == 1
        else {"type": "MultiPolygon", "coordinates": polys}
    )
    s = d.description
    return {
        "type": "Feature",
        "id": d.id,
        "geometry": geometry,
        "properties": {
            "id": d.id,
            "kind": s.kind,
            "units": units,
            "depth": s.depth,
            "area": s.area,
            "outline_area": o.area,
            "volume": s.volume,
            "n_points": int(d.region.indices.size),
            "centroid": s.centroid.tolist(),
            "plane": {
                "origin": o.plane.origin.tolist(),
                "normal": o.plane.normal.tolist(),
                "axes": o.plane.axes.tolist(),
            },
            "rings_uv": [[_closed(o.rings_uv[i]) for i in poly] for poly in o.polygons],
        },
    }


def feature_collection(feats: list, units: str, version, crs: dict | None = None) -> str:
    """The text of ``deformations.geojson`` holding ``feats``; ``crs``: the legacy (2008) ``crs`` member."""
    doc = {
        "type": "FeatureCollection",
        "name": "curvskel deformations",
        **({"crs": crs} if crs else {}),
        "curvskel_version": version,
        "units": units,
        "features": feats,
    }
    return json.dumps(doc, indent=1, allow_nan=False)


def outlines_geojson(analysis, found: list[Outline] | None = None) -> str:
    """``deformations.geojson``: a FeatureCollection, one Polygon (or MultiPolygon) Feature per deformation.

    Coordinates are the cloud's own x y z (a projected CRS for survey data,
    the sensor's frame otherwise; not longitude / latitude). Properties: id,
    kind, depth, area (sum of point areas), outline_area (the polygon on the
    plane), volume, n_points, units, the reference plane and the rings on it.
    """
    found = outlines(analysis) if found is None else found
    units = analysis.cloud.units
    feats = [
        outline_feature(d, o, units) for d, o in zip(analysis.deformations, found, strict=True)
    ]
    return feature_collection(feats, units, analysis.parameters.get("curvskel_version"))


def outlines_csv(analysis, found: list[Outline] | None = None) -> str:
    """``outlines.csv``: one row per ring vertex, in order (deformation, ring, hole, vertex, x y z, u v)."""
    found = outlines(analysis) if found is None else found
    rows = []
    for o in found:
        for poly in o.polygons:
            for j, ri in enumerate(poly):
                for k, (p, q) in enumerate(zip(o.rings[ri], o.rings_uv[ri], strict=True)):
                    rows.append(
                        {
                            "deformation": o.id,
                            "ring": ri,
                            "hole": j > 0,
                            "vertex": k,
                            "x": p[0],
                            "y": p[1],
                            "z": p[2],
                            "u": q[0],
                            "v": q[1],
                        }
                    )
    if not rows:
        header = ["deformation", "ring", "hole", "vertex"] + [
            unit_headers({c: 1}, analysis.cloud.units)[c] for c in ("x", "y", "z", "u", "v")
        ]
        return ",".join(header) + "\n"
    return csv_text(
        rows, headers=unit_headers({c: 1 for c in ("x", "y", "z", "u", "v")}, analysis.cloud.units)
    )
