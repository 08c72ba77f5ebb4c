"""Worker processes on one machine: the suites' evaluations and the training comparisons.

A pool is of fresh ``spawn`` processes, never forked ones: the renderer, ONNX Runtime and
PyTorch hold threads, and a forked child inherits their locks without the threads that would
release them. Each worker's networks get its share of the cores, since ONNX Runtime and
PyTorch would each start a thread per core in every worker, and threads that outnumber the
cores wait. (Work that outgrows one machine goes to Ray: ``eval/runner.py``.)

Interruption: Ctrl-C reaches every process of the terminal's group, workers included. The
workers ignore it, so that the parent alone decides what happens: it stops the pool at once
(the queued tasks cancelled, the running ones' processes ended) and keeps what had come back.
Without this, ``ProcessPoolExecutor``'s exit waits for every queued task, which with many small
tasks looks like a hang.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager


def _start_worker(initializer: Callable | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C (module docstring)
    if initializer is not None:
        initializer(*initargs)


@contextmanager
def spawn_pool(
    workers: int, initializer: Callable | None = None, initargs: tuple = ()
) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` fresh processes, each started by ``initializer(*initargs)``; left
    by an exception (Ctrl-C included), it is stopped without waiting for its tasks."""
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(workers, context, _start_worker, (initializer, initargs))
    try:
        yield pool
    except BaseException:
        stop(pool)
        raise
    pool.shutdown(wait=True)


def stop(pool: ProcessPoolExecutor) -> None:
    """Cancel a pool's queued tasks and end its processes now (the running tasks are lost)."""
    processes = list((pool._processes or {}).values())  # no public handle before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=2)
        if process.is_alive():  # still starting up, or deaf to SIGTERM: ended for certain
            process.kill()
            process.join()
    # With its processes gone, the pool's manager thread ends at once; joined here, it cannot
    # be woken through a pipe already closed by the interpreter's exit (an OSError at exit).
    pool.shutdown(wait=True)


def threads_per_worker(workers: int) -> int:
    """The cores each of ``workers`` processes may use for its networks (at least one)."""
    return max(1, (os.cpu_count() or 1) // workers)
