"""Octree adjacency of ``analyze`` on big sheets: two source trees, alternating, fresh processes.

Run by hand (this is not a pytest test)::

    git worktree add ../before <revision>        # the tree to compare against, beside this one
    python benchmarks/speed/bench_adjacency.py --before ../before/src --after src \\
        [--sizes 1000000 10000000] [--rounds 5 1] [--analyze 1000000] [--analyze-rounds 5]

Each round runs the ``before`` tree and the ``after`` tree once each (which one first
alternates from round to round), every run in its own interpreter with
``PYTHONPATH=<tree>``:

* ``adjacency N``: after an untimed warm-up on a 20 000-point sheet (numba compilation
  excluded), ``adjacency_connected(points, LEAF_SPACINGS * point_spacing(points),
  lengths=False)`` -- the call of ``analyze``'s ``_adjacency`` on an unstructured cloud --
  three times on ``bench_analyze.make_sheet(N, seed=0)``; the wall and CPU seconds of each,
  and a sha256 of the graph (``indptr``, ``indices``, ``data`` with their dtypes) and of the
  leaf choice (``leaf``, ``largest_fraction``, ``tried``);
* ``analyze N``: after a warm-up ``analyze`` on a 20 000-point sheet, one
  ``analyze(points, k=30)``: wall and CPU seconds, ``timings['adjacency']``, the graph's
  ``parameters['adjacency']`` and the deformations found.

Printed: one JSON line per run, then per task and tree the median over the rounds (of
each run's median call for ``adjacency``) and the after / before ratio of the medians,
with the 1-minute load average before each run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
N_WARMUP = 20_000


def _child(task: str, n: int) -> dict:
    sys.path.insert(0, str(HERE))
    import numpy as np
    from bench_analyze import make_sheet

    import curvskel
    from curvskel.core.adjacency import adjacency_connected
    from curvskel.core.neighbors import point_spacing
    from curvskel.core.plan import LEAF_SPACINGS

    out = {"task": task, "n": n, "tree": str(Path(curvskel.__file__).parent.parent)}
    warm = make_sheet(N_WARMUP, seed=12345)
    pts = make_sheet(n, seed=0)
    if task == "adjacency":
        adjacency_connected(warm, LEAF_SPACINGS * point_spacing(warm), lengths=False)
        leaf = LEAF_SPACINGS * point_spacing(pts)
        walls, cpus = [], []
        for _ in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            res = adjacency_connected(pts, leaf, lengths=False)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        h = hashlib.sha256()
        for a in (res.graph.indptr, res.graph.indices, res.graph.data):
            h.update(a.dtype.str.encode())
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr((res.leaf, res.largest_fraction, res.tried)).encode())
        out.update(
            wall=walls,
            cpu=cpus,
            graph_sha256=h.hexdigest()[:16],
            edges=int(res.graph.nnz),
            leaves_tried=len(res.tried),
        )
    else:
        curvskel.analyze(warm, k=30)
        t0, c0 = time.perf_counter(), time.process_time()
        res = curvskel.analyze(pts, k=30)
        out.update(
            wall=[time.perf_counter() - t0],
            cpu=[time.process_time() - c0],
            adjacency_s=res.timings["adjacency"],
            adjacency=res.parameters["adjacency"],
            deformations=[
                (d.description.kind, int(len(d.region.indices)), float(d.description.depth))
                for d in res.deformations
            ],
        )
    return out


def _run(tree: str, task: str, n: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    load = os.getloadavg()[0]
    proc = subprocess.run(
        [sys.executable, __file__, "--child", task, str(n)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    rec["load_before"] = load
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", nargs=2, metavar=("TASK", "N"), help=argparse.SUPPRESS)
    ap.add_argument(
        "--before", help="source tree (the directory holding curvskel/) measured first in round 1"
    )
    ap.add_argument("--after", help="the other source tree")
    ap.add_argument("--sizes", type=int, nargs="*", default=[1_000_000])
    ap.add_argument(
        "--rounds", type=int, nargs="*", default=[5], help="rounds per size (one value: all sizes)"
    )
    ap.add_argument("--analyze", type=int, nargs="*", default=[], help="sizes for analyze(k=30)")
    ap.add_argument("--analyze-rounds", type=int, default=5)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child[0], int(args.child[1]))))
        return 0
    rounds = args.rounds * len(args.sizes) if len(args.rounds) == 1 else args.rounds
    jobs = [("adjacency", n, r) for n, r in zip(args.sizes, rounds, strict=True)]
    jobs += [("analyze", n, args.analyze_rounds) for n in args.analyze]
    trees = {"before": args.before, "after": args.after}
    print(
        f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()}",
        flush=True,
    )
    results: dict = {}
    for task, n, r in jobs:
        for k in range(r):
            for name in ("before", "after") if k % 2 == 0 else ("after", "before"):
                rec = _run(trees[name], task, n)
                rec["name"] = name
                print(json.dumps(rec), flush=True)
                results.setdefault((task, n), []).append(rec)
    print(
        f"# finished {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load {os.getloadavg()}"
    )
    for (task, n), recs in results.items():
        med = {}
        for name in ("before", "after"):
            mine = [x for x in recs if x["name"] == name]
            walls = [statistics.median(x["wall"]) for x in mine]
            cpus = [statistics.median(x["cpu"]) for x in mine]
            med[name] = statistics.median(walls)
            extra = ""
            if task == "analyze":
                extra = f", timings['adjacency'] median {statistics.median(x['adjacency_s'] for x in mine):.3f} s"
            else:
                extra = f", graph {sorted({x['graph_sha256'] for x in mine})}"
            print(
                f"{task} N={n} {name}: wall median {med[name]:.3f} s (min {min(walls):.3f}, max {max(walls):.3f}), "
                f"CPU median {statistics.median(cpus):.3f} s, load {min(x['load_before'] for x in mine):.2f}-"
                f"{max(x['load_before'] for x in mine):.2f}{extra}"
            )
        print(f"{task} N={n}: after / before {med['after'] / med['before']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
