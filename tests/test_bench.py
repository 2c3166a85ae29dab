"""``modal-gateway bench``: every peer is measured on the same signal (speed is not checked:
this is a benchmark, the test only holds the table's rows and that they are rates)."""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from gateway.cli import main
from gateway.config import TrackerConfig
from gateway.kernel import Tracker


def test_bench_prints_every_peer_with_a_rate(capsys):
    assert main(["bench", "--seconds", "5", "--repeats", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    engines = ("C kernel (full tracker)", "C kernel, 3 modes x 4 ch", "numpy reference", "padasip FilterRLS", "padasip FilterRLS, decimated",
               "scipy.signal.lfilter", "scipy.signal.upfirdn", "acquisition (track --mode auto)",
               "scan bank (run --mode auto)")
    for name in engines:
        row = next(x for x in lines if x.startswith(name + " ") or x.startswith(name + "  "))
        rate = float(row[len(name):].split()[0])
        assert math.isfinite(rate) and rate > 0, row


def test_upfirdn_is_the_kernel_filter_at_the_decimated_instants():
    """The upfirdn row measures the same filter the kernel evaluates: its outputs are lfilter's
    at every D-th sample (so the comparison is like for like)."""
    tracker = Tracker(TrackerConfig(fs=1000.0, f0=10.0))
    taps, d = tracker.taps, tracker.decimation
    x = np.random.default_rng(1).standard_normal(5000)
    np.testing.assert_allclose(scipy.signal.upfirdn(taps, x, down=d)[: len(x) // d],
                               scipy.signal.lfilter(taps, [1.0], x)[::d][: len(x) // d], rtol=1e-12, atol=1e-12)


def test_bench_refuses_a_malformed_modes_channels(capsys):
    assert main(["bench", "--seconds", "5", "--modes-channels", "3by4"]) == 2
    assert "expected MxC" in capsys.readouterr().err
    assert main(["bench", "--seconds", "5", "--modes-channels", "0x4"]) == 2
