"""Score curvskel against simulated pressing sequences (run by hand; writes benchmarks/accuracy/evaluate_scenes.md).

    python benchmarks/accuracy/evaluate_scenes.py [--frames 60] [--method default|paper] [--out benchmarks/accuracy/evaluate_scenes.md]

For each indenter (sphere, cube, flat punch, fingertip, 3-finger grasp), an
unstructured (Poisson-disk) and an organized (depth camera) sampling, and two
noise levels: simulate a sequence with ground truth, analyse it against its
first (undeformed) frame, and score it with ``curvskel.sequence.evaluate``.
For the ball and the fingers, also a camera tilted 40 degrees, without and
with the tool drawn in its frames (``show_indenter``; scored on the sheet's
points).
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import tempfile
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from results_file import write_run  # noqa: E402  (one results file per script: a section per run kind)

from curvskel import __version__  # noqa: E402
from curvskel.io.output import write_results, write_sequence_results  # noqa: E402
from curvskel.sequence import analyze_sequence, list_frames  # noqa: E402
from curvskel.sequence.evaluate import evaluate  # noqa: E402
from curvskel.simulate import (  # noqa: E402
    Camera,
    Cube,
    Fingertip,
    FlatPunch,
    Sheet,
    Sphere,
    Trajectory,
    hand_grasp,
    simulate_sequence,
    write_sequence,
)

INDENTERS = {
    "sphere R 20 mm": lambda: [Sphere(0.02)],
    "cube 30 mm (face)": lambda: [Cube(0.03)],
    "flat punch R 12 mm": lambda: [FlatPunch(0.012)],
    "fingertip R 8 mm": lambda: [Fingertip(0.008, 0.04)],
    "3-finger grasp": lambda: list(hand_grasp(3)),
}
# (label, sampling, keyword arguments): two noise levels per sampling
SAMPLINGS = [
    ("unstructured, noise 0.2 mm", "poisson", {"noise": 0.0002}),
    ("unstructured, noise 0.5 mm", "poisson", {"noise": 0.0005}),
    ("organized camera, depth noise 1.5e-3 z^2", "camera", {"camera": Camera(depth_noise=1.5e-3)}),
    ("organized camera, depth noise 3e-3 z^2", "camera", {"camera": Camera(depth_noise=3e-3)}),
    # the camera of a robot cell watches from the side, and sees the tool (a ball-ended tool,
    # a finger): the same view without and with it (Sphere and Fingertip indenters only)
    (
        "camera tilted 40 deg, depth noise 1.5e-3 z^2",
        "camera",
        {"camera": Camera(depth_noise=1.5e-3, tilt=math.radians(40))},
    ),
    (
        "camera tilted 40 deg, noise 1.5e-3 z^2, tool in view",
        "camera",
        {"camera": Camera(depth_noise=1.5e-3, tilt=math.radians(40)), "show_indenter": True},
    ),
]


def run(frames: int, rows: list, work: Path, window=None, only=None, method="default") -> None:
    traj = Trajectory(
        n_frames=frames,
        approach=frames // 6,
        press=frames // 3,
        hold=frames // 4,
        release=frames - frames // 6 - frames // 3 - frames // 4,
        max_depth=0.008,
    )
    for name, make in INDENTERS.items():
        for label, sampling, kw in SAMPLINGS:
            if only is not None and sampling != only:
                continue
            if "tilted" in label and not all(isinstance(i, (Sphere, Fingertip)) for i in make()):
                continue  # the camera draws balls and fingers only
            t0 = time.perf_counter()
            seq = simulate_sequence(
                make(), traj, sheet=Sheet(size=(0.2, 0.2)), sampling=sampling, rng=1, **kw
            )
            scene = write_sequence(seq, work / f"{len(rows)}" / "scene")
            result = work / f"{len(rows)}" / "result"
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                options = {"window": window} if window is not None and sampling == "camera" else {}
                if method != "default":
                    options["method"] = method
                analysis = analyze_sequence(
                    list_frames(scene),
                    reference="first",
                    **options,
                    on_frame=lambda i, lab, res, summ, disp, out=result: write_results(
                        res, out / "frames" / f"{i:04d}"
                    ),
                )
            write_sequence_results(analysis, result)
            s = evaluate(result, scene).summary
            rows.append((name, label, s, time.perf_counter() - t0))
            print(
                f"{name:22s} {label:42s} IoU {s['mean_iou']} recall {s['recall']} precision {s['precision']} "
                f"onset err {s['onset_error']} ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )


def fmt(v, spec):
    return "–" if v is None else format(v, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--out", default=str(Path(__file__).with_name("evaluate_scenes.md")))
    ap.add_argument(
        "--window",
        default=None,
        help="pixel window for the camera rows (an odd number or 'auto'); default the automatic radius",
    )
    ap.add_argument("--only", choices=["poisson", "camera"], default=None, help="one sampling only")
    ap.add_argument(
        "--method",
        choices=["default", "paper"],
        default="default",
        help="analyze's method: ours (default) or the paper's algorithm as written",
    )
    args = ap.parse_args()
    if args.window not in (None, "auto"):
        args.window = int(args.window)
    rows: list = []
    start = datetime.now(timezone.utc)
    with tempfile.TemporaryDirectory() as tmp:
        run(args.frames, rows, Path(tmp), window=args.window, only=args.only, method=args.method)
    lines = [
        "# curvskel against simulated pressing sequences",
        "",
        f"Written by `benchmarks/accuracy/evaluate_scenes.py --frames {args.frames}"
        f"{'' if args.window is None else f' --window {args.window}'}{'' if args.only is None else f' --only {args.only}'}"
        f"{'' if args.method == 'default' else f' --method {args.method}'}"
        f"` on {start:%Y-%m-%d %H:%M} UTC, "
        f"curvskel {__version__}, Python {platform.python_version()}, {platform.machine()}.",
        "",
        "Each row: one sequence of the indenter pressing a 20 × 20 cm elastic sheet 8 mm deep "
        "(approach, press, hold, release; elastic half-space contact: Hertz / Boussinesq closed "
        'forms or the FFT boundary-element solver), analysed with `analyze_sequence(reference="first"'
        f"{'' if args.window is None else f', window={args.window!r}'}"
        f"{'' if args.method == 'default' else f', method={args.method!r}'})` "
        f"{'' if args.window is None else '(the window for the camera rows only) '}"
        "and scored by `curvskel.sequence.evaluate` over every frame. Truth footprint: where the displacement "
        "exceeds 10 % of the depth and 2 noise sigmas; true deformations with an empty footprint "
        "(pressed less than the noise) are not scored. Centre error: critical point to contact centre. "
        '"tool in view": the camera sees the ball-ended tool or the finger too, which hides part of the '
        "sheet; the truth is the sheet's visible points, and a detection's points on the tool do not count "
        "against its IoU (a detection on the tool alone is a false positive).",
        "",
        "| indenter | sampling | mean IoU | IoU when found | recall | precision | centre error (mm) | "
        "depth error | area error | onset error (frames) | s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, label, s, secs in rows:
        ce = None if s["mean_center_error"] is None else 1000 * s["mean_center_error"]
        lines.append(
            f"| {name} | {label} | {fmt(s['mean_iou'], '.2f')} | {fmt(s['mean_iou_detected'], '.2f')} | "
            f"{fmt(s['recall'], '.2f')} | "
            f"{fmt(s['precision'], '.2f')} | {fmt(ce, '.1f')} | {fmt(s['mean_depth_error'], '.0%')} | "
            f"{fmt(s['mean_area_error'], '.0%')} | {fmt(s['onset_error'], '+d')} | {secs:.0f} |"
        )
    key = args.method if args.window is None else f"{args.method}, window {args.window}"
    write_run(args.out, key, "\n".join(lines))
    print(f"wrote run {key!r} of {args.out}")


if __name__ == "__main__":
    main()
