"""How often does ``curvskel.analyze`` with default settings find what a person sees? (run by hand)

    python benchmarks/accuracy/robustness.py [--subset full|fast] [--only SUBSTRING] [--label TEXT]
                                    [--out benchmarks/accuracy/robustness.md] [--json PATH]

GitHub issue "Any cloud, any dent". Builds every scene of the zoo
(``curvskel.simulate._zoo``: seeded synthetic clouds with ground truth, varied along
six axes: sampling, deformation shape, scale, base surface, length unit, and
noise only), runs ``curvskel.analyze(scene.cloud)`` with its defaults, scores
it against the truth (``curvskel.simulate._zoo.score``) and prints one line per scene as
it goes, then the pass rate per axis. An exception counts as a failure, with
its message. ``--json`` writes every scene's result (to compare two versions
of the code), ``--out`` a Markdown report with the machine, date, version and
commit. The full zoo (62 scenes, one of them 1M points) takes a few minutes
on 2 cores.

PASS: as many deformations found as there are, no false positive, every true
one matched with footprint IoU >= 0.85, depth within 5 % and the right kind
(dent / bulge); a noise-only scene passes iff nothing is found.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
import warnings
from collections import OrderedDict
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from results_file import write_run  # noqa: E402  (one results file per script: a section per run kind)

import curvskel  # noqa: E402
from curvskel.simulate import _zoo  # noqa: E402


def _commit() -> str:
    try:

        def git(*args, check=False):
            return subprocess.run(
                ["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10, check=check
            ).stdout.strip()

        commit = git("rev-parse", "--short", "HEAD", check=True)
        # others edit src/ between commits: say so, the numbers are then of the working tree
        dirty = git("status", "--porcelain", "--untracked-files=no", "src")
        return commit + (" (+ uncommitted changes in src/)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cpu() -> str:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "speed"))  # bench_analyze's folder
    from bench_analyze import _cpu_model

    return _cpu_model()


def run_scene(spec, method="default") -> dict:
    """Build, analyse and score one scene; never raises."""
    row = {"name": spec.name, "axis": spec.axis, "scene": spec.describe(), "fast": spec.fast}
    t0 = time.perf_counter()
    scene = _zoo.build(spec)
    row["build_s"] = time.perf_counter() - t0
    row["n_points"] = scene.cloud.n_points
    row["n_true"] = len(scene.depths)
    t = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            analysis = curvskel.analyze(scene.cloud, method=method)
        except Exception as exc:  # a crash is a failure of the measured code, reported as such
            analysis = None
            row.update(
                n_found=None,
                passed=False,
                iou=[],
                depth_error=[],
                false_positives=[],
                why=f"exception {type(exc).__name__}: {exc}",
            )
    row["analyze_s"] = time.perf_counter() - t
    row["warnings"] = sorted({str(w.message) for w in caught})
    if analysis is not None:
        s = _zoo.score(analysis, scene)
        row.update(s)
        nb = analysis.parameters["neighborhood"]
        row["radius"] = nb["value"]
        row["noise_estimate"] = analysis.parameters["noise"]
    return row


def _fmt_list(values, fmt) -> str:
    return ",".join("-" if v is None else fmt.format(v) for v in values) or "-"


def _line(row) -> str:
    verdict = "PASS" if row["passed"] else "FAIL " + row["why"]
    found = "err" if row["n_found"] is None else row["n_found"]
    errs = [None if e is None else 100 * e for e in row["depth_error"]]
    return (
        f"{row['name']:28s} {row['axis']:10s} N {row['n_points']:8d} true {row['n_true']} "
        f"found {found!s:>3s} IoU {_fmt_list(row['iou'], '{:.2f}'):14s} "
        f"depth err % {_fmt_list(errs, '{:.1f}'):12s} {row['analyze_s']:6.2f} s  {verdict}"
    )


def axis_table(rows) -> list[tuple[str, int, int]]:
    """(axis, passed, total) in the zoo's axis order, then the whole."""
    out = []
    for axis in _zoo.AXES:
        sub = [r for r in rows if r["axis"] == axis]
        if sub:
            out.append((axis, sum(r["passed"] for r in sub), len(sub)))
    out.append(("all", sum(r["passed"] for r in rows), len(rows)))
    return out


def _times(meta) -> str:
    return (
        f"{meta['total_s']:.0f} s (build {meta['build_s']:.0f} s, "
        f"analyze {meta['analyze_s']:.0f} s)"
    )


def _pct(p, n) -> str:
    return f"{100.0 * p / n:.0f} %" if n else "-"


def markdown(rows, meta) -> str:
    lines = [
        "# Robustness zoo: `analyze()` with default settings against seeded synthetic scenes",
        "",
        'Written by `python benchmarks/accuracy/robustness.py` (GitHub issue "Any cloud, any dent");',
        "the scenes are `curvskel.simulate._zoo.zoo_specs()`, the scoring `curvskel.simulate._zoo.score`. PASS: the",
        "right number of deformations, no false positive (a found deformation overlapping every",
        "true one by IoU < 0.1), every true one matched with footprint IoU >= 0.85, |depth| within",
        "5 % and the right kind; a noise-only scene passes iff nothing is found. Truth footprint:",
        "a deformation's own displacement >= max(10 % of its depth, 2 noise sigma).",
        "",
        f"- label: {meta['label'] or '-'}",
        f"- date: {meta['date']}",
        f"- machine: {meta['platform']}, {meta['cpu']}, {meta['cpu_count']} CPUs, "
        f"Python {meta['python']}",
        f"- curvskel {meta['version']}, commit {meta['commit']}",
        f"- method: {meta.get('method', 'default')}",
        f"- subset: {meta['subset']}"
        + (f", only names containing {meta['only']!r}" if meta["only"] else ""),
        f"- total time {_times(meta)}",
        "",
        "| axis | passed | % |",
        "|---|---:|---:|",
    ]
    for axis, p, n in axis_table(rows):
        name = f"**{axis}**" if axis == "all" else axis
        lines.append(f"| {name} | {p}/{n} | {_pct(p, n)} |")
    lines += [
        "",
        "| scene | axis | N | true | found | IoU | depth error | pass | why | s |",
        "|---|---|---:|---:|---:|---|---|---|---|---:|",
    ]
    for r in rows:
        errs = [None if e is None else 100 * e for e in r["depth_error"]]
        why = r["why"].replace("|", "/") or "-"
        found = "exception" if r["n_found"] is None else r["n_found"]
        lines.append(
            f"| `{r['name']}` | {r['axis']} | {r['n_points']} | {r['n_true']} | {found} | "
            f"{_fmt_list(r['iou'], '{:.2f}')} | {_fmt_list(errs, '{:.1f} %')} | "
            f"{'PASS' if r['passed'] else 'fail'} | {why} | {r['analyze_s']:.2f} |"
        )
    lines += ["", "Scenes (lengths in the spec are metres; each is seeded, see `zoo_specs`):", ""]
    for r in rows:
        lines.append(f"- `{r['name']}`: {r['scene']}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--subset", choices=("full", "fast"), default="full")
    parser.add_argument("--only", default=None, help="run only the scenes whose name contains this")
    parser.add_argument(
        "--label", default="", help="a label recorded in the outputs (e.g. before, after)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).with_name("robustness.md"),
        help="Markdown report (default benchmarks/accuracy/robustness.md: its run of this --method replaced, the others kept)",
    )
    parser.add_argument("--json", type=Path, default=None, help="per-scene results as JSON")
    parser.add_argument(
        "--method",
        choices=("default", "paper"),
        default="default",
        help="analyze's method: ours (default) or the paper's algorithm as written",
    )
    args = parser.parse_args(argv)

    specs = _zoo.zoo_specs(args.subset)
    if args.only:
        specs = [s for s in specs if args.only in s.name]
    if not specs:
        parser.error(f"no scene of the {args.subset!r} subset has {args.only!r} in its name")
    meta = OrderedDict(
        label=args.label,
        date=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        platform=platform.platform(),
        cpu=_cpu(),
        cpu_count=os.cpu_count(),
        python=platform.python_version(),
        version=curvskel.__version__,
        commit=_commit(),
        subset=args.subset,
        only=args.only,
        method=args.method,
    )
    print(
        f"# {len(specs)} scenes, curvskel {meta['version']} at {meta['commit']}, {meta['date']}",
        flush=True,
    )
    t0 = time.perf_counter()
    # compile numba's kernels outside the timings of the first scene
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warm = _zoo.ZooSpec(
            "warm-up", "shape", (_zoo.Gaussian(-0.005, 0.01),), size=(0.12, 0.12), seed=1
        )
        curvskel.analyze(_zoo.build(warm).cloud)
    rows = []
    for spec in specs:
        row = run_scene(spec, args.method)
        rows.append(row)
        print(_line(row), flush=True)
    meta["total_s"] = time.perf_counter() - t0
    meta["build_s"] = sum(r["build_s"] for r in rows)
    meta["analyze_s"] = sum(r["analyze_s"] for r in rows)

    print()
    print(f"{'axis':12s} {'passed':>8s} {'%':>6s}")
    for axis, p, n in axis_table(rows):
        print(f"{axis:12s} {f'{p}/{n}':>8s} {_pct(p, n):>6s}")
    print(f"total {_times(meta)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"meta": meta, "scenes": rows}, indent=1) + "\n")
    if args.out:
        write_run(args.out, args.method, markdown(rows, meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
