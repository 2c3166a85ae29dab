"""The emulated FPGA accelerator: its filters, decimation, retune protocol, CAN node and SLCAN pty.

Reference values come from the definitions (PyWavelets' cmor, np.convolve / lfilter); one
test also cross-checks against the gateway's own numpy reference.
"""

import bisect
import math
import os
import select
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
import pywt
import scipy.signal

from firmware_sim.accelerator import (
    Accelerator,
    AcceleratorNode,
    TuneRejected,
    morlet_bandwidth,
    morlet_half_length,
    morlet_taps,
    signal_blocks,
)
from firmware_sim.slcan_device import SlcanDevice
from gateway.protocol import AckStatus, Decoder, Encoder

FS = 1000.0
ROOT = Path(__file__).resolve().parents[1]


def noise(n, seed=0):
    return np.random.default_rng(seed).standard_normal(n)


def causal_fir(taps, x):
    """y[t] = sum_j taps[j] x[t - j], zeros before x[0]."""
    return np.convolve(x, taps)[: len(x)]


def expected_parallel(estimator, fs, fw, cycles, d):
    n = 2 * math.ceil(3 * cycles * fs / (2 * math.pi * fw)) + 1
    q = math.ceil((n + 2 * d - 1) / d)
    return q + 3 if estimator == "riv" else 2


def push_blocks(acc, x, sizes):
    """Push ``x`` in blocks of the given sizes (cycled); all events."""
    events, start, k = [], 0, 0
    while start < len(x):
        events += acc.push(x[start : start + sizes[k % len(sizes)]])
        start += sizes[k % len(sizes)]
        k += 1
    return events


@pytest.fixture
def channel():
    """A python-can virtual channel private to one test."""
    return f"test-accel-{uuid.uuid4().hex}"


def drain(bus, timeout=0.2, limit_s=10.0):
    """Every message the bus has, until it is quiet for ``timeout`` s (at most ``limit_s``)."""
    out, deadline = [], time.monotonic() + limit_s
    while time.monotonic() < deadline and (msg := bus.recv(timeout)) is not None:
        out.append(msg)
    return out


# ----------------------------------------------------------------------------- filters
@pytest.mark.parametrize("fs,fw,cycles", [(1000.0, 10.0, 3.0), (1000.0, 37.5, 5.0), (256.0, 9.1, 2.0)])
def test_taps_are_pywavelets_cmor_up_to_normalisation(fs, fw, cycles):
    b = morlet_bandwidth(cycles)
    half = morlet_half_length(fs, fw, cycles)
    assert half == math.ceil(3 * cycles * fs / (2 * math.pi * fw))
    wavelet = pywt.ContinuousWavelet(f"cmor{b!r}-1.0")
    scale = fs / fw
    wavelet.lower_bound, wavelet.upper_bound = -half / scale, half / scale
    psi, u = wavelet.wavefun(length=2 * half + 1)
    assert np.allclose(u, (np.arange(2 * half + 1) - half) / scale, rtol=0, atol=1e-6)
    taps = morlet_taps(fs, fw, cycles)
    assert len(taps) == 2 * half + 1
    ok = np.abs(psi.real) > 1e-3 * np.abs(psi).max()
    ratio = taps[ok] / psi.real[ok]
    assert np.allclose(ratio, ratio[0], rtol=1e-4)  # PyWavelets keeps B and the grid in float32
    fresh = pywt.ContinuousWavelet(f"cmor{b!r}-1.0")
    assert pywt.scale2frequency(fresh, scale) * fs == pytest.approx(fw)


@pytest.mark.parametrize("fw,cycles", [(5.0, 3.0), (10.0, 3.0), (40.0, 6.0)])
def test_unit_gain_at_centre_frequency(fw, cycles):
    taps = morlet_taps(FS, fw, cycles)
    k = np.arange(len(taps)) - len(taps) // 2
    assert abs(np.sum(taps * np.exp(-2j * np.pi * fw * k / FS))) == pytest.approx(1.0, rel=1e-12)
    assert np.array_equal(taps, taps[::-1])  # linear phase: zero delay about the centre tap
    assert abs(np.sum(taps * np.exp(-2j * np.pi * 3 * fw * k / FS))) < 5e-3


def test_agrees_with_the_gateway_reference():
    """Independent implementation, same numbers: taps, decimation, parallel instants."""
    from gateway.config import ESTIMATORS, TrackerConfig
    from gateway.reference import Mode, history_needed, wavelet_taps

    for estimator in ("riv", "ls"):
        acc = Accelerator(FS, [10.0, 23.0], cycles=4.0, samples_per_period=6.0, estimator=estimator)
        for mode, f0 in enumerate((10.0, 23.0)):
            cfg = TrackerConfig(fs=FS, f0=f0, cycles=4.0, samples_per_period=6.0, estimator=estimator)
            ref = Mode(cfg)
            assert acc.decimation(mode) == cfg.decimation
            assert np.allclose(acc.filter(mode).taps, wavelet_taps(FS, f0, 4.0), rtol=1e-12, atol=1e-15)
            for fw in (0.8 * f0, f0, 1.37 * f0):
                assert acc.parallel_instants(mode, fw, 4.0) == history_needed(
                    ESTIMATORS[estimator], ref.ma_order(fw))


# ----------------------------------------------------------------------------- decimation
def test_first_output_after_input_d_minus_1_whatever_the_blocks():
    acc = Accelerator(FS, [10.0, 40.0])
    d0, d1 = acc.decimation(0), acc.decimation(1)
    assert (d0, d1) == (13, 3)  # floor(1000 / (8 f0) + 0.5)
    x = noise(600)
    whole = acc.push(x)
    for mode, d in ((0, d0), (1, d1)):
        assert [e.index for e in whole if e.mode == mode] == list(range(d - 1, 600, d))
    blocks = push_blocks(Accelerator(FS, [10.0, 40.0]), x, [1, 7, 11, 2, 30])
    assert blocks == whole
    assert [(e.index, e.mode) for e in whole] == sorted((e.index, e.mode) for e in whole)


def test_outputs_are_the_convolution_at_the_decimated_instants():
    x = noise(4000, seed=2)
    acc = Accelerator(FS, [9.0, 31.0], cycles=3.5)
    events = push_blocks(acc, x, [13, 5, 64])
    for mode in (0, 1):
        d, taps = acc.decimation(mode), acc.filter(mode).taps
        got = np.array([e.value for e in events if e.mode == mode])
        assert np.allclose(got, causal_fir(taps, x)[d - 1 :: d], rtol=1e-12, atol=1e-12)
        assert np.allclose(got, scipy.signal.lfilter(taps, 1.0, x)[d - 1 :: d], rtol=1e-10, atol=1e-12)
        assert all(e.tune_id == 0 and not e.pending for e in events if e.mode == mode)


def test_rejects_non_finite_input_and_bad_configuration():
    acc = Accelerator(FS, [10.0])
    with pytest.raises(ValueError):
        acc.push([0.0, float("nan")])
    for bad in ({"modes": []}, {"modes": [600.0]}, {"modes": [10.0], "estimator": "x"},
                {"modes": [0.05]}):  # 0.05 Hz needs more taps than the filter memory
        with pytest.raises(ValueError):
            Accelerator(FS, **bad)


# ----------------------------------------------------------------------------- retune
@pytest.mark.parametrize("estimator", ["riv", "ls"])
def test_tune_runs_exactly_n_parallel_outputs_then_only_the_new_filter(estimator):
    x = noise(6000, seed=4)
    acc = Accelerator(FS, [10.0, 20.0], estimator=estimator)
    d = acc.decimation(0)
    head = 1003  # a block boundary that is not a decimated instant
    before = acc.push(x[:head])
    effective = acc.tune(0, 12.5, 4.0, request_id=13)
    assert effective == 1013  # next instant: the first 13 k - 1 >= 1003
    assert effective == acc.next_instant(0)
    n = acc.parallel_instants(0, 12.5, 4.0)
    assert n == expected_parallel(estimator, FS, 12.5, 4.0, d)
    after = push_blocks(acc, x[head:], [17, 250])
    old_taps, new_taps = morlet_taps(FS, 10.0, 3.0), morlet_taps(FS, 12.5, 4.0)
    old_y, new_y = causal_fir(old_taps, x), causal_fir(new_taps, x)

    mode0 = [e for e in before + after if e.mode == 0]
    instants = list(range(d - 1, len(x), d))
    parallel = instants[instants.index(effective) : instants.index(effective) + n]
    for t in instants:
        at_t = [e for e in mode0 if e.index == t]
        if t < effective:
            assert [(e.tune_id, e.pending) for e in at_t] == [(0, False)]
            assert at_t[0].value == pytest.approx(old_y[t], abs=1e-12)
        elif t in parallel:
            assert [(e.tune_id, e.pending) for e in at_t] == [(0, False), (13 % 8, True)]
            assert at_t[0].value == pytest.approx(old_y[t], abs=1e-12)
            assert at_t[1].value == pytest.approx(new_y[t], abs=1e-12)
        else:
            assert [(e.tune_id, e.pending) for e in at_t] == [(5, False)]
            assert at_t[0].value == pytest.approx(new_y[t], abs=1e-12)
    assert sum(e.pending for e in mode0) == n
    # The other mode does not notice.
    mode1 = [e for e in before + after if e.mode == 1]
    assert [e.value for e in mode1] == pytest.approx(
        list(causal_fir(morlet_taps(FS, 20.0, 3.0), x)[acc.decimation(1) - 1 :: acc.decimation(1)]))


def test_tune_on_a_decimated_instant_boundary_and_rejections():
    acc = Accelerator(FS, [10.0])
    acc.push(noise(13))  # inputs 0..12: instant 12 done, next is 25
    assert acc.tune(0, 11.0, 3.0, request_id=1) == 25
    with pytest.raises(TuneRejected) as busy:
        acc.tune(0, 12.0, 3.0, request_id=2)
    assert busy.value.status == AckStatus.REJECTED_BUSY
    for mode, freq, cycles in ((1, 10.0, 3.0), (0, 500.0, 3.0), (0, 10.0, 0.0), (0, 0.01, 3.0)):
        with pytest.raises(TuneRejected) as bad:
            acc.tune(mode, freq, cycles, request_id=3)
        assert bad.value.status == AckStatus.REJECTED_OUT_OF_RANGE
    n = acc.parallel_instants(0, 11.0, 3.0)
    events = acc.push(noise(13 * (n + 2)))
    assert sum(e.pending for e in events) == n
    assert acc.filter(0, pending=True) is None and acc.filter(0).freq_hz == 11.0
    assert acc.tune(0, 12.0, 3.0, request_id=2) > 0  # free again after the transition


# ----------------------------------------------------------------------------- CAN node
def decode_all(messages):
    decoder = Decoder()
    frames = [decoder.decode(m) for m in messages]
    assert all(f.ok for f in frames), [f.detail or f.e2e for f in frames if not f.ok][:3]
    return frames


def classic_outputs(frames):
    return [(f.mode, f.samples[0][0], f.samples[0][1], f.signals["TuneId"], bool(f.signals["Pending"]))
            for f in frames if f.name == "FilteredSample"]


def f32(values):
    return np.asarray(values, dtype=np.float32).astype(np.float64)


def expected_with_tune(x, block, tune_after_block, tune):
    """Outputs of the pure accelerator with ``tune`` applied after ``tune_after_block`` blocks."""
    acc = Accelerator(FS, [10.0, 25.0])
    events, effective = [], None
    for k, b in enumerate(signal_blocks(x, block)):
        events += acc.push(b)
        if k == tune_after_block:
            effective = acc.tune(*tune)
    return events, effective


def assert_classic_outputs_are(frames, events):
    """The FilteredSample frames carry exactly ``events`` (values rounded to float32)."""
    got = classic_outputs(frames)
    assert [g[:2] + g[3:] for g in got] == [(e.mode, e.index, e.tune_id, e.pending) for e in events]
    assert np.array_equal([g[2] for g in got], f32([e.value for e in events]))


def test_node_on_a_virtual_bus(channel):
    x = noise(3000, seed=5)
    with can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as gateway, \
            can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as node_bus:
        gateway.send(Encoder().tune_request(0, 11.0, 3.0, request_id=42))  # read after block 0
        node = AcceleratorNode(node_bus, Accelerator(FS, [10.0, 25.0]), signal_blocks(x, 50))
        stats = node.run()
        frames = decode_all(drain(gateway))
    events, effective = expected_with_tune(x, 50, 0, (0, 11.0, 3.0, 42))
    assert_classic_outputs_are(frames, events)
    acks = [f.signals for f in frames if f.name == "TuneAck"]
    assert acks == [{"CRC": acks[0]["CRC"], "Counter": 0, "Mode": 0, "RequestId": 42,
                     "EffectiveIndex": effective, "AckStatus": 0}]
    assert effective == 51  # first instant after input 49: 13 k - 1
    beats = [f for f in frames if f.name == "Heartbeat"]
    assert len(beats) == 3000 // 100 + 3 and all(b.signals["Node"] == 2 for b in beats)
    assert [b.signals["EndOfStream"] for b in beats] == [0] * 30 + [1] * 3  # the last one three times
    assert frames[-1] is beats[-1]
    assert beats[-1].signals["FramesSent"] == len(frames) - 1 == stats.outputs + 1 + 32
    assert stats.tunes_applied == 1 and stats.samples == 3000


def test_node_answers_a_resent_tune_request_again_and_changes_nothing(channel):
    """A gateway resends a TuneRequest whose TuneAck it has not seen (lost, or still queued
    behind the outputs): during the transition it started and after it, the node answers with
    the same TuneAck and neither rejects it as busy nor starts the transition again."""
    x = noise(3000, seed=5)
    enc = Encoder()  # a resend carries the next alive counter (E2E drops a repeated one)
    with can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as gateway, \
            can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as node_bus:

        def blocks():  # the node reads the bus between two blocks
            for k, block in enumerate(signal_blocks(x, 50)):
                if k in (0, 1, 40):  # read after block 0 (applied), 1 (in transition), 40 (after it)
                    gateway.send(enc.tune_request(0, 11.0, 3.0, request_id=42))
                yield block

        node = AcceleratorNode(node_bus, Accelerator(FS, [10.0, 25.0]), blocks())
        stats = node.run()
        frames = decode_all(drain(gateway))
    events, effective = expected_with_tune(x, 50, 0, (0, 11.0, 3.0, 42))
    assert_classic_outputs_are(frames, events)
    acks = [(f.signals["RequestId"], f.signals["EffectiveIndex"], f.signals["AckStatus"])
            for f in frames if f.name == "TuneAck"]
    assert acks == [(42, effective, AckStatus.APPLIED)] * 3
    assert (stats.tunes_applied, stats.tunes_repeated, stats.tunes_rejected) == (1, 2, 0)


def test_node_rejects_a_tune_request_out_of_range(channel):
    with can.Bus(interface="virtual", channel=channel) as gateway, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        gateway.send(Encoder().tune_request(3, 11.0, 3.0, request_id=7))  # no mode 3
        AcceleratorNode(node_bus, Accelerator(FS, [10.0]), signal_blocks(noise(200), 100)).run()
        frames = decode_all(drain(gateway))
    (ack,) = [f.signals for f in frames if f.name == "TuneAck"]
    assert (ack["Mode"], ack["RequestId"], ack["AckStatus"]) == (3, 7, AckStatus.REJECTED_OUT_OF_RANGE)


def test_node_fd_frames_carry_the_same_outputs(channel):
    x = noise(3000, seed=6)
    with can.Bus(interface="virtual", channel=channel) as gateway, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        gateway.send(Encoder().tune_request(1, 27.0, 3.0, request_id=9))
        AcceleratorNode(node_bus, Accelerator(FS, [10.0, 25.0]), signal_blocks(x, 50), fd=True).run()
        frames = decode_all(drain(gateway))
    fd = [f for f in frames if f.name == "FilteredSample"]
    assert all(f.message == "FilteredSampleFD" and 1 <= f.signals["Count"] <= 13 for f in fd)
    got = sorted((f.signals["Mode"], i, bool(f.signals["Pending"]), f.signals["TuneId"], v)
                 for f in fd for i, v in f.samples)
    events, _ = expected_with_tune(x, 50, 0, (1, 27.0, 3.0, 9))
    want = sorted((e.mode, e.index, e.pending, e.tune_id, float(f32([e.value])[0])) for e in events)
    assert got == want
    assert frames[-1].name == "Heartbeat" and frames[-1].signals["EndOfStream"] == 1


def test_node_filters_the_daq_stream_from_the_bus(channel):
    """RawSample frames in (one lost), a TuneRequest between two of them, DAQ end of stream."""
    x = f32(noise(1500, seed=7))
    lost = 700
    daq_enc, gw_enc = Encoder(), Encoder()
    with can.Bus(interface="virtual", channel=channel) as daq, \
            can.Bus(interface="virtual", channel=channel) as gateway, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        for i, v in enumerate(x):
            if i != lost:
                daq.send(daq_enc.raw_sample(i, v))
            if i == 1000:
                gateway.send(gw_enc.tune_request(0, 10.5, 3.0, request_id=3))
        daq.send(daq_enc.status("DAQ", len(x), 0, end_of_stream=True))
        node = AcceleratorNode(node_bus, Accelerator(FS, [10.0]), source=None, daq_timeout=2.0)
        stats = node.run()
        frames = decode_all(drain(gateway))
    assert stats.raw_gaps == 1 and stats.samples == len(x)
    x[lost] = 0.0
    acc = Accelerator(FS, [10.0])
    events = acc.push(x[:1001])
    effective = acc.tune(0, 10.5, 3.0, 3)
    events += acc.push(x[1001:])
    (ack,) = [f.signals for f in frames if f.name == "TuneAck"]
    assert ack["EffectiveIndex"] == effective == 1013
    got = classic_outputs(frames)
    assert [g[1] for g in got] == [e.index for e in events]
    assert np.array_equal([g[2] for g in got], f32([e.value for e in events]))


def test_node_flow_control_keeps_within_the_window(channel):
    """A slow gateway answers each instant with a ModalResult pair; the node waits for it.

    The node's lead when it sent output k: k minus the answers sent before that moment
    (virtual-bus timestamps are time.time() at send).
    """
    window, block = 4, 26  # two instants of mode 0 (D = 13) per block
    x = noise(2600, seed=8)
    with can.Bus(interface="virtual", channel=channel) as gateway, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        node = AcceleratorNode(node_bus, Accelerator(FS, [10.0]), signal_blocks(x, block),
                               max_ahead=window, ahead_timeout=5.0)
        runner = threading.Thread(target=node.run)
        runner.start()
        decoder, enc, sent_at, answered_at, done = Decoder(), Encoder(), [], [], False
        deadline = time.monotonic() + 10.0
        while not done and time.monotonic() < deadline:
            msg = gateway.recv(0.5)
            if msg is None:
                continue
            frame = decoder.decode(msg)
            if frame.name == "FilteredSample":
                sent_at.append(msg.timestamp)
                time.sleep(0.0005)  # the gateway is slower than the node
                for part in enc.modal_result(0, 10.0, 0.02, 0.01, 0.001, index=frame.samples[0][0]):
                    gateway.send(part)
                answered_at.append(time.time())
            done = frame.name == "Heartbeat" and frame.signals["EndOfStream"] == 1
        runner.join(timeout=5.0)
    assert done and not runner.is_alive()
    assert node.stats.flow_stalls == 0 and len(sent_at) == 2600 // 13
    lead = [k + 1 - bisect.bisect_left(answered_at, t) for k, t in enumerate(sent_at)]
    assert max(lead) <= window + block // 13


def test_node_realtime_paces_at_fs_and_serves_tunes_while_waiting(channel):
    with can.Bus(interface="virtual", channel=channel) as gateway, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        node = AcceleratorNode(node_bus, Accelerator(FS, [10.0]), signal_blocks(noise(300), 50),
                               realtime=True)
        runner = threading.Thread(target=node.run)
        start = time.monotonic()
        runner.start()
        time.sleep(0.12)
        gateway.send(Encoder().tune_request(0, 10.5, 3.0, request_id=1))
        runner.join(timeout=5.0)
        elapsed = time.monotonic() - start
        frames = decode_all(drain(gateway))
    assert 0.29 < elapsed < 1.0
    (ack,) = [f.signals for f in frames if f.name == "TuneAck"]
    assert 100 <= ack["EffectiveIndex"] < 300  # served mid-stream, at a block boundary


def test_node_flow_control_times_out_without_a_gateway(channel):
    with can.Bus(interface="virtual", channel=channel) as node_bus:
        node = AcceleratorNode(node_bus, Accelerator(FS, [10.0]), signal_blocks(noise(600), 120),
                               max_ahead=5, ahead_timeout=0.05)
        start = time.monotonic()
        stats = node.run()
    assert stats.samples == 600 and stats.flow_stalls >= 1
    assert time.monotonic() - start < 2.0


# ----------------------------------------------------------------------------- SLCAN device
def open_slcan(port):
    return can.Bus(interface="slcan", channel=port, bitrate=500000, sleep_after_open=0)


def recv_until(bus, predicate=lambda msg: True, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = bus.recv(0.1)
        if msg is not None and predicate(msg):
            return msg
    return None


def same_frame(a, b):
    fields = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_fd", "bitrate_switch")
    return all(getattr(a, f) == getattr(b, f) for f in fields) and bytes(a.data) == bytes(b.data)


def test_slcan_device_round_trips_frames(channel):
    with can.Bus(interface="virtual", channel=channel) as peer, \
            can.Bus(interface="virtual", channel=channel) as adapter_side, \
            SlcanDevice(adapter_side) as device:
        for session in range(2):  # the host closes the port and opens it again
            host = open_slcan(device.port_name)
            try:
                assert device.wait_opened(2.0) and device.bitrate == 500000
                assert host.get_version(2.0) == (10, 13)
                assert host.get_serial_number(2.0) == "MGW1"
                out = [can.Message(arbitration_id=0x080 + session, data=bytes(range(8)),
                                   is_extended_id=False),
                       can.Message(arbitration_id=0x1ABCDE0, data=b"\x01\x02", is_extended_id=True),
                       can.Message(arbitration_id=0x210, data=bytes(range(64)),
                                   is_extended_id=False, is_fd=True, bitrate_switch=True)]
                for msg in out:
                    host.send(msg)
                    got = recv_until(peer)
                    assert got is not None and same_frame(got, msg)
                for msg in out:
                    peer.send(msg)
                    got = recv_until(host)
                    assert got is not None and same_frame(got, msg)
            finally:
                host.shutdown()
            assert device.wait_closed(2.0)


def test_slcan_device_answers_commands_on_the_raw_pty(channel):
    with can.Bus(interface="virtual", channel=channel) as adapter_side, \
            SlcanDevice(adapter_side) as device:
        fd = os.open(device.port_name, os.O_RDWR | os.O_NOCTTY)
        try:
            def ask(command):
                os.write(fd, command + b"\r")
                answer, deadline = b"", time.monotonic() + 2.0
                while not answer.endswith((b"\r", b"\a")) and time.monotonic() < deadline:
                    if select.select([fd], [], [], 0.1)[0]:
                        answer += os.read(fd, 64)
                return answer

            assert ask(b"t1008" + b"00" * 8) == b"\a"  # channel closed
            assert ask(b"S6") == b"\r" and ask(b"O") == b"\r"
            assert ask(b"S4") == b"\a"  # not while open
            assert ask(b"t10") == b"\a" and ask(b"t1009" + b"00" * 9) == b"\a" and ask(b"X") == b"\a"
            assert ask(b"t7FF2ABCD") == b"z\r" and ask(b"F") == b"F00\r"
            assert ask(b"C") == b"\r" and ask(b"L") == b"\r" and ask(b"t1000") == b"\a"
            assert device.is_open
        finally:
            os.close(fd)
        assert device.wait_closed(2.0)  # the host went away without "C"


def test_slcan_device_drops_frames_when_the_host_stops_reading(channel):
    with can.Bus(interface="virtual", channel=channel) as peer, \
            can.Bus(interface="virtual", channel=channel) as adapter_side, \
            SlcanDevice(adapter_side, fifo_frames=8, write_timeout=0.01) as device:
        fd = os.open(device.port_name, os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, b"O\r")
            assert device.wait_opened(2.0)
            for k in range(8000):  # ~180 kB: more than the pty holds
                peer.send(can.Message(arbitration_id=0x200, data=k.to_bytes(8, "little"),
                                      is_extended_id=False))
            time.sleep(0.3)
            os.write(fd, b"F\r")
            received, flags, deadline = b"", [], time.monotonic() + 5.0
            while not flags and time.monotonic() < deadline:
                if select.select([fd], [], [], 0.1)[0]:
                    received += os.read(fd, 65536)
                lines = received.split(b"\r")[:-1]  # complete lines
                flags = [line for line in lines if line.startswith(b"F")]
        finally:
            os.close(fd)
    assert flags and int(flags[0][1:], 16) & 0x08  # data overrun
    frames = [line for line in lines if line.startswith(b"t200")]
    assert 0 < len(frames) < 8000 and all(len(line) == 21 for line in frames)


@pytest.mark.slcan
def test_accelerator_process_behind_slcan():
    """The node in its own process behind the SLCAN pty; this process is the gateway."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway", "emulate", "--serve-slcan", "--scenario", "rig",
         "--duration", "2", "--mode", "10"],
        stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = proc.stdout.readline()
        assert line.startswith("PORT "), line
        host = open_slcan(line.split()[1])
        decoder, end_of_stream = Decoder(), False
        try:
            deadline = time.monotonic() + 15.0
            while not end_of_stream and time.monotonic() < deadline:
                msg = host.recv(0.1)
                frame = decoder.decode(msg) if msg is not None else None
                end_of_stream = bool(frame and frame.name == "Heartbeat"
                                     and frame.signals["EndOfStream"])
        finally:
            host.shutdown()
        assert end_of_stream
        assert decoder.counters()[("FilteredSample_M00", 0)].ok == 2000 // 13
        assert decoder.totals().errors == 0
        assert proc.wait(timeout=10.0) == 0
    finally:
        proc.kill()
        proc.wait()
