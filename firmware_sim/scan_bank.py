"""The accelerator's scan bank (gateway/scan.py, docs/protocol.md ScanRequest / ScanBin).

Per bin a complex Morlet filter of ``SCAN_CYCLES`` cycles at the bin's centre (PyWavelets'
``cmor`` wavelet, its envelope cut at ``SUPPORT`` standard deviations as the tracker's are),
run over the record; the first and last half-span of the output (where the filter hangs over
the record's ends) are left out, and of the rest the bin keeps two accumulators, the mean of
``|c|^2`` and of ``|c|^4``. The power is scaled so that a unit-amplitude sinusoid at the centre
gives 0.5 (its mean square): PyWavelets' coefficients at scale ``s`` carry ``sqrt(s)``, and
the envelope cut at SUPPORT sigmas passes erf(SUPPORT / sqrt 2) of the centre's amplitude.
PyWavelets filters by differencing the wavelet's integral sampled on ``2**PRECISION`` points
(16: within 1 % of a direct convolution with the same taps from 4 Hz up at 1 kHz, 3 % low at
90 Hz, where the differencing acts as a slight low-pass; 12, its default, doubles a 4 Hz
bin's noise power). An FPGA computes the same responses with one octave's filters on every level of a half-band
pyramid; the emulator filters at the full rate, by FFT.
"""

from __future__ import annotations

import math

import numpy as np
import pywt

from gateway.scan import SCAN_CYCLES, SUPPORT

#: Bins filtered per call of PyWavelets (memory: that many complex rows of the record).
CHUNK = 8
#: PyWavelets' resolution of the wavelet's integral (module doc).
PRECISION = 16


def _wavelet():
    b = 2 * (SCAN_CYCLES / (2 * math.pi)) ** 2  # cmor bandwidth B: envelope exp(-t^2 / B)
    w = pywt.ContinuousWavelet(f"cmor{b:.12g}-1.0")
    half = SUPPORT * math.sqrt(b / 2)  # SUPPORT envelope sigmas, in the wavelet's time units
    w.lower_bound, w.upper_bound = -half, half
    return w, half


def scan(x, fs: float, freqs) -> tuple[np.ndarray, np.ndarray]:
    """(power, envelope statistic) of ``x`` (sampled at ``fs``) at each of ``freqs``."""
    x = np.asarray(x, dtype=float)
    freqs = np.asarray(freqs, dtype=float)
    w, half = _wavelet()
    gain = math.erf(SUPPORT / math.sqrt(2))  # the cut envelope's response at its centre
    power, envelope = np.full(len(freqs), np.nan), np.full(len(freqs), np.nan)
    for start in range(0, len(freqs), CHUNK):
        scales = fs / freqs[start:start + CHUNK]  # centre frequency 1 cycle per unit: f = fs / s
        coef, _ = pywt.cwt(x, scales, w, sampling_period=1.0 / fs, method="fft", precision=PRECISION)
        for j, s in enumerate(scales):
            edge = int(math.ceil(half * s))
            a = np.abs(coef[j, edge:len(x) - edge]) ** 2
            if a.size == 0 or not np.isfinite(a).all():
                continue
            m2 = float(a.mean())
            power[start + j] = 2.0 * m2 / s / gain**2
            envelope[start + j] = float((a * a).mean()) / (m2 * m2) - 1.0 if m2 > 0 else math.nan
    return power, envelope
