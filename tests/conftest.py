"""Shared test configuration: a deterministic hypothesis profile and the shared-data path."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None)
settings.load_profile("ci")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``<repo>/../shared/data``; tests that need real files skip when it is absent."""
    path = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    if not path.is_dir():
        pytest.skip(f"shared data directory {path} not available")
    return path


@pytest.fixture(scope="session")
def analysis():
    """One round dent 10 mm deep on a 12 x 12 cm noisy sheet (3721 points), analysed once
    for the figure and report tests."""
    from curvskel import analyze
    from curvskel.simulate import dented_sheet

    result = analyze(dented_sheet(size=(0.12, 0.12), rng=1).cloud)
    assert result.n_deformations == 1
    return result


def _cluster_client(n_workers: int):
    """A Dask client on a LocalCluster of ``n_workers`` single-threaded processes, closed after."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="session")
def dask_client():
    """One 2-worker LocalCluster (single-threaded processes) for every test that needs Dask."""
    yield from _cluster_client(2)


@pytest.fixture(scope="module")
def dask_client_1():
    """A 1-worker LocalCluster, for the modules that compare one worker with two."""
    yield from _cluster_client(1)


@pytest.fixture
def browser():
    """Headless Chromium (tests/browser.py) for the tests that open pages: the reports' and
    the documentation site's; skipped where Chromium or websocket-client is not installed."""
    from browser import Browser, find_chromium

    binary = find_chromium()
    if binary is None:
        pytest.skip(
            "no Chromium binary found (chromium, chromium-browser, google-chrome or $CURVSKEL_CHROMIUM); "
            "install it, e.g. apt-get install chromium"
        )
    pytest.importorskip(
        "websocket", reason="the browser tests need websocket-client (pip install websocket-client)"
    )
    b = Browser(binary)
    yield b
    b.close()
