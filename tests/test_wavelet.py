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


# Filter lengths with every odd residue modulo the kernel's eight partial sums, so that the last
# group of lanes is full, or holds one, three, five or seven taps against the zero padding.
_LENGTHS = {}
for _fw in np.linspace(9.0, 11.0, 41):
    _LENGTHS.setdefault((2 * wavelet_half_length(1000.0, float(_fw), 3.0) + 1) % 8, float(_fw))


@pytest.mark.parametrize("residue", sorted(_LENGTHS))
def test_fir_against_an_exactly_rounded_dot_product(residue):
    """mgw_wavelet_apply on every ring position class (start, wrap, end, where the last group of
    lanes reads past the newest sample) against math.fsum of the products (correctly rounded),
    and bit for bit against the numpy reference's summation order."""
    import math

    from gateway import _mgw_kernel
    from gateway.reference import MAX_TAPS, fir_output

    ffi, lib = _mgw_kernel.ffi, _mgw_kernel.lib
    fw = _LENGTHS[residue]
    w = ffi.new("mgw_wavelet *")
    assert lib.mgw_wavelet_design(w, 1000.0, fw, 3.0) == lib.MGW_OK
    taps = np.frombuffer(ffi.buffer(w.taps), dtype=np.float64)[: w.len].copy()
    assert np.array_equal(taps, wavelet_taps(1000.0, fw, 3.0))
    assert not np.frombuffer(ffi.buffer(w.taps), dtype=np.float64)[w.len : -(-w.len // 8) * 8].any()
    rng = np.random.default_rng(residue)
    ring = ffi.new("mgw_ring *")
    lib.mgw_ring_reset(ring)
    history = np.zeros(MAX_TAPS)
    checked = set()
    for block in [3, MAX_TAPS - 3 - 2, 1, 1, 2, 700, MAX_TAPS, 5, 1000]:
        x = rng.normal(size=block) * 10.0 ** rng.uniform(-3, 3)
        assert lib.mgw_ring_append(ring, ffi.cast("const mgw_real *", ffi.from_buffer(x)), block) == 0
        history = np.concatenate([history, x])[-MAX_TAPS:]
        checked.add(int(ring.pos))
        got = lib.mgw_wavelet_apply(w, ring)
        window = history[-len(taps):]
        exact = math.fsum(float(a) * float(b) for a, b in zip(taps, window))  # the sum correctly rounded
        scale = math.fsum(abs(float(a) * float(b)) for a, b in zip(taps, window))
        assert abs(got - exact) <= 1e-13 * scale
        assert got == fir_output(taps, history)  # same order of summation: same bits
    assert {0, MAX_TAPS - 1, MAX_TAPS - 2} <= checked  # start of the ring, next to its end


def test_ring_append_counts_and_zeroes_non_finite_samples():
    from gateway import _mgw_kernel

    ffi, lib = _mgw_kernel.ffi, _mgw_kernel.lib
    ring = ffi.new("mgw_ring *")
    lib.mgw_ring_reset(ring)
    x = np.array([1.0, np.nan, 2.0, np.inf, -np.inf, 3.0])
    assert lib.mgw_ring_append(ring, ffi.cast("const mgw_real *", ffi.from_buffer(x)), len(x)) == 3
    w = ffi.new("mgw_wavelet *")
    assert lib.mgw_wavelet_design(w, 1000.0, 400.0, 0.5) == lib.MGW_OK  # a short filter
    newest = np.frombuffer(ffi.buffer(ring.buf), dtype=np.float64)[ring.pos - 6 : ring.pos]
    assert list(newest) == [1.0, 0.0, 2.0, 0.0, 0.0, 3.0]
