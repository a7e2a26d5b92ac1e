"""The survey-wide files of a tiled run: its outlines (``deformations.geojson``, ``outlines.csv``,
``deformations.prj``) and its report, in the survey's own coordinates.

Every tile traces the outline of each deformation it owns on its window's
points (the footprint and the few spacings around it, inside the window),
as an untiled run traces it on the whole cloud; the client writes them all
into one GeoJSON, with the LAS header's CRS (:mod:`curvskel.io._crs`). The
report is the untiled report (:func:`curvskel.viz.report.write_report`) of a
view of the survey decimated for display: one point in ``ceil(n / MAX_VIEW_POINTS)``
and every point a deformation names, with the survey's curvature histogram.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["write_outlines", "write_survey_report", "pop_features"]


def pop_features(deformations: list) -> list:
    """The outline Features the tiles put on their deformations (taken off them), numbered as they are."""
    feats = []
    for d in deformations:
        f = d.pop("feature", None)
        if f is None:
            continue
        f["id"] = d["id"]
        f["properties"]["id"] = d["id"]
        f["properties"]["tile"] = d["tile"]
        feats.append(f)
    return feats


def _csv(features: list, units: str) -> str:
    from ..io._tables import csv_text, unit_headers

    rows = []
    for f in features:
        g = f["geometry"]
        polys = [g["coordinates"]] if g["type"] == "Polygon" else g["coordinates"]
        uv_polys = f["properties"]["rings_uv"]
        ring = 0
        for poly, uv_poly in zip(polys, uv_polys, strict=True):
            for j, (r, q) in enumerate(zip(poly, uv_poly, strict=True)):
                for k, (p, w) in enumerate(
                    zip(r[:-1], q[:-1], strict=True)
                ):  # closed rings: not the last twice
                    rows.append(
                        {
                            "deformation": f["id"],
                            "ring": ring,
                            "hole": j > 0,
                            "vertex": k,
                            "x": p[0],
                            "y": p[1],
                            "z": p[2],
                            "u": w[0],
                            "v": w[1],
                        }
                    )
                ring += 1
    headers = unit_headers({c: 1 for c in ("x", "y", "z", "u", "v")}, units)
    if not rows:
        return (
            ",".join(["deformation", "ring", "hole", "vertex"] + [headers[c] for c in "xyzuv"])
            + "\n"
        )
    return csv_text(rows, headers=headers)


def write_outlines(stage, features: list, units: str, version: str, las_source=None) -> list[Path]:
    """``deformations.geojson`` and ``outlines.csv`` of every deformation into ``stage``, and
    ``deformations.prj`` when the LAS/LAZ input's header declares a CRS that can be written as WKT."""
    from ..io._crs import geojson_crs, las_crs, prj_text
    from ..io._outlines import feature_collection

    stage = Path(stage)
    crs = las_crs(las_source) if las_source is not None else None
    (stage / "deformations.geojson").write_text(
        feature_collection(features, units, version, geojson_crs(crs)), encoding="utf-8"
    )
    (stage / "outlines.csv").write_text(_csv(features, units), encoding="utf-8")
    written = [stage / "deformations.geojson", stage / "outlines.csv"]
    prj = prj_text(crs)
    if prj:
        (stage / "deformations.prj").write_text(prj, encoding="utf-8")
        written.append(stage / "deformations.prj")
    return written


def _remap(d: dict, gid: np.ndarray) -> dict:
    """A deformation entry with its survey indices turned into rows of the sample ``gid`` (sorted)."""

    def rows(v):
        v = np.asarray(v, dtype=np.int64)
        return np.searchsorted(gid, v).tolist()

    out = dict(
        d,
        boundary_indices=rows(d["boundary_indices"]),
        critical_point=dict(d["critical_point"], index=rows([d["critical_point"]["index"]])[0]),
        paths=[dict(p, indices=rows(p["indices"])) for p in d.get("paths", [])],
    )
    out.pop("footprint", None)
    return out


def write_survey_report(path, tiled, assembled: dict, plan, n_levels: int) -> Path:
    """``report.html`` of a tiled run from its decimated sample (``assembled["sample"]``)."""
    from ..core.levels import level_edges
    from ..viz._plot_data import _build
    from ..viz._report_view3d import MAX_VIEW_POINTS
    from ..viz.report import write_report

    s = assembled["sample"]
    counts, edges, n_defined = assembled["histogram"]
    top = float(edges[-1])
    params: dict = next((r["parameters"] for r in tiled.tiles if r.get("parameters")), {})
    n = tiled.grid.n_points
    step = max(1, -(-n // MAX_VIEW_POINTS))
    doc = {
        "curvskel_version": tiled.parameters["curvskel_version"],
        "input": {
            "source": tiled.parameters["input"].get("source"),
            "n_points": n,
            "n_valid": n,
            "units": "m",
            "organized": False,
        },
        "parameters": {**params, **{k: v for k, v in tiled.parameters.items() if k != "input"}},
        "thresholds": {
            "otsu": None,
            "noise_floor": None,
            "seed_floor": None,
            "seed": plan.seed_threshold,
            "boundary": plan.boundary_threshold,
            "levels": level_edges(np.array([top]), plan.boundary_threshold, n_levels).tolist(),
        },
        "histogram": {"edges": edges.tolist(), "density": (counts / max(n_defined, 1)).tolist()},
        "reference_plane": {
            "origin": plan.plane.origin.tolist(),
            "normal": plan.plane.normal.tolist(),
        },
        "timings_s": tiled.timings,
        "deformations": [_remap(d, s["gid"]) for d in tiled.deformations],
    }
    doc = json.loads(json.dumps(doc, default=float))
    view = _build(doc, {k: v for k, v in s.items() if k != "gid"}, "tiled survey")
    title = (
        f"curvskel survey report: {len(tiled.tiles)} tiles of {tiled.grid.size:g} m; the map shows one "
        f"point in {step} and every point of a deformation"
    )
    return write_report(view, path, title=title)
