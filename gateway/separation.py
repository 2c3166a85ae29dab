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
the mode's frequency (so that it can still be retuned down to ``ROOM`` of it). The rule runs
in C (csrc/mgw_separation.c, for a gateway's firmware as for the host); this module hands it
the acquisition's lines.
"""

from __future__ import annotations

from dataclasses import replace

from .config import TrackerConfig

from ._mgw_kernel import ffi, lib  # config needs the kernel too; its constants are never copied

#: Largest power of another line, relative to the mode's, at the mode's filter output
#: (MGW_SEPARATION_LEAK).
LEAK = lib.mgw_separation_constant(0)
#: The same for a harmonic line (kind "harmonic" of gateway.acquire; MGW_SEPARATION_LINE_LEAK).
LINE_LEAK = lib.mgw_separation_constant(1)
#: Fraction of the kernel's largest cycles at the mode's frequency used at most (the filter
#: then still fits when retuned down to this fraction of the frequency; MGW_SEPARATION_ROOM).
ROOM = lib.mgw_separation_constant(2)
#: Kinds of rejected lines that leak into a filter as modes do (gateway.acquire.KINDS).
LEAKING_KINDS = ("limit", "damping")


def _lines(pairs):
    pairs = list(pairs)
    return ffi.new("mgw_line[]", pairs or [(0.0, 0.0)]), len(pairs)


def _config(config: TrackerConfig):
    from .kernel import _fill_config

    return _fill_config(ffi, lib, config)


def needed_cycles(f: float, power: float, others, leak: float = LEAK) -> float:
    """Cycles for a mode at ``f`` (Hz) of modal ``power`` to keep each ``(freq, power)`` of
    ``others`` below ``leak`` of its power; 0 when none needs it."""
    lines, n = _lines(others)
    return float(lib.mgw_separation_needed(f, power, lines, n, leak))


def largest_cycles(config: TrackerConfig, upto: float) -> float:
    """The most cycles (at most ``upto``) with which the kernel accepts ``config``'s mode,
    found by bisection on the kernel's own check (filter taps and estimator history)."""
    return float(lib.mgw_separation_largest(_config(config), upto, ffi.new("mgw_mode *")))


def separating_configs(template: TrackerConfig, report) -> list[TrackerConfig]:
    """A configuration per mode of ``report`` (gateway.acquire.AcquisitionReport): the
    template's settings at the mode's frequency, with the cycles that separate it."""
    lines, n_lines = _lines([(c.freq_hz, c.power) for c in report.modes]
                            + [(c.freq_hz, c.power) for c in report.rejected if c.kind in LEAKING_KINDS])
    harmonics, n_harmonics = _lines([(c.freq_hz, c.power) for c in report.harmonics])
    scratch = ffi.new("mgw_mode *")
    out = []
    for m in report.modes:
        config = template.with_f0(m.freq_hz)
        cycles = float(lib.mgw_separation_cycles(_config(config), m.power, lines, n_lines, harmonics, n_harmonics,
                                                 scratch))
        out.append(config if cycles == config.cycles else replace(config, cycles=cycles))
    return out
