"""``Analysis.save``: a result folder as ``curvskel analyze --out`` writes it, from Python."""

from __future__ import annotations

from pathlib import Path


def save_analysis(analysis, out, *, report: bool = False, las: bool | None = None) -> list[Path]:
    """Write ``analysis`` into the result folder ``out``, whole or not at all.

    The files of ``curvskel analyze --out``: ``analysis.json``, ``points.npz``, ``points.ply``,
    ``deformations.geojson`` and ``outlines.csv`` (and ``points.las`` / ``.laz`` with ``las``;
    by default for a cloud read from a survey file), with ``report`` also ``report.html``.
    They are staged and moved in together, replacing an earlier result in ``out``
    (:func:`curvskel.io.write_results`).

    Returns
    -------
    list of Path
        The files written, in ``out``.
    """
    from ._lasout import wants_las
    from .output import output_errors, staged, write_result_files

    out = Path(out)
    stage = staged(out)
    with output_errors(out), stage:
        names = [
            p.name
            for p in write_result_files(
                analysis, stage.path, las=wants_las(analysis.cloud, las), outlines=True
            )
        ]
        if report:
            from ..viz.report import write_report  # needs curvskel[report]

            names.append(write_report(stage.path).name)
    return [out / name for name in names]
