"""One parallel engine for clogkit: Dask.

:func:`run_tasks` maps a function over independent items (simulation runs of a sweep,
video files of an ``analyze`` folder) on a Dask cluster and hands back each result as it
completes, so callers can record finished work immediately (that is what makes sweeps
resumable). By default it starts a ``LocalCluster`` of worker processes bound to
127.0.0.1; given a scheduler address it submits to an existing cluster instead
(``dask scheduler`` / ``dask worker``, or dask-jobqueue on SLURM).

With ``workers=1`` and no scheduler the items run in this process, in order: same results,
no cluster start-up, and tracebacks that are easy to read.

Scripts that call this with worker processes must sit under
``if __name__ == "__main__":`` (Dask starts workers by spawning new interpreters).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from clogkit.errors import ParameterError


def default_workers() -> int:
    """Number of usable cores (honours CPU affinity where the OS reports it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def dask_client(*, workers: int | None = None, scheduler: str | None = None):
    """A ``distributed.Client``: to ``scheduler`` if given, else a local process cluster.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: the core count); each runs one
        thread, because the work (numba kernels, image analysis) is CPU bound.
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://127.0.0.1:8786``.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ParameterError(f"cannot connect to Dask scheduler {scheduler}: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or default_workers()
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # A free port on loopback: two sweeps at once must not fight over 8787.
        dashboard_address="127.0.0.1:0",
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def run_tasks(
    func: Callable[[Any], Any],
    items: Iterable[Any],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    keys: Iterable[str] | None = None,
) -> Iterator[tuple[Any, Any, BaseException | None]]:
    """Run ``func(item)`` for every item; yield ``(item, result, error)`` as each finishes.

    Parameters
    ----------
    func : callable
        A picklable top-level function of one argument.
    items : iterable
        The work items (picklable).
    workers : int, optional
        Local worker processes (default: one per core; never more than the items);
        ``1`` runs in this process. Ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    keys : iterable of str, optional
        Dask task keys, one per item (unique); default: generated.

    Yields
    ------
    item, result, error
        ``error`` is the exception the task raised (and ``result`` None), so one failed
        item never loses the others.
    """
    items = list(items)
    if workers is not None and workers < 1:
        raise ParameterError(f"workers must be >= 1, got {workers}")
    if not items:
        return
    # never more local worker processes than items
    workers = min(workers or default_workers(), len(items))
    if scheduler is None and workers == 1:
        for item in items:
            try:
                yield item, func(item), None
            except Exception as exc:  # reported per item, like the cluster path
                yield item, None, exc
        return

    from distributed import as_completed

    with dask_client(workers=workers, scheduler=scheduler) as client:
        key_list = list(keys) if keys is not None else None
        futures = {}
        for index, item in enumerate(items):
            kwargs = {"pure": False}
            if key_list is not None:
                kwargs["key"] = key_list[index]
            futures[client.submit(func, item, **kwargs)] = item
        for future in as_completed(futures):
            item = futures[future]
            try:
                yield item, future.result(), None
            except Exception as exc:
                yield item, None, exc
            finally:
                future.release()
