"""A first run that does not wait for numba: numpy peers of the costliest kernels while numba's
cache does not hold them, and the kernels compiled for the next run in the background.

numba compiles a kernel at its first call (``benchmarks/speed/bench_compile.md``:
the k-NN search with its eigen-solver alone takes 8-9 CPU seconds to type and
optimise, five times a warm analysis of a 10 000-point cloud). A kernel with a
numpy peer (the same algorithm, bit for bit the kernel's results, tested
against it) is run as that peer when all of these hold (:func:`use_peer`, called where the
kernel is; the peers and their kernels: :data:`PEER_S_PER_ROW`, in :mod:`.knn_numpy`,
:mod:`.window_numpy`, :mod:`.moments_numpy`, :mod:`.voxelgraph_numpy`, :mod:`.graph_numpy`,
:mod:`.raster_numpy`, :mod:`.pixelgraph_numpy` and :mod:`.cells_numpy`):

- numba's cache holds no version of it numba would load (the index of this
  source and this numba: :func:`._compile_estimate.missing`), and this process
  has not compiled or loaded it;
- the peer is expected to finish before the kernel would have compiled: the
  rows it has done in this process and the ones asked for, at the peer's
  measured seconds per row (:data:`PEER_S_PER_ROW`), cost less than the kernel's
  expected compile time here (this installation's record, else the reference
  table: :func:`._compile_estimate.expected_seconds`). A large cloud, or a long
  sequence of frames, compiles the kernel as before: the peer never costs more
  than the compilation it spares;
- peers are not switched off (``CURVSKEL_PEERS=0``; :func:`kernels_only`, which
  ``curvskel warmup`` uses, since compiling is its purpose). ``CURVSKEL_PEERS=always``
  runs every call that has a peer as its peer (how ``benchmarks/tools/golden.py``
  checks the peers against the kernels' results).

The first time a peer stands in during a ``curvskel`` command, a background process
(:func:`start_background_warmup`) runs :func:`curvskel.warmup` at the lowest priority,
so the next run finds the kernels in numba's cache: one at a time (a lock file in
numba's cache folder), detached (it outlives a short command, and nothing it does can
fail or slow the user's run but its share of an idle core). The command line asks for
it (``CURVSKEL_BACKGROUND_WARMUP=1``, which it sets unless the user set it); a program
calling the library gets the peers but no process it did not start (a robot's node, a
Dask worker: :func:`curvskel.warmup` compiles there), unless it sets that variable.
Never under pytest or CI (``PYTEST_CURRENT_TEST``, ``CI``). It writes what it did to
``curvskel-background-warmup.json`` beside the lock.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

__all__ = [
    "use_peer",
    "stands_in",
    "kernels_only",
    "start_background_warmup",
    "wait_for_background",
    "PEER_S_PER_ROW",
    "LOCK",
    "RECORD",
]

#: CPU seconds per row of each peer (what a row is: the count its call site passes), about twice the
#: reference machine's (``benchmarks/speed/bench_compile.md``, "The peers' cost": each peer on the
#: arguments of the 10 201-point sheet's ``analyze()`` and of a 320 x 240 frame's ``analyze(window=
#: "auto")``, process CPU, median of 3): the k-NN search 1.6-2.7e-5 a point, the window passes
#: 1.4-2.5e-6 a pixel (session 3, load ~10); the rest measured 2026-12-25, load 5-11.
PEER_S_PER_ROW = {
    "curvskel._kernels.knn._knn": 3e-5,  # a point searched
    "curvskel._kernels.window._row_pass": 2.5e-6,  # a pixel
    "curvskel._kernels.window._column_pass": 2.5e-6,
    "curvskel._kernels.radius._moments": 4e-5,  # a point (2.3e-5)
    "curvskel._kernels.eigen._pca_visit": 1.5e-7,  # a listed neighbour (6.3-7.6e-8)
    "curvskel._kernels.voxelgraph._voxel_rows": 3e-7,  # an edge (1.25e-7)
    "curvskel._kernels.graph._tied_lengths": 1e-8,  # an edge of the graph (1.4e-9)
    "curvskel._kernels.graph._class_counts": 1e-8,  # an edge (2e-9)
    "curvskel._kernels.graph.bounded_dijkstra": 1e-7,  # an edge of the graph (4.7-4.9e-8)
    "curvskel._kernels.raster._closed_holes": 2e-6,  # a cell (8e-7, most of it per call)
    "curvskel._kernels.pixelgraph._grid_spacing": 6e-7,  # a pixel (3.1e-7)
    "curvskel._kernels.pixelgraph._grid_edges": 6e-7,  # a pixel of each pass (3.1e-7)
    "curvskel._kernels.cellgrid._radix_order": 1e-7,  # a key (1.9e-8 at 10 000)
    "curvskel._kernels.voxelgraph._largest_piece": 4e-6,  # a voxel (1.7e-6)
    "curvskel._kernels.duplicates._duplicates": 2e-6,  # a point (1.1e-6)
    "curvskel._kernels.window.window_radii": 1e-7,  # a pixel of a window (4.6e-8)
    "curvskel._kernels.eigen._finish": 2e-7,  # a point (7.7e-8)
    "curvskel._kernels.graph.ring_mean_all": 3e-8,  # an edge or point of each pass (1.1-1.3e-8)
}

#: The lock of the background warm-up and its record, in numba's cache folder for curvskel.
LOCK = "curvskel-background-warmup.lock"
RECORD = "curvskel-background-warmup.json"

_local = threading.local()
_state: dict = {"started": False, "rows": {}}
_lock = threading.Lock()


@contextlib.contextmanager
def kernels_only():
    """Within: every kernel runs compiled (no peer), in this thread."""
    before = getattr(_local, "off", False)
    _local.off = True
    try:
        yield
    finally:
        _local.off = before


def _name(dispatcher) -> str:
    f = dispatcher.py_func
    return f"{f.__module__}.{f.__qualname__}"


def stands_in(name: str) -> bool:
    """Whether a first run is expected to run the peer of kernel ``name`` instead of compiling it
    (it has one and peers are on; the first-run notice leaves it out of its estimate)."""
    return (
        name in PEER_S_PER_ROW
        and not getattr(_local, "off", False)
        and os.environ.get("CURVSKEL_PEERS", "") != "0"
    )


def use_peer(dispatcher, rows: int) -> bool:
    """Whether the call of ``dispatcher`` on ``rows`` rows should run its numpy peer (the module's rule);
    True also starts the background warm-up."""
    mode = os.environ.get("CURVSKEL_PEERS", "")
    if getattr(_local, "off", False) or mode == "0":
        return False
    name = _name(dispatcher)
    per_row = PEER_S_PER_ROW.get(name)
    if per_row is None:
        return False
    if mode == "always":  # every call its peer (to check a peer against the kernel's results)
        return True
    if dispatcher.overloads:
        return False
    from . import _compile_estimate

    try:
        if not _compile_estimate.missing([name]):
            return False
        compile_s = _compile_estimate.kernel_seconds(name)
    except Exception:  # noqa: BLE001 - when it cannot be told, numba as always
        return False
    with _lock:
        done = _state["rows"].get(name, 0)
        if not (compile_s > (done + rows) * per_row):
            return False
        _state["rows"][name] = done + rows
    start_background_warmup()
    return True


def _cache_folder() -> Path | None:
    try:
        from . import stats

        return Path(stats.bounds._cache._cache_path)  # type: ignore[attr-defined]  # numba's private cache, untyped
    except Exception:  # noqa: BLE001 - no cache: nowhere to keep a lock
        return None


#: The background process: the lock first (before any import of curvskel, so that a command
#: ending soon after it started finds it held), then ``curvskel._warmup.background_warmup`` at the
#: lowest priority.
_BOOT = """\
import fcntl, os, sys
lock = open(os.path.join(sys.argv[1], "curvskel-background-warmup.lock"), "a+b")  # LOCK
try:
    fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
except OSError:
    sys.exit(0)
try:
    os.nice(19)
    from curvskel._warmup import background_warmup
    background_warmup(sys.argv[1])
except Exception:
    pass
"""


def start_background_warmup() -> bool:
    """Start the background warm-up (the module's rules), at most once per process; whether it
    started. POSIX only (elsewhere the next run compiles, as before)."""
    with _lock:
        if _state["started"]:
            return False
        _state["started"] = True
    if (
        os.environ.get("CURVSKEL_BACKGROUND_WARMUP", "") != "1"
        or "PYTEST_CURRENT_TEST" in os.environ
        or os.environ.get("CI")
        or os.name != "posix"
    ):
        return False
    folder = _cache_folder()
    if folder is None:
        return False
    try:
        folder.mkdir(parents=True, exist_ok=True)
        package_root = str(Path(__file__).resolve().parents[2])  # the folder that holds curvskel/
        env = dict(
            os.environ,
            CURVSKEL_PEERS="0",
            CURVSKEL_BACKGROUND_WARMUP="0",
            PYTHONPATH=os.pathsep.join(
                [package_root, *filter(None, [os.environ.get("PYTHONPATH")])]
            ),
        )
        subprocess.Popen(
            [sys.executable, "-c", _BOOT, str(folder)],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            close_fds=True,
            start_new_session=True,
        )
        return True
    except Exception:  # noqa: BLE001 - the next run compiles as it always did
        return False


def wait_for_background(folder: Path) -> dict | None:
    """Block until no background warm-up holds the lock in ``folder``; its record, if it wrote one
    (for the benchmark and the tests)."""
    import fcntl

    path = folder / LOCK
    if path.exists():
        with open(path, "a+b") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    try:
        return json.loads((folder / RECORD).read_text())
    except (OSError, ValueError):
        return None
