"""Worker processes on one machine: the suites' evaluations and the training comparisons.

A pool is of fresh ``spawn`` processes, never forked ones: the renderer, ONNX Runtime and
PyTorch hold threads, and a forked child inherits their locks without the threads that would
release them. Each worker's networks get its share of the cores, since ONNX Runtime and
PyTorch would each start a thread per core in every worker, and threads that outnumber the
cores wait. (Work that outgrows one machine goes to Ray: ``eval/runner.py``.)
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor


def spawn_pool(
    workers: int, initializer: Callable | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A pool of ``workers`` fresh processes, each started by ``initializer(*initargs)``."""
    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(workers, context, initializer, initargs)


def threads_per_worker(workers: int) -> int:
    """The cores each of ``workers`` processes may use for its networks (at least one)."""
    return max(1, (os.cpu_count() or 1) // workers)
