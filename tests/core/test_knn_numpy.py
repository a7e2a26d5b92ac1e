"""The first run's numpy k-NN search (``_kernels.knn_numpy``) against the compiled kernel it stands in
for, bit for bit, and the rule that chooses between them (``_kernels._first_run``)."""

from __future__ import annotations

import numpy as np
import pytest

from curvskel._kernels import _first_run
from curvskel._kernels import knn as K
from curvskel._kernels.cellgrid import _index_dtype
from curvskel._kernels.eigen import eig3
from curvskel._kernels.knn_numpy import eig3_rows, knn_numpy
from curvskel.simulate import dented_sheet


def _search(search, pts, k, probes=None):
    """One search of every cell (or of the probes' cells) on ``knn_grid``'s grid by ``search``:
    the table, settled flags, PCA and farthest distances."""
    idx = np.arange(len(pts), dtype=np.int64)
    grid = K.knn_grid(pts, idx, k, _index_dtype(len(pts)))
    n = grid.n
    moments = K.KnnMoments(pts)
    far = np.zeros(len(pts))
    if probes is None:
        rowpos, todo, rows = grid.order, np.arange(len(grid.keys_u)), n
        evals, normals = moments.evals, moments.normals
    else:
        sorted_of = np.empty(n, dtype=np.int64)
        sorted_of[grid.order] = np.arange(n)
        at = sorted_of[probes]
        rowpos = np.full(n, -1, dtype=np.int64)
        rowpos[at] = np.arange(len(at))
        todo = np.unique(np.searchsorted(grid.starts, at, side="right") - 1)
        rows, evals, normals = len(probes), np.empty((0, 3)), np.empty((0, 3))
    out = np.full((rows, k), -1, dtype=grid.relabel.dtype)
    settled = np.ones(n, dtype=bool)
    search(
        grid.sorted_pts,
        grid.keys_u,
        grid.starts,
        grid.stops,
        grid.offsets,
        grid.lo,
        grid.edge,
        grid.top,
        grid.slack,
        grid.k,
        grid.relabel,
        todo,
        rowpos,
        out,
        settled,
        evals,
        normals,
        far,
    )
    return out, settled, moments.evals, moments.normals, far


def _clouds():
    rng = np.random.default_rng(7)
    return {
        "dented sheet": dented_sheet(size=(0.1, 0.1), spacing=0.002, rng=1).cloud.points,
        "random volume": rng.random((3000, 3)),
        "quantized (ties)": np.round(rng.random((3000, 3)) * 12) / 12,
        "exact plane": np.c_[rng.random((2000, 2)), np.zeros(2000)],
        "lattice (ties, zero spread)": np.stack(
            np.meshgrid(np.arange(20.0), np.arange(20.0), np.arange(3.0)), -1
        ).reshape(-1, 3),
        "far from the origin": rng.normal(0, 0.01, (2000, 3)) + 1e5,
        "with outliers": np.r_[rng.random((2000, 3)) * [1, 1, 0.01], rng.random((5, 3)) * 50],
    }


@pytest.mark.parametrize("name", list(_clouds()))
@pytest.mark.parametrize("k", [3, 8, 30])
def test_the_numpy_search_is_the_kernel_bit_for_bit(name, k):
    pts = np.ascontiguousarray(_clouds()[name], dtype=np.float64)
    a, b = _search(K._knn, pts, k), _search(knn_numpy, pts, k)
    assert a[1].sum() > 0.3 * len(pts)  # most rows settled on the grid (the rest: the kd-tree's)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y, equal_nan=True)


@pytest.mark.parametrize("name", ["dented sheet", "quantized (ties)", "with outliers"])
def test_the_numpy_search_of_probes_is_the_kernels(name):
    pts = np.ascontiguousarray(_clouds()[name], dtype=np.float64)
    probes = np.random.default_rng(1).choice(len(pts), 300, replace=False)
    a, b = _search(K._knn, pts, 10, probes), _search(knn_numpy, pts, 10, probes)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y, equal_nan=True)


def test_the_rows_are_the_nearest_by_a_full_sort():
    """Independent of both: each settled row is the point, then the k - 1 nearest by a stable sort of
    all distances (the grid's scan order breaks no tie here: a random cloud has none)."""
    pts = np.random.default_rng(3).random((800, 3))
    out, settled, *_ = _search(knn_numpy, pts, 6)
    grid = K.knn_grid(pts, np.arange(len(pts)), 6, _index_dtype(len(pts)))
    assert settled.sum() > 700
    for s in np.flatnonzero(settled):
        i = grid.order[s]  # row and point (the caller's indices are 0..n-1 here)
        d = ((pts - pts[i]) ** 2).sum(axis=1)
        assert list(out[i]) == list(np.argsort(d, kind="stable")[:6])


def test_the_eigen_solver_on_arrays_is_the_kernels():
    rng = np.random.default_rng(5)
    mats = []
    for scale in (1e-6, 1.0, 1e6):
        x = rng.normal(size=(3000, 3, 3)) * scale
        mats += [x @ x.transpose(0, 2, 1)]  # random covariances
        flat = x.copy()
        flat[:, :, 2] *= 1e-4
        mats += [flat @ flat.transpose(0, 2, 1)]  # planar
        # Diagonal
        mats += [np.einsum("ni,ij->nij", np.abs(rng.normal(size=(300, 3))) * scale, np.eye(3))]
        near = (
            np.einsum("ni,ij->nij", np.ones((300, 3)) * scale, np.eye(3))
            + rng.normal(size=(300, 3, 3)) * 1e-9 * scale
        )
        mats += [(near + near.transpose(0, 2, 1)) / 2]  # clustered eigenvalues: Jacobi
    m = np.concatenate(mats)
    ev, nv = np.empty((len(m), 3)), np.empty((len(m), 3))
    a, v = np.empty((3, 3)), np.empty((3, 3))
    for i in range(len(m)):
        a[:] = m[i]
        eig3(a, v, ev, nv, i)
    e2, n2 = eig3_rows(m[:, 0, 0], m[:, 0, 1], m[:, 0, 2], m[:, 1, 1], m[:, 1, 2], m[:, 2, 2])
    assert np.array_equal(ev, e2) and np.array_equal(nv, n2)


class _Fake:
    """A dispatcher's face: its function's name and whether this process holds a signature."""

    def __init__(self, name, overloads=()):
        module, qual = name.rsplit(".", 1)
        self.py_func = type("F", (), {"__module__": module, "__qualname__": qual})
        self.overloads = dict.fromkeys(overloads)


def test_the_peer_stands_in_only_while_it_is_cheaper_than_compiling(monkeypatch):
    from curvskel._kernels import _compile_estimate

    name = "curvskel._kernels.knn._knn"
    # No background process
    monkeypatch.setattr(_first_run, "_state", {"started": True, "rows": {}})
    monkeypatch.setattr(_compile_estimate, "missing", lambda names, compiling=None: list(names))
    monkeypatch.setattr(_compile_estimate, "kernel_seconds", lambda n: 6.0)
    monkeypatch.delenv("CURVSKEL_PEERS", raising=False)
    per_row = _first_run.PEER_S_PER_ROW[name]
    fits = int(6.0 / per_row)
    assert _first_run.use_peer(_Fake(name), fits // 2)
    # The two calls would cost more than compiling
    assert not _first_run.use_peer(_Fake(name), fits // 2 + 2)
    assert _first_run.use_peer(_Fake(name), 10)
    assert not _first_run.use_peer(_Fake(name, ["sig"]), 10)  # compiled or loaded here already
    assert not _first_run.use_peer(_Fake("curvskel._kernels.knn.farthest"), 10)  # no peer
    with _first_run.kernels_only():
        assert not _first_run.use_peer(_Fake(name), 10)
    monkeypatch.setenv("CURVSKEL_PEERS", "0")
    assert not _first_run.use_peer(_Fake(name), 10)
    monkeypatch.delenv("CURVSKEL_PEERS")
    # Numba's cache holds it
    monkeypatch.setattr(_compile_estimate, "missing", lambda names, compiling=None: [])
    assert not _first_run.use_peer(_Fake(name), 10)


def test_no_background_process_under_pytest(monkeypatch):
    monkeypatch.setattr(_first_run, "_state", {"started": False, "rows": {}})
    assert "PYTEST_CURRENT_TEST" in __import__("os").environ
    assert not _first_run.start_background_warmup()
    assert not _first_run.start_background_warmup()  # once per process at most


def test_the_background_process_steps_aside_while_another_holds_the_lock(tmp_path):
    """Never two at once: with the lock held, the background process exits at once and writes nothing;
    ``wait_for_background`` returns when the lock is free, with the record of the one that ran."""
    import fcntl
    import json
    import subprocess
    import sys
    import time

    assert _first_run.LOCK in _first_run._BOOT
    with open(tmp_path / _first_run.LOCK, "a+b") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", _first_run._BOOT, str(tmp_path)], check=True, timeout=60
        )
        assert time.perf_counter() - t < 30
        assert not (tmp_path / _first_run.RECORD).exists()
    (tmp_path / _first_run.RECORD).write_text(json.dumps({"kernels": 3, "seconds": 1.0}))
    assert _first_run.wait_for_background(tmp_path) == {"kernels": 3, "seconds": 1.0}
