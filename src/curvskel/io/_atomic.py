"""Writing files and result folders so that readers see the old one or the whole new one, never a part."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

from ._lock import FolderLock, host_tag

__all__ = [
    "atomic_write",
    "StagedResult",
    "hold",
    "recover",
    "recovered",
    "stale_folders",
    "replaced_inputs",
    "folder_bytes",
    "safe_name",
    "name_limit",
    "child",
    "RESULT_NAMES",
    "MANIFESTS",
    "TMP_PREFIX",
    "TRASH_PREFIX",
    "PART_PREFIX",
    "COMMIT_FILE",
    "SPACE_ERRNOS",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path, write, *, text: bool = False, sync: bool = False) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then move it over ``path``.

    The file gets the permissions a plain ``open`` would give (0666 less the
    umask), unlike ``mkstemp``'s private 0600. On any error or interrupt the
    temporary file is removed and ``path`` is left as it was; the error
    propagates. The temporary name is short (``PART_PREFIX`` and 8
    characters) whatever ``path``'s, so any name the file system takes can
    be written, and a killed run's part is known by its prefix. With
    ``sync``, the file reaches the disk before it replaces ``path``.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent if str(path.parent) else ".", prefix=PART_PREFIX, suffix=".tmp"
    )
    try:
        with (
            os.fdopen(fd, "w", encoding="utf-8", newline="") if text else os.fdopen(fd, "wb")
        ) as fh:
            write(fh)
            if sync:
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# --- result folders: whole or absent -----------------------------------------------------------

#: Every name a curvskel result may have in its folder. Writing a new result
#: into a folder replaces all of these that are there (no stale report.html
#: beside new results); anything else in the folder is left alone.
RESULT_NAMES = (
    "analysis.json",
    "points.npz",
    "points.ply",
    "points.las",
    "points.laz",
    "report.html",
    "sequence.json",
    "sequence.csv",
    "sequence_report.html",
    "frames",
    "evaluation.json",
    "sweep.json",
    "sweep.csv",
    "deformations.geojson",
    "deformations.prj",
    "outlines.csv",
)
#: The files that say "a result is here". They move in last and out first, so
#: whenever one is present, the rest of its result is too.
MANIFESTS = ("analysis.json", "sequence.json", "sweep.json")
#: Staging folders inside the output folder: ``.curvskel-tmp-<host>-<pid>-<random>``.
TMP_PREFIX = ".curvskel-tmp-"
#: A staging folder whose result has been moved in (or given up): removed by whoever sees it.
TRASH_PREFIX = ".curvskel-trash-"
#: Temporary files of :func:`atomic_write` (short, whatever the target's name).
PART_PREFIX = ".curvskel-part-"
#: In a staging folder: the commit's plan, written (atomically) once the new result is whole.
#: From then on the staging folder is rolled forward, never removed before its result is in.
COMMIT_FILE = "commit.json"
#: In a staging folder during a commit: the earlier result moved out of the way.
OLD_DIR = "old"
#: Errors of a full disk or a file-size limit: the work staged so far is kept.
SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})

#: Staging folders this process is using.
_ACTIVE: set[str] = set()


def _in_use(folder: Path) -> bool:
    """Whether this process uses ``folder``; with the folder's lock held, no other process can."""
    return str(folder.resolve()) in _ACTIVE


def stale_folders(out) -> list[Path]:
    """Staging folders in ``out`` no run is using (their runs were killed or crashed), oldest first.

    Only meaningful with ``out``'s :class:`~curvskel.io._lock.FolderLock` held: every writer holds
    it while it stages, so a staging folder not in use by this process has no live owner, whatever
    the process id in its name now belongs to.
    """
    out = Path(out)
    if not out.is_dir():
        return []
    found = [
        p
        for p in out.iterdir()
        if p.name.startswith(TMP_PREFIX) and p.is_dir() and not p.is_symlink() and not _in_use(p)
    ]
    return sorted(found, key=lambda p: p.stat().st_mtime)


def _manifests_first(name: str) -> tuple[int, str]:
    return (0 if name in MANIFESTS else 1, name)


def _roll_forward(out: Path, stage: Path) -> list[str]:
    """Finish the commit planned in ``stage/COMMIT_FILE``: every step is idempotent, so this is both
    the commit and its recovery after a kill at any point of it; returns the earlier names replaced."""
    plan = json.loads((stage / COMMIT_FILE).read_text(encoding="utf-8"))
    new, old = plan["new"], plan["old"]
    trash = stage / OLD_DIR
    if old and not os.path.isdir(trash):
        os.mkdir(trash)
    for name in sorted(
        old, key=_manifests_first
    ):  # manifests first: the old result stops being one first
        # out/name is the old one unless the new one (no longer in the stage) has moved in already
        if os.path.lexists(out / name) and (name not in new or os.path.lexists(stage / name)):
            os.replace(out / name, trash / name)
    for name in sorted(
        new, key=_manifests_first, reverse=True
    ):  # manifests last: whole once it is one
        if os.path.lexists(stage / name):
            os.replace(stage / name, out / name)
    done = out / (TRASH_PREFIX + stage.name[len(TMP_PREFIX) :])
    os.replace(stage, done)
    shutil.rmtree(done, ignore_errors=True)
    return old


def recover(out) -> dict[str, list[Path]]:
    """Put ``out`` in order after interrupted runs (with its lock held): roll every commit that was
    under way forward, remove what was already superseded, keep unfinished staging folders.

    Returns ``{"completed": [...], "removed": [...]}``: the staging folders whose commit was
    finished, and the leftovers (``TRASH_PREFIX`` folders, ``PART_PREFIX`` files) removed.
    """
    out = Path(out)
    done: dict[str, list[Path]] = {"completed": [], "removed": []}
    if not out.is_dir():
        return done
    for p in sorted(out.iterdir()):
        if p.name.startswith(TRASH_PREFIX) or (p.name.startswith(PART_PREFIX) and not p.is_dir()):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)
            done["removed"].append(p)
    for p in stale_folders(out):
        if (p / COMMIT_FILE).is_file():
            _roll_forward(out, p)
            done["completed"].append(p)
        elif _LEGACY_OLD.fullmatch(p.name[len(TMP_PREFIX) :]):
            _roll_back_legacy(out, p)
            done["completed"].append(p)
    return done


#: An earlier version's commit moved the old result into ``.curvskel-tmp-<pid>-old-<random>`` first.
_LEGACY_OLD = re.compile(r"\d+-old-\w+")


def _roll_back_legacy(out: Path, trash: Path) -> None:
    """An earlier version's commit killed midway: without a manifest in ``out`` the new result was not
    whole yet, so the old one (in ``trash``) goes back; with one, the old one was superseded."""
    if not any(os.path.lexists(out / m) for m in MANIFESTS):
        for name in sorted(os.listdir(trash), key=_manifests_first, reverse=True):
            if name not in RESULT_NAMES:
                continue
            if os.path.isdir(out / name) and not os.path.islink(out / name):
                shutil.rmtree(out / name)  # a part of the new result that had moved in
            os.replace(trash / name, out / name)
    done = out / (TRASH_PREFIX + trash.name[len(TMP_PREFIX) :])
    os.replace(trash, done)
    shutil.rmtree(done, ignore_errors=True)


def hold(out) -> FolderLock:
    """The lock on result folder ``out`` (created if missing), interrupted commits recovered."""
    created = not os.path.lexists(out)
    Path(out).mkdir(parents=True, exist_ok=True)
    return FolderLock(out, on_acquire=_recover_noted, created=created)


def _recover_noted(out: Path) -> None:
    # This holding's, not an earlier one's
    _RECOVERED[str(out.resolve())] = recover(out)["completed"]


#: Staging folders whose interrupted commit was finished when this process last took the folder's lock.
_RECOVERED: dict[str, list[Path]] = {}


def recovered(out) -> list[Path]:
    """The staging folders of ``out`` whose interrupted commit this process has completed."""
    return list(_RECOVERED.get(str(Path(out).resolve()), []))


def folder_bytes(folder) -> int:
    """Bytes of the files under ``folder`` (0 when it is gone)."""
    total = 0
    for root, _, files in os.walk(folder):
        for f in files:
            try:
                total += os.lstat(os.path.join(root, f)).st_size
            except OSError:
                pass
    return total


class StagedResult:
    """A result built in a staging folder inside ``out`` and moved in whole.

    Use as a context manager: write the files into :attr:`path`; on a clean
    exit :meth:`commit` replaces every earlier result file in ``out`` (see
    ``RESULT_NAMES``) by the new ones, on an exception the staging folder is
    removed and ``out`` is left as it was (unless :attr:`keep` was set, as a
    resumable sequence does on Ctrl-C or a full disk).

    The folder's lock (:class:`~curvskel.io._lock.FolderLock`) is held from
    the start to the end of the commit, so one writer at a time stages into
    ``out``. The commit writes its plan (``COMMIT_FILE``) into the staging
    folder first: from then on the new result is whole, and a commit cut
    short at any instruction (kill -9, power) is finished by the next writer
    that takes the lock (:func:`recover`). Staging folders of dead runs
    without a plan (unfinished runs) are removed only once a new result has
    replaced what they would have given.

    Attributes
    ----------
    out : Path
    path : Path
        The staging folder, ``out/.curvskel-tmp-<host>-<pid>-<random>``.
    replaced : list of str
        After the commit: the names of the earlier result that were replaced.
    removed_stale : list of Path
        After the commit: the dead runs' unfinished staging folders it superseded and removed.
    completed : list of Path
        Interrupted commits into ``out`` that this process finished (when it took the lock).
    keep : bool
        Leave the staging folder in place on an exception (for ``--resume``).
    """

    def __init__(self, out, *, adopt: Path | None = None):
        self.out = Path(out)
        self.replaced: list[str] = []
        self.removed_stale: list[Path] = []
        self.keep = False
        self._lock = hold(self.out)
        try:
            self.completed = recovered(self.out)
            self.path = Path(
                tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{host_tag()}-{os.getpid()}-", dir=self.out)
            )
            if adopt is not None:  # a resumed run takes the folder over under its own name
                os.rmdir(self.path)
                os.replace(adopt, self.path)
            _ACTIVE.add(str(self.path.resolve()))
        except BaseException:
            self._lock.release()
            raise

    def __enter__(self) -> StagedResult:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        elif self.keep:
            self.release()
        else:
            self.discard()

    def discard(self) -> None:
        """Give the staging folder up; one whose commit had begun is finished instead (it may hold the
        only whole result)."""
        try:
            if (self.path / COMMIT_FILE).is_file():
                self.replaced = _roll_forward(self.out, self.path)
            else:
                shutil.rmtree(self.path, ignore_errors=True)
        finally:
            self.release()  # the lock's last release removes an --out made for this run, if empty

    def release(self) -> None:
        """Stop using the staging folder (kept for a resume: the next run may take it) and the lock."""
        _ACTIVE.discard(str(self.path.resolve()))
        self._lock.release()

    def commit(self) -> list[str]:
        """Move the new result in, replacing the earlier one; returns the names replaced."""
        try:
            new = [p.name for p in self.path.iterdir() if p.name in RESULT_NAMES]
            old = [n for n in RESULT_NAMES if os.path.lexists(self.out / n)]
            atomic_write(
                self.path / COMMIT_FILE,
                lambda fh: fh.write(json.dumps({"new": new, "old": old})),
                text=True,
                sync=True,
            )
            self.replaced = _roll_forward(self.out, self.path)
            # unfinished runs' staging: what they would have given is superseded now
            for p in stale_folders(self.out):
                if p != self.path and not (p / COMMIT_FILE).exists():
                    shutil.rmtree(p, ignore_errors=True)
                    self.removed_stale.append(p)
        finally:
            self.release()
        return self.replaced


def name_limit(folder) -> int:
    """The longest file name, in bytes, the file system of ``folder`` takes (255 where it does not say)."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def safe_name(name: str, *, limit: int = 255) -> str:
    """``name`` made one harmless entry of a folder: not empty, ``.`` or ``..``, no separator or NUL,
    not one of curvskel's own hidden names, and at most ``limit`` bytes (a longer one is cut and ends
    in a hash of the whole, so that different long names stay different)."""
    name = name.replace("/", "_").replace(os.sep, "_").replace("\0", "_")
    if name in ("", ".", ".."):
        name = "input"
    if name.startswith(".curvskel"):
        name = "_" + name[1:]
    raw = name.encode("utf-8", "surrogateescape")
    if len(raw) > limit:
        import hashlib

        tag = "-" + hashlib.sha256(raw).hexdigest()[:16]
        name = raw[: limit - len(tag)].decode("utf-8", "ignore") + tag
    return name


def child(out, name: str) -> Path:
    """``out/name`` for a name curvskel chose (a batch input's folder, ``tasks``): refused unless one
    plain entry of ``out``; a symlink there is removed, so what is written replaces it and never
    lands where it points."""
    if name in ("", ".", "..") or "/" in name or os.sep in name or "\0" in name:
        raise ValueError(f"{name!r} is not a name inside the output folder")
    p = Path(out) / name
    if p.is_symlink():
        p.unlink()
    return p


def inside(path, folder) -> bool:
    """Whether ``path`` is ``folder`` or lies inside it (after resolving links)."""
    p, f = Path(path).resolve(), Path(folder).resolve()
    return p == f or f in p.parents


def replaced_inputs(out, inputs) -> tuple[str, str] | None:
    """The first (input, result name) where writing a result into ``out`` would replace an input."""
    for given in inputs:
        for name in RESULT_NAMES:
            if inside(given, Path(out) / name):
                return str(given), name
    return None
