"""Depth frames on a busy computer: frame time beside N CPU-bound processes, per threading setting.

    python benchmarks/speed/bench_load.py [--load 2] [--frames 24] [--rounds 2] [--out benchmarks/speed/bench_load.md]
    python benchmarks/speed/bench_frames.py --load 2        # the same

A robot's computer runs other things. numba's OpenMP threads used to spin
while they waited for work, so a frame slowed several times beside another
CPU-bound process; curvskel now sets ``OMP_WAIT_POLICY=PASSIVE`` and asks for
the OpenMP layer first (``curvskel/_threads.py``). This benchmark measures
the simulated 640 x 480 pressing frames (sphere R 30 mm, 8 mm, depth noise
1.5e-3 z^2, ``window="auto"``, ``reference="first"``), full and decimated by
3, each setting in its own process, with no extra load and beside ``--load``
busy processes (pure-Python loops), alternating the settings over
``--rounds`` rounds:

- *curvskel*: the defaults curvskel sets (OpenMP, passive wait);
- *spinning OpenMP*: GNU OpenMP's own wait policy (what numba did before);
- *workqueue*: numba's built-in layer;
- *one thread*: ``NUMBA_NUM_THREADS=1``, the peer the 1.5x criterion is against.

Per case: the median frame time over the rounds' medians, and its ratio to
one thread under the same load. The machine is shared: the cores actually
free are measured before each load level (``bench_survey.bench_capacity``: a
fixed busy loop alone and two at once) and
written beside the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_survey import bench_capacity  # noqa: E402  (the free-cores probe the benchmarks share)

SETTINGS = {
    "curvskel (OpenMP, passive)": {},
    "spinning OpenMP (numba's default)": {"BENCH_UNSET_WAIT_POLICY": "1"},
    "workqueue": {"NUMBA_THREADING_LAYER": "workqueue"},
    "one thread": {"NUMBA_NUM_THREADS": "1"},
}
CASES = {"640 x 480, decimate(3)": 3, "640 x 480, full": 1}
_BUSY = "while True:\n    pass\n"


def simulate(frames: int):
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


def child(path: str, step: int) -> None:
    """One setting: the sequence's median frame time (after a 3-frame warm-up run)."""
    import curvskel  # sets the defaults

    if os.environ.get("BENCH_UNSET_WAIT_POLICY"):  # before libgomp starts: GNU OpenMP's own policy
        os.environ.pop("OMP_WAIT_POLICY", None)
    import numba

    from curvskel.sequence import analyze_sequence

    clouds = [c.decimate(step) for c in pickle.loads(Path(path).read_bytes())]
    stamps: list[float] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analyze_sequence(clouds[:3], window="auto", reference="first")
        t0 = time.perf_counter()
        analyze_sequence(
            clouds,
            window="auto",
            reference="first",
            on_frame=lambda *_: stamps.append(time.perf_counter()),
        )
    per = np.diff([t0] + stamps)[1:]
    print(
        json.dumps(
            {
                "median_ms": 1e3 * float(np.median(per)),
                "layer": numba.threading_layer(),
                "threads": numba.get_num_threads(),
                "wait": os.environ.get("OMP_WAIT_POLICY"),
                "curvskel": curvskel.__version__,
            }
        )
    )


def measure(path: Path, loads, rounds: int) -> tuple[list[dict], dict]:
    rows, cores = [], {}
    for n in loads:
        cap = bench_capacity()  # a fixed amount of work, alone and two at once
        cores[n] = (round(cap["cores"], 2), round(cap["load"], 1))
        busy = [subprocess.Popen([sys.executable, "-c", _BUSY]) for _ in range(n)]
        try:
            for case, step in CASES.items():
                got = {name: [] for name in SETTINGS}
                for _ in range(rounds):
                    for name, env in SETTINGS.items():
                        out = subprocess.run(
                            [sys.executable, __file__, "--child", str(path), str(step)],
                            env={**os.environ, **env},
                            capture_output=True,
                            text=True,
                        )
                        if out.returncode != 0:
                            raise RuntimeError(f"{name}: {out.stderr[-500:]}")
                        r = json.loads(out.stdout.strip().splitlines()[-1])
                        got[name].append(r["median_ms"])
                        print(f"load {n}, {case}, {name}: {r}", flush=True)
                one = float(np.median(got["one thread"]))
                for name, ms in got.items():
                    rows.append(
                        {
                            "load": n,
                            "case": case,
                            "setting": name,
                            "median_ms": float(np.median(ms)),
                            "rounds_ms": ms,
                            "vs_one_thread": float(np.median(ms)) / one,
                        }
                    )
        finally:
            for q in busy:
                q.kill()
    return rows, cores


def write(path: Path, rows, cores, args, started) -> None:
    import numba

    lines = [
        "# Depth frames on a busy computer (`benchmarks/speed/bench_load.py`)",
        "",
        f"Started {started} UTC; {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, numba {numba.__version__}; {args.frames} simulated 640 x 480 "
        f"pressing frames, `window='auto'`, `reference='first'`; each setting in its own process, "
        f"{args.rounds} rounds alternating the settings; the median over rounds of each run's median "
        "frame time. Free cores before each load level (2 x one busy loop's time over two at once; "
        "2.00 = both free) and the load average: "
        + ", ".join(f"load {n}: {c[0]:.2f} free, load average {c[1]}" for n, c in cores.items())
        + ".",
        "",
        "| extra busy processes | frames | setting | median ms a frame | rounds (ms) | vs one thread |",
        "|---:|---|---|---:|---|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['load']} | {r['case']} | {r['setting']} | {r['median_ms']:.1f} | "
            f"{', '.join(f'{x:.0f}' for x in r['rounds_ms'])} | {r['vs_one_thread']:.2f} |"
        )
    path.write_text("\n".join(lines) + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--load", type=int, default=2, help="busy processes beside the frames")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("bench_load.md"))
    ap.add_argument("--child", nargs=2, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.child[0], int(args.child[1]))
        return
    started = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frames.pkl"
        path.write_bytes(pickle.dumps([f.cloud for f in simulate(args.frames).frames]))
        rows, cores = measure(path, sorted({0, args.load}), args.rounds)
    write(args.out, rows, cores, args, started)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
