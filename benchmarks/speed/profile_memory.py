"""Where the memory of one ``curvskel.analyze`` call goes: RSS sampled with the Python stack.

Run by hand (this is not a pytest test), one call per process::

    python benchmarks/speed/profile_memory.py [--n 1000000] [--k 30 | --auto] [--top 12]

The cloud is ``bench_analyze.make_sheet(n, seed=0)``; a warm-up call on the
benchmark's small sheet compiles every kernel first. During the timed call a
thread reads the resident set size (``/proc/self/statm``) every
``--period`` seconds together with the main thread's Python stack, so that
every sample is attributed to the curvskel functions running when it was
taken. Printed: the exact peak (Linux ``VmHWM`` reset through
``/proc/self/clear_refs``) minus the RSS before the call, as
``bench_analyze.py`` measures it, then the highest sample of each innermost
curvskel function (its stack) and the samples around the peak. numba's
allocations are outside ``tracemalloc``'s reach, hence sampling.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_analyze import N_WARMUP, make_sheet  # noqa: E402

_PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 1024**2


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * _PAGE_MB


def _status_mb(field: str) -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _malloc_live_mb() -> float:
    """Bytes malloc has handed out and not got back (glibc ``mallinfo2``), in MB; NaN elsewhere.
    RSS minus this is memory freed but kept by the allocator."""
    info = _MALLINFO()
    return float("nan") if info is None else (info.uordblks + info.hblkhd) / 1024**2


def _mallinfo_function():
    try:
        import ctypes

        class MallInfo2(ctypes.Structure):
            _fields_ = [
                (n, ctypes.c_size_t)
                for n in (
                    "arena",
                    "ordblks",
                    "smblks",
                    "hblks",
                    "hblkhd",
                    "usmblks",
                    "fsmblks",
                    "uordblks",
                    "fordblks",
                    "keepcost",
                )
            ]

        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = MallInfo2
        return libc.mallinfo2
    except (OSError, AttributeError):
        return lambda: None


_MALLINFO = _mallinfo_function()


def _stack(frame) -> tuple[str, ...]:
    """The curvskel frames of a stack, outermost first, as ``module.function:line``."""
    out = []
    while frame is not None:
        code = frame.f_code
        if "curvskel" in code.co_filename:
            mod = Path(code.co_filename).stem
            out.append(f"{mod}.{code.co_name}:{frame.f_lineno}")
        frame = frame.f_back
    return tuple(reversed(out))


class Sampler(threading.Thread):
    def __init__(self, period: float):
        super().__init__(daemon=True)
        self.period = period
        self.main = threading.main_thread().ident
        self.samples: list[tuple[float, float, tuple]] = []
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            frame = sys._current_frames().get(self.main)
            self.samples.append((time.perf_counter(), _rss_mb(), _stack(frame), _malloc_live_mb()))
            time.sleep(self.period)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--k", type=int, default=30)
    ap.add_argument("--auto", action="store_true", help="automatic radius (no k)")
    ap.add_argument("--period", type=float, default=0.002)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--depth", type=int, default=2, help="timeline: curvskel frames shown")
    ap.add_argument("--min-mb", type=float, default=0.0, help="timeline: only runs above this Δ")
    args = ap.parse_args(argv)
    import curvskel

    kwargs = {} if args.auto else {"k": args.k}
    curvskel.analyze(make_sheet(N_WARMUP, seed=12345), **kwargs)
    pts = make_sheet(args.n, seed=0)
    gc.collect()
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    before = _status_mb("VmRSS")
    live_before = _malloc_live_mb()
    sampler = Sampler(args.period)
    sampler.start()
    t0 = time.perf_counter()
    a = curvskel.analyze(pts, **kwargs)
    wall = time.perf_counter() - t0
    sampler.stop.set()
    sampler.join()
    peak = _status_mb("VmHWM")
    print(f"curvskel {curvskel.__file__}")
    print(
        f"analyze({'' if args.auto else f'k={args.k}'}) on {args.n:,} points: {wall:.2f} s, "
        f"RSS before {before:.0f} MB, peak {peak:.0f} MB, Δpeak {peak - before:.0f} MB, "
        f"{len(sampler.samples)} samples, {a.n_deformations} deformation(s)"
    )
    print("timings:", {k: round(v, 3) for k, v in a.timings.items()})
    best: dict[str, tuple[float, tuple]] = {}
    for _, rss, stack, _ in sampler.samples:
        key = stack[-1] if stack else "(outside curvskel)"
        if key not in best or rss > best[key][0]:
            best[key] = (rss, stack)
    print(
        f"\nhighest sample of each innermost curvskel line (Δ MB over the RSS before), top {args.top}:"
    )
    for rss, stack in sorted(best.values(), key=lambda v: -v[0])[: args.top]:
        print(f"  {rss - before:6.0f}  {' > '.join(s for s in stack[1:])}")
    print(
        "\ntimeline (consecutive samples in the same curvskel function; RSS Δ MB first, min, max; "
        "malloc's live Δ MB max):"
    )
    runs: list[list] = []
    for t, r, stack, live in sampler.samples:
        key = " > ".join(stack[1 : 1 + args.depth]) if stack else ""
        if runs and runs[-1][0] == key:
            runs[-1][3] = min(runs[-1][3], r)
            runs[-1][4] = max(runs[-1][4], r)
            runs[-1][5] = max(runs[-1][5], live)
        else:
            runs.append([key, t, r, r, r, live])
    for key, t, first, lo, hi, live in runs:
        if hi - before > args.min_mb:
            print(
                f"  {t - t0:7.3f} s {first - before:6.0f} {lo - before:6.0f} {hi - before:6.0f} "
                f"{live - live_before:6.0f}  {key}"
            )
    rss = np.array([s[1] for s in sampler.samples])
    i = int(rss.argmax())
    print("\nsamples around the highest one:")
    for t, r, stack, live in sampler.samples[max(0, i - 40) : i + 15 : 5]:
        print(
            f"  {t - t0:7.3f} s {r - before:6.0f} {live - live_before:6.0f}  {stack[-1] if stack else ''}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
