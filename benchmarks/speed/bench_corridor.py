"""A synthetic road corridor, tile by tile into LAZ, analysed with ``analyze_tiled`` on 1 and 2 workers.

Run by hand (not a pytest test; needs ``curvskel[survey,dask]``)::

    python benchmarks/speed/bench_corridor.py --points 10e6 30e6 [--workers 1 2] [--tile 10] \\
        [--json runs.jsonl]

It prints a table; ``benchmarks/speed/bench_corridor.md`` holds the last one, with the machine and date.

The corridor is ``--width`` m wide (default 10) at ``--spacing`` (default 1 cm,
a jittered grid), as long as ``--points`` needs, with a 1 % grade and a 2 %
cross-fall (one plane), 1 mm sensor noise and a pothole every ``--every``
metres of length (default 4): flat-bottomed, 1.5-5 cm deep, 12-30 cm in
radius, smooth walls, at seeded random places. It is generated 1 m of length
at a time straight into a LAZ file (never in memory whole) and the truth is
kept (``truth.json`` beside it).

Measured: ``analyze_tiled(path, tile, workers=N)`` wall time (cutting,
planning and the tiles; each worker count in a fresh process), points/s,
peak resident memory of the biggest worker (``/proc`` VmHWM read at the end
of every task) and of the client process, and the potholes found against the
truth (a found deformation matches a pothole when its centroid lies within
the pothole's radius of its centre).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WIDTH = 10.0
SPACING = 0.01
NOISE = 0.001
GRADE, CROSS = 0.01, 0.02


def potholes(length: float, every: float, rng) -> list[dict]:
    n = max(1, int(length / every))
    xs = (np.arange(n) + rng.uniform(0.2, 0.8, n)) * every
    out = []
    for x in xs:
        r = float(rng.uniform(0.12, 0.30))
        out.append(
            {
                "x": float(x),
                "y": float(rng.uniform(1.0 + r, WIDTH - 1.0 - r)),
                "radius": r,
                "depth": float(rng.uniform(0.015, 0.05)),
            }
        )
    return out


def _drop(x, y, holes):
    """Depth below the road of each point (flat bottom, walls a third of the radius wide)."""
    d = np.zeros(len(x))
    for h in holes:
        rho = np.hypot(x - h["x"], y - h["y"])
        wall = h["radius"] / 3.0
        t = np.clip((h["radius"] - rho) / wall, 0.0, 1.0)
        d = np.maximum(d, h["depth"] * t * t * (3 - 2 * t))
    return d


def generate(path: Path, n_points: float, *, every: float = 4.0, seed: int = 0) -> dict:
    import laspy

    rng = np.random.default_rng(seed)
    ny = int(round(WIDTH / SPACING))
    per_m = int(round(1.0 / SPACING)) * ny
    length = int(np.ceil(n_points / per_m))
    holes = potholes(float(length), every, rng)
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([1e-4, 1e-4, 1e-4])
    # Survey coordinates, as a real corridor
    header.offsets = np.array([500_000.0, 4_000_000.0, 100.0])
    t = time.perf_counter()
    n = 0
    with laspy.open(path, mode="w", header=header) as writer:
        for m in range(length):
            gx, gy = np.meshgrid(
                m + (np.arange(int(round(1 / SPACING))) + 0.5) * SPACING,
                (np.arange(ny) + 0.5) * SPACING,
                indexing="ij",
            )
            x = gx.ravel() + rng.uniform(-0.25, 0.25, gx.size) * SPACING
            y = gy.ravel() + rng.uniform(-0.25, 0.25, gy.size) * SPACING
            near = [h for h in holes if abs(h["x"] - (m + 0.5)) < 0.5 + h["radius"]]
            z = GRADE * x + CROSS * y - _drop(x, y, near) + rng.normal(0.0, NOISE, x.size)
            rec = laspy.ScaleAwarePointRecord.zeros(x.size, header=header)
            rec.x = x + header.offsets[0]
            rec.y = y + header.offsets[1]
            rec.z = z + header.offsets[2]
            writer.write_points(rec)
            n += x.size
    truth = {
        "n_points": n,
        "length_m": length,
        "width_m": WIDTH,
        "spacing_m": SPACING,
        "noise_m": NOISE,
        "offset": header.offsets.tolist(),
        "potholes": holes,
        "seconds": time.perf_counter() - t,
    }
    path.with_suffix(".truth.json").write_text(json.dumps(truth, indent=1))
    return truth


def _peak_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def run_one(path: str, tile: float, workers: int, out: str) -> dict:
    """One run in this (fresh) process; the workers' peak memory read on each worker."""
    from curvskel.tiles import analyze_tiled

    t = time.perf_counter()
    if workers:
        from distributed import Client, LocalCluster

        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
        started = time.perf_counter() - t
        t = time.perf_counter()
        res = analyze_tiled(path, tile, out=out, client=client)
        wall = time.perf_counter() - t
        peaks = list(client.run(_peak_mib).values())
        client.close()
        cluster.close()
    else:
        started = 0.0
        res = analyze_tiled(path, tile, out=out)
        wall = time.perf_counter() - t
        peaks = []
    found = [
        {
            "xyz": d["critical_point"]["xyz"],
            "centroid": d["centroid"]["value"],
            "depth": d["depth"]["value"],
            "tile": d["tile"],
        }
        for d in res.deformations
    ]
    return {
        "wall_s": wall,
        "cluster_start_s": started,
        "worker_peak_mib": peaks,
        "client_peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "tiles": len(res.tiles),
        "grown": sum(t["grown"] > 0 for t in res.tiles),
        "tile_seconds": [t["seconds"] for t in res.tiles],
        "halo": res.halo,
        "radius": res.plan.scale.radius,
        "scales": [s.radius for s in res.plan.scales],
        "found": found,
        "timings": res.timings,
    }


def score(truth: dict, found: list[dict]) -> dict:
    """Potholes found: a deformation whose centroid lies within a pothole's radius of its
    centre (the critical point, the largest curvature, sits on the rim, as often just
    outside the radius as inside); the others are false."""
    off = np.asarray(truth["offset"])
    hit = set()
    false = 0
    depth_err = []
    for d in found:
        x, y = d["centroid"][0] - off[0], d["centroid"][1] - off[1]
        best = None
        for k, h in enumerate(truth["potholes"]):
            if np.hypot(x - h["x"], y - h["y"]) <= h["radius"]:
                best = k
        if best is None:
            false += 1
        else:
            if best not in hit:
                depth_err.append(abs(abs(d["depth"]) - truth["potholes"][best]["depth"]))
            hit.add(best)
    return {
        "truth": len(truth["potholes"]),
        "found": len(hit),
        "false": false,
        "median_depth_error_mm": float(np.median(depth_err) * 1000) if depth_err else float("nan"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=float, nargs="+", default=[10e6, 30e6])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--tile", type=float, default=10.0)
    ap.add_argument("--every", type=float, default=4.0)
    ap.add_argument(
        "--dir", default=None, help="where the LAZ files go (default: a temporary folder)"
    )
    ap.add_argument("--json", default=None, help="append the raw results to this JSON-lines file")
    ap.add_argument(
        "--one", nargs=4, metavar=("PATH", "TILE", "WORKERS", "OUT"), help=argparse.SUPPRESS
    )
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(run_one(a.one[0], float(a.one[1]), int(a.one[2]), a.one[3])))
        return 0
    folder = Path(a.dir or tempfile.mkdtemp(prefix="corridor-"))
    folder.mkdir(parents=True, exist_ok=True)
    for n in a.points:
        laz = folder / f"corridor_{int(n / 1e6)}M.laz"
        truth = (
            json.loads(laz.with_suffix(".truth.json").read_text())
            if laz.exists()
            else generate(laz, n)
        )
        for w in a.workers:
            load = os.getloadavg()
            out = folder / f"out_{int(n / 1e6)}M_{w}w"
            t = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, __file__, "--one", str(laz), str(a.tile), str(w), str(out)],
                capture_output=True,
                text=True,
                check=True,
            )
            rec = json.loads(proc.stdout.strip().splitlines()[-1])
            rec.update(
                points=truth["n_points"],
                workers=w,
                tile=a.tile,
                process_s=time.perf_counter() - t,
                load_before=load,
                load_after=os.getloadavg(),
                score=score(truth, rec["found"]),
                laz_mib=laz.stat().st_size / 2**20,
                generate_s=truth.get("seconds"),
                machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
                date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            )
            rec.pop("found")
            line = json.dumps(rec)
            print(line, flush=True)
            if a.json:
                with open(a.json, "a") as fh:
                    fh.write(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
