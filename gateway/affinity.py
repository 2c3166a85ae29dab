"""Run the threads of one loop on one CPU.

The threads of one Python interpreter share its GIL: they never run Python code in parallel.
Spread over several CPUs, every hand-off of the GIL from one thread to the other also waits
for the other CPU to wake the thread that takes it over, and a loop that hands over all the
time (the in-process accelerator and gateway of ``demo``; ``bench-gateway``'s sender thread
and node) spends much of its time waiting. On this project's 2-CPU test machines the paced
sender and node of ``bench-gateway`` lost frames from 35 000 frames/s on when spread, and none
up to 60 000 frames/s on one CPU; ``demo``'s loop, measured side by side, took 3.3-5 s on one
CPU against 4.7-15 s spread (the more the host is loaded, the larger the gap).

:func:`one_cpu` pins the calling thread, and so every thread it starts meanwhile (Linux
threads inherit their creator's affinity), to one of the CPUs it may use, and restores the
affinity afterwards. Where the platform has no affinity call it does nothing.
"""

from __future__ import annotations

import os
from contextlib import contextmanager


@contextmanager
def one_cpu(enabled: bool = True):
    """Pin the calling thread (and the threads it starts) to one CPU for the block; yields the
    CPU number, or None when not pinned (``enabled`` false, or no affinity on this platform)."""
    get = getattr(os, "sched_getaffinity", None)
    put = getattr(os, "sched_setaffinity", None)
    if not enabled or get is None or put is None:
        yield None
        return
    before = get(0)
    cpu = min(before)
    try:
        put(0, {cpu})
    except OSError:  # not allowed here (a container's cpuset, ...): run as before
        yield None
        return
    try:
        yield cpu
    finally:
        try:
            put(0, before)
        except OSError:
            pass
