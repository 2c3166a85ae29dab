"""Compare the scan decision test image's output (main_scan_fw.c) with the double build, and
the acquisition image's (main_acquire_fw.c) with its host double build.

    python compare_scan.py --vectors build/scan_vectors.npz build/fw_scan.out \
        [--acquire build/fw_acquire.out build/acquire_host_double.out]

The M4 decides in float on the same float bins as the double build (make_scan_vectors.py):
every scan must be read (return code 0), with the same peaks, bin for bin, each a line or a
mode as in the double build, and its frequency within 1e-6 and contrast within 1e-5
(relative).

The acquisition (the gateway node with cfg.acquire on the recorded scans' ScanBin frames): in
both runs every exchange configures its modes (return code 0) with the same counts (modes,
requests, bins, repeats, rejected frames: the frames decide them), the same frames in the same
order (ScanRequest byte for byte; one TuneRequest per mode, decoded by cantools, carrying the
run's own MODE line on the wire's grid), and each mode's frequency within ACQ_TOL_F0 and
cycles within ACQ_TOL_CYCLES of the double run's: a float frequency within 1e-6 may round to
the neighbouring 1e-4 Hz step, the cycles come from a float bisection on the float kernel's fit
check; the pair from the scan the same two peaks, their frequencies within 1e-6. Exit 0 when
everything agrees.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from compare_monitor import _real  # a real's bit pattern as report.h prints it

TOL_FREQ, TOL_CONTRAST = 1e-6, 1e-5
#: The acquisition's modes, float against double: one TuneRequest step of 1e-4 Hz (and the
#: float's representation of it); cycles: two 1e-3 steps.
ACQ_TOL_F0, ACQ_TOL_CYCLES = 1.5e-4, 2.5e-3


def parse(text: str):
    """(cases: {case: (return code, found)}, peaks: [(case, bin, line, freq, contrast)], done)."""
    bits, cases, peaks, done = None, {}, [], None
    for line in text.splitlines():
        w = line.split()
        if not w:
            continue
        if w[0] == "SCAN":
            bits = int(w[1])
        elif w[0] == "CASE":
            cases[int(w[1])] = (int(w[2]) - 100, int(w[3]))
        elif w[0] == "PEAK":
            peaks.append((int(w[1]), int(w[2]), int(w[3]), _real(w[4], bits), _real(w[5], bits)))
        elif w[0] == "DONE":
            done = int(w[1])
    return cases, peaks, done


def compare(expected: np.ndarray, n_cases: int, cases: dict, peaks: list) -> list[str]:
    problems = []
    if sorted(cases) != list(range(n_cases)):
        problems.append(f"cases read: {sorted(cases)}, expected 0..{n_cases - 1}")
    for c, (rc, found) in sorted(cases.items()):
        want = int(np.sum(expected[:, 0] == c)) if len(expected) else 0
        if rc != 0 or found != want:
            problems.append(f"case {c}: return code {rc}, {found} peaks; the double build: 0, {want}")
    got = sorted(peaks)
    want = sorted(tuple(r) for r in expected)
    if [(g[0], g[1], g[2]) for g in got] != [(int(w[0]), int(w[1]), int(w[2])) for w in want]:
        problems.append(f"peaks (case, bin, line): {[(g[0], g[1], g[2]) for g in got]} "
                        f"against {[(int(w[0]), int(w[1]), int(w[2])) for w in want]}")
        return problems
    for g, w in zip(got, want):
        for name, a, b, tol in (("frequency", g[3], w[3], TOL_FREQ), ("contrast", g[4], w[4], TOL_CONTRAST)):
            if not abs(a - b) <= tol * abs(b):
                problems.append(f"case {g[0]} bin {g[1]}: {name} {a!r} against {b!r}")
    return problems


def parse_acquire(text: str):
    """(bits, {exchange: counts}, {exchange: [(f0, cycles)]}, {exchange: [(can_id, data)]}, done,
    {exchange: (f_lo, f_hi, peak lo, peak hi)})."""
    bits, counts, modes, frames, done, pairs = None, {}, {}, {}, None, {}
    for line in text.splitlines():
        w = line.split()
        if not w:
            continue
        if w[0] == "ACQ":
            bits = int(w[1])
        elif w[0] == "F":
            frames.setdefault(int(w[1]), []).append((int(w[2], 16), bytes.fromhex(w[3])))
        elif w[0] == "MODE":
            modes.setdefault(int(w[1]), []).append((_real(w[3], bits), _real(w[4], bits)))
        elif w[0] == "XCASE":
            counts[int(w[1])] = (int(w[2]) - 100, *map(int, w[3:]))
        elif w[0] == "PAIR":
            pairs[int(w[1])] = (_real(w[2], bits), _real(w[3], bits), int(w[4]), int(w[5]))
        elif w[0] == "DONE":
            done = int(w[1])
    return bits, counts, modes, frames, done, pairs


def _own_requests(label: str, x: int, modes: list, frames: list) -> list[str]:
    """The TuneRequests of one run carry its modes on the wire's grid, mode by mode."""
    from gateway.protocol import Decoder
    from gateway.protocol.frame import Frame

    dec = Decoder(fast=False)
    tunes = [dec.decode(Frame.classic(i, d)) for i, d in frames if i == 0x080]
    problems = []
    if len(tunes) != len(modes):
        return [f"{label} exchange {x}: {len(tunes)} TuneRequests for {len(modes)} modes"]
    for m, (t, (f0, cycles)) in enumerate(zip(tunes, modes)):
        s = t.signals
        if not (t.ok and s["Mode"] == m and s["RequestId"] == 0 and abs(s["FreqHz"] - f0) < 0.6e-4
                and abs(s["Cycles"] - cycles) < 0.6e-3):
            problems.append(f"{label} exchange {x} mode {m}: TuneRequest {s} for f0 {f0!r}, cycles {cycles!r}")
    return problems


def compare_acquire(a_text: str, ref_text: str) -> tuple[list[str], int]:
    _, ca, ma, fa, da, pa = parse_acquire(a_text)
    _, cb, mb, fb, db, pb = parse_acquire(ref_text)
    problems = []
    if da != 0 or db != 0:
        problems.append(f"acquisition: DONE {da} and {db} (failed exchanges), expected 0 and 0")
    if sorted(ca) != sorted(cb) or not ca:
        return problems + [f"acquisition: exchanges {sorted(ca)} against {sorted(cb)}"], 0
    for x in sorted(ca):
        if ca[x] != cb[x] or ca[x][0] != 0:
            problems.append(f"acquisition exchange {x}: (rc, modes, requests, bins, repeats, rejected) "
                            f"{ca[x]} against {cb[x]}")
        ids_a, ids_b = [i for i, _ in fa.get(x, [])], [i for i, _ in fb.get(x, [])]
        if ids_a != ids_b:
            problems.append(f"acquisition exchange {x}: frames {ids_a} against {ids_b}")
        scans = [(d, e) for (i, d), (_, e) in zip(fa.get(x, []), fb.get(x, [])) if i == 0x082]
        if not scans or any(d != e for d, e in scans):
            problems.append(f"acquisition exchange {x}: ScanRequests differ or none was sent")
        problems += _own_requests("M4", x, ma.get(x, []), fa.get(x, []))
        problems += _own_requests("host", x, mb.get(x, []), fb.get(x, []))
        # the pair: the same two peaks, their frequencies as the scan decision's (TOL_FREQ)
        if x not in pa or x not in pb or pa[x][2:] != pb[x][2:] or not all(
                abs(a - b) <= TOL_FREQ * abs(b) for a, b in zip(pa[x][:2], pb[x][:2])):
            problems.append(f"acquisition exchange {x}: pair {pa.get(x)} against {pb.get(x)}")
        for m, ((f_a, c_a), (f_b, c_b)) in enumerate(zip(ma.get(x, []), mb.get(x, []))):
            if not (abs(f_a - f_b) <= ACQ_TOL_F0 and abs(c_a - c_b) <= ACQ_TOL_CYCLES):
                problems.append(f"acquisition exchange {x} mode {m}: {f_a!r} Hz / {c_a!r} cycles against "
                                f"{f_b!r} / {c_b!r}")
    return problems, sum(len(v) for v in ma.values())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vectors", required=True)
    p.add_argument("output")
    p.add_argument("--acquire", nargs=2, metavar=("M4_OUT", "HOST_DOUBLE_OUT"),
                   help="also compare the acquisition image's output with its host double build")
    args = p.parse_args()
    vec = np.load(args.vectors)
    cases, peaks, done = parse(open(args.output).read())
    problems = compare(vec["expected"], len(vec["bins"]), cases, peaks)
    if done is None:
        problems.append("no DONE line: the image did not finish")
    for line in problems:
        print(line)
    print(f"scan decision: {len(cases)} scans, {len(peaks)} peaks, "
          f"{'agree with' if not problems else 'DIFFER from'} the double build")
    if args.acquire:
        more, n_modes = compare_acquire(open(args.acquire[0]).read(), open(args.acquire[1]).read())
        for line in more:
            print(line)
        print(f"acquisition: {n_modes} modes configured from the scans' frames, "
              f"{'agree with' if not more else 'DIFFER from'} the host double build")
        problems += more
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
