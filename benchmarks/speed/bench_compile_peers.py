"""Each first-run numpy peer against its (warm) kernel on the very arguments of a first run (run by hand).

    python benchmarks/speed/bench_compile_peers.py [--out benchmarks/speed/bench_compile_peers.md]

The kernels' calls are recorded during ``analyze()`` of the sheet and ``analyze(window="auto")`` of
the frame of ``bench_compile.py`` (``CURVSKEL_PEERS=0``: the kernels run, the cache warm after the
first pass), then each call is timed again by the kernel and by its peer (process CPU, median of
3). Prints (and with ``--out`` writes) the Markdown tables that ``bench_compile.md``'s "The peers'
cost" quotes.
"""

import argparse
import copy
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ["CURVSKEL_PEERS"] = "0"
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="Write the Markdown here.")
    args = ap.parse_args(argv)
    import platform
    from datetime import datetime, timezone

    import numpy as np

    import curvskel
    from curvskel import _validation
    from curvskel._kernels import (
        cellgrid,
        cells_numpy,
        curvature_numpy,
        eigen,
        graph,
        graph_numpy,
        knn,
        knn_numpy,
        moments_numpy,
        pixelgraph_numpy,
        radius,
        raster,
        raster_numpy,
        voxelgraph_numpy,
        window,
        window_numpy,
    )
    from curvskel.core import adjacency, curvature

    TABLE = [
        (radius, "_moments", moments_numpy.radius_moments_numpy),
        (eigen, "_pca_visit", moments_numpy.pca_visit_numpy),
        (adjacency, "_voxel_rows", voxelgraph_numpy.voxel_rows_numpy),
        (graph, "_tied_lengths", graph_numpy.tied_lengths_numpy),
        (graph, "_class_counts", graph_numpy.class_counts_numpy),
        (graph, "bounded_dijkstra", graph_numpy.dijkstra_numpy),
        (raster, "_closed_holes", raster_numpy.closed_holes_numpy),
        (adjacency, "_grid_spacing", pixelgraph_numpy.grid_spacing_numpy),
        (adjacency, "_grid_edges", pixelgraph_numpy.grid_edges_numpy),
        (cellgrid, "_radix_order", cells_numpy.radix_order_numpy),
        (adjacency, "_largest_piece", cells_numpy.largest_piece_numpy),
        (_validation, "_duplicates", cells_numpy.duplicates_numpy),
        (window, "window_radii", window_numpy.window_radii_numpy),
        (knn, "_knn", knn_numpy.knn_numpy),
        (window, "_row_pass", window_numpy.row_pass_numpy),
        (window, "_column_pass", window_numpy.column_pass_numpy),
        (curvature, "_finish", curvature_numpy.finish_numpy),
        (graph, "ring_mean_all", graph_numpy.ring_mean_all_numpy),
    ]
    calls = {}

    def wrap(mod, name):
        f = getattr(mod, name)

        def g(*a):
            calls.setdefault(name, []).append(copy.deepcopy(a))
            return f(*a)

        g.py_func, g.overloads = f.py_func, f.overloads
        setattr(mod, name, g)
        return f

    kernels = {name: wrap(mod, name) for mod, name, _ in TABLE}
    peers = {name: p for _, name, p in TABLE}

    def cpu(f, args):
        ts = []
        for _ in range(3):
            a = copy.deepcopy(args)
            t = time.process_time()
            f(*a)
            ts.append(time.process_time() - t)
        return statistics.median(ts)

    import bench_compile

    started = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load = f"{os.getloadavg()[0]:.2f}"
    lines = []

    def say(text):
        print(text, flush=True)
        lines.append(text)

    files = bench_compile.make_data(Path(tempfile.mkdtemp()))
    sheet, frame = np.load(files["sheet"]), np.load(files["frame"])
    for label, run in (
        ("cloud 10 201 points", lambda: curvskel.analyze(sheet, up=(0, 0, 1))),
        ("frame 320 x 240, window auto", lambda: curvskel.analyze(frame, window="auto")),
    ):
        calls.clear()
        run()
        say(
            f"\n**{label}**\n\n| kernel | calls | kernel CPU s (warm) | peer CPU s |\n|---|---:|---:|---:|"
        )
        for name, cs in calls.items():
            k = sum(cpu(kernels[name], a) for a in cs)
            p = sum(cpu(peers[name], a) for a in cs)
            say(f"| `{name}` | {len(cs)} | {k:.4f} | {p:.4f} |")
    if args.out:
        head = (
            "# curvskel: the first run's numpy peers against their kernels\n\n"
            f"Written by `benchmarks/speed/bench_compile_peers.py`, started {started}. Machine: "
            f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; Python "
            f"{platform.python_version()}, numpy {np.__version__}. 1-minute load average {load} "
            f"before, {os.getloadavg()[0]:.2f} after. Each kernel's calls during the first run's "
            "analysis, timed again by the (compiled, warm) kernel and by its peer: process CPU "
            "seconds, median of 3, summed over the calls.\n"
        )
        args.out.write_text(head + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
