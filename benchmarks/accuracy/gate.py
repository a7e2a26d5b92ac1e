"""The change gate against the ungated analysis on simulated fixed-camera presses (run by hand;
writes benchmarks/accuracy/gate.md).

    python benchmarks/accuracy/gate.py [--frames 30] [--out benchmarks/accuracy/gate.md]

Each scene is analysed twice by ``analyze_sequence`` with the same options, ``gate=True`` (the
default) and ``gate=False``: the fixed-camera benchmark's sphere press (``fixed_camera.py``'s
``sphere_press``: head-on, tilted 45 degrees, tilted with the tool drawn; reference
``"first:5"``), with the automatic radius and with ``window="auto"``; and the camera rows of
``evaluate_scenes.py`` that use a reference (every indenter, depth noise 1.5e-3 z^2, and the
camera tilted 40 degrees with the tool in view; reference ``"first"``). Per scene: the region
IoU of the gated result against the ungated one over the frames where either found a
deformation (mean and least), the frames whose deformation count differs, each one's mean
region IoU against the truth's footprints (frames where the truth or the result has one), its
onset and its deepest depth, and the median seconds per frame of each (in the same run; the
frames gated as idle counted).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from evaluate_scenes import INDENTERS  # noqa: E402
from fixed_camera import sphere_press  # noqa: E402

from curvskel import __version__  # noqa: E402
from curvskel.sequence import analyze_sequence  # noqa: E402
from curvskel.simulate import Camera, Fingertip, Sheet, Sphere, Trajectory, simulate_sequence  # noqa: E402


def trajectory(frames):
    return Trajectory(
        n_frames=frames,
        approach=frames // 6,
        press=frames // 3,
        hold=frames // 4,
        release=frames - frames // 6 - frames // 3 - frames // 4,
        max_depth=0.008,
    )


def scenes(frames):
    for tilt, tool in ((0, False), (45, False), (45, True)):
        name = f"sphere press, {tilt} deg" + (", tool in view" if tool else "")
        yield name, "first:5", {}, lambda t=tilt, o=tool: sphere_press(frames, t, o)
        yield name, "first:5", {"window": "auto"}, lambda t=tilt, o=tool: sphere_press(frames, t, o)
    for name, make in INDENTERS.items():
        yield (
            f"{name}, camera noise 1.5e-3 z^2",
            "first",
            {},
            lambda m=make: simulate_sequence(
                m(),
                trajectory(frames),
                sheet=Sheet(size=(0.2, 0.2)),
                sampling="camera",
                rng=1,
                camera=Camera(depth_noise=1.5e-3),
            ),
        )
        if all(isinstance(i, (Sphere, Fingertip)) for i in make()):
            yield (
                f"{name}, tilted 40 deg, tool in view",
                "first",
                {},
                lambda m=make: simulate_sequence(
                    m(),
                    trajectory(frames),
                    sheet=Sheet(size=(0.2, 0.2)),
                    sampling="camera",
                    rng=1,
                    show_indenter=True,
                    camera=Camera(depth_noise=1.5e-3, tilt=math.radians(40)),
                ),
            )


def run(seq, reference, options, gate):
    stamps = []
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_sequence(
            [f.cloud for f in seq.frames],
            reference=reference,
            keep_analyses=True,
            gate=gate,
            on_frame=lambda i, *_: stamps.append(time.perf_counter()),
            **options,
        )
    per_frame = np.diff([t0] + stamps)
    return result, per_frame


def iou(a, b):
    u = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / u if u else None


def compare(seq, gated, ungated):
    pair, truth_g, truth_u, differ = [], [], [], 0
    for k, f in enumerate(seq.frames):
        g, u = gated.analyses[k], ungated.analyses[k]
        rg, ru, t = g.region >= 0, u.region >= 0, f.labels >= 0
        differ += g.n_deformations != u.n_deformations
        if rg.any() or ru.any():
            pair.append(iou(rg, ru))
        for out, r in ((truth_g, rg), (truth_u, ru)):
            v = iou(r, t)
            if v is not None:
                out.append(v)
    return pair, truth_g, truth_u, differ


def deepest(result):
    depths = [abs(d["depth"]) for f in result.frames for d in f.deformations]
    return 1e3 * max(depths) if depths else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--out", default=str(Path(__file__).with_name("gate.md")))
    ap.add_argument("--only", default=None, help="scenes whose name contains this")
    args = ap.parse_args()
    load0, started, rows = os.getloadavg(), datetime.now(timezone.utc), []
    for name, reference, options, make in scenes(args.frames):
        if args.only and args.only not in name:
            continue
        seq = make()
        gated, tg = run(seq, reference, options, True)
        ungated, tu = run(seq, reference, options, False)
        pair, truth_g, truth_u, differ = compare(seq, gated, ungated)
        idle = sum(
            bool(a.parameters.get("change", {}).get("gate", {}).get("idle")) for a in gated.analyses
        )
        rows.append(
            (
                name,
                reference,
                options.get("window", "radius (auto)"),
                pair,
                truth_g,
                truth_u,
                differ,
                seq.truth["onset_frame"],
                gated.onset,
                ungated.onset,
                deepest(gated),
                deepest(ungated),
                float(np.median(tg)),
                float(np.median(tu)),
                idle,
                len(seq.frames),
            )
        )
        print(
            rows[-1][:3],
            f"IoU {np.mean(pair) if pair else None} differ {differ} onset {gated.onset}/{ungated.onset}",
            f"{np.median(tg):.3f}/{np.median(tu):.3f} s",
            flush=True,
        )
    write(args.out, rows, started, load0, os.getloadavg(), args.frames)


def fmt(v, spec=".3f"):
    return "-" if v is None else format(v, spec)


def write(path, rows, started, load0, load1, frames):
    lines = [
        "# The change gate against the ungated analysis",
        "",
        f"Written by `benchmarks/accuracy/gate.py --frames {frames}` on {started:%Y-%m-%d %H:%M} UTC, curvskel "
        f"{__version__}, Python {platform.python_version()}, {platform.machine()} {os.cpu_count()} CPUs; load "
        f"average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end (shared machine).",
        "",
        "Each scene analysed by `analyze_sequence` with `gate=True` (the default) and `gate=False`, the same "
        "options otherwise. IoU gated/ungated: the region masks, over the frames where either found a "
        "deformation (mean, least). Truth IoU: each one's region against the truth's footprints, mean over "
        "the frames where either has one. Onset: the offline onset frame. Seconds: median per frame, in the "
        "same run (idle: the frames the gate found unchanged).",
        "",
        "| scene | reference | scale | IoU gated/ungated mean | least | frames differing in count | "
        "truth IoU gated | truth IoU ungated | true onset | onset gated | onset ungated | deepest gated (mm) | "
        "deepest ungated (mm) | s/frame gated | s/frame ungated | idle frames |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, ref, scale, pair, tg, tu, differ, onset, og, ou, dg, du, sg, su, idle, n in rows:
        lines.append(
            f"| {name} | {ref} | {scale} | {fmt(np.mean(pair) if pair else None)} | "
            f"{fmt(min(pair) if pair else None)} | {differ} | {fmt(np.mean(tg) if tg else None)} | "
            f"{fmt(np.mean(tu) if tu else None)} | {onset} | {og} | {ou} | {fmt(dg, '.2f')} | {fmt(du, '.2f')} | "
            f"{sg:.3f} | {su:.3f} | {idle}/{n} |"
        )
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("wrote", path)


if __name__ == "__main__":
    main()
