"""What the coarser curvature scales cost: ``analyze()`` with ``octaves=0`` (the first scale
only) against the default ladder, in the same process, interleaved.

Run by hand (not a pytest test)::

    python benchmarks/speed/bench_octaves.py [--repeat 3] [--frames 20] [--out benchmarks/speed/bench_octaves.md]

Cases: the 1M-point sheet of ``bench_analyze.py`` (automatic radius), and the 640 x 480
pressing frames of ``bench_frames.py`` with ``window="auto"``, without a reference scan
(the ladder runs) and with one (``reference="first"``: the displacement's candidates
replace the ladder, so both columns should match). Medians of ``--repeat`` runs; kernels
are compiled by a warm-up before any timing.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "src"))
sys.path.insert(0, str(HERE))

from bench_analyze import _cpu_model, make_sheet  # noqa: E402
from bench_frames import simulate, sustained  # noqa: E402

import curvskel  # noqa: E402


def _sheet_case(points, repeat):
    times = {0: [], None: []}
    stages = {}
    for _ in range(repeat):
        for octaves in (0, None):
            t = time.perf_counter()
            result = curvskel.analyze(points, octaves=octaves)
            times[octaves].append(time.perf_counter() - t)
            stages[octaves] = result.timings
    return {k: statistics.median(v) for k, v in times.items()}, stages


def _frames_case(clouds, repeat, reference):
    out = {0: [], None: []}
    for _ in range(repeat):
        for octaves in (0, None):
            r = sustained(clouds, reference=reference, window="auto", octaves=octaves)
            out[octaves].append(r["median_ms"] / 1e3)
    return {k: statistics.median(v) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--out", default=str(HERE / "bench_octaves.md"))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    start = datetime.now(timezone.utc)
    curvskel.analyze(make_sheet(20_000, seed=1))  # compile
    sim = simulate(args.frames)
    clouds = [f.cloud for f in sim.frames]
    sustained(clouds[:3], window="auto")
    rows = []
    sheet = make_sheet(1_000_000, seed=0)
    (t, stages) = _sheet_case(sheet, args.repeat)
    rows.append(("1M-point sheet, `analyze()`", t))
    rows.append(
        ('640 x 480 press, `window="auto"`, no reference', _frames_case(clouds, args.repeat, None))
    )
    rows.append(
        (
            '640 x 480 press, `window="auto"`, `reference="first"`',
            _frames_case(clouds, args.repeat, "first"),
        )
    )
    lines = [
        "# The cost of the coarser curvature scales",
        "",
        f"Written by `benchmarks/speed/bench_octaves.py --repeat {args.repeat} --frames {args.frames}` on "
        f"{start:%Y-%m-%d %H:%M} UTC; {_cpu_model()}, {platform.python_version()}, curvskel "
        f"{curvskel.__version__}. Medians, the two settings interleaved in one process.",
        "",
        "| case | `octaves=0` (first scale only) | default (ladder) | ratio |",
        "|---|---:|---:|---:|",
    ]
    for name, t in rows:
        unit, f = ("s", 1.0) if t[0] > 1 else ("ms", 1e3)
        lines.append(
            f"| {name} | {t[0] * f:.3g} {unit} | {t[None] * f:.3g} {unit} | {t[None] / t[0]:.2f} |"
        )
    lines += [
        "",
        "Stage seconds of the last 1M run (default): "
        + ", ".join(f"{k} {v:.2f}" for k, v in stages[None].items()),
        "",
    ]
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
