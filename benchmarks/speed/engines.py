"""The two engines of an organized frame side by side, and the radius engine against itself (run by hand).

    python benchmarks/speed/engines.py --out benchmarks/speed/engines.md

For every real organized frame of ``../shared/data`` (mOSD, PCL, TUM) and two
simulated pressed frames: ``analyze()`` (metric balls of the automatic radius)
and ``analyze(window="auto")`` (square pixel windows spanning it), their counts
and the best footprint IoU of each deformation of one in the other; then the
radius engine again at 0.95 and 1.05 times its own automatic radius (the same
ladder of coarser scales above it), which says how far two engines that differ
by a few per cent can be expected to agree at all on that frame. Where the frame
carries object labels (mOSD), the best IoU of each labelled object too.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT / "src"))

import curvskel  # noqa: E402
from curvskel.core.scale import choose_radius  # noqa: E402
from curvskel.io import read_cloud  # noqa: E402

FRAMES = {
    "mOSD test0": "pcl_data_mosd/test0.pcd",
    "mOSD test9": "pcl_data_mosd/test9.pcd",
    "mOSD test16": "pcl_data_mosd/test16.pcd",
    "mOSD learn3": "pcl_data_mosd/learn3.pcd",
    "PCL capture0001": "pcl_data_tutorials/capture0001.pcd",
    "PCL milk carton": "pcl_test/milk_cartoon_all_small_clorox.pcd",
    "TUM depth PNG": "open3d_tum_rgbd/TUM_depth.png",
}


def _load(rel):
    if rel.endswith(".png"):
        # the TUM RGB-D convention: 5000 raw units per metre (the JSON does not say it)
        return read_cloud(
            DATA / rel,
            intrinsics=DATA / "open3d_tum_rgbd" / "camera_primesense.json",
            depth_scale=5000,
        )
    return read_cloud(DATA / rel)


def _pressed(width, height, focal):
    """The sphere's press at its peak (8 mm), as tests/core/test_multiscale.py's engine test."""
    from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.008)
    seq = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=width, height=height, fx=focal, depth_noise=1.5e-3),
        rng=0,
    )
    return seq.frames[traj.peak_frame].cloud


def _footprints(result):
    return [np.flatnonzero(result.region == d.id) for d in result.deformations]


def _best_iou(a, b):
    """For each footprint of ``a``, its best IoU with one of ``b``."""
    out = []
    for x in a:
        out.append(max([np.intersect1d(x, y).size / np.union1d(x, y).size for y in b] or [0.0]))
    return out


def _fmt(values):
    return "[" + ", ".join(f"{v:.2f}" for v in values) + "]"


def run(frames):
    rows = []
    for name, cloud in frames:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            choice = choose_radius(cloud)
            t = time.perf_counter()
            by_radius = curvskel.analyze(cloud, scale=choice)
            t_radius = time.perf_counter() - t
            t = time.perf_counter()
            by_window = curvskel.analyze(cloud, window="auto")
            t_window = time.perf_counter() - t
            shifted = [
                curvskel.analyze(cloud, scale=replace(choice, radius=choice.radius * f))
                for f in (0.95, 1.05)
            ]
        fa, fb = _footprints(by_radius), _footprints(by_window)
        row = {
            "frame": name,
            "radius": by_radius.n_deformations,
            "window": by_window.n_deformations,
            "r_to_w": _fmt(_best_iou(fa, fb)),
            "w_to_r": _fmt(_best_iou(fb, fa)),
            "r095": f"{shifted[0].n_deformations} {_fmt(_best_iou(fa, _footprints(shifted[0])))}",
            "r105": f"{shifted[1].n_deformations} {_fmt(_best_iou(fa, _footprints(shifted[1])))}",
            "times": f"{t_radius:.2f} / {t_window:.2f}",
        }
        labels = cloud.fields.get("label") if cloud.fields else None
        if labels is not None:
            lab = np.asarray(labels).astype(int)
            objects = [np.flatnonzero(lab == v) for v in np.unique(lab[lab >= 20])]
            row["objects"] = f"{_fmt(_best_iou(objects, fa))} / {_fmt(_best_iou(objects, fb))}"
        rows.append(row)
        print(row, flush=True)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("engines.md"))
    args = parser.parse_args(argv)
    frames = [(name, _load(rel)) for name, rel in FRAMES.items() if (DATA / rel).exists()]
    frames += [
        (f"simulated press {w} x {h}", _pressed(w, h, f))
        for w, h, f in ((160, 120, 143.0), (320, 240, 285.0))
    ]
    rows = run(frames)
    import os
    import platform

    load = os.getloadavg()
    lines = [
        "# Radius balls vs pixel windows on organized frames",
        "",
        f"`python benchmarks/speed/engines.py`, {time.strftime('%Y-%m-%d')}, curvskel {curvskel.__version__}, "
        f"{platform.machine()} {os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        "(times are wall seconds under that load).",
        "",
        '`radius` / `window`: deformations found by `analyze()` and `analyze(window="auto")`; '
        "`r→w`: for each radius deformation, its best footprint IoU with a window one (and `w→r` the "
        "other way); `0.95 r` / `1.05 r`: the radius engine at 0.95 and 1.05 times its own automatic "
        "radius, its count and the best IoU of each default deformation in it; `objects`: for each "
        "labelled mOSD object, its best IoU with a radius / window footprint.",
        "",
        "| frame | radius | window | r→w | w→r | 0.95 r | 1.05 r | objects (radius / window) | s (radius / window) |",
        "|---|---:|---:|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['frame']} | {r['radius']} | {r['window']} | {r['r_to_w']} | {r['w_to_r']} | "
            f"{r['r095']} | {r['r105']} | {r.get('objects', '')} | {r['times']} |"
        )
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
