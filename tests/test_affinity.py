"""``one_cpu`` (the in-process loops on one CPU) and the bench harness kept out of the GC."""

from __future__ import annotations

import gc
import os
import threading

import pytest

from gateway.affinity import one_cpu


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity call on this platform")
def test_one_cpu_pins_the_thread_and_its_new_threads_then_restores():
    before = os.sched_getaffinity(0)
    seen = {}
    with one_cpu() as cpu:
        inside = os.sched_getaffinity(0)
        t = threading.Thread(target=lambda: seen.update(child=os.sched_getaffinity(0)))
        t.start()
        t.join()
    assert cpu in before and inside == {cpu} and seen["child"] == {cpu}
    assert os.sched_getaffinity(0) == before
    with one_cpu(enabled=False) as cpu:
        assert cpu is None and os.sched_getaffinity(0) == before


def test_one_cpu_without_an_affinity_call_does_nothing(monkeypatch):
    monkeypatch.delattr(os, "sched_setaffinity", raising=False)
    with one_cpu() as cpu:
        assert cpu is None


def test_harness_out_of_gc_freezes_for_the_block_only():
    from gateway.cli.bench_gateway import harness_out_of_gc

    assert gc.get_freeze_count() == 0
    with harness_out_of_gc():
        assert gc.get_freeze_count() > 0
    assert gc.get_freeze_count() == 0


def test_find_rate_counts_a_rate_that_one_of_its_tries_kept(monkeypatch):
    """A stall in one try (the shared machine's) does not fail the rate if another try is clean."""
    import gateway.cli.bench_gateway as bg

    calls = []

    def fake(frames, end, configs, publish, timeout, rate, rx_queue, publish_every, pin):
        calls.append(rate)
        clean = rate <= 10000 and len([r for r in calls if r == rate]) == 2  # the 2nd try only
        return bg.PathResult("paced", 10, 1.0, 10, 10, 0, 0, 0, 20, dropped=0 if clean else 3,
                             sender_rate=rate)

    monkeypatch.setattr(bg, "run_virtual", fake)
    rate, tried = bg.find_rate([], None, [], True, 1.0, 64, low=1000.0, high=100000.0, steps=3, tries=2)
    assert tried[0] == (1000.0, True) and calls[:2] == [1000.0, 1000.0]
    assert 1000.0 <= rate <= 10000.0 and all(ok == (r <= 10000) for r, ok in tried)
    rate, tried = bg.find_rate([], None, [], True, 1.0, 64, low=1000.0, high=100000.0, steps=3, tries=1)
    assert rate == 0.0 and tried == [(1000.0, False)]  # one try: the stall counts
