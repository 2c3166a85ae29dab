"""The separation rule (gateway/separation.py's doc, csrc/mgw_separation.h) written again in
Python, as the oracle of the C: the needed cycles per neighbour, the bisection for the most the
kernel accepts (its acceptance taken from constructing the tracker, the C's own check), the
clamp. It shares only the kernel's acceptance and the constants with the C."""

from __future__ import annotations

import math
from dataclasses import replace

from gateway.config import TrackerConfig
from gateway.errors import UsageError
from gateway.separation import LEAK, LEAKING_KINDS, LINE_LEAK, ROOM


def needed_cycles(f: float, power: float, others, leak: float = LEAK) -> float:
    """Cycles for a mode at ``f`` (Hz) of modal ``power`` to keep each ``(freq, power)`` of
    ``others`` below ``leak`` of its power; 0 when none needs it."""
    need = 0.0
    for f_j, p_j in others:
        ratio = p_j / (leak * power) if power > 0 else math.inf
        if f_j == f or ratio <= 1.0:
            continue
        need = max(need, f / abs(f_j - f) * math.sqrt(math.log(ratio)))
    return need


def largest_cycles(config: TrackerConfig, upto: float) -> float:
    """The most cycles (at most ``upto``) with which the kernel accepts ``config``'s mode,
    found by bisection on the kernel's own check (filter taps and estimator history)."""
    from gateway.kernel import ModeEstimator

    def fits(n: float) -> bool:
        try:
            ModeEstimator(replace(config, cycles=n))
        except UsageError:
            return False
        return True

    if fits(upto):
        return upto
    lo, hi = config.cycles, upto
    if not fits(lo):
        return lo  # the template itself does not fit: its own error comes when it is used
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def separating_configs(template: TrackerConfig, report) -> list[TrackerConfig]:
    """A configuration per mode of ``report`` (gateway.acquire.AcquisitionReport): the
    template's settings at the mode's frequency, with the cycles that separate it."""
    lines = [(c.freq_hz, c.power) for c in report.modes]
    lines += [(c.freq_hz, c.power) for c in report.rejected if c.kind in LEAKING_KINDS]
    harmonics = [(c.freq_hz, c.power) for c in report.harmonics]
    out = []
    for m in report.modes:
        config = template.with_f0(m.freq_hz)
        need = max(needed_cycles(m.freq_hz, m.power, lines), needed_cycles(m.freq_hz, m.power, harmonics, LINE_LEAK))
        if need > config.cycles:
            cap = ROOM * largest_cycles(config, need / ROOM)
            config = replace(config, cycles=max(config.cycles, min(need, cap)))
        out.append(config)
    return out
