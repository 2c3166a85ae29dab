"""Shared by the HIL tests: the offline reference run and the comparison with a loop's results.

Tolerance of loop vs offline: the filtered samples cross the bus as float32 (relative
rounding 6e-8) and a retune's centre frequency as a multiple of 1e-4 Hz. The estimator
averages over its memory, so the estimates move by about 1e-7 relative; we allow 1e-5 on the
frequency, 1e-5 absolute on the damping ratio, 1e-3 relative on the sigmas, 1e-4 Hz on the
wavelet centre, and require the same status on every row. Where a fit is poorly determined
(just after a re-acquisition has discounted the old statistics, the sigmas are large) the
rounding is amplified as much as the noise is: there we allow also 1e-3 of the estimate's own
sigma, a thousandth of its uncertainty.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

from gateway.config import STATUS_BITS, TrackerConfig
from gateway.kernel import Tracker
from gateway.results import merge, rows_from_estimates

SCENARIO_SECONDS = {"rig-ramp": 60.0, "flutter": 120.0}


def offline_rows(signal, fs, configs: list[TrackerConfig]):
    """The offline tracker's rows (``track``): what the gateway node does with an accelerator's
    filtered samples, its re-acquisitions answered by the accelerator's scan of the raw input
    (RescanRequest) as the offline tracker scans its own."""
    per_mode = [rows_from_estimates(Tracker(c).process(signal), k, fs) for k, c in enumerate(configs)]
    return merge(per_mode)


#: After re-acquisition scans (the accelerator's, from the centres the wire rounds to 1e-4 Hz,
#: against the offline tracker's unrounded ones): the new centre within 5e-4 Hz (the scan's
#: interpolation and refinement carry the rounding on: 2e-4 Hz measured on rig-jumps, 8 seeds),
#: and the bounds, where the fit is near singular after the discount of a re-acquisition and
#: its covariance amplifies the rounding, within 10 % where they carry information at all
#: (a frequency sigma under a tenth of the frequency, a damping sigma under 0.1; 4.8 % measured),
#: not compared beyond; the covariance's fallback bit flips with them (in under 1 % of the
#: rows: there the two bounds are the fallback's and the full one's, not compared).
SCAN_CENTRE_HZ = 5e-4
SCAN_SIGMA_REL = 0.1
INFORMATIVE_SIGMA = 0.1


def assert_loop_matches_offline(loop, offline, after_scans: bool = False):
    """The loop's rows against the offline tracker's (module doc); ``after_scans``: a run with
    re-acquisitions answered by the accelerator's scan, compared as SCAN_* says."""
    assert len(loop) == len(offline) and len(loop) > 0
    np.testing.assert_array_equal(loop["mode"], offline["mode"])
    np.testing.assert_allclose(loop["time_s"], offline["time_s"], atol=1e-9)
    ignored = STATUS_BITS["cov_fallback"] if after_scans else 0
    np.testing.assert_array_equal(loop["status"] & ~ignored, offline["status"] & ~ignored)
    for name, rel, sigma in (("freq_hz", 1e-5, "freq_sigma_hz"), ("damping", 0.0, "damping_sigma")):
        a, b = loop[name], offline[name]
        allowed = rel * np.abs(b) + np.where(rel > 0, 0.0, 1e-5) + 1e-3 * np.nan_to_num(offline[sigma])
        bad = np.flatnonzero(~(np.abs(a - b) <= allowed) & ~(np.isnan(a) & np.isnan(b)))
        assert not bad.size, f"{name} differs at rows {bad[:5]}: {a[bad[:5]]} vs {b[bad[:5]]}"
    if after_scans:
        flipped = ((loop["status"] ^ offline["status"]) & ignored) != 0
        assert flipped.mean() < 0.01, f"the covariance's fallback differs in {flipped.sum()} rows"
        for name, informative in (
                ("freq_sigma_hz", offline["freq_sigma_hz"] < INFORMATIVE_SIGMA * offline["freq_hz"]),
                ("damping_sigma", offline["damping_sigma"] < INFORMATIVE_SIGMA)):
            assert informative.mean() > 0.5
            informative &= ~flipped
            np.testing.assert_allclose(loop[name][informative], offline[name][informative],
                                       rtol=SCAN_SIGMA_REL, atol=1e-9)
        np.testing.assert_allclose(loop["wavelet_freq_hz"], offline["wavelet_freq_hz"], rtol=0,
                                   atol=SCAN_CENTRE_HZ)
        return
    np.testing.assert_allclose(loop["freq_sigma_hz"], offline["freq_sigma_hz"], rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(loop["damping_sigma"], offline["damping_sigma"], rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(loop["wavelet_freq_hz"], offline["wavelet_freq_hz"], rtol=0, atol=1e-4)


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLI = [sys.executable, "-m", "gateway"]


#: The accelerator waits for the gateway's result of every instant before the next, up to 30 s
#: (with emulate's default second, a loaded machine lets it go on without a TuneRequest still
#: on its way, and the retune lands later than offline).
LOCKSTEP = ["--max-ahead", "0", "--ahead-timeout", "30"]


def run_pair(emulate_args, run_args, env=None, timeout=240.0, start_gateway_first=False, stderr=None):
    """Start the emulator and the gateway as two processes; returns the gateway's stdout
    (and puts its stderr into the list ``stderr``, if given)."""
    procs = []
    try:
        if start_gateway_first:
            gw = subprocess.Popen(CLI + ["run", *run_args], cwd=ROOT, env=env, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            procs.append(gw)
            time.sleep(2.0)
            em = subprocess.Popen(CLI + ["emulate", *emulate_args], cwd=ROOT, env=env, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            procs.append(em)
        else:
            em = subprocess.Popen(CLI + ["emulate", *emulate_args], cwd=ROOT, env=env, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            procs.append(em)
            line = em.stdout.readline()
            assert line.startswith("PORT "), (line, em.stderr.read() if em.poll() is not None else "")
            port = line.split()[1]
            run_args = [a.replace("{PORT}", port) for a in run_args]
            gw = subprocess.Popen(CLI + ["run", *run_args], cwd=ROOT, env=env, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            procs.append(gw)
        out, err = gw.communicate(timeout=timeout)
        assert gw.returncode == 0, err
        if stderr is not None:
            stderr.append(err)
        assert em.wait(timeout=60) == 0, em.stderr.read()
        em_err = em.stderr.read()
        assert "--max-ahead" not in emulate_args or " 0 flow stalls" in em_err, em_err
        return out
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def assert_flutter_csv_matches(path, want, rel=1e-6) -> int:
    """The rows of a flutter monitor's CSV (``run``/``daq --flutter-out``) against the updates
    ``want`` (gateway.flutter.Update), within ``rel`` (the results file they were computed
    from holds 10 significant digits); returns the number of rows."""
    import pytest

    with open(path) as fh:
        lines = fh.read().splitlines()
    assert lines[0].split(",")[0] == "time_s" and len(lines) == 1 + len(want)
    for line, u in zip(lines[1:], want):
        got, fields = line.split(","), u.csv_fields()
        assert got[2] == u.method and got[8] == u.level, (line, u)
        for text, value in zip(got[:2] + got[3:8], fields[:2] + fields[3:8]):
            if "" in (text, value) or "inf" in (text, value):
                assert text == value, (line, u)
            else:
                assert float(text) == pytest.approx(float(value), rel=rel), (line, u)
    return len(lines) - 1
