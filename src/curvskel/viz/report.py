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

import json
import os
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import OutputError
from ..io._atomic import atomic_write
from ._plot_data import as_view
from ._plot_style import display_units
from ._report_figures import (
    MAX_REPORT_DEFORMATIONS,
    analysis_figures,
    frame_figure,
    sequence_charts,
)
from ._report_html import (
    VIEWER_JS,
    esc,
    inline_script,
    json_script,
    key_values,
    page,
    table,
)
from ._report_series import sequence_series
from ._report_summary import deformation_table, lead, parameter_rows, summary_html, threshold_rows
from ._report_view3d import MAX_VIEW_POINTS, scene_payload

__all__ = [
    "write_report",
    "write_sequence_report",
    "REPORT_NAME",
    "MAX_VIEW_POINTS",
    "SEQUENCE_VIEW_POINTS",
    "MIN_FRAME_VIEW_POINTS",
    "MAX_REPORT_DEFORMATIONS",
]

#: File name of a report written into a result folder.
REPORT_NAME = "report.html"
#: A sequence report's 3-D view holds about this many points over all frames
#: (split evenly, at least ``MIN_FRAME_VIEW_POINTS`` per frame, a large
#: deformation's inside sampled too, its skeleton and boundary never; the
#: frame it opens on, the peak, gets up to ``MAX_VIEW_POINTS`` with every
#: deformation point), keeping a 60-frame report under 8 MB.
SEQUENCE_VIEW_POINTS = 100_000
MIN_FRAME_VIEW_POINTS = 1_500


def _libraries():
    """matplotlib and plotly (optional dependencies); returns plotly.js."""
    try:
        import matplotlib  # noqa: F401
        import plotly.offline
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "curvskel.viz.report needs matplotlib and plotly; install them with "
            "pip install 'curvskel[report]'"
        ) from exc
    return plotly.offline.get_plotlyjs()


def _write_atomic(path: Path, text: str) -> Path:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write(path, lambda fh: fh.write(text), text=True)
    except OSError as exc:
        raise OutputError(f"cannot write the report {str(path)!r}: {exc.strerror or exc}") from exc


def _target(path, default_dir: Path | None) -> Path:
    if path is None:
        if default_dir is None:
            raise ValueError(
                "`path` is required when `source` is an Analysis (e.g. 'report.html'); "
                "a result folder given as `source` gets its report.html by default"
            )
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
        opts = "".join(
            f'<option value="{f}">{"true scale" if f == 1 else f"× {f}"}</option>'
            for f in ex["options"]
        )
        exag = f'<label>height exaggeration <select id="cs-exag">{opts}</select></label>'
    frames = ""
    if sequence:
        n = len(payload["frames"])
        i = payload.get("initial_frame", 0)
        frames = (
            f'<label>frame <button id="cs-prev" type="button" aria-label="previous frame">◀</button>'
            f'<input id="cs-frame" type="range" min="0" max="{n - 1}" step="1" value="{i}">'
            '<button id="cs-next" type="button" aria-label="next frame">▶</button></label>'
            '<button id="cs-play" type="button">play</button>'
            f'<span id="cs-frame-label">{esc(payload["frames"][i]["label"])}</span>'
        )
    shown = sum(f["n_shown"] for f in payload["frames"])
    total = sum(f["n_valid"] for f in payload["frames"])
    note = (
        "All points shown"
        if shown >= total
        else f"{shown:,} of {total:,} points shown (skeletons and boundaries kept, the rest sampled)"
    )
    return (
        f'<div class="controls"><label>colour by <select id="cs-mode">{modes}</select></label>'
        f'{exag}{frames}</div><div id="cs-plot"></div>'
        f'<p class="note">Drag to rotate, scroll to zoom, right-drag to pan; click legend entries '
        f"to hide boundary points or skeletons. Red lines: skeleton paths; yellow diamonds: "
        f"critical points. {esc(note)}.</p>"
    )


def _header(title: str, subtitle: str) -> str:
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f'<header><h1>{esc(title)}</h1><p class="meta">{esc(subtitle)} · curvskel {esc(__version__)}'
        f' · generated {when}</p><nav><a href="#summary">summary</a><a href="#view3d">3-D view</a>'
        f'<a href="#figures">figures</a><a href="#parameters">parameters</a></nav></header>'
    )


def _parameters_block(doc: dict) -> str:
    brief = {
        k: doc.get(k)
        for k in (
            "input",
            "parameters",
            "thresholds",
            "reference_plane",
            "rejected_candidates",
            "timings_s",
        )
    }
    text = json.dumps(brief, indent=1, default=str)
    return (
        f"<details><summary>everything the run used (from analysis.json)</summary>"
        f"<pre>{esc(text)}</pre></details>"
    )


def write_report(
    source, path=None, *, max_points: int = MAX_VIEW_POINTS, title: str | None = None
) -> Path:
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
    body = "\n".join(
        [
            _header(title, v.label),
            '<section id="summary"><h2>Summary</h2>',
            summary_html(v),
            "</section>",
            '<section id="view3d"><h2>Interactive 3-D view</h2>',
            _viewer(payload, sequence=False),
            "</section>",
            '<section id="figures"><h2>Figures</h2>',
            *analysis_figures(v),
            "</section>",
            '<section id="parameters"><h2>Parameters</h2>',
            _parameters_block(v.document),
            "</section>",
        ]
    )
    scripts = "\n".join(
        [inline_script(plotly_js), json_script("cs-data", payload), inline_script(VIEWER_JS)]
    )
    return _write_atomic(target, page(f"{title}: {v.label}", body, scripts))


def write_sequence_report(
    frames,
    path,
    *,
    series=None,
    max_points: int | None = None,
    frame_figures: bool = True,
    strip_frames: int = 6,
    title: str | None = None,
) -> Path:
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
            raise TypeError(
                f"`frames[{i}]` must be a (label, Analysis or result folder) pair; "
                f"got {type(item).__name__}"
            )
    target = _target(path, None)
    plotly_js = _libraries()

    labels = [str(label) for label, _ in items]
    views = [as_view(src) for _, src in items]
    n = len(views)
    per_frame = (
        max_points
        if max_points is not None
        else min(MAX_VIEW_POINTS, max(MIN_FRAME_VIEW_POINTS, SEQUENCE_VIEW_POINTS // n))
    )
    s = sequence_series(views, series)
    # open on the frame of the largest |depth| (where something happens), not on frame 0
    initial = int(s["peak"]) if s["peak"] is not None and 0 <= int(s["peak"]) < n else 0
    budget = [per_frame] * n
    if max_points is None:
        budget[initial] = MAX_VIEW_POINTS
    units = views[0].units
    vmax = max(
        (float(np.nanmax(v.curvature)) for v in views if np.isfinite(v.curvature).any()),
        default=1.0,
    )

    charts = sequence_charts(views, labels, s, vmax=vmax, units=units, strip_frames=strip_frames)

    du = display_units(units)
    event_of: dict = {}
    for key in ("onset", "peak", "release"):
        if s[key] is not None:
            event_of.setdefault(int(s[key]), []).append(key)
    rows = [
        [
            i,
            labels[i],
            len(v.deformations),
            f"{s['boundary_points'][i]:.0f}",
            f"{s['depth'][i] * du['length'][1]:.2f}" if units == "m" else f"{s['depth'][i]:.4g}",
            f"{s['area'][i] * du['area'][1]:.2f}" if units == "m" else f"{s['area'][i]:.4g}",
            ", ".join(event_of.get(i, [])),
        ]
        for i, v in enumerate(views)
    ]
    frames_table = table(
        [
            "frame",
            "label",
            "deformations",
            "boundary points",
            f"depth [{du['length'][0]}]",
            f"area [{du['area'][0]}]",
            "event",
        ],
        rows,
        numeric=(0, 2, 3, 4, 5),
    )
    events = ", ".join(
        f"{k} at frame {s[k]}" for k in ("onset", "peak", "release") if s[k] is not None
    )
    overview = f"{n} frames; " + (events if events else "no deformation in any frame") + "."

    panels = []
    for i, v in enumerate(views):
        content = [
            f"<h3>Frame {i}: {esc(labels[i])}</h3>",
            f'<p class="lead">{esc(lead(v))}</p>',
            deformation_table(v) if v.deformations else "",
        ]
        if frame_figures:
            content.append(frame_figure(v, vmax))
        hidden = "" if i == initial else " hidden"
        panels.append(
            f'<div class="frame-panel" data-frame="{i}"{hidden}>' + "".join(content) + "</div>"
        )

    payload = scene_payload(
        views,
        [f"{i}: {lab}" for i, lab in enumerate(labels)],
        max_points=budget,
        initial_frame=initial,
        compact=True,
    )
    title = title or "curvskel sequence report"
    body = "\n".join(
        [
            _header(title, f"{n} frames · {views[0].label}"),
            f'<section id="summary"><h2>Summary</h2><p class="lead">{esc(overview)}</p>',
            frames_table,
            "</section>",
            '<section id="figures"><h2>Sequence charts</h2>',
            *charts,
            "</section>",
            '<section id="view3d"><h2>Interactive 3-D view, frame by frame</h2>',
            _viewer(payload, sequence=True),
            '<p class="note">The slider also switches the frame summary below.</p>',
            *panels,
            "</section>",
            '<section id="parameters"><h2>Parameters</h2><p class="note">Of the first frame (the frames of a '
            "curvskel sequence share the scale and options; thresholds are each frame's own).</p>",
            '<div class="grid"><div><h3>Scale and parameters</h3>',
            key_values(parameter_rows(views[0])),
            "</div><div><h3>Thresholds (curvature)</h3>",
            key_values(threshold_rows(views[0])),
            "</div></div>",
            _parameters_block(views[0].document),
            "</section>",
        ]
    )
    scripts = "\n".join(
        [inline_script(plotly_js), json_script("cs-data", payload), inline_script(VIEWER_JS)]
    )
    return _write_atomic(target, page(f"{title}: {n} frames", body, scripts))
