"""The C channel (csrc/mgw_channel.c) against the Python gateway node, frame for frame.

tests/reference_node.py is an independent implementation of the same per-mode logic (the
Python node's, written first, on the cantools codec and the Python E2E checkers); the same
received traffic goes into both, and they must give the same rows bit for bit, the same frames sent (bytes and order), the same E2E totals
and the same counters. The traffic: what the gateway received in the fault-matrix loops
(clean, losses, bursts with resync, duplicates, reordering, bit flips, tx loss, accelerator
restart), a loop with retunes and their acknowledges, tune requests nobody answers (retries,
abandoned retunes), FD frames, stale marks, a bus-off, a lost pending output.
"""

from __future__ import annotations

import can
import numpy as np
import pytest

from firmware_sim import fault_matrix as fm
from gateway.config import TrackerConfig
from gateway.protocol import Encoder

from conftest import RecordingBus, assert_compiles_warnings_clean
from reference_node import ReferenceNode

kernel = pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")
from gateway.node import GatewayNode  # noqa: E402

STATS = ("estimates", "retunes", "tune_requests", "tune_retries", "tunes_abandoned", "transitions_lost",
         "rescan_requests", "rescans_kept", "rescan_fallbacks",
         "samples_bridged", "gaps", "late_samples", "resyncs", "stale_events", "nonfinite", "rejected_frames",
         "pending_unused")


def replay_both(frames, configs, publish_every=1, stale_every=0, events=None, max_bridge=64):
    """The same frames into the reference (oracle) and the gateway node (C channels); ``stale_every``: every
    mode stale (as after a second of silence) before every stale_every-th frame; ``events``:
    {frame number: callable(node) for both}. One clock for both: 1 ms a frame, 2 s at a stale
    check."""
    py_bus, c_bus = RecordingBus(), RecordingBus()
    now = [0.0]
    py = ReferenceNode(py_bus, configs, stale_after=1.0, publish_every=publish_every, clock=lambda: now[0],
                       max_bridge=max_bridge)
    ch = GatewayNode(c_bus, configs, publish_every=publish_every, stale_after=1.0, configure=False,
                     clock=lambda: now[0], max_bridge=max_bridge)
    for k, m in enumerate(frames):
        now[0] += 1e-3
        if stale_every and k % stale_every == stale_every - 1:
            now[0] += 2.0
            py.check_stale(now[0])
            ch.check_stale(now[0])
        if events and k in events:
            events[k](py)
            events[k](ch)
        py.handle(m)
        ch.handle(m)
    py_bus.shutdown()
    c_bus.shutdown()
    return py, py_bus.sent, ch, c_bus.sent


def assert_same(py, sent_py, ch, sent_ch):
    rows_py, rows_c = py.rows(), ch.rows()
    assert len(rows_py) == len(rows_c) > 0
    for col in rows_py.dtype.names:  # bit for bit
        np.testing.assert_array_equal(rows_c[col], rows_py[col], err_msg=col)
    assert [(m.arbitration_id, bytes(m.data)) for m in sent_ch] == \
           [(m.arbitration_id, bytes(m.data)) for m in sent_py]
    assert ch.e2e_totals().as_dict() == py.decoder.totals().as_dict()
    stats = ch.stats
    for name in STATS:
        assert getattr(stats, name) == getattr(py.stats, name), name
    assert stats.end_of_stream == py.stats.end_of_stream
    assert stats.controller == py.stats.controller


CELLS = ["clean", "loss 20 %", "burst 50 (x3)", "burst 100 (resync)", "duplicates 5 %", "reorder w=3 5 %",
         "bit flip 2-4 bits 2 %", "masquerade 2 %", "error frames 2 %", "tx loss 20 %", "accelerator restart"]


@pytest.fixture(scope="module")
def fault_traffic():
    """What the gateway received in each cell, with classic frames (by name) and with FD
    frames (by (name, "fd"))."""
    _, configs = fm.simulate(0)
    got = {}
    for name in CELLS:
        for fd in (False, True):
            cell = next(c for c in fm.cells() if c.name == name)
            live = fm.run_cell(cell, fd=fd)
            assert not live.error, live.error
            got[(name, "fd") if fd else name] = live.received
    return configs, got


@pytest.mark.virtual
@pytest.mark.parametrize("fd", [False, True], ids=["classic", "fd"])
@pytest.mark.parametrize("name", CELLS)
def test_channel_equals_python_node_on_the_fault_matrix(name, fd, fault_traffic):
    """The same faulty traffic into both implementations, frame for frame; with FD frames the
    node's FD window pairs and bridges the outputs (lost, repeated, reordered frames of 13)."""
    configs, traffic = fault_traffic
    received = traffic[(name, "fd") if fd else name]
    assert any(m.arbitration_id == fm.FILTERED_FD_ID for m in received) == fd
    assert_same(*replay_both(received, configs))


@pytest.mark.virtual
@pytest.mark.parametrize("name", ["clean", "loss 20 %", "accelerator restart"])
def test_channel_equals_python_node_with_thinned_results_and_stale_marks(name, fault_traffic):
    configs, traffic = fault_traffic
    py, sent_py, ch, sent_ch = replay_both(traffic[name], configs, publish_every=3, stale_every=500)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.stale_events > 0


def _retune_traffic(seconds=60.0, drop_pending=0, fd=False, drop_active=0):
    """What a gateway receives from the accelerator emulator tracking a stiffness ramp, with
    its tune requests answered (recorded once from the reference node, then replayed)."""
    from firmware_sim.answered_stream import answered_stream
    from firmware_sim.plants import simulate

    fs = 1000.0
    sim = simulate("rig-ramp", fs=fs, duration=seconds, seed=2)
    f0s = [10.0, 25.0]
    configs = [TrackerConfig(fs=fs, f0=f, memory=6.0) for f in f0s]
    node = ReferenceNode(RecordingBus(), configs)
    received = answered_stream(node, fs, f0s, sim.signal, 130, fd=fd, drop_pending=drop_pending,
                               drop_active=drop_active)
    node.bus.shutdown()
    return configs, received, node


def test_channel_equals_python_node_through_retunes():
    configs, received, live = _retune_traffic()
    assert live.stats.retunes >= 2
    py, sent_py, ch, sent_ch = replay_both(received, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.retunes == live.stats.retunes


@pytest.mark.parametrize("drop", [3, 80])
def test_channel_equals_python_node_when_a_pending_output_is_lost(drop):
    """A lost output of the new filter (the 3rd: one of the re-acquisition's 63 history
    outputs; the 80th: in an ordinary transition's parallel run) is predicted as a lost active
    one is: the transition completes in step with the accelerator's."""
    configs, received, live = _retune_traffic(drop_pending=drop)
    _, _, whole = _retune_traffic()
    py, sent_py, ch, sent_ch = replay_both(received, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.transitions_lost == 0 and py.stats.retunes == whole.stats.retunes
    assert py.stats.samples_bridged == whole.stats.samples_bridged + 1


@pytest.mark.parametrize("damage", ["none", "no-result", "no-ack", "history-gap", "history-swapped",
                                    "history-head"])
def test_channel_equals_python_node_when_a_rescan_answer_is_damaged(damage):
    """The 25 Hz mode on the 10 Hz rig is re-acquired by the accelerator's scan (RescanResult
    Moved, TuneAck, the new filter's history); with parts of that answer lost or out of order,
    both implementations must still agree frame for frame: without the TuneAck the history
    alone places the swap; a lost history output is predicted (bridged) and the swap happens,
    as when two come out of order (E2E drops the late one), or when the first is lost (the
    TuneAck places the history; predicted backwards); without the RescanResult the
    TuneAck alone is no answer: the node resends the request (a live accelerator answers it
    again) and, unanswered in this replay, falls back on the ordinary retune. (Where the
    estimates move, the node's later requests are not the recorded ones and go unanswered.)"""
    configs, received, live = _retune_traffic()
    k = [m.arbitration_id for m in received].index(0x085)  # RescanResult
    assert received[k + 1].arbitration_id == 0x081 and received[k + 2].arbitration_id == 0x201
    assert live.stats.rescan_requests == 1 and live.stats.transitions_lost == 0
    traffic = list(received)
    if damage == "no-result":
        del traffic[k]
    elif damage == "no-ack":
        del traffic[k + 1]
    elif damage == "history-gap":
        del traffic[k + 5]
    elif damage == "history-swapped":
        traffic[k + 3], traffic[k + 4] = traffic[k + 4], traffic[k + 3]
    elif damage == "history-head":
        del traffic[k + 2]
    py, sent_py, ch, sent_ch = replay_both(traffic, configs)
    assert_same(py, sent_py, ch, sent_ch)
    if damage in ("none", "no-ack"):
        assert py.stats.retunes == live.stats.retunes and py.stats.transitions_lost == 0
        assert py.stats.samples_bridged == live.stats.samples_bridged
    elif damage in ("history-gap", "history-swapped", "history-head"):
        assert py.stats.transitions_lost == 0 and py.stats.samples_bridged >= live.stats.samples_bridged + 1
        if damage == "history-head":  # the oldest output is the one no instrument reaches: same rows
            assert py.stats.retunes == live.stats.retunes and py.stats.samples_bridged == live.stats.samples_bridged + 1
    else:  # resent, unanswered in the replay: the fallback on the ordinary retune
        assert py.stats.tune_retries >= 1 and py.stats.rescan_fallbacks >= 1


def _by_mode_and_time(rows):
    return rows[np.lexsort((rows["time_s"], rows["mode"]))]


def test_channel_equals_python_node_on_fd_frames():
    """FilteredSampleFD frames carry each filter's outputs in frames of their own: during a
    transition the node pairs the active and pending outputs of an instant across frames, so
    its rows are those of the same outputs in classic frames, bit for bit (before, every
    transition on FD frames was lost: 2 of 422 requests completed on this traffic)."""
    configs, received, live = _retune_traffic(fd=True)
    _, _, classic = _retune_traffic()
    assert any(m.arbitration_id == 0x210 for m in received)
    py, sent_py, ch, sent_ch = replay_both(received, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.transitions_lost == 0 and py.stats.retunes == classic.stats.retunes >= 2
    fd_rows, classic_rows = _by_mode_and_time(py.rows()), _by_mode_and_time(classic.rows())
    for col in classic_rows.dtype.names:
        np.testing.assert_array_equal(fd_rows[col], classic_rows[col], err_msg=col)


@pytest.mark.parametrize("drop", [dict(drop_pending=1), dict(drop_pending=6), dict(drop_pending=12),
                                  dict(drop_active=1), dict(drop_active=3)])
def test_channel_equals_python_node_when_an_fd_frame_is_lost_in_a_transition(drop):
    """A lost FD frame of the new filter's outputs, or of the old filter's during a transition
    (up to 13 instants): its outputs are predicted (bridged) when the other stream has passed
    them, and the transition completes as the accelerator's does. (The first pending frame is
    the re-acquisition's history's first 13 outputs: predicted backwards from the rest.)"""
    configs, received, live = _retune_traffic(fd=True, **drop)
    _, whole, _ = _retune_traffic(fd=True)
    assert len(received) == len(whole) - 1
    py, sent_py, ch, sent_ch = replay_both(received, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.transitions_lost == 0 and py.stats.retunes >= 2 and py.stats.samples_bridged >= 5
    assert py.stats.gaps == (1 if "drop_active" in drop else 0)


@pytest.mark.parametrize("fd", [False, True])
def test_a_reacquisition_whose_history_is_lost_swaps_late_on_the_new_filters_outputs(fd):
    """The accelerator moved the filter (RescanResult Moved, TuneAck) but none of its history
    came (its frames lost, or the answer to a resent request, which carries none): from the
    swap instant on, the active outputs are the new filter's, and once there are as many as the
    history would have held the node swaps on them (before: the transition was lost, and the
    node kept the old centre while the accelerator's filter was elsewhere). A live run with
    every history dropped against the whole one: the same retunes, none lost, the same
    estimates within a tenth of a percent (median) from 10 s on; C and Python frame for frame."""
    from firmware_sim.answered_stream import answered_stream
    from firmware_sim.plants import simulate

    fs = 1000.0
    sim = simulate("rig-ramp", fs=fs, duration=60.0, seed=2)
    f0s = [10.0, 25.0]
    configs = [TrackerConfig(fs=fs, f0=f, memory=6.0) for f in f0s]
    runs = {}
    for drop in (False, True):
        node = ReferenceNode(RecordingBus(), configs)
        received = answered_stream(node, fs, f0s, sim.signal, 130, fd=fd, drop_history=drop)
        node.bus.shutdown()
        runs[drop] = (node, received)
    whole, (damaged, received) = runs[False][0], runs[True]
    assert whole.stats.rescan_requests >= 1
    assert damaged.stats.transitions_lost == 0 and damaged.stats.retunes == whole.stats.retunes
    a, b = _by_mode_and_time(whole.rows()), _by_mode_and_time(damaged.rows())
    late = a["time_s"] > 10.0
    assert np.median(np.abs(b["freq_hz"][late] / a["freq_hz"][late] - 1)) < 1e-3
    assert_same(*replay_both(received, configs))


def test_fd_transitions_complete_with_a_short_max_bridge():
    """The window holds the instants waiting for their partner whatever max_bridge is (it
    bounds a gap after the newest active output, not the wait): with max_bridge 8 the FD
    traffic gives the same rows as with 64 (before: the wait counted as a gap, 70 outputs
    predicted and 3 of 9 retunes)."""
    configs, received, live = _retune_traffic(fd=True)
    py, sent_py, ch, sent_ch = replay_both(received, configs, max_bridge=8)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.samples_bridged == 0 and py.stats.retunes == live.stats.retunes
    for col in live.rows().dtype.names:
        np.testing.assert_array_equal(py.rows()[col], live.rows()[col], err_msg=col)


def test_a_classic_frame_amid_fd_frames_in_a_transition_is_fed_once_and_in_order():
    """A classic FilteredSample among FD frames (a mixed or reconfigured sender), carrying an
    active output that waits for its partner in a transition, then FD frames again: the
    classic instant is fed before the FD ones (its partner predicted), every instant once, in
    order, and the end of the stream feeds only what waits (before: at the end the window was
    fed again from the classic instant on, past the output buffer: a crash)."""
    from gateway.protocol import Decoder

    configs, received, live = _retune_traffic(fd=True)
    # the instants of mode 1 with outputs of both filters: an ordinary transition's (a TuneAck
    # not right after a RescanResult), whose active outputs wait for their partners
    decoder, paired, ordinary = Decoder(), set(), False
    for before, m in zip([None, *received], received):
        if m.arbitration_id == 0x081:
            ordinary = before is None or before.arbitration_id != 0x085
        elif m.arbitration_id == 0x210 and ordinary:
            frame = decoder.decode(m)
            if frame.signals["Mode"] == 1 and frame.signals["Pending"]:
                paired.update(i for i, _ in frame.samples)
    decoder, enc = Decoder(), Encoder()
    traffic, replaced = [], None
    for m in received:
        if m.arbitration_id != 0x210:
            traffic.append(m)
            continue
        frame = decoder.decode(m)
        mode, sig = frame.signals["Mode"], frame.signals
        samples = frame.samples
        args = (sig["TuneId"], sig["IndexStep"])
        if replaced is None and mode == 1 and not sig["Pending"] and len(samples) > 1 and samples[0][0] in paired:
            replaced = samples[0][0]
            traffic.append(enc.filtered_sample(mode, samples[0][0] % 65536, samples[0][1], sig["TuneId"], False))
            samples = samples[1:]
        traffic.append(enc.filtered_samples_fd(mode, samples[0][0], [v for _, v in samples], *args,
                                               pending=bool(sig["Pending"])))
    assert replaced is not None
    py, sent_py, ch, sent_ch = replay_both(traffic, configs)
    assert_same(py, sent_py, ch, sent_ch)
    rows = py.rows()
    for mode in (0, 1):
        t = rows["time_s"][rows["mode"] == mode]
        assert np.all(np.diff(t) > 0) and len(t) == np.count_nonzero(live.rows()["mode"] == mode)


def test_fd_traffic_across_the_32_bit_index_wrap_retunes_as_before_it():
    """FD frames and TuneAcks carry indices mod 2^32 (49.7 days at 1 kHz): the same traffic
    shifted to wrap 1 s in gives the same estimates and retunes (before, a TuneAck's
    EffectiveIndex past the wrap was taken as it came, far behind the unwrapped stream)."""
    from gateway.protocol import Decoder

    configs, received, live = _retune_traffic(fd=True)
    shift = 2**32 - 1_000  # before the re-acquisition (2.7 s), whose swap checks the TuneAck
    decoder, enc, traffic = Decoder(), Encoder(), []
    for m in received:
        frame = decoder.decode(m)
        sig = frame.signals
        if m.arbitration_id == 0x210:
            first = (frame.samples[0][0] + shift) % 2**32
            traffic.append(enc.filtered_samples_fd(sig["Mode"], first, [v for _, v in frame.samples], sig["TuneId"],
                                                   sig["IndexStep"], pending=bool(sig["Pending"])))
        elif m.arbitration_id == 0x081:
            traffic.append(enc.tune_ack(sig["Mode"], sig["RequestId"], (sig["EffectiveIndex"] + shift) % 2**32,
                                        sig["AckStatus"]))
        else:
            traffic.append(m)
    py, sent_py, ch, sent_ch = replay_both(traffic, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.retunes == live.stats.retunes and py.stats.transitions_lost == 0
    got, want = py.rows(), live.rows()
    for col in ("mode", "freq_hz", "damping", "freq_sigma_hz", "damping_sigma", "wavelet_freq_hz", "status"):
        np.testing.assert_array_equal(got[col], want[col], err_msg=col)


def test_request_ids_wrap_from_255_to_1_in_both():
    """The RequestId counter shared by the modes wraps from 255 to 1 (0 is the start-up
    configuration's): both implementations from 250 on, through unanswered requests."""
    from gateway.cli.bench_gateway import make_frames
    from gateway.protocol.codec import load_database

    frames, end = make_frames(1000.0, [10.0, 20.0], 20.0, seed=2)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]

    def start_at_250(node):
        if isinstance(node, ReferenceNode):
            node._next_request_id = 250
        else:
            node.gw.request_ids = 250

    py, sent_py, ch, sent_ch = replay_both([*frames, end], configs, events={0: start_at_250})
    assert_same(py, sent_py, ch, sent_ch)
    db = load_database()
    requests = {db.get_message_by_name(name).frame_id for name in ("TuneRequest", "RescanRequest")}
    ids = [int(db.decode_message(m.arbitration_id, bytes(m.data))["RequestId"])
           for m in sent_ch if m.arbitration_id in requests]
    firsts = list(dict.fromkeys(ids))  # in order of first use
    assert firsts[:7] == [250, 251, 252, 253, 254, 255, 1] and 0 not in ids


def test_channel_equals_python_node_while_requests_go_unanswered():
    from gateway.cli.bench_gateway import make_frames

    frames, end = make_frames(1000.0, [10.0, 20.0], 20.0, seed=2)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    py, sent_py, ch, sent_ch = replay_both([*frames, end], configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.tune_retries > 0 and py.stats.tunes_abandoned > 0


def test_channel_equals_python_node_after_a_bus_off():
    configs, received, _ = _retune_traffic(seconds=20.0)
    # SocketCAN's encoding (linux/can/error.h): bus-off with the controller's passive state, restarted
    bus_off = can.Message(arbitration_id=0x040 | 0x004, is_error_frame=True, data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0]))
    restarted = can.Message(arbitration_id=0x100, is_error_frame=True, data=bytes(8))
    traffic = received[:4000] + [bus_off, restarted] + received[4000:]
    py, sent_py, ch, sent_ch = replay_both(traffic, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.stale_events == len(configs)


@pytest.mark.parametrize("source", ["mgw_channel.c", "mgw_gateway.c"])
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("cc", ["gcc", "clang", "arm-none-eabi-gcc"])
def test_channel_and_node_compile_warnings_clean(tmp_path, cc, real, source):
    assert_compiles_warnings_clean(tmp_path, cc, real, source)


def test_stale_is_due_only_after_stale_after_and_never_before_the_last_sample():
    """The receive loop may check with a clock reading taken just before the last frame's."""
    from gateway.channel import Channel

    enc = Encoder()
    ch = Channel(TrackerConfig(fs=1000.0, f0=10.0), 0, stale_after=1.0)
    t0 = 5000.0
    ch.filtered(bytes(enc.filtered_sample(0, 12, 0.5, 0, False).data), t0)
    assert not ch.stale_due(t0 - 1e-4)  # a reading from before the frame: not late
    assert not ch.stale_due(t0 + 1.0)
    assert ch.stale_due(t0 + 1.001)
    ch.mark_stale(True)
    assert not ch.stale_due(t0 + 5.0)  # once per silence
    frames = list(ch.frames())
    assert [f.arbitration_id for f in frames] == [0x300, 0x301]  # the mark, republished


def test_an_estimate_made_in_software_goes_out_as_the_node_sends_it():
    """daq's path (mgw_channel_estimate): the row, the status mapping and the ModalResult
    frames, checked against the cantools encoder; a non-finite field is written as 0 and
    flagged, and the estimate is published without VALID."""
    from gateway.channel import Channel
    from gateway.config import STATUS_BITS
    from gateway.protocol import ResultStatus

    ch = Channel(TrackerConfig(fs=1000.0, f0=10.0), 2)
    oracle = Encoder(fast=False)
    cases = [(1300, 10.01, 0.021, 0.004, 0.0011, 10.0, 0, ResultStatus.VALID),
             (1313, 10.02, 0.020, 0.004, 0.0010, 10.0, STATUS_BITS["retuning"],
              ResultStatus.VALID | ResultStatus.RETUNING),
             (1326, 10.02, 0.020, 0.004, 0.0010, 10.0, STATUS_BITS["warmup"], 0),
             (1339, float("nan"), 0.020, 0.004, 0.0010, 10.0, 0, 0)]
    for index, f, z, sf, sz, fw, status, flags in cases:
        assert ch.estimate(index, f, z, sf, sz, fw, status) == 0
        (row,) = ch.rows()
        assert row[0] == index / 1000.0 and row[1] == 2
        if f != f:  # NaN
            assert row[2] == 0.0 and row[7] == status | STATUS_BITS["nonfinite"]
            f = 0.0
        else:
            assert row[2:] == (f, z, sf, sz, fw, status)
        got = [(m.arbitration_id, bytes(m.data)) for m in ch.frames()]
        want = [(m.arbitration_id, bytes(m.data)) for m in oracle.modal_result(2, f, z, sf, sz, status=flags,
                                                                                index=index)]
        assert got == want


def test_a_gap_after_an_unstable_estimate_is_bridged_with_the_fallback_model():
    """Bridging uses the last estimate's AR(2) model unless that estimate is unusable (here a
    negative damping from a growing oscillation): then the filter centre and 2 % damping."""
    import math

    fs, f0 = 1000.0, 10.0
    configs = [TrackerConfig(fs=fs, f0=f0, memory=2.0)]
    d = configs[0].decimation
    enc = Encoder(fast=False)
    rng = np.random.default_rng(3)
    frames = []
    w = 2 * math.pi * f0 * d / fs
    for n in range(700):
        if 600 <= n < 606:
            continue  # six instants lost: a gap the channel bridges
        y = math.exp(0.004 * n) * math.sin(w * n) + 0.01 * rng.standard_normal()
        frames.append(enc.filtered_sample(0, (d - 1 + n * d) % 65536, y, 0, False))
    seen = {}

    def look(node):  # just before the frame after the gap
        if isinstance(node, ReferenceNode):
            seen["damping"] = node.latest[0][1][1]

    py, sent_py, ch, sent_ch = replay_both(frames, configs, events={600: look})
    assert_same(py, sent_py, ch, sent_ch)
    assert seen["damping"] < 0  # the last estimate before the gap: unusable for the model
    assert py.stats.samples_bridged == 6


def test_raw_samples_go_through_the_software_filter_and_out_as_the_node_sends_them():
    """daq's path (mgw_channel_samples): the tracker's estimates, bit for bit as the tracker
    alone gives them, whatever the block (one call, or many when the output fills), and each
    published as the cantools encoder packs it."""
    from firmware_sim.plants import simulate
    from gateway.channel import Channel
    from gateway.config import NODE_INVALID_MASK, STATUS_BITS
    from gateway.kernel import Tracker
    from gateway.protocol import ResultStatus
    from gateway.results import rows_from_estimates

    sim = simulate("rig-ramp", fs=1000.0, duration=40.0, seed=3)
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=4.0)
    want = rows_from_estimates(Tracker(cfg).process(sim.signal), 1, cfg.fs)
    assert len(want) > 3 * 859  # more than one call's output at the default max_bridge
    assert np.any(want["status"] & STATUS_BITS["retuned"])  # the tracker retuned itself
    for block in (len(sim.signal), 997, 13):
        ch, tracker = Channel(cfg, 1), Tracker(cfg)
        parts, frames = [], []
        for k in range(0, len(sim.signal), block):
            rows, sent = ch.samples(tracker, sim.signal[k:k + block])
            parts.append(rows)
            frames += sent
        got = np.concatenate(parts)
        assert len(got) == len(want) == len(frames)
        for col in want.dtype.names:
            np.testing.assert_array_equal(got[col], want[col], err_msg=f"{col}, block {block}")
    oracle = Encoder(fast=False)
    for r, sent in zip(want, frames):  # every row: the alive counters advance in step
        st = int(r["status"])
        flags = (0 if st & NODE_INVALID_MASK else ResultStatus.VALID) | \
                (ResultStatus.RETUNING if st & STATUS_BITS["retuning"] else 0)
        index = int(round(r["time_s"] * cfg.fs))
        expect = oracle.modal_result(1, r["freq_hz"], r["damping"], r["freq_sigma_hz"], r["damping_sigma"],
                                     status=flags, index=index)
        assert [(m.arbitration_id, bytes(m.data)) for m in sent] == \
               [(m.arbitration_id, bytes(m.data)) for m in expect]


@pytest.mark.parametrize("every", [1, 3, 7])
def test_publish_every_sends_estimates_0_n_2n(every):
    """publish_every N: ModalResult A and B for the 1st, (N+1)th, (2N+1)th ... estimate, every
    row kept (csrc/mgw_channel.h)."""
    from firmware_sim.plants import simulate
    from gateway.channel import Channel
    from gateway.kernel import Tracker

    sim = simulate("rig", fs=1000.0, duration=8.0, seed=5)
    cfg = TrackerConfig(fs=1000.0, f0=10.0, memory=2.0)
    rows, frames = Channel(cfg, 0, publish_every=every).samples(Tracker(cfg), sim.signal)
    assert len(rows) > 5 * every
    assert [len(f) for f in frames] == [2 if k % every == 0 else 0 for k in range(len(rows))]
    assert [m.arbitration_id for f in frames for m in f] == [0x300, 0x301] * len(range(0, len(rows), every))


def test_a_stream_across_the_16_bit_index_wrap_stays_continuous():
    """FilteredSample's SampleIndex wraps at 2^16 (65.5 s at 1 kHz): the channel unwraps it,
    no resync, the rows' times go on past 65.536 s, as the reference node does."""
    import math

    fs, f0 = 1000.0, 10.0
    configs = [TrackerConfig(fs=fs, f0=f0, memory=2.0)]
    d = configs[0].decimation
    enc = Encoder(fast=False)
    rng = np.random.default_rng(9)
    r = math.exp(-0.02 * 2 * math.pi * f0 * d / fs)
    a1, a2 = 2 * r * math.cos(2 * math.pi * f0 * d / fs), -r * r
    y1 = y2 = 0.0
    frames = []
    n = int(80.0 * fs / d)
    for k in range(n):
        y = a1 * y1 + a2 * y2 + rng.standard_normal()
        y1, y2 = y, y1
        frames.append(enc.filtered_sample(0, (d - 1 + k * d) % 65536, y, 0, False))
    py, sent_py, ch, sent_ch = replay_both(frames, configs)
    assert_same(py, sent_py, ch, sent_ch)
    rows = ch.rows()
    assert ch.stats.resyncs == 0 and ch.stats.late_samples == 0
    assert len(rows) == n and rows["time_s"][-1] == pytest.approx((d - 1 + (n - 1) * d) / fs)
    assert np.all(np.diff(rows["time_s"]) > 0)


@pytest.mark.parametrize("fd", [False, True])
def test_new_filter_outputs_no_transition_takes_are_counted_and_change_nothing(fd):
    """Outputs of a new filter (Pending) that no transition in flight can take (no TuneRequest
    was sent, one came before any active output, one repeats) are not fed, and not lost
    silently: each one is counted in pending_unused, and the rows are those of the stream
    without them, bit for bit. A clean transition's own pending outputs all pair (see
    test_every_pending_output_of_clean_transitions_is_taken)."""
    import math

    fs, f0 = 1000.0, 10.0
    configs = [TrackerConfig(fs=fs, f0=f0, memory=2.0)]
    d = configs[0].decimation
    rng = np.random.default_rng(5)
    w = 2 * math.pi * f0 * d / fs
    ys = [math.sin(w * n) + 0.05 * rng.standard_normal() for n in range(600)]
    # sent at instant n (FD: before the frame that starts at n): before any active output, alongside,
    # a repeat, and one ahead of its active partner at the end
    extra = {0: [0], 195: [195, 196, 197], 390: [390, 390], 585: [599]}
    n_extra = sum(len(v) for v in extra.values())

    def stream(with_extra):
        enc, frames = Encoder(fast=False), []
        for n in range(0, 600, 13 if fd else 1):
            block = ys[n:n + 13] if fd else [ys[n]]
            if with_extra and fd:  # the pending frames first, as the accelerator may send them
                for at in extra.get(n, []):
                    frames.append(enc.filtered_samples_fd(0, d - 1 + at * d, [0.5], 1, d, pending=True))
            if fd:
                frames.append(enc.filtered_samples_fd(0, d - 1 + n * d, block, 0, d))
            else:
                frames.append(enc.filtered_sample(0, d - 1 + n * d, ys[n], 0, False))
            if with_extra and not fd:
                for at in extra.get(n, []):
                    frames.append(enc.filtered_sample(0, d - 1 + at * d, 0.5, 1, True))
        # the end of the stream: what still waits for a partner will not get one
        frames.append(enc.status("ACCEL", len(frames), 0, end_of_stream=True))
        return frames

    py, sent_py, ch, sent_ch = replay_both(stream(True), configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert ch.stats.pending_unused == py.stats.pending_unused == n_extra
    plain, _, _, _ = replay_both(stream(False), configs)
    assert plain.stats.pending_unused == 0
    for col in plain.rows().dtype.names:
        np.testing.assert_array_equal(ch.rows()[col], plain.rows()[col], err_msg=col)


@pytest.mark.parametrize("fd", [False, True])
def test_every_pending_output_of_clean_transitions_is_taken(fd):
    """On a clean bus the accelerator sends exactly the pending outputs each transition takes."""
    configs, received, live = _retune_traffic(fd=fd)
    assert any(m.arbitration_id == 0x210 for m in received) == fd
    py, sent_py, ch, sent_ch = replay_both(received, configs)
    assert_same(py, sent_py, ch, sent_ch)
    assert py.stats.retunes >= 2 and ch.stats.pending_unused == 0
