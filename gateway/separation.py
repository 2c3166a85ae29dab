"""Wavelet bandwidth for modes found together: enough cycles that each mode's filter keeps the
other lines out.

A filter of ``n`` Morlet cycles centred on ``f`` passes a line at ``f + df`` with the power gain
``exp(-(n df / f)^2)`` (its response is a Gaussian of standard deviation ``f / n``,
csrc/mgw_wavelet.c). With three cycles a strong neighbour comes through: on ``simulate chain``
(3.5, 11.3, 12.1, 20.2 and 30 Hz, displacement, so the lower modes are the stronger ones) the
trackers of the 20 and 30 Hz modes run to the 11-12 Hz pair. Here each mode gets the cycles
that bring every other line the acquisition saw (modes, modes left out by ``--modes``,
overdamped ones) below ``LEAK`` of the mode's own power at its filter's output, and a
harmonic line below ``LINE_LEAK`` (a sinusoid is what an AR(2) pole fits best: on
``chain-harmonic`` the 30 Hz mode beside the 24 Hz line stays within 2 % in 47 % of its
second half with 1 % leaks, 90 % with 0.1 %, seeds 0-7):

    n >= f / |f_j - f| * sqrt(ln(P_j / (leak P)))   for every line j with P_j > leak P,

at least the template's cycles and at most ``ROOM`` of the most the kernel's filter holds at
the mode's frequency (so that it can still be retuned down to ``ROOM`` of it).
"""

from __future__ import annotations

import math
from dataclasses import replace

from .config import TrackerConfig
from .errors import UsageError

#: Largest power of another line, relative to the mode's, at the mode's filter output.
LEAK = 0.01
#: Fraction of the kernel's largest cycles at the mode's frequency used at most (the filter
#: then still fits when retuned down to this fraction of the frequency).
ROOM = 0.8
#: The same for a harmonic line (kind "harmonic" of gateway.acquire).
LINE_LEAK = 0.001
#: Kinds of rejected lines that leak into a filter as modes do (gateway.acquire.KINDS).
LEAKING_KINDS = ("limit", "damping")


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
    from .kernel import ModeEstimator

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
