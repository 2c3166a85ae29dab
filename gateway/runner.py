"""The one receive loop of every live command (``run``'s gateway node, ``daq``).

:func:`serve` reads a python-can bus frame by frame and hands each to the command's handler;
it does what only a host does: idle and stop timing, a tick about every ``tick_every``
seconds (stale marks, flushing a live file, the start-up handshake's timers), a progress
callback about once a second, and reopening a bus that failed (an unplugged adapter). The
handler owns what the frames mean; the loop keeps no state of its own between runs.

Handler interface (duck-typed):

* ``bus`` (attribute): the bus to read; :func:`serve` sets it to the reopened one;
* ``frame(msg) -> bool``: one received frame; True if it counts as activity (resets the
  idle timer);
* ``tick(now)``: about every ``tick_every`` s, with or without frames;
* ``done`` (attribute): True once the stream has ended (end-of-stream heartbeat);
* ``bus_failed(exc)``: the bus raised; called before it is reopened;
* ``drained()``: the frames that were waiting have been handled (up to ``burst`` at a time):
  the moment to process what they brought in one go;
* ``waiting`` (attribute, optional): True while the handler waits under a bound of its own
  (the gateway node's scan, which a software accelerator may answer after a silence longer
  than the idle timeout): no idle timeout meanwhile.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import can


@dataclass
class Served:
    """Why :func:`serve` returned, and after how long."""

    reason: str  # "end_of_stream", "stopped", "max_seconds", "idle", "bus_lost"
    seconds: float
    detail: str = ""
    reconnects: int = 0


def serve(handler, idle_timeout: float, max_seconds: float | None = None,
          stop: Callable[[], bool] | None = None, progress: Callable[[], None] | None = None,
          reopen: Callable[[], can.BusABC] | None = None, reconnect_timeout: float = 10.0,
          tick_every: float = 0.2, poll: float = 0.2, burst: int = 512,
          clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> Served:
    """Serve ``handler.bus`` until the handler is done, ``stop()`` is true, ``max_seconds`` pass, no
    activity for ``idle_timeout`` s, or the bus fails and cannot be reopened (``reopen()``,
    retried for ``reconnect_timeout`` s; without ``reopen`` a failure ends the run at once)."""
    start = last = shown = ticked = clock()
    reconnects = 0
    while True:
        if handler.done:
            return Served("end_of_stream", clock() - start, reconnects=reconnects)
        if stop is not None and stop():
            return Served("stopped", clock() - start, reconnects=reconnects)
        now = clock()
        if max_seconds is not None and now - start >= max_seconds:
            return Served("max_seconds", now - start, reconnects=reconnects)
        if progress is not None and now - shown >= 1.0:
            progress()
            shown = now
        if now - ticked >= tick_every:
            handler.tick(now)
            ticked = now
            if handler.done:
                continue
        if now - last > idle_timeout and getattr(handler, "waiting", False):
            last = now  # the handler's bound applies; the idle time counts from its end
        if now - last > idle_timeout:
            handler.tick(now)  # the handler's own timers first (a start-up handshake's bound)
            if handler.done:
                continue
            return Served("idle", now - start, f"no frame for {idle_timeout:g} s", reconnects)
        wait = min(poll, max(idle_timeout - (now - last), 0.0) + 1e-3)
        if max_seconds is not None:
            wait = min(wait, max(max_seconds - (now - start), 0.0))
        n = 0
        try:
            bus = handler.bus
            msg = bus.recv(timeout=wait)
            while msg is not None:  # a burst: what is waiting, without the checks above
                n += 1
                if handler.frame(msg):
                    last = clock()
                if n >= burst or handler.done:
                    break
                msg = handler.bus.recv(timeout=0.0)  # (a failed send may have reopened it)
        except (can.CanError, OSError) as exc:
            handler.bus_failed(exc)
            bus, detail = reopen_bus(handler.bus, exc, reopen, reconnect_timeout, clock, sleep)
            if bus is None:
                return Served("bus_lost", clock() - start, detail, reconnects)
            handler.bus = bus
            reconnects += 1
            last = clock()
            continue
        if n:
            handler.drained()


def reopen_bus(bus, exc, reopen, timeout, clock=time.monotonic, sleep=time.sleep):
    """Open a failed bus again: (the new bus, "") or, without ``reopen`` or when it keeps
    failing for ``timeout`` s, (None, why not)."""
    if reopen is None:
        return None, f"bus failed: {exc}"
    try:
        bus.shutdown()
    except Exception:  # the old bus is gone; nothing more to release
        pass
    deadline = clock() + timeout
    while True:
        try:
            return reopen(), ""
        except (can.CanError, OSError, ValueError) as again:
            if clock() >= deadline:
                return None, f"bus failed ({exc}) and did not come back within {timeout:g} s: {again}"
            sleep(0.2)
