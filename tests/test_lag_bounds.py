"""The frequency's bound while the mode drifts (issue 12, part 3): the larger of the variance's
and the lag's, the lag read from the two least-squares guides. Oracles: the simulated truth
during a ramp, and the Cramer-Rao bound at rest."""

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.config import INVALID_MASK, TrackerConfig
from gateway.crb import mode_crb
from gateway.kernel import Tracker


@pytest.mark.parametrize("seed", [0, 3, 7])
def test_bounds_cover_the_truth_while_the_mode_drifts(seed):
    """rig-ramp (10 -> 15 Hz over 20..80 s), memory 6 s, 3 cycles: the estimate lags the mode by
    about its memory's mean age times the slope, more than its variance. Every valid estimate
    during the ramp: the truth inside the 3-sigma frequency bounds at least 88 % of the time.
    With the variance alone these seeds were covered 66 %, 65 % and 67 % of the time; with the
    larger of the variance's and the lag's bound 91 %, 94 % and 91 %; today 93 %, 97 % and 93 %."""
    sim = simulate("rig-ramp", seed=seed)
    est = Tracker(TrackerConfig(fs=sim.fs, f0=10.0, memory=6.0, cycles=3.0)).process(sim.signal)
    t = est["index"] / sim.fs
    during = ((est["status"] & INVALID_MASK) == 0) & (t >= 20.0) & (t <= 80.0)
    err = np.abs(est["freq_hz"] - sim.truth_freq[est["index"], 0])[during]
    covered = np.mean(err <= 3.0 * est["freq_sigma_hz"][during])
    assert covered >= 0.88, f"truth inside 3 sigma {100 * covered:.1f} % of the ramp"


def test_bounds_cover_the_truth_95_percent_of_the_ramps():
    """Issue 12's target: the truth inside the 3-sigma frequency bounds >= 95 % of the time during
    the ramps, pooled over every valid estimate of 16 seeds (rig-ramp, memory 6 s, 3 cycles).
    MGW_LAG_ONSET was chosen on seeds 0-7 (95.5 %); seeds 8-15 are held out (95.1 %). With the
    larger of the variance's and the lag's bound (MGW_LAG_ONSET = 1) the pool is 93.3 %."""
    covered = []
    for seed in range(16):
        sim = simulate("rig-ramp", seed=seed)
        est = Tracker(TrackerConfig(fs=sim.fs, f0=10.0, memory=6.0, cycles=3.0)).process(sim.signal)
        t = est["index"] / sim.fs
        during = ((est["status"] & INVALID_MASK) == 0) & (t >= 20.0) & (t <= 80.0)
        err = np.abs(est["freq_hz"] - sim.truth_freq[est["index"], 0])[during]
        covered.append(err <= 3.0 * est["freq_sigma_hz"][during])
    pooled = np.mean(np.concatenate(covered))
    assert pooled >= 0.95, f"truth inside 3 sigma {100 * pooled:.2f} % of the ramps"


def test_the_lag_term_leaves_a_stationary_mode_s_bounds_alone():
    """A stationary rig (10 Hz, 2 %), memory 60 s, after two memories: the truth stays inside the
    bounds, and the bound stays near the efficient one: on average under twice the Cramer-Rao
    bound of the estimator's span (two memories). RIV's own bound is 1.3-1.65x it on these
    seeds (1.6-2.0x with the lag term); a lag term read from the unsmoothed guides' noise would
    add 30-50 %."""
    crb_f, _ = mode_crb(10.0, 0.02, 1000.0, 2 * 60.0 * 1000.0)
    for seed in range(4):
        sim = simulate("rig", duration=400.0, seed=seed)
        est = Tracker(TrackerConfig(fs=sim.fs, f0=10.0, memory=60.0)).process(sim.signal)
        t = est["index"] / sim.fs
        rest = ((est["status"] & INVALID_MASK) == 0) & (t > 120.0)
        sigma = est["freq_sigma_hz"][rest]
        err = np.abs(est["freq_hz"] - sim.truth_freq[est["index"], 0])[rest]
        assert np.mean(err <= 3.0 * sigma) >= 0.99
        assert np.mean(sigma) < 2.0 * crb_f, f"seed {seed}: mean bound {np.mean(sigma) / crb_f:.2f}x the CRB"
