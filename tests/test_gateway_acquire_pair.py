"""The C gateway node with a scan and the pair estimator (``run --mode auto --pair auto`` and
``--pair F_LO,F_HI``): the pair's two channels follow the modes the scan gives, the pair's
frequencies are the scan's two strongest modes (numpy's choice on the numpy peak rules,
tests/scan_oracle.py), the raw samples that come before the scan is in are counted and not
estimated from, and the pair's rows are the offline pair estimator's on the samples after it
(gateway.pair.PairTracker: the same C, offline; what is tested here is the node's wiring).
"""

from __future__ import annotations

import numpy as np
import pytest

import scan_oracle
from gateway.protocol import Encoder

pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")
from gateway.channel import ffi, lib  # noqa: E402
from gateway.flutter import ON_PAIR, FlutterSettings  # noqa: E402
from gateway.node import ConfigureError, GatewayNode  # noqa: E402
from gateway.pair import PairConfig, PairFromScan, PairTracker  # noqa: E402
from test_gateway_acquire import FS, N, PEAKS, REQUEST, TEMPLATE, decoded, feed_bins, make_node, scan_spectrum  # noqa: E402


def two_modes(freqs, dampings, n, seed=0):
    """White noise through two AR(2) resonances (float32 values, as RawSample carries them)."""
    rng = np.random.default_rng(seed)
    y = np.zeros(n)
    for f, z in zip(freqs, dampings):
        w = 2 * np.pi * f / FS
        r = np.exp(-z * w)
        a1, a2 = 2 * r * np.cos(w * np.sqrt(1 - z * z)), -r * r
        e = rng.standard_normal(n)
        x = np.zeros(n)
        for k in range(2, n):
            x[k] = a1 * x[k - 1] + a2 * x[k - 2] + e[k]
        y += x
    return np.float32(y).astype(float)


def feed_raw(node, clock, x, first, enc):
    for k in range(0, len(x), 14):
        clock.t += 0.014
        node.handle(enc.raw_samples_fd(first + k, [float(v) for v in x[k:k + 14]]))


def strongest_two(power, envelope):
    found = scan_oracle.peaks(REQUEST.lo_hz, REQUEST.seconds, power, envelope)
    modes = [(k, f) for k, f, _, line in found if not line]
    two = sorted(modes, key=lambda m: (-power[m[0]], m[0]))[:2]
    return sorted(f for _, f in two), len(modes)


def test_the_pair_from_the_scan_is_its_two_strongest_modes_after_the_scan_s_modes(recording_buses):
    node, bus, clock, seen = make_node(recording_buses, pair=PairFromScan(FS, memory_s=10.0),
                                       flutter=FlutterSettings(ON_PAIR, dwell_s=20.0))
    assert node.pair is None and node.channels == []
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    (lo, hi), n = strongest_two(power, envelope)
    assert n == 3  # the peaks at bins 40 and 45 are the strongest modes, 100 the weaker, 130 a line
    x = two_modes((lo, hi), (0.02, 0.08), 40_000)
    daq = Encoder()  # one sender: its alive counter goes on across the scan
    feed_raw(node, clock, x[:1400], 0, daq)  # the DAQ streams while the scan runs: held out, counted
    assert node.gw.stats.raw_early == 1400 and node.gw.stats.raw_samples == 0
    feed_bins(node, clock, power, envelope)
    assert node.gw.stats.acquired == 1 and len(node.configs) == n
    assert (node.pair.f_lo, node.pair.f_hi) == pytest.approx((lo, hi), abs=1e-9)
    assert node.pair_scan_modes == (0, 1)  # the report's modes (and wavelet channels) it took
    assert (node.pair.memory_s, node.pair.fs) == (10.0, FS)
    assert len(node.channels) == n + 2 and [ch.mode for ch in node.channels] == list(range(n + 2))
    assert list(node.gw.cfg.flutter_pair) == [n, n + 1]  # the monitor on the pair, wherever it lands
    assert seen and seen[0][1] == node.configs
    # the handshake asks the accelerator for the scan's modes only: the pair is the node's own
    enc = Encoder()
    assert [f.signals["Mode"] for f in decoded(bus) if f.name == "TuneRequest"] == list(range(n))
    for m in range(n):
        node.handle(enc.tune_ack(m, 0, 1234, 0))
    feed_raw(node, clock, x[1400:], 1400, daq)
    assert node.gw.stats.raw_samples == len(x) - 1400 and node.gw.stats.raw_early == 1400
    # every frame passed its E2E check: the raw ones (before and after the scan), bins, acks
    assert node.e2e_totals().ok == 100 + -(-(len(x) - 1400) // 14) + N + n and node.stats.rejected_frames == 0
    est = PairTracker(node.pair).process(x[1400:])
    rows = node.rows()
    for j in range(2):
        r = rows[rows["mode"] == n + j]
        assert len(r) == len(est[j]) > 1000
        for field in ("freq_hz", "damping", "freq_sigma_hz", "damping_sigma"):
            assert np.array_equal(r[field], est[j][field]), field
        assert np.array_equal(r["time_s"], (est[j]["index"] + 1400) / FS)
    valid = rows[(rows["mode"] == n) & (rows["status"] == 0)]
    assert abs(np.median(valid["freq_hz"][-200:]) / lo - 1) < 0.01  # and it is the lower mode


def test_a_given_pair_follows_the_scan_s_modes_and_a_flutter_pair_is_checked_against_them(recording_buses):
    pair = PairConfig(fs=FS, f_lo=5.0, f_hi=9.0, memory_s=10.0)
    node, bus, clock, _ = make_node(recording_buses, pair=pair, flutter=FlutterSettings((0, 2), dwell_s=20.0))
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    feed_bins(node, clock, power, envelope)
    assert node.pair == pair and node.pair_scan_modes is None and len(node.configs) == 3 and len(node.channels) == 5
    assert [c.f0 for c in node.pair_configs] == [5.0, 9.0] and list(node.gw.cfg.flutter_pair) == [0, 2]
    # by index the flutter pair names the scan's modes (the pair's channels: ON_PAIR), whatever
    # number the scan gives: one beyond them fails with what the scan found
    node, _, clock, _ = make_node(recording_buses, pair=pair, flutter=FlutterSettings((1, 3), dwell_s=20.0))
    node.configure(clock())
    with pytest.raises(ConfigureError, match="the flutter pair 1,3 needs 4 modes, the accelerator's scan found 3"):
        feed_bins(node, clock, power, envelope)


def test_a_scan_the_pair_cannot_take_fails_with_what_it_found(recording_buses):
    node, _, clock, _ = make_node(recording_buses, pair=PairFromScan(FS))
    node.configure(clock())
    power, envelope = scan_spectrum(N, [(40.0, 300.0, 1.0, None), (130.0, 500.0, 0.7, 0.05)])
    with pytest.raises(ConfigureError, match=r"the pair needs the scan's two strongest modes, the accelerator's "
                                             r"scan found 1: scan: 60 s.* give the pair as --pair F_LO,F_HI"):
        feed_bins(node, clock, power, envelope)
    # the pair comes from the modes kept: one kept (max_modes 1) is too few, though the scan holds three
    from gateway.scan import ScanPlan

    node, _, clock, _ = make_node(recording_buses, ScanPlan(REQUEST, max_modes=1, scan_id=4, timeout=40.0),
                                  pair=PairFromScan(FS))
    node.configure(clock())
    with pytest.raises(ConfigureError, match="the pair needs the scan's two strongest modes, the accelerator's "
                                             "scan found 1"):
        feed_bins(node, clock, *scan_spectrum(N, PEAKS))
    # a memory shorter than the pair's decimated sample at the scan's frequencies (7.1 and 7.7
    # Hz: 26 input samples), though not at the stand-in's (fs / 5: one)
    node, _, clock, _ = make_node(recording_buses, pair=PairFromScan(FS, memory_s=0.02))
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    with pytest.raises(ConfigureError, match=r"the pair \d+\.\d{4} Hz \+ \d+\.\d{4} Hz from the scan: the pair "
                                             r"estimator's settings do not fit there"):
        feed_bins(node, clock, power, envelope)


def test_the_c_node_refuses_a_pair_from_the_scan_without_a_scan_and_a_monitor_on_no_pair(recording_buses):
    bus = recording_buses()
    with pytest.raises(ValueError, match="a pair from the scan needs acquire"):
        GatewayNode(bus, [TEMPLATE], pair=PairFromScan(FS))
    with pytest.raises(ValueError, match="on the pair's modes needs a pair"):
        GatewayNode(bus, [TEMPLATE, TEMPLATE.with_f0(200.0)], flutter=FlutterSettings(ON_PAIR))
    from gateway.channel import channel_config

    def init(**fields):
        gcfg = ffi.new("mgw_gateway_config *")
        lib.mgw_gateway_config_default(gcfg, 1)
        lib.mgw_pair_config_default(ffi.addressof(gcfg, "pair_cfg"), FS, 100.0, 200.0)
        for k, v in fields.items():
            setattr(gcfg, k, v)
        cc = ffi.new("mgw_channel_config[]", 3)
        for m in range(3):
            channel_config(TEMPLATE, m, cfg=cc + m)
        rows = ffi.new("mgw_channel_row[]", lib.mgw_gateway_rows_per_call(64, 1))
        frames = ffi.new("mgw_channel_frame[]", lib.mgw_gateway_frames_per_call(64, 1))
        gw = ffi.new("mgw_gateway *")
        rc = lib.mgw_gateway_init(gw, gcfg, ffi.new("mgw_channel[]", 3), cc, rows, len(rows), frames, len(frames))
        return rc, gw

    assert init(pair=1, pair_from_scan=1)[0] == lib.MGW_CHANNEL_ERR_CONFIG  # no scan
    assert init(pair=0, acquire=1, pair_from_scan=1)[0] == lib.MGW_CHANNEL_ERR_CONFIG  # no pair
    assert init(pair=1, acquire=1, pair_from_scan=1)[0] == lib.MGW_CHANNEL_OK
    assert init(flutter=1, flutter_on_pair=1)[0] == lib.MGW_CHANNEL_ERR_CONFIG  # no pair
    rc, gw = init(pair=1, flutter=1, flutter_on_pair=1)
    assert rc == lib.MGW_CHANNEL_OK and list(gw.cfg.flutter_pair) == [1, 2]  # after the one mode


def test_a_restart_after_the_scan_starts_the_pair_again_at_the_scan_s_frequencies(recording_buses):
    """A jump of the raw index beyond the bridged gap restarts the estimator: with the scan's
    frequencies (not the stand-ins it was initialised with), as an offline estimator started
    at the jump."""
    node, _, clock, _ = make_node(recording_buses, pair=PairFromScan(FS, memory_s=10.0))
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    feed_bins(node, clock, power, envelope)
    (lo, hi), _ = strongest_two(power, envelope)
    x = two_modes((lo, hi), (0.02, 0.08), 30_000, seed=3)
    daq = Encoder()
    feed_raw(node, clock, x[:14_000], 0, daq)
    feed_raw(node, clock, x[14_000 + 700:], 14_000 + 700, daq)  # 700 missing: beyond the 50 bridged
    assert node.gw.stats.raw_restarts == 1
    rows = node.rows()
    n = len(node.configs)
    after = PairTracker(PairConfig(FS, lo, hi, memory_s=10.0)).process(x[14_700:])
    for j in range(2):
        r = rows[(rows["mode"] == n + j) & (rows["time_s"] >= 14_700 / FS)]
        assert len(r) == len(after[j]) > 500
        assert np.array_equal(r["freq_hz"], after[j]["freq_hz"]) and np.array_equal(r["status"], after[j]["status"])


def test_of_equally_strong_modes_the_pair_takes_the_lower_bins(recording_buses):
    """Three modes of the same power (bit for bit): the pair is the two of the lower bins, the
    rule mgw_scan_choose and the numpy oracle use."""
    power, envelope = scan_spectrum(N, [])
    for c in (30, 70, 110):
        power[c - 1], power[c], power[c + 1] = 4e-5, 1e-4, 4e-5
    (lo, hi), n = strongest_two(power, envelope)
    assert n == 3
    node, _, clock, _ = make_node(recording_buses, pair=PairFromScan(FS))
    node.configure(clock())
    feed_bins(node, clock, power, envelope)
    assert (node.pair.f_lo, node.pair.f_hi) == pytest.approx((lo, hi), abs=1e-9)
    assert node.pair_scan_modes == (0, 1) and node.pair.f_hi < node.configs[2].f0
