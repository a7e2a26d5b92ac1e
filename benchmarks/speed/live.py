"""The online analysis, frame by frame: Monitor.update latency (run by hand; writes benchmarks/speed/live.md).

    python benchmarks/speed/live.py [--frames 60] [--out benchmarks/speed/live.md] [--baseline OTHER/src]

1. The simulated 320 x 240 press (sphere R 20 mm, 8 mm deep, 20 x 20 cm sheet at 0.5 m, depth
   noise 1.5e-3 z^2; the fixed-camera benchmark's scene) replayed through
   ``Monitor(reference="first:5", window="auto")``: the latency of every ``update()`` (reading
   the frame in memory, analysis, summary, tracking, events), split into pressing frames (the
   truth has a deformation), idle frames (after the reference, none in the truth) and the
   update that completes the reference (it analyses the 5 reference frames); per pressing
   frame, right after its gated update (both then see the same load of the shared machine),
   ``analyze(frame, window="auto", reference=R)`` with ``R`` the pixel reference of the first
   5 frames built once (``pixel_reference``): the ratio of the medians. Every kernel is
   compiled first (``curvskel.warmup()``): a first run's numpy peers are not timed.
2. The full-resolution 640 x 480 press of bench_frames.md (sphere R 30 mm, 8 mm deep, fx 570 px)
   through the same monitor: pressing and idle latency, frames per second.
3. Onset: the truth's first frame in contact, the causal onset (the frame it names and the
   frame at which it was decided) and the offline onset of ``analyze_sequence`` on the same
   frames with the same options.
4. With ``--baseline OTHER/src``: before / after, the gated monitor's ``update()`` latencies
   (idle and pressing frames) of each scene with that tree's curvskel and with this one's, in
   two processes fed the same frames in step (``--passes`` passes over the recording).

Each scene runs through the monitor twice, with the change gate (the default:
:mod:`curvskel.core._gate`) and with ``gate=False``; ``analyze(frame, window="auto",
reference=R)`` chooses its own window per frame and is not gated.

Medians, 95th percentiles and maxima over frames; machine, date and load average written
with the results. The frames are in memory (no decoding): what is timed is the analysis.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

#: ``--src DIR``: time the curvskel package in DIR (another revision's ``src``) instead of this tree's;
#: read before curvskel is imported (``--baseline`` runs this script so, in a subprocess).
_SRC = next((b for a, b in zip(sys.argv, sys.argv[1:], strict=False) if a == "--src"), None)
sys.path.insert(
    0, str(Path(_SRC).resolve() if _SRC else Path(__file__).resolve().parents[2] / "src")
)

import curvskel  # noqa: E402
from curvskel import __version__, analyze  # noqa: E402
from curvskel.core.change import pixel_reference  # noqa: E402
from curvskel.live import Monitor  # noqa: E402
from curvskel.sequence import analyze_sequence  # noqa: E402
from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence  # noqa: E402

N_REF = 5


def trajectory(frames: int) -> Trajectory:
    return Trajectory(
        n_frames=frames,
        approach=frames // 6,
        press=frames // 3,
        hold=frames // 4,
        release=frames - frames // 6 - frames // 3 - frames // 4,
        max_depth=0.008,
    )


def qvga(frames: int):
    return simulate_sequence(
        [Sphere(0.02)],
        trajectory(frames),
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        rng=1,
        camera=Camera(depth_noise=1.5e-3),
    )


def vga(frames: int):
    return simulate_sequence(
        Sphere(0.03),
        trajectory(frames),
        sampling="camera",
        camera=Camera(width=640, height=480, fx=570.0, depth_noise=1.5e-3),
        rng=0,
    )


def stats(ms) -> tuple[float, float, float, int, float]:
    """Median, 95th percentile, maximum, count and minimum (the least loaded moment of a shared machine)."""
    ms = np.asarray(ms, dtype=float)
    return (
        float(np.median(ms)),
        float(np.percentile(ms, 95)),
        float(ms.max()),
        int(ms.size),
        float(ms.min()),
    )


def replay(sim, gate=True, base=None):
    """Per update: (index, kind, latency ms); the monitor; its updates. With ``base`` (a list),
    each pressing frame's ``analyze(frame, window="auto", reference=R)`` is timed right after its
    update and appended to it: the two see the same load of the shared machine."""
    truth = [bool(f.truth["deformations"]) for f in sim.frames]
    m = Monitor(reference=f"first:{N_REF}", window="auto", gate=gate)
    rows, kept = [], None
    ref = None
    if base is not None:
        ref = pixel_reference([f.cloud for f in sim.frames[:N_REF]])
        analyze(sim.frames[N_REF].cloud, window="auto", reference=ref)  # warm
    for i, f in enumerate(sim.frames):
        t0 = time.perf_counter()
        u = m.update(f.cloud)
        latency = 1e3 * (time.perf_counter() - t0)
        if base is not None and i >= N_REF and truth[i]:
            t1 = time.perf_counter()
            analyze(f.cloud, window="auto", reference=ref)
            base.append(1e3 * (time.perf_counter() - t1))
        kind = (
            "gathering"
            if i < N_REF - 1
            else "reference"
            if i == N_REF - 1
            else "pressing"
            if truth[i]
            else "idle"
        )
        gated = (
            u.analysis.parameters.get("change", {}).get("gate", {})
            if u.analysis is not None
            else {}
        )
        rows.append((i, kind, latency, gated.get("idle"), gated.get("crop_pixels")))
        if (
            u.summary is not None and u.summary.n_deformations
        ):  # what --out writes of a pressing frame
            n = sum(d["n_points"] for d in u.deformations)
            if not kept or u.summary.max_depth > kept[-1][3]:
                kept = (kept or [])[:1] + [(i, n, recorded_bytes(u), u.summary.max_depth)]
    return rows, m, [k[:3] for k in kept or []]


def recorded_bytes(update) -> tuple[int, int, int]:
    """What ``watch --out`` writes of a pressing frame: its lean result folder (``deformation_points.npz``),
    the ``--full`` one (``points.npz``), and its journal line (every frame)."""
    import json
    import tempfile

    from curvskel.io.output import _clean, _json_default, write_result_files
    from curvskel.live._record import write_deformation_points

    sizes = []
    for write in (
        write_deformation_points,
        lambda a, d: write_result_files(a, d, ply=False, lean=True),
    ):
        with tempfile.TemporaryDirectory() as tmp:
            write(update.analysis, tmp)
            sizes.append(sum(p.stat().st_size for p in Path(tmp).iterdir()))
    line = len(json.dumps(_clean(update.summary.to_record()), default=_json_default)) + 1
    return sizes[0], sizes[1], line


def warm(sim):
    # every kernel compiled (or loaded from numba's cache) first: else a first run's numpy peers
    # stand in for the window passes (curvskel._kernels._first_run), several times slower
    curvskel.warmup()
    m = Monitor(reference="first", window="auto")
    for f in sim.frames[:3]:
        m.update(f.cloud)


SCENES = {"320 x 240": qvga, "640 x 480": vga}


def worker(name: str, frames: int) -> None:
    """``--baseline``'s worker: scene ``name``'s gated monitor, one ``update()`` per frame index
    read from stdin, its latency (ms) written back; first the kind of every frame."""
    import json

    sim = SCENES[name](frames)
    warm(sim)
    m = Monitor(reference=f"first:{N_REF}", window="auto")
    print(json.dumps([bool(f.truth["deformations"]) for f in sim.frames]), flush=True)
    for line in sys.stdin:
        t0 = time.perf_counter()
        m.update(sim.frames[int(line)].cloud)
        print(1e3 * (time.perf_counter() - t0), flush=True)


def before_after(baseline: str, frames: int, passes: int) -> dict:
    """Each scene's gated monitor with ``baseline``'s curvskel and with this tree's, in two
    processes fed the same frames in step: each frame to one then to the other (the order
    swapped every frame), so that the two see the same moment of the shared machine's load.
    ``passes`` passes over the recording (from the second, its first frames are idle frames
    too). Per scene and kind of frame: the two latencies (ms) of every frame, paired."""
    import json
    import subprocess

    here = Path(__file__).resolve()
    paired: dict = {}
    for name in SCENES:
        procs = [
            subprocess.Popen(
                [sys.executable, str(here), "--worker", name, "--frames", str(frames)]
                + (["--src", src] if src else []),
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            for src in (baseline, None)
        ]
        truth = [json.loads(p.stdout.readline()) for p in procs][0]  # type: ignore[union-attr]
        step = 0
        for k in range(passes):
            for i, pressed in enumerate(truth):
                ms = [0.0, 0.0]
                for w in (0, 1) if step % 2 == 0 else (1, 0):
                    procs[w].stdin.write(f"{i}\n")  # type: ignore[union-attr]
                    procs[w].stdin.flush()  # type: ignore[union-attr]
                    ms[w] = float(procs[w].stdout.readline())  # type: ignore[union-attr]
                step += 1
                if k == 0 and i < N_REF:
                    continue  # gathering the reference
                kind = "pressing" if pressed else "idle"
                paired.setdefault((name, kind), []).append(ms)
        for p in procs:
            p.stdin.close()  # type: ignore[union-attr]
            p.wait()
        print(
            name,
            {
                k: np.median(v, axis=0).round(2).tolist()
                for (n, k), v in paired.items()
                if n == name
            },
            flush=True,
        )
    return paired


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--out", default=str(Path(__file__).with_name("live.md")))
    ap.add_argument("--src", default=None, help="Time the curvskel package in this directory.")
    ap.add_argument(
        "--baseline",
        default=None,
        help="Also time the gated monitor with the curvskel package in this directory (another "
        "revision's `src`), alternating with this tree's: the before / after table.",
    )
    ap.add_argument("--passes", type=int, default=3, help="--baseline's passes over the recording.")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)  # one scene: --baseline's
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.worker:
        worker(args.worker, args.frames)
        return
    load0 = os.getloadavg()
    started = datetime.now(timezone.utc)
    results = {}
    compared = before_after(args.baseline, args.frames, args.passes) if args.baseline else None
    for name, make in SCENES.items():
        sim = make(args.frames)
        warm(sim)
        base: list[float] = []
        rows, m, kept = replay(sim, base=base)
        rows_off, m_off, _ = replay(sim, gate=False)
        pressing = [i for i, k, *_ in rows if k == "pressing"]
        stamps = []
        t0 = time.perf_counter()
        offline = analyze_sequence(
            [f.cloud for f in sim.frames],
            reference=f"first:{N_REF}",
            window="auto",
            on_frame=lambda i, *_, out=stamps: out.append((i, time.perf_counter())),
        )
        per_frame = np.diff([t0] + [t for _, t in stamps])  # from one frame's result to the next
        offline_ms = [
            1e3 * dt for (i, _), dt in zip(stamps, per_frame, strict=True) if i in set(pressing)
        ]
        onsets = [e for e in m.events if e.kind == "onset"]
        onsets_off = [e for e in m_off.events if e.kind == "onset"]
        n_valid = int(sim.frames[0].cloud.n_valid)
        results[name] = dict(
            rows=rows,
            rows_off=rows_off,
            base=base,
            truth=sim.truth["onset_frame"],
            offline=offline.onset,
            onset=onsets[0] if onsets else None,
            onset_off=onsets_off[0] if onsets_off else None,
            n_valid=n_valid,
            offline_ms=offline_ms,
            shape=tuple(sim.frames[0].cloud.shape),
            found=sum(f.n_deformations > 0 for f in offline.frames),
            recorded=kept,
        )
        print(
            name,
            {
                k: stats([ms for _, kk, ms, *_ in rows if kk == k])
                for k in ("pressing", "idle", "reference")
            },
            "baseline",
            stats(base),
            flush=True,
        )
    load1 = os.getloadavg()
    write(args.out, results, started, load0, load1, args.frames, compared, args.passes)


def write(path, results, started, load0, load1, frames, compared=None, passes=0) -> None:
    lines = [
        "# The online analysis: Monitor.update latency",
        "",
        f"Measured {started:%Y-%m-%d %H:%M} UTC by `python benchmarks/speed/live.py --frames {frames}`; curvskel "
        f"{__version__}, Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()} "
        f"{os.cpu_count()} CPUs ({platform.processor() or platform.system()}); load average "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (the machine is shared: 2 cores, "
        "other jobs running).",
        "",
        f'Each scene: {frames} simulated frames in memory through `Monitor(reference="first:{N_REF}", '
        'window="auto")` after a warm-up (`curvskel.warmup()`: every kernel compiled, no numpy peer standing in), with the change gate (the default) and '
        "with `gate=False`, one after the other. `update()` latency in ms: the analysis, its summary, the "
        f"tracking and the events. The update completing the reference analyses the {N_REF} reference "
        "frames (and, gated, the reference against itself once: the idle frames' arrays). Gated idle: of "
        "these frames, those the gate found unchanged; crop: the mean pixels analysed in the others.",
        "",
        "| scene | valid pixels | gate | frames | kind | median ms | p95 ms | max ms | min ms | "
        "frames/s (median) | gated idle | crop pixels |",
        "|---|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        for gate, rows in (("on", r["rows"]), ("off", r["rows_off"])):
            for kind in ("pressing", "idle", "reference"):
                sel = [row for row in rows if row[1] == kind]
                if not sel:
                    continue
                med, p95, mx, n, mn = stats([row[2] for row in sel])
                idle = sum(bool(row[3]) for row in sel)
                crops = [row[4] for row in sel if row[4]]
                lines.append(
                    f"| {name} | {r['n_valid']} | {gate} | {n} | {kind} | {med:.1f} | {p95:.1f} | {mx:.1f} | "
                    f"{mn:.1f} | "
                    f"{1e3 / med:.1f} | {idle if gate == 'on' else '-'} | "
                    f"{f'{np.mean(crops):.0f}' if crops else '-'} |"
                )
    lines += [
        "",
        'Against `analyze(frame, window="auto", reference=R)` on the same pressing frames, `R` the '
        f"pixel reference of the first {N_REF} frames built once (`pixel_reference`; with its own automatic "
        "window per frame the gate does not apply; each timed right after the gated update of its frame: "
        "the same load), and against `analyze_sequence` on the same frames with "
        "the same options (gated, as the monitor; per frame: from one frame's result to the next), in the "
        "same run; pressing frames:",
        "",
        "| scene | Monitor gated ms | Monitor gate=False ms | analyze ms | gated / analyze | "
        "gate=False / analyze | analyze_sequence ms | gated / analyze_sequence |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        mon = stats([row[2] for row in r["rows"] if row[1] == "pressing"])[0]
        off = stats([row[2] for row in r["rows_off"] if row[1] == "pressing"])[0]
        base, seq = stats(r["base"])[0], stats(r["offline_ms"])[0]
        lines.append(
            f"| {name} | {mon:.1f} | {off:.1f} | {base:.1f} | {mon / base:.2f} | {off / base:.2f} | "
            f"{seq:.1f} | {mon / seq:.2f} |"
        )
    lines += [
        "",
        "Onset (frame indices; the truth's first frame in contact):",
        "",
        "| scene | truth | offline `analyze_sequence` | causal gated: frame named | decided at | "
        "causal gate=False: frame named | decided at | frames with a deformation (offline) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        e, o = r["onset"], r["onset_off"]
        lines.append(
            f"| {name} | {r['truth']} | {r['offline']} | {e.frame if e else '-'} | "
            f"{e.decided_at if e else '-'} | {o.frame if o else '-'} | {o.decided_at if o else '-'} | "
            f"{r['found']} |"
        )
    lines += [
        "",
        "What `watch --out` writes: per frame a line of `frames.jsonl`; per frame with a deformation its "
        "`frames/NNNN/`: `analysis.json` and `deformation_points.npz` (the per-point arrays at the "
        "deformations' points only; the default), or with `--full`, for every frame, `points.npz` (every "
        "point, float32 where exact). One pressing frame (the first with a deformation: small) and the "
        "frame at the deepest press:",
        "",
        "| scene | frame | deformation points | lean frames/NNNN/ (MB) | --full frames/NNNN/ (MB) | "
        "journal line (kB) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        for index, n_points, (lean, full, line) in r["recorded"]:
            lines.append(
                f"| {name} | {index} | {n_points} | {lean / 1e6:.3f} | {full / 1e6:.2f} | {line / 1e3:.1f} |"
            )
    if compared:
        lines += [
            "",
            "Before / after (`--baseline`): the gated monitor's `update()` with the baseline's curvskel "
            "and with this tree's, in two processes fed the same frames in step (each frame to one, "
            "then to the other, the order swapped every frame: both see the same moment of the load), "
            f"{passes} passes over the recording (from the second, its first {N_REF} frames are idle "
            "frames too). Latency in ms; the ratio's median is over the frames' own after / before, "
            "with its 95 % interval (bootstrap over the frames, 2000 resamples):",
            "",
            "| scene | kind | frames | before median | after median | after / before (medians) | "
            "median of per-frame after / before | its 95 % interval | before p95 | after p95 |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        rng = np.random.default_rng(0)
        for name in SCENES:
            for kind in ("idle", "pressing"):
                ms = np.asarray(compared[(name, kind)])
                b, a = ms[:, 0], ms[:, 1]
                r = a / b
                boot = np.median(r[rng.integers(0, len(r), (2000, len(r)))], axis=1)
                lo, hi = np.percentile(boot, [2.5, 97.5])
                lines.append(
                    f"| {name} | {kind} | {len(ms)} | {np.median(b):.2f} | {np.median(a):.2f} | "
                    f"{np.median(a) / np.median(b):.2f} | {np.median(r):.3f} | {lo:.3f}-{hi:.3f} | "
                    f"{np.percentile(b, 95):.2f} | {np.percentile(a, 95):.2f} |"
                )
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
