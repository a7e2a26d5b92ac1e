"""One writer per result folder: an advisory ``fcntl.flock`` on ``DIR/.curvskel.lock``.

The kernel releases the lock when its process dies (kill -9 included), so a
lock is never stale; the file only says who holds it. A process may take the
lock on a folder it already holds from the same thread again (a sequence run
holds its folder while its staging is committed); another thread of the same
process is a second writer, as another process is.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import socket
import sys
import threading
import time
from pathlib import Path

from ..errors import OutputError

__all__ = ["LOCK_FILE", "FolderLock", "host_tag"]

#: The lock file inside a locked result folder (removed when the lock is released).
LOCK_FILE = ".curvskel.lock"

_held: dict[str, list] = {}  # resolved folder -> [fd, depth, thread id]
_held_lock = threading.Lock()


def host_tag() -> str:
    """This host's name as it goes into file names: letters, digits and dots, at most 32."""
    return re.sub(r"[^A-Za-z0-9.]", "", socket.gethostname())[:32] or "host"


def _holder(path: Path) -> str:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(doc["started"]))
        return f"process {doc['pid']} on {doc['host']} ({doc['command']}, since {since})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


class FolderLock:
    """The exclusive lock on result folder ``out``, held until :meth:`release` (or death).

    Raises :class:`~curvskel.errors.OutputError` naming the holder when
    another process (or thread) holds it. On first acquisition in this
    process, ``on_acquire(out)`` runs with the lock held (the recovery of an
    interrupted commit). With ``created`` (the caller made ``out`` for this
    run), the last release removes ``out`` if nothing was written into it.
    """

    def __init__(self, out, *, on_acquire=None, created: bool = False):
        self.out = Path(out)
        self.key = str(self.out.resolve())
        self._released = False
        with _held_lock:
            entry = _held.get(self.key)
            if entry is not None:
                if entry[2] != threading.get_ident():
                    raise OutputError(
                        f"--out {str(self.out)!r} is being written by another thread of this "
                        "process; give each writer its own output folder"
                    )
                entry[1] += 1
                return
            fd = self._take()
            _held[self.key] = [fd, 1, threading.get_ident(), created]
        if on_acquire is not None:
            try:
                on_acquire(self.out)
            except BaseException:
                self.release()
                raise

    def _take(self) -> int:
        path = self.out / LOCK_FILE
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise OutputError(
                    f"--out {str(self.out)!r} is being written by {_holder(path)}; wait for it "
                    "to finish, or give another --out"
                ) from None
            except BaseException:
                os.close(fd)
                raise
            try:  # the holder we waited on may have removed the file we opened: lock the one there now
                same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        doc = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.time(),
            "command": " ".join(["curvskel", *sys.argv[1:]])[:300],
        }
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(doc).encode())
        return fd

    def release(self) -> None:
        """Give the lock back (the last release of this process removes the lock file)."""
        if self._released:
            return
        self._released = True
        with _held_lock:
            entry = _held.get(self.key)
            if entry is None:
                return
            entry[1] -= 1
            if entry[1] > 0:
                return
            del _held[self.key]
            try:  # removed while still locked: a run starting now makes and locks a new file
                os.unlink(self.out / LOCK_FILE)
            except OSError:
                pass
            os.close(entry[0])
            if entry[3]:  # made for a run that wrote nothing: no empty folder is left behind
                try:
                    self.out.rmdir()
                except OSError:
                    pass

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
