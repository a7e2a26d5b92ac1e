"""How numba's parallel kernels share the cores, chosen before numba starts its threads.

Two of numba's defaults make a frame's time depend on the computer rather than
on the frame (issue "Fast where robots really run", measured in
``benchmarks/speed/bench_load.md``):

- **Spinning.** The OpenMP layer's threads spin while they wait for work
  (GNU OpenMP's default), so beside another CPU-bound process a 640 x 480
  frame decimated by 3 took several times its time with one thread.
  ``OMP_WAIT_POLICY=PASSIVE`` makes them sleep instead.
- **Which layer.** numba takes TBB first when ``libtbb`` happens to be
  installed (Debian's ``pcl-tools`` pulls it in), else OpenMP, else its own
  ``workqueue``. curvskel asks for OpenMP first so that what else is
  installed does not change its speed; ``workqueue`` is last because it
  aborts the process when two Python threads call a parallel kernel at once.

- **Threaded BLAS.** numpy's and scipy's OpenBLAS run every ``lstsq`` on all
  cores, and their threads spin too (``OMP_WAIT_POLICY`` does not reach them).
  curvskel's linear algebra is thousands of tiny solves (a reference ring's
  quadric, a few hundred points), which one thread does faster anyway: beside
  two busy processes a TUM depth frame took 2.4-14.6 s with threaded BLAS,
  1.06-1.46 s with one thread (``benchmarks/speed/bench_blas.md``). :func:`blas_single_threaded` limits BLAS to one
  thread while :func:`~curvskel.analyze` runs (threadpoolctl), and restores it.

All are defaults only: a value the user set in the environment
(``OMP_WAIT_POLICY``, ``NUMBA_THREADING_LAYER``,
``NUMBA_THREADING_LAYER_PRIORITY``, ``OPENBLAS_NUM_THREADS``,
``MKL_NUM_THREADS``) is kept. They are set when curvskel is
imported, before any kernel runs; :func:`threads_record` says what was used,
and every result records it (``parameters["threads"]``).
"""

from __future__ import annotations

import functools
import os
import sys
import threading

__all__ = [
    "LAYER_PRIORITY",
    "WAIT_POLICY",
    "blas_single_threaded",
    "configure_threads",
    "threads_record",
]

#: numba threading layers in the order curvskel asks for them.
LAYER_PRIORITY = ("omp", "tbb", "workqueue")
#: OpenMP's wait policy unless the user set one.
WAIT_POLICY = "PASSIVE"


def configure_threads() -> None:
    """Set the defaults above where the user has not (idempotent)."""
    os.environ.setdefault("OMP_WAIT_POLICY", WAIT_POLICY)
    if "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return
    os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = " ".join(LAYER_PRIORITY)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before curvskel: its configuration was read already
        numba.config.THREADING_LAYER_PRIORITY = list(LAYER_PRIORITY)


#: Environment variables by which the user chooses BLAS's threads (then left alone).
_BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_controller = None  # threadpoolctl's view of the loaded BLAS libraries, taken once
_limit_lock = threading.Lock()
_limit_depth = 0  # analyses running (in any thread, nested included) under the one limit
_limiter = None  # threadpoolctl's limiter, which restores the user's threads


def _blas_from_user() -> bool:
    """Whether the environment chose BLAS's threads (then curvskel leaves them alone)."""
    return any(v in os.environ for v in _BLAS_VARIABLES)


def _blas_controller():
    """threadpoolctl's controller of the BLAS libraries, or None when the user chose BLAS's
    threads in the environment (or threadpoolctl is missing)."""
    global _controller
    if _blas_from_user():
        return None
    if _controller is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # pragma: no cover - a dependency; a broken install only
            return None
        _controller = ThreadpoolController()  # ~1 ms: inspects the loaded libraries once
    return _controller


#: Held around an analysis while numba runs on ``workqueue``, which aborts the process ("Concurrent
#: access has been detected") when two threads enter a parallel kernel at once.
_workqueue_lock = threading.RLock()


def _on_workqueue() -> bool:
    """Whether numba's parallel kernels must run one call at a time: the layer is ``workqueue``, or
    no kernel has chosen a layer yet and ``workqueue`` may be the one chosen."""
    numba = sys.modules.get("numba")
    if numba is None:
        return True
    try:
        return numba.threading_layer() == "workqueue"
    except ValueError:  # no parallel kernel has run yet
        return True


def blas_single_threaded(func):
    """Decorator: ``func`` runs with the BLAS libraries on one thread, restored when the last
    call running returns (calls from several threads at once share one limit, so that the
    first to return does not lift it under the others, nor the last leave it on); on numba's
    ``workqueue`` layer, one call at a time (other layers run threads' calls together)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        if _on_workqueue():
            with _workqueue_lock:
                return _limited(*args, **kwargs)
        return _limited(*args, **kwargs)

    def _limited(*args, **kwargs):
        global _limit_depth, _limiter
        controller = _blas_controller()
        if controller is None:
            return func(*args, **kwargs)
        with _limit_lock:
            if _limit_depth == 0:
                _limiter = controller.limit(limits=1, user_api="blas")  # applied at once
            _limit_depth += 1
        try:
            return func(*args, **kwargs)
        finally:
            with _limit_lock:
                _limit_depth -= 1
                if _limit_depth == 0:
                    _limiter.restore_original_limits()
                    _limiter = None

    return wrapper


def threads_record() -> dict:
    """The numba threading layer in use (None before the first parallel kernel), its thread
    count, OpenMP's wait policy and BLAS's threads during an analysis (1, the number the
    environment set, or ``"user"``), as recorded in every result."""
    import numba

    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel has run yet
        layer = None
    return {
        "layer": layer,
        "threads": int(numba.get_num_threads()),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "blas_threads": _blas_threads(),
    }


def _blas_threads():
    """BLAS's threads during an analysis: 1 (curvskel's limit), the number the environment gave (as a
    Dask worker's ``OPENBLAS_NUM_THREADS=1``), or ``"user"`` when it gave no plain number."""
    given = [os.environ[v] for v in _BLAS_VARIABLES if v in os.environ]
    if not given:
        return 1
    try:
        counts = {int(v) for v in given}
    except ValueError:
        return "user"
    return counts.pop() if len(counts) == 1 else "user"
