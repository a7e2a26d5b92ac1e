"""Peak memory and time of ``curvskel.analyze`` at 1 M points: this tree against a git revision.

Run by hand (this is not a pytest test), one measurement at a time::

    python benchmarks/speed/bench_memory.py --before fa8aa3b [--rounds 3] [--n 1000000] \\
        [--out benchmarks/speed/bench_memory.md]

Both source trees are frozen first (``git archive`` of ``--before``, a copy
of this tree's ``src/curvskel``). Each measurement is one fresh interpreter
of ``benchmarks/speed/_run_one.py`` (``analyze_k30``: ``analyze(points, k=30)``,
``analyze_auto``: ``analyze(points)``) on ``bench_analyze.make_sheet(n, seed=0)``
after a warm-up call on the benchmark's small sheet, exactly as
``bench_analyze.py`` measures it: Δpeak is Linux's ``VmHWM`` (reset through
``/proc/self/clear_refs``) minus the RSS just before the call. Each round
runs every (task, tree) once, the two trees in alternating order (ABBA), so
that slow drifts of a shared machine hit both alike; the 1-minute load
average and the other processes' CPU are recorded with every run.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import io
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_analyze import N_WARMUP, machine_info, make_sheet, run_child, source_fingerprint  # noqa: E402

TASKS = {
    "analyze_k30": "analyze(points, k=30)",
    "analyze_auto": "analyze(points) (automatic radius)",
}


def freeze_revision(rev: str, dest: Path) -> Path:
    """``src/curvskel`` of git revision ``rev`` under ``dest``; returns the directory to put on the path."""
    blob = subprocess.run(
        ["git", "archive", "--format=tar", rev, "src/curvskel"],
        cwd=HERE.parents[1],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        tar.extractall(dest, filter="data")
    return dest / "src"


def freeze_tree(dest: Path) -> Path:
    shutil.copytree(
        HERE.parents[1] / "src" / "curvskel",
        dest / "src" / "curvskel",
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    return dest / "src"


def _call(res: dict) -> dict | None:
    return next((s for s in res.get("stages", []) if s["stage"] == "analyze"), None)


def _outcome(res: dict) -> str:
    meta = res.get("meta") or {}
    defs = meta.get("deformations") or []
    return f"{len(defs)}: " + ", ".join(
        f"{d['kind']} {1e3 * d['depth']:.3f} mm, {d['n_points']} points" for d in defs
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="git revision measured against this tree")
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--out", type=Path, default=HERE / "bench_memory.md")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--mem-limit-mb", type=float, default=8_000.0)
    args = ap.parse_args(argv)
    started = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
    rev = subprocess.run(
        ["git", "rev-parse", "--short", args.before],
        cwd=HERE.parents[1],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"],
        cwd=HERE.parents[1],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    tmp = Path(tempfile.mkdtemp(prefix="curvskel-mem-"))
    try:
        trees = {
            "before": freeze_revision(args.before, tmp / "before"),
            "after": freeze_tree(tmp / "after"),
        }
        labels = {
            "before": f"before ({rev})",
            "after": f"after ({head}"
            + (
                ", uncommitted changes"
                if subprocess.run(
                    ["git", "diff", "--quiet", "HEAD", "--", "src"], cwd=HERE.parents[1]
                ).returncode
                else ""
            )
            + ")",
        }
        cloud, warm = tmp / "cloud.npz", tmp / "warm.npz"
        pts = make_sheet(args.n, seed=0)
        np.savez(cloud, points=pts, subset=np.arange(0, args.n, max(1, args.n // 2000)))
        np.savez(warm, points=make_sheet(N_WARMUP, seed=12345))
        del pts
        runs: dict = {(t, k): [] for t in args.tasks for k in trees}
        for r in range(args.rounds):
            order = list(trees) if r % 2 == 0 else list(trees)[::-1]
            for task in args.tasks:
                for which in order:
                    print(
                        f"round {r + 1}/{args.rounds}: {task} {which} ...",
                        file=sys.stderr,
                        flush=True,
                    )
                    res = run_child(
                        task,
                        input_path=cloud,
                        out_dir=tmp,
                        tag=f"{task}_{which}_{r}",
                        warmup=warm,
                        cache_dir=tmp / f"numba_{which}",
                        timeout=args.timeout,
                        mem_limit_mb=args.mem_limit_mb,
                        pythonpath=trees[which],
                    )
                    if res["status"] != "ok":
                        raise SystemExit(
                            f"{task} {which}: {res['status']}\n{res.get('stderr_tail', '')}"
                        )
                    if not res["curvskel_file"].startswith(str(trees[which])):
                        raise SystemExit(
                            f"{task} {which} imported {res['curvskel_file']}, not its tree"
                        )
                    call = _call(res)
                    print(
                        f"    {call['seconds']:.2f} s, CPU {call['cpu_seconds']:.2f} s, "
                        f"Δpeak {call['delta_peak_mb']:.0f} MB, load {res['load_before']:.2f}",
                        file=sys.stderr,
                        flush=True,
                    )
                    runs[(task, which)].append(res)
        info = machine_info()
        info["fingerprints"] = {k: source_fingerprint(v / "curvskel") for k, v in trees.items()}
        finished = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
        write(args, runs, trees, labels, info, started, finished)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _ratio(after, before, key) -> str:
    """Ratio of the medians after / before, and the range of the per-round ratios."""
    med = statistics.median(x[key] for x in after) / statistics.median(x[key] for x in before)
    per = [x[key] / y[key] for x, y in zip(after, before, strict=True)]
    return f"{med:.2f} ({min(per):.2f}–{max(per):.2f})"


def write(args, runs, trees, labels, info, started, finished) -> None:
    loads = [res["load_before"] for rs in runs.values() for res in rs]
    others = [res["others_cores"] for rs in runs.values() for res in rs]
    cmd = "python benchmarks/speed/bench_memory.py " + " ".join(sys.argv[1:])
    L = [
        "# Memory of `analyze` at 1 M points: before and after",
        "",
        f"- Command: `{cmd}`",
        f"- Run: {started} – {finished} UTC",
        f"- Machine: {info['cpu']}, {info['cores']} cores, {info['ram_gib']:.1f} GiB RAM, Linux "
        f"{info['kernel']}, Python {info['python']}, numpy {info['versions']['numpy']}, "
        f"scipy {info['versions']['scipy']}, numba {info['versions']['numba']}",
        f"- Trees: {labels['before']} `{info['fingerprints']['before']}`, {labels['after']} "
        f"`{info['fingerprints']['after']}` (source fingerprints)",
        f"- Cloud: `bench_analyze.make_sheet({args.n}, seed=0)`; warm-up call on "
        f"`make_sheet({N_WARMUP}, seed=12345)` in the same process first",
        "- Δpeak: Linux VmHWM reset via /proc/self/clear_refs, minus the RSS just before the call "
        "(as `bench_analyze.py`); each run a fresh process",
        f"- {args.rounds} rounds, each running both trees per call in alternating order (ABBA); "
        f"1-minute load average before the runs {min(loads):.2f}–{max(loads):.2f}, other processes "
        f"{min(others):.2f}–{max(others):.2f} cores (median {statistics.median(others):.2f})",
        "",
        "| call | tree | Δpeak MB, max (min–max) | wall s, median (min–max) | CPU s, median | "
        "deformations found |",
        "|---|---|---:|---:|---:|---|",
    ]
    for task in args.tasks:
        for which in trees:
            rs = runs[(task, which)]
            calls = [_call(r) for r in rs]
            d = [c["delta_peak_mb"] for c in calls]
            w = [c["seconds"] for c in calls]
            cpu = [c["cpu_seconds"] for c in calls]
            outs = sorted({_outcome(r) for r in rs})
            L.append(
                f"| `{TASKS[task]}` | {labels[which]} | **{max(d):.0f}** ({min(d):.0f}–{max(d):.0f}) | "
                f"{statistics.median(w):.2f} ({min(w):.2f}–{max(w):.2f}) | {statistics.median(cpu):.2f} | "
                f"{'; '.join(outs)} |"
            )
    L += [
        "",
        "| call | Δpeak after / before (max) | wall after / before, ratio of medians "
        "(per round) | CPU after / before, ratio of medians (per round) |",
        "|---|---:|---:|---:|",
    ]
    for task in args.tasks:
        b = [_call(r) for r in runs[(task, "before")]]
        a = [_call(r) for r in runs[(task, "after")]]

        L.append(
            f"| `{TASKS[task]}` | {max(x['delta_peak_mb'] for x in a) / max(x['delta_peak_mb'] for x in b):.2f} "
            f"| {_ratio(a, b, 'seconds')} | {_ratio(a, b, 'cpu_seconds')} |"
        )
    L += [
        "",
        "Per-stage peak (parent's RSS samples every 10 ms, attributed by `Analysis.timings`; "
        "Δ against the RSS before the call; the maximum over the rounds):",
        "",
        "| call | tree | "
        + " | ".join(
            [
                "neighborhoods",
                "curvature",
                "threshold",
                "scales",
                "adjacency",
                "regions",
                "skeleton_and_describe",
            ]
        )
        + " |",
        "|---|---|" + "---:|" * 7,
    ]
    for task in args.tasks:
        for which in trees:
            cells = []
            for stage in (
                "neighborhoods",
                "curvature",
                "threshold",
                "scales",
                "adjacency",
                "regions",
                "skeleton_and_describe",
            ):
                v = [
                    r["timings_memory"][stage]["delta_peak_mb"]
                    for r in runs[(task, which)]
                    if stage in r.get("timings_memory", {})
                ]
                cells.append(f"{max(v):.0f}" if v else "—")
            L.append(f"| `{TASKS[task]}` | {labels[which]} | " + " | ".join(cells) + " |")
    L += [""]
    args.out.write_text("\n".join(L))


if __name__ == "__main__":
    sys.exit(main())
