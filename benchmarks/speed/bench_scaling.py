"""How time and memory grow with the cloud: 1M, 3M and 10M points (run by hand).

    python benchmarks/speed/bench_scaling.py [--sizes 1000000 3000000 10000000] [--out benchmarks/speed/bench_scaling.md]

For each size, one fresh process (numba caches warm from a 20 000-point
warm-up) builds the seeded sheet of ``bench_analyze.py`` (jittered 2 mm grid,
0.1 mm noise, one Gaussian dent, random order) and times
``neighbors_knn(points, 30)`` + ``compute_curvature`` and then the whole
``analyze(points, k=30)``. Peak memory is the process's ``VmHWM`` (input
included) and the growth above the resident size before the call. The time
per point divided by log2 N says whether the growth stays within N log N.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _status(key: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _reset_peak() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def child(n: int) -> dict:
    from bench_analyze import make_sheet

    from curvskel import analyze, compute_curvature, neighbors_knn

    warnings.simplefilter("ignore")
    analyze(make_sheet(20_000, seed=1), k=30)  # warm-up: compiled code loaded
    pts = make_sheet(n, seed=0)
    out = {"n": n}
    for name, fn in (
        ("normals_curvature", lambda: compute_curvature(pts, neighbors_knn(pts, 30))),
        ("analyze", lambda: analyze(pts, k=30)),
    ):
        before = _status("VmRSS")
        _reset_peak()
        t = time.perf_counter()
        res = fn()
        out[name] = {
            "s": time.perf_counter() - t,
            "peak_mb": _status("VmHWM"),
            "rss_before_mb": before,
        }
        if name == "analyze":
            out["found"] = res.n_deformations
            out["timings"] = {k: round(v, 2) for k, v in res.timings.items()}
        del res
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 3_000_000, 10_000_000])
    ap.add_argument("--out", default=str(Path(__file__).with_name("bench_scaling.md")))
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return
    from bench_analyze import machine_info

    start = datetime.now(timezone.utc)
    rows = []
    for n in args.sizes:
        done = subprocess.run(
            [sys.executable, __file__, "--child", str(n)], capture_output=True, text=True
        )
        if done.returncode != 0:
            rows.append({"n": n, "error": (done.stderr.strip().splitlines() or ["failed"])[-1]})
            continue
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    info = machine_info()
    lines = [
        "# curvskel: scaling with the number of points",
        "",
        f"Written by `benchmarks/speed/bench_scaling.py --sizes {' '.join(map(str, args.sizes))}`, started "
        f"{start:%Y-%m-%d %H:%M} UTC. Machine: {info['cpu']}, {info['usable_cores']} usable cores, "
        f"{info['ram_gib']:.1f} GiB RAM; Python {info['python']}, numpy {info['versions']['numpy']}, "
        f"scipy {info['versions']['scipy']}, numba {info['versions']['numba']}. One run per size, each "
        "in a fresh process (warm numba cache).",
        "",
        "Cloud: the seeded jittered-grid sheet of `bench_analyze.py` (2 mm spacing, one dent), random "
        "order. *Peak MB* is the process's high-water mark during the call (interpreter, libraries and "
        "the input included); *growth* the peak minus the resident size before the call, and per point.",
        "",
        "| N | task | s | µs / point | µs / (point · log2 N) | peak MB | growth MB | bytes / point |",
        "|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['n']:,} | failed: {r['error']} | | | | | | |")
            continue
        for task, label in (
            ("normals_curvature", "neighbors_knn(k=30) + compute_curvature"),
            ("analyze", "analyze(k=30)"),
        ):
            m = r[task]
            growth = m["peak_mb"] - m["rss_before_mb"]
            us = 1e6 * m["s"] / r["n"]
            lines.append(
                f"| {r['n']:,} | {label} | {m['s']:.1f} | {us:.2f} | {us / math.log2(r['n']):.3f} | "
                f"{m['peak_mb']:.0f} | {growth:.0f} | {growth * 2**20 / r['n']:.0f} |"
            )
    lines += [
        "",
        "Stages of `analyze` (s): "
        + "; ".join(
            f"{r['n']:,}: " + ", ".join(f"{k} {v}" for k, v in r["timings"].items())
            for r in rows
            if "timings" in r
        ),
    ]
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
