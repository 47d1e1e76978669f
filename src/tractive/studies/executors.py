"""Where batch work runs: this machine's processes (default) or a Dask cluster.

One interface for studies and fleet predictions: ``executor.map_unordered(fn, args)``
yields ``fn(*a)`` for each ``a`` in ``args`` as the results finish; an interrupted run loses
only the tasks running at the time. Results carry their own keys, so callers that sort them
get the same output whichever executor ran them.

* :class:`LocalExecutor` - ``jobs`` worker processes (fork where available, so workers
  start with the parent's imports); one job runs in this process.
* :class:`DaskExecutor` - ``scheduler="tcp://HOST:PORT"`` submits to a running cluster
  (``dask scheduler`` / ``dask worker``), ``n_local=N`` starts a LocalCluster of N
  single-threaded worker processes for this run. Needs the optional extra
  ``pip install tractive[dask]``.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Callable, Iterable, Iterator

from ..errors import InputError

SCHEDULER_HELP = "submit to a running Dask scheduler, tcp://HOST:PORT (needs tractive[dask])"
DASK_LOCAL_HELP = "start a Dask LocalCluster of N worker processes for this run (needs tractive[dask])"
JOBS_HELP = "local worker processes (default: all cores)"


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def make_executor(jobs: int | None = None, scheduler: str | None = None, dask_local: int | None = None):
    """Validate the executor options (``--jobs``, ``--scheduler``, ``--dask-local``) and build one."""
    given = [n for n, v in (("--jobs", jobs), ("--scheduler", scheduler), ("--dask-local", dask_local))
             if v is not None]
    if len(given) > 1:
        raise InputError(f"give one of --jobs, --scheduler, --dask-local, not {' and '.join(given)}",
                         field=given[1].lstrip("-"))
    if jobs is not None and jobs < 1:
        raise InputError(f"expected at least 1 job, found {jobs}", field="jobs")
    if dask_local is not None and not 1 <= dask_local <= 256:
        raise InputError(f"expected 1..256 Dask workers, found {dask_local}", field="dask-local")
    if scheduler is not None:
        s = scheduler.strip()
        host, _, port = s.removeprefix("tcp://").rpartition(":")
        if not s.startswith("tcp://") or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise InputError(f"expected tcp://HOST:PORT, found {scheduler!r}", field="scheduler")
    if scheduler is not None or dask_local is not None:
        if not dask_available():
            raise InputError("the Dask executor needs the optional extra: pip install 'tractive[dask]'",
                             field="scheduler" if scheduler is not None else "dask-local")
        return DaskExecutor(scheduler=scheduler, n_local=dask_local)
    return LocalExecutor(jobs)


def _fork_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else methods[0])


class LocalExecutor:
    """Worker processes on this machine."""

    kind = "local"

    def __init__(self, jobs: int | None = None):
        self.jobs = max(1, int(jobs or os.cpu_count() or 1))
        self._pool: ProcessPoolExecutor | None = None

    @property
    def description(self) -> str:
        return f"{self.jobs} local process{'es' if self.jobs > 1 else ''}"

    @property
    def workers(self) -> int:
        return self.jobs

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close(cancel=exc[0] is not None)
        return False

    def close(self, cancel: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if cancel:
            procs = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.terminate()
        else:
            pool.shutdown(wait=True)

    def map_unordered(self, fn: Callable, args: Iterable[tuple], started: Callable[[], None] | None = None
                      ) -> Iterator:
        """``fn(*a)`` for each ``a``, as they finish. ``started`` runs once the workers exist
        (start a progress display's thread only then: no fork happens while it runs).

        Every task is submitted at once: the queue is this process's memory, and a worker
        takes its next task the moment it is free instead of waiting for this process to
        hand it one (which, while ``started`` imports the display, left both workers idle for
        a third of a second). An interrupt cancels the queued tasks (:meth:`close`)."""
        items = list(args)
        if self.jobs == 1 or len(items) <= 1:
            if started:
                started()
            for a in items:
                yield fn(*a)
            return
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=min(self.jobs, len(items)), mp_context=_fork_context())
        pool = self._pool
        pending = {pool.submit(fn, *a) for a in items}
        if started:
            started()
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()


class DaskExecutor:
    """A Dask distributed cluster: an existing scheduler, or a LocalCluster for this run."""

    kind = "dask"

    def __init__(self, scheduler: str | None = None, n_local: int | None = None):
        self.scheduler = scheduler
        self.n_local = n_local
        self._client = None
        self._cluster = None

    @property
    def description(self) -> str:
        return f"Dask scheduler {self.scheduler}" if self.scheduler else f"Dask LocalCluster of {self.n_local}"

    def _connect(self):
        if self._client is not None:
            return self._client
        import logging

        from distributed import Client, LocalCluster
        try:
            if self.scheduler is not None:
                self._client = Client(self.scheduler, timeout="10s")
            else:
                # one thread per reverse-model call: the cluster has a process per worker
                self._cluster = LocalCluster(n_workers=self.n_local, threads_per_worker=1, processes=True,
                                             dashboard_address=None, silence_logs=logging.ERROR,
                                             env={"TRACTIVE_THREADS": "1"})
                self._client = Client(self._cluster)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler: {exc}", field="scheduler") from None
        return self._client

    @property
    def workers(self) -> int:
        info = self._connect().scheduler_info()
        return max(1, len(info.get("workers", {})))

    def __enter__(self):
        self._connect()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self, cancel: bool = False) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def map_unordered(self, fn: Callable, args: Iterable[tuple], started: Callable[[], None] | None = None
                      ) -> Iterator:
        from distributed import as_completed
        client = self._connect()
        items = list(args)
        limit = 2 * self.workers + 2
        it = iter(items)
        first = [client.submit(fn, *a, pure=False) for a in itertools.islice(it, limit)]
        if started:
            started()
        if not first:
            return
        ac = as_completed(first)
        for fut in ac:
            nxt = next(it, None)
            if nxt is not None:
                ac.add(client.submit(fn, *nxt, pure=False))
            result = fut.result()
            fut.release()
            yield result
