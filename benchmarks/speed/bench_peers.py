"""curvskel against every peer installed here, side by side: normals + curvature, k = 30 (run by hand).

    python benchmarks/speed/bench_peers.py [--sizes 100000 1000000] [--repeat 3] [--out benchmarks/speed/bench_peers.md]

The seeded sheet of ``bench_analyze.py`` (random point order), k = 30 with the
point itself counted, each (tool, repeat) in a fresh process, repeats
interleaved. Timed from coordinates to curvature and normals:

* curvskel: ``neighbors_knn`` + ``compute_curvature`` (float64);
* pgeof (nanoflann + Eigen, float32 only): ``knn_search`` + ``compute_features``.
  Its ``curvature`` is another quantity, √λ_min / (Σ√λ + 1e-3) (square-rooted
  eigenvalues, and 1e-3 added in the cloud's units), so its accuracy is taken
  against that formula evaluated on the float64 reference eigenvalues;
* Open3D: ``estimate_normals`` + ``estimate_covariances`` + ``eigvalsh`` of the
  covariances (it returns no curvature);
* PCL (Debian's ``pcl-tools``, where installed): ``pcl_normal_estimation -k 30``,
  ``NormalEstimation`` with its kd-tree, one thread, on the points as float32
  (PCL's ``PointXYZ``); its time is the one it prints for the computation, the
  PCD files it reads and writes not included.

Tools missing here are reported as such. Accuracy: max |Δcurvature| and max normal angle on 2 000 points against
the float64 numpy reference of ``bench_analyze.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_analyze import accuracy, machine_info, make_sheet  # noqa: E402

K = 30
TOOLS = ("curvskel", "pgeof", "open3d", "pcl")
PCL_TOOL = "pcl_normal_estimation"


def reference(points, subset):
    """Float64 numpy reference of ``points[subset]``: surface variation, pgeof's curvature, normals."""
    from scipy.spatial import cKDTree

    _, nn = cKDTree(points).query(points[subset], k=K)
    hoods = points[nn] - points[nn].mean(axis=1, keepdims=True)
    w, v = np.linalg.eigh(np.einsum("mki,mkj->mij", hoods, hoods) / K)
    root = np.sqrt(np.maximum(w, 0.0))
    return w[:, 0] / w.sum(axis=1), root[:, 0] / (root.sum(axis=1) + 1e-3), v[:, :, 0]


def _run_tool(tool: str, pts: np.ndarray):
    if tool == "curvskel":
        from curvskel import compute_curvature, neighbors_knn

        compute_curvature(pts[:20_000], neighbors_knn(pts[:20_000], K))  # load the compiled code
        t = time.perf_counter()
        field = compute_curvature(pts, neighbors_knn(pts, K))
        return time.perf_counter() - t, field.curvature, field.normals
    if tool == "pgeof":
        import pgeof

        xyz = np.ascontiguousarray(pts, dtype=np.float32)
        t = time.perf_counter()
        nn, _ = pgeof.knn_search(xyz, xyz, K)
        ptr = np.arange(0, nn.size + 1, K, dtype=np.uint32)
        feats = pgeof.compute_features(xyz, nn.reshape(-1).astype(np.uint32), ptr, k_min=3)
        secs = time.perf_counter() - t
        return secs, feats[:, 10].astype(np.float64), feats[:, 4:7].astype(np.float64)
    if tool == "open3d":
        import open3d as o3d

        t = time.perf_counter()
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        param = o3d.geometry.KDTreeSearchParamKNN(K)
        pc.estimate_normals(param)
        pc.estimate_covariances(param)
        lam = np.linalg.eigvalsh(np.asarray(pc.covariances))
        curv = lam[:, 0] / lam.sum(axis=1)
        secs = time.perf_counter() - t
        return secs, curv, np.asarray(pc.normals)
    if tool == "pcl":
        return _run_pcl(pts)
    raise ValueError(tool)


def _run_pcl(pts: np.ndarray):
    """``pcl_normal_estimation`` on a binary PCD of ``pts``: (seconds it reports, curvature, normals)."""
    import re
    import tempfile

    from curvskel.io import read_cloud

    xyz = np.ascontiguousarray(pts, dtype=np.float32)
    n = len(xyz)
    header = (
        f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\n"
        f"HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.pcd", Path(tmp) / "out.pcd"
        src.write_bytes(header.encode() + xyz.tobytes())
        done = subprocess.run(
            [PCL_TOOL, str(src), str(dst), "-k", str(K)],
            capture_output=True,
            text=True,
            timeout=900,
        )
        found = re.search(r"Computed normals in ([0-9.eE+-]+) ms", done.stdout + done.stderr)
        if done.returncode != 0 or found is None:
            raise RuntimeError(f"{PCL_TOOL} failed: {(done.stdout + done.stderr).strip()[-200:]}")
        out = read_cloud(dst)
    normals = np.column_stack([out.fields[f"normal_{a}"] for a in "xyz"]).astype(np.float64)
    return float(found.group(1)) / 1e3, out.fields["curvature"].astype(np.float64), normals


def _version(tool: str):
    """Installed version of ``tool``, or None."""
    if tool == "pcl":
        import shutil

        if shutil.which(PCL_TOOL) is None:
            return None
        dpkg = subprocess.run(
            ["dpkg-query", "-W", "-f=${Version}", "pcl-tools"], capture_output=True, text=True
        )
        return dpkg.stdout.strip() if dpkg.returncode == 0 and dpkg.stdout.strip() else "installed"
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            f"import {tool}; from importlib.metadata import version; print(version({tool!r}))",
        ],
        capture_output=True,
        text=True,
    )
    return probe.stdout.strip() if probe.returncode == 0 else None


def child(tool: str, n: int, out: Path) -> None:
    pts = make_sheet(n, seed=0)
    secs, curv, normals = _run_tool(tool, pts)
    subset = np.random.default_rng(1).choice(n, 2000, replace=False)
    np.savez(out, curvature=curv[subset], normals=normals[subset])
    print(json.dumps({"s": secs}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).with_name("bench_peers.md")))
    ap.add_argument("--child", nargs=3, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child[0], int(args.child[1]), Path(args.child[2]))
        return
    import tempfile

    start = datetime.now(timezone.utc)
    load_before = os.getloadavg()[0]
    results: dict = {}
    versions = {}
    for tool in TOOLS:
        versions[tool] = _version(tool)
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            pts = make_sheet(n, seed=0)
            subset = np.random.default_rng(1).choice(n, 2000, replace=False)
            ref_c, ref_pgeof, ref_n = reference(pts, subset)
            for r in range(args.repeat):
                for tool in TOOLS:
                    if versions[tool] is None:
                        continue
                    path = Path(tmp) / f"{tool}_{n}_{r}.npz"
                    done = subprocess.run(
                        [sys.executable, __file__, "--child", tool, str(n), str(path)],
                        capture_output=True,
                        text=True,
                        timeout=600,
                    )
                    entry = results.setdefault((n, tool), {"s": [], "acc": None, "error": None})
                    if done.returncode != 0:
                        entry["error"] = (done.stderr.strip().splitlines() or ["failed"])[-1]
                        continue
                    entry["s"].append(json.loads(done.stdout.strip().splitlines()[-1])["s"])
                    entry["acc"] = accuracy(path, ref_pgeof if tool == "pgeof" else ref_c, ref_n)
                    print(n, tool, entry["s"][-1], entry["acc"], flush=True)
    info = machine_info()
    load_after = os.getloadavg()[0]
    lines = [
        "# curvskel and its peers: normals + curvature, k = 30",
        "",
        f"Written by `benchmarks/speed/bench_peers.py --sizes {' '.join(map(str, args.sizes))} --repeat {args.repeat}`, "
        f"started {start:%Y-%m-%d %H:%M} UTC. Machine: {info['cpu']}, {info['usable_cores']} usable cores, "
        f"{info['ram_gib']:.1f} GiB RAM, Python {info['python']}. Versions: "
        + ", ".join(f"{t} {v or 'not installed'}" for t, v in versions.items())
        + ". "
        f"1-minute load average {load_before:.2f} before the runs, {load_after:.2f} after (the machine is "
        "shared with other jobs: compare the ratios, measured in the same rounds).",
        "",
        "Each cell: one fresh process per (tool, repeat), repeats interleaved; wall seconds from coordinates "
        "to curvature and normals, median and min–max. Accuracy on 2 000 points against the float64 numpy "
        "reference (cKDTree k = 30, `eigh` of the centred covariance); for pgeof against its own curvature "
        "formula √λ0 / (Σ√λ + 1e-3) on the reference eigenvalues (it is not the surface variation λ0 / Σλ). "
        "PCL: `pcl_normal_estimation -k 30` (NormalEstimation, one thread, float32 points), the computing "
        "time it prints (its PCD reading and writing excluded).",
        "",
        "| N | tool | median s | min–max s | ratio to curvskel | max \\|Δcurvature\\| | max normal angle (°) |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for n in args.sizes:
        base = results.get((n, "curvskel"), {}).get("s")
        for tool in TOOLS:
            e = results.get((n, tool))
            if e is None:
                lines.append(f"| {n:,} | {tool} | not installed | | | | |")
                continue
            if not e["s"]:
                lines.append(f"| {n:,} | {tool} | failed: {e['error']} | | | | |")
                continue
            med = float(np.median(e["s"]))
            ratio = med / float(np.median(base)) if base else float("nan")
            lines.append(
                f"| {n:,} | {tool} | {med:.3f} | {min(e['s']):.3f}–{max(e['s']):.3f} | {ratio:.2f} | "
                f"{e['acc']['max_dcurv']:.1e} | {e['acc']['max_angle_deg']:.1e} |"
            )
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
