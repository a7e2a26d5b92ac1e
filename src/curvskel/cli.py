"""The ``curvskel`` command line: parse arguments, call the API, write outputs.

No algorithm lives here (see :mod:`curvskel.core.pipeline`).
"""

from __future__ import annotations

import json
import os
import sys
from contextlib import nullcontext
from pathlib import Path

import click

from ._cli_contact import _contact_options
from ._cli_options import (
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    _analysis_options,
    _brief,
    _camera_options,
    _depth_intrinsics,
    _enough_memory,
    _fail,
    _frame_bound,
    _interrupted,
    _last_resort,
    _nominal,
    _nominal_options,
    _quiet_option,
    _verbose_option,
)
from ._cli_reference import _events_line, _sequence_reference
from ._cli_tiles import _analyze_tiled, _tile_options, _tile_request
from ._cli_warmup import warmup_command
from ._cli_watch import _rerun_option, rerun_observer, watch_command
from ._version import __version__

__all__ = ["main", "cli"]

#: Exit status of a batch in which some inputs failed (each recorded with its error).
EXIT_PARTIAL = 1


@click.group(context_settings={"help_option_names": ["-h", "--help"]}, commands=[warmup_command, watch_command])
@click.version_option(__version__, prog_name="curvskel")
def cli():
    """Find and measure deformations on mostly flat surfaces in 3-D point clouds."""


def _run(cloud, out, as_json, options, quiet, *, with_report=False, las=None, nominal=None):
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
        log.info("analysed %s points in %.2f s (+ %.2f s compiling)", f"{cloud.n_valid:,}", result.timings.get("total", 0.0), result.compile_s)
        written = []
        if out is not None:
            progress.set("writing")
            stage = staged(out)
            with output_errors(out), stage:
                written = [out / p.name for p in write_result_files(result, stage.path,
                                                                    las=wants_las(cloud, las), outlines=True)]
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


def _stage_report(folder: Path) -> Path | None:
    """The report of a result being staged; without matplotlib/plotly say how to get it."""
    try:
        return _report(folder)
    except ImportError as exc:
        click.echo(f"curvskel: no report: {exc}", err=True)
        return None


@cli.command()
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="Folder for analysis.json, points.npz, points.ply, deformations.geojson, outlines.csv.")
@click.option("--format", "fmt", default=None, help="File format when the extension does not say (ply, pcd, xyz, npy, depth, las, e57).")
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@_quiet_option()
@_verbose_option
@click.option("--report", "with_report", is_flag=True,
              help="Also write report.html into --out (needs curvskel[report]).")
@click.option("--las/--no-las", "las", default=None,
              help="Also write points.las (points.laz for LAZ input) into --out, with the deformation id, "
                   "curvature, boundary and height as extra-bytes dimensions [default: on for LAS, LAZ "
                   "and E57 input] (needs curvskel[survey]).")
@_nominal_options
@_camera_options
@_analysis_options
@_tile_options
@_contact_options
def analyze(path, out, fmt, units, decimate, intrinsics, fx, fy, cx, cy, depth_scale, max_depth, max_points,
            as_json, quiet, with_report, las, reference, align, init, distance, registration_error,
            reference_radius, **options):
    """Analyse one point cloud file: deformations, skeletons, descriptors.

    With --reference, against the nominal: a CAD mesh or a reference scan.
    With --tile SIZE, a survey tile by tile (on Dask with --workers / --scheduler).
    """
    from .io import read_cloud
    intr = _depth_intrinsics(intrinsics, fx, fy, cx, cy)
    _check_out(out, [path] + ([reference] if reference is not None else []))
    tiled = _tile_request(options)
    if tiled is not None:  # a survey tile by tile (curvskel.tiles), against a second epoch with --reference
        tiled.update(reference=reference, distance=distance, registration_error=registration_error)
        return _analyze_tiled(path, out, as_json, quiet, tiled, options, las=las, report=with_report, clash={
            "--align": align or None, "--init": init, "--reference-radius": reference_radius, "--format": fmt,
            "--units": units, "--decimate": None if decimate == 1 else decimate, "--intrinsics": intr})
    nominal = _nominal(reference, align, init, units, max_points, distance, registration_error,
                       camera={"intrinsics": intr, "depth_scale": depth_scale, "max_depth": max_depth}, decimate=decimate)
    if nominal is not None and reference_radius is not None:
        nominal["reference_radius"] = reference_radius
    if with_report and out is None:
        _fail("--report needs --out DIR (the report is written beside the results)")
    if las and out is None:
        _fail("--las needs --out DIR (points.las is written beside the results)")
    cloud = read_cloud(path, format=fmt, intrinsics=intr, units=units, depth_scale=depth_scale,
                       max_depth=max_depth, max_points=max_points).decimate(decimate)
    _run(cloud, out, as_json, options, quiet, with_report=with_report, las=las, nominal=nominal)


def _check_out(out, inputs) -> None:
    """Refuse an --out whose result would replace one of the inputs."""
    from .io import replaced_inputs
    clash = replaced_inputs(out, inputs) if out is not None else None
    if clash:
        _fail(f"--out {str(out)!r} would replace the input {clash[0]!r} (a new result replaces the "
              f"earlier one's {clash[1]}); choose another output folder")


@cli.command()
@click.argument("source")
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="Folder for sequence.json, sequence.csv and frames/NNNN/ results.")
@click.option("--topic", default=None,
              help="ROS bags: the depth image (16UC1 mm, 32FC1 m; raw or compressedDepth) or "
                   "PointCloud2 topic to analyse.")
@click.option("--info-topic", default=None,
              help="ROS bags: the CameraInfo topic of a depth image topic (default: the camera_info beside it).")
@click.option("--start", default=None, help="First frame: an index (10) or seconds after the first message (2.5s).")
@click.option("--end", default=None, help="Stop before this frame: an index or seconds (e.g. 8s).")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True, help="Keep every Nth frame.")
@click.option("--reference", default=None,
              help="Reference (undeformed) frame: 'first' or a frame index; adds per-point displacement.")
@click.option("--per-frame-scale", is_flag=True, help="Choose the automatic radius on every frame.")
@click.option("--no-frames", is_flag=True, help="Do not write the per-frame result folders.")
@click.option("--ply", is_flag=True, help="Also write each frame's points.ply (off by default: the frames' "
                                          "points.npz hold the same fields).")
@click.option("--resume", is_flag=True,
              help="Continue the interrupted run in --out (Ctrl-C or killed) with the same options.")
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option("--format", "fmt", default=None,
              help="File format of the frames when the extension does not say (ply, pcd, xyz, npy, depth).")
@click.option("--json", "as_json", is_flag=True, help="Print sequence.json's summary on stdout.")
@_quiet_option("No progress display, notes, warnings or summary.")
@_verbose_option
@click.option("--report", "with_report", is_flag=True, help="Also write sequence_report.html (needs curvskel[report]).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Analyse the frames as tasks on this many local Dask worker processes, once the reference "
                   "and the scale are fixed (needs curvskel[dask]); the results are the serial run's.")
@click.option("--scheduler", default=None, help="The same on a running Dask scheduler (tcp://host:8786).")
@click.option("--budget-ms", type=float, default=None,
              help="Time budget per frame (ms): the finest --decimate whose frames take at most this, timed "
                   "on the first frames, is used (organized frames); recorded in sequence.json.")
@_rerun_option
@_camera_options
@_analysis_options
@_contact_options
def sequence(source, out, topic, info_topic, start, end, every, reference, per_frame_scale, no_frames, ply, resume,
             units, fmt, as_json, quiet, with_report, workers, scheduler, budget_ms, decimate, intrinsics, fx, fy,
             cx, cy, depth_scale, max_depth, max_points, **options):
    """Analyse a sequence of frames: a folder, a glob such as 'frames/*.pcd', or a ROS / RealSense bag.

    A bag is a ROS 1 or RealSense .bag file, a ROS 2 .db3 or .mcap file (with
    or without metadata.yaml, as the RealSense SDK writes them) or a ROS 2 bag
    folder; name the depth image or PointCloud2 topic with --topic (the error
    lists them without it). The result is moved into --out only when every
    frame is done; a frame that cannot be read is skipped and listed in
    sequence.json with its error.
    """
    from .io import DEFAULT_MAX_POINTS, point_budget
    from .io.frames import open_frames

    first, start_time = _frame_bound(start, "start")
    stop, end_time = _frame_bound(end, "end")
    _check_out(out, [_glob_root(source)])
    intr = _depth_intrinsics(intrinsics, fx, fy, cx, cy)
    frames = open_frames(source, topic=topic, info_topic=info_topic, intrinsics=intr, depth_scale=depth_scale,
                         max_depth=max_depth, start=first, end=stop, every=every, start_time=start_time,
                         end_time=end_time, units=units, format=fmt)
    options["decimate"], rerun_file = decimate, options.pop("rerun_file")
    if budget_ms is not None:
        if decimate != 1:
            _fail("give --budget-ms (the decimation is then chosen) or --decimate, not both")
        if resume:
            _fail("--budget-ms cannot resume a run: the frames are timed anew and could pick another "
                  "decimation; run again without --resume")
        options["budget_ms"] = budget_ms
    reference = _sequence_reference(reference)
    # what a --resume must match: everything that changes a frame's result or which frames there are
    record = {"source": str(Path(source).resolve()) if Path(source).exists() else source, "topic": topic,
              "info_topic": info_topic, "start": start, "end": end, "every": every, "reference": reference,
              "per_frame_scale": per_frame_scale, "no_frames": no_frames, "ply": ply, "units": units, "format": fmt,
              "intrinsics": intr, "depth_scale": depth_scale, "max_depth": max_depth, "max_points": max_points,
              "options": options}
    if workers is not None and scheduler is not None:
        _fail("give either --workers N (a local cluster) or --scheduler ADDRESS, not both")
    from .sequence import dask_client

    # the frames are read as they are analysed
    with frames, point_budget(max_points or DEFAULT_MAX_POINTS), rerun_observer(rerun_file, resume) as observer:
        parallel = workers is not None or scheduler is not None
        with dask_client(None, scheduler, workers, len(frames)) if parallel else nullcontext() as client:
            seq = _run_sequence(frames, out, reference=reference, per_frame_scale=per_frame_scale,
                                no_frames=no_frames, quiet=quiet or as_json,
                                options={**options, "client": client} if parallel else options, ply=ply,
                                resume=resume, record=record, with_report=with_report, observer=observer)
    if as_json:
        doc = seq.to_dict()
        for f in doc["frames"]:
            f.pop("deformations")
        from .io.output import json_ready

        click.echo(json.dumps(json_ready(doc), indent=1, default=str))


def _glob_root(source: str) -> str:
    """The folder a frames glob starts in (the source itself without a wildcard)."""
    text = str(source)
    cut = min((i for i, ch in enumerate(text) if ch in "*?["), default=None)
    if cut is None:
        return text
    head = text[:cut]
    return head if head.endswith(("/", os.sep)) or not head else str(Path(head).parent)


def _run_sequence(frames, out, *, quiet=False, with_report=False, **options):
    """:func:`curvskel.sequence.run_sequence`, then its summary on stdout unless ``quiet``."""
    from .sequence import run_sequence

    seq, report = run_sequence(frames, out, stage_report=_stage_report if with_report else None, **options)
    if not quiet:
        click.echo(f"{len(seq.frames)} of {len(frames)} frames analysed"
                   + (f" ({len(seq.skipped)} unreadable, skipped)" if seq.skipped else "")
                   + f"; {_events_line(seq)}; {len(seq.tracks)} tracked deformation(s)")
        budget = seq.parameters.get("budget")
        if budget:
            click.echo(f"frame budget {budget['budget_ms']:g} ms: decimation {budget['decimate']} "
                       f"(median {budget['median_ms'][str(budget['decimate'])]:g} ms a frame on the first frames"
                       f"{'' if budget['met'] else ', over the budget'})")
        for name in ("sequence.json", "sequence.csv") + ((report.name,) if report is not None else ()):
            click.echo(f"wrote {out / name}")
    return seq


@cli.command()
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="Folder for NAME/ per input, batch.csv, batch.json and tasks/.")
@click.option("--workers", type=click.IntRange(min=0), default=None,
              help="Local Dask worker processes [default: the CPUs, at most the inputs]; 0 = one after the "
                   "other in this process, without Dask.")
@click.option("--scheduler", default=None,
              help="Address of a running Dask scheduler (tcp://host:8786) instead of a local cluster; the "
                   "workers must see the inputs and --out at the same paths.")
@click.option("--resume", is_flag=True,
              help="Skip inputs already done in --out with the same parameters (failed ones are retried).")
@click.option("--las/--no-las", "las", default=None,
              help="points.las per cloud, as analyze --las [default: for LAS, LAZ and E57 input].")
@click.option("--format", "fmt", default=None, help="File format when the extension does not say.")
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option("--reference", default=None, help="Sequence inputs: 'first', 'first:N' or a frame index, as sequence "
              "--reference.")
@click.option("--topic", default=None, help="Bag inputs: the depth image or PointCloud2 topic.")
@click.option("--info-topic", default=None, help="Bag inputs: the CameraInfo topic.")
@click.option("--per-frame-scale", is_flag=True, help="Sequence inputs: choose the automatic radius on every frame.")
@_quiet_option("No progress line or summary.")
@_verbose_option
@_camera_options
@_analysis_options
def batch(inputs, out, workers, scheduler, resume, las, fmt, units, reference, topic, info_topic, per_frame_scale,
          quiet, decimate, intrinsics, fx, fy, cx, cy, depth_scale, max_depth, max_points, **options):
    """Analyse many inputs, each as its own task on Dask (a local cluster, or --scheduler ADDRESS).

    INPUTS are point-cloud files, sequence folders and bags; each gets
    OUT/NAME/ with the files `curvskel analyze --out` (`sequence --out`)
    writes. A failed input is recorded in batch.json and batch.csv with its
    error and does not stop the others.
    """
    from .sequence.batch import analyze_files

    if workers is not None and scheduler is not None:
        _fail("give either --workers N (a local cluster) or --scheduler ADDRESS, not both")
    reference = _sequence_reference(reference)
    read = {"format": fmt, "units": units, "intrinsics": _depth_intrinsics(intrinsics, fx, fy, cx, cy),
            "depth_scale": depth_scale, "max_depth": max_depth, "max_points": max_points,
            "decimate": decimate if decimate != 1 else None, "reference": reference, "topic": topic,
            "info_topic": info_topic, "per_frame_scale": per_frame_scale or None}
    options.update({k: v for k, v in read.items() if v is not None})

    def on_done(n_done, n_total, record):
        if quiet:
            return
        what = (f"failed: {record['error']}" if record["status"] == "failed" else
                f"{record['status']}, {len(record['rows'])} deformation row(s)")
        click.echo(f"batch: {n_done}/{n_total} done - {record['name']}: {what}", err=True)

    result = analyze_files(inputs, out, workers=workers, scheduler=scheduler, resume=resume, las=las,
                           on_done=on_done, **options)
    if not quiet:
        n_skip = sum(r["status"] == "skipped" for r in result.records)
        click.echo(f"{len(result.records)} input(s): {len(result.records) - result.n_failed - n_skip} analysed, "
                   f"{n_skip} skipped (done before), {result.n_failed} failed")
        for path in result.files:
            click.echo(f"wrote {path}")
    if result.interrupted:
        click.echo("curvskel: interrupted; the inputs already done were kept (--resume goes on)", err=True)
        sys.exit(EXIT_INTERRUPTED)
    if result.n_failed:
        sys.exit(EXIT_PARTIAL)


@cli.command()
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--radii", required=True, help="Comma-separated neighbourhood radii, in the cloud's units.")
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Folder for sweep.json and sweep.csv.")
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option("--format", "fmt", default=None, help="File format when the extension does not say.")
@click.option("--json", "as_json", is_flag=True, help="Print sweep.json on stdout.")
@_quiet_option()
@_verbose_option
@_camera_options
def sweep(path, radii, out, units, fmt, as_json, quiet, decimate, intrinsics, fx, fy, cx, cy, depth_scale, max_depth,
          max_points):
    """Analyse one cloud at several neighbourhood radii (how detection depends on the scale)."""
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
    cloud = read_cloud(path, format=fmt, units=units, intrinsics=_depth_intrinsics(intrinsics, fx, fy, cx, cy),
                       depth_scale=depth_scale, max_depth=max_depth, max_points=max_points).decimate(decimate)
    with Progress() as progress:
        progress.set(f"sweeping {len(values)} radii over {cloud.n_valid:,} points")
        points = radius_sweep(cloud, values)
    rows = [dataclasses.asdict(p) for p in points]
    doc = json.dumps({"curvskel_version": __version__, "input": cloud.describe(), "units": cloud.units,
                      "parameters": {"radii": values, "decimate": decimate}, "sweep": rows}, indent=1)
    stage = staged(out)
    with output_errors(out), stage:
        (stage.path / "sweep.json").write_text(doc, encoding="utf-8")
        (stage.path / "sweep.csv").write_text(csv_text(rows, headers=unit_headers(SWEEP_UNITS, cloud.units)),
                                              encoding="utf-8")
    note_replaced(stage)
    if as_json:
        click.echo(doc)
    elif not quiet:
        for p in points:
            click.echo(f"radius {p.radius:g}: {p.n_deformations} deformation(s), {p.n_boundary} boundary points, "
                       f"max depth {p.max_depth:.4g}")


#: The length dimension of sweep.csv's columns (1 length, 2 area).
SWEEP_UNITS = {"radius": 1, "max_depth": 1, "total_area": 2}


@cli.command()
@click.argument("result", type=click.Path(path_type=Path))
@click.argument("truth", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Write evaluation.json here.")
@click.option("--json", "as_json", is_flag=True, help="Print the evaluation as JSON on stdout.")
def evaluate(result, truth, out, as_json):
    """Score a result folder against a simulated ground truth folder."""
    from .io.output import write_into
    from .sequence.evaluate import evaluate as run_evaluation

    ev = run_evaluation(result, truth)
    doc = json.dumps(ev.to_dict(), indent=1)
    if out is not None:
        write_into(out, "evaluation.json", doc)
    if as_json:
        click.echo(doc)
        return
    s = ev.summary

    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    click.echo(f"{s['n_frames']} frames, {s['n_true']} true and {s['n_detected']} detected deformations")
    click.echo(f"mean IoU {fmt(s['mean_iou'], '.3f')}, recall {fmt(s['recall'], '.3f')}, "
               f"precision {fmt(s['precision'], '.3f')}")
    click.echo(f"centre error {fmt(s['mean_center_error'], '.4g')}, depth error {fmt(s['mean_depth_error'], '.1%')}, "
               f"area error {fmt(s['mean_area_error'], '.1%')}, volume error {fmt(s['mean_volume_error'], '.1%')}")
    click.echo(f"onset: true {s['true_onset']}, detected {s['detected_onset']}, error {s['onset_error']}")


@cli.command()
@click.argument("result_dir", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), default=None, help="HTML file (default RESULT_DIR/report.html).")
def report(result_dir, out):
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
            _fail(f"the sequence report needs the per-frame results; {missing[0]} is missing (run without --no-frames)")
        ev = doc["events"]
        series = {"boundary_points": [f["n_boundary"] for f in doc["frames"]],
                  "depth": [f["max_depth"] for f in doc["frames"]],
                  "area": [f["total_area"] for f in doc["frames"]],
                  "onset": ev["onset_frame"], "peak": ev["peak_frame"], "release": ev["release_frame"], "contact": doc.get("contact")}
        # per-frame overview figures would cost about a second of matplotlib per frame;
        # the slider's 3-D views and the strip of curvature maps show the frames
        return write_sequence_report(frames, out or result_dir / "sequence_report.html", series=series,
                                     frame_figures=False)
    return write_report(result_dir, out)


_INDENTERS = ("sphere", "cube", "punch", "finger", "fingers")


def _indenters(name: str, fingers: int):
    from .simulate import Cube, Fingertip, FlatPunch, Sphere, hand_grasp

    return {
        "sphere": lambda: [Sphere(0.02)],
        "cube": lambda: [Cube(0.03)],
        "punch": lambda: [FlatPunch(0.012)],
        "finger": lambda: [Fingertip(0.008, 0.04)],
        "fingers": lambda: list(hand_grasp(fingers)),
    }[name]()


@cli.command()
@click.option("--indenter", type=click.Choice(_INDENTERS), default="sphere", show_default=True,
              help="What presses the sheet (punch = cylinder / flat punch; fingers = a hand grasp).")
@click.option("--fingers", type=click.IntRange(2, 5), default=3, show_default=True, help="Fingers of a grasp.")
@click.option("--frames", type=click.IntRange(4, 10_000), default=60, show_default=True)
@click.option("--depth", type=float, default=0.008, show_default=True, help="Deepest indentation, metres.")
@click.option("--sampling", type=click.Choice(["poisson", "uniform", "camera"]), default="poisson",
              show_default=True, help="CAD-like unstructured cloud, or an organized depth-camera view.")
@click.option("--noise", type=float, default=None, help="Point noise sigma, metres (camera: depth-dependent).")
@click.option("--mechanics", type=click.Choice(["elastic", "profile"]), default="elastic", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Folder for the frames and truth.")
def simulate(indenter, fingers, frames, depth, sampling, noise, mechanics, seed, out):
    """Generate a pressing sequence with ground truth (approach, press, hold, release)."""
    path = _simulate(out, indenter, fingers=fingers, frames=frames, depth=depth, sampling=sampling,
                     noise=noise, mechanics=mechanics, seed=seed)
    click.echo(f"wrote {frames} frames and their ground truth into {path}")


def _simulate(out, indenter, *, fingers=3, frames=60, depth=0.008, sampling="poisson", noise=None,
              mechanics="elastic", seed=0, size=(0.3, 0.3)):
    from .simulate import Sheet, Trajectory, simulate_sequence, write_sequence

    press = max(1, round(frames / 3))
    approach = max(1, round(frames / 6))
    hold = max(1, round(frames / 4))
    release = frames - approach - press - hold
    if release < 1:
        _fail(f"--frames {frames} is too short for approach, press, hold and release; use at least 4")
    traj = Trajectory(n_frames=frames, approach=approach, press=press, hold=hold, release=release,
                      max_depth=depth)
    seq = simulate_sequence(_indenters(indenter, fingers), traj, sheet=Sheet(size=size), sampling=sampling,
                            noise=noise, mechanics=mechanics, rng=seed)
    return write_sequence(seq, out)


@cli.command()
@click.option("--out", type=click.Path(path_type=Path), default=Path("curvskel-demo"), show_default=True,
              help="Folder for the results.")
@click.option("--frames", type=click.IntRange(4, 600), default=60, show_default=True,
              help="Frames per pressing sequence.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the generated scenes.")
def demo(out, frames, seed):
    """Run everything on built-in examples: a dented sheet, a sphere and a cube pressing sequence.

    Nothing to download: the scenes are generated, analysed, scored against
    their ground truth, and reported (report.html files, when the
    curvskel[report] extra is installed).
    """
    from .io.output import write_into
    from .sequence.evaluate import evaluate
    from .simulate import Bump, dented_sheet

    click.echo("1/3  one scan: a 30 x 30 cm sheet, 2 mm spacing, 0.5 mm noise, a round dent 10 mm deep at "
               "(-7, 0) cm and a 3:1 elongated dent 8 mm deep at (7, 2) cm")
    scene = dented_sheet([Bump((-0.07, 0.0), -0.010, (0.015, 0.015)),
                          Bump((0.07, 0.02), -0.008, (0.024, 0.008), angle=0.5)],
                         size=(0.3, 0.3), spacing=0.002, noise=0.0005, rng=seed)
    _run(scene.cloud, out / "sheet", False, {}, False, with_report=True)
    for step, indenter in ((2, "sphere"), (3, "cube")):
        click.echo(f"\n{step}/3  {frames}-frame pressing sequence: a {indenter} pressed 8 mm into an elastic "
                   "sheet (20 x 20 cm, 2 mm Poisson-disk sampling, 0.5 mm noise)")
        scene_dir = _simulate(out / indenter / "scene", indenter, frames=frames, seed=seed, size=(0.2, 0.2))
        result_dir = out / indenter / "result"
        from .io.frames import open_frames

        # the simulator's sheets face +z; written as PLY points, the files no longer say so
        _run_sequence(open_frames(scene_dir), result_dir, reference="first", with_report=True, options={"up": (0.0, 0.0, 1.0)})
        ev = evaluate(result_dir, scene_dir)
        write_into(result_dir, "evaluation.json", json.dumps(ev.to_dict(), indent=1))
        sm = ev.summary
        click.echo(f"against the ground truth: mean IoU {sm['mean_iou']:.2f}, recall {sm['recall']:.2f}, "
                   f"precision {sm['precision']:.2f}, depth error {sm['mean_depth_error']:.0%}, "
                   f"onset frame {sm['detected_onset']} (true {sm['true_onset']})")
    click.echo(f"\ndemo results in {out}/")


def main(argv=None) -> int:
    """Entry point of the ``curvskel`` console script; returns the exit status."""
    from ._terminal import terminal
    from .errors import CurvskelError

    with terminal():
        return _main(argv, CurvskelError)


def _main(argv, CurvskelError) -> int:
    try:
        cli.main(args=argv, prog_name="curvskel", standalone_mode=False)
    except (click.exceptions.Abort, KeyboardInterrupt) as exc:  # Abort: click's form of a Ctrl-C (SIGTERM's too)
        return _interrupted(exc)
    except click.ClickException as exc:
        # one line, like every other error (click's own form is usage, hint and message)
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        click.echo(f"curvskel: error: {_one_line(exc.format_message())}{hint}", err=True)
        return exc.exit_code
    except (CurvskelError, ValueError, TypeError, ImportError) as exc:
        click.echo(f"curvskel: error: {_one_line(exc)}", err=True)
        return EXIT_USAGE
    except Exception as exc:  # MemoryError, OSError, or a library's error wrapping a Ctrl-C it got
        return _last_resort(exc)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def _one_line(message) -> str:
    from .errors import one_line
    return one_line(message)


def console() -> None:  # pragma: no cover - the installed script
    from ._startup import freeze_imports
    freeze_imports(sys.argv[1:])
    os.environ.setdefault("CURVSKEL_BACKGROUND_WARMUP", "1")  # a command may compile for the next (_first_run)
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    console()
