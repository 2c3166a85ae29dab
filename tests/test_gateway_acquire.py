"""The C gateway node finds its modes itself (csrc/mgw_scanner.c, csrc/mgw_gateway.c with
cfg.acquire; ``run --mode auto``) on a clock the test turns.

Oracles independent of the C: every frame the node sends is decoded by cantools with the
Python E2E checkers (``Decoder(fast=False)``), every ScanBin it gets is packed by the Python
Encoder, the schedule of the scan's repeats and bound is written out by hand, and the modes
and cycles it configures are those of the numpy peak rules (tests/scan_oracle.py), the
strongest-first choice done with numpy, and the separation rule in Python
(tests/separation_oracle.py), on the TuneRequest's grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

import scan_oracle
import separation_oracle
from gateway.config import TrackerConfig
from gateway.protocol import Decoder, Encoder

from conftest import TurnedClock

kernel = pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")
from gateway.channel import ffi, lib  # noqa: E402
from gateway.flutter import FlutterSettings  # noqa: E402
from gateway.node import ConfigureError, GatewayNode  # noqa: E402
from gateway.scan import CScanner, ScanPlan, ScanRequest  # noqa: E402

FS = 1000.0
REQUEST = ScanRequest.checked(FS, 60.0, (4.0, 40.0))
TEMPLATE = TrackerConfig(fs=FS, f0=FS / 4, memory=10.0)


def make_node(buses, plan=None, template=TEMPLATE, **kw):
    bus, clock = buses(), TurnedClock()
    plan = plan or ScanPlan(REQUEST, scan_id=7, retry=5.0, timeout=40.0)
    seen = []
    node = GatewayNode(bus, [template], clock=clock, acquire=plan, configure_timeout=10.0,
                       on_scan=lambda report, configs: seen.append((report, configs)), **kw)
    return node, bus, clock, seen


def decoded(bus, start=0):
    dec = Decoder(fast=False)
    out = [dec.decode(m) for m in bus.sent[start:]]
    assert all(f.ok for f in out), [f for f in out if not f.ok]
    return out


def scan_spectrum(n, peaks, seed=0):
    """Bins of a scan: a noisy floor and (bin, height, width, envelope) resonances."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    power = rng.gamma(200.0, 1.0 / 200.0, n) * 1e-6
    envelope = np.clip(rng.normal(1.0, 0.05, n), 0.0, 1.0)
    for c, height, width, env in peaks:
        power += 1e-6 * height / (1.0 + ((k - c) / width) ** 2)
        if env is not None:
            envelope[np.abs(k - c) < 2] = env
    return np.float32(power).astype(float), np.round(envelope, 3)


def feed_bins(node, clock, power, envelope, order=None, step=0.001):
    enc = Encoder()
    order = range(len(power)) if order is None else order
    for k in order:
        clock.t += step
        node.handle(enc.scan_bin(int(k), float(power[k]), float(envelope[k]), last=k == len(power) - 1))


@dataclass
class _Line:
    freq_hz: float
    power: float
    kind: str


@dataclass
class _Report:
    modes: tuple
    rejected: tuple
    harmonics: tuple


def oracle_configs(power, envelope, most=None, separate=True, template=TEMPLATE):
    """The modes the node should configure, from the numpy rules alone."""
    found = scan_oracle.peaks(REQUEST.lo_hz, REQUEST.seconds, power, envelope)
    modes = [(k, f) for k, f, _, line in found if not line]
    # strongest first (the lower bin of equals), then in frequency order
    keep = sorted(sorted(modes, key=lambda m: (-power[m[0]], m[0]))[:most or len(modes)])
    lines = [_Line(f, power[k], "mode") for k, f in keep]
    left = [_Line(f, power[k], "limit") for k, f in modes if (k, f) not in keep]
    harmonics = [_Line(f, power[k], "harmonic") for k, f, _, line in found if line]
    out = []
    for line in lines:
        config = template.with_f0(line.freq_hz)
        if separate:
            config = separation_oracle.separating_configs(template, _Report(tuple(lines), tuple(left),
                                                                            tuple(harmonics)))[lines.index(line)]
        out.append(replace(config, f0=round(config.f0 / 1e-4) * 1e-4, cycles=round(config.cycles / 1e-3) * 1e-3))
    return out, found


N = len(REQUEST.frequencies)
#: two modes 7 % apart (so that each needs more than 3 cycles), a weaker one, a harmonic line
PEAKS = [(40.0, 300.0, 1.0, None), (45.0, 150.0, 1.0, None), (100.0, 30.0, 1.5, None), (130.0, 500.0, 0.7, 0.05)]


def test_the_scan_request_is_repeated_on_a_doubling_schedule_then_bounded(recording_buses):
    node, bus, clock, _ = make_node(recording_buses)
    assert not node.waiting and node.channels == [] and node.gw.cfg.n_modes == 0
    node.configure(clock())
    assert node.waiting
    sent = []
    for dt in (5.0, 5.1, 10.2, 15.0, 15.2, 20.4, 35.1, 35.3):
        node.tick(clock.t + dt)
        sent.append(len(bus.sent))
    # 5 s without a bin is not more than the retry; 5.1 s is: repeated; then the wait doubles:
    # 5.1 s after the repeat nothing, 9.9 s nothing, 10.1 s the next; then 20.1 s after that
    assert sent == [1, 2, 2, 2, 3, 3, 3, 4]
    frames = decoded(bus)
    assert [f.name for f in frames] == ["ScanRequest"] * 4
    for f in frames:
        assert (f.signals["ScanId"], f.signals["LoHz"], f.signals["HiHz"], f.signals["Seconds"]) == (
            7, REQUEST.lo_hz, REQUEST.hi_hz, REQUEST.seconds)
    assert [f.signals["Counter"] for f in frames] == [0, 1, 2, 3]
    with pytest.raises(ConfigureError, match="the accelerator's scan: no ScanBin came within 40 s"):
        node.tick(clock.t + 40.01)
    assert not node.waiting and len(bus.sent) == 4


def test_a_new_bin_restarts_the_wait_and_a_partial_scan_says_how_many_came(recording_buses):
    node, bus, clock, _ = make_node(recording_buses)
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    clock.t += 4.0
    feed_bins(node, clock, power, envelope, order=range(10))
    node.tick(clock.t + 5.0)  # 5 s after the last bin: no repeat yet
    assert len(bus.sent) == 1
    node.tick(clock.t + 5.1)
    assert [f.name for f in decoded(bus)] == ["ScanRequest"] * 2
    with pytest.raises(ConfigureError, match=f"10 of {N} bins came within 40 s"):
        node.tick(100.0 + 40.01)


@pytest.mark.parametrize("most,separate", [(None, True), (2, True), (1, False)])
def test_the_scan_s_modes_are_configured_as_the_oracle_says(recording_buses, most, separate):
    plan = ScanPlan(REQUEST, max_modes=most, separate=separate, scan_id=3, timeout=40.0)
    node, bus, clock, seen = make_node(recording_buses, plan)
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    want, found = oracle_configs(power, envelope, most, separate)
    assert len(found) == 4 and sum(line for *_, line in found) == 1  # three modes and a line
    # out of order, with repeats of some bins (a repeated request's answers) and a corrupt one
    order = list(range(N - 1, 60, -1)) + list(range(30)) + list(range(20, 61))
    feed_bins(node, clock, power, envelope, order=order)
    bad = Encoder().scan_bin(5, 1.0, 0.5, last=False)
    bad.data[0] ^= 0xFF
    node.handle(bad)
    assert node.gw.scanner.stats.repeats == 10 and node.gw.scanner.stats.bins == N
    assert not node.waiting and node.gw.stats.acquired == 1
    assert len(node.configs) == len(want)
    assert [c.f0 for c in node.configs] == pytest.approx([c.f0 for c in want], abs=1e-9)
    assert [c.cycles for c in node.configs] == pytest.approx([c.cycles for c in want], abs=1e-9)
    if separate:
        assert all(c.cycles > 3.0 for c in node.configs[:2])  # the close pair is narrowed
    else:
        assert all(c.cycles == TEMPLATE.cycles for c in node.configs)
    assert [c.memory for c in node.configs] == [TEMPLATE.memory] * len(want)
    report, configs = seen[0]
    assert configs == node.configs and len(report.modes) == len(want) and len(report.harmonics) == 1
    assert [m.kind for m in report.rejected].count("limit") == 3 - len(want)
    # the start-up handshake begins in the same call: one TuneRequest per mode, RequestId 0
    frames = [f for f in decoded(bus) if f.name == "TuneRequest"]
    assert [(f.signals["Mode"], f.signals["RequestId"]) for f in frames] == [(m, 0) for m in range(len(want))]
    assert [f.signals["FreqHz"] for f in frames] == pytest.approx([c.f0 for c in want], abs=1e-9)
    assert [f.signals["Cycles"] for f in frames] == pytest.approx([c.cycles for c in want], abs=1e-9)
    # and goes on as without a scan: every TuneAck in, the heartbeat out
    enc = Encoder()
    for m in range(len(want)):
        node.handle(enc.tune_ack(m, 0, 1234, 0))
    last = decoded(bus)[-1]
    assert last.name == "Heartbeat" and last.message == "Heartbeat_GATEWAY"
    node.handle(Encoder().scan_bin(0, 1.0, 0.5, last=False))  # a late bin is no channel's: left to the host


def test_a_scan_without_modes_or_with_too_few_for_the_flutter_pair_fails_with_what_it_found(recording_buses):
    node, _, clock, seen = make_node(recording_buses)
    node.configure(clock())
    power, envelope = scan_spectrum(N, [(130.0, 500.0, 0.7, 0.05)])
    with pytest.raises(ConfigureError, match=r"found no mode: scan: 60 s, 4\.\.40 Hz in \d+ bins: 0 modes, 1 harmonic"):
        feed_bins(node, clock, power, envelope)
    assert seen == [] and node.configs == []
    node, _, clock, _ = make_node(recording_buses, flutter=FlutterSettings((0, 3)))
    node.configure(clock())
    power, envelope = scan_spectrum(N, PEAKS)
    with pytest.raises(ConfigureError, match="the flutter pair 0,3 needs 4 modes, the accelerator's scan found 3"):
        feed_bins(node, clock, power, envelope)


def test_a_mode_the_template_cannot_take_is_named(recording_buses):
    # a 2 Hz filter of 60 cycles at 1 kHz needs more taps than the kernel holds
    request = ScanRequest.checked(FS, 600.0, (1.0, 4.0))
    template = TrackerConfig(fs=FS, f0=FS / 4, cycles=60.0, memory=10.0)
    node, _, clock, _ = make_node(recording_buses, ScanPlan(request, separate=False, timeout=40.0), template=template)
    node.configure(clock())
    n = len(request.frequencies)
    power, envelope = scan_spectrum(n, [(48.0, 300.0, 1.5, None)])
    with pytest.raises(ConfigureError, match=r"mode 0 of the scan, at 2\.0\d+ Hz: the tracker's settings do not fit"):
        feed_bins(node, clock, power, envelope)


def test_the_scanner_refuses_what_it_cannot_ask_and_reads_the_band_as_the_wire_carries_it():
    with pytest.raises(ValueError, match="refused"):
        CScanner(ScanRequest(4.0, 700.0, 60.0), 0, 5.0, 30.0)  # HiHz beyond ScanRequest's field
    with pytest.raises(ValueError, match="refused"):
        CScanner(ScanRequest(4.0, 3.0, 60.0), 0, 5.0, 30.0)  # no bin
    sc = CScanner(REQUEST, 0, 5.0, 30.0)
    c = sc.c
    cfg = ffi.new("mgw_scanner_config *")
    lib.mgw_scanner_config_default(cfg, 4.004, 40.0, 60.0)
    n = lib.mgw_scan_bin_count(4.0, 40.0)
    cap = lib.mgw_scanner_peaks_for(n)
    args = (ffi.new("mgw_real[]", n), ffi.new("mgw_real[]", n), n, ffi.new("mgw_scan_peak[]", cap),
            ffi.new("mgw_line[]", cap), cap)
    assert lib.mgw_scanner_init(c, cfg, *args) == lib.MGW_SCANNER_OK and c.cfg.band.lo_hz == 4.0  # 0.01 steps
    assert lib.mgw_scanner_init(c, cfg, *args[:5], cap - 1) == lib.MGW_SCANNER_ERR_CONFIG
    assert lib.mgw_scanner_init(c, cfg, args[0], args[1], n + 1, *args[3:]) == lib.MGW_SCANNER_ERR_CONFIG
    for name, value in (("scan_id", 16), ("retry", 0), ("timeout", 0), ("timeout", 2 ** 31)):
        bad = ffi.new("mgw_scanner_config *", cfg[0])
        setattr(bad, name, value)
        assert lib.mgw_scanner_init(c, bad, *args) == lib.MGW_SCANNER_ERR_CONFIG, name
    # a bin before the start, or beyond the request's, is counted and dropped
    assert lib.mgw_scanner_init(c, cfg, *args) == lib.MGW_SCANNER_OK
    enc = Encoder()
    data = bytes(enc.scan_bin(1, 1.0, 0.5, last=False).data)
    assert lib.mgw_scanner_bin(c, data, 8, 0) == lib.MGW_SCANNER_IGNORED and c.stats.rejected == 1
    lib.mgw_scanner_start(c, 0)
    data = bytes(enc.scan_bin(n, 1.0, 0.5, last=False).data)
    assert lib.mgw_scanner_bin(c, data, 8, 0) == lib.MGW_SCANNER_IGNORED and c.stats.rejected == 2
    assert lib.mgw_scanner_bin(c, data[:7], 7, 0) == lib.MGW_SCANNER_IGNORED and c.stats.bins == 0


def test_the_node_refuses_acquisition_with_more_than_a_template_or_without_the_handshake(recording_buses):
    bus = recording_buses()
    with pytest.raises(ValueError, match="acquire takes one template"):
        GatewayNode(bus, [TEMPLATE, TEMPLATE], acquire=ScanPlan(REQUEST))
    with pytest.raises(ValueError, match="acquire takes one template"):
        GatewayNode(bus, [TEMPLATE], acquire=ScanPlan(REQUEST), configure=False)
    # and the C node itself, whoever calls it
    gcfg = ffi.new("mgw_gateway_config *")
    lib.mgw_gateway_config_default(gcfg, 2)
    gcfg.acquire = 1
    gcfg.configure = 0
    gw = ffi.new("mgw_gateway *")
    ch = ffi.new("mgw_channel[]", 2)
    from gateway.channel import channel_config

    cc = ffi.new("mgw_channel_config[]", 2)
    channel_config(TEMPLATE, 0, cfg=cc + 0)
    rows = ffi.new("mgw_channel_row[]", lib.mgw_gateway_rows_per_call(64, 2))
    frames = ffi.new("mgw_channel_frame[]", lib.mgw_gateway_frames_per_call(64, 2))
    args = (gw, gcfg, ch, cc, rows, len(rows), frames, len(frames))
    assert lib.mgw_gateway_init(*args) == lib.MGW_CHANNEL_ERR_CONFIG
    gcfg.configure = 1
    assert lib.mgw_gateway_init(*args) == lib.MGW_CHANNEL_OK
    assert lib.mgw_gateway_start(gw, 0) == lib.MGW_CHANNEL_ERR_CONFIG  # no scanner given
    gcfg.acquire, gcfg.n_modes = 0, 1
    assert lib.mgw_gateway_init(*args) == lib.MGW_CHANNEL_OK
    assert lib.mgw_gateway_init_scan(gw, CScanner(REQUEST, 0, 5.0, 30.0).c) == lib.MGW_CHANNEL_ERR_CONFIG


def test_the_strongest_are_chosen_as_numpy_sorts_them():
    rng = np.random.default_rng(4)
    for trial in range(200):
        n = int(rng.integers(0, 30))
        peaks = ffi.new("mgw_scan_peak[]", max(n, 1))
        power = rng.choice([1.0, 2.0, 3.0, 5.0], n) if trial % 2 else rng.random(n)
        line = rng.random(n) < 0.3
        for k in range(n):
            peaks[k].power, peaks[k].line, peaks[k].bin, peaks[k].chosen = power[k], int(line[k]), k, 1
        most = int(rng.integers(0, 6))
        got = lib.mgw_scan_choose(peaks, n, most)
        modes = [k for k in range(n) if not line[k]]
        want = set(sorted(modes, key=lambda k: (-power[k], k))[:most or len(modes)])
        assert got == len(want) and {k for k in range(n) if peaks[k].chosen} == want
    assert lib.mgw_scan_choose(ffi.NULL, 0, 1) == 0


def test_cycles_beyond_what_a_tune_request_carries_are_capped_there(recording_buses):
    """Two strong modes 2.7 % apart near 200 Hz: the separation rule asks more cycles than
    TuneRequest.Cycles holds (65.535), and the filter still fits there; the node configures
    them at 65.535, so that the accelerator can build the filter the estimator assumes."""
    request = ScanRequest.checked(FS, 60.0, (150.0, 300.0))
    n = len(request.frequencies)
    power, envelope = scan_spectrum(n, [(20.0, 300.0, 0.4, None), (22.0, 200.0, 0.4, None)])
    found = scan_oracle.peaks(request.lo_hz, request.seconds, power, envelope)
    lines = [_Line(f, power[k], "mode") for k, f, _, line in found if not line]
    want = separation_oracle.separating_configs(TEMPLATE, _Report(tuple(lines), (), ()))
    assert len(want) == 2 and min(c.cycles for c in want) > 66.0
    node, bus, clock, _ = make_node(recording_buses, ScanPlan(request, scan_id=1, timeout=40.0))
    node.configure(clock())
    feed_bins(node, clock, power, envelope)
    assert [c.cycles for c in node.configs] == [65.535, 65.535]
    assert [f.signals["Cycles"] for f in decoded(bus) if f.name == "TuneRequest"] == [65.535, 65.535]


def test_a_scanner_started_again_scans_afresh_and_its_e2e_counts_reach_the_node(recording_buses):
    node, bus, clock, _ = make_node(recording_buses)
    node.configure(clock())
    power, envelope = scan_spectrum(N, [(130.0, 500.0, 0.7, 0.05)])  # a line only: no mode
    bad = Encoder().scan_bin(5, 1.0, 0.5, last=False)
    bad.data[0] ^= 0xFF
    node.handle(bad)
    with pytest.raises(ConfigureError, match="found no mode"):
        feed_bins(node, clock, power, envelope)
    assert node.e2e_totals().wrong_crc == 1 and node.stats.rejected_frames == 0  # the scanner's, in the totals
    c = node.scanner.c
    assert c.complete and c.stats.bins == N
    assert lib.mgw_scanner_start(c, 0) == lib.MGW_SCANNER_OK  # again: every bin missing, none held
    assert not c.complete and c.stats.bins == 0 and all(math.isnan(v) for v in node.scanner.bins[0])
    enc = Encoder()
    for k in range(N):  # the same sender as feed_bins': its alive counter goes on
        enc.scan_bin(k, 1.0, 0.5, last=False)
    results = [lib.mgw_scanner_bin(c, bytes(enc.scan_bin(k, float(power[k]), float(envelope[k]), k == N - 1).data),
                                   8, 1000 + k) for k in range(N)]
    assert results == [lib.MGW_SCANNER_OK] * (N - 1) + [lib.MGW_SCANNER_COMPLETE]
    # the scanner's own checks: a retry the doubling would overflow, a scanner never initialised
    cfg = ffi.new("mgw_scanner_config *")
    lib.mgw_scanner_config_default(cfg, REQUEST.lo_hz, REQUEST.hi_hz, REQUEST.seconds)
    cfg.retry = 1 << 30
    args = (ffi.new("mgw_real[]", N), ffi.new("mgw_real[]", N), N, ffi.new("mgw_scan_peak[]", N), ffi.new("mgw_line[]", N), N)
    assert lib.mgw_scanner_init(ffi.new("mgw_scanner *"), cfg, *args) == lib.MGW_SCANNER_ERR_CONFIG
    fresh = ffi.new("mgw_scanner *")
    assert lib.mgw_scanner_start(fresh, 0) == lib.MGW_SCANNER_ERR_NULL


def test_the_node_refuses_a_scanner_not_initialised_and_a_monitor_of_several_sensors(recording_buses):
    node, _, _, _ = make_node(recording_buses)
    gw = ffi.new("mgw_gateway *")
    gw.cfg.acquire = 1
    assert lib.mgw_gateway_init_scan(gw, ffi.new("mgw_scanner *")) == lib.MGW_CHANNEL_ERR_CONFIG
    gcfg = ffi.new("mgw_gateway_config *")
    lib.mgw_gateway_config_default(gcfg, 2)
    gcfg.flutter = 1
    gcfg.flutter_cfg.sensors = 2
    ch = ffi.new("mgw_channel[]", 2)
    from gateway.channel import channel_config

    cc = ffi.new("mgw_channel_config[]", 2)
    for m in range(2):
        channel_config(TEMPLATE.with_f0(10.0 + 5 * m), m, cfg=cc + m)
    rows = ffi.new("mgw_channel_row[]", lib.mgw_gateway_rows_per_call(64, 2))
    frames = ffi.new("mgw_channel_frame[]", lib.mgw_gateway_frames_per_call(64, 2))
    args = (ffi.new("mgw_gateway *"), gcfg, ch, cc, rows, len(rows), frames, len(frames))
    assert lib.mgw_gateway_init(*args) == lib.MGW_CHANNEL_ERR_CONFIG
    gcfg.flutter_cfg.sensors = 1
    assert lib.mgw_gateway_init(*args) == lib.MGW_CHANNEL_OK
