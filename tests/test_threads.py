"""numba's threading defaults (_threads.py): set at import, the user's choice kept, recorded per result."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from curvskel import analyze
from curvskel._threads import LAYER_PRIORITY, WAIT_POLICY
from curvskel.simulate import dented_sheet

PROBE = (
    "import json, os, sys\n{pre}\nimport curvskel\nimport numba\n"
    "print(json.dumps({{'wait': os.environ.get('OMP_WAIT_POLICY'), "
    "'priority': os.environ.get('NUMBA_THREADING_LAYER_PRIORITY'), "
    "'config': list(numba.config.THREADING_LAYER_PRIORITY)}}))"
)


def _probe(env_extra: dict, pre: str = "") -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("OMP_WAIT_POLICY", "NUMBA_THREADING_LAYER_PRIORITY", "NUMBA_THREADING_LAYER")
    }
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(pre=pre)],
        env={**env, **env_extra},
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_defaults_are_set_at_import():
    got = _probe({})
    assert got == {
        "wait": WAIT_POLICY,
        "priority": " ".join(LAYER_PRIORITY),
        "config": list(LAYER_PRIORITY),
    }


def test_numba_imported_before_curvskel_gets_the_priority_too():
    assert _probe({}, pre="import numba")["config"] == list(LAYER_PRIORITY)


def test_the_users_choices_are_kept():
    got = _probe(
        {"OMP_WAIT_POLICY": "ACTIVE", "NUMBA_THREADING_LAYER_PRIORITY": "workqueue omp tbb"}
    )
    assert got == {
        "wait": "ACTIVE",
        "priority": "workqueue omp tbb",
        "config": ["workqueue", "omp", "tbb"],
    }


def test_every_result_records_how_its_kernels_ran():
    threads = analyze(dented_sheet(size=(0.08, 0.08), rng=1).cloud).parameters["threads"]
    assert threads["layer"] in LAYER_PRIORITY and threads["threads"] >= 1
    assert threads["omp_wait_policy"] == os.environ.get("OMP_WAIT_POLICY")
    if "NUMBA_THREADING_LAYER" not in os.environ and os.environ.get(
        "NUMBA_THREADING_LAYER_PRIORITY"
    ) == " ".join(LAYER_PRIORITY):
        # Where OpenMP is available it is the layer used
        pytest.importorskip("numba.np.ufunc.omppool")
        assert threads["layer"] == "omp"


BLAS_PROBE = (
    "import json, os\nimport numpy as np\nfrom threadpoolctl import threadpool_info, threadpool_limits\n"
    "if 'OPENBLAS_NUM_THREADS' not in os.environ:\n    threadpool_limits(2, user_api='blas')\n"
    "import curvskel\nfrom curvskel._threads import blas_single_threaded\n"
    "from curvskel.simulate import dented_sheet\n"
    "def blas():\n    return sorted({i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'})\n"
    "inside = blas_single_threaded(blas)\n"
    "import curvskel.core.pipeline as pipeline\n"
    "seen, check = [], pipeline._check_size\n"
    "pipeline._check_size = lambda cloud: (seen.append(blas()), check(cloud))[1]\n"
    "before = blas()\n"
    "record = curvskel.analyze(dented_sheet(size=(0.06, 0.06), rng=1).cloud).parameters['threads']\n"
    "print(json.dumps({'before': before, 'inside': inside(), 'during': seen[0], 'after': blas(), "
    "'record': record['blas_threads']}))"
)


def _blas_probe(env_extra: dict) -> dict:
    env = {
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
    out = subprocess.run(
        [sys.executable, "-c", BLAS_PROBE],
        env={**env, **env_extra},
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_blas_runs_on_one_thread_during_an_analysis_and_is_restored_after():
    """numpy's OpenBLAS set to 2 threads (as a user might, through threadpoolctl): inside an analysis it is on 1, after it on 2 again; the record
    says 1. (Beside two busy processes a TUM frame took 2.4-14.6 s with threaded BLAS,
    1.06-1.46 s with this: benchmarks/speed/bench_blas.md.)"""
    pytest.importorskip("threadpoolctl")
    got = _blas_probe({})
    assert 2 in got["before"]  # (a BLAS built single-threaded, in some wheels, stays at 1)
    assert got["inside"] == got["during"] == [1]  # the decorator, and analyze() wearing it
    assert got["after"] == got["before"]
    assert got["record"] == 1


def test_blas_threads_the_user_chose_are_kept():
    pytest.importorskip("threadpoolctl")
    got = _blas_probe({"OPENBLAS_NUM_THREADS": "2"})
    assert 2 in got["before"]
    assert got["inside"] == got["during"] == got["before"]
    assert got["record"] == 2  # the number the environment set (a Dask worker's 1 is recorded as 1)
    assert _blas_probe({"OPENBLAS_NUM_THREADS": "auto"})["record"] == "user"


WORKQUEUE_THREADS = (
    "import sys, threading\n"
    "import curvskel, curvskel._threads as t\n"
    "import numpy as np\nfrom curvskel.io import as_cloud\n"
    "if sys.argv[1] == 'unlocked':\n    t._on_workqueue = lambda: False\n"
    "y, x = np.mgrid[-0.05:0.05:101j, -0.05:0.05:101j]\n"
    "z = 0.5 - 0.006 * np.exp(-(x**2 + y**2) / 2e-4) + np.random.default_rng(0).normal(0, 2e-4, x.shape)\n"
    "cloud = as_cloud(np.stack([x, y, z], -1))  # an organized grid, one dent\n"
    "found = []\n"
    "def run():\n    found.append(len(curvskel.analyze(cloud, window='auto').deformations))\n"
    "threads = [threading.Thread(target=run) for _ in range(4)]\n"
    "[x.start() for x in threads]\n[x.join() for x in threads]\n"
    "import numba\nprint(numba.threading_layer(), found)\n"
)


def test_four_threads_on_workqueue_do_not_abort_the_process():
    """numba's workqueue layer (no OpenMP, no TBB) aborts the process when two threads enter a
    parallel kernel at once; analyze holds a lock on it. Without the lock the same script dies."""
    env = {**os.environ, "NUMBA_THREADING_LAYER": "workqueue"}
    ok = subprocess.run(
        [sys.executable, "-c", WORKQUEUE_THREADS, "locked"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert ok.returncode == 0, ok.stderr[-2000:]
    assert ok.stdout.strip() == "workqueue [1, 1, 1, 1]"  # four analyses, one dent each
    bad = subprocess.run(
        [sys.executable, "-c", WORKQUEUE_THREADS, "unlocked"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert bad.returncode != 0 and "Concurrent access has been detected" in bad.stderr + bad.stdout


def test_overlapping_analyses_in_two_threads_share_one_limit(monkeypatch):
    """A ROS node's callbacks in two threads: the first analysis returns while the second runs.
    One limit is set when the first starts and restored once, when the last returns (with a
    limit per call, the first to return would lift it under the second, and the second would
    then "restore" the first's 1 and leave BLAS on it). threadpoolctl is replaced by a recorder
    here: whether OpenBLAS reports a limit set from another thread depends on its build."""
    import threading
    import time

    from curvskel import _threads

    events = []

    class Limiter:
        def restore_original_limits(self):
            events.append(("restore", sorted(running)))

    class Controller:
        def limit(self, limits, user_api):
            events.append(("limit", limits, user_api))
            return Limiter()

    running = set()
    monkeypatch.setattr(_threads, "_blas_controller", lambda: Controller())

    @_threads.blas_single_threaded
    def work(name, wait):
        running.add(name)
        time.sleep(wait)
        running.discard(name)

    a = threading.Thread(target=work, args=("a", 0.3))
    b = threading.Thread(target=work, args=("b", 0.6))
    a.start()
    time.sleep(0.1)
    b.start()
    a.join()
    b.join()
    assert events == [("limit", 1, "blas"), ("restore", [])]
    work("c", 0.0)  # and the next call limits again
    assert events[2:] == [("limit", 1, "blas"), ("restore", [])]
