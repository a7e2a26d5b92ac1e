"""A Dask worker plugin warming each worker as it joins (imported only with dask.distributed)."""

from __future__ import annotations

import asyncio

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["WarmupPlugin", "register", "warm_once", "NAME"]

#: The plugin's name on the scheduler (registering it again keeps the first).
NAME = "curvskel-warmup"
#: Whether this process ran :func:`curvskel.warmup` already (a worker's own record).
_warm_here: list = [False]


def warm_once() -> None:
    """:func:`curvskel.warmup` unless this process ran it already (run on the workers)."""
    if not _warm_here[0]:
        from .._warmup import warmup

        warmup()
        _warm_here[0] = True


class WarmupPlugin(WorkerPlugin):
    """``setup`` runs :func:`curvskel.warmup` once in the worker's process, on a thread, so the
    worker keeps answering its scheduler while the kernels compile or load; Dask runs it on
    the workers present when the plugin is registered and on each worker that joins later,
    before that worker handles its first task."""

    idempotent = True  # registering it twice keeps one

    async def setup(self, worker):
        await asyncio.get_running_loop().run_in_executor(None, warm_once)


def register(client) -> None:
    """The plugin on ``client``'s scheduler (``register_plugin``, or ``register_worker_plugin``
    before dask.distributed 2023.9)."""
    if hasattr(client, "register_plugin"):
        client.register_plugin(WarmupPlugin(), name=NAME)
    else:  # pragma: no cover - older dask.distributed
        client.register_worker_plugin(WarmupPlugin(), name=NAME)
