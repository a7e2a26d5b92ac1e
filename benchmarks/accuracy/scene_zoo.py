"""Does ``curvskel.analyze`` find the dent in a camera's scene, whatever else is in view? (run by hand)

    python benchmarks/accuracy/scene_zoo.py [--subset full|fast] [--only SUBSTRING] [--label TEXT]
                                   [--alone] [--no-mosd] [--out benchmarks/accuracy/scene_zoo.md]
                                   [--json PATH]

GitHub issue "The camera sees a scene". Builds every scene of the scene zoo
(``curvskel.simulate._scene_zoo``: seeded depth-camera frames of a table at
30-60 degrees with z^2 noise and disparity quantization, ray-cast with exact
per-point truth; axes: camera angle, the floor beyond the table with and
without flying pixels, boxes and cans beside the dent, a dent on a box's top
and on a can, the indenter in view, outliers and stray clusters, a weak dent
beside a strong one, a broad shallow dent, unorganized scans of a plate with
clamp blocks, and the clutter alone), runs ``curvskel.analyze(scene.cloud)``
with its defaults, scores it (``curvskel.simulate._scene_zoo.score``) and
prints one line per scene as it goes, then the pass rate per axis. Then the
four mOSD frames of ``../shared/data/pcl_data_mosd`` against their labels
(``score_labelled``: deformations on the boxes and on the table; the table's
surface IoU against label 1 once ``Analysis`` has a ``surface`` array). An
exception counts as a failure, with its message.

PASS: as many deformations found as there are, no false positive, every true
one matched with footprint IoU >= 0.85 on its own surface's points, |depth|
within 5 % of the visible depth and the right kind; a noise-only scene
passes iff nothing is found. The full zoo takes about a minute and a half of
analysis on one core, the mOSD frames about 15 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
import warnings
from collections import OrderedDict
from datetime import datetime, timezone
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from results_file import write_run  # noqa: E402  (one results file per script: a section per run kind)
from robustness import _commit, _cpu, _fmt_list, _pct  # noqa: E402  (benchmarks/ is on the path)

import curvskel  # noqa: E402
from curvskel.simulate import _scene_zoo  # noqa: E402

MOSD = ROOT.parent / "shared" / "data" / "pcl_data_mosd"
MOSD_FRAMES = ("test0", "test9", "test16", "learn3")


def _analyze(cloud):
    """``analyze`` with its defaults; the warnings it gives, the exception it raises."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            return curvskel.analyze(cloud), sorted({str(w.message) for w in caught}), None
        except Exception as exc:  # a crash is a failure of the measured code, reported as such
            return None, sorted({str(w.message) for w in caught}), f"{type(exc).__name__}: {exc}"


def _alone(scene):
    """Each surface holding a deformation (the table top if none) analysed on its own.

    Returns the analyses merged into one stand-in (``region``, ``deformations``,
    ``cloud``) over the scene restricted to those surfaces, that scene, and an
    error message or None: what a perfect split into surfaces would give.
    """
    hosts = sorted(set(scene.hosts) or {0})
    whole = _scene_zoo.isolate(scene, hosts)
    region = np.full(scene.cloud.n_points, -1, dtype=np.int32)
    defs = []
    for host in hosts:
        part = _scene_zoo.isolate(scene, [host])
        analysis, _, error = _analyze(part.cloud)
        if analysis is None:
            return None, whole, error
        # a frame keeps its pixel grid; a scan keeps the host's points in their order
        index = (
            np.arange(scene.cloud.n_points)
            if scene.cloud.organized
            else np.flatnonzero(scene.surface == host)
        )
        for d in analysis.deformations:
            region[index[analysis.region == d.id]] = len(defs)
            defs.append(SimpleNamespace(id=len(defs), description=d.description))
    if not scene.cloud.organized:
        region = region[np.isin(scene.surface, hosts)]
    return SimpleNamespace(region=region, deformations=defs, cloud=whole.cloud), whole, None


def run_scene(spec, alone=False) -> dict:
    """Build, analyse and score one scene (and its host surfaces alone); never raises."""
    row = {"name": spec.name, "axis": spec.axis, "scene": spec.describe(), "fast": spec.fast}
    t0 = time.perf_counter()
    scene = _scene_zoo.build(spec)
    row["build_s"] = time.perf_counter() - t0
    row["n_points"] = scene.cloud.n_points
    row["n_valid"] = scene.cloud.n_valid
    row["n_true"] = len(scene.depths)
    t = time.perf_counter()
    analysis, row["warnings"], error = _analyze(scene.cloud)
    row["analyze_s"] = time.perf_counter() - t
    if analysis is None:
        row.update(
            n_found=None,
            passed=False,
            iou=[],
            depth_error=[],
            false_positives=[],
            fp_surfaces=[],
            why=f"exception {error}",
        )
    else:
        row.update(_scene_zoo.score(analysis, scene))
        row["radius"] = analysis.parameters["neighborhood"]["value"]
    if alone:
        t = time.perf_counter()
        analysis, sub, error = _alone(scene)
        s = (
            {"passed": False, "why": f"exception {error}", "n_found": None, "iou": []}
            if analysis is None
            else _scene_zoo.score(analysis, sub)
        )
        row["alone"] = {k: s[k] for k in ("passed", "why", "n_found", "iou")}
        row["alone"]["analyze_s"] = time.perf_counter() - t
    return row


def run_mosd(name) -> dict:
    """Analyse one mOSD frame and score it against its labels; never raises."""
    from curvskel.io import read_cloud

    row = {"name": name}
    cloud = read_cloud(MOSD / f"{name}.pcd")
    row["n_valid"] = cloud.n_valid
    t = time.perf_counter()
    analysis, row["warnings"], error = _analyze(cloud)
    row["analyze_s"] = time.perf_counter() - t
    if analysis is None:
        row.update(
            n_found=None,
            passed=False,
            why=f"exception {error}",
            on_table=None,
            on_objects=None,
            elsewhere=None,
            table_iou=None,
            object_purity=None,
        )
    else:
        row.update(_scene_zoo.score_labelled(analysis, cloud.fields["label"]))
    return row


def _line(row) -> str:
    verdict = "PASS" if row["passed"] else "FAIL " + row["why"]
    found = "err" if row["n_found"] is None else row["n_found"]
    errs = [None if e is None else 100 * e for e in row["depth_error"]]
    return (
        f"{row['name']:34s} {row['axis']:13s} N {row['n_valid']:6d} true {row['n_true']} "
        f"found {found!s:>3s} IoU {_fmt_list(row['iou'], '{:.2f}'):10s} "
        f"depth err % {_fmt_list(errs, '{:.1f}'):10s} {row['analyze_s']:5.2f} s  {verdict}"
    )


def axis_table(rows) -> list[tuple[str, int, int, int | None]]:
    """(axis, passed, total, passed alone or None) in the zoo's axis order, then the whole."""

    def alone(sub):
        return sum(r["alone"]["passed"] for r in sub) if all("alone" in r for r in sub) else None

    out = []
    for axis in _scene_zoo.SCENE_AXES:
        sub = [r for r in rows if r["axis"] == axis]
        if sub:
            out.append((axis, sum(r["passed"] for r in sub), len(sub), alone(sub)))
    out.append(("all", sum(r["passed"] for r in rows), len(rows), alone(rows)))
    return out


def _iou_text(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def markdown(rows, mosd, meta) -> str:
    lines = [
        "# Scene zoo: `analyze()` with default settings against seeded camera scenes",
        "",
        'Written by `python benchmarks/accuracy/scene_zoo.py` (GitHub issue "The camera sees a scene");',
        "the scenes are `curvskel.simulate._scene_zoo.scene_zoo_specs()`, the scoring",
        "`curvskel.simulate._scene_zoo.score`. PASS: the right number of deformations, no false",
        "positive (a found deformation overlapping every true one by IoU < 0.1), every true one",
        "matched with footprint IoU >= 0.85 on the points of its own surface, |depth| within 5 %",
        "of the visible depth and the right kind; a noise-only scene passes iff nothing is found.",
        "Truth footprint: a deformation's own displacement >= max(10 % of its depth, 2 sigma of",
        "the point's noise along the surface normal, sigma_z |ray . n|), on its surface's points.",
        "",
        f"- label: {meta['label'] or '-'}",
        f"- date: {meta['date']}",
        f"- machine: {meta['platform']}, {meta['cpu']}, {meta['cpu_count']} CPUs "
        f"({meta['usable']} usable), Python {meta['python']}",
        f"- curvskel {meta['version']}, commit {meta['commit']}",
        f"- subset: {meta['subset']}"
        + (f", only names containing {meta['only']!r}" if meta["only"] else ""),
        f"- total time {meta['total_s']:.0f} s (build {meta['build_s']:.0f} s, analyze "
        f"{meta['analyze_s']:.0f} s, mOSD {meta['mosd_s']:.0f} s)",
    ]
    table = axis_table(rows)
    with_alone = table[-1][3] is not None
    if with_alone:
        lines += [
            "- *alone*: each surface holding a deformation (the table top when there is",
            "  none) analysed on its own, every other point invalid, the results merged: what",
            "  a perfect split into surfaces would hand to today's detector (`--alone`)",
        ]
    lines += [
        "",
        "| axis | passed | % |" + (" passed alone |" if with_alone else ""),
        "|---|---:|---:|" + ("---:|" if with_alone else ""),
    ]
    for axis, p, n, pa in table:
        name = f"**{axis}**" if axis == "all" else axis
        lines.append(
            f"| {name} | {p}/{n} | {_pct(p, n)} |" + (f" {pa}/{n} |" if with_alone else "")
        )
    lines += [
        "",
        "| scene | axis | N | true | found | IoU | depth error | pass | why | s |"
        + (" alone |" if with_alone else ""),
        "|---|---|---:|---:|---:|---|---|---|---|---:|" + ("---|" if with_alone else ""),
    ]
    for r in rows:
        errs = [None if e is None else 100 * e for e in r["depth_error"]]
        why = r["why"].replace("|", "/") or "-"
        found = "exception" if r["n_found"] is None else r["n_found"]
        extra = ""
        if with_alone:
            a = r["alone"]
            extra = " PASS |" if a["passed"] else f" fail: {a['why'].replace('|', '/')} |"
        lines.append(
            f"| `{r['name']}` | {r['axis']} | {r['n_valid']} | {r['n_true']} | {found} | "
            f"{_fmt_list(r['iou'], '{:.2f}')} | {_fmt_list(errs, '{:.1f} %')} | "
            f"{'PASS' if r['passed'] else 'fail'} | {why} | {r['analyze_s']:.2f} |" + extra
        )
    if mosd:
        lines += [
            "",
            "## mOSD frames against their labels",
            "",
            "Deformations by the label most of their points carry (1-9 the table, 20 and up",
            "the boxes); table IoU: the surface holding most label-1 points against label 1",
            "(`-` while `Analysis` has no `surface` array). Target: 0 on the boxes, 0 on the",
            "table, table IoU >= 0.95, each box on surfaces of its own.",
            "",
            "| frame | valid | found | on boxes | on table | elsewhere | table IoU | pass | why "
            "| s |",
            "|---|---:|---:|---:|---:|---:|---:|---|---|---:|",
        ]
        for r in mosd:
            lines.append(
                f"| `{r['name']}` | {r['n_valid']} | {r['n_found']} | {r['on_objects']} | "
                f"{r['on_table']} | {r['elsewhere']} | {_iou_text(r['table_iou'])} | "
                f"{'PASS' if r['passed'] else 'fail'} | {r['why'] or '-'} | "
                f"{r['analyze_s']:.2f} |"
            )
    lines += ["", "Scenes (each is seeded, see `scene_zoo_specs`):", ""]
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
    parser.add_argument("--no-mosd", action="store_true", help="skip the mOSD frames")
    parser.add_argument(
        "--alone",
        action="store_true",
        help="also analyse each scene's deformed surfaces alone (twice the time)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).with_name("scene_zoo.md"),
        help='Markdown report (default benchmarks/accuracy/scene_zoo.md: its run "default" replaced, the others kept)',
    )
    parser.add_argument("--json", type=Path, default=None, help="per-scene results as JSON")
    args = parser.parse_args(argv)

    specs = _scene_zoo.scene_zoo_specs(args.subset)
    if args.only:
        specs = [s for s in specs if args.only in s.name]
    if not specs:
        parser.error(f"no scene of the {args.subset!r} subset has {args.only!r} in its name")
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    meta = OrderedDict(
        label=args.label,
        date=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        platform=platform.platform(),
        cpu=_cpu(),
        cpu_count=os.cpu_count(),
        usable=usable,
        python=platform.python_version(),
        version=curvskel.__version__,
        commit=_commit(),
        subset=args.subset,
        only=args.only,
        alone=args.alone,
    )
    print(
        f"# {len(specs)} scenes, curvskel {meta['version']} at {meta['commit']}, {meta['date']}",
        flush=True,
    )
    t0 = time.perf_counter()
    # compile numba's kernels outside the timings of the first scene
    for warm in _scene_zoo.scene_zoo_specs("fast"):
        if warm.name in ("tilt-45deg", "plate-clamps-scan"):  # a frame and a scan
            _analyze(_scene_zoo.build(dataclasses.replace(warm, resolution=(160, 120))).cloud)
    rows = []
    for spec in specs:
        row = run_scene(spec, args.alone)
        rows.append(row)
        print(_line(row), flush=True)
    mosd = []
    t_mosd = time.perf_counter()
    if not args.no_mosd and MOSD.is_dir():
        for name in MOSD_FRAMES:
            r = run_mosd(name)
            mosd.append(r)
            print(
                f"mOSD {name:8s} found {r['n_found']} on boxes {r['on_objects']} on table "
                f"{r['on_table']} table IoU {_iou_text(r['table_iou'])} {r['analyze_s']:.1f} s "
                f"{'PASS' if r['passed'] else 'FAIL ' + r['why']}",
                flush=True,
            )
    meta["mosd_s"] = time.perf_counter() - t_mosd
    meta["total_s"] = time.perf_counter() - t0
    meta["build_s"] = sum(r["build_s"] for r in rows)
    meta["analyze_s"] = sum(r["analyze_s"] for r in rows)

    print()
    print(f"{'axis':14s} {'passed':>8s} {'%':>6s} {'alone':>8s}")
    for axis, p, n, pa in axis_table(rows):
        print(
            f"{axis:14s} {f'{p}/{n}':>8s} {_pct(p, n):>6s} {'' if pa is None else f'{pa}/{n}':>8s}"
        )
    print(
        f"total {meta['total_s']:.0f} s (build {meta['build_s']:.0f} s, analyze "
        f"{meta['analyze_s']:.0f} s, mOSD {meta['mosd_s']:.0f} s)"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps({"meta": meta, "scenes": rows, "mosd": mosd}, indent=1) + "\n"
        )
    if args.out:
        write_run(args.out, "default", markdown(rows, mosd, meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
