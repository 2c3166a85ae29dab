"""Shared by the HIL tests: the offline reference run and the comparison with a loop's results.

Tolerance of loop vs offline: the filtered samples cross the bus as float32 (relative
rounding 6e-8) and a retune's centre frequency as a multiple of 1e-4 Hz. The estimator
averages over its memory, so the estimates move by about 1e-7 relative; we allow 1e-5 on the
frequency, 1e-5 absolute on the damping ratio, 1e-3 relative on the sigmas, 1e-4 Hz on the
wavelet centre, and require the same status on every row.
"""

from __future__ import annotations

import numpy as np

from gateway.config import TrackerConfig
from gateway.kernel import Tracker
from gateway.results import merge, rows_from_estimates

SCENARIO_SECONDS = {"rig-ramp": 60.0, "flutter": 120.0}


def offline_rows(signal, fs, configs: list[TrackerConfig]):
    per_mode = [rows_from_estimates(Tracker(c).process(signal), k, fs) for k, c in enumerate(configs)]
    return merge(per_mode)


def assert_loop_matches_offline(loop, offline):
    assert len(loop) == len(offline) and len(loop) > 0
    np.testing.assert_array_equal(loop["mode"], offline["mode"])
    np.testing.assert_allclose(loop["time_s"], offline["time_s"], atol=1e-9)
    np.testing.assert_array_equal(loop["status"], offline["status"])
    np.testing.assert_allclose(loop["freq_hz"], offline["freq_hz"], rtol=1e-5)
    np.testing.assert_allclose(loop["damping"], offline["damping"], rtol=0, atol=1e-5)
    np.testing.assert_allclose(loop["freq_sigma_hz"], offline["freq_sigma_hz"], rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(loop["damping_sigma"], offline["damping_sigma"], rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(loop["wavelet_freq_hz"], offline["wavelet_freq_hz"], rtol=0, atol=1e-4)
