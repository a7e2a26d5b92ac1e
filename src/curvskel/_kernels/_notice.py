"""Who hears of the process's first numba compilation (:mod:`.compiling` calls it).

Nothing here imports numba, so that the command line can ask for its notice
(``curvskel: compiling the fast kernels once ...``) before numba is loaded
and without loading it for a command that compiles nothing.
"""

from __future__ import annotations

__all__ = ["on_first_compile", "first_compile_callback"]

_callback: list = [None]


def on_first_compile(callback) -> None:
    """Call ``callback(seconds)`` when this process first compiles a kernel (``seconds``: what
    the run's compilation is expected to take, NaN when it cannot be told); None removes it. It runs inside numba's compiler lock: it must not call a kernel."""
    _callback[0] = callback


def first_compile_callback():
    """The callback :func:`on_first_compile` set, or None."""
    return _callback[0]
