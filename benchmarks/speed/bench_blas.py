"""BLAS threads beside busy processes: the TUM depth frame, window="auto" (run by hand).

    python benchmarks/speed/bench_blas.py [--busy 2] [--rounds 2]

Each setting runs in its own process, the settings alternating, beside ``--busy``
CPU-bound processes: curvskel's default (BLAS on one thread during ``analyze``,
``curvskel._threads.blas_single_threaded``) and the user's choice of two BLAS
threads (``OPENBLAS_NUM_THREADS=2``, which curvskel leaves alone: the threaded
BLAS of before). Each process analyses the frame once to warm up, then 3 times;
printed: wall seconds, CPU seconds and the regions stage of each.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "open3d_tum_rgbd"

CHILD = """
import sys, time, warnings
warnings.simplefilter("ignore")
import curvskel
from curvskel.io import read_cloud
cl = read_cloud(sys.argv[1], intrinsics=sys.argv[2])
curvskel.analyze(cl, window="auto")
out = []
for _ in range(3):
    t, c = time.perf_counter(), time.process_time()
    r = curvskel.analyze(cl, window="auto")
    out.append(f"{time.perf_counter() - t:.2f} s (CPU {time.process_time() - c:.2f}, regions {r.timings['regions']:.2f})")
print("; ".join(out))
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(argv)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    env = {
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
    env["PYTHONPATH"] = str(ROOT / "src")
    try:
        for r in range(args.rounds):
            for name, extra in (
                ("curvskel default (BLAS 1 thread)", {}),
                ("OPENBLAS_NUM_THREADS=2", {"OPENBLAS_NUM_THREADS": "2"}),
            ):
                out = subprocess.run(
                    [
                        sys.executable,
                        "-c",
                        CHILD,
                        str(DATA / "TUM_depth.png"),
                        str(DATA / "camera_primesense.json"),
                    ],
                    env={**env, **extra},
                    capture_output=True,
                    text=True,
                    check=True,
                )
                print(f"round {r + 1}, {args.busy} busy, {name}: {out.stdout.strip()}", flush=True)
    finally:
        for p in busy:
            p.kill()
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
