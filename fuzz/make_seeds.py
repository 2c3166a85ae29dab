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
    # a filter started 40 % above a randomly excited 10 Hz mode: re-acquired after about a
    # second through the scan of the input ring (mgw_rescan.c), swapped at once
    f0_u16 = round(14.0 / (fs_eff * 0.6) * 65536 - 1)
    cfg = bytes([2, fs_byte]) + struct.pack("<H", f0_u16) + bytes([48, 109, 4, 32, 48, 0b100])
    rng = np.random.default_rng(3)
    w, z = 2 * np.pi * 10.0 / fs_eff, 0.02
    r = math.exp(-z * w)
    x = np.zeros(2045)
    e = rng.standard_normal(2045)
    for i in range(2, x.size):
        x[i] = 2 * r * math.cos(w * math.sqrt(1 - z * z)) * x[i - 1] - r * r * x[i - 2] + e[i]
    x = x / np.std(x) + 0.05 * rng.standard_normal(x.size)
    write("kernel", "mapped-reacquire", cfg + x.astype("<f4").tobytes())
    raw = bytes([1]) + struct.pack("<7d", 1000.0, 10.0, 3.0, 5.0, 0.02, 1.0, 8.0) + bytes([0, 1])
    write("kernel", "raw-0", raw + np.zeros(400).tobytes())
    write("kernel_f32", "mapped-0", open(os.path.join(HERE, "corpus", "kernel", "mapped-1"), "rb").read())


def pair_seeds():
    """Mapped configurations (fs 200 Hz-ish, a 5 / 9 Hz pair, memory 5 s or none) with a
    two-mode response; one raw configuration."""
    rng = np.random.default_rng(7)
    n = 2000
    t = np.arange(n) / 200.0
    x = np.sin(2 * np.pi * 5.0 * t) * np.exp(-0.5 * (t % 2)) + 0.3 * np.sin(2 * np.pi * 9.0 * t) \
        + 0.1 * rng.standard_normal(n)
    fs_byte = round((np.log10(200.0) - 1.0) / 4.0 * 255)
    for k, (how, mem) in enumerate([(0, 25), (2, 255), (4, 25), (8, 10)]):
        cfg = bytes([how, fs_byte, round(5.0 / (200.0 * 0.3) * 256) - 1, round((9.0 / 5.0 - 1) / 3 * 255), mem, 24, 4, 12])
        samples = x.astype(np.float32).tobytes() if how & 2 else x.tobytes()
        write("pair", f"mapped-{k}", cfg + samples[:8000])
    raw = bytes([1]) + np.array([200.0, 5.0, 9.0, 5.0, 5.0]).tobytes() + bytes([4, 12])
    write("pair", "raw-0", raw + x[:400].tobytes())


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


def gateway_seeds():
    # fuzz_gateway: n_modes/configure/max_bridge/estimator/cycles byte, f0 byte, then 12-byte
    # records (kind and flags, mode and RequestId choice, float32 value, counter, index jump,
    # time step in ms, count/length, step/status): the start-up handshake then a classic
    # stream of three modes, the same with FD frames, a rejected configuration followed by a
    # stream with corrupt frames, unserved modes and random frames, an accelerator that never
    # answers, one that answers but never streams, no configuration at all, and a mode whose
    # cycles no TuneRequest can carry.
    import random

    FS, FD, ACK, RANDOM, TICK, BUS_OFF, BUS_FAILED, FINISH = range(8)
    CRC, LEN, NEXT_CTR, NEXT_IDX, PENDING = 0x08, 0x10, 0x20, 0x40, 0x80
    UNSERVED, RID_IN_FLIGHT, RID_RANDOM = 0x10, 0x20, 0x60

    def rec(kind, flags=0, b1=0, value=0.0, b6=0, b7=0, dt=10, b10=0, b11=0):
        raw = value if isinstance(value, bytes) else struct.pack("<f", value)
        return bytes([kind | flags, b1]) + raw + bytes([b6, b7]) + struct.pack("<H", dt) + bytes([b10, b11])

    def head(n, configure, bridge_sel, f0, ls=False, bad_cycles=False):
        return bytes([(n - 1) | (4 if configure else 0) | bridge_sel << 3 | (0x40 if ls else 0)
                      | (0x80 if bad_cycles else 0), f0 - 1])

    def decim(f):
        return max(1, math.floor(1000.0 / (8.0 * f) + 0.5))

    def acks(n, status=0):
        return b"".join(rec(ACK, NEXT_CTR, b1=m, dt=5, b11=status) for m in range(n))

    def stream(n, f0, rounds, rng, fd=False, noise=0.1, tick_every=20, drift=1.0, pairs=False):
        # drift: the signal's frequency over the filter's (a retune); pairs: each classic
        # sample followed by the pending filter's at the same index (a transition)
        out, k, phase = b"", 0, [0.0] * n
        for i in range(rounds):
            for m in range(n):
                f = f0 * (1 + m / 3)
                d = decim(f)
                f *= drift
                if fd:
                    vals = 13
                    v = math.sin(phase[m]) + noise * rng.gauss(0, 1)
                    phase[m] += 2 * math.pi * f * d * vals / 1000.0
                    out += rec(FD, NEXT_CTR | NEXT_IDX, b1=m, value=v, dt=4, b10=12, b11=1)
                else:
                    v = math.sin(phase[m]) + noise * rng.gauss(0, 1)
                    phase[m] += 2 * math.pi * f * d / 1000.0
                    out += rec(FS, NEXT_CTR | NEXT_IDX, b1=m, value=v, dt=4)
                    if pairs:
                        out += rec(FS, NEXT_CTR | PENDING, b1=m, value=v, dt=0)
                k += 1
                if k % tick_every == 0:
                    out += rec(TICK, dt=0)
        return out

    rng = random.Random(0)
    out = head(3, True, 6, 10) + acks(3) + stream(3, 10.0, 150, rng)
    out += rec(ACK, NEXT_CTR, b1=RID_IN_FLIGHT | 1) + stream(3, 10.0, 40, rng)
    out += rec(BUS_OFF) + rec(TICK, dt=2000) + rec(BUS_FAILED) + stream(3, 10.0, 15, rng)
    write("gateway", "handshake-classic", out + rec(FINISH))

    rng = random.Random(1)
    out = head(2, True, 5, 20) + acks(2) + stream(2, 20.0, 120, rng, fd=True, tick_every=8)
    out += rec(ACK, NEXT_CTR, b1=RID_IN_FLIGHT) + stream(2, 20.0, 60, rng, fd=True, tick_every=8)
    write("gateway", "handshake-fd", out + rec(TICK, dt=1500) + rec(FINISH))

    # a retune: at 1 Hz (decimation 125) the estimator's 20 s memory fills in 160 samples
    rng = random.Random(7)
    out = head(2, True, 6, 1) + acks(2) + stream(2, 1.0, 230, rng, drift=1.15)
    out += b"".join(rec(ACK, NEXT_CTR, b1=RID_IN_FLIGHT | m) for m in range(2))
    out += stream(2, 1.0, 40, rng, drift=1.15, pairs=True)
    write("gateway", "retune", out + rec(TICK) + rec(FINISH))

    # a re-acquisition: the 2 Hz mode at 3.2 Hz, out of its filter's band (the scan is asked
    # after about 160 instants, within -max_len); the accelerator's RescanResult (Moved, about
    # 3 Hz, the history the estimator needs) and 20 of its 21 history outputs (the last one
    # predicted at the swap), then the stream goes on
    # (the same answered Kept, and Refused: the re-acquisition cancelled, the fallback)
    for name, outcome in (("reacquire", 0), ("reacquire-kept", 1), ("reacquire-refused", 2)):
        rng = random.Random(8)
        out = head(1, True, 6, 2) + acks(1) + stream(1, 2.0, 200, rng, drift=1.6)
        out += rec(ACK, NEXT_CTR, b1=0x80 | RID_IN_FLIGHT, value=bytes([255, 0, 0, 0]), b10=0, b11=outcome)
        out += b"".join(rec(FS, NEXT_CTR | NEXT_IDX | PENDING, value=math.sin(0.9 * k), dt=0) for k in range(20))
        out += stream(1, 2.0, 80, rng, drift=1.6)
        write("gateway", name, out + rec(TICK) + rec(FINISH))

    rng = random.Random(2)
    out = head(4, True, 6, 15) + rec(ACK, NEXT_CTR, b1=0, b11=2)  # busy: asked again
    out += rec(TICK, dt=250) * 3 + rec(ACK, NEXT_CTR, b1=0, b11=1)  # rejected
    body = stream(4, 15.0, 130, rng)
    recs = [body[i:i + 12] for i in range(0, len(body), 12)]
    for i in range(10, len(recs), 25):
        recs[i] = bytes([recs[i][0] | CRC]) + recs[i][1:6] + bytes([i % 8, 3]) + recs[i][8:11] + bytes([i % 8])
        recs.insert(i + 1, rec(FS, 0, b1=UNSERVED | (i & 15), value=0.5))
        recs.insert(i + 2, rec(RANDOM, 0, value=bytes([i % 8, 0x80, i & 0xFF, 7]), b6=i % 15, b10=8 if i % 2 else 64))
        recs.insert(i + 3, rec(FS, NEXT_CTR, b1=i % 4, value=0.25, b7=9))  # a gap
    out += b"".join(recs) + rec(ACK, CRC | NEXT_CTR, b1=1, b6=3) + rec(FD, CRC, b1=2, b6=17, b10=4)
    out += rec(ACK, NEXT_CTR, b1=UNSERVED | 3) + rec(FD, LEN, b1=0, b10=20)
    write("gateway", "rejected-then-stream", out + rec(TICK, dt=3000) + rec(FINISH))

    out = head(1, True, 3, 30) + rec(TICK, dt=200) * 55  # never answered: ERR_SILENT
    write("gateway", "silent", out + stream(1, 30.0, 50, random.Random(3)) + rec(FINISH))

    out = head(2, True, 2, 50) + acks(2) + rec(TICK, dt=200) * 55  # ERR_NO_STREAM
    write("gateway", "no-stream", out + stream(2, 50.0, 40, random.Random(4)) + rec(FINISH))

    rng = random.Random(5)
    body = stream(1, 8.0, 400, rng, tick_every=30)
    recs = [body[i:i + 12] for i in range(0, len(body), 12)]
    for i in range(40, len(recs), 60):
        jump = 16 if i % 120 == 40 else 40  # 7 instants bridged, or a resync
        recs[i] = bytes([recs[i][0] & ~NEXT_IDX & 0xFF]) + recs[i][1:7] + bytes([jump]) + recs[i][8:]
    out = head(1, False, 7, 8, ls=True) + b"".join(recs) + rec(TICK, dt=1200)
    write("gateway", "no-configure", out + rec(BUS_FAILED) + stream(1, 8.0, 30, rng) + rec(FINISH))

    out = head(2, True, 4, 40, bad_cycles=True) + acks(2) + stream(2, 40.0, 60, random.Random(6))
    write("gateway", "bad-cycles", out + rec(TICK, dt=11000) + rec(FINISH))


def acquire_seeds():
    # fuzz_acquire: band low end and record byte, width byte, modes/separation/flutter/cycles/
    # estimator byte, then 8-byte records (kind, 6 bytes, time step in ms): a scan completed
    # at once with three resonances (a line among them) and its handshake, the same bin by bin
    # out of order with repeats and a corrupt one, a flat scan (no mode), too few modes for
    # the flutter pair, a template of more cycles than a TuneRequest carries, an accelerator
    # that never answers (the bound); the pair from the scan, and a scan of one mode for it.
    BIN, BAD_BIN, ALL_BINS, RANDOM, TICK, ACK, FILTERED, FINISH = range(8)

    def head(lo_sel, seconds_sel, width, most, separate=True, flutter=False, cycles_sel=0, ls=False):
        return bytes([lo_sel | seconds_sel << 6, width,
                      (most - 1) | (8 if separate else 0) | (16 if flutter else 0) | cycles_sel << 5
                      | (0x80 if ls else 0)])

    def rec(kind, b1=0, b2=0, b3=0, b4=0, b5=0, b6=0, dt=1):
        return bytes([kind, b1, b2, b3, b4, b5, b6, dt])

    def handshake(n):
        out = b"".join(rec(ACK, m, 0) for m in range(n))
        return out + b"".join(rec(FILTERED, m % n, 100 + m) for m in range(60)) + rec(TICK, 2) + rec(FINISH)

    # 8 Hz .. 40 Hz over 60 s: resonances at bins (n/256) x 60, 100, 180, the first a line
    write("acquire", "complete-3", head(15, 1, 112, 8) + rec(ALL_BINS, 60, 100, 180, 1) + handshake(2))
    write("acquire", "complete-1", head(15, 1, 112, 1, separate=False) + rec(ALL_BINS, 60, 100, 180, 0)
          + handshake(1))
    bins = b"".join(rec(BIN, k & 255, k >> 8, 120 + (k % 7), k % 200, 250) for k in range(111, -1, -3))
    write("acquire", "bin-by-bin", head(15, 1, 112, 4) + bins + rec(BAD_BIN, 3, 0, 120, 0, 250, 0x45)
          + rec(BIN, 10, 0, 121, 0, 250, 0, 5) + rec(TICK, 60) + rec(ALL_BINS, 90, 30, 200, 0) + handshake(3))
    write("acquire", "flat", head(15, 1, 112, 4) + rec(ALL_BINS, 0, 0, 0, 0) + rec(TICK, 5))
    write("acquire", "few-for-flutter", head(15, 1, 112, 4, flutter=True) + rec(ALL_BINS, 60, 250, 250, 1))
    write("acquire", "cycles-66", head(40, 2, 48, 3, cycles_sel=3) + rec(ALL_BINS, 50, 120, 200, 0) + handshake(3))
    write("acquire", "silent", head(4, 0, 30, 2) + b"".join(rec(TICK, 250) for _ in range(12)))
    # the pair from the scan (a width byte of 160 or more: 240, 81/48 octaves), the monitor on it: raw
    # samples before the scan (early) and after it, with a gap
    raw = b"".join(rec(FILTERED | 8, 0, 100 + (k % 50), 3 if k == 20 else 0) for k in range(40))
    write("acquire", "pair-from-scan", head(15, 1, 160 + 80, 3, flutter=True) + raw[:40]
          + rec(ALL_BINS, 60, 100, 180, 0) + handshake(3)[:-8] + raw[40:] + rec(FINISH))
    write("acquire", "pair-one-mode", head(15, 1, 160 + 80, 3) + rec(ALL_BINS, 60, 250, 250, 1))


if __name__ == "__main__":
    kernel_seeds()
    pair_seeds()
    frame_seeds()
    signal_seeds()
    channel_seeds()
    gateway_seeds()
    acquire_seeds()
