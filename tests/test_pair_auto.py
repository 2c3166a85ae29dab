"""``--pair auto``: the acquisition's two strongest modes start the pair estimator (the
acquisition itself is checked in tests/test_acquire.py); the simulated structures' truth is
the oracle of what is tracked."""

from __future__ import annotations

import re

import numpy as np
import pytest

from firmware_sim.plants import simulate, wing
from gateway.cli import main
from gateway.config import INVALID_MASK

PAIR_LINE = re.compile(r"^  pair: modes (\d+) and (\d+) \(([\d.]+) Hz, ([\d.]+) Hz\)", re.M)


@pytest.fixture(scope="module")
def wing_run(tmp_path_factory):
    sim = wing.flutter(fs=200.0, duration=150.0, seed=2, v_start=160.0, v_end=160.0, sensor_chord=0.6)
    path = tmp_path_factory.mktemp("pair_auto") / "wing.npy"
    np.save(path, sim.signal)
    return sim, path


def _rows(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def test_the_wing_pair_is_found_and_tracked_within_its_bounds(wing_run, tmp_path, capsys):
    """Without a frequency given: the flap (13 %) and pitch modes of the wing at 160 m/s, from
    the pair found in the first 60 s, each last estimate within 3 sigma of the plant's modes."""
    sim, sig = wing_run
    out = tmp_path / "res.csv"
    assert main(["track", str(sig), "--fs", "200", "--pair", "auto", "--acquire-seconds", "60",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    m = PAIR_LINE.search(text)
    assert m, text
    lo, hi = float(m.group(3)), float(m.group(4))
    assert "warning:" not in text  # the wing holds the pair alone
    assert lo == pytest.approx(sim.truth_freq[-1, 0], rel=0.1) and hi == pytest.approx(sim.truth_freq[-1, 1], rel=0.05)
    rows = _rows(out)
    assert sorted(set(rows["mode"].astype(int))) == [0, 1]  # the pair only: no --mode auto
    assert (rows["wavelet_freq_hz"] == 0).all()
    for k in range(2):
        last = rows[(rows["mode"] == k) & ((rows["status"].astype(int) & INVALID_MASK) == 0)][-1]
        assert abs(last["freq_hz"] - sim.truth_freq[-1, k]) <= 3 * last["freq_sigma_hz"], (k, last)
        assert abs(last["damping"] - sim.truth_damping[-1, k]) <= 3 * last["damping_sigma"], (k, last)


def test_with_mode_auto_the_other_modes_get_wavelet_filters(tmp_path, capsys):
    """The chain's five modes: the two strongest become the pair (modes 0 and 1, lower first),
    the others wavelet-filtered modes 2.. whose filters start on the frequencies found for them."""
    sim = simulate("chain-harmonic", duration=130.0, seed=1)
    sig = tmp_path / "chain.npy"
    np.save(sig, sim.signal)
    out = tmp_path / "res.csv"
    rc = main(["track", str(sig), "--fs", str(sim.fs), "--pair", "auto", "--mode", "auto", "--out", str(out)])
    assert rc in (0, 3)
    text = capsys.readouterr().out
    found = [float(line.split()[2]) for line in text.splitlines() if line.startswith("  mode ")]
    assert len(found) == len(sim.truth_freq[-1])
    m = PAIR_LINE.search(text)
    a, b = int(m.group(1)), int(m.group(2))
    assert (float(m.group(3)), float(m.group(4))) == (found[a], found[b])
    others = [f for k, f in enumerate(found) if k not in (a, b)]
    # every other mode below the pair's subsampled Nyquist frequency is named: the AR(4) folds it in
    from gateway.pair import PairConfig
    hi = max(float(m.group(3)), float(m.group(4)))
    nyquist = sim.fs / (2 * PairConfig(sim.fs, min(float(m.group(3)), hi), hi).decimation)
    warned = [int(line.split()[2]) for line in text.splitlines() if line.startswith("  warning: mode ")]
    assert warned == [k for k, f in enumerate(found) if k not in (a, b) and f < nyquist] and warned
    rows = _rows(out)
    assert sorted(set(rows["mode"].astype(int))) == list(range(len(found)))
    assert (rows["wavelet_freq_hz"][rows["mode"] < 2] == 0).all()
    for j, f in enumerate(others):
        assert rows[rows["mode"] == 2 + j][0]["wavelet_freq_hz"] == pytest.approx(f, abs=6e-5)


def test_one_mode_found_is_not_a_pair(tmp_path, capsys):
    sim = simulate("rig", duration=60.0, seed=0)
    sig = tmp_path / "rig.npy"
    np.save(sig, sim.signal)
    out = tmp_path / "res.csv"
    assert main(["track", str(sig), "--fs", str(sim.fs), "--pair", "auto", "--out", str(out)]) == 2
    assert "--pair auto needs two modes, the acquisition found one" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["track", "{sig}", "--fs", "200", "--pair", "auto", "--mode", "9.2"], "give it with --mode auto"),
    (["track", "{sig}", "--fs", "200", "--pair", "auto", "--memory", "0"], "--memory"),
    (["run", "--bus", "virtual:pair-auto", "--fs", "200", "--mode", "9.2", "--pair", "auto"],
     "--pair auto takes the two strongest modes of the accelerator's scan: give it with --mode auto"),
])
def test_pair_auto_refuses_what_it_cannot_do(wing_run, tmp_path, capsys, argv, message):
    _, sig = wing_run
    out = tmp_path / "res.csv"
    argv = [a.format(sig=sig) for a in argv] + ["--out", str(out)]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_plot_draws_the_found_pair_against_its_truth(tmp_path, capsys):
    """`--plot --truth` with the pair found: each mode is matched to the truth column nearest its
    start frequency, the pair's included (they were left out, and the plot failed)."""
    sig = tmp_path / "chain.csv"
    assert main(["simulate", "chain-harmonic", "--duration", "130", "--seed", "1", "--out", str(sig)]) == 0
    out, png = tmp_path / "res.csv", tmp_path / "res.png"
    rc = main(["track", str(sig), "--fs", "500", "--pair", "auto", "--mode", "auto", "--out", str(out),
               "--plot", str(png), "--truth", str(tmp_path / "chain.truth.csv")])
    assert rc in (0, 3), capsys.readouterr().err
    assert png.stat().st_size > 10000 and out.exists()
