"""atheris harness: gateway.protocol.Decoder.decode (and GatewayNode.handle) on arbitrary frames.

Each input is a sequence of frames: arbitration id (any known id, or any 11/29-bit value),
flags (extended, remote, error, FD), a DLC/length and data bytes. The decoder must never
raise (unknown ids, wrong lengths, bad CRCs and bad values come back as a status), and a
gateway node fed the same frames must not raise either and must never emit a NaN.
Frames that pass the CRC are rare in random input, so half of them get a valid CRC
computed for their id (random payloads behind a correct E2E header).
"""

import math
import sys

import atheris

with atheris.instrument_imports():
    import can

    from gateway.config import TrackerConfig
    from gateway.node import GatewayNode
    from gateway.protocol import Decoder, message_specs

SPECS = list(message_specs().values())
IDS = [s.message.frame_id for s in SPECS]
BY_ID = {s.message.frame_id: s for s in SPECS}


class NullBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="null")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return None, False


def frames(fdp):
    while fdp.remaining_bytes() > 2:
        pick = fdp.ConsumeIntInRange(0, 3)
        ext = pick == 3
        if pick < 3:
            arb = IDS[fdp.ConsumeIntInRange(0, len(IDS) - 1)]
        else:
            arb = fdp.ConsumeIntInRange(0, 0x1FFFFFFF)
        flags = fdp.ConsumeIntInRange(0, 15)
        fd = bool(flags & 8)
        n = fdp.ConsumeIntInRange(0, 64 if fd else 8)
        data = bytearray(fdp.ConsumeBytes(n))
        spec = BY_ID.get(arb)
        if spec is not None and flags & 1 and len(data) == spec.message.length:
            spec.profile.protect(data, spec.data_id)
        yield can.Message(arbitration_id=arb, is_extended_id=ext, is_remote_frame=bool(flags & 2),
                          is_error_frame=bool(flags & 4), is_fd=fd, data=bytes(data),
                          dlc=len(data), check=False)


NODE_CONFIGS = [TrackerConfig(fs=1000.0, f0=10.0, memory=2.0), TrackerConfig(fs=1000.0, f0=37.0, memory=2.0)]


def TestOneInput(data: bytes) -> None:
    fdp = atheris.FuzzedDataProvider(data)
    decoder = Decoder(clock=lambda: 0.0)
    node = GatewayNode(NullBus(), NODE_CONFIGS, publish=fdp.ConsumeBool())
    for msg in frames(fdp):
        frame = decoder.decode(msg, now=0.0)
        assert frame.error is not None or frame.e2e is not None
        for _, value in frame.samples:
            assert math.isfinite(value)
        node.handle(msg)
    for row in node._rows:
        assert all(math.isfinite(v) for v in row[2:7]), row


if __name__ == "__main__":
    atheris.Setup(sys.argv, TestOneInput)
    atheris.Fuzz()
