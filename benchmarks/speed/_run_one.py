"""Run ONE benchmark task in this process and write what it measured as JSON.

Started by ``bench_analyze.py``, one fresh interpreter per (task, mode, repeat),
so that imports, numba's compiled code and the peak memory of one tool never
leak into another's numbers. Not meant to be run by hand, but it can be::

    python benchmarks/speed/_run_one.py curvskel --input cloud.npz --out r.json --warmup warm.npz

Tasks
-----
curvskel
    ``neighbors_knn(points, 30)`` then ``compute_curvature(points, nb)``.
open3d
    ``PointCloud.estimate_normals(KDTreeSearchParamKNN(30))``, then
    ``estimate_covariances`` with the same search and the curvature
    :math:`\\lambda_0 / \\sum \\lambda` from their eigenvalues (numpy ``eigvalsh``).
analyze_k30, analyze_auto
    ``curvskel.analyze(points, k=30)`` and ``curvskel.analyze(points)``.
pcd_auto, pcd_k30
    ``curvskel.io.read_cloud(path)`` then ``analyze(cloud)`` / ``analyze(cloud, k=30)``.

Each stage records its wall time (``perf_counter``), its CPU time
(``process_time``: every thread of the process), the resident set size
before it and the peak during it. The peak comes from Linux's ``VmHWM``
reset through ``/proc/self/clear_refs`` (exact, no sampling); where that file
is not writable a psutil thread samples the RSS every ``POLL_S`` seconds.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import re
import resource
import sys
import threading
import time

import numpy as np

K = 30
#: psutil sampling period when the kernel's high-water mark cannot be reset.
POLL_S = 0.002
_MB = 1024.0 * 1024.0


def _status_kb(field: str) -> float:
    with open("/proc/self/status") as fh:
        m = re.search(rf"^{field}:\s+(\d+)\s+kB", fh.read(), re.MULTILINE)
    return float(m.group(1)) if m else float("nan")


def _can_reset_hwm() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


class PeakRSS:
    """Peak resident memory of this process during a ``with`` block, in MB."""

    exact = _can_reset_hwm()

    def __enter__(self):
        gc.collect()
        if self.exact:
            with open("/proc/self/clear_refs", "w") as fh:
                fh.write("5")  # VmHWM := current RSS
            self.before = _status_kb("VmRSS") / 1024.0
        else:
            import psutil

            proc = psutil.Process()
            self.before = proc.memory_info().rss / _MB
            self._peak = self.before
            self._stop = threading.Event()

            def poll():
                while not self._stop.is_set():
                    self._peak = max(self._peak, proc.memory_info().rss / _MB)
                    time.sleep(POLL_S)

            self._thread = threading.Thread(target=poll, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc):
        if self.exact:
            self.peak = _status_kb("VmHWM") / 1024.0
        else:
            self._stop.set()
            self._thread.join()
            import psutil

            self.peak = max(self._peak, psutil.Process().memory_info().rss / _MB)
        return False


class Recorder:
    """Collects one dict per timed stage."""

    def __init__(self):
        self.stages: list[dict] = []

    def run(self, name: str, fn, *args, **kwargs):
        with PeakRSS() as mem:
            c0 = time.process_time()
            m0 = time.monotonic()  # CLOCK_MONOTONIC: comparable with the parent's memory samples
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            wall = time.perf_counter() - t0
            cpu = time.process_time() - c0
        self.stages.append(
            {
                "stage": name,
                "seconds": wall,
                "cpu_seconds": cpu,
                "rss_before_mb": mem.before,
                "peak_mb": mem.peak,
                "delta_peak_mb": mem.peak - mem.before,
                "t_start_monotonic": m0,
            }
        )
        return out


def _subset_fields(curvature, normals, subset):
    return {"curvature": np.asarray(curvature)[subset], "normals": np.asarray(normals)[subset]}


# -- tasks ---------------------------------------------------------------------------------


def task_curvskel(points, subset, rec: Recorder | None):
    from curvskel import compute_curvature, neighbors_knn

    if rec is None:  # warm-up: same dtypes, so numba compiles the very signatures timed later
        compute_curvature(points, neighbors_knn(points, K))
        return {}, {}
    nb = rec.run("neighbors_knn", neighbors_knn, points, K)
    field = rec.run("compute_curvature", compute_curvature, points, nb)
    return _subset_fields(field.curvature, field.normals, subset), {
        "n_degenerate": field.n_degenerate
    }


def _o3d_curvature(pcd):
    cov = np.asarray(pcd.covariances)
    lam = np.linalg.eigvalsh(cov)
    return lam[:, 0] / lam.sum(axis=1)


def task_open3d(points, subset, rec: Recorder | None):
    import open3d as o3d

    def to_cloud():
        pcd = o3d.geometry.PointCloud()
        pcd.points = o3d.utility.Vector3dVector(points)
        return pcd

    param = o3d.geometry.KDTreeSearchParamKNN(K)
    if rec is None:
        pcd = to_cloud()
        pcd.estimate_normals(param)
        pcd.estimate_covariances(param)
        _o3d_curvature(pcd)
        return {}, {}
    pcd = rec.run("to PointCloud (Vector3dVector)", to_cloud)
    rec.run("estimate_normals", pcd.estimate_normals, param)
    normals = rec.run("normals to numpy", lambda: np.asarray(pcd.normals).copy())
    rec.run("estimate_covariances", pcd.estimate_covariances, param)
    curvature = rec.run("eigvalsh -> curvature", _o3d_curvature, pcd)
    return _subset_fields(curvature, normals, subset), {}


def _analysis_meta(a):
    p = a.parameters["neighborhood"]
    return {
        "timings": dict(a.timings),
        "n_deformations": a.n_deformations,
        "deformations": [
            {
                "kind": d.description.kind,
                "depth": float(d.description.depth),
                "n_points": int(d.region.indices.size),
            }
            for d in a.deformations
        ],
        "neighborhood": {
            "method": p["method"],
            "value": float(p["value"]),
            "automatic": bool(p["automatic"]),
            "median_size": float(p["median_size"]),
        },
        "rejected": {str(k): int(v) for k, v in a.rejected.items()},
        "n_valid": int(a.cloud.n_valid),
        "n_points": int(a.cloud.n_points),
    }


def _task_analyze(kwargs):
    def task(points, subset, rec: Recorder | None):
        from curvskel import analyze

        if rec is None:
            analyze(points, **kwargs)
            return {}, {}
        a = rec.run("analyze", analyze, points, **kwargs)
        return _subset_fields(a.curvature.curvature, a.curvature.normals, subset), _analysis_meta(a)

    return task


def _task_pcd(kwargs):
    def task(path, warmup_grid, rec: Recorder | None):
        from curvskel import analyze
        from curvskel.cloud import PointCloud

        if rec is None:
            # A crop of the same frame: an organized cloud, so the same (grid) code paths compile.
            analyze(PointCloud.from_grid(warmup_grid), **kwargs)
            return {}, {}
        from curvskel.io import read_cloud

        cloud = rec.run("read_cloud", read_cloud, path)
        a = rec.run("analyze", analyze, cloud, **kwargs)
        return {}, _analysis_meta(a)

    return task


TASKS = {
    "curvskel": task_curvskel,
    "open3d": task_open3d,
    "analyze_k30": _task_analyze({"k": K}),
    "analyze_auto": _task_analyze({}),
    "pcd_auto": _task_pcd({}),
    "pcd_k30": _task_pcd({"k": K}),
}


def _versions() -> dict:
    out = {}
    for mod in ("numpy", "scipy", "numba", "open3d", "curvskel"):
        m = sys.modules.get(mod)
        if m is not None:
            out[mod] = getattr(m, "__version__", "?")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task", choices=sorted(TASKS))
    ap.add_argument(
        "--input",
        required=True,
        help="npz with `points` (and `subset`), or a .pcd path for pcd_* tasks",
    )
    ap.add_argument(
        "--warmup", help="npz with `points` (or `grid` for pcd_*) for an untimed first call"
    )
    ap.add_argument("--out", required=True, help="JSON file to write")
    ap.add_argument("--arrays", help="npz to write the subset's curvature and normals to")
    args = ap.parse_args(argv)

    result: dict = {
        "task": args.task,
        "pid": os.getpid(),
        "hwm_exact": PeakRSS.exact,
        "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR"),
    }
    t0 = time.perf_counter()
    import curvskel  # the import cost is part of a cold start

    result["import_curvskel_s"] = time.perf_counter() - t0
    result["curvskel_file"] = curvskel.__file__
    task = TASKS[args.task]
    pcd_task = args.task.startswith("pcd_")
    if pcd_task:
        data, extra = args.input, (np.load(args.warmup)["grid"] if args.warmup else None)
    else:
        with np.load(args.input) as z:
            data, extra = np.ascontiguousarray(z["points"]), z["subset"]
    if args.warmup:
        warm = extra if pcd_task else np.load(args.warmup)["points"]
        t = time.perf_counter()
        task(args.input if pcd_task else warm, warm, None)
        result["warmup_s"] = time.perf_counter() - t
        gc.collect()
    rec = Recorder()
    arrays, meta = task(data, extra, rec)
    result["stages"] = rec.stages
    result["meta"] = meta
    result["versions"] = _versions()
    if "numba" in sys.modules:
        import numba

        result["numba_threads"] = numba.config.NUMBA_NUM_THREADS
        try:
            result["numba_threading_layer"] = numba.threading_layer()
        except ValueError:  # no parallel function ran in this process
            result["numba_threading_layer"] = None
    result["ru_maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if args.arrays and arrays:
        np.savez(args.arrays, **arrays)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
