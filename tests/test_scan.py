"""`run --mode auto`: the accelerator's scan (ScanRequest / ScanBin) and the modes found in it.

Oracles: a direct numpy convolution with complex Morlet taps written here (for the emulator's
PyWavelets bank), sinusoids and white noise of known power and envelope, the simulated chain's
truth (for the peaks), and the offline tracker (for the HIL loop's rows)."""

from __future__ import annotations

import gc
import math
import threading
import time

import can
import numpy as np
import pytest

from firmware_sim.accelerator import Accelerator, AcceleratorNode, signal_blocks
from firmware_sim.plants import simulate
from firmware_sim.scan_bank import scan
from gateway.cli import main
from gateway.config import TrackerConfig
from gateway.errors import UsageError
from gateway.protocol import Decoder, Encoder, message_specs
from gateway.results import read_results
from gateway.scan import (BINS_PER_OCTAVE, MAX_BINS, SCAN_CYCLES, ScanRequest, bin_frequencies, modes_from_scan,
                          scan_over_bus)

from hil_common import assert_loop_matches_offline, offline_rows

FS = 1000.0


def oracle_power(x, fs, f):
    """Mean square of x's component at f through a complex Morlet of SCAN_CYCLES cycles, unit
    gain at f, by direct convolution; and its envelope statistic."""
    sigma = SCAN_CYCLES * fs / (2 * math.pi * f)  # envelope std in samples
    k = np.arange(-int(math.ceil(3 * sigma)), int(math.ceil(3 * sigma)) + 1)
    env = np.exp(-0.5 * (k / sigma) ** 2)
    taps = env * np.exp(2j * np.pi * f * k / fs) / env.sum()
    c = np.convolve(x, taps, mode="valid")
    a = np.abs(c) ** 2
    return 2 * a.mean(), (a * a).mean() / a.mean() ** 2 - 1  # a real cos A: |c|^2 = A^2 / 4


def test_the_bins_are_on_the_dbc_s_grid():
    f = bin_frequencies(1.0, 2.0)
    assert len(f) == BINS_PER_OCTAVE + 1 and f[0] == 1.0 and f[-1] == pytest.approx(2.0)
    assert np.allclose(f[1:] / f[:-1], 2 ** (1 / BINS_PER_OCTAVE))
    assert MAX_BINS == 2 ** message_specs()["ScanBin"].message.get_signal_by_name("Bin").length
    assert len(bin_frequencies(1.0, 1.999)) == BINS_PER_OCTAVE  # at most HiHz


def test_the_bank_measures_power_and_envelope_as_a_direct_convolution():
    rng = np.random.default_rng(1)
    t = np.arange(60000) / FS
    freqs = np.array([4.0, 10.0, 10.3, 25.0, 90.0])
    noise = rng.standard_normal(t.size)
    power, envelope = scan(noise, FS, freqs)
    for f, p, g in zip(freqs, power, envelope):
        p_o, g_o = oracle_power(noise, FS, f)
        assert p == pytest.approx(p_o, rel=0.04), f  # PyWavelets' differenced integral: 3 % low at 90 Hz
        assert g == pytest.approx(g_o, abs=0.02), f
    # white noise of variance 1: 2 x (two-sided PSD 1 / fs) x the filter's noise bandwidth
    # sqrt(pi) f / cycles; and a Gaussian envelope; on average over the bins (each is random)
    many = bin_frequencies(10.0, 90.0)
    p_many, g_many = scan(noise, FS, many)
    assert abs(np.mean(p_many / (2 * np.sqrt(np.pi) * many / SCAN_CYCLES / FS)) - 1) < 0.08
    assert abs(np.mean(g_many) - 1) < 0.15
    tone = 1.5 * np.cos(2 * np.pi * 10.0 * t + 0.3)
    power, envelope = scan(tone, FS, freqs)
    assert power[1] == pytest.approx(1.5 ** 2 / 2, rel=1e-3)  # a sinusoid's mean square
    assert envelope[1] < 0.01 and power[0] < 1e-6 * power[1]
    assert power[2] == pytest.approx(oracle_power(tone, FS, 10.3)[0], rel=0.03)  # 3 % off: its flank


@pytest.fixture(scope="module")
def chain_harmonic():
    return [simulate("chain-harmonic", seed=s, duration=60.0) for s in (0, 1)]


def test_the_scan_finds_the_chain_s_modes_and_flags_its_lines(chain_harmonic):
    for sim in chain_harmonic:
        request = ScanRequest.checked(sim.fs, 60.0, None)
        report = modes_from_scan(request, sim.fs, *scan(sim.signal, sim.fs, request.frequencies))
        truth = sim.truth_freq[0]
        assert len(report.modes) == len(truth)
        assert np.allclose([m.freq_hz for m in report.modes], truth, rtol=0.02)
        assert sorted(round(h.freq_hz) for h in report.harmonics) == [24, 48]
        assert [c.kind for c in report.rejected] == ["harmonic", "harmonic"]
        two = modes_from_scan(request, sim.fs, *scan(sim.signal, sim.fs, request.frequencies), n_modes=2)
        strongest = sorted(report.modes, key=lambda m: -m.power)[:2]
        assert [m.freq_hz for m in two.modes] == sorted(m.freq_hz for m in strongest)
        assert sum(c.kind == "limit" for c in two.rejected) == 3


def test_noise_has_no_mode():
    x = np.random.default_rng(5).standard_normal(60000)
    request = ScanRequest.checked(FS, 60.0, None)
    report = modes_from_scan(request, FS, *scan(x, FS, request.frequencies))
    assert report.modes == () and report.harmonics == ()


@pytest.mark.parametrize("seconds, band, message", [
    (0.0, None, "--acquire-seconds must be in"),
    (700.0, None, "--acquire-seconds must be in"),
    (60.0, (0.5, 40.0), "reaches down to 1.91 Hz"),
    (60.0, (2.0, 450.0), "covers up to 400 Hz"),
    (60.0, (40.0, 20.0), "low end must be below"),
    (600.0, (0.2, 400.0), "more than the 512"),
])
def test_impossible_scans_are_refused_before_anything_is_sent(seconds, band, message):
    with pytest.raises(UsageError, match=message):
        ScanRequest.checked(FS, seconds, band)


def test_scan_frames_round_trip_through_the_codec():
    enc, dec = Encoder(), Decoder()
    r = dec.decode(enc.scan_request(17, 1.234, 400.0, 60.0))
    assert r.ok and r.name == "ScanRequest"
    assert (r.signals["ScanId"], r.signals["LoHz"], r.signals["HiHz"], r.signals["Seconds"]) == (1, 1.23, 400.0, 60.0)
    b = dec.decode(enc.scan_bin(300, 2.5e-7, 1.0, last=True))
    assert b.ok and b.signals["Bin"] == 300 and b.signals["Last"] == 1
    assert b.signals["Envelope"] == pytest.approx(1.0) and b.signals["Power"] == pytest.approx(2.5e-7, rel=1e-7)
    for bad in ((1, float("nan"), 0.5), (1, 1.0, 1.7), (512, 1.0, 0.5)):  # the sender clips the envelope
        with pytest.raises(ValueError):
            enc.scan_bin(*bad, last=False)


def _accelerator(bus_name, x, **kw):
    bus = can.Bus(interface="virtual", channel=bus_name)
    return bus, AcceleratorNode(bus, Accelerator(FS, None), signal_blocks(x, 50), **kw)


@pytest.mark.virtual
def test_a_repeated_request_is_answered_again_without_a_new_scan(chain_harmonic):
    x = chain_harmonic[0].signal
    a_bus, node = _accelerator("scan-repeat", x, record=x)
    with can.Bus(interface="virtual", channel="scan-repeat") as g:
        thread = threading.Thread(target=node.await_configuration, daemon=True)
        thread.start()
        request = ScanRequest.checked(FS, 30.0, (4.0, 40.0))
        first = scan_over_bus(g, request, timeout=30.0, scan_id=3)
        second = scan_over_bus(g, request, timeout=30.0, scan_id=3, counter=first[2])  # one sender's count
        node.stop()
        thread.join(10)
    a_bus.shutdown()
    assert node.stats.scans == 1
    assert np.array_equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    want = scan(x[:30000], FS, request.frequencies)
    assert np.array_equal(first[0], np.float32(want[0]).astype(float))  # float32 on the wire
    assert np.allclose(first[1], np.clip(want[1], 0, 1.023), atol=5e-4)


@pytest.mark.virtual
def test_run_mode_auto_scans_configures_and_tracks_as_offline(tmp_path, chain_harmonic, capsys):
    """The whole loop on one virtual bus: `run --mode auto` (a thread) against `emulate
    --input` waiting for its configuration; the modes it prints are the chain's, and its rows
    are the offline tracker's with the printed frequencies and cycles."""
    sim = chain_harmonic[1]
    x = tmp_path / "x.npy"
    np.save(x, sim.signal)
    out = tmp_path / "auto.csv"
    bus = "virtual:scan-run-auto"
    result = {}

    def gateway():
        result["rc"] = main(["run", "--bus", bus, "--mode", "auto", "--acquire-seconds", "60", "--memory", "10",
                             "--fs", "1000", "--idle-timeout", "30", "--out", str(out)])

    thread = threading.Thread(target=gateway, daemon=True)
    with can.Bus(interface="virtual", channel=bus.split(":", 1)[1]) as probe:
        thread.start()
        deadline = time.monotonic() + 30.0
        while (m := probe.recv(0.1)) is None or m.arbitration_id != message_specs()["ScanRequest"].message.frame_id:
            assert time.monotonic() < deadline and thread.is_alive(), "the gateway sent no ScanRequest"
    try:
        rc = main(["emulate", "--bus", bus, "--input", str(x), "--fs", "1000", "--max-ahead", "0",
                   "--ahead-timeout", "30"])
    finally:
        thread.join(timeout=300.0)
        gc.unfreeze()
    assert rc == 0 and result.get("rc") == 0
    text = capsys.readouterr()
    assert " 0 flow stalls" in text.err
    lines = text.out.splitlines()
    assert any(line.startswith("scan: 60 s") for line in lines)
    assert sorted(round(float(line.split()[1])) for line in lines if line.startswith("  harmonic: ")) == [24, 48]
    tracked = [line for line in lines if line.startswith("  tracked with ")][0][len("  tracked with "):]
    pairs = [p.split(" Hz / ") for p in tracked[:-len(" cycles")].split(", ")]
    configs = [TrackerConfig(fs=FS, f0=float(f), cycles=float(c), memory=10.0) for f, c in pairs]
    assert np.allclose([c.f0 for c in configs], sim.truth_freq[0], rtol=0.02)
    assert min(c.cycles for c in configs[1:]) > 5.0  # the modes beside others got narrower filters
    rows = read_results(str(out))
    assert_loop_matches_offline(rows, offline_rows(sim.signal, FS, configs))


@pytest.mark.virtual
def test_run_mode_auto_without_a_scanning_accelerator_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "none.csv"
    rc = main(["run", "--bus", "virtual:scan-nobody", "--mode", "auto", "--acquire-seconds", "10",
               "--idle-timeout", "0.5", "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no ScanBin came within 17.5 s" in err[0], err
    assert not out.exists()
    rc = main(["run", "--bus", "virtual:scan-nobody", "--mode", "5", "--pair", "auto", "--out", str(out)])
    assert rc == 2 and "--pair auto takes the two strongest modes of the accelerator's scan: give it with " \
                       "--mode auto" in capsys.readouterr().err


@pytest.mark.virtual
def test_from_bus_the_scan_waits_for_the_daq_s_samples_and_loses_none():
    """--from-bus: the DAQ's RawSample frames are scanned as they come, then, after the
    configuration, all of them are filtered from sample 0."""
    rng = np.random.default_rng(8)
    t = np.arange(20000) / FS
    x = np.float32(np.cos(2 * np.pi * 40.0 * t) + 0.1 * rng.standard_normal(t.size)).astype(float)
    request = ScanRequest.checked(FS, 20.0, (25.0, 60.0))
    gw_enc, daq_enc, decoder = Encoder(), Encoder(), Decoder()
    with can.Bus(interface="virtual", channel="scan-from-bus") as daq, \
            can.Bus(interface="virtual", channel="scan-from-bus") as gw, \
            can.Bus(interface="virtual", channel="scan-from-bus") as node_bus:
        gw.send(gw_enc.scan_request(2, request.lo_hz, request.hi_hz, request.seconds))
        for i, v in enumerate(x):
            daq.send(daq_enc.raw_sample(i, v))
        gw.send(gw_enc.tune_request(0, 40.0, 3.0, request_id=0))
        gw.send(gw_enc.status("GATEWAY", 2, 0))
        daq.send(daq_enc.status("DAQ", len(x), 0, end_of_stream=True))
        node = AcceleratorNode(node_bus, Accelerator(FS, None), source=None, daq_timeout=2.0)
        stats = node.run()
        frames = []
        while (m := gw.recv(0.3)) is not None:
            frames.append(decoder.decode(m))
    bins = [f for f in frames if f.name == "ScanBin"]
    assert stats.scans == 1 and len(bins) == len(request.frequencies) and bins[-1].signals["Last"] == 1
    want = scan(x, FS, request.frequencies)[0]
    assert np.array_equal([b.signals["Power"] for b in bins], np.float32(want).astype(float))
    report = modes_from_scan(request, FS, [b.signals["Power"] for b in bins], [b.signals["Envelope"] for b in bins])
    assert report.modes == () and [round(h.freq_hz, 1) for h in report.harmonics] == [40.0]
    assert stats.samples == len(x) and stats.raw_gaps == 0
    outs = [f.samples[0] for f in frames if f.name == "FilteredSample"]
    expected = Accelerator(FS, [40.0]).push(x)
    assert [i for i, _ in outs] == [e.index for e in expected]


def test_default_bands_fit_the_wire_and_the_bin_count():
    for fs in (1234.5678, 1000.04, 999.99, 200.0):
        r = ScanRequest.checked(fs, 120.0, None)
        assert r.hi_hz <= 0.4 * fs and round(r.hi_hz * 100) == r.hi_hz * 100
    wide = ScanRequest.checked(10000.0, 600.0, None)  # 0.19 .. 655 Hz would be 563 bins: the top 512
    assert len(wide.frequencies) <= MAX_BINS and wide.hi_hz == 655.35
    with pytest.raises(UsageError, match="--acquire-seconds 2: its scan reaches down to"):
        ScanRequest.checked(100.0, 2.0, None)
    with pytest.raises(UsageError, match="two finite"):
        ScanRequest.checked(FS, 60.0, (float("nan"), 40.0))
    with pytest.raises(UsageError, match="a peak needs three"):
        ScanRequest.checked(FS, 60.0, (20.0, 20.3))


@pytest.mark.virtual
def test_another_band_under_the_same_scan_id_is_scanned_again_and_a_short_record_is_refused(chain_harmonic):
    x = chain_harmonic[0].signal  # 60 s
    a_bus, node = _accelerator("scan-rescan", x, record=x)
    with can.Bus(interface="virtual", channel="scan-rescan") as g:
        thread = threading.Thread(target=node.await_configuration, daemon=True)
        thread.start()
        first = ScanRequest.checked(FS, 30.0, (4.0, 40.0))
        other = ScanRequest.checked(FS, 30.0, (20.0, 80.0))
        p1, _, counter = scan_over_bus(g, first, timeout=30.0, scan_id=5)  # one gateway: its count goes on
        p2, _, counter = scan_over_bus(g, other, timeout=30.0, scan_id=5, counter=counter)
        assert len(p2) == len(other.frequencies) != len(p1)
        assert np.array_equal(p2, np.float32(scan(x[:30000], FS, other.frequencies)[0]).astype(float))
        with pytest.raises(UsageError, match="no ScanBin came"):
            scan_over_bus(g, ScanRequest.checked(FS, 90.0, (4.0, 40.0)), timeout=3.0, counter=counter)  # 90 s of 60
        node.stop()
        thread.join(10)
    a_bus.shutdown()
    assert node.stats.scans == 2 and node.stats.scans_refused == 1


@pytest.mark.virtual
def test_the_configuration_timeout_starts_again_after_a_scan(chain_harmonic):
    """An accelerator waits ``configure_timeout`` for the gateway's start-up requests from
    its answer to the scan on, not from its start."""
    x = chain_harmonic[0].signal
    a_bus, node = _accelerator("scan-deadline", x, record=x, configure_timeout=3.0)
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("ok", node.await_configuration()), daemon=True)
    with can.Bus(interface="virtual", channel="scan-deadline") as g:
        thread.start()
        time.sleep(2.0)
        scan_over_bus(g, ScanRequest.checked(FS, 30.0, (4.0, 40.0)), timeout=30.0)
        time.sleep(1.5)  # 3.5 s and more after the accelerator started, 1.5 s after its answer
        enc = Encoder()
        g.send(enc.tune_request(0, 10.0, 3.0, request_id=0))
        g.send(enc.status("GATEWAY", 1, 0))
        thread.join(10)
    a_bus.shutdown()
    assert result.get("ok") is True and node.stats.configured_modes == 1


class _FailingBus:
    def send(self, msg):
        pass

    def recv(self, timeout=None):
        raise can.CanOperationError("adapter unplugged")


def test_a_bus_that_fails_during_the_scan_is_one_line():
    with pytest.raises(UsageError, match="the bus failed during the accelerator's scan: adapter unplugged"):
        scan_over_bus(_FailingBus(), ScanRequest.checked(FS, 30.0, (4.0, 40.0)), timeout=5.0)
