"""gateway/separation.py: the cycles that keep the other lines found out of each mode's filter.

Oracles: the frequency response of the kernel's own taps (a direct DTFT, not the Gaussian
formula the module uses), the kernel's refusal of a filter that does not fit, and the truth of
the simulated chain."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.acquire import AcquisitionReport, Candidate
from gateway.cli import main
from gateway.config import INVALID_MASK, TrackerConfig
from gateway.errors import UsageError
from gateway.kernel import ModeEstimator, Tracker
from gateway.separation import LEAK, LINE_LEAK, largest_cycles, needed_cycles, separating_configs

FS = 1000.0


def power_gain(taps: np.ndarray, f: float) -> float:
    k = np.arange(len(taps))
    return float(np.abs(np.sum(taps * np.exp(-2j * np.pi * f / FS * k))) ** 2)


@pytest.mark.parametrize("f, f_j, ratio", [(20.2, 12.1, 30.0), (30.0, 20.2, 5.0), (11.3, 12.1, 1.0),
                                           (8.0, 9.0, 200.0), (12.0, 6.0, 3.0)])
def test_the_needed_cycles_pass_the_neighbour_at_the_leak(f, f_j, ratio):
    """With the cycles found, the kernel's filter passes the neighbour (power ``ratio`` times
    the mode's) at about LEAK of the mode's power (the taps end at 3 envelope sigmas, so the
    response is not exactly the Gaussian the rule assumes); with 10 % fewer cycles, at more."""
    n = needed_cycles(f, 1.0, [(f, 1.0), (f_j, ratio)])
    assert n > 0

    def leak(cycles):
        taps = Tracker(TrackerConfig(fs=FS, f0=f, cycles=cycles, adapt=False)).taps
        return ratio * power_gain(taps, f_j) / power_gain(taps, f)

    assert 0.5 * LEAK < leak(n) < 2 * LEAK
    assert leak(0.9 * n) > 1.5 * leak(n)


def test_weak_or_absent_neighbours_need_nothing():
    assert needed_cycles(10.0, 1.0, []) == 0.0
    assert needed_cycles(10.0, 1.0, [(10.0, 1.0), (12.0, 0.5 * LEAK)]) == 0.0
    assert needed_cycles(10.0, 1.0, [(12.0, 2 * LEAK)]) > 0.0


def test_largest_cycles_is_the_kernel_s_limit():
    config = TrackerConfig(fs=FS, f0=3.5)
    n = largest_cycles(config, 200.0)
    assert 3.0 < n < 200.0
    ModeEstimator(TrackerConfig(fs=FS, f0=3.5, cycles=n))  # fits
    with pytest.raises(UsageError, match="MGW_MAX_TAPS"):
        ModeEstimator(TrackerConfig(fs=FS, f0=3.5, cycles=1.001 * n))
    assert largest_cycles(config, 4.0) == 4.0  # what fits is returned as asked


def _mode(f, power, kind="mode"):
    return Candidate(f, 0.02, 1.0, 10.0, 0.8, power, kind)


def test_each_mode_gets_its_own_cycles_and_harmonics_count():
    template = TrackerConfig(fs=FS, f0=10.0, memory=10.0)
    alone = AcquisitionReport(FS, 60.0, (0.5, 100.0), (_mode(5.0, 1.0), _mode(30.0, 1.0)), ())
    a, b = separating_configs(template, alone)
    assert (a.f0, b.f0) == (5.0, 30.0)
    assert a.cycles == b.cycles == template.cycles  # far apart: the template's cycles
    assert a.memory == b.memory == 10.0
    line = AcquisitionReport(FS, 60.0, (0.5, 100.0), alone.modes, (_mode(26.0, 50.0, "harmonic"),
                                                                    _mode(6.0, 1e-4, "weak")))
    a, b = separating_configs(template, line)
    assert a.cycles == template.cycles  # the weak line does not count, the harmonic is far
    assert b.cycles == pytest.approx(needed_cycles(30.0, 1.0, [(26.0, 50.0)], LINE_LEAK))
    assert b.cycles > needed_cycles(30.0, 1.0, [(26.0, 50.0)])  # a line is kept further out than a mode
    close = AcquisitionReport(FS, 60.0, (0.5, 100.0), (_mode(3.5, 1.0), _mode(3.6, 1.0)), ())
    for c in separating_configs(template, close):  # far too close: capped where a retune still fits
        assert c.cycles < needed_cycles(c.f0, 1.0, [(3.5, 1.0), (3.6, 1.0)])
        ModeEstimator(c.with_f0(0.8 * c.f0))


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    sim = simulate("chain", seed=5)
    path = tmp_path_factory.mktemp("chain") / "chain.npy"
    np.save(path, sim.signal)
    return sim, path


def _second_half(sim, path):
    rows = np.genfromtxt(path, delimiter=",", names=True)
    out = []
    for m in range(int(rows["mode"].max()) + 1):
        r = rows[(rows["mode"] == m) & ((rows["status"].astype(int) & INVALID_MASK) == 0)]
        r = r[r["time_s"] > 0.5 * sim.signal.size / sim.fs]
        out.append(r)
    return out


def test_auto_on_the_chain_keeps_every_mode_on_its_own(chain, tmp_path, capsys):
    """Found together, the chain's modes are tracked apart: each 20/30 Hz tracker stays on its
    mode (with 3 cycles for all, as --cycles 3 forces, both run to the 11-12 Hz pair)."""
    sim, sig = chain
    truth_f, truth_z = sim.truth_freq[-1], sim.truth_damping[-1]
    out = tmp_path / "sep.csv"
    assert main(["track", str(sig), "--fs", "1000", "--mode", "auto", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    cycles = [float(c) for c in text.split("tracked with ")[1].split(" cycles")[0].split(", ")]
    assert cycles[0] == 3.0 and min(cycles[1:]) > 5.0  # the 3.5 Hz mode is alone
    for m, r in enumerate(_second_half(sim, out)):
        k = int(np.argmin(np.abs(truth_f - np.median(r["freq_hz"]))))
        assert k == m  # mode m is the m-th true mode: none lost, none doubled
        err = np.abs(r["freq_hz"] / truth_f[m] - 1)
        assert np.mean(err < 0.02) > 0.6, (m, np.mean(err < 0.02))
        assert abs(np.median(r["damping"]) - truth_z[m]) < 0.025, (m, np.median(r["damping"]))
    for m in (3, 4):  # the clear ones: within 1 % and 0.5 pp
        r = _second_half(sim, out)[m]
        assert np.median(np.abs(r["freq_hz"] / truth_f[m] - 1)) < 0.01
        assert abs(np.median(r["damping"]) - truth_z[m]) < 0.005
    fixed = tmp_path / "fixed.csv"
    assert main(["track", str(sig), "--fs", "1000", "--mode", "auto", "--cycles", "3", "--out", str(fixed)]) == 0
    assert "tracked with" not in capsys.readouterr().out
    for m in (3, 4):
        r = _second_half(sim, fixed)[m]
        assert np.median(np.abs(r["freq_hz"] / truth_f[m] - 1)) > 0.1


def test_the_c_rule_equals_its_oracle_on_random_reports():
    """csrc/mgw_separation.c (what separating_configs runs) against tests/separation_oracle.py
    on random sets of lines: the same cycles to the bit, for modes alone, crowded, beside lines,
    with leaking rejected lines, at the kernel's limit and for modes of zero power."""
    import separation_oracle

    from gateway.separation import ROOM

    rng = np.random.default_rng(8)
    capped = widened = 0
    for trial in range(120):
        fs = float(rng.choice([200.0, 1000.0, 5000.0]))
        template = TrackerConfig(fs=fs, f0=10.0, cycles=float(rng.choice([2.0, 3.0, 4.0])),
                                 memory=float(rng.choice([5.0, 20.0])))
        n = int(rng.integers(1, 6))
        freqs = np.sort(rng.uniform(0.01 * fs, 0.3 * fs, n))
        if n > 1 and rng.random() < 0.5:
            freqs[1] = freqs[0] * rng.uniform(1.005, 1.1)  # a close pair
        powers = 10.0 ** rng.uniform(-3, 3, n)
        if rng.random() < 0.1:
            powers[0] = 0.0
        modes = tuple(_mode(float(f), float(p)) for f, p in zip(freqs, powers))
        rejected = []
        for _ in range(int(rng.integers(0, 3))):
            kind = str(rng.choice(["harmonic", "limit", "damping", "weak"]))
            rejected.append(_mode(float(rng.uniform(0.01 * fs, 0.3 * fs)), float(10.0 ** rng.uniform(-2, 3)), kind))
        report = AcquisitionReport(fs, 60.0, (0.5, 0.4 * fs), tuple(sorted(modes, key=lambda c: c.freq_hz)),
                                   tuple(sorted(rejected, key=lambda c: c.freq_hz)))
        got = separating_configs(template, report)
        want = separation_oracle.separating_configs(template, report)
        assert [c.cycles for c in got] == [c.cycles for c in want], f"trial {trial}"
        assert [c.f0 for c in got] == [c.f0 for c in want]
        for c in want:
            widened += c.cycles > template.cycles
            capped += c.cycles > template.cycles and c.cycles < separation_oracle.needed_cycles(
                c.f0, 1.0, [(m.freq_hz, m.power) for m in report.modes]) and ROOM > 0
    assert widened > 50 and capped > 0  # both branches of the rule were exercised
