"""A batch of paths scored on every core: the scoring kernels release the GIL (numba's nogil), and each path's
values depend on that path alone, so the batch's rows are split into contiguous ranges, one a thread, and
the results are the very same as from one thread (each thread keeps its own cell marks, cell_walk.Stamps).

HYBRIDPLAN_THREADS sets how many threads (1: the calling thread alone, as a batch job running one process a
core would want); by default the cores this process may run on, at most MAX_THREADS. Work that holds the GIL
goes to a process forked beside this one instead (`can_fork_beside`, `start_beside`), where there are two threads.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

# Measured on 2 cores only. Each thread keeps its own cell marks (4 bytes a cell, 8 with the hindrance: 64 MB at
# 4096 x 4096), so the default stays at a few; HYBRIDPLAN_THREADS may ask for more.
MAX_THREADS = 4
# Fewer rows than this are scored in the calling thread: handing a range to another thread costs some 50 us,
# more than a few short paths take (a refit scores one curve at a time).
MIN_ROWS = 8

_pool: ThreadPoolExecutor | None = None
_pool_threads = 0  # the pool's workers


def _forget_pool() -> None:
    """In a forked child: the pool's threads stayed in the parent, and work handed to it would wait for ever
    (a process pool forked after a run scored anything, as benchmarks/lattice.py's is); the child makes its own."""
    global _pool, _pool_threads
    _pool, _pool_threads = None, 0


os.register_at_fork(after_in_child=_forget_pool)


def thread_count() -> int:
    """The threads a batch is scored with: HYBRIDPLAN_THREADS, or the cores this process may use (at most
    MAX_THREADS)."""
    named = os.environ.get("HYBRIDPLAN_THREADS", "").strip()
    if named:
        try:
            return max(1, int(named))
        except ValueError:
            from hybridplan.errors import InputError

            raise InputError(f"HYBRIDPLAN_THREADS={named!r}: expected a whole number of threads") from None
    return max(1, min(MAX_THREADS, len(os.sched_getaffinity(0))))


def can_fork_beside() -> bool:
    """Whether work may go to a forked process beside this one: on Linux (where fork is the way to start one
    that has what this one has computed), with two threads or more to use (thread_count: HYBRIDPLAN_THREADS=1
    keeps a run to one core), and not from a daemonic process (a multiprocessing.Pool's worker may not start
    one)."""
    import multiprocessing

    return sys.platform.startswith("linux") and thread_count() >= 2 and not multiprocessing.current_process().daemon


def start_beside(target: Callable[..., None], args: tuple, name: str):
    """Start `target(*args)` in a process forked beside this one (where can_fork_beside holds) and return it
    (a multiprocessing.Process): it starts with all this one has computed and holds a GIL of its own."""
    import multiprocessing
    import warnings

    child = multiprocessing.get_context("fork").Process(target=target, args=args, name=name, daemon=True)
    with warnings.catch_warnings():
        # Python 3.12 on warns of fork() in a process with threads: a lock one of them holds stays held in the
        # child. Ours hold none between batches (the scoring pool's wait for work; the child makes its own pool,
        # _forget_pool), and a fork is started only between batches.
        warnings.filterwarnings("ignore", message=".*use of fork\\(\\) may lead to deadlocks",
                                category=DeprecationWarning)
        child.start()
    return child


def in_background() -> None:
    """Called first in a process start_beside started for work its parent will take (pipeline.LimitAhead,
    replan_ahead.WorkAhead): it runs on what the parent leaves of the cores (at normal priority, its work where
    it went unused slowed the parent: random-32-32-20's command 1.21 x), and a Ctrl-C is the parent's to answer,
    which ends it (`end_beside`)."""
    import signal

    os.nice(10)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def end_beside(process, results) -> None:
    """End a process start_beside started (killed if it still runs) and close the end of the pipe its results
    came through."""
    if process.is_alive():
        process.kill()
    process.join()
    results.close()


def over_rows(count: int, work: Callable[[int, int], None], min_rows: int = MIN_ROWS) -> None:
    """Call `work(lo, hi)` on contiguous ranges that cover rows 0 .. count - 1 once each, the last in this
    thread and the others in the pool's, and return when all are done (a range's exception is raised here).
    `work` must write only its own rows of the outputs. `min_rows`: the fewest rows worth a thread."""
    # too few rows for two ranges (a refit's single curve, thousands of calls a run): no thread count to look up
    threads = 1 if count < 2 * min_rows else min(thread_count(), count // min_rows)
    if threads <= 1:
        work(0, count)
        return
    global _pool, _pool_threads
    if _pool_threads < threads - 1:
        if _pool is not None:
            _pool.shutdown(wait=False)  # a smaller pool, from a smaller HYBRIDPLAN_THREADS
        _pool = ThreadPoolExecutor(max_workers=threads - 1, thread_name_prefix="hybridplan-score")
        _pool_threads = threads - 1
    bounds = [count * k // threads for k in range(threads + 1)]
    pending = [_pool.submit(work, bounds[k], bounds[k + 1]) for k in range(threads - 1)]
    work(bounds[-2], bounds[-1])
    for done in pending:
        done.result()


def each(work: Callable[[T], R], items: Sequence[T]) -> list[R]:
    """[work(item) for item in items] on thread_count() threads at once, in a pool of its own that takes the
    items in order as its threads come free: for a few long, independent jobs that release the GIL for most
    of their time (the epigraph NLP's QP solves). The results are in the items' order, and the same on any
    count of threads when each job's depends on its item alone."""
    threads = min(thread_count(), len(items))
    if threads <= 1:
        return [work(item) for item in items]
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="hybridplan-each") as pool:
        return list(pool.map(work, items))
