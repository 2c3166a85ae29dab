"""``track --mode auto``: the modes found in the record seed the trackers (gateway/acquire.py
checked on its own in tests/test_acquire.py); the simulated structures' truth is the oracle."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.plants import simulate
from gateway.cli import main


@pytest.fixture(scope="module")
def chain_harmonic(tmp_path_factory):
    d = tmp_path_factory.mktemp("auto")
    sim = simulate("chain-harmonic", duration=130.0, seed=1)
    path = d / "sig.npy"
    np.save(path, sim.signal)
    return sim, path


def _rows(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def test_auto_finds_every_mode_flags_the_lines_and_seeds_the_trackers(chain_harmonic, tmp_path, capsys):
    sim, sig = chain_harmonic
    out = tmp_path / "res.csv"
    rc = main(["track", str(sig), "--fs", str(sim.fs), "--mode", "auto", "--out", str(out)])
    assert rc in (0, 3)
    text = capsys.readouterr().out
    truth = sim.truth_freq[-1]
    found = [float(line.split()[2]) for line in text.splitlines() if line.startswith("  mode ")]
    assert len(found) == len(truth)
    assert np.allclose(sorted(found), sorted(truth), rtol=0.02)
    lines = [float(line.split()[1]) for line in text.splitlines() if line.startswith("  harmonic: ")]
    assert sorted(round(f) for f in lines) == [24, 48]
    rows = _rows(out)
    assert sorted(set(rows["mode"].astype(int))) == list(range(len(truth)))
    for m, f in enumerate(found):  # each tracker starts with its filter on the found frequency
        first = rows[rows["mode"] == m][0]
        assert first["wavelet_freq_hz"] == pytest.approx(f, abs=6e-5)  # as printed, 4 decimals
    assert text.index("acquisition:") < text.index("wrote ")


def test_auto_keeps_the_strongest_and_the_band(chain_harmonic, tmp_path, capsys):
    sim, sig = chain_harmonic
    out = tmp_path / "res.csv"
    main(["track", str(sig), "--fs", str(sim.fs), "--mode", "auto", "--modes", "1", "--out", str(out)])
    text = capsys.readouterr().out
    found = [float(line.split()[2]) for line in text.splitlines() if line.startswith("  mode ")]
    assert len(found) == 1 and found[0] == pytest.approx(sim.truth_freq[-1, 0], rel=0.02)  # the 3.5 Hz mode
    main(["track", str(sig), "--fs", str(sim.fs), "--mode", "auto", "--band", "15:40", "--out", str(out)])
    text = capsys.readouterr().out
    found = [float(line.split()[2]) for line in text.splitlines() if line.startswith("  mode ")]
    want = [f for f in sim.truth_freq[-1] if 15 < f < 40]
    assert np.allclose(sorted(found), sorted(want), rtol=0.02)


def test_auto_on_noise_finds_nothing_and_writes_nothing(tmp_path, capsys):
    sig = tmp_path / "noise.npy"
    np.save(sig, np.random.default_rng(3).standard_normal(60000))
    out = tmp_path / "res.csv"
    assert main(["track", str(sig), "--fs", "500", "--mode", "auto", "--out", str(out)]) == 2
    assert "found no mode" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["--mode", "auto", "--mode", "5"], "give it alone"),
    (["--mode", "5", "--modes", "2"], "go with --mode auto"),
    (["--mode", "auto", "--band", "5"], "expected LO:HI"),
    (["--mode", "auto", "--modes", "0"], "--modes"),
])
def test_auto_refuses_bad_options(tmp_path, capsys, argv, message):
    sig = tmp_path / "s.npy"
    np.save(sig, np.random.default_rng(0).standard_normal(20000))
    out = tmp_path / "res.csv"
    assert main(["track", str(sig), "--fs", "500", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_batch_auto_on_noise_fails_that_input_and_writes_no_results(tmp_path, capsys):
    sig = tmp_path / "s.npy"
    np.save(sig, np.random.default_rng(0).standard_normal(20000))
    out = tmp_path / "o"
    assert main(["batch", str(sig), "--fs", "500", "--mode", "auto", "--out-dir", str(out)]) == 1
    summary = (out / "summary.csv").read_text()
    assert ",failed," in summary and "found no mode" in summary
    assert not (out / "s.results.csv").exists()


def test_a_mode_that_is_neither_a_frequency_nor_auto_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["track", "x.npy", "--fs", "500", "--mode", "fast", "--out", str(tmp_path / "r.csv")])
    assert exc.value.code == 2
    assert "neither a frequency in Hz nor auto" in capsys.readouterr().err
