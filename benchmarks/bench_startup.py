"""Start-up: `curvskel analyze` on a 10 000-point file from a new process (run by hand).

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/bench_startup.py [--repeat 9] [--out benchmarks/STARTUP.md]

Writes a seeded 10 201-point sheet (``dented_sheet``, 0.2 x 0.2 m at 2 mm) as
XYZ, runs the command once to fill numba's cache (the first run after an
install compiles), then ``--repeat`` times in fresh processes, and reports the
median wall time of the whole command (interpreter start, imports, reading,
analysis, writing the three result files), and of ``import curvskel.cli``
alone.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _wall(cmd) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--out", default=str(Path(__file__).with_name("STARTUP.md")))
    args = ap.parse_args()
    import numpy as np
    from bench_analyze import machine_info

    from curvskel.simulate import dented_sheet

    start = datetime.now(timezone.utc)
    with tempfile.TemporaryDirectory() as tmp:
        cloud = Path(tmp) / "sheet.xyz"
        np.savetxt(cloud, dented_sheet(size=(0.2, 0.2), spacing=0.002, rng=1).cloud.points)
        # the console script installed beside this interpreter (else the one on PATH)
        exe = str(Path(sys.executable).with_name("curvskel"))
        if not Path(exe).exists():
            exe = shutil.which("curvskel") or "curvskel"
        cmd = [exe, "analyze", str(cloud), "--out", str(Path(tmp) / "r0"), "--quiet"]
        first = _wall(cmd)
        runs = [_wall([exe, "analyze", str(cloud), "--out", str(Path(tmp) / f"r{i + 1}"), "--quiet"])
                for i in range(args.repeat)]
        imports = [_wall([sys.executable, "-c", "import curvskel.cli"]) for _ in range(args.repeat)]
        n_points = sum(1 for _ in cloud.open())
    info = machine_info()
    lines = [
        "# curvskel: start-up",
        "",
        f"Written by `benchmarks/bench_startup.py --repeat {args.repeat}`, started {start:%Y-%m-%d %H:%M} UTC. "
        f"Machine: {info['cpu']}, {info['usable_cores']} usable cores; Python {info['python']}, "
        f"numba {info['versions']['numba']}; `NUMBA_CACHE_DIR` "
        f"{os.environ.get('NUMBA_CACHE_DIR', 'unset (caches beside the sources)')}: run with an empty one "
        "to see the first run's compilation.",
        "",
        f"`curvskel analyze sheet.xyz --out DIR --quiet` on a {n_points:,}-point XYZ file, each run a new "
        "process (interpreter start, imports, reading, analysis, the three result files).",
        "",
        "| run | median s | min–max s |",
        "|---|---:|---:|",
        f"| first run (fills numba's cache in this environment; compiles if empty) | {first:.2f} | — |",
        f"| later runs, cache warm (x{args.repeat}) | {statistics.median(runs):.2f} | "
        f"{min(runs):.2f}–{max(runs):.2f} |",
        f"| `python -c \"import curvskel.cli\"` (x{args.repeat}) | {statistics.median(imports):.2f} | "
        f"{min(imports):.2f}–{max(imports):.2f} |",
    ]
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
