"""Many files and survey formats: batch serial vs Dask workers, the scheduler's overhead, LAZ reading.

Run by hand (this is not a pytest test; needs ``curvskel[survey,dask]``)::

    python benchmarks/speed/bench_survey.py [--files 12] [--frames 60] [--laz-points 10000000] \\
        [--out benchmarks/speed/bench_survey.md]

What it measures, each on seeded synthetic data written into a temporary folder:

* **batch**: ``curvskel.sequence.batch.analyze_files`` on ``--files`` clouds (30 x 30 cm
  dented sheets, 2 mm spacing, about 22 800 points, one to three dents each),
  in this process (``workers=0``) and on a ``LocalCluster`` of 1 and 2
  single-threaded worker processes (cluster start-up timed apart);
* **sequence**: ``analyze_sequence`` on a ``--frames`` press sequence (a dent
  deepening on a 20 x 20 cm sheet, 10 000 points a frame, reference = first
  frame), serial and with ``client=`` on 2 workers;
* **overhead**: the scheduler's cost per task: ``--noop`` tasks that return at
  once, submitted and gathered one by one, and all at once;
* **LAZ**: ``read_cloud`` of a ``--laz-points`` LAZ file (a flat road strip
  with noise, intensity and classification) in a fresh process: wall time,
  points/s and the process's peak resident memory.

The machine, the date and the commit go into the report.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent,
    ).stdout.strip()
    return (
        f"{platform.node()}: {os.cpu_count()} CPUs ({cpu}), {mem:.0f} GiB, Python "
        f"{platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {commit}"
    )


def _sheets(folder: Path, n: int) -> list[Path]:
    from curvskel.io import write_ply
    from curvskel.simulate import Bump, dented_sheet

    gen = np.random.default_rng(0)
    paths = []
    for i in range(n):
        k = 1 + i % 3
        xs = np.linspace(-0.09, 0.09, k)
        bumps = [
            Bump(
                (float(x), float(gen.uniform(-0.05, 0.05))),
                float(gen.choice([-1, 1]) * gen.uniform(0.006, 0.012)),
                (0.015, 0.015),
            )
            for x in xs
        ]
        path = folder / f"sheet_{i:03d}.ply"
        write_ply(path, dented_sheet(bumps, size=(0.3, 0.3), rng=i).cloud.points)
        paths.append(path)
    return paths


def _press(folder: Path, n: int) -> Path:
    from curvskel.io import write_ply
    from curvskel.simulate import Bump, dented_sheet

    d = folder / "press"
    d.mkdir()
    for i in range(n):
        depth = -0.010 * min(1.0, i / (0.6 * n))
        bumps = [Bump((0.0, 0.0), depth, (0.015, 0.015))] if depth else []
        write_ply(
            d / f"frame_{i:04d}.ply", dented_sheet(bumps, size=(0.2, 0.2), rng=100 + i).cloud.points
        )
    return d


def _cluster(n):
    from distributed import Client, LocalCluster

    t = time.perf_counter()
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = Client(cluster)
    # Imports done before timing, as in the serial run
    client.run(lambda: __import__("curvskel.core.pipeline"))
    return client, cluster, time.perf_counter() - t


def bench_batch(folder: Path, paths: list[Path]) -> list[dict]:
    from curvskel.sequence.batch import analyze_files

    rows = []
    analyze_files(paths[:1], folder / "warm", workers=0)  # numba cache warm, imports done
    t = time.perf_counter()
    r = analyze_files(paths, folder / "serial", workers=0)
    rows.append(
        {
            "run": "in this process (workers=0)",
            "workers": 0,
            "seconds": time.perf_counter() - t,
            "startup": 0.0,
            "failed": r.n_failed,
        }
    )
    for n in (1, 2):
        client, cluster, startup = _cluster(n)
        try:
            analyze_files(paths[:n], folder / f"warm{n}", client=client)
            t = time.perf_counter()
            r = analyze_files(paths, folder / f"dask{n}", client=client)
            rows.append(
                {
                    "run": f"LocalCluster, {n} worker(s)",
                    "workers": n,
                    "seconds": time.perf_counter() - t,
                    "startup": startup,
                    "failed": r.n_failed,
                }
            )
        finally:
            client.close()
            cluster.close()
    return rows


def bench_sequence(press: Path) -> list[dict]:
    from curvskel.sequence import analyze_sequence

    rows = []
    analyze_sequence(sorted(press.iterdir())[:2], reference="first")
    t = time.perf_counter()
    serial = analyze_sequence(press, reference="first")
    rows.append({"run": "serial", "seconds": time.perf_counter() - t})
    client, cluster, startup = _cluster(2)
    try:
        analyze_sequence(sorted(press.iterdir())[:3], reference="first", client=client)
        t = time.perf_counter()
        par = analyze_sequence(press, reference="first", client=client)
        rows.append(
            {
                "run": "client=, 2 workers",
                "seconds": time.perf_counter() - t,
                "startup": startup,
                "identical": par.to_dict() == serial.to_dict(),
            }
        )
    finally:
        client.close()
        cluster.close()
    return rows


def bench_overhead(n_tasks: int) -> dict:
    client, cluster, _ = _cluster(2)
    try:

        def noop(x):
            return x

        for i in range(20):
            client.submit(noop, i, pure=False).result()
        t = time.perf_counter()
        for i in range(n_tasks):
            client.submit(noop, i, pure=False).result()
        one_by_one = (time.perf_counter() - t) / n_tasks
        t = time.perf_counter()
        client.gather(client.map(noop, range(n_tasks), pure=False))
        all_at_once = (time.perf_counter() - t) / n_tasks
        payload = np.zeros((100_000, 3))  # a 100 k point cloud's coordinates: 2.4 MB
        t = time.perf_counter()
        for _ in range(20):
            client.submit(noop, payload, pure=False).result()
        with_cloud = (time.perf_counter() - t) / 20
    finally:
        client.close()
        cluster.close()
    return {
        "round_trip_s": one_by_one,
        "throughput_s": all_at_once,
        "round_trip_2_4MB_s": with_cloud,
        "n_tasks": n_tasks,
    }


_SPIN = "import time; t = time.process_time(); x = 0\nfor i in range(10_000_000): x += i\nprint(time.process_time() - t)"


def bench_capacity() -> dict:
    """How many cores this shared machine gives right now: one busy loop alone, then two at once."""

    def run(k):
        t = time.perf_counter()
        procs = [
            subprocess.Popen([sys.executable, "-c", _SPIN], stdout=subprocess.DEVNULL)
            for _ in range(k)
        ]
        for q in procs:
            q.wait()
        return time.perf_counter() - t

    one, two = run(1), run(2)
    return {"one_s": one, "two_s": two, "cores": 2 * one / two, "load": os.getloadavg()[0]}


_READ_ONE = """
import json, resource, sys, time
from curvskel.io import read_cloud
t = time.perf_counter()
c = read_cloud(sys.argv[1])
dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "n": c.n_points, "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def bench_laz(folder: Path, n_points: int) -> dict:
    import laspy

    path = folder / "strip.laz"
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales, header.offsets = (
        np.array([1e-3, 1e-3, 1e-3]),
        np.array([512_000.0, 4_321_000.0, 100.0]),
    )
    gen = np.random.default_rng(0)
    t = time.perf_counter()
    with laspy.open(str(path), mode="w", header=header, do_compress=True) as writer:
        chunk = 1_000_000
        for start in range(0, n_points, chunk):  # generated and written tile by tile
            m = min(chunk, n_points - start)
            rec = laspy.ScaleAwarePointRecord.zeros(m, header=header)
            s = np.arange(start, start + m)
            rec.x = 512_000.0 + (s // 1000) * 0.01 + gen.uniform(0, 0.01, m)
            rec.y = 4_321_000.0 + (s % 1000) * 0.01 + gen.uniform(0, 0.01, m)
            rec.z = 100.0 + gen.normal(0, 0.002, m)
            rec.intensity = gen.integers(0, 65535, m)
            rec.classification = np.full(m, 11, np.uint8)
            writer.write_points(rec)
    write_s = time.perf_counter() - t
    empty = subprocess.run(
        [
            sys.executable,
            "-c",
            "import resource, curvskel.io, laspy; "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    out = subprocess.run(
        [sys.executable, "-c", _READ_ONE, str(path)], capture_output=True, text=True, check=True
    )
    doc = json.loads(out.stdout)
    doc.update(
        {"write_s": write_s, "bytes": path.stat().st_size, "import_peak_mib": float(empty.stdout)}
    )
    return doc


def report(machine, batch, seq, overhead, laz, n_files, n_frames, capacity) -> str:
    caps = ", ".join(f"{c['cores']:.2f} (load average {c['load']:.1f})" for c in capacity)
    lines = [
        "# Many files and survey formats (`benchmarks/speed/bench_survey.py`)",
        "",
        f"Machine: {machine}.",
        "",
        "Shared machine: other sessions' processes ran beside these; times are wall-clock of one run. "
        "The cores actually free, measured before the batch, the sequence and at the end as twice the "
        "time of one busy loop over the time of two at once (2.00 = both cores free): "
        + caps
        + ".",
        "",
        f"## Batch: {n_files} dented sheets (30 x 30 cm, about 22 800 points each)",
        "",
        "| run | cluster start-up (s) | wall time (s) | per file (s) | speed-up |",
        "|---|---|---|---|---|",
    ]
    base = batch[0]["seconds"]
    for r in batch:
        lines.append(
            f"| {r['run']} | {r['startup']:.1f} | {r['seconds']:.2f} | {r['seconds'] / n_files:.3f} | "
            f"{base / r['seconds']:.2f} |"
        )
    lines += [
        "",
        f"## Sequence: {n_frames} frames (20 x 20 cm, about 10 200 points a frame, reference = first)",
        "",
        "| run | wall time (s) | per frame (s) | speed-up | identical to serial |",
        "|---|---|---|---|---|",
    ]
    for r in seq:
        lines.append(
            f"| {r['run']} | {r['seconds']:.2f} | {r['seconds'] / n_frames:.3f} | "
            f"{seq[0]['seconds'] / r['seconds']:.2f} | {r.get('identical', '-')} |"
        )
    lines += [
        "",
        "## The scheduler's overhead per task (LocalCluster, 2 workers)",
        "",
        f"* round trip of one empty task (submit, run, result), one after the other: "
        f"{overhead['round_trip_s'] * 1e3:.2f} ms",
        f"* {overhead['n_tasks']} empty tasks submitted at once: {overhead['throughput_s'] * 1e3:.2f} ms a task",
        f"* round trip of a task sent a 100 000-point cloud (2.4 MB) and returning it: "
        f"{overhead['round_trip_2_4MB_s'] * 1e3:.1f} ms",
        "",
        f"## Reading LAZ: {laz['n']:,} points ({laz['bytes'] / 2**20:.0f} MiB compressed)",
        "",
        f"* `read_cloud` (streamed by 1 M-point chunks, lazrs): {laz['seconds']:.1f} s, "
        f"{laz['n'] / laz['seconds'] / 1e6:.2f} M points/s",
        f"* peak resident memory of the reading process: {laz['peak_mib']:.0f} MiB "
        f"(imports alone: {laz['import_peak_mib']:.0f} MiB; the cloud's float64 coordinates and fields: "
        f"{laz['n'] * (24 + 2 + 1 + 1 + 1 + 8) / 2**20:.0f} MiB)",
        f"* writing it, generated chunk by chunk: {laz['write_s']:.1f} s",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=12)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--noop", type=int, default=500)
    ap.add_argument("--laz-points", type=int, default=10_000_000)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("bench_survey.md"))
    args = ap.parse_args(argv)
    machine = _machine()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = _sheets(folder, args.files)
        capacity = [bench_capacity()]
        batch = bench_batch(folder, paths)
        print(json.dumps(batch, indent=1), flush=True)
        press = _press(folder, args.frames)
        capacity.append(bench_capacity())
        seq = bench_sequence(press)
        print(json.dumps(seq, indent=1), flush=True)
        overhead = bench_overhead(args.noop)
        print(json.dumps(overhead, indent=1), flush=True)
        laz = bench_laz(folder, args.laz_points)
        print(json.dumps(laz, indent=1), flush=True)
        capacity.append(bench_capacity())
    text = report(machine, batch, seq, overhead, laz, args.files, args.frames, capacity)
    args.out.write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
