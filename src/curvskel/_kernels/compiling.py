"""numba's compilation, timed apart from the method's time.

numba compiles a kernel the first time it is called with a new signature and
keeps the machine code in its cache (``cache=True``: ``__pycache__`` beside
the sources, or ``NUMBA_CACHE_DIR``), so a new installation's first run
compiles and every later one loads. This module listens to numba's own
``numba:compile`` events (fired around a real compilation only, never around
a load from the cache) and to its compiler lock, and keeps, per thread, the
seconds of every hold of the lock in which a kernel compiled (a kernel's
callees compile inside its event; numba writes it to its cache before it lets
the lock go):

- :func:`compile_seconds`: this thread's compilation so far;
- :func:`method_clock`: ``perf_counter()`` less that, the clock the stage
  timings read, so that no recorded stage time includes compilation;
- :func:`records_compile_time`: a decorator recording a call's compilation in
  its result's ``compile_s``;
- :func:`on_first_compile`: a callback for the first compilation of the
  process (the command line's one-line notice), given the seconds the run's
  compilation is expected to take (:mod:`._compile_estimate`);
- :func:`compiled`: every outermost compilation so far (kernel, signature,
  seconds), for the benchmark and ``curvskel warmup``.

What a first run compiles is kept small by three rules the kernels follow
(measured in ``benchmarks/speed/bench_compile.md``):

- **A parallel loop's body is a call.** numba types a ``prange`` body twice (in
  the kernel, and again in the threads' function it outlines, where the loop
  index is ``uint64``) and runs its parallel passes over all of it; a heavy
  body lives in a serial ``*_task`` kernel called as ``task(np.int64(i), ...)``,
  whose int64 index finds the signature compiled the first time (the k-NN
  search: 12.8 s of compilation before, 9.0 s after).
- **parallel=True only where the threads pay**: the passes over every point or
  pixel (radius and k-NN moments, octree rows, pixel windows); light passes
  (bounds, cell keys, row copies, class counts, probe rows) are serial, a few
  milliseconds at a million points, where the parallel form cost up to 3 s more
  to compile.
- **Plain loops over numba's array methods** where one call site would compile a
  large generic implementation: a slice assignment (its shape check and message,
  2.5 s), ``searchsorted`` (one :func:`~curvskel._kernels.cellgrid.first_at_least`
  for every caller), a column's ``min``/``max``, a sum over an axis; and one
  index dtype per kernel (``grow_mask``'s scratch fronts).
- **No kernel where numpy does the work as fast** at the sizes analysed (10 k,
  300 k and 1 M points, measured both ways): a cloud's finite rows, a grid's
  extent (numpy's contiguous column minima and maxima beat the compiled pass)
  and the octree's point degrees are numpy, each 0.2-1.5 s less to compile. The
  compiled column means, row copy, edge-class counts and the median's upper
  neighbour stay: numpy was 1.4-4 times slower there, and they run on every
  grid or graph of a million-point cloud (a warm analysis 13-19 % slower in CPU
  with all of them numpy).
- **Scalars, not small arrays**, in a kernel's arithmetic: numba types and
  lowers every element access apart (the Jacobi eigen-solver on nine scalars
  instead of 3 x 3 arrays: the same bits, 1.30 -> 1.04 CPU s).
"""

from __future__ import annotations

import dataclasses
import functools
import threading
import time

import numba.core.event as _event

from ._notice import first_compile_callback, on_first_compile

__all__ = [
    "compile_seconds",
    "method_clock",
    "records_compile_time",
    "on_first_compile",
    "compiled",
]

_local = threading.local()
_lock = threading.Lock()
_log: list[tuple[str, str, float, float]] = []
_first: dict = {"fired": False}


def _name(dispatcher) -> str:
    f = dispatcher.py_func
    return f"{f.__module__}.{f.__qualname__}"


class _Compiles(_event.Listener):
    """Outermost ``numba:compile`` events of each thread: the log, the first one's notice."""

    def on_start(self, event):
        depth = getattr(_local, "depth", 0)
        _local.depth = depth + 1
        if depth == 0:
            _local.start, _local.cpu = time.perf_counter(), time.thread_time()
            if not _first["fired"]:
                with _lock:
                    fire, _first["fired"] = not _first["fired"], True
                callback = first_compile_callback()
                if fire and callback is not None:
                    callback(_expected(event))
                    now = time.perf_counter()
                    # Not compilation
                    _local.notice = getattr(_local, "notice", 0.0) + now - _local.start
                    _local.start, _local.cpu = now, time.thread_time()

    def on_end(self, event):
        _local.depth -= 1
        if _local.depth == 0:
            seconds, cpu = time.perf_counter() - _local.start, time.thread_time() - _local.cpu
            if getattr(_local, "lock_depth", 0) > 0:
                _local.compiled = True  # the lock's span is counted when it ends
            else:  # (numba compiles under its lock: never seen, kept for safety)
                _local.total = getattr(_local, "total", 0.0) + seconds
            data = event.data or {}
            with _lock:
                _log.append(
                    (
                        _name(data["dispatcher"]) if "dispatcher" in data else "?",
                        str(data.get("args", "")),
                        seconds,
                        cpu,
                    )
                )


class _LockSpans(_event.Listener):
    """Outermost holds of numba's compiler lock in each thread. numba takes it to load a
    kernel from its cache too (every run: not compilation); a hold in which a kernel compiled
    counts whole: the compilation, numba writing it to its cache, and a wait for another
    thread's compilation."""

    def on_start(self, event):
        depth = getattr(_local, "lock_depth", 0)
        _local.lock_depth = depth + 1
        if depth == 0:
            _local.lock_start, _local.compiled, _local.notice = time.perf_counter(), False, 0.0

    def on_end(self, event):
        _local.lock_depth -= 1
        if _local.lock_depth == 0 and _local.compiled:
            _local.total = (
                getattr(_local, "total", 0.0)
                + time.perf_counter()
                - _local.lock_start
                - _local.notice
            )


def _expected(event) -> float:
    """Seconds the compilation starting with ``event`` is expected to take (:mod:`._compile_estimate`)."""
    from . import _compile_estimate, _first_run

    try:
        data = event.data or {}
        name = _name(data["dispatcher"]) if "dispatcher" in data else None
        return _compile_estimate.expected_seconds(
            getattr(_local, "path", None) or "cloud", compiling=name, stands_in=_first_run.stands_in
        )
    except Exception:  # noqa: BLE001 - an estimate must never stop a run
        return float("nan")


_event.register("numba:compile", _Compiles())
_event.register("numba:compiler_lock", _LockSpans())


def compile_seconds() -> float:
    """Seconds this thread has spent compiling numba kernels: its holds of numba's compiler
    lock in which a kernel compiled (the kernel and its callees, writing them to numba's
    cache)."""
    return getattr(_local, "total", 0.0)


def method_clock() -> float:
    """``time.perf_counter()`` less this thread's compilation so far: the difference of two
    readings is the time between them without the kernels compiled in it."""
    return time.perf_counter() - compile_seconds()


def records_compile_time(func):
    """Decorator: the result ``func`` returns (a dataclass with a ``compile_s`` field) gets the
    seconds compiled during the call in it (the call's own stage timings, read on
    :func:`method_clock`, leave them out)."""

    from . import _compile_estimate

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        outer = getattr(_local, "path", None) is None
        if outer:  # the path the first-run notice estimates (an inner call keeps the outer's)
            _local.path = _compile_estimate.path_of(func.__name__, args, kwargs)
        start, logged = compile_seconds(), len(_log)
        try:
            result = func(*args, **kwargs)
        finally:
            if outer:
                _local.path = None
        if outer and len(_log) > logged:  # this installation's compile seconds, for later estimates
            seconds: dict[str, float] = {}
            for name, _args, s, _cpu in compiled()[logged:]:
                seconds[name] = seconds.get(name, 0.0) + s
            _compile_estimate.record(seconds)
        return dataclasses.replace(result, compile_s=compile_seconds() - start)

    return wrapper


def compiled() -> list[tuple[str, str, float, float]]:
    """Every outermost compilation of the process so far, in order: (kernel's qualified name,
    its argument types, seconds, this thread's CPU seconds: what a busy machine's other
    work leaves out)."""
    with _lock:
        return list(_log)
