"""Start-up handshake: the gateway configures the accelerator's modes before it streams.

docs/protocol.md, "Start-up configuration": the gateway sends every mode a TuneRequest with
RequestId 0 (its f0 on the 1e-4 Hz grid and its cycles), resends a missing TuneAck, and
sends Heartbeat_GATEWAY once every mode is acknowledged; an accelerator without modes
configures its filters from those requests and streams after that heartbeat. An accelerator
that already runs the requested filters acknowledges without a change, so the results stay
bit-identical to today's.
"""

from __future__ import annotations

import gc
import itertools
import os
import threading
import time

import can
import numpy as np
import pytest

from firmware_sim.accelerator import (
    Accelerator,
    AcceleratorNode,
    ConfigureTimeout,
    decimation_factor,
    signal_blocks,
)
from firmware_sim.faulty_bus import FaultConfig, FaultyBus
from firmware_sim.hil_loop import run_loop
from firmware_sim.plants import simulate
from gateway.cli import main
from gateway.config import TrackerConfig
from gateway.node import ConfigureError, GatewayNode
from gateway.protocol import AckStatus, Decoder, Encoder
from gateway.results import merge, read_results

from hil_common import assert_loop_matches_offline, offline_rows

FS = 1000.0
_ids = itertools.count()


def channel_name(tag: str) -> str:
    return f"startup-{tag}-{os.getpid()}-{next(_ids)}"


@pytest.fixture(scope="module")
def rig():
    sim = simulate("rig", duration=20.0, seed=1)
    assert sim.fs == FS
    return sim.signal


def configs_for(*f0s, memory=5.0):
    return [TrackerConfig(fs=FS, f0=f, memory=memory) for f in f0s]


def assert_rows_equal(a, b):
    assert len(a) == len(b) > 0
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def loop(signal, configs, accel_modes, wrap=None, configure_timeout=10.0, **node_kw):
    """Accelerator thread (``accel_modes`` None: configured by the gateway) and a gateway
    node on one virtual bus; ``wrap(bus)`` wraps the gateway's side (fault injection)."""
    channel = channel_name("loop")
    accel_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    inner = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    gw_bus = wrap(inner) if wrap else inner
    accel = Accelerator(FS, accel_modes, cycles=configs[0].cycles,
                        samples_per_period=configs[0].samples_per_period)
    block = min(c.decimation for c in configs)
    accel_node = AcceleratorNode(accel_bus, accel, signal_blocks(signal, block), max_ahead=0,
                                 ahead_timeout=2.0, configure_timeout=configure_timeout)
    failure = []

    def accel_thread():
        try:
            accel_node.run()
        except BaseException as exc:  # checked below
            failure.append(exc)

    thread = threading.Thread(target=accel_thread, daemon=True)
    node = GatewayNode(gw_bus, configs, **node_kw)
    thread.start()
    try:
        node.run(max_seconds=120.0)
    finally:
        accel_node.stop()
        thread.join(timeout=10.0)
        gw_bus.shutdown()
        accel_bus.shutdown()
    assert not failure, failure
    return node, accel_node, gw_bus


# ----------------------------------------------------------------------------- the loop
@pytest.mark.virtual
def test_accelerator_configured_by_the_gateway_gives_the_rows_of_a_preconfigured_one(rig):
    configs = configs_for(10.0, 23.5)
    spec = f"virtual:{channel_name('hil')}"
    gw, accel = run_loop(spec + "-a", rig, FS, configs, configured_by_gateway=True)
    ref, ref_accel = run_loop(spec + "-b", rig, FS, configs)
    assert accel.stats.configured_modes == 2 and accel.stats.configure_requests == 2
    assert ref_accel.stats.configured_modes == 0 and ref_accel.stats.tunes_unchanged == 2
    # the start-up requests changed nothing: every retune is a tune or a re-acquisition's move
    assert ref_accel.stats.tunes_applied + ref_accel.stats.rescans_moved == ref.stats.retunes
    assert gw.stats.configured and ref.stats.configured
    assert gw.stats.end_of_stream and gw.stats.e2e["lost"] == 0 and gw.stats.e2e["errors"] == 0
    assert_rows_equal(gw.rows(), ref.rows())
    assert_loop_matches_offline(merge([gw.rows()]), offline_rows(rig, FS, configs), after_scans=True)


@pytest.mark.virtual
def test_a_lost_first_tune_request_is_sent_again(rig):
    configs = configs_for(10.0)
    # tx frame 0 of the gateway is mode 0's start-up TuneRequest: dropped
    wrap = lambda bus: FaultyBus(bus, tx=FaultConfig(burst_at=(0,), burst_length=1), record=True)  # noqa: E731
    node, accel, bus = loop(rig, configs, None, wrap=wrap)
    assert bus.stats["tx"]["burst_dropped"] == 1
    assert bus.tx.offered_log[0].arbitration_id == 0x080
    assert node.stats.configure_retries >= 1 and node.stats.configured
    assert accel.stats.configured_modes == 1 and node.stats.end_of_stream
    ref, _ = run_loop(f"virtual:{channel_name('ref')}", rig, FS, configs)
    assert_rows_equal(node.rows(), ref.rows())


@pytest.mark.virtual
def test_a_lost_gateway_heartbeat_is_sent_again(rig):
    configs = configs_for(10.0)
    # tx frames: 0 the TuneRequest, 1 Heartbeat_GATEWAY after the TuneAck: dropped
    wrap = lambda bus: FaultyBus(bus, tx=FaultConfig(burst_at=(1,), burst_length=1), record=True)  # noqa: E731
    node, accel, bus = loop(rig[:5000], configs, None, wrap=wrap)
    assert bus.tx.offered_log[1].arbitration_id == 0x703 and bus.stats["tx"]["burst_dropped"] == 1
    assert node.stats.configured and node.stats.end_of_stream and accel.stats.samples == 5000


@pytest.mark.virtual
def test_an_accelerator_that_never_answers_is_a_clear_error_in_bounded_time():
    channel = channel_name("silent")
    with can.Bus(interface="virtual", channel=channel) as bus, \
            can.Bus(interface="virtual", channel=channel) as deaf:  # receives, never answers
        node = GatewayNode(bus, configs_for(10.0, 20.0), configure_timeout=1.0, idle_timeout=30.0)
        t0 = time.monotonic()
        with pytest.raises(ConfigureError, match="did not acknowledge the start-up TuneRequest of modes 0, 1"):
            node.run()
        elapsed = time.monotonic() - t0
        requests = []
        while (m := deaf.recv(0)) is not None:
            requests.append(m)
    assert 1.0 <= elapsed < 2.0
    assert {m.arbitration_id for m in requests} == {0x080} and len(requests) == node.stats.configure_requests
    assert node.stats.configure_retries >= 4  # 0.2, 0.4, 0.8 s ... within 1 s: bounded resends
    assert not node.stats.configured


@pytest.mark.virtual
def test_run_command_reports_a_silent_accelerator_in_one_line(tmp_path, capsys):
    out = tmp_path / "out.csv"
    rc = main(["run", "--bus", f"virtual:{channel_name('cli-silent')}", "--mode", "10",
               "--idle-timeout", "1", "--out", str(out)])
    gc.unfreeze()  # run freezes its start-up objects; this process goes on
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "did not acknowledge the start-up TuneRequest of mode 0" in err[0]


@pytest.mark.virtual
def test_an_accelerator_without_modes_and_no_gateway_times_out(tmp_path, capsys):
    channel = channel_name("nogw")
    with can.Bus(interface="virtual", channel=channel) as bus:
        node = AcceleratorNode(bus, Accelerator(FS, None), signal_blocks(np.zeros(100), 10),
                               configure_timeout=0.3)
        t0 = time.monotonic()
        with pytest.raises(ConfigureTimeout, match="no start-up TuneRequest came"):
            node.run()
        assert time.monotonic() - t0 < 1.0
    x = tmp_path / "x.npy"
    np.save(x, np.zeros(100))
    rc = main(["emulate", "--bus", f"virtual:{channel}", "--input", str(x), "--fs", "1000",
               "--configure-timeout", "0.3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no gateway configured the accelerator within 0.3 s" in err[0]


@pytest.mark.virtual
def test_a_mode_the_accelerator_lacks_is_rejected_clearly(rig):
    with pytest.raises(ConfigureError, match="rejected the start-up configuration of mode 1"):
        loop(rig[:2000], configs_for(10.0, 20.0), [10.0])


@pytest.mark.virtual
def test_a_stand_alone_accelerator_on_another_f0_is_retuned(rig):
    node, accel, _ = loop(rig[:8000], configs_for(10.5), [10.0])
    assert accel.stats.tunes_applied == 1 and accel.stats.tunes_unchanged == 0
    assert node.stats.configured and node.stats.end_of_stream and node.stats.e2e["lost"] == 0


def test_a_node_without_configure_sends_nothing_at_start():
    class Recorder(can.BusABC):
        def __init__(self):
            super().__init__(channel="recorder")
            self.sent = []

        def send(self, msg, timeout=None):
            self.sent.append(msg)

        def _recv_internal(self, timeout):
            return Encoder().status("ACCEL", 0, 0, end_of_stream=True), False

    bus = Recorder()
    stats = GatewayNode(bus, configs_for(10.0), configure=False).run()
    assert stats.end_of_stream and bus.sent == [] and not stats.configured


# ----------------------------------------------------------------------------- the accelerator node
def _serve_in_thread(node):
    failure = []

    def target():
        try:
            node.run()
        except BaseException as exc:  # checked by the caller
            failure.append(exc)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, failure


def _recv_all(bus, timeout=0.3):
    frames, decoder = [], Decoder()
    while (m := bus.recv(timeout)) is not None:
        frames.append(decoder.decode(m))
    return frames


@pytest.mark.virtual
def test_the_accelerator_streams_only_after_the_gateway_heartbeat():
    x = np.random.default_rng(4).standard_normal(3000)
    channel = channel_name("accel")
    enc = Encoder()
    with can.Bus(interface="virtual", channel=channel) as gw, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        node = AcceleratorNode(node_bus, Accelerator(FS, None), signal_blocks(x, 50), configure_timeout=10.0)
        thread, failure = _serve_in_thread(node)
        gw.send(enc.tune_request(1, 25.0, 3.0, request_id=0))  # modes in any order
        gw.send(enc.tune_request(0, 12.3456, 3.0, request_id=5))  # not a start-up request
        gw.send(enc.tune_request(0, 12.3456, 3.0, request_id=0))
        first = _recv_all(gw)
        assert all(f.name == "TuneAck" for f in first) and len(first) == 3  # nothing streams yet
        acks = [(f.signals["Mode"], f.signals["RequestId"], f.signals["EffectiveIndex"],
                 f.signals["AckStatus"]) for f in first]
        d0, d1 = (decimation_factor(FS, f, 8.0) for f in (12.3456, 25.0))
        assert acks == [(1, 0, d1 - 1, AckStatus.APPLIED), (0, 5, 0, AckStatus.REJECTED_BUSY),
                        (0, 0, d0 - 1, AckStatus.APPLIED)]
        gw.send(enc.status("GATEWAY", enc.frames_sent, 0))
        thread.join(timeout=30.0)
        frames = _recv_all(gw)
    assert not failure, failure
    assert node.stats.configured_modes == 2 and node.stats.configure_requests == 2
    # the same outputs as an accelerator built with those modes (12.3456 exactly, not 12.345600000000001)
    want = Accelerator(FS, [12.3456, 25.0])
    events = [e for b in signal_blocks(x, 50) for e in want.push(b)]
    got = [(f.mode, *f.samples[0]) for f in frames if f.name == "FilteredSample"]
    assert [(m, i) for m, i, _ in got] == [(e.mode, e.index) for e in events]
    assert np.array_equal([v for _, _, v in got], np.float32([e.value for e in events]).astype(float))
    assert frames[-1].name == "Heartbeat" and frames[-1].signals["EndOfStream"] == 1


@pytest.mark.virtual
def test_a_configured_accelerator_acknowledges_its_own_filter_without_a_change():
    x = np.random.default_rng(5).standard_normal(2000)
    channel = channel_name("same")
    enc = Encoder()
    with can.Bus(interface="virtual", channel=channel) as gw, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        gw.send(enc.tune_request(0, round(10.00004 / 1e-4) * 1e-4, 3.0, request_id=0))  # 10.0000 on the wire
        node = AcceleratorNode(node_bus, Accelerator(FS, [10.00004]), signal_blocks(x, 100))
        node.run()
        frames = _recv_all(gw)
    (ack,) = [f.signals for f in frames if f.name == "TuneAck"]
    assert ack["AckStatus"] == AckStatus.APPLIED and ack["RequestId"] == 0
    assert node.stats.tunes_unchanged == 1 and node.stats.tunes_applied == 0
    outs = [f for f in frames if f.name == "FilteredSample"]
    assert all(f.signals["TuneId"] == 0 and f.signals["Pending"] == 0 for f in outs)
    want = Accelerator(FS, [10.00004])
    events = [e for b in signal_blocks(x, 100) for e in want.push(b)]
    assert np.array_equal([f.samples[0][1] for f in outs], np.float32([e.value for e in events]).astype(float))


# ----------------------------------------------------------------------------- the command line
def _emulate_with_gateway(tmp_path, signal, tag, emulate_extra=()):
    """``modal-gateway run`` in a thread, ``modal-gateway emulate --input`` here, one virtual bus."""
    x = tmp_path / "x.npy"
    np.save(x, signal)
    out = tmp_path / f"{tag}.csv"
    bus = f"virtual:{channel_name('cli-' + tag)}"
    result = {}

    def gateway():
        result["rc"] = main(["run", "--bus", bus, "--mode", "10", "--memory", "5", "--fs", "1000",
                             "--idle-timeout", "20", "--out", str(out)])

    thread = threading.Thread(target=gateway, daemon=True)
    # The gateway first: once its first start-up request is on the bus it listens (a
    # stand-alone accelerator streams at once), and the accelerator, not listening yet, has
    # missed that request: it gets the resend.
    with can.Bus(interface="virtual", channel=bus.split(":", 1)[1]) as probe:
        thread.start()
        deadline = time.monotonic() + 30.0
        while (m := probe.recv(0.1)) is None or m.arbitration_id != 0x080:
            assert time.monotonic() < deadline and thread.is_alive(), "the gateway sent no TuneRequest"
    try:
        rc = main(["emulate", "--bus", bus, "--input", str(x), "--fs", "1000", "--max-ahead", "0",
                   *emulate_extra])
    finally:
        thread.join(timeout=120.0)
        gc.unfreeze()  # run freezes its start-up objects; this process goes on
    assert rc == 0 and result.get("rc") == 0
    return read_results(str(out))


@pytest.mark.virtual
def test_emulate_input_without_mode_is_configured_by_run(tmp_path, rig, capsys):
    rows = _emulate_with_gateway(tmp_path, rig, "configured")
    captured = capsys.readouterr()
    assert "accelerator: 1 mode configured by the gateway" in captured.err
    assert "lost 0" in captured.out and "errors 0" in captured.out
    stand_alone = _emulate_with_gateway(tmp_path, rig, "stand-alone", ["--mode", "10"])
    assert_rows_equal(rows, stand_alone)
    assert_loop_matches_offline(rows, offline_rows(rig, FS, configs_for(10.0)))


@pytest.mark.virtual
def test_daq_samples_sent_before_the_configuration_are_filtered_after_it():
    """--from-bus without --mode: RawSample frames that come before the gateway's configuration wait."""
    x = np.float32(np.random.default_rng(6).standard_normal(1200)).astype(float)
    channel = channel_name("daq")
    daq_enc, gw_enc = Encoder(), Encoder()
    with can.Bus(interface="virtual", channel=channel) as daq, \
            can.Bus(interface="virtual", channel=channel) as gw, \
            can.Bus(interface="virtual", channel=channel) as node_bus:
        for i in range(600):
            daq.send(daq_enc.raw_sample(i, x[i]))
        gw.send(gw_enc.tune_request(0, 10.0, 3.0, request_id=0))
        gw.send(gw_enc.status("GATEWAY", 1, 0))
        for i in range(600, len(x)):
            daq.send(daq_enc.raw_sample(i, x[i]))
        daq.send(daq_enc.status("DAQ", len(x), 0, end_of_stream=True))
        node = AcceleratorNode(node_bus, Accelerator(FS, None), source=None, daq_timeout=2.0)
        stats = node.run()
        frames = _recv_all(gw)
    assert stats.configured_modes == 1 and stats.samples == len(x) and stats.raw_gaps == 0
    want = [e for e in Accelerator(FS, [10.0]).push(x)]
    got = [f.samples[0] for f in frames if f.name == "FilteredSample"]
    assert [i for i, _ in got] == [e.index for e in want]
    assert np.array_equal([v for _, v in got], np.float32([e.value for e in want]).astype(float))
