"""What the command line says on the terminal: notes, warnings, logging and the progress display.

One way for each: a note is one ``curvskel: …`` line on stderr, a warning one
``curvskel: warning: …`` line (both silenced by ``--quiet``), ``--verbose``
turns on the ``curvskel`` :mod:`logging` logger, and :class:`Progress` draws
one self-overwriting status line, only on a terminal and only once a run has
taken longer than ``PROGRESS_DELAY_S``.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
import warnings
from contextlib import contextmanager

import click

__all__ = [
    "note",
    "warn",
    "terminal",
    "set_quiet",
    "set_verbose",
    "verbose",
    "Terminated",
    "interrupted_by",
    "Progress",
    "PROGRESS_DELAY_S",
    "THIRD_PARTY_LOGGERS",
    "log",
]

#: A run shorter than this shows no progress display.
PROGRESS_DELAY_S = 2.0
_REDRAW_S = 0.5

log = logging.getLogger("curvskel")
_state = {"quiet": False}


def _one_line(message) -> str:
    from .io._common import one_line

    return one_line(message)


def note(message: str) -> None:
    """One ``curvskel: …`` line on stderr, unless ``--quiet``."""
    if not _state["quiet"]:
        click.echo(f"curvskel: {_one_line(message)}", err=True)


def warn(message: str) -> None:
    """One ``curvskel: warning: …`` line on stderr, unless ``--quiet``."""
    log.debug("warning: %s", message)
    if not _state["quiet"]:
        click.echo(f"curvskel: warning: {_one_line(message)}", err=True)


def _showwarning(message, category, filename, lineno, file=None, line=None):
    log.debug("%s from %s:%s", category.__name__, filename, lineno)
    text = str(message)
    seen = _state.setdefault("warned", set())
    if text not in seen:  # a sequence's frames warn alike: once a command, not once a frame
        seen.add(text)
        warn(text)


def set_quiet(ctx, param, value):
    """click callback of ``--quiet``: no notes, warnings or progress."""
    if value:
        _state["quiet"] = True
    return value


#: Loggers of the libraries curvskel reads and runs with: their lines (tifffile's
#: ``<TiffTag.fromfile> raised ...`` before curvskel's own one-line error) only with ``--verbose``.
THIRD_PARTY_LOGGERS = ("tifffile", "laspy", "distributed", "dask", "rosbags", "pye57", "plyfile")


def set_verbose(ctx, param, value):
    """click callback of ``--verbose``: the ``curvskel`` logger at INFO on stderr, and the
    libraries' own loggers as they are."""
    if value:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("curvskel: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        _state["handler"] = handler
        for name, level in _state.get("muted", {}).items():
            logging.getLogger(name).setLevel(level)
    return value


def verbose() -> bool:
    """Whether ``--verbose`` was given."""
    return "handler" in _state


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as a Ctrl-C is (work kept, a note), with exit status 143."""


def interrupted_by(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM behind ``exc``: itself, or what it was raised from (a library may wrap
    the interrupt its callback got); None when there is none."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _terminated(signum, frame):
    raise Terminated()


def _about(seconds: float) -> str:
    """``seconds`` as the notice says it: to the second below 10 s, to 5 s below a minute, then
    to the half minute (an estimate, not a measurement)."""
    if not seconds == seconds or seconds <= 0:  # NaN: no estimate
        return ""
    if seconds < 10:
        return f" (about {max(1, round(seconds))} s)"
    if seconds < 60:
        return f" (about {5 * round(seconds / 5)} s)"
    return f" (about {round(seconds / 30) / 2:g} min)"


def _compile_notice(seconds: float = float("nan"), stream=None) -> None:
    """The one line a first run shows on a terminal while numba compiles the kernels (called
    at the process's first compilation with the seconds it is expected to take,
    :mod:`curvskel._kernels.compiling`)."""
    stream = stream if stream is not None else sys.stderr
    isatty = getattr(stream, "isatty", None)
    if _state["quiet"] or not (isatty and isatty()):
        return
    # \r\x1b[K: over a progress line already drawn
    stream.write(
        f"\r\x1b[Kcurvskel: compiling the fast kernels once for this installation"
        f"{_about(seconds)}…\n"
    )
    stream.flush()


@contextmanager
def terminal():
    """Warnings as one line each, the libraries' loggers quiet, SIGTERM as an interrupt and the
    first run's compile notice, for one command; everything restored afterwards."""
    import signal

    from ._kernels._notice import on_first_compile

    saved = warnings.showwarning
    warnings.showwarning = _showwarning
    _state["quiet"] = False
    _state["warned"] = set()
    _state["muted"] = {name: logging.getLogger(name).level for name in THIRD_PARTY_LOGGERS}
    for name in THIRD_PARTY_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    on_term = None
    if (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    ):
        on_term = signal.signal(signal.SIGTERM, _terminated)
    on_first_compile(_compile_notice)
    try:
        yield
    finally:
        on_first_compile(None)
        if on_term is not None:
            signal.signal(signal.SIGTERM, on_term)
        warnings.showwarning = saved
        _state["quiet"] = False
        for name, level in _state.pop("muted", {}).items():
            logging.getLogger(name).setLevel(level)
        handler = _state.pop("handler", None)
        if handler is not None:
            log.removeHandler(handler)
            log.setLevel(logging.NOTSET)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds >= 60 else f"{seconds} s"


class Progress:
    """One status line on stderr: stage, frames done, percent and time left.

    Drawn only when stderr is a terminal, ``--quiet`` is off and the run has
    lasted ``PROGRESS_DELAY_S``; a background thread keeps the elapsed time
    moving while one long step (one large cloud) runs. Nothing at all is
    written when stderr is a file or a pipe.
    """

    def __init__(self, total: int | None = None, *, unit: str = "frames", stream=None):
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = not _state["quiet"] and bool(isatty and isatty())
        self.total, self.unit, self.done, self.stage = total, unit, 0, ""
        self.start = time.monotonic()
        self.first: tuple[float, int] | None = (
            None  # when the first counted step began (time left from the steps since)
        )
        self._drawn = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Progress:
        if self.enabled:
            self._thread = threading.Thread(target=self._tick, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            if self._drawn:
                self.stream.write("\r\x1b[K")
                self.stream.flush()

    def set(self, stage: str | None = None, done: int | None = None) -> None:
        """Report the current stage and / or the count of steps done."""
        with self._lock:
            if stage is not None:
                self.stage = stage
            if done is not None:
                if self.first is None:
                    self.first = (time.monotonic(), done)
                self.done = done
        self._draw()

    def line(self) -> str:
        """The status text (also what tests read)."""
        elapsed = time.monotonic() - self.start
        parts = [self.stage or "working"]
        if self.total:
            parts.append(f"{self.done}/{self.total} {self.unit} ({100 * self.done // self.total}%)")
        parts.append(_clock(elapsed))
        if self.total and self.first is not None and self.done > self.first[1]:
            t0, d0 = self.first
            rate = (time.monotonic() - t0) / (self.done - d0)
            parts.append(f"about {_clock(rate * (self.total - self.done))} left")
        return " · ".join(parts)

    def _draw(self) -> None:
        if not self.enabled or time.monotonic() - self.start < PROGRESS_DELAY_S:
            return
        with self._lock:
            self.stream.write("\r\x1b[K" + self.line())
            self.stream.flush()
            self._drawn = True

    def _tick(self) -> None:
        while not self._stop.wait(_REDRAW_S):
            self._draw()


def note_replaced(stage) -> None:
    """Notes on what staging a result replaced or cleaned up (a :class:`~curvskel.io._atomic.StagedResult`)."""
    for p in getattr(stage, "completed", ()):
        note(f"moved in the whole result of an interrupted run's commit ({p.name}) before writing")
    for p in stage.removed_stale:
        note(f"removed {p}, left by an interrupted run")
    if stage.replaced:
        note(f"replaced the earlier result in {stage.out} ({', '.join(stage.replaced)})")
