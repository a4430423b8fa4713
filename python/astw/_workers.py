"""Process pools that stop at once: when the main process is interrupted (Ctrl-C, or SIGTERM
where the command line turns it into one), pending jobs are cancelled and running workers
terminated, so that a long run stops within a second and its caller can remove the run's
partial files. Workers stop with the main process, and a worker's death costs the jobs it
broke one more run, not the whole run's remaining jobs.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

Job = TypeVar("Job")
Result = TypeVar("Result")


def _stop_with(main: multiprocessing.process.BaseProcess) -> None:
    """Ends this worker once ``main`` has died."""
    main.join()
    os._exit(128 + signal.SIGTERM)


def _worker_signals() -> None:
    """A worker leaves Ctrl-C to the main process, which stops it with SIGTERM (at its default
    here: a forked worker would otherwise run the main process's handler and go on). It also
    stops when the main process dies killed outright (SIGKILL, the OOM killer), with no chance
    to stop it: a worker would otherwise go on alone, writing files nobody renames. A thread
    waits for that death on the main process's sentinel, which any start method gives (fork,
    spawn, or a fork server's child, whose parent is the server)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    main = multiprocessing.parent_process()
    if main is not None:
        threading.Thread(target=_stop_with, args=(main,), name="astw-stop-with-main", daemon=True).start()


@contextlib.contextmanager
def pool(workers: int, jobs: int) -> Iterator[concurrent.futures.ProcessPoolExecutor]:
    """At most ``workers`` processes, and no more than ``jobs`` (each would start and find
    nothing to do): stopped at once if the block is left by an exception (Ctrl-C included),
    else shut down once their jobs are done.

    >>> with pool(workers=2, jobs=3) as executor:
    ...     sorted(executor.map(abs, [-1, -2, 3]))
    [1, 2, 3]
    """
    executor = concurrent.futures.ProcessPoolExecutor(
        max_workers=min(workers, max(jobs, 1)),
        initializer=_worker_signals,
    )
    try:
        yield executor
    except BaseException:
        processes = list(getattr(executor, "_processes", {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=1)
        raise
    executor.shutdown()


class WorkerKilled(RuntimeError):
    """A job's worker process died under it (the OOM killer, a signal), run alone."""


def each(
    function: Callable[[Job], Result],
    jobs: list[Job],
    workers: int,
    reported: tuple[type[BaseException], ...],
) -> Iterator[tuple[Job, Result | BaseException]]:
    """``function(job)`` of every job on a pool of ``workers``, as each finishes: its result,
    or the exception of a kind in ``reported`` that it raised.

    A worker that dies (killed for want of memory, say) breaks its pool, and every job the
    pool had not finished is lost with it; those run again on a new pool, for as long as a
    pool finishes any, then one at a time, each on a pool of its own, so that a job that kills
    its worker alone is told apart from those beside it (a ``WorkerKilled``).

    >>> sorted(each(abs, [-1, -2, 3], workers=2, reported=(ValueError,)))
    [(-2, 2), (-1, 1), (3, 3)]
    """
    pending, alone = list(jobs), False
    while pending:
        lost = []
        for part in [[job] for job in pending] if alone else [pending]:
            with pool(1 if alone else workers, len(part)) as executor:
                futures = {executor.submit(function, job): job for job in part}
                for future in concurrent.futures.as_completed(futures):
                    try:
                        yield futures[future], future.result()
                    except concurrent.futures.BrokenExecutor:
                        lost.append(futures[future])
                    except reported as error:
                        yield futures[future], error
        if alone:
            for job in lost:
                yield (
                    job,
                    WorkerKilled(
                        "its worker process was killed while working on it alone (by the OOM killer, or a "
                        "signal): give it more memory, or fewer --workers beside it"
                    ),
                )
            return
        alone = len(lost) == len(pending)  # no job finished: the one that kills is among them
        pending = lost
