"""The gateway node's protocol pieces: the C and Python E2E checkers agree, publish_every
thins the results with continuous counters, a paced accelerator keeps pace with thinned
results, and the node's Frame is a python-can message with a cheap, independent copy."""

from __future__ import annotations

import copy
import random

import can
import pytest

from gateway.config import TrackerConfig
from gateway.node import GatewayNode
from gateway.protocol import CE2EChecker, E2EChecker, PROFILE_05, PROFILE_11
from gateway.protocol.frame import Frame
from conftest import RecordingBus, assert_result_frames_carry_row

kernel = pytest.importorskip("gateway._mgw_kernel", reason="the C kernel is not built")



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


# ----------------------------------------------------------------------------- publishing
def test_publish_every_sends_every_nth_estimate_with_continuous_counters():
    from gateway.cli.bench_gateway import make_frames
    from gateway.protocol import Decoder

    frames, end = make_frames(1000.0, [10.0, 20.0], 10.0, seed=4)
    configs = [TrackerConfig(fs=1000.0, f0=f) for f in (10.0, 20.0)]
    bus = RecordingBus()
    node = GatewayNode(bus, configs, publish_every=5, configure=False)
    for m in [*frames, end]:
        node.handle(m)
    rows = node.rows()
    results = [m for m in bus.sent if m.arbitration_id in (0x300, 0x301)]
    decoder = Decoder(fast=False)  # cantools and the Python E2E checkers: not the C that packed them
    decoded = [decoder.decode(m) for m in results]
    assert all(f.ok for f in decoded) and decoder.totals().lost == 0  # counters run on
    for mode in (0, 1):
        mine = rows[rows["mode"] == mode]
        want = mine[::5]
        got_a = [f for f in decoded if f.message == "ModalResultA" and f.signals["Mode"] == mode]
        got_b = [f for f in decoded if f.message == "ModalResultB" and f.signals["Mode"] == mode]
        assert len(got_a) == len(got_b) == len(want) > 0
        for a, b, row in zip(got_a, got_b, want):
            assert_result_frames_carry_row(a, b, row)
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
    node, accel = run_loop("virtual:node-thinned", sim.signal, sim.fs, configs,
                           max_ahead=4, publish_every=4, max_seconds=60.0)
    assert node.stats.end_of_stream and node.stats.e2e["lost"] == 0
    assert accel.stats.flow_stalls == 0
    assert node.stats.estimates == sum(accel._sent_instants)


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
