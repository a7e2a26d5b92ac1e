"""The report's figures: every figure of :mod:`curvskel.viz.plot` drawn for a report and
embedded as a PNG, with its caption (an analysis, the paper mode's, a frame's overview, a
sequence's charts)."""

from __future__ import annotations

import base64
import io

import numpy as np

from ._plot_data import ResultView
from ._report_html import figure

__all__ = ["analysis_figures", "frame_figure", "sequence_charts", "MAX_REPORT_DEFORMATIONS"]

#: Per-deformation figures are drawn for at most this many deformations.
MAX_REPORT_DEFORMATIONS = 12
_DPI = 100
_FRAME_DPI = 80


def _canvas(width, height):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _png(fig, dpi=_DPI) -> str:
    buf = io.BytesIO()
    # "tight" grows the canvas to hold legends placed beside the axes
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white", bbox_inches="tight", pad_inches=0.12)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def analysis_figures(v: ResultView, vmax=None) -> list[str]:
    """The figures of one analysis's report, each with its caption (the paper mode's too)."""
    from . import plot

    out = []
    fig = _canvas(13.5, 5.2)
    a1, a2 = fig.subplots(1, 2, width_ratios=[1.0, 1.25])
    plot.plot_curvature(v, ax=a1, vmax=vmax)
    plot.plot_levels(v, ax=a2)
    out.append(
        figure(
            _png(fig),
            "Left: the curvature c = λ0/(λ0+λ1+λ2) of every point (Eq. 5). Right: "
            "the curvature levels (level curves, Eq. 6, Figs. 1-2b): level 0 is the flat "
            "surface, the others bands of equal width in log-curvature.",
            "curvature map and curvature levels",
        )
    )
    fig = _canvas(13.5, 4.4)
    a1, a2 = fig.subplots(1, 2)
    plot.plot_histogram(v, ax=a1, title="Curvature histogram")
    plot.plot_histogram(v, ax=a2, log=True, title="Curvature histogram (log scale)")
    out.append(
        figure(
            _png(fig),
            "The normalised curvature histogram H_P (Eq. 7, Fig. 2c) with Otsu's "
            "threshold ε, the noise floor and the seed / boundary thresholds actually used; "
            "the shaded bands are the curvature levels.",
            "curvature histogram",
        )
    )
    fig = _canvas(10.5, 6.4)
    plot.plot_deformations(v, ax=fig.add_subplot())
    out.append(
        figure(
            _png(fig),
            "Deformation footprints, boundary points, critical (maximum-curvature) "
            "points and the curvature skeleton: minimum paths from the critical point to "
            "the boundary (Fig. 3, left).",
            "deformations and skeletons",
        )
    )
    for d in v.deformations[:MAX_REPORT_DEFORMATIONS]:
        fig = _canvas(15.0, 4.9)
        a1, a2, a3 = fig.subplots(1, 3, width_ratios=[1.0, 1.0, 1.45])
        plot.plot_deformations(v, ax=a1, deformation=d.id, legend=False)
        plot.plot_paths(
            v, d.id, ax=a2, legend=False, title=f"Curvature along the {len(d.paths)} paths"
        )
        plot.plot_paths(v, d.id, ax=a3, quantity="height", title="Height along the paths")
        out.append(
            figure(
                _png(fig),
                f"Deformation {d.id} ({d.kind}): its skeleton, and the curvature "
                "and height profiles along each path (Fig. 3 right, Fig. 6). Line style = "
                "group of paths, thick = dominant path; flat / smooth / steep in the legend "
                "is the steepest height slope along the path.",
                f"deformation {d.id} profiles",
            )
        )
    contacts = [(i, d.get("contact")) for i, d in enumerate(v.document.get("deformations", []))]
    for i, c in contacts[:MAX_REPORT_DEFORMATIONS]:
        if c and (c.get("pressure") or {}).get("per_modulus"):
            fig = _canvas(6.8, 5.2)
            plot.plot_pressure(c, ax=fig.add_subplot())
            out.append(
                figure(
                    _png(fig),
                    f"Deformation {i}: contact pressure on its reference plane "
                    f"({c['indenter']['shape']}; closed form, or for another shape the "
                    "non-negative deconvolution of the displacement with the half-space's "
                    "influence coefficients; rigid frictionless indenter, small strain).",
                    f"deformation {i} contact pressure",
                )
            )
    if len(v.deformations) > MAX_REPORT_DEFORMATIONS:
        out.append(
            f'<p class="note">{len(v.deformations) - MAX_REPORT_DEFORMATIONS} more deformations '
            "are not drawn; their numbers are in the table above and in analysis.json.</p>"
        )
    if v.level_cluster is not None:  # the paper mode's figures
        out += _paper_figures(v)
    return out


def _paper_figures(v: ResultView) -> list[str]:
    from . import plot

    fig = _canvas(10.5, 6.0)
    plot.plot_level_clusters(v, ax=fig.add_subplot())
    out = [
        figure(
            _png(fig),
            "The paper mode's level curves as clusters (Eq. 6, Figs. 1, 2b): every "
            "connected piece of one curvature level, coloured by its level (pieces of one level "
            "told apart by shade).",
            "level-curve clusters",
        )
    ]
    for d in v.deformations[:MAX_REPORT_DEFORMATIONS]:
        fig = plot.plot_gradient_paths(v, d.id, fig=_canvas(14.0, 5.0))
        out.append(
            figure(
                _png(fig),
                f"Deformation {d.id}: the transversal paths that follow the curvature "
                "gradient from the critical point to the boundary where c = ε, on the curvature "
                "map, and the curvature along them (Fig. 3); line style = branch group. "
                + _reading_text(d.paper or {}, "gradient paths"),
                f"deformation {d.id} gradient paths",
            )
        )
        minimum = (d.paper or {}).get("minimum_paths")
        if minimum is None:  # a result folder of an older curvskel
            continue
        fig = plot.plot_gradient_paths(v, d.id, fig=_canvas(14.0, 5.0), paths="minimum")
        out.append(
            figure(
                _png(fig),
                f"Deformation {d.id}: the minimum (Dijkstra) paths from the critical point to "
                "the boundary, read as Sect. 4.1 reads them: the level curves they cross and "
                "the curvature along them; line style = branch group. "
                + _reading_text(minimum, "minimum paths"),
                f"deformation {d.id} minimum paths",
            )
        )
    return out


def _reading_text(reading: dict, name: str) -> str:
    """One sentence of Sect. 4.1's reading of a set of paths: branches and curvature-slope classes."""
    classes = reading.get("slope_classes")
    if classes is None:
        classes = {"flat": 0, "smooth": 0, "steep": 0}
        for p in reading.get("transversal_paths", []):
            classes[p["slope_class"]] = classes.get(p["slope_class"], 0) + 1
    counts = ", ".join(f"{n} {k}" for k, n in classes.items() if n)
    return (
        f"The {name}: {reading.get('n_branches', 0)} branch(es) in "
        f"{reading.get('n_groups', 0)} group(s); curvature slope {counts or 'not read'} "
        "(the curvature lost per neighbourhood radius, a different quantity from the height "
        "slope of the profiles above)."
    )


def frame_figure(v: ResultView, vmax: float) -> str:
    """A frame's overview in a sequence report: its curvature map, deformations and paths."""
    from . import plot

    fig = _canvas(14.0, 4.3)
    a1, a2, a3 = fig.subplots(1, 3, width_ratios=[1.0, 1.0, 1.5])
    plot.plot_curvature(v, ax=a1, vmax=vmax)
    plot.plot_deformations(v, ax=a2, legend=False)
    if v.deformations:
        plot.plot_paths(v, v.deformations[0].id, ax=a3)
    else:
        a3.set_axis_off()
        a3.text(
            0.5,
            0.5,
            "no deformation in this frame",
            ha="center",
            va="center",
            transform=a3.transAxes,
        )
    return figure(
        _png(fig, _FRAME_DPI),
        "Curvature map, deformations with their skeletons, and the "
        "curvature along the paths of the first deformation.",
        "frame overview",
    )


def _strip_frames(n: int, s: dict, count: int) -> list[int]:
    pick = {int(s[k]) for k in ("onset", "peak") if s[k] is not None and 0 <= int(s[k]) < n}
    for i in np.linspace(0, n - 1, min(count, n)).round().astype(int):
        if len(pick) >= count:
            break
        pick.add(int(i))
    return sorted(pick)


def sequence_charts(
    views: list[ResultView],
    labels: list[str],
    s: dict,
    *,
    vmax: float,
    units: str,
    strip_frames: int,
) -> list[str]:
    """The charts of a sequence report: boundary points, depth and area over the frames (Fig. 5),
    the force-indentation curve when ``s`` has a stiffness fit, and the strip of the curvature
    maps of ``strip_frames`` frames (Fig. 4); ``s`` is :func:`~._report_series.sequence_series`."""
    from . import plot

    n = len(views)
    charts = []
    fig = _canvas(9.0, 7.4)
    plot.plot_sequence(
        s["frames"],
        boundary_points=s["boundary_points"],
        depth=s["depth"],
        area=s["area"],
        onset=s["onset"],
        peak=s["peak"],
        release=s["release"],
        units=units,
        fig=fig,
    )
    charts.append(
        figure(
            _png(fig),
            "Boundary points, depth and footprint area of the deformations in "
            "every frame, with the contact onset, peak and release (Fig. 5).",
            "sequence chart",
        )
    )
    stiffness = (s["contact"] or {}).get("stiffness")
    if stiffness:
        fig = _canvas(7.5, 5.0)
        plot.plot_force_indentation(stiffness, ax=fig.add_subplot())
        charts.append(
            figure(
                _png(fig),
                "The measured force against the contact's indentation in every frame "
                "with a force, and the fitted law (F ∝ δ^1.5 for a sphere, ∝ δ for a flat "
                "punch) with the plane-strain modulus E* and its confidence interval.",
                "force-indentation curve",
            )
        )
    picked = _strip_frames(n, s, strip_frames)
    fig = _canvas(min(2.6 * len(picked) + 1.6, 17.0), 3.4)
    plot.plot_strip([views[i] for i in picked], [labels[i] for i in picked], fig=fig, vmax=vmax)
    charts.append(
        figure(
            _png(fig),
            "Curvature maps of selected frames on one colour scale (Fig. 4).",
            "curvature maps over the sequence",
        )
    )
    return charts
