"""Self-contained HTML reports of an analysis or of a sequence of frames.

One file, nothing beside it: the summary tables, every figure of
:mod:`curvskel.viz.plot` as an embedded PNG, and an interactive 3-D view
(plotly.js, inlined) of the cloud coloured by curvature, level, deformation
or height with the skeleton paths drawn, rotatable and zoomable. It opens
offline from a ``file://`` URL and makes no network request.

A report is built from an :class:`~curvskel.Analysis` or from a result folder
written by :func:`curvskel.io.output.write_results` (``analysis.json`` and
``points.npz``), without running the analysis again.

Needs matplotlib and plotly: ``pip install 'curvskel[report]'``.
"""

from __future__ import annotations

import base64
import io
import json
import os
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import OutputError
from ..io._atomic import atomic_write
from ._plot_data import ResultView, as_view
from ._plot_style import display_units
from ._report_html import (
    VIEWER_JS,
    esc,
    figure,
    inline_script,
    json_script,
    key_values,
    page,
    table,
)
from ._report_summary import deformation_table, lead, parameter_rows, summary_html, threshold_rows
from ._report_view3d import MAX_VIEW_POINTS, scene_payload

__all__ = ["write_report", "write_sequence_report", "REPORT_NAME", "MAX_VIEW_POINTS",
           "SEQUENCE_VIEW_POINTS", "MIN_FRAME_VIEW_POINTS", "MAX_REPORT_DEFORMATIONS"]

#: File name of a report written into a result folder.
REPORT_NAME = "report.html"
#: A sequence report's 3-D view holds about this many points over all frames
#: (split evenly, at least ``MIN_FRAME_VIEW_POINTS`` per frame, a large
#: deformation's inside sampled too, its skeleton and boundary never; the
#: frame it opens on, the peak, gets up to ``MAX_VIEW_POINTS`` with every
#: deformation point), keeping a 60-frame report under 8 MB.
SEQUENCE_VIEW_POINTS = 100_000
MIN_FRAME_VIEW_POINTS = 1_500
#: Per-deformation figures are drawn for at most this many deformations.
MAX_REPORT_DEFORMATIONS = 12
_DPI = 100
_FRAME_DPI = 80


def _libraries():
    """matplotlib and plotly (optional dependencies); returns plotly.js."""
    try:
        import matplotlib  # noqa: F401
        import plotly.offline
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("curvskel.viz.report needs matplotlib and plotly; install them with "
                          "pip install 'curvskel[report]'") from exc
    return plotly.offline.get_plotlyjs()


def _figure(width, height):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _png(fig, dpi=_DPI) -> str:
    buf = io.BytesIO()
    # "tight" grows the canvas to hold legends placed beside the axes
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white", bbox_inches="tight", pad_inches=0.12)
    return base64.b64encode(buf.getvalue()).decode("ascii")


# --- figures -----------------------------------------------------------------------------------

def _figures(v: ResultView, vmax=None) -> list[str]:
    from . import plot

    out = []
    fig = _figure(13.5, 5.2)
    a1, a2 = fig.subplots(1, 2, width_ratios=[1.0, 1.25])
    plot.plot_curvature(v, ax=a1, vmax=vmax)
    plot.plot_levels(v, ax=a2)
    out.append(figure(_png(fig), "Left: the curvature c = λ0/(λ0+λ1+λ2) of every point (Eq. 5). Right: "
                      "the curvature levels (level curves, Eq. 6, Figs. 1-2b): level 0 is the flat "
                      "surface, the others bands of equal width in log-curvature.",
                      "curvature map and curvature levels"))
    fig = _figure(13.5, 4.4)
    a1, a2 = fig.subplots(1, 2)
    plot.plot_histogram(v, ax=a1, title="Curvature histogram")
    plot.plot_histogram(v, ax=a2, log=True, title="Curvature histogram (log scale)")
    out.append(figure(_png(fig), "The normalised curvature histogram H_P (Eq. 7, Fig. 2c) with Otsu's "
                      "threshold ε, the noise floor and the seed / boundary thresholds actually used; "
                      "the shaded bands are the curvature levels.", "curvature histogram"))
    fig = _figure(10.5, 6.4)
    plot.plot_deformations(v, ax=fig.add_subplot())
    out.append(figure(_png(fig), "Deformation footprints, boundary points, critical (maximum-curvature) "
                      "points and the curvature skeleton: minimum paths from the critical point to "
                      "the boundary (Fig. 3, left).", "deformations and skeletons"))
    for d in v.deformations[:MAX_REPORT_DEFORMATIONS]:
        fig = _figure(15.0, 4.9)
        a1, a2, a3 = fig.subplots(1, 3, width_ratios=[1.0, 1.0, 1.45])
        plot.plot_deformations(v, ax=a1, deformation=d.id, legend=False)
        plot.plot_paths(v, d.id, ax=a2, legend=False, title=f"Curvature along the {len(d.paths)} paths")
        plot.plot_paths(v, d.id, ax=a3, quantity="height", title="Height along the paths")
        out.append(figure(_png(fig), f"Deformation {d.id} ({d.kind}): its skeleton, and the curvature "
                          "and height profiles along each path (Fig. 3 right, Fig. 6). Line style = "
                          "group of paths, thick = dominant path.", f"deformation {d.id} profiles"))
    contacts = [(i, d.get("contact")) for i, d in enumerate(v.document.get("deformations", []))]
    for i, c in contacts[:MAX_REPORT_DEFORMATIONS]:
        if c and (c.get("pressure") or {}).get("per_modulus"):
            fig = _figure(6.8, 5.2)
            plot.plot_pressure(c, ax=fig.add_subplot())
            out.append(figure(_png(fig), f"Deformation {i}: contact pressure on its reference plane "
                              f"({c['indenter']['shape']}; closed form, or for another shape the "
                              "non-negative deconvolution of the displacement with the half-space's "
                              "influence coefficients; rigid frictionless indenter, small strain).",
                              f"deformation {i} contact pressure"))
    if len(v.deformations) > MAX_REPORT_DEFORMATIONS:
        out.append(f'<p class="note">{len(v.deformations) - MAX_REPORT_DEFORMATIONS} more deformations '
                   "are not drawn; their numbers are in the table above and in analysis.json.</p>")
    if v.level_cluster is not None:  # the paper mode's figures
        out += _paper_figures(v)
    return out


def _paper_figures(v: ResultView) -> list[str]:
    from . import plot

    fig = _figure(10.5, 6.0)
    plot.plot_level_clusters(v, ax=fig.add_subplot())
    out = [figure(_png(fig), "The paper mode's level curves as clusters (Eq. 6, Figs. 1, 2b): every "
                  "connected piece of one curvature level, coloured by its level (pieces of one level "
                  "told apart by shade).", "level-curve clusters")]
    for d in v.deformations[:MAX_REPORT_DEFORMATIONS]:
        fig = plot.plot_gradient_paths(v, d.id, fig=_figure(14.0, 5.0))
        out.append(figure(_png(fig), f"Deformation {d.id}: the transversal paths that follow the curvature "
                          "gradient from the critical point to the boundary where c = ε, on the curvature "
                          "map, and the curvature along them (Fig. 3); line style = branch group.",
                          f"deformation {d.id} gradient paths"))
    return out


def _frame_figure(v: ResultView, vmax: float) -> str:
    from . import plot

    fig = _figure(14.0, 4.3)
    a1, a2, a3 = fig.subplots(1, 3, width_ratios=[1.0, 1.0, 1.5])
    plot.plot_curvature(v, ax=a1, vmax=vmax)
    plot.plot_deformations(v, ax=a2, legend=False)
    if v.deformations:
        plot.plot_paths(v, v.deformations[0].id, ax=a3)
    else:
        a3.set_axis_off()
        a3.text(0.5, 0.5, "no deformation in this frame", ha="center", va="center", transform=a3.transAxes)
    return figure(_png(fig, _FRAME_DPI), "Curvature map, deformations with their skeletons, and the "
                  "curvature along the paths of the first deformation.", "frame overview")


# --- writing -----------------------------------------------------------------------------------

def _write_atomic(path: Path, text: str) -> Path:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write(path, lambda fh: fh.write(text), text=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report {str(path)!r}: {exc.strerror or exc}") from exc


def _target(path, default_dir: Path | None) -> Path:
    if path is None:
        if default_dir is None:
            raise ValueError("`path` is required when `source` is an Analysis (e.g. 'report.html'); "
                             "a result folder given as `source` gets its report.html by default")
        return default_dir / REPORT_NAME
    p = Path(path)
    if p.is_dir():
        return p / REPORT_NAME
    if p.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"`path` must be an .html file or an existing folder; got {str(p)!r}")
    return p


def _viewer(payload: dict, sequence: bool) -> str:
    modes = "".join(f'<option value="{m}">{m}</option>' for m in payload["modes"])
    ex = payload["exaggeration"]
    exag = ""
    if ex["axis"] is not None:
        opts = "".join(f'<option value="{f}">{"true scale" if f == 1 else f"× {f}"}</option>'
                       for f in ex["options"])
        exag = f'<label>height exaggeration <select id="cs-exag">{opts}</select></label>'
    frames = ""
    if sequence:
        n = len(payload["frames"])
        i = payload.get("initial_frame", 0)
        frames = (f'<label>frame <button id="cs-prev" type="button" aria-label="previous frame">◀</button>'
                  f'<input id="cs-frame" type="range" min="0" max="{n - 1}" step="1" value="{i}">'
                  '<button id="cs-next" type="button" aria-label="next frame">▶</button></label>'
                  '<button id="cs-play" type="button">play</button>'
                  f'<span id="cs-frame-label">{esc(payload["frames"][i]["label"])}</span>')
    shown = sum(f["n_shown"] for f in payload["frames"])
    total = sum(f["n_valid"] for f in payload["frames"])
    note = ("All points shown" if shown >= total else
            f"{shown:,} of {total:,} points shown (skeletons and boundaries kept, the rest sampled)")
    return (f'<div class="controls"><label>colour by <select id="cs-mode">{modes}</select></label>'
            f'{exag}{frames}</div><div id="cs-plot"></div>'
            f'<p class="note">Drag to rotate, scroll to zoom, right-drag to pan; click legend entries '
            f"to hide boundary points or skeletons. Red lines: skeleton paths; yellow diamonds: "
            f"critical points. {esc(note)}.</p>")


def _header(title: str, subtitle: str) -> str:
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"<header><h1>{esc(title)}</h1><p class=\"meta\">{esc(subtitle)} · curvskel {esc(__version__)}"
            f" · generated {when}</p><nav><a href=\"#summary\">summary</a><a href=\"#view3d\">3-D view</a>"
            f"<a href=\"#figures\">figures</a><a href=\"#parameters\">parameters</a></nav></header>")


def _parameters_block(doc: dict) -> str:
    brief = {k: doc.get(k) for k in ("input", "parameters", "thresholds", "reference_plane",
                                     "rejected_candidates", "timings_s")}
    text = json.dumps(brief, indent=1, default=str)
    return (f'<details><summary>everything the run used (from analysis.json)</summary>'
            f"<pre>{esc(text)}</pre></details>")


def write_report(source, path=None, *, max_points: int = MAX_VIEW_POINTS, title: str | None = None) -> Path:
    """Write a self-contained HTML report of one analysis.

    Parameters
    ----------
    source : Analysis or path
        An analysis, or a result folder written by
        :func:`curvskel.io.output.write_results` (its ``analysis.json`` and
        ``points.npz`` are read; nothing is recomputed).
    path : path, optional
        The ``.html`` file to write, or a folder (gets ``report.html``).
        Default: ``report.html`` inside the result folder ``source``;
        required when ``source`` is an Analysis.
    max_points : int
        Points in the 3-D view (display only: every deformation point is kept).
    title : str, optional

    Returns
    -------
    Path
        The report written. It is written to a temporary file and renamed,
        so an existing report is replaced only by a complete one.

    Raises
    ------
    ValueError
        ``path`` missing for an Analysis, or not an .html file / folder.
    FileNotFoundError, CloudFormatError
        A result folder that is missing or unreadable.
    OutputError
        The report cannot be written.

    Examples
    --------
    >>> from curvskel import analyze
    >>> from curvskel.simulate import dented_sheet
    >>> result = analyze(dented_sheet(size=(0.12, 0.12), rng=1).cloud)
    >>> import tempfile, pathlib
    >>> out = write_report(result, pathlib.Path(tempfile.mkdtemp()) / "report.html")
    >>> out.name, out.stat().st_size > 1_000_000
    ('report.html', True)
    """
    max_points = int(max_points)
    if max_points < 1:
        raise ValueError(f"`max_points` must be at least 1; got {max_points}")
    default_dir = None
    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        default_dir = p.parent if p.is_file() else p
    target = _target(path, default_dir)
    plotly_js = _libraries()
    v = as_view(source)
    title = title or "curvskel report"
    payload = scene_payload([v], [v.label], max_points=max_points)
    body = "\n".join([
        _header(title, v.label),
        '<section id="summary"><h2>Summary</h2>', summary_html(v), "</section>",
        '<section id="view3d"><h2>Interactive 3-D view</h2>', _viewer(payload, sequence=False), "</section>",
        '<section id="figures"><h2>Figures</h2>', *_figures(v), "</section>",
        '<section id="parameters"><h2>Parameters</h2>', _parameters_block(v.document), "</section>",
    ])
    scripts = "\n".join([inline_script(plotly_js), json_script("cs-data", payload), inline_script(VIEWER_JS)])
    return _write_atomic(target, page(f"{title}: {v.label}", body, scripts))


def _events_from(views, boundary, depth):
    present = [bool(v.deformations) for v in views]
    onset = next((i for i, p in enumerate(present) if p), None)
    peak = int(np.argmax(depth)) if np.any(depth > 0) else None
    release = None
    if peak is not None:
        release = next((i for i in range(peak + 1, len(views)) if not present[i]), None)
    return onset, peak, release


def _sequence_series(views: list[ResultView], series) -> dict:
    n = len(views)
    out: dict = {
        "frames": np.arange(n, dtype=float),
        "boundary_points": np.array([float(sum(d.boundary_indices.size for d in v.deformations)) for v in views]),
        "depth": np.array([max((abs(d.depth) for d in v.deformations), default=0.0) for v in views]),
        "area": np.array([float(sum(d.area for d in v.deformations)) for v in views]),
    }
    events = dict(zip(("onset", "peak", "release"),
                      _events_from(views, out["boundary_points"], out["depth"]), strict=True))
    if series is not None and callable(getattr(series, "series", None)):
        # a curvskel.sequence.SequenceAnalysis (or anything shaped like one)
        given = {"boundary_points": series.series("n_boundary"), "depth": series.series("max_depth"),
                 "area": series.series("total_area"), "onset": series.onset, "peak": series.peak,
                 "release": series.release, "contact": getattr(series, "contact", None)}
    elif isinstance(series, Mapping):
        unknown = set(series) - {"frames", "boundary_points", "depth", "area", "onset", "peak", "release",
                                 "contact"}
        if unknown:
            raise ValueError(f"`series` has unknown key(s) {sorted(unknown)}; use frames, boundary_points, "
                             "depth, area, onset, peak, release, contact")
        given = dict(series)
    elif series is None:
        given = {}
    else:
        raise TypeError(f"`series` must be a mapping or a SequenceAnalysis; got {type(series).__name__}")
    for key in ("frames", "boundary_points", "depth", "area"):
        if key in given:
            arr = np.asarray(given[key], dtype=float).reshape(-1)
            if arr.size != n:
                raise ValueError(f"`series[{key!r}]` must have one value per frame ({n}); got {arr.size}")
            out[key] = arr
    for key in ("onset", "peak", "release"):
        out[key] = given[key] if key in given else events[key]
    out["contact"] = given.get("contact")  # sequence.json's contact block: the force-indentation curve
    return out


def _strip_frames(n: int, s: dict, count: int) -> list[int]:
    pick = {int(s[k]) for k in ("onset", "peak") if s[k] is not None and 0 <= int(s[k]) < n}
    for i in np.linspace(0, n - 1, min(count, n)).round().astype(int):
        if len(pick) >= count:
            break
        pick.add(int(i))
    return sorted(pick)


def write_sequence_report(frames, path, *, series=None, max_points: int | None = None,
                          frame_figures: bool = True, strip_frames: int = 6,
                          title: str | None = None) -> Path:
    """Write a self-contained HTML report of a sequence of frames.

    Parameters
    ----------
    frames : sequence of (label, Analysis or path)
        The per-frame results in time order; a path is a result folder
        written by :func:`curvskel.io.output.write_results`.
    path : path
        The ``.html`` file to write (or a folder: ``report.html`` in it).
    series : SequenceAnalysis or mapping, optional
        The sequence charts' data: a :class:`curvskel.sequence.SequenceAnalysis`
        (its boundary-point, depth and area series and its onset / peak /
        release), or a mapping with any of ``frames``, ``boundary_points``,
        ``depth``, ``area``, ``onset``, ``peak``, ``release`` and ``contact``
        (``sequence.json``'s contact block: the force-indentation chart). Whatever is not
        given is computed from the frames: boundary points and area summed
        over the deformations, depth the largest |depth|, onset the first
        frame with a deformation, peak the deepest, release the first frame
        after the peak without one.
    max_points : int, optional
        Points per frame in the 3-D view; default ``SEQUENCE_VIEW_POINTS``
        split over the frames (at least 5 000, at most ``MAX_VIEW_POINTS``).
    frame_figures : bool
        Draw an overview figure per frame (shown with its frame).
    strip_frames : int
        Frames in the strip of curvature maps (Fig. 4).
    title : str, optional

    Returns
    -------
    Path

    Examples
    --------
    With :mod:`curvskel.sequence`::

        seq = analyze_sequence(clouds, keep_analyses=True)
        write_sequence_report([(f.label, a) for f, a in zip(seq.frames, seq.analyses)],
                              "sequence.html", series=seq)
    """
    items = list(frames)
    if not items:
        raise ValueError("`frames` is empty; give at least one (label, analysis) pair")
    for i, item in enumerate(items):
        if not (isinstance(item, tuple) and len(item) == 2):
            raise TypeError(f"`frames[{i}]` must be a (label, Analysis or result folder) pair; "
                            f"got {type(item).__name__}")
    target = _target(path, None)
    plotly_js = _libraries()
    from . import plot

    labels = [str(label) for label, _ in items]
    views = [as_view(src) for _, src in items]
    n = len(views)
    per_frame = max_points if max_points is not None else min(MAX_VIEW_POINTS,
                                                              max(MIN_FRAME_VIEW_POINTS, SEQUENCE_VIEW_POINTS // n))
    s = _sequence_series(views, series)
    # open on the frame of the largest |depth| (where something happens), not on frame 0
    initial = int(s["peak"]) if s["peak"] is not None and 0 <= int(s["peak"]) < n else 0
    budget = [per_frame] * n
    if max_points is None:
        budget[initial] = MAX_VIEW_POINTS
    units = views[0].units
    vmax = max((float(np.nanmax(v.curvature)) for v in views if np.isfinite(v.curvature).any()), default=1.0)

    charts = []
    fig = _figure(9.0, 7.4)
    plot.plot_sequence(s["frames"], boundary_points=s["boundary_points"], depth=s["depth"], area=s["area"],
                       onset=s["onset"], peak=s["peak"], release=s["release"], units=units, fig=fig)
    charts.append(figure(_png(fig), "Boundary points, depth and footprint area of the deformations in "
                         "every frame, with the contact onset, peak and release (Fig. 5).",
                         "sequence chart"))
    stiffness = (s["contact"] or {}).get("stiffness")
    if stiffness:
        fig = _figure(7.5, 5.0)
        plot.plot_force_indentation(stiffness, ax=fig.add_subplot())
        charts.append(figure(_png(fig), "The measured force against the contact's indentation in every frame "
                             "with a force, and the fitted law (F ∝ δ^1.5 for a sphere, ∝ δ for a flat "
                             "punch) with the plane-strain modulus E* and its confidence interval.",
                             "force-indentation curve"))
    picked = _strip_frames(n, s, strip_frames)
    fig = _figure(min(2.6 * len(picked) + 1.6, 17.0), 3.4)
    plot.plot_strip([views[i] for i in picked], [labels[i] for i in picked], fig=fig, vmax=vmax)
    charts.append(figure(_png(fig), "Curvature maps of selected frames on one colour scale (Fig. 4).",
                         "curvature maps over the sequence"))

    du = display_units(units)
    event_of: dict = {}
    for key in ("onset", "peak", "release"):
        if s[key] is not None:
            event_of.setdefault(int(s[key]), []).append(key)
    rows = [[i, labels[i], len(v.deformations), f"{s['boundary_points'][i]:.0f}",
             f"{s['depth'][i] * du['length'][1]:.2f}" if units == "m" else f"{s['depth'][i]:.4g}",
             f"{s['area'][i] * du['area'][1]:.2f}" if units == "m" else f"{s['area'][i]:.4g}",
             ", ".join(event_of.get(i, []))] for i, v in enumerate(views)]
    frames_table = table(["frame", "label", "deformations", "boundary points",
                          f"depth [{du['length'][0]}]", f"area [{du['area'][0]}]", "event"], rows,
                         numeric=(0, 2, 3, 4, 5))
    events = ", ".join(f"{k} at frame {s[k]}" for k in ("onset", "peak", "release") if s[k] is not None)
    overview = f"{n} frames; " + (events if events else "no deformation in any frame") + "."

    panels = []
    for i, v in enumerate(views):
        content = [f"<h3>Frame {i}: {esc(labels[i])}</h3>", f'<p class="lead">{esc(lead(v))}</p>',
                   deformation_table(v) if v.deformations else ""]
        if frame_figures:
            content.append(_frame_figure(v, vmax))
        hidden = "" if i == initial else " hidden"
        panels.append(f'<div class="frame-panel" data-frame="{i}"{hidden}>' + "".join(content) + "</div>")

    payload = scene_payload(views, [f"{i}: {lab}" for i, lab in enumerate(labels)], max_points=budget,
                            initial_frame=initial, compact=True)
    title = title or "curvskel sequence report"
    body = "\n".join([
        _header(title, f"{n} frames · {views[0].label}"),
        f'<section id="summary"><h2>Summary</h2><p class="lead">{esc(overview)}</p>', frames_table, "</section>",
        '<section id="figures"><h2>Sequence charts</h2>', *charts, "</section>",
        '<section id="view3d"><h2>Interactive 3-D view, frame by frame</h2>', _viewer(payload, sequence=True),
        '<p class="note">The slider also switches the frame summary below.</p>', *panels, "</section>",
        '<section id="parameters"><h2>Parameters</h2><p class="note">Of the first frame (the frames of a '
        "curvskel sequence share the scale and options; thresholds are each frame's own).</p>",
        '<div class="grid"><div><h3>Scale and parameters</h3>', key_values(parameter_rows(views[0])),
        "</div><div><h3>Thresholds (curvature)</h3>", key_values(threshold_rows(views[0])), "</div></div>",
        _parameters_block(views[0].document), "</section>",
    ])
    scripts = "\n".join([inline_script(plotly_js), json_script("cs-data", payload), inline_script(VIEWER_JS)])
    return _write_atomic(target, page(f"{title}: {n} frames", body, scripts))
