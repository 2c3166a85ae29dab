"""When the filter is retuned (issue 12, re-acquisition): the guides the decision rests on, the
discount at a re-acquisition, no retune of a stationary mode at a short memory, and jumps
followed within a few memories."""

import numpy as np
import pytest

from firmware_sim import scenarios
from firmware_sim.plants import simulate
from gateway.config import INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.kernel import Tracker
from gateway.reference import AR2, GUIDE_SHORT_FACTOR, RIV, history_needed

RETUNED = STATUS_BITS["retuned"]


def ar2_samples(n, f=0.11, zeta=0.03, seed=0):
    """A noisy lightly damped resonance, one sample per decimated instant (f in cycles/sample)."""
    rng = np.random.default_rng(seed)
    r, w = np.exp(-2 * np.pi * f * zeta), 2 * np.pi * f
    a1, a2 = 2 * r * np.cos(w), -r * r
    y = np.zeros(n)
    e = rng.standard_normal(n)
    for k in range(2, n):
        y[k] = a1 * y[k - 1] + a2 * y[k - 2] + e[k]
    return y + 0.3 * rng.standard_normal(n)


def ls_cos(y, first, weights):
    """Oracle: the weighted least-squares fit y[k] ~ th1 y[k-1] + th2 y[k-2] over k >= first,
    solved by numpy, and the cos of its pole angle, th1 / (2 sqrt(-th2))."""
    k = np.arange(first, len(y))
    phi = np.stack([y[k - 1], y[k - 2]], axis=1)
    sw = np.sqrt(weights)
    th = np.linalg.lstsq(phi * sw[:, None], y[k] * sw, rcond=None)[0]
    return th[0] / (2 * np.sqrt(-th[1]))


def feed(e, y):
    for v in y:
        e.update(float(v))


@pytest.mark.parametrize("q", [0, 3])
def test_guides_are_exponentially_weighted_least_squares_fits(q):
    """Both guides equal numpy's weighted least squares over the same samples, with the
    estimator's forgetting factor and with its GUIDE_SHORT_FACTOR-th power."""
    lam = 0.995
    e = AR2(RIV, lam, q, (1.5, -0.9))
    first = history_needed(RIV, q)
    for n in (first + 40, 700, 1500):
        y = ar2_samples(n, seed=q)
        e = AR2(RIV, lam, q, (1.5, -0.9))
        feed(e, y)
        age = (n - 1) - np.arange(first, n)
        assert e.guide == pytest.approx(ls_cos(y, first, lam ** age), rel=1e-9, abs=1e-12)
        short = lam ** GUIDE_SHORT_FACTOR
        assert e.guide_short == pytest.approx(ls_cos(y, first, short ** age), rel=1e-9, abs=1e-12)
    # and they follow the resonance: 0.11 cycles per sample
    assert abs(e.guide - np.cos(2 * np.pi * 0.11)) < 0.02


def test_discount_scales_the_old_samples_weight_and_nothing_else():
    """After discount(keep) the statistics weigh ``keep`` samples, the guide of the same data
    is unchanged (a fit does not depend on the scale of its weights), and new samples are fitted
    with the old ones down-weighted by keep / w1: numpy's weighted fit of the whole record."""
    lam, keep, q = 0.995, 30.0, 0
    y = ar2_samples(1200, seed=4)
    e = AR2(RIV, lam, q, (1.5, -0.9))
    feed(e, y[:800])
    before, w1 = e.guide, e.w1
    e.discount(keep)
    assert e.w1 == pytest.approx(keep, rel=1e-12)
    assert e.guide == before  # guide recomputed only by the next update
    feed(e, y[800:])
    first = history_needed(RIV, q)
    k = np.arange(first, len(y))
    weights = lam ** ((len(y) - 1) - k)
    weights[k < 800] *= keep / w1
    assert e.guide == pytest.approx(ls_cos(y, first, weights), rel=1e-9)
    # the weights' sum and their squares' (the covariance's W1 and W2) are those of the record
    assert e.w1 == pytest.approx(weights.sum(), rel=1e-9)
    assert e.w2 == pytest.approx(np.sum(weights ** 2), rel=1e-9)
    # weightier statistics than ``keep``: nothing happens
    w1 = e.w1
    e.discount(10 * w1)
    assert e.w1 == w1


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_stationary_mode_at_a_short_memory_is_never_retuned(seed):
    """Memory 0.25 s at 5 kHz: the old rule (drift > tolerance and > 3 sigma, at most one retune
    a second) retuned a stationary 26 Hz rig every one or two seconds; the noise floor keeps the
    filter where it is for all of 120 s, with the default interval and with none at all."""
    sim = simulate("rig", fs=5000.0, duration=120.0, seed=seed, f0=26.0)
    for min_retune in (None, 0.0):
        est = Tracker(TrackerConfig(fs=5000.0, f0=26.0, memory=0.25, min_retune=min_retune)).process(sim.signal)
        assert np.count_nonzero(est["status"] & RETUNED) == 0
        assert np.all(est["wavelet_freq_hz"] == 26.0)


def dwell_figures(sim, est, memory):
    """Per dwell between jumps: the filter centre within 5 % of the truth three memories after
    the jump, and in the dwell's last memory; the median error of the valid estimates from two
    memories after the jump on. Dwells (1-2 s) cut short by the record's end are left out."""
    t = est["index"] / sim.fs
    truth = sim.truth_freq[est["index"], 0]
    off = np.abs(est["wavelet_freq_hz"] - truth) / truth
    rel = np.abs(est["freq_hz"] - truth) / truth
    ok = (est["status"] & INVALID_MASK) == 0
    edges = list(sim.meta["jump_times_s"]) + [t[-1] + 1e-9]
    early, late, errs = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a < 4 * memory:  # the record's end cuts the last dwell short
            continue
        dwell = (t >= a) & (t < b)
        early.append(np.median(off[dwell & (t >= a + 3 * memory) & (t < a + 3.5 * memory)]) <= 0.05)
        late.append(np.median(off[dwell & (t >= b - memory)]) <= 0.05)
        errs.append(np.median(rel[dwell & ok & (t >= a + 2 * memory)]))
    return np.array(early), np.array(late), np.array(errs)


def test_jumps_are_followed_by_the_filter():
    """rig-jumps (30-60 % jumps every 1-2 s), memory 0.25 s: in most dwells the filter centre
    is within 5 % of the new frequency three memories after the jump and by the dwell's end,
    and the median error of the estimates from two memories on is near the frequency's
    Cramer-Rao bound (1.1-1.8 % at this memory), under 6 % in nine dwells of ten; with the filter
    held at its start (doing nothing) several dwells are off by a third. Today, this seed: 17
    and 24 of 27 dwells, median 2.2 %, 90th percentile 5 %; fixed: 6 dwells off by a third. 8 seeds in the
    README's table."""
    memory = 0.25
    sim = simulate("rig-jumps", duration=40.0, seed=0, schedule_seed=0)
    est = Tracker(TrackerConfig(fs=5000.0, f0=26.0, memory=memory)).process(sim.signal)
    early, late, errs = dwell_figures(sim, est, memory)
    n = len(early)
    assert n >= 20
    assert early.sum() >= 0.5 * n, f"{early.sum()}/{n} dwells re-centred three memories after the jump"
    assert late.sum() >= 0.7 * n, f"{late.sum()}/{n} dwells re-centred by their end"
    assert np.median(errs) < 0.03 and np.percentile(errs, 90) < 0.06, errs
    fixed = Tracker(TrackerConfig(fs=5000.0, f0=26.0, memory=memory, adapt=False)).process(sim.signal)
    assert np.sum(dwell_figures(sim, fixed, memory)[2] > 0.2) >= 3  # the scenario needs adaptation


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_leaking_neighbour_does_not_pull_the_filter_off_its_mode(seed):
    """The demo's wing (flutter-steps), pitch mode at 9.46 Hz falling to 9.04 Hz, memory 20 s,
    4 cycles: the flap mode at 5.1 Hz with 11-18 % damping leaks into the filter and pulls the
    least-squares guide down. A retune on the guide alone ran away from the mode towards the flap
    mode (8.7, 8.0 and 5.1 Hz at the end on these seeds); with the estimate's agreement and the
    smaller of the two steps the centre stays within 3 % of the truth (today: at most 1.8 %)
    and follows it test point by test point."""
    sc, sim, f0s = scenarios.simulate("flutter-steps", seed=seed)
    est = Tracker(TrackerConfig(fs=sim.fs, f0=f0s[0], memory=sc.memory, cycles=sc.cycles)).process(sim.signal)
    truth = sim.truth_freq[est["index"], 1]
    assert abs(sim.truth_freq[0, 1] - f0s[0]) < 1e-9  # the pitch mode is column 1
    off = np.abs(est["wavelet_freq_hz"] - truth) / truth
    assert off.max() < 0.03, f"filter centre {100 * off.max():.1f} % off the pitch mode"
    assert np.count_nonzero(est["status"] & RETUNED) >= 2  # it followed the mode down
    assert off[-1] < 0.02
