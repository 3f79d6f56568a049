"""Threads for the bundle's normal equations (:class:`photokit.engine.SolverOptions` ``num_threads``).

numpy releases the interpreter lock inside its array loops, gathers and BLAS calls, so the parts of
one linearisation or one Schur reduction -- disjoint observations, disjoint camera pairs -- run at
once on separate cores without copying anything.  One pool, created on first use.
"""

from __future__ import annotations

import contextvars
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

__all__ = ["run", "split", "parts"]

_POOL: ThreadPoolExecutor | None = None
_LOCK = threading.Lock()


def _after_fork_in_child():  # a forked child has the pool object but not its threads: start afresh
    global _POOL, _LOCK
    _POOL, _LOCK = None, threading.Lock()


os.register_at_fork(after_in_child=_after_fork_in_child)


def parts(threads: int, pieces: int) -> int:
    """How many parts to cut ``pieces`` units of work into for ``threads`` threads: no more than the
    pieces, nor than the machine's cores (a thread per core is all the parts can use)."""
    return max(1, min(int(threads), int(pieces), os.cpu_count() or 1))


def run(tasks):
    """Call every callable of ``tasks`` at once -- all but the last in worker threads, the last in
    this one -- and return their results in order (an exception of any is raised here, after all
    have finished)."""
    global _POOL
    if not tasks:
        return []
    if len(tasks) == 1:
        return [tasks[0]()]
    with _LOCK:
        if _POOL is None or _POOL._max_workers < len(tasks) - 1:
            _POOL = ThreadPoolExecutor(max_workers=len(tasks) - 1, thread_name_prefix="photokit")
        pool = _POOL
    # each part runs in a copy of this thread's context: numpy's errstate is a context variable
    futures = [pool.submit(contextvars.copy_context().run, t) for t in tasks[:-1]]
    try:
        last = tasks[-1]()
    finally:
        done = [f.exception() for f in futures]  # wait for every part, even if this one failed
    for e in done:
        if e is not None:
            raise e
    return [f.result() for f in futures] + [last]


def split(bounds, parts):
    """Indices into the increasing array ``bounds`` (``bounds[0] = 0``, ``bounds[-1]`` the total work)
    that cut it into at most ``parts`` pieces of about equal work, none empty of indices; returns the
    increasing cut indices from 0 to ``len(bounds) - 1`` (fewer pieces when there are fewer indices)."""
    bounds = np.asarray(bounds)
    last = len(bounds) - 1
    if last < 1:
        raise ValueError("split needs at least one piece of work (two bounds)")
    want = bounds[-1] * np.arange(1, parts) / parts
    cuts = np.clip(np.searchsorted(bounds, want), 1, last)
    return np.unique(np.r_[0, cuts, last]).astype(np.int64)
