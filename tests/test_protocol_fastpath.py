"""The C hot paths of the codec give exactly what the cantools paths give."""

import math
import random

import can
import pytest

from gateway.protocol import Decoder, Encoder
from gateway.protocol import codec

pytestmark = pytest.mark.skipif(codec._frames is None, reason="the C frame codec is not built")


def test_modal_result_bytes_identical():
    rng = random.Random(3)
    fast, slow = Encoder(), Encoder(fast=False)
    values = [0.0, 1e-9, 0.02, 9.2, 1677.7215, 2000.0, -1.0, math.inf, -math.inf, 0.65535, 0.7, 1.3107, 2.0]
    for i in range(3000):
        args = [rng.choice(values) if rng.random() < 0.3 else rng.uniform(-0.1, 20.0) for _ in range(4)]
        mode, status = rng.randrange(16), rng.randrange(4)
        index = None if rng.random() < 0.2 else rng.randrange(1 << 20)
        a = fast.modal_result(mode, *args, status=status, index=index)
        b = slow.modal_result(mode, *args, status=status, index=index)
        assert [(m.arbitration_id, bytes(m.data)) for m in a] == [(m.arbitration_id, bytes(m.data)) for m in b]
    assert fast.frames_sent == slow.frames_sent
    for enc in (fast, slow):
        with pytest.raises(ValueError):
            enc.modal_result(0, math.nan, 0.0, 0.0, 0.0)
        with pytest.raises(ValueError):
            enc.modal_result(16, 1.0, 0.0, 0.0, 0.0)


def test_filtered_sample_decode_identical():
    rng = random.Random(4)
    enc = Encoder()
    fast, slow = Decoder(clock=lambda: 0.0), Decoder(clock=lambda: 0.0, fast=False)
    for i in range(3000):
        mode = rng.randrange(16)
        msg = enc.filtered_sample(mode, rng.randrange(1 << 20), rng.uniform(-1e3, 1e3),
                                  rng.randrange(8), pending=rng.random() < 0.3)
        data = bytearray(msg.data)
        r = rng.random()
        if r < 0.1:
            data[rng.randrange(8)] ^= 1 << rng.randrange(8)  # corrupted
        elif r < 0.15:
            data = data[:7]  # wrong length
        elif r < 0.2:
            data[4:8] = b"\x00\x00\xc0\x7f"  # NaN, and a CRC to match
            from gateway.protocol.e2e import PROFILE_11
            PROFILE_11.protect(data, codec.message_specs()[f"FilteredSample_M{mode:02d}"].data_id)
        m = can.Message(arbitration_id=msg.arbitration_id, data=bytes(data), is_extended_id=False)
        assert repr(fast.decode(m)) == repr(slow.decode(m))  # repr: NaN values compare equal
    assert fast.totals() == slow.totals()
    assert fast.frame_errors == slow.frame_errors
