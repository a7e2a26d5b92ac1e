"""numba's compilation is timed apart (issue 35): the stage timings leave it out, the result
records it as ``compile_s``, the command line says so on a first run, and ``warmup()``
compiles what the typical runs need.

Compilation is forced in a new process without emptying numba's whole cache (which would
compile every kernel, a minute): one kernel's cache is set aside there
(``NullCache``), so that it alone compiles, and a listener on numba's own compile event
makes that compilation last 2 s more, far beyond the millisecond stages of a small cloud.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest

import curvskel
from curvskel._kernels import compiling
from curvskel.simulate import dented_sheet

SRC = Path(__file__).resolve().parents[1] / "src"

#: A new process: ``eigen._finish`` (the curvature stage's kernel) without its cache, its
#: compilation made 2 s longer, and no numpy peer standing in for it (``CURVSKEL_PEERS=0``: with
#: its cache set aside, ``_kernels._first_run`` would run the peer instead); then the given code.
_FORCED = """\
import os, sys, time
os.environ["CURVSKEL_PEERS"] = "0"
import numba.core.event as ev
from numba.core.caching import NullCache
from curvskel._kernels import eigen
eigen._finish._cache = NullCache()
class Slow(ev.Listener):
    def on_start(self, event):
        time.sleep(2.0)
    def on_end(self, event):
        pass
ev.register("numba:compile", Slow())
"""


def _env():
    return dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))


@pytest.fixture(scope="module")
def sheet_file(tmp_path_factory):
    """A small sheet as .npy, analysed once here so that numba's cache holds every kernel."""
    pts = dented_sheet(size=(0.08, 0.08), spacing=0.002, rng=3).cloud.points
    curvskel.analyze(pts, up=(0, 0, 1))
    path = tmp_path_factory.mktemp("compiling") / "sheet.npy"
    np.save(path, pts)
    return path


def test_method_clock_leaves_out_a_compilation():
    @numba.njit  # a new function: compiled at its first call, in this thread
    def twice(x):
        return 2.0 * x

    c0, m0, t0 = compiling.compile_seconds(), compiling.method_clock(), time.perf_counter()
    assert twice(1.5) == 3.0
    dc, dm, dt = (
        compiling.compile_seconds() - c0,
        compiling.method_clock() - m0,
        time.perf_counter() - t0,
    )
    assert dc > 0
    assert dm < dt - 0.9 * dc  # the clocks are read one after the other: a margin of a tenth
    name, args, seconds, _ = compiling.compiled()[-1]
    assert name.endswith("twice") and "float64" in args and seconds > 0
    c1 = compiling.compile_seconds()
    twice(2.5)  # compiled already: nothing more
    assert compiling.compile_seconds() == c1


def test_records_compile_time_sets_the_field():
    @dataclasses.dataclass(frozen=True)
    class Record:
        value: int
        compile_s: float = 0.0

    @numba.njit
    def plus_one(x):
        return x + 1

    @compiling.records_compile_time
    def run(x):
        return Record(plus_one(x))

    first, second = run(1), run(2)
    assert first.value == 2 and first.compile_s > 0
    assert second.value == 3 and second.compile_s == 0.0


def test_a_first_run_records_compilation_apart_from_the_stages(sheet_file):
    code = (
        _FORCED
        + f"""
import json, numpy as np, curvskel
r = curvskel.analyze(np.load({str(sheet_file)!r}), up=(0, 0, 1))
print(json.dumps({{"compile_s": r.compile_s, "timings": r.timings, "doc": r.to_dict()["compile_s"]}}))
"""
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=_env(), capture_output=True, text=True, check=True
    )
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    assert rec["compile_s"] >= 2.0 and rec["doc"] == rec["compile_s"]
    # the curvature stage compiled _finish (2 s and more): its recorded time is the stage's own
    assert rec["timings"]["curvature"] < 1.0
    assert rec["timings"]["total"] < rec["compile_s"]


def test_a_warm_run_records_no_compilation(sheet_file):
    code = f"""
import json, numpy as np, curvskel
r = curvskel.analyze(np.load({str(sheet_file)!r}), up=(0, 0, 1))
print(json.dumps(r.compile_s))
"""
    # the first run fills the cache with whatever this suite's order left uncompiled; the second is warm
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], env=_env(), capture_output=True, text=True, check=True
        )
        for _ in range(2)
    ]
    assert json.loads(runs[1].stdout.strip().splitlines()[-1]) == 0.0


def _on_a_terminal(code: str) -> str:
    """Run ``code`` in a new process whose stderr is a terminal (a pty); what it wrote there."""
    import pty

    leader, follower = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=follower,
        stdin=subprocess.DEVNULL,
    )
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=300)
    os.close(leader)
    return b"".join(chunks).decode(errors="replace")


def test_the_command_line_says_it_compiles_on_a_first_run(sheet_file, tmp_path):
    run = (
        f"from curvskel.cli import main; sys.exit(main(['analyze', {str(sheet_file)!r}, '--out', "
        f"{str(tmp_path / 'r')!r}, '--up', '0,0,1']))"
    )
    text = _on_a_terminal(_FORCED + run)
    lines = [
        line
        for line in text.replace("\r", "\n").splitlines()
        if "compiling the fast kernels" in line
    ]
    assert len(lines) == 1, text
    assert "once for this installation (about" in lines[0]
    doc = json.loads((tmp_path / "r" / "analysis.json").read_text())
    assert doc["compile_s"] >= 2.0 and doc["timings_s"]["curvature"] < 1.0


def test_no_notice_when_nothing_compiles(sheet_file, tmp_path):
    run = (
        f"import sys\nfrom curvskel.cli import main; sys.exit(main(['analyze', {str(sheet_file)!r}, "
        f"'--out', {str(tmp_path / 'r')!r}, '--up', '0,0,1']))"
    )
    assert "compiling the fast kernels" not in _on_a_terminal(run)


#: The kernels an unstructured cloud, an organized frame (radius and window), a reference and
#: the paper's method run: each must hold a signature after warmup().
WARMED = [
    "curvskel._kernels.knn._knn",
    "curvskel._kernels.radius._moments",
    "curvskel._kernels.window._row_pass",
    "curvskel._kernels.window._column_pass",
    "curvskel._kernels.organized._moments",
    "curvskel._kernels.graph.bounded_dijkstra",
    "curvskel._kernels.voxelgraph._voxel_rows",
    "curvskel._kernels.eigen._finish",
    "curvskel._kernels.normaldist._along_normals",
    "curvskel._kernels.duplicates._duplicates",
]

#: The simulator's kernels (its camera rays, its Poisson-disk samples): warmup() prepares analyses,
#: not simulations, so the simulated sequences below may compile them.
SIMULATOR_KERNELS = ("curvskel._kernels.raycast.", "curvskel._kernels.poissondisk.")


def test_warmup_compiles_what_the_typical_runs_call():
    """In a new process: the dispatchers hold no signature before ``warmup()``, each of
    ``WARMED`` holds one after, and analyses of other clouds along the same paths (a larger
    sheet, a camera frame with ``window="auto"``, the paper's method, camera sequences against
    their first frame with radius and window neighbourhoods) add no new signature."""
    code = f"""
import importlib, json, warnings
warnings.simplefilter("ignore")
import numba, curvskel
from curvskel.core import pipeline  # every kernel's module
names = {WARMED!r}
def disp(name):
    mod, attr = name.rsplit(".", 1)
    return getattr(importlib.import_module(mod), attr)
def all_signatures():
    import sys
    out = {{}}
    for m in list(sys.modules.values()):
        if getattr(m, "__name__", "").startswith("curvskel"):
            for k, v in list(vars(m).items()):
                if isinstance(v, numba.core.registry.CPUDispatcher):
                    out[v.py_func.__module__ + "." + v.py_func.__qualname__] = sorted(map(str, v.signatures))
    return out
before = {{n: len(disp(n).signatures) for n in names}}
steps = []
record = curvskel.warmup(on_step=lambda i, n, label: steps.append((i, n, label)))
after = {{n: len(disp(n).signatures) for n in names}}
warm = all_signatures()
from curvskel.simulate import Camera, Sphere, Trajectory, dented_sheet, simulate_sequence
sheet = dented_sheet(size=(0.2, 0.2), spacing=0.002, rng=1).cloud
curvskel.analyze(sheet, up=(0, 0, 1))
curvskel.analyze(sheet, up=(0, 0, 1), method="paper")
traj = Trajectory(n_frames=4, approach=1, press=1, hold=1, release=1, max_depth=0.008)
sim = simulate_sequence(Sphere(0.03), traj, sampling="camera", camera=Camera(width=320, height=240, fx=285.0), rng=0)
curvskel.analyze(sim.frames[2].cloud, window="auto")
from curvskel.sequence import analyze_sequence
analyze_sequence([f.cloud for f in sim.frames], reference="first")
analyze_sequence([f.cloud for f in sim.frames], reference="first", window="auto")
later = all_signatures()
new = {{k: v for k, v in later.items() if k in warm and v != warm[k] and not k.startswith({SIMULATOR_KERNELS!r})}}
print(json.dumps({{"before": before, "after": after, "steps": steps, "record": record, "new": new}}))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], env=_env(), capture_output=True, text=True, check=True
    )
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(n == 0 for n in rec["before"].values()), rec["before"]
    assert {n: k for n, k in rec["after"].items() if k < 1} == {}
    assert [s[0] for s in rec["steps"]] == list(range(rec["steps"][0][1]))
    assert set(rec["record"]) == {"kernels", "compile_s", "seconds"}
    assert rec["new"] == {}


def _signatures_here(names):
    import importlib

    return {
        n: len(
            getattr(importlib.import_module(n.rsplit(".", 1)[0]), n.rsplit(".", 1)[1]).signatures
        )
        for n in names
    }


def test_dask_workers_warm_up_once_each(dask_client):
    from curvskel.sequence import _distributed

    _distributed.warm_workers(dask_client)
    workers = set(dask_client.scheduler_info()["workers"])
    scheduler = dask_client.scheduler.address
    assert {(scheduler, w) for w in workers} <= _distributed._warmed
    # every worker holds the kernels (compiled, or loaded from the cache the first one filled)
    held = dask_client.run(_signatures_here, WARMED)
    assert set(held) == workers
    assert {w: {n: k for n, k in h.items() if k < 1} for w, h in held.items()} == {
        w: {} for w in workers
    }
    # once: a second call runs nothing on them
    calls = []
    real_run = dask_client.run
    try:
        dask_client.run = lambda *a, **k: calls.append(a) or real_run(*a, **k)
        _distributed.warm_workers(dask_client)
    finally:
        dask_client.run = real_run
    assert calls == []


def test_a_worker_joining_later_is_warmed_as_it_joins():
    """A 2-worker LocalCluster warmed by ``warm_workers``; a third worker started afterwards
    holds the kernels (its plugin's setup ran ``warmup()``) before anything of curvskel runs
    on it and without another ``warm_workers`` call."""
    distributed = pytest.importorskip("distributed")
    from curvskel.sequence import _distributed
    from curvskel.sequence._warm_plugin import NAME

    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        _distributed.warm_workers(client)
        first = set(client.scheduler_info()["workers"])
        assert len(first) == 2
        assert NAME in client.run_on_scheduler(
            lambda dask_scheduler: list(dask_scheduler.worker_plugins)
        )
        cluster.scale(3)
        client.wait_for_workers(3, timeout=120)
        (joined,) = set(client.scheduler_info()["workers"]) - first
        deadline = time.monotonic() + 300
        while True:  # the plugin's setup runs on a thread of the new worker: wait for it to end
            (held,) = client.run(_signatures_here, WARMED, workers=[joined]).values()
            if all(k >= 1 for k in held.values()) or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        assert {n: k for n, k in held.items() if k < 1} == {}
        assert (client.scheduler.address, joined) not in _distributed._warmed  # not by warm_workers
        assert client.run(
            lambda: __import__("curvskel.sequence._warm_plugin", fromlist=["x"])._warm_here[0],
            workers=[joined],
        ) == {joined: True}


def test_the_warmup_command_reports_what_it_did(capsys):
    from curvskel.cli import main

    assert main(["warmup"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("curvskel: ") and "kernel" in err and "numba's cache" in err
    assert main(["warmup", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_the_path_of_a_call():
    from curvskel._kernels._compile_estimate import path_of

    sheet = np.zeros((10, 3))
    frame = np.zeros((4, 5, 3))
    assert path_of("analyze", (sheet,), {}) == "cloud"
    assert path_of("analyze", (sheet,), {"k": 30}) == "cloud"
    assert path_of("analyze", (sheet,), {"method": "paper"}) == "paper"
    assert path_of("analyze", (frame,), {}) == "organized"
    assert path_of("analyze", (frame,), {"window": "auto"}) == "frame"
    assert path_of("analyze", (frame,), {"reference": frame}) == "sequence"
    assert path_of("analyze_sequence", ([frame],), {}) == "sequence"
    cloud = curvskel.PointCloud(frame.reshape(-1, 3), np.ones(20, dtype=bool), shape=(4, 5))
    assert cloud.organized and path_of("analyze", (cloud,), {"window": 5}) == "frame"


def test_the_estimate_sums_the_kernels_numba_will_compile(monkeypatch):
    """Made-up tables: the path's kernels not in the cache, each at this installation's
    recorded seconds, else the reference scaled by how this installation compared with it."""
    from curvskel._kernels import _compile_estimate

    monkeypatch.setattr(
        _compile_estimate,
        "PATHS",
        {"cloud": {"a": 1.0, "b": 2.0, "c": 4.0}, "frame": {"a": 1.0, "d": 8.0}},
    )
    cached = {"a"}.__contains__
    # nothing recorded: the reference seconds of b and c (a is cached)
    assert _compile_estimate.expected_seconds("cloud", rec={}, is_cached=cached) == 6.0
    # the kernel compiling now counts even if its index exists (a new signature)
    assert (
        _compile_estimate.expected_seconds("cloud", compiling="a", rec={}, is_cached=cached) == 7.0
    )
    # a kernel the table does not list: its record, else the path's median reference
    assert (
        _compile_estimate.expected_seconds("cloud", compiling="z", rec={}, is_cached=cached) == 8.0
    )
    # this installation took twice the reference for d: c is expected to take twice too,
    # b its own recorded 3 s
    rec = {"d": 16.0, "b": 3.0}
    scale = statistics.median([16.0 / 8.0, 3.0 / 2.0])
    assert (
        _compile_estimate.expected_seconds("cloud", rec=rec, is_cached=cached) == 3.0 + 4.0 * scale
    )
    # everything cached: nothing to wait for; an unknown path is estimated as the cloud's
    assert _compile_estimate.expected_seconds("frame", rec={}, is_cached=lambda n: True) == 0.0
    assert _compile_estimate.expected_seconds("survey?", rec={}, is_cached=lambda n: False) == 7.0


def test_the_record_keeps_this_installations_seconds(tmp_path):
    from curvskel._kernels import _compile_estimate

    path = tmp_path / "cache" / _compile_estimate.RECORD
    assert _compile_estimate.load_record(path) == {}
    _compile_estimate.record({"x": 1.5}, path)
    _compile_estimate.record({"y": 2.0, "x": 0.5}, path)
    assert _compile_estimate.load_record(path) == {"x": 0.5, "y": 2.0}
    path.write_text("not json")
    assert _compile_estimate.load_record(path) == {}  # a damaged record is ignored, then replaced
    _compile_estimate.record({"z": 1.0}, path)
    assert _compile_estimate.load_record(path) == {"z": 1.0}


def test_the_reference_table_names_kernels_that_exist():
    """Every kernel of the benchmark's table is a numba dispatcher of the package (a renamed or
    removed kernel would drop out of the estimate unnoticed)."""
    import importlib

    from curvskel._kernels._costs import PATHS

    assert set(PATHS) >= {"cloud", "frame", "organized", "sequence", "paper"}
    for table in PATHS.values():
        for name in table:
            module, attr = name.rsplit(".", 1)
            assert isinstance(
                getattr(importlib.import_module(module), attr, None),
                numba.core.registry.CPUDispatcher,
            ), name


def test_the_notice_says_the_estimate():
    from curvskel import _terminal

    assert _terminal._about(float("nan")) == ""
    assert _terminal._about(0.3) == " (about 1 s)"
    assert _terminal._about(7.4) == " (about 7 s)"
    assert _terminal._about(33.0) == " (about 35 s)"
    assert _terminal._about(100.0) == " (about 1.5 min)"


def test_a_run_without_a_fixed_cameras_reference_loads_no_eagerly_compiled_kernel(sheet_file):
    """``changetiles`` and ``blocknoise`` declare their signatures, so importing them compiles
    (or loads) their kernels: only a frame against a fixed camera's reference needs them. A new
    process analysing a cloud and an organized frame imports neither."""
    code = (
        "import sys, numpy as np, curvskel\n"
        "from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence\n"
        f"curvskel.analyze(np.load({str(sheet_file)!r}), up=(0, 0, 1))\n"
        "t = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.006)\n"
        "seq = simulate_sequence(Sphere(0.02), t, sampling='camera',\n"
        "    camera=Camera(width=120, height=90, fx=110.0), rng=0)\n"
        "frame = seq.frames[t.peak_frame].cloud\n"
        "curvskel.analyze(frame, window='auto')\n"
        "print(sorted(m for m in sys.modules if m.endswith(('changetiles', 'blocknoise'))))\n"
        "curvskel.analyze(frame, reference=seq.frames[0].cloud, window=5)\n"
        "print(sorted(m for m in sys.modules if m.endswith(('changetiles', 'blocknoise'))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=_env(), capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert out[-2] == "[]"
    # the check can fail: against a fixed camera's reference its noise model loads its kernel
    assert "curvskel._kernels.blocknoise" in out[-1]
