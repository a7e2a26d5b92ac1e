"""``curvskel analyze PATH`` (one cloud, against a nominal with ``--reference``, a survey in
tiles with ``--tile``) and ``curvskel sweep PATH`` (one cloud at several radii).

Click only; the analysis is imported when a command runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._cli_contact import _contact_options
from ._cli_options import (
    _analysis_options,
    _brief,
    _camera_options,
    _check_out,
    _depth_intrinsics,
    _enough_memory,
    _fail,
    _method_option,
    _nominal,
    _nominal_options,
    _quiet_option,
    _verbose_option,
)
from ._cli_report import _stage_report
from ._cli_tiles import _analyze_tiled, _tile_options, _tile_request
from ._version import __version__

__all__ = ["analyze_command", "sweep_command", "_run_cloud"]


def _run_cloud(cloud, out, as_json, options, quiet, *, with_report=False, las=None, nominal=None):
    """One cloud analysed (against ``nominal`` when given; its contact completed when asked for),
    its files written into ``out`` (with the report and points.las when asked for), and its
    summary or JSON printed; returns the analysis."""
    from ._terminal import Progress, log, note_replaced
    from .core.pipeline import analyze
    from .io import wants_las
    from .io.output import analysis_json, output_errors, staged, write_result_files

    with Progress() as progress:
        progress.set(f"analysing {cloud.n_valid:,} points")
        with _enough_memory(cloud.n_valid):
            contact = options.pop("contact", None)  # --modulus / --force: completes the analysis
            if nominal is not None:  # --reference REF [--align] [--init FILE]
                from .nominal import analyze_against

                result = analyze_against(cloud, **nominal, **options)
            else:
                result = analyze(cloud, **options)
            result = result if contact is None else contact(result)
        log.info(
            "analysed %s points in %.2f s (+ %.2f s compiling)",
            f"{cloud.n_valid:,}",
            result.timings.get("total", 0.0),
            result.compile_s,
        )
        written = []
        if out is not None:
            progress.set("writing")
            stage = staged(out)
            with output_errors(out), stage:
                written = [
                    out / p.name
                    for p in write_result_files(
                        result, stage.path, las=wants_las(cloud, las), outlines=True
                    )
                ]
                if with_report:
                    progress.set("writing the report")
                    report = _stage_report(stage.path)
                    written += [out / report.name] if report is not None else []
            note_replaced(stage)
    if as_json:
        click.echo(analysis_json(result) if out is None else json.dumps(_brief(result), indent=1))
    elif not quiet:
        click.echo(result.summary())
        for path in written:
            click.echo(f"wrote {path}")
    return result


@click.command("analyze")
@click.argument("path", type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="Folder for analysis.json, points.npz, points.ply, deformations.geojson, outlines.csv.",
)
@click.option(
    "--format",
    "fmt",
    default=None,
    help="File format when the extension does not say (ply, pcd, xyz, npy, depth, las, e57).",
)
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@_quiet_option()
@_verbose_option
@click.option(
    "--report",
    "with_report",
    is_flag=True,
    help="Also write report.html into --out (needs curvskel[report]).",
)
@click.option(
    "--las/--no-las",
    "las",
    default=None,
    help="Also write points.las (points.laz for LAZ input) into --out, with the deformation id, "
    "curvature, boundary and height as extra-bytes dimensions [default: on for LAS, LAZ "
    "and E57 input] (needs curvskel[survey]).",
)
@_nominal_options
@_camera_options
@_analysis_options
@_tile_options
@_contact_options
def analyze_command(
    path,
    out,
    fmt,
    units,
    decimate,
    intrinsics,
    fx,
    fy,
    cx,
    cy,
    depth_scale,
    max_depth,
    max_points,
    as_json,
    quiet,
    with_report,
    las,
    reference,
    align,
    init,
    distance,
    registration_error,
    reference_radius,
    **options,
):
    """Analyse one point cloud file: deformations, skeletons, descriptors.

    With --reference, against the nominal: a CAD mesh or a reference scan.
    With --tile SIZE, a survey tile by tile (on Dask with --workers / --scheduler).
    """
    from .io import read_cloud

    intr = _depth_intrinsics(intrinsics, fx, fy, cx, cy)
    _check_out(out, [path] + ([reference] if reference is not None else []))
    tiled = _tile_request(options)
    if (
        tiled is not None
    ):  # a survey tile by tile (curvskel.tiles), against a second epoch with --reference
        tiled.update(reference=reference, distance=distance, registration_error=registration_error)
        return _analyze_tiled(
            path,
            out,
            as_json,
            quiet,
            tiled,
            options,
            las=las,
            report=with_report,
            clash={
                "--align": align or None,
                "--init": init,
                "--reference-radius": reference_radius,
                "--format": fmt,
                "--units": units,
                "--decimate": None if decimate == 1 else decimate,
                "--intrinsics": intr,
            },
        )
    nominal = _nominal(
        reference,
        align,
        init,
        units,
        max_points,
        distance,
        registration_error,
        camera={"intrinsics": intr, "depth_scale": depth_scale, "max_depth": max_depth},
        decimate=decimate,
    )
    if nominal is not None and reference_radius is not None:
        nominal["reference_radius"] = reference_radius
    if with_report and out is None:
        _fail("--report needs --out DIR (the report is written beside the results)")
    if las and out is None:
        _fail("--las needs --out DIR (points.las is written beside the results)")
    cloud = read_cloud(
        path,
        format=fmt,
        intrinsics=intr,
        units=units,
        depth_scale=depth_scale,
        max_depth=max_depth,
        max_points=max_points,
    ).decimate(decimate)
    _run_cloud(
        cloud, out, as_json, options, quiet, with_report=with_report, las=las, nominal=nominal
    )


@click.command("sweep")
@click.argument("path", type=click.Path(path_type=Path))
@click.option(
    "--radii", required=True, help="Comma-separated neighbourhood radii, in the cloud's units."
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    required=True,
    help="Folder for sweep.json and sweep.csv.",
)
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option("--format", "fmt", default=None, help="File format when the extension does not say.")
@click.option("--json", "as_json", is_flag=True, help="Print sweep.json on stdout.")
@_quiet_option()
@_verbose_option
@_camera_options
@_method_option
def sweep_command(
    path,
    radii,
    out,
    units,
    fmt,
    as_json,
    quiet,
    method,
    decimate,
    intrinsics,
    fx,
    fy,
    cx,
    cy,
    depth_scale,
    max_depth,
    max_points,
):
    """Analyse one cloud at several neighbourhood radii (how detection depends on the scale;
    with --method paper, Fig. 5's radius dependence in the paper's own mode)."""
    import dataclasses

    from ._terminal import Progress, note_replaced
    from .io import read_cloud
    from .io.output import csv_text, output_errors, staged, unit_headers
    from .sequence import radius_sweep

    try:
        values = [float(r) for r in radii.split(",") if r.strip()]
    except ValueError:
        _fail(f"--radii must be numbers separated by commas, e.g. 0.005,0.01,0.02; got {radii!r}")
    _check_out(out, [path])
    cloud = read_cloud(
        path,
        format=fmt,
        units=units,
        intrinsics=_depth_intrinsics(intrinsics, fx, fy, cx, cy),
        depth_scale=depth_scale,
        max_depth=max_depth,
        max_points=max_points,
    ).decimate(decimate)
    with Progress() as progress:
        progress.set(f"sweeping {len(values)} radii over {cloud.n_valid:,} points")
        points = radius_sweep(cloud, values, method=method)
    rows = [dataclasses.asdict(p) for p in points]
    doc = json.dumps(
        {
            "curvskel_version": __version__,
            "input": cloud.describe(),
            "units": cloud.units,
            "parameters": {"radii": values, "decimate": decimate, "method": method},
            "sweep": rows,
        },
        indent=1,
    )
    stage = staged(out)
    with output_errors(out), stage:
        (stage.path / "sweep.json").write_text(doc, encoding="utf-8")
        (stage.path / "sweep.csv").write_text(
            csv_text(rows, headers=unit_headers(SWEEP_UNITS, cloud.units)), encoding="utf-8"
        )
    note_replaced(stage)
    if as_json:
        click.echo(doc)
    elif not quiet:
        for p in points:
            click.echo(
                f"radius {p.radius:g}: {p.n_deformations} deformation(s), {p.n_boundary} boundary points, "
                f"max depth {p.max_depth:.4g}"
            )


#: The length dimension of sweep.csv's columns (1 length, 2 area).
SWEEP_UNITS = {"radius": 1, "max_depth": 1, "total_area": 2}
