"""The gateway's C common path (csrc/mgw_link.c, GatewayNode._handle_common) changes nothing.

* The C-backed E2E checker gives the Python checker's results, counters and deadlines on
  random streams (good, repeated, lost, corrupted frames, counter 15, timeouts).
* ``mgw_link_filtered`` declines every frame off the common path without touching the
  estimator, the checker or the result counters.
* Replaying what a gateway received in the fault-matrix loops (clean, loss, bursts with
  resync, duplicates, reordering, corruption, lost tune requests, a restarted accelerator:
  with retunes throughout) into a node with the common path and one without gives the same
  rows bit for bit, the same frames sent byte for byte and the same E2E counters, and
  both equal the live run's rows; on clean input nearly every frame takes the common path.
* ``Frame``'s deep copy (what the virtual bus delivers) equals the original and shares
  nothing with it.
"""

from __future__ import annotations

import copy
import random

import can
import numpy as np
import pytest

from firmware_sim import fault_matrix as fm
from gateway.config import NODE_INVALID_MASK, STATUS_BITS, TrackerConfig
from gateway.kernel import ModeEstimator
from gateway.node import GatewayNode
from gateway.protocol import CE2EChecker, E2EChecker, Encoder, PROFILE_05, PROFILE_11
from gateway.protocol.frame import Frame

kernel = pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")


class RecordingBus(can.BusABC):
    """Keeps every frame sent; delivers none."""

    def __init__(self):
        super().__init__(channel="recording")
        self.sent: list[can.Message] = []

    def send(self, msg, timeout=None):
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return None, False


# ----------------------------------------------------------------------------- E2E checker
@pytest.mark.parametrize("profile", [PROFILE_11, PROFILE_05], ids=["P11", "P05"])
@pytest.mark.parametrize("seed", range(4))
def test_c_checker_equals_python_checker(profile, seed):
    rng = random.Random(seed)
    length = 8 if profile is PROFILE_11 else 64
    data_id = 0x5200 + seed
    py = E2EChecker(data_id, profile, max_delta_counter=3, timeout=0.05)
    c = CE2EChecker(data_id, profile, max_delta_counter=3, timeout=0.05)
    counter, now = 0, 1000.0
    seen = set()
    for _ in range(3000):
        # steps and poll offsets that never land within a microsecond of a deadline (the C
        # checker counts whole microseconds)
        now += rng.choice((0.0011, 0.0023, 0.0107, 0.0331, 0.2003))
        kind = rng.random()
        if kind < 0.6:
            counter = (counter + 1) % profile.counter_modulus
        elif kind < 0.75:
            counter = (counter + rng.randint(2, 6)) % profile.counter_modulus
        # else: repeated
        data = bytearray(rng.randbytes(length))
        data[profile.counter_byte] = (data[profile.counter_byte] & ~profile.counter_mask) | counter
        if profile is PROFILE_11 and rng.random() < 0.03:
            data[1] |= 0x0F  # counter 15: never sent under Profile 11
        profile.protect(data, data_id)
        if rng.random() < 0.05:
            data[rng.randrange(length)] ^= 1 << rng.randrange(8)
        a, b = py.check(bytes(data), now), c.check(bytes(data), now)
        assert a == b
        seen.add(a.status)
        poll_at = now + rng.choice((0.0, 0.0213, 0.0617))
        assert py.poll(poll_at) == c.poll(poll_at)
        assert py.counters == c.counters
    assert len(seen) >= 5  # every check result occurred


# ----------------------------------------------------------------------------- mgw_link
def _link_setup(fs=1000.0, f0=10.0):
    cfg = TrackerConfig(fs=fs, f0=f0)
    est = ModeEstimator(cfg)
    chk = CE2EChecker(0x5200, PROFILE_11)
    io = kernel.ffi.new("mgw_link_io *")
    io.mode = 0
    io.invalid_mask = NODE_INVALID_MASK
    io.retuning_mask = STATUS_BITS["retuning"]
    io.publish_every = 1
    io.defer_after = 2**63 - 1
    return est, chk, io


def _snapshot(est, chk, io):
    return (bytes(kernel.ffi.buffer(est.state)), tuple(vars(chk.counters).values()),
            chk.cdata.last_counter, chk.cdata.synced, chk.cdata.deadline,
            io.counter_a, io.counter_b, io.last_index, io.unwrap_prev, io.estimates, io.value,
            io.previous, io.published)


def test_link_declines_off_path_frames_untouched():
    est, chk, io = _link_setup()
    d = est.decimation
    enc = Encoder()
    frames = [enc.filtered_sample(0, k * d, 0.1 * np.sin(0.7 * k), 0, False) for k in range(6)]
    # The first frame synchronises the checker on the general path.
    chk.check(bytes(frames[0].data), 0.0)
    est.update(float(np.float32(0.0)))
    io.last_index, io.unwrap_prev, io.now = 0, 0, 0
    lib = kernel.lib

    def call(data, **fields):
        for k, v in fields.items():
            setattr(io, k, v)
        before = _snapshot(est, chk, io)
        rc = lib.mgw_link_filtered(est.state, chk.cdata, bytes(data), len(data), io)
        return rc, before, _snapshot(est, chk, io)

    good = bytes(frames[1].data)

    def second_frame(skip: int = 0, **kwargs) -> bytes:
        """The frame at index D, with counter 1 + skip, built by a fresh encoder."""
        e = Encoder()
        for k in range(1 + skip):
            e.filtered_sample(0, 0, 0.0, 0, False)
        return bytes(e.filtered_sample(0, d, kwargs.get("value", 0.1), 0, kwargs.get("pending", False)).data)

    assert second_frame() != good and second_frame()[2:4] == good[2:4]  # same counter and index
    cases = {  # each differs from an acceptable frame in one respect only
        "wrong length": (good[:7], {}),
        "bad CRC": (bytes([good[0] ^ 1]) + good[1:], {}),
        "counter skipped": (second_frame(skip=1), {}),
        "counter repeated": (bytes(Encoder().filtered_sample(0, d, 0.1, 0, False).data), {}),
        "index not next": (good, {"last_index": d}),
        "unwrap too far": (good, {"unwrap_prev": d + 40000}),
        "pending output": (second_frame(pending=True), {}),
        "retune pending, not allowed": (good, {"allow_pending": 0}),
        "retry due": (good, {"defer_after": d - 1}),
    }
    for name, (data, fields) in cases.items():
        saved = (io.last_index, io.unwrap_prev)
        if name.startswith("retune pending"):
            est.state.pending = 1
        rc, before, after = call(data, **fields)
        est.state.pending = 0
        assert rc == lib.MGW_LINK_DEFER, name
        assert before == after, name
        io.last_index, io.unwrap_prev = saved
        io.defer_after = 2**63 - 1
    # The same frame is accepted by a checker that is synchronised and uses Profile 11 only.
    for name, other in (("not synchronised", CE2EChecker(0x5200, PROFILE_11)),
                        ("Profile 5 checker", CE2EChecker(0x5200, PROFILE_05))):
        if name == "Profile 5 checker":
            other.cdata.synced, other.cdata.last_counter = 1, 0
        before = (bytes(kernel.ffi.buffer(est.state)), bytes(kernel.ffi.buffer(other.cdata)))
        rc = lib.mgw_link_filtered(est.state, other.cdata, good, len(good), io)
        assert rc == lib.MGW_LINK_DEFER, name
        assert before == (bytes(kernel.ffi.buffer(est.state)), bytes(kernel.ffi.buffer(other.cdata))), name
    # With the retune requested but not acknowledged (allow_pending), it is taken.
    est.state.pending = 1
    rc, before, after = call(good, allow_pending=1)
    assert rc != lib.MGW_LINK_DEFER and before != after
    # Start again from the state before that call for the remaining checks.
    est, chk, io = _link_setup()
    chk.check(bytes(frames[0].data), 0.0)
    est.update(float(np.float32(0.0)))
    io.last_index, io.unwrap_prev, io.now = 0, 0, 0
    # A frame with another mode's CRC (Data ID) is declined too.
    other = Encoder().filtered_sample(1, d, 0.1, 0, False)
    rc, before, after = call(bytes(other.data))
    assert rc == lib.MGW_LINK_DEFER and before == after
    # The next frame in sequence is taken: counters advance, the estimator moves on.
    rc, before, after = call(good, counter_a=14, counter_b=3)
    assert rc in (lib.MGW_LINK_DONE, lib.MGW_LINK_FED)
    assert io.index == d and after[0] != before[0] and chk.counters.ok == 2
    if rc == lib.MGW_LINK_DONE:
        assert (io.counter_a, io.counter_b) == (0, 4)


def test_link_packs_what_the_encoder_packs():
    """DONE frames are byte for byte Encoder.modal_result of the same estimate."""
    est, chk, io = _link_setup()
    ref = ModeEstimator(est.config)
    d = est.decimation
    enc_tx, enc_ref = Encoder(), Encoder()
    rng = np.random.default_rng(3)
    y = np.zeros(400)
    for k in range(2, len(y)):  # a lightly damped AR(2) at about 10 Hz, decimated
        y[k] = 1.6 * y[k - 1] - 0.95 * y[k - 2] + rng.normal()
    frames = [enc_tx.filtered_sample(0, k * d, float(v), 0, False) for k, v in enumerate(y)]
    chk.check(bytes(frames[0].data), 0.0)
    v0 = float(np.float32(y[0]))
    est.update(v0)
    ref.update(v0)
    done = 0
    for k in range(1, len(frames)):
        io.last_index, io.unwrap_prev, io.now = (k - 1) * d, (k - 1) * d, k
        io.counter_a, io.counter_b = enc_ref.result_counters(0)
        data = bytes(frames[k].data)
        rc = kernel.lib.mgw_link_filtered(est.state, chk.cdata, data, len(data), io)
        action, e = ref.update(float(np.float32(y[k])))
        assert rc != kernel.lib.MGW_LINK_DEFER
        assert io.action == action
        got = (io.est.freq_hz, io.est.damping, io.est.freq_sigma_hz, io.est.damping_sigma,
               io.est.wavelet_freq_hz, io.est.status)
        assert got == e
        if rc == kernel.lib.MGW_LINK_DONE:
            status = e[5]
            flags = (0 if status & NODE_INVALID_MASK else 1) | (2 if status & STATUS_BITS["retuning"] else 0)
            want = enc_ref.modal_result(0, e[0], e[1], e[2], e[3], status=flags, index=k * d)
            assert [bytes(m.data) for m in want] == [bytes(io.frame_a), bytes(io.frame_b)]
            done += 1
    assert done > len(frames) // 2


@pytest.mark.parametrize("every", [0, 1, 3])
def test_link_carries_the_stream_from_call_to_call(every):
    """Set up once, io follows the stream: the place in it, the last two values, the estimate
    count; results are packed for the estimates number 0, N, 2N, ... (none with N = 0), the
    counters advancing only then; an instant past defer_after is declined."""
    est, chk, io = _link_setup()
    ref = ModeEstimator(est.config)
    d = est.decimation
    enc = Encoder()
    rng = np.random.default_rng(5)
    y = np.zeros(300)
    for k in range(2, len(y)):
        y[k] = 1.6 * y[k - 1] - 0.95 * y[k - 2] + rng.normal()
    frames = [bytes(enc.filtered_sample(0, k * d, float(v), 0, False).data) for k, v in enumerate(y)]
    chk.check(frames[0], 0.0)
    v0 = float(np.float32(y[0]))
    est.update(v0)
    ref.update(v0)
    io.last_index = io.unwrap_prev = 0
    io.value, io.previous = v0, 0.0
    io.publish_every = every
    io.counter_a, io.counter_b = 7, 11
    io.defer_after = 250 * d
    io.estimates = 5  # as if 5 estimates had gone before
    published, counted = 0, 5
    for k in range(1, len(frames)):
        before = _snapshot(est, chk, io)
        prev_value = io.value
        rc = kernel.lib.mgw_link_filtered(est.state, chk.cdata, frames[k], len(frames[k]), io)
        if k > 250:
            assert rc == kernel.lib.MGW_LINK_DEFER and _snapshot(est, chk, io) == before
            continue
        action, e = ref.update(float(np.float32(y[k])))
        assert rc != kernel.lib.MGW_LINK_DEFER
        assert io.index == io.last_index == io.unwrap_prev == k * d
        assert io.value == float(np.float32(y[k])) and io.previous == prev_value
        if rc == kernel.lib.MGW_LINK_FED:
            assert io.estimates == counted and not io.published
            ref_counted = counted + 1  # the caller counts it on its own path
            io.estimates = counted = ref_counted
            if action == 1:
                est.cancel_retune()
                ref.cancel_retune()
            continue
        due = every != 0 and counted % every == 0
        counted += 1
        assert io.estimates == counted and io.published == due
        if due:
            published += 1
            assert (io.counter_a, io.counter_b) == ((7 + published) % 15, (11 + published) % 15)
        else:
            assert (io.counter_a, io.counter_b) == before[5:7]
    assert bytes(kernel.ffi.buffer(est.state)) == bytes(kernel.ffi.buffer(ref.state))
    if every == 0:
        assert published == 0
    else:
        assert published > 200 // (every + 1)


# ----------------------------------------------------------------------------- the node
CELLS = ["clean", "loss 5 %", "burst 100 (resync)", "duplicates 5 %", "reorder w=3 5 %",
         "bit flip 2-4 bits 2 %", "tx loss 20 %", "accelerator restart"]


def _replay(frames, configs, fast, publish_every=1, stale_every=0):
    """Feed ``frames`` to a new node; with ``stale_every``, declare every mode stale (as a
    second of silence would) before every stale_every-th frame."""
    bus = RecordingBus()
    node = GatewayNode(bus, configs, idle_timeout=3.0, stale_after=1.0, fast=fast,
                       publish_every=publish_every)
    for k, m in enumerate(frames):
        if stale_every and k % stale_every == stale_every - 1:
            node.check_stale(max(link.last_rx or 0.0 for link in node.links) + 2.0)
        node.handle(m)
    bus.shutdown()
    return node, bus.sent


def _estimator_bytes(node):
    return [bytes(kernel.ffi.buffer(link.estimator.state)) for link in node.links]


@pytest.mark.virtual
@pytest.mark.parametrize("name", CELLS)
def test_common_path_equals_general_path(name):
    cell = next(c for c in fm.cells() if c.name == name)
    live = fm.run_cell(cell)
    assert not live.error, live.error
    _, configs = fm.simulate(0)
    fast, sent_fast = _replay(live.received, configs, fast=True)
    slow, sent_slow = _replay(live.received, configs, fast=False)
    assert slow.stats.common_frames == 0
    rows_fast, rows_slow = fast.rows(), slow.rows()
    assert len(rows_fast) == len(live.rows) > 0
    for col in rows_slow.dtype.names:  # bit for bit, NaN nowhere
        np.testing.assert_array_equal(rows_fast[col], rows_slow[col], err_msg=col)
        np.testing.assert_array_equal(live.rows[col], rows_slow[col], err_msg=col)
    assert [(m.arbitration_id, bytes(m.data)) for m in sent_fast] == \
           [(m.arbitration_id, bytes(m.data)) for m in sent_slow]
    assert fast.decoder.counters() == slow.decoder.counters()
    assert fast.decoder.frame_errors == slow.decoder.frame_errors
    assert _estimator_bytes(fast) == _estimator_bytes(slow)
    assert fast.encoder.frames_sent == slow.encoder.frames_sent
    for field in ("frames", "estimates", "retunes", "tune_requests", "tune_retries", "tunes_abandoned",
                  "samples_bridged", "gaps", "late_samples", "resyncs", "rejected_frames"):
        assert getattr(fast.stats, field) == getattr(slow.stats, field), field
    filtered = sum(1 for m in live.received if 0x200 <= m.arbitration_id < 0x210)
    assert fast.stats.common_frames > (0.9 if name == "clean" else 0.5) * filtered
    # Thinned results and stale marks on the same traffic: still the same.
    fast, sent_fast = _replay(live.received, configs, fast=True, publish_every=3, stale_every=500)
    slow, sent_slow = _replay(live.received, configs, fast=False, publish_every=3, stale_every=500)
    _assert_same_node(fast, sent_fast, slow, sent_slow)
    assert fast.stats.stale_events == slow.stats.stale_events > 0


def _assert_same_node(fast, sent_fast, slow, sent_slow):
    rows_fast, rows_slow = fast.rows(), slow.rows()
    assert len(rows_fast) == len(rows_slow) > 0
    for col in rows_slow.dtype.names:
        np.testing.assert_array_equal(rows_fast[col], rows_slow[col], err_msg=col)
    assert [(m.arbitration_id, bytes(m.data)) for m in sent_fast] == \
           [(m.arbitration_id, bytes(m.data)) for m in sent_slow]
    assert fast.decoder.counters() == slow.decoder.counters()
    assert _estimator_bytes(fast) == _estimator_bytes(slow)
    assert fast.encoder.frames_sent == slow.encoder.frames_sent


@pytest.mark.virtual
def test_common_path_through_retunes():
    """A drifting mode (rig-ramp): retune requests, acknowledges and filter transitions."""
    from firmware_sim import scenarios
    from firmware_sim.hil_loop import run_loop

    sc, sim, f0s = scenarios.simulate("rig-ramp", duration=60.0)
    configs = [TrackerConfig(fs=sim.fs, f0=f0, memory=sc.memory, cycles=sc.cycles) for f0 in f0s]
    received = []
    live, _ = run_loop("virtual:link-fastpath-ramp", sim.signal, sim.fs, configs, listener=received.append)
    fast, sent_fast = _replay(received, configs, fast=True)
    slow, sent_slow = _replay(received, configs, fast=False)
    _assert_same_node(fast, sent_fast, slow, sent_slow)
    for col in live.rows().dtype.names:
        np.testing.assert_array_equal(live.rows()[col], slow.rows()[col], err_msg=col)
    assert slow.stats.retunes >= 2 and fast.stats.retunes == slow.stats.retunes
    assert sum(m.arbitration_id == 0x080 for m in sent_fast) == slow.stats.tune_requests > 0
    filtered = sum(1 for m in received if 0x200 <= m.arbitration_id < 0x210)
    assert live.stats.common_frames > 0.8 * filtered


def test_common_path_while_requests_go_unanswered():
    """No accelerator answers: requests are retried and abandoned (bench-gateway's case)."""
    from gateway.cli.bench_gateway import make_frames

    frames, end = make_frames(1000.0, [10.0, 20.0], 20.0, seed=2)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    fast, sent_fast = _replay([*frames, end], configs, fast=True)
    slow, sent_slow = _replay([*frames, end], configs, fast=False)
    _assert_same_node(fast, sent_fast, slow, sent_slow)
    assert slow.stats.tune_retries > 0 and slow.stats.tunes_abandoned > 0
    assert fast.stats.tune_retries == slow.stats.tune_retries
    assert fast.stats.common_frames > 0.9 * len(frames)


# ----------------------------------------------------------------------------- Frame
def test_frame_deep_copy_is_an_independent_equal_message():
    f = Frame.classic(0x300, b"\x01\x02\x03\x04\x05\x06\x07\x08")
    plain = can.Message(arbitration_id=0x300, data=b"\x01\x02\x03\x04\x05\x06\x07\x08", is_extended_id=False)
    assert f.equals(plain, timestamp_delta=None, check_channel=True, check_direction=True)
    assert [getattr(f, s) for s in can.Message.__slots__[1:]] == \
           [getattr(plain, s) for s in can.Message.__slots__[1:]]
    g = copy.deepcopy(f)
    assert isinstance(g, Frame) and g.equals(f, timestamp_delta=0.0, check_channel=True)
    g.data[0] = 0xFF
    assert f.data[0] == 1
    fd = Frame(arbitration_id=0x210, data=bytes(64), is_fd=True, bitrate_switch=True, channel={"a": [1]})
    h = copy.deepcopy(fd)
    assert h.equals(fd, timestamp_delta=0.0) and h.channel == fd.channel and h.channel is not fd.channel
    # Through python-can's virtual bus, as any other frame.
    a = can.Bus(interface="virtual", channel="frame-copy-test")
    b = can.Bus(interface="virtual", channel="frame-copy-test")
    try:
        a.send(f)
        got = b.recv(timeout=1.0)
        assert got is not None and got is not f
        assert got.arbitration_id == 0x300 and bytes(got.data) == bytes(f.data) and got.dlc == 8
    finally:
        a.shutdown()
        b.shutdown()


# ----------------------------------------------------------------------------- C build
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("cc", ["gcc", "arm-none-eabi-gcc"])
def test_link_compiles_warnings_clean(tmp_path, cc, real):
    """csrc/mgw_link.c builds as the rest of csrc/: C99, no warnings, host and Cortex-M4F."""
    import os
    import shutil
    import subprocess

    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not on PATH (.ci/run installs it)")
    csrc = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "csrc")
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Wshadow", "-Wdouble-promotion",
             "-Werror", "-O2", "-fno-math-errno", "-I", csrc]
    if real == "float":
        flags.append("-DMGW_USE_FLOAT")
    if cc.startswith("arm-"):
        flags += ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-ffreestanding"]
    out = subprocess.run([cc, *flags, "-c", os.path.join(csrc, "mgw_link.c"), "-o", str(tmp_path / "l.o")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("fast", [True, False], ids=["common path", "general path"])
def test_publish_every_sends_every_nth_estimate_with_continuous_counters(fast):
    from gateway.cli.bench_gateway import make_frames
    from gateway.protocol import Decoder

    frames, end = make_frames(1000.0, [10.0, 20.0], 10.0, seed=4)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    bus = RecordingBus()
    node = GatewayNode(bus, configs, publish_every=5, fast=fast)
    for m in [*frames, end]:
        node.handle(m)
    rows = node.rows()
    results = [m for m in bus.sent if m.arbitration_id in (0x300, 0x301)]
    decoder = Decoder()
    decoded = [decoder.decode(m) for m in results]
    assert all(f.ok for f in decoded) and decoder.totals().lost == 0  # counters run on
    for mode in (0, 1):
        mine = rows[rows["mode"] == mode]
        want = mine[::5]
        got_a = [f for f in decoded if f.message == "ModalResultA" and f.signals["Mode"] == mode]
        assert len(got_a) == len(want) > 0
        np.testing.assert_allclose([f.signals["FreqHz"] for f in got_a], np.clip(want["freq_hz"], 0, 1677.7215),
                                   atol=0.6e-4)
        tags = [f.signals["IndexTag"] for f in got_a]
        assert tags == [int(round(t * 1000.0)) % 256 for t in want["time_s"]]
    with pytest.raises(ValueError, match="publish_every"):
        GatewayNode(RecordingBus(), configs, publish_every=0)


@pytest.mark.virtual
def test_paced_accelerator_keeps_pace_with_thinned_results():
    """emulate --max-ahead M with run --publish-every N (M >= N): the accelerator counts the
    instants each result stands for from its IndexTag, so it never waits out its timeout."""
    from firmware_sim import scenarios
    from firmware_sim.hil_loop import run_loop

    sc, sim, f0s = scenarios.simulate("rig", duration=20.0)
    configs = [TrackerConfig(fs=sim.fs, f0=f0, memory=sc.memory, cycles=sc.cycles) for f0 in f0s]
    node, accel = run_loop("virtual:link-fastpath-thinned", sim.signal, sim.fs, configs,
                           max_ahead=4, publish_every=4, max_seconds=60.0)
    assert node.stats.end_of_stream and node.stats.e2e["lost"] == 0
    assert accel.stats.flow_stalls == 0
    assert node.stats.estimates == sum(accel._sent_instants)


def test_decoder_state_is_the_same_with_and_without_the_common_path():
    """The common path adds no stream to the Decoder, and odd timeouts fall back to the
    Python checker instead of raising on bus data."""
    from gateway.protocol import Decoder

    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    fast, slow = (GatewayNode(RecordingBus(), configs, fast=f) for f in (True, False))
    assert fast.decoder.counters() == slow.decoder.counters() == {}
    msg = Encoder().filtered_sample(0, 12, 0.5, 0, False)
    for cycles in (0.0, 1e6):  # timeout 0 s and 10 000 s: outside the C checker's range
        decoder = Decoder(timeout_cycles=cycles)
        frame = decoder.decode(msg)
        assert frame.ok and decoder.filtered_stream(0) is None
    decoder = Decoder()
    assert decoder.filtered_stream(0) is None  # not before the stream's first frame
    assert decoder.decode(msg).ok and isinstance(decoder.filtered_stream(0)[0], CE2EChecker)
    # A frame whose data is None is rejected on both paths, not raised.
    for node in (fast, slow):
        for k in range(3):
            node.handle(Encoder().filtered_sample(0, 13 * k, 0.5, 0, False) if k == 0 else
                        can.Message(arbitration_id=0x200, data=None, is_extended_id=False))
    assert fast.stats.rejected_frames == slow.stats.rejected_frames == 2


def _loop_with_answers(fast, drop_pending=0, seconds=60.0):
    """Accelerator emulator in step with a node on a recording bus, answering its tune
    requests; the ``drop_pending``-th pending output (1-based) is lost on the way."""
    from firmware_sim.accelerator import Accelerator, TuneRejected
    from firmware_sim.plants import simulate
    from gateway.protocol import AckStatus
    from gateway.protocol.codec import load_database

    db = load_database()
    fs, f0s = 1000.0, [10.0, 20.0]
    sim = simulate("rig", fs=fs, duration=seconds, seed=2)
    accel = Accelerator(fs, f0s)
    bus = RecordingBus()
    node = GatewayNode(bus, [TrackerConfig(fs=fs, f0=f) for f in f0s], fast=fast)
    enc = Encoder()
    seen = pending = 0
    per_mode = {0: [0, 0], 1: [0, 0]}  # frames, of which on the common path
    for start in range(0, len(sim.signal), 100):
        for e in accel.push(sim.signal[start:start + 100]):
            msg = enc.filtered_sample(e.mode, e.index % 65536, e.value, e.tune_id, e.pending)
            if e.pending:
                pending += 1
                if pending == drop_pending:
                    continue
            before = node.stats.common_frames
            node.handle(msg)
            per_mode[e.mode][0] += 1
            per_mode[e.mode][1] += node.stats.common_frames - before
        for m in bus.sent[seen:]:
            if m.arbitration_id == 0x080:  # TuneRequest
                sig = db.decode_message(m.arbitration_id, bytes(m.data))
                mode, rid = int(sig["Mode"]), int(sig["RequestId"])
                try:
                    eff, status = accel.tune(mode, float(sig["FreqHz"]), float(sig["Cycles"]), rid), AckStatus.APPLIED
                except TuneRejected:
                    eff, status = accel.next_instant(mode), AckStatus.REJECTED_BUSY
                node.handle(enc.tune_ack(mode, rid, eff, status))
        seen = len(bus.sent)
    node.handle(enc.status("ACCEL", enc.frames_sent, 0, end_of_stream=True))
    bus.shutdown()
    return node, bus.sent, per_mode


def test_a_transition_lost_to_a_dropped_pending_frame_leaves_the_common_path_open():
    """The pending outputs that follow an abandoned transition can never pair: they must not
    keep the mode off the common path (they once did, for the rest of the run)."""
    fast, sent_fast, per_mode = _loop_with_answers(True, drop_pending=3)
    slow, sent_slow, _ = _loop_with_answers(False, drop_pending=3)
    assert slow.stats.transitions_lost == 1 and slow.stats.retunes >= 1
    _assert_same_node(fast, sent_fast, slow, sent_slow)
    for mode, (frames, common) in per_mode.items():
        assert common > 0.9 * frames, (mode, frames, common)
    assert all(link.early is None for link in fast.links)


def test_a_fractional_ack_timeout_works_on_both_paths():
    from gateway.cli.bench_gateway import make_frames

    frames, end = make_frames(1000.0, [10.0, 20.0], 20.0, seed=2)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    nodes = []
    for fast in (True, False):
        bus = RecordingBus()
        node = GatewayNode(bus, configs, fast=fast, ack_timeout=12.5)
        for m in [*frames, end]:
            node.handle(m)
        bus.shutdown()
        nodes.append((node, bus.sent))
    (fast, sent_fast), (slow, sent_slow) = nodes
    _assert_same_node(fast, sent_fast, slow, sent_slow)
    assert slow.stats.tune_retries > 0 and fast.stats.tune_retries == slow.stats.tune_retries


def test_run_leaves_no_mode_on_the_common_path_when_the_bus_falls_silent():
    """BusSilent (and BusLost) end run() with the Python-side state up to date."""
    from gateway.cli.bench_gateway import make_frames
    from gateway.node import BusSilent

    frames, _ = make_frames(1000.0, [10.0], 5.0, seed=1)

    class OnceBus(RecordingBus):
        def __init__(self, queue):
            super().__init__()
            self.queue = list(queue)

        def _recv_internal(self, timeout):
            return (self.queue.pop(0) if self.queue else None), False

    bus = OnceBus(frames)
    node = GatewayNode(bus, [TrackerConfig(fs=1000.0, f0=10.0)], idle_timeout=0.3)
    with pytest.raises(BusSilent):
        node.run()
    bus.shutdown()
    link = node.links[0]
    assert node._hot == {} and not link.hot and node.stats.common_frames > 0.9 * len(frames)
    assert link.last_index == link.stream[1].previous and link.estimates == node.stats.estimates
