"""How an :class:`~curvskel.core.result.Analysis` and its deformations show themselves: a short
``repr`` (a few lines, never the per-point arrays) and ``_repr_html_`` for notebooks (a table of
the deformations and, with matplotlib, the curvature map)."""

from __future__ import annotations

import base64
import html
import io

import numpy as np

#: Deformations listed in a repr; the rest are counted.
REPR_DEFORMATIONS = 5
#: Points drawn in a notebook's curvature map (a sample of the valid points beyond it).
MAP_POINTS = 60_000


def _lengths(units: str) -> tuple[float, str, str, str]:
    """Scale and names for depth, area and volume: metres shown as mm, cm², cm³."""
    if units == "m":
        return 1.0, "mm", "cm²", "cm³"
    return 0.0, units, f"{units}²", f"{units}³"


def _values(d, units: str) -> tuple[str, str, str]:
    s = d.description
    metric, lu, au, vu = _lengths(units)
    if metric:
        return f"{s.depth * 1e3:.2f} {lu}", f"{s.area * 1e4:.2f} {au}", f"{s.volume * 1e6:.2f} {vu}"
    return f"{s.depth:.4g} {lu}", f"{s.area:.4g} {au}", f"{s.volume:.4g} {vu}"


def deformation_line(d, units: str = "m") -> str:
    """One line: id, kind, depth, area, volume, points, paths."""
    depth, area, volume = _values(d, units)
    return (
        f"deformation {d.id}: {d.description.kind}, depth {depth}, area {area}, volume {volume}, "
        f"{d.region.indices.size} points, {len(d.description.paths)} paths"
    )


def deformation_repr(d) -> str:
    """``<Deformation 0: dent, depth -0.00785, ...>``; lengths in the cloud's units (not known here)."""
    s = d.description
    return (
        f"<Deformation {d.id}: {s.kind}, depth {s.depth:.4g}, area {s.area:.4g}, volume {s.volume:.4g} "
        f"(cloud units), {d.region.indices.size} points, {len(s.paths)} paths>"
    )


def _scale(analysis) -> str:
    nb = analysis.parameters.get("neighborhood", {})
    unit = f" {analysis.cloud.units}" if nb.get("method") == "radius" else ""
    auto = " (automatic)" if nb.get("automatic") else ""
    return f"{nb.get('method', '?')} {nb.get('value', float('nan')):g}{unit}{auto}"


def _heading(analysis) -> str:
    cloud = analysis.cloud
    kind = f"organized {'x'.join(map(str, cloud.shape))}" if cloud.organized else "unstructured"
    n = len(analysis.deformations)
    return (
        f"{n} deformation{'' if n == 1 else 's'} in {cloud.n_valid} valid points ({kind}), "
        f"neighbourhood {_scale(analysis)}, method {analysis.parameters.get('method', 'default')}"
    )


def analysis_repr(analysis) -> str:
    """A few lines: the counts, the scale, the first deformations (or why there is none)."""
    lines = [f"<Analysis: {_heading(analysis)}"]
    units = analysis.cloud.units
    for d in analysis.deformations[:REPR_DEFORMATIONS]:
        lines.append("  " + deformation_line(d, units))
    if len(analysis.deformations) > REPR_DEFORMATIONS:
        lines.append(f"  ... and {len(analysis.deformations) - REPR_DEFORMATIONS} more")
    if not analysis.deformations:
        lines.append("  no deformation: " + analysis.why_nothing())
    return "\n".join(lines) + ">"


def _table(analysis) -> str:
    units = analysis.cloud.units
    _, lu, au, vu = _lengths(units)
    head = "".join(
        f"<th>{html.escape(h)}</th>"
        for h in (
            "id",
            "kind",
            f"depth [{lu}]",
            f"area [{au}]",
            f"volume [{vu}]",
            "points",
            "paths",
        )
    )
    rows = []
    for d in analysis.deformations:
        depth, area, volume = (v.rsplit(" ", 1)[0] for v in _values(d, units))
        cells = (
            d.id,
            d.description.kind,
            depth,
            area,
            volume,
            d.region.indices.size,
            len(d.description.paths),
        )
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _curvature_png(analysis) -> str | None:
    """The curvature map seen from above (x, y), as base64 PNG; None without matplotlib."""
    try:
        from matplotlib.figure import Figure  # not pyplot: no backend chosen, no window
    except ImportError:
        return None
    pts, c = analysis.cloud.points, analysis.curvature.curvature
    keep = np.flatnonzero(analysis.cloud.valid & np.isfinite(c))
    if keep.size == 0:
        return None
    if keep.size > MAP_POINTS:
        keep = np.sort(np.random.default_rng(0).choice(keep, MAP_POINTS, replace=False))
    fig = Figure(figsize=(4.2, 3.4), dpi=80)
    ax = fig.add_subplot()
    order = keep[np.argsort(c[keep])]  # the high curvature drawn last, on top
    art = ax.scatter(pts[order, 0], pts[order, 1], c=c[order], s=2, cmap="viridis", linewidths=0)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [{analysis.cloud.units}]")
    ax.set_ylabel(f"y [{analysis.cloud.units}]")
    fig.colorbar(art, ax=ax, label="curvature")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def analysis_html(analysis) -> str:
    """A notebook's view: the heading, the deformations' table and the curvature map."""
    parts = [
        f"<div class='curvskel-analysis'><p><b>curvskel Analysis</b>: {html.escape(_heading(analysis))}</p>"
    ]
    if analysis.deformations:
        parts.append(_table(analysis))
    else:
        parts.append(f"<p>no deformation: {html.escape(analysis.why_nothing())}</p>")
    png = _curvature_png(analysis)
    if png is not None:
        parts.append(f"<img alt='curvature map' src='data:image/png;base64,{png}'/>")
    return "".join(parts) + "</div>"


def deformation_html(d) -> str:
    s = d.description
    cells = (
        ("kind", s.kind),
        ("depth", f"{s.depth:.4g}"),
        ("area", f"{s.area:.4g}"),
        ("volume", f"{s.volume:.4g}"),
        ("points", d.region.indices.size),
        ("paths", len(s.paths)),
        ("critical point", d.region.critical),
    )
    rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in cells
    )
    return (
        f"<div class='curvskel-deformation'><p><b>curvskel Deformation {d.id}</b> "
        f"(lengths in the cloud's units)</p><table>{rows}</table></div>"
    )


def _depth_text(depth: float, units: str) -> str:
    return f"{depth * 1e3:.3g} mm" if units == "m" else f"{depth:.4g} {units}"


def sequence_repr(seq) -> str:
    """One line for a :class:`~curvskel.sequence.SequenceAnalysis`: frames, events, tracks and
    the deepest deformation (never the per-frame records)."""
    units = seq.parameters.get("units", "m") or "m"
    deepest = max((f.max_depth for f in seq.frames if f.n_deformations), default=None, key=abs)
    parts = [
        f"{len(seq.frames)} frames"
        + (f" ({len(seq.skipped)} skipped)" if seq.skipped else "")
        + (" (interrupted)" if seq.interrupted else ""),
        f"onset {seq.onset}, peak {seq.peak}, release {seq.release}",
        f"{len(seq.tracks)} track{'s' if len(seq.tracks) != 1 else ''}",
    ]
    if deepest is not None:
        parts.append(f"deepest {_depth_text(deepest, units)}")
    return "<SequenceAnalysis: " + ", ".join(parts) + ">"


def sequence_html(seq) -> str:
    """A notebook's view of a sequence: its events and one row per frame with a deformation."""
    units = seq.parameters.get("units", "m") or "m"
    rows = "".join(
        f"<tr><td>{f.index}</td><td>{html.escape(str(f.label))}</td><td>{f.n_deformations}</td>"
        f"<td>{html.escape(_depth_text(f.max_depth, units))}</td><td>{f.n_boundary}</td></tr>"
        for f in seq.frames
        if f.n_deformations
    )
    head = "".join(
        f"<th>{h}</th>" for h in ("frame", "label", "deformations", "deepest", "boundary points")
    )
    return (
        f"<div class='curvskel-sequence'><p><b>curvskel SequenceAnalysis</b>: "
        f"{html.escape(sequence_repr(seq)[len('<SequenceAnalysis: ') : -1])}</p>"
        f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table></div>"
    )
