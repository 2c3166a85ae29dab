"""Tests of the CAN protocol: DBC, E2E protection, encode/decode round trips.

Tolerances of the round trips: float32 signals come back exactly as the value rounded to
float32; scaled integer signals come back within half a scale step (plus 1e-12 for the
float arithmetic of the scaling).
"""

import itertools
import math
import random
import struct

import can
import pytest

from gateway.protocol import (
    PROFILE_05,
    PROFILE_11,
    AckStatus,
    Decoder,
    E2EChecker,
    E2EStatus,
    Encoder,
    FrameError,
    IndexUnwrapper,
    ResultStatus,
    crc8_sae_j1850,
    load_database,
    message_specs,
    node_ids,
    unwrap_index,
)


def f32(value):
    """``value`` rounded to IEEE 754 float32."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def one_frame_of_each_type():
    """A frame of every message type (one per-mode FilteredSample), from a fresh Encoder."""
    enc = Encoder()
    return [
        enc.raw_sample(123456, -1.25),
        enc.raw_samples_fd(1_000_000, [0.5 * k for k in range(14)]),
        enc.filtered_sample(1, 4321, 3.5, tune_id=2, pending=True),
        enc.filtered_samples_fd(0, 77, [0.1 * k for k in range(13)], tune_id=5, index_step=10),
        enc.tune_request(1, 12.3456, 7.25, request_id=9),
        enc.tune_ack(1, 9, effective_index=2**31 + 5),
        *enc.modal_result(1, 12.34, 0.0123, 0.0021, 0.0004, ResultStatus.VALID, index=4321),
        enc.flight_condition(2**32 + 5, 123.456),
        *enc.flutter_report(1, 2, 0.75, 0.03, 150.0, 140.0, math.inf),
        enc.status("GATEWAY", frames_sent=17, e2e_errors=3),
    ]


def reprotect(data, message):
    """``data`` with its E2E CRC recomputed for ``message`` (a DBC message name)."""
    spec = message_specs()[message]
    data = bytearray(data)
    spec.profile.protect(data, spec.data_id)
    return data


def frame_with(msg, data):
    """A copy of python-can message ``msg`` with other data bytes."""
    return can.Message(arbitration_id=msg.arbitration_id, data=bytearray(data),
                       is_extended_id=msg.is_extended_id, is_fd=msg.is_fd)


# --- CRC and published vectors -------------------------------------------------------


def test_crc8_sae_j1850_check_value():
    assert crc8_sae_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize("counter, crc", [(0, 0xCC), (1, 0x91)])
def test_profile11_matches_published_vector(counter, crc):
    # Data ID 0x123, mode BOTH, 8 zero bytes except the counter in the low nibble of byte 1;
    # the values of the Profile 1/11 examples, as in the autosar-e2e package's tests.
    data = bytearray(8)
    data[1] = counter
    PROFILE_11.protect(data, 0x123)
    assert data[0] == crc


@pytest.mark.parametrize("counter, crc", [(0, b"\x1c\xca"), (1, b"\xcf\x8d")])
def test_profile05_matches_published_vector(counter, crc):
    # Data ID 0x1234, 8 zero bytes except the counter in byte 2 (Profile 5 example).
    data = bytearray(8)
    data[2] = counter
    PROFILE_05.protect(data, 0x1234)
    assert bytes(data[:2]) == crc


def test_crc8_misses_a_double_bit_error_on_64_bytes_but_crc16_catches_it():
    # Why the FD frames use Profile 5: 0x1D has period 255, so two flips 255 bits apart
    # in the CRC input cancel. Bits 16+8 and 16+8+255 of the P11 input (Data ID first)
    # are bits 8 and 263 of the frame.
    data = bytearray(random.Random(5).randbytes(64))
    for profile in (PROFILE_11, PROFILE_05):
        profile.protect(data, 0x5101)
    flipped = bytearray(data)
    for bit in (8, 8 + 255):
        flipped[bit // 8] ^= 0x80 >> (bit % 8)
    assert PROFILE_11.crc(flipped, 0x5101) == PROFILE_11.crc(data, 0x5101)
    assert not PROFILE_05.crc_ok(flipped, 0x5101)


# --- DBC ------------------------------------------------------------------------------


def test_dbc_loads_and_every_message_is_e2e_protected():
    db = load_database()
    specs = message_specs()
    assert len(db.messages) == len(specs) == 33
    for msg in db.messages:
        names = {s.name for s in msg.signals}
        assert {"CRC", "Counter"} <= names, msg.name
        assert not msg.is_extended_frame and msg.frame_id < 0x800
        profile = specs[msg.name].profile
        assert (msg.length, msg.is_fd, profile) in ((8, False, PROFILE_11), (64, True, PROFILE_05))
        assert sum(s.length for s in msg.signals) <= 8 * msg.length
    assert len({s.data_id for s in specs.values()}) == len(specs)
    assert sorted(s.mode for s in specs.values() if s.mode is not None) == list(range(16))
    assert node_ids() == {"DAQ": 1, "ACCEL": 2, "GATEWAY": 3}


def test_enums_match_the_dbc():
    db = load_database()
    choices = db.get_message_by_name("TuneAck").get_signal_by_name("AckStatus").choices
    assert {k: str(v) for k, v in choices.items()} == {
        0: "Applied", 1: "RejectedOutOfRange", 2: "RejectedBusy"}
    assert [a.value for a in AckStatus] == [0, 1, 2]
    status = db.get_message_by_name("ModalResultB").get_signal_by_name("Status")
    assert max(ResultStatus) < 2 ** status.length


# --- round trips ----------------------------------------------------------------------


def decode_all(frames):
    dec = Decoder()
    return [dec.decode(f, now=0.0) for f in frames]


def test_round_trip_of_every_frame_type():
    frames = decode_all(one_frame_of_each_type())
    assert all(f.ok for f in frames), [f.detail for f in frames if not f.ok]
    raw, raw_fd, filt, filt_fd, req, ack, res_a, res_b, fc, warn, margin, hb = frames

    assert raw.name == "RawSample" and raw.samples == ((123456, -1.25),)
    assert raw_fd.name == "RawSample" and raw_fd.message == "RawSampleFD"
    assert raw_fd.samples == tuple((1_000_000 + k, f32(0.5 * k)) for k in range(14))

    assert (filt.name, filt.message, filt.mode) == ("FilteredSample", "FilteredSample_M01", 1)
    assert (filt.signals["TuneId"], filt.signals["Pending"]) == (2, 1)
    assert filt.samples == ((4321, 3.5),)
    assert filt_fd.mode == 0 and filt_fd.signals["TuneId"] == 5
    assert filt_fd.samples == tuple((77 + 10 * k, f32(0.1 * k)) for k in range(13))

    assert (req.mode, req.signals["RequestId"]) == (1, 9)
    assert req.signals["FreqHz"] == pytest.approx(12.3456, abs=0.5e-4 + 1e-12)
    assert req.signals["Cycles"] == pytest.approx(7.25, abs=0.5e-3 + 1e-12)
    assert (ack.mode, ack.signals["RequestId"], ack.signals["EffectiveIndex"]) == (1, 9, 2**31 + 5)
    assert ack.signals["AckStatus"] == AckStatus.APPLIED

    assert res_a.signals["IndexTag"] == res_b.signals["IndexTag"] == 4321 % 256
    assert res_a.signals["FreqHz"] == pytest.approx(12.34, abs=0.5e-4 + 1e-12)
    assert res_a.signals["FreqSigma"] == pytest.approx(0.0021, abs=0.5e-5 + 1e-12)
    assert res_b.signals["Damping"] == pytest.approx(0.0123, abs=1e-5 + 1e-12)
    assert res_b.signals["DampingSigma"] == pytest.approx(0.0004, abs=0.5e-5 + 1e-12)
    assert res_b.signals["Status"] == ResultStatus.VALID

    assert fc.name == "FlightCondition" and fc.signals["SampleIndex"] == 5
    assert fc.signals["Airspeed"] == pytest.approx(123.456, abs=0.5e-2 + 1e-12)
    assert (warn.name, warn.signals["Method"], warn.signals["Level"]) == ("FlutterWarning", 1, 2)
    assert warn.signals["FlutterSpeed"] == pytest.approx(150.0, abs=0.5e-2 + 1e-12)
    assert warn.signals["FlutterSpeedLo"] == pytest.approx(140.0, abs=0.5e-2 + 1e-12)
    # +inf: no upper bound, sent as NotAvailable (raw 65535); undecoded choices give raw * scale
    assert warn.signals["FlutterSpeedHi"] == pytest.approx(655.35)
    assert (margin.signals["Method"], margin.signals["MarginValid"]) == (1, 1)
    assert margin.signals["Margin"] == f32(0.75)
    assert margin.signals["MarginSigmaRatio"] == pytest.approx(0.04, abs=0.5e-3 + 1e-12)

    assert hb.name == "Heartbeat" and hb.signals["Node"] == 3
    assert (hb.signals["FramesSent"], hb.signals["E2EErrors"]) == (17, 3)
    assert hb.signals["EndOfStream"] == 0


@pytest.mark.parametrize("seed", range(5))
def test_random_float32_values_round_trip_exactly(seed):
    rng = random.Random(seed)
    enc, dec = Encoder(), Decoder()
    for index in range(200):
        value = rng.uniform(-1e6, 1e6) * 10.0 ** rng.randint(-30, 30)
        got = dec.decode(enc.filtered_sample(3, index, value, tune_id=0), now=0.0)
        assert got.ok and got.samples == ((index, f32(value)),)


def test_fd_frames_round_trip_partial_batches():
    enc, dec = Encoder(), Decoder()
    raw = dec.decode(enc.raw_samples_fd(2**32 - 2, [1.0, 2.0, 3.0]), now=0.0)
    assert raw.ok and raw.signals["Count"] == 3
    assert raw.samples == ((2**32 - 2, 1.0), (2**32 - 1, 2.0), (2**32, 3.0))
    filt = dec.decode(enc.filtered_samples_fd(15, 500, [-4.5], tune_id=9, index_step=12,
                                              pending=True), now=0.0)
    assert filt.ok and filt.mode == 15 and filt.samples == ((500, -4.5),)
    assert (filt.signals["TuneId"], filt.signals["Pending"]) == (1, 1)


def test_modal_result_clamps_and_flags():
    enc, dec = Encoder(), Decoder()
    a, b = (dec.decode(m, now=0.0) for m in enc.modal_result(
        2, freq=5000.0, damping=-0.1, freq_sigma=math.inf, damping_sigma=0.01,
        status=ResultStatus.VALID | ResultStatus.RETUNING))
    assert a.ok and b.ok
    assert a.signals["FreqHz"] == pytest.approx(1677.7215)
    assert a.signals["FreqSigma"] == pytest.approx(0.65535)
    assert b.signals["Damping"] == 0
    assert ResultStatus(b.signals["Status"]) == (ResultStatus.VALID | ResultStatus.RETUNING
                                                 | ResultStatus.FREQ_CLAMPED
                                                 | ResultStatus.DAMPING_CLAMPED)
    # without an index, the tag is a per-mode sequence shared by A and B
    tags = [[dec.decode(m, now=0.0).signals["IndexTag"] for m in enc.modal_result(
        mode, 10.0, 0.01, 0.001, 0.001)] for mode in (2, 2, 3)]
    assert tags == [[1, 1], [2, 2], [0, 0]]


def test_heartbeat_wraps_and_saturates():
    enc, dec = Encoder(), Decoder()
    hb = dec.decode(enc.status(1, frames_sent=2**32 + 7, e2e_errors=10**6, end_of_stream=True))
    assert hb.message == "Heartbeat_DAQ" and hb.signals["Node"] == 1
    assert (hb.signals["FramesSent"], hb.signals["E2EErrors"], hb.signals["EndOfStream"]) == (
        7, 65535, 1)
    assert enc.frames_sent == 1


def test_flutter_report_not_available_and_clamps():
    """No prediction and no margin: NotAvailable (raw 65535, decoded 655.35 / 65.535 since the
    Decoder does not decode choices) and MarginValid 0; beyond the fields: clamped."""
    enc, dec = Encoder(), Decoder()
    warn, margin = (dec.decode(m, now=0.0) for m in enc.flutter_report(0, 0, None, None, None,
                                                                        math.nan, None))
    assert warn.ok and margin.ok
    assert [warn.signals[s] for s in ("FlutterSpeed", "FlutterSpeedLo", "FlutterSpeedHi")] == \
        pytest.approx([655.35] * 3)
    assert (margin.signals["MarginValid"], margin.signals["Margin"]) == (0, 0.0)
    assert margin.signals["MarginSigmaRatio"] == pytest.approx(65.535)
    warn, margin = (dec.decode(m, now=0.0) for m in enc.flutter_report(1, 1, -1e-3, 1.0, 1e4,
                                                                        655.345, 700.0))
    assert warn.ok and margin.ok
    assert [warn.signals[s] for s in ("FlutterSpeed", "FlutterSpeedLo", "FlutterSpeedHi")] == \
        pytest.approx([655.34] * 3)
    assert (margin.signals["MarginValid"], margin.signals["Margin"]) == (1, f32(-1e-3))
    assert margin.signals["MarginSigmaRatio"] == pytest.approx(65.534)
    zero = dec.decode(enc.flutter_report(0, 0, 0.0, 1.0, 1.0, 1.0, 1.0)[1], now=0.0)
    assert zero.signals["MarginValid"] == 1 and zero.signals["MarginSigmaRatio"] == \
        pytest.approx(65.535)  # a zero margin has no ratio
    assert enc.frames_sent == 6


@pytest.mark.parametrize("build", [
    lambda e: e.filtered_sample(16, 0, 1.0, 0),
    lambda e: e.tune_request(16, 10.0, 5.0, 1),
    lambda e: e.tune_request(0, 1677.8, 5.0, 1),
    lambda e: e.tune_request(0, 10.0, -1.0, 1),
    lambda e: e.raw_sample(0, math.nan),
    lambda e: e.raw_sample(0, 1e39),
    lambda e: e.raw_sample(-1, 0.0),
    lambda e: e.raw_samples_fd(0, [0.0] * 15),
    lambda e: e.raw_samples_fd(0, []),
    lambda e: e.filtered_samples_fd(0, 0, [1.0], 0, index_step=0),
    lambda e: e.modal_result(0, math.nan, 0.01, 0.001, 0.001),
    lambda e: e.status("NOBODY", 0, 0),
    lambda e: e.flight_condition(0, math.nan),
    lambda e: e.flight_condition(0, math.inf),
    lambda e: e.flight_condition(0, 655.36),
    lambda e: e.flight_condition(0, -0.01),
    lambda e: e.flight_condition(-1, 10.0),
    lambda e: e.flutter_report(2, 0, 1.0, 0.1, 100.0, 90.0, 110.0),
    lambda e: e.flutter_report(0, 3, 1.0, 0.1, 100.0, 90.0, 110.0),
    lambda e: e.flutter_report(0, 0, 1.0, 0.1, -1.0, 90.0, 110.0),
    lambda e: e.flutter_report(0, 0, 1.0, 0.1, 100.0, 90.0, -math.inf),
    lambda e: e.flutter_report(0, 0, math.inf, 0.1, 100.0, 90.0, 110.0),
    lambda e: e.flutter_report(0, 0, 1e39, 0.1, 100.0, 90.0, 110.0),
    lambda e: e.flutter_report(0, 0, 1.0, -0.1, 100.0, 90.0, 110.0),
])
def test_encoder_rejects_bad_arguments(build):
    with pytest.raises(ValueError):
        build(Encoder())


# --- E2E: corruption and masquerade ---------------------------------------------------


@pytest.mark.parametrize("frame", one_frame_of_each_type(), ids=lambda f: hex(f.arbitration_id))
def test_every_single_bit_flip_is_wrong_crc(frame):
    for bit in range(8 * len(frame.data)):
        data = bytearray(frame.data)
        data[bit // 8] ^= 1 << (bit % 8)
        got = Decoder().decode(frame_with(frame, data), now=0.0)
        assert got.e2e is E2EStatus.WRONG_CRC and got.error is FrameError.WRONG_CRC, bit
        assert not got.ok and not got.signals


@pytest.mark.parametrize("frame", [f for f in one_frame_of_each_type() if not f.is_fd],
                         ids=lambda f: hex(f.arbitration_id))
def test_every_double_bit_flip_of_a_classic_frame_is_caught(frame):
    spec = next(s for s in message_specs().values() if s.message.frame_id == frame.arbitration_id)
    for i, j in itertools.combinations(range(64), 2):
        data = bytearray(frame.data)
        data[i // 8] ^= 1 << (i % 8)
        data[j // 8] ^= 1 << (j % 8)
        assert not spec.profile.crc_ok(data, spec.data_id), (i, j)


def test_masquerade_is_wrong_crc():
    enc, dec = Encoder(), Decoder()
    request = enc.tune_request(0, 10.0, 5.0, 1)
    ack_id = load_database().get_message_by_name("TuneAck").frame_id
    # a well-formed TuneRequest showing up under the TuneAck ID
    moved = can.Message(arbitration_id=ack_id, data=request.data, is_extended_id=False)
    assert dec.decode(moved, now=0.0).e2e is E2EStatus.WRONG_CRC
    # a mode-0 filter output showing up as mode 1
    sample = enc.filtered_sample(0, 10, 1.0, 0)
    moved = can.Message(arbitration_id=sample.arbitration_id + 1, data=sample.data,
                        is_extended_id=False)
    assert dec.decode(moved, now=0.0).e2e is E2EStatus.WRONG_CRC
    # the right ID, but a CRC made with another data element's Data ID
    forged = reprotect(request.data, "TuneAck")
    assert dec.decode(frame_with(request, forged), now=0.0).e2e is E2EStatus.WRONG_CRC
    assert dec.totals().wrong_crc == 3


# --- E2E: counter sequences and timeout -----------------------------------------------


def p11_frame(counter, data_id=0x5100):
    data = bytearray(8)
    data[1] = counter
    PROFILE_11.protect(data, data_id)
    return data


def test_counter_sequence_statuses():
    checker = E2EChecker(0x5100, PROFILE_11, max_delta_counter=3)
    sequence = [(0, E2EStatus.OK, 0), (1, E2EStatus.OK, 0), (1, E2EStatus.REPEATED, 0),
                (3, E2EStatus.OK_SOME_LOST, 1), (6, E2EStatus.OK_SOME_LOST, 2),
                (11, E2EStatus.WRONG_SEQUENCE, 0), (12, E2EStatus.OK, 0),
                (14, E2EStatus.OK_SOME_LOST, 1), (0, E2EStatus.OK, 0),
                (13, E2EStatus.WRONG_SEQUENCE, 0), (1, E2EStatus.OK_SOME_LOST, 2),
                (15, E2EStatus.WRONG_SEQUENCE, 0), (2, E2EStatus.OK, 0)]
    for counter, status, lost in sequence:
        result = checker.check(p11_frame(counter))
        assert (result.status, result.lost) == (status, lost), counter
    assert checker.check(p11_frame(3, data_id=0x5101)).status is E2EStatus.WRONG_CRC
    assert checker.counters.as_dict() == {
        "ok": 5, "repeated": 1, "ok_some_lost": 4, "wrong_sequence": 3, "wrong_crc": 1,
        "no_new_data": 0, "lost": 6, "errors": 5}


def test_profile05_counter_wraps_at_256():
    checker = E2EChecker(0x5101, PROFILE_05, max_delta_counter=3)
    statuses = []
    for counter in (254, 255, 0, 2, 2):
        data = bytearray(64)
        data[2] = counter
        PROFILE_05.protect(data, 0x5101)
        statuses.append(checker.check(data).status)
    assert statuses == [E2EStatus.OK, E2EStatus.OK, E2EStatus.OK, E2EStatus.OK_SOME_LOST,
                        E2EStatus.REPEATED]


def test_decoder_sees_lost_and_repeated_frames_per_mode():
    enc, dec = Encoder(), Decoder()
    frames = [enc.filtered_sample(mode, i, float(i), 0) for i in range(6) for mode in (0, 1)]
    kept = frames[:4] + frames[8:] + [frames[-1]]  # mode 0 and 1 lose 2 frames; one repeat
    statuses = [(f.mode, f.e2e, f.lost) for f in (dec.decode(m, now=0.0) for m in kept)]
    assert statuses == [
        (0, E2EStatus.OK, 0), (1, E2EStatus.OK, 0), (0, E2EStatus.OK, 0), (1, E2EStatus.OK, 0),
        (0, E2EStatus.OK_SOME_LOST, 2), (1, E2EStatus.OK_SOME_LOST, 2),
        (0, E2EStatus.OK, 0), (1, E2EStatus.OK, 0), (1, E2EStatus.REPEATED, 0)]
    counters = dec.counters()
    assert counters[("FilteredSample_M00", 0)].lost == 2
    assert counters[("FilteredSample_M01", 1)].repeated == 1
    assert dec.totals().ok_some_lost == 2 and dec.error_count() == 1


def test_alive_counters_are_per_message_and_mode():
    enc = Encoder()
    counters = [PROFILE_11.counter(m.data) for m in (
        enc.tune_request(0, 10.0, 5.0, 1), enc.tune_request(1, 10.0, 5.0, 2),
        enc.tune_request(0, 10.0, 5.0, 3), enc.tune_ack(0, 1, 0))]
    assert counters == [0, 0, 1, 0]
    raw = [PROFILE_11.counter(enc.raw_sample(i, 0.0).data) for i in range(16)]
    assert raw == list(range(15)) + [0]


def test_no_new_data_after_timeout():
    enc, dec = Encoder(), Decoder(timeout_cycles=5)  # RawSample: 1 ms cycle -> 5 ms
    key = ("RawSample", None)
    first = enc.raw_sample(0, 0.0)
    dec.decode(first, now=0.0)
    assert dec.poll(now=0.0049) == []
    assert dec.poll(now=0.0051) == [(key, E2EStatus.NO_NEW_DATA)]
    assert dec.poll(now=0.0060) == []  # re-armed
    assert dec.poll(now=0.0102) == [(key, E2EStatus.NO_NEW_DATA)]
    dec.decode(first, now=0.0110)  # REPEATED is no new data: the deadline stays
    assert dec.poll(now=0.0153) == [(key, E2EStatus.NO_NEW_DATA)]
    dec.decode(enc.raw_sample(1, 0.0), now=0.0160)
    assert dec.poll(now=0.0200) == []
    assert dec.counters()[key].no_new_data == 3
    # event-driven messages are not supervised
    dec.decode(enc.tune_request(0, 10.0, 5.0, 1), now=0.0)
    assert [k for k, _ in dec.poll(now=100.0)] == [key]


# --- malformed input ------------------------------------------------------------------


def test_wrong_length_and_unknown_frames_give_a_status():
    enc, dec = Encoder(), Decoder()
    raw, fd = enc.raw_sample(1, 2.0), enc.raw_samples_fd(0, [1.0])
    cases = [
        (frame_with(raw, raw.data[:7]), FrameError.WRONG_LENGTH),
        (frame_with(raw, b""), FrameError.WRONG_LENGTH),
        (frame_with(fd, fd.data[:48]), FrameError.WRONG_LENGTH),
        (can.Message(arbitration_id=raw.arbitration_id, is_extended_id=False,
                     is_remote_frame=True, dlc=8), FrameError.WRONG_LENGTH),
        (can.Message(arbitration_id=0x7FF, data=raw.data, is_extended_id=False),
         FrameError.UNKNOWN_ID),
        (can.Message(arbitration_id=raw.arbitration_id, data=raw.data, is_extended_id=True),
         FrameError.UNKNOWN_ID),
        (can.Message(is_error_frame=True), FrameError.UNKNOWN_ID),
    ]
    for msg, error in cases:
        got = dec.decode(msg, now=0.0)
        assert got.error is error and not got.ok and got.detail, got
    assert dec.frame_errors[FrameError.WRONG_LENGTH] == 4
    assert dec.error_count() == 4  # unknown IDs are other traffic, not errors


def test_nan_and_out_of_range_values_with_valid_crc_are_bad_value():
    enc, dec = Encoder(), Decoder()
    raw = enc.raw_sample(5, 1.0)
    data = bytearray(raw.data)
    data[4:8] = struct.pack("<f", math.nan)
    got = dec.decode(frame_with(raw, reprotect(data, "RawSample")), now=0.0)
    assert got.error is FrameError.BAD_VALUE and got.e2e is E2EStatus.OK and not got.ok
    assert "Value" in got.detail

    fd = enc.raw_samples_fd(0, [1.0, 2.0])
    data = bytearray(fd.data)
    data[3] = 0  # Count = 0
    got = dec.decode(frame_with(fd, reprotect(data, "RawSampleFD")), now=0.0)
    assert got.error is FrameError.BAD_VALUE and "Count" in got.detail

    data = bytearray(fd.data)
    data[12:16] = struct.pack("<f", math.inf)  # Sample01 is valid (Count = 2)
    data[20:24] = struct.pack("<f", math.nan)  # Sample03 is padding and not looked at
    got = dec.decode(frame_with(fd, reprotect(data, "RawSampleFD")), now=0.0)
    assert got.error is FrameError.BAD_VALUE and "Sample01" in got.detail


def test_garbage_never_raises():
    rng = random.Random(7)
    ids = [m.frame_id for m in load_database().messages] + [0, 0x7FF, 0x123]
    dec = Decoder()
    for _ in range(3000):
        fd = rng.random() < 0.3
        length = rng.choice([0, 1, 7, 8, 12, 64] if fd else range(9))
        msg = can.Message(arbitration_id=rng.choice(ids), data=rng.randbytes(length),
                          is_extended_id=rng.random() < 0.1, is_fd=fd)
        got = dec.decode(msg, now=0.0)
        assert got.error is not None or got.e2e is not None


def test_garbage_with_a_valid_crc_never_raises():
    rng = random.Random(8)
    dec = Decoder()
    for _ in range(300):
        for spec in message_specs().values():
            data = reprotect(rng.randbytes(spec.message.length), spec.name)
            msg = can.Message(arbitration_id=spec.message.frame_id, data=data,
                              is_extended_id=False, is_fd=spec.message.is_fd)
            got = dec.decode(msg, now=0.0)
            assert got.e2e is not None and got.error in (None, FrameError.BAD_VALUE)
            assert got.error is None or got.detail


# --- sample index unwrap --------------------------------------------------------------


def test_unwrap_index_across_wrap_around():
    assert unwrap_index(5, None, 16) == 5
    assert unwrap_index(3, 65530, 16) == 65539
    assert unwrap_index(65530, 65539, 16) == 65530  # a step back stays a step back
    assert unwrap_index(0, 3 * 65536 - 1, 16) == 3 * 65536
    unwrap = IndexUnwrapper(bits=8)
    true = list(range(0, 5000, 37))
    assert [unwrap(i % 256) for i in true] == true


def test_decoder_unwraps_sample_indices():
    enc, dec = Encoder(), Decoder()
    filtered = [dec.decode(enc.filtered_sample(0, i, 0.0, 0), now=0.0).samples[0][0]
                for i in range(65536 - 30, 65536 + 3 * 65536, 10000)]
    assert filtered == list(range(65536 - 30, 65536 + 3 * 65536, 10000))
    raw = [dec.decode(enc.raw_sample(i, 0.0), now=0.0).samples[0][0]
           for i in range(2**20 - 3, 2**20 + 3)]
    assert raw == list(range(2**20 - 3, 2**20 + 3))
    # TuneAck's 32-bit effective index is unwrapped against the receiver's own index
    ack = dec.decode(enc.tune_ack(0, 1, effective_index=2**32 + 100), now=0.0)
    assert unwrap_index(ack.signals["EffectiveIndex"], 2**32 + 90, 32) == 2**32 + 100
