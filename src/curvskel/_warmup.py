"""Compile, once, every kernel a typical run needs: :func:`warmup` (``curvskel warmup``).

numba compiles a kernel at its first call and keeps the machine code in its
cache (``NUMBA_CACHE_DIR``, else ``__pycache__`` beside the installed sources),
so an installation's first analysis compiles and every later one loads
(``benchmarks/speed/bench_compile.md``). :func:`warmup` pays that at a moment of the
user's choosing (after ``pip install``, in a container's build, at a Dask
worker's start) by analysing small built-in scenes along the paths real runs
take: the kernels compile with the very signatures a real cloud calls them
with (an index dtype, a layout, a flag), not from a list that could drift from
the code. With a warm cache it loads the kernels and returns in about a second.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np

__all__ = ["warmup"]


def _frame(h: int = 120, w: int = 160, rng: int = 0) -> np.ndarray:
    """An organized (h, w, 3) depth frame: a plane 0.5 m from a pinhole camera with a dent 8 mm
    deep, 0.5 mm of depth noise, and a corner of invalid (NaN) pixels."""
    gen = np.random.default_rng(rng)
    f = 0.9 * w
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rx, ry = (u - w / 2) / f, (v - h / 2) / f
    z = 0.5 + 0.008 * np.exp(-((rx * 0.5) ** 2 + (ry * 0.5) ** 2) / (2 * 0.025**2))
    z = z + gen.normal(0.0, 0.0005, z.shape)
    pts = np.stack([rx * z, ry * z, z], axis=-1)
    pts[: h // 8, : w // 8] = np.nan
    return pts


def _sheet():
    from .simulate import dented_sheet  # numpy only: no simulator kernel compiles

    return dented_sheet(size=(0.1, 0.1), spacing=0.002, rng=0).cloud


def _steps() -> list[tuple[str, Callable[[], object]]]:
    # the sequence paths through analyze() with a reference frame, not analyze_sequence: the
    # same kernels, and no import of the sequence package (whose Dask side calls warmup)
    from .core.pipeline import analyze

    up = (0.0, 0.0, 1.0)
    return [
        ("an unstructured cloud", lambda: analyze(_sheet(), up=up)),
        ("k nearest neighbours", lambda: analyze(_sheet(), up=up, k=30)),
        ("an organized frame", lambda: analyze(_frame())),
        ("an organized frame, window auto", lambda: analyze(_frame(), window="auto")),
        (
            "a frame against a reference frame",
            lambda: analyze(_frame(rng=2), reference=_frame(rng=1)),
        ),
        (
            "a frame against a reference frame, window auto",
            lambda: analyze(_frame(rng=2), reference=_frame(rng=1), window="auto"),
        ),
        ("the paper's method", lambda: analyze(_sheet(), up=up, method="paper")),
    ]


def warmup(*, on_step: Callable[[int, int, str], None] | None = None) -> dict:
    """Compile (or load from numba's cache) every kernel a typical run needs.

    Parameters
    ----------
    on_step : callable, optional
        ``on_step(i, n, label)`` before each of the ``n`` steps (a progress line).

    Returns
    -------
    dict
        ``kernels``: how many kernel signatures this call compiled (0 with a warm
        cache), ``compile_s``: the seconds spent compiling them, ``seconds``: the
        whole call.

    Examples
    --------
    >>> import curvskel
    >>> record = curvskel.warmup()
    >>> sorted(record)
    ['compile_s', 'kernels', 'seconds']
    """
    from ._kernels import compiling
    from ._kernels._first_run import kernels_only

    t0 = time.perf_counter()
    c0, n0 = compiling.compile_seconds(), len(compiling.compiled())
    steps = _steps()
    with (
        warnings.catch_warnings(),
        kernels_only(),
    ):  # built-in scenes: their notes are no news; no peers
        warnings.simplefilter("ignore")
        for i, (label, run) in enumerate(steps):
            if on_step is not None:
                on_step(i, len(steps), label)
            run()
    return {
        "kernels": len(compiling.compiled()) - n0,
        "compile_s": compiling.compile_seconds() - c0,
        "seconds": time.perf_counter() - t0,
    }


def background_warmup(folder) -> None:
    """The first run's background process (:mod:`curvskel._kernels._first_run`), holding its lock in
    ``folder``: :func:`warmup`, and what it did written to the record beside the lock."""
    import json
    import os
    from pathlib import Path

    from ._kernels import _compile_estimate
    from ._kernels._first_run import RECORD

    _compile_estimate.RECORDING["on"] = False  # nice'd seconds are not what a run here waits for
    folder = Path(folder)
    t0, c0 = time.time(), time.process_time()
    record = warmup()
    record.update(
        started=t0, seconds=time.time() - t0, cpu_s=time.process_time() - c0, pid=os.getpid()
    )
    tmp = folder / f".{RECORD}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(record))
    os.replace(tmp, folder / RECORD)
