"""The kernel's wavelet is PyWavelets' cmorB-1.0 at scale fs/fw, real part, unit gain at fw."""

import numpy as np
import pytest
import pywt

from gateway.config import TrackerConfig
from gateway.kernel import Tracker
from gateway.reference import wavelet_bandwidth, wavelet_half_length, wavelet_taps


@pytest.mark.parametrize("fs,fw,cycles", [(1000.0, 10.0, 3.0), (1000.0, 37.5, 5.0), (256.0, 9.1, 2.0)])
def test_taps_are_pywavelets_cmor(fs, fw, cycles):
    b = wavelet_bandwidth(cycles)
    wavelet = pywt.ContinuousWavelet(f"cmor{b!r}-1.0")
    half = wavelet_half_length(fs, fw, cycles)
    scale = fs / fw
    # Sample PyWavelets' own psi on the kernel's grid u = k / scale (PyWavelets keeps the
    # bounds in single precision, so its grid is exact to about 1e-7).
    wavelet.lower_bound, wavelet.upper_bound = -half / scale, half / scale
    psi, u = wavelet.wavefun(length=2 * half + 1)
    grid = (np.arange(2 * half + 1) - half) / scale
    assert np.allclose(u, grid, rtol=0, atol=1e-6)
    # PyWavelets' definition at its own grid: exp(-u^2/B) exp(2 pi i u) / sqrt(pi B).
    formula = np.exp(-u * u / b) * np.exp(2j * np.pi * u) / np.sqrt(np.pi * b)
    assert np.allclose(psi, formula, rtol=1e-6, atol=1e-9)  # PyWavelets holds B in single precision
    ours = Tracker(TrackerConfig(fs=fs, f0=fw, cycles=cycles)).taps
    ok = np.abs(np.real(psi)) > 1e-3 * np.abs(psi).max()
    ratio = ours[ok] / np.real(psi)[ok]
    assert np.allclose(ratio, ratio[0], rtol=1e-4)  # equal up to normalisation (and the grid)
    assert np.allclose(ours, wavelet_taps(fs, fw, cycles), rtol=1e-12, atol=1e-15)
    # The scale corresponds to fw according to PyWavelets.
    fresh = pywt.ContinuousWavelet(f"cmor{b!r}-1.0")
    assert pywt.scale2frequency(fresh, scale) * fs == pytest.approx(fw, rel=1e-6)


def test_envelope_width_is_cycles_over_frequency():
    fs, fw, cycles = 1000.0, 10.0, 3.0
    taps = wavelet_taps(fs, fw, cycles)
    half = wavelet_half_length(fs, fw, cycles)
    assert half == int(np.ceil(3 * cycles * fs / (2 * np.pi * fw)))
    k = np.arange(-half, half + 1)
    env = np.exp(-((k * fw / fs) ** 2) / wavelet_bandwidth(cycles))
    sigma = np.sqrt(np.sum(k**2 * env**2) / np.sum(env**2)) * np.sqrt(2)
    assert sigma / fs == pytest.approx(cycles / (2 * np.pi * fw), rel=0.02)
    assert len(taps) == 2 * half + 1


@pytest.mark.parametrize("fw", [5.0, 10.0, 40.0])
def test_unit_gain_at_centre(fw):
    fs = 1000.0
    taps = wavelet_taps(fs, fw, 3.0)
    half = len(taps) // 2
    k = np.arange(-half, half + 1)
    h = np.sum(taps * np.exp(-2j * np.pi * fw * k / fs))
    assert abs(h) == pytest.approx(1.0, rel=1e-12)
    # Far from the centre the response is small (a band-pass filter).
    far = abs(np.sum(taps * np.exp(-2j * np.pi * 3 * fw * k / fs)))
    assert far < 5e-3  # truncated at 3 sigma: sidelobes near -55 dB
