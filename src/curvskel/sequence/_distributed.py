"""The Dask side shared by batch runs and parallel sequences: which client, and tasks in order.

Dask is optional (``curvskel[dask]``): nothing here imports it before it is needed.
"""

from __future__ import annotations

import logging
import os
from collections import deque
from collections.abc import Callable, Iterator

from .._terminal import verbose

__all__ = ["DASK_EXTRA", "dask_client", "ordered_map", "warm_workers"]

DASK_EXTRA = "pip install 'curvskel[dask]'"
#: Tasks kept in flight per worker when results are consumed in order: enough to keep
#: every worker busy while the client takes the next result, few enough that only a
#: handful of per-point results wait in memory.
IN_FLIGHT_PER_WORKER = 2


class dask_client:
    """``with dask_client(client, scheduler, workers, n_tasks) as c``: the client to use.

    The caller's ``client`` as it is (not closed after); else a client of the
    scheduler at ``scheduler``; else a ``LocalCluster`` of ``workers``
    single-threaded processes (default: the CPUs, at most ``n_tasks``),
    closed on exit.
    """

    def __init__(
        self,
        client=None,
        scheduler: str | None = None,
        workers: int | None = None,
        n_tasks: int = 1,
    ):
        self.given = client
        self.scheduler = scheduler
        self.workers = workers
        self.n_tasks = n_tasks
        self.own: list = []

    def __enter__(self):
        if self.given is not None:
            warm_workers(self.given)
            return self.given
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ImportError(
                f"running tasks in parallel needs dask.distributed: {DASK_EXTRA} "
                f"(or run them in this process with --workers 0)"
            ) from exc
        if self.scheduler is not None:
            c = Client(self.scheduler)
            self.own = [c]
            warm_workers(c)
            return c
        n = self.workers or max(1, min(os.cpu_count() or 1, self.n_tasks))
        # one thread per worker process: the analysis holds the GIL in parts (Python, scipy graphs)
        # Dask's own log lines (workers starting, closing) only with --verbose
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.INFO if verbose() else logging.CRITICAL,
        )
        c = Client(cluster)
        self.own = [c, cluster]
        warm_workers(c)
        return c

    def __exit__(self, *exc):
        for thing in self.own:
            thing.close()


#: Workers (scheduler address, worker address) that ran :func:`curvskel.warmup` already.
_warmed: set = set()
#: Schedulers given the warm-up plugin (:class:`._warm_plugin.WarmupPlugin`).
_plugged: set = set()


def warm_workers(client) -> None:
    """:func:`curvskel.warmup` once on each worker of ``client`` not warmed yet: first on one
    worker per host, then on the others. A host's workers share its numba cache (the same
    installation and user), so the first compiles the kernels a new installation lacks and
    the others load them: a host compiles once, not once per worker (a 2-worker
    ``LocalCluster`` on an empty cache compiled everything twice, at the same time).

    The scheduler then gets a worker plugin (:class:`._warm_plugin.WarmupPlugin`, once per
    scheduler) whose ``setup`` warms every worker that joins later as it joins, before it
    takes a task."""
    try:
        scheduler = client.scheduler.address
        workers = client.scheduler_info()["workers"]
    except Exception:  # noqa: BLE001 - a client that cannot say: its tasks compile as they come
        return
    from ._warm_plugin import register, warm_once

    hosts: dict = {}
    for address, info in workers.items():
        if (scheduler, address) not in _warmed:
            hosts.setdefault(info.get("host", address), []).append(address)
    for wave in ([a[0] for a in hosts.values()], [w for a in hosts.values() for w in a[1:]]):
        if wave:
            client.run(warm_once, workers=wave)
            _warmed.update((scheduler, w) for w in wave)
    if scheduler not in _plugged:
        register(client)  # the workers present are warm already: their setup returns at once
        _plugged.add(scheduler)


def n_workers(client) -> int:
    """Workers (threads) of a client's cluster, at least 1."""
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - a scheduler that cannot say: assume one
        return 1


def ordered_map(
    client,
    fn: Callable,
    indices,
    args: Callable[[int], tuple | None],
    *,
    shared: dict | None = None,
    **kwargs,
) -> Iterator[tuple[int, tuple | None, object]]:
    """``(i, args(i), fn(*args(i), **shared, **kwargs))`` for each ``i`` of ``indices``, in order, on ``client``.

    ``args(i)`` is called on the client (it may read a file or a bag) just
    before task ``i`` is submitted; when it returns None nothing is submitted
    and ``(i, None, None)`` comes in its turn. ``shared`` values are scattered
    once to every worker. At most ``IN_FLIGHT_PER_WORKER`` tasks per worker
    are pending, so results do not pile up. On an exception (or Ctrl-C) the
    pending tasks are cancelled. Each worker runs :func:`curvskel.warmup` once first
    (:func:`warm_workers`).
    """
    warm_workers(client)  # a caller's own client (dask_client warmed the others)
    indices = list(indices)
    n = len(indices)
    scattered = {}
    if shared:
        scattered = {k: client.scatter(v, broadcast=True) for k, v in shared.items()}
    window = IN_FLIGHT_PER_WORKER * n_workers(client)
    pending: deque = deque()
    submitted = 0

    def submit():
        nonlocal submitted
        i = indices[submitted]
        a = args(i)
        pending.append(
            (i, a, None if a is None else client.submit(fn, *a, **scattered, **kwargs, pure=False))
        )
        submitted += 1

    try:
        while submitted < n and len(pending) < window:
            submit()
        while pending:
            i, a, fut = pending.popleft()
            result = None
            if fut is not None:
                result = fut.result()
                fut.release()
            if submitted < n:
                submit()
            yield i, a, result
    finally:
        for _, _, fut in pending:
            if fut is not None:
                fut.cancel()
