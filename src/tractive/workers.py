"""Worker processes that end with their parent.

:func:`process_pool` is the one way tractive starts a process pool. Each worker asks the
kernel to kill it when its parent dies (Linux ``PR_SET_PDEATHSIG``) and, elsewhere or as
a backstop, a watchdog thread ends it once its parent process is gone, so a killed or
terminated run leaves no worker behind. A worker that dies makes the pool raise
``BrokenProcessPool``; callers turn that into :class:`tractive.errors.RunError` with the
resume hint.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time

WATCHDOG_PERIOD_S = 1.0


def _watchdog(parent: int) -> None:
    while True:
        time.sleep(WATCHDOG_PERIOD_S)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)        # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - not Linux: the watchdog alone does it
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)           # the parent handles Ctrl-C and stops us
    # one thread per reverse-model call: the pool already has a process per core
    os.environ["TRACTIVE_THREADS"] = "1"
    fused = sys.modules.get("tractive.reverse.fused")
    if fused is not None:
        fused.set_threads(1)
    if os.getppid() != parent:                             # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watchdog, args=(parent,), daemon=True).start()


def pool_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else methods[0])


def process_pool(jobs: int):
    """A ``ProcessPoolExecutor`` of ``jobs`` workers that die with this process."""
    from concurrent.futures import ProcessPoolExecutor
    return ProcessPoolExecutor(max_workers=jobs, mp_context=pool_context(), initializer=_worker_init,
                               initargs=(os.getpid(),))


def stop_pool(ex) -> None:
    """Cancel queued work and terminate the workers now."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
