"""The gateway's decision on an accelerator's scan in C (csrc/mgw_scan.c) against its numpy
oracle (tests/scan_oracle.py): the same peaks, bin for bin, on synthetic bins made to hit
every rule and edge (unmeasured bins, plateaus, peaks next to the band's edges, valleys that
run to the edge, too few averages, lines), in the double and the float build."""

from __future__ import annotations

import math

import numpy as np
import pytest

import scan_oracle
from gateway import _mgw_kernel, _mgw_kernel_f32
from gateway import scan as gscan

BUILDS = {"double": (_mgw_kernel, np.float64), "float": (_mgw_kernel_f32, np.float32)}


def c_peaks(mod, dtype, lo, hi, seconds, power, envelope, cap=None):
    ffi, lib = mod.ffi, mod.lib
    power = np.ascontiguousarray(power, dtype=dtype)
    envelope = np.ascontiguousarray(envelope, dtype=dtype)
    n = len(power)
    cap = n if cap is None else cap
    band = ffi.new("mgw_scan_band *", (lo, hi, seconds))
    out = ffi.new("mgw_scan_peak[]", max(cap, 1))
    found = ffi.new("uint32_t *")
    rc = lib.mgw_scan_peaks(band, ffi.cast("const mgw_real *", ffi.from_buffer(power)),
                            ffi.cast("const mgw_real *", ffi.from_buffer(envelope)), n, out, cap, found)
    return rc, [(p.bin, p.freq_hz, p.contrast, bool(p.line)) for p in out[0:min(found[0], cap)]], found[0]


def synthetic(rng, n, lo, seconds):
    """A floor with estimation noise, a few resonances (some narrow enough to be lines, some
    on the band's edges), unmeasured bins and plateaus."""
    k = np.arange(n)
    power = rng.gamma(8.0, 1.0 / 8.0, n) * np.exp(rng.normal(0, 0.3) * k / n)
    envelope = np.clip(rng.normal(1.0, 0.1, n), 0.0, 1.023)
    for _ in range(rng.integers(1, 6)):
        c = rng.uniform(-0.4, n - 0.6)
        width = rng.uniform(0.3, 3.0)
        height = 10.0 ** rng.uniform(0.0, 3.0)
        power += height / (1.0 + ((k - c) / width) ** 2)
        if rng.random() < 0.3:
            near = np.abs(k - c) < 2 * width
            envelope[near] = rng.uniform(0.0, 0.5)
    for _ in range(rng.integers(0, 4)):  # not measured
        power[rng.integers(0, n)] = rng.choice([np.nan, np.inf, 0.0, -1.0])
    for _ in range(rng.integers(0, 3)):  # plateaus: a bin equal to its neighbour
        j = rng.integers(1, n)
        power[j] = power[j - 1]
    return power, envelope


def test_the_python_constants_are_the_c_ones():
    lib = _mgw_kernel.lib
    assert lib.MGW_SCAN_BINS_PER_OCTAVE == gscan.BINS_PER_OCTAVE
    assert lib.MGW_SCAN_MAX_BINS == gscan.MAX_BINS
    names = ("SCAN_CYCLES", "SUPPORT", "PROMINENCE_SIGMAS", "CONTRAST", "MIN_AVERAGES", "LINE_ENVELOPE")
    for which, name in enumerate(names):
        assert lib.mgw_scan_constant(which) == getattr(gscan, name), name


@pytest.mark.parametrize("lo,hi", [(1.0, 2.0), (1.0, 1.999), (3.3, 400.0), (0.05, 0.3), (10.0, 10.5),
                                    (2.5, 2.5 * 2 ** (100 / 48)), (0.7, 0.7 * 2 ** (511 / 48))])
def test_bin_grid(lo, hi):
    """The C's count and centres: every bin lo 2^(k/48) at most hi (to rounding at an exact
    edge), computed here with mpmath-free exact reasoning on the log."""
    f = gscan.bin_frequencies(lo, hi)
    n = int(math.floor(48 * math.log2(hi / lo) + 1e-9)) + 1
    assert len(f) == n
    np.testing.assert_allclose(f, lo * 2.0 ** (np.arange(n) / 48), rtol=1e-14)
    assert f[-1] <= hi * (1 + 1e-12) and lo * 2.0 ** (n / 48) > hi


@pytest.mark.parametrize("build", sorted(BUILDS))
def test_c_peaks_equal_the_oracle_on_synthetic_scans(build):
    mod, dtype = BUILDS[build]
    rng = np.random.default_rng(11)
    checked = peaks_seen = lines_seen = 0
    for trial in range(300):
        lo = float(rng.choice([0.5, 2.0, 3.3, 17.0]))
        n = int(rng.integers(3, 200))
        hi = lo * 2.0 ** ((n - 1 + 0.5) / 48)
        seconds = float(rng.choice([2.0, 10.0, 60.0, 120.0]))
        power, envelope = synthetic(rng, n, lo, seconds)
        power, envelope = power.astype(dtype), envelope.astype(dtype)
        rc, got, found = c_peaks(mod, dtype, lo, hi, seconds, power, envelope)
        assert rc == 0 and found == len(got)
        want = scan_oracle.peaks(lo, seconds, power.astype(float), envelope.astype(float))
        assert [g[0] for g in got] == [w[0] for w in want], f"trial {trial}"
        assert [g[3] for g in got] == [w[3] for w in want], f"trial {trial}"
        tol = 1e-12 if dtype is np.float64 else 2e-6
        for g, w in zip(got, want):
            assert g[1] == pytest.approx(w[1], rel=tol) and g[2] == pytest.approx(w[2], rel=tol)
        checked += 1
        peaks_seen += len(want)
        lines_seen += sum(w[3] for w in want)
    assert checked == 300 and peaks_seen > 100 and lines_seen > 10  # the rules were exercised


def test_each_rule_decides_on_its_own():
    """Bins made so that exactly one rule fails: no peak; with that rule met: one peak."""
    lo, seconds = 10.0, 100.0
    n = 60
    base = np.ones(n)
    env = np.ones(n)
    hi = lo * 2.0 ** ((n - 1) / 48)
    peak = base.copy()
    peak[30] = 50.0
    rc, got, _ = c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, peak, env)
    assert rc == 0 and [g[0] for g in got] == [30] and not got[0][3]
    line_env = env.copy()
    line_env[30] = 0.1
    assert c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, peak, line_env)[1][0][3]
    # too few averages: the same peak in 0.5 s of record
    assert c_peaks(_mgw_kernel, np.float64, lo, hi, 0.5, peak, env)[1] == []
    # not prominent enough against its valley: 1 + 4 / sqrt(averages) above it, just under
    avg = scan_oracle.averages(lo * 2.0 ** (30 / 48), seconds)
    shallow = base.copy()
    shallow[30] = (1 + 4 / math.sqrt(avg)) * 0.999
    assert c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, shallow, env)[1] == []
    # no contrast: a broad hump whose median is high
    hump = 1.0 + 10.0 * np.exp(-0.5 * ((np.arange(n) - 30) / 20.0) ** 2)
    assert c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, hump, env)[1] == []
    # a plateau: equal to its upper neighbour counts, to its lower one does not
    plateau = peak.copy()
    plateau[31] = 50.0
    assert [g[0] for g in c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, plateau, env)[1]] == [30]
    # the peak's bin not measured: nothing
    gone = peak.copy()
    gone[30] = np.nan
    assert c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, gone, env)[1] == []


def test_bad_requests_and_capacity():
    lib = _mgw_kernel.lib
    n = 49
    ones = np.ones(n)
    assert c_peaks(_mgw_kernel, np.float64, 1.0, 2.0, 10.0, ones, ones)[0] == 0
    assert c_peaks(_mgw_kernel, np.float64, 1.0, 2.0, 10.0, ones[:-1], ones[:-1])[0] == lib.MGW_SCAN_ERR_BINS
    for lo, hi, seconds in [(0.0, 2.0, 10.0), (-1.0, 2.0, 10.0), (2.0, 1.0, 10.0), (1.0, 2.0, 0.0),
                            (1.0, 2.0, math.nan), (1.0, math.inf, 10.0), (math.nan, 2.0, 10.0),
                            (1.0, 2.0 ** (512 / 48), 10.0)]:
        assert c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, ones, ones)[0] == lib.MGW_SCAN_ERR_REQUEST
    # a capacity smaller than the peaks: all counted, the first ones written
    lo, seconds = 10.0, 100.0
    power = np.ones(100)
    power[[20, 50, 80]] = 50.0
    hi = lo * 2.0 ** (99 / 48)
    rc, got, found = c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, power, np.ones(100), cap=2)
    assert rc == 0 and found == 3 and [g[0] for g in got] == [20, 50]
    rc, got, found = c_peaks(_mgw_kernel, np.float64, lo, hi, seconds, power, np.ones(100), cap=0)
    assert rc == 0 and found == 3 and got == []
