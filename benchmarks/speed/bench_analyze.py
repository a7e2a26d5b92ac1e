"""Speed and memory of curvskel's curvature, normals and ``analyze``, against Open3D.

Run by hand (this is not a pytest test)::

    python benchmarks/speed/bench_analyze.py [--sizes 100000 1000000] [--repeat 3] \\
        [--out benchmarks/speed/bench_analyze.md]

For each size N a seeded synthetic cloud is made (a 2.5-D sheet, jittered grid,
Gaussian noise along z and one Gaussian dent at the centre, in random point
order). Every measurement runs in its own fresh interpreter
(``benchmarks/speed/_run_one.py``), so imports, numba's compiled code and the peak
memory of one tool never mix with another's:

* curvskel ``neighbors_knn(points, 30)`` + ``compute_curvature`` after an untimed
  warm-up call on a small cloud (numba compilation excluded), and again "cold":
  first call in a process with an empty numba cache (compilation included);
* Open3D ``estimate_normals(KDTreeSearchParamKNN(30))`` and
  ``estimate_covariances`` + curvature from their eigenvalues;
* ``curvskel.analyze(points, k=30)`` (warm and cold) and ``curvskel.analyze(points)``
  (automatic radius), with the per-stage ``Analysis.timings``;
* a real organized frame (PCL's ``table_scene_mug_stereo_textured.pcd``) read
  with ``curvskel.io.read_cloud`` and analysed, when the file and the reader exist.

Accuracy is measured on a seeded random subset of points against a float64
plain-numpy reference: ``eigh`` of the centred covariances of scipy
``cKDTree`` k=30 neighbourhoods. Runs are interleaved (repeat 1 of every tool,
then repeat 2 ...) so that slow drifts of a shared machine hit all tools alike.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import resource
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RUN_ONE = HERE / "_run_one.py"
DEFAULT_PCD = (
    HERE.parents[2] / "shared" / "data" / "pcl_test" / "table_scene_mug_stereo_textured.pcd"
)

K = 30
#: Points whose curvature and normal are checked against the numpy reference.
N_SUBSET = 2_000
#: Points of the warm-up cloud: enough for every code path of ``analyze``
#: (it must find a dent) yet compiled and run in about a second.
N_WARMUP = 20_000
#: Period at which the parent samples a child's RSS (guard, and memory per ``analyze`` stage).
POLL_S = 0.01
#: After this many waits in a row that ran out, the load is taken as lasting and waiting stops.
QUIET_GIVE_UPS = 3
#: Pixel window of the organized warm-up crop: rows, columns.
PCD_WARMUP_CROP = (slice(180, 300), slice(240, 400))

# The synthetic sheet, in metres. Noise 0.1 mm at 2 mm spacing keeps the
# 10 mm dent well above the noise at k = 30 (at 0.2 mm k = 30 finds only part
# of it, at 0.5 mm nothing) as well as at the automatic radius, so that every
# stage of ``analyze`` (regions, skeleton) does real work at both scales.
SPACING = 0.002
NOISE = 0.0001
JITTER = 0.25
DENT_DEPTH = -0.010
DENT_SIGMA = 0.015


# -- inputs ---------------------------------------------------------------------------------


def make_sheet(n: int, *, seed: int, spacing: float = SPACING, noise: float = NOISE) -> np.ndarray:
    """``n`` points of a noisy jittered-grid sheet with a Gaussian dent, in random order.

    Parameters
    ----------
    n : int
        Number of points.
    seed : int
        Seed of ``np.random.default_rng``; the cloud is a pure function of
        ``(n, seed, spacing, noise)``.
    spacing, noise : float
        Grid spacing and standard deviation of the noise along z (metres).

    Returns
    -------
    points : (n, 3) ndarray of float64
    """
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    extent = spacing * (side - 1)
    g = np.linspace(-extent / 2, extent / 2, side)
    gx, gy = np.meshgrid(g, g)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    xy += rng.uniform(-JITTER, JITTER, xy.shape) * spacing
    # A random subset in random order: the tools must not profit from grid order.
    xy = xy[rng.permutation(len(xy))[:n]]
    z = DENT_DEPTH * np.exp(-0.5 * (xy**2).sum(axis=1) / DENT_SIGMA**2)
    z += rng.normal(0.0, noise, n)
    return np.ascontiguousarray(np.column_stack([xy, z]))


def reference(points: np.ndarray, subset: np.ndarray, k: int = K):
    """Float64 curvature and normals of ``points[subset]`` by plain numpy.

    Neighbourhoods: scipy ``cKDTree`` k nearest (the point itself included,
    as in PCL and curvskel). Covariance of the centred neighbourhood, ``eigh``
    (ascending), curvature :math:`\\lambda_0 / (\\lambda_0 + \\lambda_1 + \\lambda_2)`,
    normal = eigenvector of :math:`\\lambda_0` (sign arbitrary).
    """
    from scipy.spatial import cKDTree

    _, nn = cKDTree(points).query(points[subset], k=k)
    hoods = points[nn]
    hoods = hoods - hoods.mean(axis=1, keepdims=True)
    cov = np.einsum("mki,mkj->mij", hoods, hoods) / k
    w, v = np.linalg.eigh(cov)
    return w[:, 0] / w.sum(axis=1), v[:, :, 0]


def accuracy(arrays_path: Path, ref_curv, ref_normals) -> dict:
    """Max |curvature difference| and max angle between normals (up to sign), in degrees."""
    with np.load(arrays_path) as z:
        c, n = z["curvature"], z["normals"]
    dc = np.abs(c - ref_curv)
    # atan2(|a x b|, |a . b|) keeps tiny angles exact where arccos(|a . b|) rounds to 0.
    cross = np.linalg.norm(np.cross(n, ref_normals), axis=1)
    dot = np.abs(np.einsum("ij,ij->i", n, ref_normals))
    ang = np.degrees(np.arctan2(cross, dot))
    return {
        "max_dcurv": float(np.nanmax(dc)) if np.isfinite(dc).any() else float("nan"),
        "max_angle_deg": float(np.nanmax(ang)) if np.isfinite(ang).any() else float("nan"),
        "n_nan": int(np.count_nonzero(~np.isfinite(dc) | ~np.isfinite(ang))),
    }


# -- the machine ---------------------------------------------------------------------------


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _ram_gib() -> float:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 1024**2
    except OSError:
        pass
    return float("nan")


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def package_dir() -> Path:
    """Where ``curvskel`` would be imported from, without importing it."""
    import importlib.util

    spec = importlib.util.find_spec("curvskel")
    if spec is None or spec.origin is None:
        raise SystemExit("curvskel is not importable: `pip install -e .` first")
    return Path(spec.origin).resolve().parent


def snapshot_source(dest: Path) -> Path:
    """Copy the curvskel package to ``dest/curvskel`` and put ``dest`` first on ``sys.path``.

    Other people edit ``src/`` while the benchmark runs; measuring a frozen copy
    keeps every row of one run about the same code.
    """
    shutil.copytree(package_dir(), dest / "curvskel", ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, str(dest))
    return dest


def source_fingerprint(root: Path) -> str:
    """Short hash of a curvskel source tree: which code was measured."""
    import hashlib

    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def machine_info() -> dict:
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "ram_gib": _ram_gib(),
        "kernel": platform.release(),
        "python": platform.python_version(),
        "versions": {
            d: _version(d) for d in ("curvskel", "numpy", "scipy", "numba", "open3d", "psutil")
        },
        "env": {
            v: os.environ.get(v, "unset")
            for v in (
                "OPENBLAS_CORETYPE",
                "OMP_NUM_THREADS",
                "OPENBLAS_NUM_THREADS",
                "NUMBA_NUM_THREADS",
            )
        },
    }


# -- one subprocess ------------------------------------------------------------------------


def _busy_cpu_s() -> float:
    """CPU seconds the whole machine has spent busy since boot (all cores)."""
    import psutil

    t = psutil.cpu_times()
    return (
        sum(t)
        - t.idle
        - getattr(t, "iowait", 0.0)
        - getattr(t, "guest", 0.0)
        - getattr(t, "guest_nice", 0.0)
    )


def _own_and_children_cpu_s() -> float:
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def wait_for_quiet(max_cores: float, max_wait: float) -> tuple[float, float]:
    """Wait until other processes use less than ``max_cores`` (1-s windows), at most ``max_wait`` s.

    Returns the seconds waited and the other load in the last window.
    """
    t0 = time.perf_counter()
    while True:
        busy0, ours0 = _busy_cpu_s(), _own_and_children_cpu_s()
        time.sleep(1.0)
        load = max(0.0, (_busy_cpu_s() - busy0) - (_own_and_children_cpu_s() - ours0))
        waited = time.perf_counter() - t0
        if load < max_cores or waited >= max_wait:
            return waited, load


def run_child(
    task: str,
    *,
    input_path,
    out_dir: Path,
    tag: str,
    warmup=None,
    cache_dir: Path,
    timeout: float,
    mem_limit_mb: float,
    pythonpath: Path | None = None,
) -> dict:
    """Run ``_run_one.py task`` in a fresh interpreter, guarding time and memory."""
    import psutil

    out_json = out_dir / f"{tag}.json"
    arrays = out_dir / f"{tag}.npz"
    cmd = [
        sys.executable,
        str(RUN_ONE),
        task,
        "--input",
        str(input_path),
        "--out",
        str(out_json),
        "--arrays",
        str(arrays),
    ]
    if warmup is not None:
        cmd += ["--warmup", str(warmup)]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    if pythonpath is not None:  # ahead of the editable install's .pth entry
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(pythonpath), env.get("PYTHONPATH")]))
    load_before = os.getloadavg()[0]
    busy0, ours0 = _busy_cpu_s(), _own_and_children_cpu_s()
    t0 = time.perf_counter()
    log = out_dir / f"{tag}.log"
    with open(log, "w") as fh:  # a file, not a pipe: a chatty child must never block on a full pipe
        proc = subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)
    ps = psutil.Process(proc.pid)
    status, rss_seen = "ok", 0.0
    samples: list[tuple[float, float]] = []  # (time.monotonic(), RSS MB)
    # Guard the shared machine: a child past the time or memory limit is killed
    # (by its own pid) and reported, not waited for.
    while proc.poll() is None:
        try:
            rss = ps.memory_info().rss / 1024**2
        except psutil.NoSuchProcess:
            break
        samples.append((time.monotonic(), rss))
        rss_seen = max(rss_seen, rss)
        if rss_seen > mem_limit_mb:
            status = f"killed: RSS above --mem-limit-mb {mem_limit_mb:.0f} MB"
        elif time.perf_counter() - t0 > timeout:
            status = f"killed: still running after --timeout {timeout:.0f} s"
        if status != "ok":
            proc.kill()
            break
        time.sleep(POLL_S)
    proc.wait()
    elapsed = time.perf_counter() - t0
    # Whatever the machine was busy with beyond this child and this driver:
    # other people's jobs competing for the 2 cores, in cores on average.
    others = max(0.0, (_busy_cpu_s() - busy0) - (_own_and_children_cpu_s() - ours0)) / elapsed
    stderr = log.read_text(errors="replace")
    if status == "ok" and proc.returncode != 0:
        tail = (stderr or "").strip().splitlines()[-1:] or ["(no message)"]
        status = f"error (exit {proc.returncode}): {tail[0]}"
    result = {
        "task": task,
        "status": status,
        "wall_process_s": elapsed,
        "rss_polled_mb": rss_seen,
        "load_before": load_before,
        "others_cores": others,
        "stderr_tail": (stderr or "")[-2000:],
    }
    if status == "ok":
        result.update(json.loads(out_json.read_text()))
        result["arrays"] = str(arrays) if arrays.exists() else None
        result["timings_memory"] = _timings_memory(result, samples)
    return result


def _timings_memory(result: dict, samples) -> dict:
    """Peak RSS within each stage of ``Analysis.timings``, from the parent's samples.

    The child records when its ``analyze`` call started (``CLOCK_MONOTONIC``,
    shared by all processes); the stages follow one another in the order of
    ``timings``, so their boundaries are the start plus the running sum.
    """
    call = next((s for s in result.get("stages", []) if s["stage"] == "analyze"), None)
    timings = (result.get("meta") or {}).get("timings")
    if call is None or not timings or not samples:
        return {}
    t = np.array([s[0] for s in samples])
    rss = np.array([s[1] for s in samples])
    out, start = {}, call["t_start_monotonic"]
    for name, seconds in timings.items():
        if name == "total":
            continue
        inside = (t >= start) & (t <= start + seconds)
        if inside.any():
            peak = float(rss[inside].max())
            out[name] = {"peak_mb": peak, "delta_peak_mb": peak - call["rss_before_mb"]}
        start += seconds
    return out


# -- aggregation ---------------------------------------------------------------------------

TOOL_LABELS = {
    ("curvskel", "warm"): "curvskel",
    ("curvskel", "cold"): "curvskel, cold (empty numba cache)",
    ("open3d", "warm"): "Open3D",
    ("analyze_k30", "warm"): "curvskel.analyze(k=30)",
    ("analyze_k30", "cold"): "curvskel.analyze(k=30), cold (empty numba cache)",
    ("analyze_auto", "warm"): "curvskel.analyze() (automatic radius)",
    ("pcd_auto", "warm"): "curvskel.analyze(cloud) (automatic radius)",
    ("pcd_k30", "warm"): "curvskel.analyze(cloud, k=30)",
}
TOTALS = {
    "curvskel": "total: normals + curvature",
    "open3d": "total: estimate_normals + estimate_covariances + eigvalsh",
}
#: Stages of a tool that make up its "total" row.
TOTAL_STAGES = {
    "curvskel": ("neighbors_knn", "compute_curvature"),
    "open3d": ("estimate_normals", "estimate_covariances", "eigvalsh -> curvature"),
}
#: Where each accuracy number belongs.
ACC_ROW = {
    "curvskel": {"compute_curvature": ("max_dcurv", "max_angle_deg")},
    "open3d": {"estimate_normals": ("max_angle_deg",), "eigvalsh -> curvature": ("max_dcurv",)},
}


def _fmt_s(x) -> str:
    if x is None or not np.isfinite(x):
        return "—"
    return f"{x:.3f}" if x < 10 else f"{x:.1f}"


def _fmt_mb(x) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.0f}"


def _fmt_e(x) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.1e}"


def _spread(values) -> tuple[float, float, float]:
    v = [x for x in values if x is not None]
    if not v:
        return float("nan"), float("nan"), float("nan")
    return statistics.median(v), min(v), max(v)


def _stage(run: dict, name: str) -> dict | None:
    return next((s for s in run.get("stages", []) if s["stage"] == name), None)


def _total(run: dict, names) -> dict | None:
    parts = [_stage(run, n) for n in names]
    if any(p is None for p in parts):
        return None
    peak = max(p["peak_mb"] for p in parts)
    return {
        "seconds": sum(p["seconds"] for p in parts),
        "cpu_seconds": sum(p["cpu_seconds"] for p in parts),
        "peak_mb": peak,
        "delta_peak_mb": peak - parts[0]["rss_before_mb"],
    }


def _row(tool, stage, samples, acc=("—", "—")) -> str:
    med, lo, hi = _spread([s["seconds"] for s in samples])
    cpu, _, _ = _spread([s.get("cpu_seconds") for s in samples])
    peaks = [s["peak_mb"] for s in samples if s.get("peak_mb") is not None]
    deltas = [s["delta_peak_mb"] for s in samples if s.get("delta_peak_mb") is not None]
    rng_s = f"{_fmt_s(lo)}–{_fmt_s(hi)}" if samples else "—"
    return (
        f"| {tool} | {stage} | {_fmt_s(med)} | {rng_s} | {_fmt_s(cpu)} | "
        f"{_fmt_mb(max(peaks)) if peaks else '—'} | {_fmt_mb(max(deltas)) if deltas else '—'} | "
        f"{acc[0]} | {acc[1]} |"
    )


HEADER = (
    "| tool | stage | median s | min–max s | CPU s | peak MB | Δpeak MB | max \\|Δcurvature\\| | "
    "max normal angle (°) |\n|---|---|---:|---:|---:|---:|---:|---:|---:|"
)


def _acc_cells(runs, keys) -> tuple[str, str]:
    cells = []
    for key in ("max_dcurv", "max_angle_deg"):
        if key in keys:
            vals = [r["accuracy"][key] for r in runs if r.get("accuracy")]
            cells.append(_fmt_e(max(vals)) if vals else "—")
        else:
            cells.append("—")
    return cells[0], cells[1]


def _tool_rows(key, runs) -> list[str]:
    task, mode = key
    tool = TOOL_LABELS[key]
    ok = [r for r in runs if r["status"] == "ok"]
    lines = []
    if not ok:
        return [
            f"| {tool} | (no successful run: {runs[0]['status'] if runs else 'not run'}) "
            "| — | — | — | — | — | — | — |"
        ]
    if task in TOTAL_STAGES:
        for s in ok[0]["stages"]:
            name = s["stage"]
            samples = [_stage(r, name) for r in ok]
            acc = _acc_cells(ok, ACC_ROW[task].get(name, ())) if mode == "warm" else ("—", "—")
            label = (
                f"{name} (k={K})"
                if name in ("neighbors_knn", "estimate_normals", "estimate_covariances")
                else name
            )
            lines.append(_row(tool, label, samples, acc))
        totals = [_total(r, TOTAL_STAGES[task]) for r in ok]
        acc = _acc_cells(ok, ("max_dcurv", "max_angle_deg")) if mode == "warm" else ("—", "—")
        lines.append(_row(tool, f"**{TOTALS[task]}**", [t for t in totals if t], acc))
        return lines
    # analyze-style tasks: the whole call measured, then its own per-stage timings.
    if task.startswith("pcd_"):
        lines.append(_row(tool, "read_cloud", [_stage(r, "read_cloud") for r in ok]))
    acc = (
        ("n/a: radius neighbourhoods", "n/a")
        if task.endswith("auto")
        else (
            _acc_cells(ok, ("max_dcurv", "max_angle_deg"))
            if not task.startswith("pcd_")
            else ("—", "—")
        )
    )
    lines.append(_row(tool, "**analyze, whole call**", [_stage(r, "analyze") for r in ok], acc))
    for name in ok[0]["meta"]["timings"]:
        if name == "total":
            continue
        samples = [
            {"seconds": r["meta"]["timings"].get(name), **r.get("timings_memory", {}).get(name, {})}
            for r in ok
        ]
        lines.append(_row(tool, f"timings[{name!r}]", samples))
    return lines


def _ratio_rows(results) -> list[str]:
    cs = [r for r in results.get(("curvskel", "warm"), []) if r["status"] == "ok"]
    o3 = [r for r in results.get(("open3d", "warm"), []) if r["status"] == "ok"]
    if not cs or not o3:
        return ["| (Open3D or curvskel did not run: no ratio) | — | — | — | — | — | — | — |"]
    cs_tot = [_total(r, TOTAL_STAGES["curvskel"]) for r in cs]
    comparisons = [
        (
            "normals: curvskel knn + compute_curvature vs Open3D estimate_normals",
            ("estimate_normals",),
        ),
        (
            "curvature: curvskel knn + compute_curvature vs Open3D estimate_covariances + eigvalsh",
            ("estimate_covariances", "eigvalsh -> curvature"),
        ),
        ("both: curvskel knn + compute_curvature vs Open3D all three", TOTAL_STAGES["open3d"]),
    ]
    lines = []
    for label, names in comparisons:
        o3_tot = [_total(r, names) for r in o3]
        c_med = statistics.median(t["seconds"] for t in cs_tot)
        o_med = statistics.median(t["seconds"] for t in o3_tot)
        # Same round
        paired = [c["seconds"] / o["seconds"] for c, o in zip(cs_tot, o3_tot, strict=False)]
        cpu = statistics.median(t["cpu_seconds"] for t in cs_tot) / statistics.median(
            t["cpu_seconds"] for t in o3_tot
        )
        mem = max(t["delta_peak_mb"] for t in cs_tot) / max(t["delta_peak_mb"] for t in o3_tot)
        busy = (
            f"{statistics.median(r['others_cores'] for r in cs):.2f} / "
            f"{statistics.median(r['others_cores'] for r in o3):.2f}"
        )
        lines.append(
            f"| {label} | {_fmt_s(c_med)} | {_fmt_s(o_med)} | {c_med / o_med:.2f} | "
            f"{min(paired):.2f}–{max(paired):.2f} | {cpu:.2f} | {mem:.2f} | {busy} |"
        )
    return lines


def _outcome_rows(results) -> list[str]:
    lines = []
    for key in (
        ("analyze_k30", "warm"),
        ("analyze_auto", "warm"),
        ("pcd_auto", "warm"),
        ("pcd_k30", "warm"),
    ):
        ok = [r for r in results.get(key, []) if r["status"] == "ok"]
        if not ok:
            continue
        m = ok[0]["meta"]
        nb = m["neighborhood"]
        scale = (
            f"k = {nb['value']:g}"
            if nb["method"] == "knn"
            else f"radius {nb['value'] * 1000:.2f} mm"
        )
        found = (
            "; ".join(
                f"{d['kind']} {d['depth'] * 1000:.2f} mm, {d['n_points']} pts"
                for d in m["deformations"]
            )
            or "none"
        )
        same = all(r["meta"]["n_deformations"] == m["n_deformations"] for r in ok)
        rejected = (
            ", ".join(f"{k}: {v}" for k, v in sorted(m.get("rejected", {}).items())) or "none"
        )
        lines.append(
            f"| {TOOL_LABELS[key]} | {m['n_valid']} | {scale}{' (automatic)' if nb['automatic'] else ''} | "
            f"{nb['median_size']:g} | {m['n_deformations']} | {found}{'' if same else ' (differs between runs!)'} "
            f"| {rejected} |"
        )
    return lines


def write_markdown(
    path: Path, *, info, command, started, finished, sizes_results, pcd_block, args, notes
) -> None:
    v = info["versions"]
    L = [
        "# curvskel benchmarks: curvature, normals and `analyze`",
        "",
        "Written by `benchmarks/speed/bench_analyze.py`; a later run overwrites this file. "
        "See `benchmarks/README.md` for what is measured and how to read it.",
        "",
        "## Run",
        "",
        f"- Command: `{command}`",
        f"- Started {started}, finished {finished} (UTC)",
        f"- Machine: {info['cpu']}, {info['cores']} cores ({info['usable_cores']} usable), "
        f"{info['ram_gib']:.1f} GiB RAM, Linux {info['kernel']}",
        f"- Python {info['python']}; curvskel {v['curvskel']}, numpy {v['numpy']}, scipy {v['scipy']}, "
        f"numba {v['numba']}, open3d {v['open3d']}, psutil {v['psutil']}",
        f"- Code measured: curvskel source fingerprint `{info['source_measured']}` (sha256 of "
        f"`curvskel/**/*.py`), "
        + (
            "a copy of the package taken at the start and imported by every process"
            if not args.no_snapshot
            else "the live source tree (--no-snapshot)"
        ),
        "- Environment: "
        + ", ".join(f"`{k}={val}`" for k, val in info["env"].items())
        + f"; numba threads {info.get('numba_threads', '?')} (layer {info.get('numba_threading_layer', '?')})",
        f"- Peak memory: {info.get('hwm_method', '?')}",
        f"- Repeats: {args.repeat}, each a fresh process; per-run limits {args.timeout:.0f} s and "
        f"{args.mem_limit_mb:.0f} MB; before each run up to {args.quiet_wait:g} s of waiting for other "
        f"load below {args.quiet_cores:g} cores",
        f"- Cloud: jittered-grid sheet, spacing {args.spacing * 1000:g} mm, jitter ±{JITTER:g} spacing, "
        f"noise σ = {args.noise * 1000:g} mm along z, one Gaussian dent {DENT_DEPTH * 1000:g} mm deep, "
        f"σ = {DENT_SIGMA * 1000:g} mm, at the centre; random point order; seed {args.seed}",
        f"- Accuracy: on {N_SUBSET} random points, against float64 numpy `eigh` of centred covariances "
        f"of scipy cKDTree k={K} neighbourhoods; normal angles up to sign",
        "",
        "Columns: *median s* and *min–max s* are wall-clock seconds over the repeats; *CPU s* is the "
        "median process CPU time (all threads; less sensitive to other load on the machine); "
        "*peak MB* is the highest resident set size of the process during the stage (interpreter, "
        "libraries and input included), *Δpeak MB* that peak minus the RSS just before the stage "
        "(the stage's own working memory), both the maximum over repeats. For the "
        f"`timings[...]` rows of `analyze` the memory is sampled from outside every {POLL_S * 1000:g} ms "
        "and attributed to stages by their times (Δ against the RSS before the call).",
        "",
    ]
    for n, (results, extra) in sizes_results.items():
        L += [
            f"## N = {n:,} points",
            "",
            f"Reference computed in {extra['reference_s']:.2f} s. Other processes kept "
            f"{extra['others_min']:.2f}–{extra['others_max']:.2f} cores busy (median "
            f"{extra['others_med']:.2f}) during these runs; 1-minute load average before them "
            f"{extra['load_min']:.2f}–{extra['load_max']:.2f}.",
            "",
            HEADER,
        ]
        for key in TOOL_LABELS:
            if key in results:
                L += _tool_rows(key, results[key])
        L += [
            "",
            "Ratio curvskel / Open3D in this run (time < 1: curvskel faster):",
            "",
            "| comparison | curvskel median s | Open3D median s | ratio of medians | "
            "ratio per repeat round | CPU-time ratio | Δpeak MB ratio | other load, cores (curvskel / Open3D runs) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        L += _ratio_rows(results)
        L += [
            "",
            "What `analyze` found:",
            "",
            "| call | valid points | neighbourhood | median neighbours | deformations | found | "
            "rejected candidates |",
            "|---|---:|---|---:|---:|---|---|",
        ]
        L += _outcome_rows(results)
        L += [""]
    L += ["## Real organized frame", ""]
    if pcd_block is None:
        L += ["Not run (see notes).", ""]
    else:
        results, extra = pcd_block
        L += [
            f"`{extra['path']}`: {extra['shape'][0]}×{extra['shape'][1]} organized, "
            f"{extra['n_valid']:,} valid points. Warm-up on a {extra['crop']} pixel crop of the same frame. "
            f"Other processes kept {extra['others']} cores busy during these runs.",
            "",
            HEADER,
        ]
        for key in (("pcd_auto", "warm"), ("pcd_k30", "warm")):
            if key in results:
                L += _tool_rows(key, results[key])
        L += [
            "",
            "| call | valid points | neighbourhood | median neighbours | deformations | found | "
            "rejected candidates |",
            "|---|---:|---|---:|---:|---|---|",
        ]
        L += _outcome_rows(results)
        L += [""]
    L += ["## Notes", ""]
    L += [f"- {n}" for n in notes] if notes else ["- none"]
    L += [""]
    path.write_text("\n".join(L))


# -- driver ----------------------------------------------------------------------------------


def _run_plan(
    plan, repeat, *, out_dir, cache_root, args, label, inputs, snapshot: Path | None
) -> tuple[dict, list, list]:
    """Interleave the repeats of every (task, mode); stop a task after a failure."""
    results: dict = {key: [] for key in plan}
    failed: set = set()
    notes: list[str] = []
    loads: list[float] = []
    quiet_waits: list[float] = []
    give_ups = 0
    for r in range(repeat):
        for key in plan:
            if key in failed:
                continue
            task, mode = key
            cache = cache_root / (f"cold_{label}_{task}_{r}" if mode == "cold" else "warm")
            if mode == "cold":
                shutil.rmtree(cache, ignore_errors=True)
            input_path, warmup = inputs(task)
            tag = f"{label}_{task}_{mode}_{r}"
            if args.quiet_wait > 0 and give_ups < QUIET_GIVE_UPS:
                waited, _ = wait_for_quiet(args.quiet_cores, args.quiet_wait)
                quiet_waits.append(waited)
                give_ups = give_ups + 1 if waited >= args.quiet_wait else 0
            print(
                f"[{label}] repeat {r + 1}/{repeat}: {task} ({mode}) ...",
                file=sys.stderr,
                flush=True,
            )
            res = run_child(
                task,
                input_path=input_path,
                out_dir=out_dir,
                tag=tag,
                warmup=warmup if mode == "warm" else None,
                cache_dir=cache,
                timeout=args.timeout,
                mem_limit_mb=args.mem_limit_mb,
                pythonpath=snapshot,
            )
            if (
                res["status"] == "ok"
                and snapshot is not None
                and not str(res.get("curvskel_file", "")).startswith(str(snapshot))
            ):
                notes.append(
                    f"{tag} imported curvskel from {res.get('curvskel_file')}, not the snapshot"
                )
            loads.append(res["load_before"])
            print(
                f"    {res['status']}, {res['wall_process_s']:.1f} s in the process, "
                f"polled RSS {res['rss_polled_mb']:.0f} MB, other load {res['others_cores']:.2f} cores",
                file=sys.stderr,
                flush=True,
            )
            results[key].append(res)
            if res["status"] != "ok":
                failed.add(key)
                notes.append(
                    f"{TOOL_LABELS[key]} at {label}: {res['status']} (repeat {r + 1}, "
                    f"after {res['wall_process_s']:.0f} s, RSS seen {res['rss_polled_mb']:.0f} MB); "
                    "its later repeats were skipped"
                )
    if quiet_waits:
        notes.append(
            f"runs at {label}: waited {sum(quiet_waits):.0f} s in all for other load below "
            f"{args.quiet_cores:g} cores before the {len(quiet_waits)} runs "
            f"({sum(w >= args.quiet_wait for w in quiet_waits)} gave up after {args.quiet_wait:g} s"
            + (
                f"; after {QUIET_GIVE_UPS} in a row the load was taken as lasting and the "
                "remaining runs did not wait"
                if give_ups >= QUIET_GIVE_UPS
                else ""
            )
            + ")"
        )
    return results, notes, loads


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=HERE / "bench_analyze.md")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=NOISE, help="noise σ along z, metres")
    ap.add_argument("--spacing", type=float, default=SPACING, help="grid spacing, metres")
    ap.add_argument("--pcd", type=Path, default=DEFAULT_PCD, help="organized frame to analyse")
    ap.add_argument(
        "--timeout", type=float, default=300.0, help="seconds per process before it is killed"
    )
    ap.add_argument(
        "--mem-limit-mb",
        type=float,
        default=16_000.0,
        help="RSS at which a process is killed (protects a shared machine)",
    )
    ap.add_argument(
        "--quiet-cores",
        type=float,
        default=0.5,
        help="before each run, wait until other processes use fewer cores than this ...",
    )
    ap.add_argument(
        "--quiet-wait",
        type=float,
        default=15.0,
        help="... for at most this many seconds (0: never wait)",
    )
    ap.add_argument("--json", type=Path, help="also dump every raw measurement here")
    ap.add_argument("--keep-tmp", action="store_true", help="keep the temporary directory")
    ap.add_argument(
        "--no-snapshot",
        action="store_true",
        help="measure the live source tree instead of a copy taken at the start",
    )
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1; got {args.repeat}")

    command = shlex.join(
        [
            "python",
            os.path.relpath(sys.argv[0]) if argv is None else "bench_analyze.py",
            *(sys.argv[1:] if argv is None else argv),
        ]
    )
    started = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
    info = machine_info()
    have_o3d = info["versions"]["open3d"] != "not installed"
    tmp = Path(tempfile.mkdtemp(prefix="curvskel-bench-"))
    live = package_dir()
    info["source_live_start"] = source_fingerprint(live)
    snapshot = None if args.no_snapshot else snapshot_source(tmp / "src")
    info["source_measured"] = source_fingerprint(snapshot / "curvskel" if snapshot else live)
    import curvskel  # fail here, once, if the copied tree does not import (caught mid-edit)

    if snapshot is not None and not curvskel.__file__.startswith(str(snapshot)):
        raise SystemExit(f"the snapshot is not the curvskel imported ({curvskel.__file__})")
    notes: list[str] = []
    if not have_o3d:
        notes.append(
            "open3d is not installed for this Python: only the numpy/scipy reference is compared"
        )
    raw: dict = {"info": info, "sizes": {}}
    try:
        warm = tmp / "warmup.npz"
        np.savez(
            warm,
            points=make_sheet(
                N_WARMUP, seed=args.seed + 12345, spacing=args.spacing, noise=args.noise
            ),
        )
        plan = (
            [("curvskel", "warm")]
            + ([("open3d", "warm")] if have_o3d else [])
            + [
                ("curvskel", "cold"),
                ("analyze_k30", "warm"),
                ("analyze_k30", "cold"),
                ("analyze_auto", "warm"),
            ]
        )
        sizes_results = {}
        for n in args.sizes:
            pts = make_sheet(n, seed=args.seed, spacing=args.spacing, noise=args.noise)
            subset = np.sort(
                np.random.default_rng(args.seed + 1).choice(n, min(N_SUBSET, n), replace=False)
            )
            cloud = tmp / f"cloud_{n}.npz"
            np.savez(cloud, points=pts, subset=subset)
            t = time.perf_counter()
            ref_c, ref_n = reference(pts, subset)
            ref_s = time.perf_counter() - t
            del pts
            results, run_notes, loads = _run_plan(
                plan,
                args.repeat,
                out_dir=tmp,
                cache_root=tmp,
                args=args,
                label=str(n),
                inputs=lambda task, cloud=cloud: (cloud, warm),
                snapshot=snapshot,
            )
            for runs in results.values():
                for r in runs:
                    if r["status"] == "ok" and r.get("arrays"):
                        r["accuracy"] = accuracy(Path(r["arrays"]), ref_c, ref_n)
            notes += run_notes
            others = [r["others_cores"] for runs in results.values() for r in runs]
            sizes_results[n] = (
                results,
                {
                    "reference_s": ref_s,
                    "load_min": min(loads),
                    "load_max": max(loads),
                    "others_min": min(others),
                    "others_max": max(others),
                    "others_med": statistics.median(others),
                },
            )
            raw["sizes"][n] = {f"{t}/{m}": v for (t, m), v in results.items()}

        pcd_block = None
        if not args.pcd.exists():
            notes.append(f"organized frame not found at {args.pcd}: row skipped")
        else:
            try:
                from curvskel.io import read_cloud

                frame = read_cloud(args.pcd)
            except (
                Exception
            ) as exc:  # the reader is being written by someone else: report, don't crash
                notes.append(
                    f"`curvskel.io.read_cloud` could not read {args.pcd.name} "
                    f"({type(exc).__name__}: {exc}): row skipped"
                )
            else:
                crop = frame.grid[PCD_WARMUP_CROP]
                pcd_warm = tmp / "pcd_warmup.npz"
                np.savez(pcd_warm, grid=crop)
                pcd_plan = [("pcd_auto", "warm"), ("pcd_k30", "warm")]
                results, run_notes, _ = _run_plan(
                    pcd_plan,
                    args.repeat,
                    out_dir=tmp,
                    cache_root=tmp,
                    args=args,
                    label="pcd",
                    inputs=lambda task: (args.pcd, pcd_warm),
                    snapshot=snapshot,
                )
                notes += run_notes
                others = [r["others_cores"] for runs in results.values() for r in runs]
                pcd_block = (
                    results,
                    {
                        "path": os.path.relpath(args.pcd, HERE.parents[1]),
                        "shape": frame.shape,
                        "others": f"{min(others):.2f}–{max(others):.2f}",
                        "n_valid": frame.n_valid,
                        "crop": f"{crop.shape[0]}×{crop.shape[1]}",
                    },
                )
                raw["pcd"] = {f"{t}/{m}": v for (t, m), v in results.items()}

        # Thread and memory-method facts come from the children, where the libraries ran.
        for results, _ in sizes_results.values():
            for r in results.get(("curvskel", "warm"), []):
                if r["status"] == "ok":
                    info["numba_threads"] = r.get("numba_threads")
                    info["numba_threading_layer"] = r.get("numba_threading_layer")
                    info["hwm_method"] = (
                        "Linux VmHWM, reset per stage via /proc/self/clear_refs (exact)"
                        if r.get("hwm_exact")
                        else "psutil RSS sampling every 2 ms"
                    )
        finished = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
        info["source_live_end"] = source_fingerprint(live)
        if info["source_live_end"] != info["source_live_start"]:
            notes.append(
                f"the live `src/curvskel` changed while the benchmark ran (fingerprint "
                f"`{info['source_live_start']}` → `{info['source_live_end']}`): "
                + (
                    "every row measured the copy taken at the start"
                    if snapshot
                    else "rows measured early and late may be of different code (run without --no-snapshot)"
                )
            )
        write_markdown(
            args.out,
            info=info,
            command=command,
            started=started,
            finished=finished,
            sizes_results=sizes_results,
            pcd_block=pcd_block,
            args=args,
            notes=notes,
        )
        if args.json:
            args.json.write_text(json.dumps(raw, indent=1, default=str))
        print(f"wrote {args.out}", file=sys.stderr)
    finally:
        if args.keep_tmp:
            print(f"kept {tmp}", file=sys.stderr)
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
