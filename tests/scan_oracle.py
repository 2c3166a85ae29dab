"""The scan's peak rules (csrc/mgw_scan.h) written again in numpy, as the oracle of the C
decision that gateway/scan.py calls: the bins' powers with NaN where not measured, the valleys
walked, the half-octave median taken by numpy, the rules applied in the header's order. It
shares only the request's bin grid and the constants with the C.
"""

from __future__ import annotations

import math

import numpy as np

from gateway.scan import (BINS_PER_OCTAVE, CONTRAST, LINE_ENVELOPE, MIN_AVERAGES, PROMINENCE_SIGMAS, SCAN_CYCLES,
                          SUPPORT)


def averages(f_hz: float, seconds: float) -> float:
    span = 2 * SUPPORT * SCAN_CYCLES / (2 * math.pi * f_hz)
    return max(seconds - span, 0.0) * math.sqrt(math.pi) * f_hz / SCAN_CYCLES


def _valley(power: np.ndarray, k: int, step: int) -> float:
    low, j = power[k], k
    while 0 <= j + step < len(power) and not power[j + step] > power[k]:
        j += step
        low = min(low, power[j])
    return low


def peaks(lo_hz: float, seconds: float, power, envelope) -> list[tuple[int, float, float, bool]]:
    """(bin, frequency, contrast, is a line) of each peak, in bin order."""
    power = np.asarray(power, dtype=float)
    envelope = np.asarray(envelope, dtype=float)
    freqs = lo_hz * 2.0 ** (np.arange(len(power)) / BINS_PER_OCTAVE)
    usable = np.isfinite(power) & (power > 0)
    power = np.where(usable, power, np.nan)
    logp = np.log(np.where(usable, power, 1.0))
    half = BINS_PER_OCTAVE // 2
    out = []
    for k in range(1, len(power) - 1):
        if not (usable[k - 1:k + 2].all() and power[k] > power[k - 1] and power[k] >= power[k + 1]):
            continue
        n_avg = averages(freqs[k], seconds)
        if n_avg < MIN_AVERAGES:
            continue
        valley = max(_valley(power, k, -1), _valley(power, k, +1))
        if power[k] / valley < 1 + PROMINENCE_SIGMAS / math.sqrt(n_avg):
            continue
        around = power[max(0, k - half):k + half + 1]
        contrast = power[k] / np.median(around[np.isfinite(around)])
        if contrast < CONTRAST:
            continue
        curvature = logp[k - 1] - 2 * logp[k] + logp[k + 1]
        shift = 0.5 * (logp[k - 1] - logp[k + 1]) / curvature if curvature < 0 else 0.0
        out.append((k, lo_hz * 2.0 ** ((k + shift) / BINS_PER_OCTAVE), float(contrast),
                    bool(envelope[k] < LINE_ENVELOPE)))
    return out
