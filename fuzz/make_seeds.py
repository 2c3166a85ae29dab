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


def link_seeds():
    # fuzz_link: mode/estimator byte, f0 byte, then 11-byte records (control, jitter, float32
    # value, tail): a clean AR(2) stream at 10 Hz (control 0x0F: valid CRC, next counter, next
    # index, Pending clear), one with some defects, one with allow_pending set.
    rng = np.random.default_rng(5)
    y = np.zeros(600)
    for k in range(2, y.size):
        y[k] = 1.6 * y[k - 1] - 0.95 * y[k - 2] + rng.standard_normal()
    for name, head, controls in (("clean", bytes([0, 9]), [0x0F] * y.size),
                                 ("defects", bytes([0x13, 19]), [0x0F, 0x0F, 0x0D, 0x0B, 0x07, 0x2F, 0x4F] * 86),
                                 ("pending", bytes([0x02, 29]), [0x1F] * y.size)):
        recs = b"".join(bytes([c, k % 256]) + struct.pack("<f", v) + bytes(5)
                        for k, (c, v) in enumerate(zip(controls, y)))
        write("link", name, head + recs)


if __name__ == "__main__":
    kernel_seeds()
    frame_seeds()
    signal_seeds()
    link_seeds()
