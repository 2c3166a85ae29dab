"""`run --mode auto` with the pair estimator, against `emulate --input ... --raw-out` in two
processes over SLCAN: the node scans, tracks the scan's modes with the accelerator's filters
and the pair (given, or the scan's two strongest modes) from the raw samples, as the modes
after them, and with ``--flutter-pair pair`` runs the flutter monitor on the pair.

Oracles: the scan's two strongest modes from the numpy scan bank and peak rules
(firmware_sim.scan_bank, tests/scan_oracle.py) over the record's first seconds; the pair's
rows against the offline pair estimator (gateway.pair.PairTracker) on the float32 samples
the RawSampleFD frames carried (the results file holds 10 significant digits); the monitor's
updates against the offline monitor over the results file and the airspeed the frames carried.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")

import scan_oracle  # noqa: E402
from firmware_sim import scenarios  # noqa: E402
from gateway.pair import PairConfig, PairTracker  # noqa: E402
from gateway.results import read_results  # noqa: E402
from gateway.scan import ScanRequest  # noqa: E402
from hil_common import LOCKSTEP, assert_flutter_csv_matches, run_pair  # noqa: E402


def assert_pair_rows(rows, first, pair, signal):
    est = PairTracker(pair).process(np.float32(signal).astype(np.float64))
    for j in range(2):
        r = rows[rows["mode"] == first + j]
        assert len(r) == len(est[j]) > 1000
        np.testing.assert_array_equal(r["status"], est[j]["status"])
        np.testing.assert_allclose(r["time_s"], est[j]["index"] / pair.fs, rtol=0, atol=1e-9)
        for field in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma"):
            np.testing.assert_allclose(r[field], est[j][field], rtol=1e-9, atol=1e-12, err_msg=field)


@pytest.mark.slcan
def test_run_mode_auto_with_a_given_pair_and_the_monitor_on_it(tmp_path):
    """The flutter wing: the scan finds the pitch mode (the 11 % flap mode is too broad for its
    contrast rule), the given pair 5, 9.2 Hz follows it as modes 1 and 2, and the monitor on
    the pair predicts as the offline monitor over the results file does."""
    from gateway.flutter import Monitor, replay

    sc, sim, _ = scenarios.simulate("flutter-steps", duration=130.0, seed=3)
    x, air = tmp_path / "wing.npy", tmp_path / "air.csv"
    np.save(x, sim.signal)
    t = np.arange(len(sim.signal)) / sim.fs
    np.savetxt(air, np.column_stack([t, sim.extra["airspeed_m_s"]]), delimiter=",", header="time_s,airspeed_m_s",
               comments="")
    out, fl = tmp_path / "results.csv", tmp_path / "flutter.csv"
    err = []
    stdout = run_pair(
        ["--serve-slcan", "--input", str(x), "--fs", "200", "--airspeed", str(air), "--raw-out", *LOCKSTEP],
        ["--bus", "slcan:{PORT}", "--fs", "200", "--mode", "auto", "--acquire-seconds", "60", "--memory", "20",
         "--pair", "5,9.2", "--out", str(out), "--flutter-pair", "pair", "--flutter-dwell", "15",
         "--flutter-out", str(fl)],
        stderr=err)
    assert "  pair: 5.0000 Hz and 9.2000 Hz (given), tracked together (the pair estimator), as modes 1 and 2" in stdout
    # the accelerator puts the raw samples on the bus once configured: none before the scan was in
    assert (f"pair: {len(sim.signal)} raw samples (0 gaps, 0 restarts, 0 late, 0 before the scan was in "
            f"(not estimated from))") in stdout
    rows = read_results(str(out))
    assert set(np.unique(rows["mode"])) == {0, 1, 2}
    assert abs(np.median(rows["freq_hz"][rows["mode"] == 0][-100:]) / sim.truth_freq[-1, 1] - 1) < 0.02  # pitch
    assert_pair_rows(rows, 1, PairConfig(200.0, 5.0, 9.2, memory_s=20.0), sim.signal)
    k = np.arange(0, len(sim.signal), 20)
    v = np.array([round(a / 0.01) for a in sim.extra["airspeed_m_s"][k]]) * 0.01
    want = replay(rows, k / sim.fs, v, (1, 2), Monitor(15.0)).updates
    assert assert_flutter_csv_matches(fl, want) >= 2 * 5
    printed = [line for line in err[0].splitlines() if line.startswith("flutter: ")]
    assert len(printed) == len(want)


@pytest.mark.slcan
def test_run_pair_auto_takes_the_scan_s_two_strongest_modes(tmp_path):
    """The chain's close pair near 11-12 Hz (--band 8:16): the pair is the scan's two strongest
    modes there, after the wavelet channels of the same two modes (0 and 1) as modes 2 and 3."""
    sc, sim, _ = scenarios.simulate("chain", duration=90.0, seed=0)
    x = tmp_path / "chain.npy"
    np.save(x, sim.signal)
    out = tmp_path / "results.csv"
    stdout = run_pair(
        ["--serve-slcan", "--input", str(x), "--fs", "1000", "--raw-out", *LOCKSTEP],
        ["--bus", "slcan:{PORT}", "--fs", "1000", "--mode", "auto", "--band", "8:16", "--acquire-seconds", "60",
         "--memory", "10", "--pair", "auto", "--out", str(out)])
    from firmware_sim.scan_bank import scan

    request = ScanRequest.checked(1000.0, 60.0, (8.0, 16.0))
    power, envelope = scan(sim.signal[:60000], 1000.0, request.frequencies)
    power = np.float32(power).astype(float)  # as ScanBin carries it
    found = [(k, f) for k, f, _, line in scan_oracle.peaks(request.lo_hz, request.seconds, power,
                                                           np.round(np.clip(envelope, 0, 1.023), 3)) if not line]
    assert len(found) == 2
    lo, hi = sorted(f for _, f in found)
    assert f"  pair: modes 0 and 1 ({lo:.4f} Hz, {hi:.4f} Hz), the two strongest, tracked together " \
           f"(the pair estimator), as modes 2 and 3" in stdout
    rows = read_results(str(out))
    assert set(np.unique(rows["mode"])) == {0, 1, 2, 3}
    assert_pair_rows(rows, 2, PairConfig(1000.0, lo, hi, memory_s=10.0), sim.signal)
