"""The per-point output of a tiled survey: what assembling it costs, and the client's memory.

Run by hand (not a pytest test; needs ``curvskel[survey,dask]``)::

    python benchmarks/speed/survey_tiles.py --points 10e6 [--workers 2] [--tile 10] [--dir DIR] \\
        [--json DIR/survey_tiles.jsonl] [--npz] [--keep]
    python benchmarks/speed/survey_tiles.py --assembly-only LAZ OUT TRUTH

The survey is ``bench_corridor``'s road corridor (10 m wide, 1 cm jittered
grid, 1 mm noise, a pothole every 4 m, at UTM-like offsets), generated
straight into LAZ. Each run is ``analyze_tiled(path, tile, out=..., client=
LocalCluster(workers))`` in a fresh process, writing ``analysis.json``,
``points.laz`` (and with ``--npz`` ``points.npz``), the outlines and ``report.html``; the result
folder is deleted after the check unless ``--keep``. Measured: the wall time of the run and
of its phases (cut, plan, tiles, the per-point assembly), the sizes of the
per-point files, the peak resident memory (``VmHWM``) of the client before
the assembly (the plan and the cut) and during it (``VmHWM`` is reset with
``/proc/self/clear_refs`` when the last tile finishes), and of each worker.
The assembled ``points.laz`` is then checked against the run's
``analysis.json`` chunk by chunk (every point's ``deformation`` is the
deformation whose footprint holds it). The result folder's size (work files
included) is sampled every 5 s: its peak on disk.

``--assembly-only`` measures the assembly alone on stand-in tile results
(:func:`synthetic_tiles`) over the cut of a run stopped after its cut: for a
size whose tiles would not finish on the machine at hand.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _run_one import _can_reset_hwm  # noqa: E402  (resets VmHWM; False where it cannot)
from bench_corridor import _peak_mib, generate  # noqa: E402


def run_one(path: str, tile: float, workers: int, out: str, npz: bool = False) -> dict:
    from curvskel.tiles import analyze_tiled

    before = {}

    def progress(done, total):
        if done == total:  # the tiles are done: the assembly starts
            before["client_peak_mib"] = _peak_mib()
            before["reset"] = _can_reset_hwm()

    t = time.perf_counter()
    peaks = []
    if workers:
        from distributed import Client, LocalCluster

        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
        t = time.perf_counter()
        res = analyze_tiled(
            path, tile, out=out, client=client, progress=progress, report=True, npz=npz
        )
        wall = time.perf_counter() - t
        peaks = list(client.run(_peak_mib).values())
        client.close()
        cluster.close()
    else:
        res = analyze_tiled(path, tile, out=out, progress=progress, report=True, npz=npz)
        wall = time.perf_counter() - t
    assembly_peak = _peak_mib()
    sizes = {p.name: p.stat().st_size for p in Path(out).iterdir() if p.is_file()}
    return {
        "wall_s": wall,
        "timings": res.timings,
        "tiles": len(res.tiles),
        "n_deformations": res.n_deformations,
        "worker_peak_mib": peaks,
        "client_peak_before_assembly_mib": before.get("client_peak_mib"),
        "client_peak_assembly_mib": assembly_peak if before.get("reset") else None,
        "sizes": sizes,
    }


def check(out: Path) -> dict:
    """``points.laz`` against ``analysis.json``, chunk by chunk."""
    import laspy
    import numpy as np

    doc = json.loads((out / "analysis.json").read_text())
    owner = {}
    for d in doc["deformations"]:
        for g in d["footprint"]:
            owner[g] = d["id"]
    start = bad = labelled = 0
    t = time.perf_counter()
    with laspy.open(out / "points.laz") as reader:
        for chunk in reader.chunk_iterator(1_000_000):
            ids = np.asarray(chunk["deformation"])
            for k in np.flatnonzero(ids >= 0):
                labelled += 1
                bad += owner.get(start + int(k), -1) != ids[k]
            start += len(chunk)
    return {
        "points_read": int(start),
        "labelled": int(labelled),
        "footprint_points": len(owner),
        "mismatched": int(bad),
        "read_s": time.perf_counter() - t,
    }


def synthetic_tiles(out: Path, laz: Path, truth: dict, seed: int = 0) -> dict:
    """The tiles' per-point files and deformations a finished run would leave, made without the analysis.

    For the assembly alone at a size whose tiles would not finish here: ``out/tiles/cells`` (the cut
    survey, from a real run stopped after its cut) gives every point's gid and coordinates; the
    results are seeded stand-ins (curvature |N(0, 2e-4)|, normals near +z, heights N(0, 1 mm));
    each simulated pothole is one deformation whose footprint is its points (within its radius),
    its boundary the outer tenth of them. Written as the tiles write them (``POINT_DTYPE``); each cell
    is deleted once turned into its tile's file (a finished run deletes the cells too), so that the
    disk holds the survey once.
    """
    import numpy as np

    from curvskel.tiles._cut import CELL_DTYPE
    from curvskel.tiles._points import POINT_DTYPE, POINTS_DIR, tile_points_path

    cells = out / "tiles" / "cells"
    folder = out / "tiles" / POINTS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    off = np.asarray(truth["offset"], dtype=float) if "offset" in truth else np.zeros(3)
    holes = truth["potholes"]
    hx = np.array([h["x"] for h in holes]) + off[0]
    hy = np.array([h["y"] for h in holes]) + off[1]
    hr = np.array([h["radius"] for h in holes])
    found: dict[int, list] = {}
    records, files = [], []
    for cell in sorted(cells.glob("cell_*.bin")):
        i, j = map(int, cell.stem.split("_")[1:])
        rec = np.fromfile(cell, dtype=CELL_DTYPE)
        rows = np.empty(len(rec), dtype=POINT_DTYPE)
        rows["gid"], rows["xyz"] = rec["gid"], rec["xyz"]
        rows["curvature"] = np.abs(rng.normal(0.0, 2e-4, len(rec)))
        nrm = np.column_stack(
            [rng.normal(0, 0.01, len(rec)), rng.normal(0, 0.01, len(rec)), np.ones(len(rec))]
        )
        rows["normals"] = nrm / np.linalg.norm(nrm, axis=1)[:, None]
        rows["eigenvalues"] = np.abs(rng.normal(0.0, 1e-7, (len(rec), 3)))
        rows["height"] = rng.normal(0.0, 1e-3, len(rec))
        x, y = rec["xyz"][:, 0], rec["xyz"][:, 1]
        for k in np.flatnonzero((hx > x.min() - 0.5) & (hx < x.max() + 0.5)):
            d = np.hypot(x - hx[k], y - hy[k])
            inside = d < hr[k]
            if inside.any():
                found.setdefault(int(k), []).append((rec["gid"][inside], d[inside]))
        path = tile_points_path(folder, i, j)
        np.save(path, rows)
        cell.unlink()
        files.append(path)
        records.append(
            {"tile": [i, j], "n_core": len(rows), "max_curvature": float(rows["curvature"].max())}
        )
    deformations = []
    for k, parts in sorted(found.items()):
        gid = np.concatenate([g for g, _ in parts])
        dist = np.concatenate([d for _, d in parts])
        order = np.argsort(gid)
        gid, dist = gid[order], dist[order]
        ring = gid[dist > 0.9 * hr[k]]
        deformations.append(
            {
                "id": len(deformations),
                "footprint": gid.tolist(),
                "boundary_indices": ring.tolist(),
                "critical_point": {"index": int(gid[np.argmin(dist)])},
                "paths": [],
            }
        )
    return {"files": files, "records": records, "deformations": deformations}


def assembly_only(laz: str, out: str, truth_path: str) -> dict:
    """The per-point assembly alone (``assemble_points``, LAZ + curvature histogram + the report's
    display sample) on :func:`synthetic_tiles`, with this process's peak memory during it."""
    from curvskel.core.defaults import HISTOGRAM_BINS, N_LEVELS
    from curvskel.tiles._points import assemble_points
    from curvskel.viz._report_view3d import MAX_VIEW_POINTS

    out_p = Path(out)
    t = time.perf_counter()
    made = synthetic_tiles(out_p, Path(laz), json.loads(Path(truth_path).read_text()))
    made_s = time.perf_counter() - t
    n = sum(r["n_core"] for r in made["records"])
    before = _peak_mib()
    reset = _can_reset_hwm()
    stage = out_p / "stage"
    stage.mkdir(exist_ok=True)
    t = time.perf_counter()
    got = assemble_points(
        made["files"],
        out_p / "tiles",
        stage,
        made["records"],
        made["deformations"],
        n_points=n,
        boundary_threshold=1e-3,
        n_levels=N_LEVELS,
        las_source=laz,
        npz=False,
        bins=HISTOGRAM_BINS,
        view_points=MAX_VIEW_POINTS,
    )
    wall = time.perf_counter() - t
    return {
        "points": n,
        "deformations": len(made["deformations"]),
        "synthetic_tiles_s": made_s,
        "peak_before_mib": before,
        "assembly_peak_mib": _peak_mib() if reset else None,
        "assembly_s": wall,
        "seconds": got["seconds"],
        "sample_points": len(got["sample"].get("gid", [])),
        "sizes": {p.name: p.stat().st_size for p in got["written"]},
        "tile_files_bytes": sum(p.stat().st_size for p in made["files"]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=float, nargs="+", default=[10e6])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tile", type=float, default=10.0)
    ap.add_argument("--dir", default=str(Path(tempfile.gettempdir()) / "survey_tiles"))
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--npz", action="store_true", help="also points.npz (stored), beside points.laz"
    )
    ap.add_argument(
        "--keep",
        action="store_true",
        help="keep the result folder (default: deleted after the check)",
    )
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    ap.add_argument(
        "--assembly-only",
        nargs=3,
        metavar=("LAZ", "OUT", "TRUTH"),
        help="the assembly alone on synthetic tile results over OUT/tiles/cells (a run stopped "
        "after its cut); prints one JSON line",
    )
    a = ap.parse_args(argv)
    if a.assembly_only:
        print(json.dumps(assembly_only(*a.assembly_only), default=float))
        return 0
    if a.one:
        print(
            json.dumps(run_one(a.one[0], float(a.one[1]), int(a.one[2]), a.one[3], a.one[4] == "1"))
        )
        return 0
    folder = Path(a.dir)
    folder.mkdir(parents=True, exist_ok=True)
    for n in a.points:
        laz = folder / f"corridor_{int(n / 1e6)}M.laz"
        truth = (
            json.loads(laz.with_suffix(".truth.json").read_text())
            if laz.exists()
            else generate(laz, n)
        )
        out = folder / f"out_{int(n / 1e6)}M"
        load = os.getloadavg()
        with tempfile.TemporaryFile("w+") as log:
            proc = subprocess.Popen(
                [
                    sys.executable,
                    __file__,
                    "--one",
                    str(laz),
                    str(a.tile),
                    str(a.workers),
                    str(out),
                    "1" if a.npz else "0",
                ],
                stdout=log,
                text=True,
            )
            from curvskel.io._atomic import folder_bytes

            disk = 0
            while proc.poll() is None:  # the result folder's size (work files included), every 5 s
                disk = max(disk, folder_bytes(out))
                time.sleep(5)
            if proc.returncode:
                raise SystemExit(f"the run failed ({proc.returncode})")
            log.seek(0)
            rec = json.loads(log.read().strip().splitlines()[-1])
        rec["out_folder_peak_bytes"] = disk
        rec.update(
            points=truth["n_points"],
            workers=a.workers,
            tile=a.tile,
            laz_bytes=laz.stat().st_size,
            load_before=load,
            load_after=os.getloadavg(),
            check=check(out),
            npz=a.npz,
            date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        )
        if not a.keep:
            shutil.rmtree(out, ignore_errors=True)
        line = json.dumps(rec, default=float)
        print(line, flush=True)
        if a.json:
            with open(a.json, "a") as fh:
                fh.write(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
