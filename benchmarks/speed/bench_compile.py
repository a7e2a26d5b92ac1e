"""The first run's compilation: cold (empty numba cache) against warm, path by path (run by hand).

    python benchmarks/speed/bench_compile.py [--cold 2] [--warm 2] [--out benchmarks/speed/bench_compile.md] [--only cloud,frame]
        [--base ../main/src] [--costs src/curvskel/_kernels/_costs.py]

Empty-cache protocol: every cold run is a new process with ``NUMBA_CACHE_DIR``
set to a new, empty folder (nothing of curvskel compiled), every warm run a
new process on the folder its cold run filled. The paths a first run takes:

- ``cloud``: ``analyze()`` of an unstructured 10 201-point sheet (``dented_sheet``,
  0.2 x 0.2 m at 2 mm, one dent);
- ``frame``: ``analyze(window="auto")`` of an organized 320 x 240 camera frame
  (a sphere pressing a sheet, mid-press);
- ``organized``: ``analyze()`` of that frame (radius neighbourhoods on the pixel grid);
- ``sequence``: ``analyze_sequence(reference="first")`` of 6 such frames;
- ``paper``: ``analyze(method="paper")`` of the sheet;
- ``cli-cloud``, ``cli-frame``: the whole ``curvskel analyze FILE --out DIR --quiet``
  command (interpreter start, imports, reading, analysis, result files) on the sheet
  (``.npy``) and on the frame (``--window auto``): the issue's targets.

Each API path's child process times its call and records numba's compilations
(:mod:`curvskel._kernels.compiling`: the outermost ``numba:compile`` events,
kernel by kernel, with their signatures) and what the analysis recorded
(``timings_s`` total, ``compile_s``). The ratio cold / warm is taken in the
same run: ``--cold`` times, alternating, a cold run then ``--warm`` warm runs
on its cache (so a load that comes and goes on a shared machine falls on both),
medians over all of them. ``--base`` interleaves the same runs of another tree
(``cold / warm`` of both in one run); ``--kernels-only`` interleaves this tree with
``CURVSKEL_PEERS=0`` (no numpy peer stands in for a kernel numba has not cached:
:mod:`curvskel._kernels._first_run`). After a cold run in which a peer stood in,
the background warm-up it started is waited for (its lock) before the warm runs,
and its own seconds are reported apart. ``--costs`` (with ``--kernels-only``) writes the per-kernel
compile CPU seconds of each API path (medians over the kernels-only cold runs) as
``curvskel._kernels._costs.PATHS``: the reference table of the first-run
notice's estimate (:mod:`curvskel._kernels._compile_estimate`).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

PATHS = ("cloud", "frame", "organized", "sequence", "paper", "cli-cloud", "cli-frame")

#: One API path in a new process: prints a JSON record.
_CHILD = """\
import json, sys, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
import numpy as np
import curvskel
from curvskel._kernels import compiling
t_import = time.perf_counter() - t0
path, data = sys.argv[1], sys.argv[2]
arr = np.load(data)
t = time.perf_counter()
if path == "cloud":
    r = curvskel.analyze(arr, up=(0, 0, 1))
elif path == "paper":
    r = curvskel.analyze(arr, up=(0, 0, 1), method="paper")
elif path == "frame":
    r = curvskel.analyze(arr, window="auto")
elif path == "organized":
    r = curvskel.analyze(arr)
elif path == "sequence":
    from curvskel.sequence import analyze_sequence
    r = analyze_sequence(list(arr), reference="first", keep_analyses=True)
wall = time.perf_counter() - t
rec = r.to_dict() if path != "sequence" else {}
if path == "sequence":
    rec = {"timings_s": {"total": sum(a.timings.get("total", 0.0) for a in r.analyses)}, "compile_s": r.compile_s}
print(json.dumps({"wall": wall, "import": t_import, "compiled": compiling.compiled(),
                  "total_s": rec.get("timings_s", {}).get("total"), "compile_s": rec.get("compile_s")}))
"""


def _env(cache: Path, src: Path, extra: dict | None = None) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(src), **(extra or {}))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _wait_background(cache: Path) -> dict | None:
    """Wait for the background warm-up a cold run started (``curvskel._kernels._first_run``: its
    lock in the cache folder); its record (seconds, CPU seconds), or None when none ran."""
    import fcntl

    locks = list(cache.rglob("curvskel-background-warmup.lock"))
    for lock in locks:
        with open(lock, "a+b") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    for rec in cache.rglob("curvskel-background-warmup.json"):
        return json.loads(rec.read_text())
    return None


def _child(path: str, data: Path, cache: Path, src: Path, extra: dict | None = None) -> dict:
    t, c = time.perf_counter(), _children_cpu()
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, path, str(data)],
        env=_env(cache, src, extra),
        capture_output=True,
        text=True,
    )
    if out.returncode:
        raise SystemExit(f"{path}: the child failed:\n{out.stderr}")
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    rec["process"], rec["cpu"] = time.perf_counter() - t, _children_cpu() - c
    return rec


def _command(args, cache: Path, src: Path, out_dir: Path, extra: dict | None = None) -> dict:
    shutil.rmtree(out_dir, ignore_errors=True)
    cmd = [
        sys.executable,
        "-c",
        "import sys; from curvskel.cli import console; sys.exit(console())",
        "analyze",
        *args,
        "--out",
        str(out_dir),
        "--quiet",
    ]
    t, c = time.perf_counter(), _children_cpu()
    subprocess.run(cmd, env=_env(cache, src, extra), check=True, capture_output=True)
    rec = {"process": time.perf_counter() - t, "cpu": _children_cpu() - c}
    doc = json.loads((out_dir / "analysis.json").read_text())
    rec["compile_s"], rec["total_s"] = doc.get("compile_s"), doc["timings_s"].get("total")
    return rec


def make_data(folder: Path) -> dict:
    """The sheet, one frame and a 6-frame sequence as ``.npy`` (simulated, seeded)."""
    import numpy as np

    from curvskel.simulate import Camera, Sphere, Trajectory, dented_sheet, simulate_sequence

    sheet = dented_sheet(size=(0.2, 0.2), spacing=0.002, rng=1).cloud.points
    traj = Trajectory(n_frames=6, approach=1, press=2, hold=2, release=1, max_depth=0.008)
    sim = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=320, height=240, fx=285.0, depth_noise=1.5e-3),
        rng=0,
    )
    frames = np.stack([f.cloud.points.reshape(240, 320, 3) for f in sim.frames])
    files = {
        "sheet": folder / "sheet.npy",
        "frame": folder / "frame.npy",
        "frames": folder / "frames.npy",
    }
    np.save(files["sheet"], sheet)
    np.save(files["frame"], frames[3])
    np.save(files["frames"], frames)
    return files


def _by_kernel(compiled) -> list[tuple[str, float, int]]:
    seconds, cpu, sigs = defaultdict(float), defaultdict(float), defaultdict(set)
    for name, args, s, c in compiled:
        seconds[name] += s
        cpu[name] += c
        sigs[name].add(args)
    return sorted(((n, seconds[n], cpu[n], len(sigs[n])) for n in seconds), key=lambda x: -x[1])


def _cpu_by_kernel(compiled) -> dict[str, float]:
    cpu = defaultdict(float)
    for name, _args, _s, c in compiled:
        cpu[name] += c
    return dict(cpu)


def write_costs(costs: dict, path: Path, note: str) -> None:
    """The reference table of the first-run notice's estimate, as a Python module."""
    out = [
        '"""Reference compile CPU seconds per kernel and path (written by ``benchmarks/speed/bench_compile.py',
        f'--costs``; {note})."""',
        "",
        "#: path -> {kernel: CPU seconds of its first compilation (median of the cold runs)}",
        "PATHS = {",
    ]
    for p, table in costs.items():
        out.append(f"    {p!r}: {{")
        out += [f"        {k!r}: {v}," for k, v in table.items()]
        out.append("    },")
    out.append("}")
    path.write_text("\n".join(out) + "\n")


def _load() -> str:
    return f"{os.getloadavg()[0]:.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--cold",
        type=int,
        default=2,
        help="Cold runs per path (median), each followed by its warm runs.",
    )
    ap.add_argument(
        "--warm", type=int, default=2, help="Warm runs after each cold run (median of all)."
    )
    ap.add_argument(
        "--base",
        type=Path,
        default=None,
        help="Another tree's `src` to time in the same run, interleaved.",
    )
    ap.add_argument(
        "--costs",
        type=Path,
        default=None,
        help="Write the per-kernel table of the notice's estimate here (from the runs of "
        "--kernels-only, which it needs: with the peers on, a peered kernel never compiles).",
    )
    ap.add_argument("--out", type=Path, default=None, help="Write the Markdown here.")
    ap.add_argument("--only", default=",".join(PATHS), help="Comma-separated paths.")
    ap.add_argument(
        "--src", type=Path, default=ROOT / "src", help="The curvskel package's folder to time."
    )
    ap.add_argument(
        "--kernels-only",
        action="store_true",
        help="Also time this tree with CURVSKEL_PEERS=0 (no numpy peers), interleaved.",
    )
    args = ap.parse_args(argv)
    if args.costs is not None and not args.kernels_only:
        ap.error("--costs needs --kernels-only: with the peers on, a peered kernel never compiles")
    paths = [p for p in args.only.split(",") if p]
    src = args.src.resolve()
    from bench_analyze import machine_info

    info = machine_info()
    work = Path(tempfile.mkdtemp(prefix="bench_compile_"))
    started = datetime.now(timezone.utc)
    load_before = _load()
    # The data's own simulation compiles here
    os.environ["NUMBA_CACHE_DIR"] = str(work / "prep-cache")
    files = make_data(work)
    trees = (
        [("", src, {})]
        + ([("base ", args.base.resolve(), {})] if args.base else [])
        + ([("kernels-only ", src, {"CURVSKEL_PEERS": "0"})] if args.kernels_only else [])
    )
    rows, kernels, costs = [], {}, {}
    for path in paths:
        runs: dict = {label: ([], []) for label, *_ in trees}
        for rep in range(args.cold):
            for label, tree, extra in trees:  # alternating: cold, its warm runs, the other tree's
                cache = work / f"cache-{path}-{label.strip()}{rep}"
                if path.startswith("cli-"):
                    file = files["sheet"] if path == "cli-cloud" else files["frame"]
                    opts = [] if path == "cli-cloud" else ["--window", "auto"]
                    c = _command([str(file), *opts], cache, tree, work / "out", extra)
                    c["background"] = _wait_background(cache)
                    w = [
                        _command([str(file), *opts], cache, tree, work / "out", extra)
                        for _ in range(args.warm)
                    ]
                else:
                    data = (
                        files["frames"]
                        if path == "sequence"
                        else files["sheet"]
                        if path in ("cloud", "paper")
                        else files["frame"]
                    )
                    c = _child(path, data, cache, tree, extra)
                    c["background"] = _wait_background(cache)
                    w = [_child(path, data, cache, tree, extra) for _ in range(args.warm)]
                runs[label][0].append(c)
                runs[label][1].extend(w)
                shutil.rmtree(cache, ignore_errors=True)
                bg = c["background"]
                print(
                    path,
                    label,
                    rep,
                    f"cold {c['process']:.1f} s ({c['cpu']:.1f} CPU s), "
                    f"warm {statistics.median(x['process'] for x in w):.2f} s "
                    f"({statistics.median(x['cpu'] for x in w):.2f} CPU s)"
                    + (
                        f", background warm-up {bg['seconds']:.1f} s ({bg['cpu_s']:.1f} CPU s)"
                        if bg
                        else ""
                    ),
                    flush=True,
                )
        for label, *_ in trees:
            cs, ws = runs[label]
            med = statistics.median
            compiled = None
            if "compiled" in cs[0]:
                compiled = (
                    med(sum(x[2] for x in c["compiled"]) for c in cs),
                    med(sum(x[3] for x in c["compiled"]) for c in cs),
                )
                kernels[label + path] = _by_kernel(cs[0]["compiled"])
                if label == "kernels-only ":  # with peers, a peered kernel never compiles
                    per = defaultdict(list)
                    for c in cs:
                        for name, cpu in _cpu_by_kernel(c["compiled"]).items():
                            per[name].append(cpu)
                    costs[path] = {
                        n: round(med(v), 2)
                        for n, v in sorted(per.items(), key=lambda x: -med(x[1]))
                    }
            rec = [c["compile_s"] for c in cs if c["compile_s"] is not None]
            rows.append(
                (
                    label + path,
                    med(c["process"] for c in cs),
                    med(x["process"] for x in ws),
                    med(c["cpu"] for c in cs),
                    med(x["cpu"] for x in ws),
                    compiled,
                    med(rec) if rec else None,
                    (med(c["total_s"] for c in cs), med(x["total_s"] for x in ws)),
                    len(cs),
                    len(ws),
                    [c["background"] for c in cs if c.get("background")],
                )
            )
    shutil.rmtree(work, ignore_errors=True)
    load_after = _load()

    lines = [
        "# curvskel: the first run's compilation",
        "",
        f"Written by `benchmarks/speed/bench_compile.py --cold {args.cold} --warm {args.warm}"
        f"{' --base …' if args.base else ''}`, started "
        f"{started:%Y-%m-%d %H:%M} UTC. Machine: {info['cpu']}, {info['usable_cores']} usable cores; "
        f"Python {info['python']}, numba {info['versions']['numba']}, numpy {info['versions']['numpy']}. Each cold run: a new process, "
        "`NUMBA_CACHE_DIR` a new empty folder; each warm run: a new process on the folder its cold run "
        f"filled. 1-minute load average {load_before} before, {load_after} after (2 cores shared with "
        "other jobs).",
        "",
        "| path | cold s | warm s | cold / warm | cold CPU s | warm CPU s | cold / warm (CPU) | "
        "compiling s (numba's events; CPU s) | `compile_s` recorded | `timings_s.total` cold / warm | runs cold, warm |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for path, cold, warm, cold_cpu, warm_cpu, comp, rec, tot, n_cold, n_warm, _bg in rows:
        lines.append(
            f"| {path} | {cold:.2f} | {warm:.2f} | **{cold / warm:.1f}** | {cold_cpu:.2f} | {warm_cpu:.2f} | "
            f"{cold_cpu / warm_cpu:.1f} | {'—' if comp is None else f'{comp[0]:.2f} ({comp[1]:.2f})'} | "
            f"{'—' if rec is None else f'{rec:.2f}'} | "
            f"{'—' if tot[0] is None else f'{tot[0]:.2f} / {tot[1]:.2f}'} | {n_cold}, {n_warm} |"
        )
    lines += [
        "",
        "Times of the whole new process: for the API paths the interpreter, imports, data and "
        "the call; for `cli-*` the whole `curvskel analyze` command. Medians of the runs "
        "counted in the last column. CPU s: the process's user + system time, which other jobs on the "
        "machine do not stretch (compilation runs on one thread; a warm analysis on up to two).",
        "",
    ]
    bgs = [(path, bg) for path, *rest in rows for bg in rest[-1]]
    if bgs:
        lines += [
            "The background warm-up a cold run started when a numpy peer stood in for a kernel "
            "(`curvskel._kernels._first_run`: `curvskel.warmup()` in a detached process at nice 19, "
            "waited for before the warm runs; not in the cold run's CPU seconds above):",
            "",
            "| path | background s | background CPU s | kernels it compiled |",
            "|---|---:|---:|---:|",
        ]
        lines += [
            f"| {path} | {bg['seconds']:.1f} | {bg['cpu_s']:.1f} | {bg['kernels']} |"
            for path, bg in bgs
        ]
        lines.append("")
    for path, ks in kernels.items():
        lines += [
            f"## {path}: compilation by kernel",
            "",
            f"{len(ks)} kernels compiled, {sum(k[1] for k in ks):.2f} s ({sum(k[2] for k in ks):.2f} CPU s); "
            f"{sum(1 for *_, n in ks if n > 1)} with more than one signature.",
            "",
            "| kernel | s | CPU s | signatures |",
            "|---|---:|---:|---:|",
        ]
        lines += [
            f"| `{n.removeprefix('curvskel.')}` | {s:.2f} | {c:.2f} | {k} |" for n, s, c, k in ks
        ]
        lines.append("")
    text = "\n".join(lines)
    if args.costs:
        write_costs(
            costs,
            args.costs,
            f"{info['cpu']}, numba {info['versions']['numba']}, {started:%Y-%m-%d}",
        )
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
