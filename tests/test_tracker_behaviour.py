"""What the tracker reports: unbiased damping, honest bounds, flags on degenerate input, errors."""

import numpy as np
import pytest

from gateway.config import INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.errors import UsageError
from gateway.kernel import ModeEstimator, Tracker

from conftest import mode_response

ST = STATUS_BITS


def fresh(e):
    return (e["status"] & INVALID_MASK) == 0


def test_riv_unbiased_where_ls_is_not():
    """The paper's LS damping is far too low; RIV's is right (a quick version of the accuracy table)."""
    meds = {"riv": [], "ls": []}
    for seed in range(3):
        x = mode_response(200000, 1000.0, 10.0, 0.02, seed=seed)
        for est in meds:
            e = Tracker(TrackerConfig(fs=1000.0, f0=10.0, memory=30.0, estimator=est)).process(x)
            e = e[fresh(e) & (e["index"] > 60000)]
            meds[est].append(np.median(e["damping"]))
    assert abs(np.median(meds["riv"]) - 0.02) < 0.003
    assert np.median(meds["ls"]) < 0.01


def test_bounds_are_calibrated():
    """(estimate - truth) / sigma has unit spread, so 3-sigma bounds cover about 99 %.

    The limits follow from the data: the estimates of one run are correlated over about one
    memory (20 s), so the three 260 s runs hold some 40 independent values, and the spread of
    their normalised errors is known to about +-11 % (one sigma); 0.8 .. 1.25 is about two
    sigma. A bound wrong by a factor sqrt(2) either way falls outside (0.69 or 1.38), or below
    98 % coverage (3 / sqrt(2) sigma covers 96.6 %). Today: 0.98 / 0.96, 99.5 / 99.8 %."""
    zf, zz = [], []
    for seed in range(3):
        x = mode_response(300000, 1000.0, 10.0, 0.02, seed=20 + seed)
        e = Tracker(TrackerConfig(fs=1000.0, f0=10.0, memory=20.0)).process(x)
        e = e[fresh(e) & (e["index"] > 40000)]
        zf.append((e["freq_hz"] - 10.0) / e["freq_sigma_hz"])
        zz.append((e["damping"] - 0.02) / e["damping_sigma"])
    zf, zz = np.concatenate(zf), np.concatenate(zz)
    assert 0.8 < np.std(zf) < 1.25 and 0.8 < np.std(zz) < 1.25, (np.std(zf), np.std(zz))
    assert np.mean(np.abs(zf) <= 3) >= 0.98 and np.mean(np.abs(zz) <= 3) >= 0.98


def run(x, **kw):
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=2.0, **kw)
    e = Tracker(cfg).process(x)
    for name in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz"):
        assert np.all(np.isfinite(e[name])), name
    return e


def test_zero_input_is_no_excitation_and_held():
    e = run(np.zeros(20000))
    after = e[e["index"] > 2000]
    assert np.all(after["status"] & ST["no_excitation"]) and np.all(after["status"] & ST["held"])


def test_constant_input_is_flagged():
    e = run(np.full(20000, 5.0))
    after = e[e["index"] > 2000]
    assert not np.any(fresh(after))


def test_pure_sinusoid_gives_its_frequency_and_zero_damping():
    t = np.arange(30000) / 1000.0
    e = run(np.sin(2 * np.pi * 10.3 * t), adapt=False)
    ok = fresh(e) & (e["index"] > 10000)
    assert ok.sum() > 100
    assert np.allclose(e["freq_hz"][ok], 10.3, rtol=1e-3)
    assert np.all(np.abs(e["damping"][ok]) < 1e-3)


def test_non_finite_and_huge_samples_are_flagged_and_do_not_poison():
    x = mode_response(40000, 1000.0, 10.0, 0.02, seed=2)
    x[10000] = np.nan
    x[10100] = np.inf
    x[20000:20005] = 1e70
    e = run(x)
    near = (e["index"] >= 10000) & (e["index"] < 10013 + 200)
    assert np.any(e["status"][near] & ST["bad_input"])
    huge = (e["index"] >= 20000) & (e["index"] < 20000 + 289)
    assert np.all(e["status"][huge] & (ST["bad_input"] | ST["no_excitation"]))
    late = e[e["index"] > 30000]
    assert fresh(late).mean() > 0.9
    assert abs(np.median(late["freq_hz"][fresh(late)]) - 10.0) < 0.3


def test_no_windup_after_a_long_silence():
    x = np.concatenate([mode_response(10000, 1000.0, 10.0, 0.02, seed=3), np.zeros(200000),
                        mode_response(20000, 1000.0, 10.0, 0.02, seed=4)])
    e = run(x)  # memory 2 s: the short-term power is 40 dB below the weighted one in ~1.3 memories
    silent = e[(e["index"] > 10000 + 2 * 2000) & (e["index"] < 210000)]
    assert np.all(silent["status"] & ST["held"])
    late = e[e["index"] > 222000]
    assert fresh(late).mean() > 0.8 and abs(np.median(late["freq_hz"][fresh(late)]) - 10.0) < 0.3


def test_unstable_mode_reports_negative_damping():
    """A growing oscillation (flutter) is an estimate, flagged unstable, not a failure."""
    t = np.arange(20000) / 1000.0
    rng = np.random.default_rng(0)
    x = np.exp(0.02 * 2 * np.pi * 10 * t / 4) * np.sin(2 * np.pi * 10 * t) + 1e-3 * rng.standard_normal(len(t))
    e = run(x, adapt=False)
    ok = fresh(e) & (e["index"] > 8000)
    assert np.all(e["status"][ok] & ST["unstable"]) and np.all(e["damping"][ok] < 0)
    assert np.allclose(e["damping"][ok], -0.005, atol=5e-4)


@pytest.mark.parametrize("kw,msg", [
    (dict(f0=600.0), "Nyquist"),
    (dict(f0=0.0), "positive"),
    (dict(memory=0.0), "memory"),
    (dict(memory=float("nan")), "memory"),
    (dict(cycles=-1.0), "cycles"),
    (dict(tolerance=0.0), "tolerance"),
    (dict(samples_per_period=1.0), "samples per period"),
    (dict(estimator="kalman"), "estimator"),
    (dict(min_retune=-1.0), "retune"),
])
def test_impossible_configuration_is_rejected(kw, msg):
    args = dict(fs=1000.0, f0=10.0)
    args.update(kw)
    with pytest.raises(UsageError, match=msg):
        TrackerConfig(**args)


def test_kernel_rejects_a_filter_longer_than_its_buffers():
    with pytest.raises(UsageError, match="MGW_MAX_TAPS"):
        Tracker(TrackerConfig(fs=1000.0, f0=0.02))


def test_mode_estimator_alone_matches_tracker():
    """The software part fed the filter output reproduces the whole tracker (the HIL split)."""
    x = mode_response(30000, 1000.0, 10.0, 0.02, seed=6)
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=5.0, adapt=False)
    full = Tracker(cfg)
    ref = full.process(x)
    taps, d = full.taps, full.decimation
    y = np.convolve(x, taps)[: len(x)]  # causal filter output at every input sample
    est = ModeEstimator(cfg)
    got = [est.update(float(y[i]))[1] for i in range(d - 1, len(x), d)]
    got = np.array(got)
    np.testing.assert_allclose(got[:, 0], ref["freq_hz"], rtol=1e-9)
    np.testing.assert_allclose(got[:, 1], ref["damping"], rtol=1e-7, atol=1e-12)


def test_riv_is_consistent_when_the_equation_error_is_ma_q():
    """What the instruments are for: an AR(2) at the decimated rate whose equation error is a
    moving average of order q (the filter's correlation length, the estimator's ma_order),
    here with a strong lag-q term: e(t) + 0.9 e(t - q). Instruments beyond lag q are
    uncorrelated with it, so RIV recovers the true pole (10 Hz, 2 %); instruments one sample
    earlier would see the lag-q term and give about 0.8 % and 9.74 Hz."""
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=20.0, adapt=False)
    est = ModeEstimator(cfg)
    d, q = est.decimation, est.ma_order(10.0)
    td, wn, zeta = d / 1000.0, 2 * np.pi * 10.0, 0.02
    r = np.exp(-zeta * wn * td)
    a1, a2 = 2 * r * np.cos(wn * np.sqrt(1 - zeta ** 2) * td), -r * r
    n = 40000
    e = np.random.default_rng(1).standard_normal(n + q)
    y = np.zeros(n)
    for t in range(2, n):
        y[t] = a1 * y[t - 1] + a2 * y[t - 2] + e[t + q] + 0.9 * e[t]
    out = np.array([est.update(float(v))[1] for v in y])[n // 4:]
    ok = (out[:, 5].astype(int) & INVALID_MASK) == 0
    assert ok.sum() > n // 2
    assert abs(out[ok, 1].mean() - zeta) < 0.002
    assert abs(out[ok, 0].mean() - 10.0) < 0.02
