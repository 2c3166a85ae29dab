"""Bad samples at the kernel level, beyond tests/test_tracker_behaviour.py, and fuzz regressions.

Documented behaviour (measured on the 10 Hz, 2 % rig, memory 10 s, 3-cycle filter):

* Clipped input (a saturated sensor): the clipping harmonics fall outside the filter band;
  clipping even 30 % of the samples (at one standard deviation) moves the frequency by
  < 1 % and the damping by < 0.5 pp. No flag is raised.
* DC offset: the real Morlet filter at 3 cycles passes DC with a gain of about 2.6 % (not
  zero: the Gaussian envelope is too short for the cosine to cancel it). An offset of one
  standard deviation changes nothing visible; at 10 std the leaked constant biases the
  AR(2) fit (+3 % frequency, damping 10 % instead of 2 %) without a flag; at 100 std the
  constant dominates, the fit has real poles and the kernel reports no valid estimate
  (REAL_POLES / HELD), never NaN. Remove the mean upstream.
* Two modes closer than the filter bandwidth (10 and 10.4 Hz, bandwidth about 3 Hz): one
  mode is reported between them, with the beating seen as extra damping (about 3 %). No flag.
* Very high damping (10 %, 20 %): the mode is wider than the filter; the estimates stay
  finite and mostly valid, but biased (frequency -11 % / -14 %, damping unreliable), with
  REAL_POLES flagged at times. The tracker is for lightly damped modes.
"""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.config import INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.errors import UsageError
from gateway.kernel import Tracker
from gateway.signal_io import read_signal

FS = 1000.0
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIELDS = ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz")


def track(x, f0=10.0, memory=10.0, precision="double"):
    e = Tracker(TrackerConfig(fs=FS, f0=f0, memory=memory), precision).process(x)
    for name in FIELDS:
        assert np.all(np.isfinite(e[name])), name
    ok = (e["status"] & INVALID_MASK) == 0
    tail = ok & (e["index"] > len(x) - 10 * FS)
    return e, tail


@pytest.fixture(scope="module")
def rig():
    return simulate("rig", duration=60.0, seed=1).signal


@pytest.fixture(scope="module")
def clean(rig):
    e, tail = track(rig)
    return e["freq_hz"][tail].mean(), e["damping"][tail].mean()


def test_clipped_input(rig, clean):
    s = np.std(rig)
    for level in (2.0, 1.0):
        x = np.clip(rig, -level * s, level * s)
        e, tail = track(x)
        assert tail.any()
        assert abs(e["freq_hz"][tail].mean() / clean[0] - 1) < 0.01
        assert abs(e["damping"][tail].mean() - clean[1]) < 0.005


def test_dc_offset(rig, clean):
    taps = Tracker(TrackerConfig(fs=FS, f0=10.0, memory=10.0)).taps
    dc_gain = abs(taps.sum())
    assert 0.01 < dc_gain < 0.05  # about 2.6 %
    s = np.std(rig)
    e, tail = track(rig + s)
    assert abs(e["freq_hz"][tail].mean() / clean[0] - 1) < 0.005
    assert abs(e["damping"][tail].mean() - clean[1]) < 0.005
    e, tail = track(rig + 100 * s)  # the constant dominates: no valid estimate, no NaN
    assert not tail.any()
    assert np.any(e["status"] & STATUS_BITS["real_poles"])


def test_two_modes_closer_than_the_bandwidth():
    a = simulate("rig", duration=60.0, seed=1, f0=10.0).signal
    b = simulate("rig", duration=60.0, seed=2, f0=10.4).signal
    e, tail = track(a + b, f0=10.2)
    f = e["freq_hz"][tail].mean()
    assert 10.0 < f < 10.4  # one mode between the two
    assert e["damping"][tail].mean() > 0.02  # the beating reads as extra damping


@pytest.mark.parametrize("zeta", [0.1, 0.2])
def test_very_high_damping_stays_finite(zeta):
    x = simulate("rig", duration=60.0, seed=1, zeta=zeta).signal
    e, tail = track(x)
    assert tail.any()
    assert abs(e["freq_hz"][tail].mean() / 10.0 - 1) < 0.2
    assert np.any(e["status"] & STATUS_BITS["real_poles"])


# ----------------------------------------------------------------------------- fuzz regressions
def test_fuzz_regression_decimation_overflow_is_a_config_error():
    # csrc/mgw_mode.c converted fs / (spp f0) to uint32 unchecked (UB for inf / > 2^32).
    with pytest.raises(UsageError):
        TrackerConfig(fs=1e300, f0=1e-10)
    with pytest.raises(UsageError):
        TrackerConfig(fs=1e12, f0=1e-3)


def test_fuzz_regression_float_damping_sigma_overflow():
    # float build: extreme damping on a 2-sample memory overflowed the damping variance to inf.
    path = glob.glob(os.path.join(ROOT, "fuzz", "corpus", "kernel_f32", "regression-inf-damping-sigma"))[0]
    data = open(path, "rb").read()
    b = data[1:10]  # fuzz_kernel.c's mapped configuration
    fs = 10 ** (1 + 4 * b[0] / 255)
    cfg = TrackerConfig(fs=fs, f0=fs * 0.6 * ((b[1] | b[2] << 8) + 1) / 65536, cycles=b[3] / 16,
                        memory=10 ** (b[4] / 64 - 2), tolerance=b[5] / 200, min_retune=b[6] / 32,
                        samples_per_period=b[7] / 6, estimator="riv", adapt=bool((b[8] >> 2) & 1))
    with np.errstate(invalid="ignore"):
        x = np.frombuffer(data[10 : 10 + (len(data) - 10) // 4 * 4], dtype="<f4").astype(np.float64)
    tracker = Tracker(cfg, "float")
    half = len(x) // 2
    e = np.concatenate([tracker.process(x[:half]), tracker.process(x[half:])])
    assert len(e) > 0
    for name in FIELDS:
        assert np.all(np.isfinite(e[name])), name


@pytest.mark.parametrize("content", [b"", b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (3"])
def test_fuzz_regression_bad_npy_is_a_usage_error(tmp_path, content):
    path = tmp_path / "bad.npy"
    path.write_bytes(content)
    with pytest.raises(UsageError):
        read_signal(str(path))
