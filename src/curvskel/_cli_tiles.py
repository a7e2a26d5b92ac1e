"""``curvskel analyze SURVEY --tile SIZE``: the options of a tiled run and the run (click only).

Imported by :mod:`curvskel.cli` alone; nothing heavy is loaded before a tiled run starts.
"""

from __future__ import annotations

import json

import click

from ._cli_options import _fail

__all__ = ["_tile_options", "_tile_request", "_analyze_tiled"]

#: analyze options the survey plan decides (an error with --tile).
_PLANNED = ("k", "radius", "window", "seed_threshold", "boundary_threshold", "leaf", "octaves")
_KEPT = ("bins", "n_levels", "n_paths", "min_points", "min_depth", "footprint_fraction", "up")


def _tile_options(f):
    opts = [
        click.option(
            "--tile",
            type=float,
            default=None,
            help="Analyse the survey tile by tile: square XY tiles of this side (cloud units), each "
            "with a halo, one task each; one plan (scale, thresholds, leaf) for all "
            "(see curvskel.tiles). LAS/LAZ is read by chunks.",
        ),
        click.option(
            "--workers",
            type=click.IntRange(min=0),
            default=None,
            help="With --tile: local Dask worker processes [default 0: in this process].",
        ),
        click.option(
            "--scheduler",
            default=None,
            help="With --tile: a running Dask scheduler (tcp://host:8786); the workers must see --out.",
        ),
        click.option(
            "--resume",
            is_flag=True,
            help="With --tile: keep the tiles an interrupted run into --out finished.",
        ),
        click.option(
            "--npz",
            is_flag=True,
            help="With --tile and LAS/LAZ input: points.npz too (98 bytes a point) beside points.laz.",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def _tile_request(options: dict) -> dict | None:
    """The --tile options taken out of ``options`` (None without --tile; an error for the
    tile options without it)."""
    req = {name: options.pop(name) for name in ("tile", "workers", "scheduler", "resume", "npz")}
    if req["tile"] is None:
        given = [
            f"--{n}"
            for n in ("workers", "scheduler", "resume", "npz")
            if req[n] not in (None, False)
        ]
        if given:
            _fail(f"{', '.join(given)} go with --tile SIZE (a survey analysed tile by tile)")
        return None
    clash = [f"--{n.replace('_', '-')}" for n in _PLANNED if options.get(n) is not None]
    if clash:
        _fail(
            f"--tile takes the scale, thresholds, leaf and octaves from the survey plan; drop {', '.join(clash)}"
        )
    if req["workers"] is not None and req["scheduler"] is not None:
        _fail("give either --workers N (a local cluster) or --scheduler ADDRESS, not both")
    return req


def _analyze_tiled(
    path,
    out,
    as_json: bool,
    quiet: bool,
    req: dict,
    options: dict,
    clash: dict,
    las=None,
    report: bool = False,
):
    """Run :func:`curvskel.tiles.analyze_tiled` and say what it found and wrote (an error for
    the ``clash`` options given, which a tiled run does not take). ``las``: --las/--no-las
    (the LAS/LAZ per-point file of LAS/LAZ input, written by default); ``report``: --report."""
    from .tiles import analyze_tiled

    if req.get("reference") is None and (req.get("distance") or "nearest") != "nearest":
        _fail("--distance m3c2 needs --reference REF (the other epoch to measure against)")
    if clash.get("--align") or clash.get("--init") is not None:
        _fail(
            "--tile compares two epochs given in the same frame and does not register them: align the "
            "epochs first (e.g. ICP in CloudCompare or PDAL) and drop --align / --init"
        )
    # a survey plan fixes the surface rules survey-wide; --up goes into the plan and every tile
    surface = options.get("surface")
    clash = dict(
        clash,
        **{
            "--surface": None if isinstance(surface, str) and surface == "all" else surface,
            "--viewpoint": options.get("viewpoint"),
        },
    )
    given = [name for name, v in clash.items() if v is not None]
    if given:
        _fail(f"--tile does not take {', '.join(given)} (a survey in metres, analysed on its own)")
    if out is None:
        _fail("--tile needs --out DIR (the tiles' results are written as they finish)")

    def progress(done, total):
        if not quiet:
            click.echo(f"tiles: {done}/{total} done", err=True)

    kept = {k: options[k] for k in _KEPT if options.get(k) is not None}
    try:
        result = analyze_tiled(
            path,
            req["tile"],
            out=out,
            workers=req["workers"],
            scheduler=req["scheduler"],
            resume=req["resume"],
            progress=progress,
            las=las is not False,
            npz=True if req.get("npz") else None,
            report=report,
            reference=req.get("reference"),
            distance=req.get("distance") or "nearest",
            registration_error=req.get("registration_error") or 0.0,
            **kept,
        )
    except ValueError as exc:
        _fail(str(exc))
    if as_json:
        doc = result.to_dict()
        for d in doc["deformations"]:
            for key in ("footprint", "boundary_indices", "paths"):
                d.pop(key, None)
        click.echo(json.dumps(doc, indent=1, default=float))
    elif not quiet:
        units = "m"
        click.echo(
            f"{result.grid.n_points:,} points in {len(result.tiles)} tiles of {result.grid.size:g} {units} "
            f"(halo {result.halo:.3g} {units}; {result.n_computed} analysed, {result.n_reused} resumed)"
        )
        failed = [t for t in result.tiles if "error" in t]
        if failed:
            click.echo(
                f"{len(failed)} tile(s) could not be analysed, e.g. tile {failed[0]['tile']}: "
                f"{failed[0]['error']}"
            )
        if not result.deformations:
            click.echo("no deformation: nothing stands out of the surface noise")
        for d in result.deformations:
            xyz = d["critical_point"]["xyz"]
            click.echo(
                f"deformation {d['id']} (tile {d['tile'][0]},{d['tile'][1]}): {d['kind']}, depth "
                f"{d['depth']['value'] * 1000:.2f} mm, {d['n_points']} points, at "
                f"({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f})"
            )
        names = ["analysis.json", *result.parameters.get("outputs", [])]
        click.echo(f"wrote {', '.join(str(out / n) for n in names)}")
    return result
