"""gateway.runner.serve, the one receive loop of the live commands, on a scripted bus and clock."""

from __future__ import annotations

import can
import pytest

from gateway.runner import serve


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


_BUSES: list = []


@pytest.fixture(autouse=True)
def shut_every_bus():
    yield
    while _BUSES:
        bus = _BUSES.pop()
        if not bus.closed:
            bus.shutdown()


class ScriptedBus(can.BusABC):
    """recv() plays a script: a frame, None (a timeout: the clock moves on), or an exception."""

    def __init__(self, clock, script):
        super().__init__(channel="scripted")
        self.clock, self.script, self.closed = clock, list(script), False
        _BUSES.append(self)

    def send(self, msg, timeout=None):
        pass

    def recv(self, timeout=None):
        if not self.script:
            self.clock.t += timeout or 0.0
            return None
        item = self.script.pop(0)
        if isinstance(item, Exception):
            raise item
        if item is None:
            self.clock.t += timeout or 0.0
            return None
        self.clock.t += 0.001
        return item

    def _recv_internal(self, timeout):  # pragma: no cover - recv is overridden
        return None, False

    def shutdown(self):
        self.closed = True
        super().shutdown()


class Handler:
    def __init__(self, bus, end_after=None):
        self.bus, self.frames, self.ticks, self.drains, self.failures = bus, [], [], 0, []
        self.end_after = end_after
        self.done = False

    def frame(self, msg):
        self.frames.append(msg)
        if self.end_after is not None and len(self.frames) >= self.end_after:
            self.done = True
        return msg.arbitration_id != 0x7FF  # 0x7FF: a frame that is no activity

    def tick(self, now):
        self.ticks.append(now)

    def drained(self):
        self.drains += 1

    def bus_failed(self, exc):
        self.failures.append(exc)


def msg(i=0x100):
    return can.Message(arbitration_id=i, data=bytes(8), is_extended_id=False)


def test_ends_at_the_end_of_stream_handling_waiting_frames_as_a_burst():
    clock = Clock()
    h = Handler(ScriptedBus(clock, [msg(), msg(), msg(), None, msg()]), end_after=4)
    got = serve(h, idle_timeout=5.0, clock=clock)
    assert got.reason == "end_of_stream" and len(h.frames) == 4
    assert h.drains == 2  # the first three in one burst, then the fourth


def test_idle_counts_only_activity_and_ticks_keep_coming():
    clock = Clock()
    h = Handler(ScriptedBus(clock, [msg()] + [msg(0x7FF), None] * 40))
    got = serve(h, idle_timeout=2.0, clock=clock, tick_every=0.2, poll=0.2)
    assert got.reason == "idle" and got.detail == "no frame for 2 s"
    assert 2.0 < got.seconds < 2.6
    gaps = [b - a for a, b in zip(h.ticks, h.ticks[1:])]
    assert len(h.ticks) >= 9 and max(gaps) < 0.45


def test_stop_and_max_seconds():
    clock = Clock()
    calls = []
    h = Handler(ScriptedBus(clock, []))
    got = serve(h, idle_timeout=50.0, stop=lambda: calls.append(1) or len(calls) > 3, clock=clock)
    assert got.reason == "stopped"
    h = Handler(ScriptedBus(clock, []))
    got = serve(h, idle_timeout=50.0, max_seconds=1.0, clock=clock)
    assert got.reason == "max_seconds" and 1.0 <= got.seconds < 1.3


def test_a_failed_bus_is_reopened_and_the_handler_told():
    clock = Clock()
    first = ScriptedBus(clock, [msg(), can.CanError("adapter gone")])
    second = ScriptedBus(clock, [msg(), msg()])
    opened = []

    def reopen():
        opened.append(1)
        if len(opened) < 3:
            raise can.CanError("not yet")
        return second

    h = Handler(first, end_after=3)
    got = serve(h, idle_timeout=5.0, reopen=reopen, reconnect_timeout=5.0, clock=clock,
                sleep=lambda s: setattr(clock, "t", clock.t + s))
    assert got.reason == "end_of_stream" and got.reconnects == 1
    assert h.bus is second and first.closed and len(opened) == 3
    assert [str(e) for e in h.failures] == ["adapter gone"]


@pytest.mark.parametrize("reopen", [None, "never"])
def test_a_bus_that_stays_lost_ends_the_run_saying_why(reopen):
    clock = Clock()

    def never():
        raise can.CanError("still gone")

    h = Handler(ScriptedBus(clock, [can.CanError("adapter gone")]))
    got = serve(h, idle_timeout=50.0, reopen=never if reopen else None, reconnect_timeout=1.0, clock=clock,
                sleep=lambda s: setattr(clock, "t", clock.t + s))
    assert got.reason == "bus_lost"
    if reopen:
        assert "did not come back within 1 s: still gone" in got.detail and clock.t - 100.0 >= 1.0
    else:
        assert got.detail == "bus failed: adapter gone"
