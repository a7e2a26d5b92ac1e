"""A fixed camera against its own undeformed frames (run by hand; writes benchmarks/accuracy/fixed_camera.md).

    python benchmarks/accuracy/fixed_camera.py [--frames 60] [--real-only | --press-only]

1. Every real organized frame in ../shared/data against itself, against itself
   with fresh Kinect-class noise (sigma = 1.4e-3 z^2 along the ray, seed 1), and
   that noisy frame rounded to 1 mm depth steps: deformations found (target 0).
2. The simulated 60-frame sphere press (R 20 mm, 8 mm deep, camera at 0.5 m,
   depth noise 1.5e-3 z^2, head-on and tilted 45 degrees), its depth rounded to
   1 mm or not, against the first frame and against the first 5
   (``reference="first:5"``): mean IoU, onset.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import tempfile
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from results_file import write_run  # noqa: E402  (one results file per script: a section per run kind)

from curvskel import __version__, analyze  # noqa: E402
from curvskel.io import read_cloud  # noqa: E402
from curvskel.io.output import write_results, write_sequence_results  # noqa: E402
from curvskel.sequence import analyze_sequence, list_frames  # noqa: E402
from curvskel.sequence.evaluate import evaluate  # noqa: E402
from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence, write_sequence  # noqa: E402
from curvskel.simulate._scenefiles import _write_pcd  # noqa: E402

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
KINECT = 1.4e-3  # sigma = k z^2 along the ray (Khoshelham & Elberink 2012, Kinect v1)

GRABBER = "pcl_test/grabber_sequences/frame_20121214T142255.814212"


def real_frames():
    """(label, cloud) of every real organized frame in ../shared/data."""
    names = sorted(str(p.relative_to(DATA)) for p in DATA.glob("**/*.pcd"))
    for name in names:
        c = read_cloud(DATA / name)
        if c.organized:
            yield name, c
    g = DATA / "pcl_test" / "grabber_sequences"
    for tiff in sorted(g.glob("*_depth.tiff")):
        xml = g / "frame_20121214T142255.814212.xml"  # the one calibration of the three frames
        yield str(tiff.relative_to(DATA)), read_cloud(tiff, intrinsics=xml)
    tum = DATA / "open3d_tum_rgbd"
    yield (
        "open3d_tum_rgbd/TUM_depth.png",
        read_cloud(
            tum / "TUM_depth.png", intrinsics=tum / "camera_primesense.json", depth_scale=5000
        ),
    )


def along_ray(cloud, new_range):
    """``cloud`` with each valid point moved along its ray (from the viewpoint) to ``new_range``."""
    o = np.zeros(3) if cloud.viewpoint is None else cloud.viewpoint
    d = cloud.points - o
    r = np.linalg.norm(d, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        pts = o + d * (new_range / r)[:, None]
    return dataclasses.replace(cloud, points=np.where(cloud.valid[:, None], pts, np.nan))


def noisy(cloud, seed=1):
    o = np.zeros(3) if cloud.viewpoint is None else cloud.viewpoint
    r = np.linalg.norm(cloud.points - o, axis=1)
    z = cloud.points[:, 2]
    return along_ray(
        cloud, r + KINECT * z * z * np.random.default_rng(seed).standard_normal(len(r))
    )


def rounded(cloud, step=1e-3):
    """Depth (z) rounded to ``step``, each point moved along its ray: a 16UC1 image in millimetres."""
    z = cloud.points[:, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.round(z / step) * step / z
    return dataclasses.replace(
        cloud, points=np.where(cloud.valid[:, None], cloud.points * scale[:, None], np.nan)
    )


def run_real(rows):
    for name, cloud in real_frames():
        found = []
        for variant in ("self", "noise", "noise+1mm"):
            frame = (
                cloud
                if variant == "self"
                else noisy(cloud)
                if variant == "noise"
                else rounded(noisy(cloud))
            )
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = analyze(frame, reference=cloud)
            found.append((r.n_deformations, time.perf_counter() - t0))
        rows.append((name, cloud.n_valid, found))
        print(name, found, flush=True)


def round_scene(scene: Path):
    for f in list_frames(scene):
        c = read_cloud(f)
        _write_pcd(Path(f), rounded(c).grid)


def sphere_press(frames: int, tilt: float, tool: bool):
    """The simulated sphere press of this benchmark, the camera tilted ``tilt`` degrees, the tool
    drawn in the frames or not."""
    traj = Trajectory(
        n_frames=frames,
        approach=frames // 6,
        press=frames // 3,
        hold=frames // 4,
        release=frames - frames // 6 - frames // 3 - frames // 4,
        max_depth=0.008,
    )
    return simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        rng=1,
        camera=Camera(depth_noise=1.5e-3, tilt=np.deg2rad(tilt)),
        show_indenter=tool,
    )


def run_press(frames, rows, work: Path):
    for tilt, tool in (
        (0, False),
        (45, False),
        (45, True),
    ):  # the tool drawn: its own surface in view
        run_rounding(
            sphere_press(frames, tilt, tool),
            f"{tilt}°" + (", tool in view" if tool else ""),
            rows,
            work,
        )


def run_rounding(seq, tilt, rows, work: Path):
    for rounding in (False, True):
        case = work / f"{len(rows)}r{int(rounding)}"
        scene = write_sequence(seq, case / "scene")
        if rounding:
            round_scene(scene)
        for reference in ("first", "first:5") if tilt == "0°" else ("first:5",):
            t0 = time.perf_counter()
            result = case / reference.replace(":", "_")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                analysis = analyze_sequence(
                    list_frames(scene),
                    reference=reference,
                    on_frame=lambda i, lab, res, summ, disp, out=result: write_results(
                        res, out / "frames" / f"{i:04d}"
                    ),
                )
            write_sequence_results(analysis, result)
            s = evaluate(result, scene).summary
            rows.append(
                (tilt, "1 mm" if rounding else "none", reference, s, time.perf_counter() - t0)
            )
            print(
                rows[-1][:3],
                s["mean_iou"],
                s["recall"],
                s["precision"],
                s["true_onset"],
                s["detected_onset"],
                f"{time.perf_counter() - t0:.0f} s",
                flush=True,
            )


def visible_floor(frames: int, tilt: float = 45.0) -> list[str]:
    """What the camera can see of the dent when the tool is in view: per frame from the truth's
    onset, the press, and the largest true displacement over the sheet pixels the tool leaves
    visible (its own 2-pixel border left out, as the comparison leaves it out)."""
    from scipy import ndimage

    seq = sphere_press(frames, tilt, tool=True)
    onset = seq.truth["onset_frame"]
    lines = [
        "## What the camera sees of the dent with the tool in view",
        "",
        f"The same sphere press, camera tilted {tilt:g} degrees, the tool drawn: per frame from the truth's "
        "onset, the largest true displacement over the sheet's visible pixels (those more than 2 pixels "
        "from the tool) and the pixels where it exceeds 1 mm. One pixel's depth noise there is 0.375 mm.",
        "",
        "| frames after onset | press (mm) | largest visible displacement (mm) | pixels over 1 mm |",
        "|---:|---:|---:|---:|",
    ]
    for k in range(onset, min(onset + 16, frames)):
        f = seq.frames[k]
        near = ndimage.binary_dilation(
            (f.labels == -2).reshape(f.cloud.shape), iterations=2
        ).ravel()
        seen = (f.labels != -2) & f.cloud.valid & ~near
        d = np.abs(np.nan_to_num(f.displacement[seen]))
        lines.append(
            f"| {k - onset} | {1e3 * f.truth['depth_command']:.1f} | {1e3 * d.max():.2f} | "
            f"{int((d > 1e-3).sum())} |"
        )
    return lines + [""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--real-only", action="store_true")
    ap.add_argument("--press-only", action="store_true")
    ap.add_argument(
        "--visible-only",
        action="store_true",
        help="only the table of what the camera sees of the dent with the tool in view",
    )
    ap.add_argument("--out", default=str(Path(__file__).with_name("fixed_camera.md")))
    args = ap.parse_args()
    if args.visible_only:
        write_run(args.out, "visible", "\n".join(visible_floor(args.frames)))
        print("wrote", args.out)
        return
    real, press = [], []
    if not args.press_only:
        run_real(real)
    if not args.real_only:
        with tempfile.TemporaryDirectory() as tmp:
            run_press(args.frames, press, Path(tmp))
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# A fixed camera against its own undeformed frames",
        "",
        f"Written by `benchmarks/accuracy/fixed_camera.py --frames {args.frames}` on {stamp}, curvskel {__version__}, "
        f"Python {platform.python_version()}, {platform.machine()} (2 cores shared with other jobs).",
        "",
    ]
    if real:
        lines += [
            "## Real organized frames against themselves",
            "",
            "Deformations found: the frame against itself; against itself with fresh Kinect-class noise "
            f"(sigma = {KINECT:g} z^2 along the ray, seed 1); that noisy frame with its depth rounded to "
            "1 mm. Target 0 everywhere. Seconds per analysis in brackets.",
            "",
            "| frame | valid pixels | self | self + noise | self + noise, 1 mm steps |",
            "|---|---:|---:|---:|---:|",
        ]
        for name, n, found in real:
            lines.append(
                f"| {name} | {n:,} | " + " | ".join(f"{k} ({t:.1f} s)" for k, t in found) + " |"
            )
        lines.append("")
    if press:
        lines += [
            "## Simulated sphere press, depth rounded to 1 mm",
            "",
            "Sphere R 20 mm pressing a 20 x 20 cm sheet 8 mm deep over the frames, camera 320 x 240 at 0.5 m "
            "(head-on, or tilted 45 degrees; the ball-ended tool drawn in the frames or not, scored on the sheet's "
            "pixels), "
            "depth noise 1.5e-3 z^2 (0.375 mm at 0.5 m); `1 mm`: every frame's depth rounded to 1 mm (each "
            "point moved along its ray), as a 16UC1 image stores it. Scored by `curvskel.sequence.evaluate`.",
            "",
            "| camera tilt | rounding | reference | mean IoU | IoU when found | recall | precision | true onset "
            "| detected onset | s |",
            "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|",
        ]

        def f(v):
            return "-" if v is None else f"{v:.2f}"

        for tilt, rnd, ref, s, t in press:
            lines.append(
                f"| {tilt} | {rnd} | {ref} | {f(s['mean_iou'])} | {f(s['mean_iou_detected'])} | {f(s['recall'])} | "
                f"{f(s['precision'])} | {s['true_onset']} | {s['detected_onset']} | {t:.0f} |"
            )
        lines.append("")
    write_run(args.out, "default", "\n".join(lines))
    print("wrote", args.out)


if __name__ == "__main__":
    main()
