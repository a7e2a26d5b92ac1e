"""How the ``curvskel`` console script's process starts (private).

What only the script's own, short-lived process may do, never a library call
in someone else's program: keep the cycle collector from walking the
imported modules again and again.
"""

from __future__ import annotations

import gc

__all__ = ["freeze_imports"]

#: The commands that analyse clouds: their process imports numba, numpy and scipy's graph code.
_ANALYSING = frozenset({"analyze", "sequence", "batch", "sweep", "demo", "warmup", "watch"})


def freeze_imports(argv) -> bool:
    """For a command of ``_ANALYSING`` (not its ``--help``), import what every analysis needs
    with the garbage collector off, then move it out of the collector's reach (``gc.freeze``).

    Python's cycle collector walks every tracked object in each of its full passes; once
    numba, numpy and scipy are imported that is ~120 000 objects and ~0.07 s a pass, and a
    10 000-point ``analyze`` spent ~0.13 s of its ~1.2 s in the collector, ~0.02 s once the
    imported modules, functions and types (which live as long as the process) are frozen
    (``benchmarks/speed/bench_startup.md``). Those imports leave almost no garbage (~900 objects).

    Only for the console script's own process (:func:`curvskel.cli.console`):
    :func:`curvskel.cli.main` called from Python leaves the caller's collector alone.
    Returns whether it froze.
    """
    argv = list(argv)
    if not argv or argv[0] not in _ANALYSING or "-h" in argv or "--help" in argv:
        return False
    gc.disable()
    try:
        from . import io  # noqa: F401  numba, numpy
        from .core import pipeline  # noqa: F401  scipy.sparse and every kernel's module
    except ImportError:  # a broken install: main() reports it in one line
        pass
    finally:
        gc.freeze()
        gc.enable()
    return True
