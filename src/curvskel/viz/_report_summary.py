"""The summary tables of the HTML report: input, scale, thresholds and deformations, with units."""

from __future__ import annotations

import numpy as np

from ._plot_data import ResultView
from ._plot_style import display_units
from ._report_html import esc, key_values, table

__all__ = [
    "fmt",
    "lead",
    "deformation_table",
    "parameter_rows",
    "threshold_rows",
    "summary_html",
    "surface_section",
]


def fmt(value, unit_kind: str, units: str, *, sign: bool = True) -> str:
    """A length / area / volume in display units, like :meth:`Analysis.summary`."""
    if value is None or not np.isfinite(value):
        return "–"
    unit, factor = display_units(units)[unit_kind]
    v = value * factor
    text = f"{v:.2f}" if units == "m" else f"{v:.4g}"
    return (text if sign else text.lstrip("-")) + f" {unit}"


def _num(value, digits=".3g") -> str:
    return "–" if value is None or not np.isfinite(value) else format(value, digits)


def _deformation_rows(v: ResultView):
    u = v.units
    rows = []
    for d in v.deformations:
        rows.append(
            [
                d.id,
                d.kind,
                fmt(d.depth, "length", u).split(" ")[0],
                fmt(d.area, "area", u).split(" ")[0],
                fmt(d.volume, "volume", u).split(" ")[0],
                d.indices.size,
                d.boundary_indices.size,
                len(d.paths),
                ", ".join(map(str, d.dominant_paths)) or "–",
                f"{'homogeneous' if d.homogeneous else 'heterogeneous'} ({_num(d.length_cv, '.2f')})",
            ]
        )
    return rows


def deformation_table(v: ResultView) -> str:
    if not v.deformations:
        return '<p class="lead">No deformation: nothing stands out of the surface noise.</p>'
    du = display_units(v.units)
    headers = [
        "id",
        "kind",
        f"depth [{du['length'][0]}]",
        f"area [{du['area'][0]}]",
        f"volume [{du['volume'][0]}]",
        "points",
        "boundary points",
        "paths",
        "dominant paths",
        "shape (path length CV)",
    ]
    return table(headers, _deformation_rows(v), numeric=(0, 2, 3, 4, 5, 6, 7))


def lead(v: ResultView) -> str:
    u = v.units
    n = len(v.deformations)
    if not n:
        why = v.document.get("why_nothing")
        return (
            f"No deformation found: {why}."
            if why
            else "No deformation found: nothing stands out of the surface noise."
        )
    parts = [
        f"{d.kind} {fmt(d.depth, 'length', u, sign=False)} deep, {fmt(d.area, 'area', u)}"
        for d in v.deformations[:6]
    ]
    more = f" and {n - 6} more" if n > 6 else ""
    return f"{n} deformation{'s' if n > 1 else ''} found: " + "; ".join(parts) + more + "."


def _input_rows(v: ResultView):
    i = v.input
    structure = (
        f"organized {i['shape'][0]} × {i['shape'][1]}" if i.get("organized") else "unstructured"
    )
    if i.get("decimation", 1) > 1:
        structure += f", 1 pixel in {i['decimation']} × {i['decimation']} of the sensor grid"
    rows = [
        ("source", i.get("source") or v.origin),
        ("points", f"{i['n_valid']} valid of {i['n_points']}"),
        ("structure", structure),
        ("units", i.get("units", "m")),
    ]
    if i.get("fields"):
        rows.append(("extra fields", ", ".join(i["fields"])))
    if i.get("viewpoint") is not None:
        rows.append(("viewpoint", ", ".join(f"{x:.4g}" for x in i["viewpoint"])))
    o = v.parameters.get("orientation")
    if o:
        side = (
            f"faces {', '.join(f'{x:.4g}' for x in o['viewpoint'])}"
            if o.get("viewpoint") is not None
            else f"up {', '.join(f'{x:.3g}' for x in o['up'])}"
        )
        rows.append(("which side is up", f"{side} (rule: {o['rule']})"))
    return rows


def surface_section(v: ResultView) -> str:
    """The scene's surfaces: the analysed ones in a table, the excluded ones counted."""
    doc, u = v.document, v.units
    surfaces = doc.get("surfaces") or []
    if len(surfaces) < 2 and not doc.get("n_outliers"):
        return ""
    du = display_units(u)
    rows = [
        [
            s["id"],
            s["n_points"],
            fmt(s["area"]["value"], "area", u).split(" ")[0],
            fmt((s.get("noise") or {}).get("value"), "length", u).split(" ")[0],
            fmt((s.get("radius") or {}).get("value"), "length", u).split(" ")[0],
            _num(s.get("seed_threshold")),
            s["n_deformations"],
        ]
        for s in surfaces
        if s["excluded"] is None
    ]
    excluded: dict[str, int] = {}
    for s in surfaces:
        if s["excluded"] is not None:
            excluded[s["excluded"]] = excluded.get(s["excluded"], 0) + 1
    note = ", ".join(f"{n} {why.replace('_', ' ')}" for why, n in excluded.items())
    outliers = doc.get("n_outliers") or 0
    tail = "; ".join(
        x
        for x in (
            f"surfaces not analysed: {note}" if note else "",
            f"{outliers} outlier points left out" if outliers else "",
        )
        if x
    )
    return (
        "<h3>Surfaces of the scene</h3>"
        + table(
            [
                "surface",
                "points",
                f"area [{du['area'][0]}]",
                f"noise [{du['length'][0]}]",
                f"scale [{du['length'][0]}]",
                "seed",
                "deformations",
            ],
            rows,
            numeric=(0, 1, 2, 3, 4, 5, 6),
        )
        + (f'<p class="note">{esc(tail)}.</p>' if tail else "")
    )


def parameter_rows(v: ResultView):
    p, u = v.parameters, v.units
    nb = p["neighborhood"]
    method = nb["method"]
    if method == "radius":
        scale = f"radius {fmt(nb['value'], 'length', u)}"
    elif method == "knn":
        scale = f"k = {nb['value']:g} nearest neighbours"
    else:
        scale = f"{method} {nb['value']:g}"
    choice = nb.get("choice") or {}
    if nb.get("automatic"):
        scale += (
            " (automatic"
            + (f", limited by {choice['limited_by']}" if choice.get("limited_by") else "")
            + ")"
        )
    rows: list[tuple[str, object]] = [
        ("neighbourhood", scale),
        ("neighbourhood reach", fmt(nb.get("reach"), "length", u)),
        ("median neighbourhood size", f"{nb.get('median_size', float('nan')):.0f} points"),
        ("point spacing", fmt(p.get("spacing"), "length", u)),
    ]
    if choice.get("noise") is not None:
        rows.append(("noise estimate", fmt(choice["noise"], "length", u)))
    adj = p.get("adjacency", {})
    leaf = adj.get("leaf")
    rows.append(
        ("adjacency", adj.get("method", "?") + (f", leaf {fmt(leaf, 'length', u)}" if leaf else ""))
    )
    rows += [
        ("histogram bins", p.get("bins")),
        ("curvature levels", p.get("n_levels")),
        ("paths per deformation", p.get("n_paths")),
        ("smallest deformation", f"{p.get('min_points')} points"),
        (
            "smallest depth",
            fmt(p["min_depth"], "length", u) if p.get("min_depth") else "3 × local noise",
        ),
        ("footprint fraction", p.get("footprint_fraction")),
    ]
    for key, name in (
        ("seed_threshold", "seed threshold given"),
        ("boundary_threshold", "boundary threshold given"),
    ):
        if p.get(key) is not None:
            rows.append((name, _num(p[key])))
    rows.append(("curvskel version", p.get("curvskel_version", "?")))
    return rows


def threshold_rows(v: ResultView):
    t = v.thresholds
    return [
        ("Otsu ε (histogram split)", _num(t.get("otsu"))),
        ("noise floor", _num(t.get("noise_floor"))),
        ("seed floor (noise rule)", _num(t.get("seed_floor"))),
        ("seed: a critical point reaches", _num(t.get("seed"))),
        ("boundary: regions grow down to", _num(t.get("boundary"))),
        ("level edges", ", ".join(_num(e) for e in t.get("levels", []))),
    ]


def summary_html(v: ResultView) -> str:
    doc = v.document
    parts = [
        f'<p class="lead">{esc(lead(v))}</p>',
        "<h3>Deformations</h3>",
        deformation_table(v),
        surface_section(v),
        '<div class="grid">',
        "<div><h3>Input</h3>" + key_values(_input_rows(v)),
        "<h3>Thresholds (curvature)</h3>" + key_values(threshold_rows(v)) + "</div>",
        "<div><h3>Scale and parameters</h3>" + key_values(parameter_rows(v)) + "</div>",
        "</div>",
    ]
    rejected = {k: n for k, n in (doc.get("rejected_candidates") or {}).items() if n}
    timings = doc.get("timings_s") or {}
    if rejected:
        parts.append(
            '<p class="note">Candidates rejected: '
            + esc(", ".join(f"{k.replace('_', ' ')} {n}" for k, n in rejected.items()))
            + ".</p>"
        )
    compile_s = doc.get("compile_s") or 0.0
    if timings:
        parts.append(
            '<p class="note">Run time: '
            + esc(", ".join(f"{k.replace('_', ' ')} {s:.2f} s" for k, s in timings.items()))
            + (
                esc(
                    f"; besides, {compile_s:.2f} s compiling the fast kernels (once per "
                    "installation: numba's cache keeps them)"
                )
                if compile_s >= 0.005
                else ""
            )
            + ".</p>"
        )
    return "\n".join(parts)
