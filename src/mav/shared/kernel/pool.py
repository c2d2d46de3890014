"""The batch's threads: one compiled worker per thread, started and joined without waking a sleeper.

``run_batch`` runs its worker on ``n`` threads at once, the calling thread among them. Handing a
job to a sleeping Python thread costs a futex wake and a GIL hand-over on each side, 80-250 µs a
call on a 2-core VM, which is a tenth of a generation of short random flights (numba's ``prange``
had no such cost, but compiling a parallel loop around the worker added 8-12 s per path). So the
helper threads wait for the next job spinning in compiled code that holds no GIL, and the job
signals itself from compiled code too:

- the job's ``counter`` is the pool's own int64 array: slot ``EPISODES`` the episode counter the
  workers share (``atomic_fetch_add``), ``JOB`` the job's number, ``DONE`` the workers finished;
- a helper spins until ``JOB`` holds the next number and the caller's worker has taken its first
  episode (so the caller has released the GIL: the helper's own call starts at once);
- every worker adds 1 to ``DONE`` as its last act, and the caller spins until all have, and
  until every helper is back in its compiled wait (``IDLE`` counts its returns there): a helper
  returning to Python needs the GIL for a moment, and takes it while the caller holds none.

A helper that found no job for ``IDLE_SPINS`` (a few milliseconds) sleeps on a condition, and the
caller spins on ``DONE`` only as long before it waits on an event: an idle pool costs nothing, a
long job no busy core. Results never depend on any of this: each episode writes its own slots.
"""

from __future__ import annotations

import threading

import numpy as np
from numba import config, njit

from mav.shared.kernel.intrinsics import atomic_fetch_add, atomic_load, spin_pause

EPISODES, JOB, DONE, IDLE = 0, 8, 16, 24  # slots of the counter, a cache line apart
COUNTER_SLOTS = 32
IDLE_SPINS = 1 << 16
"""Spins (an atomic read and the CPU's pause hint each, about 2-3 ms here) before a helper sleeps
or the caller waits."""


@njit(cache=True, nogil=True)
def _await_job(counter, job, spins):
    """Say so (counter[IDLE] + 1), then spin until counter[JOB] == job and counter[EPISODES] >= 1
    (the job's caller is in its worker); False after ``spins`` reads."""
    atomic_fetch_add(counter, IDLE, 1)
    for _ in range(spins):
        if atomic_load(counter, JOB) == job and atomic_load(counter, EPISODES) >= 1:
            return True
        spin_pause()
    return False


@njit(cache=True, nogil=True)
def _await_done(counter, n, idle, spins):
    """Spin until counter[DONE] >= n, then until counter[IDLE] >= idle; False after ``spins`` reads."""
    for _ in range(spins):
        if atomic_load(counter, DONE) >= n:
            break
        spin_pause()
    else:
        return False
    for _ in range(spins):
        if atomic_load(counter, IDLE) >= idle:
            break
        spin_pause()
    return True


@njit(cache=True, nogil=True)
def mark_done(counter):
    """A worker's last act (from Python when its call raised): one more worker finished."""
    atomic_fetch_add(counter, DONE, 1)


class Pool:
    """``n_helpers`` daemon threads that run ``run``'s jobs beside the calling thread."""

    def __init__(self, n_helpers: int) -> None:
        self.n_helpers = n_helpers
        self.counter = np.zeros(COUNTER_SLOTS, dtype=np.int64)
        self.lock = threading.Lock()  # one job at a time; a second caller runs alone
        self.cond = threading.Condition()
        self.job_number = 0
        self.job: tuple | None = None
        self.errors: list[BaseException] = []
        self.finished = threading.Event()
        self.finished.set()
        self.helpers_done = 0
        for h in range(n_helpers):
            threading.Thread(target=self._helper, daemon=True, name=f"mav-kernel-{h + 1}").start()

    def _helper(self) -> None:
        seen = 0
        while True:
            if not _await_job(self.counter, seen + 1, IDLE_SPINS):
                with self.cond:
                    while self.job_number == seen:
                        self.cond.wait()
            seen += 1
            worker, args = self.job
            try:
                worker(*args)
            except BaseException as e:  # the caller re-raises it
                self.errors.append(e)
                mark_done(self.counter)
            with self.cond:
                self.helpers_done += 1
                if self.helpers_done == self.n_helpers:
                    self.finished.set()

    def run(self, worker, args: tuple) -> None:
        """``worker(*args)`` on every helper and on this thread, until each returns. The args'
        counter must be ``self.counter``; the caller holds ``self.lock``."""
        self.finished.wait()  # an earlier job interrupted in the caller (Ctrl-C) finishes first
        c = self.counter
        c[EPISODES] = 0
        c[DONE] = 0
        with self.cond:
            self.finished.clear()
            self.helpers_done = 0
            self.job = (worker, args)
            self.job_number += 1
            c[JOB] = self.job_number
            self.cond.notify_all()
        try:
            worker(*args)
        except BaseException:
            mark_done(c)
            raise
        finally:  # each helper said IDLE once when it started, and once after each job
            if not _await_done(c, self.n_helpers + 1, self.n_helpers * (self.job_number + 1), IDLE_SPINS):
                self.finished.wait()
        if self.errors:
            raise self.errors.pop()


_POOLS: dict[int, Pool] = {}


def pool_for(n_workers: int) -> Pool | None:
    """The process's pool for ``n_workers`` threads, locked for the caller (release ``pool.lock``
    after ``run``); None when another thread is using it (that caller then runs alone)."""
    if config.DISABLE_JIT:  # interpreted workers hold the GIL: one at a time is as fast
        return None
    pool = _POOLS.get(n_workers)
    if pool is None:
        pool = _POOLS.setdefault(n_workers, Pool(n_workers - 1))
    return pool if pool.lock.acquire(blocking=False) else None
