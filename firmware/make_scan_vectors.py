"""Generate the scan decision's test vectors: accelerator scans and the double build's peaks.

Writes into ``--out`` (default ``build``):

``scan_data.c``      the scans main_scan_fw.c reads (interface: scan_vectors.h): the emulated
                     accelerator's bank (firmware_sim/scan_bank.py) over the first 120 s of
                     ``simulate chain-harmonic`` (seed 0: five modes and two machine lines) and
                     ``simulate chain`` (seed 1), and synthetic bins made to hit the rules'
                     edges (plateaus, bins not measured, peaks at the band's ends, short records);
                     a scan whose two close modes need more cycles than a TuneRequest
                     carries; and the two recorded scans and that one as ScanBin frames
                     (Python Encoder) for the gateway node's acquisition (run_acquire.c);
``scan_vectors.npz`` the same bins as the float build holds them, and the peaks the double build
                     (csrc/mgw_scan.c through the Python binding) finds in them.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, os.pardir))  # the project root: firmware_sim, gateway

from firmware_sim.plants import simulate  # noqa: E402
from firmware_sim.scan_bank import scan  # noqa: E402
from gateway import _mgw_kernel  # noqa: E402
from gateway.scan import ScanRequest, bin_frequencies  # noqa: E402

SECONDS = 120.0


#: The recorded scans (the first cases), and their records' sampling rate.
RECORDED = (("chain-harmonic", 0), ("chain", 1))


def cases() -> list[tuple[float, float, float, np.ndarray, np.ndarray]]:
    """(lo_hz, hi_hz, seconds, power, envelope), the bins rounded to float32."""
    out = []
    for name, seed in RECORDED:
        sim = simulate(name, seed=seed)
        req = ScanRequest.checked(sim.fs, SECONDS, None)
        power, envelope = scan(sim.signal[:int(SECONDS * sim.fs)], sim.fs, req.frequencies)
        out.append((req.lo_hz, req.hi_hz, req.seconds, power, envelope))
    rng = np.random.default_rng(3)
    for trial in range(12):
        lo = float(rng.choice([0.5, 3.3, 17.0]))
        n = int(rng.integers(3, 160))
        hi = lo * 2.0 ** ((n - 1 + 0.5) / 48)
        seconds = float(rng.choice([10.0, 30.0, 120.0]))
        k = np.arange(n)
        power = rng.gamma(8.0, 1.0 / 8.0, n)
        envelope = np.clip(rng.normal(1.0, 0.1, n), 0.0, 1.023)
        for _ in range(rng.integers(1, 6)):
            c, width, height = rng.uniform(-0.4, n - 0.6), rng.uniform(0.3, 3.0), 10.0 ** rng.uniform(0, 3)
            power = power + height / (1.0 + ((k - c) / width) ** 2)
            if rng.random() < 0.3:
                envelope[np.abs(k - c) < 2 * width] = rng.uniform(0.0, 0.5)
        for _ in range(rng.integers(0, 3)):
            power[rng.integers(0, n)] = rng.choice([0.0, -1.0])  # not measured (finite, for a C literal)
        j = int(rng.integers(1, n))
        power[j] = power[j - 1]  # a plateau
        assert len(bin_frequencies(lo, hi)) == n
        out.append((lo, hi, seconds, power, envelope))
    # two strong modes 2.9 % apart near 330 Hz (1 kHz): the separation rule asks more cycles
    # than TuneRequest.Cycles holds, so the node caps them (in float one step lower)
    req = ScanRequest.checked(1000.0, 60.0, (250.0, 400.0))
    k = np.arange(len(req.frequencies))
    power = 1e-6 * (1.0 + 0.01 * ((k * 7) % 5) + 300.0 / (1.0 + ((k - 20.0) / 0.4) ** 2)
                    + 200.0 / (1.0 + ((k - 22.0) / 0.4) ** 2))
    out.append((req.lo_hz, req.hi_hz, req.seconds, power, np.ones(k.size)))
    return [(lo, hi, s, p.astype(np.float32), e.astype(np.float32)) for lo, hi, s, p, e in out]


def expected(cs) -> list[tuple]:
    """(case, bin, line, freq_hz, contrast) of every peak the double build finds."""
    ffi, lib = _mgw_kernel.ffi, _mgw_kernel.lib
    rows = []
    for c, (lo, hi, seconds, power, envelope) in enumerate(cs):
        p, e = np.ascontiguousarray(power, dtype=float), np.ascontiguousarray(envelope, dtype=float)
        out, found = ffi.new("mgw_scan_peak[]", len(p)), ffi.new("uint32_t *")
        rc = lib.mgw_scan_peaks(ffi.new("mgw_scan_band *", (lo, hi, seconds)),
                                ffi.cast("const mgw_real *", ffi.from_buffer(p)),
                                ffi.cast("const mgw_real *", ffi.from_buffer(e)), len(p), out, len(p), found)
        assert rc == 0
        rows += [(c, q.bin, q.line, q.freq_hz, q.contrast) for q in out[0:found[0]]]
    return rows


def exchange_frames(power, envelope, seed: int) -> list[bytes]:
    """A recorded scan's bins as a gateway receives them, packed by the Python Encoder: out of
    order, ten of them twice (the answers to a repeated request), one corrupt frame; the last
    frame is the last bin to come."""
    from gateway.protocol import Encoder

    rng = np.random.default_rng(seed)
    n = len(power)
    order = [int(k) for k in rng.permutation(n)]
    order = order[:-1] + [int(k) for k in rng.choice(order[:-1], 10, replace=False)] + order[-1:]
    enc = Encoder()
    out = []
    for i, k in enumerate(order):
        data = bytearray(enc.scan_bin(k, float(power[k]), min(float(envelope[k]), 1.023), last=k == n - 1).data)
        if i == n // 3:  # a corrupt copy first: its CRC fails
            bad = bytearray(enc.scan_bin(k, float(power[k]), min(float(envelope[k]), 1.023), last=False).data)
            bad[3] ^= 0x40
            out.append(bytes(bad))
        out.append(bytes(data))
    return out


#: The scan whose modes need more cycles than a TuneRequest carries (the last case), its fs.
CAPPED_FS = 1000.0


def exchanges() -> list[tuple[int, float, list[bytes]]]:
    """(case, fs, frames) of each recorded scan, and of the last case (the cycles' cap)."""
    out = []
    cs = cases()
    for c, (name, seed) in enumerate(RECORDED):
        _, _, _, power, envelope = cs[c]
        out.append((c, simulate(name, seed=seed).fs, exchange_frames(power, envelope, c)))
    last = len(cs) - 1
    out.append((last, CAPPED_FS, exchange_frames(cs[last][3], cs[last][4], last)))
    return out


def render_exchanges(xs) -> str:
    lines = [f"const uint32_t fw_scan_n_exchanges = {len(xs)}u;", "const fw_scan_exchange fw_scan_exchanges[] = {"]
    first = 0
    for c, fs, frames in xs:
        lines.append(f"    {{{c}u, MGW_C({float(fs)!r}), {first}u, {len(frames)}u}},")
        first += len(frames)
    lines += ["};", "const uint8_t fw_scan_frames[] = {"]
    for _, _, frames in xs:
        lines += ["    " + ", ".join(f"0x{b:02x}" for b in f) + "," for f in frames]
    lines.append("};")
    return "\n".join(lines) + "\n"


def _f32(x) -> float:
    """The float32 value's own value as the literal's (a float32 widened is exact)."""
    return float(np.float32(x))


def render_c(cs) -> str:
    def lit(x):
        return f"MGW_C({_f32(x)!r})"

    lines = ["/* Generated by firmware/make_scan_vectors.py -- do not edit. */", '#include "scan_vectors.h"', "",
             f"const uint32_t fw_scan_n_cases = {len(cs)}u;", "const fw_scan_case fw_scan_cases[] = {"]
    first = 0
    for lo, hi, seconds, power, _ in cs:
        lines.append(f"    {{{lit(lo)}, {lit(hi)}, {lit(seconds)}, {first}u, {len(power)}u}},")
        first += len(power)
    lines.append("};")
    for name, idx in (("fw_scan_power", 3), ("fw_scan_envelope", 4)):
        lines.append(f"const mgw_real {name}[] = {{")
        for case in cs:
            lines += ["    " + ", ".join(lit(v) for v in case[idx][i:i + 6]) + "," for i in range(0, len(case[idx]), 6)]
        lines.append("};")
    return "\n".join(lines) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="build")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cs = cases()
    # the requests as the float build holds them, so that both sides scan the same band
    cs = [(_f32(lo), _f32(hi), _f32(s), pw, en) for lo, hi, s, pw, en in cs]
    with open(os.path.join(args.out, "scan_data.c"), "w") as fh:
        fh.write(render_c(cs))
        fh.write(render_exchanges(exchanges()))
    np.savez(os.path.join(args.out, "scan_vectors.npz"), expected=np.array(expected(cs), dtype=float),
             bins=np.array([len(c[3]) for c in cs]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
