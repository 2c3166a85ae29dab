"""Automatic mode acquisition (gateway.acquire) against independent oracles: the simulated
plants' exact modal truth and modal variances, signals with no structure, and pure lines."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from firmware_sim import scenarios
from firmware_sim.plants import SCENARIOS, chain, simulate
from gateway.acquire import AcquisitionReport, acquire
from gateway.errors import UsageError

SECONDS = 120.0


@pytest.fixture(scope="module")
def chain_sim():
    return simulate("chain", duration=SECONDS, seed=3)


@pytest.fixture(scope="module")
def harmonic_sim():
    return simulate("chain-harmonic", duration=SECONDS, seed=3)


@pytest.fixture(scope="module")
def chain_report(chain_sim):
    return acquire(chain_sim.signal, chain_sim.fs)


def chain_modes():
    """The chain's natural frequencies (Hz) and each mode's tip-displacement variance under the
    unit white tip force (one-sided PSD G = 1), sigma^2 = phi_tip^4 G / (8 zeta omega^3), from
    the plant's own matrices (mass-normalised mode shapes phi)."""
    M, _, K = chain.matrices()
    omega2, phi = scipy.linalg.eigh(K, M)
    omega = np.sqrt(omega2)
    return omega / (2 * np.pi), phi[-1] ** 4 / (8 * chain.DAMPING_RATIOS * omega ** 3)


def match(report, freqs, tol=0.02):
    """For each true frequency, the reported mode within ``tol`` (or None)."""
    out = []
    for f in freqs:
        near = [m for m in report.modes if abs(m.freq_hz / f - 1) <= tol]
        out.append(near[0] if len(near) == 1 else None)
    return out


# --- the plants' modes --------------------------------------------------------------------


def test_chain_every_mode_found_and_no_other(chain_sim, chain_report):
    truth_f, truth_z = chain_sim.truth_freq[0], chain_sim.truth_damping[0]
    assert isinstance(chain_report, AcquisitionReport)
    found = match(chain_report, truth_f)
    assert all(m is not None for m in found), chain_report.lines()
    assert len(chain_report.modes) == len(truth_f), chain_report.lines()
    for m, z in zip(found, truth_z):
        assert 0.4 * z < m.damping < 2.0 * z, chain_report.lines()
        assert m.kind == "mode" and m.contrast >= 3 and 0.3 <= m.clarity <= 1
    assert chain_report.frequencies == sorted(chain_report.frequencies)
    assert not chain_report.harmonics


def test_chain_modal_power_matches_the_plant(chain_report):
    freqs, variances = chain_modes()
    for m, var in zip(match(chain_report, freqs), variances):
        assert 0.4 < m.power / var < 2.0, (m, var)


def test_harmonic_lines_flagged_not_modes(harmonic_sim):
    report = acquire(harmonic_sim.signal, harmonic_sim.fs)
    lines = harmonic_sim.meta["harmonic_hz"]
    assert len(lines) == 2
    for f in lines:
        assert any(abs(h.freq_hz / f - 1) < 0.005 for h in report.harmonics), report.lines()
        assert not any(abs(m.freq_hz / f - 1) < 0.02 for m in report.modes), report.lines()
    for h in report.harmonics:
        assert h.envelope < 0.15 and "narrow line" in h.reason
    assert all(m is not None for m in match(report, harmonic_sim.truth_freq[0])), report.lines()
    assert len(report.modes) == harmonic_sim.n_modes


def test_pure_noise_finds_nothing():
    rng = np.random.default_rng(11)
    report = acquire(rng.standard_normal(60000), 1000.0, seconds=60)
    assert report.modes == () and report.harmonics == (), report.lines(weak=True)
    coloured = np.convolve(rng.standard_normal(60000), np.ones(7) / 7, mode="same")
    report = acquire(coloured, 1000.0, seconds=60)
    assert report.modes == () and report.harmonics == (), report.lines(weak=True)


def test_harmonic_only_is_flagged_and_no_mode():
    rng = np.random.default_rng(12)
    fs, n = 500.0, 30000
    t = np.arange(n) / fs
    x = np.sin(2 * np.pi * 50.0 * t + 0.3) + 0.3 * np.sin(2 * np.pi * 150.0 * t) \
        + 0.05 * rng.standard_normal(n)
    report = acquire(x, fs)
    assert report.modes == (), report.lines()
    flagged = sorted(h.freq_hz for h in report.harmonics)
    assert len(flagged) == 2 and abs(flagged[0] - 50) < 0.01 and abs(flagged[1] - 150) < 0.01
    assert all(abs(h.damping) < 0.002 for h in report.harmonics)


def test_band_restricts_the_search(chain_sim):
    truth = chain_sim.truth_freq[0]
    report = acquire(chain_sim.signal, chain_sim.fs, band=(8.0, 25.0))
    inside = truth[(truth > 8) & (truth < 25)]
    assert report.band == (8.0, 25.0)
    assert len(report.modes) == inside.size == 3
    assert all(m is not None for m in match(report, inside)), report.lines()
    assert all(8 <= c.freq_hz <= 25 for c in report.modes + report.rejected)


def test_n_modes_keeps_the_strongest(chain_sim, chain_report):
    truth = chain_sim.truth_freq[0]
    strongest = np.sort(truth[np.argsort(chain_modes()[1])[::-1][:2]])
    report = acquire(chain_sim.signal, chain_sim.fs, n_modes=2)
    assert len(report.modes) == 2
    assert all(m is not None for m in match(report, strongest)), report.lines()
    limited = [c for c in report.rejected if c.kind == "limit"]
    assert len(limited) == 3 and all("strongest" in c.reason for c in limited)
    assert acquire(chain_sim.signal, chain_sim.fs, n_modes=9).modes == chain_report.modes


def test_seconds_uses_the_first_seconds_only(chain_sim):
    head = acquire(chain_sim.signal, chain_sim.fs, seconds=60)
    assert head.seconds == 60
    spoiled = chain_sim.signal.copy()
    spoiled[60000:] = np.nan  # after the acquired part: never read
    assert acquire(spoiled, chain_sim.fs, seconds=60) == head


def test_report_lines(chain_report, harmonic_sim):
    text = chain_report.lines()
    assert text[0].startswith("acquisition: 120 s at 1000 Hz") and len(text) >= 6
    report = acquire(harmonic_sim.signal, harmonic_sim.fs)
    flagged = [line.split() for line in report.lines() if line.lstrip().startswith("harmonic:")]
    assert sorted(round(float(words[1])) for words in flagged) == [24, 48]


# --- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize("x, fs, kw, message", [
    (np.r_[np.ones(5000), np.nan, np.ones(5000)], 1000.0, {}, "finite samples; sample 5000"),
    (np.r_[np.zeros(3000), np.inf], 1000.0, {}, "finite"),
    (np.zeros(400), 1000.0, {}, "too short"),
    (np.ones(20000), 1000.0, {}, "constant"),
    (np.zeros((2000, 2)), 1000.0, {}, "one channel"),
    (np.zeros(2000, dtype=complex), 1000.0, {}, "real signal"),
    (np.array(["a"] * 2000), 1000.0, {}, "numeric"),
    (np.zeros(20000), 0.0, {}, "sampling rate"),
    (np.zeros(20000), float("nan"), {}, "sampling rate"),
    (np.zeros(20000), "fast", {}, "sampling rate"),
    (np.zeros(20000), 1000.0, {"band": (10.0, 600.0)}, "Nyquist"),
    (np.zeros(20000), 1000.0, {"band": (10.0, 500.0)}, "Nyquist"),
    (np.zeros(20000), 1000.0, {"band": (450.0, 480.0)}, "starts above"),
    (np.zeros(20000), 1000.0, {"band": (20.0, 10.0)}, "lo < hi"),
    (np.zeros(20000), 1000.0, {"band": (-1.0, 10.0)}, "lo < hi"),
    (np.zeros(20000), 1000.0, {"band": 10.0}, "two frequencies"),
    (np.zeros(20000), 1000.0, {"band": (1.0, float("inf"))}, "finite"),
    (np.zeros(20000), 1000.0, {"band": (1.0, 5.0)}, "too short"),
    (np.zeros(20000), 1000.0, {"n_modes": 0}, "n_modes"),
    (np.zeros(20000), 1000.0, {"n_modes": 2.5}, "n_modes"),
    (np.zeros(20000), 1000.0, {"n_modes": True}, "n_modes"),
    (np.zeros(20000), 1000.0, {"seconds": -1}, "seconds"),
    (np.zeros(20000), 1000.0, {"seconds": float("nan")}, "seconds"),
])
def test_bad_input_is_a_usage_error(x, fs, kw, message):
    with pytest.raises(UsageError, match=message):
        acquire(x, fs, **kw)


def test_usage_error_is_a_value_error():
    with pytest.raises(ValueError):
        acquire([1.0, float("nan")] * 2000, 1000.0)


# --- the chain-harmonic scenario ----------------------------------------------------------


def test_chain_harmonic_is_the_chain_plus_its_lines(chain_sim, harmonic_sim):
    np.testing.assert_array_equal(harmonic_sim.truth_freq, chain_sim.truth_freq)
    np.testing.assert_array_equal(harmonic_sim.truth_damping, chain_sim.truth_damping)
    lines = harmonic_sim.signal - chain_sim.signal
    t = chain_sim.time()
    f_rot = harmonic_sim.extra["harmonic_hz"]
    assert f_rot.shape == t.shape and abs(f_rot.mean() / 24.0 - 1) < 0.002
    assert np.ptp(f_rot) / 24.0 == pytest.approx(0.004, rel=0.01)  # +-0.2 % speed wander
    theta = 2 * np.pi * np.concatenate(([0.0], np.cumsum(f_rot[:-1]) / chain_sim.fs))
    amplitude = harmonic_sim.meta["harmonic_amplitude"]
    assert amplitude[0] == pytest.approx(0.05 * np.std(chain_sim.signal))
    assert amplitude[1] == pytest.approx(amplitude[0] / 2)
    # least squares on cos/sin of both orders reproduces the lines exactly
    basis = np.column_stack([f(k * theta) for k in (1, 2) for f in (np.cos, np.sin)])
    coef, *_ = np.linalg.lstsq(basis, lines, rcond=None)
    np.testing.assert_allclose(basis @ coef, lines, atol=1e-12 * np.abs(lines).max())
    np.testing.assert_allclose(np.hypot(coef[0::2], coef[1::2]), amplitude, rtol=1e-9)


def test_chain_harmonic_is_registered():
    assert "chain-harmonic" in SCENARIOS
    sc = scenarios.get("chain-harmonic")
    assert sc.plant == "chain-harmonic" and sc.modes == (0, 1, 2, 3, 4)
    with pytest.raises(UsageError, match="Nyquist"):
        simulate("chain-harmonic", duration=1.0, fs=90.0)
    with pytest.raises(UsageError, match="orders"):
        simulate("chain-harmonic", duration=1.0, orders=0)
