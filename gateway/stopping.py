"""Stopping a live command: SIGINT and SIGTERM end the stream, they do not lose it.

A gateway runs as a service: Ctrl-C, ``kill``, systemd and docker stop it with SIGINT or
SIGTERM. :func:`stop_on_signals` turns the first of either into a request to stop, which the
receive loops (``GatewayNode.run``, ``daq.acquire``) check between frames, so they end as at
the accelerator's end of stream: every row so far committed, the counters printed, exit 0. A
second signal, for a loop that does not come back, raises KeyboardInterrupt as usual.
"""

from __future__ import annotations

import contextlib
import signal
import threading

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Set by a signal (or by :meth:`set`); the loops poll :meth:`is_set`."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signal: int | None = None  # the signal that asked, if any

    def set(self, signum: int | None = None) -> None:
        if self.signal is None:
            self.signal = signum
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    __bool__ = is_set

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal is not None else "stop requested"


@contextlib.contextmanager
def stop_on_signals(signals=STOP_SIGNALS):
    """Within the block, the first SIGINT/SIGTERM sets the yielded :class:`StopRequest`.

    Outside the main thread (where Python cannot install handlers) the request is only set
    by :meth:`StopRequest.set`. The previous handlers are restored on exit.
    """
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum, frame):
        if request.is_set():
            raise KeyboardInterrupt  # the second one: stop now
        request.set(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
