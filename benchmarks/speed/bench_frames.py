"""Depth-camera frames: per-frame speed of curvskel's organized fast path (run by hand).

    python benchmarks/speed/bench_frames.py [--frames 60] [--out benchmarks/speed/bench_frames.md]
    python benchmarks/speed/bench_frames.py --load 2     # beside 2 busy processes (bench_load.py, bench_load.md)

Three parts, all on 640 x 480 frames:

1. *Curvature stage.* ``compute_curvature`` on image windows (running window
   moments, O(1) per pixel) against the same windows gathered point by point
   (curvskel's CSR kernel), a plain numpy ``eigh`` reference (accuracy, on
   2 000 pixels) and Open3D's ``estimate_normals`` + ``estimate_covariances``
   (k = 30, on the frame's valid points: Open3D has no organized path; run
   in its own process).
2. *Full pipeline, sustained.* A simulated 60-frame pressing sequence (sphere
   R 30 mm, 8 mm deep, depth noise 1.5e-3 z^2, fx 570 px) through
   ``analyze_sequence(window="auto")`` with and without ``reference="first"``:
   every frame's wall time (curvature to skeleton and descriptors, frame
   already in memory), median, 90th percentile and frames per second; and the
   default automatic *radius* on a few frames for comparison.
3. *Real frames.* The Kinect-class frames in ``../shared/data``:
   ``analyze(window="auto")`` against the default ``analyze()``.

curvskel runs in this process after a warm-up (numba caches loaded); Open3D in
a child process. Medians over frames; the machine and date are written with
the results.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_analyze import machine_info  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
REAL_FRAMES = [
    "pcl_data_mosd/test0.pcd",
    "pcl_data_mosd/test9.pcd",
    "pcl_data_mosd/test16.pcd",
    "pcl_data_mosd/learn3.pcd",
    "open3d_tum_rgbd/TUM_depth.png",
]


def simulate(frames: int):
    """The benchmark's pressing sequence (a ``SimSequence``: clouds and ground truth)."""
    from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(
        n_frames=frames,
        approach=frames // 6,
        press=frames // 3,
        hold=frames // 4,
        release=frames - frames // 6 - frames // 3 - frames // 4,
        max_depth=0.008,
    )
    return simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=640, height=480, fx=570.0, depth_noise=1.5e-3),
        rng=0,
    )


def _median_time(fn, repeat, *args, **kwargs):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(*args, **kwargs)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


def curvature_stage(clouds, windows, repeat=3):
    from curvskel._kernels.eigen import pca_rows as _pca
    from curvskel.core.curvature import compute_curvature
    from curvskel.core.neighbors import neighbors_window

    rows = []
    rng = np.random.default_rng(0)
    for w in windows:
        running, gathered, errors = [], [], []
        # Load or compile this window's kernel
        warm = neighbors_window(clouds[0].valid, clouds[0].shape, w)
        compute_curvature(np.ascontiguousarray(clouds[0].points), warm)
        for cloud in clouds:
            pts = np.ascontiguousarray(cloud.points)
            nb = neighbors_window(cloud.valid, cloud.shape, w)
            t_run, field = _median_time(compute_curvature, repeat, pts, nb)
            nb_csr = neighbors_window(cloud.valid, cloud.shape, w)
            nb_csr.indptr  # noqa: B018 - list the rows (not timed): the gathered kernel reads them
            evals = np.empty((len(pts), 3))
            normals = np.empty((len(pts), 3))
            t_gat, _ = _median_time(
                _pca, repeat, pts, nb_csr.indptr, nb_csr.indices, evals, normals
            )
            probe = rng.choice(np.flatnonzero(field.defined), 2000, replace=False)
            ref = []
            for i in probe:
                q = pts[nb_csr[i]]
                d = q - q.mean(axis=0)
                lam = np.linalg.eigvalsh(d.T @ d / len(q))
                ref.append(lam[0] / lam.sum())
            errors.append(float(np.max(np.abs(field.curvature[probe] - np.array(ref)))))
            running.append(t_run)
            gathered.append(t_gat)
        rows.append(
            {
                "window": w,
                "running_ms": 1e3 * float(np.median(running)),
                "gathered_ms": 1e3 * float(np.median(gathered)),
                "max_abs_err": max(errors),
                "valid": int(np.median([c.n_valid for c in clouds])),
            }
        )
    return rows


def open3d_child(paths, repeat):
    out = subprocess.run(
        [sys.executable, __file__, "--open3d-child", *map(str, paths), "--repeat", str(repeat)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _open3d_curvature(pc, param):
    pc.estimate_normals(param)
    pc.estimate_covariances(param)
    lam = np.linalg.eigvalsh(np.asarray(pc.covariances))
    return lam[:, 0] / lam.sum(axis=1)


def _open3d_main(paths, repeat):
    import open3d as o3d

    normals, both = [], []
    for p in paths:
        pts = np.load(p)
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        param = o3d.geometry.KDTreeSearchParamKNN(30)
        pc.estimate_normals(param)  # warm-up
        t_n, _ = _median_time(pc.estimate_normals, repeat, param)
        t_b, _ = _median_time(_open3d_curvature, repeat, pc, param)
        normals.append(t_n)
        both.append(t_b)
    print(
        json.dumps(
            {
                "version": o3d.__version__,
                "normals_ms": 1e3 * float(np.median(normals)),
                "normals_curvature_ms": 1e3 * float(np.median(both)),
            }
        )
    )


def sustained(clouds, **options):
    from curvskel.sequence import analyze_sequence

    stamps, stages, found = [], [], []

    def tick(_index, _label, analysis, *_):
        stamps.append(time.perf_counter())
        stages.append(analysis.timings)
        found.append(analysis.deformations)  # small: footprints, skeletons, descriptors

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        seq = analyze_sequence(clouds, on_frame=tick, **options)
    # the first interval also holds the one-off choices: the scale, the reference frame's analysis
    per_frame = np.diff([t0] + stamps)[1:]
    return {
        "median_ms": 1e3 * float(np.median(per_frame)),
        "p90_ms": 1e3 * float(np.percentile(per_frame, 90)),
        "fps": 1.0 / float(np.median(per_frame)),
        "frames": len(per_frame),
        "with_deformation": sum(1 for f in seq.frames if f.n_deformations),
        "deformations": found,
        "onset": seq.onset,
        "peak": seq.peak,
        "window": seq.parameters["options"].get("window"),
        "stages_ms": {
            k: round(1e3 * float(np.median([t.get(k, 0.0) for t in stages[1:]])), 1)
            for k in stages[-1]
        },
    }


def decimated(sim, steps):
    """``sustained`` on every frame decimated by each step, scored against the simulation's truth
    at the kept pixels: depth of the deepest detection, footprint IoU, frames whose verdict
    (a deformation or none) matches the truth."""
    h, w = sim.frames[0].cloud.shape
    rows = []
    for step in steps:
        clouds = [f.cloud.decimate(step) for f in sim.frames]
        row = sustained(clouds, window="auto", reference="first")
        depth_err, ious, agree = [], [], 0
        for frame, found_here in zip(sim.frames, row.pop("deformations"), strict=True):
            truths = frame.truth["deformations"]
            agree += bool(truths) == bool(found_here)
            if not (truths and found_here):
                continue
            d = max(found_here, key=lambda x: abs(x.description.depth))
            depth_err.append(abs(abs(d.description.depth) - abs(truths[0]["depth"])))
            truth = (frame.labels.reshape(h, w)[::step, ::step] >= 0).ravel()
            found = np.zeros(truth.size, dtype=bool)
            found[d.region.indices] = True
            ious.append((found & truth).sum() / max((found | truth).sum(), 1))
        rows.append(
            dict(
                row,
                step=step,
                shape=clouds[0].shape,
                valid=int(np.median([c.n_valid for c in clouds])),
                depth_err_mm=1e3 * float(np.median(depth_err)),
                depth_err_max_mm=1e3 * float(np.max(depth_err)),
                iou=float(np.median(ious)),
                agree=agree,
                n_frames=len(sim.frames),
            )
        )
    return rows


def real_frames(repeat):
    from curvskel import analyze
    from curvskel.io import read_cloud

    rows = []
    for rel in REAL_FRAMES:
        path = SHARED / rel
        if not path.exists():
            continue
        kw = {}
        if path.suffix == ".png":
            kw["intrinsics"] = str(SHARED / "open3d_tum_rgbd" / "camera_primesense.json")
        cloud = read_cloud(path, **kw)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            analyze(cloud, window="auto")
            t_w, res_w = _median_time(analyze, repeat, cloud, window="auto")
            t_r, res_r = _median_time(analyze, 1, cloud)
        rows.append(
            {
                "frame": rel,
                "valid": cloud.n_valid,
                "window": res_w.parameters["neighborhood"]["value"],
                "window_ms": 1e3 * t_w,
                "radius_ms": 1e3 * t_r,
                "radius": res_r.parameters["neighborhood"]["value"],
                "found_window": res_w.n_deformations,
                "found_radius": res_r.n_deformations,
                "stages_window": {k: round(1e3 * v, 1) for k, v in res_w.timings.items()},
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).with_name("bench_frames.md")))
    ap.add_argument("--open3d-child", nargs="*", default=None, help=argparse.SUPPRESS)
    ap.add_argument(
        "--load",
        type=int,
        default=None,
        help="Only the busy-computer comparison: frames beside this many CPU-bound processes and "
        "without, per threading setting (bench_load.py, writes bench_load.md).",
    )
    args = ap.parse_args()
    if args.load is not None:
        import bench_load  # benchmarks/ is on the path

        bench_load.main(["--load", str(args.load)])
        return
    if args.open3d_child is not None:
        _open3d_main(args.open3d_child, args.repeat)
        return
    start = datetime.now(timezone.utc)
    load_before = os.getloadavg()[0]
    import tempfile

    from curvskel import analyze

    sim = simulate(args.frames)
    clouds = [f.cloud for f in sim.frames]
    with warnings.catch_warnings():  # warm-up: load or compile every kernel once
        warnings.simplefilter("ignore")
        analyze(clouds[len(clouds) // 2], window="auto")
        analyze(clouds[len(clouds) // 2], window="auto", reference=clouds[0])
    probe = [clouds[len(clouds) // 2], clouds[-1]]
    auto = analyze(probe[0], window="auto").parameters["neighborhood"]["value"]
    stage = curvature_stage(probe, sorted({5, auto}), repeat=args.repeat)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i, c in enumerate(probe):
            p = Path(tmp) / f"f{i}.npy"
            np.save(p, c.points[c.valid])
            paths.append(p)
        o3d = open3d_child(paths, args.repeat)
    runs = {
        "window auto, reference first": sustained(clouds, window="auto", reference="first"),
        "window auto, no reference": sustained(clouds, window="auto"),
        "automatic radius, reference first (12 frames)": sustained(
            clouds[:: max(1, len(clouds) // 12)], reference="first"
        ),
    }
    for r in runs.values():
        r.pop("deformations")
    steps = decimated(sim, (1, 2, 3, 4))
    real = real_frames(args.repeat)
    info = machine_info()
    info["load"] = (load_before, os.getloadavg()[0])
    write(args, start, info, stage, o3d, runs, steps, real)


def write(args, start, info, stage, o3d, runs, steps, real):
    v = info["versions"]
    lines = [
        "# curvskel on depth-camera frames (640 x 480)",
        "",
        f"Written by `benchmarks/speed/bench_frames.py --frames {args.frames} --repeat {args.repeat}`, started "
        f"{start:%Y-%m-%d %H:%M} UTC. Machine: {info['cpu']}, {info['cores']} cores "
        f"({info['usable_cores']} usable), {info['ram_gib']:.1f} GiB RAM, Linux {info['kernel']}; Python "
        f"{info['python']}, curvskel {v['curvskel']}, numpy {v['numpy']}, scipy {v['scipy']}, numba {v['numba']}, "
        f"open3d {o3d.get('version', 'not run: ' + o3d.get('error', '?'))}. 1-minute load average "
        f"{info['load'][0]:.2f} at the start, {info['load'][1]:.2f} at the end (the machine is shared with "
        "other jobs).",
        "",
        "## Curvature stage (per frame, median over frames of the median of repeats)",
        "",
        "Simulated pressing frames (sheet filling part of the view). *Window path*: "
        "`compute_curvature(points, neighbors_window(...))`, curvature + normals + eigenvalues of every "
        "valid pixel (windows up to 7 x 7 read directly, wider ones by running moments); *gathered*: the "
        "same windows listed and gathered point by point (curvskel's CSR kernel, same eigen-solver; "
        "listing them is not timed). Accuracy: max |Δcurvature| against numpy `eigvalsh` of the "
        "centred window covariance, 2 000 pixels per frame.",
        "",
        "| window | valid pixels | window path ms | gathered ms | ratio | max \\|Δc\\| vs numpy |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for r in stage:
        lines.append(
            f"| {r['window']} x {r['window']} | {r['valid']} | {r['running_ms']:.1f} | "
            f"{r['gathered_ms']:.1f} | {r['running_ms'] / r['gathered_ms']:.2f} | {r['max_abs_err']:.1e} |"
        )
    if "normals_ms" in o3d:
        lines += [
            "",
            f"Open3D {o3d['version']} on the same frames' valid points (k = 30 kd-tree; no organized "
            f"path): `estimate_normals` {o3d['normals_ms']:.1f} ms, normals + `estimate_covariances` + "
            f"eigvalsh {o3d['normals_curvature_ms']:.1f} ms per frame.",
        ]
    lines += [
        "",
        "## Whole pipeline, sustained over the sequence",
        "",
        f"`analyze_sequence` on {args.frames} simulated 640 x 480 frames in memory (sphere R 30 mm pressed "
        "8 mm, approach / press / hold / release). Per-frame wall time from one frame's result to the "
        "next: curvature, thresholds, adjacency, footprints, skeleton, descriptors, tracking.",
        "",
        "| run | frames | median ms | p90 ms | frames/s | frames with a deformation | onset / peak |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, r in runs.items():
        lines.append(
            f"| {name} | {r['frames']} | {r['median_ms']:.0f} | {r['p90_ms']:.0f} | {r['fps']:.1f} | "
            f"{r['with_deformation']} | {r['onset']} / {r['peak']} |"
        )
    lines += [
        "",
        "Median stage times per frame (ms; `analyze`'s own timings, so tracking is outside them): "
        + "; ".join(
            f"{name}: " + ", ".join(f"{k} {v}" for k, v in r["stages_ms"].items())
            for name, r in runs.items()
        ),
    ]
    lines += [
        "",
        "## Decimated frames: resolution for frame rate",
        "",
        "The same sequence with `PointCloud.decimate(step)` (every step-th pixel of every step-th row) "
        'before the analysis, `window="auto"`, `reference="first"`; scored against the '
        "simulation's ground truth at the kept pixels: depth error of the deepest detection (median and "
        "max over the frames where both the truth and the analysis have a deformation), footprint IoU "
        "(median), and the frames whose verdict (a deformation, or none) matches the truth.",
        "",
        "| step | grid | valid pixels | window | median ms | frames/s | depth error mm (max) | IoU | verdict right |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in steps:
        lines.append(
            f"| {r['step']} | {r['shape'][0]} x {r['shape'][1]} | {r['valid']} | {r['window']} | "
            f"{r['median_ms']:.0f} | {r['fps']:.1f} | {r['depth_err_mm']:.2f} ({r['depth_err_max_mm']:.2f}) | "
            f"{r['iou']:.2f} | {r['agree']} / {r['n_frames']} |"
        )
    lines += [
        "",
        "## Real frames",
        "",
        '`analyze(cloud, window="auto")` (median of repeats) against the default `analyze(cloud)` '
        "(automatic radius, one run). These are cluttered rooms and tables, not pressing scenes: "
        "object edges are found as deformations.",
        "",
        "| frame | valid points | window | window ms | radius (m) | radius ms | speed-up | found (window / radius) |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in real:
        lines.append(
            f"| {r['frame']} | {r['valid']} | {r['window']} | {r['window_ms']:.0f} | {r['radius']:.4f} | "
            f"{r['radius_ms']:.0f} | {r['radius_ms'] / r['window_ms']:.1f} | "
            f"{r['found_window']} / {r['found_radius']} |"
        )
    if real:
        lines += [
            "",
            "Stages of the window runs (ms): "
            + "; ".join(
                f"{r['frame'].split('/')[-1]}: "
                + ", ".join(f"{k} {v}" for k, v in r["stages_window"].items())
                for r in real
            ),
        ]
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
