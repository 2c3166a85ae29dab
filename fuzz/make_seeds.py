"""Writes the seed corpora fuzz/corpus/<target>/ (a few valid inputs each; run once, kept in git)."""

import math
import os
import struct

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def write(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def kernel_seeds():
    # mapped config: fs byte, f0 u16, cycles, memory, tolerance, min_retune, spp, estimator/adapt
    fs = 1000.0
    fs_byte = round((math.log10(fs) - 1) / 4 * 255)
    fs_eff = 10 ** (1 + 4 * fs_byte / 255)
    for k, (f0, est, how) in enumerate([(10.0, 0b100, 0), (37.0, 0b101, 2), (120.0, 0b000, 4)]):
        f0_u16 = round(f0 / (fs_eff * 0.6) * 65536 - 1)
        cfg = bytes([how, fs_byte]) + struct.pack("<H", f0_u16) + bytes([48, 160, 4, 32, 48, est])
        t = np.arange(1500) / fs_eff
        rng = np.random.default_rng(k)
        x = np.sin(2 * np.pi * f0 * t) * np.exp(-0.1 * t) + 0.1 * rng.standard_normal(t.size)
        samples = x.astype("<f4").tobytes() if how & 2 else x.astype("<f8").tobytes()
        write("kernel", f"mapped-{k}", cfg + samples[:8000])
    raw = bytes([1]) + struct.pack("<7d", 1000.0, 10.0, 3.0, 5.0, 0.02, 1.0, 8.0) + bytes([0, 1])
    write("kernel", "raw-0", raw + np.zeros(400).tobytes())
    write("kernel_f32", "mapped-0", open(os.path.join(HERE, "corpus", "kernel", "mapped-1"), "rb").read())


def frame_seeds():
    from gateway.protocol import Encoder

    enc = Encoder()
    msgs = [enc.tune_request(0, 12.5, 3.0, 1), enc.tune_ack(0, 1, 1234, 0),
            enc.raw_sample(7, 0.25), enc.filtered_sample(3, 99, -1.5, 2, True),
            *enc.modal_result(1, 10.0, 0.02, 0.01, 0.001, index=12), enc.status("ACCEL", 5, 0),
            enc.raw_samples_fd(10, [0.5] * 14), enc.filtered_samples_fd(2, 40, [1.0, 2.0], 1, 13)]
    kinds = {0x80: 0, 0x81: 1, 0x100: 2, 0x101: 3, 0x300: 6, 0x301: 7, 0x702: 8, 0x210: 5}
    for k, m in enumerate(msgs):
        arb = m.arbitration_id
        kind = 4 if 0x200 <= arb < 0x210 else kinds[arb]
        sub = arb - 0x200 if kind == 4 else (2 if kind == 8 else 0)
        # fuzz_frames: kind-1, len, sub, flags, bytes (kind index is 1 + byte % 9)
        write("frames", f"frame-{k}", bytes([kind, len(m.data), sub, 0]) + bytes(m.data))
        # fuzz_protocol: pick (0..2 = known id), id index, flags, length, data (atheris FDP order
        # is not byte-aligned with this; the seeds are still valid starting points)
        write("protocol", f"frame-{k}", bytes(m.data) + struct.pack("<H", arb))


def signal_seeds():
    write("signal_io", "csv-header", b"\x01value\n0.5\n-1.25\n3e-3\n")
    write("signal_io", "csv-plain", b"\x001\n2\n3\n")
    import io

    buf = io.BytesIO()
    np.save(buf, np.linspace(0, 1, 8))
    write("signal_io", "npy", b"\x02" + buf.getvalue())


def channel_seeds():
    # fuzz_channel: estimator/publish_every/max_bridge byte, f0 byte, then 12-byte records
    # (kind and control, jitter, float32 value, count, request-id byte, time step in ms, two
    # status bytes): a clean classic stream at 10 Hz with acknowledges, the same as FD frames,
    # and one with corrupt frames and gaps; each ends with a stale check and the end of stream.
    import math
    import random

    def rec(kind, flags, jitter=0, value=0.0, b6=0, b7=0, dt=10, b10=1, b11=0):
        return (bytes([kind | flags, jitter]) + struct.pack("<f", value) + bytes([b6, b7])
                + struct.pack("<H", dt) + bytes([b10, b11]))

    for seed in range(3):
        rng = random.Random(seed)
        out = bytes([seed * 9 & 0xFF, 9])
        for k in range(300):
            v = math.sin(2 * math.pi * 10 * k * 0.0125) + 0.1 * rng.gauss(0, 1)
            out += rec(0 if seed != 1 else 1, 0x30, value=v, b6=12, b7=1, dt=12)
            if k % 50 == 49:
                out += rec(2, 0x10, jitter=3, b10=1, b11=0)
            if seed == 2 and k % 70 == 69:
                out += rec(0, 0x08 | 0x10, value=v)  # a corrupt frame
                out += rec(0, 0x00, jitter=40, value=v)  # a gap
        out += rec(3, 0, dt=2000) + rec(6, 0)
        write("channel", f"seed{seed}", out)


if __name__ == "__main__":
    kernel_seeds()
    frame_seeds()
    signal_seeds()
    channel_seeds()
