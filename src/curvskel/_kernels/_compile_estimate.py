"""How long the compilation a run starts will take: the "about N s" of the first-run notice.

The estimate is the sum, over the kernels the run's path calls that numba's
cache does not hold, of each kernel's compile time:

- **the path's kernels**: :data:`._costs.PATHS`, measured by
  ``benchmarks/speed/bench_compile.py --costs`` (numba's compile events of each
  path's first run on an empty cache: kernel -> CPU seconds on the reference
  machine); the path is read from the call (:func:`path_of`: the paper's
  method, a reference, an organized frame with or without windows, an
  unstructured cloud, a sequence);
- **what the cache holds**: a kernel whose cache index numba would accept
  (same source stamp, same numba) is loaded, not compiled; the kernel compiling
  right now is counted whatever its index says (a new signature); a kernel
  whose numpy peer is expected to stand in (``stands_in``: :func:`._first_run.stands_in`) is
  not counted (on a large cloud it compiles after all: the estimate is short
  by its seconds);
- **a kernel's compile time on this installation**: the seconds it took here
  last time (:func:`record`, written after each call that compiled, in
  ``curvskel-compile-times.json`` beside the kernels' cache), else the
  reference seconds scaled by how this installation compared with the
  reference on the kernels it did record (the median ratio), else the
  reference seconds as they are.

Nothing here times anything: the estimate is arithmetic on those tables (tested
with made-up ones); the numbers come from the benchmark and from this
installation's own past compilations.
"""

from __future__ import annotations

import importlib
import json
import os
import statistics
from pathlib import Path

from ._costs import PATHS

__all__ = [
    "path_of",
    "kernels_of",
    "expected_seconds",
    "kernel_seconds",
    "missing",
    "record",
    "load_record",
    "RECORD",
]

#: The file, in the kernels' cache folder, of this installation's compile seconds per kernel.
RECORD = "curvskel-compile-times.json"


def path_of(func_name: str, args: tuple, kwargs: dict) -> str:
    """The :data:`PATHS` key of a call of ``analyze`` or ``analyze_sequence``."""
    if func_name == "analyze_sequence":
        return "sequence"
    if kwargs.get("method", "default") == "paper":
        return "paper"
    if kwargs.get("reference") is not None:
        return "sequence"
    data = args[0] if args else kwargs.get("data")
    organized = getattr(data, "organized", None)
    if organized is None:
        organized = getattr(data, "ndim", 0) == 3
    if organized:
        return "frame" if kwargs.get("window") is not None else "organized"
    return "cloud"


def kernels_of(path: str) -> dict[str, float]:
    """The reference compile CPU seconds of each kernel ``path`` calls (the cloud's for an
    unknown path)."""
    return PATHS.get(path, PATHS["cloud"])


def _dispatcher(name: str):
    module, attr = name.rsplit(".", 1)
    return getattr(importlib.import_module(module), attr)


def _is_cached(name: str) -> bool:
    """Whether numba's cache holds a kernel it would load (an index of this source and numba);
    False when it cannot be told."""
    try:
        return bool(_dispatcher(name)._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - no cache object, an unreadable index: it compiles
        return False


def missing(names, compiling: str | None = None, is_cached=_is_cached) -> list[str]:
    """The kernels of ``names`` numba will compile: those it holds no usable cache for, and
    ``compiling`` (the kernel whose compilation is starting)."""
    return [n for n in names if n == compiling or not is_cached(n)]


def _scale(rec: dict[str, float]) -> float:
    """This installation's compile seconds over the reference's, the median over the kernels
    it recorded; 1 when it recorded none of the reference's kernels."""
    ref: dict[str, list[float]] = {}
    for table in PATHS.values():
        for name, s in table.items():
            ref.setdefault(name, []).append(s)
    ratios = [rec[n] / statistics.mean(ref[n]) for n in rec if n in ref and rec[n] > 0]
    return statistics.median(ratios) if ratios else 1.0


def expected_seconds(
    path: str,
    compiling: str | None = None,
    rec: dict[str, float] | None = None,
    is_cached=_is_cached,
    stands_in=lambda name: False,
) -> float:
    """Seconds the kernels of ``path`` not in numba's cache will take to compile here
    (the module's rule); ``rec`` this installation's record (:func:`load_record` by default);
    ``stands_in(name)``: whether a peer is expected to run instead of the kernel."""
    table = kernels_of(path)
    rec = load_record() if rec is None else rec
    scale = _scale(rec)
    todo = [n for n in missing(table, compiling, is_cached) if n == compiling or not stands_in(n)]
    if compiling is not None and compiling not in table:
        todo.append(compiling)  # a kernel the table does not list: its own record, or a median one
    median = statistics.median(table.values()) if table else 0.5
    return sum(rec[n] if n in rec else table.get(n, median) * scale for n in todo)


def kernel_seconds(name: str, rec: dict[str, float] | None = None) -> float:
    """Seconds one kernel is expected to take to compile here (the module's rule for one kernel;
    NaN for a kernel no table lists)."""
    rec = load_record() if rec is None else rec
    if name in rec:
        return rec[name]
    ref = [table[name] for table in PATHS.values() if name in table]
    return statistics.mean(ref) * _scale(rec) if ref else float("nan")


def _record_path() -> Path | None:
    """The record's file: beside the cache of :mod:`.stats`' kernels (numba's cache folder for
    this package: ``NUMBA_CACHE_DIR`` or ``__pycache__``)."""
    try:
        from . import stats

        return Path(stats.bounds._cache._cache_path) / RECORD  # type: ignore[attr-defined]  # numba's private cache, untyped
    except Exception:  # noqa: BLE001 - no cache: nothing recorded
        return None


def load_record(path: Path | None = None) -> dict[str, float]:
    """This installation's compile seconds per kernel (empty when nothing was recorded)."""
    path = _record_path() if path is None else path
    if path is None:
        return {}
    try:
        rec = json.loads(path.read_text())
        return {str(k): float(v) for k, v in rec.items()}
    except Exception:  # noqa: BLE001 - absent, unreadable or foreign: start afresh
        return {}


#: Whether this process adds its compile seconds to the record (not the first run's background
#: warm-up: at the lowest priority its seconds are not what a run here waits for).
RECORDING = {"on": True}


def record(compiled: dict[str, float], path: Path | None = None) -> None:
    """Add ``compiled`` (kernel -> seconds it just took) to the record; best effort (a cache
    folder that cannot be written keeps no record). Written to a temporary file and renamed,
    so a reader never sees half of it."""
    path = _record_path() if path is None else path
    if path is None or not compiled or not RECORDING["on"]:
        return
    rec = load_record(path)
    rec.update(compiled)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(rec, indent=0, sort_keys=True))
        os.replace(tmp, path)
    except OSError:
        pass
