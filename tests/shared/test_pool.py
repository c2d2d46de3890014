"""The batch's thread pool (kernel.pool): the same results at any thread count, spinning or woken
from sleep, with two callers at once, and after a worker raised or the caller was interrupted."""

from __future__ import annotations

import threading
import time

import numba
import numpy as np
import pytest

from mav.shared.config import Architecture, Scenario
from mav.shared.kernel.pool import _POOLS, DONE, EPISODES, Pool, mark_done
from mav.shared.network import genome_length
from mav.shared.seeding import stream
from mav.shared.simulate import sample_starts, simulate


def _batch(n_genomes: int, n_epochs: int, seed: int):
    sc, arch = Scenario(), Architecture.from_number(5)
    g = stream(seed, 0).uniform(-3.0, 3.0, (n_genomes, genome_length(arch, sc.n_inputs)))
    g[::2, -1] = -60.0  # half the population never fires: long flights beside short ones
    return g, sc, arch, sample_starts(sc, arch, n_epochs, stream(seed, 1))


def _results(batch):
    res, _ = simulate(*batch)
    return res.ending, res.steps, res.d_end, res.fitness


@pytest.fixture
def workers(monkeypatch):
    """``workers(n)``: the batch's worker count, as ``simulate`` reads it from numba, whatever the
    machine's cores (the pool's threads are Python's own: one core runs them too, in turn)."""
    return lambda n: monkeypatch.setattr(numba, "get_num_threads", lambda: n)


def test_two_threads_equal_one_over_many_calls_spinning_and_after_sleeping(workers):
    batches = [_batch(n, e, s) for s, (n, e) in enumerate([(1, 1), (2, 1), (3, 7), (40, 5), (1, 64)])]
    workers(1)
    want = [_results(b) for b in batches]
    workers(2)
    for r in range(3):
        for b, w in zip(batches, want, strict=True):
            for got, exp in zip(_results(b), w, strict=True):
                np.testing.assert_array_equal(got, exp)
        time.sleep(0.05 if r == 0 else 0.0)  # longer than the helpers' spin: they sleep, then wake
    assert _POOLS[2].job_number >= 3 * (len(batches) - 1)  # on the pool (a 1-episode batch runs alone)


def test_two_callers_at_once_each_get_their_own_results(workers):
    batches = [_batch(30, 6, s) for s in (10, 11)]
    want = [_results(b) for b in batches]
    got: list = [None, None]
    errors: list = []

    def call(i: int) -> None:
        try:
            for _ in range(20):
                got[i] = _results(batches[i])
                for a, b in zip(got[i], want[i], strict=True):
                    np.testing.assert_array_equal(a, b)
        except BaseException as e:  # surfaced below
            errors.append(e)

    workers(2)
    threads = [threading.Thread(target=call, args=(i,)) for i in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors


def _fake_worker(fail_on_helper: bool = False, caller_interrupt: bool = False, helper_sleep: float = 0.0):
    """A Python stand-in for a compiled worker: takes an episode, maybe fails, says it is done."""
    main = threading.main_thread()

    def worker(counter):
        counter[EPISODES] += 1  # (under the GIL: the helpers wait for this)
        on_helper = threading.current_thread() is not main
        if on_helper:
            time.sleep(helper_sleep)
        if on_helper and fail_on_helper:
            raise ValueError("a helper's worker failed")
        if not on_helper and caller_interrupt:
            raise KeyboardInterrupt
        mark_done(counter)

    return worker


def test_a_helpers_error_reaches_the_caller_and_the_pool_goes_on():
    pool = Pool(1)
    with pytest.raises(ValueError, match="helper's worker failed"):
        pool.run(_fake_worker(fail_on_helper=True), (pool.counter,))
    pool.run(_fake_worker(), (pool.counter,))
    assert pool.counter[DONE] == 2


def test_an_interrupted_caller_waits_for_its_helper_and_the_next_job_runs():
    pool = Pool(1)
    t = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        pool.run(_fake_worker(caller_interrupt=True, helper_sleep=0.3), (pool.counter,))
    assert time.perf_counter() - t >= 0.3  # the helper's worker still held the job's arrays
    assert pool.finished.is_set()
    pool.run(_fake_worker(), (pool.counter,))
    assert pool.counter[DONE] == 2
