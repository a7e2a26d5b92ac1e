"""``curvskel report RESULT_DIR``: the HTML report of a result folder, and the report a run
writes beside its results (``analyze --report``, ``sequence --report``).

Click only; :mod:`curvskel.viz.report` is imported when a report is written.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._cli_options import _fail

__all__ = ["report_command", "_report", "_stage_report"]


def _stage_report(folder: Path) -> Path | None:
    """The report of a result being staged; without matplotlib/plotly say how to get it."""
    try:
        return _report(folder)
    except ImportError as exc:
        click.echo(f"curvskel: no report: {exc}", err=True)
        return None


@click.command("report")
@click.argument("result_dir", type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="HTML file (default RESULT_DIR/report.html).",
)
def report_command(result_dir, out):
    """Write a self-contained HTML report of a result folder (analyze --out or sequence --out)."""
    path = _report(result_dir, out)
    click.echo(f"wrote {path}")


def _report(result_dir: Path, out=None) -> Path:
    from .viz.report import write_report, write_sequence_report

    seq_doc = result_dir / "sequence.json"
    if seq_doc.is_file():
        doc = json.loads(seq_doc.read_text())
        frames = [(f["label"], result_dir / "frames" / f"{f['index']:04d}") for f in doc["frames"]]
        missing = [str(p) for _, p in frames if not (p / "analysis.json").is_file()]
        if missing:
            _fail(
                f"the sequence report needs the per-frame results; {missing[0]} is missing (run without --no-frames)"
            )
        ev = doc["events"]
        series = {
            "boundary_points": [f["n_boundary"] for f in doc["frames"]],
            "depth": [f["max_depth"] for f in doc["frames"]],
            "area": [f["total_area"] for f in doc["frames"]],
            "onset": ev["onset_frame"],
            "peak": ev["peak_frame"],
            "release": ev["release_frame"],
            "contact": doc.get("contact"),
        }
        # per-frame overview figures would cost about a second of matplotlib per frame;
        # the slider's 3-D views and the strip of curvature maps show the frames
        return write_sequence_report(
            frames, out or result_dir / "sequence_report.html", series=series, frame_figures=False
        )
    return write_report(result_dir, out)
