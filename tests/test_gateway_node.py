"""The C gateway node (csrc/mgw_gateway.c) on a clock the test turns: the start-up
handshake's timers, Heartbeat_GATEWAY's content, the node's refusals.

The live handshake with the accelerator emulator is in tests/test_startup_handshake.py; the
frame path against the Python reference node in tests/test_channel.py. Here every frame
the node sends is decoded by cantools with the Python E2E checkers (``Decoder(fast=False)``),
independently of the C frame code, and the expected schedule is written out by hand.
"""

from __future__ import annotations

import pytest

from gateway.config import TrackerConfig
from gateway.protocol import AckStatus, Decoder, Encoder

from conftest import RecordingBus, TurnedClock

kernel = pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")
from gateway.channel import channel_config, ffi, lib  # noqa: E402
from gateway.node import ConfigureError, GatewayNode  # noqa: E402

FS = 1000.0


_BUSES: list[RecordingBus] = []


@pytest.fixture(autouse=True)
def _shut_buses():
    yield
    while _BUSES:
        _BUSES.pop().shutdown()


def make_node(n_modes=2, **kw):
    bus, clock = RecordingBus(), TurnedClock()
    _BUSES.append(bus)
    configs = [TrackerConfig(fs=FS, f0=10.0 + 7.0 * m) for m in range(n_modes)]
    kw.setdefault("configure_timeout", 10.0)
    node = GatewayNode(bus, configs, clock=clock, **kw)
    return node, bus, clock


def decoded(bus, start=0):
    dec = Decoder(fast=False)
    out = [dec.decode(m) for m in bus.sent[start:]]
    assert all(f.ok for f in out), [f for f in out if not f.ok]
    return out


def names(frames):
    return [f.message for f in frames]


def run_ticks(node, clock, until, step=0.05):
    """The receive loop's ticks up to ``until`` s after now (a bounded loop)."""
    end = clock.t + until
    while clock.t < end - 1e-9:
        clock.t = round(clock.t + step, 9)
        node.tick(clock.t)


def test_unanswered_requests_are_resent_with_a_doubling_interval_then_fail_in_bounded_time():
    node, bus, clock = make_node(2)
    t0 = clock.t
    node.configure(t0)
    sends = {}
    with pytest.raises(ConfigureError, match=r"modes 0, 1 within 10 s \(8 sends each\)"):
        end = t0 + 20.0
        while clock.t < end:
            clock.t = round(clock.t + 0.05, 9)
            n = len(bus.sent)
            node.tick(clock.t)
            for f in decoded(bus, n):
                sends.setdefault(round(clock.t - t0, 2), []).append((f.message, f.signals["Mode"]))
    # first send at 0; resends after 0.2, 0.4, 0.8, 1.6, then every 2 s; the bound at 10 s
    assert sorted(sends) == [0.2, 0.6, 1.4, 3.0, 5.0, 7.0, 9.0]
    for at, frames in sends.items():
        assert frames == [("TuneRequest", 0), ("TuneRequest", 1)], at
    first = decoded(bus)[:2]
    assert [(f.signals["RequestId"], f.signals["Mode"]) for f in first] == [(0, 0), (0, 1)]
    assert [f.signals["FreqHz"] for f in first] == [pytest.approx(10.0), pytest.approx(17.0)]
    assert node.stats.configure_requests == 16 and node.stats.configure_retries == 14
    assert clock.t - t0 == pytest.approx(10.0, abs=0.06)


def test_heartbeat_after_every_ack_repeated_until_the_stream_starts():
    node, bus, clock = make_node(2)
    node.configure(clock.t)
    enc = Encoder(fast=False)
    node.handle(enc.tune_ack(0, 0, 0))
    assert names(decoded(bus)) == ["TuneRequest", "TuneRequest"]  # not yet: mode 1 missing
    node.handle(enc.tune_ack(1, 0, 0))
    frames = decoded(bus)
    assert names(frames) == ["TuneRequest", "TuneRequest", "Heartbeat_GATEWAY"]
    hb = frames[-1].signals
    assert hb["FramesSent"] == 2 and hb["E2EErrors"] == 0 and hb["EndOfStream"] == 0
    run_ticks(node, clock, 0.5, step=0.1)  # resent every 0.2 s while nothing streams
    hbs = [f for f in decoded(bus) if f.message == "Heartbeat_GATEWAY"]
    assert len(hbs) == 3 and [f.signals["FramesSent"] for f in hbs] == [2, 3, 4]
    assert not node.stats.configured
    node.handle(enc.filtered_sample(0, 0, 0.5, 0))
    assert node.stats.configured
    n = len(bus.sent)
    run_ticks(node, clock, 0.5, step=0.1)
    assert "Heartbeat_GATEWAY" not in names(decoded(bus, n))


def test_heartbeat_counts_the_errors_seen_by_the_channels_and_by_the_host_decoder():
    node, bus, clock = make_node(1)
    enc = Encoder(fast=False)
    node.configure(clock.t)
    bad = enc.tune_ack(0, 0, 0)
    bad.data[-1] ^= 0xFF  # its CRC no longer matches: counted by the node, no mode trusted
    node.handle(bad)
    assert node.error_count() >= 1
    wrong_len = enc.status("ACCEL", 1, 0)
    wrong_len.data = wrong_len.data[:5]
    wrong_len.dlc = 5
    node.handle(wrong_len)  # a known ID with a wrong length: the host decoder counts it
    errors = node.error_count()
    assert errors >= 2
    node.handle(enc.tune_ack(0, 0, 0))
    hb = decoded(bus)[-1]
    assert hb.message == "Heartbeat_GATEWAY" and hb.signals["E2EErrors"] == errors


def test_a_rejected_mode_is_named_and_a_busy_one_asked_again():
    node, bus, clock = make_node(2)
    enc = Encoder(fast=False)
    node.configure(clock.t)
    node.handle(enc.tune_ack(0, 0, 0, AckStatus.REJECTED_BUSY))  # in a transition: wait
    run_ticks(node, clock, 0.25)
    resent = [f.signals["Mode"] for f in decoded(bus)[2:] if f.message == "TuneRequest"]
    assert resent == [0, 1]
    with pytest.raises(ConfigureError, match=r"mode 1 \(17 Hz, 3 cycles\): REJECTED_OUT_OF_RANGE"):
        node.handle(enc.tune_ack(1, 0, 0, AckStatus.REJECTED_OUT_OF_RANGE))


def test_a_source_that_streams_without_answering_is_tracked_and_counted():
    node, bus, clock = make_node(2)
    enc = Encoder(fast=False)
    node.configure(clock.t)
    node.handle(enc.tune_ack(1, 0, 0))
    node.handle(enc.filtered_sample(0, 0, 0.5, 0))
    run_ticks(node, clock, 10.5, step=0.25)  # no error at the bound
    st = node.stats
    assert st.configure_unanswered == 1 and not st.configured
    assert "Heartbeat_GATEWAY" not in names(decoded(bus))


def test_no_start_up_resend_undoes_a_retune_of_a_mode_that_streams():
    """An accelerator that streams on its own configuration (``emulate --scenario``) while the
    start-up requests went unheard: once the node has asked a mode to retune, a resend would
    set the filter back to its start frequency (a HIL run under load did that: 10.56 -> 10 Hz at
    38 s). So no resend to a mode that streams, not stale, on the node's own retune request (the
    count is set here: a retune decision needs a real signal); before one, or once the mode has
    gone stale, the resend goes out."""
    node, bus, clock = make_node(2, stale_after=1.0)
    enc = Encoder(fast=False)
    node.configure(clock.t)

    def stream(seconds, index=[0]):  # mode 0's samples every 0.05 s, the ticks between them
        end = clock.t + seconds
        while clock.t < end - 1e-9:
            node.handle(enc.filtered_sample(0, index[0] % 65536, 0.5, 0))
            index[0] += 13
            run_ticks(node, clock, 0.05)

    def resent(start):
        return [f.signals["Mode"] for f in decoded(bus)[start:] if f.message == "TuneRequest"]

    stream(0.7)  # resends at 0.2 and 0.6 s: to both modes, mode 0 streaming but not retuned
    assert resent(2) == [0, 1, 0, 1]
    node._c_channels[0].stats.tune_requests = 1  # the node asked mode 0 to retune
    mark = len(bus.sent)
    stream(2.0)  # to 2.7 s: the resend at 1.4 s goes to mode 1 only
    assert resent(mark) == [1]
    mark = len(bus.sent)
    run_ticks(node, clock, 2.5, step=0.1)  # mode 0 silent from 2.7 s: at 3.0 s not stale yet (mode 1
    assert node.channels[0].c.stale        # only), stale after 1 s, so at 5.0 s both again
    assert resent(mark) == [1, 0, 1]


def test_acknowledged_but_silent_is_its_own_error():
    node, bus, clock = make_node(1, configure_timeout=2.0)
    node.configure(clock.t)
    node.handle(Encoder(fast=False).tune_ack(0, 0, 0))
    with pytest.raises(ConfigureError, match="acknowledged every mode's start-up TuneRequest but sent no filtered"):
        run_ticks(node, clock, 3.0)


def test_the_c_node_refuses_impossible_settings():
    def init(n_modes, cfg_modes=None, rows=None, frames=None, bridge=64):
        gcfg = ffi.new("mgw_gateway_config *")
        lib.mgw_gateway_config_default(gcfg, n_modes)
        count = max(n_modes, 1)
        ccfgs = ffi.new("mgw_channel_config[]", count)
        for m in range(count):
            channel_config(TrackerConfig(fs=FS, f0=10.0), (cfg_modes or list(range(count)))[m], max_bridge=bridge,
                           cfg=ccfgs + m)
        n_rows = lib.mgw_gateway_rows_per_call(bridge, n_modes) if rows is None else rows
        n_frames = lib.mgw_gateway_frames_per_call(bridge, n_modes) if frames is None else frames
        chans = ffi.new("mgw_channel[]", count)
        r, f = ffi.new("mgw_channel_row[]", max(n_rows, 1)), ffi.new("mgw_channel_frame[]", max(n_frames, 1))
        return lib.mgw_gateway_init(ffi.new("mgw_gateway *"), gcfg, chans, ccfgs, r, n_rows, f, n_frames)

    assert init(2) == lib.MGW_CHANNEL_OK
    assert init(0) == lib.MGW_CHANNEL_ERR_CONFIG
    assert init(17) == lib.MGW_CHANNEL_ERR_CONFIG
    assert init(2, cfg_modes=[1, 0]) == lib.MGW_CHANNEL_ERR_CONFIG  # mode m must be at [m]
    assert init(2, rows=lib.mgw_gateway_rows_per_call(64, 2) - 1) == lib.MGW_CHANNEL_ERR_BUFFER
    assert init(2, frames=lib.mgw_gateway_frames_per_call(64, 2) - 1) == lib.MGW_CHANNEL_ERR_BUFFER
    assert init(2, bridge=1025) == lib.MGW_CHANNEL_ERR_CONFIG


def test_frames_of_other_modes_ids_and_lengths_are_left_to_the_host():
    node, bus, clock = make_node(1, configure=False)
    enc = Encoder(fast=False)
    gw = node.gw
    for msg in (enc.filtered_sample(1, 0, 0.5, 0),  # a mode without a channel
                enc.tune_ack(3, 0, 0),
                enc.filtered_samples_fd(2, 0, [0.1, 0.2], 0, 13),
                enc.raw_sample(0, 1.0)):
        data = bytes(msg.data)
        assert lib.mgw_gateway_receive(gw, msg.arbitration_id, data, len(data), 0) == lib.MGW_GATEWAY_NOT_ROUTED
    ack = bytes(enc.tune_ack(0, 0, 0).data)
    assert lib.mgw_gateway_receive(gw, 0x081, ack[:7], 7, 0) == lib.MGW_GATEWAY_NOT_ROUTED
    assert lib.mgw_gateway_receive(gw, 0x081, ack, 8, 0) == lib.MGW_CHANNEL_OK
    assert node.channels[0].stats()["frames"] == 1 and bus.sent == []
