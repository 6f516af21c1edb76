"""Where the units of work run: in this process, in local worker processes (``--jobs``),
or on a Dask cluster (``--scheduler``, :mod:`.cluster`). Each unit's results depend on
the unit alone (its seeds are fixed by its settings), so the three give the same results.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from ..errors import InputError
from .cluster import check_address, run_on_cluster

__all__ = ["CellOutput", "PARENT_POLL", "end_with_parent", "local_pool", "serial", "outputs", "check_workers"]

#: Seconds between two looks of a local worker at whether its parent still lives.
PARENT_POLL = 0.5
#: ``prctl`` option that has Linux signal a process when its parent ends (linux/prctl.h).
PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class CellOutput:
    """What computing a unit returns: its files (which the caller stores) and how it went."""

    key: str
    #: path relative to the cell folder -> content
    files: dict
    seconds: float
    code: str
    host: str


def check_workers(jobs: int, scheduler: str | None, what: str) -> None:
    """InputError (one line) for ``--jobs`` below 1, both ``--jobs`` and ``--scheduler``,
    or a scheduler address Dask cannot read (:func:`.cluster.check_address`); ``what``
    names the units (``'cells'``, ``'fits'``)."""
    if jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {jobs}")
    if jobs > 1 and scheduler:
        raise InputError(f"--jobs and --scheduler: choose one (the scheduler's workers run the {what})")
    if scheduler:
        check_address(scheduler)


def serial(cells, work):
    """``work(cell)`` of each cell in this process, in order."""
    for cell in cells:
        yield work(cell)


def end_with_parent(parent: int) -> None:
    """Initializer of a local worker process: it ends when ``parent`` (the process
    that started it) ends, however that ends, SIGKILL included.

    On Linux the kernel kills it then (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); everywhere,
    a thread that finds it re-parented ends it within :data:`PARENT_POLL` s. Ctrl-C is
    left to the parent, which stops its workers itself. A worker holds nothing to clean
    up: its cell's files lie in a folder of the parent's, which the parent removes."""
    import ctypes
    import signal
    import sys
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL)
        os._exit(1)

    if os.getppid() != parent:  # it ended before the line above took effect
        os._exit(1)
    threading.Thread(target=watch, name="mi-envmap parent watch", daemon=True).start()


def local_pool(cells, jobs: int, work):
    """``work(cell, scratch)`` of each cell in ``jobs`` spawned worker processes
    (:func:`end_with_parent`), outputs as they finish; the cells' temporary folders in
    ``scratch``, a folder of this process, removed at the end. ``work`` must be a
    module-level function (it is pickled by name)."""
    import multiprocessing
    import shutil
    import tempfile
    from concurrent.futures import ProcessPoolExecutor, as_completed

    scratch = tempfile.mkdtemp(prefix="mi-envmap-sweep-")
    earlier = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(cells)), mp_context=multiprocessing.get_context("spawn"),
                               initializer=end_with_parent, initargs=(os.getpid(),))
    try:
        futures = [pool.submit(work, cell, scratch) for cell in cells]
        for future in as_completed(futures):
            yield future.result()
    except BaseException:
        # the pool's workers: ProcessPoolExecutor has no public way to stop them before Python 3.14
        running = [p for p in multiprocessing.active_children() if p not in earlier]
        pool.shutdown(wait=False, cancel_futures=True)
        for process in running:
            process.kill()  # it holds nothing to clean up (see end_with_parent)
        raise
    finally:
        pool.shutdown(wait=True)
        shutil.rmtree(scratch, ignore_errors=True)


def outputs(todo, work, jobs: int, scheduler: str | None, client):
    """``work`` of each unit of ``todo``, outputs as they finish, from where the settings
    say they run: the Dask ``client`` of ``scheduler`` (:func:`.cluster.client_of`), else
    ``jobs`` local processes, else this process."""
    if not todo:
        return iter(())
    if client is not None:
        return run_on_cluster(todo, client, scheduler, work)
    if jobs > 1:
        return local_pool(todo, jobs, work)
    return serial(todo, work)
